//! Penalty + projected-gradient anti-windup (14)–(18), and a safeguarded Newton iteration on the
//! same objective: the controller core's (`mmnarx_core::anti_windup`), whose setting errors
//! convert into [`ControlError`](super::ControlError).

pub use mmnarx_core::anti_windup::{
    AntiWindup, Bounds, Residual, Solver, beta_for_range, max_stable_gamma, newton, objective,
    objective_gradient, penalty, penalty_derivative, penalty_second_derivative, projected_gradient,
};
