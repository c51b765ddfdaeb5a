//! # mmnarx
//!
//! Multiple-model NARX identification and model-inversion control of nonlinear plants, after
//! Kolyubin, Efimov, Nikiforov and Bobtsov, *Control of Nonlinear Systems Using Multiple Model
//! Black-Box Identification*. The crate follows the paper's four stages, one module tree each:
//!
//! * [`identify`]: local NARX models affine in the control (1)–(3), least squares (4), the
//!   indices J, e_m, η, κ (5) and the exhaustive structure search (steps 1–11);
//! * [`schedule`]: partitions and trapezoidal salience (6)–(7), per-mode local models, online
//!   re-weighting (8), the mixed output (9) and hierarchical switching;
//! * [`control`]: parameter mixing (11), feedforward inversion (12), the nonlinear PID (13) and
//!   the penalty + projected-gradient anti-windup (14)–(18);
//! * [`compare`]: a model against a record — fit indices, residual whiteness and
//!   cross-correlation tests, parameter standard errors;
//! * [`plants`] and [`closed_loop`]: plant models (an engine air-to-fuel-ratio model first), the
//!   closed-loop runner and the index J_u (19).
//!
//! Lower stages never import higher ones. The library never prints: it returns values and typed
//! errors, and the `mmnarx` binary formats them.

pub mod closed_loop;
pub mod compare;
pub mod control;
#[cfg(feature = "report")]
pub mod demo;
pub mod identify;
pub mod json_float;
pub mod model_file;
pub mod output_file;
pub mod plants;
pub mod progress;
#[cfg(feature = "report")]
pub mod report;
pub mod schedule;
pub mod settings_search;
pub mod text;
pub mod tune;
