//! Replaying rotor speed commands: the CSV schedule in, the trajectory CSV out.
//!
//! Input: a header `t_start,w1,w2,w3,w4` (seconds, rad/s, motors numbered as in the vehicle's
//! layout); each row applies from its `t_start` until the next row's. Output: a header
//! `t,x,y,z,roll,pitch,yaw,vx,vy,vz,p,q,r` and one row per controller tick from `t = 0`, in world
//! ENU, ZYX Euler angles and FLU body rates, every number with full f64 precision (Rust prints the
//! shortest text that parses back to the same bits).

use std::io::Write;

use quad_dynamics::state::idx;
use quad_dynamics::{
    DynamicsError, Integrator, Quadcopter, RotorSchedule, SimOptions, Trajectory, Vehicle, Wind, simulate,
};

use crate::ExperimentError;

/// The columns a rotor schedule must have.
pub const ROTOR_COLUMNS: [&str; 5] = ["t_start", "w1", "w2", "w3", "w4"];

/// The columns of a written trajectory.
pub const TRAJECTORY_COLUMNS: [&str; 13] =
    ["t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r"];

/// State indices of the trajectory columns after `t`: position, Euler angles, velocity, body rates.
const STATE_COLUMNS: [usize; 12] = {
    let (p, e, v, w) = (idx::POS, idx::EULER, idx::VEL, idx::OMEGA);
    [p, p + 1, p + 2, e, e + 1, e + 2, v, v + 1, v + 2, w, w + 1, w + 2]
};

/// Parses a rotor schedule. `file` names the source in errors.
pub fn parse_rotor_csv(text: &str, file: &str) -> Result<RotorSchedule, ExperimentError> {
    let err = |line: u64, message: String| ExperimentError::Csv { file: file.to_string(), line, message };
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| err(1, format!("cannot read the header: {e}")))?.clone();
    let mut column = [0usize; 5];
    for (c, name) in ROTOR_COLUMNS.iter().enumerate() {
        column[c] = headers.iter().position(|h| h == *name).ok_or_else(|| {
            err(
                1,
                format!(
                    "missing column `{name}`: the header must name t_start,w1,w2,w3,w4 (found: {})",
                    headers.iter().collect::<Vec<_>>().join(",")
                ),
            )
        })?;
    }
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            err(line, format!("{e}"))
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let mut values = [0.0; 5];
        for (c, name) in ROTOR_COLUMNS.iter().enumerate() {
            let cell = record.get(column[c]).unwrap_or("");
            values[c] = cell.parse::<f64>().map_err(|_| {
                let unit = if c == 0 { "a time in s" } else { "a rotor speed in rad/s" };
                err(line, format!("column `{name}`: `{cell}` is not a number (expected {unit})"))
            })?;
        }
        rows.push((values[0], [values[1], values[2], values[3], values[4]]));
        lines.push(line);
    }
    if rows.is_empty() {
        return Err(err(1, "no rows after the header: expected at least one command row".into()));
    }
    RotorSchedule::new(rows).map_err(|e| err(lines[e.row], e.message))
}

/// Replays a schedule from a hover at the origin (every rotor at hover speed, motors at rest).
pub fn replay<I: Integrator>(
    vehicle: &Vehicle,
    schedule: &RotorSchedule,
    integrator: &I,
    opts: &SimOptions,
) -> Result<Trajectory, DynamicsError> {
    let plant = Quadcopter::new(vehicle.clone());
    let x0 = plant.hover_state(nalgebra::Vector3::zeros());
    simulate(&plant, integrator, &Wind::None, &x0, opts, |t, _| schedule.at(t))
}

/// Writes a trajectory as CSV with [`TRAJECTORY_COLUMNS`].
pub fn write_trajectory_csv<W: Write>(out: W, traj: &Trajectory) -> Result<(), ExperimentError> {
    let mut w = csv::Writer::from_writer(out);
    let io = |e: csv::Error| ExperimentError::Io(e.into());
    w.write_record(TRAJECTORY_COLUMNS).map_err(io)?;
    for s in &traj.samples {
        w.write_field(format!("{:?}", s.t)).map_err(io)?;
        for &i in &STATE_COLUMNS {
            w.write_field(format!("{:?}", s.state[i])).map_err(io)?;
        }
        w.write_record(None::<&[u8]>).map_err(io)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes a trajectory CSV file atomically ([`crate::store::write_atomically`]).
pub fn save_trajectory_csv(path: &std::path::Path, traj: &Trajectory) -> std::io::Result<()> {
    crate::store::write_atomically(path, |f| write_trajectory_csv(f, traj).map_err(std::io::Error::other))
}

/// Reads a trajectory written by [`write_trajectory_csv`] back: the twelve state columns are
/// restored exactly; rotor states, commands and integrator counters (not in the file) are zero.
pub fn read_trajectory_csv(text: &str, file: &str) -> Result<Trajectory, ExperimentError> {
    let err = |line: u64, message: String| ExperimentError::Csv { file: file.to_string(), line, message };
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| err(1, format!("cannot read the header: {e}")))?;
    if headers.iter().ne(TRAJECTORY_COLUMNS) {
        return Err(err(1, format!("the header must be {}", TRAJECTORY_COLUMNS.join(","))));
    }
    let mut samples = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| err(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        let mut v = [0.0; 13];
        for (c, cell) in record.iter().enumerate() {
            v[c] = cell.parse().map_err(|_| {
                err(line, format!("column `{}`: `{cell}` is not a number", TRAJECTORY_COLUMNS[c]))
            })?;
        }
        let mut state = quad_dynamics::StateVector::zeros();
        for (k, &i) in STATE_COLUMNS.iter().enumerate() {
            state[i] = v[k + 1];
        }
        samples.push(quad_dynamics::Sample { t: v[0], state, command: [0.0; 4], rotor_speeds: [0.0; 4] });
    }
    Ok(Trajectory { samples, stats: Default::default() })
}
