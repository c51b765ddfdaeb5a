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
use std::sync::atomic::{AtomicUsize, Ordering};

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
use mmnarx::schedule::spec::{LocalFit, MultiSpec, OutputError, ScheduleSpec, Start, Zones};

/// The shipped Cascaded Tanks training record.
fn cascaded() -> Dataset {
    Dataset::load(Path::new("tests/data/cascaded_tanks/train.csv")).unwrap()
}

/// The rows of the demo's short run.
const DEMO_ROWS: usize = 10_000;

/// Open-loop identification data of the default engine (seed 1), as the demo fits it.
fn engine_data() -> Dataset {
    engine::identification_data(&engine::EngineConfig::default(), 1, DEMO_ROWS).unwrap()
}

/// The last 30 % of the record held out.
const TAIL: Validation<'static> = Validation::Fraction(0.3);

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

/// The Cascaded Tanks level split at 6 V, buffer 0.5 V.
fn at_six() -> Vec<ScheduleSpec> {
    vec![axis("y", Zones::Given(vec![6.0]), Some(0.5))]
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

/// Weighted settings over `schedule` fitted on the free-run error from `start`, shrinkage
/// `shrink`.
fn output_error(schedule: Vec<ScheduleSpec>, start: Start, shrink: f64) -> MultiSpec {
    MultiSpec {
        output_error: Some(OutputError {
            start,
            shrink,
            ..OutputError::default()
        }),
        ..multi(schedule, LocalFit::Weighted)
    }
}

/// The demo's Table 1 setting on the paper's boundaries: torque zones, buffer 12 N·m, weighted
/// local fits, one delay for all modes.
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

/// The model file text of `body`, as `model_file::save` writes it.
fn file_text(body: &ModelBody) -> String {
    static FILES: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!("mmnarx-identity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{}.json", FILES.fetch_add(1, Ordering::Relaxed)));
    model_file::save(&path, body).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).ok();
    text
}

/// The model file of a single search's winner.
fn single(found: mmnarx::identify::search::SearchResult) -> String {
    file_text(&ModelBody::single(found.model))
}

/// The model file of `multi` fitted on `data` (a single model when it has no schedule, as
/// `mmnarx fit` writes it).
fn fit(data: &Dataset, spec: &SearchSpec, multi: &MultiSpec, v: Validation) -> String {
    let found = fit_multi(data, spec, multi, v, &()).unwrap();
    let body = if multi.schedule.is_empty() {
        ModelBody::single(found.model.modes()[0].clone())
    } else {
        ModelBody::multiple(found.model)
    };
    file_text(&body)
}

/// [`fit`] on the Cascaded Tanks record with its tail held out.
fn tanks_fit(spec: SearchSpec, multi: MultiSpec) -> String {
    fit(&cascaded(), &spec, &multi, TAIL)
}

/// A cross-validation score, every number in shortest round-trip form.
fn score_text(score: CvScore) -> String {
    format!(
        "{{\"j\": {:?}, \"e_m\": {:?}, \"samples\": {}}}\n",
        score.j, score.e_m, score.samples
    )
}

/// The built-in tanks plant on a grid of the lower level and the valve opening, one input delay
/// for all modes, scored on a record of its own.
fn grid_joint_nk() -> String {
    let config = tanks::TanksConfig::default();
    let train = tanks::identification_data(&config, 3, 3000).unwrap();
    let val = tanks::identification_data(&config, 4, 1000).unwrap();
    let spec = SearchSpec {
        inputs: vec!["valve".into()],
        n: OrderRange::new(1, 2).unwrap(),
        p: OrderRange::new(0, 1).unwrap(),
        nk: OrderRange::new(1, 2).unwrap(),
        intercept: true,
        ..SearchSpec::new("level", "u")
    };
    let grid = vec![
        axis("level", Zones::Auto(2), None),
        axis("valve", Zones::Auto(2), None),
    ];
    let m = MultiSpec {
        joint_nk: true,
        ..multi(grid, LocalFit::Weighted)
    };
    fit(&train, &spec, &m, Validation::Data(&val))
}

/// A fit of the list and the text it produces.
type Case = (&'static str, fn() -> String);

/// Every fit of the list, by the name of its golden file.
const CASES: [Case; 20] = [
    ("single_exhaustive", || {
        single(search(&cascaded(), &tanks_spec(4, 4), TAIL, &()).unwrap())
    }),
    ("single_greedy", || {
        let spec = SearchSpec {
            smax: 4,
            ..tanks_spec(3, 3)
        };
        let greedy = Greedy {
            max_terms: Some(6),
            ..Greedy::default()
        };
        single(greedy_search(&cascaded(), &spec, TAIL, greedy, &()).unwrap())
    }),
    ("single_prediction_separate_record", || {
        let spec = SearchSpec {
            error: ErrorKind::Prediction,
            ..tanks_spec(3, 3)
        };
        let test = Dataset::load(Path::new("tests/data/cascaded_tanks/test.csv")).unwrap();
        single(search(&cascaded(), &spec, Validation::Data(&test), &()).unwrap())
    }),
    ("multi_weighted", || {
        tanks_fit(tanks_spec(3, 3), multi(at_six(), LocalFit::Weighted))
    }),
    ("multi_hard", || {
        let zones = vec![axis("y", Zones::Given(vec![5.0, 7.5]), Some(0.3))];
        tanks_fit(tanks_spec(2, 2), multi(zones, LocalFit::Hard))
    }),
    ("multi_auto_in_sample", || {
        let m = multi(vec![axis("y", Zones::Auto(3), None)], LocalFit::Weighted);
        fit(&cascaded(), &tanks_spec(2, 2), &m, Validation::InSample)
    }),
    ("multi_grid_joint_nk", grid_joint_nk),
    ("multi_greedy_modes", || {
        let spec = SearchSpec {
            smax: 3,
            ..tanks_spec(2, 2)
        };
        let greedy = Greedy {
            max_terms: Some(4),
            ..Greedy::default()
        };
        let m = MultiSpec {
            search: SearchKind::Greedy(greedy),
            ..multi(at_six(), LocalFit::Hard)
        };
        tanks_fit(spec, m)
    }),
    ("multi_split", || {
        let zones = vec![axis("y", Zones::Split(3), Some(0.3))];
        tanks_fit(tanks_spec(2, 1), multi(zones, LocalFit::Weighted))
    }),
    ("output_error_single", || {
        tanks_fit(tanks_spec(2, 2), output_error(vec![], Start::Global, 0.01))
    }),
    ("output_error_global", || {
        tanks_fit(tanks_spec(2, 2), output_error(at_six(), Start::Global, 0.1))
    }),
    ("output_error_modes", || {
        tanks_fit(tanks_spec(2, 2), output_error(at_six(), Start::Modes, 0.01))
    }),
    ("output_error_split", || {
        let zones = vec![axis("y", Zones::Split(2), Some(1.0))];
        tanks_fit(tanks_spec(2, 1), output_error(zones, Start::Global, 0.01))
    }),
    ("demo_table1", || {
        fit(
            &engine_data(),
            &mmnarx::demo::search_spec(),
            &demo_multi(),
            TAIL,
        )
    }),
    ("demo_table1_auto", || {
        let m = MultiSpec {
            schedule: vec![axis("torque", Zones::Auto(5), Some(8.0))],
            ..demo_multi()
        };
        fit(&engine_data(), &mmnarx::demo::search_spec(), &m, TAIL)
    }),
    ("demo_output_error", || {
        let m = MultiSpec {
            output_error: Some(OutputError {
                start: Start::Modes,
                shrink: 0.0,
                ..OutputError::default()
            }),
            ..demo_multi()
        };
        fit(&engine_data(), &mmnarx::demo::search_spec(), &m, TAIL)
    }),
    ("demo_single", || {
        single(search(&engine_data(), &mmnarx::demo::search_spec(), TAIL, &()).unwrap())
    }),
    ("rolling_origin_score", || {
        let cv = RollingOrigin {
            folds: 3,
            first: 0.5,
            inner: 0.3,
        };
        let m = multi(at_six(), LocalFit::Weighted);
        score_text(rolling_origin(&cascaded(), &tanks_spec(2, 2), &m, cv).unwrap())
    }),
    ("blocked_cv_global", || {
        let zones = vec![axis("y", Zones::Split(2), Some(1.0))];
        let m = output_error(zones, Start::Global, 0.01);
        score_text(cross_validate(&cascaded(), &tanks_spec(2, 1), &m, 4).unwrap())
    }),
    ("blocked_cv_modes", || {
        let m = output_error(at_six(), Start::Modes, 0.01);
        score_text(cross_validate(&cascaded(), &tanks_spec(2, 2), &m, 4).unwrap())
    }),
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
