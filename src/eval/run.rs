//! The `evaluate` and `smooth` commands: a trained run judged on a test set (Burn's side of eval).

use super::report;
use super::smooth::{self, Policy, PolicyReport, Smoother};
use crate::dataset::DatasetDir;
use crate::episode::Episode;
use crate::episode::Stepper;
use crate::infra::gpu_context::GpuContext;
use crate::infra::io::write_atomic;
use crate::infra::plot::Canvas;
use crate::infra::progress::{Progress, ProgressFn};
use crate::learn::inference::Predictor;
use crate::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// `cloth-gpu evaluate`: predicts every test image (with its depth image for a policy that sees
/// depth), writes the report into `out`.
pub fn evaluate(predictor: &Predictor, test_dir: &Path, out: &Path, overlays: usize) -> Result<report::EvalReport> {
    let test = DatasetDir::open(test_dir)?;
    let images: Vec<Vec<u8>> = test.samples.iter().map(|s| test.load_image(s)).collect::<Result<_>>()?;
    let with_depth = if smooth::needs_depth(Some(predictor)) {
        Some(crate::learn::data::with_depth(test_dir, &test, &images)?)
    } else {
        None
    };
    let refs: Vec<&[u8]> = with_depth.as_ref().unwrap_or(&images).iter().map(|i| i.as_slice()).collect();
    let pred = predictor.predict_px(&refs, test.size)?;
    let baseline = predictor.card.train_mean.map(|v| v * test.size as f32);
    let rep = report::build(&test, &pred, baseline, predictor.card.epoch);
    report::write(out, &test, &images, &pred, &rep, overlays)?;
    Ok(rep)
}

/// What `cloth-gpu smooth` writes to `smooth.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SmoothReport {
    pub samples: usize,
    pub steps: usize,
    /// Re-simulated samples whose re-rendered image equals the dataset's byte for byte.
    pub replay_identical: usize,
    pub policies: Vec<PolicyReport>,
}

/// `cloth-gpu smooth`: every policy on the first `count` test cloths (all when `None`), `steps`
/// predict-and-act rounds each; report, before/after sheet and `smooth.md` into `out`.
/// `progress` counts cloth episodes: every test cloth re-simulated, then once per acting policy
/// and step.
/// How `smooth` runs: steps per cloth, how many test cloths (all when `None`), the stepper, and
/// which policies (empty: every one it can, the model's when there is one).
#[derive(Clone, Debug)]
pub struct SmoothOptions {
    pub steps: usize,
    pub count: Option<usize>,
    pub stepper: Stepper,
    pub policies: Vec<Policy>,
}

impl SmoothOptions {
    /// The policies to run, in [`Policy::ALL`]'s order, each once; the model only with one.
    pub fn order(&self, has_model: bool) -> Result<Vec<Policy>> {
        if self.policies.contains(&Policy::Model) && !has_model {
            return Err(Error::Config("--policies names the model but no --model was given".into()));
        }
        Ok(Policy::ALL
            .into_iter()
            .filter(
                |p| if self.policies.is_empty() { *p != Policy::Model || has_model } else { self.policies.contains(p) },
            )
            .collect())
    }
}

/// The dataset in `dir` with its first `count` samples only (at least one; all when `None`).
pub(crate) fn first_cloths(dir: &Path, count: Option<usize>) -> Result<DatasetDir> {
    let mut set = DatasetDir::open(dir)?;
    if let Some(c) = count {
        set.samples.truncate(c.max(1));
    }
    Ok(set)
}

pub fn smooth(
    ctx: &GpuContext,
    predictor: Option<&Predictor>,
    test_dir: &Path,
    out: &Path,
    opts: &SmoothOptions,
    progress: &mut ProgressFn,
) -> Result<SmoothReport> {
    let (steps, count, stepper) = (opts.steps, opts.count, opts.stepper);
    if steps == 0 {
        return Err(Error::Config("--steps must be at least 1".into()));
    }
    let order = opts.order(predictor.is_some())?;
    let test = first_cloths(test_dir, count)?;
    let mut model = smooth::model_policy(predictor, &test)?;
    let mut smoother = Smoother::with_depth(ctx, &test, stepper, smooth::needs_depth(predictor))?;
    // Made once the inputs are accepted: a refused run leaves no empty report folder behind.
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let n = test.samples.len() as u64;
    let acting = order.iter().filter(|p| **p != Policy::Nothing).count() as u64;
    let episodes = 1 + acting * steps as u64;
    let total = n * episodes;
    let mut episodes_done = 0u64;
    let report = |done: u64, f: f64, what: &str, progress: &mut ProgressFn| {
        progress(&Progress { done: (done as f64 + f) * n as f64, total, detail: what.to_string() })
    };
    let start = smoother.replay(&mut |f| report(0, f, "re-simulating the test cloths", progress))?;
    episodes_done += 1;
    let identical = smooth::replay_identical(&test, &start)?;
    let size = test.size;
    let ids: Vec<u64> = test.samples.iter().map(|s| s.id).collect();
    let push_held: Vec<bool> =
        test.samples.iter().map(|s| s.corner_error <= crate::dataset::labels::CORNER_ERROR_LIMIT).collect();
    let mut policies = Vec::new();
    let mut finals: Vec<(Policy, Episode)> = Vec::new();
    for policy in order {
        let mut states = vec![start.clone()];
        for step in 0..steps {
            if policy == Policy::Nothing {
                states.push(start.clone());
                continue;
            }
            let what = format!("{policy:?}: step {}/{steps}", step + 1);
            let now = states.last().expect("a state");
            let weighing = format!("{what}, weighing its candidates");
            let motions = smoother
                .motions(policy, step, now, &mut model, &mut |f| report(episodes_done, f, &weighing, progress))?;
            let next = smoother.step(now, &motions, &mut |f| report(episodes_done, f, &what, progress))?;
            episodes_done += 1;
            states.push(next);
        }
        policies.push(PolicyReport::from_states(policy, &ids, &push_held, smoother.scenes(), &states));
        finals.push((policy, states.pop().expect("a state")));
    }
    let report = SmoothReport { samples: ids.len(), steps, replay_identical: identical, policies };
    write_atomic(
        &out.join("smooth.json"),
        serde_json::to_string_pretty(&report).expect("report serialises").as_bytes(),
    )?;
    // Before/after sheet: first row before, then one row per acting policy, 8 cloths wide.
    let cols = ids.len().min(8);
    let mut tiles: Vec<Canvas> =
        start.images.iter().take(cols).map(|i| Canvas::from_rgb(i.clone(), size, size)).collect();
    for (policy, b) in &finals {
        if *policy != Policy::Nothing {
            tiles.extend(b.images.iter().take(cols).map(|i| Canvas::from_rgb(i.clone(), size, size)));
        }
    }
    crate::infra::plot::tile(&tiles, cols).save(&out.join("smooth_sheet.png"))?;
    // Mean coverage after each step, a line per policy.
    let colours = [
        crate::infra::plot::BLUE,
        crate::infra::plot::ORANGE,
        crate::infra::plot::GREEN,
        crate::infra::plot::RED,
        crate::infra::plot::GREY,
    ];
    let names: Vec<String> = report.policies.iter().map(|p| format!("{:?}", p.policy)).collect();
    let series: Vec<crate::infra::plot::Series> = report
        .policies
        .iter()
        .zip(&names)
        .zip(colours.iter().cycle())
        .map(|((p, name), c)| {
            (name.as_str(), p.mean_coverage.iter().enumerate().map(|(k, v)| (k as f32, *v)).collect(), *c)
        })
        .collect();
    crate::infra::plot::line_chart("Mean coverage after each step", "step", "coverage", &series, false)?
        .save(&out.join("coverage.png"))?;
    write_atomic(&out.join("smooth.md"), smooth_markdown(&report, &finals).as_bytes())?;
    Ok(report)
}

fn smooth_markdown(r: &SmoothReport, finals: &[(Policy, Episode)]) -> String {
    let mut md = format!(
        "# Closed-loop smoothing: {} test cloths, {} step(s)\n\n{} of {} re-simulated cloths rendered to exactly their dataset image.\n\n",
        r.samples, r.steps, r.replay_identical, r.samples
    );
    md.push_str("| policy | coverage before | coverage after | corner error before (mm) | after (mm) | normalised improvement | success (coverage ≥ 0.95) | at ≥ 0.92 | steps to success | pushes that held: coverage after | success |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for p in &r.policies {
        let last = p.mean_coverage.len() - 1;
        md.push_str(&format!(
            "| {:?} | {:.3} | {:.3} | {:.1} | {:.1} | {:.2} (over {}) | {:.0}% | {:.0}% | {} | {:.3} (of {}) | {:.0}% |\n",
            p.policy,
            p.mean_coverage[0],
            p.mean_coverage[last],
            p.mean_corner_error_mm[0],
            p.mean_corner_error_mm[last],
            p.mean_improvement,
            p.crumpled,
            100.0 * p.success_rate,
            100.0 * p.success_rate_092,
            p.mean_steps_to_success.map_or("–".to_string(), |v| format!("{v:.2}")),
            p.push_held.mean_coverage_after,
            p.push_held.samples,
            100.0 * p.push_held.success_rate
        ));
    }
    md.push_str("\nCoverage: area of the cloth seen from above over the flat cloth's area. Normalised improvement (cov − cov₀)/(1 − cov₀), averaged over the cloths with cov₀ ≤ 0.98. *Pushes that held*: cloths whose corner ended within 1 cm of where the push should have left it; the others (mostly short pushes) sprang back after the push. The labels follow the pressed material either way.\n");
    let rows: Vec<String> = finals.iter().filter(|f| f.0 != Policy::Nothing).map(|f| format!("{:?}", f.0)).collect();
    md.push_str(&format!(
        "\n![before and after](smooth_sheet.png)\n\nRows: before, then after {}.\n",
        rows.join(", then after ")
    ));
    md.push_str("\n![mean coverage after each step](coverage.png)\n");
    md
}
