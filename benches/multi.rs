//! Fitting Nz = 5 modes vs one single-model search on the same data, and free-run simulation of
//! a 5-mode model (samples/s). Synthetic data: N = 100 000, signals u, x, s_max 3, n 1..4, p 0..3.

mod common;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mmnarx::identify::data::Dataset;
use mmnarx::identify::search::{SearchSpec, Validation, search};
use mmnarx::schedule::local_fit::{LocalFit, MultiSpec, ScheduleSpec, Zones, fit_multi};
use mmnarx::schedule::mixing::Switching;

const N: usize = 100_000;

fn data() -> Dataset {
    let mut state = 99u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let (mut u, mut x) = (Vec::with_capacity(N), Vec::with_capacity(N));
    while u.len() < N {
        let (a, b) = (next(), next());
        for _ in 0..4 {
            u.push(a);
            x.push(b);
        }
    }
    let mut y = vec![0.0; N];
    for k in 2..N {
        let g = 1.0 + 0.5 * x[k - 1];
        y[k] = 0.6 * y[k - 1] - 0.1 * y[k - 2]
            + g * u[k - 1]
            + 0.2 * x[k - 1] * x[k - 1]
            + 0.01 * next();
    }
    Dataset::new(
        "bench",
        vec!["u".into(), "x".into(), "y".into()],
        vec![u, x, y],
    )
    .unwrap()
}

fn spec() -> SearchSpec {
    common::workload(true)
}

fn multi() -> MultiSpec {
    MultiSpec {
        schedule: vec![ScheduleSpec {
            column: "x".into(),
            zones: Zones::Given(vec![-0.6, -0.2, 0.2, 0.6]),
            buffer: None,
        }],
        local: LocalFit::Weighted,
        joint_nk: false,
        search: Default::default(),
        output_error: None,
    }
}

fn bench(c: &mut Criterion) {
    let d = data();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.bench_function("single search", |b| {
        b.iter(|| search(&d, &spec(), Validation::Fraction(0.3), &|| {}).unwrap())
    });
    g.bench_function("5 modes", |b| {
        b.iter(|| fit_multi(&d, &spec(), &multi(), Validation::Fraction(0.3), &|| {}).unwrap())
    });
    g.finish();
    let model = fit_multi(&d, &spec(), &multi(), Validation::Fraction(0.3), &|| {})
        .unwrap()
        .model;
    let cols = model.modes()[0].columns(&d).unwrap();
    let mut g = c.benchmark_group("simulate");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("5-mode free run", |b| {
        b.iter(|| model.simulate(&cols, 10, Switching::Mixing, None).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
