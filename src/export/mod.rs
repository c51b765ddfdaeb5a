//! The controller taken out of the `mmnarx` process: C source that computes exactly what
//! [`Controller::step`](crate::control::controller::Controller) computes ([`c`]), and an FMI 2.0
//! co-simulation FMU built from it ([`fmu`]).
//!
//! Both take a [`ControllerSpec`]: the local models, their partition and the controller's
//! [`Settings`], the same three things [`Controller::new`] takes, and both refuse what
//! [`Controller::new`] refuses, with its error.

pub mod c;
mod compiler;
pub mod fmu;
mod regressors;
mod zip;

use std::path::PathBuf;

use thiserror::Error;

use crate::control::ControlError;
use crate::control::controller::{Controller, Settings};
use crate::identify::model::LocalModel;
use crate::schedule::partition::Partition;

pub use compiler::compile_shared;

/// Why a controller could not be exported.
#[derive(Debug, Error)]
pub enum ExportError {
    /// The controller itself cannot be built from these models and settings: the error
    /// [`Controller::new`] gives.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// Two FMU variables would have the same name.
    #[error("{0}")]
    Names(String),
    /// No C compiler could be run, or it failed.
    #[error("{0}")]
    Compiler(String),
    /// A file could not be written or read.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// What an export is made from: the arguments of [`Controller::new`] but the measurement
/// order, which the export defines ([`ControllerSpec::measurements`]).
#[derive(Debug, Clone, Copy)]
pub struct ControllerSpec<'a> {
    /// The local models (one for a single model).
    pub models: &'a [LocalModel],
    /// Their partition (`None` for a single model).
    pub partition: Option<&'a Partition>,
    /// The controller's settings.
    pub settings: &'a Settings,
}

impl ControllerSpec<'_> {
    /// The measurement order of the exported controller: the model's output, its other inputs
    /// (signals 2.. of the models, the control left out), then the scheduling variables that are
    /// not among them, each once.
    ///
    /// ```
    /// # use mmnarx::identify::model::{LocalModel, Range};
    /// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
    /// use mmnarx::control::anti_windup::Bounds;
    /// use mmnarx::control::controller::Settings;
    /// use mmnarx::export::ControllerSpec;
    /// let sig = |name: &str, role| Signal { name: name.into(), role };
    /// let model = LocalModel {
    ///     signals: vec![sig("y", Role::Output), sig("u", Role::Control), sig("x", Role::Input)],
    ///     dictionary: dictionary(&[1, 2], 1),
    ///     structure: Structure { n: 1, p: 0, nk: 1, l: 2, intercept: false },
    ///     theta: vec![0.5, 1.0, 0.1], indices: Default::default(),
    ///     ranges: vec![Range { min: 0.0, max: 1.0 }; 3],
    /// };
    /// let settings = Settings::new(Bounds::new(0.0, 1.0).unwrap());
    /// let spec = ControllerSpec { models: &[model], partition: None, settings: &settings };
    /// assert_eq!(spec.measurements(), ["y", "x"]);
    /// ```
    pub fn measurements(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        let signals = self.models.first().map_or(&[][..], |m| &m.signals[..]);
        let model_signals = signals
            .iter()
            .enumerate()
            .filter(|(s, _)| *s != 1)
            .map(|(_, sig)| sig.name.as_str());
        let schedule = self.partition.into_iter().flat_map(Partition::columns);
        for name in model_signals.chain(schedule) {
            if !names.iter().any(|n| n == name) {
                names.push(name.to_owned());
            }
        }
        names
    }

    /// The controller these settings make, reading [`ControllerSpec::measurements`]: what the
    /// export reproduces, and the check that it can be made at all.
    pub fn controller(&self) -> Result<Controller, ControlError> {
        Controller::new(
            self.models,
            self.partition.cloned(),
            self.settings.clone(),
            &self.measurements(),
        )
    }
}
