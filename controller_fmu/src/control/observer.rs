//! The parcel's pose as the controller uses it, from a sensor that may be noisy, slow and late.
//!
//! A vision sensor delivers the pose at its own rate (held between samples by the master) and
//! some control steps late. Every loop that differences the pose (the spin loop's rate, the
//! slip loop's rate) sees a held sample as a jump once per sample, and a late one as the
//! parcel lagging the fingertips that carry it: both read as slip and spin. The observer
//! low-passes each new sample and, while the parcel is held, tracks it in the fingertips'
//! frame: a held parcel moves and turns with them, and their poses are known from the arms' own
//! kinematics at every step. Beliefs about the sensor ([`PerceptionParams`]) tune it; with the
//! defaults (an ideal sensor) it passes the input through unchanged.

use nalgebra::{Matrix4, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::io::Inputs;
use crate::model::se3;

/// What the controller believes of its parcel-pose sensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionParams {
    /// Time constant of the low-pass on the sampled pose (s); 0: each sample as it is.
    pub filter_time_constant: f64,
    /// Time constant of the low-pass on a held parcel's orientation in the grip's frame (s): it
    /// turns with the tools at every step, so the sample only corrects its torsional slip.
    pub turn_time_constant: f64,
    /// Time between the pose's measurement and its arrival (s), compensated to the nearest
    /// control step while the parcel is held.
    pub latency: f64,
}

impl Default for PerceptionParams {
    /// An ideal sensor: the truth at every step.
    fn default() -> Self {
        Self { filter_time_constant: 0.0, turn_time_constant: 0.0, latency: 0.0 }
    }
}

impl PerceptionParams {
    /// Tuned for the cell's nominal camera (30 Hz, 2 steps late, 2 mm and 1° of noise): a
    /// time constant of about two samples, as short as the spin loop's 10 rad/s leaves room for;
    /// six samples on a held parcel's turn, which the tools' kinematics predict (200 `thesis`
    /// parcels through these sensors, seed 1: 16 % failed at 0.06 s, 5.5 % at 0.17–0.24 s,
    /// 7.5 % at 0.3 s, 11.5 % at 0.6 s).
    pub const NOMINAL: Self = Self { filter_time_constant: 0.06, turn_time_constant: 0.2, latency: 2.0 / 240.0 };

    /// Whether the sensor is believed ideal (the observer passes the input through).
    pub fn is_ideal(&self) -> bool {
        self.filter_time_constant == 0.0 && self.turn_time_constant == 0.0 && self.latency == 0.0
    }
}

/// Longest latency the observer compensates (control steps).
pub const MAX_LATENCY_STEPS: usize = 15;
const HISTORY: usize = MAX_LATENCY_STEPS + 1;

/// The observer's memory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParcelObserver {
    started: bool,
    /// The last sample as it arrived (to tell a new one from a held one).
    last_position: [f64; 3],
    last_quat: [f64; 4],
    /// The latest sample's position: in the world, or relative to the fingertips' midpoint at
    /// the instant it was measured while the parcel is held.
    target: [f64; 3],
    /// The latest sample's orientation while held, in the grip's frame at the instant it was
    /// measured (`G⁻¹ q`).
    target_quat: [f64; 4],
    /// The estimate: in the world, or relative to the fingertips' midpoint and in the grip's
    /// frame while held.
    position: [f64; 3],
    quat: [f64; 4],
    held: bool,
    /// The fingertips' midpoint and the grip's turn G over the last [`HISTORY`] steps, newest at
    /// `newest`. G integrates the mean of the two tools' turns since the first step.
    midpoints: [[f64; 3]; HISTORY],
    grip_turns: [[f64; 4]; HISTORY],
    newest: usize,
    /// Each tool's orientation at the last step, to take the step's turn from.
    last_tools: [[f64; 4]; 2],
}

impl ParcelObserver {
    /// This step's parcel pose: `inputs` with its position and orientation replaced by the
    /// estimate. `tools` are the fingertips' poses now (world); `held` whether the parcel moves
    /// and turns with them (carry and release).
    ///
    /// A held parcel's orientation is followed through the grip's turn G, the mean of the two
    /// tools' turns step by step, so that the estimate turns with the arms' noiseless kinematics
    /// between samples and the low-pass acts only on the sample's correction. In the world frame
    /// the spin loop's rate (a difference of the estimate, 3ω I θ̇) saw each sample's 1° of
    /// noise, low-passed by h/τ, as 0.3 rad/s of turn, and the wrists carried that moment: over
    /// 200 `thesis` parcels through the nominal sensors, 111 stopped with A7 past its datasheet
    /// speed.
    pub fn observe(&mut self, p: &PerceptionParams, inputs: &Inputs, tools: [&Matrix4<f64>; 2], held: bool, h: f64) -> Inputs {
        if p.is_ideal() {
            return *inputs;
        }
        let mid = 0.5 * (se3::translation(tools[0]) + se3::translation(tools[1]));
        let tool_quats = tools.map(|t| UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(se3::rotation(t))));
        if !self.started {
            *self = Self {
                started: true,
                target: inputs.parcel_position,
                position: inputs.parcel_position,
                quat: inputs.parcel_quat,
                midpoints: [mid.into(); HISTORY],
                grip_turns: [to_array(&UnitQuaternion::identity()); HISTORY],
                last_tools: tool_quats.map(|q| to_array(&q)),
                ..*self
            };
        }
        // The grip's turn this step: the mean of the tools' (world-frame) turns.
        let turn = (0..2).map(|i| (tool_quats[i] * unit(&self.last_tools[i]).inverse()).scaled_axis()).sum::<Vector3<f64>>() * 0.5;
        let grip_now = UnitQuaternion::from_scaled_axis(turn) * unit(&self.grip_turns[self.newest]);
        self.last_tools = tool_quats.map(|q| to_array(&q));
        self.newest = (self.newest + 1) % HISTORY;
        self.midpoints[self.newest] = mid.into();
        self.grip_turns[self.newest] = to_array(&grip_now);
        let lag = ((p.latency / h).round() as usize).min(MAX_LATENCY_STEPS);
        let then = (self.newest + HISTORY - lag) % HISTORY;
        let measured_at = Vector3::from(self.midpoints[then]);
        let grip_then = unit(&self.grip_turns[then]);
        // Into or out of the fingertips' frame when the parcel is taken or let go.
        let (mut position, mut target) = (Vector3::from(self.position), Vector3::from(self.target));
        let mut estimate = unit(&self.quat);
        if held != self.held {
            let (mid_now, mid_then) = if held { (-mid, -measured_at) } else { (mid, measured_at) };
            (position, target) = (position + mid_now, target + mid_then);
            estimate = if held { grip_now.inverse() * estimate } else { grip_now * estimate };
            self.target_quat = to_array(&(grip_then.inverse() * unit(&inputs.parcel_quat)));
            self.held = held;
        }
        let new_sample = inputs.parcel_position != self.last_position || inputs.parcel_quat != self.last_quat;
        if new_sample {
            self.last_position = inputs.parcel_position;
            self.last_quat = inputs.parcel_quat;
            let sample = Vector3::from(inputs.parcel_position);
            target = if held { sample - measured_at } else { sample };
            self.target_quat = to_array(&(grip_then.inverse() * unit(&inputs.parcel_quat)));
        }
        // A first-order low-pass toward the latest sample at every step: smooth between samples.
        let gain = low_pass_gain(h, p.filter_time_constant);
        position += (target - position) * gain;
        (self.position, self.target) = (position.into(), target.into());
        let target_quat = if held { unit(&self.target_quat) } else { unit(&inputs.parcel_quat) };
        let error = estimate.rotation_to(&target_quat).scaled_axis();
        let turn_gain = if held { low_pass_gain(h, p.turn_time_constant) } else { gain };
        let estimate = UnitQuaternion::from_scaled_axis(error * turn_gain) * estimate;
        self.quat = to_array(&estimate);
        let (world, world_quat) = if held { (position + mid, grip_now * estimate) } else { (position, estimate) };
        Inputs { parcel_position: world.into(), parcel_quat: to_array(&world_quat), ..*inputs }
    }
}

fn unit(q: &[f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// The share of the way to the latest sample a first-order low-pass of time constant `tau` goes
/// in a step `h`; all of it for `tau` = 0.
fn low_pass_gain(h: f64, tau: f64) -> f64 {
    if tau > 0.0 { (h / tau).min(1.0) } else { 1.0 }
}

fn to_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(position: [f64; 3]) -> Inputs {
        Inputs { parcel_position: position, parcel_quat: [1.0, 0.0, 0.0, 0.0], ..Inputs::default() }
    }

    /// A fingertip at `midpoint`, turned by `turn` (scaled axis, world).
    fn tool(midpoint: Vector3<f64>, turn: Vector3<f64>) -> Matrix4<f64> {
        se3::transform(&UnitQuaternion::from_scaled_axis(turn).to_rotation_matrix().into_inner(), &midpoint)
    }

    #[test]
    fn an_ideal_sensor_passes_through_bit_for_bit() {
        let mut o = ParcelObserver::default();
        let i = Inputs { parcel_quat: [0.9, 0.1, 0.2, 0.3], ..at([0.1, -0.4, 0.1]) };
        assert_eq!(o.observe(&PerceptionParams::default(), &i, [&tool(Vector3::zeros(), Vector3::zeros()); 2], true, 1.0 / 240.0), i);
    }

    #[test]
    fn a_held_parcel_follows_the_fingertips_between_late_samples() {
        // The parcel rides 5 cm above the fingertips' midpoint, which moves at 0.5 m/s in y; the
        // camera samples every 8th step and delivers 2 steps late.
        let h = 1.0 / 240.0;
        let p = PerceptionParams { filter_time_constant: 0.0, turn_time_constant: 0.0, latency: 2.0 * h };
        let mut o = ParcelObserver::default();
        let mid = |k: usize| Vector3::new(0.0, 0.5 * h * k as f64, 0.0);
        let mut sample = at([0.0, 0.0, 0.05]);
        for k in 0..64 {
            if k % 8 == 2 {
                let m = mid(k - 2);
                sample = at([m.x, m.y, m.z + 0.05]);
            }
            let est = o.observe(&p, &sample, [&tool(mid(k), Vector3::zeros()); 2], k >= 2, h);
            if k >= 2 {
                let truth = mid(k).y;
                assert!((est.parcel_position[1] - truth).abs() < 1e-12, "step {k}: {} against {truth}", est.parcel_position[1]);
                assert!((est.parcel_position[2] - 0.05).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_held_parcel_turns_with_the_tools_between_noisy_late_samples() {
        // The tools and the parcel between them turn about the grasp axis at 0.5 rad/s; the
        // camera samples every 8th step, 2 steps late, each sample 1° off, alternately either way.
        let h = 1.0 / 240.0;
        let rate = 0.5;
        let turn = |k: usize| Vector3::new(rate * h * k as f64, 0.0, 0.0);
        let quat = |v: Vector3<f64>| to_array(&UnitQuaternion::from_scaled_axis(v));
        let angle = |q: &[f64; 4]| 2.0 * q[1].atan2(q[0]);
        for (noise, p) in [(0.0, PerceptionParams { filter_time_constant: 0.0, turn_time_constant: 0.0, latency: 2.0 * h }), (1f64.to_radians(), PerceptionParams::NOMINAL)] {
            let mut o = ParcelObserver::default();
            let mut sample = Inputs { parcel_quat: quat(turn(0)), ..at([0.0; 3]) };
            let (mut last, mut worst_angle, mut worst_rate): (f64, f64, f64) = (0.0, 0.0, 0.0);
            for k in 0..480 {
                if k % 8 == 2 {
                    let sign = if (k / 8) % 2 == 0 { 1.0 } else { -1.0 };
                    sample.parcel_quat = quat(turn(k - 2) + Vector3::new(sign * noise, 0.0, 0.0));
                }
                let est = angle(&o.observe(&p, &sample, [&tool(Vector3::zeros(), turn(k)); 2], true, h).parcel_quat);
                if k > 120 {
                    worst_angle = worst_angle.max((est - turn(k).x).abs());
                    worst_rate = worst_rate.max(((est - last) / h - rate).abs());
                }
                last = est;
            }
            if noise == 0.0 {
                assert!(worst_angle < 1e-12 && worst_rate < 1e-9, "exact samples: {worst_angle} rad, {worst_rate} rad/s");
            } else {
                // The turn is the tools' and the correction slow: no lag, and a third of the rate
                // error (0.37 rad/s) that a 0.06 s correction makes of the noise.
                assert!(worst_angle < 0.01, "{worst_angle} rad off");
                assert!(worst_rate < 0.12, "{worst_rate} rad/s off");
            }
        }
    }

    #[test]
    fn the_low_pass_averages_noise_and_moves_smoothly() {
        let p = PerceptionParams::NOMINAL;
        let h = 1.0 / 240.0;
        let mut o = ParcelObserver::default();
        // A square wave of ±2 mm at 15 Hz (the worst a 30 Hz sensor's noise alternates).
        let mut largest_step: f64 = 0.0;
        let mut last = 0.0;
        let mut largest_late: f64 = 0.0;
        for k in 0..480 {
            let z = if (k / 8) % 2 == 0 { 0.002 } else { -0.002 };
            let est = o.observe(&p, &at([0.0, 0.0, z]), [&tool(Vector3::zeros(), Vector3::zeros()); 2], false, h).parcel_position[2];
            if k > 0 {
                largest_step = largest_step.max((est - last).abs());
            }
            if k > 240 {
                largest_late = largest_late.max(est.abs());
            }
            last = est;
        }
        // Per step at most h/τ of the 4 mm jump; the swing well under the input's 2 mm.
        assert!(largest_step <= 0.004 * h / p.filter_time_constant + 1e-15, "{largest_step}");
        assert!(largest_late < 0.0012, "{largest_late}");
    }
}
