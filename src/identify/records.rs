//! Several records in one [`Dataset`](super::data::Dataset): experiments logged separately and
//! laid end to end, with the rows where each one starts.
//!
//! A record boundary is one concept everywhere: the first `lag` rows of every record are its
//! **initial window** — measured outputs a free run starts from and regressors read, never a
//! target row. With `L` the largest lag a model (or a search's candidates) reads, a row `k` is a
//! target row only if `k − L` lies in its own record:
//!
//! `w_b(k) = 0` if `s_r ≤ k < s_r + L` for the start `s_r` of some record, else `1`.
//!
//! Least squares multiplies its row weights by `w_b` (no regressor spans two records), and every
//! scoring free run restarts from the measured rows of each initial window (a run of rows of
//! positive weight, [`LocalModel::simulate_runs`](super::model::LocalModel::simulate_runs)).
//! The first record's initial window is the rows `0..L` that a single record has always left
//! out, so one record behaves exactly as before.

use std::ops::Range;

/// Where the records of a dataset start, and their names (the files they came from).
///
/// ```
/// use mmnarx::identify::records::Records;
/// let r = Records::new(vec![("a.csv".into(), 4), ("b.csv".into(), 3)]);
/// assert_eq!(r.ranges(), [0..4, 4..7]);
/// // with lag 2, rows 4, 5 are record b's initial window (record a's, rows 0, 1, every fit
/// // leaves out anyway)
/// assert_eq!(r.mask(2), Some(vec![1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0]));
/// assert!(r.initial(5, 2) && !r.initial(1, 2) && !r.initial(6, 2));
/// assert!(Records::one("x", 7).mask(2).is_none());
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Records {
    /// Each record's name and its number of rows, in order.
    parts: Vec<(String, usize)>,
}

impl Records {
    /// Records of the given names and row counts, laid end to end.
    pub fn new(parts: Vec<(String, usize)>) -> Self {
        Self { parts }
    }

    /// One record of `rows` rows.
    pub fn one(name: impl Into<String>, rows: usize) -> Self {
        Self::new(vec![(name.into(), rows)])
    }

    /// Number of records.
    pub fn count(&self) -> usize {
        self.parts.len()
    }

    /// Total rows.
    pub fn rows(&self) -> usize {
        self.parts.iter().map(|p| p.1).sum()
    }

    /// Each record's name, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.parts.iter().map(|p| p.0.as_str())
    }

    /// Each record's rows, in order.
    pub fn ranges(&self) -> Vec<Range<usize>> {
        let mut start = 0;
        self.parts
            .iter()
            .map(|&(_, len)| {
                let r = start..start + len;
                start += len;
                r
            })
            .collect()
    }

    /// Whether row `k` is in the initial window (its first `lag` rows) of a record after the
    /// first. (The first record's initial rows, `0..lag`, are the ones every fit and free run
    /// starts after anyway.)
    pub fn initial(&self, k: usize, lag: usize) -> bool {
        let mut start = 0;
        for (i, &(_, len)) in self.parts.iter().enumerate() {
            if k < start {
                return false;
            }
            if i > 0 && k < start.saturating_add(lag) {
                return true;
            }
            start += len;
        }
        false
    }

    /// The boundary weights `w_b` of the module documentation, one per row: 0 on the initial
    /// window of every record after the first, 1 elsewhere; `None` for a single record (every
    /// weight 1, the rows before `lag` being left out by every fit).
    pub fn mask(&self, lag: usize) -> Option<Vec<f64>> {
        if self.parts.len() < 2 {
            return None;
        }
        let mut w = vec![1.0; self.rows()];
        for r in self.ranges().iter().skip(1) {
            let end = r.start.saturating_add(lag).min(r.end);
            w[r.start..end].fill(0.0);
        }
        Some(w)
    }

    /// `weights` (one per row, `None` for all 1) times the boundary weights [`Records::mask`]:
    /// borrowed unchanged for a single record.
    pub fn masked<'w>(
        &self,
        weights: Option<&'w [f64]>,
        lag: usize,
    ) -> Option<std::borrow::Cow<'w, [f64]>> {
        use std::borrow::Cow;
        match (self.mask(lag), weights) {
            (None, w) => w.map(Cow::Borrowed),
            (Some(mask), None) => Some(Cow::Owned(mask)),
            (Some(mut mask), Some(w)) => {
                for (m, w) in mask.iter_mut().zip(w) {
                    *m *= w;
                }
                Some(Cow::Owned(mask))
            }
        }
    }

    /// The records of rows `range` (each cut to it; records outside it dropped), rows counted
    /// from `range.start`.
    pub fn cut(&self, range: Range<usize>) -> Self {
        let parts = self
            .ranges()
            .into_iter()
            .zip(&self.parts)
            .filter_map(|(r, (name, _))| {
                let (a, b) = (r.start.max(range.start), r.end.min(range.end));
                (a < b).then(|| (name.clone(), b - a))
            })
            .collect();
        Self { parts }
    }

    /// The first record shorter than `lag + 1` rows (no target row after its initial window),
    /// as its name and length.
    pub fn too_short(&self, lag: usize) -> Option<(&str, usize)> {
        self.parts
            .iter()
            .find(|p| p.1 <= lag)
            .map(|p| (p.0.as_str(), p.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A row is masked exactly when its regressors, `lag` rows back, would reach into the
        /// record before its own; cutting the records keeps every boundary inside the cut.
        #[test]
        fn the_mask_is_zero_exactly_where_a_lag_crosses_a_boundary(
            lens in proptest::collection::vec(1usize..30, 1..6),
            lag in 0usize..8,
            a in 0usize..200,
            b in 0usize..200,
        ) {
            let records = Records::new(
                lens.iter().enumerate().map(|(i, &l)| (format!("r{i}"), l)).collect(),
            );
            let n = records.rows();
            let record_of = |k: usize| records.ranges().iter().position(|r| r.contains(&k));
            let mask = records.mask(lag);
            prop_assert_eq!(mask.is_none(), lens.len() == 1);
            for k in 0..n {
                let crosses = k >= lag && record_of(k - lag) != record_of(k);
                let later_start = record_of(k) != Some(0) && k < lag;
                let zero = mask.as_ref().is_some_and(|m| m[k] == 0.0);
                prop_assert_eq!(zero, crosses || later_start, "row {}", k);
                prop_assert_eq!(records.initial(k, lag), zero);
            }
            let (a, b) = (a.min(b).min(n), a.max(b).min(n));
            let cut = records.cut(a..b);
            prop_assert_eq!(cut.rows(), b - a);
            let starts: Vec<usize> = records.ranges().iter().map(|r| r.start).collect();
            let inside: Vec<usize> = starts.iter().filter(|&&s| s > a && s < b).map(|s| s - a).collect();
            let cut_starts: Vec<usize> = cut.ranges().iter().skip(1).map(|r| r.start).collect();
            prop_assert_eq!(cut_starts, inside);
        }
    }

    #[test]
    fn short_records_are_named() {
        let r = Records::new(vec![("a".into(), 5), ("b".into(), 2)]);
        assert_eq!(r.too_short(2), Some(("b", 2)));
        assert_eq!(r.too_short(1), None);
    }
}
