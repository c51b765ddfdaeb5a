//! `mmnarx fit`: the structure search on a CSV log, written to a model file.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};

use mmnarx::identify::IdentifyError;
use mmnarx::identify::data::Dataset;
use mmnarx::identify::metrics::KappaWeights;
use mmnarx::identify::model::ErrorKind;
use mmnarx::identify::search::{self, OrderRange, SearchKind, SearchSpec, SpecError, Validation};
use mmnarx::model_file::{self, ModelBody};
use mmnarx::schedule::local_fit;
use mmnarx::schedule::select::{CvScore, RollingOrigin, cross_validate, rolling_origin};
use mmnarx::schedule::spec::{
    LocalFit, MultiFitError, MultiResult, MultiSpec, OutputError, ScheduleSpec, Start, Zones,
};
use mmnarx::settings_search::{self, AutoResult, AutoSpec, Outcome, Setting, Stage};
use mmnarx::text::{Short, shell_word};

use super::output::{self, LateProgress, json_line, parse_list, say, tell};
use line::{AutoLine, MultiLine, SingleLine};

mod line;

/// Simulation or prediction errors.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ErrorArg {
    /// Free-run simulation (default).
    Simulation,
    /// One-step-ahead prediction.
    Prediction,
}

/// How the structure is searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SearchArg {
    /// Every (nk, p, n, l): the first l terms of d_f (the paper's search, default).
    Exhaustive,
    /// Per (nk, p, n), greedy forward selection of a subset of d_f by validation kappa.
    Greedy,
}

/// Which rows a mode is fitted on.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LocalArg {
    /// The rows inside the mode's zone.
    Hard,
    /// All rows weighted by the mode's salience (default).
    Weighted,
}

/// Where the modes of an output-error fit start.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FromArg {
    /// Every mode a copy of the refined global model (default; short records).
    Global,
    /// Each mode's own structure search and least-squares fit (long records).
    Modes,
}

/// The flags `--auto` chooses itself.
const AUTO_CONFLICTS: [&str; 19] = [
    "smax",
    "intercept",
    "no_intercept",
    "error",
    "validation",
    "validation_fraction",
    "in_sample",
    "no_refit",
    "search",
    "max_terms",
    "min_gain",
    "zones",
    "buffer",
    "local",
    "cv",
    "output_error",
    "least_squares",
    "shrink",
    "output_error_from",
];

#[derive(Debug, Args)]
pub struct FitArgs {
    /// Training data: CSV with a header row (.csv or .csv.gz). Repeat for several records (the
    /// same columns in each): fitted together, no regressor spanning two, each record's first
    /// rows (the largest lag) its own initial condition; the validation fraction is the last
    /// part of the records in the order given.
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// Output column to model.
    #[arg(long)]
    y: String,
    /// Control column (the model is affine in it).
    #[arg(long)]
    u: String,
    /// Further signals entering the polynomial input terms, comma-separated (may name the
    /// output column for a full polynomial NARX). `NAME@D` is input NAME delayed by D samples,
    /// so that products across lags (u(k-1)·u(k-2)) can enter; not for the output, and a model
    /// with delayed copies is for simulation, not for `mmnarx control`.
    #[arg(long, value_delimiter = ',')]
    inputs: Vec<String>,
    /// Output lags n, as MIN..MAX or N [default: 1..3; with --auto 1..4].
    #[arg(long)]
    n: Option<String>,
    /// Input lags p, as MIN..MAX or P [default: 0..3; with --auto 0..4].
    #[arg(long)]
    p: Option<String>,
    /// Input delay nk in samples, as MIN..MAX or NK [default: 1; with --auto 0..3, or 1..4
    /// with --invertible].
    #[arg(long)]
    nk: Option<String>,
    /// Largest degree of the polynomial input terms.
    #[arg(long, default_value_t = 2)]
    smax: u32,
    /// Add a constant term (the default; kept as an explicit choice).
    #[arg(long, overrides_with = "no_intercept")]
    intercept: bool,
    /// No constant term (the paper's model). The later of --intercept and --no-intercept wins.
    #[arg(long, overrides_with = "intercept")]
    no_intercept: bool,
    /// κ weights K1,K2,K3 of κ = K1/J + K2/e_m + K3·η [default: 1,1,1; with --auto 1,1,0].
    #[arg(long)]
    kappa: Option<String>,
    /// Errors κ is scored with.
    #[arg(long, value_enum, default_value = "simulation")]
    error: ErrorArg,
    /// Score κ on this separate record. Repeat for several (the same columns in each): each
    /// free run restarts from its own first rows, the errors pooled.
    #[arg(long, conflicts_with_all = ["validation_fraction", "in_sample"])]
    validation: Vec<PathBuf>,
    /// Score κ on the last fraction F of the record.
    #[arg(long, conflicts_with = "in_sample")]
    validation_fraction: Option<f64>,
    /// Score κ on the training data itself (the paper's reading).
    #[arg(long)]
    in_sample: bool,
    /// Keep the winner fitted on the training part only.
    #[arg(long)]
    no_refit: bool,
    /// For control: reject candidates whose inverse is unstable (non-minimum-phase at some
    /// training operating point); the controller inverts the model.
    #[arg(long)]
    invertible: bool,
    /// Structure search: exhaustive over prefixes of d_f, or greedy term selection.
    #[arg(long, value_enum, default_value = "exhaustive")]
    search: SearchArg,
    /// With --search greedy: stop at this many dictionary terms (default: no limit).
    #[arg(long, value_name = "N")]
    max_terms: Option<usize>,
    /// With --search greedy: add a term only if it raises kappa by more than this fraction.
    #[arg(long, value_name = "F")]
    min_gain: Option<f64>,
    /// Allow p < n − 1 (the paper requires p ≥ n − 1).
    #[arg(long)]
    no_order_rule: bool,
    /// Fit a multiple model scheduled on these columns (the output, the control or an input),
    /// comma-separated.
    #[arg(long, value_delimiter = ',')]
    schedule: Vec<String>,
    /// Boundaries Z1,Z2,…, auto:K (k-means) or split:K (placed where they lower the training
    /// free-run error most), once per schedule column (write --zones=-0.4,0.4 for negative
    /// values).
    #[arg(long, allow_hyphen_values = true)]
    zones: Vec<String>,
    /// Buffers DZ[,DZ…], one per schedule column (default: a quarter of the narrowest zone).
    #[arg(long, allow_hyphen_values = true)]
    buffer: Option<String>,
    /// Local fits: hard (rows inside the mode) or weighted by salience [default: weighted]. They
    /// are the per-mode least-squares fits: with --least-squares, or as the output-error fit's
    /// start with --output-error-from modes.
    #[arg(long, value_enum)]
    local: Option<LocalArg>,
    /// One input delay nk for all modes, chosen by the summed kappa (for control).
    #[arg(long)]
    joint_nk: bool,
    /// Also score this multiple-model setting by rolling-origin free-run validation over the
    /// training record: K held-out windows after its first half, each predicted by a model
    /// fitted on the rows before it (compare settings by this J_cv). With --output-error:
    /// blocked cross-validation, each of K blocks held out once.
    #[arg(long, value_name = "K")]
    cv: Option<usize>,
    /// Fit the parameters on the free-run (output) error by Levenberg–Marquardt, from the
    /// least-squares estimate (the default; kept as an explicit choice). With --schedule every
    /// mode starts as the refined global model (the per-mode structure search is not run) or,
    /// with --output-error-from modes, as its own least-squares fit, and is shrunk toward that
    /// start by --shrink.
    #[arg(long, overrides_with = "least_squares")]
    output_error: bool,
    /// Keep the least-squares estimate (the paper's fit): no output-error refinement. The later
    /// of --output-error and --least-squares wins.
    #[arg(long, overrides_with = "output_error")]
    least_squares: bool,
    /// With --output-error and --schedule: the shrinkage μ of the modes toward their start
    /// (0: free modes; large: the start kept).
    #[arg(long, value_name = "MU")]
    shrink: Option<f64>,
    /// With --output-error and --schedule: where the modes start and what they are shrunk
    /// toward.
    #[arg(long, value_enum, value_name = "FROM")]
    output_error_from: Option<FromArg>,
    /// Choose the dictionary, s_max, intercept, search, output error and (with --schedule) the
    /// zones and local fit by blocked cross-validation of the free run on this record
    /// (docs/auto.md); --n, --p, --nk, --kappa set the range every setting shares.
    #[arg(long, conflicts_with_all = AUTO_CONFLICTS)]
    auto: bool,
    /// With --auto: settings are started while the time spent is below SECONDS.
    #[arg(
        long,
        value_name = "SECONDS",
        requires = "auto",
        allow_hyphen_values = true
    )]
    budget: Option<f64>,
    /// Where to write the model (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object as the last stdout line.
    #[arg(long)]
    json: bool,
}

impl FitArgs {
    /// The structure search `--search` (with `--max-terms`, `--min-gain`) asks for.
    fn search(&self) -> SearchKind {
        match self.search {
            SearchArg::Exhaustive => SearchKind::Exhaustive,
            SearchArg::Greedy => SearchKind::Greedy(search::Greedy {
                max_terms: self.max_terms,
                min_gain: self.min_gain.unwrap_or(search::Greedy::default().min_gain),
            }),
        }
    }

    /// `--kappa`, or `default` if it is not given.
    fn kappa(&self, default: KappaWeights) -> anyhow::Result<KappaWeights> {
        let Some(text) = &self.kappa else {
            return Ok(default);
        };
        let k = parse_list(text, "--kappa")?;
        anyhow::ensure!(
            k.len() == 3 && k.iter().all(|v| *v >= 0.0) && k.iter().any(|v| *v > 0.0),
            "--kappa takes three non-negative weights K1,K2,K3, not all zero (with κ = 0 for every candidate the winner would be arbitrary)"
        );
        Ok(KappaWeights {
            k1: k[0],
            k2: k[1],
            k3: k[2],
        })
    }

    /// `spec` with `--inputs`, `--n`, `--p`, `--nk`, `--kappa`, `--no-order-rule` and
    /// `--invertible` where given.
    fn ranges(&self, mut spec: SearchSpec) -> anyhow::Result<SearchSpec> {
        // `--inputs ""` means none; an empty name inside a list is a typo (`map,,speed`, `map,`)
        anyhow::ensure!(
            self.inputs.len() < 2 || self.inputs.iter().all(|s| !s.is_empty()),
            "--inputs {}: an empty column name in the list",
            self.inputs.join(",")
        );
        spec.inputs = self
            .inputs
            .iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect();
        let range = |given: &Option<String>, default: OrderRange, flag: &str| match given {
            Some(text) => OrderRange::parse(text).with_context(|| flag.to_owned()),
            None => Ok(default),
        };
        spec.n = range(&self.n, spec.n, "--n")?;
        spec.p = range(&self.p, spec.p, "--p")?;
        spec.nk = range(&self.nk, spec.nk, "--nk")?;
        spec.kappa = self.kappa(spec.kappa)?;
        spec.order_rule = !self.no_order_rule;
        spec.invertible = self.invertible;
        Ok(spec)
    }

    /// The settings search these arguments ask for (`--auto`).
    fn auto(&self) -> anyhow::Result<AutoSpec> {
        let mut auto = AutoSpec::new(&self.y, &self.u, self.invertible);
        auto.base = self.ranges(auto.base)?;
        if self.n.is_some() || self.p.is_some() {
            // the user's orders are the range of every setting
            auto.wider = None;
        }
        auto.schedule = self
            .schedule
            .iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect();
        auto.joint_nk = self.joint_nk;
        anyhow::ensure!(
            !self.joint_nk || !auto.schedule.is_empty(),
            "--joint-nk needs --schedule"
        );
        if let Some(b) = self.budget {
            anyhow::ensure!(
                b.is_finite() && b > 0.0 && b <= 1e9,
                "--budget {}: give a number of seconds above 0 and at most 1e9",
                Short(b)
            );
            auto.budget = std::time::Duration::from_secs_f64(b);
        }
        Ok(auto)
    }

    /// The search settings these arguments ask for.
    pub fn spec(&self) -> anyhow::Result<SearchSpec> {
        let mut spec = self.ranges(SearchSpec {
            n: OrderRange::new(1, 3)?,
            p: OrderRange::new(0, 3)?,
            nk: OrderRange::single(1),
            kappa: KappaWeights::default(),
            ..SearchSpec::new(&self.y, &self.u)
        })?;
        spec.smax = self.smax;
        spec.intercept = !self.no_intercept;
        spec.error = match self.error {
            ErrorArg::Simulation => ErrorKind::Simulation,
            ErrorArg::Prediction => ErrorKind::Prediction,
        };
        spec.refit = !self.no_refit;
        Ok(spec)
    }

    /// The columns to read from the data file.
    pub fn columns(&self) -> Vec<&str> {
        let mut cols = vec![self.y.as_str(), self.u.as_str()];
        for c in self.inputs.iter().chain(&self.schedule) {
            if !c.is_empty() && !cols.contains(&c.as_str()) {
                cols.push(c);
            }
        }
        cols
    }

    /// The output-error settings; none with `--least-squares`.
    fn output_error(&self) -> anyhow::Result<Option<OutputError>> {
        if self.least_squares {
            anyhow::ensure!(
                self.shrink.is_none() && self.output_error_from.is_none(),
                "--shrink and --output-error-from concern the output-error fit, not --least-squares"
            );
            return Ok(None);
        }
        anyhow::ensure!(
            (self.shrink.is_none() && self.output_error_from.is_none())
                || !self.schedule.is_empty(),
            "--shrink and --output-error-from need --schedule (they concern the modes)"
        );
        let start = match self.output_error_from {
            Some(FromArg::Modes) => Start::Modes,
            Some(FromArg::Global) | None => Start::Global,
        };
        Ok(Some(OutputError {
            start,
            shrink: self.shrink.unwrap_or(OutputError::default().shrink),
            ..OutputError::default()
        }))
    }

    /// The multiple-model settings, if `--schedule` (or `--output-error`: a single model through
    /// the same fit) was given.
    pub fn multi(&self) -> anyhow::Result<Option<MultiSpec>> {
        let output_error = self.output_error()?;
        if self.schedule.is_empty() {
            anyhow::ensure!(
                self.zones.is_empty()
                    && self.buffer.is_none()
                    && !self.joint_nk
                    && self.local.is_none(),
                "--zones, --buffer, --joint-nk and --local need --schedule"
            );
            anyhow::ensure!(
                self.cv.is_none() || output_error.is_some(),
                "--cv needs --schedule or the output-error fit (not --least-squares)"
            );
            return Ok(output_error.map(|oe| MultiSpec {
                schedule: Vec::new(),
                local: LocalFit::default(),
                joint_nk: false,
                search: self.search(),
                output_error: Some(oe),
            }));
        }
        anyhow::ensure!(
            self.zones.len() == self.schedule.len(),
            "{} schedule columns but {} --zones: give one --zones per schedule column",
            self.schedule.len(),
            self.zones.len()
        );
        let buffers: Vec<Option<f64>> = match &self.buffer {
            None => vec![None; self.schedule.len()],
            Some(b) => {
                let b = parse_list(b, "--buffer")?;
                anyhow::ensure!(
                    b.len() == self.schedule.len(),
                    "{} schedule columns but {} buffers",
                    self.schedule.len(),
                    b.len()
                );
                b.into_iter().map(Some).collect()
            }
        };
        let schedule = self
            .schedule
            .iter()
            .zip(&self.zones)
            .zip(buffers)
            .map(|((column, z), buffer)| {
                let zones = match Zones::parse_placed(z) {
                    Some(placed) => placed.map_err(|e| anyhow::anyhow!("--zones {e}"))?,
                    None => Zones::Given(parse_list(z, "--zones")?),
                };
                Ok(ScheduleSpec {
                    column: column.clone(),
                    zones,
                    buffer,
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        anyhow::ensure!(
            self.local.is_none()
                || output_error
                    .as_ref()
                    .is_none_or(|oe| oe.start == Start::Modes),
            "--local sets the per-mode least-squares fits, which the output-error fit from the global model does not run: add --least-squares or --output-error-from modes"
        );
        Ok(Some(MultiSpec {
            schedule,
            local: match self.local {
                Some(LocalArg::Hard) => LocalFit::Hard,
                Some(LocalArg::Weighted) | None => LocalFit::Weighted,
            },
            joint_nk: self.joint_nk,
            search: self.search(),
            output_error,
        }))
    }
}

/// `mmnarx fit`: [`fit`], library errors followed by the flags they concern.
pub fn run(args: FitArgs) -> anyhow::Result<()> {
    fit(args).map_err(with_flags)
}

/// `e`, followed by the flags of the settings when it is a library error that asks for other
/// settings.
fn with_flags(e: anyhow::Error) -> anyhow::Error {
    let spec = match (
        e.downcast_ref::<IdentifyError>(),
        e.downcast_ref::<MultiFitError>(),
    ) {
        (Some(IdentifyError::Spec(s)), _)
        | (_, Some(MultiFitError::Identify(IdentifyError::Spec(s)))) => s,
        _ => return e,
    };
    let flags = match spec {
        SpecError::OrderRule { .. } => "--p, or --no-order-rule",
        SpecError::DictionaryTooLarge { .. }
        | SpecError::TooManyRegressors { .. }
        | SpecError::TooManyCandidates => "--n, --p, --nk, --smax, --inputs",
        _ => return e,
    };
    anyhow::anyhow!("{e} (flags: {flags})")
}

/// The records `paths` (each with the delayed copies among `columns` derived on its own rows),
/// laid end to end ([`Dataset::concat`]).
pub fn load_records(paths: &[PathBuf], columns: &[&str]) -> anyhow::Result<Dataset> {
    let records = paths
        .iter()
        .map(|p| Dataset::load_with_delayed(p, columns))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Dataset::concat(records)?)
}

/// `mmnarx fit`.
fn fit(args: FitArgs) -> anyhow::Result<()> {
    let mut inputs = output::data_inputs(&args.data);
    inputs.extend(
        args.validation
            .iter()
            .map(|v| ("--validation", Some(v.as_path()))),
    );
    output::ensure_out_dir(&args.out)?;
    output::ensure_not_an_input(&args.out, &inputs)?;
    output::ensure_distinct("--data", &args.data)?;
    output::ensure_distinct("--validation", &args.validation)?;
    if args.auto {
        let auto = args.auto()?;
        let columns = auto.columns();
        let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
        let data = load_records(&args.data, &columns)?;
        return fit_auto(&args, &data, &auto);
    }
    // clap's `requires = "auto"` does not hold when a flag that conflicts with --auto is given
    anyhow::ensure!(args.budget.is_none(), "--budget needs --auto");
    let spec = args.spec()?;
    let columns = args.columns();
    let data = load_records(&args.data, &columns)?;
    let validation_data = if args.validation.is_empty() {
        None
    } else {
        Some(load_records(&args.validation, &columns)?)
    };
    let validation = match (&validation_data, args.validation_fraction, args.in_sample) {
        (Some(v), _, _) => Validation::Data(v),
        (None, _, true) => Validation::InSample,
        (None, f, false) => Validation::Fraction(f.unwrap_or(0.3)),
    };
    let kind = args.search();
    anyhow::ensure!(
        kind != SearchKind::Exhaustive || (args.max_terms.is_none() && args.min_gain.is_none()),
        "--max-terms and --min-gain need --search greedy"
    );
    let multi = args.multi()?;
    let fitted = Fitted {
        spec: &spec,
        search: kind,
        multi: multi.as_ref(),
        validation,
        auto: None,
    };
    fit_with(&args, &data, fitted)
}

/// What [`fit_with`] fits: the settings, and the leaderboard of `--auto` for the JSON line.
struct Fitted<'a> {
    spec: &'a SearchSpec,
    search: SearchKind,
    multi: Option<&'a MultiSpec>,
    validation: Validation<'a>,
    auto: Option<AutoLine>,
}

/// `mmnarx fit --auto`: the settings search, its leaderboard, then the chosen setting's fit.
fn fit_auto(args: &FitArgs, data: &Dataset, auto: &AutoSpec) -> anyhow::Result<()> {
    let progress = LateProgress::new();
    let found = settings_search::run(data, auto, &progress);
    progress.finish();
    let found = found?;
    let setting = found
        .setting()
        .context("the settings search chose no setting")?;
    let board = AutoLine::new(&found, &auto.base);
    if !args.json {
        print_leaderboard(&found, &auto.base)?;
        if let Some(e) = found.entries.get(found.chosen) {
            say!(
                "chosen: {}; fitted on the whole record:\n",
                chosen_command(args, &e.setting)
            )?;
        }
    }
    let multi = (!setting.multi.schedule.is_empty() || setting.multi.output_error.is_some())
        .then_some(&setting.multi);
    let fitted = Fitted {
        spec: &setting.spec,
        search: setting.multi.search,
        multi,
        validation: Validation::Fraction(0.3),
        auto: Some(board),
    };
    fit_with(args, data, fitted)
}

/// The flags of the range every setting of `--auto` shares.
pub(crate) fn range_flags(spec: &SearchSpec) -> String {
    let r = |o: OrderRange| format!("{}..{}", o.min, o.max);
    let k = spec.kappa;
    format!(
        "--n {} --p {} --nk {} --kappa {},{},{}{}{}",
        r(spec.n),
        r(spec.p),
        r(spec.nk),
        k.k1,
        k.k2,
        k.k3,
        if spec.order_rule {
            ""
        } else {
            " --no-order-rule"
        },
        if spec.invertible { " --invertible" } else { "" }
    )
}

/// The flags that make `fit` fit `setting` after the flags of the shared range `shared`
/// ([`range_flags`]): its own orders where they differ (a later flag overrides an earlier one),
/// then its dictionary, intercept, search and fit.
fn setting_flags(setting: &Setting, shared: &SearchSpec) -> String {
    let spec = &setting.spec;
    let multi = &setting.multi;
    let mut f = Vec::new();
    for (flag, own, base) in [
        ("--n", spec.n, shared.n),
        ("--p", spec.p, shared.p),
        ("--nk", spec.nk, shared.nk),
    ] {
        match own {
            _ if own == base => {}
            OrderRange { min, max } if min == max => f.push(format!("{flag} {min}")),
            OrderRange { min, max } => f.push(format!("{flag} {min}..{max}")),
        }
    }
    if !spec.inputs.is_empty() {
        f.push(format!("--inputs {}", shell_word(&spec.inputs.join(","))));
    }
    f.push(format!("--smax {}", spec.smax));
    f.push(
        if spec.intercept {
            "--intercept"
        } else {
            "--no-intercept"
        }
        .to_owned(),
    );
    if let SearchKind::Greedy(_) = multi.search {
        f.push("--search greedy".to_owned());
    }
    f.push(
        if multi.output_error.is_some() {
            "--output-error"
        } else {
            "--least-squares"
        }
        .to_owned(),
    );
    if !multi.schedule.is_empty() {
        let columns: Vec<&str> = multi.schedule.iter().map(|s| s.column.as_str()).collect();
        f.push(format!("--schedule {}", shell_word(&columns.join(","))));
        for s in &multi.schedule {
            if let Zones::Auto(k) = s.zones {
                f.push(format!("--zones auto:{k}"));
            }
        }
        if multi.output_error.is_none() {
            f.push(
                match multi.local {
                    LocalFit::Hard => "--local hard",
                    LocalFit::Weighted => "--local weighted",
                }
                .to_owned(),
            );
        }
        if multi.joint_nk {
            f.push("--joint-nk".to_owned());
        }
    }
    f.join(" ")
}

/// The stage of a leaderboard row, as printed.
fn stage_name(stage: Stage) -> &'static str {
    match stage {
        Stage::LeastSquares => "least squares",
        Stage::Greedy => "greedy",
        Stage::ControlNonlinearity => "control powers",
        Stage::WiderOrders => "wider orders",
        Stage::OutputError => "output error",
        Stage::Modes => "modes",
    }
}

/// The leaderboard of `--auto`, one row per setting in the order tried.
fn print_leaderboard(found: &AutoResult, shared: &SearchSpec) -> anyhow::Result<()> {
    let range = range_flags(shared);
    let scored = found
        .entries
        .iter()
        .filter(|e| matches!(e.outcome, Outcome::Scored(_)))
        .count();
    say!(
        "settings search: {scored} of {} settings scored by blocked cross-validation of the free run ({} blocks); shared range {range}",
        found.entries.len(),
        found.blocks
    )?;
    say!(
        "  {:>3} {:<14} {:>12} {:>12} {:>7} {:>8}  setting",
        "#",
        "stage",
        "J_cv",
        "e_m",
        "params",
        "seconds"
    )?;
    for (i, e) in found.entries.iter().enumerate() {
        let mark = if i == found.chosen { " ← chosen" } else { "" };
        let flags = setting_flags(&e.setting, shared);
        match &e.outcome {
            Outcome::Scored(c) => say!(
                "  {:>3} {:<14} {:>12.6} {:>12.6} {:>7} {:>8.2}  {flags}{mark}",
                i + 1,
                stage_name(e.stage),
                c.j,
                c.e_m,
                c.params,
                e.seconds
            )?,
            Outcome::Failed(why) => say!(
                "  {:>3} {:<14} {:>12} {:>12} {:>7} {:>8.2}  {flags}: {}",
                i + 1,
                stage_name(e.stage),
                "failed",
                "",
                "",
                e.seconds,
                why
            )?,
            Outcome::Skipped => say!(
                "  {:>3} {:<14} {:>12} {:>12} {:>7} {:>8}  {flags}",
                i + 1,
                stage_name(e.stage),
                "skipped",
                "",
                "",
                ""
            )?,
            Outcome::Stopped => say!(
                "  {:>3} {:<14} {:>12} {:>12} {:>7} {:>8.2}  {flags}: stopped when the budget was spent",
                i + 1,
                stage_name(e.stage),
                "stopped",
                "",
                "",
                e.seconds
            )?,
        }
    }
    Ok(())
}

/// The `mmnarx fit` command line that fits `setting` on the records of `args` and writes it
/// where `--auto` writes it, every word quoted for the shell where it needs to be.
fn chosen_command(args: &FitArgs, setting: &Setting) -> String {
    let mut words = vec!["mmnarx fit".to_owned()];
    for path in &args.data {
        words.push(format!("--data {}", shell_word(&path.to_string_lossy())));
    }
    words.push(format!(
        "--y {} --u {}",
        shell_word(&args.y),
        shell_word(&args.u)
    ));
    words.push(range_flags(&setting.spec));
    words.push(setting_flags(setting, &setting.spec));
    words.push(format!("--out {}", shell_word(&args.out.to_string_lossy())));
    words.join(" ")
}

/// The fit `fitted` asks for, reported and written to `--out`.
fn fit_with(args: &FitArgs, data: &Dataset, fitted: Fitted<'_>) -> anyhow::Result<()> {
    let Fitted {
        spec,
        search: kind,
        multi,
        validation,
        auto,
    } = fitted;
    let start = Instant::now();
    if let Some(multi) = multi {
        return run_multi(args, data, (spec, multi), validation, start, auto);
    }
    let progress = LateProgress::new();
    let result = kind.run(data, spec, validation, &progress);
    progress.finish();
    let result = result?;
    let seconds = start.elapsed().as_secs_f64();
    model_file::save(&args.out, &ModelBody::single(result.model.clone()))?;
    if args.json {
        let line = SingleLine::new(kind, &result, (seconds, &args.out), auto);
        return json_line(&line);
    }
    print_single(args, data, (kind, validation), &result, seconds)
}

/// The human summary of a single-model fit: the winner, its indices and parameters, the top
/// of the leaderboard.
fn print_single(
    args: &FitArgs,
    data: &Dataset,
    (kind, validation): (SearchKind, Validation<'_>),
    result: &search::SearchResult,
    seconds: f64,
) -> anyhow::Result<()> {
    let model = &result.model;
    let terms = model.term_names();
    let s = model.structure;
    let ix = model.indices;
    let scored_on = match validation {
        Validation::Fraction(f) if data.records().count() > 1 => format!(
            "the last {:.0} % of the {} records",
            f * 100.0,
            data.records().count()
        ),
        Validation::Fraction(f) => format!("the last {:.0} % of the record", f * 100.0),
        Validation::Data(_) => "the validation file".to_owned(),
        Validation::InSample => "the training data (in-sample)".to_owned(),
    };
    say!(
        "best of {} {} in {seconds:.2} s: n = {}, p = {}, nk = {}, l = {}{}",
        result.leaderboard.len(),
        match kind {
            SearchKind::Exhaustive => "candidates",
            SearchKind::Greedy(_) => "greedy selections",
        },
        s.n,
        s.p,
        s.nk,
        s.l,
        if s.intercept { ", with intercept" } else { "" }
    )?;
    say!(
        "  {:?} errors on {scored_on} ({} samples): J = {:.6}, e_m = {:.6}, eta = {:.4}, kappa = {:.4}",
        ix.error,
        ix.samples,
        ix.j,
        ix.e_m,
        ix.eta,
        ix.kappa
    )?;
    if result.refitted {
        let whole = match data.records().count() {
            1 => "the whole record".to_owned(),
            n => format!("all {n} records"),
        };
        say!(
            "  parameters refitted on {whole} (eta = {:.4})",
            model.eta()
        )?;
    }
    say!("  y(k) =")?;
    for (name, theta) in terms.iter().zip(&model.theta) {
        say!("    {theta:+.6e} * {name}")?;
    }
    say!("\n  top candidates:")?;
    say!(
        "    {:>3} {:>3} {:>3} {:>3} {:>6} {:>12} {:>12} {:>12} {:>10}",
        "n",
        "p",
        "nk",
        "l",
        "params",
        "kappa",
        "J",
        "e_m",
        "eta"
    )?;
    for e in result.leaderboard.iter().take(10) {
        let st = e.structure;
        let mut note = match &e.status {
            search::Status::Scored => String::new(),
            other => format!("  {other:?}"),
        };
        if let Some(t) = &e.terms {
            note = format!("  [{}]{note}", t.join(", "));
        }
        say!(
            "    {:>3} {:>3} {:>3} {:>3} {:>6} {:>12.4} {:>12.6} {:>12.6} {:>10.4}{note}",
            st.n,
            st.p,
            st.nk,
            st.l,
            e.params,
            e.kappa,
            e.j,
            e.e_m,
            e.eta
        )?;
    }
    say!("\nmodel written to {}", args.out.display())?;
    Ok(())
}

/// `mmnarx fit` of a multiple model (or an output-error fit): fitted, scored by `--cv`, written
/// to `--out` and reported.
fn run_multi(
    args: &FitArgs,
    data: &Dataset,
    (spec, multi): (&SearchSpec, &MultiSpec),
    validation: Validation<'_>,
    start: Instant,
    auto: Option<AutoLine>,
) -> anyhow::Result<()> {
    let progress = LateProgress::new();
    let result = local_fit::fit_multi(data, spec, multi, validation, &progress);
    progress.finish();
    let result = result?;
    if let Some(why) = &result.rejected {
        tell!("warning: {why}");
    }
    let cv = match args.cv {
        Some(folds) => Some(cv_score(data, (spec, multi), validation, folds)?),
        None => None,
    };
    let seconds = start.elapsed().as_secs_f64();
    model_file::save(&args.out, &ModelBody::from_multi(result.model.clone()))?;
    if args.json {
        let line = MultiLine::new(multi, &result, cv, (seconds, &args.out), auto);
        return json_line(&line);
    }
    print_multi(args, multi, &result, cv, seconds)
}

/// `--cv folds`: the output-error fit by blocked cross-validation, a least-squares multiple
/// model by rolling-origin validation (its inner validation fraction that of `validation`).
fn cv_score(
    data: &Dataset,
    (spec, multi): (&SearchSpec, &MultiSpec),
    validation: Validation<'_>,
    folds: usize,
) -> anyhow::Result<CvScore> {
    if multi.output_error.is_some() {
        return Ok(cross_validate(data, spec, multi, folds)?);
    }
    let inner = match validation {
        Validation::Fraction(f) => f,
        _ => 0.3,
    };
    let cv = RollingOrigin {
        folds,
        first: 0.5,
        inner,
    };
    Ok(rolling_origin(data, spec, multi, cv)?)
}

/// The human summary of a multiple-model fit: the modes, the mixed indices, the cross-validation
/// score.
fn print_multi(
    args: &FitArgs,
    multi: &MultiSpec,
    result: &MultiResult,
    cv: Option<CvScore>,
    seconds: f64,
) -> anyhow::Result<()> {
    say!(
        "{} modes in {seconds:.2} s; zones {:?}, buffers {:?}",
        result.modes.len(),
        result.boundaries,
        result.buffers
    )?;
    say!(
        "  {:>4} {:<28} {:>9} {:>3} {:>3} {:>3} {:>3} {:>10} {:>10} {:>10} {:>8}",
        "mode",
        "range",
        "samples",
        "n",
        "p",
        "nk",
        "l",
        "kappa",
        "J",
        "e_m",
        "eta"
    )?;
    for (i, (m, r)) in result.model.modes().iter().zip(&result.modes).enumerate() {
        let s = m.structure;
        say!(
            "  {:>4} {:<28} {:>9.1} {:>3} {:>3} {:>3} {:>3} {:>10.4} {:>10.6} {:>10.6} {:>8.4}",
            i + 1,
            r.description,
            r.samples,
            s.n,
            s.p,
            s.nk,
            s.l,
            m.indices.kappa,
            m.indices.j,
            m.indices.e_m,
            m.eta()
        )?;
    }
    say!(
        "  mixed free-run validation ({} samples): J = {:.6}, e_m = {:.6}",
        result.samples,
        result.j,
        result.e_m
    )?;
    if multi.output_error.is_some() {
        say!(
            "  output error: {} Levenberg–Marquardt iterations{}",
            result.iterations,
            if result.refitted {
                " (fitting rows, then the whole record)"
            } else {
                ""
            }
        )?;
    }
    if let Some(c) = cv {
        let how = if multi.output_error.is_some() {
            "blocked cross-validation of the free run"
        } else {
            "rolling-origin free-run validation"
        };
        say!(
            "  {how} ({} samples): J_cv = {:.6}, e_m = {:.6}",
            c.samples,
            c.j,
            c.e_m
        )?;
    }
    say!("\nmodel written to {}", args.out.display())?;
    Ok(())
}
