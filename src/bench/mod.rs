//! `cloth-gpu bench`: throughput figures as JSON lines (one object per measurement); the
//! published figures they are compared with ([`reference`]) and the developers' probes
//! ([`devtools`], `cloth-gpu dev`).

pub mod devtools;
pub mod png;
pub mod reference;

use crate::cloth::PARTICLES;
use crate::config::Config;
use crate::config::Preset;
use crate::dataset::{self, GenerateSpec};
use crate::episode::Stepper;
use crate::infra::gpu_context::GpuContext;
use crate::infra::machine::Machine;
use crate::learn::model::ModelKind;
use crate::render::Shading;
use crate::sim::layout::InstanceState;
use crate::sim::{cpu, gpu::Simulator, SimConfig, SimOutput};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Instant;

/// One `bench sim` measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimBenchRow {
    /// "gpu" (the WGSL kernels on the adapter), "cpu" (the Rust reference in SIMD lanes on every
    /// core, what `--stepper cpu` runs), "cpu-1-thread" (the same on one thread) or "cpu-serial"
    /// (the scalar reference, one cloth at a time, on one thread).
    pub solver: String,
    pub instances: u64,
    pub particles: u64,
    /// Substeps executed by the longest-running chunk.
    pub substeps: u32,
    /// Substeps an instance ran until it was done, averaged over the instances: finished cloths
    /// are no longer stepped, so this, not `substeps`, is the work done.
    pub mean_substeps: f64,
    pub wall_s: f64,
    /// Particle-substeps executed per second: `particles × mean_substeps / wall_s`.
    pub particle_substeps_per_s: f64,
    /// Estimated f32 work done per second, GFLOP/s: `particle_substeps_per_s ×`
    /// [`FLOPS_PER_PARTICLE_SUBSTEP`] (a hand count, not a measurement).
    pub est_gflop_per_s: f64,
    /// Whole scenarios (press, push, lift, settle) per second.
    pub samples_per_s: f64,
    pub ms_per_sample: f64,
    /// Instances that came to rest before the settle cap.
    pub settled: u64,
    pub adapter: String,
    /// The CPU (lavapipe's speed depends on it) and its cores.
    pub machine: String,
    /// For the GPU: how its constraint passes ran, "Workgroup" or "PerCloth" (`ConstraintKernel`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constraint_kernel: Option<String>,
    /// For the CPU rows: GPU samples/s at the same count, in the same run, divided by theirs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_cpu_ratio: Option<f64>,
    /// For the rows in SIMD lanes: the share of lane-substeps that stepped a cloth
    /// (`sim::cpu::LaneUse`); below 1 where a group has fewer cloths than lanes left.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lane_occupancy: Option<f64>,
}

impl SimBenchRow {
    pub fn header() -> String {
        format!(
            "{:>12} {:>9} {:>9} {:>7} {:>9} {:>10} {:>14} {:>8} {:>10} {:>8} {:>6}",
            "solver",
            "instances",
            "substeps",
            "mean",
            "wall_s",
            "samples/s",
            "part·substep/s",
            "GFLOP/s",
            "ms/sample",
            "gpu/this",
            "lanes"
        )
    }
}

impl fmt::Display for SimBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:>12} {:>9} {:>9} {:>7.0} {:>9.3} {:>10.2} {:>14.3e} {:>8.2} {:>10.2} {:>8} {:>6}",
            self.solver,
            self.instances,
            self.substeps,
            self.mean_substeps,
            self.wall_s,
            self.samples_per_s,
            self.particle_substeps_per_s,
            self.est_gflop_per_s,
            self.ms_per_sample,
            self.gpu_cpu_ratio.map(|x| format!("{x:.2}×")).unwrap_or_default(),
            self.lane_occupancy.map(|x| format!("{:.0}%", 100.0 * x)).unwrap_or_default()
        )
    }
}

/// f32 operations (add, mul, div, sqrt, min/max; compares not counted) the reference does per
/// particle and substep, counted by hand from `sim::cpu` over a typical scenario's mix of push and
/// settle substeps (docs/architecture.md, "Where the stepper's time goes"): 290–400 by the
/// share of compressed edges and of particles with layer candidates.
pub const FLOPS_PER_PARTICLE_SUBSTEP: f64 = 380.0;

fn row(solver: &str, adapter: &str, n: u64, out: &SimOutput, wall: f64) -> SimBenchRow {
    let particles = n * PARTICLES as u64;
    // An instance not done by the end ran every substep.
    let ran = |s: &InstanceState| if s.done != 0 { s.done_step } else { out.substeps };
    let mean_substeps = out.states.iter().map(|s| ran(s) as f64).sum::<f64>() / n as f64;
    let particle_substeps_per_s = particles as f64 * mean_substeps / wall;
    SimBenchRow {
        solver: solver.to_string(),
        instances: n,
        particles,
        substeps: out.substeps,
        mean_substeps,
        wall_s: wall,
        particle_substeps_per_s,
        est_gflop_per_s: particle_substeps_per_s * FLOPS_PER_PARTICLE_SUBSTEP / 1e9,
        samples_per_s: n as f64 / wall,
        ms_per_sample: 1e3 * wall / n as f64,
        settled: out.states.iter().filter(|s| s.settled != 0).count() as u64,
        adapter: adapter.to_string(),
        machine: Machine::this().describe(),
        constraint_kernel: None,
        gpu_cpu_ratio: None,
        lane_occupancy: None,
    }
}

/// Runs the reference scenario at each count on the GPU, with the Rust reference on every core for
/// counts up to `parallel_max`, and on one thread for counts up to `cpu_max`. `emit` receives each
/// row as soon as it is measured.
pub fn bench_sim(
    ctx: &GpuContext,
    cfg: &SimConfig,
    counts: &[u64],
    seed: u64,
    cpu_max: u64,
    parallel_max: u64,
    emit: &mut dyn FnMut(&SimBenchRow),
) -> crate::Result<Vec<SimBenchRow>> {
    let sim = Simulator::new(ctx);
    // Warm up: pipeline compilation and first-dispatch costs are not simulation.
    let (_, warm) = cfg.reference_batch(seed, 0..1);
    sim.run(ctx, cfg, &warm, &mut |_| {})?;
    let mut rows = Vec::new();
    let threads = crate::infra::machine::threads();
    for &n in counts {
        let (_, params) = cfg.reference_batch(seed, 0..n);
        let t = Instant::now();
        let out = sim.run(ctx, cfg, &params, &mut |_| {})?;
        let mut g = row("gpu", &ctx.describe(), n, &out, t.elapsed().as_secs_f64());
        g.constraint_kernel = Some(format!("{:?}", sim.kernel));
        emit(&g);
        let gpu_rate = g.samples_per_s;
        rows.push(g);
        let lanes = |threads: usize, solver: &str, adapter: &str| -> crate::Result<SimBenchRow> {
            let t = Instant::now();
            let (out, usage) = cpu::run_lanes(cfg, &params, None, None, threads, cpu::Isa::Detect, &mut |_| {})?;
            let mut c = row(solver, adapter, n, &out, t.elapsed().as_secs_f64());
            c.gpu_cpu_ratio = Some(gpu_rate / c.samples_per_s);
            c.lane_occupancy = Some(usage.occupancy());
            Ok(c)
        };
        if n <= parallel_max {
            let c = lanes(threads, "cpu", &format!("Rust, {threads} threads"))?;
            emit(&c);
            rows.push(c);
        }
        if n <= cpu_max {
            let c = lanes(1, "cpu-1-thread", "Rust, 1 thread")?;
            emit(&c);
            rows.push(c);
            let t = Instant::now();
            let out = cpu::run(cfg, &params, None)?;
            let mut c = row("cpu-serial", "Rust scalar, 1 thread", n, &out, t.elapsed().as_secs_f64());
            c.gpu_cpu_ratio = Some(gpu_rate / c.samples_per_s);
            emit(&c);
            rows.push(c);
        }
    }
    Ok(rows)
}

/// One `bench generate` measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenerateBenchRow {
    pub instances: u64,
    /// Who stepped the simulation ("gpu" or "cpu").
    pub stepper: Stepper,
    /// The scene preset and shading of this row.
    pub preset: String,
    pub shading: Shading,
    /// Wall time over the first variant's, same stepper, same run.
    pub vs_first_variant: f64,
    pub wall_s: f64,
    pub samples_per_s: f64,
    pub simulate_s: f64,
    pub render_s: f64,
    pub health_s: f64,
    /// PNG encoding and writing, summed over the worker threads (it overlaps the simulation).
    pub encode_write_s_thread_sum: f64,
    pub finish_s: f64,
    pub flagged: u64,
    pub settled: u64,
    pub adapter: String,
    pub machine: String,
    /// samples/s over the PyBullet reproduction's ([`reference::PYBULLET_S_PER_SAMPLE`], measured
    /// on [`reference::PEER_MACHINE`], not in this run).
    pub vs_reference_pybullet: f64,
}

/// What `bench generate` times: `instances` samples of `seed` per stepper and per scene variant
/// (preset × shading).
#[derive(Clone, Debug)]
pub struct GenerateBench {
    pub instances: u64,
    pub seed: u64,
    pub steppers: Vec<Stepper>,
    pub variants: Vec<(Preset, Shading)>,
}

/// `generate` of the bench's samples into a temporary folder (removed afterwards) per stepper
/// and per scene variant, in turn; each row's `vs_first_variant` divides its time per sample by
/// the first variant's on the same stepper in this run.
pub fn bench_generate(
    ctx: &GpuContext,
    config: &Config,
    bench: &GenerateBench,
    emit: &mut dyn FnMut(&GenerateBenchRow),
) -> crate::Result<()> {
    let (instances, seed) = (bench.instances, bench.seed);
    for &stepper in &bench.steppers {
        let mut first = None;
        for &(preset, shading) in &bench.variants {
            let dir = std::env::temp_dir().join(format!("cloth-gpu-bench-{}-{stepper:?}", std::process::id()));
            let mut config = config.clone();
            config.preset = preset;
            config.render.shading = shading;
            let spec = GenerateSpec { force: true, stepper, ..GenerateSpec::new(config, seed, instances) };
            let summary = dataset::generate(ctx, &spec, &dir, &mut |_| {});
            let _ = std::fs::remove_dir_all(&dir);
            emit(&GenerateBenchRow::new(instances, preset, shading, &summary?, &mut first, ctx));
        }
    }
    Ok(())
}

impl GenerateBenchRow {
    fn new(
        instances: u64,
        preset: Preset,
        shading: Shading,
        summary: &dataset::GenerateSummary,
        first: &mut Option<f64>,
        ctx: &GpuContext,
    ) -> Self {
        let t = &summary.times;
        let first_s = *first.get_or_insert(t.total_s);
        Self {
            instances,
            stepper: summary.stepper,
            preset: preset.name().to_string(),
            shading,
            vs_first_variant: t.total_s / first_s,
            wall_s: t.total_s,
            samples_per_s: instances as f64 / t.total_s,
            simulate_s: t.simulate_s,
            render_s: t.render_s,
            health_s: t.health_s,
            encode_write_s_thread_sum: t.encode_write_s,
            finish_s: t.finish_s,
            flagged: summary.flagged,
            settled: summary.settled,
            adapter: ctx.describe(),
            machine: Machine::this().describe(),
            vs_reference_pybullet: (instances as f64 / t.total_s) * reference::PYBULLET_S_PER_SAMPLE,
        }
    }
}

/// One `bench train` measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainBenchRow {
    /// "wgpu" or "flex".
    pub backend: String,
    /// The network measured.
    pub model: ModelKind,
    /// "train" (forward, backward, Adam step) or "infer" (forward only).
    pub task: String,
    pub batch: usize,
    /// Images per forward pass (batches larger than the device's buffers allow are split).
    pub images_per_pass: usize,
    pub img_per_s: f64,
    pub steps: usize,
    pub device: String,
    pub machine: String,
    /// img/s divided by PyTorch 2.15's on a 2-core CPU ([`reference::PYTORCH_CPU`], measured on
    /// [`reference::PEER_MACHINE`], not in this run).
    pub vs_pytorch_cpu: Option<f64>,
}

impl fmt::Display for TrainBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:>5} {:>8} {:>5} batch {:>4} ({:>3}/pass): {:>8.2} img/s{}  [{}; {}]",
            self.backend,
            format!("{:?}", self.model).to_lowercase(),
            self.task,
            self.batch,
            self.images_per_pass,
            self.img_per_s,
            self.vs_pytorch_cpu.map(|x| format!(" = {x:.2}× PyTorch CPU (peer machine)")).unwrap_or_default(),
            self.device,
            self.machine
        )
    }
}

/// Each network of `models` on random 256² images: training img/s at each training batch and
/// inference img/s at each inference batch, `steps` timed steps after one warm-up.
pub fn bench_train(
    dev: &crate::learn::LearnDevice,
    device_name: &str,
    models: &[ModelKind],
    train_batches: &[usize],
    infer_batches: &[usize],
    steps: usize,
    emit: &mut dyn FnMut(&TrainBenchRow),
) -> crate::Result<()> {
    use crate::learn::{inference::predict_normalised, model::Net, training};
    // PyTorch's figures are for the paper's CNN only.
    let pytorch = |model: ModelKind, task: &str, b: usize| {
        if model == ModelKind::Paper {
            reference::pytorch_cpu(task, b)
        } else {
            None
        }
    };
    let machine = Machine::this().describe();
    let max_b = train_batches.iter().chain(infer_batches).copied().max().unwrap_or(1);
    let mut rng = crate::infra::rng::SplitMix64::new(7);
    let images: Vec<Vec<u8>> =
        (0..max_b).map(|_| (0..256 * 256 * 3).map(|_| (rng.next_u64() & 0xff) as u8).collect()).collect();
    let targets: Vec<[f32; 4]> = (0..max_b).map(|_| [0.3, 0.4, 0.5, 0.6]).collect();
    let set = crate::learn::data::ImageSet::from_memory(256, images, targets);
    let ad = dev.autodiff();
    ad.seed(1);
    for &kind in models {
        let row = |task: &str, batch: usize, images_per_pass: usize, rate: f64| TrainBenchRow {
            backend: dev.name.into(),
            model: kind,
            task: task.into(),
            batch,
            images_per_pass,
            img_per_s: rate,
            steps,
            device: device_name.into(),
            machine: machine.clone(),
            vs_pytorch_cpu: pytorch(kind, task, batch).map(|p| rate / p),
        };
        for &b in train_batches {
            let mut model = Net::new(kind, &ad);
            let mut optim = training::new_optimizer(&training::TrainConfig::default());
            let idx: Vec<usize> = (0..b).collect();
            let per_pass = dev.images_per_pass(&model, 256).min(b);
            let mut time = 0.0;
            for s in 0..=steps {
                let t = Instant::now();
                let (m, _) = training::step(model, &mut optim, &set, &idx, per_pass, 1e-4, &ad);
                model = m;
                dev.sync()?;
                if s > 0 {
                    time += t.elapsed().as_secs_f64();
                }
            }
            emit(&row("train", b, per_pass, (b * steps) as f64 / time));
        }
        let model = Net::new(kind, &dev.device);
        for &b in infer_batches {
            let refs: Vec<&[u8]> = set.images[..b].iter().map(|i| i.as_slice()).collect();
            let mut time = 0.0;
            for s in 0..=steps {
                let t = Instant::now();
                predict_normalised(&model, &refs, 256, dev)?;
                if s > 0 {
                    time += t.elapsed().as_secs_f64();
                }
            }
            emit(&row("infer", b, dev.images_per_pass(&model, 256).min(b).min(64), (b * steps) as f64 / time));
        }
    }
    Ok(())
}
