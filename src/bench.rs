//! `cloth-gpu bench`: throughput figures as JSON lines (one object per measurement).

use crate::cloth::PARTICLES;
use crate::gpu::GpuContext;
use crate::sim::{cpu, gpu::Simulator, SimConfig, SimOutput};
use serde::Serialize;
use std::time::Instant;

/// One `bench sim` measurement.
#[derive(Clone, Debug, Serialize)]
pub struct SimBenchRow {
    /// "gpu" (the wgpu simulator) or "cpu-reference" (the serial Rust reference).
    pub solver: String,
    pub instances: u64,
    pub particles: u64,
    /// Substeps executed by the longest-running chunk.
    pub substeps: u32,
    pub wall_s: f64,
    pub particle_substeps_per_s: f64,
    /// Whole scenarios (press, push, lift, settle) per second.
    pub samples_per_s: f64,
    pub ms_per_sample: f64,
    /// Instances that came to rest before the settle cap.
    pub settled: u64,
    pub adapter: String,
    /// For the CPU reference: GPU samples/s at the same count divided by CPU samples/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_cpu_ratio: Option<f64>,
}

fn row(solver: &str, adapter: &str, n: u64, out: &SimOutput, wall: f64) -> SimBenchRow {
    let particles = n * PARTICLES as u64;
    SimBenchRow {
        solver: solver.to_string(),
        instances: n,
        particles,
        substeps: out.substeps,
        wall_s: wall,
        particle_substeps_per_s: particles as f64 * out.substeps as f64 / wall,
        samples_per_s: n as f64 / wall,
        ms_per_sample: 1e3 * wall / n as f64,
        settled: out.states.iter().filter(|s| s.settled != 0).count() as u64,
        adapter: adapter.to_string(),
        gpu_cpu_ratio: None,
    }
}

/// Runs the reference scenario at each count on the GPU, and on the CPU reference for counts up to
/// `cpu_max`. `emit` receives each row as soon as it is measured.
pub fn bench_sim(ctx: &GpuContext, cfg: &SimConfig, counts: &[u64], seed: u64, cpu_max: u64, emit: &mut dyn FnMut(&SimBenchRow)) -> crate::Result<Vec<SimBenchRow>> {
    let sim = Simulator::new(ctx);
    // Warm up: pipeline compilation and first-dispatch costs are not simulation.
    let (_, warm) = cfg.reference_batch(seed, 0..1);
    sim.run(ctx, cfg, &warm, &mut |_| {})?;
    let mut rows = Vec::new();
    for &n in counts {
        let (_, params) = cfg.reference_batch(seed, 0..n);
        let t = Instant::now();
        let out = sim.run(ctx, cfg, &params, &mut |_| {})?;
        let g = row("gpu", &ctx.describe(), n, &out, t.elapsed().as_secs_f64());
        emit(&g);
        let gpu_rate = g.samples_per_s;
        rows.push(g);
        if n <= cpu_max {
            let t = Instant::now();
            let out = cpu::run(cfg, &params, None)?;
            let mut c = row("cpu-reference", "serial Rust, 1 thread", n, &out, t.elapsed().as_secs_f64());
            c.gpu_cpu_ratio = Some(gpu_rate / c.samples_per_s);
            emit(&c);
            rows.push(c);
        }
    }
    Ok(rows)
}
