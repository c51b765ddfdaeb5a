//! `mmnarx export c` and `mmnarx export fmu` against the Rust controller: the C export, compiled
//! with `gcc -std=c99 -Wall -Wextra -Werror -O2` and driven by the measurements of a
//! `mmnarx control --out` loop of the built-in engine, gives every control of the log to 1e-9
//! (relative), for mixing and hierarchical switching, nk 1 and 3; so does the C export closing
//! the loop with the served engine itself (a small C harness runs the plant process), and the FMU
//! in FMPy, replaying the measurements and in closed loop with the plant, after
//! `fmpy.validation.validate_fmu` found no problem; the library's export of every setting
//! (re-weighting, horizon, fallback, projected gradient, a single model, powers above 4) agrees
//! with `Controller::step`; bad models are refused with the message of `mmnarx control`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use common::cli::{fails_with, json_ok, run, tmp};
use mmnarx::control::anti_windup::{Bounds, Solver};
use mmnarx::control::controller::{Fallback, Settings, Weighting};
use mmnarx::control::law::ControlLaw;
use mmnarx::export::{ControllerSpec, c};
use mmnarx::identify::model::Range;
use mmnarx::model_file::{self, ModelBody};
use mmnarx::plants::Plant;
use mmnarx::plants::model_plant::ModelPlant;
use mmnarx::schedule::mixing::MultiModel;

/// Samples of the engine loops: a short cycle keeps the test fast.
const N: usize = 800;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_mmnarx")
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The engine's training record and a reference of lambda steps (1, 0.97, 1.03, 1), once per
/// test binary.
fn engine() -> &'static (PathBuf, PathBuf) {
    static DATA: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = tmp("engine");
        json_ok(&run(&["generate", "engine", "--out", path(&dir), "--json"]));
        let mut text = String::from("r\n");
        for k in 0..N {
            text.push_str(["1\n", "0.97\n", "1.03\n", "1\n"][k / 200]);
        }
        let reference = tmp("reference.csv");
        std::fs::write(&reference, text).unwrap();
        (dir.join("train.csv"), reference)
    })
}

/// The engine's three torque modes fitted with input delay `nk`, and a tuning of them on the
/// training record (one of each per test binary).
fn model(nk: usize) -> (PathBuf, PathBuf) {
    static MODELS: Mutex<Vec<(usize, PathBuf, PathBuf)>> = Mutex::new(Vec::new());
    let mut done = MODELS.lock().unwrap();
    if let Some((_, m, t)) = done.iter().find(|(k, _, _)| *k == nk) {
        return (m.clone(), t.clone());
    }
    let (train, reference) = engine();
    let m = tmp(&format!("model-nk{nk}.json"));
    let delay = format!("{nk}..{nk}");
    fit_engine(
        &m,
        &[
            "--inputs",
            "throttle,speed,map",
            "--n",
            "1..2",
            "--p",
            "0..1",
            "--nk",
            &delay,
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
        ],
    );
    let t = tmp(&format!("tuning-nk{nk}.json"));
    json_ok(&run(&[
        "tune",
        "--model",
        path(&m),
        "--data",
        path(train),
        "--reference",
        path(reference),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--run-length",
        "800",
        "--runs",
        "1",
        "--out",
        path(&t),
        "--json",
    ]));
    done.push((nk, m.clone(), t.clone()));
    (m, t)
}

/// `command` for a case: the model, the reference, the bounds 0.5..20, `out`, JSON output, the
/// tuning file (none: self-tuned) and the switching.
fn case_args(
    command: &[&str],
    model: &Path,
    tuning: Option<&Path>,
    switching: &str,
    out: &Path,
) -> Vec<String> {
    let (_, reference) = engine();
    let mut args: Vec<&str> = command.to_vec();
    args.extend([
        "--model",
        path(model),
        "--reference",
        path(reference),
        "--u-min",
        "0.5",
        "--u-max",
        "20",
        "--out",
        path(out),
        "--json",
        "--switching",
        switching,
    ]);
    if let Some(t) = tuning {
        args.extend(["--tuning", path(t)]);
    }
    args.into_iter().map(str::to_owned).collect()
}

fn run_owned(args: &[String]) -> std::process::Output {
    run(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// A closed loop of `mmnarx control` against the served engine, its measurements recorded by
/// `tee` on the plant's side: (the measurements by name, one row per sample; the logged u).
fn control_loop(
    name: &str,
    model: &Path,
    tuning: Option<&Path>,
    switching: &str,
) -> (Vec<String>, Vec<Vec<f64>>, Vec<f64>) {
    let (log, meas) = (
        tmp(&format!("{name}-log.csv")),
        tmp(&format!("{name}-plant.csv")),
    );
    let plant = format!("{} plant engine --seed 7 | tee {}", bin(), path(&meas));
    let command = ["control", "--plant-cmd", plant.as_str()];
    json_ok(&run_owned(&case_args(
        &command, model, tuning, switching, &log,
    )));
    let (header, rows) = read_csv(&meas);
    let (log_header, log_rows) = read_csv(&log);
    let u = log_header.iter().position(|h| h == "u").unwrap();
    let us: Vec<f64> = log_rows.iter().map(|r| r[u]).collect();
    assert_eq!(us.len(), N);
    (header, rows, us)
}

fn read_csv(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// The measurements of `rows` (columns `header`) in the order `names`, written as a CSV.
fn reordered(name: &str, header: &[String], rows: &[Vec<f64>], names: &[String]) -> PathBuf {
    let at: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).unwrap())
        .collect();
    let mut text = names.join(",") + "\n";
    for r in rows {
        let v: Vec<String> = at.iter().map(|&i| format!("{:?}", r[i])).collect();
        text.push_str(&(v.join(",") + "\n"));
    }
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `mmnarx export KIND` of a case; the measurement order it reports.
fn export(
    kind: &str,
    model: &Path,
    tuning: Option<&Path>,
    switching: &str,
    out: &Path,
) -> Vec<String> {
    let v = json_ok(&run_owned(&case_args(
        &["export", kind],
        model,
        tuning,
        switching,
        out,
    )));
    v["measurements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap().to_owned())
        .collect()
}

/// The harness of `tests/export/harness.c` compiled with the export in `dir`, as CI compiles
/// it: gcc, C99, every warning an error.
fn compile_harness(dir: &Path) -> PathBuf {
    compile(dir, "harness")
}

/// `tests/export/NAME.c` compiled with the export in `dir`, as CI compiles it: gcc, C99, every
/// warning an error.
fn compile(dir: &Path, name: &str) -> PathBuf {
    let exe = dir.join(name);
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/export/{name}.c"));
    let out = Command::new("gcc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I"])
        .arg(dir)
        .arg("-o")
        .arg(&exe)
        .arg(&source)
        .arg(dir.join(c::SOURCE))
        .arg("-lm")
        .output()
        .unwrap_or_else(|e| {
            panic!("gcc could not be run ({e}): the C export tests need gcc on PATH")
        });
    assert!(
        out.status.success(),
        "gcc -std=c99 -Wall -Wextra -Werror -O2 failed on the export:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    exe
}

fn parse_controls(text: &str) -> Vec<f64> {
    text.lines().map(|l| l.parse().unwrap()).collect()
}

fn run_harness(exe: &Path, measurements: &Path, reference: &Path, preview: bool) -> Vec<f64> {
    let out = Command::new(exe)
        .arg(measurements)
        .arg(reference)
        .arg(if preview { "1" } else { "0" })
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    parse_controls(&String::from_utf8_lossy(&out.stdout))
}

/// Every control equal to the Rust controller's to 1e-9, relative.
fn assert_same(rust: &[f64], other: &[f64], what: &str) {
    assert_eq!(rust.len(), other.len(), "{what}: lengths");
    let (k, worst) = rust
        .iter()
        .zip(other)
        .map(|(a, b)| (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE))
        .enumerate()
        .fold(
            (0, 0.0),
            |(kw, w), (k, e)| if e > w { (k, e) } else { (kw, w) },
        );
    assert!(
        worst <= 1e-9,
        "{what}: u differs at k = {k} by {worst:e} (relative): Rust {}, other {}",
        rust[k],
        other[k]
    );
}

/// The C export of a case against its closed loop.
fn c_parity(nk: usize, switching: &str) {
    let (m, t) = model(nk);
    let name = format!("c-{switching}-nk{nk}");
    let (header, rows, u_rust) = control_loop(&name, &m, Some(&t), switching);
    let dir = tmp(&name);
    let names = export("c", &m, Some(&t), switching, &dir);
    let meas = reordered(&format!("{name}-meas.csv"), &header, &rows, &names);
    let exe = compile_harness(&dir);
    let u_c = run_harness(&exe, &meas, &engine().1, true);
    assert_same(&u_rust, &u_c, &name);
    // the loop moved the control (a held control would match trivially)
    let spread = u_rust.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        - u_rust.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(spread > 1.0, "{name}: u spans only {spread}");
}

#[test]
fn c_export_equals_the_loop_mixing_nk1() {
    c_parity(1, "mixing");
}

#[test]
fn c_export_equals_the_loop_mixing_nk3() {
    c_parity(3, "mixing");
}

#[test]
fn c_export_equals_the_loop_hierarchical_nk1() {
    c_parity(1, "hierarchical");
}

#[test]
fn c_export_equals_the_loop_hierarchical_nk3() {
    c_parity(3, "hierarchical");
}

/// The C export as the controller of the served engine (`tests/export/plant_loop.c`, the
/// plant run by the harness): the controls of the `mmnarx control` loop, sample by sample.
fn c_closed_loop(nk: usize, switching: &str) {
    let (m, t) = model(nk);
    let name = format!("loop-{switching}-nk{nk}");
    let (_, _, u_rust) = control_loop(&name, &m, Some(&t), switching);
    let dir = tmp(&name);
    export("c", &m, Some(&t), switching, &dir);
    let exe = compile(&dir, "plant_loop");
    let plant = format!("{} plant engine --seed 7", bin());
    let out = Command::new(exe)
        .arg(&plant)
        .arg(&engine().1)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same(
        &u_rust,
        &parse_controls(&String::from_utf8_lossy(&out.stdout)),
        &name,
    );
}

#[test]
fn c_export_closes_the_engine_loop_as_control_does_mixing_nk3() {
    c_closed_loop(3, "mixing");
}

#[test]
fn c_export_closes_the_engine_loop_as_control_does_hierarchical_nk1() {
    c_closed_loop(1, "hierarchical");
}

#[test]
fn self_tuned_export_has_the_settings_control_tunes() {
    let (m, _) = model(1);
    let (header, rows, u_rust) = control_loop("self", &m, None, "mixing");
    let dir = tmp("self");
    let names = export("c", &m, None, "mixing", &dir);
    let meas = reordered("self-meas.csv", &header, &rows, &names);
    let u_c = run_harness(&compile_harness(&dir), &meas, &engine().1, true);
    assert_same(&u_rust, &u_c, "self-tuned");
}

/// The python of the FMPy environment (`tests/export/fmpy-venv.sh`), made once.
fn fmpy_python() -> PathBuf {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/export/fmpy-venv.sh");
            let out = Command::new("bash").arg(&script).output().unwrap_or_else(|e| {
                panic!("bash could not run {}: {e}", script.display())
            });
            assert!(
                out.status.success(),
                "the FMPy environment could not be set up by {} (PyPI reachable? python3 -m venv available?):\n{}",
                script.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
        })
        .clone()
}

/// FMPy runs the FMU of a case over its loop's measurements: `validate_fmu` finds no problem,
/// and the controls are the log's (with the reference preview as inputs), and the C export's
/// `mmnarx_step` without it.
fn fmu_parity(nk: usize, switching: &str) {
    let (m, t) = model(nk);
    let name = format!("fmu-{switching}-nk{nk}");
    let (header, rows, u_rust) = control_loop(&name, &m, Some(&t), switching);
    let fmu = tmp(&format!("{name}.fmu"));
    let names = export("fmu", &m, Some(&t), switching, &fmu);
    let meas = reordered(&format!("{name}-meas.csv"), &header, &rows, &names);
    let cosim = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/export/cosim.py");
    let reference = &engine().1;
    let run_fmu = |how: &[&str], label: &str| {
        let out_file = tmp(&format!("{name}-u-{label}.txt"));
        let out = Command::new(fmpy_python())
            .arg(&cosim)
            .arg(&fmu)
            .arg(reference)
            .arg(&out_file)
            .args(how)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{name}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("fmpy.validate_fmu: 0 problems"), "{text}");
        parse_controls(&std::fs::read_to_string(out_file).unwrap())
    };
    let meas = path(&meas);
    let replayed = run_fmu(&["--measurements", meas, "--preview"], "replay");
    assert_same(&u_rust, &replayed, &format!("{name} replayed"));
    // in closed loop with the plant process, as `mmnarx control` ran it
    let plant = format!("{} plant engine --seed 7", bin());
    let closed = run_fmu(&["--plant", &plant], "loop");
    assert_same(&u_rust, &closed, &format!("{name} closed loop"));
    let dir = tmp(&format!("{name}-c"));
    export("c", &m, Some(&t), switching, &dir);
    let held = run_harness(&compile_harness(&dir), Path::new(meas), reference, false);
    assert_same(
        &held,
        &run_fmu(&["--measurements", meas], "held"),
        &format!("{name} held reference"),
    );
}

#[test]
fn fmu_validates_and_equals_the_loop_mixing_nk3() {
    fmu_parity(3, "mixing");
}

#[test]
fn fmu_validates_and_equals_the_loop_hierarchical_nk1() {
    fmu_parity(1, "hierarchical");
}

/// The model file of `nk` with the delays of its modes set to `delays` (written by the
/// library, so its term names follow).
fn with_delays(nk: usize, delays: &[usize], name: &str) -> PathBuf {
    let (m, _) = model(nk);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m).unwrap()).unwrap();
    for (mode, d) in v["model"]["modes"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .zip(delays)
    {
        mode["structure"]["nk"] = serde_json::json!(d);
    }
    let multi: MultiModel = serde_json::from_value(v["model"].take()).unwrap();
    let p = tmp(name);
    model_file::save(&p, &ModelBody::multiple(multi)).unwrap();
    p
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).trim().to_owned()
}

/// A single engine model whose dictionary holds the control's copy `u@1` (a simulation model).
fn control_copy() -> PathBuf {
    let m = tmp("control-copy.json");
    fit_engine(
        &m,
        &[
            "--inputs",
            "map,u@1",
            "--n",
            "1",
            "--p",
            "0",
            "--nk",
            "1",
            "--least-squares",
        ],
    );
    m
}

/// `mmnarx fit` of lambda from u on the engine's training record with `flags`, written to `out`.
fn fit_engine(out: &Path, flags: &[&str]) {
    let (train, _) = engine();
    let mut args = vec!["fit", "--data", path(train), "--y", "lambda", "--u", "u"];
    args.extend_from_slice(flags);
    args.extend(["--out", path(out), "--json"]);
    json_ok(&run(&args));
}

#[test]
fn models_the_controller_cannot_use_are_refused_as_control_refuses_them() {
    let (_, reference) = engine();
    for (model, needle) in [
        (
            with_delays(3, &[3, 2, 3], "delays.json"),
            "different input delays",
        ),
        (
            with_delays(1, &[0, 0, 0], "feedthrough.json"),
            "direct feed-through (nk = 0)",
        ),
        (control_copy(), "a delayed copy of the control"),
    ] {
        let common = [
            "--model",
            path(&model),
            "--reference",
            path(reference),
            "--u-min",
            "0.5",
            "--u-max",
            "20",
        ];
        let mut control = vec!["control", "--plant-cmd", "true"];
        control.extend(common);
        let refused = run(&control);
        fails_with(&refused, needle);
        for kind in ["c", "fmu"] {
            let out = tmp(&format!("refused-{kind}"));
            let mut args = vec!["export", kind, "--out", path(&out)];
            args.extend(common);
            let exported = run(&args);
            fails_with(&exported, needle);
            assert_eq!(stderr(&exported), stderr(&refused));
            assert!(!out.exists(), "{kind}: wrote {}", out.display());
        }
    }
}

#[test]
fn an_export_needs_a_tuning_or_the_reference_to_tune_on() {
    let (m, _) = model(3);
    let out = tmp("no-reference");
    fails_with(
        &run(&[
            "export",
            "c",
            "--model",
            path(&m),
            "--u-min",
            "0.5",
            "--u-max",
            "20",
            "--out",
            path(&out),
        ]),
        "give --reference R.csv (or --tuning T.json)",
    );
}

/// y(k) = 0.5 y(k−1) + Σ θ_i d_i(k−1) over the dictionary of u, x1 up to degree 6 (powers 5 and 6
/// of x1 among them), on the signals of the five-mode models.
fn quintic() -> mmnarx::identify::model::LocalModel {
    let (models, _) = common::five_modes(1);
    let dictionary = mmnarx::identify::regressors::dictionary(&[1, 2], 6);
    assert_eq!(dictionary.len(), 12);
    let mut theta = vec![
        0.5, 1.0, 0.1, 0.05, 0.02, 0.01, 0.01, 0.005, 0.003, 0.002, 0.001,
    ];
    theta.extend([0.001, 0.0005]);
    let structure = mmnarx::identify::regressors::Structure {
        n: 1,
        p: 0,
        nk: 1,
        l: 12,
        intercept: false,
    };
    common::local_model(models[0].signals.clone(), dictionary, structure, theta)
}

/// The library's export against `Controller::step` on the five-mode models of the benches, for
/// settings the engine's tuning does not reach: re-weighting, a horizon, the fallback, the
/// projected gradient, two-sided saturation, a single model; with the reference preview and
/// with the reference held (a one-value reference).
#[test]
fn every_setting_exports_to_the_same_controls() {
    let bounds = Bounds::new(-1.0, 1.0).unwrap();
    let base = Settings::new(bounds);
    let cases: Vec<(&str, usize, bool, Settings)> = vec![
        (
            "mixing-adapt-nk3",
            3,
            true,
            Settings {
                adapt: Some((2500.0, 5)),
                ..base.clone()
            },
        ),
        (
            "hierarchical-gradient-horizon",
            1,
            true,
            Settings {
                weighting: Weighting::Hierarchical,
                solver: Solver::ProjectedGradient { gamma: 0.05 },
                horizon: 2,
                ..base.clone()
            },
        ),
        (
            "mixing-fallback-horizon-poles",
            2,
            true,
            Settings {
                fallback: Some(Fallback::new(0.3, 0.1).unwrap()),
                horizon: 1,
                poles: vec![0.6, 0.3],
                disturbance_filter: Some(0.8),
                adapt: Some((50.0, 3)),
                pid: mmnarx::control::pid::PidGains {
                    k1: 0.3,
                    k2: 0.05,
                    k3: 0.01,
                    k4: 0.01,
                    k5: 0.1,
                },
                ..base.clone()
            },
        ),
        ("single", 2, false, base.clone()),
        ("single-quintic", 1, false, base.clone()),
    ];
    for (name, nk, multiple, settings) in cases {
        let (models, partition) = common::five_modes(nk);
        let (mut models, partition) = if name == "single-quintic" {
            (vec![quintic()], None)
        } else if multiple {
            (models, Some(partition))
        } else {
            (vec![models[1].clone()], None)
        };
        if settings.fallback.is_some() {
            // an output range the reference leaves: the fallback takes over out there
            for m in &mut models {
                m.ranges[0] = Range {
                    min: -0.6,
                    max: 1.2,
                };
            }
        }
        let spec = ControllerSpec {
            models: &models,
            partition: partition.as_ref(),
            settings: &settings,
        };
        assert_eq!(spec.measurements(), common::five_mode_names());
        let x1: Vec<f64> = (0..N)
            .map(|k| 1.1 * (2.0 * std::f64::consts::PI * k as f64 / 250.0).sin())
            .collect();
        let x2: Vec<f64> = (0..N).map(|k| 0.3 * (0.07 * k as f64).cos()).collect();
        let reference: Vec<f64> = (0..N)
            .map(|k| [0.5, -0.5, 1.5, 0.0, 3.0][(k / 60) % 5])
            .collect();
        let mut plant = ModelPlant::new(models[0].clone(), vec![x1, x2], 0.0, 0.0).unwrap();
        let mut ctl = spec.controller().unwrap();
        let mut held = spec.controller().unwrap();
        let mut meas = [0.0; 3];
        plant.initial(&mut meas).unwrap();
        let (mut rows, mut u_preview, mut u_held) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..N {
            rows.push(meas.to_vec());
            let u = ctl.step(&meas, &reference[k..]).u;
            u_preview.push(u);
            u_held.push(held.step(&meas, &reference[k..=k]).u);
            if k + 1 < N {
                plant.step(u, &mut meas).unwrap();
            }
        }
        let dir = tmp(&format!("lib-{name}"));
        c::generate(&spec).unwrap().write(&dir).unwrap();
        let names = common::five_mode_names();
        let meas_file = reordered(&format!("lib-{name}.csv"), &names, &rows, &names);
        let ref_file = tmp(&format!("lib-{name}-ref.csv"));
        let text: String = std::iter::once("r".to_owned())
            .chain(reference.iter().map(|r| format!("{r:?}")))
            .map(|l| l + "\n")
            .collect();
        std::fs::write(&ref_file, text).unwrap();
        let exe = compile_harness(&dir);
        assert_same(
            &u_preview,
            &run_harness(&exe, &meas_file, &ref_file, true),
            name,
        );
        assert_same(
            &u_held,
            &run_harness(&exe, &meas_file, &ref_file, false),
            name,
        );
        // the loop moved the control, and the fallback case did fall back
        let spread = u_preview.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
            - u_preview.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        assert!(spread > 0.5, "{name}: u spans only {spread}");
        assert_eq!(
            settings.fallback.is_some(),
            ctl.fallback_steps() > 0,
            "{name}"
        );
    }
}

#[test]
fn an_fmu_without_a_c_compiler_is_refused_in_one_line() {
    let (m, t) = model(3);
    let out = tmp("no-compiler.fmu");
    let args = case_args(&["export", "fmu"], &m, Some(&t), "mixing", &out);
    let refused = Command::new(bin())
        .args(&args)
        .env("PATH", "/nonexistent")
        .env_remove("CC")
        .output()
        .unwrap();
    // the model's preflight warnings come first; the error is the last line
    assert!(!refused.status.success());
    let err = stderr(&refused);
    let last = err.lines().last().unwrap();
    assert!(
        last.starts_with("error: no C compiler to build the FMU's binary with"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists());
}
