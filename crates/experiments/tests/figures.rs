//! The figure rules (#24): one colour per controller in every figure, a crashed flight drawn up to
//! its crash and marked there without setting the axes, at most one series per family where a
//! figure shows the best of each, and the summary's crash column.

use experiments::figures::{
    IntervalMark, IntervalPanel, Series, SummaryEntry, best_of_each_family, errors_figure, family_color,
    interval_figure, path_figure, shade, summary_figure, tuned_for_realistic,
};
use flight::trajectory::{Path, TrajectoryConfig};
use quad_dynamics::state::idx;
use quad_dynamics::{Sample, StateVector, Trajectory};

/// A 1 m circle at 1 m height, a lap in 2 s between 0.5 s ramps.
fn path() -> Path {
    Path::new(&TrajectoryConfig::Circle {
        radius_m: 1.0,
        altitude_m: 1.0,
        period_s: 2.0,
        laps: 1.0,
        ramp_s: 0.5,
    })
    .unwrap()
}

/// The path flown exactly, or, from `leave_s` on, flying off to x = 100 m.
fn flight(path: &Path, leave_s: Option<f64>) -> Trajectory {
    let samples = (0..=(path.duration() * 100.0).round() as usize)
        .map(|k| {
            let t = k as f64 * 0.01;
            let mut x = StateVector::zeros();
            let p = path.at(t).position;
            x[idx::POS] = p.x;
            x[idx::POS + 1] = p.y;
            x[idx::POS + 2] = p.z;
            if let Some(t0) = leave_s.filter(|t0| t > *t0) {
                x[idx::POS] += 100.0 * (t - t0);
            }
            Sample { t, state: x, command: [0.0; 4], rotor_speeds: [0.0; 4] }
        })
        .collect();
    Trajectory { samples, stats: Default::default() }
}

/// The numbers of the SVG's text elements (the tick labels among them).
fn numbers(svg: &str) -> Vec<f64> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| t.split_once('>').and_then(|(_, rest)| rest.split_once("</text>")))
        .filter_map(|(text, _)| text.trim().parse::<f64>().ok())
        .collect()
}

#[test]
fn a_crashed_flight_does_not_set_the_axes_and_is_marked() {
    let p = path();
    let (good, bad) = (flight(&p, None), flight(&p, Some(1.0)));
    let marked = [
        Series::new("PID (pid-tuned)", &good),
        Series { crash_s: Some(1.0), ..Series::new("LQR (lqr)", &bad) },
    ];
    let svg = path_figure(&p, &marked).unwrap();
    let largest = numbers(&svg).into_iter().map(f64::abs).fold(0.0, f64::max);
    assert!(largest < 10.0, "an axis reaches {largest}: the crashed flight set it");
    assert!(svg.contains("crashed at 1.00 s"), "the legend names the crash");
    // The errors figure's axes are log10 |e| (the crashed flight's 100 m would be 2: no tick tells
    // it apart); what can fail there is the legend.
    let model = control_pid::FlatModel::of(&quad_dynamics::Vehicle::paper());
    assert!(errors_figure(&p, &model, &marked).unwrap().contains("crashed at 1.00 s"));
    // The same flight not marked as crashed sets the path figure's axes: the test can fail.
    let unmarked = [Series::new("PID (pid-tuned)", &good), Series::new("LQR (lqr)", &bad)];
    let largest = numbers(&path_figure(&p, &unmarked).unwrap()).into_iter().map(f64::abs).fold(0.0, f64::max);
    assert!(largest > 50.0, "{largest}");
}

#[test]
fn a_controller_has_one_colour_in_every_figure() {
    assert_eq!(family_color("PID (pid-tuned)", 0), family_color("PID (pid-realistic)", 5));
    assert_eq!(family_color("PINN (Adam + L-BFGS)", 0), family_color("PINN (Adam), tuned", 3));
    assert_ne!(family_color("PINN (Adam)", 0), family_color("PINN (SGD)", 0));
    assert_ne!(family_color("PID (pid-tuned)", 0), family_color("PID+FF (pidff-tuned)", 0));
    assert_ne!(family_color("SE(3) (se3)", 0), family_color("LQR (lqr)", 0));
    // Series of no controller take other colours, never a controller's.
    let controllers: Vec<_> =
        ["PID (a)", "FOPID (a)", "PID+FF (a)", "SE(3) (a)", "LQR (a)", "PINN (Adam)", "PINN (SGD)"]
            .iter()
            .map(|n| family_color(n, 0))
            .collect();
    for i in 0..8 {
        assert!(!controllers.contains(&family_color("naive", i)), "{i}");
    }
}

#[test]
fn a_second_member_of_a_family_is_a_darker_shade_and_the_offset_free_mpc_is_realistic() {
    let mpc = family_color("mpc-realistic", 0);
    assert_eq!(family_color("mpc-offset-free", 0), mpc, "one family, one hue");
    assert_eq!(shade(mpc, 0), mpc);
    let (a, b) = (shade(mpc, 1), shade(mpc, 2));
    assert!(a != mpc && b != a && a.0 < mpc.0 && b.0 < a.0, "{a:?} {b:?}");
    assert!(tuned_for_realistic("mpc-offset-free") && tuned_for_realistic("lqr-realistic"));
    assert!(!tuned_for_realistic("mpc-start") && !tuned_for_realistic("pid-tuned"));
}

#[test]
fn the_best_of_each_family_is_one_series_each() {
    let p = path();
    let t = flight(&p, None);
    let names = [
        "PID+FF (b)",
        "PID (a)",
        "PID (c)",
        "LQR (x)",
        "PID+FF (d)",
        "SE(3) (s)",
        "PINN (Adam)",
        "FOPID (f)",
        "MPC (m)",
    ];
    let series: Vec<Series> = names.iter().map(|n| Series::new(n, &t)).collect();
    let shown: Vec<&str> = best_of_each_family(&series, 6).iter().map(|s| s.name).collect();
    assert_eq!(shown, ["PID+FF (b)", "PID (a)", "LQR (x)", "SE(3) (s)", "PINN (Adam)", "FOPID (f)"]);
}

#[test]
fn the_summary_puts_a_crash_in_its_own_column() {
    let e = |name, condition, v: f64, crash_s| SummaryEntry {
        name,
        condition,
        position_mae_m: v,
        attitude_mae_rad: v,
        crash_s,
    };
    let svg = summary_figure(&[
        e("PID (a)", "ideal", 1e-3, None),
        e("PID (a)", "windy", 2e-2, None),
        e("LQR (b)", "ideal", 3e-4, None),
        e("LQR (b)", "windy", 5.0, Some(2.5)),
    ])
    .unwrap();
    assert!(svg.contains("2.5 s") && svg.contains("crashed"), "the crash and its time");
    // The axis ends near the flights that flew (2e-2), not at the crashed flight's 5 m.
    assert!(numbers(&svg).iter().all(|v| *v < 1.0), "{:?}", numbers(&svg));
    assert!(summary_figure(&[]).is_err());
}

#[test]
fn the_interval_summary_marks_rows_that_never_counted() {
    let names = ["PID (a)".to_string(), "PINN (Adam)".to_string()];
    let m = |mean, ci95, failed| Some(IntervalMark { mean, ci95, failed, landed: false });
    let panels = [
        IntervalPanel {
            caption: "one".into(),
            quantity: 0,
            marks: vec![m(1e-3, 2e-4, false), m(2e-2, 1e-2, true)],
        },
        // Nothing counted for the PINN: a cross; the whisker of the PID stays inside the axis.
        IntervalPanel {
            caption: "two".into(),
            quantity: 0,
            marks: vec![m(3e-3, f64::NAN, false), m(f64::NAN, f64::NAN, true)],
        },
    ];
    let svg = interval_figure("a test figure", "title", &names, 2, &panels).unwrap();
    assert!(svg.contains("one") && svg.contains("two") && svg.contains("PINN (Adam)"));
    let adam = family_color("PINN (Adam)", 1);
    let hex = format!("#{:02X}{:02X}{:02X}", adam.0, adam.1, adam.2);
    // The PINN's hollow circle (some runs failed), its whisker and its cross: stroked, never filled.
    assert!(svg.matches(&format!("stroke=\"{hex}\"")).count() >= 4, "{hex}");
    assert!(!svg.contains(&format!("fill=\"{hex}\"")), "a failed row is never a filled dot");
    // The axis ends near the largest whisker (3e-2): two decades of room at most, no value from NaN.
    assert!(numbers(&svg).iter().all(|v| v.is_finite() && *v < 1.0), "{:?}", numbers(&svg));
}

#[test]
fn figures_of_flights_that_all_crashed_or_went_nan_still_draw() {
    // Every axis from crashed flights only, or from no finite number: it once looped forever.
    let p = path();
    let bad = flight(&p, Some(1.0));
    let mut nan = flight(&p, None);
    for s in &mut nan.samples {
        s.state[idx::POS] = f64::NAN;
    }
    let model = control_pid::FlatModel::of(&quad_dynamics::Vehicle::paper());
    let all_crashed = [Series { crash_s: Some(1.0), ..Series::new("PID (a)", &bad) }];
    assert!(errors_figure(&p, &model, &all_crashed).unwrap().contains("crashed at 1.00 s"));
    assert!(path_figure(&p, &all_crashed).is_ok());
    let nothing_finite = [Series::new("PID (a)", &nan)];
    assert!(errors_figure(&p, &model, &nothing_finite).is_ok());
    assert!(path_figure(&p, &nothing_finite).is_ok());
}
