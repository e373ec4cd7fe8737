//! The episode's phases and its failure detection.
//!
//! ```text
//! PreGrasp ─► Approach ─► Squeeze ─► Carry ─► Release ─► Retreat ─► Done
//!  joint       task space   force     trajectory  force      task space
//!  space       A = 0  ▲     ramps up  (ch. 3)     ramps down A = 0
//!                     └── Regrasp ◄──────┘ the parcel turned at lift-off: set it down,
//!                         let go, and grasp it again shifted toward its centre of mass
//! ```
//! Any phase can end in `Failed` with a [`Failure`] reason; the controller then holds the arms
//! with gravity compensation and damping.

use serde::{Deserialize, Serialize};

/// Durations and distances of the episode's schedule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Schedule {
    /// Joint-space move from the start configuration to the pre-grasp pose (s).
    pub pregrasp_duration: f64,
    /// Task-space move from the pre-grasp pose to just short of contact (s).
    pub approach_duration: f64,
    /// Squeeze on the floor before lifting (s); the force ramps up over its first half.
    /// The thesis pushes for 1 s before it lifts.
    pub squeeze_duration: f64,
    /// Force ramp-down after placing (s).
    pub release_duration: f64,
    /// Task-space move away from the placed parcel (s).
    pub retreat_duration: f64,
    /// Distance of the pre-grasp (and retreat) fingertip surface from the parcel face (m).
    pub clearance: f64,
    /// Gap between fingertip surface and parcel face at the end of the approach (m).
    pub contact_gap: f64,
    /// Time the retreat again where the release left the tools, and lengthen it if the
    /// planned duration would take a joint past its bound from there.
    pub retime_retreat: bool,
    /// Peak speed at which the release lowers the parcel onto the floor (m/s), lengthening the
    /// release where it must; the carry then ends with a turned parcel's low corner above the
    /// floor. 0: the carry ends at the place and the release keeps its planned duration.
    pub set_down_speed: f64,
    /// End the carry higher by how far the parcel hangs below its reference (a heavy parcel
    /// lags the lift by up to 2 cm), so that it too reaches the floor only in the set-down.
    pub set_down_sag: bool,
    /// Set down a level parcel too: the carry ends with every parcel's low corner above the
    /// floor. Without it a parcel whose corner drop and sag stay within
    /// `grip::SET_DOWN_TILT_TOLERANCE` is carried onto the floor, meets it on the path's last
    /// slope wherever its sag puts it, and lands short of the place along the carry.
    pub set_down_level: bool,
    /// End the carry off the place by the move a turned parcel makes as the release lets it tip
    /// flat about its low corner, so that it settles on the place (`grip::settling_shift`).
    pub set_down_settle: bool,
    /// Time constant with which that aim follows the parcel's turn (s): slow against a pitch
    /// swinging at 2 Hz in the carry, which the push loop would otherwise chase.
    pub set_down_settle_time: f64,
    /// How many times a parcel that turns at lift-off is set down and grasped again, shifted
    /// across the grasp axis toward the side it turned down to (0: never).
    pub max_regrasps: u32,
    /// The turn about the grasp axis since lift-off that starts a regrasp (rad): the torsional
    /// friction does not hold the centre of mass's moment.
    pub regrasp_turn: f64,
    /// A turn starts a regrasp only until the carry has lifted the parcel this much since lift-off
    /// (m), not again on its way down onto the place.
    pub regrasp_window: f64,
    /// How far across the grasp axis the centre of mass may lie from the parcel's centre, as a
    /// fraction of that side (the belief the regrasps bisect: the first shift is half of it).
    pub com_range: f64,
    /// With regrasps, the carry starts by lifting the parcel this much (m) over `probe_duration`
    /// (s) and holding it there for `probe_hold` (s): slowly enough that a parcel the fingertips
    /// cannot hold pivots on its low edge, which stays on the floor, instead of spinning the
    /// tools, and shows its turn to the camera before the path starts.
    pub probe_height: f64,
    pub probe_duration: f64,
    pub probe_hold: f64,
}

impl Default for Schedule {
    fn default() -> Self {
        Self {
            // A quintic's peak speed is 1.875 Δq/T. With the bases at ±0.78 m A4 travels about
            // 1.7 rad from upright: 2 s reached 1.60 rad/s against the datasheet's 1.31, 2.6 s
            // keeps it under.
            pregrasp_duration: 2.6,
            approach_duration: 0.8,
            squeeze_duration: 1.0,
            release_duration: 0.4,
            retreat_duration: 0.6,
            // At 0.06 m the joint-space move from upright swept both fingertips over the parcel's
            // top edge with the bases at ±0.78 m (A6 and A7 then spun at 4.7 rad/s).
            clearance: 0.10,
            contact_gap: 0.003,
            retime_retreat: true,
            set_down_speed: 0.1,
            set_down_sag: true,
            // `thesis-limits-report` 653 (seed 1): 2.9 mm from its place without it, 0.8 mm
            // with it; docs/campaign.md, fix "set-down-level".
            set_down_level: true,
            // All 2000 `warehouse` episodes at seed 1: 103 failures off, 86 on (missed targets 47
            // to 32); docs/campaign.md, fix "set-down-settle".
            set_down_settle: true,
            // `warehouse` 0..400 at seed 1: 0.1 s (the raise's) 16 failures, 0.5 s 12 (35, 101,
            // 197 and 362 saved, none lost); `thesis` 810 no longer past A4's limit.
            set_down_settle_time: 0.5,
            // All 2000 `warehouse` episodes at seed 1: 2 regrasps 316 failures, 3 286.
            max_regrasps: 3,
            // Four times the nominal camera's 1° noise. All 2000 `warehouse` episodes at seed 1:
            // 6° 414 failures, 5° 351, 4° 337, 3° 348 (regrasps of parcels the spin loop holds).
            regrasp_turn: 4f64.to_radians(),
            regrasp_window: 0.05,
            com_range: 0.25,
            // 5° on the widest warehouse side (0.45 m) before its low edge leaves the floor. The
            // first 200 `warehouse` episodes: 76 failures with a 0.5 s lift and 0.15 s hold, 69
            // with 0.3 s hold, 67 with 0.8 s and 0.3 s.
            probe_height: 0.02,
            probe_duration: 0.8,
            probe_hold: 0.3,
        }
    }
}

/// Bounds that end an episode as failed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FailureBounds {
    /// Largest allowed slip of the parcel relative to the fingertips (m, y–z plane).
    pub max_slip: f64,
    /// The parcel counts as dropped when it is this far below its reference (m).
    pub drop_distance: f64,
    /// At the end, the parcel must be this close to the place position (m).
    pub place_tolerance: f64,
}

impl Default for FailureBounds {
    fn default() -> Self {
        Self { max_slip: 0.03, drop_distance: 0.08, place_tolerance: 0.05 }
    }
}

/// The phase of the episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Phase {
    #[default]
    PreGrasp = 0,
    Approach = 1,
    Squeeze = 2,
    Carry = 3,
    Release = 4,
    Retreat = 5,
    Done = 6,
    Failed = 7,
    /// Out of the carry's start back to the floor: the parcel lowered, the squeeze let go; the
    /// approach to a shifted grasp follows.
    Regrasp = 8,
}

impl Phase {
    /// All phases, in order of their codes.
    pub const ALL: [Phase; 9] = [
        Phase::PreGrasp,
        Phase::Approach,
        Phase::Squeeze,
        Phase::Carry,
        Phase::Release,
        Phase::Retreat,
        Phase::Done,
        Phase::Failed,
        Phase::Regrasp,
    ];

    /// The phase's numeric code (an FMU output).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            Phase::PreGrasp => "pre_grasp",
            Phase::Approach => "approach",
            Phase::Squeeze => "squeeze",
            Phase::Carry => "carry",
            Phase::Release => "release",
            Phase::Retreat => "retreat",
            Phase::Done => "done",
            Phase::Failed => "failed",
            Phase::Regrasp => "regrasp",
        }
    }
}

/// Why an episode failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Failure {
    /// The parcel fell below its reference by more than the drop distance.
    Dropped = 1,
    /// The parcel slipped between the fingertips by more than the bound.
    Slipped = 2,
    /// The parcel ended too far from the place position.
    MissedTarget = 3,
    /// An input, a model quantity or a torque was not finite, or the arm was singular.
    Unstable = 4,
}

impl Failure {
    /// All failures, in order of their codes (1, 2, …).
    pub const ALL: [Failure; 4] = [Failure::Dropped, Failure::Slipped, Failure::MissedTarget, Failure::Unstable];

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            Failure::Dropped => "dropped",
            Failure::Slipped => "slipped",
            Failure::MissedTarget => "missed_target",
            Failure::Unstable => "unstable",
        }
    }
}

/// Start times of each phase, from the schedule and the carry duration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timeline {
    /// `starts[k]` is the start of phase `Phase::ALL[k]`, for PreGrasp … Done.
    pub starts: [f64; 7],
    /// Start and end of the last regrasp (s; empty without one): the phases from the approach
    /// on run again after it.
    pub regrasp: [f64; 2],
}

impl Timeline {
    pub fn new(s: &Schedule, carry_duration: f64) -> Self {
        Self::from_durations(&Self::requested_durations(s, carry_duration))
    }

    /// The durations of PreGrasp … Retreat the schedule and the carry's duration ask for (s).
    pub fn requested_durations(s: &Schedule, carry_duration: f64) -> [f64; 6] {
        [s.pregrasp_duration, s.approach_duration, s.squeeze_duration, carry_duration, s.release_duration, s.retreat_duration]
    }

    /// The phases PreGrasp … Retreat, one after the other, with these durations (s).
    pub fn from_durations(durations: &[f64; 6]) -> Self {
        let mut starts = [0.0; 7];
        for k in 0..6 {
            starts[k + 1] = starts[k] + durations[k];
        }
        Self { starts, regrasp: [0.0; 2] }
    }

    /// The scheduled phase at time `t` and the time since it began.
    pub fn phase_at(&self, t: f64) -> (Phase, f64) {
        if (self.regrasp[0]..self.regrasp[1]).contains(&t) {
            return (Phase::Regrasp, t - self.regrasp[0]);
        }
        let k = (0..7).rev().find(|&k| t >= self.starts[k]).unwrap_or(0);
        (Phase::ALL[k], t - self.starts[k])
    }

    /// Start time of `phase` (Done for `Failed`).
    pub fn start(&self, phase: Phase) -> f64 {
        match phase {
            Phase::Regrasp => self.regrasp[0],
            _ => self.starts[(phase.code() as usize).min(6)],
        }
    }

    /// A regrasp of `duration` from time `t` (s), then the approach and the phases after it
    /// again with the durations of `planned`.
    pub fn regrasp_from(&mut self, t: f64, duration: f64, planned: &Timeline) {
        self.regrasp = [t, t + duration];
        let approach = Phase::Approach.code() as usize;
        self.starts[approach] = t + duration;
        for k in approach..6 {
            self.starts[k + 1] = self.starts[k] + planned.starts[k + 1] - planned.starts[k];
        }
    }

    /// Make `phase` (PreGrasp … Retreat) last at least `duration` (s), the phases after it later.
    pub fn lengthen(&mut self, phase: Phase, duration: f64) {
        let k = phase.code() as usize;
        let extra = (duration - self.duration(phase)).max(0.0);
        for start in &mut self.starts[k + 1..] {
            *start += extra;
        }
    }

    /// Duration of `phase` (0 for Done and Failed).
    pub fn duration(&self, phase: Phase) -> f64 {
        let k = phase.code() as usize;
        match phase {
            Phase::Regrasp => self.regrasp[1] - self.regrasp[0],
            _ if k >= 6 => 0.0,
            _ => self.starts[k + 1] - self.starts[k],
        }
    }

    /// The durations of PreGrasp … Retreat (s).
    pub fn durations(&self) -> [f64; 6] {
        std::array::from_fn(|k| self.starts[k + 1] - self.starts[k])
    }

    /// Start of the release plus its duration: when the fingertips let go (s).
    pub fn released(&self) -> f64 {
        self.starts[Phase::Retreat.code() as usize]
    }
}

/// The supervisor's state: the phase, the failure if any, and whether the first step has run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SupervisorState {
    pub phase: Phase,
    pub failure: Option<Failure>,
    pub started: bool,
}

impl SupervisorState {
    /// End the episode with `why`, unless it already failed.
    pub fn fail(&mut self, why: Failure) {
        if self.failure.is_none() {
            self.failure = Some(why);
            self.phase = Phase::Failed;
        }
    }

    /// The phase the schedule has moved on to, if it has and nothing failed.
    pub fn phase_change(&self, scheduled: Phase) -> Option<Phase> {
        (self.failure.is_none() && scheduled != self.phase).then_some(scheduled)
    }
}

/// During the carry: the parcel dropped (more than the drop distance below its reference
/// height `reference_z`) or slipped (by more than the bound) between the fingertips.
pub fn carry_failure(bounds: &FailureBounds, parcel_z: f64, reference_z: f64, slip: f64) -> Option<Failure> {
    if parcel_z < reference_z - bounds.drop_distance {
        Some(Failure::Dropped)
    } else if slip > bounds.max_slip {
        Some(Failure::Slipped)
    } else {
        None
    }
}

/// The regrasps so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegraspState {
    pub count: u32,
    /// The grasp's shift across the grasp axis from the face's centre (m).
    pub shift: f64,
    /// The carry's time when the last regrasp left it (s) and its clock's rate then: where and
    /// how fast the regrasp runs it back from.
    pub carry_time: f64,
    pub carry_rate: f64,
    /// Where the last regrasp's set-down left the parcel from the pick (m, horizontal): the
    /// carry's path starts there.
    pub moved: [f64; 3],
    /// How far the last regrasp lowers the parcel (m), and over how long (s).
    pub depth: f64,
    pub lower_time: f64,
    /// The highest the carry's reference has lifted the parcel since this lift-off (m): the
    /// carry's descent onto the place comes back below the regrasp window.
    pub peak_lift: f64,
}

impl Schedule {
    /// How long a set-down of `depth` (m) takes at `set_down_speed`, a quintic peaking at
    /// 1.875 `depth` / T (s; 0 with the speed off).
    pub fn set_down_time(&self, depth: f64) -> f64 {
        if self.set_down_speed > 0.0 { 1.875 * depth / self.set_down_speed } else { 0.0 }
    }

    /// The most the regrasps can add to an episode (s): each runs the carry back from its first
    /// few centimetres, lets go, and approaches and squeezes again.
    pub fn regrasp_allowance(&self) -> f64 {
        f64::from(self.max_regrasps) * (1.0 + 2.0 * self.release_duration + self.approach_duration + self.squeeze_duration)
    }
}

impl RegraspState {
    /// How long the regrasp takes (s): the carry braked and the parcel lowered, then as long
    /// again for the squeeze to let go.
    pub fn duration(&self) -> f64 {
        2.0 * (super::reference::brake_time(self.carry_rate) + self.lower_time)
    }
}

/// The shift of the next grasp across the grasp axis (m), if a parcel that turned by `turn`
/// (rad) about the grasp axis since lift-off, lifted at most `regrasps.peak_lift` (m) so far, is
/// to be grasped again:
/// its centre of mass lies on the side it turned down to (a positive turn lifts the +across side).
/// Bisection over the believed range `±com_range · side` (`side` the parcel's side across the
/// axis, m): each regrasp moves the grasp by half the last step.
pub fn regrasp_shift(s: &Schedule, regrasps: &RegraspState, turn: f64, side: f64) -> Option<f64> {
    let step = s.com_range * side / 2f64.powi(regrasps.count as i32 + 1);
    (regrasps.count < s.max_regrasps && regrasps.peak_lift < s.regrasp_window && turn.abs() > s.regrasp_turn).then(|| regrasps.shift - turn.signum() * step)
}

/// At the end: the parcel further than the place tolerance from the place position.
pub fn place_failure(bounds: &FailureBounds, parcel: &[f64; 3], place: &[f64; 3]) -> Option<Failure> {
    let miss = ((parcel[0] - place[0]).powi(2) + (parcel[1] - place[1]).powi(2) + (parcel[2] - place[2]).powi(2)).sqrt();
    (miss > bounds.place_tolerance).then_some(Failure::MissedTarget)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lengthened_phase_delays_the_phases_after_it() {
        let mut t = Timeline::from_durations(&[2.0, 0.8, 1.0, 3.0, 0.4, 0.6]);
        t.lengthen(Phase::Retreat, 0.5);
        assert!((t.duration(Phase::Retreat) - 0.6).abs() < 1e-12, "never shortened");
        t.lengthen(Phase::Retreat, 0.75);
        assert!((t.duration(Phase::Retreat) - 0.75).abs() < 1e-12 && (t.start(Phase::Done) - 7.95).abs() < 1e-12, "{:?}", t.starts);
        assert!((t.start(Phase::Retreat) - 7.2).abs() < 1e-12);
    }

    #[test]
    fn a_regrasp_runs_the_phases_from_the_approach_again_after_it() {
        let planned = Timeline::from_durations(&[2.0, 0.8, 1.0, 3.0, 0.4, 0.6]);
        let mut t = planned;
        t.lengthen(Phase::Carry, 3.1);
        assert_eq!(t.phase_at(3.99).0, Phase::Carry);
        t.regrasp_from(4.0, 0.8, &planned);
        assert_eq!(t.phase_at(4.0), (Phase::Regrasp, 0.0));
        assert!((t.phase_at(4.5).1 - 0.5).abs() < 1e-12 && (t.duration(Phase::Regrasp) - 0.8).abs() < 1e-12 && t.start(Phase::Regrasp) == 4.0);
        assert_eq!(t.phase_at(4.8), (Phase::Approach, 0.0));
        assert_eq!(t.phase_at(5.7).0, Phase::Squeeze);
        assert!((t.start(Phase::Carry) - 6.6).abs() < 1e-12 && (t.duration(Phase::Carry) - 3.0).abs() < 1e-12, "the planned carry: {:?}", t.starts);
        assert!((t.start(Phase::Done) - 10.6).abs() < 1e-12);
    }

    #[test]
    fn timeline_orders_the_phases() {
        let tl = Timeline::new(&Schedule::default(), 2.0);
        assert_eq!(tl.phase_at(0.0), (Phase::PreGrasp, 0.0));
        let carry = tl.start(Phase::Carry);
        assert!((carry - 4.4).abs() < 1e-12);
        let (p, since) = tl.phase_at(carry + 0.5);
        assert_eq!(p, Phase::Carry);
        assert!((since - 0.5).abs() < 1e-12);
        assert_eq!(tl.phase_at(1e9).0, Phase::Done);
        assert!((tl.duration(Phase::Carry) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_first_failure_sticks_and_stops_the_schedule() {
        let mut s = SupervisorState::default();
        assert_eq!(s.phase_change(Phase::Approach), Some(Phase::Approach));
        assert_eq!(s.phase_change(Phase::PreGrasp), None);
        s.fail(Failure::Slipped);
        s.fail(Failure::Dropped);
        assert_eq!((s.phase, s.failure), (Phase::Failed, Some(Failure::Slipped)));
        assert_eq!(s.phase_change(Phase::Carry), None);
    }

    #[test]
    fn carry_and_place_checks_use_their_bounds() {
        let b = FailureBounds::default();
        assert_eq!(carry_failure(&b, 0.21, 0.3, 0.0), Some(Failure::Dropped));
        assert_eq!(carry_failure(&b, 0.23, 0.3, 0.031), Some(Failure::Slipped));
        assert_eq!(carry_failure(&b, 0.23, 0.3, 0.029), None);
        let place = [0.0, 0.4, 0.1];
        assert_eq!(place_failure(&b, &[0.03, 0.439, 0.1], &place), None);
        assert_eq!(place_failure(&b, &[0.03, 0.45, 0.1], &place), Some(Failure::MissedTarget));
    }

    #[test]
    fn regrasps_bisect_toward_the_side_the_parcel_turned_down_to() {
        let s = Schedule::default();
        let side = 0.4;
        let none = RegraspState { peak_lift: 0.01, ..RegraspState::default() };
        assert_eq!(regrasp_shift(&s, &none, 0.04, side), None, "a turn inside the camera's noise");
        let lifted = RegraspState { peak_lift: 0.05, ..none };
        assert_eq!(regrasp_shift(&s, &lifted, -0.2, side), None, "lifted past the window, even on the way down to the place");
        // Turned negative about the grasp axis: the centre of mass is on the +across side.
        let first = regrasp_shift(&s, &none, -0.2, side).unwrap();
        assert!((first - 0.05).abs() < 1e-12, "side/8: {first}");
        let once = RegraspState { count: 1, shift: first, ..none };
        let second = regrasp_shift(&s, &once, 0.2, side).unwrap();
        assert!((second - 0.025).abs() < 1e-12, "back by side/16: {second}");
        let twice = RegraspState { count: 2, shift: second, ..none };
        let third = regrasp_shift(&s, &twice, 0.2, side).unwrap();
        assert!((third - 0.0125).abs() < 1e-12, "back by side/32: {third}");
        let thrice = RegraspState { count: 3, shift: third, ..none };
        assert_eq!(regrasp_shift(&s, &thrice, 0.2, side), None, "at most max_regrasps");
        assert_eq!(regrasp_shift(&Schedule { max_regrasps: 0, ..s }, &none, -0.2, side), None);
    }

    #[test]
    fn phase_codes_match_their_order() {
        for (k, p) in Phase::ALL.iter().enumerate() {
            assert_eq!(p.code() as usize, k);
        }
    }
}
