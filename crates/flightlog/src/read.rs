//! Parsing a CSV log from any [`std::io::Read`]: format detection from the header, per-field
//! checks (number, finite), strictly increasing time, quaternion norm, and gap detection.

use std::io::{BufRead, BufReader, Read};
use std::str::FromStr;

use csv::{ReaderBuilder, StringRecord, Trim};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Checks, FlightLogError};
use crate::log::{Channels, FlightLog, Format, Gap};

/// Standard gravity, m/s^2: the NanoBench accelerometer (in g) is multiplied by it.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// The columns the NanoBench format needs, in the files' order.
pub const NANOBENCH_COLUMNS: [&str; 22] = [
    "t",
    "px",
    "py",
    "pz",
    "qx",
    "qy",
    "qz",
    "qw",
    "vx",
    "vy",
    "vz",
    "imu_acc_x",
    "imu_acc_y",
    "imu_acc_z",
    "imu_gyro_x",
    "imu_gyro_y",
    "imu_gyro_z",
    "motor_motor_m1",
    "motor_motor_m2",
    "motor_motor_m3",
    "motor_motor_m4",
    "pwr_pm_vbat",
];

/// The columns of the plain format, in its order (the header [`crate::write_plain`] writes).
pub const PLAIN_COLUMNS: [&str; 19] = [
    "t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz", "u1", "u2", "u3",
    "u4", "vbat",
];

/// Optional NanoBench setpoint columns (read only if all four are present).
const NANOBENCH_SETPOINT: [&str; 4] =
    ["sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z", "sp_ctrltarget_yaw"];

/// Optional NanoBench onboard-EKF position columns (read only if all three are present).
const NANOBENCH_EKF: [&str; 3] = ["est_stateEstimate_x", "est_stateEstimate_y", "est_stateEstimate_z"];

/// How to read a log. Every field has a default; `ReadOptions::default()` detects the format,
/// reports steps above 1.5 median steps as gaps and never rejects a gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReadOptions {
    /// The format to expect; `None` (default) detects it from the header: NanoBench if every
    /// NanoBench column is present, else plain if every plain column is, else an error listing
    /// the columns missing from the closer of the two.
    pub format: Option<Format>,
    /// A time step larger than `gap_factor` times the median step is reported as a [`Gap`]
    /// (default 1.5, finite, > 1). A single dropped frame doubles the step, so a factor of 2 or
    /// more would miss it; the NanoBench steps jitter by well under 1 %.
    pub gap_factor: f64,
    /// If set, a time step longer than this is an error (s, finite, > 0; default `None`).
    pub max_gap_s: Option<f64>,
    /// Fewer data rows than this is an error (default 2, at least 2).
    pub min_rows: usize,
    /// A quaternion whose norm differs from 1 by more than this is an error; the others are
    /// normalised (default 1e-3, finite, in (0, 1)).
    pub quat_norm_tol: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions { format: None, gap_factor: 1.5, max_gap_s: None, min_rows: 2, quat_norm_tol: 1e-3 }
    }
}

impl ReadOptions {
    /// Checks every field; the error lists each invalid one with its allowed range.
    pub fn validate(&self) -> Result<(), FlightLogError> {
        let mut c = Checks::default();
        let g = self.gap_factor;
        c.check(g.is_finite() && g > 1.0, "gap_factor", g, "a finite number > 1");
        if let Some(m) = self.max_gap_s {
            c.check(m.is_finite() && m > 0.0, "max_gap_s", m, "a finite number > 0 (or absent)");
        }
        c.check(self.min_rows >= 2, "min_rows", self.min_rows, "an integer >= 2");
        let q = self.quat_norm_tol;
        c.check(q.is_finite() && q > 0.0 && q < 1.0, "quat_norm_tol", q, "a finite number in (0, 1)");
        c.finish()
    }
}

/// Reads a log from CSV text (see the crate docs for the formats), or from its gzip compression
/// (a `.csv.gz`, recognised by its first two bytes). Does no file IO itself: pass a `File`, a
/// `BufReader`, a byte slice, ...
///
/// # Errors
/// Invalid options, malformed CSV, missing or duplicate columns, a field that is not a finite
/// number, a quaternion far from unit norm, time not strictly increasing, too few rows or (with
/// `max_gap_s`) a gap too long: each with the file line (header = line 1) and column.
pub fn read(reader: impl Read, options: &ReadOptions) -> Result<FlightLog, FlightLogError> {
    options.validate()?;
    // Gzip-compressed text (a `.csv.gz`) is read through its decompression, told by its magic
    // bytes, whatever the file is called.
    let mut buffered = BufReader::new(reader);
    let gzip = buffered.fill_buf().map_err(csv::Error::from)?.starts_with(&[0x1f, 0x8b]);
    let text: Box<dyn Read> =
        if gzip { Box::new(flate2::bufread::MultiGzDecoder::new(buffered)) } else { Box::new(buffered) };
    let mut csv = ReaderBuilder::new().trim(Trim::All).from_reader(text);
    let header = csv.headers()?.clone();
    let layout = Layout::from_header(&header, options.format)?;

    let mut channels =
        Channels::with_layout(0, layout.force.is_some(), layout.setpoint.is_some(), layout.ekf.is_some());
    let mut lines = Vec::new();
    let mut first_t = None;
    let mut prev: Option<(u64, f64)> = None;
    let mut record = StringRecord::new();
    while csv.read_record(&mut record)? {
        let line = record.position().map_or(0, csv::Position::line);
        let row = Row { record: &record, line };
        let t = row.num(layout.t)?;
        if let Some((prev_line, prev_t)) = prev
            && t <= prev_t
        {
            return Err(FlightLogError::TimeNotIncreasing { line, t_s: t, prev_line, prev_t_s: prev_t });
        }
        prev = Some((line, t));
        let t0 = *first_t.get_or_insert(t);
        layout.push(&row, t - t0, options.quat_norm_tol, &mut channels)?;
        lines.push(line);
    }

    let rows = channels.len();
    if rows < options.min_rows {
        return Err(FlightLogError::TooFewRows { rows, min_rows: options.min_rows });
    }
    let median_dt_s = median_step(&channels.t_s);
    let gaps = find_gaps(&channels.t_s, &lines, median_dt_s * options.gap_factor, options.max_gap_s)?;
    Ok(FlightLog {
        format: layout.format,
        start_time_s: first_t.unwrap_or(0.0),
        median_dt_s,
        lines,
        gaps,
        channels,
    })
}

/// Reads a log from a string (see [`read`]).
///
/// # Errors
/// As [`read`].
pub fn read_str(text: &str, options: &ReadOptions) -> Result<FlightLog, FlightLogError> {
    read(text.as_bytes(), options)
}

impl FromStr for FlightLog {
    type Err = FlightLogError;

    /// [`read_str`] with the default options.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        read_str(text, &ReadOptions::default())
    }
}

/// The median of the time steps (at least two samples).
fn median_step(t: &[f64]) -> f64 {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let n = steps.len();
    if n % 2 == 1 { steps[n / 2] } else { 0.5 * (steps[n / 2 - 1] + steps[n / 2]) }
}

/// Steps above `threshold` as gaps; a step above `max_gap_s` is an error.
fn find_gaps(
    t: &[f64],
    lines: &[u64],
    threshold: f64,
    max_gap_s: Option<f64>,
) -> Result<Vec<Gap>, FlightLogError> {
    let mut gaps = Vec::new();
    for i in 1..t.len() {
        let duration_s = t[i] - t[i - 1];
        if let Some(max_gap_s) = max_gap_s
            && duration_s > max_gap_s
        {
            return Err(FlightLogError::GapTooLong { line: lines[i], t_s: t[i - 1], duration_s, max_gap_s });
        }
        if duration_s > threshold {
            gaps.push(Gap { line: lines[i], index: i, t_s: t[i - 1], duration_s });
        }
    }
    Ok(gaps)
}

/// A column: its index in the record and its name (for errors).
#[derive(Debug, Clone, Copy)]
struct Col {
    index: usize,
    name: &'static str,
}

/// One data record with its file line.
struct Row<'a> {
    record: &'a StringRecord,
    line: u64,
}

impl Row<'_> {
    /// The field of `col` as a finite number.
    fn num(&self, col: Col) -> Result<f64, FlightLogError> {
        let text = self.record.get(col.index).unwrap_or("");
        let value: f64 = text.parse().map_err(|_| FlightLogError::BadValue {
            line: self.line,
            column: col.name.to_string(),
            text: text.to_string(),
        })?;
        if value.is_finite() {
            Ok(value)
        } else {
            Err(FlightLogError::NonFinite { line: self.line, column: col.name.to_string(), value })
        }
    }

    fn vec3(&self, cols: [Col; 3]) -> Result<Vector3<f64>, FlightLogError> {
        Ok(Vector3::new(self.num(cols[0])?, self.num(cols[1])?, self.num(cols[2])?))
    }
}

/// Where each signal is in the records of one file.
#[derive(Debug)]
struct Layout {
    format: Format,
    t: Col,
    position: [Col; 3],
    velocity: [Col; 3],
    /// Scalar first: w, x, y, z.
    quat: [Col; 4],
    rate: [Col; 3],
    /// Specific force in g.
    force: Option<[Col; 3]>,
    cmd: [Col; 4],
    vbat: Col,
    setpoint: Option<[Col; 4]>,
    ekf: Option<[Col; 3]>,
}

impl Layout {
    /// The layout of `header` for the requested format, or the detected one.
    fn from_header(header: &StringRecord, requested: Option<Format>) -> Result<Self, FlightLogError> {
        let missing = |names: &[&str]| -> Vec<String> {
            names.iter().filter(|n| !header.iter().any(|h| h == **n)).map(|n| n.to_string()).collect()
        };
        let required = |format| match format {
            Format::NanoBench => &NANOBENCH_COLUMNS[..],
            Format::Plain => &PLAIN_COLUMNS[..],
        };
        let format = match requested {
            Some(format) => {
                let missing = missing(required(format));
                if !missing.is_empty() {
                    return Err(FlightLogError::MissingColumns {
                        expected: format,
                        requested: true,
                        missing,
                    });
                }
                format
            }
            None => {
                let nano = missing(&NANOBENCH_COLUMNS);
                let plain = missing(&PLAIN_COLUMNS);
                if nano.is_empty() {
                    Format::NanoBench
                } else if plain.is_empty() {
                    Format::Plain
                } else {
                    // The closer format: the larger fraction of its columns present.
                    let nano_found =
                        (NANOBENCH_COLUMNS.len() - nano.len()) as f64 / NANOBENCH_COLUMNS.len() as f64;
                    let plain_found = (PLAIN_COLUMNS.len() - plain.len()) as f64 / PLAIN_COLUMNS.len() as f64;
                    let (expected, missing) = if plain_found > nano_found {
                        (Format::Plain, plain)
                    } else {
                        (Format::NanoBench, nano)
                    };
                    return Err(FlightLogError::MissingColumns { expected, requested: false, missing });
                }
            }
        };
        let col = |name: &'static str| -> Result<Col, FlightLogError> {
            let mut found = header.iter().enumerate().filter(|(_, h)| *h == name).map(|(i, _)| i);
            let index = found.next().expect("required columns were checked");
            if found.next().is_some() {
                return Err(FlightLogError::DuplicateColumn { name: name.to_string() });
            }
            Ok(Col { index, name })
        };
        let cols3 = |n: [&'static str; 3]| -> Result<[Col; 3], FlightLogError> {
            Ok([col(n[0])?, col(n[1])?, col(n[2])?])
        };
        let cols4 = |n: [&'static str; 4]| -> Result<[Col; 4], FlightLogError> {
            Ok([col(n[0])?, col(n[1])?, col(n[2])?, col(n[3])?])
        };
        let present = |names: &[&str]| missing(names).is_empty();
        Ok(match format {
            Format::NanoBench => Layout {
                format,
                t: col("t")?,
                position: cols3(["px", "py", "pz"])?,
                velocity: cols3(["vx", "vy", "vz"])?,
                quat: cols4(["qw", "qx", "qy", "qz"])?,
                rate: cols3(["imu_gyro_x", "imu_gyro_y", "imu_gyro_z"])?,
                force: Some(cols3(["imu_acc_x", "imu_acc_y", "imu_acc_z"])?),
                cmd: cols4(["motor_motor_m1", "motor_motor_m2", "motor_motor_m3", "motor_motor_m4"])?,
                vbat: col("pwr_pm_vbat")?,
                setpoint: if present(&NANOBENCH_SETPOINT) { Some(cols4(NANOBENCH_SETPOINT)?) } else { None },
                ekf: if present(&NANOBENCH_EKF) { Some(cols3(NANOBENCH_EKF)?) } else { None },
            },
            Format::Plain => Layout {
                format,
                t: col("t")?,
                position: cols3(["px", "py", "pz"])?,
                velocity: cols3(["vx", "vy", "vz"])?,
                quat: cols4(["qw", "qx", "qy", "qz"])?,
                rate: cols3(["wx", "wy", "wz"])?,
                force: None,
                cmd: cols4(["u1", "u2", "u3", "u4"])?,
                vbat: col("vbat")?,
                setpoint: None,
                ekf: None,
            },
        })
    }

    /// Parses one record (time already read and shifted to `t_s`) onto `out`.
    fn push(
        &self,
        row: &Row<'_>,
        t_s: f64,
        quat_norm_tol: f64,
        out: &mut Channels,
    ) -> Result<(), FlightLogError> {
        let position = row.vec3(self.position)?;
        let velocity = row.vec3(self.velocity)?;
        let [w, x, y, z] = self.quat;
        let q = Quaternion::new(row.num(w)?, row.num(x)?, row.num(y)?, row.num(z)?);
        let norm = q.norm();
        if (norm - 1.0).abs() > quat_norm_tol {
            return Err(FlightLogError::QuaternionNorm { line: row.line, norm, tolerance: quat_norm_tol });
        }
        let rate = row.vec3(self.rate)?;
        let [c1, c2, c3, c4] = self.cmd;
        let cmd = [row.num(c1)?, row.num(c2)?, row.num(c3)?, row.num(c4)?];
        let vbat = row.num(self.vbat)?;

        out.t_s.push(t_s);
        out.position_m.push(position);
        out.velocity_m_s.push(velocity);
        out.attitude.push(UnitQuaternion::new_normalize(q));
        out.body_rate_rad_s.push(rate);
        out.rotor_cmd.push(cmd);
        out.vbat_v.push(vbat);
        if let (Some(cols), Some(v)) = (self.force, out.specific_force_m_s2.as_mut()) {
            v.push(row.vec3(cols)? * STANDARD_GRAVITY_M_S2);
        }
        if let (Some([x, y, z, yaw]), Some(p), Some(a)) =
            (self.setpoint, out.setpoint_m.as_mut(), out.setpoint_yaw_deg.as_mut())
        {
            p.push(row.vec3([x, y, z])?);
            a.push(row.num(yaw)?);
        }
        if let (Some(cols), Some(v)) = (self.ekf, out.ekf_position_m.as_mut()) {
            v.push(row.vec3(cols)?);
        }
        Ok(())
    }
}
