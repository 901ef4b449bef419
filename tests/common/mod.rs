//! Helpers shared by the GPU integration tests (each test runs in its own process under nextest).
#![allow(dead_code)]

use cloth_gpu::cloth::{GRID_N, PARTICLES};
use cloth_gpu::infra::gpu_context::{AdapterChoice, GpuContext};
use cloth_gpu::sim::layout::InstanceParams;
use cloth_gpu::sim::SimConfig;
use std::path::{Path, PathBuf};

/// A policy shipped in `assets/models/`.
pub fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models").join(name)
}

/// A folder under the temp dir for this process only, removed first if an earlier run left it.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cloth-gpu-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub fn ctx() -> GpuContext {
    GpuContext::new(AdapterChoice::Auto).expect("a wgpu adapter (lavapipe: apt-get install mesa-vulkan-drivers)")
}

/// Params of instance `i` of seed `seed` with the effector parked far off the cloth.
pub fn idle_params(cfg: &SimConfig, seed: u64, i: u64) -> InstanceParams {
    let (_, mut p) = cfg.reference_batch(seed, i..i + 1);
    p[0].start_x = 1.0;
    p[0].end_x = 1.0;
    p[0].grip_x = 1.0;
    p[0]
}

/// Like `idle_params`, with the effector's phases over within 3 ms, so settling is judged from the
/// start.
pub fn settling_params(cfg: &SimConfig, seed: u64, i: u64) -> InstanceParams {
    let mut p = idle_params(cfg, seed, i);
    (p.t_descend, p.t_push, p.t_dwell, p.t_lift) = (0.001, 0.001, 0.0, 0.001);
    p
}

pub fn max_abs_diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    a.iter().zip(b).flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs())).fold(0.0, f32::max)
}

pub fn xyz(p: [f32; 4]) -> glam::Vec3 {
    glam::Vec3::new(p[0], p[1], p[2])
}

pub fn corner(positions: &[[f32; 4]]) -> glam::Vec3 {
    xyz(positions[0])
}

/// The particle diagonally opposite the pushed corner.
pub fn far_corner(positions: &[[f32; 4]]) -> glam::Vec3 {
    xyz(positions[(PARTICLES - 1) as usize])
}

pub const N: u32 = GRID_N;

/// `n` 256² samples: grey table, a bright 24 px square centred on the grab point.
pub fn synthetic_dataset(dir: &Path, n: usize, seed: u64) {
    std::fs::create_dir_all(dir.join("images")).unwrap();
    let size = 256u32;
    let mut rng = cloth_gpu::infra::rng::SplitMix64::new(seed);
    let mut csv = cloth_gpu::dataset::COLUMNS.join(",") + "\n";
    for id in 0..n {
        let (gu, gv) = (40.0 + 170.0 * rng.next_f64() as f32, 40.0 + 170.0 * rng.next_f64() as f32);
        let (du, dv) = (60.0 + 20.0 * rng.next_f64() as f32, 190.0 + 20.0 * rng.next_f64() as f32);
        let mut rgb = vec![90u8; (size * size * 3) as usize];
        for y in 0..size {
            for x in 0..size {
                if (x as f32 - gu).abs() < 12.0 && (y as f32 - gv).abs() < 12.0 {
                    let at = ((y * size + x) * 3) as usize;
                    rgb[at..at + 3].copy_from_slice(&[250, 240, 230]);
                }
            }
        }
        std::fs::write(
            dir.join(format!("images/{id:06}.png")),
            cloth_gpu::dataset::encode_png(&rgb, size, size).unwrap(),
        )
        .unwrap();
        let fields: Vec<String> = cloth_gpu::dataset::COLUMNS
            .iter()
            .map(|c| match *c {
                "id" | "index" => id.to_string(),
                "image" => format!("images/{id:06}.png"),
                "seed" | "settled" | "healthy" => "1".into(),
                "grab_u" => format!("{gu:.3}"),
                "grab_v" => format!("{gv:.3}"),
                "drop_u" => format!("{du:.3}"),
                "drop_v" => format!("{dv:.3}"),
                "push_origin" => "corner-bl".into(),
                "pattern" => "plain".into(),
                "camera_height_m" => "0.5".into(),
                "camera_view_width_m" => "0.133333".into(),
                "health_flags" => "\"\"".into(),
                _ => "0".into(),
            })
            .collect();
        csv.push_str(&(fields.join(",") + "\n"));
    }
    std::fs::write(dir.join("labels.csv"), csv).unwrap();
    // The least a manifest holds (datasets of every revision have these keys).
    let manifest =
        serde_json::json!({"config": cloth_gpu::config::Config::default(), "image": {"width": size, "height": size}});
    std::fs::write(dir.join("manifest.json"), serde_json::to_string(&manifest).unwrap()).unwrap();
}

/// `collect`'s options on the CPU stepper.
pub fn collect_opts(
    steps: usize,
    count: Option<usize>,
    label: cloth_gpu::eval::collect::Label,
    force: bool,
) -> cloth_gpu::eval::collect::CollectOptions {
    cloth_gpu::eval::collect::CollectOptions {
        steps,
        count,
        label,
        stepper: cloth_gpu::episode::Stepper::Cpu,
        force,
        seeing: false,
    }
}
