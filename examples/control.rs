//! Close the loop on the built-in engine: identify lambda from the fuel pulse width with three
//! torque-scheduled local models (for control: invertible, one input delay for all modes; with a
//! constant term and fitted on the free-run error, as `mmnarx fit` does by default), tune
//! the controller on the model and a validation record (never on the engine), then regulate
//! lambda through the test drive cycle and print J, e_m and J_u (19).
//!
//! `cargo run --release --example control`

use mmnarx::closed_loop::{MemoryLog, Summary, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller, Weighting};
use mmnarx::identify::data::Dataset;
use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec, Validation};
use mmnarx::plants::{builtin_variant, generate};
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::schedule::spec::{LocalFit, MultiSpec, OutputError, ScheduleSpec, Zones};
use mmnarx::tune::{TuneOptions, model_map, tune_from};

/// The closed loop's indices on the test cycle.
fn regulate() -> Result<Summary, Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("mmnarx-example-control-{}", std::process::id()));
    generate("engine", "default", &dir, 1)?;
    let train = Dataset::load(&dir.join("train.csv"))?;
    let test = Dataset::load(&dir.join("test.csv"))?;
    let reference = Dataset::load(&dir.join("reference.csv"))?
        .column("r")?
        .to_vec();
    let spec = SearchSpec {
        inputs: vec!["throttle".into(), "speed".into(), "map".into()],
        p: OrderRange::new(0, 4)?,
        nk: OrderRange::new(1, 10)?,
        invertible: true,
        intercept: true,
        ..SearchSpec::new("lambda", "u")
    };
    let multi = MultiSpec {
        schedule: vec![ScheduleSpec {
            column: "torque".into(),
            zones: Zones::Auto(3),
            buffer: None,
        }],
        local: LocalFit::Weighted,
        joint_nk: true,
        search: SearchKind::Exhaustive,
        output_error: Some(OutputError::default()),
    };
    let model = fit_multi(&train, &spec, &multi, Validation::Fraction(0.3), &())?.model;
    let bounds = Bounds::new(0.5, 20.0)?;
    let map = model_map(&model, bounds);
    let tuning = tune_from(
        &model,
        Some(&test),
        Some(&reference),
        bounds,
        TuneOptions::default(),
        Some(&map),
    )?;
    let settings = tuning
        .mixing
        .settings(bounds, Weighting::Mixing, tuning.pi.fallback());
    let mut engine = builtin_variant("engine", "default", 7)?;
    let names = engine.signal_names().to_vec();
    let mut controller =
        Controller::new(model.modes(), model.partition().cloned(), settings, &names)?;
    let summary = run(
        engine.as_mut(),
        &mut controller,
        &reference,
        0,
        &mut MemoryLog::default(),
    )?;
    std::fs::remove_dir_all(&dir)?;
    Ok(summary)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let s = regulate()?;
    println!(
        "lambda through the test cycle: J = {:.4}, e_m = {:.4}, J_u = {:.2} ms²",
        s.j, s.e_max, s.j_u
    );
    Ok(())
}

#[test]
fn the_example_regulates_lambda() {
    let s = regulate().unwrap();
    // the mixing controller of tests/variants.rs on the same engine and recipe, which beats the
    // PI on the engine's fuel map there (J 0.0401, e_m 0.458)
    assert!(s.j < 0.0401 && s.e_max < 0.458, "J {} e_m {}", s.j, s.e_max);
}
