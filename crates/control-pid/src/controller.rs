//! The `Controller` trait and the scalar loop controllers chosen by config.

use crate::fopid::{FoPid, FoPidState};
use crate::pid::{Pid, PidState};

/// A discrete-time controller: reference and measurement in, command out.
///
/// Parameters are validated at construction and never change (`&self`); what changes from one
/// sample to the next lives in [`Controller::State`], created by [`Controller::init`]. A grid clones
/// one controller per run (`Clone + Send`).
pub trait Controller: Clone + Send {
    /// What the controller is asked to follow.
    type Reference;
    /// What it measures.
    type Measurement;
    /// What it commands.
    type Command;
    /// Its history (integrators, filters, memories).
    type State: Clone + Send;

    /// The state at rest with the given first measurement (no derivative kick, zero integral).
    fn init(&self, measurement: &Self::Measurement) -> Self::State;

    /// One sample: the command for `reference` given `measurement`, updating `state`.
    fn update(
        &self,
        state: &mut Self::State,
        reference: &Self::Reference,
        measurement: &Self::Measurement,
    ) -> Self::Command;

    /// Back to rest at `measurement`.
    fn reset(&self, state: &mut Self::State, measurement: &Self::Measurement) {
        *state = self.init(measurement);
    }
}

/// Which controller a controller file describes: its top-level `controller` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The PID / FOPID / PID+FF cascade ([`crate::Cascade`]); files without the key are cascades.
    #[default]
    Cascade,
    /// The geometric tracking controller on SE(3) ([`crate::Geometric`]).
    Se3,
    /// The LQR about hover ([`crate::Lqr`]).
    Lqr,
    /// Nonlinear model-predictive control ([`crate::Mpc`]).
    Mpc,
}

impl ControllerKind {
    /// The file's `controller` value.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Cascade => "cascade",
            Self::Se3 => "se3",
            Self::Lqr => "lqr",
            Self::Mpc => "mpc",
        }
    }

    /// Whether this is the default kind (kept out of written cascade files).
    pub fn is_cascade(&self) -> bool {
        *self == Self::Cascade
    }
}

/// The reference of a scalar loop: the setpoint and a feedforward added to the output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// Setpoint `r`.
    pub value: f64,
    /// Feedforward added to the output before saturation.
    pub feedforward: f64,
}

impl From<f64> for Setpoint {
    fn from(value: f64) -> Self {
        Self { value, feedforward: 0.0 }
    }
}

/// A scalar loop controller chosen by config.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopController {
    /// Integer-order PID.
    Pid(Pid),
    /// Fractional-order PID.
    FoPid(FoPid),
}

/// The state of a [`LoopController`].
#[derive(Debug, Clone, PartialEq)]
pub enum LoopState {
    /// A PID's.
    Pid(PidState),
    /// A FoPid's.
    FoPid(FoPidState),
}

impl Controller for LoopController {
    type Reference = Setpoint;
    type Measurement = f64;
    type Command = f64;
    type State = LoopState;

    fn init(&self, y: &f64) -> LoopState {
        match self {
            Self::Pid(c) => LoopState::Pid(c.init(y)),
            Self::FoPid(c) => LoopState::FoPid(c.init(y)),
        }
    }

    fn update(&self, state: &mut LoopState, r: &Setpoint, y: &f64) -> f64 {
        match (self, state) {
            (Self::Pid(c), LoopState::Pid(s)) => c.update(s, r, y),
            (Self::FoPid(c), LoopState::FoPid(s)) => c.update(s, r, y),
            _ => panic!(
                "controller and state variants differ: the state must come from this controller's init"
            ),
        }
    }
}
