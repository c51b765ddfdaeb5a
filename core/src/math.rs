//! The few functions of `f64` that `core` lacks: from the standard library with the `std`
//! feature, from `libm` without it.

#[cfg(not(any(feature = "std", feature = "libm")))]
compile_error!("mmnarx-core needs the `std` or the `libm` feature for exp, ln and sqrt");

/// Below this `e^x` is less than half the smallest subnormal and rounds to `+0` (`e^−746 ≈
/// 1.0·10⁻³²⁴ < 2.5·10⁻³²⁴`): [`exp`] returns 0 without the library call, whose underflow path
/// (a barrier term far from its bound) is slow.
const UNDERFLOW: f64 = -746.0;

/// `e^x`.
#[cfg(feature = "std")]
#[inline]
pub fn exp(x: f64) -> f64 {
    if x < UNDERFLOW {
        return 0.0;
    }
    f64::exp(x)
}

/// `e^x`.
#[cfg(not(feature = "std"))]
#[inline]
pub fn exp(x: f64) -> f64 {
    if x < UNDERFLOW {
        return 0.0;
    }
    libm::exp(x)
}

/// The natural logarithm `ln x`.
#[cfg(feature = "std")]
#[inline]
pub fn ln(x: f64) -> f64 {
    f64::ln(x)
}

/// The natural logarithm `ln x`.
#[cfg(not(feature = "std"))]
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// `√x`.
#[cfg(feature = "std")]
#[inline]
pub fn sqrt(x: f64) -> f64 {
    f64::sqrt(x)
}

/// `√x`.
#[cfg(not(feature = "std"))]
#[inline]
pub fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
}

/// `x^n` by square and multiply from the lowest bit, as `f64::powi` computes it.
#[cfg(feature = "std")]
#[inline]
pub fn powi(x: f64, n: i32) -> f64 {
    x.powi(n)
}

/// `x^n` by square and multiply from the lowest bit, as `f64::powi` computes it.
#[cfg(not(feature = "std"))]
pub fn powi(x: f64, n: i32) -> f64 {
    let mut base = x;
    let mut e = n.unsigned_abs();
    let mut r = 1.0;
    loop {
        if e & 1 == 1 {
            r *= base;
        }
        e /= 2;
        if e == 0 {
            break;
        }
        base *= base;
    }
    if n < 0 { 1.0 / r } else { r }
}

/// `x^pw` as [`powi`] computes it (square and multiply), powers up to 4 multiplied out inline:
/// `x·x²` and `(x²)²` are `powi`'s bits, without its call.
///
/// ```
/// use mmnarx_core::math::power;
/// assert_eq!(power(3.0, 3), 27.0);
/// assert_eq!(power(2.0, 5), 32.0);
/// ```
#[inline]
pub fn power(x: f64, pw: u32) -> f64 {
    match pw {
        1 => x,
        2 => x * x,
        3 => x * (x * x),
        4 => (x * x) * (x * x),
        _ => powi(x, pw as i32),
    }
}

/// `v` held to `[lo, hi]`, NaN staying NaN: `f64::clamp`'s result for `lo ≤ hi`, without its
/// panic on other bounds (and the float formatting that panic pulls into a bare-metal binary).
///
/// ```
/// use mmnarx_core::math::clamp;
/// assert_eq!((clamp(-3.0, 0.0, 1.0), clamp(0.25, 0.0, 1.0), clamp(7.0, 0.0, 1.0)), (0.0, 0.25, 1.0));
/// assert!(clamp(f64::NAN, 0.0, 1.0).is_nan());
/// ```
#[inline]
pub fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn powers_by_hand() {
        assert_eq!(powi(2.0, 10), 1024.0);
        assert_eq!(powi(2.0, -2), 0.25);
        assert_eq!(powi(-1.5, 0), 1.0);
        assert_eq!(power(-2.0, 3), -8.0);
        assert_eq!(power(1.5, 4), 5.0625);
        assert_eq!(sqrt(2.25), 1.5);
        assert!((exp(1.0) - core::f64::consts::E).abs() < 1e-15);
        assert!((ln(core::f64::consts::E) - 1.0).abs() < 1e-15);
        // either side of the shortcut: the library's value, then 0
        assert!(exp(-745.0) > 0.0);
        assert_eq!(exp(-746.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(exp(-746.5), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
    }
}
