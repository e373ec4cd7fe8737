//! The sensors of a cell between the plant's truth and the controller's inputs: a vision-like
//! parcel pose sensor (white noise on position and orientation, a sample rate with the value
//! held between samples, a latency in control steps) and noisy fingertip force sensors. The
//! joint encoders are passed through. Seeded, so an episode is a function of its scenario.

use std::collections::VecDeque;

use controller_fmu::control::Inputs;
use controller_fmu::control::observer::PerceptionParams;
use plant_api::Sensors;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::master::inputs_from;

/// The `[sensors]` table of a scenario. All zeros (the default) is "off": the controller
/// reads the plant's truth, bit for bit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorSpec {
    /// Seed of the noise (ChaCha8).
    pub seed: u64,
    /// Standard deviation of the parcel position noise, per axis (m).
    pub position_sigma_m: f64,
    /// Standard deviation of the parcel orientation noise, per axis of a small rotation (rad).
    pub orientation_sigma_rad: f64,
    /// Sample rate of the parcel pose (Hz), held between samples; 0: every control step.
    pub pose_rate_hz: f64,
    /// Age of the parcel pose when the controller receives it (control steps).
    pub pose_latency_steps: usize,
    /// Standard deviation of each fingertip's normal force noise (N).
    pub force_sigma_n: f64,
}

/// `--sensor-noise` (and an envelope's `sensor_noise`): the two named sensor sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SensorNoise {
    /// The plant's truth.
    Off,
    /// A cell's: 2 mm, 1°, 30 Hz vision with 2 control steps of latency, 1 N force noise.
    Nominal,
}

impl SensorNoise {
    /// The controller's observer tuned for this sensor set: ideal for `off`, the nominal
    /// camera's time constant and latency for `nominal`.
    pub fn perception(self) -> PerceptionParams {
        match self {
            SensorNoise::Off => PerceptionParams::default(),
            SensorNoise::Nominal => PerceptionParams::NOMINAL,
        }
    }
}

impl SensorSpec {
    /// The named set `noise`, with `seed`.
    pub fn named(noise: SensorNoise, seed: u64) -> Self {
        match noise {
            SensorNoise::Off => Self { seed, ..Self::default() },
            SensorNoise::Nominal => Self {
                seed,
                position_sigma_m: 0.002,
                orientation_sigma_rad: 1f64.to_radians(),
                pose_rate_hz: 30.0,
                pose_latency_steps: 2,
                force_sigma_n: 1.0,
            },
        }
    }

    /// No noise, no rate, no latency: the controller reads the truth.
    pub fn is_off(&self) -> bool {
        self.position_sigma_m == 0.0
            && self.orientation_sigma_rad == 0.0
            && self.pose_rate_hz == 0.0
            && self.pose_latency_steps == 0
            && self.force_sigma_n == 0.0
    }

    /// Check every field.
    ///
    /// # Errors
    /// The first field that is negative or not finite, named as in the scenario file.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("sensors.position_sigma_m", self.position_sigma_m),
            ("sensors.orientation_sigma_rad", self.orientation_sigma_rad),
            ("sensors.pose_rate_hz", self.pose_rate_hz),
            ("sensors.force_sigma_n", self.force_sigma_n),
        ];
        if let Some((name, v)) = fields.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Err(format!("{name} must be non-negative and finite (got {v})"));
        }
        if self.pose_latency_steps > MAX_LATENCY_STEPS {
            return Err(format!("sensors.pose_latency_steps must be at most {MAX_LATENCY_STEPS} (got {})", self.pose_latency_steps));
        }
        Ok(())
    }
}

/// Largest latency [`SensorSpec::validate`] accepts (control steps): a minute at 240 Hz.
pub const MAX_LATENCY_STEPS: usize = 14_400;

/// The sensor model of one episode.
pub struct SensorModel {
    spec: SensorSpec,
    h: f64,
    rng: ChaCha8Rng,
    /// The last `pose_latency_steps + 1` true poses, oldest first.
    history: VecDeque<([f64; 3], [f64; 4])>,
    /// The pose sample being held, and the index of the rate's slot it was taken in.
    held: Option<(u64, [f64; 3], [f64; 4])>,
    step: u64,
}

impl SensorModel {
    /// The model of `spec` for an episode with control step `h` (s).
    pub fn new(spec: &SensorSpec, h: f64) -> Self {
        Self {
            spec: *spec,
            h,
            rng: ChaCha8Rng::seed_from_u64(spec.seed),
            history: VecDeque::with_capacity(spec.pose_latency_steps.min(MAX_LATENCY_STEPS) + 1),
            held: None,
            step: 0,
        }
    }

    /// What the controller reads at this control step, from the plant's truth.
    pub fn inputs(&mut self, truth: &Sensors) -> Inputs {
        let mut inputs = inputs_from(truth);
        if self.spec.is_off() {
            return inputs;
        }
        self.history.push_back((truth.parcel_position, truth.parcel_quat));
        if self.history.len() > self.spec.pose_latency_steps + 1 {
            self.history.pop_front();
        }
        let slot = if self.spec.pose_rate_hz > 0.0 {
            // The slot of the rate's clock this step falls in; a new slot takes a new sample.
            (self.step as f64 * self.h * self.spec.pose_rate_hz + 1e-9).floor() as u64
        } else {
            self.step
        };
        if self.held.is_none_or(|(s, _, _)| s != slot) {
            let (p, q) = *self.history.front().expect("pushed above");
            let s = self.spec;
            let position = [0, 1, 2].map(|i| p[i] + s.position_sigma_m * gaussian(&mut self.rng));
            let rotation = [0, 1, 2].map(|_| s.orientation_sigma_rad * gaussian(&mut self.rng));
            self.held = Some((slot, position, rotated_in_body(&q, &rotation)));
        }
        let (_, position, quat) = self.held.expect("sampled above");
        inputs.parcel_position = position;
        inputs.parcel_quat = quat;
        for f in &mut inputs.normal_force {
            // A normal force sensor reads no pull: the noisy value is clipped at zero.
            *f = (*f + self.spec.force_sigma_n * gaussian(&mut self.rng)).max(0.0);
        }
        self.step += 1;
        inputs
    }
}

/// One standard normal deviate (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// `q ⊗ exp(r)`: `q` (`[w, x, y, z]`) turned by the rotation vector `r` (rad) in its own frame.
fn rotated_in_body(q: &[f64; 4], r: &[f64; 3]) -> [f64; 4] {
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let d = if angle > 0.0 {
        let k = (0.5 * angle).sin() / angle;
        [(0.5 * angle).cos(), k * r[0], k * r[1], k * r[2]]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    let [w1, x1, y1, z1] = *q;
    let [w2, x2, y2, z2] = d;
    let p = [
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ];
    let n = p.iter().map(|c| c * c).sum::<f64>().sqrt();
    p.map(|c| c / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(k: usize) -> Sensors {
        Sensors {
            time: k as f64 / 240.0,
            parcel_position: [k as f64, 0.0, 0.1],
            parcel_quat: [1.0, 0.0, 0.0, 0.0],
            fingertip_normal_force: [100.0, 0.0],
            ..Sensors::default()
        }
    }

    #[test]
    fn off_passes_the_truth_through() {
        let mut m = SensorModel::new(&SensorSpec::named(SensorNoise::Off, 3), 1.0 / 240.0);
        for k in 0..20 {
            assert_eq!(m.inputs(&truth(k)), inputs_from(&truth(k)));
        }
    }

    #[test]
    fn the_pose_is_held_at_the_rate_and_arrives_late() {
        let spec = SensorSpec { pose_rate_hz: 30.0, pose_latency_steps: 2, ..SensorSpec::default() };
        let mut m = SensorModel::new(&spec, 1.0 / 240.0);
        let seen: Vec<f64> = (0..20).map(|k| m.inputs(&truth(k)).parcel_position[0]).collect();
        // 30 Hz at 240 Hz: a sample every 8 steps, of the pose 2 steps old (the first one held).
        let expected = [0.0; 8].iter().chain(&[6.0; 8]).chain(&[14.0; 4]).copied().collect::<Vec<_>>();
        assert_eq!(seen, expected);
    }

    #[test]
    fn the_noise_has_the_stated_spread_and_repeats_with_its_seed() {
        let spec = SensorSpec::named(SensorNoise::Nominal, 11);
        let spec = SensorSpec { pose_rate_hz: 0.0, pose_latency_steps: 0, ..spec };
        let run = |spec: &SensorSpec| -> Vec<Inputs> {
            let mut m = SensorModel::new(spec, 1.0 / 240.0);
            (0..4000).map(|_| m.inputs(&truth(0))).collect()
        };
        let a = run(&spec);
        assert_eq!(a, run(&spec));
        assert_ne!(a, run(&SensorSpec { seed: 12, ..spec }));
        let rms = |f: &dyn Fn(&Inputs) -> f64| (a.iter().map(|i| f(i).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        let pos = rms(&|i| i.parcel_position[1]);
        assert!((pos - 0.002).abs() < 0.0001, "position σ {pos}");
        // A small body rotation about x shows as 2·q_x.
        let rot = rms(&|i| 2.0 * i.parcel_quat[1]);
        assert!((rot - 1f64.to_radians()).abs() < 0.05 * 1f64.to_radians(), "orientation σ {rot}");
        let force = rms(&|i| i.normal_force[0] - 100.0);
        assert!((force - 1.0).abs() < 0.05, "force σ {force}");
        assert!(a.iter().all(|i| i.normal_force[1] >= 0.0), "no negative normal force");
        assert!(a.iter().all(|i| (i.parcel_quat.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-12));
    }

    #[test]
    fn a_negative_or_nan_field_is_refused_by_name() {
        let bad = SensorSpec { orientation_sigma_rad: -1.0, ..SensorSpec::default() };
        assert!(bad.validate().unwrap_err().contains("sensors.orientation_sigma_rad"));
        let bad = SensorSpec { pose_rate_hz: f64::NAN, ..SensorSpec::default() };
        assert!(bad.validate().unwrap_err().contains("sensors.pose_rate_hz"));
        let bad = SensorSpec { pose_latency_steps: usize::MAX, ..SensorSpec::default() };
        assert!(bad.validate().unwrap_err().contains("sensors.pose_latency_steps"));
        SensorSpec::named(SensorNoise::Nominal, 0).validate().unwrap();
    }
}
