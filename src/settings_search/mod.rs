//! The settings search: a fixed grid of fit settings (dictionary, `s_max`,
//! intercept, exhaustive or greedy selection, wider orders, least squares or output error,
//! zones and local fit), every one scored by blocked cross-validation of the free run on the
//! training record alone ([`cross_validate_from`], the same blocks for every setting), the
//! winner chosen by [`protocol::choose`].
//!
//! The grid is built in six stages, each from the best setting of the stages before it:
//!
//! 1. least squares, exhaustive search: intercept off, then on, each with the dictionaries
//!    `I` with `s_max = 1`, `I` with `s_max = 2` (if `I` is not empty), `I ∪ {y}` with
//!    `s_max = 2` and with `s_max = 3`, where `I` are the given inputs and `y` the output;
//! 2. least squares, greedy selection over `I ∪ {y}` with `s_max = 4`, with the intercept of the
//!    best setting so far;
//! 3. the control's nonlinearity (not for an invertible model, nor when `I` holds a delayed
//!    copy of the control `u`): greedy selection over `I ∪ {y, u@1}` with `s_max = 3`, with the
//!    intercept of the best setting so far;
//! 4. wider orders ([`AutoSpec::wider`]): the best setting so far, if its chosen `n` or `p` is
//!    the top of the shared range, with the wider range and its chosen delay;
//! 5. the best setting so far with output error ([`OutputError::default`]);
//! 6. with a schedule: the best setting so far with `K = 2 … K_max` automatic zones per schedule
//!    column (k-means boundaries, default buffers), `K_max^axes ≤ min(6, N / needed_samples(P))`
//!    for its `P` parameters; least squares with salience-weighted then hard local fits, output
//!    error from the refined global model.
//!
//! The blocks are cut after the largest lag any stage may reach, the same for every setting.
//! Settings are scored one after another until the time spent reaches the budget; the rest are
//! [`Outcome::Skipped`]. The first setting is always scored.

pub mod protocol;

use std::time::{Duration, Instant};

use thiserror::Error;

use crate::identify::IdentifyError;
use crate::identify::data::{Dataset, is_copy_of};
use crate::identify::metrics::KappaWeights;
use crate::identify::search::{Greedy, OrderRange, Problem, SearchKind, SearchSpec, check_varies};
use crate::progress::Progress;
use crate::schedule::select::{CvScore, cross_validate_from};
use crate::schedule::spec::{
    LocalFit, MultiFitError, MultiSpec, OutputError, ScheduleSpec, Zones, needed_samples,
};
use protocol::{TooShort, blocks, choose};

/// The largest number of modes stage 6 tries.
pub(crate) const MAX_MODES: usize = 6;

/// What the settings search is given: the columns, the search range every setting shares, and
/// the budget.
#[derive(Debug, Clone)]
pub struct AutoSpec {
    /// The search range and columns every setting shares: `y`, `u`, the inputs `I`, `n`, `p`,
    /// `nk`, κ, [`SearchSpec::invertible`]. Its `inputs`, `smax` and `intercept` are what the
    /// grid varies.
    pub base: SearchSpec,
    /// The schedule columns (empty: single models only).
    pub schedule: Vec<String>,
    /// One input delay for all modes ([`MultiSpec::joint_nk`]); always so for an invertible
    /// model ([`SearchSpec::invertible`]), which the controller inverts at one delay.
    pub joint_nk: bool,
    /// Settings are started while the time spent is below this.
    pub budget: Duration,
    /// The order ranges of stage 4 (`None`: no such stage, as when the user gave the orders).
    pub wider: Option<Wider>,
}

impl AutoSpec {
    /// The columns the grid reads, each once: `y`, `u`, the inputs, the schedule columns, and
    /// the control's delayed copy `u@1` when stage 3 runs ([`run`] makes it from `u` if the
    /// record does not hold it; a loader that makes delayed copies,
    /// [`Dataset::load_with_delayed`], builds it at load time).
    ///
    /// ```
    /// use mmnarx::settings_search::AutoSpec;
    /// let mut auto = AutoSpec::new("y", "u", false);
    /// auto.base.inputs = vec!["x".into(), "y".into()];
    /// auto.schedule = vec!["x".into()];
    /// assert_eq!(auto.columns(), ["y", "u", "x", "u@1"]);
    /// // an invertible model never reads the copy
    /// assert_eq!(AutoSpec::new("y", "u", true).columns(), ["y", "u"]);
    /// ```
    pub fn columns(&self) -> Vec<String> {
        let base = &self.base;
        let mut columns = vec![base.y.clone(), base.u.clone()];
        let copy = control_copy(self).unwrap_or_default();
        for c in base.inputs.iter().chain(&self.schedule).chain(&copy) {
            if !columns.contains(c) {
                columns.push(c.clone());
            }
        }
        columns
    }
}

/// The order ranges of the wider-orders stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wider {
    /// Output lags.
    pub n: OrderRange,
    /// Input lags.
    pub p: OrderRange,
}

impl AutoSpec {
    /// The defaults of the settings search for output `y` and control `u`: n 1..4, p 0..4,
    /// nk 0..3 (1..4 if `invertible`: an inverting controller needs a delay), κ weights 1,1,0,
    /// no schedule, a budget of 120 s, wider orders n 1..8, p 0..8.
    pub fn new(y: &str, u: &str, invertible: bool) -> Self {
        let nk = if invertible {
            OrderRange { min: 1, max: 4 }
        } else {
            OrderRange { min: 0, max: 3 }
        };
        Self {
            base: SearchSpec {
                n: OrderRange { min: 1, max: 4 },
                p: OrderRange { min: 0, max: 4 },
                nk,
                kappa: KappaWeights {
                    k1: 1.0,
                    k2: 1.0,
                    k3: 0.0,
                },
                invertible,
                ..SearchSpec::new(y, u)
            },
            schedule: Vec::new(),
            joint_nk: false,
            budget: Duration::from_secs(120),
            wider: Some(Wider {
                n: OrderRange { min: 1, max: 8 },
                p: OrderRange { min: 0, max: 8 },
            }),
        }
    }
}

/// One fit setting: what `fit` is given.
#[derive(Debug, Clone)]
pub struct Setting {
    /// The structure search.
    pub spec: SearchSpec,
    /// The multiple-model and output-error settings; an empty schedule with no output error is
    /// the least-squares single model.
    pub multi: MultiSpec,
}

/// The stage of the grid a setting belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Least squares, exhaustive search.
    LeastSquares,
    /// Least squares, greedy selection.
    Greedy,
    /// Least squares, greedy selection with the control's delayed copy in the dictionary.
    ControlNonlinearity,
    /// The best setting with wider order ranges.
    WiderOrders,
    /// Output error.
    OutputError,
    /// Multiple models.
    Modes,
}

/// What became of a setting.
#[derive(Debug)]
pub enum Outcome {
    /// Scored by cross-validation.
    Scored(CvScore),
    /// Its fit failed.
    Failed(MultiFitError),
    /// Not started: the budget was spent.
    Skipped,
    /// Started, and stopped when the budget was spent.
    Stopped,
}

/// Cancels a structure search once its instant has passed (never without one).
struct Deadline(Option<Instant>);

impl Progress for Deadline {
    fn expect(&self, _steps: u64, _what: &str) {}

    fn tick(&self) {}

    fn cancelled(&self) -> bool {
        self.0.is_some_and(|d| Instant::now() >= d)
    }
}

/// A row of the leaderboard.
#[derive(Debug)]
pub struct Entry {
    /// Its stage.
    pub stage: Stage,
    /// The setting.
    pub setting: Setting,
    /// Its score, or why it has none.
    pub outcome: Outcome,
    /// Time spent scoring it.
    pub seconds: f64,
}

impl Entry {
    /// `(J_cv, parameters)` if scored, else `(∞, 0)`.
    fn score(&self) -> (f64, usize) {
        match &self.outcome {
            Outcome::Scored(s) => (s.j, s.params),
            _ => (f64::INFINITY, 0),
        }
    }
}

/// The leaderboard and the winner.
#[derive(Debug)]
pub struct AutoResult {
    /// Every setting of the grid in the order tried.
    pub entries: Vec<Entry>,
    /// The index of the winner in `entries`.
    pub chosen: usize,
    /// The held-out blocks `B`.
    pub blocks: usize,
}

impl AutoResult {
    /// The winning setting.
    pub fn setting(&self) -> Option<&Setting> {
        self.entries.get(self.chosen).map(|e| &e.setting)
    }
}

/// Why the settings search found no setting.
#[derive(Debug, Error)]
pub enum AutoError {
    /// The search range itself is wrong (a column, an order range).
    #[error(transparent)]
    Identify(#[from] IdentifyError),
    /// The record is too short for the protocol.
    #[error(transparent)]
    TooShort(#[from] TooShort),
    /// The budget was spent before the first setting was scored.
    #[error(
        "a budget of {} s is too small: the first setting took {needed:.3} s to score; give a budget of at least that",
        crate::text::Short(*budget)
    )]
    Budget {
        /// The budget, seconds.
        budget: f64,
        /// Time the first setting took, seconds.
        needed: f64,
    },
    /// A schedule column is named twice.
    #[error("schedule column '{column}' is named twice: give each scheduling variable once")]
    RepeatedSchedule {
        /// The column.
        column: String,
    },
    /// Every setting failed or diverged; the first failure.
    #[error("no setting could be scored ({failed} failed, {diverged} diverged){}", first.as_ref().map(|e| format!("; the first failure: {e}")).unwrap_or_default())]
    NoSetting {
        /// Settings whose fit failed.
        failed: usize,
        /// Settings scored whose held-out free run left the finite range.
        diverged: usize,
        /// The first failure.
        first: Option<Box<MultiFitError>>,
    },
}

/// Runs the settings search of the module documentation on `data`. `progress` counts settings.
///
/// ```
/// use mmnarx::identify::data::Dataset;
/// use mmnarx::identify::search::OrderRange;
/// use mmnarx::settings_search::{AutoSpec, Outcome, run};
/// // a record of y(k) = 0.5 y(k-1) + u(k-1) written to a CSV file, as a user's log would be
/// let dir = std::env::temp_dir().join(format!("mmnarx-doc-auto-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// let (mut csv, mut y) = (String::from("u,y\n"), 0.0);
/// for k in 0..1000 {
///     let u = ((k * 7919 % 13) as f64 - 6.0) / 6.0;
///     csv.push_str(&format!("{u},{y}\n"));
///     y = 0.5 * y + u;
/// }
/// std::fs::write(dir.join("train.csv"), csv)?;
/// let data = Dataset::load(&dir.join("train.csv"))?;
/// std::fs::remove_dir_all(&dir)?;
/// let auto = AutoSpec {
///     base: mmnarx::identify::search::SearchSpec {
///         n: OrderRange::single(1), p: OrderRange::new(0, 1)?, nk: OrderRange::single(1),
///         ..AutoSpec::new("y", "u", false).base
///     },
///     ..AutoSpec::new("y", "u", false)
/// };
/// let found = run(&data, &auto, &())?;
/// // every setting of the grid tried, the winner predicting the held-out blocks exactly
/// let winner = &found.entries[found.chosen];
/// let Outcome::Scored(score) = &winner.outcome else { panic!("the winner is scored") };
/// assert!(score.j < 1e-9, "J_cv {}", score.j);
/// assert!(found.entries.len() > 1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run(
    data: &Dataset,
    auto: &AutoSpec,
    progress: &dyn Progress,
) -> Result<AutoResult, AutoError> {
    let started = Instant::now();
    let named_before =
        |(i, c): &(usize, &String)| auto.schedule.get(..*i).is_some_and(|s| s.contains(c));
    if let Some((_, column)) = auto.schedule.iter().enumerate().find(named_before) {
        return Err(AutoError::RepeatedSchedule {
            column: column.clone(),
        });
    }
    let first = least_squares(auto);
    let copy = control_copy(auto);
    let origin = grid_lag(auto, &first, copy.as_deref())?;
    let records = data.records();
    if let Some((record, rows)) = records.too_short(origin).filter(|_| records.count() > 1) {
        return Err(IdentifyError::RecordTooShort {
            record: record.to_owned(),
            rows,
            lag: origin,
        }
        .into());
    }
    let with_copy;
    let data = match &copy {
        Some(inputs) if inputs.iter().any(|c| data.column(c).is_err()) => {
            let mut copied = data.clone();
            let names: Vec<&str> = inputs.iter().map(String::as_str).collect();
            copied.derive_delayed(&names).map_err(IdentifyError::from)?;
            with_copy = copied;
            &with_copy
        }
        _ => data,
    };
    let folds = blocks(data.len(), origin, records.count())?;
    // a record with nothing to identify is refused once, not by every setting
    let probe = Problem::new(&SearchSpec {
        smax: 1,
        ..auto.base.clone()
    })?;
    check_varies(&probe, &probe.columns(data)?)?;
    let mut board = Board {
        data,
        folds,
        origin,
        budget: auto.budget,
        started,
        entries: Vec::new(),
        progress,
    };
    progress.expect(
        first.len() as u64 + 2 + u64::from(copy.is_some()),
        "settings",
    );
    for setting in first {
        board.score(Stage::LeastSquares, setting)?;
    }
    if let Some(best) = board.best() {
        board.score(Stage::Greedy, greedy(auto, &best))?;
    }
    if let (Some(copy), Some(best)) = (&copy, board.best()) {
        board.score(Stage::ControlNonlinearity, nonlinear_control(copy, &best))?;
    }
    let widened = board
        .best_scored()
        .and_then(|(best, score)| wider(auto, best, score));
    if let Some(setting) = widened {
        progress.expect(1, "settings");
        board.score(Stage::WiderOrders, setting)?;
    }
    if let Some(best) = board.best() {
        board.score(Stage::OutputError, output_error(&best))?;
    }
    if let (false, Some(best)) = (auto.schedule.is_empty(), board.best_entry()) {
        let settings = zoned(auto, &best.0, best.1, data.len());
        progress.expect(settings.len() as u64, "settings");
        for setting in settings {
            board.score(Stage::Modes, setting)?;
        }
    }
    let scores: Vec<(f64, usize)> = board.entries.iter().map(Entry::score).collect();
    let Some(chosen) = choose(&scores) else {
        let diverged = board
            .entries
            .iter()
            .filter(|e| matches!(e.outcome, Outcome::Scored(_)))
            .count();
        let mut failed = board
            .entries
            .into_iter()
            .filter_map(|e| match e.outcome {
                Outcome::Failed(f) => Some(f),
                _ => None,
            })
            .peekable();
        let first = failed.next().map(Box::new);
        return Err(AutoError::NoSetting {
            failed: usize::from(first.is_some()) + failed.count(),
            diverged,
            first,
        });
    };
    Ok(AutoResult {
        entries: board.entries,
        chosen,
        blocks: folds,
    })
}

/// The settings scored so far.
struct Board<'a> {
    data: &'a Dataset,
    folds: usize,
    /// The blocks are cut from the rows after this one.
    origin: usize,
    budget: Duration,
    started: Instant,
    entries: Vec<Entry>,
    progress: &'a dyn Progress,
}

impl Board<'_> {
    /// Scores `setting` (or skips it once the budget is spent) and adds it to the board.
    fn score(&mut self, stage: Stage, setting: Setting) -> Result<(), AutoError> {
        let first = self.entries.is_empty();
        if !first && self.started.elapsed() >= self.budget {
            self.entries.push(Entry {
                stage,
                setting,
                outcome: Outcome::Skipped,
                seconds: 0.0,
            });
            return Ok(());
        }
        let t = Instant::now();
        // a setting after the first is stopped where the budget is spent
        let deadline = Deadline((!first).then(|| self.started + self.budget));
        let outcome = match cross_validate_from(
            self.data,
            &setting.spec,
            &setting.multi,
            (self.folds, self.origin),
            &deadline,
        ) {
            Ok(score) => Outcome::Scored(score),
            Err(MultiFitError::Identify(IdentifyError::Cancelled)) => Outcome::Stopped,
            Err(e) => Outcome::Failed(e),
        };
        let seconds = t.elapsed().as_secs_f64();
        self.progress.tick();
        if first && matches!(outcome, Outcome::Scored(_)) && self.started.elapsed() > self.budget {
            return Err(AutoError::Budget {
                budget: self.budget.as_secs_f64(),
                needed: self.started.elapsed().as_secs_f64(),
            });
        }
        self.entries.push(Entry {
            stage,
            setting,
            outcome,
            seconds,
        });
        Ok(())
    }

    /// The best setting so far with its parameter count.
    fn best_entry(&self) -> Option<(Setting, usize)> {
        self.best_scored()
            .map(|(setting, score)| (setting.clone(), score.params))
    }

    /// The best setting so far with its score.
    fn best_scored(&self) -> Option<(&Setting, &CvScore)> {
        let scores: Vec<(f64, usize)> = self.entries.iter().map(Entry::score).collect();
        let e = self.entries.get(choose(&scores)?)?;
        match &e.outcome {
            Outcome::Scored(score) => Some((&e.setting, score)),
            _ => None,
        }
    }

    /// The best setting so far.
    fn best(&self) -> Option<Setting> {
        self.best_entry().map(|(s, _)| s)
    }
}

/// A single-model setting: the search `spec`, least squares unless `output_error`.
fn single(spec: SearchSpec, search: SearchKind, output_error: Option<OutputError>) -> Setting {
    Setting {
        spec,
        multi: MultiSpec {
            schedule: Vec::new(),
            local: LocalFit::default(),
            joint_nk: false,
            search,
            output_error,
        },
    }
}

/// `I ∪ {y}`: the given inputs with the output added if absent.
fn with_output(base: &SearchSpec) -> Vec<String> {
    let mut inputs = base.inputs.clone();
    if !inputs.contains(&base.y) {
        inputs.push(base.y.clone());
    }
    inputs
}

/// Stage 1 of the module documentation.
fn least_squares(auto: &AutoSpec) -> Vec<Setting> {
    let base = &auto.base;
    let mut dictionaries = vec![(base.inputs.clone(), 1)];
    if !base.inputs.is_empty() {
        dictionaries.push((base.inputs.clone(), 2));
    }
    dictionaries.push((with_output(base), 2));
    dictionaries.push((with_output(base), 3));
    // inputs that name the output make `I` and `I ∪ {y}` the same dictionary
    dictionaries.dedup();
    [false, true]
        .into_iter()
        .flat_map(|intercept| {
            dictionaries.iter().map(move |(inputs, smax)| {
                let spec = SearchSpec {
                    inputs: inputs.clone(),
                    smax: *smax,
                    intercept,
                    ..base.clone()
                };
                single(spec, SearchKind::Exhaustive, None)
            })
        })
        .collect()
}

/// Stage 2: greedy selection over `I ∪ {y}`, `s_max = 4`, with `best`'s intercept.
fn greedy(auto: &AutoSpec, best: &Setting) -> Setting {
    let spec = SearchSpec {
        inputs: with_output(&auto.base),
        smax: 4,
        intercept: best.spec.intercept,
        ..auto.base.clone()
    };
    single(spec, SearchKind::Greedy(Greedy::default()), None)
}

/// The dictionary of stage 3, `I ∪ {y, u@1}`, or `None` when the stage does not run: for an
/// invertible model (a controller cannot invert a model that reads the control's copy) or when
/// `I` already holds a delayed copy of `u`.
fn control_copy(auto: &AutoSpec) -> Option<Vec<String>> {
    let base = &auto.base;
    let holds_copy = base.inputs.iter().any(|name| is_copy_of(name, &base.u));
    if base.invertible || holds_copy {
        return None;
    }
    let mut inputs = with_output(base);
    inputs.push(format!("{}@1", base.u));
    Some(inputs)
}

/// Stage 3: greedy selection over `inputs` ([`control_copy`]) with `s_max = 3` and `best`'s
/// intercept, over the shared range.
fn nonlinear_control(inputs: &[String], best: &Setting) -> Setting {
    let spec = SearchSpec {
        inputs: inputs.to_vec(),
        smax: 3,
        ..best.spec.clone()
    };
    single(spec, SearchKind::Greedy(Greedy::default()), None)
}

/// Stage 4: `best` with the orders of [`AutoSpec::wider`] and its chosen delay, if its chosen
/// structure (in `score`) has `n` or `p` at the top of the shared range.
fn wider(auto: &AutoSpec, best: &Setting, score: &CvScore) -> Option<Setting> {
    let wider = auto.wider?;
    let chosen = score.structure?;
    let base = &auto.base;
    let at_top = chosen.n >= base.n.max || chosen.p >= base.p.max;
    let reaches_further = wider.n.max > base.n.max || wider.p.max > base.p.max;
    if !(at_top && reaches_further) {
        return None;
    }
    let mut setting = best.clone();
    setting.spec.n = wider.n;
    setting.spec.p = wider.p;
    setting.spec.nk = OrderRange::single(chosen.nk);
    Some(setting)
}

/// The largest lag any setting of the grid may reach: stage 1's settings `first`, stage 3's
/// dictionary `copy`, and the orders of stage 4 with every delay of the shared range. The lag
/// depends on the orders, the delays and the inputs' delayed copies only, so it is taken from
/// specs of degree 1 (whose dictionaries stay small whatever the inputs).
fn grid_lag(
    auto: &AutoSpec,
    first: &[Setting],
    copy: Option<&[String]>,
) -> Result<usize, IdentifyError> {
    let linear = |spec: &SearchSpec| SearchSpec {
        smax: 1,
        ..spec.clone()
    };
    let widest = SearchSpec {
        inputs: copy.map_or_else(|| auto.base.inputs.clone(), <[String]>::to_vec),
        ..linear(&auto.base)
    };
    let mut specs: Vec<SearchSpec> = first.iter().map(|s| linear(&s.spec)).collect();
    if let Some(w) = auto.wider {
        specs.push(SearchSpec {
            n: w.n,
            p: w.p,
            ..widest.clone()
        });
    }
    specs.push(widest);
    specs
        .iter()
        .map(|spec| Problem::new(spec).map(|p| p.lag))
        .try_fold(0, |a, l| l.map(|l| a.max(l)))
}

/// Stage 5: `best` with output error.
fn output_error(best: &Setting) -> Setting {
    let mut setting = best.clone();
    setting.multi.output_error = Some(OutputError::default());
    setting
}

/// Stage 6: `best` (with `params` parameters) over `K = 2 … K_max` zones per schedule column.
fn zoned(auto: &AutoSpec, best: &Setting, params: usize, rows: usize) -> Vec<Setting> {
    let axes = u32::try_from(auto.schedule.len()).unwrap_or(u32::MAX);
    let most = MAX_MODES.min(rows / needed_samples(params.max(1)));
    let locals: &[LocalFit] = if best.multi.output_error.is_some() {
        &[LocalFit::Weighted]
    } else {
        &[LocalFit::Weighted, LocalFit::Hard]
    };
    (2..)
        .take_while(|k: &usize| k.checked_pow(axes).is_some_and(|m| m <= most))
        .flat_map(|k| {
            locals.iter().map(move |&local| {
                let mut setting = best.clone();
                setting.multi.schedule = auto
                    .schedule
                    .iter()
                    .map(|column| ScheduleSpec {
                        column: column.clone(),
                        zones: Zones::Auto(k),
                        buffer: None,
                    })
                    .collect();
                setting.multi.local = local;
                // the controller inverts at one delay: a model for control has one for all modes
                setting.multi.joint_nk = auto.joint_nk || auto.base.invertible;
                setting
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(inputs: &[&str]) -> AutoSpec {
        let mut auto = AutoSpec::new("y", "u", false);
        auto.base.inputs = inputs.iter().map(|s| s.to_string()).collect();
        auto
    }

    fn dictionaries(auto: &AutoSpec) -> Vec<(bool, Vec<String>, u32)> {
        least_squares(auto)
            .into_iter()
            .map(|s| (s.spec.intercept, s.spec.inputs, s.spec.smax))
            .collect()
    }

    #[test]
    fn stage_one_is_intercept_off_then_on_over_four_dictionaries() {
        let d = dictionaries(&spec(&["a"]));
        let a = || vec!["a".to_string()];
        let ay = || vec!["a".to_string(), "y".to_string()];
        assert_eq!(
            d,
            vec![
                (false, a(), 1),
                (false, a(), 2),
                (false, ay(), 2),
                (false, ay(), 3),
                (true, a(), 1),
                (true, a(), 2),
                (true, ay(), 2),
                (true, ay(), 3),
            ]
        );
        // no inputs: ARX, then y in the polynomial with s_max 2 and 3
        let d = dictionaries(&spec(&[]));
        assert_eq!(d.len(), 6);
        assert_eq!(d[0], (false, vec![], 1));
        assert_eq!(d[1], (false, vec!["y".to_string()], 2));
    }

    #[test]
    fn stage_four_stops_at_six_modes_or_at_the_rows_a_mode_needs() {
        let mut auto = spec(&[]);
        auto.schedule = vec!["y".into()];
        let best = single(auto.base.clone(), SearchKind::Exhaustive, None);
        // 10 parameters need 30 rows a mode: 100 rows allow 3 modes, 10⁵ rows the cap of 6
        let ks = |rows| -> Vec<(usize, LocalFit)> {
            zoned(&auto, &best, 10, rows)
                .iter()
                .map(|s| match s.multi.schedule[0].zones {
                    Zones::Auto(k) => (k, s.multi.local),
                    _ => (0, s.multi.local),
                })
                .collect()
        };
        let w = LocalFit::Weighted;
        let h = LocalFit::Hard;
        assert_eq!(ks(100), vec![(2, w), (2, h), (3, w), (3, h)]);
        assert_eq!(ks(100_000).len(), 10);
        assert!(ks(59).is_empty());
        // two axes: K² modes
        auto.schedule.push("u".into());
        assert_eq!(zoned(&auto, &best, 10, 100_000).len(), 2);
        // output error: the weighted start only
        let oe = output_error(&best);
        assert_eq!(zoned(&auto, &oe, 10, 100_000).len(), 1);
    }
}
