//! Numerical inverse kinematics of the tip pose by damped least squares (MR §6.2 `IKinBody`,
//! with Levenberg–Marquardt damping, a step cap and joint-limit clamping): used for the pre-grasp
//! pose of the joint-space move (§4.1), not inside the control loop.

use nalgebra::{Matrix4, Matrix6, SVector, Vector6};
use thiserror::Error;

use super::arm::Arm;
use super::linalg::Cholesky;
use super::se3::{angular, is_rigid_transform, linear, pose_error, trans_inv};

/// Bounds of the adaptive damping λ².
const MIN_DAMPING2: f64 = 1e-12;
const MAX_DAMPING2: f64 = 1e6;

/// Settings of [`Arm::inverse_kinematics`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// Iteration cap.
    pub max_iterations: usize,
    /// Converged when the body-frame rotation error `‖ω_b‖` is at most this (rad)…
    pub tolerance_rotation: f64,
    /// …and the translation part `‖v_b‖` of the error twist at most this (m).
    pub tolerance_translation: f64,
    /// Initial λ of `Δθ = J_bᵀ (J_b J_bᵀ + λ² I)⁻¹ X_e`; λ² then shrinks ×¼ after every step
    /// that reduces ‖X_e‖ and grows ×4 after every one that does not (which is then not taken).
    pub damping: f64,
    /// Largest change of any joint in one iteration (rad).
    pub max_step: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self { max_iterations: 200, tolerance_rotation: 1e-9, tolerance_translation: 1e-9, damping: 0.05, max_step: 0.3 }
    }
}

/// Why inverse kinematics failed.
#[derive(Clone, Copy, Debug, Error, PartialEq)]
pub enum IkError {
    /// The iteration cap was reached (the target may be out of reach, or need a joint beyond its
    /// limit), or the step could not be computed (non-finite Jacobian): the remaining error of
    /// the best iterate.
    #[error("inverse kinematics did not converge in {iterations} iterations: error {rotation_error:.3e} rad, {translation_error:.3e} m")]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Remaining `‖ω_b‖` (rad).
        rotation_error: f64,
        /// Remaining `‖v_b‖` (m).
        translation_error: f64,
    },
    /// The target is not a rigid transform, or the seed or options are not finite.
    #[error("inverse kinematics input is invalid (target not rigid, or non-finite seed or options)")]
    InvalidInput,
}

impl<const N: usize> Arm<N> {
    /// Joint angles, within the position limits, that put the tip at `target` (`T_sd`, in the
    /// base frame {s}), starting from `seed` (clamped into the limits).
    ///
    /// Each iteration takes the body-frame error `X_e = log(T_sb⁻¹ T_sd)` (eq. 3.23) and tries
    /// `Δθ = J_bᵀ (J_b J_bᵀ + λ² I)⁻¹ X_e`, scaled down to `max_step`, with θ clamped into the
    /// limits; see [`IkOptions::damping`] for the adaptation of λ. For the 7-DoF arm this is the
    /// minimum-norm step: the redundancy is resolved near the seed.
    ///
    /// # Errors
    /// [`IkError::NotConverged`] if the tolerances are not met within `max_iterations`;
    /// [`IkError::InvalidInput`] for a non-rigid target or non-finite seed.
    pub fn inverse_kinematics(
        &self,
        target: &Matrix4<f64>,
        seed: &SVector<f64, N>,
        options: &IkOptions,
    ) -> Result<SVector<f64, N>, IkError> {
        let finite = seed.iter().chain([options.damping, options.max_step].iter()).all(|x| x.is_finite());
        if !finite || !is_rigid_transform(target, 1e-9) {
            return Err(IkError::InvalidInput);
        }
        let converged = |e: &Vector6<f64>| {
            angular(e).norm() <= options.tolerance_rotation && linear(e).norm() <= options.tolerance_translation
        };
        let mut damping2 = options.damping * options.damping;
        let mut theta = self.limits.clamp_position(seed);
        let mut kin = self.kinematics(&theta);
        let mut error = pose_error(kin.pose(), target);
        for _ in 0..options.max_iterations {
            if converged(&error) {
                return Ok(theta);
            }
            let jb = kin.jacobian_body();
            let a: Matrix6<f64> = jb * jb.transpose() + Matrix6::identity() * damping2;
            let Some(factor) = Cholesky::new(&a) else {
                break;
            };
            let mut step = jb.transpose() * factor.solve(&error);
            let largest = step.amax();
            if largest > options.max_step {
                step *= options.max_step / largest;
            }
            let candidate = self.limits.clamp_position(&(theta + step));
            let candidate_kin = self.kinematics(&candidate);
            let candidate_error = pose_error(candidate_kin.pose(), target);
            // Levenberg–Marquardt: keep a step that reduces the error and trust the model more;
            // otherwise damp harder and retry from the same θ.
            if candidate_error.norm() < error.norm() {
                (theta, kin, error) = (candidate, candidate_kin, candidate_error);
                damping2 = (damping2 * 0.25).max(MIN_DAMPING2);
            } else {
                damping2 = (damping2 * 4.0).min(MAX_DAMPING2);
            }
        }
        if converged(&error) {
            return Ok(theta);
        }
        Err(IkError::NotConverged {
            iterations: options.max_iterations,
            rotation_error: angular(&error).norm(),
            translation_error: linear(&error).norm(),
        })
    }

    /// [`inverse_kinematics`](Self::inverse_kinematics) for a target `T_world_d` in the world
    /// frame: `T_sd = T_world_base⁻¹ T_world_d`.
    ///
    /// # Errors
    /// As [`inverse_kinematics`](Self::inverse_kinematics).
    pub fn inverse_kinematics_world(
        &self,
        target_world: &Matrix4<f64>,
        seed: &SVector<f64, N>,
        options: &IkOptions,
    ) -> Result<SVector<f64, N>, IkError> {
        self.inverse_kinematics(&(trans_inv(&self.base) * target_world), seed, options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::reference::{random_theta, random_vector};
    use crate::model::se3::{rpy_to_rotation, transform};
    use crate::model::ChainMode;
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn converges_for_reachable_targets<const N: usize>(arm: &Arm<N>, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let options = IkOptions::default();
        for k in 0..50 {
            // A reachable target: FK of a configuration comfortably inside the limits.
            let solution = random_theta(arm, &mut rng) * 0.8;
            let target = arm.forward_kinematics(&solution);
            let start = solution + random_vector::<N>(&mut rng, 0.3);
            let theta = arm.inverse_kinematics(&target, &start, &options).unwrap_or_else(|e| panic!("case {k}: {e}"));
            assert!(arm.limits().contains_position(&theta));
            let err = pose_error(&arm.forward_kinematics(&theta), &target);
            assert!(angular(&err).norm() <= 1e-9 && linear(&err).norm() <= 1e-9, "case {k}: {err}");
        }
    }

    #[test]
    fn ik_converges_for_reachable_targets() {
        converges_for_reachable_targets(&Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa"), 40);
        converges_for_reachable_targets(&Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa"), 41);
    }

    #[test]
    fn ik_reaches_a_pre_grasp_pose_in_the_world_frame_for_arm_2() {
        // Arm 2 at x = +0.75 turned by π; fingertip at (0.2, −0.4, 0.3) in the world, pushing −x:
        // the tip z axis (the flange axis) along world −x.
        let base = transform(&rpy_to_rotation(0.0, 0.0, PI), &Vector3::new(0.75, 0.0, 0.0));
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_base_pose(&base).expect("rigid");
        let r = rpy_to_rotation(0.0, -PI / 2.0, 0.0);
        assert!((r * Vector3::z() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        let target = transform(&r, &Vector3::new(0.2, -0.4, 0.3));
        let seed = SVector::<f64, 7>::from_column_slice(&[0.0, 0.7, 0.0, -1.5, 0.0, 0.9, 0.0]);
        let theta = arm.inverse_kinematics_world(&target, &seed, &IkOptions::default()).expect("reachable");
        let reached = arm.forward_kinematics_world(&theta);
        assert!((reached - target).amax() < 1e-8, "{reached}");
    }

    #[test]
    fn ik_reports_failure_for_an_unreachable_target() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let target = transform(&rpy_to_rotation(0.0, 0.0, 0.0), &Vector3::new(2.0, 0.0, 0.5));
        let seed = SVector::<f64, 7>::from_column_slice(&[0.0, 0.7, 0.0, -1.5, 0.0, 0.9, 0.0]);
        match arm.inverse_kinematics(&target, &seed, &IkOptions::default()) {
            Err(IkError::NotConverged { iterations, translation_error, .. }) => {
                assert_eq!(iterations, 200);
                // The iiwa reaches ~1.3 m from its shoulder: at least ~0.5 m short.
                assert!(translation_error > 0.4, "{translation_error}");
            }
            other => panic!("expected NotConverged, got {other:?}"),
        }
        let mut bad = target;
        bad[(0, 0)] = 3.0;
        assert_eq!(arm.inverse_kinematics(&bad, &seed, &IkOptions::default()), Err(IkError::InvalidInput));
    }

    #[test]
    fn ik_fails_when_the_target_needs_a_joint_beyond_its_limit() {
        // With spherical shoulder and wrist, the shoulder–wrist distance fixes |θ₄|: a pose made
        // with θ₄ = 2.3 > 2.0944 is reachable only outside the limits; one with θ₄ = 2.0 is not.
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let seed = SVector::<f64, 7>::from_column_slice(&[0.1, 0.2, 0.0, 1.7, 0.0, 0.3, 0.0]);
        let pose = |a4: f64| arm.forward_kinematics(&SVector::<f64, 7>::from_column_slice(&[0.1, 0.3, 0.0, a4, 0.0, 0.2, 0.0]));
        let options = IkOptions::default();
        let inside = arm.inverse_kinematics(&pose(2.0), &seed, &options).expect("within limits");
        assert!(arm.limits().contains_position(&inside));
        assert!(matches!(arm.inverse_kinematics(&pose(2.3), &seed, &options), Err(IkError::NotConverged { .. })));
    }
}
