//! The robot's side: forwards the deployment's state, telemetry, status and heartbeats to the
//! station, admits the station's operator commands and resets, and holds the robot when the
//! station falls silent.

use std::{
    collections::BTreeMap,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

use ferroclimb_ipc::{
    Heartbeat, OperatorCommand, Reset, RobotState, Status, Telemetry, Text, TopicSet,
    messages::mode,
    node::{open_node, publisher, subscriber},
    topics::{HEARTBEAT, OPERATOR, RESET, STATE, STATUS, TELEMETRY},
    wire::{self, Wire},
};
use ferroclimb_scene::schema::ZenohLink;
use iceoryx2::port::update_connections::UpdateConnections;
use zenoh::{
    Wait,
    handlers::RingChannel,
    qos::{CongestionControl, Priority},
};

use crate::{
    LinkError, LinkReport,
    keys::{self, CommandGate},
    session::{self, Endpoints},
};

/// The robot's link settings, resolved from the scene.
#[derive(Clone, Debug)]
pub struct RobotLink {
    /// The scene's `deployment.zenoh`.
    pub spec: ZenohLink,
    /// The users file, resolved against the scene's folder.
    pub users: Option<std::path::PathBuf>,
    /// The process's name in its status and heartbeat.
    pub process: String,
}

/// How often the link looks at its inputs.
const POLL: Duration = Duration::from_millis(1);

/// Why the link holds the robot.
fn silence(ms: u128, limit: u64) -> String {
    format!("link: no heartbeat from the operator station for {ms} ms (limit {limit} ms)")
}

fn zerr(doing: &str) -> impl Fn(zenoh::Error) -> LinkError + '_ {
    move |e| LinkError::Zenoh {
        doing: doing.to_string(),
        message: e.to_string(),
    }
}

/// Runs the robot's link for the deployment `topics` until `stop` is set. `ready` is called
/// once the session listens and every port is open.
pub fn run(
    topics: &TopicSet,
    link: &RobotLink,
    stop: &AtomicBool,
    ready: impl FnOnce(),
) -> Result<LinkReport, LinkError> {
    let prefix = topics.prefix().to_string();
    keys::check_prefix(&prefix).map_err(LinkError::Prefix)?;
    let spec = &link.spec;
    let session = session::open(&Endpoints {
        listen: spec.listen.clone(),
        connect: spec.connect.clone(),
        users: link.users.clone(),
        credentials: None,
    })?;
    let ipc_err = |e: ferroclimb_ipc::IpcError| LinkError::Ipc(e.to_string());
    let node = open_node(&format!("ferroclimb-link-{}", std::process::id())).map_err(ipc_err)?;
    let state_in = subscriber::<RobotState>(&node, topics, &STATE).map_err(ipc_err)?;
    let telemetry_in = subscriber::<Telemetry>(&node, topics, &TELEMETRY).map_err(ipc_err)?;
    let status_in = subscriber::<Status>(&node, topics, &STATUS).map_err(ipc_err)?;
    let heartbeat_in = subscriber::<Heartbeat>(&node, topics, &HEARTBEAT).map_err(ipc_err)?;
    let reset_in = subscriber::<Reset>(&node, topics, &RESET).map_err(ipc_err)?;
    let operator_out = publisher::<OperatorCommand>(&node, topics, &OPERATOR).map_err(ipc_err)?;
    let reset_out = publisher::<Reset>(&node, topics, &RESET).map_err(ipc_err)?;
    let status_out = publisher::<Status>(&node, topics, &STATUS).map_err(ipc_err)?;
    let heartbeat_out = publisher::<Heartbeat>(&node, topics, &HEARTBEAT).map_err(ipc_err)?;

    // To the station: dropped, never queued, when the network is slow (the newest state
    // matters, and the link must never hold anything up on the robot).
    // Every put drops rather than waits when zenoh's queue is full: nothing on the robot may
    // block on the network. States and telemetry go at once, each its own batch (a state is
    // news for a few ms only); statuses and heartbeats, a few a second and each one counted
    // by the station, go in a queue of their own above them and may share a batch, so a
    // starved sender drops states first (a loaded CI run lost two heartbeats at once while
    // they shared the states' queue of four express batches).
    let out = |topic, priority, express| {
        session
            .declare_publisher(keys::key(&prefix, topic))
            .congestion_control(CongestionControl::Drop)
            .priority(priority)
            .express(express)
            .wait()
            .map_err(zerr("declare a publisher"))
    };
    let (z_state, z_telemetry, z_status, z_heartbeat) = (
        out(&STATE, Priority::Data, true)?,
        out(&TELEMETRY, Priority::Data, true)?,
        out(&STATUS, Priority::InteractiveHigh, false)?,
        out(&HEARTBEAT, Priority::InteractiveHigh, false)?,
    );
    let z_operator = session
        .declare_subscriber(keys::key(&prefix, &OPERATOR))
        .with(RingChannel::new(64))
        .wait()
        .map_err(zerr("subscribe to the station's operator commands"))?;
    let z_reset = session
        .declare_subscriber(keys::key(&prefix, &RESET))
        .with(RingChannel::new(64))
        .wait()
        .map_err(zerr("subscribe to the station's resets"))?;
    let z_station = session
        .declare_subscriber(keys::station_heartbeat_key(&prefix))
        .with(RingChannel::new(16))
        .wait()
        .map_err(zerr("subscribe to the station's heartbeat"))?;
    ready();
    tracing::info!(%prefix, listen = ?spec.listen, connect = ?spec.connect, "link up");

    let mut report = LinkReport::default();
    let mut gate = CommandGate::new(spec.freshness_ms);
    let limit = Duration::from_millis(spec.station_timeout_ms);
    let started = Instant::now();
    let mut station: Option<Instant> = None;
    let mut held: Option<String> = None;
    // Each process's newest status: a process says its status only when it changes, so a
    // station that connects later learns it from these, said again every second.
    let mut statuses: BTreeMap<String, Status> = BTreeMap::new();
    // The deployment's clock, as every stamp: the newest state's tick and time.
    let (mut status_seq, mut beats, mut last_tick, mut last_stamp, mut last_beat) =
        (0u64, 0u64, 0u64, 0u64, Instant::now());
    let mut publish_status = |held: &Option<String>, tick: u64, stamp_ns: u64| {
        let s = Status {
            seq: status_seq,
            stamp_ns,
            mode: if held.is_some() { mode::SAFE_HOLD } else { mode::RUNNING },
            reserved: 0,
            fault_tick: if held.is_some() { tick } else { 0 },
            fault: Text::new(held.as_deref().unwrap_or("")),
            process: Text::new(&link.process),
        };
        status_seq += 1;
        let _ = status_out.send_copy(s);
    };
    publish_status(&held, 0, 0);
    let put = |p: &zenoh::pubsub::Publisher<'_>, bytes: &[u8], tag: &str| {
        p.put(bytes.to_vec()).attachment(tag.as_bytes().to_vec()).wait()
    };
    let (tag_state, tag_telemetry, tag_status, tag_heartbeat) = (
        wire::tag::<RobotState>(),
        wire::tag::<Telemetry>(),
        wire::tag::<Status>(),
        wire::tag::<Heartbeat>(),
    );

    while !stop.load(Ordering::Relaxed) {
        // Robot → station.
        while let Ok(Some(s)) = state_in.receive() {
            last_tick = s.seq;
            last_stamp = s.stamp_ns;
            if s.seq.is_multiple_of(u64::from(spec.state_every))
                && put(&z_state, wire::to_bytes(&*s), &tag_state).is_ok()
            {
                *report.forwarded.entry("state").or_default() += 1;
            }
        }
        while let Ok(Some(t)) = telemetry_in.receive() {
            if t.seq.is_multiple_of(u64::from(spec.telemetry_every))
                && put(&z_telemetry, wire::to_bytes(&*t), &tag_telemetry).is_ok()
            {
                *report.forwarded.entry("telemetry").or_default() += 1;
            }
        }
        while let Ok(Some(s)) = status_in.receive() {
            statuses.insert(s.process.as_str().to_string(), *s);
            if put(&z_status, wire::to_bytes(&*s), &tag_status).is_ok() {
                *report.forwarded.entry("status").or_default() += 1;
            }
        }
        while let Ok(Some(h)) = heartbeat_in.receive() {
            if put(&z_heartbeat, wire::to_bytes(&*h), &tag_heartbeat).is_ok() {
                *report.forwarded.entry("heartbeat").or_default() += 1;
            }
        }
        // The station's liveness.
        while let Ok(Some(sample)) = z_station.try_recv() {
            let att = attachment(&sample);
            match keys::decode::<Heartbeat>(att.as_deref(), &sample.payload().to_bytes()) {
                Ok(_) => {
                    if station.is_none() {
                        tracing::info!("the operator station is connected");
                    }
                    station = Some(Instant::now());
                }
                Err(e) => report.refuse(format!("station heartbeat {e}")),
            }
        }
        let fresh = station.is_some_and(|t| t.elapsed() <= limit);
        if let Some(seen) = station
            && held.is_none()
            && !fresh
        {
            let why = silence(seen.elapsed().as_millis(), spec.station_timeout_ms);
            tracing::error!("{why}: holding the robot in its safe state until a reset");
            held = Some(why);
            report.holds += 1;
            publish_status(&held, last_tick, last_stamp);
        }
        // Station → robot: once, in order, fresh, of this version.
        let now = keys::unix_ns();
        while let Ok(Some(sample)) = z_operator.try_recv() {
            match admit::<OperatorCommand>(&sample, &mut gate, now, |c| (c.seq, c.stamp_ns)) {
                Ok(c) => {
                    if operator_out.send_copy(c).is_ok() {
                        *report.admitted.entry("operator").or_default() += 1;
                    }
                }
                Err(e) => report.refuse(format!("operator command {e}")),
            }
        }
        while let Ok(Some(sample)) = z_reset.try_recv() {
            match admit::<Reset>(&sample, &mut gate, now, |r| (r.seq, r.stamp_ns)) {
                Ok(r) => {
                    let _ = reset_out.update_connections();
                    if reset_out.send_copy(r).is_ok() {
                        *report.admitted.entry("reset").or_default() += 1;
                    }
                }
                Err(e) => report.refuse(format!("reset {e}")),
            }
        }
        // Every reset on the robot (the station's or a local `ferroclimb reset`) ends the
        // link's hold, but only while the station is heard again: otherwise the hold is said
        // anew, so the controller, which took the reset, holds again.
        while let Ok(Some(_)) = reset_in.receive() {
            if held.is_some() {
                if fresh {
                    tracing::info!("reset with the station back: the link releases its hold");
                    held = None;
                } else if let Some(seen) = station {
                    held = Some(silence(seen.elapsed().as_millis(), spec.station_timeout_ms));
                }
                publish_status(&held, last_tick, last_stamp);
            }
        }
        if last_beat.elapsed() >= Duration::from_millis(100) {
            last_beat = Instant::now();
            let beat = Heartbeat {
                seq: beats,
                stamp_ns: last_stamp,
                uptime_ns: started.elapsed().as_nanos() as u64,
                timed_ticks: 0,
                exec_ns: [0; 4],
                late_ns: [0; 4],
                deadline_misses: 0,
                process: Text::new(&link.process),
            };
            beats += 1;
            let _ = heartbeat_out.send_copy(beat);
            if beats.is_multiple_of(10) {
                for st in statuses.values() {
                    let _ = put(&z_status, wire::to_bytes(st), &tag_status);
                }
            }
            // Hands the status's history to subscribers that joined since.
            let _ = status_out.update_connections();
        }
        // The link polls, once a millisecond, rather than listen to the backend's wake-up
        // after each state (+18 µs of the backend's work per tick at p50 on two cores) or
        // poll faster (+8 to +16 µs at 250 µs): the control path comes first (docs/remote.md).
        std::thread::sleep(POLL);
    }
    let _ = session.close().wait();
    Ok(report)
}

/// A sample's attachment as text.
pub(crate) fn attachment(sample: &zenoh::sample::Sample) -> Option<String> {
    sample
        .attachment()
        .map(|a| String::from_utf8_lossy(&a.to_bytes()).into_owned())
}

/// A command from the station decoded and admitted by the gate.
fn admit<T: Wire>(
    sample: &zenoh::sample::Sample,
    gate: &mut CommandGate,
    now_ns: u64,
    seq_stamp: impl Fn(&T) -> (u64, u64),
) -> Result<T, String> {
    let att = attachment(sample).unwrap_or_default();
    let (tag, session) = keys::split_station_attachment(&att)?;
    let message: T = wire::from_bytes(tag, &sample.payload().to_bytes()).map_err(|e| e.to_string())?;
    let (seq, stamp) = seq_stamp(&message);
    gate.admit(session, seq, stamp, now_ns).map_err(|e| e.to_string())?;
    Ok(message)
}

/// Counts by name, for reports.
pub type Counts = BTreeMap<&'static str, u64>;
