//! The mixer: between the wrench (total thrust, three body torques) and squared rotor speeds.
//!
//! With motor `i` at body position `(x_i, y_i)` and spin `s_i` (+1 counter-clockwise seen from
//! above), thrust `b w_i^2` along body z and drag torque `c w_i^2` opposing the spin:
//!
//! ```text
//! T     = b  sum w_i^2
//! tau_x = b  sum  y_i w_i^2
//! tau_y = b  sum -x_i w_i^2
//! tau_z = c  sum -s_i w_i^2      (X layout: c (w1^2 - w2^2 + w3^2 - w4^2))
//! ```
//! The allocation matrix `A` of this map is inverted once at construction.
//!
//! The mixer of a vehicle with a centre-of-mass offset `o` (body FLU) and motor efficiencies
//! `eta_i` uses the arms `(x_i - o_x, y_i - o_y)` from the centre of mass and the coefficients
//! `eta_i b`, `eta_i c` of each motor. With the defaults (`o = 0`, `eta_i = 1`) the entries are
//! computed by the same operations on the same numbers (`eta b = b`, `y - 0 = y` exactly), so
//! the matrix and its inverse are the same bits as without these parameters. The plant builds
//! its mixer from the vehicle it flies; controllers build theirs from their nominal vehicle.

use nalgebra::{Matrix4, Vector4};

use crate::params::Vehicle;

/// Result of mixing a wrench into rotor speeds, with the saturation that was applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixOutput {
    /// Rotor speeds after clamping to the limits, rad/s.
    pub speeds: [f64; 4],
    /// Which rotors were clamped (their squared speed fell outside `[w_min^2, w_max^2]`).
    pub clipped: [bool; 4],
}

impl MixOutput {
    /// Whether any rotor was clamped.
    pub fn any_clipped(&self) -> bool {
        self.clipped.iter().any(|&c| c)
    }
}

/// Allocation between wrench `[T, tau_x, tau_y, tau_z]` and squared speeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    allocation: Matrix4<f64>,
    inverse: Matrix4<f64>,
    w2_min: f64,
    w2_max: f64,
}

impl Mixer {
    /// The mixer of a vehicle.
    pub fn new(vehicle: &Vehicle) -> Self {
        let o = &vehicle.com_offset_m;
        let mut a = Matrix4::zeros();
        for (i, m) in vehicle.motors.iter().enumerate() {
            let eta = vehicle.motor_efficiency[i];
            let (b, c) = (eta * vehicle.thrust_coeff, eta * vehicle.drag_torque_coeff);
            a[(0, i)] = b;
            a[(1, i)] = b * (m.position_m.y - o.y);
            a[(2, i)] = -b * (m.position_m.x - o.x);
            a[(3, i)] = -c * m.spin;
        }
        let inverse = a
            .try_inverse()
            .expect("a quadcopter allocation matrix with b, c, d, eta > 0 and |offset| < d is invertible");
        Self { allocation: a, inverse, w2_min: vehicle.speed_min.powi(2), w2_max: vehicle.speed_max.powi(2) }
    }

    /// The allocation matrix `A`: wrench = `A` w^2.
    pub fn allocation(&self) -> &Matrix4<f64> {
        &self.allocation
    }

    /// The inverse allocation matrix: squared speeds = `A^-1` wrench.
    pub fn inverse(&self) -> &Matrix4<f64> {
        &self.inverse
    }

    /// The limits `[w_min^2, w_max^2]` of the squared rotor speeds, (rad/s)^2.
    pub fn squared_speed_range(&self) -> (f64, f64) {
        (self.w2_min, self.w2_max)
    }

    /// The wrench `[T, tau_x, tau_y, tau_z]` produced by rotor speeds (no clamping).
    pub fn wrench(&self, speeds: &[f64; 4]) -> Vector4<f64> {
        self.allocation * Vector4::from_iterator(speeds.iter().map(|w| w * w))
    }

    /// Squared rotor speeds that produce `wrench` exactly (may be negative or above the limit).
    pub fn squared_speeds(&self, wrench: &Vector4<f64>) -> Vector4<f64> {
        self.inverse * wrench
    }

    /// Rotor speeds for a wrench, each squared speed clamped to `[w_min^2, w_max^2]`.
    pub fn mix(&self, wrench: &Vector4<f64>) -> MixOutput {
        let w2 = self.squared_speeds(wrench);
        let mut out = MixOutput { speeds: [0.0; 4], clipped: [false; 4] };
        for i in 0..4 {
            let clamped = w2[i].clamp(self.w2_min, self.w2_max);
            out.clipped[i] = clamped != w2[i];
            out.speeds[i] = clamped.sqrt();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Layout;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn vehicles() -> [Vehicle; 2] {
        let x = Vehicle::paper();
        let mut plus = x.clone();
        plus.layout = Layout::Plus;
        plus.motors = Vehicle::motors_of(Layout::Plus, plus.motor_offset_m);
        [x, plus]
    }

    proptest! {
        #[test]
        fn round_trip(w in prop::array::uniform4(100.0..900.0f64)) {
            for v in vehicles() {
                let m = Mixer::new(&v);
                let out = m.mix(&m.wrench(&w));
                prop_assert!(!out.any_clipped());
                for (got, want) in out.speeds.iter().zip(&w) { prop_assert!((got - want).abs() < 1e-9 * want); }
            }
        }
    }

    #[test]
    fn yaw_sign_follows_spin_directions() {
        let v = Vehicle::paper();
        let m = Mixer::new(&v);
        let h = v.hover_speed();
        // Speeding up the clockwise rotors (1 and 3) yaws the body counter-clockwise (+z world).
        let w = m.wrench(&[h + 10.0, h, h + 10.0, h]);
        assert!(w[3] > 0.0);
        assert_relative_eq!(w[3], 2.0 * v.drag_torque_coeff * ((h + 10.0).powi(2) - h * h), epsilon = 1e-15);
        assert_relative_eq!(w[1], 0.0, epsilon = 1e-15);
        assert_relative_eq!(w[2], 0.0, epsilon = 1e-15);
        // The front-left motor (1) lifts the left side (tau_x > 0) and the nose (tau_y < 0).
        let w = m.wrench(&[h + 10.0, h, h, h]);
        assert!(w[1] > 0.0 && w[2] < 0.0);
    }

    #[test]
    fn default_mismatch_parameters_keep_the_matrix_bits() {
        // The pre-extension formula, entry by entry: the same bits.
        for v in vehicles() {
            let (b, c) = (v.thrust_coeff, v.drag_torque_coeff);
            let mut a = Matrix4::zeros();
            for (i, m) in v.motors.iter().enumerate() {
                a[(0, i)] = b;
                a[(1, i)] = b * m.position_m.y;
                a[(2, i)] = -b * m.position_m.x;
                a[(3, i)] = -c * m.spin;
            }
            let mixer = Mixer::new(&v);
            let bits = |m: &Matrix4<f64>| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(mixer.allocation()), bits(&a));
            assert_eq!(bits(mixer.inverse()), bits(&a.try_inverse().unwrap()));
        }
    }

    #[test]
    fn offset_and_efficiency_enter_the_allocation() {
        let mut v = Vehicle::paper();
        v.com_offset_m = nalgebra::Vector3::new(0.01, -0.02, 0.005);
        v.motor_efficiency = [0.9, 1.0, 1.1, 0.8];
        v.validate().unwrap();
        let m = Mixer::new(&v);
        let w = [500.0, 510.0, 520.0, 530.0];
        let wrench = m.wrench(&w);
        let (mut t, mut tx, mut ty, mut tz) = (0.0, 0.0, 0.0, 0.0);
        for ((wi, eta), motor) in w.iter().zip(&v.motor_efficiency).zip(&v.motors) {
            let f = eta * v.thrust_coeff * wi * wi;
            let r = motor.position_m - v.com_offset_m;
            t += f;
            tx += r.y * f;
            ty -= r.x * f;
            tz -= eta * v.drag_torque_coeff * motor.spin * wi * wi;
        }
        for (got, want) in wrench.iter().zip([t, tx, ty, tz]) {
            assert_relative_eq!(*got, want, max_relative = 1e-12, epsilon = 1e-15);
        }
        let out = m.mix(&wrench);
        for (got, want) in out.speeds.iter().zip(&w) {
            assert_relative_eq!(*got, *want, max_relative = 1e-9);
        }
    }

    #[test]
    fn saturation_is_reported() {
        let v = Vehicle::paper();
        let m = Mixer::new(&v);
        let out = m.mix(&Vector4::new(4.0 * v.thrust_coeff * 1000.0f64.powi(2), 0.0, 0.0, 0.0));
        assert!(out.clipped.iter().all(|&c| c));
        assert!(out.speeds.iter().all(|&w| w == v.speed_max));
        let out = m.mix(&Vector4::new(0.0, 0.0, 0.0, 0.0));
        assert!(out.speeds.iter().all(|&w| w == v.speed_min));
    }
}
