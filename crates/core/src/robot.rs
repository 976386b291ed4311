//! Components of the robot's parts: body, wheels, lift legs, magnets, arm joints, sensors.
//!
//! Units are SI unless a name says otherwise. Commanded and measured values are separate
//! components so a backend writes only measurements and a controller only commands.

use bevy_ecs::prelude::*;
use ferroclimb_model::{DiffDrive, Pose, magnet::PullCurve};

/// One of the three wheel pairs, each carried by its own lift leg.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum WheelPair {
    /// Leading pair.
    Front,
    /// Middle pair, the turning axle.
    Middle,
    /// Trailing pair.
    Rear,
}

impl WheelPair {
    /// All pairs, front to rear: the crossing order of Fig. 2.
    pub const ALL: [WheelPair; 3] = [WheelPair::Front, WheelPair::Middle, WheelPair::Rear];

    /// Its index in per-pair arrays: front 0, middle 1, rear 2.
    pub fn slot(self) -> usize {
        match self {
            WheelPair::Front => 0,
            WheelPair::Middle => 1,
            WheelPair::Rear => 2,
        }
    }

    /// The index of its wheel (or magnet) on `side` in per-wheel arrays: front-left,
    /// front-right, middle-left, middle-right, rear-left, rear-right.
    pub fn wheel_slot(self, side: Side) -> usize {
        2 * self.slot() + usize::from(side == Side::Right)
    }
}

/// Left or right, looking along the platform's forward axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// Left side (+y in the body frame).
    Left,
    /// Right side (−y in the body frame).
    Right,
}

/// Marks the robot's root entity.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct Robot;

/// The chassis.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Mass in kg.
    pub mass: f64,
    /// Length × width × height of the chassis box in m.
    pub size: [f64; 3],
    /// d, true distance of the centroid ahead of the geometric centre, m. Only backends read
    /// it; controllers estimate it.
    pub centroid_offset: f64,
    /// Payload carried, N.
    pub payload: f64,
    /// Clearance under the chassis with the legs down, m.
    pub belly: f64,
}

/// The differential-drive geometry the wheels give the platform (r and b).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct DriveGeometry(pub DiffDrive);

/// Initial pose of the controlled point, (x, y, θ).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct InitialPose(pub Pose);

/// A wheel of a pair.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Wheel {
    /// Which pair it belongs to.
    pub pair: WheelPair,
    /// Which side.
    pub side: Side,
    /// Radius in m.
    pub radius: f64,
    /// Position of the axle along the body's forward axis, m (0 at the geometric centre).
    pub axle_x: f64,
    /// Lateral position, m (+ left).
    pub lateral_y: f64,
    /// True for a wheel with its own servo drive; false for a passive caster.
    pub driven: bool,
}

/// Commanded wheel angular speed, rad/s.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct WheelSpeedCommand(pub f64);

/// Measured wheel angular speed (encoder), rad/s.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct WheelSpeed(pub f64);

/// An electric lift leg that raises one wheel pair.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct LiftLeg {
    /// The pair it lifts.
    pub pair: WheelPair,
    /// Stroke in m.
    pub stroke: f64,
    /// Maximum extension speed in m/s.
    pub speed: f64,
}

/// Commanded lift-leg extension, m (0 = wheels on the wall).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct LiftLegTarget(pub f64);

/// Measured lift-leg extension, m.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct LiftLegExtension(pub f64);

/// A permanent magnet under a wheel's motor; its pull depends on the air gap.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct Magnet {
    /// The pair it belongs to (it moves with that pair's lift leg).
    pub pair: WheelPair,
    /// Which side.
    pub side: Side,
    /// Pull force as a function of the air gap.
    pub pull: PullCurve,
    /// Air gap with the leg retracted and the wheels on the wall, m.
    pub rest_gap: f64,
    /// Electro-permanent: it pulls only while its [`MagnetCommand`] is engaged. A permanent
    /// magnet always pulls.
    pub switchable: bool,
}

/// Measured magnet air gap, m.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct MagnetGap(pub f64);

/// Command to a switchable (electro-permanent) magnet: engaged, or released so its pair can
/// lift off the steel. A permanent magnet ignores it. Engaged unless a controller releases it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct MagnetCommand {
    /// Pulling.
    pub engaged: bool,
}

impl Default for MagnetCommand {
    fn default() -> Self {
        Self { engaged: true }
    }
}

/// Kind of an arm joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint's own axis (joints 1 and 5).
    Rotary,
    /// Pitch in the arm's plane (joints 2–4).
    Pitch,
}

/// One joint of the 5-DOF arm (rotary, pitch, pitch, pitch, rotary).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ArmJoint {
    /// Joint number, 1 to 5 from the base.
    pub index: u8,
    /// Rotary or pitch.
    pub kind: JointKind,
    /// Lower and upper position limits, rad.
    pub limits: [f64; 2],
    /// Length of the link after this joint, m.
    pub link_length: f64,
    /// Mass of the link after this joint, kg.
    pub link_mass: f64,
}

/// Measured joint position q (rad) and velocity q̇ (rad/s).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct JointState {
    /// q.
    pub q: f64,
    /// q̇.
    pub dq: f64,
}

/// Command to an arm joint.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub enum ArmJointCommand {
    /// Apply torque τ, N·m.
    Torque(f64),
    /// Hold position q (brake or position loop of the drive), rad.
    Hold(f64),
    /// The drive's position loop following q, rad, as it moves at dq, rad/s: the velocity
    /// feed-forward of a servo drive's cyclic position mode, so a moving target is followed
    /// without the lag of a loop that damps toward standstill.
    Track {
        /// Position, rad.
        q: f64,
        /// Its rate, rad/s.
        dq: f64,
    },
}

impl Default for ArmJointCommand {
    fn default() -> Self {
        Self::Torque(0.0)
    }
}

/// What a sensor measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorKind {
    /// Pose (x, y, θ) of the controlled point from localisation.
    Pose,
    /// Wheel encoders.
    Encoders,
    /// Inertial measurement unit.
    Imu,
    /// Forward lidar distance.
    Lidar,
    /// The laser-line seam camera on the torch.
    SeamCamera,
}

/// A sensor with its rate and noise.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    /// What it measures.
    pub kind: SensorKind,
    /// Sample rate in Hz.
    pub rate_hz: f64,
    /// Standard deviation of zero-mean Gaussian noise, in the measured quantity's units.
    pub noise_std: f64,
    /// Ticks between samples (1/(rate·dt), a whole number): the reading is held in between.
    pub divider: u32,
}

/// The latest pose measurement (x, y, θ) of the controlled point.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct PoseMeasurement(pub Pose);

impl Default for PoseMeasurement {
    fn default() -> Self {
        Self(Pose::zeros())
    }
}

/// The forward lidar's latest range to an obstacle, m (`None`: nothing within range).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct LidarRange(pub Option<f64>);

/// The forward lidar's maximum range, m.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct LidarMaxRange(pub f64);

/// A wheel's contact with the steel over the last tick, from a physics backend's contact
/// solver: the truth of a simulation, for the record; no controller reads it.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct WheelContact {
    /// Normal force, N (0 off the steel; NaN not measured).
    pub load: f64,
    /// The share of its friction it used, |F_t| / (μ·F_n): 1 is sliding (NaN off the steel or
    /// not measured).
    pub grip: f64,
}

/// What a backend writes of each wheel every tick: its speed and, where it measures it, its
/// contact with the steel.
pub type WheelReadings<'w, 's> = Query<
    'w,
    's,
    (
        &'static Wheel,
        &'static mut WheelSpeed,
        Option<&'static mut WheelContact>,
    ),
>;

impl WheelContact {
    /// Not measured.
    pub const UNKNOWN: Self = Self {
        load: f64::NAN,
        grip: f64::NAN,
    };
}

/// A magnet's pull at its measured gap, N (physics backends; 0 while switched off).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct MagnetPull(pub f64);

/// The IMU's latest reading in the body frame: angular rate (rad/s) and specific force (m/s²;
/// at rest it is −g).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuMeasurement {
    /// Angular rate about x, y, z.
    pub gyro: [f64; 3],
    /// Specific force along x, y, z.
    pub accel: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_wheel_and_pair_has_its_own_slot() {
        let mut seen = [false; 6];
        for pair in WheelPair::ALL {
            for side in [Side::Left, Side::Right] {
                seen[pair.wheel_slot(side)] = true;
            }
        }
        assert!(seen.iter().all(|s| *s));
        assert_eq!(WheelPair::ALL.map(WheelPair::slot), [0, 1, 2]);
    }
}
