//! Per-mode local models: one structure search per mode of the
//! partition, every mode's Gram matrix built in **one** pass over the data ([`fit::grams`](crate::identify::fit::grams) with
//! one weight vector per mode), then the winners mixed into a [`MultiModel`].
//!
//! * [`LocalFit::Hard`]: mode `m` is fitted on the rows whose
//!   schedule lies in its cell (weights 0/1,
//!   [`Partition::mode_of`](super::partition::Partition::mode_of));
//!   [`LocalFit::Weighted`] (the default): on all rows, weighted by its
//!   normalised salience (7) (weighted least squares, as local linear model trees do).
//! * Per-mode κ (5) is scored on the validation rows with the same weights: with free-run errors
//!   ([`ErrorKind::Simulation`](crate::identify::model::ErrorKind::Simulation)) the local model
//!   alone is simulated on each contiguous run of validation rows where the mode's weight is
//!   positive, re-initialised from the measured outputs just before the run; with one-step
//!   errors ([`ErrorKind::Prediction`](crate::identify::model::ErrorKind::Prediction)) it
//!   predicts every row. `J = sqrt(Σ w e² / Σ w)`, `e_m = max w |e|`
//!   ([`ScoredErrors`](crate::identify::metrics::ScoredErrors); the rows are cut out once per mode). A mode the
//!   validation rows never visit (the schedule's extremes, when the validation part is short) is
//!   scored the same way on its fitting rows instead: in-sample, but scored rather than unusable.
//! * A mode needs at least `2 · P + 10` effective fitting rows (`Σ w` over the fitting rows), `P`
//!   the largest candidate's parameter count (with the greedy search, the largest its term limit
//!   allows: every order triple with [`Greedy::max_terms`](crate::identify::search::Greedy::max_terms)
//!   terms): fewer is an error naming the mode.
//! * The mixed model's free-run J and e_m on the validation rows (models fitted on the fitting
//!   rows only, before the refit on the whole record) are part of the result: they are what
//!   settings such as zones and buffers should be chosen by.

use std::borrow::Cow;

use super::mixing::MultiModel;
use super::output_error::{self, Refinement};
use super::partition::{Axis, Partition};
use super::spec::{
    LocalFit, ModeReport, MultiFitError, MultiResult, MultiSpec, OutputError, Placed, Scheduled,
    Start, finite_indices, mode_weights, needed_samples, schedule_values, scheduled,
    signal_indices, validation_errors, with_schedule_signals,
};
use super::split;
use crate::identify::IdentifyError;
use crate::identify::data::Dataset;
use crate::identify::metrics;
use crate::identify::records::Records;
use crate::identify::search::{
    Fitted, Problem, SearchKind, SearchSpec, Split, Validation, WeightedFit, Weighting,
};
use crate::progress::Progress;

/// Fits a multiple model: the partition of `multi` (split axes placed first, [`split`]), one
/// structure search per mode (exhaustive or greedy as [`MultiSpec::search`] says; candidates
/// from `spec`, κ scored as `validation` says, see the module documentation), the winners
/// refitted on the whole record as [`search`](crate::identify::search::search) does:
/// from the mode's Gram matrix of those rows, refined against the data. With
/// [`MultiSpec::output_error`] the parameters are then re-estimated on the free-run error
/// ([`output_error`]). Without a schedule and output error it is the single model's search.
/// `progress` ticks once per finished candidate of any mode (per finished order triple with the
/// greedy search).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec, Validation};
/// use mmnarx::schedule::local_fit::fit_multi;
/// use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};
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
///     search: SearchKind::Exhaustive,
///     output_error: None,
/// };
/// let found = fit_multi(&data, &spec, &multi, Validation::Fraction(0.3), &())?;
/// assert_eq!(found.model.modes().len(), 2);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fit_multi(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<MultiResult, MultiFitError> {
    let spec = &with_schedule_signals(spec, multi);
    let placed = &place(data, spec, multi, validation, progress)?;
    dispatch(data, spec, placed, validation, progress)
}

/// The fit `placed` asks for: the output-error fit from the global model
/// ([`output_error::fit`]; also from the modes when there is no schedule), else the per-mode
/// least squares ([`least_squares`], from the modes polished on the free-run error with
/// [`Start::Modes`]), and without a schedule the single model's search ([`single`]). `spec`
/// carries the scheduling columns ([`with_schedule_signals`]).
pub(crate) fn dispatch(
    data: &Dataset,
    spec: &SearchSpec,
    placed: &Placed,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<MultiResult, MultiFitError> {
    if placed.axes.is_empty() && placed.output_error.is_none() {
        return single(data, spec, placed.search, validation, progress);
    }
    match placed.output_error {
        Some(oe) if oe.start != Start::Modes || placed.axes.is_empty() => {
            output_error::fit(data, spec, placed, (&oe, None), validation, progress)
        }
        _ => least_squares(data, spec, placed, validation, progress),
    }
}

/// The least-squares single model: the structure search of `kind` ([`SearchKind::run`], the
/// winner refitted as `spec` says), as a one-mode result whose
/// validation indices are the winner's.
fn single(
    data: &Dataset,
    spec: &SearchSpec,
    kind: SearchKind,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<MultiResult, MultiFitError> {
    let found = kind.run(data, spec, validation, progress)?;
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let params = found.model.theta.len();
    let fit_rows = Split::new(&problem, &cols, data.records(), validation, params)?.fit_rows;
    let ix = found.model.indices;
    Ok(MultiResult {
        model: MultiModel::single(found.model),
        modes: vec![ModeReport {
            description: "all rows".into(),
            samples: fit_rows.len() as f64,
            leaderboard: found.leaderboard,
        }],
        boundaries: Vec::new(),
        buffers: Vec::new(),
        j: ix.j,
        e_m: ix.e_m,
        samples: ix.samples,
        refitted: found.refitted,
        rejected: None,
        iterations: 0,
    })
}

/// `multi` with every split axis given the boundaries of the boundary search ([`split::place`]),
/// each trial partition fitted as [`fit_multi`] fits it, on the fitting rows only (no
/// whole-record refit; an output-error fit from the global model searches the global structure
/// once for every trial), and scored by its free-run RMSE `sqrt(Σ e² / N)` over the fitting rows
/// (simulated from the measured rows before them). `spec` carries the scheduling columns.
/// `progress` ticks once per candidate and boundary ([`split::SPLIT_CANDIDATES`] times per
/// boundary), skipped candidates included.
pub(crate) fn place(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<Placed, MultiFitError> {
    let Some(wanted) = split::wanted(multi)? else {
        return Ok(Placed::new(multi, &[]));
    };
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let fit_rows = Split::new(&problem, &cols, data.records(), validation, 0)?.fit_rows;
    // a trial is simulated over the fitting rows only (from the measured rows before them)
    let fit_cols: Vec<&[f64]> = cols.iter().map(|c| &c[..fit_rows.end]).collect();
    let fit_records = data.records().cut(0..fit_rows.end);
    let columns = multi.schedule.iter().map(|s| s.column.as_str());
    let values = schedule_values(&cols, &signal_indices(&problem, columns)?);
    // without the whole-record refit: every trial is scored on the rows it was fitted on
    let trial_spec = SearchSpec {
        refit: false,
        ..spec.clone()
    };
    // an output-error fit from the global model has one structure for every partition: search
    // it once
    let global = match multi.output_error {
        Some(oe) if oe.start == Start::Global => Some((
            oe,
            output_error::global_search(data, spec, multi.search, validation, &())?,
        )),
        _ => None,
    };
    let score = |trial: &Placed| -> Option<f64> {
        let fitted = match &global {
            Some((oe, found)) => {
                output_error::fit(data, &trial_spec, trial, (oe, Some(found)), validation, &())
            }
            None => dispatch(data, &trial_spec, trial, validation, &()),
        };
        let model = &fitted.ok()?.model;
        let e = validation_errors(model, &fit_cols, fit_rows.start, &fit_records).ok()?;
        Some(metrics::rmse(&e)).filter(|j| j.is_finite())
    };
    split::place(multi, &wanted, &values, fit_rows.clone(), progress, score)
}

/// The paper's per-mode least squares (module documentation) on the partition of `placed`: every
/// mode's weights ([`mode_weights`]) one weighting of the weighted structure search
/// ([`WeightedFit`]), the winners mixed; with [`Start::Modes`] the mixed model polished on the
/// free-run error ([`output_error::polish`]). In steps: each mode's effective fitting rows
/// checked ([`mode_samples`]) and its validation weights found ([`validation_weights`]), the
/// weighted search with the mixed model's validation run beside the refits
/// ([`validation_run`]), then the polish on the whole record ([`polish_refitted`]).
fn least_squares(
    data: &Dataset,
    spec: &SearchSpec,
    placed: &Placed,
    validation: Validation<'_>,
    progress: &dyn Progress,
) -> Result<MultiResult, MultiFitError> {
    let polish = placed
        .output_error
        .filter(|oe| oe.start == Start::Modes && !placed.axes.is_empty());
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let Scheduled {
        partition,
        signals: schedule_signals,
        values: xs,
    } = scheduled(&problem, &cols, placed)?;
    let boundaries: Vec<Vec<f64>> = partition
        .axes()
        .iter()
        .map(|a| a.boundaries().to_vec())
        .collect();
    let buffers: Vec<f64> = partition.axes().iter().map(Axis::buffer).collect();
    let weights = mode_weights(&partition, &xs, placed.local)?;
    if let SearchKind::Greedy(greedy) = placed.search {
        greedy.check()?;
    }
    // the largest parameter count among each mode's candidates
    let params = placed.search.max_params(&problem);
    let split = Split::new(&problem, &cols, data.records(), validation, params)?;
    let describe = |m: usize| partition.describe(m).unwrap_or_default();
    let samples = mode_samples(&weights, &split, problem.lag, params, describe)?;
    let val_weights = validation_weights(
        &weights,
        &split,
        &partition,
        &schedule_signals,
        placed.local,
    )?;
    let weighted = WeightedFit {
        problem: &problem,
        spec,
        cols: &cols,
        split: &split,
        validation,
        kind: placed.search,
        joint_nk: placed.joint_nk,
    };
    let weightings = (&weights[..], &val_weights[..]);
    let found = search_modes(&weighted, weightings, &partition, polish.as_ref(), progress)?;
    let (fitted, e) = found.beside?;
    let modes = found.entries.into_iter().zip(samples).enumerate();
    let modes = modes
        .map(|(m, (entries, samples))| ModeReport {
            description: describe(m),
            samples,
            leaderboard: entries.into_iter().map(|e| e.0).collect(),
        })
        .collect();
    let model = MultiModel::new(partition, found.winners)?;
    let (j, e_m) = finite_indices(&e)?;
    let Refinement {
        model,
        rejected,
        iterations,
    } = match &polish {
        Some(oe) => {
            let refitted = found.refitted.then_some(model);
            let records = (&cols[..], data.records());
            let polished =
                polish_refitted(refitted, fitted, records, problem.lag, spec, (oe, progress))?;
            let model = output_error::with_indices(polished.model, spec, j, e_m, e.len());
            Refinement { model, ..polished }
        }
        None => Refinement { model, ..fitted },
    };
    Ok(MultiResult {
        model,
        modes,
        boundaries,
        buffers,
        j,
        e_m,
        samples: e.len(),
        refitted: found.refitted,
        rejected,
        iterations,
    })
}

/// The result of [`search_modes`]: the weighted search's, with the mixed model's validation run
/// beside it.
type ModesFitted = Fitted<Result<(Refinement, Vec<f64>), MultiFitError>>;

/// The weighted structure search of every mode of `partition` (one weighting per mode: its
/// fitting `weights` and validation weights), with the mixed model's validation run
/// ([`validation_run`], one serial recursion on the winners fitted on the fitting rows) beside
/// the refits; a mode without a winner is an error naming it.
fn search_modes(
    weighted: &WeightedFit<'_>,
    (weights, val_weights): (&[Vec<f64>], &[Cow<'_, [f64]>]),
    partition: &Partition,
    polish: Option<&OutputError>,
    progress: &dyn Progress,
) -> Result<ModesFitted, MultiFitError> {
    let weightings: Vec<Weighting> = weights
        .iter()
        .zip(val_weights)
        .map(|(w, val)| Weighting {
            fit: Some(w),
            val: Some(val),
        })
        .collect();
    let records = (weighted.cols, weighted.split);
    weighted
        .fit(&weightings, progress, |winners| {
            let winners = MultiModel::new(partition.clone(), winners.to_vec())?;
            validation_run(winners, weighted.spec, records, polish, progress)
        })
        .map_err(|e| match e.reason {
            // a stopped search concerns no mode in particular
            IdentifyError::Cancelled => MultiFitError::Identify(IdentifyError::Cancelled),
            reason => MultiFitError::Mode {
                mode: e.weighting,
                description: partition.describe(e.weighting).unwrap_or_default(),
                reason,
            },
        })
}

/// Each mode's effective fitting rows `Σ w` (its `weights` over the fitting rows of `split`, the
/// rows of the records' initial windows below `lag` not fitted): at least
/// [`needed_samples`]`(params)`, else an error naming the mode (`describe`d).
fn mode_samples(
    weights: &[Vec<f64>],
    split: &Split<'_>,
    lag: usize,
    params: usize,
    describe: impl Fn(usize) -> String,
) -> Result<Vec<f64>, MultiFitError> {
    let fit_rows = split.fit_rows.clone();
    let mut samples = Vec::new();
    for (m, w) in weights.iter().enumerate() {
        let fitted = split.records.masked(Some(w), lag);
        let eff: f64 = fitted.as_deref().unwrap_or(w)[fit_rows.clone()]
            .iter()
            .sum();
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
    Ok(samples)
}

/// Each mode's weights on the validation rows of `split`: the training `weights` from the row
/// the validation columns start at when they are rows of the training record (the first row of
/// a tail, whose output schedule would read y(0) of the tail, is an initial condition, never
/// scored), else the `partition`'s weights of a separate validation record's schedule (the
/// signals `schedule_signals`, modes weighted as `local` says).
fn validation_weights<'w>(
    weights: &'w [Vec<f64>],
    split: &Split<'_>,
    partition: &Partition,
    schedule_signals: &[usize],
    local: LocalFit,
) -> Result<Vec<Cow<'w, [f64]>>, MultiFitError> {
    Ok(match split.val_offset {
        Some(from) => weights.iter().map(|w| Cow::Borrowed(&w[from..])).collect(),
        None => {
            let xs = schedule_values(&split.val_cols, schedule_signals);
            let separate = mode_weights(partition, &xs, local)?;
            separate.into_iter().map(Cow::Owned).collect()
        }
    })
}

/// The mixed model of the modes fitted on the fitting rows of `split` (`winners`), with `polish`
/// polished on its free-run error over those rows of `cols` ([`output_error::polish`]), and its
/// free-run errors on the validation rows: what the multiple model is scored by.
fn validation_run(
    winners: MultiModel,
    spec: &SearchSpec,
    (cols, split): (&[&[f64]], &Split<'_>),
    polish: Option<&OutputError>,
    progress: &dyn Progress,
) -> Result<(Refinement, Vec<f64>), MultiFitError> {
    let fit_rows = &split.fit_rows;
    let fitted = match polish {
        Some(oe) => {
            let fit_cols: Vec<&[f64]> = cols.iter().map(|c| &c[..fit_rows.end]).collect();
            let fit_records = split.records.cut(0..fit_rows.end);
            let records = (&fit_cols[..], &fit_records);
            output_error::polish(&winners, spec, records, fit_rows.start, (oe, progress))?
        }
        None => Refinement {
            model: winners,
            rejected: None,
            iterations: 0,
        },
    };
    let (val_cols, val_records) = (&split.val_cols, &split.val_records);
    let e = validation_errors(&fitted.model, val_cols, split.val_from, val_records)?;
    Ok((fitted, e))
}

/// The polished mixed model of [`Start::Modes`]: with `refitted` (the modes refitted on the whole
/// record `cols`) that model polished there from row `start` ([`output_error::polish`]), its
/// iterations added to those of `fitted` (the polish on the fitting rows, whose rejection is
/// reported first); without, `fitted` itself.
fn polish_refitted(
    refitted: Option<MultiModel>,
    fitted: Refinement,
    cols: (&[&[f64]], &Records),
    start: usize,
    spec: &SearchSpec,
    (oe, progress): (&OutputError, &dyn Progress),
) -> Result<Refinement, MultiFitError> {
    let Some(model) = refitted else {
        return Ok(fitted);
    };
    let whole = output_error::polish(&model, spec, cols, start, (oe, progress))?;
    Ok(Refinement {
        model: whole.model,
        rejected: fitted.rejected.or(whole.rejected),
        iterations: fitted.iterations + whole.iterations,
    })
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;
    use crate::identify::search::OrderRange;
    use crate::schedule::partition::PartitionError;
    use crate::schedule::spec::{Boundaries, LocalFit, ScheduleSpec, Zones};

    /// Counts the steps announced and the steps done.
    #[derive(Default)]
    struct Count {
        expected: AtomicUsize,
        done: AtomicUsize,
    }

    impl Progress for Count {
        fn expect(&self, steps: u64, _what: &str) {
            self.expected.fetch_add(steps as usize, Ordering::Relaxed);
        }

        fn tick(&self) {
            self.done.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// `y(k) = 0.5 y(k−1) + g u(k−1)`, the gain `g = gains[i]` with `i` the number of
    /// `switches` at or below `x(k)`; `x` and `u` uniform pseudo-random.
    fn switched(n: usize, switches: &[f64], gains: &[f64]) -> Dataset {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let u: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
        let x: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
        let mut y = vec![0.0; n];
        for k in 1..n {
            let g = gains[switches.iter().filter(|&&s| s <= x[k]).count()];
            y[k] = 0.5 * y[k - 1] + g * u[k - 1];
        }
        let names = vec!["u".into(), "x".into(), "y".into()];
        Dataset::new("switched", names, vec![u, x, y]).unwrap()
    }

    fn spec() -> SearchSpec {
        let spec = SearchSpec {
            n: OrderRange::single(1),
            p: OrderRange::single(0),
            ..SearchSpec::new("y", "u")
        };
        SearchSpec {
            carried: vec!["x".into()],
            ..spec
        }
    }

    fn multi(zones: Zones, buffer: f64) -> MultiSpec {
        MultiSpec {
            schedule: vec![ScheduleSpec {
                column: "x".into(),
                zones,
                buffer: Some(buffer),
            }],
            local: LocalFit::Hard,
            joint_nk: false,
            search: SearchKind::Exhaustive,
            output_error: None,
        }
    }

    #[test]
    fn boundaries_land_at_the_switches_one_at_a_time() {
        let data = switched(3000, &[0.3, 0.7], &[1.0, 3.0, -1.0]);
        let count = Count::default();
        let placed = place(
            &data,
            &spec(),
            &multi(Zones::Split(3), 0.01),
            Validation::Fraction(0.3),
            &count,
        )
        .unwrap();
        let Boundaries::Given(z) = &placed.axes[0].boundaries else {
            panic!("not placed: {:?}", placed.axes[0].boundaries)
        };
        assert_eq!(z.len(), 2);
        assert!(
            (z[0] - 0.3).abs() < 0.05 && (z[1] - 0.7).abs() < 0.05,
            "{z:?}"
        );
        // every candidate of both boundaries announced, then ticked
        let steps = 2 * split::SPLIT_CANDIDATES;
        assert_eq!(
            (count.expected.into_inner(), count.done.into_inner()),
            (steps, steps)
        );
    }

    #[test]
    fn given_zones_pass_through_and_bad_splits_are_errors() {
        let (spec, tail) = (spec(), Validation::Fraction(0.3));
        let placed =
            |data: &Dataset, zones: Zones| place(data, &spec, &multi(zones, 0.01), tail, &());
        let data = switched(600, &[0.62], &[1.0, 3.0]);
        let given = multi(Zones::Given(vec![0.5]), 0.01);
        assert_eq!(
            placed(&data, given.schedule[0].zones.clone()).unwrap(),
            Placed::new(&given, &[])
        );
        assert!(matches!(
            placed(&data, Zones::Split(1)),
            Err(MultiFitError::Partition(PartitionError::TooFewModes {
                modes: 1
            }))
        ));
        // 40 rows, 28 to fit: no boundary leaves both hard modes the 14 rows each needs
        let short = switched(40, &[0.62], &[1.0, 3.0]);
        let err = placed(&short, Zones::Split(2)).unwrap_err();
        assert!(
            matches!(&err, MultiFitError::Split { column, modes: 2, .. } if column == "x"),
            "{err}"
        );
        assert!(err.to_string().contains("use fewer modes"), "{err}");
        // and fit_multi reports the same
        let err = fit_multi(&short, &spec, &multi(Zones::Split(2), 0.01), tail, &()).unwrap_err();
        assert!(matches!(err, MultiFitError::Split { .. }), "{err}");
    }
}
