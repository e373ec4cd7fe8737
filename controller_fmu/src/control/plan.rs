//! The plan: everything fixed when the controller is built. The arms' models at their bases,
//! the push directions, the timeline, each arm's tool pitch and pre-grasp configuration, and
//! the reach checks that refuse a task the arms cannot do before the episode starts.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3};

use super::arm_eval::sigma_min;
use super::params::{ParamError, Params};
use super::supervisor::Timeline;
use crate::model::{Arm, ChainMode, IkOptions, LOCKED_A3_DOFS, se3};

/// Points along the carry at which the reach is checked.
const REACH_SAMPLES: usize = 8;
/// How far inside its position limits every joint must stay at the poses the plan checks (rad).
pub const JOINT_LIMIT_MARGIN: f64 = 0.15;
/// Smallest singular value of the task Jacobian at the poses the plan checks.
pub const MIN_SIGMA: f64 = 0.03;

/// Seeds for the inverse kinematics of the pre-grasp pose (A1 is replaced by the direction of
/// the target): elbow up, reaching forward and down; the first that converges wins.
const ELBOW_UP_SEEDS: [[f64; 7]; 6] = [
    [0.0, 0.7, 0.0, -1.4, 0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0, -2.0, 0.0, 1.5, 0.0],
    [0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0],
    [0.0, 1.5, 0.0, -0.8, 0.0, 1.0, 0.0],
    [0.0, 0.5, 0.0, -1.8, 0.0, 0.5, 0.0],
    [0.0, 0.3, 0.0, -2.0, 0.0, 0.2, 0.0],
];

/// Tool pitches tried in turn for reach: the configured one, then steeper (a parcel near the
/// base: the wrist rises, away from A4's ±120° fold), then flatter (a parcel far away: the tool
/// lines up with the shoulder–fingertip line, the wrist comes closer to the shoulder).
pub fn tool_pitch_candidates(configured: f64) -> [f64; 8] {
    [0.0, 0.2, 0.4, 0.6, -0.1, 0.8, 1.0, 1.2].map(|d| configured + d)
}

/// What the controller knows before the first step.
#[derive(Clone, Debug)]
pub struct Plan {
    pub params: Params,
    /// Each arm's model, all seven joints, with its base pose in the world.
    pub models: [Arm<7>; 2],
    /// The same arms with A3 held, for the inverse kinematics of the 6-DoF mode.
    models_locked: [Arm<6>; 2],
    /// Each arm's push direction (world): +x for arm 1, −x for arm 2.
    pub push: [Vector3<f64>; 2],
    /// Each arm's pre-grasp configuration, from inverse kinematics.
    pub pregrasp_q: [SVector<f64, 7>; 2],
    /// Each arm's tool pitch (rad), chosen for reach.
    pub tool_pitch: [f64; 2],
    pub timeline: Timeline,
}

impl Plan {
    /// Validate `params`, build both arms' models from the URDF text `urdf`, and choose each
    /// arm's tool pitch and pre-grasp configuration: the configured pitch, or the first of
    /// [`tool_pitch_candidates`] with which the arm reaches the whole task.
    ///
    /// # Errors
    /// [`ParamError`] for a parameter out of range or a pose out of reach (named for the
    /// configured pitch); [`ParamError::Model`] if the URDF does not give the iiwa's chain.
    pub fn new(params: Params, urdf: &str) -> Result<Self, ParamError> {
        params.validate()?;
        let d = params.base_half_spacing;
        let bases = [
            se3::transform(&Matrix3::identity(), &Vector3::new(-d, 0.0, 0.0)),
            se3::transform(&rot_z_pi(), &Vector3::new(d, 0.0, 0.0)),
        ];
        let gravity = Vector3::from(params.gravity);
        let model_error = |e: crate::model::ModelError| ParamError::Model(e.to_string());
        let build7 = |base: &Matrix4<f64>| {
            Arm::<7>::from_urdf_str(urdf, crate::model::DEFAULT_TIP, ChainMode::Full7)?.with_base_pose(base)?.with_gravity(&gravity)
        };
        let build6 = |base: &Matrix4<f64>| {
            Arm::<6>::from_urdf_str(urdf, crate::model::DEFAULT_TIP, ChainMode::LockedA3)?.with_base_pose(base)?.with_gravity(&gravity)
        };
        let mut plan = Self {
            params,
            models: [build7(&bases[0]).map_err(model_error)?, build7(&bases[1]).map_err(model_error)?],
            models_locked: [build6(&bases[0]).map_err(model_error)?, build6(&bases[1]).map_err(model_error)?],
            push: [Vector3::x(), -Vector3::x()],
            pregrasp_q: [SVector::zeros(); 2],
            tool_pitch: [params.tool_pitch; 2],
            timeline: Timeline::new(&params.schedule, params.trajectory.duration),
        };
        for arm in 0..2 {
            let mut first_error = None;
            for pitch in tool_pitch_candidates(params.tool_pitch) {
                match plan.check_reach(arm, pitch) {
                    Ok(q) => {
                        (plan.pregrasp_q[arm], plan.tool_pitch[arm]) = (q, pitch);
                        first_error = None;
                        break;
                    }
                    // Report why the configured pitch fails: the others are fallbacks.
                    Err(e) => first_error = first_error.or(Some(e)),
                }
            }
            if let Some(e) = first_error {
                return Err(e);
            }
        }
        Ok(plan)
    }

    /// Fingertip pose for `arm` with the parcel centred at `parcel`, the fingertip surface
    /// `gap` away from the parcel face and the tool pitched down by `pitch`.
    pub fn fingertip_target(&self, arm: usize, parcel: [f64; 3], gap: f64, pitch: f64) -> Matrix4<f64> {
        let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius + gap;
        let p = Vector3::from(parcel) - self.push[arm] * half;
        se3::transform(&self.tool_rotation(arm, &p, pitch), &p)
    }

    /// The fingertip centre of `arm` in contact with the parcel at the pick position.
    pub fn nominal_grasp_position(&self, arm: usize) -> Vector3<f64> {
        let half = 0.5 * self.params.parcel_size[0] + self.params.fingertip_radius;
        Vector3::from(self.params.trajectory.pick) - self.push[arm] * half
    }

    /// The fingertip's orientation at a fingertip centre `position` outside the carry: the
    /// tool axis lies in the vertical plane through the arm's base and the fingertip (so A5
    /// and A7 stay near zero and the wrist does not flip) and is pitched down by `pitch`:
    /// `z_t = u cos β − ẑ sin β`, `y_t = ẑ × u`, `u` the horizontal direction from the base.
    pub fn tool_rotation(&self, arm: usize, position: &Vector3<f64>, pitch: f64) -> Matrix3<f64> {
        let base = se3::translation(self.models[arm].base_pose());
        let u = Vector3::new(position.x - base.x, position.y - base.y, 0.0).normalize();
        let y = Vector3::z().cross(&u);
        let z = u * pitch.cos() - Vector3::z() * pitch.sin();
        Matrix3::from_columns(&[y.cross(&z), y, z])
    }

    /// Solve the inverse kinematics of `arm`'s pre-grasp, grasp, carry and place poses with the
    /// tool pitched down by `pitch`; the pre-grasp configuration, or why a pose is out of reach.
    fn check_reach(&self, arm: usize, pitch: f64) -> Result<SVector<f64, 7>, ParamError> {
        let traj = self.params.trajectory;
        let pre = self.fingertip_target(arm, traj.pick, self.params.schedule.clearance, pitch);
        let pregrasp = self.solve_ik_seeded(arm, &pre, "trajectory.pick", "pre-grasp")?;
        self.clear_of_joint_limits(arm, &pregrasp, "trajectory.pick", "pre-grasp")?;
        // The carry keeps the grasp's orientation: check the path is reachable with it.
        let grasp = self.fingertip_target(arm, traj.pick, 0.0, pitch);
        let at = |centre: [f64; 3]| {
            let offset = Vector3::from(centre) - Vector3::from(traj.pick);
            se3::transform(&se3::rotation(&grasp), &(se3::translation(&grasp) + offset))
        };
        // The place on its own first, so that an unreachable place is named as such.
        self.solve_ik_seeded(arm, &at(traj.place), "trajectory.place", "place")?;
        let mut q = self.solve_ik(arm, &grasp, &pregrasp, "trajectory.pick", "grasp")?;
        self.clear_of_joint_limits(arm, &q, "trajectory.pick", "grasp")?;
        for k in 1..=REACH_SAMPLES {
            let s = k as f64 / REACH_SAMPLES as f64;
            let what = if k == REACH_SAMPLES { "place" } else { "carry" };
            q = self.solve_ik(arm, &at(traj.reference(s * traj.duration).position), &q, "trajectory", what)?;
            self.clear_of_joint_limits(arm, &q, "trajectory", what)?;
        }
        Ok(pregrasp)
    }

    /// An inverse-kinematics solution is clamped into the joint limits, but the task-space
    /// controller between two checked poses is not: a pose solved within
    /// `JOINT_LIMIT_MARGIN` of a limit runs into it mid-carry and flips the wrist. A pose
    /// near a singularity is reached, but the push chatters there: the task Jacobian's
    /// smallest singular value must be at least `MIN_SIGMA`.
    fn clear_of_joint_limits(&self, arm: usize, q: &SVector<f64, 7>, parameter: &'static str, what: &'static str) -> Result<(), ParamError> {
        let l = self.models[arm].limits();
        let unreachable = |reason: String| Err(ParamError::Unreachable { parameter, arm: arm + 1, what, reason });
        if let Some(j) = (0..7).find(|&j| q[j] < l.position_lower[j] + JOINT_LIMIT_MARGIN || q[j] > l.position_upper[j] - JOINT_LIMIT_MARGIN) {
            return unreachable(format!("A{} at {:.3} rad is within {JOINT_LIMIT_MARGIN} rad of its limit", j + 1, q[j]));
        }
        let state = self.models[arm].state(q);
        let jacobian = state.kinematics().jacobian_body();
        let sigma = match self.params.chain {
            ChainMode::LockedA3 => sigma_min(&SMatrix::<f64, 6, 6>::from_fn(|r, c| jacobian[(r, LOCKED_A3_DOFS[c])])),
            ChainMode::Full7 => sigma_min(jacobian),
        };
        if sigma < MIN_SIGMA {
            return unreachable(format!("near a singularity (smallest singular value {sigma:.3} < {MIN_SIGMA})"));
        }
        Ok(())
    }

    /// [`solve_ik`](Self::solve_ik) from each of the elbow-up seeds in turn.
    fn solve_ik_seeded(&self, arm: usize, target_world: &Matrix4<f64>, parameter: &'static str, what: &'static str) -> Result<SVector<f64, 7>, ParamError> {
        let mut last = None;
        // A1 turned toward the target, the rest from the table.
        let target_base = se3::trans_inv(self.models[arm].base_pose()) * target_world;
        let a1 = target_base[(1, 3)].atan2(target_base[(0, 3)]);
        for mut seed in ELBOW_UP_SEEDS {
            seed[0] = a1;
            match self.solve_ik(arm, target_world, &SVector::from(seed), parameter, what) {
                Ok(q) => return Ok(q),
                Err(e) => last = Some(e),
            }
        }
        Err(last.expect("there is at least one seed"))
    }

    fn solve_ik(&self, arm: usize, target_world: &Matrix4<f64>, seed: &SVector<f64, 7>, parameter: &'static str, what: &'static str) -> Result<SVector<f64, 7>, ParamError> {
        let options = IkOptions { tolerance_rotation: 1e-7, tolerance_translation: 1e-7, ..IkOptions::default() };
        let unreachable = |e: crate::model::IkError| ParamError::Unreachable { parameter, arm: arm + 1, what, reason: e.to_string() };
        match self.params.chain {
            ChainMode::Full7 => self.models[arm].inverse_kinematics_world(target_world, seed, &options).map_err(unreachable),
            ChainMode::LockedA3 => {
                let seed6 = SVector::<f64, 6>::from_fn(|r, _| seed[LOCKED_A3_DOFS[r]]);
                let q6 = self.models_locked[arm].inverse_kinematics_world(target_world, &seed6, &options).map_err(unreachable)?;
                let mut q = SVector::<f64, 7>::zeros();
                for (k, &j) in LOCKED_A3_DOFS.iter().enumerate() {
                    q[j] = q6[k];
                }
                Ok(q)
            }
        }
    }
}

fn rot_z_pi() -> Matrix3<f64> {
    Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default task: both arms reach with the configured pitch, their pre-grasp poses
    /// mirror each other, and the nominal grasp sits a half side plus a fingertip radius off
    /// the pick.
    #[test]
    fn the_default_plan_reaches_with_the_configured_pitch_and_mirrors_the_arms() {
        let p = Params::default();
        let plan = Plan::new(p, crate::model::IIWA14_URDF).expect("reachable");
        assert_eq!(plan.tool_pitch, [p.tool_pitch; 2]);
        let tips = [0, 1].map(|a| se3::translation(&plan.models[a].forward_kinematics_world(&plan.pregrasp_q[a])));
        assert!((tips[0].x + tips[1].x).abs() < 1e-6 && (tips[0].y - tips[1].y).abs() < 1e-6, "{tips:?}");
        let half = 0.5 * p.parcel_size[0] + p.fingertip_radius;
        assert!((plan.nominal_grasp_position(0) - Vector3::new(-half, -0.4, 0.1)).norm() < 1e-12);
        assert_eq!(plan.pregrasp_q[0][2], 0.0, "A3 stays at 0 in the locked-A3 mode");
    }

    #[test]
    fn an_unreachable_place_is_named() {
        let mut p = Params::default();
        p.trajectory.place = [0.0, 1.6, 0.1];
        let e = Plan::new(p, crate::model::IIWA14_URDF).unwrap_err();
        assert_eq!(e.parameter(), "trajectory.place", "{e}");
    }
}
