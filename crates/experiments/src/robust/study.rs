//! A validated study: its conditions (the sweeps' points among them), controllers and flights.

use control_pid::Cascade;
use quad_dynamics::{SimOptions, Vehicle, WindConfig};
use serde::{Deserialize, Serialize};

use flight::conditions::{Conditions, ConditionsConfig};
use flight::config::{Prepared, RunOptimizer, prepare};
use flight::controllers::resolve_cascade;
use flight::{Crash, EstimationErrors, Metrics};

use crate::store::slug;

use super::{RobustConfig, StudyError, SweepParameter, invalid};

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
    /// The failsafe took over and landed (`[conditions.failsafe]`; see `flight::Flight::landed_s`).
    Landed,
    /// The failsafe took over but the flight ended before touchdown (neither tracked nor landed).
    FailsafeAirborne,
}

impl FlightOutcome {
    /// How `flight` ended.
    pub fn of(flight: &flight::Flight) -> Self {
        match (flight.crash, flight.landed_s, flight.failsafe_s) {
            (Some(_), ..) => Self::Crashed,
            (None, Some(_), _) => Self::Landed,
            (None, None, Some(_)) => Self::FailsafeAirborne,
            (None, None, None) => Self::Ok,
        }
    }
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
    pub(super) config: RobustConfig,
    pub(super) vehicle: Vehicle,
    pub(super) sim: SimOptions,
    pub(super) prepared: Prepared,
    pub(super) pinn_cascades: Vec<(String, Cascade)>,
    pub(super) conditions: Vec<StudyCondition>,
    pub(super) ideal: Conditions,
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
        if let Some((field, value, expected)) = s.crash.invalid_field() {
            return Err(invalid(format!("study.crash.{field}"), value, expected));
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
