//! Rotor allocation with priorities: when the mixer cannot produce the asked wrench within the
//! rotor speed limits, give up yaw torque first, then collective thrust, and keep the roll and
//! pitch torques (which hold the attitude, hence the thrust direction) for as long as possible.
//!
//! With `w2 = A^-1 [T, tau_x, tau_y, tau_z]` linear in the wrench, each step is a one-dimensional
//! interval problem:
//! 1. the yaw torque is scaled by the largest `s` in `[0, 1]` with `w2(T, tau_x, tau_y, s tau_z)`
//!    inside `[w_min^2, w_max^2]` for every rotor;
//! 2. if even `s = 0` is outside, the collective thrust is shifted by the `dT` of smallest
//!    magnitude that brings every rotor inside (the roll and pitch torques untouched);
//! 3. if no shift can (the roll and pitch torques alone span more than the speed range), the thrust
//!    is centred in the range and the mixer clamps what remains.
//!
//! The stock [`Cascade`](crate::Cascade) keeps the mixer's plain per-rotor clamping (its results are
//! the paper's reproduction); the geometric and LQR controllers allocate through [`mix_prioritised`].

use nalgebra::{Vector3, Vector4};
use quad_dynamics::{MixOutput, Mixer};

/// The rotor speeds of a prioritised allocation and the wrench they produce.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// The mixer's output for the adjusted wrench (its `clipped` flags: rotors still clamped).
    pub output: MixOutput,
    /// Collective thrust allocated, N.
    pub thrust: f64,
    /// Body torques allocated, N m.
    pub torque: Vector3<f64>,
    /// Whether the asked wrench was changed (yaw scaled, thrust shifted or rotors clamped).
    pub saturated: bool,
}

/// The interval of `s` with `lo <= base_i + s d_i <= hi` for every rotor (empty: `lo > hi`).
fn interval(base: &Vector4<f64>, d: &Vector4<f64>, lo: f64, hi: f64) -> (f64, f64) {
    let (mut a, mut b) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..4 {
        if d[i] == 0.0 {
            if base[i] < lo || base[i] > hi {
                return (1.0, 0.0);
            }
            continue;
        }
        let (x, y) = ((lo - base[i]) / d[i], (hi - base[i]) / d[i]);
        a = a.max(x.min(y));
        b = b.min(x.max(y));
    }
    (a, b)
}

/// Allocates `thrust` and `torque` with yaw, then thrust, given up first (see the module docs).
pub fn mix_prioritised(mixer: &Mixer, thrust: f64, torque: &Vector3<f64>) -> Allocation {
    let (lo, hi) = mixer.squared_speed_range();
    let inside = |w2: &Vector4<f64>| w2.iter().all(|&w| (lo..=hi).contains(&w));
    let asked = Vector4::new(thrust, torque.x, torque.y, torque.z);
    let full = mixer.squared_speeds(&asked);
    let done = |t: f64, tau: Vector3<f64>, saturated: bool| {
        let output = mixer.mix(&Vector4::new(t, tau.x, tau.y, tau.z));
        Allocation { output, thrust: t, torque: tau, saturated: saturated || output.any_clipped() }
    };
    if inside(&full) {
        return done(thrust, *torque, false);
    }
    let no_yaw = mixer.squared_speeds(&Vector4::new(thrust, torque.x, torque.y, 0.0));
    let yaw_dir = full - no_yaw;
    if inside(&no_yaw) {
        let (_, b) = interval(&no_yaw, &yaw_dir, lo, hi);
        let s = b.clamp(0.0, 1.0);
        return done(thrust, Vector3::new(torque.x, torque.y, s * torque.z), true);
    }
    let collective = mixer.squared_speeds(&Vector4::new(1.0, 0.0, 0.0, 0.0));
    let (a, b) = interval(&no_yaw, &collective, lo, hi);
    let shift = if a <= b { 0.0f64.clamp(a, b) } else { 0.5 * (a + b) };
    done((thrust + shift).max(0.0), Vector3::new(torque.x, torque.y, 0.0), true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_dynamics::Vehicle;

    fn wrench(m: &Mixer, a: &Allocation) -> Vector4<f64> {
        m.wrench(&a.output.speeds)
    }

    #[test]
    fn a_feasible_wrench_is_untouched() {
        let v = Vehicle::paper();
        let m = Mixer::new(&v);
        let t = v.mass_kg * v.gravity;
        let tau = Vector3::new(0.05, -0.03, 0.01);
        let a = mix_prioritised(&m, t, &tau);
        assert!(!a.saturated);
        let w = wrench(&m, &a);
        assert!((w - Vector4::new(t, tau.x, tau.y, tau.z)).norm() < 1e-9);
        assert_eq!(a.output, m.mix(&Vector4::new(t, tau.x, tau.y, tau.z)));
    }

    #[test]
    fn yaw_is_given_up_first_and_roll_pitch_thrust_kept() {
        let v = Vehicle::paper();
        let m = Mixer::new(&v);
        let t = v.mass_kg * v.gravity;
        // A yaw torque far beyond what the rotors can give at hover thrust.
        let tau = Vector3::new(0.2, 0.1, 50.0);
        let a = mix_prioritised(&m, t, &tau);
        assert!(a.saturated && !a.output.any_clipped());
        let w = wrench(&m, &a);
        assert!((w[0] - t).abs() < 1e-9 && (w[1] - tau.x).abs() < 1e-9 && (w[2] - tau.y).abs() < 1e-9);
        assert!(w[3] > 0.0 && w[3] < tau.z, "yaw scaled down, same sign: {}", w[3]);
        // At the edge: some rotor sits at a limit.
        let (lo, hi) = m.squared_speed_range();
        let w2: Vec<f64> = a.output.speeds.iter().map(|s| s * s).collect();
        assert!(w2.iter().any(|&x| (x - lo).abs() < 1e-6 * hi || (x - hi).abs() < 1e-6 * hi), "{w2:?}");
    }

    #[test]
    fn thrust_is_shifted_to_keep_roll_torque() {
        let v = Vehicle::paper();
        let m = Mixer::new(&v);
        // Near full thrust, a roll torque that fits only if the collective comes down.
        let (_, hi) = m.squared_speed_range();
        let t_max = 4.0 * v.thrust_coeff * hi;
        let tau = Vector3::new(0.5, 0.0, 0.0);
        let a = mix_prioritised(&m, 0.98 * t_max, &tau);
        assert!(a.saturated && !a.output.any_clipped(), "{a:?}");
        let w = wrench(&m, &a);
        assert!((w[1] - tau.x).abs() < 1e-9, "roll kept: {}", w[1]);
        assert!(w[0] < 0.98 * t_max, "thrust given up: {}", w[0]);
    }
}
