//! Files that are never seen half-written: a temporary file beside the target, synced, then
//! renamed over it (a rename within one directory is atomic on POSIX file systems); the kept
//! records of a resumable study read back ([`read_kept`]), and what stops a study
//! ([`StudyError`], shared by `quadpinn robust` and `quadpinn learned-mpc`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use flight::RunError;
use flight::conditions::ConditionsError;
use quad_dynamics::DynamicsError;

/// Writes `path` atomically with `write`, creating its directory. The temporary file is
/// `.NAME.PID.K.tmp` in the same directory, so that concurrent writers (threads or the processes
/// of several shards sharing a directory) never share one.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| with_path(e, "creating", dir))?;
    let name = path.file_name().map_or_else(Default::default, |n| n.to_string_lossy().into_owned());
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.{}.{k}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        write(&mut f)?;
        f.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|e| with_path(e, "writing", path))
}

/// [`write_atomically`] of bytes.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomically(path, |f| f.write_all(bytes))
}

/// A file-name form of a label: ASCII letters (lower-cased), digits and `-` kept, anything
/// else `_`, no `_` at the ends (`PID (pid-tuned)` -> `pid__pid-tuned`).
pub fn slug(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' { c.to_ascii_lowercase() } else { '_' })
        .collect();
    s.trim_matches('_').to_string()
}

/// A record as written: pretty JSON with a final newline.
pub fn json<T: serde::Serialize>(value: &T) -> Vec<u8> {
    let mut v = serde_json::to_vec_pretty(value).expect("records serialize");
    v.push(b'\n');
    v
}

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Reading failed (the message names the file).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The file does not parse as the record.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: std::path::PathBuf,
        /// The parser's message.
        message: String,
    },
}

/// Reads a JSON record.
pub fn read_json<T: serde::de::DeserializeOwned>(file: &Path) -> Result<T, ReadError> {
    let text = std::fs::read(file).map_err(|e| with_path(e, "reading", file))?;
    serde_json::from_slice(&text)
        .map_err(|e| ReadError::Corrupt { file: file.to_path_buf(), message: e.to_string() })
}

/// A kept record read on resume.
#[derive(Debug)]
pub enum Kept<T> {
    /// It parses.
    Record(T),
    /// It did not parse (a truncated or garbled file): moved to `file` (`NAME.json.corrupt`, the
    /// evidence kept out of the loaders' way) so that its unit is computed again.
    SetAside {
        /// Where it is now.
        file: std::path::PathBuf,
        /// The parser's message.
        message: String,
    },
}

/// Reads a record kept by an earlier run. With `resume`, a record that does not parse is set
/// aside ([`Kept::SetAside`]); without, it is an error like any other.
pub fn read_kept<T: serde::de::DeserializeOwned>(file: &Path, resume: bool) -> Result<Kept<T>, ReadError> {
    match read_json(file) {
        Ok(r) => Ok(Kept::Record(r)),
        Err(ReadError::Corrupt { message, .. }) if resume => {
            let mut aside = file.as_os_str().to_owned();
            aside.push(".corrupt");
            let aside = std::path::PathBuf::from(aside);
            std::fs::rename(file, &aside).map_err(|e| with_path(e, "setting aside", file))?;
            Ok(Kept::SetAside { file: aside, message })
        }
        Err(e) => Err(e),
    }
}

/// The `.json` files of `dir`, sorted (none when it does not exist); hidden files, such as the
/// temporaries of a killed writer, are skipped.
pub fn json_files(dir: &Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    if !dir.exists() {
        return Ok(Vec::new());
    }
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| with_path(e, "listing", dir))? {
        let p = entry.map_err(|e| with_path(e, "listing", dir))?.path();
        let hidden = p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if p.extension().is_some_and(|x| x == "json") && !hidden {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

fn with_path(e: std::io::Error, what: &str, path: &Path) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{what} {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_whole_files_and_leave_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("quadpinn-store-{}", std::process::id()));
        let file = dir.join("sub").join("a.json");
        write_bytes(&file, b"first").unwrap();
        write_bytes(&file, b"second").unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), b"second");
        let failed = write_atomically(&file, |_| Err(std::io::Error::other("boom")));
        assert!(failed.unwrap_err().to_string().contains("a.json"));
        assert_eq!(std::fs::read(&file).unwrap(), b"second", "a failed write leaves the old file");
        let names: Vec<_> =
            std::fs::read_dir(dir.join("sub")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["a.json"]);
        std::fs::remove_dir_all(dir).unwrap();
    }
}

/// What can stop a study of `quadpinn robust` or `quadpinn learned-mpc` (a crashed flight or a
/// diverged training does not: it is a result).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file is not valid TOML or has an unknown key or a wrong type.
    #[error("study file: {0}")]
    Toml(String),
    /// A value out of range.
    #[error("`{name}` = {value} is invalid: expected {expected}")]
    Invalid {
        /// Field.
        name: String,
        /// Value.
        value: String,
        /// Allowed.
        expected: String,
    },
    /// A condition is invalid.
    #[error("condition `{name}`: {source}")]
    Condition {
        /// Its name.
        name: String,
        /// Why.
        source: ConditionsError,
    },
    /// The trajectory, controllers or PINN settings are invalid.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A flight could not be set up.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The directory holds another study.
    #[error("{dir} holds a different study (study.toml differs); use another --out")]
    DifferentStudy {
        /// The directory.
        dir: PathBuf,
    },
    /// Finished units exist and `resume` was not asked for.
    #[error("{dir} already holds {count} {what}; pass --resume to keep them and run the rest")]
    WouldOverwrite {
        /// The directory.
        dir: PathBuf,
        /// How many.
        count: usize,
        /// Of what (`finished flights`, ...).
        what: &'static str,
    },
    /// A record does not parse or does not belong to its file name.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl From<ReadError> for StudyError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io(e) => Self::Io(e),
            ReadError::Corrupt { file, message } => Self::Corrupt { file, message },
        }
    }
}

/// A [`StudyError::Invalid`].
pub(crate) fn invalid(
    name: impl Into<String>,
    value: impl ToString,
    expected: impl Into<String>,
) -> StudyError {
    StudyError::Invalid { name: name.into(), value: value.to_string(), expected: expected.into() }
}
