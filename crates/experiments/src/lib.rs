//! # experiments
//!
//! The top of the quadpinn stack: what the `quadpinn` program and `cargo xtask` run. So far it
//! replays logged rotor commands through the plant ([`replay`]) and tabulates the optimizers on
//! classical test functions ([`optbench`]); later issues add the star
//! trajectory, the controllers' flights, the metrics, the tables and the ablation grid.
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
pub mod run;
pub mod store;
pub mod trajectory;
pub mod tune;

pub use error::ExperimentError;
