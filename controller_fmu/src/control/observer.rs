//! The parcel's pose as the controller uses it, from a sensor that may be noisy, slow and late.
//!
//! A vision sensor delivers the pose at its own rate (held between samples by the master) and
//! some control steps late. Every loop that differences the pose (the spin loop's rate, the
//! slip loop's rate) sees a held sample as a jump once per sample, and a late one as the
//! parcel lagging the fingertips that carry it: both read as slip and spin. The observer
//! low-passes each new sample and, while the parcel is held, tracks it in the fingertips'
//! frame: a held parcel moves with them, and their position is known from the arm's own
//! kinematics at every step. Beliefs about the sensor ([`PerceptionParams`]) tune it; with the
//! defaults (an ideal sensor) it passes the input through unchanged.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::io::Inputs;

/// What the controller believes of its parcel-pose sensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionParams {
    /// Time constant of the low-pass on the sampled pose (s); 0: each sample as it is.
    pub filter_time_constant: f64,
    /// Time between the pose's measurement and its arrival (s), compensated to the nearest
    /// control step while the parcel is held.
    pub latency: f64,
}

impl Default for PerceptionParams {
    /// An ideal sensor: the truth at every step.
    fn default() -> Self {
        Self { filter_time_constant: 0.0, latency: 0.0 }
    }
}

impl PerceptionParams {
    /// Tuned for the cell's nominal camera (30 Hz, 2 steps late, 2 mm and 1° of noise): a
    /// time constant of about two samples, as short as the spin loop's 10 rad/s leaves room for.
    pub const NOMINAL: Self = Self { filter_time_constant: 0.06, latency: 2.0 / 240.0 };

    /// Whether the sensor is believed ideal (the observer passes the input through).
    pub fn is_ideal(&self) -> bool {
        self.filter_time_constant == 0.0 && self.latency == 0.0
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
    /// The estimate: in the world, or relative to the fingertips' midpoint while held.
    position: [f64; 3],
    quat: [f64; 4],
    held: bool,
    /// The fingertips' midpoint over the last [`HISTORY`] steps, newest at `newest`.
    midpoints: [[f64; 3]; HISTORY],
    newest: usize,
}

impl ParcelObserver {
    /// This step's parcel pose: `inputs` with its position and orientation replaced by the
    /// estimate. `midpoint` is the fingertips' midpoint now (world); `held` whether the parcel
    /// moves with them (carry and release).
    pub fn observe(&mut self, p: &PerceptionParams, inputs: &Inputs, midpoint: &Vector3<f64>, held: bool, h: f64) -> Inputs {
        if p.is_ideal() {
            return *inputs;
        }
        let mid = *midpoint;
        self.newest = (self.newest + 1) % HISTORY;
        self.midpoints[self.newest] = mid.into();
        let lag = ((p.latency / h).round() as usize).min(MAX_LATENCY_STEPS);
        let measured_at = Vector3::from(self.midpoints[(self.newest + HISTORY - lag) % HISTORY]);
        if !self.started {
            *self = Self {
                started: true,
                target: inputs.parcel_position,
                position: inputs.parcel_position,
                quat: inputs.parcel_quat,
                midpoints: [mid.into(); HISTORY],
                ..*self
            };
        }
        // Into or out of the fingertips' frame when the parcel is taken or let go.
        let (mut position, mut target) = (Vector3::from(self.position), Vector3::from(self.target));
        if held != self.held {
            let (now, then) = if held { (-mid, -measured_at) } else { (mid, measured_at) };
            (position, target) = (position + now, target + then);
            self.held = held;
        }
        let new_sample = inputs.parcel_position != self.last_position || inputs.parcel_quat != self.last_quat;
        if new_sample {
            self.last_position = inputs.parcel_position;
            self.last_quat = inputs.parcel_quat;
            let sample = Vector3::from(inputs.parcel_position);
            target = if held { sample - measured_at } else { sample };
        }
        // A first-order low-pass toward the latest sample at every step: smooth between samples.
        let gain = if p.filter_time_constant > 0.0 { (h / p.filter_time_constant).min(1.0) } else { 1.0 };
        position += (target - position) * gain;
        (self.position, self.target) = (position.into(), target.into());
        let estimate = unit(&self.quat);
        let error = estimate.rotation_to(&unit(&inputs.parcel_quat)).scaled_axis();
        let q = UnitQuaternion::from_scaled_axis(error * gain) * estimate;
        self.quat = [q.w, q.i, q.j, q.k];
        let world = if held { position + mid } else { position };
        Inputs { parcel_position: world.into(), parcel_quat: self.quat, ..*inputs }
    }
}

fn unit(q: &[f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(position: [f64; 3]) -> Inputs {
        Inputs { parcel_position: position, parcel_quat: [1.0, 0.0, 0.0, 0.0], ..Inputs::default() }
    }

    #[test]
    fn an_ideal_sensor_passes_through_bit_for_bit() {
        let mut o = ParcelObserver::default();
        let i = Inputs { parcel_quat: [0.9, 0.1, 0.2, 0.3], ..at([0.1, -0.4, 0.1]) };
        assert_eq!(o.observe(&PerceptionParams::default(), &i, &Vector3::zeros(), true, 1.0 / 240.0), i);
    }

    #[test]
    fn a_held_parcel_follows_the_fingertips_between_late_samples() {
        // The parcel rides 5 cm above the fingertips' midpoint, which moves at 0.5 m/s in y; the
        // camera samples every 8th step and delivers 2 steps late.
        let h = 1.0 / 240.0;
        let p = PerceptionParams { filter_time_constant: 0.0, latency: 2.0 * h };
        let mut o = ParcelObserver::default();
        let mid = |k: usize| Vector3::new(0.0, 0.5 * h * k as f64, 0.0);
        let mut sample = at([0.0, 0.0, 0.05]);
        for k in 0..64 {
            if k % 8 == 2 {
                let m = mid(k - 2);
                sample = at([m.x, m.y, m.z + 0.05]);
            }
            let est = o.observe(&p, &sample, &mid(k), k >= 2, h);
            if k >= 2 {
                let truth = mid(k).y;
                assert!((est.parcel_position[1] - truth).abs() < 1e-12, "step {k}: {} against {truth}", est.parcel_position[1]);
                assert!((est.parcel_position[2] - 0.05).abs() < 1e-12);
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
            let est = o.observe(&p, &at([0.0, 0.0, z]), &Vector3::zeros(), false, h).parcel_position[2];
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
