//! `Controller::step` allocates nothing once constructed, not even at the first step (its own
//! test binary: it installs a counting global allocator).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mmnarx::control::anti_windup::{Bounds, Solver};
use mmnarx::control::controller::{Controller, Settings, Weighting};
use mmnarx::control::law::ControlLaw;
use mmnarx::plants::Plant;
use mmnarx::plants::model_plant::ModelPlant;

/// Counts the allocations of the current thread (the test harness runs tests on other threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert_eq!(v.len(), 3);
    assert!(allocations() > before);
}

/// Runs the closed loop against mode 2 as the plant, with `x1` sweeping all five zones back and
/// forth (so hierarchical switching switches and mixing blends every pair of neighbours), a
/// reference with steps, saturating stretches, and one NaN measurement; returns the allocations
/// made by `step`, the first step (which starts the history) included.
fn allocations_in_steps(weighting: Weighting, solver: Solver, nk: usize, horizon: usize) -> usize {
    let (models, partition) = common::five_modes(nk);
    let n = 600;
    let x1: Vec<f64> = (0..n)
        .map(|k| 1.0 * (2.0 * std::f64::consts::PI * k as f64 / 200.0).sin())
        .collect();
    let x2: Vec<f64> = (0..n).map(|k| 0.3 * (0.07 * k as f64).cos()).collect();
    let mut plant = ModelPlant::new(models[2].clone(), vec![x1, x2], 0.0, 0.0).unwrap();
    let bounds = Bounds::new(-1.0, 1.0).unwrap();
    let settings = Settings {
        weighting,
        solver,
        adapt: Some((2500.0, 5)),
        horizon,
        ..Settings::new(bounds)
    };
    let mut ctl = Controller::new(
        &models,
        Some(partition),
        settings,
        &common::five_mode_names(),
    )
    .unwrap();
    assert_eq!(ctl.delay(), nk);
    let reference: Vec<f64> = (0..n + nk)
        .map(|k| [0.5, -0.5, 4.0, 0.0][(k / 75) % 4])
        .collect();
    let mut meas = [0.0; 3];
    plant.initial(&mut meas).unwrap();
    let mut counted = 0;
    let mut saw_switch = false;
    let mut last_mode = None;
    for k in 0..n - 1 {
        if k == 300 {
            meas[0] = f64::NAN;
        }
        let before = allocations();
        let c = ctl.step(&meas, &reference[k..]);
        counted += allocations() - before;
        assert!(c.u.is_finite() && (-1.0..=1.0).contains(&c.u));
        let w = ctl.weights();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{w:?}");
        let mode = w.iter().position(|&v| v > 0.5);
        saw_switch |= last_mode.is_some() && mode != last_mode;
        last_mode = mode;
        plant.step(c.u, &mut meas).unwrap();
    }
    assert_eq!(ctl.nonfinite_measurements(), 1);
    assert!(saw_switch, "the sweep must move between modes");
    counted
}

#[test]
fn step_allocates_nothing() {
    let gamma = Solver::ProjectedGradient { gamma: 0.05 };
    for weighting in [Weighting::Mixing, Weighting::Hierarchical] {
        for solver in [Solver::Newton, gamma] {
            for (nk, horizon) in [(1, 0), (3, 0), (1, 2), (3, 4)] {
                let n = allocations_in_steps(weighting, solver, nk, horizon);
                assert_eq!(
                    n, 0,
                    "{weighting:?}, {solver:?}, nk = {nk}, horizon {horizon}: {n} allocations"
                );
            }
        }
    }
}
