//! `cloth-gpu train`: Adam with weight decay on the MSE of normalised targets, early stopping on
//! validation loss, the best model kept, a checkpoint after every epoch to resume from after a
//! kill, and per-epoch metrics on screen, in `metrics.csv` and as loss-curve PNGs.
//!
//! A run folder holds:
//! - `train.json`: the config and the dataset it trains on (a rerun with other settings refuses);
//! - `metrics.csv`: one row per finished epoch;
//! - `checkpoint/` (`model.bpk`, `optim.bpk`, `state.json`): the latest epoch, swapped in whole;
//! - `model.bpk` + `model.json`: the best epoch so far (what `predict`, `evaluate`, `smooth` load);
//! - `loss.png`, `errors.png`: the curves.

use super::data::{shuffle, split, ImageSet};
use super::inference::{card_path, decide_normalised, weights_path, ModelCard};
use super::model::{ModelKind, Net};
use super::policy::{PolicyInputs, PolicyShape, DEFAULT_WIDTH};
use super::LearnDevice;
use crate::infra::io::write_atomic;
use crate::infra::plot::{line_chart, BLUE, GREEN, ORANGE};
use crate::infra::rng::SplitMix64;
use crate::{Error, Result};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Every hyperparameter of a training run, with the defaults `cloth-gpu train` uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub model: ModelKind,
    /// Adam's learning rate. The reference used 1e-7; with targets normalised to the image side
    /// that barely moves (README: 180 px grab error after 6 epochs). The default is
    /// [`ModelKind::default_lr`] of the paper's network (3e-4, the fastest of those measured).
    pub lr: f64,
    /// L2 weight decay (the reference's 1e-4).
    pub weight_decay: f32,
    /// Images per optimiser step (the reference's 10). Split into smaller passes where one
    /// buffer cannot hold the batch; gradients are accumulated, so the step is the same.
    pub batch: usize,
    /// Most epochs (the reference's 1500).
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation loss (the reference's 100).
    pub patience: usize,
    /// Share of the dataset held out for validation, by a seeded shuffle.
    pub val_fraction: f64,
    /// Seeds the split, the weights' initialisation and each epoch's order.
    pub seed: u64,
    /// Train on at most this many of the training samples (0: all), for reduced protocols.
    pub max_train_samples: usize,
    /// Stop after the epoch that passes this much training time, s (0: no cap).
    pub time_limit_s: f64,
    /// Learn the offset from the training set's mean target rather than the target itself, so
    /// the network starts at the trivial baseline instead of at zero (same architecture). Only
    /// for the paper's regression head; the keypoint model answers in image coordinates.
    pub center_targets: bool,
    /// Image side the network trains at, px (0: the dataset's); the images are resampled to it.
    pub size: u32,
    /// What a policy sees.
    pub inputs: PolicyInputs,
    /// Channels of a policy's features ([`DEFAULT_WIDTH`] unless told).
    pub width: usize,
    /// Start from the weights of this run folder's best model (same network, side and inputs)
    /// instead of a seeded initialisation: a DAgger round goes on from the last one.
    pub init: Option<String>,
    /// Train on each image under a random one of the square's eight symmetries (mirrored,
    /// transposed), its targets moved alike; `train` sets it for the policy.
    pub augment: bool,
    /// The policy learns every drag the supervisor weighed that helps, each with a share ∝
    /// exp((gain − best gain) / this), not its choice alone (0: the choice alone; runs before
    /// it had none). See [`ImageSet::with_candidate_temperature`].
    pub candidate_temperature: f32,
    /// The policy's home map learns, at every cloth point of a collected set's home maps, the
    /// drag to where that material belongs ([`ImageSet::with_homes`]), and the run drops there.
    pub teach_homes: bool,
    /// The policy's gain map also learns the supervisor's chosen drag at every state it acts in,
    /// not only the policy's own drags ([`ImageSet::with_chosen_gains`]; runs before it had it off).
    pub chosen_gains: bool,
}

/// Seeds the symmetries' draws apart from the epochs' order.
const AUGMENT_STREAM: u64 = 0xD1E_D2A1;

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            model: ModelKind::Paper,
            lr: ModelKind::Paper.default_lr(),
            weight_decay: 1e-4,
            batch: 10,
            max_epochs: 1500,
            patience: 100,
            val_fraction: 0.1,
            seed: 1,
            max_train_samples: 0,
            time_limit_s: 0.0,
            center_targets: true,
            size: 0,
            inputs: PolicyInputs::Rgb,
            width: DEFAULT_WIDTH,
            init: None,
            augment: false,
            candidate_temperature: 0.0,
            teach_homes: false,
            chosen_gains: false,
        }
    }
}

impl TrainConfig {
    /// The policy's inputs and width.
    pub fn shape(&self) -> PolicyShape {
        PolicyShape { inputs: self.inputs, width: self.width }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad(format!("learning rate must be positive, not {}", self.lr));
        }
        if self.batch == 0 || self.max_epochs == 0 || self.patience == 0 {
            return bad("--batch, --epochs and --patience must be at least 1".into());
        }
        if self.width != DEFAULT_WIDTH && self.model != ModelKind::Policy {
            return bad(format!("--width is for the policy network, not the {:?} network", self.model).to_lowercase());
        }
        if !(4..=256).contains(&self.width) {
            return bad(format!("--width must be from 4 to 256 channels, not {}", self.width));
        }
        if self.inputs != PolicyInputs::Rgb && self.model != ModelKind::Policy {
            return bad(format!(
                "--inputs {} is for the policy network; the {:?} network takes rgb",
                self.inputs.name(),
                self.model
            )
            .to_lowercase());
        }
        if self.weight_decay.is_nan()
            || self.weight_decay < 0.0
            || self.time_limit_s.is_nan()
            || self.time_limit_s < 0.0
            || !(self.candidate_temperature >= 0.0 && self.candidate_temperature.is_finite())
        {
            return bad("weight decay, the time limit and the candidate temperature must not be negative".into());
        }
        if self.candidate_temperature > 0.0 && self.model != ModelKind::Policy {
            return bad("--candidate-temperature is for the policy network".into());
        }
        if self.teach_homes && self.model != ModelKind::Policy {
            return bad("--teach-homes is for the policy network".into());
        }
        if self.chosen_gains && self.model != ModelKind::Policy {
            return bad("--teach-chosen-gains is for the policy network".into());
        }
        Ok(())
    }

    /// The settings that must match to resume a run (the stopping rules may change).
    fn identity(&self) -> Self {
        Self { max_epochs: 0, patience: 0, time_limit_s: 0.0, ..self.clone() }
    }
}

/// What `train.json` records.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
struct RunIdentity {
    config: TrainConfig,
    data: String,
    /// SHA-256 of the dataset's labels.csv: resuming on other data is refused.
    labels_sha256: String,
}

/// Progress between epochs, saved with each checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TrainState {
    /// Epochs finished.
    epoch: usize,
    best_epoch: usize,
    best_val_loss: f32,
    /// Training seconds so far (excluding data loading).
    seconds: f64,
}

/// One row of `metrics.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    pub epoch: usize,
    pub train_loss: f32,
    pub val_loss: f32,
    pub val_grab_px: f32,
    pub val_drop_px: f32,
    pub seconds: f64,
    #[serde(rename = "train_img_per_s")]
    pub img_per_s: f64,
}

/// Why training stopped, and the best epoch.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    pub epochs: usize,
    pub resumed_from: usize,
    pub best_epoch: usize,
    pub best: Option<EpochMetrics>,
    pub stopped: String,
    pub train_samples: usize,
    pub val_samples: usize,
    /// Validation errors of always predicting the training mean, px.
    pub baseline_grab_px: f32,
    pub baseline_drop_px: f32,
    pub seconds: f64,
}

/// Mean grab and drop errors in px of normalised predictions against targets.
pub fn pixel_errors(pred: &[[f32; 4]], target: &[[f32; 4]], size: u32) -> (f32, f32) {
    let s = size as f32;
    let n = pred.len().max(1) as f32;
    let (mut g, mut d) = (0.0, 0.0);
    for (p, t) in pred.iter().zip(target) {
        g += s * ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2)).sqrt();
        d += s * ((p[2] - t[2]).powi(2) + (p[3] - t[3]).powi(2)).sqrt();
    }
    (g / n, d / n)
}

fn mse(pred: &[[f32; 4]], target: &[[f32; 4]]) -> f32 {
    let sum: f32 = pred.iter().zip(target).map(|(p, t)| (0..4).map(|k| (p[k] - t[k]).powi(2)).sum::<f32>()).sum();
    sum / (4 * pred.len().max(1)) as f32
}

fn bad_file(path: &Path, e: impl std::fmt::Debug) -> Error {
    Error::format(path, format!("{e:?}"))
}

/// One optimiser step on `indices`: passes of at most `per_pass` images whose gradients are
/// accumulated (each pass's loss weighted by its share), so a split batch steps as a whole one.
/// Returns the model and the batch's mean squared error of the targets (for the paper's network
/// that is its objective; the keypoint network adds a heatmap term, see [`Net::loss`]).
pub fn step(
    model: Net,
    optim: &mut ModuleOptimizer,
    set: &ImageSet,
    indices: &[usize],
    per_pass: usize,
    lr: f64,
    ad: &Device,
) -> (Net, f32) {
    step_augmented(model, optim, set, Minibatch { indices, codes: &[] }, per_pass, lr, ad)
}

/// The images of one optimiser step: `indices` into the set, image `k` under the square
/// symmetry `codes[k]` ([`super::data::dihedral`]); no codes: the images as they are.
#[derive(Clone, Copy, Debug)]
pub struct Minibatch<'a> {
    pub indices: &'a [usize],
    pub codes: &'a [u8],
}

/// [`step`] on a minibatch with its symmetries.
pub fn step_augmented(
    model: Net,
    optim: &mut ModuleOptimizer,
    set: &ImageSet,
    batch: Minibatch<'_>,
    per_pass: usize,
    lr: f64,
    ad: &Device,
) -> (Net, f32) {
    let Minibatch { indices, codes } = batch;
    let mut acc = GradientsAccumulator::<Net>::new();
    let mut loss_sum = 0.0;
    for (k, part) in indices.chunks(per_pass).enumerate() {
        let (x, t, actions) = if codes.is_empty() {
            let (x, t) = set.batch(part, ad);
            (x, t, set.policy_targets(part))
        } else {
            set.augmented_batch(part, &codes[k * per_pass..k * per_pass + part.len()], ad)
        };
        let (objective, mse) = model.loss(x, t, &actions);
        let share = part.len() as f32 / indices.len() as f32;
        let grads = GradientsParams::from_grads((objective * share).backward(), &model);
        loss_sum += mse.into_scalar::<f32>() * share;
        acc.accumulate(&model, grads);
    }
    (optim.step(lr, model, acc.grads()), loss_sum)
}

/// The mean training objective of `model` (not autodiff) over `indices`, in passes of at most
/// `per_pass` images.
fn objective(model: &Net, set: &ImageSet, indices: &[usize], per_pass: usize, device: &Device) -> f32 {
    let mut sum = 0.0;
    for part in indices.chunks(per_pass.max(1)) {
        let (x, t) = set.batch(part, device);
        sum += model.loss(x, t, &set.policy_targets(part)).0.into_scalar::<f32>() * part.len() as f32;
    }
    sum / indices.len().max(1) as f32
}

pub fn new_optimizer(cfg: &TrainConfig) -> ModuleOptimizer {
    AdamConfig::new().with_weight_decay(Some(WeightDecayConfig::new(cfg.weight_decay))).init()
}

/// Writes the checkpoint folder whole: into `checkpoint.tmp`, then swapped in by renames, so a
/// kill leaves either the old or the new one.
fn save_checkpoint(out: &Path, model: &Net, optim: &ModuleOptimizer, state: &TrainState) -> Result<()> {
    let tmp = out.join("checkpoint.tmp");
    let cur = out.join("checkpoint");
    let old = out.join("checkpoint.old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    model.clone().save_weights(&tmp.join("model.bpk")).map_err(|e| bad_file(&tmp, e))?;
    optim.save(tmp.join("optim.bpk")).map_err(|e| bad_file(&tmp, e))?;
    write_atomic(&tmp.join("state.json"), serde_json::to_string_pretty(state).expect("state serialises").as_bytes())?;
    if cur.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        }
        std::fs::rename(&cur, &old).map_err(|e| Error::io(&cur, e))?;
    }
    std::fs::rename(&tmp, &cur).map_err(|e| Error::io(&tmp, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
    }
    Ok(())
}

/// The checkpoint to resume from: `checkpoint/`, or `checkpoint.old/` if a kill fell between the
/// two renames.
fn find_checkpoint(out: &Path) -> Option<std::path::PathBuf> {
    ["checkpoint", "checkpoint.old"].iter().map(|n| out.join(n)).find(|p| p.join("state.json").exists())
}

fn load_checkpoint(dir: &Path, cfg: &TrainConfig, ad: &Device) -> Result<(Net, ModuleOptimizer, TrainState)> {
    let sp = dir.join("state.json");
    let text = std::fs::read_to_string(&sp).map_err(|e| Error::io(&sp, e))?;
    let state: TrainState = serde_json::from_str(&text).map_err(|e| bad_file(&sp, e))?;
    let mp = dir.join("model.bpk");
    let model = Net::load_weights(cfg.model, cfg.shape(), &mp, ad).map_err(|e| bad_file(&mp, e))?;
    let op = dir.join("optim.bpk");
    // Burn puts a loaded optimiser state on its default device (`BURN_DEVICE`; the CLI makes it
    // the CPU) and moves it to each parameter's device at the next step.
    let optim = new_optimizer(cfg).load(&op).map_err(|e| bad_file(&op, e))?;
    Ok((model, optim, state))
}

/// The rows of `metrics.csv` up to epoch `up_to` (none when there is no file: a new run).
fn read_metrics(path: &Path, up_to: usize) -> Result<Vec<EpochMetrics>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(path, e)),
    };
    parse_metrics(&text)
        .map(|rows| rows.into_iter().filter(|m| m.epoch <= up_to).collect())
        .map_err(|e| Error::format(path, e.to_string()))
}

fn parse_metrics(text: &str) -> csv::Result<Vec<EpochMetrics>> {
    csv::Reader::from_reader(text.as_bytes()).deserialize().collect()
}

fn metrics_csv(rows: &[EpochMetrics]) -> Vec<u8> {
    // serde writes the header, from the field names, with the first row.
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).expect("a metrics row serialises");
    }
    w.into_inner().expect("writes to memory")
}

fn write_metrics(path: &Path, rows: &[EpochMetrics]) -> Result<()> {
    write_atomic(path, &metrics_csv(rows))
}

/// Loss and error curves from the metrics so far.
pub fn write_curves(out: &Path, rows: &[EpochMetrics], baseline: (f32, f32)) -> Result<()> {
    let pts = |f: &dyn Fn(&EpochMetrics) -> f32| rows.iter().map(|r| (r.epoch as f32, f(r))).collect::<Vec<_>>();
    line_chart(
        "Loss (MSE of targets / image side)",
        "epoch",
        "loss",
        &[("train", pts(&|r| r.train_loss), BLUE), ("validation", pts(&|r| r.val_loss), ORANGE)],
        true,
    )?
    .save(&out.join("loss.png"))?;
    let flat = |v: f32| rows.iter().map(|r| (r.epoch as f32, v)).collect::<Vec<_>>();
    line_chart(
        "Validation mean error (px)",
        "epoch",
        "px",
        &[
            ("grab", pts(&|r| r.val_grab_px), ORANGE),
            ("drop", pts(&|r| r.val_drop_px), BLUE),
            ("grab, mean baseline", flat(baseline.0), [255, 200, 150]),
            ("drop, mean baseline", flat(baseline.1), GREEN),
        ],
        false,
    )?
    .save(&out.join("errors.png"))
}

/// Trains on the datasets in `data` (their samples together) into the run folder `out`, resuming from its checkpoint when one exists with
/// the same settings (refused when they differ, unless `force`, which starts afresh).
/// `report` receives each finished epoch; `batch_progress` (done, total) the batches within one.
pub fn train(
    dev: &LearnDevice,
    data: &[std::path::PathBuf],
    out: &Path,
    cfg: &TrainConfig,
    force: bool,
    report: &mut dyn FnMut(&EpochMetrics, bool),
    batch_progress: &mut dyn FnMut(u64, u64),
) -> Result<TrainSummary> {
    cfg.validate()?;
    let mut set = ImageSet::load_all_inputs(data, cfg.inputs)?
        .with_candidate_temperature(cfg.candidate_temperature)
        .with_chosen_gains(cfg.chosen_gains);
    let names = data.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ");
    if cfg.teach_homes {
        set = set.with_homes(data)?;
        if set.homes.iter().all(|h| h.is_empty()) {
            return Err(Error::Config(format!(
                "--teach-homes: {names} holds no home maps (home/): collect writes them"
            )));
        }
    }
    let side = if cfg.size > 0 { cfg.size } else { set.size };
    cfg.model.check_input(side).map_err(|e| Error::Config(format!("{names}: {e}")))?;
    set = set.resampled(side);
    let policy = cfg.model == ModelKind::Policy;
    // Only the policy learns when to stop; the pointing networks learn from the motions.
    if !policy {
        set = set.without_stops();
    }
    // A policy learns from rollouts, several states a cloth: they are split by cloth.
    let (mut train_idx, val_idx) = if policy {
        super::data::split_by_group(&set.groups(), cfg.val_fraction, cfg.seed)?
    } else {
        split(set.len(), cfg.val_fraction, cfg.seed)?
    };
    if cfg.max_train_samples > 0 {
        train_idx.truncate(cfg.max_train_samples);
    }
    let identity =
        RunIdentity { config: cfg.identity(), data: names.clone(), labels_sha256: set.labels_sha256.clone() };
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let id_path = out.join("train.json");
    let ad = dev.autodiff();
    let mut resume = None;
    if let Ok(text) = std::fs::read_to_string(&id_path) {
        let same = serde_json::from_str::<RunIdentity>(&text)
            .map(|r| RunIdentity { data: identity.data.clone(), ..r } == identity)
            .unwrap_or(false);
        if !same && !force {
            return Err(Error::Dataset(format!(
                "{} holds a run with other settings or data; use another --out or --force to start afresh",
                out.display()
            )));
        }
        if same && !force {
            resume = find_checkpoint(out);
        }
    }
    if force {
        for name in ["checkpoint", "checkpoint.old", "checkpoint.tmp"] {
            let p = out.join(name);
            if p.exists() {
                std::fs::remove_dir_all(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
        for name in ["metrics.csv", "model.bpk", "model.json", "loss.png", "errors.png"] {
            std::fs::remove_file(out.join(name)).ok();
        }
    }
    write_atomic(&id_path, serde_json::to_string_pretty(&identity).expect("identity serialises").as_bytes())?;

    // The run trained on (`--init`): its card decides the architecture check, whether the gain
    // map has learned and the stop threshold kept.
    let init_card = cfg.init.as_ref().map(|run| super::inference::read_card(Path::new(run))).transpose()?;
    let (mut model, mut optim, mut state) = match &resume {
        Some(dir) => load_checkpoint(dir, cfg, &ad)?,
        None => {
            ad.seed(cfg.seed);
            let net = match (&cfg.init, &init_card) {
                (Some(run), Some(card)) => {
                    let run = Path::new(run);
                    if (card.model, card.input, card.shape()) != (cfg.model, side, cfg.shape()) {
                        return Err(Error::Config(format!(
                            "--init {}: a {:?} network at {} px on {}, {} channels wide, not {:?} at {side} px on {}, {} wide",
                            run.display(),
                            card.model,
                            card.input,
                            card.inputs.name(),
                            card.width,
                            cfg.model,
                            cfg.inputs.name(),
                            cfg.width
                        )));
                    }
                    let wp = weights_path(run);
                    Net::load_weights(cfg.model, cfg.shape(), &wp, &ad)
                        .map_err(|e| bad_file(&wp, e))?
                        .with_every_head(&ad)
                }
                // A card is read exactly where there is an --init.
                _ => Net::build(cfg.model, cfg.shape(), &ad),
            };
            let net = match net {
                Net::Policy(p) if cfg.teach_homes => Net::Policy(p.with_home(&ad)),
                other => other,
            };
            (
                net,
                new_optimizer(cfg),
                TrainState { epoch: 0, best_epoch: 0, best_val_loss: f32::INFINITY, seconds: 0.0 },
            )
        }
    };
    let resumed_from = state.epoch;
    let metrics_path = out.join("metrics.csv");
    let mut rows = read_metrics(&metrics_path, state.epoch)?;
    let train_mean = set.mean_target(&train_idx);
    // The gain map decides stops only once it has learned from some policy's own drags (a DAgger
    // round): untrained, its values are noise. Learned once, a run trained on from it keeps it.
    // A threshold chosen for the run trained on is kept.
    let (init_learned, gain_stop_below, gain_peaks) = init_card
        .as_ref()
        .map_or((false, super::policy::GAIN_STOP_BELOW, 1), |c| (c.gain_learned, c.gain_stop_below, c.gain_peaks));
    let gain_learned = policy && (init_learned || train_idx.iter().any(|&i| set.rolled[i].is_some()));
    // A home map drops only once it has learned, here or in the run trained on (at its reach).
    let home_reach = if cfg.teach_homes {
        Some(init_card.as_ref().and_then(|c| c.home_reach).unwrap_or(super::policy::HOME_REACH))
    } else {
        init_card.as_ref().and_then(|c| c.home_reach)
    };
    let raw_val: Vec<[f32; 4]> = val_idx.iter().map(|&i| set.targets[i]).collect();
    let baseline = pixel_errors(&vec![train_mean; val_idx.len()], &raw_val, set.size);
    let target_offset = if cfg.center_targets && cfg.model.regresses() { train_mean } else { [0.0; 4] };
    for t in &mut set.targets {
        for (v, o) in t.iter_mut().zip(target_offset) {
            *v -= o;
        }
    }
    let val_targets: Vec<[f32; 4]> = val_idx.iter().map(|&i| set.targets[i]).collect();
    // A policy's pointing errors are measured where the supervisor acts.
    let val_acting: Vec<usize> = (0..val_idx.len()).filter(|&j| !set.stops[val_idx[j]]).collect();
    let per_pass = dev.images_per_pass(&model, set.size).min(cfg.batch);
    let mut best = rows.iter().find(|r| r.epoch == state.best_epoch).cloned();
    let mut stopped = format!("reached --epochs {}", cfg.max_epochs);
    let val_images: Vec<&[u8]> = val_idx.iter().map(|&i| set.images[i].as_slice()).collect();

    while state.epoch < cfg.max_epochs {
        if state.epoch - state.best_epoch >= cfg.patience && state.best_epoch > 0 {
            stopped = format!("no better validation loss for {} epochs", cfg.patience);
            break;
        }
        if cfg.time_limit_s > 0.0 && state.seconds >= cfg.time_limit_s {
            stopped = format!("time limit {} s", cfg.time_limit_s);
            break;
        }
        let t0 = Instant::now();
        let mut order = train_idx.clone();
        shuffle(&mut order, &mut SplitMix64::for_instance(cfg.seed, state.epoch as u64));
        let batches = order.len().div_ceil(cfg.batch) as u64;
        let mut loss_sum = 0.0f64;
        // Each epoch's symmetries are drawn from the seed and the epoch, so a resumed run draws
        // the same ones.
        let mut sym = SplitMix64::for_instance(cfg.seed ^ AUGMENT_STREAM, state.epoch as u64);
        let codes: Vec<u8> =
            if cfg.augment { order.iter().map(|_| (sym.next_u64() % 8) as u8).collect() } else { Vec::new() };
        for (b, batch) in order.chunks(cfg.batch).enumerate() {
            let c = if codes.is_empty() { &[][..] } else { &codes[b * cfg.batch..b * cfg.batch + batch.len()] };
            let (m, loss) =
                step_augmented(model, &mut optim, &set, Minibatch { indices: batch, codes: c }, per_pass, cfg.lr, &ad);
            model = m;
            loss_sum += loss as f64 * batch.len() as f64;
            batch_progress(b as u64 + 1, batches);
        }
        let train_secs = t0.elapsed().as_secs_f64();
        let valid = model.valid();
        // Where a policy drops: at home for a run whose home map decides its drops.
        let pred: Vec<[f32; 4]> = decide_normalised(&valid, &val_images, set.size, 1, dev)?
            .into_iter()
            .map(|d| home_reach.map_or(d, |r| d.dropping_home(r)).motion)
            .collect();
        let (g, d) = if policy {
            let pick = |v: &[[f32; 4]]| val_acting.iter().map(|&j| v[j]).collect::<Vec<_>>();
            pixel_errors(&pick(&pred), &pick(&val_targets), set.size)
        } else {
            pixel_errors(&pred, &val_targets, set.size)
        };
        let val_loss =
            if policy { objective(&valid, &set, &val_idx, per_pass, &dev.device) } else { mse(&pred, &val_targets) };
        state.epoch += 1;
        state.seconds += t0.elapsed().as_secs_f64();
        let row = EpochMetrics {
            epoch: state.epoch,
            train_loss: (loss_sum / order.len() as f64) as f32,
            val_loss,
            val_grab_px: g,
            val_drop_px: d,
            seconds: state.seconds,
            img_per_s: order.len() as f64 / train_secs,
        };
        if !row.train_loss.is_finite() || !row.val_loss.is_finite() {
            return Err(Error::Training(format!(
                "training diverged at epoch {} (loss not finite); try a smaller --lr",
                state.epoch
            )));
        }
        let improved = row.val_loss < state.best_val_loss;
        if improved {
            state.best_val_loss = row.val_loss;
            state.best_epoch = state.epoch;
            valid.clone().save_weights(&out.join("model.tmp.bpk")).map_err(|e| bad_file(out, e))?;
            std::fs::rename(out.join("model.tmp.bpk"), weights_path(out)).map_err(|e| Error::io(out, e))?;
            let card = ModelCard {
                model: cfg.model,
                input: set.size,
                inputs: cfg.inputs,
                width: cfg.width,
                epoch: state.epoch,
                val_loss: row.val_loss,
                val_grab_px: g,
                val_drop_px: d,
                train_mean,
                target_offset,
                data: names.clone(),
                gain_learned,
                gain_stop_below,
                gain_peaks,
                home_reach,
            };
            write_atomic(&card_path(out), serde_json::to_string_pretty(&card).expect("card serialises").as_bytes())?;
            best = Some(row.clone());
        }
        rows.push(row.clone());
        // Metrics first, then the checkpoint: a kill between them redoes this epoch, and the row
        // past the checkpoint is dropped on resume.
        write_metrics(&metrics_path, &rows)?;
        save_checkpoint(out, &model, &optim, &state)?;
        write_curves(out, &rows, baseline)?;
        report(&row, improved);
    }
    if state.epoch >= cfg.max_epochs && rows.last().map(|r| r.epoch) == Some(state.epoch) {
        stopped = format!("reached --epochs {}", cfg.max_epochs);
    }
    Ok(TrainSummary {
        epochs: state.epoch,
        resumed_from,
        best_epoch: state.best_epoch,
        best,
        stopped,
        train_samples: train_idx.len(),
        val_samples: val_idx.len(),
        baseline_grab_px: baseline.0,
        baseline_drop_px: baseline.1,
        seconds: state.seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_rows_round_trip() {
        let m = EpochMetrics {
            epoch: 3,
            train_loss: 0.0125,
            val_loss: 0.02,
            val_grab_px: 4.5,
            val_drop_px: 6.25,
            seconds: 12.5,
            img_per_s: 7.25,
        };
        let text = String::from_utf8(metrics_csv(&[m.clone(), m.clone()])).unwrap();
        assert_eq!(parse_metrics(&text).unwrap(), vec![m.clone(), m]);
        assert!(
            text.starts_with("epoch,train_loss,val_loss,val_grab_px,val_drop_px,seconds,train_img_per_s\n"),
            "{text}"
        );
        assert_eq!(parse_metrics(&String::from_utf8(metrics_csv(&[])).unwrap()).unwrap(), vec![]);
    }

    #[test]
    fn pixel_errors_are_euclidean_in_pixels() {
        let (g, d) = pixel_errors(&[[0.5, 0.5, 0.1, 0.1]], &[[0.5 + 3.0 / 256.0, 0.5 + 4.0 / 256.0, 0.1, 0.1]], 256);
        assert!((g - 5.0).abs() < 1e-4 && d == 0.0);
        assert!(TrainConfig { lr: 0.0, ..TrainConfig::default() }.validate().is_err());
        assert!(TrainConfig { batch: 0, ..TrainConfig::default() }.validate().is_err());
        let homes = TrainConfig { teach_homes: true, ..TrainConfig::default() };
        assert!(homes.validate().unwrap_err().to_string().contains("policy"), "the paper network has no place map");
        assert!(TrainConfig { model: ModelKind::Policy, ..homes }.validate().is_ok());
        let wide = TrainConfig { width: 64, ..TrainConfig::default() };
        assert!(wide.validate().unwrap_err().to_string().contains("--width is for the policy"));
        assert!(TrainConfig { model: ModelKind::Policy, ..wide.clone() }.validate().is_ok());
        assert!(TrainConfig { model: ModelKind::Policy, width: 0, ..wide }.validate().is_err());
    }
}
