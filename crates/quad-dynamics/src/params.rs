//! Vehicle parameters: the raw TOML form and the validated [`Vehicle`].
//!
//! A vehicle file has four sections (and an optional fifth); every number carries its unit in
//! its name:
//!
//! ```toml
//! name = "paper"
//! mass_kg = 1.2
//! gravity_m_s2 = 9.81
//! inertia_kg_m2 = [0.0123, 0.0123, 0.0224]   # diagonal, body FLU axes
//! com_offset_m = [0.0, 0.0, 0.0]  # optional: centre of mass from the geometric centre, body FLU
//!
//! [rotors]
//! layout = "x"                  # "x" or "plus"
//! motor_offset_m = 0.16         # x: motors at (+-d, +-d); plus: at distance d on the axes
//! motor_height_m = 0.05         # rotor plane above the centre: only the [aero] forces use it
//! thrust_coeff = 1.076e-5       # b, N/(rad/s)^2
//! drag_torque_coeff = 1.632e-7  # c, N m/(rad/s)^2
//! rotor_inertia_kg_m2 = 2.7e-5  # Jp, for the gyroscopic torque
//! gyroscopic = true
//! speed_min_rad_s = 75.0
//! speed_max_rad_s = 925.0
//! efficiency = [1.0, 1.0, 1.0, 1.0]   # optional: motor i gives eta_i b w^2 and eta_i c w^2
//!
//! [motor]
//! model = "second_order"        # "none", "first_order" or "second_order"
//! time_constant_s = 0.015
//! damping = 1.0                 # second order only
//!
//! [drag]
//! model = "quadratic"           # "none" or "quadratic"
//! coeff_n_per_m2_s2 = [0.1, 0.1, 0.1]   # per world axis, on velocity relative to the wind
//!
//! [aero]                        # optional, all zero by default (then the plant skips it)
//! rotor_drag_coeff = 0.0        # k_h: in-plane rotor drag -k_h w_i v_perp,i, N/((m/s)(rad/s))
//! induced_drag_coeff = 0.0      # k_z: axial rotor drag -k_z w_i v_z,i, N/((m/s)(rad/s))
//! ```
//!
//! The centre-of-mass offset and the motor efficiencies exist to fly a plant that differs from
//! the nominal vehicle its controllers were built for (model mismatch); with their defaults every
//! number is the same, bit for bit, as without them.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{DynamicsError, Validator};

/// Where the four motors sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Motors on the diagonals: 1 front-left, 2 front-right, 3 rear-right, 4 rear-left.
    X,
    /// Motors on the body axes: 1 front, 2 right, 3 rear, 4 left.
    Plus,
}

/// Rotor speed response to its command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotorModelKind {
    /// The rotor speed equals the (clamped) command at once.
    None,
    /// `w' = (w_cmd - w) / tau`.
    FirstOrder,
    /// `w'' = (w_cmd - w) / tau^2 - 2 zeta w' / tau`.
    SecondOrder,
}

/// Aerodynamic drag on the airframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DragModelKind {
    /// No drag.
    None,
    /// `F_i = -k_i |v_rel,i| v_rel,i` per world axis, `v_rel` the velocity relative to the wind.
    Quadratic,
}

/// The `[rotors]` section as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawRotors {
    pub layout: Layout,
    pub motor_offset_m: f64,
    #[serde(default)]
    pub motor_height_m: f64,
    pub thrust_coeff: f64,
    pub drag_torque_coeff: f64,
    pub rotor_inertia_kg_m2: f64,
    #[serde(default = "yes")]
    pub gyroscopic: bool,
    pub speed_min_rad_s: f64,
    pub speed_max_rad_s: f64,
    #[serde(default = "ones4")]
    pub efficiency: [f64; 4],
}

fn yes() -> bool {
    true
}

fn ones4() -> [f64; 4] {
    [1.0; 4]
}

/// The `[motor]` section as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawMotor {
    pub model: MotorModelKind,
    #[serde(default)]
    pub time_constant_s: f64,
    #[serde(default = "one")]
    pub damping: f64,
}

fn one() -> f64 {
    1.0
}

/// The `[drag]` section as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawDrag {
    pub model: DragModelKind,
    #[serde(default)]
    pub coeff_n_per_m2_s2: [f64; 3],
}

/// The optional `[aero]` section as written in TOML (rotor drag once the air moves).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawAero {
    #[serde(default)]
    pub rotor_drag_coeff: f64,
    #[serde(default)]
    pub induced_drag_coeff: f64,
}

/// A vehicle file as written in TOML, before validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawVehicle {
    #[serde(default)]
    pub name: String,
    pub mass_kg: f64,
    pub gravity_m_s2: f64,
    pub inertia_kg_m2: [f64; 3],
    #[serde(default)]
    pub com_offset_m: [f64; 3],
    pub rotors: RawRotors,
    pub motor: RawMotor,
    pub drag: RawDrag,
    #[serde(default)]
    pub aero: RawAero,
}

/// Validated motor dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotorModel {
    /// Rotor speed = clamped command.
    None,
    /// First-order lag with time constant `tau_s`.
    FirstOrder {
        /// Time constant, s.
        tau_s: f64,
    },
    /// Second-order lag with natural period `tau_s` and damping ratio `zeta`.
    SecondOrder {
        /// Time constant (1 / natural frequency), s.
        tau_s: f64,
        /// Damping ratio.
        zeta: f64,
    },
}

/// One motor: position in the body frame and spin direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motor {
    /// Position in body FLU, m.
    pub position_m: Vector3<f64>,
    /// +1 if the rotor spins counter-clockwise seen from above (angular velocity along +z body),
    /// -1 if clockwise.
    pub spin: f64,
}

/// A validated vehicle. Build it from TOML with [`Vehicle::from_toml`] or from a [`RawVehicle`]
/// with `TryFrom`; the fields are public for reading, and [`Vehicle::validate`] re-checks them after
/// an edit in code.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    /// Name from the file (informational).
    pub name: String,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Gravity, m/s^2 (acts along -z world).
    pub gravity: f64,
    /// Diagonal inertia in body axes, kg m^2.
    pub inertia: Vector3<f64>,
    /// The four motors, numbered as in the layout.
    pub motors: [Motor; 4],
    /// Layout the motors came from.
    pub layout: Layout,
    /// Motor offset from the file, m.
    pub motor_offset_m: f64,
    /// Height of the rotor plane above the geometric centre, m (the moment arm of the `[aero]`
    /// rotor forces; the thrust, along body z, takes no torque from it).
    pub motor_height_m: f64,
    /// Thrust coefficient b: thrust = b w^2, N/(rad/s)^2.
    pub thrust_coeff: f64,
    /// Drag-torque coefficient c: torque = c w^2, N m/(rad/s)^2.
    pub drag_torque_coeff: f64,
    /// Rotor (and motor) inertia about its axis, kg m^2.
    pub rotor_inertia: f64,
    /// Whether the gyroscopic torque of the rotors acts on the body.
    pub gyroscopic: bool,
    /// Rotor speed limits, rad/s.
    pub speed_min: f64,
    /// Rotor speed limits, rad/s.
    pub speed_max: f64,
    /// Motor dynamics.
    pub motor: MotorModel,
    /// Quadratic drag coefficients per world axis, N/(m/s)^2 (zero when drag is off).
    pub drag_coeff: Vector3<f64>,
    /// Centre of mass minus geometric centre, body FLU, m: the motors act at
    /// `position_m - com_offset_m` from the centre of mass (inertia unchanged). Default zero.
    pub com_offset_m: Vector3<f64>,
    /// Per-motor efficiency `eta_i`: motor i gives thrust `eta_i b w_i^2` and drag torque
    /// `eta_i c w_i^2`. Default 1.
    pub motor_efficiency: [f64; 4],
    /// In-plane rotor drag (H-force, blade flapping) `k_h`: rotor i feels
    /// `-k_h w_i (v_x, v_y)_i` on its air-relative velocity in body axes, N/((m/s)(rad/s)).
    pub rotor_drag_coeff: f64,
    /// Axial (induced) rotor drag `k_z`: `-k_z w_i v_z,i`, N/((m/s)(rad/s)).
    pub induced_drag_coeff: f64,
}

/// The paper's vehicle (the public Quadcopter_SimCon parameters), as TOML.
pub const PAPER_VEHICLE_TOML: &str = include_str!("../../../configs/vehicles/paper.toml");

impl Vehicle {
    /// Parses and validates a vehicle from TOML text.
    pub fn from_toml(text: &str) -> Result<Self, DynamicsError> {
        let raw: RawVehicle = toml::from_str(text)?;
        Self::try_from(raw)
    }

    /// The paper's default vehicle (configs/vehicles/paper.toml, compiled in).
    pub fn paper() -> Self {
        Self::from_toml(PAPER_VEHICLE_TOML).expect("the bundled vehicle file is valid")
    }

    /// Inertia as a diagonal matrix.
    pub fn inertia_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.inertia)
    }

    /// The rotor speed at which four equal rotors carry the weight: `sqrt(m g / (4 b))`.
    pub fn hover_speed(&self) -> f64 {
        (self.mass_kg * self.gravity / (4.0 * self.thrust_coeff)).sqrt()
    }

    /// Whether the `[aero]` rotor forces are on (either coefficient non-zero).
    pub fn has_rotor_aero(&self) -> bool {
        self.rotor_drag_coeff != 0.0 || self.induced_drag_coeff != 0.0
    }

    /// Re-checks every field, reporting every invalid one.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let mut v = Validator::new();
        v.positive("mass_kg", self.mass_kg);
        v.positive("gravity_m_s2", self.gravity);
        for (i, name) in ["inertia_kg_m2[0]", "inertia_kg_m2[1]", "inertia_kg_m2[2]"].iter().enumerate() {
            v.positive(name, self.inertia[i]);
        }
        v.positive("rotors.motor_offset_m", self.motor_offset_m);
        v.non_negative("rotors.motor_height_m", self.motor_height_m);
        v.positive("rotors.thrust_coeff", self.thrust_coeff);
        v.non_negative("rotors.drag_torque_coeff", self.drag_torque_coeff);
        v.non_negative("rotors.rotor_inertia_kg_m2", self.rotor_inertia);
        v.non_negative("rotors.speed_min_rad_s", self.speed_min);
        v.positive("rotors.speed_max_rad_s", self.speed_max);
        v.check(
            self.speed_min < self.speed_max,
            "rotors.speed_min_rad_s",
            self.speed_min,
            format!("< rotors.speed_max_rad_s ({})", self.speed_max),
        );
        match self.motor {
            MotorModel::None => {}
            MotorModel::FirstOrder { tau_s } => v.positive("motor.time_constant_s", tau_s),
            MotorModel::SecondOrder { tau_s, zeta } => {
                v.positive("motor.time_constant_s", tau_s);
                v.positive("motor.damping", zeta);
            }
        }
        for i in 0..3 {
            v.non_negative(&format!("drag.coeff_n_per_m2_s2[{i}]"), self.drag_coeff[i]);
        }
        for i in 0..3 {
            v.finite(&format!("com_offset_m[{i}]"), self.com_offset_m[i]);
        }
        let offset = self.com_offset_m.norm();
        if offset.is_finite() {
            v.check(
                offset < self.motor_offset_m,
                "com_offset_m",
                format!("{:?} (norm {offset})", self.com_offset_m.as_slice()),
                format!("norm < rotors.motor_offset_m ({})", self.motor_offset_m),
            );
        }
        for (i, &eta) in self.motor_efficiency.iter().enumerate() {
            v.check(
                eta.is_finite() && eta > 0.0 && eta <= 1.5,
                &format!("rotors.efficiency[{i}]"),
                eta,
                "a number in (0, 1.5]",
            );
        }
        v.non_negative("aero.rotor_drag_coeff", self.rotor_drag_coeff);
        v.non_negative("aero.induced_drag_coeff", self.induced_drag_coeff);
        v.finish()
    }

    /// Motor geometry of a layout: positions in body FLU and spin directions.
    ///
    /// Motors 1 and 3 spin clockwise seen from above, 2 and 4 counter-clockwise.
    pub fn motors_of(layout: Layout, offset_m: f64) -> [Motor; 4] {
        let d = offset_m;
        let pos = match layout {
            Layout::X => [(d, d), (d, -d), (-d, -d), (-d, d)],
            Layout::Plus => [(d, 0.0), (0.0, -d), (-d, 0.0), (0.0, d)],
        };
        let spin = [-1.0, 1.0, -1.0, 1.0];
        std::array::from_fn(|i| Motor { position_m: Vector3::new(pos[i].0, pos[i].1, 0.0), spin: spin[i] })
    }
}

impl TryFrom<RawVehicle> for Vehicle {
    type Error = DynamicsError;

    fn try_from(raw: RawVehicle) -> Result<Self, Self::Error> {
        // What the chosen models ignore is still in the file: a non-finite number there is a
        // corrupt file, not a value to drop.
        let mut unused = Validator::new();
        if raw.motor.model != MotorModelKind::SecondOrder {
            unused.finite("motor.damping", raw.motor.damping);
            if raw.motor.model == MotorModelKind::None {
                unused.finite("motor.time_constant_s", raw.motor.time_constant_s);
            }
        }
        if raw.drag.model == DragModelKind::None {
            for (i, c) in raw.drag.coeff_n_per_m2_s2.iter().enumerate() {
                unused.finite(&format!("drag.coeff_n_per_m2_s2[{i}]"), *c);
            }
        }
        unused.finish()?;
        let motor = match raw.motor.model {
            MotorModelKind::None => MotorModel::None,
            MotorModelKind::FirstOrder => MotorModel::FirstOrder { tau_s: raw.motor.time_constant_s },
            MotorModelKind::SecondOrder => {
                MotorModel::SecondOrder { tau_s: raw.motor.time_constant_s, zeta: raw.motor.damping }
            }
        };
        let drag_coeff = match raw.drag.model {
            DragModelKind::None => Vector3::zeros(),
            DragModelKind::Quadratic => Vector3::from(raw.drag.coeff_n_per_m2_s2),
        };
        let r = &raw.rotors;
        let vehicle = Vehicle {
            name: raw.name,
            mass_kg: raw.mass_kg,
            gravity: raw.gravity_m_s2,
            inertia: Vector3::from(raw.inertia_kg_m2),
            motors: Vehicle::motors_of(r.layout, r.motor_offset_m),
            layout: r.layout,
            motor_offset_m: r.motor_offset_m,
            motor_height_m: r.motor_height_m,
            thrust_coeff: r.thrust_coeff,
            drag_torque_coeff: r.drag_torque_coeff,
            rotor_inertia: r.rotor_inertia_kg_m2,
            gyroscopic: r.gyroscopic,
            speed_min: r.speed_min_rad_s,
            speed_max: r.speed_max_rad_s,
            motor,
            drag_coeff,
            com_offset_m: Vector3::from(raw.com_offset_m),
            motor_efficiency: r.efficiency,
            rotor_drag_coeff: raw.aero.rotor_drag_coeff,
            induced_drag_coeff: raw.aero.induced_drag_coeff,
        };
        vehicle.validate()?;
        Ok(vehicle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_vehicle_hover_speed() {
        let v = Vehicle::paper();
        assert!((v.hover_speed() - 522.98).abs() < 0.01, "{}", v.hover_speed());
    }

    #[test]
    fn reports_every_invalid_field() {
        let text = PAPER_VEHICLE_TOML
            .replace("mass_kg = 1.2", "mass_kg = -1.0")
            .replace("speed_min_rad_s = 75.0", "speed_min_rad_s = 1000.0");
        let err = Vehicle::from_toml(&text).unwrap_err().to_string();
        assert!(err.contains("mass_kg") && err.contains("> 0"), "{err}");
        assert!(err.contains("rotors.speed_min_rad_s") && err.contains("< rotors.speed_max_rad_s"), "{err}");
    }

    #[test]
    fn nan_and_zero_inertia_rejected() {
        let text = PAPER_VEHICLE_TOML.replace("mass_kg = 1.2", "mass_kg = nan").replace("0.0224", "0.0");
        let err = Vehicle::from_toml(&text).unwrap_err().to_string();
        assert!(err.contains("`mass_kg` = NaN"), "{err}");
        assert!(err.contains("inertia_kg_m2[2]"), "{err}");
    }

    #[test]
    fn unknown_key_and_wrong_type_named() {
        let err =
            Vehicle::from_toml(&PAPER_VEHICLE_TOML.replace("mass_kg", "masss_kg")).unwrap_err().to_string();
        assert!(err.contains("masss_kg"), "{err}");
        let err = Vehicle::from_toml(&PAPER_VEHICLE_TOML.replace("mass_kg = 1.2", "mass_kg = \"heavy\""))
            .unwrap_err()
            .to_string();
        assert!(err.contains("mass_kg") && err.contains("line"), "{err}");
    }
}
