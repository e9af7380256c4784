//! The controller files bundled with the program (configs/controllers/, compiled in) and the
//! resolution of a controller name, bundled or a path, into a validated controller for a vehicle.

use control_pid::{AnyController, Cascade};
use quad_dynamics::Vehicle;

use crate::RunError;

/// The controller files bundled with the program, by name.
pub const BUNDLED_CONTROLLERS: [(&str, &str); 17] = [
    ("pid-reference", include_str!("../../../configs/controllers/pid-reference.toml")),
    ("pid-tuned", include_str!("../../../configs/controllers/pid-tuned.toml")),
    ("fopid-start", include_str!("../../../configs/controllers/fopid-start.toml")),
    ("fopid-tuned", include_str!("../../../configs/controllers/fopid-tuned.toml")),
    ("pidff-reference", include_str!("../../../configs/controllers/pidff-reference.toml")),
    ("pidff-tuned", include_str!("../../../configs/controllers/pidff-tuned.toml")),
    ("pid-realistic", include_str!("../../../configs/controllers/pid-realistic.toml")),
    ("pidff-realistic", include_str!("../../../configs/controllers/pidff-realistic.toml")),
    ("se3-start", include_str!("../../../configs/controllers/se3-start.toml")),
    ("se3-tuned", include_str!("../../../configs/controllers/se3-tuned.toml")),
    ("se3-realistic", include_str!("../../../configs/controllers/se3-realistic.toml")),
    ("lqr-start", include_str!("../../../configs/controllers/lqr-start.toml")),
    ("lqr-tuned", include_str!("../../../configs/controllers/lqr-tuned.toml")),
    ("lqr-realistic", include_str!("../../../configs/controllers/lqr-realistic.toml")),
    ("mpc-start", include_str!("../../../configs/controllers/mpc-start.toml")),
    ("mpc-realistic", include_str!("../../../configs/controllers/mpc-realistic.toml")),
    ("mpc-offset-free", include_str!("../../../configs/controllers/mpc-offset-free.toml")),
];

/// The text of a controller by bundled name, or read from a path (the caller does the IO).
pub fn bundled_controller(name: &str) -> Option<&'static str> {
    BUNDLED_CONTROLLERS.iter().find(|b| b.0 == name).map(|b| b.1)
}

/// The controller file `name` (bundled, or a path whose text `read` gives) for `vehicle` at the
/// controller period `dt`.
pub fn resolve_controller(
    name: &str,
    vehicle: &Vehicle,
    dt: f64,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<AnyController, RunError> {
    let text = bundled_controller(name).map(str::to_string).or_else(|| read(name)).ok_or_else(|| {
        RunError::UnknownController { name: name.into(), known: BUNDLED_CONTROLLERS.map(|b| b.0).join(", ") }
    })?;
    AnyController::from_toml(&text, vehicle, dt)
        .map_err(|source| RunError::Controller { name: name.into(), source })
}

/// As [`resolve_controller`], for the cascade a PINN controller closes (another kind is refused).
pub fn resolve_cascade(
    name: &str,
    vehicle: &Vehicle,
    dt: f64,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<Cascade, RunError> {
    match resolve_controller(name, vehicle, dt, read)? {
        AnyController::Cascade(c) => Ok(c),
        other => Err(RunError::NotACascade { name: name.into(), kind: other.kind() }),
    }
}
