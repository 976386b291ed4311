//! The station's side: mirrors a remote robot's topics into this host's iceoryx2 services, so
//! the console, `top`, `topic echo` and the logger work on it as on a local deployment, and
//! sends the operator's commands and resets back, with a heartbeat the robot watches.

use std::{
    collections::BTreeMap,
    path::PathBuf,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

use ferroclimb_ipc::{
    Heartbeat, OperatorCommand, Reset, RobotState, Status, Telemetry, Text, TopicSet,
    node::{open_node, publisher, subscriber},
    topics::{HEARTBEAT, OPERATOR, RESET, STATE, STATUS, TELEMETRY},
    wire::{self, Wire},
};
use iceoryx2::{port::publisher::Publisher, prelude::*};
use zenoh::{Wait, handlers::RingChannel, qos::CongestionControl};

use crate::{
    LinkError, LinkReport,
    keys::{self},
    robot::attachment,
    session::{self, Endpoints},
};

/// How the station reaches the robot.
#[derive(Clone, Debug)]
pub struct Station {
    /// The robot's endpoints, e.g. `tcp/192.168.1.20:7447`.
    pub connect: Vec<String>,
    /// The file holding this station's `user:password`.
    pub credentials: Option<PathBuf>,
    /// The robot's deployment prefix; unset, the one deployment the robot reports.
    pub prefix: Option<String>,
    /// The prefix of the mirror on this host; unset, the robot's own.
    pub local_prefix: Option<String>,
    /// The station's name, in its heartbeat.
    pub name: String,
}

/// How often the station says it is alive: ten times within the robot's default 500 ms.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(50);

/// How long to wait for the robot to name its deployment.
const DISCOVERY: Duration = Duration::from_secs(5);

fn zerr(doing: &str) -> impl Fn(zenoh::Error) -> LinkError + '_ {
    move |e| LinkError::Zenoh {
        doing: doing.to_string(),
        message: e.to_string(),
    }
}

/// The robot's prefix, from the first heartbeat it forwards.
fn discover(session: &zenoh::Session) -> Result<String, LinkError> {
    let sub = session
        .declare_subscriber("ferroclimb/**/heartbeat")
        .with(RingChannel::new(16))
        .wait()
        .map_err(zerr("look for the robot's deployment"))?;
    let start = Instant::now();
    while start.elapsed() < DISCOVERY {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100)) {
            let key = s.key_expr().as_str();
            if let Some(p) = key
                .strip_prefix("ferroclimb/")
                .and_then(|k| k.strip_suffix("/heartbeat"))
                && !p.ends_with("/station")
            {
                return Ok(p.to_string());
            }
        }
    }
    Err(LinkError::Discovery(format!(
        "the robot forwarded no heartbeat within {} s; is a deployment with a Zenoh process running there?",
        DISCOVERY.as_secs()
    )))
}

/// The station's mirror ports on this host.
struct Mirror {
    state: Publisher<ipc::Service, RobotState, ()>,
    telemetry: Publisher<ipc::Service, Telemetry, ()>,
    /// One publisher per robot process, as on the robot: each keeps its process's newest
    /// status as history for subscribers that join later (`top`, `reset`, a console).
    status: BTreeMap<String, (Publisher<ipc::Service, Status, ()>, u64)>,
    heartbeat: Publisher<ipc::Service, Heartbeat, ()>,
}

/// Runs the station's side until `stop` is set; `ready(robot prefix, local prefix)` once the
/// mirror is up.
pub fn run(station: &Station, stop: &AtomicBool, ready: impl FnOnce(&str, &str)) -> Result<LinkReport, LinkError> {
    let session = session::open(&Endpoints {
        listen: Vec::new(),
        connect: station.connect.clone(),
        users: None,
        credentials: station.credentials.clone(),
    })?;
    let prefix = match &station.prefix {
        Some(p) => p.clone(),
        None => discover(&session)?,
    };
    keys::check_prefix(&prefix).map_err(LinkError::Prefix)?;
    let local = station.local_prefix.clone().unwrap_or_else(|| prefix.clone());
    let ipc_err = |e: ferroclimb_ipc::IpcError| LinkError::Ipc(e.to_string());
    let node = open_node(&format!("ferroclimb-station-{}", std::process::id())).map_err(ipc_err)?;
    let topics = TopicSet::new(&local);
    // A second publisher of a mirrored topic is refused by iceoryx2 (each allows one): two
    // stations, or the robot itself on this host under the same prefix.
    let taken = |e: ferroclimb_ipc::IpcError| {
        LinkError::Ipc(format!(
            "{e}; if the robot runs on this host under `{local}`, mirror it under another prefix (`--as`)"
        ))
    };
    let mut mirror = Mirror {
        state: publisher(&node, &topics, &STATE).map_err(taken)?,
        telemetry: publisher(&node, &topics, &TELEMETRY).map_err(ipc_err)?,
        status: BTreeMap::new(),
        heartbeat: publisher(&node, &topics, &HEARTBEAT).map_err(ipc_err)?,
    };
    let operator_in = subscriber::<OperatorCommand>(&node, &topics, &OPERATOR).map_err(ipc_err)?;
    let reset_in = subscriber::<Reset>(&node, &topics, &RESET).map_err(ipc_err)?;
    let sub = |topic| {
        session
            .declare_subscriber(keys::key(&prefix, topic))
            .with(RingChannel::new(256))
            .wait()
            .map_err(zerr("subscribe to the robot"))
    };
    let (z_state, z_telemetry, z_status, z_heartbeat) =
        (sub(&STATE)?, sub(&TELEMETRY)?, sub(&STATUS)?, sub(&HEARTBEAT)?);
    let out = |key: String, cc| {
        session
            .declare_publisher(key)
            .congestion_control(cc)
            .express(true)
            .wait()
            .map_err(zerr("declare a publisher"))
    };
    // Commands are never dropped by a congested link: they block the station, not the robot.
    let z_operator = out(keys::key(&prefix, &OPERATOR), CongestionControl::Block)?;
    let z_reset = out(keys::key(&prefix, &RESET), CongestionControl::Block)?;
    let z_beat = out(keys::station_heartbeat_key(&prefix), CongestionControl::Drop)?;
    let session_id = u64::from_str_radix(&ferroclimb_ipc::node::nonce().map_err(ipc_err)?, 16).unwrap_or(1);
    ready(&prefix, &local);
    tracing::info!(robot = %prefix, %local, "station mirror up");

    let mut report = LinkReport::default();
    let (mut seq, mut beats) = (0u64, 0u64);
    let mut last_beat: Option<Instant> = None;
    let started = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        // Wait for the next state (at most a millisecond, then look at everything else).
        if let Ok(Some(sample)) = z_state.recv_timeout(Duration::from_millis(1)) {
            mirror_one::<RobotState>(&sample, &mirror.state, "state", &mut report);
        }
        mirror_in::<RobotState>(&z_state, &mirror.state, "state", &mut report);
        mirror_in::<Telemetry>(&z_telemetry, &mirror.telemetry, "telemetry", &mut report);
        while let Ok(Some(sample)) = z_status.try_recv() {
            match keys::decode::<Status>(attachment(&sample).as_deref(), &sample.payload().to_bytes()) {
                Ok(s) => {
                    let process = s.process.as_str().to_string();
                    if !mirror.status.contains_key(&process) {
                        match publisher::<Status>(&node, &topics, &STATUS) {
                            Ok(p) => {
                                mirror.status.insert(process.clone(), (p, u64::MAX));
                            }
                            Err(e) => {
                                report.refuse(format!("status of `{process}` not mirrored: {e}"));
                                continue;
                            }
                        }
                    }
                    let Some((p, last)) = mirror.status.get_mut(&process) else {
                        continue;
                    };
                    // The robot says each status again every second for stations that join
                    // later; the mirror passes each one on once.
                    if *last != s.seq && p.send_copy(s).is_ok() {
                        *last = s.seq;
                        *report.forwarded.entry("status").or_default() += 1;
                    }
                }
                Err(e) => report.refuse(format!("status {e}")),
            }
        }
        mirror_in::<Heartbeat>(&z_heartbeat, &mirror.heartbeat, "heartbeat", &mut report);
        while let Ok(Some(c)) = operator_in.receive() {
            seq += 1;
            let c = OperatorCommand { seq, ..*c };
            let att = keys::station_attachment::<OperatorCommand>(session_id);
            match z_operator
                .put(wire::to_bytes(&c).to_vec())
                .attachment(att.into_bytes())
                .wait()
            {
                Ok(()) => *report.forwarded.entry("operator").or_default() += 1,
                Err(e) => report.refuse(format!("operator command not sent: {e}")),
            }
        }
        while let Ok(Some(r)) = reset_in.receive() {
            seq += 1;
            let r = Reset { seq, ..*r };
            let att = keys::station_attachment::<Reset>(session_id);
            match z_reset
                .put(wire::to_bytes(&r).to_vec())
                .attachment(att.into_bytes())
                .wait()
            {
                Ok(()) => *report.forwarded.entry("reset").or_default() += 1,
                Err(e) => report.refuse(format!("reset not sent: {e}")),
            }
        }
        if last_beat.is_none_or(|t| t.elapsed() >= HEARTBEAT_PERIOD) {
            last_beat = Some(Instant::now());
            let beat = Heartbeat {
                seq: beats,
                stamp_ns: keys::unix_ns(),
                uptime_ns: started.elapsed().as_nanos() as u64,
                timed_ticks: 0,
                exec_ns: [0; 4],
                late_ns: [0; 4],
                deadline_misses: 0,
                process: Text::new(&station.name),
            };
            beats += 1;
            let att = wire::tag::<Heartbeat>();
            let _ = z_beat
                .put(wire::to_bytes(&beat).to_vec())
                .attachment(att.into_bytes())
                .wait();
        }
    }
    let _ = session.close().wait();
    Ok(report)
}

/// Republishes what came from the robot on `from` to the mirror's `to`.
fn mirror_in<T: Wire + std::fmt::Debug + ZeroCopySend>(
    from: &zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
    to: &Publisher<ipc::Service, T, ()>,
    what: &'static str,
    report: &mut LinkReport,
) {
    while let Ok(Some(sample)) = from.try_recv() {
        mirror_one(&sample, to, what, report);
    }
}

/// Republishes one sample from the robot to the mirror's `to`.
fn mirror_one<T: Wire + std::fmt::Debug + ZeroCopySend>(
    sample: &zenoh::sample::Sample,
    to: &Publisher<ipc::Service, T, ()>,
    what: &'static str,
    report: &mut LinkReport,
) {
    match keys::decode::<T>(attachment(sample).as_deref(), &sample.payload().to_bytes()) {
        Ok(m) => {
            if to.send_copy(m).is_ok() {
                *report.forwarded.entry(what).or_default() += 1;
            }
        }
        Err(e) => report.refuse(format!("{what} {e}")),
    }
}
