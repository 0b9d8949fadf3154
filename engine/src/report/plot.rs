//! Figures of a report, drawn with `plotters` to PNG and SVG.
//!
//! A [`Figure`] is a grid of [`Panel`]s; each panel holds line series (time
//! plots, x–y plots) or histograms, with a caption, axis labels with units
//! and a legend. [`Figure::render`] writes `NAME.png` and `NAME.svg`.
//!
//! Text on bitmaps needs a font: the engine bundles DejaVu Sans
//! (`engine/assets/DejaVuSans.ttf`, Bitstream Vera licence, beside it) and
//! registers it with plotters' `ab_glyph` backend as `sans-serif` before the
//! first drawing ([`register_font`]); no system font library is used.
//!
//! Long time series are reduced to at most [`MAX_POINTS`] points per series
//! by keeping each bucket's minimum and maximum, so peaks stay visible.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The bundled font (DejaVu Sans).
pub static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Font family name the figures use.
pub const FAMILY: &str = "sans-serif";
/// Most points drawn per time series.
pub const MAX_POINTS: usize = 2400;

static REGISTER: Once = Once::new();

/// Register the bundled font with plotters (idempotent).
pub fn register_font() {
    REGISTER.call_once(|| {
        // The font is a valid TrueType file shipped in the source tree.
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .map_err(|_| ())
            .expect("the bundled DejaVu Sans font parses");
    });
}

/// Series colours, in order.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

/// One curve, or one histogram's values.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    /// Points `(x, y)`; for a histogram panel only `y` is used (the values).
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A time series `y(t)`, decimated for drawing.
    pub fn time(name: &str, color: RGBColor, t: &[f64], y: &[f64]) -> Series {
        Series {
            name: name.to_string(),
            color,
            points: decimate(t, y, MAX_POINTS),
        }
    }

    /// A parametric curve `(x, y)`, thinned by stride.
    pub fn xy(name: &str, color: RGBColor, x: &[f64], y: &[f64]) -> Series {
        let stride = x.len().div_ceil(MAX_POINTS).max(1);
        Series {
            name: name.to_string(),
            color,
            points: x
                .iter()
                .zip(y)
                .step_by(stride)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(a, b)| (*a, *b))
                .collect(),
        }
    }

    /// Values for a histogram.
    pub fn values(name: &str, color: RGBColor, v: &[f64]) -> Series {
        Series {
            name: name.to_string(),
            color,
            points: v
                .iter()
                .filter(|v| v.is_finite())
                .map(|v| (0.0, *v))
                .collect(),
        }
    }
}

/// How a panel draws its series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PanelKind {
    /// Lines through the points.
    Lines,
    /// Lines, with equal scales on both axes (x–y plots).
    EqualAxes,
    /// Histogram of each series' values with this many bins.
    Histogram(usize),
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub kind: PanelKind,
    pub series: Vec<Series>,
}

/// A grid of panels, written as `name.png` and `name.svg`.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem.
    pub name: String,
    pub title: String,
    pub rows: usize,
    pub cols: usize,
    /// Pixels.
    pub size: (u32, u32),
    /// Row-major.
    pub panels: Vec<Panel>,
}

/// Minimum/maximum decimation of `y(t)` to at most `max` points.
pub fn decimate(t: &[f64], y: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= max {
        return (0..n)
            .filter(|&i| y[i].is_finite())
            .map(|i| (t[i], y[i]))
            .collect();
    }
    let buckets = (max / 2).max(1);
    let mut out = Vec::with_capacity(2 * buckets);
    for b in 0..buckets {
        let i0 = b * n / buckets;
        let i1 = ((b + 1) * n / buckets).max(i0 + 1);
        let (mut lo, mut hi) = (None::<usize>, None::<usize>);
        for i in i0..i1 {
            if !y[i].is_finite() {
                continue;
            }
            if lo.is_none_or(|l| y[i] < y[l]) {
                lo = Some(i);
            }
            if hi.is_none_or(|h| y[i] > y[h]) {
                hi = Some(i);
            }
        }
        if let (Some(l), Some(h)) = (lo, hi) {
            let (a, c) = if l <= h { (l, h) } else { (h, l) };
            out.push((t[a], y[a]));
            if c != a {
                out.push((t[c], y[c]));
            }
        }
    }
    out
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 {
        0.05 * span
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}

impl Figure {
    /// Draw to `dir/name.png` and `dir/name.svg`; returns both paths.
    pub fn render(&self, dir: &Path) -> Result<(PathBuf, PathBuf), String> {
        register_font();
        let png = dir.join(format!("{}.png", self.name));
        let svg = dir.join(format!("{}.svg", self.name));
        {
            let root = BitMapBackend::new(&png, self.size).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(err)?;
        }
        {
            let root = SVGBackend::new(&svg, self.size).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(err)?;
        }
        Ok((png, svg))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FAMILY, 26).into_font().color(&BLACK))
            .map_err(err)?;
        let areas = body.split_evenly((self.rows, self.cols));
        for (area, panel) in areas.iter().zip(&self.panels) {
            draw_panel(area, panel)?;
        }
        Ok(())
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    match p.kind {
        PanelKind::Histogram(bins) => return draw_histogram(area, p, bins),
        PanelKind::Lines | PanelKind::EqualAxes => {}
    }
    let (mut x0, mut x1) = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)));
    let (mut y0, mut y1) = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)));
    if p.kind == PanelKind::EqualAxes {
        // same scale on both axes for a square-ish plot area
        let half = ((x1 - x0).max(y1 - y0)) / 2.0;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        (x0, x1, y0, y1) = (cx - half, cx + half, cy - half, cy + half);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FAMILY, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_labels(8)
        .y_labels(6)
        .draw()
        .map_err(err)?;
    for s in &p.series {
        let color = s.color;
        let drawn = chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(err)?;
        if !s.name.is_empty() {
            drawn.label(s.name.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
        }
    }
    if !p.series.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FAMILY, 13))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

fn draw_histogram<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    bins: usize,
) -> Result<(), String> {
    let bins = bins.max(1);
    let (lo, hi) = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)));
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<usize>> = p
        .series
        .iter()
        .map(|s| {
            let mut c = vec![0usize; bins];
            for (_, v) in &s.points {
                let b = (((v - lo) / width) as usize).min(bins - 1);
                c[b] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.08;
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FAMILY, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_labels(6)
        .y_labels(5)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(err)?;
    for (s, c) in p.series.iter().zip(&counts) {
        let color = s.color;
        chart
            .draw_series(c.iter().enumerate().map(|(b, &k)| {
                let x0 = lo + b as f64 * width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + width, k as f64)],
                    color.mix(0.55).filled(),
                )
            }))
            .map_err(err)?
            .label(s.name.as_str())
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.mix(0.55).filled())
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FAMILY, 13))
        .draw()
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_extremes() {
        let t: Vec<f64> = (0..100_000).map(|i| i as f64).collect();
        let mut y = vec![0.0; 100_000];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let d = decimate(&t, &y, 1000);
        assert!(d.len() <= 1000);
        assert!(d.contains(&(54_321.0, 7.0)) && d.contains(&(12_345.0, -3.0)));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
