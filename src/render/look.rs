//! What one sample looks like: cloth colour and pattern, table, light, sensor noise and camera.
//! The paper preset has one look for every sample ([`Look::from_settings`]); `--preset random`
//! draws one per sample (`scene`). [`LookGpu`] is its record in the renderer's storage buffer.

use super::{Camera, RenderSettings};
use crate::sim::layout::{gpu_struct, WgslScalar};
use serde::{Deserialize, Serialize};

/// A procedural pattern in the cloth's own coordinates (it deforms with the cloth).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pattern {
    #[default]
    Plain,
    Stripes,
    Checks,
    Dots,
    Plaid,
    Noise,
}

/// The patterns' names, in the order of [`Pattern`]'s variants (`randomize.patterns` takes them).
pub const PATTERNS: [&str; 6] = ["plain", "stripes", "checks", "dots", "plaid", "noise"];

impl Pattern {
    /// By its name in [`PATTERNS`].
    pub fn from_name(name: &str) -> Option<Self> {
        use Pattern::*;
        [Plain, Stripes, Checks, Dots, Plaid, Noise].into_iter().find(|p| p.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Plain => "plain",
            Self::Stripes => "stripes",
            Self::Checks => "checks",
            Self::Dots => "dots",
            Self::Plaid => "plaid",
            Self::Noise => "noise",
        }
    }
}

/// One sample's appearance and camera. Colours are linear RGB 0..1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Look {
    pub cloth_colour: [f32; 3],
    pub pattern: Pattern,
    pub pattern_colour: [f32; 3],
    /// Period of the pattern on the flat cloth, m, and its direction, degrees from the cloth's +u.
    pub pattern_period: f32,
    pub pattern_angle_deg: f32,
    pub table_colour: [f32; 3],
    /// Strength of the table's texture, 0 (plain) to 1.
    pub table_texture: f32,
    /// Direction towards the key light (normalised on use), its intensity (1 = the paper's) and
    /// the share of ambient light.
    pub light_direction: [f32; 3],
    pub light_intensity: f32,
    pub ambient: f32,
    /// Standard deviation of the Gaussian noise added to each channel, 0..1 of full scale, and the
    /// seed of that noise.
    pub sensor_noise: f32,
    pub noise_seed: u64,
    pub camera: Camera,
}

impl Look {
    /// The one look of the settings (the paper preset): plain cloth on a plain table.
    pub fn from_settings(s: &RenderSettings) -> Self {
        Self {
            cloth_colour: s.cloth_colour,
            pattern: Pattern::Plain,
            pattern_colour: s.cloth_colour,
            pattern_period: 0.01,
            pattern_angle_deg: 0.0,
            table_colour: s.table_colour,
            table_texture: 0.0,
            light_direction: s.light_direction,
            light_intensity: 1.0,
            ambient: s.ambient,
            sensor_noise: 0.0,
            noise_seed: 0,
            camera: s.camera.clone(),
        }
    }

    /// Whether the table is its plain colour (the clear colour), rather than textured or lit and
    /// laid under the cloth ([`Look::table_at`]).
    pub fn plain_table(&self) -> bool {
        self.table_texture == 0.0 && self.light_intensity == 1.0
    }

    /// The key light's orthographic view of the cloth's surroundings: the shadow map's clip space.
    pub fn light_view_proj(&self) -> glam::Mat4 {
        use glam::{Mat4, Vec3};
        let l = Vec3::from(self.light_direction).normalize();
        let t = Vec3::new(self.camera.target[0], self.camera.target[1], 0.0);
        let up = if l.y.abs() < 0.99 { Vec3::Y } else { Vec3::X };
        let r = SHADOW_REACH;
        Mat4::orthographic_rh(-r, r, -r, r, 0.0, 2.0 * SHADOW_DISTANCE)
            * Mat4::look_at_rh(t + l * SHADOW_DISTANCE, t, up)
    }

    /// The lit table's colour (linear 0..1) at world point `xy` (m): its colour × intensity, its
    /// texture (2 cm value noise), ambient plus the key light from above, `visible` (0..1) of
    /// which reaches it past the cloth.
    pub fn table_at(&self, xy: [f32; 2], visible: f32) -> [f32; 3] {
        let grain = value_noise([xy[0] / 0.02, xy[1] / 0.02]);
        let tex = 1.0 + self.table_texture * (grain - 0.5) * 2.0;
        let lz = glam::Vec3::from(self.light_direction).normalize().z.max(0.0);
        let lit = (self.ambient + (1.0 - self.ambient) * lz * visible) * self.light_intensity * tex;
        self.table_colour.map(|c| c * lit)
    }

    /// Its record for the shaders; `base` is the cloth's first particle in the position buffer,
    /// `size` the flat cloth's width and height (m), `slot` its atlas tile, `shadow_per_row` the
    /// shadow atlas's tiles a row (0: no shadows).
    pub fn gpu(&self, base: u32, size: [f32; 2], height_tint: f32, slot: u32, shadow_per_row: u32) -> LookGpu {
        let l = glam::Vec3::from(self.light_direction).normalize();
        let k = self.light_intensity;
        let scaled = |c: [f32; 3]| [c[0] * k, c[1] * k, c[2] * k];
        let (c, p, t) = (scaled(self.cloth_colour), scaled(self.pattern_colour), scaled(self.table_colour));
        let (sa, ca) = self.pattern_angle_deg.to_radians().sin_cos();
        LookGpu {
            view_proj: self.camera.view_proj().to_cols_array_2d(),
            light_view_proj: self.light_view_proj().to_cols_array_2d(),
            light: [l.x, l.y, l.z, self.ambient],
            cloth: [c[0], c[1], c[2], height_tint],
            pattern_colour: [p[0], p[1], p[2], self.pattern_period],
            pattern: [ca, sa, 0.0, 0.0],
            table: [t[0], t[1], t[2], self.table_texture],
            ids: [base, self.pattern as u32, slot, shadow_per_row],
            cloth_size: {
                let [cx, cy] = crate::cloth::cell_of(size);
                [cx, cy, size[0], size[1]]
            },
        }
    }
}

/// Half the side of the square the shadow map covers around the camera's target, m.
pub const SHADOW_REACH: f32 = 0.11;
/// How far the shadow map's eye is from the target, towards the light, m (its depth range is twice
/// this).
pub const SHADOW_DISTANCE: f32 = 0.2;

gpu_struct! {
    /// One drawn cloth's look, as `cloth.wgsl` reads it (the uniform `look`, at its draw's offset).
    pub struct LookGpu {
        pub view_proj: [[f32; 4]; 4],
        /// The shadow map's clip space ([`Look::light_view_proj`]).
        pub light_view_proj: [[f32; 4]; 4],
        /// xyz: direction towards the light; w: ambient share.
        pub light: [f32; 4],
        /// rgb: cloth colour × intensity; w: brightening per metre above the table.
        pub cloth: [f32; 4],
        /// rgb: pattern colour × intensity; w: pattern period, m.
        pub pattern_colour: [f32; 4],
        /// xy: cos and sin of the pattern's direction.
        pub pattern: [f32; 4],
        /// rgb: table colour × intensity; w: texture strength.
        pub table: [f32; 4],
        /// x: first particle of the cloth; y: pattern (`Pattern as u32`); z: atlas tile; w: shadow
        /// atlas tiles a row (0: no shadows).
        pub ids: [u32; 4],
        /// xy: the flat cloth's cell along x and y; zw: its width and height, m.
        pub cloth_size: [f32; 4],
    }
}

/// A hash of a lattice point to 0..1 (the weave hash of `cloth::texture01`'s family).
fn hash2(i: i32, j: i32) -> f32 {
    crate::cloth::texture01((i as u32).wrapping_mul(73_856_093) ^ (j as u32).wrapping_mul(19_349_663))
}

/// Smooth value noise in 0..1 on a unit lattice.
fn value_noise(q: [f32; 2]) -> f32 {
    let (cx, cy) = (q[0].floor(), q[1].floor());
    let (fx, fy) = (q[0] - cx, q[1] - cy);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (i, j) = (cx as i32, cy as i32);
    let a = hash2(i, j) + (hash2(i + 1, j) - hash2(i, j)) * sx;
    let b = hash2(i, j + 1) + (hash2(i + 1, j + 1) - hash2(i, j + 1)) * sx;
    a + (b - a) * sy
}

/// Adds the look's sensor noise to an RGB8 image, deterministically from its seed.
pub fn add_sensor_noise(rgb: &mut [u8], sigma: f32, seed: u64) {
    if sigma <= 0.0 {
        return;
    }
    let mut rng = crate::infra::rng::SplitMix64::new(seed);
    for v in rgb.iter_mut() {
        // Box–Muller, one normal per channel.
        let (u1, u2) = (rng.next_f64().max(1e-12), rng.next_f64());
        let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        *v = (*v as f64 + 255.0 * sigma as f64 * n).round().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_look_record_is_whole_vec4s_and_its_wgsl_twin_lists_them() {
        assert_eq!(std::mem::size_of::<LookGpu>(), 2 * 16 * 4 + 7 * 16);
        let w = LookGpu::wgsl();
        assert!(w.contains("view_proj: mat4x4<f32>") && w.contains("ids: vec4<u32>"), "{w}");
        for name in PATTERNS {
            assert_eq!(Pattern::from_name(name).map(Pattern::name), Some(name));
        }
    }

    #[test]
    fn sensor_noise_is_seeded_and_zero_noise_changes_nothing() {
        let img = vec![128u8; 300];
        let (mut a, mut b, mut c) = (img.clone(), img.clone(), img.clone());
        add_sensor_noise(&mut a, 0.02, 7);
        add_sensor_noise(&mut b, 0.02, 7);
        add_sensor_noise(&mut c, 0.0, 7);
        assert_eq!(a, b);
        assert_eq!(c, img);
        assert_ne!(a, img);
        let sd = (a.iter().map(|&v| (v as f64 - 128.0).powi(2)).sum::<f64>() / 300.0).sqrt();
        assert!((sd - 0.02 * 255.0).abs() < 1.5, "{sd}");
    }
}
