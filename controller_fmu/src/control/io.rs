//! The controller's typed ports: what it reads ([`Inputs`]) and writes ([`Outputs`]) in one
//! step. The FMU's variables map onto these fields through the port table (`crate::ports`).

use super::supervisor::{Failure, Phase};

/// Number of joints of one arm.
pub const N_JOINTS: usize = 7;

/// Everything the controller reads in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// Time since the start of the episode (s).
    pub time: f64,
    /// Joint positions A1…A7 of arm 1 and arm 2 (rad).
    pub q: [[f64; N_JOINTS]; 2],
    /// Joint velocities (rad/s).
    pub qd: [[f64; N_JOINTS]; 2],
    /// Normal force at each fingertip (N, ≥ 0).
    pub normal_force: [f64; 2],
    /// Parcel centre position, world frame (m).
    pub parcel_position: [f64; 3],
    /// Parcel orientation, unit quaternion `[w, x, y, z]`.
    pub parcel_quat: [f64; 4],
}

impl Inputs {
    /// Whether every input is finite.
    pub fn is_finite(&self) -> bool {
        // Slice by slice without early exit (a chained iterator cost ~20 instructions a number).
        let finite = |xs: &[f64]| xs.iter().fold(true, |all, v| all & v.is_finite());
        self.time.is_finite()
            & finite(self.q.as_flattened())
            & finite(self.qd.as_flattened())
            & finite(&self.normal_force)
            & finite(&self.parcel_position)
            & finite(&self.parcel_quat)
    }
}

/// Everything the controller writes in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// Joint torques of arm 1 and arm 2 (N·m).
    pub tau: [[f64; N_JOINTS]; 2],
    /// Feedforward part of τ (§4.2.4).
    pub tau_feedforward: [[f64; N_JOINTS]; 2],
    /// Feedback part of τ (§4.2.4).
    pub tau_feedback: [[f64; N_JOINTS]; 2],
    /// Current phase.
    pub phase: Phase,
    /// Why the episode failed, if it did.
    pub failure: Option<Failure>,
    /// Estimated parcel mass m̂ (kg), the sum of both arms' estimates.
    pub mass_estimate: f64,
    /// Each arm's filtered estimate of the mass it carries (kg).
    pub mass_estimate_arm: [f64; 2],
    /// The latest per-joint samples `r_i/φ_i` of each arm (kg; NaN where φ_i = 0), table 4.1.
    pub mass_estimate_joint: [[f64; N_JOINTS]; 2],
    /// Desired push force of each arm (N).
    pub force_desired: [f64; 2],
    /// Required internal force f_i (eq. 3.4) (N).
    pub force_internal: f64,
    /// Desired external force along x (eq. 3.6) (N).
    pub force_external: f64,
    /// Desired parcel position (m).
    pub parcel_desired: [f64; 3],
    /// Fingertip positions from the model's forward kinematics, world frame (m).
    pub fingertip_position: [[f64; 3]; 2],
    /// Pose error X_e of each arm, `[ω; v]` (rad, m).
    pub pose_error: [[f64; 6]; 2],
    /// Slip of the parcel relative to the fingertips since lift-off (m).
    pub slip: f64,
    /// Smallest singular value of each arm's task Jacobian.
    pub sigma_min: [f64; 2],
}
