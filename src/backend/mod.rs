//! Where a scene's `backend` entry becomes a backend plugin: one module per backend kind, each
//! its `BackendPlugin` implementation and one function from the scene to its plugin. Every backend receives the robot the same
//! way, as the entities `ferroclimb_scene::spawn::spawn_robot` made; its plugin carries only
//! its own settings (and, for a simulator, the world).

pub mod hardware;
pub mod model;
pub mod rapier;

use bevy_app::App;
use ferroclimb_scene::Scene;

use crate::{
    plan::RunError,
    registry::{self, BackendCode, BackendContext, Registry},
};

/// Registers ferroclimb's own backend kinds, `Model`, `Rapier` and `Hardware`.
pub(crate) fn register(registry: &mut Registry) {
    registry
        .backend::<ferroclimb_scene::schema::ModelBackend>("Model")
        .backend::<ferroclimb_scene::schema::RapierBackend>("Rapier")
        .backend::<ferroclimb_scene::schema::hardware::Hardware>("Hardware");
}

/// Adds the scene's backend to `app` through its kind.
pub(crate) fn add(app: &mut App, scene: &Scene, context: BackendContext) -> Result<(), RunError> {
    let code = registry::code::<BackendCode>(scene.backend.kind())?;
    (code.build)(scene.backend.spec(), app, scene, context)
}

/// Whether the scene's backend records physics readings.
pub(crate) fn physics(scene: &Scene) -> bool {
    registry::code::<BackendCode>(scene.backend.kind()).is_ok_and(|c| c.physics)
}
