//! A dictionary term that holds the output, split at its output factor, so that a recursion
//! (a free run, a candidate's simulation) multiplies the fed-back output with its other factors
//! read from columns, instead of evaluating the whole monomial at every step.

use std::borrow::Cow;

use super::regressors::{Monomial, power};

/// An output-holding regressor `m(k − lag)` split at its output factor `y^q`: the product of
/// `m`'s factors before it, then `y^q`, then each factor after it, in `m`'s order, as
/// [`Monomial::eval`] multiplies them (so the same bits); the factors other than the output as
/// columns indexed by the caller's row (`None`: no factor before the output, a product of 1).
#[derive(Debug, Clone)]
pub(crate) struct OutputTerm<'a> {
    /// The monomial.
    pub term: Monomial,
    /// Its lag, at least 1.
    pub lag: usize,
    q: u32,
    before: Option<Cow<'a, [f64]>>,
    after: Vec<Cow<'a, [f64]>>,
}

impl<'a> OutputTerm<'a> {
    /// `m(k − lag)` split at its output factor, the columns of the factor products from
    /// `product` (given the factors of a product and the lag); `None` if `m` holds no output or
    /// `lag` is 0.
    pub fn new(
        m: &Monomial,
        lag: usize,
        mut product: impl FnMut(&[(usize, u32)], usize) -> Cow<'a, [f64]>,
    ) -> Option<Self> {
        let y = m.factors.iter().position(|&(s, _)| s == 0)?;
        if lag == 0 {
            return None;
        }
        let (before, after) = (&m.factors[..y], &m.factors[y + 1..]);
        Some(Self {
            term: m.clone(),
            lag,
            q: m.factors[y].1,
            before: (!before.is_empty()).then(|| product(before, lag)),
            after: after.iter().map(|f| product(&[*f], lag)).collect(),
        })
    }

    /// The regressor at row `i` of its columns, the output `lag` rows before it being `y`.
    #[inline]
    pub fn value(&self, y: f64, i: usize) -> f64 {
        let mut v = match &self.before {
            Some(before) => before[i] * power(y, self.q),
            None => power(y, self.q),
        };
        for a in &self.after {
            v *= a[i];
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every split of a three-factor monomial gives `eval`'s bits.
    #[test]
    fn split_terms_are_eval_to_the_bit() {
        let (u, x) = ([0.3, -1.7, 2.9], [1.1, 0.7, -0.4]);
        let y = 0.913;
        for factors in [
            vec![(0, 2)],
            vec![(0, 1), (1, 2)],
            vec![(1, 1), (0, 3)],
            vec![(1, 3), (0, 1), (2, 2)],
        ] {
            let m = Monomial { factors };
            let t = OutputTerm::new(&m, 1, |f, _| {
                let p = Monomial {
                    factors: f.to_vec(),
                };
                Cow::Owned(p.column(&[&[0.0; 3], &u, &x]))
            })
            .unwrap();
            for i in 0..3 {
                let e = m.eval(|s| [y, u[i], x[i]][s]);
                assert_eq!(t.value(y, i).to_bits(), e.to_bits(), "{:?}", m.factors);
            }
        }
        let free = Monomial {
            factors: vec![(1, 1)],
        };
        assert!(OutputTerm::new(&free, 1, |_, _| Cow::Borrowed(&[][..])).is_none());
        let y_now = Monomial {
            factors: vec![(0, 1)],
        };
        assert!(OutputTerm::new(&y_now, 0, |_, _| Cow::Borrowed(&[][..])).is_none());
    }
}
