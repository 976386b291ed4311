//! Where a scene's `Weld(...)` controller and `SeamDetector()` sensor become plugins and
//! entities: the platform SMC on a path along the seam, the arm's CNN-SMC on the torch's joint
//! references, the weld sequence, the detector; on the simulator's side, the seam camera.

use bevy_app::App;
use ferroclimb_control::weld::{
    BEND_TANGENT_PER_TRAIL, Hop, MAX_ROUNDED_TURN, MAX_TORCH_SWING, SeamPathError, WeldMachine, WeldSettings,
    corner_tangent, corner_turns, lane::LaneKeeper, mount_in_chassis, seam_path, torch_swing,
};
use ferroclimb_core::weld::{ArcCommand, SeamWorld, WeldController as WeldComponent, WeldState, WeldTelemetry};
use ferroclimb_model::{
    ConstantTwistPath, PathPiece, Pose, PresetPath, ReferenceTrajectory, Twist,
    arm5::Joints5,
    seam::{Seam, left},
};
use ferroclimb_plugin_control::{ArmControlPlugin, SeamDetectorPlugin, WeldPlugin};
use ferroclimb_report::RunKind;
use ferroclimb_scene::{
    Scene,
    kind::Problem,
    load::Resolver,
    schema::{ArmController, JointReference, PlatformController, Reference, SeamDetector, SensorSpec, WeldController},
    spawn,
};
use ferroclimb_sim_camera::SeamCameraSimPlugin;
use ferroclimb_vision::Detection;

use crate::{
    plan::{RunError, RunPlan},
    registry::{ControllerPlugin, Registry, SensorPlugin},
};

/// Registers the welding job's kinds: the `Weld` controller and the `SeamDetector` sensor.
pub(crate) fn register(registry: &mut Registry) {
    registry
        .controller::<WeldController>("Weld")
        .sensor::<SeamDetector>("SeamDetector");
}

/// How far before the weld's start the torch sets off beyond the camera's lead, m: the camera
/// must have seen the start before the torch gets there.
const RUN_IN_MARGIN: f64 = 0.02;

fn platform(w: &WeldController) -> Option<&PlatformController> {
    w.platform.get::<PlatformController>()
}

fn arm(w: &WeldController) -> Option<&ArmController> {
    w.arm.get::<ArmController>()
}

/// The robot's seam camera: its lead ahead of the tip (m) and its frame rate (Hz).
fn seam_camera(scene: &Scene) -> Option<(f64, f64)> {
    scene.robot.sensors.iter().find_map(|s| match s {
        SensorSpec::SeamCamera { lead, rate_hz, .. } => Some((lead.get(), rate_hz.get())),
        _ => None,
    })
}

/// The seam as drawn, by name.
fn drawn_seam(scene: &Scene, name: &str) -> Option<Seam> {
    scene
        .world
        .seams
        .iter()
        .find(|s| s.name == name)
        .and_then(|s| spawn::seam(s, false))
}

/// The arm's joints where the scene starts them.
fn initial_joints(scene: &Scene) -> Joints5 {
    let j = &scene.robot.arm.joints;
    Joints5::from_fn(|i, _| j.get(i).map_or(0.0, |j| j.initial.get()))
}

/// Where the torch tip stands in the chassis frame at the arm's starting posture.
fn torch_on_chassis(scene: &Scene) -> Option<nalgebra::Vector3<f64>> {
    let geometry = spawn::arm_geometry(scene)?;
    let mount = spawn::arm_mount(scene);
    let tip =
        mount_in_chassis(mount.position, mount.yaw) * nalgebra::Point3::from(geometry.tip(&initial_joints(scene)));
    Some(tip.coords)
}

/// The chassis's geometric centre above the steel, m.
fn chassis_height(scene: &Scene) -> f64 {
    scene.robot.body.belly.get() + scene.robot.body.size.2.get() / 2.0
}

/// The pose that puts the torch (at its starting posture) over the drawn line at `s`.
pub fn pose_for_torch_at(scene: &Scene, seam: &Seam, s: f64) -> Option<Pose> {
    let torch = torch_on_chassis(scene)?;
    let (p, t) = seam.drawn_at(s.clamp(0.0, seam.length()));
    let p = p + t * (s - s.clamp(0.0, seam.length()));
    let heading = t.y.atan2(t.x);
    // The chassis centre is the tip less its offset turned by the heading.
    let offset = t * torch.x + left(t) * torch.y;
    let centre = p - offset;
    Some(Pose::new(centre.x, centre.y, heading))
}

/// How far before the weld's start the torch sets off: the camera's lead and a margin.
fn run_in(scene: &Scene) -> f64 {
    seam_camera(scene).map_or(0.0, |(lead, _)| lead) + RUN_IN_MARGIN
}

/// A corner of a weld's seam as the platform turns through it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerPlan {
    /// The seam's point it is at.
    pub point: usize,
    /// Its turn, rad, positive to the left.
    pub turn: f64,
    /// The seam's radius there, m (0: a sharp bend).
    pub radius: f64,
    /// The straight the platform's arc takes either side of it, m.
    pub tangent: f64,
    /// How far the trailing torch, a point of the chassis, is carried off the seam there with
    /// the chassis exactly on its path, m: what the arm takes up.
    pub swing: f64,
}

/// The corners ahead of a torch starting at `from` (m along the drawn line) that the
/// platform turns through, and the segment the torch starts on: each sharp bend over
/// `BEND_TANGENT_PER_TRAIL` times the torch's trail, each rounded corner on the arc that keeps
/// the trailing torch nearest the seam (`corner_tangent`). A rounded corner whose best arc
/// carries the torch too far off, or that turns too far, is refused, as is a start on a
/// corner's arc.
pub fn corner_plans(scene: &Scene, seam: &Seam, from: f64) -> Result<(usize, Vec<CornerPlan>), String> {
    let torch = torch_on_chassis(scene).ok_or("the robot has no five-joint arm")?;
    let (trail, offset) = (torch.x.abs(), -torch.y);
    let first = seam.straight_of(from).map_err(|corner| {
        format!("the torch starts at s = {from:.3} m, on the arc round point {corner}; expected a start on a straight")
    })?;
    let radii = &seam.radii()[first.min(seam.radii().len())..];
    let mut plans = Vec::with_capacity(radii.len());
    for (k, (turn, radius)) in corner_turns(&seam.points()[first..]).into_iter().zip(radii).enumerate() {
        let point = first + k + 1;
        let (tangent, swing) = if *radius > 0.0 {
            let (tangent, swing) = corner_tangent(*radius, turn, trail, offset);
            if swing > MAX_TORCH_SWING || turn.abs() > MAX_ROUNDED_TURN {
                return Err(SeamPathError::TooTight(point, turn.abs(), swing).to_string());
            }
            (tangent, swing)
        } else {
            let tangent = BEND_TANGENT_PER_TRAIL * trail;
            (tangent, torch_swing(0.0, turn, tangent, trail, offset))
        };
        plans.push(CornerPlan {
            point,
            turn,
            radius: *radius,
            tangent,
            swing,
        });
    }
    Ok((first, plans))
}

/// The platform's path along a bent seam from `start` (where the torch, at its starting
/// posture, puts the centre at the run-in, `from` along the drawn line), through the corners
/// of [`corner_plans`]; those before the segment the torch starts on are behind it.
fn seam_path_of(scene: &Scene, seam: &Seam, start: &Pose, from: f64) -> Result<Vec<PathPiece>, String> {
    let torch = torch_on_chassis(scene).ok_or("the robot has no five-joint arm")?;
    let (first, plans) = corner_plans(scene, seam, from)?;
    let (tangents, radii): (Vec<f64>, Vec<f64>) = plans.iter().map(|c| (c.tangent, c.radius)).unzip();
    let beyond = torch.x.abs() + PATH_BEYOND_END;
    seam_path(&seam.points()[first..], &tangents, &radii, start, -torch.y, beyond).map_err(|e| {
        // Its points are counted from the seam's first.
        match e {
            SeamPathError::TooSharp(i, a) => SeamPathError::TooSharp(first + i, a),
            SeamPathError::TooShort(i, have, need) => SeamPathError::TooShort(first + i, have, need),
            SeamPathError::TooTight(i, a, s) => SeamPathError::TooTight(first + i, a, s),
            SeamPathError::TooManyPoints(n) => SeamPathError::TooManyPoints(n),
        }
        .to_string()
    })
}

/// A weld controller's seam and the corners its platform turns through.
#[derive(Clone, Debug, PartialEq)]
pub struct WeldPlan {
    /// The controller's name.
    pub name: String,
    /// Its seam's name.
    pub seam: String,
    /// The seam's drawn length, m.
    pub length: f64,
    /// The corners ahead of its start, or why its platform cannot turn through them.
    pub corners: Result<Vec<CornerPlan>, String>,
}

/// Each weld controller of the scene with its seam's corners.
pub fn weld_plans(scene: &Scene) -> Vec<WeldPlan> {
    scene
        .controllers
        .iter()
        .filter_map(|c| c.get::<WeldController>())
        .filter_map(|w| {
            let seam = drawn_seam(scene, &w.seam)?;
            Some(WeldPlan {
                name: w.name.clone(),
                seam: w.seam.clone(),
                length: seam.length(),
                corners: corner_plans(scene, &seam, w.start.get() - run_in(scene)).map(|(_, p)| p),
            })
        })
        .collect()
}

/// How far the platform's path along a bent seam goes on past where the torch ends it, m (the
/// weld parks and stops it there).
const PATH_BEYOND_END: f64 = 0.5;

impl ControllerPlugin for WeldController {
    fn name(&self) -> &str {
        &self.name
    }

    fn controls(&self) -> RunKind {
        RunKind::Weld
    }

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        check_weld(self, scene)
    }

    /// The arm's weights file, resolved as an `Arm` entry's is.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), ferroclimb_scene::SceneError> {
        self.arm.resolve(resolver)?;
        self.platform.resolve(resolver)
    }

    fn build(&self, app: &mut App, scene: &Scene, _run: &RunPlan) -> Result<(), RunError> {
        let (Some(p), Some(a), Some(seam)) = (platform(self), arm(self), drawn_seam(scene, &self.seam)) else {
            return Err(RunError::Plugin(format!("weld `{}` is not checked", self.name)));
        };
        let frame_rate = seam_camera(scene).map_or(0.0, |(_, rate)| rate);
        let run_in = run_in(scene);
        let start = self.start.get();
        let end = self.end.map_or(seam.length(), |e| e.get());
        let speed = self.speed_mm_min.get() / 60_000.0;
        let path_start = pose_for_torch_at(scene, &seam, start - run_in)
            .ok_or_else(|| RunError::Plugin("the robot has no five-joint arm".into()))?;
        crate::controllers::platform_plugins(app, scene, p);
        app.add_plugins((ArmControlPlugin, WeldPlugin));
        let path = if seam.points().len() == 2 && self.lane_change.is_none() {
            ReferenceTrajectory::Consistent(ConstantTwistPath::new(
                path_start,
                Twist::new(speed, 0.0),
                p.d_hat0.get(),
            ))
        } else {
            // A path that may change lane is a preset one; along a straight seam it is the same
            // line as the constant twist's, to its end and beyond.
            let pieces = if seam.points().len() == 2 {
                let torch = torch_on_chassis(scene).map_or(0.0, |t| t.x.abs());
                vec![PathPiece::Line(end - (start - run_in) + torch + PATH_BEYOND_END)]
            } else {
                seam_path_of(scene, &seam, &path_start, start - run_in).map_err(RunError::Plugin)?
            };
            ReferenceTrajectory::Preset(
                PresetPath::new(path_start, &pieces, speed, p.d_hat0.get())
                    .ok_or_else(|| RunError::Plugin(format!("weld `{}`: no path along its seam", self.name)))?,
            )
        };
        let world = app.world_mut();
        spawn::spawn_platform_controller_on(world, scene, p, path);
        spawn::spawn_arm_controller(world, scene, a, &a.name, 1.0)?;
        world.spawn(ArcCommand::default());
        let ms = |v: f64| v / 1e3;
        world.spawn((
            WeldComponent {
                name: self.name.clone(),
                seam_name: self.seam.clone(),
                drawn: seam,
                shape: spawn::surface_shape(scene),
                chassis_height: chassis_height(scene),
                standoff: self.standoff.get(),
                travel_angle: self.travel_angle_deg.get().to_radians(),
                reach_tolerance: 1e-4,
                hold_arm: self.hold_arm,
                prefilter: self.prefilter.get(),
                rate_feedforward: ms(self.rate_feedforward_ms.get()),
                lateral_feedforward: ms(self.lateral_feedforward_ms.get()),
                joint_limits: (self.joint_speed_limit.get(), self.joint_accel_limit.get()),
                obstacle_depth: p
                    .crossing
                    .as_ref()
                    .map_or(DEFAULT_OBSTACLE_DEPTH, |c| c.obstacle_depth.get()),
                home: initial_joints(scene),
            },
            WeldState {
                machine: WeldMachine::new(
                    WeldSettings {
                        start,
                        run_in,
                        end,
                        speed,
                        tolerance: self.tolerance.get(),
                        out_of_tolerance_time: ms(self.out_of_tolerance_ms.get()),
                        settle_time: ms(self.settle_ms.get()),
                        seam_loss_time: ms(self.seam_loss_ms.get()),
                        restart_overlap: self.restart_overlap.get(),
                    },
                    Hop {
                        clearance: self.hop_clearance.get(),
                        lift: self.hop_lift.get(),
                        longest: self.longest_obstacle.get(),
                    },
                    self.park_lift.get(),
                ),
                map: ferroclimb_control::weld::SeamMap::with_room(SEAM_MAP_ROOM),
                live: ferroclimb_control::weld::LiveHeight::new(ms(self.height_window_ms.get()), frame_rate),
                ride: ferroclimb_control::weld::RideHeight::new(ms(self.ride_height_ms.get()), RIDE_HEIGHT_BOUND),
                prefilter: None,
                tilt: ferroclimb_control::weld::ChassisTilt::new(
                    ms(self.tilt_highpass_ms.get()),
                    ms(self.tilt_gravity_ms.get()),
                    spawn::surface_gravity(scene),
                ),
                history: std::collections::VecDeque::with_capacity(ferroclimb_plugin_control::WELD_HISTORY),
                target: None,
                previous_goal: None,
                integral: ferroclimb_control::weld::JointIntegral::new(JOINT_INTEGRAL_GAIN, JOINT_INTEGRAL_LIMIT),
                obstacle: None,
                down_since: 0,
                refused: 0,
                refused_total: 0,
                lane: self
                    .lane_change
                    .as_ref()
                    .map(|l| LaneKeeper::new(l.band.get(), l.radius.get(), ms(l.smoothing_ms.get()))),
            },
            WeldTelemetry::default(),
        ));
        Ok(())
    }
}

/// The integral action on joints 1, 4 and 5: 10 /s, a twentieth of their position loops'
/// bandwidth (2·10⁴ N·m/rad on links of about 1 kg·m²), up to 10 mrad.
const JOINT_INTEGRAL_GAIN: f64 = 10.0;
const JOINT_INTEGRAL_LIMIT: f64 = 0.01;

/// The tightest arcs a weld's path may move over on, m: the trailing torch, 0.47 m behind the
/// centre, swings about 0.47·a the wrong way while the first arc turns by a, and with a 2 m
/// radius a 20 mm move already turns 4°.
const MIN_LANE_RADIUS: f64 = 2.0;

/// An obstacle's depth along the seam without a crossing to say it, m (the paper's 90 mm).
const DEFAULT_OBSTACLE_DEPTH: f64 = 0.09;

/// Camera readings a weld keeps (at 25 frames a second, 160 s of them).
const SEAM_MAP_ROOM: usize = 4096;

/// The camera's part of the chassis's sink is at most this either way, m: the wheels' contacts
/// and the magnets' pull on the shipped hull come to 1.9 mm; more is something else (a plate
/// standing proud, something on the steel taken for it).
const RIDE_HEIGHT_BOUND: f64 = 0.005;

/// The cross-value checks of a weld: its seam, its platform and arm entries, the camera and a
/// detector, the physics that simulates the arm, and the span it welds.
fn check_weld(w: &WeldController, scene: &Scene) -> Result<(), Problem> {
    let name = &w.name;
    let at = |keys: &[&str], m: String| Problem::at(keys, m);
    if !scene.world.seams.iter().any(|s| s.name == w.seam) {
        let names: Vec<&str> = scene.world.seams.iter().map(|s| s.name.as_str()).collect();
        return Err(at(
            &["controllers", "seam"],
            format!(
                "weld `{name}`: no seam `{}` in world.seams (there are: {names:?})",
                w.seam
            ),
        ));
    }
    let Some(p) = platform(w) else {
        return Err(at(
            &["controllers", "platform"],
            format!(
                "weld `{name}`: platform is a `{}` entry; expected Platform(...)",
                w.platform.kind_name()
            ),
        ));
    };
    if p.reference != Reference::Seam {
        return Err(at(
            &["controllers", "platform", "reference"],
            format!("weld `{name}`: its platform follows the seam; expected reference: Seam"),
        ));
    }
    let Some(a) = arm(w) else {
        return Err(at(
            &["controllers", "arm"],
            format!(
                "weld `{name}`: arm is a `{}` entry; expected Arm(...)",
                w.arm.kind_name()
            ),
        ));
    };
    if a.reference != JointReference::Torch {
        return Err(at(
            &["controllers", "arm", "reference"],
            format!("weld `{name}`: its arm follows the torch; expected reference: Torch"),
        ));
    }
    crate::controllers::check_platform_in(p, scene, true)?;
    crate::controllers::check_arm(a, scene)?;
    if seam_camera(scene).is_none() {
        return Err(at(
            &["robot", "sensors"],
            format!("weld `{name}` sees the seam with a camera; expected a SeamCamera in robot.sensors"),
        ));
    }
    if scene.sensors.is_empty() {
        return Err(at(
            &["sensors"],
            format!("weld `{name}` needs a seam detector; expected one in sensors, e.g. SeamDetector()"),
        ));
    }
    if scene.backend.get::<ferroclimb_scene::schema::RapierBackend>().is_none() {
        return Err(at(
            &["backend"],
            format!(
                "weld `{name}` needs the arm and the seams simulated; expected Rapier(...) (the {} backend has no camera)",
                scene.backend.kind_name()
            ),
        ));
    }
    let drawn = drawn_seam(scene, &w.seam);
    if let Some(seam) = &drawn
        && let Some(start) = pose_for_torch_at(scene, seam, w.start.get() - run_in(scene))
        && let Err(e) = seam_path_of(scene, seam, &start, w.start.get() - run_in(scene))
    {
        return Err(at(
            &["controllers", "seam"],
            format!("weld `{name}`: seam `{}`: {e}", w.seam),
        ));
    }
    if let Some(lane) = &w.lane_change
        && lane.radius.get() < MIN_LANE_RADIUS
    {
        return Err(at(
            &["controllers", "lane_change", "radius"],
            format!(
                "weld `{name}`: lane_change radius {} m; expected at least {MIN_LANE_RADIUS} m (tighter arcs swing the trailing torch further off the seam than they bring it back)",
                lane.radius.get()
            ),
        ));
    }
    let length = drawn.map_or(0.0, |s| s.length());
    let end = w.end.map_or(length, |e| e.get());
    if !(w.start.get() < end && end <= length + 1e-9) {
        return Err(at(
            &["controllers", "end"],
            format!(
                "weld `{name}`: from {} m to {end} m along a seam of {length} m; expected start < end ≤ the seam's length",
                w.start.get()
            ),
        ));
    }
    Ok(())
}

/// `SeamDetector(...)`: `ferroclimb_vision::detect` on every frame of the SeamCamera.
impl SensorPlugin for SeamDetector {
    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        if !scene
            .robot
            .sensors
            .iter()
            .any(|s| matches!(s, SensorSpec::SeamCamera { .. }))
        {
            return Err(Problem::at(
                &["sensors"],
                "SeamDetector reads the seam camera's frames; expected a SeamCamera in robot.sensors",
            ));
        }
        Ok(())
    }

    fn build(&self, app: &mut App, _scene: &Scene) -> Result<(), RunError> {
        app.add_plugins(SeamDetectorPlugin {
            settings: Detection {
                min_contrast: self.min_contrast.get(),
                min_depth: self.min_depth.get(),
            },
        });
        Ok(())
    }
}

/// The simulator's seam camera for `scene`, if the robot has one and the world has seams.
pub(crate) fn camera_sim(scene: &Scene) -> Option<SeamCameraSimPlugin> {
    let has_camera = scene
        .robot
        .sensors
        .iter()
        .any(|s| matches!(s, SensorSpec::SeamCamera { .. }));
    (has_camera && !scene.world.seams.is_empty()).then(|| SeamCameraSimPlugin {
        world: SeamWorld {
            shape: spawn::surface_shape(scene),
            seams: spawn::seams(scene),
            bars: scene
                .world
                .obstacles
                .iter()
                .map(|o| match o {
                    ferroclimb_scene::schema::Obstacle::Bar { centre, size, height } => (
                        [centre.0.get(), centre.1.get()],
                        [size.0.get(), size.1.get()],
                        height.get(),
                    ),
                })
                .collect(),
        },
        seed: scene.run.seed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_control::weld::chassis_in_world;

    /// The start pose puts the torch of the starting posture over the seam's point.
    #[test]
    fn the_path_starts_with_the_torch_over_the_seam() {
        let scene = crate::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenes/weld_wall.ron"
        )))
        .unwrap()
        .scene;
        let seam = drawn_seam(&scene, "butt").unwrap();
        let pose = pose_for_torch_at(&scene, &seam, 0.1).unwrap();
        let torch = torch_on_chassis(&scene).unwrap();
        let chassis = chassis_in_world(spawn::surface_shape(&scene), pose, chassis_height(&scene));
        let tip = chassis * nalgebra::Point3::from(torch);
        let (p, _) = seam.drawn_at(0.1);
        assert!((tip.x - p.x).abs() < 1e-9 && (tip.y - p.y).abs() < 1e-9, "{tip} vs {p}");
    }
}
