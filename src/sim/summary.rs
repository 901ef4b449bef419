//! What `cloth-gpu simulate` reports about a batch: substeps, wall time, settled count and the
//! health flags counted by kind, as text or JSON, and the final cloths as OBJ meshes.

use super::health::{self, Health, HealthFlag};
use super::scenario::Push;
use crate::{Error, Result};
use std::fmt;
use std::path::Path;

/// A simulated batch, assessed.
#[derive(Clone, Debug)]
pub struct SimSummary {
    pub instances: u64,
    pub seed: u64,
    pub first: u64,
    /// Substeps the longest-running chunk executed.
    pub substeps: u32,
    /// Substep lengths while the effector is in play and settling, s.
    pub dt: f32,
    pub settle_dt: f32,
    pub settle_time_max: f32,
    pub wall_s: f64,
    pub adapter: String,
    /// Who stepped it: "gpu" or "cpu" (`Stepper::name`).
    pub stepper: String,
    /// Per instance, its push (index) and health.
    pub pushes: Vec<Push>,
    pub healths: Vec<Health>,
}

impl SimSummary {
    pub fn settled(&self) -> usize {
        self.healths.iter().filter(|h| h.settled).count()
    }

    /// (push index, flags) of the flagged instances.
    pub fn flagged(&self) -> Vec<(u64, &[HealthFlag])> {
        self.healths
            .iter()
            .zip(&self.pushes)
            .filter(|(h, _)| !h.ok())
            .map(|(h, p)| (p.index, h.flags.as_slice()))
            .collect()
    }

    /// Instances with at least one flag `is` accepts.
    pub fn count_flag(&self, is: impl Fn(&HealthFlag) -> bool) -> usize {
        self.healths.iter().filter(|h| h.flags.iter().any(&is)).count()
    }

    fn most(&self, f: impl Fn(&Health) -> f32) -> f32 {
        self.healths.iter().map(f).fold(0.0, f32::max)
    }

    /// One JSON object (what `simulate --json` prints).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "instances": self.instances, "seed": self.seed, "first": self.first, "substeps": self.substeps, "dt_s": self.dt, "settle_dt_s": self.settle_dt,
            "wall_s": self.wall_s, "adapter": self.adapter, "stepper": self.stepper, "settled": self.settled(), "flagged": self.flagged().len(),
            "flags": self.flagged().iter().map(|(i, f)| serde_json::json!({"index": i, "reasons": f.iter().map(|x| x.to_string()).collect::<Vec<_>>()})).collect::<Vec<_>>(),
            "max_rest_strain": self.most(|h| h.rest_strain),
        })
    }

    /// Writes each final cloth of `positions` as `cloth_sSEED_INDEX.obj` into `dir`, its push and
    /// health in the header.
    pub fn export_meshes(&self, dir: &Path, positions: &[[f32; 4]]) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let np = crate::cloth::PARTICLES as usize;
        for (k, (push, h)) in self.pushes.iter().zip(&self.healths).enumerate() {
            let path = dir.join(format!("cloth_s{}_{:06}.obj", self.seed, push.index));
            let comment = format!(
                "cloth-gpu {} seed {} index {}\npush: press offset ({:.2}, {:.2}) mm, angle {:.1} deg, distance {:.1} mm\neffector start {:?} end {:?} (m)\nhealth: {}",
                env!("CARGO_PKG_VERSION"),
                self.seed,
                push.index,
                1e3 * push.press_offset[0],
                1e3 * push.press_offset[1],
                push.angle_deg,
                1e3 * push.distance,
                push.start,
                push.end,
                if h.ok() { "ok".to_string() } else { health::flags_text(&h.flags) }
            );
            crate::cloth::mesh::write_obj(&path, &positions[k * np..(k + 1) * np], &comment)?;
        }
        Ok(())
    }
}

impl fmt::Display for SimSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.instances;
        let flagged = self.flagged();
        writeln!(
            f,
            "instances        {n} (seed {}, indices {}..{})",
            self.seed,
            self.first,
            self.first.saturating_add(n)
        )?;
        writeln!(
            f,
            "substeps         {} ({:.1} ms while the effector is in play, {:.1} ms settling)",
            self.substeps,
            1e3 * self.dt,
            1e3 * self.settle_dt
        )?;
        writeln!(
            f,
            "wall time        {:.2} s ({:.1} samples/s, stepped on {})",
            self.wall_s,
            n as f64 / self.wall_s,
            self.stepper
        )?;
        writeln!(
            f,
            "settled          {}/{n} (the rest hit the {:.1} s settle cap)",
            self.settled(),
            self.settle_time_max
        )?;
        writeln!(f, "health           {} ok, {} flagged", self.healths.len() - flagged.len(), flagged.len())?;
        writeln!(f, "  non-finite     {}", self.count_flag(|x| matches!(x, HealthFlag::NonFinite)))?;
        writeln!(
            f,
            "  strain         {} (max during run {:.1}% away from the grip, {:.1}% with it; max at rest {:.2}%)",
            self.count_flag(|x| matches!(x, HealthFlag::Strain { .. } | HealthFlag::RestStrain { .. })),
            100.0 * self.most(|h| h.max_strain_off_grip),
            100.0 * self.most(|h| h.max_strain),
            100.0 * self.most(|h| h.rest_strain)
        )?;
        writeln!(f, "  table          {}", self.count_flag(|x| matches!(x, HealthFlag::Table { .. })))?;
        writeln!(f, "  effector       {}", self.count_flag(|x| matches!(x, HealthFlag::Effector { .. })))?;
        writeln!(f, "  self-intersect {}", self.healths.iter().filter(|h| h.self_intersections > 0).count())?;
        writeln!(f, "  hash overflow  {}", self.healths.iter().filter(|h| h.hash_overflow).count())?;
        for (i, fl) in flagged.iter().take(20) {
            writeln!(f, "flagged #{i}: {}", health::flags_text(fl))?;
        }
        if flagged.len() > 20 {
            writeln!(f, "... and {} more", flagged.len() - 20)?;
        }
        Ok(())
    }
}
