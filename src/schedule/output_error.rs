//! Multiple models fitted on the **free-run** error, each mode a deviation from a starting
//! model that the data must pay for.
//!
//! The paper fits each mode by least squares on one-step errors, with its own structure search;
//! the model is then run free (and the controller runs it `nk` steps ahead), where small
//! one-step biases add up. These fits keep the paper's mixed output (9) and schedule, and
//! re-estimate all modes' parameters jointly on the free-run error of the mixed output
//! ([`refine`](super::refine::refine)), from one of two starts ([`Start`](super::spec::Start)):
//!
//! * [`Start::Global`](super::spec::Start::Global) — for short records, where per-mode least squares lets every mode fit its
//!   own noise:
//!   1. **global model**: the single model's structure search (its κ, its validation) on all
//!      rows, then its parameters refined on the free-run error. Without a schedule, this is the
//!      result: the output-error single model;
//!   2. **modes**: every mode starts as a copy of the global model (the same structure), and all
//!      modes are refined jointly, shrunk toward the global model by the penalty
//!      `μ Σ_m Σ_j d_j (θ_mj − θ̄_j)²` ([`Prior`]), `d_j` the global free run's sensitivity
//!      `Σ_k (∂ŷ(k)/∂θ̄_j)²`: a mode's parameter moves away from the global value only where the
//!      improvement of the free run over the training rows is worth `μ` times the same change
//!      made to the global model. `μ → ∞` gives the global model back, `μ = 0` free modes.
//! * [`Start::Modes`](super::spec::Start::Modes) — for records long enough to identify every mode on its own: the paper's
//!   per-mode structure searches and least-squares fits, then the same joint refinement shrunk
//!   toward those least-squares estimates (`d_j` from the starting free run).
//!
//! The validation indices are those of the refined (mixed) model on the validation rows; with
//! [`Validation::Fraction`] and `refit`, the refinement is run again on the whole record, from
//! the least-squares refit. With [`SearchSpec::invertible`] the refinement keeps every mode
//! invertible ([`Refine::invertible`]).

use super::mixing::MultiModel;
use super::partition::{Axis, Partition};
use super::refine::{Prior, Refine, Rejection, refine_records};
use super::spec::{
    ModeReport, MultiFitError, MultiResult, OutputError, Placed, Scheduled, finite_indices,
    mode_weights, scheduled, validation_errors,
};
use crate::identify::data::Dataset;
use crate::identify::fit::Columns;
use crate::identify::metrics;
use crate::identify::model::{ErrorKind, Indices, LocalModel};
use crate::identify::records::Records;
use crate::identify::search::{
    self, Problem, SearchKind, SearchResult, SearchSpec, Split, Validation,
};
use crate::progress::Progress;

/// The fit of the module documentation; `placed.axes` may be empty (the output-error single
/// model, as a [`MultiModel::single`]). `placed.local` and `placed.joint_nk` do not apply: every
/// mode has the global model's structure and delay. Nor does the per-mode sample check of the
/// least-squares fit: a mode the data hardly visits has little to gain from leaving the global
/// model, so the prior keeps it there (`μ > 0`). `global`: the
/// result of [`global_search`] on the same data, spec and validation if already at hand (the
/// split search fits many partitions with one global structure), else it is run here.
pub(crate) fn fit(
    data: &Dataset,
    spec: &SearchSpec,
    placed: &Placed,
    (oe, global): (&OutputError, Option<&SearchResult>),
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<MultiResult, MultiFitError> {
    let oe = &checked(oe, spec)?;
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let (partition, weights) = if placed.axes.is_empty() {
        (None, Vec::new())
    } else {
        let Scheduled {
            partition, values, ..
        } = scheduled(&problem, &cols, placed)?;
        let weights = mode_weights(&partition, &values, placed.local)?;
        (Some(partition), weights)
    };
    // the global structure on the fitting rows only: the whole-record refit comes below
    let searched;
    let found = match global {
        Some(found) => found,
        None => {
            searched = global_search(data, spec, placed.search, validation, progress)?;
            &searched
        }
    };
    let params = found.model.theta.len();
    let Split {
        fit_rows,
        val_cols,
        val_from,
        val_records,
        ..
    } = Split::new(&problem, &cols, data.records(), validation, params)?;
    let fit_cols: Vec<&[f64]> = cols.iter().map(|c| &c[..fit_rows.end]).collect();
    let fit_records = data.records().cut(0..fit_rows.end);
    let first = chain(
        &found.model,
        partition.as_ref(),
        (&fit_cols, &fit_records),
        fit_rows.start,
        (oe, None),
        progress,
    )?;
    let (fitted, mut rejected, mut iterations) = (first.model, first.rejected, first.iterations);
    let e = validation_errors(&fitted, &val_cols, val_from, &val_records)?;
    let whole = spec.refits_whole_record(validation);
    let mut global = found.model.clone();
    let columns = Columns {
        dict: &problem.dictionary,
        columns: &cols,
    };
    let mask = data.records().mask(problem.lag);
    let refitted = whole
        && search::refit(
            &mut global,
            columns,
            problem.lag..data.len(),
            mask.as_deref(),
        );
    let model = if refitted {
        let records = (&cols[..], data.records());
        let whole = chain(
            &global,
            partition.as_ref(),
            records,
            problem.lag,
            (oe, None),
            progress,
        )?;
        rejected = rejected.or(whole.rejected);
        iterations += whole.iterations;
        whole.model
    } else {
        fitted
    };
    let (j, e_m) = finite_indices(&e)?;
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
        rejected,
        iterations,
    })
}

/// `oe` checked (`μ` finite and ≥ 0), with the refinement required to keep the model
/// invertible if the search is ([`SearchSpec::invertible`]: a model for the controller stays one).
pub(crate) fn checked(oe: &OutputError, spec: &SearchSpec) -> Result<OutputError, MultiFitError> {
    if !(oe.shrink.is_finite() && oe.shrink >= 0.0) {
        return Err(MultiFitError::Shrinkage { mu: oe.shrink });
    }
    Ok(OutputError {
        refine: Refine {
            invertible: oe.refine.invertible || spec.invertible,
            ..oe.refine
        },
        ..*oe
    })
}

/// What a chain of refinements gave: the model, why a refinement kept its start
/// ([`Refined::rejected`](super::refine::Refined), the first one's if several did), and the
/// Levenberg–Marquardt iterations all of them ran.
pub(crate) struct Refinement {
    pub model: MultiModel,
    pub rejected: Option<Rejection>,
    pub iterations: usize,
}

/// Steps 1–2 of the module documentation on the record `cols` (its columns and records) from
/// row `start`: the refined global model, then (with a partition) the shrunk modes; `weights`
/// as in [`refine`](super::refine::refine); `progress` ticks per iteration.
pub(crate) fn chain(
    global: &LocalModel,
    partition: Option<&Partition>,
    cols: (&[&[f64]], &Records),
    start: usize,
    (oe, weights): (&OutputError, Option<&[f64]>),
    progress: &dyn Progress,
) -> Result<Refinement, MultiFitError> {
    let single = MultiModel::single(global.clone());
    let g = refine_records(&single, cols, start, oe.refine, None, weights, progress)?;
    let Some(p) = partition else {
        return Ok(Refinement {
            model: g.model,
            rejected: g.rejected,
            iterations: g.iterations,
        });
    };
    let copies = vec![g.model.modes()[0].clone(); p.modes()];
    let warm = MultiModel::new(p.clone(), copies)?;
    let prior = Prior {
        reference: warm.parameters(),
        scale: g.information.repeat(p.modes()),
        mu: oe.shrink,
    };
    let modes = refine_records(
        &warm,
        cols,
        start,
        oe.refine,
        Some(&prior),
        weights,
        progress,
    )?;
    Ok(Refinement {
        model: modes.model,
        rejected: g.rejected.or(modes.rejected),
        iterations: g.iterations + modes.iterations,
    })
}

/// The global model's structure search (of kind `kind`) with its winner fitted on the
/// search's fitting rows only (no whole-record refit).
pub(crate) fn global_search(
    data: &Dataset,
    spec: &SearchSpec,
    kind: SearchKind,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<SearchResult, MultiFitError> {
    let no_refit = SearchSpec {
        refit: false,
        ..spec.clone()
    };
    Ok(kind.run(data, &no_refit, validation, progress)?)
}

/// [`Start::Modes`](super::spec::Start::Modes): the least-squares modes of `model` refined jointly on the record `cols` from
/// row `start`, each parameter shrunk toward its least-squares value with the scale `d_j` of the
/// starting free run; `progress` ticks per iteration.
pub(crate) fn polish(
    model: &MultiModel,
    spec: &SearchSpec,
    cols: (&[&[f64]], &Records),
    start: usize,
    (oe, progress): (&OutputError, &dyn Progress),
) -> Result<Refinement, MultiFitError> {
    polished(model, cols, start, (&checked(oe, spec)?, None), progress)
}

/// [`polish`] with checked settings and row weights as in [`refine`](super::refine::refine).
pub(crate) fn polished(
    model: &MultiModel,
    cols: (&[&[f64]], &Records),
    start: usize,
    (oe, weights): (&OutputError, Option<&[f64]>),
    progress: &dyn Progress,
) -> Result<Refinement, MultiFitError> {
    let at_start = Refine {
        iterations: 0,
        ..oe.refine
    };
    let prior = Prior {
        reference: model.parameters(),
        scale: refine_records(model, cols, start, at_start, None, weights, &())?.information,
        mu: oe.shrink,
    };
    let refined = refine_records(
        model,
        cols,
        start,
        oe.refine,
        Some(&prior),
        weights,
        progress,
    )?;
    Ok(Refinement {
        model: refined.model,
        rejected: refined.rejected,
        iterations: refined.iterations,
    })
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
