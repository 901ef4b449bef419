//! What every stage stands on: the wgpu context, atomic files, PNG, plots, progress, the seeded
//! random stream and the machine a figure came from. Nothing here knows about cloths.

pub mod gpu_context;
pub mod io;
pub mod machine;
pub mod plot;
pub mod png;
pub mod progress;
pub mod rng;
