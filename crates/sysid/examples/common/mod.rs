//! What the examples and the bench share: where the NanoBench flights are, and which file a flight is.

use std::path::{Path, PathBuf};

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
