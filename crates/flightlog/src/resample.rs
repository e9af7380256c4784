//! Resampling a log onto a uniform time grid: linear interpolation of every vector and scalar,
//! slerp along the shortest arc for the attitude, and a validity mask that is false near gaps.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Checks, FlightLogError};
use crate::log::{Channels, FlightLog};

/// How to resample. `ResampleOptions::default()`: a 30 ms margin around gaps, at most ten million
/// samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResampleOptions {
    /// A grid sample within this time of a gap (before its last row, inside it, or after its first
    /// row) is marked invalid, s (default 0.03, finite, >= 0): the differentiated velocity rings
    /// around dropped frames.
    pub gap_margin_s: f64,
    /// The most grid samples allowed (default 10 000 000, >= 1).
    pub max_samples: usize,
}

impl Default for ResampleOptions {
    fn default() -> Self {
        ResampleOptions { gap_margin_s: 0.03, max_samples: 10_000_000 }
    }
}

/// A log on a uniform grid `t_s[k] = k / rate_hz` from 0 to at most the log's duration, with a
/// validity mask (see [`resample`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Uniform {
    rate_hz: f64,
    start_time_s: f64,
    channels: Channels,
    valid: Vec<bool>,
}

impl Uniform {
    /// The grid rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The grid step, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The source log's first-row time as in its file, s (grid times count from it).
    pub fn start_time_s(&self) -> f64 {
        self.start_time_s
    }

    /// Number of grid samples.
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// True if there is no sample (never, for a grid made by [`resample`]).
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The interpolated signals (the same optional signals as the source log).
    pub fn channels(&self) -> &Channels {
        &self.channels
    }

    /// Per grid sample: false within `gap_margin_s` of a gap of the source log.
    pub fn valid(&self) -> &[bool] {
        &self.valid
    }

    /// The signals and the mask, consuming the grid.
    pub fn into_parts(self) -> (Channels, Vec<bool>) {
        (self.channels, self.valid)
    }
}

/// [`resample_with`] with the default options (30 ms gap margin).
///
/// # Errors
/// As [`resample_with`].
pub fn resample(log: &FlightLog, rate_hz: f64) -> Result<Uniform, FlightLogError> {
    resample_with(log, rate_hz, &ResampleOptions::default())
}

/// Resamples `log` onto `t_s[k] = k / rate_hz`, `k = 0, 1, ...` while `t_s[k]` is within the log:
/// vectors, scalars and rotor commands linearly, the attitude by slerp along the shortest arc
/// (so it stays unit norm). `valid[k]` is false if `t_s[k]` lies within
/// `options.gap_margin_s` of a gap `[gap.t_s, gap.t_s + gap.duration_s]`.
///
/// # Errors
/// `rate_hz` not finite or not > 0, invalid options ([`FlightLogError::InvalidOptions`], every
/// field listed), or a grid of more than `options.max_samples` samples
/// ([`FlightLogError::TooManySamples`]).
pub fn resample_with(
    log: &FlightLog,
    rate_hz: f64,
    options: &ResampleOptions,
) -> Result<Uniform, FlightLogError> {
    let mut c = Checks::default();
    c.check(rate_hz.is_finite() && rate_hz > 0.0, "rate_hz", rate_hz, "a finite number > 0");
    let m = options.gap_margin_s;
    c.check(m.is_finite() && m >= 0.0, "gap_margin_s", m, "a finite number >= 0");
    c.check(options.max_samples >= 1, "max_samples", options.max_samples, "an integer >= 1");
    c.finish()?;

    let src = log.channels();
    let duration_s = log.duration_s();
    // Keeps the last sample when duration * rate is an integer up to rounding (the sample is then
    // at most 1e-6 steps past the last row, and takes its values).
    let samples = (duration_s * rate_hz + 1e-6).floor() + 1.0;
    if samples > options.max_samples as f64 {
        return Err(FlightLogError::TooManySamples {
            rate_hz,
            samples,
            duration_s,
            max_samples: options.max_samples,
            max_rate_hz: (options.max_samples - 1) as f64 / duration_s,
        });
    }
    let n = samples as usize;

    let mut out = Channels::with_layout(
        n,
        src.specific_force_m_s2.is_some(),
        src.setpoint_m.is_some(),
        src.ekf_position_m.is_some(),
    );
    let mut valid = Vec::with_capacity(n);
    let last = src.len() - 1;
    let mut j = 0; // interval [j, j + 1] of the source holding t
    let mut gap = 0; // first gap whose masked interval does not end before t
    for k in 0..n {
        let t = k as f64 / rate_hz;
        while j + 1 < last && src.t_s[j + 1] <= t {
            j += 1;
        }
        let s = ((t - src.t_s[j]) / (src.t_s[j + 1] - src.t_s[j])).clamp(0.0, 1.0);
        let lerp3 = |v: &[Vector3<f64>]| v[j].lerp(&v[j + 1], s);
        let lerp = |v: &[f64]| v[j] + (v[j + 1] - v[j]) * s;

        out.t_s.push(t);
        out.position_m.push(lerp3(&src.position_m));
        out.velocity_m_s.push(lerp3(&src.velocity_m_s));
        out.attitude.push(slerp_shortest(&src.attitude[j], &src.attitude[j + 1], s));
        out.body_rate_rad_s.push(lerp3(&src.body_rate_rad_s));
        let (a, b) = (src.rotor_cmd[j], src.rotor_cmd[j + 1]);
        out.rotor_cmd.push(std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s));
        out.vbat_v.push(lerp(&src.vbat_v));
        if let (Some(v), Some(o)) = (&src.specific_force_m_s2, out.specific_force_m_s2.as_mut()) {
            o.push(lerp3(v));
        }
        if let (Some(v), Some(o)) = (&src.setpoint_m, out.setpoint_m.as_mut()) {
            o.push(lerp3(v));
        }
        if let (Some(v), Some(o)) = (&src.setpoint_yaw_deg, out.setpoint_yaw_deg.as_mut()) {
            o.push(lerp(v));
        }
        if let (Some(v), Some(o)) = (&src.ekf_position_m, out.ekf_position_m.as_mut()) {
            o.push(lerp3(v));
        }

        let gaps = log.gaps();
        while gap < gaps.len() && gaps[gap].t_s + gaps[gap].duration_s + m < t {
            gap += 1;
        }
        valid.push(gaps.get(gap).is_none_or(|g| t < g.t_s - m));
    }
    Ok(Uniform { rate_hz, start_time_s: log.start_time_s(), channels: out, valid })
}

/// Spherical interpolation from `a` (s = 0) to `b` (s = 1) along the shorter arc (the sign of
/// `b` is flipped if needed); normalised linear interpolation when the two are within 2e-6 rad,
/// where both agree to rounding. The result is unit norm.
pub fn slerp_shortest(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, s: f64) -> UnitQuaternion<f64> {
    let qa = a.quaternion().coords;
    let mut qb = b.quaternion().coords;
    if qa.dot(&qb) < 0.0 {
        qb = -qb;
    }
    // Angle between the two 4-vectors (half the rotation angle), accurate also when small.
    let theta = 2.0 * (qa - qb).norm().atan2((qa + qb).norm());
    let coords = if theta < 1e-6 {
        qa + (qb - qa) * s
    } else {
        let sin = theta.sin();
        qa * (((1.0 - s) * theta).sin() / sin) + qb * ((s * theta).sin() / sin)
    };
    UnitQuaternion::new_normalize(Quaternion::from(coords))
}
