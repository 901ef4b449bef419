//! Per-instance health: what the GPU check recorded plus what the final shape shows. An unhealthy
//! instance is reported with its reasons and never passed on silently.

use super::layout::InstanceState;
use super::SimConfig;
use crate::cloth::mesh;
use serde::Serialize;

/// Thresholds beyond which an instance is flagged.
#[derive(Clone, Debug, Serialize)]
pub struct HealthLimits {
    /// Largest structural edge strain tolerated at any check (during the push), away from the
    /// grip (`InstanceState::max_strain_off_grip`; the edges at the grip stretch while the
    /// effector pushes, a known limitation, and are recorded in `Health::max_strain`).
    pub max_strain: f32,
    /// Largest structural edge strain tolerated after settling.
    pub max_rest_strain: f32,
    /// Deepest tolerated penetration below a particle's rest height, m.
    pub max_ground_penetration: f32,
    /// Deepest tolerated penetration into the effector beyond the press depth, m.
    pub effector_slack: f32,
}

impl Default for HealthLimits {
    fn default() -> Self {
        Self { max_strain: 0.25, max_rest_strain: 0.02, max_ground_penetration: 1e-4, effector_slack: 1e-3 }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Health {
    pub non_finite: bool,
    pub settled: bool,
    pub substeps: u32,
    /// Largest structural edge strain at any check, m/m − 1, the grip included.
    pub max_strain: f32,
    /// The same, leaving out the edges at the grip (what the limit applies to).
    pub max_strain_off_grip: f32,
    pub rest_strain: f32,
    pub max_ground_penetration: f32,
    pub max_effector_penetration: f32,
    pub hash_overflow: bool,
    pub self_intersections: u32,
    /// Why the instance is flagged; empty when healthy.
    pub flags: Vec<String>,
}

impl Health {
    pub fn ok(&self) -> bool {
        self.flags.is_empty()
    }
}

/// Assesses one finished instance from its GPU state and final positions.
pub fn assess(cfg: &SimConfig, limits: &HealthLimits, st: &InstanceState, positions: &[[f32; 4]]) -> Health {
    let non_finite = st.non_finite != 0 || positions.iter().any(|p| p.iter().any(|c| !c.is_finite()));
    let (rest_strain, self_intersections) =
        if non_finite { (f32::NAN, 0) } else { (mesh::max_structural_strain(positions), mesh::self_intersections(positions)) };
    let mut flags = Vec::new();
    if non_finite {
        flags.push("non-finite position or velocity".to_string());
    }
    if st.max_strain_off_grip > limits.max_strain {
        flags.push(format!("edge strain {:.1}% away from the grip during the run (limit {:.0}%)", 100.0 * st.max_strain_off_grip, 100.0 * limits.max_strain));
    }
    if rest_strain > limits.max_rest_strain {
        flags.push(format!("rest strain {:.1}% (limit {:.0}%)", 100.0 * rest_strain, 100.0 * limits.max_rest_strain));
    }
    if st.max_ground_penetration > limits.max_ground_penetration {
        flags.push(format!("{:.2} mm into the table", 1e3 * st.max_ground_penetration));
    }
    let effector_limit = cfg.scenario.press_depth + limits.effector_slack;
    if st.max_effector_penetration > effector_limit {
        flags.push(format!("{:.2} mm into the effector (limit {:.2} mm)", 1e3 * st.max_effector_penetration, 1e3 * effector_limit));
    }
    if st.hash_overflow != 0 {
        flags.push("self-collision hash cell or layer list overflowed".to_string());
    }
    if self_intersections > 0 {
        flags.push(format!("{self_intersections} self-intersecting edge/triangle pairs"));
    }
    Health {
        non_finite,
        settled: st.settled != 0,
        substeps: st.done_step,
        max_strain: st.max_strain,
        max_strain_off_grip: st.max_strain_off_grip,
        rest_strain,
        max_ground_penetration: st.max_ground_penetration,
        max_effector_penetration: st.max_effector_penetration,
        hash_overflow: st.hash_overflow != 0,
        self_intersections,
        flags,
    }
}
