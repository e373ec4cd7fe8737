//! Limit-aware timing: how long each moving phase takes so that its reference stays inside the
//! arm's datasheet limits with a margin.
//!
//! * `fixed`: the requested duration where its quintic (thesis §4.1–4.2.2) stays inside the
//!   limits, otherwise the least stretch that does (each bound below is exact for the quintic:
//!   velocity scales as 1/T, acceleration and the dynamic part of the torque as 1/T²);
//! * `fastest`: the joint-space move on a jerk-limited (double-S) profile along its straight
//!   joint-space line, the approach and the retreat on the shortest feasible quintic, and the
//!   carry time-optimal along its path by TOPP-RA's reachability analysis (Pham & Pham, "A New
//!   Approach to Time-Optimal Path Parameterization Based on Reachability Analysis", IEEE T-RO
//!   2018, Alg. 1): velocity, acceleration, torque (inverse dynamics with the believed parcel)
//!   and friction (the load the believed squeeze can hold, eqs. 3.3–3.4) constraints on
//!   `(u, x) = (s̈, ṡ²)` at each point of a path grid.
//!
//! The path quantities come from the controller's own model: joint positions by inverse
//! kinematics along the path, `q' = J_b⁻¹ V'` (the chain's joints; the 7-DoF chain through the
//! minimum-norm inverse), `q''` by central differences of `q'`, and then for any time scaling
//! `q̇ = q' ṡ`, `q̈ = q'' ṡ² + q' s̈`, `τ = M q̈ + c(q, q') ṡ² + g` (c is quadratic in q̇).
//! Everything here runs at construction, or once at the first step (the joint-space move,
//! whose start is the measured configuration): nothing allocates.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::arm_eval::sigma_min;
use super::estimator::payload_regressor;
use super::force_closure::{Eq34Form, STANDARD_GRAVITY};
use super::params::{ParamError, Params};
use super::trajectory::quintic_time_scaling;
use crate::model::{Arm, ChainMode, IkOptions, LOCKED_A3_DOFS, se3};

/// How the phases are timed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingMode {
    /// The requested durations, stretched as little as the limits need.
    #[default]
    Fixed,
    /// As fast as the limits allow along the planned paths.
    Fastest,
}

/// The bounds the timed references keep to.
///
/// Velocity: a fraction of the datasheet (`models/iiwa14.urdf`). Acceleration and jerk: the
/// datasheet gives none; the defaults, 8–15 rad/s² and 5× that per second, are what an iiwa's
/// planners commonly run at, and the torque bound below is what binds for the heavy joints.
/// Torque: a fraction of the datasheet, leaving the rest to the feedback. Friction: the carry's
/// load may ask eq. 3.4 for at most a fraction of `force_closure.max_internal_force`, the rest
/// left to the torsional and slip demands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingLimits {
    /// Fraction of the datasheet joint velocity the `fixed` timing's quintics keep to (0, 1].
    pub velocity_fraction: f64,
    /// Fraction of the datasheet joint velocity the `fastest` timing's profiles keep to (0, 1]:
    /// they ride their bound and switch acceleration at once, and the arm's tracking then
    /// overshoots the reference's speed by up to 6 % (measured on the default parcel), where a
    /// quintic's smooth peak is tracked to within 1 %.
    pub fastest_velocity_fraction: f64,
    /// The same for the `fastest` carry, whose tracking a parcel lagging its lift and turning
    /// between the fingertips disturbs most: over 200 `thesis` parcels in `fastest` timing (seed
    /// 1, the estimate's prior 4 kg) 19.5 % stopped at a velocity limit with 0.92, 5 % with 0.85.
    pub fastest_carry_velocity_fraction: f64,
    /// Fraction of `acceleration` the `fastest` timing's moves may use: measured, not explained,
    /// at the whole bounds more `warehouse` parcels failed (docs/campaign.md, `fastest-acceleration`).
    pub fastest_acceleration_fraction: f64,
    /// The same for the `fastest` carry: at the whole bounds the fingertips overshot the carry's
    /// end by up to a centimetre with a heavy parcel and set it down there.
    pub fastest_carry_acceleration_fraction: f64,
    /// Fraction of the datasheet joint velocity above which the carry's clock slows (the speed
    /// governor, [`governor`](super::governor)), in (0, 1]; 1 switches it off.
    pub carry_governor_onset: f64,
    /// Fraction of the datasheet joint velocity past which a wrist joint (A5–A7) is braked, the
    /// speed shield ([`wrist_speed_shield`](super::chain::wrist_speed_shield)), in (0, 1]; 1
    /// switches it off.
    pub wrist_shield_onset: f64,
    /// The shield's brake as a multiple of the torque that takes a joint's speed past the onset
    /// out in one control step on the arm's own inertia (> 0).
    pub wrist_shield_gain: f64,
    /// Fraction of the datasheet joint velocity that the wrists' levelling turn about the grasp
    /// axis ([`GripState::wrist_turn`](super::grip::GripState)) may take, by itself, from any
    /// joint of either arm: the turn's rate is bounded by what the joints give for it
    /// ([`level_turn_rate_bound`](super::chain::level_turn_rate_bound)); 0 leaves it unbounded.
    pub level_speed_fraction: f64,
    /// Joint acceleration bounds A1…A7 (rad/s²).
    pub acceleration: [f64; 7],
    /// Joint jerk bounds A1…A7 of the joint-space move (rad/s³).
    pub jerk: [f64; 7],
    /// Fraction of the datasheet joint torque the reference's inverse dynamics may use (0, 1].
    pub torque_fraction: f64,
    /// Fraction of `force_closure.max_internal_force` the carry's load may need (0, 1].
    pub squeeze_fraction: f64,
    /// Largest rate of the squeeze force's ramps up (squeeze) and down (release) (N/s).
    pub force_rate: f64,
}

impl Default for TimingLimits {
    fn default() -> Self {
        Self {
            velocity_fraction: 0.95,
            fastest_velocity_fraction: 0.92,
            // The 2000 `warehouse` parcels (seed 1), with the other moves at the whole acceleration
            // bounds: 635 failures with the carry at (0.85, 1), 590 at (0.7, 1), 518 at (0.7, 0.6),
            // 510 at (0.7, 0.5), 491 at (0.7, 0.4), 513 at (0.6, 0.6) (velocity, acceleration).
            fastest_carry_velocity_fraction: 0.7,
            // With the carry at (0.7, 0.6), the approach alone at 0.6 of the bounds: 475.
            fastest_acceleration_fraction: 0.6,
            fastest_carry_acceleration_fraction: 0.4,
            carry_governor_onset: 0.97,
            // The first 400 `warehouse` parcels (seed 1): 135 failures without; with an onset of
            // 0.8 and gains 0.5, 1, 2, 4, 8: 126, 120, 116, 111, 113; 4 with 0.7 and 0.9: 118, 120.
            wrist_shield_onset: 0.8,
            wrist_shield_gain: 4.0,
            level_speed_fraction: 0.5,
            acceleration: [8.0, 8.0, 10.0, 10.0, 12.0, 15.0, 15.0],
            jerk: [40.0, 40.0, 50.0, 50.0, 60.0, 75.0, 75.0],
            torque_fraction: 0.8,
            squeeze_fraction: 0.5,
            force_rate: 1500.0,
        }
    }
}

/// The shortest squeeze and release (s) whose force ramps (quintic, eq. 3.4's squeeze `force`
/// N at rest) stay within `rate` N/s: a quintic ramp's peak rate is 1.875 F/T; the squeeze ramps
/// over its first half and holds the second.
pub fn force_phase_min_durations(force: f64, rate: f64) -> (f64, f64) {
    let ramp = 1.875 * force / rate;
    (2.0 * ramp, ramp)
}

/// Intervals of the carry's path grid (TOPP-RA's stages and the fixed mode's samples).
pub const CARRY_GRID: usize = 100;
/// Intervals of the approach's and retreat's path grids.
pub const LINE_GRID: usize = 24;
/// Time samples of a quintic's check.
const QUINTIC_SAMPLES: usize = 200;
/// The planner's inverse kinematics gives up after this many iterations. Over the plans of 400
/// `thesis` and 400 `warehouse` episodes (seed 1; about 890 000 solves) every solve that
/// converged did so within 19 iterations; the ones that did not (a seed on the wrong branch, a
/// pose past a joint limit: about 55 per plan) ran all 200 of [`IkOptions::default`], whose last
/// 140 were 4.7 % of a fast episode's instructions (callgrind; the rows are unchanged).
pub const PLANNER_IK_ITERATIONS: usize = 60;

/// The planner's inverse-kinematics settings: converged at `tolerance` (rad and m).
pub fn planner_ik_options(tolerance: f64) -> IkOptions {
    IkOptions { max_iterations: PLANNER_IK_ITERATIONS, tolerance_rotation: tolerance, tolerance_translation: tolerance, ..IkOptions::default() }
}

/// Directions of the polygon that stands in for the friction circle (inscribed, conservative).
const FRICTION_SIDES: usize = 16;

/// The bounds in the units the checks use, both arms alike.
#[derive(Clone, Copy, Debug)]
pub struct JointBounds {
    pub velocity: [f64; 7],
    pub acceleration: [f64; 7],
    pub jerk: [f64; 7],
    pub torque: [f64; 7],
}

impl JointBounds {
    /// The margins of `limits` for `mode` applied to the datasheet of `arm`.
    pub fn new(arm: &Arm<7>, limits: &TimingLimits, mode: TimingMode) -> Self {
        let l = arm.limits();
        let (fraction, acceleration) = match mode {
            TimingMode::Fixed => (limits.velocity_fraction, 1.0),
            TimingMode::Fastest => (limits.fastest_velocity_fraction, limits.fastest_acceleration_fraction),
        };
        Self {
            velocity: std::array::from_fn(|j| fraction * l.velocity[j]),
            acceleration: limits.acceleration.map(|a| acceleration * a),
            jerk: limits.jerk,
            torque: std::array::from_fn(|j| limits.torque_fraction * l.effort[j]),
        }
    }
}

/// One point of a joint path and what the dynamics need there, per unit of the path
/// parameter: `q'`, `q''`, `M q'`, `M q'' + c(q, q')` and the static torque `g` (gravity, the
/// believed parcel's weight, eq. 3.41, and the squeeze's push).
#[derive(Clone, Copy, Debug, Default)]
pub struct PathPoint {
    pub q: SVector<f64, 7>,
    pub dq: SVector<f64, 7>,
    pub ddq: SVector<f64, 7>,
    pub m_dq: SVector<f64, 7>,
    pub m_ddq_c: SVector<f64, 7>,
    pub static_torque: SVector<f64, 7>,
    /// The chain Jacobian's smallest singular value there.
    pub sigma_min: f64,
    /// The share of the velocity bound the point is timed for, [`velocity_share`].
    pub velocity_share: f64,
}

/// Below this smallest singular value of the chain's Jacobian a path point is timed for less
/// than the whole velocity bound.
pub const WELL_CONDITIONED_SIGMA: f64 = 0.2;

/// The share of the velocity bound a path point at a Jacobian's smallest singular value
/// `sigma` is timed for: `σ/σ₀` below [`WELL_CONDITIONED_SIGMA`] σ₀, at least ½. A joint rate
/// error is a task-space error times J⁻¹, whose gain is 1/σ: toward the wrist singularity (A5
/// and A7 counter-rotating) the arm leaves its planned path by a few mrad and A5 ran 10 %
/// faster than planned (`thesis` episode 93 at seed 1, σ = 0.08: 2.35 rad/s against a plan at
/// 94 % of its 2.27 rad/s limit; episode 100 stopped at σ = 0.19). Measured over 400 `thesis`
/// episodes (seed 1): velocity stops 10 → 8 with σ₀ = 0.1, → 4 with 0.2; the median cycle time
/// 8.74 → 8.72 s, as the choice of the tool's pitch moves off the near-singular paths.
pub fn velocity_share(sigma: f64) -> f64 {
    (sigma / WELL_CONDITIONED_SIGMA).clamp(0.5, 1.0)
}

impl PathPoint {
    fn lerp(a: &Self, b: &Self, w: f64) -> Self {
        let l = |x: &SVector<f64, 7>, y: &SVector<f64, 7>| x * (1.0 - w) + y * w;
        Self {
            q: l(&a.q, &b.q),
            dq: l(&a.dq, &b.dq),
            ddq: l(&a.ddq, &b.ddq),
            m_dq: l(&a.m_dq, &b.m_dq),
            m_ddq_c: l(&a.m_ddq_c, &b.m_ddq_c),
            static_torque: l(&a.static_torque, &b.static_torque),
            sigma_min: a.sigma_min * (1.0 - w) + b.sigma_min * w,
            velocity_share: a.velocity_share * (1.0 - w) + b.velocity_share * w,
        }
    }
}

/// The load the path puts on the arm besides its own weight: half the believed parcel at the
/// contact (eqs. 3.40–3.41) and the squeeze's push (N) along `push`.
#[derive(Clone, Copy, Debug)]
pub struct PathLoad {
    pub mass: f64,
    pub squeeze: f64,
    pub push: Vector3<f64>,
    pub fingertip_radius: f64,
}

impl PathLoad {
    pub const NONE: Self = Self { mass: 0.0, squeeze: 0.0, push: Vector3::new(0.0, 0.0, 0.0), fingertip_radius: 0.0 };
}

/// A fingertip path: the pose at `s ∈ [0, 1]` and its body twist per unit `s`, `V' = [ω'; v']`.
pub trait FingertipPath {
    fn pose_and_twist(&self, s: f64) -> (Matrix4<f64>, Vector6<f64>);
}

/// `R(s) = R₀ exp([ω] s)`, `p(s) = p₀ + Δ s`: the straight line of the approach and the retreat
/// (the same as [`straight_line_target`](super::reference::straight_line_target)).
pub struct StraightLine {
    pub start: Matrix4<f64>,
    pub goal: Matrix4<f64>,
}

impl FingertipPath for StraightLine {
    fn pose_and_twist(&self, s: f64) -> (Matrix4<f64>, Vector6<f64>) {
        let p0 = se3::translation(&self.start);
        let delta = se3::translation(&self.goal) - p0;
        let r0 = se3::rotation(&self.start);
        let omega = se3::log_so3(&(r0.transpose() * se3::rotation(&self.goal)));
        let r = r0 * se3::exp_so3(&(omega * s));
        (se3::transform(&r, &(p0 + delta * s)), se3::stack(&omega, &(r.transpose() * delta)))
    }
}

/// The carry's fingertip path: the parcel's path (thesis §4.2.2) offset to the face, the
/// lift-off rotation held.
pub struct CarryPath<'a> {
    pub params: &'a Params,
    pub rotation: Matrix3<f64>,
    /// Fingertip centre minus parcel centre.
    pub offset: Vector3<f64>,
}

impl FingertipPath for CarryPath<'_> {
    fn pose_and_twist(&self, s: f64) -> (Matrix4<f64>, Vector6<f64>) {
        let (p, dp, _) = self.params.trajectory.path(s);
        let pose = se3::transform(&self.rotation, &(Vector3::from(p) + self.offset));
        (pose, se3::stack(&Vector3::zeros(), &(self.rotation.transpose() * Vector3::from(dp))))
    }
}

/// Joint velocity per unit path twist on the chain of `chain`: `J_b⁻¹ V'` (A3 held) or the
/// minimum-norm `J_bᵀ (J_b J_bᵀ)⁻¹ V'` (all seven).
pub(super) fn joint_rate(chain: ChainMode, jacobian: &SMatrix<f64, 6, 7>, twist: &Vector6<f64>) -> Option<SVector<f64, 7>> {
    match chain {
        ChainMode::LockedA3 => {
            let q6 = locked_a3_columns(jacobian).lu().solve(twist)?;
            let mut q = SVector::<f64, 7>::zeros();
            for (k, &j) in LOCKED_A3_DOFS.iter().enumerate() {
                q[j] = q6[k];
            }
            Some(q)
        }
        ChainMode::Full7 => Some(jacobian.transpose() * (jacobian * jacobian.transpose()).cholesky()?.solve(twist)),
    }
}

/// The columns of the six joints that move with A3 held.
fn locked_a3_columns(jacobian: &SMatrix<f64, 6, 7>) -> SMatrix<f64, 6, 6> {
    SMatrix::from_fn(|r, c| jacobian[(r, LOCKED_A3_DOFS[c])])
}

/// The smallest singular value of the Jacobian of `chain`'s joints.
fn chain_sigma_min(chain: ChainMode, jacobian: &SMatrix<f64, 6, 7>) -> f64 {
    match chain {
        ChainMode::LockedA3 => sigma_min(&locked_a3_columns(jacobian)),
        ChainMode::Full7 => sigma_min(jacobian),
    }
}

/// Sample `path` for arm `model` on a grid of `G` intervals from `seed` (a configuration near
/// the path's start): positions by inverse kinematics warm-started along the grid, rates and
/// the dynamics per unit `s` with `load`.
///
/// # Errors
/// [`ParamError::Unreachable`] (named by `parameter`, `what`) if a point is out of reach.
#[allow(clippy::too_many_arguments)]
pub fn sample_joint_path<const G: usize>(
    model: &Arm<7>,
    locked: &Arm<6>,
    chain: ChainMode,
    path: &dyn FingertipPath,
    seed: &SVector<f64, 7>,
    load: &PathLoad,
    arm: usize,
    parameter: &'static str,
    what: &'static str,
) -> Result<[PathPoint; G], ParamError> {
    let n = G - 1;
    let mut points = [PathPoint::default(); G];
    let options = planner_ik_options(1e-9);
    let unreachable = |e: crate::model::IkError| ParamError::Unreachable { parameter, arm: arm + 1, what, reason: e.to_string() };
    let singular = || ParamError::Unreachable { parameter, arm: arm + 1, what, reason: "singular on the path".into() };
    let mut q = *seed;
    for (i, point) in points.iter_mut().enumerate() {
        let s = i as f64 / n as f64;
        let (pose, twist) = path.pose_and_twist(s);
        q = match chain {
            ChainMode::Full7 => model.inverse_kinematics_world(&pose, &q, &options).map_err(unreachable)?,
            ChainMode::LockedA3 => {
                let seed6 = SVector::<f64, 6>::from_fn(|r, _| q[LOCKED_A3_DOFS[r]]);
                let q6 = locked.inverse_kinematics_world(&pose, &seed6, &options).map_err(unreachable)?;
                let mut full = SVector::<f64, 7>::zeros();
                for (k, &j) in LOCKED_A3_DOFS.iter().enumerate() {
                    full[j] = q6[k];
                }
                full
            }
        };
        // The kinematics alone: the dynamics at the point come in the loop below, once q̈ is known.
        let kin = model.kinematics(&q);
        point.q = q;
        point.dq = joint_rate(chain, kin.jacobian_body(), &twist).ok_or_else(singular)?;
        point.sigma_min = chain_sigma_min(chain, kin.jacobian_body());
        point.velocity_share = velocity_share(point.sigma_min);
    }
    // q'' by central differences of q' (one-sided at the ends).
    let h = 1.0 / n as f64;
    let rates: [SVector<f64, 7>; G] = std::array::from_fn(|i| points[i].dq);
    for i in 0..G {
        let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n));
        points[i].ddq = (rates[hi] - rates[lo]) / ((hi - lo) as f64 * h);
    }
    let weight = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
    for point in points.iter_mut() {
        let state = model.state(&point.q);
        let kin = state.kinematics();
        let jb = kin.jacobian_body();
        let unit_weight = payload_regressor(jb, kin.pose_world(), &load.push, load.fingertip_radius, &weight);
        let mass = state.mass_matrix() + state.payload_mass_matrix() * load.mass; // eq. 3.40
        let push = se3::rotation(kin.pose_world()).transpose() * load.push * load.squeeze;
        point.static_torque = state.gravity_forces() + unit_weight * load.mass + jb.transpose() * se3::stack(&Vector3::zeros(), &push); // eq. 3.41
        point.m_dq = mass * point.dq;
        point.m_ddq_c = mass * point.ddq + model.coriolis_forces(&state, &point.dq);
    }
    Ok(points)
}

/// The path point at `s` by linear interpolation of the grid.
fn point_at<const G: usize>(points: &[PathPoint; G], s: f64) -> PathPoint {
    let n = (G - 1) as f64;
    let x = (s.clamp(0.0, 1.0) * n).min(n);
    let i = (x.floor() as usize).min(G - 2);
    PathPoint::lerp(&points[i], &points[i + 1], x - i as f64)
}

/// `(s, ṡ, s̈)` of the quintic of duration `duration` at `t` (the approach's and retreat's).
pub fn quintic_time_scaling_at(t: f64, duration: f64) -> (f64, f64, f64) {
    quintic_time_scaling(t, duration)
}

/// `(s, σ', σ'')` of the quintic `σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵` at normalised time `τ` (per unit τ).
fn quintic_normalised(tau: f64) -> (f64, f64, f64) {
    let (s, ds, dds) = quintic_time_scaling(tau, 1.0);
    (s, ds, dds)
}

/// The shortest duration (s) of a quintic along `points` that keeps its joint velocity,
/// acceleration and torque inside `bounds`; 0 for a path that does not move.
///
/// With `τ = t/T`: `q̇ = q' σ'/T`, `q̈ = (q'' σ'² + q' σ'')/T²`, `τ = A/T² + g` with
/// `A = (M q'' + c) σ'² + M q' σ''`; so `T ≥ |q'| σ'/v`, `T² ≥ |q'' σ'² + q' σ''|/a` and
/// `T² ≥ |A|/(τ_max − |g|)`.
///
/// # Errors
/// The joint whose static torque alone (gravity, load) exceeds its bound.
pub fn quintic_min_duration<const G: usize>(points: &[PathPoint; G], bounds: &JointBounds) -> Result<f64, usize> {
    let mut t_min: f64 = 0.0;
    for k in 0..=QUINTIC_SAMPLES {
        let (s, d1, d2) = quintic_normalised(k as f64 / QUINTIC_SAMPLES as f64);
        let p = point_at(points, s);
        for j in 0..7 {
            t_min = t_min.max(p.dq[j].abs() * d1 / (bounds.velocity[j] * p.velocity_share));
            t_min = t_min.max(((p.ddq[j] * d1 * d1 + p.dq[j] * d2).abs() / bounds.acceleration[j]).sqrt());
            let headroom = bounds.torque[j] - p.static_torque[j].abs();
            if headroom <= 0.0 {
                return Err(j);
            }
            t_min = t_min.max(((p.m_ddq_c[j] * d1 * d1 + p.m_dq[j] * d2).abs() / headroom).sqrt());
        }
    }
    Ok(t_min)
}

/// The carry's friction bound: the largest `‖(a_y, a_z + g)‖` (m/s²) the believed squeeze
/// holds, from eq. 3.4 with the believed μ, safety factor and parcel mass, and a squeeze of at
/// most `squeeze_fraction` of `max_internal_force`.
pub fn friction_acceleration_bound(p: &Params) -> f64 {
    let fc = &p.force_closure;
    let squeeze = p.limits.squeeze_fraction * fc.max_internal_force;
    // eq. 3.4: f = s m ‖a − g‖ / μ (or × μ as printed)
    let per_load = match fc.eq34 {
        Eq34Form::Physics => fc.safety / fc.mu,
        Eq34Form::Thesis => fc.safety * fc.mu,
    };
    squeeze / (per_load * p.squeeze_mass_kg)
}

/// The parcel path's `(p', p'')` in the y–z plane at `s` (the plane the friction carries).
fn parcel_path_yz(p: &Params, s: f64) -> ([f64; 2], [f64; 2]) {
    let (_, dp, ddp) = p.trajectory.path(s);
    ([dp[1], dp[2]], [ddp[1], ddp[2]])
}

/// The shortest carry duration (s) of the thesis's quintic within the friction bound `r`:
/// `‖P/T² + (0, g)‖ ≤ r` with `P = p'' σ'² + p' σ''` is, in `y = 1/T²`,
/// `|P|² y² + 2 g P_z y + g² − r² ≤ 0`, so `y` at most its larger root.
pub fn quintic_min_duration_friction(p: &Params, r: f64) -> Option<f64> {
    let g = STANDARD_GRAVITY;
    if r <= g {
        return None;
    }
    let mut t_min: f64 = 0.0;
    for k in 0..=QUINTIC_SAMPLES {
        let (s, d1, d2) = quintic_normalised(k as f64 / QUINTIC_SAMPLES as f64);
        let (dp, ddp) = parcel_path_yz(p, s);
        let pv = [ddp[0] * d1 * d1 + dp[0] * d2, ddp[1] * d1 * d1 + dp[1] * d2];
        let a = pv[0] * pv[0] + pv[1] * pv[1];
        if a < 1e-18 {
            continue;
        }
        let b = 2.0 * g * pv[1];
        let c = g * g - r * r;
        let y = (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
        t_min = t_min.max(1.0 / y.sqrt());
    }
    Some(t_min)
}

/// One linear constraint `a u + b x ≤ c` on a stage's `(u, x) = (s̈, ṡ²)`.
#[derive(Clone, Copy, Debug, Default)]
struct Row {
    a: f64,
    b: f64,
    c: f64,
}

/// Rows of one stage: at its two grid points, 2 arms × 7 joints × (velocity, 2 acceleration,
/// 2 torque) and the friction polygon; x ≥ 0 and the two of the next stage's set.
const MAX_ROWS: usize = 2 * (2 * 7 * 5 + FRICTION_SIDES) + 3;

#[derive(Clone, Copy)]
struct Stage {
    rows: [Row; MAX_ROWS],
    n: usize,
}

impl Stage {
    fn push(&mut self, a: f64, b: f64, c: f64) {
        self.rows[self.n] = Row { a, b, c };
        self.n += 1;
    }

    /// The range of `x` over `{(u, x) : rows}`, by eliminating `u` (Fourier–Motzkin): every
    /// pair of an upper bound `u ≤ (c_k − b_k x)/a_k` (a_k > 0) and a lower bound (a_l < 0) gives
    /// `(a_k b_l − a_l b_k) x ≤ a_k c_l − a_l c_k`; rows without `u` bound `x` directly.
    fn x_range(&self) -> Option<(f64, f64)> {
        const TINY: f64 = 1e-12;
        let rows = &self.rows[..self.n];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut bound = |d: f64, e: f64| -> bool {
            if d > TINY {
                hi = hi.min(e / d);
            } else if d < -TINY {
                lo = lo.max(e / d);
            } else if e < -1e-9 {
                return false;
            }
            true
        };
        for r in rows.iter().filter(|r| r.a.abs() <= TINY) {
            if !bound(r.b, r.c) {
                return None;
            }
        }
        for k in rows.iter().filter(|r| r.a > TINY) {
            for l in rows.iter().filter(|r| r.a < -TINY) {
                if !bound(k.a * l.b - l.a * k.b, k.a * l.c - l.a * k.c) {
                    return None;
                }
            }
        }
        (lo <= hi + 1e-9 * hi.abs().max(1.0)).then_some((lo, hi.max(lo)))
    }

    /// The largest feasible `u` at `x` (None if no `u` is).
    fn max_u(&self, x: f64) -> Option<f64> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for r in &self.rows[..self.n] {
            let rhs = r.c - r.b * x;
            if r.a > 1e-12 {
                hi = hi.min(rhs / r.a);
            } else if r.a < -1e-12 {
                lo = lo.max(rhs / r.a);
            } else if rhs < -1e-9 * r.c.abs().max(1.0) {
                return None;
            }
        }
        (lo <= hi + 1e-9 * hi.abs().max(1.0)).then_some(hi.max(lo))
    }
}

/// A time-optimal path parameterisation on a uniform grid of [`CARRY_GRID`] intervals: `ṡ²` at
/// each point and the time at which it is reached; `s̈` is constant on each interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathProfile {
    /// `ṡ²` at `s_i = i/N` (1/s²).
    pub x: [f64; CARRY_GRID + 1],
    /// Time at `s_i` (s).
    pub t: [f64; CARRY_GRID + 1],
}

impl PathProfile {
    /// The duration (s).
    pub fn duration(&self) -> f64 {
        self.t[CARRY_GRID]
    }

    /// `(s, ṡ, s̈)` at time `t` (clamped to the ends): on interval `i`,
    /// `s = s_i + ṡ_i τ + u_i τ²/2` with `u_i = (x_{i+1} − x_i)/(2Δ)`.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        if t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if t >= self.duration() {
            return (1.0, 0.0, 0.0);
        }
        // The last grid point at or before t.
        let (mut lo, mut hi) = (0usize, CARRY_GRID);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.t[mid] <= t { lo = mid } else { hi = mid }
        }
        let delta = 1.0 / CARRY_GRID as f64;
        let u = (self.x[lo + 1] - self.x[lo]) / (2.0 * delta);
        let v0 = self.x[lo].max(0.0).sqrt();
        let tau = t - self.t[lo];
        let s = (lo as f64 * delta + v0 * tau + 0.5 * u * tau * tau).min(1.0);
        ((s), (v0 + u * tau).max(0.0), u)
    }
}

/// Why TOPP-RA found no parameterisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ToppError {
    /// No velocity at grid point `i` is controllable to rest at the end.
    Uncontrollable(usize),
}

/// The carry's time-optimal parameterisation (TOPP-RA, Alg. 1 of Pham & Pham 2018) over both
/// arms' sampled paths `arms` with `bounds`, and the friction bound `friction` (m/s², see
/// [`friction_acceleration_bound`]) on the parcel path of `p`: a backward pass of the
/// controllable sets `K_i = [x_min, x_max]` from rest at the end (`K_N = {0}`), then a forward
/// pass from rest that takes the greatest `u` keeping the next `x` in its controllable set.
///
/// # Errors
/// [`ToppError::Uncontrollable`] where a controllable set is empty or does not contain rest at
/// the start.
pub fn time_optimal_profile(p: &Params, arms: &[[PathPoint; CARRY_GRID + 1]; 2], bounds: &JointBounds, friction: f64) -> Result<PathProfile, ToppError> {
    let n = CARRY_GRID;
    let delta = 1.0 / n as f64;
    let g = STANDARD_GRAVITY;
    let side = (std::f64::consts::PI / FRICTION_SIDES as f64).cos();
    // The constraints of grid point k on (u, x), each `a u + b x ≤ c`, to `push`.
    let point_rows = |k: usize, push: &mut dyn FnMut(f64, f64, f64)| {
        for pts in arms {
            let pt = &pts[k];
            for j in 0..7 {
                if pt.dq[j].abs() > 1e-9 {
                    push(0.0, 1.0, (bounds.velocity[j] * pt.velocity_share / pt.dq[j]).powi(2));
                }
                push(pt.dq[j], pt.ddq[j], bounds.acceleration[j]);
                push(-pt.dq[j], -pt.ddq[j], bounds.acceleration[j]);
                push(pt.m_dq[j], pt.m_ddq_c[j], bounds.torque[j] - pt.static_torque[j]);
                push(-pt.m_dq[j], -pt.m_ddq_c[j], bounds.torque[j] + pt.static_torque[j]);
            }
        }
        // The friction polygon: n·(a_y, a_z + g) ≤ r cos(π/K) for K directions n.
        let (dp, ddp) = parcel_path_yz(p, k as f64 * delta);
        for m in 0..FRICTION_SIDES {
            let th = 2.0 * std::f64::consts::PI * m as f64 / FRICTION_SIDES as f64;
            let (ny, nz) = (th.cos(), th.sin());
            push(ny * dp[0] + nz * dp[1], ny * ddp[0] + nz * ddp[1], friction * side - nz * g);
        }
    };
    // Stage i holds u_i over [s_i, s_{i+1}]: its constraints at s_i, and (the paper's
    // first-order interpolation) those of s_{i+1} at x_{i+1} = x + 2Δu:
    // a' u + b' (x + 2Δu) ≤ c'.
    let stage = |i: usize| {
        let mut st = Stage { rows: [Row::default(); MAX_ROWS], n: 0 };
        point_rows(i, &mut |a, b, c| st.push(a, b, c));
        point_rows(i + 1, &mut |a, b, c| st.push(a + 2.0 * delta * b, b, c));
        st.push(0.0, -1.0, 0.0);
        st
    };
    // Backward pass: the controllable sets.
    let mut k_sets = [(0.0, 0.0); CARRY_GRID + 1];
    for i in (0..n).rev() {
        let mut st = stage(i);
        let (lo, hi) = k_sets[i + 1];
        st.push(2.0 * delta, 1.0, hi);
        st.push(-2.0 * delta, -1.0, -lo);
        k_sets[i] = st.x_range().ok_or(ToppError::Uncontrollable(i))?;
        k_sets[i].0 = k_sets[i].0.max(0.0);
    }
    if k_sets[0].0 > 1e-9 {
        return Err(ToppError::Uncontrollable(0));
    }
    // Forward pass: greedy, from rest.
    let mut x = [0.0; CARRY_GRID + 1];
    for i in 0..n {
        let mut st = stage(i);
        let (lo, hi) = k_sets[i + 1];
        st.push(2.0 * delta, 1.0, hi);
        st.push(-2.0 * delta, -1.0, -lo);
        let u = st.max_u(x[i]).ok_or(ToppError::Uncontrollable(i))?;
        x[i + 1] = (x[i] + 2.0 * delta * u).clamp(lo, hi);
    }
    x[n] = 0.0;
    let mut t = [0.0; CARRY_GRID + 1];
    for i in 0..n {
        let v = x[i].max(0.0).sqrt() + x[i + 1].max(0.0).sqrt();
        t[i + 1] = t[i] + 2.0 * delta / v.max(1e-12);
    }
    Ok(PathProfile { x, t })
}

/// A rest-to-rest double-S (jerk-limited, trapezoidal-acceleration) profile of `s` from 0 to 1
/// (Biagiotti & Melchiorri, *Trajectory Planning for Automatic Machines and Robots*, §3.4):
/// seven phases of constant jerk `±j`, `0`, with peak acceleration `a` and peak speed `v`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DoubleS {
    /// Jerk phase (s).
    pub tj: f64,
    /// Acceleration phase, jerk phases included (s).
    pub ta: f64,
    /// Constant-speed phase (s).
    pub tv: f64,
    /// Jerk (1/s³).
    pub jerk: f64,
}

impl DoubleS {
    /// The fastest profile from rest to rest over a unit distance with speed, acceleration and
    /// jerk at most `v`, `a`, `j` (eqs. 3.25–3.26 of Biagiotti & Melchiorri, v₀ = v₁ = 0).
    pub fn fastest(v: f64, a: f64, j: f64) -> Self {
        let h = 1.0;
        // Acceleration phase reaching v (with or without a).
        let (mut tj, mut ta) = if v * j >= a * a { (a / j, a / j + v / a) } else { ((v / j).sqrt(), 2.0 * (v / j).sqrt()) };
        let peak_speed = |tj: f64, ta: f64| j * tj * (ta - tj);
        let mut tv = h / peak_speed(tj, ta) - ta;
        if tv < 0.0 {
            // v is not reached.
            tv = 0.0;
            tj = a / j;
            ta = (a * a / j + (a.powi(4) / (j * j) + 4.0 * a * h).sqrt()) / (2.0 * a);
            if ta < 2.0 * tj {
                // Nor is a.
                tj = (h / (2.0 * j)).cbrt();
                ta = 2.0 * tj;
            }
        }
        Self { tj, ta, tv, jerk: j }
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        2.0 * self.ta + self.tv
    }

    /// `(s, ṡ, s̈)` at time `t`, integrating the seven constant-jerk phases.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let j = self.jerk;
        let (tj, ta, tv) = (self.tj, self.ta, self.tv);
        let phases = [(tj, j), (ta - 2.0 * tj, 0.0), (tj, -j), (tv, 0.0), (tj, -j), (ta - 2.0 * tj, 0.0), (tj, j)];
        let (mut s, mut v, mut a) = (0.0, 0.0, 0.0);
        let mut left = t.max(0.0);
        for (d, jk) in phases {
            let d = d.max(0.0);
            let step = left.min(d);
            s += v * step + 0.5 * a * step * step + jk * step.powi(3) / 6.0;
            v += a * step + 0.5 * jk * step * step;
            a += jk * step;
            left -= step;
            if left <= 0.0 {
                break;
            }
        }
        if t >= self.duration() {
            return (1.0, 0.0, 0.0);
        }
        // The profile is exact up to rounding: keep s within [0, 1].
        (s.clamp(0.0, 1.0), v.max(0.0), a)
    }
}

/// The time scaling of one segment of the joint-space move.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum JointMoveProfile {
    /// The thesis's quintic (§4.1) over the segment's duration.
    #[default]
    Quintic,
    /// A jerk-limited double-S.
    DoubleS(DoubleS),
}

/// One straight joint-space segment's time scaling and duration (s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointSegment {
    pub profile: JointMoveProfile,
    pub duration: f64,
}

impl JointSegment {
    /// `(s, ṡ, s̈)` at `t` into the segment.
    pub fn scaling(&self, t: f64) -> (f64, f64, f64) {
        match self.profile {
            JointMoveProfile::Quintic => quintic_time_scaling(t, self.duration),
            JointMoveProfile::DoubleS(d) => d.at(t),
        }
    }

    /// Desired joint position, velocity and acceleration at `t` on the straight joint-space line
    /// from `start` to `goal`.
    pub fn reference(&self, start: &SVector<f64, 7>, goal: &SVector<f64, 7>, t: f64) -> (SVector<f64, 7>, SVector<f64, 7>, SVector<f64, 7>) {
        if self.profile == JointMoveProfile::Quintic {
            // The thesis's reference, bit for bit.
            return super::joint_space::joint_reference(start, goal, t, self.duration);
        }
        let (s, ds, dds) = self.scaling(t);
        let delta = goal - start;
        (start + delta * s, delta * ds, delta * dds)
    }
}

/// The joint-space move to the pre-grasp: straight in joint space, or, where that line would
/// sweep a fingertip through the parcel, through a via configuration above the pre-grasp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointMove {
    /// To the pre-grasp, or to the via configuration.
    pub first: JointSegment,
    /// From the via configuration to the pre-grasp.
    pub second: Option<JointSegment>,
    /// Both together (s).
    pub duration: f64,
}

impl JointMove {
    /// One segment.
    pub fn direct(segment: JointSegment) -> Self {
        Self { first: segment, second: None, duration: segment.duration }
    }

    /// Desired joint position, velocity and acceleration at `t` into the move from `start`
    /// (through `via` if the move has a second segment) to `goal`.
    pub fn reference(&self, start: &SVector<f64, 7>, via: &SVector<f64, 7>, goal: &SVector<f64, 7>, t: f64) -> (SVector<f64, 7>, SVector<f64, 7>, SVector<f64, 7>) {
        match &self.second {
            None => self.first.reference(start, goal, t),
            Some(_) if t < self.first.duration => self.first.reference(start, via, t),
            Some(second) => second.reference(via, goal, t - self.first.duration),
        }
    }
}

/// Samples of the joint-space move's torque check.
const JOINT_MOVE_SAMPLES: usize = 60;

/// The largest ratio of |τ| to its bound over the segment `seg` of both arms
/// (`τ = M q̈ + c(q, q̇) + g`, the arms' own model).
fn joint_segment_torque_ratio(models: &[Arm<7>; 2], start: &[SVector<f64, 7>; 2], goal: &[SVector<f64, 7>; 2], seg: &JointSegment, bounds: &JointBounds) -> f64 {
    let mut worst: f64 = 0.0;
    for k in 0..=JOINT_MOVE_SAMPLES {
        let t = seg.duration * k as f64 / JOINT_MOVE_SAMPLES as f64;
        for arm in 0..2 {
            let (q, qd, qdd) = seg.reference(&start[arm], &goal[arm], t);
            let state = models[arm].state(&q);
            let tau = state.mass_matrix() * qdd + models[arm].bias_forces(&state, &qd);
            for j in 0..7 {
                worst = worst.max(tau[j].abs() / bounds.torque[j]);
            }
        }
    }
    worst
}

/// The shortest quintic from `start` to `goal` inside velocity (`T ≥ 1.875 |Δq|/v`),
/// acceleration (`T² ≥ 5.7735 |Δq|/a`) and jerk (`T³ ≥ 60 |Δq|/j`), both arms (s).
pub fn quintic_joint_min_duration(start: &[SVector<f64, 7>; 2], goal: &[SVector<f64, 7>; 2], bounds: &JointBounds) -> f64 {
    let mut t_min: f64 = 0.0;
    for arm in 0..2 {
        for k in 0..7 {
            let d = (goal[arm][k] - start[arm][k]).abs();
            t_min = t_min.max(1.875 * d / bounds.velocity[k]);
            t_min = t_min.max((10.0 / 3f64.sqrt() * d / bounds.acceleration[k]).sqrt());
            t_min = t_min.max((60.0 * d / bounds.jerk[k]).cbrt());
        }
    }
    t_min
}

/// One straight joint-space segment of both arms from `start` to `goal` in `mode`, asked to last
/// `duration`: `fixed`, the quintic over `duration` or the least longer one inside velocity,
/// acceleration, jerk ([`quintic_joint_min_duration`]) and torque; `fastest`, a double-S along
/// the same line with the bounds of the most constrained joint, slowed until its torque fits.
pub fn joint_segment(mode: TimingMode, models: &[Arm<7>; 2], start: &[SVector<f64, 7>; 2], goal: &[SVector<f64, 7>; 2], bounds: &JointBounds, duration: f64) -> JointSegment {
    let (mut v, mut a, mut j) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for arm in 0..2 {
        for k in 0..7 {
            let d = (goal[arm][k] - start[arm][k]).abs();
            if d > 1e-12 {
                v = v.min(bounds.velocity[k] / d);
                a = a.min(bounds.acceleration[k] / d);
                j = j.min(bounds.jerk[k] / d);
            }
        }
    }
    if !v.is_finite() {
        // Nothing to move: keep the requested duration.
        return JointSegment { profile: JointMoveProfile::Quintic, duration };
    }
    match mode {
        TimingMode::Fixed => {
            let mut seg = JointSegment { profile: JointMoveProfile::Quintic, duration: duration.max(quintic_joint_min_duration(start, goal, bounds)) };
            for _ in 0..40 {
                let ratio = joint_segment_torque_ratio(models, start, goal, &seg, bounds);
                if ratio <= 1.0 {
                    break;
                }
                seg.duration *= ratio.sqrt().clamp(1.01, 1.5);
            }
            seg
        }
        TimingMode::Fastest => {
            let mut scale = 1.0;
            let mut seg = JointSegment::default();
            for _ in 0..40 {
                let d = DoubleS::fastest(v, a * scale, j * scale);
                seg = JointSegment { profile: JointMoveProfile::DoubleS(d), duration: d.duration() };
                if joint_segment_torque_ratio(models, start, goal, &seg, bounds) <= 1.0 {
                    break;
                }
                scale *= 0.8;
            }
            seg
        }
    }
}

/// Samples of the fingertips' sweep along a joint-space segment.
const SWEEP_SAMPLES: usize = 40;

/// Whether a fingertip (sphere of `radius`) of either arm comes within `margin` of the box
/// `centre ± half` anywhere on the straight joint-space segment from `start` to `goal`.
pub fn segment_sweeps_box(models: &[Arm<7>; 2], start: &[SVector<f64, 7>; 2], goal: &[SVector<f64, 7>; 2], centre: &Vector3<f64>, half: &Vector3<f64>, radius: f64, margin: f64) -> bool {
    (0..=SWEEP_SAMPLES).any(|k| {
        let s = k as f64 / SWEEP_SAMPLES as f64;
        (0..2).any(|arm| {
            let q = start[arm] + (goal[arm] - start[arm]) * s;
            let tip = se3::translation(&models[arm].forward_kinematics_world(&q));
            let outside = (tip - centre).abs() - half;
            outside.map(|d| d.max(0.0)).norm() < radius + margin
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The planner's iteration cap leaves a margin of three: from a seed 0.3 rad (per joint, at
    /// most) off a reachable pose, both chains converge to 1e-9 within a third of it.
    #[test]
    fn the_planner_ik_converges_well_within_its_iteration_cap() {
        use crate::model::reference::{random_theta, random_vector};
        use rand::SeedableRng;
        fn check<const N: usize>(arm: &Arm<N>, seed: u64) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let options = IkOptions { max_iterations: PLANNER_IK_ITERATIONS / 3, ..planner_ik_options(1e-9) };
            for k in 0..200 {
                let solution = random_theta(arm, &mut rng) * 0.8;
                let start = solution + random_vector::<N>(&mut rng, 0.3);
                let target = arm.forward_kinematics(&solution);
                arm.inverse_kinematics(&target, &start, &options).unwrap_or_else(|e| panic!("case {k}: {e}"));
            }
        }
        check(&Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa"), 7);
        check(&Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa"), 6);
    }

    #[test]
    fn a_double_s_runs_from_rest_to_rest_inside_its_bounds() {
        for (v, a, j) in [(1.0, 2.0, 10.0), (0.5, 8.0, 40.0), (5.0, 1.0, 2.0), (3.0, 30.0, 50.0)] {
            let d = DoubleS::fastest(v, a, j);
            let t = d.duration();
            assert_eq!(d.at(t), (1.0, 0.0, 0.0));
            // End of the profile by integration, just before its end.
            let (s, sd, _) = d.at(t * (1.0 - 1e-9));
            assert!((s - 1.0).abs() < 1e-6 && sd.abs() < 1e-6, "{v} {a} {j}: s {s} ṡ {sd}");
            let (mut vmax, mut amax) = (0.0f64, 0.0f64);
            for k in 0..=1000 {
                let (_, sd, sdd) = d.at(t * k as f64 / 1000.0);
                vmax = vmax.max(sd);
                amax = amax.max(sdd.abs());
            }
            assert!(vmax <= v * (1.0 + 1e-9) && amax <= a * (1.0 + 1e-9), "{v} {a} {j}: {vmax} {amax}");
        }
        // A long move reaches the speed bound without reaching a (v j < a²): T = 1/v + 2 √(v/j).
        let d = DoubleS::fastest(0.5, 8.0, 40.0);
        assert!((d.duration() - (2.0 + 2.0 * (0.5f64 / 40.0).sqrt())).abs() < 1e-12, "{}", d.duration());
    }

    #[test]
    fn the_friction_bound_follows_eq_3_4() {
        let p = Params::default();
        // 0.5 × 600 N for s = 1.5, μ = 0.8, 8 kg: 300 / (1.875 × 8) = 20 m/s².
        assert!((friction_acceleration_bound(&p) - 20.0).abs() < 1e-12);
    }

    /// A stage of one joint with q' = 1, q'' = 0, v = 2, a = 3: x ∈ [0, 4], and at rest the
    /// largest u is 3.
    #[test]
    fn a_stage_eliminates_u_exactly() {
        let mut st = Stage { rows: [Row::default(); MAX_ROWS], n: 0 };
        st.push(0.0, 1.0, 4.0);
        st.push(1.0, 0.0, 3.0);
        st.push(-1.0, 0.0, 3.0);
        st.push(0.0, -1.0, 0.0);
        assert_eq!(st.x_range(), Some((0.0, 4.0)));
        assert_eq!(st.max_u(0.0), Some(3.0));
        // With the next set x + 2Δu ≤ 1, Δ = 0.5: x ≤ 1 + u, u ≥ -3: x ≤ 4 still, and at x = 0, u ≤ 1.
        st.push(1.0, 1.0, 1.0);
        assert_eq!(st.max_u(0.0), Some(1.0));
    }
}
