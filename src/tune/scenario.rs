//! The runs a controller is tuned on: exogenous inputs and a reference, taken from a validation
//! record or, without one, made from the model's trained ranges.

use crate::identify::data::Dataset;
use crate::schedule::mixing::{MultiModel, Switching};

use super::TuneError;
use super::perturbed::Exogenous;

/// One simulated run: the model's exogenous inputs and the reference to track.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Inputs and initial values.
    pub exogenous: Exogenous,
    /// `r(k)`, one per sample; the run lasts this long.
    pub reference: Vec<f64>,
}

/// Levels of the step reference, as fractions of a span: up, down across the middle, to the
/// extremes and back (every level change of the sequence differs in size and sign).
const LEVELS: [f64; 8] = [0.5, 0.7, 0.3, 0.6, 0.2, 0.8, 0.4, 0.5];

/// Dominant time constant `τ = −1 / ln ρ` in samples of the model's slowest open-loop root
/// (largest modulus `ρ` over the modes' characteristic roots, at least 1 sample; an unstable or
/// integrating mode counts as 50 samples).
///
/// ```
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// use mmnarx::schedule::mixing::MultiModel;
/// use mmnarx::tune::scenario::time_constant;
/// // y(k) = e^{−1/4} y(k−1) + u(k−1): τ = 4 samples
/// let model = LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![(-0.25f64).exp(), 1.0], indices: Default::default(),
///     ranges: vec![Range { min: -1.0, max: 1.0 }; 2] };
/// assert!((time_constant(&MultiModel::single(model)) - 4.0).abs() < 1e-9);
/// ```
pub fn time_constant(model: &MultiModel) -> f64 {
    let rho = model
        .modes()
        .iter()
        .flat_map(|m| m.root_moduli())
        .fold(0.0, f64::max);
    if rho >= 1.0 || !rho.is_finite() {
        50.0
    } else if rho <= (-1.0f64).exp() {
        1.0
    } else {
        (-1.0 / rho.ln()).min(50.0)
    }
}

/// Length of one reference level: ten dominant time constants plus the input delay, at least
/// 40 samples.
fn segment(model: &MultiModel) -> usize {
    let nk = model.modes().first().map_or(1, |m| m.structure.nk);
    ((10.0 * time_constant(model)).ceil() as usize + nk).max(40)
}

/// A step reference of `LEVELS` over `[lo, hi]`, `seg` samples per level.
fn steps(lo: f64, hi: f64, seg: usize) -> Vec<f64> {
    LEVELS
        .iter()
        .flat_map(|f| std::iter::repeat_n(lo + f * (hi - lo), seg))
        .collect()
}

/// The `q`-quantile of `x` (nearest rank on a sorted copy; finite values only).
fn quantile(x: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Scenarios from a validation record: its rows cut into at most `count` consecutive runs of
/// at most `max_len` samples spread evenly over the record (several records, [`Dataset::records`]:
/// each run inside one, moved back from a record's end to fit, no longer than the shortest), each with the record's exogenous
/// inputs (every model signal but the output and the control) and, as an output disturbance,
/// the model's free-run error on the record `y − ŷ` (the measured model error), starting from
/// the record's output and control at its first row. The reference is `reference` (repeated or cut to each run's
/// length) when given, else a step sequence over the record's 10–90 % output quantiles with
/// levels ten dominant time constants long ([`time_constant`]).
pub fn from_record(
    model: &MultiModel,
    data: &Dataset,
    reference: Option<&[f64]>,
    max_len: usize,
    count: usize,
) -> Result<Vec<Scenario>, TuneError> {
    let signals = &model.modes()[0].signals;
    let col = |name: &str| data.column(name).map_err(TuneError::Data);
    let y = col(&signals[0].name)?;
    let u = col(&signals[1].name)?;
    let inputs: Vec<&[f64]> = signals[2..]
        .iter()
        .map(|s| col(&s.name))
        .collect::<Result<_, _>>()?;
    let n = data.len();
    let residual = free_run_error(model, data)?;
    let seg = segment(model);
    let min_len = 4 * seg;
    if n < min_len.min(max_len) {
        return Err(TuneError::TooShort {
            rows: n,
            needed: min_len.min(max_len),
        });
    }
    let records = data.records().ranges();
    let shortest = records.iter().map(|r| r.len()).min().unwrap_or(n);
    let len = max_len.min(shortest);
    let runs = count.max(1).min(n / len).max(1);
    let stride = if runs > 1 { (n - len) / (runs - 1) } else { 0 };
    // the start of the run from `start` moved into the record it starts in
    let within = |start: usize| {
        records
            .iter()
            .find(|r| r.contains(&start))
            .map_or(start, |r| start.min(r.end - len))
    };
    let (lo, hi) = (quantile(y, 0.1), quantile(y, 0.9));
    let levels = steps(lo, hi, seg);
    (0..runs)
        .map(|i| {
            let start = within(i * stride);
            let rows = start..start + len;
            let reference = match reference {
                Some(r) if !r.is_empty() => r.iter().cycle().take(len).copied().collect(),
                _ => levels.iter().cycle().take(len).copied().collect(),
            };
            let first = |c: &[f64]| c[start];
            if !first(y).is_finite() || !first(u).is_finite() {
                return Err(TuneError::NonFinite { row: start + 2 });
            }
            Ok(Scenario {
                exogenous: Exogenous {
                    inputs: inputs.iter().map(|c| c[rows.clone()].to_vec()).collect(),
                    y0: first(y),
                    u0: first(u),
                    disturbance: residual[rows.clone()].to_vec(),
                },
                reference,
            })
        })
        .collect()
}

/// A scenario from the model file alone: every input held at the middle of its trained range,
/// except the schedule inputs, which sweep their trained range once up and down (a triangle over
/// the run), so that the run crosses every mode; the reference steps over 20 % of the output's
/// trained range around the middle of that range or the first value of `reference`
/// (`LEVELS`), or is `reference` when that varies. It starts at rest at
/// the first reference level.
pub(crate) fn from_model(model: &MultiModel, reference: Option<&[f64]>) -> Vec<Scenario> {
    let first = &model.modes()[0];
    let ranges = &first.ranges;
    let (ylo, yhi) = (ranges[0].min, ranges[0].max);
    let seg = segment(model);
    let varies = |r: &[f64]| {
        r.iter()
            .any(|v| (v - r[0]).abs() > 1e-12 * (1.0 + r[0].abs()))
    };
    let reference: Vec<f64> = match reference {
        Some(r) if !r.is_empty() && varies(r) => r.to_vec(),
        _ => {
            let span = 0.2 * (yhi - ylo);
            let mid = match reference {
                Some(r) if !r.is_empty() => r[0],
                _ => 0.5 * (ylo + yhi),
            };
            steps(mid - 0.5 * span, mid + 0.5 * span, seg)
        }
    };
    let n = reference.len();
    let scheduled: Vec<&str> = model
        .partition()
        .map(|p| p.columns().collect())
        .unwrap_or_default();
    let inputs = first.signals[2..]
        .iter()
        .zip(&ranges[2..])
        .map(|(s, r)| {
            if scheduled.contains(&s.name.as_str()) {
                (0..n)
                    .map(|k| {
                        let t = k as f64 / n.max(2).saturating_sub(1) as f64;
                        let tri = 1.0 - (2.0 * t - 1.0).abs();
                        r.min + tri * (r.max - r.min)
                    })
                    .collect()
            } else {
                vec![0.5 * (r.min + r.max); n]
            }
        })
        .collect();
    vec![Scenario {
        exogenous: Exogenous {
            inputs,
            y0: reference.first().copied().unwrap_or(0.5 * (ylo + yhi)),
            u0: f64::NAN,
            disturbance: Vec::new(),
        },
        reference,
    }]
}

/// The mixed model's free-run error `y − ŷ` on a record, 0 on the rows of its initial condition
/// (before its largest lag; with several records, each record's first rows).
pub fn free_run_error(model: &MultiModel, data: &Dataset) -> Result<Vec<f64>, TuneError> {
    let (y, sim, start) = free_run(model, data)?;
    let initial = |k: usize| k < start || data.records().initial(k, start);
    Ok((0..y.len())
        .map(|k| if initial(k) { 0.0 } else { y[k] - sim[k] })
        .collect())
}

/// The record's output, the model's free run on it (restarted at every record,
/// [`MultiModel::simulate_records`]) and the row the run starts at.
fn free_run(model: &MultiModel, data: &Dataset) -> Result<(Vec<f64>, Vec<f64>, usize), TuneError> {
    let cols = model.modes()[0]
        .columns(data)
        .map_err(|e| TuneError::Model(e.to_string()))?;
    let start = model.max_lag();
    let sim = model
        .simulate_records(&cols, start, data.records(), Switching::Mixing)
        .map_err(|e| TuneError::Model(e.to_string()))?;
    Ok((cols[0].to_vec(), sim.y, start))
}

/// Free-run NRMSE of the mixed model on a record, `J / std(y)` over the rows after its largest
/// lag: the relative model error the gain uncertainty is derived from.
pub(crate) fn record_nrmse(model: &MultiModel, data: &Dataset) -> Result<f64, TuneError> {
    let (y, sim, start) = free_run(model, data)?;
    let e: Vec<f64> = (start..y.len())
        .filter(|&k| !data.records().initial(k, start))
        .map(|k| y[k] - sim[k])
        .collect();
    let tail = &y[start.min(y.len())..];
    let mean = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let std =
        (tail.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / tail.len().max(1) as f64).sqrt();
    let j = crate::identify::metrics::rmse(&e);
    if !(j.is_finite() && std > 0.0) {
        return Err(TuneError::Model(format!(
            "the model's free run on the record is not usable (J = {j}, output spread {std})"
        )));
    }
    Ok(j / std)
}

/// Relative model error from the model file alone: the largest mode's validation J over a
/// quarter of the output's trained range (a spread of about one standard deviation).
pub(crate) fn model_nrmse(model: &MultiModel) -> f64 {
    let r = model.modes()[0].ranges[0];
    let scale = 0.25 * (r.max - r.min);
    model
        .modes()
        .iter()
        .map(|m| m.indices.j)
        .filter(|j| j.is_finite())
        .fold(0.0, f64::max)
        / scale.max(f64::MIN_POSITIVE)
}
