//! The control law: what a controller computes at one sample ([`Control`]), the trait every
//! controller implements ([`ControlLaw`]) and the PI baseline ([`PiController`]), plain or around
//! a static map.

use super::ControlError;
use super::anti_windup::Bounds;
use super::pid::Saturation;

/// The control computed at one sample: `u` is what is applied, `u_ff` and `u_fb` its feedforward
/// and feedback parts (for the log; `u` is their sum, possibly limited to the bounds).
///
/// ```
/// use mmnarx::control::anti_windup::Bounds;
/// use mmnarx::control::law::{Control, ControlLaw, PiController};
/// let mut pi = PiController::new(1.0, 0.0, Bounds::new(0.0, 1.0).unwrap(), 0)
///     .unwrap()
///     .with_feedforward(Box::new(|_: &[f64], _| 0.8));
/// // e = 0.5: the parts sum to 1.3, the applied control is limited to u_max = 1
/// assert_eq!(pi.step(&[0.0], &[0.5]), Control { u: 1.0, u_ff: 0.8, u_fb: 0.5 });
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Control {
    /// The control applied, `u(k)`.
    pub u: f64,
    /// Its feedforward part.
    pub u_ff: f64,
    /// Its feedback part.
    pub u_fb: f64,
}

/// A control law, sampled by [`closed_loop::run`](crate::closed_loop::run) (its module
/// documentation gives the timing convention).
///
/// ```
/// use mmnarx::control::law::{Control, ControlLaw};
/// /// u(k) = r(k+1): a pure feedforward for the plant y(k+1) = u(k).
/// struct Inverse;
/// impl ControlLaw for Inverse {
///     fn step(&mut self, _y: &[f64], reference: &[f64]) -> Control {
///         let next = reference.get(1).or(reference.first()).copied().unwrap_or(0.0);
///         Control { u: next, u_ff: next, u_fb: 0.0 }
///     }
/// }
/// assert_eq!(Inverse.step(&[0.0], &[1.0, 2.0]).u, 2.0);
/// assert!(Inverse.weights().is_empty());
/// ```
pub trait ControlLaw {
    /// The control `u(k)` from the measurements `y(k)` (in the plant's signal order) and the
    /// reference from `k` on (`reference[0] = r(k)`, never empty). Must return a finite `u`.
    fn step(&mut self, measurements: &[f64], reference: &[f64]) -> Control;

    /// The mixing weights used at the last step, for the log; empty for laws without modes.
    fn weights(&self) -> &[f64] {
        &[]
    }

    /// Samples at which a fallback feedback replaced the law's own control (where its model was
    /// not to be trusted); 0 for laws without one.
    fn fallback_steps(&self) -> usize {
        0
    }
}

/// The feedforward of a [`PiController`]: the control for the measurements `y(k)` and the
/// reference `r(k)` (it may keep working memory of its own).
pub type Feedforward = Box<dyn FnMut(&[f64], f64) -> f64 + Send>;

/// A PI around an optional feedforward, the baseline the model-based controller is compared with:
///
/// `u(k) = P[ff(y(k), r(k)) + (k_p e(k) + k_i Σ_{i≤k} e(i)) / Ĝ]`, `e(k) = r(k) − y(k)`,
///
/// `P` the projection onto the bounds, `ff = 0` without a feedforward. [`PiController::new`] is
/// the plain PI (`Ĝ = 1`, gains in control units per output unit);
/// [`PiController::around_map`] scales dimensionless loop gains `k_p, k_i ≥ 0` by a model's
/// steady gain `Ĝ`, whose sign is then the correction's.
///
/// Anti-windup by conditional integration: `e(k)` is left out of the sum when the previous control
/// sat at a bound and integrating would push it further out (`k_i sign(Ĝ) e > 0` at `u_max`,
/// `< 0` at `u_min`). A non-finite measurement, reference, feedforward or PI part holds the
/// previous control (before the first step: the bounds' projection of 0 for the plain PI, the
/// bounds' midpoint around a map). In the [`Control`] it returns, `u_ff` is the feedforward and
/// `u_fb` the unlimited PI part.
///
/// ```
/// use mmnarx::control::law::{ControlLaw, PiController};
/// use mmnarx::control::anti_windup::Bounds;
/// let mut pi = PiController::new(2.0, 0.5, Bounds::new(-1.0, 1.0).unwrap(), 0)
///     .unwrap()
///     .with_feedforward(Box::new(|y: &[f64], _| 0.1 * y[0]));
/// let c = pi.step(&[0.5], &[0.7]);
/// // ff = 0.05, PI = 2·0.2 + 0.5·0.2 = 0.5
/// assert!((c.u_ff - 0.05).abs() < 1e-15 && (c.u_fb - 0.5).abs() < 1e-15 && (c.u - 0.55).abs() < 1e-15);
/// ```
pub struct PiController {
    kp: f64,
    ki: f64,
    /// `Ĝ`: 1 for the plain PI.
    gain: f64,
    bounds: Bounds,
    output: usize,
    feedforward: Option<Feedforward>,
    integral: f64,
    last: Control,
}

impl std::fmt::Debug for PiController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PiController")
            .field("kp", &self.kp)
            .field("ki", &self.ki)
            .field("gain", &self.gain)
            .field("bounds", &self.bounds)
            .field("output", &self.output)
            .field("feedforward", &self.feedforward.is_some())
            .field("integral", &self.integral)
            .field("last", &self.last)
            .finish()
    }
}

impl PiController {
    /// A plain PI on the measured signal `output` (index into the measurement slice) with finite
    /// gains.
    ///
    /// ```
    /// use mmnarx::control::law::PiController;
    /// use mmnarx::control::anti_windup::Bounds;
    /// assert!(PiController::new(f64::NAN, 0.1, Bounds::new(0.0, 1.0).unwrap(), 0).is_err());
    /// ```
    pub fn new(kp: f64, ki: f64, bounds: Bounds, output: usize) -> Result<Self, ControlError> {
        for (name, value) in [("kp", kp), ("ki", ki)] {
            if !value.is_finite() {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "a PI gain must be finite",
                });
            }
        }
        let last = Control {
            u: bounds.clamp(0.0),
            u_ff: 0.0,
            u_fb: 0.0,
        };
        Ok(PiController {
            kp,
            ki,
            gain: 1.0,
            bounds,
            output,
            feedforward: None,
            integral: 0.0,
            last,
        })
    }

    /// A PI on measurement `output` with loop gains `kp, ki ≥ 0` around the static map `map`, for
    /// a plant of steady gain `gain ≠ 0`.
    ///
    /// ```
    /// use mmnarx::control::law::{ControlLaw, PiController};
    /// use mmnarx::control::anti_windup::Bounds;
    /// // map u = r / 4, plant gain −2 (u up, y down): the correction has the gain's sign
    /// let map = Box::new(|_: &[f64], r: f64| r / 4.0);
    /// let mut pi = PiController::around_map(0.5, 0.1, -2.0, Bounds::new(-10.0, 10.0)?, 0, map)?;
    /// let c = pi.step(&[1.0], &[2.0]);
    /// // e = 1: u = 0.5 + (0.5·1 + 0.1·1) / (−2) = 0.2
    /// assert!((c.u - 0.2).abs() < 1e-15);
    /// // the sign is the model's: a negative loop gain is refused, and so is a zero plant gain
    /// let map = || Box::new(|_: &[f64], _| 0.0);
    /// assert!(PiController::around_map(-1.0, 0.0, 1.0, Bounds::new(0.0, 1.0)?, 0, map()).is_err());
    /// assert!(PiController::around_map(1.0, 0.0, 0.0, Bounds::new(0.0, 1.0)?, 0, map()).is_err());
    /// # Ok::<(), mmnarx::control::ControlError>(())
    /// ```
    pub fn around_map(
        kp: f64,
        ki: f64,
        gain: f64,
        bounds: Bounds,
        output: usize,
        map: Feedforward,
    ) -> Result<Self, ControlError> {
        for (name, value) in [("kp", kp), ("ki", ki)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "a loop gain must be finite and ≥ 0 (its sign comes from the model)",
                });
            }
        }
        if !(gain.is_finite() && gain != 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "steady gain",
                value: gain,
                requirement: "must be finite and non-zero",
            });
        }
        Ok(Self {
            kp,
            ki,
            gain,
            bounds,
            output,
            feedforward: Some(map),
            integral: 0.0,
            last: Control {
                u: bounds.midpoint(),
                u_ff: bounds.midpoint(),
                u_fb: 0.0,
            },
        })
    }

    /// Sets the feedforward term `ff(y(k), r(k))` of the control.
    ///
    /// ```
    /// use mmnarx::control::law::{ControlLaw, PiController};
    /// use mmnarx::control::anti_windup::Bounds;
    /// let mut pi = PiController::new(0.0, 0.0, Bounds::new(0.0, 1.0).unwrap(), 0)
    ///     .unwrap()
    ///     .with_feedforward(Box::new(|_: &[f64], r| 0.25 * r));
    /// assert_eq!(pi.step(&[0.0], &[2.0]).u, 0.5);
    /// ```
    pub fn with_feedforward(mut self, feedforward: Feedforward) -> Self {
        self.feedforward = Some(feedforward);
        self
    }

    /// The running sum `Σ e` (without the samples conditional integration left out).
    ///
    /// ```
    /// use mmnarx::control::law::{ControlLaw, PiController};
    /// use mmnarx::control::anti_windup::Bounds;
    /// let mut pi = PiController::new(1.0, 1.0, Bounds::new(-1.0, 1.0).unwrap(), 0).unwrap();
    /// pi.step(&[0.0], &[0.25]);
    /// assert_eq!(pi.integral(), 0.25);
    /// ```
    pub fn integral(&self) -> f64 {
        self.integral
    }
}

impl ControlLaw for PiController {
    fn step(&mut self, measurements: &[f64], reference: &[f64]) -> Control {
        let (Some(&y), Some(&r)) = (measurements.get(self.output), reference.first()) else {
            return self.last;
        };
        let e = r - y;
        let u_ff = self
            .feedforward
            .as_mut()
            .map_or(0.0, |ff| ff(measurements, r));
        if !e.is_finite() || !u_ff.is_finite() {
            return self.last;
        }
        // the correction's direction in u is sign(Ĝ)·e
        let push = e * self.gain.signum();
        let winds_up = match self.bounds.saturation(self.last.u) {
            Saturation::None => false,
            Saturation::Upper => self.ki * push > 0.0,
            Saturation::Lower => self.ki * push < 0.0,
        };
        let integral = if winds_up {
            self.integral
        } else {
            self.integral + e
        };
        let u_fb = (self.kp * e + self.ki * integral) / self.gain;
        if !u_fb.is_finite() || !integral.is_finite() {
            return self.last;
        }
        self.integral = integral;
        self.last = Control {
            u: self.bounds.clamp(u_ff + u_fb),
            u_ff,
            u_fb,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pi(kp: f64, ki: f64, lo: f64, hi: f64) -> PiController {
        PiController::new(kp, ki, Bounds::new(lo, hi).unwrap(), 0).unwrap()
    }

    #[test]
    fn pi_holds_on_bad_input() {
        let mut law = pi(1.0, 1.0, -1.0, 1.0).with_feedforward(Box::new(|y: &[f64], _| y[1]));
        assert_eq!(law.step(&[0.0, 0.0], &[0.5]).u, 1.0);
        let held = law.step(&[0.0, f64::NAN], &[0.5]);
        assert_eq!(held.u, 1.0);
        assert_eq!(law.step(&[], &[0.5]), held); // no such signal
        assert_eq!(law.step(&[0.0, 0.0], &[f64::INFINITY]), held);
    }

    #[test]
    fn pi_around_a_map_does_not_wind_up_against_a_bound() {
        let b = Bounds::new(0.0, 1.0).unwrap();
        let mut law = PiController::around_map(0.0, 1.0, 1.0, b, 0, Box::new(|_, _| 0.0)).unwrap();
        for _ in 0..100 {
            law.step(&[0.0], &[5.0]);
        }
        // pinned at u_max the sum stopped growing after the first samples
        assert_eq!(law.step(&[0.0], &[5.0]).u, 1.0);
        assert!(law.integral() <= 10.0, "{}", law.integral());
        // with a negative plant gain the correction is the other way: at u_min it winds up
        // when e > 0
        let mut law = PiController::around_map(0.0, 1.0, -1.0, b, 0, Box::new(|_, _| 0.0)).unwrap();
        for _ in 0..100 {
            law.step(&[0.0], &[5.0]);
        }
        assert_eq!(law.step(&[0.0], &[5.0]).u, 0.0);
        assert!(law.integral() <= 10.0, "{}", law.integral());
    }
}
