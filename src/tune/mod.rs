//! Automatic, robust tuning of the model-based controller and of the PI baseline from the
//! identified model and a validation record alone, never from the plant under test.
//!
//! **Inversion horizon.** The control acts on the output at lags `nk … nk + p`; a record
//! determines the sum of those effects far better than their split among the lags, and the
//! paper's one-step inversion divides by the first lag's share alone, which can be small, and
//! where local models are mixed it can nearly vanish between two modes. Inverting over a
//! longer horizon ([`crate::control::controller::Settings::horizon`]) counts the later lags too;
//! the tuner tries the one-step inversion and three longer horizons.
//!
//! **Uncertainty set.** The plant is taken to be the identified mixed model with its input delay
//! off by up to `±Δ` samples and its control gain off by a factor up to `1 + ε` either way
//! ([`perturbed`]). `ε` is the model's relative free-run error on the record (`J / std(y)`,
//! `scenario::record_nrmse`), held to `[0.1, 0.5]`; `Δ` defaults to the modes' largest
//! input-lag count `p` held to `[2, 6]` samples ([`delay_spread`]). The cases run
//! are the nominal model, every delay `δ ∈ [−Δ, Δ]` with `nk + δ ≥ 1` at the nominal gain, the
//! gains `1 + ε` and `1 / (1 + ε)` at the nominal delay, and the two corners of the longest delay
//! with either gain ([`Uncertainty::cases`]).
//!
//! **Score.** A setting's robust score is the worst case, over the uncertainty set, of the mean
//! over the scenarios of the closed-loop `J` (RMS of `r − y`). A run whose tracking error exceeds
//! twice the width of the model's trained output range, or is not finite, diverged: its score is
//! infinite.
//!
//! **Search.** For the model-based controller, coordinate by coordinate (`tune_law`): one
//! real error pole `p ∈ {0} ∪ {e^{−1/τ}: τ = 1, 2, 3, 5, 8, 13, 21, 34 samples}` (the
//! disturbance filter pole is `p` too) with the one-step inversion (`H = 0`), then the
//! inversion horizons `H ∈ {1, 2, 4}`, then the PID's proportional and integral gains in output
//! units `k_1 ∈ {0, 0.3}` × `k_2 ∈ {0.01, 0.03, 0.1}` against none (`k_3 = k_4 = k_5 = 0`), then, for
//! mixing with several modes, the re-weighting (8) `α ∈ {0.5, 2} / J̄` (`J̄` the modes' median
//! validation J) with a window of 5 samples or none, then the poles next to the one chosen
//! again. For the PI baseline (`tune_pi`), tuned first: `k_p ∈ {0, 0.3, 1}` × `k_i ∈ {0.01,
//! 0.03, 0.1, 0.3}` as loop gains, their sign from the model's steady gain; its gains are every
//! model-based law's [`Fallback`] while it is tuned and after. Ties go to the earlier (gentler)
//! setting.
//!
//! **Margins.** For the setting chosen, the delay offsets and gain factors over which the loop
//! stays within twice its robust score without diverging ([`Margins`]).

pub mod baseline;
pub mod perturbed;
pub mod preflight;
pub mod scenario;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::ControlError;
use crate::control::anti_windup::Bounds;
use crate::control::controller::{Controller, Fallback, Settings, Weighting};
use crate::control::law::{ControlLaw, Feedforward, PiController};
use crate::control::pid::PidGains;
use crate::identify::data::DataError;
use crate::plants::Plant;
use crate::schedule::mixing::MultiModel;

use baseline::SteadyMap;
use perturbed::{Perturbation, PerturbedModel};
use scenario::Scenario;

/// Why a controller could not be tuned.
#[derive(Debug, Error)]
pub enum TuneError {
    /// The validation record could not be read.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A controller or a perturbed plant could not be built.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The model cannot be used as it is.
    #[error("{0}")]
    Model(String),
    /// The record is too short for the tuning runs.
    #[error("the validation record has {rows} rows; tuning needs at least {needed}")]
    TooShort {
        /// Rows in the record.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// The record's output or control is not finite where a run starts.
    #[error("the validation record's output or control is not finite at line {row}")]
    NonFinite {
        /// The line (header = line 1).
        row: usize,
    },
    /// No setting kept the loop from diverging on the uncertainty set.
    #[error(
        "no {law} setting keeps the loop stable on the model with its uncertainty (delay ±{delay}, gain ×/÷ {gain:.2}): check that the bounds can reach the reference, that the uncertainty is not wider than the plant's, and the model's free-run validation"
    )]
    NoStableSetting {
        /// Which controller.
        law: &'static str,
        /// Delay spread Δ.
        delay: usize,
        /// Gain factor `1 + ε`.
        gain: f64,
    },
    /// A tuning file does not belong to the model or the bounds it is used with.
    #[error("the tuning file {0}")]
    Mismatch(String),
    /// A tuning file could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// The uncertainty set of the module documentation: delay spread `Δ` and gain spread `ε`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Delay spread `Δ` in samples.
    pub delay: usize,
    /// Relative gain spread `ε` (the gain ranges over `[1/(1+ε), 1+ε]`).
    pub gain: f64,
}

impl Uncertainty {
    /// Delay spread `delay` and gain spread `nrmse` held to `[0.1, 0.5]`.
    ///
    /// ```
    /// use mmnarx::tune::Uncertainty;
    /// assert_eq!(Uncertainty::new(2, 0.03).gain, 0.1);
    /// assert_eq!(Uncertainty::new(2, 0.3).gain, 0.3);
    /// assert_eq!(Uncertainty::new(2, 3.0).gain, 0.5);
    /// ```
    pub fn new(delay: usize, nrmse: f64) -> Self {
        let gain = if nrmse.is_finite() {
            nrmse.clamp(0.1, 0.5)
        } else {
            0.5
        };
        Self { delay, gain }
    }

    /// The cases run for input delay `nk` (module documentation), nominal first.
    ///
    /// ```
    /// use mmnarx::tune::Uncertainty;
    /// use mmnarx::tune::perturbed::Perturbation;
    /// let cases = Uncertainty::new(2, 0.25).cases(2);
    /// assert_eq!(cases[0], Perturbation::NOMINAL);
    /// // nk = 2: δ = −1, +1, +2 (δ = −2 would leave no delay), two gains, two corners
    /// assert_eq!(cases.len(), 1 + 3 + 2 + 2);
    /// assert!(cases.iter().all(|c| 2 + c.delay >= 1));
    /// ```
    pub fn cases(&self, nk: usize) -> Vec<Perturbation> {
        let d = self.delay as isize;
        let up = 1.0 + self.gain;
        let mut cases = vec![Perturbation::NOMINAL];
        for delay in (-d..=d).filter(|&x| x != 0 && nk as isize + x >= 1) {
            cases.push(Perturbation { delay, gain: 1.0 });
        }
        for gain in [up, 1.0 / up] {
            cases.push(Perturbation { delay: 0, gain });
        }
        if d > 0 {
            for gain in [up, 1.0 / up] {
                cases.push(Perturbation { delay: d, gain });
            }
        }
        cases
    }
}

/// How far the model may be off before the tuned loop degrades: delay offsets and gain factors
/// at which it stays within twice its robust score (the worst case of the uncertainty set it
/// was tuned on) without diverging.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// Most negative delay offset kept (0 if none).
    pub delay_min: isize,
    /// Largest delay offset kept (0 if none).
    pub delay_max: isize,
    /// Smallest gain factor kept (1 if none).
    pub gain_min: f64,
    /// Largest gain factor kept (1 if none).
    pub gain_max: f64,
}

/// The settings chosen for one model-based law, with what they achieved on the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawTuning {
    /// The error pole (also the disturbance filter's pole).
    pub pole: f64,
    /// Nonlinear PID gains `k_1..k_5` (output units).
    pub pid: [f64; 5],
    /// Re-weighting (8) `(α, M)`, if any.
    pub adapt: Option<(f64, usize)>,
    /// Inversion horizon `H` beyond the input delay.
    #[serde(default)]
    pub horizon: usize,
    /// Robust score: worst-case mean `J` over the uncertainty set.
    pub score: f64,
    /// Mean `J` on the nominal model.
    pub nominal: f64,
    /// Margins of the setting.
    pub margins: Margins,
}

impl LawTuning {
    /// Checks what a hand-edited file could get wrong: a pole in `[0, 1)`, a horizon of at most
    /// [`crate::control::controller::MAX_HORIZON`], finite PID gains `≥ 0`, a re-weighting with
    /// `α > 0` and a window of 1 to [`crate::control::controller::MAX_WINDOW`] samples.
    pub fn validate(&self) -> Result<(), String> {
        use crate::control::controller::{MAX_HORIZON, MAX_WINDOW};
        if !(0.0..1.0).contains(&self.pole) {
            return Err(format!("error pole {} (must be in [0, 1))", self.pole));
        }
        if self.horizon > MAX_HORIZON {
            return Err(format!("horizon {} (at most {MAX_HORIZON})", self.horizon));
        }
        if self.pid.iter().any(|k| !(k.is_finite() && *k >= 0.0)) {
            return Err(format!("PID gains {:?} (must be finite and ≥ 0)", self.pid));
        }
        if let Some((alpha, window)) = self.adapt
            && !(alpha.is_finite() && alpha > 0.0 && (1..=MAX_WINDOW).contains(&window))
        {
            return Err(format!(
                "re-weighting α {alpha}, M {window} (α > 0, 1 ≤ M ≤ {MAX_WINDOW})"
            ));
        }
        Ok(())
    }

    /// Controller settings for `bounds` and `weighting`, with `fallback` where the model is not
    /// valid (the tuned PI's gains, [`PiTuning::fallback`]).
    pub fn settings(
        &self,
        bounds: Bounds,
        weighting: Weighting,
        fallback: Option<Fallback>,
    ) -> Settings {
        let [k1, k2, k3, k4, k5] = self.pid;
        Settings {
            poles: vec![self.pole],
            pid: PidGains { k1, k2, k3, k4, k5 },
            weighting,
            adapt: self.adapt,
            disturbance_filter: Some(self.pole),
            horizon: self.horizon,
            fallback,
            ..Settings::new(bounds)
        }
    }
}

/// The PI baseline's loop gains and the steady gain they are scaled by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PiTuning {
    /// Proportional loop gain `k_p ≥ 0`.
    pub kp: f64,
    /// Integral loop gain `k_i ≥ 0` per sample.
    pub ki: f64,
    /// The model's steady gain `Ĝ = dy/du` (its sign is the correction's).
    pub gain: f64,
    /// Robust score.
    pub score: f64,
}

impl PiTuning {
    /// The physical PI gains `(K_P, K_I) = (k_p, k_i) / Ĝ` on `e = r − y`.
    ///
    /// ```
    /// use mmnarx::tune::PiTuning;
    /// let t = PiTuning { kp: 0.2, ki: 0.05, gain: -0.5, score: 0.0 };
    /// assert_eq!(t.gains(), (-0.4, -0.1));
    /// ```
    pub fn gains(&self) -> (f64, f64) {
        (self.kp / self.gain, self.ki / self.gain)
    }

    /// The same gains as the model-based controller's [`Fallback`] (`None` if they are not a
    /// valid one: `k_i = 0` or a non-finite gain).
    ///
    /// ```
    /// use mmnarx::tune::PiTuning;
    /// let t = PiTuning { kp: 0.2, ki: 0.05, gain: -0.5, score: 0.0 };
    /// assert_eq!(t.fallback().unwrap().increment(1.0, 0.0), -0.1);
    /// ```
    pub fn fallback(&self) -> Option<Fallback> {
        let (kp, ki) = self.gains();
        Fallback::new(kp, ki).ok()
    }
}

/// A tuning file's content ([`save`], [`load`]): one file per model and bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tuning {
    /// Always `"mmnarx-tuning"`.
    pub format: String,
    /// Format version, 1.
    pub version: u32,
    /// Fingerprint of the model tuned for ([`fingerprint`]).
    pub model: String,
    /// Control bounds tuned for.
    pub u_min: f64,
    /// Upper bound.
    pub u_max: f64,
    /// What the scenarios came from: `"record"` or `"model"`.
    pub source: String,
    /// Simulated runs per setting and case (a record holds as many runs of the asked length as
    /// fit in it without overlap, at most the number asked for).
    #[serde(default)]
    pub runs: usize,
    /// Samples of the longest run.
    #[serde(default)]
    pub run_length: usize,
    /// The uncertainty set.
    pub uncertainty: Uncertainty,
    /// Mixing (or the single model).
    pub mixing: LawTuning,
    /// Hierarchical switching (models with several modes; `None` for one mode, or where no
    /// setting keeps the loop stable over the uncertainty set, see `unstable`).
    pub hierarchical: Option<LawTuning>,
    /// The laws for which no setting was stable over the uncertainty set, each with the reason
    /// (today only hierarchical switching can be missing this way: mixing and the PI are needed
    /// and their failure fails the tuning).
    #[serde(default)]
    pub unstable: Vec<String>,
    /// The PI baseline.
    pub pi: PiTuning,
}

/// The tuning file's format name.
pub(crate) const FORMAT: &str = "mmnarx-tuning";

impl Tuning {
    /// Controller settings for `bounds` from the tuned law of `weighting` (mixing, or
    /// hierarchical switching where the tuning has it), with the tuned PI as the fallback.
    pub fn settings(&self, bounds: Bounds, weighting: Weighting) -> Result<Settings, TuneError> {
        let law = match weighting {
            Weighting::Hierarchical => self.hierarchical.as_ref().ok_or_else(|| {
                TuneError::Model(format!(
                    "the tuning has no hierarchical setting: {}",
                    self.unstable
                        .first()
                        .map_or("the model has one mode", String::as_str)
                ))
            })?,
            Weighting::Mixing => &self.mixing,
        };
        Ok(law.settings(bounds, weighting, self.pi.fallback()))
    }

    /// Checks that the tuning was made for `model` and `bounds`.
    pub fn check(&self, model: &MultiModel, bounds: Bounds) -> Result<(), TuneError> {
        if self.format != FORMAT || self.version != 1 {
            return Err(TuneError::Mismatch(format!(
                "is not an mmnarx tuning file of version 1 (format '{}', version {})",
                self.format, self.version
            )));
        }
        for (name, law) in std::iter::once(("mixing", &self.mixing))
            .chain(self.hierarchical.iter().map(|h| ("hierarchical", h)))
        {
            law.validate()
                .map_err(|e| TuneError::Mismatch(format!("has an invalid {name} setting: {e}")))?;
        }
        let pi = &self.pi;
        let gains_ok = pi.kp.is_finite() && pi.kp >= 0.0 && pi.ki.is_finite() && pi.ki >= 0.0;
        if !(gains_ok && pi.gain.is_finite() && pi.gain != 0.0) {
            return Err(TuneError::Mismatch(
                "has an invalid PI setting: the loop gains must be finite and ≥ 0, the steady gain finite and non-zero".into(),
            ));
        }
        if self.model != fingerprint(model) {
            return Err(TuneError::Mismatch(
                "was made for another model (its fingerprint differs): tune this model".into(),
            ));
        }
        if self.u_min != bounds.min() || self.u_max != bounds.max() {
            return Err(TuneError::Mismatch(format!(
                "was made for the bounds [{}, {}], not [{}, {}]",
                self.u_min,
                self.u_max,
                bounds.min(),
                bounds.max()
            )));
        }
        Ok(())
    }
}

/// Writes a tuning file: pretty JSON, whole or not at all ([`crate::output_file::write`]: a failed
/// write leaves what was there).
pub fn save(path: &std::path::Path, tuning: &Tuning) -> Result<(), TuneError> {
    let fail = |p: &std::path::Path, e: &dyn std::fmt::Display| TuneError::File {
        path: p.to_path_buf(),
        message: format!("cannot write: {e}"),
    };
    let text = serde_json::to_string_pretty(tuning).map_err(|e| fail(path, &e))?;
    crate::output_file::write(path, |out| {
        use std::io::Write;
        out.write_all(text.as_bytes())?;
        out.write_all(b"\n")
    })
    .map_err(|e| fail(path, &e))
}

/// Reads a tuning file written by [`save`].
///
/// ```
/// let dir = std::env::temp_dir().join("mmnarx-doc-tuning-load");
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("t.json");
/// std::fs::write(&path, "{}").unwrap();
/// let err = mmnarx::tune::load(&path).unwrap_err().to_string();
/// assert!(err.contains("not a tuning file"), "{err}");
/// ```
pub fn load(path: &std::path::Path) -> Result<Tuning, TuneError> {
    let text = std::fs::read_to_string(path).map_err(|e| TuneError::File {
        path: path.to_path_buf(),
        message: format!("cannot read: {e}"),
    })?;
    let fail = |message: String| TuneError::File {
        path: path.to_path_buf(),
        message,
    };
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| fail(format!("not a tuning file: {e}")))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => {
            return Err(fail(format!(
                "not a tuning file (its format is '{other}'{})",
                if other == "mmnarx-model" {
                    ": a model file"
                } else {
                    ""
                }
            )));
        }
        None => {
            return Err(fail(
                "not a tuning file (no \"format\": \"mmnarx-tuning\")".into(),
            ));
        }
    }
    serde_json::from_value(value).map_err(|e| fail(format!("not a tuning file: {e}")))
}

/// A 64-bit FNV-1a hash of the model's JSON form, in hex: what ties a tuning to its model.
///
/// ```
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// use mmnarx::schedule::mixing::MultiModel;
/// use mmnarx::tune::fingerprint;
/// # let model = LocalModel {
/// #     signals: vec![Signal { name: "y".into(), role: Role::Output },
/// #                   Signal { name: "u".into(), role: Role::Control }],
/// #     dictionary: dictionary(&[1], 1),
/// #     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
/// #     theta: vec![0.5, 1.0], indices: Default::default(),
/// #     ranges: vec![Range { min: -1.0, max: 1.0 }; 2] };
/// let a = MultiModel::single(model.clone());
/// let mut other = model;
/// other.theta[0] = 0.6;
/// assert_eq!(fingerprint(&a).len(), 16);
/// assert_ne!(fingerprint(&a), fingerprint(&MultiModel::single(other)));
/// ```
pub fn fingerprint(model: &MultiModel) -> String {
    let text = serde_json::to_string(model).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Builds a fresh control law for a plant measuring the given signals.
pub type LawBuilder<'a> =
    dyn Fn(&[String]) -> Result<Box<dyn ControlLaw + Send>, TuneError> + Sync + 'a;

/// What [`score`] and the tuners run on.
#[derive(Debug, Clone, Copy)]
pub struct Bench<'a> {
    /// The identified model.
    pub model: &'a MultiModel,
    /// The runs.
    pub scenarios: &'a [Scenario],
    /// The uncertainty set.
    pub cases: &'a [Perturbation],
}

/// Closed-loop `J` of one run of a fresh law against the model perturbed by `p`; infinite when
/// the run diverges (module documentation). The run stops early, returning what it has, once
/// `done + J/runs` must exceed `limit` (`J` can only grow by `√(Σe²/n)` as errors accrue).
fn run_case(
    bench: &Bench<'_>,
    scenario: &Scenario,
    p: Perturbation,
    law: &LawBuilder<'_>,
    (done, runs, limit): (f64, f64, f64),
) -> Result<f64, TuneError> {
    let n = scenario.reference.len();
    let mut plant = PerturbedModel::new(bench.model, &scenario.exogenous, p, n)?;
    let mut law = law(plant.signal_names())?;
    let range = bench.model.modes()[0].ranges[0];
    let width = 2.0 * (range.max - range.min).abs().max(f64::MIN_POSITIVE);
    let mut y = vec![0.0; plant.signal_names().len()];
    plant
        .initial(&mut y)
        .map_err(|e| TuneError::Model(e.to_string()))?;
    // Σe² above which done + √(Σe²/n)/runs > limit
    let stop = if limit.is_finite() {
        ((limit - done).max(0.0) * runs).powi(2) * n as f64
    } else {
        f64::INFINITY
    };
    let mut sum = 0.0;
    for k in 0..n {
        let e = scenario.reference[k] - y[0];
        if !e.is_finite() || e.abs() > width {
            return Ok(f64::INFINITY);
        }
        sum += e * e;
        if sum > stop {
            break;
        }
        let c = law.step(&y, &scenario.reference[k..]);
        if k + 1 < n && plant.step(c.u, &mut y).is_err() {
            return Ok(f64::INFINITY);
        }
    }
    Ok((sum / n.max(1) as f64).sqrt())
}

/// Per case, the mean `J` over the scenarios; a case stops early (its value then exceeds
/// `limit`, not necessarily by its full amount) once it must exceed `limit`.
fn case_scores(bench: &Bench<'_>, law: &LawBuilder<'_>, limit: f64) -> Result<Vec<f64>, TuneError> {
    let runs = bench.scenarios.len().max(1) as f64;
    bench
        .cases
        .par_iter()
        .map(|&p| {
            let mut done = 0.0;
            for s in bench.scenarios {
                done += run_case(bench, s, p, law, (done, runs, limit))? / runs;
                if done > limit {
                    break;
                }
            }
            Ok(done)
        })
        .collect()
}

/// The robust score of a law (module documentation) and its nominal mean `J`.
pub fn score(bench: &Bench<'_>, law: &LawBuilder<'_>) -> Result<(f64, f64), TuneError> {
    bounded_score(bench, law, f64::INFINITY)
}

/// [`score`], stopping as soon as the score must exceed `limit` (it is then some value above
/// `limit`).
fn bounded_score(
    bench: &Bench<'_>,
    law: &LawBuilder<'_>,
    limit: f64,
) -> Result<(f64, f64), TuneError> {
    let s = case_scores(bench, law, limit)?;
    let worst = s.iter().copied().fold(0.0, f64::max);
    Ok((worst, s.first().copied().unwrap_or(f64::INFINITY)))
}

/// Margins of a law (module documentation): delays from `1 − nk` to `+8`, gain factors to 4.
/// `robust` is the law's robust [`score`] on `bench`.
pub fn margins(bench: &Bench<'_>, law: &LawBuilder<'_>, robust: f64) -> Result<Margins, TuneError> {
    let nk = bench.model.modes()[0].structure.nk as isize;
    let kept = |p: Perturbation| -> Result<bool, TuneError> {
        let j = score(
            &Bench {
                cases: &[p],
                ..*bench
            },
            law,
        )?
        .0;
        Ok(j.is_finite() && j <= 2.0 * robust)
    };
    let mut m = Margins {
        delay_min: 0,
        delay_max: 0,
        gain_min: 1.0,
        gain_max: 1.0,
    };
    if !robust.is_finite() {
        return Ok(m);
    }
    for d in 1..=8 {
        if !kept(Perturbation {
            delay: d,
            gain: 1.0,
        })? {
            break;
        }
        m.delay_max = d;
    }
    for d in 1..nk {
        if !kept(Perturbation {
            delay: -d,
            gain: 1.0,
        })? {
            break;
        }
        m.delay_min = -d;
    }
    for g in [1.25, 1.5, 2.0, 3.0, 4.0] {
        if !kept(Perturbation { delay: 0, gain: g })? {
            break;
        }
        m.gain_max = g;
    }
    for g in [1.25, 1.5, 2.0, 3.0, 4.0] {
        if !kept(Perturbation {
            delay: 0,
            gain: 1.0 / g,
        })? {
            break;
        }
        m.gain_min = 1.0 / g;
    }
    Ok(m)
}

/// The error-pole grid of the module documentation, gentlest last.
fn pole_grid() -> Vec<f64> {
    let mut p = vec![0.0];
    p.extend([1.0f64, 2.0, 3.0, 5.0, 8.0, 13.0, 21.0, 34.0].map(|tau| (-1.0 / tau).exp()));
    p
}

/// Candidate settings of the model-based law.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    pole: usize,
    horizon: usize,
    k1: f64,
    k2: f64,
    adapt: Option<(f64, usize)>,
}

/// Tunes the model-based law with `weighting` (module documentation).
pub(crate) fn tune_law(
    bench: &Bench<'_>,
    bounds: Bounds,
    weighting: Weighting,
    fallback: Option<Fallback>,
) -> Result<LawTuning, TuneError> {
    let poles = pole_grid();
    let model = bench.model;
    let to_settings = |c: &Candidate| LawTuning {
        pole: poles[c.pole],
        pid: [c.k1, c.k2, 0.0, 0.0, 0.0],
        adapt: c.adapt,
        horizon: c.horizon,
        score: f64::NAN,
        nominal: f64::NAN,
        margins: Margins {
            delay_min: 0,
            delay_max: 0,
            gain_min: 1.0,
            gain_max: 1.0,
        },
    };
    let builder = |c: Candidate| {
        let settings = to_settings(&c).settings(bounds, weighting, fallback);
        move |names: &[String]| -> Result<Box<dyn ControlLaw + Send>, TuneError> {
            Ok(Box::new(Controller::new(
                model.modes(),
                model.partition().cloned(),
                settings.clone(),
                names,
            )?))
        }
    };

    let mut best = Candidate {
        pole: 0,
        horizon: 0,
        k1: 0.0,
        k2: 0.0,
        adapt: None,
    };
    let mut best_score = (f64::INFINITY, f64::INFINITY);
    let consider = |cands: Vec<Candidate>,
                    best: &mut Candidate,
                    best_score: &mut (f64, f64)|
     -> Result<(), TuneError> {
        for c in cands {
            let s = bounded_score(bench, &builder(c), best_score.0)?;
            if s.0 < best_score.0 {
                *best = c;
                *best_score = s;
            }
        }
        Ok(())
    };
    // 1. the error pole, without PID or re-weighting, with the paper's one-step inversion
    best.horizon = 0;
    let stage: Vec<Candidate> = (0..poles.len())
        .rev()
        .map(|pole| Candidate { pole, ..best })
        .collect();
    consider(stage, &mut best, &mut best_score)?;
    // 1b. longer horizons
    let stage = [1, 2, 4]
        .into_iter()
        .map(|horizon| Candidate { horizon, ..best })
        .collect();
    consider(stage, &mut best, &mut best_score)?;
    // 2. the PID's proportional and integral gains
    let mut stage = Vec::new();
    for k1 in [0.0, 0.3] {
        for k2 in [0.01, 0.03, 0.1] {
            stage.push(Candidate { k1, k2, ..best });
        }
    }
    consider(stage, &mut best, &mut best_score)?;
    // 3. re-weighting (8), for mixing with several modes
    if weighting == Weighting::Mixing && model.modes().len() > 1 {
        let mut js: Vec<f64> = model
            .modes()
            .iter()
            .map(|m| m.indices.j)
            .filter(|j| j.is_finite() && *j > 0.0)
            .collect();
        js.sort_by(f64::total_cmp);
        if let Some(&jbar) = js.get(js.len() / 2) {
            let stage = [0.5, 2.0]
                .iter()
                .map(|c| Candidate {
                    adapt: Some((c / jbar, 5)),
                    ..best
                })
                .collect();
            consider(stage, &mut best, &mut best_score)?;
        }
    }
    // 4. the poles next to the one chosen, with the rest as chosen
    let stage = [best.pole.checked_sub(1), Some(best.pole + 1)]
        .into_iter()
        .flatten()
        .filter(|&p| p < poles.len())
        .map(|pole| Candidate { pole, ..best })
        .collect();
    consider(stage, &mut best, &mut best_score)?;
    if !best_score.0.is_finite() {
        return Err(TuneError::NoStableSetting {
            law: match weighting {
                Weighting::Mixing => "mixing",
                Weighting::Hierarchical => "hierarchical",
            },
            delay: bench.cases.iter().map(|c| c.delay).max().unwrap_or(0) as usize,
            gain: bench.cases.iter().map(|c| c.gain).fold(1.0, f64::max),
        });
    }
    let margins = margins(bench, &builder(best), best_score.0)?;
    Ok(LawTuning {
        score: best_score.0,
        nominal: best_score.1,
        margins,
        ..to_settings(&best)
    })
}

/// Builds the static map of the PI baseline for a plant measuring the given signals.
pub type MapBuilder<'a> = dyn Fn(&[String]) -> Result<Feedforward, TuneError> + Sync + 'a;

/// The model's own steady state as the baseline's map: the control that holds `r` with the
/// measured inputs ([`SteadyMap::control`]), the bounds' midpoint where it does not exist.
pub fn model_map(
    model: &MultiModel,
    bounds: Bounds,
) -> impl Fn(&[String]) -> Result<Feedforward, TuneError> + Sync + '_ {
    move |names: &[String]| {
        let map = SteadyMap::new(model)?;
        let signals = &model.modes()[0].signals;
        let positions: Vec<usize> = signals[2..]
            .iter()
            .map(|s| {
                names.iter().position(|n| *n == s.name).ok_or_else(|| {
                    TuneError::Control(ControlError::MissingSignal {
                        name: s.name.clone(),
                        present: names.join(", "),
                    })
                })
            })
            .collect::<Result<_, _>>()?;
        let mut scratch = map.scratch();
        let mut x = vec![0.0; positions.len()];
        Ok(Box::new(move |y: &[f64], r: f64| {
            for (v, &p) in x.iter_mut().zip(&positions) {
                *v = y[p];
            }
            bounds.clamp(
                map.control(&x, r, &mut scratch)
                    .unwrap_or(bounds.midpoint()),
            )
        }) as Feedforward)
    }
}

/// The model's steady gain at the start of the first scenario (its inputs at `k = 0`, output
/// at the first reference value): the scale of the PI's loop gains.
pub(crate) fn steady_gain(model: &MultiModel, scenario: &Scenario) -> Result<f64, TuneError> {
    let map = SteadyMap::new(model)?;
    let x: Vec<f64> = scenario
        .exogenous
        .inputs
        .iter()
        .map(|c| c.first().copied().unwrap_or(f64::NAN))
        .collect();
    let y = scenario
        .reference
        .first()
        .copied()
        .unwrap_or(scenario.exogenous.y0);
    let mut w = map.scratch();
    let u = map.control(&x, y, &mut w).ok_or_else(|| {
        TuneError::Model("the model has no steady control at the first operating point".into())
    })?;
    map.gain(&x, y, u, &mut w)
        .filter(|g| *g != 0.0)
        .ok_or_else(|| {
            TuneError::Model(
                "the model's steady gain is zero or undefined at the first operating point".into(),
            )
        })
}

/// Tunes the PI baseline around `map` (module documentation); the output is measurement 0.
pub(crate) fn tune_pi(
    bench: &Bench<'_>,
    bounds: Bounds,
    map: &MapBuilder<'_>,
) -> Result<PiTuning, TuneError> {
    let first = bench
        .scenarios
        .first()
        .ok_or_else(|| TuneError::Model("no scenario to tune on".into()))?;
    let gain = steady_gain(bench.model, first)?;
    let mut best = PiTuning {
        kp: 0.0,
        ki: 0.0,
        gain,
        score: f64::INFINITY,
    };
    for kp in [0.0, 0.3, 1.0] {
        for ki in [0.01, 0.03, 0.1, 0.3] {
            let law = |names: &[String]| -> Result<Box<dyn ControlLaw + Send>, TuneError> {
                Ok(Box::new(PiController::around_map(
                    kp,
                    ki,
                    gain,
                    bounds,
                    0,
                    map(names)?,
                )?))
            };
            let s = bounded_score(bench, &law, best.score)?.0;
            if s < best.score {
                best = PiTuning {
                    kp,
                    ki,
                    gain,
                    score: s,
                };
            }
        }
    }
    if !best.score.is_finite() {
        return Err(TuneError::NoStableSetting {
            law: "PI",
            delay: bench.cases.iter().map(|c| c.delay).max().unwrap_or(0) as usize,
            gain: bench.cases.iter().map(|c| c.gain).fold(1.0, f64::max),
        });
    }
    Ok(best)
}

/// Everything [`tune`] needs besides the model.
pub struct TuneInput<'a> {
    /// The runs.
    pub scenarios: Vec<Scenario>,
    /// What they came from (`"record"` or `"model"`).
    pub source: &'a str,
    /// The uncertainty set.
    pub uncertainty: Uncertainty,
    /// The control bounds.
    pub bounds: Bounds,
    /// The PI baseline's map (`None`: the model's steady state, [`model_map`]).
    pub map: Option<&'a MapBuilder<'a>>,
}

/// Tunes mixing, hierarchical switching (several modes) and the PI baseline on `model`.
pub fn tune(model: &MultiModel, input: &TuneInput<'_>) -> Result<Tuning, TuneError> {
    let nk = model.modes()[0].structure.nk;
    let cases = input.uncertainty.cases(nk);
    let mut scenarios = input.scenarios.clone();
    let start = SteadyMap::new(model)?;
    for s in &mut scenarios {
        if !s.exogenous.u0.is_finite() {
            let x: Vec<f64> = s.exogenous.inputs.iter().map(|c| c[0]).collect();
            let mut w = start.scratch();
            s.exogenous.u0 = input.bounds.clamp(
                start
                    .control(&x, s.exogenous.y0, &mut w)
                    .unwrap_or(input.bounds.midpoint()),
            );
        }
    }
    let bench = Bench {
        model,
        scenarios: &scenarios,
        cases: &cases,
    };
    let own = model_map(model, input.bounds);
    let pi = tune_pi(&bench, input.bounds, input.map.unwrap_or(&own))?;
    let fallback = pi.fallback();
    let mixing = tune_law(&bench, input.bounds, Weighting::Mixing, fallback)?;
    let mut unstable = Vec::new();
    let hierarchical = if model.modes().len() > 1 {
        match tune_law(&bench, input.bounds, Weighting::Hierarchical, fallback) {
            Ok(law) => Some(law),
            Err(e @ TuneError::NoStableSetting { .. }) => {
                unstable.push(e.to_string());
                None
            }
            Err(e) => return Err(e),
        }
    } else {
        None
    };
    Ok(Tuning {
        format: FORMAT.into(),
        version: 1,
        model: fingerprint(model),
        u_min: input.bounds.min(),
        u_max: input.bounds.max(),
        source: input.source.into(),
        runs: input.scenarios.len(),
        run_length: input
            .scenarios
            .iter()
            .map(|s| s.reference.len())
            .max()
            .unwrap_or(0),
        uncertainty: input.uncertainty,
        mixing,
        hierarchical,
        unstable,
        pi,
    })
}

/// The largest delay spread [`tune_from`] accepts, in samples.
pub(crate) const MAX_DELAY_SPREAD: usize = 20;

/// The default delay spread `Δ` of a model: its modes' largest input-lag count `p`, held to
/// `[2, 6]` samples (module documentation).
pub fn delay_spread(model: &MultiModel) -> usize {
    model
        .modes()
        .iter()
        .map(|m| m.structure.p)
        .max()
        .unwrap_or(0)
        .clamp(2, 6)
}

/// Options of [`tune_from`]: the uncertainty set's spreads and the runs' sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuneOptions {
    /// Delay spread `Δ` in samples; `None`: [`delay_spread`] of the model.
    pub delay_spread: Option<usize>,
    /// Gain spread `ε`; `None`: the model's relative error, held to `[0.1, 0.5]`.
    pub gain_spread: Option<f64>,
    /// Samples per run taken from a record. Default 2000.
    pub run_length: usize,
    /// Runs taken from a record, spread over it. Default 3.
    pub runs: usize,
}

impl Default for TuneOptions {
    fn default() -> Self {
        Self {
            delay_spread: None,
            gain_spread: None,
            run_length: 2000,
            runs: 3,
        }
    }
}

/// [`tune`] with scenarios from a validation `record` ([`scenario::from_record`], gain spread
/// from `scenario::record_nrmse`) or, without one, from the model file alone
/// (`scenario::from_model`, `scenario::model_nrmse`); `reference` is the reference the loop
/// will track, if known.
pub fn tune_from(
    model: &MultiModel,
    record: Option<&crate::identify::data::Dataset>,
    reference: Option<&[f64]>,
    bounds: Bounds,
    options: TuneOptions,
    map: Option<&MapBuilder<'_>>,
) -> Result<Tuning, TuneError> {
    if let Some(d) = options.delay_spread
        && d > MAX_DELAY_SPREAD
    {
        return Err(TuneError::Control(ControlError::InvalidParameter {
            name: "delay spread",
            value: d as f64,
            requirement: "must be at most 20 samples",
        }));
    }
    if options.runs == 0 || options.run_length == 0 {
        return Err(TuneError::Control(ControlError::InvalidParameter {
            name: "tuning runs and run length",
            value: 0.0,
            requirement: "must be at least 1",
        }));
    }
    if let Some(e) = options.gain_spread
        && !(e.is_finite() && (0.0..=10.0).contains(&e))
    {
        return Err(TuneError::Control(ControlError::InvalidParameter {
            name: "gain spread",
            value: e,
            requirement: "must be in [0, 10]",
        }));
    }
    let (scenarios, nrmse, source) = match record {
        Some(data) => (
            scenario::from_record(model, data, reference, options.run_length, options.runs)?,
            scenario::record_nrmse(model, data)?,
            "record",
        ),
        None => (
            scenario::from_model(model, reference),
            scenario::model_nrmse(model),
            "model",
        ),
    };
    let delay = options.delay_spread.unwrap_or_else(|| delay_spread(model));
    let uncertainty = match options.gain_spread {
        Some(gain) => Uncertainty { delay, gain },
        None => Uncertainty::new(delay, nrmse),
    };
    tune(
        model,
        &TuneInput {
            scenarios,
            source,
            uncertainty,
            bounds,
            map,
        },
    )
}
