//! Running a control law against a plant: the closed-loop runner, its log and the indices
//! J, e_m (5) and J_u (19).
//!
//! **Timing convention.** Sample `k = 0..N−1`, `N = reference.len()`:
//!
//! 1. the measurements `y(k)` are at hand (from [`Plant::initial`] at `k = 0`, else from the
//!    previous [`Plant::step`]);
//! 2. the law is given `y(k)` and the reference **from k on**, `reference[k..]`: element 0 is
//!    `r(k)`, the value `y(k)` should equal (the tracking error at `k` is `e(k) = r(k) − y(k)`),
//!    element `j` is `r(k+j)`, the preview a model-inversion law needs (`r(k+1)` for a one-step
//!    inversion, `r(k+nk)` for input delay `nk`; near the end the slice is shorter and the law
//!    holds its last value);
//! 3. the row `k, r(k), y(k), u(k), u_ff(k), u_fb(k), w_1(k)..w_N(k)` is logged;
//! 4. unless `k = N − 1`, `u(k)` is applied and the plant answers `y(k+1)`.
//!
//! So the plant is stepped `N − 1` times and every logged control's response is logged too.

use std::io::{self, Write};
use std::path::Path;

use thiserror::Error;

use crate::control::law::{Control, ControlLaw};
use crate::identify::metrics::{control_energy, max_abs, rmse};
use crate::output_file::OutputFile;
use crate::plants::{Plant, PlantError};

/// One row of the closed-loop log, borrowed for writing: `k, r, y, u, u_ff, u_fb, w_1..w_N`.
///
/// ```
/// use mmnarx::closed_loop::{LogRow, LogSink, MemoryLog, Row};
/// use mmnarx::control::law::Control;
/// let control = Control { u: 1.5, u_ff: 1.0, u_fb: 0.5 };
/// let mut log = MemoryLog::default();
/// log.record(&LogRow { k: 4, r: 1.0, y: 0.9, control, weights: &[0.5, 0.5] })?;
/// let stored = Row { k: 4, r: 1.0, y: 0.9, control, weights: vec![0.5, 0.5] };
/// assert_eq!(log.rows(), [stored]);
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogRow<'a> {
    /// Sample index `k`.
    pub k: usize,
    /// Reference `r(k)`.
    pub r: f64,
    /// Tracked output `y(k)`.
    pub y: f64,
    /// The control at `k`.
    pub control: Control,
    /// The law's mixing weights at `k`.
    pub weights: &'a [f64],
}

/// Where [`run`] writes its rows, one per sample as it goes, so that the log survives a plant
/// failure.
///
/// ```
/// use mmnarx::closed_loop::{LogRow, LogSink, MemoryLog};
/// use mmnarx::control::law::Control;
/// let mut log = MemoryLog::default();
/// log.record(&LogRow { k: 0, r: 1.0, y: 0.5, control: Control::default(), weights: &[] }).unwrap();
/// assert_eq!(log.rows().len(), 1);
/// ```
pub trait LogSink {
    /// Stores one row.
    fn record(&mut self, row: &LogRow<'_>) -> io::Result<()>;
}

/// One stored row of a [`MemoryLog`].
///
/// ```
/// use mmnarx::closed_loop::{LogRow, LogSink, MemoryLog};
/// use mmnarx::control::law::Control;
/// let mut log = MemoryLog::default();
/// let weights = vec![0.25, 0.75];
/// log.record(&LogRow { k: 3, r: 1.0, y: 0.9, control: Control::default(), weights: &weights })?;
/// drop(weights); // the stored row owns a copy
/// assert_eq!((log.rows()[0].k, &log.rows()[0].weights[..]), (3, &[0.25, 0.75][..]));
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Sample index `k`.
    pub k: usize,
    /// Reference `r(k)`.
    pub r: f64,
    /// Tracked output `y(k)`.
    pub y: f64,
    /// The control at `k`.
    pub control: Control,
    /// The law's mixing weights at `k`.
    pub weights: Vec<f64>,
}

/// An in-memory log (for tests and reports; it allocates per row, unlike [`CsvLog`]).
///
/// ```
/// use mmnarx::closed_loop::MemoryLog;
/// assert!(MemoryLog::default().rows().is_empty());
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MemoryLog {
    rows: Vec<Row>,
}

impl MemoryLog {
    /// The rows recorded so far.
    ///
    /// ```
    /// # use mmnarx::closed_loop::MemoryLog;
    /// assert_eq!(MemoryLog::default().rows().len(), 0);
    /// ```
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }
}

impl LogSink for MemoryLog {
    fn record(&mut self, row: &LogRow<'_>) -> io::Result<()> {
        self.rows.push(Row {
            k: row.k,
            r: row.r,
            y: row.y,
            control: row.control,
            weights: row.weights.to_vec(),
        });
        Ok(())
    }
}

/// A CSV log file with header `k,r,y,u,u_ff,u_fb,<weight names>`; each row is written and flushed
/// as it comes (values in shortest round-trip `{}` format) into a temporary file beside the
/// target ([`crate::output_file`]), which takes the target's place when the log is
/// [`finish`](CsvLog::finish)ed or dropped: what was logged before the loop stopped is kept. A
/// row that could not be written (a full disk) discards the log, and the target keeps what it held.
///
/// ```
/// use mmnarx::closed_loop::{CsvLog, LogRow, LogSink};
/// use mmnarx::control::law::Control;
/// let path = std::env::temp_dir().join(format!("mmnarx-doc-csvlog-{}.csv", std::process::id()));
/// let mut log = CsvLog::create(&path, &["w_1", "w_2"]).unwrap();
/// let c = Control { u: 0.5, u_ff: 0.25, u_fb: 0.25 };
/// log.record(&LogRow { k: 0, r: 1.0, y: 0.0, control: c, weights: &[0.3, 0.7] }).unwrap();
/// log.finish().unwrap();
/// let text = std::fs::read_to_string(&path).unwrap();
/// assert_eq!(text, "k,r,y,u,u_ff,u_fb,w_1,w_2\n0,1,0,0.5,0.25,0.25,0.3,0.7\n");
/// # std::fs::remove_file(&path).unwrap();
/// ```
#[derive(Debug)]
pub struct CsvLog {
    /// The file; `None` once finished, or discarded after a failed write.
    out: Option<OutputFile>,
    n_weights: usize,
}

impl CsvLog {
    /// Starts the log of `path` and writes the header; `weight_names` name the weight columns,
    /// and every row must then carry that many weights.
    ///
    /// ```
    /// use mmnarx::closed_loop::CsvLog;
    /// assert!(CsvLog::create("/nonexistent-dir/log.csv", &[]).is_err());
    /// ```
    pub fn create(path: impl AsRef<Path>, weight_names: &[&str]) -> io::Result<Self> {
        let mut out = OutputFile::create(path.as_ref())?;
        write!(out, "k,r,y,u,u_ff,u_fb")?;
        for name in weight_names {
            write!(out, ",{name}")?;
        }
        writeln!(out)?;
        out.flush()?;
        Ok(CsvLog {
            out: Some(out),
            n_weights: weight_names.len(),
        })
    }

    /// Puts the log in place of its target.
    pub fn finish(mut self) -> io::Result<()> {
        self.out.take().map_or(Ok(()), OutputFile::commit)
    }

    /// Writes one row and flushes it.
    fn write_row(out: &mut OutputFile, row: &LogRow<'_>) -> io::Result<()> {
        let c = row.control;
        write!(
            out,
            "{},{},{},{},{},{}",
            row.k, row.r, row.y, c.u, c.u_ff, c.u_fb
        )?;
        for w in row.weights {
            write!(out, ",{w}")?;
        }
        writeln!(out)?;
        out.flush()
    }
}

impl LogSink for CsvLog {
    fn record(&mut self, row: &LogRow<'_>) -> io::Result<()> {
        if row.weights.len() != self.n_weights {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "row {} has {} weights, the log header names {}",
                    row.k,
                    row.weights.len(),
                    self.n_weights
                ),
            ));
        }
        let out = self
            .out
            .as_mut()
            .ok_or_else(|| io::Error::other("the log was discarded after a failed write"))?;
        let written = Self::write_row(out, row);
        if written.is_err() {
            self.out = None; // dropped uncommitted: the target keeps what it held
        }
        written
    }
}

impl Drop for CsvLog {
    fn drop(&mut self) {
        if let Some(out) = self.out.take() {
            let _ = out.commit();
        }
    }
}

/// Why a closed-loop run stopped.
#[derive(Debug, Error)]
pub enum ClosedLoopError {
    /// The reference has no samples.
    #[error("the reference is empty")]
    EmptyReference,
    /// A reference value is NaN or infinite.
    #[error("reference value at step {step} is not finite")]
    NonFiniteReference {
        /// Its index.
        step: usize,
    },
    /// The tracked output index is not one of the plant's signals.
    #[error("output index {output} is out of range: the plant measures {signals} signals")]
    OutputIndex {
        /// The index asked for.
        output: usize,
        /// How many signals the plant has.
        signals: usize,
    },
    /// The control law returned a non-finite control, which is never sent to the plant.
    #[error("the control law returned the non-finite control {u} at step {step}")]
    NonFiniteControl {
        /// The sample index.
        step: usize,
        /// The value returned.
        u: f64,
    },
    /// The plant failed; the rows up to `step` are in the log.
    #[error("plant failed at closed-loop step {step}")]
    Plant {
        /// The sample whose control was being applied (0 for the initial measurements).
        step: usize,
        /// What the plant reported.
        #[source]
        source: PlantError,
    },
    /// The log could not be written.
    #[error("could not write the log at step {step}")]
    Log {
        /// The sample index.
        step: usize,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
}

/// Indices of a closed-loop run.
///
/// ```
/// use mmnarx::closed_loop::{run, MemoryLog, Summary};
/// use mmnarx::control::anti_windup::Bounds;
/// use mmnarx::control::law::PiController;
/// use mmnarx::plants::{Plant, PlantError};
///
/// /// A plant whose output stays 0 whatever the control.
/// struct Dead { names: Vec<String> }
/// impl Plant for Dead {
///     fn signal_names(&self) -> &[String] { &self.names }
///     fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> { out[0] = 0.0; Ok(()) }
///     fn step(&mut self, _: f64, out: &mut [f64]) -> Result<(), PlantError> { out[0] = 0.0; Ok(()) }
/// }
/// // no feedback, a constant feedforward 0.5: u = 0.5 at every sample
/// let mut law = PiController::new(0.0, 0.0, Bounds::new(0.0, 1.0).unwrap(), 0)
///     .unwrap()
///     .with_feedforward(Box::new(|_: &[f64], _| 0.5));
/// let mut plant = Dead { names: vec!["y".into()] };
/// let s = run(&mut plant, &mut law, &[1.0, 3.0], 0, &mut MemoryLog::default()).unwrap();
/// // errors 1 and 3: J = sqrt((1 + 9) / 2), e_m = 3; J_u = 0.5²
/// let by_hand = Summary { j: 5f64.sqrt(), e_max: 3.0, j_u: 0.25, steps: 2, u_min_seen: 0.5,
///                         u_max_seen: 0.5, nonfinite_measurements: 0 };
/// assert_eq!(s, by_hand);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// `J = sqrt(N⁻¹ Σ (r(k) − y(k))²)` of (5) over the samples with a finite `y(k)` (NaN if none).
    #[serde(rename = "J", with = "crate::json_float")]
    pub j: f64,
    /// `e_m = max |r(k) − y(k)|` of (5) over the same samples.
    #[serde(with = "crate::json_float")]
    pub e_max: f64,
    /// Control energy (19), `J_u = N⁻¹ Σ u(k)²` over all samples.
    #[serde(rename = "J_u", with = "crate::json_float")]
    pub j_u: f64,
    /// Number of samples `N` run.
    pub steps: usize,
    /// Smallest control applied.
    #[serde(with = "crate::json_float")]
    pub u_min_seen: f64,
    /// Largest control applied.
    #[serde(with = "crate::json_float")]
    pub u_max_seen: f64,
    /// Number of non-finite values among all measurements received (every signal, every sample).
    pub nonfinite_measurements: usize,
}

/// Runs `law` against `plant` for `reference.len()` samples, tracking the plant signal `output`,
/// with the timing of the module doc; logs one row per sample before the plant is stepped.
///
/// Buffers are allocated once before the loop. On a plant or log failure the run stops with the
/// error and what was logged so far stays in the log.
///
/// ```
/// use mmnarx::closed_loop::{run, MemoryLog};
/// use mmnarx::control::anti_windup::Bounds;
/// use mmnarx::control::law::PiController;
/// use mmnarx::plants::{Plant, PlantError};
///
/// /// y(k+1) = 0.5 y(k) + 0.5 u(k)
/// struct Lag { y: f64, names: Vec<String> }
/// impl Plant for Lag {
///     fn signal_names(&self) -> &[String] { &self.names }
///     fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> { out[0] = self.y; Ok(()) }
///     fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
///         self.y = 0.5 * self.y + 0.5 * u;
///         out[0] = self.y;
///         Ok(())
///     }
/// }
/// let mut plant = Lag { y: 0.0, names: vec!["y".into()] };
/// let mut pi = PiController::new(0.5, 0.3, Bounds::new(-5.0, 5.0).unwrap(), 0).unwrap();
/// let mut log = MemoryLog::default();
/// let summary = run(&mut plant, &mut pi, &[1.0; 100], 0, &mut log).unwrap();
/// assert_eq!((summary.steps, log.rows().len()), (100, 100));
/// assert!((log.rows()[99].y - 1.0).abs() < 1e-6);
/// ```
pub fn run(
    plant: &mut dyn Plant,
    law: &mut dyn ControlLaw,
    reference: &[f64],
    output: usize,
    log: &mut dyn LogSink,
) -> Result<Summary, ClosedLoopError> {
    if reference.is_empty() {
        return Err(ClosedLoopError::EmptyReference);
    }
    if let Some(step) = reference.iter().position(|r| !r.is_finite()) {
        return Err(ClosedLoopError::NonFiniteReference { step });
    }
    let signals = plant.signal_names().len();
    if output >= signals {
        return Err(ClosedLoopError::OutputIndex { output, signals });
    }
    let n = reference.len();
    let mut y = vec![0.0; signals];
    let mut errors = Vec::with_capacity(n);
    let mut controls = Vec::with_capacity(n);
    let mut nonfinite_measurements = 0;
    let (mut u_min_seen, mut u_max_seen) = (f64::INFINITY, f64::NEG_INFINITY);
    plant
        .initial(&mut y)
        .map_err(|source| ClosedLoopError::Plant { step: 0, source })?;
    for (k, &r) in reference.iter().enumerate() {
        nonfinite_measurements += y.iter().filter(|v| !v.is_finite()).count();
        let control = law.step(&y, &reference[k..]);
        if !control.u.is_finite() {
            return Err(ClosedLoopError::NonFiniteControl {
                step: k,
                u: control.u,
            });
        }
        let yk = y[output];
        let row = LogRow {
            k,
            r,
            y: yk,
            control,
            weights: law.weights(),
        };
        log.record(&row)
            .map_err(|source| ClosedLoopError::Log { step: k, source })?;
        if yk.is_finite() {
            errors.push(r - yk);
        }
        controls.push(control.u);
        u_min_seen = u_min_seen.min(control.u);
        u_max_seen = u_max_seen.max(control.u);
        if k + 1 < n {
            plant
                .step(control.u, &mut y)
                .map_err(|source| ClosedLoopError::Plant { step: k, source })?;
        }
    }
    Ok(Summary {
        j: rmse(&errors),
        e_max: max_abs(&errors),
        j_u: control_energy(&controls),
        steps: n,
        u_min_seen,
        u_max_seen,
        nonfinite_measurements,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::anti_windup::Bounds;
    use crate::control::law::PiController;
    use approx::assert_abs_diff_eq;

    /// `y(k+1) = a y(k) + b u(k)`; optionally fails or drops (NaN) measurements at given steps.
    use crate::plants::test_plant::Linear;

    fn pi(kp: f64, ki: f64, lo: f64, hi: f64) -> PiController {
        PiController::new(kp, ki, Bounds::new(lo, hi).unwrap(), 0).unwrap()
    }

    #[test]
    fn pi_tracks_a_step_and_the_summary_matches_the_log() {
        let mut plant = Linear::new(0.9, 0.1);
        let mut law = pi(2.0, 0.3, -10.0, 10.0);
        let mut log = MemoryLog::default();
        let reference = vec![1.0; 200];
        let s = run(&mut plant, &mut law, &reference, 0, &mut log).unwrap();
        let rows = log.rows();
        assert_eq!(rows.len(), 200);
        assert!((rows[199].y - 1.0).abs() < 1e-6);
        // Independent recomputation of the indices from the log.
        let e: Vec<f64> = rows.iter().map(|r| r.r - r.y).collect();
        let j = (e.iter().map(|x| x * x).sum::<f64>() / 200.0).sqrt();
        let ju = rows.iter().map(|r| r.control.u * r.control.u).sum::<f64>() / 200.0;
        assert_abs_diff_eq!(s.j, j, epsilon = 1e-12);
        assert_abs_diff_eq!(s.j_u, ju, epsilon = 1e-12);
        assert_eq!(s.e_max, 1.0); // y(0) = 0
        assert_eq!((s.steps, s.nonfinite_measurements), (200, 0));
        // Timing: row k+1 holds the plant's answer to u(k), y(k+1) = 0.9 y(k) + 0.1 u(k).
        for w in rows.windows(2) {
            assert_abs_diff_eq!(w[1].y, 0.9 * w[0].y + 0.1 * w[0].control.u, epsilon = 1e-15);
        }
        // First control by hand: e = 1, u = 2·1 + 0.3·1.
        assert_abs_diff_eq!(rows[0].control.u, 2.3, epsilon = 1e-15);
    }

    #[test]
    fn saturated_run_keeps_u_in_bounds() {
        let mut plant = Linear::new(0.9, 0.1);
        let mut law = pi(5.0, 1.0, 0.0, 0.5);
        let mut log = MemoryLog::default();
        let s = run(&mut plant, &mut law, &[1.0; 300], 0, &mut log).unwrap();
        assert!(
            log.rows()
                .iter()
                .all(|r| (0.0..=0.5).contains(&r.control.u))
        );
        assert_eq!(s.u_max_seen, 0.5);
        assert!(s.u_min_seen >= 0.0);
        // Conditional integration: the integral stopped growing once u hit u_max.
        assert!(law.integral() < 2.0, "integral {}", law.integral());
    }

    #[test]
    fn pi_recovers_quickly_after_a_long_saturation() {
        let mut plant = Linear::new(0.9, 0.1);
        let mut law = pi(1.0, 0.2, -1.0, 1.0);
        let mut log = MemoryLog::default();
        let mut reference = vec![5.0; 500]; // unreachable: y ≤ 1 with u ≤ 1
        reference.extend(std::iter::repeat_n(0.2, 150));
        run(&mut plant, &mut law, &reference, 0, &mut log).unwrap();
        let rows = log.rows();
        assert_eq!(rows[499].control.u, 1.0);
        let left = rows[500..].iter().position(|r| r.control.u < 1.0).unwrap();
        assert!(left <= 2, "control left the bound after {left} steps");
        assert!(rows[600..].iter().all(|r| (r.y - 0.2).abs() < 0.01));
    }

    #[test]
    fn plant_failure_keeps_the_rows_logged_so_far() {
        let mut plant = Linear::new(0.5, 0.5);
        plant.fail_at = Some(3);
        let mut law = pi(1.0, 0.1, -1.0, 1.0);
        let mut log = MemoryLog::default();
        let err = run(&mut plant, &mut law, &[1.0; 10], 0, &mut log).unwrap_err();
        assert!(matches!(
            err,
            ClosedLoopError::Plant {
                step: 3,
                source: PlantError::Failed { step: 3, .. }
            }
        ));
        assert_eq!(
            log.rows().iter().map(|r| r.k).collect::<Vec<_>>(),
            [0, 1, 2, 3]
        );

        let path = std::env::temp_dir().join(format!(
            "mmnarx-closed-loop-fail-{}.csv",
            std::process::id()
        ));
        let mut plant = Linear::new(0.5, 0.5);
        plant.fail_at = Some(2);
        let mut csv = CsvLog::create(&path, &[]).unwrap();
        assert!(
            run(
                &mut plant,
                &mut pi(1.0, 0.1, -1.0, 1.0),
                &[1.0; 10],
                0,
                &mut csv
            )
            .is_err()
        );
        drop(csv); // the log so far takes the target's place
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(text.lines().count(), 4, "{text}");
        assert!(text.starts_with("k,r,y,u,u_ff,u_fb\n0,1,0,"));
    }

    #[test]
    fn dropped_measurements_are_counted_held_and_left_out_of_the_indices() {
        let mut plant = Linear::new(0.5, 0.5);
        plant.nan_at = vec![2, 5];
        let mut law = pi(0.5, 0.2, -3.0, 3.0);
        let mut log = MemoryLog::default();
        let s = run(&mut plant, &mut law, &[1.0; 8], 0, &mut log).unwrap();
        assert_eq!(s.nonfinite_measurements, 2);
        let rows = log.rows();
        assert_eq!(rows[2].control, rows[1].control); // held
        let e: Vec<f64> = rows
            .iter()
            .filter(|r| r.y.is_finite())
            .map(|r| r.r - r.y)
            .collect();
        assert_eq!(e.len(), 6);
        assert_abs_diff_eq!(s.j, rmse(&e), epsilon = 1e-15);
    }

    struct Weighted;
    impl ControlLaw for Weighted {
        fn step(&mut self, _: &[f64], reference: &[f64]) -> Control {
            // Uses the preview: u(k) = r(k+1) (held at the end).
            let next = reference
                .get(1)
                .or(reference.first())
                .copied()
                .unwrap_or(0.0);
            Control {
                u: next,
                u_ff: next,
                u_fb: 0.0,
            }
        }
        fn weights(&self) -> &[f64] {
            &[0.25, 0.75]
        }
    }

    #[test]
    fn weights_and_preview_reach_the_csv_log() {
        let path =
            std::env::temp_dir().join(format!("mmnarx-closed-loop-w-{}.csv", std::process::id()));
        let mut csv = CsvLog::create(&path, &["w_1", "w_2"]).unwrap();
        // y(k+1) = u(k) = r(k+1): perfect tracking after k = 0.
        let s = run(
            &mut Linear::new(0.0, 1.0),
            &mut Weighted,
            &[0.0, 1.0, 2.0],
            0,
            &mut csv,
        )
        .unwrap();
        csv.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(
            text,
            "k,r,y,u,u_ff,u_fb,w_1,w_2\n0,0,0,1,1,0,0.25,0.75\n1,1,1,2,2,0,0.25,0.75\n2,2,2,2,2,0,0.25,0.75\n"
        );
        assert_eq!((s.j, s.e_max), (0.0, 0.0));
        // A log whose header does not match the weights refuses the row.
        let path =
            std::env::temp_dir().join(format!("mmnarx-closed-loop-w2-{}.csv", std::process::id()));
        let mut csv = CsvLog::create(&path, &["w_1"]).unwrap();
        let err = run(
            &mut Linear::new(0.0, 1.0),
            &mut Weighted,
            &[0.0],
            0,
            &mut csv,
        )
        .unwrap_err();
        drop(csv);
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(err, ClosedLoopError::Log { step: 0, .. }));
    }

    struct Broken;
    impl ControlLaw for Broken {
        fn step(&mut self, _: &[f64], _: &[f64]) -> Control {
            Control {
                u: f64::NAN,
                ..Control::default()
            }
        }
    }

    #[test]
    fn invalid_runs_are_refused() {
        let mut log = MemoryLog::default();
        let mut p = Linear::new(0.5, 0.5);
        let mut law = pi(1.0, 0.0, -1.0, 1.0);
        assert!(matches!(
            run(&mut p, &mut law, &[], 0, &mut log),
            Err(ClosedLoopError::EmptyReference)
        ));
        assert!(matches!(
            run(&mut p, &mut law, &[0.0, f64::NAN], 0, &mut log),
            Err(ClosedLoopError::NonFiniteReference { step: 1 })
        ));
        assert!(matches!(
            run(&mut p, &mut law, &[0.0], 2, &mut log),
            Err(ClosedLoopError::OutputIndex {
                output: 2,
                signals: 2
            })
        ));
        assert!(matches!(
            run(&mut p, &mut Broken, &[0.0], 0, &mut log),
            Err(ClosedLoopError::NonFiniteControl { step: 0, .. })
        ));
        assert!(log.rows().is_empty());
    }
}
