//! `mmnarx control`: the closed loop against an external plant process.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, ValueEnum};
use serde_json::json;

use mmnarx::closed_loop::{ControlLaw, CsvLog, LogSink, MemoryLog, PiController, Summary, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller, Settings, Weighting};
use mmnarx::control::pid::PidGains;
use mmnarx::identify::data::Dataset;
use mmnarx::model_file;
use mmnarx::plants::Plant;
use mmnarx::plants::protocol::{DEFAULT_TIMEOUT, ProcessPlant};

use super::output::{self, json_line, parse_list};

/// How the local models are combined in the loop.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SwitchingArg {
    /// Normalised salience (the paper's mixing).
    Mixing,
    /// The mode of largest salience, with hysteresis.
    Hierarchical,
}

/// Which control law.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LawArg {
    /// Model-inversion feedforward + nonlinear PID + anti-windup.
    Model,
    /// A plain PI controller (the baseline).
    Pi,
}

#[derive(Debug, Args)]
pub struct ControlArgs {
    /// Model file written by `mmnarx fit` (not needed with --controller pi).
    #[arg(long, required_unless_present = "pi")]
    model: Option<PathBuf>,
    /// Plant command, run with `sh -c`.
    #[arg(long)]
    plant_cmd: String,
    /// Seconds to wait for each line of the plant (header, initial values, every answer) before
    /// stopping with an error: a plant that hangs without dying.
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_TIMEOUT.as_secs_f64())]
    plant_timeout: f64,
    /// Reference: CSV with a column `r`; the loop runs for its length.
    #[arg(long)]
    reference: PathBuf,
    /// Lower control bound.
    #[arg(long, allow_hyphen_values = true)]
    u_min: f64,
    /// Upper control bound.
    #[arg(long, allow_hyphen_values = true)]
    u_max: f64,
    /// Control law.
    #[arg(long, value_enum, default_value = "model")]
    controller: LawArg,
    /// PI gains KP,KI for --controller pi (u = KP e + KI Σe, e = r − y).
    #[arg(long, allow_hyphen_values = true)]
    pi: Option<String>,
    /// Name of the measured output for --controller pi (default: the plant's first signal).
    #[arg(long)]
    y: Option<String>,
    /// Mixing or hierarchical switching of the local models.
    #[arg(long, value_enum, default_value = "mixing")]
    switching: SwitchingArg,
    /// Online re-weighting (8): ALPHA,M.
    #[arg(long)]
    adapt: Option<String>,
    /// Desired discrete-time error poles P1,… (|p| < 1).
    #[arg(long, allow_hyphen_values = true)]
    poles: Option<String>,
    /// Nonlinear PID gains K1,K2,K3,K4,K5 (output units).
    #[arg(long, allow_hyphen_values = true)]
    pid: Option<String>,
    /// Write the closed-loop log (k, r, y, u, u_ff, u_fb, w_*), row by row.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

/// The model-based controller for a model file and the plant's signal names.
pub fn model_controller(
    path: &std::path::Path,
    settings: Settings,
    names: &[String],
) -> anyhow::Result<Controller> {
    let multi = model_file::load(path)?.into_multi();
    Ok(Controller::new(
        multi.modes(),
        multi.partition().cloned(),
        settings,
        names,
    )?)
}

/// Settings from the command-line options.
pub fn settings(args: &ControlArgs, bounds: Bounds) -> anyhow::Result<Settings> {
    let mut s = Settings::new(bounds);
    if let Some(p) = &args.poles {
        s.poles = parse_list(p, "--poles")?;
    }
    if let Some(p) = &args.pid {
        let k = parse_list(p, "--pid")?;
        anyhow::ensure!(k.len() == 5, "--pid takes five gains K1,K2,K3,K4,K5");
        s.pid = PidGains {
            k1: k[0],
            k2: k[1],
            k3: k[2],
            k4: k[3],
            k5: k[4],
        };
    }
    if let Some(a) = &args.adapt {
        let v = parse_list(a, "--adapt")?;
        anyhow::ensure!(
            v.len() == 2 && v[1] >= 1.0 && v[1].fract() == 0.0,
            "--adapt takes ALPHA,M with a whole window M ≥ 1"
        );
        s.adapt = Some((v[0], v[1] as usize));
    }
    s.weighting = match args.switching {
        SwitchingArg::Mixing => Weighting::Mixing,
        SwitchingArg::Hierarchical => Weighting::Hierarchical,
    };
    Ok(s)
}

/// Prints a closed-loop summary (or its JSON line).
pub fn report(summary: &Summary, json: bool, nonfinite: usize, label: &str) {
    if json {
        json_line(&json!({
            "J": summary.j, "e_max": summary.e_max, "J_u": summary.j_u, "steps": summary.steps,
            "u_min_seen": summary.u_min_seen, "u_max_seen": summary.u_max_seen,
            "nonfinite_measurements": summary.nonfinite_measurements.max(nonfinite),
        }));
    } else {
        println!(
            "{label}: {} steps, J = {:.6}, e_m = {:.6}, J_u = {:.6}, u in [{:.4}, {:.4}], {} non-finite measurements",
            summary.steps,
            summary.j,
            summary.e_max,
            summary.j_u,
            summary.u_min_seen,
            summary.u_max_seen,
            summary.nonfinite_measurements.max(nonfinite)
        );
    }
}

pub fn run_cmd(args: ControlArgs) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        output::ensure_not_an_input(
            out,
            &[
                ("--reference", Some(&args.reference)),
                ("--model", args.model.as_deref()),
            ],
        )?;
    }
    let bounds = Bounds::new(args.u_min, args.u_max)?;
    let reference = Dataset::load_selected(&args.reference, Some(&["r"]))?;
    let r = reference.column("r")?.to_vec();
    anyhow::ensure!(
        args.plant_timeout.is_finite() && args.plant_timeout > 0.0,
        "--plant-timeout takes a positive number of seconds (got {})",
        args.plant_timeout
    );
    let timeout = Duration::from_secs_f64(args.plant_timeout);
    let mut plant = ProcessPlant::spawn_with_timeout(&args.plant_cmd, timeout)?;
    let names: Vec<String> = plant.signal_names().to_vec();
    let (mut law, output): (Box<dyn ControlLaw>, usize) = match args.controller {
        LawArg::Model => {
            let path = args
                .model
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("--model is required with --controller model"))?;
            let ctl = model_controller(path, settings(&args, bounds)?, &names)?;
            let y_name = ctl.output_name().to_owned();
            let out = plant.require(&[y_name.as_str()])?[0];
            (Box::new(ctl), out)
        }
        LawArg::Pi => {
            let g = parse_list(
                args.pi
                    .as_deref()
                    .ok_or_else(|| anyhow::anyhow!("--controller pi needs --pi KP,KI"))?,
                "--pi",
            )?;
            anyhow::ensure!(g.len() == 2, "--pi takes two gains KP,KI");
            let out = match &args.y {
                Some(y) => plant.require(&[y.as_str()])?[0],
                None => 0,
            };
            (Box::new(PiController::new(g[0], g[1], bounds, out)?), out)
        }
    };
    let weight_names: Vec<String> = (1..=law.weights().len())
        .map(|i| format!("w_{i}"))
        .collect();
    let weight_refs: Vec<&str> = weight_names.iter().map(String::as_str).collect();
    let mut memory = MemoryLog::default();
    let mut csv;
    let sink: &mut dyn LogSink = match &args.out {
        Some(p) => {
            csv = CsvLog::create(p, &weight_refs)
                .map_err(|e| anyhow::anyhow!("{}: cannot write the log: {e}", p.display()))?;
            &mut csv
        }
        None => &mut memory,
    };
    // keep the error's chain (the plant's own reason), and say where the partial log is
    let summary = run(&mut plant, law.as_mut(), &r, output, sink).map_err(|e| match &args.out {
        Some(p) => anyhow::Error::new(e).context(format!(
            "the closed loop stopped (the log so far is in {})",
            p.display()
        )),
        None => anyhow::Error::new(e),
    })?;
    plant.finish()?;
    report(&summary, args.json, 0, "closed loop");
    Ok(())
}
