//! Parameter mixing (11) onto the union structure of the local models, and the affine one-step
//! form (10) `ŷ(k+nk) = F(k) + G(k)·u(k)` that the feedforward (12) inverts.
//!
//! Local models fitted by one search share one term dictionary (each uses a prefix of it) and
//! one signal list, so their regressors are all drawn from one set: the **union structure**.
//! Mixing the parameters with the weights, `θ = Σ_m s̃_m θ_m` (each `θ_m` padded with zeros onto
//! the union), gives one model whose output equals the weighted sum of the local outputs (9)
//! when the weights are frozen over the prediction: this is (11).
//!
//! The controller evaluates the regressors with the core's `mmnarx_core::model::Union` (the view
//! [`UnionModel::core`] gives), from a short history of the signals in which times after `k` hold
//! the model's own predictions of the output (a Smith-predictor arrangement for an input delay
//! `nk > 1`).

use crate::identify::data::is_copy_of;
use crate::identify::model::LocalModel;
use crate::identify::regressors::{Monomial, Regressor, Role, Signal};
use mmnarx_core::model as core;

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
    /// The same model in the core's form: regressors, the dictionary's factors and each term's
    /// range of them, and `thetas` row after row.
    core_regressors: Vec<core::Regressor>,
    factors: Vec<(usize, u32)>,
    terms: Vec<(usize, usize)>,
    flat_thetas: Vec<f64>,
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
        if let Some(copy) = control_copy(&first.signals) {
            return Err(ControlError::Model(format!(
                "the model reads '{copy}', a delayed copy of the control: the inversion solves for the control alone, so such a model is for simulation; fit one without it for control (the settings search never adds it to an invertible model)"
            )));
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
        let thetas: Vec<Vec<f64>> = models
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
        let core_regressors = regressors
            .iter()
            .map(|r| match *r {
                Regressor::Autoregressive { lag } => core::Regressor::Autoregressive { lag },
                Regressor::Term { term, lag } => core::Regressor::Term { term, lag },
                Regressor::Intercept => core::Regressor::Intercept,
            })
            .collect();
        let mut factors = Vec::new();
        let mut terms = Vec::with_capacity(dictionary.len());
        for m in &dictionary {
            let start = factors.len();
            factors.extend_from_slice(&m.factors);
            terms.push((start, factors.len()));
        }
        let flat_thetas = thetas.iter().flatten().copied().collect();
        Ok(Self {
            signals: first.signals.clone(),
            dictionary,
            regressors,
            thetas,
            nk,
            max_lag,
            core_regressors,
            factors,
            terms,
            flat_thetas,
        })
    }

    /// The model as the controller core reads it.
    pub fn core(&self) -> core::Union<'_> {
        core::Union {
            regressors: &self.core_regressors,
            factors: &self.factors,
            terms: &self.terms,
            thetas: &self.flat_thetas,
            nk: self.nk,
            program: core::Program::NONE,
        }
    }

    /// Parameter mixing (11): `theta = Σ_m weights[m]·θ_m` on the union structure.
    pub fn mix(&self, weights: &[f64], theta: &mut [f64]) {
        self.core().mix(weights, theta);
    }
}

/// The first signal of `signals` that is a delayed copy (`NAME@D`) of the control, if any.
fn control_copy(signals: &[Signal]) -> Option<&str> {
    let control = signals.iter().find(|s| s.role == Role::Control)?;
    signals
        .iter()
        .filter(|s| s.role == Role::Input)
        .map(|s| s.name.as_str())
        .find(|name| is_copy_of(name, &control.name))
}
