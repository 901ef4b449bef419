//! The reference scenario: press near the bottom-left corner, push towards the centre, lift, settle.

use super::layout::InstanceParams;
use super::{model, SimConfig};
use crate::cloth::{self, EFFECTOR_RADIUS};
use crate::infra::rng::SplitMix64;
use serde::{Deserialize, Serialize};

/// How pushes are drawn and executed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioConfig {
    /// The press point lies within this distance of the bottom-left corner, on the cloth, m.
    pub press_radius: f32,
    /// Push directions are uniform in [min_angle, max_angle], degrees from the bottom edge (+x).
    pub min_angle_deg: f32,
    pub max_angle_deg: f32,
    /// Push distances are uniform in [min_distance, max_distance], m. The minimum keeps every
    /// sample visibly deformed: a push under 1 cm moves the corner by less than three pixels at
    /// 256² and leaves a label that the image cannot support.
    pub min_distance: f32,
    pub max_distance: f32,
    /// Effector speed while pushing, m/s.
    pub push_speed: f32,
    /// How far the effector's lowest point sinks below the cloth's top surface while pressing, m.
    pub press_depth: f32,
    /// Clearance of the effector's lowest point above the cloth while hovering, m.
    pub hover_clearance: f32,
    /// Durations of the descent onto the cloth, of the hold at the end of the push (the cloth
    /// relaxes while the corner is still pressed, so it springs back less once released), and of
    /// the lift, s.
    pub descend_time: f32,
    pub dwell_time: f32,
    pub lift_time: f32,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            press_radius: 0.004,
            min_angle_deg: 15.0,
            max_angle_deg: 75.0,
            min_distance: 0.01,
            max_distance: 0.07,
            push_speed: 0.15,
            press_depth: 0.0006,
            hover_clearance: 0.002,
            descend_time: 0.015,
            dwell_time: 0.0,
            lift_time: 0.015,
        }
    }
}

impl ScenarioConfig {
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str| Err(crate::Error::Config(what.to_string()));
        let v = [
            self.press_radius,
            self.min_angle_deg,
            self.max_angle_deg,
            self.min_distance,
            self.max_distance,
            self.push_speed,
            self.press_depth,
            self.hover_clearance,
            self.descend_time,
            self.dwell_time,
            self.lift_time,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return bad("scenario parameters must be finite numbers");
        }
        if !(0.0..=0.02).contains(&self.press_radius) {
            return bad("press_radius must be within 0..20 mm");
        }
        if !(0.0 <= self.min_angle_deg && self.min_angle_deg <= self.max_angle_deg && self.max_angle_deg <= 90.0) {
            return bad("push angles must satisfy 0 ≤ min_angle_deg ≤ max_angle_deg ≤ 90");
        }
        if !(0.0 < self.min_distance && self.min_distance <= self.max_distance && self.max_distance <= 0.1) {
            return bad("push distances must satisfy 0 < min_distance ≤ max_distance ≤ 0.1 m");
        }
        if !(0.005..=2.0).contains(&self.push_speed) {
            return bad("push_speed must be within 0.005..2 m/s");
        }
        if !(0.0..=0.002).contains(&self.press_depth) {
            return bad("press_depth must be within 0..2 mm");
        }
        if self.hover_clearance < 0.0 || self.descend_time <= 0.0 || self.lift_time <= 0.0 || self.dwell_time < 0.0 {
            return bad("hover_clearance and dwell_time must be ≥ 0, descend/lift times > 0");
        }
        Ok(())
    }
}

/// Where on the flat cloth a push presses: a corner, a point on an edge, or an interior point.
/// Corners and edges are numbered counter-clockwise from the bottom-left corner (−x, −y) and the
/// bottom edge (−y).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PushOrigin {
    Corner(u8),
    Edge(u8),
    Interior,
}

impl PushOrigin {
    /// How `labels.csv` names it.
    pub fn name(self) -> &'static str {
        const CORNERS: [&str; 4] = ["corner-bl", "corner-br", "corner-tr", "corner-tl"];
        const EDGES: [&str; 4] = ["edge-bottom", "edge-right", "edge-top", "edge-left"];
        match self {
            Self::Corner(k) => CORNERS[k as usize & 3],
            Self::Edge(k) => EDGES[k as usize & 3],
            Self::Interior => "interior",
        }
    }

    /// The particle at this corner, if it is one.
    pub fn corner_particle(self) -> Option<u32> {
        let n = cloth::GRID_N - 1;
        match self {
            Self::Corner(k) => Some(
                [
                    cloth::particle_index(0, 0),
                    cloth::particle_index(n, 0),
                    cloth::particle_index(n, n),
                    cloth::particle_index(0, n),
                ][k as usize & 3],
            ),
            _ => None,
        }
    }

    /// The cloth's four corner particles, in corner order (`Corner(0)` to `Corner(3)`).
    pub fn corner_particles() -> impl Iterator<Item = usize> {
        (0..4u8).filter_map(|k| Self::Corner(k).corner_particle()).map(|p| p as usize)
    }
}

/// One drawn push, in world coordinates (m) and its draw parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Push {
    pub seed: u64,
    pub index: u64,
    /// What is pressed.
    pub origin: PushOrigin,
    /// Rest position on the flat cloth of the point the push is measured from: the corner for a
    /// corner push, else the press point itself, world xy, m.
    pub anchor: [f32; 2],
    /// Press point minus the anchor, m.
    pub press_offset: [f32; 2],
    /// Push direction, degrees from +x.
    pub angle_deg: f32,
    /// Push length, m.
    pub distance: f32,
    /// Effector centre where the push starts and ends, m.
    pub start: [f32; 3],
    pub end: [f32; 3],
}

/// The lifts the supervisor tries every candidate motion with, m: a press and lifting grasps (a
/// policy's grasp classes are these, in this order).
pub const SUPERVISOR_LIFTS: [f32; 3] = [0.0, 0.015, 0.025];

/// Where a push presses and goes, relative to its anchor.
#[derive(Clone, Copy, Debug)]
pub struct PushPath {
    /// The press point minus the anchor (world xy, m).
    pub press_offset: [f32; 2],
    /// The direction from +x.
    pub angle_deg: f32,
    /// The length (m).
    pub distance: f32,
}

impl Push {
    /// Draws instance `index` of the batch seeded by `seed`; independent of every other instance.
    pub fn draw(cfg: &ScenarioConfig, material: &cloth::Material, seed: u64, index: u64) -> Self {
        let mut rng = SplitMix64::for_instance(seed, index);
        // Uniform over the quarter disc around the corner that lies on the cloth.
        let r = cfg.press_radius as f64 * rng.next_f64().sqrt();
        let phi = rng.uniform(0.0, std::f64::consts::FRAC_PI_2);
        let angle = rng.uniform(cfg.min_angle_deg as f64, cfg.max_angle_deg as f64);
        let distance = rng.uniform(cfg.min_distance as f64, cfg.max_distance as f64) as f32;
        Self::new(cfg, material, seed, index, [(r * phi.cos()) as f32, (r * phi.sin()) as f32], angle as f32, distance)
    }

    /// A push from the bottom-left corner with given parameters (used to replay or to script a
    /// motion).
    pub fn new(
        cfg: &ScenarioConfig,
        material: &cloth::Material,
        seed: u64,
        index: u64,
        press_offset: [f32; 2],
        angle_deg: f32,
        distance: f32,
    ) -> Self {
        let path = PushPath { press_offset, angle_deg, distance };
        Self::from_origin(cfg, material, (seed, index), PushOrigin::Corner(0), material.corner_xy(), path)
    }

    /// A push from any origin: `anchor` is its rest point (world xy, m).
    pub fn from_origin(
        cfg: &ScenarioConfig,
        material: &cloth::Material,
        (seed, index): (u64, u64),
        origin: PushOrigin,
        anchor: [f32; 2],
        path: PushPath,
    ) -> Self {
        let PushPath { press_offset, angle_deg, distance } = path;
        let press_z = press_height(cfg, material);
        let (s, c) = angle_deg.to_radians().sin_cos();
        let start = [anchor[0] + press_offset[0], anchor[1] + press_offset[1], press_z];
        let end = [start[0] + distance * c, start[1] + distance * s, press_z];
        Self { seed, index, origin, anchor, press_offset, angle_deg, distance, start, end }
    }

    /// The pressed material's place on the flat cloth (world xy, m): the anchor plus the press
    /// offset. On the flat cloth it is where the push starts.
    pub fn press_rest(&self) -> [f32; 2] {
        [self.anchor[0] + self.press_offset[0], self.anchor[1] + self.press_offset[1]]
    }

    /// This push (drawn for the flat cloth) executed on the cloth as it now lies: the effector
    /// presses the material of [`Self::press_rest`] where `positions` hold it, at its height (the
    /// top of that layer, so a push onto a fold presses the top layer only), and moves the push's
    /// distance along its direction. The anchor and offset keep their flat-cloth values.
    pub fn placed_on(&self, cfg: &ScenarioConfig, material: &cloth::Material, positions: &[[f32; 4]]) -> Self {
        let at = cloth::mesh::material_point(material, positions, self.press_rest());
        let z = press_height(cfg, material) + (at.z - material.thickness).max(0.0);
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        Self { start: [at.x, at.y, z], end: [at.x + self.distance * c, at.y + self.distance * s, z], ..self.clone() }
    }

    /// Where the anchor (the corner, or the press point) ends if it follows the effector: the end
    /// point minus the anchor's offset from the press point, world xy (m).
    pub fn anchor_end(&self) -> [f32; 2] {
        [self.end[0] - self.press_offset[0], self.end[1] - self.press_offset[1]]
    }

    /// Where the anchor is in the cloth `positions`: the pressed corner's particle, or the material
    /// that lay at the press point (world, m), in a cloth of material `m`.
    pub fn anchor_position(&self, m: &cloth::Material, positions: &[[f32; 4]]) -> glam::Vec3 {
        match self.origin.corner_particle() {
            Some(p) => glam::Vec4::from(positions[p as usize]).truncate(),
            None => cloth::mesh::material_point(m, positions, self.anchor),
        }
    }

    /// Packs this push, the batch's material and the solver settings into the GPU's per-instance
    /// record.
    pub fn instance_params(&self, sim: &SimConfig) -> InstanceParams {
        self.instance_params_with(sim, &sim.material)
    }

    /// The same with this instance's own material.
    pub fn instance_params_with(&self, sim: &SimConfig, m: &cloth::Material) -> InstanceParams {
        let s = &sim.scenario;
        // A push placed on a fold presses (and hovers) that much higher: 0 on the flat cloth.
        let lift = self.start[2] - press_height(s, m);
        let ([corner_x, corner_y], [cell_x, cell_y], longer) = (m.corner_xy(), m.cell(), m.longer_cell());
        let hash_cell = model::hash_cell(model::layer_reach(longer));
        InstanceParams {
            start_x: self.start[0],
            start_y: self.start[1],
            end_x: self.end[0],
            end_y: self.end[1],
            press_z: self.start[2],
            hover_z: 2.0 * m.thickness + m.roughness + EFFECTOR_RADIUS + s.hover_clearance + lift,
            t_descend: s.descend_time,
            t_push: self.distance / s.push_speed,
            t_dwell: s.dwell_time,
            t_lift: s.lift_time,
            t_settle_max: sim.settle_time_max,
            settle_speed: sim.settle_speed,
            inv_mass: 1.0 / m.particle_mass(),
            gravity: m.gravity,
            damping: m.damping,
            thickness: m.thickness,
            roughness: m.roughness,
            stretch_compliance: m.stretch_compliance,
            shear_compliance: m.shear_compliance,
            bend_compliance: m.bend_compliance,
            compression_compliance: m.compression_compliance,
            settle_compression_compliance: m.settle_compression_compliance,
            constraint_damping: m.constraint_damping,
            self_friction: m.self_friction,
            self_distance: m.self_distance,
            table_mu_s: m.table_static_friction,
            table_mu_k: m.table_kinetic_friction,
            effector_mu_s: m.effector_static_friction,
            effector_mu_k: m.effector_kinetic_friction,
            relaxation: sim.relaxation,
            press_depth: s.press_depth,
            // The grip holds the pressed material, named by its place on the flat cloth.
            grip_x: self.press_rest()[0],
            grip_y: self.press_rest()[1],
            settle_dt: sim.settle_dt,
            settle_relaxation: sim.settle_relaxation,
            corner_x,
            corner_y,
            cell_x,
            cell_y,
            cell_diagonal: m.cell_diagonal(),
            layer_reach: model::layer_reach(longer),
            effector_reach: model::effector_reach(longer),
            grip_zone: model::grip_zone(longer),
            hash_cell,
            layer_list_reach_sq: hash_cell * hash_cell,
            grip_lift: 0.0,
            _pad2: 0.0,
            _pad3: 0.0,
        }
    }
}

/// Effector centre height while pressing: its lowest point `press_depth` below the cloth's top.
pub fn press_height(cfg: &ScenarioConfig, material: &cloth::Material) -> f32 {
    2.0 * material.thickness + EFFECTOR_RADIUS - cfg.press_depth
}

/// Time from the start until the lift ends and settling begins, s.
pub fn settle_start(p: &InstanceParams) -> f32 {
    p.t_descend + p.t_push + p.t_dwell + p.t_lift
}

/// The first substep of settling when the motion's substeps are `dt` long (s): the first whose
/// start, step × dt, is past [`settle_start`]. From it on substeps are `settle_dt` long.
/// (`common.wgsl::settle_step`; a search rather than a division, which WGSL does not round
/// exactly.)
pub fn settle_step(p: &InstanceParams, dt: f32) -> u32 {
    let t = settle_start(p);
    let mut s = ((t / dt).floor() - 1.0).max(0.0) as u32;
    while s as f32 * dt <= t {
        s += 1;
    }
    s
}

/// Start time of substep `step` of an instance whose settling begins at substep `s0`, s.
pub fn step_time(p: &InstanceParams, s0: u32, step: u32, dt: f32) -> f32 {
    if step <= s0 {
        step as f32 * dt
    } else {
        s0 as f32 * dt + (step - s0) as f32 * p.settle_dt
    }
}

/// Length of substep `step` of an instance whose settling begins at substep `s0`, s.
pub fn step_dt(p: &InstanceParams, s0: u32, step: u32, dt: f32) -> f32 {
    if step >= s0 {
        p.settle_dt
    } else {
        dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Settling starts at the first substep whose start is past the lift, as it did when all
    /// substeps had one length; from there the clock advances by `settle_dt`.
    #[test]
    fn the_settle_clock_starts_after_the_lift() {
        let sim = SimConfig::default();
        let dt = sim.dt;
        for i in 0..200 {
            let p = Push::draw(&sim.scenario, &sim.material, 9, i).instance_params(&sim);
            let s0 = settle_step(&p, dt);
            assert!(s0 as f32 * dt > settle_start(&p) && (s0 - 1) as f32 * dt <= settle_start(&p), "push {i}: {s0}");
            assert_eq!(step_time(&p, s0, s0 - 1, dt), (s0 - 1) as f32 * dt);
            assert_eq!((step_dt(&p, s0, s0 - 1, dt), step_dt(&p, s0, s0, dt)), (dt, sim.settle_dt));
            let later = step_time(&p, s0, s0 + 10, dt) - step_time(&p, s0, s0, dt);
            assert!((later - 10.0 * sim.settle_dt).abs() < 1e-6, "{later}");
        }
    }

    /// Placed on the flat cloth, a push is the push as drawn: it presses the same material at the
    /// same height and grips it by the same rest point. On a fold it presses the top layer.
    #[test]
    fn a_push_placed_on_the_flat_cloth_is_the_drawn_push() {
        let sim = SimConfig::default();
        let m = &sim.material;
        let flat = m.flat();
        for i in 0..50 {
            let p = Push::draw(&sim.scenario, m, 3, i);
            let q = p.placed_on(&sim.scenario, m, &flat);
            for k in 0..2 {
                assert!((q.start[k] - p.start[k]).abs() < 1e-6 && (q.end[k] - p.end[k]).abs() < 1e-6, "{p:?} {q:?}");
            }
            assert_eq!(q.start[2], p.start[2]);
            let (a, b) = (p.instance_params(&sim), q.instance_params(&sim));
            assert_eq!((a.grip_x, a.grip_y, a.hover_z, a.press_z), (b.grip_x, b.grip_y, b.hover_z, b.press_z));
            let mut folded = flat.clone();
            folded.iter_mut().for_each(|x| x[2] += 0.003);
            let r = p.placed_on(&sim.scenario, m, &folded);
            assert!(
                (r.start[2] - p.start[2] - 0.003).abs() < 1e-6
                    && (r.instance_params(&sim).hover_z - a.hover_z - 0.003).abs() < 1e-6
            );
        }
    }

    #[test]
    fn draws_cover_the_documented_ranges() {
        let cfg = ScenarioConfig::default();
        let m = cloth::Material::default();
        let [cx, cy] = m.corner_xy();
        let pushes: Vec<Push> = (0..2000).map(|i| Push::draw(&cfg, &m, 42, i)).collect();
        for p in &pushes {
            let r = (p.press_offset[0].powi(2) + p.press_offset[1].powi(2)).sqrt();
            assert!(r <= cfg.press_radius + 1e-6);
            assert!(p.press_offset[0] >= 0.0 && p.press_offset[1] >= 0.0, "press point on the cloth");
            assert!((15.0..=75.0).contains(&p.angle_deg));
            assert!((0.01..=0.07).contains(&p.distance));
            assert!(
                (p.start[0] - cx - p.press_offset[0]).abs() < 1e-6
                    && (p.start[1] - cy - p.press_offset[1]).abs() < 1e-6
            );
            let moved = ((p.end[0] - p.start[0]).powi(2) + (p.end[1] - p.start[1]).powi(2)).sqrt();
            assert!((moved - p.distance).abs() < 1e-5);
        }
        let max_angle = pushes.iter().map(|p| p.angle_deg).fold(0.0, f32::max);
        let min_angle = pushes.iter().map(|p| p.angle_deg).fold(90.0, f32::min);
        assert!(max_angle > 74.0 && min_angle < 16.0);
        // Re-drawing one instance alone gives the same push.
        assert_eq!(Push::draw(&cfg, &m, 42, 1234), pushes[1234]);
    }
}
