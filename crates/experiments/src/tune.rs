//! Gain tuning by coordinate search, with the robustness constraint that keeps a noise-free,
//! delay-free simulation from rewarding gain without limit.
//!
//! A candidate is admissible only if it flies the trajectory cleanly (no rotor clipping, every
//! position error below 0.5 m) nominally and with [`Perturbation::ROBUSTNESS`] (2 ms of extra
//! command latency and 1.5x slower motors), and if the summed x, y, z MAE with that perturbation
//! stays within 1.5x the nominal one plus 1 mm (the slack keeps near-perfect feedforward flights,
//! whose nominal error is a fraction of a millimetre, admissible). Admissible candidates are
//! ranked first by their *margin violation*, the number of clipped ticks with
//! [`Perturbation::MARGIN`] (3 ms, 1.5x slower), then by their cost, the nominal
//! `mean(MAE x, MAE y) + MAE z + mean(MAE roll, MAE pitch) + MAE yaw` (metres and radians, both
//! of order 1e-2 here). Without the margin the search walks to the edge of stability: the first version of
//! this command found gains that passed at 2 ms and crashed at 3 ms.
//!
//! With a realistic world (`tune_in`: conditions such as motion capture + EKF + turbulence, flown
//! with seeds 0 and 1), the ideal-world constraints above still decide admissibility, a crash in the
//! realistic world makes a candidate inadmissible, and candidates are ranked by the margin
//! violation, then the clipped ticks of the realistic flights, then the mean cost of the realistic
//! flights: the gains are chosen for the noisy flight, not for the ideal one. Gains tuned in the
//! ideal world alone are so stiff that sensor noise saturates the rotors (docs/robustness.md).
//!
//! The search: for each knob in turn try one step up and one down (gains: times and divided by a
//! factor, starting at 1.5; orders: plus and minus 0.1, within [0.5, 1.5]); keep any improvement;
//! when a whole round improves nothing, shrink the steps (factor to its square root, order step
//! halved); stop after `max_evals` evaluations or when the steps are small. Deterministic: the same
//! start gives the same result.

use control_pid::{AnyController, RawCascade, RawController, RawGeometric, RawLqr, RawMpc};
use quad_dynamics::{SimOptions, Vehicle};

use flight::conditions::Conditions;
use flight::trajectory::Path;
use flight::{Flight, Perturbation, fly, fly_in, is_clean};

/// What a knob moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KnobKind {
    /// A non-negative gain, moved multiplicatively (from `seed` when it is zero).
    Gain,
    /// A fractional order in [0.5, 1.5], moved additively.
    Order,
}

/// A controller file the search can move: any kind, built into a controller to fly.
pub trait Tunable: Clone {
    /// The controller of this file for `vehicle` at tick period `dt_s` (`None`: invalid).
    fn build(&self, vehicle: &Vehicle, dt_s: f64) -> Option<AnyController>;
}

macro_rules! tunable {
    ($($raw:ident => $variant:ident),+) => {$(
        impl Tunable for $raw {
            fn build(&self, vehicle: &Vehicle, dt_s: f64) -> Option<AnyController> {
                AnyController::new(RawController::$variant(self.clone()), vehicle, dt_s).ok()
            }
        }
    )+};
}
tunable!(RawCascade => Cascade, RawGeometric => Se3, RawLqr => Lqr, RawMpc => Mpc);

/// One tunable quantity of a controller file of type `R` (several entries moved together, such as
/// x and y).
pub struct Knob<R> {
    /// Name, as in the file (`velocity.kp[x,y]`).
    pub name: &'static str,
    /// Kind.
    pub kind: KnobKind,
    /// Value tried when the current value is zero.
    pub seed: f64,
    get: fn(&R) -> f64,
    set: fn(&mut R, f64),
}

impl<R> Clone for Knob<R> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<R> Copy for Knob<R> {}

impl<R> std::fmt::Debug for Knob<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Knob({})", self.name)
    }
}

macro_rules! knob {
    ($raw:ty, $name:expr, $kind:expr, $seed:expr, |$c:ident| $field:expr, [$($i:expr),+]) => {
        Knob {
            name: $name,
            kind: $kind,
            seed: $seed,
            get: |$c: &$raw| { let v: [f64; 3] = $field; v[[$($i),+][0]] },
            set: |$c: &mut $raw, x: f64| { let mut v: [f64; 3] = $field; $( v[$i] = x; )+ $field = v; },
        }
    };
}

fn order_get(o: &Option<[f64; 3]>) -> f64 {
    o.map_or(1.0, |v| v[0])
}

/// The gains of the cascade (x and y moved together; roll and pitch together).
pub fn gain_knobs() -> Vec<Knob<RawCascade>> {
    use KnobKind::Gain;
    vec![
        knob!(RawCascade, "position.kp[x,y]", Gain, 1.0, |c| c.position.kp, [0, 1]),
        knob!(RawCascade, "position.kp[z]", Gain, 1.0, |c| c.position.kp, [2]),
        knob!(RawCascade, "velocity.kp[x,y]", Gain, 5.0, |c| c.velocity.kp, [0, 1]),
        knob!(RawCascade, "velocity.kp[z]", Gain, 4.0, |c| c.velocity.kp, [2]),
        knob!(RawCascade, "velocity.ki[x,y]", Gain, 0.5, |c| c.velocity.ki, [0, 1]),
        knob!(RawCascade, "velocity.ki[z]", Gain, 0.5, |c| c.velocity.ki, [2]),
        knob!(RawCascade, "velocity.kd[x,y]", Gain, 0.5, |c| c.velocity.kd, [0, 1]),
        knob!(RawCascade, "velocity.kd[z]", Gain, 0.5, |c| c.velocity.kd, [2]),
        knob!(RawCascade, "attitude.kp[roll,pitch]", Gain, 8.0, |c| c.attitude.kp, [0, 1]),
        knob!(RawCascade, "attitude.kp[yaw]", Gain, 8.0, |c| c.attitude.kp, [2]),
        knob!(RawCascade, "rate.kp[p,q]", Gain, 1.5, |c| c.rate.kp, [0, 1]),
        knob!(RawCascade, "rate.kp[r]", Gain, 1.0, |c| c.rate.kp, [2]),
        knob!(RawCascade, "rate.kd[p,q]", Gain, 0.04, |c| c.rate.kd, [0, 1]),
        knob!(RawCascade, "rate.kd[r]", Gain, 0.1, |c| c.rate.kd, [2]),
    ]
}

/// The derivative filters' time constants of the velocity and rate loops (a noisy measurement
/// wants them; a noise-free one does not).
pub fn filter_knobs() -> Vec<Knob<RawCascade>> {
    use KnobKind::Gain;
    vec![
        Knob {
            name: "velocity.derivative_filter_s",
            kind: Gain,
            seed: 0.05,
            get: |c| c.velocity.derivative_filter_s,
            set: |c, x| c.velocity.derivative_filter_s = x,
        },
        Knob {
            name: "rate.derivative_filter_s",
            kind: Gain,
            seed: 0.05,
            get: |c| c.rate.derivative_filter_s,
            set: |c, x| c.rate.derivative_filter_s = x,
        },
    ]
}

/// The fractional orders of the velocity and rate loops (for `kind = "fopid"` loops), x and y
/// (p and q) moved together.
pub fn order_knobs() -> Vec<Knob<RawCascade>> {
    macro_rules! order {
        ($name:expr, $loop:ident . $field:ident) => {
            Knob {
                name: $name,
                kind: KnobKind::Order,
                seed: 1.0,
                get: |c| order_get(&c.$loop.$field),
                set: |c, x| set_triple(&mut c.$loop.$field, &[0, 1], x, 1.0),
            }
        };
    }
    vec![
        order!("velocity.lambda[x,y]", velocity.lambda),
        order!("velocity.mu[x,y]", velocity.mu),
        order!("rate.lambda[p,q]", rate.lambda),
        order!("rate.mu[p,q]", rate.mu),
    ]
}

/// The gains of the geometric controller (x and y moved together; roll and pitch together).
pub fn se3_knobs() -> Vec<Knob<RawGeometric>> {
    use KnobKind::Gain;
    vec![
        knob!(RawGeometric, "position.kp[x,y]", Gain, 6.0, |c| c.position.kp, [0, 1]),
        knob!(RawGeometric, "position.kp[z]", Gain, 10.0, |c| c.position.kp, [2]),
        knob!(RawGeometric, "position.kv[x,y]", Gain, 4.0, |c| c.position.kv, [0, 1]),
        knob!(RawGeometric, "position.kv[z]", Gain, 6.0, |c| c.position.kv, [2]),
        knob!(RawGeometric, "position.ki[x,y]", Gain, 0.5, |c| c.position.ki, [0, 1]),
        knob!(RawGeometric, "position.ki[z]", Gain, 1.0, |c| c.position.ki, [2]),
        knob!(RawGeometric, "attitude.kr[roll,pitch]", Gain, 120.0, |c| c.attitude.kr, [0, 1]),
        knob!(RawGeometric, "attitude.kr[yaw]", Gain, 50.0, |c| c.attitude.kr, [2]),
        knob!(RawGeometric, "attitude.kw[p,q]", Gain, 24.0, |c| c.attitude.kw, [0, 1]),
        knob!(RawGeometric, "attitude.kw[r]", Gain, 14.0, |c| c.attitude.kw, [2]),
    ]
}

/// The state weights of an LQR or MPC file (`weights.position`, `velocity`, `attitude`, `rate`; x
/// and y moved together, roll and pitch together), in that order.
macro_rules! state_weight_knobs {
    ($raw:ty) => {{
        use KnobKind::Gain;
        vec![
            knob!($raw, "weights.position[x,y]", Gain, 400.0, |c| c.weights.position, [0, 1]),
            knob!($raw, "weights.position[z]", Gain, 400.0, |c| c.weights.position, [2]),
            knob!($raw, "weights.velocity[x,y]", Gain, 25.0, |c| c.weights.velocity, [0, 1]),
            knob!($raw, "weights.velocity[z]", Gain, 25.0, |c| c.weights.velocity, [2]),
            knob!($raw, "weights.attitude[roll,pitch]", Gain, 300.0, |c| c.weights.attitude, [0, 1]),
            knob!($raw, "weights.attitude[yaw]", Gain, 300.0, |c| c.weights.attitude, [2]),
            knob!($raw, "weights.rate[p,q]", Gain, 4.0, |c| c.weights.rate, [0, 1]),
            knob!($raw, "weights.rate[r]", Gain, 4.0, |c| c.weights.rate, [2]),
        ]
    }};
}

/// The weights of the MPC (x and y moved together; roll and pitch together); the horizon and the
/// limits stay as written.
pub fn mpc_knobs() -> Vec<Knob<RawMpc>> {
    use KnobKind::Gain;
    let mut knobs: Vec<Knob<RawMpc>> = state_weight_knobs!(RawMpc);
    knobs.extend::<[Knob<RawMpc>; 2]>([
        Knob {
            name: "weights.input",
            kind: Gain,
            seed: 1e-4,
            get: |c| c.weights.input,
            set: |c, x| c.weights.input = x,
        },
        Knob {
            name: "weights.terminal",
            kind: Gain,
            seed: 10.0,
            get: |c| c.weights.terminal,
            set: |c, x| c.weights.terminal = x.max(1.0),
        },
    ]);
    knobs
}

/// The weights of the LQR of `start` (x and y moved together; roll and pitch together; the
/// integral weights only when the file has them: a search never turns an LQR into an LQI).
pub fn lqr_knobs(start: &RawLqr) -> Vec<Knob<RawLqr>> {
    use KnobKind::Gain;
    let mut knobs: Vec<Knob<RawLqr>> = state_weight_knobs!(RawLqr);
    knobs.extend::<[Knob<RawLqr>; 3]>([
        Knob {
            name: "weights.thrust",
            kind: Gain,
            seed: 0.25,
            get: |c| c.weights.thrust,
            set: |c, x| c.weights.thrust = x,
        },
        knob!(RawLqr, "weights.torque[x,y]", Gain, 100.0, |c| c.weights.torque, [0, 1]),
        knob!(RawLqr, "weights.torque[z]", Gain, 100.0, |c| c.weights.torque, [2]),
    ]);
    if start.weights.integral.is_none() {
        return knobs;
    }
    knobs.extend::<[Knob<RawLqr>; 2]>([
        Knob {
            name: "weights.integral[x,y]",
            kind: Gain,
            seed: 10.0,
            get: |c| c.weights.integral.map_or(0.0, |v| v[0]),
            set: |c, x| set_triple(&mut c.weights.integral, &[0, 1], x, x),
        },
        Knob {
            name: "weights.integral[z]",
            kind: Gain,
            seed: 10.0,
            get: |c| c.weights.integral.map_or(0.0, |v| v[2]),
            set: |c, x| set_triple(&mut c.weights.integral, &[2], x, x),
        },
    ]);
    knobs
}

/// Sets entries `idx` of an optional triple to `x` (an absent triple starts as `[absent; 3]`).
fn set_triple(o: &mut Option<[f64; 3]>, idx: &[usize], x: f64, absent: f64) {
    let mut v = o.unwrap_or([absent; 3]);
    for &i in idx {
        v[i] = x;
    }
    *o = Some(v);
}

/// One evaluated candidate.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Clipped ticks with [`Perturbation::MARGIN`] (0: the margin holds).
    pub margin_violation: usize,
    /// Clipped ticks of the realistic flights (0 without a realistic world).
    pub realistic_clipped: usize,
    /// Cost of the nominal flight, or the mean cost of the realistic flights.
    pub cost: f64,
    /// The nominal flight.
    pub nominal: Flight,
    /// The flight with [`Perturbation::ROBUSTNESS`].
    pub perturbed: Flight,
}

/// The cost of a flight (see the module docs).
pub fn cost(f: &Flight) -> f64 {
    let a = &f.metrics.axes;
    0.5 * (a[0].mae + a[1].mae) + a[2].mae + 0.5 * (a[3].mae + a[4].mae) + a[5].mae
}

/// Clean for the tuning: no clipping, every position error below 0.5 m, finite errors.
fn clean(f: &Flight) -> bool {
    is_clean(f, 0.5)
}

/// The seeds of the realistic flights of a tuning.
pub const REALISTIC_SEEDS: [u64; 2] = [0, 1];

/// Flies a candidate nominally and perturbed (and in `realistic`, when given, with
/// [`REALISTIC_SEEDS`]); `None` if it is invalid, does not fly cleanly, or crashes in the
/// realistic world.
pub fn evaluate(
    raw: &impl Tunable,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    realistic: Option<&Conditions>,
) -> Option<Evaluation> {
    let controller = raw.build(vehicle, 1.0 / opts.tick_hz)?;
    let nominal = fly(&controller, vehicle, path, opts, Perturbation::default()).ok()?;
    if !clean(&nominal) {
        return None;
    }
    let perturbed = fly(&controller, vehicle, path, opts, Perturbation::ROBUSTNESS).ok()?;
    let pos_mae = |f: &Flight| f.metrics.axes[..3].iter().map(|a| a.mae).sum::<f64>();
    if !clean(&perturbed) || pos_mae(&perturbed) > 1.5 * pos_mae(&nominal) + 1e-3 {
        return None;
    }
    let margin_violation =
        fly(&controller, vehicle, path, opts, Perturbation::MARGIN).map_or(usize::MAX, |f| f.clipped_ticks);
    let (mut realistic_clipped, mut c) = (0, cost(&nominal));
    if let Some(world) = realistic {
        c = 0.0;
        for seed in REALISTIC_SEEDS {
            let f = fly_in(&controller, vehicle, path, opts, world, seed).ok()?;
            if f.crash.is_some() || !f.metrics.axes.iter().all(|a| a.mae.is_finite()) {
                return None;
            }
            realistic_clipped += f.clipped_ticks;
            c += cost(&f) / REALISTIC_SEEDS.len() as f64;
        }
    }
    Some(Evaluation { margin_violation, realistic_clipped, cost: c, nominal, perturbed })
}

impl Evaluation {
    /// Whether `self` ranks before `other`: smaller margin violation, then fewer realistic
    /// clipped ticks, then smaller cost.
    pub fn better_than(&self, other: &Evaluation) -> bool {
        (self.margin_violation, self.realistic_clipped, self.cost)
            < (other.margin_violation, other.realistic_clipped, other.cost)
    }
}

/// The result of a tuning run.
#[derive(Debug, Clone)]
pub struct TuneResult<R> {
    /// The best controller file found.
    pub best: R,
    /// Its evaluation.
    pub evaluation: Evaluation,
    /// The starting cost.
    pub start_cost: f64,
    /// Evaluations spent.
    pub evaluations: usize,
}

impl<R> TuneResult<R> {
    /// The same result with the best file turned into another type (such as a
    /// [`RawController`]).
    pub fn map<S>(self, f: impl FnOnce(R) -> S) -> TuneResult<S> {
        TuneResult {
            best: f(self.best),
            evaluation: self.evaluation,
            start_cost: self.start_cost,
            evaluations: self.evaluations,
        }
    }
}

/// Error of a tuning run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TuneError {
    /// The starting controller does not fly the trajectory cleanly (with and without perturbation).
    #[error(
        "the starting controller does not fly cleanly, nominally or with 2 ms latency and 1.5x slower motors (rotor clipping, an error above 0.5 m, or a perturbed error above 1.5x the nominal plus 1 mm): start from gentler gains"
    )]
    StartNotClean,
}

/// Coordinate search from `start` over `knobs` (see the module docs). `progress(evals, cost)` is
/// called after each evaluation with the best margin violation and cost so far.
pub fn tune<R: Tunable>(
    start: &R,
    knobs: &[Knob<R>],
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    max_evals: usize,
    progress: impl FnMut(usize, usize, f64),
) -> Result<TuneResult<R>, TuneError> {
    tune_in(start, knobs, vehicle, path, opts, None, max_evals, progress)
}

/// As [`tune`], ranking by the flights in a `realistic` world when given (see the module docs).
pub fn tune_in<R: Tunable>(
    start: &R,
    knobs: &[Knob<R>],
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    realistic: Option<&Conditions>,
    max_evals: usize,
    mut progress: impl FnMut(usize, usize, f64),
) -> Result<TuneResult<R>, TuneError> {
    let mut best = start.clone();
    let mut best_eval = evaluate(&best, vehicle, path, opts, realistic).ok_or(TuneError::StartNotClean)?;
    let start_cost = best_eval.cost;
    let (mut factor, mut order_step) = (1.5f64, 0.1f64);
    let mut evals = 1;
    'search: while evals < max_evals && factor > 1.01 {
        let mut improved = false;
        for knob in knobs {
            for up in [true, false] {
                if evals >= max_evals {
                    break 'search;
                }
                let v = (knob.get)(&best);
                let next = match (knob.kind, up) {
                    (KnobKind::Gain, true) if v == 0.0 => knob.seed * 0.1,
                    (KnobKind::Gain, false) if v == 0.0 => continue,
                    (KnobKind::Gain, true) => v * factor,
                    (KnobKind::Gain, false) => v / factor,
                    (KnobKind::Order, true) => (v + order_step).min(1.5),
                    (KnobKind::Order, false) => (v - order_step).max(0.5),
                };
                if next == v {
                    continue;
                }
                let mut cand = best.clone();
                (knob.set)(&mut cand, next);
                evals += 1;
                if let Some(e) = evaluate(&cand, vehicle, path, opts, realistic)
                    && e.better_than(&best_eval)
                {
                    best = cand;
                    best_eval = e;
                    improved = true;
                }
                progress(
                    evals,
                    best_eval.margin_violation.saturating_add(best_eval.realistic_clipped),
                    best_eval.cost,
                );
            }
        }
        if !improved {
            factor = factor.sqrt();
            order_step *= 0.5;
        }
    }
    Ok(TuneResult { best, evaluation: best_eval, start_cost, evaluations: evals })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flight::config::ExperimentConfig;

    #[test]
    fn a_short_search_is_deterministic_and_never_worse() {
        let start = RawCascade::from_toml(control_pid::cascade::REFERENCE_PID_TOML).unwrap();
        let cfg = ExperimentConfig::star();
        let path = Path::new(&cfg.trajectory).unwrap();
        let opts = cfg.sim.options();
        let run = || tune(&start, &gain_knobs(), &Vehicle::paper(), &path, &opts, 6, |_, _, _| {}).unwrap();
        let (a, b) = (run(), run());
        assert_eq!(a.best, b.best);
        assert_eq!(a.evaluation.cost.to_bits(), b.evaluation.cost.to_bits());
        assert!(a.evaluation.cost <= a.start_cost);
        assert_eq!(a.evaluations, 6);
    }

    #[test]
    fn knobs_move_the_fields_they_name() {
        let mut raw = RawCascade::from_toml(control_pid::cascade::REFERENCE_PID_TOML).unwrap();
        for k in gain_knobs().iter().chain(&order_knobs()) {
            let v = (k.get)(&raw);
            (k.set)(&mut raw, v + 0.25);
            assert_eq!((k.get)(&raw), v + 0.25, "{}", k.name);
        }
        assert_eq!(raw.velocity.kp, [5.25, 5.25, 4.25]);
        assert_eq!(raw.rate.mu, Some([1.25, 1.25, 1.0]));
    }

    #[test]
    fn se3_and_lqr_knobs_move_the_fields_they_name_and_search() {
        let se3 = include_str!("../../../configs/controllers/se3-start.toml");
        let RawController::Se3(mut raw) = RawController::from_toml(se3).unwrap() else {
            panic!("an se3 file")
        };
        for k in se3_knobs() {
            let v = (k.get)(&raw);
            (k.set)(&mut raw, v + 0.25);
            assert_eq!((k.get)(&raw), v + 0.25, "{}", k.name);
        }
        assert_eq!(raw.attitude.kw, [24.25, 24.25, 14.25]);
        let lqr = include_str!("../../../configs/controllers/lqr-start.toml");
        let RawController::Lqr(mut raw) = RawController::from_toml(lqr).unwrap() else {
            panic!("an lqr file")
        };
        let start = raw.clone();
        for k in lqr_knobs(&start) {
            let v = (k.get)(&raw);
            (k.set)(&mut raw, 2.0 * v);
            assert_eq!((k.get)(&raw), 2.0 * v, "{}", k.name);
        }
        assert_eq!(raw.weights.thrust, 2.0 * start.weights.thrust);
        // Without integral weights there is no integral knob (an LQR stays an LQR).
        let plain = RawLqr {
            weights: control_pid::lqr::RawLqrWeights { integral: None, ..start.weights.clone() },
            ..start.clone()
        };
        assert_eq!(lqr_knobs(&plain).len() + 2, lqr_knobs(&start).len());
        assert!(lqr_knobs(&plain).iter().all(|k| !k.name.contains("integral")));
        // A short search from the LQR start never ends worse than it began.
        let cfg = ExperimentConfig::star();
        let path = Path::new(&cfg.trajectory).unwrap();
        let opts = cfg.sim.options();
        let r = tune(&start, &lqr_knobs(&start), &Vehicle::paper(), &path, &opts, 4, |_, _, _| {}).unwrap();
        assert!(r.evaluation.cost <= r.start_cost && r.evaluations == 4);
    }
}
