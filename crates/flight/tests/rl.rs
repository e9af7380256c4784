//! The reinforcement-learning task (flight::rl): hover is a fixed point of the task as of the
//! plant, staying up always beats crashing, each way of crashing is named, the observation is
//! what its definition says, and bad options are refused with their names.

use flight::rl::{
    ActionMode, CRASH_PENALTY, CrashReason, Episode, OBS_CLIP, OBS_DIM, Randomization, Reference, Task,
    TaskOptions,
};
use nalgebra::Vector3;
use quad_dynamics::state::idx;
use quad_dynamics::{Vehicle, WindConfig};

fn task(opts: TaskOptions, steps: usize) -> Task {
    Task::new(Vehicle::paper(), Reference::hover(Vector3::new(0.0, 0.0, 1.5), steps), opts).unwrap()
}

/// The return of an episode under a constant action, and how it ended.
fn run(task: &Task, mut ep: Episode, a: [f64; 4]) -> (f64, usize, Option<CrashReason>) {
    let mut ret = 0.0;
    loop {
        let s = task.step(&mut ep, &a);
        ret += s.reward;
        if s.terminated || s.truncated {
            assert!(!(s.terminated && s.truncated));
            return (ret, ep.k, ep.crash);
        }
    }
}

#[test]
fn hover_at_the_target_stays_there_and_earns_the_most() {
    let t = task(TaskOptions::default(), 500);
    let mut ep = Episode::new(t.start());
    let mut o = [0f32; OBS_DIM];
    for _ in 0..500 {
        let s = t.step(&mut ep, &[0.0; 4]);
        assert!(s.reward > 1.0 - 1e-6, "every tick at the target earns the whole bonus: {}", s.reward);
    }
    t.observe(&ep, &mut o);
    assert!(o.iter().all(|v| v.abs() < 1e-6), "the observation of a hover at the target is zero: {o:?}");
    assert!(ep.crash.is_none() && ep.k == 500);
}

#[test]
fn staying_up_beats_every_crash_and_each_crash_is_named() {
    let t = task(TaskOptions::default(), 500);
    let (hover, _, none) = run(&t, Episode::new(t.start()), [0.0; 4]);
    assert!(none.is_none());
    // Full throttle away, no throttle into the ground, a rolling torque.
    let (up, _, far) = run(&t, Episode::new(t.start()), [1.0; 4]);
    let (down, _, ground) = run(&t, Episode::new(t.start()), [-1.0; 4]);
    let (roll, _, tilt) = run(&t, Episode::new(t.start()), [1.0, -1.0, -1.0, 1.0]);
    assert_eq!(far, Some(CrashReason::Error));
    assert_eq!(ground, Some(CrashReason::Ground));
    assert_eq!(tilt, Some(CrashReason::Tilt));
    for (what, r) in [("climb", up), ("dive", down), ("roll", roll)] {
        assert!(r < hover - 100.0, "{what}: {r} against {hover}");
    }
    // The crash's tick is the penalty alone; the plant stopping is a crash too.
    let mut ep = Episode::new(t.start());
    ep.x[idx::VEL] = f64::NAN;
    let s = t.step(&mut ep, &[0.0; 4]);
    assert!(s.terminated && s.reward == -CRASH_PENALTY && ep.crash == Some(CrashReason::NonFinite));
}

#[test]
fn the_observation_follows_its_definition() {
    let opts = TaskOptions { normalize_obs: true, ..TaskOptions::default() };
    let (raw, norm) = (task(TaskOptions::default(), 10), task(opts, 10));
    let mut ep = Episode::new(raw.start());
    ep.x[idx::POS] += 30.0; // far beyond the clip
    ep.x[idx::EULER + 2] = 3.0 * std::f64::consts::PI; // wraps to pi
    ep.x[idx::OMEGA + 1] = 2.5;
    let (mut a, mut b) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
    raw.observe(&ep, &mut a);
    norm.observe(&ep, &mut b);
    assert_eq!(a[0], 30.0);
    assert_eq!(b[0], OBS_CLIP as f32, "clipped");
    assert!((a[8] - std::f32::consts::PI).abs() < 1e-6, "yaw error wrapped to (-pi, pi]: {}", a[8]);
    assert_eq!((a[10], b[10]), (2.5, 0.5), "body rate 2.5 rad/s, scale 5");
}

#[test]
fn a_wrench_action_of_zero_hovers_and_the_end_is_a_truncation() {
    let t = task(TaskOptions { action: ActionMode::Wrench, ..TaskOptions::default() }, 50);
    let mut ep = Episode::new(t.start());
    let hover = t.plant().vehicle().hover_speed();
    for c in t.commands(&[0.0; 4]) {
        assert!((c - hover).abs() < 1e-6 * hover, "{c} against {hover}");
    }
    let mut last = None;
    for _ in 0..50 {
        last = Some(t.step(&mut ep, &[0.0; 4]));
    }
    let last = last.unwrap();
    assert!(last.truncated && !last.terminated);
}

#[test]
fn the_yaw_weight_charges_the_heading_error_and_nothing_else() {
    let (plain, yawed) = (
        task(TaskOptions::default(), 10),
        task(TaskOptions { yaw_weight: 0.1, ..TaskOptions::default() }, 10),
    );
    let reward = |t: &Task, yaw: f64| {
        let mut ep = Episode::new(t.start());
        ep.x[idx::EULER + 2] = yaw;
        t.step(&mut ep, &[0.0; 4]).reward
    };
    assert_eq!(reward(&plain, 0.0), reward(&yawed, 0.0), "no heading error, no cost");
    assert_eq!(reward(&plain, 1.0), reward(&plain, 0.0), "the default reward ignores the heading");
    let cost = reward(&yawed, 0.0) - reward(&yawed, -std::f64::consts::FRAC_PI_2);
    assert!((cost - 0.05).abs() < 1e-3, "a quarter turn costs half the weight: {cost}");
    let wrapped = reward(&yawed, 0.1) - reward(&yawed, 0.1 + 2.0 * std::f64::consts::PI);
    assert!(wrapped.abs() < 1e-9, "the error is wrapped: {wrapped}");
}

#[test]
fn bad_options_are_refused_with_their_names() {
    let bad = TaskOptions { max_tilt_rad: 0.0, max_error_m: f64::NAN, dt: -1.0, ..TaskOptions::default() };
    let e = Task::new(Vehicle::paper(), Reference::hover(Vector3::zeros(), 0), bad).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("tick_hz") || msg.contains("dt"), "{msg}");
    let bad = TaskOptions {
        max_tilt_rad: 0.0,
        max_error_m: f64::NAN,
        randomize: Randomization { mass: 0.7, motor_time: -0.1, ..Randomization::default() },
        latency_ticks: 1000,
        yaw_weight: 0.2,
        ..TaskOptions::default()
    };
    let msg =
        Task::new(Vehicle::paper(), Reference::hover(Vector3::zeros(), 0), bad).unwrap_err().to_string();
    for field in [
        "max_tilt_rad",
        "max_error_m",
        "reference",
        "randomize.mass",
        "randomize.motor_time",
        "latency_ticks",
        "yaw_weight",
    ] {
        assert!(msg.contains(field), "{field} in {msg}");
    }
}

#[test]
fn each_episode_draws_its_vehicle_and_wind_and_the_same_seed_draws_the_same() {
    let r = Randomization { mass: 0.2, inertia: 0.3, thrust: 0.1, motor_time: 0.5 };
    let wind: WindConfig = toml::from_str("kind = \"dryden\"\nseverity = \"moderate\"").unwrap();
    let t = task(TaskOptions { randomize: r, wind, ..TaskOptions::default() }, 200);
    let nominal = Vehicle::paper();
    let fly = |seed| {
        let mut ep = t.episode(t.start(), seed);
        let v = ep.vehicle().expect("randomised").clone();
        for _ in 0..200 {
            t.step(&mut ep, &[0.0; 4]);
        }
        (v, ep.x)
    };
    let (a, xa) = fly(1);
    let (a2, xa2) = fly(1);
    let (b, xb) = fly(2);
    assert_eq!((a.mass_kg, xa), (a2.mass_kg, xa2), "the same seed, the same episode");
    assert!(a.mass_kg != b.mass_kg && xa != xb, "another seed, another vehicle and wind");
    for v in [&a, &b] {
        assert!((v.mass_kg / nominal.mass_kg - 1.0).abs() <= 0.2);
        for i in 0..3 {
            assert!((v.inertia[i] / nominal.inertia[i] - 1.0).abs() <= 0.3);
        }
        assert!((v.thrust_coeff / nominal.thrust_coeff - 1.0).abs() <= 0.1);
    }
    // The nominal scales: zero action is the nominal hover, which a heavier draw does not hold.
    assert_eq!(t.commands(&[0.0; 4]), [nominal.hover_speed(); 4]);
}

#[test]
fn a_latency_flies_the_action_that_many_ticks_later() {
    let t = task(TaskOptions { latency_ticks: 3, ..TaskOptions::default() }, 100);
    let (mut late, mut now) = (t.episode(t.start(), 0), t.episode(t.start(), 0));
    let t0 = task(TaskOptions::default(), 100);
    // Full throttle from the first tick: the late vehicle hovers three ticks, then climbs as the
    // other did from its first.
    for _ in 0..3 {
        t.step(&mut late, &[1.0; 4]);
    }
    assert!((late.x - t.start()).norm() < 1e-9, "still the hover state after 3 ticks");
    for _ in 0..5 {
        t.step(&mut late, &[1.0; 4]);
        t0.step(&mut now, &[1.0; 4]);
    }
    let (dz_late, dz_now) = (late.x[idx::POS + 2] - 1.5, now.x[idx::POS + 2] - 1.5);
    assert!((dz_late - dz_now).abs() < 1e-9, "{dz_late} against {dz_now}");
}

/// A linear policy of the altitude error and climb rate (every rotor alike; the first rotor also
/// of the x error, which tilts the vehicle), as a policy file.
fn altitude_policy(dt_s: f64) -> String {
    let mut row = vec!["0.0"; 16];
    row[2] = "-0.3";
    row[5] = "-0.2";
    let same = format!("[{}]", row.join(", "));
    row[0] = "0.02";
    let first = format!("[{}]", row.join(", "));
    format!(
        "format = \"quadpinn-policy\"\nversion = 1\nactivation = \"tanh\"\ndt_s = {dt_s}\nnormalize_obs = false\naction = \"rotor_speeds\"\n[[layer]]\nweight = [{first}, {same}, {same}, {same}]\nbias = [0.0, 0.0, 0.0, 0.0]\n"
    )
}

#[test]
fn the_flight_loop_flies_a_policy_as_the_environment_steps_it() {
    use flight::rl::policy::{Policy, PolicyController};
    use flight::trajectory::{Path, TrajectoryConfig};
    let path = Path::new(&TrajectoryConfig::Circle {
        radius_m: 1.0,
        altitude_m: 1.5,
        period_s: 4.0,
        laps: 1.0,
        ramp_s: 0.5,
    })
    .unwrap();
    let dt = 0.01;
    let steps = 150;
    let reference = Reference {
        position: (0..=steps).map(|k| path.at(k as f64 * dt).position).collect(),
        velocity: (0..=steps).map(|k| path.at(k as f64 * dt).velocity).collect(),
        yaw: (0..=steps).map(|k| path.at(k as f64 * dt).yaw).collect(),
    };
    let policy = Policy::from_toml(&altitude_policy(dt)).unwrap();
    let task = Task::new(Vehicle::paper(), reference, TaskOptions::default()).unwrap();
    let mut ep = task.episode(task.start(), 0);
    let mut o = [0f32; OBS_DIM];
    let mut env = Vec::new();
    for _ in 0..steps {
        task.observe(&ep, &mut o);
        let a = policy.act(&o);
        task.step(&mut ep, &a);
        env.push(ep.x);
    }
    // The flight loop at 200 Hz: the policy acts every other tick.
    let opts = quad_dynamics::SimOptions {
        tick_hz: 200.0,
        substep_s: 1e-3,
        duration_s: steps as f64 * dt,
        latency_s: 0.0,
    };
    let c = PolicyController::new(policy, &Vehicle::paper(), path.clone());
    let flight = flight::fly_controller_in(
        &c,
        &Vehicle::paper(),
        &path,
        &opts,
        &flight::conditions::Conditions::default(),
        0,
    )
    .unwrap();
    let flown = &flight.record.samples;
    // Sample k of the environment is the flight's state at t = (k + 1) dt: its tick 2 (k + 1).
    let worst =
        env.iter().enumerate().map(|(k, x)| (x - flown[2 * (k + 1)].state).amax()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "the environment and the flight loop differ by {worst} in a state");
    let moved = env.iter().map(|x| (x - env[0]).fixed_rows::<9>(0).amax()).fold(0.0, f64::max);
    assert!(moved > 1e-2, "the policy moved and tilted the vehicle: {moved}");
}

#[test]
fn with_sensors_the_policy_observes_the_ekf_as_the_flight_loop_does() {
    use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind, SensorProfile};
    use flight::rl::policy::{Policy, PolicyController};
    use flight::trajectory::{Path, TrajectoryConfig};
    let path = Path::new(&TrajectoryConfig::Hover { position_m: [0.0, 0.0, 1.5], duration_s: 2.0 }).unwrap();
    let (dt, steps, seed) = (0.01, 200, 7);
    let reference = Reference::hover(Vector3::new(0.0, 0.0, 1.5), steps);
    let policy = Policy::from_toml(&altitude_policy(dt)).unwrap();
    let opts = TaskOptions { sensors: Some(SensorProfile::Indoor), ..TaskOptions::default() };
    let task = Task::new(Vehicle::paper(), reference.clone(), opts).unwrap();
    let truth = Task::new(Vehicle::paper(), reference, TaskOptions::default()).unwrap();
    let mut ep = task.episode(task.start(), seed);
    let (mut o, mut o_true) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
    let (mut env, mut apart) = (Vec::new(), 0.0f32);
    for _ in 0..steps {
        task.observe(&ep, &mut o);
        let rotors = [0, 1, 2, 3].map(|i| ep.x[idx::ROTOR + i]);
        let (p, v, yaw) = task.reference_at(&ep);
        task.actuation().observe(&ep.x, &rotors, &p, &v, yaw, false, &mut o_true);
        apart = apart.max(o.iter().zip(&o_true).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max));
        let a = policy.act(&o);
        let s = task.step(&mut ep, &a);
        assert!(!s.terminated);
        env.push(ep.x);
    }
    let est = ep.estimate().expect("an estimate with sensors");
    let miss = (est.fixed_rows::<3>(idx::POS) - ep.x.fixed_rows::<3>(idx::POS)).norm();
    assert!(miss > 0.0 && miss < 0.01, "the indoor EKF within a centimetre of the truth: {miss} m");
    assert!(apart > 1e-4, "the observation is the estimate's, not the truth's: at most {apart} apart");
    assert!(truth.episode(truth.start(), seed).estimate().is_none());
    // The same seed, the same noise: the episode again, bit for bit.
    let mut again = task.episode(task.start(), seed);
    for x in &env {
        task.observe(&again, &mut o);
        task.step(&mut again, &policy.act(&o));
        assert_eq!(again.x, *x);
    }
    // The flight loop on the indoor EKF at the policy's tick, the same seed: the same flight.
    let sim =
        quad_dynamics::SimOptions { tick_hz: 1.0 / dt, substep_s: 1e-3, duration_s: 2.0, latency_s: 0.0 };
    let config = ConditionsConfig { estimator: EstimatorKind::Ekf, ..ConditionsConfig::default() };
    let conditions = Conditions::new(config, &sim, &Vehicle::paper()).unwrap();
    let c = PolicyController::new(policy, &Vehicle::paper(), path.clone());
    let flight = flight::fly_controller_in(&c, &Vehicle::paper(), &path, &sim, &conditions, seed).unwrap();
    let flown = &flight.record.samples;
    let worst = env.iter().enumerate().map(|(k, x)| (x - flown[k + 1].state).amax()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "the environment and the flight loop differ by {worst} in a state");
}

#[test]
fn a_bad_policy_file_names_its_fields() {
    use flight::rl::policy::Policy;
    let text = altitude_policy(0.01)
        .replace("version = 1", "version = 2")
        .replace("dt_s = 0.01", "dt_s = -1")
        .replace("bias = [0.0, 0.0, 0.0, 0.0]", "bias = [0.0, 0.0]");
    let msg = Policy::from_toml(&text).unwrap_err().to_string();
    for field in ["version", "dt_s", "layer[0].bias"] {
        assert!(msg.contains(field), "{field} in {msg}");
    }
    assert!(Policy::from_toml("format = 1").is_err());
}
