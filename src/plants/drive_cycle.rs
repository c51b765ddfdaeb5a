//! Exogenous inputs of the engine plant: throttle angle \[deg\] and engine speed \[rpm\] per sample,
//! drive-cycle-like (holds, ramps, sharp tip-ins and tip-outs), seeded and deterministic.
//!
//! The engine plant ([`crate::plants::engine::Engine`]) takes speed as an input, as on an engine
//! dynamometer in speed control: it is not simulated from torque. Both signals are sampled at the
//! plant's period (20 ms by default); the random cycle's durations below assume that period.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use thiserror::Error;

/// Why a drive cycle could not be built.
#[derive(Debug, Error, PartialEq)]
pub enum DriveCycleError {
    /// A cycle needs at least one sample.
    #[error("a drive cycle needs at least one sample")]
    NoSamples,
    /// Throttle and speed columns differ in length.
    #[error("throttle has {throttle} samples but speed has {speed}")]
    LengthMismatch {
        /// Samples of throttle.
        throttle: usize,
        /// Samples of speed.
        speed: usize,
    },
    /// A throttle or speed value is NaN or infinite.
    #[error("sample {index}: {signal} = {value} is not finite")]
    NonFinite {
        /// Which signal.
        signal: &'static str,
        /// Sample index (0-based).
        index: usize,
        /// The value.
        value: f64,
    },
}

/// Throttle angle \[deg\] at zero pedal, `a + b n/1000`: about zero brake torque for the default
/// engine (slight engine braking), like an electronic throttle's pedal map.
pub const PEDAL_ZERO_DEG: [f64; 2] = [1.5, 2.6];
/// Throttle angle \[deg\] at full pedal, `a + b n/1000`: near the torque plateau of the default
/// engine at every speed (20° at 1000 rpm, 44° at 4000 rpm).
pub const PEDAL_FULL_DEG: [f64; 2] = [12.0, 8.0];

/// The throttle angle \[deg\] for a pedal position in \[0, 1\] (clamped) at a speed \[rpm\]:
/// `α = α_0(n) + pedal (α_1(n) − α_0(n))` with `α_0` = [`PEDAL_ZERO_DEG`] and `α_1` =
/// [`PEDAL_FULL_DEG`], so that equal pedal steps give roughly equal torque steps at any speed.
///
/// ```
/// use mmnarx::plants::drive_cycle::pedal_to_throttle;
/// assert!((pedal_to_throttle(0.0, 1000.0) - 4.1).abs() < 1e-12);
/// assert!((pedal_to_throttle(1.0, 4000.0) - 44.0).abs() < 1e-12);
/// ```
pub fn pedal_to_throttle(pedal: f64, speed_rpm: f64) -> f64 {
    let n = speed_rpm / 1000.0;
    let zero = PEDAL_ZERO_DEG[0] + PEDAL_ZERO_DEG[1] * n;
    let full = PEDAL_FULL_DEG[0] + PEDAL_FULL_DEG[1] * n;
    zero + pedal.clamp(0.0, 1.0) * (full - zero)
}

/// Lowest speed the random cycle visits \[rpm\].
pub const SPEED_MIN_RPM: f64 = 1000.0;
/// Highest speed the random cycle visits \[rpm\].
pub const SPEED_MAX_RPM: f64 = 4000.0;
/// Largest pedal change of a tip-in or tip-out of the random cycle (larger changes are ramps).
pub const MAX_TIP: f64 = 0.5;

/// Breakpoints `(time [s], throttle [deg], speed [rpm])` of [`DriveCycle::test_cycle`], joined by
/// straight lines. Two breakpoints 0.1 s apart are a tip-in or tip-out (a throttle step within
/// five samples); the cycle visits low, medium and high load at low, medium and high speed.
pub const TEST_CYCLE: [(f64, f64, f64); 24] = [
    (0.0, 7.0, 1500.0),
    (3.0, 7.0, 1500.0),
    (3.1, 16.0, 1500.0), // tip-in to medium load
    (8.0, 16.0, 1500.0),
    (8.1, 7.0, 1500.0), // tip-out
    (12.0, 7.0, 2000.0),
    (12.1, 35.0, 2000.0), // large tip-in to high load
    (17.0, 35.0, 2500.0),
    (17.1, 9.0, 2500.0), // large tip-out
    (22.0, 9.0, 3000.0),
    (26.0, 22.0, 3000.0), // slow ramp up
    (30.0, 22.0, 3000.0),
    (30.1, 10.0, 3000.0), // tip-out at high speed
    (34.0, 10.0, 1200.0), // speed ramp down
    (34.1, 24.0, 1200.0), // tip-in at low speed: largest wall-wetting transient
    (39.0, 24.0, 1200.0),
    (39.1, 6.0, 1200.0), // tip-out to near idle
    (43.0, 6.0, 1200.0),
    (43.1, 13.0, 1200.0), // small tip-in
    (47.0, 13.0, 2200.0),
    (51.0, 30.0, 3500.0), // ramp up in throttle and speed
    (54.0, 30.0, 3500.0),
    (54.1, 8.0, 3500.0), // tip-out at high speed
    (60.0, 8.0, 1500.0),
];

/// Throttle angle \[deg\] and speed \[rpm\] for every sample `k` of an experiment.
///
/// ```
/// use mmnarx::plants::drive_cycle::DriveCycle;
/// let c = DriveCycle::new(7, 500)?;
/// assert_eq!(c.len(), 500);
/// assert_eq!(c.throttle(10), DriveCycle::new(7, 500)?.throttle(10)); // deterministic
/// assert!(c.speed(499) >= 1000.0 && c.speed(499) <= 4000.0);
/// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DriveCycle {
    throttle: Vec<f64>,
    speed: Vec<f64>,
}

impl DriveCycle {
    /// A random drive cycle of `samples` samples (20 ms each), deterministic given `seed`.
    ///
    /// Speed: from 2500 rpm, repeatedly a target uniform in [[`SPEED_MIN_RPM`],
    /// [`SPEED_MAX_RPM`]] reached at 300–1000 rpm/s, then held for 1–6 s. Pedal, independently:
    /// from 0.2, repeatedly a target uniform in \[0, 1\] reached either by a tip-in/tip-out (a
    /// straight line over 2–5 samples, 0.04–0.1 s, limited to a pedal change of
    /// [`MAX_TIP`]; probability 0.4) or by a ramp (0.5–3 s), then held for 0.5–4 s. The
    /// throttle is [`pedal_to_throttle`] of pedal and speed, so the cycle spans the torque range
    /// (with the default engine, 30 000 samples span −25 to 181 N·m, 1 % below 0 N·m) at every speed.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::new(1, 3000)?;
    /// let steps = (1..c.len()).filter(|&k| (c.throttle(k) - c.throttle(k - 1)).abs() > 2.0).count();
    /// assert!(steps > 0); // it has sharp tip-ins or tip-outs
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn new(seed: u64, samples: usize) -> Result<Self, DriveCycleError> {
        if samples == 0 {
            return Err(DriveCycleError::NoSamples);
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut speed = Vec::with_capacity(samples);
        let mut now = 0.5 * (SPEED_MIN_RPM + SPEED_MAX_RPM);
        while speed.len() < samples {
            let target = rng.random_range(SPEED_MIN_RPM..=SPEED_MAX_RPM);
            let rate: f64 = rng.random_range(300.0..=1000.0); // rpm/s
            let ramp = ((target - now).abs() / rate / 0.02).ceil() as usize;
            push_line(&mut speed, now, target, ramp.max(1));
            now = target;
            let hold = rng.random_range(50..=300);
            speed.extend(std::iter::repeat_n(now, hold));
        }
        speed.truncate(samples);

        let mut pedal = Vec::with_capacity(samples);
        let mut now: f64 = 0.2;
        while pedal.len() < samples {
            let tip = rng.random_bool(0.4);
            let target: f64 = rng.random_range(0.0..=1.0);
            let (target, transition) = if tip {
                let step = (target - now).clamp(-MAX_TIP, MAX_TIP);
                (now + step, rng.random_range(2..=5))
            } else {
                (target, rng.random_range(25..=150))
            };
            push_line(&mut pedal, now, target, transition);
            now = target;
            let hold = rng.random_range(25..=200);
            pedal.extend(std::iter::repeat_n(now, hold));
        }
        let throttle = pedal
            .iter()
            .zip(&speed)
            .map(|(&p, &n)| pedal_to_throttle(p, n))
            .collect();
        Ok(Self { throttle, speed })
    }

    /// The fixed cycle [`TEST_CYCLE`] (60 s, 3000 samples at `sampling_period` = 0.02 s; other
    /// periods give `60 / sampling_period` samples), the same every time: a closed-loop
    /// benchmark with clear tip-ins and tip-outs.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::test_cycle(0.02)?;
    /// assert_eq!(c.len(), 3000);
    /// assert_eq!(c.throttle(0), 7.0);
    /// assert!((c.throttle(155) - 16.0).abs() < 1e-9); // after the tip-in at 3.0–3.1 s
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn test_cycle(sampling_period: f64) -> Result<Self, DriveCycleError> {
        let end = TEST_CYCLE[TEST_CYCLE.len() - 1].0;
        if !(sampling_period.is_finite() && sampling_period > 0.0) {
            return Err(DriveCycleError::NonFinite {
                signal: "sampling period",
                index: 0,
                value: sampling_period,
            });
        }
        let samples = (end / sampling_period).round() as usize;
        if samples == 0 {
            return Err(DriveCycleError::NoSamples);
        }
        let at = |t: f64, pick: fn(&(f64, f64, f64)) -> f64| {
            piecewise_linear(&TEST_CYCLE, t, |b| b.0, pick)
        };
        let times = (0..samples).map(|k| k as f64 * sampling_period);
        Ok(Self {
            throttle: times.clone().map(|t| at(t, |b| b.1)).collect(),
            speed: times.map(|t| at(t, |b| b.2)).collect(),
        })
    }

    /// A cycle from given samples (throttle \[deg\], speed \[rpm\]); both of equal, non-zero length
    /// and finite.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::from_samples(vec![5.0, 30.0], vec![1500.0, 1500.0])?;
    /// assert_eq!(c.throttle(1), 30.0);
    /// assert!(DriveCycle::from_samples(vec![f64::NAN], vec![1.0]).is_err());
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn from_samples(throttle: Vec<f64>, speed: Vec<f64>) -> Result<Self, DriveCycleError> {
        if throttle.len() != speed.len() {
            return Err(DriveCycleError::LengthMismatch {
                throttle: throttle.len(),
                speed: speed.len(),
            });
        }
        if throttle.is_empty() {
            return Err(DriveCycleError::NoSamples);
        }
        for (signal, values) in [("throttle", &throttle), ("speed", &speed)] {
            if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(DriveCycleError::NonFinite {
                    signal,
                    index,
                    value,
                });
            }
        }
        Ok(Self { throttle, speed })
    }

    /// Constant throttle \[deg\] and speed \[rpm\] for `samples` samples.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::constant(12.0, 2500.0, 10)?;
    /// assert_eq!((c.throttle(3), c.speed(9), c.len()), (12.0, 2500.0, 10));
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn constant(throttle: f64, speed: f64, samples: usize) -> Result<Self, DriveCycleError> {
        Self::from_samples(vec![throttle; samples], vec![speed; samples])
    }

    /// Throttle angle \[deg\] at sample `k`; past the end, the last sample is held.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::from_samples(vec![5.0, 9.0], vec![1500.0; 2])?;
    /// assert_eq!(c.throttle(100), 9.0);
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn throttle(&self, k: usize) -> f64 {
        held(&self.throttle, k)
    }

    /// Engine speed \[rpm\] at sample `k`; past the end, the last sample is held.
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// let c = DriveCycle::from_samples(vec![5.0; 2], vec![1500.0, 1600.0])?;
    /// assert_eq!(c.speed(2), 1600.0);
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn speed(&self, k: usize) -> f64 {
        held(&self.speed, k)
    }

    /// Number of samples (never zero).
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// assert_eq!(DriveCycle::constant(5.0, 1500.0, 4)?.len(), 4);
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn len(&self) -> usize {
        self.throttle.len()
    }

    /// Always false: a cycle has at least one sample (kept for the `len`/`is_empty` convention).
    ///
    /// ```
    /// use mmnarx::plants::drive_cycle::DriveCycle;
    /// assert!(!DriveCycle::constant(5.0, 1500.0, 1)?.is_empty());
    /// # Ok::<(), mmnarx::plants::drive_cycle::DriveCycleError>(())
    /// ```
    pub fn is_empty(&self) -> bool {
        self.throttle.is_empty()
    }
}

/// The value at time `t` of the breakpoints `points` (sorted by `time`) joined by straight
/// lines: `v_a + (t − t_a)/(t_b − t_a) (v_b − v_a)` between neighbours `a`, `b`; before the
/// first and after the last breakpoint its value is held (NaN for no breakpoints).
pub(crate) fn piecewise_linear<T>(
    points: &[T],
    t: f64,
    time: impl Fn(&T) -> f64,
    value: impl Fn(&T) -> f64,
) -> f64 {
    let i = points.partition_point(|b| time(b) <= t);
    match (points.get(i.wrapping_sub(1)), points.get(i)) {
        (Some(a), Some(b)) => {
            let w = (t - time(a)) / (time(b) - time(a));
            value(a) + w * (value(b) - value(a))
        }
        (Some(a), None) => value(a),
        (None, _) => points.first().map_or(f64::NAN, value),
    }
}

/// Appends `n` samples moving linearly from `from` (exclusive) to `to` (inclusive).
pub(crate) fn push_line(out: &mut Vec<f64>, from: f64, to: f64, n: usize) {
    out.extend((1..=n).map(|i| from + (to - from) * i as f64 / n as f64));
}

/// `values[k]`, or the last value past the end (values is never empty by construction).
pub(crate) fn held(values: &[f64], k: usize) -> f64 {
    values.get(k).or(values.last()).copied().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_cycle_is_deterministic_and_in_range() {
        let a = DriveCycle::new(42, 20_000).unwrap();
        assert_eq!(a, DriveCycle::new(42, 20_000).unwrap());
        assert_ne!(a, DriveCycle::new(43, 20_000).unwrap());
        for k in 0..a.len() {
            let n = a.speed(k);
            assert!((SPEED_MIN_RPM..=SPEED_MAX_RPM).contains(&n));
            let lo = PEDAL_ZERO_DEG[0] + PEDAL_ZERO_DEG[1] * n / 1000.0;
            let hi = PEDAL_FULL_DEG[0] + PEDAL_FULL_DEG[1] * n / 1000.0;
            assert!(a.throttle(k) >= lo - 1e-9 && a.throttle(k) <= hi + 1e-9);
        }
        // Sharp tip-ins (> 10 deg within 5 samples) and tip-outs both occur.
        let d5: Vec<f64> = (5..a.len())
            .map(|k| a.throttle(k) - a.throttle(k - 5))
            .collect();
        assert!(d5.iter().any(|&d| d > 10.0) && d5.iter().any(|&d| d < -10.0));
        // Speed moves at most 1000 rpm/s = 20 rpm per sample.
        assert!((1..a.len()).all(|k| (a.speed(k) - a.speed(k - 1)).abs() <= 20.0 + 1e-9));
    }

    #[test]
    fn test_cycle_follows_its_breakpoints() {
        let c = DriveCycle::test_cycle(0.02).unwrap();
        assert_eq!(c.len(), 3000);
        // 34.1 s → sample 1705: throttle 24 deg, speed 1200 rpm.
        assert!((c.throttle(1705) - 24.0).abs() < 1e-9);
        assert!((c.speed(1705) - 1200.0).abs() < 1e-9);
        // Midway along the 22–26 s ramp (sample 1200): throttle 9 + 13/2.
        assert!((c.throttle(1200) - 15.5).abs() < 1e-9);
        assert!(DriveCycle::test_cycle(0.0).is_err());
        assert_eq!(DriveCycle::new(1, 0), Err(DriveCycleError::NoSamples));
    }
}
