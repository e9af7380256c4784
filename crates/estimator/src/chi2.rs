//! Quantiles of the standard normal and chi-square distributions, for innovation gates and
//! consistency tests.
//!
//! The normal quantile is Acklam's rational approximation (relative error below 1.2e-9 over
//! `(0, 1)`); the chi-square quantile is the Wilson–Hilferty cube-root approximation
//! (E. B. Wilson and M. M. Hilferty, *The distribution of chi-square*, PNAS 17, 1931):
//! `chi2_p(k) ~ k (1 - 2/(9k) + z_p sqrt(2/(9k)))^3`, whose relative error falls from about 3 % at
//! `k = 1` in the far tail to below 1e-3 for `k >= 30` at the 2.5 % and 97.5 % points.

/// The `p`-quantile of the standard normal distribution (Acklam's algorithm), `p` in `(0, 1)`.
///
/// Returns `-inf` at `p = 0`, `+inf` at `p = 1` and NaN outside `[0, 1]`.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] =
        [7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00];
    const P_LOW: f64 = 0.02425;
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// The `p`-quantile of the chi-square distribution with `dof` degrees of freedom, by the
/// Wilson–Hilferty approximation `dof (1 - 2/(9 dof) + z_p sqrt(2/(9 dof)))^3` (clamped at 0).
pub fn chi_square_quantile(p: f64, dof: f64) -> f64 {
    let c = 2.0 / (9.0 * dof);
    let base = 1.0 - c + normal_quantile(p) * c.sqrt();
    dof * base.max(0.0).powi(3)
}

/// The two-sided `level` (for example 0.95) acceptance interval of the *average* of `runs`
/// independent chi-square variables with `dof` degrees of freedom each:
/// `[chi2_{(1-level)/2}(runs dof), chi2_{(1+level)/2}(runs dof)] / runs`.
pub fn average_chi_square_bounds(level: f64, runs: usize, dof: usize) -> (f64, f64) {
    let k = (runs * dof) as f64;
    let m = runs as f64;
    (chi_square_quantile(0.5 * (1.0 - level), k) / m, chi_square_quantile(0.5 * (1.0 + level), k) / m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_known_values() {
        assert!(normal_quantile(0.5).abs() < 1e-12);
        assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-8);
        assert!((normal_quantile(0.001) + 3.090_232_306_167_813_5).abs() < 1e-8);
        assert!((normal_quantile(1.0 - 1e-9) - 5.997_807_015_007_686).abs() < 1e-7);
        assert!(normal_quantile(1.5).is_nan());
    }

    #[test]
    fn chi_square_quantile_against_tables() {
        // Exact values: chi2_0.975(100) = 129.5612, chi2_0.025(100) = 74.2219, chi2_0.95(6) = 12.5916.
        assert!((chi_square_quantile(0.975, 100.0) / 129.5612 - 1.0).abs() < 1e-3);
        assert!((chi_square_quantile(0.025, 100.0) / 74.2219 - 1.0).abs() < 1e-3);
        assert!((chi_square_quantile(0.95, 6.0) / 12.5916 - 1.0).abs() < 5e-3);
        let (lo, hi) = average_chi_square_bounds(0.95, 50, 9);
        assert!(lo < 9.0 && hi > 9.0 && lo > 7.0 && hi < 11.0, "{lo} {hi}");
    }
}
