//! How flat a cloth is, seen from above: the area its triangles cover on the table (their union,
//! projected straight down) divided by the flat cloth's area. A fold hides cloth under cloth, so
//! coverage falls below 1; the flat cloth gives 1.

use crate::cloth::footprint::{Footprint, FOOTPRINT_CELL};
use crate::cloth::{Material, PARTICLES};

/// Coverage of one cloth of material `m` (`PARTICLES` positions, m).
pub fn coverage(m: &Material, positions: &[[f32; 4]]) -> f32 {
    assert_eq!(positions.len(), PARTICLES as usize);
    let xy: Vec<[f32; 2]> = positions.iter().map(|q| [q[0], q[1]]).collect();
    let cells = Footprint::of(&xy).cells() as f32;
    cells * FOOTPRINT_CELL * FOOTPRINT_CELL / m.area()
}

/// Distance of the cloth's pushed corner (particle 0) from where it lies in the flat cloth, m.
pub fn corner_error(m: &Material, positions: &[[f32; 4]]) -> f32 {
    let [cx, cy] = m.corner_xy();
    let q = positions[0];
    ((q[0] - cx).powi(2) + (q[1] - cy).powi(2)).sqrt()
}

/// Distance of what `push` moved (its corner, or the material of its press point) from where it
/// lies in the flat cloth, m. For the paper preset's pushes this is [`corner_error`].
pub fn anchor_error(m: &Material, positions: &[[f32; 4]], push: &crate::sim::scenario::Push) -> f32 {
    let q = push.anchor_position(m, positions);
    ((q.x - push.anchor[0]).powi(2) + (q.y - push.anchor[1]).powi(2)).sqrt()
}

/// Normalised improvement (cov − cov₀)/(1 − cov₀); 0 when the cloth was already flat.
pub fn normalised_improvement(before: f32, after: f32) -> f32 {
    if before >= 1.0 - 1e-6 {
        0.0
    } else {
        (after - before) / (1.0 - before)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_cloth_covers_itself_and_a_fold_covers_less() {
        // The paper's square and a 12 × 7 cm rectangle.
        for m in [Material::default(), Material { size: [0.12, 0.07], ..Material::default() }] {
            let f = m.flat();
            assert!((coverage(&m, &f) - 1.0).abs() < 2e-3, "{:?}: {}", m.size, coverage(&m, &f));
            assert!(corner_error(&m, &f) < 1e-6);
            // Fold the left half (columns 0..=12) over the right along x = x of column 12.5-ish.
            let mid = m.rest_xy(13, 0)[0];
            let folded: Vec<[f32; 4]> =
                f.iter().map(|q| if q[0] < mid { [2.0 * mid - q[0], q[1], 0.001, 1.0] } else { *q }).collect();
            let c = coverage(&m, &folded);
            assert!((c - 0.52).abs() < 0.03, "half folded: {c}");
            assert!((normalised_improvement(c, 1.0) - 1.0).abs() < 1e-6);
            assert_eq!(normalised_improvement(c, c), 0.0);
            // Moving the whole cloth does not change its coverage.
            let moved: Vec<[f32; 4]> = f.iter().map(|q| [q[0] + 0.013, q[1] - 0.007, 0.0, 1.0]).collect();
            assert!((coverage(&m, &moved) - 1.0).abs() < 0.01);
        }
    }
}
