//! The robot as Foxglove shows it: from a scene and the deployment's messages, the messages of
//! Foxglove's own schemas, JSON-encoded — a frame tree, the robot's and the world's shapes,
//! poses, joint states and a log of what happened.
//!
//! Frames: `world` (z up, against gravity) → `surface` (the scene's surface coordinates, the
//! frame the pose is measured in: a plane's x, y on the steel and z out of it; a hull's
//! unrolled coordinates embedded as [`ferroclimb_model::surface::Shape`] does) → `chassis` →
//! the links of [`RobotFrames`] (legs, wheels, magnets, the arm's links, the torch).
//!
//! Decimated: a 1 kHz state stream would make the 3-D channels most of a log, so transforms,
//! poses and joint states go out once per `period_ns` of the run's clock (50 Hz by default);
//! the wheels' angles are integrated from every state. The full-rate data stays in the log's
//! own channels.

use ferroclimb_ipc::{
    RobotState, Status, Telemetry,
    messages::{mode, telemetry},
};
use ferroclimb_model::surface::Shape as Surface;
use ferroclimb_scene::schema;
use nalgebra::{Isometry3, Rotation3, UnitQuaternion, Vector2, Vector3};
use serde_json::{Value, json};

use crate::robot::{LinkRole, Motion, RobotFrames, Shape};

/// The frame tree: `foxglove.FrameTransforms`.
pub const TF: &str = "/tf";
/// The transforms that do not move (world → surface, magnets, the arm's mount, the torch's tip),
/// with the scene, once a second: `foxglove.FrameTransforms`.
pub const TF_STATIC: &str = "/tf_static";
/// The measured pose in `surface`: `foxglove.PoseInFrame`.
pub const POSE: &str = "/pose";
/// The reference pose in `surface`: `foxglove.PoseInFrame`.
pub const REFERENCE: &str = "/reference";
/// Legs, wheels and arm joints: `foxglove.JointStates`.
pub const JOINTS: &str = "/joints";
/// The world and the robot's shapes, the planned and the travelled path: `foxglove.SceneUpdate`.
pub const SCENE: &str = "/scene";
/// Faults, resets, pauses and the crossing's phases: `foxglove.Log`.
pub const LOG: &str = "/log";
/// The seam camera's frames, in frame `camera`: `foxglove.RawImage` (mono8).
pub const CAMERA: &str = "/camera";
/// The seam camera's intrinsics, beside each frame: `foxglove.CameraCalibration`.
pub const CAMERA_INFO: &str = "/camera_info";

/// Each channel this module fills: topic, schema name, JSON Schema.
pub fn channels() -> Vec<(&'static str, &'static str, Value)> {
    use crate::schemas as s;
    vec![
        (TF, "foxglove.FrameTransforms", s::frame_transforms()),
        (TF_STATIC, "foxglove.FrameTransforms", s::frame_transforms()),
        (POSE, "foxglove.PoseInFrame", s::pose_in_frame()),
        (REFERENCE, "foxglove.PoseInFrame", s::pose_in_frame()),
        (JOINTS, "foxglove.JointStates", s::joint_states()),
        (SCENE, "foxglove.SceneUpdate", s::scene_update()),
        (LOG, "foxglove.Log", s::log()),
        (CAMERA, "foxglove.RawImage", s::raw_image()),
        (CAMERA_INFO, "foxglove.CameraCalibration", s::camera_calibration()),
    ]
}

/// A Foxglove time of a stamp in ns.
pub fn time(stamp_ns: u64) -> Value {
    json!({"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000})
}

fn vector(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn quaternion(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose(p: &Isometry3<f64>) -> Value {
    json!({"position": vector(&p.translation.vector), "orientation": quaternion(&p.rotation)})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn rpy(r: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
}

/// A scene entity with nothing in it yet.
fn entity(stamp_ns: u64, frame: &str, id: &str) -> Value {
    json!({"timestamp": time(stamp_ns), "frame_id": frame, "id": id, "lifetime": {"sec": 0, "nsec": 0},
           "frame_locked": true, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
           "lines": [], "triangles": [], "texts": [], "models": []})
}

fn line(points: &[Vector3<f64>], thickness: f64, c: Value) -> Value {
    let points: Vec<Value> = points.iter().map(vector).collect();
    json!({"type": 0, "pose": pose(&Isometry3::identity()), "thickness": thickness, "scale_invariant": false,
           "points": points, "color": c, "colors": [], "indices": []})
}

/// The rotation from the surface's frame to a z-up world: gravity (in the surface frame) onto −z.
pub fn surface_in_world(gravity: &Vector3<f64>) -> UnitQuaternion<f64> {
    let down = -Vector3::z();
    if gravity.norm() < 1e-12 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(gravity, &down)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
}

/// The chassis's frame in the surface's for a measured pose (x, y, θ) at `height` above the
/// steel: the weld controller's own (`ferroclimb_control::weld::chassis_in_world`).
fn chassis_in_surface(surface: Surface, [x, y, theta]: [f64; 3], height: f64) -> Isometry3<f64> {
    ferroclimb_control::weld::chassis_in_world(surface, ferroclimb_model::Pose::new(x, y, theta), height)
}

/// How often the 3-D channels are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rates {
    /// Transforms, poses and joint states: at most once per this much of the run's clock, ns.
    pub period_ns: u64,
    /// The scene (with the travelled path): once per this much, ns.
    pub scene_period_ns: u64,
    /// Camera frames: at most one per this much of exposure time, ns (a 1 MiB frame is 1.4 MB
    /// of base64 in JSON, so every frame of a 25 Hz camera would be most of a log).
    pub camera_period_ns: u64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            period_ns: 20_000_000,
            scene_period_ns: 1_000_000_000,
            camera_period_ns: 1_000_000_000,
        }
    }
}

/// The seam camera as the view draws it.
#[derive(Clone, Copy, Debug)]
struct CameraIntrinsics {
    width: u32,
    height: u32,
    focal_px: f64,
}

/// One run's view: what it has seen, to make the next messages from.
#[derive(Clone, Debug)]
pub struct View {
    frames: RobotFrames,
    surface: Surface,
    surface_rotation: UnitQuaternion<f64>,
    rates: Rates,
    /// The world's shapes and the planned path, in `surface`.
    world: Vec<Value>,
    wheel_angle: [f64; 6],
    last_state: Option<u64>,
    next_state: u64,
    next_reference: u64,
    next_scene: u64,
    travelled: Vec<Vector3<f64>>,
    modes: Vec<(String, u32, String)>,
    phase: u32,
    flags: u32,
    bad_state_said: bool,
    camera: Option<CameraIntrinsics>,
    next_frame: u64,
    /// The weld's phase code plus one as the telemetry last said (0: no weld).
    weld_phase: u32,
    /// The weld bead: the torch tip's path while the arc burned, one line per stretch.
    bead: Vec<Vec<Vector3<f64>>>,
    /// The arc burned in the last telemetry (a new stretch starts where it strikes again).
    arc: bool,
}

/// Points of a path nearer than this are one, m (the paths are drawn, not measured from).
const PATH_STEP: f64 = 0.02;
/// The travelled path keeps at most this many points (then every other one).
const PATH_POINTS: usize = 1500;
/// A seam is drawn a point per this much of its length, m: its wander is a few mm.
const SEAM_STEP: f64 = 0.005;
/// The bead is drawn a point per this much of the torch's travel, m.
const BEAD_STEP: f64 = 0.002;
/// The bead keeps at most this many points (then every other one of each stretch).
const BEAD_POINTS: usize = 4000;

impl View {
    /// The view of `scene`'s run `run`, its wheels `wheel_width` wide (the physics backend's).
    pub fn of(scene: &schema::Scene, run: &str, wheel_width: f64, rates: Rates) -> Self {
        let frames = RobotFrames::of(scene, wheel_width);
        let surface = ferroclimb_scene::spawn::surface_shape(scene);
        let gravity = ferroclimb_scene::spawn::surface_gravity(scene);
        let planned = planned_path(scene, run, surface);
        let world = world_entities(scene, surface, &planned);
        Self {
            frames,
            surface,
            surface_rotation: surface_in_world(&gravity),
            rates,
            world,
            wheel_angle: [0.0; 6],
            last_state: None,
            next_state: 0,
            next_reference: 0,
            next_scene: 0,
            travelled: Vec::new(),
            modes: Vec::new(),
            phase: 0,
            flags: 0,
            bad_state_said: false,
            camera: scene
                .robot
                .sensors
                .iter()
                .find_map(|s| ferroclimb_scene::spawn::seam_camera(s, scene.run.dt.get()))
                .map(|c| CameraIntrinsics {
                    width: c.optics.width,
                    height: c.optics.height,
                    focal_px: c.optics.focal_px,
                }),
            next_frame: 0,
            weld_phase: 0,
            bead: Vec::new(),
            arc: false,
        }
    }

    /// True if the scene's robot has a seam camera (the log then records its frames).
    pub fn has_camera(&self) -> bool {
        self.camera.is_some()
    }

    /// A camera frame exposed at `stamp_ns` (mono8, `stride` bytes a row): the image and the
    /// camera's calibration, at most once per `rates.camera_period_ns`; nothing for a robot
    /// without a seam camera or a frame of another size than the scene's camera.
    pub fn camera(
        &mut self,
        stamp_ns: u64,
        width: u32,
        height: u32,
        stride: u32,
        pixels: &[u8],
    ) -> Vec<(&'static str, Value)> {
        use base64::Engine;
        let Some(c) = self.camera else { return Vec::new() };
        let whole = (stride as usize).checked_mul(height as usize) == Some(pixels.len()) && stride >= width;
        if stamp_ns < self.next_frame || (width, height) != (c.width, c.height) || !whole {
            return Vec::new();
        }
        self.next_frame = stamp_ns + self.rates.camera_period_ns;
        let t = time(stamp_ns);
        let (f, cx, cy) = (c.focal_px, f64::from(width) / 2.0, f64::from(height) / 2.0);
        let image = json!({"timestamp": t, "frame_id": "camera", "width": width, "height": height,
            "encoding": "mono8", "step": stride,
            "data": base64::engine::general_purpose::STANDARD.encode(pixels)});
        // The renderer's pinhole (`ferroclimb_vision::Optics::project`): no distortion, the
        // principal point at the image's centre.
        let calibration = json!({"timestamp": t, "frame_id": "camera", "width": width, "height": height,
            "distortion_model": "plumb_bob", "D": [0.0, 0.0, 0.0, 0.0, 0.0],
            "K": [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]});
        vec![(CAMERA, image), (CAMERA_INFO, calibration)]
    }

    /// A state: the messages it makes now (none between two periods), as (topic, message).
    pub fn state(&mut self, s: &RobotState) -> Vec<(&'static str, Value)> {
        let finite = s
            .pose
            .iter()
            .chain(&s.lift_leg_extension)
            .chain(&s.joint_q)
            .chain(&s.wheel_speed)
            .all(|v| v.is_finite());
        if !finite {
            // Nothing to draw from; the safety checks act on it, the log says so once.
            if std::mem::replace(&mut self.bad_state_said, true) {
                return Vec::new();
            }
            return vec![(
                LOG,
                log_entry(
                    s.stamp_ns,
                    3,
                    "view",
                    &format!(
                        "state {} holds a value that is not finite: the 3-D view shows the last finite one",
                        s.seq
                    ),
                ),
            )];
        }
        if let Some(last) = self.last_state {
            let dt = s.stamp_ns.saturating_sub(last) as f64 * 1e-9;
            for (a, w) in self.wheel_angle.iter_mut().zip(&s.wheel_speed) {
                *a = (*a + w * dt) % std::f64::consts::TAU;
            }
        }
        self.last_state = Some(s.stamp_ns);
        // Between two periods only the wheels' angles move on: the cheap path of every tick.
        if s.stamp_ns < self.next_state && s.stamp_ns < self.next_scene {
            return Vec::new();
        }
        let chassis = chassis_in_surface(self.surface, s.pose, self.frames.centre_height);
        let at = chassis.translation.vector;
        if self.travelled.last().is_none_or(|p| (p - at).norm() >= PATH_STEP) {
            self.travelled.push(at);
            if self.travelled.len() > PATH_POINTS {
                self.travelled = self.travelled.iter().step_by(2).copied().collect();
            }
        }
        let t = time(s.stamp_ns);
        let transform = |parent: &str, child: &str, p: &Isometry3<f64>| {
            json!({"timestamp": t, "parent_frame_id": parent, "child_frame_id": child,
                   "translation": vector(&p.translation.vector), "rotation": quaternion(&p.rotation)})
        };
        let mut out = Vec::new();
        let all = self
            .frames
            .transforms(&self.wheel_angle, &s.lift_leg_extension, &s.joint_q);
        if s.stamp_ns >= self.next_scene {
            self.next_scene = s.stamp_ns + self.rates.scene_period_ns;
            let mut fixed = vec![transform(
                "world",
                "surface",
                &Isometry3::from_parts(Default::default(), self.surface_rotation),
            )];
            for (j, p) in all.iter().filter(|(j, _)| j.motion == Motion::Fixed) {
                fixed.push(transform(&j.parent, &j.child, p));
            }
            out.push((TF_STATIC, json!({ "transforms": fixed })));
            out.push((SCENE, self.scene(s.stamp_ns)));
        }
        if s.stamp_ns < self.next_state {
            return out;
        }
        self.next_state = s.stamp_ns + self.rates.period_ns;
        let mut transforms = vec![transform("surface", "chassis", &chassis)];
        for (j, p) in all.iter().filter(|(j, _)| j.motion != Motion::Fixed) {
            transforms.push(transform(&j.parent, &j.child, p));
        }
        out.push((TF, json!({ "transforms": transforms })));
        out.push((
            POSE,
            json!({"timestamp": t, "frame_id": "surface", "pose": pose(&chassis)}),
        ));
        let mut joints = Vec::new();
        for j in &self.frames.joints {
            let (position, velocity) = match j.motion {
                Motion::Fixed => continue,
                Motion::Leg(i) => (s.lift_leg_extension[i], None),
                Motion::Wheel(i) => (self.wheel_angle[i], Some(s.wheel_speed[i])),
                Motion::ArmJoint(i) => (s.joint_q[i], Some(s.joint_dq[i]).filter(|v| v.is_finite())),
            };
            let mut joint = json!({"name": j.name, "position": position});
            if let Some(v) = velocity {
                joint["velocity"] = json!(v);
            }
            joints.push(joint);
        }
        out.push((JOINTS, json!({"timestamp": t, "joints": joints})));
        out
    }

    /// A controller's telemetry: the reference pose, a log entry where the crossing's phase,
    /// the operator's pause, d̂'s bound or the weld's phase changed, and the weld's bead (the
    /// tip's path while the arc burns, drawn in the scene).
    pub fn telemetry(&mut self, m: &Telemetry) -> Vec<(&'static str, Value)> {
        let mut out = Vec::new();
        if m.crossing_phase != self.phase {
            // The telemetry's code: the phase's kind in the low byte, its pair in the next; 0
            // without a crossing machine.
            let name = |code: u32| match code {
                0 => "none".to_string(),
                c => ferroclimb_core::trace::phase_name(((c & 0xff) as u8, ((c >> 8) & 0xff) as u8)),
            };
            out.push((
                LOG,
                log_entry(
                    m.stamp_ns,
                    2,
                    "crossing",
                    &format!("crossing: {} → {}", name(self.phase), name(m.crossing_phase)),
                ),
            ));
            self.phase = m.crossing_phase;
        }
        let changed = m.flags ^ self.flags;
        if changed & telemetry::PAUSED != 0 {
            let what = if m.flags & telemetry::PAUSED != 0 {
                "paused by the operator"
            } else {
                "resumed"
            };
            out.push((
                LOG,
                log_entry(
                    m.stamp_ns,
                    2,
                    "controller",
                    &format!("path {what} at t = {:.3} s", m.path_time),
                ),
            ));
        }
        if changed & telemetry::D_HAT_AT_BOUND != 0 && m.flags & telemetry::D_HAT_AT_BOUND != 0 {
            out.push((
                LOG,
                log_entry(
                    m.stamp_ns,
                    3,
                    "controller",
                    &format!("d̂ = {:.4} m is held at a bound of its interval", m.d_hat),
                ),
            ));
        }
        self.flags = m.flags;
        if m.weld_phase != self.weld_phase {
            let name = |code: u32| {
                code.checked_sub(1)
                    .and_then(|c| ferroclimb_control::weld::PHASE_NAMES.get(c as usize))
                    .map_or_else(|| "none".to_string(), |n| (*n).to_string())
            };
            out.push((
                LOG,
                log_entry(
                    m.stamp_ns,
                    2,
                    "weld",
                    &format!(
                        "weld: {} → {} at s = {:.1} mm",
                        name(self.weld_phase),
                        name(m.weld_phase),
                        m.weld_s * 1000.0
                    ),
                ),
            ));
            self.weld_phase = m.weld_phase;
        }
        let arc = m.flags & telemetry::ARC != 0 && m.flags & telemetry::WELD_TORCH != 0;
        if arc && m.torch.iter().all(|v| v.is_finite()) {
            let at = self.surface.point(m.torch[0], m.torch[1], 0.001);
            if !self.arc {
                self.bead.push(Vec::new());
            }
            if let Some(stretch) = self.bead.last_mut()
                && stretch.last().is_none_or(|q| (q - at).norm() >= BEAD_STEP)
            {
                stretch.push(at);
            }
            if self.bead.iter().map(Vec::len).sum::<usize>() > BEAD_POINTS {
                for stretch in &mut self.bead {
                    let mut i = 0;
                    stretch.retain(|_| {
                        i += 1;
                        i % 2 == 1
                    });
                }
            }
        }
        self.arc = arc;
        if m.stamp_ns >= self.next_reference && m.pose_d.iter().all(|v| v.is_finite()) {
            self.next_reference = m.stamp_ns + self.rates.period_ns;
            let p = chassis_in_surface(self.surface, m.pose_d, self.frames.centre_height);
            out.push((
                REFERENCE,
                json!({"timestamp": time(m.stamp_ns), "frame_id": "surface", "pose": pose(&p)}),
            ));
        }
        out
    }

    /// A process's status: a log entry where its mode or fault changed.
    pub fn status(&mut self, s: &Status) -> Option<(&'static str, Value)> {
        let (process, fault) = (s.process.as_str().to_string(), s.fault.as_str().to_string());
        let known = self.modes.iter_mut().find(|(p, _, _)| *p == process);
        let before = known.as_ref().map(|(_, m, f)| (*m, f.clone()));
        if before.as_ref() == Some(&(s.mode, fault.clone())) {
            return None;
        }
        match known {
            Some(k) => *k = (process.clone(), s.mode, fault.clone()),
            None => self.modes.push((process.clone(), s.mode, fault.clone())),
        }
        let entry = if s.mode == mode::SAFE_HOLD {
            log_entry(
                s.stamp_ns,
                4,
                &process,
                &format!("safe state from tick {}: {fault}", s.fault_tick),
            )
        } else if before.is_some_and(|(m, _)| m == mode::SAFE_HOLD) {
            log_entry(s.stamp_ns, 2, &process, "running again after a reset")
        } else {
            log_entry(s.stamp_ns, 2, &process, "running")
        };
        Some((LOG, entry))
    }

    /// The whole 3-D scene at `stamp_ns`: the world, the planned and travelled paths, and the
    /// robot's shapes locked to their frames.
    pub fn scene(&self, stamp_ns: u64) -> Value {
        let mut entities: Vec<Value> = self
            .world
            .iter()
            .map(|e| {
                let mut e = e.clone();
                e["timestamp"] = time(stamp_ns);
                e
            })
            .collect();
        let mut travelled = entity(stamp_ns, "surface", "travelled");
        if self.travelled.len() >= 2 {
            travelled["lines"] = json!([line(&self.travelled, 0.006, color(0.2, 0.5, 1.0, 1.0))]);
        }
        entities.push(travelled);
        let bead: Vec<Value> = self
            .bead
            .iter()
            .filter(|s| s.len() >= 2)
            .map(|s| line(s, 0.005, color(1.0, 0.3, 0.05, 1.0)))
            .collect();
        if !bead.is_empty() {
            let mut e = entity(stamp_ns, "surface", "weld/bead");
            e["lines"] = json!(bead);
            entities.push(e);
        }
        for link in &self.frames.links {
            let Some(v) = link.visual else { continue };
            let mut e = entity(stamp_ns, &link.name, &format!("robot/{}", link.name));
            let c = match link.role {
                LinkRole::Chassis => color(0.55, 0.6, 0.68, 0.8),
                LinkRole::Wheel { .. } => color(0.15, 0.15, 0.15, 1.0),
                _ => color(0.95, 0.55, 0.1, 1.0),
            };
            let at = Isometry3::from_parts(v.xyz.into(), rpy(v.rpy));
            match v.shape {
                Shape::Box(size) => {
                    e["cubes"] = json!([{"pose": pose(&at), "size": vector(&Vector3::from(size)), "color": c}]);
                }
                Shape::Cylinder { radius, length } => {
                    e["cylinders"] = json!([{"pose": pose(&at), "size": vector(&Vector3::new(2.0 * radius, 2.0 * radius, length)),
                        "bottom_scale": 1.0, "top_scale": 1.0, "color": c}]);
                }
            }
            entities.push(e);
        }
        if self.frames.links.iter().any(|l| l.name == "torch") {
            let mut e = entity(stamp_ns, "torch", "robot/torch");
            e["spheres"] = json!([{"pose": pose(&Isometry3::identity()), "size": vector(&Vector3::repeat(0.012)),
                "color": color(1.0, 0.15, 0.1, 1.0)}]);
            entities.push(e);
        }
        json!({"deletions": [], "entities": entities})
    }
}

/// A `foxglove.Log` entry.
pub fn log_entry(stamp_ns: u64, level: u8, name: &str, message: &str) -> Value {
    json!({"timestamp": time(stamp_ns), "level": level, "message": message, "name": name, "file": "", "line": 0})
}

/// The run's planned path in `surface`: its platform controller's reference over the run.
fn planned_path(scene: &schema::Scene, run: &str, surface: Surface) -> Vec<Vector3<f64>> {
    let name = run.split('@').next().unwrap_or(run);
    let Some(spec) = scene
        .controllers
        .iter()
        .filter_map(|c| c.get::<schema::PlatformController>())
        .find(|c| c.name == name)
    else {
        return Vec::new();
    };
    if matches!(spec.reference, schema::Reference::Seam) {
        return Vec::new();
    }
    let path = ferroclimb_scene::spawn::reference(&spec.reference);
    let duration = scene.run.duration.get();
    let n = 2000;
    let mut points: Vec<Vector3<f64>> = Vec::new();
    for i in 0..=n {
        let p = path.at(duration * i as f64 / n as f64).pose;
        let at = surface.point(p.x, p.y, 0.002);
        if points.last().is_none_or(|q| (q - at).norm() >= PATH_STEP) {
            points.push(at);
        }
    }
    points
}

/// The surface, obstacles, seams and planned path, as entities in `surface`.
fn world_entities(scene: &schema::Scene, surface: Surface, planned: &[Vector3<f64>]) -> Vec<Value> {
    let mut out = Vec::new();
    // How far the world reaches on the surface, to size the steel.
    let mut lo = Vector2::new(-0.5, -0.5);
    let mut hi = Vector2::new(0.5, 0.5);
    let mut cover = |x: f64, y: f64| {
        lo = lo.inf(&Vector2::new(x, y));
        hi = hi.sup(&Vector2::new(x, y));
    };
    for p in planned {
        let (x, y, _) = surface.unroll(p);
        cover(x, y);
    }
    for s in &scene.world.seams {
        for (x, y) in &s.points {
            cover(x.get(), y.get());
        }
    }
    for schema::Obstacle::Bar { centre, .. } in &scene.world.obstacles {
        cover(centre.0.get(), centre.1.get());
    }
    let margin = 0.5;
    let (lo, hi) = (lo - Vector2::repeat(margin), hi + Vector2::repeat(margin));
    let steel = color(0.42, 0.44, 0.47, 1.0);
    let mut e = entity(0, "surface", "world/steel");
    match surface {
        Surface::Plane => {
            let centre = Vector3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, -0.005);
            e["cubes"] = json!([{"pose": pose(&Isometry3::translation(centre.x, centre.y, centre.z)),
                "size": vector(&Vector3::new(hi.x - lo.x, hi.y - lo.y, 0.01)), "color": steel}]);
        }
        Surface::Cylinder { radius } => {
            // The hull's axis is the surface frame's y through (0, ·, −R); a cylinder's is its z.
            let at = Isometry3::from_parts(
                Vector3::new(0.0, (lo.y + hi.y) / 2.0, -radius).into(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            );
            e["cylinders"] = json!([{"pose": pose(&at), "size": vector(&Vector3::new(2.0 * radius, 2.0 * radius, hi.y - lo.y)),
                "bottom_scale": 1.0, "top_scale": 1.0, "color": steel}]);
        }
    }
    out.push(e);
    for (i, schema::Obstacle::Bar { centre, size, height }) in scene.world.obstacles.iter().enumerate() {
        let (x, y, h) = (centre.0.get(), centre.1.get(), height.get());
        let frame = surface.frame(x, y);
        let at = Isometry3::from_parts(
            surface.point(x, y, h / 2.0).into(),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(frame)),
        );
        let mut e = entity(0, "surface", &format!("world/obstacle{i}"));
        e["cubes"] = json!([{"pose": pose(&at), "size": vector(&Vector3::new(size.0.get(), size.1.get(), h)),
            "color": color(0.6, 0.35, 0.2, 1.0)}]);
        out.push(e);
    }
    for spec in &scene.world.seams {
        let Some(seam) = ferroclimb_scene::spawn::seam(spec, true) else {
            continue;
        };
        let n = ((seam.length() / SEAM_STEP).ceil() as usize).clamp(2, 4000);
        let points: Vec<Vector3<f64>> = (0..=n)
            .map(|i| {
                let (p, _) = seam.joint_at(seam.length() * i as f64 / n as f64);
                surface.point(p.x, p.y, 0.0005)
            })
            .collect();
        let mut e = entity(0, "surface", &format!("world/seam/{}", spec.name));
        e["lines"] = json!([line(&points, 0.004, color(1.0, 0.85, 0.1, 1.0))]);
        out.push(e);
    }
    if planned.len() >= 2 {
        let mut e = entity(0, "surface", "world/planned");
        e["lines"] = json!([line(planned, 0.004, color(0.2, 0.85, 0.3, 0.8))]);
        out.push(e);
    }
    out
}
