//! Headless rendering of simulated cloths: the camera ([`camera`]) and the batched renderer
//! ([`pipeline`]), which draws many cloths per pass into an atlas straight from the simulator's
//! position buffer and reads each atlas back once.

pub mod camera;
pub mod pipeline;

pub use camera::Camera;
pub use pipeline::{ClothRenderer, RenderSettings};
