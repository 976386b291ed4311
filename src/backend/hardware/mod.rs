//! `backend: Hardware(link: ..., drives: ...)`: the Modbus drive adapter. (The emulator, a
//! process of its own, reads the same entry: `ferroclimb_emulator::from_scene`.)

use bevy_app::App;
use ferroclimb_hardware::{HardwareBackendPlugin, HardwareError};
use ferroclimb_scene::{
    Scene, SceneError,
    kind::Problem,
    load::Resolver,
    schema::{ClockName, hardware::Hardware},
};

mod check;

use crate::{
    plan::RunError,
    registry::{BackendContext, BackendPlugin},
};

impl BackendPlugin for Hardware {
    const CLOCK: ClockName = ClockName::WallClock;

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        check::hardware_backend(self, scene)
    }

    /// An included drive set keeps its file, so its problems point into it.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        if let Some(source) = resolver.include(&mut self.drives)? {
            self.drives_source = Some(source);
        }
        Ok(())
    }

    fn build(&self, app: &mut App, scene: &Scene, context: BackendContext) -> Result<(), RunError> {
        if let Some(plugin) = plugin(scene, context.pace) {
            app.add_plugins(plugin);
        }
        match app.world().get_resource::<HardwareError>() {
            Some(e) => Err(RunError::Hardware(e.0.clone())),
            None => Ok(()),
        }
    }
}

/// The drive adapter of `scene`, or `None` if its backend is not `Hardware`. With `pace`, the
/// adapter keeps the tick on the wall clock itself.
pub fn plugin(scene: &Scene, pace: bool) -> Option<HardwareBackendPlugin> {
    let hardware = scene.backend.get::<Hardware>()?;
    Some(HardwareBackendPlugin {
        hardware: hardware.clone(),
        pace,
    })
}
