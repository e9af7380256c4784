//! Any controller file: the cascade (PID, FOPID, PID+FF), the geometric SE(3) controller, the
//! LQR or the MPC, chosen by the file's top-level `controller` key (absent: a cascade).

use quad_dynamics::Vehicle;
use quad_dynamics::state::StateVector;
use serde::Deserialize;

use crate::cascade::{Cascade, CascadeCommand, CascadeState, RawCascade};
use crate::controller::{Controller, ControllerKind};
use crate::error::ControlError;
use crate::flatness::FlatOutput;
use crate::lqr::{Lqr, LqrState, RawLqr};
use crate::mpc::{Mpc, MpcState, RawMpc};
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
    /// `controller = "mpc"`.
    Mpc(RawMpc),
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
            ControllerKind::Mpc => Self::Mpc(RawMpc::from_toml(text)?),
        })
    }

    /// The file as TOML text.
    pub fn to_toml(&self) -> String {
        let text = match self {
            Self::Cascade(r) => toml::to_string(r),
            Self::Se3(r) => toml::to_string(r),
            Self::Lqr(r) => toml::to_string(r),
            Self::Mpc(r) => toml::to_string(r),
        };
        text.expect("controller files are plain tables of numbers and strings")
    }

    /// Its kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
            Self::Lqr(_) => ControllerKind::Lqr,
            Self::Mpc(_) => ControllerKind::Mpc,
        }
    }

    /// Its `name`.
    pub fn name(&self) -> &str {
        match self {
            Self::Cascade(r) => &r.name,
            Self::Se3(r) => &r.name,
            Self::Lqr(r) => &r.name,
            Self::Mpc(r) => &r.name,
        }
    }

    /// The same controller for another vehicle of like layout: the gains whose outputs are forces
    /// or torques scale with the mass and inertia, so that every loop keeps its bandwidth.
    ///
    /// Cascade: the velocity loop's `kp`, `ki`, `kd` (and output limit) times `m_to / m_from`, the
    /// rate loop's per axis times `J_to / J_from`. LQR: the thrust weight times
    /// `(m_from / m_to)^2`, the torque weights times `(J_from / J_to)^2` (Bryson's rule: the same
    /// largest acceleration). SE(3): unchanged (its gains are per unit mass and inertia). MPC:
    /// unchanged (its weights are on the state and the rotor speeds; its model is the vehicle).
    /// The provenance records the rescaling.
    pub fn rescaled(&self, from: &Vehicle, to: &Vehicle) -> RawController {
        let m = to.mass_kg / from.mass_kg;
        let j = to.inertia.component_div(&from.inertia);
        let mut out = self.clone();
        match &mut out {
            Self::Cascade(r) => {
                let scale = |l: &mut crate::cascade::RawLoop, f: [f64; 3]| {
                    for i in 0..3 {
                        l.kp[i] *= f[i];
                        l.ki[i] *= f[i];
                        l.kd[i] *= f[i];
                        if let Some(lim) = &mut l.output_limit {
                            lim[i] *= f[i];
                        }
                    }
                };
                scale(&mut r.velocity, [m; 3]);
                scale(&mut r.rate, [j.x, j.y, j.z]);
            }
            Self::Se3(_) | Self::Mpc(_) => {}
            Self::Lqr(r) => {
                r.weights.thrust /= m * m;
                for i in 0..3 {
                    r.weights.torque[i] /= j[i] * j[i];
                }
            }
        }
        let (_, provenance) = out.label_mut();
        *provenance = format!(
            "{provenance}; rescaled from vehicle {:?} to {:?} (mass x {m:.4e}, inertia x [{:.4e}, {:.4e}, {:.4e}])",
            from.name, to.name, j.x, j.y, j.z
        );
        out
    }

    /// Its `name` and `provenance`, to be filled in by whoever writes the file.
    pub fn label_mut(&mut self) -> (&mut String, &mut String) {
        match self {
            Self::Cascade(r) => (&mut r.name, &mut r.provenance),
            Self::Se3(r) => (&mut r.name, &mut r.provenance),
            Self::Lqr(r) => (&mut r.name, &mut r.provenance),
            Self::Mpc(r) => (&mut r.name, &mut r.provenance),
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
    /// The model-predictive controller.
    Mpc(Mpc),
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
    /// The MPC's.
    Mpc(MpcState),
}

impl AnyController {
    /// Validates a file of any kind for `vehicle` at tick period `dt_s`.
    pub fn new(raw: RawController, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Ok(match raw {
            RawController::Cascade(r) => Self::Cascade(Cascade::new(r, vehicle, dt_s)?),
            RawController::Se3(r) => Self::Se3(Geometric::new(r, vehicle, dt_s)?),
            RawController::Lqr(r) => Self::Lqr(Lqr::new(r, vehicle, dt_s)?),
            RawController::Mpc(r) => Self::Mpc(Mpc::new(r, vehicle, dt_s)?),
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
            Self::Mpc(c) => RawController::Mpc(c.raw().clone()),
        }
    }

    /// Its kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
            Self::Lqr(_) => ControllerKind::Lqr,
            Self::Mpc(_) => ControllerKind::Mpc,
        }
    }

    /// The `name` of its file.
    pub fn name(&self) -> &str {
        match self {
            Self::Cascade(c) => &c.raw().name,
            Self::Se3(c) => &c.raw().name,
            Self::Lqr(c) => &c.raw().name,
            Self::Mpc(c) => &c.raw().name,
        }
    }

    /// Whether it adds the flatness feedforward of the reference (the MPC's reference is the
    /// flatness state: always).
    pub fn feedforward(&self) -> bool {
        match self {
            Self::Cascade(c) => c.feedforward(),
            Self::Se3(c) => c.feedforward(),
            Self::Lqr(c) => c.feedforward(),
            Self::Mpc(_) => true,
        }
    }

    /// One tick with the reference known ahead: `ahead(s)` is the flat output `s` seconds from
    /// now. The MPC reads its horizon from it; the others read `ahead(0.0)`, exactly as
    /// [`Controller::update`].
    pub fn update_ahead(
        &self,
        state: &mut AnyControllerState,
        ahead: &dyn Fn(f64) -> FlatOutput,
        x: &StateVector,
    ) -> CascadeCommand {
        match (self, state) {
            (Self::Mpc(c), AnyControllerState::Mpc(s)) => c.update_ahead(s, ahead, x),
            (_, state) => self.update(state, &ahead(0.0), x),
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
            Self::Mpc(c) => AnyControllerState::Mpc(c.init(x)),
        }
    }

    fn update(&self, state: &mut AnyControllerState, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        match (self, state) {
            (Self::Cascade(c), AnyControllerState::Cascade(s)) => c.update(s, r, x),
            (Self::Se3(c), AnyControllerState::Se3(s)) => c.update(s, r, x),
            (Self::Lqr(c), AnyControllerState::Lqr(s)) => c.update(s, r, x),
            (Self::Mpc(c), AnyControllerState::Mpc(s)) => c.update(s, r, x),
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
        let err = RawController::from_toml("controller = \"nmpc\"\n").unwrap_err().to_string();
        assert!(err.contains("nmpc") && err.contains("mpc") && err.contains("lqr"), "{err}");
        let mpc = RawController::from_toml(crate::mpc::REFERENCE_MPC_TOML).unwrap();
        assert_eq!(mpc.kind(), ControllerKind::Mpc);
        assert_eq!(RawController::from_toml(&mpc.to_toml()).unwrap(), mpc);
    }

    #[test]
    fn rescaling_scales_the_force_and_torque_gains_and_goes_back() {
        let paper = Vehicle::paper();
        let mut small = paper.clone();
        small.name = "small".into();
        small.mass_kg *= 0.5;
        small.inertia = small.inertia.component_mul(&nalgebra::Vector3::new(0.1, 0.2, 0.4));
        let pid = RawController::from_toml(crate::cascade::REFERENCE_PID_TOML).unwrap();
        let RawController::Cascade(a) = &pid else { unreachable!() };
        let RawController::Cascade(b) = pid.rescaled(&paper, &small) else { unreachable!() };
        assert_eq!(b.position.kp, a.position.kp, "the position loop commands velocities");
        assert_eq!(b.attitude.kp, a.attitude.kp, "the attitude loop commands rates");
        assert_eq!(b.velocity.kp[0], 0.5 * a.velocity.kp[0]);
        assert_eq!(b.velocity.kd[2], 0.5 * a.velocity.kd[2]);
        assert!((b.rate.kp[1] - 0.2 * a.rate.kp[1]).abs() < 1e-15);
        assert!((b.rate.kd[2] - 0.4 * a.rate.kd[2]).abs() < 1e-15);
        assert!(b.provenance.contains("rescaled"), "{}", b.provenance);
        let back = RawController::Cascade(b).rescaled(&small, &paper);
        let RawController::Cascade(c) = back else { unreachable!() };
        for i in 0..3 {
            assert!((c.rate.kp[i] - a.rate.kp[i]).abs() < 1e-12 * a.rate.kp[i].abs().max(1.0));
            assert!((c.velocity.kp[i] - a.velocity.kp[i]).abs() < 1e-12 * a.velocity.kp[i]);
        }
        let lqr =
            RawController::from_toml(include_str!("../../../configs/controllers/lqr-start.toml")).unwrap();
        let RawController::Lqr(l) = lqr.rescaled(&paper, &small) else { unreachable!() };
        assert!((l.weights.thrust - 0.25 * 4.0).abs() < 1e-12, "{}", l.weights.thrust);
        assert!((l.weights.torque[0] - 100.0 * 100.0).abs() < 1e-6, "{}", l.weights.torque[0]);
    }
}
