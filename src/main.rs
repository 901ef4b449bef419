//! The `cloth-gpu` command line: parses, calls the library, maps errors to exit codes.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::health::{self, HealthLimits};
use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, GenerateSpec, Shard};
use cloth_gpu::sim::gpu::Simulator;
use cloth_gpu::{bench, cloth, Error};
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
            "instances": instances, "seed": seed, "first": first, "substeps": out.substeps, "dt_s": cfg.dt,
            "wall_s": wall, "adapter": ctx.describe(), "settled": settled, "flagged": flagged.len(),
            "flags": flagged.iter().map(|(i, f)| serde_json::json!({"index": i, "reasons": f})).collect::<Vec<_>>(),
            "max_rest_strain": healths.iter().map(|h| h.rest_strain).fold(0.0, f32::max),
        });
        println!("{summary}");
    } else {
        println!("instances        {instances} (seed {seed}, indices {first}..{})", first + instances);
        println!("substeps         {} of {:.1} ms ({:.2} s simulated)", out.substeps, 1e3 * cfg.dt, out.substeps as f32 * cfg.dt);
        println!("wall time        {wall:.2} s ({:.1} samples/s)", instances as f64 / wall);
        println!("settled          {settled}/{instances} (the rest hit the {:.1} s settle cap)", cfg.settle_time_max);
        println!("health           {} ok, {} flagged", healths.len() - flagged.len(), flagged.len());
        println!("  non-finite     {}", count(&|h| h.non_finite));
        println!("  strain         {} (max during run {:.1}%, max at rest {:.2}%)", count(&|h| h.flags.iter().any(|f| f.contains("strain"))),
            100.0 * healths.iter().map(|h| h.max_strain).fold(0.0, f32::max), 100.0 * healths.iter().map(|h| h.rest_strain).fold(0.0, f32::max));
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
        println!("{:>14} {:>9} {:>9} {:>9} {:>10} {:>14} {:>10} {:>8}", "solver", "instances", "substeps", "wall_s", "samples/s", "part·substep/s", "ms/sample", "gpu/cpu");
    }
    bench::bench_sim(&ctx, &cfg, &counts, seed, cpu_max, &mut |r| {
        if json {
            println!("{}", serde_json::to_string(r).unwrap());
        } else {
            println!(
                "{:>14} {:>9} {:>9} {:>9.3} {:>10.2} {:>14.3e} {:>10.2} {:>8}",
                r.solver, r.instances, r.substeps, r.wall_s, r.samples_per_s, r.particle_substeps_per_s, r.ms_per_sample,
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
