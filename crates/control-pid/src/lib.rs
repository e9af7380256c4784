//! # control-pid
//!
//! Discrete PID and fractional-order PID controllers and the quadcopter control cascade of the
//! reference simulator, with the differential-flatness feedforward that makes it PID+FF.
//!
//! - [`Controller`]: reference and measurement in, command out; parameters immutable after
//!   validation, history in an explicit state; `Clone + Send`.
//! - [`Pid`]: derivative on the measurement with a first-order filter, clamping or
//!   back-calculation anti-windup, output limits, bumpless initialisation.
//! - [`FoPid`]: `Kp + Ki s^-lambda + Kd s^mu` by Grunwald-Letnikov with a short memory (ring
//!   buffers, no allocation per step); the integral part is an exact running integral followed by
//!   a derivative of order `1 - lambda`, so `lambda = mu = 1` is exactly [`Pid`].
//! - [`Cascade`]: position P -> velocity PID -> attitude -> attitude P -> rate PID -> mixer, any
//!   loop PID or FoPid, flatness feedforward optional ([`flatness`]).
//! - [`Geometric`]: the geometric tracking controller on SE(3) (Lee, Leok and McClamroch 2010) with
//!   the flatness feedforward of the reference ([`se3`]).
//! - [`Lqr`]: an LQR (optionally LQI) about hover, its gain from the continuous algebraic Riccati
//!   equation ([`riccati`]) of the hover model.
//! - [`Mpc`]: nonlinear model-predictive control by real-time iteration (one Gauss-Newton QP
//!   per tick, condensed, input bounds by an active-set solver) on any [`quad_dynamics::Plant`]
//!   model of the vehicle ([`mpc`]).
//! - [`AnyController`]: any of the four from a controller file (its `controller` key), and
//!   [`mix_prioritised`]: rotor allocation that gives up yaw, then thrust, before roll and pitch.
//!
//! ```
//! use control_pid::{Controller, Pid, PidConfig, Setpoint};
//!
//! // A PI loop on the first-order plant y' = -y + u, sampled at 10 ms.
//! let pid = Pid::new(PidConfig { kp: 2.0, ki: 2.0, dt_s: 0.01, ..PidConfig::default() })?;
//! let (mut state, mut y) = (pid.init(&0.0), 0.0);
//! for _ in 0..2000 {
//!     let u = pid.update(&mut state, &Setpoint::from(1.0), &y);
//!     y += 0.01 * (-y + u);
//! }
//! assert!((y - 1.0).abs() < 1e-6); // integral action: no steady-state error
//! # Ok::<(), control_pid::ControlError>(())
//! ```

pub mod any;
pub mod cascade;
pub mod controller;
pub mod error;
pub mod flatness;
pub mod fopid;
pub mod landing;
pub mod lqr;
pub mod mpc;
pub mod pid;
pub mod riccati;
pub mod saturation;
pub mod se3;

pub use any::{AnyController, AnyControllerState, RawController};
pub use cascade::{Cascade, CascadeCommand, CascadeState, Feedforward, LoopKind, RawCascade};
pub use controller::{Controller, ControllerKind, LoopController, LoopState, Setpoint};
pub use error::{ControlError, FieldError};
pub use flatness::{FlatModel, FlatOutput, FlatState, flat_state};
pub use fopid::{FoPid, FoPidConfig, FoPidState};
pub use landing::{Landing, LandingConfig};
pub use lqr::{Lqr, LqrState, RawLqr};
pub use mpc::{Mpc, MpcState, MpcStats, RawMpc};
pub use pid::{AntiWindup, Pid, PidConfig, PidState};
pub use saturation::{Allocation, mix_prioritised};
pub use se3::{Geometric, RawGeometric, Se3State};
