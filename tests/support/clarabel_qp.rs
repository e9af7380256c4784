//! The MPC's box QP ([`control_pid::mpc::BoxQp`]) posed for Clarabel, the interior-point solver
//! it is measured against (benches/mpc.rs) and checked with (tests/mpc.rs).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use control_pid::mpc::BoxQp;

/// Clarabel's solution of `qp` (`None` unless it reports solved) and its iterations.
pub fn solve(qp: &BoxQp) -> Option<(Vec<f64>, u32)> {
    let n = qp.len();
    // P: the upper triangle of H, column by column.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            if qp.h[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(qp.h[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    // A z + s = b, s >= 0: z <= ub and -z <= -lb.
    let a = CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b: Vec<f64> = qp.ub.iter().copied().chain(qp.lb.iter().map(|v| -v)).collect();
    let settings = DefaultSettingsBuilder::default().verbose(false).build().expect("valid settings");
    let mut solver =
        DefaultSolver::new(&p, qp.g.as_slice(), &a, &b, &[NonnegativeConeT(2 * n)], settings).ok()?;
    solver.solve();
    (solver.solution.status == SolverStatus::Solved)
        .then(|| (solver.solution.x.clone(), solver.solution.iterations))
}
