//! Two cascaded water tanks for level control: a pump voltage `u` \[V\] fills the upper tank,
//! which drains through an orifice into the lower tank, which drains through an outlet valve.
//! The output is the lower tank's level, the valve opening a measured disturbance.
//!
//! # Model
//! The tanks of Johansson, *The quadruple-tank process: a multivariable laboratory process with
//! an adjustable zero* (IEEE Trans. Control Syst. Technol. 8(3), 2000), in the cascade and with
//! the overflow of the Cascaded Tanks benchmark (Schoukens, Mattsson, Wigren & Noël, *Cascaded
//! tanks benchmark combining soft and hard nonlinearities*, Workshop on Nonlinear System
//! Identification Benchmarks, 2016), sized like a laboratory coupled-tanks rig (4.445 cm bore,
//! 25 cm tall). Units: cm, s, V; levels `h` in cm, flows `q` in cm³/s.
//!
//! * Pump, a DC pump with a dead zone and a first-order spin-up:
//!   `τ_p dq_p/dt = K_p max(u − u_0, 0) − q_p`, `u` clamped to \[0, 10\] V.
//! * Upper tank: `A_1 dh_1/dt = q_p − q_1` with Torricelli's outflow `q_1 = a_1 √(2 g h_1)`
//!   (`a_1` the effective orifice area, discharge coefficient included).
//! * Lower tank: `A_2 dh_2/dt = q_1 − q_2`, `q_2 = v a_2 √(2 g h_2)`, with the outlet valve
//!   opening `v` ∈ \[0, 1\] exogenous (a [`ValveCycle`]) and measured.
//! * Overflow: `0 ≤ h_i ≤ H`; what a full tank receives beyond its outflow spills into the
//!   basin.
//! * Steady state for constant `u`, `v` below overflow: `q_p = K_p (u − u_0)`,
//!   `h_1 = (q_p / (a_1 √(2g)))²`, `h_2 = (q_p / (v a_2 √(2g)))²` ([`steady_levels`]), so the
//!   steady gain `dh_2/du = 2 K_p √h_2 / (v a_2 √(2g))` grows with `√h_2` and with `1/v`
//!   (1.0 cm/V at 1 cm and `v = 1`, 3.0 at 9 cm, 6.6 at 16 cm and `v = 0.6`), and the tanks'
//!   time constants `T_1 = (A_1/a_1) √(2 h_1/g)`, `T_2 = (A_2/(v a_2)) √(2 h_2/g)` grow with
//!   the levels (7.6 s at 2 cm to 24 s at 20 cm for the upper tank).
//! * Measurements: `level` = `h_2`, `upper` = `h_1` (a state driven by `u`, not an exogenous
//!   input), `valve` = `v`, each with Gaussian noise.
//!
//! Parameters ([`TanksConfig::default`]): `A_1 = A_2 = 15.52` cm², `a_1 = 0.13` cm²,
//! `a_2 = 0.15` cm², `H = 25` cm, `K_p = 3.3` cm³/(s V), `u_0 = 0.5` V, `τ_p = 1` s,
//! `g = 981` cm/s². The upper tank overflows for `u` above 9.2 V; with the valve fully open
//! the lower level cannot exceed 18.8 cm (the upper tank's outflow when full), with `v = 0.6`
//! it overflows from `u = 6.5` V.
//!
//! # Discretisation
//! Sampling period `T_s = 1` s; over each sample `u` and `v` are held. Ten classical
//! Runge–Kutta substeps integrate the levels, with the pump flow taken from its exact
//! exponential solution at each stage time; the levels are clamped to \[0, H\] after each
//! substep and the outflows use the clamped levels. `step(u(k))` returns the measurements at
//! `k + 1`; there is no pure delay, but the pump and the two tanks are three lags in series, so
//! a change of `u` moves the lower level by a third-order small amount at `k + 1` and visibly
//! only a few samples later.

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::drive_cycle::{held, piecewise_linear, push_line};
pub use super::metadata::{Column, Metadata, Role};
use super::metadata::{WriteError, write_data_set};
use super::{Plant, PlantError, gaussian, splitmix};
use crate::identify::data::{DataError, Dataset};

/// Names of the measured signals, in the order of every measurement slice.
pub const SIGNALS: [&str; 3] = ["level", "upper", "valve"];
/// Samples in the training set written by [`generate`] (20 000 s at 1 s: about 330 pump levels
/// and 40 valve moves).
pub const TRAIN_SAMPLES: usize = 20_000;
/// Samples in the test set written by [`generate`] (5 000 s at 1 s).
pub const TEST_SAMPLES: usize = 5_000;
/// Names accepted by [`TanksConfig::variant`].
pub const VARIANTS: [&str; 1] = ["default"];
/// Range of the valve opening in the random experiments and the test cycle: from 0.6 (the
/// lower tank overflows at the larger pump voltages) to fully open.
pub const VALVE_RANGE: [f64; 2] = [0.6, 1.0];
/// Suggested zone boundaries of the lower level \[cm\] for the schedule: equal steps of
/// `√h_2` (2, 3, 4 √cm), i.e. of the steady outflow and of the steady gain at a given valve
/// opening.
pub(crate) const LEVEL_ZONES: [f64; 3] = [4.0, 9.0, 16.0];
/// Length of the test cycle \[s\].
pub const TEST_CYCLE_S: f64 = 2000.0;
/// Level set-points of the test cycle, `(start [s], lower level [cm])`, each held until the
/// next: steps up and down inside the range reachable at every valve opening of the cycle
/// (at most 15 cm, against 18.8 cm reachable with the valve fully open).
pub const TEST_SETPOINTS: [(f64, f64); 8] = [
    (0.0, 8.0),
    (250.0, 13.0),
    (500.0, 5.0),
    (750.0, 11.0),
    (1000.0, 3.0),
    (1250.0, 15.0),
    (1500.0, 9.0),
    (1750.0, 6.0),
];
/// Valve opening breakpoints of the test cycle, `(time [s], opening)`, joined by straight lines:
/// every move falls inside a set-point's hold (a disturbance to reject), closing ramps and fast
/// openings.
pub const TEST_VALVE: [(f64, f64); 18] = [
    (0.0, 0.8),
    (120.0, 0.8),
    (130.0, 0.65), // closing at 8 cm
    (370.0, 0.65),
    (375.0, 1.0), // fast opening at 13 cm
    (620.0, 1.0),
    (640.0, 0.7), // closing at 5 cm
    (870.0, 0.7),
    (880.0, 0.9), // opening at 11 cm
    (1120.0, 0.9),
    (1150.0, 0.6), // slow closing at 3 cm
    (1380.0, 0.6),
    (1390.0, 1.0), // opening at 15 cm: the most pump it needs
    (1620.0, 1.0),
    (1640.0, 0.75), // closing at 9 cm
    (1870.0, 0.75),
    (1880.0, 0.95), // opening at 6 cm
    (2000.0, 0.95),
];

/// Why the tanks, their data or their files could not be made.
#[derive(Debug, Error)]
pub enum TanksError {
    /// A configuration parameter is out of its admissible range.
    #[error("tanks parameter {name} = {}: must be {requirement}", crate::text::Short(*.value))]
    Parameter {
        /// The [`TanksConfig`] field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// A valve cycle needs at least one sample.
    #[error("a valve cycle needs at least one sample")]
    EmptyValveCycle,
    /// A valve opening is NaN or infinite.
    #[error("valve cycle sample {index}: {value} is not finite")]
    NonFiniteValve {
        /// Sample index (0-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// The data could not be assembled.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The files could not be written.
    #[error(transparent)]
    Files(#[from] WriteError),
    /// [`TanksConfig::variant`] was asked for a name it does not know.
    #[error("unknown tanks variant '{name}' (known variants: {known})")]
    UnknownVariant {
        /// The name asked for.
        name: String,
        /// The names of [`VARIANTS`], comma-separated.
        known: String,
    },
}

/// Every parameter of the tanks model (module docs give the equations).
///
/// ```
/// use mmnarx::plants::tanks::TanksConfig;
/// let c = TanksConfig { noise: false, ..TanksConfig::default() };
/// assert!(c.validate().is_ok());
/// assert!(TanksConfig { u_max_v: -1.0, ..c }.validate().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TanksConfig {
    /// Sampling period `T_s` \[s\]: 1.
    pub sampling_period_s: f64,
    /// Runge–Kutta substeps per sample: 10.
    pub substeps: usize,
    /// Gravitational acceleration `g` \[cm/s²\]: 981.
    pub gravity_cm_s2: f64,
    /// Cross-section of the upper tank `A_1` \[cm²\]: 15.52 (4.445 cm bore).
    pub upper_area_cm2: f64,
    /// Cross-section of the lower tank `A_2` \[cm²\]: 15.52.
    pub lower_area_cm2: f64,
    /// Effective outlet area of the upper tank `a_1` \[cm²\]: 0.13.
    pub upper_outlet_area_cm2: f64,
    /// Effective outlet area of the lower tank with its valve fully open `a_2` \[cm²\]: 0.15.
    pub lower_outlet_area_cm2: f64,
    /// Height of both tanks `H` \[cm\]: 25.
    pub height_cm: f64,
    /// Pump gain `K_p` \[cm³/(s V)\]: 3.3.
    pub pump_gain_cm3_per_s_v: f64,
    /// Pump dead zone `u_0` \[V\]: 0.5.
    pub pump_dead_voltage_v: f64,
    /// Pump spin-up time constant `τ_p` \[s\]: 1.
    pub pump_time_constant_s: f64,
    /// Smallest admissible pump voltage \[V\]: 0.
    pub u_min_v: f64,
    /// Largest admissible pump voltage \[V\]: 10.
    pub u_max_v: f64,
    /// Lower level \[cm\] the tanks start in equilibrium at (with the valve cycle's first
    /// opening): 8, the test cycle's first set-point.
    pub initial_level_cm: f64,
    /// Whether measurements carry Gaussian noise: true.
    pub noise: bool,
    /// Measurement noise standard deviations, in the order of [`SIGNALS`] (cm, cm, -):
    /// (0.05, 0.05, 0.002).
    pub noise_std: [f64; 3],
}

impl Default for TanksConfig {
    fn default() -> Self {
        Self {
            sampling_period_s: 1.0,
            substeps: 10,
            gravity_cm_s2: 981.0,
            upper_area_cm2: 15.52,
            lower_area_cm2: 15.52,
            upper_outlet_area_cm2: 0.13,
            lower_outlet_area_cm2: 0.15,
            height_cm: 25.0,
            pump_gain_cm3_per_s_v: 3.3,
            pump_dead_voltage_v: 0.5,
            pump_time_constant_s: 1.0,
            u_min_v: 0.0,
            u_max_v: 10.0,
            initial_level_cm: 8.0,
            noise: true,
            noise_std: [0.05, 0.05, 0.002],
        }
    }
}

impl TanksConfig {
    /// The named parameter set `name` of [`VARIANTS`] (only `default`, [`Default`]).
    ///
    /// ```
    /// use mmnarx::plants::tanks::TanksConfig;
    /// assert_eq!(TanksConfig::variant("default")?, TanksConfig::default());
    /// assert!(TanksConfig::variant("small").is_err());
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn variant(name: &str) -> Result<Self, TanksError> {
        match name {
            "default" => Ok(Self::default()),
            _ => Err(TanksError::UnknownVariant {
                name: name.to_owned(),
                known: VARIANTS.join(", "),
            }),
        }
    }

    /// Checks every parameter (all finite; physical quantities > 0; `0 ≤ u_min < u_max`;
    /// `u_0 ≥ 0`; `0 ≤ initial level ≤ H`; `substeps ≥ 1`; noise deviations ≥ 0).
    ///
    /// ```
    /// use mmnarx::plants::tanks::TanksConfig;
    /// let bad = TanksConfig { height_cm: 0.0, ..TanksConfig::default() };
    /// assert!(bad.validate().unwrap_err().to_string().contains("height_cm"));
    /// ```
    pub fn validate(&self) -> Result<(), TanksError> {
        let positive = [
            ("sampling_period_s", self.sampling_period_s),
            ("gravity_cm_s2", self.gravity_cm_s2),
            ("upper_area_cm2", self.upper_area_cm2),
            ("lower_area_cm2", self.lower_area_cm2),
            ("upper_outlet_area_cm2", self.upper_outlet_area_cm2),
            ("lower_outlet_area_cm2", self.lower_outlet_area_cm2),
            ("height_cm", self.height_cm),
            ("pump_gain_cm3_per_s_v", self.pump_gain_cm3_per_s_v),
            ("pump_time_constant_s", self.pump_time_constant_s),
        ];
        let non_negative = [
            ("pump_dead_voltage_v", self.pump_dead_voltage_v),
            ("u_min_v", self.u_min_v),
            ("initial_level_cm", self.initial_level_cm),
            ("noise_std[0]", self.noise_std[0]),
            ("noise_std[1]", self.noise_std[1]),
            ("noise_std[2]", self.noise_std[2]),
        ];
        let err = |name, value, requirement| {
            Err(TanksError::Parameter {
                name,
                value,
                requirement,
            })
        };
        if let Some((name, value, requirement)) = super::out_of_range(&positive, &non_negative) {
            return err(name, value, requirement);
        }
        if self.substeps == 0 {
            return err("substeps", 0.0, ">= 1");
        }
        if !(self.u_max_v.is_finite() && self.u_max_v > self.u_min_v) {
            return err("u_max_v", self.u_max_v, "finite and > u_min_v");
        }
        if self.initial_level_cm > self.height_cm {
            return err("initial_level_cm", self.initial_level_cm, "<= height_cm");
        }
        Ok(())
    }
}

/// Torricelli's outflow `q = a √(2 g h)` \[cm³/s\] of an orifice of effective area `a` \[cm²\]
/// under a level `h` \[cm\] (negative levels count as empty).
///
/// ```
/// use mmnarx::plants::tanks::torricelli;
/// assert!((torricelli(0.1, 981.0, 10.0) - 0.1 * (2.0 * 981.0 * 10.0_f64).sqrt()).abs() < 1e-12);
/// assert_eq!(torricelli(0.1, 981.0, -1.0), 0.0);
/// ```
pub fn torricelli(area_cm2: f64, gravity_cm_s2: f64, level_cm: f64) -> f64 {
    area_cm2 * (2.0 * gravity_cm_s2 * level_cm.max(0.0)).sqrt()
}

/// The pump's steady flow `K_p max(u − u_0, 0)` \[cm³/s\] for a voltage `u` \[V\] clamped to the
/// admissible range.
///
/// ```
/// use mmnarx::plants::tanks::{pump_flow, TanksConfig};
/// let c = TanksConfig::default();
/// assert!((pump_flow(&c, 5.5) - 3.3 * 5.0).abs() < 1e-12);
/// assert_eq!(pump_flow(&c, 0.3), 0.0); // dead zone
/// assert_eq!(pump_flow(&c, 99.0), pump_flow(&c, 10.0));
/// ```
pub fn pump_flow(config: &TanksConfig, u_v: f64) -> f64 {
    let u = u_v.clamp(config.u_min_v, config.u_max_v);
    config.pump_gain_cm3_per_s_v * (u - config.pump_dead_voltage_v).max(0.0)
}

/// Steady levels `(h_1, h_2)` \[cm\] for a constant voltage `u` \[V\] and valve opening `v`
/// (clamped to \[0, 1\]): with `q = K_p max(u − u_0, 0)`, `h_1 = min((q/(a_1 √(2g)))², H)`, the
/// upper outflow `q_1 = min(q, a_1 √(2 g H))` and `h_2 = min((q_1/(v a_2 √(2g)))², H)` (`H` for
/// a closed valve and any inflow).
///
/// ```
/// use mmnarx::plants::tanks::{steady_levels, TanksConfig};
/// let c = TanksConfig::default();
/// let (h1, h2) = steady_levels(&c, 5.0, 1.0);
/// let q = 3.3 * 4.5;
/// assert!((h2 - (q / (0.15 * (2.0 * 981.0_f64).sqrt())).powi(2)).abs() < 1e-9);
/// assert!(h1 > h2); // a smaller orifice above
/// assert_eq!(steady_levels(&c, 10.0, 0.6), (25.0, 25.0)); // both overflow
/// ```
pub fn steady_levels(config: &TanksConfig, u_v: f64, valve: f64) -> (f64, f64) {
    let g = config.gravity_cm_s2;
    let full = config.height_cm;
    let q = pump_flow(config, u_v);
    let root = (2.0 * g).sqrt();
    let h1 = (q / (config.upper_outlet_area_cm2 * root))
        .powi(2)
        .min(full);
    let q1 = q.min(torricelli(config.upper_outlet_area_cm2, g, full));
    let outlet = valve.clamp(0.0, 1.0) * config.lower_outlet_area_cm2 * root;
    let h2 = if outlet > 0.0 {
        (q1 / outlet).powi(2).min(full)
    } else if q1 > 0.0 {
        full
    } else {
        0.0
    };
    (h1, h2)
}

/// The valve opening \[0–1\] for every sample `k` of an experiment; past the end the last
/// sample is held.
///
/// ```
/// use mmnarx::plants::tanks::ValveCycle;
/// let c = ValveCycle::new(7, 5000, 1.0)?;
/// assert_eq!(c.len(), 5000);
/// assert_eq!(c.opening(10), ValveCycle::new(7, 5000, 1.0)?.opening(10)); // deterministic
/// assert!((0.6..=1.0).contains(&c.opening(4999)));
/// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ValveCycle {
    opening: Vec<f64>,
}

impl ValveCycle {
    /// A random valve cycle of `samples` samples of `sampling_period` \[s\], deterministic given
    /// `seed`: from 0.8, repeatedly a target uniform in [`VALVE_RANGE`], reached by a ramp of
    /// 5–30 s, then held for 100–800 s.
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// let c = ValveCycle::new(1, 20_000, 1.0)?;
    /// let moves = (1..c.len()).filter(|&k| c.opening(k) != c.opening(k - 1)).count();
    /// assert!(moves > 100); // ramps of several samples each
    /// assert!(ValveCycle::new(1, 0, 1.0).is_err());
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn new(seed: u64, samples: usize, sampling_period: f64) -> Result<Self, TanksError> {
        check_period(sampling_period)?;
        if samples == 0 {
            return Err(TanksError::EmptyValveCycle);
        }
        let in_samples = |s: f64| ((s / sampling_period).round() as usize).max(1);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut opening = Vec::with_capacity(samples);
        let mut now = 0.8;
        while opening.len() < samples {
            let target = rng.random_range(VALVE_RANGE[0]..=VALVE_RANGE[1]);
            let ramp = rng.random_range(in_samples(5.0)..=in_samples(30.0));
            push_line(&mut opening, now, target, ramp);
            now = target;
            let hold = rng.random_range(in_samples(100.0)..=in_samples(800.0));
            opening.extend(std::iter::repeat_n(now, hold));
        }
        opening.truncate(samples);
        Ok(Self { opening })
    }

    /// The fixed cycle [`TEST_VALVE`] ([`TEST_CYCLE_S`] long: 2000 samples at
    /// `sampling_period` = 1 s), the same every time.
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// let c = ValveCycle::test_cycle(1.0)?;
    /// assert_eq!(c.len(), 2000);
    /// assert_eq!((c.opening(0), c.opening(200)), (0.8, 0.65));
    /// assert!((c.opening(125) - 0.725).abs() < 1e-12); // halfway along the 120–130 s ramp
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn test_cycle(sampling_period: f64) -> Result<Self, TanksError> {
        let opening = test_times(sampling_period)?
            .map(|t| piecewise_linear(&TEST_VALVE, t, |b| b.0, |b| b.1))
            .collect();
        Self::from_samples(opening)
    }

    /// A cycle from given openings: non-empty and finite (clamped to \[0, 1\] by the plant).
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// assert_eq!(ValveCycle::from_samples(vec![0.7, 0.9])?.opening(5), 0.9);
    /// assert!(ValveCycle::from_samples(vec![f64::NAN]).is_err());
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn from_samples(opening: Vec<f64>) -> Result<Self, TanksError> {
        if opening.is_empty() {
            return Err(TanksError::EmptyValveCycle);
        }
        if let Some((index, &value)) = opening.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(TanksError::NonFiniteValve { index, value });
        }
        Ok(Self { opening })
    }

    /// Valve opening at sample `k`; past the end, the last sample is held.
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// assert_eq!(ValveCycle::from_samples(vec![0.7])?.opening(3), 0.7);
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn opening(&self, k: usize) -> f64 {
        held(&self.opening, k)
    }

    /// Number of samples (never zero).
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// assert_eq!(ValveCycle::from_samples(vec![1.0; 4])?.len(), 4);
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn len(&self) -> usize {
        self.opening.len()
    }

    /// Always false: a cycle has at least one sample (kept for the `len`/`is_empty` convention).
    ///
    /// ```
    /// use mmnarx::plants::tanks::ValveCycle;
    /// assert!(!ValveCycle::from_samples(vec![1.0])?.is_empty());
    /// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
    /// ```
    pub fn is_empty(&self) -> bool {
        self.opening.is_empty()
    }
}

/// The lower-level set-point \[cm\] for every sample of the test cycle: [`TEST_SETPOINTS`], each
/// held from its start to the next (2000 samples at `sampling_period` = 1 s); the reference the
/// served plant's test cycle is run against.
///
/// ```
/// use mmnarx::plants::tanks::test_reference;
/// let r = test_reference(1.0)?;
/// assert_eq!(r.len(), 2000);
/// assert_eq!((r[0], r[249], r[250], r[1999]), (8.0, 8.0, 13.0, 6.0));
/// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
/// ```
pub fn test_reference(sampling_period: f64) -> Result<Vec<f64>, TanksError> {
    Ok(test_times(sampling_period)?
        .map(|t| {
            let i = TEST_SETPOINTS.partition_point(|s| s.0 <= t);
            TEST_SETPOINTS
                .get(i.wrapping_sub(1))
                .or(TEST_SETPOINTS.first())
                .map_or(f64::NAN, |s| s.1)
        })
        .collect())
}

/// The sample times `k T_s` of the test cycle, `k < round(TEST_CYCLE_S / T_s)` (at least one).
fn test_times(sampling_period: f64) -> Result<impl Iterator<Item = f64>, TanksError> {
    check_period(sampling_period)?;
    let samples = ((TEST_CYCLE_S / sampling_period).round() as usize).max(1);
    Ok((0..samples).map(move |k| k as f64 * sampling_period))
}

fn check_period(sampling_period: f64) -> Result<(), TanksError> {
    if sampling_period.is_finite() && sampling_period > 0.0 {
        Ok(())
    } else {
        Err(TanksError::Parameter {
            name: "sampling_period_s",
            value: sampling_period,
            requirement: "finite and > 0",
        })
    }
}

/// The tanks as a [`Plant`]: measurements `level` (lower tank) \[cm\], `upper` \[cm\], `valve`
/// (see [`SIGNALS`]); control: the pump voltage `u` \[V\].
///
/// `u` is clamped to [`u_min_v`, `u_max_v`] (default \[0, 10\] V; +∞ gives `u_max`, −∞ `u_min`);
/// a NaN `u` holds the previous voltage. The tanks start in equilibrium at
/// [`initial_level_cm`] with the valve cycle's first opening (the upper level clamped to `H`
/// when that level is out of reach). Past the end of its cycle the valve holds its last
/// opening. Measurements are always finite.
///
/// [`u_min_v`]: TanksConfig::u_min_v
/// [`u_max_v`]: TanksConfig::u_max_v
/// [`initial_level_cm`]: TanksConfig::initial_level_cm
///
/// ```
/// use mmnarx::plants::{Plant, tanks::{Tanks, TanksConfig, ValveCycle}};
/// let mut t = Tanks::new(TanksConfig::default(), ValveCycle::test_cycle(1.0)?, 1)?;
/// let mut y = [0.0; 3];
/// t.initial(&mut y)?;
/// for _ in 0..50 {
///     t.step(6.0, &mut y)?;
/// }
/// assert!(y.iter().all(|v| v.is_finite()));
/// assert!(y[0] > 8.0); // more than the 5.1 V of the initial equilibrium: the level rises
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Tanks {
    config: TanksConfig,
    valve: ValveCycle,
    names: Vec<String>,
    rng: Xoshiro256PlusPlus,
    k: usize,
    /// Pump flow `q_p` \[cm³/s\].
    pump: f64,
    /// Upper level `h_1` \[cm\].
    upper: f64,
    /// Lower level `h_2` \[cm\].
    lower: f64,
    /// Last admissible voltage \[V\].
    u_prev: f64,
}

impl Tanks {
    /// Tanks with the valve driven by `valve`, measurement noise seeded by `seed` (when
    /// `config.noise`). Fails when `config` does not [`validate`](TanksConfig::validate).
    ///
    /// ```
    /// use mmnarx::plants::tanks::{Tanks, TanksConfig, ValveCycle};
    /// let t = Tanks::new(TanksConfig::default(), ValveCycle::from_samples(vec![1.0])?, 3)?;
    /// assert_eq!(t.u_range(), (0.0, 10.0));
    /// assert_eq!(t.true_levels().1, 8.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(config: TanksConfig, valve: ValveCycle, seed: u64) -> Result<Self, TanksError> {
        config.validate()?;
        let g = config.gravity_cm_s2;
        let v = valve.opening(0).clamp(0.0, 1.0);
        let lower = config.initial_level_cm;
        let flow = v * torricelli(config.lower_outlet_area_cm2, g, lower);
        let upper = (flow / (config.upper_outlet_area_cm2 * (2.0 * g).sqrt()))
            .powi(2)
            .min(config.height_cm);
        let u = config.pump_dead_voltage_v + flow / config.pump_gain_cm3_per_s_v;
        Ok(Self {
            names: SIGNALS.iter().map(|s| (*s).to_owned()).collect(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            k: 0,
            pump: flow,
            upper,
            lower,
            u_prev: u.clamp(config.u_min_v, config.u_max_v),
            config,
            valve,
        })
    }

    /// The admissible voltage range `(u_min, u_max)` \[V\] that `step` clamps to.
    ///
    /// ```
    /// use mmnarx::plants::tanks::{Tanks, TanksConfig, ValveCycle};
    /// let t = Tanks::new(TanksConfig::default(), ValveCycle::test_cycle(1.0)?, 0)?;
    /// assert_eq!(t.u_range(), (0.0, 10.0));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn u_range(&self) -> (f64, f64) {
        (self.config.u_min_v, self.config.u_max_v)
    }

    /// The sampling period \[s\].
    ///
    /// ```
    /// use mmnarx::plants::tanks::{Tanks, TanksConfig, ValveCycle};
    /// let t = Tanks::new(TanksConfig::default(), ValveCycle::test_cycle(1.0)?, 0)?;
    /// assert_eq!(t.sampling_period(), 1.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sampling_period(&self) -> f64 {
        self.config.sampling_period_s
    }

    /// The noise-free levels `(h_1, h_2)` \[cm\] (upper, lower) at the current sample.
    ///
    /// ```
    /// use mmnarx::plants::{Plant, tanks::{Tanks, TanksConfig, ValveCycle}};
    /// let mut t = Tanks::new(TanksConfig::default(), ValveCycle::test_cycle(1.0)?, 0)?;
    /// for _ in 0..600 {
    ///     t.step(10.0, &mut [0.0; 3])?; // the pump at full voltage: the upper tank overflows
    /// }
    /// assert_eq!(t.true_levels().0, 25.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn true_levels(&self) -> (f64, f64) {
        (self.upper, self.lower)
    }

    /// The configuration.
    ///
    /// ```
    /// use mmnarx::plants::tanks::{Tanks, TanksConfig, ValveCycle};
    /// let t = Tanks::new(TanksConfig::default(), ValveCycle::test_cycle(1.0)?, 0)?;
    /// assert_eq!(t.config().height_cm, 25.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn config(&self) -> &TanksConfig {
        &self.config
    }

    fn check_slice(&self, out: &[f64]) -> Result<(), PlantError> {
        if out.len() != SIGNALS.len() {
            return Err(PlantError::Failed {
                step: self.k,
                message: format!(
                    "measurement slice has {} entries, the tanks have {} signals",
                    out.len(),
                    SIGNALS.len()
                ),
            });
        }
        Ok(())
    }

    fn measure(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
        self.check_slice(out)?;
        let v = self.valve.opening(self.k).clamp(0.0, 1.0);
        let truth = [self.lower, self.upper, v];
        for ((o, t), s) in out.iter_mut().zip(truth).zip(self.config.noise_std) {
            *o = if self.config.noise {
                t + s * gaussian(&mut self.rng)
            } else {
                t
            };
        }
        Ok(())
    }

    /// `(dh_1/dt, dh_2/dt)` for the pump flow `pump`, the valve `v` and the levels clamped to
    /// \[0, H\].
    fn level_rates(&self, pump: f64, v: f64, upper: f64, lower: f64) -> (f64, f64) {
        let c = &self.config;
        let (g, full) = (c.gravity_cm_s2, c.height_cm);
        let q1 = torricelli(c.upper_outlet_area_cm2, g, upper.min(full));
        let q2 = v * torricelli(c.lower_outlet_area_cm2, g, lower.min(full));
        ((pump - q1) / c.upper_area_cm2, (q1 - q2) / c.lower_area_cm2)
    }
}

impl Plant for Tanks {
    fn signal_names(&self) -> &[String] {
        &self.names
    }

    fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
        self.measure(out)
    }

    fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
        self.check_slice(out)?;
        let c = &self.config;
        let u = if u.is_nan() {
            self.u_prev
        } else {
            u.clamp(c.u_min_v, c.u_max_v)
        };
        self.u_prev = u;
        let target = pump_flow(c, u);
        let v = self.valve.opening(self.k).clamp(0.0, 1.0);
        let h = c.sampling_period_s / c.substeps as f64;
        let (tau, full) = (c.pump_time_constant_s, c.height_cm);
        for _ in 0..c.substeps {
            // q_p(s) = target + (q_p(0) − target) e^(−s/τ_p) at the stage times s = 0, h/2, h
            let start = self.pump - target;
            let pump = |s: f64| target + start * (-s / tau).exp();
            let (h1, h2) = (self.upper, self.lower);
            let k1 = self.level_rates(pump(0.0), v, h1, h2);
            let k2 = self.level_rates(pump(0.5 * h), v, h1 + 0.5 * h * k1.0, h2 + 0.5 * h * k1.1);
            let k3 = self.level_rates(pump(0.5 * h), v, h1 + 0.5 * h * k2.0, h2 + 0.5 * h * k2.1);
            let k4 = self.level_rates(pump(h), v, h1 + h * k3.0, h2 + h * k3.1);
            let next = |x: f64, a: f64, b: f64, c: f64, d: f64| {
                let x = x + h / 6.0 * (a + 2.0 * b + 2.0 * c + d);
                if x.is_finite() {
                    x.clamp(0.0, full)
                } else {
                    0.0
                }
            };
            self.upper = next(h1, k1.0, k2.0, k3.0, k4.0);
            self.lower = next(h2, k1.1, k2.1, k3.1, k4.1);
            self.pump = pump(h);
        }
        self.k += 1;
        self.measure(out)
    }
}

/// An open-loop identification experiment of `samples` rows (of 1 s by default) on a random
/// [`ValveCycle`] (seeded by `seed`): a multi-level pump voltage, each level uniform in the
/// admissible range and held for 2–120 s (from below the pump's lag to several times the
/// tanks' time constants, so that both the fast response and the steady levels are seen), over
/// a random valve opening in [`VALVE_RANGE`]. Columns `u, level, upper, valve`; row `k` holds
/// the measurements at `k` and the `u(k)` applied after them.
///
/// ```
/// use mmnarx::plants::tanks::{identification_data, TanksConfig};
/// let d = identification_data(&TanksConfig::default(), 1, 500)?;
/// assert_eq!(d.names(), ["u", "level", "upper", "valve"]);
/// assert_eq!(d.len(), 500);
/// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
/// ```
pub fn identification_data(
    config: &TanksConfig,
    seed: u64,
    samples: usize,
) -> Result<Dataset, TanksError> {
    let ts = config.sampling_period_s;
    let valve = ValveCycle::new(splitmix(seed ^ 0x7A1E_0C1C), samples, ts)?;
    let mut tanks = Tanks::new(config.clone(), valve, splitmix(seed ^ 0x0B5E_47ED))?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(seed ^ 0x9E7E_1500));
    let in_samples = |s: f64| ((s / ts).round() as usize).max(1);
    let (shortest, longest) = (in_samples(2.0), in_samples(120.0));
    let mut columns = vec![Vec::with_capacity(samples); 1 + SIGNALS.len()];
    let mut y = [0.0; SIGNALS.len()];
    let plant = |e: PlantError| DataError::Invalid(e.to_string());
    tanks.initial(&mut y).map_err(plant)?;
    let (mut u, mut hold) = (0.0, 0usize);
    for _ in 0..samples {
        if hold == 0 {
            u = rng.random_range(config.u_min_v..=config.u_max_v);
            hold = rng.random_range(shortest..=longest);
        }
        hold -= 1;
        columns[0].push(u);
        for (col, v) in columns[1..].iter_mut().zip(y) {
            col.push(v);
        }
        tanks.step(u, &mut y).map_err(plant)?;
    }
    let names = std::iter::once("u")
        .chain(SIGNALS)
        .map(str::to_owned)
        .collect();
    Ok(Dataset::new(format!("tanks(seed {seed})"), names, columns)?)
}

impl Metadata {
    /// The metadata of the tanks' identification data generated with `seed`.
    ///
    /// ```
    /// use mmnarx::plants::metadata::Metadata;
    /// let m = Metadata::tanks(1);
    /// assert_eq!((m.output.as_str(), m.control.as_str(), m.schedule.as_str()), ("level", "u", "level"));
    /// assert_eq!((m.u_range, m.reference_samples), ([0.0, 10.0], 2000));
    /// ```
    pub fn tanks(seed: u64) -> Self {
        Self::tanks_config("default", &TanksConfig::default(), seed)
    }

    fn tanks_config(variant: &str, c: &TanksConfig, seed: u64) -> Self {
        Self {
            plant: "tanks".to_owned(),
            variant: variant.to_owned(),
            columns: vec![
                Column::new("u", Role::Control, "V", "pump voltage"),
                Column::new("level", Role::Output, "cm", "lower tank level"),
                Column::new(
                    "upper",
                    Role::Input,
                    "cm",
                    "upper tank level (a state driven by u, not an exogenous input)",
                ),
                Column::new(
                    "valve",
                    Role::Input,
                    "-",
                    "lower tank outlet valve opening (measured disturbance)",
                ),
            ],
            output: "level".to_owned(),
            control: "u".to_owned(),
            schedule: "level".to_owned(),
            u_range: [c.u_min_v, c.u_max_v],
            sampling_period_s: c.sampling_period_s,
            delay_samples: [0, 0],
            zones: LEVEL_ZONES.to_vec(),
            seed,
            train_samples: TRAIN_SAMPLES,
            test_samples: TEST_SAMPLES,
            reference_samples: test_reference(c.sampling_period_s).map_or(0, |r| r.len()),
        }
    }
}

/// Writes the tanks' identification data into `dir`: [`generate_variant`] with `"default"`.
///
/// ```
/// use mmnarx::plants::tanks::generate;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-tanks-generate-{}", std::process::id()));
/// let meta = generate(&dir, 1)?;
/// assert_eq!((meta.plant.as_str(), meta.variant.as_str()), ("tanks", "default"));
/// let written = std::fs::read_to_string(dir.join("meta.json")).unwrap();
/// assert_eq!(serde_json::from_str::<mmnarx::plants::metadata::Metadata>(&written).unwrap(), meta);
/// std::fs::remove_dir_all(&dir).unwrap();
/// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
/// ```
pub fn generate(dir: &Path, seed: u64) -> Result<Metadata, TanksError> {
    generate_variant(dir, "default", seed)
}

/// Writes `train.csv` ([`TRAIN_SAMPLES`] rows of [`identification_data`], `seed`), `test.csv`
/// ([`TEST_SAMPLES`] rows, `seed + 1`), `reference.csv` ([`test_reference`], the set-points of
/// the test cycle of the built-in plant) and `meta.json` ([`Metadata::tanks`]) of the
/// variant `variant` (one of [`VARIANTS`]) into `dir` (created if missing), and returns the
/// metadata.
///
/// ```
/// use mmnarx::plants::tanks::generate_variant;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-tanks-variant-{}", std::process::id()));
/// let meta = generate_variant(&dir, "default", 1)?;
/// assert_eq!(meta.reference_samples, 2000);
/// let written = std::fs::read_to_string(dir.join("meta.json")).unwrap();
/// assert_eq!(serde_json::from_str::<mmnarx::plants::metadata::Metadata>(&written).unwrap(), meta);
/// std::fs::remove_dir_all(&dir).unwrap();
/// # Ok::<(), mmnarx::plants::tanks::TanksError>(())
/// ```
pub fn generate_variant(dir: &Path, variant: &str, seed: u64) -> Result<Metadata, TanksError> {
    let config = TanksConfig::variant(variant)?;
    let train = identification_data(&config, seed, TRAIN_SAMPLES)?;
    let test = identification_data(&config, seed.wrapping_add(1), TEST_SAMPLES)?;
    let reference = test_reference(config.sampling_period_s)?;
    let meta = Metadata::tanks_config(variant, &config, seed);
    write_data_set(dir, &train, &test, reference, &meta)?;
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> TanksConfig {
        TanksConfig {
            noise: false,
            ..TanksConfig::default()
        }
    }

    /// Runs `u` on quiet tanks with a constant valve opening; returns the true levels after
    /// each step.
    fn run(config: &TanksConfig, valve: f64, u: &[f64]) -> Vec<(f64, f64)> {
        let valve = ValveCycle::from_samples(vec![valve]).unwrap();
        let mut t = Tanks::new(config.clone(), valve, 1).unwrap();
        let mut y = [0.0; 3];
        t.initial(&mut y).unwrap();
        u.iter()
            .map(|&uk| {
                t.step(uk, &mut y).unwrap();
                t.true_levels()
            })
            .collect()
    }

    #[test]
    fn steady_levels_balance_the_flows_by_hand() {
        let c = quiet();
        // q = 3.3 (u − 0.5) cm³/s through both orifices: h = (q / (a √(2 · 981)))²
        let root = (2.0_f64 * 981.0).sqrt();
        for (u, v) in [(2.0, 1.0), (4.0, 0.8), (6.0, 1.0), (5.0, 0.6), (8.0, 0.9)] {
            let q = 3.3 * (u - 0.5);
            let h1 = (q / (0.13 * root)).powi(2);
            let h2 = (q / (v * 0.15 * root)).powi(2);
            assert!(h1 < 25.0 && h2 < 25.0, "below overflow: {h1} {h2}");
            let last = *run(&c, v, &vec![u; 3000]).last().unwrap();
            assert!(
                (last.0 - h1).abs() < 1e-6 * h1,
                "u {u} v {v}: {last:?} vs {h1}"
            );
            assert!(
                (last.1 - h2).abs() < 1e-6 * h2,
                "u {u} v {v}: {last:?} vs {h2}"
            );
            assert_eq!(steady_levels(&c, u, v), (h1, h2));
        }
        // the upper tank overflows: its outflow is that of a full tank, 0.13 √(2 · 981 · 25)
        let q1 = 0.13 * (2.0_f64 * 981.0 * 25.0).sqrt();
        let h2 = (q1 / (0.15 * root)).powi(2);
        let last = *run(&c, 1.0, &vec![10.0; 3000]).last().unwrap();
        assert_eq!(last.0, 25.0);
        assert!((last.1 - h2).abs() < 1e-6 * h2, "{last:?} vs {h2}");
        assert!((h2 - 18.78).abs() < 0.01);
        // both overflow with the valve at 0.6; below the dead zone both drain empty
        assert_eq!(
            *run(&c, 0.6, &vec![10.0; 3000]).last().unwrap(),
            (25.0, 25.0)
        );
        assert_eq!(*run(&c, 1.0, &vec![0.4; 3000]).last().unwrap(), (0.0, 0.0));
    }

    #[test]
    fn tanks_start_in_equilibrium_at_the_initial_level() {
        let c = quiet();
        for v in [0.6, 0.8, 1.0] {
            // the voltage that holds 8 cm: 0.5 + v 0.15 √(2 · 981 · 8) / 3.3
            let u = 0.5 + v * 0.15 * (2.0_f64 * 981.0 * 8.0).sqrt() / 3.3;
            let levels = run(&c, v, &vec![u; 200]);
            assert!(levels.iter().all(|h| (h.1 - 8.0).abs() < 1e-9), "v {v}");
            // NaN holds that voltage
            assert_eq!(run(&c, v, &[f64::NAN; 50]), run(&c, v, &[u; 50]));
        }
    }

    #[test]
    fn levels_stay_within_the_tanks_for_any_control_and_valve() {
        let us = [
            0.0,
            10.0,
            -1e9,
            1e9,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            3.0,
            9.9,
        ];
        for v in [-1.0, 0.0, 0.3, 0.6, 1.0, 2.0] {
            let valve = ValveCycle::from_samples(vec![v]).unwrap();
            let mut t = Tanks::new(TanksConfig::default(), valve, 1).unwrap();
            let mut y = [0.0; 3];
            t.initial(&mut y).unwrap();
            for k in 0..3000 {
                t.step(us[(k / 97) % us.len()], &mut y).unwrap();
                let (h1, h2) = t.true_levels();
                assert!((0.0..=25.0).contains(&h1) && (0.0..=25.0).contains(&h2));
                assert!(y.iter().all(|m| m.is_finite()), "{v} {k}: {y:?}");
            }
        }
    }

    #[test]
    fn the_level_lags_the_pump_by_three_first_order_stages() {
        let c = quiet();
        let u0 = 0.5 + 0.8 * 0.15 * (2.0_f64 * 981.0 * 8.0).sqrt() / 3.3;
        let mut u = vec![u0; 10];
        u.extend(vec![u0 + 2.0; 60]);
        let h = run(&c, 0.8, &u);
        // levels after the step u(10), that is at k = 11, 12, ...: h[10], h[11], ...
        let upper = h[10].0 - h[9].0;
        let lower = h[10].1 - h[9].1;
        assert!(upper > 0.0 && upper < 0.2, "{upper}");
        // third order in T_s: below a fifth of the level sensor's noise
        assert!(lower > 0.0 && lower < 0.01, "{lower}");
        assert!(h[11].1 - h[10].1 > lower && h[12].1 - h[11].1 > h[11].1 - h[10].1);
        assert!(h[15].1 - h[9].1 > 0.05, "visible within a few samples");
        assert!(h[69].1 - h[9].1 > 3.0);
    }

    #[test]
    fn test_cycle_setpoints_are_reachable_at_every_valve_opening() {
        let c = quiet();
        let r = test_reference(1.0).unwrap();
        let valve = ValveCycle::test_cycle(1.0).unwrap();
        assert_eq!((r.len(), valve.len()), (2000, 2000));
        let root = (2.0 * c.gravity_cm_s2).sqrt();
        for (k, &level) in r.iter().enumerate() {
            let v = valve.opening(k);
            assert!((VALVE_RANGE[0]..=VALVE_RANGE[1]).contains(&v));
            // the steady voltage and upper level for this set-point, by the flow balance
            let q = v * c.lower_outlet_area_cm2 * root * level.sqrt();
            let u = c.pump_dead_voltage_v + q / c.pump_gain_cm3_per_s_v;
            let h1 = (q / (c.upper_outlet_area_cm2 * root)).powi(2);
            assert!(
                u < 0.9 * c.u_max_v && h1 < 0.85 * c.height_cm,
                "k {k}: {u} V, {h1} cm"
            );
        }
        // the valve moves inside set-point holds only
        for s in TEST_SETPOINTS {
            let k = s.0 as usize;
            if k > 0 {
                assert_eq!(valve.opening(k), valve.opening(k - 1), "at {k}");
            }
        }
        assert_eq!(r[0], c.initial_level_cm);
    }

    #[test]
    fn identification_data_covers_the_level_zones() {
        let c = TanksConfig::default();
        let d = identification_data(&c, 3, TRAIN_SAMPLES).unwrap();
        let level = d.column("level").unwrap();
        let zones = [f64::NEG_INFINITY, 4.0, 9.0, 16.0, f64::INFINITY];
        assert_eq!(zones[1..4], LEVEL_ZONES);
        for w in zones.windows(2) {
            let n = level.iter().filter(|h| (w[0]..w[1]).contains(*h)).count();
            assert!(n >= TRAIN_SAMPLES / 10, "zone {w:?}: {n} samples");
        }
        let full = level.iter().filter(|&&h| h > 24.8).count();
        assert!(full < TRAIN_SAMPLES / 5, "overflowing {full} samples");
        assert!(
            d.column("u")
                .unwrap()
                .iter()
                .all(|u| (0.0..=10.0).contains(u))
        );
        let valve = d.column("valve").unwrap();
        assert!(valve.iter().all(|v| (0.59..=1.01).contains(v)));
        assert_eq!(d, identification_data(&c, 3, TRAIN_SAMPLES).unwrap());
        assert_ne!(d.rows(0..100), identification_data(&c, 4, 100).unwrap());
    }

    #[test]
    fn generate_writes_train_test_reference_and_metadata() {
        let dir = std::env::temp_dir().join(format!("mmnarx-tanks-{}", std::process::id()));
        let meta = generate(&dir, 5).unwrap();
        let load = |f: &str| Dataset::load(&dir.join(f)).unwrap();
        let (train, test, reference) = (load("train.csv"), load("test.csv"), load("reference.csv"));
        assert_eq!((train.len(), test.len()), (TRAIN_SAMPLES, TEST_SAMPLES));
        assert_eq!((reference.len(), meta.reference_samples), (2000, 2000));
        assert_eq!(reference.column("r").unwrap(), test_reference(1.0).unwrap());
        let back: Metadata =
            serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
        assert_eq!(back, meta);
        let names: Vec<&str> = meta.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(train.names(), names.as_slice());
        assert_eq!(
            (meta.plant.as_str(), meta.variant.as_str()),
            ("tanks", "default")
        );
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(
            generate_variant(&dir, "wet", 5),
            Err(TanksError::UnknownVariant { .. })
        ));
    }

    #[test]
    fn bad_configuration_cycles_and_slices_are_typed_errors() {
        let valve = ValveCycle::from_samples(vec![1.0]).unwrap();
        for bad in [
            TanksConfig {
                substeps: 0,
                ..TanksConfig::default()
            },
            TanksConfig {
                initial_level_cm: 30.0,
                ..TanksConfig::default()
            },
            TanksConfig {
                upper_outlet_area_cm2: f64::NAN,
                ..TanksConfig::default()
            },
            TanksConfig {
                u_min_v: 5.0,
                u_max_v: 5.0,
                ..TanksConfig::default()
            },
        ] {
            assert!(matches!(
                Tanks::new(bad, valve.clone(), 0),
                Err(TanksError::Parameter { .. })
            ));
        }
        assert!(matches!(
            ValveCycle::from_samples(vec![]),
            Err(TanksError::EmptyValveCycle)
        ));
        assert!(matches!(
            ValveCycle::from_samples(vec![1.0, f64::INFINITY]),
            Err(TanksError::NonFiniteValve { index: 1, .. })
        ));
        assert!(test_reference(0.0).is_err() && ValveCycle::test_cycle(f64::NAN).is_err());
        let mut t = Tanks::new(TanksConfig::default(), valve, 0).unwrap();
        assert!(matches!(
            t.step(5.0, &mut [0.0; 5]),
            Err(PlantError::Failed { step: 0, .. })
        ));
    }
}
