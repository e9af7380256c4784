//! The parsed log: its [`Format`], the signal [`Channels`] (one vector per signal, all of the same
//! length), the detected time [`Gap`]s and the file line of every sample.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The two CSV layouts the reader understands (see the crate docs for their columns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// NanoBench Crazyflie 2.1 flights: Vicon state plus onboard IMU, PWM and battery voltage.
    NanoBench,
    /// The project's plain CSV: `t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat`.
    Plain,
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::NanoBench => "NanoBench",
            Format::Plain => "plain",
        })
    }
}

/// A time step longer than the gap threshold (`ReadOptions::gap_factor` times the median step):
/// missing rows, for example dropped motion-capture frames. Spans `[t_s, t_s + duration_s]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    /// File line (1-based, header = 1) of the first row after the gap.
    pub line: u64,
    /// Sample index of the first row after the gap (the row before it is `index - 1`).
    pub index: usize,
    /// Time of the last row before the gap, s from the first row.
    pub t_s: f64,
    /// Length of the step across the gap, s (a single dropped 100 Hz frame gives 0.02 s).
    pub duration_s: f64,
}

/// The signals of a log, one vector per signal, every vector of length [`Channels::len`].
///
/// Frames: world z up (NanoBench: the Vicon frame), body x forward, y left, z up; the attitude
/// rotates body vectors into the world frame. Optional signals are `None` when the format or the
/// file does not have them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Channels {
    /// Time, s from the first row (strictly increasing, starts at 0 in a [`crate::FlightLog`]).
    pub t_s: Vec<f64>,
    /// Position, world frame, m.
    pub position_m: Vec<Vector3<f64>>,
    /// Velocity, world frame, m/s.
    pub velocity_m_s: Vec<Vector3<f64>>,
    /// Attitude, body -> world, unit norm (normalised on reading).
    pub attitude: Vec<UnitQuaternion<f64>>,
    /// Angular rate, body frame, rad/s (NanoBench: the IMU gyro; plain: `wx,wy,wz`).
    pub body_rate_rad_s: Vec<Vector3<f64>>,
    /// Specific force (acceleration minus gravity; `+g` along world z at rest), body frame,
    /// m/s^2: the NanoBench IMU accelerometer times g = 9.80665 m/s^2. `None` in the plain format.
    pub specific_force_m_s2: Option<Vec<Vector3<f64>>>,
    /// The four rotor commands as logged (NanoBench: PWM 0-65535 of M1..M4, interpolated, so
    /// not always integers; plain: `u1..u4` in any unit).
    pub rotor_cmd: Vec<[f64; 4]>,
    /// Battery voltage, V.
    pub vbat_v: Vec<f64>,
    /// Position setpoint, world frame, m (NanoBench `sp_ctrltarget_x/y/z` if present).
    pub setpoint_m: Option<Vec<Vector3<f64>>>,
    /// Yaw setpoint, degrees as logged (NanoBench `sp_ctrltarget_yaw`, present with
    /// [`Channels::setpoint_m`]).
    pub setpoint_yaw_deg: Option<Vec<f64>>,
    /// Onboard EKF position estimate, world frame, m (NanoBench `est_stateEstimate_x/y/z` if
    /// present).
    pub ekf_position_m: Option<Vec<Vector3<f64>>>,
}

impl Channels {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True if there is no sample.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// True if every present signal has [`Channels::len`] samples.
    pub fn is_consistent(&self) -> bool {
        let n = self.len();
        let opt = |len: Option<usize>| len.is_none_or(|l| l == n);
        self.position_m.len() == n
            && self.velocity_m_s.len() == n
            && self.attitude.len() == n
            && self.body_rate_rad_s.len() == n
            && self.rotor_cmd.len() == n
            && self.vbat_v.len() == n
            && opt(self.specific_force_m_s2.as_ref().map(Vec::len))
            && opt(self.setpoint_m.as_ref().map(Vec::len))
            && opt(self.setpoint_yaw_deg.as_ref().map(Vec::len))
            && opt(self.ekf_position_m.as_ref().map(Vec::len))
    }

    /// Empty channels with room for `n` samples, with the chosen optional signals present.
    pub(crate) fn with_layout(n: usize, specific_force: bool, setpoint: bool, ekf: bool) -> Self {
        Channels {
            t_s: Vec::with_capacity(n),
            position_m: Vec::with_capacity(n),
            velocity_m_s: Vec::with_capacity(n),
            attitude: Vec::with_capacity(n),
            body_rate_rad_s: Vec::with_capacity(n),
            specific_force_m_s2: specific_force.then(|| Vec::with_capacity(n)),
            rotor_cmd: Vec::with_capacity(n),
            vbat_v: Vec::with_capacity(n),
            setpoint_m: setpoint.then(|| Vec::with_capacity(n)),
            setpoint_yaw_deg: setpoint.then(|| Vec::with_capacity(n)),
            ekf_position_m: ekf.then(|| Vec::with_capacity(n)),
        }
    }
}

/// A flight log as read from a CSV file (see [`crate::read()`]): the signals, the file line of
/// every sample, the absolute start time and the detected gaps. Immutable once read.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightLog {
    pub(crate) format: Format,
    pub(crate) start_time_s: f64,
    pub(crate) median_dt_s: f64,
    pub(crate) lines: Vec<u64>,
    pub(crate) gaps: Vec<Gap>,
    pub(crate) channels: Channels,
}

impl FlightLog {
    /// The format the log was read as.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The first row's time as written in the file, s (NanoBench: Unix time); sample `i` was
    /// taken at `start_time_s() + channels().t_s[i]`.
    pub fn start_time_s(&self) -> f64 {
        self.start_time_s
    }

    /// The median time step, s.
    pub fn median_dt_s(&self) -> f64 {
        self.median_dt_s
    }

    /// Time from the first to the last row, s.
    pub fn duration_s(&self) -> f64 {
        self.channels.t_s.last().copied().unwrap_or(0.0)
    }

    /// Number of samples (data rows).
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// True if there is no sample (never, for a log returned by the reader).
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The signals.
    pub fn channels(&self) -> &Channels {
        &self.channels
    }

    /// The signals, consuming the log.
    pub fn into_channels(self) -> Channels {
        self.channels
    }

    /// File line (1-based, header = 1) of every sample.
    pub fn lines(&self) -> &[u64] {
        &self.lines
    }

    /// The time steps longer than the gap threshold, in time order.
    pub fn gaps(&self) -> &[Gap] {
        &self.gaps
    }
}
