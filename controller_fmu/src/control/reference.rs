//! Where the parcel and each fingertip should be: the parcel's reference in each phase, and
//! each arm's task-space target (pose, twist, push force and moment) built from it.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::governor::{CLOCK_SLEW, CarryClock};
use super::hybrid::HybridTarget;
use super::plan::Plan;
use super::serde_matrix;
use super::supervisor::{Phase, RegraspState};
use super::trajectory::{ParcelReference, quintic_time_scaling};
use crate::model::se3;

/// The desired parcel position, velocity and acceleration in `phase`: in the carry the path's
/// timed scaling at `carry_time` on the governor's `clock`, its start moved by `start` (where a
/// regrasp left the parcel) and its end by `set_down` (m);
/// the place, so moved, at the release (which lowers from there) and at rest after it; the
/// pick before the carry.
pub fn parcel_reference(plan: &Plan, phase: Phase, carry_time: f64, clock: &CarryClock, start: &[f64; 3], set_down: &[f64; 3]) -> ParcelReference {
    let traj = &plan.params.trajectory;
    match phase {
        Phase::Carry => clock.scale(plan.carry_reference_moved(carry_time, start, set_down)),
        Phase::Release => ParcelReference { position: [0, 1, 2].map(|k| traj.place[k] + set_down[k]), ..Default::default() },
        Phase::Retreat | Phase::Done => ParcelReference { position: traj.place, ..Default::default() },
        _ => ParcelReference { position: traj.pick, ..Default::default() },
    }
}

/// The parcel's reference over a regrasp, `since` s into it: the carry's clock, left at carry
/// time `r.carry_time` and rate `r.carry_rate`, brakes at the governor's [`CLOCK_SLEW`] to a stop;
/// from there the parcel is lowered straight down by `r.depth` over `r.lower_time` (a quintic),
/// as the release sets a parcel down, and held there. The path starts `r.moved` from the pick,
/// `set_down` as for the carry.
pub fn regrasp_reference(plan: &Plan, r: &RegraspState, since: f64, set_down: &[f64; 3]) -> ParcelReference {
    let (c, dc, ddc) = braked_clock(r.carry_time, r.carry_rate, since);
    let path = plan.carry_reference_moved(c, &r.moved, set_down);
    let (v, a) = (Vector3::from(path.velocity), Vector3::from(path.acceleration));
    let (s, ds, dds) = quintic_time_scaling(since - brake_time(r.carry_rate), r.lower_time);
    let down = Vector3::z() * -r.depth;
    ParcelReference {
        position: (Vector3::from(path.position) + down * s).into(),
        velocity: (v * dc + down * ds).into(),
        acceleration: (a * dc * dc + v * ddc + down * dds).into(),
    }
}

/// How long the carry's clock takes to stop from `rate` at the governor's [`CLOCK_SLEW`] (s).
pub fn brake_time(rate: f64) -> f64 {
    rate / CLOCK_SLEW
}

/// The carry's time `(c, ċ, c̈)` at `t` after it was left at `c0` moving at `rate`: braking at
/// [`CLOCK_SLEW`], then stopped.
fn braked_clock(c0: f64, rate: f64, t: f64) -> (f64, f64, f64) {
    let t = t.clamp(0.0, brake_time(rate));
    let decelerating = if t < brake_time(rate) { -CLOCK_SLEW } else { 0.0 };
    (c0 + rate * t - 0.5 * CLOCK_SLEW * t * t, rate - CLOCK_SLEW * t, decelerating)
}

/// One arm's task-space segment: where it started, and from lift-off on, where the fingertip
/// holds the parcel and with which orientation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmSegment {
    /// Fingertip pose at the start of the current phase.
    #[serde(with = "serde_matrix")]
    pub start: Matrix4<f64>,
    /// Fingertip centre relative to its nominal place on the parcel's face, captured at lift-off
    /// (the x part is unused: x is force-controlled).
    #[serde(with = "serde_matrix")]
    pub carry_offset: Vector3<f64>,
    /// Desired tool rotation from lift-off to release.
    #[serde(with = "serde_matrix")]
    pub carry_rotation: Matrix3<f64>,
    /// How far the fingertips lower the parcel over the release's first half (m), see
    /// [`set_down_depth`].
    pub set_down: f64,
    /// How far the approach moves the grasp from the pick (m): after a regrasp, to where its
    /// set-down left the parcel and across the grasp axis toward the centre of mass.
    #[serde(with = "serde_matrix")]
    pub pick_moved: Vector3<f64>,
}

/// Below its believed rest height a released parcel is pressed by this much (m), so that the
/// floor takes its weight before the squeeze lets go.
pub const SET_DOWN_MARGIN: f64 = 0.002;

/// How far to lower the parcel at the release: the carry ends where tracking left it, up to a
/// centimetre above the floor with a heavy or off-centre parcel, and a squeeze ramped down in
/// the air drops it and lets it turn on the fingertips. Down by the measured height `parcel_z`
/// above the believed rest height `rest_z`, plus [`SET_DOWN_MARGIN`].
pub fn set_down_depth(parcel_z: f64, rest_z: f64) -> f64 {
    (parcel_z - rest_z).max(0.0) + SET_DOWN_MARGIN
}

impl ArmSegment {
    /// Start phase `next` with the fingertip at `pose`, the parcel measured at height `parcel_z`
    /// and the carry's path starting `start` (m) from the pick.
    pub fn enter(&mut self, plan: &Plan, arm: usize, next: Phase, pose: &Matrix4<f64>, parcel_z: f64, start: &[f64; 3]) {
        self.start = *pose;
        if next == Phase::Release {
            self.set_down = set_down_depth(parcel_z, plan.params.trajectory.place[2]);
        }
        if next == Phase::Carry {
            let nominal = plan.nominal_grasp_position(arm);
            self.carry_offset = se3::translation(pose) - nominal - Vector3::from(*start);
            // Where the approach put the tool: a regrasp's grasp is turned with its place.
            self.carry_rotation = plan.tool_rotation(arm, &(nominal + self.pick_moved), plan.tool_aim[arm]);
        }
    }
}

/// The contact one arm is asked for: its push (N), the normal force it measures (N) and the
/// moment about the grasp axis it exerts (N·m, world x).
#[derive(Clone, Copy, Debug, Default)]
pub struct Contact {
    pub push: f64,
    /// The direction it pushes along (world unit vector), [`push_direction`](super::force_closure::push_direction).
    pub direction: Vector3<f64>,
    pub measured: f64,
    pub spin_moment: f64,
    /// The turn of the tool's orientation target about the grasp axis (rad, world x) that
    /// levels the parcel, [`GripState::wrist_turn`](super::grip::GripState).
    pub wrist_turn: f64,
    /// The tilt of the line between the fingertips about world y that levels the parcel's
    /// pitch (rad), [`GripState::grasp_tilt`](super::grip::GripState).
    pub grasp_tilt: f64,
    /// The turn of that line about the vertical that turns back the parcel's yaw (rad),
    /// [`GripState::grasp_turn`](super::grip::GripState).
    pub grasp_turn: f64,
}

/// A phase, the time since it began and its duration (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseTime {
    pub phase: Phase,
    pub since: f64,
    pub duration: f64,
}

/// The task-space target of `arm` at `at`, or `None` for joint-space control, with the
/// fingertip at `pose` now.
pub fn arm_target(plan: &Plan, arm: usize, segment: &ArmSegment, at: PhaseTime, reference: &ParcelReference, contact: &Contact, pose: &Matrix4<f64>) -> Option<HybridTarget> {
    let PhaseTime { phase, since, duration } = at;
    let p = &plan.params;
    let sched = &p.schedule;
    let aim = plan.tool_aim[arm];
    // Away from the placed parcel, translation only: the tool keeps its orientation.
    let retreat = |duration: f64| Some(straight_line_target(&segment.start, &plan.retreat_goal(arm, &segment.start), since, duration));
    match phase {
        Phase::PreGrasp => None,
        Phase::Approach => Some(straight_line_target(&segment.start, &plan.fingertip_target(arm, (Vector3::from(p.trajectory.pick) + segment.pick_moved).into(), sched.contact_gap, aim), since, duration)),
        Phase::Retreat => retreat(duration),
        Phase::Done => retreat(0.0),
        Phase::Squeeze | Phase::Carry | Phase::Regrasp | Phase::Release | Phase::Failed => {
            let push = plan.push[arm];
            let axis = plan.grasp_axis();
            // The nominal fingertip centre: the parcel reference, offset to its face.
            let half = 0.5 * p.parcel_size[0] + p.fingertip_radius;
            // The fingertip turned with the grasp line by the levelling tilt about the horizontal
            // across it and the turn about the vertical (small angles).
            let lever = -push * half;
            let tilt = super::grip::across(&axis).cross(&lever) * contact.grasp_tilt + Vector3::z().cross(&lever) * contact.grasp_turn;
            let (mut position, mut velocity, mut acceleration) = match phase {
                // The regrasp brakes the carry, lowers the parcel onto the floor and lets go there.
                Phase::Carry | Phase::Regrasp => (
                    Vector3::from(reference.position) - push * half + segment.carry_offset + tilt,
                    Vector3::from(reference.velocity),
                    Vector3::from(reference.acceleration),
                ),
                // The carry's last target (the error that holds the parcel up stays), lowered
                // onto the floor.
                Phase::Release => {
                    let (s, ds, dds) = quintic_time_scaling(since, 0.5 * duration);
                    let down = -Vector3::z() * segment.set_down;
                    (Vector3::from(reference.position) - push * half + segment.carry_offset + tilt + down * s, down * ds, down * dds)
                }
                _ => (se3::translation(&segment.start), Vector3::zeros(), Vector3::zeros()),
            };
            // The tool keeps one orientation from squeeze through the carry, but for the turn
            // about the grasp axis that levels the parcel: any other turn of the sphere would
            // roll it over the face and walk the contact point off the parcel's centre line (a
            // lever for gravity about the contact axis), or spin the parcel.
            // Over the release that orientation fades into where the tool is: the difference is
            // the wrist's deflection under the contacts' moment, which whips the wrist once they
            // let go.
            let rotation = match phase {
                Phase::Squeeze => plan.tool_rotation(arm, &position, aim),
                // A regrasp lets go over its second half.
                Phase::Release | Phase::Regrasp => {
                    let (start, fade) = if phase == Phase::Release { (0.0, duration) } else { (0.5 * duration, 0.5 * duration) };
                    let r0 = turned_about(&axis, &segment.carry_rotation, contact.wrist_turn);
                    let deflection = se3::log_so3(&(r0.transpose() * se3::rotation(pose)));
                    r0 * se3::exp_so3(&(deflection * quintic_time_scaling(since - start, fade).0))
                }
                Phase::Carry => turned_about(&axis, &segment.carry_rotation, contact.wrist_turn),
                _ => segment.carry_rotation,
            };
            // Along the push the position is force-controlled: desire where the tip is.
            let tip = se3::translation(pose);
            position = position - axis * position.dot(&axis) + axis * tip.dot(&axis);
            velocity -= axis * velocity.dot(&axis);
            acceleration -= axis * acceleration.dot(&axis);
            let (twist, twist_rate) = desired_body_twist(&rotation, &velocity, &acceleration);
            Some(HybridTarget {
                pose: se3::transform(&rotation, &position),
                twist,
                twist_rate,
                push_direction: Some(contact.direction),
                force: contact.push,
                measured_force: contact.measured,
                // About the grasp axis, in the fingertip's frame.
                moment: se3::rotation(pose).transpose() * axis * contact.spin_moment,
            })
        }
    }
}

/// `r` turned by `angle` about the grasp `axis` (world).
fn turned_about(axis: &Vector3<f64>, r: &Matrix3<f64>, angle: f64) -> Matrix3<f64> {
    se3::exp_so3(&(axis * angle)) * r
}

/// Body twist and its rate of a frame with constant rotation `r` moving at world velocity `v`
/// and acceleration `a`: `V = [0; Rᵀv]`, `V̇ = [0; Rᵀa]`.
fn desired_body_twist(r: &Matrix3<f64>, v: &Vector3<f64>, a: &Vector3<f64>) -> (Vector6<f64>, Vector6<f64>) {
    let rt = r.transpose();
    (se3::stack(&Vector3::zeros(), &(rt * v)), se3::stack(&Vector3::zeros(), &(rt * a)))
}

/// Quintic straight-line motion of the fingertip from `start` to `goal`, at time `t` of
/// `duration`: the position along the line and the orientation about one fixed axis,
/// `R(s) = R₀ exp([ω] s)` with `ω = log(R₀ᵀ R₁)`, on the same quintic `s(t)`. (Taking the goal's
/// orientation from the first step instead asks for a step in orientation, which the wrist's
/// stiff gains turn into a burst of A5–A7 speed at the start of the approach.)
pub fn straight_line_target(start: &Matrix4<f64>, goal: &Matrix4<f64>, t: f64, duration: f64) -> HybridTarget {
    let (s, ds, dds) = if duration > 0.0 { quintic_time_scaling(t, duration) } else { (1.0, 0.0, 0.0) };
    let p0 = se3::translation(start);
    let delta = se3::translation(goal) - p0;
    let r0 = se3::rotation(start);
    let omega = se3::log_so3(&(r0.transpose() * se3::rotation(goal)));
    let rotation = r0 * se3::exp_so3(&(omega * s));
    let pose = se3::transform(&rotation, &(p0 + delta * s));
    // Desired-frame twist [ω ṡ; Rᵀ ṗ] and its rate [ω s̈; Rᵀ p̈ − (ω ṡ) × Rᵀ ṗ].
    let r_t = rotation.transpose();
    let (w, v) = (omega * ds, r_t * delta * ds);
    let twist = se3::stack(&w, &v);
    let twist_rate = se3::stack(&(omega * dds), &(r_t * delta * dds - w.cross(&v)));
    HybridTarget { pose, twist, twist_rate, push_direction: None, force: 0.0, measured_force: 0.0, moment: Vector3::zeros() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Params;

    #[test]
    fn a_regrasp_brakes_the_carry_and_lowers_the_parcel_straight_down() {
        let plan = Plan::new(Params::default(), crate::model::IIWA14_URDF).unwrap();
        let r = RegraspState { carry_time: 0.15, carry_rate: 0.8, depth: 0.03, lower_time: 0.5, ..RegraspState::default() };
        let at = |t| regrasp_reference(&plan, &r, t, &[0.0; 3]);
        let left = plan.carry_reference_moved(0.15, &[0.0; 3], &[0.0; 3]);
        assert_eq!(at(0.0).position, left.position);
        assert!((Vector3::from(at(0.0).velocity) - Vector3::from(left.velocity) * 0.8).norm() < 1e-12, "no step in the velocity");
        let brake = brake_time(0.8);
        let stopped = plan.carry_reference_moved(0.15 + 0.5 * 0.8 * brake, &[0.0; 3], &[0.0; 3]).position;
        let end = at(brake + 0.5);
        assert!((end.position[2] - (stopped[2] - 0.03)).abs() < 1e-12 && (end.position[1] - stopped[1]).abs() < 1e-12, "{:?} {stopped:?}", end.position);
        let held = at(5.0);
        assert!((Vector3::from(held.position) - Vector3::from(end.position)).norm() < 1e-12, "held there");
        assert!(Vector3::from(held.velocity).norm() < 1e-12 && Vector3::from(end.velocity).norm() < 1e-9);
        // The rates are the derivatives of the reference, through the brake and down.
        for t in [0.05, 0.2, 0.4] {
            let e = 1e-6;
            let (before, now, after) = (at(t - e), at(t), at(t + e));
            for k in 0..3 {
                assert!(((after.position[k] - before.position[k]) / (2.0 * e) - now.velocity[k]).abs() < 1e-6, "{t} {k}");
            }
        }
    }

    #[test]
    fn a_straight_line_runs_from_start_to_goal_at_rest_at_both_ends() {
        let start = se3::transform(&Matrix3::identity(), &Vector3::new(0.1, 0.2, 0.3));
        let goal = se3::transform(&Matrix3::identity(), &Vector3::new(0.1, 0.2, 0.5));
        let at = |t| straight_line_target(&start, &goal, t, 2.0);
        assert_eq!(se3::translation(&at(0.0).pose), Vector3::new(0.1, 0.2, 0.3));
        assert_eq!(se3::translation(&at(2.0).pose), Vector3::new(0.1, 0.2, 0.5));
        assert_eq!(at(0.0).twist, Vector6::zeros());
        // Mid-way the quintic's speed peaks at 1.875 Δ/T.
        assert!((at(1.0).twist[5] - 1.875 * 0.2 / 2.0).abs() < 1e-12);
        assert!(at(1.0).push_direction.is_none());
    }

    /// During the carry, the target follows the parcel reference offset to the face, keeps
    /// the lift-off rotation, leaves x to the force loop and pushes along the arm's direction.
    #[test]
    fn the_carry_target_follows_the_parcel_and_leaves_x_to_the_force() {
        let plan = Plan::new(Params::default(), crate::model::IIWA14_URDF).unwrap();
        let pose = plan.fingertip_target(0, plan.params.trajectory.pick, 0.0, plan.tool_aim[0]);
        let mut segment = ArmSegment::default();
        segment.enter(&plan, 0, Phase::Carry, &pose, plan.params.trajectory.pick[2], &[0.0; 3]);
        assert!(segment.carry_offset.norm() < 1e-12, "entered at the nominal grasp: {:?}", segment.carry_offset);
        let reference = ParcelReference { position: [0.05, 0.0, 0.3], velocity: [0.0, 0.4, 0.1], acceleration: [0.0; 3] };
        let contact = Contact { push: 70.0, direction: Vector3::x(), measured: 65.0, spin_moment: 0.0, wrist_turn: 0.0, grasp_tilt: 0.0, grasp_turn: 0.0 };
        let at = |phase| PhaseTime { phase, since: 1.0, duration: 2.0 };
        let t = arm_target(&plan, 0, &segment, at(Phase::Carry), &reference, &contact, &pose).unwrap();
        let p = se3::translation(&t.pose);
        assert_eq!(p.x, pose[(0, 3)], "x is force-controlled: the target is where the tip is");
        assert!((p.y - 0.0).abs() < 1e-12 && (p.z - 0.3).abs() < 1e-12, "{p:?}");
        assert_eq!(se3::rotation(&t.pose), segment.carry_rotation);
        assert_eq!((t.force, t.measured_force, t.push_direction), (70.0, 65.0, Some(Vector3::x())));
        assert!(arm_target(&plan, 0, &segment, at(Phase::PreGrasp), &reference, &contact, &pose).is_none());
        // A grasp line tilted by β about y lowers arm 1's fingertip (at −x) by its distance from
        // the parcel's centre times β.
        let tilted = Contact { grasp_tilt: -0.02, ..contact };
        let t = arm_target(&plan, 0, &segment, at(Phase::Carry), &reference, &tilted, &pose).unwrap();
        let half = 0.5 * plan.params.parcel_size[0] + plan.params.fingertip_radius;
        assert!((se3::translation(&t.pose).z - (0.3 - 0.02 * half)).abs() < 1e-12, "{}", se3::translation(&t.pose).z);
        // Turned by γ about the vertical, arm 1's fingertip (at −x) moves by −γ times that
        // distance in y.
        let turned = Contact { grasp_turn: 0.03, ..contact };
        let t = arm_target(&plan, 0, &segment, at(Phase::Carry), &reference, &turned, &pose).unwrap();
        assert!((se3::translation(&t.pose).y + 0.03 * half).abs() < 1e-12, "{}", se3::translation(&t.pose).y);
    }

    /// The release starts where the carry's target ended, lowers the parcel by the gap the
    /// sensor measured plus the margin over its first half, and turns the orientation target
    /// from the carry's to the tool's own by its end.
    #[test]
    fn the_release_continues_the_carry_lowers_the_parcel_and_fades_the_deflection() {
        let plan = Plan::new(Params::default(), crate::model::IIWA14_URDF).unwrap();
        let place = plan.params.trajectory.place;
        let nominal = plan.fingertip_target(0, place, 0.0, plan.tool_aim[0]);
        // The tool deflected by 0.1 rad about its own axis, the parcel 3 mm above its rest.
        let deflected = se3::transform(&(se3::rotation(&nominal) * se3::exp_so3(&Vector3::new(0.0, 0.0, 0.1))), &se3::translation(&nominal));
        let mut segment = ArmSegment { carry_rotation: se3::rotation(&nominal), ..ArmSegment::default() };
        segment.enter(&plan, 0, Phase::Release, &deflected, place[2] + 0.003, &[0.0; 3]);
        assert!((segment.set_down - (0.003 + SET_DOWN_MARGIN)).abs() < 1e-12, "{}", segment.set_down);
        assert_eq!(set_down_depth(0.1, 0.2), SET_DOWN_MARGIN, "a parcel below its believed rest is not lifted");
        let reference = ParcelReference { position: place, ..Default::default() };
        let contact = Contact::default();
        let duration = 0.4;
        let at = |since| arm_target(&plan, 0, &segment, PhaseTime { phase: Phase::Release, since, duration }, &reference, &contact, &deflected).unwrap();
        let carry_end = se3::translation(&nominal);
        let start = at(0.0);
        assert!((se3::translation(&start.pose) - Vector3::new(deflected[(0, 3)], carry_end.y, carry_end.z)).norm() < 1e-12);
        assert!((se3::rotation(&start.pose) - segment.carry_rotation).norm() < 1e-12, "the carry's orientation at first");
        let half = at(0.5 * duration);
        assert!((se3::translation(&half.pose).z - (carry_end.z - segment.set_down)).abs() < 1e-12);
        let end = at(duration);
        assert!((se3::rotation(&end.pose) - se3::rotation(&deflected)).norm() < 1e-12, "the tool's own orientation at the end");
    }
}
