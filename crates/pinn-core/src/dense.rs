//! A general multi-input regression MLP (values only, no time derivatives) with a hand-written
//! batch backward pass: the network of a learned residual, where [`crate::Mlp`] is a network of
//! time.
//!
//! A batch of `n` samples is a `d_in x n` column-major matrix (one column per sample); with
//! `h_0 = x`, hidden activation `s` and a linear last layer:
//!
//! ```text
//! z_l = W_l h_(l-1) + b_l,   h_l = s(z_l)   (l < L),   y = z_L      (one faer product per layer)
//! ```
//!
//! Reverse mode, with `G_l` the gradient of the loss with respect to `z_l` (`G_L = dL/dy`):
//!
//! ```text
//! dW_l = G_l h_(l-1)^T,   db_l = sum over samples of G_l,   G_(l-1) = (W_l^T G_l) * s'(z_(l-1))
//! ```
//!
//! Parameters are one flat vector, the layout of [`crate::Mlp`]: for each layer `W` (column-major,
//! `out x in`) then `b`. With no hidden layer the network is affine. All buffers of a batch live in
//! a [`DenseWorkspace`] made once for the largest batch; a forward and a backward pass allocate
//! nothing, and any batch up to that size runs in the same buffers. The products run on one thread
//! (`Par::Seq`) and the bias sums in sample order, so the results do not depend on the thread count.

use crate::Scalar;
use crate::activation::Activation;
use crate::error::PinnError;
use crate::mlp::{glorot, layer_offsets, layer_weights};
use faer::{Accum, MatMut, MatRef, Par};

/// The architecture of a [`Dense`] network.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseConfig {
    /// Number of inputs, >= 1.
    pub inputs: usize,
    /// Hidden layer widths, each >= 1 (empty: an affine map).
    pub hidden: Vec<usize>,
    /// Number of outputs, >= 1.
    pub outputs: usize,
    /// Activation of the hidden layers.
    pub activation: Activation,
}

/// A validated multi-input MLP: sizes and parameter offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    cfg: DenseConfig,
    sizes: Vec<usize>,
    offsets: Vec<usize>,
    n_params: usize,
}

/// Buffers for batches of up to [`DenseWorkspace::capacity`] samples.
#[derive(Debug, Clone)]
pub struct DenseWorkspace<F> {
    capacity: usize,
    rows: usize,
    /// Inputs, `d_in x capacity`.
    input: Vec<F>,
    /// Pre-activations of every layer, `size x capacity` (the last one is the output).
    z: Vec<Vec<F>>,
    /// Activations of the hidden layers, `size x capacity`.
    h: Vec<Vec<F>>,
    /// `s'(z)` of the hidden layers, `size x capacity`.
    ds: Vec<Vec<F>>,
    /// Backward scratch, `max width x capacity`.
    g_h: Vec<F>,
    g_z: Vec<F>,
}

impl<F: Scalar> DenseWorkspace<F> {
    /// The largest batch.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The current batch size.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Sets the batch size of the next passes.
    ///
    /// # Panics
    /// If `rows` exceeds the capacity.
    pub fn set_rows(&mut self, rows: usize) {
        assert!(rows <= self.capacity, "batch of {rows} rows in a workspace for {}", self.capacity);
        self.rows = rows;
    }

    /// The inputs of the current batch, `d_in x rows` column-major (sample `j` is
    /// `[j * d_in, (j + 1) * d_in)`), to be filled before [`Dense::forward`].
    pub fn inputs_mut(&mut self) -> &mut [F] {
        let d_in = self.input.len() / self.capacity.max(1);
        &mut self.input[..d_in * self.rows]
    }

    /// The outputs after [`Dense::forward`]: `outputs x rows`, column-major.
    pub fn outputs(&self) -> &[F] {
        let z = self.z.last().expect("at least one layer");
        let o = z.len() / self.capacity.max(1);
        &z[..o * self.rows]
    }
}

impl Dense {
    /// Validates an architecture, reporting every invalid field.
    pub fn new(cfg: DenseConfig) -> Result<Self, PinnError> {
        let mut errs = Vec::new();
        if cfg.inputs == 0 {
            errs.push(PinnError::invalid("inputs", 0.0, "at least 1"));
        }
        if cfg.hidden.contains(&0) {
            errs.push(PinnError::invalid("width", 0.0, "at least 1 neuron per layer"));
        }
        if cfg.outputs == 0 {
            errs.push(PinnError::invalid("outputs", 0.0, "at least 1"));
        }
        PinnError::collect(errs)?;
        let mut sizes = vec![cfg.inputs];
        sizes.extend(&cfg.hidden);
        sizes.push(cfg.outputs);
        let (offsets, n_params) = layer_offsets(&sizes);
        Ok(Self { cfg, sizes, offsets, n_params })
    }

    /// The architecture.
    pub fn config(&self) -> &DenseConfig {
        &self.cfg
    }

    /// Layer sizes, inputs first, outputs last.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Length of the flat parameter vector.
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    /// The widest layer (inputs and outputs included): the scratch [`Dense::forward_one`] needs
    /// is twice this.
    pub fn max_width(&self) -> usize {
        *self.sizes.iter().max().expect("sizes")
    }

    /// Seeded Glorot (Xavier) uniform weights, `U(-a, a)` with `a = sqrt(6 / (fan_in + fan_out))`,
    /// and zero biases (the initialisation of [`crate::Mlp::init`]).
    pub fn init<F: Scalar>(&self, seed: u64) -> Vec<F> {
        glorot(&self.sizes, &self.offsets, self.n_params, seed)
    }

    /// Buffers for batches of up to `capacity` samples (the batch size starts at `capacity`).
    pub fn workspace<F: Scalar>(&self, capacity: usize) -> DenseWorkspace<F> {
        let layers = self.sizes.len() - 1;
        let hidden = &self.sizes[1..layers];
        let max_w = self.max_width();
        DenseWorkspace {
            capacity,
            rows: capacity,
            input: vec![F::zero(); self.sizes[0] * capacity],
            z: self.sizes[1..].iter().map(|&s| vec![F::zero(); s * capacity]).collect(),
            h: hidden.iter().map(|&s| vec![F::zero(); s * capacity]).collect(),
            ds: hidden.iter().map(|&s| vec![F::zero(); s * capacity]).collect(),
            g_h: vec![F::zero(); max_w * capacity],
            g_z: vec![F::zero(); max_w * capacity],
        }
    }

    fn weights<'a, F: Scalar>(&self, p: &'a [F], l: usize) -> (MatRef<'a, F>, &'a [F]) {
        layer_weights(&self.sizes, &self.offsets, p, l)
    }

    /// The forward pass over the current batch of `ws` (its inputs set through
    /// [`DenseWorkspace::inputs_mut`]); the outputs are in [`DenseWorkspace::outputs`].
    pub fn forward<F: Scalar>(&self, params: &[F], ws: &mut DenseWorkspace<F>) {
        assert_eq!(params.len(), self.n_params, "parameter vector of the wrong length");
        let n = ws.rows;
        let layers = self.sizes.len() - 1;
        for l in 0..layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = self.weights(params, l);
            let z = &mut ws.z[l][..o * n];
            {
                let input: &[F] = if l == 0 { &ws.input[..i * n] } else { &ws.h[l - 1][..i * n] };
                matmul(
                    MatMut::from_column_major_slice_mut(z, o, n),
                    w,
                    MatRef::from_column_major_slice(input, i, n),
                );
            }
            for col in z.chunks_exact_mut(o) {
                for (zv, bv) in col.iter_mut().zip(b) {
                    *zv += *bv;
                }
            }
            if l + 1 == layers {
                break;
            }
            activation_sweep(self.cfg.activation, z, &mut ws.h[l][..o * n], &mut ws.ds[l][..o * n]);
        }
    }

    /// The backward pass after [`Dense::forward`] with the same parameters and batch: `dy` is the
    /// gradient of the loss with respect to the outputs (`outputs x rows`, the layout of
    /// [`DenseWorkspace::outputs`]); the gradient with respect to every parameter is written to
    /// `grad`.
    pub fn backward<F: Scalar>(&self, params: &[F], ws: &mut DenseWorkspace<F>, dy: &[F], grad: &mut [F]) {
        self.backward_impl(params, ws, dy, grad, None);
    }

    /// [`Dense::backward`], and also the gradient with respect to the inputs into `dx`
    /// (`d_in x rows`, the layout of [`DenseWorkspace::inputs_mut`]): `dx = W_1^T G_1`. What a
    /// loss through a recurrence needs, where an input of one step is the output of the last
    /// (backpropagation through a rollout).
    ///
    /// # Panics
    /// On slices of the wrong length.
    pub fn backward_with_input<F: Scalar>(
        &self,
        params: &[F],
        ws: &mut DenseWorkspace<F>,
        dy: &[F],
        grad: &mut [F],
        dx: &mut [F],
    ) {
        assert_eq!(dx.len(), self.sizes[0] * ws.rows, "input gradient of the wrong shape");
        self.backward_impl(params, ws, dy, grad, Some(dx));
    }

    fn backward_impl<F: Scalar>(
        &self,
        params: &[F],
        ws: &mut DenseWorkspace<F>,
        dy: &[F],
        grad: &mut [F],
        dx: Option<&mut [F]>,
    ) {
        assert_eq!(grad.len(), self.n_params, "gradient vector of the wrong length");
        let n = ws.rows;
        let layers = self.sizes.len() - 1;
        let out = self.cfg.outputs;
        assert_eq!(dy.len(), out * n, "output gradient of the wrong shape");
        ws.g_z[..out * n].copy_from_slice(dy);
        for l in (0..layers).rev() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            if l + 1 < layers {
                // Through the activation: G = g_h * s'(z).
                let m = o * n;
                for ((gz, gh), d) in ws.g_z[..m].iter_mut().zip(&ws.g_h[..m]).zip(&ws.ds[l][..m]) {
                    *gz = *gh * *d;
                }
            }
            let off = self.offsets[l];
            let input: &[F] = if l == 0 { &ws.input[..i * n] } else { &ws.h[l - 1][..i * n] };
            let h = MatRef::from_column_major_slice(input, i, n);
            let gz = MatRef::from_column_major_slice(&ws.g_z[..o * n], o, n);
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
                matmul(MatMut::from_column_major_slice_mut(&mut ws.g_h[..i * n], i, n), w.transpose(), gz);
            }
        }
        if let Some(dx) = dx {
            let (o, i) = (self.sizes[1], self.sizes[0]);
            let (w, _) = self.weights(params, 0);
            let gz = MatRef::from_column_major_slice(&ws.g_z[..o * n], o, n);
            matmul(MatMut::from_column_major_slice_mut(dx, i, n), w.transpose(), gz);
        }
    }

    /// The outputs for one sample `x` (`d_in` values) into `out` (`outputs` values), by plain
    /// loops and no allocation: `scratch` holds at least `2 * max_width()` values. Equal to
    /// [`Dense::forward`] on a batch of one up to rounding (the sums run in another order).
    ///
    /// # Panics
    /// On slices of the wrong length.
    pub fn forward_one<F: Scalar>(&self, params: &[F], x: &[F], out: &mut [F], scratch: &mut [F]) {
        assert_eq!(params.len(), self.n_params, "parameter vector of the wrong length");
        assert_eq!(x.len(), self.sizes[0], "input of the wrong length");
        assert_eq!(out.len(), self.cfg.outputs, "output of the wrong length");
        let max_w = self.max_width();
        assert!(scratch.len() >= 2 * max_w, "scratch of {} values, need {}", scratch.len(), 2 * max_w);
        let (a, b) = scratch.split_at_mut(max_w);
        a[..x.len()].copy_from_slice(x);
        let (mut cur, mut next) = (a, &mut b[..max_w]);
        let layers = self.sizes.len() - 1;
        for l in 0..layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let off = self.offsets[l];
            let (w, bias) = (&params[off..off + o * i], &params[off + o * i..off + o * i + o]);
            let z = &mut next[..o];
            z.copy_from_slice(bias);
            for (c, col) in w.chunks_exact(o).enumerate() {
                let hc = cur[c];
                for (zr, wr) in z.iter_mut().zip(col) {
                    *zr += *wr * hc;
                }
            }
            if l + 1 < layers {
                let act = self.cfg.activation;
                z.iter_mut().for_each(|v| *v = act.eval(*v)[0]);
            }
            std::mem::swap(&mut cur, &mut next);
        }
        out.copy_from_slice(&cur[..self.cfg.outputs]);
    }
}

/// `h = s(z)`, `ds = s'(z)` over a layer, monomorphised per activation.
fn activation_sweep<F: Scalar>(act: Activation, z: &[F], h: &mut [F], ds: &mut [F]) {
    #[inline(always)]
    fn run<F: Scalar>(f: impl Fn(F) -> [F; 4], z: &[F], h: &mut [F], ds: &mut [F]) {
        for ((z, h), d) in z.iter().zip(h.iter_mut()).zip(ds.iter_mut()) {
            let [s, s1, ..] = f(*z);
            *h = s;
            *d = s1;
        }
    }
    match act {
        Activation::Tanh => run(|v| Activation::Tanh.eval(v), z, h, ds),
        Activation::Sigmoid => run(|v| Activation::Sigmoid.eval(v), z, h, ds),
        Activation::Sin => run(|v| Activation::Sin.eval(v), z, h, ds),
        Activation::Softplus => run(|v| Activation::Softplus.eval(v), z, h, ds),
    }
}

/// `dst = a b` on one thread.
fn matmul<F: Scalar>(dst: MatMut<'_, F>, a: MatRef<'_, F>, b: MatRef<'_, F>) {
    faer::linalg::matmul::matmul(dst, Accum::Replace, a, b, F::one(), Par::Seq);
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn net(inputs: usize, hidden: Vec<usize>, outputs: usize, activation: Activation) -> Dense {
        Dense::new(DenseConfig { inputs, hidden, outputs, activation }).unwrap()
    }

    /// `sum c .* y` over a batch.
    fn loss(d: &Dense, p: &[f64], x: &[f64], rows: usize, c: &[f64]) -> f64 {
        let mut ws = d.workspace(rows);
        ws.inputs_mut().copy_from_slice(x);
        d.forward(p, &mut ws);
        ws.outputs().iter().zip(c).map(|(y, c)| y * c).sum()
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for act in Activation::ALL {
            for hidden in [vec![], vec![5], vec![4, 6], vec![3, 5, 2]] {
                let (d_in, d_out, rows) = (3, 2, 7);
                let d = net(d_in, hidden.clone(), d_out, act);
                let mut p: Vec<f64> = d.init(5);
                for v in p.iter_mut() {
                    *v += rng.random_range(-0.3..0.3); // non-zero biases too
                }
                let x: Vec<f64> = (0..d_in * rows).map(|_| rng.random_range(-2.0..2.0)).collect();
                let c: Vec<f64> = (0..d_out * rows).map(|_| rng.random_range(-1.0..1.0)).collect();
                // A workspace larger than the batch: the same buffers serve smaller batches.
                let mut ws = d.workspace(rows + 3);
                ws.set_rows(rows);
                ws.inputs_mut().copy_from_slice(&x);
                d.forward(&p, &mut ws);
                let mut grad = vec![0.0; d.n_params()];
                d.backward(&p, &mut ws, &c, &mut grad);
                let scale = grad.iter().map(|g| g.abs()).fold(0.0, f64::max).max(1e-3);
                for i in 0..p.len() {
                    let h = 1e-6 * (1.0 + p[i].abs());
                    let (mut pp, mut pm) = (p.clone(), p.clone());
                    pp[i] += h;
                    pm[i] -= h;
                    let fd = (loss(&d, &pp, &x, rows, &c) - loss(&d, &pm, &x, rows, &c)) / (2.0 * h);
                    assert!(
                        (fd - grad[i]).abs() <= 1e-7 * scale.max(fd.abs()),
                        "{} {hidden:?} param {i}: fd {fd} vs {}",
                        act.name(),
                        grad[i]
                    );
                }
            }
        }
    }

    #[test]
    fn input_gradient_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for hidden in [vec![], vec![5], vec![4, 6]] {
            let (d_in, d_out, rows) = (3, 2, 4);
            let d = net(d_in, hidden.clone(), d_out, Activation::Tanh);
            let p: Vec<f64> = d.init(7);
            let x: Vec<f64> = (0..d_in * rows).map(|_| rng.random_range(-2.0..2.0)).collect();
            let c: Vec<f64> = (0..d_out * rows).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut ws = d.workspace(rows);
            ws.inputs_mut().copy_from_slice(&x);
            d.forward(&p, &mut ws);
            let (mut grad, mut dx) = (vec![0.0; d.n_params()], vec![0.0; d_in * rows]);
            d.backward_with_input(&p, &mut ws, &c, &mut grad, &mut dx);
            let mut only = vec![0.0; d.n_params()];
            d.forward(&p, &mut ws);
            d.backward(&p, &mut ws, &c, &mut only);
            assert_eq!(grad, only, "the parameter gradient is the same with or without dx");
            for i in 0..x.len() {
                let h = 1e-6;
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let fd = (loss(&d, &p, &xp, rows, &c) - loss(&d, &p, &xm, rows, &c)) / (2.0 * h);
                assert!(
                    (fd - dx[i]).abs() <= 1e-7 * (1.0 + fd.abs()),
                    "{hidden:?} input {i}: fd {fd} vs {}",
                    dx[i]
                );
            }
        }
    }

    #[test]
    fn one_sample_matches_the_batch_and_the_affine_case_is_exact() {
        let d = net(4, vec![8, 8], 3, Activation::Tanh);
        let p: Vec<f64> = d.init(2);
        let rows = 5;
        let x: Vec<f64> = (0..4 * rows).map(|k| (k as f64 * 0.37).sin()).collect();
        let mut ws = d.workspace(rows);
        ws.inputs_mut().copy_from_slice(&x);
        d.forward(&p, &mut ws);
        let mut scratch = vec![0.0; 2 * d.max_width()];
        let mut out = [0.0; 3];
        for j in 0..rows {
            d.forward_one(&p, &x[4 * j..4 * j + 4], &mut out, &mut scratch);
            for (o, b) in out.iter().zip(&ws.outputs()[3 * j..3 * j + 3]) {
                assert!((o - b).abs() < 1e-12);
            }
        }
        // No hidden layer: y = W x + b.
        let a = net(2, vec![], 1, Activation::Sin);
        let p = vec![2.0, -3.0, 0.5];
        let mut s = vec![0.0; 2 * a.max_width()];
        let mut y = [0.0];
        a.forward_one(&p, &[1.0, 1.0], &mut y, &mut s);
        assert_eq!(y[0], -0.5);
    }

    #[test]
    fn invalid_architectures_are_reported_together() {
        let e = Dense::new(DenseConfig {
            inputs: 0,
            hidden: vec![3, 0],
            outputs: 0,
            activation: Activation::Tanh,
        })
        .unwrap_err();
        let PinnError::InvalidParams(list) = e else { panic!("{e}") };
        assert_eq!(list.len(), 3);
    }

    #[test]
    fn init_is_seeded_and_glorot_bounded() {
        let d = net(6, vec![10], 2, Activation::Tanh);
        let (a, b, c): (Vec<f32>, Vec<f32>, Vec<f32>) = (d.init(1), d.init(1), d.init(2));
        assert_eq!(a, b);
        assert_ne!(a, c);
        let bound = (6.0f32 / 16.0).sqrt();
        assert!(a[..60].iter().all(|w| w.abs() <= bound));
        assert!(a[60..70].iter().all(|&b| b == 0.0));
    }
}
