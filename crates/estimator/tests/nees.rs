//! Consistency: a Monte Carlo of seeded flights (the filter's noises equal to the sensors'), the
//! average NEES over the runs at several times and the pooled NIS of the fixes inside two-sided
//! chi-square bounds (Wilson–Hilferty): indoors (IMU + motion capture) on a smooth motion with a
//! constant body rate and on a brisk one whose body rates change all the time, and outdoors (IMU +
//! GNSS + barometer + magnetometer) on the brisk one, and indoors with glitched fixes behind the
//! innovation gate.
//!
//! Eleven statistics are checked (NEES of (p, v, att) and of all 15 states at five times, and the
//! NIS), so each is held to the two-sided `1 - 0.05/11` bounds (Bonferroni): the family passes
//! with probability >= 95 % for a consistent filter. Held to the per-check 95 % bounds, a
//! consistent filter fails some check in about 30 % of seed groups (measured: 30 of 100 groups of
//! 40 runs over seeds 1000..4999; each single check failed in 2-6 % of the groups, as it should).
//! Both bounds are printed.

mod common;

use common::{G, IMU_HZ, Motion, fly};
use estimator::chi2::average_chi_square_bounds;
use estimator::{Correction, Ekf, EkfConfig, ErrorMatrix, ErrorVector, InitialBelief, Nominal};
use nalgebra::Vector3;
use quad_dynamics::sensors::{SensorFaults, Sensors, SensorsConfig, rng};
use rand::RngExt;
use rand_distr::StandardNormal;

const DURATION_S: f64 = 4.0;
const CHECK_TIMES_S: [f64; 5] = [0.5, 1.0, 2.0, 3.0, 4.0];
/// Number of statistics checked together.
const CHECKS: usize = 2 * CHECK_TIMES_S.len() + 1;

/// A belief drawn around the truth from the prior: `truth (+) L n`, `L L^T = P0`, over position,
/// velocity and attitude; the biases start at zero (the sensors draw the true ones from the
/// turn-on sigmas, which the prior's bias sigmas equal).
fn drawn_belief(truth: &Nominal, p0: &ErrorMatrix, seed: u64) -> InitialBelief {
    let mut r = rng(seed, 100);
    let l = p0.cholesky().expect("prior is positive definite").l();
    let n = ErrorVector::from_fn(|i, _| if i < 9 { r.sample(StandardNormal) } else { 0.0 });
    let x = truth.boxplus(&(l * n));
    InitialBelief {
        t: 0.0,
        position: x.position,
        velocity: x.velocity,
        attitude: x.attitude,
        accel_bias: Vector3::zeros(),
        gyro_bias: Vector3::zeros(),
    }
}

/// Average NEES (p, v, att) and (all 15) at each check time, and the pooled NIS: the sum of every
/// accepted fix's NIS and of their dimensions (a chi-square of that many degrees of freedom).
struct Summary {
    nees9: [f64; CHECK_TIMES_S.len()],
    nees15: [f64; CHECK_TIMES_S.len()],
    nis: f64,
    dims: usize,
}

fn monte_carlo(runs: usize, seed0: u64, motion: Motion, sensors_cfg: SensorsConfig) -> Summary {
    monte_carlo_with(runs, seed0, motion, sensors_cfg, &SensorFaults::default(), None).0
}

/// [`monte_carlo`] with sensor faults and an innovation gate; also the fixes the gate refused.
fn monte_carlo_with(
    runs: usize,
    seed0: u64,
    motion: Motion,
    sensors_cfg: SensorsConfig,
    faults: &SensorFaults,
    gate: Option<f64>,
) -> (Summary, usize) {
    let sensors = Sensors::new(&sensors_cfg, IMU_HZ).unwrap().with_faults(faults).unwrap();
    let cfg = EkfConfig {
        init_position_sigma_m: 0.05,
        init_velocity_sigma_m_s: 0.05,
        init_attitude_sigma_rad: 0.02,
        innovation_gate_probability: gate,
        ..EkfConfig::matched(&sensors_cfg, G)
    };
    let ekf = Ekf::new(cfg).unwrap();
    let p0 = ekf.initial_covariance();
    let ticks = CHECK_TIMES_S.map(|t| (t * IMU_HZ).round() as usize);
    let mut s = Summary { nees9: [0.0; 5], nees15: [0.0; 5], nis: 0.0, dims: 0 };
    let mut rejected = 0;
    for run in 0..runs {
        let seed = seed0 + run as u64;
        fly(
            &ekf,
            &sensors,
            &motion,
            seed,
            DURATION_S,
            |t| drawn_belief(t, &p0, seed),
            |step| {
                for c in step.corrections {
                    match c {
                        Correction::Accepted { nis, dim } => {
                            s.nis += nis;
                            s.dims += dim;
                        }
                        Correction::Rejected { .. } => rejected += 1,
                        Correction::Unusable { .. } => {}
                    }
                }
                if let Some(i) = ticks.iter().position(|&k| k == step.k) {
                    s.nees9[i] += step.state.nees(&step.truth, 0, 9).unwrap() / runs as f64;
                    s.nees15[i] += step.state.nees(&step.truth, 0, 15).unwrap() / runs as f64;
                }
            },
        );
    }
    s.nis /= s.dims as f64;
    (s, rejected)
}

/// Prints the statistics with the per-check 95 % and the family-wise (Bonferroni) bounds and
/// asserts the latter.
fn check(s: &Summary, runs: usize) {
    let level = 1.0 - 0.05 / CHECKS as f64;
    let bounds = |n_runs: usize, dof: usize| {
        (average_chi_square_bounds(0.95, n_runs, dof), average_chi_square_bounds(level, n_runs, dof))
    };
    let (b9, f9) = bounds(runs, 9);
    let (b15, f15) = bounds(runs, 15);
    let (bn, fnis) = bounds(s.dims, 1);
    let mut failures = Vec::new();
    for (i, t) in CHECK_TIMES_S.iter().enumerate() {
        println!(
            "t = {t:.1} s: NEES(p,v,att) = {:.3} (95 %: [{:.3}, {:.3}], family: [{:.3}, {:.3}]), \
             NEES(15) = {:.3} (95 %: [{:.3}, {:.3}], family: [{:.3}, {:.3}])",
            s.nees9[i], b9.0, b9.1, f9.0, f9.1, s.nees15[i], b15.0, b15.1, f15.0, f15.1
        );
        if !(s.nees9[i] > f9.0 && s.nees9[i] < f9.1) {
            failures.push(format!("t = {t}: NEES(9) = {} outside {f9:?}", s.nees9[i]));
        }
        if !(s.nees15[i] > f15.0 && s.nees15[i] < f15.1) {
            failures.push(format!("t = {t}: NEES(15) = {} outside {f15:?}", s.nees15[i]));
        }
    }
    println!(
        "NIS per dimension over {} fix dimensions: {:.4} (95 %: [{:.4}, {:.4}], family: [{:.4}, {:.4}])",
        s.dims, s.nis, bn.0, bn.1, fnis.0, fnis.1
    );
    if !(s.nis > fnis.0 && s.nis < fnis.1) {
        failures.push(format!("NIS = {} outside {fnis:?}", s.nis));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// 50 flights of 4 s (seeds 2000..2049), indoors, a constant body rate.
#[test]
fn nees_and_nis_within_chi_square_bounds() {
    let runs = 50;
    check(&monte_carlo(runs, 2000, Motion::smooth(), SensorsConfig::indoor()), runs);
}

/// 50 flights of 4 s (seeds 3000..3049), indoors, body rates that change all the time (the
/// motion the IMU's deltas are for: with a held sample the filter was off by more than its
/// covariance said in motion).
#[test]
fn nees_and_nis_within_chi_square_bounds_in_brisk_motion() {
    let runs = 50;
    check(&monte_carlo(runs, 3000, Motion::brisk(), SensorsConfig::indoor()), runs);
}

/// 50 flights of 4 s (seeds 4000..4049), outdoors (GNSS, barometer, magnetometer), brisk motion.
#[test]
fn nees_and_nis_within_chi_square_bounds_outdoors() {
    let runs = 50;
    check(&monte_carlo(runs, 4000, Motion::brisk(), SensorsConfig::outdoor()), runs);
}

/// 50 flights of 4 s (seeds 5000..5049), indoors, brisk motion, 2 % of the motion-capture fixes
/// glitched by 3 cm (about 9 sigma per axis) and the gate on (p = 0.9999): the gate refuses the
/// outliers and the filter stays consistent, as without them (#25). The accepted fixes' NIS is
/// the chi-square truncated at the 0.9999 quantile, whose mean is within 0.1 % of the untruncated
/// one: inside the same bounds.
#[test]
fn with_glitches_and_the_gate_the_filter_stays_consistent() {
    let runs = 50;
    let faults =
        SensorFaults { mocap_glitch_probability: 0.02, mocap_glitch_m: 0.03, ..SensorFaults::default() };
    let (s, rejected) =
        monte_carlo_with(runs, 5000, Motion::brisk(), SensorsConfig::indoor(), &faults, Some(0.9999));
    // 100 Hz motion capture over 4 s: about 401 fixes a flight, 2 % glitched.
    let expected = 0.02 * 401.0 * runs as f64;
    assert!(
        (rejected as f64 - expected).abs() < 4.0 * expected.sqrt() + 5.0,
        "{rejected} refused, ~{expected} glitched"
    );
    check(&s, runs);
}

/// 2000 flights (seeds 100000..101999): run with `cargo test -p estimator --test nees -- --ignored`
/// (about a minute in the dev profile).
#[test]
#[ignore = "large Monte Carlo, about a minute"]
fn nees_large_sample() {
    let runs = 2000;
    check(&monte_carlo(runs, 100_000, Motion::smooth(), SensorsConfig::indoor()), runs);
}
