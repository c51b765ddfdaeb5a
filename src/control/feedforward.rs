//! Parameter mixing (11) onto the union structure of the local models, and the affine one-step
//! form (10) `ŷ(k+nk) = F(k) + G(k)·u(k)` that the feedforward (12) inverts.
//!
//! Local models fitted by one search share one term dictionary (each uses a prefix of it) and
//! one signal list, so their regressors are all drawn from one set: the **union structure**.
//! Mixing the parameters with the weights, `θ = Σ_m s̃_m θ_m` (each `θ_m` padded with zeros onto
//! the union), gives one model whose output equals the weighted sum of the local outputs (9)
//! when the weights are frozen over the prediction: this is (11).
//!
//! Regressors are evaluated from a short history of the signals (`History`), in which times
//! after `k` hold the model's own predictions of the output (a Smith-predictor arrangement for an
//! input delay `nk > 1`).

use crate::identify::model::LocalModel;
use crate::identify::regressors::{Monomial, Regressor, Signal};

use super::ControlError;

/// The union of the local models' regressors and each model's θ placed onto it.
#[derive(Debug, Clone)]
pub struct UnionModel {
    /// Common signals (0 output, 1 control, 2.. inputs).
    pub signals: Vec<Signal>,
    /// The longest dictionary; every local model uses a prefix of it.
    pub dictionary: Vec<Monomial>,
    /// Union regressors.
    pub regressors: Vec<Regressor>,
    /// `thetas[m][j]`: local model m's parameter of union regressor j (0 where it has none).
    pub thetas: Vec<Vec<f64>>,
    /// Common input delay nk ≥ 1.
    pub nk: usize,
    /// Largest lag of any regressor.
    pub max_lag: usize,
}

impl UnionModel {
    /// Places the local models onto their union structure. They must share the signal list and
    /// one dictionary (prefixes of each other) and have the same input delay `nk ≥ 1` (the
    /// inversion needs one instant at which the control first acts; search `nk` jointly).
    ///
    /// ```
    /// # use mmnarx::identify::model::{ErrorKind, Indices, LocalModel, Range};
    /// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
    /// use mmnarx::control::feedforward::UnionModel;
    /// # let signals = vec![Signal { name: "y".into(), role: Role::Output },
    /// #                    Signal { name: "u".into(), role: Role::Control }];
    /// # let ix = Indices { j: 0.0, e_m: 0.0, eta: 0.0, kappa: 0.0, error: ErrorKind::Simulation, samples: 0 };
    /// # let r = Range { min: 0.0, max: 1.0 };
    /// let model = |n, theta: Vec<f64>| LocalModel {
    ///     signals: signals.clone(), dictionary: dictionary(&[1], 1),
    ///     structure: Structure { n, p: 0, nk: 1, l: 1, intercept: false },
    ///     theta, indices: ix, ranges: vec![r, r] };
    /// // y = 0.5 y(k-1) + u(k-1)  and  y = 0.2 y(k-1) − 0.1 y(k-2) + 2 u(k-1)
    /// let union = UnionModel::new(&[model(1, vec![0.5, 1.0]), model(2, vec![0.2, -0.1, 2.0])])?;
    /// assert_eq!(union.regressors.len(), 3);
    /// let mut theta = vec![0.0; 3];
    /// union.mix(&[0.5, 0.5], &mut theta);
    /// // (11): halfway between, the missing y(k-2) of the first model counting as 0
    /// assert_eq!(theta, [0.35, 1.5, -0.05]);
    /// # Ok::<(), mmnarx::control::ControlError>(())
    /// ```
    pub fn new(models: &[LocalModel]) -> Result<Self, ControlError> {
        let first = models
            .first()
            .ok_or_else(|| ControlError::Model("no local model".into()))?;
        let nk = first.structure.nk;
        if nk == 0 {
            return Err(ControlError::Model(
                "the model has direct feed-through (nk = 0); model-inversion control needs an input delay nk ≥ 1".into(),
            ));
        }
        let mut dictionary = first.dictionary.clone();
        for (m, model) in models.iter().enumerate() {
            if model.signals != first.signals {
                return Err(ControlError::Model(format!(
                    "local model {} uses other signals than model 1",
                    m + 1
                )));
            }
            if model.structure.nk != nk {
                return Err(ControlError::DelaysDiffer {
                    first: nk,
                    other: model.structure.nk,
                });
            }
            let (short, long) = if model.dictionary.len() <= dictionary.len() {
                (&model.dictionary, &dictionary)
            } else {
                (&dictionary, &model.dictionary)
            };
            if long[..short.len()] != short[..] {
                return Err(ControlError::Model(
                    "local models do not share one term dictionary".into(),
                ));
            }
            if model.dictionary.len() > dictionary.len() {
                dictionary = model.dictionary.clone();
            }
        }
        let mut regressors: Vec<Regressor> = Vec::new();
        for model in models {
            for r in model.regressors() {
                if !regressors.contains(&r) {
                    regressors.push(r);
                }
            }
        }
        let thetas = models
            .iter()
            .map(|model| {
                let mut t = vec![0.0; regressors.len()];
                for (r, th) in model.regressors().iter().zip(&model.theta) {
                    if let Some(j) = regressors.iter().position(|u| u == r) {
                        t[j] = *th;
                    }
                }
                t
            })
            .collect();
        let max_lag = regressors.iter().map(Regressor::lag).max().unwrap_or(0);
        Ok(Self {
            signals: first.signals.clone(),
            dictionary,
            regressors,
            thetas,
            nk,
            max_lag,
        })
    }

    /// Parameter mixing (11): `theta = Σ_m weights[m]·θ_m` on the union structure.
    pub fn mix(&self, weights: &[f64], theta: &mut [f64]) {
        theta.iter_mut().for_each(|t| *t = 0.0);
        for (w, th) in weights.iter().zip(&self.thetas) {
            if *w != 0.0 {
                for (t, v) in theta.iter_mut().zip(th) {
                    *t += w * v;
                }
            }
        }
    }

    /// The union regressors evaluated at time `k + h` from `history`: `values[j]` is the part of
    /// regressor j that does not hold `u(k)`, `gains[j]` its coefficient of `u(k)` (non-zero only
    /// for terms that hold the control at instant `k`, which happens at `h = nk`). So a model
    /// output is `θ·values + (θ·gains)·u(k)`: (10).
    pub fn evaluate(&self, history: &History, h: usize, values: &mut [f64], gains: &mut [f64]) {
        let h = h as isize;
        for ((r, v), g) in self
            .regressors
            .iter()
            .zip(values.iter_mut())
            .zip(gains.iter_mut())
        {
            *g = 0.0;
            *v = match *r {
                Regressor::Autoregressive { lag } => history.at(0, h - lag as isize),
                Regressor::Intercept => 1.0,
                Regressor::Term { term, lag } => {
                    let off = h - lag as isize;
                    let m = &self.dictionary[term];
                    if off == 0 && m.power_of(1) > 0 {
                        *g = m.eval(|s| if s == 1 { 1.0 } else { history.at(s, 0) });
                        0.0
                    } else {
                        m.eval(|s| history.at(s, off))
                    }
                }
            };
        }
    }
}

impl UnionModel {
    /// The union regressors at time `k + h` from `history` with the control held at `v` from
    /// `k` on (`u(k + j) = v` for `j ≥ 0`), the other inputs held at their value at `k` beyond
    /// it, and the outputs after `k` read from the history's predictions: `θ·values` is then the
    /// model output at `k + h` under that held control. Used for the inversion over a horizon
    /// beyond the input delay.
    pub fn evaluate_held(&self, history: &History, h: usize, v: f64, values: &mut [f64]) {
        let h = h as isize;
        for (r, out) in self.regressors.iter().zip(values.iter_mut()) {
            *out = match *r {
                Regressor::Autoregressive { lag } => history.at(0, h - lag as isize),
                Regressor::Intercept => 1.0,
                Regressor::Term { term, lag } => {
                    let off = h - lag as isize;
                    self.dictionary[term].eval(|s| match s {
                        0 => history.at(0, off),
                        1 if off >= 0 => v,
                        _ => history.at(s, off.min(0)),
                    })
                }
            };
        }
    }
}

/// A short window of signal values around the current instant `k`: `at(s, off)` is signal `s` at
/// `k + off`. For `off ≤ 0` it is measured (or, for the control, sent); for `off > 0` only the
/// output exists, as the model's own prediction.
#[derive(Debug, Clone)]
pub struct History {
    past: Vec<Vec<f64>>,
    future: Vec<f64>,
}

impl History {
    /// Room for `depth` past samples (`k, k−1, …, k−depth+1`) of `signals` signals and `ahead`
    /// predicted outputs (`k+1 … k+ahead`).
    pub fn new(signals: usize, depth: usize, ahead: usize) -> Self {
        Self {
            past: vec![vec![0.0; depth.max(1)]; signals],
            future: vec![0.0; ahead],
        }
    }

    /// Signal `s` at `k + off`.
    #[inline]
    pub fn at(&self, s: usize, off: isize) -> f64 {
        if off > 0 {
            self.future[off as usize - 1]
        } else {
            self.past[s][(-off) as usize]
        }
    }

    /// Shifts every signal one sample into the past (the current slot keeps its old value until
    /// written).
    pub fn shift(&mut self) {
        for row in &mut self.past {
            row.rotate_right(1);
        }
    }

    /// Writes signal `s` at `k + off` (`off ≤ 0`: history; `off > 0`: a predicted output).
    pub fn set(&mut self, s: usize, off: isize, value: f64) {
        if off > 0 {
            self.future[off as usize - 1] = value;
        } else {
            self.past[s][(-off) as usize] = value;
        }
    }

    /// Fills the whole past of signal `s` with `value` (a steady start).
    pub fn fill(&mut self, s: usize, value: f64) {
        self.past[s].iter_mut().for_each(|v| *v = value);
    }
}
