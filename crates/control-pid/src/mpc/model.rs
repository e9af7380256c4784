//! The MPC's prediction model: any [`Plant`] of the project's state layout, stepped over a node
//! interval by RK4 substeps with the rotor command held, and linearised by finite differences of
//! that step (so the QP's `A_k`, `B_k` are the Jacobians of exactly the map the prediction uses).

use std::sync::Arc;

use nalgebra::{SMatrix, Vector3};
use quad_dynamics::plant::RotorCommand;
use quad_dynamics::state::{STATE_DIM, StateVector, idx};
use quad_dynamics::{Plant, Wind};

/// A continuous-time model of the vehicle the MPC predicts with: the nominal [`quad_dynamics::Quadcopter`],
/// an identified vehicle's, or a learned model that implements [`Plant`] on the same state layout.
/// The MPC calls it with still air ([`Wind::None`]) at `t = 0` (a model of time-varying faults is
/// not a prediction model).
pub type Model = Arc<dyn Plant<State = StateVector, Input = RotorCommand, Disturbance = Wind> + Send + Sync>;

/// The offset-free estimate ([`crate::mpc`]'s `[offset_free]`): accelerations the model lacks,
/// added to its velocity and body-rate derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Offset {
    /// World-frame linear acceleration, m/s^2 (a mass or thrust error, to first order).
    pub linear_m_s2: Vector3<f64>,
    /// Body-frame angular acceleration, rad/s^2 (a torque bias: a centre-of-mass offset, a weak
    /// motor).
    pub angular_rad_s2: Vector3<f64>,
    /// Relative error of the model's specific force (everything but gravity): its velocity
    /// derivative plus `g e_z` is taken `1 + thrust_gain` times (a mass or thrust-coefficient
    /// error, which scales with the thrust in motion).
    pub thrust_gain: f64,
}

/// State-transition Jacobian of one node interval.
pub type StateJacobian = SMatrix<f64, STATE_DIM, STATE_DIM>;
/// Input Jacobian of one node interval.
pub type InputJacobian = SMatrix<f64, STATE_DIM, 4>;

/// A model stepped over a node interval, with an acceleration offset (the offset-free estimate).
#[derive(Clone)]
pub struct Stepper {
    model: Model,
    /// Node interval, s.
    pub step_s: f64,
    /// RK4 substeps per interval.
    pub substeps: usize,
    /// Rotor speed limits: the finite differences of an input at a limit go inward.
    pub speed_range: (f64, f64),
    /// Gravity, m/s^2 (the specific force of [`Offset::thrust_gain`] is the velocity derivative
    /// plus `g e_z`).
    pub gravity: f64,
}

impl std::fmt::Debug for Stepper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stepper")
            .field("step_s", &self.step_s)
            .field("substeps", &self.substeps)
            .field("speed_range", &self.speed_range)
            .finish_non_exhaustive()
    }
}

impl Stepper {
    /// `model` stepped over `step_s` in `substeps` RK4 steps, under `gravity`.
    pub fn new(model: Model, step_s: f64, substeps: usize, speed_range: (f64, f64), gravity: f64) -> Self {
        Self { model, step_s, substeps, speed_range, gravity }
    }

    /// The model's derivative with the `offset` accelerations added to the velocity's and the
    /// body rates'.
    pub fn deriv(&self, x: &StateVector, u: &RotorCommand, offset: &Offset) -> StateVector {
        let mut dx = self.model.deriv(0.0, x, u, &Wind::None);
        if offset.thrust_gain != 0.0 {
            dx[idx::VEL + 2] += self.gravity;
            for i in 0..3 {
                dx[idx::VEL + i] *= 1.0 + offset.thrust_gain;
            }
            dx[idx::VEL + 2] -= self.gravity;
        }
        for i in 0..3 {
            dx[idx::VEL + i] += offset.linear_m_s2[i];
        }
        // Only when estimated: an added zero would still turn a -0 into a +0.
        if offset.angular_rad_s2 != Vector3::zeros() {
            for i in 0..3 {
                dx[idx::OMEGA + i] += offset.angular_rad_s2[i];
            }
        }
        dx
    }

    /// The state after `duration_s` from `x` with `u` held, in `substeps` RK4 steps.
    pub fn advance(
        &self,
        x: &StateVector,
        u: &RotorCommand,
        offset: &Offset,
        duration_s: f64,
        substeps: usize,
    ) -> StateVector {
        let h = duration_s / substeps as f64;
        let (h2, h6) = (0.5 * h, h / 6.0);
        let mut x = *x;
        for _ in 0..substeps {
            let k1 = self.deriv(&x, u, offset);
            let k2 = self.deriv(&(x + k1 * h2), u, offset);
            let k3 = self.deriv(&(x + k2 * h2), u, offset);
            let k4 = self.deriv(&(x + k3 * h), u, offset);
            x += (k1 + k4) * h6 + (k2 + k3) * (2.0 * h6);
        }
        x
    }

    /// One node interval.
    pub fn step(&self, x: &StateVector, u: &RotorCommand, offset: &Offset) -> StateVector {
        self.advance(x, u, offset, self.step_s, self.substeps)
    }

    /// The step and its Jacobians with respect to the state and the input, by forward differences
    /// (steps `1e-7 max(1, |x_i|)`; an input at its upper limit is perturbed downward).
    pub fn linearise(
        &self,
        x: &StateVector,
        u: &RotorCommand,
        offset: &Offset,
    ) -> (StateVector, StateJacobian, InputJacobian) {
        let f0 = self.step(x, u, offset);
        let mut a = StateJacobian::zeros();
        for i in 0..STATE_DIM {
            let h = 1e-7 * x[i].abs().max(1.0);
            let mut xp = *x;
            xp[i] += h;
            let d = (self.step(&xp, u, offset) - f0) / h;
            a.set_column(i, &d);
        }
        let mut b = InputJacobian::zeros();
        for i in 0..4 {
            let mut h = 1e-7 * u[i].abs().max(1.0);
            if u[i] + h > self.speed_range.1 {
                h = -h;
            }
            let mut up = *u;
            up[i] += h;
            let d = (self.step(x, &up, offset) - f0) / h;
            b.set_column(i, &d);
        }
        (f0, a, b)
    }
}
