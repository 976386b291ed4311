//! Records each tick of the platform and the arm into the in-memory `PlatformTrace` and
//! `ArmTrace`.
//!
//! Owns only the Record-set system; writing files is the report crate's job, so the tick
//! never does I/O. The trace is preallocated for the run, so recording does not allocate.

use ferroclimb_core::{
    ArmSample, ArmTrace, ControlClock, CrossingSample, CrossingTrace, PlatformSample, PlatformTrace, Tick, TickSet,
    WeldSample, WeldTrace,
    arm::ArmTelemetry,
    ecs::*,
    platform::{AdhesionNow, CrossingTelemetry, PlatformTelemetry},
    robot::{
        LidarRange, LiftLeg, LiftLegExtension, Magnet, MagnetGap, MagnetPull, PoseMeasurement, Wheel, WheelContact,
        WheelSpeed,
    },
    weld::{ArcCommand, FrameTruth, SeamMeasurement, SeamWorld, WeldController, WeldTelemetry, WeldTruth},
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
    /// Record the crossing sequence and the physics readings.
    pub crossing: bool,
    /// Record the weld.
    pub weld: bool,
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
        app.insert_resource(WeldTrace::with_capacity(room(self.weld)));
        if self.weld {
            app.add_systems(Tick, record_weld.in_set(TickSet::Record));
        }
        app.insert_resource(CrossingTrace::with_capacity(room(self.crossing)));
        if self.crossing {
            app.add_systems(Tick, record_crossing.in_set(TickSet::Record));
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

type CrossingQueries<'w, 's> = (
    Query<'w, 's, &'static PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static WheelSpeed, Option<&'static WheelContact>)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetGap, Option<&'static MagnetPull>)>,
    Query<'w, 's, &'static LidarRange>,
);

fn record_crossing(
    (telemetry, adhesion): (Option<Res<CrossingTelemetry>>, Option<Res<AdhesionNow>>),
    (poses, wheels, legs, magnets, lidars): CrossingQueries,
    clock: Res<ControlClock>,
    mut trace: ResMut<CrossingTrace>,
) {
    let Ok(pose) = poses.single() else {
        return;
    };
    // A physics run without a crossing machine records its robot all the same, with the
    // margin as it stands where that is watched.
    let (phase, margin) = telemetry.map_or(
        (
            ferroclimb_core::trace::NO_MACHINE,
            adhesion.map_or(f64::NAN, |a| a.margin.min()),
        ),
        |t| (ferroclimb_core::trace::phase_code(t.phase), t.margin),
    );
    let mut s = CrossingSample {
        t: clock.now(),
        pose: pose.0.into(),
        wheel_speed: [0.0; 6],
        leg_extension: [0.0; 3],
        magnet_gap: [0.0; 6],
        magnet_pull: [0.0; 6],
        wheel_load: [f64::NAN; 6],
        wheel_grip: [f64::NAN; 6],
        phase,
        margin,
        lidar: lidars.iter().find_map(|l| l.0).unwrap_or(f64::NAN),
    };
    for (w, speed, grip) in &wheels {
        s.wheel_speed[w.pair.wheel_slot(w.side)] = speed.0;
        let contact = grip.copied().unwrap_or(WheelContact::UNKNOWN);
        s.wheel_load[w.pair.wheel_slot(w.side)] = contact.load;
        s.wheel_grip[w.pair.wheel_slot(w.side)] = contact.grip;
    }
    for (l, e) in &legs {
        s.leg_extension[l.pair.slot()] = e.0;
    }
    for (m, gap, pull) in &magnets {
        let i = m.pair.wheel_slot(m.side);
        s.magnet_gap[i] = gap.0;
        s.magnet_pull[i] = pull.map_or(0.0, |p| p.0);
    }
    trace.samples.push(s);
}

/// What a simulator knows of the weld and a controller does not: the torch against the joint,
/// where each frame's sheet crossed it, and the joint itself.
type WeldTruths<'w> = (
    Option<Res<'w, WeldTruth>>,
    Option<Res<'w, FrameTruth>>,
    Option<Res<'w, SeamWorld>>,
);

/// The weld: the controller's telemetry, the arc as commanded after the safe state, and, where
/// the backend simulates it, the truth: the torch against the real joint, the readings against
/// where the camera's sheet crossed it.
fn record_weld(
    welds: Query<(&WeldController, &WeldTelemetry)>,
    arcs: Query<&ArcCommand>,
    (truth, frame_truth, seams): WeldTruths,
    measurements: Query<&SeamMeasurement>,
    clock: Res<ControlClock>,
    mut trace: ResMut<WeldTrace>,
) {
    let Ok((weld, telemetry)) = welds.single() else { return };
    let Some(sample) = telemetry.0 else { return };
    let nan2 = [f64::NAN; 2];
    let truth = truth.and_then(|t| t.0);
    let detected = sample.detected.map_or(nan2, |(s, l)| [s, l]);
    // The detection placed on the surface against the real joint of the welded seam at its s.
    let placement_error = seams
        .as_ref()
        .and_then(|w| w.seams.iter().find(|(n, _)| *n == weld.seam_name))
        .filter(|_| detected[0].is_finite())
        .map_or(f64::NAN, |(_, seam)| detected[1] - seam.fit_up.at(detected[0]).0);
    // The detector's reading of this tick's frame against where its sheet crossed the joint.
    let detector_error = frame_truth
        .and_then(|t| t.0)
        .and_then(|truth| {
            let reading = measurements
                .iter()
                .find_map(|m| m.0.filter(|d| d.seq == truth.seq))?
                .reading
                .ok()?;
            Some([reading.lateral - truth.lateral, reading.range - truth.range])
        })
        .unwrap_or([f64::NAN; 2]);
    trace.samples.push(WeldSample {
        t: clock.now(),
        phase: sample.phase.code(),
        arc: arcs.iter().any(|a| a.on),
        s: sample.s,
        tip: truth.map_or([f64::NAN; 3], |t| t.tip),
        seam_s: truth.map_or(f64::NAN, |t| t.s),
        lateral: truth.map_or(f64::NAN, |t| t.lateral),
        standoff: truth.map_or(f64::NAN, |t| t.tip[2] - weld.standoff),
        wander: truth.map_or(f64::NAN, |t| t.wander),
        angles: truth.map_or(nan2, |t| t.angles),
        estimate: sample.estimate.map_or(nan2, |(l, h)| [l, h]),
        detected,
        placement_error,
        detector_error,
        lane: [f64::from(sample.lane.0), sample.lane.1, sample.lane.2],
        refused: f64::from(sample.refused),
        stance: sample.stance,
        true_stance: truth.map_or([f64::NAN; 3], |t| {
            [t.chassis[0], t.chassis[1], weld.chassis_height - t.chassis[2]]
        }),
    });
}
