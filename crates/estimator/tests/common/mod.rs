//! Shared test helpers: closed-form motions (state and derivative), and a flight loop that feeds
//! the sensor models' IMU and fixes to the filter.
#![allow(dead_code)] // each test file uses a part

use estimator::{Correction, Ekf, EkfState, Estimator, InitialBelief, Nominal};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use quad_dynamics::StateVector;
use quad_dynamics::rotation::euler_from_rotation;
use quad_dynamics::sensors::{Measurement, SensorState, Sensors};
use quad_dynamics::state::QuadState;

/// Gravity used by every test, m/s^2.
pub const G: f64 = 9.81;

/// The IMU (controller) rate of every test, Hz.
pub const IMU_HZ: f64 = 200.0;

/// `c0 + rate t + amp sin(w t + phase)` and its first two derivatives.
#[derive(Debug, Clone, Copy)]
pub struct Wave {
    pub c0: f64,
    pub rate: f64,
    pub amp: f64,
    pub w: f64,
    pub phase: f64,
}

impl Wave {
    pub const fn new(c0: f64, rate: f64, amp: f64, w: f64, phase: f64) -> Self {
        Self { c0, rate, amp, w, phase }
    }
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (s, c) = (self.w * t + self.phase).sin_cos();
        (
            self.c0 + self.rate * t + self.amp * s,
            self.rate + self.amp * self.w * c,
            -self.amp * self.w * self.w * s,
        )
    }
}

/// How the attitude moves.
#[derive(Debug, Clone, Copy)]
pub enum Attitude {
    /// `q(t) = q0 Exp(omega t)`: a constant body rate (the held-sample attitude step is exact).
    ConstantRate { q0: UnitQuaternion<f64>, omega: Vector3<f64> },
    /// ZYX Euler angles (roll, pitch, yaw), each a wave.
    Euler([Wave; 3]),
}

/// A closed-form motion: position waves per world axis and an attitude.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    pub position: [Wave; 3],
    pub attitude: Attitude,
}

/// The truth at a time: the plant state and its derivative, and the attitude as a quaternion.
pub struct Truth {
    pub x: StateVector,
    pub x_dot: StateVector,
    pub attitude: UnitQuaternion<f64>,
}

impl Motion {
    /// A smooth flight: 0.4-0.6 m sinusoids in the three axes (accelerations up to 0.3 m/s^2) and
    /// a constant body rate of (0.15, -0.1, 0.6) rad/s from a tilted start.
    pub fn smooth() -> Self {
        Self {
            position: [
                Wave::new(0.0, 0.0, 0.6, 0.7, 0.0),
                Wave::new(0.0, 0.0, 0.5, 0.6, 1.0),
                Wave::new(1.5, 0.0, 0.4, 0.8, 0.3),
            ],
            attitude: Attitude::ConstantRate {
                q0: UnitQuaternion::from_euler_angles(0.1, -0.05, 0.2),
                omega: Vector3::new(0.15, -0.1, 0.6),
            },
        }
    }

    /// A brisker figure (1 m sinusoids, accelerations up to 1.7 m/s^2) with Euler-angle waves
    /// (time-varying body rates): for the outdoor and bias tests.
    pub fn brisk() -> Self {
        Self {
            position: [
                Wave::new(0.0, 0.0, 1.5, 0.9, 0.0),
                Wave::new(0.0, 0.0, 1.0, 1.1, 1.0),
                Wave::new(2.0, 0.0, 0.5, 0.7, 0.3),
            ],
            attitude: Attitude::Euler([
                Wave::new(0.0, 0.0, 0.25, 1.3, 0.0),
                Wave::new(0.0, 0.0, 0.2, 1.1, 0.5),
                Wave::new(0.3, 0.0, 0.8, 0.4, 0.0),
            ]),
        }
    }

    /// A roll through 180 degrees and back: roll `1.65 (1 - cos(0.9 t))` (up to 3.3 rad = 189
    /// degrees at t = 3.49 s) with a small pitch and yaw motion.
    pub fn barrel_roll() -> Self {
        Self {
            position: [
                Wave::new(0.0, 0.0, 0.5, 0.7, 0.0),
                Wave::new(0.0, 0.0, 0.3, 0.9, 0.0),
                Wave::new(2.0, 0.0, 0.3, 0.5, 0.0),
            ],
            attitude: Attitude::Euler([
                Wave::new(1.65, 0.0, 1.65, 0.9, -std::f64::consts::FRAC_PI_2),
                Wave::new(0.0, 0.0, 0.15, 0.7, 0.0),
                Wave::new(0.0, 0.0, 0.3, 0.5, 0.0),
            ]),
        }
    }

    pub fn truth(&self, t: f64) -> Truth {
        let p = self.position.map(|w| w.eval(t));
        let pos = Vector3::new(p[0].0, p[1].0, p[2].0);
        let vel = Vector3::new(p[0].1, p[1].1, p[2].1);
        let acc = Vector3::new(p[0].2, p[1].2, p[2].2);
        let (attitude, euler, euler_dot, omega, omega_dot) = match self.attitude {
            Attitude::ConstantRate { q0, omega } => {
                let q = q0 * UnitQuaternion::from_scaled_axis(omega * t);
                let e = euler_from_rotation(q.to_rotation_matrix().matrix());
                let e_dot = quad_dynamics::rotation::euler_rates_matrix(&e) * omega;
                (q, e, e_dot, omega, Vector3::zeros())
            }
            Attitude::Euler(w) => {
                let a = w.map(|w| w.eval(t));
                let (f, th) = (a[0].0, a[1].0);
                let e = Vector3::new(a[0].0, a[1].0, a[2].0);
                let ed = Vector3::new(a[0].1, a[1].1, a[2].1);
                let edd = Vector3::new(a[0].2, a[1].2, a[2].2);
                let (sf, cf) = f.sin_cos();
                let (st, ct) = th.sin_cos();
                // omega = W(eta) eta_dot, omega_dot = W eta_ddot + W_dot eta_dot.
                let wm = Matrix3::new(1.0, 0.0, -st, 0.0, cf, sf * ct, 0.0, -sf, cf * ct);
                let (fd, thd) = (ed.x, ed.y);
                let wdot = Matrix3::new(
                    0.0,
                    0.0,
                    -ct * thd,
                    0.0,
                    -sf * fd,
                    cf * fd * ct - sf * st * thd,
                    0.0,
                    -cf * fd,
                    -sf * fd * ct - cf * st * thd,
                );
                let q = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
                (q, e, ed, wm * ed, wm * edd + wdot * ed)
            }
        };
        let x = QuadState { position: pos, velocity: vel, euler, omega, ..QuadState::default() }.to_vector();
        let x_dot = QuadState {
            position: vel,
            velocity: acc,
            euler: euler_dot,
            omega: omega_dot,
            ..QuadState::default()
        }
        .to_vector();
        Truth { x, x_dot, attitude }
    }
}

/// The true nominal state of a flight at a time (biases from the sensor state).
pub fn true_nominal(truth: &Truth, ss: &SensorState) -> Nominal {
    let s = QuadState::from_vector(&truth.x);
    Nominal {
        position: s.position,
        velocity: s.velocity,
        attitude: truth.attitude,
        accel_bias: ss.accel_bias(),
        gyro_bias: ss.gyro_bias(),
    }
}

/// What a flight step shows to its observer.
pub struct Step<'a> {
    pub k: usize,
    pub t: f64,
    pub state: &'a EkfState,
    pub truth: Nominal,
    pub corrections: &'a [Correction],
}

/// Flies `motion` for `duration_s` at [`IMU_HZ`]: at each tick the IMU sample goes to `predict`,
/// every due fix to `correct`, then `observe` sees the filter and the truth.
pub fn fly(
    ekf: &Ekf,
    sensors: &Sensors,
    motion: &Motion,
    seed: u64,
    duration_s: f64,
    belief: impl FnOnce(&Nominal) -> InitialBelief,
    mut observe: impl FnMut(&Step<'_>),
) -> EkfState {
    let mut ss = sensors.start(seed);
    let n = (duration_s * IMU_HZ).round() as usize;
    let truth0 = motion.truth(0.0);
    let mut st = ekf.init(&belief(&true_nominal(&truth0, &ss)));
    let mut fixes = Vec::with_capacity(sensors.max_fixes_per_call());
    let mut corrections = Vec::with_capacity(4);
    for k in 0..=n {
        let t = k as f64 / IMU_HZ;
        let tr = motion.truth(t);
        let imu = sensors.imu(&mut ss, t, &tr.x, &tr.x_dot, G);
        ekf.predict(&mut st, &imu);
        fixes.clear();
        corrections.clear();
        sensors.measure(&mut ss, t, &tr.x, &mut fixes);
        for m in &fixes {
            corrections.push(ekf.correct(&mut st, m));
        }
        observe(&Step { k, t, state: &st, truth: true_nominal(&tr, &ss), corrections: &corrections });
    }
    st
}

/// A belief equal to the truth with zero biases (the filter must find them).
pub fn truth_without_biases(t: &Nominal) -> InitialBelief {
    InitialBelief {
        t: 0.0,
        position: t.position,
        velocity: t.velocity,
        attitude: t.attitude,
        accel_bias: Vector3::zeros(),
        gyro_bias: Vector3::zeros(),
    }
}

/// Is `m` a motion-capture fix?
pub fn is_pose(m: &Measurement) -> bool {
    matches!(m, Measurement::Pose(_))
}
