//! ECS systems around `ferroclimb-control`: the platform's adaptive sliding-mode controller.
//!
//! Owns the systems that check the pose measurement (Estimate), run the controller (Control)
//! and turn (v, ω) into wheel speeds (Actuate). It reads only measurements and writes only
//! commands; it never touches a backend's state.

use ferroclimb_control::platform_smc;
use ferroclimb_core::{
    ControlClock, FaultCause, Safety, Tick, TickSet,
    ecs::*,
    platform::{
        CentroidEstimate, PlatformCommand, PlatformController, PlatformReference, PlatformTelemetry, TelemetrySample,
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

/// The pose-measurement limit the plugin was built with.
#[derive(Resource, Clone, Copy, Debug)]
struct PoseLimit(f64);

impl Plugin for PlatformControlPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(PoseLimit(self.position_limit)).add_systems(
            Tick,
            (
                check_pose.in_set(TickSet::Estimate),
                track_reference.in_set(TickSet::Control),
                command_wheels.in_set(TickSet::Actuate),
            ),
        );
    }
}

/// A NaN, infinite or out-of-range pose latches a fault before the controller sees it.
fn check_pose(
    poses: Query<&PoseMeasurement>,
    limit: Res<PoseLimit>,
    clock: Res<ControlClock>,
    mut safety: ResMut<Safety>,
) {
    for pose in &poses {
        for (i, &value) in pose.0.iter().enumerate() {
            let sensor = ["pose x", "pose y", "pose θ"][i];
            if !value.is_finite() {
                safety.latch(FaultCause::NonFiniteSensor { sensor, value }, &clock);
            } else if i < 2 && value.abs() > limit.0 {
                safety.latch(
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

fn track_reference(
    mut controllers: Query<ControllerQuery>,
    poses: Query<&PoseMeasurement>,
    clock: Res<ControlClock>,
    mut safety: ResMut<Safety>,
) {
    let Ok(pose) = poses.single() else { return };
    for (ctrl, reference, mut d_hat, mut cmd, mut telemetry) in &mut controllers {
        if safety.is_faulted() {
            cmd.0 = Default::default();
            telemetry.0 = None;
            continue;
        }
        let r = reference.0.at(clock.now());
        match platform_smc::step(&ctrl.gains, &pose.0, &r, d_hat.0, clock.dt()) {
            Ok(out) => {
                telemetry.0 = Some(TelemetrySample {
                    step: out,
                    d_hat_used: d_hat.0,
                    reference: r,
                });
                d_hat.0 = out.d_hat;
                cmd.0 = out.twist;
            }
            Err(fault) => {
                safety.latch(FaultCause::Controller(fault), &clock);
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
