//! The `cloth-gpu` command line: parses, calls the library, prints, maps errors to exit codes.

/// mimalloc keeps freed pages for reuse: with the system allocator every large tensor of Burn's CPU backend was a fresh mmap.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use clap::{Args, Parser, Subcommand};
use cloth_gpu::config::Config;
use cloth_gpu::config::Preset;
use cloth_gpu::dataset::{self, GenerateSpec, Output, Shard};
use cloth_gpu::episode::{Render, Stage, Stepper};
use cloth_gpu::eval::collect::Label;
use cloth_gpu::infra::gpu_context::{AdapterChoice, GpuContext};
use cloth_gpu::infra::progress::Reporter;
use cloth_gpu::learn::inference::Predictor;
use cloth_gpu::learn::model::ModelKind;
use cloth_gpu::learn::{training::TrainConfig, BackendChoice, LearnDevice};
use cloth_gpu::render::Shading;
use cloth_gpu::sim::summary::SimSummary;
use cloth_gpu::{bench, eval, Error};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "cloth-gpu",
    version,
    about = "Batched cloth-smoothing data on one GPU: simulate thousands of cloths at once in WGSL (XPBD), render, label, learn and smooth."
)]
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

impl GpuArgs {
    fn open(&self) -> anyhow::Result<(Config, GpuContext)> {
        let config = Config::load(self.config.as_deref())?;
        let ctx = GpuContext::new(self.adapter)?;
        eprintln!("adapter: {}", ctx.describe());
        Ok((config, ctx))
    }
}

#[derive(Args, Clone)]
struct SimArgs {
    #[command(flatten)]
    gpu: GpuArgs,
    /// Who steps the simulation: the WGSL kernels (gpu), the Rust reference on every core (cpu), or
    /// auto (gpu on a hardware GPU, else the faster, timed at start-up). The same bytes either way.
    #[arg(long, value_enum, default_value_t = Stepper::Auto)]
    stepper: Stepper,
    /// Scenes: paper (the reference's one cloth, corner and camera) or random (drawn from the
    /// config's [randomize] ranges). Overrides the config's `preset`.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Shading: flat (the paper preset's default) or smooth (random's default).
    #[arg(long, value_enum)]
    shading: Option<Shading>,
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

/// A count from 1 to `max`.
/// `--shard`: a slice given as K/N, or `env`: the scheduler's.
#[derive(Clone, Copy, Debug)]
enum ShardChoice {
    Fixed(Shard),
    Env,
}

impl std::str::FromStr for ShardChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "env" => Ok(Self::Env),
            s => s.parse().map(Self::Fixed).map_err(|e| format!("{e} (or env: the scheduler's)")),
        }
    }
}

impl ShardChoice {
    /// The slice this process makes (`--shard-count` only with `env`).
    fn resolve(choice: Option<Self>, count: Option<u64>) -> Result<Option<Shard>, Error> {
        match (choice, count) {
            (Some(Self::Env), n) => {
                Shard::from_scheduler(&|name| std::env::var(name).ok(), n).map(Some).map_err(Error::Config)
            }
            (_, Some(_)) => Err(Error::Config("--shard-count goes with --shard env".into())),
            (Some(Self::Fixed(s)), None) => Ok(Some(s)),
            (None, None) => Ok(None),
        }
    }
}

fn count(max: u64) -> clap::builder::RangedU64ValueParser {
    clap::value_parser!(u64).range(1..=max)
}

#[derive(Subcommand)]
enum Command {
    /// Run the reference scenario (press near the corner, push, lift, settle) on a batch of cloths.
    Simulate {
        /// Number of cloth instances.
        #[arg(long, default_value_t = 100, value_parser = count(1_000_000))]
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
        sim: SimArgs,
    },
    /// Make a training dataset: simulate, render, label and write N samples (resumable).
    Generate {
        /// Number of samples.
        #[arg(long, default_value_t = 100, value_parser = count(10_000_000))]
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
        #[arg(long, value_parser = count(100_000))]
        batch: Option<u64>,
        /// Make only slice K of N (ids i with i mod N = K); join slices with `merge`. `env`: K and N
        /// from a Slurm array task (SLURM_ARRAY_TASK_ID, with its COUNT or MIN/MAX) or a Kubernetes
        /// Indexed Job (JOB_COMPLETION_INDEX, with --shard-count).
        #[arg(long)]
        shard: Option<ShardChoice>,
        /// With `--shard env`: N, the number of shards (the array's size, the Job's completions).
        /// Required on Kubernetes; on Slurm it makes K the task id itself, so a rerun of one task
        /// (`sbatch --array=K`) makes the same shard.
        #[arg(long, value_parser = count(1_000_000))]
        shard_count: Option<u64>,
        /// Replace a dataset in --out that was made with other settings.
        #[arg(long)]
        force: bool,
        /// What each sample writes: rgb (images/), depth (16-bit, 0.1 mm), mask, uv (flat-cloth coordinates).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "rgb")]
        outputs: Vec<Output>,
        /// Crumple each cloth by this many pushes in turn, 1 to 4 (overrides the config's `pushes`).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4))]
        pushes: Option<u32>,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// Join `generate --shard K/N` folders into one dataset, checking every file (needs no adapter).
    Merge {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// folder (one PNG per output per sample, as generate writes) or webdataset (tar shards
        /// in shards/, for datasets of millions of samples).
        #[arg(long, value_enum, default_value_t = dataset::webdataset::DatasetFormat::Folder)]
        format: dataset::webdataset::DatasetFormat,
        /// Samples per tar shard (webdataset).
        #[arg(long, default_value_t = dataset::MergeOptions::default().shard_samples as u64, value_parser = count(100_000_000))]
        shard_samples: u64,
        /// The shard folders (or one whole dataset, to pack it as tars).
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// A contact sheet of samples: target grab point as an orange cross, drop point as a yellow one.
    Preview {
        /// Dataset folder.
        data: PathBuf,
        #[arg(long, default_value = "sheet.png")]
        out: PathBuf,
        #[arg(long, default_value_t = 16, value_parser = count(1024))]
        count: u64,
        /// Which output to show (the dataset must hold it).
        #[arg(long, value_enum, default_value_t = Output::Rgb)]
        output: Output,
    },
    /// Train a network on a dataset (resumes from the run's checkpoint after a kill).
    Train {
        /// Dataset folder (labels.csv, images/, manifest.json); repeat to learn from several at
        /// once (a generated set and `collect`ed ones).
        #[arg(long, default_value = "data/train")]
        data: Vec<PathBuf>,
        /// Run folder: checkpoint, best model, metrics.csv, loss curves.
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Most epochs (the reference: 1500).
        #[arg(long, default_value_t = TrainConfig::default().max_epochs as u64, value_parser = count(1_000_000))]
        epochs: u64,
        /// Adam's learning rate [default: the network's, 3e-4 for paper, 1e-3 for keypoint] (the
        /// reference: 1e-7, which barely moves).
        #[arg(long)]
        lr: Option<f64>,
        /// Images per optimiser step (split into smaller passes where the device needs it).
        #[arg(long, default_value_t = TrainConfig::default().batch as u64, value_parser = count(4096))]
        batch: u64,
        /// Seed of the train/validation split, the initial weights and the epochs' order.
        #[arg(long, default_value_t = TrainConfig::default().seed)]
        seed: u64,
        /// Early stopping: epochs without a better validation loss.
        #[arg(long, default_value_t = TrainConfig::default().patience as u64, value_parser = count(1_000_000))]
        patience: u64,
        /// Share of the dataset held out for validation.
        #[arg(long, default_value_t = TrainConfig::default().val_fraction)]
        val_fraction: f64,
        /// Train on at most this many of the training samples (0: all).
        #[arg(long, default_value_t = TrainConfig::default().max_train_samples as u64)]
        max_train_samples: u64,
        /// Stop after the epoch that passes this many seconds of training (0: no cap).
        #[arg(long, default_value_t = TrainConfig::default().time_limit_s)]
        time_limit: f64,
        /// Learn the targets themselves, not their offset from the training mean.
        #[arg(long)]
        no_center: bool,
        /// Network: `paper`, the reference's CNN; `keypoint`, ours (heatmaps and soft-argmax);
        /// `policy`, the smoothing policy (pick map, place, grasp and stop; learns from `collect`ed
        /// sets, their stops included).
        #[arg(long, value_enum, default_value_t = TrainConfig::default().model)]
        model: ModelKind,
        /// Image side to train at, px, the dataset's images resampled to it [default: the
        /// dataset's; 128 for the policy]. A policy runs on images of any side later.
        #[arg(long)]
        size: Option<u32>,
        /// What the policy sees: rgb, or rgb+depth (the depth images `collect` writes, as height
        /// above the farthest point in view).
        #[arg(long, default_value = "rgb")]
        inputs: cloth_gpu::learn::policy::PolicyInputs,
        /// Channels of the policy's features (its trunk's quarter-resolution layers; the card
        /// records it). 48 measured no better than 32 on 2485 paper states (docs/experiments.md).
        #[arg(long, default_value_t = TrainConfig::default().width)]
        width: usize,
        /// Start from this run's best weights (same network, side, inputs and width), e.g. the last
        /// DAgger round's.
        #[arg(long)]
        init: Option<PathBuf>,
        /// Train the policy on the images as they are, not each under a random mirror or turn.
        #[arg(long)]
        no_augment: bool,
        /// Teach the policy every drag the supervisor weighed that gained coverage, not its choice
        /// alone: each takes a share ∝ exp((gain − best gain) / T) of the state's target (sets
        /// `collect`ed with `--label chosen` record them; 0: the choice alone).
        #[arg(long, default_value_t = TrainConfig::default().candidate_temperature)]
        candidate_temperature: f32,
        /// Teach the policy's home map, at every cloth point, the drag to where that material
        /// belongs (the home maps `collect` writes: the supervisor's own rule); the run then drops
        /// there (`home_reach` in its card), not at its place map's drop.
        #[arg(long)]
        teach_homes: bool,
        /// Teach the policy's gain map, besides its own drags in a DAgger set, the supervisor's
        /// chosen drag and what it gained at every state the supervisor acts in (sets `collect`ed
        /// with `--label chosen`): at the cells the policy never grabbed at, the gain it would
        /// otherwise guess.
        #[arg(long)]
        teach_chosen_gains: bool,
        /// Start afresh in a run folder that holds another run.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Predict grab and drop pixels for images with a trained run (a policy also prints its
    /// grasp lift and whether it stops).
    Predict {
        /// Run folder made by `train`.
        #[arg(long)]
        model: PathBuf,
        /// RGB PNG at the size the model was trained on (a policy: any size); repeat for several
        /// (all of one size).
        #[arg(long, required = true)]
        image: Vec<PathBuf>,
        /// The depth PNG of each image, in the same order (a policy on rgb+depth needs them:
        /// `generate --outputs rgb,depth` writes them).
        #[arg(long)]
        depth: Vec<PathBuf>,
        /// One JSON object per image, at full precision (grab_px, drop_px, lift_m, stop, stop_p, and gain: the coverage a policy whose gain map has learned expects its drag to gain, else null).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Write a trained run's weights as safetensors that PyTorch loads
    /// (`cloth_gpu.torch.load_model`), with the model card in the file's metadata.
    Export {
        /// Run folder made by `train`.
        #[arg(long)]
        model: PathBuf,
        /// The .safetensors file to write.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// The reference's error table, a violin plot and overlays for a test set (report.md).
    Evaluate {
        /// Run folder made by `train`; repeat for a table of several (NAME=DIR names a row).
        #[arg(long, required = true)]
        model: Vec<String>,
        /// Test dataset folder; repeat (NAME=DIR) for a table in OUT, each report in OUT/MODEL/SET.
        #[arg(long, default_value = "data/test")]
        data: Vec<String>,
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Test images drawn with targets and predictions on overlays.png.
        #[arg(long, default_value_t = 16)]
        overlays: usize,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Execute smoothing motions in the simulator: the model, oracle, supervisor, random and no-op policies.
    Smooth {
        /// Run folder made by `train` (without it every policy but the model runs).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value = "data/test")]
        data: PathBuf,
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Predict-and-act rounds per cloth.
        #[arg(long, default_value_t = 1, value_parser = count(20))]
        steps: u64,
        /// Only the first N test cloths.
        #[arg(long)]
        count: Option<usize>,
        /// Who steps the simulation (as for `generate`).
        #[arg(long, value_enum, default_value_t = Stepper::Auto)]
        stepper: Stepper,
        /// Which policies run, comma-separated, of model, oracle, supervisor, random, nothing
        /// [default: all, the model with --model] (the supervisor's simulations are the slowest).
        #[arg(long, value_delimiter = ',')]
        policies: Vec<cloth_gpu::eval::smooth::Policy>,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Imitation data: roll the supervisor (or, with --model, a trained run: DAgger) out on
    /// crumpled cloths and label every state it reaches with the supervisor's motion.
    Collect {
        /// Dataset whose cloths are rolled out (made by `generate`, e.g. with --pushes 2).
        #[arg(long, default_value = "data/train")]
        data: PathBuf,
        /// Roll out this run's policy instead of the supervisor's (the states it reaches).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output folder: a dataset `train` reads (images/, labels.csv, manifest.json).
        #[arg(long, default_value = "data/collected")]
        out: PathBuf,
        /// Steps rolled out per cloth.
        #[arg(long, default_value_t = 3, value_parser = count(20))]
        steps: u64,
        /// Only the first N cloths.
        #[arg(long)]
        count: Option<usize>,
        /// The label: the supervisor's chosen motion (best in the simulator) or its first candidate.
        #[arg(long, value_enum, default_value_t = Label::Chosen)]
        label: Label,
        #[arg(long, value_enum, default_value_t = Stepper::Auto)]
        stepper: Stepper,
        /// Replace an earlier collect run in --out.
        #[arg(long)]
        force: bool,
        /// The supervisor grabs only material the camera sees (the rendered surface where a
        /// particle projects is its own), not what its particles' layers call on top.
        #[arg(long)]
        supervisor_sees: bool,
        #[command(flatten)]
        learn: LearnArgs,
    },
    /// Measure throughput, with the CPU model and adapter; one JSON object per row with --json.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Maintainer tools: GPU/CPU drift, the physics report, substep cost.
    #[command(hide = true)]
    Dev {
        #[command(subcommand)]
        what: DevWhat,
    },
}

fn main() {
    // Headless machines: without XDG_RUNTIME_DIR the Vulkan loader's Wayland probe prints a
    // spurious "error:" line before every run.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // Burn 0.22 loads an optimiser's state (a resumed `train`) onto its default device, which
    // takes no argument: the CPU one, unless the user chose, so resuming opens no second GPU runtime.
    if std::env::var_os("BURN_DEVICE").is_none() {
        std::env::set_var("BURN_DEVICE", "flex");
    }
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    if let Err(e) = run(Cli::parse().command) {
        eprintln!("error: {e:#}");
        std::process::exit(if e.downcast_ref::<Error>().is_some_and(Error::is_input) { 2 } else { 1 });
    }
}

mod bench_args;
mod commands;
mod dev;
use bench_args::BenchWhat;
use commands::run;
use dev::DevWhat;
