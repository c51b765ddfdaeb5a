//! The rows a search's candidates are scored on: the validation rows of a single-model search
//! ([`search`](super::search::search)), or each run of rows where a mode's weight is positive
//! ([`fit_multi`](crate::schedule::local_fit::fit_multi), module documentation), simulated by the
//! candidate alone from the measured outputs just before it.
//!
//! Every candidate is simulated on the same rows, and a mode's rows come in many short runs when
//! the schedule moves fast (a few rows each, every one preceded by `lag` measured rows). So the
//! part of `θᵀφ(k)` that holds no output is computed from the columns of the output-free
//! regressors on the scored rows alone, cut out once for all candidates, and the errors are
//! accumulated as they are simulated ([`WeightedErrors`]): the same sums, in the same order, as
//! [`LocalModel::simulate_runs`] on the whole record followed by
//! [`ScoredErrors`](crate::identify::metrics::ScoredErrors), to the last bit. A term holding the
//! output (other than `y(k − l)` itself) is read likewise from cut-out columns of its other
//! factors, multiplied with the fed-back output in [`Monomial::eval`]'s order. Where the scored
//! rows are one run of consecutive record rows (a single-model search's), every such column is a
//! slice of the record's, not a copy.

use std::borrow::Cow;
use std::ops::Range;

use crate::identify::metrics::{ErrorIndices, WeightedErrors};
use crate::identify::model::{ErrorKind, LocalModel, TermColumns};
use crate::identify::output_term::OutputTerm;
use crate::identify::regressors::{Monomial, Regressor};

/// Rows of a block small enough to stay in L1 while every term is added to it.
const BLOCK: usize = 256;

/// The kept rows of a record (one mode's, or all), and the output-free regressors on its scored
/// rows. Where the kept rows are consecutive rows of the record (a single-model search's
/// validation rows) every column is a slice of the record's, not a copy.
pub(crate) struct ScoredRows<'a> {
    /// Every signal column on the kept rows: each scored run and the `lag` rows before it.
    columns: Vec<Cow<'a, [f64]>>,
    /// The scored runs, as ranges of kept rows.
    runs: Vec<Range<usize>>,
    /// The weight of each scored row, the runs one after another.
    scored_weights: Vec<f64>,
    /// Each output-free regressor `m(k − lag)` of the problem on the scored rows.
    free: Vec<(Monomial, usize, Cow<'a, [f64]>)>,
    /// Each output-holding regressor of the problem but the autoregressive ones.
    held: Vec<OutputTerm<'a>>,
}

impl<'a> ScoredRows<'a> {
    /// The rows `from..` of `cols` where the weight `w` is positive (every row, of weight 1,
    /// without weights), each run with the `lag` rows before it (runs closer than `lag` share the
    /// rows between them), and the columns of the output-free regressors among `full` (terms of
    /// `dict`) on the scored rows, read from `terms`: term columns of a record whose rows
    /// `offset..` are `cols` (a term they do not hold is evaluated for each candidate that has
    /// it).
    pub(crate) fn new(
        cols: &[&'a [f64]],
        (terms, offset): (&'a TermColumns, usize),
        from: usize,
        lag: usize,
        w: Option<&[f64]>,
        dict: &[Monomial],
        full: &[Regressor],
    ) -> Self {
        let weight = |k: usize| w.map_or(1.0, |w| w[k]);
        // a term column of the record, aligned with `cols`
        let column_of = |m: &Monomial| terms.get(m).map(|c| &c[offset..]);
        let rows = cols.first().map_or(0, |c| c.len());
        let mut keep: Vec<usize> = Vec::new();
        for k in from.max(lag)..rows {
            if weight(k) > 0.0 {
                let first = keep.last().map_or(0, |&last| last + 1).max(k - lag);
                keep.extend(first..=k);
            }
        }
        // consecutive record rows `keep[a..b]`
        let consecutive = |a: usize, b: usize| b <= a || keep[b - 1] - keep[a] == b - 1 - a;
        let columns: Vec<Cow<'a, [f64]>> = cols
            .iter()
            .map(|c| match keep.first() {
                Some(&k0) if consecutive(0, keep.len()) => Cow::Borrowed(&c[k0..k0 + keep.len()]),
                _ => Cow::Owned(keep.iter().map(|&k| c[k]).collect()),
            })
            .collect();
        // the runs of kept rows (after the first `lag`) of positive weight from `from` on
        let mut runs: Vec<Range<usize>> = Vec::new();
        for (i, &k) in keep.iter().enumerate().skip(lag) {
            if k >= from && weight(k) > 0.0 {
                match runs.last_mut() {
                    Some(run) if run.end == i => run.end = i + 1,
                    _ => runs.push(i..i + 1),
                }
            }
        }
        // the record row of each scored row
        let at: Vec<usize> = runs
            .iter()
            .flat_map(Clone::clone)
            .map(|i| keep[i])
            .collect();
        // a term column of `cols` at `k − lag` for each scored row `k` (whose `lag` rows before
        // it are kept rows too: `keep[i − lag] = keep[i] − lag`); a slice of it when the scored
        // rows are one run of consecutive rows
        let cut = |column: &'a [f64], lag: usize| -> Cow<'a, [f64]> {
            match runs.as_slice() {
                [run] if consecutive(run.start, run.end) => {
                    let k0 = keep[run.start] - lag;
                    Cow::Borrowed(&column[k0..k0 + run.len()])
                }
                _ => Cow::Owned(at.iter().map(|&k| column[k - lag]).collect()),
            }
        };
        let free = full
            .iter()
            .filter_map(|r| match *r {
                Regressor::Term { term, lag } => dict
                    .get(term)
                    .and_then(|m| Some((m.clone(), lag, cut(column_of(m)?, lag)))),
                _ => None,
            })
            .collect();
        // the product of some factors of an output-holding term, in order, at `k − lag`: a term
        // column when `terms` holds that product, else evaluated here
        let product = |factors: &[(usize, u32)], lag: usize| -> Cow<'a, [f64]> {
            let m = Monomial {
                factors: factors.to_vec(),
            };
            match column_of(&m) {
                Some(column) => cut(column, lag),
                None => Cow::Owned(at.iter().map(|&k| m.eval(|s| cols[s][k - lag])).collect()),
            }
        };
        let held = full
            .iter()
            .filter_map(|r| match *r {
                Regressor::Term { term, lag } => OutputTerm::new(dict.get(term)?, lag, product),
                _ => None,
            })
            .collect();
        Self {
            scored_weights: at.iter().map(|&k| weight(k)).collect(),
            columns,
            runs,
            free,
            held,
        }
    }

    /// Whether any row is scored.
    pub(crate) fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// The weighted errors of `model` alone
    /// ([`ScoredErrors`](crate::identify::metrics::ScoredErrors)): free-run on each run from the
    /// measured rows before it ([`LocalModel::simulate_runs`]), or one-step. The model's lag is
    /// at most the `lag` these rows were cut with.
    pub(crate) fn errors(&self, model: &LocalModel, kind: ErrorKind) -> ErrorIndices {
        let cols: Vec<&[f64]> = self.columns.iter().map(|c| &**c).collect();
        match kind {
            ErrorKind::Simulation => self.simulate(model, &cols),
            ErrorKind::Prediction => {
                let y = cols[0];
                let out = model.predict(&cols);
                let mut acc = WeightedErrors::default();
                let scored = self.runs.iter().flat_map(Clone::clone);
                for (k, w) in scored.zip(&self.scored_weights) {
                    acc.push(y[k] - out[k], *w);
                }
                acc.indices()
            }
        }
    }

    /// The free run of [`ScoredRows::errors`]: the output-free part of `θᵀφ` on the scored rows
    /// (the intercept, then each term in θ's order, as [`LocalModel::output_free`] adds them),
    /// then the recursion over each run, the errors accumulated as it goes.
    fn simulate(&self, model: &LocalModel, cols: &[&[f64]]) -> ErrorIndices {
        let mut part = vec![0.0; self.scored_weights.len()];
        let mut intercept = 0.0;
        let mut free: Vec<(Cow<'_, [f64]>, f64)> = Vec::new();
        // the output-holding regressors: the autoregressive ones (first in θ's order) as
        // `(lag, a)`, the rest evaluated in general
        let mut ar: Vec<(usize, f64)> = Vec::new();
        let mut recursive: Vec<(Regressor, f64)> = Vec::new();
        for (r, &t) in model.regressors().iter().zip(&model.theta) {
            match *r {
                Regressor::Intercept => intercept += t,
                Regressor::Term { term, lag } if !model.dictionary[term].has_output() => {
                    let m = &model.dictionary[term];
                    let column = match self.free.iter().find(|(fm, fl, _)| fm == m && *fl == lag) {
                        Some((_, _, column)) => Cow::Borrowed(&**column),
                        // a regressor the problem does not hold: evaluated here
                        None => Cow::Owned(self.column_of(m, lag, cols)),
                    };
                    free.push((column, t));
                }
                Regressor::Autoregressive { lag } if recursive.is_empty() => ar.push((lag, t)),
                _ => recursive.push((*r, t)),
            }
        }
        for k0 in (0..part.len()).step_by(BLOCK) {
            let k1 = (k0 + BLOCK).min(part.len());
            let block = &mut part[k0..k1];
            if intercept != 0.0 {
                block.iter_mut().for_each(|o| *o += intercept);
            }
            for (column, t) in &free {
                for (o, v) in block.iter_mut().zip(&column[k0..k1]) {
                    *o += t * v;
                }
            }
        }
        // without other output-holding terms the step holds no call, so that its sum and
        // the error sums stay in registers
        if recursive.is_empty() {
            return self.recurse(model.max_lag(), cols, &part, &ar, |v, _, _, _, _| v);
        }
        // the problem's output-holding terms from their cut-out factors, others in general
        let steps: Vec<(Result<&OutputTerm, Regressor>, f64)> = recursive
            .iter()
            .map(|&(r, t)| {
                let held = match r {
                    Regressor::Term { term, lag } => self
                        .held
                        .iter()
                        .find(|h| h.lag == lag && model.dictionary.get(term) == Some(&h.term)),
                    _ => None,
                };
                (held.ok_or(r), t)
            })
            .collect();
        self.recurse(model.max_lag(), cols, &part, &ar, |mut v, fed, j, k, i| {
            for (step, t) in &steps {
                v += t * match step {
                    Ok(held) => held.value(fed[j - held.lag], i),
                    Err(r) => r.value_at(&model.dictionary, (fed, j), cols, k),
                };
            }
            v
        })
    }

    /// The recursion of [`ScoredRows::simulate`] over each run from the measured outputs
    /// (`lag` rows before it): at scored row `i` (kept row `k`) the output is `part[i]`, plus
    /// `a ŷ(k − l)` for each autoregressive `(l, a)`, then `rest(·, ŷ, j, k, i)`, the other
    /// output-holding terms. The outputs fed back `ŷ` are those of the run, `ŷ(k)` at
    /// `j = k − start + lag`; the kept columns are read at `k`.
    fn recurse(
        &self,
        lag: usize,
        cols: &[&[f64]],
        part: &[f64],
        ar: &[(usize, f64)],
        rest: impl Fn(f64, &[f64], usize, usize, usize) -> f64,
    ) -> ErrorIndices {
        let y = cols[0];
        let longest = self.runs.iter().map(|r| r.len()).max().unwrap_or(0);
        let mut fed = vec![0.0; lag + longest];
        let mut acc = WeightedErrors::default();
        let mut i = 0;
        for run in &self.runs {
            // the run starts from measured outputs
            fed[..lag].copy_from_slice(&y[run.start - lag..run.start]);
            let len = run.len();
            let (part, weights) = (&part[i..i + len], &self.scored_weights[i..i + len]);
            for (j, (k, (p, w))) in run.clone().zip(part.iter().zip(weights)).enumerate() {
                let mut v = *p;
                for &(l, a) in ar {
                    v += a * fed[lag + j - l];
                }
                v = rest(v, &fed, lag + j, k, i + j);
                fed[lag + j] = v;
                acc.push(y[k] - v, *w);
            }
            i += len;
        }
        acc.indices()
    }

    /// The column of `m(k − lag)` on the scored rows, evaluated from the kept rows.
    fn column_of(&self, m: &Monomial, lag: usize, cols: &[&[f64]]) -> Vec<f64> {
        self.runs
            .iter()
            .flat_map(Clone::clone)
            .map(|k| m.eval(|s| cols[s][k - lag]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::metrics::ScoredErrors;
    use crate::identify::model::{Indices, Range as SignalRange};
    use crate::identify::regressors::{Role, Signal, Structure, dictionary};
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A model with autoregressive, input and constant terms, and output-holding ones (y², y·u,
    /// …) when the dictionary's `signals` include the output 0.
    fn model(rng: &mut Xoshiro256PlusPlus, signals: &[usize]) -> LocalModel {
        let dictionary = dictionary(signals, 2);
        let structure = Structure {
            n: 2,
            p: 1,
            nk: 1,
            l: dictionary.len(),
            intercept: true,
        };
        let params = structure.regressors(&dictionary).len();
        let mut theta: Vec<f64> = (0..params).map(|_| rng.random_range(-0.05..0.05)).collect();
        theta[0] = 0.6;
        LocalModel {
            signals: ["y", "u", "x"]
                .iter()
                .zip([Role::Output, Role::Control, Role::Input])
                .map(|(name, role)| Signal {
                    name: (*name).into(),
                    role,
                })
                .collect(),
            dictionary,
            structure,
            theta,
            indices: Indices::default(),
            ranges: vec![
                SignalRange {
                    min: -1.0,
                    max: 1.0
                };
                3
            ],
        }
    }

    /// The cut-out rows give the errors of simulating (or predicting) the whole record with the
    /// mode's runs active (or every row, unweighted), bit for bit, including regressors the
    /// cut-out does not hold.
    #[test]
    fn errors_are_those_of_the_whole_record_to_the_bit() {
        // with and without output-holding terms other than the autoregressive ones
        for signals in [&[0, 1, 2][..], &[1, 2]] {
            errors_match_the_whole_record(signals);
        }
    }

    fn errors_match_the_whole_record(signals: &[usize]) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let rows = 3000;
        let model = model(&mut rng, signals);
        // the scored columns are the last `rows` rows of a longer record, whose term columns
        // they read from row `offset` on
        let offset = 7;
        let record: Vec<Vec<f64>> = (0..3)
            .map(|_| {
                (0..offset + rows)
                    .map(|_| rng.random_range(-0.5..0.5))
                    .collect()
            })
            .collect();
        let record: Vec<&[f64]> = record.iter().map(Vec::as_slice).collect();
        let cols: Vec<&[f64]> = record.iter().map(|c| &c[offset..]).collect();
        // runs of random length, weight 0 between them, some gaps shorter than the lag
        let mut w = vec![0.0; rows];
        let mut k = 0;
        while k < rows {
            let run = rng.random_range(1..13);
            for wk in w.iter_mut().skip(k).take(run) {
                *wk = rng.random_range(0.05..1.05);
            }
            k += run + rng.random_range(1..6);
        }
        let (from, lag) = (40, 3);
        let regs = model.regressors();
        // the cut-out holds every regressor but x² at lag 2 and y·x at lag 1 (evaluated in
        // general; with the output, the others are read from their cut-out factors)
        let term =
            |factors: &[(usize, u32)]| model.dictionary.iter().position(|m| m.factors == factors);
        let left_out = [(term(&[(2, 2)]), 2), (term(&[(0, 1), (2, 1)]), 1)];
        let full: Vec<Regressor> = regs
            .iter()
            .copied()
            .filter(|r| {
                !left_out
                    .iter()
                    .any(|&(t, lag)| t.is_some_and(|term| *r == Regressor::Term { term, lag }))
            })
            .collect();
        let missing = if signals.contains(&0) { 2 } else { 1 };
        assert_eq!(full.len() + missing, regs.len());
        let terms = TermColumns::new(&record, &model.dictionary);
        // a mode's runs (cut out), and every row unweighted (one run: slices of the record)
        for weights in [Some(w.as_slice()), None] {
            let active = |k: usize| weights.is_none_or(|w| w[k] > 0.0);
            let dict = &model.dictionary;
            let cut = ScoredRows::new(&cols, (&terms, offset), from, lag, weights, dict, &full);
            for kind in [ErrorKind::Simulation, ErrorKind::Prediction] {
                let out = match kind {
                    ErrorKind::Simulation => model.simulate_runs(&cols, from, active),
                    ErrorKind::Prediction => model.predict(&cols),
                };
                let scored: Vec<usize> = (from..rows).filter(|&k| active(k)).collect();
                let want = ScoredErrors {
                    errors: scored.iter().map(|&k| cols[0][k] - out[k]).collect(),
                    weights: weights.map(|w| scored.iter().map(|&k| w[k]).collect()),
                }
                .indices();
                let got = cut.errors(&model, kind);
                assert_eq!(got.rows, scored.len());
                assert_eq!(got.samples, want.samples);
                assert_eq!(
                    got.j.to_bits(),
                    want.j.to_bits(),
                    "{kind:?}: {got:?} vs {want:?}"
                );
                assert_eq!(got.e_m.to_bits(), want.e_m.to_bits(), "{kind:?}");
            }
        }
    }

    /// A mode its record never visits has no scored rows.
    #[test]
    fn a_mode_never_visited_is_empty() {
        let y = [1.0; 20];
        let terms = TermColumns::default();
        let cut = ScoredRows::new(&[&y], (&terms, 0), 2, 2, Some(&[0.0; 20]), &[], &[]);
        assert!(cut.is_empty());
    }
}
