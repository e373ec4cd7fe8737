//! Hybrid force/position control in task space (thesis §3.3, eqs. 3.21–3.31; Lynch & Park,
//! *Modern Robotics*, eq. 11.61), for one arm.
//!
//! ```text
//! τ = J_bᵀ ( P(θ) Λ(θ) (V̇_d + K_p X_e + K_i ∫X_e + K_d V_e)                     eq. 3.29
//!          + (I − P(θ)) (F_d + K_fp F_e + K_fi ∫F_e) )                          eq. 3.30
//!     + η-term: g(θ) [+ c(θ, θ̇)]                                               eq. 3.31
//!     [+ null-space posture torque, 7-DoF arms only]
//! ```
//!
//! Everything is in the fingertip (body) frame, twists `[ω; v]`, wrenches `[m; f]`, and the gain
//! vectors act element-wise in the same order. The constraint is one row: the fingertip may not
//! move along the push direction `d` (a world unit vector, ±x), so in the body frame
//! `A_b = [0 0 0 (Rᵀd)ᵀ]` (eq. 3.27 with the rotation transposed: the thesis multiplies by
//! `R_sb`, but body-frame components of a world vector are `R_sbᵀ d`).
//!
//! `Λ⁻¹ = J_b M⁻¹ J_bᵀ` is used in every formula, which needs no inverse of `J_b` and is the
//! dynamically consistent task-space inertia for the square 6-DoF arm (where it equals
//! `J_b⁻ᵀ M J_b⁻¹`, eq. 3.21) and for the redundant 7-DoF arm alike. With a square `J_b`,
//! `J_bᵀ η = g` (eq. 3.22), so the η-term is added in joint space as `g` directly.

use nalgebra::{Matrix4, Matrix6, SMatrix, SVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::model::{Cholesky, gram, se3};

/// Gains of the hybrid controller. Vectors are in twist order `[ω; v]`: the first three act on
/// orientation, the last three on position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HybridGains {
    /// K_p, `[ω; v]` order (1/s²). Thesis (§4.2.1): orientation 10000, position 1000.
    pub kp: [f64; 6],
    /// K_i, `[ω; v]` order (1/s³). Thesis: 100.
    pub ki: [f64; 6],
    /// K_d, `[ω; v]` order (1/s). Thesis: 20.
    pub kd: [f64; 6],
    /// K_fp, proportional force gain (1). Thesis: 5.
    pub kfp: f64,
    /// K_fi, integral force gain (1/s). Thesis: 1 (fig. 4.4) or 20 (fig. 4.5).
    pub kfi: f64,
    /// Damping of the fingertip's velocity along the push direction, inside the force part
    /// (N·s/m). Not in the thesis (0 there); it softens the impact at first contact.
    pub force_damping: f64,
    /// Bound on each component of ∫X_e (anti-windup; rad·s or m·s).
    pub integral_limit: f64,
    /// Bound on |∫F_e| (anti-windup; N·s).
    pub force_integral_limit: f64,
    /// A fingertip can only push: the force integral may take the desired push back to zero
    /// but not below, K_fi ∫F_e ≥ −F_d (not in the thesis).
    pub unilateral_force: bool,
    /// Bound on the A3 hold's gain, as a multiple of A3's inertia with the chain's joints free
    /// (the Schur complement S = M₃₃ − M₃₆ M₆⁻¹ M₆₃); 0: the hold scales its PD by M₃₃ (not in
    /// the thesis). The chain turns the hold's torque into an A3 acceleration M₃₃/S times the
    /// PD's, and S falls toward 0 where A2 → 0 makes A1 and A3 coaxial.
    pub a3_hold_ratio: f64,
    /// The A3 hold's feedforward carries A3's share of the fingertip's push on the parcel,
    /// J_b,3ᵀ A_b f with f the measured normal force, and leaves the push out of the chain's
    /// acceleration it reacts to: the parcel holds the push (not in the thesis).
    pub a3_contact_reaction: bool,
}

impl HybridGains {
    /// The gains printed in thesis §4.2.1, read in twist order.
    pub const THESIS: Self = Self {
        kp: [10000.0, 10000.0, 10000.0, 1000.0, 1000.0, 1000.0],
        ki: [100.0; 6],
        kd: [20.0; 6],
        kfp: 5.0,
        kfi: 1.0,
        force_damping: 0.0,
        integral_limit: 1.0,
        force_integral_limit: 1000.0,
        unilateral_force: false,
        a3_hold_ratio: 0.0,
        a3_contact_reaction: false,
    };
}

impl Default for HybridGains {
    /// This project's gains, tuned for a 240 Hz zero-order-hold loop on a stiff contact.
    ///
    /// * Motion: ω_n = 40 rad/s, ζ = 0.8 in every direction but the spin about the tool axis
    ///   (body z): there the model sees only A7 and the tool (about 1e-3 kg·m²), while the real
    ///   load includes the parcel through torsional friction, so that axis gets ω_n = 100 rad/s,
    ///   ζ = 0.8 (with the common gains the spin error reaches 0.3 rad and turns the parcel by
    ///   16° about the contact axis). The thesis's orientation gain
    ///   (ω_n = 100 rad/s, ζ = 0.1) is unstable at 240 Hz once the zero-order hold's half-step
    ///   delay is counted: its wrist oscillates at the Nyquist frequency within 0.5 s.
    /// * Force: with a one-step delay, proportional force feedback on a stiff contact has a
    ///   discrete pole at −K_fp, so K_fp must stay below 1 (the thesis's 5 bounces the fingertip
    ///   off the parcel); the integral term does the tracking (K_fi = 60: the measured push stays
    ///   within 4 % of the desired one through a 5 kg carry, against 11 % with the thesis's 20),
    ///   and damping along the push softens the first contact.
    /// * A3 hold: its PD (joint K_d h = 1/6) rings at the Nyquist frequency once M₃₃/S passes
    ///   about 12 (13.6 near A2 = 0.15 in thesis episode 1963, seed 1); along the campaigns'
    ///   carries M₃₃/S is about 5 at the median, so a bound of 8 acts only near that singularity.
    fn default() -> Self {
        Self {
            kp: [1600.0, 1600.0, 10000.0, 1600.0, 1600.0, 1600.0],
            ki: [400.0; 6],
            kd: [64.0, 64.0, 160.0, 64.0, 64.0, 64.0],
            kfp: 0.5,
            kfi: 60.0,
            force_damping: 150.0,
            integral_limit: 0.02,
            force_integral_limit: 2.0,
            unilateral_force: true,
            a3_hold_ratio: 8.0,
            a3_contact_reaction: true,
        }
    }
}

/// Integrator state of one arm's hybrid controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HybridState {
    /// ∫X_e dt over the unconstrained directions (body frame).
    #[serde(with = "super::serde_matrix")]
    pub pose_integral: Vector6<f64>,
    /// ∫(f_d − f_measured) dt along the push direction (N·s).
    pub force_integral: f64,
}

impl HybridState {
    /// Reset both integrators (on a phase change).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// The robot model quantities at the current state, for one arm with `N` joints.
#[derive(Clone, Copy, Debug)]
pub struct ArmDynamics<const N: usize> {
    /// Fingertip pose in the world, T_sb.
    pub pose: Matrix4<f64>,
    /// Body Jacobian J_b (6×N, rows `[ω; v]`).
    pub jacobian_body: SMatrix<f64, 6, N>,
    /// Mass matrix M(θ) (with the estimated payload, eq. 3.40, when adaptive).
    pub mass_matrix: SMatrix<f64, N, N>,
    /// Joint-space bias: g(θ) (eq. 3.41 with payload), plus c(θ, θ̇) when Coriolis is on.
    pub bias: SVector<f64, N>,
    /// Joint velocities θ̇.
    pub joint_velocity: SVector<f64, N>,
}

/// What one arm is asked to do.
#[derive(Clone, Copy, Debug)]
pub struct HybridTarget {
    /// Desired fingertip pose T_sd (world).
    pub pose: Matrix4<f64>,
    /// Desired twist V_d in the desired frame.
    pub twist: Vector6<f64>,
    /// Desired twist rate V̇_d in the desired frame.
    pub twist_rate: Vector6<f64>,
    /// Push direction d (world unit vector), or `None` for pure motion control (A = 0).
    pub push_direction: Option<Vector3<f64>>,
    /// Desired push force along d (N, ≥ 0).
    pub force: f64,
    /// Measured normal force at the fingertip (N, ≥ 0).
    pub measured_force: f64,
    /// A moment the fingertip exerts on the parcel through torsional friction, body frame
    /// (N·m); added to the feedback wrench.
    pub moment: Vector3<f64>,
}

/// Joint torques of one arm, split as in thesis §4.2.4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridTorques<const N: usize> {
    /// τ = τ_ff + τ_fb (+ null-space torque, included in τ only).
    pub total: SVector<f64, N>,
    /// Feedforward: `J_bᵀ(P Λ V̇_d + (I−P) F_d) + g`.
    pub feedforward: SVector<f64, N>,
    /// Feedback: `J_bᵀ(P Λ (K_p X_e + K_i ∫X_e + K_d V_e) + (I−P)(K_fp F_e + K_fi ∫F_e))`.
    pub feedback: SVector<f64, N>,
    /// X_e, the twist from the current to the desired fingertip frame (body frame).
    pub pose_error: Vector6<f64>,
    /// The constraint row A_b of the push (eq. 3.27), `None` off the face.
    pub constraint: Option<Vector6<f64>>,
}

/// Failure of the hybrid controller's linear algebra.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum HybridError {
    #[error("the mass matrix is not positive definite")]
    MassMatrixNotPositiveDefinite,
    #[error("the task-space inertia is singular (arm at a singularity)")]
    Singular,
}

/// The one-row constraint `A_b` for push direction `d` at fingertip rotation `R` (eq. 3.27).
pub fn constraint_body(rotation: &nalgebra::Matrix3<f64>, push_direction: &Vector3<f64>) -> Vector6<f64> {
    let d_body = rotation.transpose() * push_direction;
    Vector6::new(0.0, 0.0, 0.0, d_body.x, d_body.y, d_body.z)
}

/// `P = I − Aᵀ (A Λ⁻¹ Aᵀ)⁻¹ A Λ⁻¹` for a single constraint row `a` (eq. 3.28), kept as its
/// rank-one parts: `P = I − a bᵀ` with `b = Λ⁻¹ Aᵀ / (A Λ⁻¹ Aᵀ)`.
pub struct MotionProjection {
    a: Vector6<f64>,
    b: Vector6<f64>,
}

impl MotionProjection {
    pub fn new(a: &Vector6<f64>, lambda_inv: &Matrix6<f64>) -> Self {
        let li_at = lambda_inv * a; // Λ⁻¹ Aᵀ (Λ⁻¹ is symmetric)
        Self { a: *a, b: li_at / a.dot(&li_at) }
    }

    /// `P w`, without forming P.
    pub fn apply(&self, w: &Vector6<f64>) -> Vector6<f64> {
        w - self.a * self.b.dot(w)
    }

    /// P itself.
    pub fn matrix(&self) -> Matrix6<f64> {
        Matrix6::identity() - self.a * self.b.transpose()
    }
}

/// P of eq. 3.28 as a matrix, see [`MotionProjection`].
pub fn motion_projection(a: &Vector6<f64>, lambda_inv: &Matrix6<f64>) -> Matrix6<f64> {
    MotionProjection::new(a, lambda_inv).matrix()
}

/// One step of the hybrid force/position controller for one arm (eqs. 3.29–3.31), with
/// `mass_factor` the Cholesky factor of `arm.mass_matrix`.
///
/// `posture` is an optional joint-space torque for the null space of `J_b` (only has an effect
/// when `N > 6`); it is projected with the dynamically consistent null-space projector
/// `I − J_bᵀ J̄ᵀ`, `J̄ = M⁻¹ J_bᵀ Λ`.
///
/// # Errors
/// If `J_b M⁻¹ J_bᵀ` is singular.
pub fn hybrid_torques<const N: usize>(
    gains: &HybridGains,
    state: &mut HybridState,
    arm: &ArmDynamics<N>,
    mass_factor: &Cholesky<N>,
    target: &HybridTarget,
    posture: Option<&SVector<f64, N>>,
    h: f64,
) -> Result<HybridTorques<N>, HybridError> {
    let jb = &arm.jacobian_body;
    let chol = mass_factor;
    // Λ⁻¹ = J_b M⁻¹ J_bᵀ = Yᵀ Y with Y = L⁻¹ J_bᵀ (M = L Lᵀ): half the substitutions of M⁻¹ J_bᵀ.
    let y: SMatrix<f64, N, 6> = chol.solve_lower(&jb.transpose());
    let lambda_inv: Matrix6<f64> = gram(&y);
    // Λ is only ever applied to vectors: solves with the factor of Λ⁻¹, never its inverse.
    let lambda = Cholesky::new(&lambda_inv).ok_or(HybridError::Singular)?;

    // Pose error X_e = log(T_sb⁻¹ T_sd) and twist error V_e = Ad(T_bd) V_d − V_b.
    let t_bd = se3::relative_transform(&arm.pose, &target.pose);
    let pose_error = se3::log_se3(&t_bd);
    let twist = jb * arm.joint_velocity;
    let twist_error = se3::adjoint_mul(&t_bd, &target.twist) - twist;
    let twist_rate = se3::adjoint_mul(&t_bd, &target.twist_rate);

    let rotation = se3::rotation(&arm.pose);
    let a = target.push_direction.map(|d| constraint_body(&rotation, &d));

    // Integrate only what is controlled: the pose error off the constraint, the force error on it.
    let mut free_error = pose_error;
    if let Some(a) = &a {
        free_error -= a * a.dot(&pose_error);
    }
    let lim = gains.integral_limit;
    state.pose_integral = (state.pose_integral + free_error * h).map(|v| v.clamp(-lim, lim));

    let kp = Vector6::from(gains.kp);
    let ki = Vector6::from(gains.ki);
    let kd = Vector6::from(gains.kd);
    let motion_ff = lambda.solve(&twist_rate);
    let motion_fb = lambda.solve(&(kp.component_mul(&pose_error) + ki.component_mul(&state.pose_integral) + kd.component_mul(&twist_error)));

    let (wrench_ff, wrench_fb) = match &a {
        None => (motion_ff, motion_fb),
        Some(a) => {
            let p = MotionProjection::new(a, &lambda_inv);
            let force_error = target.force - target.measured_force;
            // A fingertip can only push: the integral may take the desired force back to zero
            // but never pull the fingertip off the face. A squeeze ramped down faster than the
            // contact relaxes winds it below that, and when the contact lets go the wound-up
            // pull drags the fingertip away at the damping's terminal speed.
            let flim = gains.force_integral_limit;
            let floor = if gains.unilateral_force && gains.kfi > 0.0 { (-target.force.max(0.0) / gains.kfi).max(-flim) } else { -flim };
            state.force_integral = (state.force_integral + force_error * h).clamp(floor, flim);
            let push_speed = a.dot(&twist);
            let f_fb = gains.kfp * force_error + gains.kfi * state.force_integral - gains.force_damping * push_speed;
            // (I − P) F = F for F along Aᵀ, so the force part needs no projection.
            (p.apply(&motion_ff) + a * target.force, p.apply(&motion_fb) + a * f_fb)
        }
    };

    let feedforward = jb.tr_mul(&wrench_ff) + arm.bias;
    let feedback = jb.tr_mul(&(wrench_fb + se3::stack(&target.moment, &Vector3::zeros())));
    let mut total = feedforward + feedback;
    if let Some(tau0) = posture {
        // Dynamically consistent null-space projection: (I − J_bᵀ J̄ᵀ) τ0, J̄ = M⁻¹ J_bᵀ Λ.
        let m_inv_jt = chol.solve_lower_transpose(&y);
        total += tau0 - jb.tr_mul(&lambda.solve(&m_inv_jt.tr_mul(tau0)));
    }
    Ok(HybridTorques { total, feedforward, feedback, pose_error, constraint: a })
}
