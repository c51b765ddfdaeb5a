//! Fitting Nz = 5 modes vs one single-model search on the same data, and free-run simulation of
//! a 5-mode model (samples/s). Synthetic data ([`scheduled`]): N = 100 000, signals u, x, s_max
//! 3, n 1..4, p 0..3. `cargo bench --bench multi_ratio` measures the ratio of the two fits.
//! Then the demo's identification on the engine record (30 000 rows, lambda with map, speed,
//! torque and lambda in the terms, invertible candidates only): one search, and the six torque
//! modes of the guide; then 20 Levenberg–Marquardt iterations of the output-error refinement of
//! those six modes (lambda among the terms: output-holding regressors in the free run and the
//! Jacobian).

mod common;
#[path = "common/scheduled.rs"]
mod scheduled;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mmnarx::demo::search_spec;
use mmnarx::identify::search::{SearchSpec, Validation, search};
use mmnarx::plants::engine::{EngineConfig, TRAIN_SAMPLES, identification_data};
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::schedule::mixing::Switching;
use mmnarx::schedule::refine::{Refine, refine};
use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};
use scheduled::{N, data, five_modes as multi};

fn spec() -> SearchSpec {
    common::workload(true)
}

fn bench(c: &mut Criterion) {
    let d = data();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.bench_function("single search", |b| {
        b.iter(|| search(&d, &spec(), Validation::Fraction(0.3), &()).unwrap())
    });
    let five = || fit_multi(&d, &spec(), &multi(), Validation::Fraction(0.3), &()).unwrap();
    g.bench_function("5 modes", |b| b.iter(five));
    g.finish();
    let model = five().model;
    let cols = model.modes()[0].columns(&d).unwrap();
    let mut g = c.benchmark_group("simulate");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("5-mode free run", |b| {
        b.iter(|| model.simulate(&cols, 10, Switching::Mixing, None).unwrap())
    });
    g.finish();
    let engine = identification_data(&EngineConfig::default(), 1, TRAIN_SAMPLES).unwrap();
    let torque = MultiSpec {
        schedule: vec![ScheduleSpec {
            column: "torque".into(),
            zones: Zones::Given(vec![25.0, 50.0, 100.0, 125.0, 150.0]),
            buffer: Some(12.0),
        }],
        local: LocalFit::Weighted,
        joint_nk: true,
        search: Default::default(),
        output_error: None,
    };
    let mut g = c.benchmark_group("engine");
    g.sample_size(10);
    g.bench_function("single search, invertible", |b| {
        b.iter(|| search(&engine, &search_spec(), Validation::Fraction(0.3), &()).unwrap())
    });
    let six = || {
        let spec = search_spec();
        fit_multi(&engine, &spec, &torque, Validation::Fraction(0.3), &()).unwrap()
    };
    g.bench_function("6 torque modes, invertible", |b| b.iter(six));
    g.finish();
    let modes = six().model;
    let cols = modes.modes()[0].columns(&engine).unwrap();
    let settings = Refine {
        iterations: 20,
        ..Refine::default()
    };
    let mut g = c.benchmark_group("output error");
    g.sample_size(10);
    g.bench_function("6 torque modes, 20 iterations", |b| {
        b.iter(|| refine(&modes, &cols, modes.max_lag(), settings, None, None).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
