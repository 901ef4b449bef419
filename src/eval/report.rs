//! `cloth-gpu evaluate`: the reference's error table (mean, median, min, max Euclidean error of grab
//! and drop, px) and the same on the table in mm, each beside the trivial baseline of always
//! predicting the training set's mean point; a violin plot (Fig. 5); overlays of test images with
//! target crosses and predicted dots (Figs. 1 and 4); `report.json` and `report.md`.

use crate::dataset::preview::mark_targets;
use crate::dataset::{DatasetDir, Sample};
use crate::infra::io::write_atomic;
use crate::infra::plot::{quantile, tile, violin, Canvas, BLUE, ORANGE};
use crate::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// Predicted grab dot and drop dot colours (targets are crosses: orange grab, yellow drop).
pub const PRED_GRAB_COLOUR: [u8; 3] = [200, 0, 200];
pub const PRED_DROP_COLOUR: [u8; 3] = [0, 160, 255];

/// Summary of a list of errors.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Stats {
    pub mean: f32,
    pub median: f32,
    pub min: f32,
    pub max: f32,
}

impl Stats {
    pub fn of(values: &[f32]) -> Self {
        let mut v = values.to_vec();
        v.sort_by(f32::total_cmp);
        let mean = v.iter().sum::<f32>() / v.len().max(1) as f32;
        Self {
            mean,
            median: quantile(&v, 0.5),
            min: v.first().copied().unwrap_or(f32::NAN),
            max: v.last().copied().unwrap_or(f32::NAN),
        }
    }
}

/// One point's errors: the model and the mean baseline, in px and mm.
#[derive(Clone, Debug, Serialize)]
pub struct PointReport {
    pub px: Stats,
    pub mm: Stats,
    pub baseline_px: Stats,
    pub baseline_mm: Stats,
}

#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub samples: usize,
    pub image_size: u32,
    pub model_epoch: usize,
    pub grab: PointReport,
    pub drop: PointReport,
    /// The reference's published figures, px (its framing is unknown: compare via the baselines).
    pub reference_px: serde_json::Value,
    /// Per-sample errors, px: (id, grab, drop).
    pub per_sample_px: Vec<(u64, f32, f32)>,
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Builds the report from predictions in px (`[grab_u, grab_v, drop_u, drop_v]` per sample) and
/// the baseline's single prediction in px.
pub fn build(test: &DatasetDir, pred_px: &[[f32; 4]], baseline_px: [f32; 4], model_epoch: usize) -> EvalReport {
    // `at` picks grab (0) or drop (2) out of a [u, v, u, v] prediction, and the target with it.
    let target = |s: &Sample, at: usize| if at == 0 { (s.grab_px, s.grab_m) } else { (s.drop_px, s.drop_m) };
    let point = |at: usize| {
        let errors = |p: &dyn Fn(usize) -> [f32; 2]| -> (Vec<f32>, Vec<f32>) {
            test.samples
                .iter()
                .enumerate()
                .map(|(k, s)| {
                    let (px, m) = target(s, at);
                    (dist(p(k), px), 1e3 * dist(test.table_point(s, p(k)), m))
                })
                .unzip()
        };
        let (px, mm) = errors(&|k| [pred_px[k][at], pred_px[k][at + 1]]);
        let (bpx, bmm) = errors(&|_| [baseline_px[at], baseline_px[at + 1]]);
        (
            PointReport {
                px: Stats::of(&px),
                mm: Stats::of(&mm),
                baseline_px: Stats::of(&bpx),
                baseline_mm: Stats::of(&bmm),
            },
            px,
        )
    };
    let (grab, grab_px) = point(0);
    let (drop, drop_px) = point(2);
    let per: Vec<(u64, f32, f32)> =
        test.samples.iter().zip(grab_px.into_iter().zip(drop_px)).map(|(s, (g, d))| (s.id, g, d)).collect();
    EvalReport {
        samples: per.len(),
        image_size: test.size,
        model_epoch,
        grab,
        drop,
        reference_px: serde_json::json!({"grab": {"mean": 5.43, "median": 4.77, "min": 0.14, "max": 15.22}, "drop": {"mean": 7.08, "median": 6.97, "min": 0.66, "max": 21.24}, "test_images": 200}),
        per_sample_px: per,
    }
}

/// An image with its target crosses and predicted dots.
pub fn overlay(rgb: &[u8], size: u32, s: &Sample, pred: [f32; 4]) -> Canvas {
    let mut img = rgb.to_vec();
    mark_targets(&mut img, size, s.grab_px, s.drop_px);
    let mut c = Canvas::from_rgb(img, size, size);
    let d = (size / 40).max(4);
    c.dot((pred[0], pred[1]), d, PRED_GRAB_COLOUR);
    c.dot((pred[2], pred[3]), d, PRED_DROP_COLOUR);
    c
}

fn row(name: &str, s: &Stats, b: &Stats) -> String {
    format!(
        "| {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
        s.mean, s.median, s.min, s.max, b.mean, b.median
    )
}

/// Writes `report.json`, `errors_violin.png`, `overlays.png` and `report.md` into `out`.
pub fn write(
    out: &Path,
    test: &DatasetDir,
    images: &[Vec<u8>],
    pred_px: &[[f32; 4]],
    report: &EvalReport,
    overlays: usize,
) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_atomic(
        &out.join("report.json"),
        serde_json::to_string_pretty(report).expect("report serialises").as_bytes(),
    )?;
    let g: Vec<f32> = report.per_sample_px.iter().map(|r| r.1).collect();
    let d: Vec<f32> = report.per_sample_px.iter().map(|r| r.2).collect();
    let marks =
        [(0, report.drop.baseline_px.mean, "mean baseline"), (1, report.grab.baseline_px.mean, "mean baseline")];
    violin("Prediction error (px) on the test set", "error, px", &[("drop", d, BLUE), ("grab", g, ORANGE)], &marks)?
        .save(&out.join("errors_violin.png"))?;
    let tiles: Vec<Canvas> = test
        .samples
        .iter()
        .zip(images)
        .zip(pred_px)
        .take(overlays)
        .map(|((s, img), p)| overlay(img, test.size, s, *p))
        .collect();
    if !tiles.is_empty() {
        tile(&tiles, 4).save(&out.join("overlays.png"))?;
    }
    let mut md = String::new();
    md.push_str(&format!(
        "# Evaluation: {} test images at {}×{} px (model from epoch {})\n\n",
        report.samples, report.image_size, report.image_size, report.model_epoch
    ));
    md.push_str("Euclidean error between predicted and target points. *Baseline*: always predicting the training set's mean point.\n\n");
    md.push_str(
        "| point | mean | median | min | max | baseline mean | baseline median |\n|---|---|---|---|---|---|---|\n",
    );
    md.push_str(&row("grab, px", &report.grab.px, &report.grab.baseline_px));
    md.push_str(&row("drop, px", &report.drop.px, &report.drop.baseline_px));
    md.push_str(&row("grab, mm", &report.grab.mm, &report.grab.baseline_mm));
    md.push_str(&row("drop, mm", &report.drop.mm, &report.drop.baseline_mm));
    md.push_str("\nThe reference (its own framing, 200 test images): grab mean 5.43 / median 4.77 / min 0.14 / max 15.22 px; drop 7.08 / 6.97 / 0.66 / 21.24 px. It gave no baseline.\n\n");
    md.push_str("![errors](errors_violin.png)\n\nDots: every test sample; violin: density; box: quartiles with the median in red; whiskers: 1.5 IQR; dashed: the mean baseline.\n\n");
    if !tiles.is_empty() {
        md.push_str("![overlays](overlays.png)\n\nTargets as crosses (orange grab, yellow drop), predictions as dots (magenta grab, blue drop).\n");
    }
    write_atomic(&out.join("report.md"), md.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_match_their_values() {
        let s = Stats::of(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.min, s.max), (1.0, 10.0));
        assert!((s.mean - 4.0).abs() < 1e-6 && (s.median - 2.5).abs() < 1e-6);
    }
}
