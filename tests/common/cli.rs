//! Helpers for the tests that run the `mmnarx` binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A path in this test binary's own temporary directory, made fresh when the binary starts
/// (named by its process id and start time: a process id is reused, and the files an earlier
/// binary of that id left must not be found there).
pub fn tmp(name: &str) -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("mmnarx-tests-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    });
    dir.join(name)
}

/// Writes `text` to [`tmp`]`(name)`.
pub fn write(name: &str, text: &str) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `mmnarx ARGS`.
pub fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(args)
        .output()
        .unwrap()
}

/// `mmnarx fit --data DATA --y y --u u --no-intercept --least-squares EXTRA… --out OUT`: the
/// paper's fit, which `--intercept` or `--output-error` in EXTRA override (the later flag wins);
/// with `--auto` in EXTRA, the settings search's own choice. The tool's defaults are tested on
/// their own (`tests/cli_identify.rs`).
pub fn fit(data: &Path, out: &Path, extra: &[&str]) -> Output {
    let (d, o) = (data.to_str().unwrap(), out.to_str().unwrap());
    let mut args = vec!["fit", "--data", d, "--y", "y", "--u", "u"];
    if !extra.contains(&"--auto") {
        args.extend(["--no-intercept", "--least-squares"]);
    }
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", o]);
    run(&args)
}

/// The command succeeded; its last stdout line parsed as JSON.
pub fn json_ok(out: &Output) -> serde_json::Value {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "failed: {err}");
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

/// The command failed with exactly one stderr line containing every needle, and no panic.
pub fn fails_with_all(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    for needle in needles {
        assert!(err.contains(needle), "'{needle}' not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// [`fails_with_all`] with one needle.
pub fn fails_with(out: &Output, needle: &str) {
    fails_with_all(out, &[needle]);
}

/// Runs `mmnarx ARGS` under the shell's `ulimit LIMIT` (`-v KB`: address space, `-f BLOCKS`:
/// file size), `stdin` as its input and its stdout discarded, killing it if it runs longer than
/// `seconds`: the guard of the tests whose failure on a broken build is a hang or memory
/// without bound.
pub fn run_limited(limit: &str, args: &[&str], stdin: std::process::Stdio, seconds: u64) -> Output {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit {limit}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_mmnarx"))
        .args(args)
        .stdin(stdin)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(seconds);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().unwrap();
            let _ = child.wait();
            panic!("mmnarx {args:?} still ran after {seconds} s");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// Runs `mmnarx ARGS` with its stdout a pipe whose reader is gone (`mmnarx … | true`).
pub fn run_to_closed_stdout(args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}
