//! One sample of the combined controller: weights, mixing, disturbance estimate, prediction over
//! the input delay, the target with the designed error dynamics and the nonlinear PID, the
//! fallback PI and the inversion with anti-windup.
//!
//! At sample `k`, with measurements `y(k), x(k)`:
//!
//! 1. the weights `s̃(k)` come from the measured scheduling signals at `k` (normalised salience
//!    (7), or one-hot under hierarchical switching), re-weighted by (8) from each local model's
//!    one-step error `y(k) − ŷ_m(k)` when a [`Reweighting`] is given;
//! 2. the parameters are mixed onto the union structure (11);
//! 3. `d(k) = y(k) − ŷ(k)`, the mixed one-step prediction error, low-pass filtered,
//!    `d_f(k) = ρ d_f(k−1) + (1 − ρ) d(k)`, is added to every predicted output;
//! 4. the outputs `ŷ(k+1) … ŷ(k+nk−1)` are predicted from the controls already sent, and the
//!    first output the control reaches is `ŷ(k+nk) = F + G·u(k)` (10);
//! 5. the target is `r(k+nk) + Σ_i A_i (y(k+nk−1−i) − r(k+nk−1−i))` (or, over a horizon `H`,
//!    the designed error iterated to `k+nk+H`, with `F`, `G` from the model run at two held
//!    controls) plus the nonlinear PID (13) of `e(k) = r(k) − y(k)` in output units, held to the
//!    output's trained range;
//! 6. the anti-windup (14)–(18) returns the admissible control minimising (16) from the previous
//!    control; the integrator does not integrate while the control sits at a bound in the
//!    direction the error pushes.
//!
//! The measured output and inputs are held to their trained ranges before they enter the
//! regressors. With a [`Fallback`], an incremental PI on the measured error takes over while the
//! output is outside its range and the inversion does not move the control the way that brings
//! it back (nor sits at the bound in that direction), and where the gain is too small to invert.
//! A non-finite measurement holds the last control and is counted.
//!
//! On storage of fixed size, for the single model `y(k) = 0.5 y(k−1) + 2 u(k−1)` and the error
//! pole 0.5 (`A_0 = 0.5`), from `y = 1` towards `r = 2`: the control history starts at the steady
//! control `(1 − 0.5)/2 = 0.25`, every step inverts `(r + 0.5 (y − r) − 0.5 y)/2 = 0.5`, and the
//! error halves at every sample.
//!
//! ```
//! use mmnarx_core::anti_windup::{AntiWindup, Bounds, Solver};
//! use mmnarx_core::controller::{Model, Scalars, State, Weighting};
//! use mmnarx_core::model::{History, Program, Regressor, Union};
//! use mmnarx_core::pid::{NonlinearPid, PidGains};
//! use mmnarx_core::schedule::AxisRef;
//! let regressors = [Regressor::Autoregressive { lag: 1 }, Regressor::Term { term: 0, lag: 1 }];
//! let union = Union { regressors: &regressors, factors: &[(1, 1)], terms: &[(0, 1)],
//!                     thetas: &[0.5, 2.0], nk: 1, program: Program::NONE };
//! let bounds = Bounds::new(-10.0, 10.0)?;
//! let model: Model<'_, AxisRef> = Model {
//!     union, axes: &[], bands: &[], weighting: Weighting::Mixing, a: &[0.5], horizon: 0,
//!     anti_windup: AntiWindup::new(bounds, 100.0, Solver::Newton, 50)?, min_gain: 1e-12,
//!     rho: 0.0, fallback: None, signal: &[0, 0], schedule: &[],
//!     range: &[(f64::NEG_INFINITY, f64::INFINITY); 2],
//! };
//! let zero = PidGains { k1: 0.0, k2: 0.0, k3: 0.0, k4: 0.0, k5: 0.0 };
//! // y and u at k, k−1, the term u at k, k−1, one prediction
//! let (mut window, mut r_past, mut eps) = ([0.0; 7], [0.0; 2], [0.0; 2]);
//! let (mut sbar, mut weights, mut errors) = ([0.0; 1], [1.0; 1], [0.0; 1]);
//! let (mut theta, mut values, mut gains) = ([0.0; 2], [0.0; 2], [0.0; 2]);
//! let (mut pid, mut scalars) = (NonlinearPid::new(zero)?, Scalars::new(bounds.midpoint()));
//! let mut state: State<'_, [f64; 0]> = State {
//!     history: History { window: &mut window, depth: 2, signals: 2, terms: 1 },
//!     r_past: &mut r_past, eps: &mut eps, sched: &mut [], zones: &mut [],
//!     sbar: &mut sbar, weights: &mut weights, errors: &mut errors,
//!     theta: &mut theta, values: &mut values, gains: &mut gains,
//!     reweight: None, pid: &mut pid, scalars: &mut scalars,
//! };
//! let mut y = 1.0;
//! for k in 0..4 {
//!     let u = state.step(&model, &[y], &[2.0, 2.0]).u;
//!     assert!((u - 0.5).abs() < 1e-9, "step {k}: {u}");
//!     y = 0.5 * y + 2.0 * u; // the plant is the model
//!     assert!((2.0 - y - 0.5f64.powi(k + 1)).abs() < 1e-9);
//! }
//! # Ok::<(), mmnarx_core::Error>(())
//! ```

use crate::Error;
use crate::anti_windup::AntiWindup;
use crate::math::clamp;
use crate::model::{History, Union, dot, dot_pair};
use crate::pid::{NonlinearPid, Saturation};
use crate::schedule::{Reweighting, ZoneAxis, copy, normalised_salience, switch};

/// How the local models' weights are formed in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Weighting {
    /// Normalised salience (7): the paper's mixing.
    #[default]
    Mixing,
    /// The mode of largest salience, with hysteresis: the paper's baseline.
    Hierarchical,
}

/// The incremental PI that replaces the inversion where the model cannot be trusted to be
/// inverted: `u(k) = P[u(k−1) + k_p (e(k) − e(k−1)) + k_i e(k)]`, `e = r − y` measured, `P` the
/// projection onto the bounds. The gains are in control units per output unit, so their sign is
/// the plant gain's.
///
/// ```
/// use mmnarx_core::controller::Fallback;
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
    pub fn new(kp: f64, ki: f64) -> Result<Self, Error> {
        if !(ki.is_finite() && ki != 0.0) {
            return Err(Error::InvalidParameter {
                name: "fallback integral gain",
                value: ki,
                requirement: "must be finite and non-zero (its sign is the plant gain's)",
            });
        }
        if !(kp.is_finite() && kp * ki >= 0.0) {
            return Err(Error::InvalidParameter {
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
        if self.ki < 0.0 { -1.0 } else { 1.0 }
    }
}

/// The control of one step, split into its feedforward and feedback parts (`u_ff + u_fb` is the
/// unconstrained control, `u` the admissible one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// The control sent.
    pub u: f64,
    /// The feedforward part (the inversion of the model without the PID).
    pub u_ff: f64,
    /// The feedback part.
    pub u_fb: f64,
}

/// What the step reads and never changes: the model, the schedule and the settings.
///
/// The caller guarantees what `mmnarx` checks when it builds them: ranges `lo ≤ hi`, valid axes,
/// bands (one per axis) for hierarchical weighting, and one position in the measurements per
/// signal of the model (`signal[1]`, the control, unused) and per axis (`schedule`).
#[derive(Debug, Clone, Copy)]
pub struct Model<'a, A> {
    /// The union model.
    pub union: Union<'a>,
    /// The scheduling axes; empty for a single model.
    pub axes: &'a [A],
    /// The hysteresis band of each axis (hierarchical weighting).
    pub bands: &'a [f64],
    /// Mixing or hierarchical weights.
    pub weighting: Weighting,
    /// The coefficients `A_i` of the designed error dynamics.
    pub a: &'a [f64],
    /// Inversion horizon `H ≥ 0`.
    pub horizon: usize,
    /// The anti-windup stage.
    pub anti_windup: AntiWindup,
    /// Below this |G| the inversion is not attempted.
    pub min_gain: f64,
    /// Pole ρ of the disturbance filter.
    pub rho: f64,
    /// The fallback PI, if any.
    pub fallback: Option<Fallback>,
    /// Measurement position of each model signal (index 1, the control, unused).
    pub signal: &'a [usize],
    /// Measurement position of each scheduling axis's variable.
    pub schedule: &'a [usize],
    /// Trained range `(lo, hi)` of each model signal.
    pub range: &'a [(f64, f64)],
}

/// The scalar state of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scalars {
    /// Whether the first finite sample has been seen.
    pub started: bool,
    /// The control sent at the previous step.
    pub last_u: f64,
    /// Where the previous unconstrained inversion lay relative to the bounds.
    pub last_sat: Saturation,
    /// The filtered disturbance estimate `d_f`.
    pub disturbance: f64,
    /// The previous measured error.
    pub last_error: f64,
    /// Non-finite measurements seen.
    pub nonfinite: usize,
    /// Steps where the gain was too small to invert.
    pub weak_gain: usize,
    /// Steps where the fallback replaced the inversion.
    pub fallback_steps: usize,
    /// Whether the hierarchical switch has chosen a cell.
    pub switched: bool,
}

impl Scalars {
    /// The state before the first step, the control at `u0`.
    pub fn new(u0: f64) -> Self {
        Self {
            started: false,
            last_u: u0,
            last_sat: Saturation::None,
            disturbance: 0.0,
            last_error: 0.0,
            nonfinite: 0,
            weak_gain: 0,
            fallback_steps: 0,
            switched: false,
        }
    }
}

/// What the step changes, on the caller's storage. With `z = a.len()`, `modes` local models,
/// `d` union regressors and `n` axes: `r_past` holds `z + 1` values, `eps` `z + H + 1`, `sched`
/// `n`, `zones` `n`, `sbar`, `weights` and `errors` `modes` (`weights` starts at 1 for a single
/// model), `theta`, `values` and `gains` `d`; the history's window `depth = max(max lag, z) + 1`
/// per signal and per dictionary term and `nk − 1 + H + 1` predictions.
#[derive(Debug)]
pub struct State<'a, S> {
    /// The signal window.
    pub history: History<'a>,
    /// Past references `r(k), r(k−1), …`.
    pub r_past: &'a mut [f64],
    /// The designed errors over the horizon.
    pub eps: &'a mut [f64],
    /// The scheduling values at `k`.
    pub sched: &'a mut [f64],
    /// The hierarchical switch's current zone per axis.
    pub zones: &'a mut [usize],
    /// Normalised (or one-hot) saliences.
    pub sbar: &'a mut [f64],
    /// The weights in use.
    pub weights: &'a mut [f64],
    /// Each mode's one-step error.
    pub errors: &'a mut [f64],
    /// The mixed parameters.
    pub theta: &'a mut [f64],
    /// Regressor values.
    pub values: &'a mut [f64],
    /// Regressor gains on `u(k)`.
    pub gains: &'a mut [f64],
    /// The re-weighting (8), if on.
    pub reweight: Option<&'a mut Reweighting<S>>,
    /// The nonlinear PID (13) and its state.
    pub pid: &'a mut NonlinearPid,
    /// The scalar state.
    pub scalars: &'a mut Scalars,
}

impl<S: AsRef<[f64]> + AsMut<[f64]>> State<'_, S> {
    fn range<A: ZoneAxis>(model: &Model<'_, A>, s: usize) -> (f64, f64) {
        model
            .range
            .get(s)
            .copied()
            .unwrap_or((f64::NEG_INFINITY, f64::INFINITY))
    }

    /// The mixed model's output at the horizon last evaluated.
    fn mixed_output(&self) -> f64 {
        dot(self.theta, self.values)
    }

    /// The mixed model's output at `k` with the whole control history set to `u`.
    fn output_with_steady_control<A: ZoneAxis>(&mut self, model: &Model<'_, A>, u: f64) -> f64 {
        self.history.fill(1, u);
        model.union.refresh_terms(&mut self.history, true);
        model
            .union
            .evaluate(&self.history, 0, self.values, self.gains);
        self.mixed_output()
    }

    /// The steady control that holds the current output with the current inputs: the model's
    /// fixed point, affine in the control. Used to start the control history.
    fn steady_control<A: ZoneAxis>(&mut self, model: &Model<'_, A>) -> f64 {
        let b = model.anti_windup.bounds();
        let y0 = self.output_with_steady_control(model, 0.0);
        let y1 = self.output_with_steady_control(model, 1.0);
        let y = self.history.at(0, 0);
        let gain = y1 - y0;
        let u = if gain.abs() > model.min_gain && ((y - y0) / gain).is_finite() {
            b.clamp((y - y0) / gain)
        } else {
            b.midpoint()
        };
        self.history.fill(1, u);
        model.union.refresh_terms(&mut self.history, true);
        u
    }

    fn compute_weights<A: ZoneAxis>(&mut self, model: &Model<'_, A>, measurements: &[f64]) {
        if model.axes.is_empty() {
            return;
        }
        for (v, &pos) in self.sched.iter_mut().zip(model.schedule) {
            *v = measurements.get(pos).copied().unwrap_or(f64::NAN);
        }
        let ok = match model.weighting {
            Weighting::Hierarchical => switch(
                model.axes,
                model.bands,
                self.zones,
                &mut self.scalars.switched,
                self.sched,
                self.sbar,
            )
            .is_some(),
            Weighting::Mixing => normalised_salience(model.axes, self.sched, self.sbar),
        };
        if !ok {
            return; // keep the previous weights
        }
        match &self.reweight {
            Some(rw) => {
                rw.apply(self.sbar, self.weights);
            }
            None => copy(self.sbar, self.weights),
        }
    }

    /// `(F_H, G_H, target_H)` over the horizon `H`: the output at `k + nk + H` with the control
    /// held at `v` from `k` on, `F_H + G_H v`, from the model run at two held values, and the
    /// target there: the reference plus the designed error `ε(j+1) = Σ A_i ε(j−i)` iterated from
    /// the errors known at `k + nk − 1` and before.
    fn over_horizon<A: ZoneAxis>(
        &mut self,
        model: &Model<'_, A>,
        reference: &[f64],
        d: f64,
    ) -> (f64, f64, f64) {
        let nk = model.union.nk;
        let end = nk + model.horizon;
        let b = model.anti_windup.bounds();
        let v0 = self.scalars.last_u;
        let dv = 0.01 * (b.max() - b.min());
        let mut out = [0.0; 2];
        for (o, v) in out.iter_mut().zip([v0, v0 + dv]) {
            for h in nk..=end {
                model.union.evaluate_held(&self.history, h, v, self.values);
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
        let z = model.a.len();
        for i in 0..z.min(self.eps.len()) {
            let off = nk as isize - z as isize + i as isize;
            self.eps[i] = self.history.at(0, off) - r_at(off, self.r_past);
        }
        for j in z..self.eps.len() {
            self.eps[j] = (0..z).map(|i| model.a[i] * self.eps[j - 1 - i]).sum();
        }
        let eps_end = self.eps.last().copied().unwrap_or(0.0);
        (f, g, r_at(end as isize, self.r_past) + eps_end)
    }

    /// One step of the [`Fallback`]: the last control changed by `increment`, held to the bounds.
    fn fall_back<A: ZoneAxis>(&mut self, model: &Model<'_, A>, increment: f64) -> Control {
        let s = &mut *self.scalars;
        s.fallback_steps += 1;
        let held = s.last_u;
        let u = model.anti_windup.bounds().clamp(held + increment);
        s.last_sat = Saturation::None;
        s.last_u = u;
        Control {
            u,
            u_ff: held,
            u_fb: u - held,
        }
    }

    fn hold(&self) -> Control {
        let u = self.scalars.last_u;
        Control {
            u,
            u_ff: u,
            u_fb: 0.0,
        }
    }

    /// One sample: the control for the measurements at `k` and the reference from `k` on
    /// (`reference[j] = r(k + j)`, the last value held beyond its end). Always finite and within
    /// the bounds; allocation-free.
    pub fn step<A: ZoneAxis>(
        &mut self,
        model: &Model<'_, A>,
        measurements: &[f64],
        reference: &[f64],
    ) -> Control {
        let finite = |pos: usize| measurements.get(pos).is_some_and(|v| v.is_finite());
        let needed_finite = model
            .signal
            .iter()
            .enumerate()
            .filter(|(s, _)| *s != 1)
            .chain(model.schedule.iter().enumerate())
            .all(|(_, &pos)| finite(pos));
        let r_now = reference.first().copied().unwrap_or(f64::NAN);
        if !self.scalars.started && (!needed_finite || !r_now.is_finite()) {
            self.scalars.nonfinite += 1;
            return self.hold();
        }
        // 1. history: shift and write the measurements at k, the control sent at k−1; a
        // non-finite value keeps the signal's last finite one, so the time alignment holds
        if self.scalars.started {
            self.history.shift();
            self.history.set(1, -1, self.scalars.last_u);
            self.r_past.rotate_right(1);
        }
        for (s, &pos) in model.signal.iter().enumerate() {
            if s == 1 {
                continue;
            }
            // every signal the model reads held to its trained range
            let (lo, hi) = Self::range(model, s);
            let value = clamp(measurements.get(pos).copied().unwrap_or(f64::NAN), lo, hi);
            if !self.scalars.started {
                self.history.fill(s, value);
            } else if finite(pos) {
                self.history.set(s, 0, value);
            } else {
                let held = self.history.at(s, -1);
                self.history.set(s, 0, held);
            }
        }
        // the terms the values just written change, the older ones shifted along
        model
            .union
            .refresh_terms(&mut self.history, !self.scalars.started);
        if !needed_finite || !r_now.is_finite() {
            let previous = self.r_past.get(1).copied().unwrap_or(0.0);
            if let Some(r) = self.r_past.first_mut() {
                *r = previous;
            }
            self.scalars.nonfinite += 1;
            return self.hold();
        }
        if let Some(r) = self.r_past.first_mut() {
            *r = r_now;
        }
        // the measured output for the PID; the model's regressors read it held to its range
        let y_measured = model
            .signal
            .first()
            .and_then(|&pos| measurements.get(pos))
            .copied()
            .unwrap_or(f64::NAN);
        let y = self.history.at(0, 0);
        if !self.scalars.started {
            self.compute_weights(model, measurements);
            model.union.mix(self.weights, self.theta);
            self.scalars.last_u = self.steady_control(model);
            self.r_past.iter_mut().for_each(|r| *r = r_now);
            self.scalars.last_error = r_now - y_measured;
            self.scalars.started = true;
        }
        // 2. one-step predictions of y(k) by every mode, re-weighting (8), weights, mixing (11)
        model
            .union
            .evaluate(&self.history, 0, self.values, self.gains);
        if let Some(rw) = &mut self.reweight {
            model.union.outputs(self.values, self.errors);
            for e in self.errors.iter_mut() {
                *e = y - *e;
            }
            rw.push(self.errors);
        }
        self.compute_weights(model, measurements);
        model.union.mix(self.weights, self.theta);
        // 3. disturbance estimate: the mixed one-step prediction error, low-pass filtered
        let rho = model.rho;
        self.scalars.disturbance =
            rho * self.scalars.disturbance + (1.0 - rho) * (y - self.mixed_output());
        let d = self.scalars.disturbance;
        // 4. predicted outputs up to k+nk−1, then F and G at k+nk (10)
        let nk = model.union.nk;
        for h in 1..nk {
            model
                .union
                .evaluate(&self.history, h, self.values, self.gains);
            let yh = self.mixed_output() + d;
            self.history.set(0, h as isize, yh);
        }
        model
            .union
            .evaluate(&self.history, nk, self.values, self.gains);
        let (f, g) = dot_pair(self.theta, self.values, self.gains);
        let f = f + d;
        // 5. target with the designed error dynamics and the PID in output units
        let r_past = &*self.r_past;
        let r_at = |off: isize| -> f64 {
            if off >= 0 {
                let i = (off as usize).min(reference.len().saturating_sub(1));
                reference.get(i).copied().unwrap_or(r_now)
            } else {
                r_past.get((-off) as usize).copied().unwrap_or(r_now)
            }
        };
        let mut target = r_at(nk as isize);
        for (i, a) in model.a.iter().enumerate() {
            let off = nk as isize - 1 - i as isize;
            target += a * (self.history.at(0, off) - r_at(off));
        }
        let (f, g, target) = if model.horizon == 0 {
            (f, g, target)
        } else {
            self.over_horizon(model, reference, d)
        };
        let e = r_now - y_measured;
        let de = e - self.scalars.last_error;
        self.scalars.last_error = e;
        let invertible = g.abs() > model.min_gain && f.is_finite() && target.is_finite();
        let (lo, hi) = Self::range(model, 0);
        if let Some(fallback) = model.fallback {
            // out of range, the inversion only sees the clamped output: it keeps control as long
            // as its control moves the way that brings the output back
            // (or already sits at the bound in that direction)
            let toward = e * fallback.sign();
            let b = model.anti_windup.bounds();
            let u_inv = b.clamp((target - f) / g);
            let at_limit = if toward > 0.0 {
                u_inv >= b.max()
            } else {
                u_inv <= b.min()
            };
            let outside = (y_measured > hi || y_measured < lo)
                && (u_inv - self.scalars.last_u) * toward <= 0.0
                && !at_limit;
            if outside || !invertible {
                return self.fall_back(model, fallback.increment(e, de));
            }
        }
        let sat = match (self.scalars.last_sat, g < 0.0) {
            (Saturation::None, _) => Saturation::None,
            (s, false) => s,
            (Saturation::Upper, true) => Saturation::Lower,
            (Saturation::Lower, true) => Saturation::Upper,
        };
        let fb = self.pid.step(e, sat);
        // the target held to the output range the model knows: beyond it the inversion would
        // extrapolate
        let target = clamp(target + fb, lo, hi);
        // 6. inversion with anti-windup
        if !invertible {
            self.scalars.weak_gain += 1;
            return self.hold();
        }
        let u = model.anti_windup.solve(self.scalars.last_u, f, g, target);
        // saturated when the unconstrained inversion lies beyond a bound (the barrier keeps the
        // admissible control just inside it, so u itself never touches the bound)
        let bounds = model.anti_windup.bounds();
        let wanted = (target - f) / g;
        self.scalars.last_sat = if wanted > bounds.max() {
            Saturation::Upper
        } else if wanted < bounds.min() {
            Saturation::Lower
        } else {
            Saturation::None
        };
        self.scalars.last_u = u;
        Control {
            u,
            u_ff: (target - fb - f) / g,
            u_fb: fb / g,
        }
    }
}
