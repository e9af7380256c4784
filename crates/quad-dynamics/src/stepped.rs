//! Plants that advance in steps of their own: discrete-time models (a model identified or learned
//! on a log's 100 Hz grid, with a memory of past commands) in the state layout of [`crate::state`].
//!
//! [`crate::Plant`] is a vector field `x' = f(t, x, u, d)` that any integrator advances at any
//! step. A model learned on flight logs is not: it was fitted with one discretisation on one grid
//! and reads a history of commands (motor and command delays), so it can only be stepped on that
//! grid. [`SteppedPlant`] is what such a model offers: the vehicle it stands for (the rotor limits,
//! the vehicle controllers are built for) and, per flight, a [`PlantRun`] holding the model's
//! memory that advances one step with a command held. [`simulate_stepped`] flies one with a
//! controller as [`crate::simulate`] flies a [`crate::Quadcopter`]: a tick per step, the command
//! of a tick held over the step that follows it (after the latency, rounded up to whole steps).
//!
//! Implementations live above this crate (the sysid crate's learned Crazyflie models); this crate
//! only knows the trait.
//!
//! ```
//! use quad_dynamics::state::{QuadState, idx};
//! use quad_dynamics::stepped::{PlantRun, SteppedPlant, simulate_stepped};
//! use quad_dynamics::{DynamicsError, RotorCommand, SimOptions, StateVector, Vehicle};
//! use nalgebra::Vector3;
//!
//! /// A toy: the height follows the mean rotor speed's thrust, Euler-stepped at 100 Hz.
//! struct Heave(Vehicle);
//! struct HeaveRun<'a> { v: &'a Vehicle, x: StateVector }
//! impl SteppedPlant for Heave {
//!     fn vehicle(&self) -> &Vehicle { &self.0 }
//!     fn step_s(&self) -> f64 { 0.01 }
//!     fn start(&self, x0: &StateVector) -> Result<Box<dyn PlantRun + '_>, DynamicsError> {
//!         Ok(Box::new(HeaveRun { v: &self.0, x: *x0 }))
//!     }
//! }
//! impl PlantRun for HeaveRun<'_> {
//!     fn step(&mut self, u: &RotorCommand) -> Result<StateVector, DynamicsError> {
//!         let thrust: f64 = u.iter().map(|w| self.v.thrust_coeff * w * w).sum();
//!         self.x[idx::VEL + 2] += 0.01 * (thrust / self.v.mass_kg - self.v.gravity);
//!         self.x[idx::POS + 2] += 0.01 * self.x[idx::VEL + 2];
//!         Ok(self.x)
//!     }
//! }
//!
//! let plant = Heave(Vehicle::paper());
//! let hover = plant.0.hover_speed();
//! let x0 = QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), hover).to_vector();
//! let opts = SimOptions { tick_hz: 100.0, duration_s: 1.0, ..SimOptions::default() };
//! let rec = simulate_stepped(&plant, &x0, &opts, |_, _| [hover; 4])?;
//! assert_eq!(rec.samples.len(), 101);
//! assert!((rec.samples[100].state[idx::POS + 2] - 1.0).abs() < 1e-9); // hover holds
//! # Ok::<(), DynamicsError>(())
//! ```

use std::collections::VecDeque;

use crate::error::{DynamicsError, Validator};
use crate::integrate::OdeState;
use crate::params::Vehicle;
use crate::plant::RotorCommand;
use crate::sim::{Sample, SimOptions, Trajectory, take_due};
use crate::state::{StateVector, idx};

/// Relative tolerance between a flight's tick period and a stepped plant's step.
const STEP_TOLERANCE: f64 = 1e-9;

/// A plant advanced in steps of its own (see the module docs).
pub trait SteppedPlant {
    /// The vehicle the model stands for: rotor speed limits, mass and geometry the controllers are
    /// built for, the hover state.
    fn vehicle(&self) -> &Vehicle;
    /// The model's step, s: the only tick period it can fly at.
    fn step_s(&self) -> f64;
    /// A flight of the model from `x0` (the model's memory starts in steady state there).
    ///
    /// # Errors
    /// A start state the model cannot take (non-finite, or outside what it knows).
    fn start(&self, x0: &StateVector) -> Result<Box<dyn PlantRun + '_>, DynamicsError>;
}

/// One flight of a [`SteppedPlant`]: its state and memory.
pub trait PlantRun {
    /// Advances one step with the rotor speed command `u` (rad/s) held; returns the state after
    /// it, in the layout of [`crate::state`] (rotor speeds in `idx::ROTOR..`: those acting).
    /// [`simulate_stepped`] stops with [`DynamicsError::NonFinite`] when it is not finite.
    ///
    /// # Errors
    /// Whatever the model cannot do from there.
    fn step(&mut self, u: &RotorCommand) -> Result<StateVector, DynamicsError>;
}

/// Checks that `opts` can fly `plant`: the options valid and the tick period the plant's step.
///
/// # Errors
/// The invalid options, or `tick_hz` named with the one rate the plant allows.
pub fn check_options(plant: &dyn SteppedPlant, opts: &SimOptions) -> Result<(), DynamicsError> {
    opts.validate()?;
    let step = plant.step_s();
    let mut v = Validator::new();
    v.check(
        (1.0 / opts.tick_hz - step).abs() <= STEP_TOLERANCE * step,
        "tick_hz",
        opts.tick_hz,
        format!("{} Hz: a stepped (identified or learned) plant flies at its own step, {step} s", 1.0 / step),
    );
    v.finish()
}

/// Flies `plant` from `x0` for `opts.duration_s` with `controller(t, state)` asked at every tick;
/// one tick per model step (`opts.tick_hz` must be `1 / step_s`, [`check_options`]; `substep_s` is
/// not used). A command computed at `t_k` acts from the first tick at or after `t_k + latency`
/// (latency rounded up to whole steps); before the first command acts the rotor speeds of `x0` are
/// held. The trajectory's integrator statistics count one evaluation per step.
///
/// # Errors
/// Invalid options, a start the model refuses, or [`DynamicsError::NonFinite`] at the step where
/// the state stopped being finite.
pub fn simulate_stepped<F>(
    plant: &dyn SteppedPlant,
    x0: &StateVector,
    opts: &SimOptions,
    mut controller: F,
) -> Result<Trajectory, DynamicsError>
where
    F: FnMut(f64, &StateVector) -> RotorCommand,
{
    check_options(plant, opts)?;
    let n = opts.ticks();
    let mut run = plant.start(x0)?;
    let mut x = *x0;
    let mut samples = Vec::with_capacity(n + 1);
    let mut active: RotorCommand = std::array::from_fn(|i| x0[idx::ROTOR + i]);
    let mut pending: VecDeque<(f64, RotorCommand)> = VecDeque::new();
    let (lo, hi) = (plant.vehicle().speed_min, plant.vehicle().speed_max);
    let mut trajectory = Trajectory::default();
    for k in 0..=n {
        let t = opts.tick_time(k);
        let command = controller(t, &x);
        pending.push_back((t + opts.latency_s, command));
        take_due(&mut pending, t, &mut active);
        let rotor_speeds = std::array::from_fn(|i| x[idx::ROTOR + i].clamp(lo, hi));
        samples.push(Sample { t, state: x, command, rotor_speeds });
        if k == n {
            break;
        }
        x = run.step(&active)?;
        // The loop judges finiteness (and gives the time), not each plant.
        if let Some(component) = x.first_non_finite() {
            return Err(DynamicsError::NonFinite { t_s: opts.tick_time(k + 1), component });
        }
        trajectory.stats.evaluations += 1;
        trajectory.stats.accepted += 1;
    }
    trajectory.samples = samples;
    Ok(trajectory)
}
