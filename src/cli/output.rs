//! Printing helpers shared by the commands: the human summary or, with `--json`, one JSON
//! object as the last stdout line.

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mmnarx::progress::Progress;

/// Prints one line on stdout, with `println!`'s arguments. A stdout whose reader is gone
/// (`mmnarx fit … | head -1`) is not an error: the line is dropped and the command goes on to
/// finish its work; any other failure to write is.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::output::print_line(format_args!($($arg)*))
    };
}
pub(crate) use say;

/// Writes `line` and a newline to stdout (see [`say!`]).
pub fn print_line(line: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{line}") {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow::anyhow!("cannot write to stdout: {e}"))
        }
        _ => Ok(()),
    }
}

/// Prints one line on stderr, with `eprintln!`'s arguments, and never panics: a closed or
/// failing stderr drops the line (a warning must not turn into a crash).
macro_rules! tell {
    ($($arg:tt)*) => {
        $crate::cli::output::warn_line(format_args!($($arg)*))
    };
}
pub(crate) use tell;

/// Writes `line` and a newline to stderr, ignoring a failure (see [`tell!`]).
pub fn warn_line(line: std::fmt::Arguments<'_>) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Prints `value` as one line of JSON on stdout, its objects' keys in alphabetical order.
pub fn json_line(value: &impl serde::Serialize) -> anyhow::Result<()> {
    let value = serde_json::to_value(value)?;
    say!("{value}")
}

/// Serializes an optional number as `null` or as [`mmnarx::json_float`] does (for
/// `#[serde(serialize_with = "serialize_num_opt")]` on an `Option<f64>`).
pub fn serialize_num_opt<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => mmnarx::json_float::serialize(v, s),
        None => s.serialize_none(),
    }
}

/// A progress bar on stderr that appears only when stderr is a terminal and the work has taken
/// more than a second.
pub struct LateProgress {
    bar: ProgressBar,
    start: Instant,
    shown: AtomicBool,
    terminal: bool,
}

impl LateProgress {
    /// A hidden bar of no steps yet: the work announces its steps ([`Progress::expect`]).
    pub fn new() -> Self {
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
        if let Ok(style) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} [{elapsed}]") {
            bar.set_style(style);
        }
        Self {
            bar,
            start: Instant::now(),
            shown: AtomicBool::new(false),
            terminal: std::io::stderr().is_terminal(),
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for LateProgress {
    /// `steps` more steps on the bar, labelled `what`.
    fn expect(&self, steps: u64, what: &str) {
        self.bar.inc_length(steps);
        self.bar.set_message(what.to_owned());
    }

    /// One step done.
    fn tick(&self) {
        if self.terminal
            && self.start.elapsed().as_secs_f64() > 1.0
            && !self.shown.swap(true, Ordering::Relaxed)
        {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
        }
        self.bar.inc(1);
    }
}

/// Parses a comma-separated list of numbers (`--kappa 1,1,1`, `--zones=-0.4,0.4`).
pub fn parse_list(text: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    text.split(',')
        .map(|s| {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("{what}: '{s}' is not a number"))?;
            anyhow::ensure!(v.is_finite(), "{what}: {s} is not finite");
            Ok(v)
        })
        .collect()
}

/// The inputs of [`ensure_not_an_input`] for the files of a repeated `--data`.
pub fn data_inputs(data: &[std::path::PathBuf]) -> Vec<(&'static str, Option<&Path>)> {
    data.iter().map(|d| ("--data", Some(d.as_path()))).collect()
}

/// Refuses, before the work of a long command, an output path whose directory does not exist
/// (the file would be written only at the end).
pub fn ensure_out_dir(out: &Path) -> anyhow::Result<()> {
    match out.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => anyhow::bail!(
            "--out {}: the directory {} does not exist",
            out.display(),
            dir.display()
        ),
        _ => Ok(()),
    }
}

/// Refuses an output path that names one of the command's input files (`inputs`: the option
/// and its path), which writing would destroy: `fit --data log.csv --out log.csv`. Paths that
/// do not exist yet cannot be an input; the others are compared as the files they are (on Unix
/// by device and inode, so that a hard link or a symlink to an input is the input).
pub fn ensure_not_an_input(out: &Path, inputs: &[(&str, Option<&Path>)]) -> anyhow::Result<()> {
    let Some(target) = file_identity(out) else {
        return Ok(());
    };
    for (option, path) in inputs {
        if let Some(path) = path
            && file_identity(path).is_some_and(|p| p == target)
        {
            anyhow::bail!(
                "--out {} is the {option} file: writing it would destroy that input (choose another output path)",
                out.display()
            );
        }
    }
    Ok(())
}

/// Refuses a file given twice to a repeated option (`option`, its `paths`): `--data a.csv --data
/// a.csv` would fit the same experiment twice. Files are compared as in [`ensure_not_an_input`].
pub fn ensure_distinct(option: &str, paths: &[std::path::PathBuf]) -> anyhow::Result<()> {
    for (i, path) in paths.iter().enumerate() {
        let Some(id) = file_identity(path) else {
            continue;
        };
        if let Some(earlier) = paths
            .iter()
            .take(i)
            .find(|p| file_identity(p).is_some_and(|e| e == id))
        {
            anyhow::bail!(
                "{option} {} is the same file as {option} {}: give each record once",
                path.display(),
                earlier.display()
            );
        }
    }
    Ok(())
}

/// What tells a file apart from every other, following symlinks: its device and inode (Unix),
/// else its canonical path; `None` when it does not exist.
#[cfg(unix)]
fn file_identity(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// What tells a file apart from every other, following symlinks: its device and inode (Unix),
/// else its canonical path; `None` when it does not exist.
#[cfg(not(unix))]
fn file_identity(path: &Path) -> Option<std::path::PathBuf> {
    std::fs::canonicalize(path).ok()
}
