//! How flat a cloth is, seen from above: the area its triangles cover on the table (their union,
//! projected straight down) divided by the flat cloth's area. A fold hides cloth under cloth, so
//! coverage falls below 1; the flat cloth gives 1.

use crate::cloth::footprint::{Footprint, FOOTPRINT_CELL};
use crate::cloth::{self, PARTICLES, SIZE};

/// Coverage of one cloth (`PARTICLES` positions, m).
pub fn coverage(positions: &[[f32; 4]]) -> f32 {
    assert_eq!(positions.len(), PARTICLES as usize);
    let xy: Vec<[f32; 2]> = positions.iter().map(|q| [q[0], q[1]]).collect();
    let cells = Footprint::of(&xy).cells() as f32;
    cells * FOOTPRINT_CELL * FOOTPRINT_CELL / (SIZE * SIZE)
}

/// Distance of the cloth's pushed corner (particle 0) from where it lies in the flat cloth, m.
pub fn corner_error(positions: &[[f32; 4]]) -> f32 {
    let [cx, cy] = cloth::corner_xy();
    let q = positions[0];
    ((q[0] - cx).powi(2) + (q[1] - cy).powi(2)).sqrt()
}

/// Distance of what `push` moved (its corner, or the material of its press point) from where it
/// lies in the flat cloth, m. For the paper preset's pushes this is [`corner_error`].
pub fn anchor_error(positions: &[[f32; 4]], push: &crate::sim::scenario::Push) -> f32 {
    let q = push.anchor_position(positions);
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
    use crate::cloth::GRID_N;

    fn flat() -> Vec<[f32; 4]> {
        (0..PARTICLES)
            .map(|p| {
                let [x, y] = cloth::rest_xy(p % GRID_N, p / GRID_N);
                [x, y, 0.0, 1.0]
            })
            .collect()
    }

    #[test]
    fn flat_cloth_covers_itself_and_a_fold_covers_less() {
        let f = flat();
        assert!((coverage(&f) - 1.0).abs() < 1e-3, "{}", coverage(&f));
        assert!(corner_error(&f) < 1e-6);
        // Fold the left half (columns 0..=12) over the right along x = x of column 12.5-ish.
        let mid = cloth::rest_xy(13, 0)[0];
        let folded: Vec<[f32; 4]> = f.iter().map(|q| if q[0] < mid { [2.0 * mid - q[0], q[1], 0.001, 1.0] } else { *q }).collect();
        let c = coverage(&folded);
        assert!((c - 0.52).abs() < 0.03, "half folded: {c}");
        assert!((normalised_improvement(c, 1.0) - 1.0).abs() < 1e-6);
        assert_eq!(normalised_improvement(c, c), 0.0);
        // Moving the whole cloth does not change its coverage.
        let moved: Vec<[f32; 4]> = f.iter().map(|q| [q[0] + 0.013, q[1] - 0.007, 0.0, 1.0]).collect();
        assert!((coverage(&moved) - 1.0).abs() < 0.01);
    }
}
