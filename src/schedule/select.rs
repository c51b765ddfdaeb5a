//! Choosing multiple-model settings (zones, buffers, local fits, orders) on the training record
//! alone, by **rolling-origin** validation: the validation tail of one split is a single short
//! window, and on a short record its free-run J can predict the error on new data poorly, so the
//! setting is scored on several later windows instead, each by a model fitted only on the rows
//! before it.
//!
//! With `F` folds and a first fitting share `f`, the record `0..N` is cut at
//! `s_i = round(f N) + i · b`, `b = (N − round(f N)) / F`: fold `i` fits [`fit_multi`] (its own
//! structure search with a validation fraction inside the prefix `0..s_i`) and simulates the
//! mixed model free-run over `s_i..s_{i+1}` (the last fold to `N`), started from the measured
//! `max_lag` rows before `s_i`. The score pools every fold's errors:
//! `J_cv = sqrt(Σ_i Σ_k e_i(k)² / Σ_i n_i)`.
//!
//! [`cross_validate`] scores any setting, least squares or output error, by blocked
//! cross-validation of the free run instead: every row of the record held out once.

use rayon::prelude::*;

use super::local_fit::{dispatch, fit_multi, place};
use super::mixing::{MultiModel, Switching};
use super::output_error::{chain, checked, global_search, polished};
use super::partition::Partition;
use super::spec::{
    MultiFitError, MultiSpec, OutputError, Placed, Scheduled, Start, mode_weights, scheduled,
    with_schedule_signals,
};
use crate::identify::IdentifyError;
use crate::identify::data::Dataset;
use crate::identify::fit::Columns;
use crate::identify::metrics;
use crate::identify::model::LocalModel;
use crate::identify::records::Records;
use crate::identify::regressors::Structure;
use crate::identify::search::{self, Problem, SearchSpec, Validation};
use crate::progress::Progress;

/// How a setting is scored by [`rolling_origin`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollingOrigin {
    /// Number of held-out windows `F ≥ 1`.
    pub folds: usize,
    /// Share of the record in the first fitting prefix, `0 < f < 1`.
    pub first: f64,
    /// Validation fraction of each fold's own structure search inside its prefix.
    pub inner: f64,
}

/// The pooled free-run errors of a setting over the held-out windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvScore {
    /// `J_cv`, the RMS of all held-out free-run errors.
    pub j: f64,
    /// The largest absolute held-out error.
    pub e_m: f64,
    /// Scored samples.
    pub samples: usize,
    /// Parameters of the model scored (all modes'; in the last fold if the folds differ).
    pub params: usize,
    /// The structure every fold refitted, for a single model ([`cross_validate`]; `None` for a
    /// model with per-mode structures and for [`rolling_origin`], whose folds choose their own).
    pub structure: Option<Structure>,
}

/// Scores the multiple-model setting `spec` + `multi` on `data` by rolling-origin validation
/// (module documentation). A fold whose fit fails fails the setting; a diverged simulation
/// gives `J_cv = ∞`.
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec};
/// use mmnarx::schedule::select::{rolling_origin, RollingOrigin};
/// use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};
/// // y(k) = 0.5 y(k-1) + g u(k-1), the gain g = 1 for u(k) < 0 and 2 for u(k) ≥ 0: noise-free
/// let u: Vec<f64> = (0..2000).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 2000];
/// for k in 1..2000 { y[k] = 0.5 * y[k - 1] + if u[k] < 0.0 { 1.0 } else { 2.0 } * u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let spec = SearchSpec { n: OrderRange::single(1), p: OrderRange::single(0), ..SearchSpec::new("y", "u") };
/// let multi = MultiSpec {
///     schedule: vec![ScheduleSpec { column: "u".into(), zones: Zones::Given(vec![-0.01]), buffer: Some(0.001) }],
///     local: LocalFit::Hard,
///     joint_nk: false,
///     search: SearchKind::Exhaustive,
///     output_error: None,
/// };
/// let cv = RollingOrigin { folds: 3, first: 0.5, inner: 0.3 };
/// let score = rolling_origin(&data, &spec, &multi, cv)?;
/// assert_eq!(score.samples, 1000); // the three windows cover the second half
/// assert!(score.j < 1e-9, "{score:?}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn rolling_origin(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    cv: RollingOrigin,
) -> Result<CvScore, MultiFitError> {
    let n = data.len();
    if cv.folds == 0 || !(cv.first > 0.0 && cv.first < 1.0) {
        return Err(MultiFitError::RollingOrigin {
            folds: cv.folds,
            share: cv.first,
        });
    }
    let start = (n as f64 * cv.first).round() as usize;
    let block = (n - start) / cv.folds;
    if block == 0 {
        return Err(IdentifyError::TooFewSamples {
            what: format!("{} held-out windows after the first {start} rows", cv.folds),
            needed: start.saturating_add(cv.folds),
            available: n,
        }
        .into());
    }
    let mut errors = Vec::new();
    let mut params = 0;
    for i in 0..cv.folds {
        let from = start + i * block;
        let to = if i + 1 == cv.folds { n } else { from + block };
        let fitted = fit_multi(
            &data.rows(0..from),
            spec,
            multi,
            Validation::Fraction(cv.inner),
            &(),
        )?;
        let lag = fitted.model.max_lag().min(from);
        let held = data.rows(from - lag..to);
        let cols = fitted.model.modes()[0]
            .columns(&held)
            .map_err(MultiFitError::Identify)?;
        // restarted at every record the window holds, their initial rows not scored
        let records = held.records();
        let out = fitted
            .model
            .simulate_records(&cols, lag, records, Switching::Mixing)?;
        params = fitted.model.parameters().len();
        let scored = (lag..out.y.len()).filter(|&k| !records.initial(k, lag));
        errors.extend(scored.map(|k| cols[0][k] - out.y[k]));
    }
    let j = metrics::rmse(&errors);
    Ok(CvScore {
        j: if j.is_finite() { j } else { f64::INFINITY },
        e_m: metrics::max_abs(&errors),
        samples: errors.len(),
        params,
        structure: None,
    })
}

/// Scores the setting `spec` + `multi` (least squares or output error, `multi.schedule` may be
/// empty: the single model) by **blocked cross-validation of the free run** over the training
/// record alone: the rows after the largest lag are cut into `folds` contiguous blocks; for
/// block `i` the structures (chosen once, as [`fit_multi`] chooses them) are refitted by least
/// squares without the rows whose regressors reach into the block, with output error the
/// refinements run with the block's errors weighted 0, and the model is then simulated free-run
/// over the **whole** record (from the
/// measured initial rows, inputs only: the block's measured outputs are never read) and scored
/// on the block. `J_cv` pools the squared errors of all blocks. Split boundaries
/// ([`Zones::Split`](super::spec::Zones::Split)) are placed once on the whole record, as
/// the structures are chosen. Unlike a validation tail, every
/// row is held out once, which matters on a record as short as Cascaded Tanks' (1024 rows, two
/// overflow episodes).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec};
/// use mmnarx::schedule::select::cross_validate;
/// use mmnarx::schedule::spec::{LocalFit, MultiSpec, OutputError};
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
///     search: SearchKind::Exhaustive,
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
    cross_validate_from(data, spec, multi, (folds, 0), &())
}

/// [`cross_validate`] with `folds` blocks cut from the rows after `origin` (or after the
/// setting's own largest lag, if that is larger), so that settings of different lags are scored
/// on the same rows: the free run still starts from the model's own first rows, and the rows
/// before the origin (of every record) are simulated but not scored. The structure search
/// reports to `progress` and stops when it is [cancelled](Progress::cancelled).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchSpec};
/// use mmnarx::schedule::select::{cross_validate, cross_validate_from};
/// use mmnarx::schedule::spec::{LocalFit, MultiSpec};
/// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 400];
/// for k in 1..400 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let spec = SearchSpec { n: OrderRange::single(1), p: OrderRange::single(0), ..SearchSpec::new("y", "u") };
/// let multi = MultiSpec {
///     schedule: vec![], local: LocalFit::Weighted, joint_nk: false,
///     search: Default::default(), output_error: None,
/// };
/// // the model's lag is 1: from origin 12 on, 388 rows in four blocks of 97
/// assert_eq!(cross_validate(&data, &spec, &multi, 4)?.samples, 399);
/// let score = cross_validate_from(&data, &spec, &multi, (4, 12), &())?;
/// assert_eq!(score.samples, 388);
/// assert_eq!(score.structure.map(|s| (s.n, s.p, s.nk)), Some((1, 0, 1)));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn cross_validate_from(
    data: &Dataset,
    spec: &SearchSpec,
    multi: &MultiSpec,
    (folds, origin): (usize, usize),
    progress: &dyn Progress,
) -> Result<CvScore, MultiFitError> {
    let spec = &with_schedule_signals(spec, multi);
    let oe = multi
        .output_error
        .map(|oe| checked(&oe, spec))
        .transpose()?;
    let validation = Validation::Fraction(0.3);
    // split boundaries, like the structures, are placed once on the whole record
    let placed = &place(data, spec, multi, validation, progress)?;
    let problem = Problem::new(spec)?;
    let cols = problem.columns(data)?;
    let n = data.len();
    let lag = problem.lag;
    let origin = origin.max(lag);
    let needed = folds
        .checked_mul(2)
        .and_then(|rows| rows.checked_add(origin));
    if folds < 2 || needed.is_none_or(|needed| n < needed) {
        return Err(MultiFitError::BlockedFolds {
            folds,
            lag: origin,
            rows: n,
        });
    }
    let scheduled = if placed.axes.is_empty() {
        None
    } else {
        Some(scheduled(&problem, &cols, placed)?)
    };
    let setting = (placed, scheduled.as_ref(), oe.as_ref());
    let start = Structures::chosen(data, spec, setting, validation, progress)?;
    let frame = Frame {
        cols: &cols,
        columns: Columns {
            dict: &problem.dictionary,
            columns: &cols,
        },
        records: data.records(),
        lag,
        oe: oe.as_ref(),
        partition: scheduled.as_ref().map(|s| &s.partition),
    };
    let block = (n - origin) / folds;
    let scored: Vec<(Vec<f64>, usize)> = (0..folds)
        .into_par_iter()
        .map(|i| {
            let from = origin + i * block;
            let to = if i + 1 == folds { n } else { from + block };
            let model = start.refitted(i, from..to, &frame)?;
            // several records: every free run restarted at each record, its initial rows not
            // scored (a block a boundary cuts is scored as two runs)
            let records = frame.records;
            let out = model.simulate_records(&cols, lag, records, Switching::Mixing)?;
            // every record's first `origin` rows unscored, whatever the model's own lag, so
            // that settings of different lags are scored on the same rows
            let scored = (from..to).filter(|&k| !records.initial(k, origin));
            let errors = scored.map(|k| cols[0][k] - out.y[k]).collect();
            Ok((errors, model.parameters().len()))
        })
        .collect::<Result<_, MultiFitError>>()?;
    let params = scored.last().map_or(0, |(_, p)| *p);
    let errors: Vec<f64> = scored.into_iter().flat_map(|(e, _)| e).collect();
    let j = metrics::rmse(&errors);
    Ok(CvScore {
        j: if j.is_finite() { j } else { f64::INFINITY },
        e_m: if j.is_finite() {
            metrics::max_abs(&errors)
        } else {
            f64::INFINITY
        },
        samples: errors.len(),
        params,
        structure: match &start {
            Structures::Global(model) => Some(model.structure),
            Structures::Modes(..) => None,
        },
    })
}

/// What every fold of a cross-validation reads: the record (its signal columns, as `columns`
/// with the problem's dictionary too, and its records), the largest lag, the checked
/// output-error settings and the partition.
struct Frame<'a> {
    cols: &'a [&'a [f64]],
    columns: Columns<'a>,
    records: &'a Records,
    lag: usize,
    oe: Option<&'a OutputError>,
    partition: Option<&'a Partition>,
}

/// The structures a cross-validation refits in every fold.
enum Structures {
    /// The global model's (fitted on the search's fitting rows).
    Global(LocalModel),
    /// Every mode's own, with the modes' least-squares weights over the record.
    Modes(MultiModel, Vec<Vec<f64>>),
}

impl Structures {
    /// The structures of the setting `placed` (its partition `scheduled`, its output-error
    /// settings `oe`), chosen once as [`fit_multi`] chooses them (κ scored as `validation`
    /// says): every mode's own for least squares or output error from the modes, else the
    /// global model's. The search reports to `progress`.
    fn chosen(
        data: &Dataset,
        spec: &SearchSpec,
        (placed, scheduled, oe): (&Placed, Option<&Scheduled>, Option<&OutputError>),
        validation: Validation<'_>,
        progress: &dyn Progress,
    ) -> Result<Self, MultiFitError> {
        Ok(match scheduled {
            Some(sch) if oe.is_none_or(|oe| oe.start == Start::Modes) => {
                let no_refit = SearchSpec {
                    refit: false,
                    ..spec.clone()
                };
                let least_squares = placed.least_squares();
                let found = dispatch(data, &no_refit, &least_squares, validation, progress)?;
                let weights = mode_weights(&sch.partition, &sch.values, placed.local)?;
                Structures::Modes(found.model, weights)
            }
            _ => {
                let found = global_search(data, spec, placed.search, validation, progress)?;
                Structures::Global(found.model)
            }
        })
    }

    /// The model of fold `fold`, which holds out the rows `held`: these structures refitted by
    /// least squares without the rows whose regressors read the block (nor, with several
    /// records, the rows of a record's initial window), then with output error refined with the
    /// block's errors weighted 0. The refits keep every mode's structure, so a mixed model stays
    /// valid.
    fn refitted(
        &self,
        fold: usize,
        held: std::ops::Range<usize>,
        frame: &Frame<'_>,
    ) -> Result<MultiModel, MultiFitError> {
        let Frame {
            cols,
            columns,
            records,
            lag,
            oe,
            partition,
        } = *frame;
        let (from, to) = (held.start, held.end);
        let n = cols.first().map_or(0, |c| c.len());
        let held = |k: usize, upto: usize| k >= from && k < upto;
        let boundary = |k: usize| if records.initial(k, lag) { 0.0 } else { 1.0 };
        let refit_failed = || MultiFitError::FoldRefit { fold, from, to };
        let oe_rows: Vec<f64> = (0..n)
            .map(|k| if held(k, to) { 0.0 } else { 1.0 })
            .collect();
        Ok(match self {
            Structures::Global(found) => {
                let ls: Vec<f64> = (0..n)
                    .map(|k| if held(k, to + lag) { 0.0 } else { boundary(k) })
                    .collect();
                let mut global = found.clone();
                if !search::refit(&mut global, columns, lag..n, Some(&ls)) {
                    return Err(refit_failed());
                }
                match oe {
                    Some(oe) => {
                        let weights = (oe, Some(&oe_rows[..]));
                        chain(&global, partition, (cols, records), lag, weights, &())?.model
                    }
                    None => MultiModel::single(global),
                }
            }
            Structures::Modes(found, weights) => {
                let mut least_squares = found.clone();
                for (mode, w) in least_squares.modes_mut().iter_mut().zip(weights) {
                    let ls: Vec<f64> = (0..n)
                        .map(|k| {
                            if held(k, to + lag) {
                                0.0
                            } else {
                                w[k] * boundary(k)
                            }
                        })
                        .collect();
                    if !search::refit(mode, columns, lag..n, Some(&ls)) {
                        return Err(refit_failed());
                    }
                }
                match oe {
                    Some(oe) => {
                        let weights = (oe, Some(&oe_rows[..]));
                        polished(&least_squares, (cols, records), lag, weights, &())?.model
                    }
                    None => least_squares,
                }
            }
        })
    }
}
