//! Cloths crumpled by several pushes (`pushes = K`): the same bytes on both steppers, every push
//! kept in order, earlier pushes unchanged by later ones, and `smooth` re-simulating them exactly
//! and undoing them.

mod common;

use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, GenerateSpec};
use cloth_gpu::episode::Stepper;
use cloth_gpu::eval;
use cloth_gpu::eval::collect::Label;
use cloth_gpu::learn::inference::Predictor;
use cloth_gpu::learn::model::ModelKind;
use cloth_gpu::learn::training::{train, TrainConfig};
use cloth_gpu::learn::{BackendChoice, LearnDevice};
use common::*;
use std::path::Path;

fn spec(pushes: u32, instances: u64, stepper: Stepper) -> GenerateSpec {
    let mut config = Config { pushes, ..Config::default() };
    config.render.size = 64;
    config.render.supersample = 1;
    GenerateSpec { stepper, ..GenerateSpec::new(config, 7, instances) }
}

/// `labels.csv` as (header, rows of fields); the flags column is last and quoted.
fn rows(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let n = header.len();
    (header, lines.map(|l| l.splitn(n, ',').map(String::from).collect()).collect())
}

fn images(dir: &Path) -> Vec<Vec<u8>> {
    let mut names: Vec<_> = std::fs::read_dir(dir.join("images")).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    names.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// Two pushes write the same files from either stepper; each row holds both pushes, the first as
/// a one-push dataset of the same seed draws it; the crumpled cloths differ from the one-push
/// ones.
#[test]
fn crumpled_datasets_keep_every_push_and_match_on_both_steppers() {
    let ctx = ctx();
    let (gpu, cpu, one) = (tmp("crumple-gpu"), tmp("crumple-cpu"), tmp("crumple-one"));
    let s = dataset::generate(&ctx, &spec(2, 4, Stepper::Gpu), &gpu, &mut |_| {}).unwrap();
    assert_eq!(s.samples, 4);
    dataset::generate(&ctx, &spec(2, 4, Stepper::Cpu), &cpu, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &spec(1, 4, Stepper::Cpu), &one, &mut |_| {}).unwrap();
    assert_eq!(
        std::fs::read(gpu.join("labels.csv")).unwrap(),
        std::fs::read(cpu.join("labels.csv")).unwrap(),
        "labels differ between steppers"
    );
    assert!(images(&gpu) == images(&cpu), "images differ between steppers");
    let (header, two) = rows(&gpu);
    let (_, single) = rows(&one);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (count, seq) = (col("pushes"), col("push_sequence"));
    for (a, b) in two.iter().zip(&single) {
        assert_eq!((a[count].as_str(), b[count].as_str()), ("2", "1"));
        let pushes: Vec<&str> = a[seq].split(';').collect();
        assert_eq!(pushes.len(), 2, "{}", a[seq]);
        assert_eq!(pushes[0], b[seq], "the first push is the one-push dataset's");
        // The row's push columns are the last push's: its origin and its press point.
        let last: Vec<&str> = pushes[1].split(':').collect();
        assert_eq!(last[0], a[col("push_origin")]);
        let u: f32 = last[1].parse().unwrap();
        assert!(
            (u - a[col("push_start_u")].parse::<f32>().unwrap()).abs() < 1e-4,
            "{} vs {}",
            pushes[1],
            a[col("push_start_u")]
        );
    }
    assert!(images(&gpu) != images(&one), "the second push changed the cloths");
    for d in [gpu, cpu, one] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Pushes after the first run at `later_push_dt` with `later_push_iterations` sweeps: the same
/// pushes at the first's settings take fewer substeps and leave other cloths.
#[test]
fn later_pushes_run_at_their_own_substeps() {
    let ctx = ctx();
    let (fine, alike) = (tmp("later-fine"), tmp("later-alike"));
    let mut same = spec(2, 3, Stepper::Cpu);
    same.config.sim.later_push_dt = same.config.sim.dt;
    same.config.sim.later_push_iterations = same.config.sim.iterations;
    let d = &spec(2, 3, Stepper::Cpu).config.sim;
    assert!(d.later_push_dt < d.dt && d.later_push_iterations > d.iterations, "the defaults refine the later pushes");
    dataset::generate(&ctx, &spec(2, 3, Stepper::Cpu), &fine, &mut |_| {}).unwrap();
    dataset::generate(&ctx, &same, &alike, &mut |_| {}).unwrap();
    let ((header, a), (_, b)) = (rows(&fine), rows(&alike));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x[col("push_sequence")], y[col("push_sequence")], "the same pushes");
        let steps = |r: &Vec<String>| r[col("substeps")].parse::<u32>().unwrap();
        assert!(steps(x) > steps(y), "finer later pushes take more substeps: {} vs {}", steps(x), steps(y));
    }
    assert!(images(&fine) != images(&alike));
    for d in [fine, alike] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// `smooth` re-simulates a two-push dataset to its images, and every report holds together:
/// the oracle (undoing the pushes in reverse) smooths, random actions and doing nothing are
/// reported beside it, and steps to success count from the curve.
#[test]
fn smooth_replays_crumpled_cloths_and_the_oracle_undoes_the_pushes() {
    let ctx = ctx();
    let (data, out) = (tmp("crumple-smooth-data"), tmp("crumple-smooth-out"));
    dataset::generate(&ctx, &spec(2, 6, Stepper::Cpu), &data, &mut |_| {}).unwrap();
    let r = eval::smooth(
        &ctx,
        None,
        &data,
        &out,
        &eval::SmoothOptions { steps: 3, count: None, stepper: Stepper::Cpu, policies: vec![] },
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(r.replay_identical, 6, "every crumpled cloth re-simulates to its image");
    let by = |name: &str| r.policies.iter().find(|p| format!("{:?}", p.policy) == name).unwrap();
    let (oracle, supervisor, random, nothing) = (by("Oracle"), by("Supervisor"), by("Random"), by("Nothing"));
    assert_eq!(oracle.mean_coverage.len(), 4);
    assert!(oracle.mean_coverage[0] < 0.95, "two pushes crumpled the cloths: {:?}", oracle.mean_coverage);
    assert!(oracle.mean_coverage[3] > oracle.mean_coverage[0], "{:?}", oracle.mean_coverage);
    // The supervisor takes a drag only where it raised coverage in the simulator, and acting
    // re-simulates that drag exactly: no cloth ends less covered than it began.
    for (id, before, after) in &supervisor.per_sample {
        assert!(after >= before, "cloth {id}: {before} -> {after}");
    }
    assert!(
        supervisor.mean_coverage[3] > supervisor.mean_coverage[0] + 0.5 * (1.0 - supervisor.mean_coverage[0]),
        "{:?}",
        supervisor.mean_coverage
    );
    assert!(nothing.mean_coverage.iter().all(|c| *c == nothing.mean_coverage[0]));
    assert_eq!(random.mean_coverage[0], oracle.mean_coverage[0]);
    for p in &r.policies {
        let done: Vec<_> = p.per_sample.iter().filter(|s| s.2 >= 0.95).collect();
        assert_eq!(p.mean_steps_to_success.is_some(), !done.is_empty(), "{:?}", p.policy);
        if let Some(steps) = p.mean_steps_to_success {
            assert!((0.0..=3.0).contains(&steps), "{:?}: {steps}", p.policy);
        }
    }
    std::fs::remove_dir_all(data).unwrap();
    std::fs::remove_dir_all(out).unwrap();
}

/// `collect` labels every state the supervisor's rollout reaches below success with the
/// supervisor's own motion from it, keeps the source cloth's columns, and writes a dataset
/// `train` learns from beside the generated one; a model trained on both rolls out in turn
/// (DAgger). A collected set does not re-simulate, and an earlier run is replaced only on --force.
#[test]
fn collect_labels_rollout_states_with_the_supervisor_and_trains_beside_generated_data() {
    use cloth_gpu::dataset::DatasetDir;
    use cloth_gpu::eval::smooth::{Policy, Smoother};
    let ctx = ctx();
    let (data, out, dagger, run) = (tmp("collect-data"), tmp("collect-out"), tmp("collect-dagger"), tmp("collect-run"));
    dataset::generate(&ctx, &spec(2, 6, Stepper::Cpu), &data, &mut |_| {}).unwrap();
    let s = eval::collect::collect(&ctx, None, &data, &out, &collect_opts(2, None, Label::Chosen, false), &mut |_| {})
        .unwrap();
    assert_eq!((s.cloths, s.rolled_by, s.per_step.len()), (6, Policy::Supervisor, 2));
    assert_eq!(s.states, s.per_step.iter().sum::<usize>());
    assert!(s.per_step[0] > 0 && s.per_step[1] <= s.per_step[0], "{:?}", s.per_step);
    let set = DatasetDir::open(&out).unwrap();
    let source = DatasetDir::open(&data).unwrap();
    assert!(set.collected && !source.collected);
    assert_eq!(set.samples.len(), s.states);
    // The first step's labels are the supervisor's motions from the crumpled cloths.
    // With the aux pass: what the camera sees of each state tells what a seeing supervisor grabs.
    let mut smoother = Smoother::with_depth(&ctx, &source, Stepper::Cpu, true).unwrap();
    let start = smoother.replay(&mut |_| {}).unwrap();
    let chosen = smoother
        .motions(
            Policy::Supervisor,
            0,
            &start,
            &mut |_: &cloth_gpu::episode::Episode| -> cloth_gpu::Result<Vec<cloth_gpu::learn::inference::Decision>> {
                unreachable!("the supervisor reads no images")
            },
            &mut |_| {},
        )
        .unwrap();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let origins = manifest["collected"]["states"].as_array().unwrap();
    assert!(
        origins
            .iter()
            .all(|o| eval::smooth::SUPERVISOR_LIFTS.iter().any(|&l| o["lift_m"].as_f64().map(|v| v as f32) == Some(l))),
        "each state names its motion's lift"
    );
    let firsts: Vec<_> = origins.iter().filter(|o| o["step"] == 0).collect();
    assert_eq!(firsts.len(), s.per_step[0]);
    for o in firsts {
        let (row, k) = (&set.samples[o["id"].as_u64().unwrap() as usize], o["source_id"].as_u64().unwrap() as usize);
        let m = chosen[k].motion;
        assert_eq!(o["lift_m"].as_f64().map(|v| v as f32), Some(chosen[k].lift_m));
        assert!((row.grab_m[0] - m[0]).abs() < 1e-5 && (row.drop_m[1] - m[3]).abs() < 1e-5, "{row:?} vs {m:?}");
        assert_eq!(
            (row.seed, row.index),
            (source.samples[k].seed, source.samples[k].index),
            "the source cloth re-simulates its start"
        );
        // The grab pixel shows the grabbed point (seen at the held material's height).
        let on_table = set.table_point(row, row.grab_px);
        assert!((on_table[0] - m[0]).hypot(on_table[1] - m[1]) < 1.5e-3, "{on_table:?} vs {m:?}");
        assert_eq!(set.load_image(row).unwrap(), start.images[k], "the image is the state's");
        // The home map gives, where each top-layer particle is seen, where that material belongs:
        // its place in the supervisor's fit of the state, on the table (measured: a median 0.22
        // cells off, as the pixel sees the surface around the particle).
        let (homes, side) = dataset::outputs::read_home(&out.join(dataset::outputs::home_file(row.id))).unwrap();
        let (material, cloth) = (smoother.material(k), start.cloth(k));
        let fit = eval::supervisor::home_fit(material, cloth);
        let top = eval::supervisor::on_top(cloth);
        let mut off: Vec<f32> = (0..cloth.len())
            .filter(|&p| top[p])
            .filter_map(|p| {
                let q = cloth[p];
                let [u, v] = row.camera.project(glam::Vec3::new(q[0], q[1], q[2]), side);
                let at = |c: f32| (c.max(0.0) as usize).min(side as usize - 1);
                let [hu, hv] = homes[at(v) * side as usize + at(u)]?;
                let seen = set.table_point(row, [hu * side as f32, hv * side as f32]);
                let place = fit(glam::Vec2::from(material.rest_of(p as u32)));
                Some((seen[0] - place.x).hypot(seen[1] - place.y) / material.cell()[0])
            })
            .collect();
        // (Folds and edges, where a pixel sees another layer than the particle's, make the tail.)
        off.sort_by(f32::total_cmp);
        assert!(off.len() > 100 && off[off.len() / 2] < 0.5, "state {}: median {} cells", row.id, off[off.len() / 2]);
    }
    // Every state records each motion the supervisor weighed, with its best grasp's coverage;
    // the first that covers most is the one it chose, and that covers more than the state.
    for (st, row) in set.states.iter().zip(&set.samples) {
        assert!(!st.weighed.is_empty(), "state {} weighed nothing", st.id);
        let best = st.weighed.iter().fold(&st.weighed[0], |b, w| if w.coverage > b.coverage { w } else { b });
        if st.stop {
            assert!(st.weighed.iter().all(|w| w.coverage <= st.coverage), "{st:?}");
        } else {
            assert!(best.coverage > st.coverage && best.lift_m == st.lift_m, "{st:?}");
            assert!((best.grab_px[0] - row.grab_px[0]).abs() < 1e-3 && (best.drop_px[1] - row.drop_px[1]).abs() < 1e-3);
        }
    }
    // Taught with a temperature, the chosen drag has the largest share.
    let taught = cloth_gpu::learn::data::ImageSet::load(&out).unwrap().with_candidate_temperature(0.02);
    for (i, t) in taught.policy_targets(&(0..set.samples.len()).collect::<Vec<_>>()).iter().enumerate() {
        if set.states[i].stop {
            continue;
        }
        let top = t.taught.iter().fold(t.taught[0], |b, d| if d.weight > b.weight { *d } else { b });
        assert!(top.motion.iter().zip(t.motion).all(|(a, b)| (a - b).abs() < 1e-5), "{t:?}");
        assert!((t.taught.iter().map(|d| d.weight).sum::<f32>() - 1.0).abs() < 1e-5);
    }
    let report = tmp("collect-smooth");
    let e = eval::smooth(
        &ctx,
        None,
        &out,
        &report,
        &eval::SmoothOptions { steps: 1, count: None, stepper: Stepper::Cpu, policies: vec![] },
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("collect"), "{e}");
    assert!(!report.exists(), "a refused smooth leaves no report folder");
    let again = |dir: &Path, force: bool| {
        eval::collect::collect(&ctx, None, &data, dir, &collect_opts(1, Some(2), Label::Chosen, force), &mut |_| {})
    };
    assert!(again(&out, false).unwrap_err().to_string().contains("--force"));
    assert!(
        again(&data, true).unwrap_err().to_string().contains("no collect run"),
        "a generated dataset is never replaced"
    );
    // A model trained on the generated and the collected set together rolls out in turn.
    let dev = LearnDevice::new(None, BackendChoice::Flex).unwrap();
    let cfg = TrainConfig {
        model: ModelKind::Keypoint,
        max_epochs: 1,
        batch: 4,
        val_fraction: 0.25,
        ..TrainConfig::default()
    };
    let t = train(&dev, &[data.clone(), out.clone()], &run, &cfg, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
    assert_eq!(t.train_samples + t.val_samples, 6 + s.states);
    let p = Predictor::load(&run, &dev).unwrap();
    let d = eval::collect::collect(
        &ctx,
        Some(&p),
        &data,
        &dagger,
        &collect_opts(1, None, Label::First, false),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(
        (d.rolled_by, d.per_step[0]),
        (Policy::Model, s.per_step[0]),
        "the first states are the crumpled cloths either way"
    );
    // Labelled by the supervisor's first candidate, not its choice.
    let first = DatasetDir::open(&dagger).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dagger.join("manifest.json")).unwrap()).unwrap();
    for o in m["collected"]["states"].as_array().unwrap().iter().filter(|o| o["step"] == 0) {
        let (row, k) = (&first.samples[o["id"].as_u64().unwrap() as usize], o["source_id"].as_u64().unwrap() as usize);
        let c = eval::supervisor::candidates(&first.config.sim.material, start.cloth(k))[0];
        assert_eq!(o["lift_m"].as_f64(), Some(0.0), "the first candidate is labelled as a press");
        assert!((row.grab_m[0] - c[0]).abs() < 1e-5 && (row.drop_m[1] - c[3]).abs() < 1e-5, "{row:?} vs {c:?}");
    }
    assert!(first.states.iter().all(|st| st.weighed.is_empty()), "the first candidate is not weighed");
    // A policy's rollout records the drag it made from each state and the coverage it reached.
    assert!(set.states.iter().all(|st| st.rolled.is_none()), "the supervisor's drags are among those weighed");
    for st in &first.states {
        let r = st.rolled.as_ref().expect("the keypoint network never stops");
        assert!((0.0..=1.0).contains(&r.coverage) && r.coverage != st.coverage, "{st:?}");
    }
    // A policy's gain map decides stops once it has learned from a rollout's own drags; one
    // taught the homes drops at them (the first taught them, the second not).
    for (set, learned) in [(&out, false), (&dagger, true)] {
        let r = tmp(if learned { "collect-gain" } else { "collect-nogain" });
        let cfg = TrainConfig {
            model: ModelKind::Policy,
            max_epochs: 1,
            batch: 4,
            size: 64,
            teach_homes: !learned,
            ..TrainConfig::default()
        };
        train(&dev, std::slice::from_ref(set), &r, &cfg, false, &mut |_, _| {}, &mut |_, _| {}).unwrap();
        let p = Predictor::load(&r, &dev).unwrap();
        assert_eq!(p.card.gain_learned, learned);
        assert_eq!(p.card.home_reach, (!learned).then_some(cloth_gpu::learn::policy::HOME_REACH));
        let ds = DatasetDir::open(set).unwrap();
        let img = ds.load_image(&ds.samples[0]).unwrap();
        assert_eq!(p.decide(&[&img], 64).unwrap()[0].gain.is_some(), learned);
        std::fs::remove_dir_all(r).ok();
    }
    // A supervisor that sees grabs only particles the camera sees, and says so in the manifest.
    let sees = tmp("collect-sees");
    let opts = eval::collect::CollectOptions { seeing: true, ..collect_opts(1, None, Label::Chosen, false) };
    eval::collect::collect(&ctx, None, &data, &sees, &opts, &mut |_| {}).unwrap();
    let seeing = DatasetDir::open(&sees).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sees.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["collected"]["supervisor_sees"], true);
    let mut acted = 0;
    for (st, row) in seeing.states.iter().zip(&seeing.samples).filter(|(st, _)| !st.stop) {
        let (k, cloth) = (st.source_id as usize, start.cloth(st.source_id as usize));
        let seen =
            eval::supervisor::seen_in_image(smoother.material(k), cloth, &row.camera, seeing.size, &start.aux[k]);
        let p = (0..cloth.len())
            .find(|&p| (cloth[p][0] - row.grab_m[0]).abs() < 1e-6 && (cloth[p][1] - row.grab_m[1]).abs() < 1e-6);
        assert!(seen[p.expect("a grab is a particle's place")], "state {}: grabs what the camera does not see", st.id);
        acted += 1;
    }
    assert!(acted > 0);
    std::fs::remove_dir_all(sees).ok();
    let homes = TrainConfig { model: ModelKind::Policy, max_epochs: 1, teach_homes: true, ..TrainConfig::default() };
    let e = train(
        &dev,
        std::slice::from_ref(&data),
        &tmp("collect-nohomes"),
        &homes,
        false,
        &mut |_, _| {},
        &mut |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no home maps"), "a generated set has none: {e}");
    assert!(again(&out, true).is_ok(), "--force replaces an earlier collect run");
    let name = out.file_name().unwrap().to_string_lossy().to_string();
    for left in ["partial", "old"] {
        assert!(!out.with_file_name(format!(".{name}.{left}")).exists(), "no .{left} folder stays behind");
    }
    for d in [data, out, dagger, run] {
        std::fs::remove_dir_all(d).ok();
    }
}
