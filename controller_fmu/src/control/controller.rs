//! The controller of both arms as one pure step function: `Controller::new(Params)` and
//! `Controller::step(&Inputs, h, &mut Outputs)`. No allocation, no I/O, no clock inside `step`.

use nalgebra::{Matrix3, Matrix4, Quaternion, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::estimator::{filter_mass, mass_sample};
use super::force_closure::{
    external_force_x, required_internal_force, slip_internal_force, spin_holding_moment, split_push_forces,
    torsional_internal_force,
};
use super::hybrid::{ArmDynamics, HybridState, HybridTarget, HybridTorques, constraint_body, hybrid_torques};
use super::joint_space::{computed_torque, joint_reference};
use super::params::{ChainMode, ParamError, Params, SqueezeMass};
use super::supervisor::{Failure, Phase, Timeline};
use super::trajectory::{ParcelReference, quintic_time_scaling};
use crate::model::{Arm, ChainMode as ModelChain, IkOptions, se3};

/// Number of joints of one arm.
pub const N_JOINTS: usize = 7;
/// The joints of the thesis's 6-DoF arm (A3 held): indices of A1, A2, A4, A5, A6, A7.
pub const LOCKED_A3_DOFS: [usize; 6] = [0, 1, 3, 4, 5, 6];
const FULL_DOFS: [usize; 7] = [0, 1, 2, 3, 4, 5, 6];
/// Index of A3.
const A3: usize = 2;
/// Height above its rest position at which the parcel counts as lifted off the floor (m).
const LIFT_OFF_HEIGHT: f64 = 0.003;
/// Points along the carry at which `Controller::new` checks the reach.
const REACH_SAMPLES: usize = 8;
/// How far inside its position limits every joint must stay at the poses `Controller::new`
/// checks (rad).
pub const JOINT_LIMIT_MARGIN: f64 = 0.15;
/// Smallest singular value of the task Jacobian at the poses `Controller::new` checks.
pub const MIN_SIGMA: f64 = 0.03;

/// Everything the controller reads in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// Time since the start of the episode (s).
    pub time: f64,
    /// Joint positions A1…A7 of arm 1 and arm 2 (rad).
    pub q: [[f64; N_JOINTS]; 2],
    /// Joint velocities (rad/s).
    pub qd: [[f64; N_JOINTS]; 2],
    /// Normal force at each fingertip (N, ≥ 0).
    pub normal_force: [f64; 2],
    /// Parcel centre position, world frame (m).
    pub parcel_position: [f64; 3],
    /// Parcel orientation, unit quaternion `[w, x, y, z]`.
    pub parcel_quat: [f64; 4],
}

impl Inputs {
    /// Whether every input is finite.
    pub fn is_finite(&self) -> bool {
        let arrays = self.q.iter().chain(self.qd.iter()).flatten();
        self.time.is_finite()
            && arrays.chain(&self.normal_force).chain(&self.parcel_position).chain(&self.parcel_quat).all(|v| v.is_finite())
    }
}

/// Everything the controller writes in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// Joint torques of arm 1 and arm 2 (N·m).
    pub tau: [[f64; N_JOINTS]; 2],
    /// Feedforward part of τ (§4.2.4).
    pub tau_feedforward: [[f64; N_JOINTS]; 2],
    /// Feedback part of τ (§4.2.4).
    pub tau_feedback: [[f64; N_JOINTS]; 2],
    /// Current phase.
    pub phase: Phase,
    /// Why the episode failed, if it did.
    pub failure: Option<Failure>,
    /// Estimated parcel mass m̂ (kg), the sum of both arms' estimates.
    pub mass_estimate: f64,
    /// Each arm's filtered estimate of the mass it carries (kg).
    pub mass_estimate_arm: [f64; 2],
    /// The latest per-joint samples `r_i/φ_i` of each arm (kg; NaN where φ_i = 0), table 4.1.
    pub mass_estimate_joint: [[f64; N_JOINTS]; 2],
    /// Desired push force of each arm (N).
    pub force_desired: [f64; 2],
    /// Required internal force f_i (eq. 3.4) (N).
    pub force_internal: f64,
    /// Desired external force along x (eq. 3.6) (N).
    pub force_external: f64,
    /// Desired parcel position (m).
    pub parcel_desired: [f64; 3],
    /// Fingertip positions from the model's forward kinematics, world frame (m).
    pub fingertip_position: [[f64; 3]; 2],
    /// Pose error X_e of each arm, `[ω; v]` (rad, m).
    pub pose_error: [[f64; 6]; 2],
    /// Slip of the parcel relative to the fingertips since lift-off (m).
    pub slip: f64,
    /// Smallest singular value of each arm's task Jacobian.
    pub sigma_min: [f64; 2],
}

/// The model quantities of one arm at one state, all seven joints.
#[derive(Clone, Copy, Debug)]
struct ArmEval {
    pose: Matrix4<f64>,
    jacobian_body: SMatrix<f64, 6, 7>,
    /// M̂(θ): the arm's mass matrix, plus the payload's when the model carries it (eq. 3.40).
    mass_matrix: SMatrix<f64, 7, 7>,
    /// ĝ(θ) (+ c(θ, θ̇)): the arm's bias plus the payload's weight (eq. 3.41).
    bias: SVector<f64, 7>,
    /// The arm alone: M_robot(θ) and g_robot(θ) (+ c), for the estimator (eq. 3.38).
    mass_matrix_robot: SMatrix<f64, 7, 7>,
    bias_robot: SVector<f64, 7>,
}

/// Per-arm state that persists between steps.
#[derive(Clone, Copy, Debug, Default)]
struct ArmState {
    hybrid: HybridState,
    /// Start of the current task-space segment (fingertip pose).
    segment_start: Matrix4<f64>,
    /// Fingertip centre relative to its nominal place on the parcel's face, captured at lift-off
    /// (the x part is unused: x is force-controlled).
    carry_offset: Vector3<f64>,
    /// Desired tool rotation from lift-off to release.
    carry_rotation: Matrix3<f64>,
    /// Joint configuration at the start of the episode.
    start_q: SVector<f64, 7>,
    /// Last output torque, joint velocity and fingertip velocity (world), for the estimator.
    last_tau: SVector<f64, 7>,
    last_qd: SVector<f64, 7>,
    last_tip_velocity: Vector3<f64>,
}

/// One arm's persistent state (integrators, segment start, carry offset and rotation, start
/// configuration, last torque and velocities) as plain arrays, matrices column-major.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmSnapshot {
    pub pose_integral: [f64; 6],
    pub force_integral: f64,
    pub segment_start: [f64; 16],
    pub carry_offset: [f64; 3],
    pub carry_rotation: [f64; 9],
    pub start_q: [f64; 7],
    pub last_tau: [f64; 7],
    pub last_qd: [f64; 7],
    pub last_tip_velocity: [f64; 3],
}

/// Everything [`Controller::step`] mutates, from [`Controller::snapshot`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSnapshot {
    pub arms: [ArmSnapshot; 2],
    pub phase: Phase,
    pub failure: Option<Failure>,
    pub started: bool,
    pub mass_estimate_arm: [f64; 2],
    pub lift_slip_ref: [f64; 2],
    pub grip: GripState,
}

/// The grip during the carry: the parcel's turn about the grasp axis and the moment that holds
/// it, its slip between the fingertips and the squeeze that stops it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GripState {
    /// Parcel orientation at lift-off, `[w, x, y, z]`.
    pub reference: [f64; 4],
    /// The last step's turn about the grasp axis (rad).
    pub last_spin: f64,
    /// ∫ turn dt (rad·s).
    pub integral: f64,
    /// The moment the spin loop asks of the two contacts (N·m), before the bound of what they
    /// hold at their present normal forces; it sets the torsional squeeze.
    pub moment_demand: f64,
    /// The moment both fingertips were asked to exert, within that bound (N·m, about +x).
    pub moment: f64,
    /// The last step's slip of the parcel between the fingertips since lift-off (m).
    pub last_slip: f64,
    /// The internal force that slip has demanded so far (N), see
    /// [`slip_internal_force`](super::force_closure::slip_internal_force).
    pub slip_force: f64,
}

/// The controller of both arms.
#[derive(Clone, Debug)]
pub struct Controller {
    params: Params,
    /// Each arm's model, all seven joints, with its base pose in the world.
    models: [Arm<7>; 2],
    /// The same arms with A3 held, for the inverse kinematics of the 6-DoF mode.
    models_locked: [Arm<6>; 2],
    push: [Vector3<f64>; 2],
    pregrasp_q: [SVector<f64, 7>; 2],
    /// Each arm's tool pitch (rad), chosen at construction for reach.
    tool_pitch: [f64; 2],
    timeline: Timeline,
    arms: [ArmState; 2],
    phase: Phase,
    failure: Option<Failure>,
    started: bool,
    mass_estimate_arm: [f64; 2],
    lift_slip_ref: [f64; 2],
    grip: GripState,
}

impl Controller {
    /// Build the controller: validate the parameters, load the robot model, and solve the
    /// inverse kinematics of the pre-grasp and place poses (so an unreachable task is refused
    /// here rather than discovered mid-episode).
    ///
    /// # Errors
    /// [`ParamError`] for a parameter out of range or a pose out of reach.
    pub fn new(params: Params) -> Result<Self, ParamError> {
        Self::from_urdf(params, crate::model::IIWA14_URDF)
    }

    /// As [`new`](Self::new), with the arms' model built from the URDF text `urdf` (to the
    /// fingertip link [`DEFAULT_TIP`](crate::model::DEFAULT_TIP)) instead of the embedded one.
    ///
    /// # Errors
    /// [`ParamError`] for a parameter out of range or a pose out of reach;
    /// [`ParamError::Model`] if the URDF does not give the iiwa's chain.
    pub fn from_urdf(params: Params, urdf: &str) -> Result<Self, ParamError> {
        params.validate()?;
        let d = params.base_half_spacing;
        let bases = [
            se3::transform(&Matrix3::identity(), &Vector3::new(-d, 0.0, 0.0)),
            se3::transform(&rot_z_pi(), &Vector3::new(d, 0.0, 0.0)),
        ];
        let gravity = Vector3::from(params.gravity);
        let model_error = |e: crate::model::ModelError| ParamError::Model(e.to_string());
        let build7 = |base: &Matrix4<f64>| {
            Arm::<7>::from_urdf_str(urdf, crate::model::DEFAULT_TIP, ModelChain::Full7)?.with_base_pose(base)?.with_gravity(&gravity)
        };
        let build6 = |base: &Matrix4<f64>| {
            Arm::<6>::from_urdf_str(urdf, crate::model::DEFAULT_TIP, ModelChain::LockedA3)?.with_base_pose(base)?.with_gravity(&gravity)
        };
        let models = [build7(&bases[0]).map_err(model_error)?, build7(&bases[1]).map_err(model_error)?];
        let models_locked = [build6(&bases[0]).map_err(model_error)?, build6(&bases[1]).map_err(model_error)?];
        let push = [Vector3::x(), -Vector3::x()];
        let mut c = Self {
            params,
            models,
            models_locked,
            push,
            pregrasp_q: [SVector::zeros(); 2],
            tool_pitch: [params.tool_pitch; 2],
            timeline: Timeline::new(&params.schedule, params.trajectory.duration),
            arms: [ArmState::default(); 2],
            phase: Phase::PreGrasp,
            failure: None,
            started: false,
            mass_estimate_arm: [0.0; 2],
            lift_slip_ref: [0.0; 2],
            grip: GripState::default(),
        };
        for arm in 0..2 {
            // The configured pitch first; where the arm cannot do the whole task with it (a
            // parcel far from or near to its base), the next pitch that it can.
            let mut first_error = None;
            for pitch in tool_pitch_candidates(params.tool_pitch) {
                match c.check_reach(arm, pitch) {
                    Ok(q) => {
                        (c.pregrasp_q[arm], c.tool_pitch[arm]) = (q, pitch);
                        first_error = None;
                        break;
                    }
                    // Report why the configured pitch fails: the others are fallbacks.
                    Err(e) => first_error = first_error.or(Some(e)),
                }
            }
            if let Some(e) = first_error {
                return Err(e);
            }
        }
        Ok(c)
    }

    /// Solve the inverse kinematics of `arm`'s pre-grasp, grasp, carry and place poses with the
    /// tool pitched down by `pitch`; the pre-grasp configuration, or why a pose is out of reach.
    fn check_reach(&self, arm: usize, pitch: f64) -> Result<SVector<f64, 7>, ParamError> {
        let traj = self.params.trajectory;
        let pre = self.fingertip_target(arm, traj.pick, self.params.schedule.clearance, pitch);
        let pregrasp = self.solve_ik_seeded(arm, &pre, "trajectory.pick", "pre-grasp")?;
        self.clear_of_joint_limits(arm, &pregrasp, "trajectory.pick", "pre-grasp")?;
        // The carry keeps the grasp's orientation: check the path is reachable with it.
        let grasp = self.fingertip_target(arm, traj.pick, 0.0, pitch);
        let at = |centre: [f64; 3]| {
            let offset = Vector3::from(centre) - Vector3::from(traj.pick);
            se3::transform(&se3::rotation(&grasp), &(se3::translation(&grasp) + offset))
        };
        // The place on its own first, so that an unreachable place is named as such.
        self.solve_ik_seeded(arm, &at(traj.place), "trajectory.place", "place")?;
        let mut q = self.solve_ik(arm, &grasp, &pregrasp, "trajectory.pick", "grasp")?;
        self.clear_of_joint_limits(arm, &q, "trajectory.pick", "grasp")?;
        for k in 1..=REACH_SAMPLES {
            let s = k as f64 / REACH_SAMPLES as f64;
            let what = if k == REACH_SAMPLES { "place" } else { "carry" };
            q = self.solve_ik(arm, &at(traj.reference(s * traj.duration).position), &q, "trajectory", what)?;
            self.clear_of_joint_limits(arm, &q, "trajectory", what)?;
        }
        Ok(pregrasp)
    }

    /// An inverse-kinematics solution is clamped into the joint limits, but the task-space
    /// controller between two checked poses is not: a pose solved within
    /// `JOINT_LIMIT_MARGIN` of a limit (A5 at −2.96 of ±2.967 rad for the 0.3 m parcel at
    /// x = 0.1 m, near arm 2) runs into it mid-carry and flips the wrist.
    /// Likewise a pose solved near a singularity (the arm stretched, or A6 near 0 with the
    /// wrist straight) is reached, but the push chatters there and the carry passes through
    /// it: the task Jacobian's smallest singular value must be at least `MIN_SIGMA`.
    fn clear_of_joint_limits(&self, arm: usize, q: &SVector<f64, 7>, parameter: &'static str, what: &'static str) -> Result<(), ParamError> {
        let l = self.models[arm].limits();
        let unreachable = |reason: String| Err(ParamError::Unreachable { parameter, arm: arm + 1, what, reason });
        if let Some(j) = (0..7).find(|&j| q[j] < l.position_lower[j] + JOINT_LIMIT_MARGIN || q[j] > l.position_upper[j] - JOINT_LIMIT_MARGIN) {
            return unreachable(format!("A{} at {:.3} rad is within {JOINT_LIMIT_MARGIN} rad of its limit", j + 1, q[j]));
        }
        let state = self.models[arm].state(q);
        let jacobian = state.kinematics().jacobian_body();
        let sigma = match self.params.chain {
            ChainMode::LockedA3 => sigma_min(&SMatrix::<f64, 6, 6>::from_fn(|r, c| jacobian[(r, LOCKED_A3_DOFS[c])])),
            ChainMode::Full7 => sigma_min(jacobian),
        };
        if sigma < MIN_SIGMA {
            return unreachable(format!("near a singularity (smallest singular value {sigma:.3} < {MIN_SIGMA})"));
        }
        Ok(())
    }

    /// The tool pitch each arm runs with: `tool_pitch`, or the first of
    /// [`tool_pitch_candidates`] with which the arm reaches the whole task.
    pub fn tool_pitch(&self) -> [f64; 2] {
        self.tool_pitch
    }

    /// The parameters this controller runs with.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Joint configuration of the pre-grasp pose of `arm` (from IK at construction).
    pub fn pregrasp_configuration(&self, arm: usize) -> [f64; 7] {
        self.pregrasp_q[arm].into()
    }

    /// Back to the state of a new controller with the same parameters.
    pub fn reset(&mut self) {
        self.arms = [ArmState::default(); 2];
        self.phase = Phase::PreGrasp;
        self.failure = None;
        self.started = false;
        self.mass_estimate_arm = [0.0; 2];
        self.lift_slip_ref = [0.0; 2];
        self.grip = GripState::default();
    }

    /// The controller's mutable state: everything [`step`](Self::step) changes, for saving
    /// and restoring (the FMU's `fmi2GetFMUstate`/`fmi2SetFMUstate`).
    pub fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot {
            arms: self.arms.map(|a| ArmSnapshot {
                pose_integral: a.hybrid.pose_integral.into(),
                force_integral: a.hybrid.force_integral,
                segment_start: a.segment_start.as_slice().try_into().expect("4×4"),
                carry_offset: a.carry_offset.into(),
                carry_rotation: a.carry_rotation.as_slice().try_into().expect("3×3"),
                start_q: a.start_q.into(),
                last_tau: a.last_tau.into(),
                last_qd: a.last_qd.into(),
                last_tip_velocity: a.last_tip_velocity.into(),
            }),
            phase: self.phase,
            failure: self.failure,
            started: self.started,
            mass_estimate_arm: self.mass_estimate_arm,
            lift_slip_ref: self.lift_slip_ref,
            grip: self.grip,
        }
    }

    /// Back to the state of `snapshot` (taken from a controller with the same parameters).
    pub fn restore(&mut self, snapshot: &ControllerSnapshot) {
        for (state, a) in self.arms.iter_mut().zip(&snapshot.arms) {
            *state = ArmState {
                hybrid: HybridState { pose_integral: a.pose_integral.into(), force_integral: a.force_integral },
                segment_start: Matrix4::from_column_slice(&a.segment_start),
                carry_offset: a.carry_offset.into(),
                carry_rotation: Matrix3::from_column_slice(&a.carry_rotation),
                start_q: a.start_q.into(),
                last_tau: a.last_tau.into(),
                last_qd: a.last_qd.into(),
                last_tip_velocity: a.last_tip_velocity.into(),
            };
        }
        self.phase = snapshot.phase;
        self.failure = snapshot.failure;
        self.started = snapshot.started;
        self.mass_estimate_arm = snapshot.mass_estimate_arm;
        self.lift_slip_ref = snapshot.lift_slip_ref;
        self.grip = snapshot.grip;
    }

    /// Fingertip pose for `arm` with the parcel centred at `parcel`, the fingertip surface
    /// `gap` away from the parcel face and the tool pitched down by `pitch`.
    fn fingertip_target(&self, arm: usize, parcel: [f64; 3], gap: f64, pitch: f64) -> Matrix4<f64> {
        let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius + gap;
        let p = Vector3::from(parcel) - self.push[arm] * half;
        se3::transform(&self.tool_rotation(arm, &p, pitch), &p)
    }

    /// [`solve_ik`](Self::solve_ik) from each of the elbow-up seeds in turn.
    fn solve_ik_seeded(
        &self,
        arm: usize,
        target_world: &Matrix4<f64>,
        parameter: &'static str,
        what: &'static str,
    ) -> Result<SVector<f64, 7>, ParamError> {
        let mut last = None;
        // A1 turned toward the target, the rest from the table.
        let target_base = se3::trans_inv(self.models[arm].base_pose()) * target_world;
        let a1 = target_base[(1, 3)].atan2(target_base[(0, 3)]);
        for mut seed in ELBOW_UP_SEEDS {
            seed[0] = a1;
            match self.solve_ik(arm, target_world, &SVector::from(seed), parameter, what) {
                Ok(q) => return Ok(q),
                Err(e) => last = Some(e),
            }
        }
        Err(last.expect("there is at least one seed"))
    }

    fn solve_ik(
        &self,
        arm: usize,
        target_world: &Matrix4<f64>,
        seed: &SVector<f64, 7>,
        parameter: &'static str,
        what: &'static str,
    ) -> Result<SVector<f64, 7>, ParamError> {
        let options = IkOptions { tolerance_rotation: 1e-7, tolerance_translation: 1e-7, ..IkOptions::default() };
        let unreachable = |e: crate::model::IkError| ParamError::Unreachable { parameter, arm: arm + 1, what, reason: e.to_string() };
        match self.params.chain {
            ChainMode::Full7 => self.models[arm].inverse_kinematics_world(target_world, seed, &options).map_err(unreachable),
            ChainMode::LockedA3 => {
                let seed6 = SVector::<f64, 6>::from_fn(|r, _| seed[LOCKED_A3_DOFS[r]]);
                let q6 = self.models_locked[arm].inverse_kinematics_world(target_world, &seed6, &options).map_err(unreachable)?;
                let mut q = SVector::<f64, 7>::zeros();
                for (k, &j) in LOCKED_A3_DOFS.iter().enumerate() {
                    q[j] = q6[k];
                }
                Ok(q)
            }
        }
    }

    fn evaluate(&self, arm: usize, q: &SVector<f64, 7>, qd: &SVector<f64, 7>, payload: f64) -> ArmEval {
        let model = &self.models[arm];
        let state = model.state(q);
        let kin = state.kinematics();
        let mut bias_robot = *state.gravity_forces();
        if self.params.coriolis {
            bias_robot += model.coriolis_forces(&state, qd);
        }
        let mass_matrix_robot = *state.mass_matrix();
        let payload_inertia = state.payload_mass_matrix();
        // g_1(θ) (eq. 3.38): the weight of a unit mass hanging on the fingertip at the contact.
        let gravity_unit_payload = self.payload_regressor(arm, kin.jacobian_body(), kin.pose_world(), &-Vector3::from(self.params.gravity));
        let inertia_payload = if self.params.estimator.payload_inertia { payload } else { 0.0 };
        ArmEval {
            pose: *kin.pose_world(),
            jacobian_body: *kin.jacobian_body(),
            mass_matrix: mass_matrix_robot + payload_inertia * inertia_payload, // eq. 3.40
            bias: bias_robot + gravity_unit_payload * payload,                  // eq. 3.41
            mass_matrix_robot,
            bias_robot,
        }
    }

    /// Joint torques per kilogram of parcel carried at the contact: `J_bᵀ [c × f; f]` with
    /// `f = Rᵀ(a − g)` the force per unit mass the fingertip applies to hold and accelerate it
    /// (`accel_minus_gravity` = a − g, world) and `c = r d_b` the contact point in the fingertip
    /// frame. The thesis's point mass at the fingertip centre (eqs. 3.36, 3.38) drops the moment
    /// `c × f` of the friction force about the centre (r·m g ≈ 1 N·m for 2.5 kg), which biases
    /// m̂ by about 7 %.
    fn payload_regressor(
        &self,
        arm: usize,
        jacobian_body: &SMatrix<f64, 6, 7>,
        pose_world: &Matrix4<f64>,
        accel_minus_gravity: &Vector3<f64>,
    ) -> SVector<f64, 7> {
        let rt = se3::rotation(pose_world).transpose();
        let f = rt * accel_minus_gravity;
        let contact = rt * self.push[arm] * self.params.fingertip_radius;
        jacobian_body.transpose() * se3::stack(&contact.cross(&f), &f)
    }

    /// One control step of length `h`.
    pub fn step(&mut self, inputs: &Inputs, h: f64, out: &mut Outputs) {
        *out = Outputs { phase: self.phase, failure: self.failure, ..Outputs::default() };
        if !inputs.is_finite() || !(h > 0.0) {
            self.fail(Failure::Unstable);
            out.phase = self.phase;
            out.failure = self.failure;
            return; // zero torques: nothing finite to compensate
        }
        let q = inputs.q.map(SVector::<f64, 7>::from);
        let qd = inputs.qd.map(SVector::<f64, 7>::from);
        if !self.started {
            self.started = true;
            for arm in 0..2 {
                self.arms[arm].start_q = q[arm];
                self.arms[arm].last_qd = qd[arm];
            }
        }

        let t = inputs.time;
        let (scheduled, since) = self.timeline.phase_at(t);
        if self.failure.is_none() && scheduled != self.phase {
            self.enter_phase(scheduled, &q, inputs);
        }
        let phase = self.phase;
        let p = self.params;

        // Parcel reference and forces (thesis §3.2).
        let reference = self.parcel_reference(t);
        let m_hat: f64 = self.mass_estimate_arm.iter().sum();
        let adaptive = p.estimator.adaptive;
        let squeeze_mass = match p.squeeze_mass {
            SqueezeMass::Fixed => p.squeeze_mass_kg,
            SqueezeMass::EstimatePlusMargin if phase == Phase::Carry && m_hat > 0.0 => {
                (m_hat * (1.0 + p.squeeze_margin)).max(p.squeeze_mass_kg.min(m_hat * 2.0))
            }
            SqueezeMass::EstimatePlusMargin => p.squeeze_mass_kg,
        };
        // Payload in the model: half the estimate on each arm, while carrying (eqs. 3.40–3.41).
        let payload = if adaptive && phase == Phase::Carry { 0.5 * m_hat } else { 0.0 };
        let evals = [0, 1].map(|arm| self.evaluate(arm, &q[arm], &qd[arm], payload));
        for arm in 0..2 {
            out.fingertip_position[arm] = se3::translation(&evals[arm].pose).into();
        }
        // The squeezed parcel moves with the fingertips along x.
        let parcel_vx = 0.5 * (0..2).map(|arm| fingertip_velocity_world(&evals[arm], &qd[arm]).x).sum::<f64>();

        let f_eq34 = required_internal_force(&p.force_closure, squeeze_mass, reference.acceleration);
        // The parcel's turn about the grasp axis, held through torsional friction.
        let mut spin_moment = 0.0;
        let last_spin_moment = self.grip.moment; // what the last step's torques exerted
        if phase == Phase::Carry && self.failure.is_none() {
            let fc = &p.force_closure;
            let spin = spin_about_x(&self.grip.reference, &inputs.parcel_quat);
            let rate = (spin - self.grip.last_spin) / h;
            let integral = self.grip.integral + spin * h;
            let demand = spin_holding_moment(fc, squeeze_mass, &p.parcel_size, spin, rate, integral);
            // What the two contacts hold now; beyond it they would slip and spin the tools.
            let capacity = fc.mu_torsion * (inputs.normal_force[0].max(0.0) + inputs.normal_force[1].max(0.0));
            spin_moment = demand.clamp(-capacity, capacity);
            // Anti-windup: integrate only while the contacts can carry the demand.
            let integral = if demand.abs() <= capacity { integral } else { self.grip.integral };
            // A parcel sliding between the fingertips needs more squeeze than eq. 3.4 gave it.
            let slip = self.carry_slip(inputs, out);
            let slip_rate = (slip - self.grip.last_slip) / h;
            let slip_force = slip_internal_force(fc, self.grip.slip_force, f_eq34, slip, slip_rate, h);
            self.grip = GripState {
                last_spin: spin,
                integral,
                moment_demand: demand,
                moment: spin_moment,
                last_slip: slip,
                slip_force,
                ..self.grip
            };
        }
        // The squeeze carries the weight (eq. 3.4), the moment (its torsional analogue) and what
        // slip asked for, the last two until the parcel is set down and released.
        let f_internal = match phase {
            Phase::Carry | Phase::Release => f_eq34
                .max(torsional_internal_force(&p.force_closure, self.grip.moment_demand))
                .max(self.grip.slip_force),
            _ => f_eq34,
        };
        let x_mass = if adaptive { m_hat.max(1.0) } else { p.squeeze_mass_kg };
        let (f_external, ramp) = match phase {
            Phase::Squeeze => (0.0, smooth_ramp(since / (0.5 * self.timeline.duration(phase)))),
            Phase::Carry => {
                let e = reference.position[0] - inputs.parcel_position[0];
                let e_dot = reference.velocity[0] - parcel_vx;
                (external_force_x(&p.force_closure, x_mass, reference.acceleration[0], e, e_dot), 1.0)
            }
            Phase::Release => (0.0, 1.0 - smooth_ramp(since / self.timeline.duration(phase))),
            _ => (0.0, 0.0),
        };
        let push_force = split_push_forces(f_internal * ramp, f_external * ramp);


        if phase == Phase::Carry && self.failure.is_none() {
            self.estimate_mass(&evals, &qd, inputs, last_spin_moment, h, out);
            self.check_carry(&reference, inputs, out);
        }

        for arm in 0..2 {
            let eval = &evals[arm];
            let target = self.arm_target(arm, phase, since, &reference, inputs, push_force[arm], 0.5 * spin_moment, &eval.pose);
            let torques = match (self.phase, target) {
                (Phase::Failed, _) => Ok(hold_torques(eval, &qd[arm], self.params.joint.kd)),
                (_, None) => Ok(self.joint_space_torques(arm, since, eval, &q[arm], &qd[arm])),
                (_, Some(target)) => self.task_space_torques(arm, eval, &target, &q[arm], &qd[arm], h, out),
            };
            match torques {
                Ok((ff, fb)) => {
                    let tau = ff + fb;
                    if tau.iter().all(|v| v.is_finite()) {
                        out.tau[arm] = tau.into();
                        out.tau_feedforward[arm] = ff.into();
                        out.tau_feedback[arm] = fb.into();
                        self.arms[arm].last_tau = tau;
                    } else {
                        self.fail(Failure::Unstable);
                    }
                }
                Err(_) => self.fail(Failure::Unstable),
            }
            self.arms[arm].last_qd = qd[arm];
            self.arms[arm].last_tip_velocity = fingertip_velocity_world(eval, &qd[arm]);
        }

        if phase == Phase::Done && self.failure.is_none() {
            let miss = dist3(&inputs.parcel_position, &p.trajectory.place);
            if miss > p.failure.place_tolerance {
                self.fail(Failure::MissedTarget);
            }
        }
        out.phase = self.phase;
        out.failure = self.failure;
        out.mass_estimate = self.mass_estimate_arm.iter().sum();
        out.mass_estimate_arm = self.mass_estimate_arm;
        out.force_desired = push_force;
        out.force_internal = f_internal * ramp;
        out.force_external = f_external * ramp;
        out.parcel_desired = reference.position;
    }

    fn fail(&mut self, why: Failure) {
        if self.failure.is_none() {
            self.failure = Some(why);
            self.phase = Phase::Failed;
        }
    }

    fn enter_phase(&mut self, next: Phase, q: &[SVector<f64, 7>; 2], inputs: &Inputs) {
        for arm in 0..2 {
            let pose = self.models[arm].forward_kinematics_world(&q[arm]);
            let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius;
            let nominal = Vector3::from(self.params.trajectory.pick) - self.push[arm] * half;
            let rotation = self.tool_rotation(arm, &nominal, self.tool_pitch[arm]);
            let state = &mut self.arms[arm];
            state.hybrid.reset();
            state.segment_start = pose;
            if next == Phase::Carry {
                state.carry_offset = se3::translation(&pose) - nominal;
                state.carry_rotation = rotation;
            }
        }
        if next == Phase::Carry {
            self.lift_slip_ref = self.parcel_minus_tips(inputs, &self.arms.map(|a| a.segment_start));
            self.grip = GripState { reference: inputs.parcel_quat, ..GripState::default() };
        }
        self.phase = next;
    }

    /// Parcel (y, z) relative to the midpoint of the fingertips.
    fn parcel_minus_tips(&self, inputs: &Inputs, poses: &[Matrix4<f64>; 2]) -> [f64; 2] {
        let mid = |i: usize| 0.5 * (poses[0][(i, 3)] + poses[1][(i, 3)]);
        [inputs.parcel_position[1] - mid(1), inputs.parcel_position[2] - mid(2)]
    }

    fn parcel_reference(&self, t: f64) -> ParcelReference {
        let traj = &self.params.trajectory;
        match self.phase {
            Phase::Carry => traj.reference(t - self.timeline.start(Phase::Carry)),
            Phase::Release | Phase::Retreat | Phase::Done => ParcelReference { position: traj.place, ..Default::default() },
            _ => ParcelReference { position: traj.pick, ..Default::default() },
        }
    }

    /// The task-space target of `arm` in `phase`, or `None` for joint-space control.
    #[allow(clippy::too_many_arguments)]
    fn arm_target(
        &self,
        arm: usize,
        phase: Phase,
        since: f64,
        reference: &ParcelReference,
        inputs: &Inputs,
        push_force: f64,
        spin_moment: f64,
        pose: &Matrix4<f64>,
    ) -> Option<HybridTarget> {
        let p = &self.params;
        let (sched, traj) = (&p.schedule, &p.trajectory);
        let free = |goal: Matrix4<f64>, duration: f64| {
            let start = self.arms[arm].segment_start;
            Some(straight_line_target(&start, &goal, since, duration))
        };
        // Away from the placed parcel, translation only: the tool keeps its orientation.
        let retreat = |duration: f64| {
            let start = self.arms[arm].segment_start;
            let mut goal = self.fingertip_target(arm, traj.place, sched.clearance, self.tool_pitch[arm]);
            goal.fixed_view_mut::<3, 3>(0, 0).copy_from(&se3::rotation(&start));
            goal[(1, 3)] = start[(1, 3)];
            goal[(2, 3)] = start[(2, 3)];
            Some(straight_line_target(&start, &goal, since, duration))
        };
        let duration = self.timeline.duration(phase);
        match phase {
            Phase::PreGrasp => None,
            Phase::Approach => free(self.fingertip_target(arm, traj.pick, sched.contact_gap, self.tool_pitch[arm]), duration),
            Phase::Retreat => retreat(duration),
            Phase::Done => retreat(0.0),
            Phase::Squeeze | Phase::Carry | Phase::Release | Phase::Failed => {
                let push = self.push[arm];
                let r = p.fingertip_radius;
                let state = &self.arms[arm];
                // The nominal fingertip centre: the parcel reference, offset to its face.
                let half = 0.5 * p.parcel_size[0] + r;
                let nominal = |v: &[f64; 3]| Vector3::from(*v);
                let (mut position, mut velocity, mut acceleration) = match phase {
                    Phase::Carry => (
                        nominal(&reference.position) - push * half + state.carry_offset,
                        nominal(&reference.velocity),
                        nominal(&reference.acceleration),
                    ),
                    _ => (se3::translation(&state.segment_start), Vector3::zeros(), Vector3::zeros()),
                };
                // The tool keeps one orientation from squeeze to release: any turn of the
                // sphere would roll it over the face and walk the contact point away from the
                // parcel's centre line (a lever for gravity about the contact axis), or spin
                // the parcel about that axis through torsional friction.
                let rotation = match phase {
                    Phase::Squeeze => self.tool_rotation(arm, &position, self.tool_pitch[arm]),
                    _ => state.carry_rotation,
                };
                // Along the push the position is force-controlled: desire where the tip is.
                position.x = pose[(0, 3)];
                velocity.x = 0.0;
                acceleration.x = 0.0;
                let (twist, twist_rate) = desired_body_twist(&rotation, &velocity, &acceleration);
                let target = HybridTarget {
                    pose: se3::transform(&rotation, &position),
                    twist,
                    twist_rate,
                    push_direction: Some(push),
                    force: push_force,
                    measured_force: inputs.normal_force[arm],
                    // About the grasp axis (world x), in the fingertip's frame.
                    moment: se3::rotation(pose).transpose() * Vector3::x() * spin_moment,
                };
                Some(target)
            }
        }
    }

    /// The fingertip's orientation at a fingertip centre `position` outside the carry: the
    /// tool axis lies in the vertical plane through the arm's base and the fingertip (so A5
    /// and A7 stay near zero and the wrist does not flip) and is pitched down by `pitch`:
    /// `z_t = u cos β − ẑ sin β`, `y_t = ẑ × u`, `u` the horizontal direction from the base.
    fn tool_rotation(&self, arm: usize, position: &Vector3<f64>, pitch: f64) -> Matrix3<f64> {
        let base = se3::translation(self.models[arm].base_pose());
        let u = Vector3::new(position.x - base.x, position.y - base.y, 0.0).normalize();
        let y = Vector3::z().cross(&u);
        let z = u * pitch.cos() - Vector3::z() * pitch.sin();
        Matrix3::from_columns(&[y.cross(&z), y, z])
    }

    fn joint_space_torques(
        &self,
        arm: usize,
        since: f64,
        eval: &ArmEval,
        q: &SVector<f64, 7>,
        qd: &SVector<f64, 7>,
    ) -> (SVector<f64, 7>, SVector<f64, 7>) {
        let duration = self.timeline.duration(Phase::PreGrasp);
        let reference = joint_reference(&self.arms[arm].start_q, &self.pregrasp_q[arm], since, duration);
        computed_torque(&self.params.joint, &eval.mass_matrix, &eval.bias, q, qd, &reference)
    }

    #[allow(clippy::too_many_arguments)]
    fn task_space_torques(
        &mut self,
        arm: usize,
        eval: &ArmEval,
        target: &HybridTarget,
        q: &SVector<f64, 7>,
        qd: &SVector<f64, 7>,
        h: f64,
        out: &mut Outputs,
    ) -> Result<(SVector<f64, 7>, SVector<f64, 7>), super::hybrid::HybridError> {
        let gains = self.params.hybrid;
        let state = &mut self.arms[arm].hybrid;
        match self.params.chain {
            ChainMode::LockedA3 => {
                let dynamics = select_dofs(eval, qd, &LOCKED_A3_DOFS);
                let r = hybrid_torques(&gains, state, &dynamics, target, None, h)?;
                out.pose_error[arm] = r.pose_error.into();
                out.sigma_min[arm] = sigma_min(&dynamics.jacobian_body);
                let (mut ff, mut fb) = scatter(&r, &LOCKED_A3_DOFS);
                // A3 held at 0: its torque carries the reaction of the other joints' commanded
                // accelerations, M_3j θ̈_j with θ̈ = M₆⁻¹(τ₆ − b₆), so that A3 does not move
                // even above the PD's bandwidth (a PD alone lets the arm's effective inertia
                // drop by the A3 coupling, and the 240 Hz loop then rings), plus a PD on its
                // residual angle.
                let qdd = dynamics
                    .mass_matrix
                    .cholesky()
                    .ok_or(super::hybrid::HybridError::MassMatrixNotPositiveDefinite)?
                    .solve(&(r.total - dynamics.bias));
                let (qdd_ff, _) = scatter_vector(&qdd, &LOCKED_A3_DOFS);
                let j = self.params.joint;
                ff[A3] = eval.bias[A3] + (eval.mass_matrix.row(A3) * qdd_ff)[0];
                fb[A3] = eval.mass_matrix[(A3, A3)] * (-j.kp * q[A3] - j.kd * qd[A3]);
                Ok((ff, fb))
            }
            ChainMode::Full7 => {
                let dynamics = select_dofs(eval, qd, &FULL_DOFS);
                let j = self.params.joint;
                let posture = eval.mass_matrix * ((self.pregrasp_q[arm] - q) * j.kp - qd * j.kd);
                let r = hybrid_torques(&gains, state, &dynamics, target, Some(&posture), h)?;
                out.pose_error[arm] = r.pose_error.into();
                out.sigma_min[arm] = sigma_min(&dynamics.jacobian_body);
                let (ff, _) = scatter(&r, &FULL_DOFS);
                Ok((ff, r.total - ff))
            }
        }
    }

    /// The adaptive estimator (eqs. 3.38, 3.39/4.1), gated on the parcel being lifted and
    /// squeezed: it runs only while the parcel is clear of the floor (by `LIFT_OFF_HEIGHT`),
    /// both fingertips push at least a quarter of the squeeze mass in newtons, and the carry is
    /// not in its last 10 % (before touch-down, when the floor takes over part of the load and
    /// the residual would hold the floor's reaction); frozen after that.
    #[allow(clippy::too_many_arguments)]
    fn estimate_mass(
        &mut self,
        evals: &[ArmEval; 2],
        qd: &[SVector<f64, 7>; 2],
        inputs: &Inputs,
        spin_moment: f64,
        h: f64,
        out: &mut Outputs,
    ) {
        let p = &self.params;
        let t_carry = inputs.time - self.timeline.start(Phase::Carry);
        let (s, _, _) = quintic_time_scaling(t_carry, p.trajectory.duration);
        let lifted = inputs.parcel_position[2] > p.trajectory.pick[2].min(p.trajectory.place[2]) + LIFT_OFF_HEIGHT;
        let squeezed = inputs.normal_force.iter().all(|&f| f > 0.25 * p.squeeze_mass_kg);
        let gate = lifted && squeezed && s <= 0.9;
        // The normal force acts along the face's normal, which turns with the parcel: a parcel
        // pitched by φ tilts a squeeze N into a vertical N sin φ that is not weight (300 N at 3°:
        // 1.6 kg per arm).
        let [w, x, y, z] = inputs.parcel_quat;
        let parcel = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        for arm in 0..2 {
            let e = &evals[arm];
            let qdd = (qd[arm] - self.arms[arm].last_qd) / h;
            let rotation = se3::rotation(&e.pose);
            let a = constraint_body(&rotation, &(parcel * self.push[arm]));
            let f_tip = a * inputs.normal_force[arm];
            // The tip's wrench on the parcel besides the weight it carries: the push, and the
            // moment about the grasp axis that the last step asked for.
            let moment = rotation.transpose() * Vector3::x() * (0.5 * spin_moment);
            let f_tip = f_tip + se3::stack(&moment, &Vector3::zeros());
            let residual = self.arms[arm].last_tau - e.bias_robot - e.jacobian_body.transpose() * f_tip - e.mass_matrix_robot * qdd;
            // φ = J_vᵀ Rᵀ (a_tip − g): the payload's inertia and weight (eq. 3.38), with the tip's
            // acceleration differenced from its velocity rather than taken as J_v θ̈, which
            // drops J̇θ̇ (4 % of m̂ at the 2 s trajectory's turns).
            let tip_accel = (fingertip_velocity_world(e, &qd[arm]) - self.arms[arm].last_tip_velocity) / h;
            let regressor = self.payload_regressor(arm, &e.jacobian_body, &e.pose, &(tip_accel - Vector3::from(p.gravity)));
            let (r, phi): ([f64; 7], [f64; 7]) = (residual.into(), regressor.into());
            for j in 0..7 {
                out.mass_estimate_joint[arm][j] = if phi[j] != 0.0 { r[j] / phi[j] } else { f64::NAN };
            }
            if !gate {
                continue;
            }
            let sample = match p.chain {
                ChainMode::LockedA3 => {
                    let pick = |v: &[f64; 7]| LOCKED_A3_DOFS.map(|k| v[k]);
                    mass_sample(&p.estimator, &LOCKED_A3_DOFS, &pick(&r), &pick(&phi))
                }
                ChainMode::Full7 => mass_sample(&p.estimator, &FULL_DOFS, &r, &phi),
            };
            if let Some(sample) = sample.filter(|m| m.is_finite()) {
                self.mass_estimate_arm[arm] = filter_mass(self.mass_estimate_arm[arm], sample, p.estimator.filter_gain);
            }
        }
    }

    /// Slip of the parcel relative to the fingertips (`out.fingertip_position`) since lift-off,
    /// in the y–z plane (m).
    fn carry_slip(&self, inputs: &Inputs, out: &Outputs) -> f64 {
        let poses = [0, 1].map(|arm| {
            let mut t = Matrix4::identity();
            t[(0, 3)] = out.fingertip_position[arm][0];
            t[(1, 3)] = out.fingertip_position[arm][1];
            t[(2, 3)] = out.fingertip_position[arm][2];
            t
        });
        let now = self.parcel_minus_tips(inputs, &poses);
        (now[0] - self.lift_slip_ref[0]).hypot(now[1] - self.lift_slip_ref[1])
    }

    fn check_carry(&mut self, reference: &ParcelReference, inputs: &Inputs, out: &mut Outputs) {
        let slip = self.carry_slip(inputs, out);
        out.slip = slip;
        if inputs.parcel_position[2] < reference.position[2] - self.params.failure.drop_distance {
            self.fail(Failure::Dropped);
        } else if slip > self.params.failure.max_slip {
            self.fail(Failure::Slipped);
        }
    }
}

/// World-frame linear velocity of the fingertip centre: `R_sb J_v θ̇`.
fn fingertip_velocity_world(eval: &ArmEval, qd: &SVector<f64, 7>) -> Vector3<f64> {
    se3::rotation(&eval.pose) * (eval.jacobian_body.fixed_rows::<3>(3) * qd)
}

/// Body twist and its rate of a frame with constant rotation `r` moving at world velocity `v`
/// and acceleration `a`: `V = [0; Rᵀv]`, `V̇ = [0; Rᵀa]`.
fn desired_body_twist(r: &Matrix3<f64>, v: &Vector3<f64>, a: &Vector3<f64>) -> (Vector6<f64>, Vector6<f64>) {
    let rt = r.transpose();
    (se3::stack(&Vector3::zeros(), &(rt * v)), se3::stack(&Vector3::zeros(), &(rt * a)))
}

fn rot_z_pi() -> Matrix3<f64> {
    Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)
}

/// Seeds for the inverse kinematics of the pre-grasp pose (A1 is replaced by the direction of
/// the target): elbow up, reaching forward and down; the first that converges wins.
const ELBOW_UP_SEEDS: [[f64; 7]; 6] = [
    [0.0, 0.7, 0.0, -1.4, 0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0, -2.0, 0.0, 1.5, 0.0],
    [0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0],
    [0.0, 1.5, 0.0, -0.8, 0.0, 1.0, 0.0],
    [0.0, 0.5, 0.0, -1.8, 0.0, 0.5, 0.0],
    [0.0, 0.3, 0.0, -2.0, 0.0, 0.2, 0.0],
];

/// The turn about the world x axis (the grasp axis) that takes orientation `reference` to
/// `now` (unit quaternions `[w, x, y, z]`): the twist angle of `now · reference⁻¹` about x, in
/// (−π, π].
pub fn spin_about_x(reference: &[f64; 4], now: &[f64; 4]) -> f64 {
    let [w1, x1, y1, z1] = *now;
    let [w0, x0, y0, z0] = *reference;
    // now ⊗ conj(reference): the scalar part and the x part of the product.
    let w = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0;
    let x = -w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0;
    let angle = 2.0 * x.atan2(w);
    if angle > std::f64::consts::PI { angle - 2.0 * std::f64::consts::PI } else if angle <= -std::f64::consts::PI { angle + 2.0 * std::f64::consts::PI } else { angle }
}

/// Tool pitches tried in turn for reach: the configured one, then steeper (a parcel near the
/// base: the wrist rises, away from A4's ±120° fold), then flatter (a parcel far away: the tool
/// lines up with the shoulder–fingertip line, the wrist comes closer to the shoulder).
pub fn tool_pitch_candidates(configured: f64) -> [f64; 8] {
    [0.0, 0.2, 0.4, 0.6, -0.1, 0.8, 1.0, 1.2].map(|d| configured + d)
}

fn smooth_ramp(x: f64) -> f64 {
    quintic_time_scaling(x, 1.0).0
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Quintic straight-line motion of the fingertip position from `start` to `goal` (orientation
/// of `goal` throughout).
fn straight_line_target(start: &Matrix4<f64>, goal: &Matrix4<f64>, t: f64, duration: f64) -> HybridTarget {
    let (s, ds, dds) = if duration > 0.0 { quintic_time_scaling(t, duration) } else { (1.0, 0.0, 0.0) };
    let p0 = se3::translation(start);
    let p1 = se3::translation(goal);
    let delta = p1 - p0;
    let rotation = se3::rotation(goal);
    let pose = se3::transform(&rotation, &(p0 + delta * s));
    let r_t = rotation.transpose();
    let mut twist = Vector6::zeros();
    let mut twist_rate = Vector6::zeros();
    twist.fixed_rows_mut::<3>(3).copy_from(&(r_t * delta * ds));
    twist_rate.fixed_rows_mut::<3>(3).copy_from(&(r_t * delta * dds));
    HybridTarget { pose, twist, twist_rate, push_direction: None, force: 0.0, measured_force: 0.0, moment: Vector3::zeros() }
}

/// Gravity compensation and joint damping: what a failed episode holds the arms with.
fn hold_torques(eval: &ArmEval, qd: &SVector<f64, 7>, kd: f64) -> (SVector<f64, 7>, SVector<f64, 7>) {
    (eval.bias, -(eval.mass_matrix * qd) * kd)
}

fn select_dofs<const N: usize>(eval: &ArmEval, qd: &SVector<f64, 7>, dofs: &[usize; N]) -> ArmDynamics<N> {
    ArmDynamics {
        pose: eval.pose,
        jacobian_body: SMatrix::<f64, 6, N>::from_fn(|r, c| eval.jacobian_body[(r, dofs[c])]),
        mass_matrix: SMatrix::<f64, N, N>::from_fn(|r, c| eval.mass_matrix[(dofs[r], dofs[c])]),
        bias: SVector::<f64, N>::from_fn(|r, _| eval.bias[dofs[r]]),
        joint_velocity: SVector::<f64, N>::from_fn(|r, _| qd[dofs[r]]),
    }
}

fn scatter<const N: usize>(r: &HybridTorques<N>, dofs: &[usize; N]) -> (SVector<f64, 7>, SVector<f64, 7>) {
    let mut ff = SVector::<f64, 7>::zeros();
    let mut fb = SVector::<f64, 7>::zeros();
    for (k, &j) in dofs.iter().enumerate() {
        ff[j] = r.feedforward[k];
        fb[j] = r.feedback[k];
    }
    (ff, fb)
}

/// A 6-vector over `dofs` as a 7-vector with zeros elsewhere (and the zero vector).
fn scatter_vector<const N: usize>(v: &SVector<f64, N>, dofs: &[usize; N]) -> (SVector<f64, 7>, SVector<f64, 7>) {
    let mut out = SVector::<f64, 7>::zeros();
    for (k, &j) in dofs.iter().enumerate() {
        out[j] = v[k];
    }
    (out, SVector::zeros())
}

/// Smallest singular value of a 6×N Jacobian, from the eigenvalues of `J Jᵀ`. (About 13 000
/// instructions a call, a quarter of the control step by callgrind; power iteration on
/// `(J Jᵀ)⁻¹` from a fixed start missed by up to 20 % where the start was nearly orthogonal to
/// the eigenvector, and repeated squaring, exact to 4e-5, cost as much.)
fn sigma_min<const N: usize>(j: &SMatrix<f64, 6, N>) -> f64 {
    (j * j.transpose()).symmetric_eigenvalues().min().max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arm, ChainMode as ModelChain};

    /// σ_min from the eigenvalues of J Jᵀ against nalgebra's SVD, over 2000 configurations of the
    /// 7-joint and the locked-A3 arm (xorshift-seeded, joint angles within ±2 rad), and at the
    /// upright singularity.
    #[test]
    fn sigma_min_matches_the_svd() {
        let arm7 = Arm::<7>::iiwa14(ModelChain::Full7).unwrap();
        let arm6 = Arm::<6>::iiwa14(ModelChain::LockedA3).unwrap();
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
        eprintln!("σ_min: worst relative error against the SVD {worst:e}");
        assert!(worst < 1e-6, "worst relative error {worst:e}");
        let upright = *arm6.kinematics(&SVector::zeros()).jacobian_body();
        assert!(sigma_min(&upright) < 1e-6, "{}", sigma_min(&upright));
    }
}
