//! A mean-value spark-ignition engine for air-to-fuel-ratio control: the paper's application
//! (§5), with the fuel injection pulse width `u` \[ms\] as the control, the measured (UEGO sensor)
//! lambda as the output and the brake torque as the scheduling variable.
//!
//! # Model
//! Continuous-time mean-value engine model after Hendricks & Sorenson, *Mean value modelling of
//! spark ignition engines* (SAE 900616, 1990) and Guzzella & Onder, *Introduction to Modeling and
//! Control of Internal Combustion Engine Systems* (2nd ed., Springer 2010, ch. 2), with the
//! x–τ wall-wetting model of Aquino, *Transient A/F control characteristics of the 5 liter
//! central fuel injection engine* (SAE 810494, 1981). Units: `p` in Pa inside the equations,
//! kPa at the interface; `n` in rpm.
//!
//! * Throttle (compressible isentropic orifice, Guzzella & Onder eq. 2.10–2.12):
//!   `ṁ_th = c_d A(α) p_a / √(R T_a) · Ψ(p_m / p_a)`, `A(α) = A_leak + (π D²/4)(1 − cos α)`,
//!   `Ψ = √κ (2/(κ+1))^((κ+1)/(2(κ−1)))` when choked (`p_r < (2/(κ+1))^(κ/(κ−1))`), else
//!   `Ψ = p_r^(1/κ) √(2κ/(κ−1) (1 − p_r^((κ−1)/κ)))`; above `p_r = 0.98` Ψ is the straight line
//!   to `Ψ(1) = 0` (Guzzella & Onder's regularisation of the infinite slope at `p_r = 1`; it also
//!   gives a small back flow for `p_r > 1`).
//! * Manifold, isothermal filling and emptying: `dp_m/dt = R T_m / V_m · (ṁ_th − ṁ_cyl)`.
//! * Speed-density air charge: `ṁ_cyl = η_vol(p_m, n) p_m V_d n / (120 R T_m)` with
//!   `η_vol = η_n(n) η_p(p_m)`, `η_p = (r_c − (p_e/p_m)^(1/κ)) / (r_c − 1)` (residual-gas
//!   expansion, Guzzella & Onder eq. 2.19; clamped to \[0, 1\]) and
//!   `η_n = η_pk − c_n ((n − n_pk)/1000)²`.
//! * Injectors: `ṁ_fi = k_inj max(u − u_dead, 0) · z n / 120` (z cylinders, one injection per
//!   cylinder per cycle).
//! * Wall wetting (Aquino): `dm_f/dt = x ṁ_fi − m_f/τ`, `ṁ_fc = (1 − x) ṁ_fi + m_f/τ`, with
//!   `x = x_0 + x_p p_m/p_a − x_n n/1000` (clamped to \[0.05, 0.8\]) and
//!   `τ = τ_0 + τ_p p_m/p_a + τ_n 1000/n`: more film and slower evaporation at high load and
//!   low speed.
//! * Cylinder lambda `λ_c = ṁ_cyl / (14.7 ṁ_fc)`, capped at `λ_cap = 5` (no fuel: `λ_c = 5`).
//! * Exhaust transport delay `t_d = θ_d / (6 n) + t_gas + t_pipe 1000 / n` (the crank angle θ_d
//!   from combustion to the exhaust port, 360°, plus gas transport to the sensor, 8 ms, plus
//!   the transport along an exhaust pipe whose gas velocity is proportional to speed, `t_pipe`
//!   at 1000 rpm, 0 by default) realised as an integer delay `d = round(t_d / T_s)` samples:
//!   by default 4 samples from 800 to 968 rpm, 3 up to 1429, 2 up to 2727, 1 above (the
//!   boundaries are where `t_d / T_s` ends in .5: `n = 60 / (0.02 d + 0.002)` rpm, away from
//!   round speeds).
//! * UEGO sensor, first order, `τ_s dλ_s/dt = λ_e − λ_s` with `τ_s = 0.1 s`.
//! * Brake torque: `T_b = η_i η_λ(λ_c) H_l m_air / (14.7 · 4π) − (p_e − p_m) V_d/(4π) −
//!   fmep(n) V_d/(4π)`, with `m_air = ṁ_cyl 120/n` the air per cycle, `η_λ = 1 − c_λ (λ − 0.9)²`
//!   (clamped to \[0, 1\], peaking slightly rich), pumping work and Heywood-style friction
//!   `fmep = f_0 + f_1 N + f_2 N²` bar, `N = n/1000`. Range: about −35 N·m (closed throttle at
//!   4500 rpm, engine braking) to 192 N·m (wide-open throttle at 3000 rpm).
//!
//! Speed and throttle are exogenous (a [`DriveCycle`]): speed is an input, as on a dynamometer
//! in speed control, not simulated from torque.
//!
//! # Variants
//! [`EngineConfig::variant`] gives the named parameter sets of [`VARIANTS`]: `default` (the
//! 2.0 l four-cylinder above), `small`, `large`, `slow-sensor` and `wet`, each described there.
//! They share these equations and differ only in their parameters.
//!
//! # Discretisation
//! Sampling period `T_s = 20 ms`. Over each sample `u`, throttle and speed are held. The
//! manifold pressure takes 10 semi-implicit (linearised backward) Euler substeps
//! `p ← p + h f(p) / (1 − h f'(p))` (the throttle flow near `p_r = 1` makes it stiff, with time
//! constants below 1 ms at wide-open throttle); the film, linear for frozen `x`, `τ`, is solved
//! exactly per substep; the sensor is solved exactly for the delayed lambda held over the sample.
//! `step(u(k))` returns the measurements at `k + 1`; a change of `u` at `k` first shows in the
//! measured lambda at `k + 1 + d`.

use std::collections::VecDeque;
use std::f64::consts::PI;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::drive_cycle::{DriveCycle, DriveCycleError};
pub use super::metadata::{Column, Metadata, Role};
use super::metadata::{WriteError, write_data_set};
use super::{Plant, PlantError, gaussian, splitmix};
use crate::identify::data::{DataError, Dataset};

/// Names of the measured signals, in the order of every measurement slice.
pub const SIGNALS: [&str; 5] = ["lambda", "torque", "map", "speed", "throttle"];
/// Samples in the training set written by [`generate`] (600 s at 20 ms).
pub const TRAIN_SAMPLES: usize = 30_000;
/// Samples in the test set written by [`generate`] (200 s at 20 ms).
pub const TEST_SAMPLES: usize = 10_000;
/// Suggested torque zone boundaries \[N·m\] for the schedule: the paper's Table 2 values
/// \[30 60 120 150 180\] scaled by 5/6 to this engine's range on the identification cycle
/// (−5 to 172 N·m from the 1st to the 99th percentile; every zone holds at least 10 % of a
/// training set).
pub const TORQUE_ZONES: [f64; 5] = [25.0, 50.0, 100.0, 125.0, 150.0];

const MAP: usize = 2;
const SPEED: usize = 3;

/// Why an engine, its data or its files could not be made.
#[derive(Debug, Error)]
pub enum EngineError {
    /// A configuration parameter is out of its admissible range.
    #[error("engine parameter {name} = {}: must be {requirement}", crate::text::Short(*.value))]
    Parameter {
        /// The [`EngineConfig`] field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The drive cycle could not be built.
    #[error(transparent)]
    Cycle(#[from] DriveCycleError),
    /// The data could not be assembled or written.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The files could not be written.
    #[error(transparent)]
    Files(#[from] WriteError),
    /// [`EngineConfig::variant`] was asked for a name it does not know.
    #[error("unknown engine variant '{name}' (known variants: {known})")]
    UnknownVariant {
        /// The name asked for.
        name: String,
        /// The names of [`VARIANTS`], comma-separated.
        known: String,
    },
}

/// Every parameter of the engine model (module docs give the equations). Defaults: a 2.0 l
/// four-cylinder naturally aspirated engine, values in the ranges of Hendricks & Sorenson (1990)
/// and Guzzella & Onder (2010).
///
/// ```
/// use mmnarx::plants::engine::EngineConfig;
/// let c = EngineConfig { noise: false, ..EngineConfig::default() };
/// assert!(c.validate().is_ok());
/// assert!(EngineConfig { u_max_ms: 0.1, ..c }.validate().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EngineConfig {
    /// Sampling period `T_s` \[s\]: 0.02.
    pub sampling_period_s: f64,
    /// Integration substeps per sample: 10 (h = 2 ms).
    pub substeps: usize,
    /// Gas constant of air `R` \[J/(kg K)\]: 287.
    pub gas_constant: f64,
    /// Ratio of specific heats `κ`: 1.4.
    pub heat_capacity_ratio: f64,
    /// Ambient pressure `p_a` \[kPa\] upstream of the throttle: 101.325.
    pub ambient_pressure_kpa: f64,
    /// Ambient temperature `T_a` \[K\] upstream of the throttle: 298.
    pub ambient_temperature_k: f64,
    /// Intake manifold temperature `T_m` \[K\]: 300.
    pub manifold_temperature_k: f64,
    /// Intake manifold volume `V_m` \[m³\]: 3.0e-3.
    pub manifold_volume_m3: f64,
    /// Displacement `V_d` \[m³\]: 2.0e-3.
    pub displacement_m3: f64,
    /// Number of cylinders `z`: 4.
    pub cylinders: u32,
    /// Compression ratio `r_c`: 10.
    pub compression_ratio: f64,
    /// Exhaust manifold pressure `p_e` \[kPa\]: 105.
    pub exhaust_pressure_kpa: f64,
    /// Throttle bore diameter `D` \[m\]: 0.055.
    pub throttle_diameter_m: f64,
    /// Throttle discharge coefficient `c_d`: 0.8.
    pub throttle_discharge_coefficient: f64,
    /// Throttle leakage area at 0° `A_leak` \[m²\]: 5e-6.
    pub throttle_leak_area_m2: f64,
    /// Pressure ratio above which Ψ is linearised to 0 at `p_r = 1`: 0.98.
    pub psi_linear_above: f64,
    /// Peak speed factor of the volumetric efficiency `η_pk`: 0.90.
    pub vol_eff_peak: f64,
    /// Speed of the volumetric-efficiency peak `n_pk` \[rpm\]: 4000.
    pub vol_eff_peak_speed_rpm: f64,
    /// Drop of the speed factor per (1000 rpm)² away from the peak `c_n`: 0.009.
    pub vol_eff_speed_drop: f64,
    /// Injector gain `k_inj` \[mg/ms\]: 2.5 (a 200 cm³/min gasoline injector).
    pub injector_gain_mg_per_ms: f64,
    /// Injector dead time `u_dead` \[ms\]: 0.8.
    pub injector_dead_time_ms: f64,
    /// Smallest admissible pulse width \[ms\]: 0.5 (below the dead time: fuel cut).
    pub u_min_ms: f64,
    /// Largest admissible pulse width \[ms\]: 20 (shorter than a cycle up to 6000 rpm).
    pub u_max_ms: f64,
    /// Stoichiometric air-to-fuel ratio: 14.7.
    pub stoich_afr: f64,
    /// Film fraction at zero load and speed `x_0`: 0.10.
    pub film_x_base: f64,
    /// Film fraction increase per unit `p_m/p_a` `x_p`: 0.20.
    pub film_x_load: f64,
    /// Film fraction decrease per 1000 rpm `x_n`: 0.02.
    pub film_x_speed: f64,
    /// Evaporation time constant base `τ_0` \[s\]: 0.05.
    pub film_tau_base_s: f64,
    /// Evaporation time constant increase per unit `p_m/p_a` `τ_p` \[s\]: 0.15.
    pub film_tau_load_s: f64,
    /// Evaporation time constant term `τ_n` \[s\] multiplying 1000/n: 0.1.
    pub film_tau_speed_s: f64,
    /// Cap on the cylinder lambda `λ_cap` (lean misfire / fuel cut): 5.
    pub lambda_cap: f64,
    /// Crank angle from combustion to the exhaust port `θ_d` \[deg\]: 360.
    pub exhaust_delay_crank_deg: f64,
    /// Gas transport time from the exhaust port to the sensor `t_gas` \[s\]: 0.008.
    pub gas_transport_s: f64,
    /// Transport time along the exhaust pipe at 1000 rpm `t_pipe` \[s\], scaled by 1000/n (the
    /// gas velocity is proportional to speed): 0 (the sensor sits at the exhaust port).
    #[serde(default)]
    pub exhaust_pipe_transport_s: f64,
    /// Lambda sensor time constant `τ_s` \[s\]: 0.1.
    pub sensor_time_constant_s: f64,
    /// Lower heating value of gasoline `H_l` \[J/kg\]: 43e6.
    pub fuel_lower_heating_value: f64,
    /// Indicated efficiency at the best lambda `η_i`: 0.44.
    pub indicated_efficiency: f64,
    /// Lambda of best torque: 0.9.
    pub lambda_best_torque: f64,
    /// Curvature of the lambda efficiency `c_λ`: 2.0 (η_λ(1) = 0.98, η_λ(1.3) = 0.68).
    pub lambda_efficiency_curvature: f64,
    /// Friction mean effective pressure coefficients `(f_0, f_1, f_2)` [bar, bar/krpm,
    /// bar/krpm²]: (0.5, 0.1, 0.02).
    pub fmep_bar: [f64; 3],
    /// Lowest speed \[rpm\]; the drive cycle's speed is clamped into \[min, max\]: 800.
    pub speed_min_rpm: f64,
    /// Highest speed \[rpm\]: 4500.
    pub speed_max_rpm: f64,
    /// Whether measurements carry Gaussian noise: true.
    pub noise: bool,
    /// Measurement noise standard deviations, in the order of [`SIGNALS`] (lambda, N·m, kPa,
    /// rpm, deg): (0.003, 1.0, 0.3, 5.0, 0.05).
    pub noise_std: [f64; 5],
    /// Relative volumetric-efficiency error of [`base_fuel_map`]'s calibration table at
    /// half load and 2500 rpm `e_0`: 0.02.
    pub map_error_offset: f64,
    /// Change of that error per unit `p_m/p_a` `e_p`: −0.06.
    pub map_error_load: f64,
    /// Change of that error per 2000 rpm `e_n`: 0.03.
    pub map_error_speed: f64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            sampling_period_s: 0.02,
            substeps: 10,
            gas_constant: 287.0,
            heat_capacity_ratio: 1.4,
            ambient_pressure_kpa: 101.325,
            ambient_temperature_k: 298.0,
            manifold_temperature_k: 300.0,
            manifold_volume_m3: 3.0e-3,
            displacement_m3: 2.0e-3,
            cylinders: 4,
            compression_ratio: 10.0,
            exhaust_pressure_kpa: 105.0,
            throttle_diameter_m: 0.055,
            throttle_discharge_coefficient: 0.8,
            throttle_leak_area_m2: 5.0e-6,
            psi_linear_above: 0.98,
            vol_eff_peak: 0.90,
            vol_eff_peak_speed_rpm: 4000.0,
            vol_eff_speed_drop: 0.009,
            injector_gain_mg_per_ms: 2.5,
            injector_dead_time_ms: 0.8,
            u_min_ms: 0.5,
            u_max_ms: 20.0,
            stoich_afr: 14.7,
            film_x_base: 0.10,
            film_x_load: 0.20,
            film_x_speed: 0.02,
            film_tau_base_s: 0.05,
            film_tau_load_s: 0.15,
            film_tau_speed_s: 0.1,
            lambda_cap: 5.0,
            exhaust_delay_crank_deg: 360.0,
            gas_transport_s: 0.008,
            exhaust_pipe_transport_s: 0.0,
            sensor_time_constant_s: 0.1,
            fuel_lower_heating_value: 43.0e6,
            indicated_efficiency: 0.44,
            lambda_best_torque: 0.9,
            lambda_efficiency_curvature: 2.0,
            fmep_bar: [0.5, 0.1, 0.02],
            speed_min_rpm: 800.0,
            speed_max_rpm: 4500.0,
            noise: true,
            noise_std: [0.003, 1.0, 0.3, 5.0, 0.05],
            map_error_offset: 0.02,
            map_error_load: -0.06,
            map_error_speed: 0.03,
        }
    }
}

/// Names accepted by [`EngineConfig::variant`], `default` first (that function's docs give
/// each one's parameters and why they are plausible).
pub const VARIANTS: [&str; 5] = ["default", "small", "large", "slow-sensor", "wet"];

impl EngineConfig {
    /// The named parameter set `name` of [`VARIANTS`]; each differs from [`Default`] only in
    /// the fields listed (all else as the default 2.0 l four-cylinder). The torque ranges given
    /// are the steady brake torque at lambda 1 from zero to full pedal
    /// ([`pedal_to_throttle`](super::drive_cycle::pedal_to_throttle)) over the drive cycles'
    /// 1000–4000 rpm; [`torque_zones`] scales the default's zones to each displacement.
    ///
    /// * `default`: the 2.0 l four-cylinder of [`Default`]; −2 to 176 N·m.
    /// * `small`: a 1.2 l three-cylinder (`displacement_m3` 1.2e-3, `cylinders` 3,
    ///   `compression_ratio` 10.5), with a compact manifold (`manifold_volume_m3` 1.5e-3,
    ///   1.25 V_d against the default's 1.5 V_d: a faster manifold), a throttle sized to the
    ///   displacement (bore ∝ √V_d: `throttle_diameter_m` 0.042, `throttle_leak_area_m2` 3e-6,
    ///   so the drive cycle's throttle angles give the default's loads), injectors sized to its
    ///   0.4 l cylinders (`injector_gain_mg_per_ms` 2.0, 160 cm³/min, the default's pulse
    ///   widths), small hot ports with a faster, thinner film (`film_x_base` 0.08,
    ///   `film_x_load` 0.15, `film_tau_base_s` 0.03, `film_tau_load_s` 0.10,
    ///   `film_tau_speed_s` 0.06), an exhaust manifold cast into the head (`gas_transport_s`
    ///   0.006), and its own calibration error (`map_error_offset` −0.015, `map_error_load`
    ///   0.05, `map_error_speed` −0.02: steady λ from 0.97 to 1.05); −2 to 105 N·m.
    /// * `large`: a 4.0 l V8 (`displacement_m3` 4.0e-3, `cylinders` 8), with long runners and a
    ///   large plenum (`manifold_volume_m3` 7.0e-3, 1.75 V_d: a slower manifold) tuned for
    ///   low-speed torque (`vol_eff_peak_speed_rpm` 3500, `vol_eff_speed_drop` 0.010), a
    ///   throttle sized to the displacement (`throttle_diameter_m` 0.078,
    ///   `throttle_leak_area_m2` 1e-5), larger, slower-opening injectors
    ///   (`injector_gain_mg_per_ms` 3.0, 240 cm³/min, `injector_dead_time_ms` 1.0), large
    ///   ports with more and slower film (`film_x_base` 0.14, `film_x_load` 0.26,
    ///   `film_tau_base_s` 0.08, `film_tau_load_s` 0.25, `film_tau_speed_s` 0.15), the friction
    ///   of eight cylinders and a bigger valve train (`fmep_bar` (0.6, 0.12, 0.02)), the sensor
    ///   behind each bank's collector (`gas_transport_s` 0.014), and its own calibration error
    ///   (`map_error_offset` 0.01, `map_error_load` −0.04, `map_error_speed` −0.03: steady λ from 0.95
    ///   to 1.04); −9 to 348 N·m.
    /// * `slow-sensor`: the default engine (and its calibration) with an aged UEGO mounted
    ///   farther downstream: `sensor_time_constant_s` 0.2 (twice the default's: a slow
    ///   response), `gas_transport_s` 0.020 (the default's 8 ms plus the 12 ms delayed response
    ///   of a clogged protection tube) and `exhaust_pipe_transport_s` 0.046 (about 0.55 m more
    ///   pipe at the 12 m/s of light load at 1000 rpm), so the delay is longer at every speed
    ///   and depends more on speed: 8 samples at 800 rpm, 6 at 1000, 5 at 1500, 4 at 2000, 3 at
    ///   2500 and 3000, 2 at 4000 (default: 4, 3, 2, 2, 2, 1, 1); torque as the default's.
    /// * `wet`: the default engine cold (about 10 °C intake air, `ambient_temperature_k` 283,
    ///   `manifold_temperature_k` 290), before its ports and valves are warm: heavy wall wetting
    ///   that evaporates slowly (`film_x_base` 0.20, `film_x_load` 0.30, `film_x_speed` 0.03,
    ///   `film_tau_base_s` 0.10, `film_tau_load_s` 0.30, `film_tau_speed_s` 0.25: at full load
    ///   and 1000 rpm x = 0.45 and τ = 0.63 s, against the default's 0.27 and 0.29 s) and cold
    ///   oil (`fmep_bar` (0.65, 0.13, 0.025)). Its fuel map is the warm calibration, which knows
    ///   the intake air temperature (speed density) but not the film; −6 to 177 N·m.
    ///
    /// ```
    /// use mmnarx::plants::engine::{EngineConfig, VARIANTS};
    /// assert_eq!(EngineConfig::variant("default")?, EngineConfig::default());
    /// let small = EngineConfig::variant("small")?;
    /// assert_eq!((small.cylinders, small.displacement_m3), (3, 1.2e-3));
    /// for name in VARIANTS {
    ///     assert!(EngineConfig::variant(name)?.validate().is_ok());
    /// }
    /// let err = EngineConfig::variant("diesel").unwrap_err().to_string();
    /// assert!(err.contains("unknown engine variant 'diesel'") && err.contains("slow-sensor"));
    /// # Ok::<(), mmnarx::plants::engine::EngineError>(())
    /// ```
    pub fn variant(name: &str) -> Result<Self, EngineError> {
        let default = Self::default();
        Ok(match name {
            "default" => default,
            "small" => Self {
                displacement_m3: 1.2e-3,
                cylinders: 3,
                compression_ratio: 10.5,
                manifold_volume_m3: 1.5e-3,
                throttle_diameter_m: 0.042,
                throttle_leak_area_m2: 3.0e-6,
                injector_gain_mg_per_ms: 2.0,
                film_x_base: 0.08,
                film_x_load: 0.15,
                film_tau_base_s: 0.03,
                film_tau_load_s: 0.10,
                film_tau_speed_s: 0.06,
                gas_transport_s: 0.006,
                map_error_offset: -0.015,
                map_error_load: 0.05,
                map_error_speed: -0.02,
                ..default
            },
            "large" => Self {
                displacement_m3: 4.0e-3,
                cylinders: 8,
                manifold_volume_m3: 7.0e-3,
                vol_eff_peak_speed_rpm: 3500.0,
                vol_eff_speed_drop: 0.010,
                throttle_diameter_m: 0.078,
                throttle_leak_area_m2: 1.0e-5,
                injector_gain_mg_per_ms: 3.0,
                injector_dead_time_ms: 1.0,
                film_x_base: 0.14,
                film_x_load: 0.26,
                film_tau_base_s: 0.08,
                film_tau_load_s: 0.25,
                film_tau_speed_s: 0.15,
                fmep_bar: [0.6, 0.12, 0.02],
                gas_transport_s: 0.014,
                map_error_offset: 0.01,
                map_error_load: -0.04,
                map_error_speed: -0.03,
                ..default
            },
            "slow-sensor" => Self {
                sensor_time_constant_s: 0.2,
                gas_transport_s: 0.020,
                exhaust_pipe_transport_s: 0.046,
                ..default
            },
            "wet" => Self {
                ambient_temperature_k: 283.0,
                manifold_temperature_k: 290.0,
                film_x_base: 0.20,
                film_x_load: 0.30,
                film_x_speed: 0.03,
                film_tau_base_s: 0.10,
                film_tau_load_s: 0.30,
                film_tau_speed_s: 0.25,
                fmep_bar: [0.65, 0.13, 0.025],
                ..default
            },
            _ => {
                return Err(EngineError::UnknownVariant {
                    name: name.to_owned(),
                    known: VARIANTS.join(", "),
                });
            }
        })
    }

    /// Checks every parameter against its admissible range (all finite; physical quantities
    /// positive; `0 ≤ u_min < u_max`; `0 < speed_min < speed_max`; `1 ≤ substeps`;
    /// `1 < r_c`, `1 < κ`, `0 < psi_linear_above < 1`, `1 < λ_cap`; noise deviations ≥ 0).
    ///
    /// ```
    /// use mmnarx::plants::engine::EngineConfig;
    /// let bad = EngineConfig { manifold_volume_m3: -1.0, ..EngineConfig::default() };
    /// assert!(bad.validate().unwrap_err().to_string().contains("manifold_volume_m3"));
    /// ```
    pub fn validate(&self) -> Result<(), EngineError> {
        let positive = [
            ("sampling_period_s", self.sampling_period_s),
            ("gas_constant", self.gas_constant),
            ("ambient_pressure_kpa", self.ambient_pressure_kpa),
            ("ambient_temperature_k", self.ambient_temperature_k),
            ("manifold_temperature_k", self.manifold_temperature_k),
            ("manifold_volume_m3", self.manifold_volume_m3),
            ("displacement_m3", self.displacement_m3),
            ("cylinders", f64::from(self.cylinders)),
            ("exhaust_pressure_kpa", self.exhaust_pressure_kpa),
            ("throttle_diameter_m", self.throttle_diameter_m),
            (
                "throttle_discharge_coefficient",
                self.throttle_discharge_coefficient,
            ),
            ("vol_eff_peak", self.vol_eff_peak),
            ("vol_eff_peak_speed_rpm", self.vol_eff_peak_speed_rpm),
            ("injector_gain_mg_per_ms", self.injector_gain_mg_per_ms),
            ("stoich_afr", self.stoich_afr),
            ("film_tau_base_s", self.film_tau_base_s),
            ("sensor_time_constant_s", self.sensor_time_constant_s),
            ("fuel_lower_heating_value", self.fuel_lower_heating_value),
            ("indicated_efficiency", self.indicated_efficiency),
            ("lambda_best_torque", self.lambda_best_torque),
            ("speed_min_rpm", self.speed_min_rpm),
        ];
        let non_negative = [
            ("throttle_leak_area_m2", self.throttle_leak_area_m2),
            ("vol_eff_speed_drop", self.vol_eff_speed_drop),
            ("injector_dead_time_ms", self.injector_dead_time_ms),
            ("u_min_ms", self.u_min_ms),
            ("film_x_load", self.film_x_load),
            ("film_x_speed", self.film_x_speed),
            ("film_tau_load_s", self.film_tau_load_s),
            ("film_tau_speed_s", self.film_tau_speed_s),
            ("exhaust_delay_crank_deg", self.exhaust_delay_crank_deg),
            ("gas_transport_s", self.gas_transport_s),
            ("exhaust_pipe_transport_s", self.exhaust_pipe_transport_s),
            (
                "lambda_efficiency_curvature",
                self.lambda_efficiency_curvature,
            ),
            ("fmep_bar[0]", self.fmep_bar[0]),
            ("fmep_bar[1]", self.fmep_bar[1]),
            ("fmep_bar[2]", self.fmep_bar[2]),
            ("noise_std[0]", self.noise_std[0]),
            ("noise_std[1]", self.noise_std[1]),
            ("noise_std[2]", self.noise_std[2]),
            ("noise_std[3]", self.noise_std[3]),
            ("noise_std[4]", self.noise_std[4]),
        ];
        let err = |name, value, requirement| {
            Err(EngineError::Parameter {
                name,
                value,
                requirement,
            })
        };
        if let Some((name, value, requirement)) = super::out_of_range(&positive, &non_negative) {
            return err(name, value, requirement);
        }
        for (name, value) in [
            ("film_x_base", self.film_x_base),
            ("map_error_offset", self.map_error_offset),
            ("map_error_load", self.map_error_load),
            ("map_error_speed", self.map_error_speed),
        ] {
            if !value.is_finite() {
                return err(name, value, "finite");
            }
        }
        if self.substeps == 0 {
            return err("substeps", 0.0, ">= 1");
        }
        if !(self.u_max_ms.is_finite() && self.u_max_ms > self.u_min_ms) {
            return err("u_max_ms", self.u_max_ms, "finite and > u_min_ms");
        }
        if !(self.speed_max_rpm.is_finite() && self.speed_max_rpm > self.speed_min_rpm) {
            return err(
                "speed_max_rpm",
                self.speed_max_rpm,
                "finite and > speed_min_rpm",
            );
        }
        for (name, value) in [
            ("compression_ratio", self.compression_ratio),
            ("heat_capacity_ratio", self.heat_capacity_ratio),
            ("lambda_cap", self.lambda_cap),
        ] {
            if !(value.is_finite() && value > 1.0) {
                return err(name, value, "finite and > 1");
            }
        }
        if !(self.psi_linear_above > 0.0 && self.psi_linear_above < 1.0) {
            return err("psi_linear_above", self.psi_linear_above, "in (0, 1)");
        }
        Ok(())
    }
}

/// Effective throttle area `A(α) = A_leak + (π D²/4)(1 − cos α)` \[m²\], `α` clamped to \[0°, 90°\]
/// (Guzzella & Onder 2010, §2.3; Hendricks & Sorenson's `β₁(α) = 1 − cos α`).
///
/// ```
/// use mmnarx::plants::engine::{throttle_area, EngineConfig};
/// let c = EngineConfig::default();
/// assert_eq!(throttle_area(&c, 0.0), 5e-6);
/// let full = std::f64::consts::PI * 0.055_f64.powi(2) / 4.0 + 5e-6;
/// assert!((throttle_area(&c, 90.0) - full).abs() < 1e-12);
/// ```
pub fn throttle_area(config: &EngineConfig, throttle_deg: f64) -> f64 {
    let alpha = throttle_deg.clamp(0.0, 90.0).to_radians();
    config.throttle_leak_area_m2
        + PI * config.throttle_diameter_m.powi(2) / 4.0 * (1.0 - alpha.cos())
}

/// The isentropic flow function `Ψ(p_r)` of a compressible orifice (Guzzella & Onder 2010,
/// eq. 2.11), linearised to `Ψ(1) = 0` above `psi_linear_above`; `p_r` is clamped to \[0, 2\].
///
/// ```
/// use mmnarx::plants::engine::{flow_function, EngineConfig};
/// let c = EngineConfig::default();
/// assert!((flow_function(&c, 0.3) - 0.6847).abs() < 1e-4); // choked, κ = 1.4
/// assert_eq!(flow_function(&c, 1.0), 0.0);
/// assert!(flow_function(&c, 1.01) < 0.0); // back flow
/// ```
pub fn flow_function(config: &EngineConfig, pressure_ratio: f64) -> f64 {
    let k = config.heat_capacity_ratio;
    let pr = pressure_ratio.clamp(0.0, 2.0);
    let critical = (2.0 / (k + 1.0)).powf(k / (k - 1.0));
    let subsonic =
        |pr: f64| pr.powf(1.0 / k) * (2.0 * k / (k - 1.0) * (1.0 - pr.powf((k - 1.0) / k))).sqrt();
    let lin = config.psi_linear_above;
    if pr < critical.min(lin) {
        subsonic(critical)
    } else if pr < lin {
        subsonic(pr)
    } else {
        subsonic(lin.max(critical)) * (1.0 - pr) / (1.0 - lin.max(critical))
    }
}

/// Throttle mass flow `ṁ_th = c_d A(α) p_a/√(R T_a) Ψ(p_m/p_a)` \[kg/s\] (Guzzella & Onder 2010,
/// eq. 2.10).
///
/// ```
/// use mmnarx::plants::engine::{throttle_flow, EngineConfig};
/// let c = EngineConfig::default();
/// assert!(throttle_flow(&c, 10.0, 30.0) > throttle_flow(&c, 10.0, 90.0));
/// assert!(throttle_flow(&c, 20.0, 30.0) > throttle_flow(&c, 10.0, 30.0));
/// ```
pub fn throttle_flow(config: &EngineConfig, throttle_deg: f64, map_kpa: f64) -> f64 {
    let pa = config.ambient_pressure_kpa * 1e3;
    config.throttle_discharge_coefficient * throttle_area(config, throttle_deg) * pa
        / (config.gas_constant * config.ambient_temperature_k).sqrt()
        * flow_function(config, map_kpa / config.ambient_pressure_kpa)
}

/// Volumetric efficiency `η_vol = η_n(n) η_p(p_m)`, `η_n = η_pk − c_n ((n − n_pk)/1000)²`,
/// `η_p = (r_c − (p_e/p_m)^(1/κ))/(r_c − 1)` clamped to \[0, 1\] (Guzzella & Onder 2010,
/// eq. 2.19 and §2.3.2). Zero for `p_m ≤ 0`.
///
/// ```
/// use mmnarx::plants::engine::{volumetric_efficiency, EngineConfig};
/// let c = EngineConfig::default();
/// let e = volumetric_efficiency(&c, 105.0, 4000.0); // p_m = p_e, peak speed
/// assert!((e - 0.9).abs() < 1e-12);
/// assert!(volumetric_efficiency(&c, 30.0, 4000.0) < e);
/// ```
pub fn volumetric_efficiency(config: &EngineConfig, map_kpa: f64, speed_rpm: f64) -> f64 {
    if map_kpa.is_nan() || map_kpa <= 0.0 {
        return 0.0;
    }
    let rc = config.compression_ratio;
    let ep = ((rc
        - (config.exhaust_pressure_kpa / map_kpa).powf(1.0 / config.heat_capacity_ratio))
        / (rc - 1.0))
        .clamp(0.0, 1.0);
    let dn = (speed_rpm - config.vol_eff_peak_speed_rpm) / 1000.0;
    let en = (config.vol_eff_peak - config.vol_eff_speed_drop * dn * dn).max(0.0);
    en * ep
}

/// Speed-density cylinder air flow `ṁ_cyl = η_vol p_m V_d n / (120 R T_m)` \[kg/s\]
/// (Hendricks & Sorenson 1990; Guzzella & Onder 2010, eq. 2.18).
///
/// ```
/// use mmnarx::plants::engine::{cylinder_air_flow, volumetric_efficiency, EngineConfig};
/// let c = EngineConfig::default();
/// let by_hand = volumetric_efficiency(&c, 50.0, 2000.0) * 50e3 * 2e-3 * 2000.0
///     / (120.0 * 287.0 * 300.0);
/// assert!((cylinder_air_flow(&c, 50.0, 2000.0) - by_hand).abs() < 1e-15);
/// ```
pub fn cylinder_air_flow(config: &EngineConfig, map_kpa: f64, speed_rpm: f64) -> f64 {
    volumetric_efficiency(config, map_kpa, speed_rpm)
        * map_kpa
        * 1e3
        * config.displacement_m3
        * speed_rpm
        / (120.0 * config.gas_constant * config.manifold_temperature_k)
}

/// Injected fuel flow `ṁ_fi = k_inj max(u − u_dead, 0) z n/120` \[kg/s\] (one injection per
/// cylinder per cycle).
///
/// ```
/// use mmnarx::plants::engine::{injected_fuel_flow, EngineConfig};
/// let c = EngineConfig::default();
/// // 2.5 mg/ms · 4.2 ms · 4 cylinders · 3000/120 per s
/// assert!((injected_fuel_flow(&c, 5.0, 3000.0) - 2.5e-6 * 4.2 * 100.0).abs() < 1e-15);
/// assert_eq!(injected_fuel_flow(&c, 0.5, 3000.0), 0.0); // below the dead time
/// ```
pub fn injected_fuel_flow(config: &EngineConfig, u_ms: f64, speed_rpm: f64) -> f64 {
    config.injector_gain_mg_per_ms
        * 1e-6
        * (u_ms - config.injector_dead_time_ms).max(0.0)
        * f64::from(config.cylinders)
        * speed_rpm
        / 120.0
}

/// Wall-wetting parameters `(x, τ [s])` at an operating point (Aquino 1981's model;
/// `x = x_0 + x_p p_m/p_a − x_n n/1000` clamped to \[0.05, 0.8\],
/// `τ = τ_0 + τ_p p_m/p_a + τ_n 1000/n`).
///
/// ```
/// use mmnarx::plants::engine::{film_parameters, EngineConfig};
/// let c = EngineConfig::default();
/// let (x_hi, tau_hi) = film_parameters(&c, 95.0, 1000.0);
/// let (x_lo, tau_lo) = film_parameters(&c, 30.0, 4000.0);
/// assert!(x_hi > x_lo && tau_hi > tau_lo);
/// ```
pub fn film_parameters(config: &EngineConfig, map_kpa: f64, speed_rpm: f64) -> (f64, f64) {
    let load = map_kpa / config.ambient_pressure_kpa;
    let n = speed_rpm.max(1.0) / 1000.0;
    let x =
        (config.film_x_base + config.film_x_load * load - config.film_x_speed * n).clamp(0.05, 0.8);
    let tau = config.film_tau_base_s + config.film_tau_load_s * load + config.film_tau_speed_s / n;
    (x, tau)
}

/// Cylinder lambda `λ_c = ṁ_cyl / (AFR_s ṁ_fc)`, capped at `λ_cap` (also for no fuel).
///
/// ```
/// use mmnarx::plants::engine::{cylinder_lambda, EngineConfig};
/// let c = EngineConfig::default();
/// assert!((cylinder_lambda(&c, 14.7e-3, 1e-3) - 1.0).abs() < 1e-12);
/// assert_eq!(cylinder_lambda(&c, 14.7e-3, 0.0), 5.0);
/// ```
pub fn cylinder_lambda(config: &EngineConfig, air_flow: f64, fuel_flow: f64) -> f64 {
    let lambda = air_flow / (config.stoich_afr * fuel_flow);
    if lambda.is_nan() {
        config.lambda_cap
    } else {
        lambda.clamp(0.0, config.lambda_cap)
    }
}

/// Exhaust transport delay in samples, `d = round((θ_d/(6 n) + t_gas + t_pipe 1000/n) / T_s)`
/// with `n` clamped to the configured speed range (Guzzella & Onder 2010, §2.6: a
/// combustion-to-exhaust crank angle plus gas transport). Default: 4 samples for n ≤ 968 rpm,
/// 3 for 968 < n ≤ 1429, 2 for 1429 < n ≤ 2727, 1 above.
///
/// ```
/// use mmnarx::plants::engine::{exhaust_delay_samples, EngineConfig};
/// let c = EngineConfig::default();
/// assert_eq!(exhaust_delay_samples(&c, 1200.0), 3); // (0.05 + 0.008)/0.02 = 2.9
/// assert_eq!(exhaust_delay_samples(&c, 4000.0), 1); // (0.015 + 0.008)/0.02 = 1.15
/// ```
pub fn exhaust_delay_samples(config: &EngineConfig, speed_rpm: f64) -> usize {
    let n = clamp_speed(config, speed_rpm);
    let t = config.exhaust_delay_crank_deg / (6.0 * n)
        + config.gas_transport_s
        + config.exhaust_pipe_transport_s * 1000.0 / n;
    (t / config.sampling_period_s).round() as usize
}

/// Brake torque \[N·m\] from the air flow \[kg/s\], cylinder lambda, manifold pressure \[kPa\] and
/// speed \[rpm\]: `T_b = η_i η_λ(λ) H_l m_air/(AFR_s 4π) − (p_e − p_m) V_d/(4π) − fmep V_d/(4π)`,
/// `m_air = ṁ_cyl 120/n`, `η_λ = clamp(1 − c_λ (λ − λ_best)², 0, 1)`,
/// `fmep = f_0 + f_1 N + f_2 N²` bar (Guzzella & Onder 2010, §2.4; Heywood, *Internal
/// Combustion Engine Fundamentals*, 1988, ch. 13 for friction).
///
/// ```
/// use mmnarx::plants::engine::{brake_torque, cylinder_air_flow, EngineConfig};
/// let c = EngineConfig::default();
/// let t = |p| brake_torque(&c, cylinder_air_flow(&c, p, 3000.0), 1.0, p, 3000.0);
/// assert!(t(95.0) > 150.0 && t(95.0) < 200.0);
/// assert!(t(40.0) < t(60.0));
/// ```
pub fn brake_torque(
    config: &EngineConfig,
    air_flow: f64,
    lambda: f64,
    map_kpa: f64,
    speed_rpm: f64,
) -> f64 {
    let n = clamp_speed(config, speed_rpm);
    let dl = lambda - config.lambda_best_torque;
    let eta_lambda = (1.0 - config.lambda_efficiency_curvature * dl * dl).clamp(0.0, 1.0);
    let air_per_cycle = air_flow * 120.0 / n;
    let indicated =
        config.indicated_efficiency * eta_lambda * config.fuel_lower_heating_value * air_per_cycle
            / config.stoich_afr;
    let nk = n / 1000.0;
    let [f0, f1, f2] = config.fmep_bar;
    let fmep_pa = (f0 + f1 * nk + f2 * nk * nk) * 1e5;
    let pumping_pa = (config.exhaust_pressure_kpa - map_kpa) * 1e3;
    (indicated - (pumping_pa + fmep_pa) * config.displacement_m3) / (4.0 * PI)
}

/// Steady-state manifold pressure \[kPa\] at a throttle angle \[deg\] and speed \[rpm\]: the root of
/// `ṁ_th(α, p) = ṁ_cyl(p, n)` by bisection on \[0.1, p_a\] kPa (the left side falls, the right
/// side rises with `p`, so the root is unique).
///
/// ```
/// use mmnarx::plants::engine::{cylinder_air_flow, steady_map, throttle_flow, EngineConfig};
/// let c = EngineConfig::default();
/// let p = steady_map(&c, 10.0, 2000.0);
/// let (th, cyl) = (throttle_flow(&c, 10.0, p), cylinder_air_flow(&c, p, 2000.0));
/// assert!((th - cyl).abs() < 1e-9 * cyl);
/// ```
pub fn steady_map(config: &EngineConfig, throttle_deg: f64, speed_rpm: f64) -> f64 {
    let n = clamp_speed(config, speed_rpm);
    let (mut lo, mut hi) = (0.1, config.ambient_pressure_kpa);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if throttle_flow(config, throttle_deg, mid) > cylinder_air_flow(config, mid, n) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A production-style feedforward fuel map: the pulse width \[ms\] for stoichiometric fuel by
/// speed density, `u = u_dead + ṁ_cyl,cal 120/(z n) / (AFR_s k_inj)`, clamped to the admissible
/// range, where `ṁ_cyl,cal` uses a calibration volumetric efficiency
/// `η_cal = η_vol (1 + ε)`, `ε = e_0 + e_p (p_m/p_a − 0.5) + e_n (n − 2500)/2000`.
///
/// Its error, as a real calibration's: ε runs from −3.6 % (lean; full load at 800 rpm) to
/// +7 % (rich; closed throttle at 4500 rpm), for example −2.8 % at full load and 1000 rpm,
/// +1.2 % at 27 kPa and 1000 rpm, +4.3 % at 25 kPa and 3000 rpm; in steady state it gives
/// `λ = 1/(1 + ε)`. And it ignores wall wetting, so tip-ins run lean and tip-outs
/// rich until the film settles.
///
/// ```
/// use mmnarx::plants::engine::{base_fuel_map, EngineConfig};
/// let c = EngineConfig::default();
/// let u = base_fuel_map(&c, 50.0, 2000.0);
/// assert!(u > 3.0 && u < 10.0);
/// assert!(base_fuel_map(&c, 95.0, 2000.0) > u);
/// ```
pub fn base_fuel_map(config: &EngineConfig, map_kpa: f64, speed_rpm: f64) -> f64 {
    let n = clamp_speed(config, speed_rpm);
    let p = if map_kpa.is_finite() {
        map_kpa.clamp(0.0, 2.0 * config.ambient_pressure_kpa)
    } else {
        config.ambient_pressure_kpa
    };
    let error = config.map_error_offset
        + config.map_error_load * (p / config.ambient_pressure_kpa - 0.5)
        + config.map_error_speed * (n - 2500.0) / 2000.0;
    let air = cylinder_air_flow(config, p, n) * (1.0 + error);
    let air_per_injection = air * 120.0 / (f64::from(config.cylinders) * n);
    let u = config.injector_dead_time_ms
        + air_per_injection / (config.stoich_afr * config.injector_gain_mg_per_ms * 1e-6);
    u.clamp(config.u_min_ms, config.u_max_ms)
}

fn clamp_speed(config: &EngineConfig, speed_rpm: f64) -> f64 {
    if speed_rpm.is_nan() {
        config.speed_min_rpm
    } else {
        speed_rpm.clamp(config.speed_min_rpm, config.speed_max_rpm)
    }
}

/// The engine as a [`Plant`]: measurements `lambda` (UEGO sensor), `torque` \[N·m\], `map` \[kPa\],
/// `speed` \[rpm\], `throttle` \[deg\] (see [`SIGNALS`]); control: the injection pulse width `u` \[ms\].
///
/// `u` is clamped to [`u_min_ms`, `u_max_ms`] (default \[0.5, 20\] ms; +∞ gives `u_max`, −∞
/// `u_min`); a NaN `u` holds the previous pulse width. The engine starts in equilibrium at the
/// cycle's first throttle and speed, fuelled by [`base_fuel_map`]. Past the end of its cycle it
/// holds the last throttle and speed. Measurements are always finite.
///
/// [`u_min_ms`]: EngineConfig::u_min_ms
/// [`u_max_ms`]: EngineConfig::u_max_ms
///
/// ```
/// use mmnarx::plants::{Plant, drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
/// let mut e = Engine::new(EngineConfig::default(), DriveCycle::test_cycle(0.02)?, 1)?;
/// let mut y = [0.0; 5];
/// e.initial(&mut y)?;
/// for _ in 0..50 {
///     e.step(6.0, &mut y)?;
/// }
/// assert!(y.iter().all(|v| v.is_finite()));
/// assert_eq!(e.signal_names()[0], "lambda");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Engine {
    config: EngineConfig,
    cycle: DriveCycle,
    names: Vec<String>,
    rng: Xoshiro256PlusPlus,
    k: usize,
    /// Manifold pressure \[Pa\].
    pressure: f64,
    /// Fuel film mass \[kg\].
    film: f64,
    /// Last admissible pulse width \[ms\].
    u_prev: f64,
    /// Cylinder lambda, newest first: `history[j] = λ_c(k − j)`.
    history: VecDeque<f64>,
    sensor: f64,
    torque: f64,
}

impl Engine {
    /// An engine driven by `cycle`, with measurement noise seeded by `seed` (when
    /// `config.noise`). Fails when `config` does not [`validate`](EngineConfig::validate).
    ///
    /// ```
    /// use mmnarx::plants::{drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let cycle = DriveCycle::constant(10.0, 2000.0, 100)?;
    /// let e = Engine::new(EngineConfig::default(), cycle, 3)?;
    /// assert_eq!(e.u_range(), (0.5, 20.0));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(config: EngineConfig, cycle: DriveCycle, seed: u64) -> Result<Self, EngineError> {
        config.validate()?;
        let alpha = cycle.throttle(0);
        let n = clamp_speed(&config, cycle.speed(0));
        let p = steady_map(&config, alpha, n);
        let u = base_fuel_map(&config, p, n);
        let fuel = injected_fuel_flow(&config, u, n);
        let (x, tau) = film_parameters(&config, p, n);
        let air = cylinder_air_flow(&config, p, n);
        let lambda = cylinder_lambda(&config, air, fuel);
        let depth = exhaust_delay_samples(&config, config.speed_min_rpm) + 1;
        Ok(Self {
            names: SIGNALS.iter().map(|s| (*s).to_owned()).collect(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            k: 0,
            pressure: p * 1e3,
            film: x * fuel * tau,
            u_prev: u,
            history: std::iter::repeat_n(lambda, depth).collect(),
            sensor: lambda,
            torque: brake_torque(&config, air, lambda, p, n),
            config,
            cycle,
        })
    }

    /// The admissible pulse-width range `(u_min, u_max)` \[ms\] that `step` clamps to.
    ///
    /// ```
    /// use mmnarx::plants::{drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let e = Engine::new(EngineConfig::default(), DriveCycle::constant(10.0, 2000.0, 1)?, 0)?;
    /// assert_eq!(e.u_range(), (0.5, 20.0));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn u_range(&self) -> (f64, f64) {
        (self.config.u_min_ms, self.config.u_max_ms)
    }

    /// The sampling period \[s\].
    ///
    /// ```
    /// use mmnarx::plants::{drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let e = Engine::new(EngineConfig::default(), DriveCycle::constant(10.0, 2000.0, 1)?, 0)?;
    /// assert_eq!(e.sampling_period(), 0.02);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sampling_period(&self) -> f64 {
        self.config.sampling_period_s
    }

    /// The noise-free cylinder lambda `λ_c` at the current sample (before transport delay and
    /// sensor).
    ///
    /// ```
    /// use mmnarx::plants::{Plant, drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let mut e = Engine::new(EngineConfig::default(), DriveCycle::constant(10.0, 2000.0, 1)?, 0)?;
    /// let before = e.true_lambda();
    /// e.step(20.0, &mut [0.0; 5])?; // rich at once: no delay in the cylinder
    /// assert!(e.true_lambda() < before);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn true_lambda(&self) -> f64 {
        self.history
            .front()
            .copied()
            .unwrap_or(self.config.lambda_cap)
    }

    /// The noise-free brake torque \[N·m\] at the current sample.
    ///
    /// ```
    /// use mmnarx::plants::{drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let e = Engine::new(EngineConfig::default(), DriveCycle::constant(40.0, 3000.0, 1)?, 0)?;
    /// assert!(e.true_torque() > 150.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn true_torque(&self) -> f64 {
        self.torque
    }

    /// The configuration.
    ///
    /// ```
    /// use mmnarx::plants::{drive_cycle::DriveCycle, engine::{Engine, EngineConfig}};
    /// let e = Engine::new(EngineConfig::default(), DriveCycle::constant(10.0, 2000.0, 1)?, 0)?;
    /// assert_eq!(e.config().cylinders, 4);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    fn exogenous(&self, k: usize) -> (f64, f64) {
        (
            self.cycle.throttle(k).clamp(0.0, 90.0),
            clamp_speed(&self.config, self.cycle.speed(k)),
        )
    }

    fn pressure_rate(&self, alpha: f64, n: f64, p_pa: f64) -> f64 {
        let c = &self.config;
        let p = p_pa * 1e-3;
        c.gas_constant * c.manifold_temperature_k / c.manifold_volume_m3
            * (throttle_flow(c, alpha, p) - cylinder_air_flow(c, p, n))
    }

    fn check_slice(&self, out: &[f64]) -> Result<(), PlantError> {
        if out.len() != SIGNALS.len() {
            return Err(PlantError::Failed {
                step: self.k,
                message: format!(
                    "measurement slice has {} entries, the engine has {} signals",
                    out.len(),
                    SIGNALS.len()
                ),
            });
        }
        Ok(())
    }

    fn measure(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
        self.check_slice(out)?;
        let (alpha, n) = self.exogenous(self.k);
        let truth = [self.sensor, self.torque, self.pressure * 1e-3, n, alpha];
        for ((o, t), s) in out.iter_mut().zip(truth).zip(self.config.noise_std) {
            *o = if self.config.noise {
                t + s * gaussian(&mut self.rng)
            } else {
                t
            };
        }
        Ok(())
    }
}

impl Plant for Engine {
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
            u.clamp(c.u_min_ms, c.u_max_ms)
        };
        self.u_prev = u;
        let (alpha, n) = self.exogenous(self.k);
        let fuel_in = injected_fuel_flow(c, u, n);
        let h = c.sampling_period_s / c.substeps as f64;
        let (p_floor, p_ceil) = (1e3, 2e3 * c.ambient_pressure_kpa);
        for _ in 0..c.substeps {
            let p = self.pressure;
            let f = self.pressure_rate(alpha, n, p);
            let dp = 1e-4 * p;
            let jac = (self.pressure_rate(alpha, n, p + dp) - f) / dp;
            let next = p + h * f / (1.0 - h * jac).max(1.0);
            self.pressure = if next.is_finite() {
                next.clamp(p_floor, p_ceil)
            } else {
                p
            };
            let (x, tau) = film_parameters(&self.config, self.pressure * 1e-3, n);
            let settled = x * fuel_in * tau;
            self.film = settled + (self.film - settled) * (-h / tau).exp();
        }
        let c = &self.config;
        let p = self.pressure * 1e-3;
        let (x, tau) = film_parameters(c, p, n);
        let fuel_cyl = (1.0 - x) * fuel_in + self.film / tau;
        let air = cylinder_air_flow(c, p, n);
        let lambda = cylinder_lambda(c, air, fuel_cyl);
        self.torque = brake_torque(c, air, lambda, p, n);
        self.history.pop_back();
        self.history.push_front(lambda);
        let d = exhaust_delay_samples(c, n).min(self.history.len() - 1);
        let exhaust = self.history.get(d).copied().unwrap_or(lambda);
        let phi = (-c.sampling_period_s / c.sensor_time_constant_s).exp();
        self.sensor = phi * self.sensor + (1.0 - phi) * exhaust;
        self.k += 1;
        self.measure(out)
    }
}

impl Metadata {
    /// The metadata of the default engine's identification data generated with `seed`.
    ///
    /// ```
    /// use mmnarx::plants::engine::Metadata;
    /// let m = Metadata::engine(5);
    /// assert_eq!((m.u_range, m.delay_samples), ([0.5, 20.0], [1, 3]));
    /// assert_eq!(m.zones, [25.0, 50.0, 100.0, 125.0, 150.0]);
    /// ```
    pub fn engine(seed: u64) -> Self {
        Self::engine_config("default", &EngineConfig::default(), seed)
    }

    /// The metadata of the identification data of the engine variant `variant` (one of
    /// [`VARIANTS`]) generated with `seed`: its control range, its delay range over the random
    /// drive cycle's speeds, and the torque zones of [`torque_zones`].
    ///
    /// ```
    /// use mmnarx::plants::engine::Metadata;
    /// let m = Metadata::engine_variant("slow-sensor", 5)?;
    /// assert_eq!((m.variant.as_str(), m.delay_samples), ("slow-sensor", [2, 6]));
    /// assert!(Metadata::engine_variant("turbo", 5).is_err());
    /// # Ok::<(), mmnarx::plants::engine::EngineError>(())
    /// ```
    pub fn engine_variant(variant: &str, seed: u64) -> Result<Self, EngineError> {
        Ok(Self::engine_config(
            variant,
            &EngineConfig::variant(variant)?,
            seed,
        ))
    }

    fn engine_config(variant: &str, c: &EngineConfig, seed: u64) -> Self {
        let test_samples = DriveCycle::test_cycle(c.sampling_period_s).map_or(0, |t| t.len());
        Self {
            plant: "engine".to_owned(),
            variant: variant.to_owned(),
            columns: vec![
                Column::new("u", Role::Control, "ms", "fuel injection pulse width"),
                Column::new("lambda", Role::Output, "-", "measured (UEGO) lambda"),
                Column::new("torque", Role::Schedule, "N·m", "brake torque"),
                Column::new("map", Role::Input, "kPa", "intake manifold pressure"),
                Column::new("speed", Role::Input, "rpm", "engine speed"),
                Column::new("throttle", Role::Input, "deg", "throttle angle"),
            ],
            output: "lambda".to_owned(),
            control: "u".to_owned(),
            schedule: "torque".to_owned(),
            u_range: [c.u_min_ms, c.u_max_ms],
            sampling_period_s: c.sampling_period_s,
            delay_samples: [
                exhaust_delay_samples(c, super::drive_cycle::SPEED_MAX_RPM),
                exhaust_delay_samples(c, super::drive_cycle::SPEED_MIN_RPM),
            ],
            zones: torque_zones(c),
            seed,
            train_samples: TRAIN_SAMPLES,
            test_samples: TEST_SAMPLES,
            reference_samples: test_samples,
        }
    }
}

/// Suggested torque zone boundaries \[N·m\] for an engine: [`TORQUE_ZONES`] at equal brake
/// mean effective pressure `bmep = 4π T_b / V_d`, i.e. scaled by `V_d / 2.0 l`.
///
/// ```
/// use mmnarx::plants::engine::{torque_zones, EngineConfig, TORQUE_ZONES};
/// assert_eq!(torque_zones(&EngineConfig::default()), TORQUE_ZONES);
/// let large = EngineConfig::variant("large")?;
/// assert_eq!(torque_zones(&large), [50.0, 100.0, 200.0, 250.0, 300.0]);
/// # Ok::<(), mmnarx::plants::engine::EngineError>(())
/// ```
pub fn torque_zones(config: &EngineConfig) -> Vec<f64> {
    let scale = config.displacement_m3 / 2.0e-3;
    TORQUE_ZONES.iter().map(|z| z * scale).collect()
}

/// An open-loop identification experiment of `samples` rows on a random [`DriveCycle`] (seeded
/// by `seed`): `u(k) = base_fuel_map(map(k), speed(k)) · f(k)` from the measured manifold
/// pressure and speed, with a multi-level perturbation `f` uniform in \[0.8, 1.2\], each level held
/// for 2–25 samples (0.04–0.5 s): fast enough to excite the transport delay, the film and the
/// sensor, so that the delay and the one-step gain a model-inversion controller relies on are
/// identifiable. Columns `u, lambda, torque, map, speed, throttle`; row `k`
/// holds the measurements at `k` and the `u(k)` applied after them. Lambda stays within about
/// 0.7–1.4 (99 % of the samples; steady state `1/((1 + ε) f)`, plus the wall-wetting
/// transients of tip-ins and tip-outs).
///
/// ```
/// use mmnarx::plants::engine::{identification_data, EngineConfig};
/// let d = identification_data(&EngineConfig::default(), 1, 500)?;
/// assert_eq!(d.names(), ["u", "lambda", "torque", "map", "speed", "throttle"]);
/// assert_eq!(d.len(), 500);
/// # Ok::<(), mmnarx::plants::engine::EngineError>(())
/// ```
pub fn identification_data(
    config: &EngineConfig,
    seed: u64,
    samples: usize,
) -> Result<Dataset, EngineError> {
    let cycle = DriveCycle::new(seed, samples)?;
    let mut engine = Engine::new(config.clone(), cycle, splitmix(seed ^ 0x0E16_1AE5))?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(seed ^ 0xFAC7_0125));
    let mut columns = vec![Vec::with_capacity(samples); 1 + SIGNALS.len()];
    let mut y = [0.0; SIGNALS.len()];
    let plant = |e: PlantError| DataError::Invalid(e.to_string());
    engine.initial(&mut y).map_err(plant)?;
    let (mut factor, mut hold) = (1.0, 0usize);
    for _ in 0..samples {
        if hold == 0 {
            factor = rng.random_range(0.8..=1.2);
            hold = rng.random_range(2..=25);
        }
        hold -= 1;
        let u = base_fuel_map(config, y[MAP], y[SPEED]) * factor;
        let u = u.clamp(config.u_min_ms, config.u_max_ms);
        columns[0].push(u);
        for (col, v) in columns[1..].iter_mut().zip(y) {
            col.push(v);
        }
        engine.step(u, &mut y).map_err(plant)?;
    }
    let names = std::iter::once("u")
        .chain(SIGNALS)
        .map(str::to_owned)
        .collect();
    Ok(Dataset::new(
        format!("engine(seed {seed})"),
        names,
        columns,
    )?)
}

/// Writes the default engine's identification data into `dir`: [`generate_variant`] with
/// `"default"`.
///
/// ```
/// use mmnarx::plants::engine::generate;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-engine-generate-{}", std::process::id()));
/// let meta = generate(&dir, 1)?;
/// assert_eq!((meta.output.as_str(), meta.variant.as_str()), ("lambda", "default"));
/// let written = std::fs::read_to_string(dir.join("meta.json")).unwrap();
/// assert_eq!(serde_json::from_str::<mmnarx::plants::metadata::Metadata>(&written).unwrap(), meta);
/// std::fs::remove_dir_all(&dir).unwrap();
/// # Ok::<(), mmnarx::plants::engine::EngineError>(())
/// ```
pub fn generate(dir: &Path, seed: u64) -> Result<Metadata, EngineError> {
    generate_variant(dir, "default", seed)
}

/// Writes `train.csv` ([`TRAIN_SAMPLES`] rows of [`identification_data`], `seed`), `test.csv`
/// ([`TEST_SAMPLES`] rows, `seed + 1`), `reference.csv` (`r = 1`, lambda regulation, for every
/// sample of [`DriveCycle::test_cycle`], the cycle of the built-in plant) and `meta.json`
/// ([`Metadata::engine_variant`]) for the engine variant `variant` (one of [`VARIANTS`]) into
/// `dir` (created if missing), and returns the metadata.
///
/// ```
/// use mmnarx::plants::engine::generate_variant;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-engine-variant-{}", std::process::id()));
/// let meta = generate_variant(&dir, "small", 1)?;
/// assert_eq!((meta.variant.as_str(), meta.reference_samples), ("small", 3000));
/// let written = std::fs::read_to_string(dir.join("meta.json")).unwrap();
/// assert_eq!(serde_json::from_str::<mmnarx::plants::metadata::Metadata>(&written).unwrap(), meta);
/// std::fs::remove_dir_all(&dir).unwrap();
/// # Ok::<(), mmnarx::plants::engine::EngineError>(())
/// ```
pub fn generate_variant(dir: &Path, variant: &str, seed: u64) -> Result<Metadata, EngineError> {
    let config = EngineConfig::variant(variant)?;
    let train = identification_data(&config, seed, TRAIN_SAMPLES)?;
    let test = identification_data(&config, seed.wrapping_add(1), TEST_SAMPLES)?;
    let reference = vec![1.0; DriveCycle::test_cycle(config.sampling_period_s)?.len()];
    let meta = Metadata::engine_config(variant, &config, seed);
    write_data_set(dir, &train, &test, reference, &meta)?;
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> EngineConfig {
        EngineConfig {
            noise: false,
            ..EngineConfig::default()
        }
    }

    /// Runs `u` on a constant-throttle, constant-speed engine; returns the measurements at
    /// k = 0..=u.len() and the true cylinder lambda after each step.
    fn run(
        config: &EngineConfig,
        throttle: f64,
        speed: f64,
        u: &[f64],
    ) -> (Vec<[f64; 5]>, Vec<f64>) {
        let cycle = DriveCycle::constant(throttle, speed, 1).unwrap();
        let mut e = Engine::new(config.clone(), cycle, 9).unwrap();
        let mut y = [0.0; 5];
        e.initial(&mut y).unwrap();
        let (mut ys, mut truth) = (vec![y], Vec::new());
        for &uk in u {
            e.step(uk, &mut y).unwrap();
            ys.push(y);
            truth.push(e.true_lambda());
        }
        (ys, truth)
    }

    /// Independent steady state: bisection on ṁ_th(p) − ṁ_cyl(p) over \[1, 101.325\] kPa.
    fn bisect_map(c: &EngineConfig, throttle: f64, speed: f64) -> f64 {
        let (mut lo, mut hi) = (1.0_f64, 101.325_f64);
        while hi - lo > 1e-12 {
            let mid = 0.5 * (lo + hi);
            if throttle_flow(c, throttle, mid) - cylinder_air_flow(c, mid, speed) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    #[test]
    fn fuel_step_lowers_lambda_after_exactly_the_transport_delay() {
        let c = quiet();
        for (speed, delay) in [(1200.0, 3), (2000.0, 2), (4000.0, 1)] {
            // t_d = 360/(6 n) + 0.008 s, in samples of 0.02 s, by hand.
            let by_hand = ((60.0 / speed + 0.008) / 0.02_f64).round() as usize;
            assert_eq!((by_hand, exhaust_delay_samples(&c, speed)), (delay, delay));
            let p = steady_map(&c, 12.0, speed);
            let u0 = base_fuel_map(&c, p, speed);
            let k0 = 20; // step applied at k0, first possible response at k0 + 1
            let mut u = vec![u0; k0];
            u.extend(vec![1.1 * u0; 30]);
            let (ys, truth) = run(&c, 12.0, speed, &u);
            let before = ys[0][0];
            for (k, y) in ys.iter().enumerate().take(k0 + 1 + delay) {
                assert!(
                    (y[0] - before).abs() < 1e-9,
                    "n={speed}: moved early at k={k}"
                );
            }
            // The first change: the sensor's (1 − e^(−Ts/τs)) share of the cylinder's jump.
            let jump = truth[k0] - truth[k0 - 1];
            assert!(jump < -0.01, "more fuel must lower the cylinder lambda");
            let first = ys[k0 + 1 + delay][0] - before;
            let expected = (1.0 - (-0.02_f64 / 0.1).exp()) * jump;
            assert!(
                (first - expected).abs() < 1e-9,
                "n={speed}: {first} vs {expected}"
            );
            assert!(ys[k0 + 30][0] < before - 0.05);
        }
    }

    #[test]
    fn steady_state_matches_the_closed_form_air_to_fuel_ratio() {
        let c = quiet();
        for (throttle, speed, u) in [
            (15.0, 2500.0, 7.0),
            (8.0, 1000.0, 5.0),
            (35.0, 4000.0, 13.0),
        ] {
            let p = bisect_map(&c, throttle, speed);
            let air = cylinder_air_flow(&c, p, speed);
            // 2.5 mg/ms · (u − 0.8 ms) · 4 cylinders · n/120 per second.
            let fuel = 2.5e-6 * (u - 0.8) * 4.0 * speed / 120.0;
            let lambda = air / (14.7 * fuel);
            let (ys, truth) = run(&c, throttle, speed, &vec![u; 500]);
            let last = ys[500];
            assert!((last[MAP] - p).abs() < 1e-6, "map {} vs {p}", last[MAP]);
            assert!(
                (truth[499] - lambda).abs() < 1e-6,
                "{} vs {lambda}",
                truth[499]
            );
            assert!(
                (last[0] - lambda).abs() < 1e-6,
                "sensor {} vs {lambda}",
                last[0]
            );
        }
    }

    #[test]
    fn base_fuel_map_misses_stoichiometry_by_its_documented_error() {
        let c = quiet();
        for (throttle, speed) in [
            (6.0, 1000.0),
            (20.0, 1000.0),
            (12.0, 3000.0),
            (40.0, 4000.0),
        ] {
            let p = bisect_map(&c, throttle, speed);
            let eps = 0.02 - 0.06 * (p / 101.325 - 0.5) + 0.03 * (speed - 2500.0) / 2000.0;
            let u = base_fuel_map(&c, p, speed);
            let (_, truth) = run(&c, throttle, speed, &vec![u; 300]);
            assert!((truth[299] - 1.0 / (1.0 + eps)).abs() < 1e-6);
            assert!((0.93..=1.04).contains(&truth[299]));
        }
    }

    #[test]
    fn measurements_stay_finite_over_the_whole_operating_range() {
        let us = [
            0.5,
            20.0,
            -1e9,
            1e9,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            0.0,
            25.0,
        ];
        for throttle in [-10.0, 0.0, 3.0, 10.0, 30.0, 90.0, 120.0] {
            for speed in [-100.0, 0.0, 800.0, 2500.0, 4500.0, 9000.0] {
                let cycle = DriveCycle::constant(throttle, speed, 1).unwrap();
                let mut e = Engine::new(EngineConfig::default(), cycle, 1).unwrap();
                let mut y = [0.0; 5];
                e.initial(&mut y).unwrap();
                for k in 0..120 {
                    e.step(us[(k / 7) % us.len()], &mut y).unwrap();
                    assert!(
                        y.iter().all(|v| v.is_finite()),
                        "{throttle} {speed} {k}: {y:?}"
                    );
                    assert!((0.0..=5.0).contains(&e.true_lambda()));
                    assert!((-60.0..=220.0).contains(&e.true_torque()));
                }
            }
        }
    }

    #[test]
    fn nan_control_holds_the_previous_pulse_width_and_bounds_clamp() {
        let c = quiet();
        let (a, _) = run(&c, 10.0, 2000.0, &[9.0, f64::NAN, f64::NAN]);
        let (b, _) = run(&c, 10.0, 2000.0, &[9.0, 9.0, 9.0]);
        assert_eq!(a, b);
        let (a, _) = run(&c, 10.0, 2000.0, &[f64::INFINITY, 1e6]);
        let (b, _) = run(&c, 10.0, 2000.0, &[20.0, 20.0]);
        assert_eq!(a, b);
    }

    #[test]
    fn torque_rises_with_throttle_and_stays_plausible() {
        let c = quiet();
        for speed in [1000.0, 2500.0, 4000.0] {
            let torque: Vec<f64> = [4.0, 6.0, 9.0, 13.0, 18.0, 25.0, 35.0, 50.0]
                .iter()
                .map(|&a| {
                    let p = bisect_map(&c, a, speed);
                    brake_torque(&c, cylinder_air_flow(&c, p, speed), 1.0, p, speed)
                })
                .collect();
            assert!(torque.windows(2).all(|w| w[1] > w[0]), "{torque:?}");
            assert!(torque[0] > -40.0 && torque[7] < 200.0 && torque[7] > 150.0);
        }
        // One point by hand: p = 95 kPa, 3000 rpm, lambda 1.
        let air = cylinder_air_flow(&c, 95.0, 3000.0);
        let indicated = 0.44 * (1.0 - 2.0 * 0.01) * 43e6 * air * 0.04 / 14.7;
        let fmep = (0.5 + 0.3 + 0.18) * 1e5;
        let by_hand = (indicated - (10e3 + fmep) * 2e-3) / (4.0 * PI);
        assert!((brake_torque(&c, air, 1.0, 95.0, 3000.0) - by_hand).abs() < 1e-9);
    }

    #[test]
    fn same_seed_same_data() {
        let c = EngineConfig::default();
        let a = identification_data(&c, 3, 2000).unwrap();
        assert_eq!(a, identification_data(&c, 3, 2000).unwrap());
        assert_ne!(a, identification_data(&c, 4, 2000).unwrap());
        let cycle = DriveCycle::test_cycle(0.02).unwrap();
        let y = |seed| {
            let mut e = Engine::new(c.clone(), cycle.clone(), seed).unwrap();
            let mut y = [0.0; 5];
            e.initial(&mut y).unwrap();
            (0..100)
                .map(|_| e.step(6.0, &mut y).map(|()| y).unwrap())
                .collect::<Vec<_>>()
        };
        assert_eq!(y(1), y(1));
        assert_ne!(y(1), y(2));
    }

    #[test]
    fn identification_data_is_plausible() {
        let c = EngineConfig::default();
        let d = identification_data(&c, 11, 10_000).unwrap();
        let lambda = d.column("lambda").unwrap();
        let inside = lambda.iter().filter(|l| (0.7..=1.4).contains(*l)).count();
        assert!(inside as f64 >= 0.99 * lambda.len() as f64, "{inside}");
        assert!(
            d.column("u")
                .unwrap()
                .iter()
                .all(|u| (0.5..=20.0).contains(u))
        );
        let torque = d.column("torque").unwrap();
        let zones = [
            f64::NEG_INFINITY,
            25.0,
            50.0,
            100.0,
            125.0,
            150.0,
            f64::INFINITY,
        ];
        for w in zones.windows(2) {
            let n = torque.iter().filter(|t| (w[0]..w[1]).contains(*t)).count();
            assert!(n >= 500, "zone {w:?}: {n} samples");
        }
    }

    #[test]
    fn generate_writes_train_test_and_metadata() {
        let dir = std::env::temp_dir().join(format!("mmnarx-engine-{}", std::process::id()));
        let meta = generate(&dir, 5).unwrap();
        let train = Dataset::load(&dir.join("train.csv")).unwrap();
        let test = Dataset::load(&dir.join("test.csv")).unwrap();
        assert_eq!((train.len(), test.len()), (TRAIN_SAMPLES, TEST_SAMPLES));
        let text = std::fs::read_to_string(dir.join("meta.json")).unwrap();
        let back: Metadata = serde_json::from_str(&text).unwrap();
        assert_eq!(back, meta);
        let names: Vec<&str> = meta.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(train.names(), names.as_slice());
        // lambda regulation over every sample of the served test cycle
        let reference = Dataset::load(&dir.join("reference.csv")).unwrap();
        assert_eq!(reference.names(), ["r"]);
        assert_eq!(reference.len(), 3000);
        assert_eq!(meta.reference_samples, 3000);
        assert!(reference.column("r").unwrap().iter().all(|&r| r == 1.0));
        assert_eq!(
            (meta.variant.as_str(), meta.zones.as_slice()),
            ("default", &TORQUE_ZONES[..])
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The fields in which `variant` differs from the default, by name.
    fn changed_fields(variant: &EngineConfig) -> Vec<String> {
        let a = serde_json::to_value(EngineConfig::default()).unwrap();
        let b = serde_json::to_value(variant).unwrap();
        let (a, b) = (a.as_object().unwrap(), b.as_object().unwrap());
        let mut changed: Vec<String> = a
            .iter()
            .filter(|(k, v)| b.get(*k) != Some(*v))
            .map(|(k, _)| k.clone())
            .collect();
        changed.sort();
        changed
    }

    #[test]
    fn every_variant_validates_and_differs_in_its_documented_fields() {
        let documented: [(&str, &[&str]); 5] = [
            ("default", &[]),
            (
                "small",
                &[
                    "compression_ratio",
                    "cylinders",
                    "displacement_m3",
                    "film_tau_base_s",
                    "film_tau_load_s",
                    "film_tau_speed_s",
                    "film_x_base",
                    "film_x_load",
                    "gas_transport_s",
                    "injector_gain_mg_per_ms",
                    "manifold_volume_m3",
                    "map_error_load",
                    "map_error_offset",
                    "map_error_speed",
                    "throttle_diameter_m",
                    "throttle_leak_area_m2",
                ],
            ),
            (
                "large",
                &[
                    "cylinders",
                    "displacement_m3",
                    "film_tau_base_s",
                    "film_tau_load_s",
                    "film_tau_speed_s",
                    "film_x_base",
                    "film_x_load",
                    "fmep_bar",
                    "gas_transport_s",
                    "injector_dead_time_ms",
                    "injector_gain_mg_per_ms",
                    "manifold_volume_m3",
                    "map_error_load",
                    "map_error_offset",
                    "map_error_speed",
                    "throttle_diameter_m",
                    "throttle_leak_area_m2",
                    "vol_eff_peak_speed_rpm",
                    "vol_eff_speed_drop",
                ],
            ),
            (
                "slow-sensor",
                &[
                    "exhaust_pipe_transport_s",
                    "gas_transport_s",
                    "sensor_time_constant_s",
                ],
            ),
            (
                "wet",
                &[
                    "ambient_temperature_k",
                    "film_tau_base_s",
                    "film_tau_load_s",
                    "film_tau_speed_s",
                    "film_x_base",
                    "film_x_load",
                    "film_x_speed",
                    "fmep_bar",
                    "manifold_temperature_k",
                ],
            ),
        ];
        assert_eq!(documented.map(|d| d.0), VARIANTS);
        for (name, fields) in documented {
            let c = EngineConfig::variant(name).unwrap();
            c.validate().unwrap();
            assert_eq!(changed_fields(&c), fields, "{name}");
        }
        // the directions the docs give
        let (d, small, large, wet) = (
            EngineConfig::default(),
            EngineConfig::variant("small").unwrap(),
            EngineConfig::variant("large").unwrap(),
            EngineConfig::variant("wet").unwrap(),
        );
        let (x, tau) = film_parameters(&d, 95.0, 1000.0);
        let film = |c: &EngineConfig| film_parameters(c, 95.0, 1000.0);
        assert!(film(&small).0 < x && film(&small).1 < tau);
        assert!(film(&large).0 > x && film(&large).1 > tau);
        assert!(film(&wet).0 > film(&large).0 && film(&wet).1 > film(&large).1);
        let ratio = |c: &EngineConfig| c.manifold_volume_m3 / c.displacement_m3;
        assert!(ratio(&small) < ratio(&d) && ratio(&large) > ratio(&d));
    }

    #[test]
    fn unknown_variant_names_the_known_ones() {
        let err = EngineConfig::variant("Small").unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown engine variant 'Small' (known variants: default, small, large, slow-sensor, wet)"
        );
        assert!(Metadata::engine_variant("", 1).is_err());
        let dir = std::env::temp_dir().join(format!("mmnarx-engine-none-{}", std::process::id()));
        assert!(matches!(
            generate_variant(&dir, "v12", 1),
            Err(EngineError::UnknownVariant { .. })
        ));
        assert!(!dir.exists(), "nothing is written for an unknown variant");
    }

    #[test]
    fn slow_sensor_delay_is_longer_and_more_speed_dependent() {
        let (d, slow) = (quiet(), EngineConfig::variant("slow-sensor").unwrap());
        let mut n = 800.0;
        while n <= 4500.0 {
            let (a, b) = (
                exhaust_delay_samples(&d, n),
                exhaust_delay_samples(&slow, n),
            );
            assert!(b > a, "{n} rpm: slow-sensor {b} vs default {a}");
            n += 10.0;
        }
        // by hand: (60/n + 0.020 + 0.046 · 1000/n) / 0.02 = 5300/n + 1
        for (n, by_hand) in [
            (800.0, 8),
            (1000.0, 6),
            (1500.0, 5),
            (2000.0, 4),
            (2500.0, 3),
            (3000.0, 3),
            (4000.0, 2),
        ] {
            assert_eq!(exhaust_delay_samples(&slow, n), by_hand, "{n} rpm");
        }
        let spread = |c: &EngineConfig| {
            exhaust_delay_samples(c, super::super::drive_cycle::SPEED_MIN_RPM)
                - exhaust_delay_samples(c, super::super::drive_cycle::SPEED_MAX_RPM)
        };
        assert!(spread(&slow) > spread(&d));
        assert_eq!(
            Metadata::engine_variant("slow-sensor", 1)
                .unwrap()
                .delay_samples,
            [2, 6]
        );
        // the measured lambda really waits that long: a fuel step at 1000 rpm
        let slow = EngineConfig {
            noise: false,
            ..slow
        };
        let p = steady_map(&slow, 8.0, 1000.0);
        let u0 = base_fuel_map(&slow, p, 1000.0);
        let mut u = vec![u0; 20];
        u.extend(vec![1.1 * u0; 20]);
        let (ys, _) = run(&slow, 8.0, 1000.0, &u);
        let moved = (0..ys.len()).find(|&k| (ys[k][0] - ys[0][0]).abs() > 1e-9);
        assert_eq!(moved, Some(20 + 1 + 6));
    }

    #[test]
    fn every_variant_runs_both_cycles_in_a_physical_lambda_range() {
        for name in VARIANTS {
            let c = EngineConfig::variant(name).unwrap();
            // the whole identification experiment
            let d = identification_data(&c, 2, TRAIN_SAMPLES).unwrap();
            let lambda = d.column("lambda").unwrap();
            assert!(lambda.iter().all(|l| (0.3..=2.0).contains(l)), "{name}");
            let inside = lambda.iter().filter(|l| (0.7..=1.4).contains(*l)).count();
            assert!(
                inside as f64 >= 0.98 * lambda.len() as f64,
                "{name}: {inside}"
            );
            let u = d.column("u").unwrap();
            assert!(
                u.iter().all(|u| (c.u_min_ms..=c.u_max_ms).contains(u)),
                "{name}"
            );
            let torque = d.column("torque").unwrap();
            let zones = torque_zones(&c);
            let (lo, hi) = (zones[0], zones[zones.len() - 1]);
            assert!(
                torque.iter().any(|&t| t < lo) && torque.iter().any(|&t| t > hi),
                "{name}"
            );
            // the served test cycle, open loop on the variant's own fuel map
            let cycle = DriveCycle::test_cycle(c.sampling_period_s).unwrap();
            let samples = cycle.len();
            let mut e = Engine::new(c.clone(), cycle, 1).unwrap();
            let mut y = [0.0; 5];
            e.initial(&mut y).unwrap();
            for k in 0..samples {
                e.step(base_fuel_map(&c, y[MAP], y[SPEED]), &mut y).unwrap();
                assert!(y.iter().all(|v| v.is_finite()), "{name} {k}");
                assert!((0.3..=2.0).contains(&y[0]), "{name} {k}: lambda {}", y[0]);
            }
        }
    }

    #[test]
    fn every_variant_fuel_map_misses_stoichiometry_by_its_documented_error() {
        for name in VARIANTS {
            let c = EngineConfig {
                noise: false,
                ..EngineConfig::variant(name).unwrap()
            };
            for (throttle, speed) in [
                (6.0, 1000.0),
                (20.0, 1000.0),
                (12.0, 3000.0),
                (40.0, 4000.0),
            ] {
                let p = bisect_map(&c, throttle, speed);
                let eps = c.map_error_offset
                    + c.map_error_load * (p / 101.325 - 0.5)
                    + c.map_error_speed * (speed - 2500.0) / 2000.0;
                let u = base_fuel_map(&c, p, speed);
                let (_, truth) = run(&c, throttle, speed, &vec![u; 400]);
                let lambda = truth[399];
                assert!((lambda - 1.0 / (1.0 + eps)).abs() < 1e-6, "{name}");
                assert!((0.94..=1.06).contains(&lambda), "{name}: {lambda}");
            }
        }
    }

    #[test]
    fn bad_configuration_and_slices_are_typed_errors() {
        let bad = EngineConfig {
            substeps: 0,
            ..EngineConfig::default()
        };
        let cycle = DriveCycle::constant(10.0, 2000.0, 1).unwrap();
        assert!(matches!(
            Engine::new(bad, cycle.clone(), 0),
            Err(EngineError::Parameter {
                name: "substeps",
                ..
            })
        ));
        let nan = EngineConfig {
            film_x_base: f64::NAN,
            ..EngineConfig::default()
        };
        assert!(nan.validate().is_err());
        let mut e = Engine::new(EngineConfig::default(), cycle, 0).unwrap();
        assert!(matches!(
            e.step(5.0, &mut [0.0; 4]),
            Err(PlantError::Failed { step: 0, .. })
        ));
    }
}
