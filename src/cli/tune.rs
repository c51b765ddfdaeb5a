//! `mmnarx tune`: robust tuning of the controllers from the model and a validation record.

use std::path::{Path, PathBuf};

use clap::Args;

use mmnarx::identify::data::Dataset;
use mmnarx::model_file;
use mmnarx::tune::{LawTuning, TuneOptions, Tuning, tune_from};

use super::bounds::BoundsArgs;
use super::output::{self, json_line};
use super::output::{say, tell};

#[derive(Debug, Args)]
pub struct TuneArgs {
    /// Model file written by `mmnarx fit`.
    #[arg(long)]
    model: PathBuf,
    /// Validation record (CSV with the model's columns); without it the runs are made from the
    /// model file alone (inputs at mid-range, schedule swept, reference steps). Repeat for
    /// several records: no run spans two.
    #[arg(long)]
    data: Vec<PathBuf>,
    /// Reference the loop will track (CSV with a column `r`); default: steps over the record's
    /// 10–90 % output range.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// The actuator's limits.
    #[command(flatten)]
    bounds: BoundsArgs,
    /// Delay uncertainty ±N samples around the model's nk; default: the modes' largest
    /// input-lag count p, held to [2, 6].
    #[arg(long, value_name = "N")]
    delay_spread: Option<usize>,
    /// Gain uncertainty ε (the gain ranges over [1/(1+ε), 1+ε]); default: the model's
    /// free-run NRMSE on the record, held to [0.1, 0.5].
    #[arg(long, value_name = "EPS", allow_hyphen_values = true)]
    gain_spread: Option<f64>,
    /// Samples per tuning run taken from the record.
    #[arg(long, default_value_t = 2000)]
    run_length: usize,
    /// Tuning runs taken from the record, spread over it (at most as many as fit in it without
    /// overlap; the summary says how many were used).
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Tuning file to write.
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

/// Reads the column `r` of a reference file.
pub fn reference(path: &Path) -> anyhow::Result<Vec<f64>> {
    Ok(Dataset::load_selected(path, Some(&["r"]))?
        .column("r")?
        .to_vec())
}

/// One law's line of the summary.
pub fn describe(name: &str, t: &LawTuning) -> String {
    let adapt = match t.adapt {
        Some((a, m)) => format!("re-weighting α {a:.4}, M {m}"),
        None => "no re-weighting".into(),
    };
    let m = &t.margins;
    format!(
        "{name}: error pole {:.4}, horizon {}, PID k1 {} k2 {}, {adapt}; robust J {:.6} (nominal {:.6}); margins: delay {:+}..{:+} samples, gain ×{:.2}..×{:.2}",
        t.pole,
        t.horizon,
        t.pid[0],
        t.pid[1],
        t.score,
        t.nominal,
        m.delay_min,
        m.delay_max,
        m.gain_min,
        m.gain_max
    )
}

/// The human summary of a tuning.
pub fn print_summary(t: &Tuning) -> anyhow::Result<()> {
    say!(
        "tuned on the {} ({} run{} of {} samples), uncertainty: delay ±{} samples, gain ×/÷ {:.3}",
        if t.source == "record" {
            "validation record"
        } else {
            "model file alone"
        },
        t.runs,
        if t.runs == 1 { "" } else { "s" },
        t.run_length,
        t.uncertainty.delay,
        1.0 + t.uncertainty.gain
    )?;
    say!("  {}", describe("mixing", &t.mixing))?;
    if let Some(h) = &t.hierarchical {
        say!("  {}", describe("hierarchical", h))?;
    }
    for reason in &t.unstable {
        say!("  {reason} (control --switching hierarchical refuses this tuning)")?;
    }
    let (kp, ki) = t.pi.gains();
    say!(
        "  PI + map: KP {kp:.6}, KI {ki:.6} (loop gains {} / {} over the model's steady gain {:.6}); robust J {:.6}",
        t.pi.kp,
        t.pi.ki,
        t.pi.gain,
        t.pi.score
    )
}

pub fn run(args: TuneArgs) -> anyhow::Result<()> {
    let mut inputs = output::data_inputs(&args.data);
    inputs.push(("--model", Some(&args.model)));
    inputs.push(("--reference", args.reference.as_deref()));
    output::ensure_out_dir(&args.out)?;
    output::ensure_not_an_input(&args.out, &inputs)?;
    let bounds = args.bounds.bounds()?;
    let model = model_file::load(&args.model)?.into_multi();
    let data = if args.data.is_empty() {
        None
    } else {
        let names: Vec<&str> = model.modes()[0]
            .signals
            .iter()
            .map(|s| s.name.as_str())
            .collect();
        Some(super::fit::load_records(&args.data, &names)?)
    };
    let r = args.reference.as_deref().map(reference).transpose()?;
    mmnarx::control::feedforward::UnionModel::new(model.modes())?;
    if let Some(r) = &r {
        for w in mmnarx::tune::preflight::warnings(&model, bounds, r) {
            tell!("warning: {w}");
        }
    }
    let options = TuneOptions {
        delay_spread: args.delay_spread,
        gain_spread: args.gain_spread,
        run_length: args.run_length,
        runs: args.runs,
    };
    let tuning = tune_from(&model, data.as_ref(), r.as_deref(), bounds, options, None)?;
    mmnarx::tune::save(&args.out, &tuning)?;
    if args.json {
        /// The line: the tuning file written and its contents.
        #[derive(serde::Serialize)]
        struct Line<'a, T> {
            out: &'a std::path::Path,
            tuning: T,
        }
        json_line(&Line {
            out: &args.out,
            tuning: &tuning,
        })?;
    } else {
        print_summary(&tuning)?;
        say!("tuning written to {}", args.out.display())?;
    }
    Ok(())
}
