//! Acceleration models: [`ConstantVelocity`], [`Nominal`] (literature Crazyflie parameters) and
//! [`Identified`] (the fit), behind the common trait [`AccelModel`].
//!
//! Frames: world z up, body x forward, y left, z up; the attitude rotates body into world.
//! Rotors (Crazyflie 2.1, "X" layout, arm `l` from the centre on the diagonals): M1 front right
//! `(+l/sqrt2, -l/sqrt2)`, M2 rear right `(-, -)`, M3 rear left `(-, +)`, M4 front left `(+, +)`;
//! M2 and M4 spin clockwise seen from above, so their drag torque on the body is `+z`:
//!
//! ```text
//! tau_x = l/sqrt2 (-T1 - T2 + T3 + T4)      tau_y = l/sqrt2 (-T1 + T2 + T3 - T4)
//! tau_z = kappa (-T1 + T2 - T3 + T4)        kappa = k_Q / k_T, m
//! ```

use nalgebra::{UnitQuaternion, Vector3};

/// Standard gravity, m/s^2.
pub const GRAVITY_M_S2: f64 = 9.80665;

/// Vehicle state at one instant (the measured one, or a propagated one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Position, world, m.
    pub position_m: Vector3<f64>,
    /// Velocity, world, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Attitude, body -> world.
    pub attitude: UnitQuaternion<f64>,
    /// Angular rate, body, rad/s.
    pub body_rate_rad_s: Vector3<f64>,
}

/// A model's prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accel {
    /// Linear acceleration, world, m/s^2.
    pub linear_world_m_s2: Vector3<f64>,
    /// Angular acceleration, body, rad/s^2.
    pub angular_body_rad_s2: Vector3<f64>,
}

/// A model predicting the accelerations from the state, the rotor commands and the battery
/// voltage. The thrust is split out so that a motor lag (first order on the thrust, time constant
/// [`AccelModel::motor_time_constant_s`]) can be run over a command sequence by the caller
/// ([`filtered_thrusts`]); [`AccelModel::predict`] uses the steady-state thrusts.
pub trait AccelModel {
    /// Short name for tables.
    fn name(&self) -> &str;
    /// Steady-state thrust of each rotor, N, for the PWM commands (0..65535) and voltage (V).
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4];
    /// Motor time constant, s (0: none).
    fn motor_time_constant_s(&self) -> f64 {
        0.0
    }
    /// The motor lag's order: 1 (the default), a first-order lag of the thrust; 2, a critically
    /// damped second-order lag of the command, the thrust its map ([`filtered_thrusts`]).
    fn motor_order(&self) -> usize {
        1
    }
    /// The accelerations for the given (possibly lagged) rotor thrusts.
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel;
    /// The accelerations at row `row` of a flight whose (lagged) rotor thrusts are `thrusts`: a
    /// model with a command delay reads earlier rows (the default reads `thrusts[row]`, as
    /// [`AccelModel::accel_from_thrusts`]). What the protocol's rollouts call.
    fn accel_at(&self, state: &State, thrusts: &[[f64; 4]], row: usize) -> Accel {
        self.accel_from_thrusts(state, &thrusts[row])
    }
    /// The accelerations with the steady-state thrusts.
    fn predict(&self, state: &State, pwm: &[f64; 4], vbat_v: f64) -> Accel {
        self.accel_from_thrusts(state, &self.rotor_thrusts_n(pwm, vbat_v))
    }
}

/// Runs the model's motor lag over a command sequence sampled every `dt_s`, with
/// `alpha = 1 - exp(-dt / tau)` (exact for a command held over the step; `alpha = 1` without
/// lag). Order 1: `T[0]` = steady state, `T[k] = T[k-1] + alpha (T_ss[k] - T[k-1])`. Order 2: the
/// command through two such lags in cascade, `s1 += alpha (u - s1)`, `s2 += alpha (s1 - s2)`
/// (both starting at the first command), and `T[k]` the steady-state thrust of `s2`.
pub fn filtered_thrusts(
    model: &dyn AccelModel,
    pwm: &[[f64; 4]],
    vbat_v: &[f64],
    dt_s: f64,
) -> Vec<[f64; 4]> {
    let alpha = lag_alpha(model.motor_time_constant_s(), dt_s);
    let mut out: Vec<[f64; 4]> = Vec::with_capacity(pwm.len());
    if model.motor_order() == 2 {
        let (mut s1, mut s2) =
            (pwm.first().copied().unwrap_or_default(), pwm.first().copied().unwrap_or_default());
        for (u, v) in pwm.iter().zip(vbat_v) {
            for i in 0..4 {
                s1[i] += alpha * (u[i] - s1[i]);
                s2[i] += alpha * (s1[i] - s2[i]);
            }
            out.push(model.rotor_thrusts_n(&s2, *v));
        }
        return out;
    }
    for (k, (u, v)) in pwm.iter().zip(vbat_v).enumerate() {
        let ss = model.rotor_thrusts_n(u, *v);
        if k == 0 {
            out.push(ss);
        } else {
            let prev = out[k - 1];
            out.push(std::array::from_fn(|i| prev[i] + alpha * (ss[i] - prev[i])));
        }
    }
    out
}

/// The motor lag's weight of a new command over a step `dt_s` held: `1 - exp(-dt / tau)`, 1
/// without lag (`tau` = 0).
pub fn lag_alpha(tau_s: f64, dt_s: f64) -> f64 {
    if tau_s > 0.0 { 1.0 - (-dt_s / tau_s).exp() } else { 1.0 }
}

/// Roll and pitch torques from the rotor thrusts (see the module docs), N m.
pub fn roll_pitch_torques(thrusts_n: &[f64; 4], arm_length_m: f64) -> (f64, f64) {
    let [t1, t2, t3, t4] = *thrusts_n;
    let a = arm_length_m / std::f64::consts::SQRT_2;
    (a * (-t1 - t2 + t3 + t4), a * (-t1 + t2 + t3 - t4))
}

/// The yaw thrust combination `-T1 + T2 - T3 + T4`, N (times `kappa` = yaw torque).
pub fn yaw_combination(thrusts_n: &[f64; 4]) -> f64 {
    let [t1, t2, t3, t4] = *thrusts_n;
    -t1 + t2 - t3 + t4
}

/// Thrust of one rotor as a function of `x = PWM / pwm_full * V` (V) or of the raw PWM. In a model
/// file (`crate::plant`): `{"form": "quadratic", "k_t": ...}` and likewise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "form", rename_all = "snake_case", deny_unknown_fields)]
pub enum ThrustMap {
    /// `T = k_T x^2`, `k_T` in N/V^2.
    Quadratic {
        /// N/V^2.
        k_t: f64,
    },
    /// `T = a + b x + c x^2` (N, N/V, N/V^2).
    Polynomial {
        /// N.
        a: f64,
        /// N/V.
        b: f64,
        /// N/V^2.
        c: f64,
    },
    /// `T = a + b PWM + c PWM^2` in raw PWM, voltage ignored (Förster 2015).
    PwmPolynomial {
        /// N.
        a: f64,
        /// N per PWM count.
        b: f64,
        /// N per PWM count^2.
        c: f64,
    },
}

impl ThrustMap {
    /// Thrust of one rotor, N.
    pub fn thrust_n(&self, pwm: f64, vbat_v: f64, pwm_full: f64) -> f64 {
        let x = pwm / pwm_full * vbat_v;
        match *self {
            ThrustMap::Quadratic { k_t } => k_t * x * x,
            ThrustMap::Polynomial { a, b, c } => a + b * x + c * x * x,
            ThrustMap::PwmPolynomial { a, b, c } => a + b * pwm + c * pwm * pwm,
        }
    }
}

/// Predicts zero linear and angular acceleration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConstantVelocity;

impl AccelModel for ConstantVelocity {
    fn name(&self) -> &str {
        "constant velocity"
    }
    fn rotor_thrusts_n(&self, _pwm: &[f64; 4], _vbat_v: f64) -> [f64; 4] {
        [0.0; 4]
    }
    fn accel_from_thrusts(&self, _state: &State, _thrusts_n: &[f64; 4]) -> Accel {
        Accel { linear_world_m_s2: Vector3::zeros(), angular_body_rad_s2: Vector3::zeros() }
    }
}

/// The rigid-body model with literature parameters and no drag, no motor lag:
/// `m a = R (sum T_i) e_z - m g e_z`, `J w_dot = tau - w x J w`.
#[derive(Debug, Clone, PartialEq)]
pub struct Nominal {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Inertia diagonal, kg m^2.
    pub inertia_kg_m2: Vector3<f64>,
    /// Arm length (centre to motor), m.
    pub arm_length_m: f64,
    /// Yaw torque per thrust `k_Q / k_T`, m.
    pub kappa_m: f64,
    /// Per-rotor thrust map.
    pub thrust: ThrustMap,
    /// Full-scale PWM.
    pub pwm_full: f64,
}

impl Nominal {
    /// Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", BSc thesis,
    /// ETH Zurich, 2015 (listed by Bitcraze's "PWM to thrust" page): inertia diagonal
    /// (16.571710, 16.655602, 29.261652) e-6 kg m^2; thrust per rotor
    /// `T = 2.130295e-11 PWM^2 + 1.032633e-6 PWM + 5.484560e-4` N (PWM 0..65535, measured on a
    /// load cell, voltage not in the map); yaw torque `0.005964552 T + 1.563383e-5` N m (the
    /// constant is dropped: it cancels over the two pairs). Mass 0.027 kg (the Crazyflie 2.1's
    /// nominal mass) and arm 0.046 m (Bitcraze: 92 mm motor to motor diagonally). The values are
    /// quoted from the thesis as commonly reproduced; this crate did not re-derive them.
    pub fn forster_2015() -> Self {
        Nominal {
            mass_kg: 0.027,
            inertia_kg_m2: Vector3::new(16.571710e-6, 16.655602e-6, 29.261652e-6),
            arm_length_m: 0.046,
            kappa_m: 0.005964552,
            thrust: ThrustMap::PwmPolynomial { a: 5.484560e-4, b: 1.032633e-6, c: 2.130295e-11 },
            pwm_full: 65535.0,
        }
    }
}

impl AccelModel for Nominal {
    fn name(&self) -> &str {
        "nominal (Förster 2015)"
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        std::array::from_fn(|i| self.thrust.thrust_n(pwm[i], vbat_v, self.pwm_full))
    }
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        let total: f64 = thrusts_n.iter().sum();
        let lin = state.attitude * Vector3::new(0.0, 0.0, total / self.mass_kg)
            - Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        let (tx, ty) = roll_pitch_torques(thrusts_n, self.arm_length_m);
        let tau = Vector3::new(tx, ty, self.kappa_m * yaw_combination(thrusts_n));
        let w = state.body_rate_rad_s;
        let jw = self.inertia_kg_m2.component_mul(&w);
        let ang = (tau - w.cross(&jw)).component_div(&self.inertia_kg_m2);
        Accel { linear_world_m_s2: lin, angular_body_rad_s2: ang }
    }
}

/// Coefficients of the identified rotational model per body axis,
/// `w_dot_x = gain_x tau_x + gyro_x w_y w_z + bias_x`, `w_dot_y = gain_y tau_y + gyro_y w_z w_x +
/// bias_y`, `w_dot_z = gain_z Y + gyro_z w_x w_y + bias_z` with `Y = -T1 + T2 - T3 + T4`:
/// `gain_x = 1/Jxx`, `gain_y = 1/Jyy` (1/(kg m^2)), `gain_z = kappa / Jzz` (1/(kg m)); the
/// gyroscopic coefficients are `(Jyy - Jzz)/Jxx`, `(Jzz - Jxx)/Jyy`, `(Jxx - Jyy)/Jzz` when the
/// model is exact, fitted freely here; the biases (rad/s^2) absorb a centre-of-mass offset and
/// unequal motors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationalCoefficients {
    /// `1/Jxx`, `1/Jyy`, `kappa/Jzz`.
    pub gain: Vector3<f64>,
    /// Gyroscopic coefficients.
    pub gyro: Vector3<f64>,
    /// Constant angular accelerations, rad/s^2.
    pub bias_rad_s2: Vector3<f64>,
}

/// The identified model: `m a = R (sum T_i) e_z - m g e_z - R D R^T v`, `D = diag(d_h, d_h, d_z)`
/// (kg/s), thrusts lagged by `tau_motor`, rotation by [`RotationalCoefficients`].
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// Mass (given, not fitted), kg.
    pub mass_kg: f64,
    /// Per-rotor thrust map (in `x = PWM/pwm_full * V`).
    pub thrust: ThrustMap,
    /// Horizontal body drag `d_h`, kg/s.
    pub drag_h_kg_s: f64,
    /// Vertical body drag `d_z`, kg/s.
    pub drag_z_kg_s: f64,
    /// Motor time constant, s.
    pub motor_tau_s: f64,
    /// Motor lag order (1 or 2, see [`AccelModel::motor_order`]).
    pub motor_order: usize,
    /// Arm length (given), m.
    pub arm_length_m: f64,
    /// Rotational model.
    pub rotational: RotationalCoefficients,
    /// Full-scale PWM.
    pub pwm_full: f64,
}

impl AccelModel for Identified {
    fn name(&self) -> &str {
        "identified"
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        std::array::from_fn(|i| self.thrust.thrust_n(pwm[i], vbat_v, self.pwm_full))
    }
    fn motor_time_constant_s(&self) -> f64 {
        self.motor_tau_s
    }
    fn motor_order(&self) -> usize {
        self.motor_order
    }
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        let total: f64 = thrusts_n.iter().sum();
        let vb = state.attitude.inverse_transform_vector(&state.velocity_m_s);
        let drag_b = Vector3::new(self.drag_h_kg_s * vb.x, self.drag_h_kg_s * vb.y, self.drag_z_kg_s * vb.z);
        let force_b = Vector3::new(0.0, 0.0, total) - drag_b;
        let lin = state.attitude * force_b / self.mass_kg - Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        let (tx, ty) = roll_pitch_torques(thrusts_n, self.arm_length_m);
        let w = state.body_rate_rad_s;
        let c = &self.rotational;
        let ang = Vector3::new(
            c.gain.x * tx + c.gyro.x * w.y * w.z + c.bias_rad_s2.x,
            c.gain.y * ty + c.gyro.y * w.z * w.x + c.bias_rad_s2.y,
            c.gain.z * yaw_combination(thrusts_n) + c.gyro.z * w.x * w.y + c.bias_rad_s2.z,
        );
        Accel { linear_world_m_s2: lin, angular_body_rad_s2: ang }
    }
}
