//! `cloth-gpu collect`: imitation data for smoothing from any state. A policy is rolled out on a
//! dataset's crumpled cloths for a few steps: the supervisor's own motions, or a trained model's
//! (DAgger: the states the model itself reaches). Every state not yet smoothed is labelled with
//! the supervisor's motion from it ([`Smoother::motions`]), and written with its image as a
//! dataset that `train` reads; `train --data A --data B` learns from several such sets at once.

use super::coverage::coverage;
use super::smooth::{
    best_actions, grip_particle, model_policy, replay_identical, smoothed, Action, Policy, Smoother, Weighed,
    SUCCESS_COVERAGE,
};
use crate::dataset::manifest::{Collected, ImageFormat, LabelsDoc, Manifest};
use crate::dataset::outputs::{self, Output};
use crate::dataset::{sha256_hex, write_atomic, CollectedState, DatasetDir, LabelRow, WeighedMotion, COLUMNS};
use crate::episode::Stepper;
use crate::infra::gpu_context::GpuContext;
use crate::infra::progress::{Progress, ProgressFn};
use crate::learn::inference::Predictor;
use crate::{Error, Result};
use glam::Vec3;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Which of the supervisor's motions labels a state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Label {
    /// The one it executes: the best of its candidates, judged in the simulator.
    Chosen,
    /// Its first candidate (the visible material farthest from its place, dragged there), which
    /// the state decides without the simulator's judgment.
    First,
}

impl Label {
    /// The name `--label` takes and the manifest records.
    pub fn name(self) -> &'static str {
        match self {
            Label::Chosen => "chosen",
            Label::First => "first",
        }
    }
}

/// What a `collect` run gathered.
#[derive(Clone, Debug, Serialize)]
pub struct CollectSummary {
    /// Cloths rolled out, and by whom.
    pub cloths: usize,
    pub rolled_by: Policy,
    /// Labelled states written (per step, index 0: the crumpled cloths).
    pub states: usize,
    pub per_step: Vec<usize>,
    /// Of the states written, those where the supervisor stops (no candidate raises coverage):
    /// labelled as stops, each state once.
    pub stops: usize,
    /// States below success coverage not written: a state seen again unchanged (a cloth left
    /// alone, by the supervisor or by a policy that stops, stays as it is), or, for a model's rollout labelled `first`, one where the
    /// supervisor has no candidate.
    pub left_alone: usize,
    /// Cloths at coverage ≥ 0.95 after the last step.
    pub smoothed: usize,
    pub seconds: f64,
}

/// How `collect` rolls out and labels.
#[derive(Clone, Copy, Debug)]
pub struct CollectOptions {
    /// Steps of each rollout (at least 1).
    pub steps: usize,
    /// Only the dataset's first cloths; all of them when `None`.
    pub count: Option<usize>,
    pub label: Label,
    pub stepper: Stepper,
    /// Replace an existing dataset at `out`.
    pub force: bool,
    /// The supervisor grabs only material the camera sees ([`Smoother::seeing`]).
    pub seeing: bool,
}

/// Rolls out the model (DAgger) or, without one, the supervisor on the first `count` cloths of
/// the dataset in `data` for `steps` steps, and writes every state the rollout reaches below
/// success coverage, labelled with the supervisor's motion, into `out` (replaced when `force`).
/// Everything is written into a folder beside `out` and renamed at the end: an interrupted run
/// leaves no dataset behind.
pub fn collect(
    ctx: &GpuContext,
    predictor: Option<&Predictor>,
    data: &Path,
    out: &Path,
    opts: &CollectOptions,
    progress: &mut ProgressFn,
) -> Result<CollectSummary> {
    let CollectOptions { steps, count, label, stepper, force, seeing } = *opts;
    let t0 = std::time::Instant::now();
    if steps == 0 {
        return Err(Error::Config("--steps must be at least 1".into()));
    }
    check_replaceable(out, force)?;
    let test = super::first_cloths(data, count)?;
    let mut model = model_policy(predictor, &test)?;
    // Depth is rendered for every state: a policy on rgb+depth learns from it.
    let mut smoother = Smoother::with_depth(ctx, &test, stepper, true)?;
    if seeing {
        smoother = smoother.seeing();
    }
    let rolled_by = if predictor.is_some() { Policy::Model } else { Policy::Supervisor };
    let n = test.samples.len() as u64;
    // Episodes of n cloths: the replay, then per step the supervisor's candidates and the act.
    let total = n * (1 + 2 * steps as u64);
    let report = |done: u64, f: f64, what: &str, progress: &mut ProgressFn| {
        progress(&Progress { done: (done as f64 + f) * n as f64, total, detail: what.to_string() })
    };
    let start = smoother.replay(&mut |f| report(0, f, "re-simulating the cloths", progress))?;
    replay_identical(&test, &start)?;
    let size = test.size;
    let partial = sibling(out, "partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
    }
    // Whatever stops the run before the rename, no partial folder stays behind.
    let mut write = || -> Result<CollectSummary> {
        for d in [Output::Rgb.dir(), Output::Depth.dir(), outputs::HOME_DIR] {
            let d = partial.join(d);
            std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
        }
        let mut rows = Vec::new();
        let mut origins = Vec::new();
        let mut files = BTreeMap::new();
        let (mut per_step, mut left_alone, mut stops) = (Vec::new(), 0, 0);
        // Each cloth's last state written: seen again unchanged (the supervisor or the policy left
        // it alone), it is not written twice.
        let mut written_at: Vec<Option<Vec<[f32; 4]>>> = vec![None; test.samples.len()];
        // What the supervisor found at the previous step, and which cloths that step left as they
        // were (a policy's stop, the supervisor's, or smoothed): those are not simulated again,
        // their outcomes are the same.
        let mut previous: Option<(Vec<Weighed>, Vec<bool>)> = None;
        let mut now = start.clone();
        for step in 0..steps {
            let done = 1 + 2 * step as u64;
            let what = format!("step {}/{steps}: the supervisor weighs its candidates", step + 1);
            // The supervisor's choice is simulated only where it is needed: to label the states
            // (`--label chosen`) or to act (its own rollout). A model's rollout labelled with the
            // first candidate needs no simulating beyond the model's own motions.
            let weighed = if label == Label::Chosen || rolled_by == Policy::Supervisor {
                let unchanged = |k: usize| previous.as_ref().is_some_and(|(_, alone)| alone[k]);
                let wanted: Vec<bool> = (0..test.samples.len()).map(|k| !unchanged(k)).collect();
                let mut w = smoother.weigh(&now, &wanted, &mut |f| report(done, f, &what, progress))?;
                if let Some((before, alone)) = previous.take() {
                    for (k, was) in before.into_iter().enumerate().filter(|&(k, _)| alone[k]) {
                        w[k] = was;
                    }
                }
                Some(w)
            } else {
                None
            };
            let chosen: Option<Vec<Action>> = weighed.as_ref().map(|w| best_actions(w, &now));
            let act = format!("step {}/{steps}: {rolled_by:?} acts", step + 1);
            let motions = match &chosen {
                Some(c) if rolled_by == Policy::Supervisor => c.clone(),
                _ => smoother.motions(rolled_by, step, &now, &mut model, &mut |_| {})?,
            };
            // A policy's own drag from each state written, whose outcome the step measures.
            // (the state's index among those written, its grab and drop pixels)
            type Made = (usize, [f32; 2], [f32; 2]);
            let mut rolled: Vec<Option<Made>> = vec![None; test.samples.len()];
            let mut written = 0;
            for k in 0..test.samples.len() {
                let material = smoother.material(k);
                let cov = coverage(material, now.cloth(k));
                if cov >= SUCCESS_COVERAGE {
                    continue;
                }
                let first = || super::supervisor::candidates(material, now.cloth(k)).first().map(|m| (*m, 0.0, false));
                let labelled = match (&chosen, label) {
                    // No candidate helps: the supervisor stops, and so should a policy.
                    (Some(c), Label::Chosen) if c[k].stays() => Some((c[k].motion, 0.0, true)),
                    (Some(c), _) if c[k].stays() => None,
                    (Some(c), Label::Chosen) => Some((c[k].motion, c[k].lift_m, false)),
                    _ => first(),
                };
                let Some((m, lift_m, stop)) = labelled else {
                    left_alone += 1;
                    continue;
                };
                if written_at[k].as_deref() == Some(now.cloth(k)) {
                    left_alone += 1;
                    continue;
                }
                written_at[k] = Some(now.cloth(k).to_vec());
                stops += stop as usize;
                let id = rows.len() as u64;
                let s = &test.samples[k];
                let mut row = smoother.label_row(k, id, start.cloth(k));
                // The grab is seen at the height of the material it holds; the drop lies on the table.
                // Projected through the camera as the source's row records it, the one `smooth` and
                // `evaluate` unproject through.
                let surface = test.config.sim.material.thickness;
                let pixels = |m: [f32; 4]| {
                    let held = now.cloth(k)[grip_particle(material, now.cloth(k), [m[0], m[1]])];
                    (
                        s.camera.project(Vec3::new(m[0], m[1], held[2]), size),
                        s.camera.project(Vec3::new(m[2], m[3], surface), size),
                    )
                };
                row.grab_m = [m[0], m[1]];
                row.drop_m = [m[2], m[3]];
                (row.grab_px, row.drop_px) = pixels(m);
                let weighed_motions = match (&weighed, label) {
                    (Some(w), Label::Chosen) => w[k]
                        .per_motion()
                        .into_iter()
                        .map(|(a, coverage)| {
                            let (grab_px, drop_px) = pixels(a.motion);
                            WeighedMotion { grab_px, drop_px, lift_m: a.lift_m, coverage }
                        })
                        .collect(),
                    _ => Vec::new(),
                };
                if rolled_by == Policy::Model && !motions[k].stays() {
                    let (grab_px, drop_px) = pixels(motions[k].motion);
                    rolled[k] = Some((origins.len(), grab_px, drop_px));
                }
                let name = LabelRow::image_name(id);
                let png = outputs::encode(Output::Rgb, size, &now.images[k], None)?;
                write_atomic(&partial.join(&name), &png)?;
                files.insert(name, sha256_hex(&png));
                let aux =
                    now.aux.get(k).ok_or_else(|| Error::InvalidArgument("collect renders the aux pass".into()))?;
                let depth = outputs::encode(Output::Depth, size, &now.images[k], Some(aux))?;
                let depth_name = Output::Depth.file(id);
                write_atomic(&partial.join(&depth_name), &depth)?;
                files.insert(depth_name, sha256_hex(&depth));
                let home = outputs::encode_home(size, &homes(material, now.cloth(k), &s.camera, surface, size, aux))?;
                let home_name = outputs::home_file(id);
                write_atomic(&partial.join(&home_name), &home)?;
                files.insert(home_name, sha256_hex(&home));
                rows.push(row.to_csv());
                origins.push(CollectedState {
                    id,
                    source_id: s.id,
                    step,
                    coverage: cov,
                    lift_m,
                    stop,
                    weighed: weighed_motions,
                    rolled: None,
                });
                written += 1;
            }
            per_step.push(written);
            previous = weighed.map(|w| (w, smoother.leaves_alone(&now, &motions)));
            now = smoother.step(&now, &motions, &mut |f| report(done + 1, f, &act, progress))?;
            for (k, r) in rolled.into_iter().enumerate() {
                if let Some((i, grab_px, drop_px)) = r {
                    let coverage = coverage(smoother.material(k), now.cloth(k));
                    origins[i].rolled = Some(WeighedMotion { grab_px, drop_px, lift_m: motions[k].lift_m, coverage });
                }
            }
        }
        if rows.is_empty() {
            return Err(Error::Dataset(format!(
                "{}: every cloth is already smoothed or beyond the supervisor's help; nothing to collect",
                data.display()
            )));
        }
        let labels = format!("{}\n{}\n", COLUMNS.join(","), rows.join("\n"));
        write_atomic(&partial.join("labels.csv"), labels.as_bytes())?;
        files.insert("labels.csv".into(), sha256_hex(labels.as_bytes()));
        let smoothed = (0..test.samples.len()).filter(|&k| smoothed(smoother.material(k), now.cloth(k))).count();
        let summary = CollectSummary {
            cloths: test.samples.len(),
            rolled_by,
            states: rows.len(),
            per_step,
            stops,
            left_alone,
            smoothed,
            seconds: t0.elapsed().as_secs_f64(),
        };
        let labels = LabelsDoc {
            columns: COLUMNS.iter().map(|c| c.to_string()).collect(),
            grab: "the supervisor's grab from the state in the image: the material it drags (seen at that material's height)".into(),
            drop: "where the supervisor drops it, on the table".into(),
            push_sequence: None,
            other_columns: Some("those of the cloth the state was reached from, as generate wrote them (seed and index re-simulate its crumpled start); collected.states names that cloth's id, the step, the state's coverage, the motion's lift, whether the supervisor stops there (then grab = drop) and, labelled chosen, every motion it weighed with its best grasp and that grasp's coverage".into()),
            label_height_m: test.config.sim.material.thickness,
        };
        let card = predictor.map(|p| serde_json::to_value(&p.card).expect("a model card serialises"));
        let manifest = Manifest {
            samples: rows.len(),
            files_sha256: files,
            outputs: Some(
                [
                    (Output::Rgb.dir().to_string(), "RGB8: the state as the camera sees it".to_string()),
                    (
                        Output::Depth.dir().to_string(),
                        format!(
                            "16-bit grey: distance along the optical axis, in units of {} m",
                            outputs::DEPTH_UNIT_M
                        ),
                    ),
                    (
                        outputs::HOME_DIR.to_string(),
                        format!(
                            "16-bit RGB: where the material seen at each cloth pixel belongs (the supervisor's place for it, on the table), R = u and G = v over the image side, {:?} across 0..65535, B = 65535 on the cloth",
                            outputs::HOME_RANGE
                        ),
                    ),
                ]
                .into(),
            ),
            collected: Some(Collected {
                from: data.display().to_string(),
                from_labels_sha256: test.labels_sha256.clone(),
                rolled_by: rolled_by.name().to_string(),
                label: label.name().to_string(),
                model: card,
                steps,
                supervisor_sees: seeing,
                states: origins,
            }),
            ..Manifest::new(&test.config, ImageFormat::rgb_png(size), labels)
        };
        write_atomic(&partial.join("manifest.json"), manifest.to_json().as_bytes())?;
        Ok(summary)
    };
    let summary = write();
    if summary.is_err() {
        std::fs::remove_dir_all(&partial).ok();
    }
    let summary = summary?;
    // An earlier run is set aside, not deleted, until the new one is in its place.
    let old = sibling(out, "old");
    if out.exists() {
        std::fs::rename(out, &old).map_err(|e| Error::io(out, e))?;
    }
    std::fs::rename(&partial, out).map_err(|e| Error::io(out, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
    }
    Ok(summary)
}

/// Per pixel of a state's image (`size`², its aux pass `aux`: depth, u, v, cloth), where the
/// material seen there belongs: its flat-cloth point under the supervisor's fit of the cloth
/// ([`super::supervisor::home_fit`]), projected onto the table (at `surface`, m, where the drops
/// lie), over the image side; `None` off the cloth. A policy's home map learns it.
fn homes(
    material: &crate::cloth::Material,
    cloth_now: &[[f32; 4]],
    camera: &crate::render::Camera,
    surface: f32,
    size: u32,
    aux: &[[f32; 4]],
) -> Vec<Option<[f32; 2]>> {
    let fit = super::supervisor::home_fit(material, cloth_now);
    aux.iter()
        .map(|a| {
            outputs::on_cloth(a).then(|| {
                let home = fit(glam::Vec2::from(material.rest_at_uv([a[1], a[2]])));
                let [u, v] = camera.project(home.extend(surface), size);
                [u / size as f32, v / size as f32]
            })
        })
        .collect()
}

/// A hidden folder beside `out`: `.NAME.partial`, where a run writes before it is renamed to
/// `out`, or `.NAME.old`, where an earlier run waits while it is.
fn sibling(out: &Path, what: &str) -> std::path::PathBuf {
    let name = out.file_name().map_or("collected".into(), |n| n.to_string_lossy().into_owned());
    out.with_file_name(format!(".{name}.{what}"))
}

/// `out` may be written when it does not exist or is empty; with `force`, also when it holds an
/// earlier `collect` run (never another kind of folder).
fn check_replaceable(out: &Path, force: bool) -> Result<()> {
    if !out.exists() {
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        return std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e));
    }
    if !out.is_dir() {
        return Err(Error::Dataset(format!("{} exists and is not a folder", out.display())));
    }
    if std::fs::read_dir(out).map_err(|e| Error::io(out, e))?.next().is_none() {
        return Ok(());
    }
    let collected = DatasetDir::open(out).map(|d| d.collected).unwrap_or(false);
    match (collected, force) {
        (true, true) => Ok(()),
        (true, false) => Err(Error::Dataset(format!(
            "{} holds an earlier collect run; choose another --out or pass --force to replace it",
            out.display()
        ))),
        (false, _) => Err(Error::Dataset(format!(
            "{} is not empty and holds no collect run; choose another --out",
            out.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloth::{self, Material, GRID_N};
    use glam::Vec2;

    /// Aux pixels that see the flat-cloth points `uv` (the depth is not read).
    fn seeing(uv: &[[f32; 2]]) -> Vec<[f32; 4]> {
        uv.iter().map(|&[u, v]| [0.4, u, v, 1.0]).collect()
    }

    /// A flat cloth moved anywhere: the material seen at each pixel belongs where it lies, so
    /// its home is its own point on the moved cloth, in the camera's pixels; the table has none.
    #[test]
    fn the_homes_of_a_flat_cloth_are_where_its_material_lies() {
        let m = Material::default();
        let (rot, shift) = (Vec2::from_angle(0.3), Vec2::new(0.012, -0.008));
        let at = |r: Vec2| rot.rotate(r) + shift;
        let x: Vec<[f32; 4]> = (0..cloth::PARTICLES)
            .map(|p| at(Vec2::from(m.rest_of(p))).extend(m.thickness).extend(1.0).to_array())
            .collect();
        let camera = crate::render::Camera::default();
        let uv = [[0.0, 0.0], [1.0, 0.0], [0.25, 0.75], [0.5, 0.5]];
        let mut aux = seeing(&uv);
        aux.push([0.5, 0.0, 0.0, 0.0]);
        let h = homes(&m, &x, &camera, m.thickness, 64, &aux);
        assert_eq!(h[4], None, "the table has no home");
        for (got, [u, v]) in h.iter().zip(uv) {
            let p = at(Vec2::from(m.rest_at_uv([u, v])));
            let [pu, pv] = camera.project(p.extend(m.thickness), 64);
            let got = got.expect("a cloth pixel has a home");
            assert!(
                (got[0] - pu / 64.0).abs() < 1e-4 && (got[1] - pv / 64.0).abs() < 1e-4,
                "{got:?} against {pu}, {pv}"
            );
        }
    }

    /// A corner folded over onto the cloth: the flap's material (seen where it now lies) belongs
    /// at the corner's place, not where it is seen.
    #[test]
    fn a_folded_corner_is_seen_where_it_lies_and_belongs_at_the_corner() {
        let m = Material::default();
        let mut x = m.flat();
        for j in 0..6 {
            for i in 0..6 - j {
                let [fx, fy] = m.rest_xy(6 - j, 6 - i);
                x[cloth::particle_index(i, j) as usize] = [fx, fy, 0.0035, 1.0];
            }
        }
        let camera = crate::render::Camera::default();
        let corner = 1.0 / (GRID_N - 1) as f32;
        let h = homes(&m, &x, &camera, m.thickness, 128, &seeing(&[[corner, corner]]))[0].unwrap();
        let [pu, pv] = camera.project(Vec2::from(m.rest_xy(1, 1)).extend(m.thickness), 128);
        assert!((h[0] * 128.0 - pu).abs() < 1.0 && (h[1] * 128.0 - pv).abs() < 1.0, "{h:?} against {pu}, {pv}");
        let [su, sv] = camera.project(Vec2::from(m.rest_xy(5, 5)).extend(0.0035), 128);
        assert!((h[0] * 128.0 - su).abs() > 5.0, "not where the flap lies ({su}, {sv})");
    }
}
