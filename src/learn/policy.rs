//! The smoothing policy network (`train --model policy`): fully convolutional, it answers every
//! question a smoothing step asks from one image, as dense maps where the answer is a place:
//!
//! - **pick**: one logit per cell at a quarter of the input's resolution; its softmax over the
//!   cells is a distribution over where to grab (the cell's centre, refined by the 3×3
//!   neighbourhood's soft-argmax);
//! - **place**: per cell, the offset from the grab to the drop point (normalised by the image
//!   side), read at the chosen cell;
//! - **grasp**: per cell, logits over the lifts the supervisor weighs
//!   ([`SUPERVISOR_LIFTS`]: a press and two lifting grasps);
//! - **stop**: one logit per image (mean and max of the last features): whether no action helps;
//! - **home**: per cell, the drag to where the material there belongs (the supervisor's rule for
//!   a grabbed point), learned at every cloth cell from `collect`'s home maps (`train
//!   --teach-homes`); a card with `home_reach` drops at that many times the way home instead of
//!   at the place map's drop;
//! - **gain**: per cell, the coverage the policy's own drag from there gains, learned from the
//!   drags of its DAgger rollouts: where the chosen cell's gain is below [`GAIN_STOP_BELOW`], the
//!   policy stops rather than make the cloth worse. (Runs saved before it have no gain map; a run
//!   that learned from no rollout's drags does not use it: `ModelCard::gain_learned`.)
//!
//! Trained on the supervisor's choices ([`crate::eval::collect`]): the pick on a Gaussian at its
//! grab (or a mixture at every drag taught), the place and grasp where that Gaussian is, the stop
//! on every state, the gain at every drag a rolled-out policy made.

use super::model::{cell_centres, trunk_forward, Trunk, KEYPOINT_WIDTH};
use crate::sim::scenario::SUPERVISOR_LIFTS;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, Linear, LinearConfig, Relu};
use burn::prelude::*;
use burn::tensor::activation::{log_sigmoid, log_softmax, softmax};
use burn::tensor::TensorData;
use serde::{Deserialize, Serialize};

/// Channels of the policy's features (its trunk's quarter-resolution layers) unless `train
/// --width` says otherwise: the keypoint network's. A card records its run's (`ModelCard::width`).
pub const DEFAULT_WIDTH: usize = KEYPOINT_WIDTH;

/// What a policy network is built of beyond its kind: the inputs it sees and its features'
/// channels (a card's `inputs` and `width`). Inputs alone mean the default width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyShape {
    pub inputs: PolicyInputs,
    pub width: usize,
}

impl From<PolicyInputs> for PolicyShape {
    fn from(inputs: PolicyInputs) -> Self {
        Self { inputs, width: DEFAULT_WIDTH }
    }
}

/// Grasp classes: index `k` lifts [`SUPERVISOR_LIFTS`]`[k]`.
pub const GRASPS: usize = SUPERVISOR_LIFTS.len();

/// What the policy sees.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PolicyInputs {
    /// The colour image.
    #[default]
    #[serde(rename = "rgb")]
    Rgb,
    /// The colour image and the depth image (height above the farthest point seen).
    #[serde(rename = "rgb+depth")]
    RgbDepth,
}

impl PolicyInputs {
    pub fn channels(self) -> usize {
        match self {
            Self::Rgb => 3,
            Self::RgbDepth => 4,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "rgb",
            Self::RgbDepth => "rgb+depth",
        }
    }
}

impl std::str::FromStr for PolicyInputs {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rgb" => Ok(Self::Rgb),
            "rgb+depth" | "rgbd" => Ok(Self::RgbDepth),
            _ => Err(format!("inputs are rgb or rgb+depth, not {s:?}")),
        }
    }
}

/// Dilations of the context layers (they see 131 px around a cell), then a 3×3 refinement.
const DILATIONS: [usize; 5] = [1, 2, 4, 8, 1];
/// Standard deviation of the Gaussian the pick map is taught, in cells.
const PICK_SIGMA_CELLS: f32 = 1.0;
/// Weights of the place (squared offset error, normalised units), grasp and stop terms beside
/// the pick's cross-entropy: an offset 0.1 of the side off costs as much as a wrong grasp.
const PLACE_WEIGHT: f32 = 100.0;
const GRASP_WEIGHT: f32 = 1.0;
const STOP_WEIGHT: f32 = 1.0;
/// The gain's squared error (coverage units; gains are a few hundredths) weighs like the place's.
const GAIN_WEIGHT: f32 = 100.0;
/// A policy trained on homes drops this many times the way home from its grab: where the material
/// belongs (the supervisor's first candidate; its choice overshoots by a quarter as often).
pub const HOME_REACH: f32 = 1.0;
/// The home map's squared offset error, averaged over a state's cloth points, weighs like the
/// place at the grab.
const HOME_WEIGHT: f32 = PLACE_WEIGHT;
/// A policy with a gain map stops where the gain it predicts at its pick is below this: the drag
/// would leave the cloth less covered than it is. The default of a run's card
/// (`ModelCard::gain_stop_below`), which may set another.
pub const GAIN_STOP_BELOW: f32 = 0.0;

#[derive(Module, Debug)]
pub struct PolicyNet {
    /// C → 16 channels, 5×5, stride 2.
    stem: Conv2d,
    /// 16 → 32, 3×3, stride 2: the maps' quarter resolution.
    down: Conv2d,
    /// 3×3 at [`DILATIONS`]; the first also takes two channels of image coordinates (a place is
    /// where the flat cloth lies, not a feature).
    context: Vec<Conv2d>,
    norms: Vec<BatchNorm>,
    /// 1×1 to 1 pick logit, 2 place offsets and [`GRASPS`] grasp logits per cell.
    head: Conv2d,
    /// Mean and max of the last features → the stop logit.
    stop: Linear,
    /// 1×1 to the gain per cell (absent in runs saved before it).
    gain: Option<Conv2d>,
    /// 1×1 to the home offset per cell (only in runs taught the homes).
    home: Option<Conv2d>,
    relu: Relu,
}

/// The network's answer for a batch, as maps (`h × w` cells at a quarter of the input side).
#[derive(Clone)]
pub struct PolicyMaps {
    /// `[n, h, w]` pick logits.
    pub pick: Tensor<3>,
    /// `[n, 2, h, w]` drop minus grab, normalised by the image side.
    pub place: Tensor<4>,
    /// `[n, GRASPS, h, w]` grasp logits.
    pub grasp: Tensor<4>,
    /// `[n]` stop logits.
    pub stop: Tensor<1>,
    /// `[n, h, w]` coverage gains (networks with a gain map).
    pub gain: Option<Tensor<3>>,
    /// `[n, 2, h, w]` per cell, where the material there belongs less where it is, normalised by
    /// the image side (networks with a home map).
    pub home: Option<Tensor<4>>,
}

/// The supervisor's action on one state, as the network is taught it (image-normalised).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyTarget {
    /// Grab u, v and drop u, v over the image side.
    pub motion: [f32; 4],
    /// Index into [`SUPERVISOR_LIFTS`].
    pub grasp: usize,
    /// No action helps (the supervisor leaves the cloth alone).
    pub stop: bool,
    /// The drags taught at this state, sharing the pick target by their weights (summing to 1):
    /// the weighed motions that help ([`crate::learn::data::ImageSet::with_candidate_temperature`]).
    /// Empty: `motion` and `grasp` alone.
    pub taught: Vec<Taught>,
    /// In a policy's rollout, the drag the policy made from here: its grab (u, v) and the
    /// coverage it gained, what the gain map learns (none elsewhere). The supervisor's weighed
    /// drags are not taught to it: from the same cell they gain where the policy's own drag,
    /// to its own place, may lose, and a map of one value per cell cannot tell the two apart.
    pub gains: Vec<([f32; 2], f32)>,
    /// Where the material at cloth points belongs, `[u, v, home_u, home_v]` (image-normalised):
    /// the home map learns the drag from each point to its home, the supervisor's rule, at every
    /// cloth point (empty: not taught).
    pub homes: Vec<[f32; 4]>,
}

/// One drag taught at a state, and its share of the state's target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taught {
    pub motion: [f32; 4],
    pub grasp: usize,
    pub weight: f32,
}

impl PolicyTarget {
    /// The drags taught, with their shares: [`Self::taught`], or the choice alone.
    pub fn drags(&self) -> Vec<Taught> {
        if self.taught.is_empty() {
            vec![Taught { motion: self.motion, grasp: self.grasp, weight: 1.0 }]
        } else {
            self.taught.clone()
        }
    }
}

/// One decoded answer: the motion (normalised), the grasp class, the stop probability and the
/// gain predicted at the pick (networks with a gain map).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyDecision {
    pub motion: [f32; 4],
    pub grasp: usize,
    pub stop_p: f32,
    pub gain: Option<f32>,
    /// The home offset at the pick (networks with a home map): the drag home, normalised.
    pub home: Option<[f32; 2]>,
}

impl PolicyDecision {
    /// Whether the policy leaves the cloth alone: it judges stopping likelier than
    /// `stop_threshold`, or the drag it would make gains less than `gain_below`.
    pub fn stops(&self, stop_threshold: f32, gain_below: f32) -> bool {
        self.stop_p > stop_threshold || self.gain.is_some_and(|g| g < gain_below)
    }

    /// The decision dropping at `reach` times the way home from the grab, not at the place map's
    /// drop (unchanged without a home map).
    pub fn dropping_home(self, reach: f32) -> Self {
        match self.home {
            Some([du, dv]) => {
                let [u, v, _, _] = self.motion;
                Self { motion: [u, v, u + reach * du, v + reach * dv], ..self }
            }
            None => self,
        }
    }
}

impl PolicyNet {
    /// A fresh network of [`DEFAULT_WIDTH`] channels.
    pub fn new(inputs: PolicyInputs, device: &Device) -> Self {
        Self::with_width(inputs, DEFAULT_WIDTH, device)
    }

    /// A fresh network whose features have `width` channels.
    pub fn with_width(inputs: PolicyInputs, width: usize, device: &Device) -> Self {
        let Trunk { stem, down, context, norms } = Trunk::new(inputs.channels(), width, &DILATIONS, device);
        Self {
            stem,
            down,
            context,
            norms,
            head: Conv2dConfig::new([width, 3 + GRASPS], [1, 1]).init(device),
            stop: LinearConfig::new(2 * width, 1).init(device),
            gain: Some(gain_head(width, device)),
            // Only a run taught the homes has one ([`Self::with_home`]): measured, it dropped
            // worse than the place map (docs/experiments.md, 2026-12-24).
            home: None,
            relu: Relu::new(),
        }
    }

    /// The network as runs saved before the gain map were: without it (nor the home map).
    pub fn without_gain(self) -> Self {
        Self { gain: None, home: None, ..self }
    }

    /// The network with a home map (`train --teach-homes`), a fresh one where it had none.
    pub fn with_home(self, device: &Device) -> Self {
        match self.home {
            Some(_) => self,
            None => Self { home: Some(home_head(self.width(), device)), ..self },
        }
    }

    pub fn has_home(&self) -> bool {
        self.home.is_some()
    }

    /// The network with a gain map, a fresh one where it had none (a run of before it, trained on).
    pub fn with_gain(self, device: &Device) -> Self {
        match self.gain {
            Some(_) => self,
            None => Self { gain: Some(gain_head(self.width(), device)), ..self },
        }
    }

    pub fn has_gain(&self) -> bool {
        self.gain.is_some()
    }

    /// Input channels the stem takes (3: rgb, 4: rgb+depth).
    pub fn channels(&self) -> usize {
        self.stem.weight.dims()[1]
    }

    /// Channels of its features (what the heads read), read without initialising the head:
    /// Burn initialises parameters lazily, in the order they are first read, so reading one
    /// early would change a fresh network's draws.
    pub fn width(&self) -> usize {
        self.head.weight.lazy_shape()[1]
    }

    pub fn maps(&self, x: Tensor<4>) -> PolicyMaps {
        let x = trunk_forward(&self.stem, &self.down, &self.context, &self.norms, &self.relu, x);
        let [n, _, h, w] = x.dims();
        let pooled = Tensor::cat(vec![x.clone().mean_dim(3).mean_dim(2), x.clone().max_dim(3).max_dim(2)], 1)
            .reshape([n, 2 * self.width()]);
        let stop = self.stop.forward(pooled).reshape([n]);
        let gain = self.gain.as_ref().map(|g| g.forward(x.clone()).reshape([n, h, w]));
        let home = self.home.as_ref().map(|g| g.forward(x.clone()));
        let y = self.head.forward(x);
        PolicyMaps {
            pick: y.clone().narrow(1, 0, 1).reshape([n, h, w]),
            place: y.clone().narrow(1, 1, 2),
            grasp: y.narrow(1, 3, GRASPS),
            stop,
            gain,
            home,
        }
    }

    /// The training objective: the pick's cross-entropy against a Gaussian at the grab (a
    /// mixture of Gaussians at every taught drag's grab, by their shares), each drag's place
    /// offset's squared error and grasp's cross-entropy weighted by its Gaussian and share (only
    /// on states the supervisor acts on), and the stop's binary cross-entropy on every state.
    pub fn loss(&self, x: Tensor<4>, targets: &[PolicyTarget]) -> Tensor<1> {
        let m = self.maps(x);
        let [n, h, w] = m.pick.dims();
        let device = m.pick.device();
        let cells = h * w;
        let t = |v: Vec<f32>, shape: [usize; 2]| Tensor::<2>::from_data(TensorData::new(v, shape), &device);
        // Every taught drag of the batch in one list: its state, motion, grasp and share (0 on a
        // state where the supervisor stops, which teaches only the stop).
        let (mut owner, mut motion, mut onehot, mut share) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (b, target) in targets.iter().enumerate() {
            for d in target.drags() {
                owner.push(b as i64);
                motion.extend(d.motion);
                onehot.extend((0..GRASPS).map(|k| if k == d.grasp { 1.0 } else { 0.0 }));
                share.push(if target.stop { 0.0 } else { d.weight });
            }
        }
        let drags = owner.len();
        // `[n, drags]`: row b holds the shares of state b's drags.
        let mut mixing = vec![0f32; n * drags];
        for (c, (&b, &p)) in owner.iter().zip(&share).enumerate() {
            mixing[b as usize * drags + c] = p;
        }
        let owner = Tensor::<1, Int>::from_data(TensorData::new(owner, [drags]), &device);
        let motion = t(motion, [drags, 4]);
        let share = t(share, [drags, 1]).reshape([drags]);
        let onehot = Tensor::<3>::from_data(TensorData::new(onehot, [drags, GRASPS, 1]), &device);
        let stops = t(targets.iter().map(|p| if p.stop { 1.0 } else { 0.0 }).collect(), [n, 1]).reshape([n]);
        let acting = targets.iter().filter(|p| !p.stop).count().max(1) as f32;
        let g = gaussian_at(motion.clone().narrow(1, 0, 2), h, w, PICK_SIGMA_CELLS);
        let pick_target = t(mixing, [n, drags]).matmul(g.clone());
        let pick = (pick_target * log_softmax(m.pick.reshape([n, cells]), 1)).sum();
        let offset = (motion.clone().narrow(1, 2, 2) - motion.narrow(1, 0, 2)).reshape([drags, 2, 1]);
        let place_maps = m.place.clone().reshape([n, 2, cells]).select(0, owner.clone());
        let place_err = (place_maps - offset).powi_scalar(2).sum_dim(1).reshape([drags, cells]);
        let place = (place_err * g.clone()).sum_dim(1).reshape([drags]);
        let grasp_maps = log_softmax(m.grasp.reshape([n, GRASPS, cells]), 1).select(0, owner);
        let grasp_ce = (grasp_maps * onehot).sum_dim(1).reshape([drags, cells]).neg();
        let grasp = (grasp_ce * g).sum_dim(1).reshape([drags]);
        let per_drag = (place * PLACE_WEIGHT + grasp * GRASP_WEIGHT) * share;
        let act_loss = (per_drag.sum() - pick) / acting;
        let stop = (stops.clone() * log_sigmoid(m.stop.clone()) + (stops.neg() + 1.0) * log_sigmoid(m.stop.neg()))
            .mean()
            .neg();
        let mut loss = act_loss + stop * STOP_WEIGHT;
        if let Some(home) = m.home.filter(|_| targets.iter().any(|t| !t.homes.is_empty())) {
            loss = loss + home_loss(home, targets) * HOME_WEIGHT;
        }
        match m.gain {
            Some(gain) if targets.iter().any(|t| !t.gains.is_empty()) => loss + gain_loss(gain, targets) * GAIN_WEIGHT,
            _ => loss,
        }
    }

    /// The maps averaged over the square's eight symmetries (test-time augmentation): each
    /// turned or mirrored image's maps turned back, their pick log-probabilities, place offsets
    /// (as vectors, turned back too), grasp and stop logits averaged. A network trained on every
    /// symmetry ([`crate::learn::data::dihedral`]) then answers the same for a turned image.
    pub fn maps_symmetric(&self, x: Tensor<4>) -> PolicyMaps {
        let [n, _, _, _] = x.dims();
        let mut sum: Option<PolicyMaps> = None;
        for code in 0..8u8 {
            let m = self.maps(to_symmetry(x.clone(), code));
            let [_, h, w] = m.pick.dims();
            let pick = from_symmetry(log_softmax(m.pick.reshape([n, h * w]), 1).reshape([n, 1, h, w]), code);
            let gain = m.gain.map(|g| from_symmetry(g.reshape([n, 1, h, w]), code).reshape([n, h, w]));
            let m = PolicyMaps {
                pick: pick.reshape([n, h, w]),
                place: offsets_from_symmetry(m.place, code),
                grasp: from_symmetry(m.grasp, code),
                stop: m.stop,
                gain,
                home: m.home.map(|t| offsets_from_symmetry(t, code)),
            };
            sum = Some(match sum {
                None => m,
                Some(s) => PolicyMaps {
                    pick: s.pick + m.pick,
                    place: s.place + m.place,
                    grasp: s.grasp + m.grasp,
                    stop: s.stop + m.stop,
                    gain: s.gain.zip(m.gain).map(|(a, b)| a + b),
                    home: s.home.zip(m.home).map(|(a, b)| a + b),
                },
            });
        }
        let s = sum.expect("eight symmetries");
        PolicyMaps {
            pick: s.pick / 8.0,
            place: s.place / 8.0,
            grasp: s.grasp / 8.0,
            stop: s.stop / 8.0,
            gain: s.gain.map(|g| g / 8.0),
            home: s.home.map(|g| g / 8.0),
        }
    }

    /// Decodes the symmetry-averaged maps of a batch on the CPU: the most likely cell, refined to
    /// the soft-argmax of its 3×3 neighbourhood, its place offset and grasp, and the stop
    /// probability.
    pub fn decide(&self, x: Tensor<4>) -> Result<Vec<PolicyDecision>, String> {
        self.decide_among(x, 1)
    }

    /// [`Self::decide`], picking among the `peaks` most likely peaks of the pick map the one
    /// whose drag the gain map predicts gains most ([`pick_cell`]).
    pub fn decide_among(&self, x: Tensor<4>, peaks: usize) -> Result<Vec<PolicyDecision>, String> {
        decode(self.maps_symmetric(x), peaks)
    }
}

/// Each image's decision from a batch's maps ([`decode_one`]), grabbing at the cell
/// [`pick_cell`] chooses among `peaks` peaks (1: the most likely).
pub fn decode(m: PolicyMaps, peaks: usize) -> Result<Vec<PolicyDecision>, String> {
    let [n, h, w] = m.pick.dims();
    let read = |t: TensorData| t.convert::<f32>().try_into_vec::<f32>().map_err(|e| format!("{e:?}"));
    let pick = read(m.pick.into_data())?;
    let place = read(m.place.into_data())?;
    let grasp = read(m.grasp.into_data())?;
    let stop = read(m.stop.into_data())?;
    let gain = m.gain.map(|g| read(g.into_data())).transpose()?;
    let home = m.home.map(|g| read(g.into_data())).transpose()?;
    // Image b's part of a batch's map of `len` values an image.
    fn own(m: &[f32], b: usize, len: usize) -> &[f32] {
        &m[b * len..(b + 1) * len]
    }
    let cells = h * w;
    Ok((0..n)
        .map(|b| {
            let best = pick_cell(own(&pick, b, cells), gain.as_deref().map(|g| own(g, b, cells)), w, peaks);
            let mut d = decode_at(
                own(&pick, b, cells),
                own(&place, b, 2 * cells),
                own(&grasp, b, GRASPS * cells),
                stop[b],
                (h, w),
                best,
            );
            d.gain = gain.as_ref().map(|g| g[b * h * w + best]);
            d.home = home.as_ref().map(|g| [g[b * 2 * h * w + best], g[(b * 2 + 1) * h * w + best]]);
            d
        })
        .collect())
}

/// One image's decision from its maps (row-major `h × w` cells; channel-major offsets and grasps).
pub fn decode_one(pick: &[f32], place: &[f32], grasp: &[f32], stop_logit: f32, h: usize, w: usize) -> PolicyDecision {
    decode_at(pick, place, grasp, stop_logit, (h, w), best_cell(pick))
}

/// The cell a policy grabs at: the pick map's most likely cell, or, with a gain map and
/// `peaks` > 1, of the `peaks` most likely local maxima of the pick map (cells no 3×3 neighbour
/// exceeds; ties by the higher index, as [`best_cell`]) the one with the highest gain (ties: the
/// likelier). The most likely drag is one guess of where to act; its gain decides whether to stop,
/// so a policy whose likeliest drag would lose may still make another that gains.
pub fn pick_cell(pick: &[f32], gain: Option<&[f32]>, w: usize, peaks: usize) -> usize {
    let Some(gain) = gain.filter(|_| peaks > 1) else { return best_cell(pick) };
    let h = pick.len() / w;
    let local_max = |c: usize| {
        let (i, j) = (c % w, c / w);
        (j.saturating_sub(1)..(j + 2).min(h))
            .flat_map(|y| (i.saturating_sub(1)..(i + 2).min(w)).map(move |x| y * w + x))
            .all(|o| pick[o] < pick[c] || (pick[o] == pick[c] && o <= c))
    };
    let mut maxima: Vec<usize> = (0..pick.len()).filter(|&c| local_max(c)).collect();
    // Likeliest first; equal likelihoods by the higher index first.
    maxima.sort_by(|&a, &b| pick[b].total_cmp(&pick[a]).then(b.cmp(&a)));
    maxima.truncate(peaks);
    // The first (likeliest) of the highest gains.
    maxima.iter().copied().reduce(|a, c| if gain[c] > gain[a] { c } else { a }).unwrap_or_else(|| best_cell(pick))
}

/// One image's decision grabbing at cell `best` (its 3×3 soft-argmax).
fn decode_at(
    pick: &[f32],
    place: &[f32],
    grasp: &[f32],
    stop_logit: f32,
    (h, w): (usize, usize),
    best: usize,
) -> PolicyDecision {
    let cells = h * w;
    let (bi, bj) = (best % w, best / w);
    // Soft-argmax over the 3×3 neighbourhood: a pick between two cells lands between them.
    let (mut su, mut sv, mut sp) = (0.0f32, 0.0f32, 0.0f32);
    for j in bj.saturating_sub(1)..(bj + 2).min(h) {
        for i in bi.saturating_sub(1)..(bi + 2).min(w) {
            let p = (pick[j * w + i] - pick[best]).exp();
            su += p * (i as f32 + 0.5);
            sv += p * (j as f32 + 0.5);
            sp += p;
        }
    }
    let (u, v) = (su / sp / w as f32, sv / sp / h as f32);
    let (du, dv) = (place[best], place[cells + best]);
    let g = (0..GRASPS).max_by(|&a, &b| grasp[a * cells + best].total_cmp(&grasp[b * cells + best])).unwrap_or(0);
    PolicyDecision {
        motion: [u, v, u + du, v + dv],
        grasp: g,
        stop_p: 1.0 / (1.0 + (-stop_logit).exp()),
        gain: None,
        home: None,
    }
}

/// A fresh 1×1 gain head.
fn gain_head(width: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([width, 1], [1, 1]).init(device)
}

/// A fresh 1×1 home head (two offset channels).
fn home_head(width: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([width, 2], [1, 1]).init(device)
}

/// `[n, 2, h, w]` offset maps of a turned image turned back: the cells by [`from_symmetry`],
/// and each offset, a vector, too (a mirror turns its component back, a transpose swaps them).
fn offsets_from_symmetry(t: Tensor<4>, code: u8) -> Tensor<4> {
    let t = from_symmetry(t, code);
    let (mut du, mut dv) = (t.clone().narrow(1, 0, 1), t.narrow(1, 1, 1));
    if code & 1 != 0 {
        du = du.neg();
    }
    if code & 2 != 0 {
        dv = dv.neg();
    }
    if code & 4 != 0 {
        Tensor::cat(vec![dv, du], 1)
    } else {
        Tensor::cat(vec![du, dv], 1)
    }
}

/// The most likely cell of a pick map (the last of equal maxima).
fn best_cell(pick: &[f32]) -> usize {
    (0..pick.len()).max_by(|&a, &b| pick[a].total_cmp(&pick[b])).unwrap_or(0)
}

/// Mean over the states with weighed motions of the gain map's squared error at each motion's
/// grab (a Gaussian of [`PICK_SIGMA_CELLS`] there), every motion of a state weighing alike.
fn gain_loss(gain: Tensor<3>, targets: &[PolicyTarget]) -> Tensor<1> {
    let [n, h, w] = gain.dims();
    let device = gain.device();
    let (mut owner, mut grab, mut value, mut weight) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (b, t) in targets.iter().enumerate() {
        for &(g, v) in &t.gains {
            owner.push(b as i64);
            grab.extend(g);
            value.push(v);
            weight.push(1.0 / t.gains.len() as f32);
        }
    }
    let k = owner.len();
    let states = targets.iter().filter(|t| !t.gains.is_empty()).count() as f32;
    let owner = Tensor::<1, Int>::from_data(TensorData::new(owner, [k]), &device);
    let grab = Tensor::<2>::from_data(TensorData::new(grab, [k, 2]), &device);
    let value = Tensor::<2>::from_data(TensorData::new(value, [k, 1]), &device);
    let weight = Tensor::<1>::from_data(TensorData::new(weight, [k]), &device);
    let g = gaussian_at(grab, h, w, PICK_SIGMA_CELLS);
    let maps = gain.reshape([n, h * w]).select(0, owner);
    let err = ((maps - value).powi_scalar(2) * g).sum_dim(1).reshape([k]);
    (err * weight).sum() / states
}

/// Mean over the states with homes of the home map's squared error, averaged over the state's
/// points, against each point's drag home (`home − point`), read at the point's cell.
fn home_loss(place: Tensor<4>, targets: &[PolicyTarget]) -> Tensor<1> {
    let [n, _, h, w] = place.dims();
    let device = place.device();
    let (mut at, mut offset, mut weight) = (Vec::new(), Vec::new(), Vec::new());
    for (b, t) in targets.iter().enumerate() {
        for p in &t.homes {
            let cell = |c: f32, side: usize| ((c * side as f32).floor().max(0.0) as usize).min(side - 1);
            at.push((b * h * w + cell(p[1], h) * w + cell(p[0], w)) as i64);
            offset.extend([p[2] - p[0], p[3] - p[1]]);
            weight.push(1.0 / t.homes.len() as f32);
        }
    }
    let k = at.len();
    let states = targets.iter().filter(|t| !t.homes.is_empty()).count() as f32;
    let at = Tensor::<1, Int>::from_data(TensorData::new(at, [k]), &device);
    let offset = Tensor::<2>::from_data(TensorData::new(offset, [k, 2]), &device);
    let weight = Tensor::<1>::from_data(TensorData::new(weight, [k]), &device);
    // `[n·h·w, 2]`: each cell's offset, rows in the order `at` counts them.
    let cells = place.reshape([n, 2, h * w]).swap_dims(1, 2).reshape([n * h * w, 2]);
    let err = (cells.select(0, at) - offset).powi_scalar(2).sum_dim(1).reshape([k]);
    (err * weight).sum() / states
}

/// `[n, c, h, w]` images under [`crate::learn::data::dihedral`]`(code)`: transposed, then
/// mirrored in u (width) and v (height).
fn to_symmetry(x: Tensor<4>, code: u8) -> Tensor<4> {
    let mut x = if code & 4 != 0 { x.swap_dims(2, 3) } else { x };
    if code & 1 != 0 {
        x = x.flip([3]);
    }
    if code & 2 != 0 {
        x = x.flip([2]);
    }
    x
}

/// The inverse of [`to_symmetry`]: mirrors undone, then the transpose.
fn from_symmetry(x: Tensor<4>, code: u8) -> Tensor<4> {
    let mut x = x;
    if code & 1 != 0 {
        x = x.flip([3]);
    }
    if code & 2 != 0 {
        x = x.flip([2]);
    }
    if code & 4 != 0 {
        x.swap_dims(2, 3)
    } else {
        x
    }
}

/// `[n, h·w]`: per image, a Gaussian of `sigma` cells at the normalised `[n, 2]` point, summing
/// to 1 over the cells.
fn gaussian_at(points: Tensor<2>, h: usize, w: usize, sigma: f32) -> Tensor<2> {
    let device = points.device();
    let (u, v) = cell_centres(h, w);
    let grid = |c: Vec<f32>, scale: f32| Tensor::<2>::from_data(TensorData::new(c, [1, h * w]), &device) * scale;
    let pu = points.clone().narrow(1, 0, 1) * w as f32;
    let pv = points.narrow(1, 1, 1) * h as f32;
    let d2 = (grid(u, w as f32) - pu).powi_scalar(2) + (grid(v, h as f32) - pv).powi_scalar(2);
    softmax(d2 * (-0.5 / (sigma * sigma)), 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    /// A fresh network draws the same weights from a seed whether or not its width is read
    /// first (training reads it before the first pass).
    #[test]
    fn reading_the_width_leaves_a_fresh_networks_draws_alone() {
        let device = Device::flex();
        let x = Tensor::<4>::ones([1, 3, 32, 32], &device);
        device.seed(5);
        let plain = PolicyNet::new(PolicyInputs::Rgb, &device).decide(x.clone()).unwrap();
        device.seed(5);
        let net = PolicyNet::new(PolicyInputs::Rgb, &device);
        assert_eq!(net.width(), DEFAULT_WIDTH);
        assert_eq!(net.decide(x).unwrap(), plain);
    }

    #[test]
    fn maps_have_the_documented_shapes_for_both_inputs() {
        let device = Device::flex();
        for (inputs, size) in [(PolicyInputs::Rgb, 64usize), (PolicyInputs::RgbDepth, 96)] {
            let net = PolicyNet::new(inputs, &device);
            assert_eq!(net.channels(), inputs.channels());
            // The keypoint network's trunk (one more context layer), the 1×1 heads, the stop.
            assert_eq!(net.num_params(), if inputs == PolicyInputs::Rgb { 53_800 } else { 54_200 });
            assert_eq!(net.clone().with_home(&device).num_params() - net.num_params(), 2 * DEFAULT_WIDTH + 2);
            let x = Tensor::<4>::random([2, inputs.channels(), size, size], Distribution::Uniform(0.0, 1.0), &device);
            let m = net.maps(x.clone());
            let q = size / 4;
            assert_eq!(m.pick.dims(), [2, q, q]);
            assert_eq!(m.place.dims(), [2, 2, q, q]);
            assert_eq!(m.grasp.dims(), [2, GRASPS, q, q]);
            assert_eq!(m.stop.dims(), [2]);
            let d = net.decide(x).unwrap();
            assert_eq!(d.len(), 2);
            assert!(
                d.iter().all(|d| d.motion[..2].iter().all(|c| (0.0..1.0).contains(c))
                    && d.grasp < GRASPS
                    && (0.0..=1.0).contains(&d.stop_p)),
                "{d:?}"
            );
        }
    }

    #[test]
    fn the_pick_map_is_a_distribution_over_pixels_and_the_target_too() {
        let device = Device::flex();
        let net = PolicyNet::new(PolicyInputs::Rgb, &device);
        let x = Tensor::<4>::random([3, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device);
        let [n, h, w] = net.maps(x.clone()).pick.dims();
        let p = softmax(net.maps(x).pick.reshape([n, h * w]), 1).into_data().try_into_vec::<f32>().unwrap();
        for b in 0..n {
            let s: f32 = p[b * h * w..(b + 1) * h * w].iter().sum();
            assert!((s - 1.0).abs() < 1e-4 && p.iter().all(|v| *v >= 0.0), "image {b} sums to {s}");
        }
        let pts = Tensor::<2>::from_data(TensorData::new(vec![0.3f32, 0.7], [1, 2]), &device);
        let g = gaussian_at(pts, 16, 16, 1.0).into_data().try_into_vec::<f32>().unwrap();
        let peak = (0..256).max_by(|&a, &b| g[a].total_cmp(&g[b])).unwrap();
        assert_eq!((peak % 16, peak / 16), (4, 11), "0.3·16 = 4.8 → cell 4; 0.7·16 = 11.2 → cell 11");
        assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }

    #[test]
    fn decoding_reads_the_peak_its_offset_and_grasp() {
        let (h, w) = (8usize, 8usize);
        let mut pick = vec![0f32; h * w];
        pick[5 * w + 2] = 40.0;
        let mut place = vec![0f32; 2 * h * w];
        place[5 * w + 2] = 0.25;
        place[h * w + 5 * w + 2] = -0.125;
        let mut grasp = vec![0f32; GRASPS * h * w];
        grasp[2 * h * w + 5 * w + 2] = 3.0;
        let d = decode_one(&pick, &place, &grasp, 2.0, h, w);
        let (u, v) = (2.5 / 8.0, 5.5 / 8.0);
        assert!((d.motion[0] - u).abs() < 1e-4 && (d.motion[1] - v).abs() < 1e-4, "{d:?}");
        assert!((d.motion[2] - (u + 0.25)).abs() < 1e-4 && (d.motion[3] - (v - 0.125)).abs() < 1e-4);
        assert_eq!(d.grasp, 2);
        assert!((d.stop_p - 1.0 / (1.0 + (-2f32).exp())).abs() < 1e-6);
        // Two equal neighbours: the pick lands between them.
        pick[5 * w + 3] = 40.0;
        let d = decode_one(&pick, &place, &grasp, 0.0, h, w);
        assert!((d.motion[0] - 3.0 / 8.0).abs() < 1e-3, "{d:?}");
    }

    #[test]
    fn a_policy_picks_among_its_likeliest_peaks_the_one_that_gains_most() {
        let (h, w) = (8usize, 8usize);
        let mut pick = vec![0f32; h * w];
        let mut gain = vec![0.5f32; h * w];
        // The likeliest peak, a neighbour on its shoulder, a second and a third peak.
        let (first, shoulder, second, third) = (w + 1, w + 2, 5 * w + 5, 7 * w);
        for (c, p, g) in [(first, 9.0, -0.02), (shoulder, 8.0, 0.9), (second, 7.0, 0.03), (third, 6.0, 0.06)] {
            pick[c] = p;
            gain[c] = g;
        }
        assert_eq!(pick_cell(&pick, Some(&gain), w, 1), first, "one peak: the likeliest");
        assert_eq!(pick_cell(&pick, None, w, 3), first, "no gain map: the likeliest");
        assert_eq!(pick_cell(&pick, Some(&gain), w, 2), second, "a shoulder of a peak is not a peak");
        assert_eq!(pick_cell(&pick, Some(&gain), w, 3), third);
        // Equal gains: the likelier.
        gain[third] = 0.03;
        assert_eq!(pick_cell(&pick, Some(&gain), w, 3), second);
        // The decision grabs there, with that cell's offset and gain.
        let maps = |t: Vec<f32>, c: usize| Tensor::<4>::from_data(TensorData::new(t, [1, c, h, w]), &Device::flex());
        let mut place = vec![0f32; 2 * h * w];
        place[second] = 0.25;
        let m = PolicyMaps {
            pick: maps(pick, 1).reshape([1, h, w]),
            place: maps(place, 2),
            grasp: maps(vec![0.0; GRASPS * h * w], GRASPS),
            stop: Tensor::<1>::zeros([1], &Device::flex()),
            gain: Some(maps(gain, 1).reshape([1, h, w])),
            home: None,
        };
        let d = decode(m.clone(), 2).unwrap()[0];
        assert_eq!(d.gain, Some(0.03));
        assert!((d.motion[0] - 5.5 / 8.0).abs() < 1e-3 && (d.motion[2] - d.motion[0] - 0.25).abs() < 1e-6, "{d:?}");
        assert_eq!(decode(m, 1).unwrap()[0].gain, Some(-0.02), "decode grabs at the likeliest");
    }

    #[test]
    fn the_symmetric_maps_answer_a_turned_image_with_the_turned_decision() {
        let device = Device::flex();
        device.seed(7);
        let mut net = PolicyNet::new(PolicyInputs::Rgb, &device).with_home(&device);
        // A fresh network's pick map is nearly flat (its likeliest cell leads by a few float
        // steps, or ties), and a near tie may turn into either cell under rounding: the pick
        // logits made steeper, and an image drawn with a clear likeliest cell.
        let steeper: Vec<f32> = (0..3 + GRASPS).map(|c| if c == 0 { 1000.0 } else { 1.0 }).collect();
        let steeper =
            Tensor::<1>::from_data(TensorData::new(steeper, [3 + GRASPS]), &device).reshape([3 + GRASPS, 1, 1, 1]);
        net.head.weight = net.head.weight.map(|w| w * steeper);
        let lead = |x: &Tensor<4>| {
            let mut p = net.maps_symmetric(x.clone()).pick.into_data().try_into_vec::<f32>().unwrap();
            p.sort_by(|a, b| b.total_cmp(a));
            p[0] - p[1]
        };
        let x = (0..16)
            .map(|_| Tensor::<4>::random([1, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device))
            .find(|x| lead(x) > 1e-3)
            .expect("an image with one likeliest cell");
        let m = net.maps_symmetric(x.clone());
        let a = net.decide(x.clone()).unwrap()[0];
        let close = |p: Tensor<4>, q: Tensor<4>, what: &str, code: u8| {
            let (p, q) = (p.into_data().try_into_vec::<f32>().unwrap(), q.into_data().try_into_vec::<f32>().unwrap());
            let worst = p.iter().zip(&q).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-4, "code {code}: the {what} map is off by {worst} turned");
        };
        for code in [1u8, 4, 6] {
            let turned = to_symmetry(x.clone(), code);
            // Every cell's pick, grasp and gain: the turned image's maps are the maps turned.
            let t = net.maps_symmetric(turned.clone());
            let [n, h, w] = t.pick.dims();
            let cells = |t: Tensor<3>| t.reshape([n, 1, h, w]);
            close(cells(t.pick), to_symmetry(cells(m.pick.clone()), code), "pick", code);
            close(t.grasp, to_symmetry(m.grasp.clone(), code), "grasp", code);
            close(cells(t.gain.unwrap()), to_symmetry(cells(m.gain.clone().unwrap()), code), "gain", code);
            let b = net.decide(turned).unwrap()[0];
            // The drop at the place map's offset and the one home, turned as points are.
            for (a, b) in [(a, b), (a.dropping_home(1.0), b.dropping_home(1.0))] {
                let (g, d) = (
                    crate::learn::data::dihedral([a.motion[0], a.motion[1]], code),
                    crate::learn::data::dihedral([a.motion[2], a.motion[3]], code),
                );
                let want = [g[0], g[1], d[0], d[1]];
                assert!(
                    want.iter().zip(b.motion).all(|(w, m)| (w - m).abs() < 2e-3),
                    "code {code}: {:?} against {want:?}",
                    b.motion
                );
            }
            assert_ne!(a.dropping_home(1.0).motion, a.motion, "the home map has its own offsets");
            assert!((a.stop_p - b.stop_p).abs() < 1e-4 && a.grasp == b.grasp);
            assert!((a.gain.unwrap() - b.gain.unwrap()).abs() < 1e-4, "{a:?} against {b:?}");
        }
    }

    #[test]
    fn the_loss_of_the_choice_alone_is_its_definition_computed_cell_by_cell() {
        // The batched objective against the documented one, written out per state and cell:
        // pick cross-entropy against the Gaussian, place and grasp under it, only where the
        // supervisor acts; the stop's binary cross-entropy on every state.
        let device = Device::flex();
        device.seed(11);
        let net = PolicyNet::new(PolicyInputs::Rgb, &device);
        let x = Tensor::<4>::random([3, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device);
        let t = |motion: [f32; 4], grasp: usize, stop: bool| PolicyTarget {
            motion,
            grasp,
            stop,
            taught: Vec::new(),
            gains: Vec::new(),
            homes: Vec::new(),
        };
        let targets =
            [t([0.2, 0.3, 0.6, 0.5], 1, false), t([0.5, 0.5, 0.5, 0.5], 0, true), t([0.8, 0.1, 0.4, 0.4], 2, false)];
        let got = net.loss(x.clone(), &targets).into_scalar::<f32>();
        let m = net.maps(x);
        let [n, h, w] = m.pick.dims();
        let cells = h * w;
        let v = |t: Tensor<4>| t.into_data().try_into_vec::<f32>().unwrap();
        let (pick, place, grasp) = (v(m.pick.reshape([n, 1, h, w])), v(m.place), v(m.grasp));
        let stop = m.stop.into_data().try_into_vec::<f32>().unwrap();
        let log_softmax = |z: &[f32]| {
            let mx = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let lse = mx + z.iter().map(|a| (a - mx).exp()).sum::<f32>().ln();
            z.iter().map(|a| a - lse).collect::<Vec<f32>>()
        };
        let (mut act, mut acting, mut stop_ce) = (0.0f32, 0.0f32, 0.0f32);
        for (b, tg) in targets.iter().enumerate() {
            let grab = Tensor::<2>::from_data(TensorData::new(tg.motion[..2].to_vec(), [1, 2]), &device);
            let g = gaussian_at(grab, h, w, PICK_SIGMA_CELLS).into_data().try_into_vec::<f32>().unwrap();
            let lp = log_softmax(&pick[b * cells..(b + 1) * cells]);
            let (du, dv) = (tg.motion[2] - tg.motion[0], tg.motion[3] - tg.motion[1]);
            let mut per = 0.0;
            for c in 0..cells {
                let (pu, pv) = (place[(b * 2) * cells + c], place[(b * 2 + 1) * cells + c]);
                let z: Vec<f32> = (0..GRASPS).map(|k| grasp[(b * GRASPS + k) * cells + c]).collect();
                per += g[c]
                    * (-lp[c] + PLACE_WEIGHT * ((pu - du).powi(2) + (pv - dv).powi(2))
                        - GRASP_WEIGHT * log_softmax(&z)[tg.grasp]);
            }
            if !tg.stop {
                act += per;
                acting += 1.0;
            }
            let (s, z) = (if tg.stop { 1.0 } else { 0.0 }, stop[b]);
            let log_sig = |a: f32| -(1.0 + (-a).exp()).ln();
            stop_ce -= s * log_sig(z) + (1.0 - s) * log_sig(-z);
        }
        let want = act / acting + STOP_WEIGHT * stop_ce / n as f32;
        assert!((got - want).abs() < 1e-4 * want.abs(), "{got} against {want}");
    }

    #[test]
    fn the_homes_add_their_definition_the_home_maps_error_at_each_points_cell() {
        let device = Device::flex();
        device.seed(13);
        let net = PolicyNet::new(PolicyInputs::Rgb, &device).with_home(&device);
        let x = Tensor::<4>::random([2, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device);
        let bare = |motion: [f32; 4]| PolicyTarget {
            motion,
            grasp: 0,
            stop: false,
            taught: Vec::new(),
            gains: Vec::new(),
            homes: Vec::new(),
        };
        let plain = [bare([0.2, 0.3, 0.6, 0.5]), bare([0.7, 0.6, 0.4, 0.4])];
        // Two points in the first state (one beyond the image's edge at home), three in the second.
        let homes = [
            vec![[0.1, 0.1, 0.3, 0.2], [0.55, 0.9, 1.2, 0.8]],
            vec![[0.5, 0.5, 0.5, 0.5], [0.99, 0.01, 0.7, 0.2], [0.3, 0.6, 0.1, 0.65]],
        ];
        let with: Vec<PolicyTarget> =
            plain.iter().zip(&homes).map(|(t, h)| PolicyTarget { homes: h.clone(), ..t.clone() }).collect();
        let added = net.loss(x.clone(), &with).into_scalar::<f32>() - net.loss(x.clone(), &plain).into_scalar::<f32>();
        let place = net.maps(x).home.unwrap().into_data().try_into_vec::<f32>().unwrap();
        let (h, w) = (8usize, 8usize);
        let mut want = 0.0;
        for (b, hs) in homes.iter().enumerate() {
            let mut per = 0.0;
            for p in hs {
                let c = ((p[1] * h as f32) as usize) * w + (p[0] * w as f32) as usize;
                let (pu, pv) = (place[(b * 2) * h * w + c], place[(b * 2 + 1) * h * w + c]);
                per += ((pu - (p[2] - p[0])).powi(2) + (pv - (p[3] - p[1])).powi(2)) / hs.len() as f32;
            }
            want += HOME_WEIGHT * per / homes.len() as f32;
        }
        assert!(want > 1.0 && (added - want).abs() < 1e-3 * want, "{added} against {want}");
    }

    #[test]
    fn taught_drags_share_the_pick_map_and_each_teaches_its_own_place() {
        use burn::optim::{AdamConfig, GradientsParams};
        let device = Device::flex().autodiff();
        device.seed(5);
        let x = Tensor::<4>::random([1, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device);
        let chosen = Taught { motion: [0.2, 0.2, 0.5, 0.3], grasp: 0, weight: 0.7 };
        let other = Taught { motion: [0.8, 0.7, 0.6, 0.9], grasp: 2, weight: 0.3 };
        let alone = PolicyTarget {
            motion: chosen.motion,
            grasp: 0,
            stop: false,
            taught: Vec::new(),
            gains: Vec::new(),
            homes: Vec::new(),
        };
        let net = PolicyNet::new(PolicyInputs::Rgb, &device);
        // The choice taught alone or as the only drag is the same objective.
        let one = PolicyTarget { taught: vec![Taught { weight: 1.0, ..chosen }], ..alone.clone() };
        let (a, b) = (
            net.loss(x.clone(), std::slice::from_ref(&alone)).into_scalar::<f32>(),
            net.loss(x.clone(), &[one]).into_scalar::<f32>(),
        );
        assert!((a - b).abs() < 1e-5 * a.abs(), "{a} against {b}");
        let both = [PolicyTarget { taught: vec![chosen, other], ..alone }];
        let mut net = net;
        let mut optim: burn::optim::ModuleOptimizer = AdamConfig::new().init();
        for _ in 0..150 {
            let l = net.loss(x.clone(), &both);
            let grads = GradientsParams::from_grads(l.backward(), &net);
            net = optim.step(3e-3, net, grads);
        }
        let m = net.maps(x);
        let [_, h, w] = m.pick.dims();
        let p = softmax(m.pick.reshape([1, h * w]), 1).into_data().try_into_vec::<f32>().unwrap();
        let place = m.place.into_data().try_into_vec::<f32>().unwrap();
        let grasp = m.grasp.into_data().try_into_vec::<f32>().unwrap();
        let cell = |t: &Taught| ((t.motion[1] * h as f32) as usize) * w + (t.motion[0] * w as f32) as usize;
        let near = |t: &Taught| {
            let (ci, cj) = (cell(t) % w, cell(t) / w);
            (0..h * w).filter(|c| (c % w).abs_diff(ci) <= 1 && (c / w).abs_diff(cj) <= 1).map(|c| p[c]).sum::<f32>()
        };
        let (pc, po) = (near(&chosen), near(&other));
        assert!(pc > po && po > 0.15 && pc + po > 0.8, "pick mass near the drags: {pc}, {po}");
        for t in [chosen, other] {
            let c = cell(&t);
            let want = [t.motion[2] - t.motion[0], t.motion[3] - t.motion[1]];
            let got = [place[c], place[h * w + c]];
            assert!((got[0] - want[0]).abs() < 0.08 && (got[1] - want[1]).abs() < 0.08, "{got:?} against {want:?}");
            let g = (0..GRASPS).max_by(|&a, &b| grasp[a * h * w + c].total_cmp(&grasp[b * h * w + c])).unwrap();
            assert_eq!(g, t.grasp);
        }
    }

    #[test]
    fn the_loss_falls_when_the_maps_learn_the_target_and_stops_train_only_the_stop() {
        use burn::optim::{AdamConfig, GradientsParams};
        let device = Device::flex().autodiff();
        device.seed(3);
        let mut net = PolicyNet::new(PolicyInputs::Rgb, &device);
        let x = Tensor::<4>::random([2, 3, 32, 32], Distribution::Uniform(0.0, 1.0), &device);
        // Of the weighed drags, the one from (0.2, 0.3) gains and the one from (0.75, 0.8) loses.
        let gains = vec![([0.2, 0.3], 0.08), ([0.75, 0.8], -0.05)];
        let targets = [
            PolicyTarget {
                motion: [0.2, 0.3, 0.6, 0.5],
                grasp: 1,
                stop: false,
                taught: Vec::new(),
                gains,
                homes: Vec::new(),
            },
            PolicyTarget {
                motion: [0.5, 0.5, 0.5, 0.5],
                grasp: 0,
                stop: true,
                taught: Vec::new(),
                gains: Vec::new(),
                homes: Vec::new(),
            },
        ];
        let mut optim: burn::optim::ModuleOptimizer = AdamConfig::new().init();
        let first = net.loss(x.clone(), &targets).into_scalar::<f32>();
        for _ in 0..120 {
            let l = net.loss(x.clone(), &targets);
            let grads = GradientsParams::from_grads(l.backward(), &net);
            net = optim.step(3e-3, net, grads);
        }
        let last = net.loss(x.clone(), &targets).into_scalar::<f32>();
        assert!(last < 0.5 * first, "loss {first} → {last}");
        let m = net.maps(x);
        let gain = m.gain.clone().unwrap().into_data().try_into_vec::<f32>().unwrap();
        let [_, h, w] = m.pick.dims();
        let at = |u: f32, v: f32| gain[(v * h as f32) as usize * w + (u * w as f32) as usize];
        assert!((at(0.2, 0.3) - 0.08).abs() < 0.03 && (at(0.75, 0.8) + 0.05).abs() < 0.03, "{gain:?}");
        let d = decode(m, 1).unwrap();
        assert!((d[0].gain.unwrap() - at(0.2, 0.3)).abs() < 0.02, "the gain is read at the pick: {d:?}");
        assert!(!d[0].stops(0.5, GAIN_STOP_BELOW) && d[1].stops(0.5, GAIN_STOP_BELOW), "{d:?}");
        let losing = PolicyDecision { gain: Some(-0.01), ..d[0] };
        assert!(losing.stops(0.5, 0.0) && !losing.stops(0.5, -0.02), "a drag that loses more than allowed stops");
        assert!(d[1].stop_p > 0.5 && d[0].stop_p < 0.5, "{d:?}");
        assert_eq!(d[0].grasp, 1);
        assert!((d[0].motion[0] - 0.2).abs() < 0.1 && (d[0].motion[1] - 0.3).abs() < 0.1, "{d:?}");
    }
}
