//! The fractional gradient descent optimizers RLFGD, CFGD and GLFGD, exactly as
//! shared/spec/fracgrad.md specifies them (see the crate docs for the interpretation register).
//!
//! Per parameter, with `delta = theta - a`, `r = clamp(|delta|, rho, R)` and the multiplier
//! `m = r^(1-alpha) / Gamma(2 - alpha)`:
//!
//! ```text
//! g     = grad + lambda theta                                  (I7: decay before the map)
//! RLFGD: phi = m g
//! GLFGD: phi = c_N m g,  c_N = N^(alpha-1) Gamma(N+1-alpha) / Gamma(N)      (sum form)
//!        phi = m sum_(k<K) w_k g_(t-k),  w_0 = 1, w_k = w_(k-1) (1 - alpha/k) (history form)
//! CFGD:  phi = m (g + clip(kappa (g - g_prev), -zeta |g|, zeta |g|)),
//!        kappa = min(max(alpha-1, 0) / (2-alpha), kappa_max),  g_prev = g on the first step
//! then PyTorch SGD momentum on phi and theta = theta - lr u. At alpha = 1 exactly, phi = g and the
//! trajectory is bitwise that of [`Sgd`](super::Sgd).
//! ```
//! Optionally (off by default) an Adam-style second moment divides the direction:
//! `v = beta2 v + (1 - beta2) phi^2`, `u = u / (sqrt(v / (1 - beta2^t)) + eps)`.

use super::sgd::check_momentum;
use super::{Divergence, Optimizer, Real, StepInfo, check_len, checked_norm, heavy_ball, validated};
use crate::error::{Checks, FracError, open};
use crate::special::{gamma, ln_gamma};

/// Which fractional derivative defines the direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FracKind {
    /// Riemann-Liouville (RLFGD).
    RiemannLiouville,
    /// Caputo (CFGD).
    Caputo,
    /// Grunwald-Letnikov (GLFGD).
    GrunwaldLetnikov,
}

impl FracKind {
    /// `rlfgd`, `cfgd` or `glfgd`.
    pub fn name(self) -> &'static str {
        match self {
            Self::RiemannLiouville => "rlfgd",
            Self::Caputo => "cfgd",
            Self::GrunwaldLetnikov => "glfgd",
        }
    }
}

/// The form of the Grunwald-Letnikov direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GlForm {
    /// The N-node sum on the local first-order model: `phi = c_N m g` (the default).
    Sum,
    /// The history form over the last `len` gradients.
    History {
        /// Number of gradients kept, K >= 1.
        len: usize,
    },
}

/// Hyperparameters of the fractional optimizers; defaults are the spec's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FracConfig {
    /// Which derivative.
    pub kind: FracKind,
    /// Learning rate eta, > 0 (default 1e-3).
    pub lr: f64,
    /// Order alpha in (0, 2) (default 1.5).
    pub alpha: f64,
    /// Lower terminal a, one scalar for all parameters (default 0).
    pub terminal: f64,
    /// Weight decay lambda >= 0 (default 0).
    pub weight_decay: f64,
    /// Momentum mu in [0, 1) (default 0.99).
    pub momentum: f64,
    /// Dampening tau in [0, 1] (default 0).
    pub dampening: f64,
    /// Nesterov momentum (default off).
    pub nesterov: bool,
    /// Lower clamp rho of the distance to the terminal, > 0 (default 1e-2).
    pub rho: f64,
    /// Upper clamp R of the distance to the terminal, > rho (default 1e2).
    pub r_max: f64,
    /// Grunwald-Letnikov nodes N >= 1 (default 10).
    pub gl_nodes: usize,
    /// Grunwald-Letnikov form (default the sum).
    pub gl_form: GlForm,
    /// Clip zeta >= 0 of the Caputo correction, relative to |g| (default 1).
    pub zeta: f64,
    /// Cap kappa_max > 0 on kappa (default 10).
    pub kappa_max: f64,
    /// Optional second moment `(beta2, eps)` (default none).
    pub second_moment: Option<(f64, f64)>,
}

impl Default for FracConfig {
    fn default() -> Self {
        Self {
            kind: FracKind::GrunwaldLetnikov,
            lr: 1e-3,
            alpha: 1.5,
            terminal: 0.0,
            weight_decay: 0.0,
            momentum: 0.99,
            dampening: 0.0,
            nesterov: false,
            rho: 1e-2,
            r_max: 1e2,
            gl_nodes: 10,
            gl_form: GlForm::Sum,
            zeta: 1.0,
            kappa_max: 10.0,
            second_moment: None,
        }
    }
}

impl FracConfig {
    /// The defaults with another kind.
    pub fn of_kind(kind: FracKind) -> Self {
        Self { kind, ..Self::default() }
    }
}

/// A validated fractional optimizer with its constants computed once in f64.
#[derive(Debug, Clone, PartialEq)]
pub struct FracGd {
    cfg: FracConfig,
    /// `1 / Gamma(2 - alpha)`.
    c: f64,
    /// `c_N` (1 unless GL sum form).
    c_n: f64,
    /// `kappa` (0 unless Caputo).
    kappa: f64,
    /// GL history weights of order alpha - 1.
    hist_w: Vec<f64>,
}

/// State of a fractional optimizer.
#[derive(Debug, Clone, PartialEq)]
pub struct FracState<F> {
    /// Momentum buffer.
    pub buffer: Vec<F>,
    /// Previous gradient (Caputo only; empty otherwise).
    pub g_prev: Vec<F>,
    /// Ring of the last K gradients, slot-major (GL history form only; empty otherwise).
    pub history: Vec<F>,
    /// Second moment (only with the option; empty otherwise).
    pub v: Vec<F>,
    /// Steps taken.
    pub t: usize,
}

impl FracGd {
    /// Validates the hyperparameters (every invalid one is reported) and computes the constants.
    pub fn new(cfg: FracConfig) -> Result<Self, FracError> {
        let mut ch = Checks::default();
        ch.check(open(cfg.alpha, 0.0, 2.0), "alpha", cfg.alpha, "0 < alpha < 2");
        check_momentum(&mut ch, cfg.lr, cfg.momentum, cfg.dampening, cfg.nesterov, cfg.weight_decay);
        ch.check(cfg.terminal.is_finite(), "terminal", cfg.terminal, "a finite number");
        ch.check(cfg.rho.is_finite() && cfg.rho > 0.0, "rho", cfg.rho, "a finite number > 0");
        ch.check(cfg.r_max.is_finite() && cfg.r_max > cfg.rho, "r_max", cfg.r_max, "a finite number > rho");
        ch.check(cfg.gl_nodes >= 1, "gl_nodes", cfg.gl_nodes as f64, "an integer >= 1");
        ch.check(cfg.zeta.is_finite() && cfg.zeta >= 0.0, "zeta", cfg.zeta, "a finite number >= 0");
        ch.check(
            cfg.kappa_max.is_finite() && cfg.kappa_max > 0.0,
            "kappa_max",
            cfg.kappa_max,
            "a finite number > 0",
        );
        if let GlForm::History { len } = cfg.gl_form {
            ch.check(len >= 1, "gl_form.len", len as f64, "an integer >= 1");
        }
        if let Some((beta2, eps)) = cfg.second_moment {
            ch.check(beta2.is_finite() && (0.0..1.0).contains(&beta2), "beta2", beta2, "0 <= beta2 < 1");
            ch.check(eps.is_finite() && eps > 0.0, "eps", eps, "a finite number > 0");
        }
        ch.finish()?;
        let a = cfg.alpha;
        let unit = a == 1.0;
        let c = if unit { 1.0 } else { 1.0 / gamma(2.0 - a) };
        let c_n = match (cfg.kind, cfg.gl_form) {
            (FracKind::GrunwaldLetnikov, GlForm::Sum) if !unit => Self::c_n(a, cfg.gl_nodes),
            _ => 1.0,
        };
        let kappa = if unit || cfg.kind != FracKind::Caputo {
            0.0
        } else {
            ((a - 1.0).max(0.0) / (2.0 - a)).min(cfg.kappa_max)
        };
        let hist_w = match (cfg.kind, cfg.gl_form) {
            (FracKind::GrunwaldLetnikov, GlForm::History { len }) => crate::grid::gl_weights(a - 1.0, len),
            _ => Vec::new(),
        };
        validated(Checks::default(), Self { cfg, c, c_n, kappa, hist_w })
    }

    /// `c_N = N^(alpha-1) Gamma(N+1-alpha) / Gamma(N)`, through ln Gamma.
    pub fn c_n(alpha: f64, n: usize) -> f64 {
        let nf = n as f64;
        ((alpha - 1.0) * nf.ln() + ln_gamma(nf + 1.0 - alpha) - ln_gamma(nf)).exp()
    }

    /// The hyperparameters.
    pub fn config(&self) -> &FracConfig {
        &self.cfg
    }

    /// `(C, c_N, kappa)` as computed at construction.
    pub fn constants(&self) -> (f64, f64, f64) {
        (self.c, self.c_n, self.kappa)
    }

    /// The multiplier `m = C r^(1-alpha)`, `r = clamp(|theta - a|, rho, R)`, in f64 (for tests and docs).
    pub fn multiplier(&self, theta: f64) -> f64 {
        if self.cfg.alpha == 1.0 {
            return 1.0;
        }
        let r = (theta - self.cfg.terminal).abs().clamp(self.cfg.rho, self.cfg.r_max);
        self.c * r.powf(1.0 - self.cfg.alpha)
    }

    /// The per-step constants rounded to `F`.
    fn consts<F: Real>(&self) -> Consts<F> {
        let cfg = &self.cfg;
        Consts {
            unit: cfg.alpha == 1.0,
            sqrt_form: cfg.alpha == 1.5,
            a: F::of(cfg.terminal),
            rho: F::of(cfg.rho),
            r_max: F::of(cfg.r_max),
            c: F::of(self.c),
            c_n: F::of(self.c_n),
            one_minus_alpha: F::of(1.0 - cfg.alpha),
            kappa: F::of(self.kappa),
            zeta: F::of(cfg.zeta),
        }
    }

    /// The fractional direction `phi` of one parameter at `theta` with gradient `g` (weight decay
    /// already added) and previous gradient `g_prev` (used by CFGD only), exactly as a step computes
    /// it. The GL history form needs the history and is not covered here: it gives `m g` on a first
    /// step.
    pub fn phi<F: Real>(&self, theta: F, g: F, g_prev: F) -> F {
        self.direction(&self.consts(), theta, g, g_prev, g)
    }

    /// `phi` for one parameter: the fractional direction before momentum.
    #[inline(always)]
    fn direction<F: Real>(&self, k: &Consts<F>, theta: F, g: F, g_prev: F, hist_sum: F) -> F {
        if k.unit {
            return g;
        }
        let r = k.clamp_r(theta);
        let m = if k.sqrt_form { k.c / r.sqrt() } else { k.c * r.powf(k.one_minus_alpha) };
        match self.cfg.kind {
            FracKind::RiemannLiouville => m * g,
            FracKind::GrunwaldLetnikov if self.hist_w.is_empty() => k.c_n * m * g,
            FracKind::GrunwaldLetnikov => m * hist_sum,
            FracKind::Caputo => k.caputo(m, g, g_prev),
        }
    }
}

/// The heavy-ball settings of one step, rounded to `F`.
#[derive(Clone, Copy)]
struct Heavy<F> {
    lr: F,
    mu: F,
    omt: F,
    wd: F,
    first: bool,
    has_m: bool,
    nest: bool,
    decay: bool,
}

impl<F: Real> Heavy<F> {
    #[inline(always)]
    fn apply(&self, phi: F, b: &mut F) -> F {
        heavy_ball(phi, b, self.first, self.mu, self.omt, self.nest, self.has_m)
    }

    /// One pass over the parameters with the direction `dir(theta, g)`. The usual settings
    /// (momentum without Nesterov or weight decay, past the first step) get a loop without
    /// branches, which vectorizes; the others the same arithmetic with the branches in the loop.
    #[inline(always)]
    fn sweep(&self, params: &mut [F], grad: &[F], buffer: &mut [F], dir: impl Fn(F, F) -> F) {
        let Heavy { lr, mu, omt, wd, first, has_m, nest, decay } = *self;
        if !first && has_m && !nest && !decay {
            for ((p, &g), b) in params.iter_mut().zip(grad).zip(buffer.iter_mut()) {
                let theta = *p;
                *b = mu * *b + omt * dir(theta, g);
                *p = theta - lr * *b;
            }
            return;
        }
        for ((p, &g0), b) in params.iter_mut().zip(grad).zip(buffer.iter_mut()) {
            let theta = *p;
            let g = if decay { g0 + wd * theta } else { g0 };
            let u = heavy_ball(dir(theta, g), b, first, mu, omt, nest, has_m);
            *p = theta - lr * u;
        }
    }
}

impl<F: Real> Consts<F> {
    /// The CFGD direction `m (g + clip(kappa (g - g_prev), -zeta |g|, zeta |g|))`, the clip as selects.
    #[inline(always)]
    fn caputo(&self, m: F, g: F, g_prev: F) -> F {
        let bound = self.zeta * g.abs();
        let c = self.kappa * (g - g_prev);
        let c = if c < -bound { -bound } else { c };
        let c = if c > bound { bound } else { c };
        m * (g + c)
    }

    /// `clamp(|theta - a|, rho, R)` as two selects.
    #[inline(always)]
    fn clamp_r(&self, theta: F) -> F {
        let d = (theta - self.a).abs();
        let d = if d < self.rho { self.rho } else { d };
        if d > self.r_max { self.r_max } else { d }
    }
}

/// Per-step constants rounded to `F` once.
#[derive(Clone, Copy)]
struct Consts<F> {
    unit: bool,
    sqrt_form: bool,
    a: F,
    rho: F,
    r_max: F,
    c: F,
    c_n: F,
    one_minus_alpha: F,
    kappa: F,
    zeta: F,
}

impl<F: Real> Optimizer<F> for FracGd {
    type State = FracState<F>;

    fn init(&self, n: usize) -> FracState<F> {
        let caputo = self.cfg.kind == FracKind::Caputo;
        FracState {
            buffer: vec![F::zero(); n],
            g_prev: if caputo { vec![F::zero(); n] } else { Vec::new() },
            history: vec![F::zero(); n * self.hist_w.len()],
            v: if self.cfg.second_moment.is_some() { vec![F::zero(); n] } else { Vec::new() },
            t: 0,
        }
    }

    fn learning_rate(&self) -> f64 {
        self.cfg.lr
    }

    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut FracState<F>,
    ) -> Result<StepInfo, Divergence> {
        let n = params.len();
        check_len(n, grad.len(), state.buffer.len());
        let grad_norm = checked_norm(grad, state.t)?;
        let cfg = &self.cfg;
        let k = self.consts::<F>();
        let (lr_f, mu, omt, wd) =
            (F::of(lr), F::of(cfg.momentum), F::of(1.0 - cfg.dampening), F::of(cfg.weight_decay));
        let (first, has_m, nest, decay) =
            (state.t == 0, cfg.momentum != 0.0, cfg.nesterov, cfg.weight_decay != 0.0);
        let caputo = cfg.kind == FracKind::Caputo;
        let kh = self.hist_w.len();
        let slot = if kh > 0 { state.t % kh } else { 0 };
        let filled = (state.t + 1).min(kh);
        let hb = Heavy { lr: lr_f, mu, omt, wd, first, has_m, nest, decay };
        if kh == 0 && cfg.second_moment.is_none() {
            // The common forms, with the choice of direction made once, outside the loop, so that
            // the loop vectorizes. Bitwise the same arithmetic as `direction`.
            let r = move |theta: F| k.clamp_r(theta);
            match (k.unit, k.sqrt_form, cfg.kind) {
                (true, _, _) => hb.sweep(params, grad, &mut state.buffer, |_, g| g),
                (false, true, FracKind::RiemannLiouville) => {
                    hb.sweep(params, grad, &mut state.buffer, |t, g| k.c / r(t).sqrt() * g)
                }
                (false, true, FracKind::GrunwaldLetnikov) => {
                    hb.sweep(params, grad, &mut state.buffer, |t, g| k.c_n * (k.c / r(t).sqrt()) * g)
                }
                (false, false, FracKind::RiemannLiouville) => {
                    hb.sweep(params, grad, &mut state.buffer, |t, g| k.c * r(t).powf(k.one_minus_alpha) * g)
                }
                (false, false, FracKind::GrunwaldLetnikov) => {
                    hb.sweep(params, grad, &mut state.buffer, |t, g| {
                        k.c_n * (k.c * r(t).powf(k.one_minus_alpha)) * g
                    })
                }
                (false, true, FracKind::Caputo) if !first && has_m && !nest && !decay => {
                    // The usual settings at the spec's order: a branch-free loop.
                    for (((p, &g), b), gp) in
                        params.iter_mut().zip(grad).zip(state.buffer.iter_mut()).zip(state.g_prev.iter_mut())
                    {
                        let theta = *p;
                        let phi = k.caputo(k.c / r(theta).sqrt(), g, *gp);
                        *gp = g;
                        *b = mu * *b + omt * phi;
                        *p = theta - lr_f * *b;
                    }
                }
                (false, _, FracKind::Caputo) => {
                    let gp = &mut state.g_prev;
                    for (((p, &g0), b), gp) in
                        params.iter_mut().zip(grad).zip(state.buffer.iter_mut()).zip(gp)
                    {
                        let theta = *p;
                        let g = if decay { g0 + wd * theta } else { g0 };
                        let prev = if first { g } else { *gp };
                        *gp = g;
                        let u = hb.apply(self.direction(&k, theta, g, prev, g), b);
                        *p = theta - lr_f * u;
                    }
                }
            }
            state.t += 1;
            return Ok(StepInfo { grad_norm });
        }
        let sm = cfg.second_moment.map(|(b2, eps)| {
            (F::of(b2), F::of(1.0 - b2), F::of((1.0 - b2.powi(state.t as i32 + 1)).sqrt()), F::of(eps))
        });
        for i in 0..n {
            let theta = params[i];
            let g = if decay { grad[i] + wd * theta } else { grad[i] };
            let g_prev = if caputo { if first { g } else { state.g_prev[i] } } else { g };
            let mut hist_sum = F::zero();
            if kh > 0 {
                state.history[slot * n + i] = g;
                for (j, &w) in self.hist_w.iter().enumerate().take(filled) {
                    let s = (slot + kh - j) % kh;
                    hist_sum = hist_sum + F::of(w) * state.history[s * n + i];
                }
            }
            let phi = self.direction(&k, theta, g, g_prev, hist_sum);
            if caputo {
                state.g_prev[i] = g;
            }
            let mut u = hb.apply(phi, &mut state.buffer[i]);
            if let Some((b2, b2c, bc2_sqrt, eps)) = sm {
                let v = &mut state.v[i];
                *v = b2 * *v + b2c * phi * phi;
                u = u / (v.sqrt() / bc2_sqrt + eps);
            }
            params[i] = theta - lr_f * u;
        }
        state.t += 1;
        Ok(StepInfo { grad_norm })
    }
}
