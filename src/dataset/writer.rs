//! `generate`: simulate, render, encode and write a dataset, resumably.

use super::labels::{line_id, line_tally, LabelRow, Simulated};
use super::manifest::{CameraField, CameraRecord, ImageFormat, LabelsDoc, Machinery, MadeOn, Manifest};
use super::outputs::{self, Output};
use super::{sha256_hex, write_atomic};
use crate::cloth::PARTICLES;
use crate::config::Config;
use crate::episode::{Render, Stage, Stepper};
use crate::infra::gpu_context::GpuContext;
use crate::infra::machine::Machine;
use crate::infra::progress::{Progress, ProgressFn};
use crate::scene::{crumple, Scene};
use crate::sim::health::HealthLimits;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::mpsc;
use std::time::Instant;

const PARTIAL: &str = "labels.partial.csv";
pub(super) const RUN: &str = "run.json";

/// Slice `k` of `n` of a dataset: the ids `i` with `i % n == k`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: u64,
    pub n: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("a shard is K/N (e.g. 0/4), not {s:?}"))?;
        let k: u64 = k.trim().parse().map_err(|_| format!("shard index {k:?} is not a whole number"))?;
        let n: u64 = n.trim().parse().map_err(|_| format!("shard count {n:?} is not a whole number"))?;
        if n == 0 || k >= n {
            return Err(format!("shard {k}/{n}: need 0 ≤ K < N"));
        }
        Ok(Self { k, n })
    }
}

impl Shard {
    /// The shard a scheduler's task makes, from its environment (`var` looks a variable up):
    /// - Slurm job arrays: K = `SLURM_ARRAY_TASK_ID`. With `count` (`--shard-count N`), K is the
    ///   task id itself, so rerunning one failed task (`sbatch --array=K`) makes the same shard;
    ///   without, K = the id − `SLURM_ARRAY_TASK_MIN` and N = `SLURM_ARRAY_TASK_COUNT` (or
    ///   MAX − MIN + 1), which must agree where both are set.
    /// - Kubernetes Indexed Jobs: K = `JOB_COMPLETION_INDEX`, N = `count` (required).
    ///
    /// Errors name the variable that is missing, not a whole number, or inconsistent.
    pub fn from_scheduler(
        var: &dyn Fn(&str) -> Option<String>,
        count: Option<u64>,
    ) -> std::result::Result<Self, String> {
        let num = |name: &str| -> std::result::Result<Option<u64>, String> {
            match var(name) {
                None => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| format!("{name}={v:?} is not a whole number")),
            }
        };
        let check = |k: u64, n: u64, from: &str| {
            if n == 0 || k >= n {
                Err(format!("{from} gives shard {k}/{n}: need 0 ≤ K < N"))
            } else {
                Ok(Self { k, n })
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            if let Some(n) = count {
                return check(id, n, "SLURM_ARRAY_TASK_ID with --shard-count");
            }
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let span = match (num("SLURM_ARRAY_TASK_MAX")?, num("SLURM_ARRAY_TASK_COUNT")?) {
                (Some(max), Some(c)) if max < min || max - min + 1 != c => {
                    return Err(format!(
                        "SLURM_ARRAY_TASK_COUNT={c} but SLURM_ARRAY_TASK_MIN..MAX = {min}..{max}: an array with a step needs --shard-count"
                    ))
                }
                (_, Some(c)) => c,
                (Some(max), None) if max >= min => max - min + 1,
                _ => return Err("SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_COUNT nor a MIN..MAX range: pass --shard-count".into()),
            };
            if id < min {
                return Err(format!("SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"));
            }
            return check(id - min, span, "the Slurm array");
        }
        if let Some(k) = num("JOB_COMPLETION_INDEX")? {
            let n = count.ok_or("JOB_COMPLETION_INDEX is set: pass --shard-count N (the Job's completions)")?;
            return check(k, n, "JOB_COMPLETION_INDEX with --shard-count");
        }
        Err("--shard env: neither SLURM_ARRAY_TASK_ID (a Slurm array task) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set".into())
    }
}

/// What to generate.
#[derive(Clone, Debug)]
pub struct GenerateSpec {
    pub config: Config,
    pub seed: u64,
    pub instances: u64,
    pub shard: Option<Shard>,
    /// Instances simulated and rendered together (default: what fits the device, at most 1024).
    pub batch: Option<usize>,
    /// Replace a dataset made with other settings instead of refusing.
    pub force: bool,
    /// Who steps the simulation (the bytes written are the same either way).
    pub stepper: Stepper,
    /// What each sample writes besides its row (sorted, `rgb` first: [`super::outputs::normalise`]).
    pub outputs: Vec<Output>,
}

/// The settings a dataset's bytes depend on; a rerun must match them to resume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct Identity {
    pub tool: String,
    /// [`super::DATA_REVISION`]; 0 in datasets from before it existed.
    #[serde(default)]
    pub data_revision: u32,
    pub config: serde_json::Value,
    pub seed: u64,
    pub instances: u64,
    pub shard: Option<Shard>,
    /// What each sample writes (rgb only in datasets from before `--outputs`).
    #[serde(default = "rgb_only")]
    pub outputs: Vec<Output>,
}

fn rgb_only() -> Vec<Output> {
    vec![Output::Rgb]
}

impl Identity {
    pub(super) fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("identity serialises")
    }
}

impl GenerateSpec {
    /// `instances` samples of `seed` with `config`, RGB images only, whole (no shard), in batches
    /// that fit the device, stepped by whichever is faster, refusing to replace another dataset.
    pub fn new(config: Config, seed: u64, instances: u64) -> Self {
        Self {
            config,
            seed,
            instances,
            shard: None,
            batch: None,
            force: false,
            stepper: Stepper::Auto,
            outputs: vec![Output::Rgb],
        }
    }

    pub(super) fn identity(&self) -> Identity {
        Identity {
            tool: env!("CARGO_PKG_VERSION").to_string(),
            data_revision: super::DATA_REVISION,
            config: serde_json::to_value(&self.config).expect("config serialises"),
            seed: self.seed,
            instances: self.instances,
            shard: self.shard,
            outputs: self.outputs.clone(),
        }
    }

    pub(super) fn ids(&self) -> Vec<u64> {
        (0..self.instances).filter(|i| self.shard.is_none_or(|s| i % s.n == s.k)).collect()
    }
}

/// Wall time per stage, s (encoding and writing run on worker threads beside the GPU work).
#[derive(Clone, Debug, Default, Serialize)]
pub struct StageTimes {
    pub simulate_s: f64,
    pub render_s: f64,
    pub health_s: f64,
    pub encode_write_s: f64,
    pub finish_s: f64,
    pub total_s: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct GenerateSummary {
    pub samples: u64,
    pub written: u64,
    pub resumed: u64,
    pub flagged: u64,
    pub settled: u64,
    /// Samples whose final mesh has layers passing through each other (`self_intersections` > 0).
    pub crossing: u64,
    pub times: StageTimes,
    /// Who stepped the simulation (`Auto` decided; `Auto` itself when nothing was simulated).
    pub stepper: Stepper,
}

pub(super) fn check_writable(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let probe = out.join(".write-test");
    std::fs::write(&probe, b"").map_err(|e| Error::io(out, e))?;
    std::fs::remove_file(&probe).map_err(|e| Error::io(&probe, e))
}

/// Validates everything that can be validated before anything is written.
fn preflight(spec: &GenerateSpec, out: &Path) -> Result<()> {
    if spec.instances == 0 {
        return Err(Error::Config("--instances must be at least 1".into()));
    }
    if spec.batch == Some(0) {
        return Err(Error::Config("--batch must be at least 1".into()));
    }
    spec.config.validate()?;
    if out.exists() && !out.is_dir() {
        return Err(Error::Dataset(format!("{} exists and is not a folder", out.display())));
    }
    let run = out.join(RUN);
    if run.exists() && !spec.force {
        // Compared as text: numbers read back from JSON need not equal the f32 they came from.
        let text = std::fs::read_to_string(&run).map_err(|e| Error::io(&run, e))?;
        if text != spec.identity().to_json() {
            return Err(Error::Dataset(format!(
                "{} holds a dataset made with other settings (seed, count, shard or config) or by another revision of the simulator; choose another --out or pass --force to replace it",
                out.display()
            )));
        }
    }
    Ok(())
}

/// Generates (or completes) the dataset `spec` describes in `out`. `progress` hears as batches
/// are simulated and as samples become durable.
pub fn generate(
    ctx: &GpuContext,
    spec: &GenerateSpec,
    out: &Path,
    progress: &mut ProgressFn,
) -> Result<GenerateSummary> {
    let t0 = Instant::now();
    preflight(spec, out)?;
    if spec.force && out.join(RUN).exists() {
        for name in [RUN, PARTIAL, "labels.csv", "manifest.json"] {
            let _ = std::fs::remove_file(out.join(name));
        }
        for kind in [Output::Rgb, Output::Depth, Output::Mask, Output::Uv] {
            let _ = std::fs::remove_dir_all(out.join(kind.dir()));
        }
    }
    check_writable(out)?;
    for kind in &spec.outputs {
        std::fs::create_dir_all(out.join(kind.dir())).map_err(|e| Error::io(out.join(kind.dir()), e))?;
    }
    // Temporary files of a killed run (write_atomic's `.NAME.tmp`) are never valid: drop them.
    for dir in std::iter::once(out.to_path_buf()).chain(spec.outputs.iter().map(|k| out.join(k.dir()))) {
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if name.starts_with('.') && name.ends_with(".tmp") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
    let identity = spec.identity();
    write_atomic(&out.join(RUN), identity.to_json().as_bytes())?;

    let ids = spec.ids();
    let total = ids.len() as u64;
    // Resume: rows already durable whose files are all there (a row is written after its files).
    let partial_path = out.join(PARTIAL);
    // A partial file is newer than any labels.csv; a header line has no id and is skipped.
    let known = std::fs::read_to_string(&partial_path)
        .or_else(|_| std::fs::read_to_string(out.join("labels.csv")))
        .unwrap_or_default();
    let mut rows: BTreeMap<u64, String> = known
        .lines()
        .filter_map(|line| line_id(line).map(|id| (id, line.to_string())))
        .filter(|(id, _)| spec.outputs.iter().all(|k| out.join(k.file(*id)).exists()))
        .collect();
    let resumed = rows.len() as u64;
    let todo: Vec<u64> = ids.iter().copied().filter(|i| !rows.contains_key(i)).collect();
    progress(&Progress {
        done: resumed as f64,
        total,
        detail: if resumed > 0 { format!("{resumed} resumed") } else { "starting".into() },
    });
    let made_on = MadeOn::One(Machinery { adapter: ctx.describe(), machine: Machine::this() });
    let mut stepper = spec.stepper;

    let mut times = StageTimes::default();
    if !todo.is_empty() {
        // Restart the partial file from what is known good (drops a torn last line), then append.
        let known: String = rows.values().map(|line| format!("{line}\n")).collect();
        write_atomic(&partial_path, known.as_bytes())?;
        let mut partial =
            std::fs::OpenOptions::new().append(true).open(&partial_path).map_err(|e| Error::io(&partial_path, e))?;
        let aux = spec.outputs.iter().any(|&k| k != Output::Rgb);
        let stage = Stage::new(ctx, &spec.config, if aux { Render::WithAux } else { Render::Rgb }, spec.stepper)?;
        stepper = stage.stepper().stepper;
        let batch = spec.batch.unwrap_or(1024).min(stage.max_chunk()).max(1);
        let size = spec.config.render.size;
        let surface_z = spec.config.sim.material.thickness;

        // Encoders: a pool of as many threads as cores, fed while the GPU works on the next batch.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(crate::infra::machine::threads())
            .thread_name(|k| format!("encode-{k}"))
            .build()
            .map_err(|e| Error::Threads(format!("the encoders: {e}")))?;
        let (done_tx, done_rx) = mpsc::channel::<Result<(u64, String, f64)>>();
        let encode = |id: u64, rgb: Vec<u8>, aux: Option<Vec<[f32; 4]>>, row: String| {
            let tx = done_tx.clone();
            let dir = out.to_path_buf();
            let kinds = spec.outputs.clone();
            pool.spawn(move || {
                let t = Instant::now();
                let r = kinds
                    .iter()
                    .try_for_each(|&k| {
                        outputs::encode(k, size, &rgb, aux.as_deref())
                            .and_then(|png| write_atomic(&dir.join(k.file(id)), &png))
                    })
                    .map(|_| (id, row, t.elapsed().as_secs_f64()));
                // The receiver outlives every job: `generate` waits for all it sent.
                let _ = tx.send(r);
            })
        };
        // Samples durable, and samples of the batch in the simulator (fractional: the share of
        // its work behind it, counted at `SIM_SHARE` of a sample until it is written).
        const SIM_SHARE: f64 = 0.85;
        let mut done = resumed;
        let mut pending = 0usize;
        let record = |r: Result<(u64, String, f64)>,
                      rows: &mut BTreeMap<u64, String>,
                      done: &mut u64,
                      partial: &mut std::fs::File,
                      times: &mut StageTimes,
                      progress: &mut ProgressFn|
         -> Result<()> {
            let (id, row, secs) = r?;
            writeln!(partial, "{row}").map_err(|e| Error::io(&partial_path, e))?;
            rows.insert(id, row);
            times.encode_write_s += secs;
            *done += 1;
            progress(&Progress { done: *done as f64, total, detail: "writing".into() });
            Ok(())
        };
        let limits = HealthLimits::default();
        let mut failure = None;
        'batches: for chunk in todo.chunks(batch) {
            let scenes: Vec<Scene> = chunk.iter().map(|&id| Scene::draw(&spec.config, spec.seed, id)).collect();
            let before = done as f64 + SIM_SHARE * pending as f64;
            let t = Instant::now();
            let crumpled = crumple(&stage, &spec.config, &scenes, chunk, true, &limits, &mut |share, what| {
                progress(&Progress {
                    done: before + SIM_SHARE * share * chunk.len() as f64,
                    total,
                    detail: format!("simulating {what}"),
                })
            })?;
            let episode = crumpled.episode;
            times.simulate_s += episode.simulate_s;
            times.render_s += episode.render_s;
            // Health is assessed after every push, inside the crumpling.
            times.health_s += (t.elapsed().as_secs_f64() - episode.simulate_s - episode.render_s).max(0.0);
            let (x, images) = (episode.positions, episode.images);
            let mut aux = episode.aux.into_iter();
            let np = PARTICLES as usize;
            let labels: Vec<LabelRow> = (0..chunk.len())
                .map(|k| {
                    let placed = crumpled.placed[k].last().expect("a push");
                    let sample = Simulated {
                        scene: &scenes[k],
                        placed,
                        health: &crumpled.health[k],
                        positions: &x[k * np..(k + 1) * np],
                    };
                    LabelRow::new(chunk[k], spec.seed, sample, size, surface_z)
                })
                .collect();
            for (k, (rgb, label)) in images.into_iter().zip(labels).enumerate() {
                encode(chunk[k], rgb, aux.next(), label.to_csv());
                pending += 1;
                // At most two batches wait for their encoders (the images are held in memory).
                while pending > 0 && failure.is_none() {
                    let r = if pending > 2 * batch { done_rx.recv().ok() } else { done_rx.try_recv().ok() };
                    let Some(r) = r else { break };
                    pending -= 1;
                    if let Err(e) = record(r, &mut rows, &mut done, &mut partial, &mut times, progress) {
                        failure = Some(e);
                    }
                }
                if failure.is_some() {
                    break 'batches;
                }
            }
            partial.sync_data().map_err(|e| Error::io(&partial_path, e))?;
        }
        // Every job sent is waited for, failed or not, so no encoder writes after the return.
        while pending > 0 {
            let Ok(r) = done_rx.recv() else { break };
            pending -= 1;
            if failure.is_none() {
                if let Err(e) = record(r, &mut rows, &mut done, &mut partial, &mut times, progress) {
                    failure = Some(e);
                }
            }
        }
        if let Some(e) = failure {
            return Err(e);
        }
        partial.sync_all().map_err(|e| Error::io(&partial_path, e))?;
    }

    let t = Instant::now();
    finish(&made_on, spec, out, &rows, &ids)?;
    times.finish_s = t.elapsed().as_secs_f64();
    times.total_s = t0.elapsed().as_secs_f64();
    let (settled, flagged, crossing) = tally(rows.values().map(String::as_str));
    Ok(GenerateSummary {
        samples: total,
        written: total - resumed,
        resumed,
        flagged,
        settled,
        crossing,
        times,
        stepper,
    })
}

/// (settled, flagged, crossing) counts of label rows.
pub(super) fn tally<'a>(rows: impl IntoIterator<Item = &'a str>) -> (u64, u64, u64) {
    rows.into_iter().map(line_tally).fold((0, 0, 0), |(s, f, x), (settled, healthy, crossing)| {
        (s + settled as u64, f + !healthy as u64, x + crossing as u64)
    })
}

/// Writes `labels.csv` (sorted) and `manifest.json`, then drops the partial file.
/// `made_on` is where the samples were made (one machine, or each shard's for a merged set).
pub(super) fn finish(
    made_on: &MadeOn,
    spec: &GenerateSpec,
    out: &Path,
    rows: &BTreeMap<u64, String>,
    ids: &[u64],
) -> Result<()> {
    if rows.len() != ids.len() || ids.iter().any(|i| !rows.contains_key(i)) {
        return Err(Error::Dataset(format!(
            "{}: {} of {} samples present; rerun the same command to complete it",
            out.display(),
            rows.len(),
            ids.len()
        )));
    }
    let mut csv = LabelRow::header();
    csv.push('\n');
    for line in rows.values() {
        csv.push_str(line);
        csv.push('\n');
    }
    write_atomic(&out.join("labels.csv"), csv.as_bytes())?;
    write_manifest(made_on, spec, out, ids, hash_outputs(spec, out, ids)?, None)
}

/// SHA-256 of each output file of the samples `ids` in `out`, by name.
fn hash_outputs(spec: &GenerateSpec, out: &Path, ids: &[u64]) -> Result<BTreeMap<String, String>> {
    let mut files = BTreeMap::new();
    for &id in ids {
        for kind in &spec.outputs {
            let name = kind.file(id);
            let bytes = std::fs::read(out.join(&name)).map_err(|e| Error::io(out.join(&name), e))?;
            files.insert(name, sha256_hex(&bytes));
        }
    }
    Ok(files)
}

/// Writes `manifest.json` of the samples `ids`, whose output files have the hashes `files` (by
/// name) and whose `labels.csv` is in place, then drops the partial file.
pub(super) fn write_manifest(
    made_on: &MadeOn,
    spec: &GenerateSpec,
    out: &Path,
    ids: &[u64],
    files: BTreeMap<String, String>,
    webdataset: Option<super::webdataset::WebDatasetDoc>,
) -> Result<()> {
    let manifest = manifest(made_on, spec, out, ids, files, webdataset)?;
    write_atomic(&out.join("manifest.json"), manifest.as_bytes())?;
    let _ = std::fs::remove_file(out.join(PARTIAL));
    Ok(())
}

/// The manifest: settings, where the samples were made, camera, counts and a SHA-256 of every
/// file (the outputs' given in `files`; `labels.csv`'s computed here).
fn manifest(
    made_on: &MadeOn,
    spec: &GenerateSpec,
    out: &Path,
    ids: &[u64],
    mut files: BTreeMap<String, String>,
    webdataset: Option<super::webdataset::WebDatasetDoc>,
) -> Result<String> {
    let labels = std::fs::read(out.join("labels.csv")).map_err(|e| Error::io(out.join("labels.csv"), e))?;
    files.insert("labels.csv".to_string(), sha256_hex(&labels));
    let size = spec.config.render.size;
    // The paper preset has one camera; a random one, a camera per sample (also in its row).
    let (camera, cameras) = match spec.config.preset {
        crate::config::Preset::Paper => {
            (CameraField::One(CameraRecord::new(&spec.config.render.camera, size, None)), None)
        }
        crate::config::Preset::Random => (
            CameraField::PerSample("one per sample: see cameras, and the camera_* columns of labels.csv".into()),
            Some(
                ids.iter()
                    .map(|&id| {
                        CameraRecord::new(
                            &crate::scene::Scene::draw(&spec.config, spec.seed, id).look.camera,
                            size,
                            Some(id),
                        )
                    })
                    .collect(),
            ),
        ),
    };
    let outputs = spec
        .outputs
        .iter()
        .map(|k| {
            let what = match k {
                Output::Rgb => "RGB8: what the camera sees".to_string(),
                Output::Depth => format!("16-bit grey: distance along the optical axis, in units of {} m", outputs::DEPTH_UNIT_M),
                Output::Mask => "8-bit grey: 255 on the cloth, 0 on the table".to_string(),
                Output::Uv => "16-bit RGB: R, G = flat-cloth u, v (0..65535 from the bottom-left corner, u along +x, v along +y); B = 65535 on the cloth, all 0 on the table".to_string(),
            };
            (k.dir().to_string(), what)
        })
        .collect();
    let labels = LabelsDoc {
        columns: super::COLUMNS.iter().map(|c| c.to_string()).collect(),
        grab: "where the material under the last push's press point ended up (on the displaced corner)".into(),
        drop: "where the last push started (that material's place on the flat cloth after one push): the labels undo the last push".into(),
        push_sequence: Some("every push in order, ';'-separated origin:u:v:angle_deg:distance_m, (u, v) the pressed material's flat-cloth coordinates".into()),
        other_columns: None,
        label_height_m: spec.config.sim.material.thickness,
    };
    let m = Manifest {
        samples: ids.len(),
        files_sha256: files,
        made_on: Some(made_on.clone()),
        seed: Some(spec.seed),
        instances: Some(spec.instances),
        preset: Some(spec.config.preset.name().to_string()),
        shard: Some(spec.shard),
        outputs: Some(outputs),
        camera: Some(camera),
        cameras: Some(cameras),
        webdataset,
        ..Manifest::new(&spec.config, ImageFormat::rgb_png(size), labels)
    };
    Ok(m.to_json())
}

#[cfg(test)]
mod tests {
    use super::Shard;

    fn shard(vars: &[(&str, &str)], count: Option<u64>) -> Result<Shard, String> {
        let vars: Vec<(String, String)> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        Shard::from_scheduler(&|name| vars.iter().find(|(k, _)| k == name).map(|(_, v)| v.clone()), count)
    }

    #[test]
    fn a_scheduler_task_names_its_shard() {
        let array = [("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_MIN", "4"), ("SLURM_ARRAY_TASK_MAX", "7")];
        assert_eq!(shard(&array, None), Ok(Shard { k: 1, n: 4 }));
        let counted = [("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "3")];
        assert_eq!(shard(&counted, None), Ok(Shard { k: 2, n: 3 }));
        // A failed task rerun alone (`sbatch --array=3`) is the same shard when N is given.
        let rerun = [("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_MIN", "3"), ("SLURM_ARRAY_TASK_COUNT", "1")];
        assert_eq!(shard(&rerun, Some(8)), Ok(Shard { k: 3, n: 8 }));
        assert_eq!(shard(&[("JOB_COMPLETION_INDEX", "9")], Some(10)), Ok(Shard { k: 9, n: 10 }));
    }

    #[test]
    fn a_missing_bad_or_inconsistent_variable_is_named() {
        let err = |vars: &[(&str, &str)], count| shard(vars, count).unwrap_err();
        assert!(err(&[], None).contains("SLURM_ARRAY_TASK_ID") && err(&[], Some(2)).contains("JOB_COMPLETION_INDEX"));
        assert!(err(&[("JOB_COMPLETION_INDEX", "1")], None).contains("--shard-count"));
        assert!(err(&[("JOB_COMPLETION_INDEX", "x1")], Some(2)).contains("JOB_COMPLETION_INDEX=\"x1\""));
        assert!(err(&[("JOB_COMPLETION_INDEX", "4")], Some(4)).contains("4/4"));
        let e = err(
            &[
                ("SLURM_ARRAY_TASK_ID", "1"),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_MAX", "9"),
                ("SLURM_ARRAY_TASK_COUNT", "5"),
            ],
            None,
        );
        assert!(e.contains("SLURM_ARRAY_TASK_COUNT=5"), "{e}");
        assert!(err(&[("SLURM_ARRAY_TASK_ID", "1")], None).contains("--shard-count"));
        assert!(err(
            &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MIN", "3"), ("SLURM_ARRAY_TASK_MAX", "5")],
            None
        )
        .contains("below"));
    }
}
