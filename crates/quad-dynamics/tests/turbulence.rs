//! Dryden turbulence: intensities, spectra against the standard's filters, seeding, configs.
//!
//! The expected spectra are written here from MIL-F-8785C directly (not through the crate's
//! `DrydenScales::psd`), so that a wrong shape, a missing `sqrt(3)` or a wrong unit conversion in
//! the crate fails these tests.

use std::f64::consts::PI;
use std::sync::OnceLock;

use nalgebra::Vector3;
use quad_dynamics::turbulence::{FOOT_M, KNOT_M_S, MIN_ALTITUDE_M};
use quad_dynamics::{DrydenField, DrydenParams, Severity, Wind, WindConfig};

/// Sample interval of the long realisation, s (Nyquist 50 Hz, far above the band tested).
const DT: f64 = 0.01;
/// Welch segment length, samples (81.92 s: frequency resolution 0.0122 Hz).
const SEGMENT: usize = 8192;
/// Length of the long realisation: 200 segments, 16384 s.
const SAMPLES: usize = 200 * SEGMENT;

/// Moderate turbulence at the default altitude (evaluated at 10 ft) and airspeed (W20 = 15.4 m/s):
/// `tau_u = L_u / V = 1.49 s`, `tau_w = 0.198 s`.
fn long_field() -> &'static DrydenField {
    static FIELD: OnceLock<DrydenField> = OnceLock::new();
    FIELD.get_or_init(|| {
        let mut p = DrydenParams::of_severity(Severity::Moderate);
        p.sample_s = DT;
        DrydenField::generate(&p, 2024, (SAMPLES - 1) as f64 * DT).unwrap()
    })
}

/// The standard's scales from its own formulas, in feet, converted: (L_u, L_w, sigma_u, sigma_w).
fn standard_scales(altitude_m: f64, w20_m_s: f64) -> (f64, f64, f64, f64) {
    let h_ft = altitude_m.max(10.0 * 0.3048) / 0.3048;
    let l_u_ft = h_ft / (0.177 + 0.000823 * h_ft).powf(1.2);
    let sigma_w = 0.1 * w20_m_s;
    let sigma_u = sigma_w / (0.177 + 0.000823 * h_ft).powf(0.4);
    (l_u_ft * 0.3048, h_ft * 0.3048, sigma_u, sigma_w)
}

fn axis(field: &DrydenField, a: usize) -> Vec<f64> {
    field.components().iter().map(|s| s[a]).collect()
}

#[test]
fn standard_deviation_per_axis_is_sigma() {
    // The relative standard error of a sample standard deviation over a correlated record of
    // length T is about sqrt(T_c / (2 T)) with T_c = int R^2 / sigma^4 (= tau for the first-order
    // u axis): for tau_u = 1.49 s and T = 16384 s, 0.7 %. The tolerance, 3 %, is more than four
    // such errors; the mean, with standard error sigma sqrt(2 tau / T) = 1.4 % of sigma, must be
    // within 6 % of sigma.
    let field = long_field();
    let s = field.scales();
    let (_, _, sigma_u, sigma_w) =
        standard_scales(field.params().altitude_m, Severity::Moderate.wind_speed_6m_m_s());
    for (a, sigma) in [(0, sigma_u), (1, sigma_u), (2, sigma_w)] {
        assert!((s.sigma_m_s[a] - sigma).abs() < 1e-12 * sigma, "axis {a}: {} vs {sigma}", s.sigma_m_s[a]);
        let x = axis(field, a);
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.06 * sigma, "axis {a}: mean {mean} vs sigma {sigma}");
        assert!((std / sigma - 1.0).abs() < 0.03, "axis {a}: std {std} vs sigma {sigma}");
    }
}

/// In-place radix-2 FFT (re, im), length a power of two.
fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (wi, wr) = (ang * k as f64).sin_cos();
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
            }
        }
        len <<= 1;
    }
}

/// Welch estimate (Hann window, 50 % overlap, mean removed per segment) of the one-sided PSD in
/// (m/s)^2/Hz at the frequencies `k / (SEGMENT dt)`, `k = 0..SEGMENT/2`.
fn welch(x: &[f64], dt: f64) -> Vec<f64> {
    let window: Vec<f64> =
        (0..SEGMENT).map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / SEGMENT as f64).cos()).collect();
    let w2: f64 = window.iter().map(|w| w * w).sum();
    let mut psd = vec![0.0; SEGMENT / 2 + 1];
    let mut count = 0;
    let (mut re, mut im) = (vec![0.0; SEGMENT], vec![0.0; SEGMENT]);
    let mut start = 0;
    while start + SEGMENT <= x.len() {
        let seg = &x[start..start + SEGMENT];
        let mean = seg.iter().sum::<f64>() / SEGMENT as f64;
        for i in 0..SEGMENT {
            re[i] = (seg[i] - mean) * window[i];
            im[i] = 0.0;
        }
        fft(&mut re, &mut im);
        for (k, p) in psd.iter_mut().enumerate() {
            *p += 2.0 * dt / w2 * (re[k] * re[k] + im[k] * im[k]);
        }
        count += 1;
        start += SEGMENT / 2;
    }
    psd.iter().map(|p| p / count as f64).collect()
}

/// The one-sided PSD in (m/s)^2/Hz of the sampled process (the continuous PSD aliased into
/// [0, 1/(2 dt)]), from a one-sided PSD `phi(omega)` in rad/s (variance = int_0^inf phi d omega).
fn sampled_psd(phi: &dyn Fn(f64) -> f64, f: f64, dt: f64) -> f64 {
    let fs = 1.0 / dt;
    // Two-sided in Hz: pi phi(2 pi |f|); aliases at f + k fs; one-sided: twice that.
    2.0 * (-200..=200).map(|k: i32| PI * phi(2.0 * PI * (f + f64::from(k) * fs).abs())).sum::<f64>()
}

/// Largest relative error of the Welch estimate against `phi` over log bins (5 per decade) of
/// `[f_lo, f_hi]`, each bin comparing the means of estimate and expectation over its frequencies.
fn worst_bin_error(psd: &[f64], phi: &dyn Fn(f64) -> f64, f_lo: f64, f_hi: f64) -> f64 {
    let df = 1.0 / (SEGMENT as f64 * DT);
    let ratio = 10f64.powf(0.2);
    let mut worst = 0.0f64;
    let mut lo = f_lo;
    while lo < f_hi {
        let hi = lo * ratio;
        let ks: Vec<usize> = (1..psd.len()).filter(|&k| (lo..hi).contains(&(k as f64 * df))).collect();
        assert!(ks.len() >= 3, "bin [{lo}, {hi}) has {} frequencies", ks.len());
        let est = ks.iter().map(|&k| psd[k]).sum::<f64>();
        let want = ks.iter().map(|&k| sampled_psd(phi, k as f64 * df, DT)).sum::<f64>();
        worst = worst.max((est / want - 1.0).abs());
        lo = hi;
    }
    worst
}

#[test]
fn spectra_follow_the_dryden_filters() {
    // Welch over 399 half-overlapping Hann segments: about 5 % standard error per frequency, and
    // at least three frequencies per bin, so 15 % is more than five standard errors. The band
    // starts at five frequency resolutions (window leakage below) and ends well below Nyquist
    // (the expectation includes the aliases anyway).
    let field = long_field();
    let v = field.params().airspeed_m_s;
    let (l_u, l_w, sigma_u, sigma_w) =
        standard_scales(field.params().altitude_m, Severity::Moderate.wind_speed_6m_m_s());
    let first =
        |sigma: f64, l: f64| move |om: f64| sigma * sigma * 2.0 * l / (PI * v) / (1.0 + (l * om / v).powi(2));
    let second = |sigma: f64, l: f64, zero: f64| {
        move |om: f64| {
            let x2 = (l * om / v).powi(2);
            sigma * sigma * l / (PI * v) * (1.0 + zero * zero * x2) / (1.0 + x2).powi(2)
        }
    };
    let sqrt3 = 3f64.sqrt();
    let (f_lo, f_hi) = (0.06, 10.0);
    let cases: [(usize, &dyn Fn(f64) -> f64); 3] =
        [(0, &first(sigma_u, l_u)), (1, &second(sigma_u, l_u, sqrt3)), (2, &second(sigma_w, l_w, sqrt3))];
    for (a, phi) in cases {
        let psd = welch(&axis(field, a), DT);
        let err = worst_bin_error(&psd, phi, f_lo, f_hi);
        assert!(err < 0.15, "axis {a}: worst bin off by {:.1} %", 100.0 * err);
    }
    // The test discriminates: on the same estimates, a first-order shape for v and w (the same as a
    // zero at -1/tau instead of -1/(sqrt(3) tau)) or the double pole without its zero (variance
    // rescaled to sigma^2 in both) is far off.
    let wrong_first_w = first(sigma_w, l_w);
    let wrong_no_zero_w = |om: f64| 4.0 * second(sigma_w, l_w, 0.0)(om);
    let wrong_first_v = first(sigma_u, l_u);
    for (a, phi) in [(2, &wrong_first_w as &dyn Fn(f64) -> f64), (2, &wrong_no_zero_w), (1, &wrong_first_v)] {
        let psd = welch(&axis(field, a), DT);
        let err = worst_bin_error(&psd, phi, f_lo, f_hi);
        assert!(err > 0.3, "axis {a}: a wrong shape is only {:.1} % off", 100.0 * err);
    }
}

#[test]
fn same_seed_same_field_different_seed_different() {
    let p = DrydenParams::of_severity(Severity::Light);
    let a = Wind::dryden(&p, 7, 20.0).unwrap();
    let b = Wind::dryden(&p, 7, 20.0).unwrap();
    let c = Wind::dryden(&p, 8, 20.0).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    for t in [0.0, 0.0123, 3.3, 19.99] {
        assert_eq!(a.velocity(t), b.velocity(t));
        assert_ne!(a.velocity(t), c.velocity(t));
    }
    // A longer realisation begins with the shorter one.
    let short = DrydenField::generate(&p, 7, 10.0).unwrap();
    let long = DrydenField::generate(&p, 7, 20.0).unwrap();
    assert_eq!(short.components(), &long.components()[..short.components().len()]);
    assert_eq!(short.components().len(), 2001);
    assert_eq!(short.end_s(), 10.0);
}

#[test]
fn severities_give_the_standards_intensities() {
    // MIL-F-8785C: W20 = 15, 30, 45 kt; sigma_w = 0.1 W20; at 10 ft
    // sigma_u = sigma_w / (0.177 + 0.00823)^0.4 and L_u = 10 ft / (0.177 + 0.00823)^1.2, L_w = 10 ft.
    let knot = 0.514_444_444_444_444_4;
    assert!((KNOT_M_S - knot).abs() < 1e-15);
    let f10: f64 = 0.177 + 0.000823 * 10.0;
    for (sev, kt) in [(Severity::Light, 15.0), (Severity::Moderate, 30.0), (Severity::Severe, 45.0)] {
        let w20 = kt * knot;
        assert!((sev.wind_speed_6m_m_s() - w20).abs() < 1e-12);
        let s = DrydenParams::of_severity(sev).scales();
        assert_eq!(s.altitude_m, MIN_ALTITUDE_M, "the default altitude is below 10 ft");
        assert!((s.sigma_m_s[2] - 0.1 * w20).abs() < 1e-12);
        assert!((s.sigma_m_s[0] - 0.1 * w20 / f10.powf(0.4)).abs() < 1e-12);
        assert_eq!(s.sigma_m_s[0], s.sigma_m_s[1]);
        assert!((s.length_m[0] - 10.0 * FOOT_M / f10.powf(1.2)).abs() < 1e-12);
        assert!((s.length_m[2] - 10.0 * FOOT_M).abs() < 1e-15);
        assert_eq!(s.airspeed_m_s, sev.wind_speed_6m_m_s(), "the default airspeed is the 6 m wind speed");
    }
    // Light: sigma_w = 0.772 m/s, sigma_u = 1.515 m/s, L_u = 23.05 m (hand values).
    let s = DrydenParams::of_severity(Severity::Light).scales();
    assert!((s.sigma_m_s[2] - 0.7717).abs() < 1e-4 && (s.sigma_m_s[0] - 1.5148).abs() < 1e-3, "{s:?}");
    assert!((s.length_m[0] - 23.05).abs() < 0.01, "{s:?}");
    // Higher up the feet-to-metres conversion matters: 100 m = 328.08 ft.
    let mut p = DrydenParams::new(10.0);
    p.altitude_m = 100.0;
    let s = p.scales();
    let (l_u, l_w, sigma_u, sigma_w) = standard_scales(100.0, 10.0);
    assert!((s.length_m[0] - l_u).abs() < 1e-9 && (s.length_m[2] - l_w).abs() < 1e-12, "{s:?}");
    assert!((s.sigma_m_s[0] - sigma_u).abs() < 1e-12 && (s.sigma_m_s[2] - sigma_w).abs() < 1e-12);
    assert!((l_u - 100.0 / (0.177f64 + 0.000823 * 328.084).powf(1.2)).abs() < 1e-3);
}

#[test]
fn config_defaults_and_the_mean_wind_axes() {
    let cfg: WindConfig = toml::from_str("kind = \"dryden\"\nseverity = \"light\"\n").unwrap();
    let wind = Wind::try_from(cfg).unwrap();
    let Wind::Dryden(field) = &wind else { panic!("{wind:?}") };
    let p = field.params();
    let w20 = Severity::Light.wind_speed_6m_m_s();
    assert_eq!((p.wind_speed_6m_m_s, p.altitude_m, p.airspeed_m_s), (w20, 1.5, w20));
    assert_eq!((p.sample_s, field.end_s(), field.seed()), (5e-3, 60.0, 0));
    assert_eq!(p.mean_m_s, Vector3::zeros());
    assert_eq!(*field.axes(), nalgebra::Matrix3::identity());

    let text = "kind = \"dryden\"\nwind_speed_6m_m_s = 5.0\naltitude_m = 20.0\nairspeed_m_s = 4.0\n\
                mean_m_s = [3.0, 4.0, 0.5]\nduration_s = 2.0\nsample_s = 0.01\nseed = 3\n";
    let wind = Wind::try_from(toml::from_str::<WindConfig>(text).unwrap()).unwrap();
    let Wind::Dryden(field) = &wind else { panic!("{wind:?}") };
    let axes = field.axes();
    assert!((axes.column(0) - Vector3::new(0.6, 0.8, 0.0)).norm() < 1e-15, "u along the mean wind");
    assert!((axes.column(1) - Vector3::new(-0.8, 0.6, 0.0)).norm() < 1e-15, "v to its left");
    assert_eq!(axes.column(2).into_owned(), Vector3::z());
    let mean = Vector3::new(3.0, 4.0, 0.5);
    let c = field.components();
    let world = |k: usize| mean + axes * Vector3::from(c[k]);
    assert!((wind.velocity(0.5) - world(50)).norm() < 1e-12);
    let mid = wind.velocity(0.505);
    assert!((mid - (world(50) + world(51)) / 2.0).norm() < 1e-9, "linear between samples");
    assert_eq!(wind.velocity(-1.0), world(0), "held before the start");
    assert_eq!(wind.velocity(5.0), world(200), "held beyond the end");
    assert_eq!(c.len(), 201);
}

#[test]
fn bad_configs_name_fields() {
    let parse = |t: &str| toml::from_str::<WindConfig>(t).map_err(|e| e.to_string());
    let err = parse("kind = \"dryden\"\nseverity = \"light\"\nseverty = 1\n").unwrap_err();
    assert!(err.contains("severty"), "{err}");
    let err = parse("kind = \"dryden\"\nseverity = \"gale\"\n").unwrap_err();
    assert!(err.contains("gale"), "{err}");

    let check = |t: &str, fields: &[&str]| {
        let err = Wind::try_from(parse(t).unwrap()).unwrap_err().to_string();
        for f in fields {
            assert!(err.contains(f), "{f} missing from: {err}");
        }
        err
    };
    let err = check("kind = \"dryden\"\n", &["wind.severity", "exactly one"]);
    assert!(err.contains("missing"), "{err}");
    check("kind = \"dryden\"\nseverity = \"light\"\nwind_speed_6m_m_s = 3.0\n", &["wind.severity", "light"]);
    check(
        "kind = \"dryden\"\nwind_speed_6m_m_s = -3.0\naltitude_m = -1.0\nairspeed_m_s = 0.0\n\
         mean_m_s = [0.0, nan, 0.0]\nsample_s = 0.0\nduration_s = -1.0\n",
        &[
            "wind.wind_speed_6m_m_s",
            "wind.altitude_m",
            "wind.airspeed_m_s",
            "wind.mean_m_s[1]",
            "wind.sample_s",
            "wind.duration_s",
        ],
    );
    check("kind = \"dryden\"\nseverity = \"severe\"\naltitude_m = 400.0\n", &["wind.altitude_m", "304.8"]);
    // 10^6 s at 5 ms is 2 10^8 samples: refused before anything is allocated.
    let err =
        check("kind = \"dryden\"\nseverity = \"light\"\nduration_s = 1e6\n", &["wind.duration_s", "1e7"]);
    assert!(err.contains("1000000") && err.contains("0.005"), "{err}");
    // The constructor for code validates the same way.
    let mut p = DrydenParams::of_severity(Severity::Light);
    p.airspeed_m_s = f64::NAN;
    let err = Wind::dryden(&p, 0, 10.0).unwrap_err().to_string();
    assert!(err.contains("wind.airspeed_m_s"), "{err}");
}
