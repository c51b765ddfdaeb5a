//! Boundaries placed where they lower the training error most: **greedy error-driven
//! splitting** ([`Zones::Split`]), the way regression trees (CART) and local model trees
//! (LOLIMOT, Nelles 2001) grow theirs.
//!
//! [`Zones::Auto`] clusters the scheduling values and never looks at the dynamics: it cuts the
//! range where the data are dense, which need not be where the plant changes. Splitting asks the
//! model instead. Boundaries are placed
//! one at a time; each is the candidate that gives the fitted multiple model (the whole fit of
//! [`fit_multi`](super::local_fit::fit_multi): per-mode searches and least squares, or the output-error fit, on the fitting
//! rows only) the smallest **free-run RMSE over the fitting rows**. The validation rows are not
//! read, so the validation J of the final fit still scores the whole setting honestly, and the
//! number of modes and the buffer stay settings to choose on it.
//!
//! Candidates: the 5 %, 10 %, …, 95 % quantiles of the scheduling values over the fitting rows
//! ([`SPLIT_CANDIDATES`] of them; repeated values tried once); a candidate whose partition is
//! invalid (inside the buffer of a placed boundary) or whose fit fails is skipped. Axes are
//! split in order, all boundaries of one before the next; an axis not split yet is left out of
//! the partition. Ties go to the lower candidate. Each boundary costs one fit per candidate
//! (in parallel).
//!
//! ```
//! use mmnarx::identify::data::Dataset;
//! use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec, Validation};
//! use mmnarx::schedule::local_fit::fit_multi;
//! use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};
//! // y(k) = 0.5 y(k-1) + g u(k-1), the gain g = 1 while x(k) < 0.62 and 3 above
//! let n = 2000;
//! let mut seed = 7_u64;
//! let mut draw = || { seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (seed >> 11) as f64 / (1u64 << 53) as f64 };
//! let u: Vec<f64> = (0..n).map(|_| draw() - 0.5).collect();
//! let x: Vec<f64> = (0..n).map(|_| draw()).collect();
//! let mut y = vec![0.0; n];
//! for k in 1..n { y[k] = 0.5 * y[k - 1] + if x[k] < 0.62 { 1.0 } else { 3.0 } * u[k - 1]; }
//! let data = Dataset::new("doc", vec!["u".into(), "x".into(), "y".into()], vec![u, x, y])?;
//! let spec = SearchSpec { n: OrderRange::single(1), p: OrderRange::single(0), ..SearchSpec::new("y", "u") };
//! let multi = MultiSpec {
//!     schedule: vec![ScheduleSpec { column: "x".into(), zones: Zones::Split(2), buffer: Some(0.01) }],
//!     local: LocalFit::Hard,
//!     joint_nk: false,
//!     search: SearchKind::Exhaustive,
//!     output_error: None,
//! };
//! let found = fit_multi(&data, &spec, &multi, Validation::Fraction(0.3), &())?;
//! let z = found.boundaries[0][0];
//! assert!((z - 0.62).abs() < 0.05, "boundary {z}"); // the candidates are 0.05 apart
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::ops::Range;

use rayon::prelude::*;

use super::partition::PartitionError;
use super::spec::{MultiFitError, MultiSpec, Placed, Zones};
use crate::progress::Progress;

/// Candidate boundaries tried per split boundary: the 5 %, 10 %, …, 95 % quantiles.
pub const SPLIT_CANDIDATES: usize = 19;

/// The modes asked for on each axis of `multi` (`None` for an axis not split), or `None` when no
/// axis is split. Fewer than 2 modes on a split axis is an error.
pub(crate) fn wanted(multi: &MultiSpec) -> Result<Option<Vec<Option<usize>>>, MultiFitError> {
    let wanted: Vec<Option<usize>> = multi
        .schedule
        .iter()
        .map(|s| match s.zones {
            Zones::Split(k) => Some(k),
            _ => None,
        })
        .collect();
    if wanted.iter().all(Option::is_none) {
        return Ok(None);
    }
    if let Some(&modes) = wanted.iter().flatten().find(|&&k| k < 2) {
        return Err(PartitionError::TooFewModes { modes }.into());
    }
    Ok(Some(wanted))
}

/// `multi` with every split axis given the boundaries the module documentation places: axis `i`
/// split into `wanted[i]` modes ([`wanted`]), its candidates the quantiles of its schedule
/// values `values[i]` over `fit_rows`, each trial setting scored by `score` (its training
/// free-run RMSE; `None` for a trial that cannot be fitted). `progress` is told every
/// boundary's candidates, then ticks once per candidate and boundary ([`SPLIT_CANDIDATES`] times per boundary), skipped candidates
/// included.
pub(crate) fn place(
    multi: &MultiSpec,
    wanted: &[Option<usize>],
    values: &[Vec<f64>],
    fit_rows: Range<usize>,
    progress: &dyn Progress,
    score: impl Fn(&Placed) -> Option<f64> + Sync,
) -> Result<Placed, MultiFitError> {
    let boundaries: usize = wanted.iter().flatten().map(|modes| modes - 1).sum();
    progress.expect((boundaries * SPLIT_CANDIDATES) as u64, "split candidates");
    let mut placed: Vec<Vec<f64>> = vec![Vec::new(); multi.schedule.len()];
    for (axis, modes) in wanted.iter().enumerate() {
        let Some(modes) = *modes else { continue };
        let candidates = quantiles(&values[axis], fit_rows.clone());
        if modes > candidates.len() + 1 {
            return Err(MultiFitError::Split {
                column: multi.schedule[axis].column.clone(),
                modes,
                reason: format!(
                    "at most {} modes: its fitting values give {} distinct candidate boundaries",
                    candidates.len() + 1,
                    candidates.len()
                ),
            });
        }
        for boundary in 1..modes {
            let scored: Vec<(f64, f64)> = candidates
                .par_iter()
                .filter_map(|&z| {
                    let trial = (!placed[axis].contains(&z)).then(|| {
                        let mut b = placed.clone();
                        b[axis].push(z);
                        b[axis].sort_by(f64::total_cmp);
                        Placed::new(multi, &b)
                    });
                    let j = trial.as_ref().and_then(&score);
                    progress.tick();
                    j.map(|j| (j, z))
                })
                .collect();
            // repeated quantiles were tried once: the bar still counts every candidate
            for _ in candidates.len()..SPLIT_CANDIDATES {
                progress.tick();
            }
            let best = scored
                .iter()
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
                .ok_or_else(|| MultiFitError::Split {
                    column: multi.schedule[axis].column.clone(),
                    modes,
                    reason: format!(
                        "no candidate (the 5–95 % quantiles of its fitting values) gives a usable fit for boundary {boundary} after {:?}: use fewer modes, a narrower buffer, or give the boundaries",
                        placed[axis]
                    ),
                })?;
            placed[axis].push(best.1);
            placed[axis].sort_by(f64::total_cmp);
        }
    }
    Ok(Placed::new(multi, &placed))
}

/// The distinct 5 %, 10 %, …, 95 % quantiles of `values[rows]`, ascending.
fn quantiles(values: &[f64], rows: Range<usize>) -> Vec<f64> {
    let mut v: Vec<f64> = values.get(rows).unwrap_or_default().to_vec();
    v.sort_by(f64::total_cmp);
    let mut q: Vec<f64> = (1..=SPLIT_CANDIDATES)
        .filter_map(|i| {
            let at = (i as f64 / (SPLIT_CANDIDATES + 1) as f64 * (v.len() as f64 - 1.0)).round();
            v.get(at as usize).copied()
        })
        .collect();
    q.dedup();
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_candidates_by_hand() {
        let v: Vec<f64> = (0..100).map(f64::from).collect();
        // the i/20 quantile of 0..=99 is the value at round(i/20 · 99)
        let q = quantiles(&v, 0..100);
        assert_eq!(q.len(), SPLIT_CANDIDATES);
        assert_eq!(q[0], 5.0); // round(4.95)
        assert_eq!(q[9], 50.0); // round(49.5)
        assert_eq!(q[18], 94.0); // round(94.05)
        // only the rows asked for; repeated values once
        assert_eq!(quantiles(&v, 0..1), [0.0]);
        assert_eq!(quantiles(&[2.0; 50], 0..50), [2.0]);
        assert!(quantiles(&v, 200..300).is_empty());
    }
}
