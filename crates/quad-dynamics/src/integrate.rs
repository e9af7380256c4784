//! Integrators as separate types: explicit Euler, classical RK4 and adaptive Dormand-Prince 5(4).
//!
//! Each advances a [`Plant`] over one interval `[t, t + dt]` with the input held (zero-order hold).
//! Parameters live in the integrator value; what changes between calls (the step-size controller of
//! Dormand-Prince) lives in an explicit memory value passed in.

use nalgebra::SVector;

use crate::error::DynamicsError;
use crate::plant::Plant;

/// What an integrator needs of a state: `x + h k`, a scaled error norm and a finiteness check.
pub trait OdeState: Copy {
    /// `self + h * k`.
    fn add_scaled(&self, h: f64, k: &Self) -> Self;
    /// `a * self`.
    fn scale(&self, a: f64) -> Self;
    /// The RMS of `err_i / (atol + rtol max(|a_i|, |b_i|))`, the usual Hairer norm.
    fn error_norm(err: &Self, a: &Self, b: &Self, atol: f64, rtol: f64) -> f64;
    /// Index of the first non-finite component, if any.
    fn first_non_finite(&self) -> Option<usize>;
}

impl<const D: usize> OdeState for SVector<f64, D> {
    fn add_scaled(&self, h: f64, k: &Self) -> Self {
        self + k * h
    }

    fn scale(&self, a: f64) -> Self {
        self * a
    }

    fn error_norm(err: &Self, a: &Self, b: &Self, atol: f64, rtol: f64) -> f64 {
        let mut s = 0.0;
        for i in 0..D {
            let sc = atol + rtol * a[i].abs().max(b[i].abs());
            s += (err[i] / sc).powi(2);
        }
        (s / D as f64).sqrt()
    }

    fn first_non_finite(&self) -> Option<usize> {
        self.iter().position(|v| !v.is_finite())
    }
}

/// Counters of an integrator's work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegratorStats {
    /// Evaluations of the vector field.
    pub evaluations: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps (adaptive integrators only).
    pub rejected: u64,
}

/// Memory carried between calls: work counters and, for adaptive methods, the next step size.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IntegratorMemory {
    /// Work done so far.
    pub stats: IntegratorStats,
    /// Step size proposed by the last adaptive step, s (0 before the first).
    pub next_h: f64,
}

/// One-interval integrator of a plant.
pub trait Integrator {
    /// Advances `x` from `t` to `t + dt` with the input `u` held.
    fn advance<P: Plant>(
        &self,
        plant: &P,
        t: f64,
        x: &P::State,
        dt: f64,
        u: &P::Input,
        d: &P::Disturbance,
        memory: &mut IntegratorMemory,
    ) -> Result<P::State, DynamicsError>;
}

/// Explicit (forward) Euler, order 1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Euler;

/// Classical fourth-order Runge-Kutta.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rk4;

/// Adaptive Dormand-Prince 5(4) with local extrapolation and an absolute and relative tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DormandPrince {
    /// Absolute tolerance.
    pub atol: f64,
    /// Relative tolerance.
    pub rtol: f64,
    /// Smallest step before the integrator gives up, s.
    pub h_min: f64,
}

impl Default for DormandPrince {
    fn default() -> Self {
        Self { atol: 1e-9, rtol: 1e-9, h_min: 1e-12 }
    }
}

impl Integrator for Euler {
    fn advance<P: Plant>(
        &self,
        plant: &P,
        t: f64,
        x: &P::State,
        dt: f64,
        u: &P::Input,
        d: &P::Disturbance,
        memory: &mut IntegratorMemory,
    ) -> Result<P::State, DynamicsError> {
        memory.stats.evaluations += 1;
        memory.stats.accepted += 1;
        Ok(x.add_scaled(dt, &plant.deriv(t, x, u, d)))
    }
}

impl Integrator for Rk4 {
    fn advance<P: Plant>(
        &self,
        plant: &P,
        t: f64,
        x: &P::State,
        dt: f64,
        u: &P::Input,
        d: &P::Disturbance,
        memory: &mut IntegratorMemory,
    ) -> Result<P::State, DynamicsError> {
        let h2 = 0.5 * dt;
        let k1 = plant.deriv(t, x, u, d);
        let k2 = plant.deriv(t + h2, &x.add_scaled(h2, &k1), u, d);
        let k3 = plant.deriv(t + h2, &x.add_scaled(h2, &k2), u, d);
        let k4 = plant.deriv(t + dt, &x.add_scaled(dt, &k3), u, d);
        memory.stats.evaluations += 4;
        memory.stats.accepted += 1;
        let h6 = dt / 6.0;
        Ok(x.add_scaled(h6, &k1).add_scaled(2.0 * h6, &k2).add_scaled(2.0 * h6, &k3).add_scaled(h6, &k4))
    }
}

// Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, Solving ODEs I, table 5.2).
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
/// Fifth-order weights minus fourth-order weights (the error estimate).
const E: [f64; 7] =
    [71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];

impl DormandPrince {
    /// One trial step of size `h`: the fifth-order solution and its error estimate.
    fn trial<P: Plant>(
        &self,
        plant: &P,
        t: f64,
        x: &P::State,
        h: f64,
        u: &P::Input,
        d: &P::Disturbance,
    ) -> (P::State, P::State) {
        let mut k = [plant.deriv(t, x, u, d); 7];
        let mut xs = *x;
        for s in 1..7 {
            xs = *x;
            for (j, kj) in k.iter().enumerate().take(s) {
                if A[s][j] != 0.0 {
                    xs = xs.add_scaled(h * A[s][j], kj);
                }
            }
            k[s] = plant.deriv(t + C[s] * h, &xs, u, d);
        }
        // Row 6 of A holds the fifth-order weights (FSAL): the last stage's argument is the solution.
        let mut err = k[0].scale(h * E[0]);
        for (j, kj) in k.iter().enumerate().skip(1) {
            if E[j] != 0.0 {
                err = err.add_scaled(h * E[j], kj);
            }
        }
        (xs, err)
    }
}

impl Integrator for DormandPrince {
    fn advance<P: Plant>(
        &self,
        plant: &P,
        t0: f64,
        x0: &P::State,
        dt: f64,
        u: &P::Input,
        d: &P::Disturbance,
        memory: &mut IntegratorMemory,
    ) -> Result<P::State, DynamicsError> {
        let t_end = t0 + dt;
        let mut t = t0;
        let mut x = *x0;
        let mut h = if memory.next_h > 0.0 { memory.next_h.min(dt) } else { dt };
        while t < t_end {
            let last = t + h >= t_end - 1e-15 * t_end.abs().max(1.0);
            let h_try = if last { t_end - t } else { h };
            let (x_new, err) = self.trial(plant, t, &x, h_try, u, d);
            memory.stats.evaluations += 7;
            let en = P::State::error_norm(&err, &x, &x_new, self.atol, self.rtol);
            if en.is_finite() && en <= 1.0 {
                memory.stats.accepted += 1;
                t = if last { t_end } else { t + h_try };
                x = x_new;
                let factor = if en == 0.0 { 5.0 } else { (0.9 * en.powf(-0.2)).clamp(0.2, 5.0) };
                // Do not let the short closing step of an interval shrink the next proposal.
                if !last || h_try >= h {
                    h = h_try * factor;
                }
            } else {
                memory.stats.rejected += 1;
                h = h_try * if en.is_finite() { (0.9 * en.powf(-0.2)).clamp(0.2, 1.0) } else { 0.2 };
                if h < self.h_min {
                    return Err(DynamicsError::StepUnderflow { t_s: t, h_s: h });
                }
            }
        }
        memory.next_h = h;
        Ok(x)
    }
}

/// A config-selected integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyIntegrator {
    /// Explicit Euler.
    Euler(Euler),
    /// Classical RK4.
    Rk4(Rk4),
    /// Adaptive Dormand-Prince 5(4).
    DormandPrince(DormandPrince),
}

impl Integrator for AnyIntegrator {
    fn advance<P: Plant>(
        &self,
        plant: &P,
        t: f64,
        x: &P::State,
        dt: f64,
        u: &P::Input,
        d: &P::Disturbance,
        memory: &mut IntegratorMemory,
    ) -> Result<P::State, DynamicsError> {
        match self {
            AnyIntegrator::Euler(i) => i.advance(plant, t, x, dt, u, d, memory),
            AnyIntegrator::Rk4(i) => i.advance(plant, t, x, dt, u, d, memory),
            AnyIntegrator::DormandPrince(i) => i.advance(plant, t, x, dt, u, d, memory),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// The harmonic oscillator x'' = -x, exact solution (cos t, -sin t).
    struct Oscillator;
    impl Plant for Oscillator {
        type State = Vector2<f64>;
        type Input = ();
        type Disturbance = ();
        fn deriv(&self, _t: f64, x: &Vector2<f64>, _u: &(), _d: &()) -> Vector2<f64> {
            Vector2::new(x.y, -x.x)
        }
    }

    fn error_at(integ: &impl Integrator, h: f64) -> f64 {
        let n = (2.0 / h).round() as usize;
        let mut x = Vector2::new(1.0, 0.0);
        let mut m = IntegratorMemory::default();
        for k in 0..n {
            x = integ.advance(&Oscillator, k as f64 * h, &x, h, &(), &(), &mut m).unwrap();
        }
        (x - Vector2::new(2.0f64.cos(), -(2.0f64).sin())).norm()
    }

    #[test]
    fn observed_orders() {
        let order = |i: &dyn Fn(f64) -> f64| (i(0.02) / i(0.01)).log2();
        let rk4 = order(&|h| error_at(&Rk4, h));
        let eul = order(&|h| error_at(&Euler, h));
        assert!((rk4 - 4.0).abs() < 0.1, "RK4 order {rk4}");
        assert!((eul - 1.0).abs() < 0.1, "Euler order {eul}");
    }

    #[test]
    fn dopri_meets_tolerance() {
        for tol in [1e-6, 1e-9] {
            let dp = DormandPrince { atol: tol, rtol: tol, h_min: 1e-12 };
            let mut m = IntegratorMemory::default();
            let x = dp.advance(&Oscillator, 0.0, &Vector2::new(1.0, 0.0), 2.0, &(), &(), &mut m).unwrap();
            let err = (x - Vector2::new(2.0f64.cos(), -(2.0f64).sin())).norm();
            assert!(err < 20.0 * tol, "tol {tol}: err {err}");
            assert!(m.stats.accepted > 2);
        }
    }
}
