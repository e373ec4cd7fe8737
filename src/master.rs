//! The co-simulation master: steps a controller backend against a plant, one communication
//! step at a time, and records every input and output.

use std::time::Instant;

use anyhow::{Context, Result};
use controller_fmu::control::{Controller, Failure, Inputs, Outputs, Params, Phase};
use plant_api::{Actuation, Plant, SceneSpec, Sensors};
use serde::{Deserialize, Serialize};

/// A controller the master can step: the native rlib in-process, or (later) the FMU.
pub trait ControllerBackend {
    /// One communication step of length `h` at `inputs.time`.
    ///
    /// # Errors
    /// When the backend refuses the step (the FMU's error status).
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()>;
}

/// The controller linked in-process.
pub struct NativeBackend(pub Controller);

impl ControllerBackend for NativeBackend {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        self.0.step(inputs, h, outputs);
        Ok(())
    }
}

/// One scenario: the scene the plant builds and the parameters the controller runs with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    pub scene: SceneSpec,
    pub controller: Params,
    /// Parcel position at place, (x, y) (m).
    pub place_xy: [f64; 2],
    /// Simulated time after the scheduled end of the episode (s).
    pub settle_time: f64,
}

impl Default for Scenario {
    fn default() -> Self {
        Self { scene: SceneSpec::default(), controller: Params::default(), place_xy: [0.0, 0.4], settle_time: 0.2 }
            .consistent()
    }
}

impl Scenario {
    /// Make the controller's view of the world agree with the scene: parcel size, pick and
    /// place on the floor, fingertip radius, base spacing, gravity, μ and μ_t.
    pub fn consistent(mut self) -> Self {
        let s = &self.scene;
        let pick = s.parcel_start_xy;
        let mut c = self.controller.with_parcel_on_floor(s.parcel_size, pick, self.place_xy);
        c.fingertip_radius = s.fingertip_radius;
        c.base_half_spacing = s.base_half_spacing;
        c.gravity = s.gravity;
        c.force_closure.mu = s.mu;
        c.force_closure.mu_torsion = s.torsional_friction;
        self.controller = c;
        self
    }

    /// Total simulated time of the episode (s).
    pub fn duration(&self) -> f64 {
        let s = &self.controller.schedule;
        s.pregrasp_duration
            + s.approach_duration
            + s.squeeze_duration
            + self.controller.trajectory.duration
            + s.release_duration
            + s.retreat_duration
            + self.settle_time
    }
}

/// One row of the time series: what the controller read and what it wrote.
#[derive(Clone, Debug)]
pub struct Sample {
    pub inputs: Inputs,
    pub outputs: Outputs,
    pub sensors: Sensors,
}

/// The headline numbers of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub success: bool,
    pub failure: Option<String>,
    pub final_position_error_m: f64,
    pub position_mse_m2: f64,
    pub mass_true_kg: f64,
    pub mass_estimate_kg: f64,
    pub max_slip_m: f64,
    /// Largest turn of the parcel about the grasp axis during the carry (rad).
    pub max_parcel_spin_rad: f64,
    /// Largest internal (squeeze) force commanded (N).
    pub max_internal_force_n: f64,
    pub max_force_tracking_error_rel: f64,
    pub max_joint_velocity_rad_s: [[f64; 7]; 2],
    pub max_joint_torque_nm: [[f64; 7]; 2],
    pub velocity_limit_exceeded: bool,
    pub torque_limit_exceeded: bool,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
}

/// An episode's record.
pub struct Episode {
    pub samples: Vec<Sample>,
    pub summary: Summary,
}

/// Run one episode of `scenario` against `plant` with `backend`.
///
/// # Errors
/// If the plant refuses the scene or a step, or the backend refuses a step.
pub fn run_episode(plant: &mut dyn Plant, backend: &mut dyn ControllerBackend, scenario: &Scenario) -> Result<Episode> {
    plant.reset(&scenario.scene).context("plant reset")?;
    // The wall time of the loop alone: the scene's compilation at reset is not stepping.
    let wall = Instant::now();
    let h = scenario.controller.control_step;
    let steps = (scenario.duration() / h).ceil() as usize;
    let mut samples = Vec::with_capacity(steps + 1);
    let mut outputs = Outputs::default();
    for _ in 0..=steps {
        let sensors = plant.sense();
        let inputs = inputs_from(&sensors);
        backend.step(&inputs, h, &mut outputs).context("controller step")?;
        samples.push(Sample { inputs, outputs, sensors });
        if outputs.failure.is_some() {
            break;
        }
        plant.apply(&Actuation { tau: outputs.tau });
        plant.step(h).with_context(|| format!("plant step at t = {:.4} s", inputs.time))?;
    }
    let summary = summarize(&samples, scenario, wall.elapsed().as_secs_f64());
    Ok(Episode { samples, summary })
}

/// The controller's inputs from the plant's sensors.
pub fn inputs_from(s: &Sensors) -> Inputs {
    Inputs {
        time: s.time,
        q: s.q,
        qd: s.qd,
        normal_force: s.fingertip_normal_force,
        parcel_position: s.parcel_position,
        parcel_quat: s.parcel_quat,
    }
}

/// The iiwa 14's joint velocity limits A1…A7 (rad/s), from `models/iiwa14.urdf`.
pub fn velocity_limits() -> [f64; 7] {
    joint_limits().0
}

/// The iiwa 14's joint torque limits A1…A7 (N·m), from `models/iiwa14.urdf`.
pub fn torque_limits() -> [f64; 7] {
    joint_limits().1
}

fn joint_limits() -> ([f64; 7], [f64; 7]) {
    static LIMITS: std::sync::OnceLock<([f64; 7], [f64; 7])> = std::sync::OnceLock::new();
    *LIMITS.get_or_init(|| {
        let arm = controller_fmu::model::Arm::<7>::iiwa14(controller_fmu::model::ChainMode::Full7)
            .expect("the embedded URDF is a 7-joint arm");
        let l = arm.limits();
        (l.velocity.into(), l.effort.into())
    })
}

fn summarize(samples: &[Sample], scenario: &Scenario, wall_time_s: f64) -> Summary {
    let last = samples.last().expect("an episode has at least one sample");
    let place = scenario.controller.trajectory.place;
    let final_error = dist(&last.inputs.parcel_position, &place);
    let failure = last.outputs.failure;
    let reached_done = last.outputs.phase == Phase::Done;
    let tolerance = scenario.controller.failure.place_tolerance;

    let carry: Vec<&Sample> = samples.iter().filter(|s| s.outputs.phase == Phase::Carry).collect();
    let mse = mean(carry.iter().map(|s| dist(&s.inputs.parcel_position, &s.outputs.parcel_desired).powi(2)));
    let middle = if carry.len() >= 4 { &carry[carry.len() / 4..3 * carry.len() / 4] } else { &carry[..] };
    let mass_estimate = mean(middle.iter().map(|s| s.outputs.mass_estimate));
    let force_error = middle
        .iter()
        .flat_map(|s| (0..2).map(|a| (s.inputs.normal_force[a] - s.outputs.force_desired[a]).abs() / s.outputs.force_desired[a]))
        .fold(0.0, f64::max);

    let mut max_v = [[0.0f64; 7]; 2];
    let mut max_t = [[0.0f64; 7]; 2];
    for s in samples {
        for a in 0..2 {
            for j in 0..7 {
                max_v[a][j] = max_v[a][j].max(s.inputs.qd[a][j].abs());
                max_t[a][j] = max_t[a][j].max(s.outputs.tau[a][j].abs());
            }
        }
    }
    let exceeds = |m: &[[f64; 7]; 2], lim: &[f64; 7]| m.iter().any(|arm| arm.iter().zip(lim).any(|(v, l)| v > l));
    let sim_time = last.inputs.time;
    Summary {
        success: failure.is_none() && reached_done && final_error <= tolerance,
        failure: failure.map(|f: Failure| f.name().to_string()).or_else(|| (!reached_done).then(|| "incomplete".to_string())),
        final_position_error_m: final_error,
        position_mse_m2: mse,
        mass_true_kg: scenario.scene.parcel_mass,
        mass_estimate_kg: mass_estimate,
        max_slip_m: samples.iter().map(|s| s.outputs.slip).fold(0.0, f64::max),
        max_parcel_spin_rad: max_parcel_spin(&carry),
        max_internal_force_n: samples.iter().map(|s| s.outputs.force_internal).fold(0.0, f64::max),
        max_force_tracking_error_rel: force_error,
        max_joint_velocity_rad_s: max_v,
        max_joint_torque_nm: max_t,
        velocity_limit_exceeded: exceeds(&max_v, &velocity_limits()),
        torque_limit_exceeded: exceeds(&max_t, &torque_limits()),
        sim_time_s: sim_time,
        wall_time_s,
        real_time_factor: if wall_time_s > 0.0 { sim_time / wall_time_s } else { f64::INFINITY },
    }
}

/// Largest turn of the parcel about the grasp axis during the carry, from its measured
/// orientation (the same measure as the controller's spin loop).
fn max_parcel_spin(carry: &[&Sample]) -> f64 {
    let Some(first) = carry.first() else { return 0.0 };
    let reference = first.inputs.parcel_quat;
    carry.iter().map(|s| controller_fmu::control::grip::spin_about_x(&reference, &s.inputs.parcel_quat).abs()).fold(0.0, f64::max)
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}
