//! Prints a summary of flight logs: rows, duration, median step, gaps (count and file lines) and
//! battery voltage range.
//!
//! ```text
//! cargo run --release -p flightlog --example summary -- data/nanobench/*.csv.gz
//! ```

use std::fs::File;
use std::io::BufReader;

use flightlog::{ReadOptions, read};

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: summary LOG.csv [LOG.csv ...]");
        std::process::exit(2);
    }
    println!("| file | format | rows | duration s | median dt ms | gaps | gap lines (step ms) | vbat V |");
    println!("| --- | --- | ---: | ---: | ---: | ---: | --- | --- |");
    let mut failed = false;
    for path in &paths {
        let name =
            std::path::Path::new(path).file_name().map_or(path.clone(), |n| n.to_string_lossy().into_owned());
        let log = match File::open(path)
            .map_err(flightlog::FlightLogError::from)
            .and_then(|f| read(BufReader::new(f), &ReadOptions::default()))
        {
            Ok(log) => log,
            Err(e) => {
                eprintln!("{path}: {e}");
                failed = true;
                continue;
            }
        };
        let gaps: Vec<String> =
            log.gaps().iter().map(|g| format!("{} ({:.0})", g.line, g.duration_s * 1e3)).collect();
        let vbat = &log.channels().vbat_v;
        let (lo, hi) =
            vbat.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        println!(
            "| {name} | {} | {} | {:.2} | {:.3} | {} | {} | {lo:.2}-{hi:.2} |",
            log.format(),
            log.len(),
            log.duration_s(),
            log.median_dt_s() * 1e3,
            gaps.len(),
            if gaps.is_empty() { "-".to_string() } else { gaps.join(", ") },
        );
    }
    if failed {
        std::process::exit(1);
    }
}
