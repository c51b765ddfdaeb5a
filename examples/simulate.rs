//! Validate a model on a record it was not fitted on: fit Cascaded Tanks on its training record,
//! simulate the test record free-run from its inputs only (the first 50 rows the initial
//! condition), and print the indices `mmnarx compare` prints.
//!
//! `cargo run --release --example simulate`

use std::path::Path;

use mmnarx::compare::Fit;
use mmnarx::identify::data::Dataset;
use mmnarx::identify::metrics::KappaWeights;
use mmnarx::identify::search::{OrderRange, SearchSpec, Validation, search};

/// Rows of the test record used as initial condition and not scored.
const SKIP: usize = 50;

/// The free-run indices of the test record.
fn validate() -> Result<Fit, Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cascaded_tanks");
    let train = Dataset::load(&dir.join("train.csv"))?;
    let test = Dataset::load(&dir.join("test.csv"))?;
    // a polynomial NARX in y of degree 3, affine in u, with an intercept, κ on accuracy alone
    let spec = SearchSpec {
        kappa: KappaWeights {
            k1: 1.0,
            k2: 1.0,
            k3: 0.0,
        },
        inputs: vec!["y".into()],
        smax: 3,
        intercept: true,
        n: OrderRange::new(1, 4)?,
        p: OrderRange::new(0, 4)?,
        ..SearchSpec::new("y", "u")
    };
    let model = search(&train, &spec, Validation::Fraction(0.3), &())?.model;
    let columns = model.columns(&test)?;
    let simulated = model.simulate(&columns, SKIP);
    let measured = test.column("y")?;
    Ok(Fit::of(&measured[SKIP..], &simulated[SKIP..]))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let fit = validate()?;
    println!(
        "free run on the test record: RMSE {:.4} V, max |e| {:.4} V, NRMSE {:.3}, fit {:.1} %",
        fit.rmse, fit.max_abs_error, fit.nrmse, fit.fit_percent
    );
    Ok(())
}

#[test]
fn the_example_validates_on_the_test_record() {
    let fit = validate().unwrap();
    // a model far better than the output's mean, far from perfect on this record
    // the exhaustive single NARX of tests/cascaded_tanks.rs
    assert!((fit.rmse - 0.5771).abs() < 1e-3, "{fit:?}");
}
