//! `mmnarx fit --schedule …`, `simulate`/`predict` of multiple models, and every bad input the
//! issue lists: one clear stderr line, non-zero exit, no panic.

mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use common::cli::{fails_with, fails_with_all, json_ok, run, tmp};

/// The three-mode record of tests/multi_model.rs as CSV, written once for all the tests of this
/// binary (they run in parallel: rewriting it under a reading test would truncate its input).
fn data() -> PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(write_data).clone()
}

fn write_data() -> PathBuf {
    let p = tmp("three.csv");
    let mut text = String::from("u,y\n");
    let mut y = 0.0;
    let mut state = 7u64;
    let mut u_prev = 0.0;
    for k in 0..2000 {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
        if k > 0 {
            let [a, b, c] = match u {
                u if u < -0.4 => [0.5, 1.0, 0.2],
                u if u < 0.4 => [0.8, -0.5, 0.0],
                _ => [0.3, 2.0, -1.0],
            };
            y = a * y + b * u_prev + c;
        }
        text.push_str(&format!("{u},{y}\n"));
        u_prev = u;
    }
    std::fs::write(&p, text).unwrap();
    p
}

/// The paper's least-squares fit of a two-lag model with an intercept (a later `--output-error`
/// overrides `--least-squares`).
fn base<'a>(data: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "fit",
        "--data",
        data,
        "--y",
        "y",
        "--u",
        "u",
        "--n",
        "1",
        "--p",
        "0",
        "--smax",
        "1",
        "--intercept",
        "--least-squares",
        "--out",
        out,
    ]
}

#[test]
fn fit_simulate_predict_multiple() {
    let d = data();
    let m = tmp("m.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    let mut args = base(d, m);
    args.extend([
        "--schedule",
        "u",
        "--zones=-0.4,0.4",
        "--buffer",
        "0.1",
        "--local",
        "hard",
        "--cv",
        "2",
        "--json",
    ]);
    let v = json_ok(&run(&args));
    assert_eq!(v["modes"].as_array().unwrap().len(), 3);
    assert_eq!(v["zones"][0][1], 0.4);
    // held-out free-run errors of the same setting: the mixing across the buffers is not exact,
    // but of the size of the tail's mixed J
    let (cv_j, j) = (v["cv_J"].as_f64().unwrap(), v["J"].as_f64().unwrap());
    assert!(cv_j > 0.0 && cv_j < 3.0 * j, "J_cv {cv_j}, J {j}");
    assert_eq!(v["cv_samples"], 1000);
    let sim = tmp("sim.csv");
    for cmd in ["simulate", "predict"] {
        let out = run(&[
            cmd,
            "--model",
            m,
            "--data",
            d,
            "--out",
            sim.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(&sim).unwrap();
        assert!(csv.starts_with("y,y_sim,w_1,w_2,w_3\n"), "{}", &csv[..40]);
        assert_eq!(csv.lines().count(), 2001);
    }
    // auto zones and hierarchical switching with adaptation run too
    let mut args = base(d, m);
    args.extend(["--schedule", "u", "--zones", "auto:3"]);
    assert!(run(&args).status.success());
    let out = run(&[
        "simulate",
        "--model",
        m,
        "--data",
        d,
        "--switching",
        "hierarchical",
        "--adapt",
        "10,5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `--zones split:3` finds the record's two switches (u = ±0.4) among the 5 %-quantiles of u
/// (0.1 apart on this uniform input) and reports them.
#[test]
fn split_zones_find_the_switches() {
    let d = data();
    let m = tmp("ms.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    let mut args = base(d, m);
    args.extend([
        "--schedule",
        "u",
        "--zones",
        "split:3",
        "--buffer",
        "0.02",
        "--local",
        "hard",
        "--json",
    ]);
    let v = json_ok(&run(&args));
    let z: Vec<f64> = v["zones"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|z| z.as_f64().unwrap())
        .collect();
    assert_eq!(z.len(), 2);
    assert!(
        (z[0] + 0.4).abs() < 0.1 && (z[1] - 0.4).abs() < 0.1,
        "{z:?}"
    );
    assert_eq!(v["modes"].as_array().unwrap().len(), 3);
}

#[test]
fn greedy_per_mode_search_with_a_schedule() {
    let d = data();
    let m = tmp("mg.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    let mut args = base(d, m);
    // d_f = u, u²: one term per mode, fitted on the mode's own rows
    args.extend([
        "--smax",
        "2",
        "--search",
        "greedy",
        "--max-terms",
        "1",
        "--schedule",
        "u",
        "--zones=-0.4,0.4",
        "--buffer",
        "0.1",
        "--local",
        "hard",
        "--json",
    ]);
    let v = json_ok(&run(&args));
    assert_eq!(v["search"], "greedy");
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 3);
    for mode in modes {
        // the records' local models are exactly y(k-1), u(k-1) and an intercept
        assert_eq!(mode["l"], 1, "{mode}");
        assert_eq!(
            mode["terms"],
            serde_json::json!(["y(k-1)", "u(k-1)", "1"]),
            "{mode}"
        );
        assert!(mode["J"].as_f64().unwrap() < 1e-9, "{mode}");
    }
    // the greedy settings still need --search greedy
    let mut args = base(d, m);
    args.extend(["--max-terms", "1", "--schedule", "u", "--zones=-0.4,0.4"]);
    fails_with(&run(&args), "--search greedy");
}

#[test]
fn bad_multiple_inputs_are_one_line_errors() {
    let d = data();
    let m = tmp("bad.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    let cases: [(&[&str], &str); 17] = [
        (&["--schedule", "u", "--zones", "0.4,-0.4"], "must increase"),
        (&["--schedule", "u", "--zones", "0.4,0.4"], "given twice"),
        (
            &["--schedule", "u", "--zones=-0.4,0.4", "--buffer", "0.9"],
            "narrowest zone",
        ),
        (&["--schedule", "nope", "--zones", "0"], "nope"),
        (
            &["--schedule", "u", "--zones=-0.4,0.999", "--local", "hard"],
            "mode 3 (u ≥ 0.999) has 0.0 effective",
        ),
        (&["--schedule", "u", "--zones", "auto:x"], "auto:K"),
        (
            &["--schedule", "u", "--zones", "auto:100000"],
            "auto:100000 on 'u': only",
        ),
        (&["--cv", "3"], "--cv needs --schedule"),
        (&["--local", "hard"], "--local need --schedule"),
        (
            &[
                "--schedule",
                "u",
                "--zones",
                "0",
                "--output-error",
                "--local",
                "hard",
            ],
            "add --least-squares or --output-error-from modes",
        ),
        (&["--shrink", "0.1"], "not --least-squares"),
        (&["--output-error", "--shrink", "0.1"], "need --schedule"),
        (
            &[
                "--schedule",
                "u",
                "--zones",
                "0",
                "--output-error",
                "--shrink=-1",
            ],
            "shrinkage",
        ),
        (
            &["--schedule", "u", "--zones=-0.4,0.4", "--cv", "0"],
            "at least one fold",
        ),
        (&["--schedule", "u", "--zones", "split:x"], "split:K takes"),
        (&["--schedule", "u", "--zones", "split:1"], "at least 2"),
        (
            &["--schedule", "u", "--zones", "split:30"],
            "at most 20 modes",
        ),
    ];
    for (extra, needle) in cases {
        let mut args = base(d, m);
        args.extend(extra);
        fails_with(&run(&args), needle);
    }
    // a good model, then bad simulate settings and a corrupted file
    let mut args = base(d, m);
    args.extend(["--schedule", "u", "--zones=-0.4,0.4"]);
    assert!(run(&args).status.success());
    fails_with(
        &run(&["simulate", "--model", m, "--data", d, "--adapt", "1,5000"]),
        "window",
    );
    fails_with(
        &run(&["simulate", "--model", m, "--data", d, "--adapt", "1"]),
        "ALPHA,M",
    );
    let text = std::fs::read_to_string(m).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut v2 = v.clone();
    v2["model"]["modes"].as_array_mut().unwrap().pop();
    let bad = tmp("bad2.json");
    std::fs::write(&bad, v2.to_string()).unwrap();
    fails_with(
        &run(&["simulate", "--model", bad.to_str().unwrap(), "--data", d]),
        "2 local models for a partition of 3 modes",
    );
}

#[test]
fn output_error_fits_single_and_multiple_models() {
    let d = data();
    let single = tmp("oe-single.json");
    let multi = tmp("oe-multi.json");
    let (d, s_path, m_path) = (
        d.to_str().unwrap(),
        single.to_str().unwrap(),
        multi.to_str().unwrap(),
    );
    let mut args = base(d, s_path);
    args.extend(["--output-error", "--cv", "3", "--json"]);
    let one = json_ok(&run(&args));
    assert_eq!(one["output_error"], serde_json::json!({}));
    assert_eq!(one["modes"].as_array().unwrap().len(), 1);
    assert!(one["cv_J"].as_f64().unwrap().is_finite(), "{one}");
    // without a schedule the file holds a plain single model
    let text = std::fs::read_to_string(&single).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(v["model"]["modes"].is_null(), "{text}");
    let sim = run(&["simulate", "--model", s_path, "--data", d, "--json"]);
    assert!(json_ok(&sim)["rmse"].as_f64().unwrap().is_finite());
    // three free modes (μ = 0) fit the three-mode record better than one global model
    let mut scheduled = base(d, m_path);
    scheduled.extend([
        "--schedule",
        "u",
        "--zones=-0.4,0.4",
        "--buffer",
        "0.05",
        "--json",
    ]);
    let with = |extra: &[&'static str]| {
        let mut a = scheduled.clone();
        a.extend(extra);
        json_ok(&run(&a))
    };
    let three = with(&["--output-error", "--shrink", "0"]);
    assert_eq!(three["modes"].as_array().unwrap().len(), 3);
    assert_eq!(three["output_error"]["from"], "global");
    assert_eq!(three["output_error"]["shrink"], 0.0);
    // each mode's effective rows: the three zones' shares of the fitting rows, not all of them
    let samples: Vec<f64> = three["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["samples"].as_f64().unwrap())
        .collect();
    let total: f64 = samples.iter().sum();
    assert!(samples.iter().all(|s| *s < 0.6 * total), "{samples:?}");
    let (j1, j3) = (one["J"].as_f64().unwrap(), three["J"].as_f64().unwrap());
    assert!(j3 < 0.5 * j1, "{j3} vs {j1}");
    // from the modes' own least squares: better on validation than least squares alone
    let polished = with(&["--output-error", "--output-error-from", "modes"]);
    assert_eq!(polished["output_error"]["from"], "modes");
    let ls = with(&[]);
    assert!(polished["J"].as_f64().unwrap() < ls["J"].as_f64().unwrap());
}

/// A fold count too large to size (2 × folds overflows) is refused at once: the size check of
/// blocked cross-validation used to wrap around and start 2^63 folds.
#[test]
fn a_huge_cv_fold_count_is_refused_not_a_hang() {
    use common::cli::run_limited;
    let d = data();
    let m = tmp("huge-cv.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    for (extra, needle) in [
        (
            &["--output-error", "--cv", "9223372036854775808"][..],
            "blocked cross-validation needs at least 2 folds",
        ),
        (
            &[
                "--schedule",
                "u",
                "--zones=-0.4,0.4",
                "--cv",
                "18446744073709551615",
            ][..],
            "needs at least 18446744073709551615",
        ),
    ] {
        let mut args = base(d, m);
        args.extend(extra);
        let out = run_limited("-v unlimited", &args, std::process::Stdio::null(), 30);
        fails_with(&out, needle);
    }
}

/// Two stable second-order modes switched by the sign of u: `y(k) = ±1.8 y(k−1) − 0.9 y(k−2) +
/// u(k−1)`, u held for 50 samples per sign (the training record); alternating every sample (the
/// validation record), the mixed model's free run grows by the spectral radius 4.87 of the
/// product of the two companion matrices every two steps, past the largest `f64`.
fn write_switching() -> (PathBuf, PathBuf) {
    let mut state = 11u64;
    let mut uniform = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut train = String::from("u,y\n");
    let (mut y1, mut y2, mut u_prev) = (0.0, 0.0, 0.0);
    for k in 0..2000 {
        let sign = if (k / 50) % 2 == 0 { -1.0 } else { 1.0 };
        let u = sign * (0.2 + 0.8 * uniform());
        let a1 = if u < 0.0 { 1.8 } else { -1.8 };
        let y = a1 * y1 - 0.9 * y2 + u_prev + 0.01 * (uniform() - 0.5);
        (y2, y1, u_prev) = (y1, y, u);
        train.push_str(&format!("{u},{y}\n"));
    }
    let mut alternating = String::from("u,y\n");
    for k in 0..1200 {
        alternating.push_str(if k % 2 == 0 { "-0.6,0\n" } else { "0.6,0\n" });
    }
    let (t, v) = (tmp("switching.csv"), tmp("alternating.csv"));
    std::fs::write(&t, train).unwrap();
    std::fs::write(&v, alternating).unwrap();
    (t, v)
}

#[test]
fn a_fit_whose_validation_free_run_diverges_is_an_error_and_writes_no_model() {
    let (train, val) = write_switching();
    let out = tmp("diverging.json");
    let (t, v, o) = (
        train.to_str().unwrap(),
        val.to_str().unwrap(),
        out.to_str().unwrap(),
    );
    let fit = [
        "fit",
        "--data",
        t,
        "--validation",
        v,
        "--y",
        "y",
        "--u",
        "u",
        "--n",
        "2",
        "--p",
        "0",
        "--smax",
        "1",
        "--no-order-rule",
        "--no-intercept",
        "--least-squares",
        "--schedule",
        "u",
        "--zones",
        "0",
        "--buffer",
        "0.1",
        "--out",
        o,
    ];
    fails_with_all(&run(&fit), &["diverges on the validation rows", "J = inf"]);
    assert!(!out.exists(), "a model file was written");
}

#[test]
fn a_model_file_with_a_non_finite_index_names_it() {
    let d = data();
    let m = tmp("finite.json");
    let (d, m) = (d.to_str().unwrap(), m.to_str().unwrap());
    let mut args = base(d, m);
    args.extend(["--schedule", "u", "--zones=-0.4,0.4"]);
    assert!(run(&args).status.success());
    let text = std::fs::read_to_string(m).unwrap();
    for (index, value) in [("J", "NaN"), ("e_m", "inf")] {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["model"]["modes"][1]["indices"][index] = value.into();
        let bad = tmp(&format!("non-finite-{index}.json"));
        std::fs::write(&bad, v.to_string()).unwrap();
        fails_with(
            &run(&["simulate", "--model", bad.to_str().unwrap(), "--data", d]),
            &format!("{index} is not finite ({value})"),
        );
    }
}
