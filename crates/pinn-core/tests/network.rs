//! The network's time derivatives and weight gradients against finite differences and closed forms.

use pinn_core::{Activation, Mlp, MlpConfig};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn mlp(hidden: Vec<usize>, outputs: usize, activation: Activation, fourier: usize) -> Mlp {
    Mlp::new(MlpConfig { hidden, outputs, activation, fourier, horizon_s: 3.0 }).unwrap()
}

/// The value of the linear loss `sum c_k y_k` over all outputs and streams.
fn loss(m: &Mlp, p: &[f64], times: &[f64], c: &[f64]) -> f64 {
    let mut ws = m.workspace(times);
    m.forward(p, &mut ws);
    ws.outputs().iter().zip(c).map(|(y, c)| y * c).sum()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn gradient_matches_central_differences(seed in 0u64..1000, act in 0usize..4, depth in 1usize..4, width in 1usize..7, fourier in 0usize..3) {
        let act = Activation::ALL[act];
        let m = mlp(vec![width; depth], 3, act, fourier);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p: Vec<f64> = m.init(seed);
        for v in p.iter_mut() {
            *v += rng.random_range(-0.3..0.3); // non-zero biases too
        }
        let times: Vec<f64> = (0..5).map(|_| rng.random_range(0.0..3.0)).collect();
        let c: Vec<f64> = (0..3 * 3 * times.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ws = m.workspace(&times);
        m.forward(&p, &mut ws);
        let mut grad = vec![0.0; m.n_params()];
        m.backward(&p, &mut ws, &c, &mut grad);
        let scale = grad.iter().map(|g| g.abs()).fold(0.0, f64::max).max(1e-3);
        for i in 0..p.len() {
            let h = 1e-6 * (1.0 + p[i].abs());
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[i] += h;
            pm[i] -= h;
            let fd = (loss(&m, &pp, &times, &c) - loss(&m, &pm, &times, &c)) / (2.0 * h);
            prop_assert!((fd - grad[i]).abs() <= 1e-6 * scale.max(fd.abs()), "{} param {i}: fd {fd} vs {}", act.name(), grad[i]);
        }
    }
}

#[test]
fn time_derivatives_match_finite_differences() {
    for act in Activation::ALL {
        let m = mlp(vec![8, 8, 8], 4, act, 3);
        let p: Vec<f64> = m.init(3);
        let (t, h) = (1.3, 1e-4);
        let mut ws = m.workspace(&[t - h, t, t + h]);
        m.forward(&p, &mut ws);
        let y = ws.outputs();
        let (n, o) = (3, 4);
        let at = |stream: usize, j: usize, k: usize| y[(stream * n + j) * o + k];
        for k in 0..o {
            let d1 = (at(0, 2, k) - at(0, 0, k)) / (2.0 * h);
            let d2 = (at(0, 2, k) - 2.0 * at(0, 1, k) + at(0, 0, k)) / (h * h);
            assert!((d1 - at(1, 1, k)).abs() < 1e-6 * (1.0 + d1.abs()), "{} y'", act.name());
            assert!(
                (d2 - at(2, 1, k)).abs() < 1e-4 * (1.0 + d2.abs()),
                "{} y'': {d2} vs {}",
                act.name(),
                at(2, 1, k)
            );
        }
    }
}

#[test]
fn one_neuron_closed_form() {
    // y = w2 tanh(w1 t' + b1) + b2, t' = 2t/T - 1: y' = w2 w1 c sech^2, y'' = -2 w2 (w1 c)^2 tanh sech^2.
    let m = mlp(vec![1], 1, Activation::Tanh, 0);
    let p = vec![0.7, -0.2, 1.3, 0.4]; // w1, b1, w2, b2
    let t = 0.9;
    let mut ws = m.workspace(&[t]);
    m.forward(&p, &mut ws);
    let c = 2.0 / 3.0;
    let u = p[0] * (c * t - 1.0) + p[1];
    let (th, sech2) = (u.tanh(), 1.0 - u.tanh().powi(2));
    let want = [p[2] * th + p[3], p[2] * p[0] * c * sech2, -2.0 * p[2] * (p[0] * c).powi(2) * th * sech2];
    for (got, want) in ws.outputs().iter().zip(want) {
        assert!((got - want).abs() < 1e-14, "{got} vs {want}");
    }
}

#[test]
fn f32_agrees_with_f64() {
    let m = mlp(vec![32, 32], 5, Activation::Tanh, 2);
    let p64: Vec<f64> = m.init(11);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let times: Vec<f64> = (0..20).map(|k| k as f64 * 0.15).collect();
    let (mut a, mut b) = (m.workspace::<f64>(&times), m.workspace::<f32>(&times));
    m.forward(&p64, &mut a);
    m.forward(&p32, &mut b);
    for (x, y) in a.outputs().iter().zip(b.outputs()) {
        assert!((x - *y as f64).abs() < 1e-4 * (1.0 + x.abs()), "{x} vs {y}");
    }
}

#[test]
fn seeded_init_is_reproducible_and_glorot() {
    let m = mlp(vec![128, 128], 10, Activation::Tanh, 0);
    let (a, b, c): (Vec<f64>, Vec<f64>, Vec<f64>) = (m.init(5), m.init(5), m.init(6));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let bound = (6.0f64 / 256.0).sqrt();
    let w2 = &a[128 + 128..128 + 128 + 128 * 128];
    assert!(w2.iter().all(|w| w.abs() <= bound));
    let var = w2.iter().map(|w| w * w).sum::<f64>() / w2.len() as f64;
    assert!((var - bound * bound / 3.0).abs() < 0.05 * bound * bound / 3.0, "variance {var}");
}

#[test]
fn bad_architecture_is_named() {
    let e = Mlp::new(MlpConfig {
        hidden: vec![],
        outputs: 0,
        activation: Activation::Tanh,
        fourier: 0,
        horizon_s: -1.0,
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("hidden_layers") && e.contains("outputs") && e.contains("horizon_s"), "{e}");
}

#[test]
fn weights_round_trip_bit_for_bit_and_mismatches_are_named() {
    use pinn_core::Head;
    use pinn_core::weights::{WeightsError, from_text, to_text};
    let m = mlp(vec![9, 7], 10, Activation::Sigmoid, 2);
    let p: Vec<f32> = m.init(8);
    let head = Head {
        scale: vec![2.0; 10],
        offset: vec![0.5; 10],
        hard_ic: Some((1.0, vec![0.0, 0.0, 1.5, 0.0, 0.0, 0.0])),
    };
    let text = to_text(&m, &head, &p);
    let (m2, head2, p2) = from_text::<f32>(&text, Some(m.config())).unwrap();
    assert_eq!(m2.config(), m.config());
    assert_eq!(head2, head);
    assert!(p.iter().zip(&p2).all(|(a, b)| a.to_bits() == b.to_bits()));
    let times = [0.1, 1.7];
    let (mut a, mut b) = (m.workspace::<f32>(&times), m2.workspace::<f32>(&times));
    m.forward(&p, &mut a);
    m2.forward(&p2, &mut b);
    assert!(
        a.outputs().iter().zip(b.outputs()).all(|(x, y)| x.to_bits() == y.to_bits()),
        "same outputs bit for bit"
    );

    let other = mlp(vec![9, 8], 10, Activation::Sigmoid, 2);
    match from_text::<f32>(&text, Some(other.config())) {
        Err(WeightsError::Mismatch { field, .. }) => assert_eq!(field, "hidden"),
        r => panic!("{r:?}"),
    }
    let e = from_text::<f64>(&text, None).unwrap_err().to_string();
    assert!(e.contains("precision") && e.contains("f32"), "{e}");
    let e = from_text::<f32>(&text.replace("activation sigmoid", "activation relu"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 5") && e.contains("activation"), "{e}");
}
