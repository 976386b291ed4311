//! Where a scene's `backend` entry becomes a backend plugin: one module per backend, each one
//! function from the scene to that backend's plugin. Every backend receives the robot the same
//! way, as the entities `ferroclimb_scene::spawn::spawn_robot` made; its plugin carries only
//! its own settings (and, for a simulator, the world).

pub mod hardware;
pub mod model;
pub mod rapier;

use bevy_app::App;
use ferroclimb_scene::{Scene, schema::Backend};

use crate::plan::RunError;

/// Adds the scene's backend to `app`. With `arm`, an arm controller runs, so the simulators
/// simulate the arm; with `pace`, the hardware adapter keeps the tick on the wall clock itself
/// (alone; in a wall-clock deployment the link does).
pub(crate) fn add(app: &mut App, scene: &Scene, arm: bool, pace: bool) -> Result<(), RunError> {
    match &scene.backend {
        Backend::Model { .. } => {
            app.add_plugins(model::plugin(scene, arm));
        }
        Backend::Rapier { .. } => {
            if let Some(plugin) = rapier::plugin(scene, arm) {
                app.add_plugins(plugin);
            }
        }
        Backend::Hardware(_) => {
            if let Some(plugin) = hardware::plugin(scene, pace) {
                app.add_plugins(plugin);
            }
            if let Some(e) = app.world().get_resource::<ferroclimb_hardware::HardwareError>() {
                return Err(RunError::Hardware(e.0.clone()));
            }
        }
    }
    Ok(())
}
