//! Headless rendering of simulated cloths: the settings ([`settings`]), the camera ([`camera`]),
//! each sample's look ([`look`]) and the batched renderer ([`pipeline`]), which draws many cloths
//! per pass into an atlas straight from the simulator's position buffer and reads each atlas back
//! once.

mod atlas;
pub mod camera;
pub mod look;
pub mod pipeline;
pub mod settings;

pub use camera::Camera;
pub use look::{Look, Pattern};
pub use pipeline::{ClothRenderer, Drawn, Item};
pub use settings::{RenderSettings, Shading};
