//! The camera: one view-projection matrix for the images and for the labels. Straight down by
//! default (the paper's); `--preset random` tilts and turns it per sample.
//!
//! Pixel convention: origin at the top-left corner of the image, x to the right, y down, and
//! the centre of pixel (i, j) at (i + 0.5, j + 0.5). World +x is image right, world +y is image up.

use glam::{Mat4, Vec3, Vec4};
use serde::{Deserialize, Serialize};

/// A pinhole camera aimed at `target` on the table (the flat cloth's centre by default):
/// straight down (−z) from `height`, or tilted back from the image's bottom edge by `tilt_deg`,
/// the whole rig turned about the vertical by `yaw_deg`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// Height of the camera above the table, m.
    pub height: f32,
    /// Width of the table seen across the image at the cloth's centre, m. The default frames the
    /// flat cloth (10 cm) in three quarters of the width, and every corner the scenario can reach.
    pub view_width: f32,
    /// Tilt of the optical axis from vertical, degrees.
    pub tilt_deg: f32,
    /// Turn of the rig about the vertical through the cloth's centre, degrees (counter-clockwise
    /// seen from above: at 90 the image's up is world −x).
    pub yaw_deg: f32,
    /// The table point at the image centre, world xy, m.
    pub target: [f32; 2],
}

impl Default for Camera {
    fn default() -> Self {
        Self { height: 0.5, view_width: crate::cloth::SIZE / 0.75, tilt_deg: 0.0, yaw_deg: 0.0, target: [0.0, 0.0] }
    }
}

impl Camera {
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.height.is_finite() && (0.05..=10.0).contains(&self.height)) {
            return Err(crate::Error::Config("camera.height must be within 0.05..10 m".into()));
        }
        if !(self.view_width.is_finite() && (0.05..=1.0).contains(&self.view_width)) {
            return Err(crate::Error::Config("camera.view_width must be within 0.05..1 m".into()));
        }
        if !(self.tilt_deg.is_finite() && (0.0..=60.0).contains(&self.tilt_deg) && self.yaw_deg.is_finite()) {
            return Err(crate::Error::Config(
                "camera.tilt_deg must be within 0..60 degrees and camera.yaw_deg finite".into(),
            ));
        }
        if !self.target.iter().all(|t| t.is_finite() && t.abs() <= 0.5) {
            return Err(crate::Error::Config("camera.target must be within 0.5 m of the cloth's centre".into()));
        }
        Ok(())
    }

    /// Straight down and unturned: the paper's camera, whose matrices keep their original form
    /// (so its images and labels keep their bits).
    fn top_down(&self) -> bool {
        self.tilt_deg == 0.0 && self.yaw_deg == 0.0 && self.target == [0.0, 0.0]
    }

    /// Distance from the camera to the cloth's centre, m.
    pub fn distance(&self) -> f32 {
        if self.top_down() {
            self.height
        } else {
            self.height / self.tilt_deg.to_radians().cos()
        }
    }

    /// Where the camera is, world m.
    pub fn position(&self) -> Vec3 {
        if self.top_down() {
            return Vec3::new(0.0, 0.0, self.height);
        }
        let back = self.height * self.tilt_deg.to_radians().tan();
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        Vec3::new(self.target[0] + back * s, self.target[1] - back * c, self.height)
    }

    /// The world direction that is up in the image at the cloth's centre.
    fn up(&self) -> Vec3 {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        if self.top_down() {
            Vec3::Y
        } else {
            Vec3::new(-s, c, 0.0)
        }
    }

    /// Vertical (= horizontal) field of view, radians.
    pub fn fov(&self) -> f32 {
        2.0 * (0.5 * self.view_width / self.distance()).atan()
    }

    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.position(), Vec3::new(self.target[0], self.target[1], 0.0), self.up())
    }

    /// Clip-space matrix (wgpu depth range 0..1).
    pub fn view_proj(&self) -> Mat4 {
        let d = self.distance();
        Mat4::perspective_rh(self.fov(), 1.0, 0.25 * d, 2.0 * d) * self.view()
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
        size as f32 * self.distance() / self.view_width
    }

    /// For pixel (x, y) of an image of `size` pixels: the table point (world xy, m) its centre
    /// sees and that point's distance along the optical axis (m). The matrices are set up once.
    pub fn table_points(&self, size: u32) -> impl Fn(u32, u32) -> ([f32; 2], f32) {
        let inv = self.view_proj().inverse();
        let view = self.view();
        let s = size as f32;
        move |x, y| {
            let (nx, ny) = (2.0 * (x as f32 + 0.5) / s - 1.0, 1.0 - 2.0 * (y as f32 + 0.5) / s);
            let a = inv.project_point3(Vec3::new(nx, ny, 0.0));
            let b = inv.project_point3(Vec3::new(nx, ny, 1.0));
            let p = a + (b - a) * (-a.z / (b.z - a.z));
            ([p.x, p.y], -(view * p.extend(1.0)).z)
        }
    }

    /// Where the pixel (u, v) of an image of `size` pixels sees the plane z = `z` (world metres).
    pub fn unproject_to_plane(&self, uv: [f32; 2], size: u32, z: f32) -> Vec3 {
        if !self.top_down() {
            // The pixel's ray, from its points on the near and far planes, meets the plane.
            let inv = self.view_proj().inverse();
            let s = size as f32;
            let (x, y) = (2.0 * uv[0] / s - 1.0, 1.0 - 2.0 * uv[1] / s);
            let a = inv.project_point3(Vec3::new(x, y, 0.0));
            let b = inv.project_point3(Vec3::new(x, y, 1.0));
            let t = (z - a.z) / (b.z - a.z);
            return a + (b - a) * t;
        }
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

    /// A tilted, turned camera still sees the cloth's centre at the image centre, leans back from
    /// the image's bottom edge, and unprojects what it projects.
    #[test]
    fn a_tilted_camera_projects_and_unprojects_consistently() {
        let cam = Camera { tilt_deg: 20.0, yaw_deg: 130.0, target: [0.01, -0.02], ..Default::default() };
        let size = 256;
        let c = cam.project(Vec3::new(0.01, -0.02, 0.0), size);
        assert!((c[0] - 128.0).abs() < 1e-3 && (c[1] - 128.0).abs() < 1e-3, "{c:?}");
        assert!((cam.position().z - cam.height).abs() < 1e-6);
        // Seen from its tilt, the near side of the table (towards the camera) is below centre.
        let towards = Vec3::new(0.01, -0.02, 0.0)
            + (Vec3::new(cam.position().x - 0.01, cam.position().y + 0.02, 0.0)).normalize() * 0.03;
        assert!(cam.project(towards, size)[1] > 128.0);
        for p in [Vec3::new(0.031, -0.042, 0.0), Vec3::new(-0.02, 0.017, 0.004)] {
            let back = cam.unproject_to_plane(cam.project(p, size), size, p.z);
            assert!((back - p).length() < 1e-5, "{back} vs {p}");
        }
        let flat = Camera::default();
        assert_eq!(flat.view(), Mat4::look_at_rh(Vec3::new(0.0, 0.0, 0.5), Vec3::ZERO, Vec3::Y));
    }
}
