//! `--preset random` end to end: randomised scenes on both steppers, their depth, mask and uv
//! outputs against the labels and cameras, and shards of them.

mod common;

use cloth_gpu::config::Config;
use cloth_gpu::config::Preset;
use cloth_gpu::dataset::outputs::{decode, DEPTH_UNIT_M};
use cloth_gpu::dataset::{self, DatasetDir, GenerateSpec, Output, Shard};
use cloth_gpu::episode::Stepper;
use cloth_gpu::render::Shading;
use common::*;
use std::path::Path;

const ALL: [Output; 4] = [Output::Rgb, Output::Depth, Output::Mask, Output::Uv];

fn spec(instances: u64, stepper: Stepper, shard: Option<Shard>) -> GenerateSpec {
    let mut config = Config { preset: Preset::Random, ..Config::default() };
    config.render.size = 96;
    config.render.shading = Shading::Smooth;
    GenerateSpec { config, seed: 4, instances, shard, batch: None, force: false, stepper, outputs: ALL.to_vec() }
}

/// Every file of a dataset but the manifest's `made_on`, by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for kind in ALL {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(kind.dir())).unwrap().map(|e| e.unwrap().path()).collect();
        names.sort();
        out.extend(names.into_iter().map(|p| {
            (format!("{}/{}", kind.dir(), p.file_name().unwrap().to_string_lossy()), std::fs::read(&p).unwrap())
        }));
    }
    out.push(("labels.csv".into(), std::fs::read(dir.join("labels.csv")).unwrap()));
    out
}

/// A random dataset is the same bytes from either stepper, and a shard's files are the whole
/// run's: the scene of a sample depends on its (seed, id) only.
#[test]
fn random_scenes_write_the_same_files_on_both_steppers_and_in_shards() {
    let ctx = ctx();
    let (gpu, cpu, half) = (tmp("random-gpu"), tmp("random-cpu"), tmp("random-shard"));
    dataset::generate(&ctx, &spec(6, Stepper::Gpu, None), &gpu, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(6, Stepper::Cpu, None), &cpu, &mut |_| {}).unwrap();
    let a = files(&gpu);
    assert_eq!(a.len(), 6 * 4 + 1);
    assert!(a == files(&cpu), "the CPU-stepped random dataset differs");
    dataset::generate(&ctx, &spec(6, Stepper::Cpu, Some(Shard { k: 1, n: 2 })), &half, &mut |_| {}).unwrap();
    for (name, bytes) in files(&half).into_iter().filter(|(n, _)| n.ends_with(".png")) {
        assert_eq!(Some(&bytes), a.iter().find(|(n, _)| *n == name).map(|(_, b)| b), "{name}");
    }
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(gpu.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["cameras"].as_array().map(|c| c.len()), Some(6), "a camera per sample");
    for d in [gpu, cpu, half] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Under every camera, each grab label lies on the cloth in its mask and on the pressed material
/// wherever the uv image shows that material, and the depth image holds the distance of the table
/// along each camera's axis.
#[test]
fn labels_masks_uv_and_depth_agree_under_every_camera() {
    let ctx = ctx();
    let dir = tmp("random-outputs");
    dataset::generate(&ctx, &spec(16, Stepper::Cpu, None), &dir, &mut |_| {}).unwrap();
    let data = DatasetDir::open(&dir).unwrap();
    let labels = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let header: Vec<&str> = labels.lines().next().unwrap().split(',').collect();
    let col = |row: &str, name: &str| -> f32 {
        row.split(',').nth(header.iter().position(|h| *h == name).unwrap()).unwrap().parse().unwrap()
    };
    let size = data.size as usize;
    let (mut tilted, mut visible) = (0, 0);
    for (s, row) in data.samples.iter().zip(labels.lines().skip(1)) {
        tilted += (s.camera.tilt_deg > 5.0) as usize;
        let file = |k: Output| dir.join(k.file(s.id));
        let (mask, ..) = decode(&file(Output::Mask)).unwrap();
        let at = |u: f32, v: f32| (v.floor() as usize).min(size - 1) * size + (u.floor() as usize).min(size - 1);
        let [gu, gv] = s.grab_px;
        // The grab point is on the cloth: at its pixel or a neighbour (the mask's edge falls on
        // pixel centres).
        let near = (-1..=1)
            .flat_map(|dy| (-1..=1).map(move |dx| (dx as f32, dy as f32)))
            .any(|(dx, dy)| mask[at(gu + dx, gv + dy)] == 255);
        assert!(near, "sample {}: grab ({gu}, {gv}) is off the cloth", s.id);
        // Where the pressed material is in view (a pixel whose uv is its flat-cloth place), the
        // grab label is on it; a flap folded over it can hide it.
        let (uv, ..) = decode(&file(Output::Uv)).unwrap();
        let start = [col(row, "push_start_u"), col(row, "push_start_v")];
        let nearest = (0..size * size)
            .filter(|&k| {
                mask[k] == 255
                    && (uv[3 * k] as f32 / 65535.0 - start[0]).abs() < 0.012
                    && (uv[3 * k + 1] as f32 / 65535.0 - start[1]).abs() < 0.012
            })
            .map(|k| (((k % size) as f32 + 0.5 - gu).powi(2) + ((k / size) as f32 + 0.5 - gv).powi(2)).sqrt())
            .reduce(f32::min);
        if let Some(d) = nearest {
            visible += 1;
            assert!(d < 2.5, "sample {}: the pressed material is in view {d:.1} px from the grab label", s.id);
        }
        // Depth at a table pixel far from the cloth: the image corner's ray meets the table there.
        let (depth, ..) = decode(&file(Output::Depth)).unwrap();
        let corner = [0.5, 0.5];
        if mask[at(corner[0], corner[1])] == 0 {
            let p = s.camera.unproject_to_plane(corner, data.size, 0.0);
            let expect = -(s.camera.view() * p.extend(1.0)).z as f64;
            let got = depth[at(corner[0], corner[1])] as f64 * DEPTH_UNIT_M;
            assert!((got - expect).abs() < 1e-3, "sample {}: depth {got} m, the camera says {expect} m", s.id);
        }
    }
    assert!(tilted >= 8, "only {tilted} of 16 cameras tilted past 5°");
    let sizes: std::collections::BTreeSet<String> =
        labels.lines().skip(1).map(|r| format!("{}x{}", col(r, "cloth_width_m"), col(r, "cloth_height_m"))).collect();
    assert_eq!(sizes.len(), 16, "every cloth has its own size: {sizes:?}");
    assert!(visible >= 8, "the pressed material is in view in only {visible} of 16 images");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Small images fit many cloths into one atlas, each with its own 256² shadow tile: at 16 px
/// with shadows the shadow atlas would pass the texture limit, so fewer cloths share an atlas
/// and the set is made (it panicked in wgpu before), with the cloth in view.
#[test]
fn small_random_images_with_shadows_are_made() {
    let ctx = ctx();
    let mut s = spec(3, Stepper::Cpu, None);
    s.config.render.size = 16;
    assert!(s.config.render.shadows);
    let dir = tmp("random-16px");
    dataset::generate(&ctx, &s, &dir, &mut |_| {}).unwrap();
    let data = DatasetDir::open(&dir).unwrap();
    assert_eq!((data.samples.len(), data.size), (3, 16));
    for sample in &data.samples {
        let (mask, side, _) = decode(&dir.join(Output::Mask.file(sample.id))).unwrap();
        assert_eq!(side, 16);
        assert!(mask.iter().filter(|&&m| m > 0).count() > 16, "sample {}: the cloth is in view", sample.id);
    }
    std::fs::remove_dir_all(dir).unwrap();
}
