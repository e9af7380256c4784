//! The physics-aware hybrid model: the identified physics ([`Identified`]) plus a small neural
//! residual on the linear and angular accelerations (forces and torques divided by the mass and
//! inertia), trained on some flights and judged on others like every [`AccelModel`].
//!
//! ## Model
//!
//! With `R` the attitude (body -> world), `v_b = R^T v` the body velocity, `g_b = R^T e_z` the
//! vertical in the body frame (roll and pitch), `w` the body rates and `T_1..T_4` the identified
//! (lagged) rotor thrusts, the network input is the standardised
//!
//! ```text
//! x = (v_b, g_b, w, T_1, T_2, T_3, T_4)                       (13 inputs, [`INPUT_NAMES`])
//! ```
//!
//! and the model is
//!
//! ```text
//! a     = a_id(s, T) + R r_lin(x)           r = mu_y + sigma_y * N(x; theta)  (6 outputs)
//! w_dot = w_dot_id(s, T) + r_ang(x)
//! ```
//!
//! `N` is a [`pinn_core::Dense`] network; the linear residual is predicted in the body frame
//! (where rotor drag, induced drag and thrust-map errors live), the angular one in the body frame
//! of the angular acceleration. No information beyond [`AccelModel::accel_from_thrusts`]'s state
//! and thrusts is used, so the hybrid runs in [`crate::evaluate`]'s one-step and k-step
//! predictions like the physics.
//!
//! ## Training
//!
//! Targets: at every evaluable row of the training flights (airborne, valid accelerations,
//! saturated rows included, as in the evaluation), `y = (R^T (a_meas - a_id), w_dot_meas -
//! w_dot_id)`. The flights named in [`HybridConfig::validation_flights`] (a split **by flight**
//! inside the training flights) are held out for early stopping; the others are fitted. Inputs are
//! standardised with the means and standard deviations of the fitted rows only, outputs with their
//! means and one scale per group (linear, angular: the RMS of the group's three standard
//! deviations, so that a component that is mostly noise keeps its small weight). Loss:
//! `|e_lin|^2 / s_lin^2 + w_ang |e_ang|^2 / s_ang^2` averaged over the rows (normalised so that
//! the weights average to one), `w_ang` = [`HybridConfig::angular_weight`]; minibatches of [`HybridConfig::batch`] rows in an order
//! shuffled every epoch by a `ChaCha8Rng` (seed [`HybridConfig::seed`], stream 1; the weights are
//! Glorot-initialised from the same seed); any [`fracgrad::Optimizer`] (AdamW with weight decay by
//! default). After every epoch the validation loss is computed; the weights with the lowest one
//! are kept, and training stops after [`HybridConfig::patience`] epochs without improvement.
//! Everything runs on one thread in a fixed order: the same seed gives the same bits.

use fracgrad::{Adam, AdamConfig, AnyOptimizer, Optimizer};
use nalgebra::Vector3;
use pinn_core::{Activation, Dense, DenseConfig};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::SysIdError;
use crate::models::{Accel, AccelModel, Identified, State, filtered_thrusts};
use crate::signals::Signals;

/// Number of network inputs.
pub const INPUTS: usize = 13;
/// Number of network outputs: the body-frame linear residual (m/s^2) then the angular one (rad/s^2).
pub const OUTPUTS: usize = 6;
/// The inputs, in order.
pub const INPUT_NAMES: [&str; INPUTS] =
    ["v_bx", "v_by", "v_bz", "g_bx", "g_by", "g_bz", "w_x", "w_y", "w_z", "T1", "T2", "T3", "T4"];

/// The default validation flights (inside [`crate::TRAIN_FLIGHTS`]): the fast circle and the
/// medium figure eight, the two training flights closest to the fast test flights, so that early
/// stopping judges the network where it must extrapolate.
pub const VALIDATION_FLIGHTS: [&str; 2] = ["B2_circle_fast_rep1", "B3_figure8_medium_rep1"];

/// Largest hidden width (the one-sample prediction runs in a stack buffer).
pub const MAX_WIDTH: usize = 256;
/// Largest number of hidden layers.
pub const MAX_LAYERS: usize = 8;
/// Largest epoch budget.
pub const MAX_EPOCHS: usize = 100_000;
/// Largest minibatch.
pub const MAX_BATCH: usize = 65_536;
/// Largest training work, epochs x fitted rows x parameters (about an hour on one core).
pub const MAX_WORK: f64 = 2e12;

/// Options of [`train_hybrid`].
#[derive(Debug, Clone, PartialEq)]
pub struct HybridConfig {
    /// Hidden layer widths (default `[32, 32]`), each in `1..=MAX_WIDTH`, at most
    /// [`MAX_LAYERS`] layers (empty: an affine residual).
    pub hidden: Vec<usize>,
    /// Hidden activation (default tanh).
    pub activation: Activation,
    /// The optimizer (default AdamW, learning rate 1e-3, decoupled weight decay 1e-4).
    pub optimizer: AnyOptimizer,
    /// Minibatch rows (default 256), in `1..=MAX_BATCH`.
    pub batch: usize,
    /// Epoch budget (default 300), in `1..=MAX_EPOCHS`.
    pub max_epochs: usize,
    /// Epochs without a lower validation loss before stopping (default 30), >= 1.
    pub patience: usize,
    /// Training flights held out for early stopping (default [`VALIDATION_FLIGHTS`]); each must
    /// be one of the flights given to [`train_hybrid`]. Empty: no early stopping, the last
    /// weights are kept.
    pub validation_flights: Vec<String>,
    /// Seed of the initial weights and of the minibatch order (default 0).
    pub seed: u64,
    /// Weight of the angular outputs in the loss, relative to the linear ones (default 1), a
    /// finite number >= 0.
    pub angular_weight: f64,
}

impl Default for HybridConfig {
    fn default() -> Self {
        let adamw = AdamConfig { lr: 1e-3, weight_decay: 1e-4, decoupled: true, ..AdamConfig::default() };
        HybridConfig {
            hidden: vec![32, 32],
            activation: Activation::Tanh,
            optimizer: AnyOptimizer::Adam(Adam::new(adamw).expect("valid AdamW defaults")),
            batch: 256,
            max_epochs: 300,
            patience: 30,
            validation_flights: VALIDATION_FLIGHTS.iter().map(|s| s.to_string()).collect(),
            seed: 0,
            angular_weight: 1.0,
        }
    }
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HybridStop {
    /// [`HybridConfig::patience`] epochs without a lower validation loss.
    Patience,
    /// The epoch budget was spent.
    MaxEpochs,
}

/// The losses of one epoch (standardised units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochLoss {
    /// Mean minibatch loss over the epoch.
    pub train: f64,
    /// Validation loss after the epoch (NaN without validation flights).
    pub validation: f64,
}

/// One-step RMSE (vector norms, like [`crate::Metrics`]) on a set of rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmse {
    /// Linear acceleration, m/s^2.
    pub lin_m_s2: f64,
    /// Angular acceleration, rad/s^2.
    pub ang_rad_s2: f64,
}

/// What [`train_hybrid`] reports besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridReport {
    /// Rows fitted.
    pub fit_rows: usize,
    /// Rows of the validation flights.
    pub validation_rows: usize,
    /// Epochs run.
    pub epochs: usize,
    /// The epoch (1-based) of the kept weights.
    pub best_epoch: usize,
    /// Why training ended.
    pub stop: HybridStop,
    /// Losses per epoch.
    pub history: Vec<EpochLoss>,
    /// The identified physics alone on the validation rows.
    pub validation_physics: Rmse,
    /// The hybrid on the validation rows.
    pub validation_hybrid: Rmse,
    /// Parameters of the network.
    pub params: usize,
}

/// The hybrid model: [`Identified`] plus the network residual (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Hybrid {
    name: String,
    base: Identified,
    net: Dense,
    params: Vec<f64>,
    x_mean: [f64; INPUTS],
    x_scale: [f64; INPUTS],
    y_mean: [f64; OUTPUTS],
    y_scale: [f64; OUTPUTS],
}

/// The raw network inputs at a state with the given rotor thrusts.
pub fn features(state: &State, thrusts_n: &[f64; 4]) -> [f64; INPUTS] {
    let q = &state.attitude;
    let vb = q.inverse_transform_vector(&state.velocity_m_s);
    let gb = q.inverse_transform_vector(&Vector3::z());
    let w = state.body_rate_rad_s;
    let t = thrusts_n;
    [vb.x, vb.y, vb.z, gb.x, gb.y, gb.z, w.x, w.y, w.z, t[0], t[1], t[2], t[3]]
}

impl Hybrid {
    /// The physics part.
    pub fn base(&self) -> &Identified {
        &self.base
    }

    /// The network.
    pub fn network(&self) -> &Dense {
        &self.net
    }

    /// The network's weights.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// Renames the model (for tables of several hybrids).
    pub fn with_name(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    /// The residual in physical units: body-frame linear acceleration (m/s^2) then angular
    /// acceleration (rad/s^2).
    pub fn residual(&self, state: &State, thrusts_n: &[f64; 4]) -> [f64; OUTPUTS] {
        let raw = features(state, thrusts_n);
        let x: [f64; INPUTS] = std::array::from_fn(|i| (raw[i] - self.x_mean[i]) / self.x_scale[i]);
        let mut y = [0.0; OUTPUTS];
        let mut scratch = [0.0; 2 * MAX_WIDTH];
        self.net.forward_one(&self.params, &x, &mut y, &mut scratch);
        std::array::from_fn(|k| self.y_mean[k] + self.y_scale[k] * y[k])
    }
}

impl AccelModel for Hybrid {
    fn name(&self) -> &str {
        &self.name
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        self.base.rotor_thrusts_n(pwm, vbat_v)
    }
    fn motor_time_constant_s(&self) -> f64 {
        self.base.motor_time_constant_s()
    }
    fn motor_order(&self) -> usize {
        self.base.motor_order()
    }
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        let a = self.base.accel_from_thrusts(state, thrusts_n);
        let r = self.residual(state, thrusts_n);
        Accel {
            linear_world_m_s2: a.linear_world_m_s2 + state.attitude * Vector3::new(r[0], r[1], r[2]),
            angular_body_rad_s2: a.angular_body_rad_s2 + Vector3::new(r[3], r[4], r[5]),
        }
    }
}

/// Rows of the training set: raw inputs and residual targets, flat (row-major).
#[derive(Default)]
struct Rows {
    x: Vec<f64>,
    y: Vec<f64>,
}

impl Rows {
    fn len(&self) -> usize {
        self.y.len() / OUTPUTS
    }

    fn push_flight(&mut self, base: &Identified, sig: &Signals) {
        let thrusts = filtered_thrusts(base, &sig.pwm, &sig.vbat_v, sig.dt_s);
        for k in 0..sig.len() {
            if !sig.evaluable[k] {
                continue;
            }
            let s = State {
                position_m: sig.position_m[k],
                velocity_m_s: sig.velocity_m_s[k],
                attitude: sig.attitude[k],
                body_rate_rad_s: sig.body_rate_rad_s[k],
            };
            let a = base.accel_from_thrusts(&s, &thrusts[k]);
            let rl = s.attitude.inverse_transform_vector(&(sig.accel_world_m_s2[k] - a.linear_world_m_s2));
            let ra = sig.ang_accel_rad_s2[k] - a.angular_body_rad_s2;
            self.x.extend_from_slice(&features(&s, &thrusts[k]));
            self.y.extend_from_slice(&[rl.x, rl.y, rl.z, ra.x, ra.y, ra.z]);
        }
    }
}

/// Means and scales (standard deviations; 1 for a constant column) of the columns of a flat
/// row-major matrix, summed in row order.
fn standardisation<const D: usize>(v: &[f64]) -> ([f64; D], [f64; D]) {
    let n = (v.len() / D).max(1) as f64;
    let mut mean = [0.0; D];
    for row in v.chunks_exact(D) {
        for (m, x) in mean.iter_mut().zip(row) {
            *m += x;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = [0.0; D];
    for row in v.chunks_exact(D) {
        for ((s, x), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (x - m) * (x - m);
        }
    }
    let scale = std::array::from_fn(|i| {
        let sd = (var[i] / n).sqrt();
        if sd > 1e-9 * (1.0 + mean[i].abs()) { sd } else { 1.0 }
    });
    (mean, scale)
}

pub(crate) fn invalid(
    field: &'static str,
    value: impl std::fmt::Display,
    expected: &'static str,
) -> SysIdError {
    SysIdError::InvalidOption { field, value: value.to_string(), expected }
}

/// The training options every learned model of the crate has: the errors found (all of them).
pub(crate) fn check_training(
    hidden: &[usize],
    batch: usize,
    max_epochs: usize,
    patience: usize,
    validation_flights: &[String],
    names: &[&str],
) -> Vec<SysIdError> {
    let mut errs = vec![];
    if hidden.len() > MAX_LAYERS {
        errs.push(invalid("hidden", format!("{hidden:?}"), "at most 8 hidden layers"));
    }
    if hidden.iter().any(|&w| w == 0 || w > MAX_WIDTH) {
        errs.push(invalid("hidden", format!("{hidden:?}"), "widths in 1..=256"));
    }
    if !(1..=MAX_BATCH).contains(&batch) {
        errs.push(invalid("batch", batch, "an integer in 1..=65536"));
    }
    if !(1..=MAX_EPOCHS).contains(&max_epochs) {
        errs.push(invalid("max_epochs", max_epochs, "an integer in 1..=100000"));
    }
    if patience == 0 {
        errs.push(invalid("patience", patience, "an integer >= 1"));
    }
    for v in validation_flights {
        if !names.contains(&v.as_str()) {
            errs.push(invalid("validation_flights", v, "the name of one of the training flights"));
        }
    }
    errs
}

impl HybridConfig {
    /// Checks every option for training on the flights named `flights`, before any work.
    ///
    /// # Errors
    /// As [`train_hybrid`]'s option errors.
    pub fn check(&self, flights: &[&str]) -> Result<(), SysIdError> {
        let mut errs = check_config(self, flights);
        match errs.len() {
            0 => Ok(()),
            1 => Err(errs.pop().expect("one")),
            _ => Err(SysIdError::InvalidOptions(errs)),
        }
    }
}

/// Checks every option and returns the errors found (all of them).
fn check_config(cfg: &HybridConfig, names: &[&str]) -> Vec<SysIdError> {
    let mut errs =
        check_training(&cfg.hidden, cfg.batch, cfg.max_epochs, cfg.patience, &cfg.validation_flights, names);
    if !(cfg.angular_weight.is_finite() && cfg.angular_weight >= 0.0) {
        errs.push(invalid("angular_weight", cfg.angular_weight, "a finite number >= 0"));
    }
    errs
}

/// Trains the residual network of a hybrid on `train` (flights, each with its name) around the
/// identified model `base` (see the module docs).
///
/// # Errors
/// Every invalid option ([`SysIdError::InvalidOption`], or [`SysIdError::InvalidOptions`] when
/// several are), too few rows to fit or validate ([`SysIdError::TooFewRows`]), a training whose
/// work exceeds [`MAX_WORK`] ([`SysIdError::InvalidOption`] on `max_epochs`), or a non-finite
/// gradient ([`SysIdError::Diverged`]).
pub fn train_hybrid(
    base: &Identified,
    train: &[Signals],
    cfg: &HybridConfig,
) -> Result<(Hybrid, HybridReport), SysIdError> {
    let names: Vec<&str> = train.iter().map(|s| s.name.as_str()).collect();
    cfg.check(&names)?;
    let net = Dense::new(DenseConfig {
        inputs: INPUTS,
        hidden: cfg.hidden.clone(),
        outputs: OUTPUTS,
        activation: cfg.activation,
    })?;

    let (mut fit, mut val) = (Rows::default(), Rows::default());
    for sig in train {
        let rows = if cfg.validation_flights.contains(&sig.name) { &mut val } else { &mut fit };
        rows.push_flight(base, sig);
    }
    let (n_fit, n_val) = (fit.len(), val.len());
    if n_fit < 10 {
        return Err(SysIdError::TooFewRows {
            what: "hybrid training (fitted flights)".into(),
            rows: n_fit,
            needed: 10,
        });
    }
    if !cfg.validation_flights.is_empty() && n_val == 0 {
        return Err(SysIdError::TooFewRows { what: "hybrid validation flights".into(), rows: 0, needed: 1 });
    }
    let work = cfg.max_epochs as f64 * n_fit as f64 * net.n_params() as f64;
    if work > MAX_WORK {
        return Err(invalid(
            "max_epochs",
            cfg.max_epochs,
            "a budget with epochs x fitted rows x parameters <= 2e12 (fewer epochs or a smaller network)",
        ));
    }

    let (x_mean, x_scale) = standardisation::<INPUTS>(&fit.x);
    let (y_mean, y_sd) = standardisation::<OUTPUTS>(&fit.y);
    // One scale per group (the RMS of its three standard deviations), so that the loss of each
    // group is its squared error norm, the quantity the evaluation pools, and a component that is
    // only noise is not blown up to unit variance.
    let group = |g: &[f64]| (g.iter().map(|s| s * s).sum::<f64>() / 3.0).sqrt();
    let (s_lin, s_ang) = (group(&y_sd[..3]), group(&y_sd[3..]));
    let y_scale: [f64; OUTPUTS] = std::array::from_fn(|k| if k < 3 { s_lin } else { s_ang });
    let standardise = |rows: &mut Rows| {
        for r in rows.x.chunks_exact_mut(INPUTS) {
            for i in 0..INPUTS {
                r[i] = (r[i] - x_mean[i]) / x_scale[i];
            }
        }
        for r in rows.y.chunks_exact_mut(OUTPUTS) {
            for k in 0..OUTPUTS {
                r[k] = (r[k] - y_mean[k]) / y_scale[k];
            }
        }
    };
    standardise(&mut fit);
    standardise(&mut val);
    // Loss weights, normalised to a mean of 1 over the outputs.
    let aw = cfg.angular_weight;
    let wsum = 3.0 + 3.0 * aw;
    let weight: [f64; OUTPUTS] = std::array::from_fn(|k| if k < 3 { 6.0 / wsum } else { 6.0 * aw / wsum });

    let mut params: Vec<f64> = net.init(cfg.seed);
    let mut best = params.clone();
    let mut grad = vec![0.0; net.n_params()];
    let opt = &cfg.optimizer;
    let mut state = <AnyOptimizer as Optimizer<f64>>::init(opt, params.len());
    let lr = <AnyOptimizer as Optimizer<f64>>::learning_rate(opt);
    let batch = cfg.batch.min(n_fit);
    let mut ws = net.workspace::<f64>(batch);
    let mut vws = net.workspace::<f64>(n_val.clamp(1, 4096));
    let mut dy = vec![0.0; OUTPUTS * batch];
    let mut order: Vec<usize> = (0..n_fit).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(1);

    let mut history = Vec::with_capacity(cfg.max_epochs);
    let (mut best_loss, mut best_epoch, mut since) = (f64::INFINITY, 0usize, 0usize);
    let mut stop = HybridStop::MaxEpochs;
    let mut step = 0usize;
    for epoch in 1..=cfg.max_epochs {
        // Fisher-Yates, written out so that the order depends on the seed alone.
        for i in (1..n_fit).rev() {
            let j = rng.random_range(0..=i);
            order.swap(i, j);
        }
        let mut sum = 0.0;
        for chunk in order.chunks(batch) {
            let rows = chunk.len();
            ws.set_rows(rows);
            for (dst, &r) in ws.inputs_mut().chunks_exact_mut(INPUTS).zip(chunk) {
                dst.copy_from_slice(&fit.x[r * INPUTS..(r + 1) * INPUTS]);
            }
            net.forward(&params, &mut ws);
            let scale = 1.0 / (rows * OUTPUTS) as f64;
            let mut loss = 0.0;
            for ((d, out), &r) in
                dy.chunks_exact_mut(OUTPUTS).zip(ws.outputs().chunks_exact(OUTPUTS)).zip(chunk)
            {
                let y = &fit.y[r * OUTPUTS..(r + 1) * OUTPUTS];
                for k in 0..OUTPUTS {
                    let e = out[k] - y[k];
                    loss += weight[k] * e * e * scale;
                    d[k] = 2.0 * weight[k] * e * scale;
                }
            }
            sum += loss * rows as f64;
            net.backward(&params, &mut ws, &dy[..OUTPUTS * rows], &mut grad);
            opt.step(lr, &mut params, &grad, &mut state).map_err(|mut d| {
                d.step = step;
                SysIdError::Diverged(d)
            })?;
            step += 1;
        }
        let train_loss = sum / n_fit as f64;
        let val_loss = if n_val > 0 { loss_on(&net, &params, &val, &weight, &mut vws) } else { f64::NAN };
        history.push(EpochLoss { train: train_loss, validation: val_loss });
        if n_val == 0 {
            best.copy_from_slice(&params);
            best_epoch = epoch;
            continue;
        }
        if val_loss < best_loss {
            best_loss = val_loss;
            best_epoch = epoch;
            best.copy_from_slice(&params);
            since = 0;
        } else {
            since += 1;
            if since >= cfg.patience {
                stop = HybridStop::Patience;
                break;
            }
        }
    }

    let hybrid = Hybrid {
        name: "hybrid".to_string(),
        base: base.clone(),
        net,
        params: best,
        x_mean,
        x_scale,
        y_mean,
        y_scale,
    };
    let (validation_physics, validation_hybrid) = validation_rmse(&hybrid, &val, &mut vws);
    let report = HybridReport {
        fit_rows: n_fit,
        validation_rows: n_val,
        epochs: history.len(),
        best_epoch,
        stop,
        history,
        validation_physics,
        validation_hybrid,
        params: hybrid.net.n_params(),
    };
    Ok((hybrid, report))
}

/// The weighted loss of standardised rows, in chunks of the workspace's capacity.
fn loss_on(
    net: &Dense,
    params: &[f64],
    rows: &Rows,
    weight: &[f64; OUTPUTS],
    ws: &mut pinn_core::DenseWorkspace<f64>,
) -> f64 {
    let n = rows.len();
    let cap = ws.capacity();
    let mut sum = 0.0;
    for start in (0..n).step_by(cap) {
        let m = cap.min(n - start);
        ws.set_rows(m);
        ws.inputs_mut().copy_from_slice(&rows.x[start * INPUTS..(start + m) * INPUTS]);
        net.forward(params, ws);
        for (out, y) in
            ws.outputs().chunks_exact(OUTPUTS).zip(rows.y[start * OUTPUTS..].chunks_exact(OUTPUTS))
        {
            for k in 0..OUTPUTS {
                let e = out[k] - y[k];
                sum += weight[k] * e * e;
            }
        }
    }
    sum / (n * OUTPUTS) as f64
}

/// One-step RMSE of the physics and of the hybrid on standardised validation rows, in physical
/// units (the linear norm is the same in the body and the world frame).
fn validation_rmse(h: &Hybrid, rows: &Rows, ws: &mut pinn_core::DenseWorkspace<f64>) -> (Rmse, Rmse) {
    let n = rows.len();
    if n == 0 {
        let nan = Rmse { lin_m_s2: f64::NAN, ang_rad_s2: f64::NAN };
        return (nan, nan);
    }
    let cap = ws.capacity();
    let (mut pl, mut pa, mut hl, mut ha) = (0.0, 0.0, 0.0, 0.0);
    for start in (0..n).step_by(cap) {
        let m = cap.min(n - start);
        ws.set_rows(m);
        ws.inputs_mut().copy_from_slice(&rows.x[start * INPUTS..(start + m) * INPUTS]);
        h.net.forward(&h.params, ws);
        for (out, y) in
            ws.outputs().chunks_exact(OUTPUTS).zip(rows.y[start * OUTPUTS..].chunks_exact(OUTPUTS))
        {
            for k in 0..OUTPUTS {
                let target = h.y_mean[k] + h.y_scale[k] * y[k];
                let err = h.y_scale[k] * (y[k] - out[k]);
                if k < 3 {
                    pl += target * target;
                    hl += err * err;
                } else {
                    pa += target * target;
                    ha += err * err;
                }
            }
        }
    }
    let r = |s: f64| (s / n as f64).sqrt();
    (Rmse { lin_m_s2: r(pl), ang_rad_s2: r(pa) }, Rmse { lin_m_s2: r(hl), ang_rad_s2: r(ha) })
}
