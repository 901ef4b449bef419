//! The smoothing policy end to end on a few cloths: `collect` labels every state with what the
//! supervisor does (its stops and grasps included) and the format reads back; `train --model
//! policy` learns from it at a side of its own; the policy runs on a dataset of another size in
//! `smooth`, picking its policies; and what it cannot take is refused with a clear error.

mod common;

use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, DatasetDir, GenerateSpec};
use cloth_gpu::episode::Stepper;
use cloth_gpu::eval;
use cloth_gpu::eval::collect::Label;
use cloth_gpu::eval::coverage::coverage;
use cloth_gpu::eval::smooth::{Policy, Smoother, SUCCESS_COVERAGE, SUPERVISOR_LIFTS};
use cloth_gpu::learn::data::{grasp_class, ImageSet};
use cloth_gpu::learn::inference::{Decision, Predictor};
use cloth_gpu::learn::model::ModelKind;
use cloth_gpu::learn::policy::PolicyInputs;
use cloth_gpu::learn::training::{train, TrainConfig};
use cloth_gpu::learn::{BackendChoice, LearnDevice};
use common::*;

#[test]
fn collected_actions_train_a_policy_that_smooths_at_another_size() {
    let ctx = ctx();
    let (data, out, run, run_kp, report) =
        (tmp("policy-data"), tmp("policy-collected"), tmp("policy-run"), tmp("policy-kp"), tmp("policy-smooth"));
    let mut config = Config { pushes: 2, ..Config::default() };
    config.render.size = 64;
    config.render.supersample = 1;
    let spec = GenerateSpec { stepper: Stepper::Cpu, ..GenerateSpec::new(config, 7, 6) };
    dataset::generate(&ctx, &spec, &data, &mut |_| {}).unwrap();
    let s = eval::collect::collect(&ctx, None, &data, &out, &collect_opts(2, None, Label::Chosen, false), &mut |_| {})
        .unwrap();

    // What the supervisor does from every crumpled cloth below success is written: its motion,
    // grasp, or its stop.
    let source = DatasetDir::open(&data).unwrap();
    let mut smoother = Smoother::new(&ctx, &source, Stepper::Cpu).unwrap();
    let start = smoother.replay(&mut |_| {}).unwrap();
    let no_model = &mut |_: &cloth_gpu::episode::Episode| -> cloth_gpu::Result<Vec<Decision>> {
        unreachable!("the supervisor reads no images")
    };
    let chosen = smoother.motions(Policy::Supervisor, 0, &start, no_model, &mut |_| {}).unwrap();
    let below: Vec<usize> =
        (0..6).filter(|&k| coverage(smoother.material(k), start.cloth(k)) < SUCCESS_COVERAGE).collect();
    let set = DatasetDir::open(&out).unwrap();
    assert_eq!(set.states.len(), set.samples.len());
    let firsts: Vec<_> = set.states.iter().filter(|o| o.step == 0).collect();
    assert_eq!(firsts.len(), below.len(), "every crumpled cloth below success is a state, stop or not");
    for o in firsts {
        let (row, k) = (&set.samples[o.id as usize], o.source_id as usize);
        assert_eq!(o.stop, chosen[k].stays(), "state {}: stop label against the supervisor's choice", o.id);
        assert_eq!(o.lift_m, if o.stop { 0.0 } else { chosen[k].lift_m });
        assert!(
            (row.grab_m[0] - chosen[k].motion[0]).abs() < 1e-5 && (row.drop_m[1] - chosen[k].motion[3]).abs() < 1e-5
        );
    }
    for o in &set.states {
        assert!(SUPERVISOR_LIFTS.contains(&o.lift_m) && o.coverage < SUCCESS_COVERAGE, "{o:?}");
        let row = &set.samples[o.id as usize];
        assert!(!o.stop || row.grab_m == row.drop_m, "a stop's grab and drop are one point: {o:?}");
    }
    // A supervisor's stop leaves its cloth as it is: it is written once, not at every later step.
    for k in 0..6u64 {
        assert!(
            set.states.iter().filter(|o| o.source_id == k && o.stop).count() <= 1,
            "cloth {k} has its stop written twice"
        );
    }
    assert_eq!(set.states.iter().filter(|o| o.stop).count(), s.stops);
    // The learner reads the grasps and stops back, and every state of a cloth shares its group.
    let images = ImageSet::load(&out).unwrap();
    assert_eq!(images.grasps, set.states.iter().map(|o| grasp_class(o.lift_m)).collect::<Vec<_>>());
    assert_eq!(images.stops, set.states.iter().map(|o| o.stop).collect::<Vec<_>>());
    let groups = images.groups();
    let source_groups = ImageSet::load(&data).unwrap().groups();
    for (o, g) in set.states.iter().zip(&groups) {
        assert_eq!(*g, source_groups[o.source_id as usize], "state {} is grouped with its cloth", o.id);
    }

    // A policy trained at 32 px on the 64-px states, split by cloth.
    let dev = LearnDevice::new(None, BackendChoice::Flex).unwrap();
    let cfg = TrainConfig {
        model: ModelKind::Policy,
        size: 32,
        max_epochs: 1,
        batch: 4,
        val_fraction: 0.4,
        seed: 2,
        ..TrainConfig::default()
    };
    let t = train(&dev, std::slice::from_ref(&out), &run, &cfg, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    assert_eq!(t.train_samples + t.val_samples, s.states);
    let p = Predictor::load(&run, &dev).unwrap();
    assert_eq!((p.card.model, p.card.input, p.card.inputs), (ModelKind::Policy, 32, PolicyInputs::Rgb));
    assert_eq!(p.card.width, cloth_gpu::learn::policy::DEFAULT_WIDTH);
    let refs: Vec<&[u8]> = start.images.iter().map(|i| i.as_slice()).collect();
    let d = p.decide(&refs, 64).unwrap();
    assert_eq!(d.len(), 6);
    assert!(
        d.iter()
            .all(|d| d.motion_px[..2].iter().all(|c| (0.0..64.0).contains(c)) && SUPERVISOR_LIFTS.contains(&d.lift_m)),
        "{d:?}"
    );

    // `smooth` runs only the policies asked for; the policy acts on 64-px renders.
    let opts = eval::SmoothOptions {
        steps: 1,
        count: Some(3),
        stepper: Stepper::Cpu,
        policies: vec![Policy::Nothing, Policy::Model],
    };
    let r = eval::smooth(&ctx, Some(&p), &data, &report, &opts, &mut |_| {}).unwrap();
    assert_eq!(r.policies.iter().map(|p| p.policy).collect::<Vec<_>>(), [Policy::Model, Policy::Nothing]);
    assert_eq!(r.samples, 3);
    let without = eval::SmoothOptions { policies: vec![Policy::Model], ..opts.clone() };
    assert!(eval::smooth(&ctx, None, &data, &report, &without, &mut |_| {})
        .unwrap_err()
        .to_string()
        .contains("--model"));

    // Refused clearly: a pointing network of another side, depth the data does not hold, depth
    // for a network that takes rgb.
    let kp = TrainConfig { model: ModelKind::Keypoint, size: 32, ..cfg.clone() };
    train(&dev, std::slice::from_ref(&out), &run_kp, &kp, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let k = Predictor::load(&run_kp, &dev).unwrap();
    let e = eval::smooth(&ctx, Some(&k), &data, &report, &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("32×32") && e.contains("64×64"), "{e}");
    let depth = TrainConfig { inputs: PolicyInputs::RgbDepth, ..cfg.clone() };
    let no_depth = TrainConfig { model: ModelKind::Policy, ..depth.clone() };
    let e = train(
        &dev,
        std::slice::from_ref(&data),
        &tmp("policy-depth"),
        &no_depth,
        false,
        &mut |_, _| {},
        &mut |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("depth") && e.contains(&data.display().to_string()), "a set without depth images: {e}");
    assert!(TrainConfig { model: ModelKind::Keypoint, ..depth.clone() }
        .validate()
        .unwrap_err()
        .to_string()
        .contains("policy"));

    // rgb+depth end to end: the collected states carry depth images, a policy 12 channels wide
    // trains on them at 32 px and acts in `smooth` on renders of the 64-px set with their depth;
    // given rgb alone it refuses.
    let depth_files = std::fs::read_dir(out.join("depth")).unwrap().count();
    assert_eq!(depth_files, s.states, "one depth image per state");
    let (d, _, _) = dataset::outputs::decode(&out.join("depth/000000.png")).unwrap();
    assert!(d.iter().any(|&u| (4000..6000).contains(&u)), "the table lies ~0.5 m away (in 0.1 mm units)");
    let run_d = tmp("policy-run-depth");
    let wide = TrainConfig { width: 12, ..depth.clone() };
    train(&dev, std::slice::from_ref(&out), &run_d, &wide, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let pd = Predictor::load(&run_d, &dev).unwrap();
    assert_eq!((pd.card.inputs, pd.card.width), (PolicyInputs::RgbDepth, 12));
    // A DAgger round on from it at another width is refused, naming both.
    let init = TrainConfig { init: Some(run_d.display().to_string()), ..depth.clone() };
    let run_i = tmp("policy-init");
    let e = train(&dev, std::slice::from_ref(&out), &run_i, &init, false, &mut |_, _| {}, &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("12 channels wide") && e.contains("32 wide"), "{e}");
    // At its width a round goes on from it, and keeps the stop and peaks its card decides by.
    let card_file = run_d.join("model.json");
    let mut card: serde_json::Value = serde_json::from_slice(&std::fs::read(&card_file).unwrap()).unwrap();
    (card["gain_peaks"], card["gain_stop_below"]) = (3.into(), (-0.02).into());
    std::fs::write(&card_file, card.to_string()).unwrap();
    let run_k = tmp("policy-init-kept");
    let on = TrainConfig { init: Some(run_d.display().to_string()), ..wide.clone() };
    train(&dev, std::slice::from_ref(&out), &run_k, &on, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    let card = Predictor::load(&run_k, &dev).unwrap().card;
    assert_eq!((card.width, card.gain_peaks, card.gain_stop_below), (12, 3, -0.02));
    let r = eval::smooth(&ctx, Some(&pd), &data, &report, &opts, &mut |_| {}).unwrap();
    assert_eq!(r.policies[0].policy, Policy::Model);
    let e = pd.decide(&refs, 64).unwrap_err().to_string();
    assert!(e.contains("rgb+depth") && e.contains("rgb images only") && e.contains("--depth"), "{e}");
    for d in [data, out, run, run_kp, report, run_d, run_i, run_k] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// The policies shipped in `assets/models/` load as policies (with their card), stay under 4 MB,
/// and decide for images of any side: each one's motions land inside the image and its grasps
/// are the supervisor's lifts.
#[test]
fn the_shipped_policies_load_and_decide_at_any_side() {
    let dev = LearnDevice::new(None, BackendChoice::Flex).unwrap();
    for name in ["policy-paper", "policy-random"] {
        let run = common::shipped(name);
        let bytes: u64 = std::fs::read_dir(&run).unwrap().map(|e| e.unwrap().metadata().unwrap().len()).sum();
        assert!(bytes <= 4 << 20, "{name}: {bytes} bytes");
        let p = Predictor::load(&run, &dev).unwrap();
        assert_eq!(p.card.model, ModelKind::Policy, "{name}");
        // Both see depth as well as colour.
        let want = PolicyInputs::RgbDepth;
        assert_eq!(p.card.inputs, want, "{name}");
        for side in [64u32, 256] {
            // A grey table with a lighter square on it, 1 mm higher, as a cloth would lie.
            let img: Vec<u8> = (0..side * side)
                .flat_map(|i| {
                    let (x, y) = (i % side, i / side);
                    let on = (side / 4..3 * side / 4).contains(&x) && (side / 4..3 * side / 4).contains(&y);
                    let (rgb, height) = if on { ([220u8, 210, 190], 5u8) } else { ([70, 75, 85], 0) };
                    let px = [rgb[0], rgb[1], rgb[2], height];
                    px[..want.channels()].to_vec()
                })
                .collect();
            let d = p.decide(&[img.as_slice()], side).unwrap()[0];
            assert!(d.motion_px[..2].iter().all(|c| (0.0..side as f32).contains(c)), "{name} at {side}: {d:?}");
            assert!(SUPERVISOR_LIFTS.contains(&d.lift_m));
        }
    }
}

/// `evaluate` gives a policy that sees depth each test image's depth image (its predictions are
/// `predict`'s on the same images and heights), and refuses a test set without depth images,
/// saying how to make them.
#[test]
fn evaluate_gives_a_depth_policy_the_depth_images() {
    let ctx = ctx();
    let dev = LearnDevice::new(None, BackendChoice::Flex).unwrap();
    let run = common::shipped("policy-random");
    let p = Predictor::load(&run, &dev).unwrap();
    let (with, without, out) = (tmp("eval-depth"), tmp("eval-rgb"), tmp("eval-depth-out"));
    let mut config = Config { pushes: 2, ..Config::default() };
    config.render.size = 64;
    config.render.supersample = 1;
    let spec = GenerateSpec { stepper: Stepper::Cpu, ..GenerateSpec::new(config, 9, 3) };
    dataset::generate(
        &ctx,
        &GenerateSpec { outputs: vec![dataset::Output::Rgb, dataset::Output::Depth], ..spec.clone() },
        &with,
        &mut |_| {},
    )
    .unwrap();
    dataset::generate(&ctx, &spec, &without, &mut |_| {}).unwrap();
    let r = eval::evaluate(&p, &with, &out, 2).unwrap();
    assert_eq!(r.samples, 3);
    let set = DatasetDir::open(&with).unwrap();
    let rgb: Vec<Vec<u8>> = set.samples.iter().map(|s| set.load_image(s).unwrap()).collect();
    let seen = cloth_gpu::learn::data::with_depth(&with, &set, &rgb).unwrap();
    assert!(seen.iter().all(|i| i.len() == 64 * 64 * 4 && i.chunks(4).any(|px| px[3] > 0)), "heights of the cloth");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    for ((s, img), row) in set.samples.iter().zip(&seen).zip(json["per_sample_px"].as_array().unwrap()) {
        let y = p.predict_px(&[img.as_slice()], 64).unwrap()[0];
        let g = ((y[0] - s.grab_px[0]).powi(2) + (y[1] - s.grab_px[1]).powi(2)).sqrt();
        assert!((row[1].as_f64().unwrap() as f32 - g).abs() < 1e-3, "{row} against {g}");
    }
    let e = eval::evaluate(&p, &without, &out, 2).expect_err("no depth images").to_string();
    assert!(e.contains("no depth images") && e.contains("--outputs rgb,depth"), "{e}");
    for d in [with, without, out] {
        std::fs::remove_dir_all(d).ok();
    }
}
