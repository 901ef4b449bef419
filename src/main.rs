//! The `cloth-gpu` command line: parses, calls the library, maps errors to exit codes.

/// mimalloc keeps freed pages for reuse: with the system allocator every large tensor Burn's CPU
/// backend makes is a fresh mmap, and page faults took a fifth of training time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::health::{self, HealthLimits};
use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, GenerateSpec, Shard};
use cloth_gpu::sim::gpu::Simulator;
use cloth_gpu::learn::{training::TrainConfig, BackendChoice, LearnDevice};
use cloth_gpu::learn::inference::Predictor;
use cloth_gpu::learn::model::ModelKind;
use cloth_gpu::{bench, cloth, eval, Error};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "cloth-gpu", version, about = "Batched cloth-smoothing data on one GPU: simulate thousands of cloths at once in WGSL (XPBD).")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct GpuArgs {
    /// Which adapter to use: a hardware GPU when there is one (auto), only a GPU, or the software one.
    #[arg(long, value_enum, default_value_t = AdapterChoice::Auto)]
    adapter: AdapterChoice,
    /// Solver, material and scenario settings (TOML; keys as in `assets/default.toml`).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Args, Clone)]
struct LearnArgs {
    /// Burn backend: auto (wgpu on a hardware GPU, flex on a software adapter), wgpu or flex.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Which wgpu adapter (for the wgpu backend and for simulating).
    #[arg(long, value_enum, default_value_t = AdapterChoice::Auto)]
    adapter: AdapterChoice,
}

impl LearnArgs {
    /// The GPU context (when the backend or the task needs one) and the Burn device.
    fn open(&self, need_gpu: bool) -> anyhow::Result<(Option<GpuContext>, LearnDevice)> {
        let ctx = if need_gpu || self.backend != BackendChoice::Flex { Some(GpuContext::new(self.adapter)?) } else { None };
        if let Some(c) = &ctx {
            eprintln!("adapter: {}", c.describe());
        }
        let dev = LearnDevice::new(ctx.as_ref(), self.backend)?;
        eprintln!("learning on Burn {}", dev.name);
        Ok((ctx, dev))
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run the reference scenario (press near the corner, push, lift, settle) on a batch of cloths.
    Simulate {
        /// Number of cloth instances.
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        instances: u64,
        /// Seed of the batch: instance i of seed S is the same in every batch.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Index of the first instance (to re-simulate instance i alone: --first i --instances 1).
        #[arg(long, default_value_t = 0)]
        first: u64,
        /// Write each final cloth as an OBJ mesh into this folder.
        #[arg(long)]
        export_mesh: Option<PathBuf>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// Make a training dataset: simulate, render, label and write N samples (resumable).
    Generate {
        /// Number of samples.
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
        instances: u64,
        /// Output folder (images/, labels.csv, manifest.json).
        #[arg(long, default_value = "data/train")]
        out: PathBuf,
        /// Seed of the dataset: sample i of seed S is the same in every run, batch and shard.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Image side in pixels (overrides the config's render.size).
        #[arg(long, value_parser = clap::value_parser!(u32).range(16..=4096))]
        size: Option<u32>,
        /// Draw at size × this and downsample (overrides render.supersample; the reference: 4).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=8))]
        supersample: Option<u32>,
        /// Samples simulated and rendered together (default: what the device fits, at most 1024).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        batch: Option<u64>,
        /// Make only slice K of N (ids i with i mod N = K); join slices with `merge`.
        #[arg(long)]
        shard: Option<Shard>,
        /// Replace a dataset in --out that was made with other settings.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// Join `generate --shard K/N` folders into one dataset, checking every file.
    Merge {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// The shard folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// A contact sheet of samples: target grab point as an orange cross, drop point as a yellow one.
    Preview {
        /// Dataset folder.
        data: PathBuf,
        #[arg(long, default_value = "sheet.png")]
        out: PathBuf,
        #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..=1024))]
        count: u64,
    },
    /// Train a network on a dataset (resumes from the run's checkpoint after a kill).
    Train {
        /// Dataset folder (labels.csv, images/, manifest.json).
        #[arg(long, default_value = "data/train")]
        data: PathBuf,
        /// Run folder: checkpoint, best model, metrics.csv, loss curves.
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Most epochs (the reference: 1500).
        #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        epochs: u64,
        /// Adam's learning rate [default: 3e-4 for paper, 1e-3 for keypoint] (the reference:
        /// 1e-7, which barely moves; see the README).
        #[arg(long)]
        lr: Option<f64>,
        /// Images per optimiser step (split into smaller passes where the device needs it).
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=4096))]
        batch: u64,
        /// Seed of the train/validation split, the initial weights and the epochs' order.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Early stopping: epochs without a better validation loss.
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        patience: u64,
        /// Share of the dataset held out for validation.
        #[arg(long, default_value_t = 0.1)]
        val_fraction: f64,
        /// Train on at most this many of the training samples (0: all).
        #[arg(long, default_value_t = 0)]
        max_train_samples: u64,
        /// Stop after the epoch that passes this many seconds of training (0: no cap).
        #[arg(long, default_value_t = 0.0)]
        time_limit: f64,
        /// Learn the targets themselves, not their offset from the training mean.
        #[arg(long)]
        no_center: bool,
        /// Network: `paper`, the reference's CNN; `keypoint`, ours (heatmaps and soft-argmax).
        #[arg(long, value_enum, default_value_t = ModelKind::Paper)]
        model: ModelKind,
        /// Start afresh in a run folder that holds another run.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Predict grab and drop pixels for one image with a trained run.
    Predict {
        /// Run folder made by `train`.
        #[arg(long)]
        model: PathBuf,
        /// RGB PNG at the size the model was trained on.
        #[arg(long)]
        image: PathBuf,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// The reference's error table, a violin plot and overlays for a test set (report.md).
    Evaluate {
        #[arg(long)]
        model: PathBuf,
        /// Test dataset folder (generated separately from the training set).
        #[arg(long, default_value = "data/test")]
        data: PathBuf,
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Test images drawn with targets and predictions on overlays.png.
        #[arg(long, default_value_t = 16)]
        overlays: usize,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Execute predicted smoothing motions in the simulator; coverage for model, oracle and no-op.
    Smooth {
        /// Run folder made by `train` (without it only the oracle and no-op policies run).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value = "data/test")]
        data: PathBuf,
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Predict-and-act rounds per cloth.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=20))]
        steps: u64,
        /// Only the first N test cloths.
        #[arg(long)]
        count: Option<usize>,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Measure throughput; prints one JSON object per measurement (with --json) or a table.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// End-to-end dataset generation into a temporary folder, with the split between stages.
    Generate {
        /// Samples to generate (into a temporary folder that is removed afterwards).
        #[arg(long, default_value_t = 3000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        instances: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// One JSON object (else pretty-printed).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// The networks on random images: training img/s (batch 10, 64) and inference img/s (64).
    Train {
        /// Networks to measure (comma-separated).
        #[arg(long, value_delimiter = ',', default_value = "paper,keypoint")]
        models: Vec<ModelKind>,
        /// Backends to measure (comma-separated; wgpu needs an adapter).
        #[arg(long, value_delimiter = ',', default_value = "flex,wgpu")]
        backends: Vec<BackendChoice>,
        #[arg(long, value_delimiter = ',', default_value = "10,64")]
        train_batches: Vec<usize>,
        #[arg(long, value_delimiter = ',', default_value = "64")]
        infer_batches: Vec<usize>,
        /// Timed steps per measurement (after one warm-up step).
        #[arg(long, default_value_t = 3)]
        steps: usize,
        #[arg(long)]
        json: bool,
        #[arg(long, value_enum, default_value_t = AdapterChoice::Auto)]
        adapter: AdapterChoice,
    },
    /// Whole scenarios per second at several batch sizes, GPU and CPU reference.
    Sim {
        /// Comma-separated instance counts.
        #[arg(long, value_delimiter = ',', default_value = "1,100,1000,3000,10000")]
        instances: Vec<u64>,
        /// Seed of the reference pushes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also run the serial CPU reference for counts up to this.
        #[arg(long, default_value_t = 1)]
        cpu_max: u64,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    if std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(len);
        pb.set_style(ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({elapsed}, ETA {eta})").unwrap().progress_chars("=> "));
        pb.set_message(what.to_string());
        pb
    } else {
        ProgressBar::hidden()
    }
}

fn simulate(instances: u64, seed: u64, first: u64, export: Option<PathBuf>, json: bool, gpu: GpuArgs) -> anyhow::Result<()> {
    let cfg = Config::load(gpu.config.as_deref())?.sim;
    if let Some(dir) = &export {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let probe = dir.join(".cloth-gpu-write-test");
        std::fs::write(&probe, b"").map_err(|e| Error::io(dir, e))?;
        let _ = std::fs::remove_file(probe);
    }
    let ctx = GpuContext::new(gpu.adapter)?;
    eprintln!("adapter: {}", ctx.describe());
    let sim = Simulator::new(&ctx);
    let (pushes, params) = cfg.reference_batch(seed, first..first + instances);
    let mut progress = sample_progress("simulating");
    let t = Instant::now();
    let mut done = 0;
    let out = sim.run(&ctx, &cfg, &params, &mut |n| {
        done += n;
        progress(done, instances);
    })?;
    let wall = t.elapsed().as_secs_f64();
    let limits = HealthLimits::default();
    let healths: Vec<_> =
        (0..params.len()).map(|k| health::assess(&cfg, &limits, &out.states[k], out.instance_positions(k))).collect();
    if let Some(dir) = &export {
        for (k, push) in pushes.iter().enumerate() {
            let path = dir.join(format!("cloth_s{}_{:06}.obj", seed, push.index));
            let h = &healths[k];
            let comment = format!(
                "cloth-gpu {} seed {} index {}\npush: press offset ({:.2}, {:.2}) mm, angle {:.1} deg, distance {:.1} mm\neffector start {:?} end {:?} (m)\nhealth: {}",
                env!("CARGO_PKG_VERSION"),
                seed,
                push.index,
                1e3 * push.press_offset[0],
                1e3 * push.press_offset[1],
                push.angle_deg,
                1e3 * push.distance,
                push.start,
                push.end,
                if h.ok() { "ok".to_string() } else { h.flags.join("; ") }
            );
            cloth::mesh::write_obj(&path, out.instance_positions(k), &comment)?;
        }
    }
    let flagged: Vec<(u64, &Vec<String>)> =
        healths.iter().zip(&pushes).filter(|(h, _)| !h.ok()).map(|(h, p)| (p.index, &h.flags)).collect();
    let settled = healths.iter().filter(|h| h.settled).count();
    let count = |f: &dyn Fn(&health::Health) -> bool| healths.iter().filter(|h| f(h)).count();
    if json {
        let summary = serde_json::json!({
            "instances": instances, "seed": seed, "first": first, "substeps": out.substeps, "dt_s": cfg.dt, "settle_dt_s": cfg.settle_dt,
            "wall_s": wall, "adapter": ctx.describe(), "settled": settled, "flagged": flagged.len(),
            "flags": flagged.iter().map(|(i, f)| serde_json::json!({"index": i, "reasons": f})).collect::<Vec<_>>(),
            "max_rest_strain": healths.iter().map(|h| h.rest_strain).fold(0.0, f32::max),
        });
        println!("{summary}");
    } else {
        println!("instances        {instances} (seed {seed}, indices {first}..{})", first + instances);
        println!("substeps         {} ({:.1} ms while the effector is in play, {:.1} ms settling)", out.substeps, 1e3 * cfg.dt, 1e3 * cfg.settle_dt);
        println!("wall time        {wall:.2} s ({:.1} samples/s)", instances as f64 / wall);
        println!("settled          {settled}/{instances} (the rest hit the {:.1} s settle cap)", cfg.settle_time_max);
        println!("health           {} ok, {} flagged", healths.len() - flagged.len(), flagged.len());
        println!("  non-finite     {}", count(&|h| h.non_finite));
        let most = |f: &dyn Fn(&health::Health) -> f32| 100.0 * healths.iter().map(f).fold(0.0, f32::max);
        println!(
            "  strain         {} (max during run {:.1}% away from the grip, {:.1}% with it; max at rest {:.2}%)",
            count(&|h| h.flags.iter().any(|f| f.contains("strain"))),
            most(&|h| h.max_strain_off_grip),
            most(&|h| h.max_strain),
            most(&|h| h.rest_strain)
        );
        println!("  table          {}", count(&|h| h.flags.iter().any(|f| f.contains("table"))));
        println!("  effector       {}", count(&|h| h.flags.iter().any(|f| f.contains("effector"))));
        println!("  self-intersect {}", count(&|h| h.self_intersections > 0));
        println!("  hash overflow  {}", count(&|h| h.hash_overflow));
        for (i, f) in flagged.iter().take(20) {
            println!("flagged #{i}: {}", f.join("; "));
        }
        if flagged.len() > 20 {
            println!("... and {} more", flagged.len() - 20);
        }
        if let Some(dir) = &export {
            println!("meshes           {} OBJ files in {}", instances, dir.display());
        }
    }
    Ok(())
}

fn bench_sim(counts: Vec<u64>, seed: u64, cpu_max: u64, json: bool, gpu: GpuArgs) -> anyhow::Result<()> {
    if counts.is_empty() || counts.contains(&0) {
        return Err(Error::InvalidParameter("--instances takes positive counts, e.g. 1,100,1000".into()).into());
    }
    let cfg = Config::load(gpu.config.as_deref())?.sim;
    let ctx = GpuContext::new(gpu.adapter)?;
    if !json {
        eprintln!("adapter: {}", ctx.describe());
        println!("{:>14} {:>9} {:>9} {:>7} {:>9} {:>10} {:>14} {:>10} {:>8}", "solver", "instances", "substeps", "mean", "wall_s", "samples/s", "part·substep/s", "ms/sample", "gpu/cpu");
    }
    bench::bench_sim(&ctx, &cfg, &counts, seed, cpu_max, &mut |r| {
        if json {
            println!("{}", serde_json::to_string(r).unwrap());
        } else {
            println!(
                "{:>14} {:>9} {:>9} {:>7.0} {:>9.3} {:>10.2} {:>14.3e} {:>10.2} {:>8}",
                r.solver, r.instances, r.substeps, r.mean_substeps, r.wall_s, r.samples_per_s, r.particle_substeps_per_s, r.ms_per_sample,
                r.gpu_cpu_ratio.map(|x| format!("{x:.1}×")).unwrap_or_default()
            );
        }
    })
    .context("bench sim")?;
    Ok(())
}

/// Progress on a terminal (bar with ETA) or as plain periodic lines otherwise.
fn sample_progress(what: &'static str) -> impl FnMut(u64, u64) {
    let tty = std::io::stderr().is_terminal();
    let mut bar: Option<ProgressBar> = None;
    let start = Instant::now();
    let mut last = 0u64;
    move |done, total| {
        if tty {
            let pb = bar.get_or_insert_with(|| progress_bar(total, what));
            pb.set_position(done);
            if done == total {
                pb.finish_and_clear();
            }
        } else if done == total || done >= last + (total / 20).max(1) {
            last = done;
            let t = start.elapsed().as_secs_f64();
            eprintln!("{what}: {done}/{total} ({t:.1} s)");
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn generate(
    instances: u64,
    out: PathBuf,
    seed: u64,
    size: Option<u32>,
    supersample: Option<u32>,
    batch: Option<u64>,
    shard: Option<Shard>,
    force: bool,
    gpu: GpuArgs,
) -> anyhow::Result<()> {
    let mut config = Config::load(gpu.config.as_deref())?;
    if let Some(s) = size {
        config.render.size = s;
    }
    if let Some(k) = supersample {
        config.render.supersample = k;
    }
    config.validate()?;
    let spec = GenerateSpec { config, seed, instances, shard, batch: batch.map(|b| b as usize), force };
    let ctx = GpuContext::new(gpu.adapter)?;
    eprintln!("adapter: {}", ctx.describe());
    let summary = dataset::generate(&ctx, &spec, &out, &mut sample_progress("generating"))?;
    let t = &summary.times;
    println!(
        "{} samples in {} ({} new, {} resumed); {} flagged by health checks (see labels.csv: healthy, health_flags); {:.1} s",
        summary.samples,
        out.display(),
        summary.written,
        summary.resumed,
        summary.flagged,
        t.total_s
    );
    println!(
        "time: simulate {:.1} s, render {:.1} s, health {:.1} s, encode+write {:.1} s (on {} threads), finish {:.1} s",
        t.simulate_s,
        t.render_s,
        t.health_s,
        t.encode_write_s,
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        t.finish_s
    );
    Ok(())
}

fn bench_generate(instances: u64, seed: u64, json: bool, gpu: GpuArgs) -> anyhow::Result<()> {
    let config = Config::load(gpu.config.as_deref())?;
    let ctx = GpuContext::new(gpu.adapter)?;
    let dir = std::env::temp_dir().join(format!("cloth-gpu-bench-{}", std::process::id()));
    let spec = GenerateSpec { config, seed, instances, shard: None, batch: None, force: true };
    let summary = dataset::generate(&ctx, &spec, &dir, &mut |_, _| {});
    let _ = std::fs::remove_dir_all(&dir);
    let summary = summary?;
    let t = &summary.times;
    let row = serde_json::json!({
        "instances": instances, "wall_s": t.total_s, "samples_per_s": instances as f64 / t.total_s,
        "simulate_s": t.simulate_s, "render_s": t.render_s, "health_s": t.health_s,
        "encode_write_s_thread_sum": t.encode_write_s, "finish_s": t.finish_s,
        "flagged": summary.flagged, "settled": summary.settled, "adapter": ctx.describe(),
        "vs_reference_pybullet": (instances as f64 / t.total_s) / (1.0 / 7.4),
    });
    if json {
        println!("{row}");
    } else {
        println!("{}", serde_json::to_string_pretty(&row).unwrap());
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn train(data: PathBuf, out: PathBuf, cfg: TrainConfig, force: bool, learn: LearnArgs) -> anyhow::Result<()> {
    cfg.validate()?;
    let (_ctx, dev) = learn.open(false)?;
    let tty = std::io::stderr().is_terminal();
    let bar = if tty { Some(progress_bar(0, "epoch")) } else { None };
    println!("{:>6} {:>11} {:>11} {:>9} {:>9} {:>8} {:>7}", "epoch", "train_loss", "val_loss", "grab_px", "drop_px", "img/s", "time_s");
    let mut report = |m: &cloth_gpu::learn::training::EpochMetrics, best: bool| {
        let line = format!("{:>6} {:>11.4e} {:>11.4e} {:>9.2} {:>9.2} {:>8.2} {:>7.0}{}", m.epoch, m.train_loss, m.val_loss, m.val_grab_px, m.val_drop_px, m.img_per_s, m.seconds, if best { "  *best" } else { "" });
        match &bar {
            Some(b) => b.println(line),
            None => println!("{line}"),
        }
    };
    let mut batches = |done: u64, total: u64| {
        if let Some(b) = &bar {
            b.set_length(total);
            b.set_position(done);
        }
    };
    let s = cloth_gpu::learn::training::train(&dev, &data, &out, &cfg, force, &mut report, &mut batches)?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if s.resumed_from > 0 {
        println!("resumed after epoch {}", s.resumed_from);
    }
    println!("stopped after {} epochs: {} ({:.0} s of training, {} train / {} validation samples)", s.epochs, s.stopped, s.seconds, s.train_samples, s.val_samples);
    if let Some(b) = &s.best {
        println!(
            "best epoch {}: validation grab {:.2} px, drop {:.2} px (always predicting the training mean: {:.2} / {:.2} px); model in {}",
            b.epoch,
            b.val_grab_px,
            b.val_drop_px,
            s.baseline_grab_px,
            s.baseline_drop_px,
            out.join("model.bpk").display()
        );
    }
    Ok(())
}

fn predict(model: PathBuf, image: PathBuf, learn: LearnArgs) -> anyhow::Result<()> {
    let (rgb, size) = dataset::decode_png(&image)?;
    let (_ctx, dev) = learn.open(false)?;
    let p = Predictor::load(&model, &dev)?;
    let y = p.predict_px(&[rgb.as_slice()], size)?[0];
    println!("grab {:.2} {:.2}", y[0], y[1]);
    println!("drop {:.2} {:.2}", y[2], y[3]);
    Ok(())
}

fn main() {
    // Headless machines: without XDG_RUNTIME_DIR the Vulkan loader's Wayland probe prints a
    // spurious "error:" line before every run.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate { instances, seed, first, export_mesh, json, gpu } => simulate(instances, seed, first, export_mesh, json, gpu),
        Command::Generate { instances, out, seed, size, supersample, batch, shard, force, gpu } => {
            generate(instances, out, seed, size, supersample, batch, shard, force, gpu)
        }
        Command::Merge { out, shards, gpu } => (|| {
            let ctx = GpuContext::new(gpu.adapter)?;
            let s = dataset::merge(&ctx, &shards, &out)?;
            println!("merged {} shards: {} samples in {}", shards.len(), s.samples, out.display());
            Ok(())
        })(),
        Command::Preview { data, out, count } => (|| {
            let n = dataset::preview::contact_sheet(&data, &out, count as usize)?;
            println!("{} samples on {}", n, out.display());
            Ok(())
        })(),
        Command::Train { data, out, epochs, lr, batch, seed, patience, val_fraction, max_train_samples, time_limit, no_center, model, force, learn } => {
            let cfg = TrainConfig {
                lr: lr.unwrap_or(model.default_lr()),
                batch: batch as usize,
                max_epochs: epochs as usize,
                patience: patience as usize,
                val_fraction,
                seed,
                max_train_samples: max_train_samples as usize,
                time_limit_s: time_limit,
                center_targets: !no_center,
                model,
                ..TrainConfig::default()
            };
            train(data, out, cfg, force, learn)
        }
        Command::Predict { model, image, learn } => predict(model, image, learn),
        Command::Evaluate { model, data, out, overlays, learn } => (|| {
            let (_ctx, dev) = learn.open(false)?;
            let p = Predictor::load(&model, &dev)?;
            let r = eval::evaluate(&p, &data, &out, overlays)?;
            println!("{} test images; mean error grab {:.2} px ({:.2} mm), drop {:.2} px ({:.2} mm); mean baseline grab {:.2} px, drop {:.2} px",
                r.samples, r.grab.px.mean, r.grab.mm.mean, r.drop.px.mean, r.drop.mm.mean, r.grab.baseline_px.mean, r.drop.baseline_px.mean);
            println!("report: {}", out.join("report.md").display());
            Ok(())
        })(),
        Command::Smooth { model, data, out, steps, count, learn } => (|| {
            let (ctx, dev) = learn.open(true)?;
            let ctx = ctx.expect("smoothing opens the GPU context");
            let p = model.as_deref().map(|m| Predictor::load(m, &dev)).transpose()?;
            let r = eval::smooth(&ctx, p.as_ref(), &data, &out, steps as usize, count, &mut |m| eprintln!("{m}"))?;
            println!("{} cloths, {} step(s); {} of them re-rendered identical to the dataset", r.samples, r.steps, r.replay_identical);
            for p in &r.policies {
                let last = p.mean_coverage.len() - 1;
                println!("{:>8?}: coverage {:.3} -> {:.3}, corner error {:.1} -> {:.1} mm, improvement {:.2}, success {:.0}%",
                    p.policy, p.mean_coverage[0], p.mean_coverage[last], p.mean_corner_error_mm[0], p.mean_corner_error_mm[last], p.mean_improvement, 100.0 * p.success_rate);
            }
            println!("report: {}", out.join("smooth.md").display());
            Ok(())
        })(),
        Command::Bench { what: BenchWhat::Train { models, backends, train_batches, infer_batches, steps, json, adapter } } => (|| {
            if steps == 0 || train_batches.contains(&0) || infer_batches.contains(&0) {
                return Err(Error::InvalidParameter("--steps and batch sizes must be at least 1".into()).into());
            }
            let mut ctx = None;
            for b in backends {
                let dev = match b {
                    BackendChoice::Flex => LearnDevice::new(None, b)?,
                    _ => {
                        if ctx.is_none() {
                            ctx = Some(GpuContext::new(adapter)?);
                        }
                        LearnDevice::new(ctx.as_ref(), b)?
                    }
                };
                let name = if dev.name == "flex" { format!("CPU, {} threads", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)) } else { ctx.as_ref().map(|c| c.describe()).unwrap_or_default() };
                bench::bench_train(&dev, &name, &models, &train_batches, &infer_batches, steps, &mut |r| {
                    if json {
                        println!("{}", serde_json::to_string(r).unwrap());
                    } else {
                        println!("{:>5} {:>8} {:>5} batch {:>4} ({:>3}/pass): {:>8.2} img/s{}  [{}]", r.backend, format!("{:?}", r.model).to_lowercase(), r.task, r.batch, r.images_per_pass, r.img_per_s,
                            r.vs_pytorch_cpu.map(|x| format!(" = {x:.2}× PyTorch CPU")).unwrap_or_default(), r.device);
                    }
                })?;
            }
            Ok(())
        })(),
        Command::Bench { what: BenchWhat::Sim { instances, seed, cpu_max, json, gpu } } => bench_sim(instances, seed, cpu_max, json, gpu),
        Command::Bench { what: BenchWhat::Generate { instances, seed, json, gpu } } => bench_generate(instances, seed, json, gpu),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        let code = match e.downcast_ref::<Error>() {
            Some(Error::InvalidParameter(_)) | Some(Error::Io { .. }) => 2,
            _ => 1,
        };
        std::process::exit(code);
    }
}
