//! The platform's adaptive sliding-mode controller (§3.2) as ECS systems.

use ferroclimb_control::platform_smc;
use ferroclimb_core::{
    ControlClock, ControlStage, EstimateStage, FaultCause, Safety, Tick, TickSet,
    ecs::*,
    platform::{
        CentroidEstimate, PlatformCommand, PlatformController, PlatformReference, PlatformTelemetry, ReferenceClock,
        TelemetrySample,
    },
    robot::{DriveGeometry, PoseMeasurement, Side, Wheel, WheelSpeedCommand},
};

/// Adaptive sliding-mode control of the platform (paper §3.2).
#[derive(Clone, Copy, Debug)]
pub struct PlatformControlPlugin {
    /// Largest |x| or |y| a pose measurement may report, m; beyond it the sensor is broken.
    pub position_limit: f64,
}

impl Default for PlatformControlPlugin {
    fn default() -> Self {
        Self { position_limit: 1.0e3 }
    }
}

/// The system that turns (v, ω) into wheel speeds; set-point overrides (the crossing) run
/// after it.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct WheelCommands;

/// The pose-measurement limit the plugin was built with.
#[derive(Resource, Clone, Copy, Debug)]
struct PoseLimit(f64);

impl Plugin for PlatformControlPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(PoseLimit(self.position_limit))
            .init_resource::<ReferenceClock>()
            .add_systems(
                Tick,
                (
                    check_pose.in_set(EstimateStage::Checks),
                    track_reference.in_set(ControlStage::Track),
                    command_wheels.in_set(TickSet::Actuate).in_set(WheelCommands),
                ),
            );
    }
}

/// A NaN, infinite or out-of-range pose latches a fault before the controller sees it.
fn check_pose(poses: Query<&PoseMeasurement>, limit: Res<PoseLimit>, clock: Res<ControlClock>, safety: Res<Safety>) {
    for pose in &poses {
        for (i, &value) in pose.0.iter().enumerate() {
            let sensor = ["pose x", "pose y", "pose θ"][i];
            if !value.is_finite() {
                safety.report(FaultCause::NonFiniteSensor { sensor, value }, &clock);
            } else if i < 2 && value.abs() > limit.0 {
                safety.report(
                    FaultCause::SensorOutOfRange {
                        sensor,
                        value,
                        limit: limit.0,
                    },
                    &clock,
                );
            }
        }
    }
}

type ControllerQuery<'a> = (
    &'a PlatformController,
    &'a PlatformReference,
    &'a mut CentroidEstimate,
    &'a mut PlatformCommand,
    &'a mut PlatformTelemetry,
);

pub(crate) fn track_reference(
    mut controllers: Query<ControllerQuery>,
    poses: Query<&PoseMeasurement>,
    clock: Res<ControlClock>,
    mut path: Option<ResMut<ReferenceClock>>,
    safety: Res<Safety>,
    turn: Option<Res<crate::TurnLegs>>,
) {
    // With its end pairs raised the robot turns about the axle that stays down: that axle's
    // offset is the kinematic one (eq. 1's d) until they come down, and the estimate of the
    // all-down robot's waits (docs/physics.md, steering by the middle axle).
    let pivot = turn.filter(|t| t.raised).map(|t| t.settings.pivot);
    let Ok(pose) = poses.single() else { return };
    // Reference time: the path's clock, which waits while the robot is held or paused.
    let t = path
        .as_mut()
        .map_or(clock.now(), |p| p.advance(clock.tick, clock.dt(), safety.is_faulted()));
    for (ctrl, reference, mut d_hat, mut cmd, mut telemetry) in &mut controllers {
        if safety.is_faulted() {
            cmd.0 = Default::default();
            telemetry.0 = None;
            continue;
        }
        let r = reference.0.at(t);
        let d = pivot.unwrap_or(d_hat.0);
        match platform_smc::step(&ctrl.gains, &pose.0, &r, d, clock.dt()) {
            Ok(out) => {
                telemetry.0 = Some(TelemetrySample {
                    step: out,
                    d_hat_used: d,
                    reference: r,
                });
                if pivot.is_none() {
                    d_hat.0 = out.d_hat;
                }
                cmd.0 = out.twist;
            }
            Err(fault) => {
                safety.report(FaultCause::Controller(fault), &clock);
                cmd.0 = Default::default();
                telemetry.0 = None;
            }
        }
    }
}

/// Every driven wheel on a side gets that side's speed from (v, ω) (differential drive).
fn command_wheels(
    commands: Query<&PlatformCommand>,
    geometry: Query<&DriveGeometry>,
    mut wheels: Query<(&Wheel, &mut WheelSpeedCommand)>,
) {
    let (Ok(cmd), Ok(geometry)) = (commands.single(), geometry.single()) else {
        return;
    };
    let (left, right) = geometry.0.wheel_speeds(cmd.0);
    for (wheel, mut speed) in &mut wheels {
        speed.0 = match wheel.side {
            Side::Left => left,
            Side::Right => right,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_control::{AdaptiveLaw, PlatformGains, ReachingLaw};
    use ferroclimb_core::{SafetyPlugin, TickPlugin, TickRunner, WheelPair};
    use ferroclimb_model::{DiffDrive, Pose, ReferenceTrajectory, Twist};

    fn app(pose: Pose) -> (App, TickRunner) {
        let mut app = App::empty();
        app.add_plugins((
            TickPlugin { dt: 1e-3 },
            SafetyPlugin,
            PlatformControlPlugin { position_limit: 10.0 },
        ));
        let w = app.world_mut();
        let law = ReachingLaw::ConstantRate { k: 1.0 };
        w.spawn((
            PlatformController {
                name: "test".into(),
                gains: PlatformGains {
                    law_v: law,
                    law_omega: law,
                    gamma: 0.1,
                    adaptive: AdaptiveLaw::Derived,
                    min_denominator: 1e-3,
                    d_hat_range: [f64::NEG_INFINITY, f64::INFINITY],
                    lateral_gain: 1.0,
                },
            },
            PlatformReference(ReferenceTrajectory::Literal {
                twist: Twist::new(1.0, 0.0),
            }),
            CentroidEstimate(0.0),
            PlatformCommand::default(),
            PlatformTelemetry::default(),
        ));
        w.spawn(PoseMeasurement(pose));
        w.spawn(DriveGeometry(DiffDrive {
            wheel_radius: 0.1,
            half_track: 0.25,
        }));
        for side in [Side::Left, Side::Right] {
            let wheel = Wheel {
                pair: WheelPair::Middle,
                side,
                radius: 0.1,
                axle_x: 0.0,
                lateral_y: 0.0,
                driven: true,
            };
            w.spawn((wheel, WheelSpeedCommand(0.0)));
        }
        let runner = TickRunner::new(&mut app).unwrap();
        (app, runner)
    }

    #[test]
    fn command_reaches_the_wheels_by_side() {
        let (mut app, mut runner) = app(Pose::new(1.0, 0.0, 0.0));
        runner.step(app.world_mut());
        let w = app.world_mut();
        let cmd = w.query::<&PlatformCommand>().single(w).unwrap().0;
        assert!(cmd.is_finite() && cmd.v != 0.0);
        let (l, r) = DiffDrive {
            wheel_radius: 0.1,
            half_track: 0.25,
        }
        .wheel_speeds(cmd);
        let speeds: Vec<(Side, f64)> = w
            .query::<(&Wheel, &WheelSpeedCommand)>()
            .iter(w)
            .map(|(wh, s)| (wh.side, s.0))
            .collect();
        assert_eq!(speeds, [(Side::Left, l), (Side::Right, r)]);
    }

    #[test]
    fn out_of_range_pose_faults_before_the_controller_runs() {
        let (mut app, mut runner) = app(Pose::new(11.0, 0.0, 0.0));
        runner.step(app.world_mut());
        let w = app.world_mut();
        let fault = w.resource::<Safety>().fault().unwrap().to_string();
        assert_eq!(fault, "fault at t = 0.000 s (tick 0): pose x reading 11 is outside ±10");
        assert_eq!(w.query::<&PlatformTelemetry>().single(w).unwrap().0, None);
        assert_eq!(w.query::<&PlatformCommand>().single(w).unwrap().0, Twist::default());
    }
}
