//! Fractional integrals and derivatives of samples on a uniform grid `t_j = j h`, `j = 0..=n`,
//! with lower terminal 0.
//!
//! Every operator takes the samples `f_0..f_n` and returns the operator at every grid point.
//! | operator | scheme | order (smooth f) |
//! | --- | --- | --- |
//! | [`gl_derivative`] | Grunwald-Letnikov, `h^-alpha sum_j w_j f_(n-j)`, optional short memory | 1 |
//! | [`rl_integral`] | product trapezoid (Diethelm) | 2 (`1 + alpha` for some `f`, `alpha < 1`) |
//! | [`caputo_l1`], `0 < alpha < 1` | L1: piecewise-linear `f` | `2 - alpha` |
//! | [`caputo_l2`], `1 < alpha < 2` | L1 of order `alpha - 1` on a second-order `f'` | `3 - alpha` |
//! | [`rl_derivative`] | Caputo scheme plus the exact initial-value terms | as the Caputo scheme |
//!
//! The definitions (Podlubny 1999): `I^a f(t) = 1/Gamma(a) int_0^t (t-s)^(a-1) f(s) ds`;
//! Riemann-Liouville `D^a f = d^m/dt^m I^(m-a) f`; Caputo `D^a_C f = I^(m-a) f^(m)`, `m = ceil(a)`;
//! `D^a f = D^a_C f + sum_(k<m) f^(k)(0) t^(k-a) / Gamma(k+1-a)`.

use crate::error::FracError;
use crate::special::{gamma, rgamma};

/// Grunwald-Letnikov weights of order `gamma`: `w_0 = 1`, `w_j = w_(j-1) (1 - (gamma + 1) / j)`,
/// the coefficients of `(1 - z)^gamma`. Order 1 gives `(1, -1, 0, ...)`, order -1 all ones.
pub fn gl_weights(gamma: f64, len: usize) -> Vec<f64> {
    let mut w = Vec::with_capacity(len);
    let mut wj = 1.0;
    for j in 0..len {
        if j > 0 {
            wj *= 1.0 - (gamma + 1.0) / j as f64;
        }
        w.push(wj);
    }
    w
}

fn check_grid(h: f64, f: &[f64]) -> Result<(), FracError> {
    if !(h.is_finite() && h > 0.0) {
        return Err(FracError::InvalidParam { name: "h", value: h, expected: "a finite step > 0" });
    }
    if f.is_empty() {
        return Err(FracError::InvalidParam { name: "f.len()", value: 0.0, expected: "at least one sample" });
    }
    Ok(())
}

fn check_order(alpha: f64, lo: f64, hi: f64, expected: &'static str) -> Result<(), FracError> {
    if alpha.is_finite() && alpha > lo && alpha < hi {
        Ok(())
    } else {
        Err(FracError::InvalidParam { name: "alpha", value: alpha, expected })
    }
}

/// Grunwald-Letnikov derivative of order `alpha > 0` (or `alpha = 0`, the identity) at every grid
/// point: `D^alpha f(t_n) = h^-alpha sum_(j=0..min(n, L)) w_j f_(n-j)`, `L = memory` (the whole
/// history when `None`). For smooth `f` it approximates the Riemann-Liouville derivative with
/// error `O(h)`.
pub fn gl_derivative(alpha: f64, h: f64, f: &[f64], memory: Option<usize>) -> Result<Vec<f64>, FracError> {
    check_grid(h, f)?;
    if !(alpha.is_finite() && alpha >= 0.0) {
        return Err(FracError::InvalidParam { name: "alpha", value: alpha, expected: "a finite order >= 0" });
    }
    let len = memory.map_or(f.len(), |l| (l + 1).min(f.len()));
    let w = gl_weights(alpha, len);
    let scale = h.powf(-alpha);
    Ok((0..f.len())
        .map(|n| scale * w.iter().take(n + 1).enumerate().map(|(j, wj)| wj * f[n - j]).sum::<f64>())
        .collect())
}

/// Riemann-Liouville integral of order `alpha > 0` by the product trapezoidal rule:
/// `I^alpha f(t_n) = h^alpha / Gamma(alpha + 2) sum_j a_(j,n) f_j` with
/// `a_(0,n) = (n-1)^(alpha+1) - (n - alpha - 1) n^alpha`,
/// `a_(j,n) = (n-j+1)^(alpha+1) - 2 (n-j)^(alpha+1) + (n-j-1)^(alpha+1)` and `a_(n,n) = 1`
/// (Diethelm, Ford, Freed 2002). Exact for piecewise-linear `f`; error `O(h^2)`, or `O(h^(1+alpha))`
/// for some smooth `f` when `alpha < 1`.
pub fn rl_integral(alpha: f64, h: f64, f: &[f64]) -> Result<Vec<f64>, FracError> {
    check_grid(h, f)?;
    check_order(alpha, 0.0, f64::INFINITY, "a finite order > 0")?;
    let p = alpha + 1.0;
    // c_k = (k+1)^p - 2 k^p + (k-1)^p for k >= 1, the weight of f_(n-k).
    let pw: Vec<f64> = (0..=f.len()).map(|k| (k as f64).powf(p)).collect();
    let scale = h.powf(alpha) / gamma(alpha + 2.0);
    let mut out = vec![0.0; f.len()];
    for n in 1..f.len() {
        let nf = n as f64;
        let mut s = (pw[n - 1] - (nf - alpha - 1.0) * nf.powf(alpha)) * f[0] + f[n];
        for (j, fj) in f.iter().enumerate().take(n).skip(1) {
            let k = n - j;
            s += (pw[k + 1] - 2.0 * pw[k] + pw[k - 1]) * fj;
        }
        out[n] = scale * s;
    }
    Ok(out)
}

/// Caputo derivative of order `0 < alpha < 1` by the L1 scheme:
/// `D^alpha_C f(t_n) = h^-alpha / Gamma(2 - alpha) sum_(k=0..n-1) b_k (f_(n-k) - f_(n-k-1))`,
/// `b_k = (k+1)^(1-alpha) - k^(1-alpha)`. Error `O(h^(2-alpha))` for smooth `f`.
pub fn caputo_l1(alpha: f64, h: f64, f: &[f64]) -> Result<Vec<f64>, FracError> {
    check_grid(h, f)?;
    check_order(alpha, 0.0, 1.0, "0 < alpha < 1 (use caputo_l2 for 1 < alpha < 2)")?;
    let q = 1.0 - alpha;
    let b: Vec<f64> = (0..f.len()).map(|k| ((k + 1) as f64).powf(q) - (k as f64).powf(q)).collect();
    let scale = h.powf(-alpha) / gamma(2.0 - alpha);
    Ok((0..f.len()).map(|n| scale * (0..n).map(|k| b[k] * (f[n - k] - f[n - k - 1])).sum::<f64>()).collect())
}

/// Caputo derivative of order `1 < alpha < 2`: `D^alpha_C f = D^(alpha-1)_C f'`, the L1 scheme of
/// order `alpha - 1` applied to the first derivative, which is reconstructed to second order from
/// the samples (`f'_0 = df0`, the initial slope; central differences inside; the one-sided
/// three-point formula at the end). Error `O(h^(3-alpha))` for smooth `f`.
pub fn caputo_l2(alpha: f64, h: f64, f: &[f64], df0: f64) -> Result<Vec<f64>, FracError> {
    check_grid(h, f)?;
    check_order(alpha, 1.0, 2.0, "1 < alpha < 2 (use caputo_l1 for 0 < alpha < 1)")?;
    let n = f.len() - 1;
    let slope: Vec<f64> = (0..=n)
        .map(|j| match j {
            0 => df0,
            _ if j < n => (f[j + 1] - f[j - 1]) / (2.0 * h),
            _ if n >= 2 => (3.0 * f[n] - 4.0 * f[n - 1] + f[n - 2]) / (2.0 * h),
            _ => (f[n] - f[n - 1]) / h,
        })
        .collect();
    caputo_l1(alpha - 1.0, h, &slope)
}

/// Riemann-Liouville derivative of order `0 < alpha < 2`, `alpha != 1`: the Caputo scheme plus the
/// exact initial-value terms `f(0) t^-alpha / Gamma(1 - alpha)` (and `f'(0) t^(1-alpha) / Gamma(2 - alpha)`
/// for `alpha > 1`; `df0` is ignored below 1). At `t = 0` the derivative is infinite unless those
/// initial values vanish; the first entry is then `+-inf`, as the mathematics says.
pub fn rl_derivative(alpha: f64, h: f64, f: &[f64], df0: f64) -> Result<Vec<f64>, FracError> {
    let mut d = if alpha < 1.0 { caputo_l1(alpha, h, f)? } else { caputo_l2(alpha, h, f, df0)? };
    for (n, dn) in d.iter_mut().enumerate() {
        let t = n as f64 * h;
        let mut extra = initial_term(f[0], t, -alpha);
        if alpha > 1.0 {
            extra += initial_term(df0, t, 1.0 - alpha);
        }
        *dn += extra;
    }
    Ok(d)
}

/// `c t^e / Gamma(e + 1)` with the convention `0 * inf = 0` for `c = 0`.
fn initial_term(c: f64, t: f64, e: f64) -> f64 {
    if c == 0.0 { 0.0 } else { c * t.powf(e) * rgamma(e + 1.0) }
}

/// The power rule `D^alpha t^k = Gamma(k + 1) / Gamma(k + 1 - alpha) t^(k - alpha)`.
///
/// It holds for the Riemann-Liouville derivative for every `k > -1` (a negative `alpha` gives the
/// integral `I^-alpha`), and for the Caputo derivative when `k > ceil(alpha) - 1`; the Caputo
/// derivative of `t^k` with integer `k < ceil(alpha)` is zero.
pub fn power_rule(alpha: f64, k: f64, t: f64) -> f64 {
    gamma(k + 1.0) * rgamma(k + 1.0 - alpha) * t.powf(k - alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights() {
        assert_eq!(gl_weights(1.0, 4), vec![1.0, -1.0, 0.0, 0.0]);
        assert_eq!(gl_weights(-1.0, 4), vec![1.0; 4]);
        // Partial sums of order gamma are the weights of order gamma - 1.
        let (g, n) = (0.37, 30);
        let w = gl_weights(g, n);
        let w1 = gl_weights(g - 1.0, n);
        let mut s = 0.0;
        for j in 0..n {
            s += w[j];
            assert!((s - w1[j]).abs() < 1e-14, "{j}: {s} vs {}", w1[j]);
        }
    }

    #[test]
    fn bad_orders_are_named() {
        let e = caputo_l1(1.5, 0.1, &[0.0, 1.0]).unwrap_err().to_string();
        assert!(e.contains("alpha") && e.contains("0 < alpha < 1"), "{e}");
        let e = rl_integral(0.5, -0.1, &[0.0]).unwrap_err().to_string();
        assert!(e.contains("`h`"), "{e}");
    }
}
