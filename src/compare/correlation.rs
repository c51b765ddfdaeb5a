//! Residual correlation tests: the sample autocorrelation of the residuals and their
//! cross-correlation with an input, with the 95 % band of a white sequence, and the Ljung–Box
//! portmanteau test of whiteness.

/// Two-sided 95 % point of the standard normal distribution.
pub(crate) const Z_95: f64 = 1.959_963_984_540_054;
/// One-sided 95 % point of the standard normal distribution.
const Z_95_ONE_SIDED: f64 = 1.644_853_626_951_472_2;

/// Sample autocorrelation `r(τ) = Σ_k (e_k − ē)(e_{k+τ} − ē) / Σ_k (e_k − ē)²` for
/// `τ = 0 … lags` (the biased estimator, `r(0) = 1`); all `NaN` for a constant or empty `e`.
///
/// ```
/// use mmnarx::compare::correlation::autocorrelation;
/// // 1, −1, 1, −1: r(1) = −3/4, r(2) = 2/4
/// let r = autocorrelation(&[1.0, -1.0, 1.0, -1.0], 2);
/// assert_eq!(r, [1.0, -0.75, 0.5]);
/// ```
pub fn autocorrelation(e: &[f64], lags: usize) -> Vec<f64> {
    let n = e.len();
    let mean = e.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = e.iter().map(|v| v - mean).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum();
    (0..=lags)
        .map(|tau| {
            if c0 > 0.0 && tau < n {
                d.iter().zip(&d[tau..]).map(|(a, b)| a * b).sum::<f64>() / c0
            } else if c0 > 0.0 {
                0.0
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// Sample cross-correlation of residuals `e` with an input `u` (same length):
/// `r(τ) = Σ_k (e_{k+τ} − ē)(u_k − ū) / √(Σ (e − ē)² Σ (u − ū)²)` for `τ = −lags … lags`
/// (index `τ + lags`); `τ > 0` relates the residual to inputs `τ` samples before it. All `NaN`
/// when either signal is constant.
///
/// ```
/// use mmnarx::compare::correlation::cross_correlation;
/// // e is u delayed by one sample: the peak is at τ = 1 (index 2 of −1..1)
/// let u = [0.0, 1.0, 0.0, -1.0, 0.0, 1.0];
/// let e = [0.0, 0.0, 1.0, 0.0, -1.0, 0.0];
/// let r = cross_correlation(&e, &u, 1);
/// assert!(r[2] > r[0] && r[2] > r[1]);
/// ```
pub fn cross_correlation(e: &[f64], u: &[f64], lags: usize) -> Vec<f64> {
    let n = e.len().min(u.len());
    let centred = |x: &[f64]| {
        let mean = x[..n].iter().sum::<f64>() / n as f64;
        x[..n].iter().map(|v| v - mean).collect::<Vec<f64>>()
    };
    let (de, du) = (centred(e), centred(u));
    let norm =
        (de.iter().map(|v| v * v).sum::<f64>() * du.iter().map(|v| v * v).sum::<f64>()).sqrt();
    (0..=2 * lags)
        .map(|i| {
            if norm.is_nan() || norm <= 0.0 {
                return f64::NAN;
            }
            let tau = i as isize - lags as isize;
            let s: f64 = (0..n as isize)
                .filter_map(|k| {
                    let j = k + tau;
                    (0..n as isize)
                        .contains(&j)
                        .then(|| de[j as usize] * du[k as usize])
                })
                .sum();
            s / norm
        })
        .collect()
}

/// Half-width `1.96/√N` of the 95 % band inside which the correlations of a white sequence of
/// `n` samples lie.
///
/// ```
/// use mmnarx::compare::correlation::band;
/// assert!((band(400) - 0.098).abs() < 1e-3);
/// ```
pub fn band(n: usize) -> f64 {
    Z_95 / (n as f64).sqrt()
}

/// The Ljung–Box statistic `Q = N (N + 2) Σ_{τ=1}^{L} r(τ)² / (N − τ)` of the autocorrelations
/// `r` (`r[0]` = lag 0, unused) of `n` samples.
///
/// ```
/// use mmnarx::compare::correlation::ljung_box;
/// // N = 10, r(1) = 0.5, r(2) = 0.2: 10·12·(0.25/9 + 0.04/8)
/// let q = ljung_box(&[1.0, 0.5, 0.2], 10);
/// assert!((q - 120.0 * (0.25 / 9.0 + 0.04 / 8.0)).abs() < 1e-12);
/// ```
pub fn ljung_box(r: &[f64], n: usize) -> f64 {
    let nf = n as f64;
    nf * (nf + 2.0)
        * r.iter()
            .enumerate()
            .skip(1)
            .filter(|(tau, _)| *tau < n)
            .map(|(tau, v)| v * v / (nf - tau as f64))
            .sum::<f64>()
}

/// The 95 % quantile of the χ² distribution with `k ≥ 1` degrees of freedom, by the
/// Wilson–Hilferty cube-root normal approximation `k (1 − 2/(9k) + z √(2/(9k)))³`, `z` the
/// one-sided 95 % normal point (within 0.2 % of the exact quantile for `k ≥ 5`).
///
/// ```
/// use mmnarx::compare::correlation::chi_square_95;
/// // tabulated: 18.307 (k = 10), 37.652 (k = 25)
/// assert!((chi_square_95(10) / 18.307 - 1.0).abs() < 2e-3);
/// assert!((chi_square_95(25) / 37.652 - 1.0).abs() < 2e-3);
/// ```
pub fn chi_square_95(k: usize) -> f64 {
    let k = k.max(1) as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + Z_95_ONE_SIDED * a.sqrt()).powi(3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_passes_and_an_ar_sequence_fails() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 4000;
        let white: Vec<f64> = (0..n).map(|_| rng.random::<f64>() - 0.5).collect();
        let r = autocorrelation(&white, 25);
        assert!(ljung_box(&r, n) < chi_square_95(25));
        let outside = r[1..].iter().filter(|v| v.abs() > band(n)).count();
        assert!(outside <= 4, "{outside} of 25 lags outside the band");
        // e(k) = 0.5 e(k−1) + w(k): r(1) ≈ 0.5
        let mut ar = vec![0.0; n];
        for k in 1..n {
            ar[k] = 0.5 * ar[k - 1] + white[k];
        }
        let r = autocorrelation(&ar, 25);
        assert!((r[1] - 0.5).abs() < 0.05, "r(1) = {}", r[1]);
        assert!(ljung_box(&r, n) > chi_square_95(25));
    }

    #[test]
    fn constant_signals_give_nan_not_a_panic() {
        assert!(autocorrelation(&[2.0; 5], 2).iter().all(|v| v.is_nan()));
        assert!(
            cross_correlation(&[1.0, 2.0], &[3.0; 2], 1)
                .iter()
                .all(|v| v.is_nan())
        );
        assert_eq!(autocorrelation(&[1.0, -1.0], 5)[4], 0.0);
    }

    #[test]
    fn cross_correlation_of_a_signal_with_itself_is_one_at_lag_zero() {
        let u = [1.0, 3.0, -2.0, 0.5, 4.0];
        let r = cross_correlation(&u, &u, 2);
        assert!((r[2] - 1.0).abs() < 1e-15);
        // and equals the autocorrelation at the other lags
        let a = autocorrelation(&u, 2);
        assert!((r[3] - a[1]).abs() < 1e-15 && (r[1] - a[1]).abs() < 1e-15);
    }
}
