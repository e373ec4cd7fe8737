//! The robot plumbing both plants share: the arm's URDF (the one source of truth), the names
//! the scene builders look for, the chain's root, one error type for building a scene from it,
//! and the torque latch that clips commanded torques at the datasheet and holds the last
//! finite ones.

use crate::{Actuation, N_ARMS, N_JOINTS, PlantError, SceneError};

/// Path of the arm URDF (also compiled in as [`IIWA14_URDF`]).
pub const IIWA14_URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/iiwa14.urdf");
/// The arm URDF, compiled in.
pub const IIWA14_URDF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/iiwa14.urdf"));
/// Name of the URDF link whose collision sphere is the fingertip.
pub const FINGERTIP_LINK: &str = "fingertip";

/// Why no scene could be built from the URDF and a scene description.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The scene does not validate.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The URDF could not be parsed.
    #[error("URDF: {0}")]
    Urdf(String),
    /// The URDF uses something the scene builder does not translate.
    #[error("URDF not supported: {0}")]
    Unsupported(String),
}

impl From<RobotError> for PlantError {
    fn from(e: RobotError) -> Self {
        match e {
            RobotError::Scene(s) => PlantError::Scene(s),
            other => PlantError::Backend(other.to_string()),
        }
    }
}

/// Parses the compiled-in arm URDF.
///
/// # Errors
/// [`RobotError::Urdf`] if it does not parse (cannot happen for the shipped file, which the
/// tests load).
pub fn arm_urdf() -> Result<urdf_rs::Robot, RobotError> {
    urdf_rs::read_from_string(IIWA14_URDF).map_err(|e| RobotError::Urdf(e.to_string()))
}

/// [`arm_urdf`] parsed once per process: a campaign generates every episode's scene from it.
///
/// # Errors
/// As [`arm_urdf`].
pub fn parsed_arm_urdf() -> Result<&'static urdf_rs::Robot, RobotError> {
    static ROBOT: std::sync::OnceLock<urdf_rs::Robot> = std::sync::OnceLock::new();
    if let Some(robot) = ROBOT.get() {
        return Ok(robot);
    }
    let robot = arm_urdf()?;
    Ok(ROBOT.get_or_init(|| robot))
}

/// The one link that is no joint's child: the arm's base.
///
/// # Errors
/// [`RobotError::Unsupported`] unless there is exactly one.
pub fn root_link(robot: &urdf_rs::Robot) -> Result<&str, RobotError> {
    let mut roots = robot.links.iter().filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name));
    match (roots.next(), roots.next()) {
        (Some(root), None) => Ok(&root.name),
        _ => Err(RobotError::Unsupported("the URDF must have exactly one root link".into())),
    }
}

/// The torques a plant applies: the commanded ones clipped to each joint's range, held from
/// the last finite command when a command is not finite (the plant then refuses to step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TorqueLatch {
    /// First non-finite joint of the last command, as (arm, joint).
    bad: Option<(usize, usize)>,
    applied: [[f64; N_JOINTS]; N_ARMS],
    clipped: [[bool; N_JOINTS]; N_ARMS],
}

impl TorqueLatch {
    /// Take `act`, clipping each joint to `range(arm, joint) = (lower, upper)`; a command with a
    /// non-finite torque leaves the applied torques as they were.
    pub fn command(&mut self, act: &Actuation, range: impl Fn(usize, usize) -> (f64, f64)) {
        self.bad = act.first_non_finite();
        if self.bad.is_some() {
            return;
        }
        for (arm, tau) in act.tau.iter().enumerate() {
            for (j, &t) in tau.iter().enumerate() {
                let (lo, hi) = range(arm, j);
                let clamped = t.clamp(lo, hi);
                self.clipped[arm][j] = clamped != t;
                self.applied[arm][j] = clamped;
            }
        }
    }

    /// Whether the plant may step on the latched torques.
    ///
    /// # Errors
    /// [`PlantError::NonFiniteTorque`] naming the first non-finite joint of the last command.
    pub fn check(&self) -> Result<(), PlantError> {
        match self.bad {
            Some((arm, joint)) => Err(PlantError::NonFiniteTorque { arm, joint }),
            None => Ok(()),
        }
    }

    /// The torques applied, after clipping (N·m).
    pub fn applied(&self) -> &[[f64; N_JOINTS]; N_ARMS] {
        &self.applied
    }

    /// Which joints' last finite command was clipped.
    pub fn clipped(&self) -> &[[bool; N_JOINTS]; N_ARMS] {
        &self.clipped
    }

    /// Set the applied torques and clip flags directly (restoring a plant snapshot).
    pub fn restore(&mut self, applied: [[f64; N_JOINTS]; N_ARMS], clipped: [[bool; N_JOINTS]; N_ARMS]) {
        *self = Self { bad: None, applied, clipped };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_latch_clips_and_holds_the_last_finite_command() {
        let mut latch = TorqueLatch::default();
        let mut act = Actuation::default();
        act.tau[0][0] = 500.0;
        act.tau[1][6] = -3.0;
        latch.command(&act, |_, j| if j == 0 { (-320.0, 320.0) } else { (-40.0, 40.0) });
        assert!(latch.check().is_ok());
        assert_eq!((latch.applied()[0][0], latch.clipped()[0][0]), (320.0, true));
        assert_eq!((latch.applied()[1][6], latch.clipped()[1][6]), (-3.0, false));
        act.tau[1][2] = f64::NAN;
        latch.command(&act, |_, _| (-1.0, 1.0));
        assert_eq!(latch.check(), Err(PlantError::NonFiniteTorque { arm: 1, joint: 2 }));
        assert_eq!(latch.applied()[0][0], 320.0, "the previous torques are held");
    }

    #[test]
    fn the_shipped_urdf_has_one_root_and_a_fingertip() {
        let robot = arm_urdf().unwrap();
        assert!(robot.links.iter().any(|l| l.name == FINGERTIP_LINK));
        let root = root_link(&robot).unwrap();
        assert!(robot.joints.iter().any(|j| j.parent.link == root));
        let mut two = robot.clone();
        two.links.push(urdf_rs::Link { name: "stray".into(), ..two.links[0].clone() });
        assert!(matches!(root_link(&two), Err(RobotError::Unsupported(_))));
    }
}
