//! The controller of both arms as one pure step function: `Controller::new(Params)` and
//! `Controller::step(&Inputs, h, &mut Outputs)`. No allocation, no I/O, no clock inside `step`.
//!
//! A step is a pipeline of stages, each with its own state in [`State`]:
//!
//! ```text
//! perception ─► supervisor ─► reference ─► arm evaluation ─► grip ─► squeeze ─► estimator ─► checks ─► torques ─► outputs
//! (parcel       (phase)       (parcel)     (model at q, q̇)   (spin,   (eqs.      (eqs. 3.38,   (drop,     (joint,
//!  pose)                                                      slip)    3.3–3.8)   3.39/4.1)     slip)      task, hold)
//! ```

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::arm_eval::{ArmEval, Payload};
use super::chain::{ArmTorques, hold_torques, level_turn_rate_bound, task_space_torques, wrist_speed_shield};
use super::estimator::{EstimatorContext, EstimatorState, payload_regressor};
use super::governor::CarryClock;
use super::force_closure::{SqueezeDemand, push_direction, reference_along, required_internal_force, squeeze_and_push, squeeze_mass, squeeze_ramp};
use super::grip::{GripState, HeldParcel, SET_DOWN_TILT_TOLERANCE};
use super::hybrid::HybridState;
use super::io::{Inputs, Outputs};
use super::params::{ParamError, Params};
use super::plan::Plan;
use super::reference::{ArmSegment, Contact, PhaseTime, arm_target, brake_time, parcel_reference, regrasp_reference, set_down_depth};
use super::serde_matrix;
use super::joint_space::computed_torque;
use super::observer::ParcelObserver;
use super::supervisor::{Failure, Phase, RegraspState, SupervisorState, Timeline, carry_failure, place_failure, regrasp_shift};
use super::timing::JointMove;
use crate::model::ModelState;

/// Everything [`Controller::step`] changes, and nothing else: a snapshot is a copy, a restore
/// an assignment, a reset the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub supervisor: SupervisorState,
    /// Each arm's joint configuration at the first step, where the joint-space move starts.
    #[serde(with = "serde_matrix::pair")]
    pub start_q: [SVector<f64, 7>; 2],
    pub segments: [ArmSegment; 2],
    pub hybrid: [HybridState; 2],
    pub grip: GripState,
    pub observer: ParcelObserver,
    pub estimator: EstimatorState,
    pub sigma_min: SigmaMinState,
    /// The carry's clock, slowed by the speed governor.
    pub carry_clock: CarryClock,
    /// The joint-space move, timed at the first step from where it starts.
    pub joint_move: JointMove,
    /// The phases' start times, fixed at the first step.
    pub timeline: Timeline,
    pub regrasp: RegraspState,
}

/// The peak rate at which the approach after a regrasp turns a tool back (rad/s): a third of
/// A7's datasheet speed, the wrist's fastest joint and the one that turns it.
pub const REGRASP_TURN_RATE: f64 = 0.8;

/// Control steps between two computations of σ_min (10 Hz at the default 240 Hz).
pub const SIGMA_MIN_PERIOD: u32 = 24;

/// The task Jacobians' smallest singular values, a diagnostic output (`sigma_min`, never read by
/// the control law): computed at the first step of every phase and then every
/// [`SIGMA_MIN_PERIOD`] steps, and held in between. Per step it would be a quarter of the
/// controller's time (a 6×6 symmetric eigen-decomposition per arm).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SigmaMinState {
    /// The last values (0 outside task-space control).
    pub value: [f64; 2],
    /// Steps until the next computation (0: this step).
    pub countdown: u32,
}

/// The controller of both arms.
#[derive(Clone, Debug)]
pub struct Controller {
    plan: Plan,
    state: State,
    /// Each arm's model at this step's joint angles ([`Arm::state_into`](crate::model::Arm::state_into)):
    /// storage that every step writes over before it reads it, not state. Kept here because a
    /// returned `ModelState` is copied out of the function that built it (2.6 kB an arm).
    models: [ModelState<7>; 2],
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
        Ok(Self { plan: Plan::new(params, urdf)?, state: State::default(), models: [ModelState::zeros(), ModelState::zeros()] })
    }

    /// How each arm's tool points, as the plan chose it for reach and the carry's conditioning
    /// ([`ToolAim`](super::plan::ToolAim), [`Plan::new`](super::plan::Plan::new)).
    pub fn tool_aim(&self) -> [super::plan::ToolAim; 2] {
        self.plan.tool_aim
    }

    /// The parameters this controller runs with.
    pub fn params(&self) -> &Params {
        &self.plan.params
    }

    /// Joint configuration of the pre-grasp pose of `arm` (from IK at construction).
    pub fn pregrasp_configuration(&self, arm: usize) -> [f64; 7] {
        self.plan.pregrasp_q[arm].into()
    }

    /// The joint-space move from `start_q` (each arm's configuration at the first step) and the
    /// episode's phases with it: what [`step`](Self::step) fixes at its first call.
    pub fn planned_timeline(&self, start_q: &[[f64; 7]; 2]) -> (JointMove, Timeline) {
        let mv = self.plan.joint_move(&start_q.map(SVector::<f64, 7>::from));
        (mv, self.plan.timeline(&mv))
    }

    /// The durations of PreGrasp … Retreat as timed, with the joint-space move from `start_q`.
    pub fn planned_durations(&self, start_q: &[[f64; 7]; 2]) -> [f64; 6] {
        self.durations_with(&self.plan.joint_move(&start_q.map(SVector::<f64, 7>::from)))
    }

    /// [`planned_timeline`](Self::planned_timeline) and [`planned_durations`](Self::planned_durations)
    /// from one timing of the joint-space move (the move is most of either's cost).
    pub fn planned_timeline_and_durations(&self, start_q: &[[f64; 7]; 2]) -> (JointMove, Timeline, [f64; 6]) {
        let (mv, timeline) = self.planned_timeline(start_q);
        (mv, timeline, self.durations_with(&mv))
    }

    /// The durations of PreGrasp … Retreat as timed, the first being the joint-space move `mv`.
    fn durations_with(&self, mv: &JointMove) -> [f64; 6] {
        let mut d = self.plan.durations;
        d[0] = mv.duration;
        d
    }

    /// The durations of PreGrasp … Retreat asked for (the schedule and `trajectory.duration`).
    pub fn requested_durations(&self) -> [f64; 6] {
        Timeline::requested_durations(&self.plan.params.schedule, self.plan.params.trajectory.duration)
    }

    /// Back to the state of a new controller with the same parameters.
    pub fn reset(&mut self) {
        self.state = State::default();
    }

    /// The controller's state: everything [`step`](Self::step) changes, for saving and
    /// restoring (the FMU's `fmi2GetFMUstate`/`fmi2SetFMUstate`).
    pub fn snapshot(&self) -> State {
        self.state
    }

    /// Back to `state` (taken from a controller with the same parameters).
    pub fn restore(&mut self, state: &State) {
        self.state = *state;
    }

    /// One control step of length `h`.
    pub fn step(&mut self, inputs: &Inputs, h: f64, out: &mut Outputs) {
        let Self { plan, state: s, models: model_storage } = self;
        let plan: &Plan = plan;
        let p = &plan.params;
        if !inputs.is_finite() || h.is_nan() || h <= 0.0 {
            s.supervisor.fail(Failure::Unstable);
            // Zero torques: nothing finite to compensate.
            *out = Outputs { phase: s.supervisor.phase, failure: s.supervisor.failure, ..Outputs::default() };
            return;
        }
        let q = inputs.q.map(SVector::<f64, 7>::from);
        let qd = inputs.qd.map(SVector::<f64, 7>::from);
        if !s.supervisor.started {
            s.supervisor.started = true;
            s.start_q = q;
            s.joint_move = plan.joint_move(&q);
            s.timeline = plan.timeline(&s.joint_move);
            for (last, qd) in s.estimator.last.iter_mut().zip(&qd) {
                last.qd = *qd;
            }
        }
        // The big per-arm values are used by reference: the models are written into the
        // controller's storage, and the evaluations built in their own bindings, one `let` each
        // (an array literal `[eval(0), eval(1)]`, `[0, 1].map(…)` or a tuple builds them
        // elsewhere and copies them in).
        for (arm, storage) in model_storage.iter_mut().enumerate() {
            plan.models[arm].state_into(&q[arm], storage);
        }
        let models = [&model_storage[0], &model_storage[1]];

        let tips = models.map(|m| crate::model::se3::translation(m.kinematics().pose_world()));

        // Perception: the parcel's pose from the sensor, followed with the fingertips while held.
        let held_now = matches!(s.supervisor.phase, Phase::Carry | Phase::Regrasp | Phase::Release);
        let observed = s.observer.observe(&p.perception, inputs, models.map(|m| m.kinematics().pose_world()), held_now, h);
        let sensed = inputs;
        let inputs = &observed;

        // Supervisor: the schedule's phase; a new phase starts each arm's segment where it is.
        let t = inputs.time;
        let timeline = s.timeline;
        let (scheduled, since) = timeline.phase_at(t);
        if let Some(next) = s.supervisor.phase_change(scheduled) {
            s.sigma_min.countdown = 0;
            if next == Phase::Carry && s.regrasp.count > 0 {
                // The carry's path starts where the squeeze left the parcel: the approach and the
                // squeeze move it from where the regrasp's set-down did.
                s.regrasp.moved = plan.moved_from_pick(&inputs.parcel_position);
            }
            for (arm, model) in models.iter().enumerate() {
                // From carry to release (or regrasp) the target goes on where it was: the integral
                // that holds the parcel's weight and moment stays, or its loss kicks the wrists.
                if !matches!(next, Phase::Release | Phase::Regrasp) {
                    s.hybrid[arm].reset();
                }
                s.segments[arm].enter(plan, arm, next, model.kinematics().pose_world(), inputs.parcel_position[2], &s.regrasp.moved);
            }
            if next == Phase::Approach && s.regrasp.count > 0 {
                // Grasp the parcel again where it lies, shifted toward its centre of mass.
                let moved = Vector3::from(plan.moved_from_pick(&inputs.parcel_position));
                for segment in &mut s.segments {
                    segment.pick_moved = moved + super::grip::across(&plan.grasp_axis()) * s.regrasp.shift;
                }
                // The tools left the parcel turned with it: as slowly as the turn back needs.
                let turn = (0..2).map(|arm| plan.approach_turn(arm, models[arm].kinematics().pose_world(), &s.segments[arm].pick_moved)).fold(0.0, f64::max);
                s.timeline.lengthen(Phase::Approach, 1.875 * turn / REGRASP_TURN_RATE);
            }
            if next == Phase::Carry {
                s.regrasp.peak_lift = 0.0;
                s.grip = GripState::at_lift_off(inputs, &tips, &plan.grasp_axis());
                s.estimator.mass_arm = [0.5 * p.estimator.prior_mass_kg; 2];
            }
            if next == Phase::Release && p.schedule.set_down_speed > 0.0 {
                // The fingertips lower the parcel over the release's first half (a quintic, peak
                // 1.875 d/T): slowly enough that a turned parcel's corner meets the floor gently.
                let depth = s.segments[0].set_down.max(s.segments[1].set_down);
                s.timeline.lengthen(Phase::Release, 2.0 * p.schedule.set_down_time(depth));
            }
            if next == Phase::Retreat && p.schedule.retime_retreat {
                // The plan timed the retreat from the place pose, but the release leaves each tool
                // where its contact let go (lowered, levelled, deflected); near the wrist
                // singularity that turns the joint rates by several percent.
                let shortest = (0..2).filter_map(|arm| plan.retreat_min_duration(arm, models[arm].kinematics().pose_world(), &q[arm])).fold(0.0, f64::max);
                s.timeline.lengthen(Phase::Retreat, shortest);
            }
            s.supervisor.phase = next;
        }
        let phase = s.supervisor.phase;
        let carrying = phase == Phase::Carry;
        // The carry's reference at the clock's time; the governor then sets the clock's rate from
        // the joints' speeds and moves the phases after the carry by what it lost.
        // Negative in the carry's probe, before its path starts.
        let carry_time = t - s.timeline.start(Phase::Carry) - s.carry_clock.lag - plan.probe_time();
        if carrying && s.supervisor.failure.is_none() {
            let ratio = plan.speed_ratio(&qd);
            let advanced = s.carry_clock.advance(ratio, p.limits.carry_governor_onset, h);
            s.timeline.lengthen(Phase::Carry, s.timeline.duration(Phase::Carry) + h - advanced);
        }
        let timeline = s.timeline;
        // The share of the parcel the fingertips carry: whole in the carry, ramped down over the
        // release as the floor takes it.
        let held_share = if matches!(phase, Phase::Carry | Phase::Regrasp | Phase::Release) { squeeze_ramp(phase, since, timeline.duration(phase)) } else { 0.0 };

        // Reference, and the model with the estimated payload while carrying (eqs. 3.40–3.41).
        let axis = plan.grasp_axis();
        let set_down = s.grip.set_down_offset();
        let reference = match phase {
            Phase::Regrasp => regrasp_reference(plan, &s.regrasp, since, &set_down),
            _ => parcel_reference(plan, phase, carry_time, &s.carry_clock, &s.regrasp.moved, &set_down),
        };
        let m_hat = s.estimator.mass_estimate();
        let adaptive = p.estimator.adaptive;
        let mass = squeeze_mass(p.squeeze_mass, p.squeeze_mass_kg, p.squeeze_margin, carrying, m_hat);
        let payload = |arm: usize| {
            let kin = models[arm].kinematics();
            let weight = -Vector3::from(p.gravity);
            Payload {
                mass: if adaptive { 0.5 * m_hat * held_share } else { 0.0 },
                inertia: p.estimator.inertia(),
                unit_weight: payload_regressor(kin.jacobian_body(), kin.pose_world(), &plan.push[arm], p.fingertip_radius, &weight),
            }
        };
        let eval = |arm: usize| {
            let coriolis = p.coriolis.then(|| plan.models[arm].coriolis_forces(models[arm], &qd[arm]));
            ArmEval::new(models[arm], &qd[arm], coriolis, &payload(arm))
        };
        let eval0 = eval(0);
        let eval1 = eval(1);
        let evals = [&eval0, &eval1];
        // The squeezed parcel moves with the fingertips along the grasp axis.
        let parcel_v_along = 0.5 * evals.iter().map(|e| e.fingertip_velocity().dot(&axis)).sum::<f64>();

        // Grip: the spin and slip loops while the parcel is held.
        let f_eq34 = required_internal_force(&p.force_closure, mass, plan.in_grasp_frame(&reference.acceleration));
        let holding = carrying && s.supervisor.failure.is_none();
        // A regrasp keeps the loops while it lowers the parcel: it is still turning.
        let gripping = holding || (phase == Phase::Regrasp && since < 0.5 * timeline.duration(phase));
        let last_spin_moment = s.grip.moment;
        let slip = if gripping { s.grip.slip(&inputs.parcel_position, &tips, &axis) } else { 0.0 };
        let turn_rate_bound = if gripping { level_turn_rate_bound(p.chain, evals, &axis, &plan.models[0].limits().velocity, p.limits.level_speed_fraction) } else { f64::INFINITY };
        let held = HeldParcel { params: &p.force_closure, mass, size: &p.parcel_size, axis, floor: plan.floor_orientation, turn_rate_bound };
        if holding && p.schedule.set_down_speed > 0.0 {
            let sag = if p.schedule.set_down_sag { reference.position[2] - inputs.parcel_position[2] } else { 0.0 };
            let settle = p.schedule.set_down_settle.then_some(p.schedule.set_down_settle_time);
            let tolerance = if p.schedule.set_down_level { 0.0 } else { SET_DOWN_TILT_TOLERANCE };
            s.grip.aim_set_down(&inputs.parcel_quat, &p.parcel_size, sag, tolerance, settle, h);
        }
        let spin_moment = if gripping {
            s.grip.update(&held, inputs, slip, f_eq34, h)
        } else if phase == Phase::Release {
            s.grip.moment * held_share
        } else if phase == Phase::Regrasp {
            // The floor holds the set-down parcel: the moment goes before the squeeze that holds it.
            s.grip.moment * held_share.powi(3)
        } else {
            0.0
        };

        // Squeeze and push (eqs. 3.3–3.8).
        let (x_desired, v_desired, a_desired) = reference_along(&reference, &axis);
        let squeeze = squeeze_and_push(
            &p.force_closure,
            &SqueezeDemand {
                phase,
                since,
                phase_duration: timeline.duration(phase),
                eq34: f_eq34,
                moment_demand: s.grip.moment_demand,
                slip_force: s.grip.slip_force,
                x_mass: if adaptive { m_hat.max(1.0) } else { p.squeeze_mass_kg },
                x_desired,
                v_desired,
                x: Vector3::from(inputs.parcel_position).dot(&axis),
                v: parcel_v_along,
                a_desired,
            },
            || [0, 1].map(|arm| evals[arm].push_capacity(&plan.push[arm], &plan.bounds.torque)),
        );

        // Estimator and the carry's checks.
        let mut mass_samples = [[0.0; 7]; 2];
        if holding {
            let (carry_progress, _, _) = plan.carry_scaling(carry_time);
            let ctx = EstimatorContext { params: p, push: &plan.push, carry_progress };
            mass_samples = s.estimator.update(&ctx, evals, inputs, last_spin_moment, h);
            if let Some(why) = carry_failure(&p.failure, inputs.parcel_position[2], reference.position[2], slip) {
                s.supervisor.fail(why);
            }
            // A parcel turning at lift-off is set down and grasped again nearer its centre of mass.
            // Only at lift-off: the carry's way down onto the place comes back below the window.
            s.regrasp.peak_lift = s.regrasp.peak_lift.max(reference.position[2] - p.trajectory.pick[2]);
            // The sample as it came: the observer's turn follows it over 0.2 s, by when the carry
            // has lifted the parcel past the window.
            let turn = super::grip::spin_about(&s.grip.reference, &sensed.parcel_quat, &axis);
            if s.supervisor.failure.is_none()
                && let Some(shift) = regrasp_shift(&p.schedule, &s.regrasp, turn, p.parcel_size[1])
            {
                // Down by the parcel's height above its rest, as the release sets down, plus what
                // the braked carry still lifts its reference; as slowly as the release.
                let rate = s.carry_clock.rate;
                let stopped = plan.carry_reference_moved(carry_time + 0.5 * rate * brake_time(rate), &s.regrasp.moved, &set_down);
                let depth = (stopped.position[2] - reference.position[2]) + set_down_depth(inputs.parcel_position[2], p.trajectory.pick[2]);
                let lower_time = plan.durations[4].max(p.schedule.set_down_time(depth));
                s.regrasp = RegraspState { count: s.regrasp.count + 1, shift, carry_time, carry_rate: rate, depth, lower_time, ..s.regrasp };
                s.timeline.regrasp_from(t, s.regrasp.duration(), &plan.timeline(&s.joint_move));
                s.carry_clock = CarryClock::default();
            }
        }

        // Torques, arm by arm; a failure on arm 1 already holds arm 2.
        let sigma_due = s.sigma_min.countdown == 0;
        s.sigma_min.countdown = if sigma_due { SIGMA_MIN_PERIOD - 1 } else { s.sigma_min.countdown - 1 };
        let mut applied = [ArmTorques::default(); 2];
        let mut diagnostics = [(None, 0.0); 2];
        for arm in 0..2 {
            let eval = evals[arm];
            let torques = if s.supervisor.phase == Phase::Failed {
                Ok(hold_torques(p, eval))
            } else {
                let holds = p.force_closure.push_between_tips && matches!(phase, Phase::Carry | Phase::Regrasp | Phase::Release);
                let direction = if holds { push_direction(&tips, arm, &plan.push[arm]) } else { plan.push[arm] };
                let contact = Contact { push: squeeze.push[arm], direction, measured: inputs.normal_force[arm], spin_moment: 0.5 * spin_moment, wrist_turn: s.grip.wrist_turn, grasp_tilt: s.grip.grasp_tilt, grasp_turn: s.grip.grasp_turn };
                let at = PhaseTime { phase, since, duration: timeline.duration(phase) };
                match arm_target(plan, arm, &s.segments[arm], at, &reference, &contact, &eval.pose) {
                    None => {
                        let r = s.joint_move.reference(&s.start_q[arm], &plan.via(arm), &plan.pregrasp_q[arm], since);
                        let (feedforward, feedback) = computed_torque(&p.joint, &eval.mass_matrix, &eval.bias, &eval.q, &eval.qd, &r);
                        Ok(ArmTorques { feedforward, feedback, pose_error: None, sigma_min: None })
                    }
                    Some(ref target) => task_space_torques(p, &mut s.hybrid[arm], eval, target, &plan.pregrasp_q[arm], h, sigma_due),
                }
            };
            let mut tau = None;
            match torques {
                Ok(mut t) => {
                    // Only while the fingertips touch the parcel: the free moves are timed inside
                    // the limits, and braking a wrist joint timed past the onset there made it chatter.
                    if matches!(s.supervisor.phase, Phase::Squeeze | Phase::Carry | Phase::Regrasp | Phase::Release) {
                        t.feedback += wrist_speed_shield(&p.limits, &plan.models[arm].limits().velocity, eval, h);
                    }
                    // σ_min: fresh when due, held while in task space, 0 outside it.
                    let sigma = match (t.pose_error, t.sigma_min) {
                        (_, Some(v)) => v,
                        (Some(_), None) => s.sigma_min.value[arm],
                        (None, _) => 0.0,
                    };
                    s.sigma_min.value[arm] = sigma;
                    diagnostics[arm] = (t.pose_error, sigma);
                    let total = t.feedforward + t.feedback;
                    if total.iter().all(|v| v.is_finite()) {
                        (applied[arm], tau) = (t, Some(total));
                    } else {
                        s.supervisor.fail(Failure::Unstable);
                    }
                }
                Err(_) => s.supervisor.fail(Failure::Unstable),
            }
            s.estimator.remember(arm, tau, eval);
        }

        if phase == Phase::Done
            && s.supervisor.failure.is_none()
            && let Some(why) = place_failure(&p.failure, &inputs.parcel_position, &p.trajectory.place)
        {
            s.supervisor.fail(why);
        }

        *out = Outputs {
            tau: applied.map(|t| (t.feedforward + t.feedback).into()),
            tau_feedforward: applied.map(|t| t.feedforward.into()),
            tau_feedback: applied.map(|t| t.feedback.into()),
            phase: s.supervisor.phase,
            failure: s.supervisor.failure,
            mass_estimate: s.estimator.mass_estimate(),
            mass_estimate_arm: s.estimator.mass_arm,
            mass_estimate_joint: mass_samples,
            force_desired: squeeze.push,
            force_internal: squeeze.internal,
            force_external: squeeze.external,
            parcel_desired: reference.position,
            fingertip_position: tips.map(Into::into),
            pose_error: diagnostics.map(|(e, _)| e.map_or([0.0; 6], Into::into)),
            slip,
            sigma_min: diagnostics.map(|(_, s)| s),
        };
    }
}
