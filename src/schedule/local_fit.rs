//! Per-mode local models (method.md §4, last paragraph): one structure search per mode of the
//! partition, every mode's Gram matrix built in **one** pass over the data ([`fit::grams`] with
//! one weight vector per mode), then the winners mixed into a [`MultiModel`].
//!
//! * `--local hard`: mode `m` is fitted on the rows whose schedule lies in its cell (weights 0/1,
//!   [`Partition::mode_of`]); `--local weighted`: on all rows, weighted by its normalised
//!   salience (7) (weighted least squares, as local linear model trees do). The CLI default is
//!   `weighted`: on the Cascaded Tanks validation tail it gave the lower mixed free-run error
//!   (see `tests/cascaded_tanks.rs`).
//! * Per-mode κ (5) is scored on the validation rows with the same weights: with free-run errors
//!   ([`ErrorKind::Simulation`](crate::identify::model::ErrorKind::Simulation)) the local model
//!   alone is simulated on each contiguous run of validation rows where the mode's weight is
//!   positive, re-initialised from the measured outputs just before the run; with one-step
//!   errors ([`ErrorKind::Prediction`](crate::identify::model::ErrorKind::Prediction)) it
//!   predicts every row. `J = sqrt(Σ w e² / Σ w)`, `e_m = max w |e|`
//!   ([`ScoredErrors`](search::ScoredErrors); the rows are cut out once per mode). A mode the
//!   validation rows never visit (the schedule's extremes, when the validation part is short) is
//!   scored the same way on its fitting rows instead: in-sample, but scored rather than unusable.
//! * A mode needs at least `2 · P + 10` effective fitting rows (`Σ w` over the fitting rows), `P`
//!   the largest candidate's parameter count (with the greedy search, the largest its term limit
//!   allows, [`Greedy::max_params`]): fewer is an error naming the mode.
//! * The mixed model's free-run J and e_m on the validation rows (models fitted on the fitting
//!   rows only, before the refit on the whole record) are part of the result: they are what
//!   settings such as zones and buffers should be chosen by.

use rayon::prelude::*;
use thiserror::Error;

use super::auto::auto_boundaries;
use super::mixing::{MixingError, MultiModel, Switching};
use super::output_error::{self, OutputError, Start};
use super::partition::{Axis, Partition, PartitionError, default_buffer};
use super::refine::RefineError;
use super::split;
use crate::identify::IdentifyError;
use crate::identify::data::Dataset;
use crate::identify::fit::{self, Columns, Gram, LazyQr};
use crate::identify::metrics;
use crate::identify::model::{LocalModel, TermColumns};
use crate::identify::regressors::Structure;
use crate::identify::scored_rows::ScoredRows;
use crate::identify::search::{
    self, Entry, Fitting, Greedy, Problem, Scored, SearchSpec, Split, Status, Validation,
};

/// Boundaries of one scheduling variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Zones {
    /// `Z_1 < … < Z_{Nz−1}` as given.
    Given(Vec<f64>),
    /// `k` zones placed by [`auto_boundaries`] on the training record's schedule values.
    Auto(usize),
    /// `k` zones, each boundary placed where it lowers the fitted model's training free-run
    /// error most ([`split`]).
    Split(usize),
}

/// One axis of the partition to fit with.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleSpec {
    /// The scheduling variable: the output, the control or one of the inputs.
    pub column: String,
    /// Its boundaries.
    pub zones: Zones,
    /// Buffer `Δ_Z`; `None` = [`default_buffer`].
    pub buffer: Option<f64>,
}

/// Which rows a mode is fitted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LocalFit {
    /// The rows inside the mode's cell.
    Hard,
    /// All rows, weighted by the mode's normalised salience. The default: on the engine data of
    /// `mmnarx demo` (six torque modes, buffer 12 N·m) it gave a mixed free-run validation J of
    /// 0.01766 against 0.01848 for hard fits; on Cascaded Tanks the rolling-origin selection also
    /// chose weighted fits. Compare both on your own validation data.
    #[default]
    Weighted,
}

/// The multiple-model settings on top of a [`SearchSpec`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiSpec {
    /// One entry per axis of the partition.
    pub schedule: Vec<ScheduleSpec>,
    /// Hard or weighted local fits.
    pub local: LocalFit,
    /// One input delay for all modes, chosen by the summed κ (method.md §6, for control).
    pub joint_nk: bool,
    /// Each mode's structure search (with `output_error`: the global model's).
    pub search: ModeSearch,
    /// `None`: the paper's per-mode least squares. `Some`: the parameters re-estimated on the
    /// free-run error ([`output_error`]), every mode shrunk toward one
    /// global model or toward its own least-squares estimate.
    pub output_error: Option<OutputError>,
}

/// The structure search run in every mode, on the mode's weighted Gram matrix and scored by its
/// per-mode κ (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ModeSearch {
    /// Every `(nk, p, n, l)`: the first `l` terms of `d_f` ([`search::search`]).
    #[default]
    Exhaustive,
    /// Per `(nk, p, n)`, greedy forward term selection ([`search::greedy_search`]), one row per
    /// order triple in the mode's leaderboard.
    Greedy(Greedy),
}

/// Everything that can go wrong fitting a multiple model.
#[derive(Debug, Error)]
pub enum MultiFitError {
    /// The single-model machinery (data, settings, split).
    #[error(transparent)]
    Identify(#[from] IdentifyError),
    /// The output-error refinement failed.
    #[error(transparent)]
    Refine(#[from] RefineError),
    /// A bad partition (boundaries, buffer, automatic zones).
    #[error(transparent)]
    Partition(#[from] PartitionError),
    /// The mixed model could not be assembled.
    #[error(transparent)]
    Mixing(#[from] MixingError),
    /// The scheduling variable is not one of the model's signals.
    #[error(
        "schedule column '{column}' is not one of the model's signals [{signals}]: schedule on the output, the control or one of --inputs"
    )]
    UnknownSchedule {
        /// The column.
        column: String,
        /// The signals.
        signals: String,
    },
    /// A mode has too little data.
    #[error(
        "mode {} ({description}) has {samples:.1} effective fitting samples, but its largest candidate has {params} parameters and needs at least {needed}: use fewer zones, move the boundaries, or widen the buffer",
        .mode + 1
    )]
    TooFewSamples {
        /// The mode's index (from 0; messages number modes from 1).
        mode: usize,
        /// Its cell, e.g. `y in [4, 6]`.
        description: String,
        /// `Σ w` over the fitting rows.
        samples: f64,
        /// Largest candidate's parameter count.
        params: usize,
        /// `2 · params + 10`.
        needed: usize,
    },
    /// `split:K` boundaries could not be placed ([`split`]).
    #[error("split:{modes} on '{column}': {reason}")]
    Split {
        /// The schedule column.
        column: String,
        /// The modes asked for.
        modes: usize,
        /// Why.
        reason: String,
    },
    /// `auto:K` boundaries could not be placed ([`auto_boundaries`]).
    #[error("auto:{modes} on '{column}': {reason}")]
    Auto {
        /// The schedule column.
        column: String,
        /// The modes asked for.
        modes: usize,
        /// Why.
        reason: PartitionError,
    },
    /// No candidate of a mode could be scored.
    #[error("mode {} ({description}): {reason}", .mode + 1)]
    Mode {
        /// The mode's index (from 0; messages number modes from 1).
        mode: usize,
        /// Its cell.
        description: String,
        /// Why.
        reason: IdentifyError,
    },
}

/// What was found for one mode.
#[derive(Debug, Clone)]
pub struct ModeReport {
    /// The cell, e.g. `y in [4, 6]` ([`Partition::describe`]).
    pub description: String,
    /// Effective fitting samples `Σ w`.
    pub samples: f64,
    /// Every candidate of the mode, best first.
    pub leaderboard: Vec<Entry>,
}

/// The result of [`fit_multi`].
#[derive(Debug, Clone)]
pub struct MultiResult {
    /// The mixed model (winners refitted on the whole record when asked and possible).
    pub model: MultiModel,
    /// One report per mode.
    pub modes: Vec<ModeReport>,
    /// The boundaries used on each axis (given or automatic).
    pub boundaries: Vec<Vec<f64>>,
    /// The buffer of each axis.
    pub buffers: Vec<f64>,
    /// Free-run J of the mixed model (9) on the validation rows (fitting-part models).
    pub j: f64,
    /// Free-run e_m of the mixed model on the validation rows.
    pub e_m: f64,
    /// Scored validation samples.
    pub samples: usize,
    /// Whether the local models were refitted on the whole record.
    pub refitted: bool,
}

/// Effective fitting rows a mode needs for `params` parameters: `2 · params + 10`.
pub fn needed_samples(params: usize) -> usize {
    2 * params + 10
}

/// The schedule values of every row of `cols`: an input column at `k`, the output at `k − 1`
/// (row 0 reads `y(0)`). Returns one vector per axis.
pub(crate) fn schedule_values(cols: &[&[f64]], signals: &[usize]) -> Vec<Vec<f64>> {
    signals
        .iter()
        .map(|&s| {
            let c = cols[s];
            if s == 0 {
                (0..c.len()).map(|k| c[k.saturating_sub(1)]).collect()
            } else {
                c.to_vec()
            }
        })
        .collect()
}

/// Per-mode weights (`modes × rows`) of the schedule values `xs` (one vector per axis). A row
/// whose schedule values equal the row before's (a multi-level input held) copies its weights.
/// Long records are weighed in parallel blocks of rows; an error is the first row's in order.
pub(crate) fn mode_weights(
    partition: &Partition,
    xs: &[Vec<f64>],
    local: LocalFit,
) -> Result<Vec<Vec<f64>>, PartitionError> {
    const BLOCK: usize = 8192;
    let rows = xs.first().map_or(0, Vec::len);
    // zeroed by the allocator, not cloned from one zeroed vector: the pages are first touched
    // by the parallel tasks below
    let mut w: Vec<Vec<f64>> = (0..partition.modes()).map(|_| vec![0.0; rows]).collect();
    // block b of every mode's weights, written by one task
    let mut blocks: Vec<Vec<&mut [f64]>> = (0..rows.div_ceil(BLOCK)).map(|_| Vec::new()).collect();
    for wm in &mut w {
        for (block, chunk) in blocks.iter_mut().zip(wm.chunks_mut(BLOCK)) {
            block.push(chunk);
        }
    }
    blocks
        .into_par_iter()
        .enumerate()
        .map(|(b, mut out)| block_weights(partition, xs, local, b * BLOCK, &mut out))
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<(), _>>()?;
    Ok(w)
}

/// [`mode_weights`] of the rows `start..start + out[0].len()`, into `out` (one slice per mode).
fn block_weights(
    partition: &Partition,
    xs: &[Vec<f64>],
    local: LocalFit,
    start: usize,
    out: &mut [&mut [f64]],
) -> Result<(), PartitionError> {
    let rows = out.first().map_or(0, |o| o.len());
    let mut x = vec![0.0; xs.len()];
    let mut previous = vec![f64::NAN; xs.len()];
    let mut s = vec![0.0; partition.modes()];
    for i in 0..rows {
        for (xi, axis) in x.iter_mut().zip(xs) {
            *xi = axis[start + i];
        }
        if i > 0 && x == previous {
            for wm in out.iter_mut() {
                wm[i] = wm[i - 1];
            }
            continue;
        }
        previous.copy_from_slice(&x);
        match local {
            LocalFit::Hard => out[partition.mode_of(&x)?][i] = 1.0,
            LocalFit::Weighted => {
                partition.salience(&x, &mut s)?;
                for (wm, sm) in out.iter_mut().zip(&s) {
                    wm[i] = *sm;
                }
            }
        }
    }
    Ok(())
}

/// Fits a multiple model: the partition of `multi`, one structure search per mode (exhaustive or
/// greedy as [`MultiSpec::search`] says; candidates from `spec`, κ scored as `validation` says,
/// see the module documentation), the winners refitted on the whole record as
/// [`search::search`] does: from the mode's Gram matrix of those rows, refined against the data,
/// when it is well conditioned, else by weighted QR ([`search::refit_from_gram`]; the same
/// parameters to rounding). `progress` is called once per finished candidate of any mode (per
/// finished order triple with the greedy search, [`Problem::orders`]).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchSpec, Validation};
/// use mmnarx::schedule::local_fit::{fit_multi, LocalFit, ModeSearch, MultiSpec, ScheduleSpec, Zones};
/// // y(k) = 0.5 y(k-1) + g u(k-1), the gain g = 1 for u < 0 and 2 for u ≥ 0
/// let u: Vec<f64> = (0..1200).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 1200];
/// for k in 1..1200 { y[k] = 0.5 * y[k - 1] + if u[k - 1] < 0.0 { 1.0 } else { 2.0 } * u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let spec = SearchSpec { n: OrderRange::single(1), p: OrderRange::single(0), ..SearchSpec::new("y", "u") };
/// let multi = MultiSpec {
///     schedule: vec![ScheduleSpec { column: "u".into(), zones: Zones::Given(vec![-0.01]), buffer: Some(0.001) }],
///     local: LocalFit::Hard,
///     joint_nk: false,
///     search: ModeSearch::Exhaustive,
///     output_error: None,
/// };
/// let found = fit_multi(&data, &spec, &multi, Validation::Fraction(0.3), &|| {})?;
/// assert_eq!(found.model.modes().len(), 2);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fit_multi(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    validation: Validation<'_>,
    progress: &(dyn Fn() + Sync),
) -> Result<MultiResult, MultiFitError> {
    let spec = &with_schedule_signals(spec, multi);
    let multi = &split::place(data, spec, multi, validation, progress)?;
    let polish = match multi.output_error {
        Some(oe) if oe.start == Start::Modes && !multi.schedule.is_empty() => Some(oe),
        Some(oe) => return output_error::fit(data, spec, multi, (&oe, None), validation, progress),
        None => None,
    };
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let n = data.len();
    let lag = problem.lag;
    let Scheduled {
        partition,
        signals: schedule_signals,
        values: xs,
    } = scheduled(&problem, &cols, multi)?;
    let boundaries: Vec<Vec<f64>> = partition
        .axes()
        .iter()
        .map(|a| a.boundaries().to_vec())
        .collect();
    let buffers: Vec<f64> = partition.axes().iter().map(Axis::buffer).collect();
    let weights = mode_weights(&partition, &xs, multi.local)?;
    // the candidates of each mode's search, and the largest parameter count among them
    let (candidates, params): (Vec<Structure>, usize) = match multi.search {
        ModeSearch::Exhaustive => (problem.structures.clone(), problem.max_params()),
        ModeSearch::Greedy(greedy) => {
            greedy.check()?;
            (problem.orders(), greedy.max_params(&problem))
        }
    };
    let split = Split::new(&problem, &cols, validation, params)?;
    let Split {
        fit_rows,
        val_cols,
        val_from,
        val_offset,
    } = &split;
    let (fit_rows, val_from) = (fit_rows.clone(), *val_from);
    let describe = |m: usize| partition.describe(m).unwrap_or_default();
    let mut samples = Vec::new();
    for (m, w) in weights.iter().enumerate() {
        let eff: f64 = w[fit_rows.clone()].iter().sum();
        if eff < needed_samples(params) as f64 {
            return Err(MultiFitError::TooFewSamples {
                mode: m,
                description: describe(m),
                samples: eff,
                params,
                needed: needed_samples(params),
            });
        }
        samples.push(eff);
    }
    // validation rows of the record have the record's weights (the first row of a tail, whose
    // output schedule would read y(0) of the tail, is an initial condition, never scored)
    let separate: Vec<Vec<f64>>;
    let val_weights: Vec<&[f64]> = match *val_offset {
        Some(from) => weights.iter().map(|w| &w[from..]).collect(),
        None => {
            let xs = schedule_values(val_cols, &schedule_signals);
            separate = mode_weights(&partition, &xs, multi.local)?;
            separate.iter().map(Vec::as_slice).collect()
        }
    };
    let columns = Columns {
        dict: &problem.dictionary,
        columns: &cols,
    };
    // every term of d_f on the whole record, read by the Gram pass and every mode's refit
    let terms = TermColumns::new(&cols, &problem.dictionary);
    let weight_refs: Vec<Option<&[f64]>> = weights.iter().map(|w| Some(w.as_slice())).collect();
    // the modes' Gram matrices of the fitting rows and (for the refits on the whole record, when
    // a validation tail is held out and refit is on) of the tail, in one pass
    let whole = matches!(validation, Validation::Fraction(_)) && spec.refit;
    let mut parts = vec![fit_rows.clone()];
    if whole {
        parts.push(fit_rows.end..n);
    }
    let mut per_range =
        fit::grams_over(&problem.full, columns, &terms, &parts, &weight_refs).into_iter();
    let grams = per_range.next().unwrap_or_default();
    let tail_grams = per_range.next();
    let fit_cols: Vec<&[f64]> = cols.iter().map(|c| &c[..fit_rows.end]).collect();
    let (val_terms, offset) = split.val_terms(&terms, &problem.dictionary);
    let scored_rows: Vec<ScoredRows> = val_weights
        .par_iter()
        .zip(&weights)
        .map(|(w_val, w_fit)| {
            let (dict, full) = (&problem.dictionary, &problem.full);
            let rows = ScoredRows::new(
                val_cols,
                (&val_terms, offset),
                val_from,
                lag,
                Some(w_val),
                dict,
                full,
            );
            if rows.is_empty() {
                ScoredRows::new(
                    &fit_cols,
                    (&terms, 0),
                    fit_rows.start,
                    lag,
                    Some(&w_fit[..fit_rows.end]),
                    dict,
                    full,
                )
            } else {
                rows
            }
        })
        .collect();
    let ranges = search::ranges(&cols);
    let control_rows: Vec<Vec<usize>> = weights
        .iter()
        .map(|w| search::control_rows(spec.invertible, fit_rows.clone(), Some(w)))
        .collect();
    let qrs: Vec<LazyQr> = weights
        .iter()
        .map(|w| LazyQr::new(&problem.full, columns, &terms, fit_rows.clone(), Some(w)))
        .collect();
    let jobs: Vec<(usize, &Structure)> = (0..weights.len())
        .flat_map(|m| candidates.iter().map(move |s| (m, s)))
        .collect();
    let results: Vec<(usize, Vec<Scored>)> = jobs
        .par_iter()
        .map(|&(m, s)| {
            let fitting = Fitting {
                problem: &problem,
                gram: &grams[m],
                qr: &qrs[m],
                columns,
                ranges: &ranges,
                spec,
                control_rows: &control_rows[m],
            };
            let errors = |model: &LocalModel| scored_rows[m].errors(model, spec.error);
            let out = match multi.search {
                ModeSearch::Exhaustive => vec![fitting.prefix(s, errors)],
                ModeSearch::Greedy(greedy) => fitting.greedy(s, greedy, errors),
            };
            progress();
            (m, out)
        })
        .collect();
    let mut per_mode: Vec<Vec<Scored>> = vec![Vec::new(); weights.len()];
    for (m, out) in results {
        per_mode[m].extend(out);
    }
    for entries in &mut per_mode {
        entries.sort_by(|a, b| search::leaderboard_order(&a.0, &b.0));
    }
    let nk = if multi.joint_nk {
        Some(joint_nk(&per_mode, spec))
    } else {
        None
    };
    let mut winners = Vec::new();
    for (m, entries) in per_mode.iter().enumerate() {
        let best = entries.iter().find_map(|(e, model)| {
            (e.status == Status::Scored && nk.is_none_or(|nk| e.structure.nk == nk))
                .then(|| model.clone())
                .flatten()
        });
        let leaderboard: Vec<Entry> = entries.iter().map(|e| e.0.clone()).collect();
        winners.push(best.ok_or_else(|| MultiFitError::Mode {
            mode: m,
            description: describe(m),
            reason: search::no_winner(&leaderboard),
        })?);
    }
    let mut fitted = MultiModel::new(partition.clone(), winners.clone())?;
    if let Some(oe) = &polish {
        fitted = output_error::polish(&fitted, spec, &fit_cols, fit_rows.start, oe)?;
    }
    // each winner refitted on the whole record when a tail was held out: from the Gram matrix
    // of the fitting rows plus that of the tail
    let refit_rows = if whole { lag..n } else { fit_rows.clone() };
    let summed: Vec<Gram>;
    let refit_grams = match &tail_grams {
        Some(tail) => {
            summed = grams.iter().zip(tail).map(|(a, b)| a.add(b)).collect();
            &summed
        }
        None => &grams,
    };
    // the mixed validation run is one serial recursion: the refits run beside it
    let (e, refitted) = rayon::join(
        || validation_errors(&fitted, val_cols, val_from),
        || {
            let refits = winners
                .par_iter_mut()
                .zip(weight_refs.par_iter().zip(refit_grams));
            // every refit runs (no short cut at the first one refused)
            let kept: Vec<bool> = refits
                .map(|(model, (w, gram))| {
                    let rows = refit_rows.clone();
                    search::refit_from_gram(model, &problem, gram, columns, &terms, rows, *w)
                })
                .collect();
            whole && kept.into_iter().all(|ok| ok)
        },
    );
    let e = e?;
    let modes = per_mode
        .into_iter()
        .zip(samples)
        .enumerate()
        .map(|(m, (entries, samples))| ModeReport {
            description: describe(m),
            samples,
            leaderboard: entries.into_iter().map(|e| e.0).collect(),
        })
        .collect();
    let model = MultiModel::new(partition, winners)?;
    let (j, e_m) = (metrics::rmse(&e), metrics::max_abs(&e));
    let model = match &polish {
        Some(oe) => {
            let polished = if refitted {
                output_error::polish(&model, spec, &cols, lag, oe)?
            } else {
                fitted
            };
            output_error::with_indices(polished, spec, j, e_m, e.len())
        }
        None => model,
    };
    Ok(MultiResult {
        model,
        modes,
        boundaries,
        buffers,
        j,
        e_m,
        samples: e.len(),
        refitted,
    })
}

/// The free-run errors of the mixed output (9) on the validation columns `val_cols` from row
/// `val_from` on (at least the model's largest lag; the rows before are its initial condition).
pub(crate) fn validation_errors(
    model: &MultiModel,
    val_cols: &[&[f64]],
    val_from: usize,
) -> Result<Vec<f64>, MixingError> {
    let out = model.simulate(val_cols, val_from, Switching::Mixing, None)?;
    let start = val_from.max(model.max_lag());
    Ok(val_cols[0][start..]
        .iter()
        .zip(&out.y[start..])
        .map(|(a, b)| a - b)
        .collect())
}

/// `spec` with every scheduling column that does not enter the polynomial terms (the paper's
/// engine torque) carried as a signal of the model all the same.
pub(crate) fn with_schedule_signals(spec: &SearchSpec, multi: &MultiSpec) -> SearchSpec {
    let mut spec = spec.clone();
    for s in &multi.schedule {
        let known = s.column == spec.y
            || s.column == spec.u
            || spec.inputs.contains(&s.column)
            || spec.carried.contains(&s.column);
        if !known {
            spec.carried.push(s.column.clone());
        }
    }
    spec
}

/// The partition of a multiple-model fit and the scheduling values it was built from.
pub(crate) struct Scheduled {
    /// Boundaries (given or automatic) and buffers (given or [`default_buffer`]).
    pub partition: Partition,
    /// Signal index of each axis's column.
    pub signals: Vec<usize>,
    /// Each axis's scheduling values over the training rows.
    pub values: Vec<Vec<f64>>,
}

/// The signal index of every schedule column of `multi` in `problem`.
pub(crate) fn signal_indices(
    problem: &Problem,
    multi: &MultiSpec,
) -> Result<Vec<usize>, MultiFitError> {
    let signal_names = || {
        problem
            .signals
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    multi
        .schedule
        .iter()
        .map(|s| {
            problem
                .signals
                .iter()
                .position(|sig| sig.name == s.column)
                .ok_or_else(|| MultiFitError::UnknownSchedule {
                    column: s.column.clone(),
                    signals: signal_names(),
                })
        })
        .collect()
}

/// Builds the partition `multi` asks for from the training columns `cols` of `problem`
/// (split axes placed first, [`split`]).
pub(crate) fn scheduled(
    problem: &Problem,
    cols: &[&[f64]],
    multi: &MultiSpec,
) -> Result<Scheduled, MultiFitError> {
    let signals = signal_indices(problem, multi)?;
    let values = schedule_values(cols, &signals);
    let mut axes = Vec::new();
    for (s, x) in multi.schedule.iter().zip(&values) {
        let boundaries = match &s.zones {
            Zones::Given(z) => z.clone(),
            Zones::Auto(k) => auto_boundaries(x, *k).map_err(|reason| MultiFitError::Auto {
                column: s.column.clone(),
                modes: *k,
                reason,
            })?,
            Zones::Split(modes) => {
                return Err(MultiFitError::Split {
                    column: s.column.clone(),
                    modes: *modes,
                    reason:
                        "split boundaries are placed by fit_multi before the partition is built"
                            .into(),
                });
            }
        };
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let buffer = s
            .buffer
            .unwrap_or_else(|| default_buffer(&boundaries, lo, hi));
        axes.push(Axis::new(s.column.clone(), boundaries, buffer)?);
    }
    Ok(Scheduled {
        partition: Partition::new(axes)?,
        signals,
        values,
    })
}

/// The input delay with the largest κ summed over the modes' best scored candidates of that
/// delay (a delay some mode cannot use scores −∞); the smallest delay on ties.
fn joint_nk(per_mode: &[Vec<Scored>], spec: &SearchSpec) -> usize {
    let total = |nk: usize| -> f64 {
        per_mode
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// The weights of a long record, weighed in parallel blocks, are each row's own saliences
    /// (or 0/1 of its cell), across the block boundaries and for held schedule values alike.
    #[test]
    fn mode_weights_are_each_rows_saliences_across_blocks() {
        let partition = Partition::new(vec![
            Axis::new("x", vec![-0.2, 0.3], 0.1).unwrap(),
            Axis::new("z", vec![0.0], 0.25).unwrap(),
        ])
        .unwrap();
        let rows = 20_000;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        // held for 1 to 6 rows at a time
        let (mut x, mut z) = (Vec::new(), Vec::new());
        while x.len() < rows {
            let (a, b) = (rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
            let hold = rng.random_range(1..7);
            for _ in 0..hold {
                x.push(a);
                z.push(b);
            }
        }
        x.truncate(rows);
        z.truncate(rows);
        let xs = vec![x, z];
        for local in [LocalFit::Weighted, LocalFit::Hard] {
            let w = mode_weights(&partition, &xs, local).unwrap();
            assert_eq!(w.len(), partition.modes());
            let mut s = vec![0.0; partition.modes()];
            for k in 0..rows {
                let at = [xs[0][k], xs[1][k]];
                match local {
                    LocalFit::Weighted => partition.salience(&at, &mut s).unwrap(),
                    LocalFit::Hard => {
                        s.fill(0.0);
                        s[partition.mode_of(&at).unwrap()] = 1.0;
                    }
                }
                for (m, sm) in s.iter().enumerate() {
                    assert_eq!(
                        w[m][k].to_bits(),
                        sm.to_bits(),
                        "{local:?} row {k} mode {m}"
                    );
                }
            }
        }
    }
}
