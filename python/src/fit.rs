//! `mmnarx.fit`: the structure search of `mmnarx fit` (one model, or local models mixed by a
//! schedule) on columns from Python, with the same settings under the options' names.

use mmnarx::identify::IdentifyError;
use mmnarx::identify::metrics::KappaWeights;
use mmnarx::identify::search::{Greedy, OrderRange, SearchKind, SearchSpec, Validation};
use mmnarx::model_file::ModelBody;
use mmnarx::schedule::local_fit::fit_multi;
use mmnarx::schedule::spec::{
    LocalFit, MultiFitError, MultiSpec, OutputError, ScheduleSpec, Start, Zones,
};
use mmnarx::settings_search::{self, AutoError, AutoSpec};
use mmnarx::text::Short;
use pyo3::prelude::*;

use crate::data;
use crate::errors::{self, value_error};
use crate::model::Model;
use crate::options::{self, choice};

/// Orders as `N`, `(MIN, MAX)` or the command line's text `"MIN..MAX"`.
#[derive(FromPyObject)]
pub enum Order {
    /// One value.
    One(usize),
    /// An inclusive range.
    Range((usize, usize)),
    /// `"MIN..MAX"` or `"N"`.
    Text(String),
}

impl Order {
    fn range(&self, what: &str) -> PyResult<OrderRange> {
        match self {
            Order::One(v) => Ok(OrderRange::single(*v)),
            Order::Range((min, max)) => OrderRange::new(*min, *max),
            Order::Text(t) => OrderRange::parse(t),
        }
        .map_err(|e| value_error(format!("{what}: {e}")))
    }
}

/// One name or several.
#[derive(FromPyObject)]
pub enum Names {
    /// One name.
    One(String),
    /// Several.
    Many(Vec<String>),
}

impl Names {
    fn list(self) -> Vec<String> {
        match self {
            Names::One(n) => vec![n],
            Names::Many(v) => v,
        }
    }
}

/// One number or one per schedule column.
#[derive(FromPyObject)]
pub enum Numbers {
    /// One number.
    One(f64),
    /// Several.
    Many(Vec<f64>),
}

/// The boundaries of one schedule column: a list of numbers, `"auto:K"` or `"split:K"`.
fn zones_of(value: &Bound<'_, PyAny>) -> PyResult<Zones> {
    if let Ok(text) = value.extract::<String>() {
        return match Zones::parse_placed(&text) {
            Some(placed) => placed.map_err(|e| value_error(format!("zones {e}"))),
            None => Err(value_error(format!(
                "zones '{text}': give a list of boundaries, \"auto:K\" or \"split:K\""
            ))),
        };
    }
    let given: Vec<f64> = value.extract()?;
    if let Some(z) = given.iter().find(|z| !z.is_finite()) {
        return Err(value_error(format!("zones: {z} is not finite")));
    }
    Ok(Zones::Given(given))
}

/// The multiple-model settings of the `schedule` columns (with one `zones` entry and buffer
/// each), or of an output-error fit of a single model.
fn multi_spec(
    schedule: &[String],
    zones: Option<&Bound<'_, PyAny>>,
    buffer: Option<Numbers>,
    local: LocalFit,
    joint_nk: bool,
    search: SearchKind,
    output_error: Option<OutputError>,
) -> PyResult<Option<MultiSpec>> {
    if schedule.is_empty() {
        if zones.is_some() || buffer.is_some() || joint_nk {
            return Err(value_error("zones, buffer and joint_nk need schedule"));
        }
        return Ok(output_error.map(|oe| MultiSpec {
            schedule: Vec::new(),
            local: LocalFit::default(),
            joint_nk: false,
            search,
            output_error: Some(oe),
        }));
    }
    let zones = zones.ok_or_else(|| value_error("schedule needs zones"))?;
    let zones: Vec<Zones> = if schedule.len() == 1 {
        vec![zones_of(zones)?]
    } else {
        let each: Vec<Bound<'_, PyAny>> = zones.extract()?;
        if each.len() != schedule.len() {
            return Err(value_error(format!(
                "{} schedule columns but {} zones: give one entry per schedule column",
                schedule.len(),
                each.len()
            )));
        }
        each.iter().map(zones_of).collect::<PyResult<_>>()?
    };
    let buffers: Vec<Option<f64>> = match buffer {
        None => vec![None; schedule.len()],
        Some(Numbers::One(b)) if schedule.len() == 1 => vec![Some(b)],
        Some(Numbers::Many(b)) if b.len() == schedule.len() => b.into_iter().map(Some).collect(),
        Some(_) => {
            return Err(value_error(format!(
                "{} schedule columns: give one buffer per schedule column",
                schedule.len()
            )));
        }
    };
    let schedule = schedule
        .iter()
        .zip(zones)
        .zip(buffers)
        .map(|((column, zones), buffer)| ScheduleSpec {
            column: column.clone(),
            zones,
            buffer,
        })
        .collect();
    Ok(Some(MultiSpec {
        schedule,
        local,
        joint_nk,
        search,
        output_error,
    }))
}

/// A failed fit, single or multiple, or the settings search.
enum Failure {
    Single(IdentifyError),
    Multi(MultiFitError),
    Auto(AutoError),
}

impl Failure {
    /// The Python exception of the failure.
    fn into_py(self) -> PyErr {
        match self {
            Failure::Single(e) => errors::identify(e),
            Failure::Multi(e) => errors::multi_fit(e),
            Failure::Auto(e) => errors::auto(e),
        }
    }
}

/// Identifies a model of `y` from `u` (and `inputs`) on `data`: the exhaustive (or greedy)
/// structure search of `mmnarx fit`, or with `schedule` one search per mode of a partition of
/// the schedule columns. The options are the command's long options with `_` for `-`, with the
/// same defaults and the same model as its model file, byte for byte: `intercept` and
/// `output_error` default to `True`; `intercept=False` is `--no-intercept`, `output_error=False`
/// is `--least-squares`.
///
/// `data` (and `validation`) map column names to 1-D arrays: a dict of numpy arrays or a pandas
/// DataFrame. Orders `n`, `p`, `nk` are `N`, `(MIN, MAX)` or `"MIN..MAX"`; `zones` a list of
/// boundaries, `"auto:K"` or `"split:K"` (with several schedule columns, one such entry per
/// column); `buffer` one number per schedule column. The data are copied once into the
/// library's record, and the search runs without the GIL.
///
/// `auto=True` is `mmnarx fit --auto`: the dictionary, `smax`, intercept, search, output error
/// and (with `schedule`) the zones and local fit chosen by blocked cross-validation of the free
/// run on `data` (the protocol of the repository's docs/auto.md), within `budget` seconds
/// (default 120); `n`, `p`, `nk` and `kappa` set the range every setting shares (defaults
/// `(1, 4)`, `(0, 4)`, `(0, 3)` or `(1, 4)` with `invertible`, `(1, 1, 0)`).
#[pyfunction]
#[pyo3(signature = (
    data, *, y, u, inputs=None, n=None, p=None, nk=None, smax=None, intercept=None, kappa=None,
    error=None, validation=None, validation_fraction=None, in_sample=false, no_refit=false,
    invertible=false, search=None, max_terms=None, min_gain=None, no_order_rule=false,
    schedule=None, zones=None, buffer=None, local=None, joint_nk=false, output_error=None,
    shrink=None, output_error_from=None, auto=false, budget=None,
))]
#[allow(clippy::too_many_arguments)] // one keyword argument per option of `mmnarx fit`
pub fn fit(
    py: Python<'_>,
    data: &Bound<'_, PyAny>,
    y: &str,
    u: &str,
    inputs: Option<Names>,
    n: Option<Order>,
    p: Option<Order>,
    nk: Option<Order>,
    smax: Option<u32>,
    intercept: Option<bool>,
    kappa: Option<(f64, f64, f64)>,
    error: Option<&str>,
    validation: Option<&Bound<'_, PyAny>>,
    validation_fraction: Option<f64>,
    in_sample: bool,
    no_refit: bool,
    invertible: bool,
    search: Option<&str>,
    max_terms: Option<usize>,
    min_gain: Option<f64>,
    no_order_rule: bool,
    schedule: Option<Names>,
    zones: Option<&Bound<'_, PyAny>>,
    buffer: Option<Numbers>,
    local: Option<&str>,
    joint_nk: bool,
    output_error: Option<bool>,
    shrink: Option<f64>,
    output_error_from: Option<&str>,
    auto: bool,
    budget: Option<f64>,
) -> PyResult<Model> {
    if auto {
        let chosen = [
            ("smax", smax.is_some()),
            ("intercept", intercept.is_some()),
            ("error", error.is_some()),
            ("validation", validation.is_some()),
            ("validation_fraction", validation_fraction.is_some()),
            ("in_sample", in_sample),
            ("no_refit", no_refit),
            ("search", search.is_some()),
            ("max_terms", max_terms.is_some()),
            ("min_gain", min_gain.is_some()),
            ("zones", zones.is_some()),
            ("buffer", buffer.is_some()),
            ("local", local.is_some()),
            ("output_error", output_error.is_some()),
            ("shrink", shrink.is_some()),
            ("output_error_from", output_error_from.is_some()),
        ];
        if let Some((name, _)) = chosen.iter().find(|(_, given)| *given) {
            return Err(value_error(format!(
                "{name} cannot be given with auto=True: the settings search chooses it"
            )));
        }
    } else if budget.is_some() {
        return Err(value_error("budget needs auto=True"));
    }
    let mut spec = if auto {
        AutoSpec::new(y, u, invertible).base
    } else {
        SearchSpec::new(y, u)
    };
    // the user's orders are the range of every setting of the settings search: no wider stage
    let orders_given = n.is_some() || p.is_some();
    spec.inputs = inputs.map(Names::list).unwrap_or_default();
    if spec.inputs.iter().any(String::is_empty) {
        return Err(value_error("inputs: an empty column name"));
    }
    for (order, field, what) in [
        (n, &mut spec.n, "n"),
        (p, &mut spec.p, "p"),
        (nk, &mut spec.nk, "nk"),
    ] {
        if let Some(o) = order {
            *field = o.range(what)?;
        }
    }
    spec.smax = smax.unwrap_or(spec.smax);
    spec.intercept = intercept.unwrap_or(true);
    if let Some((k1, k2, k3)) = kappa {
        let k = [k1, k2, k3];
        if !(k.iter().all(|v| *v >= 0.0) && k.iter().any(|v| *v > 0.0)) {
            return Err(value_error(
                "kappa takes three non-negative weights, not all zero (with κ = 0 for every candidate the winner would be arbitrary)",
            ));
        }
        spec.kappa = KappaWeights { k1, k2, k3 };
    }
    spec.error = options::error_kind(error)?;
    spec.refit = !no_refit;
    spec.order_rule = !no_order_rule;
    spec.invertible = invertible;
    let greedy = choice(search, "search", &[("exhaustive", false), ("greedy", true)])?;
    let kind = match (greedy, max_terms, min_gain) {
        (true, max_terms, min_gain) => SearchKind::Greedy(Greedy {
            max_terms,
            min_gain: min_gain.unwrap_or(Greedy::default().min_gain),
        }),
        (false, None, None) => SearchKind::Exhaustive,
        (false, _, _) => return Err(value_error("max_terms and min_gain need search='greedy'")),
    };
    let output_error = match (output_error.unwrap_or(true), shrink, output_error_from) {
        (false, None, None) => None,
        (false, _, _) => {
            return Err(value_error(
                "shrink and output_error_from concern the output-error fit, not output_error=False",
            ));
        }
        (true, shrink, from) => Some(OutputError {
            start: choice(
                from,
                "output_error_from",
                &[("global", Start::Global), ("modes", Start::Modes)],
            )?,
            shrink: shrink.unwrap_or(OutputError::default().shrink),
            ..OutputError::default()
        }),
    };
    let schedule = schedule.map(Names::list).unwrap_or_default();
    if output_error.is_some()
        && schedule.is_empty()
        && (shrink.is_some() || output_error_from.is_some())
    {
        return Err(value_error(
            "shrink and output_error_from need schedule (they concern the modes)",
        ));
    }
    if local.is_some() && schedule.is_empty() {
        return Err(value_error("local needs schedule (it concerns the modes)"));
    }
    if local.is_some()
        && output_error
            .as_ref()
            .is_some_and(|oe| oe.start == Start::Global)
    {
        return Err(value_error(
            "local sets the per-mode least-squares fits, which the output-error fit from the global model does not run: give output_error=False or output_error_from='modes'",
        ));
    }
    let local = choice(
        local,
        "local",
        &[("weighted", LocalFit::Weighted), ("hard", LocalFit::Hard)],
    )?;
    let multi = if auto {
        None
    } else {
        multi_spec(
            &schedule,
            zones,
            buffer,
            local,
            joint_nk,
            kind,
            output_error,
        )?
    };
    let search = if auto {
        let mut search = AutoSpec::new(y, u, invertible);
        if orders_given {
            search.wider = None;
        }
        search.base = spec.clone();
        search.schedule = schedule.clone();
        search.joint_nk = joint_nk;
        if let Some(b) = budget {
            if !(b.is_finite() && b > 0.0 && b <= 1e9) {
                return Err(value_error(format!(
                    "budget {}: give a number of seconds above 0 and at most 1e9",
                    Short(b)
                )));
            }
            search.budget = std::time::Duration::from_secs_f64(b);
        }
        Some(search)
    } else {
        None
    };
    // the settings search's columns include the control's copy, which its winner may read
    let grid_columns = search.as_ref().map(AutoSpec::columns);
    let mut names: Vec<&str> = vec![y, u];
    for c in spec
        .inputs
        .iter()
        .chain(&schedule)
        .chain(grid_columns.iter().flatten())
    {
        if !names.contains(&c.as_str()) {
            names.push(c);
        }
    }
    let train = data::dataset(data, &names)?;
    let held_out = validation.map(|v| data::dataset(v, &names)).transpose()?;
    let validation = match (&held_out, validation_fraction, in_sample) {
        (Some(v), None, false) => Validation::Data(v),
        (None, None, true) => Validation::InSample,
        (None, f, false) => Validation::Fraction(f.unwrap_or(0.3)),
        _ => {
            return Err(value_error(
                "give at most one of validation, validation_fraction and in_sample",
            ));
        }
    };
    if let Some(search) = search {
        let body = py.detach(|| {
            let found = settings_search::run(&train, &search, &()).map_err(Failure::Auto)?;
            let setting = found.setting().ok_or(Failure::Auto(AutoError::NoSetting {
                failed: 0,
                diverged: 0,
                first: None,
            }))?;
            fit_multi(
                &train,
                &setting.spec,
                &setting.multi,
                Validation::Fraction(0.3),
                &(),
            )
            .map(|fitted| ModelBody::from_multi(fitted.model))
            .map_err(Failure::Multi)
        });
        return body.map(Model::new).map_err(Failure::into_py);
    }
    let fitted = py.detach(|| match &multi {
        Some(multi) => fit_multi(&train, &spec, multi, validation, &())
            .map(|r| {
                (
                    ModelBody::from_multi(r.model),
                    r.rejected.map(|why| why.to_string()),
                )
            })
            .map_err(Failure::Multi),
        None => kind
            .run(&train, &spec, validation, &())
            .map(|r| (ModelBody::single(r.model), None))
            .map_err(Failure::Single),
    });
    let (body, rejected) = fitted.map_err(Failure::into_py)?;
    if let Some(why) = rejected {
        py.import("warnings")?.call_method1("warn", (why,))?;
    }
    Ok(Model::new(body))
}
