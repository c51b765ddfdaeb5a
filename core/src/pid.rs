//! Nonlinear PID feedback (13), with the derivative term corrected to a first difference.

use crate::Error;

/// Where the control applied at the previous sample sat relative to its bounds; it tells the
/// integrator whether integrating would wind up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Saturation {
    /// Strictly inside the bounds.
    #[default]
    None,
    /// At (or above) the upper bound `u_max`.
    Upper,
    /// At (or below) the lower bound `u_min`.
    Lower,
}

/// Gains `k_1..k_5` of the nonlinear PID (13).
///
/// [`Default`] gives the paper's Table 2 values `k_1 = 5, k_2 = 0.01, k_3 = 0.005,
/// k_4 = k_5 = 0.1`, which are in the paper's **normalised units** (error and control of order 1);
/// rescale them for a plant in physical units.
///
/// ```
/// use mmnarx_core::pid::PidGains;
/// let g = PidGains::default();
/// assert_eq!((g.k1, g.k2, g.k3, g.k4, g.k5), (5.0, 0.01, 0.005, 0.1, 0.1));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidGains {
    /// Proportional gain `k_1`.
    pub k1: f64,
    /// Integral gain `k_2` (on the running sum `Σ e`).
    pub k2: f64,
    /// Derivative gain `k_3` (on the difference `e(k) − e(k−1)`).
    pub k3: f64,
    /// Relay gain `k_4` (on `sign(e)`).
    pub k4: f64,
    /// Cubic gain `k_5` (on `e³`).
    pub k5: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        PidGains {
            k1: 5.0,
            k2: 0.01,
            k3: 0.005,
            k4: 0.1,
            k5: 0.1,
        }
    }
}

/// Nonlinear PID (13), with the derivative term corrected to a first difference:
/// `u_fb(k) = k_1 e(k) + k_2 Σ_{i=0..k} e(i) + k_3 (e(k) − e(k−1)) + k_4 sign(e(k)) + k_5 e(k)³`.
///
/// * The derivative is the difference of the last two errors (the paper's printed sum telescopes
///   to `e(k) − e(0)`). At the first step `e(−1) = e(0)`: no derivative kick.
/// * `sign(0) = 0`.
/// * **Conditional integration** (anti-windup): `e(k)` is left out of the sum when the previous
///   control was at a bound and adding it would push the control further past that bound
///   (`k_2 e > 0` at [`Saturation::Upper`], `k_2 e < 0` at [`Saturation::Lower`]). Integration
///   resumes as soon as the error reverses or the control leaves the bound.
/// * A non-finite error (a dropped measurement), or one so large that the output would overflow,
///   leaves the state untouched and returns the previous output (0 before the first finite step).
///
/// ```
/// use mmnarx_core::pid::{NonlinearPid, PidGains, Saturation};
/// let gains = PidGains { k1: 2.0, k2: 0.5, k3: 1.0, k4: 0.0, k5: 0.0 };
/// let mut pid = NonlinearPid::new(gains).unwrap();
/// // k = 0: 2·1 + 0.5·1 + 1·(1 − 1) = 2.5
/// assert_eq!(pid.step(1.0, Saturation::None), 2.5);
/// // k = 1: 2·3 + 0.5·(1 + 3) + 1·(3 − 1) = 10
/// assert_eq!(pid.step(3.0, Saturation::None), 10.0);
/// ```
#[derive(Clone, Debug)]
pub struct NonlinearPid {
    gains: PidGains,
    integral: f64,
    last_error: Option<f64>,
    last_output: f64,
}

impl NonlinearPid {
    /// A PID with zero state; every gain must be finite.
    ///
    /// ```
    /// use mmnarx_core::pid::{NonlinearPid, PidGains};
    /// assert!(NonlinearPid::new(PidGains::default()).is_ok());
    /// assert!(NonlinearPid::new(PidGains { k1: f64::NAN, ..PidGains::default() }).is_err());
    /// ```
    pub fn new(gains: PidGains) -> Result<Self, Error> {
        let named = [
            ("k1", gains.k1),
            ("k2", gains.k2),
            ("k3", gains.k3),
            ("k4", gains.k4),
            ("k5", gains.k5),
        ];
        for (name, value) in named {
            if !value.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    value,
                    requirement: "a PID gain must be finite",
                });
            }
        }
        Ok(NonlinearPid {
            gains,
            integral: 0.0,
            last_error: None,
            last_output: 0.0,
        })
    }

    /// The gains in use.
    ///
    /// ```
    /// use mmnarx_core::pid::{NonlinearPid, PidGains};
    /// let pid = NonlinearPid::new(PidGains::default()).unwrap();
    /// assert_eq!(pid.gains().k1, 5.0);
    /// ```
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// The running sum `Σ e(i)` of (13) (without the errors left out by conditional integration).
    ///
    /// ```
    /// use mmnarx_core::pid::{NonlinearPid, PidGains, Saturation};
    /// let mut pid = NonlinearPid::new(PidGains::default()).unwrap();
    /// pid.step(0.5, Saturation::None);
    /// pid.step(0.25, Saturation::Upper); // frozen: would push further up
    /// assert_eq!(pid.integral(), 0.5);
    /// ```
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// One sample of (13) for the error `e(k) = y^r(k) − y(k)`; `saturated` says where the control
    /// applied at `k − 1` sat (see the type's doc for conditional integration and non-finite input).
    ///
    /// ```
    /// use mmnarx_core::pid::{NonlinearPid, PidGains, Saturation};
    /// let mut pid = NonlinearPid::new(PidGains::default()).unwrap();
    /// let u = pid.step(0.1, Saturation::None);
    /// // 5·0.1 + 0.01·0.1 + 0 + 0.1·1 + 0.1·0.001
    /// assert!((u - 0.6011).abs() < 1e-12);
    /// assert_eq!(pid.step(f64::NAN, Saturation::None), u); // held
    /// ```
    pub fn step(&mut self, e: f64, saturated: Saturation) -> f64 {
        if !e.is_finite() {
            return self.last_output;
        }
        let g = &self.gains;
        let winds_up = match saturated {
            Saturation::None => false,
            Saturation::Upper => g.k2 * e > 0.0,
            Saturation::Lower => g.k2 * e < 0.0,
        };
        let integral = if winds_up {
            self.integral
        } else {
            self.integral + e
        };
        let previous = self.last_error.unwrap_or(e);
        let sign = if e > 0.0 {
            1.0
        } else if e < 0.0 {
            -1.0
        } else {
            0.0
        };
        let u = g.k1 * e + g.k2 * integral + g.k3 * (e - previous) + g.k4 * sign + g.k5 * e * e * e;
        if !u.is_finite() || !integral.is_finite() {
            return self.last_output;
        }
        self.integral = integral;
        self.last_error = Some(e);
        self.last_output = u;
        u
    }

    /// Clears the integral, the stored error and the held output.
    ///
    /// ```
    /// use mmnarx_core::pid::{NonlinearPid, PidGains, Saturation};
    /// let mut pid = NonlinearPid::new(PidGains::default()).unwrap();
    /// pid.step(1.0, Saturation::None);
    /// pid.reset();
    /// assert_eq!(pid.integral(), 0.0);
    /// ```
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_error = None;
        self.last_output = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    #[test]
    fn hand_values_over_a_few_steps() {
        let gains = PidGains {
            k1: 1.5,
            k2: 0.2,
            k3: 0.7,
            k4: 0.3,
            k5: 0.05,
        };
        let mut pid = NonlinearPid::new(gains).unwrap();
        let errors = [2.0, -1.0, 0.0, 0.5];
        // By hand: sums 2, 1, 1, 1.5; differences 0, −3, 1, 0.5; signs 1, −1, 0, 1.
        let want = [
            1.5 * 2.0 + 0.2 * 2.0 + 0.0 + 0.3 + 0.05 * 8.0,
            -1.5 + 0.2 * 1.0 - 0.7 * 3.0 - 0.3 - 0.05,
            0.2 * 1.0 + 0.7 * 1.0,
            1.5 * 0.5 + 0.2 * 1.5 + 0.7 * 0.5 + 0.3 + 0.05 * 0.125,
        ];
        for (e, w) in errors.iter().zip(want) {
            assert_abs_diff_eq!(pid.step(*e, Saturation::None), w, epsilon = 1e-14);
        }
    }

    #[test]
    fn integrator_freezes_at_a_bound_and_resumes_when_the_error_reverses() {
        let gains = PidGains {
            k1: 0.0,
            k2: 1.0,
            k3: 0.0,
            k4: 0.0,
            k5: 0.0,
        };
        let mut pid = NonlinearPid::new(gains).unwrap();
        assert_eq!(pid.step(1.0, Saturation::None), 1.0);
        for _ in 0..100 {
            assert_eq!(pid.step(1.0, Saturation::Upper), 1.0);
        }
        // Reversal at the upper bound integrates at once.
        assert_eq!(pid.step(-0.25, Saturation::Upper), 0.75);
        // Same at the lower bound, mirrored.
        assert_eq!(pid.step(-1.0, Saturation::Lower), 0.75);
        assert_eq!(pid.step(0.5, Saturation::Lower), 1.25);
        // A negative integral gain flips which direction winds up.
        let mut neg = NonlinearPid::new(PidGains { k2: -1.0, ..gains }).unwrap();
        assert_eq!(neg.step(1.0, Saturation::Lower), -0.0);
        assert_eq!(neg.step(1.0, Saturation::Upper), -1.0);
    }

    #[test]
    fn non_finite_or_overflowing_error_holds_the_state() {
        let mut pid = NonlinearPid::new(PidGains::default()).unwrap();
        let u = pid.step(0.2, Saturation::None);
        assert_eq!(pid.step(f64::NAN, Saturation::None), u);
        assert_eq!(pid.step(f64::INFINITY, Saturation::None), u);
        assert_eq!(pid.step(1e200, Saturation::None), u); // e³ overflows
        assert_eq!(pid.integral(), 0.2);
        // The derivative still refers to the last finite error.
        let next = pid.step(0.2, Saturation::None);
        assert_abs_diff_eq!(next - u, 0.01 * 0.2, epsilon = 1e-15);
        pid.reset();
        assert_eq!(pid.step(f64::NAN, Saturation::None), 0.0);
    }

    proptest! {
        #[test]
        fn output_is_odd_in_the_error_from_rest(e in -10.0f64..10.0, reps in 1usize..5) {
            let mut a = NonlinearPid::new(PidGains::default()).unwrap();
            let mut b = NonlinearPid::new(PidGains::default()).unwrap();
            for _ in 0..reps {
                let (ua, ub) = (a.step(e, Saturation::None), b.step(-e, Saturation::None));
                prop_assert!((ua + ub).abs() < 1e-9 && ua.is_finite());
            }
        }
    }
}
