//! Mesh views of a simulated cloth: OBJ export, the self-intersection count, stretch, and where
//! a point of the cloth's material ended up.

use super::{particle_index, triangles, Material, GRID_N};
use glam::Vec3;

fn v3(p: [f32; 4]) -> Vec3 {
    Vec3::new(p[0], p[1], p[2])
}

/// Writes one cloth as a Wavefront OBJ (positions in metres, per-vertex normals, triangles).
pub fn write_obj(path: &std::path::Path, positions: &[[f32; 4]], comment: &str) -> crate::Result<()> {
    let tris = triangles();
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for t in &tris {
        let [a, b, c] = t.map(|k| v3(positions[k as usize]));
        let n = (b - a).cross(c - a);
        for &k in t {
            normals[k as usize] += n;
        }
    }
    let mut s = String::new();
    for line in comment.lines() {
        s.push_str(&format!("# {line}\n"));
    }
    s.push_str("o cloth\n");
    for p in positions {
        s.push_str(&format!("v {:.6} {:.6} {:.6}\n", p[0], p[1], p[2]));
    }
    for n in &normals {
        let n = n.normalize_or(Vec3::Z);
        s.push_str(&format!("vn {:.4} {:.4} {:.4}\n", n.x, n.y, n.z));
    }
    for t in &tris {
        let [a, b, c] = t.map(|k| k + 1);
        s.push_str(&format!("f {a}//{a} {b}//{b} {c}//{c}\n"));
    }
    crate::infra::io::write_atomic(path, s.as_bytes())
}

/// The mesh edges: structural edges and the triangles' diagonals.
pub fn edges() -> Vec<[u32; 2]> {
    let mut e = Vec::new();
    for j in 0..GRID_N {
        for i in 0..GRID_N {
            let a = particle_index(i, j);
            if i + 1 < GRID_N {
                e.push([a, a + 1]);
            }
            if j + 1 < GRID_N {
                e.push([a, a + GRID_N]);
            }
            if i + 1 < GRID_N && j + 1 < GRID_N {
                e.push([a, a + GRID_N + 1]);
            }
        }
    }
    e
}

/// Whether segment p–q crosses triangle a–b–c (Möller–Trumbore, open on both ends).
fn segment_hits_triangle(p: Vec3, q: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let d = q - p;
    let e1 = b - a;
    let e2 = c - a;
    let h = d.cross(e2);
    let det = e1.dot(h);
    if det.abs() < 1e-14 {
        return false;
    }
    let f = 1.0 / det;
    let s = p - a;
    let u = f * s.dot(h);
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = s.cross(e1);
    let v = f * d.dot(qv);
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = f * e2.dot(qv);
    t > 1e-4 && t < 1.0 - 1e-4
}

/// Counts (edge, triangle) pairs of one cloth that cross each other, skipping pairs that share a
/// vertex. Zero for any cloth whose layers do not pass through each other.
pub fn self_intersections(positions: &[[f32; 4]]) -> u32 {
    let tris = triangles();
    // Bin triangles into an 8 mm xy grid by their bounding boxes; an edge only meets triangles in
    // the cells its own box covers. The bins are (cell, triangle) pairs sorted by cell, so that a
    // cell's triangles are one run (one allocation, not a vector per cell).
    const BIN: f32 = 0.008;
    let cell = |x: f32| (x / BIN).floor() as i32;
    let key = |cx: i32, cy: i32| ((cy as i64) << 32) | cx as u32 as i64;
    let boxes: Vec<(Vec3, Vec3)> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|k| v3(positions[k as usize]));
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let mut bins: Vec<(i64, u32)> = Vec::with_capacity(4 * boxes.len());
    for (k, (lo, hi)) in boxes.iter().enumerate() {
        for cy in cell(lo.y)..=cell(hi.y) {
            for cx in cell(lo.x)..=cell(hi.x) {
                bins.push((key(cx, cy), k as u32));
            }
        }
    }
    bins.sort_unstable();
    let mut count = 0;
    for [ea, eb] in edges() {
        let (p, q) = (v3(positions[ea as usize]), v3(positions[eb as usize]));
        let (lo, hi) = (p.min(q), p.max(q));
        for cy in cell(lo.y)..=cell(hi.y) {
            for cx in cell(lo.x)..=cell(hi.x) {
                let here = key(cx, cy);
                let from = bins.partition_point(|&(c, _)| c < here);
                for &(_, k) in bins[from..].iter().take_while(|&&(c, _)| c == here) {
                    let (tlo, thi) = boxes[k as usize];
                    // Count each pair once: in the cell holding the low corner of the boxes' overlap.
                    let ox = lo.x.max(tlo.x);
                    let oy = lo.y.max(tlo.y);
                    if cell(ox) != cx || cell(oy) != cy {
                        continue;
                    }
                    if hi.x < tlo.x || thi.x < lo.x || hi.y < tlo.y || thi.y < lo.y || hi.z < tlo.z || thi.z < lo.z {
                        continue;
                    }
                    let t = tris[k as usize];
                    if t.contains(&ea) || t.contains(&eb) {
                        continue;
                    }
                    let [a, b, c] = t.map(|m| v3(positions[m as usize]));
                    if segment_hits_triangle(p, q, a, b, c) {
                        count += 1;
                    }
                }
            }
        }
    }
    count
}

/// Strain (length/rest − 1; negative when compressed) of every structural edge of one cloth of
/// material `m`.
pub fn structural_strains<'a>(m: &Material, positions: &'a [[f32; 4]]) -> impl Iterator<Item = f32> + 'a {
    let [cx, cy] = m.cell();
    edges().into_iter().filter(|[a, b]| b - a == 1 || b - a == GRID_N).map(move |[a, b]| {
        (v3(positions[a as usize]) - v3(positions[b as usize])).length() / if b - a == 1 { cx } else { cy } - 1.0
    })
}

/// Largest stretch (tension only) over the structural edges of one cloth. Compression is not
/// strain here: cloth takes it up by buckling.
pub fn max_structural_strain(m: &Material, positions: &[[f32; 4]]) -> f32 {
    structural_strains(m, positions).fold(0.0, f32::max)
}

/// Largest shortening (1 − length/rest, compression only) over the structural edges of one cloth:
/// how far the solver let an edge give in where real fabric would buckle.
pub fn max_structural_compression(m: &Material, positions: &[[f32; 4]]) -> f32 {
    structural_strains(m, positions).fold(0.0, |worst, s| worst.max(-s))
}

/// Where the material point that lies at `rest` (world xy on the flat cloth, m) is in the deformed
/// cloth `positions` of material `m`: the same barycentric weights in the same triangle of the grid (each cell is
/// split along its (i, j)–(i+1, j+1) diagonal, as [`triangles`] splits it). Points off the cloth
/// are clamped onto its edge.
pub fn material_point(m: &Material, positions: &[[f32; 4]], rest: [f32; 2]) -> Vec3 {
    let ([x0, y0], [cx, cy]) = (m.corner_xy(), m.cell());
    let last = (GRID_N - 1) as f32;
    let (gx, gy) = (((rest[0] - x0) / cx).clamp(0.0, last), ((rest[1] - y0) / cy).clamp(0.0, last));
    let (i, j) = ((gx as u32).min(GRID_N - 2), (gy as u32).min(GRID_N - 2));
    let (fx, fy) = (gx - i as f32, gy - j as f32);
    let p = |di: u32, dj: u32| v3(positions[particle_index(i + di, j + dj) as usize]);
    if fx >= fy {
        // Triangle (i, j), (i+1, j), (i+1, j+1).
        p(0, 0) * (1.0 - fx) + p(1, 0) * (fx - fy) + p(1, 1) * fy
    } else {
        // Triangle (i, j), (i+1, j+1), (i, j+1).
        p(0, 0) * (1.0 - fy) + p(0, 1) * (fy - fx) + p(1, 1) * fx
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloth::PARTICLES;

    fn paper() -> Material {
        Material::default()
    }

    fn rest_xy(i: u32, j: u32) -> [f32; 2] {
        paper().rest_xy(i, j)
    }

    fn flat(z: f32) -> Vec<[f32; 4]> {
        (0..PARTICLES)
            .map(|p| {
                let [x, y] = paper().rest_of(p);
                [x, y, z, 1.0]
            })
            .collect()
    }

    #[test]
    fn flat_cloth_has_no_intersections_and_no_strain() {
        let x = flat(0.0005);
        assert_eq!(self_intersections(&x), 0);
        assert!(max_structural_strain(&paper(), &x) < 1e-5);
        assert!(max_structural_compression(&paper(), &x) < 1e-5);
    }

    /// One column of particles moved 30 % of a cell towards its left neighbour: its left edges
    /// shorten by 30 % and its right ones stretch as much; stretch and compression are told apart.
    #[test]
    fn compression_and_stretch_are_measured_apart() {
        let mut x = flat(0.0005);
        let cell = paper().cell()[0];
        for p in (0..PARTICLES).filter(|p| p % GRID_N == 5) {
            x[p as usize][0] -= 0.3 * cell;
        }
        let (squeezed, stretched) = (max_structural_compression(&paper(), &x), max_structural_strain(&paper(), &x));
        assert!((squeezed - 0.3).abs() < 1e-4 && (stretched - 0.3).abs() < 1e-4, "{squeezed} {stretched}");
        for p in (0..PARTICLES).filter(|p| p % GRID_N == 5) {
            x[p as usize][0] += 0.6 * cell;
        }
        assert!(max_structural_compression(&paper(), &x) > 0.29);
    }

    #[test]
    fn a_corner_pushed_through_the_cloth_is_counted() {
        // Fold the left third over the middle, then push one fold particle below the lower layer:
        // its edges now pierce the layer underneath.
        let mut x = flat(0.0005);
        for p in 0..PARTICLES {
            let (i, j) = (p % GRID_N, p / GRID_N);
            if i < 8 {
                let [_, y] = rest_xy(i, j);
                let mirrored = rest_xy(15 - i, j)[0];
                x[p as usize] = [mirrored, y, 0.0035, 1.0];
            }
        }
        assert_eq!(self_intersections(&x), 0, "a clean fold does not intersect");
        let k = particle_index(3, 12) as usize;
        x[k][2] = -0.003;
        assert!(self_intersections(&x) > 0);
    }

    /// The binned count equals testing every edge against every triangle, on a cloth crumpled
    /// at random (seeded) so that its layers cross in many places.
    #[test]
    fn binned_intersections_equal_every_pair() {
        let mut rng = crate::infra::rng::SplitMix64::new(7);
        let mut noise = |r: f64| rng.uniform(-r, r) as f32;
        let mut x = flat(0.0005);
        for (p, xp) in x.iter_mut().enumerate() {
            let (i, j) = (p as u32 % GRID_N, p as u32 / GRID_N);
            // Folded in three along x, with noise in every direction.
            let fold = (i / 9) as f32;
            let [a, b] = rest_xy(if i / 9 == 1 { 17 - i } else { i % 9 + 4 }, j);
            *xp = [a + noise(1e-3), b, 0.0005 + 0.001 * fold + noise(2e-3), 1.0];
        }
        let tris = triangles();
        let mut every = 0;
        for [ea, eb] in edges() {
            let (p, q) = (v3(x[ea as usize]), v3(x[eb as usize]));
            for t in &tris {
                if !t.contains(&ea) && !t.contains(&eb) {
                    let [a, b, c] = t.map(|m| v3(x[m as usize]));
                    every += segment_hits_triangle(p, q, a, b, c) as u32;
                }
            }
        }
        assert!(every > 100, "{every} crossings: the crumple must cross itself");
        assert_eq!(self_intersections(&x), every);
    }

    #[test]
    fn obj_export_writes_every_vertex_and_face() {
        let dir = std::env::temp_dir().join(format!("cloth-gpu-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.obj");
        write_obj(&path, &flat(0.0005), "test").unwrap();
        let s = std::fs::read_to_string(&path).unwrap();
        assert_eq!(s.lines().filter(|l| l.starts_with("v ")).count(), PARTICLES as usize);
        assert_eq!(s.lines().filter(|l| l.starts_with("f ")).count(), crate::cloth::TRIANGLES as usize);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_material_point_follows_the_cloth() {
        // Flat: every point is where it was. Moved rigidly (turned 30° about z, lifted, shifted):
        // the point moves with the cloth, in either triangle of its cell.
        let x = flat(0.0005);
        let (s, c) = 30f32.to_radians().sin_cos();
        let moved = |p: Vec3| Vec3::new(c * p.x - s * p.y + 0.01, s * p.x + c * p.y - 0.02, p.z + 0.003);
        let turned: Vec<[f32; 4]> = x
            .iter()
            .map(|p| {
                let q = moved(v3(*p));
                [q.x, q.y, q.z, 1.0]
            })
            .collect();
        let [x0, y0] = rest_xy(0, 0);
        for rest in [[x0 + 0.0031, y0 + 0.0007], [x0 + 0.0007, y0 + 0.0031], [0.0123, -0.0311], [x0, y0]] {
            let p = Vec3::new(rest[0], rest[1], 0.0005);
            assert!((material_point(&paper(), &x, rest) - p).length() < 1e-6, "{rest:?}");
            assert!((material_point(&paper(), &turned, rest) - moved(p)).length() < 1e-6, "{rest:?} turned");
        }
        // A corner folded over: the point at the corner is where the corner particle went.
        let mut folded = x.clone();
        folded[0] = [0.01, 0.02, 0.004, 1.0];
        assert!((material_point(&paper(), &folded, [x0, y0]) - Vec3::new(0.01, 0.02, 0.004)).length() < 1e-6);
    }
}
