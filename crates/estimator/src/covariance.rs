//! The covariance arithmetic of the filter, written on the structure of its matrices instead of
//! dense 15 x 15 products (docs/estimator.md, "Speed"):
//!
//! - prediction `P = F P F^T + Q` ([`propagate`]) on 3 x 3 blocks: most blocks of `F` are the
//!   identity or zero ([`StepJacobian`]) and `Q` is block diagonal apart from `Q_pv`
//!   ([`ProcessNoise`]); only the upper block triangle is computed, the lower one mirrored;
//! - the Joseph-form update ([`joseph_update`]) for a fix whose `H` selects error states (motion
//!   capture, GNSS, barometer; the magnetometer's is not a selection and takes the dense update), where `H P`, `P H^T` and `H P H^T`
//!   are rows, columns and entries of `P`.
//!
//! Both compute the same expressions as the dense products (the skipped terms are exact zeros and
//! ones), so the results agree to rounding.

use nalgebra::{ArrayStorage, Matrix3, SMatrix, SVector};

use crate::nominal::{ERROR_DIM, ErrorMatrix, StepJacobian, err};

/// The discrete process noise of one step by its blocks (see [`crate::Ekf::process_noise`]):
/// `Q_pp = pp I`, `Q_pv = Q_vp = pv I`, `Q_vv = vv I`, `Q_θθ = att`, `Q_ba = ba I`, `Q_bg = bg I`,
/// zero elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// Position variance per axis.
    pub pp: f64,
    /// Position-velocity covariance per axis.
    pub pv: f64,
    /// Velocity variance per axis.
    pub vv: f64,
    /// Attitude block.
    pub att: Matrix3<f64>,
    /// Accelerometer-bias variance per axis.
    pub ba: f64,
    /// Gyro-bias variance per axis.
    pub bg: f64,
}

impl ProcessNoise {
    /// The full 15 x 15 matrix.
    pub fn to_matrix(&self) -> ErrorMatrix {
        let mut q = ErrorMatrix::zeros();
        let i3 = Matrix3::identity();
        q.fixed_view_mut::<3, 3>(err::POS, err::POS).copy_from(&(i3 * self.pp));
        q.fixed_view_mut::<3, 3>(err::POS, err::VEL).copy_from(&(i3 * self.pv));
        q.fixed_view_mut::<3, 3>(err::VEL, err::POS).copy_from(&(i3 * self.pv));
        q.fixed_view_mut::<3, 3>(err::VEL, err::VEL).copy_from(&(i3 * self.vv));
        q.fixed_view_mut::<3, 3>(err::ATT, err::ATT).copy_from(&self.att);
        q.fixed_view_mut::<3, 3>(err::BA, err::BA).copy_from(&(i3 * self.ba));
        q.fixed_view_mut::<3, 3>(err::BG, err::BG).copy_from(&(i3 * self.bg));
        q
    }
}

// Block indices of the error state (3 x 3 blocks).
const P: usize = err::POS / 3;
const V: usize = err::VEL / 3;
const T: usize = err::ATT / 3;
const A: usize = err::BA / 3;
const G: usize = err::BG / 3;

fn get(p: &ErrorMatrix, i: usize, j: usize) -> Matrix3<f64> {
    p.fixed_view::<3, 3>(3 * i, 3 * j).into_owned()
}

fn put(p: &mut ErrorMatrix, i: usize, j: usize, m: &Matrix3<f64>) {
    p.fixed_view_mut::<3, 3>(3 * i, 3 * j).copy_from(m);
}

/// `F P F^T + Q`, symmetrised (the diagonal blocks averaged with their transposes, the lower
/// block triangle a mirror of the upper one).
///
/// With the blocks of `F` ([`StepJacobian`]) the rows of `X = F P` are
/// `X_pk = P_pk + dt P_vk + F_pθ P_θk + F_p,ba P_ak`, `X_vk = P_vk + F_vθ P_θk + F_v,ba P_ak`,
/// `X_θk = F_θθ P_θk + F_θ,bg P_gk`, `X_ak = P_ak`, `X_gk = P_gk`, and the columns of `X F^T`
/// likewise: about 40 products of 3 x 3 matrices instead of two 15 x 15 ones.
pub fn propagate(p: &ErrorMatrix, f: &StepJacobian, q: &ProcessNoise) -> ErrorMatrix {
    let dt = f.dt;
    // The non-trivial blocks of F.
    let f_pt = -f.r_mdvx * dt;
    let f_pa = -f.r_m * (dt * dt);
    let f_vt = -f.r_dvx;
    let f_va = -f.r * dt;
    let f_tt = f.exp_phi.transpose();
    let f_tg = -f.jr * dt;
    // X = F P: block rows p and v in full, row θ in the columns θ, b_a, b_g (the rest of X is
    // not needed for the upper block triangle of X F^T).
    let x_p: [Matrix3<f64>; 5] =
        std::array::from_fn(|k| get(p, P, k) + get(p, V, k) * dt + f_pt * get(p, T, k) + f_pa * get(p, A, k));
    let x_v: [Matrix3<f64>; 5] =
        std::array::from_fn(|k| get(p, V, k) + f_vt * get(p, T, k) + f_va * get(p, A, k));
    let x: [[Matrix3<f64>; 5]; 2] = [x_p, x_v];
    let x_t = |k| f_tt * get(p, T, k) + f_tg * get(p, G, k);
    let x_t = [x_t(T), x_t(A), x_t(G)];

    // X F^T, upper block triangle.
    let mut out = ErrorMatrix::zeros();
    let (f_pt_t, f_pa_t, f_vt_t, f_va_t, f_tt_t, f_tg_t) =
        (f_pt.transpose(), f_pa.transpose(), f_vt.transpose(), f_va.transpose(), f.exp_phi, f_tg.transpose());
    for (i, xi) in x.iter().enumerate() {
        if i == P {
            put(&mut out, P, P, &(xi[P] + xi[V] * dt + xi[T] * f_pt_t + xi[A] * f_pa_t));
        }
        put(&mut out, i, V, &(xi[V] + xi[T] * f_vt_t + xi[A] * f_va_t));
        put(&mut out, i, T, &(xi[T] * f_tt_t + xi[G] * f_tg_t));
        put(&mut out, i, A, &xi[A]);
        put(&mut out, i, G, &xi[G]);
    }
    put(&mut out, T, T, &(x_t[0] * f_tt_t + x_t[2] * f_tg_t));
    put(&mut out, T, A, &x_t[1]);
    put(&mut out, T, G, &x_t[2]);
    put(&mut out, A, A, &get(p, A, A));
    put(&mut out, A, G, &get(p, A, G));
    put(&mut out, G, G, &get(p, G, G));

    // + Q (upper blocks; Q_vp arrives with the mirror).
    for i in 0..3 {
        out[(err::POS + i, err::POS + i)] += q.pp;
        out[(err::POS + i, err::VEL + i)] += q.pv;
        out[(err::VEL + i, err::VEL + i)] += q.vv;
        out[(err::BA + i, err::BA + i)] += q.ba;
        out[(err::BG + i, err::BG + i)] += q.bg;
    }
    let att = get(&out, T, T) + q.att;
    put(&mut out, T, T, &att);

    for bj in 0..5 {
        for bi in 0..bj {
            let upper = get(&out, bi, bj);
            put(&mut out, bj, bi, &upper.transpose());
        }
        let d = get(&out, bj, bj);
        put(&mut out, bj, bj, &((d + d.transpose()) * 0.5));
    }
    out
}

/// `P H^T` for the selection `H` with rows `e_idx[m]^T`: the columns `idx` of `P`.
pub fn select_columns<const M: usize>(p: &ErrorMatrix, idx: &[usize; M]) -> SMatrix<f64, ERROR_DIM, M> {
    SMatrix::from_fn(|i, m| p[(i, idx[m])])
}

/// The Joseph form `(I - K H) P (I - K H)^T + K R K^T` for the selection `H` with rows
/// `e_idx[m]^T`, `C = P H^T` ([`select_columns`]) and `R = diag(noise_var)`:
///
/// ```text
/// L P       = P - K C^T                   (H P = C^T)
/// L P H^T   = C - K (H P H^T)             (the columns idx of L P; H P H^T: the rows idx of C)
/// L P L^T   = L P - (L P H^T) K^T
/// P(+)      = L P L^T + K R K^T
/// ```
/// each entry summed in this order, the upper triangle computed and mirrored (so the result is
/// symmetric): three rank-M products over half the matrix instead of four dense 15 x 15
/// products, and still the sum of the two positive semi-definite terms `L P L^T` and
/// `K R K^T` (none of the cancellation of `P - K H P`).
pub fn joseph_update<const M: usize>(
    p: &ErrorMatrix,
    c: &SMatrix<f64, ERROR_DIM, M>,
    k: &SMatrix<f64, ERROR_DIM, M>,
    idx: &[usize; M],
    noise_var: &SVector<f64, M>,
) -> ErrorMatrix {
    let (cc, kc) = (&c.data.0, &k.data.0);
    // L P H^T = C - K (H P H^T), by columns.
    let mut lph = *cc;
    for (col, &im) in lph.iter_mut().zip(idx) {
        for (kn, cn) in kc.iter().zip(cc) {
            let s = cn[im];
            col.iter_mut().zip(kn).for_each(|(x, y)| *x -= y * s);
        }
    }
    let mut out = ErrorMatrix::zeros();
    for j in 0..ERROR_DIM {
        // Row j of C (= column j of H P), of K and of K R.
        let c_j: [f64; M] = std::array::from_fn(|m| cc[m][j]);
        let k_j: [f64; M] = std::array::from_fn(|m| kc[m][j]);
        let kr_j: [f64; M] = std::array::from_fn(|m| kc[m][j] * noise_var[m]);
        for i in 0..=j {
            // (K C^T)_ij, (L P H^T K^T)_ij, (K R K^T)_ij.
            let (mut kct, mut lphkt, mut krkt) = (0.0, 0.0, 0.0);
            for m in 0..M {
                kct += kc[m][i] * c_j[m];
                lphkt += lph[m][i] * k_j[m];
                krkt += kc[m][i] * kr_j[m];
            }
            let v = p[(i, j)] - kct - lphkt + krkt;
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
    }
    out
}

/// The gain `K = C S^-1` of `C = P H^T` and `S = L L^T` (`l`: the lower triangle is read):
/// `K L L^T = C` solved as `Z L^T = C` (forward) and `K L = Z` (backward), both on the
/// columns of `C`.
pub fn gain<const M: usize>(
    c: &SMatrix<f64, ERROR_DIM, M>,
    l: &SMatrix<f64, M, M>,
) -> SMatrix<f64, ERROR_DIM, M> {
    let mut z = c.data.0;
    for j in 0..M {
        for k in 0..j {
            let (s, zk) = (l[(j, k)], z[k]);
            z[j].iter_mut().zip(&zk).for_each(|(x, y)| *x -= s * y);
        }
        let d = l[(j, j)];
        z[j].iter_mut().for_each(|x| *x /= d);
    }
    for j in (0..M).rev() {
        for k in (j + 1)..M {
            let (s, zk) = (l[(k, j)], z[k]);
            z[j].iter_mut().zip(&zk).for_each(|(x, y)| *x -= s * y);
        }
        let d = l[(j, j)];
        z[j].iter_mut().for_each(|x| *x /= d);
    }
    SMatrix::from_data(ArrayStorage(z))
}

/// `r^T S^-1 r = |L^-1 r|^2` with `S = L L^T` (`l`: the lower triangle is read).
pub fn mahalanobis_squared<const M: usize>(r: &SVector<f64, M>, l: &SMatrix<f64, M, M>) -> f64 {
    let mut y = [0.0; M];
    for j in 0..M {
        let mut v = r[j];
        for k in 0..j {
            v -= l[(j, k)] * y[k];
        }
        y[j] = v / l[(j, j)];
    }
    y.iter().map(|v| v * v).sum()
}

/// `P = (P + P^T) / 2`, in place.
pub fn symmetrise(p: &mut ErrorMatrix) {
    for i in 0..ERROR_DIM {
        for j in (i + 1)..ERROR_DIM {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nominal::{ImuInput, Nominal};
    use nalgebra::{UnitQuaternion, Vector3};

    /// A symmetric positive definite matrix with every entry non-zero.
    fn spd() -> ErrorMatrix {
        let a = ErrorMatrix::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
        a * a.transpose() + ErrorMatrix::identity() * 0.5
    }

    fn rel(a: &ErrorMatrix, b: &ErrorMatrix) -> f64 {
        (a - b).norm() / b.norm()
    }

    #[test]
    fn propagate_equals_the_dense_product() {
        let x = Nominal {
            position: Vector3::new(1.0, 2.0, 3.0),
            velocity: Vector3::new(-1.0, 0.5, 0.2),
            attitude: UnitQuaternion::from_euler_angles(0.4, -0.3, 2.0),
            accel_bias: Vector3::new(0.1, -0.2, 0.05),
            gyro_bias: Vector3::new(0.01, 0.02, -0.03),
        };
        let u = ImuInput {
            specific_force: Vector3::new(0.7, -1.1, 9.6),
            angular_rate: Vector3::new(0.9, -0.4, 1.3),
        };
        let f = StepJacobian::new(&x, &u, 0.05);
        let q = ProcessNoise {
            pp: 1e-3,
            pv: 2e-3,
            vv: 5e-3,
            att: Matrix3::new(3.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 1.0) * 1e-3,
            ba: 1e-4,
            bg: 2e-4,
        };
        let p = spd();
        let fm = f.to_matrix();
        let dense = fm * p * fm.transpose() + q.to_matrix();
        let structured = propagate(&p, &f, &q);
        assert!(rel(&structured, &dense) < 1e-14, "{}", rel(&structured, &dense));
        assert_eq!(structured, structured.transpose());
    }

    #[test]
    fn joseph_update_equals_the_dense_form() {
        let p = spd();
        let idx = [0, 1, 2, 6, 7, 8];
        let mut h = SMatrix::<f64, 6, ERROR_DIM>::zeros();
        for (m, &j) in idx.iter().enumerate() {
            h[(m, j)] = 1.0;
        }
        let nv = SVector::<f64, 6>::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6);
        // Any gain: the Joseph form holds for every K.
        let k = SMatrix::<f64, ERROR_DIM, 6>::from_fn(|i, m| ((i + 2 * m) % 5) as f64 * 0.05 - 0.1);
        let i_kh = ErrorMatrix::identity() - k * h;
        let kr = SMatrix::<f64, ERROR_DIM, 6>::from_fn(|i, m| k[(i, m)] * nv[m]);
        let dense = i_kh * p * i_kh.transpose() + kr * k.transpose();
        let sparse = joseph_update(&p, &select_columns(&p, &idx), &k, &idx, &nv);
        assert!(rel(&sparse, &dense) < 1e-14, "{}", rel(&sparse, &dense));
        assert_eq!(sparse, sparse.transpose());
        assert_eq!(select_columns(&p, &idx), p * h.transpose());
    }

    #[test]
    fn gain_and_nis_equal_the_cholesky_solves() {
        let p = spd();
        let idx = [0, 1, 2, 6, 7, 8];
        let c = select_columns(&p, &idx);
        let s = SMatrix::<f64, 6, 6>::from_fn(|i, j| p[(idx[i], idx[j])] + if i == j { 0.01 } else { 0.0 });
        let chol = s.cholesky().expect("positive definite");
        let k = gain(&c, chol.l_dirty());
        let reference: SMatrix<f64, ERROR_DIM, 6> = chol.solve(&c.transpose()).transpose();
        assert!((k - reference).norm() < 1e-13 * reference.norm());
        let r = SVector::<f64, 6>::new(0.3, -0.1, 0.2, 0.05, -0.4, 0.1);
        let nis = mahalanobis_squared(&r, chol.l_dirty());
        assert!((nis - r.dot(&chol.solve(&r))).abs() < 1e-12 * nis);
    }
}
