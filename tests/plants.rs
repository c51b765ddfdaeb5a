//! The built-in plants from the command line: `mmnarx plant NAME [--variant V]` serving exactly
//! the library's plant over the line protocol, and `mmnarx generate NAME` writing train, test,
//! reference and metadata of the documented lengths.

mod common;

use mmnarx::identify::data::Dataset;
use mmnarx::plants::drive_cycle::DriveCycle;
use mmnarx::plants::protocol::ProcessPlant;
use mmnarx::plants::{BUILTIN_PLANTS, Plant, builtin_variant, engine, tanks};

use common::cli::{fails_with_all, json_ok, run, tmp};

/// Every (plant, variant) pair the command line accepts.
fn every_plant() -> Vec<(&'static str, &'static str)> {
    let engines = engine::VARIANTS.iter().map(|v| ("engine", *v));
    let tanks = tanks::VARIANTS.iter().map(|v| ("tanks", *v));
    engines.chain(tanks).collect()
}

/// A control sequence inside each plant's bounds, varied enough to move every state.
fn controls(plant: &str, steps: usize) -> Vec<f64> {
    let (mid, swing) = if plant == "engine" {
        (8.0, 4.0)
    } else {
        (5.0, 4.0)
    };
    (0..steps)
        .map(|k| mid + swing * (k as f64 / 17.0).sin())
        .collect()
}

#[test]
fn every_served_plant_is_the_library_plant() {
    assert_eq!(BUILTIN_PLANTS, ["engine", "tanks"]);
    let bin = env!("CARGO_BIN_EXE_mmnarx");
    for (name, variant) in every_plant() {
        let command = format!("{bin} plant {name} --variant {variant} --seed 4");
        let mut served = ProcessPlant::spawn(&command).unwrap();
        let mut local = builtin_variant(name, variant, 4).unwrap();
        assert_eq!(
            served.signal_names(),
            local.signal_names(),
            "{name} {variant}"
        );
        let n = local.signal_names().len();
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        served.initial(&mut a).unwrap();
        local.initial(&mut b).unwrap();
        assert_eq!(a, b, "{name} {variant}: k = 0");
        for (k, u) in controls(name, 300).into_iter().enumerate() {
            served.step(u, &mut a).unwrap();
            local.step(u, &mut b).unwrap();
            assert_eq!(a, b, "{name} {variant}: k = {}", k + 1);
            assert!(a.iter().all(|v| v.is_finite()), "{name} {variant}: {a:?}");
        }
        served.finish().unwrap();
    }
}

#[test]
fn plant_tanks_speaks_the_protocol() {
    let input = tmp("tanks_controls.txt");
    std::fs::write(&input, "5\n10\n0\n7.5\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mmnarx"))
        .args(["plant", "tanks"])
        .stdin(std::fs::File::open(&input).unwrap())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 1 + 4, "{text}");
    assert_eq!(lines[0], "level,upper,valve");
    for line in &lines[1..] {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 3);
        // near the initial equilibrium: 8 cm below, valve 0.8 (plus noise)
        assert!(
            (v[0] - 8.0).abs() < 1.0 && (v[2] - 0.8).abs() < 0.02,
            "{v:?}"
        );
    }
}

#[test]
fn generate_writes_every_file_with_its_documented_length() {
    // the served plants' test cycles: reference.csv has one row per step of them
    let engine_cycle = DriveCycle::test_cycle(0.02).unwrap().len();
    let tanks_cycle = tanks::ValveCycle::test_cycle(1.0).unwrap().len();
    assert_eq!((engine_cycle, tanks_cycle), (3000, 2000));
    for (name, variant, train, test, reference) in [
        (
            "engine",
            "small",
            engine::TRAIN_SAMPLES,
            engine::TEST_SAMPLES,
            engine_cycle,
        ),
        (
            "tanks",
            "default",
            tanks::TRAIN_SAMPLES,
            tanks::TEST_SAMPLES,
            tanks_cycle,
        ),
    ] {
        let dir = tmp(&format!("generate-{name}"));
        let v = json_ok(&run(&[
            "generate",
            name,
            "--variant",
            variant,
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ]));
        let meta = &v["meta"];
        assert_eq!(
            (meta["plant"].as_str(), meta["variant"].as_str()),
            (Some(name), Some(variant))
        );
        let rows = |f: &str| Dataset::load(&dir.join(f)).unwrap().len();
        assert_eq!(
            (rows("train.csv"), rows("test.csv"), rows("reference.csv")),
            (train, test, reference),
            "{name}"
        );
        assert_eq!(meta["train_samples"], train);
        assert_eq!(meta["reference_samples"], reference);
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
        assert_eq!(&on_disk, meta);
        let local = builtin_variant(name, variant, 1).unwrap();
        assert_eq!(
            local.signal_names().len() + 1,
            meta["columns"].as_array().unwrap().len()
        );
    }
}

#[test]
fn unknown_plants_and_variants_are_one_line_errors_naming_the_known_ones() {
    let dir = tmp("generate-unknown");
    let out_dir = dir.to_str().unwrap();
    for args in [
        vec!["plant", "engine", "--variant", "turbo"],
        vec!["generate", "engine", "--variant", "turbo", "--out", out_dir],
    ] {
        fails_with_all(
            &run(&args),
            &[
                "unknown engine variant 'turbo'",
                "default, small, large, slow-sensor, wet",
            ],
        );
    }
    fails_with_all(
        &run(&["plant", "tanks", "--variant", "small"]),
        &["unknown tanks variant 'small'", "known variants: default"],
    );
    fails_with_all(&run(&["plant", "boiler"]), &["boiler", "engine", "tanks"]);
    assert!(!dir.exists(), "nothing written for an unknown variant");
}
