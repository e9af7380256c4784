//! Identification by linear least squares ([`crate::lstsq::solve`]; unweighted rows, AR(1)-inflated
//! standard errors, normal 95 % intervals).
//!
//! With `x_i = PWM_i / pwm_full * V` (V) and the rotor thrusts lagged by the motor time constant
//! (the lag is linear, so the regressors `x_i`, `x_i^2` are lagged instead of the thrust):
//!
//! 1. **Thrust map and vertical drag**, from the body-z force balance
//!    `m (R^T (a_world + g e_z))_z = sum_i T_i - d_z v_body,z` ([`ThrustTarget::Vicon`], the
//!    default: the acceleration the models are judged on, and free of the IMU's bias and scale)
//!    or `m f_z = sum_i T_i - d_z v_body,z` ([`ThrustTarget::Imu`]: less noisy, but the IMU's own
//!    scale error enters the map). One common map for the four rotors: `T = k_T x^2`
//!    ([`ThrustForm::Quadratic`]) or `T = a + b x + c x^2` ([`ThrustForm::Polynomial`]); per-rotor
//!    gains are not identifiable from the collective force (the four commands move together) and
//!    their differences end up in the torque biases. [`ThrustForm::Auto`] picks the form with the
//!    lower leave-one-flight-out RMSE of this equation (two halves of the rows with one flight).
//! 2. **Horizontal drag** `d_h` from the body x and y rows of the same balance,
//!    `m (R^T (a + g e_z))_{x,y} = -d_h v_body,{x,y}` (or `m f_{x,y}`), one coefficient for both.
//! 3. **Rotation** in the inverse-inertia form, per axis, with the torques from the identified
//!    thrusts and the given arm length (see [`crate::models::RotationalCoefficients`]):
//!    `w_dot_x = (1/Jxx) tau_x + g_x w_y w_z + b_x` etc. The noisy differentiated gyro is the
//!    dependent variable (in the `J` form it would be a regressor, biasing `J` towards zero).
//!    Identifiable: `l/Jxx`, `l/Jyy` (inertia only relative to the arm length: `Jxx` is reported
//!    for the given `l`) and `kappa/Jzz` only as a ratio (the yaw axis has one input, `kappa Y`;
//!    the gyroscopic terms are far too small to separate them). `Jzz` is reported for an assumed
//!    `kappa` ([`FitOptions::kappa_assumed_m`], Förster's value) and `kappa` for Förster's `Jzz`.
//! 4. **Motor time constant**: a 1-D grid search ([`FitOptions::motor_tau_grid_s`]) of the
//!    leave-one-flight-out RMSE of the roll and pitch angular acceleration (the differential
//!    thrusts change fastest, so the lag shows there first); the collective-thrust CV RMSE is
//!    reported too. Everything above is refitted at the chosen value. With
//!    [`FitOptions::motor_orders`] `[1, 2]` the scan runs for both lag forms (a first-order lag of
//!    the thrust, a critically damped second-order lag of the command) and keeps the lower.

use nalgebra::Vector3;

use crate::error::SysIdError;
use crate::lstsq::{LinearFit, Param, solve};
use crate::models::{GRAVITY_M_S2, Identified, Nominal, RotationalCoefficients, ThrustMap};
use crate::signals::Signals;

/// The thrust map's form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThrustForm {
    /// `T = k_T x^2`.
    Quadratic,
    /// `T = a + b x + c x^2`.
    Polynomial,
    /// The one of the two with the lower cross-validated error.
    Auto,
}

/// What the thrust and drag are fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThrustTarget {
    /// `m R^T (a_world + g e_z)` from the Vicon-differentiated acceleration.
    Vicon,
    /// `m f` from the IMU specific force.
    Imu,
}

/// Options of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Mass, kg (default 0.027).
    pub mass_kg: f64,
    /// Arm length, centre to motor, m (default 0.046).
    pub arm_length_m: f64,
    /// Full-scale PWM (default 65535).
    pub pwm_full: f64,
    /// Thrust map form (default [`ThrustForm::Auto`]).
    pub form: ThrustForm,
    /// Thrust target (default [`ThrustTarget::Vicon`]).
    pub target: ThrustTarget,
    /// Motor time constants tried, s (default 0, 5, ..., 100 ms; `vec![0.0]` for none).
    pub motor_tau_grid_s: Vec<f64>,
    /// Motor lag orders tried (default `[1]`): 1, a first-order lag of the thrust; 2, a
    /// critically damped second-order lag of the command (two first-order lags in cascade, the
    /// plant's `second_order` motor with damping 1), the thrust its map.
    pub motor_orders: Vec<usize>,
    /// `kappa = k_Q/k_T` assumed to turn `kappa/Jzz` into `Jzz`, m (default Förster's 0.005964552).
    pub kappa_assumed_m: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            mass_kg: 0.027,
            arm_length_m: 0.046,
            pwm_full: 65535.0,
            form: ThrustForm::Auto,
            target: ThrustTarget::Vicon,
            motor_tau_grid_s: (0..=20).map(|i| i as f64 * 0.005).collect(),
            motor_orders: vec![1],
            kappa_assumed_m: Nominal::forster_2015().kappa_m,
        }
    }
}

/// The result of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// The identified model.
    pub model: Identified,
    /// The thrust form used.
    pub thrust_form: ThrustForm,
    /// Thrust-map parameters (`k_T` or `a, b, c`) and `d_z`.
    pub thrust_params: Vec<Param>,
    /// Residual standard deviation of the thrust equation, N.
    pub thrust_sigma_n: f64,
    /// Lag-1 autocorrelation of the thrust residuals.
    pub thrust_rho: f64,
    /// Cross-validated RMSE (N) of the thrust equation for each form tried (at zero motor lag).
    pub form_cv_rmse_n: Vec<(ThrustForm, f64)>,
    /// Per tried motor time constant (s) of the chosen motor order: CV RMSE of the thrust
    /// equation (N) and of the roll/pitch angular acceleration (rad/s^2).
    pub tau_scan: Vec<(f64, f64, f64)>,
    /// Per motor order tried, the lowest roll/pitch CV RMSE of its scan (rad/s^2).
    pub order_cv_rmse: Vec<(usize, f64)>,
    /// `d_h`.
    pub drag_params: Vec<Param>,
    /// The nine rotational coefficients (gain, gyroscopic, bias per axis).
    pub rotational_params: Vec<Param>,
    /// Derived: `Jxx`, `Jyy` (for the given arm), `Jzz` (for the assumed kappa), `kappa` (for
    /// Förster's `Jzz`), hover `x`; intervals mapped through the (monotone) transformations.
    pub derived: Vec<Param>,
    /// Usable rows fitted.
    pub rows: usize,
}

/// Per motor the lagged regressors `(x, x^2)`: order 1 lags the thrust (the lag is linear, so
/// the regressors are lagged instead), order 2 lags the command `x` through two first-order lags
/// in cascade (a critically damped second order) and squares the lagged command.
fn lagged_x(sig: &Signals, tau: f64, order: usize, pwm_full: f64) -> Vec<[[f64; 2]; 4]> {
    let alpha = if tau > 0.0 { 1.0 - (-sig.dt_s / tau).exp() } else { 1.0 };
    let mut out: Vec<[[f64; 2]; 4]> = Vec::with_capacity(sig.len());
    if order == 2 {
        let mut stages = [[0.0; 2]; 4];
        for k in 0..sig.len() {
            let row = std::array::from_fn(|i| {
                let x = sig.pwm[k][i] / pwm_full * sig.vbat_v[k];
                let s = &mut stages[i];
                if k == 0 {
                    *s = [x, x];
                } else {
                    s[0] += alpha * (x - s[0]);
                    s[1] += alpha * (s[0] - s[1]);
                }
                [s[1], s[1] * s[1]]
            });
            out.push(row);
        }
        return out;
    }
    for k in 0..sig.len() {
        let ss: [[f64; 2]; 4] = std::array::from_fn(|i| {
            let x = sig.pwm[k][i] / pwm_full * sig.vbat_v[k];
            [x, x * x]
        });
        if k == 0 {
            out.push(ss);
        } else {
            let p = out[k - 1];
            out.push(std::array::from_fn(|i| {
                std::array::from_fn(|j| p[i][j] + alpha * (ss[i][j] - p[i][j]))
            }));
        }
    }
    out
}

/// Body-frame force per mass target `R^T(a + g e_z)` or the IMU specific force.
fn body_target(sig: &Signals, k: usize, target: ThrustTarget) -> Result<Vector3<f64>, SysIdError> {
    match target {
        ThrustTarget::Vicon => Ok(sig.attitude[k]
            .inverse_transform_vector(&(sig.accel_world_m_s2[k] + Vector3::new(0.0, 0.0, GRAVITY_M_S2)))),
        ThrustTarget::Imu => sig.specific_force_m_s2.as_ref().map(|f| f[k]).ok_or_else(|| {
            SysIdError::MissingSignal { signal: "specific_force_m_s2", flight: sig.name.clone() }
        }),
    }
}

struct Rows {
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    group: Vec<usize>,
}

fn thrust_rows(
    train: &[Signals],
    (tau, order): (f64, usize),
    form: ThrustForm,
    opts: &FitOptions,
) -> Result<Rows, SysIdError> {
    let mut r = Rows { x: vec![], y: vec![], group: vec![] };
    for (g, sig) in train.iter().enumerate() {
        let lx = lagged_x(sig, tau, order, opts.pwm_full);
        for k in 0..sig.len() {
            if !sig.usable[k] {
                continue;
            }
            let f = body_target(sig, k, opts.target)?;
            let vbz = sig.attitude[k].inverse_transform_vector(&sig.velocity_m_s[k]).z;
            let sx: f64 = lx[k].iter().map(|m| m[0]).sum();
            let sx2: f64 = lx[k].iter().map(|m| m[1]).sum();
            r.x.push(match form {
                ThrustForm::Quadratic => vec![sx2, -vbz],
                _ => vec![4.0, sx, sx2, -vbz],
            });
            r.y.push(opts.mass_kg * f.z);
            r.group.push(g);
        }
    }
    Ok(r)
}

fn thrust_columns(form: ThrustForm) -> &'static [&'static str] {
    match form {
        ThrustForm::Quadratic => &["k_T", "d_z"],
        _ => &["a", "b", "c", "d_z"],
    }
}

/// Leave-one-group-out RMSE (two halves by row order if there is one group).
fn cv_rmse(what: &str, cols: &[&str], rows: &Rows) -> Result<f64, SysIdError> {
    let groups = rows.group.iter().max().map_or(0, |g| g + 1);
    let n = rows.y.len();
    let fold_of = |k: usize| if groups >= 2 { rows.group[k] } else { usize::from(k >= n / 2) };
    let folds = groups.max(2);
    let (mut sse, mut cnt) = (0.0, 0usize);
    for f in 0..folds {
        let (mut xs, mut ys) = (vec![], vec![]);
        for k in 0..n {
            if fold_of(k) != f {
                xs.push(rows.x[k].clone());
                ys.push(rows.y[k]);
            }
        }
        let fit = solve(what, cols, &xs, &ys, None)?;
        for k in 0..n {
            if fold_of(k) == f {
                let pred: f64 = rows.x[k].iter().zip(&fit.theta).map(|(a, b)| a * b).sum();
                sse += (rows.y[k] - pred).powi(2);
                cnt += 1;
            }
        }
    }
    Ok((sse / cnt.max(1) as f64).sqrt())
}

fn thrust_map(form: ThrustForm, theta: &[f64]) -> ThrustMap {
    match form {
        ThrustForm::Quadratic => ThrustMap::Quadratic { k_t: theta[0] },
        _ => ThrustMap::Polynomial { a: theta[0], b: theta[1], c: theta[2] },
    }
}

/// Rotational rows for the three axes: per axis `(regressors, target, group)`.
fn rotational_rows(
    train: &[Signals],
    map: &ThrustMap,
    (tau, order): (f64, usize),
    opts: &FitOptions,
) -> [Rows; 3] {
    let mut out: [Rows; 3] = std::array::from_fn(|_| Rows { x: vec![], y: vec![], group: vec![] });
    for (g, sig) in train.iter().enumerate() {
        let lx = lagged_x(sig, tau, order, opts.pwm_full);
        for k in 0..sig.len() {
            if !sig.usable[k] {
                continue;
            }
            // Thrust is linear in (1, x, x^2), so the lagged thrust is the map of the lagged terms.
            let t: [f64; 4] = std::array::from_fn(|i| match *map {
                ThrustMap::Quadratic { k_t } => k_t * lx[k][i][1],
                ThrustMap::Polynomial { a, b, c } => a + b * lx[k][i][0] + c * lx[k][i][1],
                ThrustMap::PwmPolynomial { .. } => map.thrust_n(sig.pwm[k][i], sig.vbat_v[k], opts.pwm_full),
            });
            let (tx, ty) = crate::models::roll_pitch_torques(&t, opts.arm_length_m);
            let yz = crate::models::yaw_combination(&t);
            let w = sig.body_rate_rad_s[k];
            let wd = sig.ang_accel_rad_s2[k];
            let regs = [[tx, w.y * w.z, 1.0], [ty, w.z * w.x, 1.0], [yz, w.x * w.y, 1.0]];
            for a in 0..3 {
                out[a].x.push(regs[a].to_vec());
                out[a].y.push(wd[a]);
                out[a].group.push(g);
            }
        }
    }
    out
}

const ROT_COLS: [[&str; 3]; 3] =
    [["1/Jxx", "g_x", "b_x"], ["1/Jyy", "g_y", "b_y"], ["kappa/Jzz", "g_z", "b_z"]];

fn params(fit: &LinearFit, names: &[&str], units: &[&'static str]) -> Vec<Param> {
    names
        .iter()
        .zip(units)
        .enumerate()
        .map(|(j, (n, u))| Param::new(*n, u, fit.theta[j], fit.se[j]))
        .collect()
}

/// A derived parameter `f(theta)` with `f` monotone: value and interval mapped, se by the delta
/// method (`|f'| se`).
fn derived(name: &str, unit: &'static str, p: &Param, f: impl Fn(f64) -> f64, df: f64) -> Param {
    let (a, b) = (f(p.ci95.0), f(p.ci95.1));
    let mut q = Param::new(name, unit, f(p.value), (df * p.se).abs());
    q.ci95 = if p.ci95.0 > 0.0 || p.ci95.1 < 0.0 { (a.min(b), a.max(b)) } else { (f64::NAN, f64::NAN) };
    q
}

/// Identifies the model from the usable rows of the training flights (see the module docs).
///
/// # Errors
/// Invalid options, too few rows, a singular fit (each names the equation), or
/// [`SysIdError::MissingSignal`] with [`ThrustTarget::Imu`] on a log without IMU.
pub fn identify(train: &[Signals], opts: &FitOptions) -> Result<Identification, SysIdError> {
    let bad = |field: &'static str, value: String, expected: &'static str| {
        Err(SysIdError::InvalidOption { field, value, expected })
    };
    if !(opts.mass_kg > 0.0 && opts.mass_kg.is_finite()) {
        return bad("mass_kg", opts.mass_kg.to_string(), "a finite number > 0");
    }
    if !(opts.arm_length_m > 0.0 && opts.arm_length_m.is_finite()) {
        return bad("arm_length_m", opts.arm_length_m.to_string(), "a finite number > 0");
    }
    if opts.motor_tau_grid_s.is_empty() || opts.motor_tau_grid_s.iter().any(|t| !(*t >= 0.0 && t.is_finite()))
    {
        return bad(
            "motor_tau_grid_s",
            format!("{:?}", opts.motor_tau_grid_s),
            "a non-empty list of finite values >= 0",
        );
    }
    if opts.motor_orders.is_empty() || opts.motor_orders.iter().any(|o| !(1..=2).contains(o)) {
        return bad("motor_orders", format!("{:?}", opts.motor_orders), "a non-empty list of 1 and 2");
    }
    let rows_total: usize = train.iter().map(Signals::usable_rows).sum();
    if rows_total < 50 {
        return Err(SysIdError::TooFewRows {
            what: "thrust map (usable training rows)".into(),
            rows: rows_total,
            needed: 50,
        });
    }

    // Form selection at zero lag.
    let forms = match opts.form {
        ThrustForm::Auto => vec![ThrustForm::Quadratic, ThrustForm::Polynomial],
        f => vec![f],
    };
    let mut form_cv = vec![];
    for &f in &forms {
        let rows = thrust_rows(train, (0.0, 1), f, opts)?;
        form_cv.push((f, cv_rmse("thrust map", thrust_columns(f), &rows)?));
    }
    let form = form_cv.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map(|x| x.0).expect("one form");

    // Motor lag scan: every order, every time constant.
    let mut scans = vec![];
    for &order in &opts.motor_orders {
        let mut scan = vec![];
        for &tau in &opts.motor_tau_grid_s {
            let rows = thrust_rows(train, (tau, order), form, opts)?;
            let cv_t = cv_rmse("thrust map", thrust_columns(form), &rows)?;
            let fit = solve("thrust map", thrust_columns(form), &rows.x, &rows.y, None)?;
            let map = thrust_map(form, &fit.theta);
            let rot = rotational_rows(train, &map, (tau, order), opts);
            let a = cv_rmse("roll rotation", &ROT_COLS[0], &rot[0])?;
            let b = cv_rmse("pitch rotation", &ROT_COLS[1], &rot[1])?;
            scan.push((tau, cv_t, (a * a + b * b).sqrt()));
        }
        let best = scan.iter().map(|x| x.2).fold(f64::INFINITY, f64::min);
        scans.push((order, best, scan));
    }
    let (order, _, tau_scan) = scans.iter().min_by(|a, b| a.1.total_cmp(&b.1)).cloned().expect("one order");
    let order_cv_rmse = scans.iter().map(|(o, best, _)| (*o, *best)).collect();
    let tau = tau_scan.iter().min_by(|a, b| a.2.total_cmp(&b.2)).map(|x| x.0).expect("one tau");
    let lag = (tau, order);

    // Final fits at the chosen lag.
    let rows = thrust_rows(train, lag, form, opts)?;
    let tfit = solve("thrust map", thrust_columns(form), &rows.x, &rows.y, None)?;
    let thrust_params = match form {
        ThrustForm::Quadratic => params(&tfit, &["k_T", "d_z"], &["N/V^2", "kg/s"]),
        _ => params(&tfit, &["a", "b", "c", "d_z"], &["N", "N/V", "N/V^2", "kg/s"]),
    };
    let map = thrust_map(form, &tfit.theta);
    let drag_z = tfit.theta[tfit.theta.len() - 1];

    // Horizontal drag.
    let (mut hx, mut hy) = (vec![], vec![]);
    for sig in train {
        for k in 0..sig.len() {
            if !sig.usable[k] {
                continue;
            }
            let f = body_target(sig, k, opts.target)?;
            let vb = sig.attitude[k].inverse_transform_vector(&sig.velocity_m_s[k]);
            hx.push(vec![-vb.x]);
            hy.push(opts.mass_kg * f.x);
            hx.push(vec![-vb.y]);
            hy.push(opts.mass_kg * f.y);
        }
    }
    let dfit = solve("horizontal drag", &["d_h"], &hx, &hy, None)?;
    let drag_params = params(&dfit, &["d_h"], &["kg/s"]);

    // Rotation.
    let rot = rotational_rows(train, &map, lag, opts);
    let mut rotational_params = vec![];
    let mut coef = [[0.0; 3]; 3];
    let units: [[&'static str; 3]; 3] =
        [["1/(kg m^2)", "-", "rad/s^2"], ["1/(kg m^2)", "-", "rad/s^2"], ["1/(kg m)", "-", "rad/s^2"]];
    for a in 0..3 {
        let what = ["roll rotation", "pitch rotation", "yaw rotation"][a];
        let fit = solve(what, &ROT_COLS[a], &rot[a].x, &rot[a].y, None)?;
        coef[a] = [fit.theta[0], fit.theta[1], fit.theta[2]];
        rotational_params.extend(params(&fit, &ROT_COLS[a], &units[a]));
    }
    let rotational = RotationalCoefficients {
        gain: Vector3::new(coef[0][0], coef[1][0], coef[2][0]),
        gyro: Vector3::new(coef[0][1], coef[1][1], coef[2][1]),
        bias_rad_s2: Vector3::new(coef[0][2], coef[1][2], coef[2][2]),
    };

    let nom = Nominal::forster_2015();
    let gx = &rotational_params[0];
    let gy = &rotational_params[3];
    let gz = &rotational_params[6];
    let ka = opts.kappa_assumed_m;
    let jzz_f = nom.inertia_kg_m2.z;
    let mut derived_p = vec![
        derived("Jxx", "kg m^2", gx, |g| 1.0 / g, 1.0 / (gx.value * gx.value)),
        derived("Jyy", "kg m^2", gy, |g| 1.0 / g, 1.0 / (gy.value * gy.value)),
        derived("Jzz(kappa fix)", "kg m^2", gz, |g| ka / g, ka / (gz.value * gz.value)),
        derived("kappa(Jzz fix)", "m", gz, |g| g * jzz_f, jzz_f),
    ];
    // Hover x for the quadratic map: x_h = sqrt(m g / (4 k_T)).
    if let ThrustMap::Quadratic { k_t } = map {
        let p = &thrust_params[0];
        let w = opts.mass_kg * GRAVITY_M_S2 / 4.0;
        derived_p.push(derived("x_hover", "V", p, |k| (w / k).sqrt(), 0.5 * (w / k_t).sqrt() / k_t));
    }

    let model = Identified {
        mass_kg: opts.mass_kg,
        thrust: map,
        drag_h_kg_s: dfit.theta[0],
        drag_z_kg_s: drag_z,
        motor_tau_s: tau,
        motor_order: order,
        arm_length_m: opts.arm_length_m,
        rotational,
        pwm_full: opts.pwm_full,
    };
    Ok(Identification {
        model,
        thrust_form: form,
        thrust_params,
        thrust_sigma_n: tfit.sigma,
        thrust_rho: tfit.rho,
        form_cv_rmse_n: form_cv,
        tau_scan,
        order_cv_rmse,
        drag_params,
        rotational_params,
        derived: derived_p,
        rows: rows.y.len(),
    })
}
