//! `cargo xtask` from the outside: bad input fails before any work with the field and the allowed
//! values; a tiny grid runs, resumes and reports.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().expect("xtask runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quadpinn-xtask-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn fails_with(out: &Output, wants: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "should fail: {err}");
    for w in wants {
        assert!(err.contains(w), "`{w}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

const BUNDLED: &str = include_str!("../../configs/ablation.toml");

fn grid_file(dir: &Path, from: &str, to: &str) -> String {
    let text = BUNDLED.replacen(from, to, 1);
    assert_ne!(text, BUNDLED, "{from}");
    let f = dir.join("grid.toml");
    std::fs::write(&f, text).unwrap();
    f.display().to_string()
}

#[test]
fn bad_input_names_the_field_and_the_allowed_values() {
    let dir = scratch("bad");
    let out = dir.join("out").display().to_string();
    fails_with(&xtask(&["ablate", "--shard", "3/2", "--out", &out]), &["--shard", "1 <= i <= n"]);
    fails_with(&xtask(&["ablate", "--epochs", "0", "--out", &out]), &["--epochs", "0"]);
    fails_with(&xtask(&["ablate", "--jobs", "0", "--out", &out]), &["--jobs"]);
    let cases = [
        ("depths = [6, 5, 4]", "depths = [0]", "grid.depths"),
        ("\"sigmoid\"]", "\"swish\"]", "tanh, sigmoid, sin, softplus"),
        ("\"glfgd\"]", "\"nadam\"]", "unknown variant `nadam`"),
        ("frac_order = 1.5", "frac_order = 0.0", "(0, 2)"),
        ("adam_lr = 1e-3", "adam_lr = 0.0", "run.adam_lr"),
        ("kind = \"star\"", "kind = \"spiral\"", "spiral"),
        ("[grid]", "[grid]\ncolour = 1", "unknown field `colour`"),
    ];
    for (from, to, want) in cases {
        let f = grid_file(&dir, from, to);
        fails_with(&xtask(&["ablate", "--grid", &f, "--out", &out]), &["grid file", want]);
    }
    assert!(!dir.join("out").exists(), "nothing is written before the input is checked");
    fails_with(&xtask(&["report", &out]), &["grid.toml"]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_tiny_grid_runs_resumes_and_reports() {
    let dir = scratch("tiny");
    let text = BUNDLED
        .replace("depths = [6, 5, 4]", "depths = [6]")
        .replace("width = 128", "width = 4")
        .replace("activations = [\"tanh\", \"sigmoid\"]", "activations = [\"tanh\"]")
        .replace("points = 256", "points = 8")
        .replace("sweep_per_decade = 2", "sweep_per_decade = 1")
        .replace("sweep_epochs = 200", "sweep_epochs = 2");
    let f = dir.join("tiny.toml");
    std::fs::write(&f, text).unwrap();
    let (f, out) = (f.display().to_string(), dir.join("out").display().to_string());
    let args = ["ablate", "--grid", &f, "--seeds", "1", "--epochs", "3", "--jobs", "2", "--out", &out];
    let first = xtask(&args);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let log = String::from_utf8_lossy(&first.stderr);
    assert!(log.contains("15 runs") && log.contains("baseline-pid-tuned: PID (pid-tuned): ok"), "{log}");
    // Again without --resume: refused; with it: nothing left to do.
    fails_with(&xtask(&args), &["--resume"]);
    let resumed = xtask(&[&args[..], &["--resume"]].concat());
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success() && log.contains("0 runs and 0 sweeps computed, 15 kept"), "{log}");
    let report = xtask(&["report", &out]);
    assert!(report.status.success(), "{}", String::from_utf8_lossy(&report.stderr));
    let tables = String::from_utf8_lossy(&report.stdout);
    assert!(
        tables.contains("## Table 1 (paper cells)") && tables.contains("## Table 2 (tuned cells)"),
        "{tables}"
    );
    for file in ["tables.md", "tables.csv", "tables.json", "fig6_errors_tanh_d6_tuned.svg", "fig4_path.svg"] {
        assert!(dir.join("out/report").join(file).exists(), "{file}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
