//! The rapier3d backend: the robot as rigid bodies on a steel surface.
//!
//! Owns the physics world (private: controllers only see measurements). Reads wheel speed and
//! lift-leg commands; writes pose (with the sensor's seeded noise, at its rate), encoders, leg
//! extensions, magnet gaps and pulls, and the lidar range — the same components as the model
//! backend, so a scene swaps one for the other in its `backend` line. Must not touch commands or
//! controller state.

pub mod arm;
mod articulated;
pub mod physics;
pub mod spec;

use arm::{ArmLink, ArmSpec, JointDrive};
use ferroclimb_core::{
    ControlClock, SenseStage, Tick, TickSet,
    arm::ArmMount,
    ecs::*,
    robot::{
        ArmJoint, ArmJointCommand, Body, ImuMeasurement, InitialPose, JointKind, JointState, LidarMaxRange, LidarRange,
        LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetCommand, MagnetGap, MagnetPull, PoseMeasurement, Robot,
        Sensor, SensorKind, Side, Wheel, WheelContact, WheelReadings, WheelSpeedCommand,
    },
    weld::{ChassisTruth, TorchTruth},
};
use ferroclimb_model::{Pose, noise::NoiseSource};
use physics::Physics;
use spec::{PairSpec, PhysicsSettings, RobotSpec, WorldSpec};

/// Simulates the robot with rapier3d. The robot itself comes from its entities (as for every
/// backend); the plugin holds only the world and the backend's own settings.
#[derive(Clone, Debug)]
pub struct RapierBackendPlugin {
    /// The surface, gravity in its frame, friction and obstacles.
    pub world: WorldSpec,
    /// Solver and actuators.
    pub settings: PhysicsSettings,
    /// Lidar height above the surface, m.
    pub lidar_height: f64,
    /// Simulate the arm as multibody links (an arm controller's run); else it stays rigid on
    /// the chassis, as its held joints keep it.
    pub simulate_arm: bool,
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
            .init_resource::<TorchTruth>()
            .init_resource::<ChassisTruth>()
            .add_systems(bevy_app::Startup, init_world)
            .add_systems(
                Tick,
                (
                    (measure, measure_arm).chain().in_set(SenseStage::Backend),
                    step_world.in_set(TickSet::World),
                ),
            );
    }
}

/// The robot as rapier will build it, from the robot's entities: body and initial pose, the
/// three wheel pairs with their magnets and legs, and (with `simulate_arm`) the five arm
/// joints at their measured positions, on the chassis's top face. `None` if the entities do
/// not make a whole robot (scene validation guarantees they do).
pub fn robot_spec(world: &mut World, lidar_height: f64, simulate_arm: bool) -> Option<RobotSpec> {
    let (body, initial) = world
        .query_filtered::<(&Body, &InitialPose), With<Robot>>()
        .iter(world)
        .next()
        .map(|(b, p)| (*b, p.0))?;
    let legs: Vec<LiftLeg> = world.query::<&LiftLeg>().iter(world).copied().collect();
    let magnets: Vec<Magnet> = world.query::<&Magnet>().iter(world).cloned().collect();
    let mut wheels: Vec<Wheel> = world
        .query::<&Wheel>()
        .iter(world)
        .copied()
        .filter(|w| w.side == Side::Left)
        .collect();
    wheels.sort_by_key(|w| w.pair);
    let pairs: Vec<PairSpec> = wheels
        .iter()
        .map(|w| {
            let magnet = magnets.iter().find(|m| m.pair == w.pair && m.side == Side::Left)?;
            let (stroke, leg_speed) = legs
                .iter()
                .find(|l| l.pair == w.pair)
                .map_or((0.0, 0.0), |l| (l.stroke, l.speed));
            Some(PairSpec {
                axle_x: w.axle_x,
                track: 2.0 * w.lateral_y,
                radius: w.radius,
                driven: w.driven,
                pull: magnet.pull.clone(),
                rest_gap: magnet.rest_gap,
                switchable: magnet.switchable,
                stroke,
                leg_speed,
            })
        })
        .collect::<Option<_>>()?;
    let arm = simulate_arm.then(|| arm_spec(world, &body)).flatten();
    Some(RobotSpec {
        mass: body.mass,
        payload: body.payload,
        size: body.size,
        centroid_offset: body.centroid_offset,
        belly: body.belly,
        pairs: pairs.try_into().ok()?,
        initial,
        lidar_height,
        arm,
    })
}

/// The arm's five joints at their measured positions, on its mount (the chassis's top face at
/// its centre if the robot has none);
/// `None` unless the robot has exactly five (rotary, pitch, pitch, pitch, rotary).
fn arm_spec(world: &mut World, body: &Body) -> Option<ArmSpec> {
    let mut joints: Vec<(ArmJoint, JointState)> = world
        .query::<(&ArmJoint, &JointState)>()
        .iter(world)
        .map(|(j, s)| (*j, *s))
        .collect();
    joints.sort_by_key(|(j, _)| j.index);
    let links: [ArmLink; 5] = joints
        .iter()
        .map(|(j, s)| ArmLink {
            pitch: j.kind == JointKind::Pitch,
            limits: j.limits,
            initial: s.q,
            length: j.link_length,
            mass: j.link_mass,
        })
        .collect::<Vec<_>>()
        .try_into()
        .ok()?;
    let mount = world
        .query_filtered::<&ArmMount, With<Robot>>()
        .iter(world)
        .next()
        .copied()
        .unwrap_or(ArmMount {
            position: [0.0, 0.0, body.size[2] / 2.0],
            yaw: 0.0,
        });
    Some(ArmSpec {
        base: mount.position,
        yaw: mount.yaw,
        links,
    })
}

fn init_world(world: &mut World) {
    let s = world.resource::<Setup>().0.clone();
    let Some(robot) = robot_spec(world, s.lidar_height, s.simulate_arm) else {
        tracing::error!(
            "the rapier backend found no whole robot (body, three wheel pairs, magnets); nothing is simulated"
        );
        return;
    };
    let sensors: Vec<Sensor> = world.query::<&Sensor>().iter(world).copied().collect();
    let pose = sensors.iter().find(|x| x.kind == SensorKind::Pose);
    let lidar = sensors
        .iter()
        .find(|x| x.kind == SensorKind::Lidar)
        .map(|l| (u64::from(l.divider.max(1)), l.noise_std));
    let imu = sensors
        .iter()
        .find(|x| x.kind == SensorKind::Imu)
        .map(|i| (u64::from(i.divider.max(1)), i.noise_std, None));
    let rapier = RapierWorld {
        physics: Physics::new(&s.world, &robot, s.settings, s.dt),
        noise: NoiseSource::new(s.seed, 1),
        pose_noise_std: pose.map_or(0.0, |p| p.noise_std),
        pose_divider: pose.map_or(1, |p| u64::from(p.divider.max(1))),
        lidar,
        imu,
    };
    world.insert_resource(rapier);
}

type Measured<'w, 's> = (
    Query<'w, 's, &'static mut ImuMeasurement>,
    Query<'w, 's, &'static mut PoseMeasurement>,
    WheelReadings<'w, 's>,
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
    let physics::Readings { grip, load, .. } = w.physics.readings();
    for (wheel, mut speed, contact) in &mut wheels {
        let i = wheel.pair.wheel_slot(wheel.side);
        speed.0 = speeds[i];
        if let Some(mut c) = contact {
            *c = WheelContact {
                load: load[i],
                grip: grip[i],
            };
        }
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

/// A rapier pose (f32) in nalgebra's f64.
pub(crate) fn isometry(p: rapier3d::prelude::Pose3) -> nalgebra::Isometry3<f64> {
    let (t, r) = (p.translation, p.rotation);
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

/// Sense: the arm's joints, where the arm is simulated (else they keep what the scene set),
/// and the torch's and the chassis's true poses for the simulated camera and the record.
fn measure_arm(
    world: Option<Res<RapierWorld>>,
    mut joints: Query<(&ArmJoint, &mut JointState)>,
    mut truth: ResMut<TorchTruth>,
    mut chassis: ResMut<ChassisTruth>,
) {
    let Some(world) = world else { return };
    truth.0 = world.physics.torch().map(isometry);
    chassis.0 = Some(isometry(world.physics.chassis_pose()));
    let Some(measured) = world.physics.arm_joints() else {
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
                    ArmJointCommand::Track { q, dq } => JointDrive::Track(q, dq),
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
