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
use crate::schedule::hysteresis::HierarchicalSwitch;
use crate::schedule::partition::Partition;
use crate::schedule::reweight::Reweighting;

use super::ControlError;
use super::anti_windup::{AntiWindup, Bounds, Solver, beta_for_range};
use super::feedforward::{History, UnionModel};
use super::pid::{NonlinearPid, PidGains, Saturation};
use super::poles::error_dynamics;

/// How the local models' weights are formed in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weighting {
    /// Normalised salience (7): the paper's mixing.
    #[default]
    Mixing,
    /// The mode of largest salience, with hysteresis: the paper's baseline.
    Hierarchical,
}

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

/// The feedback that replaces the inversion while the measured output is outside the range the
/// models were trained on and the inversion does not move the control the way that brings it
/// back (the regressors are clamped there, so the model cannot see how far out the plant is, and
/// a mode whose gain has the wrong sign out there would hold the control at a bound for good),
/// and where the inversion gain is too small to invert: an incremental PI on the measured error,
/// from the last control sent,
///
/// `u(k) = P[u(k−1) + k_p (e(k) − e(k−1)) + k_i e(k)]`, `e = r − y` (measured),
///
/// `P` the projection onto the bounds; the inversion takes over again at the first sample where
/// it corrects (or the output is back inside the range). The nonlinear PID does not integrate
/// meanwhile. The gains are in control units per output unit, so their sign is the plant
/// gain's (the direction the inversion is checked against).
///
/// ```
/// use mmnarx::control::controller::Fallback;
/// let f = Fallback::new(-0.5, -0.05).unwrap();
/// assert_eq!(f.increment(0.2, 0.1), -0.5 * 0.1 - 0.05 * 0.2);
/// assert!(Fallback::new(0.5, -0.05).is_err()); // gains of opposite signs
/// assert!(Fallback::new(0.0, 0.0).is_err()); // no sign
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fallback {
    kp: f64,
    ki: f64,
}

impl Fallback {
    /// Gains `k_p`, `k_i`: finite, `k_i ≠ 0`, `k_p` zero or of the sign of `k_i`.
    pub fn new(kp: f64, ki: f64) -> Result<Self, ControlError> {
        if !(ki.is_finite() && ki != 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "fallback integral gain",
                value: ki,
                requirement: "must be finite and non-zero (its sign is the plant gain's)",
            });
        }
        if !(kp.is_finite() && kp * ki >= 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "fallback proportional gain",
                value: kp,
                requirement: "must be finite, zero or of the integral gain's sign",
            });
        }
        Ok(Self { kp, ki })
    }

    /// The change of control `k_p (e(k) − e(k−1)) + k_i e(k)` for the error `e` at `k` and its
    /// change `de`.
    pub fn increment(&self, e: f64, de: f64) -> f64 {
        self.kp * de + self.ki * e
    }

    /// The sign of the plant gain these gains assume (`+1` or `−1`).
    fn sign(&self) -> f64 {
        self.ki.signum()
    }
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

/// The combined controller; see the module documentation.
#[derive(Debug)]
pub struct Controller {
    union: UnionModel,
    partition: Option<Partition>,
    switch: Option<HierarchicalSwitch>,
    reweight: Option<Reweighting>,
    a: Vec<f64>,
    horizon: usize,
    pid: NonlinearPid,
    anti_windup: AntiWindup,
    min_gain: f64,
    rho: f64,
    fallback: Option<Fallback>,
    inputs: Inputs,
    // state
    history: History,
    r_past: Vec<f64>,
    started: bool,
    last_u: f64,
    last_sat: Saturation,
    disturbance: f64,
    last_error: f64,
    nonfinite: usize,
    weak_gain: usize,
    fallback_steps: usize,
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
        let switch = match (&partition, settings.weighting) {
            (Some(p), Weighting::Hierarchical) => Some(HierarchicalSwitch::new(p)),
            _ => None,
        };
        // past outputs needed: the regressors' lags and the error dynamics' z + 1 terms
        let depth = union.max_lag.max(a.len()) + 1;
        let history = History::new(
            union.signals.len(),
            depth,
            union.nk.saturating_sub(1) + settings.horizon + 1,
        );
        let d = union.regressors.len();
        let n_sched = schedule.len();
        Ok(Self {
            partition,
            switch,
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
            inputs: Inputs {
                signal,
                schedule,
                range,
            },
            history,
            started: false,
            last_u: settings.bounds.midpoint(),
            last_sat: Saturation::None,
            disturbance: 0.0,
            last_error: 0.0,
            nonfinite: 0,
            weak_gain: 0,
            fallback_steps: 0,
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
        self.nonfinite
    }

    /// Steps at which the model's control gain was too small to invert (control held).
    pub fn weak_gain_steps(&self) -> usize {
        self.weak_gain
    }

    /// Name of the controlled output.
    pub fn output_name(&self) -> &str {
        &self.union.signals[0].name
    }

    /// The common input delay of the models.
    pub fn delay(&self) -> usize {
        self.union.nk
    }

    /// The mixed model's output at the horizon last evaluated.
    fn mixed_output(&self) -> f64 {
        dot(&self.theta, &self.values)
    }

    /// The mixed model's output at `k` with the whole control history set to `u`.
    fn output_with_steady_control(&mut self, u: f64) -> f64 {
        self.history.fill(1, u);
        self.union
            .evaluate(&self.history, 0, &mut self.values, &mut self.gains);
        self.mixed_output()
    }

    /// The steady control that holds the current output with the current inputs: the model's
    /// fixed point, affine in the control. Used to start the control history.
    fn steady_control(&mut self) -> f64 {
        let b = self.anti_windup.bounds();
        let y0 = self.output_with_steady_control(0.0);
        let y1 = self.output_with_steady_control(1.0);
        let y = self.history.at(0, 0);
        let gain = y1 - y0;
        let u = if gain.abs() > self.min_gain && ((y - y0) / gain).is_finite() {
            b.clamp((y - y0) / gain)
        } else {
            b.midpoint()
        };
        self.history.fill(1, u);
        u
    }

    fn compute_weights(&mut self, measurements: &[f64]) {
        let Some(p) = &self.partition else {
            return;
        };
        for (v, &pos) in self.sched.iter_mut().zip(&self.inputs.schedule) {
            *v = measurements[pos];
        }
        let ok = match &mut self.switch {
            Some(sw) => sw.select(p, &self.sched, &mut self.sbar).is_ok(),
            None => p.salience(&self.sched, &mut self.sbar).is_ok(),
        };
        if !ok {
            return; // keep the previous weights
        }
        match &self.reweight {
            Some(rw) => {
                if rw.apply(&self.sbar, &mut self.weights).is_err() {
                    self.weights.copy_from_slice(&self.sbar);
                }
            }
            None => self.weights.copy_from_slice(&self.sbar),
        }
    }

    /// `(F_H, G_H, target_H)` over the horizon `H`: the output at `k + nk + H` with the control
    /// held at `v` from `k` on, `F_H + G_H v`, from the model run at two held values (exactly
    /// affine when no output-holding term multiplies the control or the output by itself; the
    /// secant otherwise), and the target there: the reference plus the designed error
    /// `ε(j+1) = Σ A_i ε(j−i)` iterated from the errors known at `k + nk − 1` and before.
    /// The predicted outputs up to `k + nk − 1` must be in the history already.
    fn over_horizon(&mut self, reference: &[f64], d: f64) -> (f64, f64, f64) {
        let nk = self.union.nk;
        let end = nk + self.horizon;
        let b = self.anti_windup.bounds();
        let v0 = self.last_u;
        let dv = 0.01 * (b.max() - b.min());
        let mut out = [0.0; 2];
        for (o, v) in out.iter_mut().zip([v0, v0 + dv]) {
            for h in nk..=end {
                self.union
                    .evaluate_held(&self.history, h, v, &mut self.values);
                let y = self.mixed_output() + d;
                self.history.set(0, h as isize, y);
            }
            *o = self.history.at(0, end as isize);
        }
        let g = (out[1] - out[0]) / dv;
        let f = out[0] - g * v0;
        // designed errors: the known ones up to k + nk − 1, then the recursion to k + nk + H
        let r_at = |off: isize, r_past: &[f64]| -> f64 {
            if off >= 0 {
                let i = (off as usize).min(reference.len().saturating_sub(1));
                reference.get(i).copied().unwrap_or(0.0)
            } else {
                r_past.get((-off) as usize).copied().unwrap_or(0.0)
            }
        };
        let z = self.a.len();
        for i in 0..z {
            let off = nk as isize - z as isize + i as isize;
            self.eps[i] = self.history.at(0, off) - r_at(off, &self.r_past);
        }
        for j in z..self.eps.len() {
            self.eps[j] = (0..z).map(|i| self.a[i] * self.eps[j - 1 - i]).sum();
        }
        let eps_end = self.eps.last().copied().unwrap_or(0.0);
        (f, g, r_at(end as isize, &self.r_past) + eps_end)
    }

    /// One step of the [`Fallback`]: the last control changed by `increment`, held to the bounds.
    fn fall_back(&mut self, increment: f64) -> Control {
        self.fallback_steps += 1;
        let held = self.last_u;
        let u = self.anti_windup.bounds().clamp(held + increment);
        self.last_sat = Saturation::None;
        self.last_u = u;
        Control {
            u,
            u_ff: held,
            u_fb: u - held,
        }
    }

    fn hold(&self) -> Control {
        Control {
            u: self.last_u,
            u_ff: self.last_u,
            u_fb: 0.0,
        }
    }
}

impl ControlLaw for Controller {
    fn step(&mut self, measurements: &[f64], reference: &[f64]) -> Control {
        let finite = |pos: usize| measurements.get(pos).is_some_and(|v| v.is_finite());
        let needed_finite = self
            .inputs
            .signal
            .iter()
            .enumerate()
            .filter(|(s, _)| *s != 1)
            .chain(self.inputs.schedule.iter().enumerate())
            .all(|(_, &pos)| finite(pos));
        let r_now = reference.first().copied().unwrap_or(f64::NAN);
        if !self.started && (!needed_finite || !r_now.is_finite()) {
            self.nonfinite += 1;
            return self.hold();
        }
        // 1. history: shift and write the measurements at k, the control sent at k−1; a
        // non-finite value keeps the signal's last finite one, so the time alignment holds
        if self.started {
            self.history.shift();
            self.history.set(1, -1, self.last_u);
            self.r_past.rotate_right(1);
        }
        for (s, &pos) in self.inputs.signal.iter().enumerate() {
            if s == 1 {
                continue;
            }
            // every signal the model reads held to its trained range
            let (lo, hi) = self.inputs.range[s];
            let value = measurements[pos].clamp(lo, hi);
            if !self.started {
                self.history.fill(s, value);
            } else if finite(pos) {
                self.history.set(s, 0, value);
            } else {
                let held = self.history.at(s, -1);
                self.history.set(s, 0, held);
            }
        }
        if !needed_finite || !r_now.is_finite() {
            self.r_past[0] = self.r_past.get(1).copied().unwrap_or(0.0);
            self.nonfinite += 1;
            return self.hold();
        }
        self.r_past[0] = r_now;
        // the measured output for the PID; the model's regressors read it held to its range
        let y_measured = measurements[self.inputs.signal[0]];
        let y = self.history.at(0, 0);
        if !self.started {
            self.compute_weights(measurements);
            self.union.mix(&self.weights, &mut self.theta);
            self.last_u = self.steady_control();
            self.r_past.iter_mut().for_each(|r| *r = r_now);
            self.last_error = r_now - y_measured;
            self.started = true;
        }
        // 2. one-step predictions of y(k) by every mode, re-weighting (8), weights, mixing (11)
        self.union
            .evaluate(&self.history, 0, &mut self.values, &mut self.gains);
        if let Some(rw) = &mut self.reweight {
            for (e, th) in self.errors.iter_mut().zip(&self.union.thetas) {
                *e = y - dot(th, &self.values);
            }
            // a wrong length cannot happen (sized at construction); ignore defensively
            let _ = rw.push(&self.errors);
        }
        self.compute_weights(measurements);
        self.union.mix(&self.weights, &mut self.theta);
        // 3. disturbance estimate: the mixed one-step prediction error, low-pass filtered
        self.disturbance =
            self.rho * self.disturbance + (1.0 - self.rho) * (y - self.mixed_output());
        let d = self.disturbance;
        // 4. predicted outputs up to k+nk−1, then F and G at k+nk (10)
        let nk = self.union.nk;
        for h in 1..nk {
            self.union
                .evaluate(&self.history, h, &mut self.values, &mut self.gains);
            let yh = self.mixed_output() + d;
            self.history.set(0, h as isize, yh);
        }
        self.union
            .evaluate(&self.history, nk, &mut self.values, &mut self.gains);
        let f = self.mixed_output() + d;
        let g = dot(&self.theta, &self.gains);
        // 5. target with the designed error dynamics and the PID in output units
        let r_at = |off: isize| -> f64 {
            if off >= 0 {
                let i = (off as usize).min(reference.len().saturating_sub(1));
                reference.get(i).copied().unwrap_or(r_now)
            } else {
                self.r_past.get((-off) as usize).copied().unwrap_or(r_now)
            }
        };
        let mut target = r_at(nk as isize);
        for (i, a) in self.a.iter().enumerate() {
            let off = nk as isize - 1 - i as isize;
            target += a * (self.history.at(0, off) - r_at(off));
        }
        let (f, g, target) = if self.horizon == 0 {
            (f, g, target)
        } else {
            self.over_horizon(reference, d)
        };
        let e = r_now - y_measured;
        let de = e - self.last_error;
        self.last_error = e;
        let invertible = g.abs() > self.min_gain && f.is_finite() && target.is_finite();
        if let Some(fallback) = self.fallback {
            let (lo, hi) = self.inputs.range[0];
            // out of range, the inversion only sees the clamped output: it keeps control as long
            // as its control moves the way that brings the output back
            // (or already sits at the bound in that direction)
            let toward = e * fallback.sign();
            let b = self.anti_windup.bounds();
            let u_inv = b.clamp((target - f) / g);
            let at_limit = if toward > 0.0 {
                u_inv >= b.max()
            } else {
                u_inv <= b.min()
            };
            let outside = (y_measured > hi || y_measured < lo)
                && (u_inv - self.last_u) * toward <= 0.0
                && !at_limit;
            if outside || !invertible {
                return self.fall_back(fallback.increment(e, de));
            }
        }
        let sat = match (self.last_sat, g < 0.0) {
            (Saturation::None, _) => Saturation::None,
            (s, false) => s,
            (Saturation::Upper, true) => Saturation::Lower,
            (Saturation::Lower, true) => Saturation::Upper,
        };
        let fb = self.pid.step(e, sat);
        // the target held to the output range the model knows: beyond it the inversion would
        // extrapolate (an output pinned outside, at a fuel cut say, would ask for a slow decay
        // the model can only reach by pushing further out)
        let (lo, hi) = self.inputs.range[0];
        let target = (target + fb).clamp(lo, hi);
        // 6. inversion with anti-windup
        if !invertible {
            self.weak_gain += 1;
            return self.hold();
        }
        let u = self.anti_windup.solve(self.last_u, f, g, target);
        // saturated when the unconstrained inversion lies beyond a bound (the barrier keeps the
        // admissible control just inside it, so u itself never touches the bound)
        let bounds = self.anti_windup.bounds();
        let wanted = (target - f) / g;
        self.last_sat = if wanted > bounds.max() {
            Saturation::Upper
        } else if wanted < bounds.min() {
            Saturation::Lower
        } else {
            Saturation::None
        };
        self.last_u = u;
        Control {
            u,
            u_ff: (target - fb - f) / g,
            u_fb: fb / g,
        }
    }

    fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Samples at which the [`Fallback`] replaced the inversion.
    fn fallback_steps(&self) -> usize {
        self.fallback_steps
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
