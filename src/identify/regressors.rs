//! The regressors of a control-affine polynomial NARX model, (1)–(3) of the paper.
//!
//! Signals are numbered in one fixed way everywhere: index 0 is the output `y`, index 1 the
//! control `u`, indices 2.. the other measured inputs in the order the user named them.
//!
//! The term dictionary `d_f` holds every monomial of degree 1..`s_max` of the signals that enter
//! `d` (the control first, then the other inputs in the order given), in **graded, then
//! lexicographic** order: all degree-1 terms, then all degree-2 terms, and so on; within a degree,
//! the combinations with repetition of the signal list in lexicographic order. Monomials in which
//! `u` has a power above 1 are dropped, which keeps the model affine in the control (2). The
//! output may enter `d` too (a full polynomial NARX, still affine in `u`): its monomials are then
//! lagged at least one sample, and its degree-1 term is left out because it repeats the
//! autoregressive part. With signals `u, x` and `s_max = 3` the order is
//! `u, x, u·x, x², u·x², x³`. The structure search takes "the first l elements" of this list.
//!
//! A model with `n` output lags, `p` input lags, input delay `nk` and `l` terms has, in this
//! order, the regressors of `φ(k)` (3): `y(k−1) … y(k−n)`, then for `j = 0..p` the `l` terms at
//! `k − nk − j`, then the intercept if there is one.

use serde::{Deserialize, Serialize};

/// The part a signal plays in a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The modelled output `y` (always signal 0).
    Output,
    /// The control `u` (always signal 1).
    Control,
    /// Another measured input.
    Input,
}

/// A named signal of a model.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Signal {
    /// Column name in the data.
    pub name: String,
    /// Its role.
    pub role: Role,
}

pub(crate) use mmnarx_core::math::power;

/// One monomial of `d_f`: a product of signal powers at one instant, e.g. `u·x²`.
///
/// Factors are `(signal index, power ≥ 1)`, in the dictionary's signal order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Monomial {
    /// `(signal index, power)` pairs.
    pub factors: Vec<(usize, u32)>,
}

impl Monomial {
    /// Total degree.
    pub fn degree(&self) -> u32 {
        self.factors.iter().map(|f| f.1).sum()
    }

    /// Power of signal `s` in this monomial (0 if absent).
    pub fn power_of(&self, s: usize) -> u32 {
        self.factors.iter().find(|f| f.0 == s).map_or(0, |f| f.1)
    }

    /// Whether the output `y` (signal 0) is a factor.
    pub fn has_output(&self) -> bool {
        self.power_of(0) > 0
    }

    /// Value of the monomial given each factor signal's value.
    #[inline]
    pub fn eval(&self, value: impl Fn(usize) -> f64) -> f64 {
        self.factors
            .iter()
            .fold(1.0, |acc, &(s, pw)| acc * power(value(s), pw))
    }

    /// The monomial at every row of `columns` (signal index order): `∏ columns[s]^pw`, factor by
    /// factor over whole columns (vectorised), each value the same bits as [`Monomial::eval`].
    ///
    /// ```
    /// use mmnarx::identify::regressors::Monomial;
    /// let m = Monomial { factors: vec![(1, 2), (2, 1)] }; // u²·x
    /// let (y, u, x) = ([0.0; 2], [2.0, 3.0], [5.0, -1.0]);
    /// assert_eq!(m.column(&[&y, &u, &x]), vec![20.0, -9.0]);
    /// ```
    pub fn column(&self, columns: &[&[f64]]) -> Vec<f64> {
        let mut out = Vec::new();
        self.column_into(columns, &mut out);
        out
    }

    /// [`Monomial::column`] into `out` (resized to the rows of `columns`), reusing its memory.
    ///
    /// ```
    /// use mmnarx::identify::regressors::Monomial;
    /// let m = Monomial { factors: vec![(0, 2)] }; // y²
    /// let mut out = vec![7.0; 5];
    /// m.column_into(&[&[3.0, -1.0]], &mut out);
    /// assert_eq!(out, [9.0, 1.0]);
    /// ```
    pub fn column_into(&self, columns: &[&[f64]], out: &mut Vec<f64>) {
        let rows = columns.first().map_or(0, |c| c.len());
        out.clear();
        out.resize(rows, 1.0);
        for &(s, pw) in &self.factors {
            for (o, x) in out.iter_mut().zip(columns[s]) {
                *o *= power(*x, pw);
            }
        }
    }

    /// Readable name at a lag: `u(k-2)*map(k-2)^2`.
    pub fn name(&self, signals: &[Signal], lag: usize) -> String {
        self.factors
            .iter()
            .map(|&(s, pw)| {
                let base = signal_at(signals, s, lag);
                if pw == 1 {
                    base
                } else {
                    format!("{base}^{pw}")
                }
            })
            .collect::<Vec<_>>()
            .join("*")
    }
}

fn signal_at(signals: &[Signal], s: usize, lag: usize) -> String {
    let name = signals.get(s).map_or("?", |sig| sig.name.as_str());
    if lag == 0 {
        format!("{name}(k)")
    } else {
        format!("{name}(k-{lag})")
    }
}

/// The full, ordered term dictionary `d_f` (see the module documentation for the order).
///
/// ```
/// use mmnarx::identify::regressors::{dictionary, Role, Signal};
/// let signals = vec![
///     Signal { name: "y".into(), role: Role::Output },
///     Signal { name: "u".into(), role: Role::Control },
///     Signal { name: "x".into(), role: Role::Input },
/// ];
/// let d = dictionary(&[1, 2], 3);
/// let names: Vec<String> = d.iter().map(|m| m.name(&signals, 1)).collect();
/// assert_eq!(names, ["u(k-1)", "x(k-1)", "u(k-1)*x(k-1)", "x(k-1)^2",
///                    "u(k-1)*x(k-1)^2", "x(k-1)^3"]);
/// ```
///
/// `d_signals` lists the signal indices that enter `d`, the control (1) first; `s_max ≥ 1`.
pub fn dictionary(d_signals: &[usize], s_max: u32) -> Vec<Monomial> {
    dictionary_within(d_signals, s_max, usize::MAX).unwrap_or_default()
}

/// [`dictionary`], or `None` when it holds more than `limit` terms; then no more than
/// `limit + 1` of them are built. The degrees stop early once one adds no term (the control
/// alone: `u²…` are dropped), so a huge `s_max` costs nothing there.
///
/// ```
/// use mmnarx::identify::regressors::dictionary_within;
/// assert_eq!(dictionary_within(&[1], u32::MAX, 10).map(|d| d.len()), Some(1));
/// assert_eq!(dictionary_within(&[1, 2], 3, 6).map(|d| d.len()), Some(6));
/// assert!(dictionary_within(&[1, 2], u32::MAX, 1000).is_none());
/// ```
pub fn dictionary_within(d_signals: &[usize], s_max: u32, limit: usize) -> Option<Vec<Monomial>> {
    let mut out = Vec::new();
    for degree in 1..=s_max {
        let before = out.len();
        let mut combo = Vec::with_capacity(degree as usize);
        combinations(d_signals, degree as usize, 0, limit, &mut combo, &mut out);
        if out.len() > limit {
            return None;
        }
        if out.len() == before {
            // every term of a higher degree would hold this degree's (dropped) ones
            break;
        }
    }
    Some(out)
}

/// Appends, in lexicographic order, every multiset of `k` positions of `signals` starting at
/// `from`, as monomials, skipping `u²…` and the bare output; stops once `out` holds more than
/// `limit`.
fn combinations(
    signals: &[usize],
    k: usize,
    from: usize,
    limit: usize,
    combo: &mut Vec<usize>,
    out: &mut Vec<Monomial>,
) {
    if out.len() > limit {
        return;
    }
    if combo.len() == k {
        let mut factors: Vec<(usize, u32)> = Vec::new();
        for &pos in combo.iter() {
            let s = signals[pos];
            match factors.last_mut() {
                Some(last) if last.0 == s => last.1 += 1,
                _ => factors.push((s, 1)),
            }
        }
        let m = Monomial { factors };
        let affine = m.power_of(1) <= 1;
        let bare_output = m.factors == [(0, 1)];
        if affine && !bare_output {
            out.push(m);
        }
        return;
    }
    for pos in from..signals.len() {
        combo.push(pos);
        combinations(signals, k, pos, limit, combo, out);
        combo.pop();
    }
}

/// One entry of `φ(k)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Regressor {
    /// `y(k − lag)`, the autoregressive part.
    Autoregressive {
        /// Lag ≥ 1.
        lag: usize,
    },
    /// Dictionary term number `term` evaluated at `k − lag`.
    Term {
        /// Index into the dictionary.
        term: usize,
        /// Lag ≥ 0 (≥ 1 when the term holds the output).
        lag: usize,
    },
    /// The constant 1.
    Intercept,
}

impl Regressor {
    /// Largest lag this regressor reaches back.
    pub fn lag(&self) -> usize {
        match *self {
            Regressor::Autoregressive { lag } | Regressor::Term { lag, .. } => lag,
            Regressor::Intercept => 0,
        }
    }

    /// Readable name, e.g. `y(k-1)`, `u(k-2)*map(k-2)`, `1`.
    pub fn name(&self, signals: &[Signal], dict: &[Monomial]) -> String {
        match *self {
            Regressor::Autoregressive { lag } => signal_at(signals, 0, lag),
            Regressor::Term { term, lag } => dict
                .get(term)
                .map_or_else(|| format!("term{term}(k-{lag})"), |m| m.name(signals, lag)),
            Regressor::Intercept => "1".to_owned(),
        }
    }

    /// Value at row `k`: `y` supplies the output (measured or simulated), `signals[s]` the other
    /// columns. The caller guarantees `k ≥ lag`.
    #[inline]
    pub fn value(&self, dict: &[Monomial], y: &[f64], signals: &[&[f64]], k: usize) -> f64 {
        self.value_at(dict, (y, k), signals, k)
    }

    /// [`Regressor::value`] with the output at its own row: `y.0` holds the output of row `k`
    /// at `y.1` (a run's outputs, say, in a buffer of their own).
    #[inline]
    pub(crate) fn value_at(
        &self,
        dict: &[Monomial],
        (y, ky): (&[f64], usize),
        signals: &[&[f64]],
        k: usize,
    ) -> f64 {
        match *self {
            Regressor::Autoregressive { lag } => y[ky - lag],
            Regressor::Term { term, lag } => dict[term].eval(|s| {
                if s == 0 {
                    y[ky - lag]
                } else {
                    signals[s][k - lag]
                }
            }),
            Regressor::Intercept => 1.0,
        }
    }
}

/// The largest lag a model may have (`n`, `nk + p`, and a delayed copy's `D`): far beyond any
/// record a polynomial NARX model is fitted on, and small enough that sums of lags never
/// overflow.
pub const MAX_LAG: usize = 1_000_000;

/// The structure of one local model: the orders of (1) and the number of terms taken from `d_f`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Structure {
    /// Output lags `n ≥ 1`.
    pub n: usize,
    /// Input lags: `d(k−nk) … d(k−nk−p)`.
    pub p: usize,
    /// Input delay `nk ≥ 0` (`nk = 0` is direct feed-through).
    pub nk: usize,
    /// Number of leading dictionary terms in `d`.
    pub l: usize,
    /// Whether a constant term is included.
    pub intercept: bool,
}

impl Structure {
    /// The regressors of `φ(k)` in θ's order (module documentation).
    ///
    /// ```
    /// use mmnarx::identify::regressors::{dictionary, Regressor, Structure};
    /// let dict = dictionary(&[1, 2], 2); // u, x, u·x, x²
    /// let s = Structure { n: 2, p: 1, nk: 1, l: 2, intercept: true };
    /// let r = s.regressors(&dict);
    /// assert_eq!(r.len(), 2 + 2 * 2 + 1);
    /// assert_eq!(r[2], Regressor::Term { term: 0, lag: 1 });
    /// assert_eq!(r[5], Regressor::Term { term: 1, lag: 2 });
    /// assert_eq!(r[6], Regressor::Intercept);
    /// ```
    pub fn regressors(&self, dict: &[Monomial]) -> Vec<Regressor> {
        let prefix: Vec<usize> = (0..self.l.min(dict.len())).collect();
        self.regressors_with(dict, &prefix)
    }

    /// The regressors of `φ(k)` with the dictionary terms `terms` (positions in `dict`, in this
    /// order) in place of the first `l`: each enters at every lag `nk + j`, `j = 0..p`, as in
    /// (1). This is the candidate of a greedy term selection over the full `d_f`
    /// (`search::greedy_search`); positions outside `dict` are skipped. `l` is not read.
    ///
    /// ```
    /// use mmnarx::identify::regressors::{dictionary, Regressor, Structure};
    /// let dict = dictionary(&[1, 2], 3); // u, x, u·x, x², u·x², x³
    /// let s = Structure { n: 1, p: 1, nk: 1, l: 2, intercept: false };
    /// let r = s.regressors_with(&dict, &[0, 5]);
    /// assert_eq!(r[1..], [
    ///     Regressor::Term { term: 0, lag: 1 }, Regressor::Term { term: 5, lag: 1 },
    ///     Regressor::Term { term: 0, lag: 2 }, Regressor::Term { term: 5, lag: 2 },
    /// ]);
    /// ```
    pub fn regressors_with(&self, dict: &[Monomial], terms: &[usize]) -> Vec<Regressor> {
        let mut out: Vec<Regressor> = (1..=self.n)
            .map(|lag| Regressor::Autoregressive { lag })
            .collect();
        for j in 0..=self.p {
            let lag = self.nk + j;
            for &term in terms {
                match dict.get(term) {
                    Some(m) if !(lag == 0 && m.has_output()) => {
                        out.push(Regressor::Term { term, lag });
                    }
                    _ => {}
                }
            }
        }
        if self.intercept {
            out.push(Regressor::Intercept);
        }
        out
    }

    /// The largest lag of the structure, `max(n, nk + p)`: the rows needed before the first
    /// regression row.
    pub fn max_lag(&self) -> usize {
        self.n.max(self.nk + self.p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The multiplied-out powers are `powi`'s, bit for bit, over many magnitudes and signs.
    #[test]
    fn eval_powers_are_powi_to_the_bit() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for _ in 0..10_000 {
            let mantissa = rng.random_range(-0.5..0.5);
            let x: f64 = mantissa * 10f64.powi(rng.random_range(-20..20));
            for pw in 1..=6u32 {
                let m = Monomial {
                    factors: vec![(1, pw)],
                };
                let want = x.powi(pw as i32);
                assert_eq!(m.eval(|_| x).to_bits(), want.to_bits(), "{x}^{pw}");
            }
        }
    }

    fn sig(names: &[&str]) -> Vec<Signal> {
        names
            .iter()
            .enumerate()
            .map(|(i, n)| Signal {
                name: (*n).into(),
                role: match i {
                    0 => Role::Output,
                    1 => Role::Control,
                    _ => Role::Input,
                },
            })
            .collect()
    }

    #[test]
    fn dictionary_sizes_match_the_affine_count() {
        // R signals including u, degree ≤ s: monomials with u-power ≤ 1.
        // u, x1, x2 with s = 2: degree 1: 3; degree 2: u·x1, u·x2, x1², x1x2, x2² = 5.
        assert_eq!(dictionary(&[1, 2, 3], 2).len(), 8);
        // u alone: only u.
        assert_eq!(dictionary(&[1], 3).len(), 1);
    }

    #[test]
    fn output_in_d_is_lagged_and_its_bare_term_dropped() {
        let s = sig(&["y", "u"]);
        let d = dictionary(&[1, 0], 2);
        let names: Vec<String> = d.iter().map(|m| m.name(&s, 1)).collect();
        assert_eq!(names, ["u(k-1)", "u(k-1)*y(k-1)", "y(k-1)^2"]);
        // with nk = 0 the output-holding terms never appear at lag 0
        let st = Structure {
            n: 1,
            p: 1,
            nk: 0,
            l: 3,
            intercept: false,
        };
        let regs = st.regressors(&d);
        let names: Vec<String> = regs.iter().map(|r| r.name(&s, &d)).collect();
        assert_eq!(
            names,
            ["y(k-1)", "u(k)", "u(k-1)", "u(k-1)*y(k-1)", "y(k-1)^2"]
        );
    }

    #[test]
    fn regressor_values_by_hand() {
        let d = dictionary(&[1, 2], 2); // u, x, u·x, x²
        let y = [1.0, 2.0, 3.0];
        let u = [10.0, 20.0, 30.0];
        let x = [0.5, 0.25, 0.125];
        let cols: Vec<&[f64]> = vec![&y, &u, &x];
        let ux = Regressor::Term { term: 2, lag: 1 };
        assert_eq!(ux.value(&d, &y, &cols, 2), 20.0 * 0.25);
        let xx = Regressor::Term { term: 3, lag: 2 };
        assert_eq!(xx.value(&d, &y, &cols, 2), 0.25);
        let ar = Regressor::Autoregressive { lag: 2 };
        assert_eq!(ar.value(&d, &y, &cols, 2), 1.0);
    }

    #[test]
    fn max_lag_takes_the_delay_into_account() {
        let s = Structure {
            n: 2,
            p: 3,
            nk: 2,
            l: 1,
            intercept: false,
        };
        assert_eq!(s.max_lag(), 5);
    }
}
