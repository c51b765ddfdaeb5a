//! `mmnarx demo` end to end (the default seed, as a newcomer runs it): the report and every file
//! it promises, and the closed-loop comparison measured there.

use std::process::Command;

#[test]
fn demo_writes_the_report_and_the_model_based_loops_win() {
    let dir = std::env::temp_dir().join(format!("mmnarx-demo-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(["demo", "--out", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("paper's Table 1") && stdout.contains("paper's Table 2"),
        "{stdout}"
    );
    for f in [
        "report.html",
        "figures/validation.svg",
        "figures/salience.svg",
        "figures/closed_loop.svg",
        "figures/drive_cycle.svg",
        "data/train.csv",
        "data/test.csv",
        "data/meta.json",
        "data/reference.csv",
        "data/validation.csv",
        "tuning.json",
        "models/single.json",
        "models/table1_1.json",
        "logs/mixing.csv",
        "logs/hierarchical.csv",
        "logs/pi.csv",
    ] {
        assert!(dir.join(f).exists(), "missing {f}");
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("<svg") && !html.contains("<script"));
    // Table 2 rows: controller, J, e_m, J_u, mean |λ−1|
    let row = |name: &str| -> Vec<f64> {
        let line = stdout.lines().find(|l| l.starts_with(name)).unwrap();
        line[name.len()..]
            .split_whitespace()
            .filter_map(|v| v.trim_end_matches('%').parse().ok())
            .collect()
    };
    let (hier, mix, pi) = (row("hierarchical"), row("mixing"), row("PI + fuel map"));
    // every setting from the tuner: both model-based controllers beat the PI on the fuel map on
    // RMS and maximum error, with a mean error under 2 %
    for (name, law) in [("mixing", &mix), ("hierarchical", &hier)] {
        assert!(
            law[0] < pi[0] && law[1] < pi[1],
            "{name} {law:?} against PI {pi:?}"
        );
    }
    assert!(mix[3] < 2.0, "mean error {} %", mix[3]);
    // every logged row of the model-based loops respects the actuator limits
    let log = std::fs::read_to_string(dir.join("logs/mixing.csv")).unwrap();
    for line in log.lines().skip(1) {
        let u: f64 = line.split(',').nth(3).unwrap().parse().unwrap();
        assert!((0.5..=20.0).contains(&u), "u = {u}");
    }
    // the report's own `mmnarx control` command, run against `mmnarx plant engine` as a process,
    // re-derives the mixing row of Table 2
    let command = html
        .lines()
        .find_map(|l| l.find("mmnarx control").map(|i| l[i..].to_owned()))
        .unwrap()
        .replace("&#39;", "'")
        .replace("&amp;", "&");
    let command = command
        .split('<')
        .next()
        .unwrap()
        .replace("mmnarx ", &format!("{} ", env!("CARGO_BIN_EXE_mmnarx")));
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("{command} --json"))
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{command}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() <= 1e-3 * b.abs();
    assert!(
        rel(v["J"].as_f64().unwrap(), mix[0]),
        "J {} vs {}",
        v["J"],
        mix[0]
    );
    assert!(
        rel(v["e_max"].as_f64().unwrap(), mix[1]),
        "e_m {} vs {}",
        v["e_max"],
        mix[1]
    );
    std::fs::remove_dir_all(&dir).ok();
}
