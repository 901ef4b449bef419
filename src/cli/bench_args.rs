//! `cloth-gpu bench`'s subcommands and their options.

use super::{count, GpuArgs};
use clap::Subcommand;
use cloth_gpu::config::Preset;
use cloth_gpu::episode::Stepper;
use cloth_gpu::infra::gpu_context::AdapterChoice;
use cloth_gpu::learn::model::ModelKind;
use cloth_gpu::learn::BackendChoice;
use cloth_gpu::render::Shading;

#[derive(Subcommand)]
pub enum BenchWhat {
    /// End-to-end dataset generation into a temporary folder, per stepper, with the split between stages.
    Generate {
        /// Samples to generate (into a temporary folder that is removed afterwards).
        #[arg(long, default_value_t = 3000, value_parser = count(1_000_000))]
        instances: u64,
        /// Seed of the dataset.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Steppers to measure in turn (comma-separated: gpu, cpu, auto).
        #[arg(long, value_delimiter = ',', default_value = "gpu,cpu")]
        steppers: Vec<Stepper>,
        /// Scene presets, each with each shading, in turn.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "paper")]
        presets: Vec<Preset>,
        #[arg(long, value_enum, value_delimiter = ',', default_value = "flat")]
        shadings: Vec<Shading>,
        /// One JSON object per stepper (else pretty-printed).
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
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(usize))]
        steps: usize,
        #[arg(long)]
        json: bool,
        #[arg(long, value_enum, default_value_t = AdapterChoice::Auto)]
        adapter: AdapterChoice,
    },
    /// The PNG settings a dataset could be written with, on a dataset's own images: encoding
    /// ms and KB per image per output kind, each checked to decode to the same samples.
    Png {
        /// A dataset folder (its images/, depth/, mask/, uv/ are read).
        #[arg(long, default_value = "data/train")]
        data: std::path::PathBuf,
        /// Images of each kind to encode (the first by name).
        #[arg(long, default_value_t = 200)]
        images: usize,
        /// Rounds of every setting in turn; the fastest round counts.
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        #[arg(long)]
        json: bool,
    },
    /// Whole scenarios per second at several batch sizes: the WGSL kernels, the Rust reference on
    /// every core, and on one thread.
    Sim {
        /// Comma-separated instance counts.
        #[arg(long, value_delimiter = ',', default_value = "1,100,1000,3000,10000")]
        instances: Vec<u64>,
        /// Seed of the reference pushes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also run the Rust reference on every core for counts up to this.
        #[arg(long, default_value_t = 1000)]
        parallel_max: u64,
        /// Also run it on one thread for counts up to this.
        #[arg(long, default_value_t = 1)]
        cpu_max: u64,
        /// One JSON object per line (else a table).
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        gpu: GpuArgs,
    },
}
