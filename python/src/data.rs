//! Columns from Python: a mapping of names to 1-D arrays (a dict of numpy arrays, a pandas
//! DataFrame, anything with `keys()` and `[name]`), read by name so that a table may carry other,
//! non-numeric columns.
//!
//! A float64 column that is contiguous is borrowed, not copied; other integer or float dtypes
//! are converted once by numpy; any other dtype, a column that is not one-dimensional, columns
//! of different lengths and non-finite values are a `ValueError` that names the column (and the
//! row, counted from 0).

use mmnarx::identify::data::{Dataset, base_columns, split_delayed};
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray1, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyList, PyString, PyTuple};

use crate::errors::value_error;

/// One column: a borrowed numpy array, or the library's copy.
enum Column<'py> {
    Borrowed(PyReadonlyArray1<'py, f64>),
    Owned(Vec<f64>),
}

impl Column<'_> {
    fn values(&self) -> &[f64] {
        match self {
            // a contiguous array (checked when borrowed)
            Column::Borrowed(a) => a.as_slice().unwrap_or(&[]),
            Column::Owned(v) => v,
        }
    }
}

/// The named columns of a table, in the order asked.
pub struct Columns<'py> {
    columns: Vec<Column<'py>>,
}

impl<'py> Columns<'py> {
    /// The columns `names` of `data`; a delayed copy `NAME@D` is derived from `NAME` as the
    /// library does for a CSV file ([`Dataset::derive_delayed`]).
    pub fn read(data: &Bound<'py, PyAny>, names: &[&str]) -> PyResult<Self> {
        let delayed = names
            .iter()
            .map(|n| split_delayed(n).map(|d| d.is_some()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| value_error(e.to_string()))?;
        if !delayed.contains(&true) {
            let columns = read_columns(data, names)?;
            return Ok(Self { columns });
        }
        let dataset = dataset(data, names)?;
        let columns = names
            .iter()
            .map(|n| dataset.column(n).map(|c| Column::Owned(c.to_vec())))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| value_error(e.to_string()))?;
        Ok(Self { columns })
    }

    /// The columns as slices, in the order asked.
    pub fn slices(&self) -> Vec<&[f64]> {
        self.columns.iter().map(Column::values).collect()
    }
}

/// The library's [`Dataset`] of the columns `names` of `data` (delayed copies `NAME@D` derived
/// after the plain columns, as [`Dataset::load_with_delayed`] orders them). The values are
/// copied: the fit's dataset owns its columns.
///
/// A list (or tuple) of tables is several records, as `--data` repeated: each read and its
/// delayed copies made on its own, then joined with [`Dataset::concat`] (no regressor spans two
/// records); an error names the record, counted from 0.
pub fn dataset(data: &Bound<'_, PyAny>, names: &[&str]) -> PyResult<Dataset> {
    if data.is_instance_of::<PyList>() || data.is_instance_of::<PyTuple>() {
        let mut records = Vec::new();
        for (i, table) in data.try_iter()?.enumerate() {
            let name = format!("record {i}");
            let record = one_record(&table?, names, &name).map_err(|e| {
                if e.is_instance_of::<PyValueError>(data.py()) {
                    value_error(format!("{name}: {}", e.value(data.py())))
                } else {
                    e
                }
            })?;
            records.push(record);
        }
        if records.is_empty() {
            return Err(value_error("an empty list of records"));
        }
        return Dataset::concat(records).map_err(|e| value_error(e.to_string()));
    }
    one_record(data, names, "data")
}

/// One table as a record named `name`.
fn one_record(data: &Bound<'_, PyAny>, names: &[&str], name: &str) -> PyResult<Dataset> {
    let base = base_columns(names).map_err(|e| value_error(e.to_string()))?;
    let columns = read_columns(data, &base)?;
    let mut dataset = Dataset::new(
        name,
        base.iter().map(|n| (*n).to_owned()).collect(),
        columns.iter().map(|c| c.values().to_vec()).collect(),
    )
    .map_err(|e| value_error(e.to_string()))?;
    dataset
        .derive_delayed(names)
        .map_err(|e| value_error(e.to_string()))?;
    Ok(dataset)
}

/// The plain columns `names` of `data`, checked.
fn read_columns<'py>(data: &Bound<'py, PyAny>, names: &[&str]) -> PyResult<Vec<Column<'py>>> {
    let mut columns: Vec<Column<'py>> = Vec::with_capacity(names.len());
    for name in names {
        let column = read_column(data, name)?;
        let values = column.values();
        if let Some(first) = columns.first() {
            let rows = first.values().len();
            if values.len() != rows {
                return Err(value_error(format!(
                    "column '{name}' has {} rows, column '{}' {rows}",
                    values.len(),
                    names[0]
                )));
            }
        }
        if let Some(row) = values.iter().position(|v| !v.is_finite()) {
            return Err(value_error(format!(
                "column '{name}', row {row}: {} is not a finite number",
                values[row]
            )));
        }
        columns.push(column);
    }
    if columns.first().is_some_and(|c| c.values().is_empty()) {
        return Err(value_error("the data has no rows"));
    }
    Ok(columns)
}

/// numpy's `asarray`, looked up once.
fn asarray<'py>(py: Python<'py>) -> PyResult<&'py Bound<'py, PyAny>> {
    static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    ASARRAY.import(py, "numpy", "asarray")
}

/// Column `name` of `data` as float64 values: borrowed when the array is float64 and
/// contiguous, converted (a copy) from other integer and float dtypes.
fn read_column<'py>(data: &Bound<'py, PyAny>, name: &str) -> PyResult<Column<'py>> {
    let py = data.py();
    let key = PyString::new(py, name);
    let present = data.call_method1("__contains__", (&key,))?.is_truthy()?;
    if !present {
        let keys: Vec<String> = data
            .call_method0("keys")?
            .try_iter()?
            .map(|k| k.and_then(|k| k.str().map(|s| s.to_string())))
            .collect::<PyResult<_>>()?;
        return Err(value_error(format!(
            "no column '{name}' (columns present: {})",
            keys.join(", ")
        )));
    }
    let array = asarray(py)?.call1((data.get_item(&key)?,))?;
    let untyped = array.cast::<PyUntypedArray>()?;
    if untyped.ndim() != 1 {
        return Err(value_error(format!(
            "column '{name}' has {} dimensions; a column is one-dimensional",
            untyped.ndim()
        )));
    }
    let dtype = untyped.dtype();
    if !matches!(dtype.kind(), b'f' | b'i' | b'u') {
        return Err(value_error(format!(
            "column '{name}' has dtype {}; a column holds integers or floats",
            dtype.str()?
        )));
    }
    if let Ok(floats) = array.cast::<PyArray1<f64>>() {
        let floats = floats.readonly();
        if floats.as_slice().is_ok() {
            return Ok(Column::Borrowed(floats));
        }
        return Ok(Column::Owned(floats.as_array().to_vec()));
    }
    // a new contiguous float64 array, borrowed for as long as the column is
    let converted = array.call_method1("astype", ("float64",))?;
    Ok(Column::Borrowed(
        converted.cast::<PyArray1<f64>>()?.readonly(),
    ))
}
