//! Closing the loop on tiny data (lavapipe): re-simulated test cloths match their images, the oracle
//! smooths them, doing nothing changes nothing, and every reported number matches the files.

mod common;
use cloth_gpu::config::Config;
use cloth_gpu::dataset::{self, GenerateSpec};
use cloth_gpu::episode::Stepper;
use cloth_gpu::eval::{self, coverage::coverage};
use common::tmp;

#[test]
fn the_oracle_smooths_and_doing_nothing_does_not() {
    let ctx = common::ctx();
    let data = tmp("data");
    let mut config = Config::default();
    config.render.size = 64;
    config.render.supersample = 1;
    let spec = GenerateSpec { stepper: Stepper::Gpu, ..GenerateSpec::new(config, 5, 8) };
    dataset::generate(&ctx, &spec, &data, &mut |_| {}).unwrap();
    let out = tmp("out");
    let r = eval::smooth(
        &ctx,
        None,
        &data,
        &out,
        &eval::SmoothOptions { steps: 2, count: None, stepper: Stepper::Gpu, policies: vec![] },
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(r.policies[0].mean_coverage.len(), 3, "before, after step 1, after step 2");
    assert_eq!(r.replay_identical, 8, "every re-simulated cloth renders to its dataset image");
    let by = |name: &str| r.policies.iter().find(|p| format!("{:?}", p.policy) == name).unwrap();
    let (oracle, supervisor, nothing) = (by("Oracle"), by("Supervisor"), by("Nothing"));
    assert!(
        nothing.mean_coverage.iter().all(|c| *c == nothing.mean_coverage[0]),
        "doing nothing leaves coverage where it was"
    );
    // Where the labels show the corner (the others sprang back flat after a short push), the
    // oracle's motion restores the cloth.
    let ok = &oracle.push_held;
    assert!(ok.samples >= 4, "{ok:?}");
    assert!(ok.mean_coverage_before < 0.95, "the pushes crumpled the cloths: {ok:?}");
    assert!(ok.mean_coverage_after > 0.95, "the oracle restores coverage close to 1: {ok:?} {:?}", oracle.per_sample);
    assert!(oracle.mean_corner_error_mm[2] < 0.5 * oracle.mean_corner_error_mm[0], "{:?}", oracle.mean_corner_error_mm);
    assert_eq!(nothing.push_held.mean_coverage_after, ok.mean_coverage_before);
    // The supervisor, reading only the simulator's state, smooths too.
    let last = supervisor.mean_coverage.len() - 1;
    assert!(
        supervisor.mean_coverage[last] > supervisor.mean_coverage[0] + 0.25 * (1.0 - supervisor.mean_coverage[0]),
        "{:?}",
        supervisor.mean_coverage
    );
    assert!(
        supervisor.mean_corner_error_mm[last] < 0.5 * supervisor.mean_corner_error_mm[0],
        "{:?}",
        supervisor.mean_corner_error_mm
    );
    // smooth.json says what the per-sample numbers say.
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("smooth.json")).unwrap()).unwrap();
    for p in json["policies"].as_array().unwrap() {
        let per = p["per_sample"].as_array().unwrap();
        let mean_after = per.iter().map(|s| s[2].as_f64().unwrap()).sum::<f64>() / per.len() as f64;
        let mean_before = per.iter().map(|s| s[1].as_f64().unwrap()).sum::<f64>() / per.len() as f64;
        let cov = p["mean_coverage"].as_array().unwrap();
        assert!((cov[0].as_f64().unwrap() - mean_before).abs() < 1e-5);
        assert!((cov[cov.len() - 1].as_f64().unwrap() - mean_after).abs() < 1e-5);
        let success = per.iter().filter(|s| s[2].as_f64().unwrap() >= 0.95).count() as f64 / per.len() as f64;
        assert!((p["success_rate"].as_f64().unwrap() - success).abs() < 1e-6);
        let gym = per.iter().filter(|s| s[2].as_f64().unwrap() >= 0.92).count() as f64 / per.len() as f64;
        assert!((p["success_rate_092"].as_f64().unwrap() - gym).abs() < 1e-6);
    }
    assert!(
        out.join("smooth_sheet.png").exists() && out.join("smooth.md").exists() && out.join("coverage.png").exists()
    );
    // The flat cloth's coverage is 1 (the definition's fixed point).
    let flat = cloth_gpu::sim::initial_positions(&spec.config.sim.reference_batch(3, 0..1).1[0]);
    assert!((coverage(&spec.config.sim.material, &flat) - 1.0).abs() < 1e-3);
    std::fs::remove_dir_all(&data).ok();
    std::fs::remove_dir_all(&out).ok();
}

/// The supervisor simulates only the cloths it is asked to weigh (`collect` does not weigh a cloth
/// left alone twice), and what it finds for a cloth does not depend on the others weighed with
/// it, so the outcomes `collect` keeps are those weighing again would give.
#[test]
fn the_supervisor_weighs_the_cloths_asked_for_and_each_alike_in_any_company() {
    use cloth_gpu::dataset::DatasetDir;
    use cloth_gpu::eval::smooth::{Smoother, SUCCESS_COVERAGE};
    let ctx = common::ctx();
    let data = tmp("weigh-data");
    let mut config = Config { pushes: 2, ..Config::default() };
    config.render.size = 64;
    config.render.supersample = 1;
    let spec = GenerateSpec { stepper: Stepper::Cpu, ..GenerateSpec::new(config, 7, 3) };
    dataset::generate(&ctx, &spec, &data, &mut |_| {}).unwrap();
    let source = DatasetDir::open(&data).unwrap();
    let mut smoother = Smoother::new(&ctx, &source, Stepper::Cpu).unwrap();
    let start = smoother.replay(&mut |_| {}).unwrap();
    let below: Vec<bool> = (0..3).map(|k| coverage(smoother.material(k), start.cloth(k)) < SUCCESS_COVERAGE).collect();
    let asked = below.iter().position(|&b| b).expect("a crumpled cloth below success");
    let all = smoother.weigh(&start, &[true; 3], &mut |_| {}).unwrap();
    let one = smoother.weigh(&start, &[asked == 0, asked == 1, asked == 2], &mut |_| {}).unwrap();
    for k in 0..3 {
        assert_eq!(all[k].outcomes.is_empty(), !below[k], "cloth {k}: only a cloth below success has candidates");
        assert_eq!(one[k].before, all[k].before);
        if k == asked {
            assert_eq!(one[k], all[k], "a cloth's outcomes alone are those it had beside the others");
        } else {
            assert!(one[k].outcomes.is_empty(), "cloth {k} was not asked for: {:?}", one[k]);
        }
    }
    std::fs::remove_dir_all(data).unwrap();
}
