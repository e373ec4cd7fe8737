//! The rapier plant of parcel-lift: the same two KUKA iiwa 14 arms and box parcel as
//! `mujoco_plant`, built from the same `models/iiwa14.urdf`, in rapier (`rapier3d-f64`),
//! implementing [`plant_api::Plant`]. It is the cross-check of the MuJoCo results: the same
//! controller with the same parameters runs against a second, independent engine.
//!
//! * [`scene`] builds the rapier world from the URDF and a [`SceneSpec`]; see there for the
//!   modelling choices.
//! * [`RapierPlant`] runs it.
//!
//! # Differences from the MuJoCo plant that matter
//! * **Integrator.** rapier integrates each arm's reduced coordinates with a semi-implicit
//!   (symplectic) Euler step inside its TGS-soft solver, `solver_iterations` substeps per
//!   timestep; MuJoCo uses `implicitfast` (implicit in the velocity-dependent forces) at the
//!   timestep itself. Both are first-order; free-arm trajectories agree to the order of the step.
//! * **Contacts.** rapier's contacts are rigid point contacts with a regularised (soft)
//!   constraint and an exact Coulomb cone for multibodies; MuJoCo's are soft with an elliptic
//!   cone, `impratio` 10. rapier has **no torsional (spin) friction** at a point contact: a
//!   parcel squeezed between two spheres can turn freely about the line through the two
//!   contacts. With the CoM on that line (all table 4.3 cells) there is no torque about it;
//!   with the CoM displaced along y or z (table 4.4) gravity's moment about the squeeze axis
//!   `m g d` must be held by friction torque, which MuJoCo's condim-6 contacts give
//!   (`torsional_friction` · N per fingertip) and rapier's cannot: the parcel swings. In practice
//!   even the centred parcel turns during the carry (up to 114° about the squeeze axis in the
//!   default 5 kg case), so the plant emulates MuJoCo's spin-friction law by default
//!   ([`SolverSettings::torsional_friction`]: a velocity motor about the contact normal between
//!   parcel and fingertip link, torque capped at `torsional_friction` × N, solved implicitly
//!   with the contacts); switch it off for rapier's bare point contacts.
//! * **Defaults changed from rapier's.** rapier gives every multibody dof a damping of
//!   0.1 N·m·s/rad; it is set to 0 (the URDF has none).
//! * **Joint torques.** rapier has no joint-space force input for multibodies, so joint torque
//!   τ_j is applied as a couple: +τ_j about the joint axis on the child link, −τ_j on the
//!   parent, set before every substep. Through the link Jacobians this is exactly τ_j on joint
//!   j and zero on every other joint.
//!
//! ```no_run
//! use rapier_plant::RapierPlant;
//! use plant_api::{Actuation, Plant, SceneSpec};
//!
//! let mut plant = RapierPlant::new(&SceneSpec::default())?;
//! plant.apply(&Actuation::default());
//! plant.step(1.0 / 240.0)?;
//! println!("{:?}", plant.sense().q);
//! # Ok::<(), plant_api::PlantError>(())
//! ```

mod plant;
pub mod scene;

pub use plant::{RapierPlant, SolverSettings};
pub use plant_api::{self, SceneSpec};
