//! End-to-end checks of the `quadpinn` program: good runs write what they promise, bad input gives
//! a readable error that names the file, the line or field and the allowed range.

use std::path::PathBuf;
use std::process::{Command, Output};

fn quadpinn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_quadpinn")).args(args).output().expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quadpinn-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const VEHICLE: &str = include_str!("../configs/vehicles/paper.toml");

#[test]
fn simulate_writes_one_row_per_tick() {
    let dir = scratch("ok");
    let out = dir.join("traj.csv");
    let o = quadpinn(&["simulate", "--duration", "6", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,y,z,roll,pitch,yaw,vx,vy,vz,p,q,r"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|c| c.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 1201);
    assert_eq!(rows[0], vec![0.0; 13]);
    assert_eq!(rows[1200][0], 6.0);
    // The demo file climbs, rolls and yaws: the vehicle must have moved.
    assert!(rows[1200][3] > 0.5 && rows[1200][6].abs() > 0.1, "{:?}", rows[1200]);
}

#[test]
fn integrators_agree_on_the_demo() {
    let dir = scratch("integrators");
    let mut finals = Vec::new();
    for integ in ["rk4", "dopri5"] {
        let out = dir.join(format!("{integ}.csv"));
        let o =
            quadpinn(&["simulate", "--integrator", integ, "--duration", "3", "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = std::fs::read_to_string(&out).unwrap();
        let last: Vec<f64> = text.lines().last().unwrap().split(',').map(|c| c.parse().unwrap()).collect();
        finals.push(last);
    }
    for (c, (a, b)) in finals[0].iter().zip(&finals[1]).enumerate().skip(1) {
        assert!((a - b).abs() < 1e-7, "column {c}: {a} vs {b}");
    }
}

fn expect_error(args: &[&str], needles: &[&str]) {
    let o = quadpinn(args);
    let e = stderr(&o);
    assert!(!o.status.success(), "expected failure for {args:?}");
    assert!(!e.contains("panicked"), "{e}");
    for n in needles {
        assert!(e.contains(n), "missing `{n}` in:\n{e}");
    }
}

#[test]
fn bad_vehicle_files_are_named() {
    let dir = scratch("vehicle");
    let cases: [(&str, String, &[&str]); 5] = [
        ("neg-mass", VEHICLE.replace("mass_kg = 1.2", "mass_kg = -1.2"), &["mass_kg", "> 0"]),
        ("nan-mass", VEHICLE.replace("mass_kg = 1.2", "mass_kg = nan"), &["mass_kg", "NaN"]),
        (
            "inertia",
            VEHICLE.replace("[0.0123, 0.0123, 0.0224]", "[0.0123, -0.1, 0.0224]"),
            &["inertia_kg_m2[1]", "> 0"],
        ),
        (
            "limits",
            VEHICLE.replace("speed_min_rad_s = 75.0", "speed_min_rad_s = 925.0"),
            &["speed_min_rad_s", "< rotors.speed_max_rad_s"],
        ),
        (
            "unknown",
            VEHICLE.replace("gyroscopic = true", "gyroscopic = true\nspin = 1"),
            &["unknown field", "spin"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let mut n = needles.to_vec();
        let p = path.to_str().unwrap().to_string();
        n.push(&p);
        expect_error(&["simulate", "--vehicle", &p, "--out", dir.join("t.csv").to_str().unwrap()], &n);
    }
    let path = dir.join("type.toml");
    std::fs::write(&path, VEHICLE.replace("mass_kg = 1.2", "mass_kg = \"1.2\"")).unwrap();
    expect_error(&["simulate", "--vehicle", path.to_str().unwrap()], &["mass_kg", "line 5"]);
}

#[test]
fn bad_rotor_files_name_the_line() {
    let dir = scratch("csv");
    let cases: [(&str, &str, &[&str]); 4] = [
        ("missing", "t_start,w1,w2,w3\n0,500,500,500\n", &["line 1", "missing column `w4`"]),
        (
            "nonnum",
            "t_start,w1,w2,w3,w4\n0,500,500,500,500\n1,500,abc,500,500\n",
            &["line 3", "`w2`", "not a number"],
        ),
        (
            "decreasing",
            "t_start,w1,w2,w3,w4\n0,500,500,500,500\n2,500,500,500,500\n1,500,500,500,500\n",
            &["line 4", "does not increase"],
        ),
        ("negative", "t_start,w1,w2,w3,w4\n0,500,500,-3,500\n", &["line 2", "w3", ">= 0"]),
    ];
    for (name, text, needles) in cases {
        let path = dir.join(format!("{name}.csv"));
        std::fs::write(&path, text).unwrap();
        let p = path.to_str().unwrap().to_string();
        let mut n = needles.to_vec();
        n.push(&p);
        expect_error(&["simulate", "--rotor-speeds", &p, "--out", dir.join("t.csv").to_str().unwrap()], &n);
    }
}

#[test]
fn bad_options_are_named() {
    expect_error(&["simulate", "--substep-s", "0.01"], &["substep_s", "tick period"]);
    expect_error(&["simulate", "--duration=-1"], &["duration_s", "> 0"]);
}

const TINY_RUN: &str = r#"
[trajectory]
kind = "star"
radius_m = 2.0
altitude_m = 1.5
vertices = 5
step = 2
start_angle_deg = 90.0
initial_hover_s = 2.0
leg_s = 3.64
pause_s = 1.0

[sim]
tick_hz = 200.0
substep_s = 0.001

[run]
controllers = ["pid-tuned", "pidff-tuned"]
optimizers = ["adam", "glfgd"]
epochs = 60
points = 24
hidden = [12, 12]
sweep_lr = [1e-6, 1e-4]
sweep_per_decade = 1
sweep_epochs = 10
lbfgs_iters = 20

[conditions]
name = "indoor-ekf-light"
estimator = "ekf"
sensors = "indoor"
wind = { kind = "dryden", severity = "light" }
"#;

#[test]
fn run_writes_tables_config_and_trajectories() {
    let dir = scratch("run");
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, TINY_RUN).unwrap();
    let out = dir.join("results");
    let o = quadpinn(&["run", cfg.to_str().unwrap(), "--out-dir", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    for model in ["PID (pid-tuned)", "PID+FF (pidff-tuned)", "PINN (Adam + L-BFGS)", "PINN (GLFGD + L-BFGS)"]
    {
        assert!(table.contains(model), "{model} missing from:\n{table}");
        // Every controller flies in the ideal world and in the realistic conditions.
        for world in ["ideal", "indoor-ekf-light"] {
            assert!(
                table.contains(&format!("| {model} | {world} |")),
                "{model} in {world} missing:\n{table}"
            );
        }
    }
    assert!(table.contains("### Rotors and estimate"), "{table}");
    // The two trainings go side by side; without a terminal each logs plain lines (60 epochs,
    // then 20 L-BFGS iterations).
    for line in ["Adam: epoch 80/80, loss", "GLFGD: epoch 80/80, loss"] {
        assert!(stderr(&o).contains(line), "{line} missing from:\n{}", stderr(&o));
    }
    let run = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
    for f in [
        "summary.md",
        "metrics.csv",
        "metrics.json",
        "config.toml",
        "trajectories/pid__pid-tuned.csv",
        "fig4_path.svg",
        "fig5_states.svg",
        "fig6_errors.svg",
        "fig4_path-indoor-ekf-light.svg",
        "fig6_errors-indoor-ekf-light.svg",
        "summary.svg",
        "index.html",
    ] {
        assert!(run.join(f).is_file(), "{f} missing in {}", run.display());
    }
    // The report page: every figure inline, the tables, the provenance; no file of elsewhere.
    let page = std::fs::read_to_string(run.join("index.html")).unwrap();
    assert_eq!(page.matches("<figure").count(), 6, "summary, 2 x (path, errors), states");
    assert_eq!(page.matches("<svg").count(), 6);
    assert!(page.contains("<td>PID (pid-tuned)</td>") && page.contains("git revision"));
    assert!(!page.contains("src=\"http") && !page.contains("href=\"http"), "the page needs no network");
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(csv.lines().filter(|l| l.contains("PID (pid-tuned)")).count() == 12, "{csv}");
    // One thread gives the same numbers as two (the trainings in turn instead of side by side).
    let out1 = dir.join("results-1");
    let one = Command::new(env!("CARGO_BIN_EXE_quadpinn"))
        .args(["run", cfg.to_str().unwrap(), "--out-dir", out1.to_str().unwrap()])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(one.status.success(), "{}", stderr(&one));
    let run1 = std::fs::read_dir(&out1).unwrap().next().unwrap().unwrap().path();
    assert_eq!(std::fs::read_to_string(run1.join("metrics.csv")).unwrap(), csv, "1 thread and 2 differ");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(meta["seed"], 0);
    assert!(meta["git_revision"].is_string());
    // The resolved config reads back as the same experiment.
    let back = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(back.contains("epochs = 60") && back.contains("glfgd"), "{back}");

    // The saved network (f64 after L-BFGS) flies again without training, to the same metrics (the
    // fly table prints 5 significant digits; the run's JSON has every bit).
    let weights = run.join("weights/pinn__adam___l-bfgs.txt");
    let f =
        quadpinn(&["fly", "--config", cfg.to_str().unwrap(), "--pinn-weights", weights.to_str().unwrap()]);
    assert!(f.status.success(), "{}", stderr(&f));
    assert!(stderr(&f).contains("PINN controller around"), "{}", stderr(&f));
    let row = meta["rows"].as_array().unwrap().iter().find(|r| r["model"] == "PINN (Adam + L-BFGS)").unwrap();
    assert_eq!(row["condition"], "ideal");
    let mae_x = row["metrics"]["axes"][0]["mae"].as_f64().unwrap();
    let table = String::from_utf8_lossy(&f.stdout);
    assert!(table.contains(&format!("| x | {mae_x:.4e} |")), "{mae_x:.4e} not in\n{table}");
    // A weights file of another architecture is refused with the field named.
    let bad = dir.join("bad.txt");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&weights).unwrap().replacen("precision f64", "precision f16", 1),
    )
    .unwrap();
    let f = quadpinn(&["fly", "--config", cfg.to_str().unwrap(), "--pinn-weights", bad.to_str().unwrap()]);
    assert!(!f.status.success() && stderr(&f).contains("precision"), "{}", stderr(&f));
}

#[test]
fn run_rejects_bad_configs_before_any_work() {
    let dir = scratch("run-bad");
    let cases: [(&str, &str, &[&str]); 7] = [
        // Inputs that used to abort (8 TB allocation) or run for days: refused before any work.
        ("tick_hz = 200.0", "tick_hz = 1e12", &["tick_hz", "1e5"]),
        ("substep_s = 0.001", "substep_s = 1e-12", &["substep_s", "1e9 plant substeps"]),
        ("optimizers = [\"adam\", \"glfgd\"]", "optimizers = [\"lbfgs\"]", &["lbfgs", "adam", "glfgd"]),
        ("epochs = 60", "epochs = 0", &["run.epochs", "1 to 10000000"]),
        ("points = 24", "points = 100000000", &["run.points", "2 to 1048576"]),
        ("vertices = 5", "vertices = 1000000000000", &["trajectory.vertices", "2 to 100000"]),
        (
            "controllers = [\"pid-tuned\", \"pidff-tuned\"]",
            "controllers = [\"nope\"]",
            &["controller `nope`", "pid-tuned"],
        ),
    ];
    for (i, (from, to, needles)) in cases.iter().enumerate() {
        let cfg = dir.join(format!("bad{i}.toml"));
        std::fs::write(&cfg, TINY_RUN.replace(from, to)).unwrap();
        expect_error(&["run", cfg.to_str().unwrap(), "--out-dir", dir.join("r").to_str().unwrap()], needles);
        assert!(!dir.join("r").exists(), "nothing written for a bad config");
    }
}

#[test]
fn fly_options_choose_the_conditions_and_bad_ones_name_the_field() {
    let table = |o: &Output| String::from_utf8_lossy(&o.stdout).into_owned();
    let ideal = quadpinn(&["fly", "--controller", "configs/controllers/pid-realistic.toml"]);
    assert!(ideal.status.success(), "{}", stderr(&ideal));
    let ekf = |seed: &str| {
        quadpinn(&[
            "fly",
            "--controller",
            "configs/controllers/pid-realistic.toml",
            "--estimator",
            "ekf",
            "--turbulence",
            "light",
            "--seed",
            seed,
        ])
    };
    let (a, b, c) = (ekf("3"), ekf("3"), ekf("4"));
    assert!(a.status.success(), "{}", stderr(&a));
    assert_ne!(table(&a), table(&ideal), "the conditions change the flight");
    assert_eq!(table(&a), table(&b), "same seed, same flight");
    assert_ne!(table(&a), table(&c), "another seed, another flight");
    expect_error(&["fly", "--mass-factor", "3"], &["conditions.mismatch.mass_factor", "[0.5, 2]"]);
    expect_error(&["fly", "--latency-s", "0.2"], &["conditions.mismatch.latency_s", "[0, 0.05]"]);
    expect_error(
        &[
            "fly",
            "--controller",
            "configs/controllers/lqr-tuned.toml",
            "--mpc-model",
            "configs/vehicles/paper.toml",
        ],
        &["--mpc-model", "`lqr` controller, not `mpc`"],
    );
}

/// A study small enough for CI: the default study's file with a 14 s star, a tiny PINN, 2 seeds.
fn tiny_study(dir: &std::path::Path) -> PathBuf {
    let text = include_str!("../configs/robust.toml");
    let head = &text[..text.find("# The first condition").unwrap()]
        .replace("initial_hover_s = 2.0", "initial_hover_s = 0.5")
        .replace("leg_s = 3.64", "leg_s = 2.5")
        .replace("pause_s = 1.0", "pause_s = 0.2")
        .replace("epochs = 10000", "epochs = 20")
        .replace("points = 256", "points = 16")
        .replace("hidden = [128, 128, 128, 128, 128, 128]", "hidden = [8, 8]")
        .replace("seeds = 20", "seeds = 2");
    let file = dir.join("study.toml");
    let conditions = r#"
[[condition]]
name = "ideal"

[[condition]]
name = "indoor-ekf"
estimator = "ekf"

[[sweep]]
name = "mass"
base = "ideal"
parameter = "mass_factor"
values = [0.9, 1.1]
"#;
    std::fs::write(&file, format!("{head}{conditions}")).unwrap();
    file
}

#[test]
fn robust_runs_a_study_resumes_it_and_writes_its_report() {
    let dir = scratch("robust");
    let study = tiny_study(&dir);
    let out = dir.join("out");
    let args = |extra: &[&str]| {
        let mut a = vec!["robust", study.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "2"];
        a.extend_from_slice(extra);
        quadpinn(&a)
    };
    let o = args(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // 4 conditions x (12 baselines, the three MPC files among them, + 1 PINN in 2 cascades) x 2 seeds.
    assert_eq!(std::fs::read_dir(out.join("flights")).unwrap().count(), 4 * 14 * 2);
    let md = std::fs::read_to_string(out.join("report/robustness.md")).unwrap();
    for needle in [
        "| ideal | pid-tuned |",
        "| indoor-ekf | pid-realistic |",
        "| indoor-ekf | mpc-realistic |",
        "PINN (Adam) in pid-realistic",
        "mass=1.1",
    ] {
        assert!(md.contains(needle), "`{needle}` missing:\n{md}");
    }
    assert!(out.join("report/sweep_mass.svg").is_file() && out.join("report/robustness.csv").is_file());
    // The page: the summary figure first, the sweep, the tables.
    let page = std::fs::read_to_string(out.join("report/index.html")).unwrap();
    assert!(out.join("report/summary.svg").is_file());
    assert_eq!(page.matches("<figure").count(), 2, "the summary and the mass sweep");
    assert!(page.find("summary.svg") < page.find("sweep_mass.svg"));
    // A finished directory is not overwritten; --resume flies nothing and keeps the report.
    let again = args(&[]);
    assert!(!again.status.success() && stderr(&again).contains("--resume"), "{}", stderr(&again));
    let resumed = args(&["--resume"]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert!(stderr(&resumed).contains("flew 0 flights"), "{}", stderr(&resumed));
    assert_eq!(std::fs::read_to_string(out.join("report/robustness.md")).unwrap(), md);
    // Bad studies are refused before any work, naming the field.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&study).unwrap().replace("values = [0.9, 1.1]", "values = [0.9, 9.0]"),
    )
    .unwrap();
    expect_error(
        &["robust", bad.to_str().unwrap(), "--out", dir.join("x").to_str().unwrap()],
        &["mass_factor", "[0.5, 2]"],
    );
    assert!(!dir.join("x").exists());
}

const SLICE: &str = "crates/flightlog/tests/data/nanobench_B2_circle_medium_rep1_lines176-745.csv";

#[test]
fn identify_writes_a_vehicle_file_that_the_other_commands_fly() {
    let dir = scratch("identify");
    let out = dir.join("cf.toml");
    let log = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(SLICE);
    let o = quadpinn(&[
        "identify",
        log.to_str().unwrap(),
        "--test",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        dir.join("scores.json").to_str().unwrap(),
        "--svg",
        dir.join("figs").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(printed.contains("d_h") && printed.contains("95 % intervals"), "{printed}");
    assert!(printed.contains("identified") && printed.contains("constant velocity"), "{printed}");
    // The protocol's table, and its JSON with the issue's names and horizons.
    assert!(printed.contains("| naive | 50 |") && printed.contains("| output-error | 50 |"), "{printed}");
    let scores: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("scores.json")).unwrap()).unwrap();
    let names: Vec<&str> =
        scores["models"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "naive",
            "physics-zero-rate",
            "identified",
            "output-error",
            "hybrid-ms",
            "network-ms",
            "physics-loss-ms"
        ]
    );
    // One log: no validation flight, so the last epoch of each seed is kept; every seed is listed.
    assert_eq!(scores["models"][4]["seeds"].as_array().unwrap().len(), 3, "{}", scores["models"][4]);
    for h in ["1", "10", "25", "50"] {
        let naive = &scores["models"][0]["horizons"][h];
        assert!(naive["rotation_rad"].as_f64().unwrap() > 0.0, "{naive}");
        assert!(naive["body_rate_rad_s"].is_number() && naive["position_m"].is_number(), "{naive}");
    }
    let svg = std::fs::read_to_string(dir.join("figs/protocol_horizons.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("output-error"));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("# Identified by `quadpinn identify`")
            && text.contains("rotors.speed_max_rad_s (identified)")
    );
    let traj = dir.join("t.csv");
    let o = quadpinn(&[
        "simulate",
        "--vehicle",
        out.to_str().unwrap(),
        "--duration",
        "1",
        "--out",
        traj.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "the identified vehicle is a vehicle file: {}", stderr(&o));

    // At 1 V the identified rotors cannot carry the vehicle: refused, nothing written.
    let low = dir.join("low.toml");
    expect_error(
        &["identify", log.to_str().unwrap(), "--vbat-v=1.0", "--out", low.to_str().unwrap()],
        &["thrust map", "hover"],
    );
    assert!(!low.exists());
    // A log without the rotor commands names the missing columns.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t,x,y,z\n0,0,0,0\n0.01,0,0,0\n").unwrap();
    expect_error(&["identify", bad.to_str().unwrap()], &["bad.csv", "line 1", "lacks", "u1"]);
}

#[test]
fn identify_runs_the_protocol_on_the_shipped_nanobench_flights() {
    // data/nanobench: the dataset's flights, gzip-compressed, in the repository (a fresh clone
    // needs nothing else). The numbers of docs/identification.md's protocol table.
    let dir = scratch("identify-nanobench");
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/nanobench");
    let json = dir.join("scores.json");
    let o = quadpinn(&[
        "identify",
        "--nanobench",
        data.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--seeds",
        "1",
        "--svg",
        dir.to_str().unwrap(),
        "--model-out",
        dir.join("model.json").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scores: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let models = scores["models"].as_array().unwrap();
    let at50 = |i: usize, q: &str| models[i]["horizons"]["50"][q].as_f64().unwrap();
    assert_eq!(models[0]["starts"], 6119, "the test flights' start points");
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(
        printed.contains("| output-error | B6_linear_ramp_rep1 | 0 | - |"),
        "B6 has no start point: {printed}"
    );
    let flights: Vec<&str> =
        models[0]["per_flight"].as_array().unwrap().iter().map(|f| f["flight"].as_str().unwrap()).collect();
    assert_eq!(
        flights,
        ["B2_circle_fast_rep2", "B3_figure8_fast_rep1", "B5_helix_fast_rep1", "B6_linear_ramp_rep1"]
    );
    // The page's findings: the one-step identified model drifts worse than holding the state in
    // rotation, the output-error rotation does not, and beats naive in body rate and position.
    assert!(at50(2, "rotation_rad") > 2.0 * at50(0, "rotation_rad"));
    assert!(at50(3, "rotation_rad") < at50(0, "rotation_rad"));
    assert!(at50(3, "body_rate_rad_s") < 0.7 * at50(0, "body_rate_rad_s"));
    assert!(at50(3, "position_m") < 0.16 * at50(0, "position_m"));
    // The hybrid trained on the multi-step loss predicts the rotation and the velocity better
    // than the output-error physics it starts from (docs/identification.md: 0.903 against 0.983
    // of naive in rotation, seed 0).
    assert_eq!(models[4]["name"], "hybrid-ms");
    assert!(at50(4, "rotation_rad") < 0.95 * at50(3, "rotation_rad"));
    assert!(at50(4, "velocity_m_s") < at50(3, "velocity_m_s"));
    // The figures and the model file, which `fly --model` flies (the learned Crazyflie has almost
    // no pitch authority, docs/identification.md: the controllers crash on it, reported as such).
    for f in ["protocol_horizons.svg", "protocol_flight.svg"] {
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(svg.contains("<svg") && svg.matches("<polyline").count() > 10, "{f}");
    }
    let model = dir.join("model.json");
    let read = |p: &PathBuf| std::fs::read_to_string(p).unwrap();
    assert!(read(&model).contains("\"format\": \"quadpinn-flight-model\""));
    let o = quadpinn(&[
        "fly",
        "--model",
        model.to_str().unwrap(),
        "--controller",
        "configs/controllers/crazyflie/cf-se3-tuned.toml",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("flying the model hybrid-ms") && stderr(&o).contains("at its 100 Hz"),
        "{}",
        stderr(&o)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("| x |"));
    // A corrupt model file is named with its field; a model and a vehicle at once are refused.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, read(&model).replacen("\"history_steps\": 8", "\"history_steps\": 99", 1)).unwrap();
    expect_error(
        &["fly", "--model", bad.to_str().unwrap()],
        &["model file", "network.history_steps", "1..=32"],
    );
    expect_error(&["fly", "--model", model.to_str().unwrap(), "--vehicle", "x.toml"], &["--vehicle"]);
}

#[test]
fn fly_lands_with_the_failsafe_when_the_position_fix_is_lost() {
    // configs/faults/mocap-lost.toml: motion capture hidden for good from 2 s, the failsafe on.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = root.join("configs/faults/mocap-lost.toml");
    let controller = root.join("configs/controllers/se3-realistic.toml");
    let args = ["fly", "--controller", controller.to_str().unwrap(), "--config", config.to_str().unwrap()];
    let o = quadpinn(&[&args[..], &["--config-conditions", "--seed", "1"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("motion capture 1801 occluded") && e.contains("FAILSAFE at") && e.contains("landed at"),
        "{e}"
    );
    assert!(!e.contains("CRASHED"), "{e}");
}

#[test]
fn learned_mpc_writes_logs_that_identify_reads_back_and_its_report() {
    // A tiny loop: two training flights, one short held-out circle flown by the MPC on the
    // learned model; then `identify` on the study's logs fits the study's identified vehicle.
    let dir = scratch("learned-mpc");
    let text = experiments::learned::LEARNED_MPC_TOML;
    let head = &text[..text.find("[[train.trajectory]]").unwrap()];
    let cfg = format!(
        r#"{head}
[[train.trajectory]]
name = "circle"
path = {{ kind = "circle", radius_m = 1.0, altitude_m = 1.2, period_s = 4.0, laps = 1.0, ramp_s = 1.0 }}

[[train.trajectory]]
name = "eight"
path = {{ kind = "figure_eight", radius_m = 1.2, altitude_m = 1.5, period_s = 5.0, laps = 1.0, ramp_s = 1.0 }}

[learn]
hidden = [8]
max_epochs = 20
patience = 5
validation = ["eight"]

[test]
seeds = 2
mpc = ["mpc-start"]
models = ["learned"]

[[test.condition]]
name = "true-state"

[[test.trajectory]]
name = "circle"
path = {{ kind = "circle", radius_m = 1.5, altitude_m = 1.4, period_s = 5.0, laps = 0.5, ramp_s = 1.0 }}
"#
    );
    let file = dir.join("tiny.toml");
    std::fs::write(&file, cfg).unwrap();
    let out = dir.join("out");
    let o = quadpinn(&["learned-mpc", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = String::from_utf8_lossy(&o.stdout);
    assert!(md.contains("| mpc-start [learned] |"), "{md}");
    for f in [
        "report/learned-mpc.md",
        "report/summary.svg",
        "report/index.html",
        "models/identified.toml",
        "models/fit.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let logs: Vec<String> =
        ["circle", "eight"].iter().map(|n| out.join(format!("logs/{n}.csv")).display().to_string()).collect();
    let fitted = dir.join("identified.toml");
    let mut args = vec!["identify"];
    args.extend(logs.iter().map(String::as_str));
    args.extend(["--vehicle", "configs/vehicles/paper.toml", "--rotor-speed-command", "925", "--seeds", "0"]);
    args.extend(["--out", fitted.to_str().unwrap()]);
    let o = quadpinn(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |p: &std::path::Path| -> quad_dynamics::params::RawVehicle {
        toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    assert_eq!(read(&fitted), read(&out.join("models/identified.toml")));
    // Again without --resume: refused with the way out named.
    let o = quadpinn(&["learned-mpc", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("--resume"), "{}", stderr(&o));
    expect_error(
        &["identify", &logs[0], "--rotor-speed-command", "0"],
        &["`--rotor-speed-command` = 0", "rad/s"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fly_flies_a_policy_file_and_refuses_one_of_another_tick() {
    let dir = scratch("policy");
    let zeros = format!("[{}]", vec!["0.0"; 16].join(", "));
    let text = |dt: &str| {
        format!(
            "format = \"quadpinn-policy\"\nversion = 1\nactivation = \"tanh\"\ndt_s = {dt}\nnormalize_obs = true\naction = \"rotor_speeds\"\n[[layer]]\nweight = [{zeros}, {zeros}, {zeros}, {zeros}]\nbias = [0.0, 0.0, 0.0, 0.0]\n"
        )
    };
    let file = dir.join("hover.toml");
    std::fs::write(&file, text("0.01")).unwrap();
    // A policy of zeros commands hover speeds: it holds the start while the star moves on.
    let o = quadpinn(&["fly", "--policy", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| x |") && stderr(&o).contains("policy ("), "{out}");
    std::fs::write(&file, text("0.0075")).unwrap();
    expect_error(&["fly", "--policy", file.to_str().unwrap()], &["whole number", "--tick-hz"]);
    std::fs::write(&file, text("0.01").replace("version = 1", "version = 3")).unwrap();
    expect_error(&["fly", "--policy", file.to_str().unwrap()], &["version", "policy file"]);
}
