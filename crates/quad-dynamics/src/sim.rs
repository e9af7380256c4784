//! The simulation loop: a controller sampled at a fixed rate with zero-order hold, the plant
//! integrated in substeps, and the recorded trajectory.
//!
//! Timing: ticks at `t_k = k / tick_hz`, `k = 0..=n` with `n = round(duration * tick_hz)`. At each
//! tick the controller sees the state and returns rotor speed commands; the command computed at
//! `t_k` applies from `t_k + latency` on (from `t_k` itself without latency). Before the first
//! command arrives, the rotor speeds of the initial state are held. Between breakpoints the plant
//! is integrated in equal substeps of at most `substep_s`.

use std::collections::VecDeque;

use crate::error::{DynamicsError, Validator};
use crate::integrate::{Integrator, IntegratorMemory, IntegratorStats, OdeState};
use crate::plant::{Plant, Quadcopter, RotorCommand};
use crate::state::{StateVector, idx};
use crate::wind::Wind;

/// Options of the simulation loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Controller rate, Hz (default 200).
    pub tick_hz: f64,
    /// Largest plant substep, s (default 1 ms).
    pub substep_s: f64,
    /// Flight duration, s.
    pub duration_s: f64,
    /// Extra command latency, s (default 0): a command computed at `t_k` applies from `t_k + latency`.
    pub latency_s: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self { tick_hz: 200.0, substep_s: 1e-3, duration_s: 25.2, latency_s: 0.0 }
    }
}

/// Tolerance for comparing tick and breakpoint times, s.
pub(crate) const TIME_EPS: f64 = 1e-9;

/// The slowest controller rate, Hz (a controller slower than once a second flies nothing).
pub const MIN_TICK_HZ: f64 = 1.0;
/// The fastest controller rate a flight may ask for, Hz.
pub const MAX_TICK_HZ: f64 = 1e5;
/// The most ticks one flight may record (each a [`Sample`] of about 230 bytes: 2.3 GB).
pub const MAX_TICKS: f64 = 1e7;
/// The most plant substeps one flight may take (about 4 minutes of RK4 on one core).
pub const MAX_SUBSTEPS: f64 = 1e9;

impl SimOptions {
    /// Checks every option, reporting every invalid one, before any work: the rates, and the size
    /// of the flight against what a machine can do ([`MAX_TICK_HZ`], [`MAX_TICKS`] recorded
    /// ticks, [`MAX_SUBSTEPS`] plant substeps).
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let mut v = Validator::new();
        v.check(
            self.tick_hz.is_finite() && self.tick_hz >= MIN_TICK_HZ && self.tick_hz <= MAX_TICK_HZ,
            "tick_hz",
            self.tick_hz,
            format!("a finite number in [{MIN_TICK_HZ}, {MAX_TICK_HZ:e}] Hz"),
        );
        v.check(
            self.substep_s.is_finite()
                && self.substep_s > 0.0
                && self.substep_s <= 1.0 / self.tick_hz + TIME_EPS,
            "substep_s",
            self.substep_s,
            format!("> 0 and <= the tick period 1 / tick_hz ({} s)", 1.0 / self.tick_hz),
        );
        v.positive("duration_s", self.duration_s);
        v.non_negative("latency_s", self.latency_s);
        if self.duration_s.is_finite() && self.duration_s > 0.0 {
            let ticks = self.duration_s * self.tick_hz;
            v.check(
                ticks.is_nan() || ticks <= MAX_TICKS,
                "tick_hz",
                self.tick_hz,
                format!(
                    "at most {MAX_TICKS:e} ticks per flight: <= {:e} Hz for {} s",
                    MAX_TICKS / self.duration_s,
                    self.duration_s
                ),
            );
            let substeps = self.duration_s / self.substep_s;
            v.check(
                substeps.is_nan() || substeps <= MAX_SUBSTEPS,
                "substep_s",
                self.substep_s,
                format!(
                    "at most {MAX_SUBSTEPS:e} plant substeps per flight: >= {:e} s for {} s",
                    self.duration_s / MAX_SUBSTEPS,
                    self.duration_s
                ),
            );
        }
        v.finish()
    }

    /// Number of tick intervals in the flight.
    pub fn ticks(&self) -> usize {
        (self.duration_s * self.tick_hz).round() as usize
    }

    /// Time of tick `k`.
    pub fn tick_time(&self, k: usize) -> f64 {
        k as f64 / self.tick_hz
    }
}

/// One recorded controller tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Plant state at `t`.
    pub state: StateVector,
    /// Command the controller computed at `t`, rad/s.
    pub command: RotorCommand,
    /// Rotor speeds acting on the body at `t`, rad/s.
    pub rotor_speeds: RotorCommand,
}

/// A recorded flight: one sample per tick from `t = 0` to the end, and the integrator's work.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Samples, in time order.
    pub samples: Vec<Sample>,
    /// Work done by the integrator.
    pub stats: IntegratorStats,
}

/// Flies `plant` from `x0` for `opts.duration_s`, asking `controller(t, state)` for rotor speed
/// commands at every tick. Stops with [`DynamicsError::NonFinite`] (and the time) if the state
/// stops being finite.
pub fn simulate<I, F>(
    plant: &Quadcopter,
    integrator: &I,
    wind: &Wind,
    x0: &StateVector,
    opts: &SimOptions,
    mut controller: F,
) -> Result<Trajectory, DynamicsError>
where
    I: Integrator,
    F: FnMut(f64, &StateVector) -> RotorCommand,
{
    simulate_observed(plant, integrator, wind, x0, opts, |tick| controller(tick.t, tick.state))
}

/// What the controller's side of the loop can see at a tick: the time, the true state and, on
/// demand, the true state derivative under the command acting on the plant just before this tick
/// (for sensors: an accelerometer reads the acceleration, a gyro the rates).
#[derive(Debug, Clone, Copy)]
pub struct Tick<'a> {
    /// Time, s.
    pub t: f64,
    /// True plant state at `t`.
    pub state: &'a StateVector,
    plant: &'a Quadcopter,
    wind: &'a Wind,
    acting: &'a RotorCommand,
}

impl<'a> Tick<'a> {
    /// The tick at `t` of `plant` in state `state` under `wind`, `acting` the command acting on the
    /// plant just before it: what [`simulate_observed`] hands its controller, for a loop stepped
    /// by hand (for example by [`integrate_held`]).
    pub fn new(
        t: f64,
        state: &'a StateVector,
        plant: &'a Quadcopter,
        wind: &'a Wind,
        acting: &'a RotorCommand,
    ) -> Self {
        Self { t, state, plant, wind, acting }
    }

    /// The true state derivative at `t` under the command acting just before the tick.
    pub fn derivative(&self) -> StateVector {
        self.plant.deriv(self.t, self.state, self.acting, self.wind)
    }
}

/// As [`simulate`], with the controller given a [`Tick`] (the state derivative on demand, for
/// sensor models). `simulate` is this with `|tick| controller(tick.t, tick.state)`.
pub fn simulate_observed<I, F>(
    plant: &Quadcopter,
    integrator: &I,
    wind: &Wind,
    x0: &StateVector,
    opts: &SimOptions,
    mut controller: F,
) -> Result<Trajectory, DynamicsError>
where
    I: Integrator,
    F: FnMut(&Tick<'_>) -> RotorCommand,
{
    opts.validate()?;
    let n = opts.ticks();
    let mut x = *x0;
    let mut memory = IntegratorMemory::default();
    let mut samples = Vec::with_capacity(n + 1);
    let mut active: RotorCommand = std::array::from_fn(|i| x0[idx::ROTOR + i]);
    let mut pending: VecDeque<(f64, RotorCommand)> = VecDeque::new();

    for k in 0..=n {
        let t = opts.tick_time(k);
        let command = controller(&Tick { t, state: &x, plant, wind, acting: &active });
        pending.push_back((t + opts.latency_s, command));
        take_due(&mut pending, t, &mut active);
        samples.push(Sample { t, state: x, command, rotor_speeds: plant.rotor_speeds(&x, &active) });
        if k == n {
            break;
        }
        let t_next = opts.tick_time(k + 1);
        let mut seg_start = t;
        loop {
            let (seg_end, switch) = match pending.front() {
                Some(&(ta, _)) if ta < t_next - TIME_EPS => (ta, true),
                _ => (t_next, false),
            };
            integrate_held(
                plant,
                integrator,
                wind,
                &mut x,
                seg_start,
                seg_end,
                opts.substep_s,
                &active,
                &mut memory,
            )?;
            if !switch {
                break;
            }
            active = pending.pop_front().expect("front exists").1;
            seg_start = seg_end;
        }
    }
    Ok(Trajectory { samples, stats: memory.stats })
}

/// Commands due at `t` (their latency passed) take effect, in order: the last of them is `active`
/// (before the state at `t` is recorded).
pub(crate) fn take_due(pending: &mut VecDeque<(f64, RotorCommand)>, t: f64, active: &mut RotorCommand) {
    while let Some(&(ta, c)) = pending.front() {
        if ta > t + TIME_EPS {
            break;
        }
        *active = c;
        pending.pop_front();
    }
}

/// Integrates `plant` from `t0` to `t1` with the command `u` held, in equal substeps of at most
/// `max_h` (the number of substeps `ceil(len / max_h - 1e-9)`, at least one; nothing for an
/// interval of at most 1 ns): exactly what [`simulate`] does between two ticks without latency, so
/// that a caller stepping one tick at a time (a batched or step-by-step simulator) gets the same
/// bits as `simulate` with the same tick times. Stops with [`DynamicsError::NonFinite`] at the
/// substep where the state stops being finite (`x` then holds that state).
#[allow(clippy::too_many_arguments)]
pub fn integrate_held<I: Integrator>(
    plant: &Quadcopter,
    integrator: &I,
    wind: &Wind,
    x: &mut StateVector,
    t0: f64,
    t1: f64,
    max_h: f64,
    u: &RotorCommand,
    memory: &mut IntegratorMemory,
) -> Result<(), DynamicsError> {
    let len = t1 - t0;
    if len <= TIME_EPS {
        return Ok(());
    }
    let steps = ((len / max_h) - 1e-9).ceil().max(1.0) as usize;
    let h = len / steps as f64;
    for j in 0..steps {
        let t = t0 + j as f64 * h;
        *x = integrator.advance(plant, t, x, h, u, wind, memory)?;
        if let Some(component) = x.first_non_finite() {
            return Err(DynamicsError::NonFinite { t_s: t + h, component });
        }
    }
    Ok(())
}

/// Integrates the plant with a fixed input from `t0` over `duration` in steps of `h` (no controller).
pub fn integrate_open_loop<P: Plant, I: Integrator>(
    plant: &P,
    integrator: &I,
    x0: &P::State,
    u: &P::Input,
    d: &P::Disturbance,
    duration: f64,
    h: f64,
) -> Result<P::State, DynamicsError> {
    let steps = (duration / h).round() as usize;
    let mut memory = IntegratorMemory::default();
    let mut x = *x0;
    for k in 0..steps {
        let t = k as f64 * h;
        x = integrator.advance(plant, t, &x, h, u, d, &mut memory)?;
        if let Some(component) = x.first_non_finite() {
            return Err(DynamicsError::NonFinite { t_s: t + h, component });
        }
    }
    Ok(x)
}

/// Piecewise-constant rotor speed commands: row `i` applies from `t_start[i]` (inclusive) until
/// the next row's start. Validated: at least one row, `t_start` finite, non-negative and
/// increasing, speeds finite and non-negative.
#[derive(Debug, Clone, PartialEq)]
pub struct RotorSchedule {
    rows: Vec<(f64, RotorCommand)>,
}

/// A schedule row that failed validation (the index is the row's position, from 0).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("row {row}: {message}")]
pub struct ScheduleError {
    /// Index of the row, from 0.
    pub row: usize,
    /// What is wrong, with the allowed range.
    pub message: String,
}

impl RotorSchedule {
    /// Validates rows `(t_start, [w1, w2, w3, w4])`.
    pub fn new(rows: Vec<(f64, RotorCommand)>) -> Result<Self, ScheduleError> {
        if rows.is_empty() {
            return Err(ScheduleError { row: 0, message: "the schedule has no rows".into() });
        }
        for (i, (t, w)) in rows.iter().enumerate() {
            if !(t.is_finite() && *t >= 0.0) {
                return Err(ScheduleError {
                    row: i,
                    message: format!("t_start = {t}: expected a finite time >= 0"),
                });
            }
            if i > 0 && *t <= rows[i - 1].0 {
                return Err(ScheduleError {
                    row: i,
                    message: format!(
                        "t_start = {t} does not increase (previous row: {}): expected > {}",
                        rows[i - 1].0,
                        rows[i - 1].0
                    ),
                });
            }
            for (m, wi) in w.iter().enumerate() {
                if !(wi.is_finite() && *wi >= 0.0) {
                    return Err(ScheduleError {
                        row: i,
                        message: format!("w{} = {wi}: expected a finite rotor speed >= 0 rad/s", m + 1),
                    });
                }
            }
        }
        Ok(Self { rows })
    }

    /// The rows.
    pub fn rows(&self) -> &[(f64, RotorCommand)] {
        &self.rows
    }

    /// The command in force at `t`: the last row whose start is at or before `t` (within 1e-9 s,
    /// so that tick times with floating rounding select the intended row); the first row before it.
    pub fn at(&self, t: f64) -> RotorCommand {
        let i = self.rows.partition_point(|(ts, _)| *ts <= t + TIME_EPS);
        self.rows[i.saturating_sub(1)].1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::Rk4;
    use crate::params::Vehicle;
    use nalgebra::Vector3;

    #[test]
    fn schedule_lookup_is_robust_to_rounding() {
        let s = RotorSchedule::new(vec![(0.0, [1.0; 4]), (0.3, [2.0; 4])]).unwrap();
        assert_eq!(s.at(0.1 + 0.2)[0], 2.0); // 0.30000000000000004 and 0.3
        assert_eq!(s.at(60.0 * (1.0 / 200.0))[0], 2.0); // 0.3 from tick arithmetic
        assert_eq!(s.at(0.299)[0], 1.0);
    }

    #[test]
    fn schedule_errors_name_the_row() {
        let e = RotorSchedule::new(vec![(0.0, [1.0; 4]), (0.0, [1.0; 4])]).unwrap_err();
        assert_eq!(e.row, 1);
        let e = RotorSchedule::new(vec![(0.0, [1.0, -1.0, 1.0, 1.0])]).unwrap_err();
        assert!(e.message.contains("w2") && e.message.contains(">= 0"), "{e}");
    }

    #[test]
    fn records_every_tick_and_applies_latency() {
        let plant = Quadcopter::new(Vehicle::paper());
        let x0 = plant.hover_state(Vector3::zeros());
        let h = plant.vehicle().hover_speed();
        let opts = SimOptions { duration_s: 0.1, latency_s: 0.0125, ..SimOptions::default() };
        let traj = simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |t, _| {
            if t >= 0.02 - 1e-9 { [h + 50.0; 4] } else { [h; 4] }
        })
        .unwrap();
        assert_eq!(traj.samples.len(), 21);
        assert_eq!(traj.samples[20].t, 0.1);
        // The step commanded at 0.02 s takes effect at 0.0325 s: the rotors are still at hover at 0.03 s.
        let r6 = traj.samples[6].state[idx::ROTOR];
        let r7 = traj.samples[7].state[idx::ROTOR];
        assert_eq!(r6, h, "no response before the latency");
        assert!(r7 > h, "responds after the latency");
    }

    #[test]
    fn flights_beyond_the_machine_are_refused_before_any_work() {
        let opts = |tick_hz, substep_s| SimOptions { tick_hz, substep_s, duration_s: 25.2, latency_s: 0.0 };
        let err = opts(1e12, 1e-13).validate().unwrap_err().to_string();
        assert!(err.contains("tick_hz") && err.contains("1e5"), "{err}");
        let err = opts(200.0, 1e-12).validate().unwrap_err().to_string();
        assert!(err.contains("substep_s") && err.contains("1e9 plant substeps"), "{err}");
        let err = SimOptions { duration_s: 1e6, ..SimOptions::default() }.validate().unwrap_err().to_string();
        assert!(err.contains("1e7 ticks"), "{err}");
        assert!(SimOptions::default().validate().is_ok());
    }

    #[test]
    fn bad_options_named() {
        let err = SimOptions { tick_hz: 0.0, substep_s: -1.0, duration_s: f64::NAN, latency_s: -1.0 }
            .validate()
            .unwrap_err()
            .to_string();
        for f in ["tick_hz", "substep_s", "duration_s", "latency_s"] {
            assert!(err.contains(f), "{err}");
        }
    }
}
