//! The dataset on disk: `images/NNNNNN.png` (RGB8), `labels.csv` (a header and one row per
//! sample, sorted by id), `manifest.json` (settings, adapter, camera, counts, a SHA-256 of every
//! file). Written so that nothing is half-written: every file goes to a temporary name and is
//! renamed, a label row is appended only after its image is durable, and a killed run rerun with
//! the same command completes to the same bytes.

pub mod labels;
mod merge;
pub mod outputs;
pub mod preview;
pub mod reader;
mod writer;

pub use labels::{LabelRow, COLUMNS};
pub use merge::merge;
pub use outputs::Output;
pub use reader::{CollectedState, DatasetDir, Sample};
pub use writer::{generate, GenerateSpec, GenerateSummary, Shard, StageTimes};

pub use crate::io::write_atomic;
use crate::{Error, Result};
use std::path::Path;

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
/// sweeps (`later_push_dt`, `later_push_iterations`; one-push samples are unchanged).
pub const DATA_REVISION: u32 = 6;

/// SHA-256 of a byte string, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Encodes a `width × height` RGB8 image as PNG (deterministic for the same pixels).
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    encode_png_as(rgb, width, height, png::ColorType::Rgb, png::BitDepth::Eight)
}

/// Encodes raw samples (16-bit ones big-endian) as a PNG of the given colour type and depth.
pub(crate) fn encode_png_as(
    data: &[u8],
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut w = enc.write_header().map_err(|e| Error::InvalidParameter(format!("PNG: {e}")))?;
        w.write_image_data(data).map_err(|e| Error::InvalidParameter(format!("PNG: {e}")))?;
    }
    Ok(out)
}

/// Reads a PNG's raw samples and its frame info; errors name the file.
pub(crate) fn read_png(path: &Path) -> Result<(Vec<u8>, png::OutputInfo)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let bad = |what: String| Error::InvalidParameter(format!("{}: {what}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| bad(e.to_string()))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or_else(|| bad("image too large".into()))?];
    let info = reader.next_frame(&mut buf).map_err(|e| bad(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((buf, info))
}

/// Decodes an RGB8 PNG into (pixels, side); errors name the file.
pub fn decode_png(path: &Path) -> Result<(Vec<u8>, u32)> {
    let bad = |what: String| Error::InvalidParameter(format!("{}: {what}", path.display()));
    let (buf, info) = read_png(path)?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight || info.width != info.height {
        return Err(bad(format!(
            "expected a square RGB8 image, found {:?} {:?} {}×{}",
            info.color_type, info.bit_depth, info.width, info.height
        )));
    }
    Ok((buf, info.width))
}
