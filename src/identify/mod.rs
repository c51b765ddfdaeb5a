//! Identification of one local NARX model: data, regressors (1)–(3), least squares (4), the
//! indices (5) and the exhaustive structure search (steps 1–11).

pub mod data;
pub mod fit;
pub mod metrics;
pub mod model;
pub(crate) mod output_term;
pub mod records;
pub mod regressors;
pub(crate) mod scored_rows;
pub mod search;

use thiserror::Error;

/// Everything that can go wrong identifying, loading or using a local model.
#[derive(Debug, Error)]
pub enum IdentifyError {
    /// The search was stopped by its [`Progress::cancelled`](crate::progress::Progress::cancelled).
    #[error("stopped before it finished: the time it was given was spent")]
    Cancelled,
    /// The output or the control is the same on every row of the training record.
    #[error(
        "the {role} '{column}' is {} on every row of the record: nothing in it shows how the control moves the output",
        crate::text::Short(*value)
    )]
    Constant {
        /// "output" or "control".
        role: &'static str,
        /// The column.
        column: String,
        /// Its value.
        value: f64,
    },
    /// Reading or validating data.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// An invalid search setting.
    #[error(transparent)]
    Spec(#[from] search::SpecError),
    /// Not enough rows for the lags and parameters asked for.
    #[error("too few samples: {available} rows in all for {what}, which needs at least {needed}")]
    TooFewSamples {
        /// What needed them (e.g. "fitting 14 parameters after the largest lag 4").
        what: String,
        /// Rows needed.
        needed: usize,
        /// Rows available.
        available: usize,
    },
    /// A record of several is too short for the lags asked for.
    #[error(
        "{record}: {rows} rows, too short for the largest lag {lag}: a record's first {lag} rows are its initial condition, so it needs at least {} rows", lag + 1
    )]
    RecordTooShort {
        /// The record (its file).
        record: String,
        /// Its rows.
        rows: usize,
        /// The largest lag.
        lag: usize,
    },
    /// A column so large that the least-squares sums of a regressor overflow: with `M` the
    /// bound of the regressor's magnitude (the product of its factors' largest values),
    /// `rows · M²` passes `f64::MAX / 2^53`.
    #[error(
        "column '{column}': values up to {} overflow the least-squares sums (the {term} squared, summed over {rows} rows, passes {:.0e}); rescale the column to units of order 1",
        crate::text::Short(*magnitude), search::LARGEST_SUM
    )]
    TooLarge {
        /// The column.
        column: String,
        /// Its largest absolute value.
        magnitude: f64,
        /// The regressor (or the output) whose sums overflow, as `regressor NAME` or
        /// `output NAME`.
        term: String,
        /// Rows summed over.
        rows: usize,
    },
    /// A column so small that the least-squares sums of a regressor underflow: `M²` (as above)
    /// falls below `f64::MIN_POSITIVE · 2^53`, where doubles lose precision.
    #[error(
        "column '{column}': values no larger than {} underflow the least-squares sums (the {term} squared falls below {:.0e}, where doubles lose precision); rescale the column to units of order 1",
        crate::text::Short(*magnitude), search::SMALLEST_SUM
    )]
    TooSmall {
        /// The column.
        column: String,
        /// Its largest absolute value.
        magnitude: f64,
        /// The regressor (or the output) whose sums underflow, as `regressor NAME` or
        /// `output NAME`.
        term: String,
    },
    /// Every candidate (or the one asked for) has collinear regressors.
    #[error(
        "collinear regressors: {} (a constant or duplicated signal? drop it, lower s_max, or add data that excites it)",
        terms.join(", ")
    )]
    Collinear {
        /// Names of the regressors found collinear with the ones before them.
        terms: Vec<String>,
    },
    /// No candidate structure gave a stable model.
    #[error(
        "all {candidates} candidate models are unstable (roots on or outside the unit circle); try other orders or more informative data"
    )]
    AllUnstable {
        /// Candidates tried.
        candidates: usize,
    },
    /// No candidate could be scored.
    #[error(
        "no usable candidate among {candidates}: {unstable} unstable, {collinear} collinear, {diverged} diverged in simulation, {not_invertible} with an unstable inverse (try p = 0 or another input delay nk)"
    )]
    NoCandidate {
        /// Candidates tried.
        candidates: usize,
        /// Unstable ones.
        unstable: usize,
        /// Collinear ones.
        collinear: usize,
        /// Ones whose simulation was not finite.
        diverged: usize,
        /// Ones rejected for an unstable inverse.
        not_invertible: usize,
    },
    /// A model (usually read from a file) is internally inconsistent.
    #[error("invalid model: {0}")]
    InvalidModel(String),
    /// A model file could not be read, parsed or written.
    #[error("{path}: {message}")]
    ModelFile {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        message: String,
    },
}
