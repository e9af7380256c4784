//! Resampling: linear signals exactly, unit quaternions along the shortest arc, the gap mask and
//! the rate checks.

use approx::assert_relative_eq;
use flightlog::{
    FlightLogError, ReadOptions, ResampleOptions, read_str, resample, resample_with, slerp_shortest,
};
use nalgebra::{UnitQuaternion, Vector3};

const SLICE: &str = include_str!("data/nanobench_B2_circle_medium_rep1_lines176-745.csv");

/// A plain log whose every signal is affine in time, sampled at irregular times.
fn linear_log() -> String {
    let mut s = String::from("t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,u1,u2,u3,u4,vbat\n");
    for i in 0..200 {
        // 10 ms steps with 0-3 ms of deterministic jitter, starting at t = 50 s.
        let t = 50.0 + 0.01 * i as f64 + 0.003 * ((i * 7 % 11) as f64 / 10.0);
        let r = t - 50.0;
        s.push_str(&format!(
            "{t},{},{},{},{},{},{},1,0,0,0,{},{},{},{},{},{},{},{}\n",
            1.0 + 2.0 * r,
            -0.5 * r,
            3.0,
            2.0,
            -0.5,
            0.25 * r,
            0.1 * r,
            -0.2 * r,
            0.3,
            100.0 * r,
            200.0 - r,
            50.0,
            7.0 * r,
            4.1 - 0.05 * r
        ));
    }
    s
}

#[test]
fn linear_signals_are_resampled_exactly() {
    let log = read_str(&linear_log(), &ReadOptions { gap_factor: 5.0, ..Default::default() }).unwrap();
    assert!(log.gaps().is_empty());
    let grid = resample(&log, 37.0).unwrap();
    assert_eq!(grid.rate_hz(), 37.0);
    assert_relative_eq!(grid.dt_s(), 1.0 / 37.0);
    assert_eq!(grid.start_time_s(), log.start_time_s());
    let ch = grid.channels();
    assert!(ch.is_consistent());
    assert_eq!(grid.len(), (log.duration_s() * 37.0).floor() as usize + 1);
    assert!(*ch.t_s.last().unwrap() <= log.duration_s());
    for k in 0..grid.len() {
        let t = ch.t_s[k];
        assert_eq!(t, k as f64 / 37.0);
        // Times from the file are offset by t0 = 50 s: exact to about 1e-14 s.
        let e = 1e-11;
        assert_relative_eq!(ch.position_m[k], Vector3::new(1.0 + 2.0 * t, -0.5 * t, 3.0), epsilon = e);
        assert_relative_eq!(ch.velocity_m_s[k], Vector3::new(2.0, -0.5, 0.25 * t), epsilon = e);
        assert_relative_eq!(ch.body_rate_rad_s[k], Vector3::new(0.1 * t, -0.2 * t, 0.3), epsilon = e);
        let u = ch.rotor_cmd[k];
        for (got, want) in u.iter().zip([100.0 * t, 200.0 - t, 50.0, 7.0 * t]) {
            assert_relative_eq!(*got, want, epsilon = e);
        }
        assert_relative_eq!(ch.vbat_v[k], 4.1 - 0.05 * t, epsilon = e);
        assert_eq!(ch.attitude[k], UnitQuaternion::identity());
    }
    assert!(grid.valid().iter().all(|&v| v));
}

#[test]
fn quaternions_stay_unit_and_take_the_shortest_arc() {
    let log = read_str(SLICE, &ReadOptions::default()).unwrap();
    let grid = resample(&log, 250.0).unwrap();
    assert!(grid.channels().is_consistent());
    assert!(grid.channels().specific_force_m_s2.is_some() && grid.channels().setpoint_m.is_some());
    for q in &grid.channels().attitude {
        assert_relative_eq!(q.quaternion().norm(), 1.0, epsilon = 1e-12);
    }

    // Halfway between yaw 0 and yaw 90 degrees is yaw 45, also when the second is given as -q.
    let a = UnitQuaternion::identity();
    let b = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let minus_b = UnitQuaternion::new_unchecked(-b.into_inner());
    for end in [b, minus_b] {
        let mid = slerp_shortest(&a, &end, 0.5);
        assert_relative_eq!(mid.angle(), std::f64::consts::FRAC_PI_4, epsilon = 1e-12);
        assert_relative_eq!(mid.euler_angles().2, std::f64::consts::FRAC_PI_4, epsilon = 1e-12);
        let third = slerp_shortest(&a, &end, 1.0 / 3.0);
        assert_relative_eq!(third.angle(), std::f64::consts::FRAC_PI_6, epsilon = 1e-12);
    }
    // Nearly equal quaternions (the normalised-lerp branch) stay unit.
    let c = UnitQuaternion::from_euler_angles(1e-9, 0.0, 0.0);
    assert_relative_eq!(slerp_shortest(&a, &c, 0.5).quaternion().norm(), 1.0, epsilon = 1e-15);
    assert_relative_eq!(slerp_shortest(&a, &c, 0.5).angle(), 5e-10, epsilon = 1e-15);

    // Resampling a 100 Hz log at its own times gives back its samples.
    let grid = resample(&log, 1.0 / log.median_dt_s()).unwrap();
    let (src, out) = (log.channels(), grid.channels());
    for k in [0, 10, 300] {
        assert_relative_eq!(out.position_m[k], src.position_m[k], epsilon = 1e-4);
        assert_relative_eq!(out.attitude[k].angle_to(&src.attitude[k]), 0.0, epsilon = 1e-4);
    }
}

#[test]
fn the_mask_is_false_near_the_gap() {
    let log = read_str(SLICE, &ReadOptions::default()).unwrap();
    let gap = log.gaps()[0];
    for margin in [0.03, 0.0, 0.1] {
        let opts = ResampleOptions { gap_margin_s: margin, ..Default::default() };
        let grid = resample_with(&log, 100.0, &opts).unwrap();
        let t = &grid.channels().t_s;
        let masked: Vec<usize> = (0..grid.len()).filter(|&k| !grid.valid()[k]).collect();
        for (k, &v) in grid.valid().iter().enumerate() {
            let near = t[k] >= gap.t_s - margin && t[k] <= gap.t_s + gap.duration_s + margin;
            assert_eq!(v, !near, "k = {k}, t = {}", t[k]);
        }
        // The gap spans 20 ms: 2 or 3 grid samples plus 100 per second of margin on each side.
        let expected = 2.0 + 2.0 * margin * 100.0;
        assert!((masked.len() as f64 - expected).abs() <= 1.0, "{margin}: {masked:?}");
        assert!(masked.windows(2).all(|w| w[1] == w[0] + 1)); // one contiguous run
    }
    // Default margin: 30 ms.
    let grid = resample(&log, 100.0).unwrap();
    let n_masked = grid.valid().iter().filter(|v| !**v).count();
    assert!((7..=9).contains(&n_masked), "{n_masked}");
}

#[test]
fn bad_rates_and_options_are_rejected() {
    let log = read_str(&linear_log(), &ReadOptions::default()).unwrap();
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = resample(&log, rate).unwrap_err();
        match &err {
            FlightLogError::InvalidOptions(fields) => assert_eq!(fields[0].name, "rate_hz"),
            other => panic!("{other}"),
        }
        assert!(err.to_string().contains("expected a finite number > 0"), "{err}");
    }
    let err = resample(&log, 1e9).unwrap_err();
    match &err {
        FlightLogError::TooManySamples { max_samples, max_rate_hz, .. } => {
            assert_eq!(*max_samples, 10_000_000);
            assert!(*max_rate_hz > 1e6 && *max_rate_hz < 1e9);
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("`rate_hz` = 1000000000"), "{err}");
    let opts = ResampleOptions { gap_margin_s: -0.01, max_samples: 0 };
    let err = resample_with(&log, 100.0, &opts).unwrap_err();
    match &err {
        FlightLogError::InvalidOptions(fields) => {
            let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
            assert_eq!(names, ["gap_margin_s", "max_samples"]);
        }
        other => panic!("{other}"),
    }
    // A rate below one sample per log still gives the first sample.
    let grid = resample(&log, 0.1).unwrap();
    assert_eq!(grid.len(), 1);
}
