//! A memoryless acceleration model as a continuous-time plant: what a model-predictive
//! controller integrates and linearises ([`quad_dynamics::Plant`], the trait control-pid's MPC
//! takes, so that control never learns about this crate).
//!
//! [`AccelPlant`] puts an [`AccelModel`] whose accelerations depend on the present state and
//! thrusts only (the identified physics [`Identified`](crate::Identified), the hybrid
//! [`Hybrid`](crate::Hybrid); not a model with command delays or a history, which
//! [`crate::FlightModel`] steps on its log's grid instead) on the plant's state layout, with the
//! vehicle file it was identified as ([`crate::to_vehicle`]) for the rotor thrust coefficient `b`
//! and the rotor speed limits:
//!
//! ```text
//! x_i     = PWM(w_i) = pwm_full w_i / w_full      the plant's rotor speed as the model's command
//! T_i     = T(x_i, V)                              the model's thrust map ([`CommandMap`])
//! p_dot   = v
//! v_dot   = a(s, T)                                the model's linear acceleration, world
//! euler_dot = E(euler) w_body                      (ZYX, as the plant)
//! w_dot   = w_dot(s, T)                            the model's angular acceleration, body
//! ```
//!
//! and the model's motor lag ([`AccelModel::motor_order`]) on the rotor block, with `c_i` the
//! command clamped to the vehicle's speed limits:
//!
//! * order 1, a first-order lag of the thrust (`tau T_dot = T(c) - T`, what
//!   [`crate::filtered_thrusts`] ran over the training logs), written for the state's rotor speed
//!   (the speed whose thrust is the lagged one): `w_i_dot = (T(c_i) - T(w_i)) / (tau T'(w_i))`;
//! * order 2, a critically damped second-order lag of the command, exactly the plant's
//!   `second_order` motor with damping 1: `w_i_ddot = (c_i - w_i) / tau^2 - 2 w_i_dot / tau`
//!   (the rotor block's speeds and their rates, as the plant's);
//! * without a lag (`tau = 0`) the thrusts are those of the commands and the block's derivative
//!   is zero.
//!
//! The motors are mapped to the crate's M1..M4 as [`crate::FlightModel`] does (`M(j+1)` is plant
//! motor `(j + 1) mod 4`). There is no wind: the models were fitted on the ground velocity of
//! still air, and the MPC predicts in still air.

use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::rotation::rotation_and_rates_matrices;
use quad_dynamics::state::{StateVector, block, idx};
use quad_dynamics::{Plant, RotorCommand, Vehicle, Wind};

use crate::models::{AccelModel, State};

/// How the plant's rotor speed commands are the model's commands: a log whose command is a
/// rotor speed (a simulator's, written as `PWM = pwm_full w / speed_full`) at a constant voltage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandMap {
    /// The rotor speed of the full-scale command, rad/s.
    pub speed_full_rad_s: f64,
    /// The full-scale command (65535 for PWM).
    pub pwm_full: f64,
    /// The voltage the thrust map is read at, V.
    pub vbat_v: f64,
}

impl CommandMap {
    /// The command of a rotor speed.
    pub fn pwm(&self, speed_rad_s: f64) -> f64 {
        self.pwm_full * speed_rad_s / self.speed_full_rad_s
    }
}

/// An [`AccelModel`] on a vehicle, as a [`Plant`] (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct AccelPlant<M> {
    model: M,
    vehicle: Vehicle,
    map: CommandMap,
}

impl<M: AccelModel> AccelPlant<M> {
    /// `model` with the rotor speed limits of `vehicle` (the identified vehicle the model was
    /// fitted with), its commands the rotor speeds through `map`.
    pub fn new(model: M, vehicle: Vehicle, map: CommandMap) -> Self {
        Self { model, vehicle, map }
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The model's state (the attitude as a quaternion) of a plant state.
    pub fn model_state(x: &StateVector) -> State {
        let e = block(x, idx::EULER);
        State {
            position_m: block(x, idx::POS),
            velocity_m_s: block(x, idx::VEL),
            attitude: UnitQuaternion::from_euler_angles(e.x, e.y, e.z),
            body_rate_rad_s: block(x, idx::OMEGA),
        }
    }

    /// The model's rotor thrusts (M1..M4) of rotor speeds in the plant's motor order, each
    /// clamped to the vehicle's limits.
    pub fn thrusts(&self, speeds: &RotorCommand) -> [f64; 4] {
        let v = &self.vehicle;
        self.unclamped_thrusts(&speeds.map(|w| w.clamp(v.speed_min, v.speed_max)))
    }

    fn unclamped_thrusts(&self, speeds: &RotorCommand) -> [f64; 4] {
        let pwm = std::array::from_fn(|j| self.map.pwm(speeds[(j + 1) % 4]));
        self.model.rotor_thrusts_n(&pwm, self.map.vbat_v)
    }
}

impl<M: AccelModel> Plant for AccelPlant<M> {
    type State = StateVector;
    type Input = RotorCommand;
    type Disturbance = Wind;

    fn deriv(&self, _t: f64, x: &StateVector, u: &RotorCommand, _wind: &Wind) -> StateVector {
        let v = &self.vehicle;
        let tau = self.model.motor_time_constant_s();
        let clamped = u.map(|w| w.clamp(v.speed_min, v.speed_max));
        let speeds: RotorCommand =
            if tau > 0.0 { std::array::from_fn(|i| x[idx::ROTOR + i]) } else { clamped };
        let state = Self::model_state(x);
        let thrusts = self.thrusts(&speeds);
        let a = self.model.accel_from_thrusts(&state, &thrusts);
        let (_, rates) = rotation_and_rates_matrices(&block(x, idx::EULER));
        let euler_dot: Vector3<f64> = rates * state.body_rate_rad_s;
        let mut dx = StateVector::zeros();
        dx.fixed_rows_mut::<3>(idx::POS).copy_from(&state.velocity_m_s);
        dx.fixed_rows_mut::<3>(idx::VEL).copy_from(&a.linear_world_m_s2);
        dx.fixed_rows_mut::<3>(idx::EULER).copy_from(&euler_dot);
        dx.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&a.angular_body_rad_s2);
        if tau <= 0.0 {
            return dx;
        }
        if self.model.motor_order() == 2 {
            for i in 0..4 {
                let wd = x[idx::ROTOR_RATE + i];
                dx[idx::ROTOR + i] = wd;
                dx[idx::ROTOR_RATE + i] = (clamped[i] - x[idx::ROTOR + i]) / (tau * tau) - 2.0 * wd / tau;
            }
        } else {
            // The thrust map's slope by a central difference (exact for a quadratic map).
            let h = 1e-4 * self.map.speed_full_rad_s;
            let at = speeds.map(|w| w.clamp(v.speed_min, v.speed_max));
            let (up, down) =
                (self.unclamped_thrusts(&at.map(|w| w + h)), self.unclamped_thrusts(&at.map(|w| w - h)));
            let target = self.thrusts(&clamped);
            for i in 0..4 {
                let j = (i + 3) % 4;
                let slope = ((up[j] - down[j]) / (2.0 * h)).max(1e-12);
                dx[idx::ROTOR + i] = (target[j] - thrusts[j]) / (tau * slope);
            }
        }
        dx
    }
}
