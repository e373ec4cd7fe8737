//! The arm model: constant data of one serial arm with `N` moving joints, precomputed for the
//! allocation-free per-θ computations of [`kinematics`](super::kinematics),
//! [`dynamics`](super::dynamics) and [`ik`](super::ik).

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, SVector, Vector3};

use super::error::ModelError;
use super::se3::{is_rigid_transform, rotation, trans_inv, translation};
use super::urdf::{ChainMode, DEFAULT_TIP, SerialChain};
use super::IIWA14_URDF;

/// Gravity in the world frame unless set otherwise (m/s²).
pub const DEFAULT_GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Joint limits as vectors, joint i at index i (rad, rad/s, N·m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits<const N: usize> {
    /// Lower position limits (rad).
    pub position_lower: SVector<f64, N>,
    /// Upper position limits (rad).
    pub position_upper: SVector<f64, N>,
    /// Velocity limits (rad/s).
    pub velocity: SVector<f64, N>,
    /// Torque limits (N·m).
    pub effort: SVector<f64, N>,
}

impl<const N: usize> Limits<N> {
    /// θ clamped into the position limits.
    pub fn clamp_position(&self, theta: &SVector<f64, N>) -> SVector<f64, N> {
        theta.zip_zip_map(&self.position_lower, &self.position_upper, |t, lo, hi| t.clamp(lo, hi))
    }

    /// Whether θ lies within the position limits.
    pub fn contains_position(&self, theta: &SVector<f64, N>) -> bool {
        (0..N).all(|i| self.position_lower[i] <= theta[i] && theta[i] <= self.position_upper[i])
    }
}

/// The axis a joint turns about, in its own frame (the child link's).
#[derive(Clone, Copy, Debug)]
pub(super) enum JointAxis {
    /// `sign · e_index`, as URDFs mostly give it: the turn mixes two of the frame's columns.
    Coordinate { index: usize, sign: f64 },
    /// Any other unit axis.
    General(Vector3<f64>),
}

impl JointAxis {
    /// The axis of a unit vector.
    fn of(axis: &Vector3<f64>) -> Self {
        match (0..3).find(|&k| (0..3).all(|j| (j == k) == (axis[j] != 0.0))) {
            Some(index) => Self::Coordinate { index, sign: axis[index].signum() },
            None => Self::General(*axis),
        }
    }

    /// Turns the frame rotation `r` by θ about the axis, `r e^{[a]θ}`, and returns the axis in
    /// the frame `r` maps to, `w = r a` (the same before and after the turn). Inlined: as a
    /// call, `r` went through memory.
    #[inline(always)]
    pub(super) fn turn(&self, r: &mut Matrix3<f64>, theta: f64) -> Vector3<f64> {
        let (s, c) = theta.sin_cos();
        match *self {
            Self::Coordinate { index, sign } => {
                // About e_k, with (k, a, b) cyclic: e_a → c e_a + s e_b, e_b → c e_b − s e_a.
                let (a, b) = ((index + 1) % 3, (index + 2) % 3);
                let s = sign * s;
                let (ra, rb) = (r.column(a).into_owned(), r.column(b).into_owned());
                r.set_column(a, &(ra * c + rb * s));
                r.set_column(b, &(rb * c - ra * s));
                r.column(index) * sign
            }
            Self::General(axis) => {
                // Rodrigues, e^{[a]θ} = c I + s [a] + (1 − c) a aᵀ, and r [a] = [w] r:
                // r e^{[a]θ} = c r + s [w] r + (1 − c) w aᵀ, column by column.
                let w = *r * axis;
                let mut turned = Matrix3::zeros();
                for k in 0..3 {
                    let rk = r.column(k).into_owned();
                    turned.set_column(k, &(rk * c + w.cross(&rk) * s + w * ((1.0 - c) * axis[k])));
                }
                *r = turned;
                w
            }
        }
    }
}

/// A moving joint: its frame (the child link's) at θ = 0 in the previous moving joint's frame
/// (or the base's), fixed and locked joints between them folded in, and its axis.
#[derive(Clone, Copy, Debug)]
pub(super) struct Joint {
    pub(super) placement_rotation: Matrix3<f64>,
    pub(super) placement_translation: Vector3<f64>,
    pub(super) axis: JointAxis,
}

/// A body's inertia: mass, its CoM in its joint's frame, and the rotational inertia about the
/// CoM in that frame's axes (and its diagonal when it is diagonal, as the iiwa's URDF gives them:
/// turning it into {s} then costs half the products).
#[derive(Clone, Copy, Debug)]
pub(super) struct Body {
    pub(super) mass: f64,
    pub(super) com: Vector3<f64>,
    pub(super) inertia: Matrix3<f64>,
    pub(super) inertia_diagonal: Option<Vector3<f64>>,
}

/// One arm with `N` moving joints: `Arm<7>` for [`ChainMode::Full7`], `Arm<6>` for
/// [`ChainMode::LockedA3`].
///
/// Frames: {s} is the arm's base (the URDF root link), in which the space Jacobian, the link
/// frames and [`Kinematics::pose`](super::Kinematics::pose) are expressed; {b} is the tip (end
/// effector), in which body twists and wrenches are. The base sits at `T_world_base` in the world
/// ([`with_base_pose`](Self::with_base_pose)); that pose changes only the world-frame
/// conveniences and the direction of gravity in {s}, never a body-frame quantity.
///
/// Construction allocates; every per-configuration method afterwards is allocation-free.
#[derive(Clone, Debug)]
pub struct Arm<const N: usize> {
    pub(super) chain: SerialChain,
    pub(super) joints: [Joint; N],
    pub(super) bodies: [Body; N],
    /// The tip frame in the last joint's frame.
    pub(super) tip_rotation: Matrix3<f64>,
    pub(super) tip_translation: Vector3<f64>,
    pub(super) limits: Limits<N>,
    pub(super) base: Matrix4<f64>,
    pub(super) gravity_world: Vector3<f64>,
    pub(super) gravity_base: Vector3<f64>,
}

impl<const N: usize> Arm<N> {
    /// The model of a chain, base at the world origin, gravity [`DEFAULT_GRAVITY`].
    ///
    /// # Errors
    /// [`ModelError::DofMismatch`] if the chain does not have `N` moving joints;
    /// [`ModelError::DegenerateInertia`] if a body has no mass or a rotational inertia that is not
    /// positive definite (which keeps M(θ) positive definite for every θ).
    pub fn from_chain(chain: SerialChain) -> Result<Self, ModelError> {
        if chain.dof() != N {
            return Err(ModelError::DofMismatch { expected: N, found: chain.dof() });
        }
        let joints = chain.joints();
        for j in joints {
            let pd = j.rotational_inertia().cholesky().is_some();
            if !(j.mass() > 0.0 && pd) {
                return Err(ModelError::DegenerateInertia { joint: j.name.clone() });
            }
        }
        // Each joint's frame in the previous one's at θ = 0.
        let parent_frame = |i: usize| if i == 0 { Matrix4::identity() } else { joints[i - 1].link_frame };
        let placements: [Matrix4<f64>; N] = std::array::from_fn(|i| trans_inv(&parent_frame(i)) * joints[i].link_frame);
        let joint_models = std::array::from_fn(|i| Joint {
            placement_rotation: rotation(&placements[i]),
            placement_translation: translation(&placements[i]),
            axis: JointAxis::of(&joints[i].axis),
        });
        let bodies = std::array::from_fn(|i| {
            let inertia = joints[i].rotational_inertia();
            let diagonal = inertia == Matrix3::from_diagonal(&inertia.diagonal());
            Body {
                mass: joints[i].mass(),
                com: translation(&(trans_inv(&joints[i].link_frame) * joints[i].com_frame)),
                inertia,
                inertia_diagonal: diagonal.then(|| inertia.diagonal()),
            }
        });
        let limit = |f: fn(&super::urdf::JointLimits) -> f64| SVector::<f64, N>::from_fn(|i, _| f(&joints[i].limits));
        let limits = Limits {
            position_lower: limit(|l| l.lower),
            position_upper: limit(|l| l.upper),
            velocity: limit(|l| l.velocity),
            effort: limit(|l| l.effort),
        };
        let tip = trans_inv(&parent_frame(N)) * chain.home();
        Ok(Self {
            joints: joint_models,
            bodies,
            tip_rotation: rotation(&tip),
            tip_translation: translation(&tip),
            limits,
            base: Matrix4::identity(),
            gravity_world: DEFAULT_GRAVITY,
            gravity_base: DEFAULT_GRAVITY,
            chain,
        })
    }

    /// The model of a URDF given as text, from its root link to `tip`.
    ///
    /// # Errors
    /// As [`SerialChain::from_urdf_str`] and [`from_chain`](Self::from_chain).
    pub fn from_urdf_str(urdf: &str, tip: &str, mode: ChainMode) -> Result<Self, ModelError> {
        Self::from_chain(SerialChain::from_urdf_str(urdf, tip, mode)?)
    }

    /// The model of a URDF file, from its root link to `tip`.
    ///
    /// # Errors
    /// As [`SerialChain::from_urdf_file`] and [`from_chain`](Self::from_chain).
    pub fn from_urdf_file(path: impl AsRef<Path>, tip: &str, mode: ChainMode) -> Result<Self, ModelError> {
        Self::from_chain(SerialChain::from_urdf_file(path, tip, mode)?)
    }

    /// The iiwa 14 of [`IIWA14_URDF`] to its fingertip ([`DEFAULT_TIP`]).
    ///
    /// # Errors
    /// [`ModelError::DofMismatch`] if `mode` does not give `N` joints (`Full7` needs `Arm<7>`,
    /// `LockedA3` needs `Arm<6>`).
    pub fn iiwa14(mode: ChainMode) -> Result<Self, ModelError> {
        Self::from_urdf_str(IIWA14_URDF, DEFAULT_TIP, mode)
    }

    /// Places the base at `T_world_base` (e.g. arm 2 at x = +0.75 turned by π about z).
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] if the pose is not a rigid transform (to 1e-9).
    pub fn with_base_pose(mut self, t_world_base: &Matrix4<f64>) -> Result<Self, ModelError> {
        if !is_rigid_transform(t_world_base, 1e-9) {
            return Err(ModelError::InvalidParameter("the base pose is not a rigid transform"));
        }
        self.base = *t_world_base;
        self.gravity_base = rotation(&self.base).transpose() * self.gravity_world;
        Ok(self)
    }

    /// Sets gravity in the world frame (m/s²; default `[0, 0, −9.81]`).
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] if it is not finite.
    pub fn with_gravity(mut self, gravity_world: &Vector3<f64>) -> Result<Self, ModelError> {
        if !gravity_world.iter().all(|g| g.is_finite()) {
            return Err(ModelError::InvalidParameter("gravity is not finite"));
        }
        self.gravity_world = *gravity_world;
        self.gravity_base = rotation(&self.base).transpose() * self.gravity_world;
        Ok(self)
    }

    /// The chain the model was built from: joint names, `S_i`, `B_i`, `G_i`, `M_{i-1,i}`.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// Which joints move.
    pub fn mode(&self) -> ChainMode {
        self.chain.mode()
    }

    /// Joint limits.
    pub fn limits(&self) -> &Limits<N> {
        &self.limits
    }

    /// `M`: the tip pose in {s} at θ = 0.
    pub fn home(&self) -> &Matrix4<f64> {
        self.chain.home()
    }

    /// `T_world_base`.
    pub fn base_pose(&self) -> &Matrix4<f64> {
        &self.base
    }

    /// Gravity in the world frame (m/s²).
    pub fn gravity_world(&self) -> &Vector3<f64> {
        &self.gravity_world
    }

    /// Gravity in the base frame {s} (m/s²): what [`gravity_forces`](super::ModelState::gravity_forces) uses.
    pub fn gravity_base(&self) -> &Vector3<f64> {
        &self.gravity_base
    }

    /// The mass (kg) of each body, joint i's at index i.
    pub fn body_masses(&self) -> SVector<f64, N> {
        SVector::from_fn(|i, _| self.bodies[i].mass)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::se3::{exp_so3, transform};

    #[test]
    fn dof_must_match_the_mode() {
        assert!(Arm::<7>::iiwa14(ChainMode::Full7).is_ok());
        assert!(Arm::<6>::iiwa14(ChainMode::LockedA3).is_ok());
        let e = Arm::<6>::iiwa14(ChainMode::Full7).unwrap_err();
        assert!(matches!(e, ModelError::DofMismatch { expected: 6, found: 7 }), "{e}");
        let e = Arm::<7>::iiwa14(ChainMode::LockedA3).unwrap_err();
        assert!(matches!(e, ModelError::DofMismatch { expected: 7, found: 6 }), "{e}");
    }

    #[test]
    fn file_and_string_give_the_same_model() {
        let a = Arm::<7>::from_urdf_file(crate::model::iiwa14_urdf_path(), DEFAULT_TIP, ChainMode::Full7).expect("file");
        let b = Arm::<7>::iiwa14(ChainMode::Full7).expect("string");
        assert_eq!(a.chain(), b.chain());
    }

    #[test]
    fn massless_body_is_rejected() {
        let urdf = r#"<robot name="t"><link name="base"/><link name="a"/>
          <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
          <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
        let e = Arm::<1>::from_urdf_str(urdf, "a", ChainMode::Full7).unwrap_err();
        assert!(matches!(&e, ModelError::DegenerateInertia { joint } if joint == "j1"), "{e}");
    }

    #[test]
    fn base_pose_rotates_gravity_into_the_base_frame() {
        let tilt = transform(&exp_so3(&Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0)), &Vector3::zeros());
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_base_pose(&tilt).expect("rigid");
        // Base rolled +90° about world x: Rx(90°) takes base y to world z, so world −z is base −y.
        assert!((arm.gravity_base() - Vector3::new(0.0, -9.81, 0.0)).norm() < 1e-14);
        let mut scaled = tilt;
        scaled[(0, 0)] = 2.0;
        assert!(Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_base_pose(&scaled).is_err());
        assert!(Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa").with_gravity(&Vector3::new(f64::NAN, 0.0, 0.0)).is_err());
    }

    #[test]
    fn limits_clamp_and_contain() {
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
        let l = arm.limits();
        let theta = SVector::<f64, 7>::from_element(2.5);
        assert!(!l.contains_position(&theta));
        let c = l.clamp_position(&theta);
        assert!(l.contains_position(&c));
        assert_eq!(c[1], 2.09439510239);
        assert_eq!(c[0], 2.5);
    }
}
