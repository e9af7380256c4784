//! The rows of the tables. [`Bench`] makes a row: a baseline controller's flight, or a PINN's
//! training and its flight as a controller; the main job ([`crate::main_job`]), the ablation grid
//! ([`crate::grid`]) and the robustness study ([`crate::robust`]) are all made of it.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use control_pid::{AnyController, Cascade, ControllerKind};
use flight::conditions::Conditions;
use flight::config::{RunConfig, RunOptimizer};
use flight::pinn::{PinnController, PinnOptions, Plan, PlanErrors, plan_errors};
use flight::training::{Refined, SweepSettings, Training, sweep, train_pinn};
use flight::trajectory::Path;
use flight::{Crash, EstimationErrors, Metrics, RunError, fly_controller_in, fly_in};
use pinn_core::TrainStop;
use quad_dynamics::{SimOptions, Trajectory, Vehicle};
use serde::{Deserialize, Serialize};

/// How a row ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Trained (PINN rows) and flown to the end.
    Ok,
    /// Training diverged (see the status for the epoch and the reason); nothing was flown.
    Diverged,
    /// The stability sweep found no stable learning rate; nothing was trained.
    NoStableRate,
    /// The flight stopped (a non-finite state).
    FlightFailed,
    /// Trained without diverging but stuck: its plan travels less than [`PLATEAU_MOTION_RATIO`]
    /// of the reference's path (it stands still or parks at a fixed point). Flown and recorded,
    /// but kept out of the means and counted like a divergence.
    Plateau,
}

/// Below this [`PlanErrors::motion_ratio`] a trained plan is a [`Outcome::Plateau`].
pub const PLATEAU_MOTION_RATIO: f64 = 0.1;

/// Wall times of a row, s. The only fields of a row that differ between two runs of the same
/// config.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Training (and, in `quadpinn run`, its stability sweep).
    pub train_s: f64,
    /// The flight.
    pub flight_s: f64,
}

/// One row of the tables.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRow {
    /// `PID (pid-tuned)`, `PINN (Adam)`, ...
    pub model: String,
    /// The conditions of the flight (`ideal`, or the name of the config's `[conditions]`).
    #[serde(default = "ideal")]
    pub condition: String,
    /// How it ended.
    pub outcome: Outcome,
    /// `ok`, or what went wrong (`diverged at epoch 2 (...)`).
    pub status: String,
    /// Learning rate used (PINN rows).
    pub lr: Option<f64>,
    /// Epochs trained (PINN rows).
    pub epochs_run: usize,
    /// The lowest training loss and its epoch (PINN rows).
    pub best_loss: Option<(f64, usize)>,
    /// Flight metrics (absent when nothing was flown).
    pub metrics: Option<Metrics>,
    /// Plan errors against the reference (PINN rows).
    pub plan: Option<PlanErrors>,
    /// The first crash-limit violation of the flight, if any.
    #[serde(default)]
    pub crash: Option<Crash>,
    /// How far the estimate the controller flew on was from the truth (EKF in the loop).
    #[serde(default)]
    pub estimation: Option<EstimationErrors>,
    /// Wall times.
    pub timing: Timing,
    /// Back-offs of a tuned training: the epoch of each divergence and the rate from then on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub backoffs: Vec<(usize, f64)>,
    /// The L-BFGS stage after the optimizer, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lbfgs: Option<LbfgsRecord>,
    /// The flown trajectory.
    #[serde(skip)]
    pub record: Option<Trajectory>,
    /// The trained network as a weights file (`pinn_core::weights`), for PINN rows that trained.
    #[serde(skip)]
    pub weights: Option<String>,
}

fn ideal() -> String {
    "ideal".into()
}

/// What an L-BFGS stage did (`pinn_core::RefineOutcome` without the weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LbfgsRecord {
    /// Iterations.
    pub iterations: usize,
    /// Loss-and-gradient evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop: String,
}

impl RunRow {
    /// Whether a PINN row trained to the end, plateau included (its flight may still have failed).
    pub fn trained(&self) -> bool {
        matches!(self.outcome, Outcome::Ok | Outcome::FlightFailed | Outcome::Plateau)
    }

    pub(crate) fn unflown(
        model: String,
        outcome: Outcome,
        status: String,
        lr: Option<f64>,
        train_s: f64,
    ) -> Self {
        Self {
            model,
            condition: ideal(),
            outcome,
            status,
            lr,
            epochs_run: 0,
            best_loss: None,
            metrics: None,
            plan: None,
            crash: None,
            estimation: None,
            timing: Timing { train_s, flight_s: 0.0 },
            backoffs: Vec::new(),
            lbfgs: None,
            record: None,
            weights: None,
        }
    }
}

/// What a run reports as it goes.
#[derive(Debug, Clone)]
pub enum RunProgress {
    /// A phase starts.
    Phase(String),
    /// A training epoch finished.
    Epoch {
        /// The training's optimizer (the trainings of a run go side by side, one per optimizer).
        optimizer: RunOptimizer,
        /// Epoch.
        epoch: usize,
        /// Of.
        total: usize,
        /// Loss.
        loss: f64,
    },
}

/// The flight of a trajectory by the baselines and the PINN controller: everything the rows of
/// `quadpinn run` and of the ablation grid are made of.
#[derive(Debug, Clone, Copy)]
pub struct Bench<'a> {
    /// The vehicle (plant and PINN model).
    pub vehicle: &'a Vehicle,
    /// The reference.
    pub path: &'a Path,
    /// Simulation options.
    pub sim: &'a SimOptions,
    /// The cascade the PINN controller closes.
    pub pinn_cascade: &'a Cascade,
    /// The conditions of the flights (seed 0 for the baselines, the training seed for a PINN).
    pub conditions: &'a Conditions,
}

impl Bench<'_> {
    /// Flies a baseline controller; the model name says PID, FOPID, PID+FF, SE(3) or LQR.
    pub fn baseline(&self, name: &str, controller: &AnyController) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let f = fly_in(controller, self.vehicle, self.path, self.sim, self.conditions, 0)?;
        Ok(RunRow {
            model: format!("{} ({name})", baseline_kind(name, controller)),
            condition: self.conditions.config.label(),
            outcome: Outcome::Ok,
            status: "ok".into(),
            lr: None,
            epochs_run: 0,
            best_loss: None,
            metrics: Some(f.metrics),
            plan: None,
            crash: f.crash,
            estimation: f.estimation,
            timing: Timing { train_s: 0.0, flight_s: t0.elapsed().as_secs_f64() },
            backoffs: Vec::new(),
            lbfgs: None,
            record: Some(f.record),
            weights: None,
        })
    }

    /// `row` (an ideal-world row that flew) flown again under `conditions` with `seed`: a baseline
    /// by its controller, a PINN by its trained network (never retrained). A failed flight is a row
    /// with its outcome.
    pub fn again_in(
        &self,
        row: &RunRow,
        controller: Option<&AnyController>,
        conditions: &Conditions,
        seed: u64,
    ) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let (v, p, o) = (self.vehicle, self.path, self.sim);
        let flight = match (controller, &row.weights) {
            (Some(c), _) => fly_in(c, v, p, o, conditions, seed),
            (None, Some(w)) => {
                let controller = PinnController::from_weights(w, v, p, o.tick_hz, self.pinn_cascade.clone())?;
                fly_controller_in(&controller, v, p, o, conditions, seed)
            }
            (None, None) => return Ok(RunRow { condition: conditions.config.label(), ..row.clone() }),
        };
        let mut again = RunRow {
            condition: conditions.config.label(),
            timing: Timing { train_s: 0.0, flight_s: 0.0 },
            weights: None,
            ..row.clone()
        };
        match flight {
            Ok(f) => {
                again.metrics = Some(f.metrics);
                again.crash = f.crash;
                again.estimation = f.estimation;
                again.record = Some(f.record);
            }
            Err(e) => {
                again.outcome = Outcome::FlightFailed;
                again.status = format!("the flight stopped: {e}");
                again.metrics = None;
                again.crash = None;
                again.estimation = None;
                again.record = None;
            }
        }
        again.timing.flight_s = t0.elapsed().as_secs_f64();
        Ok(again)
    }

    /// Trains the PINN of `opts` as `training` says (then refines it with L-BFGS in f64 if asked)
    /// and flies it as a controller. A diverged training or a failed flight is a row with its
    /// outcome, not an error.
    pub fn pinn(
        &self,
        opts: &PinnOptions,
        training: &Training,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<RunRow, RunError> {
        let model = training.model();
        let t0 = Instant::now();
        // Nothing stops a row's training but its own end.
        let never = AtomicBool::new(false);
        let t = train_pinn(self.vehicle, self.path, opts, training, &never, progress)?;
        let out = &t.first;
        let lr = Some(training.lr);
        let backoffs = out.backoffs.iter().map(|b| (b.epoch, b.scale * training.lr)).collect();
        // The back-offs' reasons go into the status (the records keep epoch and rate).
        let backed_off: String = out
            .backoffs
            .iter()
            .map(|b| {
                format!(
                    "; backed off at epoch {} ({}) to lr {:.2e}",
                    b.epoch,
                    b.reason,
                    b.scale * training.lr
                )
            })
            .collect();
        if let TrainStop::Diverged { epoch, .. } = &out.stop {
            // Recorded as diverged: no plan is flown from a run that diverged.
            let train_s = t0.elapsed().as_secs_f64();
            let status = format!("{}{backed_off}", out.stop);
            let mut row = RunRow::unflown(model, Outcome::Diverged, status, lr, train_s);
            row.epochs_run = *epoch;
            row.best_loss = out.best.0.is_finite().then_some(out.best);
            row.backoffs = backoffs;
            return Ok(row);
        }
        let done = TrainedRow {
            model,
            lr,
            epochs_run: out.history.len(),
            best: t.best(),
            backoffs,
            t0,
            seed: training.seed,
        };
        let mut row = match &t.refined {
            None => self.fly_trained(done, &t.pinn, &out.params, None)?,
            Some(Ok(Refined { pinn: pinn64, outcome: r })) => {
                let record = LbfgsRecord {
                    iterations: r.iterations,
                    evaluations: r.evaluations,
                    stop: r.stop.clone(),
                };
                self.fly_trained(done, pinn64, &r.params, Some(record))?
            }
            // A refinement that cannot start loses nothing: the optimizer's weights fly.
            Some(Err(err)) => {
                let mut row = self.fly_trained(done, &t.pinn, &out.params, None)?;
                row.status = format!("{}; L-BFGS not run ({err}): the optimizer's weights flew", row.status);
                row
            }
        };
        row.status += &backed_off;
        Ok(row)
    }

    /// Flies trained weights as the PINN controller: the row of [`Bench::pinn`].
    fn fly_trained<F: pinn_core::weights::Bits>(
        &self,
        t: TrainedRow,
        pinn: &pinn_core::Pinn<F, pinn_core::QuadLoss>,
        params: &[F],
        lbfgs: Option<LbfgsRecord>,
    ) -> Result<RunRow, RunError> {
        let train_s = t.t0.elapsed().as_secs_f64();
        let plan_err = plan_errors(pinn, params, self.vehicle, self.path, 1.0 / self.sim.tick_hz);
        let t1 = Instant::now();
        let controller = PinnController {
            plan: Plan::sample(pinn, params, self.vehicle, self.path, self.sim.tick_hz),
            cascade: self.pinn_cascade.clone(),
        };
        let flight =
            fly_controller_in(&controller, self.vehicle, self.path, self.sim, self.conditions, t.seed);
        let weights = Some(pinn_core::weights::to_text(pinn.mlp(), pinn.head(), params));
        let (outcome, status, metrics, crash, estimation, record) = match flight {
            Ok(f) if plan_err.motion_ratio < PLATEAU_MOTION_RATIO => {
                let status = format!(
                    "plateau: the plan travels {:.1} % of the reference's path (best loss {:.4e} at epoch {})",
                    100.0 * plan_err.motion_ratio,
                    t.best.0,
                    t.best.1
                );
                (Outcome::Plateau, status, Some(f.metrics), f.crash, f.estimation, Some(f.record))
            }
            Ok(f) => (Outcome::Ok, "ok".to_string(), Some(f.metrics), f.crash, f.estimation, Some(f.record)),
            Err(e) => (Outcome::FlightFailed, format!("the flight stopped: {e}"), None, None, None, None),
        };
        Ok(RunRow {
            model: t.model,
            condition: self.conditions.config.label(),
            outcome,
            status,
            lr: t.lr,
            epochs_run: t.epochs_run,
            best_loss: Some(t.best),
            metrics,
            plan: Some(plan_err),
            crash,
            estimation,
            timing: Timing { train_s, flight_s: t1.elapsed().as_secs_f64() },
            backoffs: t.backoffs,
            lbfgs,
            record,
            weights,
        })
    }
}

/// A finished training, before its flight.
struct TrainedRow {
    model: String,
    lr: Option<f64>,
    epochs_run: usize,
    best: (f64, usize),
    backoffs: Vec<(usize, f64)>,
    t0: Instant,
    seed: u64,
}

/// `SE(3)`, `LQR` and `MPC` by kind; for a cascade `PID+FF` with feedforward, `FOPID` for a file named
/// fopid*, else `PID`.
fn baseline_kind(name: &str, controller: &AnyController) -> &'static str {
    if controller.kind() == ControllerKind::Se3 {
        "SE(3)"
    } else if controller.kind() == ControllerKind::Lqr {
        "LQR"
    } else if controller.kind() == ControllerKind::Mpc {
        "MPC"
    } else if controller.feedforward() {
        "PID+FF"
    } else if name.contains("fopid") {
        "FOPID"
    } else {
        "PID"
    }
}

/// A row for an optimizer whose sweep found no stable rate.
pub fn no_stable_rate(optimizer: RunOptimizer, r: &RunConfig, train_s: f64) -> RunRow {
    let refine = if r.lbfgs_iters > 0 { " + L-BFGS" } else { "" };
    RunRow::unflown(
        format!("PINN ({}{refine})", optimizer.label()),
        Outcome::NoStableRate,
        format!(
            "no stable learning rate in [{:e}, {:e}] over {} epochs",
            r.sweep_lr[0], r.sweep_lr[1], r.sweep_epochs
        ),
        None,
        train_s,
    )
}

impl Bench<'_> {
    /// The PINN of `popts` trained with `kind` as `[run]` says (Adam at `run.adam_lr`, the others
    /// at the largest stable rate of their sweep) and flown: a row, also when the sweep found no
    /// stable rate or the training diverged.
    pub fn tuned_pinn(
        &self,
        popts: &PinnOptions,
        kind: RunOptimizer,
        r: &RunConfig,
        progress: &mut dyn FnMut(RunProgress),
    ) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let lr = if kind == RunOptimizer::Adam {
            Some(r.adam_lr)
        } else {
            progress(RunProgress::Phase(format!("stability sweep for {}", kind.label())));
            sweep(self.vehicle, self.path, popts, kind, r.frac_order, r.seed, &SweepSettings::of(r))?
                .largest_stable
        };
        let sweep_s = t0.elapsed().as_secs_f64();
        let Some(lr) = lr else {
            return Ok(no_stable_rate(kind, r, sweep_s));
        };
        progress(RunProgress::Phase(format!("training the PINN with {} at lr {lr:e}", kind.label())));
        let training = Training::tuned(kind, lr, r, r.seed);
        let mut row = self.pinn(popts, &training, &mut |epoch, loss| {
            progress(RunProgress::Epoch { optimizer: kind, epoch, total: r.epochs + r.lbfgs_iters, loss })
        })?;
        row.timing.train_s += sweep_s;
        Ok(row)
    }
}
