//! The CPU reference: a plain, serial implementation of exactly the step the shaders run
//! (`shaders/sim_solve.wgsl`, `shaders/sim_check.wgsl`). The tests hold the GPU to it.
//!
//! One substep:
//! 1. predict every particle: damp the velocity, add gravity, move;
//! 2. project the distance constraints (bending, shear, stretch) in twelve passes of edges that
//!    share no particle (graph colouring: Gauss–Seidel from pass to pass, parallel and order-free
//!    within one), XPBD with compliances in m/N and stiffness-proportional damping;
//!
//! Then (steps 4–7), per particle, reading only the result of 2 (a gather, so the particles can run
//! in any order): the effector tether, layer separation against other parts of the same cloth,
//! table contact with Coulomb friction, effector contact with friction; never below the table;
//! velocity from the motion.
//!
//! A substep is `dt` long while the effector is in play and `settle_dt` once it has lifted
//! (`scenario::step_time`). When a check finds an instance done, its stretch is relaxed
//! ([`relax_stretch`]).

use super::layout::{InstanceParams, InstanceState};
use super::scenario::{settle_step, step_dt, step_time};
use super::SimConfig;
use crate::cloth::{self, EFFECTOR_RADIUS, GRID_N, HASH_CELL, HASH_DIM, LAYER_LIST_REACH_SQ, PARTICLES};
use glam::{Vec2, Vec3};

/// Particles at a check farther than this from a finite number are flagged non-finite, m.
pub const FINITE_LIMIT: f32 = 1.0e6;

/// Particles farther than this from the effector's centre cannot belong to a triangle it touches:
/// its radius, the contact thickness allowance (≤ 2 mm) and a cell diagonal, m.
pub const EFFECTOR_REACH: f32 = EFFECTOR_RADIUS + 0.002 + 1.5 * cloth::CELL;

/// Particles within this many grid steps of each other (in both i and j) never self-collide: a
/// tight crease brings them closer than the self-collision distance, and pushing them apart would
/// stretch the crease open.
pub const SELF_EXCLUDE: i32 = 2;

/// Edges with an end this close to the effector's centre are "at the grip" for the health
/// measurements (`InstanceState::max_strain_off_grip`): the sphere, its contact thickness and one
/// cell, m.
pub const GRIP_ZONE: f32 = EFFECTOR_RADIUS + 0.0005 + cloth::CELL;

/// Slack of the effector tethers, m.
pub const TETHER_SLACK: f32 = 0.0005;

/// Sideways reach of a particle's share of its layer, m: a little over half a cell diagonal, so
/// the shares of a flat layer cover it without gaps.
pub const LAYER_REACH: f32 = 0.75 * cloth::CELL;

/// Smallest stiffness-proportional damping factor (compliance × damping / dt) applied. Below it
/// (stretch, shear and the push's compression: 5e-6 to 5e-5 at the defaults) the term changes a
/// correction by less than that fraction, so it is dropped, and the GPU skips the two loads it
/// needs: a fifth of the constraint kernel's time on lavapipe.
pub const DAMPING_MIN: f32 = 1e-3;

/// Over-relaxation of the stretch relaxation at rest ([`relax_stretch`]). Over 256 pushes the
/// worst stretch left after 40 sweeps is 0.00 % at 1.8 and 1.6 % at 1.0 (which needs ~150 sweeps);
/// an overshoot only shortens an edge, which the tension-only projection leaves, as cloth buckles.
pub const RELAX_OMEGA: f32 = 1.8;

/// The solver constants above as WGSL source.
pub fn wgsl_constants() -> String {
    format!(
        "const FINITE_LIMIT: f32 = {FINITE_LIMIT:e};\nconst LAYER_REACH: f32 = {LAYER_REACH:e};\nconst EFFECTOR_REACH: f32 = {EFFECTOR_REACH:e};\nconst TETHER_SLACK: f32 = {TETHER_SLACK:e};\nconst GRIP_ZONE: f32 = {GRIP_ZONE:e};\nconst SELF_EXCLUDE: i32 = {SELF_EXCLUDE};\nconst DAMPING_MIN: f32 = {DAMPING_MIN:e};\nconst RELAX_OMEGA: f32 = {RELAX_OMEGA:e};\n"
    )
}

fn v3(p: [f32; 4]) -> Vec3 {
    Vec3::new(p[0], p[1], p[2])
}

/// Rest height of particle `p` above the table, m.
pub fn rest_height(prm: &InstanceParams, p: u32) -> f32 {
    prm.thickness + prm.roughness * cloth::texture01(p)
}

/// Damped, gravity-driven prediction of where a particle goes this substep.
pub fn predict(x: Vec3, v: Vec3, prm: &InstanceParams, dt: f32) -> Vec3 {
    let vd = v * (1.0 - prm.damping * dt) - Vec3::new(0.0, 0.0, prm.gravity * dt);
    x + vd * dt
}

/// Effector centre at time `t` (s) and whether it is still in play.
pub fn effector_at(prm: &InstanceParams, t: f32) -> (Vec3, bool) {
    let start = Vec2::new(prm.start_x, prm.start_y);
    let end = Vec2::new(prm.end_x, prm.end_y);
    let t1 = prm.t_descend;
    let t2 = t1 + prm.t_push;
    let t2d = t2 + prm.t_dwell;
    let t3 = t2d + prm.t_lift;
    if t <= t1 {
        let s = t / prm.t_descend;
        (start.extend(prm.hover_z + (prm.press_z - prm.hover_z) * s), true)
    } else if t <= t2 {
        let s = (t - t1) / prm.t_push;
        ((start + (end - start) * s).extend(prm.press_z), true)
    } else if t <= t2d {
        (end.extend(prm.press_z), true)
    } else if t <= t3 {
        let s = (t - t2d) / prm.t_lift;
        (end.extend(prm.press_z + (prm.hover_z - prm.press_z) * s), true)
    } else {
        (end.extend(prm.hover_z), false)
    }
}

/// Barycentric coordinates of the point of triangle (a, b, c) closest to `p` (Ericson, RTCD 5.1.5).
pub fn closest_barycentric(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return Vec3::new(0.0, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return Vec3::new(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return Vec3::new(0.0, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return Vec3::new(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Vec3::new(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    Vec3::new(1.0 - v - w, v, w)
}

/// Unit normal of the cloth at particle (i, j) from its row and column neighbours (one-sided at
/// the border), or `None` where the cloth is folded flat onto itself there.
pub fn surface_normal(q: &dyn Fn(u32) -> Vec3, i: i32, j: i32) -> Option<Vec3> {
    let n = GRID_N as i32;
    let at = |a: i32, b: i32| q((b.clamp(0, n - 1) * n + a.clamp(0, n - 1)) as u32);
    let u = at(i + 1, j) - at(i - 1, j);
    let v = at(i, j + 1) - at(i, j - 1);
    let c = u.cross(v);
    let l = c.length();
    (l > 1e-12).then(|| c / l)
}

/// How far particle `q` (start of substep `x`) intrudes into the layer of width `self_distance`
/// around particle `qo` (`xo`), measured along the normal `nrm`, and from which side (0: +normal,
/// 1: −normal). The side is the one the particle was on at the start of the substep, so a layer
/// cannot be pushed through. Only particles within [`LAYER_REACH`] sideways count: every point of
/// a layer has one of its particles that close, so layers keep an even distance instead of resting
/// on particle-sized bumps.
pub fn layer_intrusion(prm: &InstanceParams, nrm: Vec3, q: Vec3, x: Vec3, qo: Vec3, xo: Vec3) -> Option<(usize, f32)> {
    let d = q - qo;
    let h = d.dot(nrm);
    if (d - nrm * h).length() >= LAYER_REACH {
        return None;
    }
    let h0 = (x - xo).dot(nrm);
    let above = if h0 != 0.0 { h0 > 0.0 } else { h >= 0.0 };
    let depth = if above { prm.self_distance - h } else { prm.self_distance + h };
    (depth > 0.0).then_some((if above { 0 } else { 1 }, depth))
}

/// Long-range attachment to the pressed point (Kim et al. 2012): while the effector pushes (and
/// holds at the end), no
/// particle may be farther from the grip than it is from the gripped material point in the flat cloth (plus
/// [`TETHER_SLACK`]). A pinched cloth is inextensible, but one Gauss–Seidel sweep per substep
/// passes the pull on only a few cells a substep, and the cloth behind the effector would stretch. Returns the correction
/// for a particle (index `p`) currently at `q`.
pub fn tether(prm: &InstanceParams, p: u32, q: Vec3, t: f32) -> Vec3 {
    let t1 = prm.t_descend;
    if t <= t1 || t > t1 + prm.t_push + prm.t_dwell {
        return Vec3::ZERO;
    }
    let (c, _) = effector_at(prm, t);
    let anchor = Vec3::new(c.x, c.y, prm.thickness);
    let [rx, ry] = cloth::rest_xy(p % GRID_N, p / GRID_N);
    let reach = Vec2::new(rx - prm.grip_x, ry - prm.grip_y).length() + TETHER_SLACK;
    let d = q - anchor;
    let l = d.length();
    if l <= reach {
        return Vec3::ZERO;
    }
    d * ((reach - l) / l)
}

/// Wrapped self-collision hash cell of a position (as the GPU grid computes it).
pub fn hash_cell(x: Vec3) -> (i32, i32) {
    let cx = (x.x / HASH_CELL).floor() as i32;
    let cy = (x.y / HASH_CELL).floor() as i32;
    (cx.rem_euclid(HASH_DIM as i32), cy.rem_euclid(HASH_DIM as i32))
}

fn cells_adjacent(a: (i32, i32), b: (i32, i32)) -> bool {
    let near = |u: i32, v: i32| {
        let d = (u - v).rem_euclid(HASH_DIM as i32);
        d <= 1 || d == HASH_DIM as i32 - 1
    };
    near(a.0, b.0) && near(a.1, b.1)
}

/// Step 2: one edge's XPBD projection (a single iteration, so the multiplier starts at zero), with
/// stiffness-proportional damping (Macklin et al. 2016, eq. 26) against the motion since the start
/// of the substep. `q` holds the edge's ends now, `x` at the start of the substep and `x0` at the
/// start of the motion; `settling` is whether the effector has lifted clear. Returns the new ends.
pub fn project_edge(prm: &InstanceParams, kind: u32, q: [Vec3; 2], x: [Vec3; 2], x0: [Vec3; 2], settling: bool, dt: f32) -> [Vec3; 2] {
    let [pa, pb] = q;
    let d = pa - pb;
    let l = d.length();
    if l < 1e-9 {
        return q;
    }
    let rest = cloth::rest_length(kind);
    let mut c = l - rest;
    let mut compliance = match kind {
        0 => prm.stretch_compliance,
        1 => prm.shear_compliance,
        _ => prm.bend_compliance,
    };
    if kind < 2 && c < 0.0 {
        // Compressed stretch or shear edge: resisted only below the length it had when the motion
        // started, so a cloth crumpled before it is slack until pulled out to its rest length.
        // (Bending stays elastic: a fold left by an earlier motion still tends to open.)
        let slack = (x0[0] - x0[1]).length().min(rest);
        if l >= slack {
            return q;
        }
        c = l - slack;
        compliance = if settling { prm.settle_compression_compliance } else { prm.compression_compliance };
    }
    let alpha = compliance / (dt * dt);
    let w = prm.inv_mass;
    let n = d / l;
    let mut gamma = compliance * prm.constraint_damping / dt;
    let mut closing = 0.0;
    if gamma >= DAMPING_MIN {
        closing = n.dot((pa - x[0]) - (pb - x[1]));
    } else {
        gamma = 0.0;
    }
    let dlambda = (-c - gamma * closing) / ((1.0 + gamma) * (w + w) + alpha);
    let corr = n * (w * dlambda);
    [pa + corr, pb - corr]
}

/// Stretch relaxation of one finished cloth `x` (strain limiting at rest, after Provot 1995):
/// `iterations` Gauss–Seidel sweeps over the stretch passes, each structural edge longer than
/// its rest length projected back to it (over-relaxed by [`RELAX_OMEGA`]), shorter ones left
/// alone, never below the table. Why: one solver iteration a substep leaves stiff cotton a few
/// percent stretched where static friction holds the solver's small corrections (README, known
/// limitations); a cloth at rest would have let it go. Moves particles by well under a millimetre.
pub fn relax_stretch(prm: &InstanceParams, x: &mut [[f32; 4]], iterations: u32) {
    let passes = cloth::constraint_passes();
    let rest = cloth::rest_length(0);
    for _ in 0..iterations {
        for pass in passes.iter().filter(|p| p.kind == 0) {
            for &[a, b] in &pass.edges {
                let (pa, pb) = (v3(x[a as usize]), v3(x[b as usize]));
                let d = pa - pb;
                let l = d.length();
                let c = l - rest;
                if c > 0.0 {
                    let corr = d * (RELAX_OMEGA * 0.5 * c / l);
                    let (na, nb) = (pa - corr, pb + corr);
                    x[a as usize] = [na.x, na.y, na.z.max(rest_height(prm, a)), 1.0];
                    x[b as usize] = [nb.x, nb.y, nb.z.max(rest_height(prm, b)), 1.0];
                }
            }
        }
    }
}

/// Whether the effector has lifted clear of instance `prm` by the start of substep `step`: its
/// compression then turns soft (`settle_compression_compliance`).
pub fn settling(prm: &InstanceParams, step: u32, dt: f32) -> bool {
    step >= super::scenario::settle_step(prm, dt)
}

/// The particles whose layers particle `p` tests until the next grid rebuild
/// (sim_layers.wgsl's `gather_build`), before the capacity cut of [`layer_lists`]: those in the
/// 3×3 hash cells around its own (`cells`, each particle's at the rebuild) that are not within
/// SELF_EXCLUDE grid steps and lie less than one hash cell from it sideways at the start of the
/// rebuilding substep (`x`). In index order: the GPU's order is its atomics', which the gather's
/// max makes irrelevant unless a list overflows (then the two keep different candidates; the run
/// is flagged).
pub fn layer_candidates(x: &[[f32; 4]], cells: &[(i32, i32)], p: u32) -> Vec<u16> {
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let xi = x[p as usize];
    let mut list = Vec::new();
    for o in 0..PARTICLES {
        let (oi, oj) = ((o % GRID_N) as i32, (o / GRID_N) as i32);
        if (oi - i).abs() <= SELF_EXCLUDE && (oj - j).abs() <= SELF_EXCLUDE {
            continue;
        }
        if !cells_adjacent(cells[p as usize], cells[o as usize]) {
            continue;
        }
        let (dx, dy) = (xi[0] - x[o as usize][0], xi[1] - x[o as usize][1]);
        if dx * dx + dy * dy < LAYER_LIST_REACH_SQ {
            list.push(o as u16);
        }
    }
    list
}

/// Every particle's layer list for one instance at a grid rebuild (its positions `x`): its
/// [`layer_candidates`], at most LAYER_LIST_CAPACITY of them; and whether any had more.
pub fn layer_lists(x: &[[f32; 4]]) -> (Vec<Vec<u16>>, bool) {
    let cells: Vec<(i32, i32)> = x.iter().map(|&p| hash_cell(v3(p))).collect();
    let mut overflow = false;
    let lists = (0..PARTICLES)
        .map(|p| {
            let mut list = layer_candidates(x, &cells, p);
            overflow |= list.len() > cloth::LAYER_LIST_CAPACITY as usize;
            list.truncate(cloth::LAYER_LIST_CAPACITY as usize);
            list
        })
        .collect();
    (lists, overflow)
}

/// Steps 4–7: everything after the constraint passes, for one particle: the effector tether, layer
/// separation, table and effector contact, velocity. `x` holds the instance's positions at the
/// start of the substep, `q` its positions after the constraint passes, `candidates` the
/// particles whose layers it tests (its list from [`layer_lists`] at the latest grid rebuild); `step`
/// substeps are done.
pub fn collide_particle(prm: &InstanceParams, x: &[[f32; 4]], q: &[[f32; 4]], candidates: &[u16], p: u32, step: u32, dt: f32, collide: bool) -> ([f32; 4], [f32; 4]) {
    let s0 = settle_step(prm, dt);
    let qv = |k: u32| v3(q[k as usize]);
    let xi = v3(x[p as usize]);
    let qi = qv(p);
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let n = GRID_N as i32;
    let mut dx = Vec3::ZERO;

    // 4. Tether to the effector's grip while it pushes.
    dx += tether(prm, p, qi + dx, step_time(prm, s0, step + 1, dt));

    // 5. Layers: keep other layers of the cloth `self_distance` away along this particle's normal.
    // The normal serves only this pass and its friction: skipped on substeps without one.
    let nrm = if collide { surface_normal(&qv, i, j) } else { None };
    let mut lift = [0.0f32; 2]; // deepest intrusion from the +normal and the −normal side
    if let Some(nrm) = nrm {
        for &o in candidates {
            let o = o as u32;
            if let Some((side, depth)) = layer_intrusion(prm, nrm, qi, xi, qv(o), v3(x[o as usize])) {
                lift[side] = lift[side].max(depth);
            }
        }
    }
    let separation = lift[0] - lift[1];
    if let Some(nrm) = nrm {
        let relaxation = if settling(prm, step, dt) { prm.settle_relaxation } else { prm.relaxation };
        dx += nrm * (relaxation * separation);
    }

    let mut pn = qi + dx;

    // 6. Table.
    let r = rest_height(prm, p);
    if pn.z < r {
        let depth = r - pn.z;
        pn.z = r;
        let slip = Vec2::new(pn.x - xi.x, pn.y - xi.y);
        let sl = slip.length();
        if sl < prm.table_mu_s * depth {
            pn.x = xi.x;
            pn.y = xi.y;
        } else if sl > 0.0 {
            let k = (prm.table_mu_k * depth / sl).min(1.0);
            pn.x -= slip.x * k;
            pn.y -= slip.y * k;
        }
    }

    // 7. Effector, against the (up to six) triangles that contain this particle.
    let (c0, _) = effector_at(prm, step_time(prm, s0, step, dt));
    let (c1, active) = effector_at(prm, step_time(prm, s0, step + 1, dt));
    // The particles the GPU's `collide` queues for its `effector` kernel.
    let near_effector = active && (qi - c1).length() < EFFECTOR_REACH;
    if near_effector {
        let mut push = Vec3::ZERO;
        let mut count = 0u32;
        let mut grip = 0.0f32;
        for cj in (j - 1)..=j {
            for ci in (i - 1)..=i {
                if ci < 0 || cj < 0 || ci >= n - 1 || cj >= n - 1 {
                    continue;
                }
                let a = (cj * n + ci) as u32;
                let b = a + 1;
                let c = a + GRID_N + 1;
                let d = a + GRID_N;
                for tri in [[a, b, c], [a, c, d]] {
                    let Some(slot) = tri.iter().position(|&t| t == p) else { continue };
                    let (pa, pb, pc) = (qv(tri[0]), qv(tri[1]), qv(tri[2]));
                    let bary = closest_barycentric(c1, pa, pb, pc);
                    let near = pa * bary.x + pb * bary.y + pc * bary.z;
                    let diff = near - c1;
                    let dist = diff.length();
                    // Touching: within the effector's radius plus the cloth's half thickness. Pushed
                    // aside only past the squeezed thickness, so a pressed cloth is not squirted out
                    // sideways; the squeeze is what the friction grips with.
                    let touch = EFFECTOR_RADIUS + prm.thickness - dist;
                    if touch > 0.0 && dist > 1e-9 {
                        grip = grip.max(touch);
                        count += 1;
                        let pen = touch - prm.press_depth;
                        if pen > 0.0 {
                            push += diff * (pen * bary[slot] / (dist * bary.dot(bary)));
                        }
                    }
                }
            }
        }
        if count > 0 {
            pn += push / count as f32;
            // Friction in the table's plane (the effector presses the cloth onto the table), with
            // the contact's depth as its budget: every vertex of a pressed triangle is held.
            let mut rel = (pn - xi) - (c1 - c0);
            rel.z = 0.0;
            let rl = rel.length();
            if rl < prm.effector_mu_s * grip {
                pn -= rel;
            } else if rl > 0.0 {
                pn -= rel * (prm.effector_mu_k * grip / rl).min(1.0);
            }
        }
    }

    // Friction against the layer this particle rests on (taken as still), as on the table.
    if let (Some(nrm), true) = (nrm, separation != 0.0) {
        let mut slip = pn - xi;
        slip -= nrm * slip.dot(nrm);
        let sl = slip.length();
        let budget = prm.self_friction * prm.relaxation * separation.abs();
        if sl < budget {
            pn -= slip;
        } else if sl > 0.0 {
            pn -= slip * (budget / sl);
        }
    }

    // Near the effector: never deeper in the sphere than the pressed particle under it, whatever
    // the triangles and the layers did (where a crumple wraps the sphere the triangles' pushes
    // cancel, and layer friction holds the particle where it was).
    if near_effector {
        let out = pn - c1;
        let ol = out.length();
        let floor_dist = EFFECTOR_RADIUS + prm.thickness - prm.press_depth;
        if ol < floor_dist && ol > 1e-9 {
            pn += out * ((floor_dist - ol) / ol);
        }
    }

    // Never below the table (the effector may have pressed it there).
    pn.z = pn.z.max(r);
    let vn = (pn - xi) / step_dt(prm, s0, step, dt);
    ([pn.x, pn.y, pn.z, 1.0], [vn.x, vn.y, vn.z, 0.0])
}

/// What a check measures over one instance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckStats {
    pub non_finite: bool,
    pub max_speed: f32,
    pub max_strain: f32,
    pub max_strain_off_grip: f32,
    pub max_ground_penetration: f32,
    pub max_effector_penetration: f32,
}

fn is_finite_vec(p: [f32; 4]) -> bool {
    p.iter().all(|c| c.is_finite() && c.abs() < FINITE_LIMIT)
}

/// Measures one instance after `step` substeps (mirrors `check` in `shaders/sim_check.wgsl`).
/// `anchor` holds its positions at the previous check, `elapsed` the time since then, s.
pub fn check_stats(prm: &InstanceParams, x: &[[f32; 4]], v: &[[f32; 4]], anchor: &[[f32; 4]], elapsed: f32, step: u32, dt: f32) -> CheckStats {
    let mut s = CheckStats::default();
    let (c, active) = effector_at(prm, step_time(prm, settle_step(prm, dt), step, dt));
    for p in 0..PARTICLES {
        let (xp, vp) = (x[p as usize], v[p as usize]);
        if !is_finite_vec(xp) || !is_finite_vec(vp) {
            s.non_finite = true;
            continue;
        }
        let xi = v3(xp);
        s.max_speed = s.max_speed.max((xi - v3(anchor[p as usize])).length() / elapsed);
        let (i, j) = (p % GRID_N, p / GRID_N);
        let at_grip = |y: Vec3| active && ((xi - c).length() < GRIP_ZONE || (y - c).length() < GRIP_ZONE);
        for (more, o) in [(i + 1 < GRID_N, p + 1), (j + 1 < GRID_N, p + GRID_N)] {
            if more {
                let y = v3(x[o as usize]);
                let strain = (xi - y).length() / cloth::CELL - 1.0;
                s.max_strain = s.max_strain.max(strain);
                if !at_grip(y) {
                    s.max_strain_off_grip = s.max_strain_off_grip.max(strain);
                }
            }
        }
        s.max_ground_penetration = s.max_ground_penetration.max(rest_height(prm, p) - xi.z);
        if active {
            s.max_effector_penetration = s.max_effector_penetration.max(EFFECTOR_RADIUS + prm.thickness - (xi - c).length());
        }
    }
    s
}

/// Folds a check into the instance's state and decides whether it is done (mirrors the GPU).
pub fn apply_check(prm: &InstanceParams, st: &mut InstanceState, s: &CheckStats, step: u32, dt: f32) {
    if st.done != 0 {
        return;
    }
    st.max_speed = s.max_speed;
    st.last_check_step = step;
    st.max_strain = st.max_strain.max(s.max_strain);
    st.max_strain_off_grip = st.max_strain_off_grip.max(s.max_strain_off_grip);
    st.max_ground_penetration = st.max_ground_penetration.max(s.max_ground_penetration);
    st.max_effector_penetration = st.max_effector_penetration.max(s.max_effector_penetration);
    let t = step_time(prm, settle_step(prm, dt), step, dt);
    let t_settle = super::scenario::settle_start(prm);
    if s.non_finite {
        st.non_finite = 1;
        st.done = 1;
    } else if t >= t_settle && s.max_speed < prm.settle_speed {
        st.done = 1;
        st.settled = 1;
    } else if t >= t_settle + prm.t_settle_max {
        st.done = 1;
    }
    if st.done != 0 {
        st.done_step = step;
    }
}

/// A batch simulated serially on the CPU.
pub struct CpuBatch {
    pub params: Vec<InstanceParams>,
    pub positions: Vec<[f32; 4]>,
    pub velocities: Vec<[f32; 4]>,
    /// Positions at each instance's latest check (the settle test's reference).
    pub anchors: Vec<[f32; 4]>,
    /// Positions at the start of the motion (compression is measured against them).
    pub start: Vec<[f32; 4]>,
    pub states: Vec<InstanceState>,
    /// Each particle's layer list ([`layer_lists`]) at the latest grid rebuild
    /// (`SimConfig::rebuilds_grid`): its layer tests until the next.
    pub layer_lists: Vec<Vec<u16>>,
    /// Per instance, whether a layer list ever had more candidates than room (reported at the
    /// next check as `hash_overflow`, as the GPU does).
    pub list_overflow: Vec<bool>,
    pub step: u32,
}

impl CpuBatch {
    pub fn new(params: Vec<InstanceParams>) -> Self {
        let positions = params.iter().flat_map(super::initial_positions).collect();
        Self::with_positions(params, positions)
    }

    /// A batch starting from given positions (`PARTICLES` per instance) at rest.
    pub fn with_positions(params: Vec<InstanceParams>, positions: Vec<[f32; 4]>) -> Self {
        let velocities = vec![[0.0; 4]; params.len() * PARTICLES as usize];
        let states = vec![InstanceState::default(); params.len()];
        // Substep 0 rebuilds them (as the GPU, whose lists start empty).
        let layer_lists = vec![Vec::new(); positions.len()];
        let list_overflow = vec![false; params.len()];
        Self { params, anchors: positions.clone(), start: positions.clone(), positions, velocities, states, layer_lists, list_overflow, step: 0 }
    }

    /// Advances every unfinished instance by one substep (`cfg.iterations` sweeps over the
    /// constraint passes; layers if `collide`), then checks if `check` is true, relaxing the
    /// stretch of the instances the check finds done (`cfg.relax_iterations` sweeps).
    pub fn substep(&mut self, cfg: &SimConfig, check: bool, collide: bool) {
        let (dt, iterations) = (cfg.dt, cfg.iterations);
        let np = PARTICLES as usize;
        let passes = cloth::constraint_passes();
        let mut nx = self.positions.clone();
        let mut nv = self.velocities.clone();
        let rebuild = collide && cfg.rebuilds_grid(self.step);
        for (k, prm) in self.params.iter().enumerate() {
            if self.states[k].done != 0 {
                continue;
            }
            let range = k * np..(k + 1) * np;
            if rebuild {
                let (lists, overflow) = layer_lists(&self.positions[range.clone()]);
                for (slot, list) in self.layer_lists[range.clone()].iter_mut().zip(lists) {
                    *slot = list;
                }
                self.list_overflow[k] |= overflow;
            }
            let (x, v, x0) = (&self.positions[range.clone()], &self.velocities[range.clone()], &self.start[range.clone()]);
            let s0 = settle_step(prm, dt);
            let settling = self.step >= s0;
            // This substep's length, s (`dt` is the motion's).
            let h = step_dt(prm, s0, self.step, dt);
            // 1. Predict.
            let mut q: Vec<[f32; 4]> = x
                .iter()
                .zip(v)
                .map(|(a, b)| {
                    let p = predict(v3(*a), v3(*b), prm, h);
                    [p.x, p.y, p.z, 1.0]
                })
                .collect();
            // 2. Constraint passes, Gauss–Seidel from pass to pass.
            for pass in (0..iterations).flat_map(|_| passes.iter()) {
                for &[a, b] in &pass.edges {
                    let (a, b) = (a as usize, b as usize);
                    let [pa, pb] = project_edge(prm, pass.kind, [v3(q[a]), v3(q[b])], [v3(x[a]), v3(x[b])], [v3(x0[a]), v3(x0[b])], settling, h);
                    q[a] = [pa.x, pa.y, pa.z, 1.0];
                    q[b] = [pb.x, pb.y, pb.z, 1.0];
                }
            }
            // 4–7. Contacts.
            for p in 0..PARTICLES {
                let (a, b) = collide_particle(prm, x, &q, &self.layer_lists[k * np + p as usize], p, self.step, dt, collide);
                nx[k * np + p as usize] = a;
                nv[k * np + p as usize] = b;
            }
        }
        self.positions = nx;
        self.velocities = nv;
        self.step += 1;
        if check {
            for (k, prm) in self.params.iter().enumerate() {
                if self.states[k].done != 0 {
                    continue;
                }
                let range = k * np..(k + 1) * np;
                let s0 = settle_step(prm, dt);
                let elapsed = step_time(prm, s0, self.step, dt) - step_time(prm, s0, self.states[k].last_check_step, dt);
                let s = check_stats(prm, &self.positions[range.clone()], &self.velocities[range.clone()], &self.anchors[range.clone()], elapsed, self.step, dt);
                apply_check(prm, &mut self.states[k], &s, self.step, dt);
                if self.list_overflow[k] {
                    self.states[k].hash_overflow = 1;
                }
                if self.states[k].done != 0 {
                    relax_stretch(prm, &mut self.positions[range.clone()], cfg.relax_iterations);
                }
                self.anchors[range.clone()].copy_from_slice(&self.positions[range]);
            }
        }
    }

    pub fn all_done(&self) -> bool {
        self.states.iter().all(|s| s.done != 0)
    }

    /// Steps on the GPU's schedule (checks every `check_interval`, layers as `cfg.collides` says)
    /// until every instance is done or `max_steps` substeps have run.
    pub fn run_to_end(&mut self, cfg: &SimConfig, max_steps: u32) {
        self.run_to_end_watching(cfg, max_steps, &mut |_| {});
    }

    /// [`Self::run_to_end`], calling `watch` after every substep (diagnostics, frames).
    pub fn run_to_end_watching(&mut self, cfg: &SimConfig, max_steps: u32, watch: &mut dyn FnMut(&Self)) {
        while self.step < max_steps {
            let check = (self.step + 1).is_multiple_of(cfg.check_interval);
            self.substep(cfg, check, cfg.collides(self.step));
            watch(self);
            // The GPU looks at the done flags once per submission; stopping in between changes
            // nothing because done instances no longer move.
            if check && self.all_done() {
                break;
            }
        }
    }
}

/// Simulates a batch on the CPU exactly as [`super::gpu::Simulator::run`] does on the GPU.
/// With `limit`, stops after that many substeps.
pub fn run(cfg: &SimConfig, params: &[InstanceParams], limit: Option<u32>) -> crate::Result<super::SimOutput> {
    cfg.validate()?;
    let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
    let mut batch = CpuBatch::new(params.to_vec());
    batch.run_to_end(cfg, max_steps);
    Ok(super::SimOutput { positions: batch.positions, states: batch.states, substeps: batch.step })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settle test reads displacement since the previous check, not the last velocity.
    #[test]
    fn settle_speed_is_displacement_over_the_check_interval() {
        let cfg = SimConfig::default();
        let (_, params) = cfg.reference_batch(1, 0..1);
        let prm = &params[0];
        let x = super::super::initial_positions(prm);
        let fast = vec![[0.5, 0.0, 0.0, 0.0]; x.len()];
        // Just after the lift, well before the settle cap.
        let dt = cfg.dt;
        let step = (super::super::scenario::settle_start(prm) / dt) as u32 + 16;
        // Jittering in place: fast velocities, no displacement since the last check.
        let still = check_stats(prm, &x, &fast, &x, 8.0 * dt, step, dt);
        assert_eq!(still.max_speed, 0.0);
        // One particle 2 mm away from where it was 8 ms ago: 0.25 m/s.
        let mut moved = x.clone();
        moved[100][1] += 0.002;
        let s = check_stats(prm, &moved, &fast, &x, 8.0 * dt, step, dt);
        assert!((s.max_speed - 0.25).abs() < 1e-3, "{}", s.max_speed);
        // Past the lift, the first decides "settled", the second does not.
        let mut st = InstanceState::default();
        apply_check(prm, &mut st, &still, step, dt);
        assert_eq!((st.done, st.settled, st.last_check_step), (1, 1, step));
        let mut st = InstanceState::default();
        apply_check(prm, &mut st, &s, step, dt);
        assert_eq!((st.done, st.settled, st.last_check_step), (0, 0, step));
    }

    /// Edges with an end within GRIP_ZONE of the effector count in `max_strain` only; edges
    /// elsewhere in both, and once the effector has lifted every edge is off the grip.
    #[test]
    fn strain_at_the_grip_is_told_apart() {
        let cfg = SimConfig::default();
        let (_, params) = cfg.reference_batch(1, 0..1);
        let prm = &params[0];
        let dt = cfg.dt;
        let x = super::super::initial_positions(prm);
        // Halfway through the push.
        let step = ((prm.t_descend + 0.5 * prm.t_push) / dt) as u32;
        let (c, active) = effector_at(prm, step_time(prm, settle_step(prm, dt), step, dt));
        assert!(active);
        let nearest = (0..PARTICLES).min_by(|&a, &b| (v3(x[a as usize]) - c).length().total_cmp(&(v3(x[b as usize]) - c).length())).unwrap();
        let mut at_grip = x.clone();
        at_grip[nearest as usize][0] += 0.002;
        let s = check_stats(prm, &at_grip, &x, &x, 8.0 * dt, step, dt);
        assert!(s.max_strain > 0.4 && s.max_strain_off_grip < 1e-3, "{s:?}");
        let mut far = at_grip.clone();
        far[PARTICLES as usize - 1][0] += 0.001;
        let s = check_stats(prm, &far, &x, &x, 8.0 * dt, step, dt);
        assert!(s.max_strain > 0.4 && (s.max_strain_off_grip - 0.25).abs() < 1e-3, "{s:?}");
        let lifted = (super::super::scenario::settle_start(prm) / dt) as u32 + 16;
        let s = check_stats(prm, &at_grip, &x, &x, 8.0 * dt, lifted, dt);
        assert_eq!(s.max_strain, s.max_strain_off_grip);
    }
}
