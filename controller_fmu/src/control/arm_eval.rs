//! One arm's model evaluated at the measured joint state: pose, body Jacobian, M̂ and ĝ with
//! the estimated payload (eqs. 3.40–3.41) and the arm alone (for the estimator, eq. 3.38);
//! and the selection of a chain's joints from it and the scatter of their torques back.

use nalgebra::{Matrix4, SMatrix, SVector, Vector3};

use super::hybrid::{ArmDynamics, HybridTorques};
use crate::model::{ModelState, se3};

/// The model quantities of one arm at one state, all seven joints.
#[derive(Clone, Copy, Debug)]
pub struct ArmEval {
    /// The joint state it was evaluated at.
    pub q: SVector<f64, 7>,
    pub qd: SVector<f64, 7>,
    /// Fingertip pose in the world, T_sb.
    pub pose: Matrix4<f64>,
    pub jacobian_body: SMatrix<f64, 6, 7>,
    /// M̂(θ): the arm's mass matrix, plus the payload's when the model carries it (eq. 3.40).
    pub mass_matrix: SMatrix<f64, 7, 7>,
    /// ĝ(θ) (+ c(θ, θ̇)): the arm's bias plus the payload's weight (eq. 3.41).
    pub bias: SVector<f64, 7>,
    /// The arm alone: M_robot(θ) and g_robot(θ) (+ c), for the estimator (eq. 3.38).
    pub mass_matrix_robot: SMatrix<f64, 7, 7>,
    pub bias_robot: SVector<f64, 7>,
    /// `R_sb J_v θ̇`, computed once: a step reads it six times.
    fingertip_velocity: Vector3<f64>,
}

/// The most payload mass per arm whose inertia M̂ carries (kg): half of 25 kg, above the
/// heaviest parcel the arms squeeze and lift (docs/results.md, table 4.3 extended: 23 kg).
pub const MAX_PAYLOAD_INERTIA_KG: f64 = 12.5;

/// Which of the payload's inertia the model's M̂ carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PayloadInertia {
    /// None: its weight only.
    None,
    /// A point mass at the contact moving with it along the vertical alone.
    Vertical,
    /// A point mass at the contact (eq. 3.40 as the thesis has it).
    Full,
}

/// The payload the model carries at the contact.
#[derive(Clone, Copy, Debug)]
pub struct Payload {
    /// Its mass (kg): eqs. 3.40–3.41.
    pub mass: f64,
    /// Where its inertia enters M̂ (eq. 3.40), besides its weight ĝ.
    pub inertia: PayloadInertia,
    /// g_1(θ) (eq. 3.38): the joint torques that hold a unit mass at the contact, from
    /// [`payload_regressor`](super::estimator::payload_regressor) with a = 0.
    pub unit_weight: SVector<f64, 7>,
}

impl ArmEval {
    /// Evaluate the arm at `state` (its kinematics, M and g at `q`), with Coriolis `coriolis`
    /// (c(θ, θ̇), or `None` to leave it out) and `payload`.
    pub fn new(state: &ModelState<7>, qd: &SVector<f64, 7>, coriolis: Option<SVector<f64, 7>>, payload: &Payload) -> Self {
        let kin = state.kinematics();
        let mut bias_robot = *state.gravity_forces();
        if let Some(c) = coriolis {
            bias_robot += c;
        }
        let mass_matrix_robot = *state.mass_matrix();
        // eq. 3.40; without the payload's inertia M̂ is M_robot (no zero multiple of J_vᵀ J_v added).
        // An estimate below zero (the filter's transient) has no inertia, so M̂ stays positive
        // definite, and one beyond what the arms lift adds no more: the estimate is read from the
        // torques, which carry this inertia's, and unbounded the two feed each other.
        let inertia_mass = payload.mass.clamp(0.0, MAX_PAYLOAD_INERTIA_KG);
        let mass_matrix = match payload.inertia {
            PayloadInertia::Vertical if inertia_mass > 0.0 => mass_matrix_robot + state.payload_mass_matrix_along(&Vector3::z()) * inertia_mass,
            PayloadInertia::Full if inertia_mass > 0.0 => mass_matrix_robot + state.payload_mass_matrix() * inertia_mass,
            _ => mass_matrix_robot,
        };
        let fingertip_velocity = se3::rotation(kin.pose_world()) * (kin.jacobian_body().fixed_rows::<3>(3) * qd);
        Self {
            q: *kin.theta(),
            qd: *qd,
            pose: *kin.pose_world(),
            jacobian_body: *kin.jacobian_body(),
            mass_matrix,
            bias: bias_robot + payload.unit_weight * payload.mass,             // eq. 3.41
            mass_matrix_robot,
            bias_robot,
            fingertip_velocity,
        }
    }

    /// The largest push (N) the fingertip can exert along `push` (world) with each joint's torque
    /// within `torque_bound` (N·m) less what the model's bias (gravity, payload, Coriolis) takes:
    /// a push f through the fingertip centre needs `f J_bᵀ [0; Rᵀ push]` of the joints. Beyond
    /// it a joint saturates and the wrist, whose torque is then short of the contact's, whips.
    pub fn push_capacity(&self, push: &Vector3<f64>, torque_bound: &[f64; 7]) -> f64 {
        let r = self.pose.fixed_view::<3, 3>(0, 0);
        let per_newton = self.jacobian_body.tr_mul(&crate::model::se3::stack(&Vector3::zeros(), &r.tr_mul(push)));
        (0..7)
            .filter(|&j| per_newton[j].abs() > 1e-9)
            .map(|j| (torque_bound[j] - self.bias[j].abs()).max(0.0) / per_newton[j].abs())
            .fold(f64::INFINITY, f64::min)
    }

    /// Fingertip centre, world frame.
    pub fn fingertip_position(&self) -> Vector3<f64> {
        se3::translation(&self.pose)
    }

    /// World-frame linear velocity of the fingertip centre: `R_sb J_v θ̇`.
    pub fn fingertip_velocity(&self) -> Vector3<f64> {
        self.fingertip_velocity
    }

    /// The quantities of the joints `dofs` (a chain of `N` of the seven).
    #[inline]
    pub fn select<const N: usize>(&self, dofs: &[usize; N]) -> ArmDynamics<N> {
        ArmDynamics {
            pose: self.pose,
            jacobian_body: SMatrix::<f64, 6, N>::from_fn(|r, c| self.jacobian_body[(r, dofs[c])]),
            mass_matrix: SMatrix::<f64, N, N>::from_fn(|r, c| self.mass_matrix[(dofs[r], dofs[c])]),
            bias: SVector::<f64, N>::from_fn(|r, _| self.bias[dofs[r]]),
            joint_velocity: SVector::<f64, N>::from_fn(|r, _| self.qd[dofs[r]]),
        }
    }
}

/// A chain's feedforward and feedback torques as 7-vectors, zero at the joints it leaves out.
#[inline]
pub fn scatter_torques<const N: usize>(r: &HybridTorques<N>, dofs: &[usize; N]) -> (SVector<f64, 7>, SVector<f64, 7>) {
    (scatter(&r.feedforward, dofs), scatter(&r.feedback, dofs))
}

/// An `N`-vector over `dofs` as a 7-vector with zeros elsewhere.
#[inline]
pub fn scatter<const N: usize>(v: &SVector<f64, N>, dofs: &[usize; N]) -> SVector<f64, 7> {
    let mut out = SVector::<f64, 7>::zeros();
    for (k, &j) in dofs.iter().enumerate() {
        out[j] = v[k];
    }
    out
}

/// Smallest singular value of a 6×N Jacobian, from the eigenvalues of `J Jᵀ`. (About 13 000
/// instructions a call; power iteration from a fixed start missed by up to 20 %, and repeated
/// squaring cost as much.)
pub fn sigma_min<const N: usize>(j: &SMatrix<f64, 6, N>) -> f64 {
    (j * j.transpose()).symmetric_eigenvalues().min().max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arm, ChainMode, LOCKED_A3_DOFS};

    /// σ_min from the eigenvalues of J Jᵀ against nalgebra's SVD, over 2000 configurations of the
    /// 7-joint and the locked-A3 arm (xorshift-seeded, joint angles within ±2 rad), and at the
    /// upright singularity.
    #[test]
    fn sigma_min_matches_the_svd() {
        let arm7 = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let arm6 = Arm::<6>::iiwa14(ChainMode::LockedA3).unwrap();
        let mut x = 0x9E37_79B9_7F4A_7C15_u64;
        let mut uniform = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let mut worst = 0.0f64;
        for _ in 0..1000 {
            let q7 = SVector::<f64, 7>::from_fn(|_, _| uniform());
            let j7 = *arm7.kinematics(&q7).jacobian_body();
            let q6 = SVector::<f64, 6>::from_fn(|_, _| uniform());
            let j6 = *arm6.kinematics(&q6).jacobian_body();
            let exact7 = j7.svd(false, false).singular_values.min();
            let exact6 = j6.svd(false, false).singular_values.min();
            for (got, exact) in [(sigma_min(&j7), exact7), (sigma_min(&j6), exact6)] {
                worst = worst.max((got - exact).abs() / exact.max(1e-3));
            }
        }
        assert!(worst < 1e-6, "worst relative error {worst:e}");
        let upright = *arm6.kinematics(&SVector::zeros()).jacobian_body();
        assert!(sigma_min(&upright) < 1e-6, "{}", sigma_min(&upright));
    }

    /// With no payload the evaluation is the arm's own model; a 2 kg payload adds 2 g_1 to the
    /// bias and, with `inertia`, 2 × the point-mass inertia to M (or its vertical part); selecting the locked-A3 chain
    /// drops row and column 3; scattering puts a chain's values back with A3 = 0.
    #[test]
    fn payload_enters_bias_and_optionally_inertia_and_selection_round_trips() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let q = SVector::<f64, 7>::from([0.3, 0.8, 0.0, -1.2, 0.1, 0.9, -0.2]);
        let qd = SVector::<f64, 7>::from([0.1, -0.2, 0.0, 0.3, 0.0, 0.1, 0.2]);
        let state = arm.state(&q);
        let kin = state.kinematics();
        let g1 = crate::control::estimator::payload_regressor(kin.jacobian_body(), kin.pose_world(), &Vector3::x(), 0.04, &Vector3::new(0.0, 0.0, 9.81));
        let none = Payload { mass: 0.0, inertia: PayloadInertia::None, unit_weight: g1 };
        let bare = ArmEval::new(&state, &qd, None, &none);
        assert_eq!(bare.mass_matrix, *state.mass_matrix());
        assert_eq!(bare.bias, *state.gravity_forces());
        let light = ArmEval::new(&state, &qd, None, &Payload { mass: 2.0, ..none });
        assert!((light.bias - bare.bias - g1 * 2.0).amax() < 1e-12);
        assert_eq!(light.mass_matrix, bare.mass_matrix, "no inertia without `inertia`");
        let heavy = ArmEval::new(&state, &qd, None, &Payload { mass: 2.0, inertia: PayloadInertia::Full, ..none });
        assert!((heavy.mass_matrix - bare.mass_matrix - state.payload_mass_matrix() * 2.0).amax() < 1e-12);
        // Along the vertical only: the kinetic energy ½ m v_z² of the contact's vertical speed.
        let hanging = ArmEval::new(&state, &qd, None, &Payload { mass: 2.0, inertia: PayloadInertia::Vertical, ..none });
        let v_z = bare.fingertip_velocity().z;
        assert!(((qd.transpose() * (hanging.mass_matrix - bare.mass_matrix) * qd)[0] - 2.0 * v_z * v_z).abs() < 1e-12);
        assert!(((qd.transpose() * (heavy.mass_matrix - bare.mass_matrix) * qd)[0] - 2.0 * bare.fingertip_velocity().norm_squared()).abs() < 1e-12);
        let six = bare.select(&LOCKED_A3_DOFS);
        assert_eq!(six.mass_matrix[(2, 2)], bare.mass_matrix[(3, 3)]);
        assert_eq!(six.joint_velocity[2], qd[3]);
        let back = scatter(&six.bias, &LOCKED_A3_DOFS);
        assert_eq!(back[2], 0.0);
        assert_eq!(back[3], bare.bias[3]);
        assert!((bare.fingertip_velocity() - se3::rotation(&bare.pose) * (bare.jacobian_body.fixed_rows::<3>(3) * qd)).norm() == 0.0);
    }
}
