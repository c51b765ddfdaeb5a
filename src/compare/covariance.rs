//! Parameter standard errors of a local model from the least-squares covariance on a record.

use faer::Mat;
use faer::Side;
use faer::linalg::solvers::Solve;

use crate::identify::model::LocalModel;

/// Standard errors of `model`'s parameters from the weighted least-squares covariance on the
/// rows `start..` of `columns` (as from [`LocalModel::columns`]) with row weights `weight(k)`
/// (1 for a single model, the mode's weight `s̃_m(k)` for a local model):
///
/// `Cov θ = σ̂² (Φᵀ W Φ)⁻¹`, `σ̂² = Σ w_k ε_k² / (Σ w_k − d)`, `ε_k = y_k − θᵀφ_k`,
///
/// `d` the number of parameters. `None` when the weighted rows do not outnumber the parameters
/// or `Φᵀ W Φ` is singular on these rows (a regressor constant or collinear there).
///
/// ```
/// use mmnarx::compare::covariance::standard_errors;
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// // y(k) = θ u(k−1) with θ = 2 on u = ±1: ε = y − 2u, Φᵀ Φ = N − 1 = 4, σ̂² = Σε² / 3
/// let model = LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 0, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![2.0], indices: Default::default(),
///     ranges: vec![Range { min: -9.0, max: 9.0 }; 2] };
/// let u = [1.0, -1.0, 1.0, -1.0, 1.0];
/// let y = [0.0, 2.1, -1.8, 2.0, -2.3];
/// let se = standard_errors(&model, &[&y, &u], 1, |_| 1.0).unwrap();
/// let sigma2 = (0.1f64.powi(2) + 0.2f64.powi(2) + 0.0 + 0.3f64.powi(2)) / 3.0;
/// assert!((se[0] - (sigma2 / 4.0).sqrt()).abs() < 1e-12);
/// ```
pub fn standard_errors(
    model: &LocalModel,
    columns: &[&[f64]],
    start: usize,
    weight: impl Fn(usize) -> f64,
) -> Option<Vec<f64>> {
    let y = *columns.first()?;
    let regs = model.regressors();
    let d = regs.len();
    let rows: Vec<usize> = (start.max(model.max_lag())..y.len())
        .filter(|&k| weight(k) > 0.0)
        .collect();
    let mut gram = Mat::<f64>::zeros(d, d);
    let (mut sum_w, mut sum_we2) = (0.0, 0.0);
    let mut phi = vec![0.0; d];
    for &k in &rows {
        let w = weight(k);
        for (p, r) in phi.iter_mut().zip(&regs) {
            *p = r.value(&model.dictionary, y, columns, k);
        }
        let e = y[k]
            - phi
                .iter()
                .zip(&model.theta)
                .map(|(p, t)| p * t)
                .sum::<f64>();
        sum_w += w;
        sum_we2 += w * e * e;
        for i in 0..d {
            for j in 0..=i {
                gram[(i, j)] += w * phi[i] * phi[j];
            }
        }
    }
    if sum_w <= d as f64 || !sum_we2.is_finite() {
        return None;
    }
    // scaled to unit diagonal before the factorisation, so the test of singularity does not
    // depend on the signals' units
    let scale: Vec<f64> = (0..d)
        .map(|i| {
            let g = gram[(i, i)];
            if g > 0.0 && g.is_finite() {
                1.0 / g.sqrt()
            } else {
                f64::NAN
            }
        })
        .collect();
    if scale.iter().any(|s| !s.is_finite()) {
        return None;
    }
    let a = Mat::<f64>::from_fn(d, d, |i, j| {
        let (i0, j0) = if j <= i { (i, j) } else { (j, i) };
        gram[(i0, j0)] * scale[i] * scale[j]
    });
    let llt = a.llt(Side::Lower).ok()?;
    let l = llt.L();
    if (0..d).any(|i| l[(i, i)] * l[(i, i)] < 1e-12) {
        return None;
    }
    let inverse = llt.solve(Mat::<f64>::identity(d, d));
    let sigma2 = sum_we2 / (sum_w - d as f64);
    let se: Vec<f64> = (0..d)
        .map(|i| (sigma2 * inverse[(i, i)]).sqrt() * scale[i])
        .collect();
    se.iter().all(|v| v.is_finite()).then_some(se)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::model::Range;
    use crate::identify::regressors::{Role, Signal, Structure, dictionary};

    /// `y(k) = [a y(k−1)] + b u(k−1)`: with `n = 1` θ is `[a, b]`, with `n = 0` it is `[b]`.
    fn arx(n: usize, theta: Vec<f64>) -> LocalModel {
        let signal = |name: &str, role| Signal {
            name: name.into(),
            role,
        };
        LocalModel {
            signals: vec![signal("y", Role::Output), signal("u", Role::Control)],
            dictionary: dictionary(&[1], 1),
            structure: Structure {
                n,
                p: 0,
                nk: 1,
                l: 1,
                intercept: false,
            },
            theta,
            indices: Default::default(),
            ranges: vec![
                Range {
                    min: -9.0,
                    max: 9.0
                };
                2
            ],
        }
    }

    /// y(k) = a y(k−1) + b u(k−1) + white noise of standard deviation σ: the standard errors
    /// match the spread of the least-squares estimates over many records (a Monte-Carlo check
    /// of the covariance formula).
    #[test]
    fn standard_errors_match_the_spread_of_the_estimates() {
        use rand::{RngExt, SeedableRng};
        let (a, b, sigma, n) = (0.7, 0.5, 0.1, 400);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        // unit-variance uniform noise: the covariance formula needs no more than iid errors
        let mut noise = move || (rng.random::<f64>() - 0.5) * 12f64.sqrt();
        let (mut estimates, mut reported) = (Vec::new(), Vec::new());
        for _ in 0..300 {
            let u: Vec<f64> = (0..n).map(|_| noise()).collect();
            let mut y = vec![0.0; n];
            for k in 1..n {
                y[k] = a * y[k - 1] + b * u[k - 1] + sigma * noise();
            }
            // least squares by the normal equations of the two regressors
            let (mut s11, mut s12, mut s22, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for k in 1..n {
                let (p1, p2) = (y[k - 1], u[k - 1]);
                s11 += p1 * p1;
                s12 += p1 * p2;
                s22 += p2 * p2;
                r1 += p1 * y[k];
                r2 += p2 * y[k];
            }
            let det = s11 * s22 - s12 * s12;
            let theta = vec![(s22 * r1 - s12 * r2) / det, (s11 * r2 - s12 * r1) / det];
            let se = standard_errors(&arx(1, theta.clone()), &[&y, &u], 1, |_| 1.0).unwrap();
            estimates.push(theta);
            reported.push(se);
        }
        for i in 0..2 {
            let m = estimates.iter().map(|t| t[i]).sum::<f64>() / 300.0;
            let spread = (estimates.iter().map(|t| (t[i] - m).powi(2)).sum::<f64>() / 299.0).sqrt();
            let mean_se = reported.iter().map(|s| s[i]).sum::<f64>() / 300.0;
            assert!(
                (mean_se / spread - 1.0).abs() < 0.15,
                "parameter {i}: reported {mean_se}, spread {spread}"
            );
        }
    }

    #[test]
    fn too_few_rows_or_a_constant_regressor_give_none() {
        let model = arx(0, vec![1.0]);
        let y = [0.0, 1.0, 2.0];
        assert!(standard_errors(&model, &[&y, &[0.0; 3]], 1, |_| 1.0).is_none());
        assert!(standard_errors(&model, &[&y, &[1.0, 2.0, 3.0]], 2, |_| 1.0).is_none());
    }
}
