//! A trained run folder → grab and drop pixels for images. Batches are split so that no pass
//! exceeds the device's buffer limit (lavapipe: 128 MiB, 16 images of the paper's CNN at 256²).

use super::data::images_tensor;
use super::model::{ModelKind, Net};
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
}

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
        let cpath = card_path(run);
        let text = std::fs::read_to_string(&cpath).map_err(|e| Error::io(&cpath, e))?;
        let card: ModelCard = serde_json::from_str(&text).map_err(|e| Error::InvalidParameter(format!("{}: {e}", cpath.display())))?;
        let wpath = weights_path(run);
        let model = Net::load_weights(card.model, &wpath, &dev.device).map_err(|e| Error::InvalidParameter(format!("{}: {e:?}", wpath.display())))?;
        Ok(Self { card, model, dev: dev.clone() })
    }

    /// Grab u, v and drop u, v in pixels of `size`-pixel images (HWC RGB8).
    pub fn predict_px(&self, images: &[&[u8]], size: u32) -> Result<Vec<[f32; 4]>> {
        if size != self.card.input {
            return Err(Error::InvalidParameter(format!("the model takes {0}×{0} images, not {size}×{size}", self.card.input)));
        }
        if let Some(bad) = images.iter().find(|i| i.len() != (size * size * 3) as usize) {
            return Err(Error::InvalidParameter(format!("an image of {} bytes is not {size}×{size} RGB", bad.len())));
        }
        let out = predict_normalised(&self.model, images, size, &self.dev)?;
        let o = self.card.target_offset;
        Ok(out.into_iter().map(|t| [0, 1, 2, 3].map(|k| (t[k] + o[k]) * size as f32)).collect())
    }
}

/// Normalised predictions of `model` (plain, not autodiff) for `images`, in passes of at most
/// [`LearnDevice::images_per_pass`] images.
pub fn predict_normalised(model: &Net, images: &[&[u8]], size: u32, dev: &LearnDevice) -> Result<Vec<[f32; 4]>> {
    let mut out = Vec::with_capacity(images.len());
    for part in images.chunks(dev.images_per_pass(model.kind(), size).min(64)) {
        let x = images_tensor(part.iter().copied(), size, &dev.device);
        let y = model.forward(x).into_data().try_to_vec::<f32>().map_err(|e| Error::ReadBack(format!("{e:?}")))?;
        out.extend(y.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]));
    }
    Ok(out)
}
