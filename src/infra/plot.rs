//! Small raster plots written as PNG: line charts (loss curves) and violin plots with a box, whiskers
//! and the individual values as dots (the reference's Fig. 5). Drawn with `embedded-graphics` into
//! an RGB8 canvas, so no font or plotting library has to be installed.

use super::io::write_atomic;
use super::png::encode_png;
use crate::Result;
use embedded_graphics::mono_font::{ascii::FONT_6X10, MonoTextStyle};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::{Circle, Line, PrimitiveStyle, Rectangle};
use embedded_graphics::text::{Alignment, Text};
use std::path::Path;

pub const BLUE: [u8; 3] = [31, 119, 180];
pub const ORANGE: [u8; 3] = [255, 127, 14];
pub const GREEN: [u8; 3] = [44, 160, 44];
pub const GREY: [u8; 3] = [120, 120, 120];
pub const RED: [u8; 3] = [214, 39, 40];
const BLACK: [u8; 3] = [0, 0, 0];

/// An RGB8 image that `embedded-graphics` can draw on.
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

fn colour(c: [u8; 3]) -> Rgb888 {
    Rgb888::new(c[0], c[1], c[2])
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, rgb: vec![255; (width * height * 3) as usize] }
    }

    pub fn from_rgb(rgb: Vec<u8>, width: u32, height: u32) -> Self {
        Self { width, height, rgb }
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, &encode_png(&self.rgb, self.width, self.height)?)
    }

    pub fn line(&mut self, a: (f32, f32), b: (f32, f32), c: [u8; 3], width: u32) {
        let p = |q: (f32, f32)| Point::new(q.0.round() as i32, q.1.round() as i32);
        Line::new(p(a), p(b)).into_styled(PrimitiveStyle::with_stroke(colour(c), width)).draw(self).ok();
    }

    pub fn dot(&mut self, at: (f32, f32), diameter: u32, c: [u8; 3]) {
        let top_left =
            Point::new((at.0 - diameter as f32 / 2.0).round() as i32, (at.1 - diameter as f32 / 2.0).round() as i32);
        Circle::new(top_left, diameter).into_styled(PrimitiveStyle::with_fill(colour(c))).draw(self).ok();
    }

    pub fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, fill: Option<[u8; 3]>, stroke: Option<[u8; 3]>) {
        let r = Rectangle::with_corners(
            Point::new(x0.round() as i32, y0.round() as i32),
            Point::new(x1.round() as i32, y1.round() as i32),
        );
        let mut style = PrimitiveStyle::new();
        style.fill_color = fill.map(colour);
        if let Some(s) = stroke {
            style.stroke_color = Some(colour(s));
            style.stroke_width = 1;
        }
        r.into_styled(style).draw(self).ok();
    }

    /// Text with its baseline's anchor at `at`; `align` is left, centre or right of that point.
    pub fn text(&mut self, s: &str, at: (f32, f32), align: Alignment, c: [u8; 3]) {
        let style = MonoTextStyle::new(&FONT_6X10, colour(c));
        Text::with_alignment(s, Point::new(at.0 as i32, at.1 as i32), style, align).draw(self).ok();
    }

    /// Blends `c` over the pixel at (x, y) with opacity `a` (0..1).
    pub fn blend(&mut self, x: i32, y: i32, c: [u8; 3], a: f32) {
        if x < 0 || y < 0 || x as u32 >= self.width || y as u32 >= self.height {
            return;
        }
        let at = ((y as u32 * self.width + x as u32) * 3) as usize;
        for (dst, src) in self.rgb[at..at + 3].iter_mut().zip(c) {
            *dst = (*dst as f32 * (1.0 - a) + src as f32 * a).round() as u8;
        }
    }
}

impl OriginDimensions for Canvas {
    fn size(&self) -> Size {
        Size::new(self.width, self.height)
    }
}

impl DrawTarget for Canvas {
    type Color = Rgb888;
    type Error = core::convert::Infallible;

    fn draw_iter<I: IntoIterator<Item = Pixel<Self::Color>>>(
        &mut self,
        pixels: I,
    ) -> std::result::Result<(), Self::Error> {
        for Pixel(p, c) in pixels {
            if p.x >= 0 && p.y >= 0 && (p.x as u32) < self.width && (p.y as u32) < self.height {
                let at = ((p.y as u32 * self.width + p.x as u32) * 3) as usize;
                self.rgb[at..at + 3].copy_from_slice(&[c.r(), c.g(), c.b()]);
            }
        }
        Ok(())
    }
}

/// Tiles equal-sized canvases into a sheet, `cols` wide, on white with a 4 px gap.
pub fn tile(tiles: &[Canvas], cols: usize) -> Canvas {
    let (w, h) = (tiles[0].width, tiles[0].height);
    let cols = cols.min(tiles.len()).max(1) as u32;
    let rows = (tiles.len() as u32).div_ceil(cols);
    let gap = 4;
    let mut sheet = Canvas::new(cols * w + (cols + 1) * gap, rows * h + (rows + 1) * gap);
    for (k, t) in tiles.iter().enumerate() {
        let (x0, y0) = (gap + (k as u32 % cols) * (w + gap), gap + (k as u32 / cols) * (h + gap));
        for y in 0..t.height.min(h) {
            let src = &t.rgb[(y * t.width * 3) as usize..((y * t.width + t.width.min(w)) * 3) as usize];
            let at = (((y0 + y) * sheet.width + x0) * 3) as usize;
            sheet.rgb[at..at + src.len()].copy_from_slice(src);
        }
    }
    sheet
}

/// A plot area inside a canvas with data ranges on both axes.
struct Frame {
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
    xr: (f32, f32),
    yr: (f32, f32),
    log_y: bool,
}

impl Frame {
    fn fy(&self, v: f32) -> f32 {
        let t = |v: f32| if self.log_y { v.max(1e-12).log10() } else { v };
        self.y1 - (t(v) - t(self.yr.0)) / (t(self.yr.1) - t(self.yr.0)).max(1e-12) * (self.y1 - self.y0)
    }
    fn fx(&self, v: f32) -> f32 {
        self.x0 + (v - self.xr.0) / (self.xr.1 - self.xr.0).max(1e-12) * (self.x1 - self.x0)
    }
}

fn fmt_tick(v: f32) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// "Nice" linear ticks covering `lo..hi`.
fn ticks(lo: f32, hi: f32, n: usize) -> Vec<f32> {
    let raw = (hi - lo).max(1e-12) / n as f32;
    let mag = 10f32.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + step * 1e-3 {
        out.push(v);
        v += step;
    }
    out
}

fn axes(c: &mut Canvas, f: &Frame, title: &str, xlabel: &str, ylabel: &str, xticks: bool) {
    c.rect(f.x0, f.y0, f.x1, f.y1, None, Some(BLACK));
    c.text(title, ((f.x0 + f.x1) / 2.0, f.y0 - 10.0), Alignment::Center, BLACK);
    c.text(xlabel, ((f.x0 + f.x1) / 2.0, f.y1 + 30.0), Alignment::Center, BLACK);
    c.text(ylabel, (f.x0, f.y0 - 24.0), Alignment::Left, BLACK);
    let yt: Vec<f32> = if f.log_y {
        let (a, b) = (f.yr.0.max(1e-12).log10().floor() as i32, f.yr.1.max(1e-12).log10().ceil() as i32);
        (a..=b).map(|e| 10f32.powi(e)).filter(|v| *v >= f.yr.0 * 0.999 && *v <= f.yr.1 * 1.001).collect()
    } else {
        ticks(f.yr.0, f.yr.1, 6)
    };
    for v in yt {
        let y = f.fy(v);
        c.line((f.x0 - 4.0, y), (f.x0, y), BLACK, 1);
        c.line((f.x0 + 1.0, y), (f.x1 - 1.0, y), [225, 225, 225], 1);
        c.text(&fmt_tick(v), (f.x0 - 6.0, y + 3.0), Alignment::Right, BLACK);
    }
    if xticks {
        for v in ticks(f.xr.0, f.xr.1, 8) {
            let x = f.fx(v);
            c.line((x, f.y1), (x, f.y1 + 4.0), BLACK, 1);
            c.text(&fmt_tick(v), (x, f.y1 + 15.0), Alignment::Center, BLACK);
        }
    }
}

/// A line chart of several named series of (x, y) points; `log_y` for losses.
/// A named series of (x, y) points and its colour.
pub type Series<'a> = (&'a str, Vec<(f32, f32)>, [u8; 3]);

pub fn line_chart(title: &str, xlabel: &str, ylabel: &str, series: &[Series], log_y: bool) -> Canvas {
    let mut c = Canvas::new(720, 440);
    let pts =
        series.iter().flat_map(|s| s.1.iter()).filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0));
    let (mut xr, mut yr) = ((f32::MAX, f32::MIN), (f32::MAX, f32::MIN));
    for p in pts {
        xr = (xr.0.min(p.0), xr.1.max(p.0));
        yr = (yr.0.min(p.1), yr.1.max(p.1));
    }
    if xr.0 > xr.1 {
        xr = (0.0, 1.0);
        yr = (0.1, 1.0);
    }
    if xr.1 <= xr.0 {
        xr.1 = xr.0 + 1.0;
    }
    if log_y {
        yr = (10f32.powf(yr.0.log10().floor()), 10f32.powf(yr.1.log10().ceil()));
    } else {
        let pad = ((yr.1 - yr.0) * 0.05).max(1e-6);
        yr = ((yr.0 - pad).min(0.0f32.max(yr.0 - pad)), yr.1 + pad);
    }
    let f = Frame { x0: 70.0, y0: 50.0, x1: 700.0, y1: 390.0, xr, yr, log_y };
    axes(&mut c, &f, title, xlabel, ylabel, true);
    for (k, (name, pts, col)) in series.iter().enumerate() {
        let visible: Vec<(f32, f32)> =
            pts.iter().copied().filter(|p| p.1.is_finite() && (!log_y || p.1 > 0.0)).collect();
        for w in visible.windows(2) {
            c.line((f.fx(w[0].0), f.fy(w[0].1)), (f.fx(w[1].0), f.fy(w[1].1)), *col, 2);
        }
        if visible.len() == 1 {
            c.dot((f.fx(visible[0].0), f.fy(visible[0].1)), 5, *col);
        }
        let ly = f.y0 + 14.0 + 14.0 * k as f32;
        c.line((f.x1 - 150.0, ly - 3.0), (f.x1 - 130.0, ly - 3.0), *col, 2);
        c.text(name, (f.x1 - 124.0, ly), Alignment::Left, BLACK);
    }
    c
}

/// Quartiles by linear interpolation (as numpy's default).
pub fn quantile(sorted: &[f32], q: f32) -> f32 {
    if sorted.is_empty() {
        return f32::NAN;
    }
    let pos = q * (sorted.len() - 1) as f32;
    let (i, t) = (pos.floor() as usize, pos.fract());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] * (1.0 - t) + sorted[j] * t
}

/// Scott's rule bandwidth of a Gaussian kernel density estimate.
fn bandwidth(values: &[f32]) -> f32 {
    let v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len().max(1) as f32;
    let mean = v.iter().sum::<f32>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n).sqrt();
    1.06 * sd * n.powf(-0.2)
}

/// Violin plots (Gaussian kernel density, Scott's bandwidth) with a box from the first to the third
/// quartile, the median, whiskers to the extremes within 1.5 IQR, and every value as a dot beside it.
/// `marks` draws a dashed reference line per group (e.g. the trivial baseline's mean).
pub fn violin(title: &str, ylabel: &str, groups: &[(&str, Vec<f32>, [u8; 3])], marks: &[(usize, f32, &str)]) -> Canvas {
    let mut c = Canvas::new(240 * groups.len().max(1) as u32 + 80, 480);
    let all: Vec<f32> = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .chain(marks.iter().map(|m| m.1))
        .filter(|v| v.is_finite())
        .collect();
    // Room above the largest value for the violin's tail (two bandwidths).
    let tail = groups.iter().map(|g| 2.0 * bandwidth(&g.1)).fold(0.0f32, f32::max);
    let hi = (all.iter().copied().fold(0.0f32, f32::max) + tail).max(1e-3) * 1.05;
    let f = Frame {
        x0: 70.0,
        y0: 50.0,
        x1: c.width as f32 - 10.0,
        y1: 430.0,
        xr: (0.0, groups.len() as f32),
        yr: (0.0, hi),
        log_y: false,
    };
    axes(&mut c, &f, title, "", ylabel, false);
    for (k, (name, values, col)) in groups.iter().enumerate() {
        let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f32::total_cmp);
        let centre = f.fx(k as f32 + 0.55);
        c.text(&format!("{name} (n={})", v.len()), (f.fx(k as f32 + 0.5), f.y1 + 18.0), Alignment::Center, BLACK);
        if v.is_empty() {
            continue;
        }
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        let bw = bandwidth(&v).max(hi * 1e-3);
        let density = |y: f32| v.iter().map(|x| (-0.5 * ((y - x) / bw).powi(2)).exp()).sum::<f32>();
        let (ylo, yhi) = (f.fy(v[0] - 2.0 * bw).min(f.y1), f.fy(v[v.len() - 1] + 2.0 * bw).max(f.y0));
        let rows: Vec<(i32, f32)> = (yhi as i32..=ylo as i32)
            .map(|py| (py, density(f.yr.0 + (f.y1 - py as f32) / (f.y1 - f.y0) * (f.yr.1 - f.yr.0))))
            .collect();
        let peak = rows.iter().map(|r| r.1).fold(0.0f32, f32::max).max(1e-12);
        let half = 0.30 * (f.fx(1.0) - f.fx(0.0));
        for (py, d) in rows {
            let w = half * d / peak;
            for px in (centre - w).round() as i32..=(centre + w).round() as i32 {
                c.blend(px, py, *col, 0.35);
            }
        }
        let (q1, med, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
        let iqr = q3 - q1;
        let wlo = v.iter().copied().find(|x| *x >= q1 - 1.5 * iqr).unwrap_or(v[0]);
        let whi = v.iter().rev().copied().find(|x| *x <= q3 + 1.5 * iqr).unwrap_or(v[v.len() - 1]);
        let bx = 0.06 * (f.fx(1.0) - f.fx(0.0));
        c.line((centre, f.fy(wlo)), (centre, f.fy(q1)), BLACK, 1);
        c.line((centre, f.fy(q3)), (centre, f.fy(whi)), BLACK, 1);
        c.line((centre - bx / 2.0, f.fy(wlo)), (centre + bx / 2.0, f.fy(wlo)), BLACK, 1);
        c.line((centre - bx / 2.0, f.fy(whi)), (centre + bx / 2.0, f.fy(whi)), BLACK, 1);
        c.rect(centre - bx, f.fy(q3), centre + bx, f.fy(q1), Some([250, 250, 250]), Some(BLACK));
        c.line((centre - bx, f.fy(med)), (centre + bx, f.fy(med)), [200, 0, 0], 2);
        // The individual values, jittered deterministically, left of the violin (as in Fig. 5).
        let dots_x = f.fx(k as f32 + 0.15);
        for (i, x) in v.iter().enumerate() {
            let jitter = ((i as u64).wrapping_mul(2654435761) % 1000) as f32 / 1000.0 - 0.5;
            c.dot((dots_x + jitter * 0.12 * (f.fx(1.0) - f.fx(0.0)), f.fy(*x)), 4, [40, 40, 40]);
        }
        c.text(
            &format!("mean {mean:.2}  median {med:.2}"),
            (f.fx(k as f32 + 0.5), f.y0 + 14.0),
            Alignment::Center,
            BLACK,
        );
    }
    for (k, value, label) in marks {
        let y = f.fy(*value);
        let (xa, xb) = (f.fx(*k as f32 + 0.05), f.fx(*k as f32 + 0.95));
        let mut x = xa;
        while x < xb {
            c.line((x, y), ((x + 6.0).min(xb), y), GREY, 1);
            x += 10.0;
        }
        c.text(label, (xb, y - 3.0), Alignment::Right, GREY);
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert!((quantile(&v, 0.5) - 2.5).abs() < 1e-6);
        assert!((quantile(&v, 0.25) - 1.75).abs() < 1e-6);
    }

    #[test]
    fn plots_draw_their_data() {
        let chart = line_chart("t", "x", "y", &[("a", vec![(0.0, 1.0), (10.0, 0.01)], BLUE)], true);
        let coloured = |c: &Canvas, col: [u8; 3]| c.rgb.chunks(3).filter(|p| *p == col).count();
        assert!(coloured(&chart, BLUE) > 100, "the series is drawn");
        let v = violin("e", "px", &[("grab", vec![1.0, 2.0, 2.5, 3.0, 8.0], ORANGE)], &[(0, 5.0, "baseline")]);
        assert!(v.rgb.chunks(3).any(|p| p != [255, 255, 255] && p != [0, 0, 0]), "the violin is filled");
    }
}
