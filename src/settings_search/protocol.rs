//! The validation protocol of the settings search: how many held-out blocks a record gives,
//! and which scored setting wins.

use thiserror::Error;

/// Held-out blocks when the record is long enough: `B = 5`.
pub(crate) const MAX_BLOCKS: usize = 5;
/// The fewest held-out blocks a record may give.
pub(crate) const MIN_BLOCKS: usize = 3;
/// The fewest rows a held-out block holds.
pub(crate) const MIN_BLOCK_ROWS: usize = 200;
/// A setting within this fraction of the best `J_cv` with fewer parameters wins.
pub(crate) const PARSIMONY: f64 = 0.01;

/// The record is too short for the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error(
    "{rows} rows are too few for the settings search: it holds out at least {MIN_BLOCKS} blocks of {MIN_BLOCK_ROWS} rows after the first {lag} {}(initial conditions), so it needs {needed} rows",
    if *records > 1 { format!("of each of the {records} records ") } else { String::new() }
)]
pub struct TooShort {
    /// Rows in the record (all records together).
    pub rows: usize,
    /// The largest lag of the grid.
    pub lag: usize,
    /// `records · lag + MIN_BLOCKS · MIN_BLOCK_ROWS`.
    pub needed: usize,
    /// The records the rows come from.
    pub records: usize,
}

/// The number of held-out blocks `B` of `records` records of `rows` rows in all, the first
/// `lag` rows of each their initial conditions (never held out): with `H = rows − records · lag`
/// rows held out, `B = min(5, ⌊H / 200⌋)`, refused below 3.
///
/// ```
/// use mmnarx::settings_search::protocol::blocks;
/// assert_eq!(blocks(100_000, 6, 1), Ok(5));
/// assert_eq!(blocks(1024, 4, 1), Ok(5)); // 1020 rows: five blocks of 204
/// assert_eq!(blocks(805, 5, 1), Ok(4)); // 800 rows: four blocks of 200
/// assert!(blocks(604, 5, 1).is_err()); // 599 rows: not three blocks of 200
/// // six records of 110 rows, 12 initial rows each: 588 rows held out, not three blocks
/// assert_eq!(blocks(660, 12, 6).unwrap_err().needed, 672);
/// ```
pub fn blocks(rows: usize, lag: usize, records: usize) -> Result<usize, TooShort> {
    let initial = lag.saturating_mul(records.max(1));
    let held = rows.saturating_sub(initial);
    let b = (held / MIN_BLOCK_ROWS).min(MAX_BLOCKS);
    if b < MIN_BLOCKS {
        return Err(TooShort {
            rows,
            lag,
            needed: initial.saturating_add(MIN_BLOCKS * MIN_BLOCK_ROWS),
            records: records.max(1),
        });
    }
    Ok(b)
}

/// The winner among scored settings `(J_cv, parameters)`, in grid order: the smallest finite
/// `J_cv = J*`; among the settings with `J_cv ≤ (1 + 0.01) J*`, the one with the fewest
/// parameters, then the earliest. `None` if no setting has a finite `J_cv`.
///
/// ```
/// use mmnarx::settings_search::protocol::choose;
/// // the second is best, the third within 1 % of it with fewer parameters
/// assert_eq!(choose(&[(1.2, 5), (1.000, 20), (1.009, 8), (1.005, 12)]), Some(2));
/// assert_eq!(choose(&[(f64::INFINITY, 3), (f64::NAN, 2)]), None);
/// ```
pub fn choose(scores: &[(f64, usize)]) -> Option<usize> {
    let best = scores
        .iter()
        .map(|&(j, _)| j)
        .filter(|j| j.is_finite())
        .min_by(f64::total_cmp)?;
    let bound = best * (1.0 + PARSIMONY);
    scores
        .iter()
        .enumerate()
        .filter(|(_, (j, _))| j.is_finite() && *j <= bound)
        .min_by_key(|(i, (_, params))| (*params, *i))
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_blocks_from_a_thousand_held_out_rows_then_one_block_per_200() {
        assert_eq!(blocks(1000 + 7, 7, 1), Ok(5));
        assert_eq!(blocks(999 + 7, 7, 1), Ok(4));
        assert_eq!(blocks(800 + 7, 7, 1), Ok(4));
        assert_eq!(blocks(799 + 7, 7, 1), Ok(3));
        assert_eq!(blocks(600 + 7, 7, 1), Ok(3));
        assert_eq!(
            blocks(599 + 7, 7, 1),
            Err(TooShort {
                rows: 606,
                lag: 7,
                needed: 607,
                records: 1
            })
        );
        // two records: 7 initial rows each
        assert_eq!(blocks(600 + 14, 7, 2), Ok(3));
        assert!(blocks(599 + 14, 7, 2).is_err());
        assert!(blocks(3, 7, 1).is_err());
        assert!(blocks(usize::MAX, usize::MAX, usize::MAX).is_err());
    }

    #[test]
    fn the_best_wins_unless_a_smaller_setting_is_within_one_percent() {
        assert_eq!(choose(&[(2.0, 1), (1.0, 9)]), Some(1));
        // exactly 1 % above counts as within
        assert_eq!(choose(&[(1.0, 9), (1.01, 3)]), Some(1));
        assert_eq!(choose(&[(1.0, 9), (1.0101, 3)]), Some(0));
        // equal parameter counts: the earlier
        assert_eq!(choose(&[(1.005, 4), (1.0, 4)]), Some(0));
        // non-finite scores never win
        assert_eq!(choose(&[(f64::NAN, 1), (3.0, 9)]), Some(1));
        assert_eq!(choose(&[]), None);
    }
}
