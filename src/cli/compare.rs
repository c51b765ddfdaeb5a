//! `mmnarx compare`: a model against a record — fit, residual tests, parameter standard errors.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use mmnarx::compare::compare;
use mmnarx::identify::data::Dataset;
use mmnarx::model_file;
use mmnarx::report::compare as tables;

use super::output::{self, json_line, say};

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Model file written by `mmnarx fit`.
    #[arg(long)]
    model: PathBuf,
    /// Record to compare with: CSV with the model's columns (a test record the model was not
    /// fitted on).
    #[arg(long)]
    data: PathBuf,
    /// Rows used as initial condition and not scored (at least the model's largest lag).
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Residual lags of the correlation tests.
    #[arg(long, default_value_t = 25)]
    lags: usize,
    /// Write a self-contained HTML report (plots as inline SVG).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        output::ensure_not_an_input(
            out,
            &[("--data", Some(&args.data)), ("--model", Some(&args.model))],
        )?;
    }
    anyhow::ensure!(args.lags >= 1, "--lags takes a whole number of lags ≥ 1");
    let model = model_file::load(&args.model)?.into_multi();
    let first = &model.modes()[0];
    let names: Vec<&str> = first.signals.iter().map(|s| s.name.as_str()).collect();
    let data = Dataset::load_with_delayed(&args.data, &names)?;
    let columns = first.columns(&data)?;
    let c = compare(&model, &columns, args.skip, args.lags)
        .with_context(|| args.data.display().to_string())?;
    if let Some(out) = &args.out {
        let report = tables::report(
            &c,
            &args.model.display().to_string(),
            &args.data.display().to_string(),
        )?;
        mmnarx::output_file::write(out, |f| {
            use std::io::Write;
            f.write_all(report.to_html().as_bytes())
        })
        .with_context(|| format!("{}: cannot write the report", out.display()))?;
    }
    if args.json {
        let mut v = serde_json::to_value(&c)?;
        if let Some(out) = &args.out {
            v["report"] = serde_json::json!(out);
        }
        return json_line(&v);
    }
    say!("{} against {}", args.model.display(), args.data.display())?;
    let mut shown = vec![tables::fit_table(&c), tables::residual_table(&c)];
    shown.extend(tables::parameter_tables(&c));
    for (i, t) in shown.iter().enumerate() {
        let gap = if i == 0 { "" } else { "\n" };
        say!("{gap}{}", t.to_text().trim_end())?;
    }
    if let Some(out) = &args.out {
        say!("\nreport written to {}", out.display())?;
    }
    Ok(())
}
