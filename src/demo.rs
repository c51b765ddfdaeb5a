//! The settings of the built-in engine demonstration that are shared beyond it (with tests and
//! benches): the structure search of its identification and the production fuel map its PI
//! baseline starts from.

use crate::control::ControlError;
use crate::control::law::Feedforward;
use crate::identify::metrics::KappaWeights;
use crate::identify::search::{OrderRange, SearchSpec};
use crate::plants::engine::{self, EngineConfig};
use crate::tune::TuneError;

/// The identification settings: lambda from the pulse width, with manifold pressure, speed and
/// torque in the polynomial terms; one delay for all modes (3..4 samples) and invertible models.
pub fn search_spec() -> SearchSpec {
    SearchSpec {
        inputs: vec![
            "map".into(),
            "speed".into(),
            "torque".into(),
            "lambda".into(),
        ],
        n: OrderRange { min: 1, max: 3 },
        p: OrderRange { min: 0, max: 4 },
        nk: OrderRange { min: 3, max: 4 },
        smax: 2,
        intercept: true,
        kappa: KappaWeights {
            k1: 1.0,
            k2: 1.0,
            k3: 0.0,
        },
        order_rule: false,
        invertible: true,
        ..SearchSpec::new("lambda", "u")
    }
}

/// The production feedforward of the engine: the base fuel map ([`engine::base_fuel_map`], with
/// its calibration error) scaled for the lambda target, `u = u_map(p_m, n) / r`, reading the
/// manifold pressure and speed by name from the measurements it is given.
///
/// ```
/// use mmnarx::demo::fuel_map;
/// use mmnarx::plants::engine::{base_fuel_map, EngineConfig};
/// let config = EngineConfig::default();
/// let names: Vec<String> = ["lambda", "map", "speed"].map(String::from).into();
/// let mut map = fuel_map(&config)(&names)?;
/// // the lambda target r = 1.25 at 50 kPa and 2000 rpm
/// assert_eq!(map(&[1.0, 50.0, 2000.0], 1.25), base_fuel_map(&config, 50.0, 2000.0) / 1.25);
/// assert!(fuel_map(&config)(&names[..2]).is_err()); // no speed among the measurements
/// # Ok::<(), mmnarx::tune::TuneError>(())
/// ```
pub fn fuel_map(
    config: &EngineConfig,
) -> impl Fn(&[String]) -> Result<Feedforward, TuneError> + Sync + '_ {
    move |names: &[String]| {
        let find = |name: &str| {
            names.iter().position(|n| n == name).ok_or_else(|| {
                TuneError::Control(ControlError::MissingSignal {
                    name: name.into(),
                    present: names.join(", "),
                })
            })
        };
        let (map, speed) = (find("map")?, find("speed")?);
        let config = config.clone();
        Ok(
            Box::new(move |y: &[f64], r: f64| engine::base_fuel_map(&config, y[map], y[speed]) / r)
                as Feedforward,
        )
    }
}
