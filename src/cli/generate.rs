//! `mmnarx generate PLANT --out DIR`: identification data from a built-in plant.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use mmnarx::plants;

use super::output::json_line;
use super::output::say;

/// Built-in plants that can generate identification data and be served.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PlantName {
    /// Mean-value spark-ignition engine, air-to-fuel ratio (lambda) from injection pulse width.
    Engine,
    /// Two cascaded water tanks, lower level from pump voltage, outlet valve as disturbance.
    Tanks,
}

impl PlantName {
    /// The name the library's `plants::builtin_variant` and `plants::generate` take.
    pub fn as_str(self) -> &'static str {
        match self {
            PlantName::Engine => "engine",
            PlantName::Tanks => "tanks",
        }
    }
}

/// The `--variant` help: every built-in plant's variant names.
pub fn variant_help() -> String {
    format!(
        "The plant's parameter set (engine: {}; tanks: {})",
        plants::engine::VARIANTS.join(", "),
        plants::tanks::VARIANTS.join(", ")
    )
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Which built-in plant.
    #[arg(value_enum)]
    plant: PlantName,
    #[arg(long, default_value = "default", help = variant_help())]
    variant: String,
    /// Directory for train.csv, test.csv, reference.csv and meta.json (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Replace train.csv, test.csv, reference.csv and meta.json if --out already holds them
    /// (without it, existing files are an error and nothing is written).
    #[arg(long)]
    force: bool,
    /// Seed of the excitation and the measurement noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

pub fn run(args: GenerateArgs) -> anyhow::Result<()> {
    let name = args.plant.as_str();
    let existing = plants::metadata::existing_files(&args.out);
    anyhow::ensure!(
        args.force || existing.is_empty(),
        "--out {} already holds {}: pass --force to replace them",
        args.out.display(),
        existing.join(", ")
    );
    let meta = plants::generate(name, &args.variant, &args.out, args.seed)?;
    if args.json {
        /// The line: the directory written and the metadata of the data.
        #[derive(serde::Serialize)]
        struct Line<'a, M> {
            dir: &'a std::path::Path,
            meta: M,
        }
        json_line(&Line {
            dir: &args.out,
            meta: &meta,
        })?;
    } else {
        say!(
            "{name} (variant {}) identification data (seed {}) written to {}: train.csv, test.csv, reference.csv, meta.json",
            args.variant,
            args.seed,
            args.out.display()
        )?;
    }
    Ok(())
}
