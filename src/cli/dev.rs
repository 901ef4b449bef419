//! The hidden `cloth-gpu dev` family: maintainer tools (GPU/CPU drift, the physics report, substep
//! and per-kernel cost).

use super::{count, GpuArgs};
use clap::Subcommand;
use cloth_gpu::bench::devtools;
use std::time::Instant;

#[derive(Subcommand)]
pub enum DevWhat {
    /// Largest GPU − CPU reference difference after each substep count (should stay 0).
    Drift {
        #[arg(long, default_value_t = 7)]
        seed: u64,
        #[arg(long, default_value_t = 2, value_parser = count(1024))]
        instances: u64,
        #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16,32,64,100,200,300")]
        substeps: Vec<u32>,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// Per-push outcome of the reference scenario: corner error, drift, stretch, crossings, settling.
    PhysicsReport {
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value_t = 16, value_parser = count(100_000))]
        instances: u64,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// Wall time per substep over a batch partway through the scenario (best of --repeats).
    SubstepCost {
        #[arg(long, default_value_t = 400, value_parser = count(100_000))]
        instances: u64,
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..))]
        substeps: u32,
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
        repeats: u32,
        /// Constraint kernel (default: the adapter's).
        #[arg(long, value_enum)]
        constraint_kernel: Option<cloth_gpu::sim::gpu::ConstraintKernel>,
        /// Also each kernel's cost per substep (dispatched twice, less the plain substep).
        #[arg(long)]
        per_kernel: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
}

pub fn run(what: DevWhat) -> anyhow::Result<()> {
    match what {
        DevWhat::Drift { seed, instances, substeps, gpu } => {
            let (config, ctx) = gpu.open()?;
            devtools::drift(&ctx, &config.sim, seed, instances, &substeps, &mut |r| {
                println!(
                    "{:>5} substeps: {:e} m at particle {} (gpu {:?}, cpu {:?})",
                    r.substeps, r.max_abs_diff_m, r.particle, r.gpu, r.cpu
                )
            })?;
        }
        DevWhat::PhysicsReport { seed, instances, json, gpu } => {
            let (config, ctx) = gpu.open()?;
            let t = Instant::now();
            let (rows, substeps) = devtools::physics_report(&ctx, &config.sim, seed, instances)?;
            for r in &rows {
                if json {
                    println!("{}", serde_json::to_string(r).expect("row serialises"));
                } else {
                    println!(
                        "#{:2} dist {:4.1} mm angle {:4.1}: corner err {:5.1} mm, far drift {:4.1} mm, rest strain {:4.1}%, zmax {:4.1} mm, intersect {}, settled {}",
                        r.index, r.distance_mm, r.angle_deg, r.corner_error_mm, r.far_drift_mm, r.rest_strain_pct, r.zmax_mm, r.self_intersections, r.settled as u8
                    );
                }
            }
            println!("{}, wall {:.1} s", devtools::physics_summary(&rows, substeps), t.elapsed().as_secs_f64());
        }
        DevWhat::SubstepCost { instances, substeps, repeats, constraint_kernel, per_kernel, gpu } => {
            let (config, ctx) = gpu.open()?;
            let machine = cloth_gpu::infra::machine::Machine::this().describe();
            let timing = devtools::SubstepTiming { instances, substeps, repeats };
            if per_kernel {
                devtools::kernel_cost(&ctx, &config.sim, timing, constraint_kernel, &mut |k, ms| match k {
                    None => println!(
                        "{instances} instances, {substeps} substeps: {ms:.1} ms/substep (best of {repeats}; {machine})"
                    ),
                    Some(k) => println!(
                        "  {:<12} {:>6.1} ms/substep (substep with it twice: {ms:.1} ms)",
                        format!("{:?}", k.kernel).to_lowercase(),
                        k.ms_per_substep
                    ),
                })?;
            } else {
                let ms = devtools::substep_cost(&ctx, &config.sim, timing, constraint_kernel)?;
                println!(
                    "{instances} instances, {substeps} substeps: {ms:.1} ms/substep (best of {repeats}; {machine})"
                );
            }
        }
    }
    Ok(())
}
