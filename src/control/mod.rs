//! Model-inversion control (10)–(18): the pieces the combined controller is built from.
//!
//! The control law of the paper has three parts:
//!
//! * **Feedforward (10)–(12).** The mixed one-step model is affine in the current control,
//!   `ŷ(k+1) = F(k) + G(k)·u(k)`, so it can be inverted for the control that makes the next output
//!   equal the target `y^r(k+1) + Σ_{i=0..z} A_i (y(k−i) − y^r(k−i))`. The tracking error then obeys
//!   `ε(k+1) = Σ A_i ε(k−i)`, stable in **discrete time** when the roots of
//!   `z^{z+1} − A_0 z^z − … − A_z` lie inside the unit circle; [`poles`] builds the `A_i` from
//!   desired error poles.
//! * **Feedback (13).** A nonlinear PID, `u_fb = k_1 e + k_2 Σe + k_3 (e(k) − e(k−1)) +
//!   k_4 sign(e) + k_5 e³`, with the derivative term corrected to a first difference and an integrator
//!   that does not wind up at a bound: [`pid`].
//! * **Anti-windup (14)–(18).** The control is the minimiser over `[u_min, u_max]` of
//!   `Q(Θ) = ½ δ(Θ)² + φ(Θ)`, `δ` the residual of the inverted model and `φ` an exponential
//!   barrier; the paper's projected gradient (18) and a safeguarded Newton iteration on the same
//!   objective: [`anti_windup`].
//!
//! Every controller implements the control law of [`law`] ([`law::ControlLaw`]), as does the
//! plain PI baseline there; [`crate::closed_loop`] runs a law against a plant.
//!
//! Everything evaluated per sample is allocation-free and returns finite values.

pub mod anti_windup;
pub mod controller;
pub mod feedforward;
pub mod law;
pub mod pid;
pub mod poles;

use crate::text::Short;
use thiserror::Error;

/// Why a controller piece could not be built from the given settings.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// A desired error pole is not strictly inside the unit circle (or is not finite).
    #[error(
        "error pole {index} has modulus {}: discrete-time error poles need |p| < 1",
        Short(*.modulus)
    )]
    UnstablePole {
        /// Position of the pole in the list given.
        index: usize,
        /// Its modulus `|p|` (NaN when the pole is not finite).
        modulus: f64,
    },
    /// The local models have different input delays: the inversion needs one instant at which
    /// the control first acts.
    #[error(
        "local models have different input delays (nk = {first} and {other}); fit them with one input delay searched jointly for all modes for control"
    )]
    DelaysDiffer {
        /// The first model's delay.
        first: usize,
        /// Another model's delay.
        other: usize,
    },
    /// No error pole was given.
    #[error("at least one error pole is needed (give 0 for dead-beat error dynamics)")]
    NoPoles,
    /// A control bound is not finite or the bounds are not ordered `u_min < u_max`.
    #[error(
        "invalid control bounds [{}, {}]: need finite u_min < u_max",
        Short(*.u_min),
        Short(*.u_max)
    )]
    InvalidBounds {
        /// The lower bound given.
        u_min: f64,
        /// The upper bound given.
        u_max: f64,
    },
    /// A setting is out of its admissible range.
    #[error("invalid {name} = {}: {requirement}", Short(*.value))]
    InvalidParameter {
        /// Which setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The model cannot be inverted as given (no input delay, modes that disagree, ...).
    #[error("{0}")]
    Model(String),
    /// A signal the controller needs is not among the plant's measurements.
    #[error(
        "the plant does not measure '{name}', which the controller needs (it measures: {present})"
    )]
    MissingSignal {
        /// The signal.
        name: String,
        /// What the plant measures, comma-separated.
        present: String,
    },
}

/// The core's setting errors are the controller's.
impl From<mmnarx_core::Error> for ControlError {
    fn from(e: mmnarx_core::Error) -> Self {
        match e {
            mmnarx_core::Error::InvalidBounds { u_min, u_max } => {
                ControlError::InvalidBounds { u_min, u_max }
            }
            mmnarx_core::Error::InvalidParameter {
                name,
                value,
                requirement,
            } => ControlError::InvalidParameter {
                name,
                value,
                requirement,
            },
        }
    }
}
