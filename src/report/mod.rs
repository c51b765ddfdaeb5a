//! Reports people want to look at: SVG line charts, aligned tables and one self-contained HTML
//! file.
//!
//! * [`plot`]: line charts with a legend, light grid, shaded tolerance bands and an Okabe–Ito
//!   (colour-blind-safe) palette, rendered to SVG strings; long series are reduced per pixel
//!   column so that peaks survive; [`plot::render_stacked_svg`] stacks charts on a shared x axis
//!   for closed-loop plots.
//! * [`table`]: tables as terminal text, Markdown or HTML, and [`table::fmt_sig`] for numbers with
//!   a fixed number of significant digits.
//! * [`html`]: a [`html::Report`] of sections, paragraphs, figures and tables, written as one
//!   offline HTML file plus every figure as its own `.svg` file.
//!
//! Text is rendered with the bundled DejaVu Sans (`assets/DejaVuSans.ttf`, Bitstream Vera
//! licence), so no system font library is needed.
//!
//! ```
//! use mmnarx::report::html::{Block, Report, Section};
//! use mmnarx::report::plot::{render_svg, Chart, Series};
//!
//! let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
//! let y: Vec<f64> = t.iter().map(|t| 1.0 - (-5.0 * t).exp()).collect();
//! let chart = Chart::new("Step response", "time [s]", "y [-]")
//!     .with_series(Series::new("y", t, y));
//! let svg = render_svg(&chart, 640, 360)?;
//! let report = Report {
//!     title: "Identification".into(),
//!     intro: "One step response.".into(),
//!     sections: vec![Section {
//!         heading: "Response".into(),
//!         blocks: vec![Block::Figure { svg, caption: "Step".into(), file_stem: "step".into() }],
//!     }],
//! };
//! assert!(report.to_html().contains("<svg"));
//! # Ok::<(), mmnarx::report::ReportError>(())
//! ```

use std::path::PathBuf;

pub mod compare;
pub mod html;
pub mod plot;
pub mod table;

/// Everything that can go wrong while building a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A chart has no series at all.
    #[error("chart '{chart}' has no series to draw")]
    NoSeries {
        /// Title of the chart.
        chart: String,
    },
    /// A series has no finite point (it is empty, or every value is NaN or infinite).
    #[error("series '{series}' of chart '{chart}' has no finite point (empty, or all NaN/inf)")]
    EmptySeries {
        /// Title of the chart.
        chart: String,
        /// Name of the series.
        series: String,
    },
    /// The x and y vectors of a series differ in length.
    #[error("series '{series}' of chart '{chart}' has {x_len} x values but {y_len} y values")]
    LengthMismatch {
        /// Title of the chart.
        chart: String,
        /// Name of the series.
        series: String,
        /// Number of x values.
        x_len: usize,
        /// Number of y values.
        y_len: usize,
    },
    /// A requested y range is not finite or not increasing.
    #[error("chart '{chart}': y range ({lo}, {hi}) must be finite with lo < hi")]
    InvalidRange {
        /// Title of the chart.
        chart: String,
        /// Requested lower limit.
        lo: f64,
        /// Requested upper limit.
        hi: f64,
    },
    /// The data (or requested) range is beyond what the axes can draw: magnitudes above 10¹⁰⁰
    /// or a span below 10⁻¹⁰⁰.
    #[error("chart '{chart}': range ({lo}, {hi}) is too large or too narrow to draw")]
    Unplottable {
        /// Title of the chart.
        chart: String,
        /// Lower limit.
        lo: f64,
        /// Upper limit.
        hi: f64,
    },
    /// A band's limits are not finite or reversed.
    #[error("chart '{chart}': band '{band}' limits ({lo}, {hi}) must be finite with lo <= hi")]
    InvalidBand {
        /// Title of the chart.
        chart: String,
        /// Label of the band.
        band: String,
        /// Lower limit.
        lo: f64,
        /// Upper limit.
        hi: f64,
    },
    /// The requested picture is too small to hold axes, legend and title.
    #[error("picture size {width}x{height} px is too small (at least {min_width}x{min_height})")]
    InvalidSize {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels (per chart when stacked).
        height: u32,
        /// Smallest accepted width.
        min_width: u32,
        /// Smallest accepted height.
        min_height: u32,
    },
    /// [`plot::render_stacked_svg`] was given no chart.
    #[error("no chart to stack")]
    NoCharts,
    /// The bundled font could not be loaded (a broken build, not a user error).
    #[error("the bundled font assets/DejaVuSans.ttf could not be registered")]
    Font,
    /// The plotting library reported an error.
    #[error("drawing chart '{chart}' failed: {message}")]
    Plot {
        /// Title of the chart.
        chart: String,
        /// The plotting library's message.
        message: String,
    },
    /// A figure's file stem is empty or has characters other than `A-Z a-z 0-9 _ - .`, or
    /// starts with a dot.
    #[error(
        "figure file stem '{stem}' is not a plain file name (use A-Z a-z 0-9 _ - ., no leading dot)"
    )]
    InvalidFileStem {
        /// The offending stem.
        stem: String,
    },
    /// Two figures of one report would be written to the same file.
    #[error("two figures share the file stem '{stem}'")]
    DuplicateFileStem {
        /// The repeated stem.
        stem: String,
    },
    /// Writing a file or creating a directory failed.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file or directory that could not be written.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}
