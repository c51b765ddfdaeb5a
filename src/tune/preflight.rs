//! Checks of a model, bounds and reference before a loop starts: what would make the loop fail
//! for a reason the tuner cannot remove, said in words.

use crate::control::anti_windup::Bounds;
use crate::schedule::mixing::MultiModel;

use super::baseline::SteadyMap;

/// Warnings about running `model` within `bounds` on `reference`, each one sentence naming its
/// cause (empty when nothing is wrong):
///
/// * the reference leaves the output range the model was trained on (the model extrapolates);
/// * a mode is not minimum-phase in the middle of its zone, the other inputs at mid-range (a zero
///   of its control polynomial on or outside the unit circle, [`LocalModel::control_zero_moduli`](crate::identify::model::LocalModel::control_zero_moduli)):
///   its inverse is unstable there;
/// * the steady control that holds a reference value at mid-range inputs lies outside the
///   bounds: that reference is unreachable there.
///
/// ```
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// use mmnarx::control::anti_windup::Bounds;
/// use mmnarx::schedule::mixing::MultiModel;
/// use mmnarx::tune::preflight::warnings;
/// // y(k) = 0.5 y(k−1) + u(k−1): steady y = 2u, trained on y in [0, 2]
/// let model = MultiModel::single(LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![0.5, 1.0], indices: Default::default(),
///     ranges: vec![Range { min: 0.0, max: 2.0 }; 2] });
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// assert!(warnings(&model, b, &[1.0, 1.5]).is_empty());
/// let w = warnings(&model, b, &[1.0, 3.0]);
/// assert_eq!(w.len(), 2, "{w:?}"); // outside the trained range, and needs u = 1.5
/// ```
pub fn warnings(model: &MultiModel, bounds: Bounds, reference: &[f64]) -> Vec<String> {
    let mut out = Vec::new();
    let first = &model.modes()[0];
    let name = &first.signals[0].name;
    let range = first.ranges[0];
    if let Some((k, r)) = reference
        .iter()
        .enumerate()
        .find(|(_, r)| **r < range.min || **r > range.max)
    {
        out.push(format!(
            "the reference leaves the range of {name} the model was trained on, [{}, {}], at step {k} (r = {r}): the model is extrapolated there",
            range.min, range.max
        ));
    }
    let mid: Vec<f64> = first.ranges.iter().map(|r| 0.5 * (r.min + r.max)).collect();
    for (m, mode) in model.modes().iter().enumerate() {
        let at = zone_middle(model, m, &mid);
        let lag = mode.max_lag();
        let columns: Vec<Vec<f64>> = at.iter().map(|&v| vec![v; lag + 1]).collect();
        let cols: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
        let zero = mode
            .control_zero_moduli(&cols, lag)
            .into_iter()
            .fold(0.0, f64::max);
        if zero >= 1.0 {
            out.push(format!(
                "local model {} has a control zero of modulus {zero:.3} ≥ 1 in the middle of its zone (other inputs at mid-range): its inverse is unstable there (an invertible search checks the rows of each mode's own data only)",
                m + 1
            ));
        }
    }
    if let Ok(map) = SteadyMap::new(model) {
        let mut w = map.scratch();
        let inputs = &mid[2.min(mid.len())..];
        let (lo, hi) = reference
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                (a.min(*r), b.max(*r))
            });
        for r in [lo, hi] {
            if let Some(u) = map.control(inputs, r, &mut w)
                && (u < bounds.min() || u > bounds.max())
            {
                out.push(format!(
                    "holding {name} at {r} takes u = {u:.4} at mid-range inputs, outside the bounds [{}, {}]: that reference is unreachable there",
                    bounds.min(),
                    bounds.max()
                ));
                break;
            }
        }
    }
    out
}

/// The signal values at which mode `m` is checked: `mid` (every signal at the middle of its
/// trained range) with each scheduling signal moved to the middle of the mode's zone on that
/// axis, cut to the signal's trained range.
fn zone_middle(model: &MultiModel, m: usize, mid: &[f64]) -> Vec<f64> {
    use crate::schedule::mixing::ScheduleSource;
    let mut at = mid.to_vec();
    let (Some(partition), first) = (model.partition(), &model.modes()[0]) else {
        return at;
    };
    let Ok(cell) = partition.cell(m) else {
        return at;
    };
    for ((axis, &zone), source) in partition
        .axes()
        .iter()
        .zip(&cell)
        .zip(model.schedule_sources())
    {
        let s = match source {
            ScheduleSource::Input { signal } => *signal,
            ScheduleSource::Output => 0,
        };
        if let (Ok((lo, hi)), Some(r), Some(v)) =
            (axis.zone_range(zone), first.ranges.get(s), at.get_mut(s))
        {
            let (lo, hi) = (lo.max(r.min), hi.min(r.max));
            if lo <= hi {
                *v = 0.5 * (lo + hi);
            }
        }
    }
    at
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::model::{LocalModel, Range};
    use crate::identify::regressors::{Role, Signal, Structure, dictionary};
    use crate::schedule::partition::{Axis, Partition};

    /// `y(k) = 0.5 y(k−1) + u(k−1) + 0.15 x(k−2) u(k−2)`, scheduled on x at 8: the control
    /// polynomial `1 + 0.15 x z⁻¹` has its zero at `−0.15 x`, inside the unit circle at the
    /// middle of the trained range (x = 5: 0.75) and of the first zone (x = 4: 0.6), outside in
    /// the middle of the second zone [8, 10] (x = 9: 1.35).
    #[test]
    fn each_mode_is_checked_in_the_middle_of_its_own_zone() {
        let signal = |name: &str, role| Signal {
            name: name.into(),
            role,
        };
        let mode = LocalModel {
            signals: vec![
                signal("y", Role::Output),
                signal("u", Role::Control),
                signal("x", Role::Input),
            ],
            // u, x, u·x
            dictionary: dictionary(&[1, 2], 2).into_iter().take(3).collect(),
            structure: Structure {
                n: 1,
                p: 1,
                nk: 1,
                l: 3,
                intercept: false,
            },
            theta: vec![0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.15],
            indices: Default::default(),
            ranges: vec![
                Range {
                    min: 0.0,
                    max: 10.0
                };
                3
            ],
        };
        let partition = Partition::new(vec![Axis::new("x", vec![8.0], 0.5).unwrap()]).unwrap();
        let model = MultiModel::new(partition, vec![mode.clone(), mode]).unwrap();
        let w = warnings(&model, Bounds::new(0.0, 10.0).unwrap(), &[5.0]);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("local model 2 has a control zero of modulus 1.350"),
            "{w:?}"
        );
    }
}
