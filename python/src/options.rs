//! Text options (`search="greedy"`, `switching="hierarchical"`): one of a fixed set of names.

use mmnarx::identify::model::ErrorKind;
use mmnarx::schedule::mixing::Switching;
use pyo3::prelude::*;

use crate::errors::value_error;

/// The value of a text option among `choices` (`None`: the first, the default).
pub fn choice<T: Copy>(given: Option<&str>, option: &str, choices: &[(&str, T)]) -> PyResult<T> {
    let Some(given) = given else {
        return Ok(choices[0].1);
    };
    choices
        .iter()
        .find(|(name, _)| *name == given)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = choices.iter().map(|(n, _)| *n).collect();
            value_error(format!(
                "{option}='{given}': choose one of {}",
                names.join(", ")
            ))
        })
}

/// `switching`: `"mixing"` (the default) or `"hierarchical"`.
pub fn switching(given: Option<&str>) -> PyResult<Switching> {
    choice(
        given,
        "switching",
        &[
            ("mixing", Switching::Mixing),
            ("hierarchical", Switching::Hierarchical),
        ],
    )
}

/// `error`: `"simulation"` (free-run, the default) or `"prediction"` (one step ahead).
pub fn error_kind(given: Option<&str>) -> PyResult<ErrorKind> {
    choice(
        given,
        "error",
        &[
            ("simulation", ErrorKind::Simulation),
            ("prediction", ErrorKind::Prediction),
        ],
    )
}
