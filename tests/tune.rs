//! The robust tuner and the tuned loops: delay mismatch, extrapolation, the PI's sign, files.

mod common;

use mmnarx::closed_loop::{MemoryLog, run};
use mmnarx::control::anti_windup::Bounds;
use mmnarx::control::controller::{Controller, Settings, Weighting};
use mmnarx::control::law::{ControlLaw, PiController};
use mmnarx::identify::model::{LocalModel, Range};
use mmnarx::plants::Plant;
use mmnarx::schedule::mixing::MultiModel;
use mmnarx::tune::perturbed::{Exogenous, Perturbation, PerturbedModel};
use mmnarx::tune::{TuneOptions, Tuning, model_map, tune_from};

/// `y(k) = 0.7 y(k−1) − 0.1 y(k−2) + [g (0.5 u + 0.3 u·x) + 0.2 x + 0.05 x²](k−nk) + 0.4`,
/// trained on y ∈ [0, 8], u ∈ [0, 4], x ∈ [0, 1]: steady gain `g (0.5 + 0.3 x) / 0.4`.
fn plant_model(nk: usize, g: f64) -> LocalModel {
    let mut m = common::model(
        2,
        0,
        nk,
        4,
        true,
        vec![0.7, -0.1, 0.5 * g, 0.2, 0.3 * g, 0.05, 0.4],
    );
    m.ranges = vec![
        Range { min: 0.0, max: 8.0 },
        Range { min: 0.0, max: 4.0 },
        Range { min: 0.0, max: 1.0 },
    ];
    m
}

/// A slowly moving measured input inside its trained range.
fn x_record(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 0.5 + 0.4 * (0.013 * k as f64).sin())
        .collect()
}

/// A reference stepping between 2.5 and 4 every 150 samples.
fn steps(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| if (k / 150) % 2 == 0 { 2.5 } else { 4.0 })
        .collect()
}

fn bounds() -> Bounds {
    Bounds::new(0.0, 4.0).unwrap()
}

fn names() -> Vec<String> {
    vec!["y".into(), "x".into()]
}

/// The model's own plant perturbed by `p`, driven by `x`.
fn plant(model: &MultiModel, x: Vec<f64>, p: Perturbation, n: usize) -> PerturbedModel {
    let exo = Exogenous {
        inputs: vec![x],
        y0: 2.5,
        u0: 0.75,
        disturbance: Vec::new(),
    };
    PerturbedModel::new(model, &exo, p, n).unwrap()
}

/// Errors `r − y` of `law` against `plant` over `r`, and the controls.
fn close(plant: &mut dyn Plant, law: &mut dyn ControlLaw, r: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut log = MemoryLog::default();
    run(plant, law, r, 0, &mut log).unwrap();
    (
        log.rows().iter().map(|row| row.r - row.y).collect(),
        log.rows().iter().map(|row| row.control.u).collect(),
    )
}

/// RMS of the errors over samples 80..140 of every 150-sample reference level (after the step's
/// transient, before the next step's preview): how well the loop has settled.
fn settled(e: &[f64]) -> f64 {
    let tail: Vec<f64> = e
        .chunks(150)
        .flat_map(|c| c[80.min(c.len())..140.min(c.len())].to_vec())
        .collect();
    (tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64).sqrt()
}

fn self_tuned(model: &MultiModel, r: &[f64]) -> Tuning {
    tune_from(model, None, Some(r), bounds(), TuneOptions::default(), None).unwrap()
}

#[test]
fn the_self_tuned_loop_stays_stable_when_the_delay_is_off_by_two() {
    let n = 1200;
    let model = MultiModel::single(plant_model(3, 1.0));
    let r = steps(n);
    let tuning = self_tuned(&model, &r);
    let settings = tuning
        .mixing
        .settings(bounds(), Weighting::Mixing, tuning.pi.fallback());
    let law = |s: Settings| Controller::new(model.modes(), None, s, &names()).unwrap();
    for delay in [-2, 0, 2] {
        let p = Perturbation { delay, gain: 1.0 };
        let mut pl = plant(&model, x_record(n), p, n);
        let (e, u) = close(&mut pl, &mut law(settings.clone()), &r);
        assert!(u.iter().all(|v| (0.0..=4.0).contains(v)));
        assert!(
            settled(&e) < 0.05,
            "delay {delay:+}: settled RMS {}",
            settled(&e)
        );
        assert!(e.iter().all(|v| v.abs() < 2.0), "delay {delay:+}");
    }
    // the test has teeth: dead-beat error dynamics do not survive the
    // two extra samples
    let deadbeat = Settings {
        poles: vec![0.0],
        disturbance_filter: Some(0.0),
        ..settings
    };
    let p = Perturbation {
        delay: 2,
        gain: 1.0,
    };
    let mut pl = plant(&model, x_record(n), p, n);
    let (e, _) = close(&mut pl, &mut law(deadbeat), &r);
    assert!(settled(&e) > 0.2, "dead-beat settled RMS {}", settled(&e));
}

#[test]
fn a_measurement_far_outside_the_trained_range_leaves_u_finite_and_the_loop_recovers() {
    let n = 900;
    let model = MultiModel::single(plant_model(2, 1.0));
    let r = vec![3.0; n];
    let tuning = self_tuned(&model, &r);
    let settings = tuning
        .mixing
        .settings(bounds(), Weighting::Mixing, tuning.pi.fallback());
    let mut ctl = Controller::new(model.modes(), None, settings, &names()).unwrap();
    // x jumps to 40 (trained on [0, 1]) for 30 samples from k = 300
    let mut x = vec![0.5; n];
    x[300..330].iter_mut().for_each(|v| *v = 40.0);
    let mut pl = plant(&model, x, Perturbation::NOMINAL, n);
    let (e, u) = close(&mut pl, &mut ctl, &r);
    assert!(u.iter().all(|v| v.is_finite() && (0.0..=4.0).contains(v)));
    let after = &e[700..];
    let worst = after.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        worst < 0.01,
        "not recovered: max |e| {worst} after the excursion"
    );
}

#[test]
fn the_pi_takes_its_sign_from_the_model_and_regulates() {
    let n = 1200;
    // control gain negative: more u, less y (as fuel and lambda)
    let mut m = plant_model(2, -1.0);
    m.theta[6] = 2.0; // intercept: steady y = (2.11 − 0.65 u) / 0.4 at x = 0.5
    let model = MultiModel::single(m);
    let r = steps(n);
    let tuning = self_tuned(&model, &r);
    assert!(tuning.pi.gain < 0.0, "steady gain {}", tuning.pi.gain);
    let (kp, ki) = tuning.pi.gains();
    assert!(kp <= 0.0 && ki < 0.0, "KP {kp}, KI {ki}");
    let map = model_map(&model, bounds())(&names()).unwrap();
    let mut pi =
        PiController::around_map(tuning.pi.kp, tuning.pi.ki, tuning.pi.gain, bounds(), 0, map)
            .unwrap();
    let mut pl = plant(&model, x_record(n), Perturbation::NOMINAL, n);
    let (e, _) = close(&mut pl, &mut pi, &r);
    assert!(settled(&e) < 0.05, "settled RMS {}", settled(&e));
}

#[test]
fn a_tuning_belongs_to_its_model_and_bounds() {
    let model = MultiModel::single(plant_model(2, 1.0));
    let r = steps(600);
    let tuning = self_tuned(&model, &r);
    assert!(tuning.check(&model, bounds()).is_ok());
    let other = MultiModel::single(plant_model(2, 1.1));
    let err = tuning.check(&other, bounds()).unwrap_err().to_string();
    assert!(err.contains("another model"), "{err}");
    let err = tuning
        .check(&model, Bounds::new(0.0, 5.0).unwrap())
        .unwrap_err()
        .to_string();
    assert!(err.contains("bounds"), "{err}");
    // the file round-trips
    let path = common::cli::tmp("tuning.json");
    mmnarx::tune::save(&path, &tuning).unwrap();
    assert_eq!(mmnarx::tune::load(&path).unwrap(), tuning);
}

#[test]
fn the_uncertainty_set_is_what_the_documentation_says() {
    let model = MultiModel::single(plant_model(3, 1.0));
    let r = steps(600);
    let t = self_tuned(&model, &r);
    // p = 0 for this model: the delay spread is the floor of 2 samples
    assert_eq!(t.uncertainty.delay, 2);
    assert!((0.1..=0.5).contains(&t.uncertainty.gain));
    assert_eq!(t.source, "model");
    // the chosen setting kept at least the spread it was tuned for
    let m = t.mixing.margins;
    assert!(m.delay_min <= -1 && m.delay_max >= 1, "{m:?}");
}
