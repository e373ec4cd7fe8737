//! The grip during the carry: the parcel's turn about the grasp axis and the moment that holds
//! it through torsional friction (the spin loop), and its slip between the fingertips and the
//! squeeze that stops it (the slip loop). Both extend the thesis's force closure (§3.2); the
//! laws are in [`force_closure`](super::force_closure), their state and bookkeeping here.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::force_closure::{ForceClosureParams, slip_internal_force, spin_holding_moment};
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
    /// The moment the spin loop asks of the two contacts (N·m), before the bound of what they
    /// hold at their present normal forces; it sets the torsional squeeze.
    pub moment_demand: f64,
    /// The moment both fingertips were asked to exert, within that bound (N·m, about +x).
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
}

/// What the grip loops need to know of the parcel they hold.
#[derive(Clone, Copy, Debug)]
pub struct HeldParcel<'a> {
    pub params: &'a ForceClosureParams,
    /// The mass the squeeze is sized for (kg) and the believed size (m): the parcel's inertia
    /// about the grasp axis for the spin loop.
    pub mass: f64,
    pub size: &'a [f64; 3],
}

impl GripState {
    /// The grip at lift-off: the parcel's orientation and its place between the fingertips
    /// `tips` (world) are the references from now on.
    pub fn at_lift_off(inputs: &Inputs, tips: &[Vector3<f64>; 2]) -> Self {
        Self { reference: inputs.parcel_quat, lift_offset: parcel_minus_tips(&inputs.parcel_position, tips), ..Self::default() }
    }

    /// Slip of the parcel relative to the fingertips `tips` since lift-off, in the y–z plane (m).
    pub fn slip(&self, parcel_position: &[f64; 3], tips: &[Vector3<f64>; 2]) -> f64 {
        let now = parcel_minus_tips(parcel_position, tips);
        (now[0] - self.lift_offset[0]).hypot(now[1] - self.lift_offset[1])
    }

    /// One step of both loops with the parcel measured at `inputs` and slipped by `slip`:
    /// returns the moment both contacts exert about the grasp axis (N·m), within what their
    /// normal forces hold, and keeps the torsional demand and the slip's squeeze floor.
    /// `f_eq34` is this step's squeeze from eq. 3.4.
    pub fn update(&mut self, held: &HeldParcel, inputs: &Inputs, slip: f64, f_eq34: f64, h: f64) -> f64 {
        let fc = held.params;
        let spin = spin_about_x(&self.reference, &inputs.parcel_quat);
        let rate = (spin - self.last_spin) / h;
        let integral = self.integral + spin * h;
        let demand = spin_holding_moment(fc, held.mass, held.size, spin, rate, integral);
        // What the two contacts hold now; beyond it they would slip and spin the tools.
        let capacity = fc.mu_torsion * (inputs.normal_force[0].max(0.0) + inputs.normal_force[1].max(0.0));
        let moment = demand.clamp(-capacity, capacity);
        // Anti-windup: integrate only while the contacts can carry the demand.
        let integral = if demand.abs() <= capacity { integral } else { self.integral };
        // A parcel sliding between the fingertips needs more squeeze than eq. 3.4 gave it.
        let slip_rate = (slip - self.last_slip) / h;
        let slip_force = slip_internal_force(fc, self.slip_force, f_eq34, slip, slip_rate, h);
        // Part of the spin loop: off with it.
        let level_rate = if fc.spin_bandwidth > 0.0 { fc.wrist_level_rate } else { 0.0 };
        let wrist_turn = self.wrist_turn - level_rate * spin * h;
        let pitch = twist_angle(&self.reference, &inputs.parcel_quat, 2);
        let grasp_tilt = self.grasp_tilt - fc.pitch_level_rate * pitch * h;
        *self = Self { last_spin: spin, integral, moment_demand: demand, moment, last_slip: slip, slip_force, wrist_turn, grasp_tilt, ..*self };
        moment
    }
}

/// Parcel (y, z) relative to the midpoint of the fingertips.
fn parcel_minus_tips(parcel_position: &[f64; 3], tips: &[Vector3<f64>; 2]) -> [f64; 2] {
    let mid = |i: usize| 0.5 * (tips[0][i] + tips[1][i]);
    [parcel_position[1] - mid(1), parcel_position[2] - mid(2)]
}

/// The turn about the world x axis (the grasp axis) that takes orientation `reference` to
/// `now` (unit quaternions `[w, x, y, z]`): the twist angle of `now · reference⁻¹` about x, in
/// (−π, π].
pub fn spin_about_x(reference: &[f64; 4], now: &[f64; 4]) -> f64 {
    twist_angle(reference, now, 1)
}

/// The twist angle about world axis `k` (quaternion component: 1 x, 2 y, 3 z) of
/// `now · reference⁻¹`, in (−π, π].
fn twist_angle(reference: &[f64; 4], now: &[f64; 4], k: usize) -> f64 {
    let [w1, x1, y1, z1] = *now;
    let [w0, x0, y0, z0] = *reference;
    // now ⊗ conj(reference): the scalar part and the vector part of the product.
    let w = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0;
    let v = [-w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0, -w1 * y0 + y1 * w0 - z1 * x0 + x1 * z0, -w1 * z0 + z1 * w0 - x1 * y0 + y1 * x0];
    let angle = 2.0 * v[k - 1].atan2(w);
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
        let held = HeldParcel { params: &fc, mass: 7.0, size: &size };
        let tips = [Vector3::new(-0.19, -0.4, 0.15), Vector3::new(0.19, -0.4, 0.15)];
        let mut inputs = Inputs { parcel_position: [0.0, -0.4, 0.15], parcel_quat: [1.0, 0.0, 0.0, 0.0], normal_force: [100.0; 2], ..Inputs::default() };
        let mut grip = GripState::at_lift_off(&inputs, &tips);
        let pitch = 0.05f64;
        inputs.parcel_quat = [(0.5 * pitch).cos(), 0.0, (0.5 * pitch).sin(), 0.0];
        assert!((twist_angle(&grip.reference, &inputs.parcel_quat, 2) - pitch).abs() < 1e-12);
        assert!(spin_about_x(&grip.reference, &inputs.parcel_quat).abs() < 1e-12, "no spin about x");
        let h = 1.0 / 240.0;
        grip.update(&held, &inputs, 0.0, 150.0, h);
        assert!((grip.grasp_tilt + fc.pitch_level_rate * pitch * h).abs() < 1e-15, "{}", grip.grasp_tilt);
        assert_eq!(grip.wrist_turn, 0.0, "the wrists do not answer a pitch");
    }

    /// A parcel turned by 0.1 rad and sliding down 1 cm between two fingertips pushing 100 N
    /// each: the spin loop asks a restoring (negative) moment, capped at μ_t·200 N = 4 N·m, and
    /// keeps its integral while capped; the slip loop raises the squeeze floor above eq. 3.4's.
    #[test]
    fn a_turned_sliding_parcel_gets_a_capped_restoring_moment_and_more_squeeze() {
        let fc = ForceClosureParams::default();
        let size = [0.3; 3];
        let held = HeldParcel { params: &fc, mass: 8.0, size: &size };
        let tips = [Vector3::new(-0.19, -0.4, 0.15), Vector3::new(0.19, -0.4, 0.15)];
        let mut inputs = Inputs { parcel_position: [0.0, -0.4, 0.15], parcel_quat: [1.0, 0.0, 0.0, 0.0], normal_force: [100.0; 2], ..Inputs::default() };
        let mut grip = GripState::at_lift_off(&inputs, &tips);
        assert_eq!(grip.lift_offset, [0.0, 0.0]);
        let h = 1.0 / 240.0;
        inputs.parcel_quat = about_x(0.1);
        inputs.parcel_position[2] -= 0.01;
        let slip = grip.slip(&inputs.parcel_position, &tips);
        assert!((slip - 0.01).abs() < 1e-12);
        let moment = grip.update(&held, &inputs, slip, 150.0, h);
        assert_eq!(moment, -fc.mu_torsion * 200.0);
        assert!(grip.moment_demand < moment, "the demand beyond the cap is kept: {}", grip.moment_demand);
        assert_eq!(grip.integral, 0.0, "no wind-up while capped");
        assert!(grip.slip_force > 150.0, "sliding at 2.4 m/s raises the squeeze: {}", grip.slip_force);
        assert_eq!((grip.last_spin, grip.last_slip), (spin_about_x(&[1.0, 0.0, 0.0, 0.0], &about_x(0.1)), slip));
        // The wrists' target turns against the turn, at `wrist_level_rate`: ψ = −k θ h.
        assert!((grip.wrist_turn + fc.wrist_level_rate * grip.last_spin * h).abs() < 1e-15, "{}", grip.wrist_turn);
        assert!(grip.wrist_turn < 0.0);
        // With the spin loop off the target stays where it was.
        let off = ForceClosureParams { spin_bandwidth: 0.0, ..fc };
        let mut still = GripState::at_lift_off(&inputs, &tips);
        inputs.parcel_quat = about_x(0.2);
        still.update(&HeldParcel { params: &off, ..held }, &inputs, slip, 150.0, h);
        assert_eq!(still.wrist_turn, 0.0);
    }
}
