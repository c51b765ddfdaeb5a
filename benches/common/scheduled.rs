//! The record and partition of the multiple-model benches: N = 100 000 samples of a plant whose
//! input gain changes with the scheduling input x (both inputs random, held 4 samples), five
//! modes on x (boundaries ±0.2, ±0.6, default buffer, weighted local fits).

use mmnarx::identify::data::Dataset;
use mmnarx::schedule::spec::{LocalFit, MultiSpec, ScheduleSpec, Zones};

/// Samples of the record.
pub const N: usize = 100_000;

/// The record: `y(k) = 0.6 y(k−1) − 0.1 y(k−2) + (1 + 0.5 x(k−1)) u(k−1) + 0.2 x(k−1)² + noise`.
pub fn data() -> Dataset {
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

/// Five modes on x.
pub fn five_modes() -> MultiSpec {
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
