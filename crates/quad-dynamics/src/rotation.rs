//! Frames and attitude: the ZYX Euler rotation matrix and the Euler kinematics matrix.
//!
//! World frame ENU (z up), body frame FLU (x forward, y left, z up). The attitude is given by
//! ZYX Euler angles `eta = (phi, theta, psi)` (roll, pitch, yaw) with
//! `R(phi, theta, psi) = Rz(psi) Ry(theta) Rx(phi)`, which maps body vectors to world vectors.

use nalgebra::{Matrix3, Vector3};

/// The body-to-world rotation `R = Rz(psi) Ry(theta) Rx(phi)` of ZYX Euler angles.
///
/// Its first row is `(c_theta c_psi, s_phi s_theta c_psi - c_phi s_psi, c_phi s_theta c_psi + s_phi s_psi)`.
pub fn rotation_matrix(euler: &Vector3<f64>) -> Matrix3<f64> {
    rotation_of(&SinCos::of(euler))
}

/// The sines and cosines of the three Euler angles.
struct SinCos {
    sf: f64,
    cf: f64,
    st: f64,
    ct: f64,
    sp: f64,
    cp: f64,
}

impl SinCos {
    fn of(euler: &Vector3<f64>) -> Self {
        let (sf, cf) = euler.x.sin_cos();
        let (st, ct) = euler.y.sin_cos();
        let (sp, cp) = euler.z.sin_cos();
        Self { sf, cf, st, ct, sp, cp }
    }
}

fn rotation_of(c: &SinCos) -> Matrix3<f64> {
    let SinCos { sf, cf, st, ct, sp, cp } = *c;
    Matrix3::new(
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        ct * sp,
        sf * st * sp + cf * cp,
        cf * st * sp - sf * cp,
        -st,
        sf * ct,
        cf * ct,
    )
}

fn rates_of(c: &SinCos) -> Matrix3<f64> {
    let SinCos { sf, cf, st, ct, .. } = *c;
    let tt = st / ct;
    Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct)
}

/// The matrix `M(eta)` with `eta_dot = M(eta) omega`, `omega` the body rates (p, q, r) in FLU.
///
/// ```text
///       [ 1  s_phi t_theta    c_phi t_theta  ]
/// M  =  [ 0  c_phi           -s_phi          ]
///       [ 0  s_phi / c_theta  c_phi / c_theta ]
/// ```
/// It is singular at `theta = +-pi/2` (gimbal lock), which a controlled flight never reaches.
pub fn euler_rates_matrix(euler: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = euler.x.sin_cos();
    let (st, ct) = euler.y.sin_cos();
    rates_of(&SinCos { sf, cf, st, ct, sp: 0.0, cp: 1.0 })
}

/// [`rotation_matrix`] and [`euler_rates_matrix`] together, the sines and cosines computed once
/// (the same numbers bit for bit as the two calls).
pub fn rotation_and_rates_matrices(euler: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let c = SinCos::of(euler);
    (rotation_of(&c), rates_of(&c))
}

/// ZYX Euler angles of a rotation matrix (the inverse of [`rotation_matrix`] for |theta| < pi/2).
pub fn euler_from_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    let theta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let phi = r[(2, 1)].atan2(r[(2, 2)]);
    let psi = r[(1, 0)].atan2(r[(0, 0)]);
    Vector3::new(phi, theta, psi)
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_pair_is_the_two_matrices_bit_for_bit() {
        for e in [[0.1, -0.2, 3.0], [-1.2, 0.7, -2.9], [0.0, 0.0, 0.0]] {
            let e = nalgebra::Vector3::from(e);
            let (r, m) = super::rotation_and_rates_matrices(&e);
            assert_eq!(r, super::rotation_matrix(&e));
            assert_eq!(m, super::euler_rates_matrix(&e));
        }
    }

    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn matches_nalgebra_zyx(phi in -3.0..3.0f64, theta in -1.5..1.5f64, psi in -3.0..3.0f64) {
            let r = rotation_matrix(&Vector3::new(phi, theta, psi));
            let nr = Rotation3::from_euler_angles(phi, theta, psi);
            assert_relative_eq!(r, *nr.matrix(), epsilon = 1e-14);
            let back = euler_from_rotation(&r);
            assert_relative_eq!(rotation_matrix(&back), r, epsilon = 1e-12);
            assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-14);
        }

        #[test]
        fn wrap_is_in_range(a in -100.0..100.0f64) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            prop_assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn euler_rates_inverse_of_body_rates() {
        // omega = W eta_dot with W the classical inverse; check M W = I at a generic attitude.
        let e = Vector3::new(0.3f64, -0.4, 1.0);
        let (sf, cf) = e.x.sin_cos();
        let (st, ct) = e.y.sin_cos();
        let w = Matrix3::new(1.0, 0.0, -st, 0.0, cf, sf * ct, 0.0, -sf, cf * ct);
        assert_relative_eq!(euler_rates_matrix(&e) * w, Matrix3::identity(), epsilon = 1e-14);
    }
}
