//! # flight
//!
//! The world a quadcopter controller flies in, and nothing that runs a study: reference
//! trajectories with their derivatives ([`trajectory`]: the paper's star, waypoints, circle,
//! figure-eight, hover), the conditions of a flight ([`conditions`]: the true state or an EKF on
//! simulated sensors, wind and turbulence, model mismatch), the closed loop of a controller and
//! the plant with the estimator in it ([`fly_in`] and its variants, [`Flight`]), the paper's metrics and the crash limits, the
//! experiment config ([`config`]), the bundled controller files ([`controllers`]), the quadcopter
//! PINN on a path and its plan as a controller ([`pinn`]), how a PINN is trained ([`training`]),
//! and rotor-command replay ([`replay`]).
//!
//! It does no IO: texts come in, results go out as values (or into a given `Write`). The studies
//! built on it (the main job, the ablation grid, the robustness study, tuning) are the
//! `experiments` crate's.
//!
//! Fly the bundled tuned PID along the paper's star and read its errors:
//!
//! ```
//! use control_pid::AnyController;
//! use flight::config::ExperimentConfig;
//! use flight::controllers::bundled_controller;
//! use flight::conditions::Conditions;
//! use flight::trajectory::Path;
//! use quad_dynamics::Vehicle;
//!
//! let cfg = ExperimentConfig::star();
//! let path = Path::new(&cfg.trajectory)?;
//! let vehicle = Vehicle::paper();
//! let opts = cfg.sim.options();
//! let pid = AnyController::from_toml(bundled_controller("pid-tuned").unwrap(), &vehicle, 1.0 / opts.tick_hz)?;
//! let f = flight::fly_in(&pid, &vehicle, &path, &opts, &Conditions::default(), 0)?;
//! assert!(f.crash.is_none());
//! assert!(f.metrics.position_mae() < 0.05, "{}", f.metrics.position_mae()); // m, mean over x, y, z
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod conditions;
pub mod config;
pub mod controllers;
mod error;
mod fly;
pub mod pinn;
pub mod replay;
pub mod rl;
pub mod training;
pub mod trajectory;

pub use error::{ReplayError, RunError};
pub use fly::{
    AXES, AxisErrors, Crash, CrashLimits, CrashReason, EstimationErrors, Flight, InLoopState, Metrics,
    Perturbation, RotorUse, Tracker, desired_at, fly, fly_controller, fly_controller_in, fly_in, fly_stepped,
    fly_with, is_clean,
};
