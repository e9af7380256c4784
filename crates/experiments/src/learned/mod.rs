//! The loop from flight logs to better flight (`quadpinn learned-mpc`, configs/learned-mpc.toml):
//! does a model identified and learned from a vehicle's own logs make the MPC fly it better?
//!
//! 1. **The true vehicle** is the nominal one (what every controller is designed for) with the
//!    `[truth]` mismatches: mass, slower motors, a centre-of-mass offset, a weaker motor, rotor and
//!    induced drag. No controller is told.
//! 2. **Logs.** It flies each `[[train.trajectory]]` once with the `[train]` controller in the
//!    `[train]` condition; each flight is written as `logs/NAME.csv` in flightlog's plain format
//!    (the true state, as motion capture gives it, and the rotor commands as PWM of the speed
//!    limit, `PWM_j = 65535 w_cmd / w_max` for the crate's motor `M(j+1)` = plant motor
//!    `(j + 1) mod 4`, at a constant [`LOG_VBAT_V`]), the files `quadpinn identify` reads.
//! 3. **Identification and learning**, as for the real Crazyflie (sysid) with what a simulator's
//!    logs change ([`sysid::SignalOptions::simulated`]: one clock, the flight starts in the air;
//!    the command is a rotor speed, so `b` and the motor lag are identified,
//!    [`sysid::VehicleOptions::speed_full_rad_s`]; the lag's first and second orders both tried):
//!    the logs read back from disk by [`sysid::Signals::read`], [`sysid::identify`] and
//!    [`sysid::to_vehicle`] (the identified vehicle file, `models/identified.toml`; `quadpinn
//!    identify LOGS --rotor-speed-command W` fits the same), then the hybrid
//!    [`sysid::train_hybrid`] (the identified physics plus a network residual; the multi-step
//!    models read a command history and are stepped on the log's grid, so they are no
//!    continuous-time model an MPC can integrate). Deterministic: a resumed study fits the same
//!    bits again instead of storing the network.
//! 4. **Held-out flights** on the true vehicle: every `[[test.trajectory]]` under every
//!    `[[test.condition]]`, `test.seeds` seeds where the condition has noise (one flight where it
//!    has none), every `test.controllers` file and every `test.mpc` file with each of
//!    `test.models`: the nominal vehicle, the identified vehicle file ([`MpcModel::IdentifiedVehicle`]),
//!    the identified physics ([`MpcModel::Identified`]) and the learned hybrid
//!    ([`MpcModel::Learned`]), the last two as [`sysid::AccelPlant`]s. One JSON record per flight in
//!    `flights/`, written atomically, so an interrupted study continues with `resume`.
//!
//! The report ([`report`]) gives each controller's position error per trajectory and condition
//! with its 95 % interval, and the learned and identified MPC against the nominal MPC.

mod run;

pub mod report;

pub use run::{
    FitSummary, LearnedEvent, LearnedOptions, LoopRecord, Models, fit_models, load, logs_and_models,
    run_study,
};

use control_pid::RawController;
use quad_dynamics::params::RawVehicle;
use quad_dynamics::{DynamicsError, SimOptions, Vehicle, WindConfig};
use serde::{Deserialize, Serialize};

use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind, MismatchConfig};
use flight::config::SimConfig;
use flight::controllers::{bundled_controller, resolve_controller};
use flight::trajectory::{Path, TrajectoryConfig};
use flight::{CrashLimits, RunError};

use crate::store::{ReadError, StudyError, slug};

/// configs/learned-mpc.toml, compiled in: the default study.
pub const LEARNED_MPC_TOML: &str = include_str!("../../../../configs/learned-mpc.toml");

/// The battery voltage written into the logs, V (the simulated vehicle has no battery: the thrust
/// map's voltage is a constant).
pub const LOG_VBAT_V: f64 = 4.0;

/// A named trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedTrajectory {
    /// Its name (file names and tables).
    pub name: String,
    /// The path.
    pub path: TrajectoryConfig,
}

/// The `[train]` section: how the logs are flown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The controller that flies them (bundled name or .toml path).
    pub controller: String,
    /// The flights' seed.
    #[serde(default)]
    pub seed: u64,
    /// The condition (its `mismatch` must be empty: the truth is `[truth]`).
    #[serde(default)]
    pub condition: ConditionsConfig,
    /// The training trajectories, one flight each.
    pub trajectory: Vec<NamedTrajectory>,
}

/// The `[learn]` section: the hybrid's training (sysid::HybridConfig's fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnConfig {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Epoch budget.
    pub max_epochs: usize,
    /// Epochs without improvement before stopping.
    pub patience: usize,
    /// Seed of the weights and minibatches.
    #[serde(default)]
    pub seed: u64,
    /// Training trajectories held out for early stopping (names of `[[train.trajectory]]`).
    pub validation: Vec<String>,
}

impl LearnConfig {
    /// The hybrid's training options.
    pub fn hybrid(&self) -> sysid::HybridConfig {
        sysid::HybridConfig {
            hidden: self.hidden.clone(),
            max_epochs: self.max_epochs,
            patience: self.patience,
            validation_flights: self.validation.clone(),
            seed: self.seed,
            ..sysid::HybridConfig::default()
        }
    }
}

/// The model an MPC predicts with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MpcModel {
    /// The nominal vehicle (what the other controllers are designed for).
    Nominal,
    /// The identified vehicle file as the project's plant (`quad_dynamics::Quadcopter`).
    IdentifiedVehicle,
    /// The identified physics (`sysid::Identified`: thrust map, drag, rotation with its biases).
    Identified,
    /// The learned hybrid (the identified physics plus the network residual).
    Learned,
}

impl MpcModel {
    /// The name in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Nominal => "nominal",
            Self::IdentifiedVehicle => "identified-vehicle",
            Self::Identified => "identified",
            Self::Learned => "learned",
        }
    }
}

/// A controller of the held-out flights.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopController {
    /// A controller file, designed for the nominal vehicle.
    File(String),
    /// An MPC file predicting with a model.
    Mpc {
        /// The file.
        file: String,
        /// The model.
        model: MpcModel,
    },
}

impl LoopController {
    /// The name in tables: the file, or `FILE [MODEL]`.
    pub fn name(&self) -> String {
        match self {
            Self::File(f) => f.clone(),
            Self::Mpc { file, model } => format!("{file} [{}]", model.name()),
        }
    }
}

/// The `[test]` section: the held-out flights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestConfig {
    /// Seeds of a condition with noise (at least 2, for an interval).
    pub seeds: usize,
    /// The first flight seed.
    #[serde(default)]
    pub base_seed: u64,
    /// Controller files flown as they are.
    #[serde(default)]
    pub controllers: Vec<String>,
    /// MPC files, each flown with every model.
    #[serde(default)]
    pub mpc: Vec<String>,
    /// The models.
    pub models: Vec<MpcModel>,
    /// What counts as a crash.
    #[serde(default)]
    pub crash: CrashLimits,
    /// The conditions (each `mismatch` empty).
    pub condition: Vec<ConditionsConfig>,
    /// The held-out trajectories.
    pub trajectory: Vec<NamedTrajectory>,
}

/// A study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnedConfig {
    /// Simulation rates.
    pub sim: SimConfig,
    /// The true vehicle's mismatch from the nominal.
    pub truth: MismatchConfig,
    /// The training flights.
    pub train: TrainConfig,
    /// The learned model.
    pub learn: LearnConfig,
    /// The held-out flights.
    pub test: TestConfig,
}

impl LearnedConfig {
    /// Parses a study file.
    pub fn from_toml(text: &str) -> Result<Self, LearnedError> {
        toml::from_str(text).map_err(|e| StudyError::Toml(e.to_string()).into())
    }

    /// The resolved study as TOML, as written to `study.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a study serializes")
    }
}

/// What can stop the study (a crashed held-out flight does not: it is a result): what stops any
/// study ([`StudyError`]), and the learned loop's own failures.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    /// The study file, its directory or a flight's set-up.
    #[error(transparent)]
    Study(#[from] StudyError),
    /// A training flight crashed: its log would not be a flight.
    #[error(
        "training flight `{name}` crashed at {t_s:.2} s ({reason}): choose another [train] controller or trajectory"
    )]
    TrainingCrashed {
        /// The trajectory.
        name: String,
        /// When.
        t_s: f64,
        /// Why.
        reason: String,
    },
    /// The identification or the learning failed.
    #[error("identification: {0}")]
    SysId(#[from] sysid::SysIdError),
    /// A log could not be written.
    #[error("flight log: {0}")]
    Log(#[from] flightlog::FlightLogError),
}

/// The errors a study's steps raise, as [`LearnedError::Study`].
macro_rules! through_study_error {
    ($($t:ty),*) => {$(
        impl From<$t> for LearnedError {
            fn from(e: $t) -> Self {
                Self::Study(e.into())
            }
        }
    )*};
}
through_study_error!(ReadError, RunError, DynamicsError, std::io::Error);

fn invalid(name: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> LearnedError {
    crate::store::invalid(name, value, expected).into()
}

/// One held-out flight.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoopUnit {
    /// Index into the test trajectories.
    pub trajectory: usize,
    /// Index into the test conditions.
    pub condition: usize,
    /// The controller.
    pub controller: LoopController,
    /// Seed index `k` (flight seed `test.base_seed + k`).
    pub seed_index: usize,
}

/// A validated trajectory.
#[derive(Debug, Clone)]
pub struct LoopPath {
    /// Its name.
    pub name: String,
    /// The path.
    pub path: Path,
}

/// A validated condition of the held-out flights, the truth's mismatch applied.
#[derive(Debug, Clone)]
pub struct LoopCondition {
    /// Its name.
    pub name: String,
    /// Seeds flown (1 without noise).
    pub seeds: usize,
    /// The conditions.
    pub conditions: Conditions,
}

/// A validated study.
#[derive(Debug, Clone)]
pub struct LearnedStudy {
    config: LearnedConfig,
    nominal_raw: RawVehicle,
    nominal: Vehicle,
    sim: SimOptions,
    train_paths: Vec<LoopPath>,
    train_conditions: Conditions,
    train_controller: control_pid::AnyController,
    test_paths: Vec<LoopPath>,
    conditions: Vec<LoopCondition>,
    /// The files flown as they are, built for the nominal vehicle.
    files: Vec<(String, control_pid::AnyController)>,
    /// The MPC files.
    mpc: Vec<(String, control_pid::mpc::RawMpc)>,
}

const MAX_SEEDS: usize = 1_000;

impl LearnedStudy {
    /// Validates a study for the nominal vehicle `raw` (the vehicle file every controller is
    /// designed for, and the identification's guess) before any work. `read(name)` returns the
    /// text of a non-bundled controller file.
    pub fn new(
        config: LearnedConfig,
        raw: &RawVehicle,
        read: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Self, LearnedError> {
        let nominal = Vehicle::try_from(raw.clone())?;
        if nominal.layout != quad_dynamics::params::Layout::X {
            return Err(invalid(
                "vehicle rotors.layout",
                "\"plus\"",
                "\"x\": the identification's torques are those of the X layout",
            ));
        }
        let vehicle = &nominal;
        let t = &config.test;
        if !(2..=MAX_SEEDS).contains(&t.seeds) {
            return Err(invalid("test.seeds", t.seeds, format!("2 to {MAX_SEEDS}")));
        }
        if t.base_seed.checked_add(t.seeds as u64).is_none() {
            return Err(invalid(
                "test.base_seed",
                t.base_seed,
                "a seed that leaves room for test.seeds more",
            ));
        }
        if let Some((field, value, expected)) = t.crash.invalid_field() {
            return Err(invalid(format!("test.crash.{field}"), value, expected));
        }
        let sim = config.sim.options();
        sim.validate()?;
        let dt = 1.0 / sim.tick_hz;
        let truth = |field: &str, cfg: &ConditionsConfig, name: &str| -> Result<Conditions, LearnedError> {
            if cfg.mismatch != MismatchConfig::default() {
                return Err(invalid(
                    format!("{field}.mismatch"),
                    "set",
                    "no mismatch: the flights fly the true vehicle of [truth]",
                ));
            }
            let cfg =
                ConditionsConfig { name: name.to_string(), mismatch: config.truth.clone(), ..cfg.clone() };
            let mut c = Conditions::new(cfg, &sim, vehicle)
                .map_err(|source| StudyError::Condition { name: name.to_string(), source })?;
            c.crash = t.crash;
            Ok(c)
        };
        let paths = |field: &str, list: &[NamedTrajectory]| -> Result<Vec<LoopPath>, LearnedError> {
            if list.is_empty() {
                return Err(invalid(field, "[]", "at least one trajectory"));
            }
            let mut out: Vec<LoopPath> = Vec::new();
            for (i, nt) in list.iter().enumerate() {
                if nt.name.is_empty() || out.iter().any(|o| slug(&o.name) == slug(&nt.name)) {
                    return Err(invalid(
                        format!("{field}[{i}].name"),
                        &nt.name,
                        "a non-empty name used once",
                    ));
                }
                let path = Path::new(&nt.path).map_err(RunError::from)?;
                out.push(LoopPath { name: nt.name.clone(), path });
            }
            Ok(out)
        };
        let train_paths = paths("train.trajectory", &config.train.trajectory)?;
        let test_paths = paths("test.trajectory", &t.trajectory)?;
        let train_conditions = truth("train.condition", &config.train.condition, "train")?;
        let train_controller = resolve_controller(&config.train.controller, vehicle, dt, read)?;
        let names: Vec<&str> = train_paths.iter().map(|p| p.name.as_str()).collect();
        config.learn.hybrid().check(&names).map_err(|e| match e {
            sysid::SysIdError::InvalidOption { field, value, expected } => {
                let field = if field == "validation_flights" { "validation" } else { field };
                invalid(format!("learn.{field}"), value, expected)
            }
            other => LearnedError::SysId(other),
        })?;
        if config.learn.validation.len() >= train_paths.len() {
            return Err(invalid(
                "learn.validation",
                format!("{:?}", config.learn.validation),
                "fewer trajectories than [[train.trajectory]] (the rest are fitted)",
            ));
        }
        if t.condition.is_empty() {
            return Err(invalid("test.condition", "[]", "at least one condition"));
        }
        let mut conditions: Vec<LoopCondition> = Vec::new();
        for (i, cfg) in t.condition.iter().enumerate() {
            if cfg.name.is_empty() || conditions.iter().any(|c| slug(&c.name) == slug(&cfg.name)) {
                return Err(invalid(
                    format!("test.condition[{i}].name"),
                    &cfg.name,
                    "a non-empty name used once",
                ));
            }
            let noisy = cfg.estimator != EstimatorKind::Truth || cfg.wind != WindConfig::None;
            let conditions_ = truth(&format!("test.condition[{i}]"), cfg, &cfg.name)?;
            conditions.push(LoopCondition {
                name: cfg.name.clone(),
                seeds: if noisy { t.seeds } else { 1 },
                conditions: conditions_,
            });
        }
        let mut files = Vec::new();
        for name in &t.controllers {
            files.push((name.clone(), resolve_controller(name, vehicle, dt, read)?));
        }
        let mut mpc = Vec::new();
        for name in &t.mpc {
            let text =
                bundled_controller(name).map(str::to_string).or_else(|| read(name)).ok_or_else(|| {
                    RunError::UnknownController {
                        name: name.clone(),
                        known: flight::controllers::BUNDLED_CONTROLLERS.map(|b| b.0).join(", "),
                    }
                })?;
            let raw = RawController::from_toml(&text)
                .map_err(|source| RunError::Controller { name: name.clone(), source })?;
            let RawController::Mpc(raw) = raw else {
                return Err(invalid("test.mpc", name, "an `mpc` controller file"));
            };
            // Validated here for the nominal vehicle (the other models only change the design
            // vehicle's numbers).
            control_pid::mpc::Mpc::new(raw.clone(), vehicle, dt)
                .map_err(|source| RunError::Controller { name: name.clone(), source })?;
            mpc.push((name.clone(), raw));
        }
        if !t.mpc.is_empty() && t.models.is_empty() {
            return Err(invalid("test.models", "[]", "at least one model for the MPC files"));
        }
        let study = Self {
            config,
            nominal_raw: raw.clone(),
            nominal,
            sim,
            train_paths,
            train_conditions,
            train_controller,
            test_paths,
            conditions,
            files,
            mpc,
        };
        let ids: Vec<String> = study.controllers().iter().map(|c| slug(&c.name())).collect();
        for (i, c) in ids.iter().enumerate() {
            if ids[..i].contains(c) {
                return Err(invalid("test.controllers / test.mpc / test.models", c, "each controller once"));
            }
        }
        if ids.is_empty() {
            return Err(invalid("test.controllers / test.mpc", "[]", "at least one controller"));
        }
        Ok(study)
    }

    /// The study's config.
    pub fn config(&self) -> &LearnedConfig {
        &self.config
    }

    /// The nominal vehicle.
    pub fn nominal(&self) -> &Vehicle {
        &self.nominal
    }

    /// The true vehicle (the nominal with `[truth]` applied).
    pub fn truth(&self) -> Vehicle {
        self.config.truth.apply(&self.nominal)
    }

    /// The training trajectories.
    pub fn train_paths(&self) -> &[LoopPath] {
        &self.train_paths
    }

    /// The held-out trajectories.
    pub fn test_paths(&self) -> &[LoopPath] {
        &self.test_paths
    }

    /// The held-out conditions.
    pub fn conditions(&self) -> &[LoopCondition] {
        &self.conditions
    }

    /// The held-out controllers, in table order: the files, then each MPC file with each model.
    pub fn controllers(&self) -> Vec<LoopController> {
        let mut out: Vec<LoopController> =
            self.files.iter().map(|(n, _)| LoopController::File(n.clone())).collect();
        for (file, _) in &self.mpc {
            for &model in &self.config.test.models {
                out.push(LoopController::Mpc { file: file.clone(), model });
            }
        }
        out
    }

    /// Every held-out flight, trajectory-major.
    pub fn units(&self) -> Vec<LoopUnit> {
        let mut out = Vec::new();
        for trajectory in 0..self.test_paths.len() {
            for (condition, c) in self.conditions.iter().enumerate() {
                for controller in self.controllers() {
                    for seed_index in 0..c.seeds {
                        out.push(LoopUnit {
                            trajectory,
                            condition,
                            controller: controller.clone(),
                            seed_index,
                        });
                    }
                }
            }
        }
        out
    }

    /// The record id (file name) of a unit.
    pub fn id(&self, u: &LoopUnit) -> String {
        format!(
            "{}--{}--{}--s{}",
            slug(&self.test_paths[u.trajectory].name),
            slug(&self.conditions[u.condition].name),
            slug(&u.controller.name()),
            u.seed_index
        )
    }
}
