//! Joint-space motion (thesis §4.1): from the upright start, where J_b is singular, to the
//! pre-grasp pose. A quintic joint path with computed-torque PD and gravity compensation:
//! `τ = M(θ)(θ̈_d + K_p (θ_d − θ) + K_d (θ̇_d − θ̇)) + bias`.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use super::trajectory::quintic_time_scaling;

/// Gains of the joint-space controller (acceleration level, so the same for every joint).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JointGains {
    /// K_p (1/s²).
    pub kp: f64,
    /// K_d (1/s).
    pub kd: f64,
}

impl Default for JointGains {
    fn default() -> Self {
        // ω_n = 20 rad/s, critically damped.
        Self { kp: 400.0, kd: 40.0 }
    }
}

/// Desired joint position, velocity and acceleration on the quintic path from `start` to
/// `goal` at time `t` of `duration`.
pub fn joint_reference<const N: usize>(
    start: &SVector<f64, N>,
    goal: &SVector<f64, N>,
    t: f64,
    duration: f64,
) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
    let (s, ds, dds) = quintic_time_scaling(t, duration);
    let delta = goal - start;
    (start + delta * s, delta * ds, delta * dds)
}

/// Computed-torque PD: returns `(feedforward, feedback)` with
/// feedforward `M θ̈_d + bias` and feedback `M (K_p e + K_d ė)`.
pub fn computed_torque<const N: usize>(
    gains: &JointGains,
    mass_matrix: &SMatrix<f64, N, N>,
    bias: &SVector<f64, N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    reference: &(SVector<f64, N>, SVector<f64, N>, SVector<f64, N>),
) -> (SVector<f64, N>, SVector<f64, N>) {
    let (q_d, qd_d, qdd_d) = reference;
    let feedforward = mass_matrix * qdd_d + bias;
    let feedback = mass_matrix * ((q_d - q) * gains.kp + (qd_d - qd) * gains.kd);
    (feedforward, feedback)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn reference_runs_from_start_to_goal() {
        let (a, b) = (Vector2::new(0.0, 1.0), Vector2::new(1.0, -1.0));
        assert_eq!(joint_reference(&a, &b, 0.0, 2.0).0, a);
        assert_eq!(joint_reference(&a, &b, 2.0, 2.0).0, b);
        assert_eq!(joint_reference(&a, &b, 3.0, 2.0).1, Vector2::zeros());
    }

    #[test]
    fn computed_torque_pulls_toward_the_reference() {
        let m = Matrix2::new(2.0, 0.0, 0.0, 1.0);
        let g = JointGains::default();
        let r = (Vector2::new(0.1, 0.0), Vector2::zeros(), Vector2::zeros());
        let (ff, fb) = computed_torque(&g, &m, &Vector2::new(3.0, 4.0), &Vector2::zeros(), &Vector2::zeros(), &r);
        assert_eq!(ff, Vector2::new(3.0, 4.0));
        assert!((fb[0] - 2.0 * 400.0 * 0.1).abs() < 1e-12 && fb[1] == 0.0);
    }
}
