//! Adaptive mass estimator (thesis §3.4, eqs. 3.32–3.39 and 4.1).
//!
//! Per arm, the forward dynamics with the parcel as a point mass at the fingertip give, joint by
//! joint (eq. 3.38),
//!
//! ```text
//! m_p · (J_bᵀ G_p J_b θ̈ + g_1(θ))  =  τ − g_robot(θ) − c(θ, θ̇) − J_bᵀ F_tip − M_robot(θ) θ̈
//!        └──── regressor φ ────┘      └──────────────────── residual r ────────────────────┘
//! ```
//!
//! so each joint i yields an estimate `m̂_i = r_i / φ_i`. The thesis averages a chosen set of
//! joints and low-pass filters the mean (eq. 3.39/4.1). A joint whose regressor passes through
//! zero (the thesis's joints 1, 4 and 6) makes its `m̂_i` blow up; the least-squares form
//! `m̂ = Σ φ_i r_i / Σ φ_i²` over the chosen joints weights each joint by how much it sees the
//! mass, and is offered as the better option.
//!
//! This file holds the whole estimator: the payload regressor (also the payload's weight in ĝ,
//! eq. 3.41), the residual, the gate, the per-joint samples and the filter.

use nalgebra::{Matrix4, Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::arm_eval::{ArmEval, PayloadInertia};
use super::hybrid::constraint_body;
use super::io::Inputs;
use super::params::Params;
use super::serde_matrix;
use crate::model::{ChainMode, FULL7_DOFS, LOCKED_A3_DOFS, se3};

/// Height above its rest position at which the parcel counts as lifted off the floor (m).
pub const LIFT_OFF_HEIGHT: f64 = 0.003;

/// How the per-joint estimates are combined into one sample before filtering.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateCombination {
    /// The thesis: the plain mean of `r_i / φ_i` over the selected joints (eq. 3.39).
    #[default]
    Mean,
    /// Least squares over the selected joints: `Σ φ_i r_i / Σ φ_i²`.
    LeastSquares,
}

/// Parameters of the mass estimator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// Use the estimate in the model and the x force (eqs. 3.40–3.41). Off: the thesis's
    /// non-adaptive controller (the estimate is still computed and reported).
    pub adaptive: bool,
    /// Which joints A1…A7 contribute. Thesis: its joints 2 and 3 of the 6-DoF arm, i.e. A2, A4.
    pub joints: [bool; 7],
    /// Filter gain K_filter per control step (eq. 3.39). Thesis: 0.05 at 240 Hz.
    pub filter_gain: f64,
    /// How the selected joints are combined.
    pub combination: EstimateCombination,
    /// A joint whose regressor |φ_i| is below this (N·m per kg) is skipped in the mean.
    pub min_regressor: f64,
    /// Put the estimated payload into the mass matrix too (eq. 3.40), not only into gravity
    /// (eq. 3.41). The thesis does; off by default, because the parcel hangs on the fingertips
    /// through compliant friction contacts, not rigidly: scaling the feedback by the parcel's
    /// inertia raises the gains the arm alone sees above that coupling's resonance, and at
    /// 240 Hz the normal forces then oscillate at the Nyquist rate (measured: 5 kg, 0.2 m,
    /// 2 s: contact lost 0.6 s into the carry with it, success without).
    pub payload_inertia: bool,
    /// Without `payload_inertia`, put the estimated payload into the mass matrix along the
    /// vertical alone: there friction carries the parcel's weight and it moves with the
    /// fingertips, while along the push the squeeze is force-controlled and across it the parcel
    /// swings about the grasp axis on torsional friction (not in the thesis). Without it a
    /// heavy parcel's pull on the fingertip turns the tool about the wrist, a direction the
    /// model sees as light (A5–A7 only), and the fingertip sags: 24 mm at arm 2 as warehouse
    /// episode 1342's carry brakes its descent, the grasp line tilting by 7.7° and the parcel
    /// pitching by 10°, which it still did as it met the floor.
    pub vertical_payload_inertia: bool,
    /// The estimate at lift-off (kg), from which the filter adapts; the thesis starts from 0.
    /// Until the filter has caught up, the arms carry the prior's weight in their model: from 0
    /// a heavy parcel lagged its lift by 12 mm and the arms' catch-up took A4 past its datasheet
    /// speed. The default is the middle of what the cell lifts (`squeeze_mass_kg` = 8 kg the most).
    pub prior_mass_kg: f64,
}

impl EstimatorParams {
    /// Where the estimated payload's inertia enters M̂: the whole point mass with
    /// `payload_inertia`, else along the vertical with `vertical_payload_inertia`, else nowhere.
    pub fn inertia(&self) -> PayloadInertia {
        match (self.payload_inertia, self.vertical_payload_inertia) {
            (true, _) => PayloadInertia::Full,
            (false, true) => PayloadInertia::Vertical,
            (false, false) => PayloadInertia::None,
        }
    }
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            adaptive: true,
            joints: [false, true, false, true, false, false, false],
            filter_gain: 0.05,
            combination: EstimateCombination::Mean,
            min_regressor: 0.5,
            payload_inertia: false,
            vertical_payload_inertia: true,
            prior_mass_kg: 4.0,
        }
    }
}

/// One sample of the parcel mass carried by one arm, from the residual `r` and regressor `φ`
/// of eq. 3.38, over the selected joints. `None` when no selected joint sees the mass.
pub fn mass_sample<const N: usize>(
    p: &EstimatorParams,
    joint_of_dof: &[usize; N],
    residual: &[f64; N],
    regressor: &[f64; N],
) -> Option<f64> {
    let (mut num, mut den, mut count) = (0.0, 0.0, 0usize);
    for k in 0..N {
        let (r, phi) = (residual[k], regressor[k]);
        if !p.joints[joint_of_dof[k]] || phi.abs() < p.min_regressor {
            continue;
        }
        match p.combination {
            EstimateCombination::Mean => num += r / phi, // eq. 3.38, joint by joint
            EstimateCombination::LeastSquares => {
                num += phi * r;
                den += phi * phi;
            }
        }
        count += 1;
    }
    match (count, p.combination) {
        (0, _) => None,
        (n, EstimateCombination::Mean) => Some(num / n as f64),
        (_, EstimateCombination::LeastSquares) => Some(num / den),
    }
}

/// First-order filter of eq. 3.39: `m̂(k) = m̂(k−1) + K (sample − m̂(k−1))`.
pub fn filter_mass(previous: f64, sample: f64, gain: f64) -> f64 {
    previous + gain * (sample - previous)
}

/// Joint torques per kilogram of parcel carried at the contact: `J_bᵀ [c × f; f]` with
/// `f = Rᵀ(a − g)` the force per unit mass the fingertip applies to hold and accelerate it
/// (`accel_minus_gravity` = a − g, world) and `c = r d_b` the contact point in the fingertip
/// frame (`push` the arm's push direction, `r` the fingertip radius). The thesis's point mass at
/// the fingertip centre (eqs. 3.36, 3.38) drops the moment `c × f` of the friction force about
/// the centre (r·m g ≈ 1 N·m for 2.5 kg), which biases m̂ by about 7 %.
pub fn payload_regressor(
    jacobian_body: &SMatrix<f64, 6, 7>,
    pose_world: &Matrix4<f64>,
    push: &Vector3<f64>,
    fingertip_radius: f64,
    accel_minus_gravity: &Vector3<f64>,
) -> SVector<f64, 7> {
    let r = se3::rotation(pose_world);
    let f = r.tr_mul(accel_minus_gravity);
    let contact = r.tr_mul(push) * fingertip_radius;
    jacobian_body.tr_mul(&se3::stack(&contact.cross(&f), &f))
}

/// What one arm did in the last step, for differencing: its torque, joint velocity and
/// fingertip velocity (world).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmHistory {
    #[serde(with = "serde_matrix")]
    pub tau: SVector<f64, 7>,
    #[serde(with = "serde_matrix")]
    pub qd: SVector<f64, 7>,
    #[serde(with = "serde_matrix")]
    pub tip_velocity: Vector3<f64>,
}

/// The estimator's state: each arm's filtered estimate of the mass it carries, and what each
/// arm did in the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimatorState {
    pub mass_arm: [f64; 2],
    pub last: [ArmHistory; 2],
}

/// What the estimator reads of the plan besides the parameters.
#[derive(Clone, Copy, Debug)]
pub struct EstimatorContext<'a> {
    pub params: &'a Params,
    pub push: &'a [Vector3<f64>; 2],
    /// The carry's path parameter s ∈ [0, 1] now.
    pub carry_progress: f64,
}

impl EstimatorState {
    /// m̂, the sum of both arms' estimates.
    pub fn mass_estimate(&self) -> f64 {
        self.mass_arm.iter().sum()
    }

    /// One step of the estimator during the carry (eqs. 3.38, 3.39/4.1): per arm the residual
    /// r and regressor φ, the per-joint samples `r_i/φ_i` (returned, NaN where φ_i = 0), and,
    /// when the gate is open, one filtered sample. `spin_moment` is the moment about the
    /// grasp axis that the last step asked of both contacts.
    ///
    /// The gate: the parcel is clear of the floor (by [`LIFT_OFF_HEIGHT`]), both fingertips push
    /// at least a quarter of the squeeze mass in newtons, and the carry is not in its last 10 %
    /// (before touch-down the floor takes over part of the load, which the residual would hold).
    pub fn update(&mut self, ctx: &EstimatorContext, evals: [&ArmEval; 2], inputs: &Inputs, spin_moment: f64, h: f64) -> [[f64; 7]; 2] {
        let p = ctx.params;
        let s = ctx.carry_progress;
        let lifted = inputs.parcel_position[2] > p.trajectory.pick[2].min(p.trajectory.place[2]) + LIFT_OFF_HEIGHT;
        let squeezed = inputs.normal_force.iter().all(|&f| f > 0.25 * p.squeeze_mass_kg);
        let gate = lifted && squeezed && s <= 0.9;
        // The normal force acts along the face's normal, which turns with the parcel: a parcel
        // pitched by φ tilts a squeeze N into a vertical N sin φ that is not weight.
        let [w, x, y, z] = inputs.parcel_quat;
        let parcel = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let mut samples = [[0.0; 7]; 2];
        for arm in 0..2 {
            let e = evals[arm];
            let last = &self.last[arm];
            let qdd = (e.qd - last.qd) / h;
            let rotation = se3::rotation(&e.pose);
            let a = constraint_body(&rotation, &(parcel * ctx.push[arm]));
            let f_tip = a * inputs.normal_force[arm];
            // The tip's wrench on the parcel besides the weight it carries: the push, and the
            // moment about the grasp axis that the last step asked for.
            let moment = rotation.transpose() * ctx.push[0] * (0.5 * spin_moment);
            let f_tip = f_tip + se3::stack(&moment, &Vector3::zeros());
            let residual = last.tau - e.bias_robot - e.jacobian_body.tr_mul(&f_tip) - e.mass_matrix_robot * qdd;
            // φ = J_vᵀ Rᵀ (a_tip − g): the payload's inertia and weight (eq. 3.38), with the tip's
            // acceleration differenced from its velocity rather than taken as J_v θ̈, which
            // drops J̇θ̇ (4 % of m̂ at the 2 s trajectory's turns).
            let tip_accel = (e.fingertip_velocity() - last.tip_velocity) / h;
            let regressor = payload_regressor(&e.jacobian_body, &e.pose, &ctx.push[arm], p.fingertip_radius, &(tip_accel - Vector3::from(p.gravity)));
            let (r, phi): ([f64; 7], [f64; 7]) = (residual.into(), regressor.into());
            for j in 0..7 {
                samples[arm][j] = if phi[j] != 0.0 { r[j] / phi[j] } else { f64::NAN };
            }
            if !gate {
                continue;
            }
            let sample = match p.chain {
                ChainMode::LockedA3 => {
                    let pick = |v: &[f64; 7]| LOCKED_A3_DOFS.map(|k| v[k]);
                    mass_sample(&p.estimator, &LOCKED_A3_DOFS, &pick(&r), &pick(&phi))
                }
                ChainMode::Full7 => mass_sample(&p.estimator, &FULL7_DOFS, &r, &phi),
            };
            if let Some(sample) = sample.filter(|m| m.is_finite()) {
                self.mass_arm[arm] = filter_mass(self.mass_arm[arm], sample, p.estimator.filter_gain);
            }
        }
        samples
    }

    /// Remember what `arm` did this step, for the next step's differences.
    pub fn remember(&mut self, arm: usize, tau: Option<SVector<f64, 7>>, eval: &ArmEval) {
        let last = &mut self.last[arm];
        if let Some(tau) = tau {
            last.tau = tau;
        }
        last.qd = eval.qd;
        last.tip_velocity = eval.fingertip_velocity();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOFS: [usize; 6] = [0, 1, 3, 4, 5, 6];

    #[test]
    fn recovers_a_mass_from_consistent_residuals() {
        let phi = [0.0, 9.0, -3.0, 0.1, 2.0, 1e-9];
        let residual = phi.map(|f| 2.5 * f);
        for combination in [EstimateCombination::Mean, EstimateCombination::LeastSquares] {
            let p = EstimatorParams { joints: [true; 7], combination, ..Default::default() };
            let m = mass_sample(&p, &DOFS, &residual, &phi).unwrap();
            assert!((m - 2.5).abs() < 1e-12, "{combination:?}: {m}");
        }
    }

    #[test]
    fn thesis_selection_uses_a2_and_a4_only() {
        let p = EstimatorParams::default();
        let phi = [5.0, 8.0, 4.0, 5.0, 5.0, 5.0];
        // A2 (dof 1) says 2 kg, A4 (dof 2) says 3 kg, the others say nonsense.
        let residual = [100.0, 16.0, 12.0, -100.0, 1e6, 7.0];
        assert_eq!(mass_sample(&p, &DOFS, &residual, &phi), Some(2.5));
    }

    #[test]
    fn no_sample_when_no_selected_joint_sees_the_mass() {
        let p = EstimatorParams::default();
        assert_eq!(mass_sample(&p, &DOFS, &[1.0; 6], &[0.0; 6]), None);
    }

    /// An arm at rest holding 2.5 kg at the contact and pushing 10 N: the residual is exactly
    /// 2.5 φ at every joint, so every per-joint sample is 2.5 kg, and with the gate open one
    /// filter step moves the estimate by K·2.5 (eq. 3.39); with the parcel on the floor the
    /// samples are still reported but the estimate does not move.
    #[test]
    fn a_static_payload_gives_its_mass_at_every_joint_and_one_filter_step() {
        use crate::control::arm_eval::{ArmEval, Payload};
        use crate::model::{Arm, ChainMode};
        let params = Params::default();
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let q = SVector::<f64, 7>::from([0.3, 0.8, 0.0, -1.2, 0.1, 0.9, -0.2]);
        let state = arm.state(&q);
        let payload = Payload { mass: 0.0, inertia: PayloadInertia::None, unit_weight: SVector::zeros() };
        let e = ArmEval::new(&state, &SVector::zeros(), None, &payload);
        let push = [Vector3::x(), -Vector3::x()];
        let phi = payload_regressor(&e.jacobian_body, &e.pose, &push[0], params.fingertip_radius, &-Vector3::from(params.gravity));
        let f_tip = constraint_body(&se3::rotation(&e.pose), &push[0]) * 10.0;
        let tau = e.bias_robot + e.jacobian_body.transpose() * f_tip + phi * 2.5;
        let mut est = EstimatorState { last: [ArmHistory { tau, ..ArmHistory::default() }; 2], ..EstimatorState::default() };
        let ctx = EstimatorContext { params: &params, push: &[push[0]; 2], carry_progress: 0.0 };
        let lifted = Inputs { time: 0.5, normal_force: [10.0; 2], parcel_position: [0.0, -0.4, 0.2], parcel_quat: [1.0, 0.0, 0.0, 0.0], ..Inputs::default() };
        let samples = est.update(&ctx, [&e, &e], &lifted, 0.0, 1.0 / 240.0);
        for j in 0..7 {
            if phi[j].abs() > 1e-9 {
                assert!((samples[0][j] - 2.5).abs() < 1e-9, "A{}: {}", j + 1, samples[0][j]);
            }
        }
        assert!((est.mass_arm[0] - 0.05 * 2.5).abs() < 1e-12, "{}", est.mass_arm[0]);
        let on_floor = Inputs { parcel_position: [0.0, -0.4, 0.1], ..lifted };
        let mut frozen = EstimatorState { last: est.last, ..EstimatorState::default() };
        frozen.update(&ctx, [&e, &e], &on_floor, 0.0, 1.0 / 240.0);
        assert_eq!(frozen.mass_arm, [0.0; 2]);
    }

    #[test]
    fn filter_converges_geometrically() {
        let mut m = 0.0;
        for _ in 0..100 {
            m = filter_mass(m, 4.0, 0.05);
        }
        let expected = 4.0 * (1.0 - 0.95f64.powi(100));
        assert!((m - expected).abs() < 1e-12);
    }
}
