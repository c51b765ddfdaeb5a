//! [`LocalModel`]: a fitted NARX model (1)/(3) — one-step prediction, free-run simulation,
//! characteristic roots and the stability margin η.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::IdentifyError;
use super::data::Dataset;
use super::metrics;
use super::regressors::{MAX_LAG, Monomial, Regressor, Role, Signal, Structure};

/// How a model output is produced when it is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ErrorKind {
    /// Free-run simulation: the model's own past outputs are fed back (the default).
    #[default]
    Simulation,
    /// One-step-ahead prediction from measured past outputs.
    Prediction,
}

/// The accuracy and stability indices of a model, with what they were measured on (all 0, free
/// run, by default: a model not scored yet).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Indices {
    /// `J`, RMSE (5).
    #[serde(rename = "J", with = "crate::json_float")]
    pub j: f64,
    /// `e_m`, maximum absolute error (5).
    #[serde(with = "crate::json_float")]
    pub e_m: f64,
    /// Stability margin η.
    #[serde(with = "crate::json_float")]
    pub eta: f64,
    /// κ (5).
    #[serde(with = "crate::json_float")]
    pub kappa: f64,
    /// Simulation or prediction errors.
    pub error: ErrorKind,
    /// Scored samples.
    pub samples: usize,
}

/// Range `[min, max]` a signal covered in the training data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// A fitted local NARX model `y(k) = θᵀφ(k)` (3), affine in the control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalModel {
    /// Signals: 0 the output, 1 the control, 2.. other inputs.
    pub signals: Vec<Signal>,
    /// The first `l` terms of the dictionary `d_f` (all the model uses).
    pub dictionary: Vec<Monomial>,
    /// Orders.
    pub structure: Structure,
    /// θ, in the order of [`Structure::regressors`].
    pub theta: Vec<f64>,
    /// Indices measured when the model was chosen.
    pub indices: Indices,
    /// Training range of every signal, by signal index.
    pub ranges: Vec<Range>,
}

impl LocalModel {
    /// The regressors of φ(k), in θ's order.
    pub fn regressors(&self) -> Vec<Regressor> {
        self.structure.regressors(&self.dictionary)
    }

    /// Readable regressor names, in θ's order.
    pub fn term_names(&self) -> Vec<String> {
        self.regressors()
            .iter()
            .map(|r| r.name(&self.signals, &self.dictionary))
            .collect()
    }

    /// The largest lag (rows needed before the first output the model can produce).
    pub fn max_lag(&self) -> usize {
        self.structure.max_lag() + signal_delay(&self.signals)
    }

    /// Checks internal consistency (θ length, dictionary size, signal roles, finite parameters,
    /// a finite `J` and `e_m`): what a model read from a file must satisfy before use.
    pub fn validate(&self) -> Result<(), IdentifyError> {
        let bad = |m: String| Err(IdentifyError::InvalidModel(m));
        if self.signals.len() < 2
            || self.signals[0].role != Role::Output
            || self.signals[1].role != Role::Control
            || self.signals[2..].iter().any(|s| s.role != Role::Input)
        {
            return bad("signals must be the output, then the control, then inputs".into());
        }
        let s = &self.structure;
        if s.n == 0 {
            return bad("n must be at least 1".into());
        }
        if s.n > MAX_LAG || s.nk.saturating_add(s.p) > MAX_LAG {
            return bad(format!(
                "lags beyond the largest, {MAX_LAG}: n = {}, nk = {}, p = {}",
                s.n, s.nk, s.p
            ));
        }
        if self.dictionary.len() != self.structure.l {
            return bad(format!(
                "{} dictionary terms for l = {}",
                self.dictionary.len(),
                self.structure.l
            ));
        }
        for m in &self.dictionary {
            if m.factors.is_empty()
                || m.factors
                    .iter()
                    .any(|&(s, p)| s >= self.signals.len() || p == 0)
                || m.power_of(1) > 1
            {
                return bad("a dictionary term refers to an unknown signal or power".into());
            }
        }
        // φ has at least n + p·l regressors (a term in the output drops out at lag 0 only): a
        // shorter θ is refused before the regressor list of a forged structure is built
        if s.p.saturating_mul(s.l).saturating_add(s.n) > self.theta.len() {
            return bad(format!(
                "{} parameters for n = {}, p = {}, l = {}",
                self.theta.len(),
                s.n,
                s.p,
                s.l
            ));
        }
        let regs = self.regressors().len();
        if self.theta.len() != regs {
            return bad(format!(
                "{} parameters for {regs} regressors",
                self.theta.len()
            ));
        }
        if self.theta.iter().any(|t| !t.is_finite()) {
            return bad("a parameter is not finite".into());
        }
        // `fit` writes no model whose J or e_m is not finite (`MultiFitError::NotFinite`)
        for (name, v) in [("J", self.indices.j), ("e_m", self.indices.e_m)] {
            if !v.is_finite() {
                return bad(format!(
                    "{name} is not finite ({v}): the fit that wrote this model diverged on its validation rows"
                ));
            }
        }
        if self.ranges.len() != self.signals.len() {
            return bad("one training range per signal is required".into());
        }
        // the range check of `simulate` would be meaningless
        if let Some((sig, r)) = self
            .signals
            .iter()
            .zip(&self.ranges)
            .find(|(_, r)| r.min.is_nan() || r.max.is_nan() || r.min > r.max)
        {
            return bad(format!(
                "the training range of '{}' is [{}, {}]: min must not exceed max",
                sig.name, r.min, r.max
            ));
        }
        Ok(())
    }

    /// The signal columns this model reads from `data`, by signal index (0 = measured output).
    pub fn columns<'a>(&self, data: &'a Dataset) -> Result<Vec<&'a [f64]>, IdentifyError> {
        self.signals
            .iter()
            .map(|s| data.column(&s.name).map_err(IdentifyError::from))
            .collect()
    }

    /// One-step-ahead prediction (3) at every row `k ≥ max_lag` from measured outputs; rows before
    /// take the measured output. `columns` as from [`LocalModel::columns`].
    pub fn predict(&self, columns: &[&[f64]]) -> Vec<f64> {
        let regs = self.regressors();
        let y = columns[0];
        let start = self.max_lag().min(y.len());
        let mut out = y[..start].to_vec();
        out.extend((start..y.len()).map(|k| {
            regs.iter()
                .zip(&self.theta)
                .map(|(r, t)| t * r.value(&self.dictionary, y, columns, k))
                .sum::<f64>()
        }));
        out
    }

    /// Free-run simulation: rows `< start` (at least `max_lag`) copy the measured output as the
    /// initial condition; from `start` on the model's own outputs are fed back and only the
    /// inputs are read. Returns one value per row ([`LocalModel::simulate_runs`] with every row
    /// active).
    pub fn simulate(&self, columns: &[&[f64]], start: usize) -> Vec<f64> {
        self.simulate_runs(columns, start, |_| true)
    }

    /// Free-run simulation restarted on every run of consecutive `active` rows `k ≥ start`
    /// (`start` at least `max_lag`): each run starts from the measured outputs of the `max_lag`
    /// rows before it, and inside it the model's own outputs are fed back. Inactive rows (and
    /// rows before `start`) copy the measured output. This is how a local model is scored on the
    /// rows of its mode alone.
    ///
    /// The part of θᵀφ that holds no output is computed first ([`LocalModel::output_free`]), so
    /// the recursion itself touches only the output terms and allocates nothing.
    ///
    /// ```
    /// use mmnarx::identify::model::{LocalModel, Range};
    /// use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
    /// let signals = vec![
    ///     Signal { name: "y".into(), role: Role::Output },
    ///     Signal { name: "u".into(), role: Role::Control },
    /// ];
    /// // y(k) = 0.5 y(k-1) + u(k-1)
    /// let model = LocalModel {
    ///     signals, dictionary: dictionary(&[1], 1),
    ///     structure: Structure { n: 1, p: 0, nk: 1, l: 1, intercept: false },
    ///     theta: vec![0.5, 1.0],
    ///     indices: Default::default(),
    ///     ranges: vec![Range { min: 0.0, max: 1.0 }; 2],
    /// };
    /// let (y, u) = ([4.0, 8.0, 2.0, 6.0], [0.0; 4]);
    /// // rows 1 and 3 active: each restarts from the measured row before it
    /// let out = model.simulate_runs(&[&y, &u], 1, |k| k % 2 == 1);
    /// assert_eq!(out, [4.0, 0.5 * 4.0, 2.0, 0.5 * 2.0]);
    /// ```
    pub fn simulate_runs(
        &self,
        columns: &[&[f64]],
        start: usize,
        active: impl Fn(usize) -> bool,
    ) -> Vec<f64> {
        let y_meas = columns[0];
        let n = y_meas.len();
        let lag = self.max_lag();
        let start = start.max(lag).min(n);
        let mut out = vec![0.0; n];
        let recursive = self.output_free(columns, start, &mut out);
        out[..start].copy_from_slice(&y_meas[..start]);
        // the outputs fed back: measured outside the runs, simulated inside
        let mut fed = y_meas.to_vec();
        let mut in_run = false;
        for k in start..n {
            if !active(k) {
                out[k] = y_meas[k];
                if in_run {
                    fed[k - lag..k].copy_from_slice(&y_meas[k - lag..k]);
                    in_run = false;
                }
                continue;
            }
            in_run = true;
            let mut acc = out[k];
            for (r, t) in &recursive {
                acc += t * r.value(&self.dictionary, &fed, columns, k);
            }
            out[k] = acc;
            fed[k] = acc;
        }
        out
    }

    /// Adds the part of `θᵀφ(k)` (3) that holds no output (input terms and the intercept) to
    /// `out[k]` for every row `k ≥ start` (`start` at least `max_lag`, `out` one value per row),
    /// and returns the output-holding regressors with their parameters, in θ's order: what a
    /// free-run recursion still has to evaluate. Each dictionary term's column is computed once
    /// and then added at every lag it appears with, so the pass is a few vectorised loops.
    ///
    /// ```
    /// use mmnarx::identify::model::{LocalModel, Range};
    /// use mmnarx::identify::regressors::{dictionary, Role, Signal, Structure};
    /// let signals = vec![
    ///     Signal { name: "y".into(), role: Role::Output },
    ///     Signal { name: "u".into(), role: Role::Control },
    /// ];
    /// // y(k) = 0.5 y(k-1) + 2 u(k-1) + 3
    /// let structure = Structure { n: 1, p: 0, nk: 1, l: 1, intercept: true };
    /// let model = LocalModel {
    ///     signals, dictionary: dictionary(&[1], 1), structure, theta: vec![0.5, 2.0, 3.0],
    ///     indices: Default::default(),
    ///     ranges: vec![Range { min: 0.0, max: 1.0 }; 2],
    /// };
    /// let (y, u) = ([0.0; 3], [1.0, 2.0, 0.0]);
    /// let mut out = [0.0; 3];
    /// let rest = model.output_free(&[&y, &u], 1, &mut out);
    /// assert_eq!(out, [0.0, 2.0 * 1.0 + 3.0, 2.0 * 2.0 + 3.0]);
    /// assert_eq!(rest.len(), 1); // 0.5 y(k-1)
    /// ```
    pub fn output_free(
        &self,
        columns: &[&[f64]],
        start: usize,
        out: &mut [f64],
    ) -> Vec<(Regressor, f64)> {
        self.output_free_with(columns, start, out, &TermColumns::default())
    }

    /// [`LocalModel::output_free`] reading the term columns held in `shared` (computed on
    /// `columns`); the terms it does not hold are evaluated here. Models run on the same
    /// `columns` (the modes of a multiple model, the candidates of a mode) can so share each
    /// term's column.
    pub(crate) fn output_free_with(
        &self,
        columns: &[&[f64]],
        start: usize,
        out: &mut [f64],
        shared: &TermColumns,
    ) -> Vec<(Regressor, f64)> {
        let n = out.len();
        let start = start.max(self.max_lag()).min(n);
        let own = TermColumns::new(
            columns,
            self.dictionary.iter().filter(|m| shared.get(m).is_none()),
        );
        let mut recursive = Vec::new();
        let mut free = Vec::new();
        let mut intercept = 0.0;
        for (r, &t) in self.regressors().iter().zip(&self.theta) {
            match *r {
                Regressor::Intercept => intercept += t,
                Regressor::Term { term, lag } if !self.dictionary[term].has_output() => {
                    let m = &self.dictionary[term];
                    if let Some(column) = shared.get(m).or_else(|| own.get(m)) {
                        free.push((column, lag, t));
                    }
                }
                _ => recursive.push((*r, t)),
            }
        }
        // Blocks of rows small enough to stay in L1 while every term is added to them.
        const BLOCK: usize = 256;
        let mut k0 = start;
        while k0 < n {
            let k1 = (k0 + BLOCK).min(n);
            let block = &mut out[k0..k1];
            if intercept != 0.0 {
                block.iter_mut().for_each(|o| *o += intercept);
            }
            for &(column, lag, t) in &free {
                for (o, v) in block.iter_mut().zip(&column[k0 - lag..k1 - lag]) {
                    *o += t * v;
                }
            }
            k0 = k1;
        }
        recursive
    }

    /// The autoregressive coefficients `a_1 … a_n` of (1).
    pub fn ar_coefficients(&self) -> Vec<f64> {
        self.regressors()
            .iter()
            .zip(&self.theta)
            .filter_map(|(r, &t)| matches!(r, Regressor::Autoregressive { .. }).then_some(t))
            .collect()
    }

    /// Moduli of the roots of the characteristic polynomial `zⁿ − a_1 zⁿ⁻¹ − … − a_n` of (1).
    pub fn root_moduli(&self) -> Vec<f64> {
        characteristic_root_moduli(&self.ar_coefficients())
    }

    /// Stability margin η of (5). Output-holding polynomial terms of `d` are not
    /// part of the characteristic polynomial; a free-run simulation that diverges because of them
    /// is caught by the search's error indices instead.
    pub fn eta(&self) -> f64 {
        metrics::stability_margin(&self.root_moduli())
    }
}

impl LocalModel {
    /// Moduli of the zeros of the control polynomial `B(z) = b_0 z^p + b_1 z^{p−1} + … + b_p` at
    /// row `k`, where `b_j` gathers the coefficients of every term holding `u(k − nk − j)`, each
    /// multiplied by its other factors at that instant: the model around the operating point of
    /// row `k` is `A(q) y = B(q) u(k − nk) + …`, and the inversion (12) solves `B` for the newest
    /// control, so it is stable only where every zero lies inside the unit circle (a
    /// minimum-phase model). `b_0 = 0` gives `[∞]`. The caller guarantees `k ≥ max_lag`.
    pub fn control_zero_moduli(&self, columns: &[&[f64]], k: usize) -> Vec<f64> {
        self.control_zeros_with(&self.control_terms(), columns, k)
    }

    /// The largest control-zero modulus ([`LocalModel::control_zero_moduli`]) over `rows` (each
    /// at least `max_lag`); below 1 the model's inverse is stable at all those operating points.
    pub fn max_control_zero(&self, columns: &[&[f64]], rows: impl Iterator<Item = usize>) -> f64 {
        let terms = self.control_terms();
        rows.map(|k| {
            self.control_zeros_with(&terms, columns, k)
                .into_iter()
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
    }

    /// The first row of `rows` (each at least `max_lag`) where some control zero
    /// ([`LocalModel::control_zero_moduli`]) lies on or outside the unit circle, by the
    /// Schur–Cohn test ([`roots_inside_unit_circle`], no eigenvalues); `None` if the model's
    /// inverse is stable at all of them.
    pub fn first_row_not_invertible(
        &self,
        columns: &[&[f64]],
        mut rows: impl Iterator<Item = usize>,
    ) -> Option<usize> {
        let terms = self.control_terms();
        let mut b = vec![0.0; self.structure.p + 1];
        rows.find(|&k| {
            self.control_polynomial(&terms, columns, k, &mut b)
                .is_none_or(|a| !roots_inside_unit_circle(&a))
        })
    }

    /// The coefficients `b_0 … b_p` of the control polynomial at row `k` into `b`, from the
    /// model's [`LocalModel::control_terms`], and those of `B(z)/b_0 = z^p − a_1 z^{p−1} − …`,
    /// `a_j = −b_j/b_0` (`None` where `b_0` is 0 or not finite: no zeros to find).
    fn control_polynomial(
        &self,
        terms: &[ControlTerm<'_>],
        columns: &[&[f64]],
        k: usize,
        b: &mut [f64],
    ) -> Option<Vec<f64>> {
        b.fill(0.0);
        for &ControlTerm {
            j,
            term: m,
            lag,
            theta: t,
        } in terms
        {
            let at = k - lag;
            let others = m.eval(|s| if s == 1 { 1.0 } else { columns[s][at] });
            if let Some(bj) = b.get_mut(j) {
                *bj += t * others;
            }
        }
        (b[0] != 0.0 && b[0].is_finite()).then(|| b[1..].iter().map(|bj| -bj / b[0]).collect())
    }

    /// The terms of θ holding the control to the first power at a lag of at least `nk`, in θ's
    /// order.
    fn control_terms(&self) -> Vec<ControlTerm<'_>> {
        let nk = self.structure.nk;
        self.regressors()
            .iter()
            .zip(&self.theta)
            .filter_map(|(r, &t)| match *r {
                Regressor::Term { term, lag } => {
                    let m = self.dictionary.get(term)?;
                    (m.power_of(1) == 1 && lag >= nk).then_some(ControlTerm {
                        j: lag - nk,
                        term: m,
                        lag,
                        theta: t,
                    })
                }
                _ => None,
            })
            .collect()
    }

    /// [`LocalModel::control_zero_moduli`] from the model's [`LocalModel::control_terms`].
    fn control_zeros_with(
        &self,
        terms: &[ControlTerm<'_>],
        columns: &[&[f64]],
        k: usize,
    ) -> Vec<f64> {
        let mut b = vec![0.0; self.structure.p + 1];
        match self.control_polynomial(terms, columns, k, &mut b) {
            Some(a) => characteristic_root_moduli(&a),
            None => vec![f64::INFINITY],
        }
    }
}

/// A term of θ holding the control `u(k − nk − j)` to the first power: its share of the control
/// polynomial's coefficient `b_j` ([`LocalModel::control_zero_moduli`]).
#[derive(Debug, Clone, Copy)]
struct ControlTerm<'a> {
    /// `j = lag − nk`.
    j: usize,
    /// The monomial.
    term: &'a Monomial,
    /// Its lag.
    lag: usize,
    /// Its parameter.
    theta: f64,
}

/// The columns `m(k)` of dictionary terms that hold no output (products of signal powers, (2)),
/// at every row of some signal columns: evaluated once and read by every model run on those
/// columns (the Gram pass and refits of a search, the modes of a multiple model).
#[derive(Debug, Clone, Default)]
pub struct TermColumns {
    terms: Vec<(Monomial, Vec<f64>)>,
}

impl TermColumns {
    /// The output-free terms among `monomials` (each once), evaluated at every row of `columns`
    /// (signal index order, as [`LocalModel::columns`]).
    ///
    /// ```
    /// use mmnarx::identify::model::TermColumns;
    /// use mmnarx::identify::regressors::dictionary;
    /// let (y, u, x) = ([0.0; 2], [1.0, 2.0], [3.0, 4.0]);
    /// let dict = dictionary(&[1, 2], 2); // u, x, u·x, x²
    /// let terms = TermColumns::new(&[&y, &u, &x], &dict);
    /// assert_eq!(terms.get(&dict[2]), Some(&[3.0, 8.0][..]));
    /// assert_eq!(terms.get(&dict[3]), Some(&[9.0, 16.0][..]));
    /// ```
    pub fn new<'m>(columns: &[&[f64]], monomials: impl IntoIterator<Item = &'m Monomial>) -> Self {
        let rows = columns.first().map_or(0, |c| c.len());
        let mut distinct: Vec<&Monomial> = Vec::new();
        for m in monomials {
            if !m.has_output() && !distinct.contains(&m) {
                distinct.push(m);
            }
        }
        let column = |m: &Monomial| (m.clone(), m.column(columns));
        // the columns of a long record in parallel; a few rows are not worth a task
        let terms = if rows * distinct.len() < 1 << 16 {
            distinct.into_iter().map(column).collect()
        } else {
            distinct.into_par_iter().map(column).collect()
        };
        Self { terms }
    }

    /// The column of term `m`, if held.
    pub fn get(&self, m: &Monomial) -> Option<&[f64]> {
        self.terms
            .iter()
            .find(|(t, _)| t == m)
            .map(|(_, c)| c.as_slice())
    }
}

/// The largest delay `D` of a delayed-copy signal `NAME@D` among `signals` (0 if none): its
/// first `D` rows are not real data, so every model reading it starts `D` rows later.
pub(crate) fn signal_delay(signals: &[Signal]) -> usize {
    signals
        .iter()
        .filter_map(|s| super::data::split_delayed(&s.name).ok().flatten())
        .map(|(_, d)| d)
        .max()
        .unwrap_or(0)
}

/// Whether every root of `zⁿ − a_1 zⁿ⁻¹ − … − a_n` lies strictly inside the unit circle, by the
/// Schur–Cohn test: with the coefficients `c_0 = 1, c_i = −a_i` (highest power first), the
/// reflection coefficient `k = c_n / c_0` must satisfy `|k| < 1`, and the polynomial of degree
/// `n − 1` with coefficients `c_i − k c_{n−i}` must pass in turn. `n²` operations and no
/// eigenvalues: the answer of `max(`[`characteristic_root_moduli`]`) < 1` but at roots within
/// rounding of the circle. Non-finite coefficients fail.
///
/// ```
/// use mmnarx::identify::model::roots_inside_unit_circle;
/// // (z − 0.5)(z − 0.2): inside; (z − 0.5)(z + 1.1) = z² + 0.6 z − 0.55: a root at −1.1
/// assert!(roots_inside_unit_circle(&[0.7, -0.1]));
/// assert!(!roots_inside_unit_circle(&[-0.6, 0.55]));
/// // z² + 0.81: roots ±0.9i
/// assert!(roots_inside_unit_circle(&[0.0, -0.81]));
/// assert!(roots_inside_unit_circle(&[]));
/// ```
pub fn roots_inside_unit_circle(a: &[f64]) -> bool {
    let mut c: Vec<f64> = std::iter::once(1.0).chain(a.iter().map(|x| -x)).collect();
    for n in (1..c.len()).rev() {
        let k = c[n] / c[0];
        // NaN fails too
        if k.abs() >= 1.0 || k.is_nan() {
            return false;
        }
        for i in 0..=n / 2 {
            let (lo, hi) = (c[i], c[n - i]);
            c[i] = lo - k * hi;
            c[n - i] = hi - k * lo;
        }
        c.truncate(n);
    }
    true
}

/// Moduli of the roots of `zⁿ − a_1 zⁿ⁻¹ − … − a_n`, as the eigenvalues of its companion matrix.
/// A failed eigenvalue computation returns `[∞]` (treated as unstable).
///
/// ```
/// use mmnarx::identify::model::characteristic_root_moduli;
/// // (z − 0.5)(z − 0.2) = z² − 0.7 z + 0.1  →  a_1 = 0.7, a_2 = −0.1
/// let mut r = characteristic_root_moduli(&[0.7, -0.1]);
/// r.sort_by(f64::total_cmp);
/// assert!((r[0] - 0.2).abs() < 1e-12 && (r[1] - 0.5).abs() < 1e-12);
/// ```
pub fn characteristic_root_moduli(a: &[f64]) -> Vec<f64> {
    let n = a.len();
    match n {
        0 => Vec::new(),
        1 => vec![a[0].abs()],
        _ => {
            let companion = faer::Mat::<f64>::from_fn(n, n, |i, j| {
                if i == 0 {
                    a[j]
                } else if i == j + 1 {
                    1.0
                } else {
                    0.0
                }
            });
            match companion.eigenvalues() {
                Ok(ev) => ev.iter().map(|c| c.re.hypot(c.im)).collect(),
                Err(_) => vec![f64::INFINITY],
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Term columns of a long record (evaluated in parallel, factor by factor) are each row's
    /// [`Monomial::eval`], bit for bit.
    #[test]
    fn term_columns_of_a_long_record_are_each_rows_value() {
        use crate::identify::regressors::dictionary;
        let rows = 30_000;
        let cols: Vec<Vec<f64>> = (0..3)
            .map(|s| {
                (0..rows)
                    .map(|k| ((k * (7 + s) % 101) as f64 - 50.0) / 7.0)
                    .collect()
            })
            .collect();
        let cols: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let dict = dictionary(&[0, 1, 2], 5);
        let terms = TermColumns::new(&cols, &dict);
        let mut held = 0;
        for m in &dict {
            match terms.get(m) {
                Some(column) => {
                    held += 1;
                    for (k, v) in column.iter().enumerate() {
                        let want = m.eval(|s| cols[s][k]);
                        assert_eq!(v.to_bits(), want.to_bits(), "{m:?} row {k}");
                    }
                }
                None => assert!(m.has_output(), "{m:?} not held"),
            }
        }
        assert_eq!(held, dict.iter().filter(|m| !m.has_output()).count());
    }

    #[test]
    fn complex_roots_moduli() {
        // z² − 2 r cos(w) z + r²: roots r e^{±iw}
        let (r, w) = (0.8f64, 0.7f64);
        let m = characteristic_root_moduli(&[2.0 * r * w.cos(), -r * r]);
        assert!(m.iter().all(|v| (v - r).abs() < 1e-12));
        let eta = metrics::stability_margin(&m);
        assert!((eta - (1.0 + (1.0 - r).ln())).abs() < 1e-12);
    }

    #[test]
    fn control_zeros_by_hand() {
        use crate::identify::regressors::{Role, Structure, dictionary};
        // y(k) = 0.5 y(k-1) + 1.0 u(k-1) + 0.3 u(k-2) + 0.2 u(k-2)·x(k-2):
        // B(z) = 1.0 z + (0.3 + 0.2 x); at x = 2 the zero is −0.7, at x = 5 it is −1.3.
        let sig = |n: &str, role| Signal {
            name: n.into(),
            role,
        };
        let r = Range { min: 0.0, max: 1.0 };
        let model = LocalModel {
            signals: vec![
                sig("y", Role::Output),
                sig("u", Role::Control),
                sig("x", Role::Input),
            ],
            dictionary: dictionary(&[1, 2], 2)[..3].to_vec(), // u, x, u·x
            structure: Structure {
                n: 1,
                p: 1,
                nk: 1,
                l: 3,
                intercept: false,
            },
            theta: vec![0.5, 1.0, 0.0, 0.0, 0.3, 0.0, 0.2],
            indices: Indices::default(),
            ranges: vec![r; 3],
        };
        let y = [0.0; 4];
        let u = [0.0; 4];
        let x = [2.0, 2.0, 5.0, 5.0];
        let cols: Vec<&[f64]> = vec![&y, &u, &x];
        // row 2: terms at lag 1 read row 1 (x = 2), at lag 2 row 0 (x = 2)
        let z = model.control_zero_moduli(&cols, 2);
        assert!((z[0] - 0.7).abs() < 1e-12, "{z:?}");
        let z = model.control_zero_moduli(&cols, 3); // lag-2 terms read row 1: x = 2 still
        assert!((z[0] - 0.7).abs() < 1e-12);
        assert_eq!(model.first_row_not_invertible(&cols, 2..4), None);
        let x = [5.0; 4];
        let cols: Vec<&[f64]> = vec![&y, &u, &x];
        assert!((model.max_control_zero(&cols, 2..4) - 1.3).abs() < 1e-12);
        assert_eq!(model.first_row_not_invertible(&cols, 2..4), Some(2));
        // the zero −(0.3 + 0.2 x(k − 2)) leaves the circle at the first row reading x = 5
        let x = [2.0, 2.0, 2.0, 2.0, 5.0, 5.0, 5.0];
        let (y, u) = ([0.0; 7], [0.0; 7]);
        let cols: Vec<&[f64]> = vec![&y, &u, &x];
        assert_eq!(model.first_row_not_invertible(&cols, 2..7), Some(6));
    }

    /// The Schur–Cohn test agrees with the eigenvalue moduli on random polynomials of degree 0
    /// to 6 (real and complex roots, moduli up to 1.5, none within 1e-6 of the circle).
    #[test]
    fn schur_cohn_agrees_with_the_root_moduli() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(21);
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..4000 {
            let degree = rng.random_range(0..=6);
            // monic polynomial from its roots: pairs r e^{±iφ} and real roots
            let mut poly = vec![1.0]; // highest power first
            let mut left = degree;
            let radius = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| loop {
                let r: f64 = rng.random_range(0.0..1.5);
                if (r - 1.0).abs() > 1e-6 {
                    break r;
                }
            };
            while left > 0 {
                let r = radius(&mut rng);
                let factor: Vec<f64> = if left >= 2 && rng.random_range(0.0..1.0) < 0.5 {
                    let phi: f64 = rng.random_range(0.0..std::f64::consts::PI);
                    left -= 2;
                    vec![1.0, -2.0 * r * phi.cos(), r * r]
                } else {
                    left -= 1;
                    vec![
                        1.0,
                        if rng.random_range(0.0..1.0) < 0.5 {
                            -r
                        } else {
                            r
                        },
                    ]
                };
                let mut next = vec![0.0; poly.len() + factor.len() - 1];
                for (i, p) in poly.iter().enumerate() {
                    for (j, f) in factor.iter().enumerate() {
                        next[i + j] += p * f;
                    }
                }
                poly = next;
            }
            let a: Vec<f64> = poly[1..].iter().map(|c| -c).collect();
            let by_eig = characteristic_root_moduli(&a)
                .into_iter()
                .fold(0.0, f64::max)
                < 1.0;
            assert_eq!(roots_inside_unit_circle(&a), by_eig, "{a:?}");
            if by_eig {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(
            inside > 500 && outside > 500,
            "{inside} inside, {outside} outside"
        );
        assert!(!roots_inside_unit_circle(&[f64::NAN]));
        assert!(!roots_inside_unit_circle(&[0.5, f64::INFINITY]));
    }

    #[test]
    fn unstable_roots_give_minus_infinity() {
        // (z − 1.2)(z − 0.1) = z² − 1.3 z + 0.12
        let m = characteristic_root_moduli(&[1.3, -0.12]);
        assert_eq!(metrics::stability_margin(&m), f64::NEG_INFINITY);
    }

    #[test]
    fn third_order_real_roots() {
        // (z−0.9)(z+0.5)(z−0.3) = z³ − 0.7 z² − 0.33 z + 0.135
        let mut m = characteristic_root_moduli(&[0.7, 0.33, -0.135]);
        m.sort_by(f64::total_cmp);
        for (got, want) in m.iter().zip([0.3, 0.5, 0.9]) {
            assert!((got - want).abs() < 1e-10, "{got} {want}");
        }
    }
}
