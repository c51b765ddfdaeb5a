//! `mmnarx.Model`: a model file's content, its free-run simulation, one-step prediction and fit
//! indices on columns from Python, and its JSON text (the model file of `mmnarx fit`).

use std::path::PathBuf;

use mmnarx::compare::{Scored, score};
use mmnarx::identify::IdentifyError;
use mmnarx::identify::model::ErrorKind;
use mmnarx::model_file::{self, ModelBody};
use mmnarx::schedule::mixing::{Adapt, MultiModel};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::data::Columns;
use crate::errors::{self, ModelFileError, value_error};
use crate::options;

/// An identified model: one local model, or local models mixed by a schedule. Written and read
/// as the model file of `mmnarx fit` (`save`, `load`, `to_json`, `from_json`).
#[pyclass(frozen, module = "mmnarx")]
pub struct Model {
    body: ModelBody,
    multi: MultiModel,
}

impl Model {
    /// The model of a model file's body.
    pub fn new(body: ModelBody) -> Self {
        let multi = body.clone().into_multi();
        Self { body, multi }
    }

    /// The model as a multiple model (one mode without a partition for a single model).
    pub fn multi(&self) -> &MultiModel {
        &self.multi
    }

    /// The model's output (`kind`) on `data`, scored from row `max(skip, largest lag)`.
    fn scored(
        &self,
        py: Python<'_>,
        data: &Bound<'_, PyAny>,
        skip: usize,
        kind: ErrorKind,
        switching: Option<&str>,
        adapt: Option<(f64, usize)>,
    ) -> PyResult<Scored> {
        let multiple = self.multi.partition().is_some();
        if !multiple && (switching.is_some() || adapt.is_some()) {
            return Err(value_error(
                "switching and adapt apply to a multiple model, but this is a single model",
            ));
        }
        let switching = options::switching(switching)?;
        let adapt = adapt.map(|(alpha, window)| Adapt { alpha, window });
        let names: Vec<&str> = self.multi.modes()[0]
            .signals
            .iter()
            .map(|s| s.name.as_str())
            .collect();
        let columns = Columns::read(data, &names)?;
        let slices = columns.slices();
        py.detach(|| score(&self.multi, &slices, skip, kind, switching, adapt))
            .map_err(errors::compare)
    }
}

/// A model file's error without the empty path of text parsed in memory.
fn text_error(e: IdentifyError) -> PyErr {
    match e {
        IdentifyError::ModelFile { message, .. } => ModelFileError::new_err(message),
        e => errors::identify(e),
    }
}

#[pymethods]
impl Model {
    /// The model of a model file's JSON text (as `to_json` writes it, or a file's content).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        model_file::parse(text).map(Self::new).map_err(text_error)
    }

    /// The model file's text, byte for byte what `mmnarx fit --out` writes.
    fn to_json(&self) -> PyResult<String> {
        model_file::to_text(&self.body).map_err(text_error)
    }

    /// Writes the model file (whole or not at all).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        model_file::save(&path, &self.body).map_err(errors::identify)
    }

    /// Free-run simulation on `data` (the model's columns) from its inputs alone, as
    /// `mmnarx simulate`: one value per row, NaN before the first scored row
    /// `max(skip, largest lag)`. A multiple model mixes its modes (`switching="mixing"`) or
    /// switches between them (`"hierarchical"`); `adapt=(alpha, window)` re-weights them online.
    #[pyo3(signature = (data, skip=0, switching=None, adapt=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        data: &Bound<'_, PyAny>,
        skip: usize,
        switching: Option<&str>,
        adapt: Option<(f64, usize)>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let Scored { start, output, .. } =
            self.scored(py, data, skip, ErrorKind::Simulation, switching, adapt)?;
        let mut y = output.y;
        y[..start].fill(f64::NAN);
        Ok(PyArray1::from_vec(py, y))
    }

    /// The fit of the free run (`error="simulation"`) or the one-step prediction
    /// (`"prediction"`) on `data` from row `max(skip, largest lag)`: a dict of `rmse` (= `J`),
    /// `max_abs_error` (= `e_m`), `nrmse`, `fit_percent`, `samples` and `skip` (the first
    /// scored row), the numbers `mmnarx simulate --json` prints.
    #[pyo3(signature = (data, skip=0, error=None, switching=None, adapt=None))]
    fn indices<'py>(
        &self,
        py: Python<'py>,
        data: &Bound<'_, PyAny>,
        skip: usize,
        error: Option<&str>,
        switching: Option<&str>,
        adapt: Option<(f64, usize)>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let kind = options::error_kind(error)?;
        let Scored { start, output, fit } = self.scored(py, data, skip, kind, switching, adapt)?;
        let d = PyDict::new(py);
        d.set_item("rmse", fit.rmse)?;
        d.set_item("max_abs_error", fit.max_abs_error)?;
        d.set_item("nrmse", fit.nrmse)?;
        d.set_item("fit_percent", fit.fit_percent)?;
        d.set_item("J", fit.rmse)?;
        d.set_item("e_m", fit.max_abs_error)?;
        d.set_item("samples", output.y.len() - start)?;
        d.set_item("skip", start)?;
        Ok(d)
    }

    /// `"single"` or `"multiple"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.body {
            ModelBody::Single { .. } => "single",
            ModelBody::Multiple { .. } => "multiple",
        }
    }

    /// The modelled output's column.
    #[getter]
    fn output(&self) -> String {
        self.multi.modes()[0].signals[0].name.clone()
    }

    /// The columns the model reads: the output, the control, then the other inputs.
    #[getter]
    fn signals(&self) -> Vec<String> {
        let first = &self.multi.modes()[0];
        first.signals.iter().map(|s| s.name.clone()).collect()
    }

    /// The regressor names of each mode, in θ's order.
    #[getter]
    fn terms(&self) -> Vec<Vec<String>> {
        self.multi.modes().iter().map(|m| m.term_names()).collect()
    }

    /// The parameters θ of each mode.
    #[getter]
    fn theta(&self) -> Vec<Vec<f64>> {
        self.multi.modes().iter().map(|m| m.theta.clone()).collect()
    }

    /// The largest lag: rows before it are the initial condition of a simulation.
    #[getter]
    fn max_lag(&self) -> usize {
        self.multi.max_lag()
    }

    fn __repr__(&self) -> String {
        format!(
            "<mmnarx.Model {} of '{}', {} mode(s), largest lag {}>",
            self.kind(),
            self.output(),
            self.multi.modes().len(),
            self.multi.max_lag()
        )
    }
}

/// Reads a model file written by `mmnarx fit` (or `Model.save`).
#[pyfunction]
pub fn load(path: PathBuf) -> PyResult<Model> {
    model_file::load(&path)
        .map(Model::new)
        .map_err(errors::identify)
}
