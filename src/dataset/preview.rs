//! `cloth-gpu preview`: a contact sheet of samples with the target grab point as an orange cross
//! and the drop point as a yellow cross, as in the reference's figures.

use super::{decode_png, reader::read_labels};
use crate::infra::plot::{tile, Canvas};
use crate::{Error, Result};
use std::path::Path;

pub const GRAB_COLOUR: [u8; 3] = [255, 120, 0];
pub const DROP_COLOUR: [u8; 3] = [255, 230, 0];

/// Draws a cross of half-width `r` px centred at pixel coordinates `(u, v)`.
pub fn draw_cross(rgb: &mut [u8], size: u32, u: f32, v: f32, r: i32, colour: [u8; 3]) {
    let (cx, cy) = (u.floor() as i32, v.floor() as i32);
    for d in -r..=r {
        for (x, y) in [(cx + d, cy + d), (cx + d, cy - d), (cx + d + 1, cy + d), (cx + d + 1, cy - d)] {
            if x >= 0 && y >= 0 && (x as u32) < size && (y as u32) < size {
                let at = ((y as u32 * size + x as u32) * 3) as usize;
                rgb[at..at + 3].copy_from_slice(&colour);
            }
        }
    }
}

/// The target marks of the reference's figures: grab as an orange cross, drop as a yellow one.
pub fn mark_targets(rgb: &mut [u8], size: u32, grab: [f32; 2], drop: [f32; 2]) {
    let r = (size as i32 / 40).max(3);
    draw_cross(rgb, size, drop[0], drop[1], r, DROP_COLOUR);
    draw_cross(rgb, size, grab[0], grab[1], r, GRAB_COLOUR);
}

/// Writes a contact sheet of the first `count` samples of `data` to `out` (PNG).
pub fn contact_sheet(data: &Path, out: &Path, count: usize, kind: super::Output) -> Result<usize> {
    if count == 0 {
        return Err(Error::Config("--count must be at least 1".into()));
    }
    let targets: Vec<_> = read_labels(&data.join("labels.csv"))?
        .into_iter()
        .take(count)
        .map(|s| (s.id, s.image, s.grab_px, s.drop_px))
        .collect();
    if targets.is_empty() {
        return Err(Error::Dataset(format!("{}: no samples", data.display())));
    }
    let mut tiles = Vec::new();
    for (id, image, grab, drop) in &targets {
        let (mut rgb, size) = match kind {
            super::Output::Rgb => decode_png(&data.join(image))?,
            k => super::outputs::view(k, &data.join(k.file(*id)))?,
        };
        mark_targets(&mut rgb, size, *grab, *drop);
        tiles.push(Canvas::from_rgb(rgb, size, size));
    }
    if tiles.iter().any(|t| t.width != tiles[0].width) {
        return Err(Error::Dataset(format!("{}: images of different sizes", data.display())));
    }
    let cols = (tiles.len() as f64).sqrt().ceil() as usize;
    tile(&tiles, cols).save(out)?;
    Ok(tiles.len())
}
