//! Replay results as files: the trajectory CSV of a rotor-command replay written while the plant
//! flies, and any trajectory as a CSV file, both atomically ([`crate::store`]). The schedule, the
//! replay and the CSV format are flight's ([`flight::replay`]).

use flight::ReplayError;
use flight::replay::{replay_csv, write_trajectory_csv};
use quad_dynamics::{Integrator, RotorSchedule, SimOptions, Trajectory, Vehicle};

/// [`replay_csv`] into a file written atomically ([`crate::store::write_atomically`]): if the
/// simulation stops, its error is returned and no file is left.
pub fn save_replay_csv<I: Integrator>(
    path: &std::path::Path,
    vehicle: &Vehicle,
    schedule: &RotorSchedule,
    integrator: &I,
    opts: &SimOptions,
) -> Result<Trajectory, ReplayError> {
    let mut outcome = None;
    let written =
        crate::store::write_atomically(path, |f| match replay_csv(vehicle, schedule, integrator, opts, f) {
            Ok(traj) => {
                outcome = Some(Ok(traj));
                Ok(())
            }
            Err(ReplayError::Io(e)) => Err(e),
            Err(e) => {
                outcome = Some(Err(e));
                Err(std::io::Error::other("the simulation stopped"))
            }
        });
    match (outcome, written) {
        (Some(Err(e)), _) => Err(e),
        (_, Err(e)) => Err(e.into()),
        (Some(Ok(traj)), Ok(())) => Ok(traj),
        (None, Ok(())) => unreachable!("the file is written only after the flight"),
    }
}

/// Writes a trajectory CSV file atomically ([`crate::store::write_atomically`]).
pub fn save_trajectory_csv(path: &std::path::Path, traj: &Trajectory) -> std::io::Result<()> {
    crate::store::write_atomically(path, |f| write_trajectory_csv(f, traj).map_err(std::io::Error::other))
}

#[cfg(test)]
mod tests {
    use super::*;
    use flight::replay::parse_rotor_csv;
    use quad_dynamics::Rk4;

    const DEMO: &str = include_str!("../../../configs/rotor-speeds/demo.csv");

    #[test]
    fn a_saved_replay_is_the_file_of_its_trajectory_and_a_failed_one_leaves_none() {
        let dir = std::env::temp_dir().join(format!("quadpinn-replay-{}", std::process::id()));
        let path = dir.join("t.csv");
        let schedule = parse_rotor_csv(DEMO, "demo.csv").unwrap();
        let opts = SimOptions { duration_s: 12.0, ..SimOptions::default() };
        let traj = save_replay_csv(&path, &Vehicle::paper(), &schedule, &Rk4, &opts).unwrap();
        let mut bytes = Vec::new();
        write_trajectory_csv(&mut bytes, &traj).unwrap();
        assert!(std::fs::read(&path).unwrap() == bytes);

        let bad = SimOptions { duration_s: -1.0, ..opts };
        let gone = dir.join("bad.csv");
        let err = save_replay_csv(&gone, &Vehicle::paper(), &schedule, &Rk4, &bad).unwrap_err();
        assert!(matches!(err, ReplayError::Dynamics(_)), "{err}");
        assert!(!gone.exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "a temporary file was left");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
