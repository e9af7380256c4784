//! The PINN of the spec on a trajectory: the quadcopter loss built from a vehicle and a path, the
//! named options (Fourier features, output scaling, hard initial conditions, drag in the residual),
//! and the plan's errors against the reference.

use control_pid::{Cascade, CascadeCommand, CascadeState, Controller, FlatModel};
use pinn_core::{Activation, Head, LossKind, Mlp, MlpConfig, Pinn, QuadLoss, QuadModel, QuadWeights, Scalar};
use quad_dynamics::{Mixer, StateVector, Vehicle};

use crate::desired_at;
use crate::trajectory::Path;

/// The PINN options of the spec. `paper()` is the literal paper cell; `tuned()` the options a
/// prototype found to matter.
#[derive(Debug, Clone, PartialEq)]
pub struct PinnOptions {
    /// Hidden layers.
    pub hidden: Vec<usize>,
    /// Activation.
    pub activation: Activation,
    /// Fourier features K (0: off).
    pub fourier: usize,
    /// Output scaling (x, y = 2 raw; z = z0 + 2 raw; angles 0.2 raw; thrust m g (1 + 0.1 raw);
    /// torques 0.02 raw).
    pub output_scaling: bool,
    /// Hard initial conditions with this time constant, s.
    pub hard_ic_s: Option<f64>,
    /// The vehicle's drag in the translational residual.
    pub drag: bool,
    /// Term weights.
    pub weights: QuadWeights,
    /// Per-term loss kind.
    pub kind: LossKind,
    /// Collocation points.
    pub points: usize,
}

impl PinnOptions {
    /// The literal paper configuration: plain network, unit weights, no options.
    pub fn paper() -> Self {
        Self {
            hidden: vec![128; 6],
            activation: Activation::Tanh,
            fourier: 0,
            output_scaling: false,
            hard_ic_s: None,
            drag: false,
            weights: QuadWeights { physics: 1.0, tracking: 1.0, yaw: 1.0, initial: 1.0, rotor: 1.0 },
            kind: LossKind::Mse,
            points: 256,
        }
    }

    /// The named options of the spec: Fourier features (K = 8), output scaling, weights of 100 on
    /// tracking, yaw and initial conditions, hard initial conditions with t_c = 1 s, drag in the
    /// residual.
    pub fn tuned() -> Self {
        Self {
            fourier: 8,
            output_scaling: true,
            hard_ic_s: Some(1.0),
            drag: true,
            weights: QuadWeights { physics: 1.0, tracking: 100.0, yaw: 100.0, initial: 100.0, rotor: 1.0 },
            ..Self::paper()
        }
    }

    /// The tuned options with the network and collocation points of a `[run]` section (what
    /// `quadpinn run` and the robustness study train).
    pub fn of_run(r: &crate::config::RunConfig) -> Self {
        Self { points: r.points, hidden: r.hidden.clone(), ..Self::tuned() }
    }
}

/// The quadcopter model of a vehicle, as pinn-core takes it.
pub fn quad_model(vehicle: &Vehicle, drag: bool) -> QuadModel {
    let inv = *Mixer::new(vehicle).inverse();
    QuadModel {
        mass: vehicle.mass_kg,
        gravity: vehicle.gravity,
        inertia: [vehicle.inertia.x, vehicle.inertia.y, vehicle.inertia.z],
        rotor_inertia: if vehicle.gyroscopic { vehicle.rotor_inertia } else { 0.0 },
        drag: drag.then(|| [vehicle.drag_coeff.x, vehicle.drag_coeff.y, vehicle.drag_coeff.z]),
        alloc_inv: std::array::from_fn(|i| std::array::from_fn(|k| inv[(i, k)])),
        // The paper's omega_p = w1 - w2 + w3 - w4 is minus the signed spin sum.
        omega_p_signs: std::array::from_fn(|i| -vehicle.motors[i].spin),
        speed_limits: (vehicle.speed_min, vehicle.speed_max),
    }
}

/// The PINN problem for `path` on `vehicle` with `opts`, and its network.
pub fn build<F: Scalar>(
    vehicle: &Vehicle,
    path: &Path,
    opts: &PinnOptions,
) -> Result<Pinn<F, QuadLoss>, pinn_core::PinnError> {
    let horizon = path.duration();
    let n = opts.points.max(2);
    let times: Vec<f64> = (0..n).map(|j| horizon * j as f64 / (n - 1) as f64).collect();
    let mlp = Mlp::new(MlpConfig {
        hidden: opts.hidden.clone(),
        outputs: 10,
        activation: opts.activation,
        fourier: opts.fourier,
        horizon_s: horizon,
    })?;
    let start = path.start();
    let q0 = [start.x, start.y, start.z, 0.0, 0.0, path.at(0.0).yaw];
    let mg = vehicle.mass_kg * vehicle.gravity;
    let mut head = Head::identity(10);
    if opts.output_scaling {
        head.scale = vec![2.0, 2.0, 2.0, 0.2, 0.2, 0.2, 0.1 * mg, 0.02, 0.02, 0.02];
        head.offset = vec![0.0, 0.0, start.z, 0.0, 0.0, 0.0, mg, 0.0, 0.0, 0.0];
    }
    if let Some(tc) = opts.hard_ic_s {
        // With hard initial conditions the state channels are deviations from q0.
        head.offset[..6].iter_mut().for_each(|o| *o = 0.0);
        head.hard_ic = Some((tc, q0.to_vec()));
    }
    let reference = times
        .iter()
        .map(|&t| {
            let r = path.at(t);
            [r.position.x, r.position.y, r.position.z, r.yaw]
        })
        .collect();
    let loss = QuadLoss::new(quad_model(vehicle, opts.drag), opts.weights, opts.kind, &times, reference, q0);
    Ok(Pinn::new(mlp, head, loss, times))
}

/// The plan's errors on a fine grid: position MAE and max (m) against the reference, roll/pitch
/// MAE (rad) against the flatness attitude.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanErrors {
    /// Mean absolute position error over x, y, z, m.
    pub position_mae: f64,
    /// Largest absolute position error, m.
    pub position_max: f64,
    /// Mean absolute roll and pitch error, rad.
    pub attitude_mae: f64,
    /// How far the plan travels against the reference in the second half of the flight: the
    /// length of the planned path over the length of the reference's ([`motion_ratio`]; 1: as far,
    /// 0: a plan that stands still). Absent in records before it existed.
    #[serde(default = "unknown_motion")]
    pub motion_ratio: f64,
}

fn unknown_motion() -> f64 {
    f64::NAN
}

/// The length of the path `planned` over that of `reference`, both over the second half of their
/// samples (1 when the reference does not move there): about 0 for a plan that stands still, 1
/// for a plan that travels as far as the reference.
///
/// A path length, not a distance from the start, and over the second half: a network whose
/// output hardly depends on time, under hard initial conditions, plans a drift from the start to a
/// fixed point (the point that best fits the reference on average) and parks there; it is far
/// from the start, and over the whole flight travels about a tenth of the star, but in the
/// second half it hardly moves.
pub fn motion_ratio(planned: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    let length = |p: &[[f64; 3]]| -> f64 {
        p[p.len() / 2..]
            .windows(2)
            .map(|w| {
                ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2) + (w[1][2] - w[0][2]).powi(2))
                    .sqrt()
            })
            .sum()
    };
    let r = length(reference);
    if r > 0.0 { length(planned) / r } else { 1.0 }
}

/// Evaluates a trained plan every `dt` seconds.
pub fn plan_errors<F: Scalar>(
    pinn: &Pinn<F, QuadLoss>,
    params: &[F],
    vehicle: &Vehicle,
    path: &Path,
    dt: f64,
) -> PlanErrors {
    let n = (path.duration() / dt).round() as usize + 1;
    let times: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let q = pinn.predict(params, &times);
    let model = FlatModel::of(vehicle);
    let (mut pos, mut pmax, mut att) = (0.0, 0.0f64, 0.0);
    let (mut planned, mut reference) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for (j, &t) in times.iter().enumerate() {
        let d = desired_at(&model, path, t);
        planned.push([q[j * 10], q[j * 10 + 1], q[j * 10 + 2]]);
        reference.push([d[0], d[1], d[2]]);
        for k in 0..3 {
            let e = (q[j * 10 + k] - d[k]).abs();
            pos += e;
            pmax = pmax.max(e);
        }
        att += (q[j * 10 + 3] - d[3]).abs() + (q[j * 10 + 4] - d[4]).abs();
    }
    PlanErrors {
        position_mae: pos / (3 * n) as f64,
        position_max: pmax,
        attitude_mae: att / (2 * n) as f64,
        motion_ratio: motion_ratio(&planned, &reference),
    }
}

/// A trained plan sampled at the controller's ticks: what the PINN controller feeds the cascade.
#[derive(Debug, Clone)]
pub struct Plan {
    tick_hz: f64,
    n: usize,
    q: Vec<f64>,
    mass: f64,
    gravity: f64,
}

impl Plan {
    /// Samples the trained network at every tick of `path` at `tick_hz`.
    pub fn sample<F: Scalar>(
        pinn: &Pinn<F, QuadLoss>,
        params: &[F],
        vehicle: &Vehicle,
        path: &Path,
        tick_hz: f64,
    ) -> Self {
        Self::from_network(pinn.mlp(), pinn.head(), params, vehicle, path, tick_hz)
    }

    /// As [`Plan::sample`], from a network and head (for example loaded from a weights file).
    pub fn from_network<F: Scalar>(
        mlp: &Mlp,
        head: &Head,
        params: &[F],
        vehicle: &Vehicle,
        path: &Path,
        tick_hz: f64,
    ) -> Self {
        let n = (path.duration() * tick_hz).round() as usize + 1;
        let times: Vec<f64> = (0..n).map(|k| k as f64 / tick_hz).collect();
        let q = pinn_core::predict(mlp, head, params, &times);
        Self { tick_hz, n, q, mass: vehicle.mass_kg, gravity: vehicle.gravity }
    }

    /// The cascade's reference (planned position, velocity, acceleration and yaw) and the
    /// network's feedforward at `t`: its thrust along its attitude, its Euler rates as body rates
    /// (`omega = W(eta) eta'`), its torques.
    pub fn guide(&self, t: f64) -> (control_pid::FlatOutput, Option<control_pid::Feedforward>) {
        let k = ((t * self.tick_hz).round() as usize).min(self.n - 1);
        let g = |s: usize, c: usize| self.q[pinn_core::loss::at(10, self.n, s, k, c)];
        let v3 = |s: usize| nalgebra::Vector3::new(g(s, 0), g(s, 1), g(s, 2));
        let eta = nalgebra::Vector3::new(g(0, 3), g(0, 4), g(0, 5));
        let eta_dot = nalgebra::Vector3::new(g(1, 3), g(1, 4), g(1, 5));
        let (sf, cf) = eta.x.sin_cos();
        let (st, ct) = eta.y.sin_cos();
        let omega = nalgebra::Vector3::new(
            eta_dot.x - st * eta_dot.z,
            cf * eta_dot.y + sf * ct * eta_dot.z,
            -sf * eta_dot.y + cf * ct * eta_dot.z,
        );
        let rot = quad_dynamics::rotation::rotation_matrix(&eta);
        let force = rot.column(2) * g(0, 6) - nalgebra::Vector3::new(0.0, 0.0, self.mass * self.gravity);
        let r = control_pid::FlatOutput {
            position: v3(0),
            velocity: v3(1),
            acceleration: v3(2),
            yaw: eta.z,
            yaw_rate: eta_dot.z,
            ..control_pid::FlatOutput::default()
        };
        let ff = control_pid::Feedforward {
            force,
            omega,
            torque: nalgebra::Vector3::new(g(0, 7), g(0, 8), g(0, 9)),
        };
        (r, Some(ff))
    }
}

/// The paper's PINN controller: `cascade` closed around the planned states of a trained network,
/// with the network's thrust, Euler rates (as body rates) and torques as feedforward. Its
/// reference is the time: everything else comes from the plan.
#[derive(Debug, Clone)]
pub struct PinnController {
    /// The network's plan at the controller's ticks.
    pub plan: Plan,
    /// The feedback around it.
    pub cascade: Cascade,
}

impl PinnController {
    /// The controller of a saved f32 network (a `pinn_core::weights` text) on `path` at
    /// `tick_hz`, inside `cascade`: what a trained row flies again without training.
    pub fn from_weights(
        text: &str,
        vehicle: &Vehicle,
        path: &Path,
        tick_hz: f64,
        cascade: Cascade,
    ) -> Result<Self, pinn_core::weights::WeightsError> {
        // f32 from the optimizers, f64 after an L-BFGS stage: the file says which.
        let plan = match pinn_core::weights::from_text::<f32>(text, None) {
            Ok((mlp, head, params)) => Plan::from_network(&mlp, &head, &params, vehicle, path, tick_hz),
            Err(pinn_core::weights::WeightsError::Mismatch { field: "precision", .. }) => {
                let (mlp, head, params) = pinn_core::weights::from_text::<f64>(text, None)?;
                Plan::from_network(&mlp, &head, &params, vehicle, path, tick_hz)
            }
            Err(e) => return Err(e),
        };
        Ok(Self { plan, cascade })
    }
}

impl Controller for PinnController {
    type Reference = f64;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = CascadeState;

    fn init(&self, x: &StateVector) -> CascadeState {
        self.cascade.init(x)
    }

    fn update(&self, state: &mut CascadeState, t: &f64, x: &StateVector) -> CascadeCommand {
        let (r, ff) = self.plan.guide(*t);
        self.cascade.update_with(state, &r, ff.as_ref(), x)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn motion_ratio_tells_a_standing_or_parked_plan_from_a_flight() {
        let reference: Vec<[f64; 3]> =
            (0..50).map(|k| [0.1 * k as f64, (0.2 * k as f64).sin(), 1.5]).collect();
        let hover: Vec<[f64; 3]> = reference.iter().map(|_| [0.0, 0.0, 1.5]).collect();
        let half: Vec<[f64; 3]> = reference.iter().map(|p| [0.5 * p[0], 0.5 * p[1], 1.5]).collect();
        assert_eq!(super::motion_ratio(&hover, &reference), 0.0);
        assert!((super::motion_ratio(&reference, &reference) - 1.0).abs() < 1e-15);
        assert!((super::motion_ratio(&half, &reference) - 0.5).abs() < 1e-12);
        assert_eq!(super::motion_ratio(&half, &hover), 1.0, "a reference that does not move");
        // A plan that drifts once to a fixed point 0.6 m away and parks there (what a frozen
        // network under hard initial conditions plans) is far from its start but hardly travels.
        let parked: Vec<[f64; 3]> =
            (0..50).map(|k| [0.6 * (1.0 - (-(k as f64) / 3.0).exp()), 0.0, 1.5]).collect();
        let r = super::motion_ratio(&parked, &reference);
        assert!(r < 0.01, "{r}");
    }

    use super::*;
    use crate::config::ExperimentConfig;
    use fracgrad::{Adam, AdamConfig};
    use pinn_core::{Schedule, TrainConfig, TrainStop, train};

    #[test]
    fn a_small_pinn_learns_the_star() {
        let vehicle = Vehicle::paper();
        let path = Path::new(&ExperimentConfig::star().trajectory).unwrap();
        let opts = PinnOptions { hidden: vec![32, 32], points: 64, ..PinnOptions::tuned() };
        let mut pinn = build::<f64>(&vehicle, &path, &opts).unwrap();
        let init = pinn.mlp().init(0);
        let before = plan_errors(&pinn, &init, &vehicle, &path, 0.05);
        let adam = Adam::new(AdamConfig { lr: 3e-3, ..AdamConfig::default() }).unwrap();
        let cfg = TrainConfig {
            epochs: 600,
            schedule: Schedule::Exponential { final_factor: 0.1 },
            keep_best: true,
            ..TrainConfig::default()
        };
        let out = train(&mut pinn, &adam, init, &cfg, |_, _, _| {});
        assert_eq!(out.stop, TrainStop::Completed);
        let after = plan_errors(&pinn, &out.params, &vehicle, &path, 0.05);
        // Measured when written: 1.22 m before, 0.8 cm after (f64, this seed).
        assert!(after.position_mae < 0.03, "{before:?} -> {after:?}");
        // Hard initial conditions: the plan starts hovering at V_0.
        let q = pinn.predict(&out.params, &[0.0]);
        assert!((q[1] - 2.0).abs() < 1e-12 && (q[2] - 1.5).abs() < 1e-12);

        // The PINN controller flies that plan with the tuned PID cascade around it.
        let opts = ExperimentConfig::star().sim.options();
        let pid = control_pid::Cascade::from_toml(
            include_str!("../../../configs/controllers/pid-tuned.toml"),
            &vehicle,
            1.0 / opts.tick_hz,
        )
        .unwrap();
        let plan = Plan::sample(&pinn, &out.params, &vehicle, &path, opts.tick_hz);
        let controller = PinnController { plan, cascade: pid };
        let f = crate::fly_controller(&controller, &vehicle, &path, &opts, crate::Perturbation::default())
            .unwrap();
        // Saved and loaded, the network flies the same flight to the bit.
        let text = pinn_core::weights::to_text(pinn.mlp(), pinn.head(), &out.params);
        let (mlp, head, params) =
            pinn_core::weights::from_text::<f64>(&text, Some(pinn.mlp().config())).unwrap();
        let loaded = PinnController {
            plan: Plan::from_network(&mlp, &head, &params, &vehicle, &path, opts.tick_hz),
            ..controller
        };
        let again = crate::fly_controller(&loaded, &vehicle, &path, &opts, Default::default()).unwrap();
        assert_eq!(again.metrics, f.metrics);
        // Measured when written: x, y MAE 9.0e-3 and 9.6e-3 m.
        assert_eq!(f.clipped_ticks, 0);
        assert!(f.metrics.axes[0].mae < 0.02 && f.metrics.axes[1].mae < 0.02, "{:?}", f.metrics);
    }
}
