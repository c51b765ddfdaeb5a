//! `mmnarx plant NAME`: a built-in plant as a process speaking the controller protocol on
//! stdin/stdout (header line, values at k = 0, then one line of measurements per control line).

use clap::Args;

use mmnarx::plants::{builtin_variant, protocol::serve};

use super::generate::{PlantName, variant_help};

#[derive(Debug, Args)]
pub struct PlantArgs {
    /// Which built-in plant.
    #[arg(value_enum)]
    plant: PlantName,
    #[arg(long, default_value = "default", help = variant_help())]
    variant: String,
    /// Seed of the measurement noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run(args: PlantArgs) -> anyhow::Result<()> {
    let mut plant = builtin_variant(args.plant.as_str(), &args.variant, args.seed)?;
    let stdin = std::io::stdin();
    serve(plant.as_mut(), stdin.lock(), std::io::stdout().lock())?;
    Ok(())
}
