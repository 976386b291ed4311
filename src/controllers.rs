//! Where a scene's `controllers` entry becomes controller plugins and entities: the platform
//! SMC (with the obstacle crossing and, on a hull, the legs that follow it) and the arm SMC.

use bevy_app::App;
use ferroclimb_plugin_control::{
    AdhesionWatchPlugin, ArmControlPlugin, CrossingPlugin, CrossingSettings, HullLegsPlugin, PlatformControlPlugin,
    TurnLegsPlugin,
};
use ferroclimb_report::RunKind;
use ferroclimb_scene::{
    Scene, SceneError,
    kind::Problem,
    load::Resolver,
    schema::{ArmController, Compensator, CrossingSpec, PlatformController, SensorSpec, Surface, WeightsInit},
    spawn, validate, weights,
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
        check_platform_in(self, scene, false)
    }

    fn crosses_obstacles(&self) -> bool {
        self.crossing.is_some()
    }

    fn build(&self, app: &mut App, scene: &Scene, _run: &RunPlan) -> Result<(), RunError> {
        platform_plugins(app, scene, self);
        spawn::spawn_platform_controller(app.world_mut(), scene, self);
        Ok(())
    }
}

/// `Arm(...)`: the arm SMC of eq. 27 on joints 2 and 3, with its CNN compensator; a scene's
/// `run.nominal_mass_sweep` runs it once per nominal-model scale.
impl ControllerPlugin for ArmController {
    const MASS_SWEEP: bool = true;

    fn name(&self) -> &str {
        &self.name
    }

    fn controls(&self) -> RunKind {
        RunKind::Arm
    }

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        if self.reference == ferroclimb_scene::schema::JointReference::Torch {
            return Err(Problem::at(
                &["controllers", "reference"],
                format!(
                    "controller `{}`: reference Torch is a weld's; expected it inside Weld(arm: ...)",
                    self.name
                ),
            ));
        }
        check_arm(self, scene)
    }

    fn mass_scale(&self) -> f64 {
        self.nominal_mass_scale.get()
    }

    /// A weights file is made absolute (relative to the scene) and checked to load with the
    /// controller's shape, so `check` reports a bad file.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        let Compensator::Cnn(cnn) = &mut self.compensator else {
            return Ok(());
        };
        let WeightsInit::File(file) = &mut cnn.init else {
            return Ok(());
        };
        // A shape the checks will refuse has no weights to read yet.
        if validate::cnn_shape(&cnn.shape).is_err() {
            return Ok(());
        }
        let here = resolver.place(file);
        let absolute = resolver.file(file, "weights file")?;
        weights::load_weights(&absolute, &weights::cnn_shape(&cnn.shape)).map_err(|e| {
            e.with_note(format!(
                "initial weights of controller `{}`, given at {here}",
                self.name
            ))
        })?;
        *file = absolute.display().to_string();
        Ok(())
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

/// A platform controller's plugins: the SMC, on a hull the legs that follow its curvature, and
/// the crossing it may have.
pub(crate) fn platform_plugins(app: &mut App, scene: &Scene, p: &PlatformController) {
    app.add_plugins(PlatformControlPlugin {
        position_limit: p.position_limit.get(),
    });
    if let Surface::Cylinder { radius } = &scene.world.surface {
        app.add_plugins(HullLegsPlugin { radius: radius.get() });
    }
    if let Some(c) = &p.crossing {
        app.add_plugins(crossing_plugin(scene, c));
    }
    // The margin as the robot stands, wherever the backend measures the magnets' gaps on a
    // plane (a hull's gravity turns with the robot's place around it).
    if scene.backend.kind().geometry && matches!(scene.world.surface, Surface::Plane { .. }) {
        let g = spawn::surface_gravity(scene);
        app.add_plugins(AdhesionWatchPlugin {
            gravity: [g.x, g.y, g.z],
            friction: scene.world.friction.get(),
        });
    }
    if let ferroclimb_scene::schema::Turning::LiftEnds { mm, min_margin } = p.turning {
        // The middle pair stays down; the robot turns about its axle.
        let pivot = scene
            .robot
            .wheel_pairs
            .iter()
            .filter_map(validate::inline)
            .find(|w| w.pair == ferroclimb_scene::schema::PairName::Middle)
            .map_or(0.0, |w| w.axle_x.get());
        app.add_plugins(TurnLegsPlugin {
            lift: [true, false, true],
            height: mm.get() / 1000.0,
            pivot,
            min_margin: min_margin.get(),
        });
    }
}

/// The shortest stroke of the robot's lift legs, m (∞ without legs).
fn shortest_stroke(scene: &Scene) -> f64 {
    scene
        .robot
        .lift_legs
        .iter()
        .filter_map(validate::inline)
        .map(|l| l.stroke.get())
        .fold(f64::INFINITY, f64::min)
}

/// The cross-value checks of a `Platform` controller: its d̂ interval, its preset path, its
/// crossing (a physics backend, a lidar, the legs' stroke) and the pose sensor it needs; the
/// seam's path only as a weld's platform (`in_weld`).
pub(crate) fn check_platform_in(p: &PlatformController, scene: &Scene, in_weld: bool) -> Result<(), Problem> {
    let robot = &scene.robot;
    let name = &p.name;
    if p.reference == ferroclimb_scene::schema::Reference::Seam && !in_weld {
        return Err(Problem::at(
            &["controllers", "reference"],
            format!("controller `{name}`: reference Seam is a weld's path; expected it inside Weld(platform: ...)"),
        ));
    }
    let physics = scene.backend.kind().geometry;
    if p.crossing.is_some() && matches!(scene.world.surface, Surface::Cylinder { .. }) {
        return Err(Problem::at(
            &["controllers", "crossing"],
            format!(
                "controller `{name}` has a crossing on a Cylinder hull, where its legs follow the hull's curvature; obstacles stand on Plane surfaces only"
            ),
        ));
    }
    if let Some((lo, hi)) = p.d_hat_range
        && !(lo.get() < hi.get() && (lo.get()..=hi.get()).contains(&p.d_hat0.get()))
    {
        return Err(Problem::at(
            &["controllers", "d_hat_range"],
            format!(
                "controller `{name}`: d_hat_range ({}, {}) with d_hat0 {}; expected lower < upper with d_hat0 between them",
                lo.get(),
                hi.get(),
                p.d_hat0.get()
            ),
        ));
    }
    if let ferroclimb_scene::schema::Reference::Preset {
        pieces, speed_mm_min, ..
    } = &p.reference
    {
        let zero_arc = pieces
            .iter()
            .any(|x| matches!(x, ferroclimb_scene::schema::PieceSpec::Arc { degrees, .. } if degrees.get() == 0.0));
        if pieces.is_empty() || pieces.len() > ferroclimb_model::reference::MAX_SEGMENTS || zero_arc {
            return Err(Problem::at(
                &["controllers", "pieces"],
                format!(
                    "controller `{name}`: a preset path of {} piece(s); expected 1 to {} lines and arcs with a non-zero angle",
                    pieces.len(),
                    ferroclimb_model::reference::MAX_SEGMENTS
                ),
            ));
        }
        if speed_mm_min.get() > 1800.0 {
            return Err(Problem::at(
                &["controllers", "speed_mm_min"],
                format!(
                    "controller `{name}`: speed {} mm/min; expected at most the robot's 1800 mm/min",
                    speed_mm_min.get()
                ),
            ));
        }
    }
    if let ferroclimb_scene::schema::Turning::LiftEnds { mm, .. } = p.turning {
        let why = if !physics {
            Some(format!(
                "expected a backend with legs and wheels on the steel, e.g. Rapier(...) (the {} backend has none)",
                scene.backend.kind_name()
            ))
        } else if p.crossing.is_some() {
            Some("the crossing sequence moves the legs too; expected one of turning and crossing".to_string())
        } else if matches!(scene.world.surface, Surface::Cylinder { .. }) {
            Some("on a Cylinder hull the legs follow its curvature; expected a Plane surface".to_string())
        } else {
            let stroke = shortest_stroke(scene);
            (mm.get() / 1000.0 > stroke).then(|| {
                format!(
                    "{} mm is more than the legs' stroke of {} mm",
                    mm.get(),
                    stroke * 1000.0
                )
            })
        };
        if let Some(why) = why {
            return Err(Problem::at(
                &["controllers", "turning"],
                format!("controller `{name}`: turning LiftEnds: {why}"),
            ));
        }
    }
    if let Some(c) = &p.crossing {
        if !physics {
            return Err(Problem::at(
                &["controllers", "crossing"],
                format!(
                    "controller `{name}` crosses obstacles; expected a backend that simulates them, e.g. Rapier(...) (the {} backend has no obstacles)",
                    scene.backend.kind_name()
                ),
            ));
        }
        if !robot.sensors.iter().any(|s| matches!(s, SensorSpec::Lidar { .. })) {
            return Err(Problem::at(
                &["controllers", "crossing"],
                format!("controller `{name}` crosses obstacles; expected a Lidar sensor in robot.sensors"),
            ));
        }
        let stroke = shortest_stroke(scene);
        if c.lift_height.get() > stroke {
            return Err(Problem::at(
                &["controllers", "lift_height"],
                format!(
                    "controller `{name}`: crossing lift_height {} m is more than the legs' stroke {stroke} m",
                    c.lift_height.get()
                ),
            ));
        }
    }
    if !robot.sensors.iter().any(|s| matches!(s, SensorSpec::Pose { .. })) {
        return Err(Problem::at(
            &["robot", "sensors"],
            format!("controller `{name}` needs a pose measurement; expected a Pose sensor in robot.sensors"),
        ));
    }
    Ok(())
}

/// The cross-value checks of an `Arm` controller: the links it drives and its CNN's shape.
pub(crate) fn check_arm(arm: &ArmController, scene: &Scene) -> Result<(), Problem> {
    let robot = &scene.robot;
    let name = &arm.name;
    let links = &robot.arm.joints[1..3];
    if links
        .iter()
        .any(|j| j.link_mass.get() <= 0.0 || j.link_length.get() <= 0.0)
    {
        return Err(Problem::at(
            &["robot", "arm", "joints"],
            format!("controller `{name}` drives joints 2 and 3; expected their link_mass and link_length > 0"),
        ));
    }
    if let Compensator::Cnn(cnn) = &arm.compensator {
        validate::cnn_shape(&cnn.shape)
            .map_err(|m| Problem::at(&["controllers", "shape"], format!("controller `{name}`: {m}")))?;
    }
    Ok(())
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
