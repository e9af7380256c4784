//! # quad-dynamics
//!
//! The nonlinear quadcopter plant of *Physics-Aware Machine Learning Approach for High-Precision
//! Quadcopter Dynamics Modeling* (Drones 2025, 9(3), 187), section 2.1, with what a simulator of
//! the field needs around it: full rotation and Euler kinematics matrices, rigid-body rotational
//! dynamics with inertia coupling and the rotors' gyroscopic torque, thrust `b w^2` and drag torque
//! `c w^2`, rotor speed limits, motor dynamics (none, first or second order), quadratic
//! aerodynamic drag, wind, X and plus layouts, a mixer, three integrators and a simulation loop.
//!
//! Frames: world ENU (z up), body FLU, ZYX Euler angles. Units: SI. See docs/dynamics.md for the
//! equations as implemented.
//!
//! ```
//! use quad_dynamics::{Quadcopter, Rk4, SimOptions, Vehicle, Wind, simulate};
//! use nalgebra::Vector3;
//!
//! let plant = Quadcopter::new(Vehicle::paper());
//! let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.5));
//! let hover = plant.vehicle().hover_speed();
//! let opts = SimOptions { duration_s: 1.0, ..SimOptions::default() };
//! // Hold the hover speed: the vehicle stays where it is.
//! let traj = simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |_t, _x| [hover; 4])?;
//! let last = traj.samples.last().unwrap();
//! assert!((last.state[2] - 1.5).abs() < 1e-12);
//! # Ok::<(), quad_dynamics::DynamicsError>(())
//! ```
//!
//! The crate does no IO: parsing text (TOML) is the furthest it goes.

pub mod error;
pub mod integrate;
pub mod mixer;
pub mod params;
pub mod plant;
pub mod rotation;
pub mod sensors;
pub mod sim;
pub mod state;
pub mod stepped;
pub mod turbulence;
pub mod vehicle_faults;
pub mod wind;

pub use error::{DynamicsError, FieldError};
pub use integrate::{AnyIntegrator, DormandPrince, Euler, Integrator, IntegratorMemory, OdeState, Rk4};
pub use mixer::{MixOutput, Mixer};
pub use params::{Layout, MotorModel, Vehicle};
pub use plant::{Plant, Quadcopter, RotorCommand};
pub use sensors::{
    BaroFix, GnssFix, ImuDelta, ImuSample, MagFix, Measurement, PoseFix, SensorState, Sensors, SensorsConfig,
};
pub use sim::{
    RotorSchedule, Sample, SimOptions, Tick, Trajectory, integrate_held, simulate, simulate_observed,
};
pub use state::{QuadState, STATE_DIM, StateVector};
pub use stepped::{PlantRun, SteppedPlant, simulate_stepped};
pub use turbulence::{DrydenField, DrydenParams, DrydenScales, Severity};
pub use vehicle_faults::VehicleFaults;
pub use wind::{Wind, WindConfig};
