//! The model's steady state: its static map from inputs and output to the control that holds
//! them, the map the PI baseline ([`PiController::around_map`]) runs around.
//!
//! [`PiController::around_map`]: crate::control::law::PiController::around_map

use crate::control::ControlError;
use crate::control::feedforward::UnionModel;
use crate::identify::regressors::Regressor;
use crate::schedule::mixing::MultiModel;
use crate::schedule::partition::Partition;

/// The mixed model at rest. With every signal held constant, output `y`, inputs `x`, the one-step
/// model is affine in the control, `f(y, u) = A(x, y) + G(x, y)·u`; the steady control that holds
/// `y` solves `f(y, u) = y`, and the steady gain is `dy/du = ∂f/∂u / (1 − ∂f/∂y)` (the implicit
/// function theorem on `f(y, u) − y = 0`, `∂f/∂y` by a central difference).
///
/// ```
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// use mmnarx::schedule::mixing::MultiModel;
/// use mmnarx::tune::baseline::SteadyMap;
/// // y(k) = 0.5 y(k−1) + 2 u(k−1): steady y = 4 u, so u = y / 4 and dy/du = 4
/// let model = LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![0.5, 2.0], indices: Default::default(),
///     ranges: vec![Range { min: -1.0, max: 1.0 }; 2] };
/// let map = SteadyMap::new(&MultiModel::single(model))?;
/// let mut w = map.scratch();
/// assert!((map.control(&[], 2.0, &mut w).unwrap() - 0.5).abs() < 1e-12);
/// assert!((map.gain(&[], 2.0, 0.5, &mut w).unwrap() - 4.0).abs() < 1e-6);
/// # Ok::<(), mmnarx::control::ControlError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SteadyMap {
    union: UnionModel,
    partition: Option<Partition>,
    /// Per schedule axis: the signal it reads (0: the output).
    schedule: Vec<usize>,
}

impl SteadyMap {
    /// The steady state of `model`.
    pub fn new(model: &MultiModel) -> Result<Self, ControlError> {
        let union = UnionModel::new(model.modes())?;
        let partition = model.partition().cloned();
        let schedule = super::perturbed::schedule_signals(&union, partition.as_ref())?;
        Ok(Self {
            union,
            partition,
            schedule,
        })
    }

    /// The working memory the methods take (allocated here once, so a map evaluated every sample
    /// allocates nothing).
    pub fn scratch(&self) -> Scratch {
        Scratch {
            weights: vec![0.0; self.union.thetas.len()],
            sched: vec![0.0; self.schedule.len()],
        }
    }

    /// `(A, G)` of `f(y, u) = A + G u` with every signal held: `inputs[i]` is model signal
    /// `i + 2`.
    fn affine(&self, inputs: &[f64], y: f64, scratch: &mut Scratch) -> Option<(f64, f64)> {
        let value = |s: usize| match s {
            0 => y,
            1 => 1.0,
            s => inputs.get(s - 2).copied().unwrap_or(f64::NAN),
        };
        let Scratch { weights, sched } = scratch;
        match &self.partition {
            Some(p) => {
                for (v, &s) in sched.iter_mut().zip(&self.schedule) {
                    *v = value(s);
                }
                p.salience(sched, weights).ok()?;
            }
            None => weights.iter_mut().for_each(|w| *w = 1.0),
        }
        let (mut a, mut g) = (0.0, 0.0);
        for (j, r) in self.union.regressors.iter().enumerate() {
            let theta: f64 = weights
                .iter()
                .zip(&self.union.thetas)
                .map(|(w, th)| w * th[j])
                .sum();
            match *r {
                Regressor::Autoregressive { .. } => a += theta * y,
                Regressor::Intercept => a += theta,
                Regressor::Term { term, .. } => {
                    let m = &self.union.dictionary[term];
                    let v = theta * m.eval(value);
                    if m.power_of(1) > 0 {
                        g += v;
                    } else {
                        a += v;
                    }
                }
            }
        }
        (a.is_finite() && g.is_finite()).then_some((a, g))
    }

    /// The steady control that holds the output at `y` with the inputs held at `inputs`
    /// (`None` where the model's control gain vanishes there or a value is not finite).
    pub fn control(&self, inputs: &[f64], y: f64, scratch: &mut Scratch) -> Option<f64> {
        let (a, g) = self.affine(inputs, y, scratch)?;
        let u = (y - a) / g;
        (g != 0.0 && u.is_finite()).then_some(u)
    }

    /// The steady gain `dy/du` at output `y` and control `u` (see the type's documentation).
    pub fn gain(&self, inputs: &[f64], y: f64, u: f64, scratch: &mut Scratch) -> Option<f64> {
        let h = 1e-6 * (1.0 + y.abs());
        let f = |yy: f64, w: &mut Scratch| self.affine(inputs, yy, w).map(|(a, g)| a + g * u);
        let (_, g) = self.affine(inputs, y, scratch)?;
        let fy = (f(y + h, scratch)? - f(y - h, scratch)?) / (2.0 * h);
        let gain = g / (1.0 - fy);
        gain.is_finite().then_some(gain)
    }
}

/// Working memory of [`SteadyMap`]'s methods ([`SteadyMap::scratch`]).
#[derive(Debug, Clone)]
pub struct Scratch {
    weights: Vec<f64>,
    sched: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::model::{LocalModel, Range};
    use crate::identify::regressors::{Role, Signal, Structure, dictionary};

    /// y(k) = 0.5 y(k−1) + u(k−1)·x(k−1) + 0.1 y(k−1)² (terms of u, x: u, x, u·x, x²; y²)
    fn model() -> LocalModel {
        let s = |n: &str, role| Signal {
            name: n.into(),
            role,
        };
        LocalModel {
            signals: vec![
                s("y", Role::Output),
                s("u", Role::Control),
                s("x", Role::Input),
            ],
            dictionary: dictionary(&[1, 2], 2)[..3].to_vec(),
            structure: Structure {
                n: 1,
                p: 0,
                nk: 1,
                l: 3,
                intercept: false,
            },
            theta: vec![0.5, 0.0, 0.0, 1.0],
            indices: Default::default(),
            ranges: vec![Range { min: 0.0, max: 2.0 }; 3],
        }
    }

    #[test]
    fn steady_control_and_gain_by_hand() {
        let map = SteadyMap::new(&MultiModel::single(model())).unwrap();
        let mut w = map.scratch();
        // y = 0.5 y + u x at rest: u = 0.5 y / x; y = 2, x = 4: u = 0.25; dy/du = x / 0.5 = 8
        let u = map.control(&[4.0], 2.0, &mut w).unwrap();
        assert!((u - 0.25).abs() < 1e-12);
        let g = map.gain(&[4.0], 2.0, u, &mut w).unwrap();
        assert!((g - 8.0).abs() < 1e-6, "{g}");
        // x = 0: no control gain
        assert!(map.control(&[0.0], 2.0, &mut w).is_none());
    }
}
