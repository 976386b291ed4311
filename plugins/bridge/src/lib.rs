//! ECS systems that join a simulator (or hardware adapter) process and a controller process
//! over iceoryx2, in lockstep.
//!
//! The simulator side publishes state k in Estimate (after its backend measured in Sense) and
//! waits for command k in Actuate; the controller side waits for state k in Sense and
//! publishes command k in World (the controller's world is the link). Every wait is bounded and
//! re-checks the subscriber after every pause (iceoryx2 0.10 notifications can be lost, so none
//! are relied on); a wait that runs out latches a `StaleInput` fault, which puts the robot in
//! its safe state.
//!
//! Owns only the conversion between components and `ferroclimb_ipc` messages; every service
//! name and QoS comes from `ferroclimb_ipc::topics`.

use std::time::{Duration, Instant};

use bevy_ecs::{prelude::*, schedule::IntoScheduleConfigs, system::ScheduleSystem};
use ferroclimb_core::{
    ControlClock, FaultCause, Safety, Tick, TickSet,
    ecs::{App, Plugin},
    robot::{
        ArmJoint, ArmJointCommand, JointState, LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetGap,
        PoseMeasurement, Side, Wheel, WheelPair, WheelSpeed, WheelSpeedCommand,
    },
};
use ferroclimb_ipc::{
    ActuatorCommand, Heartbeat, IpcError, RobotState, Status, Text, TopicSet,
    messages::mode,
    node::{open_node, publisher, subscriber},
    topics::{COMMAND, HEARTBEAT, STATE, STATUS},
};
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber, update_connections::UpdateConnections},
    prelude::*,
};

/// Index of a wheel or magnet in the messages' per-wheel arrays.
fn wheel_index(pair: WheelPair, side: Side) -> usize {
    let p = match pair {
        WheelPair::Front => 0,
        WheelPair::Middle => 1,
        WheelPair::Rear => 2,
    };
    2 * p + usize::from(side == Side::Right)
}

fn leg_index(pair: WheelPair) -> usize {
    wheel_index(pair, Side::Left) / 2
}

/// How long a lockstep wait may last before the input counts as stale.
#[derive(Clone, Debug)]
pub struct LinkSettings {
    /// The longest wait for the peer's message of a tick.
    pub timeout: Duration,
    /// Simulator only: write each tick's round trip (state sent → command received, ns) to
    /// this file at the end, for `ferroclimb bench-ipc`.
    pub round_trips: Option<std::path::PathBuf>,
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
    status: StatusPort,
    timeout: Duration,
    round_trips: Option<(std::path::PathBuf, Vec<u64>, Instant)>,
    // Kept last so the ports drop first.
    _node: Node<ipc::Service>,
}

/// The controller's end of the link.
struct CtrlLink {
    state: Subscriber<ipc::Service, RobotState, ()>,
    command: Publisher<ipc::Service, ActuatorCommand, ()>,
    status: StatusPort,
    timeout: Duration,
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
    let node = open_node("ferroclimb-sim")?;
    let command = subscriber::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let state = publisher::<RobotState>(&node, topics, &STATE)?;
    let status = StatusPort::open(&node, topics, "sim")?;
    Ok(SimLink {
        state,
        command,
        status,
        timeout,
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

fn ctrl_link(topics: &TopicSet, timeout: Duration) -> Result<CtrlLink, IpcError> {
    let node = open_node("ferroclimb-ctrl")?;
    let state = subscriber::<RobotState>(&node, topics, &STATE)?;
    let command = publisher::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let status = StatusPort::open(&node, topics, "ctrl")?;
    Ok(CtrlLink {
        state,
        command,
        status,
        timeout,
        _node: node,
    })
}

/// Publishes the process's mode and latched fault (at the first tick and whenever it changes)
/// and a heartbeat every 100 ticks.
struct StatusPort {
    publisher: Publisher<ipc::Service, Status, ()>,
    heartbeat: Publisher<ipc::Service, Heartbeat, ()>,
    process: &'static str,
    sent: Option<bool>,
    seq: u64,
    started: Instant,
}

/// Ticks between heartbeats.
const HEARTBEAT_TICKS: u64 = 100;

impl StatusPort {
    fn open(node: &Node<ipc::Service>, topics: &TopicSet, process: &'static str) -> Result<Self, IpcError> {
        Ok(Self {
            publisher: publisher::<Status>(node, topics, &STATUS)?,
            heartbeat: publisher::<Heartbeat>(node, topics, &HEARTBEAT)?,
            process,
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
                process: Text::new(self.process),
            };
            let _ = self.heartbeat.send_copy(beat);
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
            process: Text::new(self.process),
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
        install(app, ctrl_link(&self.topics, self.settings.timeout), systems);
    }
}

type StateQueries<'w, 's> = (
    Query<'w, 's, &'static PoseMeasurement>,
    Query<'w, 's, (&'static Wheel, &'static WheelSpeed)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegExtension)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetGap)>,
    Query<'w, 's, (&'static ArmJoint, &'static JointState)>,
);

fn stamp_ns(clock: &ControlClock) -> u64 {
    (clock.now() * 1e9).round() as u64
}

/// Estimate (simulator): the measurements of tick k as `RobotState` k.
fn publish_state(
    mut link: NonSendMut<SimLink>,
    (poses, wheels, legs, magnets, joints): StateQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let mut s = RobotState::zeroed(clock.tick, stamp_ns(&clock));
    if let Ok(p) = poses.single() {
        s.pose = p.0.into();
    }
    for (w, speed) in &wheels {
        s.wheel_speed[wheel_index(w.pair, w.side)] = speed.0;
    }
    for (l, ext) in &legs {
        s.lift_leg_extension[leg_index(l.pair)] = ext.0;
    }
    for (m, gap) in &magnets {
        s.magnet_gap[wheel_index(m.pair, m.side)] = gap.0;
    }
    for (j, state) in &joints {
        if let Some(i) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            s.joint_q[i] = state.q;
            s.joint_dq[i] = state.dq;
        }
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

/// Actuate (simulator): waits for command k and applies it; without one, a stale-input fault.
fn apply_command(
    mut link: NonSendMut<SimLink>,
    mut wheels: Query<(&Wheel, &mut WheelSpeedCommand)>,
    mut legs: Query<(&LiftLeg, &mut LiftLegTarget)>,
    mut joints: Query<(&ArmJoint, &mut ArmJointCommand)>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    if safety.is_faulted() {
        return;
    }
    let k = clock.tick;
    let publisher = &link.state;
    let got = await_seq(
        &link.command,
        |c: &ActuatorCommand| c.seq,
        k,
        link.timeout,
        || {
            let _ = publisher.update_connections();
        },
    );
    let c = match got {
        Ok(Some(c)) => {
            if let Some((_, times, sent)) = &mut link.round_trips {
                times.push(sent.elapsed().as_nanos() as u64);
            }
            c
        }
        Ok(None) => {
            let waited_ms = link.timeout.as_millis() as u64;
            safety.report(
                FaultCause::StaleInput {
                    topic: COMMAND.name,
                    tick: k,
                    waited_ms,
                },
                &clock,
            );
            return;
        }
        Err(message) => {
            safety.report(FaultCause::Link { message }, &clock);
            return;
        }
    };
    for (w, mut cmd) in &mut wheels {
        cmd.0 = c.wheel_speed[wheel_index(w.pair, w.side)];
    }
    for (l, mut target) in &mut legs {
        target.0 = c.lift_leg_target[leg_index(l.pair)];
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
    Query<'w, 's, (&'static Magnet, &'static mut MagnetGap)>,
    Query<'w, 's, (&'static ArmJoint, &'static mut JointState)>,
);

/// Sense (controller): waits for state k and writes it into the measurement components.
fn apply_state(
    link: NonSend<CtrlLink>,
    (mut poses, mut wheels, mut legs, mut magnets, mut joints): MeasuredQueries,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let k = clock.tick;
    let s = match await_seq(&link.state, |s: &RobotState| s.seq, k, link.timeout, || {}) {
        Ok(Some(s)) => s,
        Ok(None) => {
            let waited_ms = link.timeout.as_millis() as u64;
            safety.report(
                FaultCause::StaleInput {
                    topic: STATE.name,
                    tick: k,
                    waited_ms,
                },
                &clock,
            );
            return;
        }
        Err(message) => {
            safety.report(FaultCause::Link { message }, &clock);
            return;
        }
    };
    for mut p in &mut poses {
        p.0 = s.pose.into();
    }
    for (w, mut speed) in &mut wheels {
        speed.0 = s.wheel_speed[wheel_index(w.pair, w.side)];
    }
    for (l, mut ext) in &mut legs {
        ext.0 = s.lift_leg_extension[leg_index(l.pair)];
    }
    for (m, mut gap) in &mut magnets {
        gap.0 = s.magnet_gap[wheel_index(m.pair, m.side)];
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

/// World (controller): this tick's set-points, after the safe-state guard, as command k.
fn publish_command(
    link: NonSend<CtrlLink>,
    wheels: Query<(&Wheel, &WheelSpeedCommand)>,
    legs: Query<(&LiftLeg, &LiftLegTarget)>,
    joints: Query<(&ArmJoint, &ArmJointCommand)>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let mut c = ActuatorCommand::zeroed(clock.tick, stamp_ns(&clock));
    for (w, cmd) in &wheels {
        c.wheel_speed[wheel_index(w.pair, w.side)] = cmd.0;
    }
    for (l, target) in &legs {
        c.lift_leg_target[leg_index(l.pair)] = target.0;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_wheel_and_leg_has_its_own_slot() {
        let mut seen = [false; 6];
        for pair in WheelPair::ALL {
            for side in [Side::Left, Side::Right] {
                seen[wheel_index(pair, side)] = true;
            }
        }
        assert!(seen.iter().all(|s| *s));
        assert_eq!(WheelPair::ALL.map(leg_index), [0, 1, 2]);
    }
}
