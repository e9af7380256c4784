//! The scalar loops against analytic responses and each other.

use control_pid::{AntiWindup, Controller, FoPid, FoPidConfig, Pid, PidConfig, Setpoint};
use fracgrad::special::{gamma, mittag_leffler};
use proptest::prelude::*;

/// Closed loop of a controller around y' = -a y + b u (exact ZOH discretisation), setpoint `r(t)`.
fn first_order_loop<C: Controller<Reference = Setpoint, Measurement = f64, Command = f64>>(
    c: &C,
    dt: f64,
    steps: usize,
    (a, b): (f64, f64),
    r: impl Fn(f64) -> f64,
    mut probe: impl FnMut(usize, f64, f64, &C::State),
) {
    let (mut s, mut y) = (c.init(&0.0), 0.0);
    let phi = (-a * dt).exp();
    for k in 0..steps {
        let u = c.update(&mut s, &Setpoint::from(r(k as f64 * dt)), &y);
        probe(k, y, u, &s);
        y = phi * y + (1.0 - phi) * b / a * u;
    }
}

#[test]
fn pi_matches_the_analytic_step_response() {
    // Kp / Ki = 1 / a cancels the plant pole: the closed loop is b Kp / (s + b Kp).
    let (a, b, kp) = (2.0, 3.0, 1.5);
    let mut errs = Vec::new();
    for dt in [1e-3, 5e-4] {
        let pid = Pid::new(PidConfig { kp, ki: kp * a, dt_s: dt, ..PidConfig::default() }).unwrap();
        let mut max_err = 0.0f64;
        first_order_loop(
            &pid,
            dt,
            (3.0 / dt) as usize,
            (a, b),
            |_| 1.0,
            |k, y, _, _| {
                let t = k as f64 * dt;
                max_err = max_err.max((y - (1.0 - (-b * kp * t).exp())).abs());
            },
        );
        errs.push(max_err);
    }
    assert!(errs[0] < 5e-3, "{errs:?}");
    assert!((errs[0] / errs[1] - 2.0).abs() < 0.2, "first order in dt: {errs:?}");
}

#[test]
fn anti_windup_bounds_the_integrator_and_recovers_fast() {
    // The setpoint 2 is out of reach with |u| <= 1 (steady state y = u b / a = 1.5 u) for 5 s,
    // then drops to 0.5. Without anti-windup the integral grows all along and the output stays
    // saturated long after the drop.
    let (dt, plant) = (1e-3, (2.0, 3.0));
    let r = |t: f64| if t < 5.0 { 2.0 } else { 0.5 };
    let mut results = Vec::new();
    for aw in [AntiWindup::None, AntiWindup::Clamping, AntiWindup::BackCalculation { tracking_time_s: 0.05 }]
    {
        let pid = Pid::new(PidConfig {
            kp: 1.0,
            ki: 4.0,
            dt_s: dt,
            output_min: -1.0,
            output_max: 1.0,
            anti_windup: aw,
            ..PidConfig::default()
        })
        .unwrap();
        let (mut max_i, mut settle) = (0.0f64, f64::NAN);
        first_order_loop(&pid, dt, 10_000, plant, r, |k, y, _, s| {
            max_i = max_i.max(s.integral.abs());
            let t = k as f64 * dt;
            if t > 5.0 && settle.is_nan() && (y - 0.5).abs() < 0.02 {
                settle = t - 5.0;
            }
        });
        results.push((max_i, settle));
    }
    let (none, clamp, back) = (results[0], results[1], results[2]);
    assert!(none.0 > 2.0, "no anti-windup winds up: {none:?}");
    assert!(clamp.0 < 0.6 && back.0 < 0.6, "bounded: {clamp:?} {back:?}");
    assert!(clamp.1 < 0.5 * none.1 && back.1 < 0.5 * none.1, "recovery {none:?} {clamp:?} {back:?}");
}

#[test]
fn derivative_on_measurement_has_no_setpoint_kick() {
    let pid = Pid::new(PidConfig { kd: 1.0, dt_s: 0.01, ..PidConfig::default() }).unwrap();
    let mut s = pid.init(&0.0);
    assert_eq!(pid.update(&mut s, &Setpoint::from(0.0), &0.0), 0.0);
    assert_eq!(pid.update(&mut s, &Setpoint::from(10.0), &0.0), 0.0, "a setpoint step moves nothing");
    assert_eq!(pid.update(&mut s, &Setpoint::from(10.0), &0.1), -10.0, "-Kd dy/dt");
}

#[test]
fn fractional_integral_of_a_constant() {
    // FoPid with Ki = 1, lambda = 1/2 on a constant error 1: I^(1/2) 1 = 2 sqrt(t / pi).
    let mut errs = Vec::new();
    for dt in [2e-3, 1e-3] {
        let c = FoPid::new(FoPidConfig {
            pid: PidConfig { ki: 1.0, dt_s: dt, ..PidConfig::default() },
            lambda: 0.5,
            mu: 1.0,
            memory_s: 2.0,
        })
        .unwrap();
        let mut s = c.init(&0.0);
        let mut max_err = 0.0f64;
        for k in 1..=(1.0 / dt) as usize {
            let u = c.update(&mut s, &Setpoint::from(1.0), &0.0);
            let t = k as f64 * dt;
            if t >= 0.1 {
                max_err = max_err.max((u - 2.0 * (t / std::f64::consts::PI).sqrt()).abs());
            }
        }
        errs.push(max_err);
    }
    assert!(errs[0] < 1e-2 && errs[1] < errs[0] * 0.75, "{errs:?}");
    assert!((gamma(1.5) - std::f64::consts::PI.sqrt() / 2.0).abs() < 1e-15);
}

#[test]
fn fractional_loop_step_response_is_mittag_leffler() {
    // Ki s^-alpha around a unit plant (one sample of delay) closes to 1 / (s^alpha + 1), whose
    // step response is 1 - E_alpha(-t^alpha).
    for (alpha, t_end, tol) in [(0.5, 3.0, 2e-2), (0.8, 3.0, 1e-2), (1.2, 2.5, 1e-2)] {
        let dt = 5e-4;
        let c = FoPid::new(FoPidConfig {
            pid: PidConfig { ki: 1.0, dt_s: dt, ..PidConfig::default() },
            lambda: alpha,
            mu: 1.0,
            memory_s: t_end,
        })
        .unwrap();
        let (mut s, mut y) = (c.init(&0.0), 0.0);
        let mut max_err = 0.0f64;
        for k in 0..(t_end / dt) as usize {
            let t = k as f64 * dt;
            if t > 0.05 {
                let want = 1.0 - mittag_leffler(alpha, 1.0, -t.powf(alpha)).unwrap();
                max_err = max_err.max((y - want).abs());
            }
            y = c.update(&mut s, &Setpoint::from(1.0), &y);
        }
        assert!(max_err < tol, "alpha {alpha}: max error {max_err}");
    }
}

proptest! {
    #[test]
    fn fopid_of_order_one_is_pid(kp in 0.0..5.0f64, ki in 0.0..5.0f64, kd in 0.0..1.0f64, tf in prop_oneof![Just(0.0), 0.001..0.05f64],
                                memory in 1usize..300, limit in prop_oneof![Just(f64::INFINITY), 0.5..5.0f64],
                                aw in 0usize..3, signal in prop::collection::vec(-2.0..2.0f64, 400)) {
        let dt = 0.005;
        let anti_windup = [AntiWindup::None, AntiWindup::Clamping, AntiWindup::BackCalculation { tracking_time_s: 0.1 }][aw];
        let cfg = PidConfig { kp, ki, kd, derivative_filter_s: tf, dt_s: dt, output_min: -limit, output_max: limit, anti_windup };
        let pid = Pid::new(cfg).unwrap();
        let fo = FoPid::new(FoPidConfig { pid: cfg, lambda: 1.0, mu: 1.0, memory_s: memory as f64 * dt }).unwrap();
        let (mut a, mut b) = (pid.init(&signal[0]), fo.init(&signal[0]));
        for (k, y) in signal.iter().enumerate() {
            let r = Setpoint { value: (k as f64 * 0.05).sin(), feedforward: 0.1 };
            let (ua, ub) = (pid.update(&mut a, &r, y), fo.update(&mut b, &r, y));
            prop_assert!((ua - ub).abs() <= 1e-12 * (1.0 + ua.abs()), "step {}: {} vs {}", k, ua, ub);
        }
    }
}

#[test]
fn bad_parameters_name_the_field() {
    let e = Pid::new(PidConfig { kp: -1.0, output_min: 1.0, output_max: 1.0, ..PidConfig::default() })
        .unwrap_err()
        .to_string();
    assert!(e.contains("`kp` = -1") && e.contains("`output_max` = 1") && e.contains("> output_min"), "{e}");
    let e = FoPid::new(FoPidConfig { pid: PidConfig::default(), lambda: 2.0, mu: 0.0, memory_s: 0.0 })
        .unwrap_err()
        .to_string();
    assert!(e.contains("0 < lambda < 2") && e.contains("0 < mu < 2") && e.contains("memory_s"), "{e}");
}
