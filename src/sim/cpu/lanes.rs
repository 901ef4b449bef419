//! Step 2 across cloths: [`LANES`] cloths' constraint passes at once, one cloth per SIMD lane.
//!
//! Every cloth is the same 26×26 grid with the same edges in the same passes, so one edge of eight
//! cloths is eight independent copies of [`super::project_edge`]: stored as structure of arrays (a
//! particle's x of all lanes side by side), the loop over lanes below compiles to 8-wide AVX2
//! instructions. Each lane does exactly the operations of the scalar edge, in its order (branches
//! become selects; rustc never fuses a multiply and an add), and IEEE arithmetic is the same lane
//! by lane, so every bit equals the scalar reference's (`lanes_equal_the_serial_reference`).
//! Step 1 and steps 4–7 of particles that test layers or are near the effector stay scalar per
//! cloth; the other particles' steps 4–7 run in lanes too ([`plain_particle`]).
//!
//! A lane whose cloth is done takes the next cloth at once, so lanes do not idle while a slow
//! cloth settles; [`LaneUse`] counts how full the lanes were.

use super::{
    collide_particle, compression_compliance, edge_compliance, edge_damping, pass_rest, predict, rest_height,
    slack_floor, start_slack, tether_reach, v3, Clock, CpuBatch,
};
use crate::cloth::{self, PARTICLES};
use crate::sim::layout::InstanceParams;
use crate::sim::SimConfig;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Cloths stepped together: one AVX2 vector of f32.
pub const LANES: usize = 8;

type Lane = [f32; LANES];

/// Which instructions step the lanes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX2 where the CPU has it (checked at run time), else [`Isa::Portable`].
    Detect,
    /// The same code built for the target's baseline (SSE2 on x86-64).
    Portable,
}

/// How full the lanes were: lane-substeps that stepped a cloth, out of all lane-substeps run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LaneUse {
    pub busy: u64,
    pub total: u64,
}

impl LaneUse {
    pub fn add(&mut self, other: LaneUse) {
        self.busy += other.busy;
        self.total += other.total;
    }

    /// Share of lane-substeps that stepped a cloth (1 when none ran).
    pub fn occupancy(&self) -> f64 {
        match self.total {
            0 => 1.0,
            t => self.busy as f64 / t as f64,
        }
    }
}

/// Per pass and lane, what the edge needs of its cloth this substep (the scalar edge computes
/// the same values from `prm` and the clock's `settling` and `h` with the same operations).
#[derive(Clone, Copy, Default)]
struct PassLanes {
    rest: Lane,
    w: Lane,
    /// Elastic: `compliance / dt²`, and the damping `compliance × constraint_damping / dt` when it
    /// reaches DAMPING_MIN (else 0, and the closing speed is not used).
    alpha: Lane,
    gamma: Lane,
    damped: [u32; LANES],
    /// The same for a compressed stretch or shear edge, and the floor of its slack.
    alpha_c: Lane,
    gamma_c: Lane,
    damped_c: [u32; LANES],
    floor: Lane,
}

fn pass_lanes(clocks: &[Option<(&InstanceParams, Clock)>; LANES], pass: &cloth::ConstraintPass) -> PassLanes {
    let mut c = PassLanes::default();
    for (l, lane) in clocks.iter().enumerate() {
        let Some((prm, Clock { settling, h: dt, .. })) = *lane else { continue };
        let rest = pass_rest(prm, pass);
        let (compliance, compressed) = (edge_compliance(prm, pass.kind), compression_compliance(prm, settling));
        let damping = |k: f32| match edge_damping(prm, k, dt) {
            Some(g) => (u32::MAX, g),
            None => (0, 0.0),
        };
        c.rest[l] = rest;
        c.w[l] = prm.inv_mass;
        c.alpha[l] = compliance / (dt * dt);
        (c.damped[l], c.gamma[l]) = damping(compliance);
        c.alpha_c[l] = compressed / (dt * dt);
        (c.damped_c[l], c.gamma_c[l]) = damping(compressed);
        c.floor[l] = slack_floor(rest, settling);
    }
    c
}

/// Eight lanes of f32 with lane-by-lane IEEE operations: each is a loop of eight, which LLVM
/// turns into one vector instruction. Masks are all-ones or zero per lane, so a select is exact.
#[derive(Clone, Copy)]
struct F8(Lane);
#[derive(Clone, Copy)]
struct M8([u32; LANES]);

macro_rules! lanewise {
    ($trait:ident, $f:ident, $op:tt) => {
        impl std::ops::$trait for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                F8(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl std::ops::Neg for F8 {
    type Output = F8;
    #[inline(always)]
    fn neg(self) -> F8 {
        self.map(|v| -v)
    }
}

impl F8 {
    #[inline(always)]
    fn splat(v: f32) -> F8 {
        F8([v; LANES])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f32) -> f32) -> F8 {
        F8(self.0.map(f))
    }
    #[inline(always)]
    fn cmp(self, o: F8, f: impl Fn(f32, f32) -> bool) -> M8 {
        M8(std::array::from_fn(|l| if f(self.0[l], o.0[l]) { u32::MAX } else { 0 }))
    }
    #[inline(always)]
    fn max(self, o: F8) -> F8 {
        F8(std::array::from_fn(|l| self.0[l].max(o.0[l])))
    }
    #[inline(always)]
    fn min(self, o: F8) -> F8 {
        F8(std::array::from_fn(|l| self.0[l].min(o.0[l])))
    }
    #[inline(always)]
    fn sqrt(self) -> F8 {
        self.map(f32::sqrt)
    }
}

impl M8 {
    /// `yes` where the mask is set, else `no`, bit for bit.
    #[inline(always)]
    fn select(self, yes: F8, no: F8) -> F8 {
        F8(std::array::from_fn(|l| f32::from_bits((self.0[l] & yes.0[l].to_bits()) | (!self.0[l] & no.0[l].to_bits()))))
    }
    #[inline(always)]
    fn and(self, o: M8) -> M8 {
        M8(std::array::from_fn(|l| self.0[l] & o.0[l]))
    }
    #[inline(always)]
    fn or(self, o: M8) -> M8 {
        M8(std::array::from_fn(|l| self.0[l] | o.0[l]))
    }
    #[inline(always)]
    fn not(self) -> M8 {
        M8(self.0.map(|m| !m))
    }
}

/// One edge in every lane: [`super::project_edge`]'s operations, lane by lane. `a`, `b`: the ends
/// now (moved in place); `xa`, `xb` at the start of the substep; `slack0` the ends' distance at
/// the start of the motion, at most the rest length. Branch-free: both sides of each branch of
/// the scalar edge are computed and each lane's own selected (the other's infinities and NaNs
/// are dropped).
#[inline(always)]
fn edge_lanes(c: &PassLanes, tensile: bool, [a, b]: [&mut [Lane; 3]; 2], [xa, xb]: [&[Lane; 3]; 2], slack0: &Lane) {
    let (pa, pb) = ([F8(a[0]), F8(a[1]), F8(a[2])], [F8(b[0]), F8(b[1]), F8(b[2])]);
    let d = [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]];
    let len = ((d[0] * d[0]) + (d[1] * d[1]) + (d[2] * d[2])).map(f32::sqrt);
    let stretched = len - F8(c.rest);
    let compressed = match tensile {
        true => stretched.cmp(F8::splat(0.0), |u, v| u < v),
        false => M8([0; LANES]),
    };
    let slack = F8(*slack0).max(F8(c.floor));
    let keep = len.cmp(F8::splat(1e-9), |u, v| u < v).or(compressed.and(len.cmp(slack, |u, v| u >= v)));
    let cst = compressed.select(len - slack, stretched);
    let alpha = compressed.select(F8(c.alpha_c), F8(c.alpha));
    let gamma = compressed.select(F8(c.gamma_c), F8(c.gamma));
    let damped = M8(c.damped_c).and(compressed).or(M8(c.damped).and(compressed.not()));
    let w = F8(c.w);
    let n = [d[0] / len, d[1] / len, d[2] / len];
    let moved = |k: usize| (pa[k] - F8(xa[k])) - (pb[k] - F8(xb[k]));
    let dot = ((n[0] * moved(0)) + (n[1] * moved(1))) + (n[2] * moved(2));
    let closing = damped.select(dot, F8::splat(0.0));
    let dlambda = (-cst - gamma * closing) / ((F8::splat(1.0) + gamma) * (w + w) + alpha);
    let s = w * dlambda;
    for k in 0..3 {
        let corr = n[k] * s;
        a[k] = keep.select(pa[k], pa[k] + corr).0;
        b[k] = keep.select(pb[k], pb[k] - corr).0;
    }
}

/// The two distinct particles `i`, `j` of `q`, both mutable.
#[inline(always)]
fn pair(q: &mut [[Lane; 3]], i: usize, j: usize) -> [&mut [Lane; 3]; 2] {
    debug_assert_ne!(i, j);
    if i < j {
        let (lo, hi) = q.split_at_mut(j);
        [&mut lo[i], &mut hi[0]]
    } else {
        let (lo, hi) = q.split_at_mut(i);
        [&mut hi[0], &mut lo[j]]
    }
}

#[inline(always)]
fn project_portable(consts: &[PassLanes], q: &mut [[Lane; 3]], x: &[[Lane; 3]], slack0: &[Lane], iterations: u32) {
    for _ in 0..iterations {
        let mut e = 0;
        for (pass, c) in cloth::passes().iter().zip(consts) {
            let tensile = pass.kind < 2;
            for &[a, b] in &pass.edges {
                let (a, b) = (a as usize, b as usize);
                edge_lanes(c, tensile, pair(q, a, b), [&x[a], &x[b]], &slack0[e]);
                e += 1;
            }
        }
    }
}

dispatch!(
    project,
    project_avx2,
    project_portable,
    (consts: &[PassLanes], q: &mut [[Lane; 3]], x: &[[Lane; 3]], slack0: &[Lane], iterations: u32)
);

/// Per lane, what steps 4–7 of a particle read of its cloth's substep ([`Clock`]).
#[derive(Clone, Copy, Default)]
struct ClockLanes {
    /// Tether anchor, and whether the tether is on (`tether_anchor` is `Some`).
    anchor: [Lane; 3],
    tether: [u32; LANES],
    /// Effector centre at the end of the substep, whether it is in play, and its reach.
    c1: [Lane; 3],
    active: [u32; LANES],
    effector_reach: Lane,
    mu_s: Lane,
    mu_k: Lane,
    h: Lane,
}

fn clock_lanes(clocks: &[Option<(&InstanceParams, Clock)>; LANES]) -> ClockLanes {
    let mut c = ClockLanes::default();
    for (l, lane) in clocks.iter().enumerate() {
        let Some((prm, k)) = lane else { continue };
        if let Some(a) = k.anchor {
            (c.anchor[0][l], c.anchor[1][l], c.anchor[2][l]) = (a.x, a.y, a.z);
            c.tether[l] = u32::MAX;
        }
        (c.c1[0][l], c.c1[1][l], c.c1[2][l]) = (k.c1.x, k.c1.y, k.c1.z);
        c.active[l] = if k.active { u32::MAX } else { 0 };
        c.effector_reach[l] = prm.effector_reach;
        c.mu_s[l] = prm.table_mu_s;
        c.mu_k[l] = prm.table_mu_k;
        c.h[l] = k.h;
    }
    c
}

/// Steps 4–7 of one particle in every lane, for a particle with no layer candidates this substep
/// and away from the effector ([`super::collide_particle`]'s operations on that path: tether,
/// table with friction, never below the table, velocity). Returns the new position and velocity
/// and, per lane, whether the particle is near the effector (then this result is not its own).
/// `r`: its rest height, `reach`: its tether reach.
#[inline(always)]
fn plain_particle(c: &ClockLanes, q: &[Lane; 3], x: &[Lane; 3], r: &Lane, reach: &Lane) -> ([Lane; 3], [Lane; 3], M8) {
    let zero = F8::splat(0.0);
    let (qi, xi, r) = ([F8(q[0]), F8(q[1]), F8(q[2])], [F8(x[0]), F8(x[1]), F8(x[2])], F8(*r));
    // 4. Tether: `tether(prm, p, qi + 0, anchor)`, added to a zero correction.
    let tq = [qi[0] + zero, qi[1] + zero, qi[2] + zero];
    let d = [tq[0] - F8(c.anchor[0]), tq[1] - F8(c.anchor[1]), tq[2] - F8(c.anchor[2])];
    let l = (((d[0] * d[0]) + (d[1] * d[1])) + (d[2] * d[2])).sqrt();
    // The scalar tether pulls unless `l <= reach` (so also where l is NaN).
    let pull = M8(c.tether).and(l.cmp(F8(*reach), |a, b| a <= b).not());
    let f = (F8(*reach) - l) / l;
    let pn = [0, 1, 2].map(|k| qi[k] + (zero + pull.select(d[k] * f, zero)));
    // 6. Table, with static and kinetic friction.
    let below = pn[2].cmp(r, |a, b| a < b);
    let depth = r - pn[2];
    let (sx, sy) = (pn[0] - xi[0], pn[1] - xi[1]);
    let sl = ((sx * sx) + (sy * sy)).sqrt();
    let stick = sl.cmp(F8(c.mu_s) * depth, |a, b| a < b);
    let slide = stick.not().and(sl.cmp(zero, |a, b| a > b));
    let k = ((F8(c.mu_k) * depth) / sl).min(F8::splat(1.0));
    let px = below.select(stick.select(xi[0], slide.select(pn[0] - sx * k, pn[0])), pn[0]);
    let py = below.select(stick.select(xi[1], slide.select(pn[1] - sy * k, pn[1])), pn[1]);
    // Never below the table.
    let pz = below.select(r, pn[2]).max(r);
    let h = F8(c.h);
    let v = [(px - xi[0]) / h, (py - xi[1]) / h, (pz - xi[2]) / h];
    let e = [qi[0] - F8(c.c1[0]), qi[1] - F8(c.c1[1]), qi[2] - F8(c.c1[2])];
    let el = (((e[0] * e[0]) + (e[1] * e[1])) + (e[2] * e[2])).sqrt();
    let near = M8(c.active).and(el.cmp(F8(c.effector_reach), |a, b| a < b));
    ([px.0, py.0, pz.0], [v[0].0, v[1].0, v[2].0], near)
}

/// [`plain_particle`] for every particle: positions and velocities out, SoA, and per particle the
/// lanes where it is near the effector (bit l).
#[inline(always)]
fn plain_portable(
    c: &ClockLanes,
    q: &[[Lane; 3]],
    x: &[[Lane; 3]],
    rest: &[(Lane, Lane)],
    out: &mut [([Lane; 3], [Lane; 3])],
    near: &mut [u8],
) {
    for i in 0..q.len() {
        let (p, v, m) = plain_particle(c, &q[i], &x[i], &rest[i].0, &rest[i].1);
        out[i] = (p, v);
        near[i] = m.0.iter().enumerate().fold(0u8, |b, (l, &m)| b | (((m != 0) as u8) << l));
    }
}

dispatch!(
    plain,
    plain_avx2,
    plain_portable,
    (
        c: &ClockLanes,
        q: &[[Lane; 3]],
        x: &[[Lane; 3]],
        rest: &[(Lane, Lane)],
        out: &mut [([Lane; 3], [Lane; 3])],
        near: &mut [u8]
    )
);

/// One group of lanes stepping cloths until none is left to take.
struct Group<'a> {
    cfg: &'a SimConfig,
    params: &'a [InstanceParams],
    start: Option<&'a [[f32; 4]]>,
    max_steps: u32,
    isa: Isa,
    lanes: [Option<(usize, CpuBatch)>; LANES],
    /// Per edge (all passes in order) and lane: the ends' distance at the start of the motion,
    /// at most the rest length (bending edges: unused).
    slack0: Vec<Lane>,
    q: Vec<[Lane; 3]>,
    x: Vec<[Lane; 3]>,
    /// Per particle and lane: its rest height and its tether reach.
    rest: Vec<(Lane, Lane)>,
    /// Steps 4–7 on the plain path, and where each particle is near the effector.
    out: Vec<([Lane; 3], [Lane; 3])>,
    near: Vec<u8>,
    /// One lane's positions after the passes, for the scalar steps 4–7, and the new positions
    /// and velocities of a lane's cloth (buffers its `end_substep` swaps with its own).
    pq: Vec<[f32; 4]>,
    /// Per pass, what its edges need of each lane's cloth this substep (refilled every substep).
    consts: Vec<PassLanes>,
    nx: Vec<[f32; 4]>,
    nv: Vec<[f32; 4]>,
    usage: LaneUse,
}

impl<'a> Group<'a> {
    fn take(&mut self, l: usize, k: usize) {
        let np = PARTICLES as usize;
        let prm = &self.params[k];
        let one = match self.start {
            Some(x) => CpuBatch::with_positions(vec![*prm], x[k * np..(k + 1) * np].to_vec()),
            None => CpuBatch::new(vec![*prm]),
        };
        let mut e = 0;
        for pass in cloth::passes() {
            let rest = pass_rest(prm, pass);
            for &[a, b] in &pass.edges {
                let x0 = [v3(one.start[a as usize]), v3(one.start[b as usize])];
                self.slack0[e][l] = if pass.kind < 2 { start_slack(x0, rest) } else { 0.0 };
                e += 1;
            }
        }
        for (p, (r, reach)) in self.rest.iter_mut().enumerate() {
            (r[l], reach[l]) = (rest_height(prm, p as u32), tether_reach(prm, p as u32));
        }
        self.lanes[l] = Some((k, one));
    }

    /// Steps every lane's cloth by one substep; returns the cloths that ended.
    fn substep(&mut self) -> Vec<(usize, CpuBatch)> {
        let cfg = self.cfg;
        let mut checks = [false; LANES];
        // Each lane's cloth and clock (`Clock` is a copy, so `self.lanes` stays free to change).
        let mut clocks: [Option<(&InstanceParams, Clock)>; LANES] = [None; LANES];
        for (l, lane) in self.lanes.iter_mut().enumerate() {
            let Some((k, one)) = lane else { continue };
            checks[l] = (one.step + 1).is_multiple_of(cfg.check_interval);
            let prm = &self.params[*k];
            let clock = one.begin_substep(cfg, cfg.collides(one.step), 0).expect("a lane's cloth is not done");
            // Step 1 straight into the lanes ([`CpuBatch::predict`]'s operations), through
            // iterators: indexing `self`'s vectors reloaded and checked them at every store.
            let lanes = self.q.iter_mut().zip(self.x.iter_mut());
            for ((x, v), (ql, xl)) in one.positions.iter().zip(&one.velocities).zip(lanes) {
                let q = predict(v3(*x), v3(*v), prm, clock.h);
                (ql[0][l], ql[1][l], ql[2][l]) = (q.x, q.y, q.z);
                (xl[0][l], xl[1][l], xl[2][l]) = (x[0], x[1], x[2]);
            }
            clocks[l] = Some((prm, clock));
        }
        for (c, pass) in self.consts.iter_mut().zip(cloth::passes()) {
            *c = pass_lanes(&clocks, pass);
        }
        project(self.isa, &self.consts, &mut self.q, &self.x, &self.slack0, cfg.iterations);
        plain(self.isa, &clock_lanes(&clocks), &self.q, &self.x, &self.rest, &mut self.out, &mut self.near);
        let mut ended = Vec::new();
        for (l, lane) in clocks.iter().enumerate() {
            let Some((prm, clock)) = *lane else { continue };
            let (_, one) = self.lanes[l].as_mut().expect("a stepped lane holds a cloth");
            // The plain path's result, or the scalar steps 4–7 where the particle tests layers
            // or is near the effector; those read every particle's position after the passes,
            // unpacked from the lanes only when some particle needs them.
            let scalar = |near: u8, list: &Vec<u16>| (clock.collide && !list.is_empty()) || near & (1 << l) != 0;
            if self.near.iter().zip(&one.layer_lists).any(|(&m, list)| scalar(m, list)) {
                for (q, lanes) in self.pq.iter_mut().zip(&self.q) {
                    *q = [lanes[0][l], lanes[1][l], lanes[2][l], 1.0];
                }
            }
            // Each branch stores its own result (a shared tuple went through the stack, and its
            // wide reload of narrow stores stalled: half of this loop's time).
            let (nx, nv, pq) = (&mut self.nx, &mut self.nv, &self.pq);
            let each = self.out.iter().zip(&self.near).zip(&one.layer_lists).zip(nx.iter_mut().zip(nv.iter_mut()));
            for (i, ((((pos, vel), &near), list), (x, v))) in each.enumerate() {
                if scalar(near, list) {
                    (*x, *v) = collide_particle(prm, &one.positions, pq, list, i as u32, &clock);
                } else {
                    *x = [pos[0][l], pos[1][l], pos[2][l], 1.0];
                    *v = [vel[0][l], vel[1][l], vel[2][l], 0.0];
                }
            }
            one.end_substep(cfg, checks[l], &mut self.nx, &mut self.nv);
            self.usage.busy += 1;
            if one.step >= self.max_steps || (checks[l] && one.all_done()) {
                ended.push(self.lanes[l].take().expect("checked above"));
            }
        }
        self.usage.total += LANES as u64;
        ended
    }
}

/// Runs every cloth of `params` (from `start`, or flat) to its end as
/// [`CpuBatch::run_to_end`] does, in `groups` groups of [`LANES`] lanes each taking the next
/// cloth as one ends, and sends each ended cloth with its index. `groups` is how many run at
/// once (one per thread). Returns how full the lanes were.
pub(super) fn run(
    cfg: &SimConfig,
    params: &[InstanceParams],
    start: Option<&[[f32; 4]]>,
    max_steps: u32,
    groups: usize,
    isa: Isa,
    tx: std::sync::mpsc::Sender<(usize, CpuBatch)>,
) -> LaneUse {
    use rayon::prelude::*;
    let n = params.len();
    let groups = groups.clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    // At first each group takes its share, so a small batch spreads over all groups.
    let first = n.div_ceil(groups).min(LANES);
    let edges: usize = cloth::passes().iter().map(|p| p.edges.len()).sum();
    let np = PARTICLES as usize;
    (0..groups)
        .into_par_iter()
        .map_with(tx, |tx, _| {
            let mut g = Group {
                cfg,
                params,
                start,
                max_steps,
                isa,
                lanes: Default::default(),
                slack0: vec![[0.0; LANES]; edges],
                q: vec![[[0.0; LANES]; 3]; np],
                x: vec![[[0.0; LANES]; 3]; np],
                rest: vec![([0.0; LANES], [0.0; LANES]); np],
                out: vec![([[0.0; LANES]; 3], [[0.0; LANES]; 3]); np],
                near: vec![0; np],
                pq: vec![[0.0; 4]; np],
                consts: vec![PassLanes::default(); cloth::passes().len()],
                nx: vec![[0.0; 4]; np],
                nv: vec![[0.0; 4]; np],
                usage: LaneUse::default(),
            };
            let claim = || Some(next.fetch_add(1, Ordering::Relaxed)).filter(|&k| k < n);
            for l in 0..first {
                match claim() {
                    Some(k) => g.take(l, k),
                    None => break,
                }
            }
            loop {
                if max_steps == 0 {
                    for lane in &mut g.lanes {
                        if let Some(done) = lane.take() {
                            let _ = tx.send(done);
                        }
                    }
                } else {
                    for done in g.substep() {
                        let _ = tx.send(done);
                    }
                }
                for l in 0..LANES {
                    if g.lanes[l].is_none() {
                        if let Some(k) = claim() {
                            g.take(l, k);
                        }
                    }
                }
                if g.lanes.iter().all(Option::is_none) {
                    break;
                }
            }
            g.usage
        })
        .reduce(LaneUse::default, |mut a, b| {
            a.add(b);
            a
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, Preset};
    use crate::scene::Scene;

    fn bits(x: &[[f32; 4]]) -> Vec<u32> {
        x.iter().flatten().map(|v| v.to_bits()).collect()
    }

    /// Eleven cloths (more than a group's lanes, so lanes take new cloths as theirs end) of each
    /// preset, stepped in lanes with AVX2 (where the CPU has it) and without, on one and two
    /// threads: every position and state equals the serial reference's to the bit, from flat to
    /// the end and from the crumpled ends on the later pushes' schedule (two sweeps a substep,
    /// stopped before all are done). Every cloth-substep ran in a lane, and no more.
    #[test]
    fn lanes_equal_the_serial_reference() {
        for preset in [Preset::Paper, Preset::Random] {
            let cfg = Config { preset, ..Config::default() };
            let params: Vec<InstanceParams> = (0..11).map(|i| Scene::draw(&cfg, 5, i).params(&cfg.sim)).collect();
            let flat = cfg.sim.clone();
            let mut serial = CpuBatch::new(params.clone());
            serial.run_to_end(&flat, flat.max_substeps(&params));
            assert!(serial.all_done(), "{preset:?}: the flat runs end");
            let later = flat.for_later_pushes();
            let mut crumpled = CpuBatch::with_positions(params.clone(), serial.positions.clone());
            crumpled.run_to_end(&later, 150);
            assert!(!crumpled.all_done(), "{preset:?}: stopped mid-run");
            for isa in [Isa::Detect, Isa::Portable] {
                for threads in [1, 2] {
                    let run = |sim: &SimConfig, start: Option<&[[f32; 4]]>, limit| {
                        super::super::run_lanes(sim, &params, start, limit, threads, isa, &mut |_| {}).unwrap()
                    };
                    let at = format!("{preset:?}, {isa:?}, {threads} threads");
                    let (out, usage) = run(&flat, None, None);
                    assert_eq!(bits(&out.positions), bits(&serial.positions), "{at}: positions");
                    assert_eq!(out.states, serial.states, "{at}: states");
                    let steps: u64 = out.states.iter().map(|s| s.done_step as u64).sum();
                    assert_eq!(usage.busy, steps, "{at}: lane-substeps that stepped a cloth");
                    assert!(usage.total >= usage.busy && usage.total.is_multiple_of(LANES as u64), "{at}");
                    let (out, usage) = run(&later, Some(&serial.positions), Some(150));
                    assert_eq!(bits(&out.positions), bits(&crumpled.positions), "{at}: from the crumples");
                    assert_eq!(out.states, crumpled.states, "{at}: states from the crumples");
                    assert_eq!(out.substeps, 150);
                    let steps: u64 =
                        out.states.iter().map(|s| if s.done != 0 { s.done_step as u64 } else { 150 }).sum();
                    assert_eq!(usage.busy, steps, "{at}: lane-substeps from the crumples");
                }
            }
        }
    }
}
