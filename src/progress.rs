//! Progress of a long fit: the work announced in steps before it runs, then every step reported
//! as it finishes.

/// What a long computation reports as it goes: how many steps of which work it is about to run
/// ([`Progress::expect`], once per stage), then each step as it finishes ([`Progress::tick`],
/// from worker threads). `()` reports nothing.
///
/// ```
/// use std::sync::atomic::{AtomicU64, Ordering};
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::{search, SearchSpec, Validation};
/// use mmnarx::progress::Progress;
/// /// Counts the steps announced and the steps done.
/// #[derive(Default)]
/// struct Count { expected: AtomicU64, done: AtomicU64 }
/// impl Progress for Count {
///     fn expect(&self, steps: u64, _what: &str) { self.expected.fetch_add(steps, Ordering::Relaxed); }
///     fn tick(&self) { self.done.fetch_add(1, Ordering::Relaxed); }
/// }
/// let u: Vec<f64> = (0..400).map(|k| ((k * 7919 % 13) as f64 - 6.0) / 6.0).collect();
/// let mut y = vec![0.0; 400];
/// for k in 1..400 { y[k] = 0.5 * y[k - 1] + u[k - 1]; }
/// let data = Dataset::new("doc", vec!["u".into(), "y".into()], vec![u, y])?;
/// let count = Count::default();
/// let found = search(&data, &SearchSpec::new("y", "u"), Validation::Fraction(0.3), &count)?;
/// // one step per candidate, every step announced before it ran
/// let (expected, done) = (count.expected.into_inner(), count.done.into_inner());
/// assert_eq!((expected, done), (found.leaderboard.len() as u64, expected));
/// # Ok::<(), mmnarx::identify::IdentifyError>(())
/// ```
pub trait Progress: Sync {
    /// `steps` more steps of the work `what` are about to run.
    fn expect(&self, steps: u64, what: &str);

    /// One step finished.
    fn tick(&self);

    /// Whether the computation should stop: a structure search asks before each candidate and
    /// ends with [`IdentifyError::Cancelled`](crate::identify::IdentifyError::Cancelled) once
    /// this is `true`. Never, by default.
    fn cancelled(&self) -> bool {
        false
    }
}

impl Progress for () {
    fn expect(&self, _steps: u64, _what: &str) {}

    fn tick(&self) {}
}
