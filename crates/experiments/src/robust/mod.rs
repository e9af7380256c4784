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

pub mod report;

use std::path::{Path as FsPath, PathBuf};

use control_pid::Cascade;
use quad_dynamics::{DynamicsError, SimOptions, Vehicle, WindConfig};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use flight::conditions::{Conditions, ConditionsConfig, ConditionsError};
use flight::config::{ExperimentConfig, Prepared, RunConfig, RunOptimizer, SimConfig, prepare};
use flight::controllers::resolve_cascade;
use flight::pinn::{PinnController, PinnOptions};
use flight::trajectory::TrajectoryConfig;
use flight::{Crash, CrashLimits, CrashReason, EstimationErrors, Metrics, RunError, fly_controller_in, fly_in};

use crate::bench::{Bench, RunRow};
use crate::store::{ReadError, json, json_files, read_json, slug, write_bytes};

/// configs/robust.toml, compiled in: the default study.
pub const ROBUST_TOML: &str = include_str!("../../../../configs/robust.toml");

/// The `[study]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Seeds per condition and controller (at least 2, for a confidence interval).
    pub seeds: usize,
    /// The first flight seed.
    #[serde(default)]
    pub base_seed: u64,
    /// What counts as a crash.
    #[serde(default)]
    pub crash: CrashLimits,
    /// The cascades each trained PINN is flown inside, one PINN controller each (default: just
    /// `run.pinn_cascade`); the network is trained once whatever its cascade.
    #[serde(default)]
    pub pinn_cascades: Vec<String>,
}

/// The swept parameter of a `[[sweep]]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepParameter {
    /// The Dryden wind speed at 6 m, m/s (0: still air), on the base condition's air.
    #[serde(rename = "wind_speed_6m_m_s")]
    WindSpeed6mMS,
    /// `mismatch.mass_factor`.
    MassFactor,
}

impl SweepParameter {
    /// Axis label of the sweep's figure.
    pub fn label(self) -> &'static str {
        match self {
            Self::WindSpeed6mMS => "Dryden wind speed at 6 m (m/s)",
            Self::MassFactor => "flown mass / nominal mass",
        }
    }
}

/// A `[[sweep]]`: the base condition with one parameter set to each value in turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepConfig {
    /// Name (the conditions are named `NAME=VALUE`).
    pub name: String,
    /// The name of the `[[condition]]` it starts from.
    pub base: String,
    /// What it varies.
    pub parameter: SweepParameter,
    /// The values.
    pub values: Vec<f64>,
}

/// A study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustConfig {
    /// The reference trajectory.
    pub trajectory: TrajectoryConfig,
    /// Simulation rates.
    pub sim: SimConfig,
    /// Baselines, the PINN cascade, the PINN optimizers and their training.
    #[serde(default)]
    pub run: RunConfig,
    /// Seeds and crash limits.
    pub study: StudyConfig,
    /// The conditions.
    #[serde(default)]
    pub condition: Vec<ConditionsConfig>,
    /// The sweeps.
    #[serde(default)]
    pub sweep: Vec<SweepConfig>,
}

impl RobustConfig {
    /// Parses a study file.
    pub fn from_toml(text: &str) -> Result<Self, StudyError> {
        toml::from_str(text).map_err(|e| StudyError::Toml(e.to_string()))
    }

    /// The default study (configs/robust.toml).
    pub fn default_study() -> Self {
        Self::from_toml(ROBUST_TOML).expect("the bundled study parses")
    }

    /// The resolved study as TOML, as written to `study.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a study serializes")
    }

    fn experiment(&self) -> ExperimentConfig {
        ExperimentConfig {
            trajectory: self.trajectory.clone(),
            sim: self.sim,
            run: self.run.clone(),
            conditions: ConditionsConfig::default(),
        }
    }
}

/// What can stop a study (a crashed flight or a diverged training does not: it is a result).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file is not valid TOML or has an unknown key or a wrong type.
    #[error("study file: {0}")]
    Toml(String),
    /// A value out of range.
    #[error("`{name}` = {value} is invalid: expected {expected}")]
    Invalid {
        /// Field.
        name: String,
        /// Value.
        value: String,
        /// Allowed.
        expected: String,
    },
    /// A condition is invalid.
    #[error("condition `{name}`: {source}")]
    Condition {
        /// Its name.
        name: String,
        /// Why.
        source: ConditionsError,
    },
    /// The trajectory, controllers or PINN settings are invalid.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A flight could not be set up.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The directory holds another study.
    #[error("{dir} holds a different study (study.toml differs); use another --out")]
    DifferentStudy {
        /// The directory.
        dir: PathBuf,
    },
    /// Finished flights exist and `resume` was not asked for.
    #[error("{dir} already holds {count} finished flights; pass --resume to keep them and run the rest")]
    WouldOverwrite {
        /// The directory.
        dir: PathBuf,
        /// How many.
        count: usize,
    },
    /// A record does not parse or does not belong to its file name.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl From<ReadError> for StudyError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io(e) => Self::Io(e),
            ReadError::Corrupt { file, message } => Self::Corrupt { file, message },
        }
    }
}

fn invalid(name: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> StudyError {
    StudyError::Invalid { name: name.into(), value: value.to_string(), expected: expected.into() }
}

/// A controller of the study.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerId {
    /// A baseline controller file by its `[run]` name.
    Baseline(String),
    /// The PINN controller trained with `optimizer`, flown inside the cascade `cascade`.
    Pinn {
        /// The training's optimizer.
        optimizer: RunOptimizer,
        /// The cascade's controller name.
        cascade: String,
    },
}

impl ControllerId {
    /// The name in file names.
    pub fn slug(&self) -> String {
        match self {
            Self::Baseline(n) => slug(n),
            Self::Pinn { optimizer, cascade } => format!("pinn-{}-in-{}", optimizer.name(), slug(cascade)),
        }
    }
}

/// One condition of the study, with the sweep point it stands for.
#[derive(Debug, Clone)]
pub struct StudyCondition {
    /// Its name.
    pub name: String,
    /// `(sweep name, value)` for a sweep point.
    pub sweep: Option<(String, f64)>,
    /// The validated conditions.
    pub conditions: Conditions,
}

/// One flight of the study.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlightUnit {
    /// Index into [`Study::conditions`].
    pub condition: usize,
    /// The controller.
    pub controller: ControllerId,
    /// Seed index `k` (flight seed `base_seed + k`).
    pub seed_index: usize,
}

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightOutcome {
    /// Flown to the end within the crash limits.
    Ok,
    /// A crash limit was broken (see the record's `crash`).
    Crashed,
}

/// The record of one flight (`flights/ID.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightRecord {
    /// The unit's id.
    pub id: String,
    /// The condition's name.
    pub condition: String,
    /// The controller.
    pub controller: ControllerId,
    /// The flight seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: FlightOutcome,
    /// The crash, if any.
    pub crash: Option<Crash>,
    /// The metrics (absent when the state stopped being finite).
    pub metrics: Option<Metrics>,
    /// How far the estimate was from the truth (absent with the true state in the loop).
    pub estimation: Option<EstimationErrors>,
}

/// A validated study.
#[derive(Debug, Clone)]
pub struct Study {
    config: RobustConfig,
    vehicle: Vehicle,
    sim: SimOptions,
    prepared: Prepared,
    pinn_cascades: Vec<(String, Cascade)>,
    conditions: Vec<StudyCondition>,
    ideal: Conditions,
}

/// Limits that keep a study within what a machine can do.
const MAX_SEEDS: usize = 1_000;
const MAX_FLIGHTS: usize = 1_000_000;

impl Study {
    /// Validates a study for `vehicle` before any work: every condition, the sweeps, the
    /// controllers and the PINN settings. `read(name)` returns the text of a non-bundled
    /// controller file.
    pub fn new(
        config: RobustConfig,
        vehicle: &Vehicle,
        read: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Self, StudyError> {
        let s = &config.study;
        if !(2..=MAX_SEEDS).contains(&s.seeds) {
            return Err(invalid("study.seeds", s.seeds, format!("2 to {MAX_SEEDS}")));
        }
        let c = &s.crash;
        if !c.ground_z_m.is_finite() {
            return Err(invalid("study.crash.ground_z_m", c.ground_z_m, "a finite height"));
        }
        if !(c.max_tilt_deg > 0.0 && c.max_tilt_deg <= 180.0) {
            return Err(invalid("study.crash.max_tilt_deg", c.max_tilt_deg, "in (0, 180]"));
        }
        if !(c.max_error_m.is_finite() && c.max_error_m > 0.0) {
            return Err(invalid("study.crash.max_error_m", c.max_error_m, "a finite distance > 0"));
        }
        let prepared = prepare(&config.experiment(), vehicle, read)?;
        let names = if s.pinn_cascades.is_empty() {
            vec![config.run.pinn_cascade.clone()]
        } else {
            s.pinn_cascades.clone()
        };
        let dt = 1.0 / config.sim.tick_hz;
        let mut pinn_cascades = Vec::new();
        for name in names {
            let cascade = resolve_cascade(&name, vehicle, dt, read)?;
            pinn_cascades.push((name, cascade));
        }
        let sim = config.sim.options();
        let mut conditions: Vec<StudyCondition> = Vec::new();
        let mut add = |name: String, sweep, cfg: ConditionsConfig| -> Result<(), StudyError> {
            if conditions.iter().any(|c| c.name == name) {
                return Err(invalid("condition.name", &name, "a name used once"));
            }
            let cfg = ConditionsConfig { name: name.clone(), ..cfg };
            let mut conditions_ = Conditions::new(cfg, &sim, vehicle)
                .map_err(|source| StudyError::Condition { name: name.clone(), source })?;
            conditions_.crash = s.crash;
            conditions.push(StudyCondition { name, sweep, conditions: conditions_ });
            Ok(())
        };
        for (i, cfg) in config.condition.iter().enumerate() {
            if cfg.name.is_empty() {
                return Err(invalid(format!("condition[{i}].name"), "\"\"", "a non-empty name"));
            }
            add(cfg.name.clone(), None, cfg.clone())?;
        }
        for (i, sw) in config.sweep.iter().enumerate() {
            let base = config.condition.iter().find(|c| c.name == sw.base).ok_or_else(|| {
                let known: Vec<&str> = config.condition.iter().map(|c| c.name.as_str()).collect();
                invalid(
                    format!("sweep[{i}].base"),
                    &sw.base,
                    format!("one of the conditions: {}", known.join(", ")),
                )
            })?;
            if sw.values.is_empty() {
                return Err(invalid(format!("sweep[{i}].values"), "[]", "at least one value"));
            }
            for &v in &sw.values {
                let cfg = swept(base, sw.parameter, v)
                    .map_err(|expected| invalid(format!("sweep[{i}].values"), v, expected))?;
                add(format!("{}={v}", sw.name), Some((sw.name.clone(), v)), cfg)?;
            }
        }
        if conditions.is_empty() {
            return Err(invalid("condition", "[]", "at least one [[condition]]"));
        }
        // Names become file names: two that share a file name would share records.
        for (i, c) in conditions.iter().enumerate() {
            if let Some(other) = conditions[..i].iter().find(|o| slug(&o.name) == slug(&c.name)) {
                return Err(invalid(
                    "condition.name",
                    &c.name,
                    format!(
                        "a name whose file form `{}` no other condition has (`{}` has it)",
                        slug(&c.name),
                        other.name
                    ),
                ));
            }
        }
        let mut controllers: Vec<String> = prepared.baselines.iter().map(|(n, _)| slug(n)).collect();
        controllers.extend(pinn_cascades.iter().map(|(n, _)| format!("pinn-in-{}", slug(n))));
        for (i, c) in controllers.iter().enumerate() {
            if controllers[..i].contains(c) {
                return Err(invalid("run.controllers / study.pinn_cascades", c, "each controller once"));
            }
        }
        if s.base_seed.checked_add(s.seeds as u64).is_none() {
            return Err(invalid(
                "study.base_seed",
                s.base_seed,
                "a seed that leaves room for study.seeds more",
            ));
        }
        let controllers = prepared.baselines.len() + config.run.optimizers.len() * pinn_cascades.len();
        let flights = conditions.len() * controllers * s.seeds;
        if flights > MAX_FLIGHTS {
            return Err(invalid(
                "study (conditions x controllers x seeds)",
                flights,
                format!("at most {MAX_FLIGHTS} flights"),
            ));
        }
        Ok(Self {
            config,
            vehicle: vehicle.clone(),
            sim,
            prepared,
            pinn_cascades,
            conditions,
            ideal: Conditions::default(),
        })
    }

    /// The study file.
    pub fn config(&self) -> &RobustConfig {
        &self.config
    }

    /// The conditions, the study's own first, then the sweep points.
    pub fn conditions(&self) -> &[StudyCondition] {
        &self.conditions
    }

    /// The controllers: the baselines in `[run]` order, then one PINN controller per optimizer
    /// and cascade.
    pub fn controllers(&self) -> Vec<ControllerId> {
        let mut c: Vec<ControllerId> =
            self.prepared.baselines.iter().map(|(n, _)| ControllerId::Baseline(n.clone())).collect();
        for &optimizer in &self.config.run.optimizers {
            for (cascade, _) in &self.pinn_cascades {
                c.push(ControllerId::Pinn { optimizer, cascade: cascade.clone() });
            }
        }
        c
    }

    /// Every flight, condition by condition, controller by controller, seed by seed.
    pub fn units(&self) -> Vec<FlightUnit> {
        let controllers = self.controllers();
        let mut units = Vec::new();
        for condition in 0..self.conditions.len() {
            for controller in &controllers {
                for seed_index in 0..self.config.study.seeds {
                    units.push(FlightUnit { condition, controller: controller.clone(), seed_index });
                }
            }
        }
        units
    }

    /// The id of a unit: `CONDITION__CONTROLLER__sK`.
    pub fn id(&self, unit: &FlightUnit) -> String {
        format!(
            "{}__{}__s{:03}",
            slug(&self.conditions[unit.condition].name),
            unit.controller.slug(),
            unit.seed_index
        )
    }

    fn bench(&self) -> Bench<'_> {
        Bench {
            vehicle: &self.vehicle,
            path: &self.prepared.path,
            sim: &self.sim,
            pinn_cascade: &self.prepared.pinn_cascade,
            conditions: &self.ideal,
        }
    }

    /// Trains the PINN of `kind` on the nominal vehicle in the ideal world: its row (with the
    /// weights when it trained).
    pub fn train_pinn(&self, kind: RunOptimizer) -> Result<RunRow, StudyError> {
        let r = &self.config.run;
        Ok(self.bench().tuned_pinn(&PinnOptions::of_run(r), kind, r, &mut |_| {})?)
    }

    /// The PINN controllers of a weights file `file` (read as `text`), one per cascade.
    pub fn pinn_controllers(
        &self,
        optimizer: RunOptimizer,
        text: &str,
        file: &FsPath,
    ) -> Result<Vec<(ControllerId, PinnController)>, StudyError> {
        let tick_hz = self.sim.tick_hz;
        let cascade = self.prepared.pinn_cascade.clone();
        let plan = PinnController::from_weights(text, &self.vehicle, &self.prepared.path, tick_hz, cascade)
            .map_err(|e| StudyError::Corrupt { file: file.to_path_buf(), message: e.to_string() })?
            .plan;
        Ok(self
            .pinn_cascades
            .iter()
            .map(|(name, cascade)| {
                let id = ControllerId::Pinn { optimizer, cascade: name.clone() };
                (id, PinnController { plan: plan.clone(), cascade: cascade.clone() })
            })
            .collect())
    }

    /// Flies one unit; `pinns` holds the PINN controllers whose network trained (`None` for a
    /// PINN that did not).
    pub fn fly_unit(
        &self,
        unit: &FlightUnit,
        pinns: &[(ControllerId, PinnController)],
    ) -> Result<Option<FlightRecord>, StudyError> {
        let cond = &self.conditions[unit.condition];
        let seed = self.config.study.base_seed + unit.seed_index as u64;
        let (v, p, o) = (&self.vehicle, &self.prepared.path, &self.sim);
        let flight = match &unit.controller {
            ControllerId::Baseline(name) => {
                let controller =
                    &self.prepared.baselines.iter().find(|(n, _)| n == name).expect("a baseline").1;
                fly_in(controller, v, p, o, &cond.conditions, seed)
            }
            ControllerId::Pinn { .. } => match pinns.iter().find(|(k, _)| *k == unit.controller) {
                Some((_, c)) => fly_controller_in(c, v, p, o, &cond.conditions, seed),
                None => return Ok(None),
            },
        };
        let id = self.id(unit);
        let rec = |outcome, crash, metrics, estimation| FlightRecord {
            id: id.clone(),
            condition: cond.name.clone(),
            controller: unit.controller.clone(),
            seed,
            outcome,
            crash,
            metrics,
            estimation,
        };
        Ok(Some(match flight {
            Ok(f) => {
                let crash = f.crash;
                let outcome = if crash.is_some() { FlightOutcome::Crashed } else { FlightOutcome::Ok };
                rec(outcome, crash, Some(f.metrics), f.estimation)
            }
            Err(DynamicsError::NonFinite { t_s, .. }) => {
                rec(FlightOutcome::Crashed, Some(Crash { t_s, reason: CrashReason::NonFinite }), None, None)
            }
            Err(e) => return Err(e.into()),
        }))
    }
}

/// The base condition with the swept parameter set to `v`, or what `v` must be.
fn swept(base: &ConditionsConfig, parameter: SweepParameter, v: f64) -> Result<ConditionsConfig, String> {
    let mut c = base.clone();
    match parameter {
        SweepParameter::WindSpeed6mMS => {
            if !(v.is_finite() && v >= 0.0) {
                return Err("a wind speed >= 0 m/s".into());
            }
            c.wind = if v == 0.0 { WindConfig::None } else { flight::conditions::dryden_at(&base.wind, v) };
        }
        SweepParameter::MassFactor => c.mismatch.mass_factor = v,
    }
    Ok(c)
}

/// How to run a study.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustOptions {
    /// Threads (flights in parallel).
    pub jobs: usize,
    /// Keep finished flights and run the rest.
    pub resume: bool,
    /// The results directory.
    pub out: PathBuf,
}

/// What a study reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum StudyEvent {
    /// The PINN trainings start (`train` of them; `loaded` kept from an earlier run).
    Training {
        /// To train.
        train: usize,
        /// Loaded.
        loaded: usize,
    },
    /// A PINN finished: its summary.
    Trained(String),
    /// The flights start.
    Flights {
        /// To fly.
        todo: usize,
        /// Kept.
        skipped: usize,
    },
    /// A flight finished.
    Flown,
}

/// The training record of a study's PINN (`pinns/OPT.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PinnRecord {
    /// The optimizer.
    pub optimizer: RunOptimizer,
    /// The row of its training and ideal flight (wall times included: the only part that
    /// differs between two runs).
    pub row: RunRow,
}

/// Runs the study into `opts.out` (see the module docs); returns the number of flights flown now.
pub fn run_study(
    study: &Study,
    opts: &RobustOptions,
    progress: &(dyn Fn(StudyEvent) + Sync),
) -> Result<usize, StudyError> {
    let out = &opts.out;
    let text = study.config.to_toml();
    let file = out.join("study.toml");
    match std::fs::read_to_string(&file) {
        Ok(old) if old != text => return Err(StudyError::DifferentStudy { dir: out.clone() }),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => write_bytes(&file, text.as_bytes())?,
        Err(e) => return Err(e.into()),
    }
    let flights_dir = out.join("flights");
    let units = study.units();
    let mut todo = Vec::new();
    for unit in units {
        let id = study.id(&unit);
        let file = flights_dir.join(format!("{id}.json"));
        if !file.exists() {
            todo.push(unit);
            continue;
        }
        // A kept record must be this unit's.
        let rec: FlightRecord = read_json(&file)?;
        let seed = study.config.study.base_seed + unit.seed_index as u64;
        let cond = &study.conditions[unit.condition].name;
        if rec.id != id || &rec.condition != cond || rec.controller != unit.controller || rec.seed != seed {
            return Err(StudyError::Corrupt {
                file,
                message: format!(
                    "holds {} / {:?} / seed {}, not {cond} / {:?} / seed {seed}",
                    rec.condition, rec.controller, rec.seed, unit.controller
                ),
            });
        }
    }
    let skipped = study.units().len() - todo.len();
    if skipped > 0 && !opts.resume {
        return Err(StudyError::WouldOverwrite { dir: out.clone(), count: skipped });
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    pool.install(|| {
        let kinds = &study.config.run.optimizers;
        let need: Vec<RunOptimizer> = kinds
            .iter()
            .copied()
            .filter(|k| !out.join("pinns").join(format!("{}.json", k.name())).exists())
            .collect();
        progress(StudyEvent::Training { train: need.len(), loaded: kinds.len() - need.len() });
        progress(StudyEvent::Flights { todo: todo.len(), skipped });
        let fly = |units: &[&FlightUnit], pinns: &[(ControllerId, PinnController)]| {
            units
                .par_iter()
                .map(|unit| {
                    let rec = study.fly_unit(unit, pinns)?;
                    if let Some(rec) = &rec {
                        write_bytes(&flights_dir.join(format!("{}.json", rec.id)), &json(rec))?;
                    }
                    progress(StudyEvent::Flown);
                    Ok(usize::from(rec.is_some()))
                })
                .collect::<Result<Vec<usize>, StudyError>>()
                .map(|v| v.into_iter().sum::<usize>())
        };
        let (baselines, pinn_units): (Vec<&FlightUnit>, Vec<&FlightUnit>) =
            todo.iter().partition(|u| matches!(u.controller, ControllerId::Baseline(_)));
        // The PINNs train while the baselines fly (a training is one long task on one thread).
        let (trained, flown_baselines) = rayon::join(
            || {
                need.par_iter()
                    .map(|&kind| {
                        let row = study.train_pinn(kind)?;
                        if let Some(w) = &row.weights {
                            write_bytes(
                                &out.join("weights").join(format!("{}.txt", kind.name())),
                                w.as_bytes(),
                            )?;
                        }
                        progress(StudyEvent::Trained(format!("PINN ({}): {}", kind.label(), row.status)));
                        let rec = PinnRecord { optimizer: kind, row };
                        write_bytes(&out.join("pinns").join(format!("{}.json", kind.name())), &json(&rec))?;
                        Ok(())
                    })
                    .collect::<Result<Vec<()>, StudyError>>()
            },
            || fly(&baselines, &[]),
        );
        trained?;
        let mut pinns = Vec::new();
        for &kind in kinds {
            let rec: PinnRecord = read_json(&out.join("pinns").join(format!("{}.json", kind.name())))?;
            if rec.row.trained() {
                let wfile = out.join("weights").join(format!("{}.txt", kind.name()));
                let text = std::fs::read_to_string(&wfile).map_err(|e| {
                    std::io::Error::new(e.kind(), format!("reading {}: {e}", wfile.display()))
                })?;
                pinns.extend(study.pinn_controllers(kind, &text, &wfile)?);
            }
        }
        Ok(flown_baselines? + fly(&pinn_units, &pinns)?)
    })
}

/// Reads a study directory: the study, the PINN records and every flight record.
pub fn load(dir: &FsPath) -> Result<(RobustConfig, Vec<PinnRecord>, Vec<FlightRecord>), StudyError> {
    let file = dir.join("study.toml");
    let text = std::fs::read_to_string(&file)
        .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", file.display())))?;
    let cfg = RobustConfig::from_toml(&text)?;
    let jsons = |sub: &str| json_files(&dir.join(sub));
    let pinns = jsons("pinns")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    let flights = jsons("flights")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    Ok((cfg, pinns, flights))
}
