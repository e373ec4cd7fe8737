//! The plant FMU's variables, declared once (the shell generates the model description and the
//! value-reference dispatch from them):
//!
//! * inputs: the 14 joint torques, named as the controller FMU's outputs (`arm1.tau[1]`…);
//! * outputs: exactly the controller FMU's 37 inputs, with its names (`arm1.q[1]`…,
//!   `arm1.normal_force`, `parcel.position[1..3]`, `parcel.quat[1..4]`), so an SSP connects
//!   each to the variable of the same name;
//! * parameters: every field of the scene (`[scene]` in a scenario file,
//!   [`plant_api::SceneSpec`]) under its name; `arm_start_q` is `arm1.start_q`, `arm2.start_q`.

use std::sync::OnceLock;

use fmi2_shell::{Access, Causality, Port, RealPlace, Shape, Variability, Variable};
use plant_api::{N_ARMS, N_JOINTS, SceneSpec, Sensors};

/// Everything the plant FMU's variables read and write.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlantData {
    /// The parameters.
    pub scene: SceneSpec,
    /// The inputs: joint torques of arm 1 and arm 2, N·m.
    pub tau: [[f64; N_JOINTS]; N_ARMS],
    /// The outputs: the plant's sensors after the last step (or at the start).
    pub sensors: Sensors,
}

const SCALAR: Shape = Shape::Scalar;
const JOINTS: Shape = Shape::Array(&["A1", "A2", "A3", "A4", "A5", "A6", "A7"]);
const XYZ: Shape = Shape::Array(&["x", "y", "z"]);
const XY: Shape = Shape::Array(&["x", "y"]);
const QUAT: Shape = Shape::Array(&["w", "x", "y", "z"]);

/// Units: name and SI base-unit exponents (kg, m, s, rad).
pub const UNITS: &[(&str, [i32; 4])] = &[
    ("m", [0, 1, 0, 0]),
    ("rad", [0, 0, 0, 1]),
    ("rad/s", [0, 0, -1, 1]),
    ("N", [1, 1, -2, 0]),
    ("N.m", [1, 2, -2, 0]),
    ("kg", [1, 0, 0, 0]),
    ("s", [0, 0, 1, 0]),
    ("m/s2", [0, 1, -2, 0]),
];

macro_rules! real {
    ($c:ident $v:ident $name:literal, $shape:expr, $unit:expr, $desc:expr, |$d:ident, $k:tt| $place:expr) => {
        Port {
            name: $name,
            shape: $shape,
            causality: Causality::$c,
            variability: Variability::$v,
            unit: $unit,
            description: $desc,
            access: Access::Real {
                get: |$d: &PlantData, $k: usize| $place,
                set: Some(|$d: &mut PlantData, $k: usize, v: f64| $place = v),
                // SAFETY: the table's places are paths of fields and array elements of PlantData.
                place: Some(unsafe { RealPlace::new(|$d: &PlantData, $k: usize| &raw const $place) }),
            },
        }
    };
}

/// Every port of the plant FMU, in value-reference order.
#[rustfmt::skip]
pub static PORTS: &[Port<PlantData>] = &[
    // ---- inputs: the controller's torques ----
    real!(Input Continuous "arm1.tau", JOINTS, Some("N.m"), "Joint torques of arm 1, held over the step (clipped at the datasheet torques)", |d, k| d.tau[0][k]),
    real!(Input Continuous "arm2.tau", JOINTS, Some("N.m"), "Joint torques of arm 2, held over the step (clipped at the datasheet torques)", |d, k| d.tau[1][k]),

    // ---- outputs: what the controller's inputs need ----
    real!(Output Continuous "arm1.q", JOINTS, Some("rad"), "Joint positions of arm 1 (at -x, pushing +x)", |d, k| d.sensors.q[0][k]),
    real!(Output Continuous "arm2.q", JOINTS, Some("rad"), "Joint positions of arm 2 (at +x, pushing -x)", |d, k| d.sensors.q[1][k]),
    real!(Output Continuous "arm1.qd", JOINTS, Some("rad/s"), "Joint velocities of arm 1", |d, k| d.sensors.qd[0][k]),
    real!(Output Continuous "arm2.qd", JOINTS, Some("rad/s"), "Joint velocities of arm 2", |d, k| d.sensors.qd[1][k]),
    real!(Output Continuous "arm1.normal_force", SCALAR, Some("N"), "Normal force at arm 1's fingertip (>= 0)", |d, _k| d.sensors.fingertip_normal_force[0]),
    real!(Output Continuous "arm2.normal_force", SCALAR, Some("N"), "Normal force at arm 2's fingertip (>= 0)", |d, _k| d.sensors.fingertip_normal_force[1]),
    real!(Output Continuous "parcel.position", XYZ, Some("m"), "Parcel centre, world frame", |d, k| d.sensors.parcel_position[k]),
    real!(Output Continuous "parcel.quat", QUAT, None, "Parcel orientation, unit quaternion [w, x, y, z]", |d, k| d.sensors.parcel_quat[k]),

    // ---- parameters: the scene ([scene] of a scenario file) ----
    real!(Parameter Fixed "parcel_size", XYZ, Some("m"), "Parcel edge lengths", |d, k| d.scene.parcel_size[k]),
    real!(Parameter Fixed "parcel_mass", SCALAR, Some("kg"), "Parcel mass", |d, _k| d.scene.parcel_mass),
    real!(Parameter Fixed "parcel_com_offset", XYZ, Some("m"), "Centre of mass relative to the box centre, parcel frame (inside the box)", |d, k| d.scene.parcel_com_offset[k]),
    real!(Parameter Fixed "parcel_start_xy", XY, Some("m"), "Start position of the box centre on the floor, world frame", |d, k| d.scene.parcel_start_xy[k]),
    real!(Parameter Fixed "parcel_yaw", SCALAR, Some("rad"), "Start turn of the parcel about the vertical (within ±π/4)", |d, _k| d.scene.parcel_yaw),
    real!(Parameter Fixed "mu", SCALAR, None, "Sliding friction coefficient between a fingertip and the parcel (> 0)", |d, _k| d.scene.mu),
    real!(Parameter Fixed "torsional_friction", SCALAR, Some("m"), "Torsional friction between a fingertip and the parcel: the spin torque limit per newton of normal force", |d, _k| d.scene.torsional_friction),
    real!(Parameter Fixed "rolling_friction", SCALAR, Some("m"), "Rolling friction between a fingertip and the parcel", |d, _k| d.scene.rolling_friction),
    real!(Parameter Fixed "floor_friction", SCALAR, None, "Sliding friction coefficient between the parcel and the floor", |d, _k| d.scene.floor_friction),
    real!(Parameter Fixed "fingertip_radius", SCALAR, Some("m"), "Fingertip sphere radius", |d, _k| d.scene.fingertip_radius),
    real!(Parameter Fixed "base_half_spacing", SCALAR, Some("m"), "Arm 1's base at (-d, 0, 0), arm 2's at (+d, 0, 0) turned by pi about z", |d, _k| d.scene.base_half_spacing),
    real!(Parameter Fixed "timestep", SCALAR, Some("s"), "Physics timestep: each communication step is a whole number of them", |d, _k| d.scene.timestep),
    real!(Parameter Fixed "gravity", XYZ, Some("m/s2"), "Gravity, world frame", |d, k| d.scene.gravity[k]),
    real!(Parameter Fixed "arm1.start_q", JOINTS, Some("rad"), "Joint positions of arm 1 at the start ([scene] arm_start_q[0])", |d, k| d.scene.arm_start_q[0][k]),
    real!(Parameter Fixed "arm2.start_q", JOINTS, Some("rad"), "Joint positions of arm 2 at the start ([scene] arm_start_q[1])", |d, k| d.scene.arm_start_q[1][k]),
];

/// All scalar variables, in value-reference order (built once, then shared read-only).
pub fn variables() -> &'static [Variable<PlantData>] {
    static VARIABLES: OnceLock<Vec<Variable<PlantData>>> = OnceLock::new();
    VARIABLES.get_or_init(|| fmi2_shell::flatten(PORTS))
}

/// The variable called `name`.
pub fn variable_named(name: &str) -> Option<&'static Variable<PlantData>> {
    variables().iter().find(|v| v.name == name)
}
