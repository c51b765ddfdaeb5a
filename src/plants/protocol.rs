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
//! with it); infinities and anything else are malformed. A line is at most [`MAX_LINE`] bytes
//! (its newline excluded) on either side; a longer one is an error, so neither side's memory
//! depends on what the other sends. The controller side is [`ProcessPlant`], the plant side
//! [`serve`].

use std::collections::HashSet;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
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

/// The longest protocol line, in bytes without its newline, that either side accepts: room for
/// thousands of signals, and a bound on the memory a misbehaving peer can make the other use.
pub const MAX_LINE: usize = 64 * 1024;

/// Lines of the plant read ahead and held for the controller; beyond them the reader stops
/// reading, so a plant that floods its output is held up by the pipe, not buffered.
const QUEUED_LINES: usize = 4;

/// The longest wait between two looks at whether a termination signal arrived
/// ([`end_plants_on_signals`]).
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// A line, truncated to 80 characters for an error message.
fn excerpt(line: &str) -> String {
    crate::text::excerpt(line.trim_end_matches(['\n', '\r']))
}

/// Parses one value: a finite decimal number or NaN (any case); `None` otherwise.
fn parse_value(field: &str) -> Option<f64> {
    field
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|v| !v.is_infinite())
}

/// Parses a measurement line of exactly `out.len()` values (finite numbers or NaN) into `out`;
/// `step` is the sample index the errors name.
///
/// ```
/// use mmnarx::plants::{protocol::parse_measurements, PlantError};
/// let mut out = [0.0; 2];
/// parse_measurements("14.7, nan\n", &mut out, 3)?;
/// assert!(out[0] == 14.7 && out[1].is_nan());
/// let err = parse_measurements("1,inf", &mut out, 3).unwrap_err();
/// assert!(matches!(err, PlantError::Malformed { step: 3, .. }));
/// # Ok::<(), PlantError>(())
/// ```
pub fn parse_measurements(line: &str, out: &mut [f64], step: usize) -> Result<(), PlantError> {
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
///
/// ```
/// use mmnarx::plants::{protocol::parse_header, PlantError};
/// assert_eq!(parse_header("afr, n,map\n")?, ["afr", "n", "map"]);
/// assert!(matches!(parse_header("a,a"), Err(PlantError::DuplicateSignal { .. })));
/// # Ok::<(), PlantError>(())
/// ```
pub fn parse_header(line: &str) -> Result<Vec<String>, PlantError> {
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

/// What [`read_line`] found.
#[derive(Debug, PartialEq)]
enum LineRead {
    /// A line (its newline, if any, included): the last one of the input may lack it.
    Line,
    /// End of input before any byte.
    End,
    /// More than [`MAX_LINE`] bytes without a newline; they are consumed, the rest is not.
    TooLong,
}

/// Reads one line into `buf` (cleared first), holding at most [`MAX_LINE`] bytes plus the
/// newline whatever the input; `pending` is told the length of a line read so far without its
/// end (0 once it ends).
fn read_line(
    input: &mut impl BufRead,
    buf: &mut Vec<u8>,
    pending: &AtomicUsize,
) -> io::Result<LineRead> {
    buf.clear();
    loop {
        let chunk = match input.fill_buf() {
            Ok(chunk) => chunk,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            pending.store(0, Ordering::Relaxed);
            return Ok(if buf.is_empty() {
                LineRead::End
            } else {
                LineRead::Line
            });
        }
        let (take, ends) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (i + 1, true),
            None => (chunk.len(), false),
        };
        let content = buf.len() + take - usize::from(ends);
        if content > MAX_LINE {
            let room = MAX_LINE + 1 - buf.len();
            input.consume(room.min(take));
            pending.store(0, Ordering::Relaxed);
            return Ok(LineRead::TooLong);
        }
        buf.extend_from_slice(&chunk[..take]);
        input.consume(take);
        if ends {
            pending.store(0, Ordering::Relaxed);
            return Ok(LineRead::Line);
        }
        pending.store(buf.len(), Ordering::Relaxed);
    }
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

/// What the reader thread hands over.
#[derive(Debug)]
enum Received {
    /// A line of text.
    Line(String),
    /// A line that is not UTF-8.
    NotText(Vec<u8>),
    /// A line longer than [`MAX_LINE`].
    TooLong,
    /// Reading failed.
    Failed(io::Error),
}

/// What a wait on one of the plant's threads found.
enum Waited<T> {
    /// What the thread sent.
    Got(T),
    /// The thread is gone: the plant closed its end.
    Gone,
    /// Nothing by the deadline.
    TimedOut,
}

/// A plant running as a separate process (`sh -c CMD`), driven over its stdin/stdout with the
/// module's line protocol; its stderr is inherited. A reader thread reads the plant's lines
/// (a few ahead at most, each at most [`MAX_LINE`] bytes) and a writer thread delivers the
/// controls, so neither a plant that hangs nor one that stops reading its input blocks the
/// controller: each step's control must be taken and answered within the timeout
/// ([`DEFAULT_TIMEOUT`], or [`ProcessPlant::spawn_with_timeout`]). A plant that dies is seen
/// as end-of-file; one that sends a line before it was sent a control is out of step, an error.
///
/// Errors carry `step`, the sample index of the measurements being read: 0 for the header and the
/// initial values, `k + 1` for the answer to `u(k)`. Dropping a plant that has not been
/// [`finish`](ProcessPlant::finish)ed kills the process. On Unix the plant runs in a process
/// group of its own and a kill reaches the whole group, so a plant script that starts
/// programs of its own (`sh rig.sh` running `sleep`, a simulator) leaves none of them behind;
/// on Linux, neither does a plant that exits (or dies) before them: they are killed when its
/// shell is reaped. A terminal's Ctrl-C reaches mmnarx only; with [`end_plants_on_signals`] it
/// (or a `kill`) ends the plant's group too.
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
    /// The controls for the writer thread; dropping it closes the plant's input.
    controls: Option<SyncSender<String>>,
    /// The writer thread's outcome for each control.
    written: Receiver<io::Result<()>>,
    lines: Receiver<Received>,
    /// Bytes of a line the plant has begun but not ended.
    pending: Arc<AtomicUsize>,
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

    /// [`ProcessPlant::spawn`] waiting at most `timeout` for each line of the plant (a timeout
    /// too long to represent as a deadline waits for good).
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
        signals::register(child.id());
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            // Unreachable with piped stdio; reported rather than assumed.
            kill(&mut child);
            signals::unregister(child.id());
            let _ = child.wait();
            return Err(PlantError::Spawn {
                command: command.to_string(),
                source: io::Error::other("no pipes to the child"),
            });
        };
        let pending = Arc::new(AtomicUsize::new(0));
        let (controls, written) = line_writer(stdin);
        let mut plant = ProcessPlant {
            child,
            controls: Some(controls),
            written,
            lines: line_reader(stdout, Arc::clone(&pending)),
            pending,
            timeout,
            names: Vec::new(),
            initial: Vec::new(),
            line: String::new(),
            k: 0,
            finished: false,
            exited: None,
        };
        let deadline = plant.deadline();
        plant.read_answer(0, deadline)?;
        plant.names = parse_header(&plant.line)?;
        plant.initial = vec![0.0; plant.names.len()];
        let deadline = plant.deadline();
        plant.read_answer(0, deadline)?;
        parse_measurements(&plant.line, &mut plant.initial, 0)?;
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
        drop(self.controls.take());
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
                    self.kill_and_reap();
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

    /// When the current wait ends: the timeout from now (`None`: never, for a timeout beyond
    /// what a deadline can hold).
    fn deadline(&self) -> Option<Instant> {
        Instant::now().checked_add(self.timeout)
    }

    /// Waits on `wait` (a channel's `recv_timeout`) until `deadline`, in slices short enough to
    /// notice a termination signal ([`end_plants_on_signals`]).
    fn wait_for<T>(
        deadline: Option<Instant>,
        step: usize,
        mut wait: impl FnMut(Duration) -> Result<T, RecvTimeoutError>,
    ) -> Result<Waited<T>, PlantError> {
        let interrupted = || match interrupting_signal() {
            Some(signal) => Err(PlantError::Interrupted { step, signal }),
            None => Ok(()),
        };
        loop {
            interrupted()?;
            let slice = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => left.min(SIGNAL_POLL),
                    _ => return Ok(Waited::TimedOut),
                },
                None => SIGNAL_POLL,
            };
            match wait(slice) {
                Ok(v) => return Ok(Waited::Got(v)),
                Err(RecvTimeoutError::Disconnected) => {
                    // a plant ended by the signal handler closes its pipes
                    interrupted()?;
                    return Ok(Waited::Gone);
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// Reads one line into `self.line` by `deadline`; end-of-file means the plant died or closed
    /// its output, no line by then a plant that hangs (or that is stuck inside a line).
    fn read_answer(&mut self, step: usize, deadline: Option<Instant>) -> Result<(), PlantError> {
        let lines = &self.lines;
        match Self::wait_for(deadline, step, |d| lines.recv_timeout(d))? {
            Waited::Got(received) => self.take_line(step, received),
            Waited::Gone => Err(PlantError::Died {
                step,
                status: self.status(),
            }),
            Waited::TimedOut => match self.pending.load(Ordering::Relaxed) {
                0 => Err(PlantError::Timeout {
                    step,
                    waited: self.timeout,
                }),
                bytes => Err(PlantError::Unterminated {
                    step,
                    waited: self.timeout,
                    bytes,
                }),
            },
        }
    }

    /// Stores a line handed over by the reader thread in `self.line`, or names what was wrong.
    fn take_line(&mut self, step: usize, received: Received) -> Result<(), PlantError> {
        match received {
            Received::Line(line) => {
                self.line = line;
                Ok(())
            }
            Received::NotText(bytes) => Err(PlantError::Malformed {
                step,
                line: excerpt(&String::from_utf8_lossy(&bytes)),
            }),
            Received::TooLong => Err(PlantError::LineTooLong {
                step,
                limit: MAX_LINE,
            }),
            Received::Failed(source) => Err(PlantError::Io { step, source }),
        }
    }

    /// Hands `u` to the writer thread and waits, until `deadline`, for the plant to take it.
    fn send(&mut self, u: f64, step: usize, deadline: Option<Instant>) -> Result<(), PlantError> {
        let sent = match &self.controls {
            Some(controls) => controls.try_send(format!("{u}\n")),
            None => Err(TrySendError::Disconnected(String::new())),
        };
        let written = match sent {
            Ok(()) => {
                let written = &self.written;
                Self::wait_for(deadline, step, |d| written.recv_timeout(d))?
            }
            // the writer still holds an earlier control
            Err(TrySendError::Full(_)) => Waited::TimedOut,
            Err(TrySendError::Disconnected(_)) => Waited::Gone,
        };
        match written {
            Waited::Got(Ok(())) => Ok(()),
            Waited::Got(Err(e)) if e.kind() != io::ErrorKind::BrokenPipe => {
                Err(PlantError::Io { step, source: e })
            }
            // a broken pipe, or a writer gone after one
            Waited::Got(Err(_)) | Waited::Gone => Err(PlantError::Died {
                step,
                status: self.status(),
            }),
            Waited::TimedOut => Err(PlantError::NotReading {
                step,
                waited: self.timeout,
            }),
        }
    }

    /// Kills the plant's group, forgets it for [`end_plants_on_signals`], and reaps the shell.
    fn kill_and_reap(&mut self) {
        kill(&mut self.child);
        signals::unregister(self.child.id());
        let _ = self.child.wait();
    }
}

/// A thread that reads `stdout` line by line (each at most [`MAX_LINE`] bytes) and sends each
/// line (or what was wrong with it), holding at most [`QUEUED_LINES`] unread; it ends at
/// end-of-file, after anything but a line of text, or when the plant handle is gone.
fn line_reader(stdout: ChildStdout, pending: Arc<AtomicUsize>) -> Receiver<Received> {
    let (send, receive) = mpsc::sync_channel(QUEUED_LINES);
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        let mut buf = Vec::new();
        loop {
            let line = match read_line(&mut reader, &mut buf, &pending) {
                Ok(LineRead::End) => return,
                Ok(LineRead::Line) => match String::from_utf8(std::mem::take(&mut buf)) {
                    Ok(text) => Received::Line(text),
                    Err(e) => Received::NotText(e.into_bytes()),
                },
                Ok(LineRead::TooLong) => Received::TooLong,
                Err(e) => Received::Failed(e),
            };
            let last = !matches!(line, Received::Line(_));
            if send.send(line).is_err() || last {
                return;
            }
        }
    });
    receive
}

/// A thread that writes each control handed to it to the plant's `stdin` and flushes, answering
/// with the outcome; it ends, closing the plant's input, when the sender is dropped or a write
/// fails.
fn line_writer(stdin: ChildStdin) -> (SyncSender<String>, Receiver<io::Result<()>>) {
    let (send, controls) = mpsc::sync_channel::<String>(1);
    let (outcome, written) = mpsc::sync_channel(1);
    std::thread::spawn(move || {
        let mut stdin = BufWriter::new(stdin);
        for line in controls {
            let result = stdin
                .write_all(line.as_bytes())
                .and_then(|()| stdin.flush());
            let failed = result.is_err();
            if outcome.send(result).is_err() || failed {
                return;
            }
        }
    });
    (send, written)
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
        // a line before the control was sent: the plant talks out of step (or floods)
        match self.lines.try_recv() {
            Ok(Received::Failed(source)) => return Err(PlantError::Io { step, source }),
            Ok(_) => return Err(PlantError::Unsolicited { step }),
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => {}
        }
        let deadline = self.deadline();
        self.send(u, step, deadline)?;
        self.read_answer(step, deadline)?;
        parse_measurements(&self.line, out, step)?;
        self.k = step;
        Ok(())
    }
}

impl Drop for ProcessPlant {
    fn drop(&mut self) {
        if !self.finished {
            drop(self.controls.take());
            // running or exited, the shell's process group still exists until it is reaped
            if self.exited.is_none() {
                self.kill_and_reap();
            } else {
                let _ = self.child.wait();
            }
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
                signals::unregister(self.child.id());
            }
            self.exited = self.child.try_wait()?;
            if self.exited.is_some() {
                signals::unregister(self.child.id());
            }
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

/// Makes SIGINT, SIGTERM and SIGHUP end every running [`ProcessPlant`]'s process group before
/// they end this process: with plants running, the signal kills their groups and each plant's
/// pending or next step fails with [`PlantError::Interrupted`], so the caller stops as on any
/// plant error (a second signal then ends the process at once); with none, the signal ends the
/// process as it would have. Installs the handlers once; does nothing off Unix.
///
/// ```
/// use mmnarx::plants::protocol::{end_plants_on_signals, interrupting_signal};
/// end_plants_on_signals();
/// assert_eq!(interrupting_signal(), None);
/// ```
pub fn end_plants_on_signals() {
    signals::install();
}

/// The signal that [`end_plants_on_signals`] caught, if one came (its number, e.g. 15 for
/// SIGTERM).
///
/// ```
/// assert_eq!(mmnarx::plants::protocol::interrupting_signal(), None);
/// ```
pub fn interrupting_signal() -> Option<i32> {
    signals::caught()
}

/// The termination-signal handler and the process groups it ends. Everything the handler
/// touches is a lock-free atomic, and it calls only `kill`, `signal` and `raise`
/// (async-signal-safe).
#[cfg(unix)]
mod signals {
    use std::sync::Once;
    use std::sync::atomic::{AtomicI32, Ordering};

    /// Process groups of running plants (0: a free slot). A plant started when every slot is
    /// taken is not ended by a signal (it is still killed when its handle drops).
    static GROUPS: [AtomicI32; 64] = [const { AtomicI32::new(0) }; 64];
    /// The signal caught while plants ran (0: none).
    static CAUGHT: AtomicI32 = AtomicI32::new(0);
    static INSTALL: Once = Once::new();

    /// Remembers the process group `pid` leads.
    pub(super) fn register(pid: u32) {
        if let Ok(group) = i32::try_from(pid) {
            let _ = GROUPS.iter().find(|slot| {
                slot.compare_exchange(0, group, Ordering::SeqCst, Ordering::SeqCst)
                    .is_ok()
            });
        }
    }

    /// Forgets the process group `pid` leads (before the shell is reaped, so that the id is not
    /// reused by the time a signal comes).
    pub(super) fn unregister(pid: u32) {
        if let Ok(group) = i32::try_from(pid) {
            for slot in &GROUPS {
                let _ = slot.compare_exchange(group, 0, Ordering::SeqCst, Ordering::SeqCst);
            }
        }
    }

    pub(super) fn caught() -> Option<i32> {
        match CAUGHT.load(Ordering::SeqCst) {
            0 => None,
            signal => Some(signal),
        }
    }

    extern "C" fn on_signal(signal: libc::c_int) {
        if GROUPS.iter().any(|slot| slot.load(Ordering::SeqCst) > 0) {
            // said before the kills, so that a plant seen dying is seen as interrupted
            CAUGHT.store(signal, Ordering::SeqCst);
            for slot in &GROUPS {
                let group = slot.load(Ordering::SeqCst);
                if group > 0 {
                    // SAFETY: kill(2) is async-signal-safe and takes plain integers.
                    unsafe {
                        libc::kill(-group, libc::SIGKILL);
                    }
                }
            }
        } else {
            // SAFETY: signal(2) and raise(3) are async-signal-safe; the default action ends the
            // process once this handler returns (the signal is blocked until then).
            unsafe {
                libc::signal(signal, libc::SIG_DFL);
                libc::raise(signal);
            }
        }
    }

    pub(super) fn install() {
        INSTALL.call_once(|| {
            for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                // SAFETY: an all-zero sigaction is valid (empty mask, no flags); the handler is
                // an `extern "C" fn(c_int)` that only does async-signal-safe work. SA_RESETHAND
                // restores the default action, so a second signal ends the process at once.
                unsafe {
                    let mut action: libc::sigaction = std::mem::zeroed();
                    action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
                    action.sa_flags = libc::SA_RESETHAND | libc::SA_RESTART;
                    libc::sigemptyset(&mut action.sa_mask);
                    libc::sigaction(signal, &action, std::ptr::null_mut());
                }
            }
        });
    }
}

/// Off Unix there are no process groups to end: nothing is installed or remembered.
#[cfg(not(unix))]
mod signals {
    pub(super) fn register(_pid: u32) {}
    pub(super) fn unregister(_pid: u32) {}
    pub(super) fn caught() -> Option<i32> {
        None
    }
    pub(super) fn install() {}
}

/// The plant side of the protocol: prints `plant`'s header and its values at `k = 0` on `output`,
/// then for each control line read from `input` steps the plant and prints the new values,
/// flushing after every line. Stops cleanly at end-of-file on `input`. A control line that is not
/// one finite number, or longer than [`MAX_LINE`] bytes, is an error naming its line number
/// (from 1).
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
    let mut line = Vec::new();
    let pending = AtomicUsize::new(0);
    let mut line_number = 0;
    loop {
        line_number += 1;
        match read_line(&mut input, &mut line, &pending).map_err(io_error(line_number))? {
            LineRead::End => return Ok(()),
            LineRead::TooLong => {
                return Err(PlantError::InputTooLong {
                    line_number,
                    limit: MAX_LINE,
                });
            }
            LineRead::Line => {}
        }
        let text = String::from_utf8_lossy(&line);
        let u = text
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|u| u.is_finite())
            .ok_or_else(|| PlantError::MalformedInput {
                line_number,
                line: excerpt(&text),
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
    fn a_plant_that_stops_reading_is_a_timeout_on_the_control() {
        // alive and silent, its input never read: the controls fill the pipe, then one waits
        let mut plant = ProcessPlant::spawn_with_timeout(
            "echo y; echo 0; exec sleep 10",
            Duration::from_millis(200),
        )
        .unwrap();
        let start = Instant::now();
        let err = (0..1_000_000)
            .find_map(|_| {
                plant
                    .send(-1.234_567_890_123_456_7e-300, 1, plant.deadline())
                    .err()
            })
            .unwrap();
        assert!(
            matches!(err, PlantError::NotReading { step: 1, .. }),
            "{err:?}"
        );
        assert!(start.elapsed() < Duration::from_secs(5));
    }

    #[test]
    fn lines_are_read_up_to_the_limit() {
        let pending = AtomicUsize::new(0);
        let mut buf = Vec::new();
        let text = format!(
            "a\r\n{}\n{}\nend",
            "b".repeat(MAX_LINE),
            "c".repeat(MAX_LINE + 1)
        );
        let mut input = BufReader::with_capacity(7, text.as_bytes());
        assert_eq!(
            read_line(&mut input, &mut buf, &pending).unwrap(),
            LineRead::Line
        );
        assert_eq!(buf, b"a\r\n");
        assert_eq!(
            read_line(&mut input, &mut buf, &pending).unwrap(),
            LineRead::Line
        );
        assert_eq!(buf.len(), MAX_LINE + 1);
        assert_eq!(
            read_line(&mut input, &mut buf, &pending).unwrap(),
            LineRead::TooLong
        );
        assert_eq!(pending.load(Ordering::Relaxed), 0);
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
