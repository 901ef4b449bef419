//! PNG files: images written deterministically (the same pixels give the same bytes) and read
//! back with errors that name the file.

use crate::{Error, Result};
use std::path::Path;

/// Encodes a `width × height` RGB8 image as PNG (deterministic for the same pixels).
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    encode_png_as(rgb, width, height, png::ColorType::Rgb, png::BitDepth::Eight)
}

/// Encodes raw samples (16-bit ones big-endian) as a PNG of the given colour type and depth.
pub fn encode_png_as(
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
        let mut w = enc.write_header().map_err(|e| Error::InvalidArgument(format!("PNG: {e}")))?;
        w.write_image_data(data).map_err(|e| Error::InvalidArgument(format!("PNG: {e}")))?;
    }
    Ok(out)
}

/// Reads a PNG's raw samples and its frame info; errors name the file.
pub fn read_png(path: &Path) -> Result<(Vec<u8>, png::OutputInfo)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let bad = |what: String| Error::format(path, what);
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| bad(e.to_string()))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or_else(|| bad("image too large".into()))?];
    let info = reader.next_frame(&mut buf).map_err(|e| bad(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((buf, info))
}

/// Decodes an RGB8 PNG into (pixels, side); errors name the file.
pub fn decode_png(path: &Path) -> Result<(Vec<u8>, u32)> {
    let bad = |what: String| Error::format(path, what);
    let (buf, info) = read_png(path)?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight || info.width != info.height {
        return Err(bad(format!(
            "expected a square RGB8 image, found {:?} {:?} {}×{}",
            info.color_type, info.bit_depth, info.width, info.height
        )));
    }
    Ok((buf, info.width))
}
