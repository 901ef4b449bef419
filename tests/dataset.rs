//! Rendering, labels and the dataset on disk (lavapipe).

mod common;
use cloth_gpu::cloth::{self, PARTICLES};
use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, GenerateSpec, Output, Shard};
use cloth_gpu::episode::Stepper;
use cloth_gpu::render::{ClothRenderer, RenderSettings};
use cloth_gpu::sim::{gpu::Simulator, initial_positions};
use common::*;
use std::path::Path;
use wgpu::util::DeviceExt;

fn small_config() -> Config {
    let mut c = Config::default();
    c.render.size = 64;
    c.render.supersample = 2;
    c
}

fn positions_buffer(ctx: &cloth_gpu::infra::gpu_context::GpuContext, x: &[[f32; 4]]) -> wgpu::Buffer {
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("test positions"),
        contents: bytemuck::cast_slice(x),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

fn is_table(rgb: &[u8], size: u32, u: f32, v: f32, table: [f32; 3]) -> bool {
    let at = ((v as u32 * size + u as u32) * 3) as usize;
    (0..3).all(|c| (rgb[at + c] as f32 - table[c] * 255.0).abs() < 3.0)
}

/// The dataset's files by name; the manifest without `made_on` (the adapter and machine that made
/// it), which differs between a merged and a whole run.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![("labels.csv".to_string(), std::fs::read(dir.join("labels.csv")).unwrap())];
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    assert!(manifest.as_object_mut().unwrap().remove("made_on").is_some(), "the manifest says where it was made");
    out.push(("manifest.json".to_string(), manifest.to_string().into_bytes()));
    let mut images: Vec<_> = std::fs::read_dir(dir.join("images")).unwrap().map(|e| e.unwrap().path()).collect();
    images.sort();
    for p in images {
        out.push((p.file_name().unwrap().to_string_lossy().to_string(), std::fs::read(&p).unwrap()));
    }
    out
}

#[test]
fn a_marker_at_a_known_world_point_is_found_at_its_projected_pixel() {
    let ctx = ctx();
    let settings = RenderSettings { size: 128, supersample: 4, ..RenderSettings::default() };
    let renderer = ClothRenderer::new(&ctx, &settings, false).unwrap();
    // Every particle of a "cloth" squeezed into a 1.6 mm square around the marker.
    let targets = [glam::Vec3::new(0.021, -0.033, 0.0005), glam::Vec3::new(-0.045, 0.04, 0.004)];
    let mut x = Vec::new();
    for t in targets {
        for p in 0..PARTICLES {
            let (i, j) = ((p % cloth::GRID_N) as f32 / 25.0 - 0.5, (p / cloth::GRID_N) as f32 / 25.0 - 0.5);
            x.push([t.x + 0.0016 * i, t.y + 0.0016 * j, t.z, 1.0]);
        }
    }
    let images = renderer.render(&ctx, &positions_buffer(&ctx, &x), 0..2).unwrap();
    for (img, t) in images.iter().zip(targets) {
        let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
        for v in 0..128u32 {
            for u in 0..128u32 {
                let at = ((v * 128 + u) * 3) as usize;
                let diff: f32 = (0..3).map(|c| (img[at + c] as f32 - settings.table_colour[c] * 255.0).abs()).sum();
                let w = if diff > 40.0 { 1.0 } else { 0.0 };
                su += w * (u as f32 + 0.5);
                sv += w * (v as f32 + 0.5);
                n += w;
            }
        }
        let found = [su / n, sv / n];
        let expect = settings.camera.project(t, 128);
        let err = ((found[0] - expect[0]).powi(2) + (found[1] - expect[1]).powi(2)).sqrt();
        assert!(n > 1.0, "marker not drawn");
        assert!(err < 1.0, "marker at {found:?}, projected {expect:?} ({err} px)");
    }
}

/// A cloth raised 1 cm over a composited table under a key light 45° up along +x casts its
/// shadow on the table: just past its −x edge the table is darker than when the renderer is given
/// no positions to cast it from; past its lit +x edge the table is the same.
#[test]
fn a_raised_cloth_shadows_the_table_away_from_the_light() {
    use cloth_gpu::render::{Item, Look, Shading};
    let ctx = ctx();
    let settings = RenderSettings {
        size: 64,
        supersample: 2,
        shading: Shading::Smooth,
        shadows: true,
        ..RenderSettings::default()
    };
    let renderer = ClothRenderer::new(&ctx, &settings, false).unwrap();
    // A textured table is laid under the cloth on the CPU, where the shadow falls.
    let look = Look { table_texture: 0.2, light_direction: [1.0, 0.0, 1.0], ..Look::from_settings(&settings) };
    let paper = cloth::Material::default();
    let x: Vec<[f32; 4]> = paper.flat().iter().map(|q| [q[0], q[1], 0.01, 1.0]).collect();
    let buffer = positions_buffer(&ctx, &x);
    let draw = |cloth: Option<&[[f32; 4]]>| {
        renderer
            .render_items(&ctx, &buffer, &[Item { instance: 0, id: 0, look: &look, size: paper.size, cloth }])
            .unwrap()
            .remove(0)
            .rgb
    };
    let (with, without) = (draw(Some(&x)), draw(None));
    let brightness = |img: &[u8], x: f32| {
        let uv = look.camera.project(glam::Vec3::new(x, 0.0, 0.0), 64);
        let at = ((uv[1] as u32 * 64 + uv[0] as u32) * 3) as usize;
        img[at..at + 3].iter().map(|&c| c as f32).sum::<f32>()
    };
    let (x0, x1) = (paper.rest_xy(0, 0)[0], paper.rest_xy(cloth::GRID_N - 1, 0)[0]);
    assert!(
        brightness(&with, x0 - 0.006) < 0.8 * brightness(&without, x0 - 0.006),
        "{} vs {}",
        brightness(&with, x0 - 0.006),
        brightness(&without, x0 - 0.006)
    );
    assert_eq!(brightness(&with, x1 + 0.006), brightness(&without, x1 + 0.006), "the lit side's table");
    assert!(brightness(&without, x0 - 0.006) > 0.0);
}

#[test]
fn cloth_shows_where_it_projects_and_the_pushed_corner_changes() {
    let ctx = ctx();
    let cfg = small_config();
    let renderer = ClothRenderer::new(&ctx, &cfg.render, false).unwrap();
    let (pushes, params) = cfg.sim.reference_batch(3, 0..4);
    let flat: Vec<[f32; 4]> = params.iter().flat_map(initial_positions).collect();
    let flat_images = renderer.render(&ctx, &positions_buffer(&ctx, &flat), 0..4).unwrap();
    let chunk = Simulator::new(&ctx).run_chunk(&ctx, &cfg.sim, &params, None, None, &mut |_| {}).unwrap();
    let pushed_images = renderer.render(&ctx, chunk.positions(), 0..4).unwrap();
    let cam = &cfg.render.camera;
    let size = cfg.render.size;
    let table = cfg.render.table_colour;
    for k in 0..4 {
        let img = &flat_images[k];
        // Inside the flat cloth's projection: cloth; a margin outside it: table.
        for (x, y) in [(0.0, 0.0), (0.045, 0.045), (-0.045, 0.045), (0.045, -0.045)] {
            let uv = cam.project(glam::Vec3::new(x, y, 0.0), size);
            assert!(!is_table(img, size, uv[0], uv[1], table), "no cloth at ({x}, {y})");
        }
        for (x, y) in [(0.058, 0.0), (0.0, -0.058), (-0.058, 0.058)] {
            let uv = cam.project(glam::Vec3::new(x, y, 0.0), size);
            assert!(is_table(img, size, uv[0], uv[1], table), "cloth outside the flat cloth at ({x}, {y})");
        }
        // The bottom-left quarter changes after the push; the top-right quarter barely does.
        let region = |img: &Vec<u8>, u0: u32, v0: u32| -> Vec<u8> {
            (v0..v0 + size / 4)
                .flat_map(|v| {
                    (u0..u0 + size / 4)
                        .flat_map(move |u| ((v * size + u) * 3) as usize..((v * size + u) * 3 + 3) as usize)
                })
                .map(|i| img[i])
                .collect()
        };
        let c0 = cam.project(glam::Vec3::new(-0.05, -0.05, 0.0), size);
        let (u0, v0) = (c0[0] as u32, c0[1] as u32 - size / 4);
        let changed = region(&flat_images[k], u0, v0)
            .iter()
            .zip(region(&pushed_images[k], u0, v0))
            .filter(|(a, b)| (**a as i32 - *b as i32).abs() > 10)
            .count();
        assert!(changed > 30, "instance {k} (push {:.0} mm): corner region unchanged", 1e3 * pushes[k].distance);
        // And the grab pixel lies on cloth.
        let grab = cam.project(glam::Vec3::new(pushes[k].end[0], pushes[k].end[1], 0.0), size);
        assert!(!is_table(&pushed_images[k], size, grab[0], grab[1], table), "instance {k}: grab pixel on the table");
    }
}

/// The grab label follows the pressed material: it lies on cloth in the image, and on the cloth it
/// is as far from the corner as the press point was, whether or not the push sprang back (where
/// the effector's end point is centimetres away).
#[test]
fn the_grab_label_is_where_the_pressed_material_ended_up() {
    let ctx = ctx();
    let dir = tmp("grab");
    let spec = GenerateSpec { stepper: Stepper::Gpu, ..GenerateSpec::new(small_config(), 3, 12) };
    dataset::generate(&ctx, &spec, &dir, &mut |_| {}).unwrap();
    let ds = dataset::DatasetDir::open(&dir).unwrap();
    let (pushes, params) = spec.config.sim.reference_batch(3, 0..12);
    let out = Simulator::new(&ctx).run(&ctx, &spec.config.sim, &params, &mut |_| {}).unwrap();
    let size = ds.size;
    let mut sprang_back = 0;
    for (k, s) in ds.samples.iter().enumerate() {
        let img = ds.load_image(s).unwrap();
        let on_cloth = (-1..=1).any(|dv| {
            (-1..=1).any(|du| {
                !is_table(
                    &img,
                    size,
                    s.grab_px[0] + du as f32,
                    s.grab_px[1] + dv as f32,
                    spec.config.render.table_colour,
                )
            })
        });
        assert!(on_cloth, "sample {k}: grab pixel {:?} on the table", s.grab_px);
        let corner = out.instance_positions(k)[0];
        let from_corner = ((s.grab_m[0] - corner[0]).powi(2) + (s.grab_m[1] - corner[1]).powi(2)).sqrt();
        let press = (pushes[k].press_offset[0].powi(2) + pushes[k].press_offset[1].powi(2)).sqrt();
        assert!(
            from_corner <= 1.3 * press + 5e-4,
            "sample {k}: grab {:.1} mm from the corner, pressed {:.1} mm from it",
            1e3 * from_corner,
            1e3 * press
        );
        let effector_end = ((s.grab_m[0] - pushes[k].end[0]).powi(2) + (s.grab_m[1] - pushes[k].end[1]).powi(2)).sqrt();
        sprang_back += (effector_end > 0.005) as u32;
    }
    assert!(sprang_back > 0, "no sample of this seed sprang back, so the test shows nothing the old label did not");
    // The health columns hold the measurements of the re-simulated cloths.
    let text = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let limits = cloth_gpu::sim::health::HealthLimits::default();
    for (k, line) in text.lines().skip(1).enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let h = cloth_gpu::sim::health::assess(
            &spec.config.sim,
            &spec.config.sim.material,
            &limits,
            &out.states[k],
            out.instance_positions(k),
        );
        assert_eq!(f[col("max_strain")], format!("{:.4}", h.max_strain), "sample {k}");
        assert_eq!(f[col("max_strain_off_grip")], format!("{:.4}", h.max_strain_off_grip), "sample {k}");
        assert!(h.max_strain_off_grip <= h.max_strain, "sample {k}");
        assert_eq!(f[col("rest_strain")], format!("{:.4}", h.rest_strain), "sample {k}");
        assert_eq!(f[col("rest_compression")], format!("{:.4}", h.rest_compression), "sample {k}");
        assert_eq!(f[col("final_speed_m_s")], format!("{:.6}", h.final_speed), "sample {k}");
        // Settled means at rest: no particle moved faster than the settle speed over the last
        // check; a cloth stopped by the cap was still moving at least that fast.
        let settle_speed = spec.config.sim.settle_speed;
        assert_eq!(f[col("settled")] == "1", h.final_speed < settle_speed, "sample {k}: {h:?}");
        assert_eq!(f[col("effector_penetration_m")], format!("{:.6}", h.max_effector_penetration), "sample {k}");
        assert_eq!(f[col("self_intersections")], h.self_intersections.to_string(), "sample {k}");
        assert!(
            h.rest_strain > 0.0 && h.rest_compression > 0.0 && h.final_speed > 0.0 && h.max_effector_penetration > 0.0,
            "sample {k}: the measurements are not all zero"
        );
    }
    assert_eq!(text.lines().count(), 13);
    std::fs::remove_dir_all(dir).ok();
}

fn spec(instances: u64, shard: Option<Shard>) -> GenerateSpec {
    GenerateSpec { shard, batch: Some(4), stepper: Stepper::Gpu, ..GenerateSpec::new(small_config(), 9, instances) }
}

#[test]
fn same_seed_gives_identical_files_and_an_interrupted_run_resumes_to_them() {
    let ctx = ctx();
    let (a, b) = (tmp("a"), tmp("b"));
    dataset::generate(&ctx, &spec(10, None), &a, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(10, None), &b, &mut |_| {}).unwrap();
    let fa = files(&a);
    assert_eq!(fa.len(), 12);
    assert!(fa == files(&b), "two runs with one seed differ");
    let header = String::from_utf8(fa[0].1.clone()).unwrap();
    assert_eq!(header.lines().count(), 11);
    // A run killed mid-way: some images written, their rows partly durable, a torn last line, no
    // final labels.csv or manifest.
    std::fs::remove_file(b.join("manifest.json")).unwrap();
    let rows: Vec<String> =
        std::fs::read_to_string(b.join("labels.csv")).unwrap().lines().skip(1).map(String::from).collect();
    std::fs::remove_file(b.join("labels.csv")).unwrap();
    for id in [3, 7, 8] {
        std::fs::remove_file(b.join(format!("images/{id:06}.png"))).unwrap();
    }
    std::fs::write(b.join("images/000009.png"), b"half a png").unwrap(); // image renamed in but row never written
    let mut partial = rows[..6].join("\n");
    partial.push('\n');
    partial.push_str(&rows[6][..20]);
    std::fs::write(b.join("labels.partial.csv"), partial).unwrap();
    let summary = dataset::generate(&ctx, &spec(10, None), &b, &mut |_| {}).unwrap();
    assert_eq!(summary.resumed, 5, "rows 0-5 minus the deleted image 3");
    assert!(fa == files(&b), "the resumed run differs from the uninterrupted one");
    assert!(!b.join("labels.partial.csv").exists());
    // A rerun with other settings is refused and writes nothing.
    let mut other = spec(10, None);
    other.seed = 10;
    let err = dataset::generate(&ctx, &other, &b, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("--force"), "{err}");
    assert!(fa == files(&b));
    // So is a rerun into a dataset that another revision of the simulator began.
    let run = std::fs::read_to_string(b.join("run.json")).unwrap();
    let here = format!("\"data_revision\": {}", dataset::DATA_REVISION);
    assert!(run.contains(&here), "{run}");
    std::fs::write(
        b.join("run.json"),
        run.replace(&here, &format!("\"data_revision\": {}", dataset::DATA_REVISION - 1)),
    )
    .unwrap();
    let err = dataset::generate(&ctx, &spec(10, None), &b, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("revision"), "{err}");
    std::fs::remove_dir_all(a).unwrap();
    std::fs::remove_dir_all(b).unwrap();
}

/// Stepping with the Rust reference on every core writes the same bytes as the WGSL kernels.
#[test]
fn the_cpu_stepper_writes_the_same_dataset() {
    let ctx = ctx();
    let (gpu, cpu) = (tmp("gpu-stepped"), tmp("cpu-stepped"));
    let s = dataset::generate(&ctx, &spec(6, None), &gpu, &mut |_| {}).unwrap();
    assert_eq!(s.stepper, Stepper::Gpu);
    let s =
        dataset::generate(&ctx, &GenerateSpec { stepper: Stepper::Cpu, ..spec(6, None) }, &cpu, &mut |_| {}).unwrap();
    assert_eq!(s.stepper, Stepper::Cpu);
    assert!(files(&gpu) == files(&cpu), "the CPU-stepped dataset differs");
    std::fs::remove_dir_all(gpu).unwrap();
    std::fs::remove_dir_all(cpu).unwrap();
}

#[test]
fn the_union_of_shards_equals_the_whole_run() {
    let ctx = ctx();
    let (whole, s0, s1, merged) = (tmp("whole"), tmp("s0"), tmp("s1"), tmp("merged"));
    dataset::generate(&ctx, &spec(7, None), &whole, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(7, Some(Shard { k: 0, n: 2 })), &s0, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(7, Some(Shard { k: 1, n: 2 })), &s1, &mut |_| {}).unwrap();
    assert_eq!(std::fs::read_dir(s0.join("images")).unwrap().count(), 4);
    // Each shard's images are byte-identical to the whole run's.
    for (name, bytes) in files(&s0).into_iter().skip(2) {
        assert_eq!(bytes, std::fs::read(whole.join("images").join(&name)).unwrap(), "{name}");
    }
    assert!(
        dataset::merge(std::slice::from_ref(&s0), &merged, &Default::default()).is_err(),
        "one shard of two is not a dataset"
    );
    dataset::merge(&[s1.clone(), s0.clone()], &merged, &Default::default()).unwrap();
    assert!(files(&whole) == files(&merged), "merged shards differ from the whole run");
    // The merged manifest keeps where each shard was made, not where it was merged.
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(merged.join("manifest.json")).unwrap()).unwrap();
    let made: Vec<&str> =
        m["made_on"].as_array().unwrap().iter().map(|s| s["made_on"]["adapter"].as_str().unwrap()).collect();
    assert_eq!(made, [ctx.describe(), ctx.describe()]);
    // A shard whose labels have other columns (another version's) is refused, not misread.
    let labels = std::fs::read_to_string(s1.join("labels.csv")).unwrap();
    let old = labels.replacen(",max_strain_off_grip", "", 1);
    std::fs::write(s1.join("labels.csv"), old).unwrap();
    let refused = tmp("refused");
    let err = dataset::merge(&[s0.clone(), s1.clone()], &refused, &Default::default()).unwrap_err().to_string();
    assert!(err.contains("columns") && err.contains("labels.csv"), "{err}");
    assert!(!refused.join("labels.csv").exists(), "nothing written");
    std::fs::remove_dir_all(&refused).ok();
    // So is a shard that another revision of the simulator made (its run.json says which).
    std::fs::write(s1.join("labels.csv"), labels).unwrap();
    let run = std::fs::read_to_string(s0.join("run.json")).unwrap();
    let here = format!("\"data_revision\": {}", dataset::DATA_REVISION);
    assert!(run.contains(&here), "{run}");
    std::fs::write(s0.join("run.json"), run.replace(&here, "\"data_revision\": 0")).unwrap();
    let err = dataset::merge(&[s0.clone(), s1.clone()], &refused, &Default::default()).unwrap_err().to_string();
    assert!(err.contains("revision") && err.contains("regenerate"), "{err}");
    assert!(!refused.join("labels.csv").exists(), "nothing written");
    std::fs::remove_dir_all(&refused).ok();
    for d in [whole, s0, s1, merged] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// `merge --format webdataset`: tars of the merged samples in id order, each member the bytes the
/// folder merge holds, the label row as JSON, hashes in the manifest, the same tar bytes from the
/// shards as from one whole run.
#[test]
fn webdataset_shards_hold_the_folder_datasets_bytes() {
    use cloth_gpu::dataset::webdataset::{DatasetFormat, WebDatasetDoc};
    let ctx = ctx();
    let outputs = vec![Output::Rgb, Output::Depth];
    let spec = |shard| GenerateSpec { outputs: outputs.clone(), ..spec(7, shard) };
    let (whole, s0, s1) = (tmp("wd-whole"), tmp("wd-s0"), tmp("wd-s1"));
    dataset::generate(&ctx, &spec(None), &whole, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(Some(Shard { k: 0, n: 2 })), &s0, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(Some(Shard { k: 1, n: 2 })), &s1, &mut |_| {}).unwrap();
    let (folder, tars, packed) = (tmp("wd-folder"), tmp("wd-tars"), tmp("wd-packed"));
    let wds = dataset::MergeOptions { format: DatasetFormat::Webdataset, shard_samples: 3 };
    dataset::merge(&[s0.clone(), s1.clone()], &folder, &Default::default()).unwrap();
    dataset::merge(&[s1.clone(), s0.clone()], &tars, &wds).unwrap();
    dataset::merge(std::slice::from_ref(&whole), &packed, &wds).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tars.join("manifest.json")).unwrap()).unwrap();
    let doc: WebDatasetDoc = serde_json::from_value(manifest["webdataset"].clone()).unwrap();
    assert_eq!(doc.shards_sha256.len(), 3, "7 samples in tars of 3");
    let folder_manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(folder.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["files_sha256"], folder_manifest["files_sha256"], "every member's hash, as the folder's");
    let labels = std::fs::read_to_string(folder.join("labels.csv")).unwrap();
    assert_eq!(std::fs::read_to_string(tars.join("labels.csv")).unwrap(), labels);
    let mut names = Vec::new();
    for (name, sum) in &doc.shards_sha256 {
        let bytes = std::fs::read(tars.join(name)).unwrap();
        assert_eq!(&dataset::sha256_hex(&bytes), sum);
        assert!(bytes == std::fs::read(packed.join(name)).unwrap(), "{name}: shards and the whole run pack alike");
        let mut archive = tar::Archive::new(bytes.as_slice());
        for entry in archive.entries().unwrap() {
            let mut entry = entry.unwrap();
            let member = entry.path().unwrap().to_string_lossy().to_string();
            let mut content = Vec::new();
            std::io::Read::read_to_end(&mut entry, &mut content).unwrap();
            let id: u64 = member[..6].parse().unwrap();
            match &member[6..] {
                ".png" => assert!(content == std::fs::read(folder.join(Output::Rgb.file(id))).unwrap()),
                ".depth.png" => assert!(content == std::fs::read(folder.join(Output::Depth.file(id))).unwrap()),
                ".json" => {
                    let row: serde_json::Value = serde_json::from_slice(&content).unwrap();
                    assert_eq!(row["id"], id);
                    let line = labels.lines().nth(1 + id as usize).unwrap();
                    let grab_u: f64 = line.split(',').nth(4).unwrap().parse().unwrap();
                    assert_eq!(row["grab_u"].as_f64(), Some(grab_u));
                    assert!(row["health_flags"].is_string() && row["push_origin"].is_string());
                }
                other => panic!("unexpected member {other}"),
            }
            names.push(member);
        }
    }
    let want: Vec<String> =
        (0..7).flat_map(|i| [format!("{i:06}.png"), format!("{i:06}.depth.png"), format!("{i:06}.json")]).collect();
    assert_eq!(names, want, "members in id order, a sample's together");
    let err = dataset::DatasetDir::open(&tars).unwrap_err().to_string();
    assert!(err.contains("WebDataset"), "{err}");
    for d in [whole, s0, s1, folder, tars, packed] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
