//! The exceptions: `ValueError` for bad input, `mmnarx.Error` and its subclasses for what the
//! library refuses or fails at, each with the library's message.

use mmnarx::compare::CompareError;
use mmnarx::control::ControlError as LibraryControlError;
use mmnarx::identify::IdentifyError;
use mmnarx::schedule::spec::MultiFitError;
use mmnarx::settings_search::AutoError;
use mmnarx::tune::TuneError;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    mmnarx,
    Error,
    PyException,
    "Base class of the errors of mmnarx."
);
pyo3::create_exception!(
    mmnarx,
    FitError,
    Error,
    "No model could be identified with these settings on this data."
);
pyo3::create_exception!(
    mmnarx,
    ModelFileError,
    Error,
    "A model file (or its JSON text) could not be read, parsed or written."
);
pyo3::create_exception!(
    mmnarx,
    SimulationError,
    Error,
    "The model's output stopped being finite on this data."
);
pyo3::create_exception!(
    mmnarx,
    ControlError,
    Error,
    "The controller cannot be built for this model, or could not be tuned."
);

/// Adds the exception classes to the module.
pub fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("FitError", py.get_type::<FitError>())?;
    m.add("ModelFileError", py.get_type::<ModelFileError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("ControlError", py.get_type::<ControlError>())?;
    Ok(())
}

/// A `ValueError` with `message`.
pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// Data and settings errors are bad input; a model file error is a [`ModelFileError`]; the rest
/// is a [`FitError`].
pub fn identify(e: IdentifyError) -> PyErr {
    let message = e.to_string();
    match e {
        IdentifyError::Data(_) | IdentifyError::Spec(_) => value_error(message),
        IdentifyError::ModelFile { .. } | IdentifyError::InvalidModel(_) => {
            ModelFileError::new_err(message)
        }
        _ => FitError::new_err(message),
    }
}

/// A multiple-model fit's error: bad boundaries or a schedule column the model does not read are
/// bad input, the single-model machinery's errors as in [`identify`], the rest a [`FitError`].
pub fn multi_fit(e: MultiFitError) -> PyErr {
    match e {
        MultiFitError::Identify(e) => identify(e),
        e @ (MultiFitError::Partition(_) | MultiFitError::UnknownSchedule { .. }) => {
            value_error(e.to_string())
        }
        e => FitError::new_err(e.to_string()),
    }
}

/// The settings search's error: a record too short for its protocol or a schedule column named
/// twice is bad input, the single-model machinery's errors as in [`identify`], the rest a
/// [`FitError`].
pub fn auto(e: AutoError) -> PyErr {
    match e {
        AutoError::Identify(e) => identify(e),
        e @ (AutoError::TooShort(_) | AutoError::RepeatedSchedule { .. }) => {
            value_error(e.to_string())
        }
        e => FitError::new_err(e.to_string()),
    }
}

/// Nothing left to score or columns that do not fit the model are bad input; a diverged output
/// is a [`SimulationError`].
pub fn compare(e: CompareError) -> PyErr {
    match e {
        CompareError::Diverged { .. } => SimulationError::new_err(e.to_string()),
        e => value_error(e.to_string()),
    }
}

/// Bad bounds, poles, parameters or a missing signal are bad input; a model the controller
/// cannot invert is a [`ControlError`].
pub fn control(e: LibraryControlError) -> PyErr {
    match e {
        LibraryControlError::InvalidBounds { .. }
        | LibraryControlError::InvalidParameter { .. }
        | LibraryControlError::NoPoles
        | LibraryControlError::UnstablePole { .. }
        | LibraryControlError::MissingSignal { .. } => value_error(e.to_string()),
        e => ControlError::new_err(e.to_string()),
    }
}

/// A tuning that cannot be read, does not belong to the model or cannot be made is a
/// [`ControlError`] (the controller's own errors as in [`control`]).
pub fn tune(e: TuneError) -> PyErr {
    match e {
        TuneError::Control(e) => control(e),
        e => ControlError::new_err(e.to_string()),
    }
}
