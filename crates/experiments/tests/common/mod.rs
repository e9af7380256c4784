//! Helpers shared by the experiments' directory tests (the grid and the robustness study).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A fresh scratch directory `quadpinn-KIND-NAME-PID` under the system's temporary directory.
pub fn scratch(kind: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quadpinn-{kind}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Every file of a results directory by relative path; JSON with its `timing` objects removed.
pub fn contents(dir: &Path) -> BTreeMap<String, String> {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.remove("timing");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let text = if p.extension().is_some_and(|x| x == "json") {
                let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
                strip(&mut v);
                v.to_string()
            } else {
                text
            };
            out.insert(p.strip_prefix(dir).unwrap().display().to_string(), text);
        }
    }
    out
}
