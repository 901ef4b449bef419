//! The learner's view of a dataset folder: images decoded once into memory (RGB8, so 3000 samples at
//! 256² take 590 MB), targets normalised to the image size, a deterministic train/validation split,
//! and batches as tensors.

use crate::dataset::{DatasetDir, Sample};
use crate::infra::rng::SplitMix64;
use crate::learn::policy::PolicyInputs;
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
    /// Per image: the supervisor's grasp (an index into `SUPERVISOR_LIFTS`; 0, a press, for a
    /// generated set) and whether it stops there (collected sets only).
    pub grasps: Vec<usize>,
    pub stops: Vec<bool>,
    /// Per image, every motion the supervisor weighed there (collected sets labelled `chosen`;
    /// empty otherwise), normalised like `targets`, with the coverage it gained.
    pub weighed: Vec<Vec<WeighedTarget>>,
    /// Per image of a policy's rollout, the drag the policy made there and what it gained.
    pub rolled: Vec<Option<WeighedTarget>>,
    /// How the weighed motions share the policy's target ([`Self::with_candidate_temperature`]).
    pub candidate_temperature: f32,
    /// Whether the gain map also learns the supervisor's chosen drags ([`Self::with_chosen_gains`]).
    pub chosen_gains: bool,
    /// Per image, where the material seen belongs, on a grid of [`HOME_GRID`]² points: `[u, v,
    /// home_u, home_v]` over the image side, cloth points only; empty unless read from the
    /// sets' home maps ([`Self::with_homes`]), and then taught to a policy.
    pub homes: Vec<Vec<[f32; 4]>>,
}

/// Points per side of the grid a home map is read at: the cells of a policy at 128 px.
pub const HOME_GRID: usize = 32;

/// A motion the supervisor weighed at a state, as the learner reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeighedTarget {
    /// Grab u, v and drop u, v over the image side.
    pub motion: [f32; 4],
    /// Index into `SUPERVISOR_LIFTS` of its best grasp.
    pub grasp: usize,
    /// Its outcome's coverage less the state's.
    pub gain: f32,
}

impl ImageSet {
    /// Loads every image of `dir` (on all cores); an unreadable image is an error naming it.
    pub fn load(dir: &Path) -> Result<Self> {
        Self::load_inputs(dir, PolicyInputs::Rgb)
    }

    /// Loads every image of `dir` as `inputs` asks: RGB, or RGB with the height channel from the
    /// set's depth images ([`height_channel`]; a set without them is refused).
    pub fn load_inputs(dir: &Path, inputs: PolicyInputs) -> Result<Self> {
        let ds = DatasetDir::open(dir)?;
        let mut images = load_images(&ds)?;
        if inputs == PolicyInputs::RgbDepth {
            images = with_depth(dir, &ds, &images)?;
        }
        let s = ds.size as f32;
        let targets = ds
            .samples
            .iter()
            .map(|r| [r.grab_px[0] / s, r.grab_px[1] / s, r.drop_px[0] / s, r.drop_px[1] / s])
            .collect();
        let n = ds.samples.len();
        let grasps =
            if ds.states.is_empty() { vec![0; n] } else { ds.states.iter().map(|st| grasp_class(st.lift_m)).collect() };
        let stops = if ds.states.is_empty() { vec![false; n] } else { ds.states.iter().map(|st| st.stop).collect() };
        let read = |st: &crate::dataset::CollectedState, w: &crate::dataset::WeighedMotion| WeighedTarget {
            motion: [w.grab_px[0] / s, w.grab_px[1] / s, w.drop_px[0] / s, w.drop_px[1] / s],
            grasp: grasp_class(w.lift_m),
            gain: w.coverage - st.coverage,
        };
        let (weighed, rolled) = if ds.states.is_empty() {
            (vec![Vec::new(); n], vec![None; n])
        } else {
            (
                ds.states.iter().map(|st| st.weighed.iter().map(|w| read(st, w)).collect()).collect(),
                ds.states.iter().map(|st| st.rolled.as_ref().map(|w| read(st, w))).collect(),
            )
        };
        Ok(Self {
            size: ds.size,
            images,
            targets,
            samples: ds.samples,
            labels_sha256: ds.labels_sha256,
            grasps,
            stops,
            weighed,
            rolled,
            candidate_temperature: 0.0,
            chosen_gains: false,
            homes: vec![Vec::new(); n],
        })
    }

    /// The set, loaded from `dirs` in that order, teaching a policy's home map where the material
    /// at every cloth point belongs: each set's home maps read (a set without them teaches none).
    pub fn with_homes(mut self, dirs: &[std::path::PathBuf]) -> Result<Self> {
        let mut homes = Vec::with_capacity(self.len());
        for dir in dirs {
            homes.extend(read_homes(dir, &DatasetDir::open(dir)?)?);
        }
        if homes.len() != self.len() {
            return Err(Error::Dataset(format!("{} home map rows for {} images", homes.len(), self.len())));
        }
        self.homes = homes;
        Ok(self)
    }

    /// The set teaching a policy every weighed motion that helps, not the supervisor's choice
    /// alone, when `temperature` > 0: at each state a motion whose outcome gained coverage takes
    /// a share ∝ exp((gain − best gain) / temperature) of the target (0: the choice alone).
    /// Where the supervisor tried several drags that smooth about as well, a pick on any of them
    /// is right, and each teaches its own place.
    pub fn with_candidate_temperature(mut self, temperature: f32) -> Self {
        self.candidate_temperature = temperature;
        self
    }

    /// The set teaching a policy's gain map, besides the drag the policy made at a state (a
    /// rollout's `rolled`), the supervisor's chosen drag where it acts: the best it weighed, with
    /// the coverage that gained, at its grab. That drag is what the place map learns there, so it
    /// is the one the policy makes from that grab; without it the gain map judges every cell the
    /// policy never grabbed at by extrapolation, and on random scenes it rated the likeliest
    /// drags as losing where the supervisor's nearby drag gained (docs/experiments.md, 2026-12-25).
    pub fn with_chosen_gains(mut self, on: bool) -> Self {
        self.chosen_gains = on;
        self
    }

    /// The same set with its images resampled to `side` (targets are fractions of the side, so
    /// they stay).
    pub fn resampled(mut self, side: u32) -> Self {
        if side != self.size {
            let from = self.size;
            self.images = self.images.iter().map(|i| resample_rgb(i, from, side)).collect();
            self.size = side;
        }
        self
    }

    /// The set less the states where the supervisor stops (for the networks that only point).
    pub fn without_stops(mut self) -> Self {
        fn keep<T>(v: &mut Vec<T>, stops: &[bool]) {
            let mut k = stops.iter();
            v.retain(|_| !*k.next().expect("one flag a row"));
        }
        let stops = std::mem::take(&mut self.stops);
        keep(&mut self.images, &stops);
        keep(&mut self.targets, &stops);
        if !self.samples.is_empty() {
            keep(&mut self.samples, &stops);
        }
        keep(&mut self.grasps, &stops);
        keep(&mut self.weighed, &stops);
        keep(&mut self.rolled, &stops);
        keep(&mut self.homes, &stops);
        self.stops = vec![false; self.images.len()];
        self
    }

    /// Each image's cloth: a hash of the (seed, index) it was crumpled from. States a rollout
    /// reaches from one cloth share it, in every round of DAgger.
    pub fn groups(&self) -> Vec<u64> {
        self.samples.iter().map(|s| SplitMix64::for_instance(s.seed, s.index).next_u64()).collect()
    }

    /// The supervisor's chosen drag at state `i` when the gain map learns it
    /// ([`Self::with_chosen_gains`]): the best weighed motion, none where the supervisor stops.
    fn chosen(&self, i: usize) -> Option<&WeighedTarget> {
        if !self.chosen_gains || self.stops[i] {
            return None;
        }
        self.weighed[i].iter().max_by(|a, b| a.gain.total_cmp(&b.gain))
    }

    /// The policy's targets of the given samples.
    pub fn policy_targets(&self, indices: &[usize]) -> Vec<crate::learn::policy::PolicyTarget> {
        indices
            .iter()
            .map(|&i| crate::learn::policy::PolicyTarget {
                motion: self.targets[i],
                grasp: self.grasps[i],
                stop: self.stops[i],
                taught: taught(&self.weighed[i], self.candidate_temperature),
                gains: self.rolled[i]
                    .iter()
                    .chain(self.chosen(i))
                    .map(|w| ([w.motion[0], w.motion[1]], w.gain))
                    .collect(),
                homes: self.homes[i].clone(),
            })
            .collect()
    }

    /// The samples of every dataset in `dirs`, in that order (one image size for all). The labels'
    /// hash is the one dataset's, or for several the hash of their hashes in order.
    pub fn load_all(dirs: &[std::path::PathBuf]) -> Result<Self> {
        Self::load_all_inputs(dirs, PolicyInputs::Rgb)
    }

    /// [`Self::load_all`] with `inputs`' channels ([`Self::load_inputs`]).
    pub fn load_all_inputs(dirs: &[std::path::PathBuf], inputs: PolicyInputs) -> Result<Self> {
        let mut sets = dirs.iter().map(|d| Self::load_inputs(d, inputs)).collect::<Result<Vec<_>>>()?.into_iter();
        let mut all = sets.next().ok_or_else(|| Error::Config("no dataset to train on".into()))?;
        let mut hashes = vec![all.labels_sha256.clone()];
        for (set, dir) in sets.zip(&dirs[1..]) {
            if set.size != all.size {
                return Err(Error::Dataset(format!(
                    "{}: {} px images, {} holds {} px ones",
                    dir.display(),
                    set.size,
                    dirs[0].display(),
                    all.size
                )));
            }
            hashes.push(set.labels_sha256);
            all.grasps.extend(set.grasps);
            all.stops.extend(set.stops);
            all.weighed.extend(set.weighed);
            all.rolled.extend(set.rolled);
            all.homes.extend(set.homes);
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
        let n = images.len();
        Self {
            size,
            images,
            targets,
            samples: Vec::new(),
            labels_sha256: String::new(),
            grasps: vec![0; n],
            stops: vec![false; n],
            weighed: vec![Vec::new(); n],
            rolled: vec![None; n],
            candidate_temperature: 0.0,
            chosen_gains: false,
            homes: vec![Vec::new(); n],
        }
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

    /// Like [`Self::batch`], each image and its targets mirrored and transposed by `codes[k]`
    /// ([`dihedral`]), and the policy's targets to match.
    pub fn augmented_batch(
        &self,
        indices: &[usize],
        codes: &[u8],
        device: &Device,
    ) -> (Tensor<4>, Tensor<2>, Vec<crate::learn::policy::PolicyTarget>) {
        let images: Vec<Vec<u8>> =
            indices.iter().zip(codes).map(|(&i, &c)| dihedral_image(&self.images[i], self.size, c)).collect();
        let x = images_tensor(images.iter().map(|i| i.as_slice()), self.size, device);
        let mut targets = self.policy_targets(indices);
        let turn = |m: [f32; 4], c: u8| {
            let ([gu, gv], [du, dv]) = (dihedral([m[0], m[1]], c), dihedral([m[2], m[3]], c));
            [gu, gv, du, dv]
        };
        for (t, &c) in targets.iter_mut().zip(codes) {
            t.motion = turn(t.motion, c);
            for m in &mut t.taught {
                m.motion = turn(m.motion, c);
            }
            for (grab, _) in &mut t.gains {
                *grab = dihedral(*grab, c);
            }
            for h in &mut t.homes {
                *h = turn(*h, c);
            }
        }
        let flat: Vec<f32> = targets.iter().flat_map(|t| t.motion).collect();
        (x, Tensor::from_data(TensorData::new(flat, [indices.len(), 4]), device), targets)
    }
}

/// The drags a policy is taught at a state ([`ImageSet::with_candidate_temperature`]): none (the
/// supervisor's choice alone) at temperature 0 or where nothing weighed gained coverage.
fn taught(weighed: &[WeighedTarget], temperature: f32) -> Vec<crate::learn::policy::Taught> {
    let best = weighed.iter().map(|w| w.gain).fold(f32::NEG_INFINITY, f32::max);
    if temperature <= 0.0 || best <= 0.0 {
        return Vec::new();
    }
    let helps = weighed.iter().filter(|w| w.gain > 0.0);
    let share: Vec<f32> = helps.clone().map(|w| ((w.gain - best) / temperature).exp()).collect();
    let sum: f32 = share.iter().sum();
    helps
        .zip(share)
        .map(|(w, p)| crate::learn::policy::Taught { motion: w.motion, grasp: w.grasp, weight: p / sum })
        .collect()
}

/// One of the square's eight symmetries applied to a normalised image point: transposed when bit
/// 2 of `code` is set, then u mirrored (bit 0) and v mirrored (bit 1). Smoothing is the same job
/// in a mirrored or turned image, so a policy learns from every state eight ways.
pub fn dihedral(p: [f32; 2], code: u8) -> [f32; 2] {
    let [mut u, mut v] = if code & 4 != 0 { [p[1], p[0]] } else { p };
    if code & 1 != 0 {
        u = 1.0 - u;
    }
    if code & 2 != 0 {
        v = 1.0 - v;
    }
    [u, v]
}

/// An 8-bit image of side `size` (RGB, or RGB and depth height: channels from its length) under
/// [`dihedral`]`(code)`: pixel centres map as points do.
pub fn dihedral_image(img: &[u8], size: u32, code: u8) -> Vec<u8> {
    if code == 0 {
        return img.to_vec();
    }
    let s = size as usize;
    let c = img.len() / (s * s);
    let mut out = vec![0u8; img.len()];
    for y in 0..s {
        for x in 0..s {
            let (mut tx, mut ty) = if code & 4 != 0 { (y, x) } else { (x, y) };
            if code & 1 != 0 {
                tx = s - 1 - tx;
            }
            if code & 2 != 0 {
                ty = s - 1 - ty;
            }
            out[(ty * s + tx) * c..(ty * s + tx) * c + c].copy_from_slice(&img[(y * s + x) * c..(y * s + x) * c + c]);
        }
    }
    out
}

/// Each sample's home map read at [`HOME_GRID`]² points ([`ImageSet::homes`]), on every core;
/// none for a set without home maps.
fn read_homes(dir: &Path, ds: &DatasetDir) -> Result<Vec<Vec<[f32; 4]>>> {
    use rayon::prelude::*;
    if !dir.join(crate::dataset::outputs::HOME_DIR).is_dir() {
        return Ok(vec![Vec::new(); ds.samples.len()]);
    }
    ds.samples
        .par_iter()
        .map(|s| {
            let path = dir.join(crate::dataset::outputs::home_file(s.id));
            let (map, side) = crate::dataset::outputs::read_home(&path)?;
            if side != ds.size {
                return Err(Error::format(&path, format!("{side} px, the images are {}", ds.size)));
            }
            let (us, vs) = crate::learn::model::cell_centres(HOME_GRID, HOME_GRID);
            let px = |t: f32| ((t * side as f32) as usize).min(side as usize - 1);
            Ok(us
                .into_iter()
                .zip(vs)
                .filter_map(|(u, v)| map[px(v) * side as usize + px(u)].map(|[hu, hv]| [u, v, hu, hv]))
                .collect())
        })
        .collect()
}

/// Every sample's image, decoded on every core.
fn load_images(ds: &DatasetDir) -> Result<Vec<Vec<u8>>> {
    use rayon::prelude::*;
    ds.samples.par_iter().map(|s| ds.load_image(s)).collect()
}

/// HWC 8-bit images (RGB; RGB and depth height for a policy on rgb+depth: channels from their
/// length) → one `[n, c, size, size]` f32 tensor scaled to 0..1.
pub fn images_tensor<'a>(images: impl ExactSizeIterator<Item = &'a [u8]>, size: u32, device: &Device) -> Tensor<4> {
    let n = images.len();
    let plane = (size * size) as usize;
    let mut x = Vec::new();
    let mut channels = 3;
    for (b, img) in images.enumerate() {
        if b == 0 {
            channels = (img.len() / plane).max(1);
            x = vec![0f32; n * channels * plane];
        }
        let base = b * channels * plane;
        for (p, px) in img.chunks_exact(channels).enumerate() {
            for c in 0..channels {
                x[base + c * plane + p] = px[c] as f32 * (1.0 / 255.0);
            }
        }
    }
    Tensor::from_data(TensorData::new(x, [n, channels, size as usize, size as usize]), device)
}

pub use crate::dataset::outputs::{height_channel, with_height, HEIGHT_STEP_M};

/// The RGB `images` of the samples of `ds` (the dataset in `dir`), each with the height channel
/// of its depth image ([`height_channel`]), what a policy on rgb+depth sees; a set without depth
/// images is refused, naming how to make them.
pub fn with_depth(dir: &Path, ds: &DatasetDir, images: &[Vec<u8>]) -> Result<Vec<Vec<u8>>> {
    use rayon::prelude::*;
    let depth = crate::dataset::Output::Depth;
    if !dir.join(depth.dir()).is_dir() {
        return Err(Error::Dataset(format!(
            "{} has no depth images (depth/): collect writes them; generate with --outputs rgb,depth",
            dir.display()
        )));
    }
    ds.samples
        .par_iter()
        .zip(images.par_iter())
        .map(|(s, rgb)| {
            let path = dir.join(depth.file(s.id));
            let (m, side) = crate::dataset::outputs::read_depth(&path)?;
            if side != ds.size {
                return Err(Error::format(&path, format!("{side} px, the images are {}", ds.size)));
            }
            Ok(with_height(rgb, &height_channel(&m)))
        })
        .collect()
}

/// The grasp class of a lift (the nearest of `SUPERVISOR_LIFTS`).
pub fn grasp_class(lift_m: f32) -> usize {
    let lifts = crate::sim::scenario::SUPERVISOR_LIFTS;
    (0..lifts.len()).min_by(|&a, &b| (lifts[a] - lift_m).abs().total_cmp(&(lifts[b] - lift_m).abs())).unwrap_or(0)
}

/// An 8-bit image of side `from` (RGB, or RGB and height: channels from its length) at side
/// `to`: the mean of each `from/to`-square block when the sides divide, else bilinear at the new
/// pixel centres.
pub fn resample_rgb(img: &[u8], from: u32, to: u32) -> Vec<u8> {
    let (f, t) = (from as usize, to as usize);
    if f == t {
        return img.to_vec();
    }
    let ch = img.len() / (f * f);
    let mut out = vec![0u8; t * t * ch];
    if f % t == 0 {
        let k = f / t;
        for (y, row) in out.chunks_exact_mut(t * ch).enumerate() {
            for (x, px) in row.chunks_exact_mut(ch).enumerate() {
                for (c, v) in px.iter_mut().enumerate() {
                    let sum: u32 = (0..k)
                        .flat_map(|j| (0..k).map(move |i| (j, i)))
                        .map(|(j, i)| img[((y * k + j) * f + x * k + i) * ch + c] as u32)
                        .sum();
                    *v = ((sum + (k * k) as u32 / 2) / (k * k) as u32) as u8;
                }
            }
        }
        return out;
    }
    let scale = f as f32 / t as f32;
    let at = |x: usize, y: usize, c: usize| img[(y.min(f - 1) * f + x.min(f - 1)) * ch + c] as f32;
    for y in 0..t {
        let sy = ((y as f32 + 0.5) * scale - 0.5).max(0.0);
        let (y0, fy) = (sy.floor() as usize, sy.fract());
        for x in 0..t {
            let sx = ((x as f32 + 0.5) * scale - 0.5).max(0.0);
            let (x0, fx) = (sx.floor() as usize, sx.fract());
            for c in 0..ch {
                let top = at(x0, y0, c) * (1.0 - fx) + at(x0 + 1, y0, c) * fx;
                let bottom = at(x0, y0 + 1, c) * (1.0 - fx) + at(x0 + 1, y0 + 1, c) * fx;
                out[(y * t + x) * ch + c] = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

/// A seeded split by cloth: every image whose `groups` key is held out goes to validation, so no
/// cloth has states on both sides, however many sets (DAgger rounds) are joined. A key's side
/// depends only on the key and the seed, not on the other images.
pub fn split_by_group(groups: &[u64], val_fraction: f64, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
    if !(0.0..1.0).contains(&val_fraction) {
        return Err(Error::Config(format!("validation fraction {val_fraction} is outside 0..1")));
    }
    let score = |g: u64| SplitMix64::for_instance(seed, g).next_u64() as f64 / u64::MAX as f64;
    let distinct: std::collections::BTreeSet<u64> = groups.iter().copied().collect();
    if distinct.len() < 2 {
        return Err(Error::Training(format!(
            "{} samples of {} cloth are too few to hold a cloth out for validation",
            groups.len(),
            distinct.len()
        )));
    }
    // A small set whose draws all fall on one side gives up its lowest (or highest) cloth.
    let by_score = |a: &&u64, b: &&u64| score(**a).total_cmp(&score(**b));
    let lowest = *distinct.iter().min_by(by_score).expect("two cloths");
    let highest = *distinct.iter().max_by(by_score).expect("two cloths");
    let any_held = distinct.iter().any(|&g| score(g) < val_fraction);
    let all_held = distinct.iter().all(|&g| score(g) < val_fraction);
    let held = |g: u64| {
        if !any_held {
            g == lowest
        } else if all_held {
            g != highest
        } else {
            score(g) < val_fraction
        }
    };
    let (val, train): (Vec<usize>, Vec<usize>) = (0..groups.len()).partition(|&i| held(groups[i]));
    Ok((train, val))
}

/// A seeded split of `0..n` into (train, validation), `val_fraction` of them (at least one) held out.
pub fn split(n: usize, val_fraction: f64, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
    if !(0.0..1.0).contains(&val_fraction) {
        return Err(Error::Config(format!("validation fraction {val_fraction} is outside 0..1")));
    }
    let n_val = ((n as f64 * val_fraction).round() as usize).max(1);
    if n < 2 || n_val >= n {
        return Err(Error::Training(format!("{n} samples are too few to hold out {n_val} for validation")));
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

    #[test]
    fn a_split_by_cloth_keeps_every_cloth_on_one_side_as_sets_are_joined() {
        // Round one: 40 cloths, three states each; round two adds states of the same cloths and
        // of 20 new ones, in another order.
        let one: Vec<u64> = (0..120).map(|i| i / 3).collect();
        let mut two = one.clone();
        two.extend((0..60).map(|i| 100 - i % 60));
        let (t1, v1) = split_by_group(&one, 0.2, 5).unwrap();
        let (t2, v2) = split_by_group(&two, 0.2, 5).unwrap();
        let side = |g: &[u64], val: &[usize]| -> std::collections::BTreeMap<u64, bool> {
            (0..g.len()).map(|i| (g[i], val.contains(&i))).collect()
        };
        for (groups, val, train) in [(&one, &v1, &t1), (&two, &v2, &t2)] {
            for i in train {
                assert!(!val.iter().any(|&j| groups[j] == groups[*i]), "cloth {} on both sides", groups[*i]);
            }
        }
        let (s1, s2) = (side(&one, &v1), side(&two, &v2));
        assert!(s1.iter().all(|(g, v)| s2[g] == *v), "a cloth changed sides when a round was added");
        assert!(!v1.is_empty() && v1.len() < 60);
        assert!(split_by_group(&[7, 7, 7], 0.1, 1).is_err(), "one cloth cannot be split");
    }

    #[test]
    fn a_symmetry_moves_the_image_and_its_targets_alike() {
        let size = 8u32;
        let mut img = vec![0u8; 8 * 8 * 3];
        // One lit pixel at column 1, row 6: its centre is (1.5, 6.5) / 8.
        img[(6 * 8 + 1) * 3] = 255;
        for code in 0..8u8 {
            let out = dihedral_image(&img, size, code);
            let lit = out.chunks_exact(3).position(|p| p[0] == 255).unwrap();
            let centre = [(lit % 8) as f32 + 0.5, (lit / 8) as f32 + 0.5].map(|c| c / 8.0);
            let want = dihedral([1.5 / 8.0, 6.5 / 8.0], code);
            assert!(
                (centre[0] - want[0]).abs() < 1e-6 && (centre[1] - want[1]).abs() < 1e-6,
                "code {code}: pixel at {centre:?}, point at {want:?}"
            );
        }
        let set = ImageSet::from_memory(size, vec![img.clone()], vec![[1.5 / 8.0, 6.5 / 8.0, 0.5, 0.25]]);
        let (_, t, p) = set.augmented_batch(&[0], &[5], &Device::flex());
        let t = t.into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(p[0].motion.to_vec(), t);
        assert!(
            (t[0] - (1.0 - 6.5 / 8.0)).abs() < 1e-6
                && (t[1] - 1.5 / 8.0).abs() < 1e-6
                && (t[2] - 0.75).abs() < 1e-6
                && (t[3] - 0.5).abs() < 1e-6,
            "{t:?}"
        );
    }

    #[test]
    fn the_weighed_motions_that_help_share_the_target_by_their_gain_and_turn_with_the_image() {
        let w = |u: f32, gain: f32, grasp: usize| WeighedTarget { motion: [u, 0.25, 0.5, 0.75], grasp, gain };
        let weighed = vec![w(0.1, 0.05, 0), w(0.2, 0.03, 1), w(0.3, -0.01, 0), w(0.4, 0.0, 2)];
        assert!(taught(&weighed, 0.0).is_empty(), "temperature 0: the choice alone");
        assert!(taught(&[w(0.1, -0.1, 0)], 0.02).is_empty(), "nothing helps: nothing taught");
        let t = taught(&weighed, 0.02);
        assert_eq!(t.iter().map(|d| (d.motion[0], d.grasp)).collect::<Vec<_>>(), [(0.1, 0), (0.2, 1)]);
        assert!((t[0].weight + t[1].weight - 1.0).abs() < 1e-6);
        assert!((t[1].weight / t[0].weight - (-1f32).exp()).abs() < 1e-5, "{t:?}");
        let mut set = ImageSet::from_memory(4, vec![vec![0; 4 * 4 * 3]], vec![[0.1, 0.25, 0.5, 0.75]]);
        set.weighed[0] = weighed;
        assert!(set.policy_targets(&[0])[0].taught.is_empty());
        let set = set.with_candidate_temperature(0.02);
        let (_, _, p) = set.augmented_batch(&[0], &[5], &Device::flex());
        for (d, plain) in p[0].taught.iter().zip(&t) {
            let (g, to) =
                (dihedral([plain.motion[0], plain.motion[1]], 5), dihedral([plain.motion[2], plain.motion[3]], 5));
            assert_eq!(d.motion, [g[0], g[1], to[0], to[1]]);
            assert_eq!((d.grasp, d.weight), (plain.grasp, plain.weight));
        }
    }

    #[test]
    fn the_gain_map_learns_the_supervisors_chosen_drag_only_when_told_and_never_where_it_stops() {
        let w = |u: f32, gain: f32| WeighedTarget { motion: [u, 0.25, 0.5, 0.75], grasp: 0, gain };
        let mut set = ImageSet::from_memory(4, vec![vec![0; 4 * 4 * 3]; 3], vec![[0.1, 0.25, 0.5, 0.75]; 3]);
        // State 0: the supervisor acts (best weighed at u 0.3), the policy dragged from u 0.7;
        // state 1: the supervisor stops; state 2: no rollout, the supervisor acts.
        set.weighed = vec![vec![w(0.1, 0.02), w(0.3, 0.09), w(0.2, -0.2)], vec![w(0.4, -0.01)], vec![w(0.6, 0.05)]];
        set.rolled = vec![Some(w(0.7, -0.03)), Some(w(0.8, -0.04)), None];
        set.stops = vec![false, true, false];
        let gains = |set: &ImageSet, codes: &[u8]| {
            let (_, _, t) = set.augmented_batch(&[0, 1, 2], codes, &Device::flex());
            t.into_iter().map(|t| t.gains).collect::<Vec<_>>()
        };
        let own = [vec![([0.7, 0.25], -0.03)], vec![([0.8, 0.25], -0.04)], vec![]];
        assert_eq!(gains(&set, &[0, 0, 0]), own, "off: the policy's own drags alone");
        let set = set.with_chosen_gains(true);
        let both =
            [vec![([0.7, 0.25], -0.03), ([0.3, 0.25], 0.09)], vec![([0.8, 0.25], -0.04)], vec![([0.6, 0.25], 0.05)]];
        assert_eq!(gains(&set, &[0, 0, 0]), both);
        let turned: Vec<Vec<([f32; 2], f32)>> =
            both.iter().map(|g| g.iter().map(|&(p, v)| (dihedral(p, 3), v)).collect()).collect();
        assert_eq!(gains(&set, &[3, 3, 3]), turned, "the chosen grab turns with the image");
    }

    #[test]
    fn resampling_averages_blocks_and_keeps_a_flat_image() {
        let img: Vec<u8> = (0..4 * 4).flat_map(|p| [if p % 2 == 0 { 0 } else { 200 }, 50, 255]).collect();
        assert_eq!(resample_rgb(&img, 4, 2), [100, 50, 255].repeat(4));
        let flat = [10u8, 20, 30].repeat(9 * 9);
        assert_eq!(resample_rgb(&flat, 9, 6), [10u8, 20, 30].repeat(36));
        assert_eq!(resample_rgb(&flat, 9, 9), flat);
        assert_eq!(grasp_class(0.0), 0);
        assert_eq!(grasp_class(0.026), 2);
    }
}
