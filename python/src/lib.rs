//! The Python package `mmnarx`: the library's fit, simulation, model files and controller on
//! numpy arrays, with the model files and numbers of the `mmnarx` command line.
//!
//! ```python
//! import mmnarx
//! model = mmnarx.fit(train, y="lambda", u="u", inputs=["map", "speed"], nk=(1, 4))
//! y_sim = model.simulate(test, skip=10)          # NaN before the first scored row
//! ctl = mmnarx.Controller(model, u_min=0.5, u_max=20)
//! u = ctl.step(y=1.02, r=1.0, inputs={"map": 61.0, "speed": 2100.0})
//! ```
//!
//! Errors: `ValueError` for bad input (a missing column, a non-finite value, a wrong dtype, a
//! setting out of range), else a subclass of `mmnarx.Error` with the library's message.

mod controller;
mod data;
mod errors;
mod fit;
mod model;
mod options;

use pyo3::prelude::*;

/// Multiple-model NARX identification and model-inversion control (the `mmnarx` library).
#[pymodule]
#[pyo3(name = "mmnarx")]
fn mmnarx_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::add(m)?;
    m.add_class::<model::Model>()?;
    m.add_class::<controller::Controller>()?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(model::load, m)?)?;
    Ok(())
}
