//! `mmnarx control` against external plant processes (small `sh` scripts speaking the line
//! protocol), and `mmnarx plant engine` speaking it: the issue's list of good and bad plants.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::cli::{fails_with_all as fails_with, fit, json_ok as ok, run, run_limited, tmp, write};

/// The true plant: y(k) = 0.5 y(k−1) + 0.8 u(k−1) + 0.2 (nk = 1, steady gain 1.6).
fn true_step(y: f64, u: f64) -> f64 {
    0.5 * y + 0.8 * u + 0.2
}

/// A model fitted by `mmnarx fit` on a noise-free record of [`true_step`] (shared by the tests:
/// fitted once per test binary run, under a lock).
fn model() -> PathBuf {
    static FIT: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);
    let mut guard = FIT.lock().unwrap();
    if let Some(p) = guard.as_ref() {
        return p.clone();
    }
    let data = tmp("train.csv");
    let mut text = String::from("u,y\n");
    let (mut y, mut u_prev, mut state) = (0.0, 0.0, 3u64);
    for k in 0..400 {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = ((state >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0;
        if k > 0 {
            y = true_step(y, u_prev);
        }
        text.push_str(&format!("{u},{y}\n"));
        u_prev = u;
    }
    std::fs::write(&data, text).unwrap();
    let m = tmp("model.json");
    let extra = [
        "--n",
        "1",
        "--p",
        "0",
        "--nk",
        "1",
        "--smax",
        "1",
        "--intercept",
        "--in-sample",
    ];
    let out = fit(&data, &m, &extra);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    *guard = Some(m.clone());
    m
}

/// Reference: 1 for 40 samples, then 2 for 40 (N = 80). Written once per test binary run: a
/// rewrite would truncate it under a test that is reading it.
fn reference() -> PathBuf {
    static REFERENCE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    REFERENCE
        .get_or_init(|| {
            let mut text = String::from("r\n");
            for k in 0..80 {
                text.push_str(if k < 40 { "1\n" } else { "2\n" });
            }
            write("ref.csv", &text)
        })
        .clone()
}

/// A `sh` plant script: header `header`, `0` at k = 0, then for the `i`-th control line
/// (from 1) the line `special` if `i == at`, else the true plant's output.
fn plant(name: &str, header: &str, at: usize, special: &str) -> PathBuf {
    let p = tmp(&format!("{name}.sh"));
    let script = format!(
        r#"echo '{header}'
y=0
echo "$y"
i=0
while read u; do
  i=$((i+1))
  if [ $i -eq {at} ]; then
    {special}
  fi
  y=$(awk -v y="$y" -v u="$u" 'BEGIN {{ printf "%.17g\n", 0.5 * y + 0.8 * u + 0.2 }}')
  echo "$y"
done
"#
    );
    std::fs::write(&p, script).unwrap();
    p
}

fn control(plant: &Path, out: &Path, extra: &[&str]) -> Output {
    let m = model();
    let r = reference();
    let cmd = format!("sh {}", plant.display());
    let mut args = vec![
        "control",
        "--model",
        m.to_str().unwrap(),
        "--plant-cmd",
        &cmd,
        "--reference",
        r.to_str().unwrap(),
        "--u-min=-5",
        "--u-max",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend(extra);
    run(&args)
}

/// The log's rows as numbers, after checking its header.
fn log_rows(path: &Path, header: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header));
    lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// J, e_m and J_u of (5), (19) from the log's r, y, u columns.
fn indices(rows: &[Vec<f64>]) -> (f64, f64, f64) {
    let n = rows.len() as f64;
    let j = (rows.iter().map(|r| (r[1] - r[2]).powi(2)).sum::<f64>() / n).sqrt();
    let e = rows.iter().map(|r| (r[1] - r[2]).abs()).fold(0.0, f64::max);
    let ju = rows.iter().map(|r| r[3] * r[3]).sum::<f64>() / n;
    (j, e, ju)
}

#[test]
fn linear_plant_is_tracked_and_reported() {
    let log = tmp("good.csv");
    let v = ok(&control(&plant("good", "y", 0, ":"), &log, &[]));
    let keys = [
        "J",
        "e_max",
        "J_u",
        "steps",
        "u_min_seen",
        "u_max_seen",
        "nonfinite_measurements",
        "tuning",
        "fallback_steps",
    ];
    let mut got: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    got.sort_unstable();
    let mut want = keys.to_vec();
    want.sort_unstable();
    assert_eq!(got, want);
    assert_eq!(v["steps"], 80);
    assert_eq!(v["nonfinite_measurements"], 0);
    assert_eq!(v["fallback_steps"], 0);
    let rows = log_rows(&log, "k,r,y,u,u_ff,u_fb,w_1");
    assert_eq!(rows.len(), 80);
    assert!(rows.iter().enumerate().all(|(k, r)| r[0] == k as f64));
    assert!(rows.iter().all(|r| r[6] == 1.0));
    let (j, e, ju) = indices(&rows);
    for (key, want) in [("J", j), ("e_max", e), ("J_u", ju)] {
        let got = v[key].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-9 * want.max(1.0),
            "{key}: {got} vs {want}"
        );
    }
    let us = rows.iter().map(|r| r[3]);
    let (lo, hi) = us.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
        (a.min(u), b.max(u))
    });
    assert_eq!(v["u_min_seen"].as_f64().unwrap(), lo);
    assert_eq!(v["u_max_seen"].as_f64().unwrap(), hi);
    assert!(lo >= -5.0 && hi <= 5.0);
    // the model is the plant: the loop settles at each level; the control there is the plant's
    // steady control u = (0.5 r − 0.2)/0.8 (independent of the controller; the self-tuned
    // controller inverts over a horizon of up to 4 samples beyond nk = 1, so from k = 35 on it
    // may already preview the step at 40)
    for (k, r) in [(34, 1.0), (74, 2.0)] {
        assert!((rows[k][2] - r).abs() < 1e-2, "y({k}) = {}", rows[k][2]);
        let steady = (0.5 * r - 0.2) / 0.8;
        assert!(
            (rows[k][3] - steady).abs() < 2e-2,
            "u({k}) = {}",
            rows[k][3]
        );
    }
}

#[test]
fn pi_controller_runs_against_the_linear_plant() {
    let log = tmp("pi.csv");
    let good = plant("good_pi", "y", 0, ":");
    let v = ok(&control(
        &good,
        &log,
        &["--controller", "pi", "--pi", "0.2,0.2"],
    ));
    assert_eq!(v["steps"], 80);
    let rows = log_rows(&log, "k,r,y,u,u_ff,u_fb");
    assert_eq!(rows.len(), 80);
    let (j, _, _) = indices(&rows);
    assert!((v["J"].as_f64().unwrap() - j).abs() < 1e-9);
    // integral action: no offset at the end of each level
    for (k, r) in [(39, 1.0), (79, 2.0)] {
        assert!((rows[k][2] - r).abs() < 2e-2, "y({k}) = {}", rows[k][2]);
    }
    // the PI needs no model
    let r = reference();
    let cmd = format!("sh {}", good.display());
    let out = run(&[
        "control",
        "--controller",
        "pi",
        "--pi",
        "0.2,0.2",
        "--plant-cmd",
        &cmd,
        "--reference",
        r.to_str().unwrap(),
        "--u-min=-5",
        "--u-max=5",
        "--json",
    ]);
    assert_eq!(ok(&out)["steps"], 80);
}

/// The run stops with one error line naming the step, and the rows before it stay in the log.
fn stops_at_step_5(name: &str, special: &str, needles: &[&str], extra: &[&str]) {
    let log = tmp(&format!("{name}.csv"));
    let out = control(&plant(name, "y", 5, special), &log, extra);
    let mut all = vec!["step 5"];
    all.extend(needles);
    all.push(log.to_str().unwrap());
    fails_with(&out, &all);
    // the answer to u(4) failed: rows k = 0..4 were logged
    let rows = log_rows(&log, "k,r,y,u,u_ff,u_fb,w_1");
    assert_eq!(rows.len(), 5, "{rows:?}");
    let mut y = 0.0;
    for row in &rows {
        assert!((row[2] - y).abs() < 1e-12, "{row:?}");
        y = true_step(y, row[3]);
    }
}

#[test]
fn garbage_answer_stops_with_the_step_and_keeps_the_log() {
    stops_at_step_5(
        "garbage",
        r#"echo "hello"; continue"#,
        &["malformed", "hello"],
        &[],
    );
}

#[test]
fn plant_dying_mid_run_stops_with_the_step_and_keeps_the_log() {
    stops_at_step_5("dies", "exit 3", &["died", "exit status: 3"], &[]);
}

#[test]
fn plant_hanging_mid_run_times_out_with_the_step_and_keeps_the_log() {
    stops_at_step_5(
        "hangs",
        "exec sleep 1",
        &["sent nothing", "may hang"],
        &["--plant-timeout", "0.3"],
    );
    let log = tmp("bad-timeout.csv");
    let out = control(&plant("ok", "y", 0, ""), &log, &["--plant-timeout", "0"]);
    fails_with(&out, &["--plant-timeout", "positive"]);
}

#[test]
fn wrong_field_count_stops_with_the_step_and_keeps_the_log() {
    stops_at_step_5(
        "fields",
        r#"echo "1,2"; continue"#,
        &["sent 2 values", "expected 1"],
        &[],
    );
}

#[test]
fn a_log_path_naming_an_input_is_refused_and_the_input_kept() {
    let plant = plant("clobber", "y", 0, "");
    for input in [reference(), model()] {
        let text = std::fs::read_to_string(&input).unwrap();
        let out = control(&plant, &input, &[]);
        fails_with(&out, &["is the --", "would destroy"]);
        assert_eq!(std::fs::read_to_string(&input).unwrap(), text);
    }
}

#[test]
fn wrong_header_is_an_error_before_the_first_step() {
    let log = tmp("header.csv");
    let p = tmp("header.sh");
    std::fs::write(
        &p,
        "echo 'x,z'; echo '0,0'; while read u; do echo '0,0'; done\n",
    )
    .unwrap();
    let out = control(&p, &log, &[]);
    fails_with(&out, &["'y'", "x, z"]);
}

#[test]
fn one_nan_measurement_is_survived_and_counted() {
    let log = tmp("nan.csv");
    let out = control(&plant("nan", "y", 5, r#"echo "NaN"; continue"#), &log, &[]);
    let v = ok(&out);
    assert_eq!(v["nonfinite_measurements"], 1);
    assert_eq!(v["steps"], 80);
    let rows = log_rows_lossy(&log);
    assert_eq!(rows.len(), 80);
    assert!(rows[5][2].is_nan());
    // the control was held over the dropped sample
    assert_eq!(rows[5][3], rows[4][3]);
    assert!((rows[79][2] - 2.0).abs() < 1e-2);
}

/// Rows of a log that may hold NaN.
fn log_rows_lossy(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

#[test]
fn plant_engine_speaks_the_protocol() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(["plant", "engine"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    let mut next = |line: &mut String| {
        line.clear();
        stdout.read_line(line).unwrap();
        line.trim_end().to_owned()
    };
    assert_eq!(next(&mut line), "lambda,torque,map,speed,throttle");
    let values = |l: &str| -> Vec<f64> { l.split(',').map(|v| v.parse().unwrap()).collect() };
    let k0 = values(&next(&mut line));
    assert_eq!(k0.len(), 5);
    assert!(k0.iter().all(|v| v.is_finite()), "{k0:?}");
    // one answer per control line, each five finite values
    for u in ["5", "5.5", "6"] {
        writeln!(stdin, "{u}").unwrap();
        stdin.flush().unwrap();
        let v = values(&next(&mut line));
        assert_eq!(v.len(), 5);
        assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
    }
    // a malformed control line ends it with an error
    writeln!(stdin, "fast").unwrap();
    drop(stdin);
    assert_eq!(next(&mut line), "");
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("malformed control on input line 4"), "{err}");
}

#[test]
fn plant_engine_ends_cleanly_when_its_input_closes() {
    let out = Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(["plant", "engine"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 2, "{text}");
}

/// A reference of `n` samples of 1, for the tests that need a long run.
fn long_reference(n: usize) -> PathBuf {
    write(&format!("ref-{n}.csv"), &format!("r\n{}", "1\n".repeat(n)))
}

/// A PI loop (`--pi 1,0.1`, no model) against `plant_cmd`, on [`long_reference`]`(20 000)`.
fn pi_args(plant_cmd: &str, reference: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "control",
        "--controller",
        "pi",
        "--pi",
        "1,0.1",
        "--plant-cmd",
        plant_cmd,
        "--reference",
        reference.to_str().unwrap(),
        "--u-min=-5",
        "--u-max=5",
    ]
    .map(String::from)
    .to_vec();
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

#[test]
fn a_plant_that_floods_its_output_is_an_error_in_bounded_memory() {
    let r = long_reference(20_000);
    let args = pi_args("echo y; echo 1; exec yes 1", &r, &[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = run_limited("-v 1048576", &args, Stdio::null(), 10);
    fails_with(&out, &["before it was sent the control of step"]);
}

#[test]
fn plant_engine_bounds_an_endless_input_line() {
    let zero = std::fs::File::open("/dev/zero").unwrap();
    let out = run_limited("-v 1048576", &["plant", "engine"], zero.into(), 10);
    fails_with(&out, &["control input line 1 is longer than 65536 bytes"]);
}

#[test]
fn a_huge_plant_timeout_is_refused() {
    let r = reference();
    for timeout in ["1e20", "86401", "0", "nan"] {
        let args = pi_args("true", &r, &["--plant-timeout", timeout]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = run(&args);
        fails_with(
            &out,
            &["--plant-timeout takes a positive number of seconds up to 86400"],
        );
        if timeout == "1e20" {
            fails_with(&out, &["not 1e20"]);
        }
    }
}

#[test]
fn controller_pi_without_gains_or_model_names_both() {
    let r = reference();
    let mut args = pi_args("true", &r, &[]);
    args.drain(3..5); // --pi 1,0.1
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    fails_with(
        &run(&args),
        &["--controller pi needs --pi KP,KI, or --model"],
    );
    let args = [
        "control",
        "--plant-cmd",
        "true",
        "--reference",
        "r.csv",
        "--u-min=0",
        "--u-max=1",
    ];
    fails_with(
        &run(&args),
        &["--controller model (the default) needs --model"],
    );
}

/// SIGTERM (or a terminal's SIGINT) to `control` ends the plant's whole process group, a
/// program the plant started included, and the run stops as on a plant error, with the
/// signal's exit status.
#[cfg(target_os = "linux")]
#[test]
fn a_termination_signal_ends_the_plants_process_group() {
    use common::{alive, gone_within_5_s};
    use std::time::{Duration, Instant};
    let pidfile = tmp("signal-grandchild.pid");
    let _ = std::fs::remove_file(&pidfile);
    let script = format!(
        "echo y; echo 0; sh -c 'echo $$ > {}; exec sleep 60' & read u; exec sleep 60",
        pidfile.display()
    );
    let r = reference();
    let log = tmp("signal-log.csv");
    let args = pi_args(&script, &r, &["--out", log.to_str().unwrap()]);
    let child = Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    let pid = loop {
        match std::fs::read_to_string(&pidfile) {
            Ok(p) if p.ends_with('\n') => break p.trim().to_string(),
            _ if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
            _ => panic!("the plant did not start its program"),
        }
    };
    std::thread::sleep(Duration::from_millis(200)); // control waits for the first answer
    assert!(alive(&pid));
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = common::within(5, move || child.wait_with_output().unwrap());
    assert!(gone_within_5_s(&pid), "the plant's program {pid} survived");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(128 + 15), "{err}");
    assert!(err.contains("interrupted by signal 15"), "{err}");
    // the log so far (the header and k = 0) is in place, not in a temporary file
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 2);
}
