//! The grip during the carry: the parcel's turn about the grasp axis and the moment that holds
//! it through torsional friction (the spin loop), and its slip between the fingertips and the
//! squeeze that stops it (the slip loop). Both extend the thesis's force closure (§3.2); the
//! laws are in [`force_closure`](super::force_closure), their state and bookkeeping here.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::force_closure::{ForceClosureParams, is_sliding, slip_internal_force, spin_holding_moment, torsional_internal_force};
use super::io::Inputs;

/// The grip's state from lift-off to release.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GripState {
    /// Parcel orientation at lift-off, `[w, x, y, z]`.
    pub reference: [f64; 4],
    /// Parcel (y, z) relative to the fingertips' midpoint at lift-off (m).
    pub lift_offset: [f64; 2],
    /// The last step's turn about the grasp axis (rad).
    pub last_spin: f64,
    /// ∫ turn dt (rad·s).
    pub integral: f64,
    /// The magnitude of the moment the spin loop asks of the two contacts to hold the parcel
    /// (N·m), before the bound of what they hold at their present normal forces, held over
    /// `force_closure.torsion_hold_time` ([`held_demand`]); it sets the torsional squeeze.
    pub moment_demand: f64,
    /// The moment both fingertips were asked to exert, within that bound (N·m, about the grasp
    /// axis).
    pub moment: f64,
    /// The last step's slip of the parcel between the fingertips since lift-off (m).
    pub last_slip: f64,
    /// The internal force that slip has demanded so far (N), see [`slip_internal_force`].
    pub slip_force: f64,
    /// The turn of both tools' orientation target about the grasp axis (rad), `ψ̇ = −k θ` with
    /// k = `wrist_level_rate`: the wrists level a parcel that turned between the fingertips at
    /// lift-off, where a fixed target would hold it turned against the spin loop. Integrated,
    /// so the vision sensor's noise on θ does not reach the wrists.
    pub wrist_turn: f64,
    /// The tilt of the line between the fingertips' targets about world y (rad), `β̇ = −k φ`
    /// with φ the parcel's pitch about y since lift-off and k = `pitch_level_rate`. Each arm
    /// gets half the payload's weight in its model, but a centre of mass off-centre along the
    /// grasp axis loads the nearer fingertip more: the other arm lifts its side, the heavier side
    /// hangs and its low edge meets the floor before the place. Tilting the line back levels it.
    pub grasp_tilt: f64,
    /// The turn of the line between the fingertips' targets about the vertical (rad),
    /// `γ̇ = −k ψ` with ψ the parcel's yaw away from its yaw on the floor and k =
    /// `yaw_level_rate`. Nothing else holds the yaw: the fingertips' position loops give way
    /// across the push by different amounts as the carry brakes a heavy parcel, and a regrasp's
    /// set-down may turn it; the criterion wants it placed as it lay.
    pub grasp_turn: f64,
    /// How far above its place the carry ends (m): a parcel that turned between the fingertips
    /// reaches below its level half-height, a heavy one hangs below its reference, and its low
    /// corner would meet the floor while the carry still moves it down and sideways; see
    /// [`GripState::aim_set_down`].
    pub set_down_raise: f64,
    /// Where in the floor plane the carry's end puts the parcel off its place (m, world x, y):
    /// against the move a turned parcel makes as it settles flat about its low corner, see
    /// [`GripState::aim_set_down`].
    pub set_down_shift: [f64; 2],
}

/// A turned parcel's low corner below its level bottom that the set-down ignores without
/// `schedule.set_down_level` (m): about 1° on a 0.3 m side, what the vision sensor's noise
/// shows on a level parcel.
pub const SET_DOWN_TILT_TOLERANCE: f64 = 0.002;
/// How far above the floor the carry leaves a turned parcel's low corner (m).
pub const SET_DOWN_CLEARANCE: f64 = 0.005;
/// Time constant with which the raise follows the parcel's turn (s).
pub const SET_DOWN_RAISE_TIME: f64 = 0.1;

/// The torsional demand the squeeze is sized for (N·m): this step's `demand` in magnitude, or
/// the last one's decayed with time constant `torsion_hold_time` if that is larger. The spin
/// loop's rate term differences the observed turn, whose slope steps at every camera sample:
/// the demand swings for a step or two, and a squeeze that dipped with it let a tool's torsional
/// contact slip and spin its A7 past the speed limit (`warehouse` episode 570 at seed 1: the
/// squeeze 289 → 205 → 297 N in three steps, A7 0.4 → 2.5 rad/s).
pub fn held_demand(p: &ForceClosureParams, last: f64, demand: f64, h: f64) -> f64 {
    let decay = if p.torsion_hold_time > 0.0 { (-h / p.torsion_hold_time).exp() } else { 0.0 };
    demand.abs().max(last * decay)
}

/// What the grip loops need to know of the parcel they hold.
#[derive(Clone, Copy, Debug)]
pub struct HeldParcel<'a> {
    pub params: &'a ForceClosureParams,
    /// The mass the squeeze is sized for (kg) and the believed size (m): the parcel's inertia
    /// about the grasp axis for the spin loop.
    pub mass: f64,
    pub size: &'a [f64; 3],
    /// The grasp axis (world, horizontal unit vector from arm 1 toward arm 2).
    pub axis: Vector3<f64>,
    /// The parcel's orientation on the floor, its perceived yaw at the start (unit quaternion
    /// `[w, x, y, z]` about world z), [`Plan::floor_orientation`](super::plan::Plan).
    pub floor: [f64; 4],
    /// The fastest the wrists' levelling may turn the tools about the grasp axis (rad/s), from
    /// what the joints give for it ([`level_turn_rate_bound`](super::chain::level_turn_rate_bound)).
    pub turn_rate_bound: f64,
}

impl GripState {
    /// The grip at lift-off: the parcel's orientation and its place between the fingertips
    /// `tips` (world) across the grasp `axis` are the references from now on.
    pub fn at_lift_off(inputs: &Inputs, tips: &[Vector3<f64>; 2], axis: &Vector3<f64>) -> Self {
        Self { reference: inputs.parcel_quat, lift_offset: parcel_minus_tips(&inputs.parcel_position, tips, axis), ..Self::default() }
    }

    /// Slip of the parcel relative to the fingertips `tips` since lift-off, in the plane across
    /// the grasp `axis` (m).
    pub fn slip(&self, parcel_position: &[f64; 3], tips: &[Vector3<f64>; 2], axis: &Vector3<f64>) -> f64 {
        let now = parcel_minus_tips(parcel_position, tips, axis);
        (now[0] - self.lift_offset[0]).hypot(now[1] - self.lift_offset[1])
    }

    /// One step of both loops with the parcel measured at `inputs` and slipped by `slip`:
    /// returns the moment both contacts exert about the grasp axis (N·m), within what their
    /// normal forces hold, and keeps the torsional demand and the slip's squeeze floor.
    /// `f_eq34` is this step's squeeze from eq. 3.4.
    pub fn update(&mut self, held: &HeldParcel, inputs: &Inputs, slip: f64, f_eq34: f64, h: f64) -> f64 {
        let fc = held.params;
        let spin = spin_about(&self.reference, &inputs.parcel_quat, &held.axis);
        let rate = (spin - self.last_spin) / h;
        let integral = self.integral + spin * h;
        let demand = spin_holding_moment(fc, held.mass, held.size, spin, rate, integral);
        // What the two contacts hold now; beyond it they would slip and spin the tools.
        let capacity = fc.mu_torsion * (inputs.normal_force[0].max(0.0) + inputs.normal_force[1].max(0.0));
        let moment = demand.clamp(-capacity, capacity);
        // Anti-windup: integrate only while the contacts can carry the demand.
        let integral = if demand.abs() <= capacity { integral } else { self.integral };
        // A parcel sliding between the fingertips needs more squeeze than it has.
        let slip_rate = (slip - self.last_slip) / h;
        let sized = held_demand(fc, self.moment_demand, demand, h);
        let slip_force = slip_internal_force(fc, self.slip_force, f_eq34.max(torsional_internal_force(fc, sized)), is_sliding(fc, slip, slip_rate), h);
        *self = Self { last_spin: spin, integral, moment_demand: sized, moment, last_slip: slip, slip_force, ..*self };
        self.level(held, inputs, spin, h);
        moment
    }

    /// One step of the three levellers with the parcel measured at `inputs`: the wrists' turn
    /// about the grasp axis against its `spin`, and the grasp line's tilt and turn against its
    /// pitch and its yaw.
    fn level(&mut self, held: &HeldParcel, inputs: &Inputs, spin: f64, h: f64) {
        let fc = held.params;
        // Part of the spin loop: off with it.
        let level_rate = if fc.spin_bandwidth > 0.0 { fc.wrist_level_rate } else { 0.0 };
        self.wrist_turn -= (level_rate * spin).clamp(-held.turn_rate_bound, held.turn_rate_bound) * h;
        let pitch = spin_about(&self.reference, &inputs.parcel_quat, &across(&held.axis));
        self.grasp_tilt -= fc.pitch_level_rate * pitch * h;
        let yaw = spin_about(&held.floor, &inputs.parcel_quat, &Vector3::z());
        self.grasp_turn -= fc.yaw_level_rate * yaw * h;
    }
}

impl GripState {
    /// Follow the end of the carry for the believed box `size`, turned by `quat` (`[w, x, y, z]`)
    /// and hanging `sag` (m) below its reference: raised to keep its low corner
    /// [`SET_DOWN_CLEARANCE`] above the floor (unless it drops less than `tolerance` below its
    /// level bottom: then the carry ends at the place), and, with `settle` (the time
    /// constant of its follow, s), moved in the floor plane against the [`settling_shift`] it
    /// makes when the release lets it tip flat about that corner, so that it comes to rest on
    /// its place.
    pub fn aim_set_down(&mut self, quat: &[f64; 4], size: &[f64; 3], sag: f64, tolerance: f64, settle: Option<f64>, h: f64) {
        let drop = corner_drop(quat, size) + sag.max(0.0);
        // `>=`: with no tolerance even an exactly level parcel is raised.
        let target = if drop >= tolerance { drop + SET_DOWN_CLEARANCE } else { 0.0 };
        let follow = (h / SET_DOWN_RAISE_TIME).min(1.0);
        self.set_down_raise += (target - self.set_down_raise) * follow;
        let shift = if settle.is_some() { settling_shift(quat, size) } else { [0.0; 2] };
        let follow = settle.map_or(follow, |time| (h / time).min(1.0));
        for (aim, shift) in self.set_down_shift.iter_mut().zip(shift) {
            *aim += (-shift - *aim) * follow;
        }
    }

    /// Where the carry's end and the release put the parcel relative to the place (m): raised
    /// for its low corner and shifted for its settling.
    pub fn set_down_offset(&self) -> [f64; 3] {
        [self.set_down_shift[0], self.set_down_shift[1], self.set_down_raise]
    }
}

/// How far below its level bottom a box of `size` turned by the unit quaternion `quat`
/// (`[w, x, y, z]`) reaches (m): its vertical half-extent `½ Σ |R_zk| s_k` less `½ s_z`.
pub fn corner_drop(quat: &[f64; 4], size: &[f64; 3]) -> f64 {
    let [w, x, y, z] = *quat;
    let row_z = [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)];
    0.5 * (row_z.iter().zip(size).map(|(r, s)| r.abs() * s).sum::<f64>() - size[2])
}

/// How far the centre of a box of `size` turned by the unit quaternion `quat` (`[w, x, y, z]`)
/// moves in the floor plane (world x, y; m) when its lowest corner meets the floor and it
/// settles flat on its bottom face by pivoting about that corner: the corner stays, and the
/// centre ends above it less the corner's offset turned by the box's yaw alone. A box turned
/// onto another face (its body z no longer the axis nearest the vertical) is left where it is.
pub fn settling_shift(quat: &[f64; 4], size: &[f64; 3]) -> [f64; 2] {
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(quat[0], quat[1], quat[2], quat[3])).to_rotation_matrix().into_inner();
    if r[(2, 2)].abs() < r[(2, 0)].abs().max(r[(2, 1)].abs()) {
        return [0.0; 2];
    }
    // The lowest corner: each body coordinate against the sign of its row-z entry.
    let corner = Vector3::from_fn(|k, _| -0.5 * size[k] * r[(2, k)].signum());
    let turned = r * corner;
    let (s, c) = r[(1, 0)].atan2(r[(0, 0)]).sin_cos();
    [turned.x - (c * corner.x - s * corner.y), turned.y - (s * corner.x + c * corner.y)]
}

/// Parcel relative to the midpoint of the fingertips, across the grasp `axis` (horizontal) and
/// up (m).
fn parcel_minus_tips(parcel_position: &[f64; 3], tips: &[Vector3<f64>; 2], axis: &Vector3<f64>) -> [f64; 2] {
    let d = Vector3::from(*parcel_position) - 0.5 * (tips[0] + tips[1]);
    [d.dot(&across(axis)), d.z]
}

/// The horizontal direction across the grasp `axis`: world y for the axis along x.
pub fn across(axis: &Vector3<f64>) -> Vector3<f64> {
    Vector3::z().cross(axis)
}

/// The turn about the world x axis that takes orientation `reference` to `now` (unit
/// quaternions `[w, x, y, z]`): the twist angle of `now · reference⁻¹` about x, in (−π, π].
pub fn spin_about_x(reference: &[f64; 4], now: &[f64; 4]) -> f64 {
    spin_about(reference, now, &Vector3::x())
}

/// The turn about the world unit vector `axis` (the grasp axis, or the horizontal across it)
/// that takes orientation `reference` to `now`: the twist angle of `now · reference⁻¹` about
/// `axis`, in (−π, π].
pub fn spin_about(reference: &[f64; 4], now: &[f64; 4], axis: &Vector3<f64>) -> f64 {
    let [w1, x1, y1, z1] = *now;
    let [w0, x0, y0, z0] = *reference;
    // now ⊗ conj(reference): the scalar part and the vector part of the product.
    let w = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0;
    let v = [-w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0, -w1 * y0 + y1 * w0 - z1 * x0 + x1 * z0, -w1 * z0 + z1 * w0 - x1 * y0 + y1 * x0];
    let along = v[0] * axis.x + v[1] * axis.y + v[2] * axis.z;
    let angle = 2.0 * along.atan2(w);
    if angle > std::f64::consts::PI {
        angle - 2.0 * std::f64::consts::PI
    } else if angle <= -std::f64::consts::PI {
        angle + 2.0 * std::f64::consts::PI
    } else {
        angle
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turned_box_reaches_below_its_level_bottom_and_the_carry_ends_above_it() {
        let size = [0.2, 0.4, 0.3];
        assert!(corner_drop(&[1.0, 0.0, 0.0, 0.0], &size).abs() < 1e-15);
        // Turned 0.1 rad about x: ½ (0.4 sin 0.1 + 0.3 cos 0.1) − 0.15.
        let (c, s) = (0.05f64.cos(), 0.05f64.sin());
        let drop = corner_drop(&[c, s, 0.0, 0.0], &size);
        assert!((drop - (0.5 * (0.4 * 0.1f64.sin() + 0.3 * 0.1f64.cos()) - 0.15)).abs() < 1e-12, "{drop}");
        // A yaw on the floor does not lift or lower a corner.
        assert!(corner_drop(&[0.2f64.cos(), 0.0, 0.0, 0.2f64.sin()], &size).abs() < 1e-12);
        let mut grip = GripState::default();
        for _ in 0..240 {
            grip.aim_set_down(&[c, s, 0.0, 0.0], &size, 0.0, SET_DOWN_TILT_TOLERANCE, None, 1.0 / 240.0);
        }
        assert!((grip.set_down_raise - (drop + SET_DOWN_CLEARANCE)).abs() < 1e-6, "{}", grip.set_down_raise);
        // Within the sensor's tolerance of level the carry ends at the place.
        let tiny = 0.004f64;
        for _ in 0..240 {
            grip.aim_set_down(&[(tiny / 2.0).cos(), (tiny / 2.0).sin(), 0.0, 0.0], &size, 0.0, SET_DOWN_TILT_TOLERANCE, None, 1.0 / 240.0);
        }
        assert!(grip.set_down_raise < 1e-6, "{}", grip.set_down_raise);
        // A level parcel hanging 8 mm below its reference: the carry ends that much higher, and
        // one hanging above its reference is not lowered for it.
        for _ in 0..240 {
            grip.aim_set_down(&[1.0, 0.0, 0.0, 0.0], &size, 0.008, SET_DOWN_TILT_TOLERANCE, Some(0.5), 1.0 / 240.0);
        }
        assert!((grip.set_down_raise - (0.008 + SET_DOWN_CLEARANCE)).abs() < 1e-6, "{}", grip.set_down_raise);
        for _ in 0..240 {
            grip.aim_set_down(&[1.0, 0.0, 0.0, 0.0], &size, -0.008, SET_DOWN_TILT_TOLERANCE, Some(0.5), 1.0 / 240.0);
        }
        assert!(grip.set_down_raise < 1e-6, "{}", grip.set_down_raise);
        // With no tolerance (`schedule.set_down_level`) a level parcel's carry ends the clearance up.
        for _ in 0..240 {
            grip.aim_set_down(&[1.0, 0.0, 0.0, 0.0], &size, 0.0, 0.0, None, 1.0 / 240.0);
        }
        assert!((grip.set_down_raise - SET_DOWN_CLEARANCE).abs() < 1e-6, "{}", grip.set_down_raise);
    }

    /// A parcel turned 0.1 rad about the grasp axis: the carry ends off the place against the
    /// move its settling makes, so that it comes to rest on the place; without `settle`, at it.
    #[test]
    fn a_turned_parcel_is_set_down_off_its_place_by_its_settling() {
        let (size, quat) = ([0.2, 0.4, 0.3], about_x(0.1));
        let settling = settling_shift(&quat, &size);
        assert!(settling[0].abs() < 1e-12 && settling[1] > 0.01, "{settling:?}");
        let settle_time = 0.5;
        let mut grip = GripState::default();
        // Slower than the raise: after one time constant about 63 % of the way, after ten there.
        let steps = |t: f64| (t * 240.0).round() as usize;
        for _ in 0..steps(settle_time) {
            grip.aim_set_down(&quat, &size, 0.0, SET_DOWN_TILT_TOLERANCE, Some(settle_time), 1.0 / 240.0);
        }
        let part = -grip.set_down_shift[1] / settling[1];
        assert!((part - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{part}");
        // The raise, five of its time constants in, is there to 1 %.
        assert!(grip.set_down_raise > 0.99 * (corner_drop(&quat, &size) + SET_DOWN_CLEARANCE), "{}", grip.set_down_raise);
        for _ in 0..steps(9.0 * settle_time) {
            grip.aim_set_down(&quat, &size, 0.0, SET_DOWN_TILT_TOLERANCE, Some(settle_time), 1.0 / 240.0);
        }
        let [x, y, z] = grip.set_down_offset();
        assert!((x + settling[0]).abs() < 1e-6 && (y + settling[1]).abs() < 1e-6, "{x} {y} {settling:?}");
        assert!((z - grip.set_down_raise).abs() < 1e-15 && z > SET_DOWN_CLEARANCE);
        for _ in 0..steps(10.0 * settle_time) {
            grip.aim_set_down(&quat, &size, 0.0, SET_DOWN_TILT_TOLERANCE, None, 1.0 / 240.0);
        }
        assert!(grip.set_down_shift.iter().all(|s| s.abs() < 1e-6), "{:?}", grip.set_down_shift);
    }

    #[test]
    fn a_turned_box_settles_about_its_lowest_corner() {
        let size = [0.2, 0.3, 0.4];
        let about = |axis: [f64; 3], a: f64| [(a / 2.0).cos(), axis[0] * (a / 2.0).sin(), axis[1] * (a / 2.0).sin(), axis[2] * (a / 2.0).sin()];
        for phi in [-0.1f64, 0.05] {
            let [x, y] = settling_shift(&about([1.0, 0.0, 0.0], phi), &size);
            let expected = 0.2 * phi.sin() + phi.signum() * 0.15 * (1.0 - phi.cos());
            assert!(x.abs() < 1e-12 && (y - expected).abs() < 1e-12, "{x} {y} {expected}");
        }
        let theta = 0.08f64;
        let [x, y] = settling_shift(&about([0.0, 1.0, 0.0], theta), &size);
        assert!((x - (-0.2 * theta.sin() - 0.1 * (1.0 - theta.cos()))).abs() < 1e-12 && y.abs() < 1e-12, "{x} {y}");
        let [x, y] = settling_shift(&about([0.0, 0.0, 1.0], 0.15), &size);
        assert!(x.abs() < 1e-12 && y.abs() < 1e-12, "{x} {y}");
        // Turned onto its side: not aimed back onto its bottom (a shift of 0.2 m).
        let [x, y] = settling_shift(&about([1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2 - 0.05), &size);
        assert!(x == 0.0 && y == 0.0, "{x} {y}");
        // A turn about x after a yaw settles across the yawed box.
        let yawed = |q: [f64; 4]| {
            let z = about([0.0, 0.0, 1.0], 0.3);
            let [aw, ax, ay, az] = z;
            let [bw, bx, by, bz] = q;
            [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]
        };
        let [x, y] = settling_shift(&yawed(about([1.0, 0.0, 0.0], 0.1)), &size);
        let across = 0.2 * 0.1f64.sin() + 0.15 * (1.0 - 0.1f64.cos());
        assert!((x + across * 0.3f64.sin()).abs() < 1e-12 && (y - across * 0.3f64.cos()).abs() < 1e-12, "{x} {y}");
    }
    fn about_x(angle: f64) -> [f64; 4] {
        [(0.5 * angle).cos(), (0.5 * angle).sin(), 0.0, 0.0]
    }

    #[test]
    fn spin_is_the_twist_about_x_only() {
        assert!((spin_about_x(&about_x(0.2), &about_x(0.5)) - 0.3).abs() < 1e-12);
        // A turn about z is no spin about the grasp axis.
        let yaw = [(0.2f64).cos(), 0.0, 0.0, (0.2f64).sin()];
        assert!(spin_about_x(&[1.0, 0.0, 0.0, 0.0], &yaw).abs() < 1e-12);
        assert!((spin_about_x(&about_x(-3.0), &about_x(3.0)) - (6.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    }

    /// The pitch about y is measured apart from the spin about x, and the grasp line tilts
    /// against it: a parcel whose +x side hangs (a positive turn about y) tilts the line
    /// negatively, which lowers arm 1's side (−x) and raises arm 2's.
    #[test]
    fn a_pitched_parcel_tilts_the_grasp_line_against_its_pitch() {
        let fc = ForceClosureParams::default();
        let size = [0.3; 3];
        let held = HeldParcel { params: &fc, mass: 7.0, size: &size, axis: Vector3::x(), floor: [1.0, 0.0, 0.0, 0.0], turn_rate_bound: f64::INFINITY };
        let tips = [Vector3::new(-0.19, -0.4, 0.15), Vector3::new(0.19, -0.4, 0.15)];
        let mut inputs = Inputs { parcel_position: [0.0, -0.4, 0.15], parcel_quat: [1.0, 0.0, 0.0, 0.0], normal_force: [100.0; 2], ..Inputs::default() };
        let mut grip = GripState::at_lift_off(&inputs, &tips, &Vector3::x());
        let pitch = 0.05f64;
        inputs.parcel_quat = [(0.5 * pitch).cos(), 0.0, (0.5 * pitch).sin(), 0.0];
        assert!((spin_about(&grip.reference, &inputs.parcel_quat, &Vector3::y()) - pitch).abs() < 1e-12);
        assert!(spin_about_x(&grip.reference, &inputs.parcel_quat).abs() < 1e-12, "no spin about x");
        let h = 1.0 / 240.0;
        grip.update(&held, &inputs, 0.0, 150.0, h);
        assert!((grip.grasp_tilt + fc.pitch_level_rate * pitch * h).abs() < 1e-15, "{}", grip.grasp_tilt);
        assert_eq!(grip.wrist_turn, 0.0, "the wrists do not answer a pitch");
    }

    /// The yaw is measured from the parcel's yaw on the floor, not from lift-off (a regrasp's
    /// set-down may have turned it), and the grasp line turns against it.
    #[test]
    fn a_parcel_turned_about_the_vertical_turns_the_grasp_line_back() {
        let fc = ForceClosureParams { yaw_level_rate: 1.0, ..ForceClosureParams::default() };
        let size = [0.3; 3];
        let on_floor = 0.1f64;
        let held = HeldParcel { params: &fc, mass: 7.0, size: &size, axis: Vector3::x(), floor: [(0.5 * on_floor).cos(), 0.0, 0.0, (0.5 * on_floor).sin()], turn_rate_bound: f64::INFINITY };
        let tips = [Vector3::new(-0.19, -0.4, 0.15), Vector3::new(0.19, -0.4, 0.15)];
        let yawed = 0.16f64;
        let inputs = Inputs { parcel_position: [0.0, -0.4, 0.15], parcel_quat: [(0.5 * yawed).cos(), 0.0, 0.0, (0.5 * yawed).sin()], normal_force: [100.0; 2], ..Inputs::default() };
        let mut grip = GripState::at_lift_off(&inputs, &tips, &Vector3::x());
        let h = 1.0 / 240.0;
        grip.update(&held, &inputs, 0.0, 150.0, h);
        assert!((grip.grasp_turn + (yawed - on_floor) * h).abs() < 1e-15, "{}", grip.grasp_turn);
        assert_eq!((grip.grasp_tilt, grip.wrist_turn), (0.0, 0.0), "a yaw is neither pitch nor spin");
        let off = ForceClosureParams { yaw_level_rate: 0.0, ..fc };
        grip.update(&HeldParcel { params: &off, ..held }, &inputs, 0.0, 150.0, h);
        assert!((grip.grasp_turn + (yawed - on_floor) * h).abs() < 1e-15, "off: the line keeps its turn");
    }

    /// The squeeze's torsional demand follows a rising demand at once and a falling one with
    /// time constant `torsion_hold_time`; at 0 it is this step's alone. A demand that swings to
    /// half for one step keeps 92 % of the squeeze's.
    #[test]
    fn the_squeeze_keeps_a_falling_torsional_demand() {
        let fc = ForceClosureParams::default();
        let h = 1.0 / 240.0;
        assert_eq!(fc.torsion_hold_time, 0.05);
        assert_eq!(held_demand(&fc, 2.0, -3.0, h), 3.0, "rises at once, either sign");
        let kept = held_demand(&fc, 4.0, 2.0, h);
        assert!((kept - 4.0 * (-h / 0.05_f64).exp()).abs() < 1e-15 && kept > 0.92 * 4.0, "{kept}");
        // Held long enough, it decays to the demand.
        let mut d = 4.0;
        for _ in 0..240 {
            d = held_demand(&fc, d, 2.0, h);
        }
        assert_eq!(d, 2.0);
        let off = ForceClosureParams { torsion_hold_time: 0.0, ..fc };
        assert_eq!(held_demand(&off, 4.0, -2.0, h), 2.0);
    }

    /// A parcel turned by 0.1 rad and sliding down 1 cm between two fingertips pushing 100 N
    /// each: the spin loop asks a restoring (negative) moment, capped at μ_t·200 N = 4 N·m, and
    /// keeps its integral while capped; the slip loop raises the squeeze floor above eq. 3.4's.
    #[test]
    fn a_turned_sliding_parcel_gets_a_capped_restoring_moment_and_more_squeeze() {
        let fc = ForceClosureParams::default();
        let size = [0.3; 3];
        let held = HeldParcel { params: &fc, mass: 8.0, size: &size, axis: Vector3::x(), floor: [1.0, 0.0, 0.0, 0.0], turn_rate_bound: f64::INFINITY };
        let tips = [Vector3::new(-0.19, -0.4, 0.15), Vector3::new(0.19, -0.4, 0.15)];
        let mut inputs = Inputs { parcel_position: [0.0, -0.4, 0.15], parcel_quat: [1.0, 0.0, 0.0, 0.0], normal_force: [100.0; 2], ..Inputs::default() };
        let mut grip = GripState::at_lift_off(&inputs, &tips, &Vector3::x());
        assert_eq!(grip.lift_offset, [0.0, 0.0]);
        let h = 1.0 / 240.0;
        inputs.parcel_quat = about_x(0.1);
        inputs.parcel_position[2] -= 0.01;
        let slip = grip.slip(&inputs.parcel_position, &tips, &Vector3::x());
        assert!((slip - 0.01).abs() < 1e-12);
        let moment = grip.update(&held, &inputs, slip, 150.0, h);
        assert_eq!(moment, -fc.mu_torsion * 200.0);
        assert_eq!(grip.integral, 0.0, "no wind-up while capped");
        let turn = spin_about_x(&[1.0, 0.0, 0.0, 0.0], &about_x(0.1));
        let demand = spin_holding_moment(&fc, 8.0, &size, turn, turn / h, turn * h);
        assert!(demand < moment && grip.moment_demand == -demand, "the squeeze is sized for the whole demand: {} vs {demand}", grip.moment_demand);
        assert!(grip.slip_force > 150.0, "sliding at 2.4 m/s raises the squeeze: {}", grip.slip_force);
        assert_eq!((grip.last_spin, grip.last_slip), (spin_about_x(&[1.0, 0.0, 0.0, 0.0], &about_x(0.1)), slip));
        // The wrists' target turns against the turn, at `wrist_level_rate`: ψ = −k θ h.
        assert!((grip.wrist_turn + fc.wrist_level_rate * grip.last_spin * h).abs() < 1e-15, "{}", grip.wrist_turn);
        assert!(grip.wrist_turn < 0.0);
        // With the spin loop off the target stays where it was.
        let off = ForceClosureParams { spin_bandwidth: 0.0, ..fc };
        let mut still = GripState::at_lift_off(&inputs, &tips, &Vector3::x());
        inputs.parcel_quat = about_x(0.2);
        still.update(&HeldParcel { params: &off, ..held }, &inputs, slip, 150.0, h);
        assert_eq!(still.wrist_turn, 0.0);
        // Bounded by what the joints give for it, the turn goes at the bound.
        let mut bounded = GripState::at_lift_off(&inputs, &tips, &Vector3::x());
        inputs.parcel_quat = about_x(-0.2);
        bounded.update(&HeldParcel { turn_rate_bound: 0.05, ..held }, &inputs, slip, 150.0, h);
        assert!((bounded.wrist_turn - 0.05 * h).abs() < 1e-15, "{}", bounded.wrist_turn);
    }
}
