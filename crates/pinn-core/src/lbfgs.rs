//! L-BFGS with the More-Thuente line search, on buffers made once: no allocation per iteration.
//!
//! The algorithm is that of argmin 0.10's `LBFGS` with its `MoreThuenteLineSearch` (which this
//! crate called before), step for step and operation for operation but for its dot products,
//! which are summed in eight lanes here (in index order in argmin). With `in_order` set, the
//! same points are evaluated, in the same order, to the same bits as argmin
//! (crates/pinn-core/tests/lbfgs.rs runs both side by side). argmin's version allocates several parameter-sized vectors per iteration (its
//! vector operations return new vectors, each line search is a fresh executor with its own state)
//! and the allocator's page faults and copies took about a third of a refinement of the 3 x 64
//! network; here the two-loop recursion writes into fixed buffers.
//!
//! Two-loop recursion (Nocedal and Wright, Algorithm 7.4), with the last `m` pairs
//! `s_k = x_(k+1) - x_k`, `y_k = g_(k+1) - g_k`, `rho_k = 1 / (y_k . s_k)`, and
//! `gamma = (s . y) / (y . y)` of the newest pair:
//!
//! ```text
//! q = g;  for k newest to oldest: a_k = rho_k (s_k . q),  q = q - a_k y_k
//! r = gamma q;  for k oldest to newest: b = rho_k (y_k . r),  r = r + (a_k - b) s_k
//! d = -r
//! ```
//!
//! The line search finds a step `t` along `d` that satisfies the strong Wolfe conditions
//! `f(x + t d) <= f(x) + c1 t g.d` and `|g(x + t d).d| <= c2 |g.d|` (c1 = 1e-4, c2 = 0.9), by the
//! safeguarded cubic and quadratic interpolation of More and Thuente (1994), MINPACK-2's dcsrch
//! and dcstep.

/// Why a minimization stopped.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Stop {
    /// The iteration limit.
    MaxIters,
    /// The gradient's norm or the change of the loss fell below its tolerance.
    Converged,
    /// The line search could not go on (argmin's `SolverExit`, in its words).
    Exit(String),
}

impl Stop {
    /// argmin's text of the reason.
    pub(crate) fn text(&self) -> &str {
        match self {
            Stop::MaxIters => "Maximum number of iterations reached",
            Stop::Converged => "Solver converged",
            Stop::Exit(s) => s,
        }
    }
}

/// The loss as the minimizer sees it: `cost(x)` and `gradient(x)` of the point last asked, with
/// argmin's calling pattern (the line search asks for the cost, then the gradient of the same
/// point; the caller's evaluator keeps the last point).
pub(crate) trait Evaluate {
    /// The loss at `x`.
    fn cost(&mut self, x: &[f64]) -> f64;
    /// The gradient at `x`, written to `g`.
    fn gradient(&mut self, x: &[f64], g: &mut [f64]);
}

/// Settings of [`minimize`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Settings {
    /// Iteration limit.
    pub iterations: usize,
    /// Pairs kept, at least 1.
    pub memory: usize,
    /// Stop when the gradient's 2-norm is below it.
    pub tol_grad: f64,
    /// Stop when `|f_prev - f| < tol_cost`.
    pub tol_cost: f64,
    /// Dot products in index order, as argmin sums them: then every evaluated point is argmin's
    /// to the bit (slower; for the comparison with argmin).
    pub in_order: bool,
}

/// `sum a_i b_i`: in eight lanes (lane `k` sums the products of indices `8 j + k`, the lanes
/// added pairwise in a fixed order, then the tail), or in index order as argmin-math sums it
/// (`in_order`). A sum in index order is one chain of dependent additions, four cycles each: the
/// two-loop recursion's 2m of them were a quarter of a refinement's time; the lanes run at the
/// vector units' throughput. Either way the result depends on nothing but `a` and `b`.
#[inline]
fn dot(a: &[f64], b: &[f64], in_order: bool) -> f64 {
    if in_order {
        return a.iter().zip(b).map(|(a, b)| a * b).sum();
    }
    let mut acc = [0.0f64; 8];
    let (ca, ra) = a.as_chunks::<8>();
    let (cb, rb) = b.as_chunks::<8>();
    for (x, y) in ca.iter().zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Minimizes from `x`: returns the iterations run and why it stopped; `x` is left at the last
/// accepted point. Its vector loops run compiled for the CPU's best instruction set (pulp's
/// dispatch, as the network's element-wise loops).
pub(crate) fn minimize(eval: &mut impl Evaluate, x: &mut Vec<f64>, cfg: &Settings) -> (usize, Stop) {
    pulp::Arch::new().dispatch(Minimize { eval, x, cfg })
}

/// [`minimize`] as pulp runs it (see `mlp::Pass`).
struct Minimize<'a, E> {
    eval: &'a mut E,
    x: &'a mut Vec<f64>,
    cfg: &'a Settings,
}

impl<E: Evaluate> pulp::WithSimd for Minimize<'_, E> {
    type Output = (usize, Stop);

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> (usize, Stop) {
        minimize_body(self.eval, self.x, self.cfg)
    }
}

#[inline(always)]
fn minimize_body(eval: &mut impl Evaluate, x: &mut Vec<f64>, cfg: &Settings) -> (usize, Stop) {
    let n = x.len();
    let m = cfg.memory.max(1);
    let mut g = vec![0.0; n];
    // argmin's init: the cost and the gradient of the initial point (an evaluator that keeps its
    // last point answers from it).
    let mut cost = eval.cost(x);
    eval.gradient(x, &mut g);
    let mut prev_cost = f64::INFINITY;
    // The pairs: a ring of `m` slots, `len` filled, the oldest at `head` (the k-th oldest at
    // `(head + k) % m`).
    let mut s = vec![vec![0.0; n]; m];
    let mut y = vec![vec![0.0; n]; m];
    let (mut head, mut len) = (0usize, 0usize);
    // Per slot, `y . s` and `y . y` of its pair, computed once when the pair is stored (argmin
    // computes them again every iteration; the same sums of the same products, so the same bits:
    // `s . y` and `y . s` differ only in the order of each product's factors).
    let (mut ys, mut yy) = (vec![0.0; m], vec![0.0; m]);
    let (mut alpha, mut rho) = (vec![0.0; m], vec![0.0; m]);
    let mut q = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut xt = vec![0.0; n];
    let mut gt = vec![0.0; n];
    let mut iter = 0usize;
    loop {
        // argmin's termination checks, before every iteration: the solver's, then the limit.
        if g.iter().map(|a| a.powi(2)).sum::<f64>().sqrt() < cfg.tol_grad
            || (prev_cost - cost).abs() < cfg.tol_cost
        {
            return (iter, Stop::Converged);
        }
        if iter >= cfg.iterations {
            return (iter, Stop::MaxIters);
        }
        let gamma = if len > 0 {
            let newest = (head + len - 1) % m;
            ys[newest] / yy[newest]
        } else {
            1.0
        };
        q.copy_from_slice(&g);
        for k in (0..len).rev() {
            let slot = (head + k) % m;
            let (sk, yk) = (&s[slot], &y[slot]);
            let rho_t = 1.0 / ys[slot];
            let alpha_t = dot(sk, &q, cfg.in_order) * rho_t;
            q.iter_mut().zip(yk).for_each(|(q, y)| *q -= y * alpha_t);
            rho[k] = rho_t;
            alpha[k] = alpha_t;
        }
        d.iter_mut().zip(&q).for_each(|(r, q)| *r = q * gamma);
        for k in 0..len {
            let (sk, yk) = (&s[(head + k) % m], &y[(head + k) % m]);
            let beta = dot(yk, &d, cfg.in_order) * rho[k];
            let c = alpha[k] - beta;
            d.iter_mut().zip(sk).for_each(|(r, s)| *r += s * c);
        }
        d.iter_mut().for_each(|r| *r *= -1.0);
        // The line search from (x, cost, g) along d: on success the trial point (xt, ft, gt).
        let ft = match line_search(eval, x, cost, &g, &d, &mut xt, &mut gt, cfg.in_order) {
            Ok(ft) => ft,
            // argmin's executor counts the iteration whose line search gave up.
            Err(e) => return (iter + 1, Stop::Exit(format!("Line search terminated with: '{e}'"))),
        };
        // argmin's LBFGS asks the gradient of the accepted point once more: the point the line
        // search evaluated last, whose gradient `gt` holds, unless the point has a NaN, which
        // argmin's evaluator (comparing the point with its last) would evaluate again.
        if xt.iter().any(|v| v.is_nan()) {
            eval.gradient(&xt, &mut gt);
        }
        if iter >= m {
            head = (head + 1) % m;
            len -= 1;
        }
        let k = (head + len) % m; // the slot after the newest
        s[k].iter_mut().zip(xt.iter().zip(x.iter())).for_each(|(s, (a, b))| *s = a - b);
        y[k].iter_mut().zip(gt.iter().zip(&g)).for_each(|(y, (a, b))| *y = a - b);
        ys[k] = dot(&y[k], &s[k], cfg.in_order);
        yy[k] = dot(&y[k], &y[k], cfg.in_order);
        len += 1;
        std::mem::swap(x, &mut xt);
        std::mem::swap(&mut g, &mut gt);
        prev_cost = cost;
        cost = ft;
        iter += 1;
    }
}

/// A point of the line search: step, loss and directional derivative.
#[derive(Debug, Clone, Copy)]
struct Step {
    x: f64,
    fx: f64,
    gx: f64,
}

/// What the line search's errors say (argmin's `ConditionViolated { text }` displays as
/// `Condition violated: "text"`).
fn violated(text: &str) -> String {
    format!("Condition violated: {text:?}")
}

/// The More-Thuente line search of argmin 0.10 from `x` (loss `finit`, gradient `g`) along `d`,
/// initial step 1: the accepted point in `xt`, `gt`, its loss returned, or the reason it gave up.
/// The conditions are written as argmin (and MINPACK) write them.
#[allow(clippy::too_many_arguments, clippy::nonminimal_bool)]
#[inline(always)]
fn line_search(
    eval: &mut impl Evaluate,
    x: &[f64],
    finit: f64,
    g: &[f64],
    d: &[f64],
    xt: &mut [f64],
    gt: &mut [f64],
    in_order: bool,
) -> Result<f64, String> {
    let (ftol, gtol, xtrapf, xtol) = (1e-4, 0.9, 4.0, 1e-10);
    let (stpmin, stpmax) = (f64::EPSILON.sqrt(), f64::INFINITY);
    let finit = if finit.is_infinite() { eval.cost(x) } else { finit };
    let dginit = dot(g, d, in_order);
    if dginit >= 0.0 {
        return Err(violated("`MoreThuenteLineSearch`: Search direction must be a descent direction."));
    }
    let mut stage1 = true;
    let mut brackt = false;
    let dgtest = ftol * dginit;
    let mut width = stpmax - stpmin;
    let mut width1 = 2.0 * width;
    let mut stp = Step { x: 1.0, fx: f64::NAN, gx: f64::NAN };
    let mut stx = Step { x: 0.0, fx: finit, gx: dginit };
    let mut sty = Step { x: 0.0, fx: finit, gx: dginit };
    let mut infoc = 1usize;
    loop {
        let mut info = 0;
        let (stmin, stmax) = if brackt {
            (stx.x.min(sty.x), stx.x.max(sty.x))
        } else {
            (stx.x, stp.x + xtrapf * (stp.x - stx.x))
        };
        stp.x = stp.x.max(stpmin);
        stp.x = stp.x.min(stpmax);
        if (brackt && (stp.x <= stmin || stp.x >= stmax))
            || (brackt && (stmax - stmin) <= xtol * stmax)
            || infoc == 0
        {
            stp.x = stx.x;
        }
        xt.iter_mut().zip(x.iter().zip(d)).for_each(|(t, (x, d))| *t = x + d * stp.x);
        let f = eval.cost(xt);
        eval.gradient(xt, gt);
        let dg = dot(d, gt, in_order);
        let ftest1 = finit + stp.x * dgtest;
        if (brackt && (stp.x <= stmin || stp.x >= stmax)) || infoc == 0 {
            info = 6;
        }
        if (stp.x - stpmax).abs() < f64::EPSILON && f <= ftest1 && dg <= dgtest {
            info = 5;
        }
        if (stp.x - stpmin).abs() < f64::EPSILON && (f > ftest1 || dg >= dgtest) {
            info = 4;
        }
        if brackt && stmax - stmin <= xtol * stmax {
            info = 2;
        }
        if f <= ftest1 && dg.abs() <= gtol * (-dginit) {
            info = 1;
        }
        if info != 0 {
            return Ok(f);
        }
        if stage1 && f <= ftest1 && dg >= ftol.min(gtol) * dginit {
            stage1 = false;
        }
        if stage1 && f <= stp.fx && f > ftest1 {
            let fm = f - stp.x * dgtest;
            let fxm = stx.fx - stx.x * dgtest;
            let fym = sty.fx - sty.x * dgtest;
            let dgm = dg - dgtest;
            let dgxm = stx.gx - dgtest;
            let dgym = sty.gx - dgtest;
            let (stx1, sty1, stp1, brackt1, c) = cstep(
                Step { x: stx.x, fx: fxm, gx: dgxm },
                Step { x: sty.x, fx: fym, gx: dgym },
                Step { x: stp.x, fx: fm, gx: dgm },
                brackt,
                stmin,
                stmax,
            )?;
            stx.x = stx1.x;
            sty.x = sty1.x;
            stx.fx += stx1.x * dgtest;
            sty.fx += sty1.x * dgtest;
            stx.gx += dgtest;
            sty.gx += dgtest;
            brackt = brackt1;
            stp = stp1;
            infoc = c;
        } else {
            let (stx1, sty1, stp1, brackt1, c) =
                cstep(stx, sty, Step { x: stp.x, fx: f, gx: dg }, brackt, stmin, stmax)?;
            stx = stx1;
            sty = sty1;
            stp = stp1;
            brackt = brackt1;
            infoc = c;
        }
        if brackt {
            if (sty.x - stx.x).abs() >= 0.66 * width1 {
                stp.x = stx.x + 0.5 * (sty.x - stx.x);
            }
            width1 = width;
            width = (sty.x - stx.x).abs();
        }
    }
}

/// `s (theta / s)^2 - (a / s) (b / s)`'s root times `s`, `s` the largest of the three (argmin's
/// `max_by` of `partial_cmp`: the last of equal maxima), or the error when one is not finite.
fn gamma_of(theta: f64, a: f64, b: f64, clamp_zero: bool) -> Result<f64, String> {
    let tmp = [theta, a, b];
    if tmp.iter().any(|n| n.is_nan() || n.is_infinite()) {
        let who = if clamp_zero { "`MoreThuenteLineSearch`" } else { "MoreThuenteLineSearch" };
        return Err(violated(&format!("{who}: NaN or Inf encountered during iteration")));
    }
    let s = *tmp.iter().max_by(|x, y| x.partial_cmp(y).expect("finite")).expect("three values");
    let inner = (theta / s).powi(2) - (a / s) * (b / s);
    Ok(s * if clamp_zero { 0.0f64.max(inner).sqrt() } else { inner.sqrt() })
}

/// MINPACK-2's dcstep as argmin 0.10 has it: the safeguarded step, the updated interval and
/// whether it brackets a minimizer, and the case taken (`info`, 0 when nothing was done).
fn cstep(
    stx: Step,
    sty: Step,
    stp: Step,
    brackt: bool,
    stpmin: f64,
    stpmax: f64,
) -> Result<(Step, Step, Step, bool, usize), String> {
    let mut brackt = brackt;
    if (brackt && (stp.x <= stx.x.min(sty.x) || stp.x >= stx.x.max(sty.x)))
        || stx.gx * (stp.x - stx.x) >= 0.0
        || stpmax < stpmin
    {
        return Ok((stx, sty, stp, brackt, 0));
    }
    let sgnd = stp.gx * (stx.gx / stx.gx.abs());
    let (info, bound, mut stpf);
    if stp.fx > stx.fx {
        info = 1;
        bound = true;
        let theta = 3.0 * (stx.fx - stp.fx) / (stp.x - stx.x) + stx.gx + stp.gx;
        let mut gamma = gamma_of(theta, stx.gx, stp.gx, false)?;
        if stp.x < stx.x {
            gamma = -gamma;
        }
        let p = (gamma - stx.gx) + theta;
        let q = ((gamma - stx.gx) + gamma) + stp.gx;
        let r = p / q;
        let stpc = stx.x + r * (stp.x - stx.x);
        let stpq =
            stx.x + ((stx.gx / ((stx.fx - stp.fx) / (stp.x - stx.x) + stx.gx)) / 2.0) * (stp.x - stx.x);
        stpf = if (stpc - stx.x).abs() < (stpq - stx.x).abs() { stpc } else { stpc + (stpq - stpc) / 2.0 };
        brackt = true;
    } else if sgnd < 0.0 {
        info = 2;
        bound = false;
        let theta = 3.0 * (stx.fx - stp.fx) / (stp.x - stx.x) + stx.gx + stp.gx;
        let mut gamma = gamma_of(theta, stx.gx, stp.gx, false)?;
        if stp.x > stx.x {
            gamma = -gamma;
        }
        let p = (gamma - stp.gx) + theta;
        let q = ((gamma - stp.gx) + gamma) + stx.gx;
        let r = p / q;
        let stpc = stp.x + r * (stx.x - stp.x);
        let stpq = stp.x + (stp.gx / (stp.gx - stx.gx)) * (stx.x - stp.x);
        stpf = if (stpc - stp.x).abs() > (stpq - stp.x).abs() { stpc } else { stpq };
        brackt = true;
    } else if stp.gx.abs() < stx.gx.abs() {
        info = 3;
        bound = true;
        let theta = 3.0 * (stx.fx - stp.fx) / (stp.x - stx.x) + stx.gx + stp.gx;
        let mut gamma = gamma_of(theta, stx.gx, stp.gx, true)?;
        if stp.x > stx.x {
            gamma = -gamma;
        }
        let p = (gamma - stp.gx) + theta;
        let q = (gamma + (stx.gx - stp.gx)) + gamma;
        let r = p / q;
        let stpc = if r < 0.0 && gamma != 0.0 {
            stp.x + r * (stx.x - stp.x)
        } else if stp.x > stx.x {
            stpmax
        } else {
            stpmin
        };
        let stpq = stp.x + (stp.gx / (stp.gx - stx.gx)) * (stx.x - stp.x);
        let c_closer = (stp.x - stpc).abs() < (stp.x - stpq).abs();
        stpf = if brackt {
            if c_closer { stpc } else { stpq }
        } else if (stp.x - stpc).abs() > (stp.x - stpq).abs() {
            stpc
        } else {
            stpq
        };
    } else {
        info = 4;
        bound = false;
        stpf = if brackt {
            let theta = 3.0 * (stp.fx - sty.fx) / (sty.x - stp.x) + sty.gx + stp.gx;
            let mut gamma = gamma_of(theta, sty.gx, stp.gx, false)?;
            if stp.x > sty.x {
                gamma = -gamma;
            }
            let p = (gamma - stp.gx) + theta;
            let q = ((gamma - stp.gx) + gamma) + sty.gx;
            let r = p / q;
            stp.x + r * (sty.x - stp.x)
        } else if stp.x > stx.x {
            stpmax
        } else {
            stpmin
        };
    }
    let (mut stx_o, mut sty_o, mut stp_o) = (stx, sty, stp);
    if stp_o.fx > stx_o.fx {
        sty_o = stp_o;
    } else {
        if sgnd < 0.0 {
            sty_o = stx_o;
        }
        stx_o = stp_o;
    }
    stpf = stpmax.min(stpf);
    stpf = stpmin.max(stpf);
    stp_o.x = stpf;
    if brackt && bound {
        stp_o.x = if sty_o.x > stx_o.x {
            stp_o.x.min(stx_o.x + 0.66 * (sty_o.x - stx_o.x))
        } else {
            stp_o.x.max(stx_o.x + 0.66 * (sty_o.x - stx_o.x))
        };
    }
    Ok((stx_o, sty_o, stp_o, brackt, info))
}
