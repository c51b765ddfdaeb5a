//! Multiple models fitted on the **free-run** error, each mode a deviation from a starting
//! model that the data must pay for.
//!
//! The paper fits each mode by least squares on one-step errors, with its own structure search;
//! the model is then run free (and the controller runs it `nk` steps ahead), where small
//! one-step biases add up. These fits keep the paper's mixed output (9) and schedule, and
//! re-estimate all modes' parameters jointly on the free-run error of the mixed output
//! ([`refine`]), from one of two starts ([`Start`]):
//!
//! * [`Start::Global`] — for short records, where per-mode least squares lets every mode fit its
//!   own noise (on Cascaded Tanks the mixed least-squares model is worse than one global model):
//!   1. **global model**: the single model's structure search (its κ, its validation) on all
//!      rows, then its parameters refined on the free-run error. Without a schedule, this is the
//!      result: the output-error single model;
//!   2. **modes**: every mode starts as a copy of the global model (the same structure), and all
//!      modes are refined jointly, shrunk toward the global model by the penalty
//!      `μ Σ_m Σ_j d_j (θ_mj − θ̄_j)²` ([`Prior`]), `d_j` the global free run's sensitivity
//!      `Σ_k (∂ŷ(k)/∂θ̄_j)²`: a mode's parameter moves away from the global value only where the
//!      improvement of the free run over the training rows is worth `μ` times the same change
//!      made to the global model. `μ → ∞` gives the global model back, `μ = 0` free modes.
//! * [`Start::Modes`] — for records long enough to identify every mode on its own: the paper's
//!   per-mode structure searches and least-squares fits, then the same joint refinement shrunk
//!   toward those least-squares estimates (`d_j` from the starting free run).
//!
//! The validation indices are those of the refined (mixed) model on the validation rows; with
//! [`Validation::Fraction`] and `refit`, the refinement is run again on the whole record, from
//! the least-squares refit. With [`SearchSpec::invertible`] the refinement keeps every mode
//! invertible ([`Refine::invertible`]).

use rayon::prelude::*;

use super::local_fit::{
    ModeReport, ModeSearch, MultiFitError, MultiResult, MultiSpec, Scheduled, fit_multi,
    mode_weights, scheduled, validation_errors, with_schedule_signals,
};
use super::mixing::{MultiModel, Switching};
use super::partition::{Axis, Partition};
use super::refine::{Prior, Refine, refine};
use super::select::CvScore;
use super::split;
use crate::identify::data::Dataset;
use crate::identify::fit::Columns;
use crate::identify::metrics;
use crate::identify::model::{ErrorKind, Indices, LocalModel};
use crate::identify::search::{self, Problem, SearchResult, SearchSpec, Split, Validation};

/// Where the modes of an output-error fit start, and what they are shrunk toward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Start {
    /// Every mode a copy of the refined global model (one structure for all): for short records,
    /// where per-mode least squares fits noise (Cascaded Tanks).
    #[default]
    Global,
    /// The paper's per-mode structure searches and least-squares estimates, refined jointly:
    /// for records long enough to identify every mode on its own (the engine of `mmnarx demo`:
    /// free-run test RMSE 0.0191 → 0.0110 with μ = 0, 0.0147 kept invertible).
    Modes,
}

/// The output-error settings of a fit ([`MultiSpec::output_error`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputError {
    /// Where the modes start, which is also what they are shrunk toward.
    pub start: Start,
    /// The shrinkage `μ ≥ 0` of the modes toward their start.
    pub shrink: f64,
    /// Iterations and tolerance of each refinement.
    pub refine: Refine,
}

impl Default for OutputError {
    /// [`Start::Global`], `μ = 0.01` (Cascaded Tanks: with a boundary in the overflow region,
    /// every `μ` in 0.001–0.1 gave a mixed model better than the output-error global model, see
    /// `tests/cascaded_tanks.rs`), default [`Refine`].
    fn default() -> Self {
        Self {
            start: Start::Global,
            shrink: 0.01,
            refine: Refine::default(),
        }
    }
}

/// The fit of the module documentation; `multi.schedule` may be empty (the output-error single
/// model, as a [`MultiModel::single`]). `multi.local` and `multi.joint_nk` do not apply: every
/// mode has the global model's structure and delay. Nor does the per-mode sample check of the
/// least-squares fit: a mode the data hardly visits has little to gain from leaving the global
/// model, so the prior keeps it there (`μ > 0`). Called by
/// [`fit_multi`] when `multi.output_error` is set. `global`: the
/// result of [`global_search`] on the same data, spec and validation if already at hand (the
/// split search fits many partitions with one global structure), else it is run here.
pub(crate) fn fit(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    (oe, global): (&OutputError, Option<&SearchResult>),
    validation: Validation<'_>,
    progress: &(dyn Fn() + Sync),
) -> Result<MultiResult, MultiFitError> {
    let oe = &checked(oe, spec)?;
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let (partition, weights) = if multi.schedule.is_empty() {
        (None, Vec::new())
    } else {
        let Scheduled {
            partition, values, ..
        } = scheduled(&problem, &cols, multi)?;
        let weights = mode_weights(&partition, &values, multi.local)?;
        (Some(partition), weights)
    };
    // the global structure on the fitting rows only: the whole-record refit comes below
    let searched;
    let found = match global {
        Some(found) => found,
        None => {
            searched = global_search(data, spec, multi.search, validation, progress)?;
            &searched
        }
    };
    let params = found.model.theta.len();
    let Split {
        fit_rows,
        val_cols,
        val_from,
        ..
    } = Split::new(&problem, &cols, validation, params)?;
    let fit_cols: Vec<&[f64]> = cols.iter().map(|c| &c[..fit_rows.end]).collect();
    let fitted = chain(
        &found.model,
        partition.as_ref(),
        &fit_cols,
        fit_rows.start,
        oe,
        None,
    )?;
    let e = validation_errors(&fitted, &val_cols, val_from)?;
    let whole = matches!(validation, Validation::Fraction(_)) && spec.refit;
    let mut global = found.model.clone();
    let columns = Columns {
        dict: &problem.dictionary,
        columns: &cols,
    };
    let refitted = whole && search::refit(&mut global, columns, problem.lag..data.len(), None);
    let model = if refitted {
        chain(&global, partition.as_ref(), &cols, problem.lag, oe, None)?
    } else {
        fitted
    };
    let (j, e_m) = (metrics::rmse(&e), metrics::max_abs(&e));
    let model = with_indices(model, spec, j, e_m, e.len());
    let axes = partition.as_ref().map_or(&[][..], Partition::axes);
    let modes = model
        .modes()
        .iter()
        .enumerate()
        .map(|(m, _)| ModeReport {
            description: partition
                .as_ref()
                .and_then(|p| p.describe(m).ok())
                .unwrap_or_else(|| "all rows".into()),
            // a mode's effective fitting rows: the sum of its salience over them
            samples: weights
                .get(m)
                .map_or(fit_rows.len() as f64, |w| w[fit_rows.clone()].iter().sum()),
            leaderboard: found.leaderboard.clone(),
        })
        .collect();
    Ok(MultiResult {
        model,
        modes,
        boundaries: axes.iter().map(|a| a.boundaries().to_vec()).collect(),
        buffers: axes.iter().map(Axis::buffer).collect(),
        j,
        e_m,
        samples: e.len(),
        refitted,
    })
}

/// `oe` checked (`μ` finite and ≥ 0), with the refinement required to keep the model
/// invertible if the search is ([`SearchSpec::invertible`]: a model for the controller stays one).
fn checked(oe: &OutputError, spec: &SearchSpec) -> Result<OutputError, MultiFitError> {
    if !(oe.shrink.is_finite() && oe.shrink >= 0.0) {
        return Err(search_error(format!(
            "the shrinkage μ must be finite and ≥ 0 (got {})",
            oe.shrink
        )));
    }
    Ok(OutputError {
        refine: Refine {
            invertible: oe.refine.invertible || spec.invertible,
            ..oe.refine
        },
        ..*oe
    })
}

/// Steps 1–2 of the module documentation on the record `cols` from row `start`: the refined
/// global model, then (with a partition) the shrunk modes; `weights` as in [`refine`].
fn chain(
    global: &LocalModel,
    partition: Option<&Partition>,
    cols: &[&[f64]],
    start: usize,
    oe: &OutputError,
    weights: Option<&[f64]>,
) -> Result<MultiModel, MultiFitError> {
    let single = MultiModel::single(global.clone());
    let g = refine(&single, cols, start, oe.refine, None, weights)?;
    let Some(p) = partition else {
        return Ok(g.model);
    };
    let copies = vec![g.model.modes()[0].clone(); p.modes()];
    let warm = MultiModel::new(p.clone(), copies)?;
    let prior = Prior {
        reference: warm.parameters(),
        scale: g.information.repeat(p.modes()),
        mu: oe.shrink,
    };
    Ok(refine(&warm, cols, start, oe.refine, Some(&prior), weights)?.model)
}

/// Scores the output-error setting `multi` (with `multi.output_error` set; `multi.schedule` may
/// be empty) by **blocked cross-validation of the free run** over the training record alone:
/// the rows after the largest lag are cut into `folds` contiguous blocks; for block `i` the
/// structures (chosen once, as [`fit_multi`] chooses them) are refitted by least squares without
/// the rows whose regressors reach into the block, the refinements run with the block's errors
/// weighted 0, and the model is then simulated free-run over the **whole** record (from the
/// measured initial rows, inputs only: the block's measured outputs are never read) and scored
/// on the block. `J_cv` pools the squared errors of all blocks. Split boundaries
/// ([`Zones::Split`](super::local_fit::Zones::Split)) are placed once on the whole record, as
/// the structures are chosen. Unlike a validation tail, every
/// row is held out once, which matters on a record as short as Cascaded Tanks' (1024 rows, two
/// overflow episodes).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchSpec};
/// use mmnarx::schedule::local_fit::{LocalFit, ModeSearch, MultiSpec};
/// use mmnarx::schedule::output_error::{cross_validate, OutputError};
/// // y(k) = 0.5 y(k-1) + u(k-1), noise-free: every block is predicted exactly
/// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 400];
/// for k in 1..400 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let spec = SearchSpec { n: OrderRange::single(1), p: OrderRange::single(0), ..SearchSpec::new("y", "u") };
/// let multi = MultiSpec {
///     schedule: vec![],
///     local: LocalFit::Weighted,
///     joint_nk: false,
///     search: ModeSearch::Exhaustive,
///     output_error: Some(OutputError::default()),
/// };
/// let score = cross_validate(&data, &spec, &multi, 4)?;
/// assert_eq!(score.samples, 399);
/// assert!(score.j < 1e-9, "{score:?}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn cross_validate(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    folds: usize,
) -> Result<CvScore, MultiFitError> {
    let spec = &with_schedule_signals(spec, multi);
    let oe = checked(&multi.output_error.unwrap_or_default(), spec)?;
    let validation = Validation::Fraction(0.3);
    // split boundaries, like the structures, are placed once on the whole record
    let multi = &split::place(data, spec, multi, validation, &|| {})?;
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let n = data.len();
    let lag = problem.lag;
    let needed = folds.checked_mul(2).and_then(|rows| rows.checked_add(lag));
    if folds < 2 || needed.is_none_or(|needed| n < needed) {
        return Err(search_error(format!(
            "blocked cross-validation needs at least 2 folds of 2 rows after the first {lag} (got {folds} folds of {n} rows)"
        )));
    }
    let scheduled = if multi.schedule.is_empty() {
        None
    } else {
        Some(scheduled(&problem, &cols, multi)?)
    };
    // the structures, chosen once: the global model's, or every mode's own
    let start = match &scheduled {
        Some(sch) if oe.start == Start::Modes => {
            let least_squares = MultiSpec {
                output_error: None,
                ..multi.clone()
            };
            let no_refit = SearchSpec {
                refit: false,
                ..spec.clone()
            };
            let found = fit_multi(data, &no_refit, &least_squares, validation, &|| {})?;
            let weights = mode_weights(&sch.partition, &sch.values, multi.local)?;
            Structures::Modes(found.model, weights)
        }
        _ => Structures::Global(global_search(data, spec, multi.search, validation, &|| {})?.model),
    };
    let partition = scheduled.as_ref().map(|s| &s.partition);
    let columns = Columns {
        dict: &problem.dictionary,
        columns: &cols,
    };
    let block = (n - lag) / folds;
    let scored: Vec<Vec<f64>> = (0..folds)
        .into_par_iter()
        .map(|i| {
            let from = lag + i * block;
            let to = if i + 1 == folds { n } else { from + block };
            // least squares without the rows whose regressors read the block
            let held = |k: usize, upto: usize| k >= from && k < upto;
            let refit_failed = || {
                search_error(format!(
                    "fold {i}: the least-squares refit without rows {from}..{to} failed (collinear or unstable)"
                ))
            };
            let oe_rows: Vec<f64> = (0..n)
                .map(|k| if held(k, to) { 0.0 } else { 1.0 })
                .collect();
            let model = match &start {
                Structures::Global(found) => {
                    let ls: Vec<f64> = (0..n)
                        .map(|k| if held(k, to + lag) { 0.0 } else { 1.0 })
                        .collect();
                    let mut global = found.clone();
                    if !search::refit(&mut global, columns, lag..n, Some(&ls)) {
                        return Err(refit_failed());
                    }
                    chain(&global, partition, &cols, lag, &oe, Some(&oe_rows))?
                }
                Structures::Modes(found, weights) => {
                    // the refits keep every mode's structure, so the mixed model stays valid
                    let mut least_squares = found.clone();
                    for (mode, w) in least_squares.modes_mut().iter_mut().zip(weights) {
                        let ls: Vec<f64> = (0..n)
                            .map(|k| if held(k, to + lag) { 0.0 } else { w[k] })
                            .collect();
                        if !search::refit(mode, columns, lag..n, Some(&ls)) {
                            return Err(refit_failed());
                        }
                    }
                    polished(&least_squares, &cols, lag, &oe, Some(&oe_rows))?
                }
            };
            let out = model.simulate(&cols, lag, Switching::Mixing, None)?;
            Ok((from..to).map(|k| cols[0][k] - out.y[k]).collect())
        })
        .collect::<Result<_, MultiFitError>>()?;
    let errors: Vec<f64> = scored.into_iter().flatten().collect();
    let j = metrics::rmse(&errors);
    Ok(CvScore {
        j: if j.is_finite() { j } else { f64::INFINITY },
        e_m: metrics::max_abs(&errors),
        samples: errors.len(),
    })
}

/// The global model's structure search (`multi.search`'s kind) with its winner fitted on the
/// search's fitting rows only (no whole-record refit).
pub(crate) fn global_search(
    data: &Dataset,
    spec: &SearchSpec,
    kind: ModeSearch,
    validation: Validation<'_>,
    progress: &(dyn Fn() + Sync),
) -> Result<SearchResult, MultiFitError> {
    let no_refit = SearchSpec {
        refit: false,
        ..spec.clone()
    };
    Ok(match kind {
        ModeSearch::Exhaustive => search::search(data, &no_refit, validation, progress)?,
        ModeSearch::Greedy(g) => search::greedy_search(data, &no_refit, validation, g, progress)?,
    })
}

/// The structures a cross-validation refits in every fold.
enum Structures {
    /// The global model's (fitted on the search's fitting rows).
    Global(LocalModel),
    /// Every mode's own, with the modes' least-squares weights over the record.
    Modes(MultiModel, Vec<Vec<f64>>),
}

/// [`Start::Modes`]: the least-squares modes of `model` refined jointly on the record `cols` from
/// row `start`, each parameter shrunk toward its least-squares value with the scale `d_j` of the
/// starting free run.
pub(crate) fn polish(
    model: &MultiModel,
    spec: &SearchSpec,
    cols: &[&[f64]],
    start: usize,
    oe: &OutputError,
) -> Result<MultiModel, MultiFitError> {
    polished(model, cols, start, &checked(oe, spec)?, None)
}

/// [`polish`] with checked settings and row weights as in [`refine`].
fn polished(
    model: &MultiModel,
    cols: &[&[f64]],
    start: usize,
    oe: &OutputError,
    weights: Option<&[f64]>,
) -> Result<MultiModel, MultiFitError> {
    let at_start = Refine {
        iterations: 0,
        ..oe.refine
    };
    let prior = Prior {
        reference: model.parameters(),
        scale: refine(model, cols, start, at_start, None, weights)?.information,
        mu: oe.shrink,
    };
    Ok(refine(model, cols, start, oe.refine, Some(&prior), weights)?.model)
}

/// Every mode's indices set to the mixed model's validation `J`, `e_m` (the modes are fitted
/// jointly: no mode has errors of its own) with its own η and the κ of the three.
pub(crate) fn with_indices(
    mut model: MultiModel,
    spec: &SearchSpec,
    j: f64,
    e_m: f64,
    samples: usize,
) -> MultiModel {
    for m in model.modes_mut() {
        let eta = m.eta();
        m.indices = Indices {
            j,
            e_m,
            eta,
            kappa: metrics::kappa(spec.kappa, j, e_m, eta),
            error: ErrorKind::Simulation,
            samples,
        };
    }
    model
}

fn search_error(message: String) -> MultiFitError {
    crate::identify::IdentifyError::Spec(message).into()
}
