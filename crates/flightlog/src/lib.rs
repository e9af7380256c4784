//! # flightlog
//!
//! Reads real quadcopter flight logs from CSV into a [`FlightLog`]: time, position, velocity,
//! attitude, body angular rate, IMU specific force, the four rotor commands and the battery
//! voltage, with the file line of every sample and the time [`Gap`]s (dropped frames) found on
//! the way; [`resample()`] puts a log on a uniform grid with a mask that is false near the gaps.
//! The crate does no file IO: [`read()`] takes any [`std::io::Read`], [`read_str`] a string.
//!
//! ## Formats (detected from the header; extra columns are ignored in both)
//!
//! **NanoBench** ([`Format::NanoBench`]): the Crazyflie 2.1 flights of the NanoBench dataset
//! (Ullah and Baca, 2026), about 100 Hz, Vicon state with the onboard signals interpolated onto
//! its timestamps. Columns read:
//!
//! | columns | units | becomes |
//! | --- | --- | --- |
//! | `t` | s, Unix time | `t_s` from the first row, [`FlightLog::start_time_s`] |
//! | `px, py, pz` | m, world | `position_m` |
//! | `vx, vy, vz` | m/s, world | `velocity_m_s` |
//! | `qx, qy, qz, qw` | scalar **last** | `attitude` (body -> world) |
//! | `imu_gyro_x/y/z` | rad/s, body | `body_rate_rad_s` |
//! | `imu_acc_x/y/z` | g, body, specific force | `specific_force_m_s2` (times g = 9.80665) |
//! | `motor_motor_m1 ... m4` | PWM 0-65535, as logged (may be non-integer) | `rotor_cmd` |
//! | `pwr_pm_vbat` | V | `vbat_v` |
//! | `sp_ctrltarget_x/y/z`, `_yaw` (optional) | m, deg | `setpoint_m`, `setpoint_yaw_deg` |
//! | `est_stateEstimate_x/y/z` (optional) | m, world | `ekf_position_m` |
//!
//! The world-frame Vicon rates `wx_vicon...`, the Euler angles and the other onboard columns are
//! not read.
//!
//! **Plain** ([`Format::Plain`]): the project's own layout, header
//! `t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat` ([`PLAIN_COLUMNS`]): time (s, any
//! origin), position (m, world), velocity (m/s, world), unit quaternion **scalar first**
//! (body -> world), body rates (rad/s, body), rotor commands (any unit), battery voltage (V). It
//! has no specific force. [`write_plain`] writes it.
//!
//! ## Frames and conventions
//!
//! World: z up (NanoBench: the Vicon frame). Body: x forward, y left, z up, so at rest the
//! specific force is about `(0, 0, +9.8)` m/s^2. The attitude rotates body vectors into the world
//! frame (`world = q * body`), is normalised on reading and must be within
//! [`ReadOptions::quat_norm_tol`] of unit norm. Times are kept relative to the first row (an
//! absolute Unix time in f64 is quantised to about 0.24 µs, and the subtraction is exact).
//!
//! ## Checks
//!
//! Errors ([`FlightLogError`]) name the file line (1-based, header = line 1) and column: every
//! missing column of the expected format, a field that does not parse or is NaN/infinite, time
//! not strictly increasing (both lines' times), too few rows. A step longer than
//! [`ReadOptions::gap_factor`] (default 1.5) median steps is not an error but a [`Gap`] in
//! [`FlightLog::gaps`] (Vicon drops frames: NanoBench flights have 0-11 gaps of 20-30 ms);
//! [`ReadOptions::max_gap_s`] makes a step above a limit an error.
//!
//! ## Licence of the NanoBench data
//!
//! The NanoBench data is under the BSD 3-Clause licence (copyright 2026 Syed Izzat Ullah and Jose
//! Baca); any part of it that is redistributed, such as the slice under `tests/data/`, keeps its
//! `LICENSE` beside it. This crate only reads the files.
//!
//! ## Example
//!
//! ```
//! use flightlog::{Format, ReadOptions, read_str, resample};
//!
//! let csv = "\
//! t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat
//! 10.00,0,0,1.00,0,0,0.5,1,0,0,0,0,0,0.1,0.5,0.5,0.5,0.5,4.0
//! 10.01,0,0,1.005,0,0,0.5,1,0,0,0,0,0,0.1,0.5,0.5,0.5,0.5,4.0
//! 10.02,0,0,1.01,0,0,0.5,1,0,0,0,0,0,0.1,0.5,0.5,0.5,0.5,3.9
//! 10.04,0,0,1.02,0,0,0.5,1,0,0,0,0,0,0.1,0.5,0.5,0.5,0.5,3.9
//! ";
//! let log = read_str(csv, &ReadOptions::default())?;
//! assert_eq!(log.format(), Format::Plain);
//! assert_eq!(log.len(), 4);
//! assert_eq!(log.start_time_s(), 10.0);
//! let ch = log.channels();
//! assert!((ch.t_s[3] - 0.04).abs() < 1e-12);
//! assert!(ch.specific_force_m_s2.is_none()); // the plain format has no IMU
//! // The 20 ms step after line 4 is twice the median step: a gap, reported with its line.
//! assert_eq!(log.gaps().len(), 1);
//! assert_eq!(log.gaps()[0].line, 5);
//!
//! // On a 200 Hz grid, samples within 4 ms of the gap (20 to 40 ms) are masked.
//! let opts = flightlog::ResampleOptions { gap_margin_s: 0.004, ..Default::default() };
//! let grid = flightlog::resample_with(&log, 200.0, &opts)?;
//! assert_eq!(grid.len(), 9); // 0, 5, ..., 40 ms
//! assert!((grid.channels().position_m[7].z - 1.0175).abs() < 1e-12);
//! assert_eq!(grid.valid(), [true, true, true, true, false, false, false, false, false]);
//! # let _ = resample(&log, 100.0)?;
//! # Ok::<(), flightlog::FlightLogError>(())
//! ```

pub mod error;
pub mod log;
pub mod read;
pub mod resample;
pub mod write;

pub use error::{FieldError, FlightLogError};
pub use log::{Channels, FlightLog, Format, Gap};
pub use read::{NANOBENCH_COLUMNS, PLAIN_COLUMNS, ReadOptions, STANDARD_GRAVITY_M_S2, read, read_str};
pub use resample::{ResampleOptions, Uniform, resample, resample_with, slerp_shortest};
pub use write::write_plain;
