//! What the examples and the bench share: where the NanoBench flights are, which file a flight is,
//! and reading them.

// Each example and the bench use their own part.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use sysid::{SignalOptions, Signals};

/// The repository's copy of the flights: data/nanobench (gzip-compressed CSVs, with the licence).
pub fn default_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/nanobench")
}

/// The file of flight `name` in `dir`: the dataset's `NAME.csv` if it is there, else the
/// repository's `NAME.csv.gz` (flightlog reads either).
pub fn log_path(dir: &Path, name: &str) -> PathBuf {
    let csv = dir.join(format!("{name}.csv"));
    if csv.exists() { csv } else { dir.join(format!("{name}.csv.gz")) }
}

/// The flights `names` of `dir` as signals (default options), an error naming the file.
pub fn load_signals(dir: &Path, names: &[&str]) -> Result<Vec<Signals>, String> {
    let opts = SignalOptions::default();
    names
        .iter()
        .map(|name| {
            let path = log_path(dir, name);
            let file = std::fs::File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            Signals::read(name, std::io::BufReader::new(file), &opts)
                .map_err(|e| format!("{}: {e}", path.display()))
        })
        .collect()
}
