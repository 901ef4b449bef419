//! Maintainer tools behind the hidden `cloth-gpu dev` command: how far the GPU drifts from the CPU
//! reference, a per-push physics report, and the wall time of a substep. Their output is for
//! people tuning the solver; findings go to docs/experiments.md.

use crate::cloth::{mesh, GRID_N, PARTICLES};
use crate::infra::gpu_context::GpuContext;
use crate::sim::gpu::{ConstraintKernel, Kernel, Simulator};
use crate::sim::{cpu, scenario, SimConfig};
use crate::Result;

/// Largest coordinate difference between the GPU and the CPU reference after `steps` substeps of
/// `count` pushes of `seed`, m, and where.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DriftRow {
    pub substeps: u32,
    pub max_abs_diff_m: f32,
    pub particle: usize,
    pub gpu: [f32; 4],
    pub cpu: [f32; 4],
}

pub fn drift(
    ctx: &GpuContext,
    cfg: &SimConfig,
    seed: u64,
    count: u64,
    steps: &[u32],
    emit: &mut dyn FnMut(&DriftRow),
) -> Result<()> {
    let (_, params) = cfg.reference_batch(seed, 0..count);
    let sim = Simulator::new(ctx);
    for &n in steps {
        let g = sim.run_chunk(ctx, cfg, &params, None, Some(n), &mut |_| {})?.read_positions(ctx)?;
        let c = cpu::run(cfg, &params, Some(n))?.positions;
        let (mut d, mut at) = (0f32, 0);
        for (k, (a, b)) in g.iter().zip(&c).enumerate() {
            for i in 0..3 {
                // A NaN on one side counts as the largest difference.
                let e = if (a[i] - b[i]).is_nan() { f32::INFINITY } else { (a[i] - b[i]).abs() };
                if e > d {
                    (d, at) = (e, k);
                }
            }
        }
        emit(&DriftRow { substeps: n, max_abs_diff_m: d, particle: at, gpu: g[at], cpu: c[at] });
    }
    Ok(())
}

/// One push's outcome in [`physics_report`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct PushOutcome {
    pub index: u64,
    pub distance_mm: f32,
    pub angle_deg: f32,
    /// How far the corner ended from where the push left it, mm.
    pub corner_error_mm: f32,
    /// How far the far corner drifted from its rest place, mm.
    pub far_drift_mm: f32,
    /// Largest structural stretch of the final cloth, %; and the largest compression, %.
    pub rest_strain_pct: f32,
    pub compression_pct: f32,
    pub zmax_mm: f32,
    pub self_intersections: u32,
    pub settled: bool,
    /// Substeps from the lift to done.
    pub settle_substeps: u32,
    pub done_step: u32,
}

/// The reference scenario for `count` pushes of `seed` on the GPU, each push's outcome: for tuning
/// the solver against corners, stretch, crossings and settling.
pub fn physics_report(ctx: &GpuContext, cfg: &SimConfig, seed: u64, count: u64) -> Result<(Vec<PushOutcome>, u32)> {
    let (pushes, params) = cfg.reference_batch(seed, 0..count);
    let out = Simulator::new(ctx).run(ctx, cfg, &params, &mut |_| {})?;
    let [fx, fy] = cfg.material.rest_xy(GRID_N - 1, GRID_N - 1);
    let rows = pushes
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let x = out.instance_positions(k);
            let e = p.anchor_end();
            let f = x[(PARTICLES - 1) as usize];
            PushOutcome {
                index: p.index,
                distance_mm: 1e3 * p.distance,
                angle_deg: p.angle_deg,
                corner_error_mm: 1e3 * ((x[0][0] - e[0]).powi(2) + (x[0][1] - e[1]).powi(2)).sqrt(),
                far_drift_mm: 1e3 * ((f[0] - fx).powi(2) + (f[1] - fy).powi(2)).sqrt(),
                rest_strain_pct: 100.0 * mesh::max_structural_strain(&cfg.material, x),
                compression_pct: -100.0 * mesh::structural_strains(&cfg.material, x).fold(0.0, f32::min),
                zmax_mm: 1e3 * x.iter().map(|p| p[2]).fold(0.0, f32::max),
                self_intersections: mesh::self_intersections(x),
                settled: out.states[k].settled != 0,
                settle_substeps: out.states[k].done_step.saturating_sub(scenario::settle_step(&params[k], cfg.dt)),
                done_step: out.states[k].done_step,
            }
        })
        .collect();
    Ok((rows, out.substeps))
}

/// The summary line of a [`physics_report`].
pub fn physics_summary(rows: &[PushOutcome], substeps: u32) -> String {
    let n = rows.len().max(1) as f32;
    let mean = |f: &dyn Fn(&PushOutcome) -> f32| rows.iter().map(f).sum::<f32>() / n;
    let max = |f: &dyn Fn(&PushOutcome) -> f32| rows.iter().map(f).fold(0.0, f32::max);
    let count = |f: &dyn Fn(&PushOutcome) -> bool| rows.iter().filter(|r| f(r)).count();
    let mut rest: Vec<f32> = rows.iter().map(|r| r.rest_strain_pct).collect();
    rest.sort_by(f32::total_cmp);
    let mut squeeze: Vec<f32> = rows.iter().map(|r| r.compression_pct).collect();
    squeeze.sort_by(f32::total_cmp);
    let median = |v: &[f32]| v.get(v.len() / 2).copied().unwrap_or(0.0);
    let mut hist = [0u32; 11];
    for r in rows {
        hist[(r.settle_substeps as usize / 20).min(10)] += 1;
    }
    format!(
        "MEAN corner err {:.1} mm (within 5 mm: {}, 1 cm: {}), far drift {:.1} mm, rest strain {:.2}% (median {:.2}, max {:.2}, under 1%: {}), compression median {:.2}% max {:.2}%, intersecting {}/{}, settled {}/{}, substeps {substeps} (mean active {:.0}); settle substeps mean {:.1}, histogram per 20: {hist:?}",
        mean(&|r| r.corner_error_mm),
        count(&|r| r.corner_error_mm <= 5.0),
        count(&|r| r.corner_error_mm <= 10.0),
        mean(&|r| r.far_drift_mm),
        mean(&|r| r.rest_strain_pct),
        median(&rest),
        max(&|r| r.rest_strain_pct),
        count(&|r| r.rest_strain_pct < 1.0),
        median(&squeeze),
        max(&|r| r.compression_pct),
        count(&|r| r.self_intersections > 0),
        rows.len(),
        count(&|r| r.settled),
        rows.len(),
        mean(&|r| r.done_step as f32),
        mean(&|r| r.settle_substeps as f32),
    )
}

/// What a substep timing runs: `instances` cloths of seed 1 for their first `substeps` substeps,
/// best of `repeats` (runs on a shared 2-core machine are noisy).
#[derive(Clone, Copy, Debug)]
pub struct SubstepTiming {
    pub instances: u64,
    pub substeps: u32,
    pub repeats: u32,
}

/// Wall time of one substep, ms, with the constraint kernel `kernel` (the adapter's own when
/// `None`).
pub fn substep_cost(
    ctx: &GpuContext,
    cfg: &SimConfig,
    timing: SubstepTiming,
    kernel: Option<ConstraintKernel>,
) -> Result<f64> {
    let sim = Simulator::with_kernel(ctx, kernel.unwrap_or_else(|| ConstraintKernel::for_adapter(ctx)));
    timed_substep(ctx, &sim, cfg, timing)
}

/// What one kernel costs per substep, ms: the substep with it dispatched twice, less the plain one.
#[derive(Clone, Debug, serde::Serialize)]
pub struct KernelCost {
    pub kernel: Kernel,
    pub ms_per_substep: f64,
}

/// [`substep_cost`] of the plain schedule, then each kernel's cost as the difference it makes
/// dispatched twice (one after the other; best of `repeats` each).
pub fn kernel_cost(
    ctx: &GpuContext,
    cfg: &SimConfig,
    timing: SubstepTiming,
    kernel: Option<ConstraintKernel>,
    emit: &mut dyn FnMut(Option<&KernelCost>, f64),
) -> Result<()> {
    let mut sim = Simulator::with_kernel(ctx, kernel.unwrap_or_else(|| ConstraintKernel::for_adapter(ctx)));
    let base = timed_substep(ctx, &sim, cfg, timing)?;
    emit(None, base);
    for k in [Kernel::Grid, Kernel::Motion, Kernel::Constraints, Kernel::Gather, Kernel::Collide, Kernel::Effector] {
        sim.repeat = Some(k);
        let twice = timed_substep(ctx, &sim, cfg, timing)?;
        emit(Some(&KernelCost { kernel: k, ms_per_substep: twice - base }), twice);
    }
    Ok(())
}

fn timed_substep(ctx: &GpuContext, sim: &Simulator, cfg: &SimConfig, timing: SubstepTiming) -> Result<f64> {
    let SubstepTiming { instances, substeps, repeats } = timing;
    let (_, params) = cfg.reference_batch(1, 0..instances);
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let t = std::time::Instant::now();
        let c = sim.run_chunk(ctx, cfg, &params, None, Some(substeps), &mut |_| {})?;
        c.read_states(ctx)?;
        best = best.min(1e3 * t.elapsed().as_secs_f64() / c.substeps.max(1) as f64);
    }
    Ok(best)
}
