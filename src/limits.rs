//! The datasheet limits as the robot's controller cabinet applies them: a joint faster than
//! its datasheet velocity is a safety stop, and a torque above the datasheet is clipped (by the
//! plant's actuators) and counted here as time in saturation.

use serde::{Deserialize, Serialize};

/// What the master does when a joint exceeds its datasheet velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LimitMode {
    /// Stop the episode at the first sample above the limit (failure `velocity_limit`), as the
    /// cabinet's safety stop does. The default: the controller's timing keeps every phase inside.
    #[default]
    Enforce,
    /// Only report the maxima against the limits (the thesis's runs, which break them; the
    /// chapter-4 experiments compare with those by default).
    Report,
}

/// A velocity safety stop: which joint, how fast, when.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VelocityStop {
    /// 1 or 2.
    pub arm: usize,
    /// `A1` … `A7`.
    pub joint: String,
    /// Measured |q̇| (rad/s).
    pub velocity_rad_s: f64,
    /// The datasheet limit it exceeded (rad/s).
    pub limit_rad_s: f64,
    /// Simulated time of the sample (s).
    pub time_s: f64,
    /// The controller's phase at that sample (`pre_grasp` … `retreat`; empty if not known).
    #[serde(default)]
    pub phase: String,
}

/// The first joint (arm-major, A1 first) whose |q̇| exceeds its limit at this sample, if any.
pub fn first_velocity_violation(qd: &[[f64; 7]; 2], limits: &[f64; 7], time: f64) -> Option<VelocityStop> {
    (0..2).flat_map(|a| (0..7).map(move |j| (a, j))).find(|&(a, j)| qd[a][j].abs() > limits[j]).map(|(a, j)| VelocityStop {
        arm: a + 1,
        joint: format!("A{}", j + 1),
        velocity_rad_s: qd[a][j].abs(),
        limit_rad_s: limits[j],
        time_s: time,
        phase: String::new(),
    })
}

/// Time each joint's commanded torque spent clipped at the datasheet (s), `[arm][joint]`, from
/// the plant's per-step clip flags: each flagged sample counts one communication step `h`.
pub fn torque_saturation_time<'a>(clipped: impl Iterator<Item = &'a [[bool; 7]; 2]>, h: f64) -> [[f64; 7]; 2] {
    let mut steps = [[0usize; 7]; 2];
    for c in clipped {
        for a in 0..2 {
            for j in 0..7 {
                steps[a][j] += usize::from(c[a][j]);
            }
        }
    }
    steps.map(|arm| arm.map(|n| n as f64 * h))
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: [f64; 7] = [1.4835, 1.4835, 1.7453, 1.3090, 2.2689, 2.3562, 2.3562];

    #[test]
    fn velocities_at_or_below_the_limit_do_not_stop() {
        let mut qd = [[0.0; 7]; 2];
        qd[0] = LIMITS;
        qd[1] = LIMITS.map(|l| -l);
        assert_eq!(first_velocity_violation(&qd, &LIMITS, 1.0), None);
    }

    #[test]
    fn the_first_joint_over_its_limit_is_named_with_value_and_time() {
        let mut qd = [[0.0; 7]; 2];
        qd[1][3] = -1.45; // A4 of arm 2, the thesis's 2 s trajectory
        qd[1][5] = 3.0;
        let stop = first_velocity_violation(&qd, &LIMITS, 4.25).expect("A4 is over 1.309");
        assert_eq!(stop, VelocityStop { arm: 2, joint: "A4".into(), velocity_rad_s: 1.45, limit_rad_s: 1.3090, time_s: 4.25, phase: String::new() });
        qd[0][0] = 1.50;
        assert_eq!(first_velocity_violation(&qd, &LIMITS, 0.0).map(|s| (s.arm, s.joint)), Some((1, "A1".into())));
    }

    #[test]
    fn saturation_time_counts_flagged_steps_per_joint() {
        let mut a = [[false; 7]; 2];
        let mut b = [[false; 7]; 2];
        a[0][1] = true;
        b[0][1] = true;
        b[1][6] = true;
        let t = torque_saturation_time([a, b, [[false; 7]; 2]].iter(), 0.25);
        assert_eq!(t[0][1], 0.5);
        assert_eq!(t[1][6], 0.25);
        assert_eq!(t.iter().flatten().sum::<f64>(), 0.75);
    }
}
