//! Any controller file: the cascade (PID, FOPID, PID+FF), the geometric SE(3) controller or the
//! LQR, chosen by the file's top-level `controller` key (absent: a cascade).

use quad_dynamics::Vehicle;
use quad_dynamics::state::StateVector;
use serde::Deserialize;

use crate::cascade::{Cascade, CascadeCommand, CascadeState, RawCascade};
use crate::controller::{Controller, ControllerKind};
use crate::error::ControlError;
use crate::flatness::FlatOutput;
use crate::lqr::{Lqr, LqrState, RawLqr};
use crate::se3::{Geometric, RawGeometric, Se3State};

/// A controller file as written, of any kind.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per flight or file, never in a hot array
pub enum RawController {
    /// `controller = "cascade"` (or no key).
    Cascade(RawCascade),
    /// `controller = "se3"`.
    Se3(RawGeometric),
    /// `controller = "lqr"`.
    Lqr(RawLqr),
}

#[derive(Deserialize)]
struct Peek {
    #[serde(default)]
    controller: ControllerKind,
}

impl RawController {
    /// Parses TOML text: the `controller` key picks the kind, then the whole file is read as that
    /// kind (unknown keys refused).
    pub fn from_toml(text: &str) -> Result<Self, ControlError> {
        Ok(match toml::from_str::<Peek>(text)?.controller {
            ControllerKind::Cascade => Self::Cascade(RawCascade::from_toml(text)?),
            ControllerKind::Se3 => Self::Se3(RawGeometric::from_toml(text)?),
            ControllerKind::Lqr => Self::Lqr(RawLqr::from_toml(text)?),
        })
    }

    /// The file as TOML text.
    pub fn to_toml(&self) -> String {
        let text = match self {
            Self::Cascade(r) => toml::to_string(r),
            Self::Se3(r) => toml::to_string(r),
            Self::Lqr(r) => toml::to_string(r),
        };
        text.expect("controller files are plain tables of numbers and strings")
    }

    /// Its kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
            Self::Lqr(_) => ControllerKind::Lqr,
        }
    }

    /// Its `name`.
    pub fn name(&self) -> &str {
        match self {
            Self::Cascade(r) => &r.name,
            Self::Se3(r) => &r.name,
            Self::Lqr(r) => &r.name,
        }
    }

    /// Its `name` and `provenance`, to be filled in by whoever writes the file.
    pub fn label_mut(&mut self) -> (&mut String, &mut String) {
        match self {
            Self::Cascade(r) => (&mut r.name, &mut r.provenance),
            Self::Se3(r) => (&mut r.name, &mut r.provenance),
            Self::Lqr(r) => (&mut r.name, &mut r.provenance),
        }
    }
}

/// A validated controller of any kind, for one vehicle and tick rate.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per flight, held by value in the loop
pub enum AnyController {
    /// The PID / FOPID / PID+FF cascade.
    Cascade(Cascade),
    /// The geometric SE(3) controller.
    Se3(Geometric),
    /// The LQR about hover.
    Lqr(Lqr),
}

/// The state of an [`AnyController`].
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per flight, held by value in the loop
pub enum AnyControllerState {
    /// A cascade's.
    Cascade(CascadeState),
    /// The geometric controller's.
    Se3(Se3State),
    /// The LQR's.
    Lqr(LqrState),
}

impl AnyController {
    /// Validates a file of any kind for `vehicle` at tick period `dt_s`.
    pub fn new(raw: RawController, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Ok(match raw {
            RawController::Cascade(r) => Self::Cascade(Cascade::new(r, vehicle, dt_s)?),
            RawController::Se3(r) => Self::Se3(Geometric::new(r, vehicle, dt_s)?),
            RawController::Lqr(r) => Self::Lqr(Lqr::new(r, vehicle, dt_s)?),
        })
    }

    /// Parses and validates a controller file of any kind.
    pub fn from_toml(text: &str, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::new(RawController::from_toml(text)?, vehicle, dt_s)
    }

    /// The file it was built from.
    pub fn raw(&self) -> RawController {
        match self {
            Self::Cascade(c) => RawController::Cascade(c.raw().clone()),
            Self::Se3(c) => RawController::Se3(c.raw().clone()),
            Self::Lqr(c) => RawController::Lqr(c.raw().clone()),
        }
    }

    /// Its kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
            Self::Lqr(_) => ControllerKind::Lqr,
        }
    }

    /// The `name` of its file.
    pub fn name(&self) -> &str {
        match self {
            Self::Cascade(c) => &c.raw().name,
            Self::Se3(c) => &c.raw().name,
            Self::Lqr(c) => &c.raw().name,
        }
    }

    /// Whether it adds the flatness feedforward of the reference.
    pub fn feedforward(&self) -> bool {
        match self {
            Self::Cascade(c) => c.feedforward(),
            Self::Se3(c) => c.feedforward(),
            Self::Lqr(c) => c.feedforward(),
        }
    }

    /// The cascade, if it is one (the PINN controller closes a cascade).
    pub fn as_cascade(&self) -> Option<&Cascade> {
        match self {
            Self::Cascade(c) => Some(c),
            _ => None,
        }
    }
}

impl Controller for AnyController {
    type Reference = FlatOutput;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = AnyControllerState;

    fn init(&self, x: &StateVector) -> AnyControllerState {
        match self {
            Self::Cascade(c) => AnyControllerState::Cascade(c.init(x)),
            Self::Se3(c) => AnyControllerState::Se3(c.init(x)),
            Self::Lqr(c) => AnyControllerState::Lqr(c.init(x)),
        }
    }

    fn update(&self, state: &mut AnyControllerState, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        match (self, state) {
            (Self::Cascade(c), AnyControllerState::Cascade(s)) => c.update(s, r, x),
            (Self::Se3(c), AnyControllerState::Se3(s)) => c.update(s, r, x),
            (Self::Lqr(c), AnyControllerState::Lqr(s)) => c.update(s, r, x),
            _ => panic!(
                "controller and state variants differ: the state must come from this controller's init"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controller_key_picks_the_kind_and_unknown_kinds_are_named() {
        let cascade = RawController::from_toml(crate::cascade::REFERENCE_PID_TOML).unwrap();
        assert_eq!(cascade.kind(), ControllerKind::Cascade);
        let se3 =
            RawController::from_toml(include_str!("../../../configs/controllers/se3-start.toml")).unwrap();
        assert_eq!(se3.kind(), ControllerKind::Se3);
        assert_eq!(RawController::from_toml(&se3.to_toml()).unwrap(), se3, "written files read back");
        assert_eq!(RawController::from_toml(&cascade.to_toml()).unwrap(), cascade);
        let err = RawController::from_toml("controller = \"mpc\"\n").unwrap_err().to_string();
        assert!(err.contains("mpc") && err.contains("se3") && err.contains("lqr"), "{err}");
    }
}
