//! Learning on Burn's CPU backend (`flex`): the model learns, saves and loads, and a run resumes
//! from its checkpoint exactly where it stopped. Data: a small synthetic dataset folder in the
//! real format (manifest.json, labels.csv, images/), a bright square where the grab point is.

use burn::prelude::*;
use cloth_gpu::learn::data::ImageSet;
use cloth_gpu::learn::inference::{predict_normalised, Predictor};
use cloth_gpu::learn::model::{ModelKind, Net};
use cloth_gpu::learn::training::{new_optimizer, step, train, TrainConfig};
use cloth_gpu::learn::{BackendChoice, LearnDevice};
use std::path::Path;

mod common;
use common::{synthetic_dataset, tmp};

fn flex() -> LearnDevice {
    LearnDevice::new(None, BackendChoice::Flex).unwrap()
}

fn overfits_a_tiny_batch(kind: ModelKind, lr: f64) {
    let dir = tmp(&format!("overfit-{kind:?}"));
    synthetic_dataset(&dir, 4, 3);
    let set = ImageSet::load(&dir).unwrap();
    let dev = flex();
    let ad = dev.autodiff();
    ad.seed(5);
    let mut model = Net::new(kind, &ad);
    let cfg = TrainConfig { weight_decay: 0.0, ..TrainConfig::default() };
    let mut optim = new_optimizer(&cfg);
    let idx: Vec<usize> = (0..4).collect();
    let mut losses = Vec::new();
    for _ in 0..60 {
        let (m, loss) = step(model, &mut optim, &set, &idx, 4, lr, &ad);
        model = m;
        losses.push(loss);
    }
    let first = losses[0];
    let last = losses[losses.len() - 5..].iter().copied().fold(f32::MAX, f32::min);
    assert!(last * 10.0 <= first, "{kind:?}: loss fell from {first} only to {last}: {losses:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_paper_model_overfits_a_tiny_batch() {
    overfits_a_tiny_batch(ModelKind::Paper, 5e-4);
}

#[test]
fn the_keypoint_model_overfits_a_tiny_batch() {
    overfits_a_tiny_batch(ModelKind::Keypoint, 3e-3);
}

/// A keypoint run trains, records its kind and no target offset, and loads back as that network.
#[test]
fn a_keypoint_run_saves_and_predicts_in_image_pixels() {
    let data = tmp("keypoint-data");
    let run = tmp("keypoint-run");
    synthetic_dataset(&data, 8, 11);
    let dev = flex();
    let cfg = TrainConfig {
        model: ModelKind::Keypoint,
        max_epochs: 2,
        batch: 4,
        val_fraction: 0.25,
        ..TrainConfig::default()
    };
    train(&dev, std::slice::from_ref(&data), &run, &cfg, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let p = Predictor::load(&run, &dev).unwrap();
    assert_eq!((p.card.model, p.card.target_offset), (ModelKind::Keypoint, [0.0; 4]));
    let set = ImageSet::load(&data).unwrap();
    let refs: Vec<&[u8]> = set.images.iter().map(|i| i.as_slice()).collect();
    let net = Net::load_weights(
        ModelKind::Keypoint,
        cloth_gpu::learn::policy::PolicyInputs::Rgb,
        &run.join("model.bpk"),
        &dev.device,
    )
    .unwrap();
    let raw = predict_normalised(&net, &refs, 256, &dev).unwrap();
    let px = p.predict_px(&refs, 256).unwrap();
    for (r, q) in raw.iter().zip(&px) {
        assert!((0..4).all(|k| (r[k] * 256.0 - q[k]).abs() < 1e-3), "{r:?} vs {q:?}");
    }
    // The paper's weights are not a keypoint network.
    assert!(Net::load_weights(
        ModelKind::Paper,
        cloth_gpu::learn::policy::PolicyInputs::Rgb,
        &run.join("model.bpk"),
        &dev.device
    )
    .is_err());
    for d in [data, run] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn split_passes_step_like_one_batch_and_save_load_predicts_the_same() {
    let dir = tmp("saveload");
    synthetic_dataset(&dir, 4, 4);
    let set = ImageSet::load(&dir).unwrap();
    let dev = flex();
    let ad = dev.autodiff();
    let idx: Vec<usize> = (0..4).collect();
    let cfg = TrainConfig::default();
    // One step on the whole batch and one on the batch split in passes of 1 give the same model.
    let mut out = Vec::new();
    for per_pass in [4, 1] {
        ad.seed(9);
        let model = Net::new(ModelKind::Paper, &ad);
        let mut optim = new_optimizer(&cfg);
        let (model, _) = step(model, &mut optim, &set, &idx, per_pass, 1e-3, &ad);
        let refs: Vec<&[u8]> = set.images.iter().map(|i| i.as_slice()).collect();
        out.push((model.valid(), predict_normalised(&model.valid(), &refs, 256, &dev).unwrap()));
    }
    for (a, b) in out[0].1.iter().zip(&out[1].1) {
        for k in 0..4 {
            assert!((a[k] - b[k]).abs() < 1e-4 * a[k].abs().max(1e-2), "split passes changed the step: {a:?} vs {b:?}");
        }
    }
    let path = dir.join("m.bpk");
    out[0].0.clone().save_weights(&path).unwrap();
    let loaded =
        Net::load_weights(ModelKind::Paper, cloth_gpu::learn::policy::PolicyInputs::Rgb, &path, &dev.device).unwrap();
    let refs: Vec<&[u8]> = set.images.iter().map(|i| i.as_slice()).collect();
    assert_eq!(
        predict_normalised(&loaded, &refs, 256, &dev).unwrap(),
        out[0].1,
        "loaded weights predict exactly the same"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_resumed_run_continues_where_it_stopped() {
    // As the CLI does: Burn loads the optimiser's state onto its default device.
    std::env::set_var("BURN_DEVICE", "flex");
    let data = tmp("resume-data");
    synthetic_dataset(&data, 12, 5);
    let dev = flex();
    let cfg = |epochs| TrainConfig {
        max_epochs: epochs,
        batch: 4,
        lr: 3e-4,
        val_fraction: 0.25,
        seed: 2,
        ..TrainConfig::default()
    };
    let whole = tmp("resume-whole");
    train(&dev, std::slice::from_ref(&data), &whole, &cfg(3), false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let parts = tmp("resume-parts");
    let first =
        train(&dev, std::slice::from_ref(&data), &parts, &cfg(2), false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    assert_eq!((first.epochs, first.resumed_from), (2, 0));
    let mut seen = Vec::new();
    let second = train(
        &dev,
        std::slice::from_ref(&data),
        &parts,
        &cfg(3),
        false,
        &mut |m, _| seen.push(m.epoch),
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(second.resumed_from, 2, "resumed from the saved epoch");
    assert_eq!(seen, vec![3], "only the missing epoch ran");
    // Same weights and optimiser state: the resumed run's last epoch matches the uninterrupted one.
    let rows = |d: &Path| {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(5).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    assert_eq!(rows(&parts), rows(&whole));
    assert_eq!(rows(&parts).len(), 4);
    // The checkpoints hold the same weights (their files differ only in parameter ids).
    let set = ImageSet::load(&data).unwrap();
    let refs: Vec<&[u8]> = set.images.iter().map(|i| i.as_slice()).collect();
    let ckpt = |d: &Path| {
        predict_normalised(
            &Net::load_weights(
                ModelKind::Paper,
                cloth_gpu::learn::policy::PolicyInputs::Rgb,
                &d.join("checkpoint/model.bpk"),
                &dev.device,
            )
            .unwrap(),
            &refs,
            256,
            &dev,
        )
        .unwrap()
    };
    assert!(ckpt(&parts) == ckpt(&whole), "the resumed run ends with other weights than the uninterrupted one");
    // Other settings in the same folder are refused; the best model loads and predicts.
    let other = TrainConfig { lr: 1e-2, ..cfg(3) };
    assert!(train(&dev, std::slice::from_ref(&data), &parts, &other, false, &mut |_, _| {}, &mut |_, _| {})
        .unwrap_err()
        .to_string()
        .contains("--force"));
    // So is the same run on other labels: one grab moved by a pixel.
    let labels = data.join("labels.csv");
    let text = std::fs::read_to_string(&labels).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let col = lines[0].split(',').position(|h| h == "grab_u").unwrap();
    let mut row: Vec<String> = lines[1].split(',').map(str::to_string).collect();
    row[col] = format!("{}", row[col].parse::<f32>().unwrap() + 1.0);
    lines[1] = row.join(",");
    std::fs::write(&labels, lines.join("\n") + "\n").unwrap();
    assert!(train(&dev, std::slice::from_ref(&data), &parts, &cfg(3), false, &mut |_, _| {}, &mut |_, _| {})
        .unwrap_err()
        .to_string()
        .contains("other settings or data"));
    std::fs::write(&labels, &text).unwrap();
    assert_eq!(
        train(&dev, std::slice::from_ref(&data), &parts, &cfg(3), false, &mut |_, _| {}, &mut |_, _| {})
            .unwrap()
            .resumed_from,
        3,
        "the original labels resume"
    );
    let p = Predictor::load(&parts, &dev).unwrap();
    let img = std::fs::read(data.join("images/000000.png")).unwrap();
    assert!(!img.is_empty());
    assert!(parts.join("loss.png").exists() && parts.join("errors.png").exists());
    assert_eq!(p.card.input, 256);
    for d in [data, whole, parts] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn a_corrupt_image_is_named() {
    let dir = tmp("corrupt");
    synthetic_dataset(&dir, 3, 6);
    std::fs::write(dir.join("images/000001.png"), b"\x89PNG truncated").unwrap();
    let e = ImageSet::load(&dir).err().expect("a corrupt image is an error").to_string();
    assert!(e.contains("000001.png"), "{e}");
    std::fs::remove_file(dir.join("images/000002.png")).unwrap();
    let e = ImageSet::load(&dir).err().unwrap().to_string();
    assert!(e.contains("000001.png") || e.contains("000002.png"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn evaluate_reports_what_the_predictions_show() {
    let train_dir = tmp("eval-train");
    let test_dir = tmp("eval-test");
    let out = tmp("eval-out");
    let run = tmp("eval-run");
    synthetic_dataset(&train_dir, 8, 7);
    synthetic_dataset(&test_dir, 5, 8);
    let dev = flex();
    let cfg = TrainConfig { max_epochs: 1, batch: 4, val_fraction: 0.25, ..TrainConfig::default() };
    train(&dev, std::slice::from_ref(&train_dir), &run, &cfg, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let p = Predictor::load(&run, &dev).unwrap();
    let r = cloth_gpu::eval::evaluate(&p, &test_dir, &out, 4).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let test = cloth_gpu::dataset::DatasetDir::open(&test_dir).unwrap();
    let per = json["per_sample_px"].as_array().unwrap();
    assert_eq!(per.len(), 5);
    let mut grab = Vec::new();
    for (s, row) in test.samples.iter().zip(per) {
        let img = test.load_image(s).unwrap();
        let y = p.predict_px(&[img.as_slice()], 256).unwrap()[0];
        let g = ((y[0] - s.grab_px[0]).powi(2) + (y[1] - s.grab_px[1]).powi(2)).sqrt();
        let d = ((y[2] - s.drop_px[0]).powi(2) + (y[3] - s.drop_px[1]).powi(2)).sqrt();
        assert!(
            (row[1].as_f64().unwrap() as f32 - g).abs() < 1e-3 && (row[2].as_f64().unwrap() as f32 - d).abs() < 1e-3
        );
        grab.push(g);
    }
    let mean = grab.iter().sum::<f32>() / grab.len() as f32;
    assert!((json["grab"]["px"]["mean"].as_f64().unwrap() as f32 - mean).abs() < 1e-3);
    assert!(
        (json["grab"]["px"]["max"].as_f64().unwrap() as f32 - grab.iter().copied().fold(0.0, f32::max)).abs() < 1e-3
    );
    assert_eq!(r.samples, 5);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains(&format!("{:.2}", r.grab.px.mean)), "report.md shows the table");
    for f in ["errors_violin.png", "overlays.png"] {
        assert!(out.join(f).exists(), "{f}");
    }
    for d in [train_dir, test_dir, out, run] {
        std::fs::remove_dir_all(d).ok();
    }
}
