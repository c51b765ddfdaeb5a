//! Plants: the [`Plant`] interface the closed loop drives, built-in plant models and external
//! plant processes.

use std::path::Path;

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;
use thiserror::Error;

pub mod protocol;

/// Why a plant could not give its measurements.
#[derive(Debug, Error)]
pub enum PlantError {
    /// Anything else a plant reports, with the step it happened at.
    #[error("plant failed at step {step}: {message}")]
    Failed {
        /// The sample index k at which it happened.
        step: usize,
        /// What went wrong.
        message: String,
    },
    /// [`builtin`] was asked for a plant it does not know.
    #[error("unknown plant '{name}' (known plants: {known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The names [`builtin`] knows, comma-separated.
        known: String,
    },
    /// A built-in engine could not be made.
    #[error(transparent)]
    Engine(#[from] engine::EngineError),
    /// The built-in tanks could not be made.
    #[error(transparent)]
    Tanks(#[from] tanks::TanksError),
    /// The external plant process could not be started.
    #[error("could not start the plant process `{command}`: {source}")]
    Spawn {
        /// The command line given.
        command: String,
        /// Why it could not be started.
        #[source]
        source: std::io::Error,
    },
    /// The plant process died or closed its output before answering.
    #[error(
        "plant process died or closed its output while sending the measurements of step {step} ({status})"
    )]
    Died {
        /// The sample index of the measurements being read (0: header and initial values).
        step: usize,
        /// Its exit status if known, e.g. `exit status: 3`.
        status: String,
    },
    /// The plant process is alive but sent no line within the timeout.
    #[error(
        "the plant process sent nothing for {waited:?} while the measurements of step {step} were due; it may hang (kill it, or raise the timeout)"
    )]
    Timeout {
        /// The sample index of the measurements being read (0: header and initial values).
        step: usize,
        /// How long it was waited for.
        waited: std::time::Duration,
    },
    /// The plant process is alive but began a line it did not end within the timeout.
    #[error(
        "the plant process sent {bytes} bytes without ending the line in {waited:?} while the measurements of step {step} were due (each line must end with a newline)"
    )]
    Unterminated {
        /// The sample index of the measurements being read (0: header and initial values).
        step: usize,
        /// How long it was waited for.
        waited: std::time::Duration,
        /// The bytes of the line so far.
        bytes: usize,
    },
    /// The plant process is alive but did not take the control within the timeout (its input
    /// is full: it does not read it).
    #[error(
        "the plant process did not read its input for {waited:?}: the control of step {step} could not be sent (a plant must read one control line per answer)"
    )]
    NotReading {
        /// The sample index of the measurements the control was for.
        step: usize,
        /// How long it was waited for.
        waited: std::time::Duration,
    },
    /// The plant process sent a line before it was sent the control it answers.
    #[error(
        "the plant process sent a line before it was sent the control of step {step}: it must answer each control line with exactly one line"
    )]
    Unsolicited {
        /// The sample index of the measurements due next.
        step: usize,
    },
    /// A line from the plant longer than the protocol allows.
    #[error("the plant process sent a line longer than {limit} bytes at step {step}")]
    LineTooLong {
        /// The sample index of the measurements being read.
        step: usize,
        /// The longest line accepted, in bytes.
        limit: usize,
    },
    /// A termination signal ended the plant process.
    #[error("interrupted by signal {signal} at step {step}: the plant process was ended")]
    Interrupted {
        /// The sample index of the measurements being read.
        step: usize,
        /// The signal's number (2: SIGINT, 15: SIGTERM).
        signal: i32,
    },
    /// A line from the plant that is not comma-separated numbers (NaN allowed).
    #[error("malformed measurement line from the plant at step {step}: {line:?}")]
    Malformed {
        /// The sample index of the measurements being read.
        step: usize,
        /// The line, truncated to 80 characters.
        line: String,
    },
    /// A measurement line with the wrong number of values.
    #[error(
        "the plant sent {found} values at step {step}, expected {expected} (one per header name)"
    )]
    FieldCount {
        /// The sample index of the measurements being read.
        step: usize,
        /// Number of signals in the header.
        expected: usize,
        /// Number of values on the line.
        found: usize,
    },
    /// The plant's header line is empty.
    #[error("the plant's header line (its signal names, before step 0) is empty")]
    EmptyHeader,
    /// A name in the plant's header is empty.
    #[error("the plant's header (before step 0) has an empty signal name at position {position}")]
    EmptySignalName {
        /// Its position, from 0.
        position: usize,
    },
    /// A name appears twice in the plant's header.
    #[error("the plant's header (before step 0) names the signal `{name}` twice")]
    DuplicateSignal {
        /// The repeated name.
        name: String,
    },
    /// Signals the controller needs that the plant does not measure.
    #[error("the plant does not measure {missing:?}; it measures {present:?}")]
    MissingSignals {
        /// The names asked for but absent.
        missing: Vec<String>,
        /// The names the plant does measure.
        present: Vec<String>,
    },
    /// Reading from or writing to the plant (or a served client) failed.
    #[error("I/O error at step {step}: {source}")]
    Io {
        /// The sample index of the measurements involved.
        step: usize,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The plant process ended with a failure status, or had to be killed.
    #[error("plant process ended badly: {status}")]
    ExitStatus {
        /// The exit status, or why it was killed.
        status: String,
    },
    /// A control line sent to a served plant that is longer than the protocol allows.
    #[error("control input line {line_number} is longer than {limit} bytes")]
    InputTooLong {
        /// The line number, from 1.
        line_number: usize,
        /// The longest line accepted, in bytes.
        limit: usize,
    },
    /// A control line sent to a served plant that is not one finite number.
    #[error("malformed control on input line {line_number}: {line:?} (expected one finite number)")]
    MalformedInput {
        /// The line number, from 1.
        line_number: usize,
        /// The line, truncated to 80 characters.
        line: String,
    },
}

/// A plant sampled at a fixed period: it is given `u(k)` and answers with the measurements at
/// `k + 1`, in the order of [`Plant::signal_names`].
///
/// Measurement slices are written in place so that a closed loop allocates nothing per step.
pub trait Plant {
    /// Names of the measured signals, in the order of every measurement slice.
    fn signal_names(&self) -> &[String];
    /// Writes the measurements at `k = 0` into `out` (of length `signal_names().len()`).
    fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError>;
    /// Applies `u(k)`, advances one sample and writes the measurements at `k + 1` into `out`.
    fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError>;
}

pub mod drive_cycle;
pub mod engine;
pub mod metadata;
pub mod model_plant;
pub mod tanks;

/// Names accepted by [`builtin`], [`builtin_variant`] and [`generate`].
pub const BUILTIN_PLANTS: [&str; 2] = ["engine", "tanks"];

/// A built-in plant by name, in its default parameter set, with measurement noise seeded by
/// `seed`: [`builtin_variant`] with the variant `"default"`.
///
/// ```
/// use mmnarx::plants::builtin;
/// let mut p = builtin("engine", 1)?;
/// let mut y = vec![0.0; p.signal_names().len()];
/// p.initial(&mut y)?;
/// p.step(5.0, &mut y)?;
/// let err = builtin("boiler", 1).err().map(|e| e.to_string());
/// assert_eq!(err.as_deref(), Some("unknown plant 'boiler' (known plants: engine, tanks)"));
/// # Ok::<(), mmnarx::plants::PlantError>(())
/// ```
pub fn builtin(name: &str, seed: u64) -> Result<Box<dyn Plant + Send>, PlantError> {
    builtin_variant(name, "default", seed)
}

/// A built-in plant by name and variant, on its fixed test cycle (the one `reference.csv`
/// follows), with measurement noise seeded by `seed`:
///
/// * `"engine"`: an [`engine::Engine`] of [`engine::EngineConfig::variant`]`(variant)` on
///   [`drive_cycle::DriveCycle::test_cycle`];
/// * `"tanks"`: [`tanks::Tanks`] of [`tanks::TanksConfig::variant`]`(variant)` on
///   [`tanks::ValveCycle::test_cycle`].
///
/// ```
/// use mmnarx::plants::builtin_variant;
/// let mut p = builtin_variant("engine", "large", 1)?;
/// let mut y = vec![0.0; p.signal_names().len()];
/// p.initial(&mut y)?;
/// p.step(8.0, &mut y)?;
/// let tanks = builtin_variant("tanks", "default", 1)?;
/// assert_eq!(tanks.signal_names(), ["level", "upper", "valve"]);
/// let err = builtin_variant("engine", "rotary", 1).err().map(|e| e.to_string());
/// assert!(err.is_some_and(|e| e.starts_with("unknown engine variant 'rotary'")));
/// # Ok::<(), mmnarx::plants::PlantError>(())
/// ```
pub fn builtin_variant(
    name: &str,
    variant: &str,
    seed: u64,
) -> Result<Box<dyn Plant + Send>, PlantError> {
    match name {
        "engine" => {
            let config = engine::EngineConfig::variant(variant)?;
            let cycle = drive_cycle::DriveCycle::test_cycle(config.sampling_period_s)
                .map_err(engine::EngineError::from)?;
            Ok(Box::new(engine::Engine::new(config, cycle, seed)?))
        }
        "tanks" => {
            let config = tanks::TanksConfig::variant(variant)?;
            let valve = tanks::ValveCycle::test_cycle(config.sampling_period_s)?;
            Ok(Box::new(tanks::Tanks::new(config, valve, seed)?))
        }
        _ => Err(unknown(name)),
    }
}

/// Writes the identification data of the built-in plant `name` in its variant `variant`
/// (`train.csv`, `test.csv`, `reference.csv` with one row per step of the test cycle that
/// [`builtin_variant`] runs, and `meta.json`) into `dir`, created if missing, with the
/// excitation and noise seeded by `seed`; returns the metadata. See [`engine::generate_variant`]
/// and [`tanks::generate_variant`].
///
/// ```
/// use mmnarx::plants::generate;
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-plants-generate-{}", std::process::id()));
/// let meta = generate("tanks", "default", &dir, 1)?;
/// assert_eq!(meta.output, "level");
/// let written = std::fs::read_to_string(dir.join("meta.json")).unwrap();
/// assert_eq!(serde_json::from_str::<mmnarx::plants::metadata::Metadata>(&written).unwrap(), meta);
/// std::fs::remove_dir_all(&dir).unwrap();
/// # Ok::<(), mmnarx::plants::PlantError>(())
/// ```
pub fn generate(
    name: &str,
    variant: &str,
    dir: &Path,
    seed: u64,
) -> Result<metadata::Metadata, PlantError> {
    match name {
        "engine" => Ok(engine::generate_variant(dir, variant, seed)?),
        "tanks" => Ok(tanks::generate_variant(dir, variant, seed)?),
        _ => Err(unknown(name)),
    }
}

/// The first parameter out of its range: `positive` ones must be finite and > 0, `non_negative`
/// ones finite and ≥ 0. Returns its name, value and the requirement, for a plant's own error.
pub(crate) fn out_of_range(
    positive: &[(&'static str, f64)],
    non_negative: &[(&'static str, f64)],
) -> Option<(&'static str, f64, &'static str)> {
    let bad = |list: &[(&'static str, f64)], ok: fn(f64) -> bool, requirement| {
        list.iter()
            .find(|(_, v)| !(v.is_finite() && ok(*v)))
            .map(|&(name, value)| (name, value, requirement))
    };
    bad(positive, |v| v > 0.0, "finite and > 0")
        .or_else(|| bad(non_negative, |v| v >= 0.0, "finite and >= 0"))
}

fn unknown(name: &str) -> PlantError {
    PlantError::Unknown {
        name: name.to_owned(),
        known: BUILTIN_PLANTS.join(", "),
    }
}

/// A standard normal draw by Box–Muller on two uniforms.
pub(crate) fn gaussian(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// SplitMix64: decorrelates the seeds of a plant's exogenous, noise and perturbation streams.
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A first-order linear plant `y(k+1) = a y(k) + b u(k)` measuring `[y, u]`, for unit tests of
/// the closed loop and the protocol; it can fail or drop measurements at given steps.
#[cfg(test)]
mod range_tests {
    use super::out_of_range;

    #[test]
    fn the_first_parameter_out_of_range_is_named() {
        assert_eq!(out_of_range(&[("a", 1.0)], &[("b", 0.0)]), None);
        assert_eq!(
            out_of_range(&[("a", 0.0)], &[("b", -1.0)]),
            Some(("a", 0.0, "finite and > 0"))
        );
        assert_eq!(
            out_of_range(&[("a", 1.0)], &[("b", f64::INFINITY)]),
            Some(("b", f64::INFINITY, "finite and >= 0"))
        );
    }
}

#[cfg(test)]
pub(crate) mod test_plant {
    use super::{Plant, PlantError};

    pub(crate) struct Linear {
        pub a: f64,
        pub b: f64,
        pub y: f64,
        pub k: usize,
        pub fail_at: Option<usize>,
        pub nan_at: Vec<usize>,
        names: Vec<String>,
    }

    impl Linear {
        pub(crate) fn new(a: f64, b: f64) -> Self {
            Linear {
                a,
                b,
                y: 0.0,
                k: 0,
                fail_at: None,
                nan_at: vec![],
                names: vec!["y".into(), "u".into()],
            }
        }
    }

    impl Plant for Linear {
        fn signal_names(&self) -> &[String] {
            &self.names
        }
        fn initial(&mut self, out: &mut [f64]) -> Result<(), PlantError> {
            out[0] = self.y;
            out[1] = 0.0;
            Ok(())
        }
        fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), PlantError> {
            if self.fail_at == Some(self.k) {
                return Err(PlantError::Failed {
                    step: self.k,
                    message: "boom".into(),
                });
            }
            self.k += 1;
            self.y = self.a * self.y + self.b * u;
            out[0] = if self.nan_at.contains(&self.k) {
                f64::NAN
            } else {
                self.y
            };
            out[1] = u;
            Ok(())
        }
    }
}
