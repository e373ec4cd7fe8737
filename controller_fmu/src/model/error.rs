//! Errors of the robot model.

use thiserror::Error;

/// Why a URDF or chain could not become an [`Arm`](super::Arm).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read or is not valid URDF XML.
    #[error("cannot read the URDF: {0}")]
    Urdf(#[from] urdf_rs::UrdfError),
    /// Two links share a name.
    #[error("link `{link}` is defined twice")]
    DuplicateLink {
        /// The repeated link name.
        link: String,
    },
    /// The requested tip (or another named) link is not in the URDF.
    #[error("link `{link}` is not in the URDF")]
    MissingLink {
        /// The link that was asked for.
        link: String,
    },
    /// A joint names a parent or child link that does not exist.
    #[error("joint `{joint}` refers to link `{link}`, which is not in the URDF")]
    DanglingJoint {
        /// The offending joint.
        joint: String,
        /// The link it names.
        link: String,
    },
    /// A joint is neither revolute, continuous nor fixed, or is a mimic joint.
    #[error("joint `{joint}` is {kind}: only revolute, continuous and fixed joints are supported")]
    UnsupportedJoint {
        /// The offending joint.
        joint: String,
        /// Its type (`prismatic`, `floating`, …) or `a mimic joint`.
        kind: String,
    },
    /// A link has two child joints: the robot is a tree, not a serial chain.
    #[error("joint `{joint}` branches off link `{link}`, which already has child joint `{other}`: not a serial chain")]
    Branching {
        /// The second child joint found.
        joint: String,
        /// The link with two children.
        link: String,
        /// The first child joint.
        other: String,
    },
    /// A link is the child of two joints.
    #[error("link `{link}` is the child of both joint `{joint}` and joint `{other}`")]
    MultipleParents {
        /// The second parent joint found.
        joint: String,
        /// The link with two parents.
        link: String,
        /// The first parent joint.
        other: String,
    },
    /// The joints form a loop.
    #[error("joint `{joint}` closes a kinematic loop")]
    Cycle {
        /// A joint on the loop.
        joint: String,
    },
    /// A link is not connected to the chain that holds the tip.
    #[error("link `{link}` is not connected to the chain rooted at `{root}`")]
    Disconnected {
        /// The unconnected link.
        link: String,
        /// The root of the tip's chain.
        root: String,
    },
    /// A revolute joint lies beyond the tip link, so the tip is not the end of the chain.
    #[error("joint `{joint}` lies beyond the tip link `{tip}` and is not fixed")]
    MovingJointBeyondTip {
        /// The offending joint.
        joint: String,
        /// The requested tip link.
        tip: String,
    },
    /// A joint axis is zero or not finite.
    #[error("joint `{joint}` has a zero or non-finite axis")]
    InvalidAxis {
        /// The offending joint.
        joint: String,
    },
    /// A joint's limits are NaN, or lower > upper, or velocity/effort negative.
    #[error("joint `{joint}` has invalid limits")]
    InvalidLimits {
        /// The offending joint.
        joint: String,
    },
    /// A link's inertial is not finite or has negative mass.
    #[error("link `{link}` has an invalid inertial (non-finite, or negative mass)")]
    InvalidInertial {
        /// The offending link.
        link: String,
    },
    /// The body moved by a joint has zero mass or a rotational inertia that is not positive
    /// definite, so the mass matrix could be singular.
    #[error("the body moved by joint `{joint}` has non-positive mass or rotational inertia")]
    DegenerateInertia {
        /// The joint whose body is degenerate.
        joint: String,
    },
    /// The chain mode locks a joint the chain does not have.
    #[error("chain mode locks joint index {index}, but the chain has only {dof} revolute joints")]
    LockedJointMissing {
        /// The 0-based index of the joint to lock.
        index: usize,
        /// The chain's number of revolute joints.
        dof: usize,
    },
    /// The chain's number of moving joints differs from the model's const parameter `N`.
    #[error("the chain has {found} moving joints, but the model was instantiated for {expected}")]
    DofMismatch {
        /// `N` of `Arm<N>`.
        expected: usize,
        /// The chain's degrees of freedom.
        found: usize,
    },
    /// The base pose is not a rigid transform, or gravity is not finite.
    #[error("{0}")]
    InvalidParameter(&'static str),
}

/// A matrix that had to be inverted is not positive definite.
#[derive(Clone, Copy, Debug, Error, PartialEq, Eq)]
pub enum SingularError {
    /// The (payload-augmented) mass matrix is not positive definite (non-finite input, or a
    /// negative payload mass).
    #[error("the mass matrix is not positive definite")]
    MassMatrix,
    /// `J_b M⁻¹ J_bᵀ` is not positive definite: J_b has lost rank (a kinematic singularity).
    #[error("the body Jacobian is singular: task-space inertia undefined")]
    Jacobian,
}
