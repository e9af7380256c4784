//! Sensor faults during a flight (#25): what real aiding sensors do that white noise does not.
//!
//! * **Motion capture**: occlusions (no fix inside a time window: markers hidden), dropped
//!   frames (each due fix lost with a probability; the project's Crazyflie logs drop 1-11 Vicon
//!   frames per flight) and glitches (a fix off by a fixed distance in a random direction with a
//!   probability, as a mislabelled marker does).
//! * **GNSS**: outages (no fix inside a window) and multipath jumps (inside a window every fix
//!   is offset by a fixed vector).
//! * **IMU**: bias steps (from a time on, the gyro and the accelerometer read a further constant
//!   bias, as after a shock or a temperature jump) and saturation (each axis clipped at the
//!   sensor's range: readings at `+-range`, and the delta angle and delta velocity of an interval
//!   at `+-range dt`, which is what a saturated IMU integrates when the true rate stays beyond the
//!   range over the interval).
//!
//! Faults act on the fixes the sensor model has already drawn (so a flight's sensor noise is the
//! same with and without them: a fault removes or moves a fix, it never shifts another fix's
//! noise) and draw their own randomness from the fault stream ([`super::streams::FAULTS`]): five
//! numbers per due motion-capture fix when any random mocap fault is configured (drop, glitch,
//! then the glitch direction's three normals), none otherwise. With the default (no fault) every
//! flight is bit for bit what it was.

use nalgebra::Vector3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::{GnssFix, ImuSample, PoseFix};
use crate::error::{DynamicsError, Validator};

/// A time window of a fault: from `start_s` for `duration_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultWindow {
    /// Start, s of flight time.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
}

impl FaultWindow {
    /// Whether `t` is inside `[start, start + duration)`.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

/// A GNSS multipath jump: every fix inside the window is offset by `offset_m` (world ENU).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssJump {
    /// Start, s of flight time.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// The position offset, m, world ENU.
    pub offset_m: [f64; 3],
}

impl GnssJump {
    /// Its time window.
    pub fn window(&self) -> FaultWindow {
        FaultWindow { start_s: self.start_s, duration_s: self.duration_s }
    }
}

/// An IMU bias step: from `start_s` on, the readings carry these biases on top of the model's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuBiasStep {
    /// Start, s of flight time.
    pub start_s: f64,
    /// Gyro bias added, body FLU, rad/s.
    #[serde(default)]
    pub gyro_rad_s: [f64; 3],
    /// Accelerometer bias added, body FLU, m/s^2.
    #[serde(default)]
    pub accel_m_s2: [f64; 3],
}

/// The faults of a flight's sensors (`[conditions.faults]`); every field optional, the default
/// is none.
///
/// ```toml
/// [conditions.faults]
/// mocap_occlusions = [{ start_s = 8.0, duration_s = 1.0 }]
/// mocap_drop_probability = 0.01
/// mocap_glitch_probability = 0.005
/// mocap_glitch_m = 0.03
/// gnss_outages = [{ start_s = 5.0, duration_s = 10.0 }]
/// gnss_jumps = [{ start_s = 12.0, duration_s = 3.0, offset_m = [3.0, -2.0, 0.0] }]
/// imu_bias_steps = [{ start_s = 10.0, gyro_rad_s = [0.02, 0.0, 0.0], accel_m_s2 = [0.0, 0.3, 0.0] }]
/// gyro_range_rad_s = 8.7       # 500 deg/s
/// accel_range_m_s2 = 78.5      # 8 g
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorFaults {
    /// Motion-capture occlusions: no fix inside any of these windows.
    pub mocap_occlusions: Vec<FaultWindow>,
    /// Probability that a due motion-capture fix is dropped, in [0, 1].
    pub mocap_drop_probability: f64,
    /// Probability that a motion-capture fix is a glitch, in [0, 1].
    pub mocap_glitch_probability: f64,
    /// How far a glitch moves the fix's position, m, in a uniformly random direction.
    pub mocap_glitch_m: f64,
    /// GNSS outages: no fix inside any of these windows.
    pub gnss_outages: Vec<FaultWindow>,
    /// GNSS multipath jumps.
    pub gnss_jumps: Vec<GnssJump>,
    /// IMU bias steps.
    pub imu_bias_steps: Vec<ImuBiasStep>,
    /// Gyro range per axis, rad/s (0: unlimited).
    pub gyro_range_rad_s: f64,
    /// Accelerometer range per axis, m/s^2 (0: unlimited).
    pub accel_range_m_s2: f64,
}

/// What the faults did in a flight (counted as they act).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FaultCounts {
    /// Motion-capture fixes lost to occlusions.
    pub mocap_occluded: usize,
    /// Motion-capture fixes dropped.
    pub mocap_dropped: usize,
    /// Motion-capture fixes glitched.
    pub mocap_glitched: usize,
    /// GNSS fixes lost to outages.
    pub gnss_lost: usize,
    /// GNSS fixes offset by a jump (once per fix; overlapping jumps add their offsets).
    pub gnss_jumped: usize,
    /// IMU samples with an axis clipped at its range.
    #[serde(default)]
    pub imu_saturated: usize,
}

impl SensorFaults {
    /// Whether any fault is configured.
    pub fn is_none(&self) -> bool {
        *self == SensorFaults::default()
    }

    /// Checks every field, naming it with its value and allowed range.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let mut v = Validator::default();
        let windows = |v: &mut Validator, name: &str, ws: &mut dyn Iterator<Item = FaultWindow>| {
            for (i, w) in ws.enumerate() {
                v.check(
                    w.start_s.is_finite() && w.start_s >= 0.0,
                    &format!("faults.{name}[{i}].start_s"),
                    w.start_s,
                    "a finite time >= 0",
                );
                v.check(
                    w.duration_s.is_finite() && w.duration_s > 0.0,
                    &format!("faults.{name}[{i}].duration_s"),
                    w.duration_s,
                    "a finite duration > 0",
                );
            }
        };
        windows(&mut v, "mocap_occlusions", &mut self.mocap_occlusions.iter().copied());
        windows(&mut v, "gnss_outages", &mut self.gnss_outages.iter().copied());
        windows(&mut v, "gnss_jumps", &mut self.gnss_jumps.iter().map(GnssJump::window));
        for (i, j) in self.gnss_jumps.iter().enumerate() {
            for (a, x) in j.offset_m.iter().enumerate() {
                v.check(
                    x.is_finite(),
                    &format!("faults.gnss_jumps[{i}].offset_m[{a}]"),
                    *x,
                    "a finite offset",
                );
            }
        }
        for (name, p) in [
            ("mocap_drop_probability", self.mocap_drop_probability),
            ("mocap_glitch_probability", self.mocap_glitch_probability),
        ] {
            v.check((0.0..=1.0).contains(&p), &format!("faults.{name}"), p, "a probability in [0, 1]");
        }
        v.check(
            self.mocap_glitch_m.is_finite() && self.mocap_glitch_m >= 0.0,
            "faults.mocap_glitch_m",
            self.mocap_glitch_m,
            "a finite distance >= 0",
        );
        for (i, b) in self.imu_bias_steps.iter().enumerate() {
            v.check(
                b.start_s.is_finite() && b.start_s >= 0.0,
                &format!("faults.imu_bias_steps[{i}].start_s"),
                b.start_s,
                "a finite time >= 0",
            );
            for (name, xs) in [("gyro_rad_s", b.gyro_rad_s), ("accel_m_s2", b.accel_m_s2)] {
                for (a, x) in xs.iter().enumerate() {
                    v.finite(&format!("faults.imu_bias_steps[{i}].{name}[{a}]"), *x);
                }
            }
        }
        for (name, r) in
            [("gyro_range_rad_s", self.gyro_range_rad_s), ("accel_range_m_s2", self.accel_range_m_s2)]
        {
            v.check(
                r.is_finite() && r >= 0.0,
                &format!("faults.{name}"),
                r,
                "a finite range >= 0 (0: unlimited)",
            );
        }
        v.finish()
    }

    /// The IMU sample after the faults: the bias steps that have started added (over the part of
    /// the delta's interval after their start), then every axis clipped at its range.
    pub(super) fn imu(&self, counts: &mut FaultCounts, mut s: ImuSample) -> ImuSample {
        for b in self.imu_bias_steps.iter().filter(|b| s.t >= b.start_s) {
            let (g, a) = (Vector3::from(b.gyro_rad_s), Vector3::from(b.accel_m_s2));
            s.angular_rate += g;
            s.specific_force += a;
            if let Some(d) = &mut s.delta {
                let on = (s.t - b.start_s).min(d.dt);
                d.angle += g * on;
                d.velocity += a * on;
            }
        }
        let mut clipped = false;
        let mut clip = |x: &mut Vector3<f64>, range: f64| {
            if range > 0.0 {
                for v in x.iter_mut() {
                    if v.abs() > range {
                        *v = v.clamp(-range, range);
                        clipped = true;
                    }
                }
            }
        };
        clip(&mut s.angular_rate, self.gyro_range_rad_s);
        clip(&mut s.specific_force, self.accel_range_m_s2);
        if let Some(d) = &mut s.delta {
            clip(&mut d.angle, self.gyro_range_rad_s * d.dt);
            clip(&mut d.velocity, self.accel_range_m_s2 * d.dt);
        }
        counts.imu_saturated += usize::from(clipped);
        s
    }

    /// Whether any IMU fault is configured.
    pub(super) fn has_imu(&self) -> bool {
        !self.imu_bias_steps.is_empty() || self.gyro_range_rad_s > 0.0 || self.accel_range_m_s2 > 0.0
    }

    fn mocap_random(&self) -> bool {
        self.mocap_drop_probability > 0.0 || self.mocap_glitch_probability > 0.0
    }

    /// The motion-capture fix `fix` at `t` after the faults: `None` if occluded or dropped.
    pub(super) fn mocap(
        &self,
        rng: &mut ChaCha8Rng,
        counts: &mut FaultCounts,
        mut fix: PoseFix,
    ) -> Option<PoseFix> {
        // The draws come first and always in the same number, so that an occlusion does not
        // shift the randomness of the fixes after it.
        let draws = self.mocap_random().then(|| {
            let drop: f64 = rng.random();
            let glitch: f64 = rng.random();
            let dir = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
            (drop, glitch, dir)
        });
        if self.mocap_occlusions.iter().any(|w| w.contains(fix.t)) {
            counts.mocap_occluded += 1;
            return None;
        }
        if let Some((drop, glitch, dir)) = draws {
            if drop < self.mocap_drop_probability {
                counts.mocap_dropped += 1;
                return None;
            }
            if glitch < self.mocap_glitch_probability {
                counts.mocap_glitched += 1;
                fix.position += dir.normalize() * self.mocap_glitch_m;
            }
        }
        Some(fix)
    }

    /// The GNSS fix `fix` after the faults: `None` in an outage, offset in a jump.
    pub(super) fn gnss(&self, counts: &mut FaultCounts, mut fix: GnssFix) -> Option<GnssFix> {
        if self.gnss_outages.iter().any(|w| w.contains(fix.t)) {
            counts.gnss_lost += 1;
            return None;
        }
        let mut jumped = false;
        for j in self.gnss_jumps.iter().filter(|j| j.window().contains(fix.t)) {
            fix.position += Vector3::from(j.offset_m);
            jumped = true;
        }
        counts.gnss_jumped += usize::from(jumped);
        Some(fix)
    }
}
