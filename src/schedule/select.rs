//! Choosing multiple-model settings (zones, buffers, local fits, orders) on the training record
//! alone, by **rolling-origin** validation: the validation tail of one split is a single short
//! window and its free-run J predicts the error on new data poorly (Cascaded Tanks), so the
//! setting is scored on several later windows instead, each by a model fitted only on the rows
//! before it.
//!
//! With `F` folds and a first fitting share `f`, the record `0..N` is cut at
//! `s_i = round(f N) + i · b`, `b = (N − round(f N)) / F`: fold `i` fits [`fit_multi`] (its own
//! structure search with a validation fraction inside the prefix `0..s_i`) and simulates the
//! mixed model free-run over `s_i..s_{i+1}` (the last fold to `N`), started from the measured
//! `max_lag` rows before `s_i`. The score pools every fold's errors:
//! `J_cv = sqrt(Σ_i Σ_k e_i(k)² / Σ_i n_i)`.

use super::local_fit::{MultiFitError, MultiSpec, fit_multi};
use super::mixing::Switching;
use crate::identify::IdentifyError;
use crate::identify::data::Dataset;
use crate::identify::metrics;
use crate::identify::search::{SearchSpec, Validation};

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
}

/// Scores the multiple-model setting `spec` + `multi` on `data` by rolling-origin validation
/// (module documentation). A fold whose fit fails fails the setting; a diverged simulation
/// gives `J_cv = ∞`.
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{OrderRange, SearchSpec};
/// use mmnarx::schedule::local_fit::{LocalFit, ModeSearch, MultiSpec, ScheduleSpec, Zones};
/// use mmnarx::schedule::select::{rolling_origin, RollingOrigin};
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
///     search: ModeSearch::Exhaustive,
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
        return Err(IdentifyError::Spec(format!(
            "rolling-origin validation needs at least one fold and a first share strictly between 0 and 1 (got {} folds, share {})",
            cv.folds, cv.first
        ))
        .into());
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
    for i in 0..cv.folds {
        let from = start + i * block;
        let to = if i + 1 == cv.folds { n } else { from + block };
        let fitted = fit_multi(
            &data.rows(0..from),
            spec,
            multi,
            Validation::Fraction(cv.inner),
            &|| {},
        )?;
        let lag = fitted.model.max_lag().min(from);
        let held = data.rows(from - lag..to);
        let cols = fitted.model.modes()[0]
            .columns(&held)
            .map_err(MultiFitError::Identify)?;
        let out = fitted.model.simulate(&cols, lag, Switching::Mixing, None)?;
        errors.extend(cols[0][lag..].iter().zip(&out.y[lag..]).map(|(m, s)| m - s));
    }
    let j = metrics::rmse(&errors);
    Ok(CvScore {
        j: if j.is_finite() { j } else { f64::INFINITY },
        e_m: metrics::max_abs(&errors),
        samples: errors.len(),
    })
}
