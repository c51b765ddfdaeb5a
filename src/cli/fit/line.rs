//! The `--json` line of `mmnarx fit`: one serialisable type per kind of fit (single model,
//! multiple model) and the leaderboard of `--auto`, built from the library's results.

use std::path::Path;

use serde::Serialize;

use mmnarx::identify::model::{ErrorKind, LocalModel};
use mmnarx::identify::search::{SearchKind, SearchResult, SearchSpec};
use mmnarx::json_float;
use mmnarx::schedule::select::CvScore;
use mmnarx::schedule::spec::{ModeReport, MultiResult, MultiSpec, Start};
use mmnarx::settings_search::{AutoResult, Outcome};

use super::{range_flags, setting_flags, stage_name};
use crate::cli::output::serialize_num_opt;

/// What the line of a single model and the line of a mode tell of a local model: its orders,
/// its terms and its indices (5).
#[derive(Serialize)]
struct ModelLine {
    n: usize,
    p: usize,
    nk: usize,
    l: usize,
    terms: Vec<String>,
    #[serde(with = "json_float")]
    kappa: f64,
    #[serde(rename = "J", with = "json_float")]
    j: f64,
    #[serde(with = "json_float")]
    e_m: f64,
    #[serde(with = "json_float")]
    eta: f64,
}

impl ModelLine {
    fn new(model: &LocalModel) -> Self {
        let (s, ix) = (model.structure, model.indices);
        Self {
            n: s.n,
            p: s.p,
            nk: s.nk,
            l: s.l,
            terms: model.term_names(),
            kappa: ix.kappa,
            j: ix.j,
            e_m: ix.e_m,
            eta: model.eta(),
        }
    }
}

/// The line of a single-model fit.
#[derive(Serialize)]
pub struct SingleLine<'a> {
    search: &'static str,
    #[serde(flatten)]
    model_line: ModelLine,
    intercept: bool,
    theta: &'a [f64],
    error: ErrorKind,
    scored_samples: usize,
    candidates: usize,
    refitted: bool,
    seconds: f64,
    model: &'a Path,
    #[serde(skip_serializing_if = "Option::is_none")]
    auto: Option<AutoLine>,
}

impl<'a> SingleLine<'a> {
    /// The line of `result`, a search of kind `kind` written to `out` in `seconds`.
    pub fn new(
        kind: SearchKind,
        result: &'a SearchResult,
        (seconds, out): (f64, &'a Path),
        auto: Option<AutoLine>,
    ) -> Self {
        let model = &result.model;
        Self {
            search: kind.name(),
            model_line: ModelLine::new(model),
            intercept: model.structure.intercept,
            theta: &model.theta,
            error: model.indices.error,
            scored_samples: model.indices.samples,
            candidates: result.leaderboard.len(),
            refitted: result.refitted,
            seconds,
            model: out,
            auto,
        }
    }
}

/// One mode of a multiple-model line.
#[derive(Serialize)]
struct ModeLine<'a> {
    range: &'a str,
    samples: f64,
    #[serde(flatten)]
    model_line: ModelLine,
}

impl<'a> ModeLine<'a> {
    fn new(model: &LocalModel, report: &'a ModeReport) -> Self {
        Self {
            range: &report.description,
            samples: report.samples,
            model_line: ModelLine::new(model),
        }
    }
}

/// The output-error settings of a multiple-model line: shrinkage and start concern the modes,
/// so a single model's is the empty object.
#[derive(Serialize)]
struct OutputErrorLine {
    #[serde(skip_serializing_if = "Option::is_none")]
    shrink: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    from: Option<&'static str>,
}

/// The line of a multiple-model (or output-error) fit.
#[derive(Serialize)]
pub struct MultiLine<'a> {
    search: &'static str,
    output_error: Option<OutputErrorLine>,
    modes: Vec<ModeLine<'a>>,
    zones: &'a [Vec<f64>],
    buffers: &'a [f64],
    #[serde(rename = "J", with = "json_float")]
    j: f64,
    #[serde(with = "json_float")]
    e_m: f64,
    scored_samples: usize,
    refitted: bool,
    seconds: f64,
    model: &'a Path,
    output_error_kept_start: Option<String>,
    output_error_iterations: Option<usize>,
    #[serde(rename = "cv_J", serialize_with = "serialize_num_opt")]
    cv_j: Option<f64>,
    #[serde(serialize_with = "serialize_num_opt")]
    cv_e_m: Option<f64>,
    cv_samples: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    auto: Option<AutoLine>,
}

impl<'a> MultiLine<'a> {
    /// The line of `result`, fitted as `multi` says, scored by `cv`, written to `out` in
    /// `seconds`.
    pub fn new(
        multi: &MultiSpec,
        result: &'a MultiResult,
        cv: Option<CvScore>,
        (seconds, out): (f64, &'a Path),
        auto: Option<AutoLine>,
    ) -> Self {
        let modes = !multi.schedule.is_empty();
        let output_error = multi.output_error.map(|oe| OutputErrorLine {
            shrink: modes.then_some(oe.shrink),
            from: modes.then_some(match oe.start {
                Start::Global => "global",
                Start::Modes => "modes",
            }),
        });
        Self {
            search: multi.search.name(),
            output_error,
            modes: (result.model.modes().iter().zip(&result.modes))
                .map(|(m, r)| ModeLine::new(m, r))
                .collect(),
            zones: &result.boundaries,
            buffers: &result.buffers,
            j: result.j,
            e_m: result.e_m,
            scored_samples: result.samples,
            refitted: result.refitted,
            seconds,
            model: out,
            output_error_kept_start: result.rejected.as_ref().map(|why| why.to_string()),
            output_error_iterations: multi.output_error.map(|_| result.iterations),
            cv_j: cv.map(|c| c.j),
            cv_e_m: cv.map(|c| c.e_m),
            cv_samples: cv.map(|c| c.samples),
            auto,
        }
    }
}

/// One setting of the `--auto` leaderboard.
#[derive(Serialize)]
struct SettingLine {
    stage: &'static str,
    flags: String,
    status: &'static str,
    #[serde(rename = "cv_J", serialize_with = "serialize_num_opt")]
    cv_j: Option<f64>,
    #[serde(serialize_with = "serialize_num_opt")]
    cv_e_m: Option<f64>,
    params: Option<usize>,
    seconds: f64,
    reason: Option<String>,
}

/// The leaderboard of `--auto`, the `auto` object of the line.
#[derive(Serialize)]
pub struct AutoLine {
    blocks: usize,
    range: String,
    chosen: usize,
    flags: Option<String>,
    settings: Vec<SettingLine>,
}

impl AutoLine {
    /// The leaderboard of `found` within the shared range of `shared`.
    pub fn new(found: &AutoResult, shared: &SearchSpec) -> Self {
        let settings = found
            .entries
            .iter()
            .map(|e| {
                let (status, score) = match &e.outcome {
                    Outcome::Scored(c) => ("scored", Some(*c)),
                    Outcome::Failed(_) => ("failed", None),
                    Outcome::Skipped => ("skipped", None),
                    Outcome::Stopped => ("stopped", None),
                };
                SettingLine {
                    stage: stage_name(e.stage),
                    flags: setting_flags(&e.setting, shared),
                    status,
                    cv_j: score.map(|c| c.j),
                    cv_e_m: score.map(|c| c.e_m),
                    params: score.map(|c| c.params),
                    seconds: e.seconds,
                    reason: match &e.outcome {
                        Outcome::Failed(why) => Some(why.to_string()),
                        _ => None,
                    },
                }
            })
            .collect();
        Self {
            blocks: found.blocks,
            range: range_flags(shared),
            chosen: found.chosen,
            flags: found
                .entries
                .get(found.chosen)
                .map(|e| setting_flags(&e.setting, shared)),
            settings,
        }
    }
}
