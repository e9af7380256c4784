//! The paper's numbers (Tables 1-8 of Drones 2025, 9, 187), for the report to print beside ours.
//! The data file, crates/experiments/data/paper-tables.csv, is a transcription of the paper's
//! text; its header says how it was made.

use pinn_core::Activation;

/// The data file, compiled in.
pub const PAPER_TABLES_CSV: &str = include_str!("../../data/paper-tables.csv");

/// One row of one of the paper's tables, in the paper's printed units (see [`SCALES`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PaperRow {
    /// Table number, 1-8.
    pub table: u8,
    /// `PID`, `FOPID`, `PINN (SGD)`, ...
    pub model: String,
    /// MAE of the table's three axes.
    pub mae: [f64; 3],
    /// MSE of the three axes.
    pub mse: [f64; 3],
    /// ISE of the three axes.
    pub ise: [f64; 3],
    /// The "Time, s" column.
    pub time_s: f64,
}

/// A pair of the paper's tables: positions, then Euler angles, for one network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePair {
    /// The position table's number (odd).
    pub positions: u8,
    /// The angle table's number (even).
    pub angles: u8,
    /// The network's activation.
    pub activation: Activation,
    /// Its hidden layers.
    pub depth: usize,
}

/// Tables 1-8: (tanh, 6), (sigmoid, 6), (sigmoid, 5), (sigmoid, 4) hidden layers of 128.
pub const TABLE_PAIRS: [TablePair; 4] = [
    TablePair { positions: 1, angles: 2, activation: Activation::Tanh, depth: 6 },
    TablePair { positions: 3, angles: 4, activation: Activation::Sigmoid, depth: 6 },
    TablePair { positions: 5, angles: 6, activation: Activation::Sigmoid, depth: 5 },
    TablePair { positions: 7, angles: 8, activation: Activation::Sigmoid, depth: 4 },
];

/// The factors of the printed columns, `[MAE, MSE, ISE]`, for position and angle tables: a
/// printed value v means v times the factor in m, m^2, m^2 s (rad, rad^2, rad^2 s). The paper
/// prints angle MSEs x1e-2 although they exceed the squared MAEs a hundredfold; we keep its
/// scale so that the numbers sit side by side.
pub const SCALES: [[f64; 3]; 2] = [[1e-2, 1e-3, 1.0], [1e-2, 1e-2, 1.0]];

/// Parses [`PAPER_TABLES_CSV`].
pub fn paper_rows() -> Vec<PaperRow> {
    PAPER_TABLES_CSV
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("table,"))
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            let num = |i: usize| cells[i].parse::<f64>().expect("the bundled table parses");
            let three = |i: usize| [num(i), num(i + 1), num(i + 2)];
            PaperRow {
                table: cells[0].parse().expect("table number"),
                model: cells[1].to_string(),
                mae: three(2),
                mse: three(5),
                ise: three(8),
                time_s: num(11),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transcription_matches_the_spec_and_has_every_row() {
        let rows = paper_rows();
        // Tables 1 and 2 have PID, FOPID and five PINNs; 3-8 the five PINNs.
        for t in 1..=8u8 {
            assert_eq!(rows.iter().filter(|r| r.table == t).count(), if t <= 2 { 7 } else { 5 }, "table {t}");
        }
        // Spot checks against shared/spec/experiment.md (Table 1 and 2).
        let pid = rows.iter().find(|r| r.table == 1 && r.model == "PID").unwrap();
        assert_eq!(pid.mae, [4.841, 5.026, 4.993]);
        assert_eq!(pid.time_s, 14.32);
        let gl = rows.iter().find(|r| r.table == 2 && r.model == "PINN (GLFGD)").unwrap();
        assert_eq!(gl.mae, [1.288, 1.305, 2.049]);
        // The paper's own text (Section 4.3) for Table 7's GLFGD row.
        let t7 = rows.iter().find(|r| r.table == 7 && r.model == "PINN (GLFGD)").unwrap();
        assert_eq!((t7.mae, t7.ise), ([5.681, 5.302, 5.466], [5.529, 5.539, 0.683]));
    }
}
