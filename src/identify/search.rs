//! The exhaustive structure search of the paper (steps 1–11): every `(nk, p, n, l)` in the given
//! ranges is fitted and scored by κ (5), the best kept.
//!
//! Every candidate's regressors are a subset of one full regressor set, so all candidates are
//! fitted from principal sub-blocks of one Gram matrix built in a single pass over the data
//! (each candidate a subset of the regressors); candidates run in parallel. κ is scored by default on a validation part of
//! the record that the candidate was not fitted on, with free-run simulation errors. Unstable
//! candidates (η = −∞) are never scored and can never win.
//!
//! The same engine fits a weighted problem: one search per weighting of the rows, every
//! weighting's Gram matrix built in the same pass, least squares (4) and κ (5) weighted. The
//! single search is the case of one weighting of 1 on every row; the multiple-model fit
//! ([`crate::schedule::local_fit`]) gives each mode its weights.

use std::borrow::Cow;
use std::collections::HashMap;
use std::ops::Range as Rows;

use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

use super::IdentifyError;
use super::data::{Dataset, is_copy_of};
use super::fit::{self, Columns, FitError, Gram, LazyQr};
use super::metrics::{self, ErrorIndices, KappaWeights};
use super::model::{ErrorKind, Indices, LocalModel, Range, TermColumns};
use super::records::Records;
use super::regressors::{MAX_LAG, Monomial, Regressor, Role, Signal, Structure, dictionary_within};
use super::scored_rows::ScoredRows;
use crate::progress::Progress;

/// The most regressors the candidates of one search may span together: the Gram matrix of
/// them all (8 MB at this size, one per mode) is built in one pass over the data.
pub const MAX_REGRESSORS: usize = 1000;

/// The most candidate structures one search tries.
pub const MAX_CANDIDATES: usize = 1_000_000;

/// An invalid search setting, with the value that is wrong.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpecError {
    /// An order range whose [`OrderRange::min`] is above its [`OrderRange::max`].
    #[error("range {min}..{max}: MIN is above MAX")]
    RangeOrder {
        /// The smallest value given.
        min: usize,
        /// The largest value given.
        max: usize,
    },
    /// Text that [`OrderRange::parse`] cannot read.
    #[error("'{text}' is not a range: expected A..B or A with whole numbers A ≤ B")]
    NotARange {
        /// The text.
        text: String,
    },
    /// [`SearchSpec::n`] starts at 0.
    #[error("n must be at least 1 (a NARX model has at least one output lag)")]
    NoOutputLag,
    /// [`SearchSpec::smax`] is 0.
    #[error("s_max must be at least 1")]
    ZeroDegree,
    /// [`SearchSpec::y`] and [`SearchSpec::u`] name the same column.
    #[error("the output and the control are the same column '{column}'")]
    OutputIsControl {
        /// The column.
        column: String,
    },
    /// An input or carried signal is a delayed copy (`NAME@D`) of the output.
    #[error(
        "'{name}' is a delayed copy of the measured output: its lags are the model's own (y(k-1) … come with n and with '{output}' in the inputs), and a measured copy would leak into free-run simulation"
    )]
    DelayedOutput {
        /// The signal.
        name: String,
        /// The output column.
        output: String,
    },
    /// With [`SearchSpec::invertible`], an input is a delayed copy (`NAME@D`) of the control.
    #[error(
        "'{name}' is a delayed copy of the control: the controller's inversion solves for the control alone, so an invertible model (one for control) cannot read it"
    )]
    InvertibleControlCopy {
        /// The signal.
        name: String,
    },
    /// [`SearchSpec::invertible`] with a delay range that starts at 0.
    #[error(
        "an invertible model (one for control) needs an input delay: the delay range starts at nk = 0 (direct feed-through, which the controller cannot invert); start it at nk = 1"
    )]
    InvertibleFeedthrough,
    /// A signal named twice in [`SearchSpec::inputs`].
    #[error("input '{name}' is named twice")]
    RepeatedInput {
        /// The signal.
        name: String,
    },
    /// Lags beyond [`MAX_LAG`]: the largest of `n`, or of `nk + p`.
    #[error("lags beyond the largest, {max}: n up to {n}, nk + p up to {delay}", max = MAX_LAG)]
    LagTooLarge {
        /// The largest `n`.
        n: usize,
        /// The largest `nk + p`.
        delay: usize,
    },
    /// [`SearchSpec::smax`] gives a dictionary of more than [`MAX_REGRESSORS`] terms.
    #[error(
        "s_max {smax} gives a dictionary d_f of more than {max} terms: narrow n, p or nk, or lower s_max or the inputs",
        max = MAX_REGRESSORS
    )]
    DictionaryTooLarge {
        /// The degree.
        smax: u32,
    },
    /// The candidates span more than [`MAX_REGRESSORS`] regressors.
    #[error(
        "the candidates span up to {regressors} regressors, more than the {max} a search fits: narrow n, p or nk, or lower s_max or the inputs",
        max = MAX_REGRESSORS
    )]
    TooManyRegressors {
        /// The regressors of the largest candidate set.
        regressors: usize,
    },
    /// More than [`MAX_CANDIDATES`] candidate structures.
    #[error(
        "more than {max} candidate structures: narrow n, p or nk, or lower s_max or the inputs",
        max = MAX_CANDIDATES
    )]
    TooManyCandidates,
    /// Every `n` breaks the order rule `p ≥ n − 1` ([`SearchSpec::order_rule`]).
    #[error(
        "no candidate: every n in {}..{} breaks the rule p ≥ n − 1 for p in {}..{} (widen p, or turn the order rule off)",
        n.min, n.max, p.min, p.max
    )]
    OrderRule {
        /// The output lags.
        n: OrderRange,
        /// The input lags.
        p: OrderRange,
    },
    /// A greedy term limit ([`Greedy::max_terms`]) of 0.
    #[error("the greedy search needs a term limit of at least 1")]
    ZeroTermLimit,
    /// A greedy least relative gain ([`Greedy::min_gain`]) that is negative or not finite.
    #[error("the greedy search's least relative gain {gain} must be a non-negative number")]
    NegativeGain {
        /// The gain.
        gain: f64,
    },
    /// A validation fraction ([`Validation::Fraction`]) outside `(0, 1)`.
    #[error("validation fraction {fraction} must lie strictly between 0 and 1")]
    ValidationFraction {
        /// The fraction.
        fraction: f64,
    },
}

/// An inclusive range of orders `min..=max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct OrderRange {
    /// Smallest value.
    pub min: usize,
    /// Largest value.
    pub max: usize,
}

impl OrderRange {
    /// `min..=max`, checked.
    pub fn new(min: usize, max: usize) -> Result<Self, IdentifyError> {
        if min > max {
            return Err(SpecError::RangeOrder { min, max }.into());
        }
        Ok(Self { min, max })
    }

    /// A single value.
    pub fn single(v: usize) -> Self {
        Self { min: v, max: v }
    }

    /// Parses `A..B` (inclusive) or `A` (= `A..A`).
    ///
    /// ```
    /// use mmnarx::identify::search::OrderRange;
    /// assert_eq!(OrderRange::parse("1..3")?, OrderRange { min: 1, max: 3 });
    /// assert_eq!(OrderRange::parse("2")?, OrderRange { min: 2, max: 2 });
    /// assert!(OrderRange::parse("3..1").is_err());
    /// # Ok::<(), mmnarx::identify::IdentifyError>(())
    /// ```
    pub fn parse(text: &str) -> Result<Self, IdentifyError> {
        let num = |s: &str| {
            s.trim().parse::<usize>().map_err(|_| SpecError::NotARange {
                text: text.to_owned(),
            })
        };
        match text.split_once("..") {
            Some((a, b)) => Self::new(num(a)?, num(b)?),
            None => Ok(Self::single(num(text)?)),
        }
    }

    fn iter(self) -> impl Iterator<Item = usize> {
        self.min..=self.max
    }
}

/// Where κ is scored.
#[derive(Debug, Clone, Copy)]
pub enum Validation<'a> {
    /// The last fraction of the record (0 < f < 1); the winner is refitted on the whole record
    /// unless `refit` is off.
    Fraction(f64),
    /// A separate record.
    Data(&'a Dataset),
    /// The training record itself (the paper's reading).
    InSample,
}

/// What to search over.
#[derive(Debug, Clone)]
pub struct SearchSpec {
    /// Output column.
    pub y: String,
    /// Control column.
    pub u: String,
    /// Further signals entering `d` besides `u` (may name the output column).
    pub inputs: Vec<String>,
    /// Signals the model reads without entering `d` (a scheduling variable, for instance).
    pub carried: Vec<String>,
    /// Output lags.
    pub n: OrderRange,
    /// Input lags.
    pub p: OrderRange,
    /// Input delay.
    pub nk: OrderRange,
    /// Largest monomial degree `s_max`.
    pub smax: u32,
    /// Whether every candidate has an intercept.
    pub intercept: bool,
    /// κ weights.
    pub kappa: KappaWeights,
    /// Simulation (default) or prediction errors.
    pub error: ErrorKind,
    /// Keep the paper's rule `p ≥ n − 1`.
    pub order_rule: bool,
    /// Refit the winner on the whole record (with [`Validation::Fraction`]).
    pub refit: bool,
    /// For control: reject candidates whose inverse is unstable (a zero of the control
    /// polynomial on or outside the unit circle at a training operating point), as the
    /// feedforward (12) inverts the model.
    pub invertible: bool,
}

impl SearchSpec {
    /// The default settings: n 1..3, p 0..3, nk 1, s_max 2, no intercept, κ weights
    /// 1,1,1, free-run errors, the rule `p ≥ n − 1`, refit on.
    pub fn new(y: &str, u: &str) -> Self {
        Self {
            y: y.to_owned(),
            u: u.to_owned(),
            inputs: Vec::new(),
            carried: Vec::new(),
            n: OrderRange { min: 1, max: 3 },
            p: OrderRange { min: 0, max: 3 },
            nk: OrderRange::single(1),
            smax: 2,
            intercept: false,
            kappa: KappaWeights::default(),
            error: ErrorKind::Simulation,
            order_rule: true,
            refit: true,
            invertible: false,
        }
    }

    /// Whether the winner is refitted on the whole record: with [`SearchSpec::refit`] on and a
    /// validation tail held out ([`Validation::Fraction`]), the only case where the fitting
    /// rows are not already every row the validation leaves.
    pub fn refits_whole_record(&self, validation: Validation<'_>) -> bool {
        self.refit && matches!(validation, Validation::Fraction(_))
    }
}

/// What became of one candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Fitted and scored.
    Scored,
    /// A characteristic root on or outside the unit circle.
    Unstable,
    /// The named regressor is collinear with the ones before it.
    Collinear(String),
    /// Fewer fitting rows than the candidate's parameters.
    TooFewRows {
        /// Fitting rows.
        rows: usize,
        /// The candidate's parameters.
        params: usize,
    },
    /// The simulation produced a non-finite value.
    Diverged,
    /// The model's inverse is unstable: a zero of its control polynomial of this modulus (≥ 1)
    /// at some training operating point (about 64 rows of the fitting rows, those of weight at
    /// least ½, spread evenly), the first where there is one (only with
    /// [`SearchSpec::invertible`]).
    NotInvertible(f64),
}

/// Why [`Problem::fit_with`] found no parameters for a candidate.
#[derive(Debug, Clone, PartialEq, Error)]
pub(crate) enum CandidateError {
    /// The orders and terms name a regressor outside [`Problem::full`].
    #[error(
        "structure {structure:?} with dictionary terms {terms:?} is not a candidate of this problem"
    )]
    NotACandidate {
        /// The orders.
        structure: Structure,
        /// The dictionary terms (positions in [`Problem::dictionary`]).
        terms: Vec<usize>,
    },
    /// Fewer fitting rows than parameters.
    #[error("{rows} fitting rows for {params} parameters")]
    TooFewRows {
        /// Fitting rows.
        rows: usize,
        /// The candidate's parameters.
        params: usize,
    },
    /// A regressor is collinear with the ones before it, for QR too.
    #[error("regressor {term} is collinear with the ones before it")]
    Collinear {
        /// Its name (as [`Regressor::name`] writes it).
        term: String,
    },
}

/// One row of the leaderboard.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// The candidate.
    pub structure: Structure,
    /// Number of parameters.
    pub params: usize,
    /// κ (−∞ unless scored).
    pub kappa: f64,
    /// J on the scoring rows.
    #[serde(rename = "J")]
    pub j: f64,
    /// e_m on the scoring rows.
    pub e_m: f64,
    /// η.
    pub eta: f64,
    /// Outcome.
    pub status: Status,
    /// The dictionary terms of a greedy candidate ([`greedy_search`]), named at the lag `nk`;
    /// `None` for the paper's prefix candidates (the first `l` terms of `d_f`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terms: Option<Vec<String>>,
}

/// The result of a search.
#[derive(Debug, Clone)]
pub struct SearchResult {
    /// The best model (refitted on the whole record if asked and possible).
    pub model: LocalModel,
    /// Every candidate, best first.
    pub leaderboard: Vec<Entry>,
    /// Whether the returned model was refitted on the whole record.
    pub refitted: bool,
}

/// A search problem in signal-index form: the full dictionary, the full regressor set and the
/// columns. Built by [`Problem::new`] from a spec; a multiple model's modes share one problem,
/// each fitting it with its own row weights.
#[derive(Debug, Clone)]
pub(crate) struct Problem {
    /// Model signals (0 output, 1 control, 2.. inputs).
    pub(crate) signals: Vec<Signal>,
    /// The full dictionary `d_f`.
    pub(crate) dictionary: Vec<Monomial>,
    /// Every structure to try, in the paper's loop order (nk, p, n, l).
    pub(crate) structures: Vec<Structure>,
    /// The union of all candidates' regressors.
    pub(crate) full: Vec<Regressor>,
    /// Overall largest lag: the first regression row of every candidate.
    pub(crate) lag: usize,
    index: HashMap<Regressor, usize>,
}

impl Problem {
    /// Sets up signals, dictionary and candidates for `spec` (the data only supplies column
    /// names here).
    pub(crate) fn new(spec: &SearchSpec) -> Result<Self, IdentifyError> {
        if spec.n.min == 0 {
            return Err(SpecError::NoOutputLag.into());
        }
        if spec.smax == 0 {
            return Err(SpecError::ZeroDegree.into());
        }
        if spec.invertible && spec.nk.min == 0 {
            return Err(SpecError::InvertibleFeedthrough.into());
        }
        if spec.y == spec.u {
            return Err(SpecError::OutputIsControl {
                column: spec.y.clone(),
            }
            .into());
        }
        let (signals, d_signals) = Self::signals(spec)?;
        let (n, p, nk) = (spec.n, spec.p, spec.nk);
        if n.max > MAX_LAG || nk.max.saturating_add(p.max) > MAX_LAG {
            return Err(SpecError::LagTooLarge {
                n: n.max,
                delay: nk.max.saturating_add(p.max),
            }
            .into());
        }
        let dict = dictionary_within(&d_signals, spec.smax, MAX_REGRESSORS)
            .ok_or(SpecError::DictionaryTooLarge { smax: spec.smax })?;
        let structures = Self::structures(spec, dict.len())?;
        Ok(Self::from_parts(signals, dict, structures))
    }

    /// The model signals of `spec` (output, control, then the inputs and the carried columns,
    /// each once) and the signal indices of `d` (the control, then the inputs in their order).
    fn signals(spec: &SearchSpec) -> Result<(Vec<Signal>, Vec<usize>), IdentifyError> {
        let mut signals = vec![
            Signal {
                name: spec.y.clone(),
                role: Role::Output,
            },
            Signal {
                name: spec.u.clone(),
                role: Role::Control,
            },
        ];
        for name in spec.inputs.iter().chain(&spec.carried) {
            if is_copy_of(name, &spec.y) {
                return Err(SpecError::DelayedOutput {
                    name: name.clone(),
                    output: spec.y.clone(),
                }
                .into());
            }
            if spec.invertible && is_copy_of(name, &spec.u) {
                return Err(SpecError::InvertibleControlCopy { name: name.clone() }.into());
            }
        }
        let mut d_signals = vec![1];
        for name in &spec.inputs {
            let idx = if *name == spec.y {
                0
            } else if *name == spec.u {
                continue;
            } else {
                if let Some(i) = signals.iter().position(|s| s.name == *name) {
                    i
                } else {
                    signals.push(Signal {
                        name: name.clone(),
                        role: Role::Input,
                    });
                    signals.len() - 1
                }
            };
            if d_signals.contains(&idx) {
                return Err(SpecError::RepeatedInput { name: name.clone() }.into());
            }
            d_signals.push(idx);
        }
        for name in &spec.carried {
            if !signals.iter().any(|s| s.name == *name) {
                signals.push(Signal {
                    name: name.clone(),
                    role: Role::Input,
                });
            }
        }
        Ok((signals, d_signals))
    }

    /// Every candidate structure of `spec` with a dictionary of `terms` terms, in the paper's
    /// loop order (nk, p, n, l), the order rule `n ≤ p + 1` applied when `spec` asks for it; too
    /// many regressors or candidates, or none, is an error.
    fn structures(spec: &SearchSpec, terms: usize) -> Result<Vec<Structure>, IdentifyError> {
        let (n, p, nk) = (spec.n, spec.p, spec.nk);
        // the largest n tried with input lags p (the order rule n ≤ p + 1)
        let n_top = |p: usize| {
            if spec.order_rule {
                n.max.min(p + 1)
            } else {
                n.max
            }
        };
        // every candidate's regressors are a subset of y(k-1..n) and d_f at lags nk.min..nk.max+p
        let lags = nk.max.saturating_sub(nk.min) + p.max + 1;
        let regressors = n_top(p.max) + terms * lags + usize::from(spec.intercept);
        if regressors > MAX_REGRESSORS {
            return Err(SpecError::TooManyRegressors { regressors }.into());
        }
        let mut structures = Vec::new();
        for nk in nk.iter() {
            for p in p.iter() {
                for n in n.min..=n_top(p) {
                    if structures.len() >= MAX_CANDIDATES {
                        return Err(SpecError::TooManyCandidates.into());
                    }
                    for l in 1..=terms {
                        structures.push(Structure {
                            n,
                            p,
                            nk,
                            l,
                            intercept: spec.intercept,
                        });
                    }
                }
            }
        }
        if structures.is_empty() {
            return Err(SpecError::OrderRule {
                n: spec.n,
                p: spec.p,
            }
            .into());
        }
        Ok(structures)
    }

    /// A problem from explicit signals, dictionary and candidate structures.
    pub(crate) fn from_parts(
        signals: Vec<Signal>,
        dictionary: Vec<Monomial>,
        structures: Vec<Structure>,
    ) -> Self {
        let mut full: Vec<Regressor> = Vec::new();
        let mut index = HashMap::new();
        for s in &structures {
            for r in s.regressors(&dictionary) {
                index.entry(r).or_insert_with(|| {
                    full.push(r);
                    full.len() - 1
                });
            }
        }
        let lag = structures.iter().map(Structure::max_lag).max().unwrap_or(0)
            + super::model::signal_delay(&signals);
        Self {
            signals,
            dictionary,
            structures,
            full,
            lag,
            index,
        }
    }

    /// Positions in [`Problem::full`] of the regressors of orders `s` with the dictionary terms
    /// `terms` ([`Structure::regressors_with`]), or `None` when one of them is not there.
    pub(crate) fn subset_with(&self, s: &Structure, terms: &[usize]) -> Option<Vec<usize>> {
        s.regressors_with(&self.dictionary, terms)
            .iter()
            .map(|r| self.index.get(r).copied())
            .collect()
    }

    /// The dictionary positions of the paper's candidate `s`: its first `l` terms.
    fn prefix(&self, s: &Structure) -> Vec<usize> {
        (0..s.l.min(self.dictionary.len())).collect()
    }

    /// The distinct orders `(nk, p, n)` of the candidates, each once (with `l` the full
    /// dictionary), in the paper's loop order: what the greedy term selection searches over.
    pub(crate) fn orders(&self) -> Vec<Structure> {
        let full = self.dictionary.len();
        self.structures
            .iter()
            .filter(|s| s.l == full)
            .copied()
            .collect()
    }

    /// Columns of `data` by signal index.
    pub(crate) fn columns<'a>(&self, data: &'a Dataset) -> Result<Vec<&'a [f64]>, IdentifyError> {
        self.signals
            .iter()
            .map(|s| data.column(&s.name).map_err(IdentifyError::from))
            .collect()
    }

    /// Largest parameter count of any candidate.
    pub(crate) fn max_params(&self) -> usize {
        self.structures
            .iter()
            .map(|s| s.regressors(&self.dictionary).len())
            .max()
            .unwrap_or(0)
    }

    /// Builds the model of orders `s` using the dictionary terms `terms` (positions in
    /// [`Problem::dictionary`], in θ's order) with parameters `theta`: the model's own
    /// dictionary is those monomials and its `l` their number, so it is an ordinary model of
    /// the file format, the prefix `l` of its dictionary.
    pub(crate) fn model_with(
        &self,
        s: Structure,
        terms: &[usize],
        theta: Vec<f64>,
        ranges: Vec<Range>,
    ) -> LocalModel {
        let dictionary: Vec<Monomial> = terms
            .iter()
            .filter_map(|&t| self.dictionary.get(t).cloned())
            .collect();
        LocalModel {
            signals: self.signals.clone(),
            structure: Structure {
                l: dictionary.len(),
                ..s
            },
            dictionary,
            theta,
            indices: Indices {
                j: f64::NAN,
                e_m: f64::NAN,
                eta: f64::NAN,
                kappa: f64::NEG_INFINITY,
                error: ErrorKind::Simulation,
                samples: 0,
            },
            ranges,
        }
    }

    /// Fits orders `s` with the dictionary terms `terms` ([`Structure::regressors_with`]; the
    /// paper's candidate has the first `l`), `θ = (Φ_Sᵀ W Φ_S)⁻¹ Φ_Sᵀ W y` from the Gram
    /// sub-block of its regressors `S`, falling back to a QR fit ([`LazyQr`]: the factor of the
    /// full set on the Gram's rows, with its weights) when the block is too ill-conditioned for
    /// Cholesky. A regressor that is collinear even for QR is named
    /// ([`CandidateError::Collinear`]).
    pub(crate) fn fit_with(
        &self,
        s: &Structure,
        terms: &[usize],
        gram: &Gram,
        qr: &LazyQr<'_>,
    ) -> Result<Vec<f64>, CandidateError> {
        let subset = self
            .subset_with(s, terms)
            .ok_or_else(|| CandidateError::NotACandidate {
                structure: *s,
                terms: terms.to_vec(),
            })?;
        let failed = |e| match e {
            FitError::Collinear { index } => CandidateError::Collinear {
                term: s
                    .regressors_with(&self.dictionary, terms)
                    .get(index)
                    .map_or_else(String::new, |r| r.name(&self.signals, &self.dictionary)),
            },
            FitError::TooFewRows { rows, params } => CandidateError::TooFewRows { rows, params },
        };
        match fit::solve_gram(gram, &subset) {
            Ok(sol) => Ok(sol.theta),
            Err(FitError::Collinear { .. }) => {
                qr.get().solve(&subset).map(|sol| sol.theta).map_err(failed)
            }
            Err(e) => Err(failed(e)),
        }
    }
}

/// Errors of a model against measured output on the scored rows `from..`: simulation or
/// prediction as `kind` says.
pub fn model_errors(
    model: &LocalModel,
    columns: &[&[f64]],
    from: usize,
    kind: ErrorKind,
) -> Vec<f64> {
    let out = match kind {
        ErrorKind::Simulation => model.simulate_runs(columns, from, |_| true),
        ErrorKind::Prediction => model.predict(columns),
    };
    let from = from.max(model.max_lag()).min(out.len());
    columns[0][from..]
        .iter()
        .zip(&out[from..])
        .map(|(m, s)| m - s)
        .collect()
}

/// Training range of every signal over all rows.
pub(crate) fn ranges(columns: &[&[f64]]) -> Vec<Range> {
    columns
        .iter()
        .map(|c| Range {
            min: c.iter().copied().fold(f64::INFINITY, f64::min),
            max: c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
        .collect()
}

/// Scores one fitted candidate: η first (unstable ones are not simulated), then the errors from
/// `errors` ([`ScoredErrors::indices`](metrics::ScoredErrors::indices)), then κ.
pub(crate) fn score(
    model: &mut LocalModel,
    kappa_w: KappaWeights,
    kind: ErrorKind,
    errors: impl Fn(&LocalModel) -> ErrorIndices,
) -> Status {
    let eta = model.eta();
    model.indices.eta = eta;
    model.indices.error = kind;
    if eta == f64::NEG_INFINITY {
        return Status::Unstable;
    }
    let ErrorIndices {
        j,
        e_m,
        samples,
        rows,
    } = errors(model);
    model.indices.j = j;
    model.indices.e_m = e_m;
    model.indices.samples = samples;
    if !j.is_finite() || rows == 0 {
        return Status::Diverged;
    }
    model.indices.kappa = metrics::kappa(kappa_w, j, e_m, eta);
    Status::Scored
}

/// Leaderboard order: largest κ first, then fewest parameters.
pub(crate) fn leaderboard_order(a: &Entry, b: &Entry) -> std::cmp::Ordering {
    b.kappa.total_cmp(&a.kappa).then(a.params.cmp(&b.params))
}

/// The error for a search in which no candidate could be scored.
pub(crate) fn no_winner(entries: &[Entry]) -> IdentifyError {
    let count = |f: &dyn Fn(&Status) -> bool| entries.iter().filter(|e| f(&e.status)).count();
    let unstable = count(&|s| *s == Status::Unstable);
    let diverged = count(&|s| *s == Status::Diverged);
    let collinear_terms: Vec<String> = {
        let mut t: Vec<String> = entries
            .iter()
            .filter_map(|e| match &e.status {
                Status::Collinear(name) => Some(name.clone()),
                _ => None,
            })
            .collect();
        t.sort();
        t.dedup();
        t
    };
    let collinear = count(&|s| matches!(s, Status::Collinear(_)));
    let not_invertible = count(&|s| matches!(s, Status::NotInvertible(_)));
    if collinear == entries.len() {
        IdentifyError::Collinear {
            terms: collinear_terms,
        }
    } else if unstable == entries.len() {
        IdentifyError::AllUnstable {
            candidates: entries.len(),
        }
    } else {
        IdentifyError::NoCandidate {
            candidates: entries.len(),
            unstable,
            collinear,
            diverged,
            not_invertible,
        }
    }
}

/// The exhaustive structure search (steps 1–11) on `data` with κ scored as `validation` says.
/// `progress` is told the number of candidates, then ticks once per finished candidate (from
/// worker threads).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{search, SearchSpec, Validation};
/// // y(k) = 0.5 y(k-1) + u(k-1), excited by a pseudo-random input
/// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 400];
/// for k in 1..400 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let found = search(&data, &SearchSpec::new("y", "u"), Validation::Fraction(0.3), &())?;
/// assert_eq!((found.model.structure.n, found.model.structure.p), (1, 0));
/// assert!((found.model.theta[0] - 0.5).abs() < 1e-9);
/// # Ok::<(), mmnarx::identify::IdentifyError>(())
/// ```
pub fn search(
    data: &Dataset,
    spec: &SearchSpec,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<SearchResult, IdentifyError> {
    SearchKind::Exhaustive.run(data, spec, validation, progress)
}

/// When the forward selection of [`greedy_search`] stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Greedy {
    /// At most this many dictionary terms (`None`: all of `d_f`).
    pub max_terms: Option<usize>,
    /// A longer point of the selection path is preferred to a shorter one only if its κ is
    /// higher by more than this fraction (default 0.01). A term that only fits noise still
    /// raises a validation κ a little — by chance, mostly through `e_m`, one sample's error —
    /// so a strict `>` would keep such terms.
    pub min_gain: f64,
}

impl Default for Greedy {
    fn default() -> Self {
        Self {
            max_terms: None,
            min_gain: 0.01,
        }
    }
}

impl Greedy {
    /// Checks the settings: a term limit of at least 1 and a finite, non-negative gain.
    ///
    /// ```
    /// use mmnarx::identify::search::Greedy;
    /// assert!(Greedy::default().check().is_ok());
    /// assert!(Greedy { max_terms: Some(0), ..Greedy::default() }.check().is_err());
    /// assert!(Greedy { min_gain: f64::NAN, ..Greedy::default() }.check().is_err());
    /// ```
    pub fn check(&self) -> Result<(), IdentifyError> {
        if self.max_terms == Some(0) {
            return Err(SpecError::ZeroTermLimit.into());
        }
        if !(self.min_gain >= 0.0 && self.min_gain.is_finite()) {
            return Err(SpecError::NegativeGain {
                gain: self.min_gain,
            }
            .into());
        }
        Ok(())
    }

    /// The largest parameter count the selection can reach on `problem`: every order triple
    /// with [`Greedy::max_terms`] terms (at most all of `d_f`).
    pub(crate) fn max_params(&self, problem: &Problem) -> usize {
        let size = problem.dictionary.len();
        let terms: Vec<usize> = (0..self.max_terms.unwrap_or(size).min(size)).collect();
        problem
            .orders()
            .iter()
            .map(|s| s.regressors_with(&problem.dictionary, &terms).len())
            .max()
            .unwrap_or(0)
    }
}

/// Greedy forward term selection, a faster and sparser alternative to [`search`] (the paper's
/// Remark 2): for every order triple `(nk, p, n)` of the spec it starts from the model
/// without dictionary terms and adds, one at a time, the term of `d_f` whose model (the term
/// entering at every lag `k − nk − j`, `j = 0..p`, as in (1)) has the largest κ (5) — scored
/// exactly as [`search`] scores a candidate: fitted from the sub-block of the one Gram matrix,
/// η first (unstable candidates are never chosen), then J and e_m on the validation rows. It
/// goes on while some candidate can be scored, up to [`Greedy::max_terms`] terms, even through
/// steps that lower κ (a pair of terms can help where either alone does not), and returns the
/// point of the path with the best κ, a later point only if it raises κ by more than the
/// fraction [`Greedy::min_gain`] of the earlier one. The triples'
/// final models are ranked by κ and the winner refitted as [`search`] does; the
/// leaderboard holds one row per triple, with the chosen terms in [`Entry::terms`] (all of a
/// triple's first-step failures when none of them could be scored). The returned model's own
/// dictionary is the chosen terms in `d_f` order, so it reads and runs like any other model.
/// `progress` ticks once per finished triple.
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{greedy_search, Greedy, OrderRange, SearchSpec, Validation};
/// // y(k) = 0.5 y(k-1) + 0.1 u(k-1) + 0.4 x(k-1)²: x² is the 4th of d_f = u, x, u·x, x²
/// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let x: Vec<f64> = (0..400).map(|k| ((k * 104_729 % 11) as f64 - 5.0) / 5.0).collect();
/// let mut y = vec![0.0; 400];
/// for k in 1..400 { y[k] = 0.5 * y[k - 1] + 0.4 * x[k - 1] * x[k - 1] + 0.1 * u[k - 1]; }
/// for k in 0..400 { y[k] += 1e-3 * ((k * 31 % 7) as f64 - 3.0) / 3.0; } // measurement noise
/// let data = Dataset::new("doc", vec!["u".into(), "x".into(), "y".into()], vec![u, x, y])?;
/// let spec = SearchSpec {
///     inputs: vec!["x".into()], n: OrderRange::single(1), p: OrderRange::single(0),
///     ..SearchSpec::new("y", "u")
/// };
/// let found = greedy_search(&data, &spec, Validation::Fraction(0.3), Greedy::default(), &())?;
/// assert_eq!(found.model.term_names(), ["y(k-1)", "u(k-1)", "x(k-1)^2"]);
/// assert!((found.model.theta[2] - 0.4).abs() < 1e-2);
/// # Ok::<(), mmnarx::identify::IdentifyError>(())
/// ```
pub fn greedy_search(
    data: &Dataset,
    spec: &SearchSpec,
    validation: Validation<'_>,
    greedy: Greedy,
    progress: &dyn Progress,
) -> Result<SearchResult, IdentifyError> {
    SearchKind::Greedy(greedy).run(data, spec, validation, progress)
}

/// A leaderboard row and its model (when it could be fitted).
pub(crate) type Scored = (Entry, Option<LocalModel>);

/// The structure search run on every weighting of a fit: the single search's one, or each
/// mode's of a multiple model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SearchKind {
    /// Every `(nk, p, n, l)`: the first `l` terms of `d_f` ([`search`]).
    #[default]
    Exhaustive,
    /// Per `(nk, p, n)`, greedy forward term selection ([`greedy_search`]), one leaderboard row
    /// per order triple.
    Greedy(Greedy),
}

impl SearchKind {
    /// The single search of this kind on `data`: [`search`] or [`greedy_search`] (its settings
    /// checked first), `progress` as they tell it.
    ///
    /// ```
    /// use mmnarx::identify::data::Dataset;
    /// use mmnarx::identify::search::{Greedy, SearchKind, SearchSpec, Validation};
    /// // y(k) = 0.5 y(k-1) + u(k-1): both kinds find it
    /// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
    /// let mut y = vec![0.0; 400];
    /// for k in 1..400 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
    /// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
    /// let spec = SearchSpec::new("y", "u");
    /// for kind in [SearchKind::Exhaustive, SearchKind::Greedy(Greedy::default())] {
    ///     let found = kind.run(&data, &spec, Validation::Fraction(0.3), &())?;
    ///     assert!((found.model.theta[0] - 0.5).abs() < 1e-9, "{}", kind.name());
    /// }
    /// let bad = SearchKind::Greedy(Greedy { max_terms: Some(0), ..Greedy::default() });
    /// assert!(bad.run(&data, &spec, Validation::Fraction(0.3), &()).is_err());
    /// # Ok::<(), mmnarx::identify::IdentifyError>(())
    /// ```
    pub fn run(
        self,
        data: &Dataset,
        spec: &SearchSpec,
        validation: Validation<'_>,
        progress: &dyn Progress,
    ) -> Result<SearchResult, IdentifyError> {
        if let SearchKind::Greedy(greedy) = self {
            greedy.check()?;
        }
        single(data, spec, validation, self, progress)
    }

    /// The kind's name: `"exhaustive"` or `"greedy"`.
    ///
    /// ```
    /// use mmnarx::identify::search::SearchKind;
    /// assert_eq!(SearchKind::Exhaustive.name(), "exhaustive");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            SearchKind::Exhaustive => "exhaustive",
            SearchKind::Greedy(_) => "greedy",
        }
    }

    /// The structures tried: every candidate of `problem`, or its order triples
    /// ([`Problem::orders`]).
    fn candidates(self, problem: &Problem) -> Vec<Structure> {
        match self {
            SearchKind::Exhaustive => problem.structures.clone(),
            SearchKind::Greedy(_) => problem.orders(),
        }
    }

    /// What the search of `weightings` weightings is called in a progress report.
    fn work(self, weightings: usize) -> &'static str {
        match (self, weightings) {
            (SearchKind::Exhaustive, 1) => "structure search",
            (SearchKind::Greedy(_), 1) => "greedy term selection",
            (SearchKind::Exhaustive, _) => "per-mode structure search",
            (SearchKind::Greedy(_), _) => "per-mode greedy term selection",
        }
    }

    /// The largest parameter count a candidate of `problem` can reach:
    /// [`Problem::max_params`], or [`Greedy::max_params`].
    pub(crate) fn max_params(self, problem: &Problem) -> usize {
        match self {
            SearchKind::Exhaustive => problem.max_params(),
            SearchKind::Greedy(greedy) => greedy.max_params(problem),
        }
    }
}

/// The single search ([`search`], [`greedy_search`]): the weighted fit of one weighting of
/// weight 1 on every row.
fn single(
    data: &Dataset,
    spec: &SearchSpec,
    validation: Validation<'_>,
    kind: SearchKind,
    progress: &dyn Progress,
) -> Result<SearchResult, IdentifyError> {
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let split = Split::new(
        &problem,
        &cols,
        data.records(),
        validation,
        problem.max_params(),
    )?;
    let weighted = WeightedFit {
        problem: &problem,
        spec,
        cols: &cols,
        split: &split,
        validation,
        kind,
        joint_nk: false,
    };
    let found = weighted
        .fit(&[Weighting::default()], progress, |_| ())
        .map_err(|e| e.reason)?;
    let (Some(entries), Some(model)) = (
        found.entries.into_iter().next(),
        found.winners.into_iter().next(),
    ) else {
        unreachable!("one leaderboard and one winner per weighting")
    };
    Ok(SearchResult {
        model,
        leaderboard: entries.into_iter().map(|e| e.0).collect(),
        refitted: found.refitted,
    })
}

/// The row weights of one fit of a [`WeightedFit`]: on the training columns (least squares (4)
/// weighted, `θ = (Φᵀ W Φ)⁻¹ Φᵀ W y`) and on the validation columns (κ (5) weighted,
/// [`ScoredErrors`](metrics::ScoredErrors)); `None` is weight 1 on every row.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Weighting<'w> {
    /// One weight per training row.
    pub fit: Option<&'w [f64]>,
    /// One weight per validation row.
    pub val: Option<&'w [f64]>,
}

/// A weighted problem: the candidates of one problem searched once per weighting of the rows
/// (a single search: one weighting of all 1; a multiple model: one per mode, its salience or its
/// cell). Every weighting's Gram matrix is built in one pass over the data; a weighting's
/// candidates are fitted from it and scored by its weighted κ on the validation rows (on its
/// fitting rows when it has no positive weight on the validation rows).
pub(crate) struct WeightedFit<'a> {
    /// The candidates' problem.
    pub problem: &'a Problem,
    /// The search settings.
    pub spec: &'a SearchSpec,
    /// The training columns by signal index.
    pub cols: &'a [&'a [f64]],
    /// Fitting and validation rows.
    pub split: &'a Split<'a>,
    /// Where κ is scored (whether the winners are refitted on the whole record,
    /// [`SearchSpec::refits_whole_record`]).
    pub validation: Validation<'a>,
    /// Exhaustive or greedy.
    pub kind: SearchKind,
    /// One input delay for every weighting: the one of the largest κ summed over their best
    /// candidates of that delay ([`joint_nk`]).
    pub joint_nk: bool,
}

/// What a [`WeightedFit`] found.
pub(crate) struct Fitted<R> {
    /// Every candidate of each weighting, best first ([`leaderboard_order`]).
    pub entries: Vec<Vec<Scored>>,
    /// Each weighting's winner, refitted ([`refit_from_gram`]).
    pub winners: Vec<LocalModel>,
    /// Whether every winner was refitted on the whole record.
    pub refitted: bool,
    /// What the `beside` closure of [`WeightedFit::fit`] returned.
    pub beside: R,
}

/// A weighting of a [`WeightedFit`] with no candidate that could be scored.
#[derive(Debug)]
pub(crate) struct NoWinner {
    /// The weighting (0-based).
    pub weighting: usize,
    /// Why ([`no_winner`]).
    pub reason: IdentifyError,
}

impl<'a> WeightedFit<'a> {
    /// Searches every weighting (steps 1–11 on its weighted Gram matrix and weighted κ; the
    /// terms of `d_f` evaluated once on the record, read by the Gram pass and the refits, and the
    /// output-free regressors once per weighting on its scored rows, [`ScoredRows`]), picks each
    /// weighting's winner (best κ, fewest parameters; of the joint delay with
    /// [`WeightedFit::joint_nk`]) and refits it to the accuracy of QR: from the Gram matrix of
    /// the refit rows, the fitting rows plus the validation tail when the whole record is refitted
    /// ([`SearchSpec::refits_whole_record`]), refined against the data. `beside` runs on the
    /// winners before their refit, beside the refits. `progress` is told the candidates of all
    /// weightings, then ticks once per finished candidate (per order triple with the greedy
    /// search).
    pub(crate) fn fit<R: Send>(
        &self,
        weightings: &[Weighting<'_>],
        progress: &dyn Progress,
        beside: impl FnOnce(&[LocalModel]) -> R + Send,
    ) -> Result<Fitted<R>, NoWinner> {
        let WeightedFit {
            problem,
            spec,
            cols,
            split,
            validation,
            joint_nk,
            ..
        } = *self;
        let n = cols.first().map_or(0, |c| c.len());
        let lag = problem.lag;
        let fit_rows = split.fit_rows.clone();
        let (dict, full) = (&problem.dictionary, &problem.full);
        let columns = Columns {
            dict,
            columns: cols,
        };
        // every term of d_f on the whole record, read by the Gram pass and every refit
        let terms = TermColumns::new(cols, dict);
        // every weighting's weights times the record boundaries' (none in an initial window)
        let fit_masked: Vec<Option<Cow<[f64]>>> = weightings
            .iter()
            .map(|w| split.records.masked(w.fit, lag))
            .collect();
        let val_masked: Vec<Option<Cow<[f64]>>> = weightings
            .iter()
            .map(|w| split.val_records.masked(w.val, lag))
            .collect();
        let fit_weights: Vec<Option<&[f64]>> = fit_masked.iter().map(|w| w.as_deref()).collect();
        // the Gram matrices of the fitting rows and (for the refits on the whole record) of the
        // validation tail, in one pass
        let whole = spec.refits_whole_record(validation);
        let mut parts = vec![fit_rows.clone()];
        if whole {
            parts.push(fit_rows.end..n);
        }
        let mut per_range =
            fit::grams_over(full, columns, &terms, &parts, &fit_weights).into_iter();
        let grams = per_range.next().unwrap_or_default();
        let tail_grams = per_range.next();
        let val_terms = split.val_terms(&terms, dict);
        let val_terms = (val_terms.0.as_ref(), val_terms.1);
        let scored_rows = self.scored_rows(&fit_weights, &val_masked, &terms, val_terms);
        let ranges = ranges(cols);
        let control_rows: Vec<Vec<usize>> = fit_weights
            .iter()
            .map(|w| control_rows(spec.invertible, fit_rows.clone(), *w))
            .collect();
        let qrs: Vec<LazyQr> = fit_weights
            .iter()
            .map(|w| LazyQr::new(full, columns, &terms, fit_rows.clone(), *w))
            .collect();
        let fitting = |m: usize| Fitting {
            problem,
            gram: &grams[m],
            qr: &qrs[m],
            columns,
            ranges: &ranges,
            spec,
            control_rows: &control_rows[m],
        };
        let entries = self.leaderboards(weightings.len(), fitting, &scored_rows, progress);
        if progress.cancelled() {
            return Err(NoWinner {
                weighting: 0,
                reason: IdentifyError::Cancelled,
            });
        }
        let nk = joint_nk.then(|| self::joint_nk(&entries, spec));
        let mut winners = winners(&entries, nk)?;
        let refit_rows = if whole { lag..n } else { fit_rows };
        let summed: Vec<Gram>;
        let refit_grams = match &tail_grams {
            Some(tail) => {
                summed = grams.iter().zip(tail).map(|(a, b)| a.add(b)).collect();
                &summed
            }
            None => &grams,
        };
        let chosen = winners.clone();
        let (beside, kept) = rayon::join(
            || beside(&chosen),
            || {
                let refits = (refit_grams.as_slice(), &fit_weights[..]);
                self.refit(&mut winners, refits, &terms, refit_rows)
            },
        );
        Ok(Fitted {
            entries,
            winners,
            refitted: whole && kept,
            beside,
        })
    }

    /// The scored rows of every weighting ([`ScoredRows`]): its validation rows with the
    /// validation weights `val_weights`, or its fitting rows with the fitting weights
    /// `fit_weights` when it has no positive weight on the validation rows. `terms` are the
    /// terms of `d_f` on the training columns, `val_terms` on the validation columns with the
    /// row of their first row ([`Split::val_terms`]).
    fn scored_rows<'t>(
        &self,
        fit_weights: &[Option<&[f64]>],
        val_weights: &[Option<Cow<[f64]>>],
        terms: &'t TermColumns,
        (val_terms, offset): (&'t TermColumns, usize),
    ) -> Vec<ScoredRows<'t>>
    where
        'a: 't,
    {
        let (problem, split) = (self.problem, self.split);
        let (lag, dict, full) = (problem.lag, &problem.dictionary, &problem.full);
        let fit_rows = &split.fit_rows;
        let fit_cols: Vec<&'a [f64]> = self.cols.iter().map(|c| &c[..fit_rows.end]).collect();
        fit_weights
            .par_iter()
            .zip(val_weights)
            .map(|(w_fit, w_val)| {
                let rows = ScoredRows::new(
                    &split.val_cols,
                    (val_terms, offset),
                    split.val_from,
                    lag,
                    w_val.as_deref(),
                    dict,
                    full,
                );
                if rows.is_empty() {
                    let w_fit = w_fit.map(|w| &w[..fit_rows.end]);
                    ScoredRows::new(
                        &fit_cols,
                        (terms, 0),
                        fit_rows.start,
                        lag,
                        w_fit,
                        dict,
                        full,
                    )
                } else {
                    rows
                }
            })
            .collect()
    }

    /// Every candidate of each of `weightings` weightings fitted by `fitting(m)` (the frame of
    /// weighting `m`) and scored on its `scored_rows`, all in parallel; each weighting's
    /// leaderboard best first ([`leaderboard_order`]). `progress` is told the candidates of all
    /// weightings, then ticks once per finished candidate (per order triple with the greedy
    /// search).
    fn leaderboards<'f>(
        &self,
        weightings: usize,
        fitting: impl Fn(usize) -> Fitting<'f> + Sync,
        scored_rows: &[ScoredRows],
        progress: &dyn Progress,
    ) -> Vec<Vec<Scored>> {
        let (kind, spec) = (self.kind, self.spec);
        let candidates = kind.candidates(self.problem);
        let jobs: Vec<(usize, &Structure)> = (0..weightings)
            .flat_map(|m| candidates.iter().map(move |s| (m, s)))
            .collect();
        progress.expect(jobs.len() as u64, kind.work(weightings));
        let results: Vec<(usize, Vec<Scored>)> = jobs
            .par_iter()
            .map(|&(m, s)| {
                if progress.cancelled() {
                    return (m, Vec::new());
                }
                let fitting = fitting(m);
                let errors = |model: &LocalModel| scored_rows[m].errors(model, spec.error);
                let out = match kind {
                    SearchKind::Exhaustive => vec![fitting.prefix(s, errors)],
                    SearchKind::Greedy(greedy) => fitting.greedy(s, greedy, errors),
                };
                progress.tick();
                (m, out)
            })
            .collect();
        let mut entries: Vec<Vec<Scored>> = vec![Vec::new(); weightings];
        for (m, out) in results {
            entries[m].extend(out);
        }
        for e in &mut entries {
            e.sort_by(|a, b| leaderboard_order(&a.0, &b.0));
        }
        entries
    }

    /// Refits every winner on `rows` from its weighting's Gram matrix of those rows and its
    /// weights (`refits`, [`refit_from_gram`]); `terms` are the terms of `d_f` on the training
    /// columns. Every refit runs (no short cut at the first one refused); returns whether all
    /// were kept.
    fn refit(
        &self,
        winners: &mut [LocalModel],
        (grams, weights): (&[Gram], &[Option<&[f64]>]),
        terms: &TermColumns,
        rows: Rows<usize>,
    ) -> bool {
        let columns = Columns {
            dict: &self.problem.dictionary,
            columns: self.cols,
        };
        let kept: Vec<bool> = winners
            .par_iter_mut()
            .zip(weights.par_iter().zip(grams))
            .map(|(model, (w, gram))| {
                refit_from_gram(model, self.problem, gram, columns, terms, rows.clone(), *w)
            })
            .collect();
        kept.into_iter().all(|ok| ok)
    }
}

/// Each weighting's winner: the first scored candidate of its leaderboard `entries` (of the
/// input delay `nk` when one is given); a weighting without one is an error naming it.
fn winners(entries: &[Vec<Scored>], nk: Option<usize>) -> Result<Vec<LocalModel>, NoWinner> {
    let mut winners = Vec::new();
    for (m, e) in entries.iter().enumerate() {
        let best = e.iter().find_map(|(e, model)| {
            (e.status == Status::Scored && nk.is_none_or(|nk| e.structure.nk == nk))
                .then(|| model.clone())
                .flatten()
        });
        let Some(best) = best else {
            let leaderboard: Vec<Entry> = e.iter().map(|e| e.0.clone()).collect();
            return Err(NoWinner {
                weighting: m,
                reason: no_winner(&leaderboard),
            });
        };
        winners.push(best);
    }
    Ok(winners)
}

/// The input delay with the largest κ summed over the weightings' best scored candidates of that
/// delay (a delay some weighting cannot use scores −∞); the smallest delay on ties.
fn joint_nk(per_weighting: &[Vec<Scored>], spec: &SearchSpec) -> usize {
    let total = |nk: usize| -> f64 {
        per_weighting
            .iter()
            .map(|entries| {
                entries
                    .iter()
                    .find(|(e, _)| e.status == Status::Scored && e.structure.nk == nk)
                    .map_or(f64::NEG_INFINITY, |(e, _)| e.kappa)
            })
            .sum()
    };
    (spec.nk.min..=spec.nk.max)
        .map(|nk| (nk, total(nk)))
        .fold((spec.nk.min, f64::NEG_INFINITY), |best, (nk, k)| {
            if k > best.1 { (nk, k) } else { best }
        })
        .0
}

/// `log2` of the largest sum of squares the least squares admit: a mantissa's worth of
/// headroom (2^53) below the largest `f64`, for the Gram matrix's sums and the factorisations.
const LOG2_LARGEST_SUM: i32 = f64::MAX_EXP - f64::MANTISSA_DIGITS as i32;
/// `log2` of the smallest square of a regressor the least squares admit: a mantissa's worth of
/// headroom above the smallest normal `f64`, below which products lose precision (subnormals).
const LOG2_SMALLEST_SUM: i32 = f64::MIN_EXP - 1 + f64::MANTISSA_DIGITS as i32;
/// `f64::MAX / 2^53 ≈ 2^971 ≈ 2e292` ([`check_magnitudes`]).
pub(crate) const LARGEST_SUM: f64 = f64::MAX / 9007199254740992.0;
/// `f64::MIN_POSITIVE · 2^53 = 2^−969 ≈ 2e−292` ([`check_magnitudes`]).
pub(crate) const SMALLEST_SUM: f64 = f64::MIN_POSITIVE * 9007199254740992.0;

/// Refuses columns whose magnitudes the least squares cannot represent: with `m_s = max |x_s|`
/// of each signal over its `rows` rows, every regressor `Π x_s^{p_s}` of `problem.full` (and
/// the output, the target) bounded by `M = Π m_s^{p_s}` must have `rows · M² ≤ 2^971` (its
/// Gram sums do not overflow) and `M² ≥ 2^−969` (its square is a normal number with full
/// precision); a regressor with an all-zero factor is left to the collinearity check. The
/// column named is the regressor's factor of the most extreme magnitude. Powers of two are
/// compared as exponents, so the check itself cannot overflow.
pub(crate) fn check_magnitudes(problem: &Problem, cols: &[&[f64]]) -> Result<(), IdentifyError> {
    let rows = cols.first().map_or(0, |c| c.len());
    let largest: Vec<f64> = cols
        .iter()
        .map(|c| c.iter().fold(0.0f64, |m, v| m.max(v.abs())))
        .collect();
    let factors_of = |r: &Regressor| -> Vec<(usize, u32)> {
        match *r {
            Regressor::Autoregressive { .. } => vec![(0, 1)],
            Regressor::Term { term, .. } => problem
                .dictionary
                .get(term)
                .map_or_else(Vec::new, |m| m.factors.clone()),
            Regressor::Intercept => Vec::new(),
        }
    };
    let target = (
        vec![(0, 1)],
        format!("output {}(k)", problem.signals[0].name),
    );
    let regressors = problem.full.iter().map(|r| {
        let name = r.name(&problem.signals, &problem.dictionary);
        (factors_of(r), format!("regressor {name}"))
    });
    for (factors, term) in std::iter::once(target).chain(regressors) {
        let scales: Vec<(usize, f64)> = factors
            .iter()
            .filter_map(|&(s, _)| largest.get(s).map(|&m| (s, m)))
            .collect();
        if scales.iter().any(|&(_, m)| m == 0.0) {
            continue;
        }
        let log2_m: f64 = factors
            .iter()
            .zip(&scales)
            .map(|(&(_, p), &(_, m))| f64::from(p) * m.log2())
            .sum();
        let name = |pick: fn(f64, f64) -> bool| {
            let (s, m) = scales
                .iter()
                .copied()
                .reduce(|a, b| if pick(b.1, a.1) { b } else { a })
                .unwrap_or((0, 1.0));
            (problem.signals[s].name.clone(), m)
        };
        if 2.0 * log2_m + (rows.max(1) as f64).log2() > f64::from(LOG2_LARGEST_SUM) {
            let (column, magnitude) = name(|a, b| a > b);
            return Err(IdentifyError::TooLarge {
                column,
                magnitude,
                term,
                rows,
            });
        }
        if 2.0 * log2_m < f64::from(LOG2_SMALLEST_SUM) {
            let (column, magnitude) = name(|a, b| a < b);
            return Err(IdentifyError::TooSmall {
                column,
                magnitude,
                term,
            });
        }
    }
    Ok(())
}

/// Refuses a training record whose output or control never changes: nothing in it tells the
/// control's effect on the output (its least squares would be collinear, every candidate failed).
pub(crate) fn check_varies(problem: &Problem, cols: &[&[f64]]) -> Result<(), IdentifyError> {
    for (role, (signal, col)) in ["output", "control"]
        .into_iter()
        .zip(problem.signals.iter().zip(cols))
    {
        if let Some((&first, rest)) = col.split_first()
            && rest.iter().all(|v| *v == first)
        {
            return Err(IdentifyError::Constant {
                role,
                column: signal.name.clone(),
                value: first,
            });
        }
    }
    Ok(())
}

/// Where a search fits and where it scores: `fit_rows` of the record, and the validation
/// columns `val_cols` scored from row `val_from` on (the rows before are the measured initial
/// condition). With several records ([`Records`]) the rows of each record's initial window are
/// neither fitted nor scored (their weights are multiplied by [`Records::mask`]), and the
/// scoring free runs restart there from the measured rows.
///
/// [`Validation::Fraction`] `f` holds out the last `round(f N)` rows of the records laid end to
/// end: the record the cut falls in gives its head to fitting and its tail to validation, the
/// records after it are validation only, and a validation free run starts at the cut and again
/// at the start of every later record.
#[derive(Debug, Clone)]
pub(crate) struct Split<'a> {
    /// Regression rows of the training record.
    pub(crate) fit_rows: Rows<usize>,
    /// Validation columns by signal index.
    pub(crate) val_cols: Vec<&'a [f64]>,
    /// First scored validation row.
    pub(crate) val_from: usize,
    /// Where the validation columns are rows of the training columns (the tail held out, or the
    /// training record itself): the training row of their first row, so that what was computed
    /// on the training columns serves them too; `None` for a record of their own.
    pub(crate) val_offset: Option<usize>,
    /// The records of the training columns.
    pub(crate) records: Records,
    /// The records of the validation columns (rows counted from their first).
    pub(crate) val_records: Records,
}

impl<'a> Split<'a> {
    /// The split of the training columns `cols` that `validation` asks for; `params` is the
    /// largest parameter count to fit (more fitting rows than that are required); `records` are
    /// those of `cols` (each must be longer than the problem's largest lag).
    /// [`Validation::Data`] records must have the problem's signals.
    pub(crate) fn new(
        problem: &Problem,
        cols: &[&'a [f64]],
        records: &Records,
        validation: Validation<'a>,
        params: usize,
    ) -> Result<Self, IdentifyError> {
        let n = cols.first().map_or(0, |c| c.len());
        let lag = problem.lag;
        check_magnitudes(problem, cols)?;
        check_varies(problem, cols)?;
        let val_data = match validation {
            Validation::Data(v) => Some(v.records()),
            _ => None,
        };
        for r in std::iter::once(records).chain(val_data) {
            if let Some((record, rows)) = r.too_short(lag).filter(|_| r.count() > 1) {
                return Err(IdentifyError::RecordTooShort {
                    record: record.to_owned(),
                    rows,
                    lag,
                });
            }
        }
        let (fit_rows, val_cols, val_from, val_offset, val_records): (
            Rows<usize>,
            Vec<&[f64]>,
            usize,
            _,
            Records,
        ) = match validation {
            Validation::Fraction(f) => {
                if !(f > 0.0 && f < 1.0) {
                    return Err(SpecError::ValidationFraction { fraction: f }.into());
                }
                let n_val = (n as f64 * f).round() as usize;
                let split = n.saturating_sub(n_val);
                // the validation simulation starts `lag` rows before the split, measured there
                let from = split.saturating_sub(lag);
                let vc: Vec<&[f64]> = cols.iter().map(|c| &c[from..]).collect();
                let vr = records.cut(from..n);
                (lag..split, vc, split - from, Some(from), vr)
            }
            Validation::Data(v) => {
                let vc = problem.columns(v)?;
                check_magnitudes(problem, &vc)?;
                (lag..n, vc, lag, None, v.records().clone())
            }
            Validation::InSample => (lag..n, cols.to_vec(), lag, Some(0), records.clone()),
        };
        let fit_len = fit_rows.end.saturating_sub(fit_rows.start);
        if fit_len < params + 1 {
            return Err(IdentifyError::TooFewSamples {
                what: format!("fitting up to {params} parameters after the largest lag {lag}"),
                needed: params + 1 + lag,
                available: fit_rows.end.min(n),
            });
        }
        let val_len = val_cols
            .first()
            .map_or(0, |c| c.len())
            .saturating_sub(val_from);
        if val_len == 0 {
            return Err(IdentifyError::TooFewSamples {
                what: format!("validation after the largest lag {lag}"),
                needed: lag + 1,
                available: val_cols.first().map_or(0, |c| c.len()),
            });
        }
        Ok(Self {
            fit_rows,
            val_cols,
            val_from,
            val_offset,
            records: records.clone(),
            val_records,
        })
    }
}

impl Split<'_> {
    /// The term columns on the validation columns, with the row of their first row: `terms`
    /// (evaluated on the training columns) where the validation columns are rows of those
    /// ([`Split::val_offset`]), else evaluated on them here.
    pub(crate) fn val_terms<'t>(
        &self,
        terms: &'t TermColumns,
        dict: &[Monomial],
    ) -> (Cow<'t, TermColumns>, usize) {
        match self.val_offset {
            Some(offset) => (Cow::Borrowed(terms), offset),
            None => (Cow::Owned(TermColumns::new(&self.val_cols, dict)), 0),
        }
    }
}

/// Refits `model`'s parameters by (weighted) QR on `rows` of the signal columns
/// `columns.columns` and keeps them if the result is still stable; returns whether it did. The
/// terms are the model's own dictionary (`columns.dict` is not read).
pub(crate) fn refit(
    model: &mut LocalModel,
    columns: Columns<'_>,
    rows: Rows<usize>,
    weights: Option<&[f64]>,
) -> bool {
    refit_with(model, columns, &TermColumns::default(), rows, weights)
}

/// [`refit`] reading the dictionary terms held in `terms` (evaluated on `columns.columns`,
/// shared by several refits on the same record) instead of evaluating them again.
pub(crate) fn refit_with(
    model: &mut LocalModel,
    columns: Columns<'_>,
    terms: &TermColumns,
    rows: Rows<usize>,
    weights: Option<&[f64]>,
) -> bool {
    let regs = model.regressors();
    // the model's regressors index its own dictionary (a greedy model's is not a prefix of d_f)
    let columns = Columns {
        dict: &model.dictionary,
        columns: columns.columns,
    };
    keep_if_stable(
        model,
        fit::qr_fit_with(&regs, columns, terms, rows, weights),
    )
}

/// [`refit_with`] given `gram`, the Gram matrix of `problem.full` on `rows` with `weights` (the
/// search's, or a mode's in the multiple-model fit): the model's block of it solved and refined
/// against the data ([`fit::refined_fit`]) when well conditioned, else the same QR fit. The
/// parameters agree with [`refit_with`]'s to rounding.
pub(crate) fn refit_from_gram(
    model: &mut LocalModel,
    problem: &Problem,
    gram: &Gram,
    columns: Columns<'_>,
    terms: &TermColumns,
    rows: Rows<usize>,
    weights: Option<&[f64]>,
) -> bool {
    // the model's terms as positions in d_f (a greedy model's are not a prefix)
    let subset = model
        .dictionary
        .iter()
        .map(|m| problem.dictionary.iter().position(|d| d == m))
        .collect::<Option<Vec<usize>>>()
        .and_then(|t| problem.subset_with(&model.structure, &t));
    let Some(subset) = subset else {
        return refit_with(model, columns, terms, rows, weights);
    };
    let regs = model.regressors();
    let columns = Columns {
        dict: &model.dictionary,
        columns: columns.columns,
    };
    let sol = fit::refined_fit(&regs, columns, terms, rows, weights, gram, &subset);
    keep_if_stable(model, sol)
}

/// Keeps the parameters of `sol` in `model` if it is a solution and the model stays stable with
/// them; returns whether it did.
fn keep_if_stable(model: &mut LocalModel, sol: Result<fit::Solution, FitError>) -> bool {
    let Ok(sol) = sol else {
        return false;
    };
    let candidate = LocalModel {
        theta: sol.theta,
        ..model.clone()
    };
    let eta = candidate.eta();
    if eta == f64::NEG_INFINITY {
        return false;
    }
    model.indices.eta = eta;
    model.theta = candidate.theta;
    true
}

/// Fitting and scoring candidates of one problem from one Gram matrix: the frame of every
/// weighting of a weighted fit (the single search's one, or a mode's), with that weighting's
/// Gram matrix and QR factor. Only the error function, passed to each call, differs: the
/// weighting's scored rows.
#[derive(Debug, Clone)]
pub(crate) struct Fitting<'a> {
    /// The candidates' problem.
    pub(crate) problem: &'a Problem,
    /// The Gram matrix of [`Problem::full`] on the fitting rows (with the fit's weights).
    pub(crate) gram: &'a Gram,
    /// The QR factor of [`Problem::full`] on the same rows with the same weights, for the
    /// candidates too ill-conditioned for the Gram route.
    pub(crate) qr: &'a LazyQr<'a>,
    /// The dictionary and the signal columns (the invertibility check reads them).
    pub(crate) columns: Columns<'a>,
    /// Training ranges of the signals, stored in the models.
    pub(crate) ranges: &'a [Range],
    /// κ weights, error kind and the invertibility check.
    pub(crate) spec: &'a SearchSpec,
    /// The rows whose operating points the invertibility check reads ([`control_rows`]; at or
    /// after every candidate's largest lag), empty when [`SearchSpec::invertible`] is off.
    pub(crate) control_rows: &'a [usize],
}

impl Fitting<'_> {
    /// Fits and scores the paper's candidate `s` (the first `l` terms of `d_f`), its errors
    /// from `errors`.
    pub(crate) fn prefix(
        &self,
        s: &Structure,
        errors: impl Fn(&LocalModel) -> ErrorIndices,
    ) -> Scored {
        self.evaluate(s, &self.problem.prefix(s), false, errors)
    }

    /// The forward selection of [`greedy_search`] for the orders `s` (its `l` is ignored), every
    /// candidate scored by `errors`: the final model's row, or every first-step row when no
    /// candidate could be scored.
    pub(crate) fn greedy(
        &self,
        s: &Structure,
        greedy: Greedy,
        errors: impl Fn(&LocalModel) -> ErrorIndices + Sync,
    ) -> Vec<Scored> {
        let size = self.problem.dictionary.len();
        let max = greedy.max_terms.unwrap_or(size).min(size);
        let mut chosen: Vec<usize> = Vec::new();
        let mut best: Option<Scored> = None;
        let mut first_step = Vec::new();
        while chosen.len() < max {
            let mut step: Vec<(Vec<usize>, Scored)> = (0..size)
                .into_par_iter()
                .filter(|t| !chosen.contains(t))
                .map(|t| {
                    let mut terms = chosen.clone();
                    terms.push(t);
                    terms.sort_unstable();
                    let out = self.evaluate(s, &terms, true, &errors);
                    (terms, out)
                })
                .collect();
            step.sort_by(|a, b| leaderboard_order(&(a.1).0, &(b.1).0));
            let scored = step
                .first()
                .is_some_and(|(_, (e, m))| e.status == Status::Scored && m.is_some());
            if !scored {
                if chosen.is_empty() {
                    first_step = step.into_iter().map(|(_, out)| out).collect();
                }
                break;
            }
            let Some((terms, out)) = step.into_iter().next() else {
                break;
            };
            chosen = terms;
            let current = best.as_ref().map_or(f64::NEG_INFINITY, |b| b.0.kappa);
            if best.is_none() || out.0.kappa > current + greedy.min_gain * current.abs() {
                best = Some(out);
            }
        }
        match best {
            Some(b) => vec![b],
            None => first_step,
        }
    }

    /// Fits and scores orders `s` with the dictionary terms `terms`, naming the terms in
    /// [`Entry::terms`] if `named`.
    fn evaluate(
        &self,
        s: &Structure,
        terms: &[usize],
        named: bool,
        errors: impl Fn(&LocalModel) -> ErrorIndices,
    ) -> Scored {
        let names = named.then(|| {
            terms
                .iter()
                .filter_map(|&t| self.problem.dictionary.get(t))
                .map(|m| m.name(&self.problem.signals, s.nk))
                .collect()
        });
        let Fitting {
            problem,
            gram,
            qr,
            columns,
            ranges,
            spec,
            control_rows,
        } = *self;
        let params = s.regressors_with(&problem.dictionary, terms).len();
        let mut entry = Entry {
            structure: Structure {
                l: terms.len(),
                ..*s
            },
            params,
            kappa: f64::NEG_INFINITY,
            j: f64::NAN,
            e_m: f64::NAN,
            eta: f64::NAN,
            status: Status::Scored,
            terms: names,
        };
        match problem.fit_with(s, terms, gram, qr) {
            Err(e) => {
                entry.status = match e {
                    CandidateError::Collinear { term } => Status::Collinear(term),
                    CandidateError::TooFewRows { rows, params } => {
                        Status::TooFewRows { rows, params }
                    }
                    CandidateError::NotACandidate { .. } => {
                        unreachable!("a search fits only its own candidates: {e}")
                    }
                };
                (entry, None)
            }
            Ok(theta) => {
                let mut model = problem.model_with(*s, terms, theta, ranges.to_vec());
                if spec.invertible {
                    let lag = model.max_lag();
                    let at = control_rows.iter().copied().filter(|&k| k >= lag);
                    if let Some(k) = model.first_row_not_invertible(columns.columns, at) {
                        let zeros = model.control_zero_moduli(columns.columns, k);
                        let zero = zeros.into_iter().fold(0.0, f64::max);
                        entry.status = Status::NotInvertible(zero);
                        return (entry, None);
                    }
                }
                entry.status = score(&mut model, spec.kappa, spec.error, errors);
                entry.kappa = model.indices.kappa;
                entry.j = model.indices.j;
                entry.e_m = model.indices.e_m;
                entry.eta = model.indices.eta;
                (entry, Some(model))
            }
        }
    }
}

/// The rows the invertibility check of a search ([`SearchSpec::invertible`]) reads: the
/// `operating_rows` of `rows` by `weights` (every row of weight 1 without weights); none if
/// `invertible` is off. The same for every candidate, so found once per search (or mode).
pub(crate) fn control_rows(
    invertible: bool,
    rows: Rows<usize>,
    weights: Option<&[f64]>,
) -> Vec<usize> {
    if !invertible {
        return Vec::new();
    }
    operating_rows(rows, |k| weights.map_or(Some(1.0), |w| w.get(k).copied()))
}

/// The operating points a model's invertibility is judged at: the rows `k` of `rows` whose
/// weight `weight(k)` is at least one half (the rows the model is fitted for), every
/// `⌊count / 64⌋`-th of them (at least every one), so about 64 rows spread evenly over them.
pub(crate) fn operating_rows(
    rows: Rows<usize>,
    weight: impl Fn(usize) -> Option<f64>,
) -> Vec<usize> {
    let inside: Vec<usize> = rows
        .filter(|&k| weight(k).is_some_and(|v| v >= 0.5))
        .collect();
    let step = (inside.len() / 64).max(1);
    inside.into_iter().step_by(step).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::regressors::Regressor;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// Random multi-level input: a new level every 1..8 samples.
    fn levels(rng: &mut Xoshiro256PlusPlus, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let v = rng.random_range(lo..hi);
            let hold = rng.random_range(1..8);
            out.extend(std::iter::repeat_n(v, hold));
        }
        out.truncate(n);
        out
    }

    /// Simulates `model` driven by `u, x` from zero initial outputs, plus noise of std `sigma`.
    fn generate(model: &LocalModel, u: &[f64], x: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
        let n = u.len();
        let zeros = vec![0.0; n];
        let cols: Vec<&[f64]> = vec![&zeros, u, x];
        let mut y = model.simulate(&cols, model.max_lag());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for v in &mut y {
            // uniform noise with the given std
            *v += sigma * 3f64.sqrt() * rng.random_range(-1.0..1.0);
        }
        y
    }

    fn two_input_problem(smax: u32) -> Problem {
        let spec = SearchSpec {
            inputs: vec!["x".into()],
            smax,
            nk: OrderRange::new(0, 2).unwrap(),
            p: OrderRange::new(0, 2).unwrap(),
            intercept: true, // the intercept column then exists for the candidates that use it
            ..SearchSpec::new("y", "u")
        };
        Problem::new(&spec).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        /// Noise-free data from random stable control-affine models: θ recovered to 1e-8.
        #[test]
        fn theta_recovered_from_noise_free_data(
            seed in 0u64..1_000_000,
            n in 1usize..=3,
            p in 0usize..=2,
            l in 1usize..=4,
            nk in 0usize..=2,
            intercept in any::<bool>(),
        ) {
            let p = p.max(n - 1);
            let problem = two_input_problem(2); // u, x, u·x, x²
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let structure = Structure { n, p, nk, l, intercept };
            // stable AR part from random real poles in (−0.8, 0.8)
            let poles: Vec<f64> = (0..n).map(|_| rng.random_range(-0.8..0.8)).collect();
            let mut poly = vec![1.0]; // monic, highest power first
            for pole in &poles {
                let mut next = vec![0.0; poly.len() + 1];
                for (i, c) in poly.iter().enumerate() {
                    next[i] += c;
                    next[i + 1] -= c * pole;
                }
                poly = next;
            }
            let regs = structure.regressors(&problem.dictionary);
            let mut theta: Vec<f64> = regs.iter().map(|_| rng.random_range(-0.5..0.5)).collect();
            for (i, r) in regs.iter().enumerate() {
                if let Regressor::Autoregressive { lag } = r {
                    theta[i] = -poly[*lag];
                }
            }
            let truth = problem.model_with(structure, &problem.prefix(&structure), theta.clone(), vec![]);
            let u = levels(&mut rng, 600, -1.0, 1.0);
            let x = levels(&mut rng, 600, 0.5, 1.5);
            let y = generate(&truth, &u, &x, 0.0, seed);
            let cols: Vec<&[f64]> = vec![&y, &u, &x];
            let data = Columns { dict: &problem.dictionary, columns: &cols };
            let rows = problem.lag..600;
            let gram = fit::grams(&problem.full, data, rows.clone(), &[None]).remove(0);
            let terms = TermColumns::default();
            let lazy = LazyQr::new(&problem.full, data, &terms, rows.clone(), None);
            let est = problem.fit_with(&structure, &problem.prefix(&structure), &gram, &lazy).unwrap();
            let qr = fit::qr_fit(&regs, data, rows, None).unwrap().theta;
            // the candidate from the factor of the full set, as from its own QR
            let subset = problem.subset_with(&structure, &problem.prefix(&structure)).unwrap();
            let from_full = lazy.get().solve(&subset).unwrap().theta;
            for i in 0..theta.len() {
                prop_assert!((qr[i] - theta[i]).abs() < 1e-8, "QR θ{i}: {} vs {}", qr[i], theta[i]);
                prop_assert!((from_full[i] - qr[i]).abs() < 1e-9, "full-set QR θ{i}");
                prop_assert!((est[i] - theta[i]).abs() < 1e-6, "Gram θ{i}: {} vs {}", est[i], theta[i]);
            }
        }
    }

    fn noisy_record(seed: u64, samples: usize) -> (Dataset, LocalModel) {
        // y(k) = 1.2 y(k-1) − 0.5 y(k-2) + 0.8 u(k-1) + 0.3 x(k-1) + 0.4 u(k-1)·x(k-1) + noise
        let problem = two_input_problem(2);
        let structure = Structure {
            n: 2,
            p: 1,
            nk: 1,
            l: 3,
            intercept: false,
        };
        let mut theta = vec![1.2, -0.5, 0.8, 0.3, 0.4, 0.0, 0.0, 0.0];
        theta.truncate(structure.regressors(&problem.dictionary).len());
        let truth = problem.model_with(structure, &problem.prefix(&structure), theta, vec![]);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let u = levels(&mut rng, samples, -1.0, 1.0);
        let x = levels(&mut rng, samples, -1.0, 1.0);
        let y = generate(&truth, &u, &x, 0.01, seed + 1);
        let data = Dataset::new(
            "synthetic",
            vec!["u".into(), "x".into(), "y".into()],
            vec![u, x, y],
        )
        .unwrap();
        (data, truth)
    }

    #[test]
    fn search_picks_the_true_orders_on_noisy_data() {
        // The true model has p = 1 but its b_1 terms are zero except via the AR part, so ask for
        // the structure the data can identify: n = 2 and the first 3 terms at lag 1 (p = 0).
        let (data, _) = noisy_record(11, 4000);
        let spec = SearchSpec {
            inputs: vec!["x".into()],
            n: OrderRange::new(1, 3).unwrap(),
            p: OrderRange::new(0, 2).unwrap(),
            order_rule: false,
            kappa: KappaWeights {
                k1: 1.0,
                k2: 0.0,
                k3: 0.0,
            },
            ..SearchSpec::new("y", "u")
        };
        let found = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap();
        let s = found.model.structure;
        assert_eq!(
            (s.n, s.p, s.nk, s.l),
            (2, 0, 1, 3),
            "{:?}",
            found.leaderboard[0]
        );
        let want = [1.2, -0.5, 0.8, 0.3, 0.4];
        for (t, w) in found.model.theta.iter().zip(want) {
            assert!((t - w).abs() < 0.02, "{t} vs {w}");
        }
        assert!(found.refitted);
        // every candidate has a leaderboard row, and the winner is first
        assert_eq!(found.leaderboard.len(), spec_candidates(&spec));
        assert_eq!(found.leaderboard[0].structure, s);
    }

    fn spec_candidates(spec: &SearchSpec) -> usize {
        Problem::new(spec).unwrap().structures.len()
    }

    /// `y(k) = 0.6 y(k−1) + 0.5 u(k−1) + 0.3 x(k−1)³ + noise`: with `u, x, s_max 3` the terms
    /// `u` and `x³` are the 1st and 6th of `d_f = u, x, u·x, x², u·x², x³`, not a prefix.
    fn sparse_record(seed: u64, samples: usize) -> (Dataset, SearchSpec) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let u = levels(&mut rng, samples, -1.0, 1.0);
        let x = levels(&mut rng, samples, -1.0, 1.0);
        let mut y = vec![0.0; samples];
        for k in 1..samples {
            y[k] = 0.6 * y[k - 1] + 0.5 * u[k - 1] + 0.3 * x[k - 1].powi(3);
        }
        for v in &mut y {
            *v += 0.002 * rng.random_range(-1.0..1.0);
        }
        let data = Dataset::new(
            "sparse",
            vec!["u".into(), "x".into(), "y".into()],
            vec![u, x, y],
        )
        .unwrap();
        let spec = SearchSpec {
            inputs: vec!["x".into()],
            smax: 3,
            n: OrderRange::new(1, 2).unwrap(),
            p: OrderRange::new(0, 1).unwrap(),
            kappa: KappaWeights {
                k1: 1.0,
                k2: 1.0,
                k3: 0.0,
            },
            ..SearchSpec::new("y", "u")
        };
        (data, spec)
    }

    #[test]
    fn greedy_recovers_a_sparse_model_that_is_not_a_prefix() {
        let (data, spec) = sparse_record(21, 3000);
        let greedy = greedy_search(
            &data,
            &spec,
            Validation::Fraction(0.3),
            Greedy::default(),
            &(),
        )
        .unwrap();
        let m = &greedy.model;
        assert_eq!(
            m.term_names(),
            ["y(k-1)", "u(k-1)", "x(k-1)^3"],
            "{:?}",
            greedy.leaderboard[0]
        );
        for (t, w) in m.theta.iter().zip([0.6, 0.5, 0.3]) {
            assert!((t - w).abs() < 2e-3, "{t} vs {w}");
        }
        let top = &greedy.leaderboard[0];
        assert_eq!(
            top.terms.as_deref(),
            Some(&["u(k-1)".to_owned(), "x(k-1)^3".to_owned()][..])
        );
        // one row per (nk, p, n) with p ≥ n − 1: (1, 0), (1, 1), (2, 1)
        assert_eq!(greedy.leaderboard.len(), 3);
        assert!(m.validate().is_ok());
        // the prefix search needs all six terms to reach x³, and fits more parameters for a
        // κ that is no better
        let exhaustive = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap();
        let e = &exhaustive.leaderboard[0];
        assert_eq!(e.structure.l, 6, "{e:?}");
        assert!(e.params > top.params, "{} vs {}", e.params, top.params);
        assert!(top.kappa >= e.kappa, "{} vs {}", top.kappa, e.kappa);
    }

    #[test]
    fn greedy_kappa_is_the_kappa_of_scoring_the_model_independently() {
        let (data, spec) = sparse_record(4, 1500);
        // keep the winner fitted on the training rows, the parameters κ was scored with
        let spec = SearchSpec {
            refit: false,
            ..spec
        };
        let found = greedy_search(
            &data,
            &spec,
            Validation::Fraction(0.3),
            Greedy::default(),
            &(),
        )
        .unwrap();
        let mut model = found.model.clone();
        let cols = model.columns(&data).unwrap();
        // the split of `Split::new`, recomputed: the last 30 % scored, after `lag` warm-up rows
        let lag = Problem::new(&spec).unwrap().lag;
        let split = data.len() - (data.len() as f64 * 0.3).round() as usize;
        let val: Vec<&[f64]> = cols.iter().map(|c| &c[split - lag..]).collect();
        let status = score(&mut model, spec.kappa, spec.error, |m| {
            model_errors(m, &val, lag, spec.error).into()
        });
        assert_eq!(status, Status::Scored);
        let want = found.leaderboard[0].kappa;
        assert!(
            (model.indices.kappa - want).abs() < 1e-9 * want.abs(),
            "{} vs {want}",
            model.indices.kappa
        );
        // and an independent QR fit of the chosen regressors on the training rows gives θ
        let regs = model.regressors();
        let data_cols = Columns {
            dict: &model.dictionary,
            columns: &cols,
        };
        let qr = fit::qr_fit(&regs, data_cols, lag..split, None)
            .unwrap()
            .theta;
        for (a, b) in qr.iter().zip(&found.model.theta) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    fn limit(max_terms: Option<usize>) -> Greedy {
        Greedy {
            max_terms,
            ..Greedy::default()
        }
    }

    #[test]
    fn greedy_term_limit_and_failures_are_reported() {
        let (data, spec) = sparse_record(8, 1500);
        let one =
            greedy_search(&data, &spec, Validation::Fraction(0.3), limit(Some(1)), &()).unwrap();
        assert_eq!(one.model.structure.l, 1);
        assert!(matches!(
            greedy_search(&data, &spec, Validation::Fraction(0.3), limit(Some(0)), &()),
            Err(IdentifyError::Spec(SpecError::ZeroTermLimit))
        ));
        // the unstable record of `unstable_candidates_never_win`: every first step is unstable
        let (data, spec) = unstable_record();
        let err = greedy_search(
            &data,
            &spec,
            Validation::Fraction(0.3),
            Greedy::default(),
            &(),
        )
        .unwrap_err();
        assert!(
            matches!(err, IdentifyError::AllUnstable { candidates: 1 }),
            "{err}"
        );
    }

    #[test]
    fn free_run_and_one_step_agree_on_the_first_step() {
        let (data, truth) = noisy_record(5, 300);
        let cols = truth.columns(&data).unwrap();
        let start = truth.max_lag();
        let sim = truth.simulate(&cols, start);
        let pred = truth.predict(&cols);
        // the same sum in another order: equal to rounding
        assert!((sim[start] - pred[start]).abs() < 1e-14 * pred[start].abs().max(1.0));
        assert_ne!(sim[start + 5], pred[start + 5]);
        // rows before the start are the measured initial condition
        assert_eq!(&sim[..start], &cols[0][..start]);
    }

    /// y(k) = 1.05 y(k-1) + u(k-1) driven by multi-level u, and the first-order spec (n = 1,
    /// p = 0): every candidate fitted to it is unstable.
    fn unstable_record() -> (Dataset, SearchSpec) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let u = levels(&mut rng, 200, -1.0, 1.0);
        let mut y = vec![0.0; 200];
        for k in 1..200 {
            y[k] = 1.05 * y[k - 1] + u[k - 1];
        }
        let data = Dataset::new("unstable", vec!["u".into(), "y".into()], vec![u, y]).unwrap();
        let spec = SearchSpec {
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        (data, spec)
    }

    #[test]
    fn unstable_candidates_never_win() {
        // An integrator-like record: y(k) = y(k-1) + u(k-1) drifts; every fit has a root ≥ 1
        // or near it. Force instability with data from an unstable system.
        let (data, spec) = unstable_record();
        let err = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap_err();
        assert!(
            matches!(err, IdentifyError::AllUnstable { candidates: 1 }),
            "{err}"
        );
    }

    /// A candidate whose regressors are collinear in Gram form but not for QR (`v = u + 1e-7
    /// noise`) is fitted from the factor of the full set, as a QR of its own columns, and
    /// scored by the search.
    #[test]
    fn gram_refused_candidates_are_fitted_by_the_full_set_qr() {
        let n = 2000;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let v: Vec<f64> = u
            .iter()
            .map(|a| a + 1e-7 * rng.random_range(-1.0..1.0))
            .collect();
        let mut y = vec![0.0; n];
        for k in 1..n {
            y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.3 * v[k - 1] + 1e-3 * rng.random_range(-1.0..1.0);
        }
        let data = Dataset::new(
            "near-collinear",
            vec!["u".into(), "v".into(), "y".into()],
            vec![u, v, y],
        )
        .unwrap();
        let spec = SearchSpec {
            inputs: vec!["v".into()],
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        let problem = Problem::new(&spec).unwrap();
        let cols = problem.columns(&data).unwrap();
        let data_cols = Columns {
            dict: &problem.dictionary,
            columns: &cols,
        };
        let rows = problem.lag..n;
        let gram = fit::grams(&problem.full, data_cols, rows.clone(), &[None]).remove(0);
        let both = *problem.structures.iter().max_by_key(|s| s.l).unwrap();
        let subset = problem.subset_with(&both, &problem.prefix(&both)).unwrap();
        assert!(matches!(
            fit::solve_gram(&gram, &subset),
            Err(FitError::Collinear { .. })
        ));
        let terms = TermColumns::new(&cols, &problem.dictionary);
        let lazy = LazyQr::new(&problem.full, data_cols, &terms, rows.clone(), None);
        let theta = problem
            .fit_with(&both, &problem.prefix(&both), &gram, &lazy)
            .unwrap();
        let regs = both.regressors(&problem.dictionary);
        let own = fit::qr_fit(&regs, data_cols, rows, None).unwrap().theta;
        for (a, b) in theta.iter().zip(&own) {
            assert!((a - b).abs() < 1e-6 * b.abs().max(1.0), "{a} vs {b}");
        }
        let found = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap();
        let row = found
            .leaderboard
            .iter()
            .find(|e| e.structure == both)
            .unwrap();
        assert_eq!(row.status, Status::Scored);
    }

    #[test]
    fn collinear_regressors_are_reported_and_a_constant_control_named() {
        // u(k) = 2 y(k): the regressors y(k−1) and u(k−1) of every candidate are collinear
        let y: Vec<f64> = (0..100).map(|k| (k as f64 * 0.3).sin()).collect();
        let u: Vec<f64> = y.iter().map(|v| 2.0 * v).collect();
        let data = Dataset::new(
            "collinear",
            vec!["u".into(), "y".into()],
            vec![u, y.clone()],
        )
        .unwrap();
        let spec = SearchSpec {
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        let err = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("collinear") && text.contains('1'), "{text}");
        // a constant control is named before any candidate is fitted
        let data = Dataset::new(
            "const",
            vec!["u".into(), "y".into()],
            vec![vec![2.0; 100], y],
        )
        .unwrap();
        let err = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap_err();
        assert!(
            matches!(
                err,
                IdentifyError::Constant {
                    role: "control",
                    value: 2.0,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn invalid_specs_are_clear_errors() {
        let mut spec = SearchSpec::new("y", "u");
        spec.n = OrderRange { min: 0, max: 2 };
        assert!(
            Problem::new(&spec)
                .unwrap_err()
                .to_string()
                .contains("n must be")
        );
        assert!(OrderRange::parse("a..2").is_err());
        let spec = SearchSpec {
            n: OrderRange::single(3),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        assert!(
            Problem::new(&spec)
                .unwrap_err()
                .to_string()
                .contains("p ≥ n − 1")
        );
        assert!(Problem::new(&SearchSpec::new("y", "y")).is_err());
    }

    #[test]
    fn too_few_samples_is_a_clear_error() {
        let data = Dataset::new(
            "tiny",
            vec!["u".into(), "y".into()],
            vec![vec![1.0, 2.0, 3.0, 4.0], vec![0.0, 1.0, 0.5, 0.2]],
        )
        .unwrap();
        let err = search(
            &data,
            &SearchSpec::new("y", "u"),
            Validation::Fraction(0.3),
            &(),
        )
        .unwrap_err();
        assert!(matches!(err, IdentifyError::TooFewSamples { .. }), "{err}");
    }

    /// `y(k-1)` and `u(k-1)` (`d_f` is u alone) fitted on one row: too few for two parameters;
    /// orders outside the problem's candidates are refused by name.
    #[test]
    fn fit_with_names_too_few_rows_and_foreign_structures() {
        let spec = SearchSpec {
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        let problem = Problem::new(&spec).unwrap();
        let (y, u) = (vec![0.0, 1.0, -1.0], vec![1.0, -1.0, 2.0]);
        let cols: Vec<&[f64]> = vec![&y, &u];
        let columns = Columns {
            dict: &problem.dictionary,
            columns: &cols,
        };
        let rows = problem.lag..2;
        let gram = fit::grams(&problem.full, columns, rows.clone(), &[None]).remove(0);
        let terms = TermColumns::new(&cols, &problem.dictionary);
        let qr = LazyQr::new(&problem.full, columns, &terms, rows, None);
        let s = Structure {
            n: 1,
            p: 0,
            nk: 1,
            l: 1,
            intercept: false,
        };
        assert_eq!(
            problem.fit_with(&s, &[0], &gram, &qr),
            Err(CandidateError::TooFewRows { rows: 1, params: 2 })
        );
        let other = Structure { n: 2, ..s };
        assert!(matches!(
            problem.fit_with(&other, &[0], &gram, &qr),
            Err(CandidateError::NotACandidate { .. })
        ));
    }

    /// n 1..2, p 0..1, inputs y, s_max 3: `d_f` = u, u·y, y², u·y², y³ (affine in u, the bare
    /// output left to the autoregressive part), so the largest candidate has n = 2 and the five
    /// terms at two lags.
    #[test]
    fn greedy_max_params_counts_the_largest_candidate() {
        let spec = SearchSpec {
            inputs: vec!["y".into()],
            smax: 3,
            n: OrderRange::new(1, 2).unwrap(),
            p: OrderRange::new(0, 1).unwrap(),
            ..SearchSpec::new("y", "u")
        };
        let problem = Problem::new(&spec).unwrap();
        assert_eq!(problem.dictionary.len(), 5);
        assert_eq!(problem.max_params(), 2 + 2 * 5);
        assert_eq!(Greedy::default().max_params(&problem), 2 + 2 * 5);
        let two = Greedy {
            max_terms: Some(2),
            ..Greedy::default()
        };
        assert_eq!(two.max_params(&problem), 2 + 2 * 2);
        assert_eq!(SearchKind::Greedy(two).max_params(&problem), 2 + 2 * 2);
    }

    /// y of order 1e160 overflows the sums of three rows (y² · 3 > 2^971), u of order 1e-200
    /// underflows (u² < 2^−969); order-1 columns pass.
    #[test]
    fn check_magnitudes_names_the_column_out_of_range() {
        let problem = Problem::new(&SearchSpec::new("y", "u")).unwrap();
        let (y, u) = (vec![1e160, -2e160, 3e160], vec![1.0, 2.0, 3.0]);
        let e = check_magnitudes(&problem, &[&y, &u]).unwrap_err();
        assert!(
            matches!(e, IdentifyError::TooLarge { ref column, rows: 3, .. } if column == "y"),
            "{e}"
        );
        let tiny: Vec<f64> = u.iter().map(|v| v * 1e-200).collect();
        let e = check_magnitudes(&problem, &[&u, &tiny]).unwrap_err();
        assert!(
            matches!(e, IdentifyError::TooSmall { ref column, .. } if column == "u"),
            "{e}"
        );
        assert!(check_magnitudes(&problem, &[&u, &u]).is_ok());
    }

    /// Every row without weights, the rows of weight ≥ ½ with them, every 100th of 6400 rows
    /// (64 of them), none when the check is off.
    #[test]
    fn control_rows_are_about_64_rows_of_weight_at_least_a_half() {
        assert_eq!(control_rows(true, 10..14, None), [10, 11, 12, 13]);
        let w = [0.0, 1.0, 0.4, 0.5, 1.0];
        assert_eq!(control_rows(true, 0..5, Some(&w)), [1, 3, 4]);
        let many = control_rows(true, 0..6400, None);
        assert_eq!(many.len(), 64);
        assert_eq!((many[0], many[1], many[63]), (0, 100, 6300));
        assert!(control_rows(false, 0..5, None).is_empty());
    }

    /// `y(k) = 0.5 y(k-1) + 0.1 u(k-1) + 0.4 x(k-1)²` with `d_f` = u, x, u·x, x²: the prefix
    /// of all four terms is scored with 5 parameters, and the greedy path keeps u and x² with
    /// x²'s coefficient near 0.4.
    #[test]
    fn fitting_scores_the_prefix_and_greedy_finds_the_true_terms() {
        let u: Vec<f64> = (0..300)
            .map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0)
            .collect();
        let x: Vec<f64> = (0..300)
            .map(|k| ((k * 104_729 % 11) as f64 - 5.0) / 5.0)
            .collect();
        let mut y = vec![0.0; 300];
        for k in 1..300 {
            y[k] = 0.5 * y[k - 1] + 0.4 * x[k - 1] * x[k - 1] + 0.1 * u[k - 1];
        }
        // measurement noise
        for (k, v) in y.iter_mut().enumerate() {
            *v += 1e-3 * ((k * 31 % 7) as f64 - 3.0) / 3.0;
        }
        let names = vec!["u".into(), "x".into(), "y".into()];
        let data = Dataset::new("doc", names, vec![u, x, y]).unwrap();
        let spec = SearchSpec {
            inputs: vec!["x".into()],
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        let problem = Problem::new(&spec).unwrap();
        let cols = problem.columns(&data).unwrap();
        let columns = Columns {
            dict: &problem.dictionary,
            columns: &cols,
        };
        let rows = problem.lag..300;
        let gram = fit::grams(&problem.full, columns, rows.clone(), &[None]).remove(0);
        let terms = TermColumns::new(&cols, &problem.dictionary);
        let qr = LazyQr::new(&problem.full, columns, &terms, rows.clone(), None);
        let ranges = ranges(&cols);
        let control_rows = control_rows(spec.invertible, rows, None);
        let fitting = Fitting {
            problem: &problem,
            gram: &gram,
            qr: &qr,
            columns,
            ranges: &ranges,
            spec: &spec,
            control_rows: &control_rows,
        };
        let errors = |m: &LocalModel| model_errors(m, &cols, 1, spec.error).into();
        let orders = problem.orders()[0];
        let (entry, _) = fitting.prefix(&orders, errors);
        assert_eq!((entry.status, entry.params), (Status::Scored, 5));
        let path = fitting.greedy(&orders, Greedy::default(), errors);
        let (entry, model) = &path[0];
        let chosen = ["u(k-1)".to_owned(), "x(k-1)^2".to_owned()];
        assert_eq!(entry.terms.as_deref(), Some(&chosen[..]));
        assert!((model.as_ref().unwrap().theta[2] - 0.4).abs() < 1e-2);
    }
}
