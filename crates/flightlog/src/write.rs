//! Writing signals in the plain format (for example to convert a NanoBench flight).

use std::io::Write;

use crate::error::FlightLogError;
use crate::log::Channels;
use crate::read::PLAIN_COLUMNS;

/// Writes `channels` as plain CSV: the header [`PLAIN_COLUMNS`], then one row per sample with
/// `t` as stored (s from the first row, so the absolute start time is not kept), the quaternion
/// scalar first, and every number in the shortest form that reads back to the same `f64`. The
/// optional signals (specific force, setpoints, EKF) are not part of the format and are dropped.
///
/// # Errors
/// [`FlightLogError::Io`] if writing fails.
pub fn write_plain(channels: &Channels, mut writer: impl Write) -> Result<(), FlightLogError> {
    writeln!(writer, "{}", PLAIN_COLUMNS.join(","))?;
    for i in 0..channels.len() {
        let p = channels.position_m[i];
        let v = channels.velocity_m_s[i];
        let q = channels.attitude[i].into_inner();
        let w = channels.body_rate_rad_s[i];
        let u = channels.rotor_cmd[i];
        writeln!(
            writer,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            channels.t_s[i],
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            v.z,
            q.w,
            q.i,
            q.j,
            q.k,
            w.x,
            w.y,
            w.z,
            u[0],
            u[1],
            u[2],
            u[3],
            channels.vbat_v[i]
        )?;
    }
    writer.flush()?;
    Ok(())
}
