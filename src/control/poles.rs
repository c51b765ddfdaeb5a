//! Error dynamics of the feedforward inversion (12) from desired discrete-time error poles.
//!
//! The inversion targets `y^r(k+1) + Σ_{i=0..z} A_i (y(k−i) − y^r(k−i))`, which imposes on the
//! tracking error `ε = y − y^r` the recursion `ε(k+1) = Σ_{i=0..z} A_i ε(k−i)`. Its characteristic
//! polynomial is `z^{z+1} − A_0 z^z − … − A_z`; the paper calls the `A_i` "Hurwitz", but for a
//! sampled loop its roots must lie **inside the unit circle**. Rather than choosing the `A_i`
//! directly, give the roots you want: each pole `p` contributes a mode `p^k` to the error,
//! so `|p|` is the per-sample decay factor (0 = dead-beat, 0.5 = halves each sample, close to 1 =
//! slow) and a negative or complex pole makes the error oscillate while it decays.

use super::ControlError;

/// One desired discrete-time error pole, or a complex-conjugate pair of them.
///
/// ```
/// use mmnarx::control::poles::Pole;
/// // Poles 0.6 ± 0.3 i: a decaying oscillation with modulus sqrt(0.45) ≈ 0.67.
/// let pair = Pole::Pair { re: 0.6, im: 0.3 };
/// assert!((pair.modulus() - 0.45f64.sqrt()).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pole {
    /// A real pole `p`, contributing the factor `(z − p)`.
    Real(f64),
    /// The complex-conjugate pair `re ± i·im`, contributing `z² − 2 re z + (re² + im²)`.
    Pair {
        /// Real part.
        re: f64,
        /// Imaginary part (its sign does not matter: both conjugates are included).
        im: f64,
    },
}

impl Pole {
    /// Modulus `|p|` of the pole (of either member of a pair); NaN when it is not finite.
    ///
    /// ```
    /// use mmnarx::control::poles::Pole;
    /// assert_eq!(Pole::Real(-0.5).modulus(), 0.5);
    /// ```
    pub fn modulus(&self) -> f64 {
        let m = match *self {
            Pole::Real(p) => p.abs(),
            Pole::Pair { re, im } => re.hypot(im),
        };
        if m.is_finite() { m } else { f64::NAN }
    }
}

/// Coefficients `A_0..A_z` of `ε(k+1) = Σ_{i=0..z} A_i ε(k−i)` from real error poles, such that
/// `z^{z+1} − A_0 z^z − … − A_z = Π_i (z − p_i)`; `z + 1` is the number of poles.
///
/// Every pole must be finite with `|p| < 1`. For complex-conjugate pairs use
/// [`error_dynamics_with_pairs`].
///
/// ```
/// use mmnarx::control::poles::error_dynamics;
/// // (z − 0.5)(z − 0.2) = z² − 0.7 z + 0.1, so A_0 = 0.7 and A_1 = −0.1.
/// let a = error_dynamics(&[0.5, 0.2]).unwrap();
/// assert!((a[0] - 0.7).abs() < 1e-15 && (a[1] + 0.1).abs() < 1e-15);
/// assert!(error_dynamics(&[1.0]).is_err());
/// ```
pub fn error_dynamics(poles: &[f64]) -> Result<Vec<f64>, ControlError> {
    let poles: Vec<Pole> = poles.iter().map(|&p| Pole::Real(p)).collect();
    error_dynamics_with_pairs(&poles)
}

/// Coefficients `A_0..A_z` of `ε(k+1) = Σ_{i=0..z} A_i ε(k−i)` from real poles and
/// complex-conjugate pairs: `z^{z+1} − A_0 z^z − … − A_z = Π (z − p_i) · Π (z² − 2 re_j z + |p_j|²)`.
/// A pair counts as two poles, so `z + 1 = #Real + 2·#Pair`.
///
/// ```
/// use mmnarx::control::poles::{error_dynamics_with_pairs, Pole};
/// // (z − 0.5 − 0.5i)(z − 0.5 + 0.5i) = z² − z + 0.5, so A = [1, −0.5].
/// let a = error_dynamics_with_pairs(&[Pole::Pair { re: 0.5, im: 0.5 }]).unwrap();
/// assert!((a[0] - 1.0).abs() < 1e-15 && (a[1] + 0.5).abs() < 1e-15);
/// ```
pub fn error_dynamics_with_pairs(poles: &[Pole]) -> Result<Vec<f64>, ControlError> {
    if poles.is_empty() {
        return Err(ControlError::NoPoles);
    }
    for (index, pole) in poles.iter().enumerate() {
        let modulus = pole.modulus();
        if modulus.is_nan() || modulus >= 1.0 {
            return Err(ControlError::UnstablePole { index, modulus });
        }
    }
    let degree: usize = poles
        .iter()
        .map(|p| match p {
            Pole::Real(_) => 1,
            Pole::Pair { .. } => 2,
        })
        .sum();
    // Monic characteristic polynomial, highest power first: c[0] = 1.
    let mut c = vec![0.0; degree + 1];
    c[0] = 1.0;
    let mut len = 1;
    for pole in poles {
        match *pole {
            Pole::Real(p) => {
                for j in (1..=len).rev() {
                    c[j] -= p * c[j - 1];
                }
                len += 1;
            }
            Pole::Pair { re, im } => {
                let (b, m2) = (-2.0 * re, re * re + im * im);
                for j in (1..=len + 1).rev() {
                    c[j] += b * c[j - 1];
                    if j >= 2 {
                        c[j] += m2 * c[j - 2];
                    }
                }
                len += 2;
            }
        }
    }
    Ok(c[1..].iter().map(|ci| -ci).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    /// Runs `ε(k+1) = Σ A_i ε(k−i)` from the first `A.len()` values of `init` up to `n` samples.
    fn simulate(a: &[f64], init: &[f64], n: usize) -> Vec<f64> {
        let mut eps = init[..a.len()].to_vec();
        while eps.len() < n {
            let k = eps.len() - 1;
            eps.push(a.iter().enumerate().map(|(i, ai)| ai * eps[k - i]).sum());
        }
        eps
    }

    #[test]
    fn one_two_three_real_poles_expand_by_hand() {
        assert_eq!(error_dynamics(&[0.3]).unwrap(), vec![0.3]);
        let (p, q, r) = (0.5, -0.2, 0.8);
        let a2 = error_dynamics(&[p, q]).unwrap();
        assert_abs_diff_eq!(a2[0], p + q, epsilon = 1e-15);
        assert_abs_diff_eq!(a2[1], -p * q, epsilon = 1e-15);
        let a3 = error_dynamics(&[p, q, r]).unwrap();
        assert_abs_diff_eq!(a3[0], p + q + r, epsilon = 1e-15);
        assert_abs_diff_eq!(a3[1], -(p * q + p * r + q * r), epsilon = 1e-15);
        assert_abs_diff_eq!(a3[2], p * q * r, epsilon = 1e-15);
    }

    #[test]
    fn pair_and_real_expand_by_hand() {
        // (z² − 2·0.4 z + 0.4² + 0.3²)(z − 0.5) = z³ − 1.3 z² + 0.65 z − 0.125.
        let a =
            error_dynamics_with_pairs(&[Pole::Pair { re: 0.4, im: 0.3 }, Pole::Real(0.5)]).unwrap();
        for (got, want) in a.iter().zip([1.3, -0.65, 0.125]) {
            assert_abs_diff_eq!(*got, want, epsilon = 1e-15);
        }
    }

    #[test]
    fn recursion_decays_as_sum_of_pole_powers() {
        let poles: [f64; 3] = [0.9, -0.5, 0.3];
        let coef: [f64; 3] = [1.0, -2.0, 0.5];
        let closed = |k: usize| -> f64 {
            poles
                .iter()
                .zip(coef)
                .map(|(p, c)| c * p.powi(k as i32))
                .sum()
        };
        let init: Vec<f64> = (0..3).map(closed).collect();
        let eps = simulate(&error_dynamics(&poles).unwrap(), &init, 40);
        for (k, e) in eps.iter().enumerate() {
            assert_abs_diff_eq!(*e, closed(k), epsilon = 1e-12);
        }
        assert!(eps[39].abs() < 0.02);
    }

    #[test]
    fn recursion_with_a_pair_is_a_damped_oscillation() {
        let (rho, w) = (0.8f64, 0.7f64);
        let pole = Pole::Pair {
            re: rho * w.cos(),
            im: rho * w.sin(),
        };
        let closed =
            |k: usize| rho.powi(k as i32) * (2.0 * (k as f64 * w).cos() - (k as f64 * w).sin());
        let init: Vec<f64> = (0..2).map(closed).collect();
        let eps = simulate(&error_dynamics_with_pairs(&[pole]).unwrap(), &init, 30);
        for (k, e) in eps.iter().enumerate() {
            assert_abs_diff_eq!(*e, closed(k), epsilon = 1e-12);
        }
    }

    #[test]
    fn rejects_unstable_non_finite_and_empty() {
        assert_eq!(
            error_dynamics(&[0.5, -1.0]),
            Err(ControlError::UnstablePole {
                index: 1,
                modulus: 1.0
            })
        );
        assert!(matches!(
            error_dynamics(&[f64::NAN]),
            Err(ControlError::UnstablePole { index: 0, .. })
        ));
        assert!(error_dynamics_with_pairs(&[Pole::Pair { re: 0.8, im: 0.6 }]).is_err());
        assert!(
            error_dynamics_with_pairs(&[Pole::Pair {
                re: f64::INFINITY,
                im: 0.0
            }])
            .is_err()
        );
        assert_eq!(error_dynamics(&[]), Err(ControlError::NoPoles));
    }

    proptest! {
        #[test]
        fn every_pole_is_a_root(poles in proptest::collection::vec(-0.99f64..0.99, 1..6)) {
            let a = error_dynamics(&poles).unwrap();
            let n = a.len();
            for &p in &poles {
                let value = p.powi(n as i32)
                    - a.iter().enumerate().map(|(i, ai)| ai * p.powi((n - 1 - i) as i32)).sum::<f64>();
                prop_assert!(value.abs() < 1e-12);
            }
        }
    }
}
