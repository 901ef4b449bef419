//! How flat a cloth is, seen from above: the area its triangles cover on the table (their union,
//! projected straight down) divided by the flat cloth's area. A fold hides cloth under cloth, so
//! coverage falls below 1; the flat cloth gives 1.

use crate::cloth::{self, PARTICLES, SIZE};

/// Raster cell for the union, m. 0.5 mm is an eighth of a cloth cell: the flat cloth's edges fall on
/// cell borders, so it covers exactly its own area.
pub const COVERAGE_CELL: f32 = 0.0005;
/// Half-side of the square of table rasterised, m (the push moves the corner at most 7 cm).
const HALF_EXTENT: f32 = 0.12;

/// Coverage of one cloth (`PARTICLES` positions, m).
pub fn coverage(positions: &[[f32; 4]]) -> f32 {
    assert_eq!(positions.len(), PARTICLES as usize);
    let n = (2.0 * HALF_EXTENT / COVERAGE_CELL).round() as usize;
    let mut hit = vec![false; n * n];
    let to_cell = |v: f32| (v + HALF_EXTENT) / COVERAGE_CELL;
    for [a, b, c] in cloth::triangles() {
        let p = [a, b, c].map(|k| {
            let q = positions[k as usize];
            (to_cell(q[0]), to_cell(q[1]))
        });
        let area2 = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
        if area2.abs() < 1e-12 || !area2.is_finite() {
            continue;
        }
        let (x0, x1) = (p.iter().map(|q| q.0).fold(f32::MAX, f32::min), p.iter().map(|q| q.0).fold(f32::MIN, f32::max));
        let (y0, y1) = (p.iter().map(|q| q.1).fold(f32::MAX, f32::min), p.iter().map(|q| q.1).fold(f32::MIN, f32::max));
        let (i0, i1) = ((x0 - 0.5).ceil().max(0.0) as usize, ((x1 - 0.5).floor() as isize).min(n as isize - 1));
        let (j0, j1) = ((y0 - 0.5).ceil().max(0.0) as usize, ((y1 - 0.5).floor() as isize).min(n as isize - 1));
        for j in j0 as isize..=j1 {
            for i in i0 as isize..=i1 {
                // Cell centre inside the triangle (either winding).
                let (x, y) = (i as f32 + 0.5, j as f32 + 0.5);
                let e = |a: (f32, f32), b: (f32, f32)| (b.0 - a.0) * (y - a.1) - (x - a.0) * (b.1 - a.1);
                let (e0, e1, e2) = (e(p[0], p[1]), e(p[1], p[2]), e(p[2], p[0]));
                let inside = if area2 > 0.0 { e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0 } else { e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0 };
                if inside {
                    hit[j as usize * n + i as usize] = true;
                }
            }
        }
    }
    let cells = hit.iter().filter(|h| **h).count() as f32;
    cells * COVERAGE_CELL * COVERAGE_CELL / (SIZE * SIZE)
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
