//! Where a scene's `controllers` entry becomes controller plugins and entities: the platform
//! SMC (with the obstacle crossing and, on a hull, the legs that follow it) and the arm SMC.

use bevy_app::App;
use ferroclimb_plugin_control::{
    ArmControlPlugin, CrossingPlugin, CrossingSettings, HullLegsPlugin, PlatformControlPlugin,
};
use ferroclimb_report::RunKind;
use ferroclimb_scene::{
    Scene,
    kind::Problem,
    schema::{ArmController, CrossingSpec, PlatformController, Surface},
    spawn, validate,
};

use crate::{
    plan::{RunError, RunPlan},
    registry::{self, ControllerCode, ControllerPlugin, Registry},
};

/// Registers ferroclimb's own controller kinds, `Platform` and `Arm`.
pub(crate) fn register(registry: &mut Registry) {
    registry
        .controller::<PlatformController>("Platform")
        .controller::<ArmController>("Arm");
}

/// Adds the planned run's controller to `app` through its kind: its plugins and its entity.
pub(crate) fn add(app: &mut App, scene: &Scene, plan: &RunPlan) -> Result<(), RunError> {
    let code = registry::code::<ControllerCode>(plan.controller.kind())?;
    (code.build)(plan.controller.spec(), app, scene, plan)
}

/// `Platform(...)`: the adaptive platform SMC (§3.2), with the obstacle crossing it may have
/// and, on a hull, the legs that follow the curvature.
impl ControllerPlugin for PlatformController {
    fn name(&self) -> &str {
        &self.name
    }

    fn controls(&self) -> RunKind {
        RunKind::Platform
    }

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        validate::platform_controller(self, scene)
    }

    fn crosses_obstacles(&self) -> bool {
        self.crossing.is_some()
    }

    fn build(&self, app: &mut App, scene: &Scene, _run: &RunPlan) -> Result<(), RunError> {
        app.add_plugins(PlatformControlPlugin {
            position_limit: self.position_limit.get(),
        });
        if let Surface::Cylinder { radius } = &scene.world.surface {
            app.add_plugins(HullLegsPlugin { radius: radius.get() });
        }
        if let Some(c) = &self.crossing {
            app.add_plugins(crossing_plugin(scene, c));
        }
        spawn::spawn_platform_controller(app.world_mut(), scene, self);
        Ok(())
    }
}

/// `Arm(...)`: the arm SMC of eq. 27 on joints 2 and 3, with its CNN compensator; a scene's
/// `run.nominal_mass_sweep` runs it once per nominal-model scale.
impl ControllerPlugin for ArmController {
    fn name(&self) -> &str {
        &self.name
    }

    fn controls(&self) -> RunKind {
        RunKind::Arm
    }

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        validate::arm_controller(self, scene)
    }

    fn mass_scale(&self) -> f64 {
        self.nominal_mass_scale.get()
    }

    fn runs(&self, scene: &Scene) -> Vec<(String, f64)> {
        let sweep = &scene.run.nominal_mass_sweep;
        if sweep.is_empty() {
            return vec![(self.name.clone(), self.mass_scale())];
        }
        sweep
            .iter()
            .map(|k| (format!("{}@{}", self.name, k.get()), k.get()))
            .collect()
    }

    fn build(&self, app: &mut App, scene: &Scene, run: &RunPlan) -> Result<(), RunError> {
        app.add_plugins(ArmControlPlugin);
        spawn::spawn_arm_controller(app.world_mut(), scene, self, &run.name, run.mass_scale)?;
        Ok(())
    }
}

/// The obstacle crossing of a platform controller: its thresholds (times as whole ticks), the
/// surface gravity and the friction the adhesion margin is computed with.
pub fn crossing_plugin(scene: &Scene, c: &CrossingSpec) -> CrossingPlugin {
    let dt = scene.run.dt.get();
    let ticks = |s: f64| (s / dt).round().max(1.0) as u32;
    let g = spawn::surface_gravity(scene);
    CrossingPlugin {
        settings: CrossingSettings {
            trigger_range: c.trigger_range.get(),
            obstacle_depth: c.obstacle_depth.get(),
            clearance: c.clearance.get(),
            lift_height: c.lift_height.get(),
            extension_tolerance: c.extension_tolerance.get(),
            gap_tolerance: c.gap_tolerance.get(),
            confirm_ticks: ticks(c.confirm_time.get()),
            confirm_timeout: ticks(c.confirm_timeout.get()),
            min_margin: c.min_margin.get(),
            creep_speed: c.creep_speed.get(),
        },
        gravity: [g.x, g.y, g.z],
        friction: scene.world.friction.get(),
    }
}
