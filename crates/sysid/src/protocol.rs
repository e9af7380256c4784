//! The nano-drone identification benchmark's protocol (Busetto et al., IDSIA, arXiv 2512.14450;
//! NanoBench's identification task scores models the same way): open-loop, full-state,
//! multi-step prediction.
//!
//! * **Start points**: every row `k` of a held-out flight whose window `k..=k + 50` is usable
//!   ([`Signals::usable`]: no Vicon frame drop near it, every rotor command above zero and below
//!   saturation, airborne).
//! * **Rollout**: from the measured state at `k` (Vicon position, velocity and attitude, the gyro's
//!   body rate), the model is integrated open loop for [`STEPS`] steps of the grid (0.5 s at
//!   100 Hz), driven only by the logged commands and battery voltage (through the model's thrust
//!   map and motor lag, [`filtered_thrusts`], which sees the commands only); nothing measured after
//!   `k` is used. The step is semi-implicit Euler on the grid:
//!   `w += dt w_dot`, `q = q Exp(w dt)`, `v += dt a`, `p += dt v` (the same for every model; a
//!   model is scored with its discretisation).
//! * **Scores**: at every horizon `h = 1..=50`, the mean over start points of the error norms of
//!   position (m), velocity (m/s), rotation (the geodesic angle between predicted and measured
//!   attitude, rad) and body rate (rad/s); the protocol reports `h = 1, 10, 25, 50`
//!   ([`HORIZONS`]) and the sum over `h = 1..=50` of each, per flight and pooled over the flights'
//!   start points, and the ratio of each to the naive row's.
//! * **Rows** ([`Predictor`]): `naive` (the whole state held), `physics-zero-rate` (the paper's
//!   physics baseline: thrust from the identified map, angular acceleration zero, so the body rate
//!   is held and the attitude turns with it) and any [`AccelModel`] in full (through
//!   [`AccelModel::accel_at`], so that a model with a command delay reads the commands before the
//!   start point: logged commands, not measured state).
//!
//! The module does no IO; `quadpinn identify` prints [`table`] and writes the JSON.

use nalgebra::UnitQuaternion;

use crate::models::{Accel, AccelModel, State, filtered_thrusts};
use crate::signals::Signals;

/// Steps of a rollout (0.5 s at 100 Hz).
pub const STEPS: usize = 50;

/// The horizons the protocol reports, steps.
pub const HORIZONS: [usize; 4] = [1, 10, 25, 50];

/// The four scored quantities, in the order of [`Scores::mean`]'s entries.
pub const QUANTITIES: [&str; 4] = ["position_m", "velocity_m_s", "rotation_rad", "body_rate_rad_s"];

/// What is rolled out.
#[derive(Clone, Copy)]
pub enum Predictor<'a> {
    /// The whole state held: the prediction at every horizon is the start state.
    Naive,
    /// The model's linear acceleration, its angular acceleration set to zero (`physics-zero-rate`).
    ZeroRate(&'a dyn AccelModel),
    /// The model in full.
    Model(&'a dyn AccelModel),
}

impl Predictor<'_> {
    /// The row's name: `naive`, `physics-zero-rate`, or the model's.
    pub fn name(&self) -> String {
        match self {
            Predictor::Naive => "naive".to_string(),
            Predictor::ZeroRate(_) => "physics-zero-rate".to_string(),
            Predictor::Model(m) => m.name().to_string(),
        }
    }

    fn model(&self) -> Option<&dyn AccelModel> {
        match *self {
            Predictor::Naive => None,
            Predictor::ZeroRate(m) | Predictor::Model(m) => Some(m),
        }
    }
}

/// Mean error norms per horizon over a set of start points.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    /// Start points scored.
    pub starts: usize,
    /// `mean[h - 1][q]`: the mean error of quantity `q` ([`QUANTITIES`]) at horizon `h`
    /// (NaN without start points).
    pub mean: Vec<[f64; 4]>,
}

impl Scores {
    /// The mean errors at horizon `h` (1..=[`STEPS`]).
    pub fn at(&self, h: usize) -> [f64; 4] {
        self.mean[h - 1]
    }

    /// The sum over `h = 1..=STEPS` of each quantity's mean error.
    pub fn sum(&self) -> [f64; 4] {
        std::array::from_fn(|q| self.mean.iter().map(|m| m[q]).sum())
    }
}

/// Sums of error norms, to be divided once at the end.
#[derive(Clone)]
struct Sums {
    starts: usize,
    sum: Vec<[f64; 4]>,
}

impl Sums {
    fn new() -> Self {
        Sums { starts: 0, sum: vec![[0.0; 4]; STEPS] }
    }

    fn add(&mut self, other: &Sums) {
        self.starts += other.starts;
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            for q in 0..4 {
                a[q] += b[q];
            }
        }
    }

    fn scores(&self) -> Scores {
        let n = self.starts as f64;
        let mean =
            self.sum.iter().map(|s| s.map(|x| if self.starts == 0 { f64::NAN } else { x / n })).collect();
        Scores { starts: self.starts, mean }
    }
}

/// One row of the protocol: pooled over every test flight's start points, and per flight.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelScores {
    /// The row's name.
    pub name: String,
    /// Every start point of every flight.
    pub pooled: Scores,
    /// Per flight, in the order given: the flight's name and its scores.
    pub per_flight: Vec<(String, Scores)>,
}

/// The start points of a flight: rows `k` whose window `k..=k + STEPS` is usable.
pub fn start_points(sig: &Signals) -> Vec<usize> {
    let n = sig.len();
    // Run lengths of consecutive usable rows.
    let mut run = vec![0usize; n + 1];
    for k in (0..n).rev() {
        run[k] = if sig.usable[k] { run[k + 1] + 1 } else { 0 };
    }
    (0..n).filter(|&k| run[k] > STEPS).collect()
}

/// The predicted states at steps `1..=STEPS` from the measured state at `start` (`thrusts`: the
/// model's lagged rotor thrusts of the whole flight, [`filtered_thrusts`]; ignored for `naive`).
pub fn rollout(predictor: &Predictor<'_>, sig: &Signals, thrusts: &[[f64; 4]], start: usize) -> Vec<State> {
    let mut s = sig.state(start);
    let dt = sig.dt_s;
    (0..STEPS)
        .map(|j| {
            if let Some(model) = predictor.model() {
                let a = model.accel_at(&s, thrusts, start + j);
                step(&mut s, &a, dt, matches!(predictor, Predictor::Model(_)));
            }
            s
        })
        .collect()
}

/// The protocol's step of `dt` with the accelerations `a` (semi-implicit Euler, see the module
/// docs); `with_rate`: the angular acceleration turns the body rate (false: the rate is held, as
/// `physics-zero-rate`). What the rollouts and the models flown as plants ([`crate::plant`]) do.
pub fn step(s: &mut State, a: &Accel, dt: f64, with_rate: bool) {
    if with_rate {
        s.body_rate_rad_s += dt * a.angular_body_rad_s2;
    }
    s.attitude *= UnitQuaternion::from_scaled_axis(s.body_rate_rad_s * dt);
    s.velocity_m_s += dt * a.linear_world_m_s2;
    s.position_m += dt * s.velocity_m_s;
}

/// The error norms of a predicted state against the measured one at row `k`, in the order of
/// [`QUANTITIES`].
fn errors(pred: &State, sig: &Signals, k: usize) -> [f64; 4] {
    [
        (pred.position_m - sig.position_m[k]).norm(),
        (pred.velocity_m_s - sig.velocity_m_s[k]).norm(),
        pred.attitude.angle_to(&sig.attitude[k]),
        (pred.body_rate_rad_s - sig.body_rate_rad_s[k]).norm(),
    ]
}

/// Scores every predictor on every flight of `test` (held out: never fitted on).
pub fn evaluate_protocol(predictors: &[Predictor<'_>], test: &[Signals]) -> Vec<ModelScores> {
    let starts: Vec<Vec<usize>> = test.iter().map(start_points).collect();
    predictors
        .iter()
        .map(|p| {
            let mut pooled = Sums::new();
            let per_flight = test
                .iter()
                .zip(&starts)
                .map(|(sig, ks)| {
                    let thrusts = match p.model() {
                        Some(m) => filtered_thrusts(m, &sig.pwm, &sig.vbat_v, sig.dt_s),
                        None => Vec::new(),
                    };
                    let mut sums = Sums::new();
                    for &k in ks {
                        for (j, pred) in rollout(p, sig, &thrusts, k).iter().enumerate() {
                            let e = errors(pred, sig, k + j + 1);
                            for q in 0..4 {
                                sums.sum[j][q] += e[q];
                            }
                        }
                        sums.starts += 1;
                    }
                    pooled.add(&sums);
                    (sig.name.clone(), sums.scores())
                })
                .collect();
            ModelScores { name: p.name(), pooled: pooled.scores(), per_flight }
        })
        .collect()
}

/// The protocol's table (Markdown): the pooled mean errors at [`HORIZONS`] and their sums over
/// `h = 1..=50`, each row with its ratio to the `naive` row's (when there is one).
pub fn table(rows: &[ModelScores]) -> String {
    let naive = rows.iter().find(|r| r.name == "naive");
    let mut s = String::from(
        "| model | h | position (m) | velocity (m/s) | rotation (rad) | body rate (rad/s) |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    let cell = |x: f64, base: Option<f64>| match base {
        Some(b) if b > 0.0 => format!("{x:.4} ({:.3})", x / b),
        _ => format!("{x:.4}"),
    };
    for r in rows {
        let lines: Vec<(String, [f64; 4], Option<[f64; 4]>)> = HORIZONS
            .iter()
            .map(|&h| (h.to_string(), r.pooled.at(h), naive.map(|n| n.pooled.at(h))))
            .chain(std::iter::once(("sum 1-50".to_string(), r.pooled.sum(), naive.map(|n| n.pooled.sum()))))
            .collect();
        for (h, e, base) in lines {
            let cells: Vec<String> = (0..4).map(|q| cell(e[q], base.map(|b| b[q]))).collect();
            s += &format!("| {} | {h} | {} |\n", r.name, cells.join(" | "));
        }
    }
    s
}

/// Per flight, the ratios to the `naive` row's mean errors at the protocol's last horizon (h = 50)
/// of every other row (Markdown); a flight without start points shows `-`.
pub fn per_flight_table(rows: &[ModelScores]) -> String {
    let Some(naive) = rows.iter().find(|r| r.name == "naive") else { return String::new() };
    let mut s = String::from(
        "| model | flight | starts | position | velocity | rotation | body rate |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows.iter().filter(|r| r.name != "naive") {
        for ((flight, sc), (_, base)) in r.per_flight.iter().zip(&naive.per_flight) {
            let cells: Vec<String> = if sc.starts == 0 {
                vec!["-".to_string(); 4]
            } else {
                let (e, b) = (sc.at(STEPS), base.at(STEPS));
                (0..4).map(|q| format!("{:.3}", e[q] / b[q])).collect()
            };
            s += &format!("| {} | {flight} | {} | {} |\n", r.name, sc.starts, cells.join(" | "));
        }
    }
    s
}
