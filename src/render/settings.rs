//! How images are made: [`RenderSettings`] (the `[render]` table) and [`Shading`].

use super::Camera;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// How the cloth's surface is lit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Shading {
    /// One normal per triangle (screen-space derivatives): the paper preset's images, bit for bit.
    #[default]
    Flat,
    /// Normals from the particle grid, interpolated across each triangle: folds read as curves.
    Smooth,
}

/// How images are made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// Side of the saved image, px.
    pub size: u32,
    /// Each image is drawn at `size × supersample` and box-filtered down (the reference captured
    /// 1000² and downsampled to 256²; on top of this every draw uses 4× MSAA).
    pub supersample: u32,
    /// Table colour, linear RGB 0..1.
    pub table_colour: [f32; 3],
    /// Cloth colour, linear RGB 0..1.
    pub cloth_colour: [f32; 3],
    /// Direction towards the light (normalised on use).
    pub light_direction: [f32; 3],
    /// Share of ambient light, 0..1.
    pub ambient: f32,
    /// Brightening per metre above the table (a flap on the cloth is a little brighter).
    pub height_tint: f32,
    /// Flat (the paper preset's default) or smooth.
    pub shading: Shading,
    /// Smooth shading only: vertices a grid cell of the refined surface along each side (1: the
    /// particle grid itself), and whether the key light casts shadows.
    pub subdivision: u32,
    pub shadows: bool,
    pub camera: Camera,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            size: 256,
            supersample: 2,
            table_colour: [0.30, 0.32, 0.36],
            cloth_colour: [0.92, 0.88, 0.80],
            light_direction: [-0.45, 0.35, 1.0],
            ambient: 0.25,
            height_tint: 40.0,
            shading: Shading::Flat,
            subdivision: 2,
            shadows: true,
            camera: Camera::default(),
        }
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<()> {
        let bad = |w: &str| Err(Error::Config(w.to_string()));
        if !(16..=4096).contains(&self.size) {
            return bad("image size must be within 16..4096 px");
        }
        if !(1..=8).contains(&self.supersample) || self.size * self.supersample > 8192 {
            return bad("supersample must be within 1..8 and size × supersample at most 8192");
        }
        let all = self.table_colour.iter().chain(&self.cloth_colour).chain(&self.light_direction);
        if all.clone().any(|c| !c.is_finite()) || !(0.0..=1.0).contains(&self.ambient) || !self.height_tint.is_finite()
        {
            return bad("render colours, light and ambient must be finite (ambient within 0..1)");
        }
        if self.light_direction.iter().all(|c| *c == 0.0) {
            return bad("light_direction must not be zero");
        }
        if !(1..=8).contains(&self.subdivision) {
            return bad("render.subdivision must be within 1..8");
        }
        self.camera.validate()
    }

    /// Side of one rendered tile before downsampling, px.
    pub fn tile(&self) -> u32 {
        self.size * self.supersample
    }
}
