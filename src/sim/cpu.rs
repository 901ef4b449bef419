//! The CPU reference: a plain, serial implementation of exactly the step the shaders run
//! (`shaders/sim_solve.wgsl`, `shaders/sim_check.wgsl`). The tests hold the GPU to it.
//!
//! One substep, per particle, reading only the previous substep's state (a Jacobi gather, so the
//! order of particles does not matter and the GPU can run them all at once):
//! 1. predict: damp the velocity, add gravity, move;
//! 2. XPBD distance constraints of the 12-neighbour stencil (stretch, shear, bending), relaxed;
//! 3. self-collision against non-adjacent particles of the same cloth closer than `self_distance`,
//!    summed in fixed point so the sum does not depend on the order the hash grid lists them in;
//! 4. table contact with Coulomb friction (static: undo the slip; kinetic: shorten it);
//! 5. effector contact against the incident triangles, with friction relative to the effector;
//! 6. never below the table; velocity from the position change.

use super::layout::{InstanceParams, InstanceState};
use super::SimConfig;
use crate::cloth::{self, EFFECTOR_RADIUS, GRID_N, HASH_CELL, HASH_DIM, PARTICLES, STENCIL};
use glam::{Vec2, Vec3};

/// Fixed-point scale of self-collision corrections: 1 unit = 1 nm, so ±2 m fit an i32.
pub const FIXED_SCALE: f32 = 1.0e9;

/// Particles at a check farther than this from a finite number are flagged non-finite, m.
pub const FINITE_LIMIT: f32 = 1.0e6;

/// Particles farther than this from the effector's centre cannot belong to a triangle it touches:
/// its radius, the contact thickness allowance (≤ 2 mm) and a cell diagonal, m.
pub const EFFECTOR_REACH: f32 = EFFECTOR_RADIUS + 0.002 + 1.5 * cloth::CELL;

/// Share of the relaxation given to the buckling correction.
pub const BUCKLE_WEIGHT: f32 = 0.2;

/// Compression of a row's chord below which it stays in plane (small compressions are taken up
/// by the stretch constraints; only real pushes buckle).
pub const BUCKLE_STRAIN: f32 = 0.03;

/// The solver constants above as WGSL source.
pub fn wgsl_constants() -> String {
    format!(
        "const FIXED_SCALE: f32 = {FIXED_SCALE:e};\nconst FINITE_LIMIT: f32 = {FINITE_LIMIT:e};\nconst BUCKLE_WEIGHT: f32 = {BUCKLE_WEIGHT:e};\nconst BUCKLE_STRAIN: f32 = {BUCKLE_STRAIN:e};\nconst EFFECTOR_REACH: f32 = {EFFECTOR_REACH:e};\n"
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
    let t3 = t2 + prm.t_lift;
    if t <= t1 {
        let s = t / prm.t_descend;
        (start.extend(prm.hover_z + (prm.press_z - prm.hover_z) * s), true)
    } else if t <= t2 {
        let s = (t - t1) / prm.t_push;
        ((start + (end - start) * s).extend(prm.press_z), true)
    } else if t <= t3 {
        let s = (t - t2) / prm.t_lift;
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

/// The buckling correction of a particle at `p` between its row (or column) neighbours `a`, `b`.
///
/// Cloth is nearly inextensible, so a compressed row must leave its chord. A Jacobi gather cannot
/// find that escape by itself: for three particles in line the two stretch corrections of the
/// middle one cancel exactly. While the particle is still nearly in line with a chord compressed
/// by more than [`BUCKLE_STRAIN`], this moves it towards the circle of positions that keep both
/// its edges at rest length, upward (the table is below); once it is bent, it does nothing.
pub fn buckle(p: Vec3, a: Vec3, b: Vec3) -> Vec3 {
    let c = b - a;
    let d = c.length();
    if d >= 2.0 * cloth::CELL * (1.0 - BUCKLE_STRAIN) || d < 1e-9 {
        return Vec3::ZERO;
    }
    let ch = c / d;
    let o = p - (a + b) * 0.5;
    let perp = o - ch * o.dot(ch);
    let h = (cloth::CELL * cloth::CELL - 0.25 * d * d).sqrt();
    let pl = perp.length();
    if pl > 0.25 * h {
        // Already bent: stretch, bending and gravity take it from here.
        return Vec3::ZERO;
    }
    let up = Vec3::Z - ch * ch.z;
    let ul = up.length();
    if ul < 1e-6 {
        return Vec3::ZERO;
    }
    let dir = up / ul;
    dir * h - perp
}

/// Wrapped self-collision hash cell of a position (as the GPU grid computes it).
pub fn hash_cell(x: Vec3) -> (i32, i32) {
    let cx = (x.x / HASH_CELL).floor() as i32;
    let cy = (x.y / HASH_CELL).floor() as i32;
    (cx & (HASH_DIM as i32 - 1), cy & (HASH_DIM as i32 - 1))
}

fn cells_adjacent(a: (i32, i32), b: (i32, i32)) -> bool {
    let near = |u: i32, v: i32| {
        let d = (u - v).rem_euclid(HASH_DIM as i32);
        d <= 1 || d == HASH_DIM as i32 - 1
    };
    near(a.0, b.0) && near(a.1, b.1)
}

/// One substep of one particle. `x`, `v` are the instance's positions and velocities at the start
/// of the substep; `step` is the number of substeps already done.
pub fn solve_particle(prm: &InstanceParams, x: &[[f32; 4]], v: &[[f32; 4]], p: u32, step: u32, dt: f32, collide: bool) -> ([f32; 4], [f32; 4]) {
    let pred = |q: u32| predict(v3(x[q as usize]), v3(v[q as usize]), prm, dt);
    let xi = v3(x[p as usize]);
    let pi = pred(p);
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let w = prm.inv_mass;
    let n = GRID_N as i32;

    // 2. Distance constraints.
    let mut dx = Vec3::ZERO;
    for &(di, dj, kind) in STENCIL.iter() {
        let (ni, nj) = (i + di, j + dj);
        if ni < 0 || nj < 0 || ni >= n || nj >= n {
            continue;
        }
        let d = pi - pred((nj * n + ni) as u32);
        let l = d.length();
        if l < 1e-9 {
            continue;
        }
        let compliance = match kind {
            0 => prm.stretch_compliance,
            1 => prm.shear_compliance,
            _ => prm.bend_compliance,
        };
        let alpha = compliance / (dt * dt);
        let lambda = -(l - cloth::rest_length(kind)) / (w + w + alpha);
        dx += d * (prm.relaxation * w * lambda / l);
    }

    // 2b. Buckling: a compressed row or column escapes out of its chord's line (see `buckle`).
    for (di, dj) in [(1, 0), (0, 1)] {
        let (ai, aj, bi, bj) = (i - di, j - dj, i + di, j + dj);
        if ai < 0 || aj < 0 || bi >= n || bj >= n {
            continue;
        }
        dx += buckle(pi, pred((aj * n + ai) as u32), pred((bj * n + bi) as u32)) * (prm.relaxation * BUCKLE_WEIGHT);
    }

    // 3. Self-collision, in fixed point.
    let home = hash_cell(xi);
    let mut acc = [0i32; 3];
    for q in (0..PARTICLES).filter(|_| collide) {
        let (qi, qj) = ((q % GRID_N) as i32, (q / GRID_N) as i32);
        if (qi - i).abs() <= 1 && (qj - j).abs() <= 1 {
            continue;
        }
        if !cells_adjacent(home, hash_cell(v3(x[q as usize]))) {
            continue;
        }
        let d = pi - pred(q);
        let l = d.length();
        if l >= prm.self_distance || l < 1e-9 {
            continue;
        }
        let c = d * (0.5 * prm.relaxation * (prm.self_distance - l) / l);
        for k in 0..3 {
            acc[k] = acc[k].wrapping_add((c[k] * FIXED_SCALE + 0.5).floor() as i32);
        }
    }
    dx += Vec3::new(acc[0] as f32, acc[1] as f32, acc[2] as f32) / FIXED_SCALE;

    let mut pn = pi + dx;

    // 4. Table.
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

    // 5. Effector, against the (up to six) triangles that contain this particle.
    let (c0, _) = effector_at(prm, step as f32 * dt);
    let (c1, active) = effector_at(prm, (step + 1) as f32 * dt);
    if active && (pi - c1).length() < EFFECTOR_REACH {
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
                    let pa = pred(tri[0]);
                    let pb = pred(tri[1]);
                    let pc = pred(tri[2]);
                    let bary = closest_barycentric(c1, pa, pb, pc);
                    let q = pa * bary.x + pb * bary.y + pc * bary.z;
                    let diff = q - c1;
                    let dist = diff.length();
                    let pen = EFFECTOR_RADIUS + prm.thickness - dist;
                    if pen > 0.0 && dist > 1e-9 {
                        push += diff * (pen * bary[slot] / (dist * bary.dot(bary)));
                        count += 1;
                        grip = grip.max(pen);
                    }
                }
            }
        }
        if count > 0 {
            let corr = push / count as f32;
            let dn = corr.length();
            pn += corr;
            if dn > 0.0 {
                let nrm = corr / dn;
                let mut rel = (pn - xi) - (c1 - c0);
                rel -= nrm * rel.dot(nrm);
                let rl = rel.length();
                // The friction budget is the contact's depth: every vertex of a pressed triangle is
                // held, not just the one nearest the effector.
                if rl < prm.effector_mu_s * grip {
                    pn -= rel;
                } else if rl > 0.0 {
                    pn -= rel * (prm.effector_mu_k * grip / rl).min(1.0);
                }
            }
        }
    }

    // 6. Never below the table (the effector may have pressed it there).
    pn.z = pn.z.max(r);
    let vn = (pn - xi) / dt;
    ([pn.x, pn.y, pn.z, 1.0], [vn.x, vn.y, vn.z, 0.0])
}

/// What a check measures over one instance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckStats {
    pub non_finite: bool,
    pub max_speed: f32,
    pub max_strain: f32,
    pub max_ground_penetration: f32,
    pub max_effector_penetration: f32,
}

fn is_finite_vec(p: [f32; 4]) -> bool {
    p.iter().all(|c| c.is_finite() && c.abs() < FINITE_LIMIT)
}

/// Measures one instance after `step` substeps (mirrors `check` in `shaders/sim_check.wgsl`).
pub fn check_stats(prm: &InstanceParams, x: &[[f32; 4]], v: &[[f32; 4]], step: u32, dt: f32) -> CheckStats {
    let mut s = CheckStats::default();
    let (c, active) = effector_at(prm, step as f32 * dt);
    for p in 0..PARTICLES {
        let (xp, vp) = (x[p as usize], v[p as usize]);
        if !is_finite_vec(xp) || !is_finite_vec(vp) {
            s.non_finite = true;
            continue;
        }
        let xi = v3(xp);
        s.max_speed = s.max_speed.max(v3(vp).length());
        let (i, j) = (p % GRID_N, p / GRID_N);
        if i + 1 < GRID_N {
            s.max_strain = s.max_strain.max(((xi - v3(x[p as usize + 1])).length() / cloth::CELL - 1.0).abs());
        }
        if j + 1 < GRID_N {
            s.max_strain = s.max_strain.max(((xi - v3(x[(p + GRID_N) as usize])).length() / cloth::CELL - 1.0).abs());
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
    st.max_strain = st.max_strain.max(s.max_strain);
    st.max_ground_penetration = st.max_ground_penetration.max(s.max_ground_penetration);
    st.max_effector_penetration = st.max_effector_penetration.max(s.max_effector_penetration);
    let t = step as f32 * dt;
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
    pub states: Vec<InstanceState>,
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
        Self { params, positions, velocities, states, step: 0 }
    }

    /// Advances every unfinished instance by one substep, then checks if `check` is true.
    pub fn substep(&mut self, dt: f32, check: bool, collide: bool) {
        let np = PARTICLES as usize;
        let mut nx = self.positions.clone();
        let mut nv = self.velocities.clone();
        for (k, prm) in self.params.iter().enumerate() {
            if self.states[k].done != 0 {
                continue;
            }
            let range = k * np..(k + 1) * np;
            let (x, v) = (&self.positions[range.clone()], &self.velocities[range.clone()]);
            for p in 0..PARTICLES {
                let (a, b) = solve_particle(prm, x, v, p, self.step, dt, collide);
                nx[k * np + p as usize] = a;
                nv[k * np + p as usize] = b;
            }
        }
        self.positions = nx;
        self.velocities = nv;
        self.step += 1;
        if check {
            for (k, prm) in self.params.iter().enumerate() {
                let range = k * np..(k + 1) * np;
                let s = check_stats(prm, &self.positions[range.clone()], &self.velocities[range], self.step, dt);
                apply_check(prm, &mut self.states[k], &s, self.step, dt);
            }
        }
    }

    pub fn all_done(&self) -> bool {
        self.states.iter().all(|s| s.done != 0)
    }
}

/// Simulates a batch on the CPU exactly as [`super::gpu::Simulator::run`] does on the GPU.
/// With `limit`, stops after that many substeps.
pub fn run(cfg: &SimConfig, params: &[InstanceParams], limit: Option<u32>) -> crate::Result<super::SimOutput> {
    cfg.validate()?;
    let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
    let mut batch = CpuBatch::new(params.to_vec());
    while batch.step < max_steps {
        let check = (batch.step + 1) % cfg.check_interval == 0;
        batch.substep(cfg.dt, check, cfg.collides(batch.step));
        // The GPU looks at the done flags once per submission; stopping in between changes nothing
        // because done instances no longer move.
        if check && batch.all_done() {
            break;
        }
    }
    Ok(super::SimOutput { positions: batch.positions, states: batch.states, substeps: batch.step })
}
