//! Printing helpers shared by the commands: the human summary or, with `--json`, one JSON
//! object as the last stdout line.

use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mmnarx::progress::Progress;

/// Prints `value` as one line of JSON on stdout.
pub fn json_line(value: &serde_json::Value) {
    println!("{value}");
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

/// Refuses an output path that names one of the command's input files (`inputs`: the option
/// and its path), which writing would destroy: `fit --data log.csv --out log.csv`. Paths that
/// do not exist yet cannot be an input; the others are compared as the files they resolve to.
pub fn ensure_not_an_input(out: &Path, inputs: &[(&str, Option<&Path>)]) -> anyhow::Result<()> {
    let Ok(target) = std::fs::canonicalize(out) else {
        return Ok(());
    };
    for (option, path) in inputs {
        if let Some(path) = path
            && std::fs::canonicalize(path).is_ok_and(|p| p == target)
        {
            anyhow::bail!(
                "--out {} is the {option} file: writing it would destroy that input (choose another output path)",
                out.display()
            );
        }
    }
    Ok(())
}
