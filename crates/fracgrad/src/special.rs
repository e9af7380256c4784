//! Special functions: Gamma, ln Gamma (from libm) and the two-parameter Mittag-Leffler function.

use crate::error::FracError;

/// The Gamma function (libm's `tgamma`).
pub fn gamma(x: f64) -> f64 {
    libm::tgamma(x)
}

/// `ln |Gamma(x)|` (libm's `lgamma`).
pub fn ln_gamma(x: f64) -> f64 {
    libm::lgamma(x)
}

/// `1 / Gamma(x)`, exact zero at the poles `x = 0, -1, -2, ...`.
pub fn rgamma(x: f64) -> f64 {
    if x <= 0.0 && x == x.floor() { 0.0 } else { 1.0 / libm::tgamma(x) }
}

/// Relative accuracy the Mittag-Leffler evaluation must reach, or it reports an error.
pub const ML_TOLERANCE: f64 = 1e-10;

/// The two-parameter Mittag-Leffler function `E_(alpha,beta)(z) = sum_k z^k / Gamma(alpha k + beta)`
/// for real `z`, `alpha > 0`, `beta > 0`.
///
/// Method and range of validity:
/// - the power series, summed until the terms are below 1e-17 of the sum past their peak. Its
///   rounding error is about `eps * max_k |term_k|`; the evaluation keeps track of that estimate and
///   accepts the series only if the estimate is below [`ML_TOLERANCE`] relative to the result.
///   In practice: any `z >= 0` whose result fits in f64, and `z < 0` down to where the largest
///   term (about `exp(|z|^(1/alpha)) / alpha`) stays within `1e6` of the result: about `z >= -6`
///   at `alpha = 1`, `z >= -2.5` at `alpha = 0.5`, `z >= -30` at `alpha = 2`;
/// - for `z < 0` beyond that and `0 < alpha < 1`, the asymptotic expansion
///   `E(z) = -sum_{k=1..K} z^-k / Gamma(beta - alpha k)` (Podlubny 1999, thm 1.4), truncated at its
///   smallest term, which must itself be below the tolerance.
///
/// Anywhere else (for example very negative `z` with `1 <= alpha < 2`, where an oscillating
/// exponentially small term is not captured) it returns [`FracError::MittagLefflerRange`] rather
/// than an inaccurate number.
pub fn mittag_leffler(alpha: f64, beta: f64, z: f64) -> Result<f64, FracError> {
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(FracError::InvalidParam { name: "alpha", value: alpha, expected: "a finite number > 0" });
    }
    if !(beta.is_finite() && beta > 0.0) {
        return Err(FracError::InvalidParam { name: "beta", value: beta, expected: "a finite number > 0" });
    }
    if !z.is_finite() {
        return Err(FracError::InvalidParam { name: "z", value: z, expected: "a finite number" });
    }
    let (series, series_err) = ml_series(alpha, beta, z);
    if series.is_finite() && series_err <= ML_TOLERANCE * series.abs() {
        return Ok(series);
    }
    if z < 0.0 && alpha < 1.0 {
        let (asym, asym_err) = ml_asymptotic(alpha, beta, z);
        if asym_err <= ML_TOLERANCE * asym.abs() {
            return Ok(asym);
        }
        return Err(FracError::MittagLefflerRange { alpha, beta, z, estimate: asym_err / asym.abs() });
    }
    Err(FracError::MittagLefflerRange { alpha, beta, z, estimate: series_err / series.abs() })
}

/// The power series and an estimate of its absolute rounding error.
fn ml_series(alpha: f64, beta: f64, z: f64) -> (f64, f64) {
    if z == 0.0 {
        return (rgamma(beta), 0.0);
    }
    let ln_z = z.abs().ln();
    let mut sum = 0.0;
    let mut comp = 0.0; // Kahan compensation
    let mut max_term = 0.0f64;
    let mut prev = f64::INFINITY;
    for k in 0..100_000u32 {
        let kf = k as f64;
        let arg = alpha * kf + beta;
        let mag = (kf * ln_z - ln_gamma(arg)).exp();
        let term = if z < 0.0 && k % 2 == 1 { -mag } else { mag };
        let y = term - comp;
        let t = sum + y;
        comp = (t - sum) - y;
        sum = t;
        max_term = max_term.max(mag);
        // Past the peak (terms decreasing) and negligible: done.
        if mag <= prev && mag <= 1e-17 * sum.abs().max(f64::MIN_POSITIVE) {
            break;
        }
        prev = mag;
    }
    (sum, 2.0 * f64::EPSILON * max_term + f64::EPSILON * sum.abs())
}

/// The asymptotic expansion for `z -> -infinity` (`0 < alpha < 1`) and its truncation error.
fn ml_asymptotic(alpha: f64, beta: f64, z: f64) -> (f64, f64) {
    let mut sum = 0.0;
    let mut last = f64::INFINITY;
    for k in 1..200 {
        let term = -z.powi(-k) * rgamma(beta - alpha * k as f64);
        if term.abs() > last && k > 2 {
            break;
        }
        if term != 0.0 {
            last = term.abs();
        }
        sum += term;
    }
    (sum, last + f64::EPSILON * sum.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn gamma_reference_values() {
        assert_relative_eq!(gamma(0.5), 1.7724538509055159, max_relative = 1e-15);
        assert_relative_eq!(gamma(5.0), 24.0, max_relative = 1e-15);
        assert_relative_eq!(ln_gamma(100.0), 359.1342053695754, max_relative = 1e-14);
        assert_eq!(rgamma(-2.0), 0.0);
    }

    #[test]
    fn closed_forms() {
        for z in [-6.0, -3.0, -0.5, 0.0, 0.7, 4.0, 20.0] {
            assert_relative_eq!(mittag_leffler(1.0, 1.0, z).unwrap(), f64::exp(z), max_relative = 1e-10);
            if z != 0.0 {
                assert_relative_eq!(
                    mittag_leffler(1.0, 2.0, z).unwrap(),
                    (f64::exp(z) - 1.0) / z,
                    max_relative = 1e-10
                );
            }
        }
        for x in [0.1, 1.0, 2.5, 4.0] {
            // E_2(-x^2) = cos x and E_2(x^2) = cosh x.
            assert_relative_eq!(mittag_leffler(2.0, 1.0, -x * x).unwrap(), f64::cos(x), epsilon = 1e-10);
            assert_relative_eq!(mittag_leffler(2.0, 1.0, x * x).unwrap(), f64::cosh(x), max_relative = 1e-10);
        }
        for z in [-8.0, -2.0, -0.3, 0.4, 2.0] {
            // E_(1/2)(z) = exp(z^2) erfc(-z).
            let want = f64::exp(z * z) * libm::erfc(-z);
            assert_relative_eq!(mittag_leffler(0.5, 1.0, z).unwrap(), want, max_relative = 1e-9);
        }
    }

    #[test]
    fn asymptotic_branch_meets_the_series() {
        // Near the switch both methods are valid; far out the asymptotic branch carries on.
        let far = mittag_leffler(0.6, 1.0, -200.0).unwrap();
        let want =
            -(0..3).map(|k| (-200.0f64).powi(-(k + 1)) * rgamma(1.0 - 0.6 * (k + 1) as f64)).sum::<f64>();
        assert_relative_eq!(far, want, max_relative = 1e-6);
        assert!(mittag_leffler(1.5, 1.0, -500.0).is_err(), "no silent wrong numbers outside the range");
        assert!(mittag_leffler(1.0, 1.0, -15.0).is_err(), "the series loses 6 digits at exp(-15)");
    }
}
