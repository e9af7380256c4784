//! Replaying rotor speed commands: the CSV schedule in, the trajectory CSV out.
//!
//! Input: a header `t_start,w1,w2,w3,w4` (seconds, rad/s, motors numbered as in the vehicle's
//! layout); each row applies from its `t_start` until the next row's. Output: a header
//! `t,x,y,z,roll,pitch,yaw,vx,vy,vz,p,q,r` and one row per controller tick from `t = 0`, in world
//! ENU, ZYX Euler angles and FLU body rates, every number with full f64 precision (the shortest text
//! that parses back to the same bits, as Rust's `{:?}` prints it; formatted with `ryu`).
//! [`replay_csv`] writes the rows while the plant flies (experiments::replay into files).

use std::io::Write;

use quad_dynamics::state::idx;
use quad_dynamics::{
    DynamicsError, Integrator, Quadcopter, RotorSchedule, SimOptions, Trajectory, Vehicle, Wind, simulate,
};

use crate::ReplayError;

/// The columns a rotor schedule must have.
pub const ROTOR_COLUMNS: [&str; 5] = ["t_start", "w1", "w2", "w3", "w4"];

/// The columns of a written trajectory.
pub const TRAJECTORY_COLUMNS: [&str; 13] =
    ["t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r"];

/// State indices of the trajectory columns after `t`: position, Euler angles, velocity, body rates.
const STATE_COLUMNS: [usize; 12] = {
    let (p, e, v, w) = (idx::POS, idx::EULER, idx::VEL, idx::OMEGA);
    [p, p + 1, p + 2, e, e + 1, e + 2, v, v + 1, v + 2, w, w + 1, w + 2]
};

/// Parses a rotor schedule. `file` names the source in errors.
pub fn parse_rotor_csv(text: &str, file: &str) -> Result<RotorSchedule, ReplayError> {
    let err = |line: u64, message: String| ReplayError::Csv { file: file.to_string(), line, message };
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| err(1, format!("cannot read the header: {e}")))?.clone();
    let mut column = [0usize; 5];
    for (c, name) in ROTOR_COLUMNS.iter().enumerate() {
        column[c] = headers.iter().position(|h| h == *name).ok_or_else(|| {
            err(
                1,
                format!(
                    "missing column `{name}`: the header must name t_start,w1,w2,w3,w4 (found: {})",
                    headers.iter().collect::<Vec<_>>().join(",")
                ),
            )
        })?;
    }
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            err(line, format!("{e}"))
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let mut values = [0.0; 5];
        for (c, name) in ROTOR_COLUMNS.iter().enumerate() {
            let cell = record.get(column[c]).unwrap_or("");
            values[c] = cell.parse::<f64>().map_err(|_| {
                let unit = if c == 0 { "a time in s" } else { "a rotor speed in rad/s" };
                err(line, format!("column `{name}`: `{cell}` is not a number (expected {unit})"))
            })?;
        }
        rows.push((values[0], [values[1], values[2], values[3], values[4]]));
        lines.push(line);
    }
    if rows.is_empty() {
        return Err(err(1, "no rows after the header: expected at least one command row".into()));
    }
    RotorSchedule::new(rows).map_err(|e| err(lines[e.row], e.message))
}

/// Replays a schedule from a hover at the origin (every rotor at hover speed, motors at rest).
pub fn replay<I: Integrator>(
    vehicle: &Vehicle,
    schedule: &RotorSchedule,
    integrator: &I,
    opts: &SimOptions,
) -> Result<Trajectory, DynamicsError> {
    let plant = Quadcopter::new(vehicle.clone());
    let x0 = plant.hover_state(nalgebra::Vector3::zeros());
    simulate(&plant, integrator, &Wind::None, &x0, opts, |t, _| schedule.at(t))
}

/// Replays a schedule as [`replay`] does and writes its trajectory CSV to `out` as it flies: the
/// same trajectory returned, the same bytes written as [`write_trajectory_csv`] of it.
///
/// The rows are formatted on a second thread while the plant is integrated (batches of
/// [`BATCH_ROWS`] ticks, a few in flight, their buffers reused), so the wall time is about that
/// of the simulation alone. If the simulation stops ([`DynamicsError::NonFinite`]), the rows
/// up to then have been written and the error is returned; if writing fails, the flight still
/// ends and the write error is returned.
pub fn replay_csv<I: Integrator, W: Write + Send>(
    vehicle: &Vehicle,
    schedule: &RotorSchedule,
    integrator: &I,
    opts: &SimOptions,
    mut out: W,
) -> Result<Trajectory, ReplayError> {
    use std::sync::mpsc;
    let plant = Quadcopter::new(vehicle.clone());
    let x0 = plant.hover_state(nalgebra::Vector3::zeros());
    std::thread::scope(|scope| {
        let (full_tx, full_rx) = mpsc::sync_channel::<Vec<Row>>(BATCHES_IN_FLIGHT);
        let (empty_tx, empty_rx) = mpsc::channel::<Vec<Row>>();
        let writer = std::thread::Builder::new().name("trajectory-csv".into()).spawn_scoped(
            scope,
            move || -> std::io::Result<()> {
                let mut csv = CsvRows::new();
                for mut batch in full_rx {
                    for values in &batch {
                        csv.push(values);
                        csv.write_full_chunk(&mut out)?;
                    }
                    batch.clear();
                    // The simulation may have ended: then the buffer is not needed.
                    let _ = empty_tx.send(batch);
                }
                csv.finish(&mut out)
            },
        )?;
        let mut batch = Vec::with_capacity(BATCH_ROWS);
        let mut writer_gone = false;
        let flight = simulate(&plant, integrator, &Wind::None, &x0, opts, |t, x| {
            if !writer_gone {
                batch.push(row(t, x));
                if batch.len() == BATCH_ROWS {
                    let next = empty_rx.try_recv().unwrap_or_else(|_| Vec::with_capacity(BATCH_ROWS));
                    writer_gone = full_tx.send(std::mem::replace(&mut batch, next)).is_err();
                }
            }
            schedule.at(t)
        });
        if !writer_gone && !batch.is_empty() {
            let _ = full_tx.send(batch); // a failed writer reports its own error below
        }
        drop(full_tx);
        let written = writer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        let traj = flight?;
        written?;
        Ok(traj)
    })
}

/// Ticks per batch handed from the simulation to the CSV writer of [`replay_csv`].
pub const BATCH_ROWS: usize = 2048;
/// Batches queued for the writer before the simulation waits for it.
const BATCHES_IN_FLIGHT: usize = 4;

/// One row of the trajectory CSV: `t` and the twelve state columns.
type Row = [f64; 13];

fn row(t: f64, x: &quad_dynamics::StateVector) -> Row {
    let mut r = [t; 13];
    for (c, &i) in STATE_COLUMNS.iter().enumerate() {
        r[c + 1] = x[i];
    }
    r
}

/// Bytes gathered before they are handed to the writer.
const CHUNK_BYTES: usize = 1 << 16;

/// The longest text of one number from [`push_f64`] (`-2.2250738585072014e-308`: 24 bytes).
const NUMBER_BYTES: usize = 24;

/// Writes a trajectory as CSV with [`TRAJECTORY_COLUMNS`], one `\n`-terminated row per sample.
///
/// Every number is the shortest text that parses back to the same bits, byte for byte the text
/// of Rust's `{:?}` ([`push_f64`]). The rows gather in one buffer (no allocation per row or
/// number) that goes to `out` in chunks of 64 KiB, so `out` need not be buffered.
pub fn write_trajectory_csv<W: Write>(mut out: W, traj: &Trajectory) -> Result<(), ReplayError> {
    let mut csv = CsvRows::new();
    for s in &traj.samples {
        csv.push(&row(s.t, &s.state));
        csv.write_full_chunk(&mut out)?;
    }
    csv.finish(&mut out)?;
    Ok(())
}

/// The text of a trajectory CSV being built: the header, then rows.
struct CsvRows {
    buf: Vec<u8>,
    num: ryu::Buffer,
    spill: Vec<u8>,
}

impl CsvRows {
    fn new() -> Self {
        let mut buf = Vec::with_capacity(CHUNK_BYTES + 512);
        buf.extend_from_slice(TRAJECTORY_COLUMNS.join(",").as_bytes());
        buf.push(b'\n');
        Self { buf, num: ryu::Buffer::new(), spill: Vec::new() }
    }

    /// Appends a row, built in a stack array (each number copied in with fixed-size moves, not a
    /// `memcpy` call) and appended at once.
    fn push(&mut self, values: &Row) {
        let mut line = [0u8; 13 * (NUMBER_BYTES + 1)];
        let mut len = 0;
        for (c, &x) in values.iter().enumerate() {
            let text = number_text(&mut self.num, &mut self.spill, x);
            copy_short(&mut line[len..len + NUMBER_BYTES], text);
            len += text.len();
            line[len] = if c == 12 { b'\n' } else { b',' };
            len += 1;
        }
        self.buf.extend_from_slice(&line[..len]);
    }

    /// Hands the text to `out` once a chunk is full.
    fn write_full_chunk(&mut self, out: &mut impl Write) -> std::io::Result<()> {
        if self.buf.len() >= CHUNK_BYTES {
            out.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    /// Hands the rest to `out` and flushes it.
    fn finish(self, out: &mut impl Write) -> std::io::Result<()> {
        out.write_all(&self.buf)?;
        out.flush()
    }
}

/// The text of [`push_f64`]: in `num`, or in `spill` for the rare numbers that need rewriting.
fn number_text<'a>(num: &'a mut ryu::Buffer, spill: &'a mut Vec<u8>, x: f64) -> &'a [u8] {
    if may_tie(x) || (9e-6..1e-4).contains(&x.abs()) {
        spill.clear();
        push_f64(spill, num, x);
        spill
    } else {
        num.format(x).as_bytes()
    }
}

/// Copies `src` (at most [`NUMBER_BYTES`] long) to the front of `dst` (exactly that long) with
/// two overlapping fixed-size moves, as `memcpy` does for short lengths, without calling it.
fn copy_short(dst: &mut [u8], src: &[u8]) {
    let dst: &mut [u8; NUMBER_BYTES] = dst.try_into().expect("a number slot");
    let n = src.len();
    if n >= 16 {
        dst[..16].copy_from_slice(&src[..16]);
        dst[n - 16..n].copy_from_slice(&src[n - 16..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&src[..8]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else if n >= 4 {
        dst[..4].copy_from_slice(&src[..4]);
        dst[n - 4..n].copy_from_slice(&src[n - 4..]);
    } else if n > 0 {
        // `0.0`, `inf`, `NaN`: one to three bytes.
        dst[0] = src[0];
        dst[n / 2] = src[n / 2];
        dst[n - 1] = src[n - 1];
    }
}

/// Appends `x` as Rust's `{:?}` prints it: the shortest digits that parse back to the same bits
/// (from `ryu`), in decimal notation for `1e-4 <= |x| < 1e16` and zero (`0.5`, `3.0`, `-0.0`),
/// else in exponential notation (`1e-7`, `-2.5e-5`, `1e16`), `NaN`, `inf`, `-inf`.
///
/// `ryu` alone differs from `{:?}` in two ways. It prints `1e-5 <= |x| < 1e-4` as `0.0000ddd`;
/// those are rewritten as `d.dde-5`. And where two shortest texts are equally close to `x` (`x`
/// exactly halfway between them), `ryu` and `{:?}` may pick different ones; the numbers where
/// that can happen (`may_tie`: only numbers with a short exact decimal expansion, such as
/// `29738367448977.0625`, or `|x| >= 2^53`; in practice none of a flight's) go through `{:?}`.
pub fn push_f64(buf: &mut Vec<u8>, num: &mut ryu::Buffer, x: f64) {
    if may_tie(x) {
        write!(buf, "{x:?}").expect("writing to a Vec cannot fail");
        return;
    }
    let text = num.format(x).as_bytes();
    // `ryu`'s `0.0000ddd` (the gate is loose; the text decides).
    if (9e-6..1e-4).contains(&x.abs()) {
        let (sign, body) = match text.split_first() {
            Some((b'-', rest)) => (&text[..1], rest),
            _ => (&text[..0], text),
        };
        if let Some(digits) = body.strip_prefix(b"0.0000").filter(|d| d.first().is_some_and(|&d| d != b'0')) {
            buf.extend_from_slice(sign);
            buf.push(digits[0]);
            if digits.len() > 1 {
                buf.push(b'.');
                buf.extend_from_slice(&digits[1..]);
            }
            buf.extend_from_slice(b"e-5");
            return;
        }
    }
    buf.extend_from_slice(text);
}

/// Whether the shortest decimal texts of `x` may include two equally close to it (a tie, which
/// `ryu` and `{:?}` may break differently). Conservative: false means no tie.
///
/// With `x = m 2^e` (`m` odd, `2^E` the spacing of the doubles at `x`), a tie at decimal place
/// `10^p` needs `x` to end exactly in a 5 at `10^(p-1)`, so `p = e + 1` for `e < 0`; both
/// candidates within half a spacing, `10^p <= 2^E`; and no multiple of `10^(p+1)` in the
/// rounding interval (at least `2^E` wide, `3/4 2^E` at a power of two), so `10^(p+1) > 2^(E-2)`
/// here with margin. An integer `x` ties only if `2^E >= 10`: every `|x| >= 2^53` counts.
fn may_tie(x: f64) -> bool {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1 << 52) - 1);
    if biased == 0x7ff {
        return false; // NaN and infinities: no digits
    }
    let (mantissa, spacing) =
        if biased == 0 { (fraction, -1074) } else { (fraction | (1 << 52), biased - 1075) };
    if mantissa == 0 {
        return false;
    }
    if spacing >= 1 {
        return true;
    }
    let low = spacing + mantissa.trailing_zeros() as i32; // x = odd 2^low
    if low >= 0 {
        return false;
    }
    // In millionths: log2 10^p <= E and log2 10^(p+1) > E - 2, with 0.01 of margin each.
    const LOG2_10: i64 = 3_321_928; // log2(10) = 3.3219280948...
    let log2_10p = i64::from(low + 1) * LOG2_10;
    let e = i64::from(spacing) * 1_000_000;
    log2_10p <= e + 10_000 && log2_10p + LOG2_10 > e - 2_000_000 - 10_000
}

/// Reads a trajectory written by [`write_trajectory_csv`] back: the twelve state columns are
/// restored exactly; rotor states, commands and integrator counters (not in the file) are zero.
pub fn read_trajectory_csv(text: &str, file: &str) -> Result<Trajectory, ReplayError> {
    let err = |line: u64, message: String| ReplayError::Csv { file: file.to_string(), line, message };
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| err(1, format!("cannot read the header: {e}")))?;
    if headers.iter().ne(TRAJECTORY_COLUMNS) {
        return Err(err(1, format!("the header must be {}", TRAJECTORY_COLUMNS.join(","))));
    }
    let mut samples = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| err(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        let mut v = [0.0; 13];
        for (c, cell) in record.iter().enumerate() {
            v[c] = cell.parse().map_err(|_| {
                err(line, format!("column `{}`: `{cell}` is not a number", TRAJECTORY_COLUMNS[c]))
            })?;
        }
        let mut state = quad_dynamics::StateVector::zeros();
        for (k, &i) in STATE_COLUMNS.iter().enumerate() {
            state[i] = v[k + 1];
        }
        samples.push(quad_dynamics::Sample { t: v[0], state, command: [0.0; 4], rotor_speeds: [0.0; 4] });
    }
    Ok(Trajectory { samples, stats: Default::default() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use quad_dynamics::{AnyIntegrator, Rk4};

    const DEMO: &str = include_str!("../../../configs/rotor-speeds/demo.csv");

    fn text(x: f64) -> String {
        let mut buf = Vec::new();
        push_f64(&mut buf, &mut ryu::Buffer::new(), x);
        String::from_utf8(buf).unwrap()
    }

    /// The writer before `ryu`: the csv crate with `{:?}` of every number.
    fn legacy_csv(traj: &Trajectory) -> Vec<u8> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(TRAJECTORY_COLUMNS).unwrap();
        for s in &traj.samples {
            w.write_field(format!("{:?}", s.t)).unwrap();
            for &i in &STATE_COLUMNS {
                w.write_field(format!("{:?}", s.state[i])).unwrap();
            }
            w.write_record(None::<&[u8]>).unwrap();
        }
        w.into_inner().unwrap()
    }

    fn demo_flight(duration_s: f64) -> Trajectory {
        let schedule = parse_rotor_csv(DEMO, "demo.csv").unwrap();
        let opts = SimOptions { duration_s, ..SimOptions::default() };
        replay(&Vehicle::paper(), &schedule, &AnyIntegrator::Rk4(Rk4), &opts).unwrap()
    }

    #[test]
    fn numbers_are_printed_as_debug_at_every_notation_boundary() {
        let mut xs = vec![
            0.0,
            1.0,
            0.1,
            1e-7,
            1e-4,
            1e-5,
            1.5e-5,
            1e-6,
            1e15,
            1e16,
            1.2345e16,
            1234567890123456.7,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
        ];
        for x in xs.clone() {
            if x.is_finite() && x > 0.0 {
                xs.extend([f64::from_bits(x.to_bits() - 1), f64::from_bits(x.to_bits() + 1)]);
            }
        }
        for x in xs {
            for x in [x, -x] {
                assert_eq!(text(x), format!("{x:?}"), "bits {:#x}", x.to_bits());
            }
        }
        // Ties: two shortest texts equally close to x, which ryu and `{:?}` may break differently
        // (found by the proptest below: ryu printed `-29738367448977.063`).
        let ties =
            [-(29738367448977.0 + 0.0625), 2f64.powi(23) + 2f64.powi(-10), 2f64.powi(60) + 2f64.powi(8)];
        for x in ties {
            assert!(may_tie(x), "{x:?}");
            assert_eq!(text(x), format!("{x:?}"));
        }
        assert!(!may_tie(0.005) && !may_tie(0.5) && !may_tie(600.0) && !may_tie(f64::from_bits(1)));
        assert_eq!(text(1.5e-5), "1.5e-5");
        assert_eq!(text(2e-5), "2e-5");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        #[test]
        fn any_finite_number_parses_back_to_its_bits(bits in any::<u64>()) {
            let x = f64::from_bits(bits);
            prop_assume!(x.is_finite());
            let t = text(x);
            prop_assert_eq!(t.parse::<f64>().unwrap().to_bits(), bits, "{}", t);
            prop_assert_eq!(t, format!("{x:?}"));
        }

        #[test]
        fn small_numbers_parse_back_to_their_bits(m in 1.0f64..10.0, e in -9i32..1, neg in any::<bool>()) {
            let x = if neg { -m } else { m } * 10f64.powi(e);
            let t = text(x);
            prop_assert_eq!(t.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{}", t);
            prop_assert_eq!(t, format!("{x:?}"));
        }
    }

    #[test]
    fn the_demo_flight_reads_back_bit_for_bit_and_as_the_csv_crate_wrote_it() {
        let traj = demo_flight(6.0);
        let mut bytes = Vec::new();
        write_trajectory_csv(&mut bytes, &traj).unwrap();
        assert_eq!(bytes, legacy_csv(&traj), "the text differs from the csv crate's");
        let back = read_trajectory_csv(std::str::from_utf8(&bytes).unwrap(), "demo").unwrap();
        assert_eq!(back.samples.len(), traj.samples.len());
        for (a, b) in traj.samples.iter().zip(&back.samples) {
            assert_eq!(a.t.to_bits(), b.t.to_bits());
            for &i in &STATE_COLUMNS {
                assert_eq!(a.state[i].to_bits(), b.state[i].to_bits(), "t = {}, state[{i}]", a.t);
            }
        }
    }

    #[test]
    fn chunks_do_not_split_or_lose_rows() {
        // Long enough for several 64 KiB chunks, written to an unbuffered counting writer.
        struct Chunks(Vec<u8>, usize);
        impl Write for Chunks {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.1 += 1;
                self.0.extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let traj = demo_flight(20.0);
        let mut w = Chunks(Vec::new(), 0);
        write_trajectory_csv(&mut w, &traj).unwrap();
        assert!(w.1 > 3, "{} writes", w.1);
        assert_eq!(w.0, legacy_csv(&traj));
    }

    #[test]
    fn replaying_into_csv_writes_what_the_replay_and_the_writer_give() {
        let schedule = parse_rotor_csv(DEMO, "demo.csv").unwrap();
        // Shorter than one batch, exactly one batch, several batches and a partial one.
        for duration_s in [1.0, (BATCH_ROWS - 1) as f64 / 200.0, 30.0] {
            let opts = SimOptions { duration_s, ..SimOptions::default() };
            let integrator = AnyIntegrator::Rk4(Rk4);
            let expected = replay(&Vehicle::paper(), &schedule, &integrator, &opts).unwrap();
            let mut bytes = Vec::new();
            write_trajectory_csv(&mut bytes, &expected).unwrap();
            let mut streamed = Vec::new();
            let traj = replay_csv(&Vehicle::paper(), &schedule, &integrator, &opts, &mut streamed).unwrap();
            assert_eq!(traj, expected, "{duration_s} s");
            assert!(streamed == bytes, "{duration_s} s: the streamed CSV differs");
        }
    }

    #[test]
    fn a_failing_writer_is_reported_after_the_flight() {
        struct Full(usize);
        impl Write for Full {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                if self.0 < b.len() {
                    return Err(std::io::Error::other("disk full"));
                }
                self.0 -= b.len();
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let schedule = parse_rotor_csv(DEMO, "demo.csv").unwrap();
        let opts = SimOptions { duration_s: 60.0, ..SimOptions::default() };
        let err = replay_csv(&Vehicle::paper(), &schedule, &Rk4, &opts, Full(100_000)).unwrap_err();
        assert!(err.to_string().contains("disk full"), "{err}");
    }
}
