//! The mixed model the controller inverts: the union of the local models' regressors (10),
//! parameter mixing (11), and the short signal history the regressors are evaluated from.
//!
//! A model output at `k + h` is `θ·values + (θ·gains)·u(k)`: `values[j]` the part of regressor
//! `j` that does not hold the current control, `gains[j]` its coefficient of `u(k)`.

use crate::math::power;

/// One entry of the regressor vector `φ(k)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regressor {
    /// `y(k − lag)`, lag ≥ 1.
    Autoregressive {
        /// Lag ≥ 1.
        lag: usize,
    },
    /// Dictionary term number `term` evaluated at `k − lag`.
    Term {
        /// Index into [`Union::terms`].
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
}

/// A window of signal values around the current instant `k`, in one buffer `window` of three
/// parts:
///
/// * the past, `signals` rows of `depth` values: signal `s` at `k, k−1, …` (measured, or for the
///   control, sent);
/// * the dictionary's terms over the same samples, `terms` rows of `depth` values: term `t` at
///   `k, k−1, …` (at `k`, for a term holding the control, its coefficient of `u(k)`), so that a
///   term is multiplied out once per sample rather than once per regressor and horizon that
///   reads it: [`Union::refresh_terms`] keeps them in step with the past, [`Union::evaluate`]
///   reads them;
/// * the rest, the output after `k` as the model's own prediction (`k+1, k+2, …`).
///
/// Reads outside the window give NaN and writes there are dropped. A term row the window does
/// not hold (fewer than the dictionary's) is computed from the past where it is read instead.
#[derive(Debug)]
pub struct History<'a> {
    /// The past, the terms and the predictions, each row `depth` values from `k` back.
    pub window: &'a mut [f64],
    /// Samples kept per signal and term (≥ 1).
    pub depth: usize,
    /// Signals in the past.
    pub signals: usize,
    /// Term rows.
    pub terms: usize,
}

impl History<'_> {
    /// Where the terms start and the predictions start in `window` (at most its length).
    #[inline]
    fn bounds(&self) -> (usize, usize) {
        let len = self.window.len();
        let terms = self.signals.saturating_mul(self.depth).min(len);
        let future = self
            .terms
            .saturating_mul(self.depth)
            .saturating_add(terms)
            .min(len);
        (terms, future)
    }

    /// The position of signal `s` at `k + off` in `window`, if within the window: `off ≤ 0` the
    /// past, `off > 0` the predicted output.
    #[inline]
    fn index(&self, s: usize, off: isize) -> Option<usize> {
        let (terms, future) = self.bounds();
        if off > 0 {
            let i = future + (off as usize - 1);
            (i < self.window.len()).then_some(i)
        } else {
            let back = off.unsigned_abs();
            let i = s.checked_mul(self.depth)?.checked_add(back)?;
            (back < self.depth && i < terms).then_some(i)
        }
    }

    /// Signal `s` at `k + off`.
    #[inline]
    pub fn at(&self, s: usize, off: isize) -> f64 {
        self.index(s, off)
            .and_then(|i| self.window.get(i))
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// Writes signal `s` at `k + off` (`off ≤ 0`: history; `off > 0`: a predicted output).
    #[inline]
    pub fn set(&mut self, s: usize, off: isize, value: f64) {
        if let Some(v) = self.index(s, off).and_then(|i| self.window.get_mut(i)) {
            *v = value;
        }
    }

    /// The past and the terms, `signals + terms` rows, and the predictions.
    #[inline]
    fn rows_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        let (_, future) = self.bounds();
        self.window.split_at_mut(future)
    }

    /// Shifts every signal and term one sample into the past (the current slot keeps its old
    /// value until written).
    pub fn shift(&mut self) {
        let depth = self.depth;
        rotate_rows(self.rows_mut().0, depth);
    }

    /// Term `t` at `k − back` as [`Union::refresh_terms`] last stored it.
    #[inline]
    fn stored_term(&self, t: usize, back: usize) -> Option<f64> {
        let (terms, future) = self.bounds();
        let i = terms
            .checked_add(t.checked_mul(self.depth)?)?
            .checked_add(back)?;
        (back < self.depth && i < future)
            .then(|| self.window.get(i).copied())
            .flatten()
    }

    /// Fills the whole past of signal `s` with `value` (a steady start).
    pub fn fill(&mut self, s: usize, value: f64) {
        let (terms, _) = self.bounds();
        let start = s.saturating_mul(self.depth);
        let end = start.saturating_add(self.depth);
        if end <= terms
            && let Some(row) = self.window.get_mut(start..end)
        {
            row.fill(value);
        }
    }
}

/// Rotates every row of `depth` values in `flat` (row-major; a shorter tail is left alone) right
/// by one: `row[i] ← row[i − 1]`, `row[0] ←` the row's last. One move of the whole buffer, then
/// the rows' fronts: after the move row `r + 1` starts with row `r`'s last value.
fn rotate_rows(flat: &mut [f64], depth: usize) {
    if depth == 0 {
        return;
    }
    let len = flat.len() - flat.len() % depth;
    if len == 0 {
        return;
    }
    let rows = &mut flat[..len];
    let last = rows[len - 1];
    rows.copy_within(..len - 1, 1);
    for r in (depth..len).step_by(depth) {
        rows[r - depth] = rows[r];
    }
    rows[len - depth] = last;
}

/// The union of the local models' regressors, each model's parameters placed onto it, and the
/// term dictionary: term `t` is the monomial `Π_(s, p) signal_s^p` over
/// `factors[terms[t].0..terms[t].1]` (signal 0 the output, 1 the control, 2.. measured inputs).
#[derive(Debug, Clone, Copy)]
pub struct Union<'a> {
    /// The union regressors.
    pub regressors: &'a [Regressor],
    /// `(signal, power ≥ 1)` factors of every term, term after term.
    pub factors: &'a [(usize, u32)],
    /// Each term's `start..end` range in `factors`.
    pub terms: &'a [(usize, usize)],
    /// `thetas[m · d + j]`: model m's parameter of regressor j (`d` regressors), 0 where it has
    /// none.
    pub thetas: &'a [f64],
    /// The common input delay `nk ≥ 1`.
    pub nk: usize,
    /// Where [`Union::evaluate`] finds each regressor in a window, resolved once by
    /// [`Union::resolve`]; [`Program::NONE`] to locate every regressor where it is read.
    pub program: Program<'a>,
}

/// What a [`Program`] gives a regressor it does not read from the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Special {
    /// The intercept's 1.
    One,
    /// A lag before the window: NaN.
    Outside,
    /// A term holding the control at `k`: value 0, its gain on `u(k)` the window's entry, where
    /// [`Union::refresh_terms`] stores it.
    Gain(usize),
    /// Formed from the signals where it is read: a term after `k`, or reaching before the window.
    #[default]
    Formed,
}

/// A regressor at `k + h` that a [`Program`]'s row does not read from the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Exception {
    /// The row.
    pub h: usize,
    /// The regressor (its position in [`Union::regressors`]).
    pub regressor: usize,
    /// What it is given.
    pub special: Special,
}

/// A product [`Union::refresh_terms`] forms at every step: `window[at] = Π window[i]^p` over
/// the `(i, p)` of a [`Program`]'s `factors[start..end]`, folded from 1 in their order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Product {
    /// Where the product goes.
    pub at: usize,
    /// The first of its factors.
    pub start: usize,
    /// One past its last factor.
    pub end: usize,
}

/// A [`Union`] located, once, in a [`History`] of `depth`, `signals` and `terms` rows
/// ([`Union::resolve`] builds it):
///
/// * `slots[h · d + j]` is the position in the window of regressor `j` at `k + h`,
///   `h = 0 ..= nk`, `d` regressors, so that [`Union::evaluate`] reads a row as
///   `values[j] = window[slots[h · d + j]]`; the regressors that are not in the window are the
///   `exceptions`, each given its value after the row is read;
/// * `products` are the terms a step's writes change, each at its position in the window and
///   with its factors' positions (`factors`), which [`Union::refresh_terms`] forms after the
///   shift.
///
/// Both follow the program when the history has its shape (and its window all the past and
/// the terms), and locate each regressor and factor themselves otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Program<'a> {
    /// The window's samples per row the slots are resolved for.
    pub depth: usize,
    /// The window's signals.
    pub signals: usize,
    /// The window's term rows (the union's dictionary).
    pub terms: usize,
    /// `(nk + 1) · d` positions in the window, row `h` after row `h − 1`.
    pub slots: &'a [usize],
    /// The regressors not read from the window, by row.
    pub exceptions: &'a [Exception],
    /// The terms a step forms.
    pub products: &'a [Product],
    /// Their factors, `(position in the window, power ≥ 1)`.
    pub factors: &'a [(usize, u32)],
}

/// The sizes of a [`Program`]'s parts ([`Union::program_len`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProgramLen {
    /// Of `slots`.
    pub slots: usize,
    /// Of `exceptions`.
    pub exceptions: usize,
    /// Of `products`.
    pub products: usize,
    /// Of `factors`.
    pub factors: usize,
}

/// The storage [`Union::resolve`] writes a [`Program`] into, each part at least its
/// [`ProgramLen`].
#[derive(Debug)]
pub struct ProgramStorage<'s> {
    /// For the slots.
    pub slots: &'s mut [usize],
    /// For the exceptions.
    pub exceptions: &'s mut [Exception],
    /// For the products.
    pub products: &'s mut [Product],
    /// For the products' factors.
    pub factors: &'s mut [(usize, u32)],
}

impl Program<'_> {
    /// No program: every regressor and factor located where it is read.
    pub const NONE: Program<'static> = Program {
        depth: 0,
        signals: 0,
        terms: 0,
        slots: &[],
        exceptions: &[],
        products: &[],
        factors: &[],
    };

    /// Whether the program is resolved for the shape of `history`, whose window holds all its
    /// past and terms.
    #[inline]
    fn fits(&self, history: &History) -> bool {
        let shape = (history.depth, history.signals, history.terms);
        let reach = self
            .signals
            .saturating_add(self.terms)
            .saturating_mul(self.depth);
        shape == (self.depth, self.signals, self.terms) && history.window.len() >= reach
    }

    /// Row `h` of a union of `d` regressors, if the program fits `history` and holds row `h`.
    #[inline]
    fn row(&self, h: usize, d: usize, history: &History) -> Option<&[usize]> {
        if !self.fits(history) {
            return None;
        }
        let start = h.saturating_mul(d);
        self.slots.get(start..start.saturating_add(d))
    }
}

/// `a·b` summed in order.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `(a·b, a·c)`, each summed in order as [`dot`] sums it, the two sums side by side.
///
/// ```
/// use mmnarx_core::model::dot_pair;
/// assert_eq!(dot_pair(&[1.0, 2.0], &[3.0, 4.0], &[0.5, -1.0]), (11.0, -1.5));
/// ```
#[inline]
pub fn dot_pair(a: &[f64], b: &[f64], c: &[f64]) -> (f64, f64) {
    if b.len() != c.len() {
        return (dot(a, b), dot(a, c));
    }
    let (mut ab, mut ac) = (-0.0, -0.0);
    for ((x, y), z) in a.iter().zip(b).zip(c) {
        ab += x * y;
        ac += x * z;
    }
    (ab, ac)
}

/// The monomial `Π_(s, p) value(s)^p` over `factors`, folded from 1 in their order.
#[inline]
fn monomial(factors: &[(usize, u32)], value: impl Fn(usize) -> f64) -> f64 {
    factors
        .iter()
        .fold(1.0, |acc, &(s, pw)| acc * power(value(s), pw))
}

impl Union<'_> {
    /// The factors of term `t` (none when `t` is out of range).
    fn factors_of(&self, t: usize) -> &[(usize, u32)] {
        self.terms
            .get(t)
            .and_then(|&(start, end)| self.factors.get(start..end))
            .unwrap_or(&[])
    }

    /// The value of term `t` given each factor signal's value.
    #[inline]
    fn term(&self, t: usize, value: impl Fn(usize) -> f64) -> f64 {
        monomial(self.factors_of(t), value)
    }

    /// Term `t` at `k + off`, `off ≤ 0`: the value [`Union::refresh_terms`] stored, or where the
    /// window holds none, the product of the signals there.
    #[inline]
    fn term_at(&self, history: &History, t: usize, off: isize) -> f64 {
        history
            .stored_term(t, off.unsigned_abs())
            .unwrap_or_else(|| self.term(t, |s| history.at(s, off)))
    }

    /// Stores the dictionary's terms in the history's window, each `Π_(s, p) signal_s(k − i)^p`, the
    /// product [`Union::evaluate`] would otherwise form for every regressor and horizon reading
    /// it: with `whole`, at every `k − i` of the window (after [`History::fill`]); else the ones
    /// a step's writes change, after [`History::shift`] and the writes of the measurements at
    /// `k` and the control sent at `k − 1`: a term without the control at `k`, a term holding it
    /// at `k − 1`. The older values are the ones stored before the shift, of signals no write has
    /// touched since. A term holding the control has at `k` its coefficient of `u(k)` (the term
    /// with `u(k) = 1`; `u(k)` is not known yet), which the evaluation reads as its gain.
    ///
    /// ```
    /// use mmnarx_core::model::{History, Program, Regressor, Union};
    /// // the term u·x (signals 1, 2) at lag 1
    /// let regressors = [Regressor::Term { term: 0, lag: 1 }];
    /// let union = Union { regressors: &regressors, factors: &[(1, 1), (2, 1)], terms: &[(0, 2)],
    ///                     thetas: &[1.0], nk: 1, program: Program::NONE };
    /// // y, u, x at k, k−1, then the term at k, k−1 and one prediction
    /// let mut window = [0.0, 0.0, 9.0, 2.0, 3.0, 5.0, 0.0, 0.0, 0.0];
    /// let mut history = History { window: &mut window, depth: 2, signals: 3, terms: 1 };
    /// union.refresh_terms(&mut history, true);
    /// assert_eq!(history.window[7], 2.0 * 5.0); // u(k−1)·x(k−1)
    /// assert_eq!(history.window[6], 3.0); // x(k): the coefficient of u(k) in u(k)·x(k)
    /// let (mut values, mut gains) = ([0.0], [0.0]);
    /// union.evaluate(&history, 0, &mut values, &mut gains);
    /// assert_eq!(values[0], 10.0);
    /// union.evaluate(&history, 1, &mut values, &mut gains);
    /// assert_eq!((values[0], gains[0]), (0.0, 3.0)); // x(k)·u(k): its gain on u(k)
    /// ```
    pub fn refresh_terms(&self, history: &mut History, whole: bool) {
        let depth = history.depth;
        if depth == 0 {
            return;
        }
        let program = &self.program;
        if !whole && program.fits(history) {
            let window = &mut *history.window;
            for p in program.products {
                let mut acc = 1.0;
                for &(i, pw) in program.factors.get(p.start..p.end).unwrap_or(&[]) {
                    acc *= power(window.get(i).copied().unwrap_or(f64::NAN), pw);
                }
                if let Some(v) = window.get_mut(p.at) {
                    *v = acc;
                }
            }
            return;
        }
        let (terms, future) = history.bounds();
        let (past, stored) = history.window[..future].split_at_mut(terms);
        // the term at k − back, as `monomial` folds it; without the control, its coefficient
        // of u(k) (a factor u(k) = 1 multiplies by 1 exactly)
        let product = |factors: &[(usize, u32)], back: usize, control: bool| {
            let mut acc = 1.0;
            for &(s, pw) in factors {
                if control || s != 1 {
                    let x = past.get(s * depth + back).copied().unwrap_or(f64::NAN);
                    acc *= power(x, pw);
                }
            }
            acc
        };
        for (t, &(start, end)) in self.terms.iter().enumerate() {
            let Some(row) = stored.get_mut(t * depth..(t + 1) * depth) else {
                break;
            };
            let factors = self.factors.get(start..end).unwrap_or(&[]);
            // as `power_of(t, 1) > 0`, which `evaluate` asks
            let holds_control = factors.iter().find(|f| f.0 == 1).is_some_and(|f| f.1 > 0);
            let Some((now, before)) = row.split_first_mut() else {
                continue;
            };
            *now = product(factors, 0, !holds_control);
            if whole {
                for (back, slot) in before.iter_mut().enumerate() {
                    *slot = product(factors, back + 1, true);
                }
            } else if holds_control && let Some(slot) = before.first_mut() {
                *slot = product(factors, 1, true);
            }
        }
    }

    /// The power of signal `s` in term `t`.
    fn power_of(&self, t: usize, s: usize) -> u32 {
        self.factors_of(t)
            .iter()
            .find(|f| f.0 == s)
            .map_or(0, |f| f.1)
    }

    /// The number of local models.
    pub fn modes(&self) -> usize {
        self.thetas
            .len()
            .checked_div(self.regressors.len())
            .unwrap_or(0)
    }

    /// Every local model's output `out[m] = θ_m·values`, each summed in order as [`dot`] sums it
    /// (−0 for an `m` beyond the models), four modes' sums side by side so that none waits on
    /// another's additions.
    ///
    /// ```
    /// use mmnarx_core::model::{Program, Regressor, Union};
    /// let regressors = [Regressor::Autoregressive { lag: 1 }, Regressor::Intercept];
    /// let union = Union { regressors: &regressors, factors: &[], terms: &[],
    ///                     thetas: &[0.5, 1.0, 0.2, 3.0], nk: 1,
    ///                     program: Program::NONE };
    /// let mut out = [1.0; 3];
    /// union.outputs(&[2.0, 1.0], &mut out);
    /// assert_eq!(out, [2.0, 3.4, -0.0]);
    /// ```
    pub fn outputs(&self, values: &[f64], out: &mut [f64]) {
        let d = self.regressors.len();
        let mut rows = self.thetas.chunks_exact(d.max(1));
        for block in out.chunks_mut(4) {
            let r = [rows.next(), rows.next(), rows.next(), rows.next()];
            match (block, r) {
                ([o0, o1, o2, o3], [Some(r0), Some(r1), Some(r2), Some(r3)]) => {
                    let mut sum = [-0.0; 4];
                    for ((((v, t0), t1), t2), t3) in values.iter().zip(r0).zip(r1).zip(r2).zip(r3) {
                        sum[0] += t0 * v;
                        sum[1] += t1 * v;
                        sum[2] += t2 * v;
                        sum[3] += t3 * v;
                    }
                    (*o0, *o1, *o2, *o3) = (sum[0], sum[1], sum[2], sum[3]);
                }
                (block, r) => {
                    for (o, row) in block.iter_mut().zip(r) {
                        *o = row.map_or(-0.0, |row| dot(row, values));
                    }
                }
            }
        }
    }

    /// Parameter mixing (11): `theta = Σ_m weights[m]·θ_m`.
    ///
    /// ```
    /// use mmnarx_core::model::{Program, Regressor, Union};
    /// let regressors = [Regressor::Autoregressive { lag: 1 }, Regressor::Intercept];
    /// let union = Union { regressors: &regressors, factors: &[], terms: &[],
    ///                     thetas: &[0.5, 1.0, 0.2, 3.0], nk: 1,
    ///                     program: Program::NONE };
    /// let mut theta = [0.0; 2];
    /// union.mix(&[0.5, 0.5], &mut theta);
    /// assert_eq!(theta, [0.35, 2.0]);
    /// ```
    pub fn mix(&self, weights: &[f64], theta: &mut [f64]) {
        theta.iter_mut().for_each(|t| *t = 0.0);
        let d = self.regressors.len();
        if d == 0 {
            return;
        }
        for (w, th) in weights.iter().zip(self.thetas.chunks_exact(d)) {
            if *w != 0.0 {
                for (t, v) in theta.iter_mut().zip(th) {
                    *t += w * v;
                }
            }
        }
    }

    /// The regressors at time `k + h` from `history` (10): `values[j]` the part of regressor `j`
    /// without `u(k)`, `gains[j]` its coefficient of `u(k)` (non-zero only for terms that hold
    /// the control at instant `k`, which happens at `h = nk`). A term at `k` or before is read
    /// from `history.terms` as [`Union::refresh_terms`] stored it.
    pub fn evaluate(&self, history: &History, h: usize, values: &mut [f64], gains: &mut [f64]) {
        let d = self.regressors.len();
        let Some(row) = self.program.row(h, d, history) else {
            for ((r, v), g) in self.regressors.iter().zip(values).zip(gains) {
                (*v, *g) = self.regressor_at(history, *r, h);
            }
            return;
        };
        let window = &*history.window;
        for (v, &i) in values.iter_mut().zip(row) {
            *v = window.get(i).copied().unwrap_or(f64::NAN);
        }
        gains.iter_mut().take(d).for_each(|g| *g = 0.0);
        for e in self.program.exceptions.iter().filter(|e| e.h == h) {
            let (v, g) = match e.special {
                Special::One => (1.0, 0.0),
                Special::Outside => (f64::NAN, 0.0),
                Special::Gain(i) => match window.get(i) {
                    Some(&g) => (0.0, g),
                    None => self.formed(history, e.regressor, h),
                },
                Special::Formed => self.formed(history, e.regressor, h),
            };
            if let Some(out) = values.get_mut(e.regressor) {
                *out = v;
            }
            if let Some(gain) = gains.get_mut(e.regressor) {
                *gain = g;
            }
        }
    }

    /// Regressor `j` at `k + h` formed from `history` as [`Union::regressor_at`] forms it (NaN
    /// for a regressor the union does not have).
    fn formed(&self, history: &History, j: usize, h: usize) -> (f64, f64) {
        self.regressors
            .get(j)
            .map_or((f64::NAN, 0.0), |&r| self.regressor_at(history, r, h))
    }

    /// Regressor `r` at `k + h` as [`Union::evaluate`] gives it, `(value, gain)`, located and
    /// formed from `history` here.
    fn regressor_at(&self, history: &History, r: Regressor, h: usize) -> (f64, f64) {
        let h = h as isize;
        match r {
            Regressor::Autoregressive { lag } => (history.at(0, h - lag as isize), 0.0),
            Regressor::Intercept => (1.0, 0.0),
            Regressor::Term { term, lag } => {
                let off = h - lag as isize;
                if off < 0 {
                    (self.term_at(history, term, off), 0.0)
                } else if off > 0 {
                    (self.term(term, |s| history.at(s, off)), 0.0)
                } else if self.power_of(term, 1) > 0 {
                    let gain = self.term(term, |s| if s == 1 { 1.0 } else { history.at(s, 0) });
                    (0.0, gain)
                } else {
                    (self.term_at(history, term, 0), 0.0)
                }
            }
        }
    }

    /// Where regressor `r` at `k + h` is found in a window of `depth` samples per row, whose
    /// terms start at `terms` and predictions at `future`: its position, or what it is given
    /// instead; the branches of [`Union::regressor_at`] taken once.
    fn slot(
        &self,
        r: Regressor,
        h: usize,
        depth: usize,
        (terms, future): (usize, usize),
    ) -> Result<usize, Special> {
        let off = h as isize - r.lag() as isize;
        let back = off.unsigned_abs();
        match r {
            Regressor::Intercept => Err(Special::One),
            Regressor::Autoregressive { .. } if off > 0 => Ok(future + back - 1),
            Regressor::Autoregressive { .. } if back < depth => Ok(back),
            Regressor::Autoregressive { .. } => Err(Special::Outside),
            Regressor::Term { term, .. }
                if term >= self.terms.len() || off > 0 || back >= depth =>
            {
                Err(Special::Formed)
            }
            Regressor::Term { term, .. } if off == 0 && self.power_of(term, 1) > 0 => {
                Err(Special::Gain(terms + term * depth))
            }
            Regressor::Term { term, .. } => Ok(terms + term * depth + back),
        }
    }

    /// The sizes of this union's [`Program`] for a window of `depth`: `(nk + 1) · d` slots, an
    /// exception for each regressor at each `h = 0 ..= nk` not read from the window, a product
    /// for each term (and one more for a term holding the control, at `k` its gain and at
    /// `k − 1` its value) and their factors.
    pub fn program_len(&self, depth: usize) -> ProgramLen {
        let rows = self.nk + 1;
        let exceptions = (0..rows)
            .flat_map(|h| self.regressors.iter().map(move |&r| (h, r)))
            .filter(|&(h, r)| self.slot(r, h, depth, (0, 0)).is_err())
            .count();
        let mut len = ProgramLen {
            slots: rows * self.regressors.len(),
            exceptions,
            ..ProgramLen::default()
        };
        self.each_product(depth, |_, _, factors, control| {
            len.products += 1;
            len.factors += factors.iter().filter(|f| control || f.0 != 1).count();
        });
        len
    }

    /// Calls `f(t, back, factors, control)` for every product a step's refresh forms: each
    /// term `t` at `k` (`control` false for a term holding the control: its gain, the factors
    /// of the control left out) and a term holding the control at `k − 1` too (within `depth`).
    fn each_product(&self, depth: usize, mut f: impl FnMut(usize, usize, &[(usize, u32)], bool)) {
        for t in 0..self.terms.len() {
            let factors = self.factors_of(t);
            // as `power_of(t, 1) > 0`, which `evaluate` asks
            let holds_control = factors.iter().find(|f| f.0 == 1).is_some_and(|f| f.1 > 0);
            f(t, 0, factors, !holds_control);
            if holds_control && depth > 1 {
                f(t, 1, factors, true);
            }
        }
    }

    /// The [`Program`] of this union for a window of `depth` and `signals` (and the dictionary's
    /// terms), written into `storage`, each part at least its [`Union::program_len`] (`None` if
    /// shorter, or if a term reads a signal beyond `signals`).
    ///
    /// ```
    /// use mmnarx_core::model::{Exception, Product, Program, ProgramStorage, Regressor, Special, Union};
    /// // y(k−1) and the term u at lag 1, over y and u
    /// let regressors = [Regressor::Autoregressive { lag: 1 }, Regressor::Term { term: 0, lag: 1 }];
    /// let union = Union { regressors: &regressors, factors: &[(1, 1)], terms: &[(0, 1)],
    ///                     thetas: &[0.5, 2.0], nk: 1, program: Program::NONE };
    /// let len = union.program_len(2);
    /// assert_eq!((len.slots, len.exceptions, len.products, len.factors), (4, 1, 2, 1));
    /// let (mut slots, mut exceptions) = ([0; 4], [Exception::default()]);
    /// let (mut products, mut factors) = ([Product::default(); 2], [(0, 0)]);
    /// let storage = ProgramStorage {
    ///     slots: &mut slots, exceptions: &mut exceptions, products: &mut products, factors: &mut factors,
    /// };
    /// let program = union.resolve(2, 2, storage).unwrap();
    /// // the window: y(k), y(k−1), u(k), u(k−1), the term at k, k−1. At k: y(k−1) and
    /// // u(k−1); at k + 1: y(k), and u(k), whose gain is stored at the term's k
    /// assert_eq!(program.slots, [1, 5, 0, 0]);
    /// assert_eq!(program.exceptions, [Exception { h: 1, regressor: 1, special: Special::Gain(4) }]);
    /// // a step forms the gain (no factor: 1) and u(k−1)
    /// assert_eq!(program.products, [Product { at: 4, start: 0, end: 0 },
    ///                               Product { at: 5, start: 0, end: 1 }]);
    /// assert_eq!(program.factors, [(3, 1)]);
    /// ```
    pub fn resolve<'s>(
        &self,
        depth: usize,
        signals: usize,
        storage: ProgramStorage<'s>,
    ) -> Option<Program<'s>> {
        let d = self.regressors.len();
        let len = self.program_len(depth);
        let ProgramStorage {
            slots,
            exceptions,
            products,
            factors,
        } = storage;
        if slots.len() < len.slots
            || exceptions.len() < len.exceptions
            || products.len() < len.products
            || factors.len() < len.factors
            || self.factors.iter().any(|f| f.0 >= signals)
        {
            return None;
        }
        let terms = signals * depth;
        let bounds = (terms, terms + self.terms.len() * depth);
        let mut out = exceptions.iter_mut();
        for (h, row) in slots.chunks_mut(d.max(1)).take(self.nk + 1).enumerate() {
            for (j, (slot, &r)) in row.iter_mut().zip(self.regressors).enumerate() {
                *slot = match self.slot(r, h, depth, bounds) {
                    Ok(i) => i,
                    Err(special) => {
                        if let Some(e) = out.next() {
                            *e = Exception {
                                h,
                                regressor: j,
                                special,
                            };
                        }
                        0
                    }
                };
            }
        }
        let (mut n_products, mut n_factors) = (0, 0);
        self.each_product(depth, |t, back, of, control| {
            let start = n_factors;
            for &(s, pw) in of.iter().filter(|f| control || f.0 != 1) {
                if let Some(f) = factors.get_mut(n_factors) {
                    *f = (s * depth + back, pw);
                }
                n_factors += 1;
            }
            if let Some(p) = products.get_mut(n_products) {
                *p = Product {
                    at: terms + t * depth + back,
                    start,
                    end: n_factors,
                };
            }
            n_products += 1;
        });
        Some(Program {
            depth,
            signals,
            terms: self.terms.len(),
            slots: &slots[..len.slots],
            exceptions: &exceptions[..len.exceptions],
            products: &products[..len.products],
            factors: &factors[..len.factors],
        })
    }

    /// The regressors at time `k + h` with the control held at `v` from `k` on
    /// (`u(k + j) = v`, `j ≥ 0`), the other inputs held at their value at `k` beyond it and the
    /// outputs after `k` read from the history's predictions: `θ·values` is the model output at
    /// `k + h` under that held control. A term before `k` is read from `history.terms` as
    /// [`Union::refresh_terms`] stored it.
    pub fn evaluate_held(&self, history: &History, h: usize, v: f64, values: &mut [f64]) {
        let h = h as isize;
        for (r, out) in self.regressors.iter().zip(values.iter_mut()) {
            *out = match *r {
                Regressor::Autoregressive { lag } => history.at(0, h - lag as isize),
                Regressor::Intercept => 1.0,
                Regressor::Term { term, lag } if lag as isize > h => {
                    self.term_at(history, term, h - lag as isize)
                }
                Regressor::Term { term, lag } => {
                    let off = h - lag as isize;
                    self.term(term, |s| match s {
                        0 => history.at(0, off),
                        1 if off >= 0 => v,
                        _ => history.at(s, off.min(0)),
                    })
                }
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Over y, u, x (nk 2, a window of 3): y(k−1), y(k−4) (before the window until h = 2), the
    /// intercept, the terms u (lag 2: its gain at h = 2), x (lag 0: after k from h = 1), x·u
    /// (lag 2), x² (lag 1) and u² (lag 3).
    const REGRESSORS: [Regressor; 8] = [
        Regressor::Autoregressive { lag: 1 },
        Regressor::Autoregressive { lag: 4 },
        Regressor::Intercept,
        Regressor::Term { term: 0, lag: 2 },
        Regressor::Term { term: 1, lag: 0 },
        Regressor::Term { term: 2, lag: 2 },
        Regressor::Term { term: 3, lag: 1 },
        Regressor::Term { term: 4, lag: 3 },
    ];

    fn union(program: Program<'_>) -> Union<'_> {
        Union {
            regressors: &REGRESSORS,
            factors: &[(1, 1), (2, 1), (2, 1), (1, 1), (2, 2), (1, 2)],
            terms: &[(0, 1), (1, 2), (2, 4), (4, 5), (5, 6)],
            thetas: &[1.0; 8],
            nk: 2,
            program,
        }
    }

    #[test]
    fn the_program_reads_and_forms_what_locating_each_regressor_gives() {
        let (depth, signals) = (3, 3);
        let plain = union(Program::NONE);
        let len = plain.program_len(depth);
        // the intercept at every h; y(k−4) at h = 0, 1; x at h = 1, 2 and x² at h = 2, after
        // k; u², before the window at h = 0; the gains of u and x·u at h = 2. A product per
        // term, two for u, x·u and u² (the gain and k − 1), their factors but u's at k
        assert_eq!(
            (len.slots, len.exceptions, len.products, len.factors),
            (24, 11, 8, 7)
        );
        let (mut slots, mut exceptions) = ([0; 24], [Exception::default(); 11]);
        let (mut products, mut factors) = ([Product::default(); 8], [(0, 0); 7]);
        let storage = ProgramStorage {
            slots: &mut slots,
            exceptions: &mut exceptions,
            products: &mut products,
            factors: &mut factors,
        };
        let program = plain.resolve(depth, signals, storage).unwrap();
        let short = ProgramStorage {
            slots: &mut [0; 24],
            exceptions: &mut [Exception::default(); 11],
            products: &mut [Product::default(); 8],
            factors: &mut [(0, 0); 6],
        };
        assert!(plain.resolve(depth, signals, short).is_none());
        let resolved = union(program);
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut random = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let mut window = [0.0; (3 + 5) * 3 + 2];
        window.iter_mut().for_each(|v| *v = random());
        let mut copy = window;
        fn history(window: &mut [f64]) -> History<'_> {
            History {
                window,
                depth: 3,
                signals: 3,
                terms: 5,
            }
        }
        plain.refresh_terms(&mut history(&mut window), true);
        plain.refresh_terms(&mut history(&mut copy), true);
        for _ in 0..50 {
            // a step: the shift, y and x at k, u at k − 1, the predictions; each window's
            // terms refreshed by one of the unions
            let (y, x, u, next) = (random(), random(), random(), [random(), random()]);
            for (w, by) in [(&mut window, &plain), (&mut copy, &resolved)] {
                let mut h = history(w);
                h.shift();
                h.set(0, 0, y);
                h.set(2, 0, x);
                h.set(1, -1, u);
                h.set(0, 1, next[0]);
                h.set(0, 2, next[1]);
                by.refresh_terms(&mut h, false);
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<std::vec::Vec<_>>();
            assert_eq!(bits(&window), bits(&copy));
            for h in 0..=2 {
                let mut a = ([0.0; 8], [0.0; 8]);
                let mut b = ([7.0; 8], [7.0; 8]);
                plain.evaluate(&history(&mut window), h, &mut a.0, &mut a.1);
                resolved.evaluate(&history(&mut copy), h, &mut b.0, &mut b.1);
                assert_eq!(
                    (bits(&a.0), bits(&a.1)),
                    (bits(&b.0), bits(&b.1)),
                    "h = {h}"
                );
            }
        }
        // a window of another shape is read without the program
        let mut short = [1.5; (3 + 5) * 2 + 2];
        let history = History {
            window: &mut short,
            depth: 2,
            signals,
            terms: 5,
        };
        let mut a = ([0.0; 8], [0.0; 8]);
        let mut b = ([0.0; 8], [0.0; 8]);
        plain.evaluate(&history, 2, &mut a.0, &mut a.1);
        resolved.evaluate(&history, 2, &mut b.0, &mut b.1);
        assert_eq!(a.0.map(f64::to_bits), b.0.map(f64::to_bits));
    }

    #[test]
    fn rows_rotate_by_one_and_a_short_tail_stays() {
        let mut flat = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        rotate_rows(&mut flat, 3);
        assert_eq!(flat, [3.0, 1.0, 2.0, 6.0, 4.0, 5.0, 7.0]);
        let mut one = [1.0, 2.0];
        rotate_rows(&mut one, 1);
        assert_eq!(one, [1.0, 2.0]);
        rotate_rows(&mut one, 0);
        rotate_rows(&mut [], 2);
        assert_eq!(one, [1.0, 2.0]);
    }
}
