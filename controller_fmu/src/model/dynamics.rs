//! Joint-space and task-space dynamics: `τ = M(θ)θ̈ + c(θ, θ̇) + g(θ) + J_bᵀ F_tip`
//! (thesis eqs. 3.18–3.22 and 3.32–3.41; MR ch. 8 and 11.5).
//!
//! Everything is computed in the base frame {s} from the space Jacobian's columns `S_i(θ)` and
//! each body's mass, CoM `c_i(θ)` and rotational inertia `I_i(θ)` about the CoM (in {s} axes):
//! * M(θ) by the composite-rigid-body algorithm, `M_ij = S_iᵀ 𝓘ᶜ_{max(i,j)} S_j`, with `𝓘ᶜ_k` the
//!   spatial inertia in {s} of bodies k…n; the same quantity as eq. 3.33's `Σ J_ibᵀ G_i J_ib`;
//! * g(θ) from the composite masses and first moments, `g_i = −S_iᵀ [hᶜ_i × g; mᶜ_i g]`: the
//!   torque that holds the arm against gravity, `∂P/∂θ` (eq. 3.20), MuJoCo's `qfrc_bias` at θ̇ = 0;
//! * c(θ, θ̇) and inverse dynamics by recursive Newton–Euler in {s} (Featherstone's spatial form
//!   of MR §8.3, each body's wrench by Newton and Euler about its CoM), gravity entering as a
//!   base acceleration `[0; −g]`.

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};

use super::arm::{Arm, Body};
use super::error::SingularError;
use super::kinematics::Kinematics;
use super::linalg::Cholesky;
use super::se3::{ad_mul, angular, linear, stack};

/// The kinematics at θ plus the joint-space dynamics that depend on θ alone: M(θ) and g(θ).
/// Computed by [`Arm::state`]; allocation-free. The Cholesky factor of M is made only by what
/// needs it ([`solve_mass`](Self::solve_mass), [`task_space`](Self::task_space)): the
/// controller factors its own payload-augmented M̂ once per arm and step, and a second factor
/// of the bare M here was a tenth of its model time. Pass it to the arm's
/// [`inverse_dynamics`](Arm::inverse_dynamics), [`coriolis_forces`](Arm::coriolis_forces) and
/// [`forward_dynamics`](Arm::forward_dynamics) for the θ̇-dependent terms.
#[derive(Clone, Debug)]
pub struct ModelState<const N: usize> {
    kinematics: Kinematics<N>,
    link_inertia: [Matrix3<f64>; N],
    mass_matrix: SMatrix<f64, N, N>,
    gravity_forces: SVector<f64, N>,
}

/// Task-space (end-effector, body-frame) dynamics at one θ: `Λ(θ)` and `η(θ)` (eqs. 3.21–3.22).
///
/// Computed in the dynamically consistent form for any N ≥ 6:
/// `Λ = (J_b M⁻¹ J_bᵀ)⁻¹`, `J̄ᵀ = Λ J_b M⁻¹`, `η = J̄ᵀ g`. For the square, invertible J_b of the
/// 6-DoF arm these are exactly the thesis's `Λ = J_b⁻ᵀ M J_b⁻¹` and `η = J_b⁻ᵀ g`. For the 7-DoF
/// arm J_b⁻¹ does not exist; Λ is then the inertia the tip presents to a wrench (the thesis's
/// formula with J_b⁻¹ replaced by the inertia-weighted pseudo-inverse `J̄ = M⁻¹ J_bᵀ Λ`), and
/// `τ = J_bᵀ F` leaves the null-space motion free: add a null-space posture torque
/// `(I − J_bᵀ J̄ᵀ) τ₀` to hold the elbow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpace<const N: usize> {
    inertia: Matrix6<f64>,
    jacobian_inverse_transpose: SMatrix<f64, 6, N>,
    gravity: Vector6<f64>,
}

impl<const N: usize> TaskSpace<N> {
    /// Task-space dynamics from a body Jacobian, a mass matrix and joint-space gravity (or any
    /// bias, e.g. `g + c` to keep Coriolis), for instance the payload-augmented M̂ and ĝ of
    /// eqs. 3.40–3.41.
    ///
    /// # Errors
    /// [`SingularError::MassMatrix`] if M is not positive definite; [`SingularError::Jacobian`]
    /// if `J_b M⁻¹ J_bᵀ` is not (J_b rank-deficient). Near a singularity this succeeds with a
    /// huge Λ: check [`Kinematics::jacobian_body_singular_values`] first.
    pub fn new(
        jacobian_body: &SMatrix<f64, 6, N>,
        mass_matrix: &SMatrix<f64, N, N>,
        gravity_forces: &SVector<f64, N>,
    ) -> Result<Self, SingularError> {
        let mass_factor = Cholesky::new(mass_matrix).ok_or(SingularError::MassMatrix)?;
        Self::from_mass_factor(jacobian_body, &mass_factor, gravity_forces)
    }

    /// As [`new`](Self::new), from the Cholesky factor L of M (`M = L Lᵀ`).
    fn from_mass_factor(
        jacobian_body: &SMatrix<f64, 6, N>,
        mass_factor: &Cholesky<N>,
        gravity_forces: &SVector<f64, N>,
    ) -> Result<Self, SingularError> {
        // Y = L⁻¹ J_bᵀ, so J_b M⁻¹ J_bᵀ = Yᵀ Y.
        let y = mass_factor.solve_lower(&jacobian_body.transpose());
        let a: Matrix6<f64> = y.transpose() * y;
        // eq. 3.21 (dynamically consistent form): Λ = (J_b M⁻¹ J_bᵀ)⁻¹
        let inertia = Cholesky::new(&a).ok_or(SingularError::Jacobian)?.inverse();
        // J̄ = M⁻¹ J_bᵀ Λ = L⁻ᵀ Y Λ
        let jacobian_inverse_transpose = mass_factor.solve_lower_transpose(&(y * inertia)).transpose();
        // eq. 3.22
        let gravity = jacobian_inverse_transpose * gravity_forces;
        Ok(Self { inertia, jacobian_inverse_transpose, gravity })
    }

    /// `Λ(θ)`, the 6×6 task-space inertia in the tip frame, twist order [ω; v] (eq. 3.21).
    pub fn inertia(&self) -> &Matrix6<f64> {
        &self.inertia
    }

    /// `η(θ) = J̄ᵀ g(θ)`, the tip wrench [m; f] that holds the arm against gravity (eq. 3.22).
    pub fn gravity(&self) -> &Vector6<f64> {
        &self.gravity
    }

    /// `J̄ᵀ h`: any joint-space force h (e.g. `g + c`) mapped to the tip wrench; `bias(g) = η`.
    pub fn bias(&self, joint_forces: &SVector<f64, N>) -> Vector6<f64> {
        self.jacobian_inverse_transpose * joint_forces
    }

    /// `J̄ᵀ = Λ J_b M⁻¹` (6×N): the dynamically consistent inverse of `J_bᵀ`; `J_b⁻ᵀ` for N = 6.
    pub fn jacobian_inverse_transpose(&self) -> &SMatrix<f64, 6, N> {
        &self.jacobian_inverse_transpose
    }
}

impl<const N: usize> ModelState<N> {
    /// All zeros: storage for [`Arm::state_into`] to fill.
    pub fn zeros() -> Self {
        Self {
            kinematics: Kinematics::zeros(),
            link_inertia: [Matrix3::zeros(); N],
            mass_matrix: SMatrix::zeros(),
            gravity_forces: SVector::zeros(),
        }
    }

    /// The kinematics at this θ: tip pose, J_s, J_b.
    pub fn kinematics(&self) -> &Kinematics<N> {
        &self.kinematics
    }

    /// The joint angles (rad).
    pub fn theta(&self) -> &SVector<f64, N> {
        self.kinematics.theta()
    }

    /// `M(θ)`, the joint-space mass matrix (eq. 3.33), symmetric positive definite.
    pub fn mass_matrix(&self) -> &SMatrix<f64, N, N> {
        &self.mass_matrix
    }

    /// `g(θ) = ∂P/∂θ` (eq. 3.20): the joint torques that hold the arm still against gravity.
    pub fn gravity_forces(&self) -> &SVector<f64, N> {
        &self.gravity_forces
    }

    /// The lower Cholesky factor L of M = L Lᵀ (NaN for a non-finite θ, so that NaN
    /// propagates instead of a panic: M is positive definite for every finite θ).
    fn mass_factor(&self) -> Cholesky<N> {
        Cholesky::new(&self.mass_matrix).unwrap_or_else(Cholesky::nan)
    }

    /// `M(θ)⁻¹ b`, by a Cholesky factor of M (made here).
    pub fn solve_mass(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        self.mass_factor().solve(b)
    }

    /// `J_bᵀ G_p J_b` with `G_p = diag(0, 0, 0, 1, 1, 1)` (eqs. 3.35–3.36, 3.40): the mass matrix
    /// of a unit point mass at the tip, `J_vᵀ J_v` of the tip's linear body velocity.
    pub fn payload_mass_matrix(&self) -> SMatrix<f64, N, N> {
        let jv = self.kinematics.jacobian_body.fixed_rows::<3>(3);
        jv.transpose() * jv
    }

    /// The mass matrix of a unit point mass at the tip that moves with it along the world unit
    /// vector `direction` alone: `J_dᵀ J_d` with `J_d = dᵀ R J_v` the row of the tip's speed
    /// along it.
    pub fn payload_mass_matrix_along(&self, direction: &nalgebra::Vector3<f64>) -> SMatrix<f64, N, N> {
        let body = crate::model::se3::rotation(&self.kinematics.pose_world).transpose() * direction;
        let row = body.transpose() * self.kinematics.jacobian_body.fixed_rows::<3>(3);
        row.transpose() * row
    }

    /// Λ, J̄ᵀ and η of the arm alone (eqs. 3.21–3.22); see [`TaskSpace`].
    ///
    /// # Errors
    /// [`SingularError::Jacobian`] at a singularity (see [`TaskSpace::new`]).
    pub fn task_space(&self) -> Result<TaskSpace<N>, SingularError> {
        TaskSpace::from_mass_factor(&self.kinematics.jacobian_body, &self.mass_factor(), &self.gravity_forces)
    }
}

impl<const N: usize> Arm<N> {
    /// Kinematics, M(θ) and g(θ), in one pass.
    ///
    /// Never panics: M is positive definite for finite θ (construction requires every body to
    /// have positive mass and inertia); a non-finite θ gives NaN throughout.
    pub fn state(&self, theta: &SVector<f64, N>) -> ModelState<N> {
        let mut state = ModelState::zeros();
        self.state_into(theta, &mut state);
        state
    }

    /// As [`state`](Self::state), written over every field of `state`: a returned
    /// `ModelState` (2.6 kB) is copied out of the function that built it, so a caller that
    /// evaluates the model every step keeps one and passes it here.
    pub fn state_into(&self, theta: &SVector<f64, N>, state: &mut ModelState<N>) {
        let ModelState { kinematics, link_inertia, mass_matrix, gravity_forces } = state;
        self.kinematics_into(theta, kinematics);
        let js = &kinematics.jacobian_space;
        let gravity = &self.gravity_base;
        // Composite of bodies j…n about the base origin: mass, first moment, rotational inertia.
        let mut mass = 0.0;
        let mut first_moment = Vector3::zeros();
        let mut inertia = Matrix3::zeros();
        for j in (0..N).rev() {
            let m = self.bodies[j].mass;
            let c = kinematics.link_com[j];
            let rotated = rotate_inertia(&kinematics.link_rotation[j], &self.bodies[j]);
            link_inertia[j] = rotated;
            mass += m;
            first_moment += c * m;
            // Body j's inertia about the base origin (parallel axes), I_j + m (|c|² 1 − c cᵀ),
            // added to the composite's; both symmetric, so by the upper triangle, mirrored.
            let c2 = c.norm_squared();
            for a in 0..3 {
                for b in a..3 {
                    let parallel = if a == b { c2 - c[a] * c[a] } else { -c[a] * c[b] };
                    inertia[(a, b)] += rotated[(a, b)] + m * parallel;
                    inertia[(b, a)] = inertia[(a, b)];
                }
            }
            let s = js.column(j).into_owned();
            let (w, v) = (angular(&s), linear(&s));
            // 𝓘ᶜ_j S_j = [I ω + h × v; m v − h × ω]  (CRBA form of eq. 3.33)
            let f = stack(&(inertia * w + first_moment.cross(&v)), &(v * mass - first_moment.cross(&w)));
            // `0..j + 1`, not `0..=j`: an inclusive range's iterator carries a flag that the
            // loop tests at every step.
            for i in 0..j + 1 {
                let mij = js.column(i).dot(&f);
                mass_matrix[(i, j)] = mij;
                mass_matrix[(j, i)] = mij;
            }
            // eq. 3.20: g_j = −S_jᵀ [h × g; m g]
            gravity_forces[j] = -(w.dot(&first_moment.cross(gravity)) + v.dot(&(gravity * mass)));
        }
    }

    /// `M(θ)` alone (eq. 3.33); use [`state`](Self::state) when more is needed at the same θ.
    pub fn mass_matrix(&self, theta: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.state(theta).mass_matrix
    }

    /// `g(θ)` alone (eq. 3.20); use [`state`](Self::state) when more is needed at the same θ.
    pub fn gravity_forces(&self, theta: &SVector<f64, N>) -> SVector<f64, N> {
        self.state(theta).gravity_forces
    }

    /// The wrench in {s} that gives body i the twist V = [ω; v] and acceleration V̇ = [ω̇; a]
    /// of its frame, `𝓘 V̇ − ad_Vᵀ 𝓘 V`, by Newton and Euler about its CoM c:
    /// `f = m (a + ω̇ × c + ω × (v + ω × c))` (the CoM's acceleration),
    /// `I ω̇ + ω × I ω + c × f`: a third fewer products than the spatial form. Inlined: called
    /// once per joint in the RNEA.
    #[inline(always)]
    fn body_wrench(&self, state: &ModelState<N>, i: usize, twist: &Vector6<f64>, accel: &Vector6<f64>) -> Vector6<f64> {
        let c = state.kinematics.link_com[i];
        let inertia = &state.link_inertia[i];
        let (w, dw) = (angular(twist), angular(accel));
        let com_velocity = linear(twist) + w.cross(&c);
        let f = (linear(accel) + dw.cross(&c) + w.cross(&com_velocity)) * self.bodies[i].mass;
        stack(&(inertia * dw + w.cross(&(inertia * w)) + c.cross(&f)), &f)
    }

    /// Inverse dynamics by recursive Newton–Euler (MR §8.3, in {s}):
    /// `τ = M θ̈ + c(θ, θ̇) + g(θ) + J_bᵀ F_tip` for gravity `gravity_base` (in {s}; pass
    /// [`gravity_base`](Self::gravity_base) for the arm's own, zero to drop it) and `f_tip`, the
    /// wrench [m; f] the tip applies to the environment, in the tip frame {b}.
    pub fn inverse_dynamics(
        &self,
        state: &ModelState<N>,
        theta_dot: &SVector<f64, N>,
        theta_ddot: &SVector<f64, N>,
        gravity_base: &Vector3<f64>,
        f_tip: &Vector6<f64>,
    ) -> SVector<f64, N> {
        let mut tau = self.newton_euler(state, theta_dot, Some(theta_ddot), Some(gravity_base));
        tau += state.kinematics.jacobian_body.transpose() * f_tip;
        tau
    }

    /// The recursive Newton–Euler passes in {s}, the terms of a `None` θ̈ or gravity left out
    /// (not multiplied by zero): the outward pass of twists `V_i = V_{i−1} + S_i θ̇_i` and
    /// accelerations `V̇_i = V̇_{i−1} + S_i θ̈_i + ad_{V_i} S_i θ̇_i` from `V̇₀ = [0; −g]`, each
    /// body's wrench `𝓘_i V̇_i − ad_{V_i}ᵀ 𝓘_i V_i`, and the inward pass
    /// `τ_i = S_iᵀ Σ_{k ≥ i} wrench_k`.
    #[inline]
    fn newton_euler(
        &self,
        state: &ModelState<N>,
        theta_dot: &SVector<f64, N>,
        theta_ddot: Option<&SVector<f64, N>>,
        gravity_base: Option<&Vector3<f64>>,
    ) -> SVector<f64, N> {
        let js = &state.kinematics.jacobian_space;
        let mut twist = Vector6::zeros();
        let mut accel = gravity_base.map_or_else(Vector6::zeros, |g| stack(&Vector3::zeros(), &(-g)));
        let mut wrench = [Vector6::zeros(); N];
        for i in 0..N {
            let s = js.column(i).into_owned();
            twist += s * theta_dot[i];
            // Ṡ_i = ad_{V_i} S_i
            accel += ad_mul(&twist, &s) * theta_dot[i];
            if let Some(qdd) = theta_ddot {
                accel += s * qdd[i];
            }
            wrench[i] = self.body_wrench(state, i, &twist, &accel);
        }
        let mut transmitted = Vector6::zeros();
        let mut tau = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            transmitted += wrench[i];
            tau[i] = js.column(i).dot(&transmitted);
        }
        tau
    }

    /// `c(θ, θ̇)`, the Coriolis and centrifugal torques (dropped by the thesis, eq. 3.19; add them
    /// at the caller to keep them): inverse dynamics at θ̈ = 0 without gravity, whose terms are
    /// left out rather than computed as zeros.
    #[inline(never)]
    pub fn coriolis_forces(&self, state: &ModelState<N>, theta_dot: &SVector<f64, N>) -> SVector<f64, N> {
        self.newton_euler(state, theta_dot, None, None)
    }

    /// `c(θ, θ̇) + g(θ)`: MuJoCo's `qfrc_bias`.
    pub fn bias_forces(&self, state: &ModelState<N>, theta_dot: &SVector<f64, N>) -> SVector<f64, N> {
        self.newton_euler(state, theta_dot, None, Some(&self.gravity_base))
    }

    /// Forward dynamics (eq. 3.32 with Coriolis):
    /// `θ̈ = M⁻¹ (τ − c(θ, θ̇) − g(θ) − J_bᵀ F_tip)`, with the arm's gravity.
    pub fn forward_dynamics(
        &self,
        state: &ModelState<N>,
        theta_dot: &SVector<f64, N>,
        tau: &SVector<f64, N>,
        f_tip: &Vector6<f64>,
    ) -> SVector<f64, N> {
        let bias = self.bias_forces(state, theta_dot) + state.kinematics.jacobian_body.transpose() * f_tip;
        state.solve_mass(&(tau - bias))
    }
}

/// `R I Rᵀ`: a body's rotational inertia, given in its axes, in those of the frame R maps them
/// to; exactly symmetric (the upper triangle by dot products of `R I`'s rows with R's, mirrored).
/// For a diagonal I, `R I` is R with its columns scaled.
#[inline]
fn rotate_inertia(r: &Matrix3<f64>, body: &Body) -> Matrix3<f64> {
    let ri = match &body.inertia_diagonal {
        Some(d) => Matrix3::from_fn(|i, k| r[(i, k)] * d[k]),
        None => r * body.inertia,
    };
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in i..3 {
            let v = ri[(i, 0)] * r[(j, 0)] + ri[(i, 1)] * r[(j, 1)] + ri[(i, 2)] * r[(j, 2)];
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::reference::{self, random_theta, random_vector};
    use crate::model::se3::{transform, translation};
    use crate::model::{ChainMode, IIWA14_URDF};
    use nalgebra::DMatrix;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn arm7() -> Arm<7> {
        Arm::iiwa14(ChainMode::Full7).expect("iiwa")
    }

    fn arm6() -> Arm<6> {
        Arm::iiwa14(ChainMode::LockedA3).expect("iiwa")
    }

    fn rel_err<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
        (a - b).amax() / b.amax().max(1e-300)
    }

    #[test]
    fn mass_matrix_equals_eq_3_33_and_is_spd_at_1000_configs() {
        fn check<const N: usize>(arm: &Arm<N>, seed: u64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for k in 0..1000 {
                let theta = random_theta(arm, &mut rng);
                let m = *arm.state(&theta).mass_matrix();
                assert_eq!(m, m.transpose());
                assert!(m.cholesky().is_some());
                let min_eig = DMatrix::from_column_slice(N, N, m.as_slice()).symmetric_eigenvalues().min();
                assert!(min_eig > 1e-4, "config {k}: λ_min = {min_eig}");
                if k < 100 {
                    let expected = reference::mass_matrix(arm.chain(), &theta);
                    assert!(rel_err(&m, &expected) < 1e-12, "config {k}: {m} vs {expected}");
                }
            }
        }
        check(&arm7(), 20);
        check(&arm6(), 21);
    }

    #[test]
    fn gravity_is_the_gradient_of_potential_energy() {
        let arm = arm7();
        let g0 = *arm.gravity_base();
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let h = 1e-6;
        for _ in 0..100 {
            let theta = random_theta(&arm, &mut rng);
            let g = *arm.state(&theta).gravity_forces();
            let fd = SVector::<f64, 7>::from_fn(|j, _| {
                let mut plus = theta;
                plus[j] += h;
                let mut minus = theta;
                minus[j] -= h;
                (reference::potential_energy(arm.chain(), &plus, &g0)
                    - reference::potential_energy(arm.chain(), &minus, &g0))
                    / (2.0 * h)
            });
            assert!((g - fd).amax() < 1e-7, "{g} vs {fd}");
        }
    }

    #[test]
    fn gravity_sign_holds_the_arm_leaning_forward() {
        // A2 = +π/2 lays the arm along base +x; gravity pulls it further (towards +θ₂), so the
        // holding torque on A2 is negative: −9.81 Σ m_i x_i over bodies 2…7.
        let arm = arm7();
        let theta = SVector::<f64, 7>::from_column_slice(&[0.0, PI / 2.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let state = arm.state(&theta);
        let expected: f64 = (1..7)
            .map(|i| -9.81 * arm.body_masses()[i] * translation(&reference::link_frame(arm.chain(), &theta, i)).x)
            .sum();
        let g = state.gravity_forces();
        assert!(expected < -50.0, "{expected}");
        assert!((g[1] - expected).abs() < 1e-10, "{} vs {expected}", g[1]);
        // Upright: no joint loaded except by CoM offsets; A1's axis is vertical, so g₁ = 0.
        assert!(arm.gravity_forces(&SVector::zeros())[0].abs() < 1e-12);
    }

    #[test]
    fn inverse_dynamics_matches_the_textbook_body_frame_rnea() {
        fn check<const N: usize>(arm: &Arm<N>, seed: u64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let g = *arm.gravity_base();
            for _ in 0..200 {
                let theta = random_theta(arm, &mut rng);
                let qd = random_vector::<N>(&mut rng, 2.0);
                let qdd = random_vector::<N>(&mut rng, 5.0);
                let f_tip = random_vector::<6>(&mut rng, 20.0);
                let state = arm.state(&theta);
                let tau = arm.inverse_dynamics(&state, &qd, &qdd, &g, &f_tip);
                let expected = reference::inverse_dynamics(arm.chain(), &theta, &qd, &qdd, &g, &f_tip);
                assert!(rel_err(&tau, &expected) < 1e-12, "{tau} vs {expected}");
                // Its parts: M θ̈ + c + g + J_bᵀ F.
                let parts = state.mass_matrix() * qdd
                    + arm.coriolis_forces(&state, &qd)
                    + state.gravity_forces()
                    + state.kinematics().jacobian_body().transpose() * f_tip;
                assert!(rel_err(&tau, &parts) < 1e-12);
            }
        }
        check(&arm7(), 23);
        check(&arm6(), 24);
    }

    #[test]
    fn coriolis_matches_christoffel_symbols_of_the_mass_matrix() {
        let arm = arm7();
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let h = 1e-6;
        for _ in 0..20 {
            let theta = random_theta(&arm, &mut rng);
            let qd = random_vector::<7>(&mut rng, 1.5);
            let dm: Vec<SMatrix<f64, 7, 7>> = (0..7)
                .map(|k| {
                    let mut plus = theta;
                    plus[k] += h;
                    let mut minus = theta;
                    minus[k] -= h;
                    (arm.mass_matrix(&plus) - arm.mass_matrix(&minus)) / (2.0 * h)
                })
                .collect();
            // C_ij = ½ Σ_k (∂M_ij/∂θ_k + ∂M_ik/∂θ_j − ∂M_jk/∂θ_i) θ̇_k
            let c_mat = SMatrix::<f64, 7, 7>::from_fn(|i, j| {
                0.5 * (0..7).map(|k| (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k]).sum::<f64>()
            });
            let m_dot = (0..7).fold(SMatrix::<f64, 7, 7>::zeros(), |acc, k| acc + dm[k] * qd[k]);
            let c = arm.coriolis_forces(&arm.state(&theta), &qd);
            assert!((c - c_mat * qd).amax() < 1e-7, "{c} vs {}", c_mat * qd);
            let skew = m_dot - c_mat * 2.0;
            assert!((skew + skew.transpose()).amax() < 1e-7);
            // The energy identity θ̇ᵀ(Ṁ − 2C)θ̇ = 0 with RNEA's c.
            assert!((qd.dot(&(m_dot * qd)) - 2.0 * qd.dot(&c)).abs() < 1e-7);
        }
    }

    /// Total energy ½θ̇ᵀMθ̇ + P, P = −Σ mᵢ g·cᵢ.
    fn energy<const N: usize>(arm: &Arm<N>, state: &ModelState<N>, qd: &SVector<f64, N>) -> (f64, f64) {
        let g = arm.gravity_base();
        let potential: f64 = (0..N).map(|i| -arm.body_masses()[i] * g.dot(&translation(&state.kinematics().link_pose(i)))).sum();
        (0.5 * qd.dot(&(state.mass_matrix() * qd)), potential)
    }

    #[test]
    fn torque_free_motion_conserves_energy() {
        fn check<const N: usize>(arm: &Arm<N>, seed: u64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut q = random_theta(arm, &mut rng) * 0.5;
            let mut qd = random_vector::<N>(&mut rng, 1.0);
            let zero_tau = SVector::<f64, N>::zeros();
            let f = |q: &SVector<f64, N>, qd: &SVector<f64, N>| {
                arm.forward_dynamics(&arm.state(q), qd, &zero_tau, &Vector6::zeros())
            };
            let (k0, p0) = energy(arm, &arm.state(&q), &qd);
            let (mut drift, mut k_max, mut p_range) = (0.0f64, k0, (p0, p0));
            let h = 1e-4;
            for _ in 0..10_000 {
                let a1 = f(&q, &qd);
                let (q2, v2) = (q + qd * (h / 2.0), qd + a1 * (h / 2.0));
                let a2 = f(&q2, &v2);
                let (q3, v3) = (q + v2 * (h / 2.0), qd + a2 * (h / 2.0));
                let a3 = f(&q3, &v3);
                let (q4, v4) = (q + v3 * h, qd + a3 * h);
                let a4 = f(&q4, &v4);
                q += (qd + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
                qd += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
                let (k, p) = energy(arm, &arm.state(&q), &qd);
                drift = drift.max((k + p - k0 - p0).abs());
                k_max = k_max.max(k);
                p_range = (p_range.0.min(p), p_range.1.max(p));
            }
            // Relative to the energy exchanged: the motion must really move (gravity on).
            let scale = k_max.max(p_range.1 - p_range.0);
            assert!(scale > 1.0, "too little motion: {scale} J");
            assert!(drift / scale < 1e-6, "drift {drift} J of {scale} J");
        }
        check(&arm7(), 26);
        check(&arm6(), 27);
    }

    #[test]
    fn forward_dynamics_inverts_inverse_dynamics() {
        let arm = arm7();
        let mut rng = ChaCha8Rng::seed_from_u64(28);
        for _ in 0..100 {
            let theta = random_theta(&arm, &mut rng);
            let qd = random_vector::<7>(&mut rng, 2.0);
            let qdd = random_vector::<7>(&mut rng, 5.0);
            let f_tip = random_vector::<6>(&mut rng, 20.0);
            let state = arm.state(&theta);
            let tau = arm.inverse_dynamics(&state, &qd, &qdd, arm.gravity_base(), &f_tip);
            let back = arm.forward_dynamics(&state, &qd, &tau, &f_tip);
            assert!((back - qdd).amax() < 1e-9, "{back} vs {qdd}");
            let bias = arm.bias_forces(&state, &qd);
            assert!((bias - arm.coriolis_forces(&state, &qd) - state.gravity_forces()).amax() < 1e-12);
        }
    }

    #[test]
    fn locked_a3_dynamics_equal_full7_without_row_and_column_3() {
        let (full, locked) = (arm7(), arm6());
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        for _ in 0..100 {
            let mut t7 = random_theta(&full, &mut rng);
            t7[2] = 0.0;
            let mut qd7 = random_vector::<7>(&mut rng, 2.0);
            qd7[2] = 0.0;
            let (s7, s6) = (full.state(&t7), locked.state(&t7.remove_row(2)));
            let m7 = s7.mass_matrix().remove_row(2).remove_column(2);
            assert!(rel_err(s6.mass_matrix(), &m7) < 1e-13);
            assert!((s6.gravity_forces() - s7.gravity_forces().remove_row(2)).amax() < 1e-11);
            let c7 = full.coriolis_forces(&s7, &qd7).remove_row(2);
            assert!((locked.coriolis_forces(&s6, &qd7.remove_row(2)) - c7).amax() < 1e-11);
            assert!((s6.payload_mass_matrix() - s7.payload_mass_matrix().remove_row(2).remove_column(2)).amax() < 1e-13);
        }
    }

    #[test]
    fn task_space_6dof_equals_eqs_3_21_and_3_22() {
        let arm = arm6();
        let mut rng = ChaCha8Rng::seed_from_u64(30);
        let mut checked = 0;
        while checked < 100 {
            let theta = random_theta(&arm, &mut rng);
            let state = arm.state(&theta);
            let jb = state.kinematics().jacobian_body();
            if state.kinematics().jacobian_body_singular_values().min < 0.05 {
                continue;
            }
            let jinv = jb.try_inverse().expect("regular");
            let ts = state.task_space().expect("regular");
            let lambda = jinv.transpose() * state.mass_matrix() * jinv; // eq. 3.21
            let eta = jinv.transpose() * state.gravity_forces(); // eq. 3.22
            assert!(rel_err(ts.inertia(), &lambda) < 1e-9);
            assert!(rel_err(ts.gravity(), &eta) < 1e-9);
            assert!(rel_err(ts.jacobian_inverse_transpose(), &jinv.transpose()) < 1e-9);
            checked += 1;
        }
    }

    #[test]
    fn task_space_7dof_is_dynamically_consistent() {
        let arm = arm7();
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for _ in 0..100 {
            let theta = random_theta(&arm, &mut rng);
            let state = arm.state(&theta);
            let jb = state.kinematics().jacobian_body();
            let ts = state.task_space().expect("regular");
            let minv = state.mass_matrix().try_inverse().expect("spd");
            // Λ (J M⁻¹ Jᵀ) = I and J̄ᵀ Jᵀ = I.
            let a = jb * minv * jb.transpose();
            assert!((ts.inertia() * a - Matrix6::identity()).amax() < 1e-8);
            assert!((ts.jacobian_inverse_transpose() * jb.transpose() - Matrix6::identity()).amax() < 1e-8);
            // The null-space projector Iᵀ − Jᵀ J̄ᵀ annihilates a task-space wrench's torque.
            let f = random_vector::<6>(&mut rng, 10.0);
            let tau = jb.transpose() * f;
            assert!((ts.bias(&tau) - f).amax() < 1e-8 * f.amax().max(1.0));
            assert_eq!(ts.bias(state.gravity_forces()), *ts.gravity());
            let lambda = ts.inertia();
            assert!((lambda - lambda.transpose()).amax() <= 1e-9 * lambda.amax());
        }
    }

    #[test]
    fn payload_terms_equal_a_point_mass_added_to_the_urdf() {
        // Same arm with a 2 kg point mass welded at the fingertip centre.
        let urdf = IIWA14_URDF.replace(
            "</robot>",
            r#"<link name="payload"><inertial><mass value="2"/>
                 <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
               <joint name="grip" type="fixed"><parent link="fingertip"/><child link="payload"/></joint>
             </robot>"#,
        );
        let heavy = Arm::<7>::from_urdf_str(&urdf, "fingertip", ChainMode::Full7).expect("urdf");
        let arm = arm7();
        let mut rng = ChaCha8Rng::seed_from_u64(32);
        let h = 1e-6;
        for _ in 0..100 {
            let theta = random_theta(&arm, &mut rng);
            let (s, sh) = (arm.state(&theta), heavy.state(&theta));
            let dm = sh.mass_matrix() - s.mass_matrix();
            assert!((dm - s.payload_mass_matrix() * 2.0).amax() < 1e-12);
            // The estimator's regressor with no lever (the contact at the centre) and the tip at
            // rest is the weight of a unit point mass there: g₁ of eqs. 3.38 and 3.41.
            let kin = s.kinematics();
            let g = Vector3::new(0.0, 0.0, 9.81);
            let g1 = crate::control::estimator::payload_regressor(kin.jacobian_body(), kin.pose_world(), &Vector3::x(), 0.0, &g);
            let dg = sh.gravity_forces() - s.gravity_forces();
            assert!((dg - g1 * 2.0).amax() < 1e-11);
            // g₁ = 9.81 ∂z_tip/∂θ.
            let fd = SVector::<f64, 7>::from_fn(|j, _| {
                let mut plus = theta;
                plus[j] += h;
                let mut minus = theta;
                minus[j] -= h;
                9.81 * (arm.forward_kinematics(&plus)[(2, 3)] - arm.forward_kinematics(&minus)[(2, 3)]) / (2.0 * h)
            });
            assert!((g1 - fd).amax() < 1e-7);
        }
    }

    #[test]
    fn base_pose_changes_only_the_direction_of_gravity() {
        let theta = SVector::<f64, 7>::from_column_slice(&[0.3, 0.8, -0.2, -1.2, 0.4, 0.9, -0.5]);
        let plain = arm7();
        // Arm 2: turned by π about z. Gravity is vertical either way: nothing changes.
        let turned = transform(&crate::model::se3::rpy_to_rotation(0.0, 0.0, PI), &Vector3::new(0.75, 0.0, 0.0));
        let arm2 = arm7().with_base_pose(&turned).expect("rigid");
        assert!((arm2.state(&theta).gravity_forces() - plain.state(&theta).gravity_forces()).amax() < 1e-12);
        // A tilted base sees gravity rotated into its frame.
        let r = crate::model::se3::rpy_to_rotation(0.2, -0.4, 0.1);
        let tilted = arm7().with_base_pose(&transform(&r, &Vector3::zeros())).expect("rigid");
        let rotated_g = arm7().with_gravity(&(r.transpose() * Vector3::new(0.0, 0.0, -9.81))).expect("finite");
        let (a, b) = (tilted.state(&theta), rotated_g.state(&theta));
        assert!((a.gravity_forces() - b.gravity_forces()).amax() < 1e-12);
        assert!((a.gravity_forces() - plain.state(&theta).gravity_forces()).amax() > 1.0);
        assert_eq!(a.mass_matrix(), plain.state(&theta).mass_matrix());
    }

    #[test]
    fn non_finite_theta_gives_nan_not_a_panic() {
        let arm = arm7();
        let mut theta = SVector::<f64, 7>::zeros();
        theta[3] = f64::NAN;
        let state = arm.state(&theta);
        assert!(state.mass_matrix().iter().any(|x| x.is_nan()));
        let qdd = arm.forward_dynamics(&state, &SVector::zeros(), &SVector::zeros(), &Vector6::zeros());
        assert!(qdd.iter().any(|x| x.is_nan()));
        assert!(state.task_space().is_err());
    }
}
