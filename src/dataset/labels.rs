//! One row of `labels.csv`: the smoothing motion in pixels and metres, the push that made the
//! sample, what re-simulates it, and its health.

use crate::render::Camera;
use crate::sim::health::Health;
use crate::sim::scenario::Push;
use glam::Vec3;

/// Column names of `labels.csv`, in order.
pub const COLUMNS: [&str; 27] = [
    "id",
    "image",
    "seed",
    "index",
    "grab_u",
    "grab_v",
    "drop_u",
    "drop_v",
    "grab_x",
    "grab_y",
    "drop_x",
    "drop_y",
    "push_angle_deg",
    "push_distance_m",
    "press_dx_m",
    "press_dy_m",
    "settled",
    "substeps",
    "corner_error_m",
    "max_strain",
    "max_strain_off_grip",
    "rest_strain",
    "ground_penetration_m",
    "effector_penetration_m",
    "self_intersections",
    "healthy",
    "health_flags",
];

#[derive(Clone, Debug, PartialEq)]
pub struct LabelRow {
    pub id: u64,
    pub seed: u64,
    pub push: Push,
    /// Smoothing motion: grab where the material the effector pressed ended up (on the displaced
    /// corner), drop where the push started (where that material was); pixels (origin top-left,
    /// y down, pixel centres at +0.5) and world metres.
    pub grab_px: [f32; 2],
    pub drop_px: [f32; 2],
    pub grab_m: [f32; 2],
    pub drop_m: [f32; 2],
    pub settled: bool,
    pub substeps: u32,
    /// How far the cloth's corner ended from where the push should have left it (the effector's
    /// end point plus the corner's offset from the press point), m.
    pub corner_error: f32,
    /// The health measurements the flags are drawn from (see [`Health`]), so a user can set
    /// their own limits.
    pub max_strain: f32,
    pub max_strain_off_grip: f32,
    pub rest_strain: f32,
    pub ground_penetration: f32,
    pub effector_penetration: f32,
    pub self_intersections: u32,
    pub flags: Vec<String>,
}

/// A corner that ended farther than this from where the push left it is flagged: the push sprang
/// back (the labels still follow the material, so they match the image).
pub const CORNER_ERROR_LIMIT: f32 = 0.01;

impl LabelRow {
    /// Labels of one simulated sample from its final `positions`, through the same camera as the
    /// image. Grab is the final position of the material point that lay under the press point
    /// (projected at its height: it is what the image shows); drop, the press point on the flat
    /// cloth, is projected at the height of the cloth's particles on the table (`surface_z`).
    /// Where a push springs back, the grab point follows the material, not the effector's end.
    #[allow(clippy::too_many_arguments)]
    pub fn new(id: u64, seed: u64, push: &Push, health: &Health, positions: &[[f32; 4]], camera: &Camera, size: u32, surface_z: f32) -> Self {
        let grab = crate::cloth::mesh::material_point(positions, [push.start[0], push.start[1]]);
        let drop = Vec3::new(push.start[0], push.start[1], surface_z);
        let corner = positions[0];
        let expect = push.corner_end();
        let corner_error = ((corner[0] - expect[0]).powi(2) + (corner[1] - expect[1]).powi(2)).sqrt();
        let mut flags = health.flags.clone();
        if !corner_error.is_finite() || corner_error > CORNER_ERROR_LIMIT {
            flags.push(format!("corner ended {:.1} mm from where the push left it", 1e3 * corner_error));
        }
        Self {
            id,
            seed,
            push: push.clone(),
            grab_px: camera.project(grab, size),
            drop_px: camera.project(drop, size),
            grab_m: [grab.x, grab.y],
            drop_m: [drop.x, drop.y],
            settled: health.settled,
            substeps: health.substeps,
            corner_error,
            max_strain: health.max_strain,
            max_strain_off_grip: health.max_strain_off_grip,
            rest_strain: health.rest_strain,
            ground_penetration: health.max_ground_penetration,
            effector_penetration: health.max_effector_penetration,
            self_intersections: health.self_intersections,
            flags,
        }
    }

    pub fn image_name(id: u64) -> String {
        format!("images/{id:06}.png")
    }

    /// The CSV line (no newline). Fixed formatting, so the same sample always writes the same bytes.
    pub fn to_csv(&self) -> String {
        let flags = self.flags.join("; ").replace('"', "'");
        format!(
            "{},{},{},{},{:.3},{:.3},{:.3},{:.3},{:.6},{:.6},{:.6},{:.6},{:.4},{:.6},{:.6},{:.6},{},{},{:.6},{:.4},{:.4},{:.4},{:.6},{:.6},{},{},\"{}\"",
            self.id,
            Self::image_name(self.id),
            self.seed,
            self.push.index,
            self.grab_px[0],
            self.grab_px[1],
            self.drop_px[0],
            self.drop_px[1],
            self.grab_m[0],
            self.grab_m[1],
            self.drop_m[0],
            self.drop_m[1],
            self.push.angle_deg,
            self.push.distance,
            self.push.press_offset[0],
            self.push.press_offset[1],
            self.settled as u8,
            self.substeps,
            self.corner_error,
            self.max_strain,
            self.max_strain_off_grip,
            self.rest_strain,
            self.ground_penetration,
            self.effector_penetration,
            self.self_intersections,
            self.flags.is_empty() as u8,
            flags
        )
    }

    pub fn header() -> String {
        COLUMNS.join(",")
    }
}

/// Whether a `labels.csv` data line says the sample settled and is healthy.
pub fn line_settled_healthy(line: &str) -> (bool, bool) {
    let col = |name: &str| COLUMNS.iter().position(|c| *c == name).expect("known column");
    let fields: Vec<&str> = line.split(',').collect();
    let flag = |name: &str| fields.get(col(name)) == Some(&"1");
    (flag("settled"), flag("healthy"))
}

/// The id of a `labels.csv` line (its first field), if it is a complete data line.
pub fn line_id(line: &str) -> Option<u64> {
    let fields = line.matches(',').count() + 1;
    if fields < COLUMNS.len() || !line.ends_with('"') {
        return None;
    }
    line.split(',').next()?.parse().ok()
}
