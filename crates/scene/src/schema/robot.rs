//! The robot: body, wheel pairs, magnets, lift legs, the arm and its sensors.

use serde::{Deserialize, Serialize};

use crate::values::{NonNegative, Positive, Real};

use super::*;

/// The robot: body, wheel pairs, lift legs, arm and sensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// The chassis.
    pub body: Body,
    /// Initial pose of the controlled point.
    pub initial_pose: PoseSpec,
    /// Exactly three pairs: Front, Middle and Rear.
    pub wheel_pairs: Vec<Part<WheelPairSpec>>,
    /// Exactly three legs, one per pair.
    pub lift_legs: Vec<Part<LiftLegSpec>>,
    /// The 5-DOF welding arm.
    pub arm: Arm,
    /// Sensors; a `Pose` sensor is required by the platform controller.
    pub sensors: Vec<SensorSpec>,
}

/// The chassis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Mass, kg.
    pub mass: Positive,
    /// Length, width, height, m.
    pub size: (Positive, Positive, Positive),
    /// d, true centroid offset ahead of the geometric centre, m (only backends read it).
    pub centroid_offset: Real,
    /// Payload, N.
    #[serde(default = "zero")]
    pub payload: NonNegative,
    /// Clearance under the chassis with the legs down, m (physics backends; obstacles taller
    /// than it must be crossed by lifting).
    #[serde(default = "default_belly")]
    pub belly: Positive,
}

/// A planar pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Pose")]
pub struct PoseSpec {
    /// x, m.
    pub x: Real,
    /// y, m.
    pub y: Real,
    /// θ, rad.
    pub theta: Real,
}

/// Names of the wheel pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename = "Pair")]
pub enum PairName {
    /// Leading pair.
    Front,
    /// Middle pair.
    Middle,
    /// Trailing pair.
    Rear,
}

/// Two wheels on one axle, each with a magnet under its motor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "WheelPair")]
pub struct WheelPairSpec {
    /// Which pair.
    pub pair: PairName,
    /// Axle position along the forward axis from the geometric centre, m.
    pub axle_x: Real,
    /// Distance between the left and right wheels (2b), m.
    pub track: Positive,
    /// Wheel radius r, m.
    pub radius: Positive,
    /// True if both wheels have servo drives; false for passive casters.
    pub driven: bool,
    /// The magnets of this pair.
    pub magnet: MagnetSpec,
}

/// A permanent magnet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Magnet")]
pub struct MagnetSpec {
    /// Pull force against air gap.
    pub pull: PullSpec,
    /// Air gap with the leg retracted, m.
    pub rest_gap: NonNegative,
    /// Switched off while its pair is commanded up (an electro-permanent magnet). A permanent
    /// magnet must be out-pulled by its leg, whose reaction pitches the chassis.
    #[serde(default)]
    pub switchable: bool,
}

/// Pull force of a magnet against its air gap.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Pull")]
pub enum PullSpec {
    /// F(g) = f0 / (1 + g/g0)², N.
    InverseSquare {
        /// Pull at zero gap, N.
        f0: Positive,
        /// Gap at which the pull falls to a quarter, m.
        g0: Positive,
    },
    /// Measured (gap m, force N) points, gaps strictly increasing.
    Table(Vec<(NonNegative, NonNegative)>),
}

/// An electric lift leg.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "LiftLeg")]
pub struct LiftLegSpec {
    /// The pair it lifts.
    pub pair: PairName,
    /// Stroke, m.
    pub stroke: Positive,
    /// Extension speed, m/s.
    pub speed: Positive,
}

/// The 5-DOF arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// Where the arm's base stands on the chassis; the top face's centre if absent.
    #[serde(default)]
    pub mount: Option<ArmMountSpec>,
    /// Joints from the base: Rotary, Pitch, Pitch, Pitch, Rotary.
    pub joints: Vec<ArmJointSpec>,
}

/// The arm's base on the chassis: its position in the chassis frame (origin at the geometric
/// centre, x forward, z out of the steel) and its turn about the chassis's z, the direction
/// joint 1's zero faces (π: backward, for a torch that trails the robot).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "ArmMount")]
pub struct ArmMountSpec {
    /// Position (x, y, z) in the chassis frame, m.
    pub position: (Real, Real, Real),
    /// Turn about the chassis's z, rad.
    #[serde(default = "zero_real")]
    pub yaw: Real,
}

/// Kind of arm joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "JointKind")]
pub enum JointKindName {
    /// Rotation about its own axis.
    Rotary,
    /// Pitch in the arm plane.
    Pitch,
}

/// One arm joint and the link after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "ArmJoint")]
pub struct ArmJointSpec {
    /// Rotary or pitch.
    pub kind: JointKindName,
    /// (lower, upper) limits, rad.
    pub limits: (Real, Real),
    /// Initial position, rad.
    #[serde(default = "zero_real")]
    pub initial: Real,
    /// Link length, m.
    pub link_length: NonNegative,
    /// Link mass, kg.
    pub link_mass: NonNegative,
}

/// A sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Sensor")]
pub enum SensorSpec {
    /// Localisation of the controlled point (x, y, θ).
    Pose {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Noise standard deviation (m and rad).
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
    /// Wheel encoders.
    Encoders {
        /// Rate, Hz.
        rate_hz: Positive,
    },
    /// IMU.
    Imu {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Noise standard deviation.
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
    /// Forward lidar distance.
    Lidar {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Maximum range, m.
        range: Positive,
        /// Noise standard deviation, m.
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
    /// The laser-line seam camera on the torch: a laser sheet across the seam `lead` ahead of
    /// the tip, seen by a camera `baseline` beside it (docs/welding.md).
    SeamCamera {
        /// Frames per second.
        rate_hz: Positive,
        /// Exposure to delivery, ms (a whole number of control ticks).
        #[serde(default = "default_camera_latency")]
        latency_ms: NonNegative,
        /// Pixels per row.
        #[serde(default = "default_camera_pixels")]
        width: u32,
        /// Rows.
        #[serde(default = "default_camera_pixels")]
        height: u32,
        /// Focal length, px.
        #[serde(default = "default_camera_focal")]
        focal_px: Positive,
        /// Laser to camera, m.
        #[serde(default = "default_camera_baseline")]
        baseline: Positive,
        /// The middle of the measuring range along the laser's ray, m.
        #[serde(default = "default_camera_range")]
        range: Positive,
        /// Where the sheet meets the plate ahead of the tip, m.
        #[serde(default = "default_camera_lead")]
        lead: Positive,
        /// The laser's height up the torch axis from the tip, m.
        #[serde(default = "default_camera_rise")]
        rise: Positive,
        /// The stripe's blur, px (Gaussian σ across it).
        #[serde(default = "default_camera_blur")]
        blur_px: Positive,
        /// Pixel noise, grey levels (σ).
        #[serde(default = "default_camera_noise")]
        noise_std: NonNegative,
        /// Laser speckle: σ of the stripe's centre row, px (0: none).
        #[serde(default = "zero")]
        speckle_px: NonNegative,
        /// Spatter: the mean number of saturated spots a frame shows (0: none).
        #[serde(default = "zero")]
        spatter: NonNegative,
    },
}

fn zero() -> NonNegative {
    NonNegative::new(0.0).expect("0 is non-negative")
}

fn default_belly() -> Positive {
    Positive::new(0.13).expect("positive")
}

fn default_camera_latency() -> NonNegative {
    NonNegative::new(20.0).expect("non-negative")
}

fn default_camera_pixels() -> u32 {
    1024
}

fn default_camera_focal() -> Positive {
    Positive::new(2400.0).expect("positive")
}

fn default_camera_baseline() -> Positive {
    Positive::new(0.06).expect("positive")
}

fn default_camera_range() -> Positive {
    Positive::new(0.10).expect("positive")
}

fn default_camera_lead() -> Positive {
    Positive::new(0.03).expect("positive")
}

fn default_camera_rise() -> Positive {
    Positive::new(0.097).expect("positive")
}

fn default_camera_blur() -> Positive {
    Positive::new(1.5).expect("positive")
}

fn default_camera_noise() -> NonNegative {
    NonNegative::new(4.0).expect("non-negative")
}
