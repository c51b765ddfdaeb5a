//! End to end: the closed loop driving an external plant process, and the log surviving its death.

use mmnarx::closed_loop::{ClosedLoopError, CsvLog, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::law::PiController;
use mmnarx::plants::PlantError;
use mmnarx::plants::protocol::ProcessPlant;

mod common;

use common::within;
#[cfg(unix)]
use common::{alive, gone_within_5_s};

/// `y(k+1) = 0.8 y(k) + 0.2 u(k)` in sh (awk only evaluates), exiting with status 3 on its
/// `die_at`-th control line (never for 0).
fn plant_script(die_at: usize) -> String {
    format!(
        r#"echo 'u_echo,y'; echo '0,0'; y=0; n=0; while read u; do n=$((n+1)); [ $n -eq {die_at} ] && exit 3; y=$(awk -v y="$y" -v u="$u" 'BEGIN {{ printf "%.17g", 0.8 * y + 0.2 * u }}'); echo "$u,$y"; done"#
    )
}

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("mmnarx-it-{name}-{}.csv", std::process::id()))
}

#[test]
fn pi_tracks_an_external_plant() {
    let mut plant = ProcessPlant::spawn(&plant_script(0)).unwrap();
    let y = plant.require(&["y"]).unwrap()[0];
    let mut pi = PiController::new(1.0, 0.3, Bounds::new(-5.0, 5.0).unwrap(), y).unwrap();
    let path = temp("track");
    let mut log = CsvLog::create(&path, &[]).unwrap();
    let summary = run(&mut plant, &mut pi, &[1.0; 60], y, &mut log).unwrap();
    plant.finish().unwrap();
    log.finish().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(text.lines().count(), 61);
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((last[2] - 1.0).abs() < 1e-3, "y(59) = {}", last[2]);
    assert_eq!(summary.nonfinite_measurements, 0);
}

#[test]
fn partial_log_is_on_disk_after_the_plant_dies() {
    let mut plant = ProcessPlant::spawn(&plant_script(6)).unwrap();
    let mut pi = PiController::new(1.0, 0.3, Bounds::new(-5.0, 5.0).unwrap(), 1).unwrap();
    let path = temp("death");
    let mut log = CsvLog::create(&path, &[]).unwrap();
    let err = run(&mut plant, &mut pi, &[1.0; 50], 1, &mut log).unwrap_err();
    match &err {
        ClosedLoopError::Plant {
            step: 5,
            source: PlantError::Died { step: 6, status },
        } => {
            assert!(status.contains('3'), "{status}")
        }
        other => panic!("{other:?}"),
    }
    drop(log);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    // Header and rows k = 0..5: the answers to the five controls that were answered, plus k = 0.
    let ks: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(ks, ["0", "1", "2", "3", "4", "5"]);
}

#[test]
fn garbage_mid_run_stops_the_loop_with_the_line() {
    let script = "echo y; echo 0; read u; echo 0.1; read u; echo 'ERR overheat'";
    let mut plant = ProcessPlant::spawn(script).unwrap();
    let mut pi = PiController::new(1.0, 0.0, Bounds::new(-1.0, 1.0).unwrap(), 0).unwrap();
    let mut log = mmnarx::closed_loop::MemoryLog::default();
    let err = run(&mut plant, &mut pi, &[1.0; 10], 0, &mut log).unwrap_err();
    assert!(
        matches!(&err, ClosedLoopError::Plant { step: 1, source: PlantError::Malformed { step: 2, line } } if line == "ERR overheat"),
        "{err:?}"
    );
    assert_eq!(log.rows().len(), 2);
}

/// A plant script whose own child outlives its answers: when the plant times out and is
/// dropped, the kill reaches the whole process group, the grandchild included (Unix).
#[cfg(unix)]
#[test]
fn a_killed_plant_leaves_no_grandchild_behind() {
    use mmnarx::plants::Plant;
    use std::time::Duration;
    let pidfile = temp("grandchild.pid");
    let _ = std::fs::remove_file(&pidfile);
    let script = format!(
        "echo y; echo 0; sh -c 'echo $$ > {}; exec sleep 60' & wait",
        pidfile.display()
    );
    let mut plant = ProcessPlant::spawn_with_timeout(&script, Duration::from_millis(300)).unwrap();
    let mut out = [0.0];
    assert!(matches!(
        plant.step(1.0, &mut out),
        Err(PlantError::Timeout { step: 1, .. })
    ));
    let pid = std::fs::read_to_string(&pidfile)
        .unwrap()
        .trim()
        .to_string();
    assert!(
        alive(&pid),
        "the grandchild {pid} should run until the plant is dropped"
    );
    drop(plant);
    assert!(gone_within_5_s(&pid), "grandchild {pid} survived the plant");
}

/// A plant script that exits leaving a program of its own running: when the plant's end is
/// noticed (its output closes; or it falls silent and is dropped), that program is killed too
/// (Linux: it is killed before the exited shell is reaped).
#[cfg(target_os = "linux")]
#[test]
fn a_plant_that_exits_leaves_no_grandchild_behind() {
    use mmnarx::plants::Plant;
    use std::time::Duration;
    // output closed by the exit (the grandchild writes elsewhere), or held open by it
    for (name, redirect, died) in [("eof", ">/dev/null", true), ("silent", "", false)] {
        let pidfile = temp(&format!("orphan-{name}.pid"));
        let _ = std::fs::remove_file(&pidfile);
        let script = format!(
            "echo y; echo 0; sh -c 'echo $$ > {}; exec sleep 60 {redirect}' & \
             while [ ! -s {} ]; do sleep 0.01; done; exit 0",
            pidfile.display(),
            pidfile.display()
        );
        let mut plant =
            ProcessPlant::spawn_with_timeout(&script, Duration::from_millis(500)).unwrap();
        let mut out = [0.0];
        let err = plant.step(1.0, &mut out).unwrap_err();
        // output held open by the grandchild: the plant falls silent, and the runner sees
        // either the timeout or, when it looks after the shell has exited, the exit
        match (&err, died) {
            (PlantError::Died { step: 1, .. }, _)
            | (PlantError::Timeout { step: 1, .. }, false) => {}
            _ => panic!("{name}: {err:?}"),
        }
        let pid = std::fs::read_to_string(&pidfile)
            .unwrap()
            .trim()
            .to_string();
        drop(plant);
        assert!(
            gone_within_5_s(&pid),
            "{name}: grandchild {pid} outlived its plant"
        );
    }
}

/// A plant command the shell cannot find (exit status 127) or run (126) says so.
#[cfg(unix)]
#[test]
fn a_plant_command_that_cannot_run_says_why() {
    for (command, why) in [
        (
            "mmnarx-no-such-plant-command 2>/dev/null",
            "did not find the command",
        ),
        ("/dev/null/x 2>/dev/null; exit 126", "not executable"),
    ] {
        match ProcessPlant::spawn(command) {
            Err(PlantError::Died { step: 0, status }) => assert!(status.contains(why), "{status}"),
            other => panic!("{command}: {other:?}"),
        }
    }
}

/// A plant that floods its output and never reads its input (`yes`) is out of step at once:
/// an error, neither a deadlock once its input pipe is full nor lines queued without limit.
#[test]
fn a_plant_that_floods_and_never_reads_is_out_of_step() {
    use mmnarx::plants::Plant;
    let err = within(5, || {
        let mut plant = ProcessPlant::spawn("echo y; echo 1; exec yes 1").unwrap();
        let mut out = [0.0];
        (0..20_000)
            .find_map(|_| plant.step(0.5, &mut out).err())
            .map(|e| e.to_string())
    });
    let err = err.expect("20 000 steps against a flooding plant");
    assert!(err.contains("before it was sent the control"), "{err}");
}

/// A line that does not end: past the protocol's limit it is an error at once (not memory
/// without bound); shorter, the timeout says a line was begun (not "sent nothing").
#[test]
fn a_line_without_its_newline_is_bounded_and_named() {
    use mmnarx::plants::Plant;
    use mmnarx::plants::protocol::MAX_LINE;
    use std::time::Duration;
    let endless = "echo y; echo 0; read u; head -c 1000000 /dev/zero | tr '\\0' 1; exec sleep 5";
    let err = within(5, move || {
        let mut plant = ProcessPlant::spawn_with_timeout(endless, Duration::from_secs(3)).unwrap();
        plant.step(0.0, &mut [0.0]).unwrap_err()
    });
    assert!(
        matches!(
            err,
            PlantError::LineTooLong {
                step: 1,
                limit: MAX_LINE
            }
        ),
        "{err:?}"
    );
    let unended = "echo y; echo 0; read u; printf 12; exec sleep 5";
    let mut plant = ProcessPlant::spawn_with_timeout(unended, Duration::from_millis(300)).unwrap();
    let err = plant.step(0.0, &mut [0.0]).unwrap_err();
    assert!(
        matches!(
            err,
            PlantError::Unterminated {
                step: 1,
                bytes: 2,
                ..
            }
        ),
        "{err:?}"
    );
}

/// The plant side reads its controls with the same bound: an endless line is an error naming
/// it, read no further than the limit.
#[test]
fn serve_bounds_an_endless_control_line() {
    use std::io::Read;
    let mut plant = mmnarx::plants::builtin("engine", 1).unwrap();
    let endless = std::io::BufReader::new(std::io::repeat(b'1'));
    let err = within(5, move || {
        mmnarx::plants::protocol::serve(plant.as_mut(), endless, std::io::sink()).unwrap_err()
    });
    assert!(
        matches!(err, PlantError::InputTooLong { line_number: 1, .. }),
        "{err:?}"
    );
    // a last line without a newline is still a line
    let mut plant = mmnarx::plants::builtin("engine", 1).unwrap();
    let mut out = Vec::new();
    mmnarx::plants::protocol::serve(plant.as_mut(), "5\n5".as_bytes().take(3), &mut out).unwrap();
    assert_eq!(String::from_utf8(out).unwrap().lines().count(), 4);
}
