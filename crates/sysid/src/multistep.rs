//! Learned rotational models trained on the protocol's own loss: open-loop rollouts of 0.5 s,
//! backpropagated through every step.
//!
//! The protocol ([`crate::protocol`]) shows the rotation to be the crux: with the attitude
//! replayed from the measurement the identified translation predicts the velocity at 0.22 of
//! naive, with the attitude predicted by the output-error rotation at 0.53. Here a network learns
//! the angular acceleration where the output-error model ([`OutputError`]) leaves off, trained on
//! what the protocol scores (the body rate and the rotation over 50 open-loop steps), not on
//! one-step targets. The translation stays the identified one (thrust map, drag, motor lag).
//!
//! ## Model
//!
//! At rollout row `r` with the predicted body rate `w`, the network input is the standardised
//!
//! ```text
//! x = (w, u(r), u(r - 1), ..., u(r - H + 1), T(r))        3 + 3 H + 1 values
//! ```
//!
//! with `u` the three torque combinations of the identified (lagged) rotor thrusts (roll and pitch
//! torque, N m, and the yaw combination `-T1 + T2 - T3 + T4`, N; [`crate::output_error`]), `H`
//! commands of history ([`MultiStepConfig::history_steps`]: the motor and command dynamics the
//! data show, 30-40 ms of delay) and `T` the collective thrust. Only logged commands enter besides
//! the rolled-out rate, so the model is what the protocol allows. The angular acceleration is
//!
//! ```text
//! hybrid-ms          w_dot = w_dot_oe(w, u) + S N(x; theta)
//! network-ms         w_dot = S N(x; theta)
//! physics-loss-ms    w_dot = S N(x; theta),   the loss adds  mu |S N(x) - w_dot_oe(w, u)|^2 / s_f^2
//! ```
//!
//! `S` = [`OUTPUT_SCALE`]; the last layer starts at zero, so `hybrid-ms` starts as the output-error
//! model and the two others as `physics-zero-rate`. The third is the paper's idea on real data:
//! the physics (here the identified output-error physics, the only rotational physics these logs
//! identify) as a soft term of the loss instead of a part of the model; `mu` =
//! [`MultiStepConfig::physics_weight`], `s_f^2` the mean square of the physics' angular
//! acceleration on the fitted rows.
//!
//! ## Loss and gradient
//!
//! The protocol's step: `w_(j+1) = w_j + dt w_dot_j`, the attitude turned by `w_(j+1) dt`. Over a
//! window from a measured start `k` (the protocol's start points of the training flights, every
//! [`MultiStepConfig::stride`]-th), with `phi_j = dt (w_1 + ... + w_j)` the rotation the predicted
//! rates integrate to and `phi_meas_j = Log(q_k^-1 q_(k+j))` the measured one (body frame of `k`;
//! equal to the geodesic error for small angles):
//!
//! ```text
//! L = mean over windows and j = 1..50 of ( |w_j - w_meas|^2 / s_w^2 + rho |phi_j - phi_meas_j|^2 / s_phi^2 ) / (1 + rho)
//! ```
//!
//! with `s_w^2`, `s_phi^2` naive's mean squares on the fitted windows (so naive scores 1) and
//! `rho` = [`MultiStepConfig::rotation_weight`]. The gradient is exact: the adjoint of `w` runs
//! back through the 50 steps, through the output-error damping and through the network's input
//! ([`Dense::backward_with_input`]); `crates/sysid/tests/multistep.rs` checks it against central
//! differences.
//!
//! ## Training
//!
//! Minibatches of [`MultiStepConfig::batch`] windows in an order shuffled every epoch by a
//! `ChaCha8Rng` (seed [`MultiStepConfig::seed`], stream 1; Glorot weights from the same seed),
//! any [`fracgrad::Optimizer`] (Adam by default); after every epoch the loss on the windows of the
//! validation flights (split by flight inside the training flights, [`crate::VALIDATION_FLIGHTS`])
//! decides early stopping, and the weights with the lowest validation loss are kept. One thread,
//! a fixed order: the same seed gives the same bits.

use fracgrad::{Adam, AdamConfig, AnyOptimizer, Optimizer};
use nalgebra::Vector3;
use pinn_core::{Activation, Dense, DenseConfig, DenseWorkspace};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::SysIdError;
use crate::hybrid::{EpochLoss, HybridStop, MAX_WIDTH, VALIDATION_FLIGHTS, check_training, invalid};
use crate::models::{Accel, AccelModel, State, filtered_thrusts, roll_pitch_torques, yaw_combination};
use crate::output_error::OutputError;
use crate::protocol::{STEPS, start_points};
use crate::signals::Signals;

/// The network's output scale `S`, rad/s^2.
pub const OUTPUT_SCALE: f64 = 10.0;
/// Longest command history, steps.
pub const MAX_HISTORY: usize = 32;
/// Largest training work, epochs x fitted windows x steps x parameters (about an hour on one core).
pub const MAX_WORK: f64 = 1e12;

/// Which learned model (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The output-error physics plus the network (`hybrid-ms`).
    Hybrid,
    /// The network alone (`network-ms`).
    Network,
    /// The network alone, the physics as a loss term (`physics-loss-ms`).
    PhysicsLoss,
}

impl Variant {
    /// Every variant.
    pub const ALL: [Variant; 3] = [Variant::Hybrid, Variant::Network, Variant::PhysicsLoss];

    /// The protocol row's name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Hybrid => "hybrid-ms",
            Variant::Network => "network-ms",
            Variant::PhysicsLoss => "physics-loss-ms",
        }
    }

    fn has_base(self) -> bool {
        self == Variant::Hybrid
    }
}

/// Options of [`train_multistep`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStepConfig {
    /// The model.
    pub variant: Variant,
    /// Hidden layer widths (default `[32, 32]`), each in `1..=256`, at most 8 layers.
    pub hidden: Vec<usize>,
    /// Hidden activation (default tanh).
    pub activation: Activation,
    /// The optimizer (default Adam, learning rate 1e-3).
    pub optimizer: AnyOptimizer,
    /// Windows per minibatch (default 64), in `1..=65536`.
    pub batch: usize,
    /// Epoch budget (default 40), in `1..=100000`.
    pub max_epochs: usize,
    /// Epochs without a lower validation loss before stopping (default 6), >= 1.
    pub patience: usize,
    /// Training flights held out for early stopping (default [`VALIDATION_FLIGHTS`]); each must
    /// be one of the flights given. Empty: no early stopping, the last weights are kept.
    pub validation_flights: Vec<String>,
    /// Seed of the initial weights and of the window order (default 0).
    pub seed: u64,
    /// Commands of history in the input, `H` (default 8: 80 ms), in `1..=32`.
    pub history_steps: usize,
    /// Every `stride`-th start point of a flight is a window (default 4), >= 1.
    pub stride: usize,
    /// Weight `rho` of the rotation term against the body-rate term (default 1), finite, >= 0.
    pub rotation_weight: f64,
    /// Weight `mu` of the physics term of `physics-loss-ms` (default 0.1; ignored by the other
    /// variants), finite, >= 0.
    pub physics_weight: f64,
}

impl Default for MultiStepConfig {
    fn default() -> Self {
        let adam = AdamConfig { lr: 1e-3, ..AdamConfig::default() };
        MultiStepConfig {
            variant: Variant::Hybrid,
            hidden: vec![32, 32],
            activation: Activation::Tanh,
            optimizer: AnyOptimizer::Adam(Adam::new(adam).expect("valid Adam defaults")),
            batch: 64,
            max_epochs: 40,
            patience: 6,
            validation_flights: VALIDATION_FLIGHTS.iter().map(|s| s.to_string()).collect(),
            seed: 0,
            history_steps: 8,
            stride: 4,
            rotation_weight: 1.0,
            physics_weight: 0.1,
        }
    }
}

/// What [`train_multistep`] reports besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStepReport {
    /// Windows fitted.
    pub fit_windows: usize,
    /// Windows of the validation flights.
    pub validation_windows: usize,
    /// Epochs run.
    pub epochs: usize,
    /// The epoch (1-based) of the kept weights (0: the initial weights were best).
    pub best_epoch: usize,
    /// Why training ended.
    pub stop: HybridStop,
    /// Losses per epoch (the data loss; naive scores 1).
    pub history: Vec<EpochLoss>,
    /// The loss of the initial model on the validation windows.
    pub validation_initial: f64,
    /// The loss of the kept weights on the validation windows.
    pub validation_best: f64,
    /// Parameters of the network.
    pub params: usize,
}

/// A learned rotational model on the identified translation (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStep {
    // Crate-visible for the model file (crate::plant), which writes and reads every field.
    pub(crate) name: String,
    pub(crate) variant: Variant,
    pub(crate) base: OutputError,
    pub(crate) net: Dense,
    pub(crate) params: Vec<f64>,
    pub(crate) history: usize,
    pub(crate) x_mean: Vec<f64>,
    pub(crate) x_scale: Vec<f64>,
}

/// The three torque combinations of the rotor thrusts: roll and pitch torque (N m), yaw (N).
fn torques(thrusts_n: &[f64; 4], arm_length_m: f64) -> [f64; 3] {
    let (tx, ty) = roll_pitch_torques(thrusts_n, arm_length_m);
    [tx, ty, yaw_combination(thrusts_n)]
}

/// The command part of the input at row `r` (every input but the rate), from the torque
/// combinations `u` and collective thrusts `t` of a flight; rows before 0 read row 0.
fn command_features(u: impl Fn(usize) -> [f64; 3], t: f64, r: usize, history: usize, out: &mut [f64]) {
    for d in 0..history {
        out[3 * d..3 * d + 3].copy_from_slice(&u(r.saturating_sub(d)));
    }
    out[3 * history] = t;
}

/// The output-error angular acceleration at row `r` with rate `w` (the delays read earlier rows
/// of the torque combinations `u`).
fn oe_angular(oe: &OutputError, u: impl Fn(usize) -> [f64; 3], r: usize, w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| {
        let a = &oe.axes[i];
        a.gain * u(r.saturating_sub(a.delay_steps))[i] - a.damping_1_s * w[i] + a.bias_rad_s2
    })
}

impl MultiStep {
    /// The model with other weights (the same architecture and standardisation): what the
    /// gradient check perturbs.
    ///
    /// # Panics
    /// If `params` has the wrong length.
    pub fn with_params(mut self, params: Vec<f64>) -> Self {
        assert_eq!(params.len(), self.net.n_params(), "parameter vector of the wrong length");
        self.params = params;
        self
    }

    /// The network's weights.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// The physics it is built on.
    pub fn base(&self) -> &OutputError {
        &self.base
    }

    /// Renames the model (for tables of several seeds).
    pub fn with_name(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    fn inputs(&self) -> usize {
        3 + 3 * self.history + 1
    }

    /// The angular acceleration at row `r` of a flight whose (lagged) rotor thrusts are
    /// `thrusts`.
    fn angular(&self, thrusts: &[[f64; 4]], r: usize, w: &Vector3<f64>) -> Vector3<f64> {
        let l = self.base.base.arm_length_m;
        let u = |row: usize| torques(&thrusts[row], l);
        let n = self.inputs();
        let mut x = [0.0; 3 + 3 * MAX_HISTORY + 1];
        x[..3].copy_from_slice(w.as_slice());
        command_features(u, thrusts[r].iter().sum(), r, self.history, &mut x[3..n]);
        for i in 0..n {
            x[i] = (x[i] - self.x_mean[i]) / self.x_scale[i];
        }
        let mut y = [0.0; 3];
        let mut scratch = [0.0; 2 * MAX_WIDTH];
        self.net.forward_one(&self.params, &x[..n], &mut y, &mut scratch);
        let net = Vector3::from(y) * OUTPUT_SCALE;
        if self.variant.has_base() { oe_angular(&self.base, u, r, w) + net } else { net }
    }
}

impl AccelModel for MultiStep {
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
    /// Without the thrust history, the given thrusts held over the whole history.
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        self.accel_at(state, std::slice::from_ref(thrusts_n), 0)
    }
    fn accel_at(&self, state: &State, thrusts: &[[f64; 4]], row: usize) -> Accel {
        let lin = self.base.base.accel_from_thrusts(state, &thrusts[row]).linear_world_m_s2;
        Accel {
            linear_world_m_s2: lin,
            angular_body_rad_s2: self.angular(thrusts, row, &state.body_rate_rad_s),
        }
    }
}

/// One flight's signals as the training reads them.
struct Flight {
    u: Vec<[f64; 3]>,
    t: Vec<f64>,
    w: Vec<Vector3<f64>>,
    starts: Vec<usize>,
    /// `phi_meas` of every window: `STEPS` rotation vectors per start, in the order of `starts`.
    phi: Vec<Vector3<f64>>,
    dt: f64,
}

impl Flight {
    fn new(oe: &OutputError, sig: &Signals, history: usize, stride: usize) -> Self {
        let thrusts = filtered_thrusts(oe, &sig.pwm, &sig.vbat_v, sig.dt_s);
        let l = oe.base.arm_length_m;
        let lag = history.max(oe.axes.iter().map(|a| a.delay_steps).max().unwrap_or(0));
        let starts: Vec<usize> =
            start_points(sig).into_iter().filter(|&k| k >= lag).step_by(stride.max(1)).collect();
        let mut phi = Vec::with_capacity(starts.len() * STEPS);
        for &k in &starts {
            let q0 = sig.attitude[k].inverse();
            phi.extend((1..=STEPS).map(|j| (q0 * sig.attitude[k + j]).scaled_axis()));
        }
        Flight {
            u: thrusts.iter().map(|t| torques(t, l)).collect(),
            t: thrusts.iter().map(|t| t.iter().sum()).collect(),
            w: sig.body_rate_rad_s.clone(),
            starts,
            phi,
            dt: sig.dt_s,
        }
    }
}

/// A window: flight, index of the start in the flight's `starts`.
#[derive(Clone, Copy)]
struct Window {
    flight: usize,
    index: usize,
}

/// Everything fixed during training: the data, the scales, the standardisation.
struct Problem<'a> {
    oe: &'a OutputError,
    variant: Variant,
    net: &'a Dense,
    history: usize,
    flights: Vec<Flight>,
    x_mean: Vec<f64>,
    x_scale: Vec<f64>,
    /// `1 / s_w^2`, `1 / s_phi^2`, `1 / s_f^2`.
    inv_sw2: f64,
    inv_sphi2: f64,
    inv_sf2: f64,
    rho: f64,
    mu: f64,
}

/// Buffers of one minibatch: one network workspace per step, the rolled-out rates.
struct Tape {
    ws: Vec<DenseWorkspace<f64>>,
    /// `w[j][b]`, j = 0..=STEPS.
    w: Vec<Vec<Vector3<f64>>>,
    /// `phi[j][b]` = `phi_(j+1)`, j = 0..STEPS.
    phi: Vec<Vec<Vector3<f64>>>,
    /// The physics term's error `S N - w_dot_oe` per step and window (physics-loss only).
    ephys: Vec<Vec<Vector3<f64>>>,
    dy: Vec<f64>,
    dx: Vec<f64>,
    grad: Vec<f64>,
}

impl Problem<'_> {
    fn inputs(&self) -> usize {
        3 + 3 * self.history + 1
    }

    fn tape(&self, capacity: usize) -> Tape {
        Tape {
            ws: (0..STEPS).map(|_| self.net.workspace(capacity)).collect(),
            w: vec![vec![Vector3::zeros(); capacity]; STEPS + 1],
            phi: vec![vec![Vector3::zeros(); capacity]; STEPS],
            ephys: vec![vec![Vector3::zeros(); capacity]; STEPS],
            dy: vec![0.0; 3 * capacity],
            dx: vec![0.0; self.inputs() * capacity],
            grad: vec![0.0; self.net.n_params()],
        }
    }

    /// Rolls the windows out and returns `(data loss, physics loss)` summed over windows and
    /// steps (divide by `windows x STEPS`); with `grad`, adds the gradient of their mean (the
    /// data loss plus `mu` times the physics loss) to it.
    fn run(
        &self,
        params: &[f64],
        windows: &[Window],
        tape: &mut Tape,
        grad: Option<&mut [f64]>,
    ) -> (f64, f64) {
        let n_in = self.inputs();
        let nb = windows.len();
        for (b, win) in windows.iter().enumerate() {
            let f = &self.flights[win.flight];
            tape.w[0][b] = f.w[f.starts[win.index]];
        }
        let physics = self.variant == Variant::PhysicsLoss;
        let (mut data, mut phys) = (0.0, 0.0);
        for j in 0..STEPS {
            let ws = &mut tape.ws[j];
            ws.set_rows(nb);
            for (b, (win, x)) in windows.iter().zip(ws.inputs_mut().chunks_exact_mut(n_in)).enumerate() {
                let f = &self.flights[win.flight];
                let r = f.starts[win.index] + j;
                x[..3].copy_from_slice(tape.w[j][b].as_slice());
                command_features(|row| f.u[row], f.t[r], r, self.history, &mut x[3..]);
                for i in 0..n_in {
                    x[i] = (x[i] - self.x_mean[i]) / self.x_scale[i];
                }
            }
            self.net.forward(params, ws);
            for (b, win) in windows.iter().enumerate() {
                let f = &self.flights[win.flight];
                let (k, r) = (f.starts[win.index], f.starts[win.index] + j);
                let y = &ws.outputs()[3 * b..3 * b + 3];
                let net = Vector3::new(y[0], y[1], y[2]) * OUTPUT_SCALE;
                let w = tape.w[j][b];
                let oe = oe_angular(self.oe, |row| f.u[row], r, &w);
                let wdot = if self.variant.has_base() { oe + net } else { net };
                if physics {
                    let e = net - oe;
                    tape.ephys[j][b] = e;
                    phys += e.norm_squared() * self.inv_sf2;
                }
                let w1 = w + f.dt * wdot;
                tape.w[j + 1][b] = w1;
                let phi = if j == 0 { Vector3::zeros() } else { tape.phi[j - 1][b] } + f.dt * w1;
                tape.phi[j][b] = phi;
                let ew = w1 - f.w[k + j + 1];
                let ep = phi - f.phi[win.index * STEPS + j];
                data += (ew.norm_squared() * self.inv_sw2 + self.rho * ep.norm_squared() * self.inv_sphi2)
                    / (1.0 + self.rho);
            }
        }
        let Some(grad) = grad else { return (data, phys) };

        // Reverse: `adj[b]` = dL/dw_(j+1) through later steps, `phi_adj[b]` = sum over h >= j+1
        // of dL/dphi_h.
        let c = 1.0 / (nb * STEPS) as f64;
        let cw = 2.0 * c * self.inv_sw2 / (1.0 + self.rho);
        let cp = 2.0 * c * self.rho * self.inv_sphi2 / (1.0 + self.rho);
        let cf = 2.0 * c * self.mu * self.inv_sf2;
        let mut adj = vec![Vector3::zeros(); nb];
        let mut phi_adj = vec![Vector3::zeros(); nb];
        for j in (0..STEPS).rev() {
            for (b, win) in windows.iter().enumerate() {
                let f = &self.flights[win.flight];
                let k = f.starts[win.index];
                let w1 = tape.w[j + 1][b];
                // phi_(j+1) = dt (w_1 + ... + w_(j+1)).
                phi_adj[b] += cp * (tape.phi[j][b] - f.phi[win.index * STEPS + j]);
                let a = adj[b] + cw * (w1 - f.w[k + j + 1]) + f.dt * phi_adj[b];
                // w_(j+1) = w_j + dt (base(w_j) + S N(x(w_j))).
                let mut dnet = a * (f.dt * OUTPUT_SCALE);
                let mut carry = a;
                if self.variant.has_base() {
                    carry -= Vector3::from_fn(|i, _| f.dt * self.oe.axes[i].damping_1_s * a[i]);
                }
                if physics {
                    let e = tape.ephys[j][b];
                    dnet += cf * OUTPUT_SCALE * e;
                    // d/dw of |S N - oe|^2 through oe = ... - c w.
                    carry += Vector3::from_fn(|i, _| cf * self.oe.axes[i].damping_1_s * e[i]);
                }
                tape.dy[3 * b..3 * b + 3].copy_from_slice(dnet.as_slice());
                adj[b] = carry;
            }
            let ws = &mut tape.ws[j];
            self.net.backward_with_input(
                params,
                ws,
                &tape.dy[..3 * nb],
                &mut tape.grad,
                &mut tape.dx[..n_in * nb],
            );
            for (g, t) in grad.iter_mut().zip(&tape.grad) {
                *g += t;
            }
            for (b, dx) in tape.dx[..n_in * nb].chunks_exact(n_in).enumerate() {
                for i in 0..3 {
                    adj[b][i] += dx[i] / self.x_scale[i];
                }
            }
        }
        (data, phys)
    }

    /// The data loss (mean; naive scores 1) over `windows`, in chunks of the tape's capacity.
    fn loss(&self, params: &[f64], windows: &[Window], tape: &mut Tape) -> f64 {
        let cap = tape.ws[0].capacity();
        let sum: f64 = windows.chunks(cap).map(|chunk| self.run(params, chunk, tape, None).0).sum();
        sum / (windows.len().max(1) * STEPS) as f64
    }
}

fn check_config(cfg: &MultiStepConfig, names: &[&str]) -> Vec<SysIdError> {
    let mut errs =
        check_training(&cfg.hidden, cfg.batch, cfg.max_epochs, cfg.patience, &cfg.validation_flights, names);
    if !(1..=MAX_HISTORY).contains(&cfg.history_steps) {
        errs.push(invalid("history_steps", cfg.history_steps, "an integer in 1..=32"));
    }
    if cfg.stride == 0 {
        errs.push(invalid("stride", cfg.stride, "an integer >= 1"));
    }
    for (field, w) in [("rotation_weight", cfg.rotation_weight), ("physics_weight", cfg.physics_weight)] {
        if !(w.is_finite() && w >= 0.0) {
            errs.push(invalid(field, w, "a finite number >= 0"));
        }
    }
    errs
}

/// Means and standard deviations (1 for a constant column) of the inputs over every window start
/// row of the fitted flights and the rows of their windows, the rate measured.
fn standardisation(flights: &[&Flight], history: usize) -> (Vec<f64>, Vec<f64>) {
    let n_in = 3 + 3 * history + 1;
    let mut x = vec![0.0; n_in];
    let (mut sum, mut sq, mut n) = (vec![0.0; n_in], vec![0.0; n_in], 0.0f64);
    for f in flights {
        for &k in &f.starts {
            for r in k..k + STEPS {
                x[..3].copy_from_slice(f.w[r].as_slice());
                command_features(|row| f.u[row], f.t[r], r, history, &mut x[3..]);
                for i in 0..n_in {
                    sum[i] += x[i];
                    sq[i] += x[i] * x[i];
                }
                n += 1.0;
            }
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n.max(1.0)).collect();
    let scale = (0..n_in)
        .map(|i| {
            let sd = (sq[i] / n.max(1.0) - mean[i] * mean[i]).max(0.0).sqrt();
            if sd > 1e-9 * (1.0 + mean[i].abs()) { sd } else { 1.0 }
        })
        .collect();
    (mean, scale)
}

/// Trains a learned rotational model around the output-error model `oe` on `train` (see the
/// module docs).
///
/// # Errors
/// Every invalid option ([`SysIdError::InvalidOption`], or [`SysIdError::InvalidOptions`] when
/// several are), no window to fit or validate ([`SysIdError::TooFewRows`]), a training whose work
/// exceeds [`MAX_WORK`], or a non-finite gradient ([`SysIdError::Diverged`]).
pub fn train_multistep(
    oe: &OutputError,
    train: &[Signals],
    cfg: &MultiStepConfig,
) -> Result<(MultiStep, MultiStepReport), SysIdError> {
    let names: Vec<&str> = train.iter().map(|s| s.name.as_str()).collect();
    let mut errs = check_config(cfg, &names);
    match errs.len() {
        0 => {}
        1 => return Err(errs.pop().expect("one")),
        _ => return Err(SysIdError::InvalidOptions(errs)),
    }
    let h = cfg.history_steps;
    let net = Dense::new(DenseConfig {
        inputs: 3 + 3 * h + 1,
        hidden: cfg.hidden.clone(),
        outputs: 3,
        activation: cfg.activation,
    })?;
    let flights: Vec<Flight> = train.iter().map(|s| Flight::new(oe, s, h, cfg.stride)).collect();
    let is_val: Vec<bool> = train.iter().map(|s| cfg.validation_flights.contains(&s.name)).collect();
    let windows = |val: bool| -> Vec<Window> {
        flights
            .iter()
            .enumerate()
            .filter(|(i, _)| is_val[*i] == val)
            .flat_map(|(i, f)| (0..f.starts.len()).map(move |index| Window { flight: i, index }))
            .collect()
    };
    let (mut fit, val) = (windows(false), windows(true));
    if fit.is_empty() {
        return Err(SysIdError::TooFewRows {
            what: "multi-step training windows".into(),
            rows: 0,
            needed: 1,
        });
    }
    if !cfg.validation_flights.is_empty() && val.is_empty() {
        return Err(SysIdError::TooFewRows {
            what: "multi-step validation windows".into(),
            rows: 0,
            needed: 1,
        });
    }
    let work = cfg.max_epochs as f64 * fit.len() as f64 * STEPS as f64 * net.n_params() as f64;
    if work > MAX_WORK {
        return Err(invalid(
            "max_epochs",
            cfg.max_epochs,
            "a budget with epochs x windows x 50 x parameters <= 1e12 (fewer epochs, a larger stride or a smaller network)",
        ));
    }

    let fitted: Vec<&Flight> = flights.iter().zip(&is_val).filter(|(_, v)| !**v).map(|(f, _)| f).collect();
    let (x_mean, x_scale) = standardisation(&fitted, h);
    // Naive's mean squares on the fitted windows, and the physics' angular acceleration's.
    let (mut sw, mut sp, mut sf, mut n) = (0.0, 0.0, 0.0, 0.0);
    for f in &fitted {
        for (i, &k) in f.starts.iter().enumerate() {
            for j in 1..=STEPS {
                sw += (f.w[k + j] - f.w[k]).norm_squared();
                sp += f.phi[i * STEPS + j - 1].norm_squared();
                sf += oe_angular(oe, |row| f.u[row], k + j - 1, &f.w[k + j - 1]).norm_squared();
                n += 1.0;
            }
        }
    }
    let positive = |s: f64| if s > 0.0 { n / s } else { 1.0 };
    let problem = Problem {
        oe,
        variant: cfg.variant,
        net: &net,
        history: h,
        flights,
        x_mean,
        x_scale,
        inv_sw2: positive(sw),
        inv_sphi2: positive(sp),
        inv_sf2: positive(sf),
        rho: cfg.rotation_weight,
        mu: if cfg.variant == Variant::PhysicsLoss { cfg.physics_weight } else { 0.0 },
    };

    let mut params: Vec<f64> = net.init(cfg.seed);
    // The last layer starts at zero: the model starts as its physics (or as zero acceleration).
    let last = net.sizes().len() - 2;
    let off: usize = (0..last).map(|l| net.sizes()[l] * net.sizes()[l + 1] + net.sizes()[l + 1]).sum();
    params[off..].iter_mut().for_each(|p| *p = 0.0);

    let batch = cfg.batch.min(fit.len());
    let mut tape = problem.tape(batch);
    let validation_initial = if val.is_empty() { f64::NAN } else { problem.loss(&params, &val, &mut tape) };
    let mut best = params.clone();
    let mut grad = vec![0.0; net.n_params()];
    let opt = &cfg.optimizer;
    let mut state = <AnyOptimizer as Optimizer<f64>>::init(opt, params.len());
    let lr = <AnyOptimizer as Optimizer<f64>>::learning_rate(opt);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(1);
    let mut history = Vec::with_capacity(cfg.max_epochs);
    let (mut best_loss, mut best_epoch, mut since) = (validation_initial, 0usize, 0usize);
    let mut stop = HybridStop::MaxEpochs;
    let mut step = 0usize;
    for epoch in 1..=cfg.max_epochs {
        for i in (1..fit.len()).rev() {
            let j = rng.random_range(0..=i);
            fit.swap(i, j);
        }
        let mut sum = 0.0;
        for chunk in fit.chunks(batch) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            sum += problem.run(&params, chunk, &mut tape, Some(&mut grad)).0;
            opt.step(lr, &mut params, &grad, &mut state).map_err(|mut d| {
                d.step = step;
                SysIdError::Diverged(d)
            })?;
            step += 1;
        }
        let train_loss = sum / (fit.len() * STEPS) as f64;
        let val_loss = if val.is_empty() { f64::NAN } else { problem.loss(&params, &val, &mut tape) };
        history.push(EpochLoss { train: train_loss, validation: val_loss });
        if val.is_empty() {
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
    let report = MultiStepReport {
        fit_windows: fit.len(),
        validation_windows: val.len(),
        epochs: history.len(),
        best_epoch,
        stop,
        history,
        validation_initial,
        validation_best: best_loss,
        params: net.n_params(),
    };
    let Problem { x_mean, x_scale, .. } = problem;
    let model = MultiStep {
        name: cfg.variant.name().to_string(),
        variant: cfg.variant,
        base: oe.clone(),
        net,
        params: best,
        history: h,
        x_mean,
        x_scale,
    };
    Ok((model, report))
}

/// The training loss (data loss plus `mu` times the physics loss, means) of `model` on every
/// window of `flights` and its exact gradient with respect to the network's weights (the
/// standardisation and scales recomputed from these flights, all of them fitted): what the
/// gradient check of `crates/sysid/tests/multistep.rs` differentiates.
pub fn loss_and_gradient(
    model: &MultiStep,
    flights: &[Signals],
    stride: usize,
    rotation_weight: f64,
    physics_weight: f64,
) -> (f64, Vec<f64>) {
    let fl: Vec<Flight> =
        flights.iter().map(|s| Flight::new(&model.base, s, model.history, stride)).collect();
    let windows: Vec<Window> = fl
        .iter()
        .enumerate()
        .flat_map(|(i, f)| (0..f.starts.len()).map(move |index| Window { flight: i, index }))
        .collect();
    let problem = Problem {
        oe: &model.base,
        variant: model.variant,
        net: &model.net,
        history: model.history,
        flights: fl,
        x_mean: model.x_mean.clone(),
        x_scale: model.x_scale.clone(),
        inv_sw2: 1.0,
        inv_sphi2: 1.0,
        inv_sf2: 1.0,
        rho: rotation_weight,
        mu: if model.variant == Variant::PhysicsLoss { physics_weight } else { 0.0 },
    };
    let mut tape = problem.tape(windows.len().max(1));
    let mut grad = vec![0.0; model.net.n_params()];
    let (d, p) = problem.run(&model.params, &windows, &mut tape, Some(&mut grad));
    let c = (windows.len().max(1) * STEPS) as f64;
    (d / c + problem.mu * p / c, grad)
}
