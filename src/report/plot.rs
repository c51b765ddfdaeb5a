//! SVG line charts for identification and closed-loop results.
//!
//! Defaults aim at what a control engineer reads quickly: a title, a legend above the plot (it
//! never hides data), a light grid, axis labels (put units in them, e.g. `"time [s]"`), the
//! Okabe–Ito colour-blind-safe [`PALETTE`], shaded horizontal [`Band`]s for tolerances, x axis
//! tight to the data and y axis from the data and bands plus a 5 % margin.
//!
//! Data handling:
//! * a non-finite x or y (NaN, ±∞) leaves a gap in the line;
//! * a constant series gets a non-zero y range around its value;
//! * with an explicit [`Chart::y_range`], lines are cut where they leave the range (no flattened
//!   fake lines along the border);
//! * long series are reduced to at most four points per pixel column (first, minimum, maximum,
//!   last, in time order), so 10⁵ samples become a few thousand SVG points and every peak stays.
//!
//! Text is laid out with the bundled DejaVu Sans; the SVG asks for `sans-serif`.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};

use super::ReportError;
use super::table::fmt_sig;

/// The Okabe–Ito palette, ordered for lines on white (yellow last: it is faint on white).
pub const PALETTE: [(u8, u8, u8); 8] = [
    (0x00, 0x72, 0xB2), // blue
    (0xD5, 0x5E, 0x00), // vermillion
    (0x00, 0x9E, 0x73), // bluish green
    (0xCC, 0x79, 0xA7), // reddish purple
    (0xE6, 0x9F, 0x00), // orange
    (0x56, 0xB4, 0xE9), // sky blue
    (0x00, 0x00, 0x00), // black
    (0xF0, 0xE4, 0x42), // yellow
];

/// Smallest accepted picture width in pixels.
pub const MIN_WIDTH: u32 = 240;
/// Smallest accepted picture height in pixels (per chart when stacked).
pub const MIN_HEIGHT: u32 = 160;

const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
const TITLE_PX: u32 = 17;
const TEXT_PX: u32 = 13;
const AXIS_DESC_PX: u32 = 14;
const LEGEND_ROW_PX: u32 = 18;
const LEGEND_SAMPLE_PX: i32 = 26;
const RIGHT_MARGIN_PX: u32 = 24;
const BAND_FILL: RGBColor = RGBColor(0x80, 0x80, 0x80);
const GRID_LIGHT: RGBColor = RGBColor(0xEE, 0xEE, 0xEE);
const GRID_BOLD: RGBColor = RGBColor(0xD6, 0xD6, 0xD6);
const TEXT_COLOUR: RGBColor = RGBColor(0x22, 0x22, 0x22);

/// How one series is drawn.
///
/// ```
/// use mmnarx::report::plot::{render_svg, Chart, Series, Style};
///
/// // The reference as a dashed line, the control signal as a staircase.
/// let dashed = Style { colour: Some(6), dashed: true, ..Style::default() };
/// let step = Style { step: true, ..Style::default() };
/// let chart = |style| Chart::new("t", "x", "y")
///     .with_series(Series::new("r", vec![0.0, 1.0, 2.0], vec![1.0, 2.0, 1.5]).with_style(style));
/// let svg = |style| render_svg(&chart(style), 640, 320);
/// assert_ne!(svg(dashed)?, svg(Style::default())?);
/// assert_ne!(svg(step)?, svg(Style::default())?);
/// # Ok::<(), mmnarx::report::ReportError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Style {
    /// Index into [`PALETTE`] (taken modulo its length); `None` uses the series' position.
    pub colour: Option<usize>,
    /// Dashed instead of solid line.
    pub dashed: bool,
    /// Zero-order hold: each value is held until the next x (for sampled control signals).
    pub step: bool,
    /// A dot on every drawn point (meant for short series such as measured operating points).
    pub markers: bool,
}

/// One named line of a chart.
///
/// ```
/// use mmnarx::report::plot::{Series, Style};
///
/// let s = Series::new("u", vec![0.0, 1.0], vec![0.2, 0.4])
///     .with_style(Style { step: true, ..Style::default() });
/// assert_eq!(s.name, "u");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Abscissae (same length as `y`); non-finite values leave gaps.
    pub x: Vec<f64>,
    /// Ordinates; non-finite values leave gaps.
    pub y: Vec<f64>,
    /// Line style.
    pub style: Style,
}

impl Series {
    /// A series with the default style.
    ///
    /// ```
    /// use mmnarx::report::plot::Series;
    ///
    /// let s = Series::new("y", vec![0.0, 1.0], vec![1.0, f64::NAN]);
    /// assert_eq!(s.x.len(), 2);
    /// ```
    pub fn new(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            name: name.into(),
            x,
            y,
            style: Style::default(),
        }
    }

    /// The same series with another style.
    ///
    /// ```
    /// use mmnarx::report::plot::{Series, Style};
    ///
    /// let s = Series::new("r", vec![0.0], vec![1.0]).with_style(Style { dashed: true, ..Style::default() });
    /// assert!(s.style.dashed);
    /// ```
    pub fn with_style(mut self, style: Style) -> Self {
        self.style = style;
        self
    }
}

/// A horizontal shaded band, e.g. the ±10 % tolerance around a set-point.
///
/// ```
/// use mmnarx::report::plot::Band;
///
/// let tol = Band::new("λ ±10 %", 0.9, 1.1);
/// assert_eq!((tol.y_lo, tol.y_hi), (0.9, 1.1));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Legend entry.
    pub label: String,
    /// Lower edge (finite, at most `y_hi`).
    pub y_lo: f64,
    /// Upper edge (finite).
    pub y_hi: f64,
}

impl Band {
    /// A band from `y_lo` to `y_hi`.
    ///
    /// ```
    /// use mmnarx::report::plot::Band;
    ///
    /// assert_eq!(Band::new("ok", 0.0, 1.0).label, "ok");
    /// ```
    pub fn new(label: impl Into<String>, y_lo: f64, y_hi: f64) -> Self {
        Self {
            label: label.into(),
            y_lo,
            y_hi,
        }
    }
}

/// A line chart: title, axis labels, series, bands and an optional fixed y range.
///
/// ```
/// use mmnarx::report::plot::{Band, Chart, Series};
///
/// let chart = Chart::new("Air-to-fuel ratio", "time [s]", "λ [-]")
///     .with_series(Series::new("λ", vec![0.0, 1.0, 2.0], vec![1.0, 1.08, 0.97]))
///     .with_band(Band::new("λ ±10 %", 0.9, 1.1))
///     .with_y_range(0.8, 1.2);
/// assert_eq!(chart.y_range, Some((0.8, 1.2)));
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chart {
    /// Title drawn above the legend.
    pub title: String,
    /// x axis label, with units.
    pub x_label: String,
    /// y axis label, with units.
    pub y_label: String,
    /// Lines, drawn in order (later on top).
    pub series: Vec<Series>,
    /// Shaded bands, drawn under the lines.
    pub bands: Vec<Band>,
    /// Fixed y range `(lo, hi)`; `None` derives it from the data and bands.
    pub y_range: Option<(f64, f64)>,
}

impl Chart {
    /// An empty chart with a title and axis labels.
    ///
    /// ```
    /// use mmnarx::report::plot::Chart;
    ///
    /// assert!(Chart::new("t", "x", "y").series.is_empty());
    /// ```
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }

    /// Adds a series.
    ///
    /// ```
    /// use mmnarx::report::plot::{Chart, Series};
    ///
    /// let c = Chart::new("t", "x", "y").with_series(Series::new("a", vec![0.0], vec![0.0]));
    /// assert_eq!(c.series.len(), 1);
    /// ```
    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// Adds a band.
    ///
    /// ```
    /// use mmnarx::report::plot::{Band, Chart};
    ///
    /// let c = Chart::new("t", "x", "y").with_band(Band::new("b", 0.0, 1.0));
    /// assert_eq!(c.bands.len(), 1);
    /// ```
    pub fn with_band(mut self, band: Band) -> Self {
        self.bands.push(band);
        self
    }

    /// Fixes the y range.
    ///
    /// ```
    /// use mmnarx::report::plot::Chart;
    ///
    /// assert_eq!(Chart::new("t", "x", "y").with_y_range(0.0, 2.0).y_range, Some((0.0, 2.0)));
    /// ```
    pub fn with_y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
}

/// Renders one chart as an SVG document of `width` × `height` pixels.
///
/// # Errors
/// [`ReportError::NoSeries`], [`ReportError::EmptySeries`] (a series without any finite point),
/// [`ReportError::LengthMismatch`], [`ReportError::InvalidRange`], [`ReportError::InvalidBand`],
/// [`ReportError::InvalidSize`] (below [`MIN_WIDTH`] × [`MIN_HEIGHT`]), or a drawing failure.
///
/// ```
/// use mmnarx::report::plot::{render_svg, Chart, Series};
///
/// let t: Vec<f64> = (0..50).map(f64::from).collect();
/// let y = t.iter().map(|t| (t / 5.0).sin()).collect();
/// let chart = Chart::new("Output", "time [s]", "y [V]").with_series(Series::new("y", t, y));
/// let svg = render_svg(&chart, 640, 320)?;
/// assert!(svg.starts_with("<svg") && svg.contains("Output"));
/// # Ok::<(), mmnarx::report::ReportError>(())
/// ```
pub fn render_svg(chart: &Chart, width: u32, height: u32) -> Result<String, ReportError> {
    render_svg_stack(std::slice::from_ref(chart), width, height)
}

/// Renders charts stacked vertically in one SVG (`width` × `height_each · n` pixels) on a shared
/// x range; only the bottom chart shows x tick labels and its `x_label`. Plot areas are aligned,
/// so a time instant lines up across, e.g., λ, u and the model weights.
///
/// # Errors
/// [`ReportError::NoCharts`] for an empty slice, otherwise as [`render_svg`] for each chart.
///
/// ```
/// use mmnarx::report::plot::{render_stacked_svg, Chart, Series, Style};
///
/// let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
/// let lambda = Chart::new("λ", "", "λ [-]")
///     .with_series(Series::new("λ", t.clone(), t.iter().map(|t| 1.0 + 0.05 * t.sin()).collect()));
/// let u = Chart::new("Fuel command", "time [s]", "u [ms]").with_series(
///     Series::new("u", t.clone(), t.iter().map(|t| 2.0 + t.cos()).collect())
///         .with_style(Style { step: true, ..Style::default() }),
/// );
/// let svg = render_stacked_svg(&[lambda, u], 720, 240)?;
/// assert!(svg.contains("height=\"480\""));
/// # Ok::<(), mmnarx::report::ReportError>(())
/// ```
pub fn render_stacked_svg(
    charts: &[Chart],
    width: u32,
    height_each: u32,
) -> Result<String, ReportError> {
    if charts.is_empty() {
        return Err(ReportError::NoCharts);
    }
    render_svg_stack(charts, width, height_each)
}

/// Points of one unbroken line, in data coordinates.
type Polyline = Vec<(f64, f64)>;

/// A chart checked and turned into drawable polylines.
struct Prepared<'a> {
    chart: &'a Chart,
    /// Per series: its colour and its polylines (already cut at gaps and the y range).
    lines: Vec<(RGBColor, Vec<Polyline>)>,
    y_range: (f64, f64),
}

fn render_svg_stack(charts: &[Chart], width: u32, height_each: u32) -> Result<String, ReportError> {
    let n = u32::try_from(charts.len()).unwrap_or(u32::MAX);
    let total_height = height_each.checked_mul(n);
    let total_height = match total_height {
        Some(h) if width >= MIN_WIDTH && height_each >= MIN_HEIGHT => h,
        _ => {
            return Err(ReportError::InvalidSize {
                width,
                height: height_each,
                min_width: MIN_WIDTH,
                min_height: MIN_HEIGHT,
            });
        }
    };
    ensure_font()?;

    // Validate every chart and find the shared x range before drawing anything.
    let mut x_lo = f64::INFINITY;
    let mut x_hi = f64::NEG_INFINITY;
    for chart in charts {
        let (lo, hi) = x_extent(chart)?;
        x_lo = x_lo.min(lo);
        x_hi = x_hi.max(hi);
    }
    let x_range = widen_if_flat(x_lo, x_hi);
    drawable(&charts[0], x_range)?;
    let columns = usize::try_from(width).unwrap_or(usize::MAX);
    let prepared = charts
        .iter()
        .map(|c| prepare(c, x_range, columns))
        .collect::<Result<Vec<_>, _>>()?;

    // One y label width for all panels, so that the plot areas line up.
    let y_label_width = prepared
        .iter()
        .map(|p| y_label_area_width(p.y_range))
        .max()
        .unwrap_or(60);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, total_height)).into_drawing_area();
        let fail = |chart: &Chart, e: &dyn std::fmt::Display| ReportError::Plot {
            chart: chart.title.clone(),
            message: e.to_string(),
        };
        root.fill(&WHITE).map_err(|e| fail(&charts[0], &e))?;
        let panels = root.split_evenly((charts.len(), 1));
        let last = prepared.len().saturating_sub(1);
        for (i, (panel, p)) in panels.iter().zip(&prepared).enumerate() {
            draw_panel(panel, p, x_range, y_label_width, i == last)
                .map_err(|e| fail(p.chart, &e))?;
        }
        root.present().map_err(|e| fail(&charts[0], &e))?;
    }
    Ok(svg)
}

fn ensure_font() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok { Ok(()) } else { Err(ReportError::Font) }
}

/// Checks the series of a chart and returns the extent of their finite x values.
fn x_extent(chart: &Chart) -> Result<(f64, f64), ReportError> {
    if chart.series.is_empty() {
        return Err(ReportError::NoSeries {
            chart: chart.title.clone(),
        });
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in &chart.series {
        if s.x.len() != s.y.len() {
            return Err(ReportError::LengthMismatch {
                chart: chart.title.clone(),
                series: s.name.clone(),
                x_len: s.x.len(),
                y_len: s.y.len(),
            });
        }
        let mut any = false;
        for (x, _) in finite_points(s) {
            any = true;
            lo = lo.min(x);
            hi = hi.max(x);
        }
        if !any {
            return Err(ReportError::EmptySeries {
                chart: chart.title.clone(),
                series: s.name.clone(),
            });
        }
    }
    Ok((lo, hi))
}

fn finite_points(s: &Series) -> impl Iterator<Item = (f64, f64)> + '_ {
    s.x.iter()
        .zip(&s.y)
        .map(|(x, y)| (*x, *y))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// Validates bands and the y range, and builds the polylines of every series.
fn prepare(
    chart: &Chart,
    x_range: (f64, f64),
    columns: usize,
) -> Result<Prepared<'_>, ReportError> {
    for b in &chart.bands {
        if !(b.y_lo.is_finite() && b.y_hi.is_finite() && b.y_lo <= b.y_hi) {
            return Err(ReportError::InvalidBand {
                chart: chart.title.clone(),
                band: b.label.clone(),
                lo: b.y_lo,
                hi: b.y_hi,
            });
        }
    }
    let y_range = match chart.y_range {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => (lo, hi),
        Some((lo, hi)) => {
            return Err(ReportError::InvalidRange {
                chart: chart.title.clone(),
                lo,
                hi,
            });
        }
        None => auto_y_range(chart),
    };
    drawable(chart, y_range)?;
    let lines = chart
        .series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (r, g, b) = PALETTE[s.style.colour.unwrap_or(i) % PALETTE.len()];
            let polylines = segments(&s.x, &s.y, s.style.step)
                .iter()
                .flat_map(|seg| clip_y(seg, y_range.0, y_range.1))
                .map(|seg| decimate(&seg, x_range, columns))
                .collect();
            (RGBColor(r, g, b), polylines)
        })
        .collect();
    Ok(Prepared {
        chart,
        lines,
        y_range,
    })
}

/// y range from all finite values and the bands, with a 5 % margin.
fn auto_y_range(chart: &Chart) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, y) in chart.series.iter().flat_map(finite_points) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    for b in &chart.bands {
        lo = lo.min(b.y_lo);
        hi = hi.max(b.y_hi);
    }
    let (lo, hi) = widen_if_flat(lo, hi);
    let margin = 0.05 * (hi - lo);
    if margin.is_finite() {
        (lo - margin, hi + margin)
    } else {
        (lo, hi)
    }
}

/// Axis ranges plotters can tick: magnitudes up to 10¹⁰⁰, spans from 10⁻¹⁰⁰ (it loops
/// forever on spans near the limits of f64).
fn drawable(chart: &Chart, (lo, hi): (f64, f64)) -> Result<(), ReportError> {
    let span = hi - lo;
    if lo.abs().max(hi.abs()) <= 1e100 && span >= 1e-100 {
        Ok(())
    } else {
        Err(ReportError::Unplottable {
            chart: chart.title.clone(),
            lo,
            hi,
        })
    }
}

/// Gives a degenerate range (a constant, or a span lost in rounding) a non-zero width.
fn widen_if_flat(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > scale * 1e-12 {
        (lo, hi)
    } else {
        let mid = 0.5 * lo + 0.5 * hi;
        let half = if mid == 0.0 { 1.0 } else { 0.05 * mid.abs() };
        (mid - half, mid + half)
    }
}

/// Splits a series at non-finite points; `step` turns each piece into a zero-order hold.
fn segments(x: &[f64], y: &[f64], step: bool) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for (&px, &py) in x.iter().zip(y) {
        if !(px.is_finite() && py.is_finite()) {
            if !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            continue;
        }
        if step {
            if let Some(&(_, prev_y)) = current.last() {
                current.push((px, prev_y));
            }
        }
        current.push((px, py));
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// Cuts a polyline where it leaves `lo ≤ y ≤ hi`, inserting the crossing points.
fn clip_y(seg: &[(f64, f64)], lo: f64, hi: f64) -> Vec<Vec<(f64, f64)>> {
    let inside = |y: f64| (lo..=hi).contains(&y);
    let mut out = Vec::new();
    if let [only] = seg {
        if inside(only.1) {
            out.push(vec![*only]);
        }
        return out;
    }
    let mut current: Vec<(f64, f64)> = Vec::new();
    for pair in seg.windows(2) {
        let [(ax, ay), (bx, by)] = [pair[0], pair[1]];
        let dy = by - ay;
        let (t0, t1) = if dy == 0.0 {
            if inside(ay) { (0.0, 1.0) } else { (1.0, 0.0) }
        } else {
            let (ta, tb) = ((lo - ay) / dy, (hi - ay) / dy);
            (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
        };
        if t0 > t1 {
            if !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            continue;
        }
        let at = |t: f64| {
            if t <= 0.0 {
                (ax, ay)
            } else if t >= 1.0 {
                (bx, by)
            } else {
                (ax + t * (bx - ax), (ay + t * dy).clamp(lo, hi))
            }
        };
        if current.is_empty() {
            current.push(at(t0));
        }
        current.push(at(t1));
        if t1 < 1.0 {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// Keeps at most four points per pixel column of a polyline (first, minimum, maximum and last
/// of each run of consecutive points in one column, in their original order), which draws the
/// same picture as the full polyline at this resolution. Short polylines are returned as is.
fn decimate(seg: &[(f64, f64)], (x_lo, x_hi): (f64, f64), columns: usize) -> Vec<(f64, f64)> {
    if columns == 0 || seg.len() <= 4 * columns {
        return seg.to_vec();
    }
    let span = x_hi - x_lo;
    let last_column = (columns - 1) as f64;
    let column = |x: f64| -> f64 {
        if span > 0.0 && span.is_finite() {
            ((x - x_lo) / span * columns as f64)
                .floor()
                .clamp(0.0, last_column)
        } else {
            0.0
        }
    };
    let mut out = Vec::with_capacity(4 * columns);
    let mut start = 0;
    while start < seg.len() {
        let col = column(seg[start].0);
        let mut end = start + 1;
        while end < seg.len() && column(seg[end].0) == col {
            end += 1;
        }
        let run = &seg[start..end];
        let (mut i_min, mut i_max) = (0, 0);
        for (i, p) in run.iter().enumerate() {
            if p.1 < run[i_min].1 {
                i_min = i;
            }
            if p.1 > run[i_max].1 {
                i_max = i;
            }
        }
        let mut keep = [0, i_min, i_max, run.len() - 1];
        keep.sort_unstable();
        let mut previous = None;
        for i in keep {
            if previous != Some(i) {
                out.push(run[i]);
                previous = Some(i);
            }
        }
        start = end;
    }
    out
}

/// A tick label: six significant digits without trailing zeros; rounding noise near zero
/// (relative to the axis span) shows as `0`.
fn fmt_tick(v: f64, span: f64) -> String {
    if v.abs() <= span.abs() * 1e-9 {
        return "0".to_string();
    }
    let s = fmt_sig(v, 6);
    let (mantissa, exponent) = match s.split_once('e') {
        Some((m, e)) => (m.to_string(), format!("e{e}")),
        None => (s, String::new()),
    };
    let mantissa = if mantissa.contains('.') {
        mantissa
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        mantissa
    };
    format!("{mantissa}{exponent}")
}

fn text_width(text: &str, px: u32) -> u32 {
    let fallback = u32::try_from(text.chars().count())
        .unwrap_or(u32::MAX)
        .saturating_mul(px * 6 / 10);
    (FAMILY, px)
        .into_font()
        .box_size(text)
        .map_or(fallback, |(w, _)| w)
}

/// Room left of the plot for tick labels and the rotated y label.
fn y_label_area_width((lo, hi): (f64, f64)) -> u32 {
    let span = hi - lo;
    let widest = [
        lo,
        hi,
        0.5 * lo + 0.5 * hi,
        lo + 0.1 * span,
        hi - 0.1 * span,
    ]
    .iter()
    .map(|v| text_width(&fmt_tick(*v, span), TEXT_PX))
    .max()
    .unwrap_or(0);
    (widest + 12 + AXIS_DESC_PX + 8).clamp(44, 140)
}

/// One legend entry: what to draw as the sample, and the text.
enum Sample {
    Line { colour: RGBColor, style: Style },
    Band,
}

fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    p: &Prepared<'_>,
    x_range: (f64, f64),
    y_label_width: u32,
    show_x_axis: bool,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let (width, height) = area.dim_in_pixel();
    let chart = p.chart;
    let left = i32::try_from(y_label_width).unwrap_or(0);

    // Title.
    let title_h = TITLE_PX + 12;
    area.draw(&Text::new(
        chart.title.clone(),
        (left, 6),
        (FAMILY, TITLE_PX).into_font().color(&TEXT_COLOUR),
    ))?;

    // Legend, wrapped into rows over the plot width.
    let mut entries: Vec<(Sample, &str)> = chart
        .series
        .iter()
        .zip(&p.lines)
        .map(|(s, (colour, _))| {
            let sample = Sample::Line {
                colour: *colour,
                style: s.style,
            };
            (sample, s.name.as_str())
        })
        .collect();
    entries.extend(chart.bands.iter().map(|b| (Sample::Band, b.label.as_str())));
    let right_edge = i32::try_from(width.saturating_sub(RIGHT_MARGIN_PX)).unwrap_or(i32::MAX);
    let mut placed = Vec::with_capacity(entries.len());
    let (mut x, mut row) = (left, 0_i32);
    for (sample, label) in &entries {
        let w = LEGEND_SAMPLE_PX + 6 + i32::try_from(text_width(label, TEXT_PX)).unwrap_or(0) + 18;
        if x > left && x + w > right_edge {
            x = left;
            row += 1;
        }
        placed.push((x, row, sample, *label));
        x += w;
    }
    let legend_rows = if entries.is_empty() { 0 } else { row + 1 };
    let legend_h = u32::try_from(legend_rows).unwrap_or(0) * LEGEND_ROW_PX;
    let top_h = (title_h + legend_h + 4).min(height / 2);
    let row_h = i32::try_from(LEGEND_ROW_PX).unwrap_or(18);
    let title_hi = i32::try_from(title_h).unwrap_or(0);
    for (x, row, sample, label) in placed {
        let y = title_hi + row * row_h + row_h / 2;
        match sample {
            Sample::Line { colour, style } => {
                let stroke = colour.stroke_width(2);
                let ends = vec![(x, y), (x + LEGEND_SAMPLE_PX, y)];
                if style.dashed {
                    area.draw(&DashedPathElement::new(ends, 6, 4, stroke))?;
                } else {
                    area.draw(&PathElement::new(ends, stroke))?;
                }
                if style.markers {
                    area.draw(&Circle::new(
                        (x + LEGEND_SAMPLE_PX / 2, y),
                        3,
                        colour.filled(),
                    ))?;
                }
            }
            Sample::Band => {
                area.draw(&Rectangle::new(
                    [(x, y - 6), (x + LEGEND_SAMPLE_PX, y + 6)],
                    BAND_FILL.mix(0.25).filled(),
                ))?;
            }
        }
        area.draw(&Text::new(
            label.to_string(),
            (x + LEGEND_SAMPLE_PX + 6, y),
            (FAMILY, TEXT_PX)
                .into_font()
                .color(&TEXT_COLOUR)
                .pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
    }

    // Plot.
    let (_, plot_area) = area.split_vertically(top_h);
    let (x_lo, x_hi) = x_range;
    let (y_lo, y_hi) = p.y_range;
    let mut ctx = ChartBuilder::on(&plot_area)
        .margin_right(RIGHT_MARGIN_PX)
        .margin_top(4)
        .margin_bottom(if show_x_axis { 4 } else { 10 })
        .x_label_area_size(if show_x_axis { 44 } else { 0 })
        .y_label_area_size(y_label_width)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    let (plot_w, plot_h) = ctx.plotting_area().dim_in_pixel();
    let x_span = x_hi - x_lo;
    let y_span = y_hi - y_lo;
    let x_fmt = |v: &f64| fmt_tick(*v, x_span);
    let y_fmt = |v: &f64| fmt_tick(*v, y_span);
    let x_labels = usize::try_from(plot_w / 90).unwrap_or(2).clamp(2, 12);
    let y_labels = usize::try_from(plot_h / 36).unwrap_or(2).clamp(2, 10);
    let mut mesh = ctx.configure_mesh();
    mesh.light_line_style(GRID_LIGHT)
        .bold_line_style(GRID_BOLD)
        .max_light_lines(4)
        .axis_style(RGBColor(0x88, 0x88, 0x88))
        .x_labels(x_labels)
        .y_labels(y_labels)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FAMILY, TEXT_PX).into_font().color(&TEXT_COLOUR))
        .axis_desc_style((FAMILY, AXIS_DESC_PX).into_font().color(&TEXT_COLOUR))
        .y_desc(chart.y_label.as_str());
    if show_x_axis {
        mesh.x_desc(chart.x_label.as_str());
    }
    mesh.draw()?;

    for b in &chart.bands {
        let (lo, hi) = (b.y_lo.max(y_lo), b.y_hi.min(y_hi));
        if lo <= hi {
            ctx.draw_series(std::iter::once(Rectangle::new(
                [(x_lo, lo), (x_hi, hi)],
                BAND_FILL.mix(0.18).filled(),
            )))?;
        }
    }
    for (s, (colour, polylines)) in chart.series.iter().zip(&p.lines) {
        let stroke = colour.stroke_width(2);
        for line in polylines {
            if s.style.dashed {
                ctx.draw_series(DashedLineSeries::new(line.iter().copied(), 6, 4, stroke))?;
            } else {
                ctx.draw_series(LineSeries::new(line.iter().copied(), stroke))?;
            }
            if s.style.markers {
                ctx.draw_series(line.iter().map(|pt| Circle::new(*pt, 3, colour.filled())))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(n: usize) -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        let y = x.iter().map(|t| (3.0 * t).sin()).collect();
        (x, y)
    }

    fn simple_chart() -> Chart {
        let (x, y) = ramp(200);
        Chart::new("Air-to-fuel ratio", "time [s]", "λ [-]")
            .with_series(Series::new("measured λ", x.clone(), y.clone()))
            .with_series(
                Series::new("reference", x, vec![0.5; 200]).with_style(Style {
                    dashed: true,
                    ..Style::default()
                }),
            )
            .with_band(Band::new("λ ±10 %", 0.45, 0.55))
    }

    /// The points of every polyline of an SVG drawn in `colour` with more than two points
    /// (legend samples have two).
    fn polyline_points(svg: &str, colour: &str) -> Vec<(i32, i32)> {
        svg.split("<polyline")
            .skip(1)
            .filter(|tag| tag.contains(&format!("stroke=\"{colour}\"")))
            .filter_map(|tag| tag.split("points=\"").nth(1)?.split('"').next())
            .map(|pts| {
                pts.split_whitespace()
                    .filter_map(|pair| {
                        let (x, y) = pair.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect::<Vec<_>>()
            })
            .filter(|pts| pts.len() > 2)
            .flatten()
            .collect()
    }

    #[test]
    fn svg_has_title_legend_and_band() {
        let svg = render_svg(&simple_chart(), 640, 360).unwrap();
        assert!(svg.starts_with("<svg"));
        for text in [
            "Air-to-fuel ratio",
            "measured λ",
            "reference",
            "λ ±10 %",
            "time [s]",
        ] {
            assert!(svg.contains(text), "missing {text}");
        }
        // The band is a translucent grey rectangle (legend sample and plot).
        assert!(svg.matches("fill=\"#808080\"").count() >= 2, "{svg}");
        // The first palette colour (blue) draws the first series.
        assert!(svg.contains("#0072B2"));
    }

    #[test]
    fn text_is_escaped_in_svg() {
        let mut chart = simple_chart();
        chart.title = "<script>alert(1)</script> & co".into();
        let svg = render_svg(&chart, 640, 360).unwrap();
        assert!(!svg.contains("<script>"));
        assert!(svg.contains("&lt;script&gt;"));
    }

    #[test]
    fn nan_leaves_gaps_and_does_not_panic() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let mut y = vec![
            1.0,
            2.0,
            f64::NAN,
            3.0,
            4.0,
            f64::INFINITY,
            5.0,
            6.0,
            7.0,
            8.0,
        ];
        let segs = segments(&x, &y, false);
        assert_eq!(segs.len(), 3);
        assert_eq!(segs[0], vec![(0.0, 1.0), (1.0, 2.0)]);
        y[0] = f64::NAN;
        let chart = Chart::new("gaps", "t", "y").with_series(Series::new("y", x, y));
        let svg = render_svg(&chart, 400, 300).unwrap();
        assert_eq!(
            svg.matches("#0072B2").count(),
            4,
            "legend + three polylines"
        );
    }

    #[test]
    fn empty_and_all_nan_series_are_errors() {
        let empty = Chart::new("c", "t", "y").with_series(Series::new("s", vec![], vec![]));
        assert!(matches!(
            render_svg(&empty, 400, 300),
            Err(ReportError::EmptySeries { ref series, .. }) if series == "s"
        ));
        let nan = Chart::new("c", "t", "y").with_series(Series::new(
            "s",
            vec![0.0, 1.0],
            vec![f64::NAN; 2],
        ));
        assert!(matches!(
            render_svg(&nan, 400, 300),
            Err(ReportError::EmptySeries { .. })
        ));
        assert!(matches!(
            render_svg(&Chart::new("c", "t", "y"), 400, 300),
            Err(ReportError::NoSeries { .. })
        ));
        assert!(matches!(
            render_stacked_svg(&[], 400, 300),
            Err(ReportError::NoCharts)
        ));
    }

    #[test]
    fn bad_input_is_reported_not_panicked() {
        let mismatch =
            Chart::new("c", "t", "y").with_series(Series::new("s", vec![0.0, 1.0], vec![1.0]));
        let err = render_svg(&mismatch, 400, 300).unwrap_err();
        assert_eq!(
            err.to_string(),
            "series 's' of chart 'c' has 2 x values but 1 y values"
        );
        let ok = || Chart::new("c", "t", "y").with_series(Series::new("s", vec![0.0], vec![1.0]));
        assert!(matches!(
            render_svg(&ok().with_y_range(1.0, 1.0), 400, 300),
            Err(ReportError::InvalidRange { .. })
        ));
        assert!(matches!(
            render_svg(&ok().with_y_range(0.0, f64::NAN), 400, 300),
            Err(ReportError::InvalidRange { .. })
        ));
        assert!(matches!(
            render_svg(&ok().with_band(Band::new("b", 2.0, 1.0)), 400, 300),
            Err(ReportError::InvalidBand { .. })
        ));
        assert!(matches!(
            render_svg(&ok(), 10, 300),
            Err(ReportError::InvalidSize { .. })
        ));
        assert!(matches!(
            render_stacked_svg(&[ok(), ok()], 400, u32::MAX),
            Err(ReportError::InvalidSize { .. })
        ));
    }

    #[test]
    fn constant_and_single_point_series_get_a_range() {
        assert_eq!(widen_if_flat(2.0, 2.0), (1.9, 2.1));
        assert_eq!(widen_if_flat(0.0, 0.0), (-1.0, 1.0));
        assert_eq!(widen_if_flat(0.0, 1.0), (0.0, 1.0));
        let constant =
            Chart::new("c", "t", "y").with_series(Series::new("s", vec![0.0, 1.0], vec![3.0; 2]));
        let svg = render_svg(&constant, 400, 300).unwrap();
        // Drawn as a horizontal line in the middle of the plot.
        let pts: Vec<(i32, i32)> = polyline_points(&svg, "#0072B2");
        assert!(pts.is_empty(), "two-point lines are filtered out: {pts:?}");
        let ticks: Vec<&str> = svg
            .split("</text>")
            .filter_map(|t| t.rsplit('>').next())
            .map(str::trim)
            .collect();
        assert!(ticks.contains(&"3") && ticks.contains(&"2.9"), "{ticks:?}");
        let single = Chart::new("c", "t", "y").with_series(Series::new("s", vec![5.0], vec![7.0]));
        render_svg(&single, 400, 300).unwrap();
    }

    #[test]
    fn extreme_magnitudes_are_errors_not_hangs() {
        let s = |x: Vec<f64>, y: Vec<f64>| Series::new("s", x, y);
        let unplottable = |c: &Chart| {
            matches!(
                render_svg(c, 400, 300),
                Err(ReportError::Unplottable { .. })
            )
        };
        let big = Chart::new("big", "t", "y").with_series(s(vec![-1e308, 1e308], vec![0.0, 1.0]));
        assert!(unplottable(&big));
        let tiny =
            Chart::new("tiny", "t", "y").with_series(s(vec![0.0, 1.0], vec![1e-300, 2e-300]));
        assert!(unplottable(&tiny));
        let wide_y = Chart::new("y", "t", "y")
            .with_series(s(vec![0.0, 1.0], vec![0.0, 1.0]))
            .with_y_range(-1e300, 1e300);
        assert!(unplottable(&wide_y));
        // Near the limits it still draws.
        let edge =
            Chart::new("edge", "t", "y").with_series(s(vec![-1e99, 1e99], vec![1e-90, 2e-90]));
        render_svg(&edge, 400, 300).unwrap();
    }

    #[test]
    fn decimation_keeps_peaks_and_order() {
        let n = 100_000;
        let x: Vec<f64> = (0..n).map(|k| k as f64).collect();
        let mut seg: Vec<(f64, f64)> = x.iter().map(|&t| (t, (t * 0.37).sin() * 0.01)).collect();
        seg[54_321].1 = 10.0;
        seg[77_777].1 = -3.0;
        let reduced = decimate(&seg, (0.0, (n - 1) as f64), 800);
        assert!(reduced.len() <= 4 * 800, "{}", reduced.len());
        assert!(reduced.contains(&seg[54_321]));
        assert!(reduced.contains(&seg[77_777]));
        assert_eq!(reduced.first(), seg.first());
        assert_eq!(reduced.last(), seg.last());
        assert!(reduced.windows(2).all(|w| w[0].0 < w[1].0));
        // Short polylines are untouched.
        assert_eq!(decimate(&seg[..100], (0.0, 99.0), 800), seg[..100].to_vec());
    }

    #[test]
    fn long_series_svg_is_small_and_shows_the_peak() {
        let n = 100_000;
        let x: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let mut y: Vec<f64> = x.iter().map(|t| (t * 50.0).sin() * 0.1).collect();
        y[61_234] = 5.0;
        let chart = Chart::new("long", "t [s]", "y").with_series(Series::new("y", x, y));
        let svg = render_svg(&chart, 800, 300).unwrap();
        assert!(svg.len() < 150_000, "{} bytes", svg.len());
        // The spike is the highest (smallest pixel y) point, near the top, at 61 % of the width.
        let pts = polyline_points(&svg, "#0072B2");
        let top = pts.iter().map(|p| p.1).min().unwrap();
        let spike_x = pts.iter().find(|p| p.1 == top).unwrap().0;
        assert!(top < 100, "{top}");
        let (x_min, x_max) = pts
            .iter()
            .fold((i32::MAX, i32::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let rel = f64::from(spike_x - x_min) / f64::from(x_max - x_min);
        assert!((rel - 0.612).abs() < 0.01, "spike at {rel}");
    }

    #[test]
    fn step_style_holds_values() {
        let segs = segments(&[0.0, 1.0, 2.0], &[1.0, 2.0, 3.0], true);
        assert_eq!(
            segs,
            vec![vec![
                (0.0, 1.0),
                (1.0, 1.0),
                (1.0, 2.0),
                (2.0, 2.0),
                (2.0, 3.0)
            ]]
        );
    }

    #[test]
    fn fixed_range_cuts_lines_at_the_border() {
        let seg = [(0.0, 0.0), (1.0, 2.0), (2.0, 0.0), (3.0, 0.5)];
        let clipped = clip_y(&seg, -1.0, 1.0);
        assert_eq!(
            clipped,
            vec![
                vec![(0.0, 0.0), (0.5, 1.0)],
                vec![(1.5, 1.0), (2.0, 0.0), (3.0, 0.5)]
            ]
        );
        assert!(clip_y(&[(0.0, 5.0), (1.0, 6.0)], -1.0, 1.0).is_empty());
        assert!(clip_y(&[(0.0, 5.0)], -1.0, 1.0).is_empty());
        // A segment passing straight through the range keeps the middle piece.
        assert_eq!(
            clip_y(&[(0.0, -2.0), (4.0, 2.0)], -1.0, 1.0),
            vec![vec![(1.0, -1.0), (3.0, 1.0)]]
        );
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(fmt_tick(0.30000000000000004, 1.0), "0.3");
        assert_eq!(fmt_tick(-5.5e-17, 1.0), "0");
        assert_eq!(fmt_tick(1500.0, 1000.0), "1500");
        assert_eq!(fmt_tick(2.5e-6, 1e-5), "2.5e-6");
        assert_eq!(fmt_tick(1e7, 1e7), "1e7");
    }

    #[test]
    fn stacked_panels_share_x_and_align() {
        let (x, y) = ramp(300);
        let a = Chart::new("top", "", "λ [-]").with_series(Series::new("λ", x.clone(), y.clone()));
        let b = Chart::new("bottom", "time [s]", "u [ms]").with_series(
            Series::new("u", x[..150].to_vec(), y[..150].to_vec()).with_style(Style {
                step: true,
                markers: true,
                ..Style::default()
            }),
        );
        let svg = render_stacked_svg(&[a, b], 600, 200).unwrap();
        assert!(svg.contains("height=\"400\""));
        assert!(svg.contains("top") && svg.contains("bottom") && svg.contains("time [s]"));
        assert!(svg.contains("<circle"));
    }

    #[test]
    fn many_legend_entries_wrap_without_panicking() {
        let mut chart = Chart::new("many", "t", "y");
        for i in 0..30 {
            chart = chart.with_series(Series::new(
                format!("model {i} with a long name"),
                vec![0.0, 1.0],
                vec![0.0, f64::from(i)],
            ));
        }
        let svg = render_svg(&chart, MIN_WIDTH, MIN_HEIGHT).unwrap();
        assert!(svg.contains("model 29"));
    }
}
