//! cloth-gpu: batched cloth simulation on one wgpu device, for robot-learning data on cloth
//! smoothing.
//!
//! Stages, each reading what the one before left on the GPU:
//! [`cloth`] (geometry, material, constants) → [`sim`] (XPBD pipelines and their CPU reference)
//! → [`render`] (images from the simulator's buffers) → [`dataset`] (PNG, labels, manifest);
//! [`scene`] draws what each sample simulates, [`episode`] steps and renders a batch, [`eval`]
//! and [`learn`] smooth and train, [`env`] steps smoothing episodes for Python, [`bench`]
//! measures. [`infra`]: what they all stand on (the wgpu context, atomic files, PNG, plots,
//! progress, the seeded RNG, the machine). Without the `learn` feature (the Python extension's
//! build) there is no Burn: no `learn`, `bench`, `evaluate`, `smooth` or `collect`.

#[cfg(feature = "learn")]
pub mod bench;
pub mod cloth;
pub mod config;
pub mod dataset;
pub mod env;
pub mod episode;
pub mod error;
pub mod eval;
pub mod infra;
#[cfg(feature = "learn")]
pub mod learn;
pub mod render;
pub mod scene;
pub mod sim;

pub use error::{Error, Result};
