//! Byte identity of the fitting engine: a fixed list of fits (single and multiple models, hard and
//! weighted local fits, automatic, grid and split schedules, greedy searches, output-error fits,
//! the engine demo's fits and the cross-validation scores) whose model files must equal, byte
//! for byte, the golden copies under `tests/golden/`.
//!
//! The data are the shipped Cascaded Tanks records (`tests/data/cascaded_tanks/`) and the
//! built-in engine and tanks plants. A refactor of the engine that changes any model file fails
//! here; a deliberate change of results regenerates the golden files with
//! `MMNARX_BLESS=1 cargo test --release --test model_identity`.

use std::path::{Path, PathBuf};

use mmnarx::identify::data::Dataset;
use mmnarx::identify::metrics::KappaWeights;
use mmnarx::identify::model::ErrorKind;
use mmnarx::identify::search::{
    Greedy, OrderRange, SearchKind, SearchSpec, Validation, greedy_search, search,
};
use mmnarx::model_file::{self, ModelBody};
use mmnarx::plants::{engine, tanks};
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::schedule::select::{CvScore, RollingOrigin, cross_validate, rolling_origin};
use mmnarx::schedule::spec::{
    LocalFit, MultiResult, MultiSpec, OutputError, ScheduleSpec, Start, Zones,
};

/// The shipped Cascaded Tanks record `name`.
fn cascaded(name: &str) -> Dataset {
    Dataset::load(&Path::new("tests/data/cascaded_tanks").join(name)).unwrap()
}

/// Open-loop identification data of the default engine (seed 1), as the demo fits it.
fn engine_data(samples: usize) -> Dataset {
    engine::identification_data(&engine::EngineConfig::default(), 1, samples).unwrap()
}

/// Cascaded Tanks settings: inputs `y`, s_max 2, orders up to `n`, `p`, an intercept, κ on
/// accuracy only.
fn tanks_spec(n: usize, p: usize) -> SearchSpec {
    SearchSpec {
        inputs: vec!["y".into()],
        n: OrderRange::new(1, n).unwrap(),
        p: OrderRange::new(0, p).unwrap(),
        intercept: true,
        kappa: KappaWeights {
            k1: 1.0,
            k2: 1.0,
            k3: 0.0,
        },
        ..SearchSpec::new("y", "u")
    }
}

/// One axis of a schedule.
fn axis(column: &str, zones: Zones, buffer: Option<f64>) -> ScheduleSpec {
    ScheduleSpec {
        column: column.into(),
        zones,
        buffer,
    }
}

/// Least-squares multiple-model settings over `schedule`.
fn multi(schedule: Vec<ScheduleSpec>, local: LocalFit) -> MultiSpec {
    MultiSpec {
        schedule,
        local,
        joint_nk: false,
        search: SearchKind::Exhaustive,
        output_error: None,
    }
}

/// `multi` fitted on the free-run error from `start` with shrinkage `shrink`.
fn output_error(multi: MultiSpec, start: Start, shrink: f64) -> MultiSpec {
    MultiSpec {
        output_error: Some(OutputError {
            start,
            shrink,
            ..OutputError::default()
        }),
        ..multi
    }
}

/// The model file text of `body`, as `model_file::save` writes it.
fn file_text(name: &str, body: &ModelBody) -> String {
    let dir = std::env::temp_dir().join(format!("mmnarx-identity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.json"));
    model_file::save(&path, body).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).ok();
    text
}

/// The model file of a multiple-model fit (a single model when it has no schedule, as `mmnarx fit`
/// writes it).
fn multi_file(name: &str, found: MultiResult, spec: &MultiSpec) -> String {
    let body = if spec.schedule.is_empty() {
        ModelBody::single(found.model.modes()[0].clone())
    } else {
        ModelBody::multiple(found.model)
    };
    file_text(name, &body)
}

/// A cross-validation score, every number in shortest round-trip form.
fn score_text(score: CvScore) -> String {
    format!(
        "{{\"j\": {:?}, \"e_m\": {:?}, \"samples\": {}}}\n",
        score.j, score.e_m, score.samples
    )
}

/// A fit of the list and the text it produces.
type Case = (&'static str, fn() -> String);

fn single_exhaustive() -> String {
    let found = search(
        &cascaded("train.csv"),
        &tanks_spec(4, 4),
        Validation::Fraction(0.3),
        &|| {},
    )
    .unwrap();
    file_text("single_exhaustive", &ModelBody::single(found.model))
}

fn single_greedy() -> String {
    let spec = SearchSpec {
        smax: 4,
        ..tanks_spec(3, 3)
    };
    let greedy = Greedy {
        max_terms: Some(6),
        ..Greedy::default()
    };
    let found = greedy_search(
        &cascaded("train.csv"),
        &spec,
        Validation::Fraction(0.3),
        greedy,
        &|| {},
    )
    .unwrap();
    file_text("single_greedy", &ModelBody::single(found.model))
}

fn single_prediction_separate_record() -> String {
    let spec = SearchSpec {
        error: ErrorKind::Prediction,
        ..tanks_spec(3, 3)
    };
    let test = cascaded("test.csv");
    let found = search(
        &cascaded("train.csv"),
        &spec,
        Validation::Data(&test),
        &|| {},
    )
    .unwrap();
    file_text(
        "single_prediction_separate_record",
        &ModelBody::single(found.model),
    )
}

fn fit(name: &str, data: &Dataset, spec: &SearchSpec, m: &MultiSpec, v: Validation) -> String {
    let found = fit_multi(data, spec, m, v, &|| {}).unwrap();
    multi_file(name, found, m)
}

fn multi_weighted() -> String {
    let m = multi(
        vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
        LocalFit::Weighted,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "multi_weighted",
        &cascaded("train.csv"),
        &tanks_spec(3, 3),
        &m,
        tail,
    )
}

fn multi_hard() -> String {
    let m = multi(
        vec![axis("y", Zones::Given(vec![5.0, 7.5]), Some(0.3))],
        LocalFit::Hard,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "multi_hard",
        &cascaded("train.csv"),
        &tanks_spec(2, 2),
        &m,
        tail,
    )
}

fn multi_auto_in_sample() -> String {
    let m = multi(vec![axis("y", Zones::Auto(3), None)], LocalFit::Weighted);
    let data = cascaded("train.csv");
    fit(
        "multi_auto_in_sample",
        &data,
        &tanks_spec(2, 2),
        &m,
        Validation::InSample,
    )
}

/// The built-in tanks plant on a grid of the lower level and the valve opening, one input delay
/// for all modes, scored on a record of its own.
fn multi_grid_joint_nk() -> String {
    let config = tanks::TanksConfig::default();
    let train = tanks::identification_data(&config, 3, 3000).unwrap();
    let val = tanks::identification_data(&config, 4, 1000).unwrap();
    let spec = SearchSpec {
        inputs: vec!["valve".into()],
        carried: vec![],
        n: OrderRange::new(1, 2).unwrap(),
        p: OrderRange::new(0, 1).unwrap(),
        nk: OrderRange::new(1, 2).unwrap(),
        intercept: true,
        ..SearchSpec::new("level", "u")
    };
    let m = MultiSpec {
        joint_nk: true,
        ..multi(
            vec![
                axis("level", Zones::Auto(2), None),
                axis("valve", Zones::Auto(2), None),
            ],
            LocalFit::Weighted,
        )
    };
    fit(
        "multi_grid_joint_nk",
        &train,
        &spec,
        &m,
        Validation::Data(&val),
    )
}

fn multi_greedy_modes() -> String {
    let m = MultiSpec {
        search: SearchKind::Greedy(Greedy {
            max_terms: Some(4),
            ..Greedy::default()
        }),
        ..multi(
            vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
            LocalFit::Hard,
        )
    };
    let spec = SearchSpec {
        smax: 3,
        ..tanks_spec(2, 2)
    };
    let tail = Validation::Fraction(0.3);
    fit(
        "multi_greedy_modes",
        &cascaded("train.csv"),
        &spec,
        &m,
        tail,
    )
}

fn multi_split() -> String {
    let m = multi(
        vec![axis("y", Zones::Split(3), Some(0.3))],
        LocalFit::Weighted,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "multi_split",
        &cascaded("train.csv"),
        &tanks_spec(2, 1),
        &m,
        tail,
    )
}

fn output_error_single() -> String {
    let m = output_error(multi(vec![], LocalFit::Weighted), Start::Global, 0.01);
    let tail = Validation::Fraction(0.3);
    fit(
        "output_error_single",
        &cascaded("train.csv"),
        &tanks_spec(2, 2),
        &m,
        tail,
    )
}

fn output_error_global() -> String {
    let m = output_error(
        multi(
            vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
            LocalFit::Weighted,
        ),
        Start::Global,
        0.1,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "output_error_global",
        &cascaded("train.csv"),
        &tanks_spec(2, 2),
        &m,
        tail,
    )
}

fn output_error_modes() -> String {
    let m = output_error(
        multi(
            vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
            LocalFit::Weighted,
        ),
        Start::Modes,
        0.01,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "output_error_modes",
        &cascaded("train.csv"),
        &tanks_spec(2, 2),
        &m,
        tail,
    )
}

fn output_error_split() -> String {
    let m = output_error(
        multi(
            vec![axis("y", Zones::Split(2), Some(1.0))],
            LocalFit::Weighted,
        ),
        Start::Global,
        0.01,
    );
    let tail = Validation::Fraction(0.3);
    fit(
        "output_error_split",
        &cascaded("train.csv"),
        &tanks_spec(2, 1),
        &m,
        tail,
    )
}

/// The demo's Table 1 setting on the paper's boundaries: torque zones, buffer 12 N·m, weighted
/// local fits, one delay, invertible candidates.
fn demo_multi() -> MultiSpec {
    MultiSpec {
        joint_nk: true,
        ..multi(
            vec![axis(
                "torque",
                Zones::Given(engine::TORQUE_ZONES.to_vec()),
                Some(12.0),
            )],
            LocalFit::Weighted,
        )
    }
}

/// The rows of the demo's short run.
const DEMO_ROWS: usize = 10_000;

fn demo_table1() -> String {
    let tail = Validation::Fraction(0.3);
    let spec = mmnarx::demo::search_spec();
    fit(
        "demo_table1",
        &engine_data(DEMO_ROWS),
        &spec,
        &demo_multi(),
        tail,
    )
}

fn demo_table1_auto() -> String {
    let m = MultiSpec {
        schedule: vec![axis("torque", Zones::Auto(5), Some(8.0))],
        ..demo_multi()
    };
    let tail = Validation::Fraction(0.3);
    let spec = mmnarx::demo::search_spec();
    fit("demo_table1_auto", &engine_data(DEMO_ROWS), &spec, &m, tail)
}

fn demo_output_error() -> String {
    let m = output_error(demo_multi(), Start::Modes, 0.0);
    let tail = Validation::Fraction(0.3);
    let spec = mmnarx::demo::search_spec();
    fit(
        "demo_output_error",
        &engine_data(DEMO_ROWS),
        &spec,
        &m,
        tail,
    )
}

fn demo_single() -> String {
    let found = search(
        &engine_data(DEMO_ROWS),
        &mmnarx::demo::search_spec(),
        Validation::Fraction(0.3),
        &|| {},
    )
    .unwrap();
    file_text("demo_single", &ModelBody::single(found.model))
}

fn rolling_origin_score() -> String {
    let m = multi(
        vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
        LocalFit::Weighted,
    );
    let cv = RollingOrigin {
        folds: 3,
        first: 0.5,
        inner: 0.3,
    };
    score_text(rolling_origin(&cascaded("train.csv"), &tanks_spec(2, 2), &m, cv).unwrap())
}

fn blocked_cv_global() -> String {
    let m = output_error(
        multi(
            vec![axis("y", Zones::Split(2), Some(1.0))],
            LocalFit::Weighted,
        ),
        Start::Global,
        0.01,
    );
    score_text(cross_validate(&cascaded("train.csv"), &tanks_spec(2, 1), &m, 4).unwrap())
}

fn blocked_cv_modes() -> String {
    let m = output_error(
        multi(
            vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))],
            LocalFit::Weighted,
        ),
        Start::Modes,
        0.01,
    );
    score_text(cross_validate(&cascaded("train.csv"), &tanks_spec(2, 2), &m, 4).unwrap())
}

/// Every fit of the list, by the name of its golden file.
const CASES: [Case; 20] = [
    ("single_exhaustive", single_exhaustive),
    ("single_greedy", single_greedy),
    (
        "single_prediction_separate_record",
        single_prediction_separate_record,
    ),
    ("multi_weighted", multi_weighted),
    ("multi_hard", multi_hard),
    ("multi_auto_in_sample", multi_auto_in_sample),
    ("multi_grid_joint_nk", multi_grid_joint_nk),
    ("multi_greedy_modes", multi_greedy_modes),
    ("multi_split", multi_split),
    ("output_error_single", output_error_single),
    ("output_error_global", output_error_global),
    ("output_error_modes", output_error_modes),
    ("output_error_split", output_error_split),
    ("demo_table1", demo_table1),
    ("demo_table1_auto", demo_table1_auto),
    ("demo_output_error", demo_output_error),
    ("demo_single", demo_single),
    ("rolling_origin_score", rolling_origin_score),
    ("blocked_cv_global", blocked_cv_global),
    ("blocked_cv_modes", blocked_cv_modes),
];

fn golden(name: &str) -> PathBuf {
    Path::new("tests/golden").join(format!("{name}.json"))
}

#[test]
fn every_model_file_is_byte_identical_to_its_golden_copy() {
    let bless = std::env::var_os("MMNARX_BLESS").is_some();
    let mut differ = Vec::new();
    for (name, case) in CASES {
        let text = case();
        let path = golden(name);
        if bless {
            std::fs::create_dir_all("tests/golden").unwrap();
            std::fs::write(&path, &text).unwrap();
        }
        let same = std::fs::read_to_string(&path).is_ok_and(|g| g == text);
        println!("{name:36} {}", if same { "identical" } else { "DIFFERS" });
        if !same {
            differ.push(name);
        }
    }
    println!(
        "{} of {} files byte-identical",
        CASES.len() - differ.len(),
        CASES.len()
    );
    assert!(
        differ.is_empty(),
        "model files differ from tests/golden/: {differ:?}"
    );
}
