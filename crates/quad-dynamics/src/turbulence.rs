//! Dryden turbulence of MIL-F-8785C / MIL-HDBK-1797 (low-altitude model), as a seeded wind field.
//!
//! # Model
//! Below 1000 ft the standard gives, with the altitude `h` in feet and `W20` the wind speed at
//! 20 ft (6 m),
//!
//! ```text
//! L_w = h                      L_u = L_v = h / (0.177 + 0.000823 h)^1.2
//! sigma_w = 0.1 W20            sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
//! ```
//! (lengths converted to metres here) and, under Taylor's frozen-turbulence hypothesis with the
//! airspeed `V`, the shaping filters
//!
//! ```text
//! H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)
//! H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2
//! H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) (L_w/V) s) / (1 + (L_w/V) s)^2
//! ```
//!
//! # PSD convention
//! `Phi(omega) = |H(j omega)|^2` is the *one-sided* power spectral density in rad/s: the variance
//! is `int_0^inf Phi(omega) d omega = sigma^2` (checked in closed form: `int_0^inf 2L/(pi V) /
//! (1 + (L omega/V)^2) d omega = 1`, and the same for the second-order shape since
//! `int_0^inf (1 + 3x^2)/(1 + x^2)^2 dx = pi`). Equivalently these `H` are driven by white noise of
//! intensity `pi` (`E[n(t) n(t')] = pi delta(t - t')`, two-sided PSD `pi` in rad/s), or
//! `sqrt(pi) H` by unit-intensity white noise. In hertz the one-sided PSD is
//! `S(f) = 2 pi Phi(2 pi f)`.
//!
//! # Discretisation (exact)
//! Each filter is written as a continuous state-space model driven by unit-intensity white noise
//! and sampled exactly on the grid `t_k = k dt`: `z_{k+1} = A_d z_k + e_k` with
//! `A_d = exp(A dt)` and `e_k ~ N(0, Q_d)`, `Q_d = int_0^dt exp(A s) B B^T exp(A^T s) ds`, in
//! closed form (lower incomplete gamma functions, by series for small arguments so that nothing
//! cancels). The initial state is drawn from the stationary covariance, so the field is
//! stationary from `t = 0`. The samples therefore have exactly the autocovariance of the
//! continuous process at the grid points (no zero-order-hold error):
//! - u (first order, `tau = L_u / V`): the AR(1) `u_{k+1} = a u_k + sigma_u sqrt(1 - a^2) n_k`,
//!   `a = exp(-dt / tau)`;
//! - v, w (double pole, `lambda = V / L`): `z1' = -lambda z1 + z2`, `z2' = -lambda z2 + n`,
//!   output `y = sigma tau^(-3/2) ((1 - sqrt 3) z1 + sqrt 3 tau z2)`,
//!   `A_d = exp(-lambda dt) [[1, dt], [0, 1]]`,
//!   `Q_d = [[g3 / (8 lambda^3), g2 / (4 lambda^2)], [g2 / (4 lambda^2), g1 / (2 lambda)]]` with
//!   `g_n = gamma(n, 2 lambda dt)`, stationary covariance
//!   `[[1 / (4 lambda^3), 1 / (4 lambda^2)], [1 / (4 lambda^2), 1 / (2 lambda)]]`.
//!
//! Between grid points [`DrydenField::velocity`] interpolates linearly; before `t = 0` it holds
//! the first sample and beyond the end the last one.
//!
//! # Axes and randomness
//! u is along the horizontal direction of the mean wind (world x when the mean wind has no
//! horizontal part), v is horizontal and to its left (`e_z x e_u`), w is world z. The gaussian
//! numbers are `rand_distr::StandardNormal` draws from `ChaCha8Rng::seed_from_u64(seed)` switched
//! to stream [`TURBULENCE_STREAM`] (`sensors::streams::TURBULENCE`; the sensors use streams 1 to
//! 5, so adding turbulence never changes their noise), drawn per sample in the order u, v (2),
//! w (2): a longer realisation begins with the shorter one.
//!
//! The low-altitude model is given from 10 ft: lower altitudes are evaluated at 10 ft
//! ([`MIN_ALTITUDE_M`]).

use std::f64::consts::PI;

use nalgebra::{Matrix3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::error::{DynamicsError, Validator};

/// One foot, m.
pub const FOOT_M: f64 = 0.3048;
/// One knot, m/s.
pub const KNOT_M_S: f64 = 1852.0 / 3600.0;
/// Lowest altitude of the standard's low-altitude model (10 ft), m: lower altitudes are clamped.
pub const MIN_ALTITUDE_M: f64 = 10.0 * FOOT_M;
/// Highest altitude of the low-altitude model (1000 ft), m.
pub const MAX_ALTITUDE_M: f64 = 1000.0 * FOOT_M;
/// Default altitude, m: the benchmark's flight altitude (evaluated at [`MIN_ALTITUDE_M`]).
pub const DEFAULT_ALTITUDE_M: f64 = 1.5;
/// Default length of a realisation, s.
pub const DEFAULT_DURATION_S: f64 = 60.0;
/// Default sample interval of a realisation, s.
pub const DEFAULT_SAMPLE_S: f64 = 5e-3;
/// Largest number of intervals `duration_s / sample_s` of a realisation.
pub const MAX_SAMPLES: f64 = 1e7;
/// The ChaCha8 stream reserved for turbulence (the sensors use streams 1 to 5).
pub const TURBULENCE_STREAM: u64 = crate::sensors::streams::TURBULENCE;

/// The standard's turbulence severities, by the wind speed at 6 m (20 ft).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// `W20` = 15 kt (7.72 m/s).
    Light,
    /// `W20` = 30 kt (15.43 m/s).
    Moderate,
    /// `W20` = 45 kt (23.15 m/s).
    Severe,
}

impl Severity {
    /// The wind speed at 6 m (20 ft) of this severity, m/s (MIL-F-8785C: 15, 30, 45 kt).
    pub fn wind_speed_6m_m_s(self) -> f64 {
        let knots = match self {
            Severity::Light => 15.0,
            Severity::Moderate => 30.0,
            Severity::Severe => 45.0,
        };
        knots * KNOT_M_S
    }
}

/// Parameters of a Dryden field. Build with [`DrydenParams::new`] or
/// [`DrydenParams::of_severity`], edit the public fields, then generate a field with
/// [`DrydenField::generate`] (which validates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenParams {
    /// Wind speed at 6 m (`W20`), m/s: sets the intensities.
    pub wind_speed_6m_m_s: f64,
    /// Altitude above ground, m (clamped below to [`MIN_ALTITUDE_M`]).
    pub altitude_m: f64,
    /// Airspeed `V` that carries the frozen turbulence past the vehicle, m/s.
    pub airspeed_m_s: f64,
    /// Mean wind, world ENU, m/s (added to the turbulence; its horizontal direction is u).
    pub mean_m_s: Vector3<f64>,
    /// Sample interval of the realisation, s.
    pub sample_s: f64,
}

impl DrydenParams {
    /// Defaults around a wind speed at 6 m: altitude [`DEFAULT_ALTITUDE_M`], airspeed = the
    /// 6 m wind speed (the wind carries the turbulence past a hovering vehicle), no mean wind,
    /// sample interval [`DEFAULT_SAMPLE_S`].
    pub fn new(wind_speed_6m_m_s: f64) -> Self {
        Self {
            wind_speed_6m_m_s,
            altitude_m: DEFAULT_ALTITUDE_M,
            airspeed_m_s: wind_speed_6m_m_s,
            mean_m_s: Vector3::zeros(),
            sample_s: DEFAULT_SAMPLE_S,
        }
    }

    /// [`DrydenParams::new`] at the wind speed of a severity.
    pub fn of_severity(severity: Severity) -> Self {
        Self::new(severity.wind_speed_6m_m_s())
    }

    /// Checks every field (names prefixed `wind.`), reporting every invalid one.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let mut v = Validator::new();
        self.check(&mut v);
        v.finish()
    }

    fn check(&self, v: &mut Validator) {
        v.positive("wind.wind_speed_6m_m_s", self.wind_speed_6m_m_s);
        v.check(
            self.altitude_m.is_finite() && (0.0..=MAX_ALTITUDE_M).contains(&self.altitude_m),
            "wind.altitude_m",
            self.altitude_m,
            format!("a finite number in [0, {MAX_ALTITUDE_M}] (the low-altitude model, below 1000 ft)"),
        );
        v.positive("wind.airspeed_m_s", self.airspeed_m_s);
        for i in 0..3 {
            v.finite(&format!("wind.mean_m_s[{i}]"), self.mean_m_s[i]);
        }
        v.positive("wind.sample_s", self.sample_s);
    }

    /// Length scales and intensities of the standard at this altitude and wind speed.
    pub fn scales(&self) -> DrydenScales {
        let h_m = self.altitude_m.max(MIN_ALTITUDE_M);
        let h_ft = h_m / FOOT_M;
        let f = 0.177 + 0.000823 * h_ft;
        let l_uv = h_m / f.powf(1.2);
        let sigma_w = 0.1 * self.wind_speed_6m_m_s;
        let sigma_uv = sigma_w / f.powf(0.4);
        DrydenScales {
            altitude_m: h_m,
            airspeed_m_s: self.airspeed_m_s,
            length_m: [l_uv, l_uv, h_m],
            sigma_m_s: [sigma_uv, sigma_uv, sigma_w],
        }
    }
}

/// The standard's length scales and intensities (axes u, v, w) at one altitude, with the airspeed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenScales {
    /// Altitude the scales were evaluated at (after clamping), m.
    pub altitude_m: f64,
    /// Airspeed `V`, m/s.
    pub airspeed_m_s: f64,
    /// `L_u, L_v, L_w`, m.
    pub length_m: [f64; 3],
    /// `sigma_u, sigma_v, sigma_w`, m/s.
    pub sigma_m_s: [f64; 3],
}

impl DrydenScales {
    /// The filter time constant `L / V` of an axis (0 = u, 1 = v, 2 = w), s.
    pub fn time_constant_s(&self, axis: usize) -> f64 {
        self.length_m[axis] / self.airspeed_m_s
    }

    /// The one-sided PSD `Phi(omega) = |H(j omega)|^2` of an axis (0 = u, 1 = v, 2 = w), in
    /// (m/s)^2 per rad/s: `int_0^inf Phi = sigma^2`.
    pub fn psd(&self, axis: usize, omega_rad_s: f64) -> f64 {
        let (l, s, v) = (self.length_m[axis], self.sigma_m_s[axis], self.airspeed_m_s);
        let x2 = (l * omega_rad_s / v).powi(2);
        if axis == 0 {
            s * s * 2.0 * l / (PI * v) / (1.0 + x2)
        } else {
            s * s * l / (PI * v) * (1.0 + 3.0 * x2) / (1.0 + x2).powi(2)
        }
    }
}

/// A generated Dryden realisation: samples on a uniform grid, interpolated in time.
#[derive(Debug, Clone, PartialEq)]
pub struct DrydenField {
    params: DrydenParams,
    scales: DrydenScales,
    seed: u64,
    /// Columns: the unit vectors of u, v, w in world ENU.
    axes: Matrix3<f64>,
    /// Turbulence (u, v, w) at `k sample_s`, m/s.
    samples: Vec<[f64; 3]>,
    /// The wind (mean plus turbulence) at `k sample_s`, world ENU, m/s: what `velocity`
    /// interpolates (the plant asks for it four times per RK4 step).
    world: Vec<[f64; 3]>,
    /// `1 / sample_s`.
    rate: f64,
}

impl DrydenField {
    /// Validates `params` and `duration_s` (every invalid field reported) and draws a realisation
    /// covering `[0, duration_s]` from `seed` (see the module docs for the stream and the order).
    pub fn generate(params: &DrydenParams, seed: u64, duration_s: f64) -> Result<Self, DynamicsError> {
        let mut v = Validator::new();
        params.check(&mut v);
        check_duration(&mut v, duration_s, params.sample_s);
        v.finish()?;
        let scales = params.scales();
        let dt = params.sample_s;
        let n = (duration_s / dt).ceil() as usize + 1;

        let mut normal = Normal(crate::sensors::rng(seed, TURBULENCE_STREAM));

        let u_filter = FirstOrder::new(scales.sigma_m_s[0], scales.time_constant_s(0), dt);
        let v_filter = SecondOrder::new(scales.sigma_m_s[1], scales.time_constant_s(1), dt);
        let w_filter = SecondOrder::new(scales.sigma_m_s[2], scales.time_constant_s(2), dt);

        let mut samples = Vec::with_capacity(n);
        let mut u = u_filter.sigma * normal.next();
        let mut zv = v_filter.stationary(&mut normal);
        let mut zw = w_filter.stationary(&mut normal);
        samples.push([u, v_filter.output(zv), w_filter.output(zw)]);
        for _ in 1..n {
            u = u_filter.step(u, &mut normal);
            zv = v_filter.step(zv, &mut normal);
            zw = w_filter.step(zw, &mut normal);
            samples.push([u, v_filter.output(zv), w_filter.output(zw)]);
        }
        let axes = mean_wind_axes(&params.mean_m_s);
        let world = samples.iter().map(|c| (params.mean_m_s + axes * Vector3::from(*c)).into()).collect();
        Ok(Self { params: *params, scales, seed, axes, samples, world, rate: 1.0 / dt })
    }

    /// Wind velocity at `t` (mean plus turbulence), world ENU, m/s: linear interpolation between
    /// samples, the first sample before `t = 0` and the last beyond the end.
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        if t.is_nan() {
            return Vector3::repeat(f64::NAN);
        }
        let last = self.world.len() - 1;
        let s = t * self.rate;
        let w = if s <= 0.0 {
            self.world[0]
        } else if s >= last as f64 {
            self.world[last]
        } else {
            let k = s.floor();
            let frac = s - k;
            let (a, b) = (self.world[k as usize], self.world[k as usize + 1]);
            std::array::from_fn(|i| a[i] + (b[i] - a[i]) * frac)
        };
        Vector3::from(w)
    }

    /// The turbulence samples `(u, v, w)` at `k sample_s` along the mean-wind axes (without the
    /// mean), m/s.
    pub fn components(&self) -> &[[f64; 3]] {
        &self.samples
    }

    /// The unit vectors of the u, v and w axes in world ENU, as the columns of a matrix.
    pub fn axes(&self) -> &Matrix3<f64> {
        &self.axes
    }

    /// The parameters the field was generated with.
    pub fn params(&self) -> &DrydenParams {
        &self.params
    }

    /// The length scales and intensities in use.
    pub fn scales(&self) -> &DrydenScales {
        &self.scales
    }

    /// The seed of the realisation.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The time of the last sample, s.
    pub fn end_s(&self) -> f64 {
        (self.samples.len() - 1) as f64 * self.params.sample_s
    }
}

/// Checks the number of intervals `duration_s / sample_s` against [`MAX_SAMPLES`].
pub(crate) fn check_duration(v: &mut Validator, duration_s: f64, sample_s: f64) {
    v.positive("wind.duration_s", duration_s);
    if duration_s.is_finite() && duration_s > 0.0 && sample_s.is_finite() && sample_s > 0.0 {
        v.check(
            duration_s / sample_s <= MAX_SAMPLES,
            "wind.duration_s",
            duration_s,
            format!(
                "at most {MAX_SAMPLES:e} samples of wind.sample_s ({sample_s}): <= {}",
                MAX_SAMPLES * sample_s
            ),
        );
    }
}

/// u along the horizontal mean wind (else world x), v = e_z x u, w = e_z.
fn mean_wind_axes(mean: &Vector3<f64>) -> Matrix3<f64> {
    let horizontal = mean.x.hypot(mean.y);
    let (cx, cy) = if horizontal > 0.0 { (mean.x / horizontal, mean.y / horizontal) } else { (1.0, 0.0) };
    Matrix3::new(cx, -cy, 0.0, cy, cx, 0.0, 0.0, 0.0, 1.0)
}

/// Standard gaussian numbers from the turbulence stream.
struct Normal(ChaCha8Rng);

impl Normal {
    fn next(&mut self) -> f64 {
        self.0.sample(StandardNormal)
    }
}

/// The u filter sampled exactly: an AR(1) with the stationary standard deviation `sigma`.
struct FirstOrder {
    sigma: f64,
    a: f64,
    innovation: f64,
}

impl FirstOrder {
    fn new(sigma: f64, tau_s: f64, dt: f64) -> Self {
        let x = dt / tau_s;
        let a = (-x).exp();
        // 1 - a^2 = -expm1(-2x), without cancellation for small steps.
        Self { sigma, a, innovation: sigma * (-(-2.0 * x).exp_m1()).sqrt() }
    }

    fn step(&self, u: f64, normal: &mut Normal) -> f64 {
        self.a * u + self.innovation * normal.next()
    }
}

/// The v or w filter (double pole at `-lambda`, zero at `-lambda / sqrt 3`) sampled exactly.
struct SecondOrder {
    /// `exp(-lambda dt)` and `dt`: `A_d = decay [[1, dt], [0, 1]]`.
    decay: f64,
    dt: f64,
    /// Cholesky factor `[l11, l21, l22]` of the step noise covariance `Q_d`.
    q: [f64; 3],
    /// Cholesky factor of the stationary covariance.
    p: [f64; 3],
    /// Output row `y = c0 z1 + c1 z2`.
    c: [f64; 2],
}

impl SecondOrder {
    fn new(sigma: f64, tau_s: f64, dt: f64) -> Self {
        let lambda = 1.0 / tau_s;
        let x = 2.0 * lambda * dt;
        let q11 = lower_gamma(3, x) / (8.0 * lambda.powi(3));
        let q12 = lower_gamma(2, x) / (4.0 * lambda.powi(2));
        let q22 = lower_gamma(1, x) / (2.0 * lambda);
        let p11 = 1.0 / (4.0 * lambda.powi(3));
        let p12 = 1.0 / (4.0 * lambda.powi(2));
        let p22 = 1.0 / (2.0 * lambda);
        let sqrt3 = 3.0f64.sqrt();
        Self {
            decay: (-lambda * dt).exp(),
            dt,
            q: cholesky2(q11, q12, q22),
            p: cholesky2(p11, p12, p22),
            c: [sigma * tau_s.powf(-1.5) * (1.0 - sqrt3), sigma * tau_s.powf(-1.5) * sqrt3 * tau_s],
        }
    }

    fn correlated(l: &[f64; 3], normal: &mut Normal) -> [f64; 2] {
        let (n1, n2) = (normal.next(), normal.next());
        [l[0] * n1, l[1] * n1 + l[2] * n2]
    }

    fn stationary(&self, normal: &mut Normal) -> [f64; 2] {
        Self::correlated(&self.p, normal)
    }

    fn step(&self, z: [f64; 2], normal: &mut Normal) -> [f64; 2] {
        let e = Self::correlated(&self.q, normal);
        [self.decay * (z[0] + self.dt * z[1]) + e[0], self.decay * z[1] + e[1]]
    }

    fn output(&self, z: [f64; 2]) -> f64 {
        self.c[0] * z[0] + self.c[1] * z[1]
    }
}

/// Lower Cholesky factor `[l11, l21, l22]` of the symmetric 2 x 2 matrix `[[a, b], [b, d]]`.
fn cholesky2(a: f64, b: f64, d: f64) -> [f64; 3] {
    let l11 = a.sqrt();
    let l21 = b / l11;
    [l11, l21, (d - l21 * l21).max(0.0).sqrt()]
}

/// The lower incomplete gamma function `gamma(n, x) = int_0^x s^(n-1) e^-s ds` for n = 1, 2, 3:
/// by its series `x^n e^-x sum_k x^k / (n (n+1) ... (n+k))` below x = 1 (no cancellation),
/// else `(n-1)! (1 - e^-x sum_{k<n} x^k / k!)`.
fn lower_gamma(n: i32, x: f64) -> f64 {
    if x < 1.0 {
        let mut term = 1.0 / f64::from(n);
        let mut sum = term;
        for k in 1..60 {
            term *= x / f64::from(n + k);
            sum += term;
            if term < 1e-17 * sum {
                break;
            }
        }
        x.powi(n) * (-x).exp() * sum
    } else {
        let (mut partial, mut term, mut factorial) = (0.0, 1.0, 1.0);
        for k in 0..n {
            if k > 0 {
                term *= x / f64::from(k);
                factorial *= f64::from(k);
            }
            partial += term;
        }
        factorial * (1.0 - (-x).exp() * partial)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lower_gamma_is_continuous_and_right() {
        for n in 1..=3 {
            let below = lower_gamma(n, 1.0 - 1e-12);
            let above = lower_gamma(n, 1.0);
            assert!((below - above).abs() < 1e-11, "n = {n}: {below} vs {above}");
        }
        // gamma(3, x) = 2 - e^-x (x^2 + 2x + 2); small x: x^3 / 3.
        let x = 2.5f64;
        assert!((lower_gamma(3, x) - (2.0 - (-x).exp() * (x * x + 2.0 * x + 2.0))).abs() < 1e-15);
        let x = 1e-4f64;
        assert!((lower_gamma(3, x) / (x.powi(3) / 3.0) - (1.0 - 0.75 * x)).abs() < 1e-8);
        assert!((lower_gamma(1, x) + (-x).exp_m1()).abs() < 1e-20);
    }

    #[test]
    fn psd_integrates_to_the_variance() {
        // int_0^inf Phi d omega = sigma^2, by the midpoint rule on omega = e^y.
        let s = DrydenParams::of_severity(Severity::Moderate).scales();
        for axis in 0..3 {
            let (lo, hi, n) = (-14.0f64, 14.0f64, 200_000);
            let dy = (hi - lo) / f64::from(n);
            let total: f64 = (0..n)
                .map(|k| {
                    let om = (lo + (f64::from(k) + 0.5) * dy).exp();
                    s.psd(axis, om) * om * dy
                })
                .sum();
            let var = s.sigma_m_s[axis].powi(2);
            assert!((total / var - 1.0).abs() < 1e-4, "axis {axis}: {total} vs {var}");
        }
    }

    #[test]
    fn second_order_step_covariance_matches_the_stationary_balance() {
        // P = A_d P A_d^T + Q_d for the stationary covariance P.
        let f = SecondOrder::new(1.0, 0.4, 5e-3);
        let sq = |l: &[f64; 3]| [l[0] * l[0], l[0] * l[1], l[1] * l[1] + l[2] * l[2]];
        let (p, q) = (sq(&f.p), sq(&f.q));
        let (e, h) = (f.decay, f.dt);
        // A_d = e [[1, h], [0, 1]].
        let app11 = e * e * (p[0] + 2.0 * h * p[1] + h * h * p[2]);
        let app12 = e * e * (p[1] + h * p[2]);
        let app22 = e * e * p[2];
        for (got, want) in [(app11 + q[0], p[0]), (app12 + q[1], p[1]), (app22 + q[2], p[2])] {
            assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
        }
        // The output variance is sigma^2.
        let var = f.c[0] * f.c[0] * p[0] + 2.0 * f.c[0] * f.c[1] * p[1] + f.c[1] * f.c[1] * p[2];
        assert!((var - 1.0).abs() < 1e-12, "{var}");
    }
}
