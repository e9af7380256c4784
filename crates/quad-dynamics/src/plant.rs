//! The `Plant` trait and the nonlinear quadcopter.
//!
//! The quadcopter vector field (world ENU, body FLU, ZYX Euler angles; see docs/dynamics.md):
//!
//! ```text
//! p'     = v
//! v'     = (1/m) R(eta) e3 T  -  g e3  -  (1/m) D(v - v_wind(t))      D_i(u) = k_i |u_i| u_i
//! eta'   = M(eta) omega
//! omega' = J^-1 ( tau - omega x J omega - omega x h_r )               h_r = Jp (sum s_i w_i) e3
//! w_i'   = (w_cmd,i - w_i) / tau_m                                    (first-order motors)
//! w_i''  = (w_cmd,i - w_i) / tau_m^2 - 2 zeta w_i' / tau_m            (second-order motors)
//! ```
//! with `T` and `tau` from the mixer's allocation of `b w_i^2` and `c w_i^2`, the commands clamped
//! to the rotor speed limits, and `-omega x h_r` the gyroscopic torque of the spinning rotors
//! (`s_i = +1` counter-clockwise seen from above). The reaction torque `Jp sum s_i w_i'` of the
//! rotors' acceleration is neglected, as in the paper and the reference simulator.
//!
//! The position is that of the centre of mass; with a centre-of-mass offset the mixer's arms are
//! measured from it (see [`crate::mixer`]). With the `[aero]` coefficients non-zero, each rotor
//! also feels a drag on its air-relative velocity in body axes
//! `v_i = R^T (v - v_wind) + omega x r_i` (`r_i` the rotor hub from the centre of mass, at the
//! motor height):
//!
//! ```text
//! F_i = -w_i (k_h v_i,x, k_h v_i,y, k_z v_i,z)      v' += R (sum F_i) / m,   tau += sum r_i x F_i
//! ```
//! With both coefficients zero this is skipped entirely, so the plant is bit-identical to one
//! without it.

use nalgebra::{Vector3, Vector4};

use crate::integrate::OdeState;
use crate::mixer::Mixer;
use crate::params::{MotorModel, Vehicle};
use crate::rotation::rotation_and_rates_matrices;
use crate::state::{StateVector, block, idx};
use crate::vehicle_faults::VehicleFaults;
use crate::wind::Wind;

/// A continuous-time plant: a pure vector field `x' = f(t, x, u, d)`.
///
/// No IO and no mutation: integrators and simulation loops call it as often as they need.
pub trait Plant {
    /// The state the integrators advance.
    type State: OdeState;
    /// The control input, held constant over an integration step.
    type Input;
    /// Exogenous disturbance (for the quadcopter a wind field of time).
    type Disturbance;

    /// The time derivative of the state.
    fn deriv(&self, t: f64, x: &Self::State, u: &Self::Input, d: &Self::Disturbance) -> Self::State;
}

/// Rotor speed commands, rad/s, motors numbered as in the vehicle's layout.
pub type RotorCommand = [f64; 4];

/// The nonlinear quadcopter of the paper's section 2.1 with the extensions of the spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadcopter {
    vehicle: Vehicle,
    mixer: Mixer,
    inertia_inv: Vector3<f64>,
    /// Rotor hubs from the centre of mass, body FLU, m.
    rotor_arms: [Vector3<f64>; 4],
    /// Faults during the flight (none by default).
    faults: VehicleFaults,
}

impl Quadcopter {
    /// The plant of a validated vehicle.
    pub fn new(vehicle: Vehicle) -> Self {
        let mixer = Mixer::new(&vehicle);
        let inertia_inv = vehicle.inertia.map(|j| 1.0 / j);
        let rotor_arms = std::array::from_fn(|i| {
            vehicle.motors[i].position_m + Vector3::new(0.0, 0.0, vehicle.motor_height_m)
                - vehicle.com_offset_m
        });
        Self { vehicle, mixer, inertia_inv, rotor_arms, faults: VehicleFaults::default() }
    }

    /// The plant with `faults` during the flight ([`crate::vehicle_faults`]).
    ///
    /// # Errors
    /// An invalid fault, named with its range.
    pub fn with_faults(mut self, faults: VehicleFaults) -> Result<Self, crate::DynamicsError> {
        faults.validate()?;
        self.faults = faults;
        Ok(self)
    }

    /// The faults during the flight.
    pub fn faults(&self) -> &VehicleFaults {
        &self.faults
    }

    /// The rotor hubs (centres of the rotor planes) from the centre of mass, body FLU, m:
    /// `position_m + motor_height_m e3 - com_offset_m`.
    pub fn rotor_arms(&self) -> &[Vector3<f64>; 4] {
        &self.rotor_arms
    }

    /// The `[aero]` rotor drag: total force and moment about the centre of mass, body FLU, for the
    /// body's air-relative velocity `v_air_body = R^T (v - v_wind)`, body rates `omega` and rotor
    /// speeds `speeds`. Rotor i feels `F_i = -w_i (k_h v_i,x, k_h v_i,y, k_z v_i,z)` with
    /// `v_i = v_air_body + omega x r_i`; the moment is `sum r_i x F_i`.
    pub fn rotor_aero(
        &self,
        v_air_body: &Vector3<f64>,
        omega: &Vector3<f64>,
        speeds: &RotorCommand,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (kh, kz) = (self.vehicle.rotor_drag_coeff, self.vehicle.induced_drag_coeff);
        let (mut force, mut moment) = (Vector3::zeros(), Vector3::zeros());
        for (arm, &w) in self.rotor_arms.iter().zip(speeds) {
            let vi = v_air_body + omega.cross(arm);
            let fi = Vector3::new(-kh * w * vi.x, -kh * w * vi.y, -kz * w * vi.z);
            force += fi;
            moment += arm.cross(&fi);
        }
        (force, moment)
    }

    /// The vehicle parameters.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The mixer of this vehicle.
    pub fn mixer(&self) -> &Mixer {
        &self.mixer
    }

    /// The state at rest at `position`, rotors at hover speed and motor dynamics at rest.
    pub fn hover_state(&self, position: Vector3<f64>) -> StateVector {
        crate::state::QuadState::at_rest(position, self.vehicle.hover_speed()).to_vector()
    }

    /// A command clamped to the rotor speed limits.
    pub fn clamp_command(&self, u: &RotorCommand) -> RotorCommand {
        u.map(|w| w.clamp(self.vehicle.speed_min, self.vehicle.speed_max))
    }

    /// The rotor speeds that act on the body: the clamped command without motor dynamics, else the
    /// motor state clamped to the limits.
    pub fn rotor_speeds(&self, x: &StateVector, u: &RotorCommand) -> RotorCommand {
        match self.vehicle.motor {
            MotorModel::None => self.clamp_command(u),
            _ => std::array::from_fn(|i| {
                x[idx::ROTOR + i].clamp(self.vehicle.speed_min, self.vehicle.speed_max)
            }),
        }
    }

    /// Aerodynamic drag force on the airframe, world frame, N.
    pub fn drag_force(&self, v_rel: &Vector3<f64>) -> Vector3<f64> {
        -self.vehicle.drag_coeff.component_mul(&v_rel.abs()).component_mul(v_rel)
    }
}

impl Plant for Quadcopter {
    type State = StateVector;
    type Input = RotorCommand;
    type Disturbance = Wind;

    fn deriv(&self, t: f64, x: &StateVector, u: &RotorCommand, wind: &Wind) -> StateVector {
        let veh = &self.vehicle;
        let w = self.rotor_speeds(x, u);
        let wrench: Vector4<f64> = if self.faults.is_none() {
            self.mixer.wrench(&w)
        } else {
            // Thrust and torque go with the square of the speed: a factor f on them is the speed
            // w sqrt(f) for the mixer.
            let f = self.faults.thrust_factors(t);
            self.mixer.wrench(&std::array::from_fn(|i| w[i] * f[i].sqrt()))
        };
        let thrust = wrench[0];
        let torque = Vector3::new(wrench[1], wrench[2], wrench[3]);

        let v = block(x, idx::VEL);
        let euler = block(x, idx::EULER);
        let omega = block(x, idx::OMEGA);
        let (r, rates) = rotation_and_rates_matrices(&euler);

        let v_rel = v - wind.velocity(t);
        let mut accel = r.column(2) * (thrust / veh.mass_kg) - Vector3::new(0.0, 0.0, veh.gravity)
            + self.drag_force(&v_rel) / veh.mass_kg;
        let euler_dot = rates * omega;

        let j_omega = veh.inertia.component_mul(&omega);
        let mut net = torque - omega.cross(&j_omega);
        if veh.gyroscopic {
            let spin: f64 = veh.motors.iter().zip(&w).map(|(m, wi)| m.spin * wi).sum();
            net -= omega.cross(&Vector3::new(0.0, 0.0, veh.rotor_inertia * spin));
        }
        if veh.has_rotor_aero() {
            let (force, moment) = self.rotor_aero(&(r.transpose() * v_rel), &omega, &w);
            accel += r * force / veh.mass_kg;
            net += moment;
        }
        let omega_dot = self.inertia_inv.component_mul(&net);

        let mut dx = StateVector::zeros();
        dx.fixed_rows_mut::<3>(idx::POS).copy_from(&v);
        dx.fixed_rows_mut::<3>(idx::VEL).copy_from(&accel);
        dx.fixed_rows_mut::<3>(idx::EULER).copy_from(&euler_dot);
        dx.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&omega_dot);
        let cmd = self.clamp_command(u);
        let slow =
            if self.faults.slow_motors.is_empty() { [1.0; 4] } else { self.faults.time_constant_factors(t) };
        match veh.motor {
            MotorModel::None => {}
            MotorModel::FirstOrder { tau_s } => {
                for i in 0..4 {
                    dx[idx::ROTOR + i] = (cmd[i] - x[idx::ROTOR + i]) / (tau_s * slow[i]);
                }
            }
            MotorModel::SecondOrder { tau_s, zeta } => {
                for i in 0..4 {
                    let tau = tau_s * slow[i];
                    let wd = x[idx::ROTOR_RATE + i];
                    dx[idx::ROTOR + i] = wd;
                    dx[idx::ROTOR_RATE + i] =
                        (cmd[i] - x[idx::ROTOR + i]) / (tau * tau) - 2.0 * zeta * wd / tau;
                }
            }
        }
        dx
    }
}
