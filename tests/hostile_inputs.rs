//! Every file reader of the project against hostile input (#25): the shipped files mutated by a
//! seeded generator (truncated, bytes flipped, lines deleted, duplicated or made a megabyte long,
//! numbers replaced by NaN, infinities, overflowing or denormal values, random bytes) must give
//! `Ok` or an error that says what is wrong, never a panic, never a huge allocation, and a
//! non-finite number must never be accepted.
//!
//! One test function walks every reader in turn, so that the allocation peak it measures (a
//! counting global allocator) is this thread's alone.
#![allow(unsafe_code)] // a global allocator is an unsafe trait; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The system allocator, counting the bytes live and their peak.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// No reader may hold more than this above what was live before it (a 1 MB input line included).
const MAX_EXTRA_BYTES: usize = 64 << 20;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &str) -> String {
    std::fs::read_to_string(root().join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The replacements of a number: each must be refused where a finite number is expected.
const NON_FINITE: [&str; 5] = ["nan", "inf", "-inf", "1e400", "-1e999"];
/// Replacements that are finite but extreme: accepted or refused, never a panic.
const EXTREME: [&str; 6] = ["0", "-0", "1e308", "-1e308", "1e-320", "99999999999999999999999"];

#[derive(Clone, Copy, Debug)]
enum Mutation {
    Truncate,
    FlipBytes,
    DeleteLine,
    DuplicateLine,
    LongLine,
    Number(&'static str),
    RandomBytes,
}

/// Byte ranges of the numbers in `text` that are values (a digit run with its sign, point and
/// exponent; not inside a quoted string, a comment after `#`, or a name like `u1`).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = vec![];
    let (mut i, mut quoted, mut comment) = (0, false, false);
    while i < b.len() {
        match b[i] {
            b'\n' => (quoted, comment) = (false, false),
            b'"' if !comment => quoted = !quoted,
            b'#' if !quoted => comment = true,
            _ => {}
        }
        let starts = !quoted
            && !comment
            && b[i].is_ascii_digit()
            && (i == 0
                || !(b[i - 1].is_ascii_alphanumeric()
                    || b"_.-".contains(&b[i - 1]) && i > 1 && b[i - 2].is_ascii_alphanumeric()));
        if starts {
            let s = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
            let mut e = i;
            while e < b.len() && (b[e].is_ascii_digit() || b"._eE+-".contains(&b[e])) {
                e += 1;
            }
            out.push((s, e));
            i = e;
        } else {
            i += 1;
        }
    }
    out
}

fn mutate(text: &str, m: Mutation, rng: &mut ChaCha8Rng) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match m {
        Mutation::Truncate => {
            let mut at = rng.random_range(0..=text.len());
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            text[..at].to_string()
        }
        Mutation::FlipBytes => {
            let mut b = text.as_bytes().to_vec();
            for _ in 0..rng.random_range(1..=8) {
                if b.is_empty() {
                    break;
                }
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
            String::from_utf8_lossy(&b).into_owned()
        }
        Mutation::DeleteLine | Mutation::DuplicateLine | Mutation::LongLine => {
            if lines.is_empty() {
                return String::new();
            }
            let i = rng.random_range(0..lines.len());
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            match m {
                Mutation::DeleteLine => {
                    out.remove(i);
                }
                Mutation::DuplicateLine => out.insert(i, lines[i].to_string()),
                _ => out[i] = format!("{}{}", lines[i], "7".repeat(1 << 20)),
            }
            out.join("\n") + "\n"
        }
        Mutation::Number(with) => {
            let spots = numbers(text);
            if spots.is_empty() {
                return text.to_string();
            }
            let (s, e) = spots[rng.random_range(0..spots.len())];
            format!("{}{with}{}", &text[..s], &text[e..])
        }
        Mutation::RandomBytes => {
            let n = rng.random_range(0..4096);
            let b: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            String::from_utf8_lossy(&b).into_owned()
        }
    }
}

/// Parses and validates a file's text as its command would, the error as text.
type Parse = Box<dyn Fn(&str) -> Result<(), String>>;

/// A reader under test: its name, shipped samples and the parse-and-validate call.
struct Reader {
    name: &'static str,
    samples: Vec<(String, String)>,
    /// Whether a number of the file may be replaced by a non-finite one and must be refused
    /// (false where a number is text, e.g. a flight log's column of names).
    numbers_are_values: bool,
    parse: Parse,
}

fn readers() -> Vec<Reader> {
    let vehicle = quad_dynamics::Vehicle::paper();
    let sample = |paths: &[&str]| paths.iter().map(|p| (p.to_string(), read(p))).collect::<Vec<_>>();
    let configs_dir = root().join("configs");
    let read_ref = move |name: &str| std::fs::read_to_string(configs_dir.join(name)).ok();
    vec![
        Reader {
            name: "vehicle file",
            samples: sample(&["configs/vehicles/paper.toml", "configs/vehicles/crazyflie-identified.toml"]),
            numbers_are_values: true,
            parse: Box::new(|t| quad_dynamics::Vehicle::from_toml(t).map(|_| ()).map_err(|e| e.to_string())),
        },
        Reader {
            name: "controller file",
            samples: sample(&[
                "configs/controllers/pid-tuned.toml",
                "configs/controllers/fopid-tuned.toml",
                "configs/controllers/pidff-realistic.toml",
                "configs/controllers/se3-tuned.toml",
                "configs/controllers/lqr-tuned.toml",
            ]),
            numbers_are_values: true,
            parse: Box::new(move |t| {
                control_pid::AnyController::from_toml(t, &vehicle, 0.005)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "experiment config",
            samples: sample(&["configs/star.toml", "configs/faults/mocap-lost.toml"]),
            numbers_are_values: true,
            parse: Box::new(move |t| {
                let cfg = flight::config::ExperimentConfig::from_toml(t).map_err(|e| e.to_string())?;
                flight::config::prepare(&cfg, &quad_dynamics::Vehicle::paper(), &read_ref)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "study config",
            samples: sample(&["configs/robust.toml"]),
            numbers_are_values: true,
            parse: Box::new(move |t| {
                let cfg = experiments::robust::RobustConfig::from_toml(t).map_err(|e| e.to_string())?;
                experiments::robust::Study::new(cfg, &quad_dynamics::Vehicle::paper(), &|_| None)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "loop study config",
            samples: sample(&["configs/learned-mpc.toml"]),
            numbers_are_values: true,
            parse: Box::new(|t| {
                let cfg = experiments::learned::LearnedConfig::from_toml(t).map_err(|e| e.to_string())?;
                let raw =
                    toml::from_str(quad_dynamics::params::PAPER_VEHICLE_TOML).expect("the paper vehicle");
                experiments::learned::LearnedStudy::new(cfg, &raw, &|_| None)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "grid config",
            samples: sample(&["configs/ablation.toml"]),
            numbers_are_values: true,
            parse: Box::new(|t| {
                let cfg = experiments::grid::GridConfig::from_toml(t).map_err(|e| e.to_string())?;
                experiments::grid::Grid::new(cfg, quad_dynamics::Vehicle::paper(), &|_| None)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "rotor-speed CSV",
            samples: sample(&["configs/rotor-speeds/demo.csv"]),
            numbers_are_values: true,
            parse: Box::new(|t| {
                flight::replay::parse_rotor_csv(t, "demo.csv").map(|_| ()).map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "network weights",
            samples: vec![("a small trained-network file".to_string(), weights_sample())],
            numbers_are_values: true,
            parse: Box::new(|t| {
                pinn_core::weights::from_text::<f32>(t, None).map(|_| ()).map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "model file",
            samples: vec![("a small learned Crazyflie model".to_string(), model_sample())],
            numbers_are_values: true,
            parse: Box::new(|t| sysid::FlightModel::from_json(t).map(|_| ()).map_err(|e| e.to_string())),
        },
        Reader {
            name: "policy file",
            samples: vec![("a small policy (16 -> 2 -> 4, tanh)".to_string(), policy_sample())],
            numbers_are_values: true,
            parse: Box::new(|t| {
                flight::rl::policy::Policy::from_toml(t).map(|_| ()).map_err(|e| e.to_string())
            }),
        },
        Reader {
            name: "flight log",
            samples: sample(&[
                "crates/flightlog/tests/data/nanobench_B2_circle_medium_rep1_lines176-745.csv",
            ]),
            // The header names columns with digits (u1, m1_pwm): a number there is a name.
            numbers_are_values: false,
            parse: Box::new(|t| {
                flightlog::read_str(t, &flightlog::ReadOptions::default())
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        },
    ]
}

/// A policy file (`flight::rl::policy`) of two layers with distinct numbers.
fn policy_sample() -> String {
    let row = |r: usize, n: usize| {
        let v: Vec<String> = (0..n).map(|c| format!("{:.3}", 0.01 * (r * n + c) as f64 - 0.2)).collect();
        format!("[{}]", v.join(", "))
    };
    let w1: Vec<String> = (0..2).map(|r| row(r, 16)).collect();
    let w2: Vec<String> = (0..4).map(|r| row(r, 2)).collect();
    let text = format!(
        "format = \"quadpinn-policy\"\nversion = 1\nactivation = \"tanh\"\ndt_s = 0.01\nnormalize_obs = true\naction = \"rotor_speeds\"\n\n[[layer]]\nweight = [{}]\nbias = [0.5, -0.25]\n\n[[layer]]\nweight = [{}]\nbias = [0.1, 0.2, 0.3, 0.4]\n",
        w1.join(", "),
        w2.join(", ")
    );
    flight::rl::policy::Policy::from_toml(&text).expect("the sample is a valid policy file");
    text
}

/// A model file (`sysid::plant`) with every part: the identified vehicle, the translation, the
/// output-error rotation and a small network (2 tanh units, one step of history).
fn model_sample() -> String {
    use sysid::{
        AxisModel, FlightModel, Identified, OutputError, Rotation, RotationalCoefficients, ThrustMap,
    };
    let raw: quad_dynamics::params::RawVehicle =
        toml::from_str(&read("configs/vehicles/crazyflie-identified.toml")).unwrap();
    let axis = |gain| AxisModel { gain, damping_1_s: 9.5, bias_rad_s2: -0.1, delay_steps: 3, rms_rad_s: 0.2 };
    let oe = OutputError {
        base: Identified {
            mass_kg: 0.027,
            thrust: ThrustMap::Polynomial { a: 0.045, b: -0.021, c: 0.0096 },
            drag_h_kg_s: 0.0107,
            drag_z_kg_s: 0.0005,
            motor_tau_s: 0.0,
            motor_order: 1,
            arm_length_m: 0.046,
            rotational: RotationalCoefficients {
                gain: nalgebra::Vector3::new(7460.0, 3521.0, 5.5),
                gyro: nalgebra::Vector3::new(6.2, -0.37, -0.06),
                bias_rad_s2: nalgebra::Vector3::new(-1.7, 0.9, -0.06),
            },
            pwm_full: 65535.0,
        },
        axes: [axis(930.0), axis(0.0), axis(5.4)],
    };
    let text =
        FlightModel::new(Rotation::OutputError(oe), raw, 0.01, "hostile-input sample").unwrap().to_json();
    // The network, written as a trained one would be: 7 inputs, 2 units, 3 outputs (25 weights).
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["network"] = serde_json::json!({
        "variant": "hybrid-ms", "hidden": [2], "activation": "tanh", "history_steps": 1,
        "x_mean": [0.0, 0.1, -0.1, 1e-4, -2e-4, 3e-3, 0.26], "x_scale": [1.0, 1.2, 0.9, 1e-4, 1e-4, 2e-3, 0.01],
        "params": (0..25).map(|i| 0.1 * (i as f64).sin()).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&json).unwrap();
    FlightModel::from_json(&text).expect("the sample is a valid model file");
    text
}

/// A weights file of a small network with a hard initial condition (every line the format has).
fn weights_sample() -> String {
    use pinn_core::{Activation, Head, Mlp, MlpConfig};
    let mlp = Mlp::new(MlpConfig {
        hidden: vec![4, 3],
        outputs: 2,
        activation: Activation::Tanh,
        fourier: 2,
        horizon_s: 25.2,
    })
    .unwrap();
    let head =
        Head { scale: vec![2.0, 0.2], offset: vec![0.0, 11.772], hard_ic: Some((1.0, vec![0.5, -1.5])) };
    let params: Vec<f32> = mlp.init(3);
    pinn_core::weights::to_text(&mlp, &head, &params)
}

#[test]
fn every_reader_refuses_hostile_files_with_an_error_and_no_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let structural = [
        Mutation::Truncate,
        Mutation::FlipBytes,
        Mutation::DeleteLine,
        Mutation::DuplicateLine,
        Mutation::LongLine,
        Mutation::RandomBytes,
    ];
    let mut failures = vec![];
    let mut cases = 0;
    for reader in readers() {
        for (path, text) in &reader.samples {
            // The shipped file itself is accepted.
            if let Err(e) = (reader.parse)(text) {
                failures.push(format!("{} {path}: the shipped file is refused: {e}", reader.name));
            }
            let mutations = structural.iter().flat_map(|&m| std::iter::repeat_n(m, 6)).chain(
                NON_FINITE.iter().chain(&EXTREME).flat_map(|&n| std::iter::repeat_n(Mutation::Number(n), 3)),
            );
            for m in mutations {
                let bad = mutate(text, m, &mut rng);
                cases += 1;
                let before = LIVE.load(Ordering::Relaxed);
                PEAK.store(before, Ordering::Relaxed);
                let got = catch_unwind(AssertUnwindSafe(|| (reader.parse)(&bad)));
                let extra = PEAK.load(Ordering::Relaxed).saturating_sub(before);
                let what = format!("{} {path} {m:?}", reader.name);
                if extra > MAX_EXTRA_BYTES {
                    failures.push(format!("{what}: allocated {} MB", extra >> 20));
                }
                match got {
                    Err(_) => failures.push(format!("{what}: PANICKED")),
                    Ok(Err(e)) if e.trim().is_empty() => failures.push(format!("{what}: an empty error")),
                    Ok(Ok(())) => {
                        if let Mutation::Number(n) = m
                            && NON_FINITE.contains(&n)
                            && reader.numbers_are_values
                            && bad != *text
                        {
                            let line =
                                bad.lines().zip(text.lines()).find(|(a, b)| a != b).map_or("", |(a, _)| a);
                            failures.push(format!("{what}: accepted a non-finite number in `{line}`"));
                        }
                    }
                    Ok(Err(_)) => {}
                }
            }
        }
    }
    assert!(cases > 500, "{cases} cases");
    assert!(failures.is_empty(), "{} of {cases} cases failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn a_gzipped_flight_log_cut_or_corrupted_is_an_error_and_no_panic() {
    // The smallest shipped flight, compressed: cut anywhere or with bytes flipped, the
    // decompression or the CSV behind it must fail cleanly (or, rarely, read a shorter log).
    let path = root().join("data/nanobench/B6_linear_ramp_rep1.csv.gz");
    let whole = std::fs::read(&path).unwrap();
    let opts = flightlog::ReadOptions::default();
    assert!(flightlog::read(&whole[..], &opts).is_ok(), "the shipped file reads");
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let mut failures = vec![];
    for case in 0..24 {
        let mut bad = whole.clone();
        if case % 2 == 0 {
            bad.truncate(rng.random_range(0..whole.len()));
        } else {
            for _ in 0..rng.random_range(1..=4) {
                let i = rng.random_range(0..bad.len());
                bad[i] ^= 1 << rng.random_range(0..8);
            }
        }
        match catch_unwind(AssertUnwindSafe(|| flightlog::read(&bad[..], &opts))) {
            Err(_) => failures.push(format!("case {case}: PANICKED")),
            Ok(Err(e)) if e.to_string().trim().is_empty() => {
                failures.push(format!("case {case}: an empty error"))
            }
            Ok(_) => {}
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_weights_file_that_claims_a_huge_network_allocates_nothing_of_its_size() {
    use pinn_core::{Activation, Mlp, MlpConfig};
    // Three layers of 100,000 neurons: 2e10 parameters (80 GB of f32) claimed by a 1 kB file.
    let cfg = MlpConfig {
        hidden: vec![100_000; 3],
        outputs: 2,
        activation: Activation::Tanh,
        fourier: 2,
        horizon_s: 25.2,
    };
    let n = Mlp::new(cfg).unwrap().n_params();
    let text = weights_sample();
    let claimed: String = text
        .lines()
        .map(|l| match l.split_whitespace().next() {
            Some("hidden") => "hidden 100000 100000 100000".to_string(),
            Some("params") => format!("params {n}"),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let e = pinn_core::weights::from_text::<f32>(&claimed, None).unwrap_err();
    assert!(e.to_string().contains(&format!("of {n} parameters")), "{e}");
}
