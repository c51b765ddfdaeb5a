//! The combined controller of the paper's Fig. 2: feedforward by inverting the mixed model (12),
//! the nonlinear PID (13) and the anti-windup (14)–(18), with mixing or hierarchical weights and
//! optional online re-weighting (8).
//!
//! At sample `k`, with measurements `y(k), x(k)`:
//!
//! 1. the weights `s̃(k)` come from the measured scheduling signals at `k` (normalised salience
//!    (7), or one-hot under hierarchical switching), re-weighted by (8) from each local model's
//!    one-step error `y(k) − ŷ_m(k)` when adaptation is on;
//! 2. the parameters are mixed onto the union structure (11);
//! 3. `d(k) = y(k) − ŷ(k)`, the mixed one-step prediction error, is the disturbance estimate;
//!    low-pass filtered, `d_f(k) = ρ d_f(k−1) + (1 − ρ) d(k)` (the robustness filter of internal
//!    model control, ρ by default the slowest designed error pole), it is added to every
//!    predicted output, which keeps the loop offset-free under model error without feeding
//!    high-frequency model error back at the full inverse gain;
//! 4. the outputs `ŷ(k+1) … ŷ(k+nk−1)` are predicted from the controls already sent, and the
//!    first output the control reaches is `ŷ(k+nk) = F + G·u(k)` (10);
//! 5. the target is `r(k+nk) + Σ_i A_i (y(k+nk−1−i) − r(k+nk−1−i))` — the designed error
//!    dynamics `ε(k+nk) = Σ A_i ε(k+nk−1−i)` with the `A_i` from desired discrete-time poles — plus
//!    the nonlinear PID (13) of `e(k) = r(k) − y(k)`, which acts in **output units** (it shifts the
//!    target; its control is `u_fb = PID/G`), so its gains do not depend on the sign or scale of
//!    the plant's gain;
//! 6. the anti-windup returns the admissible control minimising (16) from the previous control;
//!    the integrator does not integrate while the control sits at a bound in the direction the
//!    error pushes.
//!
//! The measured output and inputs are held to the range the models were trained on before they
//! enter the regressors, the error dynamics and the disturbance estimate, and so is the target
//! of the inversion (the schedule's saliences saturate at the outer zones by themselves):
//! outside it the polynomial would be extrapolated, so the controller aims at the edge of what
//! the model knows and leans on the feedback (the PID reads the output as measured), and the
//! clamp lets go continuously when the signal comes back (bumpless). With a [`Fallback`] set,
//! a PI on the measured error takes over from the last control while the output is outside its
//! trained range and the inversion neither moves the control the way that brings it back nor
//! already sits at the bound in that direction, and where the gain is too small to invert.
//!
//! `step` allocates nothing and always returns a finite control within the bounds; a non-finite
//! measurement holds the last control and is counted (the signal's history keeps its last finite
//! value for that sample, so the lags stay aligned).

use crate::control::law::{Control, ControlLaw};
use crate::identify::model::LocalModel;
use crate::schedule::partition::Partition;
use crate::schedule::reweight::Reweighting;
use mmnarx_core::controller::{Model, Scalars, State};
use mmnarx_core::model::{Exception, History, Product, Program, ProgramStorage, Union};

use super::ControlError;
use super::anti_windup::{AntiWindup, Bounds, Solver, beta_for_range};
use super::feedforward::UnionModel;
use super::pid::{NonlinearPid, PidGains};
use super::poles::error_dynamics;

pub use mmnarx_core::controller::{Fallback, Weighting};

/// The longest inversion horizon [`Controller::new`] accepts, in samples.
pub const MAX_HORIZON: usize = 1000;
/// The longest re-weighting window [`Controller::new`] accepts, in samples.
pub const MAX_WINDOW: usize = 100_000;

/// Every setting of the controller; [`Settings::new`] gives documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Control bounds `[u_min, u_max]`.
    pub bounds: Bounds,
    /// Desired discrete-time poles of the tracking error (|p| < 1). Default `[0.5]`.
    pub poles: Vec<f64>,
    /// Nonlinear PID gains, in output units. Default: the paper's Table 2 gains × 0.01 (see
    /// [`Settings::new`]).
    pub pid: PidGains,
    /// Penalty sharpness β of (14). Default `20 ×` [`beta_for_range`] `= 2000 / (u_max − u_min)`:
    /// the paper's β = 100 on a pulse width of about 20 ms, so the barrier only acts within a
    /// few tenths of a percent of the range from a bound.
    pub beta: f64,
    /// Minimiser of (16). Default the safeguarded Newton iteration.
    pub solver: Solver,
    /// Iterations K of the minimiser. Default 10.
    pub steps: usize,
    /// Mixing or hierarchical weights.
    pub weighting: Weighting,
    /// Online re-weighting (8): `(α, M)`.
    pub adapt: Option<(f64, usize)>,
    /// Below this |G| the inversion is not attempted and the control is held.
    pub min_gain: f64,
    /// Pole ρ ∈ [0, 1) of the low-pass filter on the disturbance estimate; `None` = the largest
    /// modulus among the error poles.
    pub disturbance_filter: Option<f64>,
    /// Inversion horizon `H ≥ 0`: the control is the one that, held from `k` on, brings the
    /// output at `k + nk + H` onto the designed error trajectory. `0` (default) is the paper's
    /// one-step inversion (12); a longer horizon counts every input lag's effect, not only the
    /// first, and makes the inversion gentler where the first lag's gain is small.
    pub horizon: usize,
    /// The feedback that takes over where the model cannot be trusted to be inverted (see
    /// [`Fallback`]). `None` (default): the control is held where the gain is too small, and the
    /// inversion runs everywhere else.
    pub fallback: Option<Fallback>,
}

impl Settings {
    /// Defaults for the bounds `[u_min, u_max]`.
    ///
    /// The paper's Table 2 gains (`k_1 = 5, k_2 = 0.01, k_3 = 0.005, k_4 = k_5 = 0.1`) are in its
    /// normalised units, where the feedback adds directly to the control. Here the feedback
    /// shifts the output target, which the model gain then turns into control; one step of a
    /// proportional output correction above 1 is unstable, so the defaults are the paper's gains
    /// scaled by 0.01: `k_1 = 0.05, k_2 = 1e-4, k_3 = 5e-5, k_4 = k_5 = 1e-3`.
    ///
    /// ```
    /// use mmnarx::control::anti_windup::Bounds;
    /// use mmnarx::control::controller::Settings;
    /// let s = Settings::new(Bounds::new(0.5, 20.0).unwrap());
    /// assert_eq!(s.poles, [0.5]);
    /// assert_eq!(s.pid.k1, 0.05);
    /// ```
    pub fn new(bounds: Bounds) -> Self {
        let paper = PidGains::default();
        let scale = 0.01;
        Self {
            bounds,
            poles: vec![0.5],
            pid: PidGains {
                k1: paper.k1 * scale,
                k2: paper.k2 * scale,
                k3: paper.k3 * scale,
                k4: paper.k4 * scale,
                k5: paper.k5 * scale,
            },
            beta: 20.0 * beta_for_range(bounds),
            solver: Solver::Newton,
            steps: 10,
            weighting: Weighting::Mixing,
            adapt: None,
            min_gain: 1e-12,
            disturbance_filter: None,
            horizon: 0,
            fallback: None,
        }
    }
}

/// Where each signal the controller needs sits in the measurement slice.
#[derive(Debug, Clone)]
struct Inputs {
    /// Measurement position of each model signal (index 1, the control, is unused).
    signal: Vec<usize>,
    /// Measurement position of each scheduling column.
    schedule: Vec<usize>,
    /// Trained range of each model signal (the union over the modes; unbounded where unknown).
    range: Vec<(f64, f64)>,
}

/// The storage of the union's `Program` (see `Union::resolve`).
#[derive(Debug)]
struct ProgramParts {
    slots: Vec<usize>,
    exceptions: Vec<Exception>,
    products: Vec<Product>,
    factors: Vec<(usize, u32)>,
}

/// The combined controller; see the module documentation. It owns and checks the storage;
/// the step itself is the controller core's (`mmnarx_core::controller::State::step`).
#[derive(Debug)]
pub struct Controller {
    union: UnionModel,
    partition: Option<Partition>,
    /// The hysteresis band of each axis: its buffer `Δ_Z`.
    bands: Vec<f64>,
    reweight: Option<Reweighting>,
    a: Vec<f64>,
    horizon: usize,
    pid: NonlinearPid,
    anti_windup: AntiWindup,
    min_gain: f64,
    rho: f64,
    fallback: Option<Fallback>,
    weighting: Weighting,
    inputs: Inputs,
    // state
    /// The signals, the dictionary's terms (`depth` samples each) and the predictions.
    window: Vec<f64>,
    depth: usize,
    /// The union located in the window (`Union::resolve`), if it could be.
    program: Option<ProgramParts>,
    r_past: Vec<f64>,
    zones: Vec<usize>,
    scalars: Scalars,
    // scratch (allocated once)
    sched: Vec<f64>,
    sbar: Vec<f64>,
    weights: Vec<f64>,
    errors: Vec<f64>,
    theta: Vec<f64>,
    values: Vec<f64>,
    gains: Vec<f64>,
    /// The designed error trajectory over the horizon (oldest first).
    eps: Vec<f64>,
}

impl Controller {
    /// A controller for the local `models` blended over `partition` (`None` for one model), for a
    /// plant whose measurements come in the order `measurement_names`. They must include the
    /// model's output, every model input besides the control and every scheduling column.
    pub fn new(
        models: &[LocalModel],
        partition: Option<Partition>,
        settings: Settings,
        measurement_names: &[String],
    ) -> Result<Self, ControlError> {
        let union = UnionModel::new(models)?;
        let modes = models.len();
        match &partition {
            Some(p) if p.modes() != modes => {
                return Err(ControlError::Model(format!(
                    "{modes} local models for a partition of {} modes",
                    p.modes()
                )));
            }
            None if modes != 1 => {
                return Err(ControlError::Model(format!(
                    "{modes} local models but no partition to blend them"
                )));
            }
            _ => {}
        }
        let find = |name: &str| {
            measurement_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| ControlError::MissingSignal {
                    name: name.to_owned(),
                    present: measurement_names.join(", "),
                })
        };
        let mut signal = Vec::with_capacity(union.signals.len());
        for (s, sig) in union.signals.iter().enumerate() {
            signal.push(if s == 1 { 0 } else { find(&sig.name)? });
        }
        let schedule = match &partition {
            Some(p) => p.columns().map(find).collect::<Result<Vec<_>, _>>()?,
            None => Vec::new(),
        };
        let range: Vec<(f64, f64)> = (0..union.signals.len())
            .map(|s| {
                let (lo, hi) = models
                    .iter()
                    .filter_map(|m| m.ranges.get(s))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                        (lo.min(r.min), hi.max(r.max))
                    });
                if lo.is_finite() && hi.is_finite() && lo <= hi {
                    (lo, hi)
                } else {
                    (f64::NEG_INFINITY, f64::INFINITY)
                }
            })
            .collect();
        if settings.horizon > MAX_HORIZON {
            return Err(ControlError::InvalidParameter {
                name: "inversion horizon",
                value: settings.horizon as f64,
                requirement: "must be at most 1000 samples",
            });
        }
        if let Some((_, window)) = settings.adapt
            && window > MAX_WINDOW
        {
            return Err(ControlError::InvalidParameter {
                name: "re-weighting window",
                value: window as f64,
                requirement: "must be at most 100000 samples",
            });
        }
        let a = error_dynamics(&settings.poles)?;
        let rho = settings
            .disturbance_filter
            .unwrap_or_else(|| settings.poles.iter().fold(0.0, |m: f64, p| m.max(p.abs())));
        if !(0.0..1.0).contains(&rho) {
            return Err(ControlError::InvalidParameter {
                name: "disturbance filter pole",
                value: rho,
                requirement: "must lie in [0, 1)",
            });
        }
        let pid = NonlinearPid::new(settings.pid)?;
        let anti_windup = AntiWindup::new(
            settings.bounds,
            settings.beta,
            settings.solver,
            settings.steps,
        )?;
        let reweight = match settings.adapt {
            Some((alpha, window)) => Some(
                Reweighting::new(modes, alpha, window)
                    .map_err(|e| ControlError::Model(e.to_string()))?,
            ),
            None => None,
        };
        let bands = match &partition {
            Some(p) => p.axes().iter().map(|a| a.buffer()).collect(),
            None => Vec::new(),
        };
        // past outputs needed: the regressors' lags and the error dynamics' z + 1 terms
        let depth = union.max_lag.max(a.len()) + 1;
        let d = union.regressors.len();
        let n_sched = schedule.len();
        let signals = union.signals.len();
        let len = union.core().program_len(depth);
        let mut parts = ProgramParts {
            slots: vec![0; len.slots],
            exceptions: vec![Exception::default(); len.exceptions],
            products: vec![Product::default(); len.products],
            factors: vec![(0, 0); len.factors],
        };
        let storage = ProgramStorage {
            slots: &mut parts.slots,
            exceptions: &mut parts.exceptions,
            products: &mut parts.products,
            factors: &mut parts.factors,
        };
        let resolved = union.core().resolve(depth, signals, storage).is_some();
        let predictions = union.nk.saturating_sub(1) + settings.horizon + 1;
        Ok(Self {
            partition,
            bands,
            reweight,
            r_past: vec![0.0; a.len() + 1],
            eps: vec![0.0; a.len() + settings.horizon + 1],
            horizon: settings.horizon,
            a,
            pid,
            anti_windup,
            min_gain: settings.min_gain,
            rho,
            fallback: settings.fallback,
            weighting: settings.weighting,
            inputs: Inputs {
                signal,
                schedule,
                range,
            },
            window: vec![0.0; (signals + union.dictionary.len()) * depth + predictions],
            depth,
            program: resolved.then_some(parts),
            zones: vec![0; n_sched],
            scalars: Scalars::new(settings.bounds.midpoint()),
            sched: vec![0.0; n_sched],
            sbar: vec![0.0; modes],
            weights: vec![if modes == 1 { 1.0 } else { 0.0 }; modes],
            errors: vec![0.0; modes],
            theta: vec![0.0; d],
            values: vec![0.0; d],
            gains: vec![0.0; d],
            union,
        })
    }

    /// Non-finite measurements seen (each held the last control).
    pub fn nonfinite_measurements(&self) -> usize {
        self.scalars.nonfinite
    }

    /// Steps at which the model's control gain was too small to invert (control held).
    pub fn weak_gain_steps(&self) -> usize {
        self.scalars.weak_gain
    }

    /// Name of the controlled output.
    pub fn output_name(&self) -> &str {
        &self.union.signals[0].name
    }

    /// The common input delay of the models.
    pub fn delay(&self) -> usize {
        self.union.nk
    }
}

impl ControlLaw for Controller {
    fn step(&mut self, measurements: &[f64], reference: &[f64]) -> Control {
        let model = Model {
            union: Union {
                program: self.program.as_ref().map_or(Program::NONE, |p| Program {
                    depth: self.depth,
                    signals: self.union.signals.len(),
                    terms: self.union.dictionary.len(),
                    slots: &p.slots,
                    exceptions: &p.exceptions,
                    products: &p.products,
                    factors: &p.factors,
                }),
                ..self.union.core()
            },
            axes: self.partition.as_ref().map_or(&[][..], |p| p.axes()),
            bands: &self.bands,
            weighting: self.weighting,
            a: &self.a,
            horizon: self.horizon,
            anti_windup: self.anti_windup,
            min_gain: self.min_gain,
            rho: self.rho,
            fallback: self.fallback,
            signal: &self.inputs.signal,
            schedule: &self.inputs.schedule,
            range: &self.inputs.range,
        };
        let mut state = State {
            history: History {
                window: &mut self.window,
                depth: self.depth,
                signals: self.union.signals.len(),
                terms: self.union.dictionary.len(),
            },
            r_past: &mut self.r_past,
            eps: &mut self.eps,
            sched: &mut self.sched,
            zones: &mut self.zones,
            sbar: &mut self.sbar,
            weights: &mut self.weights,
            errors: &mut self.errors,
            theta: &mut self.theta,
            values: &mut self.values,
            gains: &mut self.gains,
            reweight: self.reweight.as_mut().map(Reweighting::core_mut),
            pid: &mut self.pid,
            scalars: &mut self.scalars,
        };
        let c = state.step(&model, measurements, reference);
        Control {
            u: c.u,
            u_ff: c.u_ff,
            u_fb: c.u_fb,
        }
    }

    fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Samples at which the [`Fallback`] replaced the inversion.
    fn fallback_steps(&self) -> usize {
        self.scalars.fallback_steps
    }
}
