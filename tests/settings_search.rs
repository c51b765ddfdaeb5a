//! The settings search of `fit --auto` (`mmnarx::settings_search`): its cross-validation score
//! against a hand computation, its choice on systems whose right setting is known, its budget and
//! its refusals.

use std::time::Duration;

use mmnarx::identify::data::Dataset;
use mmnarx::identify::search::{OrderRange, SearchKind, SearchSpec};
use mmnarx::schedule::select::cross_validate;
use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};
use mmnarx::settings_search::protocol::TooShort;
use mmnarx::settings_search::{AutoError, AutoSpec, Outcome, Stage, Wider, run};

/// A deterministic input in [-1, 1] that excites every frequency enough.
fn input(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| (((k * 7919 + k / 7 * 31) % 17) as f64 - 8.0) / 8.0)
        .collect()
}

/// Deterministic noise in [-0.5, 0.5] scaled by `a`.
fn noise(n: usize, a: f64) -> Vec<f64> {
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            a * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
        })
        .collect()
}

/// A record `name` of `n` rows, columns u (the [`input`]) and y: y is 0 on the first `from`
/// rows, then `y(k) = step(y, u, k)` plus [`noise`] of amplitude `a`.
fn record(
    name: &str,
    (n, from, a): (usize, usize, f64),
    step: impl Fn(&[f64], &[f64], usize) -> f64,
) -> Dataset {
    let u = input(n);
    let w = noise(n, a);
    let mut y = vec![0.0; n];
    for k in from..n {
        y[k] = step(&y, &u, k) + w[k];
    }
    Dataset::new(name, vec!["u".into(), "y".into()], vec![u, y]).unwrap()
}

fn least_squares_single() -> MultiSpec {
    MultiSpec {
        schedule: vec![],
        local: LocalFit::Weighted,
        joint_nk: false,
        search: SearchKind::Exhaustive,
        output_error: None,
    }
}

/// The least-squares blocked cross-validation of the ARX structure y(k) = a y(k−1) + b u(k−1)
/// equals the hand computation: per block, the 2×2 normal equations without the rows that read
/// the block, the free run over the whole record, the errors on the block, pooled.
#[test]
fn least_squares_cross_validation_matches_the_hand_computation() {
    let n = 1000;
    let u = input(n);
    let w = noise(n, 0.2);
    let mut y = vec![0.0; n];
    for k in 1..n {
        y[k] = 0.8 * y[k - 1] + 0.5 * u[k - 1] + w[k];
    }
    let data = Dataset::new(
        "arx",
        vec!["u".into(), "y".into()],
        vec![u.clone(), y.clone()],
    )
    .unwrap();
    let spec = SearchSpec {
        n: OrderRange::single(1),
        p: OrderRange::single(0),
        nk: OrderRange::single(1),
        smax: 1,
        ..SearchSpec::new("y", "u")
    };
    let folds = 4;
    let score = cross_validate(&data, &spec, &least_squares_single(), folds).unwrap();

    let lag = 1;
    let block = (n - lag) / folds;
    let mut errors = Vec::new();
    for i in 0..folds {
        let from = lag + i * block;
        let to = if i + 1 == folds { n } else { from + block };
        // normal equations over rows k ≥ 1 outside [from, to + lag)
        let (mut s11, mut s12, mut s22, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 1..n {
            if k >= from && k < to + lag {
                continue;
            }
            let (a, b) = (y[k - 1], u[k - 1]);
            s11 += a * a;
            s12 += a * b;
            s22 += b * b;
            r1 += a * y[k];
            r2 += b * y[k];
        }
        let det = s11 * s22 - s12 * s12;
        let ta = (r1 * s22 - r2 * s12) / det;
        let tb = (s11 * r2 - s12 * r1) / det;
        let mut sim = vec![0.0; n];
        sim[0] = y[0];
        for k in 1..n {
            sim[k] = ta * sim[k - 1] + tb * u[k - 1];
        }
        errors.extend((from..to).map(|k| y[k] - sim[k]));
    }
    let j = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    assert_eq!(score.samples, n - lag);
    assert_eq!(score.params, 2);
    assert!((score.j - j).abs() < 1e-9 * j, "{} vs {j}", score.j);
}

/// A noise-free polynomial NARX y(k) = 0.6 y(k−1) − 0.3 y(k−1)² + 0.5 u(k−1): the ARX settings
/// cannot reach it, the settings with the output in the dictionary do, exactly.
#[test]
fn the_search_picks_a_dictionary_that_holds_the_system() {
    let n = 1500;
    let u: Vec<f64> = input(n).iter().map(|v| 0.5 * v).collect();
    let mut y = vec![0.0; n];
    for k in 1..n {
        y[k] = 0.6 * y[k - 1] - 0.3 * y[k - 1] * y[k - 1] + 0.5 * u[k - 1];
    }
    let data = Dataset::new("narx", vec!["u".into(), "y".into()], vec![u, y]).unwrap();
    let mut auto = AutoSpec::new("y", "u", false);
    auto.base.n = OrderRange::new(1, 2).unwrap();
    auto.base.p = OrderRange::new(0, 1).unwrap();
    auto.base.nk = OrderRange::new(1, 2).unwrap();
    let found = run(&data, &auto, &()).unwrap();
    assert_eq!(found.blocks, 5);
    // stage 1 (8 settings: intercept off/on × ARX, y with s_max 2, 3; no inputs: 6), greedy,
    // the control's powers, OE (the winner's n = 1 and p = 0 are not at the range's top: no
    // wider orders)
    let stages: Vec<Stage> = found.entries.iter().map(|e| e.stage).collect();
    assert_eq!(
        stages[6..],
        [
            Stage::Greedy,
            Stage::ControlNonlinearity,
            Stage::OutputError
        ]
    );
    let j = |i: usize| match &found.entries[i].outcome {
        Outcome::Scored(s) => s.j,
        _ => f64::INFINITY,
    };
    assert!(j(0) > 1e-3, "ARX cannot fit the square: J_cv {}", j(0));
    assert!(
        j(1) < 1e-9,
        "y with s_max 2 holds the system: J_cv {}",
        j(1)
    );
    let chosen = found.setting().unwrap();
    assert!(chosen.spec.inputs.contains(&"y".to_string()));
    assert!(j(found.chosen) < 1e-9);
}

#[test]
fn a_budget_spent_before_the_first_setting_is_scored_is_an_error_naming_the_time() {
    let n = 1200;
    let u = input(n);
    let mut y = vec![0.0; n];
    for k in 1..n {
        y[k] = 0.5 * y[k - 1] + u[k - 1];
    }
    let data = Dataset::new("arx", vec!["u".into(), "y".into()], vec![u, y]).unwrap();
    let mut auto = AutoSpec::new("y", "u", false);
    auto.budget = Duration::from_nanos(1);
    let err = run(&data, &auto, &()).unwrap_err();
    let AutoError::Budget { budget, needed } = err else {
        panic!("{err}");
    };
    assert!(budget < 1e-6 && needed > budget);
    assert!(err_text(&data, &auto).contains("too small"));
}

fn err_text(data: &Dataset, auto: &AutoSpec) -> String {
    run(data, auto, &()).unwrap_err().to_string()
}

#[test]
fn a_record_too_short_for_three_blocks_is_refused_with_the_rows_it_needs() {
    let n = 500;
    let data = Dataset::new(
        "short",
        vec!["u".into(), "y".into()],
        vec![input(n), noise(n, 1.0)],
    )
    .unwrap();
    let auto = AutoSpec::new("y", "u", false);
    // the widest setting of the grid reads back max(n, p + nk) + 1 = max(8, 8 + 3) + 1 = 12 rows
    // (stage 4's orders with the copy u@1 of stage 3)
    match run(&data, &auto, &()).unwrap_err() {
        AutoError::TooShort(TooShort {
            rows, lag, needed, ..
        }) => {
            assert_eq!((rows, lag, needed), (500, 12, 612));
        }
        other => panic!("{other}"),
    }
}

/// The least-squares single setting through `fit_multi` is the structure search's own model.
#[test]
fn a_single_least_squares_setting_fits_as_the_search_does() {
    use mmnarx::identify::search::{Validation, search};
    use mmnarx::schedule::local_fit::fit_multi;
    let n = 800;
    let u = input(n);
    let w = noise(n, 0.1);
    let mut y = vec![0.0; n];
    for k in 1..n {
        y[k] = 0.6 * y[k - 1] + 0.4 * u[k - 1] + w[k];
    }
    let data = Dataset::new("arx", vec!["u".into(), "y".into()], vec![u, y]).unwrap();
    let spec = SearchSpec::new("y", "u");
    let found = search(&data, &spec, Validation::Fraction(0.3), &()).unwrap();
    let multi = fit_multi(
        &data,
        &spec,
        &least_squares_single(),
        Validation::Fraction(0.3),
        &(),
    )
    .unwrap();
    let model = &multi.model.modes()[0];
    assert_eq!(model.theta, found.model.theta);
    assert_eq!(model.structure, found.model.structure);
    assert_eq!(
        (multi.j, multi.e_m),
        (found.model.indices.j, found.model.indices.e_m)
    );
    assert_eq!(multi.modes[0].leaderboard.len(), found.leaderboard.len());
    assert!(multi.refitted && multi.boundaries.is_empty());
}

/// J_cv of entry `i`, ∞ if it was not scored.
fn cv_j(found: &mmnarx::settings_search::AutoResult, i: usize) -> f64 {
    match &found.entries[i].outcome {
        Outcome::Scored(s) => s.j,
        _ => f64::INFINITY,
    }
}

/// A Hammerstein system y(k) = 0.6 y(k−1) + 0.5 u(k−1) + 0.4 u(k−2)²: no dictionary of stages
/// 1–2 holds u² (the control enters at power ≤ 1), the control's copy u@1 does (u@1(k−1)² =
/// u(k−2)²), so stage 3 wins, and it finds the system to the noise. The record holds only u and
/// y: the search makes the copy.
#[test]
fn the_control_powers_stage_fits_a_static_input_nonlinearity() {
    let data = record("hammerstein", (1500, 2, 1e-3), |y, u, k| {
        0.6 * y[k - 1] + 0.5 * u[k - 1] + 0.4 * u[k - 2] * u[k - 2]
    });
    let mut auto = AutoSpec::new("y", "u", false);
    auto.base.n = OrderRange::single(1);
    auto.base.p = OrderRange::new(0, 1).unwrap();
    auto.base.nk = OrderRange::single(1);
    auto.wider = None;
    let found = run(&data, &auto, &()).unwrap();
    let powers = found
        .entries
        .iter()
        .position(|e| e.stage == Stage::ControlNonlinearity)
        .unwrap();
    assert_eq!(
        found.entries[powers].setting.spec.inputs,
        ["y".to_string(), "u@1".to_string()]
    );
    let before = (0..powers)
        .map(|i| cv_j(&found, i))
        .fold(f64::INFINITY, f64::min);
    // the noise is uniform on ±0.5e-3: RMS 2.9e-4
    assert!(cv_j(&found, powers) < 1e-3, "{}", cv_j(&found, powers));
    assert!(
        before > 20.0 * cv_j(&found, powers),
        "no earlier dictionary holds u²: J_cv {before}"
    );
    assert!(cv_j(&found, found.chosen) < 1e-3);
    // an invertible model never reads the copy: no such stage
    let invertible = AutoSpec {
        base: SearchSpec {
            invertible: true,
            ..auto.base.clone()
        },
        ..auto.clone()
    };
    let found = run(&data, &invertible, &()).unwrap();
    assert!(
        found
            .entries
            .iter()
            .all(|e| e.stage != Stage::ControlNonlinearity)
    );
    // nor one whose inputs already hold a copy of the control
    let mut copied = data.clone();
    copied.derive_delayed(&["u@2"]).unwrap();
    let mut with_copy = auto.clone();
    with_copy.base.inputs = vec!["u@2".into()];
    let found = run(&copied, &with_copy, &()).unwrap();
    assert!(
        found
            .entries
            .iter()
            .all(|e| e.stage != Stage::ControlNonlinearity)
    );
    assert_eq!(with_copy.columns(), ["y", "u", "u@2"]);
}

/// y(k) = 0.5 y(k−1) + u(k−1) + 0.5 u(k−7): with nk = 1 the input lags must reach p = 6, beyond
/// the shared p ≤ 3. The best setting sits at p = 3, so stage 4 searches p ≤ 6 at its delay and
/// finds the system; every setting is scored on the same rows (the blocks cut after the widest
/// lag, 1 + 6 + 1 for the copy u@1).
#[test]
fn orders_are_searched_further_when_the_best_sits_at_the_top_of_the_range() {
    let n = 1500;
    let data = record("fir", (n, 7, 1e-3), |y, u, k| {
        0.5 * y[k - 1] + u[k - 1] + 0.5 * u[k - 7]
    });
    let mut auto = AutoSpec::new("y", "u", false);
    auto.base.n = OrderRange::new(1, 2).unwrap();
    auto.base.p = OrderRange::new(0, 3).unwrap();
    auto.base.nk = OrderRange::single(1);
    auto.wider = Some(Wider {
        n: OrderRange::new(1, 2).unwrap(),
        p: OrderRange::new(0, 6).unwrap(),
    });
    let found = run(&data, &auto, &()).unwrap();
    let wider = found
        .entries
        .iter()
        .position(|e| e.stage == Stage::WiderOrders)
        .unwrap();
    let spec = &found.entries[wider].setting.spec;
    assert_eq!(
        (spec.p, spec.nk),
        (auto.wider.unwrap().p, OrderRange::single(1))
    );
    let before = (0..wider)
        .map(|i| cv_j(&found, i))
        .fold(f64::INFINITY, f64::min);
    assert!(before > 0.05, "u(k−7) is out of reach: J_cv {before}");
    assert!(cv_j(&found, wider) < 1e-3, "{}", cv_j(&found, wider));
    assert!(cv_j(&found, found.chosen) < 1e-3);
    let samples: Vec<usize> = found
        .entries
        .iter()
        .filter_map(|e| match &e.outcome {
            Outcome::Scored(s) => Some(s.samples),
            _ => None,
        })
        .collect();
    assert!(samples.iter().all(|&s| s == n - 8), "{samples:?}");
    // with the orders given (no wider range) there is no such stage
    auto.wider = None;
    let found = run(&data, &auto, &()).unwrap();
    assert!(found.entries.iter().all(|e| e.stage != Stage::WiderOrders));
}

/// With `invertible` and a schedule, every multiple-model setting shares one input delay (the
/// controller refuses modes of different delays), and no setting reads the control's copy.
#[test]
fn a_search_for_control_gives_modes_one_delay() {
    let data = record("pwa", (1500, 1, 1e-3), |y, u, k| {
        let gain = if y[k - 1] < 0.0 { 0.5 } else { 1.0 };
        0.6 * y[k - 1] + gain * u[k - 1]
    });
    let mut auto = AutoSpec::new("y", "u", true);
    auto.base.n = OrderRange::single(1);
    auto.base.p = OrderRange::new(0, 1).unwrap();
    auto.schedule = vec!["y".into()];
    let found = run(&data, &auto, &()).unwrap();
    let modes: Vec<_> = found
        .entries
        .iter()
        .filter(|e| e.stage == Stage::Modes)
        .collect();
    assert!(!modes.is_empty());
    assert!(modes.iter().all(|e| e.setting.multi.joint_nk));
    assert!(
        found
            .entries
            .iter()
            .all(|e| !e.setting.spec.inputs.iter().any(|i| i.contains('@')))
    );
    // a schedule column named twice is refused before any work
    auto.schedule = vec!["y".into(), "y".into()];
    let err = run(&data, &auto, &()).unwrap_err();
    assert!(matches!(err, AutoError::RepeatedSchedule { .. }), "{err}");
}

/// Several records: one no longer than the grid's lag is refused by name, and every record's
/// first rows count as initial conditions when the blocks are counted.
#[test]
fn several_records_are_checked_against_the_grid_lag() {
    let arx = |name: &str, n: usize| record(name, (n, 1, 0.0), |y, u, k| 0.5 * y[k - 1] + u[k - 1]);
    let auto = AutoSpec::new("y", "u", false);
    let with_tiny = Dataset::concat(vec![arx("long", 1500), arx("tiny", 12)]).unwrap();
    let err = run(&with_tiny, &auto, &()).unwrap_err().to_string();
    assert!(
        err.contains("tiny: 12 rows, too short for the largest lag 12"),
        "{err}"
    );
    // six records of 110 rows: 660 rows, but 6 × 12 initial rows leave 588 to hold out
    let six = Dataset::concat((0..6).map(|i| arx(&format!("r{i}"), 110)).collect()).unwrap();
    match run(&six, &auto, &()).unwrap_err() {
        AutoError::TooShort(TooShort {
            rows,
            needed,
            records,
            ..
        }) => assert_eq!((rows, needed, records), (660, 672, 6)),
        other => panic!("{other}"),
    }
}

/// A structure search asked to stop stops: the cross-validation of a setting returns the
/// search's `Cancelled` (the settings search lists such a setting as stopped by the budget).
#[test]
fn a_cancelled_search_stops_the_cross_validation() {
    use mmnarx::identify::IdentifyError;
    use mmnarx::progress::Progress;
    use mmnarx::schedule::select::cross_validate_from;
    use mmnarx::schedule::spec::MultiFitError;
    struct Stop;
    impl Progress for Stop {
        fn expect(&self, _steps: u64, _what: &str) {}
        fn tick(&self) {}
        fn cancelled(&self) -> bool {
            true
        }
    }
    let data = record("arx", (800, 1, 0.0), |y, u, k| 0.5 * y[k - 1] + u[k - 1]);
    let spec = SearchSpec::new("y", "u");
    let multi = least_squares_single();
    let err = cross_validate_from(&data, &spec, &multi, (4, 0), &Stop).unwrap_err();
    assert!(
        matches!(err, MultiFitError::Identify(IdentifyError::Cancelled)),
        "{err}"
    );
    // not asked to stop, the same call scores the setting
    assert!(cross_validate_from(&data, &spec, &multi, (4, 0), &()).is_ok());
    // a multiple model's per-mode searches stop the same way, naming no mode
    let modes = MultiSpec {
        schedule: vec![ScheduleSpec {
            column: "y".into(),
            zones: Zones::Auto(2),
            buffer: None,
        }],
        ..least_squares_single()
    };
    let err = cross_validate_from(&data, &spec, &modes, (4, 0), &Stop).unwrap_err();
    assert!(
        matches!(err, MultiFitError::Identify(IdentifyError::Cancelled)),
        "{err}"
    );
}
