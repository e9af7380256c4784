//! Reading: the shipped NanoBench slice, the plain format, and one crafted input per error.

use approx::assert_relative_eq;
use flightlog::{
    FlightLogError, Format, NANOBENCH_COLUMNS, PLAIN_COLUMNS, ReadOptions, STANDARD_GRAVITY_M_S2, read,
    read_str, write_plain,
};

/// Header + original lines 176-745 of NanoBench `B2_circle_medium_rep1.csv` (see data/README.md).
const SLICE: &str = include_str!("data/nanobench_B2_circle_medium_rep1_lines176-745.csv");

const PLAIN_HEADER: &str = "t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat";

/// A plain row at time `t` (hovering, identity attitude).
fn plain_row(t: &str) -> String {
    format!("{t},0,0,1,0,0,0,1,0,0,0,0,0,0,1,1,1,1,4")
}

/// A plain file with rows at the given times.
fn plain_file(times: &[&str]) -> String {
    let mut s = format!("{PLAIN_HEADER}\n");
    for t in times {
        s.push_str(&plain_row(t));
        s.push('\n');
    }
    s
}

fn default() -> ReadOptions {
    ReadOptions::default()
}

#[test]
fn nanobench_slice_parses_with_units() {
    let log = read(SLICE.as_bytes(), &default()).unwrap();
    assert_eq!(log.format(), Format::NanoBench);
    assert_eq!(log.len(), 570);
    assert_eq!(log.lines()[0], 2);
    assert_eq!(log.lines()[569], 571);
    assert_eq!(log.start_time_s(), "1772421917.572050333".parse::<f64>().unwrap()); // line 2's t
    assert_relative_eq!(log.median_dt_s(), 0.01, epsilon = 1e-5);
    assert_relative_eq!(log.duration_s(), 5.70, epsilon = 1e-4); // 569 steps + one dropped frame
    let ch = log.channels();
    assert!(ch.is_consistent());
    assert_eq!(ch.t_s[0], 0.0);

    // At rest (lines 2-23, motors off): specific force about +g along body z, in m/s^2.
    let force = ch.specific_force_m_s2.as_ref().unwrap();
    let rest = 0..22;
    let mean_z = rest.clone().map(|i| force[i].z).sum::<f64>() / 22.0;
    assert_relative_eq!(mean_z, 9.8, epsilon = 0.05);
    for i in rest.clone() {
        assert!(force[i].xy().norm() < 0.1 * STANDARD_GRAVITY_M_S2);
        assert_eq!(ch.rotor_cmd[i], [0.0; 4]);
        assert!(ch.body_rate_rad_s[i].norm() < 0.05);
        // The attitude maps body z to world up, so gravity's reaction reads as world +z.
        let world = ch.attitude[i] * force[i];
        assert_relative_eq!(world.z, 9.8, epsilon = 0.1);
    }
    // Motors start on line 24 (original 198), PWM as logged (interpolated, not an integer).
    assert!(ch.rotor_cmd[22][0] > 1000.0 && ch.rotor_cmd[22][0].fract() != 0.0);
    assert!(ch.rotor_cmd.iter().flatten().all(|&u| (0.0..=65535.0).contains(&u)));
    // Climbs from about 5 cm to about 1.1 m.
    assert_relative_eq!(ch.position_m[0].z, 0.0537, epsilon = 1e-3);
    assert!(ch.position_m[569].z > 1.0);
    for q in &ch.attitude {
        assert_relative_eq!(q.quaternion().norm(), 1.0, epsilon = 1e-12);
    }
    assert!(ch.vbat_v.iter().all(|v| (3.0..4.3).contains(v)));
    assert!(ch.setpoint_m.is_some() && ch.setpoint_yaw_deg.is_some() && ch.ekf_position_m.is_some());
    assert_relative_eq!(ch.ekf_position_m.as_ref().unwrap()[0].z, 0.0537, epsilon = 2e-3);

    // One dropped Vicon frame: the 20 ms step before line 552 (original 726).
    let gaps = log.gaps();
    assert_eq!(gaps.len(), 1, "{gaps:?}");
    assert_eq!(gaps[0].line, 552);
    assert_eq!(gaps[0].index, 550);
    assert_eq!(log.lines()[gaps[0].index], 552);
    assert_relative_eq!(gaps[0].duration_s, 0.02, epsilon = 1e-5);
    assert_eq!(gaps[0].t_s, ch.t_s[549]);
}

#[test]
fn the_quaternion_is_scalar_last_in_nanobench_and_scalar_first_in_plain() {
    // NanoBench `qx,qy,qz,qw` = (0, 0, s, c) and plain `qw,qx,qy,qz` = (c, 0, 0, s): both a
    // 90-degree yaw, which maps body x to world y.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let nano_header = NANOBENCH_COLUMNS.join(",");
    let nano_row = |t: f64| {
        NANOBENCH_COLUMNS
            .iter()
            .map(|c| match *c {
                "t" => t.to_string(),
                "qz" | "qw" => s.to_string(),
                "pwr_pm_vbat" => "4".to_string(),
                "imu_acc_z" => "1".to_string(),
                _ => "0".to_string(),
            })
            .collect::<Vec<_>>()
            .join(",")
    };
    let nano = format!("{nano_header}\n{}\n{}\n", nano_row(0.0), nano_row(0.01));
    let plain = format!(
        "{PLAIN_HEADER}\n0,0,0,0,0,0,0,{s},0,0,{s},0,0,0,0,0,0,0,4\n1,0,0,0,0,0,0,{s},0,0,{s},0,0,0,0,0,0,0,4\n"
    );
    for text in [nano, plain] {
        let log = read_str(&text, &default()).unwrap();
        let x = log.channels().attitude[0] * nalgebra::Vector3::x();
        assert_relative_eq!(x, nalgebra::Vector3::y(), epsilon = 1e-12);
    }
    let log =
        read_str(&format!("{nano_header}\n{}\n{}\n", nano_row(0.0), nano_row(0.01)), &default()).unwrap();
    assert_eq!(log.channels().specific_force_m_s2.as_ref().unwrap()[0].z, STANDARD_GRAVITY_M_S2);
    // Without the optional columns there are no setpoints or EKF positions.
    assert!(log.channels().setpoint_m.is_none() && log.channels().ekf_position_m.is_none());
}

#[test]
fn plain_format_reads_and_round_trips() {
    let text = "\
t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat
100.0,1,2,3,0.1,0.2,0.3,1,0,0,0,0.01,0.02,0.03,10,20,30,40,4.1
100.01,1.001,2,3,0.1,0.2,0.3,0.9998,0.02,0,0,0.01,0.02,0.03,11,21,31,41,4.09
100.02,1.002,2,3,0.1,0.2,0.3,0.9998,0,0.02,0,0.01,0.02,0.03,12,22,32,42,4.08
";
    let log = read_str(text, &default()).unwrap();
    assert_eq!(log.format(), Format::Plain);
    assert_eq!(log.len(), 3);
    assert_eq!(log.start_time_s(), 100.0);
    assert!(log.gaps().is_empty());
    let ch = log.channels();
    assert_relative_eq!(ch.t_s[2], 0.02, epsilon = 1e-12);
    assert_eq!(ch.position_m[1], nalgebra::Vector3::new(1.001, 2.0, 3.0));
    assert_eq!(ch.velocity_m_s[0], nalgebra::Vector3::new(0.1, 0.2, 0.3));
    assert_eq!(ch.body_rate_rad_s[2], nalgebra::Vector3::new(0.01, 0.02, 0.03));
    assert_eq!(ch.rotor_cmd[1], [11.0, 21.0, 31.0, 41.0]);
    assert_eq!(ch.vbat_v, [4.1, 4.09, 4.08]);
    let q = ch.attitude[1].quaternion();
    assert_relative_eq!(q.norm(), 1.0, epsilon = 1e-15); // normalised on reading
    assert!(q.i > 0.019 && q.w > 0.99 && q.j == 0.0);

    // write -> read gives the same signals (times now from 0).
    let mut out = Vec::new();
    write_plain(ch, &mut out).unwrap();
    let written = String::from_utf8(out).unwrap();
    assert!(written.starts_with(&format!("{}\n", PLAIN_COLUMNS.join(","))));
    let back = read_str(&written, &default()).unwrap();
    assert_eq!(back.start_time_s(), 0.0);
    assert_channels_eq(back.channels(), ch);
    assert_eq!(back.lines(), log.lines());

    // Columns in another order, with extra ones and spaces, read the same.
    let shuffled = "\
note, vbat,u4,u3,u2,u1,wz,wy,wx,qz,qy,qx,qw,vz,vy,vx,pz,py,px,t
a,4.1,40,30,20,10,0.03,0.02,0.01,0,0,0,1,0.3,0.2,0.1,3,2,1,100.0
b,4.09,41,31,21,11,0.03,0.02,0.01,0,0,0.02,0.9998,0.3,0.2,0.1,3,2,1.001,100.01
c,4.08,42,32,22,12,0.03,0.02,0.01,0,0.02,0,0.9998,0.3,0.2,0.1,3,2,1.002,100.02
";
    assert_channels_eq(read_str(shuffled, &default()).unwrap().channels(), ch);
}

#[test]
fn nanobench_slice_converts_to_plain() {
    let log = read_str(SLICE, &default()).unwrap();
    let mut out = Vec::new();
    write_plain(log.channels(), &mut out).unwrap();
    let back = read(out.as_slice(), &default()).unwrap();
    assert_eq!(back.format(), Format::Plain);
    assert_channels_eq(back.channels(), log.channels());
    assert_eq!(back.gaps().len(), 1);
    assert_eq!(back.gaps()[0].line, 552);
}

/// The signals both formats have are equal (quaternions up to renormalisation).
fn assert_channels_eq(a: &flightlog::Channels, b: &flightlog::Channels) {
    assert_eq!(a.t_s, b.t_s);
    assert_eq!(a.position_m, b.position_m);
    assert_eq!(a.velocity_m_s, b.velocity_m_s);
    assert_eq!(a.body_rate_rad_s, b.body_rate_rad_s);
    assert_eq!(a.rotor_cmd, b.rotor_cmd);
    assert_eq!(a.vbat_v, b.vbat_v);
    for (p, q) in a.attitude.iter().zip(&b.attitude) {
        assert_relative_eq!(p.quaternion().coords, q.quaternion().coords, epsilon = 1e-15);
    }
}

#[test]
fn missing_columns_are_all_listed_with_the_format() {
    // NanoBench header without imu_acc_z and pwr_pm_vbat.
    let header: Vec<&str> =
        NANOBENCH_COLUMNS.iter().copied().filter(|c| !["imu_acc_z", "pwr_pm_vbat"].contains(c)).collect();
    let text = format!("{}\n{}\n", header.join(","), vec!["0"; header.len()].join(","));
    let err = read_str(&text, &default()).unwrap_err();
    match &err {
        FlightLogError::MissingColumns { expected, requested, missing } => {
            assert_eq!(*expected, Format::NanoBench);
            assert!(!requested);
            assert_eq!(missing, &["imu_acc_z", "pwr_pm_vbat"]);
        }
        other => panic!("{other}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("line 1") && msg.contains("NanoBench") && msg.contains("imu_acc_z, pwr_pm_vbat"),
        "{msg}"
    );

    // Plain header without u3: closest to the plain format.
    let text = PLAIN_HEADER.replace(",u3", "");
    let err = read_str(&text, &default()).unwrap_err();
    assert!(
        matches!(&err, FlightLogError::MissingColumns { expected: Format::Plain, missing, .. } if missing == &["u3"])
    );
    assert!(err.to_string().contains("plain format"), "{err}");

    // A requested format is checked as such.
    let opts = ReadOptions { format: Some(Format::Plain), ..default() };
    let err = read_str(SLICE, &opts).unwrap_err();
    match &err {
        FlightLogError::MissingColumns { expected: Format::Plain, requested: true, missing } => {
            assert_eq!(missing, &["wx", "wy", "wz", "u1", "u2", "u3", "u4", "vbat"]);
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("as requested"));

    // Empty input: every NanoBench column is missing.
    let err = read_str("", &default()).unwrap_err();
    assert!(
        matches!(err, FlightLogError::MissingColumns { missing, .. } if missing.len() == NANOBENCH_COLUMNS.len())
    );
}

#[test]
fn duplicate_column_is_an_error() {
    let text = format!("{PLAIN_HEADER},px\n{},9\n", plain_row("0"));
    let err = read_str(&text, &default()).unwrap_err();
    assert!(matches!(&err, FlightLogError::DuplicateColumn { name } if name == "px"), "{err}");
}

#[test]
fn nan_and_unparsable_values_name_line_and_column() {
    // Line 4 (the third data row) has vz = NaN.
    let mut text = plain_file(&["0", "0.01", "0.02", "0.03"]);
    text = text.replacen(&plain_row("0.02"), "0.02,0,0,1,0,0,NaN,1,0,0,0,0,0,0,1,1,1,1,4", 1);
    let err = read_str(&text, &default()).unwrap_err();
    assert!(
        matches!(&err, FlightLogError::NonFinite { line: 4, column, value } if column == "vz" && value.is_nan())
    );
    assert_eq!(err.to_string(), "line 4, column `vz`: NaN is not a finite number");

    let text = plain_file(&["0", "0.01", "0.02"]).replacen(",4\n", ",inf\n", 2);
    let err = read_str(&text, &default()).unwrap_err();
    assert!(matches!(&err, FlightLogError::NonFinite { line: 2, column, .. } if column == "vbat"), "{err}");

    let text = plain_file(&["0", "0.01", "0.02"]).replace("0.01,0,0,1", "0.01,0,zero,1");
    let err = read_str(&text, &default()).unwrap_err();
    assert!(
        matches!(&err, FlightLogError::BadValue { line: 3, column, text } if column == "py" && text == "zero"),
        "{err}"
    );
    assert!(err.to_string().contains("line 3, column `py`: cannot parse \"zero\""));

    let text = plain_file(&["0", "", "0.02"]);
    let err = read_str(&text, &default()).unwrap_err();
    assert!(matches!(&err, FlightLogError::BadValue { line: 3, column, .. } if column == "t"), "{err}");
}

#[test]
fn time_going_backwards_or_repeating_names_both_lines() {
    let err = read_str(&plain_file(&["0", "0.01", "0.02", "0.015", "0.03"]), &default()).unwrap_err();
    match err {
        FlightLogError::TimeNotIncreasing { line, t_s, prev_line, prev_t_s } => {
            assert_eq!((line, prev_line), (5, 4));
            assert_eq!((t_s, prev_t_s), (0.015, 0.02));
        }
        other => panic!("{other}"),
    }
    let err = read_str(&plain_file(&["5", "5.01", "5.01"]), &default()).unwrap_err();
    assert!(matches!(err, FlightLogError::TimeNotIncreasing { line: 4, prev_line: 3, .. }));
    assert!(err.to_string().starts_with("line 4: t = 5.01 s is not after t = 5.01 s of line 3"), "{err}");
}

#[test]
fn gaps_are_reported_and_optionally_rejected() {
    // Steps of 10 ms, one of 20 ms before line 5 and one of 50 ms before line 7.
    let text = plain_file(&["0", "0.01", "0.02", "0.04", "0.05", "0.10", "0.11"]);
    let log = read_str(&text, &default()).unwrap();
    let gaps = log.gaps();
    assert_eq!(gaps.len(), 2);
    assert_eq!((gaps[0].line, gaps[0].index), (5, 3));
    assert_relative_eq!(gaps[0].t_s, 0.02);
    assert_relative_eq!(gaps[0].duration_s, 0.02, epsilon = 1e-12);
    assert_eq!(gaps[1].line, 7);
    assert_relative_eq!(gaps[1].duration_s, 0.05, epsilon = 1e-12);

    // A larger factor keeps only the long one.
    let log = read_str(&text, &ReadOptions { gap_factor: 2.5, ..default() }).unwrap();
    assert_eq!(log.gaps().len(), 1);
    assert_eq!(log.gaps()[0].line, 7);

    // max_gap_s makes the long one an error.
    let err = read_str(&text, &ReadOptions { max_gap_s: Some(0.03), ..default() }).unwrap_err();
    assert!(matches!(err, FlightLogError::GapTooLong { line: 7, max_gap_s: 0.03, .. }), "{err}");
    assert!(err.to_string().starts_with("line 7: a time step of 0.05"), "{err}");
    assert!(read_str(&text, &ReadOptions { max_gap_s: Some(0.06), ..default() }).is_ok());
}

#[test]
fn too_few_rows_is_an_error() {
    let err = read_str(&plain_file(&["0"]), &default()).unwrap_err();
    assert!(matches!(err, FlightLogError::TooFewRows { rows: 1, min_rows: 2 }));
    let err = read_str(&format!("{PLAIN_HEADER}\n"), &default()).unwrap_err();
    assert!(matches!(err, FlightLogError::TooFewRows { rows: 0, .. }));
    let err =
        read_str(&plain_file(&["0", "1", "2"]), &ReadOptions { min_rows: 10, ..default() }).unwrap_err();
    assert_eq!(err.to_string(), "too few data rows: 3, expected at least 10");
}

#[test]
fn quaternion_far_from_unit_norm_is_an_error() {
    let text = plain_file(&["0", "0.01"]).replacen("0.01,0,0,1,0,0,0,1,", "0.01,0,0,1,0,0,0,2,", 1);
    let err = read_str(&text, &default()).unwrap_err();
    assert!(matches!(err, FlightLogError::QuaternionNorm { line: 3, norm: 2.0, .. }), "{err}");
}

#[test]
fn malformed_csv_is_an_error() {
    let text = format!("{}0,1,2\n", plain_file(&["0", "0.01"]));
    let err = read_str(&text, &default()).unwrap_err();
    assert!(matches!(err, FlightLogError::Csv(_)));
    assert!(err.to_string().contains("line: 4"), "{err}");
}

#[test]
fn invalid_options_are_all_listed() {
    let opts = ReadOptions {
        gap_factor: 1.0,
        max_gap_s: Some(f64::NAN),
        min_rows: 1,
        quat_norm_tol: 0.0,
        ..default()
    };
    let err = read_str(&plain_file(&["0", "1"]), &opts).unwrap_err();
    match &err {
        FlightLogError::InvalidOptions(fields) => {
            let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
            assert_eq!(names, ["gap_factor", "max_gap_s", "min_rows", "quat_norm_tol"]);
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("`gap_factor` = 1 is invalid: expected a finite number > 1"), "{err}");
}

#[test]
fn from_str_uses_the_default_options() {
    let log: flightlog::FlightLog = plain_file(&["0", "0.01", "0.02"]).parse().unwrap();
    assert_eq!(log.len(), 3);
}

#[test]
fn gzip_compressed_logs_read_as_their_text() {
    use std::io::Write;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(SLICE.as_bytes()).unwrap();
    let bytes = gz.finish().unwrap();
    let plain = read(SLICE.as_bytes(), &default()).unwrap();
    let unzipped = read(bytes.as_slice(), &default()).unwrap();
    assert_eq!(unzipped, plain);
    // A truncated archive is an error, not a panic or a short log.
    let err = read(&bytes[..bytes.len() / 2], &default()).unwrap_err().to_string();
    assert!(err.contains("incomplete deflate stream"), "{err}");
}
