//! The closed loop on plants the controller was not developed on: every built-in engine variant
//! and the cascaded tanks, each identified with one documented recipe, tuned by `tune` on its
//! test record (never on the plant), then run against the served plant: mixing, hierarchical
//! switching and the equally tuned PI baseline (on the engines' own production fuel map).
//!
//! The recipe (docs/plants.md), the same command line for every engine variant:
//!
//! ```sh
//! mmnarx fit --data train.csv --y lambda --u u --inputs throttle,speed,map --n 1..3 --p 0..4 \
//!     --nk 1..10 --smax 2 --schedule torque --zones auto:3 --joint-nk --invertible --out m.json
//! ```
//!
//! with `fit`'s defaults: a constant term, the parameters fitted on the free-run error.

mod common;

use std::path::Path;

use mmnarx::closed_loop::{MemoryLog, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller, Weighting};
use mmnarx::control::law::{ControlLaw, PiController};
use mmnarx::identify::data::Dataset;
use mmnarx::model_file;
use mmnarx::plants::engine::EngineConfig;
use mmnarx::plants::{builtin_variant, generate};
use mmnarx::schedule::mixing::MultiModel;
use mmnarx::tune::{MapBuilder, TuneOptions, Tuning, model_map, tune_from};

use common::cli::{json_ok, run as cli, tmp};

/// J, e_m and the longest run of samples with u at a bound.
struct Loop {
    j: f64,
    e_m: f64,
    j_u: f64,
    pinned: usize,
    y_range: (f64, f64),
}

fn close(law: &mut dyn ControlLaw, plant: &str, variant: &str, r: &[f64], b: Bounds) -> Loop {
    let mut p = builtin_variant(plant, variant, 7).unwrap();
    let mut log = MemoryLog::default();
    let s = run(p.as_mut(), law, r, 0, &mut log).unwrap();
    let tol = 1e-3 * (b.max() - b.min());
    let (mut pinned, mut run_len) = (0, 0);
    let mut y_range = (f64::INFINITY, f64::NEG_INFINITY);
    for row in log.rows() {
        let at = row.control.u <= b.min() + tol || row.control.u >= b.max() - tol;
        run_len = if at { run_len + 1 } else { 0 };
        pinned = pinned.max(run_len);
        y_range = (y_range.0.min(row.y), y_range.1.max(row.y));
    }
    Loop {
        j: s.j,
        e_m: s.e_max,
        j_u: s.j_u,
        pinned,
        y_range,
    }
}

/// Generates the plant's data, fits it with `recipe`, tunes on the test record and closes the
/// three loops: (mixing, hierarchical, PI).
fn prove(
    plant: &str,
    variant: &str,
    recipe: &[&str],
    b: Bounds,
    map: Option<&MapBuilder<'_>>,
) -> [Loop; 3] {
    let dir = tmp(&format!("{plant}-{variant}"));
    generate(plant, variant, &dir, 1).unwrap();
    let m = dir.join("m.json");
    let (train, out) = (dir.join("train.csv"), m.to_str().unwrap().to_owned());
    let mut args = vec!["fit", "--data", train.to_str().unwrap()];
    args.extend_from_slice(recipe);
    args.extend_from_slice(&["--out", &out, "--json"]);
    json_ok(&cli(&args));
    let model: MultiModel = model_file::load(&m).unwrap().into_multi();
    let r = reference(&dir.join("reference.csv"));
    let test = Dataset::load(&dir.join("test.csv")).unwrap();
    let own = model_map(&model, b);
    let tuning: Tuning = tune_from(
        &model,
        Some(&test),
        Some(&r),
        b,
        TuneOptions::default(),
        Some(map.unwrap_or(&own)),
    )
    .unwrap();
    let names: Vec<String> = builtin_variant(plant, variant, 7)
        .unwrap()
        .signal_names()
        .to_vec();
    let controller = |w: Weighting| {
        let law = match w {
            Weighting::Mixing => &tuning.mixing,
            Weighting::Hierarchical => tuning.hierarchical.as_ref().unwrap(),
        };
        Controller::new(
            model.modes(),
            model.partition().cloned(),
            law.settings(b, w, tuning.pi.fallback()),
            &names,
        )
        .unwrap()
    };
    let pi_map = map.unwrap_or(&own);
    let mut pi = PiController::around_map(
        tuning.pi.kp,
        tuning.pi.ki,
        tuning.pi.gain,
        b,
        0,
        pi_map(&names).unwrap(),
    )
    .unwrap();
    [
        close(&mut controller(Weighting::Mixing), plant, variant, &r, b),
        close(
            &mut controller(Weighting::Hierarchical),
            plant,
            variant,
            &r,
            b,
        ),
        close(&mut pi, plant, variant, &r, b),
    ]
}

/// One table row per law on stderr (seen with `--nocapture`).
fn report(plant: &str, loops: [&Loop; 3]) {
    for (name, l) in ["mixing", "hierarchical", "PI + map"].iter().zip(loops) {
        eprintln!(
            "| {plant} | {name} | {:.4} | {:.4} | {:.2} |",
            l.j, l.e_m, l.j_u
        );
    }
}

fn reference(path: &Path) -> Vec<f64> {
    Dataset::load(path).unwrap().column("r").unwrap().to_vec()
}

const ENGINE_RECIPE: [&str; 20] = [
    "--y",
    "lambda",
    "--u",
    "u",
    "--inputs",
    "throttle,speed,map",
    "--n",
    "1..3",
    "--p",
    "0..4",
    "--nk",
    "1..10",
    "--smax",
    "2",
    "--schedule",
    "torque",
    "--zones",
    "auto:3",
    "--joint-nk",
    "--invertible",
];

/// Identify, tune and close the loop on one engine variant; the assertions of the issue: the
/// loop never diverges, and mixing beats the PI on the fuel map on J and on the maximum error.
fn engine(variant: &str) {
    let config = EngineConfig::variant(variant).unwrap();
    let b = Bounds::new(config.u_min_ms, config.u_max_ms).unwrap();
    let map = mmnarx::demo::fuel_map(&config);
    let [mix, hier, pi] = prove("engine", variant, &ENGINE_RECIPE, b, Some(&map));
    report(&format!("engine {variant}"), [&mix, &hier, &pi]);
    for (name, l) in [("mixing", &mix), ("hierarchical", &hier)] {
        // never diverges: lambda inside its physical range, no bound held for half a second
        assert!(
            l.y_range.0 > 0.5 && l.y_range.1 < 1.6,
            "{variant} {name}: lambda in {:?}",
            l.y_range
        );
        assert!(
            l.pinned <= 25,
            "{variant} {name}: u at a bound for {} samples",
            l.pinned
        );
    }
    assert!(
        mix.j < pi.j && mix.e_m < pi.e_m,
        "{variant}: mixing J {} e_m {} against PI + fuel map J {} e_m {}",
        mix.j,
        mix.e_m,
        pi.j,
        pi.e_m
    );
}

#[test]
fn engine_default() {
    engine("default");
}

#[test]
fn engine_small() {
    engine("small");
}

#[test]
fn engine_large() {
    engine("large");
}

#[test]
fn engine_slow_sensor() {
    engine("slow-sensor");
}

#[test]
fn engine_wet() {
    engine("wet");
}

#[test]
fn cascaded_tanks() {
    let b = Bounds::new(0.0, 10.0).unwrap();
    let recipe = [
        "--y",
        "level",
        "--u",
        "u",
        "--inputs",
        "valve,level",
        "--n",
        "1..3",
        "--p",
        "0..4",
        "--nk",
        "1..4",
        "--smax",
        "2",
        "--schedule",
        "level",
        "--zones",
        "auto:3",
        "--joint-nk",
        "--invertible",
    ];
    let [mix, hier, pi] = prove("tanks", "default", &recipe, b, None);
    report("tanks", [&mix, &hier, &pi]);
    for (name, l) in [("mixing", &mix), ("hierarchical", &hier)] {
        assert!(
            l.y_range.0 >= -0.5 && l.y_range.1 <= 25.5,
            "tanks {name}: level in {:?}",
            l.y_range
        );
    }
    assert!(
        mix.j < pi.j && mix.e_m < pi.e_m,
        "tanks: mixing J {} e_m {}, PI J {} e_m {}",
        mix.j,
        mix.e_m,
        pi.j,
        pi.e_m
    );
}
