//! The MuJoCo plant of parcel-lift: two KUKA iiwa 14 arms, torque-controlled, and a box
//! parcel, implementing [`plant_api::Plant`].
//!
//! * [`mjcf`] generates the scene's MJCF from `models/iiwa14.urdf` (the one source of truth
//!   for the arm) and a [`SceneSpec`]; see there for the modelling choices.
//! * [`MujocoPlant`] runs it.
//! * [`ik`] is a numerical IK on the MuJoCo model for setting up start configurations.
//! * `render` (feature `render`) draws the scene offscreen, headless (EGL).
//!
//! ```no_run
//! use mujoco_plant::MujocoPlant;
//! use plant_api::{Actuation, Plant, SceneSpec};
//!
//! let mut plant = MujocoPlant::new(&SceneSpec::default())?;
//! let hold = Actuation { tau: [plant.bias_torques(0), plant.bias_torques(1)] };
//! plant.apply(&hold);
//! plant.step(1.0 / 240.0)?;
//! println!("{:?}", plant.sense().q);
//! # Ok::<(), plant_api::PlantError>(())
//! ```

pub mod ik;
pub mod mjcf;
mod plant;
#[cfg(feature = "render")]
pub mod render;

use std::path::Path;

pub use plant::{ArmIndices, MujocoPlant, PlantData, PlantSnapshot, SceneIndices};
pub use plant_api::{self, SceneSpec};

/// Why [`write_scene_xml`] failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteSceneError {
    /// No MJCF could be generated.
    #[error(transparent)]
    Mjcf(#[from] mjcf::MjcfError),
    /// Writing the file failed.
    #[error("writing the scene: {0}")]
    Io(#[from] std::io::Error),
}

/// Writes the scene MJCF of `spec` (as [`mjcf::scene_mjcf`]) to `path`, e.g. for loading it in
/// MuJoCo's Python bindings or viewer.
///
/// # Errors
/// [`WriteSceneError::Mjcf`] if `spec` is invalid, [`WriteSceneError::Io`] if the file cannot
/// be written.
pub fn write_scene_xml(spec: &SceneSpec, path: impl AsRef<Path>) -> Result<(), WriteSceneError> {
    let xml = mjcf::scene_mjcf(spec)?;
    std::fs::write(path, xml)?;
    Ok(())
}

/// The version of the MuJoCo library this plant is linked against (e.g. "3.17.0").
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}
