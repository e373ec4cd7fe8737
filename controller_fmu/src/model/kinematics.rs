//! Forward kinematics and the space and body Jacobians (thesis eqs. 3.9–3.17; MR ch. 4–5), in
//! one pass over the joints' frames, each placed on the previous one and turned about its axis
//! (the product of exponentials, computed link by link: a turn about a coordinate axis of the
//! joint's own frame mixes two columns, where `e^{[S_i]θ_i}` in {s} is a full Rodrigues product).

use nalgebra::{Matrix3, Matrix4, Matrix6, SMatrix, SVector, Vector3};

use super::arm::Arm;
use super::se3::{rotation, transform, translation};

/// Everything that depends on θ through the kinematics alone: tip pose, Jacobians, link frames.
/// Computed by [`Arm::kinematics`]; allocation-free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics<const N: usize> {
    pub(super) theta: SVector<f64, N>,
    pub(super) pose: Matrix4<f64>,
    pub(super) pose_world: Matrix4<f64>,
    pub(super) jacobian_space: SMatrix<f64, 6, N>,
    pub(super) jacobian_body: SMatrix<f64, 6, N>,
    pub(super) link_rotation: [Matrix3<f64>; N],
    pub(super) link_com: [Vector3<f64>; N],
}

/// The extreme singular values of the body Jacobian, a measure of distance to a singularity.
///
/// J_b mixes rad and m, so the values depend on the length unit (here m); a ratio such as
/// `min / max` or the absolute `min` is to be compared with thresholds chosen for this arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularValueBounds {
    /// The smallest singular value σ_min (0 at a singularity).
    pub min: f64,
    /// The largest singular value σ_max.
    pub max: f64,
}

impl SingularValueBounds {
    /// The condition number σ_max / σ_min (infinite at a singularity).
    pub fn condition_number(&self) -> f64 {
        self.max / self.min
    }
}

impl<const N: usize> Kinematics<N> {
    /// All zeros: storage for [`Arm::kinematics_into`] to fill.
    pub(super) fn zeros() -> Self {
        Self {
            theta: SVector::zeros(),
            pose: Matrix4::zeros(),
            pose_world: Matrix4::zeros(),
            jacobian_space: SMatrix::zeros(),
            jacobian_body: SMatrix::zeros(),
            link_rotation: [Matrix3::zeros(); N],
            link_com: [Vector3::zeros(); N],
        }
    }

    /// The joint angles these kinematics are for (rad).
    pub fn theta(&self) -> &SVector<f64, N> {
        &self.theta
    }

    /// `T_sb(θ)`: the tip pose in the base frame {s} (eq. 3.9), by the product of exponentials
    /// `e^{[S₁]θ₁}⋯e^{[Sₙ]θₙ} M`.
    pub fn pose(&self) -> &Matrix4<f64> {
        &self.pose
    }

    /// `T_world_tip = T_world_base · T_sb(θ)`.
    pub fn pose_world(&self) -> &Matrix4<f64> {
        &self.pose_world
    }

    /// `J_s(θ)`, 6×N: maps θ̇ to the tip's spatial twist in {s}, `[ω; v]`. Column i is joint i's
    /// screw axis at θ, `S_i(θ) = Ad_{e^{[S₁]θ₁}⋯e^{[S_{i−1}]θ_{i−1}}} S_i`.
    pub fn jacobian_space(&self) -> &SMatrix<f64, 6, N> {
        &self.jacobian_space
    }

    /// `J_b(θ)`, 6×N: maps θ̇ to the tip's body twist `V_b = [ω_b; v_b]` in {b} (eq. 3.17);
    /// `J_b = Ad_{T_sb⁻¹} J_s`.
    pub fn jacobian_body(&self) -> &SMatrix<f64, 6, N> {
        &self.jacobian_body
    }

    /// The pose in {s} of body i's CoM frame {i} (axes of the joint's child link).
    ///
    /// # Panics
    /// If `i >= N`.
    pub fn link_pose(&self, i: usize) -> Matrix4<f64> {
        transform(&self.link_rotation[i], &self.link_com[i])
    }

    /// The extreme singular values of J_b, from the eigenvalues of the 6×6 `J_b J_bᵀ` (for
    /// N = 7 these are J_b's six singular values; for N = 6, those of the square J_b). Use it to
    /// refuse task-space inversions near a singularity.
    pub fn jacobian_body_singular_values(&self) -> SingularValueBounds {
        let jjt: Matrix6<f64> = self.jacobian_body * self.jacobian_body.transpose();
        let eig = jjt.symmetric_eigenvalues();
        let min = eig.iter().copied().fold(f64::INFINITY, f64::min).max(0.0);
        let max = eig.iter().copied().fold(0.0, f64::max);
        SingularValueBounds { min: min.sqrt(), max: max.sqrt() }
    }
}

impl<const N: usize> Arm<N> {
    /// Tip pose, Jacobians and link frames at θ, in one pass over the joints.
    pub fn kinematics(&self, theta: &SVector<f64, N>) -> Kinematics<N> {
        let mut kin = Kinematics::zeros();
        self.kinematics_into(theta, &mut kin);
        kin
    }

    /// As [`kinematics`](Self::kinematics), written over every field of `kin`: a returned
    /// `Kinematics` (1.7 kB) is copied out of the function that built it.
    #[inline]
    pub(super) fn kinematics_into(&self, theta: &SVector<f64, N>, kin: &mut Kinematics<N>) {
        kin.theta = *theta;
        // (r, p): joint i's frame in {s}, T_i = T_{i−1} X_i e^{[a_i]θ_i} with X_i its placement
        // on the previous joint's frame and a_i its axis in its own.
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        for i in 0..N {
            let joint = &self.joints[i];
            p += r * joint.placement_translation;
            r *= joint.placement_rotation;
            let w = joint.axis.turn(&mut r, theta[i]);
            // S_i(θ): direction w through the joint frame's origin p.
            kin.jacobian_space.fixed_view_mut::<3, 1>(0, i).copy_from(&w);
            kin.jacobian_space.fixed_view_mut::<3, 1>(3, i).copy_from(&p.cross(&w));
            // Body i's CoM frame has its joint frame's axes.
            kin.link_rotation[i] = r;
            kin.link_com[i] = r * self.bodies[i].com + p;
        }
        let r_sb = r * self.tip_rotation;
        let p_sb = r * self.tip_translation + p;
        kin.pose = transform(&r_sb, &p_sb);
        // T_world_base T_sb as rotation and translation, not a 4×4 product.
        let r_base = rotation(&self.base);
        kin.pose_world = transform(&(r_base * r_sb), &(r_base * p_sb + translation(&self.base)));
        // J_b = Ad_{T_sb⁻¹} J_s: ω_b = Rᵀ ω_s, v_b = Rᵀ (v_s + ω_s × p).
        let r_bs = r_sb.transpose();
        for i in 0..N {
            let s = kin.jacobian_space.column(i);
            let (w, v) = (Vector3::new(s[0], s[1], s[2]), Vector3::new(s[3], s[4], s[5]));
            kin.jacobian_body.fixed_view_mut::<3, 1>(0, i).copy_from(&(r_bs * w));
            kin.jacobian_body.fixed_view_mut::<3, 1>(3, i).copy_from(&(r_bs * (v + w.cross(&p_sb))));
        }
    }

    /// `T_sb(θ)`, the tip pose in the base frame (MR `FKinSpace`). Use
    /// [`kinematics`](Self::kinematics) when the Jacobian is needed too.
    pub fn forward_kinematics(&self, theta: &SVector<f64, N>) -> Matrix4<f64> {
        self.kinematics(theta).pose
    }

    /// `T_world_tip(θ)`, the tip pose in the world frame.
    pub fn forward_kinematics_world(&self, theta: &SVector<f64, N>) -> Matrix4<f64> {
        self.kinematics(theta).pose_world
    }

    /// `J_b(θ)` (eq. 3.17; MR `JacobianBody`).
    pub fn jacobian_body(&self, theta: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.kinematics(theta).jacobian_body
    }

    /// `J_s(θ)` in the base frame (MR `JacobianSpace`).
    pub fn jacobian_space(&self, theta: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.kinematics(theta).jacobian_space
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::reference;
    use crate::model::se3::{adjoint, exp_so3, log_se3, rotation, rpy_to_rotation, trans_inv, translation};
    use crate::model::{Arm, ChainMode};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    #[test]
    fn home_matches_urdf_origins_chained_by_hand() {
        // DESIGN.md's kinematics, chained with nalgebra's own Euler-angle rotation.
        let origins: [([f64; 3], [f64; 3]); 9] = [
            ([0.0, 0.0, 0.1575], [0.0, 0.0, 0.0]),
            ([0.0, 0.0, 0.2025], [PI / 2.0, 0.0, PI]),
            ([0.0, 0.2045, 0.0], [PI / 2.0, 0.0, PI]),
            ([0.0, 0.0, 0.2155], [PI / 2.0, 0.0, 0.0]),
            ([0.0, 0.1845, 0.0], [-PI / 2.0, PI, 0.0]),
            ([0.0, 0.0, 0.2155], [PI / 2.0, 0.0, 0.0]),
            ([0.0, 0.081, 0.0], [-PI / 2.0, PI, 0.0]),
            ([0.0, 0.0, 0.045], [0.0, 0.0, 0.0]),
            ([0.0, 0.0, 0.06], [0.0, 0.0, 0.0]),
        ];
        let mut t = nalgebra::Isometry3::identity();
        for (xyz, rpy) in origins {
            let step = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(xyz[0], xyz[1], xyz[2]),
                nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            );
            t *= step;
        }
        let expected = t.to_homogeneous();
        for arm_home in [
            Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").forward_kinematics(&SVector::zeros()),
            Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa").forward_kinematics(&SVector::zeros()),
        ] {
            assert!((arm_home - expected).amax() < 1e-14, "{arm_home} vs {expected}");
        }
        // The iiwa stands upright with the flange axes parallel to the base's at θ = 0.
        assert!((rotation(&expected) - Matrix3::identity()).amax() < 1e-14);
        assert!((translation(&expected) - Vector3::new(0.0, 0.0, 1.366)).norm() < 1e-14);
    }

    #[test]
    fn fk_matches_body_and_space_product_of_exponentials() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        matches_reference(&arm, 10, 200, 1e-13, |theta| {
            let kin = arm.kinematics(theta);
            assert!((kin.pose() - reference::fkin_body(arm.chain(), theta)).amax() < 1e-13);
            // J_s = Ad_{T_sb} J_b.
            assert!((kin.jacobian_space() - adjoint(kin.pose()) * kin.jacobian_body()).amax() < 1e-13);
        });
    }

    /// `count` random configurations of `arm` (from `seed`): the pose, J_b and every link frame
    /// within `tolerance` of the reference PoE, then `more` on each configuration.
    fn matches_reference<const N: usize>(arm: &Arm<N>, seed: u64, count: usize, tolerance: f64, more: impl Fn(&SVector<f64, N>)) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..count {
            let theta = reference::random_theta(arm, &mut rng);
            let kin = arm.kinematics(&theta);
            assert!((kin.pose() - reference::fkin_space(arm.chain(), &theta)).amax() < tolerance);
            assert!((kin.jacobian_body() - reference::jacobian_body(arm.chain(), &theta)).amax() < tolerance);
            for i in 0..N {
                assert!((kin.link_pose(i) - reference::link_frame(arm.chain(), &theta, i)).amax() < tolerance);
            }
            more(&theta);
        }
    }

    /// Axes other than the iiwa's +z in their own frames (oblique, negative, along x), behind
    /// turned origins and a fixed joint: the link-by-link turns against the textbook PoE.
    #[test]
    fn any_joint_axis_matches_the_product_of_exponentials() {
        let link = |name: &str| format!(r#"<link name="{name}"><inertial><origin xyz="0.01 0.02 0.1"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial></link>"#);
        let joint = |name: &str, parent: &str, child: &str, kind: &str, origin: &str, axis: &str| {
            format!(r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin {origin}/><axis xyz="{axis}"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>"#)
        };
        let urdf = format!(
            r#"<robot name="t"><link name="base"/>{}{}{}{}{}{}{}{}</robot>"#,
            link("a"),
            link("b"),
            link("c"),
            link("d"),
            joint("j1", "base", "a", "revolute", r#"xyz="0 0 0.1" rpy="0.3 0 0""#, "0 0.6 0.8"),
            joint("j2", "a", "b", "revolute", r#"xyz="0.1 0 0.2" rpy="1.5707963267948966 0 3.141592653589793""#, "0 0 -1"),
            joint("j3", "b", "c", "fixed", r#"xyz="0 0.1 0" rpy="0 0.2 0""#, "1 0 0"),
            joint("j4", "c", "d", "revolute", r#"xyz="0 0 0.3" rpy="0 0 0.7""#, "1 0 0"),
        );
        let arm = Arm::<3>::from_urdf_str(&urdf, "d", ChainMode::Full7).expect("three joints");
        matches_reference(&arm, 14, 100, 1e-14, |_| {});
    }

    #[test]
    fn body_jacobian_matches_central_difference_of_fk() {
        fn check<const N: usize>(arm: &Arm<N>, seed: u64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let h = 1e-6;
            for _ in 0..100 {
                let theta = reference::random_theta(arm, &mut rng);
                let kin = arm.kinematics(&theta);
                let t_inv = trans_inv(kin.pose());
                for j in 0..N {
                    let mut plus = theta;
                    plus[j] += h;
                    let mut minus = theta;
                    minus[j] -= h;
                    let d_plus = log_se3(&(t_inv * arm.forward_kinematics(&plus)));
                    let d_minus = log_se3(&(t_inv * arm.forward_kinematics(&minus)));
                    let fd = (d_plus - d_minus) / (2.0 * h);
                    let err = (fd - kin.jacobian_body().column(j)).amax();
                    assert!(err < 1e-8, "column {j}: {err}");
                }
            }
        }
        check(&Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa"), 11);
        check(&Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa"), 12);
    }

    #[test]
    fn locked_a3_equals_full7_at_theta3_zero() {
        let full = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let locked = Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa");
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for _ in 0..100 {
            let mut t7 = reference::random_theta(&full, &mut rng);
            t7[2] = 0.0;
            let t6 = t7.remove_row(2);
            let (k7, k6) = (full.kinematics(&t7), locked.kinematics(&t6));
            assert!((k7.pose() - k6.pose()).amax() < 1e-14);
            assert!((k7.jacobian_body().remove_column(2) - k6.jacobian_body()).amax() < 1e-14);
            assert!((k7.jacobian_space().remove_column(2) - k6.jacobian_space()).amax() < 1e-14);
        }
    }

    #[test]
    fn world_frame_fk_and_twist_of_the_rotated_arm() {
        // Arm 2: at x = +0.75, turned by π about z, so it reaches towards −x.
        let base = transform(&rpy_to_rotation(0.0, 0.0, PI), &Vector3::new(0.75, 0.0, 0.0));
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_base_pose(&base).expect("rigid");
        let plain = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let theta = SVector::<f64, 7>::from_column_slice(&[0.3, 0.8, -0.2, -1.2, 0.4, 0.9, -0.5]);
        let kin = arm.kinematics(&theta);
        // Body-frame quantities are unchanged by the base pose.
        assert_eq!(kin.jacobian_body(), plain.kinematics(&theta).jacobian_body());
        assert_eq!(kin.pose(), plain.kinematics(&theta).pose());
        // A2 > 0 leans the arm along its base x, which is world −x for arm 2.
        let lean = SVector::<f64, 7>::from_column_slice(&[0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let p_base = translation(&plain.forward_kinematics(&lean));
        let p_world = translation(&arm.forward_kinematics_world(&lean));
        assert!(p_base.x > 0.3 && p_world.x < 0.75 - 0.3, "{p_base} {p_world}");
        assert!((p_world - Vector3::new(0.75 - p_base.x, -p_base.y, p_base.z)).norm() < 1e-14);
        // The tip's world velocity is R_world_tip v_b, checked against a difference of world FK.
        let qd = SVector::<f64, 7>::from_column_slice(&[0.2, -0.4, 0.6, 0.1, -0.3, 0.5, 0.7]);
        let h = 1e-6;
        let fd = (translation(&arm.forward_kinematics_world(&(theta + qd * h)))
            - translation(&arm.forward_kinematics_world(&(theta - qd * h))))
            / (2.0 * h);
        let v_b = (kin.jacobian_body() * qd).fixed_rows::<3>(3).into_owned();
        assert!((rotation(kin.pose_world()) * v_b - fd).norm() < 1e-8);
    }

    #[test]
    fn singular_values_flag_the_upright_singularity() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let upright = arm.kinematics(&SVector::zeros()).jacobian_body_singular_values();
        assert!(upright.min < 1e-12, "{upright:?}");
        assert!(upright.condition_number() > 1e10);
        let bent = SVector::<f64, 7>::from_column_slice(&[0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]);
        let kin = arm.kinematics(&bent);
        let sv = kin.jacobian_body_singular_values();
        assert!(sv.min > 0.02 && sv.max < 3.0, "{sv:?}");
        // Against the SVD of J_b itself.
        let svd = kin.jacobian_body().svd(false, false).singular_values;
        assert!((sv.min - svd.min()).abs() < 1e-12 && (sv.max - svd.max()).abs() < 1e-12);
        let locked = Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa");
        assert!(locked.kinematics(&SVector::zeros()).jacobian_body_singular_values().min < 1e-12);
        // A rotation about the base does not change the measure.
        let spun = transform(&exp_so3(&Vector3::new(0.0, 0.0, 1.0)), &Vector3::zeros());
        let spun_arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_base_pose(&spun).expect("rigid");
        assert_eq!(spun_arm.kinematics(&bent).jacobian_body_singular_values(), sv);
    }
}
