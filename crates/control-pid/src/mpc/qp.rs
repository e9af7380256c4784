//! A dense quadratic programme with box constraints, solved by a primal active-set method.
//!
//! ```text
//! minimise  1/2 z^T H z + g^T z   subject to  lb <= z <= ub
//! ```
//! with `H` symmetric positive definite (the condensed MPC Hessian: the input weights make it so).
//! The method (Nocedal and Wright, *Numerical Optimization*, 2nd ed., algorithm 16.3) keeps a
//! feasible point and a working set of bounds held; each iteration minimises over the free
//! variables with the held ones fixed (a Cholesky factorisation of `H` restricted to them), steps
//! toward that minimiser until a bound blocks (which joins the working set), and when the minimiser
//! is reached releases the held bound whose multiplier has the wrong sign. With the working set of
//! the previous tick (warm start) a tick typically needs one to three factorisations. It
//! terminates in finitely many iterations; a cap returns the last (feasible, improved) point.

use nalgebra::{DMatrix, DVector};

/// Where a variable is in the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bound {
    /// Not held.
    #[default]
    Free,
    /// Held at its lower bound.
    Lower,
    /// Held at its upper bound.
    Upper,
}

/// A box-constrained QP.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxQp {
    /// Hessian, n x n, symmetric positive definite.
    pub h: DMatrix<f64>,
    /// Gradient at zero.
    pub g: DVector<f64>,
    /// Lower bounds.
    pub lb: DVector<f64>,
    /// Upper bounds, `>= lb`.
    pub ub: DVector<f64>,
}

/// The result of [`BoxQp::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The minimiser (feasible even when not converged).
    pub z: DVector<f64>,
    /// The working set at the end (the warm start of the next solve).
    pub working: Vec<Bound>,
    /// Iterations (one factorisation each).
    pub iterations: usize,
    /// Whether the KKT conditions hold (else the iteration cap stopped it).
    pub converged: bool,
}

/// Tolerance on the step and the multipliers, relative to the problem's scale.
const TOL: f64 = 1e-10;

impl BoxQp {
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.g.len()
    }

    /// Whether it has no variables.
    pub fn is_empty(&self) -> bool {
        self.g.is_empty()
    }

    /// The largest violation of the KKT conditions at `z`: `max_i |z_i - clamp(z_i - grad_i)|`
    /// (the projected gradient, zero exactly at the minimiser) and the bound violations.
    pub fn kkt_residual(&self, z: &DVector<f64>) -> f64 {
        let grad = &self.h * z + &self.g;
        (0..self.len())
            .map(|i| {
                let projected = (z[i] - grad[i]).clamp(self.lb[i], self.ub[i]);
                let infeasible = (self.lb[i] - z[i]).max(z[i] - self.ub[i]).max(0.0);
                (z[i] - projected).abs().max(infeasible)
            })
            .fold(0.0, f64::max)
    }

    /// The objective at `z`.
    pub fn objective(&self, z: &DVector<f64>) -> f64 {
        0.5 * z.dot(&(&self.h * z)) + self.g.dot(z)
    }

    /// Solves from the working set `warm` (its length `n`, or empty for none): the held variables
    /// start at their bounds, the others at zero clamped into the box. At most `max_iter`
    /// iterations. Non-finite data give a non-finite `z` and `converged = false`.
    pub fn solve(&self, warm: &[Bound], max_iter: usize) -> QpSolution {
        let n = self.len();
        let mut working: Vec<Bound> = if warm.len() == n { warm.to_vec() } else { vec![Bound::Free; n] };
        let mut z = DVector::zeros(n);
        for i in 0..n {
            if self.lb[i] == self.ub[i] {
                working[i] = Bound::Lower;
            }
            z[i] = match working[i] {
                Bound::Lower => self.lb[i],
                Bound::Upper => self.ub[i],
                Bound::Free => 0.0f64.clamp(self.lb[i], self.ub[i]),
            };
        }
        let scale = self.h.diagonal().amax().max(self.g.amax()).max(1.0);
        let mut chol = Cholesky::with_capacity(n);
        let mut free: Vec<usize> = Vec::with_capacity(n);
        let mut rhs = Vec::with_capacity(n);
        for iteration in 1..=max_iter {
            free.clear();
            free.extend((0..n).filter(|&i| working[i] == Bound::Free));
            // The minimiser over the free variables: H_FF z_F = -(g_F + H_FW z_W).
            rhs.clear();
            for &i in &free {
                let mut r = -self.g[i];
                for j in 0..n {
                    if working[j] != Bound::Free {
                        r -= self.h[(i, j)] * z[j];
                    }
                }
                rhs.push(r);
            }
            if !chol.factor(&self.h, &free) {
                return QpSolution {
                    z: DVector::from_element(n, f64::NAN),
                    working,
                    iterations: iteration,
                    converged: false,
                };
            }
            chol.solve(&mut rhs);
            // Step toward it until a bound blocks.
            let mut alpha = 1.0;
            let mut blocking = None;
            let mut moved = 0.0f64;
            for (k, &i) in free.iter().enumerate() {
                let d = rhs[k] - z[i];
                moved = moved.max(d.abs());
                if d < 0.0 && z[i] + d < self.lb[i] {
                    let a = (self.lb[i] - z[i]) / d;
                    if a < alpha {
                        alpha = a;
                        blocking = Some((i, Bound::Lower));
                    }
                } else if d > 0.0 && z[i] + d > self.ub[i] {
                    let a = (self.ub[i] - z[i]) / d;
                    if a < alpha {
                        alpha = a;
                        blocking = Some((i, Bound::Upper));
                    }
                }
            }
            for (k, &i) in free.iter().enumerate() {
                z[i] += alpha * (rhs[k] - z[i]);
            }
            if let Some((i, side)) = blocking {
                z[i] = if side == Bound::Lower { self.lb[i] } else { self.ub[i] };
                working[i] = side;
                continue;
            }
            if !(moved.is_finite()) {
                return QpSolution { z, working, iterations: iteration, converged: false };
            }
            // At the minimiser of this working set: release the worst multiplier, if any.
            let grad = &self.h * &z + &self.g;
            let mut worst = (-TOL * scale, None);
            for i in 0..n {
                let multiplier = match working[i] {
                    Bound::Free => continue,
                    _ if self.lb[i] == self.ub[i] => continue,
                    Bound::Lower => grad[i],
                    Bound::Upper => -grad[i],
                };
                if multiplier < worst.0 {
                    worst = (multiplier, Some(i));
                }
            }
            match worst.1 {
                Some(i) => working[i] = Bound::Free,
                None => return QpSolution { z, working, iterations: iteration, converged: true },
            }
        }
        QpSolution { z, working, iterations: max_iter, converged: false }
    }
}

/// A Cholesky factorisation of a principal submatrix, in a buffer reused across iterations.
struct Cholesky {
    l: Vec<f64>,
    n: usize,
}

impl Cholesky {
    fn with_capacity(n: usize) -> Self {
        Self { l: Vec::with_capacity(n * n), n: 0 }
    }

    /// Factors `h[rows, rows] = L L^T` (row-major, rows of L contiguous); false when it is not
    /// positive definite.
    fn factor(&mut self, h: &DMatrix<f64>, rows: &[usize]) -> bool {
        let n = rows.len();
        self.n = n;
        self.l.clear();
        self.l.resize(n * n, 0.0);
        for (i, &ri) in rows.iter().enumerate() {
            // h is symmetric: its column ri is row ri, contiguous in nalgebra's column-major storage.
            let column = h.column(ri);
            for (j, &rj) in rows.iter().enumerate().take(i + 1) {
                let (done, rest) = self.l.split_at_mut(i * n);
                let li = &rest[..n];
                let lj = if j == i { li } else { &done[j * n..j * n + n] };
                let s = column[rj] - li[..j].iter().zip(&lj[..j]).map(|(a, b)| a * b).sum::<f64>();
                if j == i {
                    if s.is_nan() || s <= 0.0 {
                        return false;
                    }
                    rest[i] = s.sqrt();
                } else {
                    rest[j] = s / lj[j];
                }
            }
        }
        true
    }

    /// Solves `L L^T y = b` in place.
    fn solve(&self, b: &mut [f64]) {
        let (n, l) = (self.n, &self.l);
        for i in 0..n {
            let row = &l[i * n..i * n + i];
            let s = b[i] - row.iter().zip(&b[..i]).map(|(a, x)| a * x).sum::<f64>();
            b[i] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..n {
                s -= l[k * n + i] * b[k];
            }
            b[i] = s / l[i * n + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_qp(n: usize, seed: u64) -> BoxQp {
        // A small deterministic generator (no rand dependency in this crate).
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let m = DMatrix::from_fn(n, n, |_, _| next());
        let h = &m * m.transpose() + DMatrix::identity(n, n) * 0.1;
        let g = DVector::from_fn(n, |_, _| 3.0 * next());
        let lb = DVector::from_fn(n, |_, _| -0.5 - 0.5 * next().abs());
        let ub = DVector::from_fn(n, |_, _| 0.5 + 0.5 * next().abs());
        BoxQp { h, g, lb, ub }
    }

    #[test]
    fn the_solution_satisfies_the_kkt_conditions_cold_and_warm() {
        for seed in 0..20 {
            let qp = random_qp(30, seed);
            let cold = qp.solve(&[], 500);
            assert!(cold.converged, "seed {seed}");
            assert!(qp.kkt_residual(&cold.z) < 1e-9, "seed {seed}: {}", qp.kkt_residual(&cold.z));
            assert!(cold.working.iter().any(|b| *b != Bound::Free), "seed {seed}: some bound is active");
            // Warm from the answer: one factorisation, the same point.
            let warm = qp.solve(&cold.working, 500);
            assert_eq!(warm.iterations, 1, "seed {seed}");
            assert!((&warm.z - &cold.z).amax() < 1e-9);
            // Warm from a wrong working set: still the minimiser.
            let wrong: Vec<Bound> = cold
                .working
                .iter()
                .map(|b| match b {
                    Bound::Free => Bound::Upper,
                    _ => Bound::Free,
                })
                .collect();
            let other = qp.solve(&wrong, 500);
            assert!(other.converged && (&other.z - &cold.z).amax() < 1e-8, "seed {seed}");
        }
    }

    #[test]
    fn without_active_bounds_it_is_the_unconstrained_minimiser() {
        let mut qp = random_qp(10, 7);
        qp.lb.fill(-1e9);
        qp.ub.fill(1e9);
        let sol = qp.solve(&[], 100);
        let exact = qp.h.clone().cholesky().unwrap().solve(&(-&qp.g));
        assert!((&sol.z - exact).amax() < 1e-10);
        assert_eq!(sol.iterations, 1);
    }

    #[test]
    fn non_finite_data_do_not_panic() {
        let mut qp = random_qp(5, 1);
        qp.h[(2, 2)] = f64::NAN;
        let sol = qp.solve(&[], 50);
        assert!(!sol.converged);
    }
}
