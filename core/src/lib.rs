//! The per-sample step of the mmnarx mixed-model inversion controller, compiled without `std`
//! and without allocation: salience (6)–(7) and hierarchical switching, parameter mixing (11),
//! the inversion (10)–(12) with the delay predictor and an optional horizon, the nonlinear PID
//! (13), the anti-windup (14)–(18), the re-weighting (8) and the fallback PI.
//!
//! Everything works on storage the caller provides: the model as slices ([`model::Union`]), the
//! state as mutable slices sized at construction ([`controller::State`]), so the same step runs
//! from the `mmnarx` crate (which builds, checks and owns that storage) and from a bare-metal
//! target with static arrays. Nothing here allocates or panics on the values a step receives.
//!
//! With the default `libm` feature the exponential, logarithm and square root come from `libm`;
//! with `std` from the standard library.

#![no_std]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod anti_windup;
pub mod controller;
pub mod math;
pub mod model;
pub mod pid;
pub mod schedule;

use core::fmt;

/// A setting the core cannot use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Error {
    /// A control bound is not finite or the bounds are not ordered `u_min < u_max`.
    InvalidBounds {
        /// The lower bound given.
        u_min: f64,
        /// The upper bound given.
        u_max: f64,
    },
    /// A setting is out of its admissible range.
    InvalidParameter {
        /// Which setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidBounds { u_min, u_max } => write!(
                f,
                "invalid control bounds [{u_min}, {u_max}]: need finite u_min < u_max"
            ),
            Error::InvalidParameter {
                name,
                value,
                requirement,
            } => write!(f, "invalid {name} = {value}: {requirement}"),
        }
    }
}

impl core::error::Error for Error {}
