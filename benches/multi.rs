//! Fitting Nz = 5 modes vs one single-model search on the same data, and free-run simulation of
//! a 5-mode model (samples/s). Synthetic data ([`scheduled`]): N = 100 000, signals u, x, s_max
//! 3, n 1..4, p 0..3. `cargo bench --bench multi_ratio` measures the ratio of the two fits.

mod common;
#[path = "common/scheduled.rs"]
mod scheduled;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mmnarx::identify::search::{SearchSpec, Validation, search};
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::schedule::mixing::Switching;
use scheduled::{N, data, five_modes as multi};

fn spec() -> SearchSpec {
    common::workload(true)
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
