//! A saved FMU state (`fmi2FMUstate`) and its serialized form.
//!
//! The serialized form is JSON with a format tag and a version. Inputs, outputs and time are
//! stored as the bit patterns of their `f64`s (outputs may hold NaN, which JSON cannot), the
//! parameters and the controller snapshot as numbers, which serde_json's `float_roundtrip`
//! parses back bit for bit.

use serde::{Deserialize, Serialize};

use crate::control::controller::ControllerSnapshot;
use crate::control::{Failure, Inputs, Outputs, Params, Phase};
use crate::ports::{Causality, PortData, variables};

/// The instance's place in the FMI state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Instantiated = 1,
    InitializationMode = 2,
    StepComplete = 4,
    Terminated = 8,
    Error = 16,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Instantiated => "instantiated",
            Mode::InitializationMode => "initializationMode",
            Mode::StepComplete => "stepComplete",
            Mode::Terminated => "terminated",
            Mode::Error => "error",
        }
    }
}

/// Everything needed to continue from a point: FMI mode, time, variables, controller state.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedState {
    pub mode: Mode,
    pub time: f64,
    pub data: PortData,
    pub controller: Option<ControllerSnapshot>,
}

const FORMAT: &str = "parcel_lift_controller.fmustate";
const VERSION: u32 = 2;

fn bits<const N: usize>(a: [f64; N]) -> [u64; N] {
    a.map(f64::to_bits)
}
fn bits2<const N: usize, const M: usize>(a: [[f64; N]; M]) -> [[u64; N]; M] {
    a.map(bits)
}
fn float<const N: usize>(a: [u64; N]) -> [f64; N] {
    a.map(f64::from_bits)
}
fn float2<const N: usize, const M: usize>(a: [[u64; N]; M]) -> [[f64; N]; M] {
    a.map(float)
}

#[derive(Serialize, Deserialize)]
struct InputsBits {
    time: u64,
    q: [[u64; 7]; 2],
    qd: [[u64; 7]; 2],
    normal_force: [u64; 2],
    parcel_position: [u64; 3],
    parcel_quat: [u64; 4],
}

#[derive(Serialize, Deserialize)]
struct OutputsBits {
    tau: [[u64; 7]; 2],
    tau_feedforward: [[u64; 7]; 2],
    tau_feedback: [[u64; 7]; 2],
    phase: Phase,
    failure: Option<Failure>,
    mass_estimate: u64,
    mass_estimate_arm: [u64; 2],
    mass_estimate_joint: [[u64; 7]; 2],
    force_desired: [u64; 2],
    force_internal: u64,
    force_external: u64,
    parcel_desired: [u64; 3],
    fingertip_position: [[u64; 3]; 2],
    pose_error: [[u64; 6]; 2],
    slip: u64,
    sigma_min: [u64; 2],
}

#[derive(Serialize, Deserialize)]
struct Serialized {
    format: String,
    version: u32,
    mode: Mode,
    time: u64,
    params: Params,
    inputs: InputsBits,
    outputs: OutputsBits,
    controller: Option<ControllerSnapshot>,
}

impl SavedState {
    /// The serialized bytes.
    ///
    /// # Errors
    /// A message if a parameter or the controller state is not finite (JSON has no NaN).
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let (i, o) = (&self.data.inputs, &self.data.outputs);
        let s = Serialized {
            format: FORMAT.into(),
            version: VERSION,
            mode: self.mode,
            time: self.time.to_bits(),
            params: self.data.params,
            inputs: InputsBits {
                time: i.time.to_bits(),
                q: bits2(i.q),
                qd: bits2(i.qd),
                normal_force: bits(i.normal_force),
                parcel_position: bits(i.parcel_position),
                parcel_quat: bits(i.parcel_quat),
            },
            outputs: OutputsBits {
                tau: bits2(o.tau),
                tau_feedforward: bits2(o.tau_feedforward),
                tau_feedback: bits2(o.tau_feedback),
                phase: o.phase,
                failure: o.failure,
                mass_estimate: o.mass_estimate.to_bits(),
                mass_estimate_arm: bits(o.mass_estimate_arm),
                mass_estimate_joint: bits2(o.mass_estimate_joint),
                force_desired: bits(o.force_desired),
                force_internal: o.force_internal.to_bits(),
                force_external: o.force_external.to_bits(),
                parcel_desired: bits(o.parcel_desired),
                fingertip_position: bits2(o.fingertip_position),
                pose_error: bits2(o.pose_error),
                slip: o.slip.to_bits(),
                sigma_min: bits(o.sigma_min),
            },
            controller: self.controller,
        };
        // serde_json writes a non-finite f64 as null, which would not read back.
        if let Some(v) = variables().iter().find(|v| v.causality() == Causality::Parameter && v.get_real(&self.data).is_some_and(|x| !x.is_finite())) {
            return Err(format!("cannot serialize the FMU state: parameter {} is not finite", v.name));
        }
        if self.controller.as_ref().is_some_and(|c| !snapshot_is_finite(c)) {
            return Err("cannot serialize the FMU state: the controller state is not finite".into());
        }
        serde_json::to_vec(&s).map_err(|e| format!("cannot serialize the FMU state: {e}"))
    }

    /// The state of serialized `bytes`.
    ///
    /// # Errors
    /// A message if the bytes are not an FMU state of this format and version.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let s: Serialized = serde_json::from_slice(bytes).map_err(|e| format!("not a serialized {FORMAT}: {e}"))?;
        if s.format != FORMAT || s.version != VERSION {
            return Err(format!("serialized state is {} version {}, expected {FORMAT} version {VERSION}", s.format, s.version));
        }
        let (i, o) = (s.inputs, s.outputs);
        let inputs = Inputs {
            time: f64::from_bits(i.time),
            q: float2(i.q),
            qd: float2(i.qd),
            normal_force: float(i.normal_force),
            parcel_position: float(i.parcel_position),
            parcel_quat: float(i.parcel_quat),
        };
        let outputs = Outputs {
            tau: float2(o.tau),
            tau_feedforward: float2(o.tau_feedforward),
            tau_feedback: float2(o.tau_feedback),
            phase: o.phase,
            failure: o.failure,
            mass_estimate: f64::from_bits(o.mass_estimate),
            mass_estimate_arm: float(o.mass_estimate_arm),
            mass_estimate_joint: float2(o.mass_estimate_joint),
            force_desired: float(o.force_desired),
            force_internal: f64::from_bits(o.force_internal),
            force_external: f64::from_bits(o.force_external),
            parcel_desired: float(o.parcel_desired),
            fingertip_position: float2(o.fingertip_position),
            pose_error: float2(o.pose_error),
            slip: f64::from_bits(o.slip),
            sigma_min: float(o.sigma_min),
        };
        Ok(Self { mode: s.mode, time: f64::from_bits(s.time), data: PortData { params: s.params, inputs, outputs }, controller: s.controller })
    }
}

fn snapshot_is_finite(c: &ControllerSnapshot) -> bool {
    let arms = c.arms.iter().all(|a| {
        a.pose_integral
            .iter()
            .chain([&a.force_integral])
            .chain(&a.segment_start)
            .chain(&a.carry_offset)
            .chain(&a.carry_rotation)
            .chain(&a.start_q)
            .chain(&a.last_tau)
            .chain(&a.last_qd)
            .chain(&a.last_tip_velocity)
            .all(|x| x.is_finite())
    });
    let g = &c.grip;
    let grip = g.reference.iter().chain([&g.last_spin, &g.integral, &g.moment_demand, &g.moment, &g.last_slip, &g.slip_force]);
    arms && c.mass_estimate_arm.iter().chain(&c.lift_slip_ref).chain(grip).all(|x| x.is_finite())
}
