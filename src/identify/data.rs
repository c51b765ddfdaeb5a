//! Logged data: named, finite `f64` columns, loaded from CSV (optionally gzip-compressed) with
//! every cell validated up front and errors that point at the file, line and column.
//!
//! Line numbers are the ones an editor shows: the header is line 1, the first data row line 2.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::records::Records;
use super::regressors::MAX_LAG;

/// Everything that can go wrong reading or building a [`Dataset`].
#[derive(Debug, Error)]
pub enum DataError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file holds no header row at all.
    #[error("{path}: the file is empty (expected a header row of column names)")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file has a header but no data rows.
    #[error("{path}: the header has no data rows below it")]
    NoRows {
        /// The file.
        path: PathBuf,
    },
    /// A row has a different number of fields than the header.
    #[error("{path}:{line}: {found} fields, but the header has {expected}")]
    Ragged {
        /// The file.
        path: PathBuf,
        /// Line number (header = 1).
        line: u64,
        /// Fields in the header.
        expected: usize,
        /// Fields on this line.
        found: usize,
    },
    /// A cell is not a number.
    #[error("{path}:{line}: column '{column}': '{value}' is not a number")]
    NotNumeric {
        /// The file.
        path: PathBuf,
        /// Line number (header = 1).
        line: u64,
        /// Column name.
        column: String,
        /// The cell as written.
        value: String,
    },
    /// A cell is NaN or infinite.
    #[error("{path}:{line}: column '{column}': {value} is not a finite number")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// Line number (header = 1).
        line: u64,
        /// Column name.
        column: String,
        /// The cell as written.
        value: String,
    },
    /// A requested column is not in the data.
    #[error("{source_name}: no column '{name}' (columns present: {present})")]
    MissingColumn {
        /// The file (or other source) searched.
        source_name: String,
        /// The column asked for.
        name: String,
        /// The columns that are there, comma-separated.
        present: String,
    },
    /// The header names one column twice.
    #[error("{path}: column '{name}' appears twice in the header")]
    DuplicateColumn {
        /// The file.
        path: PathBuf,
        /// The repeated name.
        name: String,
    },
    /// The CSV itself is malformed (bad quoting, invalid UTF-8, ...).
    #[error("{path}:{line}: malformed CSV: {message}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// Line number (header = 1) where the reader stopped.
        line: u64,
        /// The CSV reader's explanation.
        message: String,
    },
    /// Columns of different lengths, an empty name or a non-finite value given in code.
    #[error("invalid dataset: {0}")]
    Invalid(String),
}

/// A table of named, finite `f64` columns of equal length (one row per sample).
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// let d = Dataset::new("example", vec!["u".into(), "y".into()],
///                      vec![vec![1.0, 2.0], vec![0.5, 0.7]])?;
/// assert_eq!(d.column("y")?, &[0.5, 0.7]);
/// assert_eq!(d.len(), 2);
/// # Ok::<(), mmnarx::identify::data::DataError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    source: String,
    names: Vec<String>,
    columns: Vec<Vec<f64>>,
    records: Records,
}

impl Dataset {
    /// Builds a dataset from columns, checking equal lengths, unique non-empty names and finite
    /// values. `source` names where the data came from in error messages.
    pub fn new(
        source: impl Into<String>,
        names: Vec<String>,
        columns: Vec<Vec<f64>>,
    ) -> Result<Self, DataError> {
        if names.len() != columns.len() {
            return Err(DataError::Invalid(format!(
                "{} names for {} columns",
                names.len(),
                columns.len()
            )));
        }
        let rows = columns.first().map_or(0, Vec::len);
        for (i, (name, col)) in names.iter().zip(&columns).enumerate() {
            if name.is_empty() {
                return Err(DataError::Invalid(format!(
                    "column {} has an empty name",
                    i + 1
                )));
            }
            if names[..i].contains(name) {
                return Err(DataError::Invalid(format!("column '{name}' appears twice")));
            }
            if col.len() != rows {
                return Err(DataError::Invalid(format!(
                    "column '{name}' has {} rows, the first column {rows}",
                    col.len()
                )));
            }
            if let Some(r) = col.iter().position(|v| !v.is_finite()) {
                return Err(DataError::Invalid(format!(
                    "column '{name}', row {}: {} is not finite",
                    r + 1,
                    col[r]
                )));
            }
        }
        let source = source.into();
        Ok(Self {
            records: Records::one(source.clone(), rows),
            source,
            names,
            columns,
        })
    }

    /// Several records laid end to end, as one dataset that remembers where each starts
    /// ([`Records`]: no regressor of a fit spans two of them, every free run restarts at each).
    /// Every record must hold the first one's columns (they are taken in its order); the
    /// dataset's source names them all, joined by `+`.
    ///
    /// ```
    /// use mmnarx::identify::data::Dataset;
    /// let a = Dataset::new("a.csv", vec!["u".into(), "y".into()], vec![vec![1.0], vec![2.0]])?;
    /// let b = Dataset::new("b.csv", vec!["y".into(), "u".into()], vec![vec![4.0, 5.0], vec![3.0, 3.0]])?;
    /// let d = Dataset::concat(vec![a, b])?;
    /// assert_eq!(d.column("u")?, &[1.0, 3.0, 3.0]);
    /// assert_eq!(d.records().ranges(), [0..1, 1..3]);
    /// let c = Dataset::new("c.csv", vec!["u".into()], vec![vec![0.0]])?;
    /// let e = Dataset::concat(vec![d, c]).unwrap_err().to_string();
    /// assert_eq!(e, "c.csv: no column 'y' (columns present: u)");
    /// # Ok::<(), mmnarx::identify::data::DataError>(())
    /// ```
    pub fn concat(parts: Vec<Dataset>) -> Result<Self, DataError> {
        let mut parts = parts.into_iter();
        let Some(mut out) = parts.next() else {
            return Err(DataError::Invalid("no records".into()));
        };
        let mut records: Vec<(String, usize)> = out
            .records
            .names()
            .map(str::to_owned)
            .zip(out.records.ranges().iter().map(|r| r.len()))
            .collect();
        for part in parts {
            let columns: Vec<&[f64]> = out
                .names
                .iter()
                .map(|name| part.column(name))
                .collect::<Result<_, _>>()?;
            for (into, from) in out.columns.iter_mut().zip(columns) {
                into.extend_from_slice(from);
            }
            records.extend(
                part.records
                    .names()
                    .map(str::to_owned)
                    .zip(part.records.ranges().iter().map(|r| r.len())),
            );
            out.source = format!("{} + {}", out.source, part.source);
        }
        out.records = Records::new(records);
        Ok(out)
    }

    /// Loads every column of a CSV file (`.csv`, or gzip-compressed `.csv.gz`) with a header row.
    /// Every cell must be a finite number.
    pub fn load(path: &Path) -> Result<Self, DataError> {
        Self::load_selected(path, None)
    }

    /// Loads only the named columns of a CSV file (in the order given), so that a log may carry
    /// other, non-numeric columns (time stamps, comments). Every row must still have the
    /// header's field count. With `columns = None` every column is loaded.
    ///
    /// This is the one entry point for files: other formats (Parquet) join here, by extension.
    pub fn load_selected(path: &Path, columns: Option<&[&str]>) -> Result<Self, DataError> {
        let file = File::open(path).map_err(|source| DataError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "gz") {
            Box::new(flate2::read::GzDecoder::new(BufReader::new(file)))
        } else {
            Box::new(BufReader::new(file))
        };
        Self::from_csv_reader(reader, path, columns)
    }

    /// [`Dataset::load_selected`] for `names` that may include delayed copies `NAME@D`: loads the
    /// file columns behind them, then derives the copies ([`Dataset::derive_delayed`]). The result
    /// holds the plain columns in file-name order and the copies after them.
    pub fn load_with_delayed(path: &Path, names: &[&str]) -> Result<Self, DataError> {
        let mut data = Self::load_selected(path, Some(&base_columns(names)?))?;
        data.derive_delayed(names)?;
        Ok(data)
    }

    /// Parses CSV text from any reader; `path` is used in error messages only. Lines end with
    /// `\n`, `\r\n` or a bare `\r` (line numbers count each as one); only the selected columns
    /// must be UTF-8 numbers.
    pub fn from_csv_reader<R: Read>(
        reader: R,
        path: &Path,
        columns: Option<&[&str]>,
    ) -> Result<Self, DataError> {
        let path_buf = path.to_path_buf();
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(LineCounter::new(reader));
        let csv_err = |e: csv::Error, lines: &mut LineCounter<R>| match e.kind() {
            csv::ErrorKind::Io(io) => DataError::Io {
                path: path_buf.clone(),
                source: std::io::Error::new(io.kind(), io.to_string()),
            },
            _ => DataError::Csv {
                path: path_buf.clone(),
                line: e.position().map_or(0, |p| lines.line_at(p.byte())),
                message: e.to_string(),
            },
        };
        let mut record = csv::ByteRecord::new();
        let read = |rdr: &mut csv::Reader<LineCounter<R>>, record: &mut csv::ByteRecord| {
            rdr.read_byte_record(record)
                .map_err(|e| csv_err(e, rdr.get_mut()))
        };
        if !read(&mut rdr, &mut record)? {
            return Err(DataError::Empty { path: path_buf });
        }
        let header: Vec<String> = record
            .iter()
            .map(|h| String::from_utf8_lossy(h).into_owned())
            .collect();
        if header.iter().all(String::is_empty) {
            return Err(DataError::Empty { path: path_buf });
        }
        let wanted = selected(&header, path, columns)?;
        let mut data: Vec<Vec<f64>> = vec![Vec::new(); wanted.len()];
        while read(&mut rdr, &mut record)? {
            let line = record
                .position()
                .map_or(0, |p| rdr.get_mut().line_at(p.byte()));
            if record.len() == 1 && record.get(0) == Some(b"") {
                continue; // a blank line
            }
            if record.len() != header.len() {
                return Err(DataError::Ragged {
                    path: path_buf,
                    line,
                    expected: header.len(),
                    found: record.len(),
                });
            }
            for (out, &c) in data.iter_mut().zip(&wanted) {
                let cell = record.get(c).unwrap_or(b"");
                out.push(cell_value(cell, (path, line), &header[c])?);
            }
        }
        if data.first().is_none_or(Vec::is_empty) {
            return Err(DataError::NoRows { path: path_buf });
        }
        let names = wanted.iter().map(|&c| header[c].clone()).collect();
        let source = path.display().to_string();
        Ok(Self {
            records: Records::one(source.clone(), data.first().map_or(0, Vec::len)),
            source,
            names,
            columns: data,
        })
    }

    /// Adds, for every name of the form `NAME@D` in `names` that is not already a column, a
    /// delayed copy of column `NAME`: `NAME@D(k) = NAME(k − D)`, the first `D` rows of each record
    /// ([`Dataset::records`]) repeating its first value. Delayed copies let the polynomial terms hold products of an input at
    /// different lags (`u(k−1)·u(k−2)`), which the paper's dictionary (monomials at one instant)
    /// cannot. Names without `@` are left alone.
    ///
    /// ```
    /// use mmnarx::identify::data::Dataset;
    /// let mut d = Dataset::new("x", vec!["u".into()], vec![vec![1.0, 2.0, 3.0]])?;
    /// d.derive_delayed(&["u@2"])?;
    /// assert_eq!(d.column("u@2")?, &[1.0, 1.0, 1.0]);
    /// d.derive_delayed(&["u@1"])?;
    /// assert_eq!(d.column("u@1")?, &[1.0, 1.0, 2.0]);
    /// # Ok::<(), mmnarx::identify::data::DataError>(())
    /// ```
    pub fn derive_delayed(&mut self, names: &[&str]) -> Result<(), DataError> {
        for name in names {
            let Some((base, delay)) = split_delayed(name)? else {
                continue;
            };
            if self.names.iter().any(|n| n == name) {
                continue;
            }
            let col = self.column(base)?;
            let delayed: Vec<f64> = self
                .records
                .ranges()
                .into_iter()
                .flat_map(|r| {
                    let start = r.start;
                    r.map(move |k| col[if k >= start + delay { k - delay } else { start }])
                })
                .collect();
            self.names.push((*name).to_owned());
            self.columns.push(delayed);
        }
        Ok(())
    }

    /// The records the rows come from, in order ([`Dataset::concat`]; one for a single file).
    pub fn records(&self) -> &Records {
        &self.records
    }

    /// Where the data came from (a file path, or the name given to [`Dataset::new`]).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Column names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of rows (samples).
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The column called `name`, or an error naming the columns that exist.
    pub fn column(&self, name: &str) -> Result<&[f64], DataError> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
            .ok_or_else(|| DataError::MissingColumn {
                source_name: self.source.clone(),
                name: name.to_owned(),
                present: excerpts(&self.names),
            })
    }

    /// Rows `range` of every column, as a new dataset (same names, same source, the records cut
    /// to the range).
    pub fn rows(&self, range: std::ops::Range<usize>) -> Dataset {
        let end = range.end.min(self.len());
        let start = range.start.min(end);
        Dataset {
            records: self.records.cut(start..end),
            source: self.source.clone(),
            names: self.names.clone(),
            columns: self
                .columns
                .iter()
                .map(|c| c[start..end].to_vec())
                .collect(),
        }
    }

    /// Writes the dataset as CSV with a header row (shortest round-trip decimal form), whole or
    /// not at all ([`crate::output_file`]).
    pub fn write_csv(&self, path: &Path) -> Result<(), DataError> {
        crate::output_file::write(path, |out| self.write_csv_to(out)).map_err(|source| {
            DataError::Write {
                path: path.to_path_buf(),
                source,
            }
        })
    }

    /// Writes the dataset as CSV text to any writer.
    pub fn write_csv_to<W: Write>(&self, out: &mut W) -> std::io::Result<()> {
        writeln!(out, "{}", self.names.join(","))?;
        for r in 0..self.len() {
            for (i, col) in self.columns.iter().enumerate() {
                if i > 0 {
                    out.write_all(b",")?;
                }
                write!(out, "{}", col[r])?;
            }
            out.write_all(b"\n")?;
        }
        Ok(())
    }
}

/// Column names for an error message, each an excerpt ([`crate::text::excerpt`]), comma-separated.
fn excerpts(names: &[String]) -> String {
    let names: Vec<String> = names.iter().map(|n| crate::text::excerpt(n)).collect();
    names.join(", ")
}

/// A cell for an error message: its text (invalid UTF-8 shown as `\u{FFFD}`), cut to
/// [`crate::text::EXCERPT_CHARS`] characters.
fn excerpt_bytes(cell: &[u8]) -> String {
    let head = &cell[..cell.len().min(4 * crate::text::EXCERPT_CHARS + 4)];
    let text = crate::text::excerpt(&String::from_utf8_lossy(head));
    if cell.len() > head.len() && !text.ends_with('…') {
        text + "…"
    } else {
        text
    }
}

/// A reader that remembers where lines end in what it has handed on, for the line number of a
/// byte position (the CSV reader's positions count bytes): `\n`, `\r\n` and a bare `\r` each
/// end one line. Positions must be asked in increasing order; it holds only the line ends the
/// CSV reader has read ahead of the last one asked.
struct LineCounter<R> {
    inner: R,
    /// Bytes handed on so far.
    offset: u64,
    /// Whether the last byte handed on was `\r` (a `\n` after it ends no further line).
    after_cr: bool,
    /// Offsets just past each line end not yet counted.
    ends: std::collections::VecDeque<u64>,
    /// Line ends at or before the last position asked.
    counted: u64,
}

impl<R> LineCounter<R> {
    fn new(inner: R) -> Self {
        LineCounter {
            inner,
            offset: 0,
            after_cr: false,
            ends: std::collections::VecDeque::new(),
            counted: 0,
        }
    }

    /// The line (from 1) that byte `position` is on.
    fn line_at(&mut self, position: u64) -> u64 {
        while self.ends.front().is_some_and(|&end| end <= position) {
            self.ends.pop_front();
            self.counted += 1;
        }
        self.counted + 1
    }
}

impl<R: Read> Read for LineCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in buf.iter().take(n) {
            self.offset += 1;
            if b == b'\r' || (b == b'\n' && !self.after_cr) {
                self.ends.push_back(self.offset);
            }
            self.after_cr = b == b'\r';
        }
        Ok(n)
    }
}

/// Splits `NAME@D` into `(NAME, D)`; `None` for a plain name; an error for a bad delay.
pub fn split_delayed(name: &str) -> Result<Option<(&str, usize)>, DataError> {
    let Some((base, d)) = name.rsplit_once('@') else {
        return Ok(None);
    };
    match d.parse::<usize>() {
        Ok(delay) if (1..=MAX_LAG).contains(&delay) && !base.is_empty() => Ok(Some((base, delay))),
        _ => Err(DataError::Invalid(format!(
            "'{name}': a delayed copy is written NAME@D with a whole number D from 1 to {MAX_LAG}"
        ))),
    }
}

/// Whether `name` is a delayed copy `signal@D` of `signal` (a name that is no valid copy is not).
///
/// ```
/// use mmnarx::identify::data::is_copy_of;
/// assert!(is_copy_of("u@1", "u"));
/// assert!(!is_copy_of("u", "u"));
/// assert!(!is_copy_of("x@2", "u"));
/// assert!(!is_copy_of("u@0", "u")); // not a delay
/// ```
pub fn is_copy_of(name: &str, signal: &str) -> bool {
    split_delayed(name).is_ok_and(|copy| copy.is_some_and(|(base, _)| base == signal))
}

/// The file columns behind `names`: `NAME@D` stands for `NAME`; duplicates removed.
pub fn base_columns<'a>(names: &[&'a str]) -> Result<Vec<&'a str>, DataError> {
    let mut out: Vec<&str> = Vec::new();
    for name in names {
        let base = split_delayed(name)?.map_or(*name, |(b, _)| b);
        if !out.contains(&base) {
            out.push(base);
        }
    }
    Ok(out)
}

/// The positions in `header` of the `columns` asked for (every column without a list), the
/// header checked first: a repeated name, or a column asked for that is not there, is an error
/// naming it (`path` for the message).
fn selected(
    header: &[String],
    path: &Path,
    columns: Option<&[&str]>,
) -> Result<Vec<usize>, DataError> {
    for (i, h) in header.iter().enumerate() {
        if header[..i].contains(h) {
            return Err(DataError::DuplicateColumn {
                path: path.to_path_buf(),
                name: crate::text::excerpt(h),
            });
        }
    }
    Ok(match columns {
        None => (0..header.len()).collect(),
        Some(names) => names
            .iter()
            .map(|n| {
                header
                    .iter()
                    .position(|h| h == n)
                    .ok_or_else(|| DataError::MissingColumn {
                        source_name: path.display().to_string(),
                        name: (*n).to_owned(),
                        present: excerpts(header),
                    })
            })
            .collect::<Result<_, _>>()?,
    })
}

/// The number in the CSV `cell` of column `column` on line `line` of `path`: UTF-8 text that
/// parses as a finite `f64`, else an error naming the cell.
fn cell_value(cell: &[u8], (path, line): (&Path, u64), column: &str) -> Result<f64, DataError> {
    let bad = || {
        let column = crate::text::excerpt(column);
        (path.to_path_buf(), column, excerpt_bytes(cell))
    };
    let v: f64 = std::str::from_utf8(cell)
        .ok()
        .and_then(|text| text.parse().ok())
        .ok_or_else(|| {
            let (path, column, value) = bad();
            DataError::NotNumeric {
                path,
                line,
                column,
                value,
            }
        })?;
    if !v.is_finite() {
        let (path, column, value) = bad();
        return Err(DataError::NonFinite {
            path,
            line,
            column,
            value,
        });
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delayed_copies_and_bad_delays() {
        let mut d = Dataset::new("x", vec!["u".into()], vec![vec![5.0, 6.0, 7.0, 8.0]]).unwrap();
        d.derive_delayed(&["u@1", "u", "u@3"]).unwrap();
        assert_eq!(d.column("u@1").unwrap(), &[5.0, 5.0, 6.0, 7.0]);
        assert_eq!(d.column("u@3").unwrap(), &[5.0, 5.0, 5.0, 5.0]);
        assert!(d.derive_delayed(&["u@0"]).is_err());
        assert!(d.derive_delayed(&["u@x"]).is_err());
        let e = d.derive_delayed(&["v@1"]).unwrap_err().to_string();
        assert!(e.contains("no column 'v'"), "{e}");
        assert_eq!(
            base_columns(&["y", "u@2", "u", "x@1"]).unwrap(),
            ["y", "u", "x"]
        );
    }

    fn parse(text: &str) -> Result<Dataset, DataError> {
        Dataset::from_csv_reader(text.as_bytes(), Path::new("log.csv"), None)
    }

    #[test]
    fn loads_columns_by_name() {
        let d = parse("t,u,y\n0,1.5,2\n1,-2e-3,4\n").unwrap();
        assert_eq!(d.names(), ["t", "u", "y"]);
        assert_eq!(d.column("u").unwrap(), &[1.5, -2e-3]);
        assert_eq!(d.len(), 2);
    }

    #[test]
    fn missing_column_lists_those_present() {
        let d = parse("t,u,y\n0,1,2\n").unwrap();
        let e = d.column("lambda").unwrap_err().to_string();
        assert!(e.contains("'lambda'") && e.contains("t, u, y"), "{e}");
    }

    #[test]
    fn non_numeric_cell_names_line_and_column() {
        let e = parse("u,y\n1,2\n3,abc\n").unwrap_err().to_string();
        assert_eq!(e, "log.csv:3: column 'y': 'abc' is not a number");
    }

    #[test]
    fn nan_and_inf_name_line_and_column() {
        let e = parse("u,y\n1,2\nNaN,3\n").unwrap_err().to_string();
        assert_eq!(e, "log.csv:3: column 'u': NaN is not a finite number");
        let e = parse("u,y\n1,2\n1,2\n2,inf\n").unwrap_err().to_string();
        assert_eq!(e, "log.csv:4: column 'y': inf is not a finite number");
    }

    #[test]
    fn line_numbers_count_crlf_and_bare_cr_endings() {
        for end in ["\n", "\r\n", "\r"] {
            let text = ["u,y", "1,2", "", "3,4", "5,abc", ""].join(end);
            let e = parse(&text).unwrap_err().to_string();
            assert_eq!(e, "log.csv:5: column 'y': 'abc' is not a number", "{end:?}");
            let text = ["u,y", "1,2", "3"].join(end);
            let e = parse(&text).unwrap_err().to_string();
            assert_eq!(e, "log.csv:3: 1 fields, but the header has 2", "{end:?}");
        }
        // a quoted field spanning lines counts its lines, as an editor does
        let e = parse("u,y\n\"1\n\",2\n3,x\n").unwrap_err().to_string();
        assert!(e.starts_with("log.csv:4:"), "{e}");
    }

    #[test]
    fn a_huge_cell_is_cut_in_the_message() {
        let cell = "9".repeat(1_000_000) + "x";
        let e = parse(&format!("u,y\n1,{cell}\n")).unwrap_err().to_string();
        assert!(e.len() < 200, "{} bytes", e.len());
        assert!(e.contains(&format!("'{}…'", "9".repeat(80))), "{e}");
    }

    #[test]
    fn invalid_utf8_matters_only_in_a_used_column() {
        let bytes = b"note,u,y\n\xff\xfe,1,2\nok,3,4\n";
        let d =
            Dataset::from_csv_reader(&bytes[..], Path::new("log.csv"), Some(&["u", "y"])).unwrap();
        assert_eq!(d.column("y").unwrap(), &[2.0, 4.0]);
        let e = Dataset::from_csv_reader(&b"u,y\n1,2\xff\n"[..], Path::new("log.csv"), None)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "log.csv:2: column 'y': '2\u{FFFD}' is not a number");
    }

    #[test]
    fn ragged_row_is_reported() {
        let e = parse("u,y\n1,2\n3\n").unwrap_err().to_string();
        assert_eq!(e, "log.csv:3: 1 fields, but the header has 2");
    }

    #[test]
    fn empty_file_and_header_only() {
        assert!(matches!(parse(""), Err(DataError::Empty { .. })));
        assert!(matches!(parse("u,y\n"), Err(DataError::NoRows { .. })));
    }

    #[test]
    fn selected_columns_ignore_other_text_columns() {
        let d = Dataset::from_csv_reader(
            "time,u,y\n12:00,1,2\n12:01,3,4\n".as_bytes(),
            Path::new("log.csv"),
            Some(&["y", "u"]),
        )
        .unwrap();
        assert_eq!(d.names(), ["y", "u"]);
        assert_eq!(d.column("y").unwrap(), &[2.0, 4.0]);
        let e = Dataset::from_csv_reader("u,y\n1,2\n".as_bytes(), Path::new("a.csv"), Some(&["x"]))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "a.csv: no column 'x' (columns present: u, y)");
    }

    #[test]
    fn header_names_in_messages_are_one_line_excerpts() {
        let long = "n".repeat(500);
        let text = format!("\"time\nof day\",{long},y\n1,2,3\n");
        let e = Dataset::from_csv_reader(text.as_bytes(), Path::new("a.csv"), Some(&["u"]))
            .unwrap_err()
            .to_string();
        assert!(!e.contains('\n') && e.len() < 250, "{e}");
        assert!(e.contains("time\\nof day"), "{e}");
    }

    #[test]
    fn duplicate_header_is_an_error() {
        assert!(matches!(
            parse("u,u\n1,2\n"),
            Err(DataError::DuplicateColumn { .. })
        ));
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let d = Dataset::new(
            "x",
            vec!["a".into(), "b".into()],
            vec![vec![0.1, 1.0 / 3.0], vec![-1e-300, 123456.789]],
        )
        .unwrap();
        let mut buf = Vec::new();
        d.write_csv_to(&mut buf).unwrap();
        let back = Dataset::from_csv_reader(buf.as_slice(), Path::new("x"), None).unwrap();
        assert_eq!(back.column("a").unwrap(), d.column("a").unwrap());
        assert_eq!(back.column("b").unwrap(), d.column("b").unwrap());
    }

    #[test]
    fn gzip_files_load() {
        let dir = std::env::temp_dir().join(format!("mmnarx-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("d.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(
            File::create(&path).unwrap(),
            flate2::Compression::default(),
        );
        enc.write_all(b"u,y\n1,2\n3,4\n").unwrap();
        enc.finish().unwrap();
        let d = Dataset::load(&path).unwrap();
        assert_eq!(d.column("y").unwrap(), &[2.0, 4.0]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn new_rejects_unequal_lengths_and_nan() {
        assert!(Dataset::new("x", vec!["a".into(), "b".into()], vec![vec![1.0], vec![]]).is_err());
        assert!(Dataset::new("x", vec!["a".into()], vec![vec![f64::NAN]]).is_err());
    }
}
