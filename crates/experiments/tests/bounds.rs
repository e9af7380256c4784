//! Inputs a new user might type: every numeric field of the experiment config, set to any value,
//! gives either a clear error naming the field or a run whose size is bounded by what the machine
//! can do, checked before any work; and accepted configs small enough to fly here do fly (no abort,
//! no hang). Also the grid's and the study's sizes.

use experiments::grid::{ABLATION_TOML, Grid, GridConfig};
use flight::RunError;
use flight::config::prepare;
use flight::config::{ExperimentConfig, STAR_TOML};
use flight::training::{MAX_EPOCHS, MAX_POINTS, check_training_size};
use flight::{Perturbation, fly};
use proptest::prelude::*;
use quad_dynamics::Vehicle;

/// The numeric fields of configs/star.toml, as (table path, key).
const FIELDS: [(&str, &str); 23] = [
    ("trajectory", "radius_m"),
    ("trajectory", "altitude_m"),
    ("trajectory", "vertices"),
    ("trajectory", "step"),
    ("trajectory", "start_angle_deg"),
    ("trajectory", "initial_hover_s"),
    ("trajectory", "leg_s"),
    ("trajectory", "pause_s"),
    ("trajectory", "yaw_rad"),
    ("sim", "tick_hz"),
    ("sim", "substep_s"),
    ("run", "seed"),
    ("run", "epochs"),
    ("run", "points"),
    ("run", "adam_lr"),
    ("run", "frac_order"),
    ("run", "sweep_per_decade"),
    ("run", "sweep_epochs"),
    ("run", "backoffs"),
    ("run", "lbfgs_iters"),
    ("run", "lbfgs_memory"),
    ("conditions.mismatch", "mass_factor"),
    ("conditions.mismatch", "latency_s"),
];

/// Any value a user could type: integers of any size and sign, floats including the extremes.
fn value() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        any::<i64>().prop_map(toml::Value::Integer),
        (0i64..100_000).prop_map(toml::Value::Integer),
        prop::num::f64::ANY.prop_map(toml::Value::Float),
        (-1e3f64..1e3).prop_map(toml::Value::Float),
        prop::sample::select(vec![
            0.0,
            -0.0,
            1e-300,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e12,
            1e-12
        ])
        .prop_map(toml::Value::Float),
    ]
}

/// The star config with `section.key` set to `v`.
fn with(section: &str, key: &str, v: toml::Value) -> String {
    let mut doc: toml::Table = STAR_TOML.parse().unwrap();
    let mut table = &mut doc;
    for part in section.split('.') {
        table = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap();
    }
    table.insert(key.to_string(), v);
    toml::to_string(&doc).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_value_in_any_field_is_a_named_error_or_a_bounded_run(
        field in prop::sample::select(FIELDS.to_vec()),
        v in value(),
    ) {
        let (section, key) = field;
        let text = with(section, key, v.clone());
        let vehicle = Vehicle::paper();
        let outcome = ExperimentConfig::from_toml(&text)
            .map_err(|e| e.to_string())
            .and_then(|cfg| prepare(&cfg, &vehicle, &|_| None).map(|p| (cfg, p)).map_err(|e| e.to_string()));
        match outcome {
            Err(message) => {
                // The field itself, or for the trajectory's fields the trajectory they make too long.
                let named = message.contains(key) || (section == "trajectory" && message.contains("[trajectory]"));
                prop_assert!(named, "{section}.{key} = {v}: the error does not name the field: {message}");
            }
            Ok((cfg, prepared)) => {
                // Accepted: a flight small enough to fly here finishes, to the trajectory's end,
                // crashed or not, and never aborts the process or stops with an error other than a
                // non-finite state.
                let opts = cfg.sim.options();
                let duration = prepared.path.duration();
                if duration * opts.tick_hz <= 20_000.0 && duration / opts.substep_s <= 200_000.0 {
                    let (_, c) = &prepared.baselines[0];
                    match fly(c, &vehicle, &prepared.path, &opts, Perturbation::default()) {
                        Ok(f) => {
                            let end = f.record.samples.last().expect("the first state is recorded").t;
                            prop_assert!((end - duration).abs() <= 1.0 / opts.tick_hz, "{section}.{key} = {v}: ended at {end} of {duration} s");
                        }
                        Err(e) => prop_assert!(e.to_string().contains("non-finite"), "{section}.{key} = {v}: {e}"),
                    }
                }
            }
        }
    }
}

#[test]
fn training_sizes_beyond_the_machine_are_refused_with_the_field_and_the_limit() {
    let cases: [(usize, usize, Vec<usize>, &str, &str); 6] = [
        (0, 256, vec![128; 6], "`run.epochs` = 0", "1 to 10000000"),
        (10_000, 1 << 30, vec![128; 6], "`run.points` = 1073741824", "2 to 1048576"),
        (10_000, 256, vec![100_000], "`run.hidden` = [100000]", "each of 1 to 8192 neurons"),
        (10_000, 256, vec![8; 65], "`run.hidden`", "1 to 64 layers"),
        (10, 1 << 20, vec![4096; 8], "`run.points` = 1048576", "GiB"),
        (10_000_000, 4096, vec![128; 6], "`run.epochs` = 10000000", "epochs x points x parameters"),
    ];
    for (epochs, points, hidden, field, limit) in cases {
        let e = check_training_size(epochs, points, &hidden).unwrap_err();
        assert!(matches!(e, RunError::InvalidRun { .. }));
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains(limit), "{msg}");
    }
    check_training_size(10_000, 256, &[128; 6]).expect("the paper's size");
    // At the edges: the limits themselves pass (on a tiny network), one beyond does not.
    check_training_size(MAX_EPOCHS, 2, &[1]).expect("MAX_EPOCHS");
    check_training_size(1, MAX_POINTS, &[1]).expect("MAX_POINTS");
    assert!(check_training_size(MAX_EPOCHS + 1, 2, &[1]).is_err());
    assert!(check_training_size(1, MAX_POINTS + 1, &[1]).is_err());
}

#[test]
fn a_grid_beyond_the_machine_is_refused_before_any_work() {
    let vehicle = Vehicle::paper();
    for (from, to, needles) in [
        ("seeds = 3", "seeds = 100000000", &["grid.seeds", "at most 100000 units"][..]),
        ("width = 128", "width = 100000", &["grid.width and grid.depths", "8192"][..]),
    ] {
        let text = ABLATION_TOML.replacen(from, to, 1);
        assert_ne!(text, ABLATION_TOML, "{from}");
        let e = Grid::new(GridConfig::from_toml(&text).unwrap(), vehicle.clone(), &|_| None).unwrap_err();
        for n in needles {
            assert!(e.to_string().contains(n), "{n} missing: {e}");
        }
    }
}
