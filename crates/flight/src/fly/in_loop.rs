//! The estimator in the loop: at every tick the IMU is sampled from the true state and its
//! derivative, the EKF predicts with it and corrects with every aiding fix that is due, and the
//! controller reads the estimate. Only the metrics read the true state.

use estimator::{EkfState, Estimator, InitialBelief};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::{FaultCounts, Measurement, SensorState};
use quad_dynamics::state::{block, idx};
use quad_dynamics::{Quadcopter, StateVector, Tick, Wind};
use serde::{Deserialize, Serialize};

use crate::conditions::InLoop;

/// How far the estimate was from the truth over a flight (at the controller's ticks).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EstimationErrors {
    /// Root mean square of the position error norm, m.
    pub position_rms_m: f64,
    /// Largest position error norm, m.
    pub position_max_m: f64,
    /// Root mean square of the velocity error norm, m/s.
    pub velocity_rms_m_s: f64,
    /// Root mean square of the attitude error angle, rad.
    pub attitude_rms_rad: f64,
    /// Largest attitude error angle, rad.
    pub attitude_max_rad: f64,
    /// Fixes the filter applied.
    #[serde(default)]
    pub fixes_applied: usize,
    /// Fixes it could not use (a non-finite residual or an innovation covariance that is not
    /// positive definite) or its gate rejected: nothing is dropped silently.
    #[serde(default)]
    pub fixes_refused: usize,
    /// Times the gate timed out and the filter re-opened (`EkfConfig::gate_timeout_s`).
    #[serde(default)]
    pub gate_reopened: usize,
    /// Time the estimate was unhealthy (its position uncertainty above the EKF's
    /// `max_position_sigma_m`), s.
    #[serde(default)]
    pub unhealthy_s: f64,
    /// When it first was, s (`None`: never).
    #[serde(default)]
    pub first_unhealthy_s: Option<f64>,
    /// Largest position uncertainty of the filter (`sqrt(trace P_pp)`), m.
    #[serde(default)]
    pub position_sigma_max_m: f64,
    /// What the sensor faults did.
    #[serde(default)]
    pub faults: FaultCounts,
}

/// One flight's estimator: the sensors' and the filter's state, and the error sums (the sensor
/// models and the filter themselves are the flight's [`InLoop`], passed to each tick). Made by
/// [`InLoop::start`] (or [`InLoop::start_at`] for a loop stepped by hand, which ticks it with
/// [`quad_dynamics::Tick::new`]).
#[derive(Debug, Clone)]
pub struct InLoopState {
    sensor_state: SensorState,
    filter: EkfState,
    fixes: Vec<Measurement>,
    gravity: f64,
    sums: [f64; 3],
    max: [f64; 2],
    ticks: usize,
    applied: usize,
    refused: usize,
    /// Time of the previous tick (for the unhealthy time), s.
    last_t: Option<f64>,
    unhealthy_s: f64,
    first_unhealthy_s: Option<f64>,
    sigma_max: f64,
    /// The health at the last tick.
    healthy: bool,
}

impl InLoop {
    /// Starts the sensors from `seed` and the filter at the true initial state `x0` (unknown
    /// biases: zero, with the filter's initial uncertainty); its first tick is at `x0`'s time.
    pub fn start(&self, seed: u64, x0: &StateVector, gravity: f64) -> InLoopState {
        let e = block(x0, idx::EULER);
        let belief = InitialBelief {
            t: 0.0,
            position: block(x0, idx::POS),
            velocity: block(x0, idx::VEL),
            attitude: UnitQuaternion::from_euler_angles(e.x, e.y, e.z),
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
        };
        InLoopState {
            sensor_state: self.sensors.start(seed),
            filter: self.ekf.init(&belief),
            fixes: Vec::with_capacity(self.sensors.max_fixes_per_call()),
            gravity,
            sums: [0.0; 3],
            max: [0.0; 2],
            ticks: 0,
            applied: 0,
            refused: 0,
            last_t: None,
            unhealthy_s: 0.0,
            first_unhealthy_s: None,
            sigma_max: 0.0,
            healthy: true,
        }
    }
}

impl InLoop {
    /// [`InLoop::start`] at `x0` and its first tick there at `t0`, under `x0`'s rotor speeds (as
    /// `quad_dynamics::simulate_observed`'s first tick): a loop stepped by hand then ticks it after
    /// every step.
    pub fn start_at(
        &self,
        seed: u64,
        t0: f64,
        x0: &StateVector,
        plant: &Quadcopter,
        wind: &Wind,
    ) -> InLoopState {
        let mut s = self.start(seed, x0, plant.vehicle().gravity);
        let acting: [f64; 4] = std::array::from_fn(|i| x0[idx::ROTOR + i]);
        s.tick(self, &Tick::new(t0, x0, plant, wind, &acting));
        s
    }
}

impl InLoopState {
    /// One tick of the sensors and filter of `in_loop` (those this was started by): sense,
    /// predict, correct; the estimate as the state the controller reads.
    pub fn tick(&mut self, in_loop: &InLoop, tick: &Tick<'_>) -> StateVector {
        let (t, x) = (tick.t, tick.state);
        let (sensors, ekf) = (&in_loop.sensors, &in_loop.ekf);
        let imu = sensors.imu(&mut self.sensor_state, t, x, &tick.derivative(), self.gravity);
        ekf.predict(&mut self.filter, &imu);
        self.fixes.clear();
        sensors.measure(&mut self.sensor_state, t, x, &mut self.fixes);
        for m in &self.fixes {
            if ekf.correct(&mut self.filter, m).is_accepted() {
                self.applied += 1;
            } else {
                self.refused += 1;
            }
        }
        self.sigma_max = self.sigma_max.max(self.filter.position_sigma_m());
        self.healthy = ekf.is_healthy(&self.filter);
        if !self.healthy {
            self.unhealthy_s += self.last_t.map_or(0.0, |t0| t - t0);
            self.first_unhealthy_s.get_or_insert(t);
        }
        self.last_t = Some(t);
        // The nominal state is the estimate; its covariance (`Ekf::estimate`) is not needed here.
        let est = self.filter.nominal();
        let e = block(x, idx::EULER);
        let truth = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
        let dp = (est.position - block(x, idx::POS)).norm();
        let dv = (est.velocity - block(x, idx::VEL)).norm();
        let da = est.attitude.angle_to(&truth);
        self.sums[0] += dp * dp;
        self.sums[1] += dv * dv;
        self.sums[2] += da * da;
        self.max[0] = self.max[0].max(dp);
        self.max[1] = self.max[1].max(da);
        self.ticks += 1;
        self.filter.state_vector()
    }

    /// The estimate as a plant state vector (what the last tick returned).
    pub fn estimate(&self) -> StateVector {
        self.filter.state_vector()
    }

    /// Whether the filter's estimate was healthy at the last tick (`estimator::Ekf::is_healthy`).
    pub fn is_healthy(&self) -> bool {
        self.healthy
    }

    /// The error summary of the flight so far.
    pub fn errors(&self) -> EstimationErrors {
        let n = self.ticks.max(1) as f64;
        EstimationErrors {
            position_rms_m: (self.sums[0] / n).sqrt(),
            position_max_m: self.max[0],
            velocity_rms_m_s: (self.sums[1] / n).sqrt(),
            attitude_rms_rad: (self.sums[2] / n).sqrt(),
            attitude_max_rad: self.max[1],
            fixes_applied: self.applied,
            fixes_refused: self.refused,
            gate_reopened: self.filter.gate_reopened(),
            unhealthy_s: self.unhealthy_s,
            first_unhealthy_s: self.first_unhealthy_s,
            position_sigma_max_m: self.sigma_max,
            faults: self.sensor_state.fault_counts(),
        }
    }
}
