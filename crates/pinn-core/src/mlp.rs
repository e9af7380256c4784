//! The MLP of time with exact first and second time derivatives, and its hand-written gradient.
//!
//! Input: normalized time `t' = 2 t / T - 1`, optionally with Fourier features
//! `sin(pi k t'), cos(pi k t')`, `k = 1..K`. Every layer propagates three streams, the value and
//! the first and second derivatives with respect to the physical time `t`:
//!
//! ```text
//! z = W h + b,   z' = W h',   z'' = W h''                       (one product W [h h' h''])
//! h = s(z),      h' = s'(z) z',   h'' = s''(z) z'^2 + s'(z) z''   (hidden layers)
//! ```
//! and the last layer is linear. The three streams of a layer are the column blocks of one
//! `width x 3N` column-major matrix, so each layer is a single matrix product (faer).
//!
//! Reverse mode through the three streams (with `G0, G1, G2` the gradients of the loss with respect
//! to `h, h', h''`):
//!
//! ```text
//! dz   = G0 s' + G1 s'' z' + G2 (s''' z'^2 + s'' z'')
//! dz'  = G1 s' + 2 G2 s'' z'
//! dz'' = G2 s'
//! dW = [dz dz' dz''] [h h' h'']^T,   db = sum over points of dz,   dh_prev = W^T [dz dz' dz'']
//! ```
//!
//! Parameters are one flat vector (what the optimizer sees): for each layer `W` (column-major,
//! `out x in`) then `b`. All buffers live in a [`Workspace`] made once; a forward and a backward
//! pass allocate nothing.

use faer::{Accum, MatMut, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::Scalar;
use crate::activation::Activation;
use crate::error::PinnError;

/// The architecture.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpConfig {
    /// Hidden layer widths (depth = its length), each >= 1, at least one layer.
    pub hidden: Vec<usize>,
    /// Number of outputs, >= 1.
    pub outputs: usize,
    /// Activation of the hidden layers.
    pub activation: Activation,
    /// Fourier features `K` (0: the input is `t'` alone).
    pub fourier: usize,
    /// Time horizon `T`, s: `t' = 2 t / T - 1`.
    pub horizon_s: f64,
}

/// A validated MLP: sizes and parameter offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    cfg: MlpConfig,
    sizes: Vec<usize>,
    offsets: Vec<usize>,
    n_params: usize,
}

/// Buffers for `n` collocation points, made once per (network, points).
#[derive(Debug, Clone)]
pub struct Workspace<F> {
    n: usize,
    /// Input features and their two time derivatives, `d_in x 3N`.
    input: Vec<F>,
    /// Pre-activations of every layer, `size x 3N` (the last one is the output).
    z: Vec<Vec<F>>,
    /// Activations of the hidden layers, `size x 3N`.
    h: Vec<Vec<F>>,
    /// `s', s'', s'''` at the value stream of each hidden layer, `size x N` each.
    ds: Vec<[Vec<F>; 3]>,
    /// Backward scratch: gradient with respect to the current layer's activations and
    /// pre-activations, `max width x 3N`.
    g_h: Vec<F>,
    g_z: Vec<F>,
}

impl<F: Scalar> Workspace<F> {
    /// Number of points.
    pub fn points(&self) -> usize {
        self.n
    }

    /// The outputs after [`Mlp::forward`]: `outputs x 3N`, column-major; column `j < N` holds the
    /// values at point `j`, column `N + j` the first and `2N + j` the second time derivatives.
    pub fn outputs(&self) -> &[F] {
        self.z.last().expect("at least one layer")
    }
}

/// Offsets of each layer's `W` (column-major, `out x in`, then `b`) in the flat parameter vector
/// of a network with layer sizes `sizes` (input first), and the vector's length.
pub(crate) fn layer_offsets(sizes: &[usize]) -> (Vec<usize>, usize) {
    let mut offsets = Vec::with_capacity(sizes.len());
    let mut off = 0;
    for w in sizes.windows(2) {
        offsets.push(off);
        off += w[1] * w[0] + w[1];
    }
    (offsets, off)
}

/// Seeded Glorot (Xavier) uniform weights `U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))`, and
/// zero biases, for the layout of [`layer_offsets`].
pub(crate) fn glorot<F: Scalar>(sizes: &[usize], offsets: &[usize], n_params: usize, seed: u64) -> Vec<F> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = vec![F::zero(); n_params];
    for (l, w) in sizes.windows(2).enumerate() {
        let a = (6.0 / (w[0] + w[1]) as f64).sqrt();
        for v in &mut p[offsets[l]..offsets[l] + w[0] * w[1]] {
            *v = F::of(rng.random_range(-a..a));
        }
    }
    p
}

/// Layer `l`'s `W` and `b` in the flat parameters `p` (layout of [`layer_offsets`]).
pub(crate) fn layer_weights<'a, F: Scalar>(
    sizes: &[usize],
    offsets: &[usize],
    p: &'a [F],
    l: usize,
) -> (MatRef<'a, F>, &'a [F]) {
    let (i, o) = (sizes[l], sizes[l + 1]);
    let off = offsets[l];
    (MatRef::from_column_major_slice(&p[off..off + o * i], o, i), &p[off + o * i..off + o * i + o])
}

impl Mlp {
    /// Validates an architecture.
    pub fn new(cfg: MlpConfig) -> Result<Self, PinnError> {
        let mut errs = Vec::new();
        if cfg.hidden.is_empty() {
            errs.push(PinnError::invalid("hidden_layers", 0.0, "at least 1"));
        }
        if cfg.hidden.contains(&0) {
            errs.push(PinnError::invalid("width", 0.0, "at least 1 neuron per layer"));
        }
        if cfg.outputs == 0 {
            errs.push(PinnError::invalid("outputs", 0.0, "at least 1"));
        }
        if !(cfg.horizon_s.is_finite() && cfg.horizon_s > 0.0) {
            errs.push(PinnError::invalid("horizon_s", cfg.horizon_s, "a finite time > 0"));
        }
        PinnError::collect(errs)?;
        let mut sizes = vec![1 + 2 * cfg.fourier];
        sizes.extend(&cfg.hidden);
        sizes.push(cfg.outputs);
        let (offsets, n_params) = layer_offsets(&sizes);
        Ok(Self { cfg, sizes, offsets, n_params })
    }

    /// The architecture.
    pub fn config(&self) -> &MlpConfig {
        &self.cfg
    }

    /// Layer sizes, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Length of the flat parameter vector.
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    /// Seeded Glorot (Xavier) uniform weights, `U(-a, a)` with `a = sqrt(6 / (fan_in + fan_out))`,
    /// and zero biases.
    pub fn init<F: Scalar>(&self, seed: u64) -> Vec<F> {
        glorot(&self.sizes, &self.offsets, self.n_params, seed)
    }

    /// Buffers for the collocation times `times` (s), with the input features computed once.
    pub fn workspace<F: Scalar>(&self, times: &[f64]) -> Workspace<F> {
        let n = times.len();
        let d_in = self.sizes[0];
        let mut input = vec![F::zero(); d_in * 3 * n];
        let c = 2.0 / self.cfg.horizon_s; // dt'/dt
        for (j, &t) in times.iter().enumerate() {
            let tp = c * t - 1.0;
            let mut put = |row: usize, v: [f64; 3]| {
                for (s, x) in v.iter().enumerate() {
                    input[(s * n + j) * d_in + row] = F::of(*x);
                }
            };
            put(0, [tp, c, 0.0]);
            for k in 1..=self.cfg.fourier {
                let w = std::f64::consts::PI * k as f64;
                let (sn, cs) = (w * tp).sin_cos();
                let wc = w * c;
                put(2 * k - 1, [sn, wc * cs, -wc * wc * sn]);
                put(2 * k, [cs, -wc * sn, -wc * wc * cs]);
            }
        }
        let layers = self.sizes.len() - 1;
        let hidden = &self.sizes[1..layers];
        let max_w = *self.sizes.iter().max().expect("sizes");
        Workspace {
            n,
            input,
            z: self.sizes[1..].iter().map(|&s| vec![F::zero(); s * 3 * n]).collect(),
            h: hidden.iter().map(|&s| vec![F::zero(); s * 3 * n]).collect(),
            ds: hidden.iter().map(|&s| std::array::from_fn(|_| vec![F::zero(); s * n])).collect(),
            g_h: vec![F::zero(); max_w * 3 * n],
            g_z: vec![F::zero(); max_w * 3 * n],
        }
    }

    fn weights<'a, F: Scalar>(&self, p: &'a [F], l: usize) -> (MatRef<'a, F>, &'a [F]) {
        layer_weights(&self.sizes, &self.offsets, p, l)
    }

    /// The forward pass: outputs and their two time derivatives at every point of `ws`.
    pub fn forward<F: Scalar>(&self, params: &[F], ws: &mut Workspace<F>) {
        // The element-wise loops compiled for the best instruction set the CPU has (AVX2 on the
        // development machine): the same operations in wider registers, the same bits (no
        // contraction into fused multiply-adds: Rust never contracts).
        pulp::Arch::new().dispatch(Pass::Forward { mlp: self, params, ws })
    }

    #[inline(always)]
    fn forward_body<F: Scalar>(&self, params: &[F], ws: &mut Workspace<F>) {
        assert_eq!(params.len(), self.n_params, "parameter vector of the wrong length");
        let n = ws.n;
        let layers = self.sizes.len() - 1;
        for l in 0..layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = self.weights(params, l);
            let z = &mut ws.z[l];
            {
                let input: &[F] = if l == 0 { &ws.input } else { &ws.h[l - 1] };
                let h = MatRef::from_column_major_slice(input, i, 3 * n);
                matmul(MatMut::from_column_major_slice_mut(z, o, 3 * n), w, h);
            }
            for col in z[..o * n].chunks_exact_mut(o) {
                for (zv, bv) in col.iter_mut().zip(b) {
                    *zv += *bv;
                }
            }
            if l + 1 == layers {
                break;
            }
            let act = self.cfg.activation;
            let (h, ds) = (&mut ws.h[l], &mut ws.ds[l]);
            let m = o * n;
            let (z0, rest) = z.split_at(m);
            let (z1, z2) = rest.split_at(m);
            let (h0, rest) = h.split_at_mut(m);
            let (h1, h2) = rest.split_at_mut(m);
            let [d1, d2, d3] = ds;
            // The activation is chosen outside the loop so that the loop vectorises.
            activation_sweep(act, z0, z1, z2, h0, h1, h2, d1, d2, d3);
        }
    }

    /// The backward pass after [`Mlp::forward`] with the same parameters: `dy` is the gradient of
    /// the loss with respect to the outputs (`outputs x 3N`, the layout of
    /// [`Workspace::outputs`]); the gradient with respect to every parameter is written to `grad`.
    pub fn backward<F: Scalar>(&self, params: &[F], ws: &mut Workspace<F>, dy: &[F], grad: &mut [F]) {
        // As in `forward`: the element-wise loops for the CPU's best instruction set.
        pulp::Arch::new().dispatch(Pass::Backward { mlp: self, params, ws, dy, grad })
    }

    #[inline(always)]
    fn backward_body<F: Scalar>(&self, params: &[F], ws: &mut Workspace<F>, dy: &[F], grad: &mut [F]) {
        assert_eq!(grad.len(), self.n_params, "gradient vector of the wrong length");
        let n = ws.n;
        let layers = self.sizes.len() - 1;
        let out = self.cfg.outputs;
        assert_eq!(dy.len(), out * 3 * n, "output gradient of the wrong shape");
        ws.g_z[..out * 3 * n].copy_from_slice(dy);
        for l in (0..layers).rev() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            if l + 1 < layers {
                // Through the activation: g_h (o x 3N) -> g_z.
                let m = o * n;
                let z = &ws.z[l];
                let [d1, d2, d3] = &ws.ds[l];
                let (d1, d2, d3) = (&d1[..m], &d2[..m], &d3[..m]);
                let (z1, z2) = (&z[m..2 * m], &z[2 * m..3 * m]);
                let (gh0, rest) = ws.g_h[..3 * m].split_at(m);
                let (gh1, gh2) = rest.split_at(m);
                let (gz0, rest) = ws.g_z[..3 * m].split_at_mut(m);
                let (gz1, gz2) = rest.split_at_mut(m);
                let two = F::one() + F::one();
                for k in 0..m {
                    let (a1, a2, a3) = (d1[k], d2[k], d3[k]);
                    let (zp, zpp) = (z1[k], z2[k]);
                    gz0[k] = gh0[k] * a1 + gh1[k] * a2 * zp + gh2[k] * (a3 * zp * zp + a2 * zpp);
                    gz1[k] = gh1[k] * a1 + two * gh2[k] * a2 * zp;
                    gz2[k] = gh2[k] * a1;
                }
            }
            let off = self.offsets[l];
            let input: &[F] = if l == 0 { &ws.input } else { &ws.h[l - 1] };
            let h = MatRef::from_column_major_slice(input, i, 3 * n);
            let gz = MatRef::from_column_major_slice(&ws.g_z[..o * 3 * n], o, 3 * n);
            let (gw, gb) = grad[off..off + o * i + o].split_at_mut(o * i);
            matmul(MatMut::from_column_major_slice_mut(gw, o, i), gz, h.transpose());
            gb.iter_mut().for_each(|v| *v = F::zero());
            for col in ws.g_z[..o * n].chunks_exact(o) {
                for (g, c) in gb.iter_mut().zip(col) {
                    *g += *c;
                }
            }
            if l > 0 {
                let (w, _) = self.weights(params, l);
                matmul(
                    MatMut::from_column_major_slice_mut(&mut ws.g_h[..i * 3 * n], i, 3 * n),
                    w.transpose(),
                    gz,
                );
            }
        }
    }
}

/// A pass of the network as pulp runs it: `with_simd` is inlined into pulp's function compiled
/// for the detected instruction set, and the pass into it, so that its loops are compiled for it
/// too (a closure would be a function of its own, compiled for the baseline).
enum Pass<'a, F> {
    Forward { mlp: &'a Mlp, params: &'a [F], ws: &'a mut Workspace<F> },
    Backward { mlp: &'a Mlp, params: &'a [F], ws: &'a mut Workspace<F>, dy: &'a [F], grad: &'a mut [F] },
}

impl<F: Scalar> pulp::WithSimd for Pass<'_, F> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        match self {
            Pass::Forward { mlp, params, ws } => mlp.forward_body(params, ws),
            Pass::Backward { mlp, params, ws, dy, grad } => mlp.backward_body(params, ws, dy, grad),
        }
    }
}

/// The activation's three-stream rule over a layer, monomorphised per activation.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn activation_sweep<F: Scalar>(
    act: Activation,
    z0: &[F],
    z1: &[F],
    z2: &[F],
    h0: &mut [F],
    h1: &mut [F],
    h2: &mut [F],
    d1: &mut [F],
    d2: &mut [F],
    d3: &mut [F],
) {
    // Two passes of zipped slices (no indexing, no aliasing doubt): the activation and its
    // derivatives at z, then the two tangent streams.
    #[inline(always)]
    fn run<F: Scalar>(f: impl Fn(F) -> [F; 4], z: [&[F]; 3], h: [&mut [F]; 3], d: [&mut [F]; 3]) {
        let [z0, z1, z2] = z;
        let [h0, h1, h2] = h;
        let [d1, d2, d3] = d;
        for ((((z, h), a), b), c) in
            z0.iter().zip(h0.iter_mut()).zip(d1.iter_mut()).zip(d2.iter_mut()).zip(d3.iter_mut())
        {
            let [s, s1, s2, s3] = f(*z);
            *h = s;
            *a = s1;
            *b = s2;
            *c = s3;
        }
        for (((((h1, h2), a), b), z1), z2) in
            h1.iter_mut().zip(h2.iter_mut()).zip(d1.iter()).zip(d2.iter()).zip(z1.iter()).zip(z2.iter())
        {
            *h1 = *a * *z1;
            *h2 = *b * *z1 * *z1 + *a * *z2;
        }
    }
    let (z, h, d) = ([z0, z1, z2], [h0, h1, h2], [d1, d2, d3]);
    match act {
        Activation::Tanh => run(|v| Activation::Tanh.eval(v), z, h, d),
        Activation::Sigmoid => run(|v| Activation::Sigmoid.eval(v), z, h, d),
        Activation::Sin => run(|v| Activation::Sin.eval(v), z, h, d),
        Activation::Softplus => run(|v| Activation::Softplus.eval(v), z, h, d),
    }
}

/// `dst = a b` on one thread, leaving the vector unit clean for the element-wise loops.
fn matmul<F: Scalar>(dst: MatMut<'_, F>, a: MatRef<'_, F>, b: MatRef<'_, F>) {
    faer::linalg::matmul::matmul(dst, Accum::Replace, a, b, F::one(), Par::Seq);
    clear_upper_state();
}

/// `vzeroupper` after faer's AVX products. With the upper halves of the vector registers dirty,
/// the element-wise loops (compiled for the baseline x86-64 instruction set, legacy SSE) ran 3x
/// slower on the development machine: one 128k-element activation sweep took 1.15 ms after a
/// product and 0.38 ms after a product followed by `vzeroupper` (shared/refs/speed-notes.md
/// describes the same penalty for libm calls).
#[inline]
#[allow(unsafe_code)]
fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: AVX is present (checked at run time), which is all the instruction needs. This
        // function is compiled for the baseline instruction set, so no live value sits in the upper
        // halves of the vector registers that `vzeroupper` clears; memory is untouched.
        unsafe { std::arch::x86_64::_mm256_zeroupper() }
    }
}
