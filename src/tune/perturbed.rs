//! The identified mixed model run as a plant, with its input delay and control gain perturbed:
//! the plant a controller is tuned against when the real one must not be touched.
//!
//! With the weights `s̃(k+1)` of the schedule at `k + 1` (an output schedule reads the plant's own
//! `y(k)`), the output is the mixed one-step model (9) = (11)
//!
//! `y(k+1) = Σ_m s̃_m(k+1) Σ_j θ_mj φ̃_j(k+1)`,
//!
//! where `φ̃` is the union regressor vector with two perturbations: every factor `u(k+1−lag)` of
//! a control-holding term is read as `u(k+1−lag−δ)` (the input delay is `nk + δ`, `nk + δ ≥ 1`)
//! and every control-holding term's parameter is multiplied by the gain factor `g > 0` (the
//! model's control gain `G` of (10) becomes `g·G`). `δ = 0, g = 1` is the model itself.

use crate::control::ControlError;
use crate::control::feedforward::UnionModel;
use crate::identify::regressors::Regressor;
use crate::plants::{Plant, PlantError};
use crate::schedule::mixing::MultiModel;
use crate::schedule::partition::Partition;

/// Per schedule axis of `partition`, the model signal it reads (0: the output); empty without a
/// partition.
pub(crate) fn schedule_signals(
    union: &UnionModel,
    partition: Option<&Partition>,
) -> Result<Vec<usize>, ControlError> {
    let Some(p) = partition else {
        return Ok(Vec::new());
    };
    p.columns()
        .map(|c| {
            union
                .signals
                .iter()
                .position(|s| s.name == c)
                .ok_or_else(|| {
                    ControlError::Model(format!(
                        "the schedule column '{c}' is not a signal of the model"
                    ))
                })
        })
        .collect()
}

/// One member of the uncertainty set: input delay `nk + delay`, control gain × `gain`.
///
/// ```
/// use mmnarx::tune::perturbed::Perturbation;
/// assert_eq!(Perturbation::NOMINAL, Perturbation { delay: 0, gain: 1.0 });
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    /// Extra input delay δ in samples (negative: shorter).
    pub delay: isize,
    /// Factor `g > 0` on the control gain.
    pub gain: f64,
}

impl Perturbation {
    /// The model itself.
    pub const NOMINAL: Perturbation = Perturbation {
        delay: 0,
        gain: 1.0,
    };
}

/// Exogenous signals and initial values of one simulated run.
#[derive(Debug, Clone, PartialEq)]
pub struct Exogenous {
    /// `inputs[i]`: the whole record of model signal `i + 2` (one value per sample from `k = 0`;
    /// the last value is held past its end).
    pub inputs: Vec<Vec<f64>>,
    /// Output before and at `k = 0`.
    pub y0: f64,
    /// Control before `k = 0`.
    pub u0: f64,
    /// Output disturbance `d(k)` added to the measured output (not fed back into the model's
    /// own recursion); empty for none, held at its last value past its end.
    pub disturbance: Vec<f64>,
}

/// The perturbed mixed model as a [`Plant`]; see the module documentation. Measurements: the
/// output (plus the disturbance), then the model's other inputs in its signal order (the control is not measured).
///
/// ```
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// use mmnarx::plants::Plant;
/// use mmnarx::schedule::mixing::MultiModel;
/// use mmnarx::tune::perturbed::{Exogenous, Perturbation, PerturbedModel};
/// // y(k) = 0.5 y(k−1) + u(k−1)
/// let model = LocalModel {
///     signals: vec![Signal { name: "y".into(), role: Role::Output },
///                   Signal { name: "u".into(), role: Role::Control }],
///     dictionary: dictionary(&[1], 1),
///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
///     theta: vec![0.5, 1.0], indices: Default::default(),
///     ranges: vec![Range { min: -1.0, max: 1.0 }; 2] };
/// let exo = Exogenous { inputs: vec![], y0: 0.0, u0: 0.0, disturbance: vec![] };
/// // one sample more delay, twice the gain: u(k) first shows at k + 2, doubled
/// let p = Perturbation { delay: 1, gain: 2.0 };
/// let mut plant = PerturbedModel::new(&MultiModel::single(model), &exo, p, 10)?;
/// let mut y = [0.0];
/// plant.initial(&mut y)?;
/// plant.step(1.0, &mut y)?;
/// assert_eq!(y, [0.0]);
/// plant.step(0.0, &mut y)?;
/// assert_eq!(y, [2.0]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct PerturbedModel {
    union: UnionModel,
    partition: Option<Partition>,
    /// Per schedule axis: the signal it reads (0: the output at `k`).
    schedule: Vec<usize>,
    /// Per mode, θ on the union with the control-holding parameters scaled.
    thetas: Vec<Vec<f64>>,
    /// Per union regressor, whether it holds the control.
    holds_u: Vec<bool>,
    delay: isize,
    disturbance: Vec<f64>,
    names: Vec<String>,
    /// Signal columns by signal index, `pre` rows of history before `k = 0`.
    columns: Vec<Vec<f64>>,
    pre: usize,
    now: usize,
    weights: Vec<f64>,
    sched: Vec<f64>,
    theta: Vec<f64>,
}

impl PerturbedModel {
    /// The model perturbed by `p`, for runs of up to `steps` samples.
    pub fn new(
        model: &MultiModel,
        exogenous: &Exogenous,
        p: Perturbation,
        steps: usize,
    ) -> Result<Self, ControlError> {
        let union = UnionModel::new(model.modes())?;
        if !(p.gain.is_finite() && p.gain > 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "gain perturbation",
                value: p.gain,
                requirement: "must be a finite factor > 0",
            });
        }
        if (union.nk as isize) + p.delay < 1 {
            return Err(ControlError::InvalidParameter {
                name: "delay perturbation",
                value: p.delay as f64,
                requirement: "the perturbed input delay nk + δ must be at least 1",
            });
        }
        let inputs = union.signals.len().saturating_sub(2);
        if exogenous.inputs.len() != inputs {
            return Err(ControlError::Model(format!(
                "{} input records for a model with {inputs} inputs besides the control",
                exogenous.inputs.len()
            )));
        }
        let holds_u: Vec<bool> = union
            .regressors
            .iter()
            .map(|r| match *r {
                Regressor::Term { term, .. } => union
                    .dictionary
                    .get(term)
                    .is_some_and(|m| m.power_of(1) > 0),
                _ => false,
            })
            .collect();
        let thetas = union
            .thetas
            .iter()
            .map(|th| {
                th.iter()
                    .zip(&holds_u)
                    .map(|(t, &h)| if h { t * p.gain } else { *t })
                    .collect()
            })
            .collect();
        let partition = model.partition().cloned();
        let schedule = schedule_signals(&union, partition.as_ref())?;
        let pre = union.max_lag + p.delay.unsigned_abs() + 2;
        let len = pre + steps + 1;
        let mut columns = vec![vec![exogenous.y0; len], vec![exogenous.u0; len]];
        for x in &exogenous.inputs {
            let first = x
                .first()
                .copied()
                .ok_or_else(|| ControlError::Model("an exogenous input record is empty".into()))?;
            let last = x.last().copied().unwrap_or(first);
            let mut col = vec![first; pre];
            col.extend(x.iter().take(len - pre));
            col.resize(len, last);
            columns.push(col);
        }
        let names = union
            .signals
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != 1)
            .map(|(_, s)| s.name.clone())
            .collect();
        let modes = union.thetas.len();
        Ok(Self {
            sched: vec![0.0; schedule.len()],
            theta: vec![0.0; union.regressors.len()],
            weights: vec![if modes == 1 { 1.0 } else { 0.0 }; modes],
            union,
            partition,
            schedule,
            thetas,
            holds_u,
            delay: p.delay,
            disturbance: exogenous.disturbance.clone(),
            names,
            columns,
            pre,
            now: pre,
        })
    }

    fn write(&self, out: &mut [f64]) -> Result<(), PlantError> {
        if out.len() != self.names.len() {
            return Err(PlantError::Failed {
                step: self.now - self.pre,
                message: format!(
                    "{} measurement slots for {} signals",
                    out.len(),
                    self.names.len()
                ),
            });
        }
        let k = self.now - self.pre;
        let d = self
            .disturbance
            .get(k)
            .or(self.disturbance.last())
            .copied()
            .unwrap_or(0.0);
        out[0] = self.columns[0][self.now] + d;
        for (o, col) in out.iter_mut().skip(1).zip(&self.columns[2..]) {
            *o = col[self.now];
        }
        Ok(())
    }

    /// `φ̃_j` at row `k` (see the module documentation).
    fn regressor(&self, j: usize, k: usize) -> f64 {
        let cols = &self.columns;
        match self.union.regressors[j] {
            Regressor::Autoregressive { lag } => cols[0][k - lag],
            Regressor::Intercept => 1.0,
            Regressor::Term { term, lag } => {
                let shift = if self.holds_u[j] { self.delay } else { 0 };
                self.union.dictionary[term].eval(|s| {
                    if s == 1 {
                        cols[1][(k as isize - lag as isize - shift) as usize]
                    } else {
                        cols[s][k - lag]
                    }
                })
            }
        }
    }
}

impl Plant for PerturbedModel {
    fn signal_names(&self) -> &[String] {
        &self.names
    }

    fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
        self.write(out)
    }

    fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
        let next = self.now + 1;
        if next >= self.columns[0].len() {
            return Err(PlantError::Failed {
                step: self.now - self.pre,
                message: "the simulated run is longer than it was built for".into(),
            });
        }
        self.columns[1][self.now] = u;
        if let Some(p) = &self.partition {
            for (v, &s) in self.sched.iter_mut().zip(&self.schedule) {
                *v = if s == 0 {
                    self.columns[0][self.now]
                } else {
                    self.columns[s][next]
                };
            }
            // a non-finite schedule keeps the previous weights
            let _ = p.salience(&self.sched, &mut self.weights);
        }
        // parameter mixing (11) over the modes with a weight, then θᵀφ̃
        self.theta.iter_mut().for_each(|t| *t = 0.0);
        for (w, th) in self.weights.iter().zip(&self.thetas) {
            if *w != 0.0 {
                for (t, v) in self.theta.iter_mut().zip(th) {
                    *t += w * v;
                }
            }
        }
        let mut y = 0.0;
        for j in 0..self.union.regressors.len() {
            if self.theta[j] != 0.0 {
                y += self.theta[j] * self.regressor(j, next);
            }
        }
        self.columns[0][next] = y;
        self.now = next;
        self.write(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::model::{LocalModel, Range};
    use crate::identify::regressors::{Role, Signal, Structure, dictionary};
    use crate::schedule::partition::Axis;

    /// `y(k) = a y(k−1) + b u(k−nk) + c u(k−nk)·x(k−nk)`, signals y, u, x.
    fn model(a: f64, b: f64, c: f64, nk: usize) -> LocalModel {
        LocalModel {
            signals: vec![
                Signal {
                    name: "y".into(),
                    role: Role::Output,
                },
                Signal {
                    name: "u".into(),
                    role: Role::Control,
                },
                Signal {
                    name: "x".into(),
                    role: Role::Input,
                },
            ],
            dictionary: dictionary(&[1, 2], 2)[..3].to_vec(),
            structure: Structure {
                n: 1,
                p: 0,
                nk,
                l: 3,
                intercept: false,
            },
            // terms u, x, u·x
            theta: vec![a, b, 0.0, c],
            indices: Default::default(),
            ranges: vec![
                Range {
                    min: -9.0,
                    max: 9.0
                };
                3
            ],
        }
    }

    fn run(m: &MultiModel, x: Vec<f64>, p: Perturbation, u: &[f64]) -> Vec<f64> {
        let exo = Exogenous {
            inputs: vec![x],
            y0: 0.0,
            u0: 0.0,
            disturbance: Vec::new(),
        };
        let mut plant = PerturbedModel::new(m, &exo, p, u.len()).unwrap();
        let mut y = [0.0, 0.0];
        plant.initial(&mut y).unwrap();
        u.iter()
            .map(|&v| {
                plant.step(v, &mut y).unwrap();
                y[0]
            })
            .collect()
    }

    #[test]
    fn nominal_is_the_recursion_by_hand() {
        // y(k) = 0.5 y(k−1) + 2 u(k−2) + 1 u(k−2) x(k−2), x = 3 throughout: gain 5 per unit u
        let m = MultiModel::single(model(0.5, 2.0, 1.0, 2));
        let y = run(
            &m,
            vec![3.0; 10],
            Perturbation::NOMINAL,
            &[1.0, 0.0, 0.0, 0.0],
        );
        // u(0) = 1 shows first in y(2) = 5, then decays by 0.5
        assert_eq!(y, [0.0, 5.0, 2.5, 1.25]);
    }

    #[test]
    fn delay_and_gain_perturb_only_the_control_terms() {
        let m = MultiModel::single(model(0.5, 2.0, 1.0, 2));
        let p = Perturbation {
            delay: -1,
            gain: 0.5,
        };
        let y = run(&m, vec![3.0; 10], p, &[1.0, 0.0, 0.0]);
        // delay 1: y(1) = 0.5·5 = 2.5, then the autoregressive part is untouched
        assert_eq!(y, [2.5, 1.25, 0.625]);
        let p = Perturbation {
            delay: 2,
            gain: 1.0,
        };
        let y = run(&m, vec![3.0; 10], p, &[1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(y, [0.0, 0.0, 0.0, 5.0, 2.5]);
        // the input x keeps its own lag: a step of x at k = 1 with u held at 1
        let x = vec![0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let y = run(&m, x, p, &[1.0; 6]);
        // y(k) = 0.5 y(k−1) + u(k−4)(2 + x(k−2)); u(k−4) = 0 before k = 4
        assert_eq!(y[..4], [0.0, 0.0, 0.0, 3.0]);
    }

    #[test]
    fn modes_are_mixed_by_the_schedule() {
        let axis = Axis::new("x", vec![0.0], 1.0).unwrap();
        let p = Partition::new(vec![axis]).unwrap();
        let m = MultiModel::new(p, vec![model(0.0, 1.0, 0.0, 1), model(0.0, 3.0, 0.0, 1)]).unwrap();
        // x far below, at, far above the boundary: weights (1, 0), (½, ½), (0, 1)
        let y = run(
            &m,
            vec![-5.0, -5.0, 0.0, 5.0],
            Perturbation::NOMINAL,
            &[1.0; 3],
        );
        assert_eq!(y, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn impossible_perturbations_are_refused() {
        let m = MultiModel::single(model(0.5, 2.0, 0.0, 1));
        let exo = Exogenous {
            inputs: vec![vec![0.0]],
            y0: 0.0,
            u0: 0.0,
            disturbance: Vec::new(),
        };
        for p in [
            Perturbation {
                delay: -1,
                gain: 1.0,
            },
            Perturbation {
                delay: 0,
                gain: 0.0,
            },
            Perturbation {
                delay: 0,
                gain: f64::NAN,
            },
        ] {
            assert!(PerturbedModel::new(&m, &exo, p, 5).is_err(), "{p:?}");
        }
        let short = Exogenous {
            inputs: vec![],
            ..exo
        };
        assert!(PerturbedModel::new(&m, &short, Perturbation::NOMINAL, 5).is_err());
    }
}
