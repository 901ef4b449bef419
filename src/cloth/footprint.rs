//! The union of a cloth's triangles laid onto the table, rasterised at 0.5 mm: projected straight
//! down it is what coverage counts ([`crate::eval::coverage`]); projected along the key light it
//! is the cloth's shadow on the table (the renderer's table, [`crate::render::Look::table_at`]).

use super::triangles;

/// Raster cell, m. 0.5 mm is an eighth of the paper's 4 mm cell: the paper's flat cloth's edges
/// fall on cell borders, so it covers exactly its own area (another size, to within a cell along
/// its edges).
pub const FOOTPRINT_CELL: f32 = 0.0005;
/// Half-side of the square of table rasterised, centred on the world origin, m (one push moves a
/// corner at most 7 cm). Cloth beyond it is neither counted nor shadows the table: a cloth
/// carried farther by several pushes, or a shadow past it under a low light, is cut off there.
const HALF_EXTENT: f32 = 0.12;

/// Which raster cells (by their centres) the triangles cover.
pub struct Footprint {
    /// Cells a side.
    n: usize,
    hit: Vec<bool>,
}

impl Footprint {
    /// The union of the cloth's triangles, each particle `p` laid at table point `xy[p]` (m).
    pub fn of(xy: &[[f32; 2]]) -> Self {
        let n = (2.0 * HALF_EXTENT / FOOTPRINT_CELL).round() as usize;
        let mut hit = vec![false; n * n];
        let to_cell = |v: f32| (v + HALF_EXTENT) / FOOTPRINT_CELL;
        for [a, b, c] in triangles() {
            let p = [a, b, c].map(|k| {
                let q = xy[k as usize];
                (to_cell(q[0]), to_cell(q[1]))
            });
            let area2 = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
            if area2.abs() < 1e-12 || !area2.is_finite() {
                continue;
            }
            let (x0, x1) =
                (p.iter().map(|q| q.0).fold(f32::MAX, f32::min), p.iter().map(|q| q.0).fold(f32::MIN, f32::max));
            let (y0, y1) =
                (p.iter().map(|q| q.1).fold(f32::MAX, f32::min), p.iter().map(|q| q.1).fold(f32::MIN, f32::max));
            let (i0, i1) = ((x0 - 0.5).ceil().max(0.0) as usize, ((x1 - 0.5).floor() as isize).min(n as isize - 1));
            let (j0, j1) = ((y0 - 0.5).ceil().max(0.0) as usize, ((y1 - 0.5).floor() as isize).min(n as isize - 1));
            for j in j0 as isize..=j1 {
                for i in i0 as isize..=i1 {
                    // Cell centre inside the triangle (either winding).
                    let (x, y) = (i as f32 + 0.5, j as f32 + 0.5);
                    let e = |a: (f32, f32), b: (f32, f32)| (b.0 - a.0) * (y - a.1) - (x - a.0) * (b.1 - a.1);
                    let (e0, e1, e2) = (e(p[0], p[1]), e(p[1], p[2]), e(p[2], p[0]));
                    let inside = if area2 > 0.0 {
                        e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0
                    } else {
                        e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0
                    };
                    if inside {
                        hit[j as usize * n + i as usize] = true;
                    }
                }
            }
        }
        Self { n, hit }
    }

    /// The cloth's positions (m) laid onto the table along `towards_light` (pointing up, to the
    /// light): where it blocks that light.
    pub fn shadow(positions: &[[f32; 4]], towards_light: glam::Vec3) -> Self {
        // A light near the horizon would cast shadows past the raster; 5° above it at the least.
        let (dx, dy) = (towards_light.x / towards_light.z.max(0.087), towards_light.y / towards_light.z.max(0.087));
        let xy: Vec<[f32; 2]> = positions.iter().map(|q| [q[0] - q[2] * dx, q[1] - q[2] * dy]).collect();
        Self::of(&xy)
    }

    /// Covered cells.
    pub fn cells(&self) -> usize {
        self.hit.iter().filter(|h| **h).count()
    }

    /// How much of table point `xy` (m) the footprint covers, 0..1: bilinear between the four
    /// nearest cell centres, so a shadow's edge is as soft as one cell.
    pub fn share_at(&self, xy: [f32; 2]) -> f32 {
        let (x, y) = ((xy[0] + HALF_EXTENT) / FOOTPRINT_CELL - 0.5, (xy[1] + HALF_EXTENT) / FOOTPRINT_CELL - 0.5);
        let (i, j) = (x.floor(), y.floor());
        let (fx, fy) = (x - i, y - j);
        let at = |di: f32, dj: f32| {
            let (a, b) = (i + di, j + dj);
            let inside = a >= 0.0 && b >= 0.0 && (a as usize) < self.n && (b as usize) < self.n;
            if inside && self.hit[b as usize * self.n + a as usize] {
                1.0
            } else {
                0.0
            }
        };
        let lo = at(0.0, 0.0) * (1.0 - fx) + at(1.0, 0.0) * fx;
        let hi = at(0.0, 1.0) * (1.0 - fx) + at(1.0, 1.0) * fx;
        lo * (1.0 - fy) + hi * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloth::{Material, GRID_N};

    /// A flat cloth lifted 1 cm under a light 45° up along +x casts its shadow 1 cm towards −x:
    /// the strip just past its −x edge is dark, the one inside its +x edge lit again.
    #[test]
    fn a_raised_cloth_shadows_the_table_away_from_the_light() {
        let paper = Material::default();
        let raised: Vec<[f32; 4]> = paper.flat().iter().map(|q| [q[0], q[1], 0.01, 1.0]).collect();
        let s = Footprint::shadow(&raised, glam::Vec3::new(1.0, 0.0, 1.0).normalize());
        let [x0, _] = paper.rest_xy(0, 0);
        let [x1, _] = paper.rest_xy(GRID_N - 1, 0);
        assert_eq!(s.share_at([x0 - 0.005, 0.0]), 1.0, "1 cm beyond the edge away from the light");
        assert_eq!(s.share_at([x1 - 0.005, 0.0]), 0.0, "the table under the cloth's lit edge");
        assert_eq!(s.share_at([x0 - 0.015, 0.0]), 0.0);
        let edge = s.share_at([x0 - 0.01, 0.0]);
        assert!(edge > 0.0 && edge < 1.0, "a soft edge: {edge}");
        // Laid straight down, it covers exactly its own area.
        let down: Vec<[f32; 2]> = raised.iter().map(|q| [q[0], q[1]]).collect();
        let side = (crate::cloth::SIZE / FOOTPRINT_CELL).round() as usize;
        assert_eq!(Footprint::of(&down).cells(), side * side);
    }
}
