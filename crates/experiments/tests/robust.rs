//! The robustness study and the flight conditions on small configs: any thread count gives the same
//! bytes, an interrupted study resumes, crashes are outcomes, bad conditions name their field, and
//! the estimator, the wind and the mismatch really act on the flight.

mod common;

use common::contents;
use std::path::{Path, PathBuf};

use experiments::robust::report;
use experiments::robust::{
    ControllerId, FlightOutcome, ROBUST_TOML, RobustConfig, RobustOptions, Study, StudyError, StudyEvent,
    load, run_study,
};
use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind};
use flight::config::ExperimentConfig;
use flight::trajectory::Path as RefPath;
use flight::{CrashReason, Perturbation, fly, fly_in};
use quad_dynamics::Vehicle;

const PID: &str = include_str!("../../../configs/controllers/pid-reference.toml");

/// The default study's trajectory made short (14 s), a tiny PINN, 2 seeds, four conditions and a
/// two-point mass sweep.
fn tiny_toml() -> String {
    let head = &ROBUST_TOML[..ROBUST_TOML.find("[study]").unwrap()];
    let head = head
        .replace("initial_hover_s = 2.0", "initial_hover_s = 0.5")
        .replace("leg_s = 3.64", "leg_s = 2.5")
        .replace("pause_s = 1.0", "pause_s = 0.2")
        .replace("epochs = 10000", "epochs = 30")
        .replace("points = 256", "points = 16")
        .replace("hidden = [128, 128, 128, 128, 128, 128]", "hidden = [8, 8]")
        .replace(
            r#"controllers = ["pid-tuned", "fopid-tuned", "pidff-tuned", "se3-tuned", "lqr-tuned", "pid-realistic", "pidff-realistic", "se3-realistic", "lqr-realistic", "mpc-start", "mpc-realistic", "mpc-offset-free"]"#,
            r#"controllers = ["pid-reference", "pidff-reference"]"#,
        )
        .replace(r#"pinn_cascade = "pid-tuned""#, r#"pinn_cascade = "pid-reference""#);
    head + r#"
[study]
seeds = 2
base_seed = 7
pinn_cascades = ["pid-reference", "pid-tuned"]

[[condition]]
name = "ideal"

[[condition]]
name = "indoor-ekf"
estimator = "ekf"

[[condition]]
name = "outdoor-light"
estimator = "ekf"
sensors = "outdoor"
wind = { kind = "dryden", severity = "light" }

[[condition]]
name = "late"
mismatch = { latency_s = 0.05, motor_time_factor = 4.0 }

[[sweep]]
name = "mass"
base = "ideal"
parameter = "mass_factor"
values = [0.8, 1.2]
"#
}

fn tiny() -> Study {
    Study::new(RobustConfig::from_toml(&tiny_toml()).unwrap(), &Vehicle::paper(), &|_| None).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("robust", name)
}

fn opts(out: &Path, jobs: usize, resume: bool) -> RobustOptions {
    RobustOptions { jobs, resume, out: out.to_path_buf() }
}

#[test]
fn a_study_is_the_same_for_any_thread_count_and_resumes_after_a_kill() {
    let study = tiny();
    // 4 conditions + 2 sweep points, 2 baselines + 1 PINN in 2 cascades, 2 seeds.
    assert_eq!(study.units().len(), 6 * 4 * 2);
    let (a, b) = (scratch("j1"), scratch("j2"));
    assert_eq!(run_study(&study, &opts(&a, 1, false), &|_| {}).unwrap(), 48);
    assert_eq!(run_study(&study, &opts(&b, 2, false), &|_| {}).unwrap(), 48);
    let (ca, cb) = (contents(&a), contents(&b));
    assert_eq!(ca, cb, "--jobs 1 and --jobs 2 differ");
    // Flight records hold no wall time: byte-identical as written.
    for f in std::fs::read_dir(a.join("flights")).unwrap() {
        let f = f.unwrap().path();
        let other = b.join("flights").join(f.file_name().unwrap());
        assert_eq!(std::fs::read(&f).unwrap(), std::fs::read(other).unwrap());
    }

    // Without --resume a finished directory is refused; with it, nothing is recomputed.
    let err = run_study(&study, &opts(&a, 2, false), &|_| {}).unwrap_err();
    assert!(matches!(err, StudyError::WouldOverwrite { count: 48, .. }), "{err}");
    assert_eq!(run_study(&study, &opts(&a, 2, true), &|_| {}).unwrap(), 0);

    // A "killed" study: records deleted and a temporary left behind; --resume flies exactly the
    // missing ones and ends byte-identical.
    let flights: Vec<PathBuf> =
        std::fs::read_dir(a.join("flights")).unwrap().map(|e| e.unwrap().path()).step_by(5).collect();
    for f in &flights {
        std::fs::remove_file(f).unwrap();
    }
    std::fs::write(a.join("flights").join(".x.json.1.0.tmp"), "{").unwrap();
    assert_eq!(run_study(&study, &opts(&a, 2, true), &|_| {}).unwrap(), flights.len());
    std::fs::remove_file(a.join("flights").join(".x.json.1.0.tmp")).unwrap();
    assert_eq!(contents(&a), cb);

    // A record cut short on disk (and the PINN's): refused by name, set aside, and only its
    // units computed again, to the same bytes.
    let cut = &flights[0];
    let whole = std::fs::read(cut).unwrap();
    std::fs::write(cut, &whole[..whole.len() / 2]).unwrap();
    let pinn = std::fs::read_dir(a.join("pinns")).unwrap().next().unwrap().unwrap().path();
    std::fs::write(&pinn, "{\"optimizer\": 7").unwrap();
    let events = std::sync::Mutex::new(Vec::new());
    let flown = run_study(&study, &opts(&a, 2, true), &|e| {
        if let StudyEvent::SetAside { file, .. } = e {
            events.lock().unwrap().push(file);
        }
    })
    .unwrap();
    assert_eq!(flown, 1);
    let mut set_aside = events.into_inner().unwrap();
    set_aside.sort();
    let aside = |p: &PathBuf| PathBuf::from(format!("{}.corrupt", p.display()));
    let mut expected = vec![aside(cut), aside(&pinn)];
    expected.sort();
    assert_eq!(set_aside, expected);
    assert_eq!(std::fs::read(cut).unwrap(), whole);
    for f in &expected {
        std::fs::remove_file(f).unwrap();
    }
    assert_eq!(contents(&a), cb);
    // Without --resume the same cut record is an error that names it.
    std::fs::write(cut, &whole[..10]).unwrap();
    let e = run_study(&study, &opts(&a, 1, false), &|_| {}).unwrap_err();
    assert!(e.to_string().contains(&cut.display().to_string()), "{e}");
    std::fs::write(cut, &whole).unwrap();

    // Another study into the same directory is refused.
    let other = Study::new(
        RobustConfig::from_toml(&tiny_toml().replace("base_seed = 7", "base_seed = 8")).unwrap(),
        &Vehicle::paper(),
        &|_| None,
    )
    .unwrap();
    assert!(matches!(run_study(&other, &opts(&a, 1, true), &|_| {}), Err(StudyError::DifferentStudy { .. })));

    // The records: 50 ms of latency crashes every controller, as an outcome; the baselines fly
    // on the true state (on the estimate, these fast 1 s legs can tip PID+FF over).
    let (cfg, pinns, recs) = load(&a).unwrap();
    assert_eq!(recs.len(), 48);
    assert_eq!(pinns.len(), 1);
    for r in &recs {
        if r.condition == "late" {
            assert_eq!(r.outcome, FlightOutcome::Crashed, "{}", r.id);
        } else if matches!(r.controller, ControllerId::Baseline(_)) && r.estimation.is_none() {
            assert_eq!(r.outcome, FlightOutcome::Ok, "{}: {:?}", r.id, r.crash);
        }
        assert_eq!(
            r.estimation.is_some(),
            r.condition.contains("ekf") || r.condition.contains("outdoor"),
            "{}",
            r.id
        );
    }
    // The report: one cell per condition and controller, crashes counted and not averaged, the
    // sweep figure drawn.
    let names: Vec<String> = study.conditions().iter().map(|c| c.name.clone()).collect();
    let rep = report::build(&names, &study.controllers(), cfg.study.seeds, &pinns, &recs);
    assert_eq!(rep.cells.len(), 6 * 4);
    assert_eq!(rep.missing, 0);
    let late: Vec<_> = rep.cells.iter().filter(|c| c.condition == "late").collect();
    assert!(late.iter().all(|c| c.crashed == 2 && c.position_mae_m.n == 0));
    let ideal_pid =
        rep.cells.iter().find(|c| c.condition == "ideal" && c.controller == "pid-reference").unwrap();
    assert_eq!(ideal_pid.position_vs_reference, Some(1.0));
    assert!(ideal_pid.position_mae_m.ci95 == 0.0, "the ideal world is deterministic: no spread over seeds");
    let ekf_pid =
        rep.cells.iter().find(|c| c.condition == "indoor-ekf" && c.controller == "pid-reference").unwrap();
    assert!(ekf_pid.position_mae_m.ci95 > 0.0 && ekf_pid.estimate_position_rms_m.is_some());
    let md = rep.markdown();
    assert!(md.contains("| late | pid-reference | 2/2 |"), "{md}");
    let sw = &report::sweeps(&study)[0];
    let svg = rep.sweep_figure(&sw.name, sw.label, &sw.points).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("pid-reference"));
    for d in [a, b] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn bad_studies_and_conditions_name_the_field_and_range() {
    let bad = |from: &str, to: &str| {
        let text = tiny_toml().replace(from, to);
        match RobustConfig::from_toml(&text) {
            Err(e) => e.to_string(),
            Ok(cfg) => {
                Study::new(cfg, &Vehicle::paper(), &|_| None).map(|_| ()).expect_err("invalid").to_string()
            }
        }
    };
    let e = bad("mismatch = { latency_s = 0.05, motor_time_factor = 4.0 }", "mismatch = { latency_s = 0.5 }");
    assert!(e.contains("conditions.mismatch.latency_s") && e.contains("[0, 0.05]"), "{e}");
    let e = bad("values = [0.8, 1.2]", "values = [0.8, 3.0]");
    assert!(e.contains("mass_factor") && e.contains("[0.5, 2]"), "{e}");
    let e = bad("seeds = 2", "seeds = 1");
    assert!(e.contains("study.seeds") && e.contains("2 to"), "{e}");
    let e = bad(r#"base = "ideal""#, r#"base = "nowhere""#);
    assert!(e.contains("sweep[0].base") && e.contains("ideal, indoor-ekf"), "{e}");
    let e = bad(r#"estimator = "ekf""#, r#"estimatr = "ekf""#);
    assert!(e.contains("estimatr"), "{e}");
    let e = bad(r#"severity = "light""#, r#"severity = "light", wind_speed_6m_m_s = 3.0"#);
    assert!(e.contains("wind.severity"), "{e}");
    let e = bad(r#"name = "late""#, r#"name = "ideal""#);
    assert!(e.contains("condition.name") && e.contains("used once"), "{e}");
}

fn star() -> (Vehicle, RefPath, quad_dynamics::SimOptions, control_pid::Cascade) {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = RefPath::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let pid = control_pid::Cascade::from_toml(PID, &vehicle, 1.0 / opts.tick_hz).unwrap();
    (vehicle, path, opts, pid)
}

fn conditions(text: &str, vehicle: &Vehicle, opts: &quad_dynamics::SimOptions) -> Conditions {
    let cfg: ConditionsConfig = toml::from_str(text).unwrap();
    Conditions::new(cfg, opts, vehicle).unwrap()
}

#[test]
fn conditions_act_on_the_flight_and_the_ideal_ones_change_nothing() {
    let (vehicle, path, opts, pid) = star();
    let ideal = fly(&pid, &vehicle, &path, &opts, Perturbation::default()).unwrap();
    // Explicitly written ideal conditions, any seed: the same flight to the bit.
    let written = conditions(
        "estimator = \"truth\"\n[wind]\nkind = \"none\"\n[mismatch]\nmass_factor = 1.0\nlatency_s = 0.0\n",
        &vehicle,
        &opts,
    );
    let again = fly_in(&pid, &vehicle, &path, &opts, &written, 99).unwrap();
    assert_eq!(again.record, ideal.record);
    assert!(ideal.estimation.is_none() && ideal.crash.is_none());

    // The EKF in the loop: seeded (same seed, same flight; another seed, another), the
    // controller flies on an estimate a few millimetres off, and the truth-based errors grow.
    let ekf = conditions("estimator = \"ekf\"\nsensors = \"indoor\"\n", &vehicle, &opts);
    let (a, b, c) = (
        fly_in(&pid, &vehicle, &path, &opts, &ekf, 1).unwrap(),
        fly_in(&pid, &vehicle, &path, &opts, &ekf, 1).unwrap(),
        fly_in(&pid, &vehicle, &path, &opts, &ekf, 2).unwrap(),
    );
    assert_eq!(a.record, b.record);
    assert_ne!(a.record, c.record);
    let est = a.estimation.unwrap();
    assert!(est.position_rms_m > 1e-4 && est.position_rms_m < 0.05, "{est:?}");
    assert!(a.metrics.position_mae() > ideal.metrics.position_mae());

    // Heavier than the controller thinks: more rotor energy. Slow motors plus 50 ms of latency:
    // a crash, reported as such.
    let heavy = conditions("[mismatch]\nmass_factor = 1.2\n", &vehicle, &opts);
    let h = fly_in(&pid, &vehicle, &path, &opts, &heavy, 0).unwrap();
    assert!(h.metrics.rotors.energy_j > 1.15 * ideal.metrics.rotors.energy_j, "{:?}", h.metrics.rotors);
    let late = conditions("[mismatch]\nlatency_s = 0.05\nmotor_time_factor = 4.0\n", &vehicle, &opts);
    match fly_in(&pid, &vehicle, &path, &opts, &late, 0) {
        Ok(f) => assert!(f.crash.is_some_and(|c| c.reason != CrashReason::NonFinite), "{:?}", f.crash),
        Err(e) => assert!(e.to_string().contains("non-finite"), "{e}"),
    }

    // Turbulence is drawn from the flight's seed.
    let gusty = conditions("[wind]\nkind = \"dryden\"\nseverity = \"light\"\n", &vehicle, &opts);
    let (g1, g2) = (
        fly_in(&pid, &vehicle, &path, &opts, &gusty, 1).unwrap(),
        fly_in(&pid, &vehicle, &path, &opts, &gusty, 2).unwrap(),
    );
    assert_ne!(g1.record, g2.record);
    assert!(g1.metrics.position_mae() > ideal.metrics.position_mae());
}

#[test]
fn the_realistic_world_of_the_star_config_is_valid() {
    let cfg = ExperimentConfig::star();
    assert_eq!(cfg.conditions.estimator, EstimatorKind::Ekf);
    assert!(!cfg.conditions.is_ideal());
    Conditions::new(cfg.conditions.clone(), &cfg.sim.options(), &Vehicle::paper()).unwrap();
    Study::new(RobustConfig::default_study(), &Vehicle::paper(), &|_| None).unwrap();
}

#[test]
fn the_estimate_on_the_star_stays_within_the_stated_bounds() {
    // docs/robustness.md states these bounds; the study measured (20 seeds) an estimate position
    // RMS of about 0.155 cm indoors and 12.6 cm outdoors for the controllers that did not crash;
    // outdoors the attitude error is the tilt error left by 10 Hz GNSS aiding plus the compass heading.
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = RefPath::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let text = flight::controllers::bundled_controller("pid-realistic").unwrap();
    let pid = control_pid::Cascade::from_toml(text, &vehicle, 1.0 / opts.tick_hz).unwrap();
    for (world, pos_rms, att_rms) in [("indoor", 0.01, 5e-3), ("outdoor", 0.3, 0.04)] {
        let c = conditions(&format!("estimator = \"ekf\"\nsensors = \"{world}\"\n"), &vehicle, &opts);
        for seed in [1, 2] {
            let f = fly_in(&pid, &vehicle, &path, &opts, &c, seed).unwrap();
            assert!(f.crash.is_none(), "{world} seed {seed}: {:?}", f.crash);
            let e = f.estimation.unwrap();
            println!("{world} seed {seed}: {e:?}");
            assert!(e.position_rms_m < pos_rms && e.attitude_rms_rad < att_rms, "{world} seed {seed}: {e:?}");
            // Motion capture at 100 Hz over 25.2 s, or GNSS 10 Hz + baro 50 Hz + compass 50 Hz.
            let fixes = if world == "indoor" { 2521 } else { 253 + 1261 + 1261 };
            assert_eq!((e.fixes_applied, e.fixes_refused), (fixes, 0), "{world} seed {seed}");
        }
    }
}
