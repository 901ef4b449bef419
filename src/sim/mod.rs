//! The batched XPBD simulator: GPU pipelines ([`gpu`]), their CPU reference ([`cpu`]), the
//! reference scenario ([`scenario`]) and per-instance health ([`health`]).

pub mod cpu;
pub mod gpu;
pub mod health;
pub mod layout;
pub mod model;
pub mod scenario;
pub mod summary;

use crate::cloth::{Material, PARTICLES};
use layout::InstanceParams;
use serde::{Deserialize, Serialize};

/// Most substeps one self-collision hash grid may serve, from the substep that builds it to the
/// last layer pass that uses it (`SimConfig::grid_substeps`): the push moves the cloth 0.15 mm a
/// substep, and the cells leave room for [`cloth::GRID_DRIFT`] = 0.5 mm.
pub const MAX_GRID_SUBSTEPS: u32 = 3;

/// Solver and scenario settings shared by a whole batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Substep length while the effector is in play, s. Every constraint is solved once per
    /// substep ("small steps" XPBD).
    pub dt: f32,
    /// Substep length once it has lifted clear and the cloth settles, s (at least `dt`).
    pub settle_dt: f32,
    /// Gauss–Seidel sweeps over the constraint passes per substep.
    pub iterations: u32,
    /// `dt` and `iterations` for every push after a cloth's first (`pushes` > 1), s and sweeps:
    /// those press on folds, and at 1 ms and one sweep the second push crossed layers in 72 of
    /// 400 cloths that the first left uncrossed; at 0.5 ms and two, in 33 (docs/experiments.md).
    pub later_push_dt: f32,
    pub later_push_iterations: u32,
    /// Relaxation of the layer-separation gather (several particles of another layer may push one
    /// particle at once); stable below ~0.5.
    pub relaxation: f32,
    /// The same for the separation push once the effector has lifted and the layers settle onto
    /// each other (layer friction keeps `relaxation`): pushing them apart by 35 % of their overlap
    /// a substep kept them bouncing, crossing and unsettled (0.1 crossed 52 of 1280 pushes where
    /// 0.35 crossed 90; the sweep is in docs/experiments.md).
    pub settle_relaxation: f32,
    /// Substeps between speed/health checks (the settle test).
    pub check_interval: u32,
    /// Layers are kept apart on every this many substeps (the costliest part of a substep). Every
    /// second substep is faster and folds as well, but layers slip past each other while a fold
    /// is pulled open, and the oracle's smoothing restores less (docs/experiments.md).
    pub self_collision_interval: u32,
    /// Layer passes between rebuilds of the self-collision hash grid (and of the list of
    /// particles whose neighbourhood holds another layer, and of each one's layer candidates). In
    /// between, each particle tests the candidates it listed at the rebuild, those within
    /// [`cloth::HASH_CELL`] sideways: that leaves room for layers to drift
    /// [`cloth::GRID_DRIFT`] between rebuilds (a bound checked for the push's speed; a flap
    /// falling fast while the cloth settles can exceed it). 1 rebuilds on every layer pass; a grid may serve at
    /// most [`MAX_GRID_SUBSTEPS`] substeps (`grid_substeps`).
    pub layer_grid_interval: u32,
    /// A cloth has settled when no particle moved faster than this, on average, since the
    /// previous check, m/s.
    pub settle_speed: f32,
    /// Longest settle after the lift before giving up on "still", s.
    pub settle_time_max: f32,
    /// Sweeps of the stretch relaxation each cloth gets once it is done (`cpu::relax_stretch`);
    /// 0 leaves the stretch the solver left at rest (a median 6 % at the worst edge).
    pub relax_iterations: u32,
    pub material: Material,
    pub scenario: scenario::ScenarioConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 0.001,
            settle_dt: 0.002,
            iterations: 1,
            later_push_dt: 0.0005,
            later_push_iterations: 2,
            relaxation: 0.35,
            settle_relaxation: 0.1,
            check_interval: 8,
            self_collision_interval: 1,
            layer_grid_interval: 3,
            settle_speed: 0.01,
            settle_time_max: 0.8,
            relax_iterations: 40,
            material: Material::default(),
            scenario: scenario::ScenarioConfig::default(),
        }
    }
}

impl SimConfig {
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str| Err(crate::Error::Config(what.to_string()));
        if !(self.dt.is_finite() && (1e-5..=0.01).contains(&self.dt)) {
            return bad("dt must be within 0.01..10 ms");
        }
        if !(self.settle_dt.is_finite() && self.settle_dt >= self.dt && self.settle_dt <= 0.01) {
            return bad("settle_dt must be within dt..10 ms");
        }
        if !(self.relaxation.is_finite() && self.relaxation > 0.0 && self.relaxation <= 1.0) {
            return bad("relaxation must be within (0, 1]");
        }
        if !(self.settle_relaxation.is_finite() && self.settle_relaxation > 0.0 && self.settle_relaxation <= 1.0) {
            return bad("settle_relaxation must be within (0, 1]");
        }
        if self.iterations == 0
            || self.iterations > 32
            || self.later_push_iterations == 0
            || self.later_push_iterations > 32
        {
            return bad("iterations and later_push_iterations must be within 1..32");
        }
        if !(self.later_push_dt.is_finite() && self.later_push_dt >= 1e-5 && self.later_push_dt <= self.settle_dt) {
            return bad("later_push_dt must be within 0.01 ms..settle_dt");
        }
        if self.check_interval == 0 || self.check_interval > 1000 {
            return bad("check_interval must be within 1..1000 substeps");
        }
        if self.self_collision_interval == 0 || self.self_collision_interval > 100 {
            return bad("self_collision_interval must be within 1..100 substeps");
        }
        // A grid built at a layer pass serves until its last one, `grid_substeps()` later: its
        // cells leave room for `cloth::GRID_DRIFT` of drift, which the push covers in three.
        if !(1..=MAX_GRID_SUBSTEPS).contains(&self.layer_grid_interval) || self.grid_substeps() > MAX_GRID_SUBSTEPS {
            return bad("layer_grid_interval must be at least 1, and a hash grid may serve at most 3 substeps: (layer_grid_interval − 1) × self_collision_interval + 1");
        }
        if !(self.settle_speed.is_finite() && self.settle_speed > 0.0) {
            return bad("settle_speed must be > 0 m/s");
        }
        if !(self.settle_time_max.is_finite() && (0.0..=60.0).contains(&self.settle_time_max)) {
            return bad("settle_time_max must be within 0..60 s");
        }
        if self.relax_iterations > 1000 {
            return bad("relax_iterations must be within 0..1000");
        }
        self.material.validate()?;
        self.scenario.validate()
    }

    /// These settings for a push after a cloth's first: its substeps `later_push_dt` long, with
    /// `later_push_iterations` sweeps.
    pub fn for_later_pushes(&self) -> SimConfig {
        SimConfig { dt: self.later_push_dt, iterations: self.later_push_iterations, ..self.clone() }
    }

    /// The seeded reference pushes `indices` of batch `seed`, packed for the GPU.
    pub fn reference_batch(
        &self,
        seed: u64,
        indices: impl IntoIterator<Item = u64>,
    ) -> (Vec<scenario::Push>, Vec<InstanceParams>) {
        indices
            .into_iter()
            .map(|i| {
                let push = scenario::Push::draw(&self.scenario, &self.material, seed, i);
                let prm = push.instance_params(self);
                (push, prm)
            })
            .unzip()
    }

    /// Whether substep `step` (0-based) resolves self-collisions.
    pub fn collides(&self, step: u32) -> bool {
        step.is_multiple_of(self.self_collision_interval)
    }

    /// Substeps from a grid rebuild to the end of the last layer pass that uses that grid.
    pub fn grid_substeps(&self) -> u32 {
        (self.layer_grid_interval - 1) * self.self_collision_interval + 1
    }

    /// Whether substep `step` rebuilds the self-collision hash grid before its layer pass.
    pub fn rebuilds_grid(&self, step: u32) -> bool {
        step.is_multiple_of(self.self_collision_interval * self.layer_grid_interval)
    }

    /// Substeps after which every instance of `params` has certainly stopped.
    pub fn max_substeps(&self, params: &[InstanceParams]) -> u32 {
        let steps = params
            .iter()
            .map(|p| scenario::settle_step(p, self.dt) + (p.t_settle_max / p.settle_dt).ceil() as u32 + 1)
            .max()
            .unwrap_or(1);
        steps.div_ceil(self.check_interval) * self.check_interval + self.check_interval
    }
}

/// The flat cloth at rest on the table, as the solver stores it (xyz, w = 1).
pub fn initial_positions(prm: &InstanceParams) -> Vec<[f32; 4]> {
    (0..PARTICLES)
        .map(|p| {
            let [x, y] = cpu::rest_xy(prm, p);
            [x, y, cpu::rest_height(prm, p), 1.0]
        })
        .collect()
}

/// A finished batch read back to the CPU.
#[derive(Clone, Debug)]
pub struct SimOutput {
    /// `PARTICLES` positions per instance, instance-major, m (w = 1).
    pub positions: Vec<[f32; 4]>,
    pub states: Vec<layout::InstanceState>,
    /// Substeps the longest-running chunk executed.
    pub substeps: u32,
}

impl SimOutput {
    pub fn instance_positions(&self, k: usize) -> &[[f32; 4]] {
        &self.positions[k * PARTICLES as usize..(k + 1) * PARTICLES as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_bad_ranges_are_refused() {
        assert!(toml::from_str::<SimConfig>("stifness = 1.0").is_err());
        let cfg: SimConfig = toml::from_str("dt = 0.5").unwrap();
        assert!(cfg.validate().is_err());
        assert!(SimConfig { relaxation: 0.0, ..SimConfig::default() }.validate().is_err());
        assert!(SimConfig { layer_grid_interval: 0, ..SimConfig::default() }.validate().is_err());
    }

    /// The grid is rebuilt on the first substep (a chunk starts without one) and then on every
    /// `layer_grid_interval`-th layer pass, never on a substep without one.
    #[test]
    fn grid_rebuilds_follow_the_layer_passes() {
        let cfg = SimConfig { self_collision_interval: 3, layer_grid_interval: 1, ..SimConfig::default() };
        assert!(cfg.validate().is_ok());
        let rebuilds: Vec<u32> = (0..20).filter(|&s| cfg.rebuilds_grid(s)).collect();
        assert_eq!(rebuilds, [0, 3, 6, 9, 12, 15, 18]);
        // Kept longer than the cells' margin allows: refused.
        assert!(SimConfig { self_collision_interval: 2, layer_grid_interval: 2, ..SimConfig::default() }
            .validate()
            .is_ok());
        assert!(SimConfig { self_collision_interval: 2, layer_grid_interval: 3, ..SimConfig::default() }
            .validate()
            .is_err());
        assert!(SimConfig { layer_grid_interval: 4, ..SimConfig::default() }.validate().is_err());
        let cfg = SimConfig::default();
        let rebuilds: Vec<u32> = (0..10).filter(|&s| cfg.rebuilds_grid(s)).collect();
        assert_eq!(rebuilds, [0, 3, 6, 9]);
        assert!(rebuilds.iter().all(|&s| cfg.collides(s)));
        let every = SimConfig { layer_grid_interval: 1, ..SimConfig::default() };
        assert!((0..20).all(|s| every.rebuilds_grid(s) == every.collides(s)));
    }

    #[test]
    fn max_substeps_covers_the_longest_instance() {
        let cfg = SimConfig::default();
        let (_, params) = cfg.reference_batch(1, 0..50);
        let steps = cfg.max_substeps(&params);
        // Longer substeps once settling: each instance's clock must reach its settle cap.
        assert!(cfg.settle_dt > cfg.dt);
        for p in &params {
            let end = scenario::step_time(p, scenario::settle_step(p, cfg.dt), steps, cfg.dt);
            assert!(end >= scenario::settle_start(p) + p.t_settle_max, "{end} s");
        }
        assert_eq!(steps % cfg.check_interval, 0);
    }
}
