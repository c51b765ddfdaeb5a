//! `mmnarx.Controller`: the model-based controller of `mmnarx control` (inversion feedforward,
//! nonlinear PID, anti-windup), stepped from Python one sample at a time.

use std::path::PathBuf;

use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller as Law, Weighting};
use mmnarx::control::law::ControlLaw;
use mmnarx::schedule::mixing::Switching;
use mmnarx::tune::{self, TuneOptions, tune_from};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::errors::{self, value_error};
use crate::model::Model;
use crate::options;

/// The reference at one step: its value now, or its values from now on (a preview).
#[derive(FromPyObject)]
enum Reference<'py> {
    Now(f64),
    FromNow(PyReadonlyArray1<'py, f64>),
}

/// The model-based controller of `mmnarx control` for `model` and the control bounds
/// `[u_min, u_max]`: `step` takes the measurements at sample k and returns the control u(k).
///
/// Its settings are the tuning file `tuning` written by `mmnarx tune` for this model and these
/// bounds or, without one, tuned on the model alone (as `mmnarx control` without `--tuning`,
/// for the reference `reference` if given); `poles` replaces the tuned error pole by designed
/// discrete-time error poles, `switching="hierarchical"` switches between the modes instead of
/// mixing them.
#[pyclass(module = "mmnarx")]
pub struct Controller {
    law: Law,
    output: String,
    /// The measurements after the output, by name (interned once).
    keys: Vec<Py<PyString>>,
    /// The measurement vector: the output, then `keys`' values.
    measurements: Vec<f64>,
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (model, u_min, u_max, poles=None, tuning=None, switching=None, reference=None))]
    #[allow(clippy::too_many_arguments)] // one keyword argument per setting
    fn new(
        py: Python<'_>,
        model: &Model,
        u_min: f64,
        u_max: f64,
        poles: Option<Vec<f64>>,
        tuning: Option<PathBuf>,
        switching: Option<&str>,
        reference: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let multi = model.multi();
        let bounds = Bounds::new(u_min, u_max).map_err(|e| errors::control(e.into()))?;
        let weighting = match options::switching(switching)? {
            Switching::Mixing => Weighting::Mixing,
            Switching::Hierarchical => Weighting::Hierarchical,
        };
        if weighting == Weighting::Hierarchical && multi.partition().is_none() {
            return Err(value_error(
                "switching='hierarchical' applies to a multiple model, but this is a single model",
            ));
        }
        let tuning = match tuning {
            Some(path) => {
                let t = tune::load(&path).map_err(errors::tune)?;
                t.check(multi, bounds)
                    .map_err(|e| value_error(format!("{}: {e}", path.display())))?;
                t
            }
            None => py
                .detach(|| {
                    tune_from(
                        multi,
                        None,
                        reference.as_deref(),
                        bounds,
                        TuneOptions::default(),
                        None,
                    )
                })
                .map_err(errors::tune)?,
        };
        let mut settings = tuning.settings(bounds, weighting).map_err(errors::tune)?;
        if let Some(p) = poles {
            // designed poles replace the tuned pole, which also set the disturbance filter
            settings.poles = p;
            settings.disturbance_filter = None;
        }
        let first = &multi.modes()[0];
        let output = first.signals[0].name.clone();
        let mut names: Vec<String> = vec![output.clone()];
        let inputs = first.signals.iter().skip(2).map(|s| s.name.as_str());
        let schedule = multi.partition().into_iter().flat_map(|p| p.columns());
        for name in inputs.chain(schedule) {
            if !names.iter().any(|n| n == name) {
                names.push(name.to_owned());
            }
        }
        let law = Law::new(multi.modes(), multi.partition().cloned(), settings, &names)
            .map_err(errors::control)?;
        let keys = names[1..]
            .iter()
            .map(|n| PyString::intern(py, n).unbind())
            .collect();
        Ok(Self {
            law,
            output,
            keys,
            measurements: vec![0.0; names.len()],
        })
    }

    /// The control u(k) for the measured output `y` at sample k, the reference `r` (its value
    /// now, or an array of its values from now on, which the inversion reads ahead) and the
    /// other measurements `inputs` (a dict with every name of `Controller.inputs`; others are
    /// ignored). Call it once per sample, in order. A NaN measurement holds the last value.
    #[pyo3(signature = (y, r, inputs=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        y: f64,
        r: Reference<'_>,
        inputs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<f64> {
        self.measurements[0] = y;
        for (slot, key) in self.measurements[1..].iter_mut().zip(&self.keys) {
            let key = key.bind(py);
            let value = inputs
                .and_then(|d| d.get_item(key).ok().flatten())
                .ok_or_else(|| {
                    value_error(format!(
                        "inputs has no '{key}': the controller needs {}",
                        self.keys
                            .iter()
                            .map(|k| format!("'{}'", k.bind(py)))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })?;
            *slot = value.extract()?;
        }
        let control = match &r {
            Reference::Now(now) => self.law.step(&self.measurements, std::slice::from_ref(now)),
            Reference::FromNow(ahead) => {
                let ahead = ahead
                    .as_slice()
                    .map_err(|e| value_error(format!("r: {e}")))?;
                if ahead.is_empty() {
                    return Err(value_error("r: an empty reference"));
                }
                self.law.step(&self.measurements, ahead)
            }
        };
        Ok(control.u)
    }

    /// The modelled output the controller tracks.
    #[getter]
    fn output(&self) -> &str {
        &self.output
    }

    /// The names `step` reads from its `inputs` dict.
    #[getter]
    fn inputs(&self, py: Python<'_>) -> Vec<String> {
        self.keys.iter().map(|k| k.bind(py).to_string()).collect()
    }

    /// The mixing weights of the modes at the last step.
    #[getter]
    fn weights(&self) -> Vec<f64> {
        self.law.weights().to_vec()
    }

    /// Steps at which the fallback PI replaced the inversion.
    #[getter]
    fn fallback_steps(&self) -> usize {
        self.law.fallback_steps()
    }
}
