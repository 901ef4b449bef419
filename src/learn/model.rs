//! The networks that map an image to the smoothing motion. Input `[n, 3, size, size]` in 0..1;
//! output `[n, 4]`: grab u, v and drop u, v divided by the image side.
//!
//! - [`PaperCnn`]: the reference CNN ("Cloth Smoothing Simulation with Vision-to-Motion Skill
//!   Model", section 2), exactly: three valid convolutions with ReLU and max-pooling, then four
//!   fully connected layers regressing the four numbers.
//! - [`KeypointNet`]: ours, fully convolutional: one heatmap per point at a quarter of the image's
//!   resolution and its soft-argmax (the heatmap's expected position). Finding where the corner is
//!   is then the same job everywhere in the image, which 400 training images teach far better
//!   than a dense layer that must learn each position on its own.

use super::policy::{PolicyDecision, PolicyInputs, PolicyNet, PolicyShape, PolicyTarget};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d, Relu};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::TensorData;
use serde::{Deserialize, Serialize};

/// Which network to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The reference CNN, 3,638,356 parameters, 256² images only.
    #[default]
    Paper,
    /// Ours: heatmaps and soft-argmax, 44,194 parameters (352 of them batch-norm running
    /// statistics), any image side divisible by 4.
    Keypoint,
    /// The smoothing policy ([`super::policy`]): pick map, place offsets, grasp and stop, from
    /// rgb or rgb+depth at a side of its own (images of another side are resampled to it).
    Policy,
}

impl ModelKind {
    /// Refuses an image side the network cannot take.
    pub fn check_input(self, size: u32) -> Result<(), String> {
        match self {
            Self::Paper if size as usize != PAPER_INPUT => {
                Err(format!("the paper model takes {PAPER_INPUT}×{PAPER_INPUT} images, not {size}×{size}"))
            }
            Self::Keypoint | Self::Policy if size < 32 || !size.is_multiple_of(4) => {
                Err(format!("the {self:?} model takes image sides divisible by 4 from 32 px, not {size}")
                    .to_lowercase())
            }
            _ => Ok(()),
        }
    }

    /// Bytes of the largest activation one image of side `size` makes in a forward pass of a
    /// network whose features have `width` channels ([`Net::width`]), which decides how many
    /// images one GPU buffer (binding) can hold.
    pub fn largest_activation_bytes(self, size: u32, width: usize) -> u64 {
        match self {
            Self::Paper => PAPER_LARGEST_ACTIVATION_BYTES,
            // The stem's 16 channels at half resolution, or the first context layer's input
            // (the features and two coordinate channels) at a quarter.
            Self::Keypoint | Self::Policy => {
                let (half, quarter) = ((size as u64 / 2).pow(2), (size as u64 / 4).pow(2));
                4 * (16 * half).max((width as u64 + 2) * quarter)
            }
        }
    }

    /// Adam's learning rate `cloth-gpu train` uses unless told: for the paper's CNN the best of
    /// those measured; for the keypoint network the rate its batch-norm form was measured at
    /// (README, both).
    pub fn default_lr(self) -> f64 {
        match self {
            Self::Paper => 3e-4,
            Self::Keypoint | Self::Policy => 1e-3,
        }
    }

    /// Whether the network regresses offsets from the training mean (`TrainConfig::center_targets`):
    /// the paper's dense head does; a soft-argmax already answers in image coordinates.
    pub fn regresses(self) -> bool {
        self == Self::Paper
    }
}

/// Any of the networks, as one Burn module (saved and loaded the same way). Burn's `Module`
/// derive takes the variants unboxed; a net is built once and moved a few times per step, so
/// its size (under 2 KB of handles) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Net {
    Paper(PaperCnn),
    Keypoint(KeypointNet),
    Policy(PolicyNet),
}

impl Net {
    /// A fresh network of `kind` (a policy on rgb).
    pub fn new(kind: ModelKind, device: &Device) -> Self {
        Self::build(kind, PolicyInputs::Rgb, device)
    }

    /// A fresh network of `kind`; `shape` sets a policy's inputs and width (the others take rgb
    /// at their own).
    pub fn build(kind: ModelKind, shape: impl Into<PolicyShape>, device: &Device) -> Self {
        let PolicyShape { inputs, width } = shape.into();
        match kind {
            ModelKind::Paper => Self::Paper(PaperCnn::new(device)),
            ModelKind::Keypoint => Self::Keypoint(KeypointNet::new(device)),
            ModelKind::Policy => Self::Policy(PolicyNet::with_width(inputs, width, device)),
        }
    }

    /// Saves the weights as the bare network (no enum level in the tensor names), so a paper run
    /// saved before there was a choice of network still loads.
    pub fn save_weights(self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
        match self {
            Self::Paper(m) => m.save_file(path),
            Self::Keypoint(m) => m.save_file(path),
            Self::Policy(m) => m.save_file(path),
        }
    }

    /// Loads weights [`Net::save_weights`] wrote for a network of `kind`; another network's
    /// weights are refused (their tensor names differ).
    pub fn load_weights(
        kind: ModelKind,
        shape: impl Into<PolicyShape>,
        path: &std::path::Path,
        device: &Device,
    ) -> Result<Self, burn::store::RecordError> {
        let PolicyShape { inputs, width } = shape.into();
        Ok(match kind {
            ModelKind::Paper => Self::Paper(PaperCnn::new(device).try_load_file(path)?),
            ModelKind::Keypoint => Self::Keypoint(KeypointNet::new(device).try_load_file(path)?),
            // A run taught the homes has a home map, one saved before the gain map no gain map:
            // loaded as it was saved.
            ModelKind::Policy => Self::Policy(match PolicyNet::with_width(inputs, width, device).try_load_file(path) {
                Ok(net) => net,
                Err(e) => PolicyNet::with_width(inputs, width, device)
                    .with_home(device)
                    .try_load_file(path)
                    .or_else(|_| PolicyNet::with_width(inputs, width, device).without_gain().try_load_file(path))
                    .map_err(|_| e)?,
            }),
        })
    }

    /// The network with every head it has today: a policy of before the gain map gets a fresh
    /// one (`train --init` from such a run).
    pub fn with_every_head(self, device: &Device) -> Self {
        match self {
            Self::Policy(p) => Self::Policy(p.with_gain(device)),
            other => other,
        }
    }

    pub fn kind(&self) -> ModelKind {
        match self {
            Self::Paper(_) => ModelKind::Paper,
            Self::Keypoint(_) => ModelKind::Keypoint,
            Self::Policy(_) => ModelKind::Policy,
        }
    }

    /// Input channels (3 but for a policy on rgb+depth).
    pub fn channels(&self) -> usize {
        match self {
            Self::Policy(m) => m.channels(),
            _ => 3,
        }
    }

    /// Channels of the quarter-resolution features of a fully convolutional network (the paper's
    /// CNN has none: 0).
    pub fn width(&self) -> usize {
        match self {
            Self::Policy(m) => m.width(),
            Self::Keypoint(_) => KEYPOINT_WIDTH,
            Self::Paper(_) => 0,
        }
    }

    /// Every network's decision for a batch: grab and drop (normalised; for a regressing network
    /// before its card's offset is added), and for a policy its grasp and stop.
    pub fn decide(&self, x: Tensor<4>) -> Result<Vec<PolicyDecision>, String> {
        self.decide_among(x, 1)
    }

    /// [`Self::decide`], a policy picking among `peaks` peaks of its pick map by their gain
    /// ([`super::policy::pick_cell`]).
    pub fn decide_among(&self, x: Tensor<4>, peaks: usize) -> Result<Vec<PolicyDecision>, String> {
        let motions = match self {
            Self::Policy(m) => return m.decide_among(x, peaks),
            Self::Paper(m) => m.forward(x),
            Self::Keypoint(m) => m.forward(x),
        };
        let y = motions.into_data().try_into_vec::<f32>().map_err(|e| format!("{e:?}"))?;
        Ok(y.chunks_exact(4)
            .map(|c| PolicyDecision { motion: [c[0], c[1], c[2], c[3]], grasp: 0, stop_p: 0.0, gain: None, home: None })
            .collect())
    }

    /// The training objective on a batch and, separately, the MSE of the predicted targets (what
    /// is reported, so that every network's curves compare). `targets` as the network answers
    /// them: `[n, 4]`, normalised.
    /// A policy learns from `actions` (the supervisor's grasps and stops beside the targets) and
    /// reports its objective.
    pub fn loss(&self, x: Tensor<4>, targets: Tensor<2>, actions: &[PolicyTarget]) -> (Tensor<1>, Tensor<1>) {
        let mse = |pred: Tensor<2>, t: Tensor<2>| (pred - t).powi_scalar(2).mean();
        match self {
            Self::Policy(m) => {
                let l = m.loss(x, actions);
                (l.clone(), l)
            }
            Self::Paper(m) => {
                let l = mse(m.forward(x), targets);
                (l.clone(), l)
            }
            Self::Keypoint(m) => {
                let logits = m.heatmaps(x);
                let coords = mse(soft_argmax(logits.clone()), targets.clone());
                // The soft-argmax alone learns slowly from a flat start (its gradient is the
                // distance-weighted spread of a nearly uniform map); the cross-entropy against a
                // Gaussian at the target gives every cell a clear signal.
                let ce = heatmap_cross_entropy(logits, targets, KEYPOINT_TARGET_SIGMA_CELLS);
                (ce + coords.clone() * KEYPOINT_COORD_WEIGHT, coords)
            }
        }
    }
}

/// Standard deviation of the Gaussian the keypoint heatmaps are taught, in heatmap cells (4 px).
const KEYPOINT_TARGET_SIGMA_CELLS: f32 = 1.0;
/// Weight of the coordinates' MSE (normalised units, ~1e-4 when trained) beside the heatmaps'
/// cross-entropy, so that it still pulls the expected position onto the target.
const KEYPOINT_COORD_WEIGHT: f32 = 1000.0;

/// Mean cross-entropy of the softmax of `[n, 2, h, w]` logits against Gaussians of `sigma` cells
/// centred at the `[n, 4]` normalised targets (grab u, v; drop u, v).
pub fn heatmap_cross_entropy(logits: Tensor<4>, targets: Tensor<2>, sigma: f32) -> Tensor<1> {
    let [n, _, h, w] = logits.dims();
    let device = logits.device();
    let (u, v) = cell_centres(h, w);
    // Distances in cells, so the Gaussian is round on a non-square map too.
    let grid = |c: Vec<f32>, scale: f32| Tensor::<3>::from_data(TensorData::new(c, [1, 1, h * w]), &device) * scale;
    let t = targets.reshape([n, 2, 2]);
    let tu = t.clone().narrow(2, 0, 1) * w as f32;
    let tv = t.narrow(2, 1, 1) * h as f32;
    let d2 = (grid(u, w as f32) - tu).powi_scalar(2) + (grid(v, h as f32) - tv).powi_scalar(2);
    let target = softmax(d2 * (-0.5 / (sigma * sigma)), 2);
    let logp = log_softmax(logits.reshape([n, 2, h * w]), 2);
    (target * logp).sum_dim(2).mean().neg()
}

/// The image side the paper's network takes (its 6400-wide first dense layer fixes it).
pub const PAPER_INPUT: usize = 256;

#[derive(Module, Debug)]
pub struct PaperCnn {
    conv1: Conv2d,
    pool1: MaxPool2d,
    conv2: Conv2d,
    pool2: MaxPool2d,
    conv3: Conv2d,
    pool3: MaxPool2d,
    fc1: Linear,
    fc2: Linear,
    fc3: Linear,
    fc4: Linear,
    relu: Relu,
}

impl PaperCnn {
    pub fn new(device: &Device) -> Self {
        Self {
            conv1: Conv2dConfig::new([3, 32], [6, 6]).init(device),
            pool1: MaxPool2dConfig::new([4, 4]).with_strides([4, 4]).init(),
            conv2: Conv2dConfig::new([32, 64], [5, 5]).init(device),
            pool2: MaxPool2dConfig::new([3, 3]).with_strides([3, 3]).init(),
            conv3: Conv2dConfig::new([64, 256], [4, 4]).init(device),
            pool3: MaxPool2dConfig::new([3, 3]).with_strides([3, 3]).init(),
            fc1: LinearConfig::new(256 * 5 * 5, 500).init(device),
            fc2: LinearConfig::new(500, 200).init(device),
            fc3: LinearConfig::new(200, 100).init(device),
            fc4: LinearConfig::new(100, 4).init(device),
            relu: Relu::new(),
        }
    }

    /// The convolutional trunk: `[n, 3, 256, 256]` → `[n, 256, 5, 5]`.
    pub fn features(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.pool1.forward(self.relu.forward(self.conv1.forward(x)));
        let x = self.pool2.forward(self.relu.forward(self.conv2.forward(x)));
        self.pool3.forward(self.relu.forward(self.conv3.forward(x)))
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = self.features(x).flatten::<2>(1, 3);
        let x = self.relu.forward(self.fc1.forward(x));
        let x = self.relu.forward(self.fc2.forward(x));
        let x = self.relu.forward(self.fc3.forward(x));
        self.fc4.forward(x)
    }
}

/// Bytes of the largest activation one image makes in a forward pass (conv1's 32 × 251 × 251
/// output), which decides how many images one GPU buffer (binding) can hold.
pub const PAPER_LARGEST_ACTIVATION_BYTES: u64 = 32 * 251 * 251 * 4;

/// Channels of the keypoint network's quarter-resolution layers.
pub(crate) const KEYPOINT_WIDTH: usize = 32;
/// Dilations of its context layers: together they see 129 px of the image around each heatmap
/// cell, enough to tell the pushed corner from a fold's edge.
const KEYPOINT_DILATIONS: [usize; 4] = [1, 2, 4, 8];

#[derive(Module, Debug)]
pub struct KeypointNet {
    /// 3 → 16 channels, 5×5, stride 2.
    stem: Conv2d,
    /// 16 → 32, 3×3, stride 2: the heatmap's quarter resolution.
    down: Conv2d,
    /// 3×3 at the dilations above; the first also takes two channels of image coordinates, so
    /// that the drop point (where the corner was, a place rather than a feature) can be found.
    context: Vec<Conv2d>,
    /// 1×1 to one heatmap logit per point (grab, drop).
    head: Conv2d,
    /// Batch norms after the stem, the down-sampling and each context layer, before the ReLU.
    /// Without them the network learned half as fast (README).
    norms: Vec<BatchNorm>,
    relu: Relu,
}

impl KeypointNet {
    pub fn new(device: &Device) -> Self {
        let Trunk { stem, down, context, norms } = Trunk::new(3, KEYPOINT_WIDTH, &KEYPOINT_DILATIONS, device);
        Self {
            stem,
            down,
            context,
            head: Conv2dConfig::new([KEYPOINT_WIDTH, 2], [1, 1]).init(device),
            norms,
            relu: Relu::new(),
        }
    }

    /// Heatmap logits `[n, 2, size/4, size/4]`: channel 0 the grab point, 1 the drop point.
    pub fn heatmaps(&self, x: Tensor<4>) -> Tensor<4> {
        self.head.forward(trunk_forward(&self.stem, &self.down, &self.context, &self.norms, &self.relu, x))
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        soft_argmax(self.heatmaps(x))
    }
}

/// The layers of the fully convolutional trunk the keypoint network and the policy share: a 5×5
/// stride-2 stem to 16 channels, a 3×3 stride-2 layer to [`KEYPOINT_WIDTH`] (a quarter of the
/// input's resolution), and 3×3 context layers at the given dilations, the first also taking two
/// channels of image coordinates (a place such as where the corner was is a position, not a
/// feature); a batch norm after each, before its ReLU. Each network holds them as fields of its
/// own, so their weights keep their names.
pub(crate) struct Trunk {
    pub stem: Conv2d,
    pub down: Conv2d,
    pub context: Vec<Conv2d>,
    pub norms: Vec<BatchNorm>,
}

impl Trunk {
    pub fn new(channels: usize, w: usize, dilations: &[usize], device: &Device) -> Self {
        let pad = |p| PaddingConfig2d::Explicit(p, p, p, p);
        let norms = std::iter::once(16)
            .chain(std::iter::repeat_n(w, 1 + dilations.len()))
            .map(|c| BatchNormConfig::new(c).init(device))
            .collect();
        let context = dilations
            .iter()
            .enumerate()
            .map(|(k, &d)| {
                Conv2dConfig::new([if k == 0 { w + 2 } else { w }, w], [3, 3])
                    .with_dilation([d, d])
                    .with_padding(pad(d))
                    .init(device)
            })
            .collect();
        Self {
            stem: Conv2dConfig::new([channels, 16], [5, 5]).with_stride([2, 2]).with_padding(pad(2)).init(device),
            down: Conv2dConfig::new([16, w], [3, 3]).with_stride([2, 2]).with_padding(pad(1)).init(device),
            context,
            norms,
        }
    }
}

/// The trunk's features `[n, KEYPOINT_WIDTH, size/4, size/4]` (see [`Trunk`]).
pub(crate) fn trunk_forward(
    stem: &Conv2d,
    down: &Conv2d,
    context: &[Conv2d],
    norms: &[BatchNorm],
    relu: &Relu,
    x: Tensor<4>,
) -> Tensor<4> {
    let x = relu.forward(norms[0].forward(stem.forward(x)));
    let mut x = relu.forward(norms[1].forward(down.forward(x)));
    let [n, _, h, w] = x.dims();
    let device = x.device();
    for (k, conv) in context.iter().enumerate() {
        if k == 0 {
            let (u, v) = cell_centres(h, w);
            let grid: Vec<f32> = u.iter().chain(&v).map(|c| 2.0 * c - 1.0).collect();
            let coords = Tensor::<4>::from_data(TensorData::new(grid, [1, 2, h, w]), &device).expand([n, 2, h, w]);
            x = Tensor::cat(vec![x, coords], 1);
        }
        x = relu.forward(norms[2 + k].forward(conv.forward(x)));
    }
    x
}

/// Each heatmap's softmax-weighted mean cell centre, normalised to the image side:
/// `[n, 2, h, w]` logits → `[n, 4]` (u, v of channel 0, then of channel 1).
pub fn soft_argmax(logits: Tensor<4>) -> Tensor<2> {
    let [n, _, h, w] = logits.dims();
    let device = logits.device();
    let p = softmax(logits.reshape([n, 2, h * w]), 2);
    let (u, v) = cell_centres(h, w);
    let grid = |c: Vec<f32>| Tensor::<3>::from_data(TensorData::new(c, [1, 1, h * w]), &device);
    let eu = (p.clone() * grid(u)).sum_dim(2);
    let ev = (p * grid(v)).sum_dim(2);
    Tensor::cat(vec![eu, ev], 2).reshape([n, 4])
}

/// Normalised image coordinates (u, v in 0..1) of the centres of an `h × w` grid of cells, row by row.
pub(crate) fn cell_centres(h: usize, w: usize) -> (Vec<f32>, Vec<f32>) {
    let u = (0..h * w).map(|i| ((i % w) as f32 + 0.5) / w as f32).collect();
    let v = (0..h * w).map(|i| ((i / w) as f32 + 0.5) / h as f32).collect();
    (u, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A policy of another width saves and loads at its width and decides as it did; read as
    /// one of the default width, its weights are refused.
    #[test]
    fn a_policy_of_another_width_loads_at_its_width() {
        let device = Device::flex();
        let path = std::env::temp_dir().join(format!("cloth-gpu-width-{}.bpk", std::process::id()));
        let net = PolicyNet::with_width(PolicyInputs::RgbDepth, 12, &device);
        let x = Tensor::<4>::ones([1, 4, 32, 32], &device);
        let want = net.decide(x.clone()).unwrap();
        let m = net.maps(x.clone());
        assert_eq!((net.width(), m.pick.dims(), m.place.dims()), (12, [1, 8, 8], [1, 2, 8, 8]));
        Net::Policy(net).save_weights(&path).unwrap();
        let shape = PolicyShape { inputs: PolicyInputs::RgbDepth, width: 12 };
        let loaded = Net::load_weights(ModelKind::Policy, shape, &path, &device).unwrap();
        assert_eq!((loaded.width(), loaded.decide(x).unwrap()), (12, want));
        assert!(Net::load_weights(ModelKind::Policy, PolicyInputs::RgbDepth, &path, &device).is_err());
        std::fs::remove_file(path).ok();
    }

    /// Policies of three kinds load as they were saved (before the gain map, today's, one taught
    /// the homes), decide as before, and `--init` gives them the gain map.
    #[test]
    fn a_policy_saved_before_the_gain_or_home_map_loads_without_them_and_trains_on_with_them() {
        let device = Device::flex();
        let dir = std::env::temp_dir().join(format!("cloth-gpu-gain-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let x = Tensor::<4>::ones([1, 3, 32, 32], &device);
        let fresh = || PolicyNet::new(PolicyInputs::Rgb, &device);
        for (name, net, gain, home) in [
            ("before-gain", fresh().without_gain(), false, false),
            ("today", fresh(), true, false),
            ("homes", fresh().with_home(&device), true, true),
        ] {
            let path = dir.join(format!("{name}.bpk"));
            let want = net.decide(x.clone()).unwrap();
            Net::Policy(net).save_weights(&path).unwrap();
            let loaded = Net::load_weights(ModelKind::Policy, PolicyInputs::Rgb, &path, &device).unwrap();
            let Net::Policy(p) = &loaded else { panic!("a policy") };
            assert_eq!((p.has_gain(), p.has_home()), (gain, home), "{name}");
            assert_eq!(loaded.decide(x.clone()).unwrap(), want, "{name}: the same network");
            let Net::Policy(p) = loaded.with_every_head(&device) else { panic!("a policy") };
            let d = p.decide(x.clone()).unwrap()[0];
            assert!(p.has_gain() && d.gain.is_some() && p.has_home() == home && d.home.is_some() == home, "{name}");
            assert!(Net::load_weights(ModelKind::Keypoint, PolicyInputs::Rgb, &path, &device).is_err());
        }
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn paper_model_has_the_published_shape() {
        let device = Device::flex();
        let m = PaperCnn::new(&device);
        assert_eq!(m.num_params(), 3_638_356);
        let x = Tensor::<4>::zeros([1, 3, 256, 256], &device);
        assert_eq!(m.features(x.clone()).dims(), [1, 256, 5, 5]);
        assert_eq!(m.forward(x).dims(), [1, 4]);
    }

    #[test]
    fn keypoint_model_answers_inside_the_image_at_any_side() {
        let device = Device::flex();
        let m = KeypointNet::new(&device);
        assert_eq!(m.num_params(), 44_194);
        for size in [64, 256] {
            let x = Tensor::<4>::random([2, 3, size, size], burn::tensor::Distribution::Uniform(0.0, 1.0), &device);
            assert_eq!(m.heatmaps(x.clone()).dims(), [2, 2, size / 4, size / 4]);
            let y = m.forward(x).into_data().try_to_vec::<f32>().unwrap();
            assert_eq!(y.len(), 8);
            assert!(y.iter().all(|c| (0.0..1.0).contains(c)), "a soft-argmax is a mean of cell centres: {y:?}");
        }
        assert!(ModelKind::Keypoint.check_input(30).is_err() && ModelKind::Keypoint.check_input(128).is_ok());
        assert!(ModelKind::Paper.check_input(128).is_err());
    }

    #[test]
    fn soft_argmax_finds_a_peak_and_averages_a_flat_map() {
        let device = Device::flex();
        let (h, w) = (16usize, 8usize);
        // Channel 0 peaks at column 5, row 11; channel 1 is flat.
        let mut logits = vec![0f32; 2 * h * w];
        logits[11 * w + 5] = 50.0;
        let y = soft_argmax(Tensor::<4>::from_data(TensorData::new(logits, [1, 2, h, w]), &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let want = [5.5 / 8.0, 11.5 / 16.0, 0.5, 0.5];
        assert!(y.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-5), "{y:?} against {want:?}");
    }

    #[test]
    fn heatmap_cross_entropy_is_least_for_logits_shaped_like_the_target() {
        let device = Device::flex();
        let (h, w) = (8usize, 8usize);
        let target = Tensor::<2>::from_data(TensorData::new(vec![0.3f32, 0.6, 0.7, 0.2], [1, 4]), &device);
        let ce = |logits: Vec<f32>| {
            heatmap_cross_entropy(
                Tensor::<4>::from_data(TensorData::new(logits, [1, 2, h, w]), &device),
                target.clone(),
                1.0,
            )
            .into_scalar::<f32>()
        };
        // Logits shaped like Gaussians (σ = 1 cell) at given centres, built by hand.
        let (u, v) = cell_centres(h, w);
        let gauss = |centres: [(f32, f32); 2]| {
            let mut l = Vec::new();
            for (tu, tv) in centres {
                l.extend(
                    (0..h * w)
                        .map(|i| -0.5 * ((u[i] - tu) * w as f32).powi(2) - 0.5 * ((v[i] - tv) * h as f32).powi(2)),
                );
            }
            l
        };
        let best = ce(gauss([(0.3, 0.6), (0.7, 0.2)]));
        let shifted = ce(gauss([(0.45, 0.6), (0.7, 0.35)]));
        let flat = ce(vec![0.0; 2 * h * w]);
        assert!(best < shifted && shifted < flat, "matched {best}, shifted {shifted}, flat {flat}");
        assert!((flat - (64f32).ln()).abs() < 1e-4, "a flat map costs log(cells): {flat}");
    }
}
