//! `mmnarx simulate` and `mmnarx predict`: a model on a CSV log.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use serde_json::json;

use mmnarx::compare::{CompareError, Fit, Scored, score};
use mmnarx::identify::data::Dataset;
use mmnarx::identify::model::{ErrorKind, LocalModel};
use mmnarx::json_float::value as num;
use mmnarx::model_file;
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
    /// Data: CSV with the model's columns.
    #[arg(long)]
    data: PathBuf,
    /// Rows used as initial condition and not scored (at least the model's largest lag).
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Write the measured and model outputs, one row per data row.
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

pub fn run(args: SimArgs, kind: ErrorKind) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        output::ensure_not_an_input(
            out,
            &[("--data", Some(&args.data)), ("--model", Some(&args.model))],
        )?;
    }
    let multi = model_file::load(&args.model)?.into_multi();
    // weights belong to a partition: on a single model the options would do nothing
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
    let model = &multi.modes()[0];
    let names: Vec<&str> = model.signals.iter().map(|s| s.name.as_str()).collect();
    let data = Dataset::load_with_delayed(&args.data, &names)?;
    let columns = model.columns(&data)?;
    let scored = score(&multi, &columns, args.skip, kind, switching, adapt);
    if let Err(e @ CompareError::NothingToScore { .. }) = &scored {
        anyhow::bail!("{}: {e}", args.data.display());
    }
    for w in range_warnings(model, &columns) {
        tell!("{w}");
    }
    let Scored {
        start,
        output: mixed,
        fit: Fit {
            rmse,
            max_abs_error: max_abs,
            nrmse,
            ..
        },
    } = scored.map_err(|e| match e {
        CompareError::Diverged { row, .. } => anyhow::anyhow!(
            "{}: the model output is not finite from line {} on (row {row}): the {} diverged; the model is unstable on this data (outside its training range?)",
            args.data.display(),
            row + 2,
            match kind {
                ErrorKind::Simulation => "free-run simulation",
                ErrorKind::Prediction => "prediction",
            }
        ),
        e => anyhow::Error::new(e).context(args.data.display().to_string()),
    })?;
    let y_model = &mixed.y;
    let y = columns[0];
    let samples = y.len() - start;
    if let Some(out) = &args.out {
        let mut names = vec!["y".to_owned(), "y_sim".to_owned()];
        let mut values = vec![y.to_vec(), y_model.clone()];
        if multi.partition().is_some() {
            for m in 0..mixed.modes {
                names.push(format!("w_{}", m + 1));
                values.push(
                    (0..y.len())
                        .map(|k| mixed.weights[k * mixed.modes + m])
                        .collect(),
                );
            }
        }
        let sim = Dataset::new(out.display().to_string(), names, values).map_err(|_| {
            anyhow::anyhow!("the model output is not finite: the simulation diverged")
        })?;
        sim.write_csv(out)?;
    }
    let what = match kind {
        ErrorKind::Simulation => "free-run simulation",
        ErrorKind::Prediction => "one-step prediction",
    };
    if args.json {
        json_line(&json!({
            "rmse": num(rmse), "max_abs_error": num(max_abs), "nrmse": num(nrmse),
            "samples": samples,
            "skip": start, "error": kind,
        }))?;
    } else {
        say!(
            "{what} of '{}' on {} ({} scored samples after {start} initial rows):",
            model.signals[0].name,
            args.data.display(),
            samples
        )?;
        say!("  RMSE = {rmse:.6}   max |e| = {max_abs:.6}   NRMSE = {nrmse:.4}")?;
        if let Some(out) = &args.out {
            say!("  outputs written to {}", out.display())?;
        }
    }
    Ok(())
}
