//! The MPC's QP against a maintained solver: the active-set answer of a tick whose rotors
//! saturate is Clarabel's (interior point), to Clarabel's tolerance.

mod support {
    pub mod clarabel_qp;
}

use control_pid::mpc::{Bound, REFERENCE_MPC_TOML, extrapolate};
use control_pid::{Controller, FlatOutput, Mpc};
use nalgebra::{DVector, Vector3};
use quad_dynamics::{Quadcopter, Vehicle};

#[test]
fn the_active_set_answer_is_clarabels() {
    let vehicle = Vehicle::paper();
    let mpc = Mpc::from_toml(REFERENCE_MPC_TOML, &vehicle, 0.005).unwrap();
    let hover = Quadcopter::new(vehicle).hover_state(Vector3::new(0.0, 0.0, 1.0));
    let step = FlatOutput { position: Vector3::new(1.0, -0.5, 1.5), ..FlatOutput::default() };
    let qp = mpc.next_qp(&mpc.init(&hover), &|a| extrapolate(&step, a), &hover);
    let ours = qp.solve(&[], 1000);
    assert!(ours.converged && ours.working.iter().any(|b| *b != Bound::Free));
    let (z, _) = support::clarabel_qp::solve(&qp).expect("Clarabel solves it");
    let z = DVector::from_vec(z);
    let (f_ours, f_theirs) = (qp.objective(&ours.z), qp.objective(&z));
    assert!(f_ours <= f_theirs + 1e-9 * f_ours.abs(), "{f_ours} against Clarabel's {f_theirs}");
    assert!((f_ours - f_theirs).abs() < 1e-6 * f_ours.abs(), "{f_ours} against {f_theirs}");
    assert!((&ours.z - &z).amax() < 0.05, "{} rad/s apart", (&ours.z - &z).amax());
    assert!(qp.kkt_residual(&ours.z) < 1e-9 * qp.g.amax());
}
