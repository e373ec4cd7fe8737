//! Which physics plant an episode runs on: MuJoCo (the reference) or rapier (the cross-check).
//! Both implement [`plant_api::Plant`]; the master does not know which it steps.

use mujoco_plant::MujocoPlant;
use plant_api::{Plant, PlantError, SceneSpec};
use rapier_plant::RapierPlant;
use serde::{Deserialize, Serialize};

/// A physics engine for the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// MuJoCo 3.17 (`mujoco_plant`), the reference.
    #[default]
    Mujoco,
    /// rapier3d-f64 0.36 (`rapier_plant`), the cross-check.
    Rapier,
}

impl PlantKind {
    /// Both plants, reference first.
    pub const ALL: [PlantKind; 2] = [PlantKind::Mujoco, PlantKind::Rapier];

    /// Lower-case name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Mujoco => "mujoco",
            PlantKind::Rapier => "rapier",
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
    })
}
