//! `backend: Model(...)`: the exact kinematic model of the platform (and eq. 10 for the arm).

use bevy_app::App;
use ferroclimb_model::arm::Joints2;
use ferroclimb_scene::{
    Scene,
    schema::{Disturbance, InjectedFault, ModelBackend},
};
use ferroclimb_sim_model::{ModelBackendPlugin, PoseFault};

use crate::{
    plan::RunError,
    registry::{BackendContext, BackendPlugin},
};

impl BackendPlugin for ModelBackend {
    fn build(&self, app: &mut App, scene: &Scene, context: BackendContext) -> Result<(), RunError> {
        app.add_plugins(plugin(scene, context.arm));
        Ok(())
    }
}

/// The model backend of `scene` (any backend entry but `Model` gives the model without
/// injected faults or disturbance); with `arm`, it simulates arm joints 2 and 3.
pub fn plugin(scene: &Scene, arm: bool) -> ModelBackendPlugin {
    let dt = scene.run.dt.get();
    let tick = |at: f64| (at / dt).round() as u64;
    let (inject, arm_disturbance) = match scene.backend.get::<ModelBackend>() {
        Some(m) => (m.inject.as_slice(), &m.arm_disturbance),
        None => (&[][..], &Disturbance::None),
    };
    let inject = inject
        .iter()
        .map(|f| match *f {
            InjectedFault::NonFinitePose { at } => PoseFault::NonFinite { tick: tick(at.get()) },
            InjectedFault::PoseOffset { at, dx } => PoseFault::Offset {
                tick: tick(at.get()),
                dx: dx.get(),
            },
        })
        .collect();
    let arm_disturbance = match arm_disturbance {
        Disturbance::None => (Joints2::zeros(), 0.0),
        Disturbance::Sine { amplitude, omega } => (Joints2::new(amplitude.0.get(), amplitude.1.get()), omega.get()),
    };
    ModelBackendPlugin {
        seed: scene.run.seed,
        inject,
        arm_disturbance,
        simulate_arm: arm,
    }
}
