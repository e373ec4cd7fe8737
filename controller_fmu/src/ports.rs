//! The FMU's variables, declared once: name, causality, variability, unit, description and
//! where the value lives in [`Params`], [`Inputs`] or [`Outputs`]. Both `modelDescription.xml`
//! ([`crate::fmi2::model_description`]) and the value-reference dispatch of
//! `fmi2Get*`/`fmi2Set*` are generated from [`PORTS`]; nothing is listed twice.
//!
//! This is Drake's `LeafSystem` idea: a [`Port`] is a typed, possibly vector-valued port;
//! [`variables`] flattens it into FMI scalar variables `name[1]`…`name[n]` (structured naming,
//! 1-based), numbered in table order: the value reference of a variable is its position in
//! [`variables`]. Parameter names are the serde paths of [`Params`] (`hybrid.kfi`,
//! `trajectory.pick[2]`), so a TOML scenario and the FMU use the same names.
//!
//! Start values are not written here: they are read through the getters from
//! [`PortData::default`], i.e. from [`Params::default`] and [`start_inputs`].

use std::sync::OnceLock;

use crate::control::estimator::EstimateCombination;
use crate::control::force_closure::Eq34Form;
use crate::control::{ChainMode, Failure, Inputs, Outputs, Params, Phase, SqueezeMass, TimingMode};

/// Everything the FMU's variables read and write: the parameters, the latest inputs and the
/// latest outputs of the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PortData {
    pub params: Params,
    pub inputs: Inputs,
    pub outputs: Outputs,
}

impl PortData {
    /// `params`, the [`start_inputs`] for them, and zero outputs.
    pub fn new(params: Params) -> Self {
        Self { params, inputs: start_inputs(&params), outputs: Outputs::default() }
    }
}

impl Default for PortData {
    fn default() -> Self {
        Self::new(Params::default())
    }
}

/// The inputs' start values: arms at rest at q = 0 (upright), no contact force, the parcel
/// at rest at the pick position with the identity orientation.
pub fn start_inputs(params: &Params) -> Inputs {
    Inputs { parcel_position: params.trajectory.pick, parcel_quat: [1.0, 0.0, 0.0, 0.0], ..Inputs::default() }
}

pub use fmi2_shell::{Causality, RealPlace, Shape, Variability};

/// How to read and write one port's element in [`PortData`].
pub type Access = fmi2_shell::Access<PortData>;
/// One port of the controller.
pub type Port = fmi2_shell::Port<PortData>;
/// One FMI scalar variable of the controller.
pub type Variable = fmi2_shell::Variable<PortData>;
/// Real variables of the controller, copied in one pass.
pub type RealSlots = fmi2_shell::RealSlots<PortData>;

const SCALAR: Shape = Shape::Scalar;
const JOINTS: Shape = Shape::Array(&["A1", "A2", "A3", "A4", "A5", "A6", "A7"]);
const XYZ: Shape = Shape::Array(&["x", "y", "z"]);
/// Twist order `[ω; v]`.
const TWIST: Shape = Shape::Array(&["ω_x", "ω_y", "ω_z", "v_x", "v_y", "v_z"]);
const QUAT: Shape = Shape::Array(&["w", "x", "y", "z"]);

/// Units: name and SI base-unit exponents (kg, m, s, rad).
pub const UNITS: &[(&str, [i32; 4])] = &[
    ("m", [0, 1, 0, 0]),
    ("m/s", [0, 1, -1, 0]),
    ("rad", [0, 0, 0, 1]),
    ("rad/s", [0, 0, -1, 1]),
    ("N", [1, 1, -2, 0]),
    ("N.m", [1, 2, -2, 0]),
    ("N.s", [1, 1, -1, 0]),
    ("N.s/m", [1, 0, -1, 0]),
    ("N.m/kg", [0, 2, -2, 0]),
    ("kg", [1, 0, 0, 0]),
    ("s", [0, 0, 1, 0]),
    ("m/s2", [0, 1, -2, 0]),
    ("1/s", [0, 0, -1, 0]),
    ("1/s2", [0, 0, -2, 0]),
    ("1/s3", [0, 0, -3, 0]),
    ("rad/s2", [0, 0, -2, 1]),
    ("rad/s3", [0, 0, -3, 1]),
    ("N/s", [1, 1, -3, 0]),
];

macro_rules! real {
    (param $name:literal, $shape:expr, $unit:expr, $desc:expr, |$d:ident, $k:tt| $place:expr) => {
        real!(@ Parameter Fixed $name, $shape, $unit, $desc, Some(|$d: &mut PortData, $k: usize, v: f64| $place = v), |$d, $k| $place)
    };
    (input $name:literal, $shape:expr, $unit:expr, $desc:expr, |$d:ident, $k:tt| $place:expr) => {
        real!(@ Input Continuous $name, $shape, $unit, $desc, Some(|$d: &mut PortData, $k: usize, v: f64| $place = v), |$d, $k| $place)
    };
    (output $name:literal, $shape:expr, $unit:expr, $desc:expr, |$d:ident, $k:tt| $place:expr) => {
        real!(@ Output Discrete $name, $shape, $unit, $desc, Some(|$d: &mut PortData, $k: usize, v: f64| $place = v), |$d, $k| $place)
    };
    (@ $c:ident $v:ident $name:literal, $shape:expr, $unit:expr, $desc:expr, $set:expr, |$d:ident, $k:tt| $place:expr) => {
        Port {
            name: $name,
            shape: $shape,
            causality: Causality::$c,
            variability: Variability::$v,
            unit: $unit,
            description: $desc,
            // SAFETY: the macros' places are paths of fields and array elements of PortData.
            access: Access::Real { get: |$d: &PortData, $k: usize| $place, set: $set, place: Some(unsafe { RealPlace::new(|$d: &PortData, $k: usize| &raw const $place) }) },
        }
    };
}

macro_rules! boolean {
    (param $name:literal, $shape:expr, $desc:expr, |$d:ident, $k:tt| $place:expr) => {
        Port {
            name: $name,
            shape: $shape,
            causality: Causality::Parameter,
            variability: Variability::Fixed,
            unit: None,
            description: $desc,
            access: Access::Boolean {
                get: |$d: &PortData, $k: usize| $place,
                set: Some(|$d: &mut PortData, $k: usize, v: bool| $place = v),
            },
        }
    };
}

/// An enum parameter as an Integer: the code of a variant is its position in `[$variant, …]`.
macro_rules! enum_param {
    ($name:literal, $desc:expr, |$d:ident| $place:expr, [$($variant:expr),+ $(,)?]) => {
        Port {
            name: $name,
            shape: SCALAR,
            causality: Causality::Parameter,
            variability: Variability::Fixed,
            unit: None,
            description: $desc,
            access: Access::Integer {
                get: |$d: &PortData, _: usize| [$($variant),+].iter().position(|x| *x == $place).unwrap_or(0) as i32,
                set: Some(|$d: &mut PortData, _: usize, v: i32| {
                    match usize::try_from(v).ok().and_then(|i| [$($variant),+].get(i).copied()) {
                        Some(x) => {
                            $place = x;
                            true
                        }
                        None => false,
                    }
                }),
                min: 0,
                max: [$($variant),+].len() as i32 - 1,
            },
        }
    };
}

/// Every port of the FMU, in value-reference order.
#[rustfmt::skip]
pub static PORTS: &[Port] = &[
    // ---- inputs: the plant's sensors (time is the communication point) ----
    real!(input "arm1.q", JOINTS, Some("rad"), "Joint positions of arm 1 (at -x, pushing +x)", |d, k| d.inputs.q[0][k]),
    real!(input "arm2.q", JOINTS, Some("rad"), "Joint positions of arm 2 (at +x, pushing -x)", |d, k| d.inputs.q[1][k]),
    real!(input "arm1.qd", JOINTS, Some("rad/s"), "Joint velocities of arm 1", |d, k| d.inputs.qd[0][k]),
    real!(input "arm2.qd", JOINTS, Some("rad/s"), "Joint velocities of arm 2", |d, k| d.inputs.qd[1][k]),
    real!(input "arm1.normal_force", SCALAR, Some("N"), "Normal force at arm 1's fingertip (>= 0)", |d, _| d.inputs.normal_force[0]),
    real!(input "arm2.normal_force", SCALAR, Some("N"), "Normal force at arm 2's fingertip (>= 0)", |d, _| d.inputs.normal_force[1]),
    real!(input "parcel.position", XYZ, Some("m"), "Parcel centre, world frame", |d, k| d.inputs.parcel_position[k]),
    real!(input "parcel.quat", QUAT, None, "Parcel orientation, unit quaternion [w, x, y, z]", |d, k| d.inputs.parcel_quat[k]),

    // ---- outputs ----
    real!(output "arm1.tau", JOINTS, Some("N.m"), "Joint torques of arm 1, to hold over the step", |d, k| d.outputs.tau[0][k]),
    real!(output "arm2.tau", JOINTS, Some("N.m"), "Joint torques of arm 2, to hold over the step", |d, k| d.outputs.tau[1][k]),
    real!(output "arm1.tau_feedforward", JOINTS, Some("N.m"), "Feedforward part of arm 1's torques", |d, k| d.outputs.tau_feedforward[0][k]),
    real!(output "arm2.tau_feedforward", JOINTS, Some("N.m"), "Feedforward part of arm 2's torques", |d, k| d.outputs.tau_feedforward[1][k]),
    real!(output "arm1.tau_feedback", JOINTS, Some("N.m"), "Feedback part of arm 1's torques", |d, k| d.outputs.tau_feedback[0][k]),
    real!(output "arm2.tau_feedback", JOINTS, Some("N.m"), "Feedback part of arm 2's torques", |d, k| d.outputs.tau_feedback[1][k]),
    Port {
        name: "phase",
        shape: SCALAR,
        causality: Causality::Output,
        variability: Variability::Discrete,
        unit: None,
        description: "Phase: 0 pre_grasp, 1 approach, 2 squeeze, 3 carry, 4 release, 5 retreat, 6 done, 7 failed, 8 regrasp",
        access: Access::Integer {
            get: |d, _| i32::from(d.outputs.phase.code()),
            set: Some(|d, _, v| match usize::try_from(v).ok().and_then(|i| Phase::ALL.get(i)) {
                Some(p) => {
                    d.outputs.phase = *p;
                    true
                }
                None => false,
            }),
            min: 0,
            max: 8,
        },
    },
    Port {
        name: "failure_code",
        shape: SCALAR,
        causality: Causality::Output,
        variability: Variability::Discrete,
        unit: None,
        description: "Why the episode failed: 0 none, 1 dropped, 2 slipped, 3 missed_target, 4 unstable",
        access: Access::Integer {
            get: |d, _| d.outputs.failure.map_or(0, |f| f as i32),
            // Code 0 is no failure, code k the k-th of Failure::ALL.
            set: Some(|d, _, v| match usize::try_from(v).ok().filter(|&k| k <= Failure::ALL.len()) {
                Some(k) => {
                    d.outputs.failure = k.checked_sub(1).map(|i| Failure::ALL[i]);
                    true
                }
                None => false,
            }),
            min: 0,
            max: 4,
        },
    },
    real!(output "mass_estimate", SCALAR, Some("kg"), "Estimated parcel mass, the sum of both arms' estimates", |d, _| d.outputs.mass_estimate),
    real!(output "arm1.mass_estimate", SCALAR, Some("kg"), "Arm 1's filtered estimate of the mass it carries", |d, _| d.outputs.mass_estimate_arm[0]),
    real!(output "arm2.mass_estimate", SCALAR, Some("kg"), "Arm 2's filtered estimate of the mass it carries", |d, _| d.outputs.mass_estimate_arm[1]),
    real!(output "arm1.mass_estimate_joint", JOINTS, Some("kg"), "Arm 1's latest per-joint mass samples r_i/phi_i (NaN where phi_i = 0)", |d, k| d.outputs.mass_estimate_joint[0][k]),
    real!(output "arm2.mass_estimate_joint", JOINTS, Some("kg"), "Arm 2's latest per-joint mass samples r_i/phi_i (NaN where phi_i = 0)", |d, k| d.outputs.mass_estimate_joint[1][k]),
    real!(output "arm1.force_desired", SCALAR, Some("N"), "Desired push force of arm 1", |d, _| d.outputs.force_desired[0]),
    real!(output "arm2.force_desired", SCALAR, Some("N"), "Desired push force of arm 2", |d, _| d.outputs.force_desired[1]),
    real!(output "force_internal", SCALAR, Some("N"), "Required internal (squeeze) force, eq. 3.4", |d, _| d.outputs.force_internal),
    real!(output "force_external", SCALAR, Some("N"), "Desired external force along x, eq. 3.6", |d, _| d.outputs.force_external),
    real!(output "parcel.position_desired", XYZ, Some("m"), "Desired parcel position, world frame", |d, k| d.outputs.parcel_desired[k]),
    real!(output "arm1.fingertip_position", XYZ, Some("m"), "Arm 1's fingertip centre from the model's kinematics, world frame", |d, k| d.outputs.fingertip_position[0][k]),
    real!(output "arm2.fingertip_position", XYZ, Some("m"), "Arm 2's fingertip centre from the model's kinematics, world frame", |d, k| d.outputs.fingertip_position[1][k]),
    real!(output "arm1.pose_error", TWIST, None, "Arm 1's pose error X_e in twist order [ω; v] (rad, m)", |d, k| d.outputs.pose_error[0][k]),
    real!(output "arm2.pose_error", TWIST, None, "Arm 2's pose error X_e in twist order [ω; v] (rad, m)", |d, k| d.outputs.pose_error[1][k]),
    real!(output "slip", SCALAR, Some("m"), "Slip of the parcel relative to the fingertips since lift-off", |d, _| d.outputs.slip),
    real!(output "arm1.sigma_min", SCALAR, None, "Smallest singular value of arm 1's task Jacobian", |d, _| d.outputs.sigma_min[0]),
    real!(output "arm2.sigma_min", SCALAR, None, "Smallest singular value of arm 2's task Jacobian", |d, _| d.outputs.sigma_min[1]),

    // ---- parameters (serde paths of Params) ----
    enum_param!("chain", "Joints of the task-space controller: 0 locked_a3 (A3 held at 0, the thesis's 6-DoF arm), 1 full7 (all seven, null-space posture task)",
        |d| d.params.chain, [ChainMode::LockedA3, ChainMode::Full7]),
    boolean!(param "coriolis", SCALAR, "Include Coriolis and centrifugal torques in the model (the thesis drops them)", |d, _| d.params.coriolis),
    real!(param "gravity", XYZ, Some("m/s2"), "Gravity, world frame", |d, k| d.params.gravity[k]),
    real!(param "base_half_spacing", SCALAR, Some("m"), "Arm 1's base at (-d, 0, 0), arm 2's at (+d, 0, 0) turned by pi about z", |d, _| d.params.base_half_spacing),
    real!(param "parcel_size", XYZ, Some("m"), "Parcel size", |d, k| d.params.parcel_size[k]),
    real!(param "parcel_yaw", SCALAR, Some("rad"), "The parcel's turn about the vertical on the floor (within ±π/4), as perception sees it", |d, _| d.params.parcel_yaw),
    boolean!(param "grasp_along_yaw", SCALAR, "Push along the turned x faces' normal (the grasp axis turned from world x by parcel_yaw); false: along world x", |d, _| d.params.grasp_along_yaw),
    real!(param "fingertip_radius", SCALAR, Some("m"), "Fingertip sphere radius", |d, _| d.params.fingertip_radius),
    real!(param "tool_pitch", SCALAR, Some("rad"), "Downward pitch of the tool axis from the horizontal", |d, _| d.params.tool_pitch),
    real!(param "min_carry_sigma", SCALAR, None, "The fixed timing's tool aim: the first that keeps the durations with the carry's smallest Jacobian singular value at least this, else the best conditioned (0: the first)", |d, _| d.params.min_carry_sigma),
    real!(param "fallback_x_settle", SCALAR, None, "trajectory.x_settle tried when no tool aim reaches with the configured carry (0: never)", |d, _| d.params.fallback_x_settle),
    real!(param "max_tool_yaw", SCALAR, Some("rad"), "How far the tool may turn from the base's plane toward the push when no pitch in that plane reaches (0: never)", |d, _| d.params.max_tool_yaw),
    real!(param "force_closure.mu", SCALAR, None, "Coulomb friction coefficient between fingertip and parcel (> 0)", |d, _| d.params.force_closure.mu),
    real!(param "force_closure.safety", SCALAR, None, "Safety factor s >= 1 on the load (eq. 3.4)", |d, _| d.params.force_closure.safety),
    enum_param!("force_closure.eq34", "Form of eq. 3.4: 0 physics (f_i = s load / mu), 1 thesis as printed (f_i = mu s load)",
        |d| d.params.force_closure.eq34, [Eq34Form::Physics, Eq34Form::Thesis]),
    real!(param "force_closure.kp_x", SCALAR, Some("1/s2"), "Proportional gain of the x position loop (eq. 3.6)", |d, _| d.params.force_closure.kp_x),
    real!(param "force_closure.kd_x", SCALAR, Some("1/s"), "Derivative gain of the x position loop (eq. 3.6)", |d, _| d.params.force_closure.kd_x),
    real!(param "force_closure.mu_torsion", SCALAR, Some("m"), "Torsional friction coefficient between fingertip and parcel: a contact holds at most mu_torsion times its normal force about its normal", |d, _| d.params.force_closure.mu_torsion),
    real!(param "force_closure.spin_bandwidth", SCALAR, Some("rad/s"), "Bandwidth of the loop that holds the parcel's orientation about the grasp axis through torsional friction (0: off)", |d, _| d.params.force_closure.spin_bandwidth),
    real!(param "force_closure.wrist_level_rate", SCALAR, Some("1/s"), "Rate at which the tools' orientation target turns about the grasp axis against the parcel's turn, levelling it (0: fixed target)", |d, _| d.params.force_closure.wrist_level_rate),
    real!(param "force_closure.yaw_level_rate", SCALAR, Some("1/s"), "Rate at which the line between the fingertips turns about the vertical against the parcel's yaw away from its yaw on the floor (0: the line keeps its heading)", |d, _| d.params.force_closure.yaw_level_rate),
    real!(param "force_closure.pitch_level_rate", SCALAR, Some("1/s"), "Rate at which the line between the fingertips tilts about world y against the parcel's pitch, levelling a parcel whose heavier side hangs (0: level line)", |d, _| d.params.force_closure.pitch_level_rate),
    real!(param "force_closure.max_internal_force", SCALAR, Some("N"), "Upper bound of the internal force the torsional requirement or slip may demand (each fingertip pushes half)", |d, _| d.params.force_closure.max_internal_force),
    real!(param "force_closure.slip_onset", SCALAR, Some("m"), "Slip between the fingertips since lift-off beyond which the parcel counts as sliding", |d, _| d.params.force_closure.slip_onset),
    real!(param "force_closure.slip_speed", SCALAR, Some("m/s"), "Slip speed above which the parcel counts as sliding", |d, _| d.params.force_closure.slip_speed),
    real!(param "force_closure.slip_time", SCALAR, Some("s"), "Time constant of the squeeze's growth toward safety times itself while the parcel slides", |d, _| d.params.force_closure.slip_time),
    real!(param "force_closure.torsion_hold_time", SCALAR, Some("s"), "Time constant over which the squeeze keeps the spin loop's torsional demand as it falls (0: this step's demand alone)", |d, _| d.params.force_closure.torsion_hold_time),
    boolean!(param "force_closure.release_x_loop", SCALAR, "Run the x position loop (eq. 3.6) on through the release toward the place, faded with the squeeze", |d, _| d.params.force_closure.release_x_loop),
    boolean!(param "force_closure.push_between_tips", SCALAR, "Each fingertip pushes toward the other, along the line between them, while it holds the parcel, instead of along the fixed grasp axis", |d, _| d.params.force_closure.push_between_tips),
    enum_param!("squeeze_mass", "Mass in the squeeze law: 0 fixed (squeeze_mass_kg), 1 estimate_plus_margin (the estimate times 1 + squeeze_margin once trusted)",
        |d| d.params.squeeze_mass, [SqueezeMass::Fixed, SqueezeMass::EstimatePlusMargin]),
    real!(param "squeeze_mass_kg", SCALAR, Some("kg"), "Fixed squeeze mass; also the x-force mass of the non-adaptive controller", |d, _| d.params.squeeze_mass_kg),
    real!(param "squeeze_margin", SCALAR, None, "Relative margin on the estimate with squeeze_mass = 1", |d, _| d.params.squeeze_margin),
    real!(param "hybrid.kp", TWIST, Some("1/s2"), "Hybrid K_p, gain vector in twist order [ω; v] (orientation first)", |d, k| d.params.hybrid.kp[k]),
    real!(param "hybrid.ki", TWIST, Some("1/s3"), "Hybrid K_i, gain vector in twist order [ω; v] (orientation first)", |d, k| d.params.hybrid.ki[k]),
    real!(param "hybrid.kd", TWIST, Some("1/s"), "Hybrid K_d, gain vector in twist order [ω; v] (orientation first)", |d, k| d.params.hybrid.kd[k]),
    real!(param "hybrid.kfp", SCALAR, None, "Proportional force gain K_fp", |d, _| d.params.hybrid.kfp),
    real!(param "hybrid.kfi", SCALAR, Some("1/s"), "Integral force gain K_fi", |d, _| d.params.hybrid.kfi),
    real!(param "hybrid.force_damping", SCALAR, Some("N.s/m"), "Damping of the fingertip velocity along the push, inside the force part", |d, _| d.params.hybrid.force_damping),
    real!(param "hybrid.integral_limit", SCALAR, None, "Bound on each component of the pose-error integral (rad.s or m.s)", |d, _| d.params.hybrid.integral_limit),
    real!(param "hybrid.force_integral_limit", SCALAR, Some("N.s"), "Bound on the force-error integral", |d, _| d.params.hybrid.force_integral_limit),
    real!(param "hybrid.a3_hold_ratio", SCALAR, None, "Bound on the A3 hold's gain as a multiple of A3's inertia with the chain's joints free (0: scaled by M33 alone)", |d, _| d.params.hybrid.a3_hold_ratio),
    boolean!(param "hybrid.a3_contact_reaction", SCALAR, "The A3 hold's feedforward carries A3's share of the fingertip's measured push, which the chain's acceleration leaves out", |d, _| d.params.hybrid.a3_contact_reaction),
    boolean!(param "hybrid.unilateral_force", SCALAR, "The force integral may take the push back to zero but never pull the fingertip off the face", |d, _| d.params.hybrid.unilateral_force),
    real!(param "joint.kp", SCALAR, Some("1/s2"), "Joint-space K_p (acceleration level)", |d, _| d.params.joint.kp),
    real!(param "joint.kd", SCALAR, Some("1/s"), "Joint-space K_d (acceleration level)", |d, _| d.params.joint.kd),
    real!(param "trajectory.pick", XYZ, Some("m"), "Parcel centre at pick, world frame", |d, k| d.params.trajectory.pick[k]),
    real!(param "trajectory.place", XYZ, Some("m"), "Parcel centre at place, world frame", |d, k| d.params.trajectory.place[k]),
    real!(param "trajectory.lift_height", SCALAR, Some("m"), "Peak lift above the straight pick-place line", |d, _| d.params.trajectory.lift_height),
    real!(param "trajectory.duration", SCALAR, Some("s"), "Duration of the pick-to-place motion", |d, _| d.params.trajectory.duration),
    real!(param "trajectory.sine_x_amplitude", SCALAR, Some("m"), "Amplitude of the optional sine in x (0: none)", |d, _| d.params.trajectory.sine_x_amplitude),
    real!(param "trajectory.sine_x_periods", SCALAR, None, "Number of full sine periods in x over the path", |d, _| d.params.trajectory.sine_x_periods),
    real!(param "trajectory.x_settle", SCALAR, None, "Path parameter by which the parcel reaches the place's x (1: the straight line)", |d, _| d.params.trajectory.x_settle),
    enum_param!("trajectory.timing", "Timing of the phases inside the limits: 0 fixed (the durations asked for, stretched as little as the limits need), 1 fastest (time-optimal along the planned paths)",
        |d| d.params.trajectory.timing, [TimingMode::Fixed, TimingMode::Fastest]),
    boolean!(param "estimator.adaptive", SCALAR, "Use the mass estimate in the model and the x force (eqs. 3.40-3.41)", |d, _| d.params.estimator.adaptive),
    boolean!(param "estimator.joints", JOINTS, "Joints whose mass samples the estimator uses", |d, k| d.params.estimator.joints[k]),
    real!(param "estimator.filter_gain", SCALAR, None, "Estimator filter gain per control step, in [0, 1] (eq. 3.39)", |d, _| d.params.estimator.filter_gain),
    enum_param!("estimator.combination", "How the selected joints' samples are combined: 0 mean (the thesis), 1 least_squares",
        |d| d.params.estimator.combination, [EstimateCombination::Mean, EstimateCombination::LeastSquares]),
    real!(param "estimator.prior_mass_kg", SCALAR, Some("kg"), "The mass estimate at lift-off, from which the filter adapts (the thesis: 0)", |d, _| d.params.estimator.prior_mass_kg),
    real!(param "estimator.min_regressor", SCALAR, Some("N.m/kg"), "A joint whose regressor is below this is skipped", |d, _| d.params.estimator.min_regressor),
    boolean!(param "estimator.payload_inertia", SCALAR, "Put the estimated payload into the mass matrix too (eq. 3.40)", |d, _| d.params.estimator.payload_inertia),
    boolean!(param "estimator.vertical_payload_inertia", SCALAR, "Without payload_inertia, put the estimated payload into the mass matrix along the vertical alone", |d, _| d.params.estimator.vertical_payload_inertia),
    real!(param "schedule.pregrasp_duration", SCALAR, Some("s"), "Joint-space move to the pre-grasp pose", |d, _| d.params.schedule.pregrasp_duration),
    real!(param "schedule.approach_duration", SCALAR, Some("s"), "Task-space approach to just short of contact", |d, _| d.params.schedule.approach_duration),
    real!(param "schedule.squeeze_duration", SCALAR, Some("s"), "Squeeze on the floor before lifting (force ramps up over its first half)", |d, _| d.params.schedule.squeeze_duration),
    real!(param "schedule.release_duration", SCALAR, Some("s"), "Force ramp-down after placing", |d, _| d.params.schedule.release_duration),
    real!(param "schedule.retreat_duration", SCALAR, Some("s"), "Move away from the placed parcel", |d, _| d.params.schedule.retreat_duration),
    real!(param "schedule.clearance", SCALAR, Some("m"), "Fingertip surface to parcel face at pre-grasp and retreat", |d, _| d.params.schedule.clearance),
    real!(param "schedule.contact_gap", SCALAR, Some("m"), "Fingertip surface to parcel face at the end of the approach", |d, _| d.params.schedule.contact_gap),
    boolean!(param "schedule.retime_retreat", SCALAR, "Time the retreat again from where the release left the tools, lengthened if the planned one would break a bound", |d, _| d.params.schedule.retime_retreat),
    real!(param "schedule.set_down_speed", SCALAR, Some("m/s"), "Peak speed of the release's lowering onto the floor (the release lengthened where it must; the carry then ends with a turned parcel's corner above the floor); 0: off", |d, _| d.params.schedule.set_down_speed),
    enum_param!("schedule.max_regrasps", "How many times a parcel that turns at lift-off is set down and grasped again, shifted toward the side it turned down to",
        |d| d.params.schedule.max_regrasps, [0u32, 1, 2, 3]),
    real!(param "schedule.regrasp_turn", SCALAR, Some("rad"), "The turn about the grasp axis since lift-off that starts a regrasp", |d, _| d.params.schedule.regrasp_turn),
    real!(param "schedule.regrasp_window", SCALAR, Some("m"), "A turn starts a regrasp only until the carry has lifted the parcel this much since lift-off", |d, _| d.params.schedule.regrasp_window),
    real!(param "schedule.com_range", SCALAR, None, "How far across the grasp axis the centre of mass may lie from the parcel's centre, as a fraction of that side (the regrasps bisect it)", |d, _| d.params.schedule.com_range),
    real!(param "schedule.probe_height", SCALAR, Some("m"), "With regrasps, the carry starts by lifting the parcel this much, slowly, to see whether it turns", |d, _| d.params.schedule.probe_height),
    real!(param "schedule.probe_duration", SCALAR, Some("s"), "How long the probe's lift takes", |d, _| d.params.schedule.probe_duration),
    real!(param "schedule.probe_hold", SCALAR, Some("s"), "How long the probe holds the parcel up before the carry's path starts", |d, _| d.params.schedule.probe_hold),
    boolean!(param "schedule.set_down_sag", SCALAR, "End the carry higher by how far the parcel hangs below its reference, so that it reaches the floor only in the set-down", |d, _| d.params.schedule.set_down_sag),
    boolean!(param "schedule.set_down_level", SCALAR, "Set down a level parcel too (the carry ends with every parcel's low corner above the floor); false: one within the tilt tolerance is carried onto the floor and lands where its sag meets the path's last slope", |d, _| d.params.schedule.set_down_level),
    boolean!(param "schedule.set_down_settle", SCALAR, "End the carry off the place by the move a turned parcel makes as it tips flat about its low corner, so that it settles on the place", |d, _| d.params.schedule.set_down_settle),
    real!(param "schedule.set_down_settle_time", SCALAR, Some("s"), "Time constant with which that aim follows the parcel's turn", |d, _| d.params.schedule.set_down_settle_time),
    real!(param "failure.max_slip", SCALAR, Some("m"), "Largest allowed slip of the parcel relative to the fingertips", |d, _| d.params.failure.max_slip),
    real!(param "failure.drop_distance", SCALAR, Some("m"), "The parcel counts as dropped this far below its reference", |d, _| d.params.failure.drop_distance),
    real!(param "failure.place_tolerance", SCALAR, Some("m"), "At the end the parcel must be this close to the place position", |d, _| d.params.failure.place_tolerance),
    real!(param "perception.filter_time_constant", SCALAR, Some("s"), "Time constant of the observer's low-pass on the sampled parcel pose; 0: each sample as it is", |d, _| d.params.perception.filter_time_constant),
    real!(param "perception.turn_time_constant", SCALAR, Some("s"), "Time constant of the observer's low-pass on a held parcel's orientation in the grip's frame (it turns with the tools between samples); 0: each sample as it is", |d, _| d.params.perception.turn_time_constant),
    real!(param "perception.latency", SCALAR, Some("s"), "Believed delay of the parcel pose, compensated while the parcel is held (at most 15 control steps)", |d, _| d.params.perception.latency),
    real!(param "control_step", SCALAR, Some("s"), "Nominal control step (the FMU takes each step's size from fmi2DoStep)", |d, _| d.params.control_step),
    real!(param "limits.velocity_fraction", SCALAR, None, "Fraction of the datasheet joint velocity the fixed timing's quintics may use", |d, _| d.params.limits.velocity_fraction),
    real!(param "limits.fastest_velocity_fraction", SCALAR, None, "Fraction of the datasheet joint velocity the fastest timing's profiles may use (they switch acceleration at once; tracking overshoots more)", |d, _| d.params.limits.fastest_velocity_fraction),
    real!(param "limits.fastest_carry_velocity_fraction", SCALAR, None, "The same for the fastest timing's carry (TOPP-RA), where a lagging or turning parcel disturbs the tracking most", |d, _| d.params.limits.fastest_carry_velocity_fraction),
    real!(param "limits.fastest_acceleration_fraction", SCALAR, None, "Fraction of the joint acceleration bounds the fastest timing's moves may use (at the whole bounds more warehouse parcels failed; measured, not explained)", |d, _| d.params.limits.fastest_acceleration_fraction),
    real!(param "limits.fastest_carry_acceleration_fraction", SCALAR, None, "The same for the fastest timing's carry (TOPP-RA): a heavy parcel's tracking overshoots the carry's end", |d, _| d.params.limits.fastest_carry_acceleration_fraction),
    real!(param "limits.carry_governor_onset", SCALAR, None, "Fraction of the datasheet joint velocity above which the carry's clock slows (the speed governor); 1: off", |d, _| d.params.limits.carry_governor_onset),
    real!(param "limits.wrist_shield_onset", SCALAR, None, "Fraction of the datasheet joint velocity past which a wrist joint (A5-A7) is braked (the speed shield); 1: off", |d, _| d.params.limits.wrist_shield_onset),
    real!(param "limits.wrist_shield_gain", SCALAR, None, "The speed shield's brake as a multiple of the torque that takes a wrist joint's speed past the onset out in one control step on the arm's own inertia", |d, _| d.params.limits.wrist_shield_gain),
    real!(param "limits.level_speed_fraction", SCALAR, None, "Fraction of the datasheet joint velocity the wrists' levelling turn about the grasp axis may take by itself from any joint of either arm (0: unbounded)", |d, _| d.params.limits.level_speed_fraction),
    real!(param "limits.acceleration", JOINTS, Some("rad/s2"), "Joint acceleration bound of the timed references", |d, k| d.params.limits.acceleration[k]),
    real!(param "limits.jerk", JOINTS, Some("rad/s3"), "Joint jerk bound of the joint-space move", |d, k| d.params.limits.jerk[k]),
    real!(param "limits.torque_fraction", SCALAR, None, "Fraction of the datasheet joint torque the timed references' inverse dynamics may use", |d, _| d.params.limits.torque_fraction),
    real!(param "limits.squeeze_fraction", SCALAR, None, "Fraction of force_closure.max_internal_force the carry's load may need (eq. 3.4 with the believed mu)", |d, _| d.params.limits.squeeze_fraction),
    real!(param "limits.force_rate", SCALAR, Some("N/s"), "Largest rate of the squeeze force's ramps up (squeeze) and down (release)", |d, _| d.params.limits.force_rate),
];

/// All scalar variables, in value-reference order (built once, then shared read-only).
pub fn variables() -> &'static [Variable] {
    static VARIABLES: OnceLock<Vec<Variable>> = OnceLock::new();
    VARIABLES.get_or_init(|| fmi2_shell::flatten(PORTS))
}

/// The variable of value reference `vr`.
pub fn variable(vr: u32) -> Option<&'static Variable> {
    variables().get(vr as usize)
}

/// The variable called `name`.
pub fn variable_named(name: &str) -> Option<&'static Variable> {
    variables().iter().find(|v| v.name == name)
}

/// The first input that is not finite, with its value.
pub fn first_non_finite_input(d: &PortData) -> Option<(&'static Variable, f64)> {
    fmi2_shell::first_non_finite_input(variables(), d)
}

/// The FMU variable name for a [`ParamError`](crate::control::ParamError)'s parameter: for a
/// vector parameter the first element holding `value` (`hybrid.kp[5]`), else the name itself.
pub fn parameter_variable_name(d: &PortData, parameter: &str, value: f64) -> String {
    let same = |x: f64| x.to_bits() == value.to_bits() || (x.is_nan() && value.is_nan());
    variables()
        .iter()
        .filter(|v| v.port.name == parameter && v.causality() == Causality::Parameter)
        .find(|v| v.get_real(d).is_some_and(same))
        .map_or_else(|| parameter.to_string(), |v| v.name.clone())
}
