//! Each sample's scene: its push, material and look (camera included), drawn from (seed, id).
//!
//! `--preset paper` (the default) is the reference's scene: the bottom-left corner pushed towards
//! the centre, one material, one look; its pushes are drawn exactly as before presets existed, so
//! its samples keep their bits. `--preset random` draws every part from the `[randomize]` ranges
//! ([`crate::config::randomize::RandomizeConfig`]), from a stream of its own per (seed, id).

pub mod crumple;

pub use crumple::{crumple, Crumpled};

use crate::cloth::Material;
use crate::config::randomize::RandomizeConfig;
use crate::config::Config;
use crate::config::Preset;
use crate::infra::rng::SplitMix64;
use crate::render::{Camera, Look, Pattern};
use crate::sim::layout::InstanceParams;
use crate::sim::scenario::{Push, PushOrigin, PushPath};
use crate::sim::SimConfig;

/// One sample's scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The first push, on the flat cloth.
    pub push: Push,
    /// The pushes after it, in order (`pushes` − 1 of them), drawn for the flat cloth; each is
    /// executed where its material lies by then ([`Push::placed_on`], [`crumple`]).
    pub later: Vec<Push>,
    pub material: Material,
    pub look: Look,
}

impl Scene {
    /// Draws sample `id` of the dataset seeded by `seed`; independent of every other sample.
    pub fn draw(cfg: &Config, seed: u64, id: u64) -> Self {
        let sim = &cfg.sim;
        let mut scene = match cfg.preset {
            Preset::Paper => Self {
                push: Push::draw(&sim.scenario, &sim.material, seed, id),
                later: Vec::new(),
                material: sim.material.clone(),
                look: Look::from_settings(&cfg.render),
            },
            Preset::Random => {
                // A stream apart from the paper's push stream; the order of the draws below is part
                // of the dataset's revision.
                let mut rng = SplitMix64::for_instance(seed ^ 0x5CE7_E5EE_D000_0001, id);
                let material = draw_material(&cfg.randomize, &sim.material, &mut rng);
                let push = draw_push(&cfg.randomize, sim, &material, &mut rng, (seed, id));
                let look = draw_look(&cfg.randomize, &mut rng);
                Self { push, later: Vec::new(), material, look }
            }
        };
        // Later pushes: a stream per push, apart from the first push's, so that adding a push
        // leaves the earlier ones (and the one-push datasets) as they were.
        for j in 1..cfg.pushes as u64 {
            let mut rng = SplitMix64::for_instance(seed ^ LATER_PUSHES ^ j, id);
            scene.later.push(draw_push(&cfg.randomize, sim, &scene.material, &mut rng, (seed, id)));
        }
        if cfg.preset == Preset::Random {
            // A push from an edge or the interior slides the cloth along: aim half-way along
            // every slide.
            let mut target = scene.look.camera.target;
            for p in scene.pushes().filter(|p| p.origin.corner_particle().is_none()) {
                target[0] += 0.5 * (p.end[0] - p.start[0]);
                target[1] += 0.5 * (p.end[1] - p.start[1]);
            }
            scene.look.camera.target = target;
        }
        scene
    }

    /// Every push in order, as drawn for the flat cloth.
    pub fn pushes(&self) -> impl Iterator<Item = &Push> {
        std::iter::once(&self.push).chain(&self.later)
    }

    /// The GPU's per-instance record of this scene.
    pub fn params(&self, sim: &SimConfig) -> InstanceParams {
        self.push.instance_params_with(sim, &self.material)
    }
}

/// The longest corner push, as a share of the cloth's shorter side.
const CORNER_REACH: f32 = 0.7;

/// Mixed into the seed of the streams the pushes after the first are drawn from.
const LATER_PUSHES: u64 = 0x1A7E_0F05_4E50_0000;

fn uniform(rng: &mut SplitMix64, [lo, hi]: [f32; 2]) -> f32 {
    rng.uniform(lo as f64, hi as f64) as f32
}

fn log_uniform(rng: &mut SplitMix64, [lo, hi]: [f32; 2]) -> f32 {
    rng.uniform((lo as f64).ln(), (hi as f64).ln()).exp() as f32
}

fn below(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.next_f64() * n as f64) as usize).min(n - 1)
}

fn draw_material(r: &RandomizeConfig, base: &Material, rng: &mut SplitMix64) -> Material {
    let friction = uniform(rng, r.table_friction);
    let size = [uniform(rng, r.cloth_width), uniform(rng, r.cloth_height)];
    Material {
        size,
        areal_density: uniform(rng, r.areal_density),
        bend_compliance: log_uniform(rng, r.bend_compliance),
        stretch_compliance: log_uniform(rng, r.stretch_compliance),
        table_static_friction: friction,
        table_kinetic_friction: friction * base.table_kinetic_friction / base.table_static_friction,
        ..base.clone()
    }
}

/// Corners of the flat cloth of material `m` counter-clockwise from the bottom-left, world xy
/// (m), the direction (degrees) of the edge that leaves each one counter-clockwise, and that
/// edge's length (m).
fn corner(m: &Material, k: usize) -> ([f32; 2], f32, f32) {
    let [w, h] = [0.5 * m.size[0], 0.5 * m.size[1]];
    ([[-w, -h], [w, -h], [w, h], [-w, h]][k], 90.0 * k as f32, m.size[k % 2])
}

/// How far a ray from `p` along `angle_deg` runs inside the flat cloth's rectangle, m.
fn run_inside(m: &Material, p: [f32; 2], angle_deg: f32) -> f32 {
    let [w, h] = [0.5 * m.size[0], 0.5 * m.size[1]];
    let (s, c) = angle_deg.to_radians().sin_cos();
    let exit = |x: f32, d: f32, h: f32| {
        if d > 1e-6 {
            (h - x) / d
        } else if d < -1e-6 {
            (-h - x) / d
        } else {
            f32::INFINITY
        }
    };
    exit(p[0], c, w).min(exit(p[1], s, h)).max(0.0)
}

fn draw_push(r: &RandomizeConfig, sim: &SimConfig, material: &Material, rng: &mut SplitMix64, key: (u64, u64)) -> Push {
    let w = r.push_weights;
    let pick = rng.next_f64() * w.iter().map(|&x| x as f64).sum::<f64>();
    // A corner push runs at most the paper's 7 cm of 10 cm of the cloth's shorter side: farther,
    // a small cloth is folded over whole.
    let distance = uniform(rng, r.push_distance).min(CORNER_REACH * material.size[0].min(material.size[1]));
    let slide = uniform(rng, r.slide_distance);
    let press_radius = sim.scenario.press_radius;
    // The effector ends at least this far inside the flat cloth (edge and interior pushes).
    const INSIDE: f32 = 0.005;
    let from = |origin, anchor, offset, angle, distance| {
        let path = PushPath { press_offset: offset, angle_deg: angle, distance };
        Push::from_origin(&sim.scenario, material, key, origin, anchor, path)
    };
    if pick < w[0] as f64 {
        let k = below(rng, 4);
        let (xy, base, _) = corner(material, k);
        // The press point lies in the quarter disc of the corner that is on the cloth.
        let rad = press_radius * rng.next_f64().sqrt() as f32;
        let phi = (base + uniform(rng, [0.0, 90.0])).to_radians();
        let angle = base + uniform(rng, r.corner_angle_deg);
        from(PushOrigin::Corner(k as u8), xy, [rad * phi.cos(), rad * phi.sin()], angle, distance)
    } else if pick < (w[0] + w[1]) as f64 {
        let k = below(rng, 4);
        let (xy, base, length) = corner(material, k);
        let (s, c) = base.to_radians().sin_cos();
        let along = uniform(rng, r.edge_position) * length;
        // Pressed just inside the edge, so the effector holds material under it.
        let inset = uniform(rng, [0.5 * press_radius, press_radius]);
        let p = [xy[0] + c * along - s * inset, xy[1] + s * along + c * inset];
        let angle = base + 90.0 + uniform(rng, r.edge_angle_deg);
        from(
            PushOrigin::Edge(k as u8),
            p,
            [0.0, 0.0],
            angle,
            slide.min(run_inside(material, p, angle) - INSIDE).max(0.005),
        )
    } else {
        let [w, h] = material.size;
        // In the order of operations the paper's square always had, so its later pushes keep
        // their bits.
        let p = [uniform(rng, r.interior_position) * w - 0.5 * w, uniform(rng, r.interior_position) * h - 0.5 * h];
        let angle = uniform(rng, [0.0, 360.0]);
        from(PushOrigin::Interior, p, [0.0, 0.0], angle, slide.min(run_inside(material, p, angle) - INSIDE).max(0.005))
    }
}

/// HSV (hue in degrees, saturation and value 0..1) to RGB.
fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let c = v * s;
    let hp = (h.rem_euclid(360.0)) / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

fn draw_look(r: &RandomizeConfig, rng: &mut SplitMix64) -> Look {
    let value = uniform(rng, r.cloth_value);
    let cloth_colour = hsv(uniform(rng, r.cloth_hue_deg), uniform(rng, r.cloth_saturation), value);
    let pattern = Pattern::from_name(&r.patterns[below(rng, r.patterns.len())]).expect("validated pattern names");
    // The pattern contrasts with the ground: darker on a light cloth, lighter on a dark one.
    let pattern_value = if value > 0.6 { value * 0.45 } else { (value + 0.4).min(1.0) };
    let pattern_colour = hsv(uniform(rng, [0.0, 360.0]), uniform(rng, r.cloth_saturation), pattern_value);
    let pattern_period = uniform(rng, r.pattern_period);
    let pattern_angle_deg = uniform(rng, [0.0, 180.0]);
    let table_colour = hsv(uniform(rng, [0.0, 360.0]), uniform(rng, r.table_saturation), uniform(rng, r.table_value));
    let table_texture = uniform(rng, r.table_texture);
    let (az, el) = (uniform(rng, [0.0, 360.0]).to_radians(), uniform(rng, r.light_elevation_deg).to_radians());
    let light_direction = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let light_intensity = uniform(rng, r.light_intensity);
    let ambient = uniform(rng, r.ambient);
    let sensor_noise = uniform(rng, r.sensor_noise);
    let noise_seed = rng.next_u64();
    let camera = Camera {
        height: uniform(rng, r.camera_height),
        tilt_deg: uniform(rng, r.camera_tilt_deg),
        yaw_deg: uniform(rng, r.camera_yaw_deg),
        view_width: uniform(rng, r.view_width),
        target: [0.0, 0.0],
    };
    Look {
        cloth_colour,
        pattern,
        pattern_colour,
        pattern_period,
        pattern_angle_deg,
        table_colour,
        table_texture,
        light_direction,
        light_intensity,
        ambient,
        sensor_noise,
        noise_seed,
        camera,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random() -> Config {
        Config { preset: Preset::Random, ..Config::default() }
    }

    /// The paper preset is the reference's draw; the random one is reproducible per (seed, id),
    /// reaches every origin, and keeps its ranges.
    #[test]
    fn scenes_are_reproducible_and_cover_their_ranges() {
        let paper = Config::default();
        let s = Scene::draw(&paper, 3, 17);
        assert_eq!(s.push, Push::draw(&paper.sim.scenario, &paper.sim.material, 3, 17));
        assert_eq!(s.params(&paper.sim), s.push.instance_params(&paper.sim));
        let cfg = random();
        let r = &cfg.randomize;
        let scenes: Vec<Scene> = (0..2000).map(|i| Scene::draw(&cfg, 5, i)).collect();
        assert_eq!(Scene::draw(&cfg, 5, 1234), scenes[1234]);
        let mut origins = std::collections::BTreeSet::new();
        let mut sizes = Vec::new();
        for s in &scenes {
            origins.insert(s.push.origin.name());
            let [w, h] = [0.5 * s.material.size[0], 0.5 * s.material.size[1]];
            assert!(
                (r.cloth_width[0]..=r.cloth_width[1]).contains(&s.material.size[0])
                    && (r.cloth_height[0]..=r.cloth_height[1]).contains(&s.material.size[1])
            );
            s.material.validate().unwrap();
            sizes.push(s.material.size[0] / s.material.size[1]);
            let c = &s.look.camera;
            assert!((r.camera_tilt_deg[0]..=r.camera_tilt_deg[1]).contains(&c.tilt_deg));
            assert!((r.view_width[0]..=r.view_width[1]).contains(&c.view_width));
            assert!((r.areal_density[0]..=r.areal_density[1]).contains(&s.material.areal_density));
            assert!(s.look.cloth_colour.iter().all(|v| (0.0..=1.0).contains(v)));
            // The press point is on the cloth; edge and interior pushes end over it.
            let [x, y, _] = s.push.start;
            assert!(x.abs() <= w + 1e-6 && y.abs() <= h + 1e-6, "{:?}", s.push);
            if s.push.origin.corner_particle().is_none() {
                assert!(s.push.end[0].abs() < w && s.push.end[1].abs() < h, "{:?}", s.push);
            }
        }
        // Wide and tall rectangles both occur.
        assert!(sizes.iter().any(|&a| a > 1.3) && sizes.iter().any(|&a| a < 1.0 / 1.3), "aspects {:?}", &sizes[..8]);
        assert_eq!(origins.len(), 9, "{origins:?}");
        let patterns: std::collections::BTreeSet<_> = scenes.iter().map(|s| s.look.pattern.name()).collect();
        assert_eq!(patterns.len(), crate::render::look::PATTERNS.len());
    }

    /// Later pushes come after the first without changing it (nor the material or look, bar the
    /// random camera's aim along slides), each drawn for the flat cloth from the random ranges.
    #[test]
    fn later_pushes_leave_the_first_alone() {
        for base in [Config::default(), random()] {
            let three = Config { pushes: 3, ..base.clone() };
            for id in 0..200 {
                let (a, b) = (Scene::draw(&base, 8, id), Scene::draw(&three, 8, id));
                assert!(a.later.is_empty() && b.later.len() == 2);
                assert_eq!((&a.push, &a.material), (&b.push, &b.material));
                assert_eq!(a.look.cloth_colour, b.look.cloth_colour);
                let slid = b.later.iter().any(|p| p.origin.corner_particle().is_none());
                assert_eq!(
                    a.look.camera.target != b.look.camera.target,
                    slid && base.preset == Preset::Random,
                    "id {id}"
                );
                assert_ne!(b.later[0], b.later[1]);
                assert_eq!(b.pushes().count(), 3);
            }
        }
    }

    #[test]
    fn hsv_corners() {
        assert_eq!(hsv(0.0, 1.0, 1.0), [1.0, 0.0, 0.0]);
        assert_eq!(hsv(120.0, 1.0, 1.0), [0.0, 1.0, 0.0]);
        assert_eq!(hsv(200.0, 0.0, 0.5), [0.5, 0.5, 0.5]);
    }
}
