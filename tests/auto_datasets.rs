//! `mmnarx fit --auto` on the measured records shipped with the repository, exactly as a user
//! runs it: only the training record and the columns given, the settings chosen by revision 2 of
//! the protocol of docs/auto.md, then `mmnarx simulate` on the test record (read after the
//! revision was committed, once). Free-run test RMSE, the first `W` rows (the official initialisation window)
//! the initial condition, against the bench's least-squares pick (bench/RESULTS.md, every
//! setting chosen on the training tail):
//!
//! | record | `--auto` | bench, least squares | |
//! | --- | ---: | ---: | --- |
//! | Cascaded Tanks (W = 50) | 0.6350 V | 0.5637 V | 13 % worse |
//! | Cascaded Tanks, `--schedule y` | 0.6350 V (the single model wins) | 0.5908 V (multiple) | |
//! | Silverbox, multisine (W = 50) | 0.2308 mV | 0.3675 mV | 37 % better |
//! | Wiener–Hammerstein (W = 50) | 11.85 mV | 22.47 mV | 47 % better |
//! | EMPS (W = 20) | diverges (the test drives u twice as far as training) | 5.932 mm | lost |
//! | throttle valve, record 1 → record 3 | 0.6368 | — | |
//! | Bosch engine, three records → a fourth (W = 10) | 0.1968 | — | |
//!
//!
//! Records the project had never read before the protocol was fixed (DaISy; the first 70 % for
//! training, the rest for test, `W = 10`), against `mmnarx fit` with its defaults:
//!
//! | record | `--auto` | plain `fit` |
//! | --- | ---: | ---: |
//! | heat exchanger | 0.2184 °C | 0.6293 °C |
//! | flexible robot arm | 0.008190 | 0.05511 |
//! | ball and beam (open-loop unstable) | refused: no setting has a stable free run | 0.04493 (NRMSE 0.743) |
//!
//! Each figure is pinned to 1 %, so that a change of the protocol or of the fits shows here.

mod common;

use std::path::Path;

use common::cli::{json_ok, run, tmp};

/// `fit --auto` on `train` (`extra` flags added), then the free-run RMSE on `test` after
/// `skip` rows, in the record's unit.
fn auto_test_rmse(name: &str, train: &str, test: &str, skip: usize, extra: &[&str]) -> f64 {
    let model = tmp(&format!("{name}.json"));
    let m = model.to_str().unwrap();
    let mut args = vec!["fit", "--auto", "--data", train, "--y", "y", "--u", "u"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", m, "--json"]);
    json_ok(&run(&args));
    let skip = skip.to_string();
    let sim = json_ok(&run(&[
        "simulate", "--model", m, "--data", test, "--skip", &skip, "--json",
    ]));
    sim["rmse"].as_f64().unwrap()
}

/// `value` within 1 % of `pinned`.
fn pinned(value: f64, pinned: f64) {
    assert!(
        (value - pinned).abs() <= 0.01 * pinned,
        "{value} is no longer {pinned}"
    );
}

const TANKS: &str = "tests/data/cascaded_tanks";
const BENCH: &str = "bench/data";

fn path(dir: &str, file: &str) -> String {
    Path::new(dir).join(file).to_str().unwrap().to_owned()
}

#[test]
fn cascaded_tanks() {
    let (train, test) = (path(TANKS, "train.csv"), path(TANKS, "test.csv"));
    let single = auto_test_rmse("tanks", &train, &test, 50, &[]);
    pinned(single, 0.635017);
    // with the output as schedule the protocol keeps the single model: the same file
    let multi = auto_test_rmse("tanks_multi", &train, &test, 50, &["--schedule", "y"]);
    assert_eq!(multi, single);
}

#[test]
fn silverbox() {
    let rmse = auto_test_rmse(
        "silverbox",
        &path(BENCH, "silverbox/train.csv.gz"),
        &path(BENCH, "silverbox/test_multisine.csv.gz"),
        50,
        &[],
    );
    pinned(rmse, 0.000230799);
    // the bench's least-squares pick tests at 0.3675 mV
    assert!(rmse <= 1.05 * 0.0003675);
}

#[test]
fn wiener_hammerstein() {
    let rmse = auto_test_rmse(
        "wh",
        &path(BENCH, "wiener_hammerstein/train.csv.gz"),
        &path(BENCH, "wiener_hammerstein/test.csv.gz"),
        50,
        &[],
    );
    pinned(rmse, 0.0118470);
    // the bench's least-squares pick tests at 22.47 mV
    assert!(rmse <= 1.05 * 0.02247);
}

#[test]
fn throttle_valve() {
    let dir = "tests/data/throttle_valve";
    let (train, test) = (path(dir, "record1.csv"), path(dir, "record3.csv"));
    let single = auto_test_rmse("throttle", &train, &test, 10, &[]);
    pinned(single, 0.636847);
    // with the output as schedule the protocol keeps the single model: the same file
    let multi = auto_test_rmse("throttle_multi", &train, &test, 10, &["--schedule", "y"]);
    assert_eq!(multi, single);
}

/// EMPS: the chosen model (greedy over y and u@1, its output-error refinement refused on the
/// whole record for a pole near the unit circle, so least squares) diverges on the test record,
/// whose input reaches twice the training record's range; `simulate` says so and where.
#[test]
fn emps() {
    let model = tmp("emps.json");
    let m = model.to_str().unwrap();
    let train = path(BENCH, "emps/train.csv.gz");
    let fit = json_ok(&run(&[
        "fit", "--auto", "--data", &train, "--y", "y", "--u", "u", "--out", m, "--json",
    ]));
    assert_eq!(
        fit["auto"]["flags"],
        "--inputs y,u@1 --smax 3 --intercept --search greedy --output-error"
    );
    let test = path(BENCH, "emps/test.csv.gz");
    let out = run(&[
        "simulate", "--model", m, "--data", &test, "--skip", "20", "--json",
    ]);
    // the extrapolation warnings first, then the one error line
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(
        last.contains("the model output is not finite from line 23856 on"),
        "{err}"
    );
    assert!(err.contains("'u' spans"), "{err}");
}

/// Several records: the Bosch engine's exhaust-manifold temperature from the load (and the
/// speed as an input of the polynomial), fitted on three training measurements together and
/// simulated on a fourth. Against the two plain fits of the same columns on the same test rows:
/// the paper's least squares with the orders of tests/records.rs (`--n 1..2 --p 0..2
/// --intercept --least-squares`: 0.2030) is 3 % worse, `fit`'s defaults (0.1620) 18 % better —
/// the protocol's cross-validation scores its output-error setting worse than least squares here.
#[test]
fn bosch_engine_on_three_records() {
    let model = tmp("bosch.json");
    let m = model.to_str().unwrap();
    let flags = common::bosch_fit_flags();
    let mut args = vec!["fit", "--auto"];
    args.extend(flags.iter().map(String::as_str));
    args.extend(["--out", m, "--json"]);
    json_ok(&run(&args));
    let test = format!("{}/test_measurement_053.csv.gz", common::BOSCH);
    let sim = json_ok(&run(&[
        "simulate", "--model", m, "--data", &test, "--skip", "10", "--json",
    ]));
    pinned(sim["rmse"].as_f64().unwrap(), 0.196813);
}

#[test]
fn records_never_read_before_the_protocol_was_fixed() {
    let rmse = |name: &str| {
        let dir = format!("tests/data/{name}");
        auto_test_rmse(
            name,
            &path(&dir, "train.csv"),
            &path(&dir, "test.csv"),
            10,
            &[],
        )
    };
    pinned(rmse("heat_exchanger"), 0.218424);
    pinned(rmse("robot_arm"), 0.00819028);
    // an open-loop unstable plant: every setting fails a fold or diverges, and --auto says so
    let model = tmp("ball_and_beam.json");
    let out = run(&[
        "fit",
        "--auto",
        "--data",
        "tests/data/ball_and_beam/train.csv",
        "--y",
        "y",
        "--u",
        "u",
        "--out",
        model.to_str().unwrap(),
    ]);
    common::cli::fails_with(&out, "no setting could be scored");
    assert!(!model.exists());
}
