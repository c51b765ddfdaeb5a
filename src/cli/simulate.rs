//! `mmnarx simulate` and `mmnarx predict`: a model on a CSV log.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use serde::Serialize;

use mmnarx::compare::{CompareError, Fit, Scored, score};
use mmnarx::identify::data::Dataset;
use mmnarx::identify::model::{ErrorKind, LocalModel};
use mmnarx::json_float;
use mmnarx::model_file;
use mmnarx::schedule::mixing::MultiModel;
use mmnarx::schedule::mixing::{Adapt, Switching};
use mmnarx::text::Short;

use super::output::{self, json_line};
use super::output::{say, tell};

/// How the local models of a multiple model are combined.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SwitchingArg {
    /// The mixed output (9) with the normalised saliences (default).
    Mixing,
    /// One model at a time, with hysteresis bands equal to the buffers.
    Hierarchical,
}

#[derive(Debug, Args)]
pub struct SimArgs {
    /// Model file written by `mmnarx fit`.
    #[arg(long)]
    model: PathBuf,
    /// Data: CSV with the model's columns; repeat for several records, each run and scored
    /// alone (then pooled).
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// Rows of each record used as initial condition and not scored (at least the model's
    /// largest lag).
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Write the measured and model outputs, one row per data row (the records one after
    /// another, with a column `record` numbering them from 1 when there are several).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Multiple models: mix the local models (the default), or switch between them.
    #[arg(long, value_enum)]
    switching: Option<SwitchingArg>,
    /// Online re-weighting (8) ALPHA,M from the measured output's one-step errors.
    #[arg(long)]
    adapt: Option<String>,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

/// Parses `--adapt ALPHA,M`.
fn parse_adapt(text: &str) -> anyhow::Result<Adapt> {
    let bad = || {
        anyhow::anyhow!(
            "--adapt takes ALPHA,M: a rate > 0 and a window of whole samples ≥ 1, e.g. 2500,5"
        )
    };
    let (a, m) = text.split_once(',').ok_or_else(bad)?;
    let alpha: f64 = a.trim().parse().map_err(|_| bad())?;
    let window: usize = m.trim().parse().map_err(|_| bad())?;
    anyhow::ensure!(alpha.is_finite() && alpha > 0.0 && window >= 1, bad());
    Ok(Adapt { alpha, window })
}

/// Warnings for signals that leave the model's training range.
fn range_warnings(model: &LocalModel, columns: &[&[f64]]) -> Vec<String> {
    model
        .signals
        .iter()
        .zip(&model.ranges)
        .zip(columns)
        .filter_map(|((s, r), c)| {
            let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let tol = 1e-9 * (r.max - r.min).abs().max(1.0);
            (lo < r.min - tol || hi > r.max + tol).then(|| {
                format!(
                    "warning: '{}' spans [{}, {}] but the model was trained on [{}, {}]: the model extrapolates",
                    s.name,
                    Short(lo),
                    Short(hi),
                    Short(r.min),
                    Short(r.max)
                )
            })
        })
        .collect()
}

/// One record's file, measured output and model output.
type Run<'a> = (&'a PathBuf, Vec<f64>, Scored);

/// One record's file, fit and scored samples.
type RecordFit<'a> = (&'a PathBuf, Fit, usize);

/// `mmnarx simulate` (`kind` simulation) and `mmnarx predict` (prediction): every record run
/// alone, the outputs written to `--out`, the fits reported.
pub fn run(args: SimArgs, kind: ErrorKind) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        let mut inputs = output::data_inputs(&args.data);
        inputs.push(("--model", Some(&args.model)));
        output::ensure_not_an_input(out, &inputs)?;
    }
    let multi = model_file::load(&args.model)?.into_multi();
    let (switching, adapt) = combination(&args, &multi)?;
    let runs = run_records(&args, &multi, kind, (switching, adapt))?;
    if let Some(out) = &args.out {
        write_outputs(out, &multi, &runs)?;
    }
    let start = args.skip.max(multi.max_lag());
    let per_record: Vec<RecordFit<'_>> = runs
        .iter()
        .map(|(path, y, scored)| (*path, scored.fit, y.len() - start))
        .collect();
    // the scored rows of every record, pooled
    let (pooled_y, pooled_model): (Vec<f64>, Vec<f64>) = runs
        .iter()
        .flat_map(|(_, y, scored)| {
            y[start..]
                .iter()
                .copied()
                .zip(scored.output.y[start..].iter().copied())
        })
        .unzip();
    let pooled = (Fit::of(&pooled_y, &pooled_model), pooled_y.len());
    if args.json {
        return json_line(&SimLine::new(&per_record, pooled, start, kind));
    }
    print_fits(&args, &multi, kind, (&per_record, pooled), start)
}

/// How `--switching` and `--adapt` combine the local models (refused on a single model: they
/// would do nothing).
fn combination(args: &SimArgs, multi: &MultiModel) -> anyhow::Result<(Switching, Option<Adapt>)> {
    for (given, option) in [
        (args.adapt.is_some(), "--adapt"),
        (args.switching.is_some(), "--switching"),
    ] {
        anyhow::ensure!(
            !given || multi.partition().is_some(),
            "{option} applies to a multiple model, but {} holds a single model",
            args.model.display()
        );
    }
    let adapt = args.adapt.as_deref().map(parse_adapt).transpose()?;
    let switching = match args.switching {
        Some(SwitchingArg::Hierarchical) => Switching::Hierarchical,
        Some(SwitchingArg::Mixing) | None => Switching::Mixing,
    };
    Ok((switching, adapt))
}

/// What `kind` is called in the messages.
fn what(kind: ErrorKind) -> &'static str {
    match kind {
        ErrorKind::Simulation => "free-run simulation",
        ErrorKind::Prediction => "one-step prediction",
    }
}

/// Every record of `--data` run alone, from its own measured initial rows (range warnings on
/// stderr).
fn run_records<'a>(
    args: &'a SimArgs,
    multi: &MultiModel,
    kind: ErrorKind,
    (switching, adapt): (Switching, Option<Adapt>),
) -> anyhow::Result<Vec<Run<'a>>> {
    let model = &multi.modes()[0];
    let names: Vec<&str> = model.signals.iter().map(|s| s.name.as_str()).collect();
    let mut runs = Vec::new();
    for path in &args.data {
        let data = Dataset::load_with_delayed(path, &names)?;
        let columns = model.columns(&data)?;
        let scored = score(multi, &columns, args.skip, kind, switching, adapt);
        if let Err(e @ CompareError::NothingToScore { .. }) = &scored {
            anyhow::bail!("{}: {e}", path.display());
        }
        for w in range_warnings(model, &columns) {
            match args.data.len() {
                1 => tell!("{w}"),
                _ => tell!("{}: {w}", path.display()),
            }
        }
        let scored = scored.map_err(|e| match e {
            CompareError::Diverged { row, .. } => anyhow::anyhow!(
                "{}: the model output is not finite from line {} on (row {row}): the {} diverged; the model is unstable on this data (outside its training range?)",
                path.display(),
                row + 2,
                what(kind),
            ),
            e => anyhow::Error::new(e).context(path.display().to_string()),
        })?;
        runs.push((path, columns[0].to_vec(), scored));
    }
    Ok(runs)
}

/// `--out`: the measured and model outputs of every run (a `record` column numbering them when
/// there are several, the weights `w_*` of a multiple model).
fn write_outputs(out: &Path, multi: &MultiModel, runs: &[Run<'_>]) -> anyhow::Result<()> {
    let mut names = vec!["y".to_owned(), "y_sim".to_owned()];
    let column = |f: &dyn Fn(&Run) -> Vec<f64>| -> Vec<f64> { runs.iter().flat_map(f).collect() };
    let mut values = vec![column(&|r| r.1.clone()), column(&|r| r.2.output.y.clone())];
    if runs.len() > 1 {
        names.push("record".to_owned());
        values.push(
            runs.iter()
                .enumerate()
                .flat_map(|(i, r)| vec![(i + 1) as f64; r.1.len()])
                .collect(),
        );
    }
    if multi.partition().is_some() {
        for m in 0..runs[0].2.output.modes {
            names.push(format!("w_{}", m + 1));
            values.push(column(&|r| {
                (0..r.1.len())
                    .map(|k| r.2.output.weights[k * r.2.output.modes + m])
                    .collect()
            }));
        }
    }
    let sim = Dataset::new(out.display().to_string(), names, values)
        .map_err(|_| anyhow::anyhow!("the model output is not finite: the simulation diverged"))?;
    sim.write_csv(out)?;
    Ok(())
}

/// The fit of one record in the line.
#[derive(Serialize)]
struct FitLine<'a> {
    #[serde(with = "json_float")]
    rmse: f64,
    #[serde(with = "json_float")]
    max_abs_error: f64,
    #[serde(with = "json_float")]
    nrmse: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    data: Option<&'a Path>,
    #[serde(skip_serializing_if = "Option::is_none")]
    samples: Option<usize>,
}

impl<'a> FitLine<'a> {
    fn new(fit: &Fit, data: Option<&'a Path>, samples: Option<usize>) -> Self {
        Self {
            rmse: fit.rmse,
            max_abs_error: fit.max_abs_error,
            nrmse: fit.nrmse,
            data,
            samples,
        }
    }
}

/// The `--json` line: the pooled fit, and each record's when there are several.
#[derive(Serialize)]
struct SimLine<'a> {
    #[serde(flatten)]
    pooled: FitLine<'a>,
    skip: usize,
    error: ErrorKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    records: Option<Vec<FitLine<'a>>>,
}

impl<'a> SimLine<'a> {
    fn new(
        per_record: &'a [RecordFit<'a>],
        (pooled, samples): (Fit, usize),
        skip: usize,
        error: ErrorKind,
    ) -> Self {
        Self {
            pooled: FitLine::new(&pooled, None, Some(samples)),
            skip,
            error,
            records: (per_record.len() > 1).then(|| {
                per_record
                    .iter()
                    .map(|(path, f, n)| FitLine::new(f, Some(path.as_path()), Some(*n)))
                    .collect()
            }),
        }
    }
}

/// The human summary: each record's fit, the pooled one when there are several.
fn print_fits(
    args: &SimArgs,
    multi: &MultiModel,
    kind: ErrorKind,
    (per_record, (pooled, samples)): (&[RecordFit<'_>], (Fit, usize)),
    start: usize,
) -> anyhow::Result<()> {
    let (what, output) = (what(kind), &multi.modes()[0].signals[0].name);
    for (path, f, n) in per_record {
        say!(
            "{what} of '{}' on {} ({n} scored samples after {start} initial rows):",
            output,
            path.display(),
        )?;
        say!(
            "  RMSE = {:.6}   max |e| = {:.6}   NRMSE = {:.4}",
            f.rmse,
            f.max_abs_error,
            f.nrmse
        )?;
    }
    if per_record.len() > 1 {
        say!(
            "pooled over {} records ({samples} scored samples, each record from its own initial rows):",
            per_record.len()
        )?;
        say!(
            "  RMSE = {:.6}   max |e| = {:.6}   NRMSE = {:.4}",
            pooled.rmse,
            pooled.max_abs_error,
            pooled.nrmse
        )?;
    }
    if let Some(out) = &args.out {
        say!("  outputs written to {}", out.display())?;
    }
    Ok(())
}
