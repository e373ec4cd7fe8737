//! What success means. The cell's criterion: the parcel arrives where it was asked, the way up
//! it was picked, resting, never dropped or slipped on the way, and no joint faster than its
//! datasheet. The thesis's criterion: no failure during the episode and the parcel within 50 mm
//! (`failure.place_tolerance`) of the place position, whatever its orientation; kept so that
//! tables 4.3–4.6 can still be compared with the thesis.
//!
//! Both verdicts are judged on the plant's truth from one episode record; `--criterion`
//! chooses which one is the summary's `success` and `failure`.

use std::fmt;

use plant_api::Sensors;
use serde::{Deserialize, Serialize};

use crate::limits::VelocityStop;

/// Which verdict is an episode's `success`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// The parcel cell's: within 10 mm in x and y, resting, tilt and yaw within 5°, inside the
    /// datasheet velocities.
    #[default]
    Cell,
    /// The thesis's: within `failure.place_tolerance` (50 mm) of the place position.
    Thesis,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::Cell => "cell",
            Criterion::Thesis => "thesis",
        }
    }
}

/// The bounds of [`Criterion::Cell`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellBounds {
    /// Largest final distance from the place position in the floor plane (m).
    pub xy_m: f64,
    /// Largest angle of the picked-up axis from vertical (deg).
    pub tilt_deg: f64,
    /// Largest turn about the vertical from the picked yaw (deg).
    pub yaw_deg: f64,
    /// Largest difference of the centre's height from its height resting at the pick (m): a
    /// parcel on the same face on the floor is at the same height.
    pub rest_height_m: f64,
    /// Largest speed of the parcel at the end (m/s): it has settled.
    pub rest_speed_m_s: f64,
}

impl CellBounds {
    /// A conveyor guide rail's width is 50 mm; a parcel must land well inside it.
    pub const DEFAULT: CellBounds = CellBounds { xy_m: 0.010, tilt_deg: 5.0, yaw_deg: 5.0, rest_height_m: 0.005, rest_speed_m_s: 0.01 };
}

/// Where and how the parcel ended, against where it was asked to go and how it was picked.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Final position minus the place position, x, y, z (m).
    pub error_m: [f64; 3],
    /// The error's length in the floor plane (m).
    pub error_xy_m: f64,
    /// Final height of the centre minus its height at the pick (m).
    pub height_change_m: f64,
    /// Speed of the box centre at the end (m/s).
    pub final_speed_m_s: f64,
    /// Angle between vertical and the parcel axis that was vertical at the pick (deg).
    pub tilt_deg: f64,
    /// Turn about the vertical since the pick, in (−180°, 180°] (deg).
    pub yaw_error_deg: f64,
}

impl Placement {
    /// The placement of a parcel that was at `pick` when the episode began and at `end` when it
    /// ended, asked to go to `place`.
    pub fn measure(pick: &Sensors, end: &Sensors, place: &[f64; 3]) -> Placement {
        let e = [0, 1, 2].map(|k| end.parcel_position[k] - place[k]);
        let v = &end.parcel_twist[3..];
        let turn = quat_mul(&end.parcel_quat, &quat_conj(&pick.parcel_quat));
        let (tilt, yaw) = tilt_and_yaw(&turn);
        Placement {
            error_m: e,
            error_xy_m: e[0].hypot(e[1]),
            height_change_m: end.parcel_position[2] - pick.parcel_position[2],
            final_speed_m_s: (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
            tilt_deg: tilt.to_degrees(),
            yaw_error_deg: yaw.to_degrees(),
        }
    }
}

/// The tilt (angle of the turned vertical from vertical) and the yaw (twist about the vertical,
/// from the swing–twist split) of the world-frame rotation `q = [w, x, y, z]` (rad).
fn tilt_and_yaw(q: &[f64; 4]) -> (f64, f64) {
    let [w, x, y, z] = *q;
    // The third row of R(q) times e_z: R_zz = 1 − 2(x² + y²).
    let up_z = (1.0 - 2.0 * (x * x + y * y)).clamp(-1.0, 1.0);
    let mut yaw = 2.0 * z.atan2(w);
    if yaw > std::f64::consts::PI {
        yaw -= std::f64::consts::TAU;
    } else if yaw <= -std::f64::consts::PI {
        yaw += std::f64::consts::TAU;
    }
    (up_z.acos(), yaw)
}

fn quat_mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = *a;
    let [bw, bx, by, bz] = *b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

fn quat_conj(q: &[f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// A check an episode failed, with its measured value against its bound in words.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failed {
    pub check: String,
    pub detail: String,
}

/// One criterion's judgement of an episode: every check it failed, in the order checked.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub success: bool,
    pub failed: Vec<Failed>,
}

impl Verdict {
    fn of(failed: Vec<Failed>) -> Verdict {
        Verdict { success: failed.is_empty(), failed }
    }

    /// The first failed check's name: the episode's failure mode.
    pub fn failure(&self) -> Option<&str> {
        self.failed.first().map(|f| f.check.as_str())
    }

    /// The first failed check's measured value against its bound.
    pub fn detail(&self) -> Option<&str> {
        self.failed.first().map(|f| f.detail.as_str())
    }

    /// Whether `check` is among the failed checks.
    pub fn failed(&self, check: &str) -> bool {
        self.failed.iter().any(|f| f.check == check)
    }
}

fn failed(check: &str, detail: impl fmt::Display) -> Failed {
    Failed { check: check.into(), detail: detail.to_string() }
}

/// Both criteria's verdicts on one episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Verdicts {
    pub cell: Verdict,
    pub thesis: Verdict,
}

impl Verdicts {
    /// Both criteria failed by one check: the episode did not run (`unreachable`, …).
    pub fn both_failed(check: &str, detail: &str) -> Verdicts {
        let v = Verdict::of(vec![failed(check, detail)]);
        Verdicts { cell: v.clone(), thesis: v }
    }

    pub fn get(&self, c: Criterion) -> &Verdict {
        match c {
            Criterion::Cell => &self.cell,
            Criterion::Thesis => &self.thesis,
        }
    }
}

/// What happened during the episode, before the placement is judged.
pub struct Course<'a> {
    /// The failure that ended the episode or that the controller reported (`dropped`,
    /// `slipped`, `velocity_limit` under enforced limits, `incomplete`, …) with its detail.
    pub failure: Option<(&'a str, String)>,
    /// The first joint faster than its datasheet, also when the limits were only reported.
    pub first_overspeed: Option<&'a VelocityStop>,
    /// Final distance from the place position (m), the thesis's measure.
    pub final_error_m: f64,
    /// The thesis's tolerance on it (m).
    pub place_tolerance_m: f64,
}

/// Judge an episode under both criteria. A failure during the episode is the only failed check
/// of both (where the parcel then lies says nothing); a joint over its datasheet velocity under
/// reported limits fails the cell's criterion and the placement is judged beside it.
pub fn judge(course: &Course, placement: &Placement, bounds: &CellBounds) -> Verdicts {
    if let Some((name, detail)) = &course.failure {
        return Verdicts::both_failed(name, detail);
    }
    let mut thesis = Vec::new();
    if course.final_error_m > course.place_tolerance_m {
        thesis.push(failed("missed_target", format!("{:.1} mm from the place > {:.0} mm", 1e3 * course.final_error_m, 1e3 * course.place_tolerance_m)));
    }
    Verdicts { cell: Verdict::of(cell_failures(course.first_overspeed, placement, bounds)), thesis: Verdict::of(thesis) }
}

fn cell_failures(overspeed: Option<&VelocityStop>, p: &Placement, b: &CellBounds) -> Vec<Failed> {
    let mut out = Vec::new();
    if let Some(v) = overspeed {
        out.push(failed("velocity_limit", describe_overspeed(v)));
    }
    if p.tilt_deg > b.tilt_deg {
        out.push(failed("tilted", format!("tilt {:.1}° > {}°", p.tilt_deg, b.tilt_deg)));
    }
    if p.yaw_error_deg.abs() > b.yaw_deg {
        out.push(failed("turned", format!("yaw {:+.1}° beyond ±{}°", p.yaw_error_deg, b.yaw_deg)));
    }
    if p.error_xy_m > b.xy_m {
        out.push(failed(
            "missed_target",
            format!("x {:+.1} mm, y {:+.1} mm: {:.1} mm > {:.0} mm", 1e3 * p.error_m[0], 1e3 * p.error_m[1], 1e3 * p.error_xy_m, 1e3 * b.xy_m),
        ));
    }
    if p.height_change_m.abs() > b.rest_height_m || p.final_speed_m_s > b.rest_speed_m_s {
        out.push(failed(
            "not_resting",
            format!(
                "height {:+.1} mm from the pick's (±{:.0} mm), speed {:.3} m/s (≤ {} m/s)",
                1e3 * p.height_change_m,
                1e3 * b.rest_height_m,
                p.final_speed_m_s,
                b.rest_speed_m_s
            ),
        ));
    }
    out
}

/// A joint over its datasheet velocity, in words.
pub fn describe_overspeed(v: &VelocityStop) -> String {
    let during = if v.phase.is_empty() { String::new() } else { format!(" ({})", v.phase) };
    format!("arm {} {} at {:.4} > {:.4} rad/s, t = {:.3} s{during}", v.arm, v.joint, v.velocity_rad_s, v.limit_rad_s, v.time_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn about(axis: [f64; 3], deg: f64) -> [f64; 4] {
        let h = deg.to_radians() / 2.0;
        [h.cos(), axis[0] * h.sin(), axis[1] * h.sin(), axis[2] * h.sin()]
    }

    fn resting(position: [f64; 3], quat: [f64; 4]) -> Sensors {
        Sensors { parcel_position: position, parcel_quat: quat, ..Sensors::default() }
    }

    const PLACE: [f64; 3] = [0.0, 0.4, 0.1];

    fn course() -> Course<'static> {
        Course { failure: None, first_overspeed: None, final_error_m: 0.0, place_tolerance_m: 0.05 }
    }

    #[test]
    fn tilt_and_yaw_separate_a_turn_on_the_floor_from_a_fall_on_the_side() {
        let yawed = about([0.0, 0.0, 1.0], 30.0);
        let (tilt, yaw) = tilt_and_yaw(&yawed);
        assert!(tilt.abs() < 1e-12 && (yaw.to_degrees() - 30.0).abs() < 1e-9, "{tilt} {yaw}");
        let side = quat_mul(&about([1.0, 0.0, 0.0], 84.0), &yawed);
        let (tilt, _) = tilt_and_yaw(&side);
        assert!((tilt.to_degrees() - 84.0).abs() < 1e-9, "{}", tilt.to_degrees());
        let (_, yaw) = tilt_and_yaw(&about([0.0, 0.0, 1.0], -179.0));
        assert!((yaw.to_degrees() + 179.0).abs() < 1e-9);
        // −q is the same turn.
        let (_, yaw) = tilt_and_yaw(&about([0.0, 0.0, 1.0], 10.0).map(|c| -c));
        assert!((yaw.to_degrees() - 10.0).abs() < 1e-9, "{}", yaw.to_degrees());
    }

    #[test]
    fn the_placement_is_relative_to_the_pick() {
        let start = about([0.0, 0.0, 1.0], 8.0);
        let pick = resting([0.0, -0.4, 0.1], start);
        let end = resting([0.012, 0.395, 0.1003], quat_mul(&about([0.0, 0.0, 1.0], 3.0), &start));
        let p = Placement::measure(&pick, &end, &PLACE);
        assert!((p.error_m[0] - 0.012).abs() < 1e-12 && (p.error_m[1] + 0.005).abs() < 1e-12);
        assert!((p.error_xy_m - 0.013).abs() < 1e-12);
        assert!((p.height_change_m - 0.0003).abs() < 1e-12);
        assert!((p.yaw_error_deg - 3.0).abs() < 1e-9 && p.tilt_deg < 1e-9, "{p:?}");
    }

    #[test]
    fn fifteen_mm_off_misses_the_cell_and_passes_the_thesis() {
        let pick = resting([0.0, -0.4, 0.1], [1.0, 0.0, 0.0, 0.0]);
        let end = resting([0.015, 0.4, 0.1], [1.0, 0.0, 0.0, 0.0]);
        let p = Placement::measure(&pick, &end, &PLACE);
        let v = judge(&Course { final_error_m: 0.015, ..course() }, &p, &CellBounds::DEFAULT);
        assert_eq!(v.cell.failure(), Some("missed_target"));
        assert!(v.cell.detail().unwrap().contains("15.0 mm > 10 mm"), "{:?}", v.cell);
        assert_eq!(v.thesis, Verdict { success: true, failed: vec![] });
        let v = judge(&Course { final_error_m: 0.051, ..course() }, &p, &CellBounds::DEFAULT);
        assert_eq!(v.thesis.failure(), Some("missed_target"));
    }

    #[test]
    fn each_cell_check_is_its_own_failure() {
        let pick = resting([0.0, -0.4, 0.1], [1.0, 0.0, 0.0, 0.0]);
        let check = |end: Sensors| {
            let v = judge(&course(), &Placement::measure(&pick, &end, &PLACE), &CellBounds::DEFAULT).cell;
            v.failed.iter().map(|f| f.check.clone()).collect::<Vec<_>>()
        };
        assert!(check(resting(PLACE, [1.0, 0.0, 0.0, 0.0])).is_empty());
        assert_eq!(check(resting(PLACE, about([0.0, 1.0, 0.0], 6.0))), ["tilted"]);
        assert_eq!(check(resting(PLACE, about([0.0, 0.0, 1.0], -6.0))), ["turned"]);
        assert_eq!(check(resting([0.0, 0.4, 0.11], [1.0, 0.0, 0.0, 0.0])), ["not_resting"]);
        let mut sliding = resting(PLACE, [1.0, 0.0, 0.0, 0.0]);
        sliding.parcel_twist[4] = 0.05;
        assert_eq!(check(sliding), ["not_resting"]);
        // On its side, off the place and higher: every failed check is listed.
        assert_eq!(check(resting([0.02, 0.4, 0.15], about([1.0, 0.0, 0.0], 90.0))), ["tilted", "missed_target", "not_resting"]);
    }

    #[test]
    fn failures_during_the_episode_and_overspeed_come_first() {
        let p = Placement::default();
        let dropped = Course { failure: Some(("dropped", "0.09 m below".into())), ..course() };
        let v = judge(&dropped, &p, &CellBounds::DEFAULT);
        assert_eq!((v.cell.failure(), v.thesis.failure()), (Some("dropped"), Some("dropped")));
        assert_eq!(v.cell.failed.len(), 1);
        let stop = VelocityStop { arm: 2, joint: "A1".into(), velocity_rad_s: 1.4848, limit_rad_s: 1.4835, time_s: 5.29, phase: "carry".into() };
        let v = judge(&Course { first_overspeed: Some(&stop), ..course() }, &p, &CellBounds::DEFAULT);
        assert_eq!(v.cell.failure(), Some("velocity_limit"));
        assert_eq!(v.cell.detail(), Some("arm 2 A1 at 1.4848 > 1.4835 rad/s, t = 5.290 s (carry)"));
        assert!(v.thesis.success, "the thesis's criterion ignores reported limits");
    }
}
