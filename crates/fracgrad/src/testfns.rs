//! Classical optimization test functions with analytic gradients, as used by the earlier papers
//! on fractional gradient optimizers (see shared/spec/fracgrad.md, Sources).

use crate::optim::{Objective, Real};
use std::f64::consts::{E, PI, TAU};

/// A test function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestFn {
    /// Rosenbrock in `n` dimensions: `sum_i 100 (x_(i+1) - x_i^2)^2 + (1 - x_i)^2`, minimum 0 at 1.
    Rosenbrock(usize),
    /// Beale: minimum 0 at (3, 0.5).
    Beale,
    /// Booth: `(x + 2y - 7)^2 + (2x + y - 5)^2`, minimum 0 at (1, 3).
    Booth,
    /// Himmelblau: `(x^2 + y - 11)^2 + (x + y^2 - 7)^2`, four minima of value 0.
    Himmelblau,
    /// Rastrigin in 2-D: `20 + sum x_i^2 - 10 cos(2 pi x_i)`, minimum 0 at 0 among many local ones.
    Rastrigin,
    /// Ackley in 2-D: minimum 0 at 0.
    Ackley,
}

impl TestFn {
    /// Every function of the benchmark table.
    pub const ALL: [TestFn; 7] = [
        TestFn::Rosenbrock(2),
        TestFn::Rosenbrock(10),
        TestFn::Beale,
        TestFn::Booth,
        TestFn::Himmelblau,
        TestFn::Rastrigin,
        TestFn::Ackley,
    ];

    /// A short name.
    pub fn name(&self) -> String {
        match self {
            Self::Rosenbrock(n) => format!("rosenbrock-{n}d"),
            Self::Beale => "beale".into(),
            Self::Booth => "booth".into(),
            Self::Himmelblau => "himmelblau".into(),
            Self::Rastrigin => "rastrigin".into(),
            Self::Ackley => "ackley".into(),
        }
    }

    /// Number of variables.
    pub fn dim(&self) -> usize {
        match self {
            Self::Rosenbrock(n) => *n,
            _ => 2,
        }
    }

    /// The box random starts are drawn from, per coordinate.
    pub fn domain(&self) -> (f64, f64) {
        match self {
            Self::Rosenbrock(_) => (-2.0, 2.0),
            Self::Beale => (-4.5, 4.5),
            Self::Booth => (-10.0, 10.0),
            Self::Himmelblau => (-5.0, 5.0),
            Self::Rastrigin => (-5.12, 5.12),
            Self::Ackley => (-5.0, 5.0),
        }
    }

    /// The global minimizers (all of value 0).
    pub fn minimizers(&self) -> Vec<Vec<f64>> {
        match self {
            Self::Rosenbrock(n) => vec![vec![1.0; *n]],
            Self::Beale => vec![vec![3.0, 0.5]],
            Self::Booth => vec![vec![1.0, 3.0]],
            Self::Himmelblau => vec![
                vec![3.0, 2.0],
                vec![-2.805118086952745, 3.131312518250573],
                vec![-3.779310253377747, -3.28318599128617],
                vec![3.584428340330492, -1.848126526964404],
            ],
            Self::Rastrigin | Self::Ackley => vec![vec![0.0, 0.0]],
        }
    }

    /// Distance from `x` to the nearest global minimizer.
    pub fn distance_to_minimum(&self, x: &[f64]) -> f64 {
        self.minimizers()
            .iter()
            .map(|m| m.iter().zip(x).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt())
            .fold(f64::INFINITY, f64::min)
    }

    /// The value at `x` and its gradient into `g`.
    pub fn eval(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g.iter_mut().for_each(|v| *v = 0.0);
        match self {
            Self::Rosenbrock(n) => {
                let mut f = 0.0;
                for i in 0..n - 1 {
                    let (a, b) = (x[i + 1] - x[i] * x[i], 1.0 - x[i]);
                    f += 100.0 * a * a + b * b;
                    g[i] += -400.0 * a * x[i] - 2.0 * b;
                    g[i + 1] += 200.0 * a;
                }
                f
            }
            Self::Beale => {
                let (u, v) = (x[0], x[1]);
                let c = [1.5, 2.25, 2.625];
                let mut f = 0.0;
                for (k, ck) in c.iter().enumerate() {
                    let p = (k + 1) as i32;
                    let r = ck - u + u * v.powi(p);
                    f += r * r;
                    g[0] += 2.0 * r * (v.powi(p) - 1.0);
                    g[1] += 2.0 * r * u * p as f64 * v.powi(p - 1);
                }
                f
            }
            Self::Booth => {
                let (a, b) = (x[0] + 2.0 * x[1] - 7.0, 2.0 * x[0] + x[1] - 5.0);
                g[0] = 2.0 * a + 4.0 * b;
                g[1] = 4.0 * a + 2.0 * b;
                a * a + b * b
            }
            Self::Himmelblau => {
                let (a, b) = (x[0] * x[0] + x[1] - 11.0, x[0] + x[1] * x[1] - 7.0);
                g[0] = 4.0 * a * x[0] + 2.0 * b;
                g[1] = 2.0 * a + 4.0 * b * x[1];
                a * a + b * b
            }
            Self::Rastrigin => {
                let mut f = 20.0;
                for i in 0..2 {
                    f += x[i] * x[i] - 10.0 * (TAU * x[i]).cos();
                    g[i] = 2.0 * x[i] + 10.0 * TAU * (TAU * x[i]).sin();
                }
                f
            }
            Self::Ackley => {
                let r = (0.5 * (x[0] * x[0] + x[1] * x[1])).sqrt();
                let e1 = (-0.2 * r).exp();
                let e2 = (0.5 * ((TAU * x[0]).cos() + (TAU * x[1]).cos())).exp();
                for i in 0..2 {
                    // d/dx_i of -20 e^(-0.2 r) is 20 * 0.2 e1 * dr/dx_i, dr/dx_i = x_i / (2 r).
                    let dr = if r > 0.0 { x[i] / (2.0 * r) } else { 0.0 };
                    g[i] = 4.0 * e1 * dr + e2 * PI * (TAU * x[i]).sin();
                }
                -20.0 * e1 - e2 + E + 20.0
            }
        }
    }
}

/// A test function as an [`Objective`] in any precision (evaluated in f64).
#[derive(Debug, Clone)]
pub struct Problem {
    f: TestFn,
}

impl Problem {
    /// Wraps a test function.
    pub fn new(f: TestFn) -> Self {
        Self { f }
    }
}

impl<F: Real> Objective<F> for Problem {
    fn dim(&self) -> usize {
        self.f.dim()
    }

    fn eval(&self, x: &[F], grad: &mut [F]) -> F {
        let x64: Vec<f64> = x.iter().map(|v| v.f64()).collect();
        let mut g64 = vec![0.0; x.len()];
        let f = self.f.eval(&x64, &mut g64);
        for (g, v) in grad.iter_mut().zip(&g64) {
            *g = F::of(*v);
        }
        F::of(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minima_are_zero_and_gradients_match_finite_differences() {
        for f in TestFn::ALL {
            for m in f.minimizers() {
                let mut g = vec![0.0; f.dim()];
                assert!(f.eval(&m, &mut g).abs() < 1e-12, "{}", f.name());
            }
            let x: Vec<f64> = (0..f.dim()).map(|i| 0.37 + 0.21 * i as f64).collect();
            let mut g = vec![0.0; f.dim()];
            f.eval(&x, &mut g);
            for i in 0..f.dim() {
                let h = 1e-6;
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let mut s = vec![0.0; f.dim()];
                let fd = (f.eval(&xp, &mut s) - f.eval(&xm, &mut s)) / (2.0 * h);
                assert!(
                    (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{} d/dx{i}: {fd} vs {}",
                    f.name(),
                    g[i]
                );
            }
        }
    }
}
