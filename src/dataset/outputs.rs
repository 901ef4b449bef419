//! What a sample writes besides its label row (`--outputs rgb,depth,mask,uv`): one PNG per kind in
//! a folder of its own, named by sample id.
//!
//! - `images/` (rgb): RGB8, what the camera sees.
//! - `depth/`: 16-bit grey, distance along the camera's optical axis in units of
//!   [`DEPTH_UNIT_M`] (0.1 mm); the table is in it too.
//! - `mask/`: 8-bit grey, 255 where the cloth is, 0 on the table.
//! - `uv/`: 16-bit RGB, each cloth pixel's place on the flat cloth: R = u and G = v, 0..65535
//!   across the cloth from its bottom-left corner (u along +x, v along +y of the flat cloth), B =
//!   65535 on the cloth; 0 0 0 on the table.
//!
//! The depth, mask and uv images come from one unsupersampled pass at the saved size, so their
//! edges are hard and fall on pixel centres.

use super::PngSettings;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Metres per unit of the depth images.
pub const DEPTH_UNIT_M: f64 = 1e-4;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Output {
    Rgb,
    Depth,
    Mask,
    Uv,
}

impl Output {
    /// Every output, in `--outputs` order.
    pub const ALL: [Output; 4] = [Output::Rgb, Output::Depth, Output::Mask, Output::Uv];

    /// Its name as `--outputs` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "rgb",
            Self::Depth => "depth",
            Self::Mask => "mask",
            Self::Uv => "uv",
        }
    }

    /// Its folder in the dataset.
    pub fn dir(self) -> &'static str {
        match self {
            Self::Rgb => "images",
            Self::Depth => "depth",
            Self::Mask => "mask",
            Self::Uv => "uv",
        }
    }

    /// The file of sample `id`, relative to the dataset folder.
    pub fn file(self, id: u64) -> String {
        format!("{}/{id:06}.png", self.dir())
    }
}

/// The outputs a dataset holds, sorted, `rgb` first; refuses a list without it.
pub fn normalise(list: &[Output]) -> Result<Vec<Output>> {
    let mut v = list.to_vec();
    v.sort();
    v.dedup();
    if v.first() != Some(&Output::Rgb) {
        return Err(Error::Config(
            "--outputs: include rgb (the images the labels refer to), e.g. rgb,depth,mask,uv".into(),
        ));
    }
    Ok(v)
}

impl Output {
    /// How its files are compressed: the fastest setting `bench png` found within ~25 % of the
    /// smallest files (2026-12-24, docs/experiments.md): ~18× faster than zlib 6 for rgb and mask,
    /// ~10× for depth and uv.
    pub fn png_settings(self) -> PngSettings {
        match self {
            Self::Rgb | Self::Mask => PngSettings::FDEFLATE_ADAPTIVE,
            Self::Depth => PngSettings::FDEFLATE_PAETH,
            // Two 16-bit gradients: fdeflate's files are 1.8× zlib's here, zlib 1 with Up 1.2×.
            Self::Uv => PngSettings::ZLIB_1_UP,
        }
    }
}

fn png(kind: Output, data: &[u8], side: u32, color: png::ColorType, depth: png::BitDepth) -> Result<Vec<u8>> {
    super::encode_png_as(data, side, side, color, depth, kind.png_settings())
}

/// Whether an aux pixel (depth, u, v, cloth coverage) shows the cloth.
pub fn on_cloth(aux: &[f32; 4]) -> bool {
    aux[3] >= 0.5
}

/// Encodes one output of one sample: `rgb` is its RGB8 image, `aux` its per-pixel depth (m),
/// u, v and cloth coverage (required for every kind but rgb).
pub fn encode(kind: Output, side: u32, rgb: &[u8], aux: Option<&[[f32; 4]]>) -> Result<Vec<u8>> {
    use png::{BitDepth, ColorType};
    let aux =
        || aux.ok_or_else(|| Error::InvalidArgument(format!("the {kind:?} output needs the renderer's aux pass")));
    let u16s = |v: f64| (v.round().clamp(0.0, 65535.0) as u16).to_be_bytes();
    match kind {
        Output::Rgb => png(kind, rgb, side, ColorType::Rgb, BitDepth::Eight),
        Output::Depth => {
            let data: Vec<u8> = aux()?.iter().flat_map(|p| u16s(p[0] as f64 / DEPTH_UNIT_M)).collect();
            png(kind, &data, side, ColorType::Grayscale, BitDepth::Sixteen)
        }
        Output::Mask => {
            let data: Vec<u8> = aux()?.iter().map(|p| if on_cloth(p) { 255 } else { 0 }).collect();
            png(kind, &data, side, ColorType::Grayscale, BitDepth::Eight)
        }
        Output::Uv => {
            let data: Vec<u8> = aux()?
                .iter()
                .flat_map(|p| {
                    let on = on_cloth(p);
                    let c = |v: f32| u16s(if on { v as f64 * 65535.0 } else { 0.0 });
                    [c(p[1]), c(p[2]), u16s(if on { 65535.0 } else { 0.0 })].concat()
                })
                .collect();
            png(kind, &data, side, ColorType::Rgb, BitDepth::Sixteen)
        }
    }
}

/// Reads one output PNG back as its raw samples (16-bit ones as u16), with its side and channels.
pub fn decode(path: &std::path::Path) -> Result<(Vec<u16>, u32, usize)> {
    let bad = |what: String| Error::format(path, what);
    let (buf, info) = super::read_png(path)?;
    let channels = info.color_type.samples();
    let samples = match info.bit_depth {
        png::BitDepth::Sixteen => buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect(),
        png::BitDepth::Eight => buf.iter().map(|&b| b as u16).collect(),
        d => return Err(bad(format!("unexpected bit depth {d:?}"))),
    };
    Ok((samples, info.width, channels))
}

/// A depth PNG as the dataset wrote it: metres along the optical axis (in DEPTH_UNIT_M steps) and
/// its side. Anything but one 16-bit channel is refused.
pub fn read_depth(path: &std::path::Path) -> Result<(Vec<f32>, u32)> {
    let (buf, info) = super::read_png(path)?;
    if info.color_type.samples() != 1 || info.bit_depth != png::BitDepth::Sixteen {
        return Err(Error::format(path, "not a depth image (one 16-bit channel)"));
    }
    let m = buf.chunks_exact(2).map(|b| (u16::from_be_bytes([b[0], b[1]]) as f64 * DEPTH_UNIT_M) as f32).collect();
    Ok((m, info.width))
}

/// The folder of a collected set's home maps: per pixel, where the material seen there belongs
/// (the supervisor's place for it), written by `collect` beside `depth/`.
pub const HOME_DIR: &str = "home";

/// Sample `id`'s home map, relative to the dataset folder.
pub fn home_file(id: u64) -> String {
    format!("{HOME_DIR}/{id:06}.png")
}

/// Home coordinates (fractions of the image side) span [`HOME_RANGE`] across 0..65535, so that a
/// place beyond the image's edge is kept, not clamped.
pub const HOME_RANGE: [f32; 2] = [-0.5, 1.5];

/// A home map as a 16-bit RGB PNG: R, G = each cloth pixel's home (u, v over the image side,
/// [`HOME_RANGE`] across 0..65535), B = 65535 on the cloth; 0 0 0 on the table.
pub fn encode_home(side: u32, homes: &[Option<[f32; 2]>]) -> Result<Vec<u8>> {
    let [lo, hi] = HOME_RANGE;
    let u16s = |v: f32| (((v - lo) / (hi - lo) * 65535.0).round().clamp(0.0, 65535.0) as u16).to_be_bytes();
    let data: Vec<u8> = homes
        .iter()
        .flat_map(|h| match h {
            Some([u, v]) => [u16s(*u), u16s(*v), [0xFF, 0xFF]].concat(),
            None => vec![0; 6],
        })
        .collect();
    // Laid out as uv is.
    png(Output::Uv, &data, side, png::ColorType::Rgb, png::BitDepth::Sixteen)
}

/// A home map as [`encode_home`] wrote it, with its side.
pub fn read_home(path: &std::path::Path) -> Result<(Vec<Option<[f32; 2]>>, u32)> {
    let (samples, side, channels) = decode(path)?;
    if channels != 3 || samples.len() != (side * side * 3) as usize {
        return Err(Error::format(path, "not a home map (16-bit RGB)"));
    }
    let [lo, hi] = HOME_RANGE;
    let at = |v: u16| lo + v as f32 / 65535.0 * (hi - lo);
    let homes = samples.chunks_exact(3).map(|p| (p[2] == 65535).then(|| [at(p[0]), at(p[1])])).collect();
    Ok((homes, side))
}

/// Metres of height per step of the depth channel a policy on rgb+depth sees: 0.2 mm, so a byte
/// spans 51 mm above the farthest point in view.
pub const HEIGHT_STEP_M: f32 = 2e-4;

/// Each pixel's height above the farthest point the image sees (its depth along the optical axis
/// below the largest), in [`HEIGHT_STEP_M`] steps, clamped to a byte: the fourth channel of a
/// policy on rgb+depth.
pub fn height_channel(depth_m: &[f32]) -> Vec<u8> {
    let far = depth_m.iter().copied().filter(|d| d.is_finite()).fold(0.0f32, f32::max);
    depth_m.iter().map(|d| ((far - d) / HEIGHT_STEP_M).round().clamp(0.0, 255.0) as u8).collect()
}

/// RGB8 and a height channel interleaved: RGBH, 4 bytes a pixel.
pub fn with_height(rgb: &[u8], height: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3).zip(height).flat_map(|(p, h)| [p[0], p[1], p[2], *h]).collect()
}

/// One output of a sample as RGB8 for a person to look at: depth with the nearest bright and the
/// farthest dark, the mask in grey, uv as red = u and green = v.
pub fn view(kind: Output, path: &std::path::Path) -> Result<(Vec<u8>, u32)> {
    let (v, side, channels) = decode(path)?;
    let rgb = match kind {
        Output::Depth => {
            let (lo, hi) = (v.iter().copied().min().unwrap_or(0) as f32, v.iter().copied().max().unwrap_or(1) as f32);
            v.iter().flat_map(|&d| [(255.0 * (hi - d as f32) / (hi - lo).max(1.0)) as u8; 3]).collect()
        }
        Output::Mask => v.iter().flat_map(|&m| [m as u8; 3]).collect(),
        Output::Uv => {
            v.chunks_exact(channels).flat_map(|p| [(p[0] >> 8) as u8, (p[1] >> 8) as u8, (p[2] >> 10) as u8]).collect()
        }
        Output::Rgb => v.iter().map(|&c| c as u8).collect(),
    };
    Ok((rgb, side))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A home map reads back to its homes within a step of [`HOME_RANGE`]'s quantisation, places
    /// beyond the image's edge included, and the table stays without one.
    #[test]
    fn home_maps_round_trip_beyond_the_image_edge() {
        let homes = [Some([0.25, 0.75]), None, Some([-0.3, 1.2]), Some([1.0, 0.0])];
        let dir = std::env::temp_dir().join(format!("cloth-gpu-home-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("home.png");
        std::fs::write(&path, encode_home(2, &homes).unwrap()).unwrap();
        let (back, side) = read_home(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(side, 2);
        let step = (HOME_RANGE[1] - HOME_RANGE[0]) / 65535.0;
        for (a, b) in homes.iter().zip(&back) {
            match (a, b) {
                (Some(a), Some(b)) => assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() <= step), "{a:?} {b:?}"),
                (None, None) => {}
                _ => panic!("{a:?} read back as {b:?}"),
            }
        }
    }

    #[test]
    fn outputs_need_rgb_and_encode_their_units() {
        assert_eq!(normalise(&[Output::Uv, Output::Rgb, Output::Uv]).unwrap(), vec![Output::Rgb, Output::Uv]);
        assert!(normalise(&[Output::Depth]).unwrap_err().to_string().contains("include rgb"));
        let aux = [[0.5f32, 0.25, 0.75, 1.0], [0.51, 0.0, 0.0, 0.0], [0.5, 1.0, 0.0, 1.0], [0.5, 0.0, 1.0, 1.0]];
        let depth = encode(Output::Depth, 2, &[], Some(&aux)).unwrap();
        let mut r = png::Decoder::new(std::io::Cursor::new(depth)).read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        assert_eq!(u16::from_be_bytes([buf[0], buf[1]]), 5000, "0.5 m in 0.1 mm");
        assert_eq!(u16::from_be_bytes([buf[2], buf[3]]), 5100);
        let mask = encode(Output::Mask, 2, &[], Some(&aux)).unwrap();
        let mut r = png::Decoder::new(std::io::Cursor::new(mask)).read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        assert_eq!(&buf[..4], &[255, 0, 255, 255]);
        assert!(encode(Output::Uv, 2, &[], None).is_err());
    }
}
