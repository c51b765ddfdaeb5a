//! `mmnarx fit`, `simulate` and `predict` end to end, and every bad input the issue lists: a
//! clear one-line error, a non-zero exit, never a panic, never a partial model file.

mod common;

use std::path::{Path, PathBuf};

use common::cli::{fails_with, fit, json_ok, run, tmp, write};

const TANKS: &str = "tests/data/cascaded_tanks/train.csv";
const TANKS_TEST: &str = "tests/data/cascaded_tanks/test.csv";

fn synthetic_csv(name: &str) -> PathBuf {
    let mut text = String::from("u,y\n");
    let mut y = 0.0;
    for k in 0..300 {
        let u = ((k * 7919 % 17) as f64 - 8.0) / 8.0;
        text.push_str(&format!("{u},{y}\n"));
        y = 0.7 * y + 0.5 * u;
    }
    write(name, &text)
}

/// A model fitted on [`synthetic_csv`]: (data, model).
fn fitted(stem: &str) -> (PathBuf, PathBuf) {
    let data = synthetic_csv(&format!("{stem}.csv"));
    let model = tmp(&format!("{stem}.json"));
    assert!(fit(&data, &model, &[]).status.success());
    (data, model)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The arguments of `mmnarx simulate --model MODEL --data DATA --out OUT`.
fn simulate_out<'a>(model: &'a Path, data: &'a Path, out: &'a Path) -> [&'a str; 7] {
    [
        "simulate",
        "--model",
        s(model),
        "--data",
        s(data),
        "--out",
        s(out),
    ]
}

/// `mmnarx simulate --model MODEL --data <Tanks test> --skip 50 EXTRA…`.
fn simulate_tanks(model: &Path, extra: &[&str]) -> std::process::Output {
    let base = [
        "simulate",
        "--model",
        s(model),
        "--data",
        TANKS_TEST,
        "--skip",
        "50",
    ];
    run(&[&base[..], extra].concat())
}

#[test]
fn fit_then_simulate_and_predict_json() {
    let model = tmp("tanks.json");
    let v = json_ok(&fit(Path::new(TANKS), &model, &["--intercept", "--json"]));
    for key in [
        "n",
        "p",
        "nk",
        "l",
        "terms",
        "kappa",
        "J",
        "e_m",
        "eta",
        "candidates",
        "seconds",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let sim_csv = tmp("sim.csv");
    let v = json_ok(&simulate_tanks(&model, &["--out", s(&sim_csv), "--json"]));
    assert_eq!(v["samples"], 1024 - 50);
    assert!(v["rmse"].as_f64().unwrap() > 0.0);
    let text = std::fs::read_to_string(&sim_csv).unwrap();
    assert_eq!(text.lines().next(), Some("y,y_sim"));
    assert_eq!(text.lines().count(), 1 + 1024);
    let p = json_ok(&run(&[
        "predict",
        "--model",
        s(&model),
        "--data",
        TANKS_TEST,
        "--json",
    ]));
    // one-step prediction is far better than free-run on this benchmark
    assert!(p["rmse"].as_f64().unwrap() < 0.5 * v["rmse"].as_f64().unwrap());
    // the human summary prints the leaderboard
    let out = fit(Path::new(TANKS), &model, &[]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("top candidates") && text.contains("y(k-1)"),
        "{text}"
    );
}

#[test]
fn model_file_round_trips_bit_exactly() {
    let (_, model) = fitted("rt");
    let body = mmnarx::model_file::load(&model).unwrap();
    let again = tmp("rt2.json");
    mmnarx::model_file::save(&again, &body).unwrap();
    assert_eq!(mmnarx::model_file::load(&again).unwrap(), body);
    assert_eq!(
        std::fs::read_to_string(&model).unwrap(),
        std::fs::read_to_string(&again).unwrap()
    );
}

#[test]
fn missing_column_names_it_and_lists_those_present() {
    let out = run(&[
        "fit",
        "--data",
        TANKS,
        "--y",
        "level",
        "--u",
        "u",
        "--out",
        "/dev/null",
    ]);
    fails_with(&out, "no column 'level' (columns present: k, u, y)");
}

#[test]
fn bad_cells_name_file_line_and_column() {
    let null = Path::new("/dev/null");
    let cases = [
        (
            "nan.csv",
            "u,y\n1,2\n3,NaN\n",
            "nan.csv:3: column 'y': NaN is not a finite number",
        ),
        (
            "text.csv",
            "u,y\n1,2\nx,3\n",
            "text.csv:3: column 'u': 'x' is not a number",
        ),
        (
            "inf.csv",
            "u,y\n1,2\n1,2\n-inf,3\n",
            "inf.csv:4: column 'u'",
        ),
        (
            "ragged.csv",
            "u,y\n1,2\n1\n",
            "ragged.csv:3: 1 fields, but the header has 2",
        ),
        ("empty.csv", "", "empty"),
    ];
    for (name, text, message) in cases {
        fails_with(&fit(&write(name, text), null, &[]), message);
    }
}

#[test]
fn too_few_samples_and_collinear_and_unstable() {
    let null = Path::new("/dev/null");
    fails_with(
        &fit(&write("tiny.csv", "u,y\n1,2\n2,3\n3,1\n"), null, &[]),
        "too few samples",
    );
    // u(k) = 2 y(k): y(k−1) and u(k−1) are collinear in every candidate (a constant control is
    // refused before, by name: a_constant_control_or_output_is_refused_by_name)
    let mut text = String::from("u,y\n");
    for k in 0..100 {
        let y = (k as f64 * 0.37).sin();
        text.push_str(&format!("{},{y}\n", 2.0 * y));
    }
    let collinear = write("collinear.csv", &text);
    fails_with(
        &fit(&collinear, null, &["--n", "1", "--p", "0"]),
        "collinear regressors",
    );
    let mut text = String::from("u,y\n");
    let mut y = 0.1;
    for k in 0..200 {
        let u = ((k * 31 % 7) as f64) - 3.0;
        text.push_str(&format!("{u},{y}\n"));
        y = 1.1 * y + u;
    }
    let unstable = write("unstable.csv", &text);
    fails_with(&fit(&unstable, null, &["--n", "1", "--p", "0"]), "unstable");
}

#[test]
fn bad_settings_are_one_line_errors() {
    let data = synthetic_csv("settings.csv");
    let null = Path::new("/dev/null");
    let cases: [(&[&str], &str); 8] = [
        (&["--inputs", ","], "empty column name"),
        (&["--inputs", "x,,x"], "empty column name"),
        (&["--n", "0..2"], "n must be at least 1"),
        (&["--p", "3..1"], "MIN is above MAX"),
        (&["--error", "sideways"], "sideways"),
        (&["--kappa", "1,2"], "--kappa"),
        (&["--kappa", "0,0,0"], "not all zero"),
        (&["--validation-fraction", "1.5"], "fraction"),
    ];
    for (extra, message) in cases {
        fails_with(&fit(&data, null, extra), message);
    }
    fails_with(&run(&["fit", "--data", s(&data), "--y", "y"]), "--u");
}

#[test]
fn absurd_orders_and_degrees_are_refused_at_once() {
    // each of these used to overflow the stack, panic or run for hours
    let data = synthetic_csv("absurd.csv");
    let null = Path::new("/dev/null");
    let cases: [(&[&str], &str); 5] = [
        (
            &["--inputs", "y", "--smax", "1000000"],
            "more than 1000 terms",
        ),
        (&["--p", "0..100000"], "100004 regressors"),
        (
            &["--n", "1..18446744073709551615"],
            "lags beyond the largest",
        ),
        (
            &[
                "--nk",
                "0..333",
                "--p",
                "0..333",
                "--n",
                "1..333",
                "--no-order-rule",
            ],
            "candidate structures",
        ),
        (&["--inputs", "u@18446744073709551615"], "NAME@D"),
    ];
    for (extra, message) in cases {
        fails_with(&fit(&data, null, extra), message);
    }
    // with the control alone d_f is u whatever s_max is
    json_ok(&fit(
        &data,
        &tmp("absurd.json"),
        &["--smax", "1000000", "--json"],
    ));
}

#[test]
fn an_unreadable_file_names_the_system_error_once() {
    let out = fit(Path::new("/nonexistent/log.csv"), &tmp("unread.json"), &[]);
    fails_with(&out, "/nonexistent/log.csv: cannot read: No such file");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    let (data, model) = fitted("unwritable");
    let out = run(&[
        "simulate",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--out",
        "/nonexistent/sim.csv",
    ]);
    fails_with(&out, "/nonexistent/sim.csv: cannot write");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

#[test]
fn an_output_naming_an_input_is_refused_and_the_input_kept() {
    let (data, model) = fitted("clobber");
    let text = std::fs::read_to_string(&data).unwrap();
    fails_with(&fit(&data, &data, &[]), "is the --data file");
    let other = synthetic_csv("clobber-val.csv");
    fails_with(
        &fit(&data, &other, &["--validation", s(&other)]),
        "is the --validation file",
    );
    for command in ["simulate", "predict"] {
        let base = [command, "--model", s(&model), "--data", s(&data), "--out"];
        fails_with(
            &run(&[&base[..], &[s(&data)]].concat()),
            "is the --data file",
        );
        fails_with(
            &run(&[&base[..], &[s(&model)]].concat()),
            "is the --model file",
        );
    }
    assert_eq!(std::fs::read_to_string(&data).unwrap(), text);
    assert!(mmnarx::model_file::load(&model).is_ok());
}

#[test]
fn a_model_written_to_a_device_or_through_a_link_leaves_it_in_place() {
    // `--out /dev/null` as root: a rename would put a regular file there. A pipe stands in for
    // the device here, so that a regression cannot break the machine's /dev/null.
    let data = synthetic_csv("device.csv");
    let fifo = tmp("model.fifo");
    std::fs::remove_file(&fifo).ok();
    let c_path = std::ffi::CString::new(s(&fifo)).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    json_ok(&fit(&data, &fifo, &["--json"]));
    // (checked before the join: a reader left waiting on a replaced pipe never returns)
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(mmnarx::model_file::parse(&reader.join().unwrap()).is_ok());
    let target = tmp("linked-target.json");
    let link = tmp("link.json");
    std::fs::write(&target, "").unwrap();
    std::fs::remove_file(&link).ok();
    std::os::unix::fs::symlink(&target, &link).unwrap();
    json_ok(&fit(&data, &link, &["--json"]));
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(mmnarx::model_file::load(&target).is_ok());
}

#[test]
fn no_partial_model_file_on_error() {
    let out_path = tmp("never.json");
    let out = fit(&write("tiny2.csv", "u,y\n1,2\n2,3\n"), &out_path, &[]);
    assert!(!out.status.success());
    assert!(!out_path.exists());
}

#[test]
fn missing_corrupt_and_future_model_files() {
    let (data, model) = fitted("good");
    let d = s(&data);
    let simulate = |m: &Path| run(&["simulate", "--model", s(m), "--data", d]);
    fails_with(
        &simulate(Path::new("/nonexistent/model.json")),
        "cannot read",
    );
    let corrupt = write(
        "corrupt.json",
        "{\"format\": \"mmnarx-model\", \"version\": 1, ",
    );
    fails_with(&simulate(&corrupt), "not a valid mmnarx model file");
    // a valid model with a newer version and one with a tampered θ length
    let text = std::fs::read_to_string(&model).unwrap();
    let future = write(
        "future.json",
        &text.replace("\"version\": 1", "\"version\": 99"),
    );
    fails_with(&simulate(&future), "format version 99");
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["theta"].as_array_mut().unwrap().pop();
    fails_with(
        &simulate(&write("tampered.json", &v.to_string())),
        "parameters for",
    );
    // forged lags: refused before the regressors of such a structure are built
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["structure"]["n"] = 1_000_000_000_000_000_000u64.into();
    fails_with(
        &simulate(&write("far.json", &v.to_string())),
        "lags beyond the largest",
    );
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["structure"]["p"] = 100_000.into();
    fails_with(
        &simulate(&write("long.json", &v.to_string())),
        "parameters for",
    );
    // a training range turned inside out
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["ranges"][1]["min"] = 1e9.into();
    fails_with(
        &simulate(&write("inside_out.json", &v.to_string())),
        "training range of 'u'",
    );
    // data that lacks a column the model needs
    let other = write("other.csv", "v,y\n1,2\n2,3\n");
    fails_with(
        &run(&["simulate", "--model", s(&model), "--data", s(&other)]),
        "no column 'u'",
    );
}

/// Mixing options on a single model would silently do nothing: refused.
#[test]
fn multiple_model_options_on_a_single_model_are_refused() {
    let (data, model) = fitted("single_opts");
    for (extra, needle) in [
        (
            &["--adapt", "10,5"][..],
            "--adapt applies to a multiple model",
        ),
        (
            &["--switching", "hierarchical"][..],
            "--switching applies to a multiple model",
        ),
    ] {
        for command in ["simulate", "predict"] {
            let base = [command, "--model", s(&model), "--data", s(&data)];
            fails_with(&run(&[&base[..], extra].concat()), needle);
        }
    }
}

#[test]
fn simulate_warns_when_data_leaves_the_training_range() {
    let (_, model) = fitted("range");
    let wide = write("wide.csv", "u,y\n5,0\n5,2\n5,4\n5,5\n");
    let out = run(&["simulate", "--model", s(&model), "--data", s(&wide)]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("extrapolates"));
}

#[test]
fn a_diverging_simulation_is_an_error_not_a_null() {
    // a quartic output polynomial fitted on the training levels blows up on the test record,
    // whose level goes below the training range
    let model = tmp("quartic.json");
    let extra = [
        "--intercept",
        "--inputs",
        "y",
        "--smax",
        "4",
        "--n",
        "1..4",
        "--p",
        "0..4",
    ];
    assert!(fit(Path::new(TANKS), &model, &extra).status.success());
    let out = simulate_tanks(&model, &["--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("diverged") && err.contains("line 768"),
        "{err}"
    );
}

#[test]
fn fit_with_greedy_search_json_and_human() {
    let out = tmp("greedy.json");
    let out = out.to_str().unwrap();
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "fit",
            "--data",
            "tests/data/cascaded_tanks/train.csv",
            "--y",
            "y",
            "--u",
            "u",
            "--inputs",
            "y",
            "--smax",
            "3",
            "--intercept",
            "--least-squares",
            "--kappa",
            "1,1,0",
            "--n",
            "1..2",
            "--p",
            "0..2",
            "--search",
            "greedy",
            "--out",
            out,
        ];
        a.extend_from_slice(extra);
        a
    };
    let v = json_ok(&run(&args(&["--json"])));
    assert_eq!(v["search"], "greedy");
    // one row per (nk, p, n) with p ≥ n − 1: (1,0), (1,1), (1,2), (2,1), (2,2)
    assert_eq!(v["candidates"], 5);
    // the saved model simulates like any other
    let sim = run(&[
        "simulate",
        "--model",
        out,
        "--data",
        "tests/data/cascaded_tanks/test.csv",
        "--json",
    ]);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let human = run(&args(&[]));
    let text = String::from_utf8_lossy(&human.stdout);
    assert!(human.status.success());
    assert!(
        text.contains("greedy selections") && text.contains("[u(k-1)"),
        "{text}"
    );
    let bad = run(&[
        "fit",
        "--data",
        "x.csv",
        "--y",
        "y",
        "--u",
        "u",
        "--max-terms",
        "2",
        "--out",
        out,
    ]);
    assert!(!bad.status.success());
}

#[test]
fn delayed_input_copies_give_cross_lag_products() {
    // y(k) = 0.5 y(k-1) + u(k-1) + 0.4 u(k-1)·u(k-2): needs the product across lags
    let mut text = String::from("u,y\n");
    let (mut y, mut u1, mut u2) = (0.0, 0.0, 0.0);
    for k in 0..600 {
        let u = ((k * 7919 % 23) as f64 - 11.0) / 11.0;
        text.push_str(&format!("{u},{y}\n"));
        y = 0.5 * y + u + 0.4 * u * u1;
        (u2, u1) = (u1, u);
    }
    let _ = u2;
    let data = write("crosslag.csv", &text);
    let model = tmp("crosslag.json");
    let v = json_ok(&fit(
        &data,
        &model,
        &["--inputs", "u@1", "--n", "1", "--p", "0", "--json"],
    ));
    let terms: Vec<&str> = v["terms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    assert!(terms.contains(&"u(k-1)*u@1(k-1)"), "{terms:?}");
    assert!(v["J"].as_f64().unwrap() < 1e-9, "{v}");
    // simulate derives the delayed copy from the plain column too
    let out = json_ok(&run(&[
        "simulate",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--json",
    ]));
    assert!(out["rmse"].as_f64().unwrap() < 1e-9);
    // a delayed copy of the output is refused
    fails_with(
        &fit(&data, &model, &["--inputs", "y@1"]),
        "delayed copy of the measured output",
    );
    fails_with(&fit(&data, &model, &["--inputs", "u@0"]), "NAME@D");
    // and a model for control cannot read the control's copy
    fails_with(
        &fit(&data, &model, &["--inputs", "u@1", "--invertible"]),
        "'u@1' is a delayed copy of the control",
    );
    // nor have direct feed-through
    fails_with(
        &fit(&data, &model, &["--invertible", "--nk", "0..2"]),
        "needs an input delay",
    );
}

#[test]
fn a_later_option_overrides_an_earlier_one() {
    // settings grids append options to a base range: the last --n wins
    let data = synthetic_csv("override.csv");
    let model = tmp("override.json");
    let v = json_ok(&fit(
        &data,
        &model,
        &["--n", "1..3", "--n", "1", "--p", "0", "--json"],
    ));
    assert_eq!(v["n"], 1);
    assert_eq!(v["candidates"], 1, "{v}");
}

/// A closed stdout (`mmnarx … | true`) drops the summary, never panics: every command still
/// does its work and exits 0 with nothing on stderr.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let data = synthetic_csv("closed-stdout.csv");
    let model = tmp("closed-stdout.json");
    let dir = tmp("closed-stdout-gen");
    let sim = tmp("closed-stdout-sim.csv");
    let plant = format!("{} plant tanks", env!("CARGO_BIN_EXE_mmnarx"));
    let reference = dir.join("reference.csv");
    let fit = [
        "fit",
        "--data",
        s(&data),
        "--y",
        "y",
        "--u",
        "u",
        "--out",
        s(&model),
    ];
    let commands: [Vec<&str>; 6] = [
        fit.to_vec(),
        simulate_out(&model, &data, &sim).to_vec(),
        vec!["generate", "tanks", "--out", s(&dir)],
        vec![
            "control",
            "--controller",
            "pi",
            "--pi",
            "0.1,0.1",
            "--y",
            "level",
            "--plant-cmd",
            &plant,
            "--reference",
            s(&reference),
            "--u-min",
            "0",
            "--u-max",
            "10",
        ],
        [&fit[..], &["--json"]].concat(),
        vec!["--help"],
    ];
    for args in &commands {
        let out = common::cli::run_to_closed_stdout(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success() && err.is_empty(), "{args:?}: {err}");
    }
    assert!(model.exists() && sim.exists() && reference.exists());
}

/// A stderr whose reader is gone (EPIPE on every write): an error still exits 1, not a panic's
/// 101, and a warning is dropped.
#[cfg(unix)]
#[test]
fn a_closed_stderr_is_not_a_panic() {
    let closed = |args: &str| {
        let mut child = std::process::Command::new("sh")
            .arg("-c")
            // the shell's own stderr stays; the command's goes to a pipe closed before it writes
            .arg(format!("exec '{}' {args}", env!("CARGO_BIN_EXE_mmnarx")))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stderr.take());
        child.wait().unwrap().code()
    };
    let missing = tmp("closed-stderr-missing.json");
    assert_eq!(
        closed(&format!("simulate --model '{}' --data x.csv", s(&missing))),
        Some(1)
    );
    // data beyond the training range: simulate warns on stderr and succeeds
    let (data, model) = fitted("closed-stderr");
    let text = std::fs::read_to_string(&data).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let wide: Vec<String> = lines
        .map(|l| {
            l.split(',')
                .map(|v| (v.parse::<f64>().unwrap() * 3.0).to_string())
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    let far = common::cli::write(
        "closed-stderr-far.csv",
        &format!("{header}\n{}\n", wide.join("\n")),
    );
    let warned = run(&["simulate", "--model", s(&model), "--data", s(&far)]);
    assert!(String::from_utf8_lossy(&warned.stderr).contains("extrapolates"));
    assert_eq!(
        closed(&format!(
            "simulate --model '{}' --data '{}'",
            s(&model),
            s(&far)
        )),
        Some(0)
    );
}

/// An output that is a hard link (or a symlink) to an input is the input: refused, the input
/// kept (the paths differ, the file is the same).
#[cfg(unix)]
#[test]
fn an_output_linked_to_an_input_is_refused() {
    let (data, model) = fitted("linked");
    let text = std::fs::read_to_string(&data).unwrap();
    let hard = tmp("linked-hard.csv");
    let soft = tmp("linked-soft.csv");
    let _ = std::fs::remove_file(&hard);
    let _ = std::fs::remove_file(&soft);
    std::fs::hard_link(&data, &hard).unwrap();
    std::os::unix::fs::symlink(&data, &soft).unwrap();
    for out in [&hard, &soft] {
        let args = simulate_out(&model, &data, out);
        fails_with(&run(&args), "is the --data file");
        assert_eq!(std::fs::read_to_string(&data).unwrap(), text);
    }
}

/// Output files are written whole or not at all: killed mid-write (here by the file-size
/// limit, as a full disk would stop it), `simulate --out` and `generate --force` leave the
/// files that were there untouched.
#[cfg(unix)]
#[test]
fn an_output_cut_mid_write_leaves_the_old_file() {
    use common::cli::run_limited;
    use std::process::Stdio;
    let (data, model) = fitted("cut");
    let sim = write("cut-sim.csv", "precious\n");
    let args = simulate_out(&model, &data, &sim);
    let out = run_limited("-f 8", &args, Stdio::null(), 10);
    assert!(!out.status.success());
    assert_eq!(std::fs::read_to_string(&sim).unwrap(), "precious\n");
    let dir = tmp("cut-gen");
    std::fs::create_dir_all(&dir).unwrap();
    let train = dir.join("train.csv");
    std::fs::write(&train, "precious\n").unwrap();
    let args = ["generate", "tanks", "--out", s(&dir), "--force"];
    let out = run_limited("-f 8", &args, Stdio::null(), 10);
    assert!(!out.status.success());
    assert_eq!(std::fs::read_to_string(&train).unwrap(), "precious\n");
}

/// `generate` into a directory that holds its files already refuses, naming them, and writes
/// nothing; `--force` replaces them.
#[test]
fn generate_refuses_to_overwrite_without_force() {
    let dir = tmp("regenerate");
    let args = ["generate", "tanks", "--out", s(&dir)];
    assert!(run(&args).status.success());
    let meta = dir.join("meta.json");
    std::fs::write(&meta, "mine").unwrap();
    fails_with(
        &run(&args),
        "already holds train.csv, test.csv, reference.csv, meta.json: pass --force",
    );
    assert_eq!(std::fs::read_to_string(&meta).unwrap(), "mine");
    assert!(run(&[&args[..], &["--force"]].concat()).status.success());
    assert_ne!(std::fs::read_to_string(&meta).unwrap(), "mine");
}

/// Huge and tiny values in messages print in short `{:e}` form, not as 300 digits.
#[test]
fn huge_numbers_in_messages_are_short() {
    let data = synthetic_csv("huge-numbers.csv");
    let model = tmp("huge-numbers.json");
    let out = fit(
        &data,
        &model,
        &["--schedule", "u", "--zones", "1e300,1e299"],
    );
    fails_with(&out, "Z_2 = 1e299 comes after Z_1 = 1e300");
    let args = [
        "control",
        "--controller",
        "pi",
        "--pi",
        "1,1",
        "--plant-cmd",
        "true",
        "--reference",
        s(&data),
        "--u-min",
        "1e300",
        "--u-max=-1e-300",
    ];
    fails_with(&run(&args), "invalid control bounds [1e300, -1e-300]");
}

/// A value the text prints as `inf` is the string "inf" in the JSON line, not `null`.
#[test]
fn non_finite_numbers_in_json_are_strings() {
    let (_, model) = fitted("json-inf");
    let constant = write(
        "json-inf-constant.csv",
        &format!("u,y\n{}", "0,1\n".repeat(50)),
    );
    let args = ["simulate", "--model", s(&model), "--data", s(&constant)];
    let text = run(&args);
    assert!(String::from_utf8_lossy(&text.stdout).contains("NRMSE = inf"));
    let v = json_ok(&run(&[&args[..], &["--json"]].concat()));
    assert_eq!(v["nrmse"], "inf");
}

/// A plain `fit` has a constant term and refines its parameters on the free-run error (the
/// defaults `fit --auto`'s protocol chooses most often); `--no-intercept --least-squares` is the
/// paper's model and estimate; of two opposite flags the later wins.
#[test]
fn the_defaults_are_an_intercept_and_output_error() {
    let model = |name: &str, extra: &[&str]| {
        let out = tmp(name);
        let mut args = vec![
            "fit", "--data", TANKS, "--y", "y", "--u", "u", "--n", "2", "--p", "1", "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        args.push("--json");
        let v = json_ok(&run(&args));
        (v, std::fs::read(&out).unwrap())
    };
    let (plain, plain_file) = model("defaults-plain.json", &[]);
    assert!(
        plain["output_error_iterations"].as_u64().unwrap() > 0,
        "{plain}"
    );
    let structure = |file: &[u8]| {
        let v: serde_json::Value = serde_json::from_slice(file).unwrap();
        assert_eq!(v["kind"], "single", "{v}");
        v["model"]["structure"]["intercept"].clone()
    };
    assert_eq!(structure(&plain_file), true);
    let (_, explicit) = model("defaults-explicit.json", &["--intercept", "--output-error"]);
    assert_eq!(plain_file, explicit);
    let (paper, paper_file) = model(
        "defaults-paper.json",
        &["--no-intercept", "--least-squares"],
    );
    assert!(paper["output_error_iterations"].is_null(), "{paper}");
    assert_eq!(paper["intercept"], false, "{paper}");
    // the later of two opposite flags wins
    let (_, overridden) = model(
        "defaults-override.json",
        &[
            "--intercept",
            "--output-error",
            "--no-intercept",
            "--least-squares",
        ],
    );
    assert_eq!(paper_file, overridden);
    assert_ne!(plain_file, paper_file);
}

/// A record whose control or output never changes holds nothing to identify: one line naming
/// the column, from fit and from fit --auto alike, and no model file.
#[test]
fn a_constant_control_or_output_is_refused_by_name() {
    let mut control = String::from("u,y\n");
    let mut output = String::from("u,y\n");
    for k in 0..900 {
        control.push_str(&format!("0.5,{}\n", k % 7));
        output.push_str(&format!("{},2\n", k % 5));
    }
    for (name, text, needle) in [
        (
            "const_u.csv",
            control,
            "the control 'u' is 0.5 on every row",
        ),
        ("const_y.csv", output, "the output 'y' is 2 on every row"),
    ] {
        let data = write(name, &text);
        let model = tmp(&format!("{name}.json"));
        fails_with(&fit(&data, &model, &[]), needle);
        fails_with(&fit(&data, &model, &["--auto"]), needle);
        assert!(!model.exists());
    }
}

/// The same file given twice to --data (here through another spelling of its path) is refused:
/// it would fit the same experiment twice.
#[test]
fn the_same_record_twice_is_refused() {
    let data = synthetic_csv("twice.csv");
    let again = data.parent().unwrap().join(".").join("twice.csv");
    let out = run(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--data",
        again.to_str().unwrap(),
        "--y",
        "y",
        "--u",
        "u",
        "--out",
        tmp("twice.json").to_str().unwrap(),
    ]);
    fails_with(&out, "is the same file as --data");
}
