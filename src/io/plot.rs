//! Line plots and heatmaps (the latter in `plot/heatmap.rs`), rasterised here and saved as PNG.
//!
//! A run writes a handful of simple figures (throughput against the number of environments, smoothed
//! reward curves, success rate against a cabinet offset, confusion matrices). Drawing them ourselves
//! keeps heavy plotting and font stacks out of the build: the only dependency is the `png` encoder.
//! Nothing is anti-aliased: lines are 2 px Bresenham lines, text is the bitmap font of
//! [`super::font`], and every colour in the raster is exactly one of the colours asked for, which
//! also makes figures easy to check pixel by pixel in tests.
//!
//! Layout of a [`LinePlot`], top to bottom: title, the y-axis label (drawn horizontally, above the
//! axis, because the font is not rotated), the plot area with its grid, series and legend, the x tick
//! labels, the x-axis label.

use std::fmt;
use std::path::Path;

use anyhow::{bail, Context};

use super::font;

mod heatmap;
pub use heatmap::Heatmap;

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];
/// Grid lines: light enough not to compete with the series.
const GRID: [u8; 3] = [225, 225, 225];
const LEGEND_BORDER: [u8; 3] = [160, 160, 160];
const NO_DATA: [u8; 3] = [120, 120, 120];

/// Spacing between layout elements, in pixels.
const PAD: i64 = 8;
const TITLE_SCALE: u32 = 2;
const TEXT_SCALE: u32 = 1;
const TICK_LEN: i64 = 4;
/// Gap between a tick mark and its label.
const TICK_GAP: i64 = 4;
const LINE_WIDTH: i64 = 2;
const MARKER_SIZE: i64 = 6;
/// Gap between the plot-area border and where the axis ranges start and end: the ranges snap to nice
/// ticks, so data often sits exactly on a range end (a reward of 0, a success rate of 1); the gap keeps
/// such lines and their markers clear of the border instead of hidden under it.
const INSET: i64 = 5;
/// Relative slack when deciding whether a value lies on a tick, against rounding in `value / step`.
const EPS: f64 = 1e-9;

/// Ten distinguishable colours (the "Tableau 10" set, also matplotlib's default cycle).
const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// The `i`-th of ten distinguishable colours; cycles after ten, so any index is valid.
pub fn palette(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

// ---------------------------------------------------------------------------------------------
// Raster
// ---------------------------------------------------------------------------------------------

/// An RGB raster, 8 bits per channel, rows top to bottom, no padding.
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` bytes: pixel `(x, y)` starts at `3 * (y * width + x)`.
    pub rgb: Vec<u8>,
}

// Hand-written so that a failed `assert_eq!` on images does not print a million bytes.
impl fmt::Debug for Image {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Image").field("width", &self.width).field("height", &self.height).finish_non_exhaustive()
    }
}

impl Image {
    /// An image filled with `color`.
    pub fn new(width: u32, height: u32, color: [u8; 3]) -> Self {
        let rgb = color.iter().copied().cycle().take(width as usize * height as usize * 3).collect();
        Self { width, height, rgb }
    }

    /// The colour at `(x, y)`. Panics outside the image, like slice indexing.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside a {}x{} image", self.width, self.height);
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Sets `(x, y)` to `color`; coordinates outside the image are ignored, so that drawing code
    /// needs no bounds checks of its own (signed, because shapes may start left of or above it).
    pub fn set_pixel(&mut self, x: i64, y: i64, color: [u8; 3]) {
        self.fill_rect(x, y, 1, 1, color);
    }

    /// Fills the `w` x `h` rectangle whose top-left corner is `(x, y)`, clipped to the image.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, color: [u8; 3]) {
        let x0 = x.max(0);
        let y0 = y.max(0);
        let x1 = x.saturating_add(w).min(i64::from(self.width));
        let y1 = y.saturating_add(h).min(i64::from(self.height));
        for row in y0..y1 {
            let start = 3 * (row as usize * self.width as usize + x0 as usize);
            for px in self.rgb[start..start + 3 * (x1 - x0).max(0) as usize].chunks_exact_mut(3) {
                px.copy_from_slice(&color);
            }
        }
    }

    /// Draws `text` with the built-in font, its top-left corner at `(x, y)`, each font pixel a
    /// `scale` x `scale` square. Characters outside printable ASCII are drawn as '?'.
    pub fn draw_text(&mut self, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
        let s = i64::from(scale);
        for (i, c) in text.chars().enumerate() {
            let gx = x + i as i64 * i64::from(font::ADVANCE) * s;
            let glyph = font::glyph(c);
            for row in 0..font::GLYPH_HEIGHT {
                for col in 0..font::GLYPH_WIDTH {
                    if font::lit(glyph, col, row) {
                        self.fill_rect(gx + i64::from(col) * s, y + i64::from(row) * s, s, s, color);
                    }
                }
            }
        }
    }

    /// The image as a PNG file (8-bit RGB). Panics if the image is empty (PNG has no 0-pixel
    /// images) or `rgb` has the wrong length; [`Image::save_png`] reports the first as an error.
    pub fn encode_png(&self) -> Vec<u8> {
        assert_eq!(self.rgb.len(), self.width as usize * self.height as usize * 3, "rgb length does not match the size");
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        // Writing into a Vec cannot fail for I/O reasons; what is left (a zero size) is a caller bug.
        let mut writer = encoder.write_header().expect("PNG header for a non-empty image");
        writer.write_image_data(&self.rgb).expect("PNG image data of the declared size");
        writer.finish().expect("PNG trailer");
        out
    }

    /// Writes the image as PNG to `path`, atomically: the bytes go to `path.with_extension("png.tmp")`,
    /// which is then renamed over `path`, so that a reader (or a crash) never sees half a figure.
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        if self.width == 0 || self.height == 0 {
            bail!("cannot save a {}x{} image to {}: PNG needs at least one pixel", self.width, self.height, path.display());
        }
        let tmp = path.with_extension("png.tmp");
        std::fs::write(&tmp, self.encode_png()).with_context(|| format!("writing {}", tmp.display()))?;
        if let Err(err) = std::fs::rename(&tmp, path) {
            // Best effort: do not leave the temporary file behind in the run folder.
            let _ = std::fs::remove_file(&tmp);
            return Err(err).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()));
        }
        Ok(())
    }
}

/// An inclusive pixel rectangle, used to clip series to the plot area.
#[derive(Clone, Copy, Debug)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

/// Fills a rectangle, clipped to `clip` (and to the image).
fn fill_clipped(img: &mut Image, clip: Rect, x: i64, y: i64, w: i64, h: i64, color: [u8; 3]) {
    let x0 = x.max(clip.x0);
    let y0 = y.max(clip.y0);
    let x1 = (x + w).min(clip.x1 + 1);
    let y1 = (y + h).min(clip.y1 + 1);
    img.fill_rect(x0, y0, x1 - x0, y1 - y0, color);
}

/// A 1 px outline of the rectangle `(x, y, w, h)`.
fn outline(img: &mut Image, x: i64, y: i64, w: i64, h: i64, color: [u8; 3]) {
    img.fill_rect(x, y, w, 1, color);
    img.fill_rect(x, y + h - 1, w, 1, color);
    img.fill_rect(x, y, 1, h, color);
    img.fill_rect(x + w - 1, y, 1, h, color);
}

/// Liang-Barsky: the part of segment `a`-`b` inside `r`, or `None`. Clipping before rasterising
/// bounds the work by the plot size even for points far outside a fixed `y_range`.
fn clip_segment(a: (f64, f64), b: (f64, f64), r: Rect) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    let edges = [(-dx, a.0 - r.x0 as f64), (dx, r.x1 as f64 - a.0), (-dy, a.1 - r.y0 as f64), (dy, r.y1 as f64 - a.1)];
    for (p, q) in edges {
        if p == 0.0 {
            if q < 0.0 {
                return None; // parallel to this edge and outside it
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(((a.0 + t0 * dx, a.1 + t0 * dy), (a.0 + t1 * dx, a.1 + t1 * dy)))
}

/// A line `LINE_WIDTH` px wide from `a` to `b` (pixel coordinates), clipped to `clip`: Bresenham,
/// with a `LINE_WIDTH`-square brush, which gives the same width in every direction. `a == b` draws
/// one brush dot, so isolated points stay visible.
fn draw_line(img: &mut Image, clip: Rect, a: (f64, f64), b: (f64, f64), color: [u8; 3]) {
    let Some((a, b)) = clip_segment(a, b, clip) else { return };
    if ![a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite()) {
        return; // only reachable through overflow in `b - a`; nothing sensible to draw
    }
    let (mut x, mut y) = (a.0.round() as i64, a.1.round() as i64);
    let (x1, y1) = (b.0.round() as i64, b.1.round() as i64);
    let (dx, sx) = ((x1 - x).abs(), if x < x1 { 1 } else { -1 });
    let (dy, sy) = (-(y1 - y).abs(), if y < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    loop {
        fill_clipped(img, clip, x, y, LINE_WIDTH, LINE_WIDTH, color);
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// `text` centred horizontally on `cx`, top at `y`.
fn text_centered(img: &mut Image, cx: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    img.draw_text(cx - i64::from(font::text_width(text, scale)) / 2, y, text, scale, color);
}

fn text_w(text: &str, scale: u32) -> i64 {
    i64::from(font::text_width(text, scale))
}

fn text_h(scale: u32) -> i64 {
    i64::from(font::text_height(scale))
}

// ---------------------------------------------------------------------------------------------
// Axes
// ---------------------------------------------------------------------------------------------

/// How data values map onto an axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scale {
    #[default]
    Linear,
    /// Decades equally spaced; values <= 0 cannot be placed and are skipped like NaN.
    Log10,
}

impl Scale {
    /// The value in axis space (itself, or its base-10 logarithm); NaN where it cannot be placed.
    fn forward(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log10 if v > 0.0 => v.log10(),
            Scale::Log10 => f64::NAN,
        }
    }
}

/// `10^e`, exact for the exponents ticks use.
fn pow10(e: i32) -> f64 {
    10f64.powi(e)
}

/// `k * m * 10^exp`, dividing for negative exponents: `3 * 2 / 10` is the double nearest 0.6, while
/// `3 * 2 * 0.1` is not, and tick labels print the value as it is.
fn tick_value(k: f64, m: f64, exp: i32) -> f64 {
    let v = if exp >= 0 { k * m * pow10(exp) } else { k * m / pow10(-exp) };
    if v == 0.0 {
        0.0 // no "-0" labels
    } else {
        v
    }
}

/// "Nice" tick values for `lo..=hi`: equally spaced by 1, 2 or 5 times a power of ten, the first at or
/// below `lo` and the last at or above `hi` (so the axis can span exactly first..last), at most
/// `max_ticks` of them, with the smallest step that allows it. `max_ticks` below 3 counts as 3, the
/// fewest that can cover every range (e.g. -0.1..0.1 needs -1, 0, 1 at best). `(0, 0.97, 6)` gives
/// 0, 0.2, 0.4, 0.6, 0.8, 1. A single value gives itself; a non-finite bound gives no ticks.
pub fn nice_ticks(lo: f64, hi: f64, max_ticks: usize) -> Vec<f64> {
    if !lo.is_finite() || !hi.is_finite() {
        return Vec::new();
    }
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if lo == hi {
        return vec![lo];
    }
    let max_ticks = max_ticks.max(3);
    let span = hi - lo;
    if !span.is_finite() {
        return vec![lo, hi]; // the range overflows f64; no step can cover it
    }
    // Start at the power of ten at or below the step that would give exactly max_ticks, then widen.
    let first_exp = (span / (max_ticks - 1) as f64).log10().floor() as i32;
    // Once the step reaches the span at most 3 ticks are needed, so this ends within two decades;
    // the bound only guards against surprises at the extremes of f64.
    for exp in first_exp..first_exp.saturating_add(64) {
        for m in [1.0, 2.0, 5.0] {
            let step = m * pow10(exp);
            if !(step > 0.0 && step.is_finite()) {
                return vec![lo, hi];
            }
            let k0 = (lo / step + EPS).floor();
            let k1 = (hi / step - EPS).ceil();
            let n = (k1 - k0) as usize + 1;
            if n <= max_ticks {
                return (0..n).map(|i| tick_value(k0 + i as f64, m, exp)).collect();
            }
        }
    }
    vec![lo, hi]
}

/// Label of a linear tick: `step` (the tick spacing) sets the number of decimals; `scientific`
/// (chosen per axis, so that labels along one axis look alike) gives "2e6" or "5e-5" instead, which
/// is short and exact for tick values.
fn linear_label(v: f64, step: f64, scientific: bool) -> String {
    if v == 0.0 {
        "0".to_string()
    } else if scientific {
        format!("{v:e}")
    } else {
        let decimals = (-step.log10() - EPS).ceil().max(0.0) as usize;
        format!("{v:.decimals$}")
    }
}

/// Label of a decade tick: plain digits ("0.01", "1000"), or "1e-5" style when `scientific`.
fn decade_label(v: f64, scientific: bool) -> String {
    let e = v.log10().round() as i32;
    if scientific {
        format!("1e{e}")
    } else {
        let decimals = (-e).max(0) as usize;
        format!("{v:.decimals$}")
    }
}

/// A range of values, `(min, max)`.
type Span = (f64, f64);

/// One fitted axis: its range in axis space (after [`Scale::forward`]) and its ticks in data units.
#[derive(Clone, Debug)]
struct Axis {
    scale: Scale,
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

impl Axis {
    /// Fits an axis to the data range `data` (finite, placeable values; `None` if there are none), or to
    /// `fixed` when that is given and usable. Linear axes round out to nice ticks; log axes to whole
    /// decades (every `k`-th decade labelled when there are too many).
    fn fit(scale: Scale, data: Option<Span>, fixed: Option<Span>, max_ticks: usize) -> Axis {
        let max_ticks = max_ticks.max(3);
        let fixed = fixed.map(|(a, b)| (a.min(b), a.max(b))).filter(|&(a, b)| a.is_finite() && b.is_finite() && a < b);
        match scale {
            Scale::Linear => {
                if let Some((lo, hi)) = fixed {
                    let slack = (hi - lo) * EPS;
                    let ticks =
                        nice_ticks(lo, hi, max_ticks).into_iter().filter(|t| (lo - slack..=hi + slack).contains(t)).collect();
                    return Axis { scale, lo, hi, ticks };
                }
                let (mut lo, mut hi) = data.unwrap_or((0.0, 1.0));
                if lo == hi {
                    // A constant series: give it some room instead of a zero-height axis.
                    let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                    lo -= pad;
                    hi += pad;
                }
                let ticks = nice_ticks(lo, hi, max_ticks);
                let (first, last) = (ticks[0], ticks[ticks.len() - 1]);
                if first < last {
                    Axis { scale, lo: first, hi: last, ticks }
                } else {
                    Axis { scale, lo, hi, ticks } // degenerate (denormal-sized) ranges
                }
            }
            Scale::Log10 => {
                if let Some((lo, hi)) = fixed.filter(|&(lo, _)| lo > 0.0) {
                    let (l, h) = (lo.log10(), hi.log10());
                    let step = ((h - l) / (max_ticks - 1) as f64).ceil().max(1.0);
                    let (k0, k1) = ((l / step - EPS).ceil() as i32, (h / step + EPS).floor() as i32);
                    let ticks = (k0..=k1).map(|k| pow10(k * step as i32)).collect();
                    return Axis { scale, lo: l, hi: h, ticks };
                }
                let (lo, hi) = data.unwrap_or((1.0, 10.0));
                let mut e_lo = (lo.log10() + EPS).floor();
                let mut e_hi = (hi.log10() - EPS).ceil();
                if e_hi <= e_lo {
                    e_hi = e_lo + 1.0; // all values within one decade, or a single value
                }
                let step = ((e_hi - e_lo) / (max_ticks - 1) as f64).ceil().max(1.0);
                e_lo = (e_lo / step).floor() * step;
                e_hi = (e_hi / step).ceil() * step;
                let n = ((e_hi - e_lo) / step).round() as i32;
                let ticks = (0..=n).map(|k| pow10((e_lo + f64::from(k) * step) as i32)).collect();
                Axis { scale, lo: e_lo, hi: e_hi, ticks }
            }
        }
    }

    /// Where `v` falls along the axis: 0 at its start, 1 at its end; NaN where it cannot be placed.
    fn fraction(&self, v: f64) -> f64 {
        (self.scale.forward(v) - self.lo) / (self.hi - self.lo)
    }

    /// The label of tick `v`. Plain digits while they stay short (magnitudes 1e-3..1e5 or so), else
    /// scientific notation for every tick of the axis.
    fn label(&self, v: f64) -> String {
        let largest = self.ticks.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
        match self.scale {
            Scale::Linear => {
                let step = if self.ticks.len() >= 2 { self.ticks[1] - self.ticks[0] } else { v.abs().max(1.0) };
                linear_label(v, step, largest >= 1e6 || step < 1e-4)
            }
            Scale::Log10 => {
                let smallest = self.ticks.iter().fold(f64::INFINITY, |m, &t| m.min(t));
                decade_label(v, largest > 1e5 || smallest < 1e-3)
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Line plots
// ---------------------------------------------------------------------------------------------

/// One line of a [`LinePlot`]. Points are joined in the order given; a non-finite point (or one that
/// a log axis cannot place) ends the line there and the next valid point starts a new piece.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Shown in the legend; an empty label leaves the series out of it.
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: [u8; 3],
    /// Draw a square at each point as well as the line (useful for sparse measurements).
    pub markers: bool,
}

impl Series {
    /// A series without markers.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, color: [u8; 3]) -> Self {
        Self { label: label.into(), points, color, markers: false }
    }
}

/// A line plot: fill in the fields (or start from [`LinePlot::new`]), then [`LinePlot::render`] or
/// [`LinePlot::save_png`].
#[derive(Clone, Debug, PartialEq)]
pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_scale: Scale,
    pub y_scale: Scale,
    pub series: Vec<Series>,
    /// Fixed y range (e.g. 0..1 for success rates, so runs compare at a glance); `None` fits the data.
    /// Parts of lines outside it are clipped.
    pub y_range: Option<(f64, f64)>,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

/// Where a [`LinePlot`]'s plot area lies in the image and how data maps onto it: the same mapping
/// [`LinePlot::render`] uses, so callers (and tests) can locate data in the raster.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Plot area, inclusive pixel bounds (its border is drawn on them). The x axis range maps onto
    /// `left + 5 ..= right - 5` and the y axis range onto `bottom - 5` (its start) up to `top + 5`:
    /// a small gap, so that data on the ends of a range is not hidden under the border.
    pub left: i64,
    pub top: i64,
    pub right: i64,
    pub bottom: i64,
    x: Axis,
    y: Axis,
}

impl Frame {
    /// Pixel position (x right, y down; fractional) of the data point `(x, y)`. A coordinate that the
    /// axis cannot place (NaN, or <= 0 on a log axis) comes back NaN.
    pub fn to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let (x0, x1) = ((self.left + INSET) as f64, (self.right - INSET) as f64);
        let (y0, y1) = ((self.bottom - INSET) as f64, (self.top + INSET) as f64);
        let px = x0 + self.x.fraction(x) * (x1 - x0);
        let py = y0 + self.y.fraction(y) * (y1 - y0);
        (px, py)
    }

    /// Tick values along x, in data units.
    pub fn x_ticks(&self) -> &[f64] {
        &self.x.ticks
    }

    /// Tick values along y, in data units.
    pub fn y_ticks(&self) -> &[f64] {
        &self.y.ticks
    }

    fn plot_rect(&self) -> Rect {
        Rect { x0: self.left, y0: self.top, x1: self.right, y1: self.bottom }
    }
}

impl LinePlot {
    /// An empty 800x500 plot with linear axes.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_scale: Scale::Linear,
            y_scale: Scale::Linear,
            series: Vec::new(),
            y_range: None,
            width: 800,
            height: 500,
        }
    }

    /// Whether the point can be drawn: finite, and positive on log axes.
    fn placeable(&self, (x, y): (f64, f64)) -> bool {
        self.x_scale.forward(x).is_finite() && self.y_scale.forward(y).is_finite()
    }

    /// Data ranges (min, max) over all drawable points, per axis; `None` when there are none.
    fn data_ranges(&self) -> (Option<Span>, Option<Span>) {
        let widen = |r: Option<Span>, v: f64| Some(r.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
        let (mut xr, mut yr) = (None, None);
        for &p in self.series.iter().flat_map(|s| &s.points) {
            if self.placeable(p) {
                xr = widen(xr, p.0);
                yr = widen(yr, p.1);
            }
        }
        (xr, yr)
    }

    /// Lays the plot out: margins from the text that goes around the plot area, then axes fitted to
    /// the data. The y axis is fitted first because the width of its tick labels sets the left margin.
    pub fn frame(&self) -> Frame {
        let (width, height) = (i64::from(self.width), i64::from(self.height));
        let th = text_h(TEXT_SCALE);
        let title_h = if self.title.is_empty() { 0 } else { text_h(TITLE_SCALE) + PAD };
        let top = PAD + title_h + th + PAD; // title, then the y label line
        let bottom = (height - 1 - (TICK_LEN + TICK_GAP + th + PAD + th + PAD)).max(top + 2 * INSET + 1); // x ticks, x label
        let (x_data, y_data) = self.data_ranges();
        // Roughly one tick per 60 px of height and per 100 px of width keeps labels apart.
        let y = Axis::fit(self.y_scale, y_data, self.y_range, ((bottom - top) / 60).clamp(3, 10) as usize);
        let y_label_w = y.ticks.iter().map(|&t| text_w(&y.label(t), TEXT_SCALE)).max().unwrap_or(0);
        // At least 32 px, so that half of the first x tick label fits left of the axis.
        let left = (PAD + y_label_w + TICK_GAP + TICK_LEN).max(32);
        let right = (width - 1 - 24).max(left + 2 * INSET + 1);
        let x = Axis::fit(self.x_scale, x_data, None, ((right - left) / 100).clamp(3, 10) as usize);
        Frame { left, top, right, bottom, x, y }
    }

    /// Shorthand for `self.frame().to_pixel(x, y)`.
    pub fn to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        self.frame().to_pixel(x, y)
    }

    /// Draws the plot: grid and ticks, series (clipped to the plot area), frame, legend, texts.
    pub fn render(&self) -> Image {
        let frame = self.frame();
        let plot = frame.plot_rect();
        let th = text_h(TEXT_SCALE);
        let mut img = Image::new(self.width, self.height, WHITE);

        // Grid lines, tick marks and tick labels.
        for &t in frame.x_ticks() {
            let px = frame.to_pixel(t, f64::NAN).0.round() as i64;
            img.fill_rect(px, plot.y0, 1, plot.y1 - plot.y0 + 1, GRID);
            img.fill_rect(px, plot.y1 + 1, 1, TICK_LEN, BLACK);
            text_centered(&mut img, px, plot.y1 + TICK_LEN + TICK_GAP, &frame.x.label(t), TEXT_SCALE, BLACK);
        }
        for &t in frame.y_ticks() {
            let py = frame.to_pixel(f64::NAN, t).1.round() as i64;
            img.fill_rect(plot.x0, py, plot.x1 - plot.x0 + 1, 1, GRID);
            img.fill_rect(plot.x0 - TICK_LEN, py, TICK_LEN, 1, BLACK);
            let label = frame.y.label(t);
            let lx = plot.x0 - TICK_LEN - TICK_GAP - text_w(&label, TEXT_SCALE);
            img.draw_text(lx, py - th / 2, &label, TEXT_SCALE, BLACK);
        }

        // Series, in order (later ones on top).
        let mut any_point = false;
        for s in &self.series {
            let mut prev: Option<(f64, f64)> = None;
            for &p in &s.points {
                let q = frame.to_pixel(p.0, p.1);
                if !(q.0.is_finite() && q.1.is_finite()) {
                    prev = None; // a gap in the line
                    continue;
                }
                draw_line(&mut img, plot, prev.unwrap_or(q), q, s.color);
                prev = Some(q);
                any_point = true;
            }
            if s.markers {
                let pixels = s.points.iter().map(|&(x, y)| frame.to_pixel(x, y));
                for (px, py) in pixels.filter(|q| q.0.is_finite() && q.1.is_finite()) {
                    let (px, py) = (px.round() as i64, py.round() as i64);
                    fill_clipped(&mut img, plot, px - MARKER_SIZE / 2, py - MARKER_SIZE / 2, MARKER_SIZE, MARKER_SIZE, s.color);
                }
            }
        }

        // Frame on top of the series, so lines along the border do not eat into it.
        outline(&mut img, plot.x0, plot.y0, plot.x1 - plot.x0 + 1, plot.y1 - plot.y0 + 1, BLACK);

        if !any_point {
            let cy = (plot.y0 + plot.y1) / 2 - text_h(TITLE_SCALE) / 2;
            text_centered(&mut img, (plot.x0 + plot.x1) / 2, cy, "no data", TITLE_SCALE, NO_DATA);
        }

        self.draw_legend(&mut img, plot);

        // Texts around the plot area.
        if !self.title.is_empty() {
            text_centered(&mut img, i64::from(self.width) / 2, PAD, &self.title, TITLE_SCALE, BLACK);
        }
        img.draw_text(PAD, plot.y0 - PAD - th, &self.y_label, TEXT_SCALE, BLACK);
        let x_label_y = plot.y1 + TICK_LEN + TICK_GAP + th + PAD;
        text_centered(&mut img, (plot.x0 + plot.x1) / 2, x_label_y, &self.x_label, TEXT_SCALE, BLACK);
        img
    }

    /// Legend box in the top-right corner of the plot area: a colour swatch and the label of every
    /// series that has a label.
    fn draw_legend(&self, img: &mut Image, plot: Rect) {
        let entries: Vec<&Series> = self.series.iter().filter(|s| !s.label.is_empty()).collect();
        if entries.is_empty() {
            return;
        }
        const SWATCH: i64 = 20;
        let th = text_h(TEXT_SCALE);
        let row_h = th + 5;
        let label_w = entries.iter().map(|s| text_w(&s.label, TEXT_SCALE)).max().unwrap_or(0);
        let (w, h) = (PAD + SWATCH + 6 + label_w + PAD, 4 + entries.len() as i64 * row_h + 2);
        let (bx, by) = (plot.x1 - PAD - w, plot.y0 + PAD);
        img.fill_rect(bx, by, w, h, WHITE);
        outline(img, bx, by, w, h, LEGEND_BORDER);
        for (i, s) in entries.iter().enumerate() {
            let row_y = by + 4 + i as i64 * row_h;
            let cy = row_y + 2 + th / 2; // middle of the text
            img.fill_rect(bx + PAD, cy - LINE_WIDTH / 2, SWATCH, LINE_WIDTH, s.color);
            if s.markers {
                let half = MARKER_SIZE / 2;
                img.fill_rect(bx + PAD + SWATCH / 2 - half, cy - half, MARKER_SIZE, MARKER_SIZE, s.color);
            }
            img.draw_text(bx + PAD + SWATCH + 6, row_y + 2, &s.label, TEXT_SCALE, BLACK);
        }
    }

    /// Renders and writes the plot atomically (see [`Image::save_png`]).
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        self.render().save_png(path)
    }
}
