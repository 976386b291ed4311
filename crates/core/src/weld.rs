//! Components of the welding job: the seam camera and its frames, the detector's measurement,
//! the arc, and the weld controller's state and outputs. The world's true seams and the
//! torch's true pose are here too, for the simulator's camera and the record only: no
//! controller reads them.

use bevy_ecs::prelude::*;
use ferroclimb_control::weld::{
    ChassisTilt, JointIntegral, JointPrefilter, LiveHeight, RideHeight, SeamMap, WeldMachine, WeldPhase,
    lane::LaneKeeper,
};
use ferroclimb_model::{arm5::Joints5, seam::Seam, surface::Shape};
use ferroclimb_vision::{DetectError, Exposure, Optics, SeamReading};
use nalgebra::Isometry3;

/// The laser-line seam camera on the torch (a sensor entity's component).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct SeamCamera {
    /// Image and triangulation geometry.
    pub optics: Optics,
    /// Stripe and noise.
    pub exposure: Exposure,
    /// Where the laser's sheet meets the plate ahead of the tip, along the torch's x, m (at
    /// the nominal standoff with the torch square to the plate).
    pub lead: f64,
    /// How far up the torch axis from the tip the laser sits, m.
    pub rise: f64,
    /// Control ticks between frames.
    pub divider: u32,
    /// Control ticks from exposure to delivery.
    pub latency: u32,
}

/// The newest frame the camera delivered (mono8, `optics.width × optics.height`).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct CameraImage {
    /// Frame number, from 1; 0 before the first frame.
    pub seq: u64,
    /// The control tick it was exposed at.
    pub exposed: u64,
    /// Delivered in this tick.
    pub fresh: bool,
    /// The pixels.
    pub pixels: Vec<u8>,
}

/// What a seam detector made of the newest frame: present in the tick the frame arrived.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct SeamMeasurement(pub Option<SeamDetection>);

/// One frame's detection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamDetection {
    /// The frame's number.
    pub seq: u64,
    /// The control tick the frame was exposed at.
    pub exposed: u64,
    /// The seam in the sensor frame, or why none was found.
    pub reading: Result<SeamReading, DetectError>,
}

/// The arc's set-point (on the robot's root entity): an actuator like the wheels, put out by
/// the safe state.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ArcCommand {
    /// Arc on.
    pub on: bool,
}

/// The world's seams as they really are (fit-up wander included) on the steel's shape, and
/// the bars standing on it: the simulated camera's scene and the record's truth.
#[derive(Resource, Clone, Debug)]
pub struct SeamWorld {
    /// The steel's shape.
    pub shape: Shape,
    /// Each seam with its name.
    pub seams: Vec<(String, Seam)>,
    /// Boxes on a plane: centre (x, y), size (x, y) and height, m.
    pub bars: Vec<([f64; 2], [f64; 2], f64)>,
}

/// The torch tip's true pose in the world (its z the torch axis), from a backend that
/// simulates the arm. For the simulated camera and the record only.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct TorchTruth(pub Option<Isometry3<f64>>);

/// The chassis's true pose in the world (its geometric centre; x forward, z out of the steel),
/// from a simulating backend. For the record only: the weld's estimated stance against it.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct ChassisTruth(pub Option<Isometry3<f64>>);

/// A weld controller: the seam it welds (as drawn: no wander), the arm's placement and the
/// weld's settings.
#[derive(Component, Clone, Debug)]
pub struct WeldController {
    /// Its name in the scene.
    pub name: String,
    /// The seam's name in the world.
    pub seam_name: String,
    /// The seam as drawn (the controller never knows the fit-up).
    pub drawn: Seam,
    /// The steel's shape.
    pub shape: Shape,
    /// The chassis's geometric centre above the steel, m (the pose has no height).
    pub chassis_height: f64,
    /// Tip to plate along the normal, m.
    pub standoff: f64,
    /// Lean along the travel from the plate's normal, rad (positive: push).
    pub travel_angle: f64,
    /// IK tolerance (task-space residual accepted), m.
    pub reach_tolerance: f64,
    /// Hold the arm in its starting posture (the platform-only baseline).
    pub hold_arm: bool,
    /// The joint prefilter's natural frequency, rad/s.
    pub prefilter: f64,
    /// The low-pass time constant of the targets' rate the prefilter feeds forward, s; 0:
    /// none.
    pub rate_feedforward: f64,
    /// The same for the part of the rate that moves the tip across the seam, s.
    pub lateral_feedforward: f64,
    /// Its bounds on each joint reference's speed (rad/s) and acceleration (rad/s²).
    pub joint_limits: (f64, f64),
    /// How deep an obstacle across the seam is along it, m (the crossing's): where the seam
    /// resumes when the lifted camera cannot see past it.
    pub obstacle_depth: f64,
    /// The arm's starting posture: the torch's home, from which its reach across the seam is
    /// measured.
    pub home: Joints5,
}

/// The weld controller's state: the sequence, the seam map, the joint prefilter and the
/// recent measured poses the camera's readings are placed with.
#[derive(Component, Clone, Debug)]
pub struct WeldState {
    /// The weld sequence.
    pub machine: WeldMachine,
    /// What the camera found.
    pub map: SeamMap,
    /// The plate's height from the newest readings, for the standoff.
    pub live: LiveHeight,
    /// Smooth joint references.
    pub prefilter: Option<JointPrefilter>,
    /// The chassis's tilt against the steel, from the IMU.
    pub tilt: ChassisTilt,
    /// The last ticks' poses, joints and stances, newest last, fixed room.
    pub history: std::collections::VecDeque<WeldHistory>,
    /// How much lower than its legs say the chassis stands, from the camera.
    pub ride: RideHeight,
    /// The last joint targets solved.
    pub target: Option<Joints5>,
    /// The measured pose, the chassis's roll, pitch and sink and the weld's s the last tick's
    /// torch goal was made from (the targets' rate that the prefilter feeds forward is taken
    /// against them).
    pub previous_goal: Option<(ferroclimb_model::Pose, [f64; 3], f64)>,
    /// The integral parts of joints 1, 4 and 5's position loops.
    pub integral: JointIntegral,
    /// Moves the platform's path over when the arm reaches too far across (none: the path
    /// stays on the drawn line).
    pub lane: Option<LaneKeeper>,
    /// An obstacle across the seam the camera saw (its laser found no stripe there): where it
    /// starts along the seam and, once seen past, where the seam resumes, m.
    pub obstacle: Option<(f64, Option<f64>)>,
    /// The tick from which the torch has been down on the seam (welding or running in): a frame
    /// exposed before it (lifted, lowering) says nothing of obstacles.
    pub down_since: u64,
    /// Readings the map refused in a row (`SeamMap::agrees`).
    pub refused: u32,
    /// Readings the map refused in all.
    pub refused_total: u32,
}

/// One tick the camera's readings are placed with: (tick, pose x, y, θ, joints, the chassis's
/// roll, pitch and sink, the camera's part of that sink).
pub type WeldHistory = (u64, [f64; 3], Joints5, [f64; 3], f64);

/// What the weld controller did this tick, for the record.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct WeldTelemetry(pub Option<WeldTelemetrySample>);

/// One tick of the weld controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldTelemetrySample {
    /// The phase after the step.
    pub phase: WeldPhase,
    /// Where along the seam the torch should be, m.
    pub s: f64,
    /// Arc on.
    pub arc: bool,
    /// The controller's estimate of the torch's (lateral, standoff) errors, m.
    pub estimate: Option<(f64, f64)>,
    /// The latest detection placed on the surface: (s, lateral), m.
    pub detected: Option<(f64, f64)>,
    /// The torch tip as the controller sees it (measured pose and joints through the
    /// kinematics): surface coordinates (x, y) and height above the plate, m.
    pub tip: [f64; 3],
    /// The platform's path moved over so far (`lane_change`): the moves made, and their
    /// summed shift (m, left positive) and turn (rad).
    pub lane: (u32, f64, f64),
    /// Camera readings the seam map refused so far (far from the seam seen).
    pub refused: u32,
    /// The chassis's stance against the steel as the weld places the torch with it: roll and
    /// pitch (rad, the IMU's), the sink its legs' lifts give and the rest of its sink that the
    /// camera sees (m, positive lower).
    pub stance: [f64; 4],
}

/// Where the torch tip really is against the seam nearest it, each tick (the simulated
/// camera's plugin writes it; the record reads it).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct WeldTruth(pub Option<WeldTruthSample>);

/// Where the real joint lies in the frame the seam camera delivered this tick, in the
/// detector's own terms: written by the simulated camera beside the frame, read by the record
/// only, so the detector's error is its own and not the pose estimate's that places a reading
/// on the surface.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTruth(pub Option<FrameTruthSample>);

/// The joint in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTruthSample {
    /// The frame's number (`CameraImage::seq`).
    pub seq: u64,
    /// The joint's centre across the laser sheet (`SeamReading::lateral`), m.
    pub lateral: f64,
    /// The plate's range along the laser's rays there (`SeamReading::range`), m.
    pub range: f64,
}

/// The torch against the real joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldTruthSample {
    /// The tip in surface coordinates (x, y) and its height above the plate, m.
    pub tip: [f64; 3],
    /// The nearest joint point's arc length along the drawn line, m; beyond an end, on along
    /// its tangent (negative before the start).
    pub s: f64,
    /// The tip's distance to the left of the joint, m.
    pub lateral: f64,
    /// The real joint's offset from the drawn line at `s` (the fit-up's wander), m.
    pub wander: f64,
    /// The torch axis's lean along the joint (travel, push positive) and across it to its left
    /// (work), from the plate's inward normal, rad.
    pub angles: [f64; 2],
    /// The chassis's stance against the steel under its centre (`Shape::stance`): roll and
    /// pitch (rad) and the centre's height above the steel (m); NaN where the backend does
    /// not tell the chassis's pose.
    pub chassis: [f64; 3],
}
