//! The `[randomize]` section: the ranges `--preset random` draws each sample's scene from. Every
//! range is `[min, max]`, drawn uniformly; its unit is in its doc comment and in
//! `assets/default.toml`.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

pub use crate::render::look::PATTERNS;

/// The ranges of `--preset random`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeConfig {
    /// Chances of a push from a corner, from a point on an edge and from an interior point
    /// (normalised on use).
    pub push_weights: [f32; 3],
    /// Push direction from a corner, degrees from the first edge leaving that corner
    /// counter-clockwise (0..90 points onto the cloth).
    pub corner_angle_deg: [f32; 2],
    /// Press point along an edge, as a share of its length from its first corner.
    pub edge_position: [f32; 2],
    /// Push direction from an edge point, degrees from the inward normal (−90..90 points onto the
    /// cloth).
    pub edge_angle_deg: [f32; 2],
    /// Interior press point, as a share of the side from the bottom-left corner (both axes).
    pub interior_position: [f32; 2],
    /// Push length from a corner, m (at most 0.7 of the cloth's shorter side, as the paper's 7 cm
    /// of 10 cm).
    pub push_distance: [f32; 2],
    /// Push length from an edge or interior point, m: such a push mostly slides the whole cloth,
    /// so it is shorter (and the camera aims half-way along it). It ends over the flat cloth.
    pub slide_distance: [f32; 2],
    /// Width (along x) and height (along y) of the flat cloth, m, each drawn on its own, within
    /// 7..12.5 cm (`cloth::SIDE_RANGE`: up to 1.8:1).
    pub cloth_width: [f32; 2],
    pub cloth_height: [f32; 2],
    /// Areal density, kg/m².
    pub areal_density: [f32; 2],
    /// Compliance of the bending constraints, m/N (drawn log-uniformly).
    pub bend_compliance: [f32; 2],
    /// Compliance of the structural edges, m/N (drawn log-uniformly).
    pub stretch_compliance: [f32; 2],
    /// Static friction of the cloth on the table (kinetic keeps the config's kinetic/static ratio).
    pub table_friction: [f32; 2],
    /// Cloth colour hue (HSV, degrees), saturation and value (0..1).
    pub cloth_hue_deg: [f32; 2],
    pub cloth_saturation: [f32; 2],
    pub cloth_value: [f32; 2],
    /// Patterns to draw from, uniformly (names from [`PATTERNS`]).
    pub patterns: Vec<String>,
    /// Period of a pattern on the flat cloth, m.
    pub pattern_period: [f32; 2],
    /// Table colour saturation and value (HSV, 0..1), and the strength of its texture (0..1).
    pub table_saturation: [f32; 2],
    pub table_value: [f32; 2],
    pub table_texture: [f32; 2],
    /// Light elevation above the table, degrees (azimuth is uniform over the circle).
    pub light_elevation_deg: [f32; 2],
    /// Light intensity (1 = the paper preset's) and share of ambient light (0..1).
    pub light_intensity: [f32; 2],
    pub ambient: [f32; 2],
    /// Standard deviation of Gaussian sensor noise added to each channel, 0..1 of full scale (off
    /// by default: noisy PNGs take three times as long to encode).
    pub sensor_noise: [f32; 2],
    /// Camera height above the table, m.
    pub camera_height: [f32; 2],
    /// Camera tilt from looking straight down, degrees (it then leans back from the image's
    /// bottom edge, still aimed at the cloth's centre).
    pub camera_tilt_deg: [f32; 2],
    /// Camera yaw about the vertical, degrees.
    pub camera_yaw_deg: [f32; 2],
    /// Width of the table seen across the image at the cloth's centre, m (with the height this
    /// sets the field of view). At least the longest cloth side and a margin, so the cloth is in view.
    pub view_width: [f32; 2],
}

impl Default for RandomizeConfig {
    fn default() -> Self {
        Self {
            push_weights: [0.5, 0.3, 0.2],
            corner_angle_deg: [10.0, 80.0],
            edge_position: [0.15, 0.85],
            edge_angle_deg: [-60.0, 60.0],
            interior_position: [0.25, 0.75],
            push_distance: [0.01, 0.07],
            slide_distance: [0.01, 0.04],
            cloth_width: [0.085, 0.12],
            cloth_height: [0.085, 0.12],
            areal_density: [0.08, 0.2],
            bend_compliance: [1.0, 4.0],
            stretch_compliance: [5e-7, 2e-6],
            table_friction: [0.9, 1.3],
            cloth_hue_deg: [0.0, 360.0],
            cloth_saturation: [0.0, 0.75],
            cloth_value: [0.35, 0.95],
            patterns: PATTERNS.iter().map(|p| p.to_string()).collect(),
            pattern_period: [0.008, 0.03],
            table_saturation: [0.0, 0.4],
            table_value: [0.08, 0.55],
            table_texture: [0.0, 0.3],
            light_elevation_deg: [40.0, 85.0],
            light_intensity: [0.75, 1.15],
            ambient: [0.15, 0.4],
            sensor_noise: [0.0, 0.0],
            camera_height: [0.4, 0.6],
            camera_tilt_deg: [0.0, 25.0],
            camera_yaw_deg: [0.0, 360.0],
            view_width: [0.145, 0.175],
        }
    }
}

/// The least view width the camera may have, as a multiple of the cloth's longer side: a pushed
/// cloth reaches a little past its flat rectangle, and a tilted camera sees less on its far side.
pub const VIEW_MARGIN: f32 = 1.2;

/// Refuses a camera view (the config key `key`) narrower than a cloth of longer side `side` (m)
/// with its margin.
pub fn check_view_width(key: &str, width: f32, side: f32) -> Result<()> {
    let need = VIEW_MARGIN * side;
    if width < need {
        return Err(Error::Config(format!(
            "{key}: {width} m is narrower than the cloth ({side} m side) with its margin ({need:.3} m): the camera would not see the whole cloth"
        )));
    }
    Ok(())
}

impl RandomizeConfig {
    /// Checks every range; an error names the key (`randomize.KEY`).
    pub fn validate(&self) -> Result<()> {
        let [side_lo, side_hi] = crate::cloth::SIDE_RANGE;
        let ranges: [(&str, [f32; 2], f32, f32); 27] = [
            ("cloth_width", self.cloth_width, side_lo, side_hi),
            ("cloth_height", self.cloth_height, side_lo, side_hi),
            ("corner_angle_deg", self.corner_angle_deg, 0.0, 90.0),
            ("edge_position", self.edge_position, 0.0, 1.0),
            ("edge_angle_deg", self.edge_angle_deg, -90.0, 90.0),
            ("interior_position", self.interior_position, 0.0, 1.0),
            ("push_distance", self.push_distance, 0.001, 0.1),
            ("slide_distance", self.slide_distance, 0.001, 0.1),
            ("areal_density", self.areal_density, 0.01, 2.0),
            ("bend_compliance", self.bend_compliance, 1e-4, 100.0),
            ("stretch_compliance", self.stretch_compliance, 1e-9, 1e-4),
            ("table_friction", self.table_friction, 0.0, 3.0),
            ("cloth_hue_deg", self.cloth_hue_deg, 0.0, 360.0),
            ("cloth_saturation", self.cloth_saturation, 0.0, 1.0),
            ("cloth_value", self.cloth_value, 0.0, 1.0),
            ("pattern_period", self.pattern_period, 0.002, 0.2),
            ("table_saturation", self.table_saturation, 0.0, 1.0),
            ("table_value", self.table_value, 0.0, 1.0),
            ("table_texture", self.table_texture, 0.0, 1.0),
            ("light_elevation_deg", self.light_elevation_deg, 5.0, 90.0),
            ("light_intensity", self.light_intensity, 0.0, 4.0),
            ("ambient", self.ambient, 0.0, 1.0),
            ("sensor_noise", self.sensor_noise, 0.0, 0.5),
            ("camera_height", self.camera_height, 0.1, 5.0),
            ("camera_tilt_deg", self.camera_tilt_deg, 0.0, 45.0),
            ("camera_yaw_deg", self.camera_yaw_deg, -360.0, 720.0),
            ("view_width", self.view_width, 0.0, 1.0),
        ];
        for (key, [lo, hi], min, max) in ranges {
            let bad = |why: String| Err(Error::Config(format!("randomize.{key}: {why}")));
            if !(lo.is_finite() && hi.is_finite()) {
                return bad("must be finite numbers".into());
            }
            if lo > hi {
                return bad(format!("min {lo} is above max {hi}"));
            }
            if lo < min || hi > max {
                return bad(format!("[{lo}, {hi}] is outside {min}..{max}"));
            }
        }
        check_view_width("randomize.view_width", self.view_width[0], self.cloth_width[1].max(self.cloth_height[1]))?;
        let w = self.push_weights;
        if w.iter().any(|x| !x.is_finite() || *x < 0.0) || w.iter().sum::<f32>() <= 0.0 {
            return Err(Error::Config(
                "randomize.push_weights: three chances ≥ 0 (corner, edge, interior), not all 0".into(),
            ));
        }
        if self.patterns.is_empty() {
            return Err(Error::Config(format!("randomize.patterns: name at least one of {}", PATTERNS.join(", "))));
        }
        if let Some(p) = self.patterns.iter().find(|p| !PATTERNS.contains(&p.as_str())) {
            return Err(Error::Config(format!(
                "randomize.patterns: unknown pattern {p:?} (known: {})",
                PATTERNS.join(", ")
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_bad_ranges_name_their_key() {
        RandomizeConfig::default().validate().unwrap();
        let mut c = RandomizeConfig { camera_tilt_deg: [30.0, 20.0], ..Default::default() };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("randomize.camera_tilt_deg") && e.contains("above"), "{e}");
        c = RandomizeConfig { push_distance: [-0.01, 0.05], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("randomize.push_distance"));
        c = RandomizeConfig { view_width: [0.09, 0.15], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("would not see the whole cloth"));
        c = RandomizeConfig { cloth_width: [0.07, 0.15], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("randomize.cloth_width"));
        c = RandomizeConfig {
            cloth_width: [0.12, 0.12],
            cloth_height: [0.07, 0.07],
            view_width: [0.15, 0.16],
            ..Default::default()
        };
        c.validate().unwrap();
        c = RandomizeConfig {
            cloth_width: [0.12, 0.125],
            cloth_height: [0.07, 0.07],
            view_width: [0.14, 0.16],
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("would not see the whole cloth"));
        c = RandomizeConfig { patterns: vec!["zigzag".into()], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("unknown pattern \"zigzag\""));
    }
}
