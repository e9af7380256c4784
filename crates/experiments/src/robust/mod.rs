//! The robustness study (`quadpinn robust`): every controller flown under a list of conditions
//! (sensors and an EKF in the loop, turbulence, model mismatch) times M seeds, plus sweeps of one
//! parameter (turbulence intensity, mass error).
//!
//! A study file (configs/robust.toml, compiled in) is an experiment config (`[trajectory]`,
//! `[sim]`, `[run]`: the baselines, the PINN optimizers and their training) plus `[study]` (seeds,
//! crash limits), a list of `[[condition]]` tables (each a `[conditions]` section with a `name`)
//! and `[[sweep]]` tables (a base condition, a parameter and its values; each value becomes a
//! condition named `SWEEP=VALUE`).
//!
//! The PINN controllers are trained once, on the nominal vehicle in the ideal world, and then flown
//! in every condition without retraining: the paper's claim that the PINN controller is "more
//! adaptive" than model-based ones, tested. Seed `k` of every condition and controller is the
//! flight seed `study.base_seed + k` (common random numbers: the controllers meet the same noise
//! and the same gusts, so their differences are paired).
//!
//! Results go to one directory: `study.toml` (the resolved study), `pinns/OPT.json` (the training
//! row) and `weights/OPT.txt`, and `flights/ID.json` ([`FlightRecord`]), each written atomically;
//! an existing record means a finished flight (checked to be its unit's on resume), so a study
//! stopped at any point continues with `resume`. Flights run in parallel on a rayon pool, each on
//! one thread; flight records hold no wall times, so any `jobs` gives byte-identical flight files. A crash (ground contact, tilt beyond the
//! limit, position error beyond the limit, a non-finite state) is the outcome of a flight, not an
//! error of the program. (The flight records are byte-identical for any `jobs`; the PINN's
//! training record keeps its wall time, and each invocation writes `invocation-T.json` with its
//! git revision, jobs and wall time.)

mod config;
mod run;
mod study;

pub mod report;

pub use config::{ROBUST_TOML, RobustConfig, StudyConfig, SweepConfig, SweepParameter};
pub use run::{PinnRecord, RobustOptions, StudyEvent, load, run_study};
pub use study::{ControllerId, FlightOutcome, FlightRecord, FlightUnit, Study, StudyCondition};

pub use crate::store::StudyError;
use crate::store::invalid;
