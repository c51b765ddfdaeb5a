//! Identify Cascaded Tanks from its training record as `mmnarx fit --auto` does: the settings
//! search (blocked cross-validation of the free run), then the chosen setting fitted on the whole
//! record and written to a model file.
//!
//! `cargo run --release --example fit`

use std::path::Path;

use mmnarx::identify::data::Dataset;
use mmnarx::identify::search::Validation;
use mmnarx::model_file::{self, ModelBody};
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::settings_search::{AutoSpec, run};

/// Fits the model and returns its free-run validation J.
fn fit(out: &Path) -> Result<f64, Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cascaded_tanks");
    let data = Dataset::load(&dir.join("train.csv"))?;
    let found = run(&data, &AutoSpec::new("y", "u", false), &())?;
    let setting = found.setting().ok_or("no setting chosen")?;
    println!(
        "{} settings scored on {} blocks",
        found.entries.len(),
        found.blocks
    );
    let fitted = fit_multi(
        &data,
        &setting.spec,
        &setting.multi,
        Validation::Fraction(0.3),
        &(),
    )?;
    let model = &fitted.model.modes()[0];
    println!(
        "chosen: intercept {}, s_max {}, {} parameters",
        setting.spec.intercept,
        setting.spec.smax,
        model.theta.len()
    );
    for (name, theta) in model.term_names().iter().zip(&model.theta) {
        println!("  {theta:+.6e} * {name}");
    }
    model_file::save(out, &ModelBody::single(model.clone()))?;
    Ok(fitted.j)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::temp_dir().join("mmnarx-example-tanks.json");
    let j = fit(&out)?;
    println!(
        "validation J = {j:.4} V; model written to {}",
        out.display()
    );
    Ok(())
}

#[test]
fn the_example_fits_a_model_that_validates() {
    let out = std::env::temp_dir().join(format!("mmnarx-example-fit-{}.json", std::process::id()));
    let j = fit(&out).unwrap();
    assert!(j > 0.0 && j < 1.5, "validation J {j}");
    assert!(model_file::load(&out).is_ok());
}
