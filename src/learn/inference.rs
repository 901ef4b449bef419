//! A trained run folder → grab and drop pixels for images. Batches are split so that no pass
//! exceeds the device's buffer limit (lavapipe: 128 MiB, 16 images of the paper's CNN at 256²).

use super::data::images_tensor;
use super::model::{ModelKind, Net};
use super::policy::{PolicyDecision, PolicyInputs, PolicyShape, DEFAULT_WIDTH, GAIN_STOP_BELOW};
use super::LearnDevice;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What a run folder records about its best model (`model.json`, beside `model.bpk`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelCard {
    pub model: ModelKind,
    /// Image side the model takes, px.
    pub input: u32,
    /// Epoch (1-based) the saved weights come from, and its validation metrics.
    pub epoch: usize,
    pub val_loss: f32,
    pub val_grab_px: f32,
    pub val_drop_px: f32,
    /// The training samples' mean target, normalised (the trivial baseline's prediction).
    pub train_mean: [f32; 4],
    /// Added to the network's output (normalised): the network learns the offset from it.
    #[serde(default)]
    pub target_offset: [f32; 4],
    pub data: String,
    /// What the network sees (a policy may see depth too; cards before it: rgb).
    #[serde(default)]
    pub inputs: PolicyInputs,
    /// Channels of a policy's features (`train --width`; cards without it: the default). Left
    /// out at the default, so that cards of before it serialise unchanged.
    #[serde(default = "default_width", skip_serializing_if = "is_default_width")]
    pub width: usize,
    /// A policy whose gain map learned from a policy's own drags (DAgger rounds), so that its
    /// gain decides stops; false for earlier cards and where it learned from none.
    // Left out at their defaults, so cards of before them serialise (and export) unchanged.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gain_learned: bool,
    /// Such a policy stops where the gain at its pick is below this ([`GAIN_STOP_BELOW`] unless
    /// the card says otherwise: lower, it acts more and stops fewer harmful drags).
    #[serde(default = "default_gain_stop_below", skip_serializing_if = "is_default_gain_stop_below")]
    pub gain_stop_below: f32,
    /// A policy whose home map learned (`train --teach-homes`) drops at this many times the way
    /// home from its grab ([`super::policy::HOME_REACH`] as trained); absent: at its place map's
    /// drop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub home_reach: Option<f32>,
    /// Such a policy grabs, of its pick map's this many likeliest peaks, at the one whose drag
    /// it predicts gains most (absent: 1, the likeliest; [`super::policy::pick_cell`]).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub gain_peaks: usize,
}

impl ModelCard {
    /// The policy's inputs and width, as the card records them.
    pub fn shape(&self) -> PolicyShape {
        PolicyShape { inputs: self.inputs, width: self.width }
    }
}

fn default_width() -> usize {
    DEFAULT_WIDTH
}

fn is_default_width(w: &usize) -> bool {
    *w == DEFAULT_WIDTH
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn default_gain_stop_below() -> f32 {
    GAIN_STOP_BELOW
}

fn is_default_gain_stop_below(g: &f32) -> bool {
    *g == GAIN_STOP_BELOW
}

/// A run folder's `model.json`.
pub fn read_card(run: &Path) -> Result<ModelCard> {
    let cpath = card_path(run);
    let text = std::fs::read_to_string(&cpath).map_err(|e| Error::io(&cpath, e))?;
    serde_json::from_str(&text).map_err(|e| Error::format(&cpath, e.to_string()))
}

pub use crate::eval::smooth::Decision;

/// The safetensors metadata key `export` stores the model card under (JSON).
pub const CARD_METADATA_KEY: &str = "cloth_gpu.card";

/// A policy stops where it judges stopping likelier than not.
pub const STOP_THRESHOLD: f32 = 0.5;

pub fn card_path(run: &Path) -> PathBuf {
    run.join("model.json")
}

pub fn weights_path(run: &Path) -> PathBuf {
    run.join("model.bpk")
}

/// A loaded model on a device.
pub struct Predictor {
    pub card: ModelCard,
    model: Net,
    dev: LearnDevice,
}

impl Predictor {
    pub fn load(run: &Path, dev: &LearnDevice) -> Result<Self> {
        let card = read_card(run)?;
        let wpath = weights_path(run);
        let model = Net::load_weights(card.model, card.shape(), &wpath, &dev.device)
            .map_err(|e| Error::format(&wpath, format!("{e:?}")))?;
        Ok(Self { card, model, dev: dev.clone() })
    }

    /// Writes the weights to `out` as safetensors in PyTorch's layout (Burn's PyTorch adapter:
    /// Linear weights transposed, batch-norm gamma/beta named weight/bias), the model card as
    /// JSON in the metadata under [`CARD_METADATA_KEY`]. Atomic: `out` is whole or as it was.
    pub fn export_safetensors(&self, out: &Path) -> Result<()> {
        use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, SafetensorsStore};
        let card = serde_json::to_string(&self.card).expect("a card serialises");
        let mut store = SafetensorsStore::from_file(out)
            .overwrite(true)
            .with_to_adapter(BurnToPyTorchAdapter)
            .metadata(CARD_METADATA_KEY, card);
        // The bare network, as `model.bpk` holds it: no enum level in the tensor names.
        let saved = match &self.model {
            Net::Paper(m) => m.save_into(&mut store),
            Net::Keypoint(m) => m.save_into(&mut store),
            Net::Policy(m) => m.save_into(&mut store),
        };
        saved.map_err(|e| Error::format(out, format!("writing safetensors: {e}")))
    }

    /// Refuses images of `size` the run cannot take: a policy takes any side (resampled to its
    /// own), the pointing networks only the side they were trained at.
    pub fn check_size(&self, size: u32) -> Result<()> {
        if self.card.model != ModelKind::Policy && size != self.card.input {
            return Err(Error::Dataset(format!("the model takes {0}×{0} images, not {size}×{size}", self.card.input)));
        }
        Ok(())
    }

    /// Grab u, v and drop u, v in pixels of `size`-pixel images (HWC RGB8).
    pub fn predict_px(&self, images: &[&[u8]], size: u32) -> Result<Vec<[f32; 4]>> {
        Ok(self.decide(images, size)?.into_iter().map(|d| d.motion_px).collect())
    }

    /// The run's decision for each of `size`-pixel images, in their pixels; a policy sees them
    /// resampled to its side. Images are HWC RGB8, or RGB and height (4 bytes a pixel:
    /// [`super::data::with_height`]) for a policy on rgb+depth.
    pub fn decide(&self, images: &[&[u8]], size: u32) -> Result<Vec<Decision>> {
        self.check_size(size)?;
        let c = self.card.inputs.channels();
        if let Some(bad) = images.iter().find(|i| i.len() != (size * size) as usize * c) {
            if bad.len() == (size * size * 3) as usize && c == 4 {
                return Err(Error::Config(format!(
                    "the model sees {}: it was given rgb images only (predict --depth gives it depth images too)",
                    self.card.inputs.name()
                )));
            }
            return Err(Error::InvalidArgument(format!(
                "an image of {} bytes is not {size}×{size} {}",
                bad.len(),
                self.card.inputs.name()
            )));
        }
        let side = self.card.input;
        let resampled: Vec<std::borrow::Cow<[u8]>> = images
            .iter()
            .map(|&i| if side == size { i.into() } else { super::data::resample_rgb(i, size, side).into() })
            .collect();
        let refs: Vec<&[u8]> = resampled.iter().map(|i| i.as_ref()).collect();
        let peaks = if self.card.gain_learned { self.card.gain_peaks } else { 1 };
        let out = decide_normalised(&self.model, &refs, side, peaks, &self.dev)?;
        let o = self.card.target_offset;
        let lifts = crate::sim::scenario::SUPERVISOR_LIFTS;
        Ok(out
            .into_iter()
            .map(|d| if self.card.gain_learned { d } else { PolicyDecision { gain: None, ..d } })
            .map(|d| match self.card.home_reach {
                Some(reach) => d.dropping_home(reach),
                None => d,
            })
            .map(|d| Decision {
                motion_px: [0, 1, 2, 3].map(|k| (d.motion[k] + o[k]) * size as f32),
                lift_m: lifts[d.grasp.min(lifts.len() - 1)],
                stop: d.stops(STOP_THRESHOLD, self.card.gain_stop_below),
                stop_p: d.stop_p,
                gain: d.gain,
            })
            .collect())
    }
}

/// Normalised predictions of `model` (plain, not autodiff) for `images`, in passes of at most
/// [`LearnDevice::images_per_pass`] images.
pub fn predict_normalised(model: &Net, images: &[&[u8]], size: u32, dev: &LearnDevice) -> Result<Vec<[f32; 4]>> {
    Ok(decide_normalised(model, images, size, 1, dev)?.into_iter().map(|d| d.motion).collect())
}

/// Every network's full decision ([`Net::decide_among`]: a policy picks among `peaks` peaks by
/// their gain, 1 the likeliest) for `images`, in passes as above.
pub fn decide_normalised(
    model: &Net,
    images: &[&[u8]],
    size: u32,
    peaks: usize,
    dev: &LearnDevice,
) -> Result<Vec<PolicyDecision>> {
    let mut out = Vec::with_capacity(images.len());
    for part in images.chunks(dev.images_per_pass(model, size).min(64)) {
        let x = images_tensor(part.iter().copied(), size, &dev.device);
        out.extend(model.decide_among(x, peaks).map_err(Error::ReadBack)?);
    }
    Ok(out)
}
