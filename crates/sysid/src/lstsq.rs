//! Linear least squares with standard errors and 95 % confidence intervals.
//!
//! `y = A theta + e` is solved by the SVD of the column-scaled design (each column divided by its
//! RMS, so regressors of very different magnitude, such as `(PWM V)^2` and a constant, do not
//! spoil the conditioning). With optional weights `w_k` the rows are multiplied by `sqrt(w_k)`.
//!
//! Standard errors: `se_j = sigma * sqrt((A^T A)^-1_jj)` with `sigma^2 = RSS / (n - p)`, then
//! multiplied by the AR(1) inflation `sqrt((1 + rho) / (1 - rho))` where `rho` (clamped to
//! `[0, 0.95]`) is the lag-1 autocorrelation of the residuals in row order: rows sampled at 100 Hz
//! are not independent, and the plain formula would claim far too narrow intervals. The 95 %
//! intervals are `theta_j +- 1.96 se_j` (normal quantile: every fit here has thousands of degrees
//! of freedom, where the t quantile differs from 1.96 by less than 0.1 %; the fits with fewer rows
//! are tests on synthetic data).

use nalgebra::{DMatrix, DVector};

use crate::error::SysIdError;

/// The 97.5 % quantile of the standard normal distribution (95 % two-sided intervals).
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Largest accepted condition number of the column-scaled design.
pub const MAX_CONDITION: f64 = 1e10;

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name, e.g. `k_T`.
    pub name: String,
    /// Unit, e.g. `N/V^2`.
    pub unit: &'static str,
    /// Estimate.
    pub value: f64,
    /// Standard error (AR(1)-inflated, see the module docs).
    pub se: f64,
    /// 95 % confidence interval `(low, high)`.
    pub ci95: (f64, f64),
}

impl Param {
    /// A parameter with the interval `value +- 1.96 se`.
    pub fn new(name: impl Into<String>, unit: &'static str, value: f64, se: f64) -> Self {
        Param { name: name.into(), unit, value, se, ci95: (value - Z_95 * se, value + Z_95 * se) }
    }

    /// True if `x` lies in the 95 % interval.
    pub fn covers(&self, x: f64) -> bool {
        self.ci95.0 <= x && x <= self.ci95.1
    }
}

impl std::fmt::Display for Param {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:<14} = {:>12.5e} {:<10} (se {:.2e}, 95% CI [{:.5e}, {:.5e}])",
            self.name, self.value, self.unit, self.se, self.ci95.0, self.ci95.1
        )
    }
}

/// The result of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct LinearFit {
    /// Estimates, in column order.
    pub theta: Vec<f64>,
    /// Standard errors (AR(1)-inflated).
    pub se: Vec<f64>,
    /// Standard errors without the AR(1) inflation (independent rows assumed).
    pub se_iid: Vec<f64>,
    /// Residual standard deviation (weighted rows), in the unit of `y`.
    pub sigma: f64,
    /// Lag-1 autocorrelation of the residuals, clamped to `[0, 0.95]`.
    pub rho: f64,
    /// Rows used.
    pub rows: usize,
    /// Condition number of the column-scaled design.
    pub condition: f64,
}

/// Solves `min sum_k w_k (y_k - a_k . theta)^2` (`weights` `None`: all 1).
///
/// # Errors
/// [`SysIdError::TooFewRows`] with fewer rows than `columns.len() + 2`,
/// [`SysIdError::SingularFit`] if the condition number of the column-scaled design exceeds
/// [`MAX_CONDITION`] (for example a regressor that is identically zero).
pub fn solve(
    what: &str,
    columns: &[&str],
    rows: &[Vec<f64>],
    y: &[f64],
    weights: Option<&[f64]>,
) -> Result<LinearFit, SysIdError> {
    let p = columns.len();
    let n = rows.len();
    if n < p + 2 {
        return Err(SysIdError::TooFewRows { what: what.to_string(), rows: n, needed: p + 2 });
    }
    let sw = |k: usize| weights.map_or(1.0, |w| w[k].max(0.0).sqrt());
    let mut a = DMatrix::<f64>::zeros(n, p);
    let mut b = DVector::<f64>::zeros(n);
    for k in 0..n {
        let s = sw(k);
        for j in 0..p {
            a[(k, j)] = rows[k][j] * s;
        }
        b[k] = y[k] * s;
    }
    let scale: Vec<f64> = (0..p)
        .map(|j| {
            let rms = (a.column(j).norm_squared() / n as f64).sqrt();
            if rms > 0.0 && rms.is_finite() { rms } else { 1.0 }
        })
        .collect();
    for j in 0..p {
        a.column_mut(j).scale_mut(1.0 / scale[j]);
    }
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let condition = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if condition.is_nan() || condition > MAX_CONDITION {
        return Err(SysIdError::SingularFit {
            what: what.to_string(),
            condition,
            columns: columns.join(", "),
        });
    }
    let v = svd.v_t.as_ref().expect("v_t computed").transpose();
    let u = svd.u.as_ref().expect("u computed");
    let utb = u.transpose() * &b;
    let mut z = DVector::<f64>::zeros(p);
    for j in 0..p {
        z[j] = utb[j] / svd.singular_values[j];
    }
    let theta_s = &v * z;
    let resid = &b - &a * &theta_s;
    let rss = resid.norm_squared();
    let dof = (n - p) as f64;
    let sigma = (rss / dof).sqrt();
    let mut num = 0.0;
    for k in 1..n {
        num += resid[k] * resid[k - 1];
    }
    let rho = if rss > 0.0 { (num / rss).clamp(0.0, 0.95) } else { 0.0 };
    let inflation = ((1.0 + rho) / (1.0 - rho)).sqrt();
    let mut theta = Vec::with_capacity(p);
    let mut se = Vec::with_capacity(p);
    let mut se_iid = Vec::with_capacity(p);
    for j in 0..p {
        // (A^T A)^-1 = V S^-2 V^T for the scaled design.
        let var: f64 = (0..p).map(|i| (v[(j, i)] / svd.singular_values[i]).powi(2)).sum();
        let s_iid = sigma * var.sqrt() / scale[j];
        theta.push(theta_s[j] / scale[j]);
        se_iid.push(s_iid);
        se.push(s_iid * inflation);
    }
    Ok(LinearFit { theta, se, se_iid, sigma, rho, rows: n, condition })
}
