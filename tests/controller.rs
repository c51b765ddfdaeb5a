//! The combined controller against plants whose answer is known.

mod common;

use mmnarx::closed_loop::{MemoryLog, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller, Settings};
use mmnarx::control::law::ControlLaw;
use mmnarx::control::pid::PidGains;
use mmnarx::control::poles::error_dynamics;
use mmnarx::plants::Plant;
use mmnarx::plants::model_plant::ModelPlant;
use proptest::prelude::*;

fn names() -> Vec<String> {
    vec!["y".into(), "x".into()]
}

fn no_pid(bounds: Bounds) -> Settings {
    Settings {
        pid: PidGains {
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            k4: 0.0,
            k5: 0.0,
        },
        ..Settings::new(bounds)
    }
}

const POLES: [f64; 2] = [0.6, 0.3];
const N: usize = 400;

/// The delayed model (nk = 2) controlled with error poles [`POLES`] and no PID, against `plant`,
/// tracking a reference that steps between 2 and 3: the tracking errors `y − r`, and the
/// non-finite measurements the runner counted.
fn tracking_errors(plant: &mut dyn Plant) -> (Vec<f64>, usize) {
    let model = common::delayed_model();
    let settings = Settings {
        poles: POLES.to_vec(),
        ..no_pid(Bounds::new(-50.0, 50.0).unwrap())
    };
    let mut ctl = Controller::new(std::slice::from_ref(&model), None, settings, &names()).unwrap();
    let reference: Vec<f64> = (0..N)
        .map(|k| if (k / 100) % 2 == 0 { 2.0 } else { 3.0 })
        .collect();
    let mut log = MemoryLog::default();
    let summary = run(plant, &mut ctl, &reference, 0, &mut log).unwrap();
    assert_eq!(ctl.nonfinite_measurements(), summary.nonfinite_measurements);
    let eps = log.rows().iter().map(|r| r.y - r.r).collect();
    (eps, summary.nonfinite_measurements)
}

/// Asserts `ε(k+2) = Σ A_i ε(k+1−i)` to 1e-9 for every k in `from..`.
fn follows_the_design(eps: &[f64], from: usize) {
    let a = error_dynamics(&POLES).unwrap();
    for k in from..eps.len() - 2 {
        let predicted: f64 = a
            .iter()
            .enumerate()
            .map(|(i, ai)| ai * eps[k + 1 - i])
            .sum();
        assert!(
            (eps[k + 2] - predicted).abs() < 1e-9,
            "k = {k}: ε = {} but the design says {predicted}",
            eps[k + 2]
        );
    }
}

#[test]
fn plant_equal_to_model_follows_the_designed_error_poles() {
    let model = common::delayed_model();
    let mut plant = ModelPlant::new(model, vec![common::x_record(N)], 1.0, 0.5).unwrap();
    let (eps, _) = tracking_errors(&mut plant);
    // past the start-up, where the history was a guess; its disturbance estimate decays as
    // ρ^k with ρ = 0.6, the slowest error pole (0.6^70 < 1e-15)
    follows_the_design(&eps, 80);
    // and it converges: tracking to 1e-9 well before each step of the reference
    assert!(
        eps[95].abs() < 1e-9 && eps[395].abs() < 1e-9,
        "{} {}",
        eps[95],
        eps[395]
    );
}

/// A plant that reports its output as NaN at one step (a dropped sample).
struct Dropout<P> {
    inner: P,
    at: usize,
    k: usize,
}

impl<P: Plant> Plant for Dropout<P> {
    fn signal_names(&self) -> &[String] {
        self.inner.signal_names()
    }
    fn initial(&mut self, out: &mut [f64]) -> Result<(), mmnarx::plants::PlantError> {
        self.inner.initial(out)
    }
    fn step(&mut self, u: f64, out: &mut [f64]) -> Result<(), mmnarx::plants::PlantError> {
        self.inner.step(u, out)?;
        self.k += 1;
        if self.k == self.at {
            out[0] = f64::NAN;
        }
        Ok(())
    }
}

#[test]
fn after_a_dropped_measurement_the_designed_dynamics_return_exactly() {
    // a dropped sample costs a transient only: once the held value has left the lags and the
    // disturbance estimate has decayed, tracking follows the design exactly again
    let model = common::delayed_model();
    let inner = ModelPlant::new(model, vec![common::x_record(N)], 1.0, 0.5).unwrap();
    let mut plant = Dropout {
        inner,
        at: 150,
        k: 0,
    };
    let (eps, nonfinite) = tracking_errors(&mut plant);
    assert_eq!(nonfinite, 1);
    follows_the_design(&eps, 250);
}

#[test]
fn nan_measurement_holds_the_last_control_and_is_counted() {
    let model = common::delayed_model();
    let mut ctl = Controller::new(
        std::slice::from_ref(&model),
        None,
        Settings::new(Bounds::new(-5.0, 5.0).unwrap()),
        &names(),
    )
    .unwrap();
    let a = ctl.step(&[1.0, 0.5], &[2.0]);
    let b = ctl.step(&[f64::NAN, 0.5], &[2.0]);
    assert_eq!(a.u, b.u);
    assert_eq!(ctl.nonfinite_measurements(), 1);
    let c = ctl.step(&[1.1, f64::INFINITY], &[2.0]);
    assert_eq!(c.u, a.u);
    assert_eq!(ctl.nonfinite_measurements(), 2);
    assert!(ctl.step(&[1.1, 0.5], &[2.0]).u.is_finite());
}

#[test]
fn missing_measurement_and_bad_models_are_clear_errors() {
    let model = common::delayed_model();
    let s = Settings::new(Bounds::new(0.0, 1.0).unwrap());
    let e =
        Controller::new(std::slice::from_ref(&model), None, s.clone(), &["y".into()]).unwrap_err();
    assert!(e.to_string().contains("does not measure 'x'"), "{e}");
    let direct = common::model(1, 0, 0, 1, false, vec![0.5, 1.0]);
    let e = Controller::new(&[direct], None, s, &names()).unwrap_err();
    assert!(e.to_string().contains("nk ≥ 1"), "{e}");
    // modes of delays 1 and 2 cannot be inverted at one instant
    let (one, two) = (
        common::model(1, 0, 1, 1, false, vec![0.5, 1.0]),
        common::model(1, 0, 2, 1, false, vec![0.5, 1.0]),
    );
    let e = mmnarx::control::feedforward::UnionModel::new(&[one, two]).unwrap_err();
    assert!(
        matches!(
            e,
            mmnarx::control::ControlError::DelaysDiffer { first: 1, other: 2 }
        ),
        "{e}"
    );
    assert!(
        !e.to_string().contains("--"),
        "a library message names no flag: {e}"
    );
}

#[test]
fn after_a_long_saturation_the_loop_recovers_quickly() {
    // y(k) = 0.8 y(k-1) + 0.2 u(k-1): steady gain 1; the reference 5 is beyond u_max = 2
    let model = common::model(1, 0, 1, 1, false, vec![0.8, 0.2]);
    let n = 600;
    let mut plant = ModelPlant::new(model.clone(), vec![vec![0.0; n]], 0.0, 0.0).unwrap();
    let settings = Settings::new(Bounds::new(-2.0, 2.0).unwrap());
    let mut ctl = Controller::new(std::slice::from_ref(&model), None, settings, &names()).unwrap();
    let reference: Vec<f64> = (0..n).map(|k| if k < 400 { 5.0 } else { 1.0 }).collect();
    let mut log = MemoryLog::default();
    run(&mut plant, &mut ctl, &reference, 0, &mut log).unwrap();
    let rows = log.rows();
    assert!(rows.iter().all(|r| (-2.0..=2.0).contains(&r.control.u)));
    // saturated at the top until the previewed reference drops (the inversion looks nk = 1 ahead)
    assert!(
        (rows[398].control.u - 2.0).abs() < 0.02,
        "saturated: {}",
        rows[398].control.u
    );
    // no wind-up: within 10 samples of the reference coming back into reach, tracking is tight
    // (to the ±1.3e-3 chatter of the relay term k4·sign(e) of (13), k4 = 1e-3)
    let back = rows[400..]
        .iter()
        .position(|r| (r.y - 1.0).abs() < 2e-3)
        .unwrap();
    assert!(back < 10, "took {back} steps");
    assert!(rows[420..].iter().all(|r| (r.y - 1.0).abs() < 2e-3));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever the model, reference and bounds, the control stays within the bounds and finite.
    #[test]
    fn control_always_within_bounds(
        a1 in -0.9f64..0.9,
        b in prop_oneof![-3.0f64..-0.01, 0.01f64..3.0],
        bx in -1.0f64..1.0,
        lo in -10.0f64..0.0,
        width in 0.01f64..20.0,
        r in -100.0f64..100.0,
        x0 in -2.0f64..2.0,
    ) {
        let model = common::model(1, 0, 1, 3, false, vec![a1, b, 0.1, bx]);
        let bounds = Bounds::new(lo, lo + width).unwrap();
        let n = 80;
        let x: Vec<f64> = (0..n).map(|k| x0 + 0.3 * (k as f64 * 0.2).sin()).collect();
        let mut plant = ModelPlant::new(model.clone(), vec![x], 0.0, lo).unwrap();
        let mut ctl = Controller::new(std::slice::from_ref(&model), None, Settings::new(bounds), &names()).unwrap();
        let mut meas = [0.0; 2];
        plant.initial(&mut meas).unwrap();
        for k in 0..n - 1 {
            let c = ctl.step(&meas, &[r + (k as f64).cos()]);
            prop_assert!(c.u.is_finite() && c.u >= bounds.min() && c.u <= bounds.max(), "u = {}", c.u);
            plant.step(c.u, &mut meas).unwrap();
        }
    }
}

/// The inversion over a horizon, by hand, for `y(k) = 0.5 y(k−1) + u(k−1)` with one error pole
/// 0.5 and an unfiltered disturbance estimate. At rest at y = 1 (u = 0.5), reference 3: held
/// from k, u gives `y(k+2) = 0.25 y(k) + 1.5 u`, and the designed error there is
/// `0.5² (1 − 3) = −0.5`, so `0.25 + 1.5 u = 2.5`: u = 1.5 (the one-step inversion,
/// `0.5 + u = 3 + 0.5 (1 − 3)`, gives 1.5 too). Then y jumps to 2.6 where the model predicted
/// 2 (d = 0.6) and the reference steps to 4 at k + 2: one step aims `1.3 + u + 0.6` at
/// `3 + 0.5 (2.6 − 3) = 2.8`, u = 0.9; the horizon aims `y(k+2) = 0.25·2.6 + 1.5 u + 1.5·0.6`
/// at `4 + 0.25 (2.6 − 3) = 3.9`, u = 2.35 / 1.5.
#[test]
fn the_inversion_over_a_horizon_matches_the_hand_calculation() {
    let model = common::model(1, 0, 1, 1, false, vec![0.5, 1.0]);
    let controller = |horizon| {
        let settings = Settings {
            poles: vec![0.5],
            disturbance_filter: Some(0.0),
            horizon,
            ..no_pid(Bounds::new(-10.0, 10.0).unwrap())
        };
        Controller::new(std::slice::from_ref(&model), None, settings, &names()).unwrap()
    };
    let (mut one, mut two) = (controller(0), controller(1));
    for ctl in [&mut one, &mut two] {
        let u = ctl.step(&[1.0, 0.0], &[3.0; 4]).u;
        assert!((u - 1.5).abs() < 1e-9, "{u}");
    }
    let r = [3.0, 3.0, 4.0, 4.0];
    let a = one.step(&[2.6, 0.0], &r).u;
    let b = two.step(&[2.6, 0.0], &r).u;
    assert!((a - 0.9).abs() < 1e-9, "one step: {a}");
    assert!((b - 2.35 / 1.5).abs() < 1e-9, "horizon 1: {b}");
}

/// Where the model's control gain has the wrong sign at the edge of its trained output range
/// (here `1 − 2x` at `x = 0.8`, the plant's gain being +1), the inversion drives the output out
/// of that range and, seeing only the clamped output, keeps the control at a bound: a lock-up.
/// The fallback PI takes over while the output is outside and the inversion does not bring it
/// back, so the excursion stays bounded and the control does not sit at a bound.
#[test]
fn the_fallback_pi_ends_a_lock_up_outside_the_trained_range() {
    use mmnarx::control::controller::Fallback;
    use mmnarx::identify::model::Range;
    // the controller's model: y(k) = 0.5 y(k−1) + (1 − 2 x) u(k−1), trained for y in [0, 1]
    let mut model = common::model(1, 0, 1, 3, false, vec![0.5, 1.0, 0.0, -2.0]);
    model.ranges[0] = Range { min: 0.0, max: 1.0 };
    // the plant: y(k) = 0.5 y(k−1) + u(k−1), steady y = 2u
    let truth = common::model(1, 0, 1, 1, false, vec![0.5, 1.0]);
    let n = 300;
    let bounds = Bounds::new(-5.0, 5.0).unwrap();
    let reference = vec![0.5; n];
    let close = |fallback: Option<Fallback>| {
        let mut plant = ModelPlant::new(truth.clone(), vec![vec![0.8; n]], 0.5, 0.25).unwrap();
        let settings = Settings {
            fallback,
            ..Settings::new(bounds)
        };
        let mut ctl =
            Controller::new(std::slice::from_ref(&model), None, settings, &names()).unwrap();
        let mut log = MemoryLog::default();
        run(&mut plant, &mut ctl, &reference, 0, &mut log).unwrap();
        let rows = log.rows();
        let worst = rows[50..]
            .iter()
            .map(|r| (r.y - r.r).abs())
            .fold(0.0, f64::max);
        let pinned = rows[50..]
            .iter()
            .filter(|r| r.control.u.abs() >= 4.9)
            .count();
        (worst, pinned, ctl.fallback_steps())
    };
    let (worst, pinned, steps) = close(None);
    assert!(
        worst > 5.0 && pinned > 200,
        "no lock-up without the fallback: {worst} {pinned}"
    );
    assert_eq!(steps, 0);
    let (worst, pinned, steps) = close(Some(Fallback::new(0.5, 0.2).unwrap()));
    assert!(steps > 0);
    assert!(
        worst < 2.0 && pinned < 25,
        "with the fallback: |y − r| ≤ {worst}, {pinned} at a bound"
    );
}
