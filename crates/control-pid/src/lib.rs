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

pub mod cascade;
pub mod controller;
pub mod error;
pub mod flatness;
pub mod fopid;
pub mod pid;

pub use cascade::{Cascade, CascadeCommand, CascadeState, Feedforward, LoopKind, RawCascade};
pub use controller::{Controller, LoopController, LoopState, Setpoint};
pub use error::{ControlError, FieldError};
pub use flatness::{FlatModel, FlatOutput, FlatState, flat_state};
pub use fopid::{FoPid, FoPidConfig, FoPidState};
pub use pid::{AntiWindup, Pid, PidConfig, PidState};
