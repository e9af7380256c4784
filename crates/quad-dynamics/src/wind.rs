//! Wind: a velocity field of time only, so that the plant stays a pure vector field.
//!
//! Random gusts are a sum of sinusoids whose frequencies and phases are drawn once, at
//! construction, from a seeded ChaCha8 generator: the same seed gives the same wind everywhere.
//! Dryden turbulence (MIL-F-8785C) is a seeded realisation generated once on a uniform grid and
//! interpolated in time (see [`crate::turbulence`]).

use std::sync::Arc;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{DynamicsError, FieldError, Validator};
use crate::turbulence::{
    self, DEFAULT_ALTITUDE_M, DEFAULT_DURATION_S, DEFAULT_SAMPLE_S, DrydenField, DrydenParams, Severity,
};

/// Wind as written in a config (`kind = "none" | "constant" | "sinusoidal" | "gusts" | "dryden"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WindConfig {
    /// Still air.
    #[default]
    None,
    /// A constant wind velocity, world ENU, m/s.
    Constant {
        /// Wind velocity, m/s.
        velocity_m_s: [f64; 3],
    },
    /// `mean + amplitude sin(2 pi t / period + phase)` per axis.
    Sinusoidal {
        /// Mean wind velocity, m/s.
        mean_m_s: [f64; 3],
        /// Amplitude per axis, m/s.
        amplitude_m_s: [f64; 3],
        /// Period, s.
        period_s: f64,
        /// Phase, rad.
        #[serde(default)]
        phase_rad: f64,
    },
    /// Seeded random gusts: `mean + sum_k a_k sin(2 pi f_k t + phi_k)` per axis, with the
    /// amplitudes set so that the standard deviation per axis is `intensity_m_s`.
    Gusts {
        /// Mean wind velocity, m/s.
        mean_m_s: [f64; 3],
        /// Standard deviation per axis, m/s.
        intensity_m_s: [f64; 3],
        /// Shortest gust period, s.
        min_period_s: f64,
        /// Longest gust period, s.
        max_period_s: f64,
        /// Number of sinusoids per axis.
        components: usize,
        /// Seed of the generator.
        seed: u64,
    },
    /// Dryden turbulence (MIL-F-8785C low-altitude model) along the mean-wind axes, plus a mean
    /// wind. Exactly one of `severity` and `wind_speed_6m_m_s` sets the intensities.
    Dryden {
        /// `"light"`, `"moderate"` or `"severe"` (15, 30, 45 kt at 6 m).
        #[serde(default)]
        severity: Option<Severity>,
        /// Wind speed at 6 m (20 ft), m/s, instead of a severity.
        #[serde(default)]
        wind_speed_6m_m_s: Option<f64>,
        /// Altitude, m (default 1.5; evaluated at no less than 10 ft = 3.048 m).
        #[serde(default = "default_altitude")]
        altitude_m: f64,
        /// Airspeed carrying the turbulence, m/s (default: the wind speed at 6 m).
        #[serde(default)]
        airspeed_m_s: Option<f64>,
        /// Mean wind, world ENU, m/s (default zero).
        #[serde(default)]
        mean_m_s: [f64; 3],
        /// Length of the realisation, s (default 60; held at the last sample beyond).
        #[serde(default = "default_duration")]
        duration_s: f64,
        /// Sample interval of the realisation, s (default 5e-3).
        #[serde(default = "default_sample")]
        sample_s: f64,
        /// Seed of the generator (default 0).
        #[serde(default)]
        seed: u64,
        /// A mean wind from the low-altitude profile, blowing toward this heading (degrees from
        /// world x toward y), added to `mean_m_s`: the speed at `altitude_m` of the logarithmic
        /// profile `u(h) = u_6 ln(h / z0) / ln(6.096 / z0)` with `u_6` the wind speed at 6 m and
        /// `z0` = 0.0457 m (MIL-HDBK-1797's 0.15 ft for flight phase C), `h` at least 2 z0.
        #[serde(default)]
        profile_heading_deg: Option<f64>,
    },
    /// A discrete "1-cosine" gust on top of another wind (`on`, default still air): inside
    /// `[start_s, start_s + duration_s]` the velocity gains
    /// `amplitude_m_s (1 - cos(2 pi (t - start_s) / duration_s)) / 2`, rising to `amplitude_m_s`
    /// at mid-gust and back to zero (the MIL-F-8785C discrete gust's shape in time).
    DiscreteGust {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Peak velocity, world ENU, m/s.
        amplitude_m_s: [f64; 3],
        /// The wind it rides on.
        #[serde(default)]
        on: Box<WindConfig>,
    },
}

/// The roughness length of MIL-HDBK-1797's low-altitude wind profile (0.15 ft), m.
pub const PROFILE_Z0_M: f64 = 0.0457;

/// The mean wind speed at `altitude_m` of the low-altitude logarithmic profile for a wind of
/// `speed_6m_m_s` at 6 m (20 ft): `u_6 ln(h / z0) / ln(6.096 / z0)`, `h` at least `2 z0`.
pub fn profile_speed(speed_6m_m_s: f64, altitude_m: f64) -> f64 {
    let h = altitude_m.max(2.0 * PROFILE_Z0_M);
    speed_6m_m_s * (h / PROFILE_Z0_M).ln() / (6.096 / PROFILE_Z0_M).ln()
}

fn default_altitude() -> f64 {
    DEFAULT_ALTITUDE_M
}

fn default_duration() -> f64 {
    DEFAULT_DURATION_S
}

fn default_sample() -> f64 {
    DEFAULT_SAMPLE_S
}

/// A validated wind field.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Wind {
    /// Still air.
    #[default]
    None,
    /// Constant velocity.
    Constant(Vector3<f64>),
    /// Sinusoidal.
    Sinusoidal {
        /// Mean, m/s.
        mean: Vector3<f64>,
        /// Amplitude, m/s.
        amplitude: Vector3<f64>,
        /// Angular frequency, rad/s.
        omega: f64,
        /// Phase, rad.
        phase: f64,
    },
    /// Random gusts (sum of seeded sinusoids per axis).
    Gusts {
        /// Mean, m/s.
        mean: Vector3<f64>,
        /// Components per axis.
        axes: Box<[Vec<GustComponent>; 3]>,
    },
    /// Dryden turbulence plus its mean wind (shared: cloning the wind does not copy the samples).
    Dryden(Arc<DrydenField>),
    /// A discrete 1-cosine gust on another wind.
    DiscreteGust {
        /// The wind it rides on.
        base: Box<Wind>,
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Peak, m/s.
        amplitude: Vector3<f64>,
    },
}

/// A sinusoid of a gust field: `amplitude sin(omega t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GustComponent {
    /// m/s.
    pub amplitude: f64,
    /// rad/s.
    pub omega: f64,
    /// rad.
    pub phase: f64,
}

impl Wind {
    /// A Dryden turbulence field over `[0, duration_s]` from `seed` (validated; see
    /// [`DrydenField::generate`]).
    pub fn dryden(params: &DrydenParams, seed: u64, duration_s: f64) -> Result<Self, DynamicsError> {
        Ok(Wind::Dryden(Arc::new(DrydenField::generate(params, seed, duration_s)?)))
    }

    /// Wind velocity at time `t`, world ENU, m/s.
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        match self {
            Wind::None => Vector3::zeros(),
            Wind::Constant(v) => *v,
            Wind::Sinusoidal { mean, amplitude, omega, phase } => {
                mean + amplitude * (omega * t + phase).sin()
            }
            Wind::Gusts { mean, axes } => {
                let mut v = *mean;
                for (a, comps) in axes.iter().enumerate() {
                    v[a] += comps.iter().map(|c| c.amplitude * (c.omega * t + c.phase).sin()).sum::<f64>();
                }
                v
            }
            Wind::Dryden(field) => field.velocity(t),
            Wind::DiscreteGust { base, start_s, duration_s, amplitude } => {
                let tau = t - start_s;
                let gust = if (0.0..=*duration_s).contains(&tau) {
                    amplitude * (0.5 * (1.0 - (std::f64::consts::TAU * tau / duration_s).cos()))
                } else {
                    Vector3::zeros()
                };
                base.velocity(t) + gust
            }
        }
    }
}

impl TryFrom<WindConfig> for Wind {
    type Error = DynamicsError;

    fn try_from(cfg: WindConfig) -> Result<Self, DynamicsError> {
        let mut v = Validator::new();
        let finite3 = |v: &mut Validator, name: &str, a: &[f64; 3]| {
            for (i, x) in a.iter().enumerate() {
                v.finite(&format!("wind.{name}[{i}]"), *x);
            }
        };
        let wind = match cfg {
            WindConfig::None => Wind::None,
            WindConfig::Constant { velocity_m_s } => {
                finite3(&mut v, "velocity_m_s", &velocity_m_s);
                Wind::Constant(velocity_m_s.into())
            }
            WindConfig::Sinusoidal { mean_m_s, amplitude_m_s, period_s, phase_rad } => {
                finite3(&mut v, "mean_m_s", &mean_m_s);
                finite3(&mut v, "amplitude_m_s", &amplitude_m_s);
                v.positive("wind.period_s", period_s);
                v.finite("wind.phase_rad", phase_rad);
                Wind::Sinusoidal {
                    mean: mean_m_s.into(),
                    amplitude: amplitude_m_s.into(),
                    omega: std::f64::consts::TAU / period_s,
                    phase: phase_rad,
                }
            }
            WindConfig::Gusts { mean_m_s, intensity_m_s, min_period_s, max_period_s, components, seed } => {
                finite3(&mut v, "mean_m_s", &mean_m_s);
                for (i, x) in intensity_m_s.iter().enumerate() {
                    v.non_negative(&format!("wind.intensity_m_s[{i}]"), *x);
                }
                v.positive("wind.min_period_s", min_period_s);
                v.check(
                    max_period_s.is_finite() && max_period_s >= min_period_s,
                    "wind.max_period_s",
                    max_period_s,
                    format!(">= wind.min_period_s ({min_period_s})"),
                );
                v.check((1..=1000).contains(&components), "wind.components", components, "1 to 1000");
                std::mem::take(&mut v).finish()?;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let axes = Box::new(std::array::from_fn(|a| {
                    // Equal amplitudes: the variance of a sum of K unit sinusoids is K/2.
                    let amp = intensity_m_s[a] * (2.0 / components as f64).sqrt();
                    (0..components)
                        .map(|_| {
                            let period = rng.random_range(min_period_s..=max_period_s);
                            let phase = rng.random_range(0.0..std::f64::consts::TAU);
                            GustComponent { amplitude: amp, omega: std::f64::consts::TAU / period, phase }
                        })
                        .collect()
                }));
                Wind::Gusts { mean: mean_m_s.into(), axes }
            }
            WindConfig::Dryden {
                severity,
                wind_speed_6m_m_s,
                altitude_m,
                airspeed_m_s,
                mean_m_s,
                duration_s,
                sample_s,
                seed,
                profile_heading_deg,
            } => {
                let speed = match (severity, wind_speed_6m_m_s) {
                    (Some(s), None) => s.wind_speed_6m_m_s(),
                    (None, Some(w)) => w,
                    (s, w) => {
                        let found = match (s, w) {
                            (Some(s), Some(w)) => format!(
                                "{} and wind.wind_speed_6m_m_s = {w}",
                                format!("{s:?}").to_lowercase()
                            ),
                            _ => "missing (and so is wind.wind_speed_6m_m_s)".to_string(),
                        };
                        v.check(
                            false,
                            "wind.severity",
                            found,
                            "exactly one of wind.severity (\"light\", \"moderate\", \"severe\") and \
                             wind.wind_speed_6m_m_s",
                        );
                        w.unwrap_or(1.0)
                    }
                };
                let mut mean: Vector3<f64> = mean_m_s.into();
                if let Some(h) = profile_heading_deg {
                    v.finite("wind.profile_heading_deg", h);
                    let u = profile_speed(speed, altitude_m);
                    mean += Vector3::new(h.to_radians().cos(), h.to_radians().sin(), 0.0) * u;
                }
                let params = DrydenParams {
                    wind_speed_6m_m_s: speed,
                    altitude_m,
                    airspeed_m_s: airspeed_m_s.unwrap_or(speed),
                    mean_m_s: mean,
                    sample_s,
                };
                if let Err(DynamicsError::InvalidParams(errors)) = params.validate() {
                    for e in errors {
                        v.check(false, &e.name, e.value, e.expected);
                    }
                }
                turbulence::check_duration(&mut v, duration_s, sample_s);
                std::mem::take(&mut v).finish()?;
                Wind::dryden(&params, seed, duration_s)?
            }
            WindConfig::DiscreteGust { start_s, duration_s, amplitude_m_s, on } => {
                v.check(start_s.is_finite() && start_s >= 0.0, "wind.start_s", start_s, "a finite time >= 0");
                v.check(
                    duration_s.is_finite() && duration_s > 0.0,
                    "wind.duration_s",
                    duration_s,
                    "a finite duration > 0",
                );
                finite3(&mut v, "amplitude_m_s", &amplitude_m_s);
                v.check(
                    !matches!(*on, WindConfig::DiscreteGust { .. }),
                    "wind.on",
                    "a discrete gust",
                    "a wind of another kind (one gust per wind)",
                );
                std::mem::take(&mut v).finish()?;
                let base = Box::new(Wind::try_from(*on).map_err(|e| {
                    match e {
                        DynamicsError::InvalidParams(list) => DynamicsError::InvalidParams(
                            list.into_iter()
                                .map(|f| FieldError { name: f.name.replacen("wind.", "wind.on.", 1), ..f })
                                .collect(),
                        ),
                        other => other,
                    }
                })?);
                Wind::DiscreteGust { base, start_s, duration_s, amplitude: amplitude_m_s.into() }
            }
        };
        v.finish()?;
        Ok(wind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gusts(seed: u64) -> Wind {
        Wind::try_from(WindConfig::Gusts {
            mean_m_s: [1.0, 0.0, 0.0],
            intensity_m_s: [0.5, 0.5, 0.2],
            min_period_s: 0.5,
            max_period_s: 5.0,
            components: 32,
            seed,
        })
        .unwrap()
    }

    #[test]
    fn gusts_are_seeded_and_have_the_set_intensity() {
        let (a, b, c) = (gusts(7), gusts(7), gusts(8));
        assert_eq!(a.velocity(3.3), b.velocity(3.3));
        assert_ne!(a.velocity(3.3), c.velocity(3.3));
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for k in 0..n {
            let vx = a.velocity(k as f64 * 0.01).x;
            s += vx;
            s2 += vx * vx;
        }
        let mean = s / n as f64;
        let std = (s2 / n as f64 - mean * mean).sqrt();
        assert!((mean - 1.0).abs() < 0.05, "{mean}");
        assert!((std - 0.5).abs() < 0.05, "{std}");
    }

    #[test]
    fn a_discrete_gust_is_the_one_minus_cosine_on_its_base_and_the_profile_is_logarithmic() {
        let w = Wind::try_from(WindConfig::DiscreteGust {
            start_s: 2.0,
            duration_s: 1.0,
            amplitude_m_s: [4.0, 0.0, -1.0],
            on: Box::new(WindConfig::Constant { velocity_m_s: [0.5, 0.0, 0.0] }),
        })
        .unwrap();
        let at = |t: f64| w.velocity(t);
        assert_eq!(at(1.99), Vector3::new(0.5, 0.0, 0.0));
        assert!((at(2.5) - Vector3::new(4.5, 0.0, -1.0)).norm() < 1e-12, "the peak at mid-gust");
        assert!((at(2.25) - Vector3::new(2.5, 0.0, -0.5)).norm() < 1e-12, "half the peak a quarter in");
        assert!((at(3.0) - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        assert_eq!(at(3.01), Vector3::new(0.5, 0.0, 0.0));
        // The profile: the 6 m speed at 6.096 m, ln(h / z0) below.
        assert!((profile_speed(7.7, 6.096) - 7.7).abs() < 1e-12);
        let h = 1.5;
        let expect = 7.7 * (h / PROFILE_Z0_M).ln() / (6.096 / PROFILE_Z0_M).ln();
        assert!((profile_speed(7.7, h) - expect).abs() < 1e-12 && expect < 7.7 * 0.75);
        // A gust on a gust, and a bad base field, are named.
        let e = Wind::try_from(WindConfig::DiscreteGust {
            start_s: 0.0,
            duration_s: 1.0,
            amplitude_m_s: [1.0, 0.0, 0.0],
            on: Box::new(WindConfig::Constant { velocity_m_s: [f64::NAN, 0.0, 0.0] }),
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("wind.on.velocity_m_s[0]"), "{e}");
    }

    #[test]
    fn bad_gust_config_names_fields() {
        let err = Wind::try_from(WindConfig::Gusts {
            mean_m_s: [0.0; 3],
            intensity_m_s: [-1.0, 0.0, 0.0],
            min_period_s: 2.0,
            max_period_s: 1.0,
            components: 0,
            seed: 0,
        })
        .unwrap_err()
        .to_string();
        for f in ["wind.intensity_m_s[0]", "wind.max_period_s", "wind.components"] {
            assert!(err.contains(f), "{err}");
        }
    }
}
