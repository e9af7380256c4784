//! The loop from logs to better flight on a small config: the identification recovers the nominal
//! vehicle from its own simulated logs, any thread count gives the same bytes, an interrupted
//! study resumes, and bad study files name their field.

mod common;

use common::{contents, scratch};

use experiments::learned::report::build_report;
use experiments::learned::{
    LEARNED_MPC_TOML, LearnedConfig, LearnedError, LearnedOptions, LearnedStudy, MpcModel, fit_models, load,
    run_study,
};
use quad_dynamics::params::{PAPER_VEHICLE_TOML, RawVehicle};
use quad_dynamics::{MotorModel, Vehicle};

/// Three short training flights, a hybrid of 8 units, one 6 s held-out circle flown by the PID
/// and the MPC on the nominal, identified and learned model, with the true state and with the
/// EKF (2 seeds).
fn tiny_toml(truth: &str) -> String {
    let head = &LEARNED_MPC_TOML[..LEARNED_MPC_TOML.find("[truth]").unwrap()];
    format!(
        r#"{head}
[truth]
{truth}

[train]
controller = "pid-realistic"
seed = 1
condition = {{ estimator = "ekf", sensors = "indoor" }}

[[train.trajectory]]
name = "circle"
path = {{ kind = "circle", radius_m = 1.0, altitude_m = 1.2, period_s = 4.0, laps = 1.0, ramp_s = 1.0 }}

[[train.trajectory]]
name = "eight"
path = {{ kind = "figure_eight", radius_m = 1.2, altitude_m = 1.5, period_s = 5.0, laps = 1.0, ramp_s = 1.0 }}

[[train.trajectory]]
name = "box"
path = {{ kind = "waypoints", points_m = [[0.0, 0.0, 1.0], [1.5, 0.0, 1.5], [1.5, 1.5, 1.0]], initial_hover_s = 0.5, leg_s = 1.5, pause_s = 0.2 }}

[learn]
hidden = [8]
max_epochs = 30
patience = 5
seed = 0
validation = ["box"]

[test]
seeds = 2
base_seed = 7
controllers = ["pid-realistic"]
mpc = ["mpc-start"]
models = ["nominal", "identified", "learned"]

[[test.condition]]
name = "true-state"

[[test.condition]]
name = "indoor-ekf"
estimator = "ekf"
sensors = "indoor"

[[test.trajectory]]
name = "circle"
path = {{ kind = "circle", radius_m = 1.5, altitude_m = 1.4, period_s = 5.0, laps = 0.5, ramp_s = 1.0 }}
"#
    )
}

fn paper() -> RawVehicle {
    toml::from_str(PAPER_VEHICLE_TOML).unwrap()
}

fn study(truth: &str) -> LearnedStudy {
    let cfg = LearnedConfig::from_toml(&tiny_toml(truth)).unwrap();
    LearnedStudy::new(cfg, &paper(), &|_| None).unwrap()
}

const TRUTH: &str = "mass_factor = 1.1\ncom_offset_m = [0.01, 0.0, 0.0]\nmotor_time_factor = 1.5";

#[test]
fn the_loop_identifies_the_nominal_vehicle_from_its_own_logs() {
    // No mismatch: the logs are the nominal vehicle's, so the identification should give it back.
    let s = study("");
    let out = scratch("learned", "nominal");
    let opts = LearnedOptions { jobs: 2, resume: false, out: out.clone() };
    let (models, _) = run_study(&s, &opts, &|_| {}).unwrap();
    let nominal = Vehicle::try_from(paper()).unwrap();
    let v = &models.vehicle;
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    println!(
        "identified: b {:.4e} (nominal {:.4e}), motor {:?}",
        v.thrust_coeff, nominal.thrust_coeff, v.motor
    );
    assert!(rel(v.thrust_coeff, nominal.thrust_coeff) < 0.02, "b {}", v.thrust_coeff);
    assert_eq!(v.speed_max, nominal.speed_max);
    // The paper's motor is second order with 15 ms: the scan's grid is 5 ms.
    match v.motor {
        MotorModel::SecondOrder { tau_s, zeta } => {
            assert!((0.01..=0.025).contains(&tau_s) && zeta == 1.0, "{tau_s}")
        }
        other => panic!("the motor is {other:?}"),
    }
    let gain = models.identified.rotational.gain;
    println!(
        "identified: Jxx {:.4e}, Jyy {:.4e} (nominal {:.4e})",
        1.0 / gain.x,
        1.0 / gain.y,
        nominal.inertia.x
    );
    for (g, j) in [(gain.x, nominal.inertia.x), (gain.y, nominal.inertia.y)] {
        assert!(rel(1.0 / g, j) < 0.05, "inertia {} against {j}", 1.0 / g);
    }
    // The vehicle file written is the one fitted.
    let written: RawVehicle =
        toml::from_str(&std::fs::read_to_string(out.join("models/identified.toml")).unwrap()).unwrap();
    assert_eq!(Vehicle::try_from(written).unwrap(), *v);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn any_thread_count_gives_the_same_bytes_and_a_study_resumes() {
    let s = study(TRUTH);
    let (a, b) = (scratch("learned", "jobs2"), scratch("learned", "jobs1"));
    let run = |dir: &std::path::Path, jobs, resume| {
        run_study(&s, &LearnedOptions { jobs, resume, out: dir.to_path_buf() }, &|_| {}).map(|r| r.1)
    };
    let units = s.units().len();
    // Two conditions: one flight without noise, two seeds with; four controllers.
    assert_eq!(units, (1 + 2) * 4);
    assert_eq!(run(&a, 2, false).unwrap(), units);
    assert_eq!(run(&b, 1, false).unwrap(), units);
    assert_eq!(contents(&a), contents(&b));
    // Again without --resume: refused, nothing lost; with it: nothing to fly.
    let err = run(&a, 2, false).unwrap_err();
    assert!(
        matches!(err, LearnedError::Study(experiments::robust::StudyError::WouldOverwrite { .. })),
        "{err}"
    );
    let before = contents(&a);
    assert_eq!(run(&a, 2, true).unwrap(), 0);
    assert_eq!(contents(&a), before);
    // An interrupted study: two records gone, flown again bit for bit.
    let flights: Vec<_> = std::fs::read_dir(a.join("flights")).unwrap().map(|e| e.unwrap().path()).collect();
    for f in &flights[..2] {
        std::fs::remove_file(f).unwrap();
    }
    assert_eq!(run(&a, 2, true).unwrap(), 2);
    assert_eq!(contents(&a), before);

    // The report has a row per controller and a ratio per model.
    let (cfg, records) = load(&a).unwrap();
    assert_eq!(&cfg, s.config());
    let rep = build_report(&s, &records);
    assert_eq!(rep.missing, 0);
    assert_eq!(rep.columns, ["circle / true-state", "circle / indoor-ekf"]);
    let md = rep.markdown();
    for row in ["| pid-realistic |", "| mpc-start [nominal] |", "| mpc-start [learned] |"] {
        assert!(md.contains(row), "{row} not in\n{md}");
    }
    let r = &rep.ratios[0];
    assert_eq!(r.vs_nominal[0].0, MpcModel::Nominal);
    assert!(r.vs_nominal[0].1 == 1.0 || r.vs_nominal[0].1.is_nan(), "{r:?}");
    for d in [a, b] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn the_models_are_the_same_bits_when_fitted_again() {
    // A resumed study fits its models again instead of storing them: the fit must be repeatable.
    let s = study(TRUTH);
    let out = scratch("learned", "refit");
    run_study(&s, &LearnedOptions { jobs: 2, resume: false, out: out.clone() }, &|_| {}).unwrap();
    let (a, b) = (fit_models(&s, &out).unwrap(), fit_models(&s, &out).unwrap());
    assert_eq!(a.vehicle_toml, b.vehicle_toml);
    assert_eq!(a.hybrid, b.hybrid);
    assert_eq!(a.summary, b.summary);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_study_files_name_the_field() {
    let check = |text: String, field: &str| {
        let err = match LearnedConfig::from_toml(&text) {
            Err(e) => e.to_string(),
            Ok(cfg) => LearnedStudy::new(cfg, &paper(), &|_| None).expect_err("refused").to_string(),
        };
        assert!(err.contains(field), "{field} not named in: {err}");
    };
    let base = tiny_toml(TRUTH);
    check(base.replace("seeds = 2", "seeds = 1"), "`test.seeds` = 1");
    check(base.replace("validation = [\"box\"]", "validation = [\"nowhere\"]"), "learn.validation");
    check(
        base.replace("name = \"true-state\"", "name = \"true-state\"\nmismatch = { mass_factor = 1.2 }"),
        "mismatch",
    );
    check(base.replace("mpc = [\"mpc-start\"]", "mpc = [\"pid-realistic\"]"), "test.mpc");
    check(
        base.replace("models = [\"nominal\", \"identified\", \"learned\"]", "models = [\"oracle\"]"),
        "oracle",
    );
    check(base.replace("mass_factor = 1.1", "mass_factor = 9.0"), "mass_factor");
    check(base.replace("controller = \"pid-realistic\"", "controller = \"nope\""), "nope");
    let mut plus = paper();
    plus.rotors.layout = quad_dynamics::params::Layout::Plus;
    let err = LearnedStudy::new(LearnedConfig::from_toml(&base).unwrap(), &plus, &|_| None).unwrap_err();
    assert!(err.to_string().contains("rotors.layout"), "{err}");
}
