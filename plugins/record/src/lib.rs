//! Records each tick of the platform and the arm into the in-memory `PlatformTrace` and
//! `ArmTrace`.
//!
//! Owns only the Record-set system; writing files is the report crate's job, so the tick
//! never does I/O. The trace is preallocated for the run, so recording does not allocate.

use ferroclimb_core::{
    ArmSample, ArmTrace, ControlClock, PlatformSample, PlatformTrace, Tick, TickSet, arm::ArmTelemetry, ecs::*,
    platform::PlatformTelemetry, robot::PoseMeasurement,
};

/// Records one sample per tick in which a controller produced a step.
#[derive(Clone, Copy, Debug)]
pub struct TracePlugin {
    /// Number of ticks to reserve room for.
    pub ticks: usize,
    /// Record the platform controller.
    pub platform: bool,
    /// Record the arm controller.
    pub arm: bool,
}

impl Plugin for TracePlugin {
    fn build(&self, app: &mut App) {
        let room = |on: bool| if on { self.ticks } else { 0 };
        app.insert_resource(PlatformTrace::with_capacity(room(self.platform)))
            .insert_resource(ArmTrace::with_capacity(room(self.arm)));
        if self.platform {
            app.add_systems(Tick, record_platform.in_set(TickSet::Record));
        }
        if self.arm {
            app.add_systems(Tick, record_arm.in_set(TickSet::Record));
        }
    }
}

fn record_platform(
    telemetry: Query<&PlatformTelemetry>,
    poses: Query<&PoseMeasurement>,
    clock: Res<ControlClock>,
    mut trace: ResMut<PlatformTrace>,
) {
    let (Ok(telemetry), Ok(pose)) = (telemetry.single(), poses.single()) else {
        return;
    };
    let Some(sample) = telemetry.0 else { return };
    trace.samples.push(PlatformSample::new(clock.now(), pose.0, &sample));
}

fn record_arm(telemetry: Query<&ArmTelemetry>, clock: Res<ControlClock>, mut trace: ResMut<ArmTrace>) {
    let Ok(telemetry) = telemetry.single() else { return };
    let Some(sample) = telemetry.0 else { return };
    trace.samples.push(ArmSample::new(
        clock.now(),
        sample.q,
        sample.dq,
        &sample.reference,
        &sample.step,
    ));
}
