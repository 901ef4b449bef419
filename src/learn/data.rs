//! The learner's view of a dataset folder: images decoded once into memory (RGB8, so 3000 samples at
//! 256² take 590 MB), targets normalised to the image size, a deterministic train/validation split,
//! and batches as tensors.

use crate::dataset::{DatasetDir, Sample};
use crate::rng::SplitMix64;
use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};
use std::path::Path;

/// Images and targets of a dataset, in id order.
pub struct ImageSet {
    /// Image side, pixels.
    pub size: u32,
    /// `size² × 3` bytes per image, HWC.
    pub images: Vec<Vec<u8>>,
    /// `[grab_u, grab_v, drop_u, drop_v] / size` per image.
    pub targets: Vec<[f32; 4]>,
    pub samples: Vec<Sample>,
    /// SHA-256 of the dataset's `labels.csv` (empty for a set built in memory).
    pub labels_sha256: String,
}

impl ImageSet {
    /// Loads every image of `dir` (on all cores); an unreadable image is an error naming it.
    pub fn load(dir: &Path) -> Result<Self> {
        let ds = DatasetDir::open(dir)?;
        let images = load_images(&ds)?;
        let s = ds.size as f32;
        let targets = ds.samples.iter().map(|r| [r.grab_px[0] / s, r.grab_px[1] / s, r.drop_px[0] / s, r.drop_px[1] / s]).collect();
        Ok(Self { size: ds.size, images, targets, samples: ds.samples, labels_sha256: ds.labels_sha256 })
    }

    /// The samples of every dataset in `dirs`, in that order (one image size for all). The labels'
    /// hash is the one dataset's, or for several the hash of their hashes in order.
    pub fn load_all(dirs: &[std::path::PathBuf]) -> Result<Self> {
        let mut sets = dirs.iter().map(|d| Self::load(d)).collect::<Result<Vec<_>>>()?.into_iter();
        let mut all = sets.next().ok_or_else(|| Error::InvalidParameter("no dataset to train on".into()))?;
        let mut hashes = vec![all.labels_sha256.clone()];
        for (set, dir) in sets.zip(&dirs[1..]) {
            if set.size != all.size {
                return Err(Error::InvalidParameter(format!("{}: {} px images, {} holds {} px ones", dir.display(), set.size, dirs[0].display(), all.size)));
            }
            hashes.push(set.labels_sha256);
            all.images.extend(set.images);
            all.targets.extend(set.targets);
            all.samples.extend(set.samples);
        }
        if hashes.len() > 1 {
            all.labels_sha256 = crate::dataset::sha256_hex(hashes.join(",").as_bytes());
        }
        Ok(all)
    }

    /// A set from images already in memory (benchmarks, tests); no samples' metadata.
    pub fn from_memory(size: u32, images: Vec<Vec<u8>>, targets: Vec<[f32; 4]>) -> Self {
        Self { size, images, targets, samples: Vec::new(), labels_sha256: String::new() }
    }

    pub fn len(&self) -> usize {
        self.images.len()
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// The mean target of the given samples (the trivial baseline's prediction), normalised.
    pub fn mean_target(&self, indices: &[usize]) -> [f32; 4] {
        let mut m = [0f64; 4];
        for &i in indices {
            for (k, v) in self.targets[i].iter().enumerate() {
                m[k] += *v as f64;
            }
        }
        m.map(|v| (v / indices.len().max(1) as f64) as f32)
    }

    /// A batch of images as a `[n, 3, size, size]` tensor in 0..1, and their `[n, 4]` targets.
    pub fn batch(&self, indices: &[usize], device: &Device) -> (Tensor<4>, Tensor<2>) {
        let x = images_tensor(indices.iter().map(|&i| self.images[i].as_slice()), self.size, device);
        let t: Vec<f32> = indices.iter().flat_map(|&i| self.targets[i]).collect();
        (x, Tensor::from_data(TensorData::new(t, [indices.len(), 4]), device))
    }
}

fn load_images(ds: &DatasetDir) -> Result<Vec<Vec<u8>>> {
    let n = ds.samples.len();
    let threads = std::thread::available_parallelism().map(|t| t.get()).unwrap_or(1).min(n);
    let mut out: Vec<Option<Result<Vec<u8>>>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        for (t, part) in out.chunks_mut(n.div_ceil(threads)).enumerate() {
            let base = t * n.div_ceil(threads);
            s.spawn(move || {
                for (k, slot) in part.iter_mut().enumerate() {
                    *slot = Some(ds.load_image(&ds.samples[base + k]));
                }
            });
        }
    });
    out.into_iter().map(|r| r.expect("every image visited")).collect()
}

/// HWC RGB8 images → one `[n, 3, size, size]` f32 tensor scaled to 0..1.
pub fn images_tensor<'a>(images: impl ExactSizeIterator<Item = &'a [u8]>, size: u32, device: &Device) -> Tensor<4> {
    let n = images.len();
    let plane = (size * size) as usize;
    let mut x = vec![0f32; n * 3 * plane];
    for (b, img) in images.enumerate() {
        let base = b * 3 * plane;
        for (p, px) in img.chunks_exact(3).enumerate() {
            for c in 0..3 {
                x[base + c * plane + p] = px[c] as f32 * (1.0 / 255.0);
            }
        }
    }
    Tensor::from_data(TensorData::new(x, [n, 3, size as usize, size as usize]), device)
}

/// A seeded split of `0..n` into (train, validation), `val_fraction` of them (at least one) held out.
pub fn split(n: usize, val_fraction: f64, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
    if !(0.0..1.0).contains(&val_fraction) {
        return Err(Error::InvalidParameter(format!("validation fraction {val_fraction} is outside 0..1")));
    }
    let n_val = ((n as f64 * val_fraction).round() as usize).max(1);
    if n < 2 || n_val >= n {
        return Err(Error::InvalidParameter(format!("{n} samples are too few to hold out {n_val} for validation")));
    }
    let mut idx: Vec<usize> = (0..n).collect();
    shuffle(&mut idx, &mut SplitMix64::new(seed));
    let mut val = idx.split_off(n - n_val);
    idx.sort_unstable();
    val.sort_unstable();
    Ok((idx, val))
}

/// Fisher–Yates with our own generator, so an epoch's order depends only on the seed.
pub fn shuffle(v: &mut [usize], rng: &mut SplitMix64) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_seeded_disjoint_and_complete() {
        let (a, b) = split(100, 0.1, 7).unwrap();
        assert_eq!((a.len(), b.len()), (90, 10));
        let mut all: Vec<usize> = a.iter().chain(&b).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..100).collect::<Vec<_>>());
        assert_eq!(split(100, 0.1, 7).unwrap(), (a.clone(), b.clone()));
        assert_ne!(split(100, 0.1, 8).unwrap().1, b);
        assert!(split(1, 0.1, 7).is_err());
        assert!(split(10, 1.5, 7).is_err());
    }
}
