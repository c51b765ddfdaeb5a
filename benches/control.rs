//! `Controller::step`, that is the controller core's `State::step` (bench/CORE_STEP.md), for 5
//! local models over y, u, x1, x2 (n 2, p 2, s_max 2, 17–20 regressors each, 20 in the union)
//! blended by a partition of x1, with re-weighting (α 2500, M 5) and K = 10 anti-windup
//! iterations, Newton and projected gradient, mixing and hierarchical, nk 1 and 3.
//!
//! The measurements replay a recorded closed loop (x1 sweeping all five zones), so every step
//! sees realistic, changing weights.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mmnarx::control::anti_windup::{Bounds, Solver};
use mmnarx::control::controller::{Controller, Settings, Weighting};
use mmnarx::control::law::ControlLaw;
use mmnarx::plants::Plant;
use mmnarx::plants::model_plant::ModelPlant;

const N: usize = 1000;

fn controller(weighting: Weighting, solver: Solver, nk: usize) -> Controller {
    let (models, partition) = common::five_modes(nk);
    let settings = Settings {
        weighting,
        solver,
        steps: 10,
        adapt: Some((2500.0, 5)),
        ..Settings::new(Bounds::new(-1.0, 1.0).unwrap())
    };
    Controller::new(
        &models,
        Some(partition),
        settings,
        &common::five_mode_names(),
    )
    .unwrap()
}

/// Measurements and reference of a recorded closed loop, the reference padded for the preview.
fn recording(nk: usize) -> (Vec<[f64; 3]>, Vec<f64>) {
    let (models, _) = common::five_modes(nk);
    let x1: Vec<f64> = (0..N)
        .map(|k| (2.0 * std::f64::consts::PI * k as f64 / 250.0).sin())
        .collect();
    let x2: Vec<f64> = (0..N).map(|k| 0.3 * (0.07 * k as f64).cos()).collect();
    let mut plant = ModelPlant::new(models[2].clone(), vec![x1, x2], 0.0, 0.0).unwrap();
    let reference: Vec<f64> = (0..N + nk + 1)
        .map(|k| [0.5, -0.5, 1.5, 0.0][(k / 60) % 4])
        .collect();
    let mut ctl = controller(Weighting::Mixing, Solver::Newton, nk);
    let mut meas = [0.0; 3];
    plant.initial(&mut meas).unwrap();
    let mut out = Vec::with_capacity(N);
    for k in 0..N - 1 {
        out.push(meas);
        let c = ctl.step(&meas, &reference[k..]);
        plant.step(c.u, &mut meas).unwrap();
    }
    out.push(meas);
    (out, reference)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("controller_step_5_modes");
    for nk in [1, 3] {
        let (meas, reference) = recording(nk);
        for (wname, weighting) in [
            ("mixing", Weighting::Mixing),
            ("hierarchical", Weighting::Hierarchical),
        ] {
            for (sname, solver) in [
                ("newton", Solver::Newton),
                ("gradient", Solver::ProjectedGradient { gamma: 0.05 }),
            ] {
                let mut ctl = controller(weighting, solver, nk);
                let mut k = 0;
                group.bench_function(format!("{wname}/{sname}/nk{nk}"), |b| {
                    b.iter(|| {
                        let c = ctl.step(black_box(&meas[k]), &reference[k..]);
                        k = (k + 1) % N;
                        black_box(c)
                    })
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
