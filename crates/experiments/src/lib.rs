//! # experiments
//!
//! The studies of quadpinn, built on the flight world of the `flight` crate: the rows of the
//! tables ([`bench`](mod@bench): a baseline's flight, a PINN's training and flight), the main job
//! ([`main_job`], `quadpinn run`), the ablation grid of the paper's Tables 1-8 with resume and
//! shards, its report and the paper's numbers ([`grid`]), the robustness study ([`robust`]), gain
//! tuning ([`tune`]), rotor-command replay into files ([`replay`]) and the optimizer table
//! ([`optbench`]); with the pieces they share: atomic result files ([`store`]), SVG figures
//! ([`figures`]) and the report pages ([`html`]). Only this crate, the command line and xtask write files.
//!
//! The main job on a small recipe: the tuned PID and one PINN trained with Adam, flown on the star.
//!
//! ```
//! use experiments::main_job::{markdown, run};
//! use flight::config::{ExperimentConfig, RunOptimizer};
//! use quad_dynamics::Vehicle;
//!
//! let mut cfg = ExperimentConfig::star();
//! cfg.run.controllers = vec!["pid-tuned".into()];
//! cfg.run.optimizers = vec![RunOptimizer::Adam];
//! (cfg.run.epochs, cfg.run.points, cfg.run.hidden, cfg.run.lbfgs_iters) = (20, 16, vec![8], 0);
//! let rows = run(&cfg, &Vehicle::paper(), &|_| None, &|_| {})?;
//! // Two controllers, ideal and in the config's [conditions]; the PINN there also around the
//! // cascade tuned for them (`[run] pinn_realistic_cascade`, pid-realistic in configs/star.toml).
//! assert_eq!(rows.len(), 2 * 2 + 1);
//! assert!(rows[4].model.ends_with(" in pid-realistic"));
//! assert!(markdown(&rows).contains("| PID (pid-tuned) | ideal |"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod bench;
pub mod figures;
pub mod grid;
pub mod html;
pub mod learned;
pub mod main_job;
pub mod optbench;
pub mod replay;
pub mod robust;
pub mod store;
pub mod tune;
