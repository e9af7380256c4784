//! The fractional operators against closed forms and identities.

use fracgrad::grid::{caputo_l1, caputo_l2, gl_derivative, power_rule, rl_derivative, rl_integral};
use fracgrad::special::{gamma, mittag_leffler};
use proptest::prelude::*;

fn samples(n: usize, h: f64, f: impl Fn(f64) -> f64) -> Vec<f64> {
    (0..=n).map(|j| f(j as f64 * h)).collect()
}

/// Max relative error over the grid points with t >= t_min.
fn max_rel(got: &[f64], h: f64, t_min: f64, want: impl Fn(f64) -> f64) -> f64 {
    got.iter()
        .enumerate()
        .filter(|(j, _)| *j as f64 * h >= t_min)
        .map(|(j, g)| {
            let w = want(j as f64 * h);
            (g - w).abs() / w.abs().max(1e-3)
        })
        .fold(0.0, f64::max)
}

/// Caputo derivative with the scheme for the order's range.
fn caputo(alpha: f64, h: f64, f: &[f64], df0: f64) -> Vec<f64> {
    if alpha < 1.0 { caputo_l1(alpha, h, f).unwrap() } else { caputo_l2(alpha, h, f, df0).unwrap() }
}

/// A grid operator under test.
type GridOp<'a> = dyn Fn(&[f64]) -> Vec<f64> + 'a;

fn order() -> impl Strategy<Value = f64> {
    prop_oneof![0.1..0.9f64, 1.1..1.9f64]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn power_rule_riemann_liouville_and_caputo(alpha in order(), k in prop::sample::select(vec![1.0, 2.0, 2.5, 3.0])) {
        let (n, h) = (1000, 1e-3);
        let f = samples(n, h, |t| t.powf(k));
        let df0 = if k == 1.0 { 1.0 } else { 0.0 };
        let rl = rl_derivative(alpha, h, &f, df0).unwrap();
        prop_assert!(max_rel(&rl, h, 0.1, |t| power_rule(alpha, k, t)) < 2e-2);
        let c = caputo(alpha, h, &f, df0);
        // Caputo: the power rule for k > ceil(alpha) - 1, zero for the integer k = 1 when alpha > 1.
        let want = |t: f64| if alpha > 1.0 && k == 1.0 { 0.0 } else { power_rule(alpha, k, t) };
        prop_assert!(max_rel(&c, h, 0.1, want) < 2e-2);
    }

    #[test]
    fn constant_rl_versus_caputo(alpha in 0.05..0.95f64, c in -5.0..5.0f64) {
        let (n, h) = (200, 5e-3);
        let f = vec![c; n + 1];
        prop_assert!(caputo_l1(alpha, h, &f).unwrap().iter().all(|v| *v == 0.0));
        let rl = rl_derivative(alpha, h, &f, 0.0).unwrap();
        prop_assert!(max_rel(&rl, h, h, |t| c * t.powf(-alpha) / gamma(1.0 - alpha)) < 1e-12);
    }

    #[test]
    fn integral_of_a_constant_is_exact(lambda in 0.1..1.9f64) {
        // I^lambda 1 = t^lambda / Gamma(1 + lambda); the product trapezoid is exact for it.
        let (n, h) = (100, 0.01);
        let i = rl_integral(lambda, h, &vec![1.0; n + 1]).unwrap();
        prop_assert!(max_rel(&i, h, h, |t| t.powf(lambda) / gamma(1.0 + lambda)) < 1e-12);
    }

    #[test]
    fn semigroup(a in 0.2..1.5f64, b in 0.2..1.5f64) {
        // I^a I^b t^2 = I^(a+b) t^2 = Gamma(3) / Gamma(3 + a + b) t^(2 + a + b).
        let (n, h) = (400, 5e-3);
        let f = samples(n, h, |t| t * t);
        let ab = rl_integral(a, h, &rl_integral(b, h, &f).unwrap()).unwrap();
        prop_assert!(max_rel(&ab, h, 0.2, |t| power_rule(-(a + b), 2.0, t)) < 1e-3);
        let direct = rl_integral(a + b, h, &f).unwrap();
        prop_assert!(max_rel(&direct, h, 0.2, |t| power_rule(-(a + b), 2.0, t)) < 1e-3);
    }

    #[test]
    fn derivative_undoes_integral(a in order()) {
        let (n, h) = (1000, 2e-3);
        // f(0) = 0 so that I^a f ~ t^(1+a): it and its slope vanish at 0 and it is smooth enough.
        let f = samples(n, h, |t| t.sin() + t * t);
        let i = rl_integral(a, h, &f).unwrap();
        let d = rl_derivative(a, h, &i, 0.0).unwrap();
        prop_assert!(max_rel(&d, h, 0.5, |t| t.sin() + t * t) < 1e-2);
    }

    #[test]
    fn grunwald_letnikov_agrees_with_riemann_liouville(alpha in order()) {
        let (n, h) = (2000, 5e-4);
        let f = samples(n, h, |t| t * t + t.powi(3)); // f(0) = f'(0) = 0: RL = Caputo, smooth
        let gl = gl_derivative(alpha, h, &f, None).unwrap();
        let rl = rl_derivative(alpha, h, &f, 0.0).unwrap();
        prop_assert!(max_rel(&gl, h, 0.2, |t| rl[(t / h).round() as usize]) < 5e-3);
    }

    #[test]
    fn linearity(alpha in order(), a in -3.0..3.0f64, b in -3.0..3.0f64, data in prop::collection::vec(-1.0..1.0f64, 40)) {
        let h = 0.05;
        let f: Vec<f64> = data[..20].to_vec();
        let g: Vec<f64> = data[20..].to_vec();
        let comb: Vec<f64> = f.iter().zip(&g).map(|(x, y)| a * x + b * y).collect();
        let ops: [&GridOp<'_>; 3] = [
            &|v| gl_derivative(alpha, h, v, Some(8)).unwrap(),
            &|v| rl_integral(alpha, h, v).unwrap(),
            &|v| caputo(alpha, h, v, 0.0),
        ];
        for op in ops {
            let (of, og, oc) = (op(&f), op(&g), op(&comb));
            for j in 0..20 {
                let want = a * of[j] + b * og[j];
                prop_assert!((oc[j] - want).abs() <= 1e-10 * (1.0 + want.abs()));
            }
        }
    }
}

#[test]
fn order_one_is_the_derivative_and_order_zero_the_identity() {
    let h = 0.01;
    let f = samples(100, h, |t| t.sin() + 2.0);
    let d1 = gl_derivative(1.0, h, &f, None).unwrap();
    for n in 1..f.len() {
        assert_eq!(d1[n], (f[n] - f[n - 1]) / h);
    }
    let d0 = gl_derivative(1e-12, h, &f, None).unwrap();
    assert!(d0.iter().zip(&f).all(|(a, b)| (a - b).abs() < 1e-10));
    // The Caputo schemes tend to the first derivative as alpha -> 1 and to f - f(0) as alpha -> 0.
    let c1 = caputo_l1(1.0 - 1e-12, h, &f).unwrap();
    assert!((c1[50] - (f[50] - f[49]) / h).abs() < 1e-8);
    let c0 = caputo_l1(1e-12, h, &f).unwrap();
    assert!((c0[50] - (f[50] - f[0])).abs() < 1e-9);
}

#[test]
fn caputo_eigenfunction_is_mittag_leffler() {
    // D^alpha_C E_alpha(lambda t^alpha) = lambda E_alpha(lambda t^alpha).
    for alpha in [0.3, 0.5, 0.8] {
        let (n, h, lambda) = (4000, 5e-4, -1.0);
        let f: Vec<f64> = (0..=n)
            .map(|j| mittag_leffler(alpha, 1.0, lambda * (j as f64 * h).powf(alpha)).unwrap())
            .collect();
        let d = caputo_l1(alpha, h, &f).unwrap();
        let err =
            max_rel(&d, h, 0.5, |t| lambda * mittag_leffler(alpha, 1.0, lambda * t.powf(alpha)).unwrap());
        assert!(err < 5e-3, "alpha {alpha}: {err}");
    }
}

/// Error at t = 1 of a scheme on f for steps h and h/2, and the observed order.
fn observed_order(scheme: impl Fn(f64, &[f64]) -> Vec<f64>, f: impl Fn(f64) -> f64, exact: f64) -> f64 {
    let err = |n: usize| {
        let h = 1.0 / n as f64;
        let d = scheme(h, &samples(n, h, &f));
        (d[n] - exact).abs()
    };
    (err(200) / err(400)).log2()
}

#[test]
fn observed_convergence_orders() {
    for alpha in [0.3, 0.5, 0.7] {
        let exact = power_rule(alpha, 3.0, 1.0);
        let gl = observed_order(|h, f| gl_derivative(alpha, h, f, None).unwrap(), |t| t.powi(3), exact);
        assert!((gl - 1.0).abs() < 0.1, "GL order {gl} at alpha {alpha}");
        let exact2 = power_rule(alpha, 2.0, 1.0);
        let l1 = observed_order(|h, f| caputo_l1(alpha, h, f).unwrap(), |t| t * t, exact2);
        assert!((l1 - (2.0 - alpha)).abs() < 0.1, "L1 order {l1} at alpha {alpha}, expected {}", 2.0 - alpha);
        let tr = observed_order(
            |h, f| rl_integral(alpha, h, f).unwrap(),
            |t| t.powi(3),
            power_rule(-alpha, 3.0, 1.0),
        );
        assert!((tr - 2.0).abs() < 0.1, "product trapezoid order {tr} at alpha {alpha}");
    }
    for alpha in [1.3, 1.5, 1.7] {
        let exact = power_rule(alpha, 3.0, 1.0);
        let l2 = observed_order(|h, f| caputo_l2(alpha, h, f, 0.0).unwrap(), |t| t.powi(3), exact);
        assert!(
            (l2 - (3.0 - alpha)).abs() < 0.15,
            "L2 order {l2} at alpha {alpha}, expected {}",
            3.0 - alpha
        );
    }
}
