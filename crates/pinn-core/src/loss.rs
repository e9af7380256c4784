//! Losses of the PINN: the output head (per-channel scaling, hard initial conditions), the
//! per-term loss kinds of the paper (MSE, MAE, ISE), the `Residual` trait and the quadcopter
//! residual with tracking, initial-condition and rotor-limit terms.
//!
//! Everything here works on f64 streams `q` laid out as the network's outputs (`channels x 3N`,
//! column-major, stream-major column blocks): `q[(s N + j) C + k]` is the `s`-th time derivative
//! of channel `k` at point `j`.

use crate::dual::Dual;

/// How a term turns residual samples `r_j` into a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossKind {
    /// `mean r_j^2`.
    Mse,
    /// `mean |r_j|`.
    Mae,
    /// `int r^2 dt`, trapezoid over the collocation times.
    Ise,
}

impl LossKind {
    /// Per-point weights `a_j` (`1/N`, or the trapezoid weights for ISE).
    pub fn weights(self, times: &[f64]) -> Vec<f64> {
        let n = times.len();
        match self {
            Self::Mse | Self::Mae => vec![1.0 / n as f64; n],
            Self::Ise => {
                let mut w = vec![0.0; n];
                for j in 1..n {
                    let h = 0.5 * (times[j] - times[j - 1]);
                    w[j - 1] += h;
                    w[j] += h;
                }
                w
            }
        }
    }

    /// `(phi(r), phi'(r))` with `phi = r^2` or `|r|`.
    #[inline]
    pub fn phi(self, r: f64) -> (f64, f64) {
        match self {
            Self::Mse | Self::Ise => (r * r, 2.0 * r),
            Self::Mae => (r.abs(), r.signum() * f64::from(r != 0.0)),
        }
    }
}

/// Read access to streams laid out as the network's outputs.
#[derive(Debug, Clone, Copy)]
pub struct Streams<'a> {
    /// The data, `channels x 3N`.
    pub q: &'a [f64],
    /// Channels.
    pub channels: usize,
    /// Points.
    pub n: usize,
}

/// Index of derivative `s` of channel `k` at point `j`.
#[inline(always)]
pub fn at(channels: usize, n: usize, s: usize, j: usize, k: usize) -> usize {
    (s * n + j) * channels + k
}

impl Streams<'_> {
    /// Derivative `s` (0, 1, 2) of channel `k` at point `j`.
    #[inline(always)]
    pub fn get(&self, s: usize, j: usize, k: usize) -> f64 {
        self.q[at(self.channels, self.n, s, j, k)]
    }
}

/// Named loss terms of one evaluation (weighted), and their sum.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossTerms {
    /// Term values, in the order of the residual's `term_names`.
    pub values: [f64; MAX_TERMS],
    /// Number of terms used.
    pub count: usize,
    /// Sum of the terms.
    pub total: f64,
}

/// The most terms a residual may report.
pub const MAX_TERMS: usize = 8;

impl LossTerms {
    /// Adds a term.
    pub fn push(&mut self, v: f64) {
        self.values[self.count] = v;
        self.count += 1;
        self.total += v;
    }
}

/// A loss on the network's (headed) output streams.
pub trait Residual {
    /// Number of output channels it reads.
    fn channels(&self) -> usize;
    /// Names of the terms it reports.
    fn term_names(&self) -> &'static [&'static str];
    /// The loss terms at `q`, adding the gradient of their sum with respect to `q` into `dq`
    /// (zeroed by the caller).
    fn evaluate(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms;
}

/// The output head: `N_k = offset_k + scale_k y_k` per channel, then for the channels with hard
/// initial conditions `q_k = q0_k + (1 - exp(-t / t_c))^2 N_k(t)`, which has `q_k(0) = q0_k` and
/// `q_k'(0) = 0` whatever the network does.
#[derive(Debug, Clone, PartialEq)]
pub struct Head {
    /// Per-channel scale.
    pub scale: Vec<f64>,
    /// Per-channel offset.
    pub offset: Vec<f64>,
    /// Hard initial conditions: the time constant and `q0` of the first `q0.len()` channels.
    pub hard_ic: Option<(f64, Vec<f64>)>,
}

impl Head {
    /// The identity head for `channels` outputs.
    pub fn identity(channels: usize) -> Self {
        Self { scale: vec![1.0; channels], offset: vec![0.0; channels], hard_ic: None }
    }

    /// `(phi, phi', phi'')` of `phi(t) = (1 - exp(-t / tc))^2`.
    fn window(t: f64, tc: f64) -> [f64; 3] {
        let e = (-t / tc).exp();
        let a = 1.0 - e;
        [a * a, 2.0 * a * e / tc, 2.0 * e * (2.0 * e - 1.0) / (tc * tc)]
    }

    /// `q` from the network outputs `y` (any precision) at `times`.
    pub fn forward<F: fracgrad::Real>(&self, times: &[f64], y: &[F], q: &mut [f64]) {
        let (c, n) = (self.scale.len(), times.len());
        for s in 0..3 {
            for j in 0..n {
                for k in 0..c {
                    let i = at(c, n, s, j, k);
                    q[i] = self.scale[k] * y[i].f64() + if s == 0 { self.offset[k] } else { 0.0 };
                }
            }
        }
        if let Some((tc, q0)) = &self.hard_ic {
            for (j, &t) in times.iter().enumerate() {
                let [p0, p1, p2] = Self::window(t, *tc);
                for (k, q0k) in q0.iter().enumerate() {
                    let (a, b, d) = (q[at(c, n, 0, j, k)], q[at(c, n, 1, j, k)], q[at(c, n, 2, j, k)]);
                    q[at(c, n, 0, j, k)] = q0k + p0 * a;
                    q[at(c, n, 1, j, k)] = p1 * a + p0 * b;
                    q[at(c, n, 2, j, k)] = p2 * a + 2.0 * p1 * b + p0 * d;
                }
            }
        }
    }

    /// The gradient with respect to `y` from the gradient `dq` with respect to `q` (overwrites
    /// `dq` on the way).
    pub fn backward<F: fracgrad::Real>(&self, times: &[f64], dq: &mut [f64], dy: &mut [F]) {
        let (c, n) = (self.scale.len(), times.len());
        if let Some((tc, q0)) = &self.hard_ic {
            for (j, &t) in times.iter().enumerate() {
                let [p0, p1, p2] = Self::window(t, *tc);
                for k in 0..q0.len() {
                    let (g0, g1, g2) = (dq[at(c, n, 0, j, k)], dq[at(c, n, 1, j, k)], dq[at(c, n, 2, j, k)]);
                    dq[at(c, n, 0, j, k)] = p0 * g0 + p1 * g1 + p2 * g2;
                    dq[at(c, n, 1, j, k)] = p0 * g1 + 2.0 * p1 * g2;
                    dq[at(c, n, 2, j, k)] = p0 * g2;
                }
            }
        }
        for (i, (g, d)) in dq.iter().zip(dy.iter_mut()).enumerate() {
            *d = F::of(self.scale[i % c] * g);
        }
    }
}

/// What the quadcopter residual needs of the vehicle, as plain numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadModel {
    /// Mass, kg.
    pub mass: f64,
    /// Gravity, m/s^2.
    pub gravity: f64,
    /// Diagonal inertia J1, J2, J3, kg m^2.
    pub inertia: [f64; 3],
    /// Rotor inertia Jp, kg m^2 (0: no gyroscopic term).
    pub rotor_inertia: f64,
    /// Quadratic drag per world axis, N/(m/s)^2, added to the translational residual when set.
    pub drag: Option<[f64; 3]>,
    /// Inverse allocation: squared rotor speeds = `alloc_inv [u, tau1, tau2, tau3]`.
    pub alloc_inv: [[f64; 4]; 4],
    /// Signs of `omega_p = sum_i sign_i w_i` (the paper's `w1 - w2 + w3 - w4`: `[1, -1, 1, -1]`).
    pub omega_p_signs: [f64; 4],
    /// Rotor speed limits, rad/s.
    pub speed_limits: (f64, f64),
}

/// Weights of the quadcopter loss terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadWeights {
    /// Physics residual (each of the six equations).
    pub physics: f64,
    /// Tracking of x, y, z.
    pub tracking: f64,
    /// Tracking of yaw.
    pub yaw: f64,
    /// Initial conditions.
    pub initial: f64,
    /// Rotor-limit penalty.
    pub rotor: f64,
}

/// The quadcopter PINN loss: channels `x, y, z, phi, theta, psi, u, tau1, tau2, tau3`.
///
/// Physics (the paper's section 2.1, with its `eta' = omega` reading of the rotational part):
/// ```text
/// x'' = (c_phi s_theta c_psi + s_phi s_psi) u/m          [- k_x |x'| x' / m]
/// y'' = (c_phi s_theta s_psi - s_phi c_psi) u/m          [- k_y |y'| y' / m]
/// z'' = -g + c_phi c_theta u/m                          [- k_z |z'| z' / m]
/// phi''   = (J2 - J3)/J1 theta' psi' + Jp/J1 omega_p theta' + tau1/J1
/// theta'' = (J3 - J1)/J2 phi' psi'   - Jp/J2 omega_p phi'   + tau2/J2
/// psi''   = (J1 - J2)/J3 phi' theta' + tau3/J3
/// ```
/// with `omega_p` from the rotor speeds implied by `(u, tau)`. Tracking: `x, y, z, psi` against
/// the reference at the collocation times. Initial conditions: `q(0) = q0` and `q'(0) = 0` for the
/// six state channels. Rotor limits: `relu((w_min^2 - w^2)/w_max^2)^2 + relu((w^2 - w_max^2)/w_max^2)^2`
/// per rotor, averaged over the points.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadLoss {
    /// The vehicle.
    pub model: QuadModel,
    /// Term weights.
    pub weights: QuadWeights,
    /// Per-term loss kind.
    pub kind: LossKind,
    /// Reference `x, y, z, psi` at each collocation time.
    pub reference: Vec<[f64; 4]>,
    /// Initial state `x, y, z, phi, theta, psi`.
    pub q0: [f64; 6],
    /// Per-point weights of `kind`.
    a: Vec<f64>,
}

const NV: usize = 19;

impl QuadLoss {
    /// The loss at the collocation `times` (which must start at 0 for the initial-condition term).
    pub fn new(
        model: QuadModel,
        weights: QuadWeights,
        kind: LossKind,
        times: &[f64],
        reference: Vec<[f64; 4]>,
        q0: [f64; 6],
    ) -> Self {
        assert_eq!(times.len(), reference.len(), "one reference sample per collocation time");
        Self { model, weights, kind, reference, q0, a: kind.weights(times) }
    }

    /// The six residuals and the rotor penalty at one point, as duals over the 19 inputs.
    #[inline(always)]
    fn point(&self, v: &[f64; NV]) -> ([Dual<NV>; 6], Dual<NV>) {
        let x = |i: usize| Dual::<NV>::var(v[i], i);
        let m = &self.model;
        let (acc, ang, rate, accel) =
            ([x(0), x(1), x(2)], [x(3), x(4), x(5)], [x(6), x(7), x(8)], [x(9), x(10), x(11)]);
        let (u, tau) = (x(12), [x(13), x(14), x(15)]);
        let (sf, cf, st, ct, sp, cp) =
            (ang[0].sin(), ang[0].cos(), ang[1].sin(), ang[1].cos(), ang[2].sin(), ang[2].cos());
        let um = u / m.mass;
        let mut r = [
            acc[0] - (cf * st * cp + sf * sp) * um,
            acc[1] - (cf * st * sp - sf * cp) * um,
            acc[2] + m.gravity - cf * ct * um,
            Dual::c(0.0),
            Dual::c(0.0),
            Dual::c(0.0),
        ];
        if let Some(k) = m.drag {
            for a in 0..3 {
                r[a] = r[a] + x(16 + a).abs_mul_self() * (k[a] / m.mass);
            }
        }
        let [j1, j2, j3] = m.inertia;
        let ctrl = [u, tau[0], tau[1], tau[2]];
        let w2: [Dual<NV>; 4] =
            std::array::from_fn(|i| (0..4).fold(Dual::c(0.0), |s, k| s + ctrl[k] * m.alloc_inv[i][k]));
        let omega_p = if m.rotor_inertia > 0.0 {
            (0..4).fold(Dual::c(0.0), |s, i| s + w2[i].relu().sqrt() * m.omega_p_signs[i])
        } else {
            Dual::c(0.0)
        };
        let jp = m.rotor_inertia;
        r[3] =
            accel[0] - (rate[1] * rate[2] * ((j2 - j3) / j1) + omega_p * rate[1] * (jp / j1) + tau[0] / j1);
        r[4] =
            accel[1] - (rate[0] * rate[2] * ((j3 - j1) / j2) - omega_p * rate[0] * (jp / j2) + tau[1] / j2);
        r[5] = accel[2] - (rate[0] * rate[1] * ((j1 - j2) / j3) + tau[2] / j3);
        let (lo, hi) = (m.speed_limits.0 * m.speed_limits.0, m.speed_limits.1 * m.speed_limits.1);
        let pen = w2.iter().fold(Dual::c(0.0), |s, w| {
            let below = ((-*w + lo) / hi).relu();
            let above = ((*w + -hi) / hi).relu();
            s + below * below + above * above
        });
        (r, pen)
    }
}

/// Where input `i` of [`QuadLoss::point`] lives: (stream, channel).
const INPUTS: [(usize, usize); NV] = [
    (2, 0),
    (2, 1),
    (2, 2),
    (0, 3),
    (0, 4),
    (0, 5),
    (1, 3),
    (1, 4),
    (1, 5),
    (2, 3),
    (2, 4),
    (2, 5),
    (0, 6),
    (0, 7),
    (0, 8),
    (0, 9),
    (1, 0),
    (1, 1),
    (1, 2),
];

impl Residual for QuadLoss {
    fn channels(&self) -> usize {
        10
    }

    fn term_names(&self) -> &'static [&'static str] {
        &["physics", "tracking", "yaw", "initial", "rotor"]
    }

    fn evaluate(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms {
        // Compiled for the CPU's best instruction set, as the network's loops (`mlp::Pass`): the
        // dual numbers' arrays in wide registers, the same operations.
        pulp::Arch::new().dispatch(Evaluation { loss: self, q, dq })
    }
}

/// [`QuadLoss`]'s evaluation as pulp runs it.
struct Evaluation<'a, 'q> {
    loss: &'a QuadLoss,
    q: &'a Streams<'q>,
    dq: &'a mut [f64],
}

impl pulp::WithSimd for Evaluation<'_, '_> {
    type Output = LossTerms;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> LossTerms {
        self.loss.evaluate_body(self.q, self.dq)
    }
}

impl QuadLoss {
    #[inline(always)]
    fn evaluate_body(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms {
        let (c, n) = (q.channels, q.n);
        let w = &self.weights;
        let (mut phys, mut track, mut yaw, mut rotor) = (0.0, 0.0, 0.0, 0.0);
        for j in 0..n {
            let v: [f64; NV] = std::array::from_fn(|i| q.get(INPUTS[i].0, j, INPUTS[i].1));
            let (r, pen) = self.point(&v);
            let mut g = [0.0; NV];
            for rk in &r {
                let (val, d) = self.kind.phi(rk.v);
                phys += w.physics * self.a[j] * val;
                let coef = w.physics * self.a[j] * d;
                for (gi, di) in g.iter_mut().zip(&rk.d) {
                    *gi += coef * di;
                }
            }
            rotor += w.rotor * pen.v / n as f64;
            for (gi, di) in g.iter_mut().zip(&pen.d) {
                *gi += w.rotor / n as f64 * di;
            }
            for (i, gi) in g.iter().enumerate() {
                dq[at(c, n, INPUTS[i].0, j, INPUTS[i].1)] += gi;
            }
            let re = &self.reference[j];
            for k in 0..3 {
                let (val, d) = self.kind.phi(q.get(0, j, k) - re[k]);
                track += w.tracking * self.a[j] * val;
                dq[at(c, n, 0, j, k)] += w.tracking * self.a[j] * d;
            }
            let (val, d) = self.kind.phi(q.get(0, j, 5) - re[3]);
            yaw += w.yaw * self.a[j] * val;
            dq[at(c, n, 0, j, 5)] += w.yaw * self.a[j] * d;
        }
        let mut ic = 0.0;
        for k in 0..6 {
            let e = q.get(0, 0, k) - self.q0[k];
            let v = q.get(1, 0, k);
            ic += w.initial * (e * e + v * v);
            dq[at(c, n, 0, 0, k)] += 2.0 * w.initial * e;
            dq[at(c, n, 1, 0, k)] += 2.0 * w.initial * v;
        }
        let mut t = LossTerms::default();
        for v in [phys, track, yaw, ic, rotor] {
            t.push(v);
        }
        t
    }
}
