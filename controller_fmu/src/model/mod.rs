//! The controller's own model of one arm, computed from a URDF (thesis §3.3–3.4; Modern Robotics
//! by Lynch & Park, whose vocabulary the names follow).
//!
//! Conventions:
//! * Twists are `[ω; v]` and wrenches `[m; f]` (angular part first), everywhere.
//! * {s} is the arm's base frame (the URDF root link); {b} the tip (end-effector) frame, by
//!   default the fingertip sphere's centre with the flange's axes. Space quantities (`J_s`, link
//!   frames, `T_sb`) are in {s}; body quantities (`J_b`, `Λ`, `η`, tip wrenches) in {b}. The base
//!   sits at `T_world_base` in the world ([`Arm::with_base_pose`]), which changes only the
//!   world-frame conveniences and gravity's direction in {s}.
//! * `G_i` is body i's spatial inertia `diag(I_c, m I₃)` in its CoM frame {i}, whose axes are those
//!   of the moving joint's child link ([`urdf`] module docs).
//! * `g(θ)` is the torque that *holds* the arm against gravity, `∂P/∂θ` (eq. 3.20):
//!   `τ = M θ̈ + c + g` (MuJoCo's `qfrc_bias` at θ̇ = 0).
//! * Joints A1…A7 are indices 0…6; in [`ChainMode::LockedA3`] the indices are A1, A2, A4…A7.
//!
//! Use: build an [`Arm`] once (allocates), then per θ call [`Arm::state`] (FK, J_s, J_b, M, g in
//! one pass; no allocation) and, from the state, [`ModelState::task_space`] (Λ, η),
//! [`Arm::coriolis_forces`], [`Arm::inverse_dynamics`], [`Arm::forward_dynamics`]. Use
//! [`Arm::kinematics`] when only the pose and Jacobians are needed.
//!
//! ```
//! use controller_fmu::model::{Arm, ChainMode};
//! use nalgebra::SVector;
//!
//! let arm = Arm::<7>::iiwa14(ChainMode::Full7)?;
//! let theta = SVector::<f64, 7>::from_column_slice(&[0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]);
//! let state = arm.state(&theta);
//! let tip_height = state.kinematics().pose()[(2, 3)];
//! assert!(tip_height > 0.4 && tip_height < 1.366); // upright, the tip is 1.366 m up
//! if state.kinematics().jacobian_body_singular_values().min > 1e-2 {
//!     let task = state.task_space()?;
//!     let _hold_tip = task.gravity(); // η(θ), eq. 3.22
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod arm;
mod dynamics;
mod error;
mod ik;
mod kinematics;
mod linalg;
#[cfg(test)]
pub(crate) mod reference;
pub mod se3;
pub mod urdf;

pub use arm::{Arm, DEFAULT_GRAVITY, Limits};
pub use dynamics::{ModelState, TaskSpace};
pub use error::{ModelError, SingularError};
pub use ik::{IkError, IkOptions};
pub use kinematics::{Kinematics, SingularValueBounds};
pub use linalg::{Cholesky, gram};
pub use urdf::{ChainJoint, ChainMode, DEFAULT_TIP, FULL7_DOFS, JointLimits, LOCKED_A3_DOFS, SerialChain};

/// The iiwa 14 URDF of this repository (`models/iiwa14.urdf`), embedded so the FMU carries a
/// default model.
pub const IIWA14_URDF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/iiwa14.urdf"));

/// The 7-DoF iiwa: all joints move.
pub type Arm7 = Arm<7>;

/// The thesis's 6-DoF iiwa: A3 held at 0.
pub type Arm6 = Arm<6>;

/// The path of `models/iiwa14.urdf` in this repository's checkout (for tests and tools).
pub fn iiwa14_urdf_path() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../models/iiwa14.urdf")
}
