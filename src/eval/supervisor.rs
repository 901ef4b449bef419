//! The algorithmic supervisor: a pick-and-place action for any cloth, read from the simulator's
//! state. It fits where the flat cloth would lie given where the cloth now is (the rigid motion
//! of the rest grid that best matches the particles), then drags the visible top-layer material
//! farthest from its place in that fit to that place.

use crate::cloth::{Material, GRID_N};
use glam::Vec2;

/// Side of the height-map cells that decide which particles are on top, m.
const TOP_CELL: f32 = 0.002;
/// A particle this close below the highest one of its cell counts as on top (the same layer), m.
const TOP_SLACK: f32 = 0.001;
/// Below this distance from its place a cloth is left alone (grab = drop), m.
pub const SETTLED_ENOUGH: f32 = 0.002;

/// The rigid motion (rotation about the rest grid's centroid, then translation) that best maps the
/// rest positions (of a cloth of material `m`) of `weights > 0` particles onto their current xy
/// (2-D Kabsch), as a function from rest xy to fitted xy.
fn rigid_fit(m: &Material, cloth_now: &[[f32; 4]], weights: &[f32]) -> impl Fn(Vec2) -> Vec2 {
    let rest: Vec<Vec2> = (0..cloth_now.len() as u32).map(|p| Vec2::from(m.rest_of(p))).collect();
    let now: Vec<Vec2> = cloth_now.iter().map(|q| Vec2::new(q[0], q[1])).collect();
    let total: f32 = weights.iter().sum::<f32>().max(1e-9);
    let mean = |v: &[Vec2]| v.iter().zip(weights).map(|(p, w)| *p * *w).sum::<Vec2>() / total;
    let (r0, c0) = (mean(&rest), mean(&now));
    let (mut cos, mut sin) = (0.0, 0.0);
    for ((r, c), w) in rest.iter().zip(&now).zip(weights) {
        let (a, b) = (*r - r0, *c - c0);
        cos += w * a.dot(b);
        sin += w * a.perp_dot(b);
    }
    let angle = sin.atan2(cos);
    let rot = Vec2::from_angle(angle);
    move |r: Vec2| c0 + rot.rotate(r - r0)
}

/// Which particles of a cloth of material `m` the camera sees: where a particle projects
/// (through `camera`, into an image of `size` px whose aux pass is `aux`: depth, u, v, cloth),
/// the surface drawn is its own material, its flat-cloth point within a cell of the particle's.
/// [`on_top`] judges by the particles' heights in 2 mm cells, and the mesh between particles 4 mm
/// apart hides some it calls on top.
pub fn seen_in_image(
    m: &Material,
    cloth_now: &[[f32; 4]],
    camera: &crate::render::Camera,
    size: u32,
    aux: &[[f32; 4]],
) -> Vec<bool> {
    let cell = 1.0 / (GRID_N - 1) as f32;
    cloth_now
        .iter()
        .enumerate()
        .map(|(p, q)| {
            let [x, y] = camera.project(glam::Vec3::new(q[0], q[1], q[2]), size);
            if !(x >= 0.0 && y >= 0.0 && x < size as f32 && y < size as f32) {
                return false;
            }
            let a = &aux[y as usize * size as usize + x as usize];
            let [u, v] = m.cloth_uv(m.rest_of(p as u32));
            crate::dataset::outputs::on_cloth(a) && (a[1] - u).abs() <= cell && (a[2] - v).abs() <= cell
        })
        .collect()
}

/// Which particles are on top where they lie (no other layer above them in their 2 mm cell).
pub fn on_top(cloth_now: &[[f32; 4]]) -> Vec<bool> {
    let cell = |q: &[f32; 4]| ((q[0] / TOP_CELL).floor() as i64, (q[1] / TOP_CELL).floor() as i64);
    let mut highest = std::collections::HashMap::new();
    for q in cloth_now {
        let h = highest.entry(cell(q)).or_insert(f32::MIN);
        *h = f32::max(*h, q[2]);
    }
    cloth_now.iter().map(|q| q[2] >= highest[&cell(q)] - TOP_SLACK).collect()
}

/// Where the flat cloth would lie given where the cloth now is, as a function from rest xy to
/// world xy: the rigid fit on every particle, then again on the 80 % that fit best (so a fold
/// does not drag the fit).
pub fn home_fit(m: &Material, cloth_now: &[[f32; 4]]) -> impl Fn(Vec2) -> Vec2 {
    let fit = rigid_fit(m, cloth_now, &vec![1.0; cloth_now.len()]);
    let r: Vec<f32> = cloth_now
        .iter()
        .enumerate()
        .map(|(p, q)| (Vec2::new(q[0], q[1]) - fit(Vec2::from(m.rest_of(p as u32)))).length())
        .collect();
    let mut sorted = r.clone();
    sorted.sort_by(f32::total_cmp);
    let cut = sorted[(sorted.len() * 8) / 10];
    let weights: Vec<f32> = r.iter().map(|&x| if x <= cut { 1.0 } else { 0.0 }).collect();
    rigid_fit(m, cloth_now, &weights)
}

/// Where each particle belongs ([`home_fit`] of its rest position), with its distance (xy) from
/// there, m.
fn places(m: &Material, cloth_now: &[[f32; 4]]) -> (Vec<Vec2>, Vec<f32>) {
    let fit = home_fit(m, cloth_now);
    let place: Vec<Vec2> = (0..cloth_now.len()).map(|p| fit(Vec2::from(m.rest_of(p as u32)))).collect();
    let r = place.iter().zip(cloth_now).map(|(t, q)| (Vec2::new(q[0], q[1]) - *t).length()).collect();
    (place, r)
}

/// The first candidate alone (what the supervisor would do without the simulator to judge):
/// `[grab_x, grab_y, drop_x, drop_y]`, m (grab = drop when every visible particle lies within
/// [`SETTLED_ENOUGH`] of its place). The tests read the candidates' geometry through it.
#[cfg(test)]
fn action(cloth_now: &[[f32; 4]]) -> [f32; 4] {
    candidates(&Material::default(), cloth_now).into_iter().next().unwrap_or_else(|| stay(cloth_now))
}

/// A motion that leaves the cloth alone (grab = drop).
pub fn stay(cloth_now: &[[f32; 4]]) -> [f32; 4] {
    let c = cloth_now[0];
    [c[0], c[1], c[0], c[1]]
}

/// The motions the supervisor weighs for one cloth, best guess first: the visible particle
/// farthest from its place dragged there, and [`OVERSHOOT`] past it (cloth springs back); the
/// farthest visible boundary particle and the farthest visible one a few cells from the first,
/// each dragged to its place; each visible corner dragged to its place, and [`STRETCH`] past it
/// outwards; where displaced material
/// is hidden, the layer above the farthest of it dragged the way that material must go
/// ([`UNROLL`]). Only particles more than [`SETTLED_ENOUGH`] from their place (none for a cloth
/// that lies flat). `m` is the cloth's material (its size).
pub fn candidates(m: &Material, cloth_now: &[[f32; 4]]) -> Vec<[f32; 4]> {
    candidates_seeing(m, cloth_now, &on_top(cloth_now))
}

/// [`candidates`] with `top` telling which particles are visible (on top where they lie), for
/// instance the camera's view ([`seen_in_image`]) instead of the particles' layers.
pub fn candidates_seeing(m: &Material, cloth_now: &[[f32; 4]], top: &[bool]) -> Vec<[f32; 4]> {
    let (place, r) = places(m, cloth_now);
    let at = |p: usize| Vec2::new(cloth_now[p][0], cloth_now[p][1]);
    let drag = |p: usize, reach: f32| {
        let to = at(p) + (place[p] - at(p)) * reach;
        [at(p).x, at(p).y, to.x, to.y]
    };
    // The particle farthest from its place among those off it that `keep` takes.
    let farthest_of = |keep: &dyn Fn(usize) -> bool| {
        (0..cloth_now.len()).filter(|&p| r[p] > SETTLED_ENOUGH && keep(p)).max_by(|&a, &b| r[a].total_cmp(&r[b]))
    };
    let farthest = |keep: &dyn Fn(usize) -> bool| farthest_of(&|p| top[p] && keep(p));
    let mut out = Vec::new();
    if let Some(far) = farthest(&|_| true) {
        let n = GRID_N as usize;
        let boundary = |p: usize| {
            let (i, j) = (p % n, p / n);
            i == 0 || j == 0 || i == n - 1 || j == n - 1
        };
        let apart = |p: usize| (at(p) - at(far)).length() > APART;
        let corners: Vec<usize> = crate::sim::scenario::PushOrigin::corner_particles().filter(|&c| top[c]).collect();
        out.extend([drag(far, 1.0), drag(far, OVERSHOOT)]);
        for p in farthest(&boundary)
            .into_iter()
            .chain(farthest(&apart))
            .chain(corners.iter().copied().filter(|&c| r[c] > SETTLED_ENOUGH))
        {
            if !out.contains(&drag(p, 1.0)) {
                out.push(drag(p, 1.0));
            }
        }
        // Each visible corner pulled [`STRETCH`] past its place, away from the cloth's centre:
        // a cloth nearly in place but compressed lies flatter stretched out.
        let centre = place.iter().sum::<Vec2>() / place.len() as f32;
        for c in corners {
            let to = place[c] + (place[c] - centre).normalize_or_zero() * STRETCH;
            out.push([at(c).x, at(c).y, to.x, to.y]);
        }
    }
    // A tuck: the material farthest from its place lies under another layer. Dragging the layer
    // above it the way the hidden material must go rolls the fold out (the lower layer, held
    // by the table, stays).
    if let Some(h) = farthest_of(&|p| !top[p]) {
        let d2 = |p: usize| (at(p) - at(h)).length_squared();
        let above = (0..cloth_now.len())
            .filter(|&p| top[p])
            .min_by(|&a, &b| d2(a).total_cmp(&d2(b)))
            .expect("a cloth has a top layer");
        for share in UNROLL {
            let to = at(above) + (place[h] - at(h)) * share;
            out.push([at(above).x, at(above).y, to.x, to.y]);
        }
    }
    out
}

/// How far the layer above a tuck is dragged, as shares of the hidden material's way to its place.
const UNROLL: [f32; 2] = [0.5, 1.0];

/// How far past its place a corner is pulled outward to stretch the cloth flat, m.
const STRETCH: f32 = 0.004;

/// How far past its place the overshooting candidate drags, as a share of the way there.
const OVERSHOOT: f32 = 1.25;
/// The second interior candidate lies at least this far from the first, m.
const APART: f32 = 0.015;

/// The random policy's action: a visible particle, drawn uniformly, dragged 1 to 5 cm in a
/// direction drawn uniformly; the same for the same (cloth `id`, `step`).
pub fn random_action(cloth_now: &[[f32; 4]], id: u64, step: u64) -> [f32; 4] {
    let mut rng = crate::infra::rng::SplitMix64::for_instance(RANDOM_POLICY ^ step, id);
    let top: Vec<usize> = on_top(cloth_now).iter().enumerate().filter(|(_, t)| **t).map(|(p, _)| p).collect();
    let p = top[((rng.next_f64() * top.len() as f64) as usize).min(top.len() - 1)];
    let (angle, distance) = (rng.uniform(0.0, std::f64::consts::TAU) as f32, rng.uniform(0.01, 0.05) as f32);
    let q = cloth_now[p];
    [q[0], q[1], q[0] + distance * angle.cos(), q[1] + distance * angle.sin()]
}

/// Seeds the random policy's stream.
const RANDOM_POLICY: u64 = 0x7A2D_0000_AC71_0000;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloth;

    fn rest_xy(i: u32, j: u32) -> [f32; 2] {
        Material::default().rest_xy(i, j)
    }

    fn flat(moved: impl Fn(Vec2) -> Vec2) -> Vec<[f32; 4]> {
        (0..cloth::PARTICLES)
            .map(|p| moved(Vec2::from(rest_xy(p % GRID_N, p / GRID_N))).extend(0.0005).extend(1.0).to_array())
            .collect()
    }

    #[test]
    fn a_flat_cloth_anywhere_is_left_alone() {
        let rot = Vec2::from_angle(0.4);
        let x = flat(|r| rot.rotate(r) + Vec2::new(0.01, -0.02));
        let a = action(&x);
        assert_eq!([a[0], a[1]], [a[2], a[3]], "{a:?}");
    }

    /// A rectangle lying flat anywhere is left alone when the supervisor fits it by its own size;
    /// fitted as the paper's square it would look crumpled.
    #[test]
    fn a_flat_rectangle_is_left_alone_by_its_own_size() {
        let wide = Material { size: [0.12, 0.085], ..Material::default() };
        let rot = Vec2::from_angle(-0.7);
        let x: Vec<[f32; 4]> = (0..cloth::PARTICLES)
            .map(|p| {
                (rot.rotate(Vec2::from(wide.rest_of(p))) + Vec2::new(-0.01, 0.015))
                    .extend(0.0005)
                    .extend(1.0)
                    .to_array()
            })
            .collect();
        assert!(candidates(&wide, &x).is_empty());
        assert!(!candidates(&Material::default(), &x).is_empty());
    }

    /// A corner folded over onto the cloth: the supervisor grabs the folded corner material (on
    /// top) and drops it where that material lies in the flat cloth.
    #[test]
    fn a_folded_corner_is_dragged_back_to_its_place() {
        let mut x = flat(|r| r);
        let [cx, cy] = rest_xy(0, 0);
        // Fold the corner triangle i + j < 6 over the line i + j = 6 (3 mm up).
        for j in 0..6 {
            for i in 0..6 - j {
                let p = cloth::particle_index(i, j) as usize;
                let (fi, fj) = (6 - j, 6 - i);
                let [fx, fy] = rest_xy(fi, fj);
                x[p] = [fx, fy, 0.0035, 1.0];
            }
        }
        let a = action(&x);
        let corner = cloth::particle_index(0, 0) as usize;
        assert!(
            (a[0] - x[corner][0]).abs() < 0.0045 && (a[1] - x[corner][1]).abs() < 0.0045,
            "grabs the folded corner: {a:?}"
        );
        assert!((a[2] - cx).abs() < 0.003 && (a[3] - cy).abs() < 0.003, "drops it at its place: {a:?}");
        assert!(on_top(&x)[corner] && !on_top(&x)[cloth::particle_index(6, 6) as usize], "the flap is on top");
    }

    /// The bottom edge tucked under the cloth (rows 0–2 folded under the line j = 3): the tucked
    /// material is hidden, so only the unroll candidates reach it. They drag the top layer above
    /// its farthest particle outwards (−y), half and all the way that particle must go.
    #[test]
    fn a_tucked_edge_is_rolled_out_by_dragging_the_layer_above() {
        let mut x = flat(|r| r);
        for q in x.iter_mut() {
            q[2] = 0.0025;
        }
        for j in 0..3 {
            for i in 0..GRID_N {
                let [fx, fy] = rest_xy(i, 6 - j);
                x[cloth::particle_index(i, j) as usize] = [fx, fy, 0.0005, 1.0];
            }
        }
        let top = on_top(&x);
        assert!(
            !top[cloth::particle_index(5, 0) as usize] && top[cloth::particle_index(5, 6) as usize],
            "the tuck is hidden"
        );
        // Every visible particle lies at its place: only the tuck is left to undo.
        let unroll = candidates(&Material::default(), &x);
        assert_eq!(unroll.len(), UNROLL.len(), "{unroll:?}");
        for (a, share) in unroll.iter().zip(UNROLL) {
            assert!((a[1] - rest_xy(0, 6)[1]).abs() < 1e-6, "grabs the row above the tuck's edge: {a:?}");
            assert!(
                (a[2] - a[0]).abs() < 2e-4 && ((a[1] - a[3]) - share * 6.0 * cloth::CELL).abs() < 2e-4,
                "drags {share} of the way out: {a:?}"
            );
        }
    }

    /// A cloth shrunk in place (5 % about its centre, as compression leaves it): among the
    /// candidates, each corner pulled outwards to [`STRETCH`] past its place.
    #[test]
    fn a_compressed_cloth_is_stretched_out_by_its_corners() {
        let x = flat(|r| r * 0.95);
        let c = candidates(&Material::default(), &x);
        let n = GRID_N - 1;
        for (i, j) in [(0, 0), (n, 0), (0, n), (n, n)] {
            let q = x[cloth::particle_index(i, j) as usize];
            let (at, place) = (Vec2::new(q[0], q[1]), Vec2::from(rest_xy(i, j)));
            let to = place + place.normalize() * STRETCH;
            assert!(
                c.iter().any(|m| Vec2::new(m[0], m[1]) == at && (Vec2::new(m[2], m[3]) - to).length() < 1e-4),
                "corner ({i}, {j}) to {to}: {c:?}"
            );
        }
    }

    /// An aux pass of `x` drawn crudely: each pixel shows the highest particle within half a
    /// cell of where it looks on the table (its u, v), or the table.
    fn splat(x: &[[f32; 4]], camera: &crate::render::Camera, size: u32) -> Vec<[f32; 4]> {
        let m = Material::default();
        let half = 0.5 * m.cell()[0];
        (0..size * size)
            .map(|i| {
                let at = camera.unproject_to_plane([(i % size) as f32 + 0.5, (i / size) as f32 + 0.5], size, 0.0);
                let near = (0..x.len())
                    .filter(|&p| (x[p][0] - at.x).abs() <= half && (x[p][1] - at.y).abs() <= half)
                    .max_by(|&a, &b| x[a][2].total_cmp(&x[b][2]));
                near.map_or([0.5, 0.0, 0.0, 0.0], |p| {
                    let [u, v] = m.cloth_uv(m.rest_of(p as u32));
                    [0.4, u, v, 1.0]
                })
            })
            .collect()
    }

    /// Seen from the camera, a flat cloth shows every particle; with a corner folded over it, the
    /// flap shows and the cloth under the flap does not (which the particles' 2 mm cells do not
    /// all tell).
    #[test]
    fn the_camera_sees_the_flap_and_not_the_cloth_under_it() {
        let camera = crate::render::Camera::default();
        let size = 128;
        let flat = flat(|r| r);
        let m = Material::default();
        assert!(seen_in_image(&m, &flat, &camera, size, &splat(&flat, &camera, size)).iter().all(|&s| s));
        let mut x = flat.clone();
        for j in 0..6 {
            for i in 0..6 - j {
                let [fx, fy] = rest_xy(6 - j, 6 - i);
                x[cloth::particle_index(i, j) as usize] = [fx, fy, 0.0035, 1.0];
            }
        }
        let seen = seen_in_image(&m, &x, &camera, size, &splat(&x, &camera, size));
        let at = |i, j| seen[cloth::particle_index(i, j) as usize];
        assert!(at(0, 0) && at(2, 1), "the flap shows");
        assert!(!at(6, 6) && !at(5, 4), "the cloth under it does not");
        assert!(at(10, 10) && at(3, 3), "beyond the flap and where it came from, the cloth shows");
    }

    /// The random policy grabs the cloth, moves 1 to 5 cm, and repeats itself for the same draw.
    #[test]
    fn random_actions_grab_the_cloth_and_are_reproducible() {
        let x = flat(|r| r);
        let mut seen = std::collections::BTreeSet::new();
        for id in 0..50 {
            let a = random_action(&x, id, 1);
            assert_eq!(a, random_action(&x, id, 1));
            let grabbed = x.iter().any(|q| q[0] == a[0] && q[1] == a[1]);
            let moved = ((a[2] - a[0]).powi(2) + (a[3] - a[1]).powi(2)).sqrt();
            assert!(grabbed && (0.0099..=0.0501).contains(&moved), "{a:?}");
            seen.insert((a[0].to_bits(), a[1].to_bits()));
        }
        assert!(seen.len() > 25, "varied grabs: {}", seen.len());
    }
}
