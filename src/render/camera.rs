//! The top-down camera: one view-projection matrix for the images and for the labels.
//!
//! Pixel convention: origin at the top-left corner of the image, x to the right, y down, and
//! the centre of pixel (i, j) at (i + 0.5, j + 0.5). World +x is image right, world +y is image up.

use glam::{Mat4, Vec3, Vec4};
use serde::{Deserialize, Serialize};

/// A pinhole camera straight above the cloth's centre, looking down (−z).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// Height of the camera above the table, m.
    pub height: f32,
    /// Width of the table seen across the image at table height, m. The default frames the flat
    /// cloth (10 cm) in three quarters of the width, and every corner the scenario can reach.
    pub view_width: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Self { height: 0.5, view_width: crate::cloth::SIZE / 0.75 }
    }
}

impl Camera {
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.height.is_finite() && (0.05..=10.0).contains(&self.height)) {
            return Err(crate::Error::InvalidParameter("camera.height must be within 0.05..10 m".into()));
        }
        if !(self.view_width.is_finite() && (0.05..=1.0).contains(&self.view_width)) {
            return Err(crate::Error::InvalidParameter("camera.view_width must be within 0.05..1 m".into()));
        }
        Ok(())
    }

    /// Vertical (= horizontal) field of view, radians.
    pub fn fov(&self) -> f32 {
        2.0 * (0.5 * self.view_width / self.height).atan()
    }

    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(Vec3::new(0.0, 0.0, self.height), Vec3::ZERO, Vec3::Y)
    }

    /// Clip-space matrix (wgpu depth range 0..1).
    pub fn view_proj(&self) -> Mat4 {
        Mat4::perspective_rh(self.fov(), 1.0, 0.25 * self.height, 2.0 * self.height) * self.view()
    }

    /// Pixel coordinates of a world point in a square image of `size` pixels.
    pub fn project(&self, p: Vec3, size: u32) -> [f32; 2] {
        let c: Vec4 = self.view_proj() * p.extend(1.0);
        let ndc = c / c.w;
        let s = size as f32;
        [(ndc.x + 1.0) * 0.5 * s, (1.0 - ndc.y) * 0.5 * s]
    }

    /// Focal length in pixels for a square image of `size` pixels (fx = fy; principal point at the
    /// image centre).
    pub fn focal_px(&self, size: u32) -> f32 {
        size as f32 * self.height / self.view_width
    }

    /// Where the pixel (u, v) of an image of `size` pixels sees the plane z = `z` (world metres).
    pub fn unproject_to_plane(&self, uv: [f32; 2], size: u32, z: f32) -> Vec3 {
        let f = self.focal_px(size);
        let depth = self.height - z;
        let s = size as f32 * 0.5;
        Vec3::new((uv[0] - s) / f * depth, (s - uv[1]) / f * depth, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_matches_the_pinhole_model_and_round_trips() {
        let cam = Camera::default();
        let size = 256;
        // The image centre sees the origin; the flat cloth spans three quarters of the width.
        let c = cam.project(Vec3::ZERO, size);
        assert!((c[0] - 128.0).abs() < 1e-3 && (c[1] - 128.0).abs() < 1e-3);
        let left = cam.project(Vec3::new(-0.05, 0.0, 0.0), size);
        let right = cam.project(Vec3::new(0.05, 0.0, 0.0), size);
        assert!(((right[0] - left[0]) / 256.0 - 0.75).abs() < 1e-3);
        // +y is up in the image.
        assert!(cam.project(Vec3::new(0.0, 0.03, 0.0), size)[1] < 128.0);
        for p in [Vec3::new(0.031, -0.042, 0.0), Vec3::new(-0.02, 0.017, 0.004)] {
            let uv = cam.project(p, size);
            let f = cam.focal_px(size);
            assert!((uv[0] - (128.0 + f * p.x / (cam.height - p.z))).abs() < 1e-2);
            let back = cam.unproject_to_plane(uv, size, p.z);
            assert!((back - p).length() < 1e-6, "{back} vs {p}");
        }
    }
}
