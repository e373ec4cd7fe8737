//! The plant interface of parcel-lift: what a physics plant is told ([`SceneSpec`],
//! [`Actuation`]), what it reports ([`Sensors`]) and how it is driven ([`Plant`]).
//!
//! This crate knows nothing of any physics engine; `mujoco_plant` and `rapier_plant` implement
//! [`Plant`], and [`robot`] holds what they share of the arm (URDF, names, torque latch).
//!
//! # Conventions
//! * World frame: x is the pushing axis (arm 1 sits at −x and pushes +x, arm 2 at +x pushes
//!   −x), y the transport direction, z up. SI units, radians, seconds.
//! * Arms are indexed 0 (arm 1) and 1 (arm 2); joints A1…A7 are indices 0…6.
//! * Quaternions are `[w, x, y, z]` (Hamilton, unit norm).
//! * Twists are `[ω; v]` (Modern Robotics order); see [`Sensors::parcel_twist`] for the
//!   point and frame.

use serde::{Deserialize, Serialize};

pub mod robot;

/// Number of joints of one arm.
pub const N_JOINTS: usize = 7;
/// Number of arms in the scene.
pub const N_ARMS: usize = 2;

/// Everything that defines a scene: the parcel, the contact parameters, where the arms stand,
/// the physics step and the start configuration.
///
/// All fields have defaults ([`SceneSpec::default`]); serde fills missing fields from them, so
/// a JSON file only needs to list what it changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneSpec {
    /// Parcel edge lengths `[x, y, z]`, m. Default 0.2 m cube.
    pub parcel_size: [f64; 3],
    /// Parcel mass, kg. Default 5.
    pub parcel_mass: f64,
    /// Centre of mass relative to the box centre, in the parcel frame `[x, y, z]`, m. Must lie
    /// inside the box. Default 0. The rotational inertia about the CoM is that of a solid box
    /// of this size and mass.
    pub parcel_com_offset: [f64; 3],
    /// Start position of the box centre `[x, y]` in the world, m; the parcel starts resting on
    /// the floor (centre at z = `parcel_size[2] / 2`). Default `[0, -0.4]`.
    pub parcel_start_xy: [f64; 2],
    /// Start turn of the parcel about the vertical, rad, at most π/4 either way (past it other
    /// faces face the arms). Default 0: axis-aligned.
    pub parcel_yaw: f64,
    /// Sliding friction coefficient between a fingertip and the parcel, dimensionless.
    /// Default 0.8.
    pub mu: f64,
    /// Torsional (spin) friction coefficient between a fingertip and the parcel, m (MuJoCo's
    /// convention: the spin torque limit is this times the normal force, a length of the order
    /// of the contact patch's radius). Default 0.02 m: a soft pad pressed nearly flat over the
    /// 4 cm fingertip (a uniformly loaded circular patch of radius a holds (2/3)·μ·a·N, so
    /// 0.02 m at μ = 0.8 is a ≈ 3.7 cm); a firm rubber sphere at these loads has 0.005–0.01 m.
    /// At 0.01 m the parcels of thesis table 4.4 with their centre of mass 7.5 cm off the grasp
    /// axis need more squeeze to hold (m g d / μ_t: 515 N for 7 kg) than the arms can give
    /// without A4 reaching its torque limit; see `docs/results.md`.
    pub torsional_friction: f64,
    /// Rolling friction coefficient between a fingertip and the parcel, m. Default 0.
    pub rolling_friction: f64,
    /// Sliding friction coefficient between the parcel and the floor, dimensionless.
    /// Default 1.
    pub floor_friction: f64,
    /// Fingertip sphere radius, m. Default 0.04.
    pub fingertip_radius: f64,
    /// Half the distance between the arm bases, m: arm 1's base is at `(−d, 0, 0)` with the
    /// world's orientation, arm 2's at `(+d, 0, 0)` rotated by π about z. Default 0.78: at 0.9
    /// the grasp of thesis table 4.5's parcels at x = 0.2 m lies beyond arm 1's reach (the
    /// fingertip 1.07 m from A2 for the 0.2 m parcel, against the iiwa's 0.42 + 0.40 + 0.186 =
    /// 1.006 m), and at 0.82 it is reached only fully stretched (smallest singular value of the
    /// Jacobian near 0, the push chatters).
    pub base_half_spacing: f64,
    /// Physics timestep, s. Default 1/960. The `fast` [`physics`](Self::physics) profile
    /// multiplies it by [`Physics::timestep_factor`] ([`effective_timestep`](Self::effective_timestep)).
    pub timestep: f64,
    /// The physics profile: `accurate` (the default: the reference settings every result in
    /// docs/ was made with) or `fast` (a larger step and a leaner contact model, validated
    /// against `accurate` in docs/performance.md). MuJoCo only; the rapier plant ignores it.
    pub physics: Physics,
    /// Gravity in the world frame, m/s². Default `[0, 0, −9.81]`.
    pub gravity: [f64; 3],
    /// Joint positions A1…A7 of arm 1 and arm 2 at reset, rad. Default all 0 (upright).
    pub arm_start_q: [[f64; N_JOINTS]; N_ARMS],
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            parcel_size: [0.2, 0.2, 0.2],
            parcel_mass: 5.0,
            parcel_com_offset: [0.0; 3],
            parcel_start_xy: [0.0, -0.4],
            parcel_yaw: 0.0,
            mu: 0.8,
            torsional_friction: 0.02,
            rolling_friction: 0.0,
            floor_friction: 1.0,
            fingertip_radius: 0.04,
            base_half_spacing: 0.78,
            timestep: 1.0 / 960.0,
            physics: Physics::Accurate,
            gravity: [0.0, 0.0, -9.81],
            arm_start_q: [[0.0; N_JOINTS]; N_ARMS],
        }
    }
}

/// The physics profile of a scene (`[scene] physics`, `--physics`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Physics {
    /// The reference: the scene's `timestep` (1/960 s), elliptic cones, impratio 10, condim 6
    /// on the fingertip–parcel pairs, MuJoCo's default Newton solver (100 iterations,
    /// tolerance 1e-8).
    #[default]
    Accurate,
    /// For campaigns: twice the timestep (1/480 s by default: two substeps per 1/240 s control
    /// step), and one whole step while the parcel rests on the floor (nothing but the floor and
    /// the fingertips touches it, every fingertip touches it or keeps at least 2 cm from it and
    /// the floor: the approach from the start, the squeeze before lift-off, the release once
    /// the parcel stands, the retreat); condim 4 on the fingertip contacts (torsional friction without
    /// rolling friction, which fixed fingertips do not need); the `Euler` integrator (the same
    /// integration as `implicitfast` in a scene without damping); the solver as in `accurate`.
    /// Its agreement with `accurate` is measured in docs/performance.md.
    Fast,
}

impl Physics {
    /// The profile's name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Physics::Accurate => "accurate",
            Physics::Fast => "fast",
        }
    }

    /// What the profile multiplies the scene's `timestep` by.
    pub fn timestep_factor(self) -> f64 {
        match self {
            Physics::Accurate => 1.0,
            Physics::Fast => 2.0,
        }
    }
}

impl std::str::FromStr for Physics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "accurate" => Ok(Physics::Accurate),
            "fast" => Ok(Physics::Fast),
            other => Err(format!("unknown physics profile '{other}' (accurate, fast)")),
        }
    }
}

/// Why a [`SceneSpec`] was rejected. The message names the offending field, e.g.
/// `parcel_size[2] must be positive and finite (got -0.1)`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid scene: {field} {reason}")]
pub struct SceneError {
    /// The field, with an index where it has several components (`parcel_size[2]`).
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl SceneError {
    fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

fn positive(field: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SceneError::new(field, format!("must be positive and finite (got {v})")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SceneError::new(field, format!("must be non-negative and finite (got {v})")))
    }
}

fn finite(field: &str, v: f64) -> Result<(), SceneError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SceneError::new(field, format!("must be finite (got {v})")))
    }
}

impl SceneSpec {
    /// Checks every field.
    ///
    /// # Errors
    /// [`SceneError`] naming the first offending field when: a parcel size component, the
    /// parcel mass, `mu`, `floor_friction`, the fingertip radius, the base half spacing or the
    /// timestep is not positive and finite; the torsional or rolling friction is negative or not
    /// finite; a CoM offset component lies outside the box (`|offset_i| > size_i / 2`); or any
    /// other number (start position, gravity, start joint positions) is NaN or infinite.
    pub fn validate(&self) -> Result<(), SceneError> {
        for (i, &s) in self.parcel_size.iter().enumerate() {
            positive(&format!("parcel_size[{i}]"), s)?;
        }
        positive("parcel_mass", self.parcel_mass)?;
        for (i, (&c, &s)) in self.parcel_com_offset.iter().zip(&self.parcel_size).enumerate() {
            let field = format!("parcel_com_offset[{i}]");
            finite(&field, c)?;
            if c.abs() > 0.5 * s {
                return Err(SceneError::new(
                    field,
                    format!("must lie inside the box, |{c}| > parcel_size[{i}]/2 = {}", 0.5 * s),
                ));
            }
        }
        for (i, &p) in self.parcel_start_xy.iter().enumerate() {
            finite(&format!("parcel_start_xy[{i}]"), p)?;
        }
        finite("parcel_yaw", self.parcel_yaw)?;
        if self.parcel_yaw.abs() > std::f64::consts::FRAC_PI_4 {
            return Err(SceneError::new("parcel_yaw", format!("must lie within ±π/4 rad, got {}", self.parcel_yaw)));
        }
        positive("mu", self.mu)?;
        non_negative("torsional_friction", self.torsional_friction)?;
        non_negative("rolling_friction", self.rolling_friction)?;
        positive("floor_friction", self.floor_friction)?;
        positive("fingertip_radius", self.fingertip_radius)?;
        positive("base_half_spacing", self.base_half_spacing)?;
        positive("timestep", self.timestep)?;
        for (i, &g) in self.gravity.iter().enumerate() {
            finite(&format!("gravity[{i}]"), g)?;
        }
        for (a, q) in self.arm_start_q.iter().enumerate() {
            for (j, &qj) in q.iter().enumerate() {
                finite(&format!("arm_start_q[{a}][{j}]"), qj)?;
            }
        }
        Ok(())
    }

    /// The parcel's start orientation, turned by `parcel_yaw` about the vertical (`[w, x, y, z]`).
    pub fn parcel_start_quat(&self) -> [f64; 4] {
        [(0.5 * self.parcel_yaw).cos(), 0.0, 0.0, (0.5 * self.parcel_yaw).sin()]
    }

    /// The physics step the plant takes: `timestep` × the profile's
    /// [`timestep_factor`](Physics::timestep_factor) (s).
    pub fn effective_timestep(&self) -> f64 {
        self.timestep * self.physics.timestep_factor()
    }

    /// World position of arm `arm`'s base (0: arm 1 at `(−d, 0, 0)`, 1: arm 2 at `(+d, 0, 0)`).
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn base_position(&self, arm: usize) -> [f64; 3] {
        assert!(arm < N_ARMS, "arm index {arm} out of range");
        let d = self.base_half_spacing;
        [if arm == 0 { -d } else { d }, 0.0, 0.0]
    }

    /// Orientation of arm `arm`'s base as a quaternion `[w, x, y, z]`: identity for arm 1,
    /// π about z for arm 2.
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn base_quat(&self, arm: usize) -> [f64; 4] {
        assert!(arm < N_ARMS, "arm index {arm} out of range");
        if arm == 0 { [1.0, 0.0, 0.0, 0.0] } else { [0.0, 0.0, 0.0, 1.0] }
    }
}

/// Collision capsule radius of the arm link at depth `depth` in the URDF chain (0 = base), m:
/// 0.06 at the base, decreasing linearly to 0.04 at link 7 and staying there. The URDF has no
/// collision geometry for the links, so every plant gives each link one capsule of this radius
/// from the link origin to each child joint origin (rounded to 0.1 mm: not a physical parameter).
pub fn link_capsule_radius(depth: usize) -> f64 {
    ((0.06 - 0.02 * (depth.min(7) as f64) / 7.0) * 1e4).round() / 1e4
}

/// Joint torques commanded to both arms, N·m: `tau[arm][joint]`, arm 0 = arm 1, joints A1…A7.
/// Positive about each joint's axis (URDF `axis`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Actuation {
    /// Joint torques A1…A7 of arm 1 (`tau[0]`) and arm 2 (`tau[1]`), N·m.
    pub tau: [[f64; N_JOINTS]; N_ARMS],
}

impl Actuation {
    /// The first torque that is not finite, as (arm, joint), 0-based: a plant keeps its
    /// previous torques and refuses to step until a finite one arrives.
    pub fn first_non_finite(&self) -> Option<(usize, usize)> {
        self.tau.iter().enumerate().find_map(|(arm, tau)| tau.iter().position(|t| !t.is_finite()).map(|j| (arm, j)))
    }
}

/// What the plant reports after a step. All vectors in the world frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sensors {
    /// Simulation time since the last reset, s.
    pub time: f64,
    /// Joint positions A1…A7 of arm 1 and arm 2, rad.
    pub q: [[f64; N_JOINTS]; N_ARMS],
    /// Joint velocities, rad/s.
    pub qd: [[f64; N_JOINTS]; N_ARMS],
    /// Normal force between each arm's fingertip and the parcel, N, ≥ 0: the sum of the normal
    /// components over all contacts between that fingertip and the parcel (0 without contact).
    pub fingertip_normal_force: [f64; N_ARMS],
    /// Position of the parcel's box centre (not its CoM), m.
    pub parcel_position: [f64; 3],
    /// Orientation of the parcel frame (axes along the box edges), `[w, x, y, z]`.
    pub parcel_quat: [f64; 4],
    /// Parcel velocity `[ω; v]`: angular velocity ω (rad/s) and the linear velocity v (m/s) of
    /// the box centre, both in world coordinates. (This is the "mixed" twist, not the Modern
    /// Robotics spatial twist, whose v would be that of the point at the world origin.)
    pub parcel_twist: [f64; 6],
    /// Torques actually applied in the last step after clipping to the actuator limits, N·m.
    pub tau_applied: [[f64; N_JOINTS]; N_ARMS],
    /// Per joint: whether the commanded torque exceeded the limit and was clipped.
    pub tau_clipped: [[bool; N_JOINTS]; N_ARMS],
    /// Number of contacts between the parcel and an arm's links (not its fingertip): a
    /// collision the task should never make.
    pub parcel_link_contacts: usize,
}

impl Sensors {
    /// Number of joints whose commanded torque was clipped.
    pub fn clipped_count(&self) -> usize {
        self.tau_clipped.iter().flatten().filter(|&&c| c).count()
    }
}

/// Why a plant call failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The scene was rejected by [`SceneSpec::validate`].
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The step length is not a positive integer multiple of the physics timestep.
    #[error("step length h = {h} s is not a positive integer multiple of the timestep {timestep} s")]
    StepLength {
        /// The requested step, s.
        h: f64,
        /// The plant's physics timestep, s.
        timestep: f64,
    },
    /// A commanded torque is NaN or infinite; the plant did not advance.
    #[error("non-finite torque commanded to arm {} joint A{}", .arm + 1, .joint + 1)]
    NonFiniteTorque {
        /// Arm index (0 = arm 1).
        arm: usize,
        /// Joint index (0 = A1).
        joint: usize,
    },
    /// The simulation state became (or was set) non-finite or otherwise invalid; reset the
    /// plant before stepping again.
    #[error("simulation state is not finite at t = {time} s: {what}")]
    NonFiniteState {
        /// Simulation time when it was detected, s.
        time: f64,
        /// What was found.
        what: String,
    },
    /// The physics engine refused the scene (e.g. the generated model did not compile).
    #[error("physics backend: {0}")]
    Backend(String),
}

/// A physics plant with two 7-joint arms and a parcel, driven by joint torques.
///
/// Call order: [`reset`](Plant::reset) once (and whenever the scene changes), then per
/// communication step [`apply`](Plant::apply), [`step`](Plant::step), [`sense`](Plant::sense).
pub trait Plant {
    /// Builds (or rebuilds) the scene and puts it in its start state: time 0, arms at
    /// `scene.arm_start_q` at rest, parcel resting on the floor at `scene.parcel_start_xy`,
    /// zero torques.
    ///
    /// # Errors
    /// [`PlantError::Scene`] if `scene` does not validate; [`PlantError::Backend`] if the
    /// engine cannot build it. On error the plant keeps its previous scene and state.
    fn reset(&mut self, scene: &SceneSpec) -> Result<(), PlantError>;

    /// Overwrites the joint positions (rad) and velocities (rad/s) of arm `arm` (0 or 1),
    /// leaving time and everything else unchanged. Non-finite values are stored as given and
    /// make the next [`step`](Plant::step) fail.
    ///
    /// # Panics
    /// If `arm > 1`.
    fn set_arm_state(&mut self, arm: usize, q: &[f64; N_JOINTS], qd: &[f64; N_JOINTS]);

    /// Sets the joint torques held constant over the following [`step`](Plant::step)s. Torques
    /// beyond an actuator's limit are clipped to it (and reported in [`Sensors`]). Non-finite
    /// torques are stored and make the next `step` fail without advancing.
    fn apply(&mut self, act: &Actuation);

    /// Advances the simulation by `h` seconds in `round(h / timestep)` physics substeps.
    ///
    /// # Errors
    /// * [`PlantError::StepLength`] if `h` is not a positive integer multiple of the timestep
    ///   (within 1e-9 relative); nothing advances.
    /// * [`PlantError::NonFiniteTorque`] if the applied torques are not finite; nothing
    ///   advances.
    /// * [`PlantError::NonFiniteState`] if the state is or becomes non-finite (or the engine
    ///   reports a diverged state); the plant must be reset.
    fn step(&mut self, h: f64) -> Result<(), PlantError>;

    /// The sensors at the current time (consistent with the current state).
    fn sense(&self) -> Sensors;
}

/// Number of substeps for a step of length `h` with physics timestep `timestep`.
///
/// # Errors
/// [`PlantError::StepLength`] unless `h` is finite, positive and within 1e-9 relative of a
/// positive integer multiple of `timestep`.
pub fn substeps(h: f64, timestep: f64) -> Result<usize, PlantError> {
    let err = PlantError::StepLength { h, timestep };
    if !(h.is_finite() && h > 0.0 && timestep.is_finite() && timestep > 0.0) {
        return Err(err);
    }
    let n = (h / timestep).round();
    if n < 1.0 || n > u32::MAX as f64 || (h - n * timestep).abs() > 1e-9 * h {
        return Err(err);
    }
    Ok(n as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_validates_and_matches_documented_values() {
        let s = SceneSpec::default();
        s.validate().unwrap();
        assert_eq!(s.parcel_size, [0.2; 3]);
        assert_eq!(s.parcel_mass, 5.0);
        assert_eq!(s.parcel_start_xy, [0.0, -0.4]);
        assert_eq!(s.mu, 0.8);
        assert_eq!(s.fingertip_radius, 0.04);
        assert_eq!(s.base_half_spacing, 0.78);
        assert_eq!(s.timestep, 1.0 / 960.0);
        assert_eq!(s.gravity, [0.0, 0.0, -9.81]);
        assert_eq!(s.base_position(0), [-0.78, 0.0, 0.0]);
        assert_eq!(s.base_position(1), [0.78, 0.0, 0.0]);
    }

    /// Every invalid field is rejected, and the message names it.
    #[test]
    fn invalid_fields_are_rejected_by_name() {
        type Edit = fn(&mut SceneSpec);
        let cases: &[(&str, Edit)] = &[
            ("parcel_size[0]", |s| s.parcel_size[0] = 0.0),
            ("parcel_size[1]", |s| s.parcel_size[1] = -0.2),
            ("parcel_size[2]", |s| s.parcel_size[2] = f64::NAN),
            ("parcel_size[0]", |s| s.parcel_size[0] = f64::INFINITY),
            ("parcel_mass", |s| s.parcel_mass = 0.0),
            ("parcel_mass", |s| s.parcel_mass = -1.0),
            ("parcel_mass", |s| s.parcel_mass = f64::NAN),
            ("parcel_mass", |s| s.parcel_mass = f64::INFINITY),
            ("parcel_com_offset[0]", |s| s.parcel_com_offset[0] = 0.1001),
            ("parcel_com_offset[1]", |s| s.parcel_com_offset[1] = -0.2),
            ("parcel_com_offset[2]", |s| s.parcel_com_offset[2] = f64::NAN),
            ("parcel_start_xy[0]", |s| s.parcel_start_xy[0] = f64::NAN),
            ("parcel_start_xy[1]", |s| s.parcel_start_xy[1] = f64::NEG_INFINITY),
            ("parcel_yaw", |s| s.parcel_yaw = 0.8),
            ("parcel_yaw", |s| s.parcel_yaw = f64::NAN),
            ("mu", |s| s.mu = 0.0),
            ("mu", |s| s.mu = -0.5),
            ("mu", |s| s.mu = f64::NAN),
            ("torsional_friction", |s| s.torsional_friction = -0.01),
            ("torsional_friction", |s| s.torsional_friction = f64::NAN),
            ("rolling_friction", |s| s.rolling_friction = f64::NAN),
            ("floor_friction", |s| s.floor_friction = 0.0),
            ("fingertip_radius", |s| s.fingertip_radius = 0.0),
            ("fingertip_radius", |s| s.fingertip_radius = -0.04),
            ("fingertip_radius", |s| s.fingertip_radius = f64::NAN),
            ("base_half_spacing", |s| s.base_half_spacing = 0.0),
            ("base_half_spacing", |s| s.base_half_spacing = -0.75),
            ("timestep", |s| s.timestep = 0.0),
            ("timestep", |s| s.timestep = -1e-3),
            ("timestep", |s| s.timestep = f64::NAN),
            ("gravity[2]", |s| s.gravity[2] = f64::NAN),
            ("arm_start_q[1][3]", |s| s.arm_start_q[1][3] = f64::NAN),
        ];
        for (field, edit) in cases {
            let mut s = SceneSpec::default();
            edit(&mut s);
            let err = s.validate().expect_err(field);
            assert_eq!(err.field, *field);
            let msg = err.to_string();
            assert!(msg.contains(field), "message {msg:?} does not name {field}");
        }
        // The boundary is allowed: a CoM on the face is inside the (closed) box.
        let s = SceneSpec { parcel_com_offset: [0.1, -0.1, 0.1], ..SceneSpec::default() };
        s.validate().unwrap();
    }

    #[test]
    fn serde_round_trip_and_partial_json() {
        let mut s = SceneSpec { parcel_mass: 3.25, ..SceneSpec::default() };
        s.arm_start_q[1][6] = 0.5;
        let json = serde_json::to_string(&s).unwrap();
        let back: SceneSpec = serde_json::from_str(&json).unwrap();
        assert_eq!(back, s);
        let partial: SceneSpec = serde_json::from_str(r#"{"mu": 0.5}"#).unwrap();
        assert_eq!(partial, SceneSpec { mu: 0.5, ..SceneSpec::default() });
        assert!(serde_json::from_str::<SceneSpec>(r#"{"muu": 0.5}"#).is_err());
    }

    #[test]
    fn physics_profiles_parse_serialize_and_scale_the_step() {
        assert_eq!("fast".parse::<Physics>(), Ok(Physics::Fast));
        assert_eq!("accurate".parse::<Physics>(), Ok(Physics::Accurate));
        assert!("quick".parse::<Physics>().unwrap_err().contains("quick"));
        let s: SceneSpec = serde_json::from_str(r#"{"physics": "fast"}"#).unwrap();
        assert_eq!((s.physics, s.effective_timestep()), (Physics::Fast, 2.0 / 960.0));
        assert_eq!(SceneSpec::default().effective_timestep(), SceneSpec::default().timestep);
        assert!(serde_json::from_str::<SceneSpec>(r#"{"physics": "quick"}"#).is_err());
        assert_eq!(substeps(1.0 / 240.0, s.effective_timestep()).unwrap(), 2);
    }

    #[test]
    fn substeps_accepts_multiples_only() {
        let ts = 1.0 / 960.0;
        assert_eq!(substeps(ts, ts).unwrap(), 1);
        assert_eq!(substeps(1.0 / 240.0, ts).unwrap(), 4);
        assert_eq!(substeps(1.0, ts).unwrap(), 960);
        for h in [0.0, -ts, 0.5 * ts, 1.5 * ts, 4.0 * ts + 1e-7, f64::NAN, f64::INFINITY] {
            assert!(matches!(substeps(h, ts), Err(PlantError::StepLength { .. })), "h = {h}");
        }
    }

    #[test]
    fn clipped_count_counts() {
        let mut s = Sensors::default();
        s.tau_clipped[0][1] = true;
        s.tau_clipped[1][6] = true;
        assert_eq!(s.clipped_count(), 2);
    }
}
