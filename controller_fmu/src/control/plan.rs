//! The plan: everything fixed when the controller is built. The arms' models at their bases,
//! the push directions, the timeline, each arm's tool pitch and pre-grasp configuration, and
//! the reach checks that refuse a task the arms cannot do before the episode starts.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3};

use super::arm_eval::sigma_min;
use super::force_closure::required_internal_force;
use super::params::{ParamError, Params};
use super::supervisor::Timeline;
use super::timing::{
    CARRY_GRID, CarryPath, FingertipPath, JointBounds, force_phase_min_durations, JointMove, LINE_GRID, PathLoad, PathPoint, PathProfile, StraightLine, TimingLimits, TimingMode, friction_acceleration_bound,
    joint_segment, planner_ik_options, quintic_joint_min_duration, quintic_min_duration, quintic_min_duration_friction, sample_joint_path, segment_sweeps_box,
    time_optimal_profile,
};
use super::trajectory::{ParcelReference, TrajectoryParams, move_path_end, move_path_start, quintic_time_scaling};
use crate::model::{Arm, ChainMode, LOCKED_A3_DOFS, se3};

/// Points along the carry at which the reach is checked.
const REACH_SAMPLES: usize = 8;
/// How far inside its position limits every joint must stay at the poses the plan checks (rad).
pub const JOINT_LIMIT_MARGIN: f64 = 0.15;
/// Smallest singular value of the task Jacobian at the poses the plan checks.
pub const MIN_SIGMA: f64 = 0.03;
/// A joint-space move whose fingertips pass closer than this to the believed parcel goes
/// through the via configuration instead (m).
pub const SWEEP_MARGIN: f64 = 0.005;
/// Height of the via configuration's fingertip bottom above the believed parcel's top (m).
pub const VIA_HEIGHT: f64 = 0.05;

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

/// Tool pitches tried in turn for reach: the configured one, then steeper (a parcel near the
/// base: the wrist rises, away from A4's ±120° fold), then flatter (a parcel far away: the tool
/// lines up with the shoulder–fingertip line, the wrist comes closer to the shoulder).
pub fn tool_pitch_candidates(configured: f64) -> [f64; 8] {
    [0.0, 0.2, 0.4, 0.6, -0.1, 0.8, 1.0, 1.2].map(|d| configured + d)
}

/// Tool yaws tried, with every pitch, when no pitch reaches with the tool in the base's plane
/// (rad, toward the push). A long parcel near an arm brings its face to within a forearm of
/// the shoulder: with the tool pointing away from the base the wrist comes closer still and A4
/// folds to its limit; turned toward the push, the wrist moves out sideways, by up to the tool's
/// length.
pub const TOOL_YAW_CANDIDATES: [f64; 12] = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4];
/// The wrist's collision radius in the plants (link 7's capsule, `plant_api::link_capsule_radius`)
/// and how far behind the fingertip's centre it begins (the flange, `iiwa_joint_fingertip`), m.
const WRIST_RADIUS: f64 = 0.04;
const FLANGE_TO_FINGERTIP: f64 = 0.06;
/// How far the wrist must stay off the squeezed face's plane at the grasp (m): a yawed tool
/// lies nearly along the face, and its links would rub the parcel.
pub const WRIST_FACE_CLEARANCE: f64 = 0.005;

/// Both chains of `urdf` (full and locked A3) to the fingertip, base at the origin. The embedded
/// URDF's (the FMU's resource file is the same text) is parsed once per process: a campaign builds
/// a plan per episode, and parsing took a fifth of it.
fn urdf_arms(urdf: &str) -> Result<(Arm<7>, Arm<6>), crate::model::ModelError> {
    let parse = |text: &str| {
        let tip = crate::model::DEFAULT_TIP;
        Ok((Arm::<7>::from_urdf_str(text, tip, ChainMode::Full7)?, Arm::<6>::from_urdf_str(text, tip, ChainMode::LockedA3)?))
    };
    if urdf != crate::model::IIWA14_URDF {
        return parse(urdf);
    }
    static EMBEDDED: std::sync::OnceLock<(Arm<7>, Arm<6>)> = std::sync::OnceLock::new();
    if let Some(arms) = EMBEDDED.get() {
        return Ok(arms.clone());
    }
    let arms = parse(urdf)?;
    Ok(EMBEDDED.get_or_init(|| arms).clone())
}

/// How the tool points at the fingertip: pitched down from the horizontal by `pitch`, its
/// horizontal part turned from the base's direction toward the push by `yaw` (rad).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ToolAim {
    pub pitch: f64,
    pub yaw: f64,
}

impl ToolAim {
    /// Every candidate in turn: the pitches in the base's plane, then the tools yawed up to
    /// `max_yaw`.
    fn candidates(configured_pitch: f64, max_yaw: f64) -> impl Iterator<Item = ToolAim> {
        let pitches = tool_pitch_candidates(configured_pitch);
        let yaws = std::iter::once(0.0).chain(TOOL_YAW_CANDIDATES.into_iter().filter(move |&y| y <= max_yaw));
        yaws.flat_map(move |yaw| pitches.map(|pitch| ToolAim { pitch, yaw }))
    }
}

/// What the controller knows before the first step.
#[derive(Clone, Debug)]
pub struct Plan {
    pub params: Params,
    /// Each arm's model, all seven joints, with its base pose in the world.
    pub models: [Arm<7>; 2],
    /// The same arms with A3 held, for the inverse kinematics of the 6-DoF mode.
    models_locked: [Arm<6>; 2],
    /// Each arm's push direction (world), along the normal of the parcel's x faces: +x for
    /// arm 1 and −x for arm 2, turned by the parcel's yaw.
    pub push: [Vector3<f64>; 2],
    /// The parcel's orientation on the floor as perceived, `parcel_yaw` about world z (unit
    /// quaternion `[w, x, y, z]`): the yaw the grip's leveller turns it back to.
    pub floor_orientation: [f64; 4],
    /// Each arm's pre-grasp configuration, from inverse kinematics.
    pub pregrasp_q: [SVector<f64, 7>; 2],
    /// Each arm's tool pitch and yaw, chosen for reach.
    pub tool_aim: [ToolAim; 2],
    /// The durations of PreGrasp … Retreat (s) inside the limits (see [`timing`](super::timing));
    /// the joint-space move's is the schedule's until the first step knows where it starts
    /// ([`Plan::joint_move`]).
    pub durations: [f64; 6],
    /// The carry's time-optimal parameterisation (`timing = fastest`); `None`: the quintic over
    /// `durations[3]`.
    pub carry_profile: Option<PathProfile>,
    /// The bounds the timed references keep to.
    pub bounds: JointBounds,
    /// Each arm's via configuration: the pre-grasp raised to clear the parcel's top by
    /// [`VIA_HEIGHT`] (`None` if out of reach). A joint-space move from upright straight to the
    /// pre-grasp cuts the corner: its fingertips come down on the top of a parcel taller than
    /// 0.2 m, or one placed toward an arm, and the wrist whips as they slide off the edge.
    pub via_q: Option<[SVector<f64, 7>; 2]>,
}

impl Plan {
    /// Validate `params`, build both arms' models from the URDF text `urdf`, and choose each
    /// arm's tool pitch and pre-grasp configuration: the configured pitch, or the first of
    /// [`tool_pitch_candidates`] with which the arm reaches the whole task.
    ///
    /// # Errors
    /// [`ParamError`] for a parameter out of range or a pose out of reach (named for the
    /// configured pitch); [`ParamError::Model`] if the URDF does not give the iiwa's chain.
    pub fn new(params: Params, urdf: &str) -> Result<Self, ParamError> {
        params.validate()?;
        let d = params.base_half_spacing;
        let bases = [
            se3::transform(&Matrix3::identity(), &Vector3::new(-d, 0.0, 0.0)),
            se3::transform(&rot_z_pi(), &Vector3::new(d, 0.0, 0.0)),
        ];
        let gravity = Vector3::from(params.gravity);
        let model_error = |e: crate::model::ModelError| ParamError::Model(e.to_string());
        let (arm7, arm6) = urdf_arms(urdf).map_err(model_error)?;
        let build7 = |base: &Matrix4<f64>| arm7.clone().with_base_pose(base)?.with_gravity(&gravity);
        let build6 = |base: &Matrix4<f64>| arm6.clone().with_base_pose(base)?.with_gravity(&gravity);
        let models = [build7(&bases[0]).map_err(model_error)?, build7(&bases[1]).map_err(model_error)?];
        let bounds = JointBounds::new(&models[0], &params.limits, params.trajectory.timing);
        let mut plan = Self {
            params,
            models,
            models_locked: [build6(&bases[0]).map_err(model_error)?, build6(&bases[1]).map_err(model_error)?],
            push: {
                let yaw = if params.grasp_along_yaw { params.parcel_yaw } else { 0.0 };
                [1.0, -1.0].map(|s| Vector3::new(s * yaw.cos(), s * yaw.sin(), 0.0))
            },
            floor_orientation: [(0.5 * params.parcel_yaw).cos(), 0.0, 0.0, (0.5 * params.parcel_yaw).sin()],
            pregrasp_q: [SVector::zeros(); 2],
            tool_aim: [ToolAim { pitch: params.tool_pitch, yaw: 0.0 }; 2],
            durations: Timeline::requested_durations(&params.schedule, params.trajectory.duration),
            carry_profile: None,
            bounds,
            via_q: None,
        };
        // A long parcel picked off to one side passes a base with its face within a forearm of
        // the shoulder: when no aim reaches with the configured carry, the carry centres the
        // parcel on the place's x first.
        let paths = match plan.choose_aims() {
            Ok(paths) => paths,
            Err(mut e) if params.fallback_x_settle > 0.0 && params.fallback_x_settle < params.trajectory.x_settle => {
                plan.params.trajectory.x_settle = params.fallback_x_settle;
                match plan.choose_aims() {
                    Ok(paths) => paths,
                    Err(_) => {
                        if let ParamError::Unreachable { reason, .. } = &mut e {
                            reason.push_str(", nor with the carry centred first");
                        }
                        return Err(e);
                    }
                }
            }
            Err(e) => return Err(e),
        };
        plan.via_q = plan.via_configurations();
        plan.time_phases(&paths)?;
        Ok(plan)
    }

    /// Each arm's tool aim, pre-grasp configuration and paths for the plan's trajectory.
    fn choose_aims(&mut self) -> Result<[ArmPaths; 2], ParamError> {
        let params = self.params;
        // Each arm's aim: the first candidate that reaches the whole task, unless its paths
        // need a stretch (fixed) or for the fastest timing, where the candidate whose paths
        // are quickest inside the limits wins (before stretching, use what the arm offers).
        // A yawed tool is tried only when no pitch in the base's plane reaches. fixed: of the
        // candidates that keep every phase as asked, the first (in the order of the least
        // change) whose carry stays at σ_min ≥ `min_carry_sigma`, or the best conditioned.
        let mut paths: [Option<ArmPaths>; 2] = [None, None];
        for arm in 0..2 {
            let mut first_error = None;
            let mut best: Option<(f64, ToolAim, SVector<f64, 7>, ArmPaths)> = None;
            let mut best_asked: Option<(f64, ToolAim, SVector<f64, 7>, ArmPaths)> = None;
            for aim in ToolAim::candidates(params.tool_pitch, params.max_tool_yaw) {
                if aim.yaw != 0.0 && best.is_some() {
                    break;
                }
                let candidate = self.check_reach(arm, aim).and_then(|q| Ok((q, self.arm_paths(arm, aim, &q)?)));
                match candidate {
                    Ok((q, arm_paths)) => {
                        let (score, as_asked) = self.timed_score(&arm_paths);
                        let sigma = arm_paths.carry_sigma_min();
                        if as_asked && best_asked.as_ref().is_none_or(|b| sigma > b.0) {
                            best_asked = Some((sigma, aim, q, arm_paths));
                        }
                        if best.is_none() || score < best.as_ref().map_or(f64::INFINITY, |b| b.0) - 1e-9 {
                            best = Some((score, aim, q, arm_paths));
                        }
                        if as_asked && sigma >= params.min_carry_sigma {
                            break;
                        }
                    }
                    // Report why the configured pitch fails: the others are fallbacks.
                    Err(e) => first_error = first_error.or(Some(e)),
                }
            }
            match best_asked.or(best) {
                Some((_, aim, q, arm_paths)) => {
                    (self.pregrasp_q[arm], self.tool_aim[arm]) = (q, aim);
                    paths[arm] = Some(arm_paths);
                }
                None => {
                    let mut e = first_error.expect("a candidate failed");
                    if let ParamError::Unreachable { reason, .. } = &mut e {
                        reason.push_str("; no other tool aim reaches either");
                    }
                    return Err(e);
                }
            }
        }
        let [Some(a), Some(b)] = paths else { unreachable!("both arms have paths") };
        Ok([a, b])
    }

    /// Sample `arm`'s approach, carry and retreat with the tool aimed by `aim` from the
    /// pre-grasp `pregrasp`, and the shortest quintic of each inside [`Plan::bounds`].
    fn arm_paths(&self, arm: usize, aim: ToolAim, pregrasp: &SVector<f64, 7>) -> Result<ArmPaths, ParamError> {
        let p = self.params;
        let (sched, traj) = (&p.schedule, &p.trajectory);
        let bounds = self.bounds;
        let torque_error = |what: &'static str| {
            move |j: usize| ParamError::Unreachable {
                parameter: "limits.torque_fraction",
                arm: arm + 1,
                what,
                reason: format!("A{} needs more than its torque bound to hold the static load", j + 1),
            }
        };
        let (model, locked) = (&self.models[arm], &self.models_locked[arm]);
        let line = StraightLine { start: model.forward_kinematics_world(pregrasp), goal: self.fingertip_target(arm, traj.pick, sched.contact_gap, aim) };
        let points = sample_joint_path::<{ LINE_GRID + 1 }>(model, locked, p.chain, &line, pregrasp, &PathLoad::NONE, arm, "trajectory.pick", "approach")?;
        let approach = quintic_min_duration(&points, &bounds).map_err(torque_error("approach"))?;
        // The carry: half the believed parcel at each contact, squeezed with the squeeze budget.
        let nominal = self.nominal_grasp_position(arm);
        let path = CarryPath { params: &p, rotation: self.tool_rotation(arm, &nominal, aim), offset: nominal - Vector3::from(traj.pick) };
        let load = PathLoad {
            mass: 0.5 * p.squeeze_mass_kg,
            squeeze: 0.5 * p.limits.squeeze_fraction * p.force_closure.max_internal_force,
            push: self.push[arm],
            fingertip_radius: p.fingertip_radius,
        };
        let carry_points = sample_joint_path::<{ CARRY_GRID + 1 }>(model, locked, p.chain, &path, &points[LINE_GRID].q, &load, arm, "trajectory", "carry")?;
        let carry = quintic_min_duration(&carry_points, &bounds).map_err(torque_error("carry"))?;
        // The retreat: straight back along the push from the placed parcel.
        let (place, _) = path.pose_and_twist(1.0);
        let points = self.retreat_points(arm, &place, &carry_points[CARRY_GRID].q)?;
        let retreat = quintic_min_duration(&points, &bounds).map_err(torque_error("retreat"))?;
        Ok(ArmPaths { approach, carry, retreat, carry_points })
    }

    /// How long an arm's paths take as timed (`fixed`: each phase the longer of asked and
    /// shortest; `fastest`: the shortest quintics), and whether `fixed` keeps every phase as
    /// asked.
    fn timed_score(&self, paths: &ArmPaths) -> (f64, bool) {
        let (sched, traj) = (&self.params.schedule, &self.params.trajectory);
        let asked = [sched.approach_duration, traj.duration, sched.retreat_duration];
        let shortest = [paths.approach, paths.carry, paths.retreat];
        match traj.timing {
            TimingMode::Fixed => ((0..3).map(|k| asked[k].max(shortest[k])).sum(), (0..3).all(|k| shortest[k] <= asked[k])),
            TimingMode::Fastest => (shortest.iter().sum(), false),
        }
    }

    /// Time the approach, the carry and the retreat of both arms' `paths` inside
    /// [`Plan::bounds`] (the squeeze and the release do not move; the joint-space move is timed
    /// at the first step): `fixed`, each the requested duration or the shortest quintic inside
    /// the limits if that is longer; `fastest`, the shortest quintics and the carry's
    /// time-optimal profile.
    fn time_phases(&mut self, paths: &[ArmPaths; 2]) -> Result<(), ParamError> {
        let p = self.params;
        let (sched, traj) = (&p.schedule, &p.trajectory);
        let approach = paths[0].approach.max(paths[1].approach);
        let retreat = paths[0].retreat.max(paths[1].retreat);
        let mut carry = paths[0].carry.max(paths[1].carry);
        let friction = friction_acceleration_bound(&p);
        let squeeze_error = || ParamError::Unreachable {
            parameter: "limits.squeeze_fraction",
            arm: 1,
            what: "carry",
            reason: format!("the squeeze budget holds {friction:.2} m/s², less than gravity, for the believed parcel"),
        };
        carry = carry.max(quintic_min_duration_friction(&p, friction).ok_or_else(squeeze_error)?);
        // The squeeze at rest for the believed mass (eq. 3.4), ramped within the force rate.
        let (squeeze, release) = force_phase_min_durations(required_internal_force(&p.force_closure, p.squeeze_mass_kg, [0.0; 3]), p.limits.force_rate);
        match traj.timing {
            TimingMode::Fixed => {
                self.durations[2] = sched.squeeze_duration.max(squeeze);
                self.durations[4] = sched.release_duration.max(release);
                self.durations[1] = sched.approach_duration.max(approach);
                self.durations[3] = traj.duration.max(carry);
                self.durations[5] = sched.retreat_duration.max(retreat);
            }
            TimingMode::Fastest => {
                let points = [paths[0].carry_points, paths[1].carry_points];
                let limits = TimingLimits {
                    fastest_velocity_fraction: p.limits.fastest_carry_velocity_fraction,
                    fastest_acceleration_fraction: p.limits.fastest_carry_acceleration_fraction,
                    ..p.limits
                };
                let bounds = JointBounds::new(&self.models[0], &limits, TimingMode::Fastest);
                let profile = time_optimal_profile(&p, &points, &bounds, friction).map_err(|e| ParamError::Unreachable {
                    parameter: "trajectory.timing",
                    arm: 1,
                    what: "carry",
                    reason: format!("no time scaling of the carry stays inside the limits ({e:?})"),
                })?;
                let shortest = 4.0 * p.control_step;
                self.durations[2] = squeeze.max(shortest);
                self.durations[4] = release.max(shortest);
                self.durations[1] = approach.max(shortest);
                self.durations[3] = profile.duration();
                self.durations[5] = retreat.max(shortest);
                self.carry_profile = Some(profile);
            }
        }
        Ok(())
    }

    /// Both arms' via configurations: the pre-grasp pose with the fingertip raised to
    /// [`VIA_HEIGHT`] above the believed parcel's top.
    fn via_configurations(&self) -> Option<[SVector<f64, 7>; 2]> {
        let p = &self.params;
        let mut raised = p.trajectory.pick;
        raised[2] += 0.5 * p.parcel_size[2] + p.fingertip_radius + VIA_HEIGHT;
        let mut via = self.pregrasp_q;
        for (arm, q) in via.iter_mut().enumerate() {
            let pose = self.fingertip_target(arm, raised, p.schedule.clearance, self.tool_aim[arm]);
            *q = self.solve_ik(arm, &pose, &self.pregrasp_q[arm], "trajectory.pick", "via").ok()?;
        }
        Some(via)
    }

    /// The via configuration of `arm`, or its pre-grasp if it has none.
    pub fn via(&self, arm: usize) -> SVector<f64, 7> {
        self.via_q.map_or(self.pregrasp_q[arm], |v| v[arm])
    }

    /// The joint-space move of both arms from `start_q` (measured at the first step) to the
    /// pre-grasp, timed inside the limits: straight, or, if that would bring a fingertip within
    /// [`SWEEP_MARGIN`] of the believed parcel, through the via configurations, the requested
    /// duration split in proportion to the segments' shortest quintics.
    pub fn joint_move(&self, start_q: &[SVector<f64, 7>; 2]) -> JointMove {
        let p = &self.params;
        let (mode, duration) = (p.trajectory.timing, p.schedule.pregrasp_duration);
        let direct = || JointMove::direct(joint_segment(mode, &self.models, start_q, &self.pregrasp_q, &self.bounds, duration));
        let Some(via) = self.via_q else { return direct() };
        let centre = Vector3::from(p.trajectory.pick);
        let half = Vector3::from(p.parcel_size) * 0.5;
        if !segment_sweeps_box(&self.models, start_q, &self.pregrasp_q, &centre, &half, p.fingertip_radius, SWEEP_MARGIN) {
            return direct();
        }
        let t1 = quintic_joint_min_duration(start_q, &via, &self.bounds);
        let t2 = quintic_joint_min_duration(&via, &self.pregrasp_q, &self.bounds);
        let w = if t1 + t2 > 0.0 { t1 / (t1 + t2) } else { 0.5 };
        let first = joint_segment(mode, &self.models, start_q, &via, &self.bounds, duration * w);
        let second = joint_segment(mode, &self.models, &via, &self.pregrasp_q, &self.bounds, duration * (1.0 - w));
        JointMove { first, second: Some(second), duration: first.duration + second.duration }
    }

    /// The episode's phases with the joint-space move `joint_move`; the carry starts with the
    /// probe.
    pub fn timeline(&self, joint_move: &JointMove) -> Timeline {
        let mut d = self.durations;
        d[0] = joint_move.duration;
        d[3] += self.probe_time();
        Timeline::from_durations(&d)
    }

    /// How long the carry's probe lifts and holds the parcel before its path starts (s; 0
    /// without regrasps or probe).
    pub fn probe_time(&self) -> f64 {
        let s = &self.params.schedule;
        if s.max_regrasps > 0 && s.probe_height > 0.0 { s.probe_duration + s.probe_hold } else { 0.0 }
    }

    /// The probe's lift `(z, ż, z̈)` at carry time `t` (m; negative `t` before the path starts):
    /// a quintic up to `probe_height`, held from there on.
    fn probe_lift(&self, t: f64) -> (f64, f64, f64) {
        if self.probe_time() == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let s = &self.params.schedule;
        let (u, du, ddu) = quintic_time_scaling(t + self.probe_time(), s.probe_duration);
        (s.probe_height * u, s.probe_height * du, s.probe_height * ddu)
    }

    /// `(s, ṡ, s̈)` of the carry's path at `t` into the carry.
    pub fn carry_scaling(&self, t: f64) -> (f64, f64, f64) {
        match &self.carry_profile {
            Some(profile) => profile.at(t),
            None => quintic_time_scaling(t, self.durations[3]),
        }
    }

    /// [`Plan::carry_reference`] at carry time `t` (negative in the probe) with the path's start
    /// moved by `start` and raised by the probe, and its end moved by `end` (m), see
    /// [`move_path_start`] and [`move_path_end`].
    pub fn carry_reference_moved(&self, t: f64, start: &[f64; 3], end: &[f64; 3]) -> ParcelReference {
        let (s, ds, dds) = self.carry_scaling(t);
        let (lift, lift_rate, lift_acceleration) = self.probe_lift(t);
        let mut r = move_path_end(move_path_start(self.carry_reference(t), s, ds, dds, &[start[0], start[1], start[2] + lift]), s, ds, dds, end);
        // In the probe the path has not started (s = 0): the lift's own rates.
        r.velocity[2] += lift_rate;
        r.acceleration[2] += lift_acceleration;
        r
    }

    /// The fastest joint of both arms at joint speeds `qd`, as a fraction of its datasheet speed.
    pub fn speed_ratio(&self, qd: &[SVector<f64, 7>; 2]) -> f64 {
        let limit = &self.models[0].limits().velocity;
        qd.iter().flat_map(|qd| qd.iter().zip(limit).map(|(v, l)| v.abs() / l)).fold(0.0, f64::max)
    }

    /// The parcel's reference at `t` into the carry: the thesis's quintic over the carry's
    /// duration, or the time-optimal profile.
    pub fn carry_reference(&self, t: f64) -> ParcelReference {
        let traj = TrajectoryParams { duration: self.durations[3], ..self.params.trajectory };
        match &self.carry_profile {
            Some(profile) => {
                let (s, ds, dds) = profile.at(t);
                traj.reference_along_path(s, ds, dds)
            }
            None => traj.reference(t),
        }
    }

    /// Where `arm`'s retreat from `start` goes: straight back along the push to the clearance
    /// off the placed parcel's face, the tool's orientation and height kept.
    pub fn retreat_goal(&self, arm: usize, start: &Matrix4<f64>) -> Matrix4<f64> {
        let p = &self.params;
        let axis = self.grasp_axis();
        let along = Vector3::from(p.trajectory.place).dot(&axis) - self.push[arm].dot(&axis) * (0.5 * p.parcel_size[0] + p.fingertip_radius + p.schedule.clearance);
        let from = se3::translation(start);
        se3::transform(&se3::rotation(start), &(from - axis * from.dot(&axis) + axis * along))
    }

    /// The grasp axis: the world direction of arm 1's push (+x turned by the parcel's yaw).
    pub fn grasp_axis(&self) -> Vector3<f64> {
        self.push[0]
    }

    /// A world vector `v` in the grasp's frame: along the grasp axis, across it (horizontal),
    /// and up; world x, y, z for a parcel without yaw.
    pub fn in_grasp_frame(&self, v: &[f64; 3]) -> [f64; 3] {
        let (v, axis) = (Vector3::from(*v), self.grasp_axis());
        [v.dot(&axis), v.dot(&super::grip::across(&axis)), v.z]
    }

    /// `arm`'s retreat from the fingertip pose `start`, sampled from joint configuration `q`.
    fn retreat_points(&self, arm: usize, start: &Matrix4<f64>, q: &SVector<f64, 7>) -> Result<[PathPoint; LINE_GRID + 1], ParamError> {
        let line = StraightLine { start: *start, goal: self.retreat_goal(arm, start) };
        sample_joint_path(&self.models[arm], &self.models_locked[arm], self.params.chain, &line, q, &PathLoad::NONE, arm, "trajectory.place", "retreat")
    }

    /// The shortest quintic of `arm`'s retreat from the fingertip pose `start` at joint
    /// configuration `q` inside [`Plan::bounds`] (s); `None` if its path is out of reach.
    pub fn retreat_min_duration(&self, arm: usize, start: &Matrix4<f64>, q: &SVector<f64, 7>) -> Option<f64> {
        quintic_min_duration(&self.retreat_points(arm, start, q).ok()?, &self.bounds).ok()
    }

    /// Fingertip pose for `arm` with the parcel centred at `parcel`, the fingertip surface
    /// `gap` away from the parcel face and the tool aimed by `aim`.
    pub fn fingertip_target(&self, arm: usize, parcel: [f64; 3], gap: f64, aim: ToolAim) -> Matrix4<f64> {
        let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius + gap;
        let p = Vector3::from(parcel) - self.push[arm] * half;
        se3::transform(&self.tool_rotation(arm, &p, aim), &p)
    }

    /// The angle (rad) by which `arm`'s approach turns its tool from `pose` to the pose short of
    /// contact with the parcel at the pick moved by `moved` (m).
    pub fn approach_turn(&self, arm: usize, pose: &Matrix4<f64>, moved: &Vector3<f64>) -> f64 {
        let goal = self.fingertip_target(arm, (Vector3::from(self.params.trajectory.pick) + moved).into(), self.params.schedule.contact_gap, self.tool_aim[arm]);
        se3::log_so3(&(se3::rotation(pose).transpose() * se3::rotation(&goal))).norm()
    }

    /// How far the parcel measured at `position` lies from the pick, horizontally (m).
    pub fn moved_from_pick(&self, position: &[f64; 3]) -> [f64; 3] {
        let pick = &self.params.trajectory.pick;
        [position[0] - pick[0], position[1] - pick[1], 0.0]
    }

    /// The fingertip centre of `arm` in contact with the parcel at the pick position.
    pub fn nominal_grasp_position(&self, arm: usize) -> Vector3<f64> {
        let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius;
        Vector3::from(self.params.trajectory.pick) - self.push[arm] * half
    }

    /// The fingertip's orientation at a fingertip centre `position` outside the carry: with
    /// no yaw the tool axis lies in the vertical plane through the arm's base and the
    /// fingertip (so A5 and A7 stay near zero and the wrist does not flip); it is pitched down
    /// by β = `aim.pitch`: `z_t = u cos β − ẑ sin β`, `y_t = ẑ × u`, where `u` is the horizontal
    /// direction from the base turned by ψ = `aim.yaw` toward the push, `u = u₀ cos ψ + w sin ψ`
    /// (`w ⊥ u₀` horizontal, on the push's side).
    pub fn tool_rotation(&self, arm: usize, position: &Vector3<f64>, aim: ToolAim) -> Matrix3<f64> {
        let base = se3::translation(self.models[arm].base_pose());
        let u0 = Vector3::new(position.x - base.x, position.y - base.y, 0.0).normalize();
        let side = Vector3::z().cross(&u0);
        let w = if side.dot(&self.push[arm]) < 0.0 { -side } else { side };
        let u = u0 * aim.yaw.cos() + w * aim.yaw.sin();
        let y = Vector3::z().cross(&u);
        let z = u * aim.pitch.cos() - Vector3::z() * aim.pitch.sin();
        Matrix3::from_columns(&[y.cross(&z), y, z])
    }

    /// Solve the inverse kinematics of `arm`'s pre-grasp, grasp, carry and place poses with the
    /// tool aimed by `aim`; the pre-grasp configuration, or why a pose is out of reach.
    fn check_reach(&self, arm: usize, aim: ToolAim) -> Result<SVector<f64, 7>, ParamError> {
        let traj = self.params.trajectory;
        let clearance = self.wrist_face_clearance(arm, aim);
        if clearance < WRIST_FACE_CLEARANCE {
            let reason = format!("the wrist would pass {:.1} mm off the parcel's face", 1e3 * clearance);
            return Err(ParamError::Unreachable { parameter: "trajectory.pick", arm: arm + 1, what: "grasp", reason });
        }
        let pre = self.fingertip_target(arm, traj.pick, self.params.schedule.clearance, aim);
        let pregrasp = self.solve_ik_seeded(arm, &pre, "trajectory.pick", "pre-grasp")?;
        self.clear_of_joint_limits(arm, &pregrasp, "trajectory.pick", "pre-grasp")?;
        // The carry keeps the grasp's orientation: check the path is reachable with it.
        let grasp = self.fingertip_target(arm, traj.pick, 0.0, aim);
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

    /// How far the wrist's nearest point stays off the squeezed face's plane with the tool aimed
    /// by `aim` at the grasp (m): the fingertip's radius plus how far the flange leans back from
    /// the face, less the wrist's radius.
    fn wrist_face_clearance(&self, arm: usize, aim: ToolAim) -> f64 {
        let nominal = self.nominal_grasp_position(arm);
        let lean = self.tool_rotation(arm, &nominal, aim).column(2).dot(&self.push[arm]);
        self.params.fingertip_radius + FLANGE_TO_FINGERTIP * lean - WRIST_RADIUS
    }

    /// An inverse-kinematics solution is clamped into the joint limits, but the task-space
    /// controller between two checked poses is not: a pose solved within
    /// `JOINT_LIMIT_MARGIN` of a limit runs into it mid-carry and flips the wrist. A pose
    /// near a singularity is reached, but the push chatters there: the task Jacobian's
    /// smallest singular value must be at least `MIN_SIGMA`.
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

    /// [`solve_ik`](Self::solve_ik) from each of the elbow-up seeds in turn.
    fn solve_ik_seeded(&self, arm: usize, target_world: &Matrix4<f64>, parameter: &'static str, what: &'static str) -> Result<SVector<f64, 7>, ParamError> {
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

    fn solve_ik(&self, arm: usize, target_world: &Matrix4<f64>, seed: &SVector<f64, 7>, parameter: &'static str, what: &'static str) -> Result<SVector<f64, 7>, ParamError> {
        let options = planner_ik_options(1e-7);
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
}

/// One arm's sampled carry and the shortest quintics of its approach, carry and retreat (s).
#[derive(Clone, Copy)]
struct ArmPaths {
    approach: f64,
    carry: f64,
    retreat: f64,
    carry_points: [PathPoint; CARRY_GRID + 1],
}

impl ArmPaths {
    /// The smallest singular value of the chain's Jacobian along the carry.
    fn carry_sigma_min(&self) -> f64 {
        self.carry_points.iter().map(|p| p.sigma_min).fold(f64::INFINITY, f64::min)
    }
}

fn rot_z_pi() -> Matrix3<f64> {
    Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default task: both arms reach with the same pitch, the first candidate whose 2 s
    /// carry needs no stretch inside the velocity limits (the configured 0.2 rad would need
    /// one), their pre-grasp poses mirror each other, and the nominal grasp sits a half side
    /// plus a fingertip radius off the pick.
    #[test]
    fn the_default_plan_reaches_with_the_first_pitch_that_needs_no_stretch_and_mirrors_the_arms() {
        let p = Params::default();
        let plan = Plan::new(p, crate::model::IIWA14_URDF).expect("reachable");
        assert_eq!(plan.tool_aim, [ToolAim { pitch: p.tool_pitch + 1.0, yaw: 0.0 }; 2]);
        assert_eq!(plan.durations[3], p.trajectory.duration);
        let configured_aim = ToolAim { pitch: p.tool_pitch, yaw: 0.0 };
        let configured = Plan { tool_aim: [configured_aim; 2], ..plan.clone() };
        let q = configured.check_reach(0, configured_aim).expect("the configured pitch reaches");
        let paths = configured.arm_paths(0, configured_aim, &q).expect("timed");
        assert!(paths.carry > p.trajectory.duration, "the configured pitch's carry needs {} s", paths.carry);
        let tips = [0, 1].map(|a| se3::translation(&plan.models[a].forward_kinematics_world(&plan.pregrasp_q[a])));
        assert!((tips[0].x + tips[1].x).abs() < 1e-6 && (tips[0].y - tips[1].y).abs() < 1e-6, "{tips:?}");
        let half = 0.5 * p.parcel_size[0] + p.fingertip_radius;
        assert!((plan.nominal_grasp_position(0) - Vector3::new(-half, -0.4, 0.1)).norm() < 1e-12);
        assert_eq!(plan.pregrasp_q[0][2], 0.0, "A3 stays at 0 in the locked-A3 mode");
    }

    /// A parcel turned by 0.15 rad on the floor: the pushes lie along its turned x faces'
    /// normal, the grasp frame takes that axis to x, and the retreat backs off along it.
    #[test]
    fn a_turned_parcel_is_grasped_along_its_faces_normal() {
        let yaw = 0.15f64;
        let plan = Plan::new(Params { parcel_yaw: yaw, ..Params::default() }, crate::model::IIWA14_URDF).unwrap();
        let axis = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        assert!((plan.push[0] - axis).norm() < 1e-15 && (plan.push[1] + axis).norm() < 1e-15);
        let [along, across, up] = plan.in_grasp_frame(&[axis.x, axis.y, 0.5]);
        assert!((along - 1.0).abs() < 1e-15 && across.abs() < 1e-15 && up == 0.5);
        let pick = Vector3::from(plan.params.trajectory.pick);
        for arm in 0..2 {
            let off = plan.nominal_grasp_position(arm) - pick;
            assert!(off.cross(&axis).norm() < 1e-12, "arm {arm}'s fingertip lies on the grasp axis through the pick: {off:?}");
            let start = plan.fingertip_target(arm, plan.params.trajectory.place, 0.0, plan.tool_aim[arm]);
            let back = se3::translation(&plan.retreat_goal(arm, &start)) - se3::translation(&start);
            assert!((back.norm() - plan.params.schedule.clearance).abs() < 1e-9 && back.dot(&plan.push[arm]) < 0.0, "{back:?}");
        }
        let square = Plan::new(Params { parcel_yaw: yaw, grasp_along_yaw: false, ..Params::default() }, crate::model::IIWA14_URDF).unwrap();
        assert_eq!(square.grasp_axis(), Vector3::x());
    }

    /// `thesis` episode 2 (seed 1): a 0.336 m long parcel at x = 0.189 m puts its +x face
    /// 0.39 m from arm 2's base in x. No pitch reaches it with the tool in the base's plane (A4
    /// folds to its limit); the tool turned toward the push does, with the wrist off the face.
    #[test]
    fn a_long_parcel_by_a_base_is_reached_with_the_tool_turned_toward_the_push() {
        let size = [0.336, 0.267, 0.302];
        let mut p = Params::default().with_parcel_on_floor(size, [0.1889, -0.4], [0.0, 0.4]);
        p.parcel_size = size;
        let plan = Plan::new(p, crate::model::IIWA14_URDF).expect("reachable with a yawed tool");
        assert_eq!(plan.tool_aim[0].yaw, 0.0, "the far arm keeps the base's plane");
        assert!(plan.tool_aim[1].yaw > 0.0, "{:?}", plan.tool_aim);
        assert!(plan.wrist_face_clearance(1, plan.tool_aim[1]) >= WRIST_FACE_CLEARANCE);
        let e = Plan::new(Params { max_tool_yaw: 0.0, ..p }, crate::model::IIWA14_URDF).unwrap_err();
        assert!(matches!(e, ParamError::Unreachable { arm: 2, .. }), "{e}");
        assert!(e.to_string().contains("no other tool aim"), "{e}");
    }

    /// `warehouse` episode 1405 (seed 1): a 0.449 m long parcel at x = 0.195 m. Its +x face is
    /// reached at the pick with the tool yawed, but the straight carry passes arm 2's base with
    /// the face 0.4 m from the shoulder, where every aim folds A4 to its limit; centred on the
    /// place's x by mid-way, the carry passes between the bases.
    #[test]
    fn a_long_parcel_off_to_one_side_is_carried_centred_first() {
        let size = [0.449, 0.3, 0.3];
        let mut p = Params::default().with_parcel_on_floor(size, [0.1948, -0.4], [0.0, 0.4]);
        (p.parcel_size, p.trajectory.timing) = (size, TimingMode::Fastest);
        let plan = Plan::new(p, crate::model::IIWA14_URDF).expect("reachable centred first");
        assert_eq!(plan.params.trajectory.x_settle, p.fallback_x_settle);
        let e = Plan::new(Params { fallback_x_settle: 0.0, ..p }, crate::model::IIWA14_URDF).unwrap_err();
        assert!(matches!(e, ParamError::Unreachable { arm: 2, .. }), "{e}");
        // A parcel the straight carry reaches keeps it.
        let near = Params::default().with_parcel_on_floor(size, [0.05, -0.4], [0.0, 0.4]);
        let plan = Plan::new(Params { parcel_size: size, ..near }, crate::model::IIWA14_URDF).expect("reachable");
        assert_eq!(plan.params.trajectory.x_settle, 1.0);
    }

    /// `thesis` episode 572 (seed 1): the first pitch whose phases all keep their durations
    /// carries arm 2 at σ_min 0.109, where a 7.7 kg parcel turning at lift-off whipped A7 to
    /// 1.04× its datasheet speed; the plan goes on to a pitch whose carry stays better
    /// conditioned.
    #[test]
    fn of_the_aims_that_keep_the_durations_a_well_conditioned_carry_is_taken() {
        let size = [0.391, 0.267, 0.253];
        let mut p = Params::default().with_parcel_on_floor(size, [0.0795, -0.4], [0.0, 0.4]);
        p.parcel_size = size;
        p.trajectory.duration = 2.62;
        let plan = Plan::new(p, crate::model::IIWA14_URDF).unwrap();
        let carry_sigma = |aim: ToolAim| {
            let q = plan.check_reach(1, aim).unwrap();
            let paths = plan.arm_paths(1, aim, &q).unwrap();
            (paths.carry_sigma_min(), plan.timed_score(&paths).1)
        };
        let first = ToolAim { pitch: 1.2, yaw: 0.0 };
        let (sigma, as_asked) = carry_sigma(first);
        assert!(as_asked && sigma < p.min_carry_sigma, "{sigma}");
        assert_ne!(plan.tool_aim[1], first);
        let (sigma, as_asked) = carry_sigma(plan.tool_aim[1]);
        assert!(as_asked && sigma >= p.min_carry_sigma, "{:?}: {sigma}", plan.tool_aim[1]);
        let first_kept = Plan::new(Params { min_carry_sigma: 0.0, ..p }, crate::model::IIWA14_URDF).unwrap();
        assert_eq!(first_kept.tool_aim[1], first);
    }

    /// A tool yawed until it lies along the face would rub the parcel with the wrist: refused.
    #[test]
    fn a_tool_along_the_face_is_refused() {
        let plan = Plan::new(Params::default(), crate::model::IIWA14_URDF).unwrap();
        let along = ToolAim { pitch: 0.2, yaw: 2.4 };
        assert!(plan.wrist_face_clearance(0, along) < WRIST_FACE_CLEARANCE);
        let e = plan.check_reach(0, along).unwrap_err();
        assert!(e.to_string().contains("off the parcel's face"), "{e}");
    }

    #[test]
    fn an_unreachable_place_is_named() {
        let mut p = Params::default();
        p.trajectory.place = [0.0, 1.6, 0.1];
        let e = Plan::new(p, crate::model::IIWA14_URDF).unwrap_err();
        assert_eq!(e.parameter(), "trajectory.place", "{e}");
    }
}

#[cfg(test)]
mod timing_tests {
    use super::*;
    use crate::control::force_closure::STANDARD_GRAVITY;
    use crate::control::timing::quintic_time_scaling_at;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points of the independent check grid (four times TOPP-RA's).
    const CHECK: usize = 4 * CARRY_GRID + 1;
    /// Samples per second of the time check.
    const RATE: f64 = 1000.0;

    fn plan_for(mass: f64, size: f64, start_x: f64, duration: f64, timing: TimingMode) -> Plan {
        let mut p = Params::default().with_parcel_on_floor([size; 3], [start_x, -0.4], [0.0, 0.4]);
        p.trajectory.duration = duration;
        p.trajectory.timing = timing;
        p.squeeze_mass_kg = mass.max(p.squeeze_mass_kg);
        Plan::new(p, crate::model::IIWA14_URDF).expect("reachable")
    }

    /// The worst ratio of |q̇|, |q̈| and |τ| to their bounds along `points` timed by `scaling`
    /// over `duration`, sampled in time.
    fn worst_ratio<const G: usize>(points: &[PathPoint; G], bounds: &JointBounds, duration: f64, scaling: &dyn Fn(f64) -> (f64, f64, f64)) -> [f64; 3] {
        let mut worst = [0.0f64; 3];
        let n = (duration * RATE).ceil() as usize;
        for k in 0..=n {
            let (s, ds, dds) = scaling(duration * k as f64 / n as f64);
            let x = s.clamp(0.0, 1.0) * (G - 1) as f64;
            let i = (x.floor() as usize).min(G - 2);
            let w = x - i as f64;
            let at = |f: fn(&PathPoint) -> SVector<f64, 7>| f(&points[i]) * (1.0 - w) + f(&points[i + 1]) * w;
            let (dq, ddq, m_dq, m_ddq_c, g) = (at(|p| p.dq), at(|p| p.ddq), at(|p| p.m_dq), at(|p| p.m_ddq_c), at(|p| p.static_torque));
            for j in 0..7 {
                worst[0] = worst[0].max((dq[j] * ds).abs() / bounds.velocity[j]);
                worst[1] = worst[1].max((ddq[j] * ds * ds + dq[j] * dds).abs() / bounds.acceleration[j]);
                worst[2] = worst[2].max((m_ddq_c[j] * ds * ds + m_dq[j] * dds + g[j]).abs() / bounds.torque[j]);
            }
        }
        worst
    }

    /// Property: over random parcels of the thesis's envelope, in both timings, every timed
    /// reference (the joint-space move, the approach, the carry, the retreat) keeps its joint
    /// velocity, acceleration and torque inside the bounds, and the carry's load inside the
    /// believed squeeze, checked on a grid four times finer than the one they were timed on and
    /// at 1 kHz. (TOPP-RA holds its constraints at its grid points; between them the tolerance
    /// is 1 %, still under the datasheet.)
    #[test]
    fn timed_references_never_exceed_the_limits_over_random_parcels() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for case in 0..8 {
            let (mass, size, start_x, duration) = (rng.random_range(1.0..8.0), rng.random_range(0.2..0.4), rng.random_range(-0.2..0.2), rng.random_range(2.0..4.0));
            for timing in [TimingMode::Fixed, TimingMode::Fastest] {
                let plan = plan_for(mass, size, start_x, duration, timing);
                let p = plan.params;
                let what = format!("case {case} ({mass:.2} kg, {size:.3} m, x {start_x:.3}, {duration:.2} s, {timing:?})");
                let b = plan.bounds;
                // The joint-space move from upright, exact at each sample.
                let start = [SVector::<f64, 7>::zeros(); 2];
                let mv = plan.joint_move(&start);
                let n = (mv.duration * RATE).ceil() as usize;
                for k in 0..=n {
                    let t = mv.duration * k as f64 / n as f64;
                    for arm in 0..2 {
                        let (_, qd, qdd) = mv.reference(&start[arm], &plan.via(arm), &plan.pregrasp_q[arm], t);
                        for j in 0..7 {
                            assert!(qd[j].abs() <= b.velocity[j] * (1.0 + 1e-9), "{what}: joint move A{} {} rad/s at {t}", j + 1, qd[j]);
                            assert!(qdd[j].abs() <= b.acceleration[j] * (1.0 + 1e-6), "{what}: joint move A{} {} rad/s² at {t}", j + 1, qdd[j]);
                        }
                    }
                }
                for arm in 0..2 {
                    let aim = plan.tool_aim[arm];
                    let (model, locked) = (&plan.models[arm], &plan.models_locked[arm]);
                    let nominal = plan.nominal_grasp_position(arm);
                    let carry = CarryPath { params: &p, rotation: plan.tool_rotation(arm, &nominal, aim), offset: nominal - Vector3::from(p.trajectory.pick) };
                    let load = PathLoad { mass: 0.5 * p.squeeze_mass_kg, squeeze: 0.5 * p.limits.squeeze_fraction * p.force_closure.max_internal_force, push: plan.push[arm], fingertip_radius: p.fingertip_radius };
                    let seed = plan.pregrasp_q[arm];
                    let points = sample_joint_path::<CHECK>(model, locked, p.chain, &carry, &seed, &load, arm, "t", "carry").unwrap();
                    let w = worst_ratio(&points, &b, plan.durations[3], &|t| plan.carry_scaling(t));
                    assert!(w.iter().all(|&r| r <= 1.01), "{what}: carry, arm {}: |q̇|, |q̈|, |τ| at {w:?} of their bounds", arm + 1);
                    let line = StraightLine { start: model.forward_kinematics_world(&seed), goal: plan.fingertip_target(arm, p.trajectory.pick, p.schedule.contact_gap, aim) };
                    let points = sample_joint_path::<CHECK>(model, locked, p.chain, &line, &seed, &PathLoad::NONE, arm, "t", "approach").unwrap();
                    let w = worst_ratio(&points, &b, plan.durations[1], &|t| quintic_time_scaling_at(t, plan.durations[1]));
                    assert!(w.iter().all(|&r| r <= 1.01), "{what}: approach, arm {}: {w:?}", arm + 1);
                }
                // The carry's load inside the believed squeeze (eq. 3.4).
                let r = friction_acceleration_bound(&p);
                let n = (plan.durations[3] * RATE).ceil() as usize;
                for k in 0..=n {
                    let a = plan.carry_reference(plan.durations[3] * k as f64 / n as f64).acceleration;
                    let load = a[1].hypot(a[2] + STANDARD_GRAVITY);
                    assert!(load <= r * 1.01, "{what}: carry load {load} m/s² above {r}");
                }
                // fixed keeps what was asked where it is feasible, never less.
                if timing == TimingMode::Fixed {
                    assert!(plan.durations[3] >= duration && plan.durations[1] >= p.schedule.approach_duration, "{what}: {:?}", plan.durations);
                }
            }
        }
    }

    /// fixed: a carry asked for 0.5 s is stretched to the shortest quintic inside the limits; one
    /// asked for 10 s is kept; fastest is quicker than both fixed's shortest and the thesis's 2 s.
    #[test]
    fn fixed_stretches_only_what_is_infeasible_and_fastest_is_quicker() {
        let short = plan_for(5.0, 0.2, 0.0, 0.5, TimingMode::Fixed);
        let long = plan_for(5.0, 0.2, 0.0, 10.0, TimingMode::Fixed);
        let fastest = plan_for(5.0, 0.2, 0.0, 2.0, TimingMode::Fastest);
        assert!(short.durations[3] > 1.0 && short.durations[3] < 2.5, "{:?}", short.durations);
        assert_eq!(long.durations[3], 10.0);
        assert!(fastest.durations[3] < short.durations[3] && fastest.carry_profile.is_some(), "{} vs {}", fastest.durations[3], short.durations[3]);
        // The default schedule is feasible as asked: squeeze, release, approach and retreat kept.
        let d = Params::default().schedule;
        assert_eq!([long.durations[1], long.durations[2], long.durations[4], long.durations[5]], [d.approach_duration, d.squeeze_duration, d.release_duration, d.retreat_duration]);
    }

    /// The joint-space move from upright goes straight to the pre-grasp of the default 0.2 m
    /// parcel (its fingertips clear it by about 10 mm) and through the via configuration for a
    /// 0.3 m one (the straight move's fingertips would come down on its top).
    #[test]
    fn a_joint_move_that_would_sweep_the_parcel_goes_through_the_via_configuration() {
        let start = [SVector::<f64, 7>::zeros(); 2];
        for (size, via) in [(0.2, false), (0.3, true)] {
            let plan = plan_for(5.0, size, 0.0, 2.0, TimingMode::Fixed);
            let p = plan.params;
            let centre = Vector3::from(p.trajectory.pick);
            let half = Vector3::from(p.parcel_size) * 0.5;
            let straight = segment_sweeps_box(&plan.models, &start, &plan.pregrasp_q, &centre, &half, p.fingertip_radius, SWEEP_MARGIN);
            let mv = plan.joint_move(&start);
            assert_eq!((straight, mv.second.is_some()), (via, via), "size {size}");
            if via {
                let v = plan.via_q.expect("the via is reachable");
                assert!(!segment_sweeps_box(&plan.models, &start, &v, &centre, &half, p.fingertip_radius, SWEEP_MARGIN));
                assert!(!segment_sweeps_box(&plan.models, &v, &plan.pregrasp_q, &centre, &half, p.fingertip_radius, SWEEP_MARGIN));
                let tip = se3::translation(&plan.models[0].forward_kinematics_world(&v[0]));
                assert!((tip.z - (size + p.fingertip_radius + VIA_HEIGHT)).abs() < 1e-6, "via fingertip at {tip:?}");
            }
        }
    }

    /// A bound that no timing can meet is refused by name: a torque margin below the arm's own
    /// static load, and a squeeze budget that cannot hold the believed parcel's weight.
    #[test]
    fn limits_no_timing_can_meet_are_refused_by_name() {
        let mut p = Params::default();
        p.limits.torque_fraction = 0.05;
        assert_eq!(Plan::new(p, crate::model::IIWA14_URDF).unwrap_err().parameter(), "limits.torque_fraction");
        let mut p = Params::default();
        p.limits.squeeze_fraction = 0.01;
        let e = Plan::new(p, crate::model::IIWA14_URDF).unwrap_err();
        assert_eq!(e.parameter(), "limits.squeeze_fraction", "{e}");
        let mut p = Params::default();
        p.limits.velocity_fraction = 0.0;
        assert_eq!(p.validate().unwrap_err().parameter(), "limits.velocity_fraction");
    }
}
