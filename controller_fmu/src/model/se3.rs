//! Rigid-body motion in Modern Robotics (Lynch & Park, ch. 3) conventions: thesis eqs. 3.9–3.16.
//!
//! * A twist is `[ω; v]` (angular first), a wrench `[m; f]` (moment first).
//! * `[V]` is the 4×4 se(3) matrix of a twist, `[ω]` the 3×3 so(3) (skew) matrix of a vector.
//! * Exponentials take exponential coordinates: `exp_so3(ω̂θ)`, `exp_se3(𝒮θ)`; logarithms return
//!   them, with the rotation angle in `[0, π]`.
//!
//! The exponentials and logarithms are accurate to machine precision for every angle, including
//! θ → 0 (series expansions below 1e-2 rad) and θ → π (the rotation axis is then taken from the
//! symmetric part of R, not from its vanishing skew part).

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

/// Below this angle (rad) the exponential and logarithm coefficients use their Taylor series; the
/// first neglected term is below θ⁶/40320 ≈ 2.5e-17 relative.
const SERIES_ANGLE: f64 = 1e-2;

/// The so(3) matrix `[ω]` of a 3-vector (MR `VecToso3`, thesis eq. 3.12): `[ω] x = ω × x`.
#[inline]
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The 3-vector of an so(3) matrix (MR `so3ToVec`, thesis eq. 3.13); the inverse of [`skew`].
///
/// Reads the lower-triangular entries; a non-skew input is not symmetrised.
#[inline]
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// The se(3) matrix `[V]` of a twist `V = [ω; v]` (MR `VecTose3`, thesis eq. 3.16).
pub fn twist_to_se3(v: &Vector6<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&angular(v)));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&linear(v));
    m
}

/// The twist `[ω; v]` of an se(3) matrix (MR `se3ToVec`); the inverse of [`twist_to_se3`].
pub fn se3_to_twist(m: &Matrix4<f64>) -> Vector6<f64> {
    let w = vee(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Vector6::new(w.x, w.y, w.z, m[(0, 3)], m[(1, 3)], m[(2, 3)])
}

/// The angular part ω of a twist `[ω; v]` (or the moment m of a wrench `[m; f]`).
#[inline]
pub fn angular(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// The linear part v of a twist `[ω; v]` (or the force f of a wrench `[m; f]`).
#[inline]
pub fn linear(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

/// Stacks `[a; b]` into a twist or wrench.
#[inline]
pub fn stack(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// The homogeneous transform of rotation `r` and translation `p` (MR `RpToTrans`, eq. 3.9).
pub fn transform(r: &Matrix3<f64>, p: &Vector3<f64>) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    t.fixed_view_mut::<3, 1>(0, 3).copy_from(p);
    t
}

/// The rotation block R of a homogeneous transform.
#[inline]
pub fn rotation(t: &Matrix4<f64>) -> Matrix3<f64> {
    t.fixed_view::<3, 3>(0, 0).into_owned()
}

/// The translation p of a homogeneous transform.
#[inline]
pub fn translation(t: &Matrix4<f64>) -> Vector3<f64> {
    t.fixed_view::<3, 1>(0, 3).into_owned()
}

/// The inverse of a rigid transform, `[Rᵀ, −Rᵀp; 0, 1]` (MR `TransInv`, eq. 3.11).
pub fn trans_inv(t: &Matrix4<f64>) -> Matrix4<f64> {
    let rt = rotation(t).transpose();
    transform(&rt, &(-(rt * translation(t))))
}

/// The rotation of URDF `rpy`: fixed-axis roll about x, then pitch about y, then yaw about z,
/// so `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
pub fn rpy_to_rotation(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// `T_a⁻¹ T_b = [R_aᵀ R_b, R_aᵀ (p_b − p_a); 0, 1]` without forming the inverse: for `T_a = T_sa`
/// and `T_b = T_sb`, the pose `T_ab` of {b} in {a}.
pub fn relative_transform(t_a: &Matrix4<f64>, t_b: &Matrix4<f64>) -> Matrix4<f64> {
    let r_a = rotation(t_a);
    transform(&r_a.tr_mul(&rotation(t_b)), &r_a.tr_mul(&(translation(t_b) - translation(t_a))))
}

/// `Ad_T V = [R ω; p × R ω + R v]` of a twist `V = [ω; v]` without forming the 6×6 adjoint.
#[inline]
pub fn adjoint_mul(t: &Matrix4<f64>, v: &Vector6<f64>) -> Vector6<f64> {
    let r = rotation(t);
    let w = r * angular(v);
    stack(&w, &(translation(t).cross(&w) + r * linear(v)))
}

/// The 6×6 adjoint `Ad_T = [R, 0; [p]R, R]` of `T = (R, p)`: maps a twist in frame {b} to {a}
/// for `T = T_ab` (MR `Adjoint`). Its transpose maps wrenches from {a} to {b}.
pub fn adjoint(t: &Matrix4<f64>) -> Matrix6<f64> {
    let r = rotation(t);
    let pr = skew(&translation(t)) * r;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 0).copy_from(&pr);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// The 6×6 Lie bracket matrix `ad_V = [[ω], 0; [v], [ω]]` of a twist `V = [ω; v]` (MR `ad`):
/// `ad_V W = [V, W]`. `−ad_Vᵀ F` is the gyroscopic wrench term of Newton–Euler.
pub fn ad(v: &Vector6<f64>) -> Matrix6<f64> {
    let w = skew(&angular(v));
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&linear(v)));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
    m
}

/// `ad_V W = [V, W]` without forming the 6×6 matrix: `[ω × ω_W; v × ω_W + ω × v_W]`.
#[inline]
pub fn ad_mul(v: &Vector6<f64>, w: &Vector6<f64>) -> Vector6<f64> {
    let (wv, vv, ww, vw) = (angular(v), linear(v), angular(w), linear(w));
    stack(&wv.cross(&ww), &(vv.cross(&ww) + wv.cross(&vw)))
}

/// `ad_Vᵀ F` of a twist V and a wrench F = [m; f] without forming the 6×6 matrix:
/// `[−ω × m − v × f; −ω × f]`.
#[inline]
pub fn ad_transpose_mul(v: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (wv, vv, m, ff) = (angular(v), linear(v), angular(f), linear(f));
    -stack(&(wv.cross(&m) + vv.cross(&ff)), &wv.cross(&ff))
}

/// `(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³)`, accurate for every θ ≥ 0.
#[inline]
fn exp_coefficients(theta: f64) -> (f64, f64, f64) {
    if theta < SERIES_ANGLE {
        let t2 = theta * theta;
        (
            1.0 - t2 / 6.0 * (1.0 - t2 / 20.0),
            0.5 - t2 / 24.0 * (1.0 - t2 / 30.0),
            1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0),
        )
    } else {
        let s = theta.sin();
        let half = (0.5 * theta).sin();
        let t2 = theta * theta;
        (s / theta, 2.0 * half * half / t2, (theta - s) / (t2 * theta))
    }
}

/// The rotation `exp([ω̂θ])` of exponential coordinates `ω̂θ` (MR `MatrixExp3`, Rodrigues).
pub fn exp_so3(omega_theta: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b, _) = exp_coefficients(omega_theta.norm());
    let w = skew(omega_theta);
    Matrix3::identity() + w * a + w * w * b
}

/// The exponential coordinates `ω̂θ`, θ ∈ [0, π], of a rotation matrix (MR `MatrixLog3`).
///
/// For θ < 2π/3 the axis comes from the skew part `(R − Rᵀ)/2 = sin θ [ω̂]`; beyond it, from the
/// symmetric part `(R + Rᵀ)/2 − cos θ I = (1 − cos θ) ω̂ω̂ᵀ`, with the sign taken from the skew
/// part, so rotations by π − 1e-9 keep full precision. At exactly π either sign is returned.
/// The input must be a rotation matrix (orthonormal, det +1).
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    // sin θ · ω̂
    let w = 0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let s = w.norm();
    let c = 0.5 * (r.trace() - 1.0);
    let theta = s.atan2(c);
    if c > -0.5 {
        // θ / sin θ
        let k = if theta < SERIES_ANGLE {
            let t2 = theta * theta;
            1.0 + t2 / 6.0 * (1.0 + 7.0 * t2 / 60.0)
        } else {
            theta / s
        };
        return w * k;
    }
    let sym = 0.5 * (r + r.transpose()) - Matrix3::identity() * c;
    let k = (0..3)
        .max_by(|&i, &j| sym[(i, i)].total_cmp(&sym[(j, j)]))
        .unwrap_or(0);
    let col = sym.column(k).into_owned();
    let mut axis = col / col.norm();
    if axis.dot(&w) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// The transform `exp([𝒮θ])` of a twist's exponential coordinates `𝒮θ = [ω̂θ; vθ]`
/// (MR `MatrixExp6`). The rotation part may be zero (pure translation).
pub fn exp_se3(twist_theta: &Vector6<f64>) -> Matrix4<f64> {
    let phi = angular(twist_theta);
    let (a, b, c) = exp_coefficients(phi.norm());
    let w = skew(&phi);
    let w2 = w * w;
    let r = Matrix3::identity() + w * a + w2 * b;
    let g = Matrix3::identity() + w * b + w2 * c;
    transform(&r, &(g * linear(twist_theta)))
}

/// The exponential coordinates `𝒮θ = [ω̂θ; vθ]` of a rigid transform, rotation angle in [0, π]
/// (MR `MatrixLog6`, returned as a vector): `exp_se3(log_se3(T)) = T`.
pub fn log_se3(t: &Matrix4<f64>) -> Vector6<f64> {
    let phi = log_so3(&rotation(t));
    let theta = phi.norm();
    // G⁻¹(φ) = I − ½[φ] + d [φ]², d = (1 − (θ/2) cot(θ/2)) / θ²
    let d = if theta < SERIES_ANGLE {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 * (1.0 + t2 / 42.0)
    } else {
        let half = 0.5 * theta;
        (1.0 - half / half.tan()) / (theta * theta)
    };
    let w = skew(&phi);
    let g_inv = Matrix3::identity() - w * 0.5 + w * w * d;
    stack(&phi, &(g_inv * translation(t)))
}

/// The body-frame pose error `X_e` with `[X_e] = log(X⁻¹ X_d)` (thesis eq. 3.23): the twist, in
/// the current end-effector frame, that moves `current` onto `desired` in unit time.
pub fn pose_error(current: &Matrix4<f64>, desired: &Matrix4<f64>) -> Vector6<f64> {
    log_se3(&(trans_inv(current) * desired))
}

/// Whether `t` is a rigid transform to within `tol`: orthonormal rotation with det +1, bottom row
/// `[0 0 0 1]`, finite entries.
pub fn is_rigid_transform(t: &Matrix4<f64>, tol: f64) -> bool {
    let r = rotation(t);
    t.iter().all(|x| x.is_finite())
        && (r.transpose() * r - Matrix3::identity()).amax() <= tol
        && (r.determinant() - 1.0).abs() <= tol
        && t.fixed_view::<1, 4>(3, 0).iter().zip([0.0, 0.0, 0.0, 1.0]).all(|(a, b)| *a == b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n = v.norm();
            if n > 0.1 && n < 1.0 {
                return v / n;
            }
        }
    }

    /// Rodrigues for a unit axis, written out independently of `exp_so3`.
    fn rodrigues(axis: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
        let k = skew(axis);
        Matrix3::identity() + k * theta.sin() + k * k * (1.0 - theta.cos())
    }

    #[test]
    fn skew_vee_round_trip_and_cross_product() {
        let a = Vector3::new(0.3, -1.2, 2.5);
        let b = Vector3::new(-0.7, 0.4, 0.9);
        assert_eq!(vee(&skew(&a)), a);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
        let v = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        assert_eq!(se3_to_twist(&twist_to_se3(&v)), v);
    }

    #[test]
    fn rpy_is_fixed_axis_roll_pitch_yaw() {
        let (r, p, y) = (0.3, -0.7, 1.9);
        let expected = rodrigues(&Vector3::z(), y) * rodrigues(&Vector3::y(), p) * rodrigues(&Vector3::x(), r);
        assert!((rpy_to_rotation(r, p, y) - expected).amax() < 1e-15);
        // nalgebra documents from_euler_angles as roll, then pitch, then yaw about fixed axes.
        let na = nalgebra::Rotation3::from_euler_angles(r, p, y);
        assert!((rpy_to_rotation(r, p, y) - na.matrix()).amax() < 1e-15);
        // The iiwa's A2 origin rpy = (π/2, 0, π): Rx(π/2) takes z to −y, Rz(π) takes −y to +y.
        let r2 = rpy_to_rotation(PI / 2.0, 0.0, PI);
        assert!((r2 * Vector3::z() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn exp_so3_matches_rodrigues_and_log_inverts_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..1000 {
            let axis = random_unit(&mut rng);
            let theta = rng.random_range(0.0..PI);
            let r = exp_so3(&(axis * theta));
            assert!((r - rodrigues(&axis, theta)).amax() < 1e-14);
            assert!((log_so3(&r) - axis * theta).norm() < 1e-12, "θ = {theta}");
        }
    }

    #[test]
    fn log_so3_near_zero_and_near_pi() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for theta in [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.999e-2, 1.001e-2, PI - 1e-3, PI - 1e-6, PI - 1e-9] {
            for _ in 0..50 {
                let axis = random_unit(&mut rng);
                let r = rodrigues(&axis, theta);
                let phi = log_so3(&r);
                assert!((phi - axis * theta).norm() < 1e-13, "θ = {theta}: {phi} vs {}", axis * theta);
            }
        }
        // Exactly π: either sign of the axis, but exp must give R back.
        for _ in 0..50 {
            let axis = random_unit(&mut rng);
            let r = rodrigues(&axis, PI);
            let phi = log_so3(&r);
            assert!((phi.norm() - PI).abs() < 1e-12);
            assert!((phi.normalize().cross(&axis)).norm() < 1e-12);
            assert!((exp_so3(&phi) - r).amax() < 1e-14);
        }
    }

    #[test]
    fn exp_se3_log_se3_round_trips() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let angles = [1e-12, 1e-9, 1e-5, 0.5e-2, 2e-2, 1.0, 2.5, PI - 1e-6, PI - 1e-9];
        for &theta in angles.iter().chain([0.0].iter()) {
            for _ in 0..100 {
                let axis = random_unit(&mut rng);
                let v = Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                );
                let xi = stack(&(axis * theta), &v);
                let t = exp_se3(&xi);
                assert!(is_rigid_transform(&t, 1e-13));
                let back = log_se3(&t);
                assert!((back - xi).norm() < 1e-11 * (1.0 + v.norm()), "θ = {theta}: {back} vs {xi}");
                assert!((exp_se3(&back) - t).amax() < 1e-13);
            }
        }
    }

    #[test]
    fn exp_se3_of_a_revolute_screw_rotates_about_its_axis_point() {
        // Screw axis through q with direction ω: 𝒮 = [ω; −ω × q]; exp must fix q.
        let w = Vector3::new(0.0, 0.0, 1.0);
        let q = Vector3::new(1.0, 2.0, 0.0);
        let t = exp_se3(&stack(&(w * (PI / 2.0)), &(-w.cross(&q) * (PI / 2.0))));
        let q_img = rotation(&t) * q + translation(&t);
        assert!((q_img - q).norm() < 1e-15);
        // The origin, 90° about z around (1, 2): (0,0) → (3, 1).
        assert!((translation(&t) - Vector3::new(3.0, 1.0, 0.0)).norm() < 1e-15);
        // Pure translation.
        let t = exp_se3(&Vector6::new(0.0, 0.0, 0.0, 1.0, -2.0, 3.0));
        assert_eq!(rotation(&t), Matrix3::identity());
        assert_eq!(translation(&t), Vector3::new(1.0, -2.0, 3.0));
    }

    #[test]
    fn adjoint_and_ad_identities() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let random_twist = |rng: &mut ChaCha8Rng| {
            Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0))
        };
        for _ in 0..100 {
            let a = exp_se3(&random_twist(&mut rng));
            let b = exp_se3(&random_twist(&mut rng));
            let v = random_twist(&mut rng);
            let w = random_twist(&mut rng);
            // Ad_{AB} = Ad_A Ad_B; Ad_{A⁻¹} = Ad_A⁻¹.
            assert!((adjoint(&(a * b)) - adjoint(&a) * adjoint(&b)).amax() < 1e-12);
            assert!((adjoint(&trans_inv(&a)) * adjoint(&a) - Matrix6::identity()).amax() < 1e-12);
            // [Ad_T V] = T [V] T⁻¹.
            let lhs = twist_to_se3(&(adjoint(&a) * v));
            let rhs = a * twist_to_se3(&v) * trans_inv(&a);
            assert!((lhs - rhs).amax() < 1e-12);
            // [ad_V W] = [V][W] − [W][V].
            let bracket = twist_to_se3(&v) * twist_to_se3(&w) - twist_to_se3(&w) * twist_to_se3(&v);
            assert!((twist_to_se3(&(ad(&v) * w)) - bracket).amax() < 1e-14);
            assert!((ad_mul(&v, &w) - ad(&v) * w).norm() < 1e-15);
            assert!((ad_transpose_mul(&v, &w) - ad(&v).transpose() * w).norm() < 1e-15);
            // Without the 6×6 adjoint or the inverse: Ad_T V and T_a⁻¹ T_b.
            assert!((adjoint_mul(&a, &v) - adjoint(&a) * v).norm() < 1e-14);
            assert!((relative_transform(&a, &b) - trans_inv(&a) * b).amax() < 1e-14);
            // T T⁻¹ = I.
            assert!((a * trans_inv(&a) - Matrix4::identity()).amax() < 1e-14);
        }
    }

    #[test]
    fn pose_error_is_the_body_twist_to_the_target() {
        let x = exp_se3(&Vector6::new(0.1, -0.2, 0.3, 0.5, 0.1, 0.9));
        let e = Vector6::new(0.01, 0.02, -0.03, 0.04, -0.05, 0.06);
        let xd = x * exp_se3(&e);
        assert!((pose_error(&x, &xd) - e).norm() < 1e-14);
        assert!(pose_error(&x, &x).norm() < 1e-15);
    }

    #[test]
    fn rigid_transform_check_rejects_scaled_and_projective() {
        let t = exp_se3(&Vector6::new(0.1, -0.2, 0.3, 0.5, 0.1, 0.9));
        assert!(is_rigid_transform(&t, 1e-12));
        assert!(!is_rigid_transform(&(t * 1.01), 1e-12));
        let mut p = t;
        p[(3, 0)] = 0.1;
        assert!(!is_rigid_transform(&p, 1e-12));
        let mut m = t;
        m[(0, 0)] = -m[(0, 0)];
        assert!(!is_rigid_transform(&m, 1e-12));
    }
}
