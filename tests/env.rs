//! The batched smoothing env (what the Python vector env wraps): its first episode is `generate`'s
//! sample, actions are refused without a trace, episodes end and restart as documented, and the
//! supervisor's actions never lower coverage.

mod common;
use cloth_gpu::config::{Config, Preset};
use cloth_gpu::dataset::{self, GenerateSpec, Output};
use cloth_gpu::env::{EnvAction, EnvSpec, SmoothingEnv};
use cloth_gpu::episode::Stepper;
use common::{ctx, tmp};

fn spec(pushes: u32, size: u32, max_steps: u32, aux: bool) -> EnvSpec {
    EnvSpec {
        config: Config::default(),
        preset: Some(Preset::Paper),
        shading: None,
        pushes: Some(pushes),
        size: Some(size),
        aux,
        max_steps,
        success_coverage: 0.95,
        stepper: Stepper::Cpu,
    }
}

/// A drag of 2 cm-ish across the image's middle: it moves any cloth under it.
const DRAG: EnvAction = [0.45, 0.45, 0.6, 0.6, 0.0];

#[test]
fn env_i_after_reset_is_sample_i_of_generate() {
    let ctx = ctx();
    let dir = tmp("env-generate");
    let env_spec = spec(2, 32, 5, true);
    let config = env_spec.resolved().unwrap();
    let gen = GenerateSpec {
        stepper: Stepper::Cpu,
        outputs: vec![Output::Rgb, Output::Depth, Output::Mask],
        ..GenerateSpec::new(config, 11, 3)
    };
    dataset::generate(&ctx, &gen, &dir, &mut |_| {}).unwrap();
    let mut env = SmoothingEnv::new(&ctx, env_spec, 3).unwrap();
    env.reset(11).unwrap();
    let (rgb, depth, mask) = (env.rgb().unwrap(), env.depth().unwrap(), env.mask().unwrap());
    let px = 32 * 32;
    for i in 0..3 {
        let file = |o: Output| dir.join(o.file(i as u64));
        let (png_rgb, _) = dataset::decode_png(&file(Output::Rgb)).unwrap();
        assert!(png_rgb == rgb[i * px * 3..(i + 1) * px * 3], "env {i}'s image is not sample {i}'s");
        let (d, _, _) = dataset::outputs::decode(&file(Output::Depth)).unwrap();
        for (a, b) in d.iter().zip(&depth[i * px..(i + 1) * px]) {
            assert!((*a as f64 * dataset::outputs::DEPTH_UNIT_M - *b as f64).abs() <= 0.6e-4, "depth {a} vs {b} m");
        }
        let (m, _, _) = dataset::outputs::decode(&file(Output::Mask)).unwrap();
        assert!(m.iter().map(|&v| u8::from(v > 0)).eq(mask[i * px..(i + 1) * px].iter().copied()));
    }
    assert_eq!(env.sample_ids(), &[0, 1, 2]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_refused_batch_changes_nothing_and_episodes_restart_at_the_next_step() {
    let ctx = ctx();
    let mut env = SmoothingEnv::new(&ctx, spec(1, 24, 1, false), 2).unwrap();
    assert!(env.step(&[DRAG; 2]).is_err(), "stepping before reset is refused");
    env.reset(5).unwrap();
    let (rgb, cov) = (env.rgb().unwrap(), env.coverage().to_vec());
    let nan = [f32::NAN, 0.5, 0.5, 0.5, 0.0];
    let outside = [0.5, 1.5, 0.5, 0.5, 0.0];
    let too_high = [0.5, 0.5, 0.6, 0.6, 1.0];
    for bad in [vec![DRAG, nan], vec![outside, DRAG], vec![DRAG, too_high], vec![DRAG]] {
        let e = env.step(&bad).unwrap_err();
        assert!(e.is_input() || matches!(e, cloth_gpu::Error::InvalidArgument(_)), "{e}");
        assert!(
            env.rgb().unwrap() == rgb && env.coverage() == cov && env.steps() == [0, 0],
            "{bad:?} changed the envs"
        );
    }
    // max_steps = 1: every episode ends after one step (terminated or truncated) ...
    let out = env.step(&[DRAG; 2]).unwrap();
    assert!(out.terminated.iter().zip(&out.truncated).all(|(a, b)| a ^ b), "{out:?}");
    assert_eq!(out.reset, [false, false]);
    for ((r, now), was) in out.reward.iter().zip(env.coverage()).zip(&cov) {
        assert!((r - (now - was)).abs() < 1e-6, "reward is the coverage gain");
    }
    assert_eq!(env.steps(), &[1, 1]);
    // ... and the next step ignores the action and starts each env's next sample of the seed.
    let out = env.step(&[DRAG; 2]).unwrap();
    assert_eq!((out.reset, out.reward), (vec![true, true], vec![0.0, 0.0]));
    assert_eq!((out.terminated, out.truncated), (vec![false, false], vec![false, false]));
    assert_eq!((env.sample_ids(), env.steps()), (&[2u64, 3][..], &[0u32, 0][..]));
    let mut wide = SmoothingEnv::new(&ctx, spec(1, 24, 1, false), 4).unwrap();
    wide.reset(5).unwrap();
    let px = 24 * 24 * 3;
    assert!(env.rgb().unwrap() == wide.rgb().unwrap()[2 * px..], "the next episodes are samples 2 and 3");
}

#[test]
fn the_supervisors_actions_never_lower_coverage_and_a_stay_changes_nothing() {
    let ctx = ctx();
    let mut env = SmoothingEnv::new(&ctx, spec(2, 24, 5, false), 3).unwrap();
    env.reset(3).unwrap();
    let before = env.coverage().to_vec();
    let rgb = env.rgb().unwrap();
    let expert = env.expert_actions().unwrap();
    assert!(expert.iter().flatten().all(|v| v.is_finite()));
    env.check_actions(&expert).unwrap();
    let out = env.step(&expert).unwrap();
    for (k, (r, was)) in out.reward.iter().zip(&before).enumerate() {
        assert!(*r >= 0.0, "env {k}: the supervisor lowered coverage {was} by {r}");
    }
    assert!(out.reward.iter().any(|r| *r > 0.0), "the supervisor smoothed none of {before:?}");
    // A stay (grab = drop) leaves the cloth and its image as they were.
    let mut same = SmoothingEnv::new(&ctx, spec(2, 24, 5, false), 3).unwrap();
    same.reset(3).unwrap();
    let out = same.step(&[[0.3, 0.3, 0.3, 0.3, 0.0]; 3]).unwrap();
    assert_eq!(out.reward, [0.0; 3]);
    assert!(same.rgb().unwrap() == rgb);
}
