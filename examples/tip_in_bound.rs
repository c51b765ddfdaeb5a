//! How close to `λ = 1` a causal controller that knew the engine exactly could hold the demo's
//! test cycle from a given sample on (bench/CLOSED_LOOP.md, "Lambda within ±10 %").
//!
//! The engine of `mmnarx demo` (default configuration, test drive cycle, noise seed 8 = demo
//! seed 1 + 7) is driven with the controls of a closed-loop log up to sample `k0`; from `k0` on,
//! each control `u(k)` is the one that brings the measured `λ(k + d)` to 1, found by bisection
//! on `[u_min, u_max]` on a copy of the engine whose throttle and speed are **held at their values
//! at `k`** beyond `k` (so the choice uses nothing a controller could not know at `k`), with
//! `u(k)` held over the `d` samples. Prints the controls and `λ` around `k0` and the peak
//! `|λ − 1|` from `k0 − 3` to `k0 + 30`.
//!
//! ```sh
//! cargo run --release -- demo --out d
//! cargo run --release --example tip_in_bound -- d/logs/mixing.csv 601 3
//! ```

use std::error::Error;

use mmnarx::identify::data::Dataset;
use mmnarx::plants::Plant;
use mmnarx::plants::drive_cycle::DriveCycle;
use mmnarx::plants::engine::{Engine, EngineConfig};

/// The demo's sampling period \[s\] and the engine's noise seed for `mmnarx demo --seed 1`.
const TS: f64 = 0.02;
const SEED: u64 = 8;
/// Samples after `k0` the bound is computed over.
const AFTER: usize = 30;

/// `λ(0 ..= upto)` of the engine driven by `us` (then `hold`), with the cycle held from `freeze`.
fn lambda(us: &[f64], hold: f64, upto: usize, freeze: usize) -> Result<Vec<f64>, Box<dyn Error>> {
    let full = DriveCycle::test_cycle(TS)?;
    let held = |k: usize| k.min(freeze);
    let cycle = DriveCycle::from_samples(
        (0..full.len()).map(|k| full.throttle(held(k))).collect(),
        (0..full.len()).map(|k| full.speed(held(k))).collect(),
    )?;
    let mut plant = Engine::new(EngineConfig::default(), cycle, SEED)?;
    let at = plant
        .signal_names()
        .iter()
        .position(|n| n == "lambda")
        .ok_or("the engine measures no lambda")?;
    let mut out = vec![0.0; plant.signal_names().len()];
    plant.initial(&mut out)?;
    let mut lambda = Vec::with_capacity(upto + 1);
    for k in 0..=upto {
        lambda.push(out[at]);
        plant.step(us.get(k).copied().unwrap_or(hold), &mut out)?;
    }
    Ok(lambda)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [log, k0, d] = args.as_slice() else {
        return Err("usage: tip_in_bound LOG.csv K0 DELAY".into());
    };
    let (k0, d): (usize, usize) = (k0.parse()?, d.parse()?);
    let mut us = Dataset::load(std::path::Path::new(log))?
        .column("u")?
        .to_vec();
    if k0 < 3 || us.len() < k0 {
        return Err(format!("K0 must lie in 3..={} (the log's length)", us.len()).into());
    }
    us.truncate(k0);
    let config = EngineConfig::default();
    for k in k0..k0 + AFTER {
        let (mut lo, mut hi) = (config.u_min_ms, config.u_max_ms);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            us.push(mid);
            // λ falls as fuel rises
            if lambda(&us, mid, k + d, k)?[k + d] > 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
            us.pop();
        }
        us.push(0.5 * (lo + hi));
    }
    let end = k0 + AFTER;
    let lam = lambda(&us, us[end - 1], end, usize::MAX)?;
    let mut peak: f64 = 0.0;
    for k in k0 - 3..end {
        println!("k {k}  u {:6.2} ms  lambda {:.3}", us[k], lam[k]);
        peak = peak.max((lam[k] - 1.0).abs());
    }
    println!("peak |lambda - 1| from k0 - 3: {:.1} %", 100.0 * peak);
    Ok(())
}
