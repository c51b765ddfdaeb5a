//! The tables and the HTML report of a [`Comparison`].

use crate::compare::Comparison;

use super::ReportError;
use super::html::{Block, Report, Section};
use super::plot::{Band, Chart, Series, Style, render_stacked_svg, render_svg};
use super::table::{Table, fmt_sig};

/// Free-run and one-step fit indices, one row each.
///
/// ```
/// # use mmnarx::compare::compare;
/// # use mmnarx::schedule::mixing::MultiModel;
/// # use mmnarx::identify::model::{LocalModel, Range};
/// # use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
/// # let model = LocalModel {
/// #     signals: vec![Signal { name: "y".into(), role: Role::Output },
/// #                   Signal { name: "u".into(), role: Role::Control }],
/// #     dictionary: dictionary(&[1], 1),
/// #     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
/// #     theta: vec![0.5, 1.0], indices: Default::default(),
/// #     ranges: vec![Range { min: -9.0, max: 9.0 }; 2] };
/// # let u: Vec<f64> = (0..100).map(|k| ((k * 7919) % 13) as f64).collect();
/// # let y: Vec<f64> = (0..100).map(|k| (k % 5) as f64).collect();
/// let c = compare(&MultiModel::single(model), &[&y, &u], 0, 5)?;
/// let t = mmnarx::report::compare::fit_table(&c);
/// assert_eq!(t.rows.len(), 2);
/// assert_eq!(t.rows[0][0], "free run");
/// # Ok::<(), mmnarx::compare::CompareError>(())
/// ```
pub fn fit_table(c: &Comparison) -> Table {
    Table {
        caption: format!(
            "Fit of '{}' on {} samples (after {} initial rows)",
            c.output, c.samples, c.start
        ),
        header: ["output", "RMSE (J)", "max |e| (e_m)", "NRMSE", "fit %"]
            .map(String::from)
            .to_vec(),
        rows: [("free run", &c.simulation), ("one-step", &c.prediction)]
            .iter()
            .map(|(name, f)| {
                vec![
                    (*name).to_owned(),
                    fmt_sig(f.rmse, 4),
                    fmt_sig(f.max_abs_error, 4),
                    fmt_sig(f.nrmse, 4),
                    format!("{:.1}", f.fit_percent),
                ]
            })
            .collect(),
    }
}

/// The whiteness test and the cross-correlation with each input, one row each.
pub fn residual_table(c: &Comparison) -> Table {
    let mut rows = vec![vec![
        "autocorrelation".to_owned(),
        format!("{} of {}", c.outside, c.lags),
        format!(
            "Q = {} {} {} (χ² 95 %, {} dof): {}",
            fmt_sig(c.ljung_box, 4),
            if c.white { "<" } else { "≥" },
            fmt_sig(c.ljung_box_critical, 4),
            c.lags,
            if c.white { "white" } else { "not white" }
        ),
    ]];
    for x in &c.cross {
        let (i, r) =
            x.r.iter()
                .enumerate()
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .map_or((0, f64::NAN), |(i, r)| (i, *r));
        rows.push(vec![
            format!("cross-correlation with {}", x.input),
            format!("{} of {}", x.outside, x.r.len()),
            format!(
                "largest |r| = {} at τ = {}",
                fmt_sig(r.abs(), 3),
                i as isize - c.lags as isize
            ),
        ]);
    }
    Table {
        caption: format!(
            "One-step residuals over {} lags; 95 % band of a white sequence ±{}",
            c.lags,
            fmt_sig(c.band, 3)
        ),
        header: ["test", "lags outside the band", "result"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

/// One table per local model: each term's θ, standard error and `|t| = |θ| / se`.
pub fn parameter_tables(c: &Comparison) -> Vec<Table> {
    let modes = c.parameters.len();
    c.parameters
        .iter()
        .enumerate()
        .map(|(m, p)| {
            let caption = match (&p.standard_errors, modes) {
                (Some(_), 1) => "Parameters with standard errors on this record".to_owned(),
                (Some(_), _) => format!(
                    "Local model {}: parameters with standard errors on this record (weighted by the mode's weights)",
                    m + 1
                ),
                (None, _) => format!(
                    "Local model {}: parameters (standard errors undetermined on this record: too few rows of the mode, or a regressor constant there)",
                    m + 1
                ),
            };
            let rows = p
                .terms
                .iter()
                .zip(&p.theta)
                .enumerate()
                .map(|(j, (name, theta))| {
                    let se = p.standard_errors.as_ref().and_then(|s| s.get(j).copied());
                    vec![
                        name.clone(),
                        fmt_sig(*theta, 5),
                        se.map_or("—".into(), |s| fmt_sig(s, 3)),
                        se.map_or("—".into(), |s| fmt_sig(theta.abs() / s, 3)),
                    ]
                })
                .collect();
            Table {
                caption,
                header: ["term", "θ", "standard error", "|t|"]
                    .map(String::from)
                    .to_vec(),
                rows,
            }
        })
        .collect()
}

/// The HTML report of a comparison of the model in `model` with the record in `data` (names for
/// the text): the tables above and four figures (outputs and errors over the rows, the
/// residuals' autocorrelation, their cross-correlation with each input, each with its band).
pub fn report(c: &Comparison, model: &str, data: &str) -> Result<Report, ReportError> {
    let rows: Vec<f64> = (0..c.measured.len()).map(|k| k as f64).collect();
    let from_start = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .enumerate()
            .map(|(k, x)| if k < c.start { f64::NAN } else { *x })
            .collect()
    };
    let dashed = Style {
        dashed: true,
        ..Style::default()
    };
    let outputs = Chart::new("Measured and model outputs", "", c.output.clone())
        .with_series(Series::new("measured", rows.clone(), c.measured.clone()))
        .with_series(Series::new(
            "free run",
            rows.clone(),
            from_start(&c.free_run),
        ))
        .with_series(
            Series::new("one-step", rows.clone(), from_start(&c.one_step)).with_style(dashed),
        );
    let error = |model: &[f64]| -> Vec<f64> {
        c.measured
            .iter()
            .zip(model)
            .enumerate()
            .map(|(k, (y, m))| if k < c.start { f64::NAN } else { y - m })
            .collect()
    };
    let errors = Chart::new("Errors", "row", format!("{} − model", c.output))
        .with_series(Series::new("free run", rows.clone(), error(&c.free_run)))
        .with_series(Series::new("one-step", rows.clone(), error(&c.one_step)).with_style(dashed));
    let band = || Band::new("95 % band", -c.band, c.band);
    let taus: Vec<f64> = (0..=c.lags).map(|t| t as f64).collect();
    let auto = Chart::new("Autocorrelation of the one-step residuals", "lag τ", "r(τ)")
        .with_series(Series::new("r(τ)", taus, c.autocorrelation.clone()))
        .with_band(band());
    let both: Vec<f64> = (0..=2 * c.lags).map(|i| i as f64 - c.lags as f64).collect();
    let mut cross = Chart::new(
        "Cross-correlation of the one-step residuals with the inputs",
        "lag τ (residual after input)",
        "r(τ)",
    )
    .with_band(band());
    for x in &c.cross {
        cross = cross.with_series(Series::new(x.input.clone(), both.clone(), x.r.clone()));
    }
    let figure = |svg, caption: &str, file_stem: &str| Block::Figure {
        svg,
        caption: caption.to_owned(),
        file_stem: file_stem.to_owned(),
    };
    let mut parameters: Vec<Block> = parameter_tables(c).into_iter().map(Block::Table).collect();
    parameters.insert(
        0,
        Block::Paragraph(
            "Least-squares covariance σ̂² (ΦᵀWΦ)⁻¹ of each local model on this record, σ̂² from its own weighted one-step residuals.".into(),
        ),
    );
    Ok(Report {
        title: format!("{model} on {data}"),
        intro: format!(
            "The model's free-run simulation (from the inputs alone) and one-step-ahead prediction (from the measured outputs) against the measured '{}', scored from row {} on.",
            c.output, c.start
        ),
        sections: vec![
            Section {
                heading: "Fit".into(),
                blocks: vec![
                    Block::Table(fit_table(c)),
                    figure(
                        render_stacked_svg(&[outputs, errors], 900, 300)?,
                        "Measured output, free run and one-step prediction; their errors.",
                        "compare_outputs",
                    ),
                ],
            },
            Section {
                heading: "Residual tests".into(),
                blocks: vec![
                    Block::Table(residual_table(c)),
                    figure(
                        render_svg(&auto, 900, 320)?,
                        "Autocorrelation of the one-step residuals with the 95 % band of a white sequence.",
                        "compare_autocorrelation",
                    ),
                    figure(
                        render_svg(&cross, 900, 320)?,
                        "Cross-correlation of the one-step residuals with each input.",
                        "compare_cross_correlation",
                    ),
                ],
            },
            Section {
                heading: "Parameters".into(),
                blocks: parameters,
            },
        ],
    })
}
