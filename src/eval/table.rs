//! `cloth-gpu evaluate` over several models and named test sets: each pair's report in
//! `out/MODEL/SET/`, and one table of mean errors beside the training-mean baseline
//! (`table.md`, `table.json`).

use super::evaluate;
use crate::infra::io::write_atomic;
use crate::learn::inference::Predictor;
use crate::Result;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A name and what it names: `NAME=PATH`, or a bare `PATH` named by its last component.
pub fn named(arg: &str) -> (String, PathBuf) {
    match arg.split_once('=') {
        Some((name, path)) if !name.is_empty() && !name.contains('/') => (name.to_string(), PathBuf::from(path)),
        _ => {
            let p = PathBuf::from(arg);
            let name = p.file_name().map_or_else(|| arg.to_string(), |n| n.to_string_lossy().to_string());
            (name, p)
        }
    }
}

/// One model on one test set: mean errors, px and mm, and the baseline's.
#[derive(Clone, Debug, Serialize)]
pub struct TableRow {
    pub model: String,
    pub test_set: String,
    pub samples: usize,
    pub grab_px: f32,
    pub grab_mm: f32,
    pub drop_px: f32,
    pub drop_mm: f32,
    pub baseline_grab_px: f32,
    pub baseline_grab_mm: f32,
    pub baseline_drop_px: f32,
    pub baseline_drop_mm: f32,
}

/// Every model on every test set, reports under `out/MODEL/SET/`, the table in `out`.
pub fn evaluate_table(
    models: &[(String, Predictor)],
    sets: &[(String, PathBuf)],
    out: &Path,
    overlays: usize,
) -> Result<Vec<TableRow>> {
    let mut rows = Vec::new();
    for (model, predictor) in models {
        for (set, dir) in sets {
            let r = evaluate(predictor, dir, &out.join(model).join(set), overlays)?;
            rows.push(TableRow {
                model: model.clone(),
                test_set: set.clone(),
                samples: r.samples,
                grab_px: r.grab.px.mean,
                grab_mm: r.grab.mm.mean,
                drop_px: r.drop.px.mean,
                drop_mm: r.drop.mm.mean,
                baseline_grab_px: r.grab.baseline_px.mean,
                baseline_grab_mm: r.grab.baseline_mm.mean,
                baseline_drop_px: r.drop.baseline_px.mean,
                baseline_drop_mm: r.drop.baseline_mm.mean,
            });
        }
    }
    write_atomic(&out.join("table.json"), serde_json::to_string_pretty(&rows).expect("rows serialise").as_bytes())?;
    write_atomic(&out.join("table.md"), markdown(&rows).as_bytes())?;
    Ok(rows)
}

/// The table as Markdown: mean error in px (mm), the baseline beside each.
pub fn markdown(rows: &[TableRow]) -> String {
    let mut s = String::from("| model | test set | samples | grab px (mm) | drop px (mm) | baseline grab px (mm) | baseline drop px (mm) |\n|---|---|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} ({:.2}) | {:.2} ({:.2}) | {:.2} ({:.2}) | {:.2} ({:.2}) |\n",
            r.model,
            r.test_set,
            r.samples,
            r.grab_px,
            r.grab_mm,
            r.drop_px,
            r.drop_mm,
            r.baseline_grab_px,
            r.baseline_grab_mm,
            r.baseline_drop_px,
            r.baseline_drop_mm
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_are_named_by_flag_or_folder() {
        assert_eq!(named("heldout=data/t3"), ("heldout".to_string(), PathBuf::from("data/t3")));
        assert_eq!(named("data/test-random"), ("test-random".to_string(), PathBuf::from("data/test-random")));
        assert_eq!(named("a/b=c"), ("b=c".to_string(), PathBuf::from("a/b=c")));
    }
}
