//! # experiments
//!
//! The top of the quadpinn stack: what the `quadpinn` program and `cargo xtask` run. Trajectories
//! ([`trajectory`]: the paper's star, waypoints, circle, figure-eight, hover), flights of a
//! controller cascade with the paper's metrics ([`flight`]), gain tuning ([`tune`]), the
//! quadcopter PINN on a trajectory and its plan as a controller ([`pinn`]), the rows of the tables
//! and the main job ([`run`]), the ablation grid of the paper's Tables 1-8 with resume and shards
//! ([`grid`]) and its report beside the paper's numbers ([`report`], [`paper`]), SVG figures
//! ([`figures`]), the optimizer table ([`optbench`]) and rotor-command replay ([`replay`]).
//!
//! ```
//! use experiments::replay::{parse_rotor_csv, replay, write_trajectory_csv};
//! use quad_dynamics::{AnyIntegrator, Rk4, SimOptions, Vehicle};
//!
//! let schedule = parse_rotor_csv("t_start,w1,w2,w3,w4\n0,530,530,530,530\n", "inline.csv")?;
//! let opts = SimOptions { duration_s: 1.0, ..SimOptions::default() };
//! let traj = replay(&Vehicle::paper(), &schedule, &AnyIntegrator::Rk4(Rk4), &opts)?;
//! assert!(traj.samples.last().unwrap().state[2] > 0.0); // faster than hover: it climbs
//! let mut csv = Vec::new();
//! write_trajectory_csv(&mut csv, &traj)?;
//! assert!(csv.starts_with(b"t,x,y,z,roll,pitch,yaw,vx,vy,vz,p,q,r\n"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod conditions;
pub mod config;
pub mod error;
pub mod figures;
pub mod flight;
pub mod grid;
pub mod optbench;
pub mod paper;
pub mod pinn;
pub mod replay;
pub mod report;
pub mod robust;
pub mod run;
pub mod store;
pub mod trajectory;
pub mod tune;

pub use error::ExperimentError;
