//! `mmnarx demo`: the whole method on the built-in engine, with the paper's two tables and an
//! HTML report.

use super::output::say;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

mod experiment;

use experiment::{self as demo, DemoOptions};

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory for data, models, logs, figures and report.html.
    #[arg(long, default_value = "mmnarx-demo")]
    out: PathBuf,
    /// Seed of the experiment, the tuning cycle and the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A short run (fewer training samples): for tests and a quick look.
    #[arg(long)]
    short: bool,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new_spinner()
    } else {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden())
    };
    if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed}] {msg}") {
        bar.set_style(style);
    }
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let opts = DemoOptions {
        out: args.out.clone(),
        seed: args.seed,
        short: args.short,
    };
    let result = demo::run(&opts, &mut |msg| bar.set_message(msg.to_owned()));
    bar.finish_and_clear();
    let result = result?;
    say!(
        "{}",
        demo::table1(&result.identification, result.chosen).to_text()
    )?;
    say!("{}", demo::table2(&result.control).to_text())?;
    say!(
        "Every controller was tuned on the identified model and the validation part of the training record (never on the engine):"
    )?;
    super::tune::print_summary(&result.tuning)?;
    say!(
        "report: {}  (data, models and logs beside it; {:.1} s)",
        result.report.display(),
        start.elapsed().as_secs_f64()
    )?;
    Ok(())
}
