//! The dataset on disk: `images/NNNNNN.png` (RGB8), `labels.csv` (a header and one row per
//! sample, sorted by id), `manifest.json` (settings, adapter, camera, counts, a SHA-256 of every
//! file). Written so that nothing is half-written: every file goes to a temporary name and is
//! renamed, a label row is appended only after its image is durable, and a killed run rerun with
//! the same command completes to the same bytes.

pub mod labels;
pub mod manifest;
mod merge;
pub mod outputs;
pub mod preview;
pub mod reader;
pub mod webdataset;
mod writer;

pub use labels::{LabelRow, Simulated, COLUMNS};
pub use manifest::Manifest;
pub use merge::{merge, MergeOptions};
pub use outputs::Output;
pub use reader::{CollectedState, DatasetDir, Sample, WeighedMotion};
pub use writer::{generate, GenerateSpec, GenerateSummary, Shard, StageTimes};

pub use crate::infra::io::write_atomic;

/// Revision of what `generate` writes for given settings: bump it in every change that alters the
/// bytes of a sample (simulation, rendering, labels). A dataset resumes, and shards merge, only
/// under the revision that began them, so one dataset never mixes two simulators. 1: the layer
/// candidates kept between grid rebuilds (datasets from before carry none, and are refused).
/// 2: scene presets; labels.csv gains the push origin, camera, look and material columns (the
/// paper preset's images and its earlier columns are unchanged). 3: crumpling by several pushes;
/// labels.csv gains `pushes` and `push_sequence` (one-push samples are otherwise unchanged).
/// 4: the cloth's shadow on a composited table (random scenes' images; the paper preset's bytes,
/// flat or smooth, are unchanged). 5: cloths of their own width and height (random scenes draw
/// them; labels.csv gains `cloth_width_m` and `cloth_height_m`; the paper preset's bytes and
/// earlier columns are unchanged). 6: pushes after a cloth's first run at finer substeps with two
/// sweeps (`later_push_dt`, `later_push_iterations`; one-push samples are unchanged). 7: every
/// image compressed faster ([`outputs::Output::png_settings`], chosen by `bench png`): the same
/// decoded pixels and labels, other PNG bytes. 8: the settle cap 0.4 → 0.8 s (the cloths still
/// moving at 0.4 s settle: their images and labels change, the others' do not), and labels.csv
/// gains `final_speed_m_s` (what the settle test read when the run ended) and `rest_compression`.
/// 9: layer contacts inelastic while settling (a particle's velocity loses its part along a layer
/// contact's normal once the effector has lifted): every cloth whose layers touch while it settles
/// changes, flat pushes that never fold do not.
pub const DATA_REVISION: u32 = 9;

/// SHA-256 of a byte string, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex(&sha2::Sha256::digest(bytes))
}

/// Lowercase hex of a digest.
pub fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

pub use crate::infra::png::{decode_png, encode_png, PngSettings};
pub(crate) use crate::infra::png::{encode_png_as, read_png};
