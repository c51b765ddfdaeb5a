//! Online re-weighting (8) of the normalised saliences by each local model's recent one-step
//! prediction error, renormalised to sum 1.

use mmnarx_core::schedule as core;
use thiserror::Error;

/// What can be wrong with a re-weighting or the values passed to it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReweightError {
    /// No modes to weight.
    #[error("re-weighting needs at least one mode")]
    NoModes,
    /// The rate `α` of (8) is not a positive finite number.
    #[error("re-weighting rate alpha = {alpha} must be a positive finite number")]
    InvalidAlpha {
        /// The offending rate.
        alpha: f64,
    },
    /// The window `M` of (8) is empty.
    #[error("re-weighting window M must hold at least 1 sample")]
    EmptyWindow,
    /// The window of `window × modes` errors cannot be allocated.
    #[error("a window of {window} samples for {modes} modes is too large to allocate")]
    WindowTooLarge {
        /// Samples in the window.
        window: usize,
        /// Modes.
        modes: usize,
    },
    /// A slice has the wrong length.
    #[error("expected {expected} {what}, got {found}")]
    WrongLength {
        /// What the slice holds.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A salience passed in is negative or not finite.
    #[error(
        "salience {} of mode {} must be a finite number ≥ 0",
        crate::text::Short(*.value),
        .mode + 1
    )]
    InvalidSalience {
        /// The mode's index (from 0; messages number modes from 1).
        mode: usize,
        /// The offending salience.
        value: f64,
    },
}

/// The sliding window of every mode's one-step prediction errors, and the re-weighting (8)
/// computed from it.
///
/// The weights are `s̃_m = s̄_m · J_m⁰ / Σ_i s̄_i · J_i⁰` with
/// `J_m⁰ = exp(−α · sqrt(mean of the window's squared errors of mode m))`: the paper's (8) followed
/// by the renormalisation to sum 1.
///
/// * **Window.** The paper writes `M⁻¹ Σ_{i=0..M}`, `M + 1` terms over `M`; this reads it as the
///   mean over the last `M` samples. Until `M` errors have been pushed, the mean is over those
///   pushed; with none pushed, [`Reweighting::apply`] returns `s̄` unchanged (no evidence yet).
/// * **Non-finite errors.** A NaN or infinite error (or one whose square overflows) counts as an
///   infinitely large error for that mode while it stays in the window: the mode's weight is 0
///   for the next `M` samples, then it recovers. It never poisons the other modes.
/// * **No underflow.** The weights are computed in log space, `ln s̄_m − α·rms_m`, shifted by their
///   maximum before exponentiating. After renormalisation this is mathematically identical to the
///   direct form, which underflows to all zeros as soon as every `α·rms_m > 745` (with the paper's
///   `α = 2500`, every rms above 0.3); the log form then still gives the right weights. It falls
///   back to `s̄` only when the renormalised weights do not exist at all: every mode has `s̄_m = 0`
///   or an infinite window error.
///
/// Allocation-free after [`Reweighting::new`].
///
/// ```
/// use mmnarx::schedule::reweight::Reweighting;
/// let mut r = Reweighting::new(2, std::f64::consts::LN_2, 3)?;
/// r.push(&[1.0, 0.0])?; // J⁰ = [2⁻¹, 1]
/// let mut w = [0.0; 2];
/// assert!(!r.apply(&[0.5, 0.5], &mut w)?);
/// assert!((w[0] - 1.0 / 3.0).abs() < 1e-12 && (w[1] - 2.0 / 3.0).abs() < 1e-12);
/// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Reweighting {
    /// The core's window and weights, on a vector allocated here.
    core: core::Reweighting<Vec<f64>>,
}

impl Reweighting {
    /// A re-weighting (8) of `modes` modes with rate `α > 0` and a window of `M = window ≥ 1`
    /// samples. Allocates the whole window here.
    ///
    /// ```
    /// use mmnarx::schedule::reweight::Reweighting;
    /// assert!(Reweighting::new(6, 2500.0, 5).is_ok()); // the paper's Table 2 settings
    /// assert!(Reweighting::new(6, 0.0, 5).is_err());
    /// ```
    pub fn new(modes: usize, alpha: f64, window: usize) -> Result<Self, ReweightError> {
        if modes == 0 {
            return Err(ReweightError::NoModes);
        }
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(ReweightError::InvalidAlpha { alpha });
        }
        if window == 0 {
            return Err(ReweightError::EmptyWindow);
        }
        let too_large = ReweightError::WindowTooLarge { window, modes };
        let len = window.checked_mul(modes).ok_or(too_large.clone())?;
        let mut squares = Vec::new();
        squares
            .try_reserve_exact(len)
            .map_err(|_| too_large.clone())?;
        squares.resize(len, 0.0);
        let core = core::Reweighting::new(modes, alpha, window, squares).ok_or(too_large)?;
        Ok(Self { core })
    }

    /// The core's re-weighting, which the controller's step drives.
    pub(crate) fn core_mut(&mut self) -> &mut core::Reweighting<Vec<f64>> {
        &mut self.core
    }

    /// The number of modes.
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// assert_eq!(Reweighting::new(6, 2500.0, 5)?.modes(), 6);
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn modes(&self) -> usize {
        self.core.modes()
    }

    /// The rate `α` of (8).
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// assert_eq!(Reweighting::new(6, 2500.0, 5)?.alpha(), 2500.0);
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn alpha(&self) -> f64 {
        self.core.alpha()
    }

    /// The window width `M` of (8).
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// assert_eq!(Reweighting::new(6, 2500.0, 5)?.window(), 5);
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn window(&self) -> usize {
        self.core.window()
    }

    /// Pushes the one-step prediction errors `y*(k) − θ_mᵀ φ_m(k)` of every mode at one instant
    /// into the window, dropping the oldest instant once `M` are held. Allocation-free.
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// let mut r = Reweighting::new(2, 1.0, 3)?;
    /// r.push(&[0.1, -0.2])?;
    /// assert!(r.push(&[0.1]).is_err());
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn push(&mut self, errors: &[f64]) -> Result<(), ReweightError> {
        self.check_len("prediction errors (one per mode)", errors.len())?;
        self.core.push(errors);
        Ok(())
    }

    /// Empties the window (e.g. when the loop restarts).
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// let mut r = Reweighting::new(2, 1.0, 3)?;
    /// r.push(&[5.0, 0.0])?;
    /// r.reset();
    /// let mut w = [0.0; 2];
    /// r.apply(&[0.5, 0.5], &mut w)?;
    /// assert_eq!(w, [0.5, 0.5]);
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn reset(&mut self) {
        self.core.reset();
    }

    /// Writes the re-weighted saliences (8), renormalised to sum 1, of the
    /// normalised saliences `sbar` (7) into `out`, and returns whether it fell back to `out = s̄`
    /// because no mode has both `s̄_m > 0` and a finite window error (see [`Reweighting`]). With
    /// no errors pushed yet, `out = s̄` and it returns `false`. Allocation-free.
    ///
    /// ```
    /// # use mmnarx::schedule::reweight::Reweighting;
    /// let mut r = Reweighting::new(2, 2500.0, 5)?;
    /// r.push(&[f64::NAN, f64::INFINITY])?;
    /// let mut w = [0.0; 2];
    /// assert!(r.apply(&[0.25, 0.75], &mut w)?); // no usable mode: fell back
    /// assert_eq!(w, [0.25, 0.75]);
    /// # Ok::<(), mmnarx::schedule::reweight::ReweightError>(())
    /// ```
    pub fn apply(&self, sbar: &[f64], out: &mut [f64]) -> Result<bool, ReweightError> {
        self.check_len("saliences (one per mode)", sbar.len())?;
        self.check_len("output weights (one per mode)", out.len())?;
        if let Some((mode, &value)) = sbar
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
        {
            return Err(ReweightError::InvalidSalience { mode, value });
        }
        Ok(self.core.apply(sbar, out))
    }

    fn check_len(&self, what: &'static str, found: usize) -> Result<(), ReweightError> {
        if found == self.modes() {
            Ok(())
        } else {
            Err(ReweightError::WrongLength {
                what,
                expected: self.modes(),
                found,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::LN_2;

    fn assert_weights(got: &[f64], want: &[f64]) {
        for (g, w) in got.iter().zip(want) {
            assert_relative_eq!(*g, *w, max_relative = 1e-12);
        }
    }

    #[test]
    fn hand_computed_window_of_three() {
        // α = ln 2, so J⁰ = 2^(−rms); s̄ = [1/2, 1/4, 1/4], M = 3.
        // Errors per instant: e1 = [1, 0, 5], e2 = [−1, 0, 1], e3 = [1, 0, −1], e4 = [1, 0, 1].
        let sbar = [0.5, 0.25, 0.25];
        let mut r = Reweighting::new(3, LN_2, 3).unwrap();
        let mut w = [0.0; 3];

        // After e1 (mean over 1): rms = [1, 0, 5], J⁰ = [1/2, 1, 1/32],
        // s̄·J⁰ = [1/4, 1/4, 1/128], sum 65/128 → [32/65, 32/65, 1/65].
        r.push(&[1.0, 0.0, 5.0]).unwrap();
        assert!(!r.apply(&sbar, &mut w).unwrap());
        assert_weights(&w, &[32.0 / 65.0, 32.0 / 65.0, 1.0 / 65.0]);

        // After e1..e3: mode 0 squares 1+1+1 → rms 1; mode 2 squares 25+1+1 = 27 → rms 3.
        // J⁰ = [1/2, 1, 1/8], s̄·J⁰ = [1/4, 1/4, 1/32], sum 17/32 → [8/17, 8/17, 1/17].
        r.push(&[-1.0, 0.0, 1.0]).unwrap();
        r.push(&[1.0, 0.0, -1.0]).unwrap();
        assert!(!r.apply(&sbar, &mut w).unwrap());
        assert_weights(&w, &[8.0 / 17.0, 8.0 / 17.0, 1.0 / 17.0]);

        // e4 pushes e1 out: window e2..e4, mode 2 squares 1+1+1 → rms 1.
        // J⁰ = [1/2, 1, 1/2], s̄·J⁰ = [1/4, 1/4, 1/8], sum 5/8 → [2/5, 2/5, 1/5].
        r.push(&[1.0, 0.0, 1.0]).unwrap();
        assert!(!r.apply(&sbar, &mut w).unwrap());
        assert_weights(&w, &[0.4, 0.4, 0.2]);
    }

    #[test]
    fn no_errors_pushed_returns_sbar() {
        let r = Reweighting::new(3, 2500.0, 5).unwrap();
        let mut w = [0.0; 3];
        assert!(!r.apply(&[0.2, 0.3, 0.5], &mut w).unwrap());
        assert_eq!(w, [0.2, 0.3, 0.5]);
    }

    #[test]
    fn direct_form_underflow_does_not_lose_the_weights() {
        // α = 2500, rms = [1, 1.1]: the paper's direct form gives exp(−2500) = exp(−2750) = 0 for
        // both; renormalised, the exact weights are [1, e^(−250)] / (1 + e^(−250)).
        assert_eq!((-2500.0f64).exp(), 0.0);
        let mut r = Reweighting::new(2, 2500.0, 5).unwrap();
        r.push(&[1.0, -1.1]).unwrap();
        let mut w = [0.0; 2];
        assert!(!r.apply(&[0.5, 0.5], &mut w).unwrap());
        assert_eq!(w[0], 1.0);
        assert_relative_eq!(w[1], (-250.0f64).exp(), max_relative = 1e-9);
    }

    #[test]
    fn falls_back_when_no_mode_is_usable() {
        let mut r = Reweighting::new(2, 2500.0, 5).unwrap();
        let mut w = [0.0; 2];
        // Mode 0 has a finite error but s̄ = 0; mode 1 has a NaN error.
        r.push(&[0.0, f64::NAN]).unwrap();
        assert!(r.apply(&[0.0, 1.0], &mut w).unwrap());
        assert_eq!(w, [0.0, 1.0]);
        // Errors whose squares overflow count as infinite too.
        r.reset();
        r.push(&[1e200, -1e200]).unwrap();
        assert!(r.apply(&[0.5, 0.5], &mut w).unwrap());
        assert_eq!(w, [0.5, 0.5]);
    }

    #[test]
    fn a_non_finite_error_leaves_with_the_window() {
        let mut r = Reweighting::new(2, 1.0, 2).unwrap();
        let mut w = [0.0; 2];
        r.push(&[f64::NAN, 0.0]).unwrap();
        r.push(&[0.0, 0.0]).unwrap();
        assert!(!r.apply(&[0.5, 0.5], &mut w).unwrap());
        assert_eq!(w, [0.0, 1.0]); // mode 0 silenced while the NaN is in the window
        r.push(&[0.0, 0.0]).unwrap();
        assert!(!r.apply(&[0.5, 0.5], &mut w).unwrap());
        assert_eq!(w, [0.5, 0.5]); // and back once it has left
    }

    #[test]
    fn errors() {
        assert_eq!(Reweighting::new(0, 1.0, 1), Err(ReweightError::NoModes));
        assert_eq!(
            Reweighting::new(2, f64::NAN, 1).unwrap_err().to_string(),
            "re-weighting rate alpha = NaN must be a positive finite number"
        );
        assert_eq!(
            Reweighting::new(2, -1.0, 1).unwrap_err(),
            ReweightError::InvalidAlpha { alpha: -1.0 }
        );
        assert_eq!(Reweighting::new(2, 1.0, 0), Err(ReweightError::EmptyWindow));
        assert_eq!(
            Reweighting::new(2, 1.0, usize::MAX),
            Err(ReweightError::WindowTooLarge {
                window: usize::MAX,
                modes: 2
            })
        );
        assert!(matches!(
            Reweighting::new(1, 1.0, usize::MAX / 2),
            Err(ReweightError::WindowTooLarge { .. })
        ));
        let mut r = Reweighting::new(2, 1.0, 3).unwrap();
        let mut w = [0.0; 2];
        assert_eq!(
            r.push(&[1.0, 2.0, 3.0]).unwrap_err().to_string(),
            "expected 2 prediction errors (one per mode), got 3"
        );
        assert!(r.apply(&[0.5], &mut w).is_err());
        assert!(r.apply(&[0.5, 0.5], &mut [0.0; 3]).is_err());
        assert_eq!(
            r.apply(&[-0.5, 1.5], &mut w).unwrap_err().to_string(),
            "salience -0.5 of mode 1 must be a finite number ≥ 0"
        );
    }

    /// Normalised saliences of `n` modes.
    fn sbar(n: usize) -> impl Strategy<Value = Vec<f64>> {
        prop::collection::vec(0.01..1.0f64, n).prop_map(|v| {
            let sum: f64 = v.iter().sum();
            v.iter().map(|x| x / sum).collect()
        })
    }

    proptest! {
        #[test]
        fn matches_the_direct_form_without_underflow(
            (s, errs) in (1usize..5).prop_flat_map(|n| (sbar(n), prop::collection::vec(prop::collection::vec(-2.0..2.0f64, n), 1..8))),
            alpha in 0.1..10.0f64,
            window in 1usize..5,
        ) {
            let n = s.len();
            let mut r = Reweighting::new(n, alpha, window).unwrap();
            for e in &errs {
                r.push(e).unwrap();
            }
            let mut w = vec![0.0; n];
            prop_assert!(!r.apply(&s, &mut w).unwrap());
            // The paper's (8), written directly over the last `window` instants, renormalised.
            let recent = &errs[errs.len().saturating_sub(window)..];
            let direct: Vec<f64> = (0..n)
                .map(|m| {
                    let ms = recent.iter().map(|e| e[m] * e[m]).sum::<f64>() / recent.len() as f64;
                    s[m] * (-alpha * ms.sqrt()).exp()
                })
                .collect();
            let total: f64 = direct.iter().sum();
            for (got, d) in w.iter().zip(&direct) {
                prop_assert!((got - d / total).abs() < 1e-12);
                prop_assert!((0.0..=1.0).contains(got));
            }
            prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}
