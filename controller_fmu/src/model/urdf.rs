//! URDF → serial chain in Modern Robotics form (Lynch & Park ch. 4 and 8.3).
//!
//! The chain runs from the URDF's root link (the base, frame {s}) to a named tip link (frame
//! {b}, the end effector). Each revolute joint moves one *body*: its child link plus every link
//! rigidly attached beyond it (through fixed joints, or joints locked by the [`ChainMode`]) up to
//! the next moving joint. Links beyond the tip are still carried by the last body, so a tool,
//! fingertip or payload link adds its mass even when the tip frame is placed before it. Links
//! before the first moving joint are welded to the ground and do not appear.
//!
//! Frames and conventions:
//! * URDF `rpy` is fixed-axis roll-pitch-yaw, `R = Rz(y)·Ry(p)·Rx(r)`.
//! * Frame {i} of body i is at the body's centre of mass with the axes of the moving joint's
//!   child link frame (not the principal axes). Its spatial inertia is therefore
//!   `G_i = diag(I_c, m I₃)` (thesis eq. 3.34), with `I_c` the rotational inertia about the CoM in
//!   {i}'s axes, lumped over all the body's links by the parallel-axis theorem.
//! * `M_i` is the pose of {i} in {s} at θ = 0, `M` the home pose of the tip;
//!   `M_{i-1,i} = M_{i-1}⁻¹ M_i` (with `M_0 = I`, `M_{n+1} = M`) are the link-to-link frames of
//!   Newton–Euler.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};
use urdf_rs::{JointType, Robot};

use super::error::ModelError;
use super::se3::{adjoint, rotation, rpy_to_rotation, stack, trans_inv, transform, translation};

/// The tip link used unless another is named: the fingertip sphere's centre.
pub const DEFAULT_TIP: &str = "fingertip";

/// Which of the chain's revolute joints move: for the model, the joints of the chain; for the
/// controller, the joints of its task-space law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChainMode {
    /// Joint A3 (index 2) is held at θ₃ = 0 and its link welded to link 2: the thesis's 6-DoF arm
    /// with a square body Jacobian (`Arm<6>`).
    #[default]
    LockedA3,
    /// Every revolute joint moves (seven for the iiwa: `Arm<7>`), with a null-space posture task
    /// in the controller.
    Full7,
}

/// The joints that move with A3 held: A1, A2, A4, A5, A6, A7 as indices into A1…A7.
pub const LOCKED_A3_DOFS: [usize; 6] = [0, 1, 3, 4, 5, 6];
/// All seven joints, A1…A7.
pub const FULL7_DOFS: [usize; 7] = [0, 1, 2, 3, 4, 5, 6];

impl ChainMode {
    /// The 0-based indices, among the chain's revolute joints, held at θ = 0.
    pub const fn locked_joints(self) -> &'static [usize] {
        match self {
            ChainMode::Full7 => &[],
            ChainMode::LockedA3 => &[2],
        }
    }

    /// The indices of the joints that move, among A1…A7.
    pub const fn dofs(self) -> &'static [usize] {
        match self {
            ChainMode::Full7 => &FULL7_DOFS,
            ChainMode::LockedA3 => &LOCKED_A3_DOFS,
        }
    }
}

/// Limits of one joint, from its URDF `<limit>`: rad, rad/s, N·m. A continuous joint has
/// infinite position limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad).
    pub lower: f64,
    /// Upper position limit (rad).
    pub upper: f64,
    /// Velocity limit (rad/s).
    pub velocity: f64,
    /// Torque limit (N·m).
    pub effort: f64,
}

/// One moving joint of a [`SerialChain`] and the body it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainJoint {
    /// The URDF joint name.
    pub name: String,
    /// The joint's child link, whose frame orients frame {i}.
    pub link: String,
    /// Further links welded to this body (fixed or locked joints), lumped into its inertia.
    pub lumped_links: Vec<String>,
    /// Position, velocity and torque limits.
    pub limits: JointLimits,
    /// The joint's unit axis in its child link frame, as the URDF gives it (normalised).
    pub axis: Vector3<f64>,
    /// Screw axis in the space (base) frame at θ = 0, `S_i = [ω̂; −ω̂ × q]`.
    pub screw_space: Vector6<f64>,
    /// Screw axis in the tip frame at θ = 0, `B_i = Ad_{M⁻¹} S_i`.
    pub screw_body: Vector6<f64>,
    /// Pose in {s} at θ = 0 of the joint's child link frame.
    pub link_frame: Matrix4<f64>,
    /// `M_i`: pose in {s} at θ = 0 of the body's CoM frame {i}.
    pub com_frame: Matrix4<f64>,
    /// `G_i = diag(I_c, m I₃)`: the body's spatial inertia in {i} (eq. 3.34).
    pub spatial_inertia: Matrix6<f64>,
}

impl ChainJoint {
    /// The body's mass (kg).
    pub fn mass(&self) -> f64 {
        self.spatial_inertia[(3, 3)]
    }

    /// The body's rotational inertia about its CoM, in {i}'s axes (kg·m²).
    pub fn rotational_inertia(&self) -> Matrix3<f64> {
        self.spatial_inertia.fixed_view::<3, 3>(0, 0).into_owned()
    }
}

/// A serial chain of revolute joints read from a URDF; see the [module docs](self).
#[derive(Clone, Debug, PartialEq)]
pub struct SerialChain {
    base_link: String,
    tip_link: String,
    mode: ChainMode,
    home: Matrix4<f64>,
    joints: Vec<ChainJoint>,
    locked: Vec<String>,
}

/// Mass, first moment and rotational inertia about a frame's origin, in that frame's axes: the
/// form in which rigidly joined links add.
#[derive(Clone, Copy, Debug)]
struct Inertia10 {
    mass: f64,
    first_moment: Vector3<f64>,
    inertia_origin: Matrix3<f64>,
}

impl Inertia10 {
    const ZERO: Self = Self {
        mass: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        inertia_origin: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Adds a body of mass `m` with CoM `c` and rotational inertia `i_c` about the CoM (parallel
    /// axis: `I_o = I_c + m(|c|² I − c cᵀ)`).
    fn add(&mut self, m: f64, c: &Vector3<f64>, i_c: &Matrix3<f64>) {
        self.mass += m;
        self.first_moment += c * m;
        self.inertia_origin += i_c + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    }

    /// CoM and rotational inertia about it; the origin and zero for a massless body.
    fn about_com(&self) -> (Vector3<f64>, Matrix3<f64>) {
        if self.mass <= 0.0 {
            return (Vector3::zeros(), Matrix3::zeros());
        }
        let c = self.first_moment / self.mass;
        let i_c = self.inertia_origin - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * self.mass;
        (c, i_c)
    }
}

/// A body while its links are gathered.
struct BodyBuilder {
    name: String,
    link: String,
    lumped_links: Vec<String>,
    limits: JointLimits,
    axis: Vector3<f64>,
    screw_space: Vector6<f64>,
    link_frame: Matrix4<f64>,
    inertia: Inertia10,
}

fn origin_transform(origin: &urdf_rs::Pose) -> Matrix4<f64> {
    let [r, p, y] = origin.rpy.0;
    let [x, yy, z] = origin.xyz.0;
    transform(&rpy_to_rotation(r, p, y), &Vector3::new(x, yy, z))
}

fn joint_kind(kind: &JointType) -> &'static str {
    match kind {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

fn joint_limits(joint: &urdf_rs::Joint) -> Result<JointLimits, ModelError> {
    let l = &joint.limit;
    let limits = if joint.joint_type == JointType::Continuous {
        JointLimits { lower: f64::NEG_INFINITY, upper: f64::INFINITY, velocity: l.velocity, effort: l.effort }
    } else {
        JointLimits { lower: l.lower, upper: l.upper, velocity: l.velocity, effort: l.effort }
    };
    // `!(a <= b)` also rejects NaN.
    let valid = limits.lower <= limits.upper && limits.velocity >= 0.0 && limits.effort >= 0.0;
    if !valid {
        return Err(ModelError::InvalidLimits { joint: joint.name.clone() });
    }
    Ok(limits)
}

/// A link's inertial as (mass, CoM, rotational inertia about the CoM) in the link frame.
fn link_inertial(link: &urdf_rs::Link) -> Result<(f64, Vector3<f64>, Matrix3<f64>), ModelError> {
    let inertial = &link.inertial;
    let i = &inertial.inertia;
    let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let t = origin_transform(&inertial.origin);
    let r = rotation(&t);
    let m = inertial.mass.value;
    let i_c = r * local * r.transpose();
    let c = translation(&t);
    if m < 0.0 || !m.is_finite() || !i_c.iter().chain(c.iter()).all(|x| x.is_finite()) {
        return Err(ModelError::InvalidInertial { link: link.name.clone() });
    }
    Ok((m, c, i_c))
}

impl SerialChain {
    /// Reads a chain from URDF text, from its root link to `tip`.
    ///
    /// # Errors
    /// [`ModelError::Urdf`] for unreadable XML, and the structural errors of
    /// [`from_robot`](Self::from_robot).
    pub fn from_urdf_str(urdf: &str, tip: &str, mode: ChainMode) -> Result<Self, ModelError> {
        Self::from_robot(&urdf_rs::read_from_string(urdf)?, tip, mode)
    }

    /// Reads a chain from a URDF file, from its root link to `tip`.
    ///
    /// # Errors
    /// As [`from_urdf_str`](Self::from_urdf_str), and [`ModelError::Urdf`] if the file cannot
    /// be read.
    pub fn from_urdf_file(path: impl AsRef<Path>, tip: &str, mode: ChainMode) -> Result<Self, ModelError> {
        Self::from_robot(&urdf_rs::read_file(path)?, tip, mode)
    }

    /// Builds the chain from a parsed URDF.
    ///
    /// # Errors
    /// Every error names the offending joint or link: a joint that is not revolute, continuous
    /// or fixed, or is a mimic joint ([`ModelError::UnsupportedJoint`]); a link with two child
    /// joints ([`ModelError::Branching`]) or two parents ([`ModelError::MultipleParents`]); a
    /// missing tip ([`ModelError::MissingLink`]); a revolute joint beyond the tip
    /// ([`ModelError::MovingJointBeyondTip`]); loops, unconnected links, dangling joint
    /// references, zero axes, invalid limits or inertials; a locked joint the chain lacks.
    pub fn from_robot(robot: &Robot, tip: &str, mode: ChainMode) -> Result<Self, ModelError> {
        let mut links = HashMap::new();
        for link in &robot.links {
            if links.insert(link.name.as_str(), link).is_some() {
                return Err(ModelError::DuplicateLink { link: link.name.clone() });
            }
        }
        let mut parent_of = HashMap::new(); // child link → joint
        let mut child_of = HashMap::new(); // parent link → joint
        for joint in &robot.joints {
            for link in [&joint.parent.link, &joint.child.link] {
                if !links.contains_key(link.as_str()) {
                    return Err(ModelError::DanglingJoint { joint: joint.name.clone(), link: link.clone() });
                }
            }
            if !matches!(joint.joint_type, JointType::Revolute | JointType::Continuous | JointType::Fixed) {
                let kind = joint_kind(&joint.joint_type).to_owned();
                return Err(ModelError::UnsupportedJoint { joint: joint.name.clone(), kind });
            }
            if joint.mimic.is_some() {
                let kind = "a mimic joint".to_owned();
                return Err(ModelError::UnsupportedJoint { joint: joint.name.clone(), kind });
            }
            if let Some(other) = parent_of.insert(joint.child.link.as_str(), joint) {
                return Err(ModelError::MultipleParents {
                    joint: joint.name.clone(),
                    link: joint.child.link.clone(),
                    other: other.name.clone(),
                });
            }
            if let Some(other) = child_of.insert(joint.parent.link.as_str(), joint) {
                return Err(ModelError::Branching {
                    joint: joint.name.clone(),
                    link: joint.parent.link.clone(),
                    other: other.name.clone(),
                });
            }
        }
        if !links.contains_key(tip) {
            return Err(ModelError::MissingLink { link: tip.to_owned() });
        }
        // Up from the tip to the root; with ≤ 1 parent per link this ends or loops.
        let mut root = tip;
        for _ in 0..=robot.joints.len() {
            match parent_of.get(root) {
                Some(joint) => root = joint.parent.link.as_str(),
                None => break,
            }
        }
        if let Some(joint) = parent_of.get(root) {
            return Err(ModelError::Cycle { joint: joint.name.clone() });
        }
        // Down from the root: with ≤ 1 child per link this is the whole chain.
        let mut path = Vec::with_capacity(robot.joints.len());
        let mut link = root;
        while let Some(joint) = child_of.get(link) {
            path.push(*joint);
            link = joint.child.link.as_str();
        }
        if path.len() + 1 != robot.links.len() {
            let on_path = |name: &str| name == root || path.iter().any(|j| j.child.link == name);
            let stray = robot.links.iter().find(|l| !on_path(&l.name)).map_or_else(String::new, |l| l.name.clone());
            return Err(ModelError::Disconnected { link: stray, root: root.to_owned() });
        }

        let locked_indices = mode.locked_joints();
        let mut bodies: Vec<BodyBuilder> = Vec::new();
        let mut locked = Vec::new();
        let mut revolute_index = 0;
        let mut home = (root == tip).then(Matrix4::identity);
        let mut frame = Matrix4::identity(); // the current link frame in {s} at θ = 0
        for joint in path {
            frame *= origin_transform(&joint.origin);
            let revolute = joint.joint_type != JointType::Fixed;
            if revolute && home.is_some() {
                return Err(ModelError::MovingJointBeyondTip { joint: joint.name.clone(), tip: tip.to_owned() });
            }
            let moving = revolute && !locked_indices.contains(&revolute_index);
            let limits = if revolute {
                revolute_index += 1;
                Some(joint_limits(joint)?)
            } else {
                None
            };
            if revolute && !moving {
                locked.push(joint.name.clone());
            }
            if let (true, Some(limits)) = (moving, limits) {
                let axis = Vector3::from(joint.axis.xyz.0);
                let norm = axis.norm();
                if norm <= 1e-12 || !norm.is_finite() {
                    return Err(ModelError::InvalidAxis { joint: joint.name.clone() });
                }
                let axis = axis / norm;
                let w = rotation(&frame) * axis;
                let q = translation(&frame);
                bodies.push(BodyBuilder {
                    name: joint.name.clone(),
                    link: joint.child.link.clone(),
                    lumped_links: Vec::new(),
                    limits,
                    axis,
                    screw_space: stack(&w, &(-w.cross(&q))),
                    link_frame: frame,
                    inertia: Inertia10::ZERO,
                });
            }
            let child = links[joint.child.link.as_str()];
            let (m, c, i_c) = link_inertial(child)?;
            if let Some(body) = bodies.last_mut() {
                // The child link's pose in the body's link frame.
                let rel = trans_inv(&body.link_frame) * frame;
                let r = rotation(&rel);
                body.inertia.add(m, &(r * c + translation(&rel)), &(r * i_c * r.transpose()));
                if !moving {
                    body.lumped_links.push(child.name.clone());
                }
            }
            if joint.child.link == tip {
                home = Some(frame);
            }
        }
        if let Some(&index) = locked_indices.iter().find(|&&i| i >= revolute_index) {
            return Err(ModelError::LockedJointMissing { index, dof: revolute_index });
        }
        let home = home.ok_or_else(|| ModelError::MissingLink { link: tip.to_owned() })?;

        let home_inv_ad = adjoint(&trans_inv(&home));
        let joints = bodies
            .into_iter()
            .map(|b| {
                let (c, i_c) = b.inertia.about_com();
                let mut g = Matrix6::zeros();
                g.fixed_view_mut::<3, 3>(0, 0).copy_from(&i_c);
                g.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Matrix3::identity() * b.inertia.mass));
                ChainJoint {
                    name: b.name,
                    link: b.link,
                    lumped_links: b.lumped_links,
                    limits: b.limits,
                    axis: b.axis,
                    screw_space: b.screw_space,
                    screw_body: home_inv_ad * b.screw_space,
                    link_frame: b.link_frame,
                    com_frame: b.link_frame * transform(&Matrix3::identity(), &c),
                    spatial_inertia: g,
                }
            })
            .collect();
        Ok(Self { base_link: root.to_owned(), tip_link: tip.to_owned(), mode, home, joints, locked })
    }

    /// Degrees of freedom: the number of moving joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The moving joints, base to tip.
    pub fn joints(&self) -> &[ChainJoint] {
        &self.joints
    }

    /// `M`: the tip pose in {s} at θ = 0.
    pub fn home(&self) -> &Matrix4<f64> {
        &self.home
    }

    /// The root link, frame {s}.
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// The tip link, frame {b}.
    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// The chain mode it was built with.
    pub fn mode(&self) -> ChainMode {
        self.mode
    }

    /// The names of the revolute joints held at θ = 0 by the mode.
    pub fn locked_joints(&self) -> &[String] {
        &self.locked
    }

    /// `[M_{0,1}, M_{1,2}, …, M_{n-1,n}, M_{n,n+1}]`: each CoM frame in the previous one at
    /// θ = 0, the last being the tip frame in {n} (MR ch. 8.3's `Mlist`).
    pub fn link_to_link(&self) -> Vec<Matrix4<f64>> {
        let frames: Vec<_> = self.joints.iter().map(|j| j.com_frame).chain([self.home]).collect();
        let mut prev = Matrix4::identity();
        frames
            .into_iter()
            .map(|m| {
                let rel = trans_inv(&prev) * m;
                prev = m;
                rel
            })
            .collect()
    }

    /// `A_i = Ad_{M_i⁻¹} S_i`: each joint's screw axis in its own body's CoM frame {i}.
    pub fn screw_axes_com(&self) -> Vec<Vector6<f64>> {
        self.joints.iter().map(|j| adjoint(&trans_inv(&j.com_frame)) * j.screw_space).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::IIWA14_URDF;

    fn chain(urdf: &str, tip: &str) -> Result<SerialChain, ModelError> {
        SerialChain::from_urdf_str(urdf, tip, ChainMode::Full7)
    }

    /// A two-link URDF skeleton; `extra` is spliced in before `</robot>`.
    fn two_links(joint2: &str, extra: &str) -> String {
        format!(
            r#"<robot name="t">
              <link name="base"/>
              <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
              <link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
              <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
                <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
              {joint2}
              {extra}
            </robot>"#
        )
    }

    const J2_REVOLUTE: &str = r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 0 1"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"#;

    #[test]
    fn iiwa_chain_structure_limits_and_lumping() {
        let c = chain(IIWA14_URDF, DEFAULT_TIP).expect("iiwa14.urdf");
        assert_eq!(c.dof(), 7);
        assert_eq!(c.base_link(), "iiwa_link_0");
        let names: Vec<_> = c.joints().iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, (1..=7).map(|i| format!("iiwa_joint_{i}")).collect::<Vec<_>>());
        assert_eq!(c.joints()[6].lumped_links, ["iiwa_link_flange", "fingertip"]);
        let effort: Vec<_> = c.joints().iter().map(|j| j.limits.effort).collect();
        assert_eq!(effort, [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]);
        assert_eq!(c.joints()[6].limits.upper, 3.05432619099);
        assert_eq!(c.joints()[1].limits.lower, -2.09439510239);
        assert_eq!(c.joints()[3].limits.velocity, 1.3089969389957472);
        let masses: Vec<_> = c.joints().iter().map(|j| j.mass()).collect();
        assert_eq!(masses, [5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2 + 0.3]);
        // Link 7 + fingertip: CoM at (1.2·0.02 + 0.3·(0.045 + 0.06 − 0.01)) / 1.5 = 0.035 on z7, and
        // I_xx = 0.001 + 0.0003 + 1.2·0.015² + 0.3·0.06² (parallel axis about the joint CoM).
        let j7 = &c.joints()[6];
        let c7 = trans_inv(&j7.link_frame) * j7.com_frame;
        assert!((translation(&c7) - Vector3::new(0.0, 0.0, 0.035)).norm() < 1e-15);
        assert!((rotation(&c7) - Matrix3::identity()).amax() < 1e-15);
        let ixx = 0.001 + 0.0003 + 1.2 * 0.015f64.powi(2) + 0.3 * 0.06f64.powi(2);
        let expected = Matrix3::from_diagonal(&Vector3::new(ixx, ixx, 0.0012));
        assert!((j7.rotational_inertia() - expected).amax() < 1e-15);
        // Home tip: stacked along z, 1.366 m up (A1 0.1575 + … + flange 0.045 + tool 0.06).
        let z = 0.1575 + 0.2025 + 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045 + 0.06;
        assert!((translation(c.home()) - Vector3::new(0.0, 0.0, z)).norm() < 1e-14);
        // All axes vertical at home; A2, A4, A6 horizontal.
        for (i, j) in c.joints().iter().enumerate() {
            let w = Vector3::new(j.screw_space[0], j.screw_space[1], j.screw_space[2]);
            assert!((w.norm() - 1.0).abs() < 1e-15);
            assert!((w.z.abs() - if i % 2 == 0 { 1.0 } else { 0.0 }).abs() < 1e-15, "axis {i}: {w}");
        }
    }

    #[test]
    fn lumping_uses_parallel_axis_and_rotation() {
        // Body a (unit mass at its origin, I = diag(1, 2, 3)) plus link c welded 1 m up and rolled
        // by π/2 (same mass and inertia in its frame). Combined: mass 2, CoM 0.5 m up;
        // a: diag(1, 2, 3) + 1·0.5² on xx, yy; c: Rx(π/2) diag(1,2,3) Rx(π/2)ᵀ = diag(1, 3, 2), + 0.25.
        let urdf = r#"<robot name="t">
          <link name="base"/>
          <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="2" iyz="0" izz="3"/></inertial></link>
          <link name="c"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="2" iyz="0" izz="3"/></inertial></link>
          <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0.3 0 0" rpy="0 0 0.7"/>
            <axis xyz="0 0 2"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
          <joint name="weld" type="fixed"><parent link="a"/><child link="c"/><origin xyz="0 0 1" rpy="1.5707963267948966 0 0"/></joint>
        </robot>"#;
        let c = chain(urdf, "a").expect("valid");
        assert_eq!(c.dof(), 1);
        let j = &c.joints()[0];
        assert_eq!(j.lumped_links, ["c"]);
        let expected = Matrix6::from_diagonal(&Vector6::new(2.5, 5.5, 5.0, 2.0, 2.0, 2.0));
        assert!((j.spatial_inertia - expected).amax() < 1e-15, "{}", j.spatial_inertia);
        // Frame {1}: CoM 0.5 m above the joint, axes of link a (yaw 0.7 about z).
        let expected_m1 = transform(&rpy_to_rotation(0.0, 0.0, 0.7), &Vector3::new(0.3, 0.0, 0.5));
        assert!((j.com_frame - expected_m1).amax() < 1e-15);
        // Axis normalised: S = [z; −z × (0.3, 0, 0)] = [0 0 1 0 −0.3 0].
        assert!((j.screw_space - Vector6::new(0.0, 0.0, 1.0, 0.0, -0.3, 0.0)).norm() < 1e-15);
        // Tip a: home is link a's frame; B = Ad_{M⁻¹} S = [0 0 1 0 0 0].
        assert!((j.screw_body - Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn link_to_link_frames_chain_back_to_com_frames_and_home() {
        let c = chain(IIWA14_URDF, DEFAULT_TIP).expect("iiwa14.urdf");
        let rel = c.link_to_link();
        assert_eq!(rel.len(), 8);
        let mut acc = Matrix4::identity();
        for (i, m) in rel.iter().enumerate() {
            acc *= m;
            let expected = c.joints().get(i).map_or(*c.home(), |j| j.com_frame);
            assert!((acc - expected).amax() < 1e-14);
        }
        // A_i of a z-axis joint in a frame with the link's axes is [0 0 1; −z × c_offset].
        for (a, j) in c.screw_axes_com().iter().zip(c.joints()) {
            let offset = translation(&(trans_inv(&j.link_frame) * j.com_frame));
            let expected = stack(&Vector3::z(), &(-Vector3::z().cross(&(-offset))));
            assert!((a - expected).norm() < 1e-14, "{a} vs {expected}");
        }
    }

    #[test]
    fn locked_a3_welds_link_3_to_link_2() {
        let full = chain(IIWA14_URDF, DEFAULT_TIP).expect("full");
        let locked = SerialChain::from_urdf_str(IIWA14_URDF, DEFAULT_TIP, ChainMode::LockedA3).expect("locked");
        assert_eq!(locked.dof(), 6);
        assert_eq!(locked.locked_joints(), ["iiwa_joint_3"]);
        assert_eq!(locked.joints()[1].lumped_links, ["iiwa_link_3"]);
        assert_eq!(locked.joints()[1].mass(), 6.35 + 3.5);
        assert_eq!(locked.joints()[2].name, "iiwa_joint_4");
        assert_eq!(locked.home(), full.home());
    }

    #[test]
    fn shorter_tip_keeps_the_mass_beyond_it() {
        let c = chain(IIWA14_URDF, "iiwa_link_flange").expect("flange tip");
        assert_eq!(c.joints()[6].mass(), 1.5);
        let z = 0.1575 + 0.2025 + 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045;
        assert!((translation(c.home()).z - z).abs() < 1e-14);
    }

    #[test]
    fn malformed_urdfs_are_rejected_naming_the_joint_or_link() {
        let ok = two_links(J2_REVOLUTE, "");
        assert_eq!(chain(&ok, "b").expect("valid").dof(), 2);

        let prismatic = two_links(
            r#"<joint name="slider" type="prismatic"><parent link="a"/><child link="b"/>
               <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>"#,
            "",
        );
        let e = chain(&prismatic, "b").unwrap_err();
        assert!(matches!(&e, ModelError::UnsupportedJoint { joint, kind } if joint == "slider" && kind == "prismatic"), "{e}");
        assert!(e.to_string().contains("slider"));

        let branch = two_links(
            J2_REVOLUTE,
            r#"<link name="c"/><joint name="side" type="fixed"><parent link="a"/><child link="c"/></joint>"#,
        );
        let e = chain(&branch, "b").unwrap_err();
        assert!(matches!(&e, ModelError::Branching { joint, link, other } if joint == "side" && link == "a" && other == "j2"), "{e}");
        assert!(e.to_string().contains("side"));

        let e = chain(&ok, "nowhere").unwrap_err();
        assert!(matches!(&e, ModelError::MissingLink { link } if link == "nowhere"), "{e}");

        let e = chain(&ok, "a").unwrap_err();
        assert!(matches!(&e, ModelError::MovingJointBeyondTip { joint, .. } if joint == "j2"), "{e}");

        let two_parents = two_links(J2_REVOLUTE, r#"<joint name="again" type="fixed"><parent link="base"/><child link="b"/></joint>"#);
        let e = chain(&two_parents, "b").unwrap_err();
        assert!(matches!(&e, ModelError::MultipleParents { joint, .. } if joint == "again"), "{e}");

        let dangling = two_links(J2_REVOLUTE, r#"<joint name="ghost" type="fixed"><parent link="b"/><child link="nope"/></joint>"#);
        let e = chain(&dangling, "b").unwrap_err();
        assert!(matches!(&e, ModelError::DanglingJoint { joint, link } if joint == "ghost" && link == "nope"), "{e}");

        let stray = two_links(J2_REVOLUTE, r#"<link name="island"/>"#);
        let e = chain(&stray, "b").unwrap_err();
        assert!(matches!(&e, ModelError::Disconnected { link, .. } if link == "island"), "{e}");

        let zero_axis = two_links(
            r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/>
               <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"#,
            "",
        );
        let e = chain(&zero_axis, "b").unwrap_err();
        assert!(matches!(&e, ModelError::InvalidAxis { joint } if joint == "j2"), "{e}");

        let bad_limits = two_links(
            r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
               <limit lower="1" upper="-1" effort="10" velocity="1"/></joint>"#,
            "",
        );
        let e = chain(&bad_limits, "b").unwrap_err();
        assert!(matches!(&e, ModelError::InvalidLimits { joint } if joint == "j2"), "{e}");

        let looped = r#"<robot name="t"><link name="base"/><link name="a"/><link name="b"/>
          <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
          <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
        let e = chain(looped, "a").unwrap_err();
        assert!(matches!(&e, ModelError::Cycle { joint } if joint == "ab" || joint == "ba"), "{e}");

        let e = SerialChain::from_urdf_str(&ok, "b", ChainMode::LockedA3).unwrap_err();
        assert!(matches!(e, ModelError::LockedJointMissing { index: 2, dof: 2 }), "{e}");

        assert!(matches!(chain("<robot", "b"), Err(ModelError::Urdf(_))));
    }

    #[test]
    fn continuous_joint_has_infinite_position_limits() {
        let urdf = two_links(
            r#"<joint name="j2" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
               <limit effort="10" velocity="1"/></joint>"#,
            "",
        );
        let c = chain(&urdf, "b").expect("valid");
        assert_eq!(c.joints()[1].limits.lower, f64::NEG_INFINITY);
        assert_eq!(c.joints()[1].limits.upper, f64::INFINITY);
    }
}
