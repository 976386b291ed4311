//! The rapier3d backend: the robot as rigid bodies on a steel surface.
//!
//! Owns the physics world (private: controllers only see measurements). Reads wheel speed and
//! lift-leg commands; writes pose (with the sensor's seeded noise, at its rate), encoders, leg
//! extensions, magnet gaps and pulls, and the lidar range — the same components as the model
//! backend, so a scene swaps one for the other in its `backend` line. Must not touch commands or
//! controller state.

pub mod arm;
pub mod physics;

use arm::JointDrive;
use ferroclimb_core::{
    ControlClock, Tick, TickSet,
    ecs::*,
    robot::{
        ArmJoint, ArmJointCommand, ImuMeasurement, JointState, LidarMaxRange, LidarRange, LiftLeg, LiftLegExtension,
        LiftLegTarget, Magnet, MagnetCommand, MagnetGap, MagnetPull, PoseMeasurement, Sensor, SensorKind, Wheel,
        WheelSpeed, WheelSpeedCommand,
    },
};
use ferroclimb_model::{Pose, noise::NoiseSource};
use physics::{Physics, PhysicsSettings, RobotSpec, WorldSpec};

/// Simulates the robot with rapier3d.
#[derive(Clone, Debug)]
pub struct RapierBackendPlugin {
    /// The surface, gravity in its frame, friction and obstacles.
    pub world: WorldSpec,
    /// The robot as rigid bodies.
    pub robot: RobotSpec,
    /// Solver and actuators.
    pub settings: PhysicsSettings,
    /// Seed of the measurement noise.
    pub seed: u64,
    /// Control period, s.
    pub dt: f64,
}

/// The physics world and the pose sensor's noise.
#[derive(Resource)]
struct RapierWorld {
    physics: Physics,
    noise: NoiseSource,
    pose_noise_std: f64,
    pose_divider: u64,
    /// The lidar's sample divider and noise.
    lidar: Option<(u64, f64)>,
    /// The IMU's sample divider and noise, and the body velocity at the last sample.
    imu: Option<(u64, f64, Option<[f64; 3]>)>,
}

#[derive(Resource, Clone)]
struct Setup(RapierBackendPlugin);

impl Plugin for RapierBackendPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Setup(self.clone()))
            .add_systems(bevy_app::Startup, init_world)
            .add_systems(
                Tick,
                (
                    (measure, measure_arm).chain().in_set(TickSet::Sense),
                    step_world.in_set(TickSet::World),
                ),
            );
    }
}

fn init_world(mut commands: Commands, setup: Res<Setup>, sensors: Query<&Sensor>) {
    let s = &setup.0;
    let pose = sensors.iter().find(|x| x.kind == SensorKind::Pose);
    let lidar = sensors
        .iter()
        .find(|x| x.kind == SensorKind::Lidar)
        .map(|l| (u64::from(l.divider.max(1)), l.noise_std));
    let imu = sensors
        .iter()
        .find(|x| x.kind == SensorKind::Imu)
        .map(|i| (u64::from(i.divider.max(1)), i.noise_std, None));
    commands.insert_resource(RapierWorld {
        physics: Physics::new(&s.world, &s.robot, s.settings, s.dt),
        noise: NoiseSource::new(s.seed, 1),
        pose_noise_std: pose.map_or(0.0, |p| p.noise_std),
        pose_divider: pose.map_or(1, |p| u64::from(p.divider.max(1))),
        lidar,
        imu,
    });
}

type Measured<'w, 's> = (
    Query<'w, 's, &'static mut ImuMeasurement>,
    Query<'w, 's, &'static mut PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static mut WheelSpeed)>,
    Query<'w, 's, (&'static LiftLeg, &'static mut LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static mut MagnetGap, Option<&'static mut MagnetPull>)>,
    Query<'w, 's, (&'static mut LidarRange, Option<&'static LidarMaxRange>)>,
);

/// Sense: what the physics shows at the start of tick k.
fn measure(
    world: Option<ResMut<RapierWorld>>,
    clock: Res<ControlClock>,
    (mut imus, mut poses, mut wheels, mut legs, mut magnets, mut lidars): Measured,
) {
    let Some(mut world) = world else { return };
    let w = &mut *world;
    if clock.tick.is_multiple_of(w.pose_divider) {
        let truth = w.physics.pose();
        let std = w.pose_noise_std;
        let noise = Pose::new(w.noise.gaussian(std), w.noise.gaussian(std), w.noise.gaussian(std));
        for mut p in &mut poses {
            p.0 = truth + noise;
        }
    }
    let speeds = w.physics.wheel_speeds();
    for (wheel, mut speed) in &mut wheels {
        speed.0 = speeds[wheel.pair.wheel_slot(wheel.side)];
    }
    let ext = w.physics.leg_extensions();
    for (leg, mut e) in &mut legs {
        e.0 = ext[leg.pair.slot()];
    }
    let r = w.physics.readings();
    for (magnet, mut gap, pull) in &mut magnets {
        let i = magnet.pair.wheel_slot(magnet.side);
        gap.0 = r.gaps[i];
        if let Some(mut pull) = pull {
            pull.0 = r.pulls[i];
        }
    }
    if let Some((divider, std, last)) = w.imu
        && clock.tick.is_multiple_of(divider)
    {
        // Specific force: the body's acceleration (from its velocity one sample ago, in the
        // body frame, which turns slowly enough here) minus gravity.
        let (gyro, v) = w.physics.body_rates();
        let g = w.physics.gravity_in_body();
        let period = divider as f64 * clock.dt();
        let a = last.map_or([0.0; 3], |p| [0, 1, 2].map(|i| (v[i] - p[i]) / period));
        let reading = ImuMeasurement {
            gyro: gyro.map(|x| x + w.noise.gaussian(std)),
            accel: [0, 1, 2].map(|i| a[i] - g[i] + w.noise.gaussian(std)),
        };
        for mut imu in &mut imus {
            *imu = reading;
        }
        w.imu = Some((divider, std, Some(v)));
    }
    if let Some((divider, std)) = w.lidar
        && clock.tick.is_multiple_of(divider)
    {
        for (mut range, max) in &mut lidars {
            let reading = w.physics.lidar_range(max.map_or(2.0, |m| m.0));
            range.0 = reading.map(|d| (d + w.noise.gaussian(std)).max(0.0));
        }
    }
}

/// Sense: the arm's joints, where the arm is simulated (else they keep what the scene set).
fn measure_arm(world: Option<Res<RapierWorld>>, mut joints: Query<(&ArmJoint, &mut JointState)>) {
    let Some(measured) = world.and_then(|w| w.physics.arm_joints()) else {
        return;
    };
    for (joint, mut state) in &mut joints {
        if let Some((q, dq)) = measured.get(usize::from(joint.index).wrapping_sub(1)) {
            *state = JointState { q: *q, dq: *dq };
        }
    }
}

/// World: wheel, leg and arm commands, then one control period of physics.
fn step_world(
    world: Option<ResMut<RapierWorld>>,
    wheels: Query<(&Wheel, Option<&WheelSpeedCommand>)>,
    legs: Query<(&LiftLeg, &LiftLegTarget)>,
    magnets: Query<(&Magnet, &MagnetCommand)>,
    arm: Query<(&ArmJoint, &ArmJointCommand)>,
    clock: Res<ControlClock>,
) {
    let Some(mut world) = world else { return };
    let mut engaged = [true; 6];
    for (m, cmd) in &magnets {
        engaged[m.pair.wheel_slot(m.side)] = cmd.engaged;
    }
    world.physics.set_magnets(engaged);
    if let Some(now) = world.physics.arm_joints() {
        // A joint without a command holds where it is.
        let mut drives = now.map(|(q, _)| JointDrive::Hold(q));
        for (joint, cmd) in &arm {
            if let Some(drive) = drives.get_mut(usize::from(joint.index).wrapping_sub(1)) {
                *drive = match *cmd {
                    ArmJointCommand::Torque(t) => JointDrive::Torque(t),
                    ArmJointCommand::Hold(q) => JointDrive::Hold(q),
                };
            }
        }
        world.physics.drive_arm(drives);
    }
    let mut speed = [None; 6];
    for (wheel, cmd) in &wheels {
        if wheel.driven {
            speed[wheel.pair.wheel_slot(wheel.side)] = Some(cmd.map_or(0.0, |c| c.0));
        }
    }
    let mut target = [0.0; 3];
    for (leg, t) in &legs {
        target[leg.pair.slot()] = t.0;
    }
    world.physics.step(speed, target, clock.dt());
}
