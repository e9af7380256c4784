//! Reference trajectories with their derivatives up to snap: the star of the paper (minimum-jerk
//! legs with hovering pauses), any waypoint list through the same legs, a circle and a
//! figure-eight, and a hover. All are one type, [`Path`], built from a [`TrajectoryConfig`].
//!
//! A leg from `A` to `B` of duration `T` is `p(t) = A + (B - A) s(tau)`, `tau = (t - t0) / T`, with
//! - minimum jerk (quintic, rest to rest): `s = 10 tau^3 - 15 tau^4 + 6 tau^5`;
//! - minimum snap (septic, rest to rest with zero jerk at the ends):
//!   `s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`.
//!
//! Minimum-jerk legs have a jerk that jumps at both ends (60 (B - A) / T^3), so the flatness
//! attitude is only continuous there and its rate jumps: no finite-torque vehicle follows that
//! exactly. Minimum-snap legs have continuous jerk and avoid it.

use control_pid::FlatOutput;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The shape of a leg between two waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LegShape {
    /// Quintic, rest to rest (the paper's reading).
    #[default]
    MinJerk,
    /// Septic, rest to rest with zero jerk at the ends.
    MinSnap,
}

/// A trajectory as written in a config (`kind = "star" | "waypoints" | "circle" | "figure_eight" | "hover"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectoryConfig {
    /// A star polygon on a circle, flown vertex to vertex with hovering pauses.
    Star {
        /// Circle radius, m.
        radius_m: f64,
        /// Altitude, m.
        altitude_m: f64,
        /// Number of vertices (5 for the pentagram).
        vertices: usize,
        /// Vertices skipped per leg (2 for the pentagram: 144 degrees per leg).
        step: usize,
        /// Angle of the first vertex, degrees (90: on the +y axis).
        start_angle_deg: f64,
        /// Hover at the first vertex before the first leg, s.
        initial_hover_s: f64,
        /// Duration of each leg, s.
        leg_s: f64,
        /// Hover at each vertex after its leg, s.
        pause_s: f64,
        /// Leg shape.
        #[serde(default)]
        leg_shape: LegShape,
        /// Yaw, rad.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// Any list of waypoints, flown with the same legs and pauses.
    Waypoints {
        /// Waypoints, m (world ENU); the flight starts hovering at the first.
        points_m: Vec<[f64; 3]>,
        /// Hover at the first waypoint, s.
        initial_hover_s: f64,
        /// Duration of each leg, s.
        leg_s: f64,
        /// Hover after each leg, s.
        pause_s: f64,
        /// Leg shape.
        #[serde(default)]
        leg_shape: LegShape,
        /// Yaw, rad.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// A horizontal circle at constant speed, entered from rest at its first point by a smooth
    /// speed ramp.
    Circle {
        /// Radius, m.
        radius_m: f64,
        /// Altitude, m.
        altitude_m: f64,
        /// Period of one lap at full speed, s.
        period_s: f64,
        /// Number of laps at full speed.
        laps: f64,
        /// Duration of the speed ramp at the start and the end, s.
        ramp_s: f64,
    },
    /// A horizontal figure-eight (Gerono lemniscate), with the same ramps as the circle.
    FigureEight {
        /// Half-width, m.
        radius_m: f64,
        /// Altitude, m.
        altitude_m: f64,
        /// Period of one figure at full speed, s.
        period_s: f64,
        /// Number of figures at full speed.
        laps: f64,
        /// Duration of the speed ramp at the start and the end, s.
        ramp_s: f64,
    },
    /// Hover at a point.
    Hover {
        /// Position, m.
        position_m: [f64; 3],
        /// Duration, s.
        duration_s: f64,
    },
}

/// One validated piece of a path.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    /// Hold `at` from `t0`.
    Hold { t0: f64, at: Vector3<f64> },
    /// Leg from `a` to `b` over `[t0, t0 + dur]`.
    Leg { t0: f64, dur: f64, a: Vector3<f64>, b: Vector3<f64>, shape: LegShape },
    /// A periodic curve with phase `theta(t)` (ramped speed) over `[t0, t_end]`.
    Curve { t0: f64, center: Vector3<f64>, radius: f64, omega: f64, ramp: f64, full: f64, eight: bool },
}

/// A validated reference trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pieces: Vec<Piece>,
    duration: f64,
    yaw: f64,
}

/// A trajectory parameter that failed validation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`trajectory.{name}` = {value} is invalid: expected {expected}")]
pub struct TrajectoryError {
    /// Field name.
    pub name: String,
    /// Value.
    pub value: String,
    /// Allowed range.
    pub expected: String,
}

fn check(
    ok: bool,
    name: &str,
    value: impl std::fmt::Display,
    expected: impl Into<String>,
) -> Result<(), TrajectoryError> {
    if ok {
        Ok(())
    } else {
        Err(TrajectoryError { name: name.into(), value: value.to_string(), expected: expected.into() })
    }
}

fn pos(name: &str, v: f64) -> Result<(), TrajectoryError> {
    check(v.is_finite() && v > 0.0, name, v, "a finite number > 0")
}

fn nonneg(name: &str, v: f64) -> Result<(), TrajectoryError> {
    check(v.is_finite() && v >= 0.0, name, v, "a finite number >= 0")
}

/// `s(tau)` and its first four derivatives with respect to `tau`.
fn shape_poly(shape: LegShape, tau: f64) -> [f64; 5] {
    let t = tau;
    match shape {
        LegShape::MinJerk => [
            t.powi(3) * (10.0 - 15.0 * t + 6.0 * t * t),
            30.0 * t * t * (1.0 - t).powi(2),
            60.0 * t - 180.0 * t * t + 120.0 * t.powi(3),
            60.0 - 360.0 * t + 360.0 * t * t,
            -360.0 + 720.0 * t,
        ],
        LegShape::MinSnap => [
            t.powi(4) * (35.0 - 84.0 * t + 70.0 * t * t - 20.0 * t.powi(3)),
            140.0 * t.powi(3) * (1.0 - t).powi(3),
            420.0 * t * t * (1.0 - t).powi(2) * (1.0 - 2.0 * t),
            840.0 * t * (1.0 - t) * (1.0 - 5.0 * t + 5.0 * t * t),
            840.0 * (1.0 - 12.0 * t + 30.0 * t * t - 20.0 * t.powi(3)),
        ],
    }
}

/// The most legs of a waypoint path or vertices of a star.
pub const MAX_WAYPOINTS: usize = 100_000;

impl Path {
    /// Validates a config.
    pub fn new(cfg: &TrajectoryConfig) -> Result<Self, TrajectoryError> {
        match cfg {
            TrajectoryConfig::Star {
                radius_m,
                altitude_m,
                vertices,
                step,
                start_angle_deg,
                initial_hover_s,
                leg_s,
                pause_s,
                leg_shape,
                yaw_rad,
            } => {
                pos("radius_m", *radius_m)?;
                check(altitude_m.is_finite(), "altitude_m", altitude_m, "a finite number")?;
                check(
                    (2..=MAX_WAYPOINTS).contains(vertices),
                    "vertices",
                    vertices,
                    format!("an integer from 2 to {MAX_WAYPOINTS}"),
                )?;
                check(
                    *step >= 1 && step % vertices != 0,
                    "step",
                    step,
                    "an integer >= 1 that is not a multiple of `vertices`",
                )?;
                check(start_angle_deg.is_finite(), "start_angle_deg", start_angle_deg, "a finite number")?;
                let n = *vertices;
                let pts: Vec<[f64; 3]> = (0..=n)
                    .map(|k| {
                        // The k-th vertex is `step k mod n` around the circle (no overflow for any step).
                        let a =
                            (start_angle_deg + 360.0 * ((*step % n) * k % n) as f64 / n as f64).to_radians();
                        [radius_m * a.cos(), radius_m * a.sin(), *altitude_m]
                    })
                    .collect();
                Self::waypoints(&pts, *initial_hover_s, *leg_s, *pause_s, *leg_shape, *yaw_rad)
            }
            TrajectoryConfig::Waypoints { points_m, initial_hover_s, leg_s, pause_s, leg_shape, yaw_rad } => {
                Self::waypoints(points_m, *initial_hover_s, *leg_s, *pause_s, *leg_shape, *yaw_rad)
            }
            TrajectoryConfig::Circle { radius_m, altitude_m, period_s, laps, ramp_s } => {
                Self::curve(*radius_m, *altitude_m, *period_s, *laps, *ramp_s, false)
            }
            TrajectoryConfig::FigureEight { radius_m, altitude_m, period_s, laps, ramp_s } => {
                Self::curve(*radius_m, *altitude_m, *period_s, *laps, *ramp_s, true)
            }
            TrajectoryConfig::Hover { position_m, duration_s } => {
                pos("duration_s", *duration_s)?;
                check(
                    position_m.iter().all(|v| v.is_finite()),
                    "position_m",
                    format!("{position_m:?}"),
                    "finite numbers",
                )?;
                Ok(Self {
                    pieces: vec![Piece::Hold { t0: 0.0, at: (*position_m).into() }],
                    duration: *duration_s,
                    yaw: 0.0,
                })
            }
        }
    }

    fn waypoints(
        pts: &[[f64; 3]],
        hover: f64,
        leg: f64,
        pause: f64,
        shape: LegShape,
        yaw: f64,
    ) -> Result<Self, TrajectoryError> {
        check(
            (2..=MAX_WAYPOINTS + 1).contains(&pts.len()),
            "points_m",
            pts.len(),
            format!("from 2 to {} waypoints", MAX_WAYPOINTS + 1),
        )?;
        check(
            pts.iter().flatten().all(|v| v.is_finite()),
            "points_m",
            "a non-finite value",
            "finite numbers",
        )?;
        nonneg("initial_hover_s", hover)?;
        pos("leg_s", leg)?;
        nonneg("pause_s", pause)?;
        check(yaw.is_finite(), "yaw_rad", yaw, "a finite number")?;
        let mut pieces = vec![Piece::Hold { t0: 0.0, at: pts[0].into() }];
        let mut t = hover;
        for w in pts.windows(2) {
            pieces.push(Piece::Leg { t0: t, dur: leg, a: w[0].into(), b: w[1].into(), shape });
            t += leg;
            pieces.push(Piece::Hold { t0: t, at: w[1].into() });
            t += pause;
        }
        Ok(Self { pieces, duration: t, yaw })
    }

    fn curve(
        radius: f64,
        alt: f64,
        period: f64,
        laps: f64,
        ramp: f64,
        eight: bool,
    ) -> Result<Self, TrajectoryError> {
        pos("radius_m", radius)?;
        check(alt.is_finite(), "altitude_m", alt, "a finite number")?;
        pos("period_s", period)?;
        pos("laps", laps)?;
        pos("ramp_s", ramp)?;
        let full = laps * period;
        let center = Vector3::new(0.0, 0.0, alt);
        let omega = std::f64::consts::TAU / period;
        let duration = full + 2.0 * ramp;
        Ok(Self {
            pieces: vec![Piece::Curve { t0: 0.0, center, radius, omega, ramp, full, eight }],
            duration,
            yaw: 0.0,
        })
    }

    /// Duration, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The position at `t = 0` (where the flight starts hovering).
    pub fn start(&self) -> Vector3<f64> {
        self.at(0.0).position
    }

    /// The reference and its derivatives at `t` (right-continuous at piece boundaries; held after
    /// the end).
    pub fn at(&self, t: f64) -> FlatOutput {
        let i = self.pieces.partition_point(|p| piece_t0(p) <= t + 1e-12).saturating_sub(1);
        let mut out = match &self.pieces[i] {
            Piece::Hold { at, .. } => FlatOutput { position: *at, ..FlatOutput::default() },
            Piece::Leg { t0, dur, a, b, shape } => {
                let tau = ((t - t0) / dur).clamp(0.0, 1.0);
                let s = shape_poly(*shape, tau);
                let d = b - a;
                FlatOutput {
                    position: a + d * s[0],
                    velocity: d * (s[1] / dur),
                    acceleration: d * (s[2] / dur.powi(2)),
                    jerk: d * (s[3] / dur.powi(3)),
                    snap: d * (s[4] / dur.powi(4)),
                    ..FlatOutput::default()
                }
            }
            Piece::Curve { t0, center, radius, omega, ramp, full, eight } => {
                curve_at(t - t0, center, *radius, *omega, *ramp, *full, *eight)
            }
        };
        out.yaw = self.yaw;
        out
    }
}

fn piece_t0(p: &Piece) -> f64 {
    match p {
        Piece::Hold { t0, .. } | Piece::Leg { t0, .. } | Piece::Curve { t0, .. } => *t0,
    }
}

/// Phase `theta(t)` and its derivatives for a speed ramped up over `ramp` with a minimum-jerk
/// profile, held for `full`, ramped down; returns `[theta, theta', theta'', theta''', theta'''']`.
fn ramped_phase(t: f64, omega: f64, ramp: f64, full: f64) -> [f64; 5] {
    // Speed w(t) = omega * g(t/ramp) on the ramps with g the min-jerk step; theta = integral.
    let up = |tau: f64| shape_poly(LegShape::MinJerk, tau.clamp(0.0, 1.0));
    // Integral of the quintic step from 0 to tau: 2.5 tau^4 - 3 tau^5 + tau^6.
    let integral = |tau: f64| 2.5 * tau.powi(4) - 3.0 * tau.powi(5) + tau.powi(6);
    let ramp_angle = omega * ramp * integral(1.0);
    if t < ramp {
        let tau = t / ramp;
        let g = up(tau);
        return [
            omega * ramp * integral(tau),
            omega * g[0],
            omega * g[1] / ramp,
            omega * g[2] / ramp.powi(2),
            omega * g[3] / ramp.powi(3),
        ];
    }
    if t < ramp + full {
        return [ramp_angle + omega * (t - ramp), omega, 0.0, 0.0, 0.0];
    }
    let tau = ((t - ramp - full) / ramp).min(1.0);
    let g = up(1.0 - tau);
    [
        ramp_angle + omega * full + omega * ramp * (integral(1.0) - integral(1.0 - tau)),
        omega * g[0],
        -omega * g[1] / ramp,
        omega * g[2] / ramp.powi(2),
        -omega * g[3] / ramp.powi(3),
    ]
}

fn curve_at(
    t: f64,
    center: &Vector3<f64>,
    r: f64,
    omega: f64,
    ramp: f64,
    full: f64,
    eight: bool,
) -> FlatOutput {
    let [th, w, a, j, s] = ramped_phase(t, omega, ramp, full);
    // p(theta): circle (r sin th, r (1 - cos th)) starting at the origin of the curve, or the
    // Gerono lemniscate (r sin th, r sin th cos th). Chain rule up to the fourth derivative.
    let (d0, d1, d2, d3, d4) = if eight {
        let f = |k: u32, th: f64| -> (f64, f64) {
            let (sx, cx) = th.sin_cos();
            let (s2, c2) = (2.0 * th).sin_cos();
            match k {
                0 => (sx, 0.5 * s2),
                1 => (cx, c2),
                2 => (-sx, -2.0 * s2),
                3 => (-cx, -4.0 * c2),
                _ => (sx, 8.0 * s2),
            }
        };
        (f(0, th), f(1, th), f(2, th), f(3, th), f(4, th))
    } else {
        let (sx, cx) = th.sin_cos();
        ((sx, 1.0 - cx), (cx, sx), (-sx, cx), (-cx, -sx), (sx, -cx))
    };
    let v2 = |p: (f64, f64)| Vector3::new(r * p.0, r * p.1, 0.0);
    let (p0, p1, p2, p3, p4) = (v2(d0), v2(d1), v2(d2), v2(d3), v2(d4));
    FlatOutput {
        position: center + p0,
        velocity: p1 * w,
        acceleration: p2 * w * w + p1 * a,
        jerk: p3 * w.powi(3) + p2 * (3.0 * w * a) + p1 * j,
        snap: p4 * w.powi(4) + p3 * (6.0 * w * w * a) + p2 * (3.0 * a * a + 4.0 * w * j) + p1 * s,
        ..FlatOutput::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn star() -> Path {
        Path::new(&toml::from_str::<TrajectoryConfig>(
            "kind = \"star\"\nradius_m = 2.0\naltitude_m = 1.5\nvertices = 5\nstep = 2\nstart_angle_deg = 90.0\ninitial_hover_s = 2.0\nleg_s = 3.64\npause_s = 1.0",
        ).unwrap())
        .unwrap()
    }

    #[test]
    fn star_has_the_spec_timing_and_vertices() {
        let p = star();
        assert!((p.duration() - 25.2).abs() < 1e-12);
        assert!((p.start() - Vector3::new(0.0, 2.0, 1.5)).norm() < 1e-12);
        // V_1 at 90 + 144 degrees, reached at 2 + 3.64 s and held for 1 s.
        let a = (90.0f64 + 144.0).to_radians();
        let v1 = Vector3::new(2.0 * a.cos(), 2.0 * a.sin(), 1.5);
        assert!((p.at(5.64).position - v1).norm() < 1e-12 && (p.at(6.5).position - v1).norm() < 1e-12);
        assert!((p.at(25.2).position - p.start()).norm() < 1e-9, "the star closes");
    }

    /// Central differences of each derivative against the next one.
    fn check_derivatives(p: &Path, times: &[f64]) {
        let h = 1e-5;
        for &t in times {
            let (m, c, q) = (p.at(t - h), p.at(t), p.at(t + h));
            let fd = |a: Vector3<f64>, b: Vector3<f64>| (b - a) / (2.0 * h);
            for (name, got, want) in [
                ("velocity", fd(m.position, q.position), c.velocity),
                ("acceleration", fd(m.velocity, q.velocity), c.acceleration),
                ("jerk", fd(m.acceleration, q.acceleration), c.jerk),
                ("snap", fd(m.jerk, q.jerk), c.snap),
            ] {
                assert!((got - want).norm() < 1e-5 * (1.0 + want.norm()), "{name} at {t}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn derivatives_are_consistent() {
        check_derivatives(&star(), &[2.5, 3.9, 5.0, 12.0]);
        for eight in [false, true] {
            let cfg = if eight {
                TrajectoryConfig::FigureEight {
                    radius_m: 1.5,
                    altitude_m: 1.0,
                    period_s: 8.0,
                    laps: 1.0,
                    ramp_s: 2.0,
                }
            } else {
                TrajectoryConfig::Circle {
                    radius_m: 1.5,
                    altitude_m: 1.0,
                    period_s: 8.0,
                    laps: 1.0,
                    ramp_s: 2.0,
                }
            };
            let p = Path::new(&cfg).unwrap();
            check_derivatives(&p, &[0.7, 1.9, 3.0, 9.5, 10.9, 11.3]);
            assert!(p.at(0.0).velocity.norm() < 1e-12 && p.at(p.duration()).velocity.norm() < 1e-9);
        }
        let snap = Path::new(&TrajectoryConfig::Waypoints {
            points_m: vec![[0.0; 3], [1.0, 2.0, 0.5]],
            initial_hover_s: 0.0,
            leg_s: 2.0,
            pause_s: 0.0,
            leg_shape: LegShape::MinSnap,
            yaw_rad: 0.0,
        })
        .unwrap();
        check_derivatives(&snap, &[0.3, 1.0, 1.7]);
        assert!(snap.at(0.0).jerk.norm() < 1e-12 && snap.at(1.999999).jerk.norm() < 1e-3, "continuous jerk");
    }

    #[test]
    fn bad_trajectories_are_named() {
        let e = Path::new(&TrajectoryConfig::Hover { position_m: [0.0; 3], duration_s: 0.0 })
            .unwrap_err()
            .to_string();
        assert!(e.contains("trajectory.duration_s") && e.contains("> 0"), "{e}");
        let e = toml::from_str::<TrajectoryConfig>("kind = \"spiral\"").unwrap_err().to_string();
        assert!(e.contains("spiral") && e.contains("star"), "{e}");
    }
}
