//! The simulator's (or hardware adapter's) end of the link: publishes state k in Estimate,
//! takes command k in Actuate.

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use ferroclimb_core::{
    ControlClock, FaultCause, Safety,
    robot::{
        ArmJoint, ArmJointCommand, ImuMeasurement, JointState, LidarRange, LiftLeg, LiftLegExtension, LiftLegTarget,
        Magnet, MagnetCommand, MagnetGap, MagnetPull, PoseMeasurement, Wheel, WheelContact, WheelSpeed,
        WheelSpeedCommand,
    },
    weld::ArcCommand,
};
use ferroclimb_ipc::{
    ActuatorCommand, IpcError, Reset, RobotState, TopicSet,
    node::{listener, notifier, open_node, publisher, subscriber},
    topics::{COMMAND, LOG_WINDOW, RESET, STATE},
};
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber, update_connections::UpdateConnections},
    prelude::*,
};

use ferroclimb_realtime::usage::ThreadUsage;

use crate::{
    LateCause, LinkClock, LinkSettings, LinkTiming, Watchdog,
    log_gate::LogGate,
    stamp_ns,
    status::StatusPort,
    wait::{Wakes, await_newest, await_seq, received, reset_requested, sleep_until},
};

/// How many late states a simulator tells one by one in its log (all are counted).
const LATE_TOLD: u64 = 20;

/// The simulator's end of the link.
pub(crate) struct SimLink {
    state: Publisher<ipc::Service, RobotState, ()>,
    command: Subscriber<ipc::Service, ActuatorCommand, ()>,
    reset: Subscriber<ipc::Service, Reset, ()>,
    status: StatusPort,
    timeout: Duration,
    clock: LinkClock,
    /// Wall clock: when tick 0 was due (set when the first command arrives).
    t0: Option<Instant>,
    /// The tick whose command was applied last.
    last_applied: Option<u64>,
    /// The tick of the last reset: only commands answering later states are fresh.
    reset_at: Option<u64>,
    /// Ticks in a row without a fresh command (wall clock).
    missed: u32,
    /// When the last fresh command came (or the reset, or, before any command, the first
    /// state): the controller's silence is counted from it, this process's own stalls left
    /// out (`leave_out_own_stall`), so a watchdog in time holds the robot within its time of
    /// the controller's last word, wherever in a period the controller died.
    fresh_at: Option<Instant>,
    /// Wall clock: up to when this process's own stalls have been left out of the silence.
    discounted_to: Option<Instant>,
    round_trips: Option<(std::path::PathBuf, Vec<u64>, Instant)>,
    /// Lockstep with a logger: the logger's progress, which state k waits for.
    log_gate: Option<LogGate>,
    /// Wall clock: the state's wake-up for the controller, and the command's for this process.
    wakes: Option<Wakes>,
    /// The command applied in the last tick (`RobotState::applied`).
    applied: u64,
    /// Wall clock: the thread's counters when the last state went out, and how long after its
    /// deadline the last command wait returned — what explains a late state.
    usage: ThreadUsage,
    wait_overshoot: Duration,
    caught_up: bool,
    // Kept last so the ports drop first.
    _node: Node<ipc::Service>,
}

/// Opens the simulator's ports (subscriber first, so no command can be missed).
pub(crate) fn sim_link(topics: &TopicSet, settings: &LinkSettings) -> Result<SimLink, IpcError> {
    let timeout = settings.timeout;
    let round_trips = settings
        .round_trips
        .clone()
        .map(|p| (p, Vec::with_capacity(1 << 16), Instant::now()));
    let node = open_node(&format!("ferroclimb-{}", settings.process))?;
    let command = subscriber::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let reset = subscriber::<Reset>(&node, topics, &RESET)?;
    let state = publisher::<RobotState>(&node, topics, &STATE)?;
    let status = StatusPort::open(&node, topics, &settings.process)?;
    let log_gate = match settings.clock {
        LinkClock::Lockstep if settings.wait_for_logger => Some(LogGate::open(&node, topics)?),
        _ => None,
    };
    let wakes = match settings.clock {
        LinkClock::WallClock { .. } => Some(Wakes {
            ring: notifier(&node, topics, &STATE)?,
            wait: listener(&node, topics, &COMMAND)?,
        }),
        LinkClock::Lockstep => None,
    };
    Ok(SimLink {
        state,
        command,
        reset,
        status,
        timeout,
        clock: settings.clock,
        t0: None,
        last_applied: None,
        reset_at: None,
        missed: 0,
        fresh_at: None,
        discounted_to: None,
        round_trips,
        log_gate,
        wakes,
        applied: ferroclimb_ipc::messages::NONE_APPLIED,
        usage: ThreadUsage::now(),
        wait_overshoot: Duration::ZERO,
        caught_up: false,
        _node: node,
    })
}

impl Drop for SimLink {
    fn drop(&mut self) {
        if let Some((path, times, _)) = &self.round_trips {
            let text: String = times.iter().map(|t| format!("{t}\n")).collect();
            if let Err(e) = std::fs::write(path, text) {
                tracing::error!(path = %path.display(), error = %e, "cannot write the round trips");
            }
        }
    }
}

pub(crate) fn sim_status(
    mut link: NonSendMut<SimLink>,
    safety: Res<Safety>,
    clock: Res<ControlClock>,
    timing: Res<LinkTiming>,
) {
    link.status.update(&safety, &clock, &timing);
}

type StateQueries<'w, 's> = (
    Query<'w, 's, &'static PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static WheelSpeed, Option<&'static WheelContact>)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetGap, Option<&'static MagnetPull>)>,
    Query<'w, 's, (&'static ArmJoint, &'static JointState)>,
    Query<'w, 's, &'static LidarRange>,
    Query<'w, 's, &'static ImuMeasurement>,
);

/// Estimate (simulator): the measurements of tick k as `RobotState` k.
pub(crate) fn publish_state(
    mut link: NonSendMut<SimLink>,
    (poses, wheels, legs, magnets, joints, lidars, imus): StateQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    mut timing: ResMut<LinkTiming>,
) {
    // The backend's work since the last command came: the world's step and this tick's
    // readings.
    let work = timing.end(clock.dt).unwrap_or_default();
    let mut s = RobotState::zeroed(clock.tick, stamp_ns(&clock));
    s.applied = link.applied;
    if let Ok(p) = poses.single() {
        s.pose = p.0.into();
    }
    for (w, speed, grip) in &wheels {
        s.wheel_speed[w.pair.wheel_slot(w.side)] = speed.0;
        let contact = grip.copied().unwrap_or(WheelContact::UNKNOWN);
        s.wheel_load[w.pair.wheel_slot(w.side)] = contact.load;
        s.wheel_grip[w.pair.wheel_slot(w.side)] = contact.grip;
    }
    for (l, ext) in &legs {
        s.lift_leg_extension[l.pair.slot()] = ext.0;
    }
    for (m, gap, pull) in &magnets {
        s.magnet_gap[m.pair.wheel_slot(m.side)] = gap.0;
        s.magnet_pull[m.pair.wheel_slot(m.side)] = pull.map_or(0.0, |p| p.0);
    }
    if let Some(range) = lidars.iter().find_map(|l| l.0) {
        s.lidar_range = range;
        s.lidar_valid = 1;
    }
    if let Some(imu) = imus.iter().next() {
        s.imu[..3].copy_from_slice(&imu.gyro);
        s.imu[3..].copy_from_slice(&imu.accel);
        s.imu_valid = 1;
    }
    for (j, state) in &joints {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            s.joint_q[i] = state.q;
            s.joint_dq[i] = state.dq;
        }
    }
    if let (LinkClock::WallClock { .. }, Some(t0)) = (link.clock, link.t0) {
        let due = t0 + Duration::from_secs_f64(clock.tick as f64 * clock.dt);
        let ready_after = Instant::now().saturating_duration_since(due);
        sleep_until(due);
        let late = due.elapsed();
        leave_out_own_stall(&mut link, due + Duration::from_secs_f64(clock.dt));
        timing.late.set_deadline((clock.dt * 1e9) as u64);
        timing.late.record(late.as_nanos() as u64);
        let usage = ThreadUsage::now();
        if late.as_secs_f64() > clock.dt {
            let during = usage.since(&link.usage);
            let cause = LateCause::of(&during, ready_after, (link.wait_overshoot, link.caught_up), work);
            timing.late_causes.count(cause);
            // The first few are told one by one; all are counted (`timing.json`).
            if timing.late_causes.total() <= LATE_TOLD {
                tracing::warn!(
                    tick = clock.tick,
                    late_us = late.as_micros() as u64,
                    cause = cause.name(),
                    ready_after_us = ready_after.as_micros() as u64,
                    command_wait_overshoot_us = link.wait_overshoot.as_micros() as u64,
                    caught_up = link.caught_up,
                    work_us = work.as_micros() as u64,
                    preemptions = during.involuntary_switches,
                    page_faults = during.faults(),
                    "state published more than a period late"
                );
            }
        }
        link.usage = usage;
    }
    // A stalled logger is let go well before the controller's own wait for this state runs out.
    let stall = link.timeout / 4;
    if let Some(gate) = &mut link.log_gate {
        gate.before_state(clock.tick, LOG_WINDOW, stall);
    }
    if let Some((_, _, sent)) = &mut link.round_trips {
        *sent = Instant::now();
    }
    link.fresh_at.get_or_insert_with(Instant::now);
    if let Err(e) = link.state.send_copy(s) {
        safety.report(
            FaultCause::Link {
                message: format!("cannot publish state: {e:?}"),
            },
            &clock,
        );
    } else if let Some(w) = &link.wakes {
        // A lost ring costs the controller one bounded wait, never the state.
        let _ = w.ring.notify();
    }
}

/// Leaves this process's own stall out of the time the controller has had to answer: a tick
/// begun more than a period late (`from` is its due time plus a period) means this process did
/// not run from `from` until now — the whole machine stalled, say, and the controller with it —
/// so that span is not silence the watchdog may blame on the controller. Each span of wall time
/// is left out once, however many late ticks follow it while the process catches up.
fn leave_out_own_stall(link: &mut SimLink, from: Instant) {
    let now = Instant::now();
    let from = link.discounted_to.map_or(from, |d| d.max(from));
    if now <= from {
        return;
    }
    if let Some(since) = &mut link.fresh_at {
        *since = (*since + (now - from)).min(now);
    }
    link.discounted_to = Some(now);
}

type SetPoints<'w, 's> = (
    Query<'w, 's, (&'static Wheel, &'static mut WheelSpeedCommand)>,
    Query<'w, 's, (&'static LiftLeg, &'static mut LiftLegTarget)>,
    Query<'w, 's, (&'static ArmJoint, &'static mut ArmJointCommand)>,
    Query<'w, 's, (&'static Magnet, &'static mut MagnetCommand)>,
    Query<'w, 's, &'static mut ArcCommand>,
);

/// Actuate (simulator): takes a reset, then waits for command k and applies it to the
/// set-points.
pub(crate) fn apply_command(
    mut link: NonSendMut<SimLink>,
    set_points: SetPoints,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    mut timing: ResMut<LinkTiming>,
) {
    let taken = take_command(&mut link, &clock, &safety);
    link.applied = taken.map_or(ferroclimb_ipc::messages::NONE_APPLIED, |c| c.seq);
    if let Some(c) = taken {
        timing.start();
        if let Some((_, times, sent)) = &mut link.round_trips {
            times.push(sent.elapsed().as_nanos() as u64);
        }
        apply(&c, set_points);
    }
}

/// Takes a reset, then waits for command k: the command to apply, or `None` (a fault stands,
/// or none came). In lockstep a missing command is a stale-input fault; on the wall clock the
/// wait ends when the next tick is due, and the watchdog (so many such ticks in a row, or so
/// long without a fresh command) is a fault.
fn take_command(link: &mut SimLink, clock: &ControlClock, safety: &Safety) -> Option<ActuatorCommand> {
    let k = clock.tick;
    if reset_requested(&link.reset) {
        // The latch clears at this tick's guard; command k may have been produced before the
        // controller saw the reset, so only commands of later ticks are fresh.
        safety.request_reset();
        link.reset_at = Some(k);
        link.missed = 0;
        link.fresh_at = Some(Instant::now());
    }
    let publisher = &link.state;
    let also = || {
        let _ = publisher.update_connections();
    };
    let c = match link.clock {
        LinkClock::Lockstep => {
            if safety.is_faulted() {
                return None;
            }
            let got = await_seq(&link.command, |c: &ActuatorCommand| c.seq, k, link.timeout, also);
            received(got, COMMAND.name, link.timeout, safety, clock)?
        }
        LinkClock::WallClock { watchdog } => {
            let due = link.t0.map_or(Instant::now() + link.timeout, |t0| {
                t0 + Duration::from_secs_f64((k + 1) as f64 * clock.dt)
            });
            let min = [link.last_applied, link.reset_at]
                .into_iter()
                .flatten()
                .max()
                .map_or(0, |s| s + 1);
            let wake = link.wakes.as_ref().map(|w| &w.wait);
            let began = Instant::now();
            let got = await_newest(&link.command, |c: &ActuatorCommand| c.seq, (min, k), due, wake, also);
            // Measured from when the wait could first end: a wait begun after its deadline (the
            // backend catching up) did not overshoot.
            link.wait_overshoot = Instant::now().saturating_duration_since(due.max(began));
            link.caught_up = began >= due;
            // Woken more than a period after the wait's end: this process (the machine) stalled.
            leave_out_own_stall(link, due + Duration::from_secs_f64(clock.dt));
            if link.t0.is_none() {
                // The clock starts with the first command (or when the controller is late).
                link.t0 = Some(Instant::now() - Duration::from_secs_f64(k as f64 * clock.dt));
            }
            match got {
                Ok(Some(c)) => {
                    link.missed = 0;
                    link.last_applied = Some(c.seq);
                    link.fresh_at = Some(Instant::now());
                    if safety.is_faulted() {
                        return None;
                    }
                    c
                }
                Ok(None) => {
                    link.missed += 1;
                    if link.last_applied.is_none() && link.reset_at.is_none() {
                        let waited_ms = link.timeout.as_millis() as u64;
                        safety.report(
                            FaultCause::StaleInput {
                                topic: COMMAND.name,
                                tick: k,
                                waited_ms,
                            },
                            clock,
                        );
                    } else {
                        let waited = link.fresh_at.map(|t| t.elapsed());
                        // Decided at the end of each period's wait, two periods ahead: the
                        // safe state this tick writes, and the state that reports it a period
                        // later, both come within the limit of the last command.
                        let period = Duration::from_secs_f64(clock.dt);
                        let (trips, waited_ms) = match watchdog {
                            Watchdog::Ticks(n) => (link.missed >= n, None),
                            Watchdog::Time(limit) => (
                                waited.is_some_and(|w| w + 2 * period >= limit),
                                waited.map(|w| w.as_millis() as u64),
                            ),
                        };
                        if trips {
                            safety.report(
                                FaultCause::Watchdog {
                                    ticks: link.missed,
                                    waited_ms,
                                    last_command: link.last_applied,
                                },
                                clock,
                            );
                        }
                    }
                    return None;
                }
                Err(message) => {
                    safety.report(FaultCause::Link { message }, clock);
                    return None;
                }
            }
        }
    };
    Some(c)
}

/// Writes command `c` into the set-point components.
fn apply(c: &ActuatorCommand, (mut wheels, mut legs, mut joints, mut magnets, mut arcs): SetPoints) {
    // A backend that drives an arc (the hardware's power source) has its set-point here.
    for mut arc in &mut arcs {
        arc.on = c.arc != 0;
    }
    for (w, mut cmd) in &mut wheels {
        cmd.0 = c.wheel_speed[w.pair.wheel_slot(w.side)];
    }
    for (l, mut target) in &mut legs {
        target.0 = c.lift_leg_target[l.pair.slot()];
    }
    for (m, mut cmd) in &mut magnets {
        cmd.engaged = c.magnets_released & (1 << m.pair.wheel_slot(m.side)) == 0;
    }
    for (j, mut cmd) in &mut joints {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            *cmd = if c.joint_hold_mask & (1 << i) == 0 {
                ArmJointCommand::Torque(c.joint_torque[i])
            } else if c.joint_hold_dq[i] == 0.0 {
                // A position moving at no rate is a hold (the same loop either way).
                ArmJointCommand::Hold(c.joint_hold_q[i])
            } else {
                ArmJointCommand::Track {
                    q: c.joint_hold_q[i],
                    dq: c.joint_hold_dq[i],
                }
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use bevy_ecs::system::RunSystemOnce;

    use super::*;

    #[test]
    fn a_commands_arc_reaches_the_backends_arc_set_point() {
        let mut world = World::new();
        let arc = world.spawn(ArcCommand::default()).id();
        for (word, on) in [(1, true), (0, false)] {
            let c = ActuatorCommand {
                arc: word,
                ..ActuatorCommand::zeroed(0, 0)
            };
            world
                .run_system_once(move |set_points: SetPoints| apply(&c, set_points))
                .unwrap();
            assert_eq!(world.get::<ArcCommand>(arc).unwrap().on, on, "arc word {word}");
        }
    }

    /// What the controller tells each joint's drive — a torque, a held position, a position
    /// moving at a rate — is what the simulator's drive is told.
    #[test]
    fn a_joints_drive_command_crosses_as_itself() {
        use ferroclimb_core::robot::JointKind;
        let sent = [
            ArmJointCommand::Track { q: 0.5, dq: -0.2 },
            ArmJointCommand::Hold(0.3),
            ArmJointCommand::Torque(2.0),
            ArmJointCommand::Track { q: -0.1, dq: 1e-3 },
            ArmJointCommand::Hold(-0.7),
        ];
        let joints = |world: &mut World, commands: [ArmJointCommand; 5]| {
            (1..=5u8)
                .zip(commands)
                .map(|(index, cmd)| {
                    let joint = ArmJoint {
                        index,
                        kind: JointKind::Rotary,
                        limits: [-3.0, 3.0],
                        link_length: 0.1,
                        link_mass: 1.0,
                    };
                    world.spawn((joint, cmd)).id()
                })
                .collect::<Vec<_>>()
        };
        let mut controller = World::new();
        controller.insert_resource(ControlClock::new(1e-3));
        joints(&mut controller, sent);
        let c = controller
            .run_system_once(|set_points: crate::ctrl::SetPointQueries, clock: Res<ControlClock>| {
                crate::ctrl::command_of(&set_points, &clock)
            })
            .unwrap();
        let mut simulator = World::new();
        let ids = joints(&mut simulator, [ArmJointCommand::Torque(0.0); 5]);
        simulator
            .run_system_once(move |set_points: SetPoints| apply(&c, set_points))
            .unwrap();
        for (id, want) in ids.into_iter().zip(sent) {
            assert_eq!(simulator.get::<ArmJointCommand>(id), Some(&want));
        }
    }
}
