//! Raster figures written as PNG: line charts (loss and coverage curves) and violin plots with a
//! box, whiskers and the individual values as dots (the reference's Fig. 5), drawn by `plotters`
//! with a bundled font (nothing to install); and the RGB8 canvas that contact sheets are tiled
//! from and overlays' prediction dots are drawn on (by `embedded-graphics`).

use super::io::write_atomic;
use super::png::encode_png;
use crate::{Error, Result};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::{Circle, PrimitiveStyle};
use plotters::drawing::IntoDrawingArea;
use plotters::prelude as pl;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::IntoFont;
use std::path::Path;

pub const BLUE: [u8; 3] = [31, 119, 180];
pub const ORANGE: [u8; 3] = [255, 127, 14];
pub const GREEN: [u8; 3] = [44, 160, 44];
pub const GREY: [u8; 3] = [120, 120, 120];
pub const RED: [u8; 3] = [214, 39, 40];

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

    pub fn dot(&mut self, at: (f32, f32), diameter: u32, c: [u8; 3]) {
        let top_left =
            Point::new((at.0 - diameter as f32 / 2.0).round() as i32, (at.1 - diameter as f32 / 2.0).round() as i32);
        Circle::new(top_left, diameter).into_styled(PrimitiveStyle::with_fill(colour(c))).draw(self).ok();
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

/// A named series of (x, y) points and its colour.
pub type Series<'a> = (&'a str, Vec<(f32, f32)>, [u8; 3]);

/// The bundled font (DejaVu Sans, assets/fonts) registered with plotters once per process: no
/// system font is looked up.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        // A font compiled into the binary either parses or never will: a test draws with it.
        plotters::style::register_font("sans-serif", pl::FontStyle::Normal, bytes)
            .unwrap_or_else(|_| panic!("the bundled DejaVu Sans parses"));
    });
}

fn rgb(c: [u8; 3]) -> pl::RGBColor {
    pl::RGBColor(c[0], c[1], c[2])
}

/// A `width × height` plot drawn by `f` with plotters into a white canvas.
fn plot(
    width: u32,
    height: u32,
    f: impl FnOnce(&pl::DrawingArea<pl::BitMapBackend, plotters::coord::Shift>) -> std::result::Result<(), String>,
) -> Result<Canvas> {
    register_font();
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = pl::BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        f(&root).map_err(Error::Plot)?;
        root.present().map_err(|e| Error::Plot(e.to_string()))?;
    }
    Ok(Canvas::from_rgb(buf, width, height))
}

/// A line chart of several named series of (x, y) points, with a legend; `log_y` for losses.
pub fn line_chart(title: &str, xlabel: &str, ylabel: &str, series: &[Series], log_y: bool) -> Result<Canvas> {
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
    plot(720, 440, |root| {
        let e = |e: pl::DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&pl::WHITE).map_err(e)?;
        let mut b = pl::ChartBuilder::on(root);
        b.caption(title, ("sans-serif", 16)).margin(14).x_label_area_size(40).y_label_area_size(60);
        if log_y {
            let mut chart = b.build_cartesian_2d(xr.0..xr.1, pl::IntoLogRange::log_scale(yr.0..yr.1)).map_err(e)?;
            lines(&mut chart, (xlabel, ylabel), series, log_y).map_err(e)
        } else {
            let mut chart = b.build_cartesian_2d(xr.0..xr.1, yr.0..yr.1).map_err(e)?;
            lines(&mut chart, (xlabel, ylabel), series, log_y).map_err(e)
        }
    })
}

/// The axes, the series and the legend of [`line_chart`] on either y scale.
fn lines<'a, Y>(
    chart: &mut pl::ChartContext<'a, pl::BitMapBackend<'a>, pl::Cartesian2d<plotters::coord::types::RangedCoordf32, Y>>,
    (xlabel, ylabel): (&str, &str),
    series: &[Series],
    log_y: bool,
) -> std::result::Result<(), pl::DrawingAreaErrorKind<plotters_bitmap::BitMapBackendError>>
where
    Y: pl::Ranged<ValueType = f32> + plotters::coord::ranged1d::ValueFormatter<f32>,
{
    use pl::Color;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .light_line_style(pl::RGBColor(246, 246, 246))
        .label_style(("sans-serif", 12))
        .draw()?;
    for (name, pts, col) in series {
        let visible: Vec<(f32, f32)> =
            pts.iter().copied().filter(|p| p.1.is_finite() && (!log_y || p.1 > 0.0)).collect();
        let c = rgb(*col);
        if let [one] = visible[..] {
            chart.draw_series(std::iter::once(pl::Circle::new(one, 3, c.filled())))?;
        }
        chart
            .draw_series(pl::LineSeries::new(visible, c.stroke_width(2)))?
            .label(*name)
            .legend(move |(x, y)| pl::PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(pl::SeriesLabelPosition::UpperRight)
        .background_style(pl::WHITE.mix(0.85))
        .border_style(pl::RGBColor(200, 200, 200))
        .label_font(("sans-serif", 12))
        .draw()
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
pub fn violin(
    title: &str,
    ylabel: &str,
    groups: &[(&str, Vec<f32>, [u8; 3])],
    marks: &[(usize, f32, &str)],
) -> Result<Canvas> {
    use pl::Color;
    let all: Vec<f32> = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .chain(marks.iter().map(|m| m.1))
        .filter(|v| v.is_finite())
        .collect();
    // Room above the largest value for the violin's tail (two bandwidths), and for the captions.
    let tail = groups.iter().map(|g| 2.0 * bandwidth(&g.1)).fold(0.0f32, f32::max);
    let hi = (all.iter().copied().fold(0.0f32, f32::max) + tail).max(1e-3) * 1.12;
    let n = groups.len().max(1);
    plot(240 * n as u32 + 80, 480, |root| {
        let e = |e: pl::DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&pl::WHITE).map_err(e)?;
        let mut chart = pl::ChartBuilder::on(root)
            .caption(title, ("sans-serif", 16))
            .margin(14)
            .x_label_area_size(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0f32..n as f32, 0f32..hi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(ylabel)
            .light_line_style(pl::WHITE)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        let black = pl::BLACK;
        let text = |s: String, at: (f32, f32)| {
            let style = pl::TextStyle::from(("sans-serif", 12).into_font())
                .color(&pl::BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top));
            pl::Text::new(s, at, style)
        };
        for (k, (name, values, col)) in groups.iter().enumerate() {
            let x = k as f32;
            let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
            v.sort_by(f32::total_cmp);
            chart.draw_series([text(format!("{name} (n={})", v.len()), (x + 0.5, hi))]).map_err(e)?;
            if v.is_empty() {
                continue;
            }
            let centre = x + 0.55;
            let mean = v.iter().sum::<f32>() / v.len() as f32;
            let bw = bandwidth(&v).max(hi * 1e-3);
            let density = |y: f32| v.iter().map(|x| (-0.5 * ((y - x) / bw).powi(2)).exp()).sum::<f32>();
            let (ylo, yhi) = ((v[0] - 2.0 * bw).max(0.0), (v[v.len() - 1] + 2.0 * bw).min(hi));
            let rows: Vec<(f32, f32)> =
                (0..=200).map(|i| ylo + (yhi - ylo) * i as f32 / 200.0).map(|y| (y, density(y))).collect();
            let peak = rows.iter().map(|r| r.1).fold(0.0f32, f32::max).max(1e-12);
            let outline: Vec<(f32, f32)> = rows
                .iter()
                .map(|&(y, d)| (centre - 0.30 * d / peak, y))
                .chain(rows.iter().rev().map(|&(y, d)| (centre + 0.30 * d / peak, y)))
                .collect();
            chart.draw_series([pl::Polygon::new(outline, rgb(*col).mix(0.35).filled())]).map_err(e)?;
            let (q1, med, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
            let iqr = q3 - q1;
            let wlo = v.iter().copied().find(|x| *x >= q1 - 1.5 * iqr).unwrap_or(v[0]);
            let whi = v.iter().rev().copied().find(|x| *x <= q3 + 1.5 * iqr).unwrap_or(v[v.len() - 1]);
            let bx = 0.06;
            let path = |pts: Vec<(f32, f32)>| pl::PathElement::new(pts, black.stroke_width(1));
            chart
                .draw_series([
                    path(vec![(centre, wlo), (centre, q1)]),
                    path(vec![(centre, q3), (centre, whi)]),
                    path(vec![(centre - bx / 2.0, wlo), (centre + bx / 2.0, wlo)]),
                    path(vec![(centre - bx / 2.0, whi), (centre + bx / 2.0, whi)]),
                ])
                .map_err(e)?;
            chart
                .draw_series([
                    pl::Rectangle::new([(centre - bx, q1), (centre + bx, q3)], pl::RGBColor(250, 250, 250).filled()),
                    pl::Rectangle::new([(centre - bx, q1), (centre + bx, q3)], black.stroke_width(1)),
                ])
                .map_err(e)?;
            chart
                .draw_series([pl::PathElement::new(
                    vec![(centre - bx, med), (centre + bx, med)],
                    pl::RGBColor(200, 0, 0).stroke_width(2),
                )])
                .map_err(e)?;
            // The individual values, jittered deterministically, left of the violin (as in Fig. 5).
            chart
                .draw_series(v.iter().enumerate().map(|(i, y)| {
                    let jitter = ((i as u64).wrapping_mul(2654435761) % 1000) as f32 / 1000.0 - 0.5;
                    pl::Circle::new((x + 0.15 + jitter * 0.12, *y), 2, pl::RGBColor(40, 40, 40).filled())
                }))
                .map_err(e)?;
            chart.draw_series([text(format!("mean {mean:.2}  median {med:.2}"), (x + 0.5, hi * 0.955))]).map_err(e)?;
        }
        let grey = rgb(GREY);
        for (k, value, label) in marks {
            let (xa, xb) = (*k as f32 + 0.05, *k as f32 + 0.95);
            let dashes = (0..).map(|i| xa + i as f32 * 0.04).take_while(|x| *x < xb);
            chart
                .draw_series(dashes.map(|x| {
                    pl::PathElement::new(vec![(x, *value), ((x + 0.025).min(xb), *value)], grey.stroke_width(1))
                }))
                .map_err(e)?;
            let style = pl::TextStyle::from(("sans-serif", 11).into_font())
                .color(&grey)
                .pos(Pos::new(HPos::Right, VPos::Bottom));
            chart.draw_series([pl::Text::new(label.to_string(), (xb, *value), style)]).map_err(e)?;
        }
        Ok(())
    })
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
        let chart = line_chart("t", "x", "y", &[("a", vec![(0.0, 1.0), (10.0, 0.01)], BLUE)], true).unwrap();
        let coloured = |c: &Canvas, col: [u8; 3]| c.rgb.chunks(3).filter(|p| *p == col).count();
        assert!(coloured(&chart, BLUE) > 100, "the series is drawn");
        let v = violin("e", "px", &[("grab", vec![1.0, 2.0, 2.5, 3.0, 8.0], ORANGE)], &[(0, 5.0, "baseline")]).unwrap();
        assert!(v.rgb.chunks(3).any(|p| p != [255, 255, 255] && p != [0, 0, 0]), "the violin is filled");
    }
}
