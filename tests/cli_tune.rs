//! `mmnarx tune` and the tuned `mmnarx control`: a newcomer's first closed loop on the built-in
//! engine does not run away, tuning files belong to their model, options the law would ignore
//! are refused.

mod common;

use std::path::{Path, PathBuf};

use common::cli::{fails_with, json_ok, run, tmp};

/// `mmnarx generate engine` once per test binary: (train, test) records and the reference of
/// the served plant's test cycle (r = 1, 3000 samples).
fn engine_data() -> (PathBuf, PathBuf) {
    static DATA: std::sync::Mutex<Option<(PathBuf, PathBuf)>> = std::sync::Mutex::new(None);
    let mut guard = DATA.lock().unwrap();
    if let Some(d) = guard.as_ref() {
        return d.clone();
    }
    let dir = tmp("engine");
    json_ok(&run(&[
        "generate",
        "engine",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]));
    let reference = tmp("reference.csv");
    let mut text = String::from("r\n");
    text.push_str(&"1\n".repeat(3000));
    std::fs::write(&reference, text).unwrap();
    let d = (dir.join("train.csv"), reference);
    *guard = Some(d.clone());
    d
}

/// The plain recipe: three torque modes, every delay from 1 to 10, invertible, with the
/// paper's least-squares fit it was written for.
fn fit_plain(out: &str) -> PathBuf {
    let (train, _) = engine_data();
    let m = tmp(out);
    json_ok(&run(&[
        "fit",
        "--data",
        train.to_str().unwrap(),
        "--y",
        "lambda",
        "--u",
        "u",
        "--inputs",
        "throttle,speed,map",
        "--n",
        "1..3",
        "--p",
        "0..4",
        "--nk",
        "1..10",
        "--smax",
        "2",
        "--schedule",
        "torque",
        "--zones",
        "35,80",
        "--buffer",
        "8",
        "--joint-nk",
        "--invertible",
        "--no-intercept",
        "--least-squares",
        "--out",
        m.to_str().unwrap(),
        "--json",
    ]));
    m
}

/// `tune` of `model` on the first 3 000 rows of the engine record, in runs of 1 000 samples,
/// writing `out`, with `extra` options; its JSON line.
fn tune_short(model: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let (train, reference) = engine_data();
    let text = std::fs::read_to_string(&train).unwrap();
    let head: Vec<&str> = text.lines().take(3001).collect();
    let record = common::cli::write("short-record.csv", &(head.join("\n") + "\n"));
    let mut args = vec![
        "tune",
        "--model",
        model.to_str().unwrap(),
        "--data",
        record.to_str().unwrap(),
        "--reference",
        reference.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--run-length",
        "1000",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    json_ok(&run(&args))
}

fn control(model: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["--json"];
    args.extend_from_slice(extra);
    control_text(model, &args)
}

/// `mmnarx control` of `model` against the served engine, with `extra` options only.
fn control_text(model: &str, extra: &[&str]) -> std::process::Output {
    let (_, reference) = engine_data();
    let plant = format!("{} plant engine --seed 7", env!("CARGO_BIN_EXE_mmnarx"));
    let mut args = vec![
        "control",
        "--model",
        model,
        "--plant-cmd",
        plant.as_str(),
        "--reference",
        reference.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn the_default_loop_on_a_plain_fit_does_not_run_away() {
    let m = fit_plain("plain.json");
    let v = json_ok(&control(m.to_str().unwrap(), &[]));
    // a runaway pins lambda at the lean limit: J above 1, e_m about 4
    let (j, e_m) = (v["J"].as_f64().unwrap(), v["e_max"].as_f64().unwrap());
    assert!(j < 0.05 && e_m < 0.6, "J {j}, e_m {e_m}");
    // without --json the summary says that it tuned itself
    let out = control_text(m.to_str().unwrap(), &[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("tuned itself on the model file"), "{text}");
}

#[test]
fn tune_writes_a_file_that_control_uses_and_that_binds_to_its_model() {
    let (train, reference) = engine_data();
    let m = fit_plain("tuned.json");
    let t = tmp("tuning.json");
    let v = json_ok(&run(&[
        "tune",
        "--model",
        m.to_str().unwrap(),
        "--data",
        train.to_str().unwrap(),
        "--reference",
        reference.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--run-length",
        "1500",
        "--runs",
        "2",
        "--out",
        t.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["tuning"]["source"], "record");
    let pole = v["tuning"]["mixing"]["pole"].as_f64().unwrap();
    assert!((0.0..1.0).contains(&pole), "{pole}");
    // the PI's steady gain is the engine's sign: more fuel, lower lambda
    assert!(v["tuning"]["pi"]["gain"].as_f64().unwrap() < 0.0);
    let tuning = t.to_str().unwrap();
    for law in [
        vec!["--tuning", tuning],
        vec!["--tuning", tuning, "--switching", "hierarchical"],
        vec!["--tuning", tuning, "--controller", "pi"],
    ] {
        let v = json_ok(&control(m.to_str().unwrap(), &law));
        let (j, e_m) = (v["J"].as_f64().unwrap(), v["e_max"].as_f64().unwrap());
        assert!(j < 0.06 && e_m < 0.8, "{law:?}: J {j}, e_m {e_m}");
    }
    // the same file with other bounds
    let out = control(m.to_str().unwrap(), &["--tuning", tuning, "--u-max", "19"]);
    fails_with(&out, "bounds");
}

#[test]
fn a_tuning_file_of_another_model_is_refused_before_the_plant_starts() {
    let (train, reference) = engine_data();
    let m = fit_plain("mine.json");
    let single = tmp("single.json");
    json_ok(&run(&[
        "fit",
        "--data",
        train.to_str().unwrap(),
        "--y",
        "lambda",
        "--u",
        "u",
        "--inputs",
        "map,speed",
        "--nk",
        "3",
        "--out",
        single.to_str().unwrap(),
        "--json",
    ]));
    let t = tmp("mine-tuning.json");
    json_ok(&run(&[
        "tune",
        "--model",
        m.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--out",
        t.to_str().unwrap(),
        "--json",
    ]));
    let out = run(&[
        "control",
        "--model",
        single.to_str().unwrap(),
        "--tuning",
        t.to_str().unwrap(),
        "--plant-cmd",
        "echo never started; exit 3",
        "--reference",
        reference.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
    ]);
    fails_with(&out, "another model");
    let corrupt = common::cli::write("corrupt-tuning.json", "{\"format\": 3");
    let out = control(
        single.to_str().unwrap(),
        &["--tuning", corrupt.to_str().unwrap()],
    );
    fails_with(&out, "not a tuning file");
}

#[test]
fn options_the_law_would_ignore_are_refused() {
    let m = fit_plain("opts.json");
    let m = m.to_str().unwrap();
    fails_with(&control(m, &["--pi", "1,0.1"]), "--pi");
    fails_with(&control(m, &["--pid", "-1,0,0,0,0"]), "≥ 0");
    fails_with(
        &control(m, &["--controller", "pi", "--poles", "0.9"]),
        "--poles",
    );
    fails_with(
        &control(m, &["--controller", "pi", "--adapt", "20,5"]),
        "--adapt",
    );
}

#[test]
fn hostile_settings_and_files_are_refused_in_one_line() {
    let (_, reference) = engine_data();
    let m = fit_plain("hostile.json");
    let ms = m.to_str().unwrap();
    let t = tmp("hostile-tuning.json");
    let tune = |extra: &[&str]| {
        let mut args = vec![
            "tune", "--model", ms, "--u-min", "0.5", "--u-max", "20", "--out",
        ];
        args.push(t.to_str().unwrap());
        args.extend_from_slice(extra);
        run(&args)
    };
    // an uncertainty set too wide to simulate is an error, not a run out of memory
    fails_with(&tune(&["--delay-spread", "1000000000"]), "delay spread");
    fails_with(&tune(&["--runs", "0"]), "at least 1");
    let v = json_ok(&tune(&["--json"]));
    assert_eq!(v["tuning"]["source"], "model");
    // a hand-edited tuning file with a pole outside the unit circle or a huge horizon
    let text = std::fs::read_to_string(&t).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (field, value) in [
        ("pole", serde_json::json!(1.5)),
        ("horizon", serde_json::json!(1_000_000_000u64)),
    ] {
        let mut edited = json.clone();
        edited["mixing"][field] = value;
        let p = tmp(&format!("edited-{field}.json"));
        std::fs::write(&p, edited.to_string()).unwrap();
        fails_with(
            &control(ms, &["--tuning", p.to_str().unwrap()]),
            "invalid mixing setting",
        );
    }
    // the model file given as the tuning file
    fails_with(&control(ms, &["--tuning", ms]), "a model file");
    // the log would overwrite the tuning file
    let ts = t.to_str().unwrap();
    fails_with(
        &control(ms, &["--tuning", ts, "--out", ts]),
        "--tuning file",
    );
    assert!(
        std::fs::read_to_string(&t)
            .unwrap()
            .contains("mmnarx-tuning")
    );
    // re-weighting with hierarchical switching would be ignored
    fails_with(
        &control(ms, &["--switching", "hierarchical", "--adapt", "20,5"]),
        "--adapt",
    );
    // the JSON line says where the settings came from
    let v = json_ok(&control(ms, &["--tuning", ts]));
    assert_eq!(v["tuning"], "file");
    let plant = format!("{} plant engine --seed 7", env!("CARGO_BIN_EXE_mmnarx"));
    let v = json_ok(&run(&[
        "control",
        "--model",
        ms,
        "--plant-cmd",
        plant.as_str(),
        "--reference",
        reference.to_str().unwrap(),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--json",
    ]));
    assert_eq!(v["tuning"], "self-tuned on the model file");
}

#[test]
fn tune_says_how_many_runs_the_record_held() {
    let m = fit_plain("runs.json");
    // three runs of 1 000 fit in 3 000 rows, not the 500 asked for
    let v = tune_short(&m, &tmp("runs-tuning.json"), &["--runs", "500"]);
    assert_eq!(v["tuning"]["runs"], 3, "{}", v["tuning"]);
    assert_eq!(v["tuning"]["run_length"], 1000);
}

#[test]
fn re_weighting_and_switching_on_a_single_model_are_refused() {
    let (train, _) = engine_data();
    let m = tmp("single.json");
    json_ok(&run(&[
        "fit",
        "--data",
        train.to_str().unwrap(),
        "--y",
        "lambda",
        "--u",
        "u",
        "--inputs",
        "map",
        "--n",
        "1",
        "--p",
        "0",
        "--nk",
        "3",
        "--out",
        m.to_str().unwrap(),
        "--json",
    ]));
    let m = m.to_str().unwrap();
    for extra in [["--adapt", "2,5"], ["--switching", "hierarchical"]] {
        let out = control(m, &extra);
        fails_with(&out, "holds a single model");
    }
    // `--adapt off` asks for nothing a single model lacks
    let out = control(m, &["--adapt", "off"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_tuning_without_a_stable_hierarchical_setting_refuses_that_switching_only() {
    let m = fit_plain("nohier.json");
    let t = tmp("nohier-tuning.json");
    tune_short(&m, &t, &[]);
    // what tune writes when no hierarchical setting is stable over the uncertainty set
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&t).unwrap()).unwrap();
    v["hierarchical"] = serde_json::Value::Null;
    v["unstable"] = serde_json::json!(["no hierarchical setting keeps the loop stable"]);
    std::fs::write(&t, v.to_string()).unwrap();
    let (ms, ts) = (m.to_str().unwrap(), t.to_str().unwrap());
    fails_with(
        &control(ms, &["--tuning", ts, "--switching", "hierarchical"]),
        "the tuning has no hierarchical setting: no hierarchical setting keeps the loop stable",
    );
    json_ok(&control(ms, &["--tuning", ts]));
}
