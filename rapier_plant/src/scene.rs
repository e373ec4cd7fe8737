//! The scene in rapier, built from `models/iiwa14.urdf` (the one source of truth for the arm,
//! as for the MuJoCo plant) and a [`SceneSpec`].
//!
//! # What is built
//! * Per arm one reduced-coordinate multibody ([`MultibodyJointSet`]): the URDF root link is a
//!   fixed rigid body at the arm's base pose; each revolute joint adds a dynamic link body whose
//!   frame is the URDF child link frame. Fixed-joint children (flange, fingertip) are merged
//!   into their parent body (as MuJoCo merges nothing but welds them; the dynamics are the same).
//! * Inertials from the URDF, exactly (mass, CoM, full inertia rotated by the inertial `rpy`);
//!   colliders carry no mass (density 0).
//! * A revolute joint's frames: `local_frame1` = URDF origin · B, `local_frame2` = B, where B
//!   rotates rapier's free axis (x) onto the URDF axis. Then the child pose is
//!   origin · Rot(axis, q), exactly the URDF convention, and q = 0 is the URDF zero.
//!   URDF position limits become rapier joint limits; no damping, armature or friction.
//! * Geometry as in `mujoco_plant::mjcf`: one capsule per link from its origin to each child
//!   joint origin ([`plant_api::link_capsule_radius`]); the fingertip link's URDF collision
//!   sphere becomes the fingertip ball with the scene's radius; a floor half-space; the parcel
//!   box with its CoM offset and solid-box inertia.
//!
//! # Contacts
//! Collision groups as the MJCF's contact bits: floor 1, parcel 2, arm links 4, fingertips 8.
//! Floor–parcel, fingertip–parcel, fingertip–floor and link–parcel collide; nothing else (no
//! arm self-contacts, no arm–arm contacts, links pass through the floor).
//!
//! Friction uses the `Min` combine rule on every collider, with the parcel's coefficient
//! `max(μ, floor_friction)`: fingertip–parcel and link–parcel get μ, floor–parcel
//! `floor_friction`. rapier's contacts are point contacts with a Coulomb cone; a multibody
//! contact has no torsional (spin) or rolling friction: [`SceneSpec::torsional_friction`] and
//! [`SceneSpec::rolling_friction`] are ignored here (see the crate docs).

use plant_api::robot::root_link;
use plant_api::{N_ARMS, N_JOINTS, SceneSpec};
use rapier3d_f64::prelude::*;

pub use plant_api::robot::{FINGERTIP_LINK, IIWA14_URDF, IIWA14_URDF_PATH, arm_urdf};

/// Collision group of the floor.
pub const GROUP_FLOOR: Group = Group::GROUP_1;
/// Collision group of the parcel.
pub const GROUP_PARCEL: Group = Group::GROUP_2;
/// Collision group of the arm links (capsules).
pub const GROUP_LINK: Group = Group::GROUP_3;
/// Collision group of the fingertips.
pub const GROUP_FINGERTIP: Group = Group::GROUP_4;

/// Why the scene could not be built.
pub type BuildError = plant_api::robot::RobotError;

/// One actuated joint of an arm.
#[derive(Clone, Debug)]
pub struct JointInfo {
    /// The URDF joint name.
    pub name: String,
    /// The child link's rigid body (the joint's multibody link).
    pub child: RigidBodyHandle,
    /// The parent link's rigid body.
    pub parent: RigidBodyHandle,
    /// The joint axis in the child body's frame (the URDF axis), unit.
    pub axis_local: Vector,
    /// Effort limit from the URDF, N·m.
    pub effort: f64,
}

/// Handles of one arm.
#[derive(Clone, Debug)]
pub struct ArmHandles {
    /// The fixed base body.
    pub base: RigidBodyHandle,
    /// Joints A1…A7.
    pub joints: Vec<JointInfo>,
    /// The fingertip ball.
    pub fingertip: ColliderHandle,
    /// Every other collider of the arm (link capsules).
    pub links: Vec<ColliderHandle>,
}

/// The built world: everything rapier needs to step, and the handles the plant reads.
pub struct World {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub impulse_joints: ImpulseJointSet,
    pub multibody_joints: MultibodyJointSet,
    pub arms: Vec<ArmHandles>,
    pub parcel: RigidBodyHandle,
    pub parcel_collider: ColliderHandle,
    pub floor: ColliderHandle,
}

/// URDF pose (fixed-axis roll-pitch-yaw, R = Rz(y)·Ry(p)·Rx(r)) as a rapier pose.
pub fn urdf_pose(p: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Pose::from_parts(Vector::new(x, y, z), Rotation::from_euler(rapier3d_f64::glamx::EulerRot::ZYX, ya, pi, r))
}

fn vec3(v: [f64; 3]) -> Vector {
    Vector::new(v[0], v[1], v[2])
}

/// Mass properties of a URDF inertial, in the link frame.
fn inertial_mprops(i: &urdf_rs::Inertial) -> Option<MassProperties> {
    let m = i.mass.value;
    if m <= 0.0 {
        return None;
    }
    let t = &i.inertia;
    let r = urdf_pose(&i.origin).rotation;
    let local = Matrix::from_cols(
        Vector::new(t.ixx, t.ixy, t.ixz),
        Vector::new(t.ixy, t.iyy, t.iyz),
        Vector::new(t.ixz, t.iyz, t.izz),
    );
    // I_link = R I Rᵀ: the inertia of the inertial frame expressed in the link frame.
    let rm = Matrix::from_quat(r);
    let inertia = rm * local * rm.transpose();
    Some(MassProperties::with_inertia_matrix(vec3(i.origin.xyz.0), m, inertia))
}

/// The rotation taking rapier's revolute axis (x) onto `axis`.
fn x_to(axis: Vector) -> Rotation {
    Rotation::from_rotation_arc(Vector::X, axis)
}

struct ArmBuilder<'a> {
    robot: &'a urdf_rs::Robot,
    spec: &'a SceneSpec,
    /// Accumulated mass properties per body (merged fixed children).
    mprops: Vec<(RigidBodyHandle, MassProperties)>,
    arm: ArmHandles,
    fingertip: Option<ColliderHandle>,
}

impl ArmBuilder<'_> {
    fn add_mprops(&mut self, body: RigidBodyHandle, mp: MassProperties) {
        match self.mprops.iter_mut().find(|(b, _)| *b == body) {
            Some((_, acc)) => *acc += mp,
            None => self.mprops.push((body, mp)),
        }
    }

    /// Adds link `name` to `body` at `offset` (the link frame in the body frame); `body_world`
    /// is the body's world pose.
    fn link(&mut self, w: &mut World, name: &str, body: RigidBodyHandle, body_world: Pose, offset: Pose, depth: usize) -> Result<(), BuildError> {
        let robot = self.robot;
        let link = robot
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| BuildError::Urdf(format!("joint refers to missing link {name}")))?;
        if let Some(mp) = inertial_mprops(&link.inertial) {
            self.add_mprops(body, mp.transform_by(&offset));
        }
        let children: Vec<&urdf_rs::Joint> = robot.joints.iter().filter(|j| j.parent.link == name).collect();
        let spec = self.spec;
        if link.name == FINGERTIP_LINK {
            let mut spheres = link.collision.iter().filter(|c| matches!(c.geometry, urdf_rs::Geometry::Sphere { .. }));
            let (Some(sphere), None) = (spheres.next(), spheres.next()) else {
                return Err(BuildError::Unsupported(format!("link {FINGERTIP_LINK} must have exactly one collision sphere")));
            };
            let c = ColliderBuilder::ball(spec.fingertip_radius)
                .position(offset * urdf_pose(&sphere.origin))
                .density(0.0)
                .friction(spec.mu)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(InteractionGroups::new(GROUP_FINGERTIP, GROUP_PARCEL | GROUP_FLOOR, InteractionTestMode::And));
            self.fingertip = Some(w.colliders.insert_with_parent(c, body, &mut w.bodies));
        } else if !link.collision.is_empty() {
            return Err(BuildError::Unsupported(format!("collision geometry on link {name} (only the fingertip has one)")));
        } else if link.inertial.mass.value > 0.0 {
            for child in &children {
                let to = vec3(child.origin.xyz.0);
                if to.length() > 1e-9 {
                    let c = ColliderBuilder::capsule_from_endpoints(Vector::ZERO, to, plant_api::link_capsule_radius(depth))
                        .position(offset)
                        .density(0.0)
                        .friction(spec.mu)
                        .friction_combine_rule(CoefficientCombineRule::Min)
                        .collision_groups(InteractionGroups::new(GROUP_LINK, GROUP_PARCEL, InteractionTestMode::And));
                    let h = w.colliders.insert_with_parent(c, body, &mut w.bodies);
                    self.arm.links.push(h);
                }
            }
        }
        for j in children {
            let origin = urdf_pose(&j.origin);
            match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    self.link(w, &j.child.link, body, body_world, offset * origin, depth + 1)?;
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let axis = vec3(j.axis.xyz.0);
                    if axis.length().is_nan() || axis.length() <= 1e-9 {
                        return Err(BuildError::Unsupported(format!("joint {} has a zero axis", j.name)));
                    }
                    let axis = axis.normalize();
                    let frame1 = offset * origin;
                    let child_world = body_world * frame1;
                    let child = w.bodies.insert(RigidBodyBuilder::dynamic().pose(child_world).can_sleep(false));
                    let b = x_to(axis);
                    let mut joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                        .local_frame1(frame1 * Pose::from_rotation(b))
                        .local_frame2(Pose::from_rotation(b))
                        .contacts_enabled(false);
                    if j.joint_type == urdf_rs::JointType::Revolute && j.limit.lower.is_finite() && j.limit.upper.is_finite() {
                        joint = joint.limits(JointAxis::AngX, [j.limit.lower, j.limit.upper]);
                    }
                    w.multibody_joints
                        .insert(body, child, joint.build(), true)
                        .ok_or_else(|| BuildError::Unsupported(format!("joint {} closes a loop", j.name)))?;
                    let effort = j.limit.effort;
                    if !(effort.is_finite() && effort > 0.0) {
                        return Err(BuildError::Unsupported(format!("joint {} has no positive effort limit", j.name)));
                    }
                    self.arm.joints.push(JointInfo { name: j.name.clone(), child, parent: body, axis_local: axis, effort });
                    self.link(w, &j.child.link, child, child_world, Pose::IDENTITY, depth + 1)?;
                }
                ref other => return Err(BuildError::Unsupported(format!("joint {} of type {other:?}", j.name))),
            }
        }
        Ok(())
    }
}

/// World pose of arm `arm`'s base.
fn base_pose(spec: &SceneSpec, arm: usize) -> Pose {
    let [w, x, y, z] = spec.base_quat(arm);
    Pose::from_parts(vec3(spec.base_position(arm)), Rotation::from_xyzw(x, y, z, w))
}

/// Builds the scene `spec`: floor, both arms at `spec.arm_start_q` (at rest), the parcel at
/// its start.
///
/// # Errors
/// [`BuildError::Scene`] if `spec` does not validate; [`BuildError::Urdf`] or
/// [`BuildError::Unsupported`] if the URDF cannot be translated.
pub fn build(spec: &SceneSpec) -> Result<World, BuildError> {
    spec.validate()?;
    let robot = arm_urdf()?;
    let root = root_link(&robot)?;
    let mut w = World {
        bodies: RigidBodySet::new(),
        colliders: ColliderSet::new(),
        impulse_joints: ImpulseJointSet::new(),
        multibody_joints: MultibodyJointSet::new(),
        arms: Vec::with_capacity(N_ARMS),
        parcel: RigidBodyHandle::invalid(),
        parcel_collider: ColliderHandle::invalid(),
        floor: ColliderHandle::invalid(),
    };
    let ground = w.bodies.insert(RigidBodyBuilder::fixed());
    w.floor = w.colliders.insert_with_parent(
        ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
            .friction(spec.floor_friction)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(InteractionGroups::new(GROUP_FLOOR, GROUP_PARCEL | GROUP_FINGERTIP, InteractionTestMode::And)),
        ground,
        &mut w.bodies,
    );
    for arm in 0..N_ARMS {
        let pose = base_pose(spec, arm);
        let base = w.bodies.insert(RigidBodyBuilder::fixed().pose(pose));
        let mut b = ArmBuilder {
            robot: &robot,
            spec,
            mprops: Vec::new(),
            arm: ArmHandles { base, joints: Vec::new(), fingertip: ColliderHandle::invalid(), links: Vec::new() },
            fingertip: None,
        };
        b.link(&mut w, root, base, pose, Pose::IDENTITY, 0)?;
        if b.arm.joints.len() != N_JOINTS {
            return Err(BuildError::Unsupported(format!("the arm has {} actuated joints, not {N_JOINTS}", b.arm.joints.len())));
        }
        let Some(tip) = b.fingertip else {
            return Err(BuildError::Unsupported(format!("no link named {FINGERTIP_LINK}")));
        };
        b.arm.fingertip = tip;
        for (body, mp) in b.mprops {
            w.bodies[body].set_additional_mass_properties(mp, true);
        }
        w.arms.push(b.arm);
    }
    for arm in &w.arms {
        let link = w.multibody_joints.rigid_body_link(arm.joints[0].child).copied();
        if let Some(mb) = link.and_then(|l| w.multibody_joints.get_multibody_mut(l.multibody)) {
            mb.set_self_contacts_enabled(false);
            // The root is a fixed body: this turns the multibody's provisional free root joint
            // (6 dofs) into a fixed one, so the joints' dof indices are final.
            mb.forward_kinematics(&w.bodies, true);
            mb.update_rigid_bodies(&mut w.bodies, true);
            // rapier gives every revolute dof a default damping of 0.1 N·m·s/rad; the URDF (and
            // the MuJoCo plant) have none.
            mb.damping_mut().fill(0.0);
        }
    }
    // The parcel: box centre at the body origin, CoM offset, solid-box inertia about the CoM.
    let [sx, sy, sz] = spec.parcel_size;
    let m = spec.parcel_mass;
    let inertia = Vector::new(m / 12.0 * (sy * sy + sz * sz), m / 12.0 * (sx * sx + sz * sz), m / 12.0 * (sx * sx + sy * sy));
    let [px, py] = spec.parcel_start_xy;
    w.parcel = w.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(px, py, 0.5 * sz))
            .rotation(Vector::new(0.0, 0.0, spec.parcel_yaw))
            .additional_mass_properties(MassProperties::new(vec3(spec.parcel_com_offset), m, inertia))
            .can_sleep(false),
    );
    w.parcel_collider = w.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.5 * sx, 0.5 * sy, 0.5 * sz)
            .density(0.0)
            .friction(spec.mu.max(spec.floor_friction))
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(InteractionGroups::new(
                GROUP_PARCEL,
                GROUP_FLOOR | GROUP_LINK | GROUP_FINGERTIP,
                InteractionTestMode::And,
            )),
        w.parcel,
        &mut w.bodies,
    );
    Ok(w)
}
