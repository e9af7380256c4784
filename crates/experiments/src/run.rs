//! The main job (`quadpinn run`): fly the baselines, train one PINN per optimizer and fly it as a
//! controller, on the trajectory of an experiment config; tables in Markdown, CSV and JSON.

use std::time::Instant;

use control_pid::{Cascade, ControlError};
use fracgrad::{Adam, AdamConfig, AnyOptimizer, FracConfig, FracGd, FracKind, Sgd, SgdConfig};
use pinn_core::{Schedule, TrainConfig, TrainStop, log_grid, stability_sweep, train};
use quad_dynamics::{Trajectory, Vehicle};
use serde::Serialize;

use crate::config::{ExperimentConfig, RunOptimizer};
use crate::flight::{AXES, Metrics, Perturbation, fly, fly_with};
use crate::pinn::{PinnOptions, Plan, build, plan_errors};
use crate::trajectory::{Path, TrajectoryError};

/// The controller files bundled with the program, by name.
pub const BUNDLED_CONTROLLERS: [(&str, &str); 6] = [
    ("pid-reference", include_str!("../../../configs/controllers/pid-reference.toml")),
    ("pid-tuned", include_str!("../../../configs/controllers/pid-tuned.toml")),
    ("fopid-start", include_str!("../../../configs/controllers/fopid-start.toml")),
    ("fopid-tuned", include_str!("../../../configs/controllers/fopid-tuned.toml")),
    ("pidff-reference", include_str!("../../../configs/controllers/pidff-reference.toml")),
    ("pidff-tuned", include_str!("../../../configs/controllers/pidff-tuned.toml")),
];

/// Errors before or during a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A controller name that is neither bundled nor a readable `.toml` file.
    #[error("controller `{name}` is not a bundled file ({known}) nor a readable .toml path")]
    UnknownController {
        /// The name given.
        name: String,
        /// The bundled names.
        known: String,
    },
    /// A controller file is invalid.
    #[error("controller `{name}`: {source}")]
    Controller {
        /// Its name.
        name: String,
        /// Why.
        source: ControlError,
    },
    /// The trajectory is invalid.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// A `[run]` value is out of range.
    #[error("`run.{name}` = {value} is invalid: expected {expected}")]
    InvalidRun {
        /// Field.
        name: &'static str,
        /// Value.
        value: String,
        /// Allowed.
        expected: &'static str,
    },
    /// The network could not be built.
    #[error(transparent)]
    Pinn(#[from] pinn_core::PinnError),
    /// A baseline flight failed.
    #[error(transparent)]
    Dynamics(#[from] quad_dynamics::DynamicsError),
}

/// The text of a controller by bundled name, or read from a path (the caller does the IO).
pub fn bundled_controller(name: &str) -> Option<&'static str> {
    BUNDLED_CONTROLLERS.iter().find(|b| b.0 == name).map(|b| b.1)
}

/// One row of the tables.
#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    /// `PID (pid-tuned)`, `PINN (adam)`, ...
    pub model: String,
    /// `ok`, or what went wrong (`diverged at epoch 2 (...)`).
    pub status: String,
    /// Learning rate used (PINN rows).
    pub lr: Option<f64>,
    /// Flight metrics (absent when the run diverged).
    pub metrics: Option<Metrics>,
    /// Plan errors against the reference (PINN rows): position MAE m, max m, roll/pitch MAE rad.
    pub plan: Option<[f64; 3]>,
    /// Wall time of training (and its sweep), s.
    pub train_s: f64,
    /// Wall time of the flight, s.
    pub flight_s: f64,
    /// The flown trajectory.
    #[serde(skip)]
    pub record: Option<Trajectory>,
}

/// What a run reports as it goes.
#[derive(Debug, Clone)]
pub enum RunProgress {
    /// A phase starts.
    Phase(String),
    /// A training epoch finished.
    Epoch {
        /// Epoch.
        epoch: usize,
        /// Of.
        total: usize,
        /// Loss.
        loss: f64,
    },
}

fn controller(vehicle: &Vehicle, name: &str, text: &str, dt: f64) -> Result<Cascade, RunError> {
    Cascade::from_toml(text, vehicle, dt).map_err(|source| RunError::Controller { name: name.into(), source })
}

/// The optimizer of a run at `lr`: Adam with PyTorch's defaults, SGD with the paper's momentum
/// 0.99, the fractional ones with the spec's defaults (order 1.5, momentum 0.99).
pub fn optimizer(kind: RunOptimizer, lr: f64) -> AnyOptimizer {
    let frac = |k| {
        AnyOptimizer::Frac(
            FracGd::new(FracConfig { lr, ..FracConfig::of_kind(k) }).expect("spec defaults are valid"),
        )
    };
    match kind {
        RunOptimizer::Adam => {
            AnyOptimizer::Adam(Adam::new(AdamConfig { lr, ..AdamConfig::default() }).expect("valid"))
        }
        RunOptimizer::Sgd => AnyOptimizer::Sgd(
            Sgd::new(SgdConfig { lr, momentum: 0.99, ..SgdConfig::default() }).expect("valid"),
        ),
        RunOptimizer::Rlfgd => frac(FracKind::RiemannLiouville),
        RunOptimizer::Cfgd => frac(FracKind::Caputo),
        RunOptimizer::Glfgd => frac(FracKind::GrunwaldLetnikov),
    }
}

/// The learning-rate schedule of a run: Adam decays exponentially to a tenth of its rate; the
/// others keep the (swept) rate.
pub fn schedule(kind: RunOptimizer) -> Schedule {
    if kind == RunOptimizer::Adam { Schedule::Exponential { final_factor: 0.1 } } else { Schedule::Constant }
}

/// A validated run: the trajectory, the named baseline cascades and the PINN's cascade.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The reference trajectory.
    pub path: Path,
    /// Baselines by name.
    pub baselines: Vec<(String, Cascade)>,
    /// The cascade the PINN controller closes.
    pub pinn_cascade: Cascade,
}

/// Validates the `[run]` section and resolves the controllers before any work starts.
/// `read(name)` returns the text of a non-bundled controller (a path).
pub fn prepare(
    cfg: &ExperimentConfig,
    vehicle: &Vehicle,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<Prepared, RunError> {
    let r = &cfg.run;
    let bad = |name, value: String, expected| Err(RunError::InvalidRun { name, value, expected });
    if r.epochs == 0 {
        return bad("epochs", "0".into(), "at least 1");
    }
    if r.points < 2 {
        return bad("points", r.points.to_string(), "at least 2");
    }
    if r.hidden.is_empty() || r.hidden.contains(&0) {
        return bad("hidden", format!("{:?}", r.hidden), "at least one layer, each of at least 1 neuron");
    }
    if !(r.adam_lr.is_finite() && r.adam_lr > 0.0) {
        return bad("adam_lr", r.adam_lr.to_string(), "a finite learning rate > 0");
    }
    if !(r.sweep_lr[0] > 0.0 && r.sweep_lr[0] < r.sweep_lr[1] && r.sweep_lr[1].is_finite()) {
        return bad("sweep_lr", format!("{:?}", r.sweep_lr), "[lo, hi] with 0 < lo < hi");
    }
    if r.sweep_per_decade == 0 || r.sweep_epochs == 0 {
        return bad(
            "sweep_per_decade",
            r.sweep_per_decade.to_string(),
            "at least 1 (and sweep_epochs at least 1)",
        );
    }
    let path = Path::new(&cfg.trajectory)?;
    let dt = 1.0 / cfg.sim.tick_hz;
    let text = |name: &str| {
        bundled_controller(name).map(str::to_string).or_else(|| read(name)).ok_or_else(|| {
            RunError::UnknownController {
                name: name.into(),
                known: BUNDLED_CONTROLLERS.map(|b| b.0).join(", "),
            }
        })
    };
    let mut baselines = Vec::new();
    for name in &r.controllers {
        baselines.push((name.clone(), controller(vehicle, name, &text(name)?, dt)?));
    }
    let pinn_cascade = controller(vehicle, &r.pinn_cascade, &text(&r.pinn_cascade)?, dt)?;
    Ok(Prepared { path, baselines, pinn_cascade })
}

/// Runs everything (see the module docs). A diverged PINN is a row with its status, never an error.
pub fn run(
    cfg: &ExperimentConfig,
    vehicle: &Vehicle,
    read: &dyn Fn(&str) -> Option<String>,
    progress: &mut dyn FnMut(RunProgress),
) -> Result<Vec<RunRow>, RunError> {
    let Prepared { path, baselines, pinn_cascade } = prepare(cfg, vehicle, read)?;
    let opts = cfg.sim.options();
    opts.validate()?;
    let r = &cfg.run;
    let mut rows = Vec::new();
    for (name, cascade) in &baselines {
        progress(RunProgress::Phase(format!("flying {name}")));
        let t0 = Instant::now();
        let f = fly(cascade, vehicle, &path, &opts, Perturbation::default())?;
        let kind = if cascade.feedforward() {
            "PID+FF"
        } else if name.contains("fopid") {
            "FOPID"
        } else {
            "PID"
        };
        rows.push(RunRow {
            model: format!("{kind} ({name})"),
            status: "ok".into(),
            lr: None,
            metrics: Some(f.metrics),
            plan: None,
            train_s: 0.0,
            flight_s: t0.elapsed().as_secs_f64(),
            record: Some(f.record),
        });
    }
    let popts = PinnOptions { points: r.points, hidden: r.hidden.clone(), ..PinnOptions::tuned() };
    for &kind in &r.optimizers {
        let label = kind.name();
        let mut pinn = build::<f32>(vehicle, &path, &popts)?;
        let init = pinn.mlp().init::<f32>(r.seed);
        let t0 = Instant::now();
        let schedule = schedule(kind);
        let lr = if kind == RunOptimizer::Adam {
            Some(r.adam_lr)
        } else {
            progress(RunProgress::Phase(format!("stability sweep for {label}")));
            let lrs = log_grid(r.sweep_lr[0], r.sweep_lr[1], r.sweep_per_decade);
            stability_sweep(&mut pinn, |lr| optimizer(kind, lr), &init, &lrs, r.sweep_epochs).largest_stable
        };
        let Some(lr) = lr else {
            rows.push(RunRow {
                model: format!("PINN ({label})"),
                status: format!(
                    "no stable learning rate in [{:e}, {:e}] over {} epochs",
                    r.sweep_lr[0], r.sweep_lr[1], r.sweep_epochs
                ),
                lr: None,
                metrics: None,
                plan: None,
                train_s: t0.elapsed().as_secs_f64(),
                flight_s: 0.0,
                record: None,
            });
            continue;
        };
        progress(RunProgress::Phase(format!("training the PINN with {label} at lr {lr:e}")));
        let tcfg = TrainConfig { epochs: r.epochs, schedule, keep_best: true, ..TrainConfig::default() };
        let out = train(&mut pinn, &optimizer(kind, lr), init, &tcfg, |e, t| {
            progress(RunProgress::Epoch { epoch: e + 1, total: r.epochs, loss: t.total })
        });
        let train_s = t0.elapsed().as_secs_f64();
        if let TrainStop::Diverged { .. } = &out.stop {
            // Recorded as diverged: no plan is flown from a run that diverged.
            rows.push(RunRow {
                model: format!("PINN ({label})"),
                status: out.stop.to_string(),
                lr: Some(lr),
                metrics: None,
                plan: None,
                train_s,
                flight_s: 0.0,
                record: None,
            });
            continue;
        }
        let status = String::from("ok");
        let pe = plan_errors(&pinn, &out.params, vehicle, &path, 1.0 / opts.tick_hz);
        progress(RunProgress::Phase(format!("flying the PINN controller ({label})")));
        let t1 = Instant::now();
        let plan = Plan::sample(&pinn, &out.params, vehicle, &path, opts.tick_hz);
        let flight =
            fly_with(&pinn_cascade, vehicle, &path, &opts, Perturbation::default(), |t| plan.guide(t));
        let (metrics, record, status) = match flight {
            Ok(f) => (Some(f.metrics), Some(f.record), status),
            Err(e) => (None, None, format!("{status}; the flight stopped: {e}")),
        };
        rows.push(RunRow {
            model: format!("PINN ({label})"),
            status,
            lr: Some(lr),
            metrics,
            plan: Some([pe.position_mae, pe.position_max, pe.attitude_mae]),
            train_s,
            flight_s: t1.elapsed().as_secs_f64(),
            record,
        });
    }
    Ok(rows)
}

/// The paper-style table (Tables 1 and 2: MAE in units of 1e-2) and the MSE and ISE tables.
pub fn markdown(rows: &[RunRow]) -> String {
    let mut s = String::new();
    let head = |title: &str, unit: &str| {
        format!(
            "### {title}\n\n| model | {} | train s | flight s | status |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
            AXES.map(|a| format!("{a} ({unit})")).join(" | ")
        )
    };
    for (title, unit, scale, pick) in
        [("MAE", "x1e-2", 1e2, 0usize), ("MSE", "", 1.0, 1), ("ISE", "", 1.0, 2)]
    {
        s += &head(title, if unit.is_empty() { "m^2 or rad^2" } else { unit });
        for r in rows {
            let cells: Vec<String> = match &r.metrics {
                Some(m) => m
                    .axes
                    .iter()
                    .map(|a| {
                        let v = [a.mae, a.mse, a.ise][pick] * scale;
                        if pick == 0 { format!("{v:.4}") } else { format!("{v:.3e}") }
                    })
                    .collect(),
                None => vec!["-".into(); 6],
            };
            s += &format!(
                "| {} | {} | {:.1} | {:.2} | {} |\n",
                r.model,
                cells.join(" | "),
                r.train_s,
                r.flight_s,
                r.status
            );
        }
        s.push('\n');
    }
    s
}

/// The metrics as CSV: `model,status,lr,axis,mae,mse,ise,max`.
pub fn csv(rows: &[RunRow]) -> String {
    let mut s = String::from("model,status,lr,axis,mae,mse,ise,max\n");
    for r in rows {
        let lr = r.lr.map_or(String::new(), |v| format!("{v:?}"));
        match &r.metrics {
            Some(m) => {
                for (a, e) in AXES.iter().zip(&m.axes) {
                    s += &format!(
                        "\"{}\",\"{}\",{lr},{a},{:?},{:?},{:?},{:?}\n",
                        r.model, r.status, e.mae, e.mse, e.ise, e.max
                    );
                }
            }
            None => s += &format!("\"{}\",\"{}\",{lr},,,,,\n", r.model, r.status),
        }
    }
    s
}
