//! `mmnarx compare` on records of a known system: an ARX system with white equation noise, so
//! the right model leaves white one-step residuals and a model missing an input lag does not.

mod common;

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};

use common::cli::{fails_with, fit, json_ok, run, tmp};

/// y(k) = 0.6 y(k−1) + 0.8 u(k−1) + b2 u(k−2) + 0.1 w(k), u and w white (uniform, unit
/// variance).
fn record(name: &str, seed: u64, n: usize, b2: f64) -> PathBuf {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut white = move || (rng.random::<f64>() - 0.5) * 12f64.sqrt();
    let u: Vec<f64> = (0..n).map(|_| white()).collect();
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 0.6 * y[k - 1] + 0.8 * u[k - 1] + b2 * u[k - 2] + 0.1 * white();
    }
    let mut text = String::from("y,u\n");
    for (a, b) in y.iter().zip(&u) {
        text.push_str(&format!("{a},{b}\n"));
    }
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn compare(model: &Path, data: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "compare",
        "--model",
        model.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    json_ok(&run(&args))
}

#[test]
fn the_right_model_has_white_residuals_and_its_parameters_lie_within_their_errors() {
    let (train, test) = (
        record("train.csv", 1, 3000, 0.0),
        record("test.csv", 2, 3000, 0.0),
    );
    let m = tmp("arx.json");
    json_ok(&fit(
        &train,
        &m,
        &["--n", "1", "--p", "0", "--nk", "1", "--json"],
    ));
    let report = tmp("compare.html");
    let v = compare(&m, &test, &["--out", report.to_str().unwrap()]);
    assert_eq!(v["white"], true, "{v}");
    assert!(v["ljung_box"].as_f64().unwrap() < v["ljung_box_critical"].as_f64().unwrap());
    // one-step error = the noise 0.1 w: RMSE ≈ 0.1
    let rmse = v["prediction"]["rmse"].as_f64().unwrap();
    assert!((rmse - 0.1).abs() < 0.01, "one-step RMSE {rmse}");
    assert!(v["prediction"]["fit_percent"].as_f64().unwrap() > 85.0);
    // each estimate within 3 standard errors of the truth (0.6, 0.8)
    let p = &v["parameters"][0];
    for (j, truth) in [0.6, 0.8].iter().enumerate() {
        let theta = p["theta"][j].as_f64().unwrap();
        let se = p["standard_errors"][j].as_f64().unwrap();
        assert!(
            se > 0.0 && (theta - truth).abs() < 3.0 * se,
            "θ{j} = {theta} ± {se}"
        );
    }
    // the residuals do not correlate with the input either
    let cross = &v["cross"][0];
    assert_eq!(cross["input"], "u");
    assert!(cross["outside"].as_u64().unwrap() <= 6, "{cross}");
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.contains("<svg") && html.contains("Residual tests") && html.contains("θ"));
}

#[test]
fn a_model_missing_an_input_lag_fails_the_residual_tests() {
    let (train, test) = (
        record("train2.csv", 3, 3000, 0.5),
        record("test2.csv", 4, 3000, 0.5),
    );
    let m = tmp("short.json");
    json_ok(&fit(
        &train,
        &m,
        &["--n", "1", "--p", "0", "--nk", "1", "--json"],
    ));
    let v = compare(&m, &test, &[]);
    assert_eq!(v["white"], false, "{v}");
    // the residual holds 0.5 u(k−2): the cross-correlation with u peaks at τ = 2
    let r: Vec<f64> = v["cross"][0]["r"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let lags = v["lags"].as_u64().unwrap() as usize;
    let peak = (0..r.len())
        .max_by(|&a, &b| r[a].abs().total_cmp(&r[b].abs()))
        .unwrap();
    assert_eq!(peak, lags + 2, "{r:?}");
    assert!(r[peak].abs() > 10.0 * v["band"].as_f64().unwrap());
}

#[test]
fn text_output_shows_the_fit_and_the_tests() {
    let data = record("text.csv", 5, 500, 0.0);
    let m = tmp("text.json");
    json_ok(&fit(
        &data,
        &m,
        &["--n", "1", "--p", "0", "--nk", "1", "--json"],
    ));
    let out = run(&[
        "compare",
        "--model",
        m.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    for needle in [
        "free run",
        "one-step",
        "fit %",
        "Q =",
        "cross-correlation with u",
        "standard error",
    ] {
        assert!(text.contains(needle), "'{needle}' not in:\n{text}");
    }
}

#[test]
fn bad_input_is_one_clear_line() {
    let data = record("bad.csv", 6, 200, 0.0);
    let m = tmp("bad.json");
    json_ok(&fit(
        &data,
        &m,
        &["--n", "1", "--p", "0", "--nk", "1", "--json"],
    ));
    let (ms, ds) = (m.to_str().unwrap(), data.to_str().unwrap());
    fails_with(
        &run(&["compare", "--model", ms, "--data", ds, "--lags", "0"]),
        "--lags",
    );
    fails_with(
        &run(&["compare", "--model", ms, "--data", ds, "--lags", "500"]),
        "residual lags need at least",
    );
    let other = common::cli::write("other.csv", "a,u\n1,2\n3,4\n");
    fails_with(
        &run(&["compare", "--model", ms, "--data", other.to_str().unwrap()]),
        "'y'",
    );
    fails_with(
        &run(&["compare", "--model", ms, "--data", ds, "--out", ds]),
        "would destroy",
    );
}
