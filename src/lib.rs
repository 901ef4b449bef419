//! cloth-gpu: batched cloth simulation on one wgpu device, for robot-learning data on cloth
//! smoothing.
//!
//! Stages, each reading what the one before left on the GPU:
//! [`cloth`] (geometry, material, constants) → [`sim`] (XPBD pipelines and their CPU reference)
//! → [`render`] (images from the simulator's buffers) → [`dataset`] (PNG, labels, manifest).

pub mod bench;
pub mod cloth;
pub mod config;
pub mod dataset;
pub mod devtools;
pub mod episode;
pub mod error;
pub mod eval;
pub mod gpu;
pub mod io;
pub mod learn;
pub mod machine;
pub mod plot;
pub mod progress;
pub mod reference;
pub mod render;
pub mod rng;
pub mod scene;
pub mod sim;

pub use error::{Error, Result};
