//! PNG files: images written deterministically (the same pixels give the same bytes) and read
//! back with errors that name the file.

use crate::{Error, Result};
use std::path::Path;

/// Encodes a `width × height` RGB8 image as PNG, small ([`PngSettings::ZLIB_6_ADAPTIVE`]: the
/// pictures and plots a person looks at; datasets choose per output, `dataset::outputs`).
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    encode_png_as(rgb, width, height, png::ColorType::Rgb, png::BitDepth::Eight, PngSettings::ZLIB_6_ADAPTIVE)
}

/// How a PNG is compressed: the DEFLATE setting and the row filter. Every setting decodes to the
/// same pixels; the bytes (and so the manifests' hashes) differ. Deterministic: the same pixels
/// and setting give the same bytes (the encoder's version is pinned by Cargo.lock).
#[derive(Clone, Copy, Debug)]
pub struct PngSettings {
    pub name: &'static str,
    pub deflate: png::DeflateCompression,
    pub filter: png::Filter,
}

impl PngSettings {
    /// The png crate's default; every dataset image before DATA_REVISION 7.
    pub const ZLIB_6_ADAPTIVE: Self =
        Self { name: "zlib-6-adaptive", deflate: png::DeflateCompression::Level(6), filter: png::Filter::Adaptive };
    pub const ZLIB_3_ADAPTIVE: Self =
        Self { name: "zlib-3-adaptive", deflate: png::DeflateCompression::Level(3), filter: png::Filter::Adaptive };
    pub const ZLIB_1_ADAPTIVE: Self =
        Self { name: "zlib-1-adaptive", deflate: png::DeflateCompression::Level(1), filter: png::Filter::Adaptive };
    pub const ZLIB_1_UP: Self =
        Self { name: "zlib-1-up", deflate: png::DeflateCompression::Level(1), filter: png::Filter::Up };
    pub const FDEFLATE_ADAPTIVE: Self = Self {
        name: "fdeflate-adaptive",
        deflate: png::DeflateCompression::FdeflateUltraFast,
        filter: png::Filter::Adaptive,
    };
    pub const FDEFLATE_UP: Self =
        Self { name: "fdeflate-up", deflate: png::DeflateCompression::FdeflateUltraFast, filter: png::Filter::Up };
    pub const FDEFLATE_PAETH: Self = Self {
        name: "fdeflate-paeth",
        deflate: png::DeflateCompression::FdeflateUltraFast,
        filter: png::Filter::Paeth,
    };
}

/// Encodes raw samples (16-bit ones big-endian) as a PNG of the given colour type and depth.
pub fn encode_png_as(
    data: &[u8],
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    settings: PngSettings,
) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_deflate_compression(settings.deflate);
        enc.set_filter(settings.filter);
        let mut w = enc.write_header().map_err(|e| Error::InvalidArgument(format!("PNG: {e}")))?;
        w.write_image_data(data).map_err(|e| Error::InvalidArgument(format!("PNG: {e}")))?;
    }
    Ok(out)
}

/// Reads a PNG's raw samples and its frame info; errors name the file.
pub fn read_png(path: &Path) -> Result<(Vec<u8>, png::OutputInfo)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    read_from(std::io::BufReader::new(file)).map_err(|what| Error::format(path, what))
}

/// [`read_png`] of a PNG in memory; the error says what is wrong with it.
pub fn read_png_bytes(bytes: &[u8]) -> std::result::Result<(Vec<u8>, png::OutputInfo), String> {
    read_from(std::io::Cursor::new(bytes))
}

fn read_from(r: impl std::io::BufRead + std::io::Seek) -> std::result::Result<(Vec<u8>, png::OutputInfo), String> {
    let mut reader = png::Decoder::new(r).read_info().map_err(|e| e.to_string())?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("image too large")?];
    let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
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
