//! The co-simulation master: steps a controller backend against a plant, one communication
//! step at a time, and records every input and output.

use std::time::Instant;

use anyhow::{Context, Result};
use controller_fmu::control::{Controller, Failure, Inputs, Outputs, Params, Phase, Timeline, TimingMode};
use plant_api::{Actuation, Plant, SceneSpec, Sensors};
use serde::{Deserialize, Serialize};

use crate::criterion::{CellBounds, Course, Criterion, Placement, Verdicts, describe_overspeed, judge};
use crate::limits::{LimitMode, VelocityStop, first_velocity_violation, torque_saturation_time};
use crate::sensors::{SensorModel, SensorSpec};

/// A controller the master can step: the native rlib in-process, or the packaged FMU.
pub trait ControllerBackend {
    /// One communication step of length `h` at `inputs.time`.
    ///
    /// # Errors
    /// When the backend refuses the step (the FMU's error status).
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()>;

    /// The controller this backend steps, if it runs in-process: the episode's timing is read
    /// from its plan instead of planning again (the plan is 8 % of an episode's work).
    fn controller(&self) -> Option<&Controller> {
        None
    }
}

/// The controller linked in-process.
pub struct NativeBackend(pub Controller);

impl ControllerBackend for NativeBackend {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        self.0.step(inputs, h, outputs);
        Ok(())
    }

    fn controller(&self) -> Option<&Controller> {
        Some(&self.0)
    }
}

/// One scenario: the scene the plant builds (the truth), the parameters the controller runs
/// with (its beliefs: μ, μ_t, squeeze mass, …, nominal by default and never copied from the
/// scene), the sensors between them and how the datasheet limits are applied.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    pub scene: SceneSpec,
    pub controller: Params,
    /// Parcel position at place, (x, y) (m).
    pub place_xy: [f64; 2],
    /// Simulated time after the scheduled end of the episode (s).
    pub settle_time: f64,
    /// The parcel size the controller believes (m). Absent: perception measures it, so the
    /// belief is the scene's `parcel_size` (the thesis's setting).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parcel_size_belief: Option<[f64; 3]>,
    /// What a joint faster than its datasheet velocity does to the episode.
    pub limits: LimitMode,
    /// The sensor model between the plant and the controller (default: off, the truth).
    pub sensors: SensorSpec,
    /// Which verdict is the episode's `success` (both are in the summary).
    pub criterion: Criterion,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            scene: SceneSpec::default(),
            controller: Params::default(),
            place_xy: [0.0, 0.4],
            settle_time: 0.2,
            parcel_size_belief: None,
            limits: LimitMode::default(),
            sensors: SensorSpec::default(),
            criterion: Criterion::default(),
        }
        .consistent()
    }
}

impl Scenario {
    /// Derive what the controller shares with the cell, each from its one source: the pick at
    /// the scene's `parcel_start_xy` and the place at `place_xy`, both with the parcel resting on
    /// the floor (centre at half the believed height), and its yaw there (perception sees it as
    /// it sees the position); the fingertip radius, the base spacing and gravity from the scene
    /// (geometry of the cell, not perception); and the believed parcel size from perception
    /// ([`Scenario::parcel_size_belief`], else the truth). The beliefs (μ, μ_t, squeeze mass, …)
    /// are left as they are.
    pub fn consistent(mut self) -> Self {
        let s = &self.scene;
        let size = self.believed_parcel_size();
        let mut c = self.controller.with_parcel_on_floor(size, s.parcel_start_xy, self.place_xy);
        c.fingertip_radius = s.fingertip_radius;
        c.base_half_spacing = s.base_half_spacing;
        c.gravity = s.gravity;
        c.parcel_yaw = s.parcel_yaw;
        self.controller = c;
        self
    }

    /// The parcel size perception gives the controller (m).
    pub fn believed_parcel_size(&self) -> [f64; 3] {
        self.parcel_size_belief.unwrap_or(self.scene.parcel_size)
    }

    /// The controller's timing of this scenario: the phases as the controller times them inside
    /// the limits, with its joint-space move from the scene's start configuration (the function
    /// the controller itself runs at its first step), and the durations asked for. `None` when
    /// the controller refuses its parameters.
    pub fn planned_timing(&self) -> Option<PlannedTiming> {
        Controller::new(self.controller).ok().map(|c| self.timing_of(&c))
    }

    /// [`planned_timing`](Self::planned_timing) as `controller`, built with this scenario's
    /// parameters, times it.
    fn timing_of(&self, controller: &Controller) -> PlannedTiming {
        let (_, timeline, durations) = controller.planned_timeline_and_durations(&self.scene.arm_start_q);
        let tool_aim = controller.tool_aim().map(|a| [a.pitch, a.yaw]);
        PlannedTiming { timeline, durations, requested: controller.requested_durations(), tool_aim }
    }

    /// Total simulated time of the episode (s): the controller's timeline and the settle time.
    pub fn duration(&self) -> f64 {
        self.duration_of(self.planned_timing().as_ref())
    }

    /// [`duration`](Self::duration) with the controller's timing `planned` (None: as asked).
    pub fn duration_of(&self, planned: Option<&PlannedTiming>) -> f64 {
        if let Some(t) = planned {
            return t.timeline.starts[6] + self.settle_time;
        }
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

/// What the plan chose: the phases' durations as timed (and as asked for) and the tools' aims.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedTiming {
    pub timeline: Timeline,
    /// PreGrasp … Retreat as timed (s).
    pub durations: [f64; 6],
    /// PreGrasp … Retreat as asked for (s).
    pub requested: [f64; 6],
    /// Each arm's tool pitch and yaw (rad) as the plan chose them.
    pub tool_aim: [[f64; 2]; 2],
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
    /// The verdict of `criterion`.
    pub success: bool,
    pub failure: Option<String>,
    /// The failed check's measured value against its bound.
    #[serde(default)]
    pub failure_detail: Option<String>,
    #[serde(default)]
    pub criterion: Criterion,
    /// Both criteria's verdicts.
    #[serde(default)]
    pub verdicts: Verdicts,
    /// Where and how the parcel ended, against the place position and its pose at the pick.
    #[serde(default)]
    pub placement: Placement,
    /// Distance of the parcel's centre from the place position at the end (m).
    pub final_position_error_m: f64,
    pub position_mse_m2: f64,
    pub mass_true_kg: f64,
    pub mass_estimate_kg: f64,
    pub max_slip_m: f64,
    /// Largest turn of the parcel about the grasp axis during the carry (rad).
    pub max_parcel_spin_rad: f64,
    /// How many times the controller set the parcel down and grasped it again.
    pub regrasps: u32,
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
    /// How the velocity limits were applied.
    #[serde(default)]
    pub limits: LimitMode,
    /// The safety stop that ended the episode (`failure = "velocity_limit"`), if any.
    #[serde(default)]
    pub velocity_stop: Option<VelocityStop>,
    /// Time each joint's torque was clipped at the datasheet (s), `[arm][joint]`.
    #[serde(default)]
    pub torque_saturated_s: [[f64; 7]; 2],
    /// The truth the plant simulated.
    #[serde(default)]
    pub world: World,
    /// What the controller believed.
    #[serde(default)]
    pub belief: Belief,
    /// The sensor model (all zeros: off).
    #[serde(default)]
    pub sensors: SensorSpec,
    /// How the phases were timed (`trajectory.timing`).
    #[serde(default)]
    pub timing: TimingMode,
    /// The carry's duration actually used (s): `trajectory.duration`, or longer where the
    /// limits needed a stretch, or the time-optimal one.
    #[serde(default)]
    pub trajectory_duration_s: f64,
    /// Durations of PreGrasp, Approach, Squeeze, Carry, Release, Retreat as timed (s).
    #[serde(default)]
    pub phase_durations_s: [f64; 6],
    /// Each phase's timed over requested duration (1: as asked).
    #[serde(default)]
    pub phase_stretch: [f64; 6],
    /// Start until the parcel is released at the place and both fingertips are out of contact
    /// (s); `None` if the episode failed or never got there.
    #[serde(default)]
    pub cycle_time_s: Option<f64>,
    /// 3600 / `cycle_time_s`.
    #[serde(default)]
    pub picks_per_hour: Option<f64>,
    /// Each arm's tool pitch and yaw as the plan chose them (rad; `[arm][pitch, yaw]`): the
    /// configured pitch, another for reach or conditioning, a yaw toward the push for reach.
    #[serde(default)]
    pub tool_aim_rad: Option<[[f64; 2]; 2]>,
}

impl Summary {
    /// The largest |q̇|/limit over both arms' joints and the episode (1: at the datasheet limit).
    pub fn max_velocity_ratio(&self) -> f64 {
        let limits = velocity_limits();
        self.max_joint_velocity_rad_s.iter().flat_map(|arm| arm.iter().zip(&limits).map(|(v, l)| v / l)).fold(0.0, f64::max)
    }
}

/// The world's values that the controller has beliefs about.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub mu: f64,
    /// Torsional friction μ_t (m).
    pub mu_torsion_m: f64,
    pub parcel_size_m: [f64; 3],
    pub parcel_mass_kg: f64,
    pub parcel_com_offset_m: [f64; 3],
}

/// The controller's beliefs about the world.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Belief {
    pub mu: f64,
    /// Torsional friction μ_t (m).
    pub mu_torsion_m: f64,
    pub parcel_size_m: [f64; 3],
    /// The mass the squeeze (eq. 3.4) assumes until the estimate is trusted (kg).
    pub squeeze_mass_kg: f64,
    /// The parcel-pose sensor the observer is tuned for.
    #[serde(default)]
    pub perception: controller_fmu::control::observer::PerceptionParams,
}

/// Why an episode failed, as the master sees it: the controller's own verdict, the cabinet's
/// velocity stop, or time running out before the controller was done.
#[derive(Clone, Debug, PartialEq)]
pub enum EpisodeFailure {
    Controller(Failure),
    VelocityLimit(VelocityStop),
    Incomplete,
}

impl EpisodeFailure {
    /// Snake-case name (the summary's `failure`).
    pub fn name(&self) -> &'static str {
        match self {
            EpisodeFailure::Controller(f) => f.name(),
            EpisodeFailure::VelocityLimit(_) => "velocity_limit",
            EpisodeFailure::Incomplete => "incomplete",
        }
    }
}

/// An episode's record.
pub struct Episode {
    pub samples: Vec<Sample>,
    pub summary: Summary,
}

thread_local! {
    /// A sample buffer handed back by [`recycle`], for the next episode on this thread to fill.
    static SAMPLE_BUFFER: std::cell::RefCell<Vec<Sample>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Hand `episode`'s sample buffer to the next [`run_episode`] on this thread. A campaign's record
/// of a few MB is otherwise mapped fresh by the allocator for every episode and faulted in page
/// by page: 1 100 faults an episode (`thesis`, fast; `/usr/bin/time -v`).
pub fn recycle(episode: Episode) {
    let mut samples = episode.samples;
    samples.clear();
    let _ = SAMPLE_BUFFER.try_with(|b| {
        let mut kept = b.borrow_mut();
        if samples.capacity() > kept.capacity() {
            *kept = samples;
        }
    });
}

/// How long past its planned end an episode runs on until the controller is done (s), besides
/// what its regrasps add: the speed governor slows a carry, the set-down of a turned or
/// sagging parcel lengthens the release (up to about 2 s), the retreat's re-timing lengthens a
/// retreat. At 3 s, 18 of 2000 `warehouse-limits-report` episodes were cut off still
/// retreating.
pub const LATE_GRACE_S: f64 = 8.0;

/// Run one episode of `scenario` against `plant` with `backend`.
///
/// # Errors
/// If the plant refuses the scene or a step, or the backend refuses a step.
pub fn run_episode(plant: &mut dyn Plant, backend: &mut dyn ControllerBackend, scenario: &Scenario) -> Result<Episode> {
    plant.reset(&scenario.scene).context("plant reset")?;
    // The wall time of the loop alone: the scene's compilation at reset is not stepping.
    let wall = Instant::now();
    let h = scenario.controller.control_step;
    let planned = match backend.controller() {
        Some(c) if *c.params() == scenario.controller => Some(scenario.timing_of(c)),
        _ => scenario.planned_timing(),
    };
    let steps = (scenario.duration_of(planned.as_ref()) / h).ceil() as usize;
    // The controller slows its carry near a joint's speed limit and lengthens its retreat if the
    // release left a tool where the planned one would break a limit: up to `LATE_GRACE_S` more.
    let late_steps = ((LATE_GRACE_S + scenario.controller.schedule.regrasp_allowance()) / h).ceil() as usize;
    let mut samples = SAMPLE_BUFFER.try_with(|b| std::mem::take(&mut *b.borrow_mut())).unwrap_or_default();
    samples.reserve(steps + 1);
    let mut outputs = Outputs::default();
    let mut sensor_model = SensorModel::new(&scenario.sensors, h);
    let limits = velocity_limits();
    let mut stop = None;
    for k in 0.. {
        if k > steps && !(!matches!(outputs.phase, Phase::Done | Phase::Failed) && k <= steps + late_steps) {
            break;
        }
        let sensors = plant.sense();
        let inputs = sensor_model.inputs(&sensors);
        backend.step(&inputs, h, &mut outputs).context("controller step")?;
        if scenario.limits == LimitMode::Enforce {
            stop = first_velocity_violation(&sensors.qd, &limits, sensors.time).map(|s| VelocityStop { phase: outputs.phase.name().into(), ..s });
        }
        samples.push(Sample { inputs, outputs, sensors });
        if stop.is_some() || outputs.failure.is_some() {
            break;
        }
        plant.apply(&Actuation { tau: outputs.tau });
        plant.step(h).with_context(|| format!("plant step at t = {:.4} s", inputs.time))?;
    }
    let summary = summarize(&samples, scenario, planned.as_ref(), stop, wall.elapsed().as_secs_f64());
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

// Measured against the plant's truth (`sensors`), not what the sensor model let the controller see.
fn summarize(samples: &[Sample], scenario: &Scenario, planned: Option<&PlannedTiming>, stop: Option<VelocityStop>, wall_time_s: f64) -> Summary {
    let first = samples.first().expect("an episode has at least one sample");
    let last = samples.last().expect("an episode has at least one sample");
    let place = scenario.controller.trajectory.place;
    let final_error = dist(&last.sensors.parcel_position, &place);
    let reached_done = last.outputs.phase == Phase::Done;
    let failure = match (&stop, last.outputs.failure) {
        (Some(s), _) => Some(EpisodeFailure::VelocityLimit(s.clone())),
        (None, Some(f)) => Some(EpisodeFailure::Controller(f)),
        (None, None) => (!reached_done).then_some(EpisodeFailure::Incomplete),
    };
    let limits = velocity_limits();
    let overspeed = stop.clone().or_else(|| samples.iter().find_map(|s| first_velocity_violation(&s.sensors.qd, &limits, s.sensors.time)));
    let placement = Placement::measure(&first.sensors, &last.sensors, &place);
    let course = Course {
        failure: failure.as_ref().map(|f| (f.name(), failure_detail(f, samples, scenario, final_error))),
        first_overspeed: overspeed.as_ref(),
        final_error_m: final_error,
        place_tolerance_m: scenario.controller.failure.place_tolerance,
    };
    let verdicts = judge(&course, &placement, &CellBounds::DEFAULT);
    let verdict = verdicts.get(scenario.criterion).clone();

    let carry: Vec<&Sample> = samples.iter().filter(|s| s.outputs.phase == Phase::Carry).collect();
    let mse = mean(carry.iter().map(|s| dist(&s.sensors.parcel_position, &s.outputs.parcel_desired).powi(2)));
    let middle = if carry.len() >= 4 { &carry[carry.len() / 4..3 * carry.len() / 4] } else { &carry[..] };
    let mass_estimate = mean(middle.iter().map(|s| s.outputs.mass_estimate));
    let force_error = middle
        .iter()
        .flat_map(|s| (0..2).map(|a| (s.sensors.fingertip_normal_force[a] - s.outputs.force_desired[a]).abs() / s.outputs.force_desired[a]))
        .fold(0.0, f64::max);

    let mut max_v = [[0.0f64; 7]; 2];
    let mut max_t = [[0.0f64; 7]; 2];
    for s in samples {
        for a in 0..2 {
            for j in 0..7 {
                max_v[a][j] = max_v[a][j].max(s.sensors.qd[a][j].abs());
                max_t[a][j] = max_t[a][j].max(s.outputs.tau[a][j].abs());
            }
        }
    }
    let exceeds = |m: &[[f64; 7]; 2], lim: &[f64; 7]| m.iter().any(|arm| arm.iter().zip(lim).any(|(v, l)| v > l));
    let sim_time = last.inputs.time;
    let (s, c) = (&scenario.scene, &scenario.controller);
    let durations = planned.map_or([f64::NAN; 6], |t| t.durations);
    let stretch = planned.map_or([f64::NAN; 6], |t| std::array::from_fn(|k| durations[k] / t.requested[k]));
    let released = planned.map_or(f64::INFINITY, |t| t.timeline.released());
    // Released at the place and clear: the first sample after the release with no contact force.
    let cycle_time = if verdicts.thesis.success {
        samples
            .iter()
            .find(|x| x.sensors.time >= released - 1e-9 && matches!(x.outputs.phase, Phase::Retreat | Phase::Done) && x.sensors.fingertip_normal_force.iter().all(|&f| f <= 0.0))
            .map(|x| x.sensors.time)
    } else {
        None
    };
    Summary {
        success: verdict.success,
        failure: verdict.failure().map(str::to_string),
        failure_detail: verdict.detail().map(str::to_string),
        criterion: scenario.criterion,
        verdicts,
        placement,
        final_position_error_m: final_error,
        position_mse_m2: mse,
        mass_true_kg: scenario.scene.parcel_mass,
        mass_estimate_kg: mass_estimate,
        max_slip_m: samples.iter().map(|s| s.outputs.slip).fold(0.0, f64::max),
        max_parcel_spin_rad: max_parcel_spin(&carry),
        regrasps: samples.windows(2).filter(|w| w[1].outputs.phase == Phase::Regrasp && w[0].outputs.phase != Phase::Regrasp).count() as u32,
        max_internal_force_n: samples.iter().map(|s| s.outputs.force_internal).fold(0.0, f64::max),
        max_force_tracking_error_rel: force_error,
        max_joint_velocity_rad_s: max_v,
        max_joint_torque_nm: max_t,
        velocity_limit_exceeded: exceeds(&max_v, &limits),
        torque_limit_exceeded: exceeds(&max_t, &torque_limits()),
        sim_time_s: sim_time,
        wall_time_s,
        real_time_factor: if wall_time_s > 0.0 { sim_time / wall_time_s } else { f64::INFINITY },
        limits: scenario.limits,
        velocity_stop: stop,
        torque_saturated_s: torque_saturation_time(samples.iter().map(|x| &x.sensors.tau_clipped), c.control_step),
        world: World {
            mu: s.mu,
            mu_torsion_m: s.torsional_friction,
            parcel_size_m: s.parcel_size,
            parcel_mass_kg: s.parcel_mass,
            parcel_com_offset_m: s.parcel_com_offset,
        },
        belief: Belief {
            mu: c.force_closure.mu,
            mu_torsion_m: c.force_closure.mu_torsion,
            parcel_size_m: c.parcel_size,
            squeeze_mass_kg: c.squeeze_mass_kg,
            perception: c.perception,
        },
        sensors: scenario.sensors,
        timing: c.trajectory.timing,
        trajectory_duration_s: durations[3],
        phase_durations_s: durations,
        phase_stretch: stretch,
        cycle_time_s: cycle_time,
        picks_per_hour: cycle_time.map(|t| 3600.0 / t),
        tool_aim_rad: planned.map(|t| t.tool_aim),
    }
}

/// What a failure during the episode measured, in words.
fn failure_detail(f: &EpisodeFailure, samples: &[Sample], scenario: &Scenario, final_error: f64) -> String {
    let b = &scenario.controller.failure;
    let at = samples.last().map_or(0.0, |s| s.inputs.time);
    match f {
        EpisodeFailure::VelocityLimit(v) => describe_overspeed(v),
        EpisodeFailure::Controller(Failure::Slipped) => {
            let slip = samples.iter().map(|s| s.outputs.slip).fold(0.0, f64::max);
            format!("slip {:.1} mm > {:.0} mm at t = {at:.3} s", 1e3 * slip, 1e3 * b.max_slip)
        }
        EpisodeFailure::Controller(Failure::Dropped) => format!("more than {:.0} mm below its reference at t = {at:.3} s", 1e3 * b.drop_distance),
        EpisodeFailure::Controller(Failure::MissedTarget) => {
            format!("{:.1} mm from the place > {:.0} mm", 1e3 * final_error, 1e3 * b.place_tolerance)
        }
        EpisodeFailure::Controller(Failure::Unstable) => format!("a non-finite input, model value or torque, or a singular arm, at t = {at:.3} s"),
        EpisodeFailure::Incomplete => format!("the controller had not finished at t = {at:.3} s"),
    }
}

/// Largest turn of the parcel about the grasp axis during the carry, from its measured
/// orientation (the same measure as the controller's spin loop).
fn max_parcel_spin(carry: &[&Sample]) -> f64 {
    let Some(first) = carry.first() else { return 0.0 };
    let reference = first.sensors.parcel_quat;
    carry.iter().map(|s| controller_fmu::control::grip::spin_about_x(&reference, &s.sensors.parcel_quat).abs()).fold(0.0, f64::max)
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}
