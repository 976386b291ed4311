//! The controller's end of the link: takes state k in Sense (and the operator's commands and
//! resets), publishes command k and the telemetry in World.

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use ferroclimb_core::{
    ControlClock, FaultCause, Safety,
    platform::{AdhesionNow, CrossingTelemetry, OperatorReset, PlatformTelemetry, ReferenceClock},
    robot::{
        ArmJoint, ArmJointCommand, ImuMeasurement, JointState, LidarRange, LiftLeg, LiftLegExtension, LiftLegTarget,
        Magnet, MagnetCommand, MagnetGap, MagnetPull, PoseMeasurement, Wheel, WheelContact, WheelReadings,
        WheelSpeedCommand,
    },
    weld::{ArcCommand, WeldTelemetry},
};
use ferroclimb_ipc::{
    ActuatorCommand, IpcError, OperatorCommand, Reset, RobotState, Status, Telemetry, TopicSet,
    messages::{mode, operator, telemetry},
    node::{listener, notifier, open_node, publisher, subscriber},
    topics::{COMMAND, OPERATOR, RESET, STATE, STATUS, TELEMETRY},
};
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

use crate::{
    LinkClock, LinkSettings, LinkTiming, stamp_ns,
    status::StatusPort,
    wait::{Wakes, await_newest, await_seq, received, reset_requested},
};

/// The controller's end of the link.
pub(crate) struct CtrlLink {
    state: Subscriber<ipc::Service, RobotState, ()>,
    command: Publisher<ipc::Service, ActuatorCommand, ()>,
    /// Commands published so far (`ActuatorCommand::sent`).
    sent: u64,
    reset: Subscriber<ipc::Service, Reset, ()>,
    operator: Subscriber<ipc::Service, OperatorCommand, ()>,
    telemetry: Publisher<ipc::Service, Telemetry, ()>,
    status: StatusPort,
    /// Every process's status: a peer in its safe state holds the robot, so the controller
    /// freezes too (no wind-up of d̂ or the path against a robot that does not move).
    peers: Subscriber<ipc::Service, Status, ()>,
    /// Wall clock: the command's wake-up for the backend, and the state's for this process.
    wakes: Option<Wakes>,
    process: String,
    timeout: Duration,
    clock: LinkClock,
    _node: Node<ipc::Service>,
}

pub(crate) fn ctrl_link(topics: &TopicSet, settings: &LinkSettings) -> Result<CtrlLink, IpcError> {
    let node = open_node(&format!("ferroclimb-{}", settings.process))?;
    let state = subscriber::<RobotState>(&node, topics, &STATE)?;
    let reset = subscriber::<Reset>(&node, topics, &RESET)?;
    let operator = subscriber::<OperatorCommand>(&node, topics, &OPERATOR)?;
    let command = publisher::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let telemetry = publisher::<Telemetry>(&node, topics, &TELEMETRY)?;
    let status = StatusPort::open(&node, topics, &settings.process)?;
    let peers = subscriber::<Status>(&node, topics, &STATUS)?;
    let wakes = match settings.clock {
        LinkClock::WallClock { .. } => Some(Wakes {
            ring: notifier(&node, topics, &COMMAND)?,
            wait: listener(&node, topics, &STATE)?,
        }),
        LinkClock::Lockstep => None,
    };
    Ok(CtrlLink {
        wakes,
        state,
        command,
        sent: 0,
        reset,
        operator,
        telemetry,
        status,
        peers,
        process: settings.process.clone(),
        timeout: settings.timeout,
        clock: settings.clock,
        _node: node,
    })
}

pub(crate) fn ctrl_status(
    mut link: NonSendMut<CtrlLink>,
    safety: Res<Safety>,
    clock: Res<ControlClock>,
    timing: Res<LinkTiming>,
) {
    link.status.update(&safety, &clock, &timing);
}

pub(crate) type MeasuredQueries<'w, 's> = (
    Query<'w, 's, &'static mut PoseMeasurement>,
    WheelReadings<'w, 's>,
    Query<'w, 's, (&'static LiftLeg, &'static mut LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static mut MagnetGap, Option<&'static mut MagnetPull>)>,
    Query<'w, 's, (&'static ArmJoint, &'static mut JointState)>,
    Query<'w, 's, &'static mut LidarRange>,
    Query<'w, 's, &'static mut ImuMeasurement>,
);

/// Sense (controller): takes a reset, then waits for state k and writes it into the
/// measurement components. On the wall clock it takes the newest state and its clock jumps to
/// that state's tick.
pub(crate) fn apply_state(
    link: NonSend<CtrlLink>,
    mut measured: MeasuredQueries,
    mut clock: ResMut<ControlClock>,
    safety: Res<Safety>,
    (operator, mut path, mut timing): (
        Option<ResMut<OperatorReset>>,
        Option<ResMut<ReferenceClock>>,
        ResMut<LinkTiming>,
    ),
) {
    if reset_requested(&link.reset) {
        safety.request_reset();
        if let Some(mut operator) = operator {
            operator.pending = true;
        }
    }
    while let Ok(Some(c)) = link.operator.receive() {
        let by = c.by.as_str().to_string();
        tracing::warn!(action = c.action, by = %by, "operator command");
        match c.action {
            operator::PAUSE | operator::RESUME => match path.as_mut() {
                Some(p) => p.held = c.action == operator::PAUSE,
                None => tracing::error!("no platform path to pause or resume; ignored"),
            },
            operator::STOP => safety.report(FaultCause::OperatorStop { by }, &clock),
            other => tracing::error!(action = other, "unknown operator command ignored"),
        }
    }
    // Each status sample is taken once: a hold reported before a reset is not taken again
    // after it.
    while let Ok(Some(peer)) = link.peers.receive() {
        if peer.mode == mode::SAFE_HOLD && peer.process.as_str() != link.process {
            let cause = FaultCause::PeerHold {
                process: peer.process.as_str().to_string(),
                cause: peer.fault.as_str().to_string(),
            };
            safety.report(cause, &clock);
        }
    }
    let k = clock.tick;
    let got = match link.clock {
        LinkClock::Lockstep => await_seq(&link.state, |s: &RobotState| s.seq, k, link.timeout, || {}),
        LinkClock::WallClock { .. } => await_newest(
            &link.state,
            |s: &RobotState| s.seq,
            (k, k),
            Instant::now() + link.timeout,
            link.wakes.as_ref().map(|w| &w.wait),
            || {},
        ),
    };
    let Some(s) = received(got, STATE.name, link.timeout, &safety, &clock) else {
        return;
    };
    timing.start();
    clock.tick = s.seq;
    write_state(&s, &mut measured);
}

/// Writes state `s` into the measurement components (the controller's Sense, from the link
/// or from a log).
pub(crate) fn write_state(s: &RobotState, measured: &mut MeasuredQueries) {
    let (poses, wheels, legs, magnets, joints, lidars, imus) = measured;
    for mut p in poses.iter_mut() {
        p.0 = s.pose.into();
    }
    for (w, mut speed, grip) in wheels.iter_mut() {
        speed.0 = s.wheel_speed[w.pair.wheel_slot(w.side)];
        if let Some(mut c) = grip {
            *c = WheelContact {
                load: s.wheel_load[w.pair.wheel_slot(w.side)],
                grip: s.wheel_grip[w.pair.wheel_slot(w.side)],
            };
        }
    }
    for (l, mut ext) in legs.iter_mut() {
        ext.0 = s.lift_leg_extension[l.pair.slot()];
    }
    for (m, mut gap, pull) in magnets.iter_mut() {
        gap.0 = s.magnet_gap[m.pair.wheel_slot(m.side)];
        if let Some(mut pull) = pull {
            pull.0 = s.magnet_pull[m.pair.wheel_slot(m.side)];
        }
    }
    for mut range in lidars.iter_mut() {
        range.0 = (s.lidar_valid == 1).then_some(s.lidar_range);
    }
    if s.imu_valid == 1 {
        for mut imu in imus.iter_mut() {
            imu.gyro.copy_from_slice(&s.imu[..3]);
            imu.accel.copy_from_slice(&s.imu[3..]);
        }
    }
    for (j, mut state) in joints.iter_mut() {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            *state = JointState {
                q: s.joint_q[i],
                dq: s.joint_dq[i],
            };
        }
    }
}

pub(crate) type SetPointQueries<'w, 's> = (
    Query<'w, 's, (&'static Wheel, &'static WheelSpeedCommand)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegTarget)>,
    Query<'w, 's, (&'static ArmJoint, &'static ArmJointCommand)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetCommand)>,
    Query<'w, 's, &'static ArcCommand>,
);

type TelemetryInputs<'w, 's> = (
    Query<'w, 's, &'static PlatformTelemetry>,
    (Option<Res<'w, CrossingTelemetry>>, Option<Res<'w, AdhesionNow>>),
    Option<Res<'w, ReferenceClock>>,
    Query<'w, 's, &'static WeldTelemetry>,
);

/// World (controller): this tick's set-points, after the safe-state guard, as command k, and
/// the platform controller's telemetry.
pub(crate) fn publish_command(
    mut link: NonSendMut<CtrlLink>,
    set_points: SetPointQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    (platform, (crossing, adhesion), path, weld): TelemetryInputs,
    mut timing: ResMut<LinkTiming>,
) {
    // The command first: the plant waits for it, the telemetry's readers do not (it is off
    // the state → command path, which `exec` times).
    let mut c = command_of(&set_points, &clock);
    c.sent = link.sent;
    if let Err(e) = link.command.send_copy(c) {
        safety.report(
            FaultCause::Link {
                message: format!("cannot publish command: {e:?}"),
            },
            &clock,
        );
    } else {
        link.sent += 1;
        if let Some(w) = &link.wakes {
            let _ = w.ring.notify();
        }
    }
    timing.end(clock.dt);
    if let Ok(p) = platform.single() {
        let mut t = Telemetry {
            seq: clock.tick,
            stamp_ns: stamp_ns(&clock),
            pose_d: [0.0; 3],
            error: [0.0; 3],
            twist: [0.0; 2],
            d_hat: 0.0,
            path_time: path.as_ref().map_or(clock.now(), |p| p.ticks as f64 * clock.dt()),
            margin: crossing
                .as_ref()
                .map_or_else(|| adhesion.as_ref().map_or(0.0, |a| a.margin.min()), |c| c.margin),
            crossing_phase: crossing.as_ref().map_or(0, |c| {
                let (kind, pair) = ferroclimb_core::trace::phase_code(c.phase);
                u32::from(kind) | u32::from(pair) << 8
            }),
            flags: if path.as_ref().is_some_and(|p| p.held) {
                telemetry::PAUSED
            } else {
                0
            },
            weld_phase: 0,
            reserved: 0,
            weld_s: 0.0,
            weld_error: [0.0; 2],
            torch: [0.0; 3],
            detected: [0.0; 2],
        };
        if let Some(w) = weld.iter().find_map(|w| w.0) {
            t.weld_phase = u32::from(w.phase.code()) + 1;
            t.weld_s = w.s;
            t.torch = w.tip;
            t.flags |= telemetry::WELD_TORCH;
            if w.arc {
                t.flags |= telemetry::ARC;
            }
            if let Some((lateral, standoff)) = w.estimate {
                t.weld_error = [lateral, standoff];
                t.flags |= telemetry::WELD_ESTIMATE;
            }
            if let Some((s, lateral)) = w.detected {
                t.detected = [s, lateral];
                t.flags |= telemetry::WELD_DETECTED;
            }
        }
        if let Some(s) = &p.0 {
            t.pose_d = s.reference.pose.into();
            t.error = s.step.error.into();
            t.twist = [s.step.twist.v, s.step.twist.omega];
            t.d_hat = s.d_hat_used;
            t.flags |= telemetry::STEPPED;
            if s.step.d_hat_at_bound {
                t.flags |= telemetry::D_HAT_AT_BOUND;
            }
        }
        if let Err(e) = link.telemetry.send_copy(t) {
            tracing::debug!("telemetry not published: {e:?}");
        }
    }
}

/// This tick's set-points as command k (`sent` left 0 for the caller).
pub(crate) fn command_of(set_points: &SetPointQueries, clock: &ControlClock) -> ActuatorCommand {
    let (wheels, legs, joints, magnets, arcs) = set_points;
    let mut c = ActuatorCommand::zeroed(clock.tick, stamp_ns(clock));
    for (w, cmd) in wheels.iter() {
        c.wheel_speed[w.pair.wheel_slot(w.side)] = cmd.0;
    }
    for (l, target) in legs.iter() {
        c.lift_leg_target[l.pair.slot()] = target.0;
    }
    for (m, cmd) in magnets.iter() {
        if !cmd.engaged {
            c.magnets_released |= 1 << m.pair.wheel_slot(m.side);
        }
    }
    c.arc = u32::from(arcs.iter().any(|a| a.on));
    for (j, cmd) in joints.iter() {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            match *cmd {
                ArmJointCommand::Torque(t) => c.joint_torque[i] = t,
                ArmJointCommand::Hold(q) => {
                    c.joint_hold_q[i] = q;
                    c.joint_hold_mask |= 1 << i;
                }
                ArmJointCommand::Track { q, dq } => {
                    c.joint_hold_q[i] = q;
                    c.joint_hold_dq[i] = dq;
                    c.joint_hold_mask |= 1 << i;
                }
            }
        }
    }
    c
}
