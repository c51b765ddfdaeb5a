//! The JSON model file: a public contract, documented in `docs/model-format.md`.
//!
//! ```json
//! { "format": "mmnarx-model", "version": 1, "tool_version": "0.1.0",
//!   "kind": "single", "terms": ["y(k-1)", "u(k-1)"], "model": { … } }
//! { "format": "mmnarx-model", "version": 1, "tool_version": "0.1.0",
//!   "kind": "multiple", "terms": [[…], …], "model": { "partition": …, "sources": […], "modes": […] } }
//! ```
//!
//! Numbers are written in shortest round-trip form and parsed exactly, so a model round-trips
//! bit for bit. Files are written to a temporary file and renamed into place, so an error never
//! leaves a partial model file behind.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::identify::IdentifyError;
use crate::identify::model::LocalModel;
use crate::schedule::mixing::MultiModel;

/// The `format` tag every model file carries.
pub const FORMAT: &str = "mmnarx-model";
/// The newest format version this build reads and the one it writes.
pub const VERSION: u32 = 1;

/// What a model file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ModelBody {
    /// One local model.
    Single {
        /// Regressor names in θ's order (checked against the structure on load).
        terms: Vec<String>,
        /// The model.
        model: LocalModel,
    },
    /// Local models mixed by a schedule (validated on load: one model per mode, shared
    /// signals, schedule sources matching the partition's columns).
    Multiple {
        /// Regressor names of each mode, in θ's order.
        terms: Vec<Vec<String>>,
        /// The model.
        model: MultiModel,
    },
}

impl ModelBody {
    /// A single-model body with its term names filled in.
    pub fn single(model: LocalModel) -> Self {
        ModelBody::Single {
            terms: model.term_names(),
            model,
        }
    }

    /// A multiple-model body with its term names filled in.
    pub fn multiple(model: MultiModel) -> Self {
        ModelBody::Multiple {
            terms: model.modes().iter().map(LocalModel::term_names).collect(),
            model,
        }
    }

    /// The body for a fitted [`MultiModel`]: multiple with a partition, else single (the one
    /// mode a fit without a schedule returns).
    pub fn from_multi(model: MultiModel) -> Self {
        match model.partition() {
            Some(_) => ModelBody::multiple(model),
            None => ModelBody::single(model.modes()[0].clone()),
        }
    }

    /// The model as a [`MultiModel`] (a single model becomes [`MultiModel::single`]).
    pub fn into_multi(self) -> MultiModel {
        match self {
            ModelBody::Single { model, .. } => MultiModel::single(model),
            ModelBody::Multiple { model, .. } => model,
        }
    }

    /// Checks everything a corrupt or hand-edited file could get wrong.
    pub fn validate(&self) -> Result<(), IdentifyError> {
        match self {
            ModelBody::Single { terms, model } => {
                model.validate()?;
                if *terms != model.term_names() {
                    return Err(IdentifyError::InvalidModel(
                        "the term names do not match the model structure".into(),
                    ));
                }
                Ok(())
            }
            ModelBody::Multiple { terms, model } => {
                model
                    .validate()
                    .map_err(|e| IdentifyError::InvalidModel(e.to_string()))?;
                let names: Vec<Vec<String>> =
                    model.modes().iter().map(LocalModel::term_names).collect();
                if *terms != names {
                    return Err(IdentifyError::InvalidModel(
                        "the term names do not match the local models' structures".into(),
                    ));
                }
                Ok(())
            }
        }
    }
}

#[derive(Serialize, Deserialize)]
struct Envelope {
    format: String,
    version: u32,
    tool_version: String,
    #[serde(flatten)]
    body: serde_json::Value,
}

/// Writes `body` to `path` as JSON, whole or not at all ([`crate::output_file`]).
///
/// ```
/// # use mmnarx::identify::{data::Dataset, search::{search, SearchSpec, Validation}};
/// use mmnarx::model_file::{load, save, ModelBody};
/// # let u: Vec<f64> = (0..200).map(|k| ((k * 31 % 7) as f64) - 3.0).collect();
/// # let mut y = vec![0.0; 200];
/// # for k in 1..200 { y[k] = 0.3 * y[k - 1] + u[k - 1]; }
/// # let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// # let model = search(&data, &SearchSpec::new("y", "u"), Validation::Fraction(0.3), &())?.model;
/// let path = std::env::temp_dir().join("mmnarx-doc-model.json");
/// save(&path, &ModelBody::single(model.clone()))?;
/// assert_eq!(load(&path)?, ModelBody::single(model));
/// # std::fs::remove_file(&path).ok();
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn save(path: &Path, body: &ModelBody) -> Result<(), IdentifyError> {
    let err = |message: String| IdentifyError::ModelFile {
        path: path.to_path_buf(),
        message,
    };
    let text = to_text(body).map_err(|e| match e {
        IdentifyError::ModelFile { message, .. } => err(message),
        other => other,
    })?;
    crate::output_file::write(path, |out| out.write_all(text.as_bytes()))
        .map_err(|e| err(format!("cannot write: {e}")))
}

/// The text of the model file [`save`] writes: the envelope and `body` as pretty JSON, with a
/// final newline. Errors carry an empty path.
///
/// ```
/// # use mmnarx::identify::{data::Dataset, search::{search, SearchSpec, Validation}};
/// use mmnarx::model_file::{parse, to_text, ModelBody};
/// # let u: Vec<f64> = (0..200).map(|k| ((k * 31 % 7) as f64) - 3.0).collect();
/// # let mut y = vec![0.0; 200];
/// # for k in 1..200 { y[k] = 0.3 * y[k - 1] + u[k - 1]; }
/// # let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// # let model = search(&data, &SearchSpec::new("y", "u"), Validation::Fraction(0.3), &())?.model;
/// let text = to_text(&ModelBody::single(model.clone()))?;
/// assert!(text.starts_with('{') && text.ends_with("}\n"));
/// assert_eq!(parse(&text)?, ModelBody::single(model));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn to_text(body: &ModelBody) -> Result<String, IdentifyError> {
    let err = |message: String| IdentifyError::ModelFile {
        path: Default::default(),
        message,
    };
    let value = serde_json::to_value(body).map_err(|e| err(format!("cannot encode: {e}")))?;
    let envelope = Envelope {
        format: FORMAT.into(),
        version: VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        body: value,
    };
    let mut text =
        serde_json::to_string_pretty(&envelope).map_err(|e| err(format!("cannot encode: {e}")))?;
    text.push('\n');
    Ok(text)
}

/// Reads and validates a model file. A missing file, text that is not a model file, an unknown
/// format version or an inconsistent model are clear errors.
pub fn load(path: &Path) -> Result<ModelBody, IdentifyError> {
    let err = |message: String| IdentifyError::ModelFile {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
    parse(&text).map_err(|e| match e {
        IdentifyError::ModelFile { message, .. } => err(message),
        IdentifyError::InvalidModel(m) => err(format!("corrupt model file: {m}")),
        other => other,
    })
}

/// Parses model-file text (see [`load`]); errors carry an empty path.
pub fn parse(text: &str) -> Result<ModelBody, IdentifyError> {
    let err = |message: String| IdentifyError::ModelFile {
        path: Default::default(),
        message,
    };
    let envelope: Envelope = serde_json::from_str(text)
        .map_err(|e| err(format!("not a valid mmnarx model file: {e}")))?;
    if envelope.format != FORMAT {
        return Err(err(format!(
            "format '{}' is not '{FORMAT}'",
            crate::text::excerpt(&envelope.format)
        )));
    }
    if envelope.version == 0 || envelope.version > VERSION {
        return Err(err(format!(
            "format version {} is not one this mmnarx {} reads (1..={VERSION}); written by mmnarx {}",
            envelope.version,
            env!("CARGO_PKG_VERSION"),
            crate::text::excerpt(&envelope.tool_version)
        )));
    }
    let body: ModelBody = serde_json::from_value(envelope.body)
        // (serde quotes names from the file: one line, cut, whatever they hold)
        .map_err(|e| {
            err(format!(
                "corrupt model file: {}",
                crate::text::excerpt(&e.to_string())
            ))
        })?;
    body.validate()?;
    Ok(body)
}
