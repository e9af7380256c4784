//! Faults of the vehicle during a flight (#25): what a motor and a battery do mid-flight.
//!
//! * **Loss of effectiveness** of motor `i` from `start_s`: its thrust and drag torque are
//!   `effectiveness` times what its speed gives (a damaged propeller, a failing ESC), i.e. the
//!   mixer sees the speed `w_i sqrt(e)`; the rotor's speed itself, its gyroscopic and aerodynamic
//!   terms are unchanged.
//! * **A slower motor** from `start_s`: its time constant is `time_constant_factor` times the
//!   vehicle's (a worn bearing; the motor model's other settings unchanged; nothing with
//!   `motor.model = "none"`).
//! * **Battery sag**: the voltage falls linearly from `start_v` at t = 0 to `end_v` at
//!   `duration_s` (held beyond), and every rotor's thrust and drag torque scale with
//!   `(V / start_v)^2`. The model is the identified Crazyflie's thrust map: thrust depends on
//!   `x = PWM / 65535 V`, close to `k_T x^2` (docs/identification.md), so a rotor held at the
//!   same command loses thrust with the square of the voltage; the simulator commands rotor speeds,
//!   and the sag is the thrust per commanded speed that an ESC without voltage compensation gives.
//!   The NanoBench flights sag from about 4.1 V to 3.0 V over their minutes.
//!
//! Every factor multiplies: two losses of one motor compound, and the battery acts on all four.
//! With no fault the plant is bit for bit the one without this module.

use serde::{Deserialize, Serialize};

use crate::error::{DynamicsError, Validator};

/// A motor's loss of effectiveness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorLoss {
    /// The motor, 1..=4 (the vehicle's numbering).
    pub motor: usize,
    /// Start, s of flight time.
    pub start_s: f64,
    /// Thrust and torque per squared speed from then on, relative to before, in [0, 1].
    pub effectiveness: f64,
}

/// A motor that turns slower to respond.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlowMotor {
    /// The motor, 1..=4.
    pub motor: usize,
    /// Start, s of flight time.
    pub start_s: f64,
    /// Factor on its time constant from then on, in [1, 20].
    pub time_constant_factor: f64,
}

/// A battery that sags linearly over the flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatterySag {
    /// Voltage at t = 0, V (the voltage the vehicle's thrust coefficient holds at), > 0.
    pub start_v: f64,
    /// Voltage at `duration_s` and after, V, in (0, start_v].
    pub end_v: f64,
    /// How long the sag takes, s, > 0.
    pub duration_s: f64,
}

impl BatterySag {
    /// The voltage at `t`.
    pub fn voltage(&self, t: f64) -> f64 {
        let f = (t / self.duration_s).clamp(0.0, 1.0);
        self.start_v + f * (self.end_v - self.start_v)
    }

    /// The thrust factor at `t`, `(V / start_v)^2`.
    pub fn thrust_factor(&self, t: f64) -> f64 {
        let r = self.voltage(t) / self.start_v;
        r * r
    }
}

/// The vehicle's faults of a flight (`[conditions.vehicle_faults]`); every field optional, the
/// default none.
///
/// ```toml
/// [conditions.vehicle_faults]
/// motor_losses = [{ motor = 1, start_s = 12.0, effectiveness = 0.6 }]
/// slow_motors = [{ motor = 2, start_s = 12.0, time_constant_factor = 3.0 }]
/// battery = { start_v = 4.1, end_v = 3.7, duration_s = 25.0 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleFaults {
    /// Losses of effectiveness.
    pub motor_losses: Vec<MotorLoss>,
    /// Slower motors.
    pub slow_motors: Vec<SlowMotor>,
    /// Battery sag.
    pub battery: Option<BatterySag>,
}

impl VehicleFaults {
    /// Whether any fault is configured.
    pub fn is_none(&self) -> bool {
        *self == VehicleFaults::default()
    }

    /// Checks every field, naming it with its value and allowed range.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let mut v = Validator::default();
        let start = |v: &mut Validator, name: String, t: f64| {
            v.check(t.is_finite() && t >= 0.0, &name, t, "a finite time >= 0");
        };
        let motor = |v: &mut Validator, name: String, m: usize| {
            v.check((1..=4).contains(&m), &name, m, "a motor number in 1..=4");
        };
        for (i, l) in self.motor_losses.iter().enumerate() {
            motor(&mut v, format!("vehicle_faults.motor_losses[{i}].motor"), l.motor);
            start(&mut v, format!("vehicle_faults.motor_losses[{i}].start_s"), l.start_s);
            v.check(
                (0.0..=1.0).contains(&l.effectiveness),
                &format!("vehicle_faults.motor_losses[{i}].effectiveness"),
                l.effectiveness,
                "a fraction in [0, 1]",
            );
        }
        for (i, s) in self.slow_motors.iter().enumerate() {
            motor(&mut v, format!("vehicle_faults.slow_motors[{i}].motor"), s.motor);
            start(&mut v, format!("vehicle_faults.slow_motors[{i}].start_s"), s.start_s);
            v.check(
                (1.0..=20.0).contains(&s.time_constant_factor),
                &format!("vehicle_faults.slow_motors[{i}].time_constant_factor"),
                s.time_constant_factor,
                "a factor in [1, 20]",
            );
        }
        if let Some(b) = &self.battery {
            v.check(
                b.start_v.is_finite() && b.start_v > 0.0,
                "vehicle_faults.battery.start_v",
                b.start_v,
                "a voltage > 0",
            );
            v.check(
                b.end_v > 0.0 && b.end_v <= b.start_v,
                "vehicle_faults.battery.end_v",
                b.end_v,
                format!("a voltage in (0, start_v = {}]", b.start_v),
            );
            v.check(
                b.duration_s.is_finite() && b.duration_s > 0.0,
                "vehicle_faults.battery.duration_s",
                b.duration_s,
                "a finite duration > 0",
            );
        }
        v.finish()
    }

    /// Each rotor's thrust (and drag-torque) factor at `t`.
    pub fn thrust_factors(&self, t: f64) -> [f64; 4] {
        let battery = self.battery.map_or(1.0, |b| b.thrust_factor(t));
        let mut f = [battery; 4];
        for l in self.motor_losses.iter().filter(|l| t >= l.start_s) {
            f[l.motor - 1] *= l.effectiveness;
        }
        f
    }

    /// Each motor's time-constant factor at `t`.
    pub fn time_constant_factors(&self, t: f64) -> [f64; 4] {
        let mut f = [1.0; 4];
        for s in self.slow_motors.iter().filter(|s| t >= s.start_s) {
            f[s.motor - 1] *= s.time_constant_factor;
        }
        f
    }
}
