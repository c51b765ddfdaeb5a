//! What `generate` writes for a built-in plant: `train.csv`, `test.csv`, `reference.csv` and
//! `meta.json` (a [`Metadata`]: the columns' roles and units, the control range, the sampling
//! period, the delay, suggested zones of the schedule column).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::identify::data::{DataError, Dataset};

/// Why the files of a data set could not be written.
#[derive(Debug, Error)]
pub enum WriteError {
    /// A directory or file could not be written.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A CSV file could not be assembled or written.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The metadata could not be serialised.
    #[error("cannot serialise the metadata: {0}")]
    Json(#[from] serde_json::Error),
}

/// The role of a column in an identification data set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The output to model and control.
    Output,
    /// The control input.
    Control,
    /// The scheduling (partitioning) variable, also measured.
    Schedule,
    /// Another measured input.
    Input,
}

/// One column of an identification data set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Column {
    /// Column name in the CSV header.
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Its unit.
    pub unit: String,
    /// What it is.
    pub description: String,
}

impl Column {
    /// A column from its name, role, unit and description.
    ///
    /// ```
    /// use mmnarx::plants::metadata::{Column, Role};
    /// let c = Column::new("u", Role::Control, "V", "pump voltage");
    /// assert_eq!((c.name.as_str(), c.role), ("u", Role::Control));
    /// ```
    pub fn new(name: &str, role: Role, unit: &str, description: &str) -> Self {
        Self {
            name: name.to_owned(),
            role,
            unit: unit.to_owned(),
            description: description.to_owned(),
        }
    }
}

/// Description of the data written by `generate` (`meta.json`).
///
/// ```
/// use mmnarx::plants::metadata::{Metadata, Role};
/// let m = Metadata::engine(1);
/// assert_eq!((m.plant.as_str(), m.variant.as_str()), ("engine", "default"));
/// assert_eq!(m.columns[0].name, "u");
/// assert_eq!(m.columns[0].role, Role::Control);
/// let back: Metadata = serde_json::from_str(&serde_json::to_string(&m)?)?;
/// assert_eq!(back, m);
/// # Ok::<(), serde_json::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// The plant's name, as [`builtin_variant`](super::builtin_variant) and
    /// [`generate`](super::generate) take it.
    pub plant: String,
    /// The plant's parameter set (`default` unless another variant was chosen).
    #[serde(default = "default_variant")]
    pub variant: String,
    /// The columns, in CSV order.
    pub columns: Vec<Column>,
    /// Name of the output column.
    pub output: String,
    /// Name of the control column.
    pub control: String,
    /// Name of the scheduling column.
    pub schedule: String,
    /// Admissible control range `[u_min, u_max]`, in the control column's unit.
    pub u_range: [f64; 2],
    /// Sampling period \[s\].
    pub sampling_period_s: f64,
    /// Range of the input delay over the data's operating range, in samples: the first
    /// response of the output to `u(k)` is at `k + 1 + d`.
    pub delay_samples: [usize; 2],
    /// Suggested zone boundaries of the schedule column, in its unit.
    #[serde(alias = "torque_zones")]
    pub zones: Vec<f64>,
    /// Seed of the training set; the test set uses `seed + 1`.
    pub seed: u64,
    /// Rows of `train.csv`.
    pub train_samples: usize,
    /// Rows of `test.csv`.
    pub test_samples: usize,
    /// Rows of `reference.csv`: the steps of the test cycle the built-in plant
    /// ([`builtin_variant`](super::builtin_variant)) runs.
    #[serde(default)]
    pub reference_samples: usize,
}

fn default_variant() -> String {
    "default".to_owned()
}

/// The files the data-set writer (and so [`crate::plants::generate`]) writes into its directory.
pub const FILES: [&str; 4] = ["train.csv", "test.csv", "reference.csv", "meta.json"];

/// Which of [`FILES`] exist in `dir` already (writing the data set there would replace them).
///
/// ```
/// use mmnarx::plants::metadata::existing_files;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-existing-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// std::fs::write(dir.join("meta.json"), "{}")?;
/// assert_eq!(existing_files(&dir), ["meta.json"]);
/// # std::fs::remove_dir_all(&dir)?;
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn existing_files(dir: &Path) -> Vec<&'static str> {
    FILES
        .into_iter()
        .filter(|f| std::fs::symlink_metadata(dir.join(f)).is_ok())
        .collect()
}

/// Writes `train.csv`, `test.csv`, `reference.csv` (one column `r`, the values of `reference`)
/// and `meta.json` ([`FILES`]) into `dir`, creating it if missing, each file whole or not at all.
pub(crate) fn write_data_set(
    dir: &Path,
    train: &Dataset,
    test: &Dataset,
    reference: Vec<f64>,
    meta: &Metadata,
) -> Result<(), WriteError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| WriteError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let [train_csv, test_csv, reference_csv, meta_json] = FILES;
    train.write_csv(&dir.join(train_csv))?;
    test.write_csv(&dir.join(test_csv))?;
    Dataset::new("reference", vec!["r".into()], vec![reference])?
        .write_csv(&dir.join(reference_csv))?;
    let meta_path = dir.join(meta_json);
    let text = serde_json::to_string_pretty(meta)?;
    crate::output_file::write(&meta_path, |out| out.write_all(text.as_bytes()))
        .map_err(io(&meta_path))?;
    Ok(())
}
