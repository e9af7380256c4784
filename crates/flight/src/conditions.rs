//! The conditions of a flight: what the controller measures (the true state, or an EKF's estimate
//! from simulated sensors), the air it flies in (still, constant, sinusoidal, gusts or Dryden
//! turbulence) and how the flown vehicle differs from the nominal one every controller was built
//! for (model mismatch). Written as the `[conditions]` section of an experiment config, or a named
//! entry of the robustness study.
//!
//! ```toml
//! [conditions]
//! estimator = "ekf"          # "truth" (the controller reads the true state) or "ekf"
//! sensors = "indoor"         # "indoor": IMU + motion capture; "outdoor": IMU + GNSS + baro + compass
//! [conditions.wind]
//! kind = "dryden"
//! severity = "light"
//! [conditions.mismatch]
//! mass_factor = 1.2          # the flown vehicle is 20 % heavier than the controllers think
//! ```
//!
//! Every random part of a flight (sensor noise, turbulence) is drawn from the flight's seed, one
//! ChaCha stream per source (quad_dynamics::sensors::streams), so that the same seed gives the
//! same flight and another source's presence changes nothing else.

use estimator::{Ekf, EkfConfig};
use quad_dynamics::VehicleFaults;
use quad_dynamics::sensors::{SensorFaults, Sensors, SensorsConfig};
use quad_dynamics::{MotorModel, SimOptions, Vehicle, Wind, WindConfig};
use serde::{Deserialize, Serialize};

use crate::CrashLimits;

/// What the controller flies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The true state (today's ideal flights).
    #[default]
    Truth,
    /// The error-state EKF on the simulated sensors.
    Ekf,
}

/// A named sensor suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorProfile {
    /// IMU at the controller rate and motion capture (position and attitude) at 100 Hz.
    #[default]
    Indoor,
    /// IMU, GNSS-like position and velocity at 10 Hz and a barometer-like altitude.
    Outdoor,
}

/// How the flown vehicle differs from the nominal one (every factor 1 and offset 0: identical).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MismatchConfig {
    /// Factor on the mass, in [0.5, 2].
    pub mass_factor: f64,
    /// Factors on the principal inertias, each in [0.5, 2].
    pub inertia_factor: [f64; 3],
    /// Factor on the thrust coefficient (battery sag: below 1), in [0.5, 1.5].
    pub thrust_coeff_factor: f64,
    /// Factor on the rotor drag-torque coefficient, in [0.5, 1.5].
    pub torque_coeff_factor: f64,
    /// Factor on the motor time constant (2: motors twice as slow), in [0.25, 4].
    pub motor_time_factor: f64,
    /// Factor on the airframe drag coefficients, in [0, 10].
    pub drag_factor: f64,
    /// Centre-of-mass offset from the geometric centre, body FLU, m; each within +-0.05.
    pub com_offset_m: [f64; 3],
    /// Per-motor efficiency (thrust and torque per squared speed), each in [0.5, 1.2].
    pub motor_efficiency: [f64; 4],
    /// Extra command latency, s, in [0, 0.05].
    pub latency_s: f64,
    /// Rotor drag (H-force) the controllers do not model, added to the flown vehicle's
    /// `aero.rotor_drag_coeff`, N/((m/s)(rad/s)), in [0, 1e-3] (RotorS's default is 8.06e-5).
    pub rotor_drag_coeff: f64,
    /// Axial (induced) rotor drag added likewise to `aero.induced_drag_coeff`, in [0, 1e-3].
    pub induced_drag_coeff: f64,
}

impl Default for MismatchConfig {
    fn default() -> Self {
        Self {
            mass_factor: 1.0,
            inertia_factor: [1.0; 3],
            thrust_coeff_factor: 1.0,
            torque_coeff_factor: 1.0,
            motor_time_factor: 1.0,
            drag_factor: 1.0,
            com_offset_m: [0.0; 3],
            motor_efficiency: [1.0; 4],
            latency_s: 0.0,
            rotor_drag_coeff: 0.0,
            induced_drag_coeff: 0.0,
        }
    }
}

/// The `[conditions]` section (every field optional: the default is the ideal world).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ConditionsConfig {
    /// A name for tables and file names (`ideal` when empty).
    pub name: String,
    /// What the controller flies on.
    pub estimator: EstimatorKind,
    /// The sensor suite the EKF reads (ignored with `estimator = "truth"`).
    pub sensors: SensorProfile,
    /// Sensor models replacing the profile's, when given.
    pub sensor_models: Option<SensorsConfig>,
    /// The filter's settings; matched to the sensors' true noise when absent.
    pub ekf: Option<EkfConfig>,
    /// The air.
    pub wind: WindConfig,
    /// The flown vehicle against the nominal one.
    pub mismatch: MismatchConfig,
    /// Faults of the aiding sensors during the flight (occlusions, dropped and glitched fixes,
    /// GNSS outages and jumps; `quad_dynamics::sensors::SensorFaults`): only with
    /// `estimator = "ekf"`.
    pub faults: SensorFaults,
    /// Faults of the vehicle during the flight (a motor's loss of effectiveness, a slower motor,
    /// battery sag; `quad_dynamics::VehicleFaults`), with either estimator.
    pub vehicle_faults: VehicleFaults,
    /// A failsafe around the controller: when the estimate turns unhealthy (its position
    /// uncertainty above the bound) the flight lands (`control_pid::Landing`). Only with
    /// `estimator = "ekf"`.
    pub failsafe: Option<FailsafeConfig>,
}

/// The failsafe (`[conditions.failsafe]`, every field optional): once the filter's position
/// uncertainty `sqrt(trace P_pp)` passes `max_position_sigma_m` (which becomes the EKF's health
/// bound), the controller is set aside for good and the vehicle lands: level, heading held,
/// descending at the landing's rate. The flight ends landed at the first tick on the ground
/// (world z at or below the crash limits' ground plus 5 cm) if it comes down slower than
/// `max_touchdown_speed_m_s` (its metrics end there), and crashed on the ground otherwise. From the
/// take-over on, the distance to the reference is no crash limit (the landing abandons it); the
/// tilt limit still is. The failsafe arms at the first healthy tick (the filter's prior is no lost
/// fix), so a bound the sensors never meet leaves it disarmed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// The health bound, m (default 0.05).
    pub max_position_sigma_m: f64,
    /// The fastest touchdown that is a landing, m/s (default 1).
    pub max_touchdown_speed_m_s: f64,
    /// The landing (`[conditions.failsafe.landing]`).
    pub landing: control_pid::LandingConfig,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            max_position_sigma_m: 0.05,
            max_touchdown_speed_m_s: 1.0,
            landing: control_pid::LandingConfig::default(),
        }
    }
}

/// A `[conditions]` value out of range.
#[derive(Debug, thiserror::Error)]
pub enum ConditionsError {
    /// Fields out of range, every one named.
    #[error("{}", .0.iter().map(|(n, v, e)| format!("`{n}` = {v} is invalid: expected {e}")).collect::<Vec<_>>().join("; "))]
    Invalid(Vec<(String, String, String)>),
    /// The sensors, the wind or the flown vehicle are invalid.
    #[error("conditions: {0}")]
    Dynamics(#[from] quad_dynamics::DynamicsError),
    /// The filter's settings are invalid.
    #[error("conditions.ekf: {0}")]
    Estimator(#[from] estimator::EstimatorError),
    /// The failsafe's landing is invalid.
    #[error("conditions: {0}")]
    Failsafe(#[from] control_pid::ControlError),
}

/// The estimator of a flight with its sensors.
#[derive(Debug, Clone)]
pub struct InLoop {
    /// The sensor models (IMU at the controller rate).
    pub sensors: Sensors,
    /// The filter.
    pub ekf: Ekf,
    /// The failsafe's landing (built for the nominal vehicle, as the controllers are) and its
    /// touchdown limit, m/s.
    pub failsafe: Option<(control_pid::Landing, f64)>,
}

impl InLoop {
    /// The sensors of `profile` with the IMU at `tick_hz` and the EKF matched to their noise, no
    /// failsafe: what `estimator = "ekf"` with `sensors = profile` flies by default.
    ///
    /// # Errors
    /// A tick rate the IMU cannot run at (`sensors.imu_rate_hz`).
    pub fn matched(
        profile: SensorProfile,
        tick_hz: f64,
        gravity_m_s2: f64,
    ) -> Result<Self, quad_dynamics::DynamicsError> {
        let models = ConditionsConfig { sensors: profile, ..ConditionsConfig::default() }.sensor_models();
        let ekf = Ekf::new(EkfConfig::matched(&models, gravity_m_s2)).map_err(
            |estimator::EstimatorError::InvalidParams(v)| quad_dynamics::DynamicsError::InvalidParams(v),
        )?;
        Ok(Self { sensors: Sensors::new(&models, tick_hz)?, ekf, failsafe: None })
    }
}

/// Validated conditions: everything of a flight but its seed. The default is the ideal world.
#[derive(Debug, Clone, Default)]
pub struct Conditions {
    /// The config they came from (written beside results).
    pub config: ConditionsConfig,
    /// `None`: the controller reads the true state.
    pub in_loop: Option<InLoop>,
    /// What counts as a crash of a flight in these conditions (the defaults unless a study sets
    /// its own).
    pub crash: CrashLimits,
}

impl MismatchConfig {
    /// Every field in range, or every one that is not, with its allowed range.
    fn check(&self, errors: &mut Vec<(String, String, String)>) {
        let mut range = |name: String, v: f64, lo: f64, hi: f64| {
            if !(v.is_finite() && v >= lo && v <= hi) {
                errors.push((
                    format!("conditions.mismatch.{name}"),
                    v.to_string(),
                    format!("in [{lo}, {hi}]"),
                ));
            }
        };
        range("mass_factor".into(), self.mass_factor, 0.5, 2.0);
        for (i, f) in self.inertia_factor.iter().enumerate() {
            range(format!("inertia_factor[{i}]"), *f, 0.5, 2.0);
        }
        range("thrust_coeff_factor".into(), self.thrust_coeff_factor, 0.5, 1.5);
        range("torque_coeff_factor".into(), self.torque_coeff_factor, 0.5, 1.5);
        range("motor_time_factor".into(), self.motor_time_factor, 0.25, 4.0);
        range("drag_factor".into(), self.drag_factor, 0.0, 10.0);
        for (i, c) in self.com_offset_m.iter().enumerate() {
            range(format!("com_offset_m[{i}]"), *c, -0.05, 0.05);
        }
        for (i, e) in self.motor_efficiency.iter().enumerate() {
            range(format!("motor_efficiency[{i}]"), *e, 0.5, 1.2);
        }
        range("latency_s".into(), self.latency_s, 0.0, 0.05);
        range("rotor_drag_coeff".into(), self.rotor_drag_coeff, 0.0, 1e-3);
        range("induced_drag_coeff".into(), self.induced_drag_coeff, 0.0, 1e-3);
    }

    /// The vehicle the plant flies: `nominal` with these factors applied.
    pub fn apply(&self, nominal: &Vehicle) -> Vehicle {
        let mut v = nominal.clone();
        v.mass_kg *= self.mass_factor;
        for i in 0..3 {
            v.inertia[i] *= self.inertia_factor[i];
        }
        v.thrust_coeff *= self.thrust_coeff_factor;
        v.drag_torque_coeff *= self.torque_coeff_factor;
        v.drag_coeff *= self.drag_factor;
        v.motor = scaled_motor(v.motor, self.motor_time_factor);
        v.com_offset_m += nalgebra::Vector3::from(self.com_offset_m);
        for i in 0..4 {
            v.motor_efficiency[i] *= self.motor_efficiency[i];
        }
        v.rotor_drag_coeff += self.rotor_drag_coeff;
        v.induced_drag_coeff += self.induced_drag_coeff;
        v
    }
}

/// A motor model with its time constant times `factor`.
pub fn scaled_motor(motor: MotorModel, factor: f64) -> MotorModel {
    match motor {
        MotorModel::None => MotorModel::None,
        MotorModel::FirstOrder { tau_s } => MotorModel::FirstOrder { tau_s: tau_s * factor },
        MotorModel::SecondOrder { tau_s, zeta } => MotorModel::SecondOrder { tau_s: tau_s * factor, zeta },
    }
}

impl ConditionsConfig {
    /// The name in tables: the given one, else `ideal` for the default conditions, else `custom`.
    pub fn label(&self) -> String {
        if !self.name.is_empty() {
            self.name.clone()
        } else if self.is_ideal() {
            "ideal".into()
        } else {
            "custom".into()
        }
    }

    /// Whether this is the default section, every field unset (what configs leave out when written).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Whether these are the ideal conditions (the truth, still air, the nominal vehicle).
    pub fn is_ideal(&self) -> bool {
        self.estimator == EstimatorKind::Truth
            && self.wind == WindConfig::None
            && self.mismatch == MismatchConfig::default()
    }

    /// The sensor models of these conditions.
    pub fn sensor_models(&self) -> SensorsConfig {
        self.sensor_models.clone().unwrap_or_else(|| match self.sensors {
            SensorProfile::Indoor => SensorsConfig::indoor(),
            SensorProfile::Outdoor => SensorsConfig::outdoor(),
        })
    }
}

impl Conditions {
    /// Validates `config` for flights at the rates of `sim` of `nominal` (the IMU runs at the
    /// controller rate), reporting every invalid field.
    pub fn new(
        config: ConditionsConfig,
        sim: &SimOptions,
        nominal: &Vehicle,
    ) -> Result<Self, ConditionsError> {
        let mut errors = Vec::new();
        config.mismatch.check(&mut errors);
        if config.estimator == EstimatorKind::Truth && !config.faults.is_none() {
            errors.push((
                "conditions.faults".to_string(),
                "set".to_string(),
                "no faults with estimator = \"truth\": they act on the sensors the EKF reads (estimator = \"ekf\")"
                    .to_string(),
            ));
        }
        if config.estimator == EstimatorKind::Truth && config.failsafe.is_some() {
            errors.push((
                "conditions.failsafe".to_string(),
                "set".to_string(),
                "no failsafe with estimator = \"truth\": it acts on the EKF's health (estimator = \"ekf\")"
                    .to_string(),
            ));
        }
        if let Some(f) = &config.failsafe {
            if let Some(b) = config.ekf.as_ref().and_then(|e| e.max_position_sigma_m)
                && b != f.max_position_sigma_m
            {
                errors.push((
                    "conditions.ekf.max_position_sigma_m".to_string(),
                    b.to_string(),
                    format!(
                        "absent or the failsafe's bound ({}): the failsafe sets the filter's health bound",
                        f.max_position_sigma_m
                    ),
                ));
            }
            for (name, v) in [
                ("conditions.failsafe.max_position_sigma_m", f.max_position_sigma_m),
                ("conditions.failsafe.max_touchdown_speed_m_s", f.max_touchdown_speed_m_s),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    errors.push((name.to_string(), v.to_string(), "a finite number > 0".to_string()));
                }
            }
        }
        if !errors.is_empty() {
            return Err(ConditionsError::Invalid(errors));
        }
        config.mismatch.apply(nominal).validate()?;
        config.vehicle_faults.validate()?;
        // The wind is checked now (with a placeholder seed, over the options' duration); each
        // flight draws its own realisation, as long as the flight.
        wind_of(&config.wind, 0, sim.duration_s)?;
        let in_loop = match config.estimator {
            EstimatorKind::Truth => None,
            EstimatorKind::Ekf => {
                let models = config.sensor_models();
                let sensors = Sensors::new(&models, sim.tick_hz)?.with_faults(&config.faults)?;
                let mut ekf_cfg =
                    config.ekf.clone().unwrap_or_else(|| EkfConfig::matched(&models, nominal.gravity));
                let failsafe = match &config.failsafe {
                    Some(f) => {
                        ekf_cfg.max_position_sigma_m = Some(f.max_position_sigma_m);
                        Some((control_pid::Landing::new(&f.landing, nominal)?, f.max_touchdown_speed_m_s))
                    }
                    None => None,
                };
                Some(InLoop { sensors, ekf: Ekf::new(ekf_cfg)?, failsafe })
            }
        };
        Ok(Self { config, in_loop, crash: CrashLimits::default() })
    }

    /// The ideal world with the old-style perturbation: extra latency and slower motors.
    pub fn perturbed(latency_s: f64, motor_slowdown: f64) -> Self {
        let mismatch = MismatchConfig { latency_s, motor_time_factor: motor_slowdown, ..Default::default() };
        Self { config: ConditionsConfig { mismatch, ..Default::default() }, ..Self::default() }
    }

    /// The wind of a flight of `duration_s` with `seed`.
    pub fn wind(&self, seed: u64, duration_s: f64) -> Result<Wind, quad_dynamics::DynamicsError> {
        wind_of(&self.config.wind, seed, duration_s)
    }
}

/// The wind of a flight: the config's, with random winds drawn from the flight's seed (added to
/// the config's own seed) and a Dryden realisation covering the flight (its `duration_s` is
/// replaced by the flight's length plus 1 s: a realisation's values do not depend on its length).
pub fn wind_of(
    cfg: &WindConfig,
    flight_seed: u64,
    duration_s: f64,
) -> Result<Wind, quad_dynamics::DynamicsError> {
    Wind::try_from(seeded(cfg, flight_seed, duration_s))
}

/// The config with its random winds' seeds moved by the flight's and a Dryden realisation
/// covering the flight (a discrete gust's base wind likewise).
fn seeded(cfg: &WindConfig, flight_seed: u64, duration_s: f64) -> WindConfig {
    let mut cfg = cfg.clone();
    match &mut cfg {
        WindConfig::Dryden { seed, duration_s: d, .. } => {
            // A realisation begins with its shorter ones: its length changes none of its values.
            *seed = seed.wrapping_add(flight_seed);
            *d = duration_s + 1.0;
        }
        WindConfig::Gusts { seed, .. } => *seed = seed.wrapping_add(flight_seed),
        WindConfig::DiscreteGust { on, .. } => **on = seeded(on, flight_seed, duration_s),
        _ => {}
    }
    cfg
}

/// Dryden turbulence at `wind_speed_6m_m_s` with the other settings of `like` when it is a Dryden
/// wind, else the defaults.
pub fn dryden_at(like: &WindConfig, wind_speed_6m_m_s: f64) -> WindConfig {
    use quad_dynamics::turbulence::{DEFAULT_ALTITUDE_M, DEFAULT_DURATION_S, DEFAULT_SAMPLE_S};
    match like {
        WindConfig::Dryden {
            altitude_m, mean_m_s, duration_s, sample_s, seed, profile_heading_deg, ..
        } => WindConfig::Dryden {
            severity: None,
            wind_speed_6m_m_s: Some(wind_speed_6m_m_s),
            altitude_m: *altitude_m,
            airspeed_m_s: None,
            mean_m_s: *mean_m_s,
            duration_s: *duration_s,
            sample_s: *sample_s,
            seed: *seed,
            profile_heading_deg: *profile_heading_deg,
        },
        _ => WindConfig::Dryden {
            severity: None,
            wind_speed_6m_m_s: Some(wind_speed_6m_m_s),
            altitude_m: DEFAULT_ALTITUDE_M,
            airspeed_m_s: None,
            mean_m_s: [0.0; 3],
            duration_s: DEFAULT_DURATION_S,
            sample_s: DEFAULT_SAMPLE_S,
            seed: 0,
            profile_heading_deg: None,
        },
    }
}
