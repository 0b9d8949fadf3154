//! Figures of a report, drawn with `plotters` to PNG and SVG.
//!
//! A [`Figure`] is a grid of [`Panel`]s; each panel holds line series (time
//! plots, x–y plots, frequency plots on a log axis) or histograms, with a
//! caption, axis labels with units and a legend in a strip of its own above
//! the plot (never over the data). [`Figure::render`] writes `NAME.png` and
//! `NAME.svg`; the PNG is a palette image
//! ([`super::palette`]).
//!
//! - Colours are the Okabe–Ito palette ([`colors`]), which stays distinct for
//!   the common colour-vision deficiencies; line styles tell the roles apart
//!   as well: target solid, estimate dashed, true pose dotted ([`Dash`]).
//! - [`Band`]s shade spans of the x axis (the labelled segments along a time
//!   axis) and name them in the space kept free above the data.
//! - A panel may fix its ranges ([`Panel::y_range`]); lines are clipped to
//!   the plot area, so a start-up spike outside the range is cut at the frame
//!   instead of being drawn over the next panel.
//!
//! Text on bitmaps needs a font: the engine bundles DejaVu Sans
//! (`engine/assets/DejaVuSans.ttf`, Bitstream Vera licence, beside it) and
//! registers it with plotters' `ab_glyph` backend as `sans-serif` before the
//! first drawing ([`register_font`]); no system font library is used.
//!
//! Long time series are reduced to at most [`MAX_POINTS`] points per series
//! by keeping each bucket's minimum and maximum, so peaks stay visible.

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The bundled font (DejaVu Sans).
pub static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Font family name the figures use.
pub const FAMILY: &str = "sans-serif";
/// The x label of a time axis (s since the log's start, the replay's time).
pub const TIME_LABEL: &str = "time (s)";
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

/// The Okabe–Ito palette (Okabe & Ito, *Color Universal Design*, 2008) and
/// the role of each colour in the figures.
pub mod colors {
    use plotters::style::RGBColor;
    pub const BLACK: RGBColor = RGBColor(0, 0, 0);
    pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
    pub const SKY_BLUE: RGBColor = RGBColor(86, 180, 233);
    pub const BLUISH_GREEN: RGBColor = RGBColor(0, 158, 115);
    pub const YELLOW: RGBColor = RGBColor(240, 228, 66);
    pub const BLUE: RGBColor = RGBColor(0, 114, 178);
    pub const VERMILLION: RGBColor = RGBColor(213, 94, 0);
    pub const REDDISH_PURPLE: RGBColor = RGBColor(204, 121, 167);
    /// What was asked: drawn solid.
    pub const TARGET: RGBColor = BLACK;
    /// What the engine estimated: drawn dashed, on top.
    pub const ESTIMATE: RGBColor = VERMILLION;
    /// The simulator's true pose: drawn dotted.
    pub const TRUE: RGBColor = BLUE;
    /// What the IMU measured.
    pub const IMU: RGBColor = SKY_BLUE;
    /// Limits, reference lines.
    pub const LIMIT: RGBColor = RGBColor(110, 110, 110);
    /// The three components x, y, z of a vector.
    pub const AXES: [RGBColor; 3] = [BLUE, VERMILLION, BLUISH_GREEN];
    /// Shading of labelled segments, alternating.
    pub const SEGMENT_FILL: [RGBColor; 2] = [RGBColor(226, 238, 248), RGBColor(250, 238, 214)];
    /// Shading of the engine's own motion (approach, stop, hold).
    pub const ENGINE_FILL: RGBColor = RGBColor(228, 228, 228);
}

/// How a line is stroked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dash {
    Solid,
    /// Dashes of 9 px with gaps of 5 px.
    Dashed,
    /// Dots 2 px long every 5 px.
    Dotted,
}

/// One curve, or one histogram's values.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    /// Points `(x, y)`; for a histogram panel only `y` is used (the values).
    pub points: Vec<(f64, f64)>,
    pub dash: Dash,
    /// Stroke width (px).
    pub width: u32,
}

impl Series {
    fn new(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.to_string(),
            color,
            points,
            dash: Dash::Solid,
            width: 2,
        }
    }

    /// A time series `y(t)`, decimated for drawing.
    pub fn time(name: &str, color: RGBColor, t: &[f64], y: &[f64]) -> Series {
        Series::new(name, color, decimate(t, y, MAX_POINTS))
    }

    /// A parametric curve `(x, y)`, thinned by stride.
    pub fn xy(name: &str, color: RGBColor, x: &[f64], y: &[f64]) -> Series {
        let stride = x.len().div_ceil(MAX_POINTS).max(1);
        Series::new(
            name,
            color,
            x.iter()
                .zip(y)
                .step_by(stride)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(a, b)| (*a, *b))
                .collect(),
        )
    }

    /// Values for a histogram.
    pub fn values(name: &str, color: RGBColor, v: &[f64]) -> Series {
        Series::new(
            name,
            color,
            v.iter()
                .filter(|v| v.is_finite())
                .map(|v| (0.0, *v))
                .collect(),
        )
    }

    /// Stroke it dashed.
    pub fn dashed(mut self) -> Series {
        self.dash = Dash::Dashed;
        self
    }

    /// Stroke it dotted.
    pub fn dotted(mut self) -> Series {
        self.dash = Dash::Dotted;
        self
    }

    /// Stroke width (px).
    pub fn width(mut self, w: u32) -> Series {
        self.width = w;
        self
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

/// A shaded span of the x axis with its name (a labelled segment).
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    pub x0: f64,
    pub x1: f64,
    pub label: String,
    pub fill: RGBColor,
}

/// A reference line across the plot, `x = value` (vertical) or `y = value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Rule {
    pub vertical: bool,
    pub value: f64,
    pub label: String,
    pub color: RGBColor,
}

/// A marked point with a label beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    pub x: f64,
    pub y: f64,
    pub label: String,
    pub color: RGBColor,
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub kind: PanelKind,
    pub series: Vec<Series>,
    /// Shaded spans along x, drawn under the data, named above it.
    pub bands: Vec<Band>,
    pub rules: Vec<Rule>,
    pub markers: Vec<Marker>,
    /// Logarithmic x axis (frequency plots); needs a positive range.
    pub x_log: bool,
    /// Fixed ranges; otherwise from the data, 5 % padded. Lines outside are clipped.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// One line of text in the legend strip after the entries (e.g. "estimate = true to 0.01 mm").
    pub note: Option<String>,
    /// The x axis is the log's time: the page maps a click on it to a
    /// time of the replay ([`TimeAxis`]). Set by [`Panel::lines`] when the
    /// x label is [`TIME_LABEL`].
    pub time_axis: bool,
}

/// Where a panel's time axis is in a figure's PNG: a click at pixel `x`
/// inside `[left, right] × [top, bottom]` is the time
/// `t0 + (x − left) / (right − left) · (t1 − t0)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeAxis {
    /// Pixels of the plotting area in the PNG.
    pub left: i32,
    pub right: i32,
    pub top: i32,
    pub bottom: i32,
    /// The times at `left` and `right` (s).
    pub t0: f64,
    pub t1: f64,
}

/// What [`Figure::render`] wrote.
#[derive(Clone, Debug)]
pub struct Drawn {
    pub png: PathBuf,
    pub svg: PathBuf,
    /// The time axes of its panels, in PNG pixels.
    pub time_axes: Vec<TimeAxis>,
}

impl Panel {
    /// A line panel with these labels and series, nothing else.
    pub fn lines(title: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> Panel {
        Panel {
            title: title.to_string(),
            x_label: x_label.to_string(),
            y_label: y_label.to_string(),
            kind: PanelKind::Lines,
            series,
            bands: Vec::new(),
            rules: Vec::new(),
            markers: Vec::new(),
            x_log: false,
            x_range: None,
            y_range: None,
            note: None,
            time_axis: x_label == TIME_LABEL,
        }
    }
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

/// The parts of a polyline inside the rectangle `[x0, x1] × [y0, y1]`
/// (Liang–Barsky on each segment): runs of points, each drawn as one line.
pub fn clip_polyline(points: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let clip = |p: (f64, f64), q: (f64, f64)| -> Option<((f64, f64), (f64, f64))> {
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (den, num) in [
            (-dx, p.0 - x.0),
            (dx, x.1 - p.0),
            (-dy, p.1 - y.0),
            (dy, y.1 - p.1),
        ] {
            if den == 0.0 {
                if num < 0.0 {
                    return None;
                }
            } else {
                let r = num / den;
                if den < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        (t0 <= t1).then_some({
            (
                (p.0 + t0 * dx, p.1 + t0 * dy),
                (p.0 + t1 * dx, p.1 + t1 * dy),
            )
        })
    };
    for w in points.windows(2) {
        match clip(w[0], w[1]) {
            Some((a, b)) => {
                if run.last() != Some(&a) {
                    if run.len() > 1 {
                        runs.push(std::mem::take(&mut run));
                    }
                    run.clear();
                    run.push(a);
                }
                run.push(b);
            }
            None => {
                if run.len() > 1 {
                    runs.push(std::mem::take(&mut run));
                }
                run.clear();
            }
        }
    }
    if run.len() > 1 {
        runs.push(run);
    }
    if points.len() == 1 {
        let p = points[0];
        if p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1 {
            runs.push(vec![p]);
        }
    }
    runs
}

/// Why a figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters refused a drawing operation, or could not write the SVG
    /// (its error as text: the type depends on the drawing backend).
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The PNG could not be written.
    #[error("{0}")]
    Png(#[from] super::palette::PngError),
}

fn err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Range of the finite values, padded by 5 % (a flat signal gets ±0.5).
pub fn padded_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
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

/// Tick text: short, without trailing zeros.
fn tick(v: f64) -> String {
    let a = v.abs();
    // tick positions a rounding error off zero (1e-17) read as zero
    let s = if a < 1e-12 {
        "0".to_string()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

impl Figure {
    /// Draw to `dir/name.png` and `dir/name.svg`; returns both paths and
    /// where the time axes are in the PNG.
    pub fn render(&self, dir: &Path) -> Result<Drawn, PlotError> {
        register_font();
        let png = dir.join(format!("{}.png", self.name));
        let svg = dir.join(format!("{}.svg", self.name));
        let mut time_axes = Vec::new();
        {
            // drawn into memory, written as a palette PNG (super::palette)
            let (w, h) = self.size;
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, self.size).into_drawing_area();
                self.draw(&root, &mut time_axes)?;
                root.present().map_err(err)?;
            }
            super::palette::write_indexed(&png, w, h, &rgb)?;
        }
        {
            let root = SVGBackend::new(&svg, self.size).into_drawing_area();
            self.draw(&root, &mut Vec::new())?;
            root.present().map_err(err)?;
        }
        Ok(Drawn {
            png,
            svg,
            time_axes,
        })
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        axes: &mut Vec<TimeAxis>,
    ) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(err)?;
        let body = root
            .titled(&self.title, (FAMILY, 24).into_font().color(&BLACK))
            .map_err(err)?;
        let areas = body.split_evenly((self.rows, self.cols));
        for (area, panel) in areas.iter().zip(&self.panels) {
            draw_panel(area, panel, axes)?;
        }
        Ok(())
    }
}

/// Height of a panel's caption and of its legend strip (px).
const CAPTION_H: u32 = 24;
const LEGEND_H: u32 = 20;
/// Left label area (px): the legend starts where the plot does.
const Y_LABEL_W: u32 = 70;

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    axes: &mut Vec<TimeAxis>,
) -> Result<(), PlotError> {
    let (w, _) = area.dim_in_pixel();
    let (caption, rest) = area.split_vertically(CAPTION_H);
    caption
        .draw_text(
            &p.title,
            &(FAMILY, 17)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center)),
            (w as i32 / 2, CAPTION_H as i32 / 2 + 2),
        )
        .map_err(err)?;
    let entries: Vec<&Series> = p.series.iter().filter(|s| !s.name.is_empty()).collect();
    let body = if entries.is_empty() && p.note.is_none() {
        rest
    } else {
        let (strip, body) = rest.split_vertically(LEGEND_H);
        draw_legend(&strip, p, &entries)?;
        body
    };
    match p.kind {
        PanelKind::Histogram(bins) => draw_histogram(&body, p, bins),
        PanelKind::Lines | PanelKind::EqualAxes => {
            let (x0, x1) = p.x_range.unwrap_or_else(|| {
                let xs = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0));
                if p.x_log {
                    // a log axis pads by a factor, not by a share of the span
                    let (lo, hi) = xs
                        .filter(|v| v.is_finite() && *v > 0.0)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                            (l.min(v), h.max(v))
                        });
                    if lo.is_finite() && hi > lo {
                        (lo / 1.05, hi * 1.05)
                    } else {
                        (0.1, 10.0)
                    }
                } else {
                    padded_range(xs)
                }
            });
            let (mut y0, mut y1) = p.y_range.unwrap_or_else(|| {
                padded_range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)))
            });
            let (mut x0, mut x1) = (x0, x1);
            if p.kind == PanelKind::EqualAxes {
                let half = ((x1 - x0).max(y1 - y0)) / 2.0;
                let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                (x0, x1, y0, y1) = (cx - half, cx + half, cy - half, cy + half);
            }
            if !p.bands.is_empty() {
                // room above the data for the segment names
                y1 += 0.12 * (y1 - y0);
            }
            if p.x_log {
                let (lo, hi) = (x0.max(1e-9), x1.max(x0.max(1e-9) * 1.01));
                let chart = ChartBuilder::on(&body)
                    .margin_top(4)
                    .margin_right(14)
                    .margin_bottom(4)
                    .margin_left(4)
                    .x_label_area_size(38)
                    .y_label_area_size(Y_LABEL_W)
                    .build_cartesian_2d((lo..hi).log_scale(), y0..y1)
                    .map_err(err)?;
                draw_lines(chart, p, (lo, hi), (y0, y1))
            } else {
                let chart = ChartBuilder::on(&body)
                    .margin_top(4)
                    .margin_right(14)
                    .margin_bottom(4)
                    .margin_left(4)
                    .x_label_area_size(38)
                    .y_label_area_size(Y_LABEL_W)
                    .build_cartesian_2d(x0..x1, y0..y1)
                    .map_err(err)?;
                if p.time_axis {
                    let (a, b) = (
                        chart.backend_coord(&(x0, y1)),
                        chart.backend_coord(&(x1, y0)),
                    );
                    axes.push(TimeAxis {
                        left: a.0,
                        right: b.0,
                        top: a.1,
                        bottom: b.1,
                        t0: x0,
                        t1: x1,
                    });
                }
                draw_lines(chart, p, (x0, x1), (y0, y1))
            }
        }
    }
}

fn draw_legend<DB: DrawingBackend>(
    strip: &DrawingArea<DB, Shift>,
    p: &Panel,
    entries: &[&Series],
) -> Result<(), PlotError> {
    let font = (FAMILY, 13)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let mid = LEGEND_H as i32 / 2;
    let mut x = Y_LABEL_W as i32 + 6;
    for s in entries {
        let style = s.color.stroke_width(s.width.max(2));
        let sample: Vec<(i32, i32)> = vec![(x, mid), (x + 26, mid)];
        match s.dash {
            Dash::Solid => strip.draw(&PathElement::new(sample, style)).map_err(err)?,
            Dash::Dashed => strip
                .draw(&DashedPathElement::new(sample, 9, 5, style))
                .map_err(err)?,
            Dash::Dotted => strip
                .draw(&DashedPathElement::new(sample, 2, 4, style))
                .map_err(err)?,
        }
        x += 32;
        strip.draw_text(&s.name, &font, (x, mid)).map_err(err)?;
        let (tw, _) = strip.estimate_text_size(&s.name, &font).map_err(err)?;
        x += tw as i32 + 18;
    }
    if let Some(note) = &p.note {
        let gray = RGBColor(90, 90, 90);
        let f = (FAMILY, 12)
            .into_font()
            .color(&gray)
            .pos(Pos::new(HPos::Left, VPos::Center));
        strip.draw_text(note, &f, (x, mid)).map_err(err)?;
    }
    Ok(())
}

type Chart<'a, DB, X> = ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>;

fn draw_lines<DB, X>(
    mut chart: Chart<'_, DB, X>,
    p: &Panel,
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<(), PlotError>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    // 1. bands under everything
    for b in &p.bands {
        let (a, c) = (b.x0.max(xr.0), b.x1.min(xr.1));
        if a >= c {
            continue;
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, yr.0), (c, yr.1)],
                b.fill.filled(),
            )))
            .map_err(err)?;
    }
    // 2. the mesh
    let fmt = |v: &f64| tick(*v);
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .light_line_style(RGBColor(238, 238, 238).mix(0.8))
        .bold_line_style(RGBColor(200, 200, 200).mix(0.8))
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .draw()
        .map_err(err)?;
    // 3. band names, in the room kept above the data
    let name_font = (FAMILY, 12)
        .into_font()
        .color(&RGBColor(60, 60, 60))
        .pos(Pos::new(HPos::Left, VPos::Top));
    let area = chart.plotting_area();
    for b in &p.bands {
        let (a, c) = (b.x0.max(xr.0), b.x1.min(xr.1));
        if a >= c || b.label.is_empty() {
            continue;
        }
        let px = |x: f64| chart.backend_coord(&(x, yr.1)).0;
        let room = (px(c) - px(a) - 6).max(0) as u32;
        let (tw, _) = area.estimate_text_size(&b.label, &name_font).map_err(err)?;
        if tw <= room {
            area.draw(
                &(EmptyElement::at((a, yr.1))
                    + Text::new(b.label.clone(), (3, 3), name_font.clone())),
            )
            .map_err(err)?;
        }
    }
    // 4. rules
    for r in &p.rules {
        let pts = if r.vertical {
            vec![(r.value, yr.0), (r.value, yr.1)]
        } else {
            vec![(xr.0, r.value), (xr.1, r.value)]
        };
        for run in clip_polyline(&pts, xr, yr) {
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    run,
                    6,
                    4,
                    r.color.stroke_width(1),
                )))
                .map_err(err)?;
        }
        if !r.label.is_empty() {
            let f = (FAMILY, 12).into_font().color(&r.color);
            let (at, off) = if r.vertical {
                ((r.value, yr.0 + 0.08 * (yr.1 - yr.0)), (4, -16))
            } else {
                ((xr.0, r.value), (6, -16))
            };
            if at.0 >= xr.0 && at.0 <= xr.1 && at.1 >= yr.0 && at.1 <= yr.1 {
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(at) + Text::new(r.label.clone(), off, f),
                    ))
                    .map_err(err)?;
            }
        }
    }
    // 5. the series, in order (later ones on top), clipped to the frame
    for s in &p.series {
        let style = s.color.stroke_width(s.width);
        for run in clip_polyline(&s.points, xr, yr) {
            match s.dash {
                Dash::Solid => chart
                    .draw_series(std::iter::once(PathElement::new(run, style)))
                    .map(|_| ()),
                Dash::Dashed => chart
                    .draw_series(std::iter::once(DashedPathElement::new(run, 9, 5, style)))
                    .map(|_| ()),
                Dash::Dotted => chart
                    .draw_series(std::iter::once(DashedPathElement::new(run, 2, 4, style)))
                    .map(|_| ()),
            }
            .map_err(err)?;
        }
    }
    // 6. markers with their labels
    for m in &p.markers {
        if !(m.x >= xr.0 && m.x <= xr.1 && m.y >= yr.0 && m.y <= yr.1) {
            continue;
        }
        let f = (FAMILY, 13).into_font().color(&m.color);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((m.x, m.y))
                    + Circle::new((0, 0), 5, m.color.stroke_width(2))
                    + Text::new(m.label.clone(), (9, -6), f),
            ))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_histogram<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    bins: usize,
) -> Result<(), PlotError> {
    let bins = bins.max(1);
    let (lo, hi) = padded_range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)));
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
        .margin_top(4)
        .margin_right(14)
        .margin_bottom(4)
        .margin_left(4)
        .x_label_area_size(38)
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(err)?;
    let fmt = |v: &f64| tick(*v);
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&fmt)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(err)?;
    for (s, c) in p.series.iter().zip(&counts) {
        let color = s.color;
        chart
            .draw_series(c.iter().enumerate().map(|(b, &k)| {
                let x0 = lo + b as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width, k as f64)], color.mix(0.7).filled())
            }))
            .map_err(err)?;
    }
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

    #[test]
    fn clipping_cuts_lines_at_the_frame() {
        // a spike from 0 to 10 and back in a frame y ∈ [−1, 1]
        let pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 10.0), (3.0, 0.0), (4.0, 0.0)];
        let runs = clip_polyline(&pts, (0.0, 4.0), (-1.0, 1.0));
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert_eq!(runs[0][0], (0.0, 0.0));
        let last = *runs[0].last().unwrap();
        assert!(
            (last.0 - 1.1).abs() < 1e-12 && (last.1 - 1.0).abs() < 1e-12,
            "{last:?}"
        );
        assert!((runs[1][0].0 - 2.9).abs() < 1e-12 && (runs[1][0].1 - 1.0).abs() < 1e-12);
        assert_eq!(*runs[1].last().unwrap(), (4.0, 0.0));
        for r in &runs {
            assert!(r.iter().all(|p| p.1 <= 1.0 + 1e-12 && p.1 >= -1.0 - 1e-12));
        }
        // wholly outside: nothing
        assert!(clip_polyline(&[(0.0, 5.0), (4.0, 6.0)], (0.0, 4.0), (-1.0, 1.0)).is_empty());
    }

    fn small_figure() -> Figure {
        let t = [0.0, 1.0, 2.0];
        Figure {
            name: "small".into(),
            title: "small".into(),
            rows: 1,
            cols: 2,
            size: (600, 300),
            panels: vec![
                Panel::lines(
                    "y(t)",
                    TIME_LABEL,
                    "y",
                    vec![
                        Series::time("y", colors::BLUE, &t, &[0.0, 1.0, 0.5]),
                        // a vertical line at t = 1.5 s
                        Series::xy("", colors::VERMILLION, &[1.5, 1.5], &[0.2, 0.8]).width(1),
                    ],
                ),
                Panel::lines(
                    "y(x)",
                    "x (mm)",
                    "y",
                    vec![Series::xy("y", colors::BLUE, &t, &t)],
                ),
            ],
        }
    }

    #[test]
    fn the_time_axis_is_found_in_the_png() {
        let dir = tempfile::tempdir().unwrap();
        let d = small_figure().render(dir.path()).unwrap();
        // the time panel only, in the left half, its range the data's padded by 5 %
        assert_eq!(d.time_axes.len(), 1, "{:?}", d.time_axes);
        let a = d.time_axes[0];
        assert!(a.left > 60 && a.left < a.right && a.right < 300, "{a:?}");
        assert!(a.top > 30 && a.top < a.bottom && a.bottom < 300, "{a:?}");
        assert!(
            (a.t0 + 0.1).abs() < 1e-12 && (a.t1 - 2.1).abs() < 1e-12,
            "{a:?}"
        );
        // the line at t = 1.5 s is where the axis says 1.5 s is
        let mut dec = png::Decoder::new(std::fs::File::open(&d.png).unwrap());
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec.read_info().unwrap();
        let mut px = vec![0; reader.output_buffer_size()];
        reader.next_frame(&mut px).unwrap();
        let vermillion = |x: usize, y: usize| px[(y * 600 + x) * 3..][..3] == [213, 94, 0];
        let cols: Vec<usize> = (0..300)
            .filter(|&x| (0..300).any(|y| vermillion(x, y)))
            .collect();
        let want = a.left as f64 + (1.5 - a.t0) / (a.t1 - a.t0) * (a.right - a.left) as f64;
        assert!(!cols.is_empty());
        for c in &cols {
            assert!(
                (*c as f64 - want).abs() <= 1.0,
                "line at x = {c}, the axis says {want:.1}"
            );
        }
    }

    #[test]
    fn a_figure_that_cannot_be_written_is_a_typed_error() {
        let e = small_figure()
            .render(Path::new("/nonexistent/folder"))
            .unwrap_err();
        assert!(matches!(e, PlotError::Png(_)), "{e:?}");
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(20.0), "20");
        assert_eq!(tick(-0.125), "-0.125");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(-5.6e-17), "0");
        assert_eq!(tick(150.0), "150");
    }
}
