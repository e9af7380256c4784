//! # sysid
//!
//! System identification of a quadcopter (a Crazyflie 2.1, 27 g) from flight logs read by
//! [`flightlog`]: the thrust map, linear body drag, the rotational model and a motor lag, by
//! linear least squares with standard errors and 95 % confidence intervals, and an evaluation of
//! acceleration models on held-out flights. The crate does no file IO.
//!
//! ## Pipeline
//!
//! 1. [`Signals::from_log`] ([`signals`]): resample at 100 Hz, time-align the onboard streams with
//!    Vicon (lag estimated per flight from gyro vs Vicon body rate), differentiate velocity and
//!    gyro, select airborne unsaturated rows.
//! 2. [`identify`] ([`fit`]): thrust map + vertical drag, horizontal drag, rotation, motor lag.
//! 3. [`evaluate`] ([`eval`]): one-step and k-step errors of any [`AccelModel`] ([`models`]):
//!    [`ConstantVelocity`], [`Nominal`] (Förster 2015), [`Identified`].
//! 4. [`evaluate_protocol`] ([`protocol`]): the nano-drone identification benchmark's protocol,
//!    open-loop full-state rollouts of 50 steps from every valid start point, scored at
//!    h = 1, 10, 25, 50 against the naive and physics rows; [`fit_output_error`]
//!    ([`output_error`]) fits the rotation to that multi-step error.
//!
//! ## Models, units and frames
//!
//! World frame z up, body x forward, y left, z up, `R` body -> world, `g = 9.80665 m/s^2`. Rotor
//! `i` (M1 front right, M2 rear right, M3 rear left, M4 front left, on the diagonals at the arm
//! length `l`, 0.046 m by default) has thrust `T_i` (N) from its PWM (0..65535) and the battery
//! voltage `V` through `x_i = PWM_i / 65535 * V` (V):
//!
//! ```text
//! thrust     T_i = k_T x_i^2                 or  T_i = a + b x_i + c x_i^2
//! motor lag  tau_m dT_i/dt = T_i,ss - T_i    (first order, on the thrust)
//! linear     m a = R (sum T_i) e_z - m g e_z - R D R^T v,     D = diag(d_h, d_h, d_z)  [kg/s]
//! torques    tau_x = l/sqrt2 (-T1 - T2 + T3 + T4),  tau_y = l/sqrt2 (-T1 + T2 + T3 - T4),
//!            tau_z = kappa (-T1 + T2 - T3 + T4),    kappa = k_Q / k_T  [m]
//! rotation   J w_dot + w x J w = tau,  J = diag(Jxx, Jyy, Jzz)  [kg m^2]
//! ```
//!
//! The identified rotation is fitted in the inverse form
//! `w_dot_x = (1/Jxx) tau_x + g_x w_y w_z + b_x` (likewise y; z with `kappa/Jzz` and `Y = -T1 + T2
//! - T3 + T4`); only `Jxx/l`, `Jyy/l` and `kappa/Jzz` are identifiable (see [`fit`]).
//!
//! ## Findings on the NanoBench flights (example `nanobench`)
//!
//! * The IMU (gyro) lags Vicon by only -2..+12 ms on most flights; the PWM leads the Vicon
//!   body-z acceleration by an effective 8-75 ms (motor response included). A first-order motor
//!   lag on top of that is not identified: the roll/pitch CV error is lowest at 0 ms, the thrust
//!   CV error at 10 ms, and both stay within 1 % of their minimum from 0 to 30 ms.
//! * Thrust: `a + b x + c x^2` beats `k_T x^2` by about 17 % in leave-one-flight-out error;
//!   `d_z` is not distinguishable from zero; `d_h` is well determined (about 0.011 kg/s).
//! * Rotation: the gains `1/Jxx`, `1/Jyy` come out 7-20 times below the literature inverse
//!   inertia and the rotational model barely beats predicting zero: in closed loop the
//!   differential PWM is the attitude controller's reaction to the measured rates, and the
//!   differentiated 100 Hz gyro is dominated by vibration noise, so the inertia is not
//!   identifiable from these logs (errors-in-variables and feedback bias the gains towards 0).
//! * The literature (Förster) thrust map in raw PWM gives about twice the weight at the logged
//!   hover PWM (86 %): the logged command is not the one of Förster's test stand.
//!
//! ## Example (synthetic data)
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3};
//! use sysid::{AccelModel, ConstantVelocity, FitOptions, Signals, ThrustForm, identify};
//!
//! // A synthetic flight: hovering attitudes, commands around hover, exact accelerations.
//! let (k_t, m, n) = (0.0075, 0.027, 400);
//! let mut sig = Signals::synthetic_empty("demo", 0.01, n);
//! for k in 0..n {
//!     let s = k as f64;
//!     let pwm: [f64; 4] = std::array::from_fn(|i| 50_000.0 + 4000.0 * (0.07 * s + i as f64).sin());
//!     let v = 3.7;
//!     let q = UnitQuaternion::from_euler_angles(0.1 * (0.05 * s).sin(), 0.1 * (0.03 * s).cos(), 0.0);
//!     let total: f64 = pwm.iter().map(|u| k_t * (u / 65535.0 * v).powi(2)).sum();
//!     sig.pwm[k] = pwm;
//!     sig.vbat_v[k] = v;
//!     sig.attitude[k] = q;
//!     sig.accel_world_m_s2[k] = q * Vector3::new(0.0, 0.0, total / m) - Vector3::new(0.0, 0.0, 9.80665);
//!     sig.velocity_m_s[k] = Vector3::new(0.3 * (0.02 * s).sin(), 0.0, 0.0);
//!     sig.body_rate_rad_s[k] = Vector3::new((0.11 * s).sin(), (0.13 * s).cos(), (0.05 * s).sin()) * 0.2;
//! }
//! let opts = FitOptions { form: ThrustForm::Quadratic, motor_tau_grid_s: vec![0.0], ..Default::default() };
//! let id = identify(&[sig], &opts)?;
//! assert!((id.thrust_params[0].value - k_t).abs() < 1e-9); // noise-free: exact
//! assert_eq!(id.thrust_params[0].name, "k_T");
//! let state = sysid::State {
//!     position_m: Vector3::zeros(),
//!     velocity_m_s: Vector3::zeros(),
//!     attitude: UnitQuaternion::identity(),
//!     body_rate_rad_s: Vector3::zeros(),
//! };
//! assert_eq!(ConstantVelocity.predict(&state, &[0.0; 4], 4.0).linear_world_m_s2, Vector3::zeros());
//! # Ok::<(), sysid::SysIdError>(())
//! ```

// The signals are parallel per-row vectors indexed together; index loops read clearer here.
#![allow(clippy::needless_range_loop)]

pub mod accel_plant;
pub mod error;
pub mod eval;
pub mod fit;
pub mod hybrid;
pub mod lstsq;
pub mod models;
pub mod multistep;
pub mod output_error;
pub mod plant;
pub mod protocol;
pub mod signals;
pub mod vehicle;

pub use accel_plant::{AccelPlant, CommandMap};
pub use error::SysIdError;
pub use eval::{AttitudeMode, Metrics, TEST_FLIGHTS, TRAIN_FLIGHTS, evaluate, table};
pub use fit::{FitOptions, Identification, ThrustForm, ThrustTarget, identify};
pub use hybrid::{Hybrid, HybridConfig, HybridReport, HybridStop, VALIDATION_FLIGHTS, train_hybrid};
pub use lstsq::{LinearFit, Param, Z_95, solve};
pub use models::{
    Accel, AccelModel, ConstantVelocity, GRAVITY_M_S2, Identified, Nominal, RotationalCoefficients, State,
    ThrustMap, filtered_thrusts,
};
pub use multistep::{MultiStep, MultiStepConfig, MultiStepReport, Variant, train_multistep};
pub use output_error::{AxisModel, OutputError, OutputErrorOptions, fit_output_error};
pub use plant::{FlightModel, Rotation};
pub use protocol::{ModelScores, Predictor, Scores, evaluate_protocol};
pub use signals::{LagOption, SignalOptions, Signals};
pub use vehicle::{FieldSource, Source, VehicleFit, VehicleOptions, fit_options_for, to_vehicle};
