//! MJCF generation: the two-arm scene (and a single arm) built from `models/iiwa14.urdf`, the
//! one source of truth for the arm's kinematics, inertials and limits.
//!
//! # What is generated
//! * One `<body>` per URDF link, placed by its parent joint's origin (URDF `rpy` is fixed-axis
//!   roll-pitch-yaw, R = Rz(y)·Ry(p)·Rx(r), converted to a quaternion in closed form). The
//!   root link is the arm's base, welded to the world.
//! * `<inertial>` from the URDF inertial, exactly (`diaginertia` when the URDF inertia is
//!   diagonal, else `fullinertia` rotated into the body frame). `inertiafromgeom="false"`:
//!   geoms carry no mass.
//! * Revolute joints become `hinge`s with the URDF axis and limits; continuous joints hinges
//!   without limits; fixed joints child bodies without a joint. No damping, armature,
//!   friction loss or stiffness (the controller's model has none).
//! * One `<motor>` per joint, gear 1, `ctrlrange` = ± the URDF effort limit.
//! * Geometry: links without URDF collision geometry get one capsule from the link origin to
//!   each child joint origin, radius [`capsule_radius`] (0.06 m at the base down to 0.04 m at
//!   link 7); the fingertip link's URDF collision sphere becomes the fingertip geom
//!   (`{prefix}fingertip`, radius from the scene) with a site of the same name at its centre.
//!   Other URDF visuals become visual-only geoms.
//!
//! # Contacts
//! Contact bits (`contype`/`conaffinity`): floor 1, parcel 2, arm links 4, fingertips 8.
//!
//! | pair | how |
//! | --- | --- |
//! | fingertip–parcel | explicit `<pair>`, condim 6 (4 in the `fast` profile), friction (μ, μ, torsional, rolling, rolling) |
//! | floor–parcel | explicit `<pair>`, condim 3, friction `floor_friction` |
//! | arm link–parcel | dynamic (bits 4↔2), condim 3, friction μ (links 4–7 only in `fast`, see [`link_collides`]) |
//! | fingertip–floor | dynamic (bits 8↔1), condim 6 (4 in `fast`) |
//! | arm–arm, arm self-collision, arm link–floor, fingertip–arm | none |
//!
//! Arm links pass through the floor (the base sits on it, and the thesis's controller has no
//! floor model); a fingertip driven into the floor does touch it.
//!
//! # Options
//! `integrator="implicitfast"` (`Euler` in `fast`: the same integration here, see [`integrator`]), `cone="elliptic"`, `impratio="10"` (a squeezed parcel slides
//! out of pyramidal cones at impratio 1), `timestep` and `gravity` from the scene,
//! `angle="radian"`.

use std::fmt::Write as _;

use plant_api::robot::{parsed_arm_urdf, root_link};
use plant_api::{N_ARMS, Physics, SceneSpec};

pub use plant_api::robot::{FINGERTIP_LINK, IIWA14_URDF, IIWA14_URDF_PATH, arm_urdf};

/// Name prefixes of the two arms' elements (`arm1_iiwa_joint_1`, `arm2_fingertip`, …).
pub const ARM_PREFIXES: [&str; N_ARMS] = ["arm1_", "arm2_"];
/// Name of the parcel's body and box geom.
pub const PARCEL: &str = "parcel";
/// Colour of the parcel (cardboard), RGBA in 0…1: pictures find the parcel by it.
pub const PARCEL_RGBA: [f64; 4] = [0.78, 0.6, 0.38, 1.0];
/// Name of the floor plane geom.
pub const FLOOR: &str = "floor";

/// Contact bit of the floor.
pub const BIT_FLOOR: u32 = 1;
/// Contact bit of the parcel.
pub const BIT_PARCEL: u32 = 2;
/// Contact bit of the arm links (capsules).
pub const BIT_LINK: u32 = 4;
/// Contact bit of the fingertips.
pub const BIT_FINGERTIP: u32 = 8;

/// Why no MJCF could be generated.
pub type MjcfError = plant_api::robot::RobotError;

/// Capsule radius of the link at depth `depth` in the chain (0 = base), m: 0.06 at the base,
/// decreasing linearly to 0.04 at link 7 and staying there.
/// (The shared definition is [`plant_api::link_capsule_radius`], which the rapier plant uses too.)
pub fn capsule_radius(depth: usize) -> f64 {
    plant_api::link_capsule_radius(depth)
}

/// Quaternion `[w, x, y, z]` of URDF fixed-axis roll-pitch-yaw: R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy_to_quat(rpy: [f64; 3]) -> [f64; 4] {
    let [r, p, y] = rpy;
    let qx = [(0.5 * r).cos(), (0.5 * r).sin(), 0.0, 0.0];
    let qy = [(0.5 * p).cos(), 0.0, (0.5 * p).sin(), 0.0];
    let qz = [(0.5 * y).cos(), 0.0, 0.0, (0.5 * y).sin()];
    quat_mul(quat_mul(qz, qy), qx)
}

/// Hamilton product a·b of quaternions `[w, x, y, z]`.
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Rotation matrix (row-major) of URDF roll-pitch-yaw, R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy_to_matrix(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// MJCF of the full scene: floor, both arms, the parcel, contact pairs, 14 motors and a
/// keyframe `start` (arms at `spec.arm_start_q`, parcel resting at its start position).
///
/// # Errors
/// [`MjcfError::Scene`] if `spec` does not validate; [`MjcfError::Urdf`] or
/// [`MjcfError::Unsupported`] if the URDF cannot be translated.
pub fn scene_mjcf(spec: &SceneSpec) -> Result<String, MjcfError> {
    spec.validate()?;
    let robot = parsed_arm_urdf()?;
    let mut x = Xml::default();
    x.comment("Generated by mujoco_plant::mjcf::scene_mjcf from models/iiwa14.urdf; do not edit.");
    x.open("mujoco", &[("model", "parcel_lift".into())]);
    header(&mut x, spec);
    visual(&mut x);
    x.open("worldbody", &[]);
    x.leaf("light", &[("name", "sun".into()), ("pos", "0 -1 3".into()), ("dir", "0 0.3 -1".into()), ("directional", "true".into())]);
    x.leaf(
        "camera",
        &[("name", "overview".into()), ("pos", "0 -2.6 1.4".into()), ("xyaxes", "1 0 0 0 0.45 0.89".into())],
    );
    for (name, pos, target) in CAMERAS {
        x.leaf("camera", &[("name", name.into()), ("pos", nums(&pos)), ("xyaxes", nums(&look_at_xyaxes(pos, target)))]);
    }
    x.leaf(
        "geom",
        &[
            ("name", FLOOR.into()),
            ("type", "plane".into()),
            ("size", "3 3 0.05".into()),
            ("rgba", "0.82 0.82 0.8 1".into()),
            ("material", "floor_grid".into()),
            ("contype", BIT_FLOOR.to_string()),
            ("conaffinity", BIT_FINGERTIP.to_string()),
            ("friction", nums(&[spec.floor_friction, 0.005, 0.0001])),
        ],
    );
    for (arm, prefix) in ARM_PREFIXES.iter().enumerate() {
        let gen_arm = ArmGen { robot, prefix, spec, rgba: ARM_RGBA[arm] };
        gen_arm.emit(&mut x, spec.base_position(arm), spec.base_quat(arm))?;
    }
    parcel(&mut x, spec);
    x.close(); // worldbody
    x.open("contact", &[]);
    let tip_friction = nums(&[spec.mu, spec.mu, spec.torsional_friction, spec.rolling_friction, spec.rolling_friction]);
    for prefix in ARM_PREFIXES {
        x.leaf(
            "pair",
            &[
                ("name", format!("{prefix}fingertip_{PARCEL}")),
                ("geom1", format!("{prefix}fingertip")),
                ("geom2", PARCEL.into()),
                ("condim", fingertip_condim(spec).to_string()),
                ("friction", tip_friction.clone()),
            ],
        );
    }
    x.leaf(
        "pair",
        &[
            ("name", format!("{FLOOR}_{PARCEL}")),
            ("geom1", FLOOR.into()),
            ("geom2", PARCEL.into()),
            ("condim", "3".into()),
            ("friction", nums(&[spec.floor_friction, spec.floor_friction, 0.005, 0.0001, 0.0001])),
        ],
    );
    x.close(); // contact
    x.open("actuator", &[]);
    for prefix in ARM_PREFIXES {
        motors(&mut x, robot, prefix)?;
    }
    x.close(); // actuator
    // The start state; qpos order follows the body order above: arm 1 A1…A7, arm 2 A1…A7,
    // parcel position and quaternion.
    let mut qpos: Vec<f64> = spec.arm_start_q.iter().flatten().copied().collect();
    qpos.extend([spec.parcel_start_xy[0], spec.parcel_start_xy[1], 0.5 * spec.parcel_size[2]]);
    qpos.extend(spec.parcel_start_quat());
    x.open("keyframe", &[]);
    x.leaf("key", &[("name", "start".into()), ("qpos", nums(&qpos))]);
    x.close(); // keyframe
    x.close(); // mujoco
    Ok(x.finish())
}

/// MJCF of one arm alone, base on the world origin with the world's orientation, names
/// prefixed `arm1_` as arm 1 in the scene; same options, fingertip radius, timestep and
/// gravity as [`scene_mjcf`] but no floor, parcel or contacts. For comparing the controller's
/// model with MuJoCo's.
///
/// # Errors
/// As [`scene_mjcf`].
pub fn arm_mjcf(spec: &SceneSpec) -> Result<String, MjcfError> {
    spec.validate()?;
    let robot = parsed_arm_urdf()?;
    let mut x = Xml::default();
    x.comment("Generated by mujoco_plant::mjcf::arm_mjcf from models/iiwa14.urdf; do not edit.");
    x.open("mujoco", &[("model", "iiwa14".into())]);
    header(&mut x, spec);
    x.open("worldbody", &[]);
    x.leaf("light", &[("name", "sun".into()), ("pos", "0 -1 3".into()), ("dir", "0 0.3 -1".into()), ("directional", "true".into())]);
    let arm = ArmGen { robot, prefix: ARM_PREFIXES[0], spec, rgba: ARM_RGBA[0] };
    arm.emit(&mut x, [0.0; 3], [1.0, 0.0, 0.0, 0.0])?;
    x.close();
    x.open("actuator", &[]);
    motors(&mut x, robot, ARM_PREFIXES[0])?;
    x.close();
    x.close();
    Ok(x.finish())
}

/// The rendering cameras: name, position and the point looked at (world, m). `oblique` sees
/// both arms and the parcel's path from the front; `push_axis` looks along −x from behind arm 2,
/// so the transport (+y) runs left to right in its picture.
pub const CAMERAS: [(&str, [f64; 3], [f64; 3]); 2] =
    [("oblique", [1.1, -1.75, 1.3], [0.0, 0.0, 0.3]), ("push_axis", [2.3, 0.0, 1.9], [0.0, 0.0, 0.2])];

/// Largest offscreen frame, `[width, height]` px (MuJoCo allocates its offscreen buffer at this size).
pub const OFFSCREEN_SIZE: [u32; 2] = [1920, 1080];

/// MJCF `xyaxes` of a camera at `pos` looking at `target` with world z up (MuJoCo's cameras look
/// along their −z).
pub fn look_at_xyaxes(pos: [f64; 3], target: [f64; 3]) -> [f64; 6] {
    let unit = |v: [f64; 3]| {
        let n = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        v.map(|c| c / n)
    };
    let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let z = unit([pos[0] - target[0], pos[1] - target[1], pos[2] - target[2]]);
    let x = unit(cross([0.0, 0.0, 1.0], z));
    let y = cross(z, x);
    [x[0], x[1], x[2], y[0], y[1], y[2]]
}

/// Offscreen buffer size and a sky gradient: only pictures depend on this.
fn visual(x: &mut Xml) {
    let [w, h] = OFFSCREEN_SIZE;
    x.open("visual", &[]);
    x.leaf("global", &[("offwidth", w.to_string()), ("offheight", h.to_string())]);
    x.close();
    x.open("asset", &[]);
    x.leaf(
        "texture",
        &[
            ("type", "skybox".into()),
            ("builtin", "gradient".into()),
            ("rgb1", "0.93 0.95 0.98".into()),
            ("rgb2", "0.62 0.68 0.76".into()),
            ("width", "32".into()),
            ("height", "32".into()),
        ],
    );
    // 0.5 m squares on the floor, so that motion can be judged in pictures.
    x.leaf(
        "texture",
        &[
            ("name", "floor_grid".into()),
            ("type", "2d".into()),
            ("builtin", "checker".into()),
            ("rgb1", "1 1 1".into()),
            ("rgb2", "0.88 0.88 0.88".into()),
            ("width", "64".into()),
            ("height", "64".into()),
        ],
    );
    x.leaf("material", &[("name", "floor_grid".into()), ("texture", "floor_grid".into()), ("texrepeat", "6 6".into())]);
    x.close();
}

const ARM_RGBA: [&str; N_ARMS] = ["0.95 0.55 0.15 1", "0.2 0.5 0.9 1"];

/// Contact dimensionality of the fingertips' contacts: 6 (sliding, torsional and rolling
/// friction) in the `accurate` profile, 4 (no rolling friction, which a fixed fingertip does not
/// need) in `fast`.
fn fingertip_condim(spec: &SceneSpec) -> u32 {
    match spec.physics {
        Physics::Accurate => 6,
        Physics::Fast => 4,
    }
}

/// Whether the capsules of the link `depth` joints from the base collide with the parcel: all
/// in `accurate`; in `fast` links 4–7 (the forearm and the wrist). Over all 2000 `warehouse`
/// episodes at seed 1 on `accurate` only links 5–7 ever touched a parcel, and the collision
/// checks of links 0–3 cost 4 % of an episode's instructions (callgrind).
fn link_collides(spec: &SceneSpec, depth: usize) -> bool {
    match spec.physics {
        Physics::Accurate => true,
        Physics::Fast => depth >= 4,
    }
}

/// `implicitfast` in `accurate`; semi-implicit `Euler` in `fast`. The scene has no joint
/// damping and its motors no velocity gain, so implicitfast's velocity derivative is zero and it
/// only factors M a second time: on `thesis` episode 3 (seed 1) Euler moved the final position
/// by under a micrometre and saved 7 % of the episode's instructions (callgrind).
fn integrator(spec: &SceneSpec) -> &'static str {
    match spec.physics {
        Physics::Accurate => "implicitfast",
        Physics::Fast => "Euler",
    }
}

fn header(x: &mut Xml, spec: &SceneSpec) {
    x.leaf("compiler", &[("angle", "radian".into()), ("inertiafromgeom", "false".into()), ("autolimits", "true".into())]);
    // Both profiles keep MuJoCo's solver defaults: measured on the benchmark episode at 1/480 s,
    // 20 iterations and tolerance 1e-6 changed neither the result nor the cost (Newton
    // converges in a few iterations), 10 line-search iterations let the parcel slip, and
    // noslip_iterations = 4 changed final positions by up to 36 mm (docs/performance.md).
    let option = vec![
        ("timestep", num(spec.effective_timestep())),
        ("gravity", nums(&spec.gravity)),
        ("integrator", integrator(spec).into()),
        ("cone", "elliptic".into()),
        ("impratio", "10".into()),
    ];
    x.open("option", &option);
    // The scene has no joint springs or dampers (`joint_elem` writes none): MuJoCo skips the
    // passive forces' loops, the same forces (zero) at less cost.
    x.leaf("flag", &[("spring", "disable".into()), ("damper", "disable".into())]);
    x.close();
}

fn parcel(x: &mut Xml, spec: &SceneSpec) {
    let [sx, sy, sz] = spec.parcel_size;
    let m = spec.parcel_mass;
    // Solid-box inertia about the CoM (wherever the offset puts it).
    let inertia = [m / 12.0 * (sy * sy + sz * sz), m / 12.0 * (sx * sx + sz * sz), m / 12.0 * (sx * sx + sy * sy)];
    let [px, py] = spec.parcel_start_xy;
    x.open("body", &[("name", PARCEL.into()), ("pos", nums(&[px, py, 0.5 * sz])), ("quat", nums(&spec.parcel_start_quat()))]);
    x.leaf("freejoint", &[("name", format!("{PARCEL}_free"))]);
    x.leaf("inertial", &[("pos", nums(&spec.parcel_com_offset)), ("mass", num(m)), ("diaginertia", nums(&inertia))]);
    x.leaf(
        "geom",
        &[
            ("name", PARCEL.into()),
            ("type", "box".into()),
            ("size", nums(&[0.5 * sx, 0.5 * sy, 0.5 * sz])),
            ("rgba", nums(&PARCEL_RGBA)),
            ("contype", BIT_PARCEL.to_string()),
            ("conaffinity", BIT_LINK.to_string()),
            ("friction", nums(&[spec.mu, spec.torsional_friction, spec.rolling_friction])),
        ],
    );
    x.close();
}

/// The actuated (non-fixed) joints of the URDF tree in depth-first order from the root.
fn actuated_joints(robot: &urdf_rs::Robot) -> Result<Vec<&urdf_rs::Joint>, MjcfError> {
    fn walk<'a>(robot: &'a urdf_rs::Robot, link: &str, out: &mut Vec<&'a urdf_rs::Joint>) {
        for j in robot.joints.iter().filter(|j| j.parent.link == link) {
            if j.joint_type != urdf_rs::JointType::Fixed {
                out.push(j);
            }
            walk(robot, &j.child.link, out);
        }
    }
    let mut out = Vec::new();
    walk(robot, root_link(robot)?, &mut out);
    Ok(out)
}

fn motors(x: &mut Xml, robot: &urdf_rs::Robot, prefix: &str) -> Result<(), MjcfError> {
    for (k, j) in actuated_joints(robot)?.into_iter().enumerate() {
        let effort = j.limit.effort;
        if !(effort.is_finite() && effort > 0.0) {
            return Err(MjcfError::Unsupported(format!("joint {} has no positive effort limit", j.name)));
        }
        x.leaf(
            "motor",
            &[
                ("name", format!("{prefix}A{}", k + 1)),
                ("joint", format!("{prefix}{}", j.name)),
                ("gear", "1".into()),
                ("ctrllimited", "true".into()),
                ("ctrlrange", nums(&[-effort, effort])),
            ],
        );
    }
    Ok(())
}

/// Emits one arm's body tree.
struct ArmGen<'a> {
    robot: &'a urdf_rs::Robot,
    prefix: &'a str,
    spec: &'a SceneSpec,
    rgba: &'a str,
}

impl ArmGen<'_> {
    fn emit(&self, x: &mut Xml, base_pos: [f64; 3], base_quat: [f64; 4]) -> Result<(), MjcfError> {
        let root = root_link(self.robot)?;
        self.link(x, root, None, base_pos, base_quat, 0)
    }

    fn link(
        &self,
        x: &mut Xml,
        name: &str,
        joint: Option<&urdf_rs::Joint>,
        pos: [f64; 3],
        quat: [f64; 4],
        depth: usize,
    ) -> Result<(), MjcfError> {
        let p = self.prefix;
        let link = self
            .robot
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| MjcfError::Urdf(format!("joint refers to missing link {name}")))?;
        let mut attrs = vec![("name", format!("{p}{name}")), ("pos", nums(&pos))];
        if quat != [1.0, 0.0, 0.0, 0.0] {
            attrs.push(("quat", nums(&quat)));
        }
        x.open("body", &attrs);
        inertial(x, &link.inertial);
        if let Some(j) = joint {
            joint_elem(x, p, j)?;
        }
        let children: Vec<&urdf_rs::Joint> = self.robot.joints.iter().filter(|j| j.parent.link == name).collect();
        if link.name == FINGERTIP_LINK {
            self.fingertip(x, link)?;
        } else if !link.collision.is_empty() {
            for (i, c) in link.collision.iter().enumerate() {
                let a = collision_attrs(&c.geometry, &format!("{p}{name}_collision{i}"))?;
                self.geom(x, a, &c.origin, true, None);
            }
        } else if link.inertial.mass.value > 0.0 {
            // A capsule from the link origin to each child joint origin.
            for (i, child) in children.iter().enumerate() {
                let to = child.origin.xyz.0;
                if to.iter().map(|v| v * v).sum::<f64>().sqrt() > 1e-9 {
                    let mut a = vec![
                        ("name", format!("{p}{name}_capsule{i}")),
                        ("type", "capsule".into()),
                        ("fromto", nums(&[0.0, 0.0, 0.0, to[0], to[1], to[2]])),
                        ("size", num(capsule_radius(depth))),
                    ];
                    let (contype, conaffinity) = if link_collides(self.spec, depth) { (BIT_LINK, BIT_PARCEL) } else { (0, 0) };
                    a.extend(self.contact_attrs(contype, conaffinity, 3));
                    a.push(("rgba", self.rgba.into()));
                    x.leaf("geom", &a);
                }
            }
        }
        if link.name != FINGERTIP_LINK {
            for (i, v) in link.visual.iter().enumerate() {
                let a = collision_attrs(&v.geometry, &format!("{p}{name}_visual{i}"))?;
                self.geom(x, a, &v.origin, false, None);
            }
        }
        if joint.is_some_and(|j| j.joint_type == urdf_rs::JointType::Fixed) && link.inertial.mass.value == 0.0 {
            // A massless frame (the flange): mark it with a site.
            let short = name.strip_prefix("iiwa_link_").unwrap_or(name);
            x.leaf("site", &[("name", format!("{p}{short}")), ("size", "0.01".into())]);
        }
        for child in children {
            let q = rpy_to_quat(child.origin.rpy.0);
            self.link(x, &child.child.link, Some(child), child.origin.xyz.0, q, depth + 1)?;
        }
        x.close();
        Ok(())
    }

    fn fingertip(&self, x: &mut Xml, link: &urdf_rs::Link) -> Result<(), MjcfError> {
        let p = self.prefix;
        let mut spheres = link.collision.iter().filter(|c| matches!(c.geometry, urdf_rs::Geometry::Sphere { .. }));
        let (Some(sphere), None) = (spheres.next(), spheres.next()) else {
            return Err(MjcfError::Unsupported(format!("link {FINGERTIP_LINK} must have exactly one collision sphere")));
        };
        let r = self.spec.fingertip_radius;
        let mut a = vec![("name", format!("{p}fingertip")), ("type", "sphere".into()), ("size", num(r))];
        a.extend(pose_attrs(&sphere.origin));
        a.extend(self.contact_attrs(BIT_FINGERTIP, BIT_FLOOR, fingertip_condim(self.spec)));
        a.push(("rgba", "0.15 0.15 0.15 1".into()));
        x.leaf("geom", &a);
        let mut s = vec![("name", format!("{p}fingertip")), ("size", "0.005".into())];
        s.extend(pose_attrs(&sphere.origin));
        x.leaf("site", &s);
        // The stem and anything else visual, except the URDF's own sphere (its radius is
        // the default; the scene's may differ).
        for (i, v) in link.visual.iter().enumerate() {
            if !matches!(v.geometry, urdf_rs::Geometry::Sphere { .. }) {
                let a = collision_attrs(&v.geometry, &format!("{p}fingertip_visual{i}"))?;
                self.geom(x, a, &v.origin, false, Some("0.3 0.3 0.3 1"));
            }
        }
        Ok(())
    }

    fn contact_attrs(&self, contype: u32, conaffinity: u32, condim: u32) -> Vec<(&'static str, String)> {
        let s = self.spec;
        vec![
            ("contype", contype.to_string()),
            ("conaffinity", conaffinity.to_string()),
            ("condim", condim.to_string()),
            ("friction", nums(&[s.mu, s.torsional_friction, s.rolling_friction])),
        ]
    }

    fn geom(&self, x: &mut Xml, mut a: Vec<(&'static str, String)>, origin: &urdf_rs::Pose, collide: bool, rgba: Option<&str>) {
        a.extend(pose_attrs(origin));
        if collide {
            a.extend(self.contact_attrs(BIT_LINK, BIT_PARCEL, 3));
        } else {
            a.extend([("contype", "0".into()), ("conaffinity", "0".into()), ("group", "1".into())]);
        }
        a.push(("rgba", rgba.unwrap_or(self.rgba).into()));
        x.leaf("geom", &a);
    }
}

fn pose_attrs(origin: &urdf_rs::Pose) -> Vec<(&'static str, String)> {
    let mut a = Vec::new();
    if origin.xyz.0 != [0.0; 3] {
        a.push(("pos", nums(&origin.xyz.0)));
    }
    if origin.rpy.0 != [0.0; 3] {
        a.push(("quat", nums(&rpy_to_quat(origin.rpy.0))));
    }
    a
}

fn collision_attrs(g: &urdf_rs::Geometry, name: &str) -> Result<Vec<(&'static str, String)>, MjcfError> {
    use urdf_rs::Geometry as G;
    let (kind, size) = match g {
        G::Sphere { radius } => ("sphere", vec![*radius]),
        G::Box { size } => ("box", size.0.iter().map(|s| 0.5 * s).collect()),
        G::Cylinder { radius, length } => ("cylinder", vec![*radius, 0.5 * length]),
        G::Capsule { radius, length } => ("capsule", vec![*radius, 0.5 * length]),
        other => return Err(MjcfError::Unsupported(format!("geometry {other:?} of {name}"))),
    };
    Ok(vec![("name", name.into()), ("type", kind.into()), ("size", nums(&size))])
}

fn inertial(x: &mut Xml, i: &urdf_rs::Inertial) {
    let m = i.mass.value;
    if m == 0.0 {
        return; // a massless frame, welded to its parent
    }
    let t = &i.inertia;
    let mut a = vec![("mass", num(m))];
    if i.origin.xyz.0 != [0.0; 3] {
        a.push(("pos", nums(&i.origin.xyz.0)));
    }
    if t.ixy == 0.0 && t.ixz == 0.0 && t.iyz == 0.0 {
        // Diagonal in the inertial frame: keep the frame, state the diagonal exactly.
        if i.origin.rpy.0 != [0.0; 3] {
            a.push(("quat", nums(&rpy_to_quat(i.origin.rpy.0))));
        }
        a.push(("diaginertia", nums(&[t.ixx, t.iyy, t.izz])));
    } else {
        // Full inertia: rotate it into the body frame, I_b = R I Rᵀ.
        let r = rpy_to_matrix(i.origin.rpy.0);
        let im = [[t.ixx, t.ixy, t.ixz], [t.ixy, t.iyy, t.iyz], [t.ixz, t.iyz, t.izz]];
        let mut ib = [[0.0; 3]; 3];
        for (r_row, ib_row) in r.iter().zip(ib.iter_mut()) {
            for (c, out) in ib_row.iter_mut().enumerate() {
                *out = (0..3).map(|k| (0..3).map(|l| r_row[k] * im[k][l] * r[c][l]).sum::<f64>()).sum();
            }
        }
        a.push(("fullinertia", nums(&[ib[0][0], ib[1][1], ib[2][2], ib[0][1], ib[0][2], ib[1][2]])));
    }
    x.leaf("inertial", &a);
}

fn joint_elem(x: &mut Xml, prefix: &str, j: &urdf_rs::Joint) -> Result<(), MjcfError> {
    use urdf_rs::JointType as J;
    let kind = match j.joint_type {
        J::Fixed => return Ok(()),
        J::Revolute | J::Continuous => "hinge",
        J::Prismatic => "slide",
        ref other => return Err(MjcfError::Unsupported(format!("joint {} of type {other:?}", j.name))),
    };
    let mut a = vec![("name", format!("{prefix}{}", j.name)), ("type", kind.into()), ("axis", nums(&j.axis.xyz.0))];
    if j.joint_type != J::Continuous && j.limit.lower.is_finite() && j.limit.upper.is_finite() {
        a.push(("limited", "true".into()));
        a.push(("range", nums(&[j.limit.lower, j.limit.upper])));
    } else {
        a.push(("limited", "false".into()));
    }
    x.leaf("joint", &a);
    Ok(())
}

/// A number as MJCF text: the shortest decimal that parses back to the same `f64`.
fn num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let s = format!("{v:?}");
    match s.strip_suffix(".0") {
        Some(int) => int.to_string(),
        None => s,
    }
}

fn nums(v: &[f64]) -> String {
    v.iter().map(|&v| num(v)).collect::<Vec<_>>().join(" ")
}

/// A minimal indenting XML writer.
#[derive(Default)]
struct Xml {
    out: String,
    stack: Vec<&'static str>,
}

impl Xml {
    fn indent(&mut self) {
        for _ in 0..self.stack.len() {
            self.out.push_str("  ");
        }
    }

    fn tag(&mut self, tag: &str, attrs: &[(&str, String)], end: &str) {
        self.indent();
        self.out.push('<');
        self.out.push_str(tag);
        for (k, v) in attrs {
            let _ = write!(self.out, " {k}=\"{}\"", escape(v));
        }
        self.out.push_str(end);
        self.out.push('\n');
    }

    fn open(&mut self, tag: &'static str, attrs: &[(&str, String)]) {
        self.tag(tag, attrs, ">");
        self.stack.push(tag);
    }

    fn leaf(&mut self, tag: &str, attrs: &[(&str, String)]) {
        self.tag(tag, attrs, "/>");
    }

    fn close(&mut self) {
        let tag = self.stack.pop().expect("close without open");
        self.indent();
        let _ = writeln!(self.out, "</{tag}>");
    }

    fn comment(&mut self, text: &str) {
        self.indent();
        let _ = writeln!(self.out, "<!-- {} -->", text.replace("--", "- -"));
    }

    fn finish(self) -> String {
        assert!(self.stack.is_empty(), "unclosed elements: {:?}", self.stack);
        self.out
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat_from_quat(q: [f64; 4]) -> [[f64; 3]; 3] {
        let [w, x, y, z] = q;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    #[test]
    fn rpy_quaternion_matches_fixed_axis_matrix() {
        let pi = std::f64::consts::PI;
        for rpy in [[0.3, -0.7, 1.9], [pi / 2.0, 0.0, pi], [-pi / 2.0, pi, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]] {
            let q = rpy_to_quat(rpy);
            let n: f64 = q.iter().map(|v| v * v).sum();
            assert!((n - 1.0).abs() < 1e-15);
            let (a, b) = (mat_from_quat(q), rpy_to_matrix(rpy));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((a[i][j] - b[i][j]).abs() < 1e-15, "rpy {rpy:?} R[{i}][{j}]: {} vs {}", a[i][j], b[i][j]);
                }
            }
        }
        // Rz(y) Ry(p) Rx(r), not the other order: roll then yaw about the fixed axes.
        let r = rpy_to_matrix([pi / 2.0, 0.0, pi / 2.0]);
        // x_body = Rz(90°) x = y_world; z_body = Rz(90°) Rx(90°) z = Rz(90°)(-y) = x_world.
        let col = |c: usize| [r[0][c], r[1][c], r[2][c]];
        for (got, want) in [(col(0), [0.0, 1.0, 0.0]), (col(2), [1.0, 0.0, 0.0])] {
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-15, "{got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn numbers_round_trip() {
        for v in [1.0 / 960.0, 0.1575, -2.96705972839, 6.123233995736766e-17, 320.0] {
            assert_eq!(num(v).parse::<f64>().unwrap(), v);
        }
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(320.0), "320");
        assert_eq!(num(-2.0), "-2");
    }

    #[test]
    fn capsule_radii_taper() {
        assert_eq!(capsule_radius(0), 0.06);
        assert_eq!(capsule_radius(1), 0.0571);
        assert_eq!(capsule_radius(7), 0.04);
        assert_eq!(capsule_radius(9), capsule_radius(7));
    }

    #[test]
    fn scene_rejects_invalid_spec() {
        let spec = SceneSpec { fingertip_radius: -1.0, ..SceneSpec::default() };
        let err = scene_mjcf(&spec).unwrap_err();
        assert!(err.to_string().contains("fingertip_radius"), "{err}");
    }
}
