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

/// Why an instance is flagged. Its text (`Display`) is what `labels.csv`'s `health_flags` column
/// holds, joined by "; ".
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HealthFlag {
    /// A position or velocity became NaN or infinite.
    NonFinite,
    /// An edge away from the grip stretched past the limit during the run (fractions).
    Strain { strain: f32, limit: f32 },
    /// An edge of the final cloth is stretched past the limit (fractions).
    RestStrain { strain: f32, limit: f32 },
    /// A particle went below its rest height, m.
    Table { depth: f32 },
    /// The cloth went into the effector beyond the press, m.
    Effector { depth: f32, limit: f32 },
    /// A hash cell or a layer list had more entries than room: the run is no longer reproducible.
    Overflow,
    /// Edge/triangle pairs of the final mesh that cross.
    SelfIntersection { pairs: u32 },
    /// The corner ended this far from where the push left it, m (the push sprang back).
    Corner { error: f32 },
}

impl std::fmt::Display for HealthFlag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::NonFinite => write!(f, "non-finite position or velocity"),
            Self::Strain { strain, limit } => write!(
                f,
                "edge strain {:.1}% away from the grip during the run (limit {:.0}%)",
                100.0 * strain,
                100.0 * limit
            ),
            Self::RestStrain { strain, limit } => {
                write!(f, "rest strain {:.1}% (limit {:.0}%)", 100.0 * strain, 100.0 * limit)
            }
            Self::Table { depth } => write!(f, "{:.2} mm into the table", 1e3 * depth),
            Self::Effector { depth, limit } => {
                write!(f, "{:.2} mm into the effector (limit {:.2} mm)", 1e3 * depth, 1e3 * limit)
            }
            Self::Overflow => write!(f, "self-collision hash cell or layer list overflowed"),
            Self::SelfIntersection { pairs } => write!(f, "{pairs} self-intersecting edge/triangle pairs"),
            Self::Corner { error } => write!(f, "corner ended {:.1} mm from where the push left it", 1e3 * error),
        }
    }
}

/// The `health_flags` text of a list of flags.
pub fn flags_text(flags: &[HealthFlag]) -> String {
    flags.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("; ")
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
    /// Largest structural edge shortening of the final cloth, 1 − length/rest.
    pub rest_compression: f32,
    /// The fastest particle's speed over the last check's interval, m/s: what the settle test
    /// read when the run ended (below `settle_speed` where it settled; the cloth's kinetic energy
    /// is at most half its mass times its square).
    pub final_speed: f32,
    pub max_ground_penetration: f32,
    pub max_effector_penetration: f32,
    pub hash_overflow: bool,
    pub self_intersections: u32,
    /// Why the instance is flagged; empty when healthy.
    pub flags: Vec<HealthFlag>,
}

impl Health {
    pub fn ok(&self) -> bool {
        self.flags.is_empty()
    }

    /// The health of a cloth's last push after `earlier` pushes of it: the extremes over every
    /// push, the final state's measures (rest strain and compression, crossings, settled, final
    /// speed) from the last one.
    /// A flag raised while an earlier push ran is kept unless the last push raised its kind too;
    /// an earlier final state's flags (rest strain, crossings) are superseded.
    pub fn after(mut self, earlier: &Health) -> Health {
        let kind = std::mem::discriminant::<HealthFlag>;
        let during =
            |f: &&HealthFlag| !matches!(f, HealthFlag::RestStrain { .. } | HealthFlag::SelfIntersection { .. });
        let kept: Vec<HealthFlag> = earlier
            .flags
            .iter()
            .filter(during)
            .filter(|f| !self.flags.iter().any(|g| kind(g) == kind(f)))
            .copied()
            .collect();
        self.flags.splice(0..0, kept);
        self.non_finite |= earlier.non_finite;
        self.hash_overflow |= earlier.hash_overflow;
        self.substeps += earlier.substeps;
        self.max_strain = self.max_strain.max(earlier.max_strain);
        self.max_strain_off_grip = self.max_strain_off_grip.max(earlier.max_strain_off_grip);
        self.max_ground_penetration = self.max_ground_penetration.max(earlier.max_ground_penetration);
        self.max_effector_penetration = self.max_effector_penetration.max(earlier.max_effector_penetration);
        self
    }
}

/// Assesses one finished instance of material `m` from its GPU state and final positions.
pub fn assess(
    cfg: &SimConfig,
    m: &crate::cloth::Material,
    limits: &HealthLimits,
    st: &InstanceState,
    positions: &[[f32; 4]],
) -> Health {
    let non_finite = st.non_finite != 0 || positions.iter().any(|p| p.iter().any(|c| !c.is_finite()));
    let (rest_strain, rest_compression, self_intersections) = if non_finite {
        (f32::NAN, f32::NAN, 0)
    } else {
        (
            mesh::max_structural_strain(m, positions),
            mesh::max_structural_compression(m, positions),
            mesh::self_intersections(positions),
        )
    };
    let mut flags = Vec::new();
    if non_finite {
        flags.push(HealthFlag::NonFinite);
    }
    if st.max_strain_off_grip > limits.max_strain {
        flags.push(HealthFlag::Strain { strain: st.max_strain_off_grip, limit: limits.max_strain });
    }
    if rest_strain > limits.max_rest_strain {
        flags.push(HealthFlag::RestStrain { strain: rest_strain, limit: limits.max_rest_strain });
    }
    if st.max_ground_penetration > limits.max_ground_penetration {
        flags.push(HealthFlag::Table { depth: st.max_ground_penetration });
    }
    let effector_limit = cfg.scenario.press_depth + limits.effector_slack;
    if st.max_effector_penetration > effector_limit {
        flags.push(HealthFlag::Effector { depth: st.max_effector_penetration, limit: effector_limit });
    }
    if st.hash_overflow != 0 {
        flags.push(HealthFlag::Overflow);
    }
    if self_intersections > 0 {
        flags.push(HealthFlag::SelfIntersection { pairs: self_intersections });
    }
    Health {
        non_finite,
        settled: st.settled != 0,
        substeps: st.done_step,
        max_strain: st.max_strain,
        max_strain_off_grip: st.max_strain_off_grip,
        rest_strain,
        rest_compression,
        final_speed: st.max_speed,
        max_ground_penetration: st.max_ground_penetration,
        max_effector_penetration: st.max_effector_penetration,
        hash_overflow: st.hash_overflow != 0,
        self_intersections,
        flags,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn health(flags: Vec<HealthFlag>, substeps: u32, max_strain: f32, self_intersections: u32) -> Health {
        Health {
            non_finite: false,
            settled: true,
            substeps,
            max_strain,
            max_strain_off_grip: max_strain,
            rest_strain: 0.01,
            rest_compression: 0.01,
            final_speed: 0.001,
            max_ground_penetration: 0.0,
            max_effector_penetration: 0.0,
            hash_overflow: false,
            self_intersections,
            flags,
        }
    }

    /// Over several pushes: extremes and run-time flags of every push, the final state's own.
    #[test]
    fn health_after_earlier_pushes_keeps_their_run_but_not_their_final_state() {
        let strain = HealthFlag::Strain { strain: 0.3, limit: 0.25 };
        let crossed = HealthFlag::SelfIntersection { pairs: 2 };
        let first = health(vec![strain, crossed], 100, 0.3, 2);
        let second = health(vec![], 50, 0.1, 0).after(&first);
        assert_eq!((second.substeps, second.max_strain, second.self_intersections), (150, 0.3, 0));
        assert_eq!(second.flags, vec![strain], "the crossing was undone by the second push; the strain happened");
        let again = health(vec![HealthFlag::Strain { strain: 0.4, limit: 0.25 }], 50, 0.4, 0).after(&first);
        assert_eq!(again.flags.len(), 1, "one strain flag, the later one's: {:?}", again.flags);
    }

    /// These texts are what `labels.csv` holds: a change here changes every flagged row's bytes.
    #[test]
    fn flag_texts_are_the_labels_csv_ones() {
        let flags = [
            HealthFlag::NonFinite,
            HealthFlag::Strain { strain: 0.3124, limit: 0.25 },
            HealthFlag::RestStrain { strain: 0.031, limit: 0.02 },
            HealthFlag::Table { depth: 2.5e-4 },
            HealthFlag::Effector { depth: 0.00213, limit: 0.0016 },
            HealthFlag::Overflow,
            HealthFlag::SelfIntersection { pairs: 3 },
            HealthFlag::Corner { error: 0.0186 },
        ];
        assert_eq!(
            flags_text(&flags),
            "non-finite position or velocity; edge strain 31.2% away from the grip during the run (limit 25%); rest strain 3.1% (limit 2%); \
             0.25 mm into the table; 2.13 mm into the effector (limit 1.60 mm); self-collision hash cell or layer list overflowed; \
             3 self-intersecting edge/triangle pairs; corner ended 18.6 mm from where the push left it"
        );
    }
}
