//! Joint torques of one arm from its target: joint space (the move to the pre-grasp, §4.1),
//! task space (the hybrid law of [`hybrid`](super::hybrid) on the chain's joints: the thesis's
//! six with A3 held, or all seven with a posture task in the null space), or hold (gravity
//! compensation and damping, after a failure).

use nalgebra::{SMatrix, SVector, Vector3, Vector6};

use super::arm_eval::{ArmEval, scatter, scatter_torques, sigma_min as smallest_singular_value};
use super::hybrid::{HybridError, HybridState, HybridTarget, HybridTorques, hybrid_torques};
use super::joint_space::{computed_torque, joint_reference};
use super::params::Params;
use super::timing::joint_rate;
use crate::model::{ChainMode, Cholesky, FULL7_DOFS, LOCKED_A3_DOFS, se3};

/// Index of A3.
const A3: usize = 2;

/// One arm's torques, split as in thesis §4.2.4, and what the task-space law reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmTorques {
    pub feedforward: SVector<f64, 7>,
    pub feedback: SVector<f64, 7>,
    /// The pose error X_e `[ω; v]` and the task Jacobian's smallest singular value, in task
    /// space only.
    pub pose_error: Option<Vector6<f64>>,
    pub sigma_min: Option<f64>,
}

impl ArmTorques {
    fn joint_space((feedforward, feedback): (SVector<f64, 7>, SVector<f64, 7>)) -> Self {
        Self { feedforward, feedback, pose_error: None, sigma_min: None }
    }
}

/// The quintic joint-space move from `start` to `goal` over `duration`, at `since` into it:
/// computed-torque PD with the model of `eval`.
pub fn joint_space_torques(params: &Params, eval: &ArmEval, start: &SVector<f64, 7>, goal: &SVector<f64, 7>, since: f64, duration: f64) -> ArmTorques {
    let reference = joint_reference(start, goal, since, duration);
    ArmTorques::joint_space(computed_torque(&params.joint, &eval.mass_matrix, &eval.bias, &eval.q, &eval.qd, &reference))
}

/// The wrist joints the speed shield brakes, A5–A7.
const WRIST: std::ops::Range<usize> = 4..7;

/// The speed shield's torque (joint space, feedback): a wrist joint A5–A7 past
/// `limits.wrist_shield_onset` of its datasheet speed `velocity` is braked by
/// `limits.wrist_shield_gain` times the torque that takes the excess out in one step `h` on the
/// model's own inertia, `(M̂⁻¹)_jj⁻¹ · excess / h`. The wrist carries only the tool, but a parcel
/// turning or settling between the fingertips, or a contact letting go, drives it through the
/// contact's friction with an inertia the model does not see, and A7 passed its datasheet speed
/// within a tenth of a second (hence the gain above one; where the real inertia is the model's,
/// the one-step-delayed brake overshoots past a gain of one, as in docs/pybullet.md's 960 Hz
/// table). One-sided: below the onset it is zero.
/// The joints A1–A4 are left to the plan and the carry's governor: their timed moves ride near
/// their bounds, and braking them there took the move off its reference (A6 then whipped). The
/// controller applies it only while the fingertips touch the parcel.
pub fn wrist_speed_shield(limits: &crate::control::TimingLimits, velocity: &SVector<f64, 7>, eval: &ArmEval, h: f64) -> SVector<f64, 7> {
    let mut tau = SVector::zeros();
    if limits.wrist_shield_onset >= 1.0 {
        return tau;
    }
    let excess = |j: usize| eval.qd[j].abs() - limits.wrist_shield_onset * velocity[j];
    if WRIST.clone().all(|j| excess(j) <= 0.0) {
        return tau;
    }
    let Some(factor) = Cholesky::new(&eval.mass_matrix) else { return tau };
    for j in WRIST {
        if excess(j) > 0.0 {
            // (M̂⁻¹)_jj = |L⁻¹ e_j|².
            let y = factor.solve_lower(&SVector::<f64, 7>::ith(j, 1.0));
            tau[j] = -eval.qd[j].signum() * limits.wrist_shield_gain * excess(j) / (y.norm_squared() * h);
        }
    }
    tau
}

/// The joint speeds (rad/s, all seven; zero at the joints the chain leaves out) that turn the
/// tool of `eval` at 1 rad/s about the world axis `axis` through the fingertip's centre, the
/// body twist `V_b = [Rᵀ a; 0]`: `θ̇ = J_b⁻¹ V_b` on the locked-A3 chain, the least-norm
/// `J_bᵀ (J_b J_bᵀ)⁻¹ V_b` on all seven. `None` at a singular chain.
pub fn unit_turn_joint_speeds(chain: ChainMode, eval: &ArmEval, axis: &Vector3<f64>) -> Option<SVector<f64, 7>> {
    joint_rate(chain, &eval.jacobian_body, &se3::stack(&se3::rotation(&eval.pose).tr_mul(axis), &Vector3::zeros()))
}

/// The fastest both tools may turn together about the grasp `axis` (rad/s) with no joint of
/// either arm taking more than `fraction` of its datasheet speed `velocity` for the turn alone
/// ([`unit_turn_joint_speeds`]: the J_b⁻¹ of eq. 3.21 on a twist). Near the wrist's singularity
/// (A6 near 0, A5 and A7 on one line) a turn across the two axes costs A5 and A7 about 1/sin A6
/// each: the wrists' levelling at its own rate drove them past their speed there (`thesis`
/// episodes 952 and 1693 at seed 1). A singular chain gives 0; a `fraction` of 0, no bound.
pub fn level_turn_rate_bound(chain: ChainMode, evals: [&ArmEval; 2], axis: &Vector3<f64>, velocity: &SVector<f64, 7>, fraction: f64) -> f64 {
    if fraction <= 0.0 {
        return f64::INFINITY;
    }
    let mut bound = f64::INFINITY;
    for eval in evals {
        let Some(per_turn) = unit_turn_joint_speeds(chain, eval, axis) else { return 0.0 };
        for j in 0..7 {
            if per_turn[j].abs() > 1e-12 {
                bound = bound.min(fraction * velocity[j] / per_turn[j].abs());
            }
        }
    }
    bound
}

/// Gravity compensation and joint damping: what a failed episode holds the arms with.
pub fn hold_torques(params: &Params, eval: &ArmEval) -> ArmTorques {
    ArmTorques::joint_space((eval.bias, -(eval.mass_matrix * eval.qd) * params.joint.kd))
}

/// The hybrid force/position law (eqs. 3.29–3.31) toward `target` on the chain of
/// `params.chain`, one Cholesky factor of the chain's M̂ for both the law and the A3
/// coupling. `posture` is the 7-DoF chain's null-space goal. `sigma_min`: whether to compute
/// the task Jacobian's smallest singular value (a diagnostic, a quarter of a step's cost; the
/// controller asks for it at a lower rate, see [`SigmaMinState`](super::controller::SigmaMinState)).
///
/// # Errors
/// If M̂ is not positive definite or the arm is singular.
pub fn task_space_torques(
    params: &Params,
    state: &mut HybridState,
    eval: &ArmEval,
    target: &HybridTarget,
    posture: &SVector<f64, 7>,
    h: f64,
    sigma_min: bool,
) -> Result<ArmTorques, HybridError> {
    let gains = &params.hybrid;
    let sigma = |j: &dyn Fn() -> f64| sigma_min.then(j);
    let j = params.joint;
    match params.chain {
        ChainMode::LockedA3 => {
            let dynamics = eval.select(&LOCKED_A3_DOFS);
            let factor = Cholesky::new(&dynamics.mass_matrix).ok_or(HybridError::MassMatrixNotPositiveDefinite)?;
            let r = hybrid_torques(gains, state, &dynamics, &factor, target, None, h)?;
            let (mut ff, mut fb) = scatter_torques(&r, &LOCKED_A3_DOFS);
            // A3 held at 0: its torque carries the reaction of the other joints' commanded
            // accelerations, M_3j θ̈_j with θ̈ = M₆⁻¹(τ₆ − b₆ − J₆ᵀ W), so that A3 does not move
            // even above the PD's bandwidth (a PD alone lets the arm's effective inertia drop by
            // the A3 coupling, and the 240 Hz loop then rings), and its share J_3ᵀ W of the
            // fingertip's push W on the parcel, which the parcel holds and no joint accelerates
            // by; plus a PD on its residual angle.
            let push = contact_push(gains, &r, target);
            let qdd = scatter(&factor.solve(&(r.total - dynamics.bias - dynamics.jacobian_body.tr_mul(&push))), &LOCKED_A3_DOFS);
            ff[A3] = eval.bias[A3] + (eval.mass_matrix.row(A3) * qdd)[0] + eval.jacobian_body.column(A3).dot(&push);
            fb[A3] = a3_hold_inertia(&eval.mass_matrix, &factor, gains.a3_hold_ratio) * (-j.kp * eval.q[A3] - j.kd * eval.qd[A3]);
            Ok(ArmTorques { feedforward: ff, feedback: fb, pose_error: Some(r.pose_error), sigma_min: sigma(&|| smallest_singular_value(&dynamics.jacobian_body)) })
        }
        ChainMode::Full7 => {
            let dynamics = eval.select(&FULL7_DOFS);
            let factor = Cholesky::new(&dynamics.mass_matrix).ok_or(HybridError::MassMatrixNotPositiveDefinite)?;
            let posture_torque = eval.mass_matrix * ((posture - eval.q) * j.kp - eval.qd * j.kd);
            let r = hybrid_torques(gains, state, &dynamics, &factor, target, Some(&posture_torque), h)?;
            let (ff, _) = scatter_torques(&r, &FULL7_DOFS);
            Ok(ArmTorques { feedforward: ff, feedback: r.total - ff, pose_error: Some(r.pose_error), sigma_min: sigma(&|| smallest_singular_value(&dynamics.jacobian_body)) })
        }
    }
}

/// The fingertip's push on the parcel as a body wrench, W = A_b f with A_b the hybrid law's
/// constraint row `r.constraint` and f the measured normal force (0 off the face, and with
/// `hybrid.a3_contact_reaction` off).
fn contact_push<const N: usize>(gains: &super::hybrid::HybridGains, r: &HybridTorques<N>, target: &HybridTarget) -> Vector6<f64> {
    match r.constraint {
        Some(a) if gains.a3_contact_reaction => a * target.measured_force,
        _ => Vector6::zeros(),
    }
}

/// A3's inertia with the locked chain's joints free to move, S = M₃₃ − M₃₆ M₆⁻¹ M₆₃ (the Schur
/// complement of the chain's M₆ in M), from `chain`, the chain's Cholesky factor.
fn a3_free_chain_inertia(m: &SMatrix<f64, 7, 7>, chain: &Cholesky<6>) -> f64 {
    let coupling = SVector::<f64, 6>::from_fn(|i, _| m[(LOCKED_A3_DOFS[i], A3)]);
    m[(A3, A3)] - coupling.dot(&chain.solve(&coupling))
}

/// The inertia that scales the A3 hold's PD: M₃₃, at most `ratio` times
/// [`a3_free_chain_inertia`] (`ratio` 0: M₃₃). The PD's torque accelerates A3 by M₃₃/S times
/// what it asks, so bounding the scale bounds the loop's gain near the A1–A3 alignment.
fn a3_hold_inertia(m: &SMatrix<f64, 7, 7>, chain: &Cholesky<6>, ratio: f64) -> f64 {
    if ratio > 0.0 { m[(A3, A3)].min(ratio * a3_free_chain_inertia(m, chain)) } else { m[(A3, A3)] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::arm_eval::{Payload, PayloadInertia};
    use crate::model::Arm;
    use nalgebra::Vector3;

    fn eval_at(q: [f64; 7], qd: [f64; 7]) -> ArmEval {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let state = arm.state(&SVector::from(q));
        let payload = Payload { mass: 0.0, inertia: PayloadInertia::None, unit_weight: SVector::zeros() };
        ArmEval::new(&state, &SVector::from(qd), None, &payload)
    }

    /// Below the onset the shield is zero; past it a wrist joint alone is braked so that the
    /// model's own inertia would lose `gain` times the excess in one step; A1–A4 never.
    #[test]
    fn the_speed_shield_brakes_only_a_wrist_joint_past_its_onset() {
        let limits = crate::control::TimingLimits::default();
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let v = arm.limits().velocity;
        let q = [0.2, 0.7, 0.0, -1.3, 0.3, 1.0, 0.2];
        let h = 1.0 / 240.0;
        let below = eval_at(q, v.map(|l| 0.79 * l).into());
        assert_eq!(wrist_speed_shield(&limits, &v, &below, h), SVector::<f64, 7>::zeros());
        // A4 at its full speed and A7 at 90 % of its own: only A7 is braked.
        let mut qd = [0.0; 7];
        (qd[3], qd[6]) = (v[3], -0.9 * v[6]);
        let e = eval_at(q, qd);
        let tau = wrist_speed_shield(&limits, &v, &e, h);
        assert!(tau.iter().take(6).all(|&t| t == 0.0) && tau[6] > 0.0, "{tau:?}");
        let dqd = Cholesky::new(&e.mass_matrix).unwrap().solve(&tau) * h;
        let excess = (0.9 - limits.wrist_shield_onset) * v[6];
        assert!((dqd[6] - limits.wrist_shield_gain * excess).abs() < 1e-9 * v[6], "{} {}", dqd[6], limits.wrist_shield_gain * excess);
        let off = crate::control::TimingLimits { wrist_shield_onset: 1.0, ..limits };
        assert_eq!(wrist_speed_shield(&off, &v, &e, h), SVector::<f64, 7>::zeros(), "1 switches it off");
    }

    /// The joint speeds of a unit turn turn the tool at 1 rad/s about the axis through the
    /// fingertip (its velocity stays 0); at the bound the fastest joint runs at `fraction` of its
    /// speed; toward A6 = 0 the bound falls about as sin A6; a fraction of 0 is no bound.
    #[test]
    fn the_levelling_turn_is_bounded_by_its_joint_speeds_and_falls_toward_the_wrist_singularity() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let v = arm.limits().velocity;
        let axis = Vector3::new(1.0, 0.0, 0.0);
        let at = |a6: f64| eval_at([0.2, 0.7, 0.0, -1.3, 0.3, a6, 0.2], [0.0; 7]);
        for chain in [ChainMode::LockedA3, ChainMode::Full7] {
            let e = at(1.0);
            let per_turn = unit_turn_joint_speeds(chain, &e, &axis).unwrap();
            let twist = e.jacobian_body * per_turn;
            let omega = se3::rotation(&e.pose) * twist.fixed_rows::<3>(0);
            assert!((omega - axis).norm() < 1e-9 && twist.fixed_rows::<3>(3).norm() < 1e-9, "{chain:?}: {twist:?}");
            let bound = level_turn_rate_bound(chain, [&e, &e], &axis, &v, 0.5);
            let fastest = (0..7).map(|j| (per_turn[j] * bound).abs() / v[j]).fold(0.0, f64::max);
            assert!((fastest - 0.5).abs() < 1e-12, "{chain:?}: {fastest}");
        }
        assert_eq!(unit_turn_joint_speeds(ChainMode::LockedA3, &at(1.0), &axis).unwrap()[2], 0.0, "A3 held");
        let bound = |a6: f64| level_turn_rate_bound(ChainMode::LockedA3, [&at(a6), &at(a6)], &axis, &v, 0.5);
        let (near, nearer) = (bound(0.2), bound(0.05));
        // Measured 0.91, 0.29 and 0.090 rad/s: from A6 = 0.2 to 0.05 the bound falls by 0.31, sin A6 by 0.25.
        assert!(near < 0.5 * bound(1.0) && nearer < 0.35 * near, "{near} {nearer} {}", bound(1.0));
        assert_eq!(level_turn_rate_bound(ChainMode::LockedA3, [&at(0.05), &at(0.05)], &axis, &v, 0.0), f64::INFINITY);
    }

    #[test]
    fn holding_is_gravity_compensation_plus_damping() {
        let e = eval_at([0.2, 0.7, 0.0, -1.3, 0.0, 1.0, 0.0], [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let t = hold_torques(&Params::default(), &e);
        assert_eq!(t.feedforward, e.bias);
        assert_eq!(t.feedback, -(e.mass_matrix * e.qd) * Params::default().joint.kd);
        assert!(t.pose_error.is_none() && t.sigma_min.is_none());
    }

    /// At the target, at rest and with no push, the task-space law is the model's bias and
    /// nothing else, on both chains; A3 gets the bias plus nothing for a zero acceleration.
    #[test]
    fn at_the_target_at_rest_the_task_space_torque_is_the_bias() {
        let q = [0.2, 0.7, 0.0, -1.3, 0.0, 1.0, 0.0];
        let e = eval_at(q, [0.0; 7]);
        let target = HybridTarget { pose: e.pose, twist: Vector6::zeros(), twist_rate: Vector6::zeros(), push_direction: None, force: 0.0, measured_force: 0.0, moment: Vector3::zeros() };
        for chain in [ChainMode::LockedA3, ChainMode::Full7] {
            let p = Params { chain, ..Params::default() };
            let mut state = HybridState::default();
            let t = task_space_torques(&p, &mut state, &e, &target, &SVector::from(q), 1.0 / 240.0, true).unwrap();
            assert!((t.feedforward + t.feedback - e.bias).amax() < 1e-9, "{chain:?}: {:?}", t.feedforward + t.feedback - e.bias);
            assert!(t.pose_error.unwrap().amax() < 1e-12);
            assert!(t.sigma_min.unwrap() > 0.03);
            // Without σ_min the torques are the same, bit for bit.
            let mut again = HybridState::default();
            let u = task_space_torques(&p, &mut again, &e, &target, &SVector::from(q), 1.0 / 240.0, false).unwrap();
            assert_eq!((u.feedforward, u.feedback, u.sigma_min), (t.feedforward, t.feedback, None));
        }
    }

    /// S is A3's inertia with the chain free: 1/(M⁻¹)₃₃. Near A2 = 0 (A1 and A3 nearly coaxial)
    /// it is a small part of M₃₃, and the hold's scale is bounded by it; elsewhere M₃₃ stands.
    #[test]
    fn the_a3_hold_is_bounded_by_a3s_inertia_with_the_chain_free() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let at = |q2: f64| {
            let m = *arm.state(&SVector::from([0.1, q2, 0.0, -1.9, -0.15, 0.93, 0.8])).mass_matrix();
            let chain = Cholesky::new(&SMatrix::<f64, 6, 6>::from_fn(|i, j| m[(LOCKED_A3_DOFS[i], LOCKED_A3_DOFS[j])])).unwrap();
            let s = a3_free_chain_inertia(&m, &chain);
            assert!((s * m.try_inverse().unwrap()[(A3, A3)] - 1.0).abs() < 1e-9, "S {s}");
            (m[(A3, A3)], s, a3_hold_inertia(&m, &chain, 8.0))
        };
        let (m33, s, hold) = at(0.15);
        assert!(m33 / s > 12.0, "M33/S {}", m33 / s);
        assert_eq!(hold, 8.0 * s);
        let (m33, s, hold) = at(0.8);
        assert!(m33 / s < 8.0, "M33/S {}", m33 / s);
        assert_eq!(hold, m33);
    }

    /// A squeeze ramped down faster than the contact relaxes measures more than it asks for;
    /// the force integral may take the push back to zero but not pull the fingertip off the
    /// face (thesis episode 17, seed 1: wound to −2 N·s, it dragged arm 2's fingertip away at
    /// 0.2 m/s once the contact let go, and A5 whipped to 1.02× its datasheet speed).
    #[test]
    fn the_force_integral_never_pulls_the_fingertip_off_the_face() {
        let q = [0.2, 0.7, 0.0, -1.3, 0.0, 1.0, 0.0];
        let e = eval_at(q, [0.0; 7]);
        let p = Params::default();
        let target = HybridTarget { pose: e.pose, twist: Vector6::zeros(), twist_rate: Vector6::zeros(), push_direction: Some(Vector3::x()), force: 10.0, measured_force: 40.0, moment: Vector3::zeros() };
        let mut state = HybridState::default();
        for _ in 0..240 {
            task_space_torques(&p, &mut state, &e, &target, &SVector::from(q), 1.0 / 240.0, false).unwrap();
        }
        assert!((state.force_integral + target.force / p.hybrid.kfi).abs() < 1e-12, "{}", state.force_integral);
        assert!(-p.hybrid.force_integral_limit < state.force_integral);
        // Without the floor (the thesis's law) it winds to the limit.
        let gains = crate::control::hybrid::HybridGains { unilateral_force: false, ..p.hybrid };
        let mut wound = HybridState::default();
        for _ in 0..240 {
            task_space_torques(&Params { hybrid: gains, ..p }, &mut wound, &e, &target, &SVector::from(q), 1.0 / 240.0, false).unwrap();
        }
        assert_eq!(wound.force_integral, -p.hybrid.force_integral_limit);
        // Pushing harder than the squeeze asks is still integrated up to the limit.
        let target = HybridTarget { measured_force: 0.0, ..target };
        for _ in 0..240 {
            task_space_torques(&p, &mut state, &e, &target, &SVector::from(q), 1.0 / 240.0, false).unwrap();
        }
        assert_eq!(state.force_integral, p.hybrid.force_integral_limit);
    }
}
