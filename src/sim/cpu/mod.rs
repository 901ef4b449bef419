//! The CPU reference: a plain, serial implementation of exactly the step the shaders run
//! (`src/sim/gpu/solve.wgsl`, `src/sim/gpu/check.wgsl`). The tests hold the GPU to it.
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

/// Defines `$name(isa, args…)`: `$portable` built for AVX2 (as `$avx2`) where the CPU has it,
/// checked at run time, else as it is. `$portable` is `#[inline(always)]`, so all of it is
/// compiled for the instructions of its caller. Defined before the modules that use it (the lanes'
/// passes and steps 4–7, the layer lists).
macro_rules! dispatch {
    ($name:ident, $avx2:ident, $portable:ident, ($($arg:ident: $ty:ty),*) $(-> $ret:ty)?) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $portable($($arg),*)
        }

        fn $name(isa: $crate::sim::cpu::Isa, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if isa == $crate::sim::cpu::Isa::Detect && std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { $avx2($($arg),*) };
            }
            let _ = isa;
            $portable($($arg),*)
        }
    };
}

mod check;
mod constraints;
mod contacts;
mod lanes;

pub use check::*;
pub use constraints::*;
pub use contacts::*;
pub use lanes::{Isa, LaneUse, LANES};

use super::layout::{InstanceParams, InstanceState};
use super::scenario::{settle_step, step_time};
use super::SimConfig;
use crate::cloth::{self, PARTICLES};
use glam::{Vec2, Vec3};

#[inline]
fn v3(p: [f32; 4]) -> Vec3 {
    Vec3::new(p[0], p[1], p[2])
}

/// Flat rest position of particle `p` of cloth `prm`, m (`common.wgsl::rest_xy`).
#[inline]
pub fn rest_xy(prm: &InstanceParams, p: u32) -> [f32; 2] {
    [prm.corner_x + (p % cloth::GRID_N) as f32 * prm.cell_x, prm.corner_y + (p / cloth::GRID_N) as f32 * prm.cell_y]
}

/// Rest height of particle `p` above the table, m.
#[inline]
pub fn rest_height(prm: &InstanceParams, p: u32) -> f32 {
    prm.thickness + prm.roughness * cloth::texture01(p)
}

/// Damped, gravity-driven prediction of where a particle goes this substep.
#[inline]
pub fn predict(x: Vec3, v: Vec3, prm: &InstanceParams, dt: f32) -> Vec3 {
    let vd = v * (1.0 - prm.damping * dt) - Vec3::new(0.0, 0.0, prm.gravity * dt);
    x + vd * dt
}

/// Share of `grip_lift` the grip is raised to at share `s` of the drag: up over the first
/// [`LIFT_RAMP`](crate::sim::model::LIFT_RAMP), down over the last.
#[inline]
pub fn lift_share(s: f32) -> f32 {
    (s.min(1.0 - s) / crate::sim::model::LIFT_RAMP).min(1.0)
}

/// Effector centre at time `t` (s) and whether it is still in play.
#[inline]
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
        ((start + (end - start) * s).extend(prm.press_z + prm.grip_lift * lift_share(s)), true)
    } else if t <= t2d {
        (end.extend(prm.press_z), true)
    } else if t <= t3 {
        let s = (t - t2d) / prm.t_lift;
        (end.extend(prm.press_z + (prm.hover_z - prm.press_z) * s), true)
    } else {
        (end.extend(prm.hover_z), false)
    }
}

/// One instance's substep after step 1: its predicted positions `q` (moved in place by the
/// constraint passes) and the substep's clock (its length, settling, the effector).
pub struct Predicted {
    pub q: Vec<[f32; 4]>,
    pub clock: Clock,
}

/// Step 2 for one instance: `iterations` sweeps over the constraint passes, Gauss–Seidel from
/// pass to pass; `x` holds its positions at the start of the substep, `x0` at the start of the
/// motion.
pub fn project_passes(prm: &InstanceParams, p: &mut Predicted, x: &[[f32; 4]], x0: &[[f32; 4]], iterations: u32) {
    let q = &mut p.q;
    for pass in (0..iterations).flat_map(|_| cloth::passes().iter()) {
        let rest = pass_rest(prm, pass);
        for &[a, b] in &pass.edges {
            let (a, b) = (a as usize, b as usize);
            let [pa, pb] = project_edge(
                prm,
                (pass.kind, rest),
                [v3(q[a]), v3(q[b])],
                [v3(x[a]), v3(x[b])],
                [v3(x0[a]), v3(x0[b])],
                p.clock.settling,
                p.clock.h,
            );
            q[a] = [pa.x, pa.y, pa.z, 1.0];
            q[b] = [pb.x, pb.y, pb.z, 1.0];
        }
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
        Self {
            params,
            anchors: positions.clone(),
            start: positions.clone(),
            positions,
            velocities,
            states,
            layer_lists,
            list_overflow,
            step: 0,
        }
    }

    /// Advances every unfinished instance by one substep (`cfg.iterations` sweeps over the
    /// constraint passes; layers if `collide`), then checks if `check` is true, relaxing the
    /// stretch of the instances the check finds done (`cfg.relax_iterations` sweeps).
    pub fn substep(&mut self, cfg: &SimConfig, check: bool, collide: bool) {
        let mut predicted = self.predict(cfg, collide);
        for (k, p) in predicted.iter_mut().enumerate() {
            if let Some(p) = p {
                let range = k * PARTICLES as usize..(k + 1) * PARTICLES as usize;
                project_passes(&self.params[k], p, &self.positions[range.clone()], &self.start[range], cfg.iterations);
            }
        }
        self.finish(cfg, check, &predicted);
    }

    /// Step 1 of a substep for every unfinished instance (`None` for a done one), after
    /// rebuilding the layer lists when the grid is rebuilt this substep.
    pub fn predict(&mut self, cfg: &SimConfig, collide: bool) -> Vec<Option<Predicted>> {
        let np = PARTICLES as usize;
        (0..self.params.len())
            .map(|k| {
                let clock = self.begin_substep(cfg, collide, k)?;
                let (prm, range) = (&self.params[k], k * np..(k + 1) * np);
                let q = self.positions[range.clone()]
                    .iter()
                    .zip(&self.velocities[range])
                    .map(|(a, b)| {
                        let p = predict(v3(*a), v3(*b), prm, clock.h);
                        [p.x, p.y, p.z, 1.0]
                    })
                    .collect();
                Some(Predicted { q, clock })
            })
            .collect()
    }

    /// What instance `k`'s substep starts with: its layer lists rebuilt when the grid is rebuilt
    /// this substep, and its clock; `None` for a done instance.
    pub fn begin_substep(&mut self, cfg: &SimConfig, collide: bool, k: usize) -> Option<Clock> {
        if self.states[k].done != 0 {
            return None;
        }
        let (prm, range) = (&self.params[k], k * PARTICLES as usize..(k + 1) * PARTICLES as usize);
        if collide && cfg.rebuilds_grid(self.step) {
            self.list_overflow[k] |=
                layer_lists_into(prm, &self.positions[range.clone()], &mut self.layer_lists[range]);
        }
        Some(Substep { step: self.step, dt: cfg.dt, collide }.clock(prm))
    }

    /// Steps 4–7 of a substep from the instances' positions after the constraint passes
    /// (`predicted`, as [`Self::predict`] gave them and [`project_passes`] moved them), then the
    /// check if `check` is true.
    pub fn finish(&mut self, cfg: &SimConfig, check: bool, predicted: &[Option<Predicted>]) {
        let np = PARTICLES as usize;
        let (mut nx, mut nv) = (self.positions.clone(), self.velocities.clone());
        for (k, prm) in self.params.iter().enumerate() {
            let Some(p) = &predicted[k] else { continue };
            let x = &self.positions[k * np..(k + 1) * np];
            for i in 0..PARTICLES {
                let (a, b) = collide_particle(prm, x, &p.q, &self.layer_lists[k * np + i as usize], i, &p.clock);
                nx[k * np + i as usize] = a;
                nv[k * np + i as usize] = b;
            }
        }
        self.end_substep(cfg, check, &mut nx, &mut nv);
    }

    /// The end of a substep: the new positions `nx` and velocities `nv` of every particle (a done
    /// instance's unchanged), then the check if `check` is true. `nx` and `nv` get the old ones
    /// back, so a caller stepping one cloth again and again reuses two buffers.
    pub fn end_substep(&mut self, cfg: &SimConfig, check: bool, nx: &mut Vec<[f32; 4]>, nv: &mut Vec<[f32; 4]>) {
        let (dt, np) = (cfg.dt, PARTICLES as usize);
        std::mem::swap(&mut self.positions, nx);
        std::mem::swap(&mut self.velocities, nv);
        self.step += 1;
        if check {
            for (k, prm) in self.params.iter().enumerate() {
                if self.states[k].done != 0 {
                    continue;
                }
                let range = k * np..(k + 1) * np;
                let s0 = settle_step(prm, dt);
                let elapsed =
                    step_time(prm, s0, self.step, dt) - step_time(prm, s0, self.states[k].last_check_step, dt);
                let s = check_stats(
                    prm,
                    &self.positions[range.clone()],
                    &self.velocities[range.clone()],
                    &self.anchors[range.clone()],
                    elapsed,
                    self.step,
                    dt,
                );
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

/// Simulates `params` from `start` (flat when `None`) exactly as
/// [`super::gpu::Simulator::run_chunk`] does on the GPU, on `threads` threads, each stepping
/// [`LANES`] cloths at once in SIMD lanes (`lanes`): the cloths of a batch never interact, and a
/// done cloth no longer moves, so each runs alone to its end and a lane takes the next cloth as
/// soon as its own ends. `substeps` is what the GPU would report: its submissions of
/// [`super::gpu::SUBMIT_STEPS`] end when every cloth is done. `progress` hears after each cloth.
pub fn run_parallel(
    cfg: &SimConfig,
    params: &[InstanceParams],
    start: Option<&[[f32; 4]]>,
    limit: Option<u32>,
    threads: usize,
    progress: &mut dyn FnMut(crate::infra::progress::ChunkProgress),
) -> crate::Result<super::SimOutput> {
    Ok(run_lanes(cfg, params, start, limit, threads, Isa::Detect, progress)?.0)
}

/// [`run_parallel`] with the lanes' instructions chosen (`isa`), also saying how full the lanes
/// were.
pub fn run_lanes(
    cfg: &SimConfig,
    params: &[InstanceParams],
    start: Option<&[[f32; 4]]>,
    limit: Option<u32>,
    threads: usize,
    isa: Isa,
    progress: &mut dyn FnMut(crate::infra::progress::ChunkProgress),
) -> crate::Result<(super::SimOutput, LaneUse)> {
    cfg.validate()?;
    let np = PARTICLES as usize;
    let n = params.len();
    if let Some(x) = start {
        if x.len() != n * np {
            return Err(crate::Error::InvalidArgument(format!("{} start positions for {n} instances", x.len())));
        }
    }
    let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
    let (tx, rx) = std::sync::mpsc::channel::<(usize, CpuBatch)>();
    let mut positions = vec![[0f32; 4]; n * np];
    let mut states = vec![InstanceState::default(); n];
    // One group of lanes per thread (the result does not depend on which cloth runs where); this
    // thread gathers the cloths as they end and reports. rayon's global pool has a thread per
    // core, so the common case starts no pool; another count (`bench sim` on one thread) gets
    // one of its own.
    let own = match threads == rayon::current_num_threads() {
        true => None,
        false => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads.clamp(1, n.max(1)))
                .build()
                .map_err(|e| crate::Error::Threads(format!("{threads} for stepping: {e}")))?,
        ),
    };
    let step_all = move || lanes::run(cfg, params, start, max_steps, threads, isa, tx);
    let usage = std::thread::scope(|s| {
        let stepping = s.spawn(|| match &own {
            Some(pool) => pool.install(step_all),
            None => step_all(),
        });
        let mut last_step = 0u32;
        for (done, (k, one)) in rx.into_iter().enumerate() {
            positions[k * np..(k + 1) * np].copy_from_slice(&one.positions);
            states[k] = one.states[0];
            last_step = last_step.max(one.step);
            progress(crate::infra::progress::ChunkProgress {
                substeps: last_step,
                max_substeps: max_steps,
                done: done as u32 + 1,
                instances: n as u32,
            });
        }
        stepping.join().expect("the stepping thread does not panic")
    });
    let substeps = reported_substeps(&states, max_steps);
    Ok((super::SimOutput { positions, states, substeps }, usage))
}

/// The substeps the GPU reports for a chunk that ends in `states` after at most `max_steps`: it
/// runs whole submissions of [`super::gpu::SUBMIT_STEPS`] until every cloth is done.
pub fn reported_substeps(states: &[InstanceState], max_steps: u32) -> u32 {
    let steps = super::gpu::SUBMIT_STEPS;
    match states.iter().all(|s| s.done != 0) {
        true => states.iter().map(|s| s.done_step.div_ceil(steps) * steps).max().unwrap_or(0).min(max_steps),
        false => max_steps,
    }
}

/// Simulates a batch on the CPU exactly as [`super::gpu::Simulator::run`] does on the GPU.
/// With `limit`, stops after that many substeps.
pub fn run(cfg: &SimConfig, params: &[InstanceParams], limit: Option<u32>) -> crate::Result<super::SimOutput> {
    cfg.validate()?;
    let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
    let mut batch = CpuBatch::new(params.to_vec());
    batch.run_to_end(cfg, max_steps);
    let substeps = reported_substeps(&batch.states, max_steps);
    Ok(super::SimOutput { positions: batch.positions, states: batch.states, substeps })
}
