//! Nonlinear PID feedback (13), with the derivative term corrected to a first difference: the
//! controller core's (`mmnarx_core::pid`), whose setting errors convert into
//! [`ControlError`](super::ControlError).

pub use mmnarx_core::pid::{NonlinearPid, PidGains, Saturation};
