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
//! * [`settings_search`]: the settings of a fit chosen by blocked cross-validation of the free
//!   run.
//!
//! ## Quick start
//!
//! A record, a structure search on its last 30 %, the winner simulated free-run from the inputs:
//!
//! ```
//! use mmnarx::identify::data::Dataset;
//! use mmnarx::identify::search::{search, SearchSpec, Validation};
//! // y(k) = 0.7 y(k−1) + 0.5 u(k−1)
//! let u: Vec<f64> = (0..500).map(|k| ((k * 7919 % 17) as f64 - 8.0) / 8.0).collect();
//! let mut y = vec![0.0; 500];
//! for k in 1..500 { y[k] = 0.7 * y[k - 1] + 0.5 * u[k - 1]; }
//! let data = Dataset::new("log", vec!["u".into(), "y".into()], vec![u, y])?;
//! let model = search(&data, &SearchSpec::new("y", "u"), Validation::Fraction(0.3), &())?.model;
//! assert_eq!((model.structure.n, model.structure.nk), (1, 1));
//! let simulated = model.simulate(&model.columns(&data)?, 1);
//! assert!((simulated[499] - data.column("y")?[499]).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The crate's `examples/` go further, each in about 40 lines run by `cargo test`: `fit` (the
//! settings search on Cascaded Tanks, a model file written), `simulate` (validation on a test
//! record) and `control` (the built-in engine identified, tuned and regulated).
//!
//! Lower stages never import higher ones. The library never prints: it returns values and typed
//! errors, and the `mmnarx` binary formats them.

pub mod closed_loop;
pub mod compare;
pub mod control;
pub mod demo;
pub mod export;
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
