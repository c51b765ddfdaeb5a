//! A model against a record: the measured output beside the model's free-run and one-step
//! outputs with their fit indices, the residual tests (autocorrelation and cross-correlation with
//! every input, with 95 % bands, and the Ljung–Box whiteness test) and the parameters' standard
//! errors.

pub mod correlation;
pub mod covariance;

use serde::Serialize;
use thiserror::Error;

use crate::identify::metrics;
use crate::identify::model::ErrorKind;
use crate::schedule::mixing::{Adapt, Mixed, MixingError, MultiModel, Switching};

/// Why a comparison could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CompareError {
    /// Too few rows after the initial condition for the residual lags asked.
    #[error(
        "{rows} rows, the first {start} of them the initial condition: {lags} residual lags need at least {needed} rows"
    )]
    TooShort {
        /// Rows of the record.
        rows: usize,
        /// First scored row.
        start: usize,
        /// Residual lags asked.
        lags: usize,
        /// Rows needed.
        needed: usize,
    },
    /// The model output stopped being finite.
    #[error(
        "the model's {what} is not finite from row {row} on: the model is unstable on this data (outside its training range?)"
    )]
    Diverged {
        /// "free run" or "one-step prediction".
        what: &'static str,
        /// First non-finite row (0-based data row).
        row: usize,
    },
    /// No row is left after the initial condition.
    #[error(
        "{rows} rows, but the first {start} are the initial condition (the largest lag is {lag}): nothing left to score"
    )]
    NothingToScore {
        /// Rows of the record.
        rows: usize,
        /// First scored row.
        start: usize,
        /// The model's largest lag.
        lag: usize,
    },
    /// The model and the columns do not fit together.
    #[error(transparent)]
    Mixing(#[from] MixingError),
}

/// Fit indices of one model output against the measured output on the scored rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fit {
    /// Root-mean-square error, the paper's `J` (5).
    #[serde(with = "crate::json_float")]
    pub rmse: f64,
    /// Largest absolute error, the paper's `e_m` (5).
    #[serde(with = "crate::json_float")]
    pub max_abs_error: f64,
    /// RMSE over the measured output's standard deviation.
    #[serde(with = "crate::json_float")]
    pub nrmse: f64,
    /// `100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) = 100 (1 − NRMSE)`, the fit percentage of system
    /// identification tools (100 is a perfect fit, 0 no better than the mean).
    #[serde(with = "crate::json_float")]
    pub fit_percent: f64,
}

impl Fit {
    /// The indices of the errors `y − ŷ` for the measured `y` (equal lengths).
    ///
    /// ```
    /// use mmnarx::compare::Fit;
    /// // y = 1, 3 (std 1), errors 0.5, −0.5: RMSE 0.5, fit 50 %
    /// let f = Fit::of(&[1.0, 3.0], &[0.5, 3.5]);
    /// assert_eq!((f.rmse, f.nrmse, f.fit_percent), (0.5, 0.5, 50.0));
    /// ```
    pub fn of(y: &[f64], y_model: &[f64]) -> Self {
        let errors: Vec<f64> = y.iter().zip(y_model).map(|(a, b)| a - b).collect();
        let rmse = metrics::rmse(&errors);
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        let std = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64).sqrt();
        let nrmse = rmse / std;
        Self {
            rmse,
            max_abs_error: metrics::max_abs(&errors),
            nrmse,
            fit_percent: 100.0 * (1.0 - nrmse),
        }
    }
}

/// A model's output on a record and its fit on the scored rows ([`score`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// First scored row, `max(skip, largest lag)`.
    pub start: usize,
    /// The model's output (rows before `start` copy the measured output) and its weights.
    pub output: Mixed,
    /// The indices on rows `start..` (J = RMSE and e_m = max |e| of (5), NRMSE).
    pub fit: Fit,
}

/// The free-run simulation ([`ErrorKind::Simulation`], [`MultiModel::simulate`]) or the one-step
/// prediction ([`MultiModel::predict`]) of `model` on `columns` (the model's signal columns),
/// scored from row `max(skip, largest lag)` on against the measured output `columns[0]`. An
/// output that stops being finite is [`CompareError::Diverged`] at its first such row.
///
/// ```
/// use mmnarx::compare::score;
/// use mmnarx::identify::model::ErrorKind;
/// use mmnarx::schedule::mixing::{MultiModel, Switching};
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// # let model = LocalModel {
/// #     signals: vec![Signal { name: "y".into(), role: Role::Output },
/// #                   Signal { name: "u".into(), role: Role::Control }],
/// #     dictionary: dictionary(&[1], 1),
/// #     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
/// #     theta: vec![0.5, 1.0], indices: Default::default(),
/// #     ranges: vec![Range { min: -9.0, max: 9.0 }; 2] };
/// // y(k) = 0.5 y(k−1) + u(k−1) from row 2 on; the record's y(3) is 1 above the model's
/// let (y, u) = ([0.0, 1.0, 1.5, 1.75], [2.0, 1.0, 0.0, 0.0]);
/// let s = score(&MultiModel::single(model), &[&y, &u], 2, ErrorKind::Simulation,
///               Switching::Mixing, None)?;
/// assert_eq!((s.start, s.output.y.as_slice()), (2, [0.0, 1.0, 1.5, 0.75].as_slice()));
/// assert_eq!((s.fit.rmse, s.fit.max_abs_error), (0.5f64.sqrt(), 1.0));
/// # Ok::<(), mmnarx::compare::CompareError>(())
/// ```
pub fn score(
    model: &MultiModel,
    columns: &[&[f64]],
    skip: usize,
    kind: ErrorKind,
    switching: Switching,
    adapt: Option<Adapt>,
) -> Result<Scored, CompareError> {
    let rows = columns.first().map_or(0, |c| c.len());
    let lag = model.max_lag();
    let start = skip.max(lag);
    if start >= rows {
        return Err(CompareError::NothingToScore { rows, start, lag });
    }
    let (output, what) = match kind {
        ErrorKind::Simulation => (
            model.simulate(columns, start, switching, adapt)?,
            "free run",
        ),
        ErrorKind::Prediction => (
            model.predict(columns, switching, adapt)?,
            "one-step prediction",
        ),
    };
    if let Some(row) = output.y.iter().position(|v| !v.is_finite()) {
        return Err(CompareError::Diverged { what, row });
    }
    let fit = Fit::of(&columns[0][start..], &output.y[start..]);
    Ok(Scored { start, output, fit })
}

/// The cross-correlation of the one-step residuals with one input.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CrossCorrelation {
    /// The input's name.
    pub input: String,
    /// `r(τ)` for `τ = −lags … lags` ([`correlation::cross_correlation`]).
    #[serde(serialize_with = "crate::json_float::serialize_all")]
    pub r: Vec<f64>,
    /// Lags whose `|r|` exceeds the band.
    pub outside: usize,
}

/// One local model's parameters with their standard errors on the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameters {
    /// Regressor names, in θ's order.
    pub terms: Vec<String>,
    /// θ.
    pub theta: Vec<f64>,
    /// Standard errors ([`covariance::standard_errors`]); `None` where the record does not
    /// determine them (too few rows of the mode, or a regressor constant there).
    pub standard_errors: Option<Vec<f64>>,
}

/// Everything [`compare`] finds; the three output series are left out of the serialised form.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The output's name.
    pub output: String,
    /// First scored row (the initial condition before it).
    pub start: usize,
    /// Scored rows.
    pub samples: usize,
    /// Measured output, one value per row.
    #[serde(skip)]
    pub measured: Vec<f64>,
    /// Free-run simulated output (rows before `start` copy the measurement).
    #[serde(skip)]
    pub free_run: Vec<f64>,
    /// One-step-ahead predicted output.
    #[serde(skip)]
    pub one_step: Vec<f64>,
    /// Indices of the free run.
    pub simulation: Fit,
    /// Indices of the one-step prediction.
    pub prediction: Fit,
    /// Residual lags tested.
    pub lags: usize,
    /// Half-width of the 95 % band of a white sequence, `1.96/√N`.
    pub band: f64,
    /// Autocorrelation `r(τ)`, `τ = 0 … lags`, of the one-step residuals.
    #[serde(serialize_with = "crate::json_float::serialize_all")]
    pub autocorrelation: Vec<f64>,
    /// Lags `τ ≥ 1` whose autocorrelation leaves the band.
    pub outside: usize,
    /// Ljung–Box statistic of the one-step residuals over `lags` lags.
    #[serde(with = "crate::json_float")]
    pub ljung_box: f64,
    /// Its 95 % critical value, the χ² quantile with `lags` degrees of freedom.
    pub ljung_box_critical: f64,
    /// Whether the residuals pass the whiteness test (`Q` below the critical value).
    pub white: bool,
    /// Cross-correlation with the control and every other input.
    pub cross: Vec<CrossCorrelation>,
    /// Per local model.
    pub parameters: Vec<Parameters>,
}

/// Compares `model` with a record: `columns` the model's signal columns (as from
/// [`crate::identify::model::LocalModel::columns`] of any mode), scored from row
/// `max(skip, largest lag)` on, residuals tested over `lags` lags (mixing weights for a
/// multiple model). The one-step residuals are `ε(k) = y(k) − ŷ(k | k−1)`.
///
/// ```
/// use mmnarx::compare::compare;
/// use mmnarx::schedule::mixing::MultiModel;
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// // the model is the system: y(k) = 0.5 y(k−1) + u(k−1), so both fits are perfect
/// let model = LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![0.5, 1.0], indices: Default::default(),
///     ranges: vec![Range { min: -9.0, max: 9.0 }; 2] };
/// let u: Vec<f64> = (0..200).map(|k| ((k * 7919) % 13) as f64 - 6.0).collect();
/// let mut y = vec![0.0; 200];
/// for k in 1..200 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
/// let c = compare(&MultiModel::single(model), &[&y, &u], 0, 10)?;
/// assert!(c.simulation.rmse < 1e-12 && (c.prediction.fit_percent - 100.0).abs() < 1e-9);
/// # Ok::<(), mmnarx::compare::CompareError>(())
/// ```
pub fn compare(
    model: &MultiModel,
    columns: &[&[f64]],
    skip: usize,
    lags: usize,
) -> Result<Comparison, CompareError> {
    let rows = columns.first().map_or(0, |c| c.len());
    let start = skip.max(model.max_lag());
    let needed = start + 2 * lags.max(1) + 2;
    if rows < needed {
        return Err(CompareError::TooShort {
            rows,
            start,
            lags,
            needed,
        });
    }
    let free = model.simulate(columns, start, Switching::Mixing, None)?;
    let pred = model.predict(columns, Switching::Mixing, None)?;
    for (what, out) in [("free run", &free.y), ("one-step prediction", &pred.y)] {
        if let Some(row) = out.iter().position(|v| !v.is_finite()) {
            return Err(CompareError::Diverged { what, row });
        }
    }
    let y = columns[0];
    let scored = &y[start..];
    let residuals: Vec<f64> = scored
        .iter()
        .zip(&pred.y[start..])
        .map(|(a, b)| a - b)
        .collect();
    let n = residuals.len();
    let band = correlation::band(n);
    let autocorrelation = correlation::autocorrelation(&residuals, lags);
    let outside = autocorrelation[1..]
        .iter()
        .filter(|r| r.abs() > band)
        .count();
    let ljung_box = correlation::ljung_box(&autocorrelation, n);
    let ljung_box_critical = correlation::chi_square_95(lags);
    let first = &model.modes()[0];
    let cross = first
        .signals
        .iter()
        .zip(columns)
        .skip(1)
        .map(|(s, c)| {
            let r = correlation::cross_correlation(&residuals, &c[start..], lags);
            let outside = r.iter().filter(|v| v.abs() > band).count();
            CrossCorrelation {
                input: s.name.clone(),
                r,
                outside,
            }
        })
        .collect();
    let parameters = model
        .modes()
        .iter()
        .enumerate()
        .map(|(m, mode)| Parameters {
            terms: mode.term_names(),
            theta: mode.theta.clone(),
            standard_errors: covariance::standard_errors(mode, columns, start, |k| {
                if model.modes().len() == 1 {
                    1.0
                } else {
                    pred.weights_row(k).get(m).copied().unwrap_or(0.0)
                }
            }),
        })
        .collect();
    Ok(Comparison {
        output: first.signals[0].name.clone(),
        start,
        samples: n,
        simulation: Fit::of(scored, &free.y[start..]),
        prediction: Fit::of(scored, &pred.y[start..]),
        measured: y.to_vec(),
        free_run: free.y,
        one_step: pred.y,
        lags,
        band,
        white: ljung_box < ljung_box_critical,
        autocorrelation,
        outside,
        ljung_box,
        ljung_box_critical,
        cross,
        parameters,
    })
}
