//! Which physics plant an episode runs on: MuJoCo (the reference) or rapier (the cross-check).
//! Both implement [`plant_api::Plant`]; the master does not know which it steps.

use mujoco_plant::MujocoPlant;
use plant_api::{Plant, PlantError, SceneSpec};
use rapier_plant::{RapierPlant, SolverSettings};
use serde::{Deserialize, Serialize};

/// A physics engine for the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// MuJoCo 3.17 (`mujoco_plant`), the reference.
    #[default]
    Mujoco,
    /// rapier3d-f64 0.36 (`rapier_plant`), the cross-check, with its emulated torsional
    /// friction (as MuJoCo's condim-6 contacts).
    Rapier,
    /// rapier with bare point contacts: no torsional friction at the fingertips.
    #[value(name = "rapier-point")]
    #[serde(rename = "rapier-point")]
    RapierPoint,
}

impl PlantKind {
    /// The two engines compared, reference first.
    pub const BOTH: [PlantKind; 2] = [PlantKind::Mujoco, PlantKind::Rapier];

    /// Lower-case name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Mujoco => "mujoco",
            PlantKind::Rapier => "rapier",
            PlantKind::RapierPoint => "rapier-point",
        }
    }
}

impl std::fmt::Display for PlantKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Builds plant `kind` for `scene`.
///
/// # Errors
/// [`PlantError::Scene`] if the scene does not validate, [`PlantError::Backend`] if the engine
/// cannot build it.
pub fn new_plant(kind: PlantKind, scene: &SceneSpec) -> Result<Box<dyn Plant>, PlantError> {
    Ok(match kind {
        PlantKind::Mujoco => Box::new(MujocoPlant::new(scene)?),
        PlantKind::Rapier => Box::new(RapierPlant::new(scene)?),
        PlantKind::RapierPoint => {
            Box::new(RapierPlant::with_settings(scene, SolverSettings { torsional_friction: false, ..SolverSettings::default() })?)
        }
    })
}
