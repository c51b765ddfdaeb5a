//! Penalty + projected-gradient anti-windup (14)–(18), and a safeguarded Newton iteration on the
//! same objective.
//!
//! The inverted model is affine in the current control `Θ`: its residual is
//! `δ(Θ) = F + G·Θ − target` ([`Residual`]), with `target = y^r(k+1) + Σ A_i (y(k−i) − y^r(k−i))`
//! and `F`, `G` from the mixed model. The admissible control minimises over `[u_min, u_max]`
//!
//! `Q(Θ) = ½ δ(Θ)² + φ(Θ)`, `φ(Θ) = e^{−β(Θ−u_min)} + e^{−β(u_max−Θ)}`   (16), (14)
//!
//! which is strictly convex and one-dimensional. The projection onto the bounds is what guarantees
//! the bound (the barrier of (14) alone does not); the barrier only keeps the iterate off it.
//!
//! **Step size.** The fixed-step iteration (18) converges only for
//! `Γ < 2 / (G² + φ''(Θ))` ([`max_stable_gamma`]); with the paper's `β = Γ = 100` this is violated
//! by far (`2/β² = 2·10⁻⁴`), and the projected iterate bounces between the bounds. [`newton`] needs
//! no such tuning: it converges in a few iterations whatever the scale of `G` and `β`.

use super::pid::Saturation;
use crate::Error;
use crate::math::{clamp, exp};

/// Control bounds `u_min < u_max`, both finite.
///
/// ```
/// use mmnarx_core::anti_windup::Bounds;
/// let b = Bounds::new(-1.0, 2.0).unwrap();
/// assert_eq!(b.clamp(5.0), 2.0);
/// assert!(Bounds::new(1.0, 1.0).is_err());
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    u_min: f64,
    u_max: f64,
}

impl Bounds {
    /// Validated bounds: both finite and `u_min < u_max`.
    ///
    /// ```
    /// use mmnarx_core::anti_windup::Bounds;
    /// assert!(Bounds::new(0.0, f64::INFINITY).is_err());
    /// ```
    pub fn new(u_min: f64, u_max: f64) -> Result<Self, Error> {
        if u_min.is_finite() && u_max.is_finite() && u_min < u_max && (u_max - u_min).is_finite() {
            Ok(Bounds { u_min, u_max })
        } else {
            Err(Error::InvalidBounds { u_min, u_max })
        }
    }

    /// The lower bound `u_min`.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Bounds;
    /// assert_eq!(Bounds::new(-1.0, 1.0).unwrap().min(), -1.0);
    /// ```
    pub fn min(&self) -> f64 {
        self.u_min
    }

    /// The upper bound `u_max`.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Bounds;
    /// assert_eq!(Bounds::new(-1.0, 1.0).unwrap().max(), 1.0);
    /// ```
    pub fn max(&self) -> f64 {
        self.u_max
    }

    /// The midpoint `(u_min + u_max) / 2`, the fallback control when nothing better is known.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Bounds;
    /// assert_eq!(Bounds::new(0.0, 4.0).unwrap().midpoint(), 2.0);
    /// ```
    pub fn midpoint(&self) -> f64 {
        0.5 * self.u_min + 0.5 * self.u_max
    }

    /// The projection `P(u) = min(max(u, u_min), u_max)` onto the bounds; NaN maps to the midpoint,
    /// so the result is always finite and admissible.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Bounds;
    /// let b = Bounds::new(0.0, 1.0).unwrap();
    /// assert_eq!((b.clamp(-3.0), b.clamp(0.25), b.clamp(f64::NAN)), (0.0, 0.25, 0.5));
    /// ```
    pub fn clamp(&self, u: f64) -> f64 {
        if u.is_nan() {
            self.midpoint()
        } else {
            clamp(u, self.u_min, self.u_max)
        }
    }

    /// Where `u` sits: [`Saturation::Upper`] at or above `u_max`, [`Saturation::Lower`] at or below
    /// `u_min`, else [`Saturation::None`] (also for NaN); what the PID's conditional integration
    /// needs.
    ///
    /// ```
    /// use mmnarx_core::{anti_windup::Bounds, pid::Saturation};
    /// let b = Bounds::new(0.0, 1.0).unwrap();
    /// assert_eq!(b.saturation(1.0), Saturation::Upper);
    /// assert_eq!(b.saturation(0.5), Saturation::None);
    /// ```
    pub fn saturation(&self, u: f64) -> Saturation {
        if u >= self.u_max {
            Saturation::Upper
        } else if u <= self.u_min {
            Saturation::Lower
        } else {
            Saturation::None
        }
    }
}

/// Barrier sharpness for a control range: `β = 100 / (u_max − u_min)`.
///
/// The paper's `β = 100` is for a normalised control whose range is of order 1. Scaling by the
/// range keeps the shape of (14) the same for any units: at a distance `x·(u_max − u_min)` from a
/// bound the barrier term is `e^{−100 x}`, i.e. 0.37 at 1 %, 0.05 at 3 %, 0.007 at 5 % of the range,
/// and `e^{−50} ≈ 2·10⁻²²` mid-range, negligible against `½δ²`.
///
/// ```
/// use mmnarx_core::anti_windup::{beta_for_range, Bounds};
/// assert_eq!(beta_for_range(Bounds::new(0.0, 1.0).unwrap()), 100.0);
/// assert_eq!(beta_for_range(Bounds::new(2.0, 22.0).unwrap()), 5.0);
/// ```
pub fn beta_for_range(bounds: Bounds) -> f64 {
    100.0 / (bounds.u_max - bounds.u_min)
}

/// The residual `δ(Θ) = F + G·Θ − target` of the inverted model (16): `F` gathers every term of the
/// one-step model without the current control, `G` its gain on it, `target` the desired next output
/// `y^r(k+1) + Σ A_i (y(k−i) − y^r(k−i))`.
///
/// ```
/// use mmnarx_core::anti_windup::Residual;
/// let r = Residual { f: 1.0, g: 2.0, target: 4.0 };
/// assert_eq!(r.at(1.5), 0.0);
/// assert_eq!(r.inversion(), 1.5);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Residual {
    /// Model output without the current control's terms, `F`.
    pub f: f64,
    /// Model gain on the current control, `G = W_0^u + W_0^0 F_0`.
    pub g: f64,
    /// The output the control must reach.
    pub target: f64,
}

impl Residual {
    /// `δ(Θ) = F + G·Θ − target`.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Residual;
    /// assert_eq!(Residual { f: 1.0, g: -1.0, target: 0.0 }.at(3.0), -2.0);
    /// ```
    pub fn at(&self, theta: f64) -> f64 {
        self.f + self.g * theta - self.target
    }

    /// The unconstrained inversion `(target − F) / G` (infinite or NaN when `G = 0`).
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::Residual;
    /// assert_eq!(Residual { f: 1.0, g: 4.0, target: 3.0 }.inversion(), 0.5);
    /// ```
    pub fn inversion(&self) -> f64 {
        (self.target - self.f) / self.g
    }

    fn is_finite(&self) -> bool {
        self.f.is_finite() && self.g.is_finite() && self.target.is_finite()
    }

    /// `G·δ(Θ)`, with `0·δ = 0` even when `δ` overflows.
    fn g_delta(&self, theta: f64) -> f64 {
        if self.g == 0.0 {
            0.0
        } else {
            self.g * self.at(theta)
        }
    }
}

/// Saturates at ±`f64::MAX` so that finite arguments give finite values (NaN stays NaN).
fn saturate(x: f64) -> f64 {
    clamp(x, -f64::MAX, f64::MAX)
}

/// The two barrier terms `(e^{−β(Θ−u_min)}, e^{−β(u_max−Θ)})`.
fn barrier_terms(theta: f64, bounds: Bounds, beta: f64) -> (f64, f64) {
    (
        exp(-beta * (theta - bounds.u_min)),
        exp(-beta * (bounds.u_max - theta)),
    )
}

/// Penalty (14): `φ(Θ) = e^{−β(Θ−u_min)} + e^{−β(u_max−Θ)}`. Saturates at `f64::MAX` far outside
/// the bounds, so finite arguments give a finite value.
///
/// ```
/// use mmnarx_core::anti_windup::{penalty, Bounds};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// assert!((penalty(0.0, b, 100.0) - 1.0).abs() < 1e-12); // at a bound: ≈ 1
/// assert!(penalty(0.5, b, 100.0) < 1e-20);                // mid-range: negligible
/// ```
pub fn penalty(theta: f64, bounds: Bounds, beta: f64) -> f64 {
    let (a, b) = barrier_terms(theta, bounds, beta);
    saturate(a + b)
}

/// Derivative of the penalty (15), `dφ/dΘ = β [e^{−β(u_max−Θ)} − e^{−β(Θ−u_min)}]` (the paper
/// prints it with a dot, but it is the derivative in Θ, not in time). Saturated like [`penalty`].
///
/// ```
/// use mmnarx_core::anti_windup::{penalty_derivative, Bounds};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// assert_eq!(penalty_derivative(0.5, b, 10.0), 0.0);
/// assert!(penalty_derivative(0.01, b, 10.0) < 0.0); // pushes away from u_min
/// ```
pub fn penalty_derivative(theta: f64, bounds: Bounds, beta: f64) -> f64 {
    derivative_of(barrier_terms(theta, bounds, beta), beta)
}

/// `φ'` from the barrier terms `(a, b)` of [`barrier_terms`]: `β (b − a)`, saturated.
fn derivative_of((a, b): (f64, f64), beta: f64) -> f64 {
    saturate(beta * (b - a))
}

/// Second derivative of the penalty (14), `d²φ/dΘ² = β² [e^{−β(Θ−u_min)} + e^{−β(u_max−Θ)}] > 0`.
///
/// ```
/// use mmnarx_core::anti_windup::{penalty_second_derivative, Bounds};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// assert!((penalty_second_derivative(0.5, b, 2.0) - 8.0 * (-1.0f64).exp()).abs() < 1e-15);
/// ```
pub fn penalty_second_derivative(theta: f64, bounds: Bounds, beta: f64) -> f64 {
    second_derivative_of(barrier_terms(theta, bounds, beta), beta)
}

/// `φ''` from the barrier terms `(a, b)` of [`barrier_terms`]: `β² (a + b)`, saturated.
fn second_derivative_of((a, b): (f64, f64), beta: f64) -> f64 {
    saturate(beta * beta * (a + b))
}

/// Objective (16), `Q(Θ) = ½ δ(Θ)² + φ(Θ)`, saturated at `f64::MAX`.
///
/// ```
/// use mmnarx_core::anti_windup::{objective, Bounds, Residual};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// let r = Residual { f: 0.0, g: 1.0, target: 0.5 };
/// assert!((objective(0.25, r, b, 100.0) - 0.03125).abs() < 1e-9);
/// ```
pub fn objective(theta: f64, residual: Residual, bounds: Bounds, beta: f64) -> f64 {
    let d = residual.at(theta);
    saturate(0.5 * d * d + penalty(theta, bounds, beta))
}

/// Gradient of (16), `dQ/dΘ = G δ(Θ) + φ'(Θ)`: the bracket of the paper's update (18).
///
/// ```
/// use mmnarx_core::anti_windup::{objective_gradient, Bounds, Residual};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// let r = Residual { f: 0.0, g: 2.0, target: 1.0 };
/// assert!((objective_gradient(0.25, r, b, 100.0) + 1.0).abs() < 1e-6); // 2·(0.5 − 1) + φ' ≈ 0
/// ```
pub fn objective_gradient(theta: f64, residual: Residual, bounds: Bounds, beta: f64) -> f64 {
    saturate(residual.g_delta(theta) + penalty_derivative(theta, bounds, beta))
}

/// The step-size bound of (18): `2 / (G² + max_Θ φ''(Θ))`, the largest `Γ` for which the fixed-step
/// iteration converges from anywhere in the bounds (`φ''` is largest at a bound:
/// `β² (1 + e^{−β(u_max−u_min)})`).
///
/// ```
/// use mmnarx_core::anti_windup::{max_stable_gamma, Bounds};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// // The paper's β = 100 allows Γ below ≈ 2·10⁻⁴, far from its Γ = 100.
/// assert!((max_stable_gamma(0.0, b, 100.0) - 2e-4).abs() < 1e-12);
/// ```
pub fn max_stable_gamma(g: f64, bounds: Bounds, beta: f64) -> f64 {
    let curvature = g * g + penalty_second_derivative(bounds.u_min, bounds, beta);
    2.0 / curvature
}

/// Start of an iteration: the previous control projected, or the midpoint when it is not finite.
fn start(theta0: f64, bounds: Bounds) -> f64 {
    bounds.clamp(theta0)
}

/// Whether the free-function settings can be used at all.
fn usable(residual: Residual, beta: f64) -> bool {
    residual.is_finite() && beta.is_finite() && beta > 0.0
}

/// Projected gradient (18), the projection `P` onto the bounds applied to the start and after
/// every step:
/// `Θ_0 = P[θ_0]`, `Θ_{S+1} = P[Θ_S − Γ (G δ(Θ_S) + φ'(Θ_S))]`, `S = 0..K−1`, returns `Θ_K`.
///
/// Converges when `Γ < 2 / (G² + φ''(Θ))` ([`max_stable_gamma`]); a larger `Γ` still returns an
/// admissible value, but one that may bounce between the bounds. Always finite and inside the
/// bounds: with non-finite `F`, `G`, target or an unusable `β`/`Γ` (non-finite or ≤ 0) it returns
/// `P[θ_0]` (the midpoint if `θ_0` is not finite).
///
/// ```
/// use mmnarx_core::anti_windup::{projected_gradient, Bounds, Residual};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// let r = Residual { f: 0.0, g: 1.0, target: 0.3 };
/// // β = 100 allows Γ < 2 / (1 + 100² (1 + e^{−100})) ≈ 2·10⁻⁴: slow, but it gets there.
/// let u = projected_gradient(0.9, r, b, 100.0, 1.5e-4, 150_000);
/// assert!((u - 0.3).abs() < 1e-6);
/// ```
pub fn projected_gradient(
    theta0: f64,
    residual: Residual,
    bounds: Bounds,
    beta: f64,
    gamma: f64,
    k_steps: usize,
) -> f64 {
    let mut theta = start(theta0, bounds);
    if !(usable(residual, beta) && gamma.is_finite() && gamma > 0.0) {
        return theta;
    }
    for _ in 0..k_steps {
        let next = theta - gamma * objective_gradient(theta, residual, bounds, beta);
        if next.is_nan() {
            break;
        }
        theta = bounds.clamp(next);
    }
    theta
}

/// Safeguarded Newton iteration on the objective (16) over the bounds: the minimiser of the convex
/// `Q` is `u_min` if `Q'(u_min) ≥ 0`, `u_max` if `Q'(u_max) ≤ 0`, else the root of
/// `Q'(Θ) = G δ(Θ) + φ'(Θ)` inside. Starting from `P[θ_0]`, each of at most `K` iterations keeps a
/// bracket `[lo, hi]` with `Q'(lo) < 0 < Q'(hi)`, takes the Newton step `Θ − Q'/Q''`
/// (`Q'' = G² + φ'' > 0`) and falls back to bisection when that step leaves the bracket or fails to
/// halve the previous one. So it cannot diverge, needs no step size (unlike (18), which needs
/// `Γ < 2/(G² + φ'')`), and converges whatever the scale of `G` and `β`: quadratically near the
/// solution, and within about `log2(β (u_max − u_min))` bisections when the barrier dominates.
/// 20–30 iterations are plenty.
///
/// Always finite and inside the bounds; with non-finite `F`, `G`, target or `β` not finite and
/// positive it returns `P[θ_0]` (the midpoint if `θ_0` is not finite). With `G = 0` the result is the
/// midpoint, where the barrier is flattest.
///
/// ```
/// use mmnarx_core::anti_windup::{newton, Bounds, Residual};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// let r = Residual { f: 0.0, g: 1000.0, target: 300.0 };
/// assert!((newton(0.9, r, b, 100.0, 10) - 0.3).abs() < 1e-12);
/// // An unreachable target stops near the bound, inside it.
/// let far = Residual { f: 0.0, g: 1.0, target: 5.0 };
/// let u = newton(0.5, far, b, 100.0, 30);
/// assert!(u > 0.95 && u < 1.0);
/// ```
pub fn newton(theta0: f64, residual: Residual, bounds: Bounds, beta: f64, k_steps: usize) -> f64 {
    let theta = start(theta0, bounds);
    if !usable(residual, beta) {
        return theta;
    }
    let gradient = |t: f64| objective_gradient(t, residual, bounds, beta);
    let (mut lo, mut hi) = (bounds.u_min, bounds.u_max);
    let (g_lo, g_hi) = (gradient(lo), gradient(hi));
    if g_lo.is_nan() || g_hi.is_nan() {
        return theta;
    }
    if g_lo >= 0.0 {
        return lo;
    }
    if g_hi <= 0.0 {
        return hi;
    }
    // rtsafe-style safeguard: bisect when the Newton step leaves the bracket or does not at least
    // halve the previous step (the barrier alone makes Newton crawl by ≈ 1/β per step).
    let mut theta = theta;
    let mut last_step = hi - lo;
    let tolerance = 4.0 * f64::EPSILON * (bounds.u_min.abs().max(bounds.u_max.abs()) + (hi - lo));
    for _ in 0..k_steps {
        // the barrier's two exponentials once for both Q' and Q''
        let terms = barrier_terms(theta, bounds, beta);
        let slope = saturate(residual.g_delta(theta) + derivative_of(terms, beta));
        if slope.is_nan() || slope == 0.0 {
            break;
        }
        if slope < 0.0 {
            lo = theta;
        } else {
            hi = theta;
        }
        let curvature = residual.g * residual.g + second_derivative_of(terms, beta);
        let newton_step = slope / curvature;
        let candidate = theta - newton_step;
        if newton_step.abs() <= tolerance {
            // Converged to rounding: the Newton correction is below the resolution of Θ.
            theta = bounds.clamp(candidate);
            break;
        }
        let next = if candidate > lo && candidate < hi && 2.0 * newton_step.abs() <= last_step.abs()
        {
            candidate
        } else {
            0.5 * lo + 0.5 * hi
        };
        if next == theta {
            break;
        }
        last_step = next - theta;
        theta = next;
    }
    theta
}

/// How [`AntiWindup`] minimises (16).
///
/// ```
/// use mmnarx_core::anti_windup::{AntiWindup, Bounds, Solver};
/// let b = Bounds::new(0.0, 1.0).unwrap();
/// // Γ below 2 / (1 + 100²) for β = 100: many small steps to where Newton gets in a few
/// let paper = AntiWindup::new(b, 100.0, Solver::ProjectedGradient { gamma: 1.5e-4 }, 150_000).unwrap();
/// let newton = AntiWindup::new(b, 100.0, Solver::Newton, 20).unwrap();
/// // minimise (16) for the residual 0 + 1·u − 0.3 from the previous control 0.9
/// assert!((paper.solve(0.9, 0.0, 1.0, 0.3) - 0.3).abs() < 1e-6);
/// assert!((newton.solve(0.9, 0.0, 1.0, 0.3) - 0.3).abs() < 1e-6);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solver {
    /// The paper's fixed-step projected gradient (18) with step `Γ = gamma`.
    ProjectedGradient {
        /// Step size `Γ`; converges for `Γ < 2/(G² + φ'')` ([`max_stable_gamma`]).
        gamma: f64,
    },
    /// The safeguarded Newton iteration [`newton`].
    Newton,
}

/// The anti-windup stage (14)–(18): from the previous control and the residual of the inverted
/// model, the admissible control `u ∈ [u_min, u_max]` minimising (16) by `steps` iterations of the
/// chosen [`Solver`], started at the previous control.
///
/// ```
/// use mmnarx_core::anti_windup::{beta_for_range, AntiWindup, Bounds, Solver};
/// let bounds = Bounds::new(0.0, 10.0).unwrap();
/// let aw = AntiWindup::new(bounds, beta_for_range(bounds), Solver::Newton, 20).unwrap();
/// // Inverting 1 + 2u = 9 gives u = 4, inside the bounds.
/// assert!((aw.solve(0.0, 1.0, 2.0, 9.0) - 4.0).abs() < 1e-9);
/// // 1 + 2u = 100 is out of reach: the control stays inside the bounds.
/// let u = aw.solve(4.0, 1.0, 2.0, 100.0);
/// assert!(u <= 10.0 && u > 9.5);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AntiWindup {
    bounds: Bounds,
    beta: f64,
    solver: Solver,
    steps: usize,
}

impl AntiWindup {
    /// Validated settings: `β` finite and positive, `steps ≥ 1`, and for the projected gradient
    /// `Γ` finite and positive.
    ///
    /// ```
    /// use mmnarx_core::anti_windup::{AntiWindup, Bounds, Solver};
    /// let b = Bounds::new(0.0, 1.0).unwrap();
    /// assert!(AntiWindup::new(b, 100.0, Solver::ProjectedGradient { gamma: 1e-4 }, 50).is_ok());
    /// assert!(AntiWindup::new(b, -1.0, Solver::Newton, 10).is_err());
    /// ```
    pub fn new(bounds: Bounds, beta: f64, solver: Solver, steps: usize) -> Result<Self, Error> {
        if !(beta.is_finite() && beta > 0.0) {
            return Err(Error::InvalidParameter {
                name: "beta",
                value: beta,
                requirement: "must be finite and > 0",
            });
        }
        if let Solver::ProjectedGradient { gamma } = solver
            && !(gamma.is_finite() && gamma > 0.0)
        {
            return Err(Error::InvalidParameter {
                name: "gamma",
                value: gamma,
                requirement: "must be finite and > 0",
            });
        }
        if steps == 0 {
            return Err(Error::InvalidParameter {
                name: "steps",
                value: 0.0,
                requirement: "at least one iteration (K ≥ 1)",
            });
        }
        Ok(AntiWindup {
            bounds,
            beta,
            solver,
            steps,
        })
    }

    /// The control bounds.
    ///
    /// ```
    /// # use mmnarx_core::anti_windup::{AntiWindup, Bounds, Solver};
    /// let b = Bounds::new(0.0, 1.0).unwrap();
    /// assert_eq!(AntiWindup::new(b, 100.0, Solver::Newton, 10).unwrap().bounds(), b);
    /// ```
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The admissible control (17) for `δ(Θ) = f + g·Θ − target`, started at `previous_u` (18).
    /// Always finite and inside the bounds; non-finite `f`, `g` or `target` give the previous
    /// control projected onto the bounds (the midpoint if it is not finite either).
    ///
    /// ```
    /// use mmnarx_core::anti_windup::{AntiWindup, Bounds, Solver};
    /// let aw = AntiWindup::new(Bounds::new(0.0, 1.0).unwrap(), 100.0, Solver::Newton, 20).unwrap();
    /// assert_eq!(aw.solve(0.7, f64::NAN, 1.0, 0.0), 0.7);
    /// assert_eq!(aw.solve(f64::NAN, f64::NAN, 1.0, 0.0), 0.5);
    /// ```
    pub fn solve(&self, previous_u: f64, f: f64, g: f64, target: f64) -> f64 {
        let residual = Residual { f, g, target };
        match self.solver {
            Solver::ProjectedGradient { gamma } => projected_gradient(
                previous_u,
                residual,
                self.bounds,
                self.beta,
                gamma,
                self.steps,
            ),
            Solver::Newton => newton(previous_u, residual, self.bounds, self.beta, self.steps),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    fn unit() -> Bounds {
        Bounds::new(0.0, 1.0).unwrap()
    }

    fn central(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    #[test]
    fn penalty_matches_its_formula_by_hand() {
        let b = Bounds::new(-1.0, 2.0).unwrap();
        // Θ = 0.5, β = 2: e^{−3} + e^{−3}.
        assert_abs_diff_eq!(penalty(0.5, b, 2.0), 2.0 * (-3.0f64).exp(), epsilon = 1e-15);
        // Θ = 0, β = 1: e^{−1} + e^{−2}; φ' = e^{−2} − e^{−1}.
        assert_abs_diff_eq!(
            penalty(0.0, b, 1.0),
            (-1.0f64).exp() + (-2.0f64).exp(),
            epsilon = 1e-15
        );
        assert_abs_diff_eq!(
            penalty_derivative(0.0, b, 1.0),
            (-2.0f64).exp() - (-1.0f64).exp(),
            epsilon = 1e-15
        );
        // Far outside: saturated, finite.
        assert_eq!(penalty(-1e6, b, 100.0), f64::MAX);
        assert_eq!(penalty_derivative(-1e6, b, 100.0), -f64::MAX);
    }

    #[test]
    fn derivatives_match_central_differences() {
        let b = Bounds::new(-0.5, 1.5).unwrap();
        let r = Residual {
            f: 0.3,
            g: -1.7,
            target: 0.9,
        };
        for beta in [1.0, 10.0, 100.0] {
            for i in 1..20 {
                let t = -0.5 + 2.0 * i as f64 / 20.0;
                let h = 1e-6 / beta;
                let scale = 1.0 + penalty_second_derivative(t, b, beta);
                let fd1 = central(|x| penalty(x, b, beta), t, h);
                assert_abs_diff_eq!(penalty_derivative(t, b, beta), fd1, epsilon = 1e-6 * scale);
                let fd2 = central(|x| penalty_derivative(x, b, beta), t, h);
                assert_abs_diff_eq!(
                    penalty_second_derivative(t, b, beta),
                    fd2,
                    epsilon = 1e-5 * scale
                );
                let fdq = central(|x| objective(x, r, b, beta), t, h);
                assert_abs_diff_eq!(
                    objective_gradient(t, r, b, beta),
                    fdq,
                    epsilon = 1e-6 * scale
                );
            }
        }
    }

    #[test]
    fn one_gradient_step_is_the_papers_update() {
        let b = unit();
        let r = Residual {
            f: 0.2,
            g: 3.0,
            target: 1.0,
        };
        let (t0, gamma, beta) = (0.4, 0.01, 5.0);
        let delta = 0.2 + 3.0 * 0.4 - 1.0;
        let phi_dot = beta * ((-beta * 0.6f64).exp() - (-beta * 0.4f64).exp());
        let want = t0 - gamma * (3.0 * delta + phi_dot);
        assert_abs_diff_eq!(
            projected_gradient(t0, r, b, beta, gamma, 1),
            want,
            epsilon = 1e-15
        );
    }

    #[test]
    fn interior_optimum_with_large_beta_is_the_plain_inversion() {
        let b = Bounds::new(-2.0, 3.0).unwrap();
        let beta = 10.0 * beta_for_range(b);
        for (f, g, target) in [(0.5, 2.0, 1.7), (-1.0, -0.3, -1.2), (10.0, 50.0, 60.0)] {
            let r = Residual { f, g, target };
            let want = r.inversion();
            assert_abs_diff_eq!(newton(0.0, r, b, beta, 50), want, epsilon = 1e-10);
            // The fixed step needs a milder barrier to converge in reasonable time.
            let beta_pg = beta_for_range(b);
            let gamma = 0.9 * max_stable_gamma(g, b, beta_pg);
            let pg = projected_gradient(0.0, r, b, beta_pg, gamma, 100_000);
            assert_abs_diff_eq!(pg, want, epsilon = 1e-6);
        }
    }

    #[test]
    fn newton_and_many_small_gradient_steps_agree() {
        let b = unit();
        let beta = 20.0;
        for (f, g, target) in [
            (0.0, 1.0, 0.5),
            (0.0, 1.0, 3.0),
            (0.2, -0.8, 1.0),
            (0.0, 0.05, -4.0),
            (1.0, 0.0, 0.0),
        ] {
            let r = Residual { f, g, target };
            let gamma = 0.5 * max_stable_gamma(g, b, beta);
            let pg = projected_gradient(0.5, r, b, beta, gamma, 200_000);
            let nt = newton(0.5, r, b, beta, 60);
            assert_abs_diff_eq!(pg, nt, epsilon = 1e-7);
            assert!(objective_gradient(nt, r, b, beta).abs() < 1e-9);
        }
    }

    #[test]
    fn newton_converges_in_few_iterations_whatever_the_scale() {
        let b = Bounds::new(0.0, 1e4).unwrap();
        let r = Residual {
            f: 0.0,
            g: 1e-3,
            target: 3.0,
        }; // u = 3000
        assert_abs_diff_eq!(
            newton(9000.0, r, b, beta_for_range(b), 8),
            3000.0,
            epsilon = 1e-6
        );
    }

    #[test]
    fn papers_step_with_papers_beta_stays_admissible_but_does_not_converge() {
        let b = unit();
        let r = Residual {
            f: 0.0,
            g: 1.0,
            target: 0.3,
        };
        let a = projected_gradient(0.5, r, b, 100.0, 100.0, 51);
        let c = projected_gradient(0.5, r, b, 100.0, 100.0, 50);
        assert!((0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&c));
        assert!(
            (a - c).abs() > 0.5,
            "iterate bounces between the bounds: {a} {c}"
        );
    }

    #[test]
    fn degenerate_inputs_fall_back_inside_the_bounds() {
        let b = Bounds::new(1.0, 3.0).unwrap();
        let zero_gain = Residual {
            f: 5.0,
            g: 0.0,
            target: 0.0,
        };
        assert_abs_diff_eq!(newton(1.2, zero_gain, b, 50.0, 30), 2.0, epsilon = 1e-12);
        let huge = Residual {
            f: 1e308,
            g: 0.0,
            target: -1e308,
        };
        assert_abs_diff_eq!(newton(1.2, huge, b, 50.0, 30), 2.0, epsilon = 1e-12);
        let nan = Residual {
            f: f64::NAN,
            g: 1.0,
            target: 0.0,
        };
        assert_eq!(newton(7.0, nan, b, 50.0, 30), 3.0);
        assert_eq!(
            projected_gradient(f64::NEG_INFINITY, nan, b, 50.0, 0.1, 30),
            1.0
        );
        assert_eq!(
            projected_gradient(f64::NAN, zero_gain, b, 50.0, f64::NAN, 30),
            2.0
        );
        assert!(AntiWindup::new(b, 1.0, Solver::ProjectedGradient { gamma: 0.0 }, 1).is_err());
        assert!(AntiWindup::new(b, 1.0, Solver::Newton, 0).is_err());
    }

    fn value() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -1e3f64..1e3,
            1 => -1e300f64..1e300,
            1 => Just(f64::NAN),
            1 => Just(0.0),
        ]
    }

    proptest! {
        #[test]
        fn result_is_always_admissible(
            f in value(), g in value(), target in value(), previous in value(),
            lo in -100.0f64..100.0, width in 1e-3f64..1e3, scale in 0.1f64..10.0,
            gamma in 1e-6f64..1e3, steps in 1usize..40,
        ) {
            let bounds = Bounds::new(lo, lo + width).unwrap();
            let beta = scale * beta_for_range(bounds);
            for solver in [Solver::Newton, Solver::ProjectedGradient { gamma }] {
                let u = AntiWindup::new(bounds, beta, solver, steps).unwrap().solve(previous, f, g, target);
                prop_assert!(u.is_finite() && u >= bounds.min() && u <= bounds.max(), "{solver:?} gave {u}");
            }
        }

        #[test]
        fn newton_finds_the_stationary_point(
            f in -10.0f64..10.0, g in -10.0f64..10.0, target in -10.0f64..10.0, previous in -1.0f64..2.0,
        ) {
            let b = unit();
            let u = newton(previous, Residual { f, g, target }, b, 100.0, 100);
            let slope = objective_gradient(u, Residual { f, g, target }, b, 100.0);
            let curvature = g * g + penalty_second_derivative(u, b, 100.0);
            // Stationary to rounding: the Newton correction is below 1e-12 of the range.
            prop_assert!((slope / curvature).abs() < 1e-12 || u == 0.0 || u == 1.0);
        }
    }
}
