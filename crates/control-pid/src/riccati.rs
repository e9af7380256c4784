//! The continuous algebraic Riccati equation (CARE) and the LQR gain.
//!
//! For `x' = A x + B u` and the cost `integral of (x^T Q x + u^T R u) dt` (`Q` symmetric positive
//! semidefinite, `R` symmetric positive definite), the optimal feedback is `u = -K x` with
//!
//! ```text
//! K = R^-1 B^T P,      A^T P + P A - P G P + Q = 0,      G = B R^-1 B^T
//! ```
//! and `P` the stabilising solution: the symmetric one with `A - G P` Hurwitz. It exists and is
//! unique when `(A, B)` is stabilisable and `(Q, A)` detectable.
//!
//! ## Method
//!
//! **Hamiltonian.** With
//!
//! ```text
//!       [  A   -G  ]                 [ I ]   [ I ]
//!   H = [          ]      one has  H [   ] = [   ] (A - G P)   exactly when P solves the CARE,
//!       [ -Q  -A^T ]                 [ P ]   [ P ]
//! ```
//! so the columns of `[I; P]` span the invariant subspace of `H` that belongs to the eigenvalues of
//! `A - G P`. `H` is Hamiltonian (`J H` symmetric for `J = [[0, I], [-I, 0]]`): its eigenvalues
//! come in pairs `lambda, -lambda`. Under the two conditions above none lies on the imaginary axis
//! and the stabilising `P` is the one whose `[I; P]` spans the *stable* invariant subspace (the `n`
//! eigenvalues with negative real part).
//!
//! **Why the sign function.** `sign(H) = W` has the same invariant subspaces as `H`, with
//! eigenvalue `-1` on the stable one and `+1` on the anti-stable one, so `(W + I) [I; P] = 0`:
//!
//! ```text
//!   [ W12     ]         [ W11 + I ]
//!   [         ] P  =  - [         ]       (2n x n, consistent; least squares by Householder QR)
//!   [ W22 + I ]         [ W21     ]
//! ```
//! No eigenvectors (ill-conditioned for clustered eigenvalues) and no ordered Schur form are needed:
//! only matrix inverses. The Newton iteration `Z_0 = H`, `Z_(k+1) = (Z_k / c_k + c_k Z_k^-1) / 2`
//! converges quadratically to `W` once close; far from it, the determinant scaling
//! `c_k = |det Z_k|^(1 / 2n)` (Byers 1987, "Solving the algebraic Riccati equation with the matrix
//! sign function", Linear Algebra Appl. 85) brings the eigenvalues' geometric mean to modulus one
//! and removes the long linear phase of the unscaled iteration. The scaling is switched off once
//! the relative change is below 1e-2 (it would only disturb the quadratic phase). Eigenvalues on
//! (or numerically at) the imaginary axis make the iteration fail to converge or an iterate
//! singular: that is reported as [`RiccatiError::ImaginaryAxis`]. When the stable subspace is not
//! of the form `[I; P]` (for example an unstabilisable mode whose eigenvalue is mirrored by the
//! Hamiltonian), `[W12; W22 + I]` is rank deficient: [`RiccatiError::NotStabilisable`].
//!
//! **Refinement.** The sign function is accurate to roughly `cond * eps`. One or two
//! Newton-Kleinman steps in correction form then polish `P`: with the residual
//! `Res(P) = A^T P + P A - P G P + Q` and `A_c = A - G P`, solve the Lyapunov equation
//!
//! ```text
//!   A_c^T X + X A_c = -Res(P),      P <- sym(P + X)
//! ```
//! (Newton's method on the CARE: `X -> A_c^T X + X A_c` is its derivative at `P`). The Lyapunov
//! equation is solved in Kronecker form, `(I (x) A_c^T + A_c^T (x) I) vec X = -vec Res` by LU
//! (`n^2` unknowns: 225 for the 15 states of the LQI about hover). A step is kept only if it
//! lowers the residual's Frobenius norm.
//!
//! **Checks.** Inputs: shapes, finiteness, `R` symmetric positive definite (Cholesky), `Q`
//! symmetric positive semidefinite. Output: `P` finite, `A - B K` Hurwitz (every eigenvalue's real
//! part `< 0`), and the relative residual
//! `|Res|_F / (|Q|_F + 2 |A^T P|_F + |P G P|_F)` at most [`RESIDUAL_TOLERANCE`].

use nalgebra::{Cholesky, DMatrix, DVector};
use thiserror::Error;

/// Largest accepted relative residual `|Res|_F / (|Q|_F + 2 |A^T P|_F + |P G P|_F)`.
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;

/// Most iterations of the sign function before giving up.
const MAX_SIGN_ITERATIONS: usize = 100;
/// Relative change of the sign iteration at which it has converged.
const SIGN_TOLERANCE: f64 = 1e-13;
/// Below this relative change the determinant scaling is switched off.
const UNSCALED_BELOW: f64 = 1e-2;
/// Newton-Kleinman refinement steps at most.
const NEWTON_STEPS: usize = 2;

/// Why a CARE could not be solved.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RiccatiError {
    /// A matrix has the wrong shape.
    #[error("{name} is {rows}x{cols}: expected {expected}")]
    Shape {
        /// Which matrix (`A`, `B`, `Q`, `R`, `P`).
        name: &'static str,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
        /// The shape it must have.
        expected: String,
    },
    /// A matrix has a NaN or infinite entry.
    #[error("{name} has a non-finite entry")]
    NonFinite {
        /// Which matrix.
        name: &'static str,
    },
    /// `Q` or `R` is not symmetric.
    #[error("{name} is not symmetric (largest |{name} - {name}^T| entry {asymmetry:e})")]
    NotSymmetric {
        /// Which matrix.
        name: &'static str,
        /// Largest entry of `|M - M^T|`.
        asymmetry: f64,
    },
    /// `R` is not positive definite or `Q` not positive semidefinite.
    #[error("{name} is not {expected}: {detail}")]
    NotPositiveDefinite {
        /// Which matrix.
        name: &'static str,
        /// `"positive definite"` or `"positive semidefinite"`.
        expected: &'static str,
        /// What was found.
        detail: String,
    },
    /// The Hamiltonian has eigenvalues on (or numerically at) the imaginary axis: the sign
    /// iteration did not converge or hit a singular iterate.
    #[error(
        "the Hamiltonian has eigenvalues on or near the imaginary axis ({detail} after {iterations} \
         sign iterations): (A, B) is not stabilisable or (Q, A) not detectable"
    )]
    ImaginaryAxis {
        /// Iterations done.
        iterations: usize,
        /// What happened (last relative change, or a singular iterate).
        detail: String,
    },
    /// There is no stabilising solution: the stable subspace of the Hamiltonian is not a graph
    /// `[I; P]`, or the closed loop `A - B K` is not Hurwitz.
    #[error("no stabilising solution: {reason}: (A, B) is not stabilisable or (Q, A) not detectable")]
    NotStabilisable {
        /// What was found.
        reason: String,
    },
    /// The solution does not satisfy the equation to the tolerance.
    #[error("the CARE residual {residual:e} (relative) exceeds {tolerance:e}")]
    ResidualTooLarge {
        /// Relative residual reached.
        residual: f64,
        /// [`RESIDUAL_TOLERANCE`].
        tolerance: f64,
    },
}

fn shape(
    name: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
    expected: impl Into<String>,
) -> Result<(), RiccatiError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(RiccatiError::Shape {
            name,
            rows: m.nrows(),
            cols: m.ncols(),
            expected: expected.into(),
        });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(RiccatiError::NonFinite { name });
    }
    Ok(())
}

fn symmetric(name: &'static str, m: &DMatrix<f64>) -> Result<(), RiccatiError> {
    let scale = m.amax().max(f64::MIN_POSITIVE);
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry > 1e-10 * scale {
        return Err(RiccatiError::NotSymmetric { name, asymmetry });
    }
    Ok(())
}

fn sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// The validated problem: `n`, `G = B R^-1 B^T` and the symmetrised `Q`, plus `R`'s Cholesky factor.
struct Problem {
    n: usize,
    g: DMatrix<f64>,
    q: DMatrix<f64>,
    r_chol: Cholesky<f64, nalgebra::Dyn>,
}

fn validate(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Problem, RiccatiError> {
    let n = a.nrows();
    if n == 0 || a.ncols() != n {
        return Err(RiccatiError::Shape {
            name: "A",
            rows: a.nrows(),
            cols: a.ncols(),
            expected: "square, at least 1x1".into(),
        });
    }
    shape("A", a, n, n, "square")?;
    let m = b.ncols();
    if m == 0 {
        return Err(RiccatiError::Shape {
            name: "B",
            rows: b.nrows(),
            cols: 0,
            expected: format!("{n}xm with m >= 1"),
        });
    }
    shape("B", b, n, m, format!("{n}xm (as many rows as A)"))?;
    shape("Q", q, n, n, format!("{n}x{n} (the shape of A)"))?;
    shape("R", r, m, m, format!("{m}x{m} (one row and column per column of B)"))?;
    symmetric("Q", q)?;
    symmetric("R", r)?;
    let r_chol = Cholesky::new(sym(r)).ok_or_else(|| RiccatiError::NotPositiveDefinite {
        name: "R",
        expected: "positive definite",
        detail: "its Cholesky factorisation failed".into(),
    })?;
    let q = sym(q);
    let eig = q.clone().symmetric_eigen().eigenvalues;
    let (min, max) = (eig.min(), eig.amax());
    if min < -1e-10 * max.max(f64::MIN_POSITIVE) {
        return Err(RiccatiError::NotPositiveDefinite {
            name: "Q",
            expected: "positive semidefinite",
            detail: format!("its smallest eigenvalue is {min:e}"),
        });
    }
    let g = sym(&(b * r_chol.solve(&b.transpose())));
    Ok(Problem { n, g, q, r_chol })
}

/// `Res(P) = A^T P + P A - P G P + Q`.
fn residual_g(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> DMatrix<f64> {
    let atp = a.transpose() * p;
    &atp + atp.transpose() - p * g * p + q
}

/// The relative residual used for acceptance (see the module docs).
fn relative_residual(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let scale = q.norm() + 2.0 * (a.transpose() * p).norm() + (p * g * p).norm();
    residual_g(a, g, q, p).norm() / scale.max(f64::MIN_POSITIVE)
}

/// The matrix sign function by the determinant-scaled Newton iteration.
fn matrix_sign(h: &DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    let dim = h.nrows();
    let mut z = h.clone();
    let mut scaled = true;
    let mut last = f64::INFINITY;
    for k in 1..=MAX_SIGN_ITERATIONS {
        let lu = z.clone().lu();
        let singular = |iterations| RiccatiError::ImaginaryAxis {
            iterations,
            detail: "a singular iterate (an eigenvalue at or numerically at 0)".into(),
        };
        let inv = lu.try_inverse().ok_or_else(|| singular(k - 1))?;
        let c = if scaled {
            let u = lu.u();
            let log_det: f64 = (0..dim).map(|i| u[(i, i)].abs().ln()).sum();
            (log_det / dim as f64).exp()
        } else {
            1.0
        };
        if !(c.is_finite() && c > 0.0) || inv.iter().any(|v| !v.is_finite()) {
            return Err(singular(k));
        }
        let next = (&z / c + inv * c) * 0.5;
        let change = (&next - &z).norm() / next.norm();
        z = next;
        if !change.is_finite() {
            return Err(RiccatiError::ImaginaryAxis { iterations: k, detail: "a non-finite iterate".into() });
        }
        // Converged, or stagnating at the rounding floor of the quadratic phase.
        if change <= SIGN_TOLERANCE || (!scaled && change < 1e-6 && change >= 0.5 * last) {
            return Ok(z);
        }
        if change < UNSCALED_BELOW {
            scaled = false;
        }
        last = change;
    }
    Err(RiccatiError::ImaginaryAxis {
        iterations: MAX_SIGN_ITERATIONS,
        detail: format!("no convergence (last relative change {last:e})"),
    })
}

/// `P` from `(W + I) [I; P] = 0`, in least squares (Householder QR), symmetrised.
///
/// (nalgebra's SVD is not used: it can lose accuracy on well-conditioned matrices,
/// dimforge/nalgebra#1172.)
fn graph(w: &DMatrix<f64>, n: usize) -> Result<DMatrix<f64>, RiccatiError> {
    let mut m = DMatrix::zeros(2 * n, n);
    let mut rhs = DMatrix::zeros(2 * n, n);
    m.view_mut((0, 0), (n, n)).copy_from(&w.view((0, n), (n, n)));
    m.view_mut((n, 0), (n, n)).copy_from(&(w.view((n, n), (n, n)) + DMatrix::identity(n, n)));
    rhs.view_mut((0, 0), (n, n)).copy_from(&-(w.view((0, 0), (n, n)) + DMatrix::identity(n, n)));
    rhs.view_mut((n, 0), (n, n)).copy_from(&-w.view((n, 0), (n, n)));
    let qr = m.qr();
    let r = qr.r();
    let d = r.diagonal().abs();
    let (d_max, d_min) = (d.max(), d.min());
    let deficient = RiccatiError::NotStabilisable {
        reason: format!(
            "the stable invariant subspace of the Hamiltonian is not a graph [I; P] \
             ([W12; W22 + I] is rank deficient: |R_ii| of its QR from {d_min:e} to {d_max:e})"
        ),
    };
    let full_rank = d_min > 2.0 * n as f64 * f64::EPSILON * d_max; // false for NaN too
    if !full_rank {
        return Err(deficient);
    }
    let p = r.solve_upper_triangular(&(qr.q().transpose() * rhs)).ok_or(deficient)?;
    Ok(sym(&p))
}

/// Solves `A_c^T X + X A_c = C` in Kronecker form (`None`: singular operator).
fn lyapunov(a_c: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a_c.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let at = a_c.transpose();
    let op = eye.kronecker(&at) + at.kronecker(&eye);
    let x = op.lu().solve(&DVector::from_column_slice(c.as_slice()))?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    x.iter().all(|v| v.is_finite()).then(|| sym(&x))
}

/// Newton-Kleinman steps in correction form, each kept only if it lowers the residual.
fn refine(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, mut p: DMatrix<f64>) -> DMatrix<f64> {
    let mut res = residual_g(a, g, q, &p);
    for _ in 0..NEWTON_STEPS {
        let a_c = a - g * &p;
        let Some(x) = lyapunov(&a_c, &-&res) else { break };
        let candidate = sym(&(&p + x));
        let res_c = residual_g(a, g, q, &candidate);
        let better = res_c.norm() < res.norm(); // false for NaN too
        if !better {
            break;
        }
        p = candidate;
        res = res_c;
    }
    p
}

/// `P` of a validated problem (see the module docs).
fn solve_validated(a: &DMatrix<f64>, pr: &Problem) -> Result<DMatrix<f64>, RiccatiError> {
    let n = pr.n;
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&-&pr.g);
    h.view_mut((n, 0), (n, n)).copy_from(&-&pr.q);
    h.view_mut((n, n), (n, n)).copy_from(&-a.transpose());
    let w = matrix_sign(&h)?;
    let p = refine(a, &pr.g, &pr.q, graph(&w, n)?);
    if p.iter().any(|v| !v.is_finite()) {
        return Err(RiccatiError::NotStabilisable { reason: "the solution is not finite".into() });
    }
    let max_re =
        (a - &pr.g * &p).complex_eigenvalues().iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max);
    let hurwitz = max_re < 0.0; // false for NaN too
    if !hurwitz {
        return Err(RiccatiError::NotStabilisable {
            reason: format!("the closed loop A - B K has an eigenvalue with real part {max_re:e}"),
        });
    }
    let residual = relative_residual(a, &pr.g, &pr.q, &p);
    let small = residual <= RESIDUAL_TOLERANCE; // false for NaN too
    if !small {
        return Err(RiccatiError::ResidualTooLarge { residual, tolerance: RESIDUAL_TOLERANCE });
    }
    Ok(p)
}

/// The stabilising solution `P` of `A^T P + P A - P B R^-1 B^T P + Q = 0` (see the module docs).
///
/// `A` is `n x n`, `B` `n x m`, `Q` `n x n` symmetric positive semidefinite, `R` `m x m` symmetric
/// positive definite. The result is symmetric and `A - B R^-1 B^T P` is Hurwitz.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    solve_validated(a, &validate(a, b, q, r)?)
}

/// The LQR gain `K = R^-1 B^T P` (`m x n`) with `P` from [`solve_care`]: `u = -K x` minimises
/// `integral of (x^T Q x + u^T R u) dt` for `x' = A x + B u`.
pub fn lqr_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let pr = validate(a, b, q, r)?;
    let p = solve_validated(a, &pr)?;
    Ok(pr.r_chol.solve(&(b.transpose() * p)))
}

/// The CARE residual `A^T P + P A - P B R^-1 B^T P + Q` of a candidate `P` (inputs validated as
/// for [`solve_care`], `P` `n x n`).
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let pr = validate(a, b, q, r)?;
    shape("P", p, pr.n, pr.n, format!("{0}x{0} (the shape of A)", pr.n))?;
    Ok(residual_g(a, &pr.g, &pr.q, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, v)
    }

    #[test]
    fn scalar_closed_form() {
        for (a, b, q, r) in
            [(1.0, 1.0, 1.0, 1.0), (-2.0, 0.5, 3.0, 0.1), (5.0, 2.0, 1e-3, 10.0), (0.0, 1.0, 4.0, 1.0)]
        {
            let p = solve_care(&m(1, 1, &[a]), &m(1, 1, &[b]), &m(1, 1, &[q]), &m(1, 1, &[r])).unwrap()[0];
            let want = (a * r + (a * a * r * r + b * b * q * r).sqrt()) / (b * b);
            assert!((p - want).abs() <= 1e-12 * want.abs().max(1.0), "{p} vs {want} for {a} {b} {q} {r}");
        }
    }

    #[test]
    fn double_integrator_closed_form() {
        for (q1, q2, r) in [(1.0, 1.0, 1.0), (400.0, 25.0, 0.25), (1e-2, 3.0, 7.0)] {
            let k = lqr_gain(
                &m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
                &m(2, 1, &[0.0, 1.0]),
                &m(2, 2, &[q1, 0.0, 0.0, q2]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            let k1 = (q1 / r).sqrt();
            let k2 = (q2 / r + 2.0 * k1).sqrt();
            assert!((k[0] - k1).abs() <= 1e-12 * k1 && (k[1] - k2).abs() <= 1e-12 * k2, "{k} vs {k1} {k2}");
        }
    }

    #[test]
    fn unstabilisable_pair_is_an_error() {
        let e = solve_care(
            &DMatrix::identity(2, 2),
            &DMatrix::zeros(2, 1),
            &DMatrix::identity(2, 2),
            &m(1, 1, &[1.0]),
        )
        .unwrap_err();
        assert!(matches!(e, RiccatiError::NotStabilisable { .. }), "{e}");
        assert!(e.to_string().contains("not stabilisable"), "{e}");
    }

    #[test]
    fn undetectable_imaginary_axis_mode_is_an_error() {
        // A double integrator with no weight on the position: the Hamiltonian has eigenvalues at 0.
        let e = solve_care(
            &m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            &m(2, 1, &[0.0, 1.0]),
            &m(2, 2, &[0.0, 0.0, 0.0, 1.0]),
            &m(1, 1, &[1.0]),
        )
        .unwrap_err();
        assert!(
            matches!(e, RiccatiError::ImaginaryAxis { .. } | RiccatiError::NotStabilisable { .. }),
            "{e}"
        );
    }

    #[test]
    fn bad_inputs_are_named() {
        let a = DMatrix::identity(2, 2);
        let b = m(2, 1, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let r = m(1, 1, &[1.0]);
        let e = solve_care(&a, &b, &DMatrix::identity(3, 3), &r).unwrap_err();
        assert!(matches!(e, RiccatiError::Shape { name: "Q", .. }), "{e}");
        let e = solve_care(&a, &b, &q, &m(1, 1, &[0.0])).unwrap_err();
        assert!(matches!(e, RiccatiError::NotPositiveDefinite { name: "R", .. }), "{e}");
        let e = solve_care(&a, &b, &m(2, 2, &[1.0, 0.5, 0.0, 1.0]), &r).unwrap_err();
        assert!(matches!(e, RiccatiError::NotSymmetric { name: "Q", .. }), "{e}");
        let e = solve_care(&a, &b, &m(2, 2, &[1.0, 0.0, 0.0, -1.0]), &r).unwrap_err();
        assert!(matches!(e, RiccatiError::NotPositiveDefinite { name: "Q", .. }), "{e}");
        let e = solve_care(&m(2, 2, &[f64::NAN, 0.0, 0.0, 1.0]), &b, &q, &r).unwrap_err();
        assert!(matches!(e, RiccatiError::NonFinite { name: "A" }), "{e}");
    }

    /// Random `(A, B, Q, R)`: `A` n x n (n = 2..8) with entries in [-2, 2], `B` n x m with
    /// `m >= n / 2` of full column rank, `Q = C^T C + eps I > 0`, `R` diagonal in [0.1, 10].
    fn system() -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
        (2usize..=8)
            .prop_flat_map(|n| (Just(n), n.div_ceil(2)..=n))
            .prop_flat_map(|(n, m)| {
                (
                    Just((n, m)),
                    prop::collection::vec(-2.0..2.0f64, n * n),
                    prop::collection::vec(-2.0..2.0f64, n * m),
                    prop::collection::vec(-1.0..1.0f64, n * n),
                    prop::collection::vec(0.1..10.0f64, m),
                    1e-3..1.0f64,
                )
            })
            .prop_filter_map("B of full column rank", |((n, m), a, b, c, r, eps)| {
                let b = DMatrix::from_row_slice(n, m, &b);
                let s = (b.transpose() * &b).symmetric_eigen().eigenvalues;
                (s.min() > 1e-2 * s.max()).then(|| {
                    let c = DMatrix::from_row_slice(n, n, &c);
                    let q = c.transpose() * &c + DMatrix::identity(n, n) * eps;
                    (DMatrix::from_row_slice(n, n, &a), b, q, DMatrix::from_diagonal(&DVector::from_vec(r)))
                })
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn random_stabilisable_systems((a, b, q, r) in system()) {
            // Q > 0 makes (Q, A) detectable; a random B of full rank makes (A, B) controllable
            // with probability one.
            let p = solve_care(&a, &b, &q, &r).unwrap();
            prop_assert!((&p - p.transpose()).amax() == 0.0);
            let res = care_residual(&a, &b, &q, &r, &p).unwrap().norm();
            let k = lqr_gain(&a, &b, &q, &r).unwrap();
            // Backward error: relative to the terms of the equation (P G P = P B K).
            let terms = q.norm() + 2.0 * (a.transpose() * &p).norm() + (&p * &b * &k).norm();
            prop_assert!(res <= 1e-10 * terms, "residual {res:e} for terms {terms:e}");
            // Relative to Q, whenever P is not dominated by a weakly controllable mode (a nearly
            // uncontrollable pair makes |P| >> |Q|, and the rounding of P G P alone exceeds it).
            if p.norm() <= 100.0 * q.norm() {
                prop_assert!(res <= 1e-8 * q.norm(), "residual {res:e} for |Q| {:e}", q.norm());
            }
            let max_re = (&a - &b * k).complex_eigenvalues().iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(max_re < 0.0, "closed loop not Hurwitz: {max_re}");
        }
    }
}
