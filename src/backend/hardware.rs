//! `backend: Hardware(link: ..., drives: ...)`: the Modbus drive adapter. (The emulator, a
//! process of its own, reads the same entry: `ferroclimb_emulator::from_scene`.)

use ferroclimb_hardware::HardwareBackendPlugin;
use ferroclimb_scene::{Scene, schema::Backend};

/// The drive adapter of `scene`, or `None` if its backend is not `Hardware`. With `pace`, the
/// adapter keeps the tick on the wall clock itself.
pub fn plugin(scene: &Scene, pace: bool) -> Option<HardwareBackendPlugin> {
    let Backend::Hardware(hardware) = &scene.backend else {
        return None;
    };
    Some(HardwareBackendPlugin {
        hardware: (**hardware).clone(),
        pace,
    })
}
