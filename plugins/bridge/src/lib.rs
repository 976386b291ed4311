//! ECS systems that join a simulator (or hardware adapter) process and a controller process
//! over iceoryx2, in lockstep or on the wall clock.
//!
//! The simulator side publishes state k in Estimate (after its backend measured in Sense) and
//! waits for command k in Actuate; the controller side waits for state k in Sense and
//! publishes command k in World (the controller's world is the link). Every wait is bounded and
//! re-checks the subscriber after every pause (iceoryx2 0.10 notifications can be lost, so none
//! are relied on); a wait that runs out latches a `StaleInput` fault, which puts the robot in
//! its safe state.
//!
//! On the wall clock ([`LinkClock::WallClock`]) the backend publishes state k at t₀ + k·dt and
//! waits for a command only until the next tick is due; `watchdog_ticks` ticks in a row without
//! a fresh command latch a `Watchdog` fault. The controller follows the backend's ticks (its
//! clock jumps to the newest state's). A `Reset` message clears the latch in every process; the
//! backend then applies only commands that answer a state published after the reset, so a
//! command produced while the fault stood is never resumed.
//!
//! Owns only the conversion between components and `ferroclimb_ipc` messages; every service
//! name and QoS comes from `ferroclimb_ipc::topics`.

use std::time::{Duration, Instant};

use bevy_ecs::{prelude::*, schedule::IntoScheduleConfigs, system::ScheduleSystem};
use ferroclimb_core::{
    ControlClock, FaultCause, Safety, Tick, TickSet,
    ecs::{App, Plugin},
    platform::{CrossingTelemetry, OperatorReset, PlatformTelemetry, ReferenceClock},
    robot::{
        ArmJoint, ArmJointCommand, ImuMeasurement, JointState, LidarRange, LiftLeg, LiftLegExtension, LiftLegTarget,
        Magnet, MagnetCommand, MagnetGap, MagnetPull, PoseMeasurement, Wheel, WheelSpeed, WheelSpeedCommand,
    },
};
use ferroclimb_ipc::{
    ActuatorCommand, Heartbeat, IpcError, OperatorCommand, Reset, RobotState, Status, Telemetry, Text, TopicSet,
    messages::{mode, operator, telemetry},
    node::{open_node, publisher, subscriber},
    topics::{COMMAND, HEARTBEAT, OPERATOR, RESET, STATE, STATUS, TELEMETRY},
};
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber, update_connections::UpdateConnections},
    prelude::*,
};

/// How the two ends of a link keep time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkClock {
    /// State k, then command k, then the simulator steps: reproducible.
    Lockstep,
    /// The backend ticks every dt on the wall clock and applies the newest fresh command.
    WallClock {
        /// Ticks in a row without a fresh command before the backend's safe state.
        watchdog_ticks: u32,
    },
}

/// How a process joins its link.
#[derive(Clone, Debug)]
pub struct LinkSettings {
    /// The longest wait for the peer's message of a tick (lockstep), or for the first message
    /// and for state (wall clock).
    pub timeout: Duration,
    /// Lockstep or wall clock.
    pub clock: LinkClock,
    /// The process's name in its status and heartbeats.
    pub process: String,
    /// Simulator only: write each tick's round trip (state sent → command received, ns) to
    /// this file at the end, for `ferroclimb bench-ipc`.
    pub round_trips: Option<std::path::PathBuf>,
}

/// Waits until `deadline` for samples with sequence number ≥ `min` and returns the newest of
/// them, early once one ≥ `want` is in. Older samples are dropped. Between polls it calls
/// `also`.
pub fn await_newest<T: Copy + std::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    seq: impl Fn(&T) -> u64,
    (min, want): (u64, u64),
    deadline: Instant,
    also: impl Fn(),
) -> Result<Option<T>, String> {
    let mut newest: Option<T> = None;
    let mut polls = 0u32;
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("{e:?}"))? {
            let value = *sample;
            if seq(&value) >= min && newest.is_none_or(|n| seq(&value) > seq(&n)) {
                newest = Some(value);
            }
        }
        let now = Instant::now();
        if newest.is_some_and(|n| seq(&n) >= want) || now >= deadline {
            return Ok(newest);
        }
        polls += 1;
        if polls < 200 {
            std::thread::yield_now();
        } else {
            also();
            std::thread::sleep((deadline - now).min(Duration::from_micros(50)));
        }
    }
}

/// The message a wait returned; without one, reports why (nothing within `timeout`: stale
/// input on `topic`; a broken link) and returns `None`.
fn received<T>(
    got: Result<Option<T>, String>,
    topic: &'static str,
    timeout: Duration,
    safety: &Safety,
    clock: &ControlClock,
) -> Option<T> {
    match got {
        Ok(Some(m)) => Some(m),
        Ok(None) => {
            let waited_ms = timeout.as_millis() as u64;
            let cause = FaultCause::StaleInput {
                topic,
                tick: clock.tick,
                waited_ms,
            };
            safety.report(cause, clock);
            None
        }
        Err(message) => {
            safety.report(FaultCause::Link { message }, clock);
            None
        }
    }
}

/// True if an operator asked for a reset since the last call.
fn reset_requested(sub: &Subscriber<ipc::Service, Reset, ()>) -> bool {
    let mut any = false;
    while let Ok(Some(r)) = sub.receive() {
        tracing::warn!(by = r.by.as_str(), "reset requested");
        any = true;
    }
    any
}

/// Waits for the message with sequence number `k`, dropping older ones; bounded by `timeout`.
/// Between polls it calls `also` (the caller's publisher delivers history to late joiners).
pub fn await_seq<T: Copy + std::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    seq: impl Fn(&T) -> u64,
    k: u64,
    timeout: Duration,
    also: impl Fn(),
) -> Result<Option<T>, String> {
    let start = Instant::now();
    let mut polls = 0u32;
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("{e:?}"))? {
            let value = *sample;
            match seq(&value).cmp(&k) {
                std::cmp::Ordering::Equal => return Ok(Some(value)),
                std::cmp::Ordering::Less => {}
                std::cmp::Ordering::Greater => return Err(format!("got tick {} while waiting for {k}", seq(&value))),
            }
        }
        if start.elapsed() >= timeout {
            return Ok(None);
        }
        polls += 1;
        // Spin briefly (the peer usually answers within microseconds), then back off.
        if polls < 200 {
            std::thread::yield_now();
        } else {
            also();
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

/// The simulator's end of the link.
struct SimLink {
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
    round_trips: Option<(std::path::PathBuf, Vec<u64>, Instant)>,
    // Kept last so the ports drop first.
    _node: Node<ipc::Service>,
}

/// The controller's end of the link.
struct CtrlLink {
    state: Subscriber<ipc::Service, RobotState, ()>,
    command: Publisher<ipc::Service, ActuatorCommand, ()>,
    reset: Subscriber<ipc::Service, Reset, ()>,
    operator: Subscriber<ipc::Service, OperatorCommand, ()>,
    telemetry: Publisher<ipc::Service, Telemetry, ()>,
    status: StatusPort,
    timeout: Duration,
    clock: LinkClock,
    _node: Node<ipc::Service>,
}

/// The simulator or hardware side: publishes state, applies commands.
pub struct SimBridgePlugin {
    /// The deployment's topics.
    pub topics: TopicSet,
    /// Lockstep wait limit.
    pub settings: LinkSettings,
}

/// The controller side: applies state, publishes commands.
pub struct CtrlBridgePlugin {
    /// The deployment's topics.
    pub topics: TopicSet,
    /// Lockstep wait limit.
    pub settings: LinkSettings,
}

/// Opens the simulator's ports (subscriber first, so no command can be missed).
fn sim_link(topics: &TopicSet, settings: &LinkSettings) -> Result<SimLink, IpcError> {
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
        round_trips,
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

fn ctrl_link(topics: &TopicSet, settings: &LinkSettings) -> Result<CtrlLink, IpcError> {
    let node = open_node(&format!("ferroclimb-{}", settings.process))?;
    let state = subscriber::<RobotState>(&node, topics, &STATE)?;
    let reset = subscriber::<Reset>(&node, topics, &RESET)?;
    let operator = subscriber::<OperatorCommand>(&node, topics, &OPERATOR)?;
    let command = publisher::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let telemetry = publisher::<Telemetry>(&node, topics, &TELEMETRY)?;
    let status = StatusPort::open(&node, topics, &settings.process)?;
    Ok(CtrlLink {
        state,
        command,
        reset,
        operator,
        telemetry,
        status,
        timeout: settings.timeout,
        clock: settings.clock,
        _node: node,
    })
}

/// Publishes the process's mode and latched fault (at the first tick and whenever it changes)
/// and a heartbeat every 100 ticks.
struct StatusPort {
    publisher: Publisher<ipc::Service, Status, ()>,
    heartbeat: Publisher<ipc::Service, Heartbeat, ()>,
    process: String,
    sent: Option<bool>,
    seq: u64,
    started: Instant,
}

/// Ticks between heartbeats.
const HEARTBEAT_TICKS: u64 = 100;

impl StatusPort {
    fn open(node: &Node<ipc::Service>, topics: &TopicSet, process: &str) -> Result<Self, IpcError> {
        Ok(Self {
            publisher: publisher::<Status>(node, topics, &STATUS)?,
            heartbeat: publisher::<Heartbeat>(node, topics, &HEARTBEAT)?,
            process: process.to_string(),
            sent: None,
            seq: 0,
            started: Instant::now(),
        })
    }

    fn update(&mut self, safety: &Safety, clock: &ControlClock) {
        if clock.tick.is_multiple_of(HEARTBEAT_TICKS) {
            // Liveness on the wall clock (monotonic since the process started).
            let beat = Heartbeat {
                seq: clock.tick / HEARTBEAT_TICKS,
                stamp_ns: self.started.elapsed().as_nanos() as u64,
                process: Text::new(&self.process),
            };
            let _ = self.heartbeat.send_copy(beat);
            // Status is sent on change only; this hands its last sample (the history) to
            // subscribers that joined since (`ferroclimb top`, `ferroclimb reset`).
            let _ = self.publisher.update_connections();
        }
        let faulted = safety.fault().is_some();
        if self.sent == Some(faulted) {
            return;
        }
        let (fault_tick, text) = safety
            .fault()
            .map_or((0, String::new()), |f| (f.tick, f.cause.to_string()));
        let status = Status {
            seq: self.seq,
            stamp_ns: stamp_ns(clock),
            mode: if faulted { mode::SAFE_HOLD } else { mode::RUNNING },
            reserved: 0,
            fault_tick,
            fault: Text::new(&text),
            process: Text::new(&self.process),
        };
        self.seq += 1;
        // Losing a status is not a fault: the next change is published again.
        if self.publisher.send_copy(status).is_ok() {
            self.sent = Some(faulted);
        }
    }
}

fn sim_status(mut link: NonSendMut<SimLink>, safety: Res<Safety>, clock: Res<ControlClock>) {
    link.status.update(&safety, &clock);
}

fn ctrl_status(mut link: NonSendMut<CtrlLink>, safety: Res<Safety>, clock: Res<ControlClock>) {
    link.status.update(&safety, &clock);
}

/// The link could not be opened.
#[derive(Resource, Debug)]
pub struct LinkError(pub String);

/// Installs an opened link and its systems, or records why it could not be opened (the
/// facade turns that into an error before the first tick).
fn install<L: 'static, M>(
    app: &mut App,
    link: Result<L, IpcError>,
    systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
) {
    match link {
        Ok(link) => {
            app.insert_non_send(link);
            app.add_systems(Tick, systems);
        }
        Err(e) => {
            app.insert_resource(LinkError(e.to_string()));
        }
    }
}

impl Plugin for SimBridgePlugin {
    fn build(&self, app: &mut App) {
        let systems = (
            publish_state.in_set(TickSet::Estimate),
            apply_command.in_set(TickSet::Actuate),
            sim_status.in_set(TickSet::Record),
        );
        install(app, sim_link(&self.topics, &self.settings), systems);
    }
}

impl Plugin for CtrlBridgePlugin {
    fn build(&self, app: &mut App) {
        let systems = (
            apply_state.in_set(TickSet::Sense),
            publish_command.in_set(TickSet::World),
            ctrl_status.in_set(TickSet::Record),
        );
        install(app, ctrl_link(&self.topics, &self.settings), systems);
    }
}

type StateQueries<'w, 's> = (
    Query<'w, 's, &'static PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static WheelSpeed)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetGap, Option<&'static MagnetPull>)>,
    Query<'w, 's, (&'static ArmJoint, &'static JointState)>,
    Query<'w, 's, &'static LidarRange>,
    Query<'w, 's, &'static ImuMeasurement>,
);

fn stamp_ns(clock: &ControlClock) -> u64 {
    (clock.now() * 1e9).round() as u64
}

/// Estimate (simulator): the measurements of tick k as `RobotState` k.
fn publish_state(
    mut link: NonSendMut<SimLink>,
    (poses, wheels, legs, magnets, joints, lidars, imus): StateQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let mut s = RobotState::zeroed(clock.tick, stamp_ns(&clock));
    if let Ok(p) = poses.single() {
        s.pose = p.0.into();
    }
    for (w, speed) in &wheels {
        s.wheel_speed[w.pair.wheel_slot(w.side)] = speed.0;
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
        sleep_until(t0 + Duration::from_secs_f64(clock.tick as f64 * clock.dt));
    }
    if let Some((_, _, sent)) = &mut link.round_trips {
        *sent = Instant::now();
    }
    if let Err(e) = link.state.send_copy(s) {
        safety.report(
            FaultCause::Link {
                message: format!("cannot publish state: {e:?}"),
            },
            &clock,
        );
    }
}

/// Sleeps until `at`: the scheduler's sleep for most of it, then yields (sleep overshoots by
/// tens of µs).
fn sleep_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(200) {
            std::thread::sleep(left - Duration::from_micros(150));
        } else {
            std::thread::yield_now();
        }
    }
}

/// Actuate (simulator): takes a reset, then waits for command k and applies it. In lockstep a
/// missing command is a stale-input fault; on the wall clock the wait ends when the next tick
/// is due, and `watchdog_ticks` such ticks in a row are a watchdog fault.
fn apply_command(
    mut link: NonSendMut<SimLink>,
    mut wheels: Query<(&Wheel, &mut WheelSpeedCommand)>,
    mut legs: Query<(&LiftLeg, &mut LiftLegTarget)>,
    (mut joints, mut magnets): JointAndMagnetCommands,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let k = clock.tick;
    if reset_requested(&link.reset) {
        // The latch clears at this tick's guard; command k may have been produced before the
        // controller saw the reset, so only commands of later ticks are fresh.
        safety.request_reset();
        link.reset_at = Some(k);
        link.missed = 0;
    }
    let link = &mut *link;
    let publisher = &link.state;
    let also = || {
        let _ = publisher.update_connections();
    };
    let c = match link.clock {
        LinkClock::Lockstep => {
            if safety.is_faulted() {
                return;
            }
            let got = await_seq(&link.command, |c: &ActuatorCommand| c.seq, k, link.timeout, also);
            let Some(c) = received(got, COMMAND.name, link.timeout, &safety, &clock) else {
                return;
            };
            c
        }
        LinkClock::WallClock { watchdog_ticks } => {
            let due = link.t0.map_or(Instant::now() + link.timeout, |t0| {
                t0 + Duration::from_secs_f64((k + 1) as f64 * clock.dt)
            });
            let min = [link.last_applied, link.reset_at]
                .into_iter()
                .flatten()
                .max()
                .map_or(0, |s| s + 1);
            let got = await_newest(&link.command, |c: &ActuatorCommand| c.seq, (min, k), due, also);
            if link.t0.is_none() {
                // The clock starts with the first command (or when the controller is late).
                link.t0 = Some(Instant::now() - Duration::from_secs_f64(k as f64 * clock.dt));
            }
            match got {
                Ok(Some(c)) => {
                    link.missed = 0;
                    link.last_applied = Some(c.seq);
                    if safety.is_faulted() {
                        return;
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
                            &clock,
                        );
                    } else if link.missed >= watchdog_ticks {
                        safety.report(
                            FaultCause::Watchdog {
                                ticks: link.missed,
                                last_command: link.last_applied,
                            },
                            &clock,
                        );
                    }
                    return;
                }
                Err(message) => {
                    safety.report(FaultCause::Link { message }, &clock);
                    return;
                }
            }
        }
    };
    if let Some((_, times, sent)) = &mut link.round_trips {
        times.push(sent.elapsed().as_nanos() as u64);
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
            *cmd = if c.joint_hold_mask & (1 << i) != 0 {
                ArmJointCommand::Hold(c.joint_hold_q[i])
            } else {
                ArmJointCommand::Torque(c.joint_torque[i])
            };
        }
    }
}

type MeasuredQueries<'w, 's> = (
    Query<'w, 's, &'static mut PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static mut WheelSpeed)>,
    Query<'w, 's, (&'static LiftLeg, &'static mut LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static mut MagnetGap, Option<&'static mut MagnetPull>)>,
    Query<'w, 's, (&'static ArmJoint, &'static mut JointState)>,
    Query<'w, 's, &'static mut LidarRange>,
    Query<'w, 's, &'static mut ImuMeasurement>,
);

/// Sense (controller): takes a reset, then waits for state k and writes it into the
/// measurement components. On the wall clock it takes the newest state and its clock jumps to
/// that state's tick.
fn apply_state(
    link: NonSend<CtrlLink>,
    (mut poses, mut wheels, mut legs, mut magnets, mut joints, mut lidars, mut imus): MeasuredQueries,
    mut clock: ResMut<ControlClock>,
    safety: Res<Safety>,
    (operator, mut path): (Option<ResMut<OperatorReset>>, Option<ResMut<ReferenceClock>>),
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
    let k = clock.tick;
    let got = match link.clock {
        LinkClock::Lockstep => await_seq(&link.state, |s: &RobotState| s.seq, k, link.timeout, || {}),
        LinkClock::WallClock { .. } => await_newest(
            &link.state,
            |s: &RobotState| s.seq,
            (k, k),
            Instant::now() + link.timeout,
            || {},
        ),
    };
    let Some(s) = received(got, STATE.name, link.timeout, &safety, &clock) else {
        return;
    };
    clock.tick = s.seq;
    for mut p in &mut poses {
        p.0 = s.pose.into();
    }
    for (w, mut speed) in &mut wheels {
        speed.0 = s.wheel_speed[w.pair.wheel_slot(w.side)];
    }
    for (l, mut ext) in &mut legs {
        ext.0 = s.lift_leg_extension[l.pair.slot()];
    }
    for (m, mut gap, pull) in &mut magnets {
        gap.0 = s.magnet_gap[m.pair.wheel_slot(m.side)];
        if let Some(mut pull) = pull {
            pull.0 = s.magnet_pull[m.pair.wheel_slot(m.side)];
        }
    }
    for mut range in &mut lidars {
        range.0 = (s.lidar_valid == 1).then_some(s.lidar_range);
    }
    if s.imu_valid == 1 {
        for mut imu in &mut imus {
            imu.gyro.copy_from_slice(&s.imu[..3]);
            imu.accel.copy_from_slice(&s.imu[3..]);
        }
    }
    for (j, mut state) in &mut joints {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            *state = JointState {
                q: s.joint_q[i],
                dq: s.joint_dq[i],
            };
        }
    }
}

type JointAndMagnetCommands<'w, 's> = (
    Query<'w, 's, (&'static ArmJoint, &'static mut ArmJointCommand)>,
    Query<'w, 's, (&'static Magnet, &'static mut MagnetCommand)>,
);

type SetPointQueries<'w, 's> = (
    Query<'w, 's, (&'static Wheel, &'static WheelSpeedCommand)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegTarget)>,
    Query<'w, 's, (&'static ArmJoint, &'static ArmJointCommand)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetCommand)>,
);

type TelemetryInputs<'w, 's> = (
    Query<'w, 's, &'static PlatformTelemetry>,
    Option<Res<'w, CrossingTelemetry>>,
    Option<Res<'w, ReferenceClock>>,
);

/// World (controller): this tick's set-points, after the safe-state guard, as command k, and
/// the platform controller's telemetry.
fn publish_command(
    link: NonSend<CtrlLink>,
    (wheels, legs, joints, magnets): SetPointQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    (platform, crossing, path): TelemetryInputs,
) {
    if let Ok(p) = platform.single() {
        let mut t = Telemetry {
            seq: clock.tick,
            stamp_ns: stamp_ns(&clock),
            pose_d: [0.0; 3],
            error: [0.0; 3],
            twist: [0.0; 2],
            d_hat: 0.0,
            path_time: path.as_ref().map_or(clock.now(), |p| p.ticks as f64 * clock.dt()),
            margin: crossing.as_ref().map_or(0.0, |c| c.margin),
            crossing_phase: crossing.as_ref().map_or(0, |c| {
                let (kind, pair) = ferroclimb_core::trace::phase_code(c.phase);
                u32::from(kind) | u32::from(pair) << 8
            }),
            flags: if path.as_ref().is_some_and(|p| p.held) {
                telemetry::PAUSED
            } else {
                0
            },
        };
        if let Some(s) = &p.0 {
            t.pose_d = s.reference.pose.into();
            t.error = s.step.error.into();
            t.twist = [s.step.twist.v, s.step.twist.omega];
            t.d_hat = s.d_hat_used;
            t.flags |= telemetry::STEPPED;
        }
        if let Err(e) = link.telemetry.send_copy(t) {
            tracing::debug!("telemetry not published: {e:?}");
        }
    }
    let mut c = ActuatorCommand::zeroed(clock.tick, stamp_ns(&clock));
    for (w, cmd) in &wheels {
        c.wheel_speed[w.pair.wheel_slot(w.side)] = cmd.0;
    }
    for (l, target) in &legs {
        c.lift_leg_target[l.pair.slot()] = target.0;
    }
    for (m, cmd) in &magnets {
        if !cmd.engaged {
            c.magnets_released |= 1 << m.pair.wheel_slot(m.side);
        }
    }
    for (j, cmd) in &joints {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            match *cmd {
                ArmJointCommand::Torque(t) => c.joint_torque[i] = t,
                ArmJointCommand::Hold(q) => {
                    c.joint_hold_q[i] = q;
                    c.joint_hold_mask |= 1 << i;
                }
            }
        }
    }
    if let Err(e) = link.command.send_copy(c) {
        safety.report(
            FaultCause::Link {
                message: format!("cannot publish command: {e:?}"),
            },
            &clock,
        );
    }
}
