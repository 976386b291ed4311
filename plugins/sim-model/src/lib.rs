//! The model backend: integrates the exact platform kinematics of `ferroclimb-model`.
//!
//! Owns the true platform state (pose, true centroid offset d), which no other crate can see;
//! it reads wheel speed and lift-leg commands and writes pose, encoder, leg and magnet-gap
//! measurements. Discretisation as docs/equations.md §1: (v, ω) held over the step, pose by RK4.
//! Arm joints 2 and 3 follow eq. (10) (docs/equations.md §2: τ held, RK4, the disturbance evaluated
//! inside the step); joints 1, 4 and 5 stay where the scene puts them. A `Hold` command brakes
//! the arm: both joints stop where they are.

use ferroclimb_core::{
    ControlClock, Tick, TickSet,
    ecs::*,
    robot::{
        Body, DriveGeometry, InitialPose, LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetGap, PoseMeasurement,
        Sensor, SensorKind, Side, Wheel, WheelSpeed, WheelSpeedCommand,
    },
};
use ferroclimb_core::{
    arm::Gravity,
    robot::{ArmJoint, ArmJointCommand, JointState},
};
use ferroclimb_model::{
    DiffDrive, Pose, Twist,
    arm::{self, Joints2, TwoLinkArm},
    noise::NoiseSource,
    platform::kinematics_rk4_step,
};
use nalgebra::Vector4;

/// Simulates the platform with the exact kinematic model (the paper's reproduction).
#[derive(Clone, Debug, Default)]
pub struct ModelBackendPlugin {
    /// Seed of the measurement noise.
    pub seed: u64,
    /// Pose-sensor faults to inject, for testing the safe state.
    pub inject: Vec<PoseFault>,
    /// Disturbance torque on joints 2 and 3: d(t) = amplitude · sin(ω t), (amplitude, ω).
    pub arm_disturbance: (Joints2, f64),
    /// Simulate arm joints 2 and 3 (eq. 10). Off, the arm stays where the scene puts it and
    /// its systems are not scheduled at all (each costs about 0.1 µs a tick).
    pub simulate_arm: bool,
}

/// A pose-sensor fault injected from a tick on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseFault {
    /// x reads NaN from `tick` on.
    NonFinite { tick: u64 },
    /// x reads `dx` m too far from `tick` on.
    Offset { tick: u64, dx: f64 },
}

#[derive(Resource, Clone, Default)]
struct InjectedFaults(Vec<PoseFault>);

impl Plugin for ModelBackendPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Seed(self.seed))
            .insert_resource(InjectedFaults(self.inject.clone()))
            .insert_resource(ArmDisturbance(self.arm_disturbance))
            .add_systems(bevy_app::Startup, init_platform)
            .add_systems(
                Tick,
                (
                    measure.in_set(TickSet::Sense),
                    (integrate_platform, move_lift_legs).in_set(TickSet::World),
                ),
            );
        if self.simulate_arm {
            app.add_systems(bevy_app::Startup, init_arm).add_systems(
                Tick,
                (measure_arm.in_set(TickSet::Sense), integrate_arm.in_set(TickSet::World)),
            );
        }
    }
}

#[derive(Resource, Clone, Copy)]
struct Seed(u64);

#[derive(Resource, Clone, Copy)]
struct ArmDisturbance((Joints2, f64));

/// Ground truth of arm joints 2 and 3: the plant and x = (q2, q3, q̇2, q̇3).
#[derive(Resource)]
struct TrueArm {
    plant: TwoLinkArm,
    state: Vector4<f64>,
}

fn init_arm(mut commands: Commands, joints: Query<(&ArmJoint, &JointState)>, gravity: Option<Res<Gravity>>) {
    let get = |n: u8| joints.iter().find(|(j, _)| j.index == n);
    let (Some((j2, s2)), Some((j3, s3))) = (get(2), get(3)) else {
        return;
    };
    let Some(gravity) = gravity else {
        tracing::error!("model backend: no Gravity resource; the arm is not simulated");
        return;
    };
    let g = gravity.0.iter().map(|c| c * c).sum::<f64>().sqrt();
    let plant = TwoLinkArm {
        m2: j2.link_mass,
        m3: j3.link_mass,
        a2: j2.link_length,
        a3: j3.link_length,
        g,
    };
    commands.insert_resource(TrueArm {
        plant,
        state: Vector4::new(s2.q, s3.q, s2.dq, s3.dq),
    });
}

/// Sense: joints 2 and 3 read their true position and velocity.
fn measure_arm(truth: Option<Res<TrueArm>>, mut joints: Query<(&ArmJoint, &mut JointState)>) {
    let Some(truth) = truth else { return };
    for (joint, mut state) in &mut joints {
        match joint.index {
            2 => {
                *state = JointState {
                    q: truth.state[0],
                    dq: truth.state[2],
                }
            }
            3 => {
                *state = JointState {
                    q: truth.state[1],
                    dq: truth.state[3],
                }
            }
            _ => {}
        }
    }
}

/// World: eq. (10) over dt with the commanded torques, or braked if either joint holds.
fn integrate_arm(
    truth: Option<ResMut<TrueArm>>,
    joints: Query<(&ArmJoint, &ArmJointCommand)>,
    disturbance: Res<ArmDisturbance>,
    clock: Res<ControlClock>,
) {
    let Some(mut truth) = truth else { return };
    let command = |n: u8| joints.iter().find(|(j, _)| j.index == n).map(|(_, c)| *c);
    match (command(2), command(3)) {
        (Some(ArmJointCommand::Torque(t2)), Some(ArmJointCommand::Torque(t3))) => {
            let next = arm::integrate(
                &truth.plant,
                &truth.state,
                &Joints2::new(t2, t3),
                disturbance.0,
                clock.now(),
                clock.dt(),
            );
            match next {
                Some(x) => truth.state = x,
                // The plant cannot produce a non-finite state from finite torques; brake if it did.
                None => {
                    tracing::error!(tick = clock.tick, "arm integration gave a non-finite state; braking");
                    truth.state = Vector4::new(truth.state[0], truth.state[1], 0.0, 0.0);
                }
            }
        }
        (c2, c3) => {
            let hold = |c: Option<ArmJointCommand>, q: f64| match c {
                Some(ArmJointCommand::Hold(target)) => target,
                _ => q,
            };
            truth.state = Vector4::new(hold(c2, truth.state[0]), hold(c3, truth.state[1]), 0.0, 0.0);
        }
    }
}

/// Ground truth of the platform. Private: controllers only see measurements.
#[derive(Resource)]
struct TruePlatform {
    pose: Pose,
    d: f64,
    drive: DiffDrive,
    noise: NoiseSource,
    pose_noise_std: f64,
    pose_divider: u64,
}

fn init_platform(
    mut commands: Commands,
    seed: Res<Seed>,
    robot: Query<(&Body, &InitialPose, &DriveGeometry)>,
    sensors: Query<&Sensor>,
) {
    let Ok((body, initial, drive)) = robot.single() else {
        tracing::error!("model backend: the scene has no single robot with a body, initial pose and drive");
        return;
    };
    let pose_sensor = sensors.iter().find(|s| s.kind == SensorKind::Pose);
    let pose_noise_std = pose_sensor.map_or(0.0, |s| s.noise_std);
    let pose_divider = pose_sensor.map_or(1, |s| u64::from(s.divider.max(1)));
    commands.insert_resource(TruePlatform {
        pose: initial.0,
        d: body.centroid_offset,
        drive: drive.0,
        noise: NoiseSource::new(seed.0, 1),
        pose_noise_std,
        pose_divider,
    });
}

/// Sense: pose with the sensor's noise at the sensor's rate (held in between), ideal
/// encoders, gaps from leg extensions.
fn measure(
    mut truth: ResMut<TruePlatform>,
    clock: Res<ControlClock>,
    faults: Res<InjectedFaults>,
    mut poses: Query<&mut PoseMeasurement>,
    mut encoders: Query<(Option<&WheelSpeedCommand>, &mut WheelSpeed)>,
    legs: Query<(&LiftLeg, &LiftLegExtension)>,
    mut magnets: Query<(&Magnet, &mut MagnetGap)>,
) {
    let truth = &mut *truth;
    let sample_pose = clock.tick.is_multiple_of(truth.pose_divider);
    for mut pose in poses.iter_mut().filter(|_| sample_pose) {
        let std = truth.pose_noise_std;
        let noise = Pose::new(
            truth.noise.gaussian(std),
            truth.noise.gaussian(std),
            truth.noise.gaussian(std),
        );
        pose.0 = truth.pose + noise;
        for fault in &faults.0 {
            match *fault {
                PoseFault::NonFinite { tick } if clock.tick >= tick => pose.0.x = f64::NAN,
                PoseFault::Offset { tick, dx } if clock.tick >= tick => pose.0.x += dx,
                _ => {}
            }
        }
    }
    for (cmd, mut speed) in &mut encoders {
        speed.0 = cmd.map_or(0.0, |c| c.0);
    }
    for (magnet, mut gap) in &mut magnets {
        let ext = legs
            .iter()
            .find(|(l, _)| l.pair == magnet.pair)
            .map_or(0.0, |(_, e)| e.0);
        gap.0 = magnet.rest_gap + ext;
    }
}

/// World: (v, ω) from the driven wheels, held over dt; pose integrated by RK4 with the true d.
fn integrate_platform(
    mut truth: ResMut<TruePlatform>,
    wheels: Query<(&Wheel, &WheelSpeedCommand)>,
    clock: Res<ControlClock>,
) {
    let (mut sum, mut count) = ([0.0; 2], [0u32; 2]);
    for (wheel, cmd) in wheels.iter().filter(|(w, _)| w.driven) {
        let i = usize::from(wheel.side == Side::Right);
        sum[i] += cmd.0;
        count[i] += 1;
    }
    let side = |i: usize| if count[i] == 0 { 0.0 } else { sum[i] / count[i] as f64 };
    let u: Twist = truth.drive.twist(side(0), side(1));
    let d = truth.d;
    truth.pose = kinematics_rk4_step(&truth.pose, u, d, clock.dt());
}

/// World: each leg moves toward its target at its rated speed, within its stroke.
fn move_lift_legs(mut legs: Query<(&LiftLeg, &LiftLegTarget, &mut LiftLegExtension)>, clock: Res<ControlClock>) {
    for (leg, target, mut ext) in &mut legs {
        let goal = target.0.clamp(0.0, leg.stroke);
        let step = leg.speed * clock.dt();
        ext.0 += (goal - ext.0).clamp(-step, step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_core::{
        TickPlugin, TickRunner, WheelPair,
        robot::{Body, DriveGeometry, InitialPose},
    };

    fn app_with_robot(inject: Vec<PoseFault>) -> (App, TickRunner) {
        let mut app = App::empty();
        app.add_plugins((
            TickPlugin { dt: 0.01 },
            ModelBackendPlugin {
                seed: 0,
                inject,
                ..Default::default()
            },
        ));
        let w = app.world_mut();
        w.spawn((
            Body {
                mass: 80.0,
                size: [0.78, 0.3, 0.45],
                centroid_offset: 0.0,
                payload: 0.0,
                belly: 0.13,
            },
            DriveGeometry(DiffDrive {
                wheel_radius: 0.05,
                half_track: 0.2,
            }),
            InitialPose(Pose::new(0.0, 0.0, 0.0)),
        ));
        w.spawn(PoseMeasurement::default());
        w.spawn(Sensor {
            kind: SensorKind::Pose,
            rate_hz: 100.0,
            noise_std: 0.0,
            divider: 1,
        });
        for (side, speed) in [(Side::Left, 10.0), (Side::Right, 10.0)] {
            let wheel = Wheel {
                pair: WheelPair::Middle,
                side,
                radius: 0.05,
                axle_x: 0.0,
                lateral_y: 0.0,
                driven: true,
            };
            w.spawn((wheel, WheelSpeedCommand(speed), WheelSpeed(0.0)));
        }
        w.spawn((
            LiftLeg {
                pair: WheelPair::Front,
                stroke: 0.1,
                speed: 0.02,
            },
            LiftLegTarget(0.5),
            LiftLegExtension(0.0),
        ));
        let runner = TickRunner::new(&mut app).unwrap();
        (app, runner)
    }

    #[test]
    fn driven_wheels_move_the_platform_and_legs_are_rate_limited_to_their_stroke() {
        let (mut app, mut runner) = app_with_robot(Vec::new());
        for _ in 0..100 {
            runner.step(app.world_mut());
        }
        // 10 rad/s × 0.05 m = 0.5 m/s straight ahead for 1 s; measured at the start of tick 100.
        runner.step(app.world_mut());
        let w = app.world_mut();
        let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
        assert!((pose.x - 0.5).abs() < 1e-12 && pose.y.abs() < 1e-12, "{pose}");
        // 0.02 m/s for 1.01 s, well below the 0.1 m stroke the 0.5 m target is clamped to.
        let ext = w.query::<&LiftLegExtension>().single(w).unwrap().0;
        assert!((ext - 0.0202).abs() < 1e-12, "{ext}");
        let encoders: Vec<f64> = w.query::<&WheelSpeed>().iter(w).map(|s| s.0).collect();
        assert_eq!(encoders, [10.0, 10.0]);
    }

    #[test]
    fn injected_fault_corrupts_the_measurement_from_its_tick() {
        let (mut app, mut runner) = app_with_robot(vec![PoseFault::NonFinite { tick: 3 }]);
        for k in 0..5 {
            runner.step(app.world_mut());
            let w = app.world_mut();
            let x = w.query::<&PoseMeasurement>().single(w).unwrap().0.x;
            assert_eq!(x.is_nan(), k >= 3, "tick {k}: {x}");
        }
    }
}
