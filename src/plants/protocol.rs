//! External plant processes: the line protocol a hardware-in-the-loop rig or a co-simulation
//! wrapper speaks, from both sides.
//!
//! **Protocol** (text, one line per message, `\n`-terminated, fields comma-separated):
//!
//! 1. the plant prints a header: the names of its measured signals, e.g. `afr,n,map`;
//! 2. the plant prints the measurements at `k = 0`, one value per name;
//! 3. at each step the controller writes `u(k)` (shortest round-trip decimal, Rust's `{}`), and the
//!    plant answers with the measurements at `k + 1`.
//!
//! Values are decimal numbers; `NaN`/`nan` stands for a dropped measurement (the controller copes
//! with it); infinities and anything else are malformed. The controller side is [`ProcessPlant`],
//! the plant side [`serve`].

use std::collections::HashSet;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread::sleep;
use std::time::{Duration, Instant};

use super::{Plant, PlantError};

/// How long to wait for a plant's exit status after its output closed, and for its exit after
/// its input closed in [`ProcessPlant::finish`].
const STATUS_WAIT: Duration = Duration::from_millis(500);
const EXIT_WAIT: Duration = Duration::from_secs(5);

/// How long [`ProcessPlant::spawn`] waits for each line of the plant (its header, its initial
/// values, each answer) before giving up: generous for any real-time rig, finite for a plant
/// that hangs without dying.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(30);

/// A line, truncated to 80 characters for an error message.
fn excerpt(line: &str) -> String {
    let line = line.trim_end_matches(['\n', '\r']);
    let mut out: String = line.chars().take(80).collect();
    if line.chars().nth(80).is_some() {
        out.push('…');
    }
    out
}

/// Parses one value: a finite decimal number or NaN (any case); `None` otherwise.
fn parse_value(field: &str) -> Option<f64> {
    field
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|v| !v.is_infinite())
}

/// Parses a measurement line of exactly `out.len()` values into `out`.
fn parse_line(line: &str, out: &mut [f64], step: usize) -> Result<(), PlantError> {
    let body = line.trim_end_matches(['\n', '\r']);
    let found = body.split(',').count();
    if found != out.len() {
        return Err(PlantError::FieldCount {
            step,
            expected: out.len(),
            found,
        });
    }
    for (slot, field) in out.iter_mut().zip(body.split(',')) {
        *slot = parse_value(field).ok_or_else(|| PlantError::Malformed {
            step,
            line: excerpt(line),
        })?;
    }
    Ok(())
}

/// Parses a header line into signal names: non-empty, distinct, trimmed.
fn parse_header(line: &str) -> Result<Vec<String>, PlantError> {
    let body = line.trim();
    if body.is_empty() {
        return Err(PlantError::EmptyHeader);
    }
    let mut seen = HashSet::new();
    let mut names = Vec::new();
    for (position, name) in body.split(',').map(str::trim).enumerate() {
        if name.is_empty() {
            return Err(PlantError::EmptySignalName { position });
        }
        if !seen.insert(name) {
            return Err(PlantError::DuplicateSignal {
                name: name.to_string(),
            });
        }
        names.push(name.to_string());
    }
    Ok(names)
}

/// Writes one comma-separated line of values and flushes.
fn write_values(out: &mut impl Write, values: &[f64]) -> io::Result<()> {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        write!(out, "{v}")?;
    }
    out.write_all(b"\n")?;
    out.flush()
}

/// A plant running as a separate process (`sh -c CMD`), driven over its stdin/stdout with the
/// module's line protocol; its stderr is inherited. Reading is line-based, so a plant that dies is
/// seen as end-of-file; a plant that stays alive but does not answer within the timeout
/// ([`DEFAULT_TIMEOUT`], or [`ProcessPlant::spawn_with_timeout`]) is an error, never a hang (a
/// reader thread hands the lines over).
///
/// Errors carry `step`, the sample index of the measurements being read: 0 for the header and the
/// initial values, `k + 1` for the answer to `u(k)`. Dropping a plant that has not been
/// [`finish`](ProcessPlant::finish)ed kills the process. On Unix the plant runs in a process
/// group of its own and a kill reaches the whole group, so a plant script that starts
/// programs of its own (`sh rig.sh` running `sleep`, a simulator) leaves none of them behind;
/// on Linux, neither does a plant that exits (or dies) before them: they are killed when its
/// shell is reaped. A terminal's Ctrl-C reaches mmnarx only, and the plant sees its input close
/// (end-of-file).
///
/// ```
/// use mmnarx::plants::{protocol::ProcessPlant, Plant};
/// // A plant y(k+1) = u(k) that also echoes u.
/// let script = r#"echo 'y,u'; echo '0,0'; while read u; do echo "$u,$u"; done"#;
/// let mut plant = ProcessPlant::spawn(script).unwrap();
/// assert_eq!(plant.require(&["u", "y"]).unwrap(), [1, 0]);
/// let mut out = [f64::NAN; 2];
/// plant.initial(&mut out).unwrap();
/// assert_eq!(out, [0.0, 0.0]);
/// plant.step(0.25, &mut out).unwrap();
/// assert_eq!(out, [0.25, 0.25]);
/// plant.finish().unwrap();
/// ```
#[derive(Debug)]
pub struct ProcessPlant {
    child: Child,
    stdin: Option<BufWriter<ChildStdin>>,
    lines: Receiver<io::Result<String>>,
    timeout: Duration,
    names: Vec<String>,
    initial: Vec<f64>,
    line: String,
    k: usize,
    finished: bool,
    /// The shell's exit status, once collected ([`ProcessPlant::try_wait`]).
    exited: Option<ExitStatus>,
}

impl ProcessPlant {
    /// Starts `sh -c command`, reads its header and its measurements at `k = 0`.
    ///
    /// ```
    /// use mmnarx::plants::{protocol::ProcessPlant, PlantError};
    /// let err = ProcessPlant::spawn("echo 'y,y'").unwrap_err();
    /// assert!(matches!(err, PlantError::DuplicateSignal { .. }));
    /// ```
    pub fn spawn(command: &str) -> Result<Self, PlantError> {
        Self::spawn_with_timeout(command, DEFAULT_TIMEOUT)
    }

    /// [`ProcessPlant::spawn`] waiting at most `timeout` for each line of the plant.
    ///
    /// ```
    /// use std::time::Duration;
    /// use mmnarx::plants::{protocol::ProcessPlant, PlantError};
    /// // alive, but silent after its header
    /// let err = ProcessPlant::spawn_with_timeout("echo y; exec sleep 5", Duration::from_millis(100))
    ///     .unwrap_err();
    /// assert!(matches!(err, PlantError::Timeout { step: 0, .. }), "{err}");
    /// ```
    pub fn spawn_with_timeout(command: &str, timeout: Duration) -> Result<Self, PlantError> {
        let mut shell = Command::new("sh");
        shell
            .arg("-c")
            .arg(command)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut shell, 0);
        let mut child = shell.spawn().map_err(|source| PlantError::Spawn {
            command: command.to_string(),
            source,
        })?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            // Unreachable with piped stdio; reported rather than assumed.
            kill(&mut child);
            let _ = child.wait();
            return Err(PlantError::Spawn {
                command: command.to_string(),
                source: io::Error::other("no pipes to the child"),
            });
        };
        let mut plant = ProcessPlant {
            child,
            stdin: Some(BufWriter::new(stdin)),
            lines: line_reader(stdout),
            timeout,
            names: Vec::new(),
            initial: Vec::new(),
            line: String::new(),
            k: 0,
            finished: false,
            exited: None,
        };
        plant.read_line(0)?;
        plant.names = parse_header(&plant.line)?;
        plant.initial = vec![0.0; plant.names.len()];
        plant.read_line(0)?;
        parse_line(&plant.line, &mut plant.initial, 0)?;
        Ok(plant)
    }

    /// Positions of the named signals in the measurement slices, in the order asked; errors
    /// naming every missing signal and listing those present.
    ///
    /// ```
    /// use mmnarx::plants::{protocol::ProcessPlant, PlantError};
    /// let plant = ProcessPlant::spawn("echo 'afr,n'; echo '14.7,800'").unwrap();
    /// match plant.require(&["afr", "map", "t"]).unwrap_err() {
    ///     PlantError::MissingSignals { missing, present } => {
    ///         assert_eq!(missing, ["map", "t"]);
    ///         assert_eq!(present, ["afr", "n"]);
    ///     }
    ///     other => panic!("{other}"),
    /// }
    /// ```
    pub fn require(&self, names: &[&str]) -> Result<Vec<usize>, PlantError> {
        let positions: Vec<Option<usize>> = names
            .iter()
            .map(|wanted| self.names.iter().position(|n| n == wanted))
            .collect();
        let missing: Vec<String> = names
            .iter()
            .zip(&positions)
            .filter(|(_, p)| p.is_none())
            .map(|(n, _)| n.to_string())
            .collect();
        if missing.is_empty() {
            Ok(positions.into_iter().flatten().collect())
        } else {
            Err(PlantError::MissingSignals {
                missing,
                present: self.names.clone(),
            })
        }
    }

    /// Closes the plant's input and waits for it to exit (up to 5 s, then kills it); an exit
    /// status other than success is an error.
    ///
    /// ```
    /// use mmnarx::plants::{protocol::ProcessPlant, PlantError};
    /// let plant = ProcessPlant::spawn("echo y; echo 0; cat > /dev/null; exit 4").unwrap();
    /// assert!(matches!(plant.finish(), Err(PlantError::ExitStatus { .. })));
    /// ```
    pub fn finish(mut self) -> Result<(), PlantError> {
        drop(self.stdin.take());
        self.finished = true;
        let deadline = Instant::now() + EXIT_WAIT;
        loop {
            match self.try_wait() {
                Ok(Some(status)) if status.success() => return Ok(()),
                Ok(Some(status)) => {
                    return Err(PlantError::ExitStatus {
                        status: status.to_string(),
                    });
                }
                Ok(None) if Instant::now() < deadline => sleep(Duration::from_millis(5)),
                Ok(None) => {
                    kill(&mut self.child);
                    let _ = self.child.wait();
                    return Err(PlantError::ExitStatus {
                        status: format!(
                            "did not exit within {EXIT_WAIT:?} of its input closing; killed"
                        ),
                    });
                }
                Err(source) => {
                    return Err(PlantError::Io {
                        step: self.k,
                        source,
                    });
                }
            }
        }
    }

    /// The exit status of a plant whose pipes closed, if it exits within a short wait.
    fn status(&mut self) -> String {
        let deadline = Instant::now() + STATUS_WAIT;
        loop {
            match self.try_wait() {
                // the plant runs under `sh -c`: 126/127 are the shell's own codes
                Ok(Some(status)) => {
                    return match status.code() {
                        Some(127) => format!("{status}: the shell did not find the command"),
                        Some(126) => format!("{status}: the command is not executable"),
                        _ => status.to_string(),
                    };
                }
                Ok(None) if Instant::now() < deadline => sleep(Duration::from_millis(5)),
                Ok(None) => return "still running, exit status unknown".to_string(),
                Err(e) => return format!("exit status unknown: {e}"),
            }
        }
    }

    /// Reads one line into `self.line`; end-of-file means the plant died or closed its output, no
    /// line within the timeout a plant that hangs.
    fn read_line(&mut self, step: usize) -> Result<(), PlantError> {
        match self.lines.recv_timeout(self.timeout) {
            Ok(Ok(line)) => {
                self.line = line;
                Ok(())
            }
            Ok(Err(source)) => Err(PlantError::Io { step, source }),
            Err(RecvTimeoutError::Disconnected) => Err(PlantError::Died {
                step,
                status: self.status(),
            }),
            Err(RecvTimeoutError::Timeout) => Err(PlantError::Timeout {
                step,
                waited: self.timeout,
            }),
        }
    }
}

/// A thread that reads `stdout` line by line and sends each line (or the read error) until
/// end-of-file, then hangs up; it ends when the plant's output closes (the plant exits or is
/// killed).
fn line_reader(stdout: ChildStdout) -> Receiver<io::Result<String>> {
    let (send, receive) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        loop {
            let mut line = String::new();
            match reader.read_line(&mut line) {
                Ok(0) => return,
                Ok(_) => {
                    if send.send(Ok(line)).is_err() {
                        return; // the plant handle is gone
                    }
                }
                Err(e) => {
                    let _ = send.send(Err(e));
                    return;
                }
            }
        }
    });
    receive
}

impl Plant for ProcessPlant {
    fn signal_names(&self) -> &[String] {
        &self.names
    }

    fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
        for (o, v) in out.iter_mut().zip(&self.initial) {
            *o = *v;
        }
        Ok(())
    }

    fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
        let step = self.k + 1;
        let written = match self.stdin.as_mut() {
            Some(stdin) => writeln!(stdin, "{u}").and_then(|()| stdin.flush()),
            None => Err(io::Error::from(io::ErrorKind::BrokenPipe)),
        };
        match written {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::BrokenPipe => {
                return Err(PlantError::Died {
                    step,
                    status: self.status(),
                });
            }
            Err(source) => return Err(PlantError::Io { step, source }),
        }
        self.read_line(step)?;
        parse_line(&self.line, out, step)?;
        self.k = step;
        Ok(())
    }
}

impl Drop for ProcessPlant {
    fn drop(&mut self) {
        if !self.finished {
            drop(self.stdin.take());
            // running or exited, the shell's process group still exists until it is reaped
            if self.exited.is_none() {
                kill(&mut self.child);
            }
            let _ = self.child.wait();
        }
    }
}

impl ProcessPlant {
    /// The shell's exit status if it has exited. Before the shell is reaped, what is left of its
    /// process group (a program the plant script started and left running) is killed (Linux):
    /// until then the exited shell holds the group's id, so the kill reaches no one else.
    fn try_wait(&mut self) -> io::Result<Option<ExitStatus>> {
        if self.exited.is_none() {
            #[cfg(target_os = "linux")]
            if shell_exited(&self.child) {
                kill(&mut self.child);
            }
            self.exited = self.child.try_wait()?;
        }
        Ok(self.exited)
    }
}

/// Whether the plant's shell has exited, without reaping it (`waitid` with `WNOWAIT`).
#[cfg(target_os = "linux")]
fn shell_exited(child: &Child) -> bool {
    let pid: libc::id_t = child.id();
    // SAFETY: an all-zero siginfo_t is a valid value (plain integers); waitid writes into the
    // one it is given and reads nothing else of ours.
    unsafe {
        let mut info: libc::siginfo_t = std::mem::zeroed();
        let options = libc::WEXITED | libc::WNOHANG | libc::WNOWAIT;
        libc::waitid(libc::P_PID, pid, &mut info, options) == 0 && info.si_pid() != 0
    }
}

/// Kills the plant: on Unix its whole process group (the plant's `sh` leads it, see
/// [`ProcessPlant`]), elsewhere the process.
fn kill(child: &mut Child) {
    #[cfg(unix)]
    if let Ok(group) = libc::pid_t::try_from(child.id()) {
        // SAFETY: kill(2) takes plain integers and touches no memory of ours; −group names the
        // process group the plant was spawned into, which only the plant's processes belong to.
        unsafe {
            libc::kill(-group, libc::SIGKILL);
        }
    }
    let _ = child.kill();
}

/// The plant side of the protocol: prints `plant`'s header and its values at `k = 0` on `output`,
/// then for each control line read from `input` steps the plant and prints the new values,
/// flushing after every line. Stops cleanly at end-of-file on `input`. A control line that is not
/// one finite number is an error naming its line number (from 1).
///
/// ```
/// use mmnarx::plants::{protocol::serve, Plant, PlantError};
/// /// y(k+1) = 0.5 u(k)
/// struct Half { names: Vec<String> }
/// impl Plant for Half {
///     fn signal_names(&self) -> &[String] { &self.names }
///     fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> { out[0] = 0.0; Ok(()) }
///     fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
///         out[0] = 0.5 * u;
///         Ok(())
///     }
/// }
/// let mut out = Vec::new();
/// serve(&mut Half { names: vec!["y".into()] }, &b"1\n0.3\n"[..], &mut out).unwrap();
/// assert_eq!(String::from_utf8(out).unwrap(), "y\n0\n0.5\n0.15\n");
/// ```
pub fn serve(
    plant: &mut dyn Plant,
    mut input: impl BufRead,
    mut output: impl Write,
) -> Result<(), PlantError> {
    let io_error = |step| move |source| PlantError::Io { step, source };
    output
        .write_all(plant.signal_names().join(",").as_bytes())
        .and_then(|()| output.write_all(b"\n"))
        .map_err(io_error(0))?;
    let mut values = vec![0.0; plant.signal_names().len()];
    plant.initial(&mut values)?;
    write_values(&mut output, &values).map_err(io_error(0))?;
    let mut line = String::new();
    let mut line_number = 0;
    loop {
        line.clear();
        if input
            .read_line(&mut line)
            .map_err(io_error(line_number + 1))?
            == 0
        {
            return Ok(());
        }
        line_number += 1;
        let u = line
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|u| u.is_finite())
            .ok_or_else(|| PlantError::MalformedInput {
                line_number,
                line: excerpt(&line),
            })?;
        plant.step(u, &mut values)?;
        write_values(&mut output, &values).map_err(io_error(line_number))?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shell plant `y(k+1) = 0.5 y(k) + u(k)` measuring `y,u`, exiting with status 3 on its
    /// `die_at`-th control line. (awk only evaluates: mawk block-buffers a piped stdin.)
    fn sh_plant(die_at: usize) -> String {
        format!(
            r#"echo 'y,u'; echo '0,0'; y=0; n=0; while read u; do n=$((n+1)); [ $n -eq {die_at} ] && exit 3; y=$(awk -v y="$y" -v u="$u" 'BEGIN {{ print 0.5 * y + u }}'); echo "$y,$u"; done"#
        )
    }

    #[test]
    fn talks_to_a_linear_plant_process() {
        let mut plant = ProcessPlant::spawn(&sh_plant(0)).unwrap();
        assert_eq!(plant.signal_names(), ["y", "u"]);
        let mut out = [f64::NAN; 2];
        plant.initial(&mut out).unwrap();
        assert_eq!(out, [0.0, 0.0]);
        plant.step(1.0, &mut out).unwrap();
        assert_eq!(out, [1.0, 1.0]);
        plant.step(0.5, &mut out).unwrap();
        assert_eq!(out, [1.0, 0.5]);
        plant.finish().unwrap();
    }

    #[test]
    fn garbage_is_malformed_with_its_step_and_line() {
        let mut plant =
            ProcessPlant::spawn("echo y; echo 0; read u; echo 1; read u; echo 'hello world'")
                .unwrap();
        let mut out = [0.0];
        plant.step(1.0, &mut out).unwrap();
        let err = plant.step(1.0, &mut out).unwrap_err();
        assert!(
            matches!(&err, PlantError::Malformed { step: 2, line } if line == "hello world"),
            "{err}"
        );
        let err = ProcessPlant::spawn("echo y; echo inf").unwrap_err();
        assert!(matches!(err, PlantError::Malformed { step: 0, .. }));
        let long = "x".repeat(200);
        let err = ProcessPlant::spawn(&format!("echo y; echo {long}")).unwrap_err();
        assert!(matches!(&err, PlantError::Malformed { line, .. } if line.chars().count() == 81));
    }

    #[test]
    fn nan_is_a_dropped_measurement() {
        let mut plant =
            ProcessPlant::spawn("echo 'a,b'; echo 'NaN, 2'; read u; echo 'nan,3e-1'").unwrap();
        let mut out = [0.0; 2];
        plant.initial(&mut out).unwrap();
        assert!(out[0].is_nan() && out[1] == 2.0);
        plant.step(0.0, &mut out).unwrap();
        assert!(out[0].is_nan() && out[1] == 0.3);
    }

    #[test]
    fn death_mid_run_names_the_step_and_the_exit_status() {
        let mut plant = ProcessPlant::spawn(&sh_plant(3)).unwrap();
        let mut out = [0.0; 2];
        plant.step(1.0, &mut out).unwrap();
        plant.step(1.0, &mut out).unwrap();
        let err = plant.step(1.0, &mut out).unwrap_err();
        match &err {
            PlantError::Died { step: 3, status } => assert!(status.contains('3'), "{status}"),
            other => panic!("{other}"),
        }
        // Writing to a plant that is gone is also a death, not a hang.
        assert!(matches!(
            plant.step(1.0, &mut out),
            Err(PlantError::Died { step: 3, .. })
        ));
        // A command that is not found dies before its header.
        let err = ProcessPlant::spawn("mmnarx-no-such-plant-command 2>/dev/null").unwrap_err();
        assert!(
            matches!(&err, PlantError::Died { step: 0, status } if status.contains("127")),
            "{err}"
        );
    }

    #[test]
    fn a_plant_that_hangs_is_a_timeout_naming_the_step() {
        // answers two controls, then stays alive without answering
        let script = "echo y; echo 0; read u; echo 1; read u; echo 2; read u; exec sleep 5";
        let mut plant =
            ProcessPlant::spawn_with_timeout(script, Duration::from_millis(200)).unwrap();
        let mut out = [0.0];
        plant.step(0.0, &mut out).unwrap();
        plant.step(0.0, &mut out).unwrap();
        assert_eq!(out, [2.0]);
        match plant.step(0.0, &mut out) {
            Err(PlantError::Timeout { step: 3, waited }) => {
                assert_eq!(waited, Duration::from_millis(200));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_headers_and_field_counts() {
        assert!(matches!(
            ProcessPlant::spawn("echo ''"),
            Err(PlantError::EmptyHeader)
        ));
        assert!(matches!(
            ProcessPlant::spawn("echo 'a,,b'"),
            Err(PlantError::EmptySignalName { position: 1 })
        ));
        assert!(
            matches!(ProcessPlant::spawn("echo 'a, b,a'"), Err(PlantError::DuplicateSignal { name }) if name == "a")
        );
        assert!(matches!(
            ProcessPlant::spawn("echo 'a,b'; echo 1"),
            Err(PlantError::FieldCount {
                step: 0,
                expected: 2,
                found: 1
            })
        ));
        let mut plant = ProcessPlant::spawn("echo 'a,b'; echo 1,2; read u; echo 1,2,3").unwrap();
        let mut out = [0.0; 2];
        assert!(matches!(
            plant.step(0.0, &mut out),
            Err(PlantError::FieldCount {
                step: 1,
                expected: 2,
                found: 3
            })
        ));
        assert!(matches!(
            ProcessPlant::spawn("true"),
            Err(PlantError::Died { step: 0, .. })
        ));
    }

    #[test]
    fn controls_are_sent_in_round_trip_decimal() {
        // The plant echoes the control line verbatim as its measurement.
        let mut plant =
            ProcessPlant::spawn("echo u; echo 0; while read u; do echo \"$u\"; done").unwrap();
        let mut out = [0.0];
        for u in [0.1, -1.0 / 3.0, 1e-300, 123456.789] {
            plant.step(u, &mut out).unwrap();
            assert_eq!(out[0].to_bits(), u.to_bits());
        }
        plant.finish().unwrap();
    }

    /// y(k+1) = 0.5 y(k) + u(k), measuring [y, u].
    fn linear() -> crate::plants::test_plant::Linear {
        crate::plants::test_plant::Linear::new(0.5, 1.0)
    }

    #[test]
    fn serve_prints_the_protocol() {
        let mut out = Vec::new();
        serve(&mut linear(), &b"1\n 0.5 \n-2\n"[..], &mut out).unwrap();
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "y,u\n0,0\n1,1\n1,0.5\n-1.5,-2\n"
        );
    }

    #[test]
    fn serve_names_the_malformed_line() {
        let mut out = Vec::new();
        let err = serve(&mut linear(), &b"1\nNaN\n"[..], &mut out).unwrap_err();
        assert!(
            matches!(&err, PlantError::MalformedInput { line_number: 2, line } if line == "NaN"),
            "{err}"
        );
        let err = serve(&mut linear(), &b"1\nabc\n"[..], &mut Vec::new()).unwrap_err();
        assert!(matches!(
            err,
            PlantError::MalformedInput { line_number: 2, .. }
        ));
        // What was answered before the bad line is out.
        assert_eq!(String::from_utf8(out).unwrap(), "y,u\n0,0\n1,1\n");
    }

    #[test]
    fn serve_output_drives_a_process_plant() {
        // Round trip: serve's transcript is replayed by a process and read back by ProcessPlant.
        let mut transcript = Vec::new();
        serve(&mut linear(), &b"1\n0.25\n"[..], &mut transcript).unwrap();
        let text = String::from_utf8(transcript).unwrap();
        let mut lines = text.lines();
        let (header, first) = (lines.next().unwrap(), lines.next().unwrap());
        let answers: Vec<&str> = lines.collect();
        let script = format!(
            "echo '{header}'; echo '{first}'; read u; echo '{}'; read u; echo '{}'",
            answers[0], answers[1]
        );
        let mut plant = ProcessPlant::spawn(&script).unwrap();
        let mut direct = linear();
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        plant.initial(&mut a).unwrap();
        direct.initial(&mut b).unwrap();
        assert_eq!(a, b);
        for u in [1.0, 0.25] {
            plant.step(u, &mut a).unwrap();
            direct.step(u, &mut b).unwrap();
            assert_eq!(a, b);
        }
        plant.finish().unwrap();
    }
}
