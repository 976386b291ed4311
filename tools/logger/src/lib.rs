//! The logger: records every ferroclimb topic to an MCAP file (JSON messages with JSON
//! schemas, so Foxglove and the standard MCAP tools read it), and reads such files back.
//!
//! Owns the MCAP layout (one channel per topic, named like the topic); the JSON form of each
//! message is `ferroclimb_ipc::json`. Chunks are small, so a logger killed with SIGKILL leaves
//! a file that reads up to its last complete chunk. With a run's `View` it also writes
//! Foxglove's 3-D channels, made by `ferroclimb_frames` from what it records.

use std::{
    collections::BTreeMap,
    fs::File,
    io::BufWriter,
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

pub use ferroclimb_frames::foxglove::View;
use ferroclimb_ipc::{
    ActuatorCommand, Heartbeat, IpcError, LogProgress, Reset, RobotState, Status, TopicSet,
    json::{
        command_json, heartbeat_json, operator_json, reset_json, schemas, state_json, status_json, telemetry_json,
        weld_truth_json,
    },
    node::{open_node, publisher, subscriber},
    topics::{COMMAND, HEARTBEAT, LOG_PROGRESS, RESET, STATE, STATUS},
};
use serde_json::Value;

/// A log could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The MCAP file failed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

fn file_err(path: &Path, e: impl std::fmt::Display) -> LogError {
    LogError::File {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The log's own channel of lost messages: `{"topic", "publisher", "lost", "before"}` — `lost`
/// messages of `publisher` on `topic` were not recorded before its number `before`.
pub const LOSS: &str = "loss";

/// When the logger stops.
#[derive(Clone, Copy, Debug)]
pub struct StopRule {
    /// It stops after the command of this tick (the run's last).
    pub last_tick: u64,
    /// Or when nothing arrived for this long after the first message.
    pub idle: Duration,
}

/// Messages per topic.
pub type Counts = BTreeMap<String, u64>;

/// What a log recorded, and what its publishers sent that it does not have.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recorded {
    /// Messages written, per topic.
    pub counts: Counts,
    /// Messages lost, per topic (gaps in each publisher's counter: `state` and `command`, and
    /// every process's `status` and `heartbeat`).
    pub lost: Counts,
    /// Messages written to Foxglove's channels, per topic (made from the recorded ones, so
    /// never lost on their own).
    pub foxglove: Counts,
    /// The log's files, in order ([`part_path`]): one unless it was split.
    pub files: Vec<PathBuf>,
}

/// Finds lost messages: each publisher numbers what it sends one by one (a state's tick, a
/// command's `sent`, a process's status and heartbeat `seq`), so a gap in what arrives is what
/// the log lost — on the wall clock a subscriber's buffer overflows rather than holding the
/// run. A number below the last one is a restarted publisher: counted afresh, nothing lost.
#[derive(Debug, Default)]
struct Gaps {
    last: BTreeMap<(&'static str, String), u64>,
}

impl Gaps {
    /// The messages lost before number `n` of `publisher` on `topic`, whose numbers step by
    /// `stride` (a downsampled state); with `numbering.joined_late` a publisher's first number
    /// is where the log starts, not a loss.
    fn see(&mut self, topic: &'static str, publisher: &str, n: u64, stride: u64, joined_late: bool) -> u64 {
        let key = (topic, publisher.to_string());
        let stride = stride.max(1);
        let lost = match self.last.get(&key) {
            None if joined_late => 0,
            None => n / stride,
            Some(&last) if n > last => ((n - last) / stride).saturating_sub(1),
            Some(_) => 0,
        };
        self.last.insert(key, n);
        lost
    }
}

/// How a log reads its publishers' numbers to count what it lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Numbering {
    /// States come every this many ticks (a station's mirror of a link that forwards every
    /// N-th state); 1 on the robot.
    pub state_every: u64,
    /// The log starts on a deployment already running (a station's): a publisher's first
    /// number is where the log starts, not messages lost.
    pub joined_late: bool,
}

impl Default for Numbering {
    fn default() -> Self {
        Self {
            state_every: 1,
            joined_late: false,
        }
    }
}

struct Channels {
    loss: u16,
    state: u16,
    command: u16,
    status: u16,
    heartbeat: u16,
    reset: u16,
    telemetry: u16,
    operator: u16,
    weld_truth: u16,
}

fn add_channels(w: &mut mcap::Writer<BufWriter<File>>, path: &Path) -> Result<Channels, LogError> {
    // Where the log says what it lost: one message per gap.
    let loss_schema = ferroclimb_ipc::json::schema("Loss", &[], &["lost", "before"], &["topic", "publisher"]);
    let loss_id = w
        .add_schema("ferroclimb::Loss", "jsonschema", &loss_schema)
        .map_err(|e| file_err(path, e))?;
    let loss = w
        .add_channel(loss_id, LOSS, "json", &BTreeMap::new())
        .map_err(|e| file_err(path, e))?;
    let mut ids = Vec::new();
    for (name, topic, schema_data) in schemas() {
        let id = w
            .add_schema(name, "jsonschema", &schema_data)
            .map_err(|e| file_err(path, e))?;
        ids.push(
            w.add_channel(id, topic, "json", &BTreeMap::new())
                .map_err(|e| file_err(path, e))?,
        );
    }
    Ok(Channels {
        loss,
        state: ids[0],
        command: ids[1],
        status: ids[2],
        heartbeat: ids[3],
        reset: ids[4],
        telemetry: ids[5],
        operator: ids[6],
        weld_truth: ids[7],
    })
}

/// Prints every message on `topic` of `topics` as a JSON line until `count` messages or `idle`
/// without one (`ferroclimb topic echo`).
pub fn echo(
    topics: &TopicSet,
    topic: &str,
    count: Option<u64>,
    idle: Duration,
    mut out: impl FnMut(&str),
) -> Result<u64, LogError> {
    let node = open_node(ferroclimb_ipc::node::LISTENER_NODES[0])?;
    let recv = |e: &dyn std::fmt::Debug| LogError::File {
        path: topic.to_string(),
        message: format!("receive: {e:?}"),
    };
    let (mut n, mut last) = (0u64, Instant::now());
    macro_rules! pump {
        ($ty:ty, $spec:expr, $json:expr) => {{
            let sub = subscriber::<$ty>(&node, topics, &$spec)?;
            loop {
                let mut got = false;
                while let Some(m) = sub.receive().map_err(|e| recv(&e))? {
                    out(&$json(&*m).to_string());
                    n += 1;
                    got = true;
                    if count.is_some_and(|c| n >= c) {
                        return Ok(n);
                    }
                }
                if got {
                    last = Instant::now();
                } else if last.elapsed() > idle {
                    return Ok(n);
                } else {
                    std::thread::sleep(Duration::from_micros(200));
                }
            }
        }};
    }
    match topic {
        "state" => pump!(RobotState, STATE, state_json),
        "command" => pump!(ActuatorCommand, COMMAND, command_json),
        "status" => pump!(Status, STATUS, status_json),
        "heartbeat" => pump!(Heartbeat, HEARTBEAT, heartbeat_json),
        "reset" => pump!(Reset, RESET, reset_json),
        "telemetry" => pump!(
            ferroclimb_ipc::Telemetry,
            ferroclimb_ipc::topics::TELEMETRY,
            telemetry_json
        ),
        "operator" => pump!(
            ferroclimb_ipc::OperatorCommand,
            ferroclimb_ipc::topics::OPERATOR,
            operator_json
        ),
        "weld_truth" => pump!(
            ferroclimb_ipc::WeldTruth,
            ferroclimb_ipc::topics::WELD_TRUTH,
            weld_truth_json
        ),
        other => Err(LogError::File {
            path: other.to_string(),
            message:
                "no such topic; expected state, command, status, heartbeat, reset, telemetry, operator or weld_truth"
                    .into(),
        }),
    }
}

/// How [`record_with`] records, beyond the topics themselves.
#[derive(Clone, Debug, Default)]
pub struct RecordOptions {
    /// How the publishers number what they send.
    pub numbering: Numbering,
    /// The run's 3-D view: when set, the log also holds Foxglove's own channels (`/tf`,
    /// `/scene`, `/pose`, `/reference`, `/joints`, `/log`), made from what it records.
    pub foxglove: Option<View>,
    /// What made the log (scene, run, dt), written as the MCAP metadata record `ferroclimb`,
    /// so a reader can tell a log of another scene ([`metadata_of`]).
    pub metadata: BTreeMap<String, String>,
    /// Start a new file ([`part_path`]) every this long on the run's clock, so the MCAP
    /// writer's chunk index, kept in memory until a file's summary, stays bounded on a long
    /// run. Unset: one file.
    pub split_every: Option<Duration>,
    /// Set once the run's publishers have ended (the launcher's SIGTERM after a fault, before
    /// the run's last tick): the log takes what is still queued and finishes at once, rather
    /// than wait out `StopRule::idle`.
    pub finish: Option<Arc<AtomicBool>>,
}

/// The `k`-th file of a log that starts at `path`: `path` itself for 0, then `stem.k.mcap`
/// beside it (`new.mcap`, `new.1.mcap`, `new.2.mcap`, …).
pub fn part_path(path: &Path, k: u32) -> PathBuf {
    if k == 0 {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!("{stem}.{k}.mcap"))
}

/// The files of the log that starts at `path`, in order: `path`, then each [`part_path`] that
/// exists, up to the first missing one.
pub fn parts(path: &Path) -> Vec<PathBuf> {
    let mut files = vec![path.to_path_buf()];
    for k in 1.. {
        let next = part_path(path, k);
        if !next.is_file() {
            break;
        }
        files.push(next);
    }
    files
}

/// The bytes of each file of a log ([`parts`]), with its path.
pub fn read_parts(path: &Path) -> Result<Vec<(PathBuf, Vec<u8>)>, LogError> {
    parts(path)
        .into_iter()
        .map(|p| std::fs::read(&p).map(|b| (p.clone(), b)).map_err(|e| file_err(&p, e)))
        .collect()
}

/// One MCAP file of a log, open for writing: the writer and the ids of its channels (the same
/// in every file, as they are added in the same order).
struct Part {
    w: mcap::Writer<BufWriter<File>>,
    ch: Channels,
    fox: BTreeMap<&'static str, u16>,
}

/// Creates a log file with every channel, Foxglove's when `foxglove`, and `metadata`.
fn open_part(path: &Path, foxglove: bool, metadata: &BTreeMap<String, String>) -> Result<Part, LogError> {
    let file = File::create(path).map_err(|e| file_err(path, e))?;
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(64 * 1024))
        .create(BufWriter::new(file))
        .map_err(|e| file_err(path, e))?;
    let ch = add_channels(&mut w, path)?;
    let mut fox = BTreeMap::new();
    if foxglove {
        for (topic, name, schema) in ferroclimb_frames::foxglove::channels() {
            let id = w
                .add_schema(name, "jsonschema", schema.to_string().as_bytes())
                .map_err(|e| file_err(path, e))?;
            fox.insert(
                topic,
                w.add_channel(id, topic, "json", &BTreeMap::new())
                    .map_err(|e| file_err(path, e))?,
            );
        }
    }
    if !metadata.is_empty() {
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA.to_string(),
            metadata: metadata.clone(),
        })
        .map_err(|e| file_err(path, e))?;
    }
    Ok(Part { w, ch, fox })
}

/// Hands the allocator's free memory back to the OS. A long recording builds and drops a JSON
/// text per message and, at each file split, a whole summary; glibc keeps freed memory in its
/// arenas, and in 10-minute soaks the logger's resident floor rose by a megabyte or two at some
/// splits (its private memory: the shared and file-backed parts stay flat). Trimmed at every
/// split and every [`TRIM_EVERY`], resident memory is closer to what the logger holds. Messages
/// wait in the subscribers' queues meanwhile.
fn give_back_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free pages of the allocator's own heaps to the OS; it
    // is thread-safe (it takes each arena's lock).
    unsafe {
        libc::malloc_trim(0);
    }
}

/// How often a recording trims its free memory besides at file splits.
const TRIM_EVERY: Duration = Duration::from_secs(10);

/// Subscribes to every topic of `topics`, calls `ready`, and records to `path` until `stop`.
pub fn record(topics: &TopicSet, path: &Path, stop: StopRule, ready: impl FnOnce()) -> Result<Recorded, LogError> {
    record_with(topics, path, stop, RecordOptions::default(), ready)
}

/// [`record`], reading the publishers' numbers and adding the 3-D channels as `options` say.
pub fn record_with(
    topics: &TopicSet,
    path: &Path,
    stop: StopRule,
    options: RecordOptions,
    ready: impl FnOnce(),
) -> Result<Recorded, LogError> {
    let RecordOptions {
        numbering,
        mut foxglove,
        metadata,
        split_every,
        finish,
    } = options;
    let node = open_node("ferroclimb-log")?;
    let state = subscriber::<RobotState>(&node, topics, &STATE)?;
    let command = subscriber::<ActuatorCommand>(&node, topics, &COMMAND)?;
    let status = subscriber::<Status>(&node, topics, &STATUS)?;
    let heartbeat = subscriber::<Heartbeat>(&node, topics, &HEARTBEAT)?;
    let reset = subscriber::<Reset>(&node, topics, &RESET)?;
    let telemetry = subscriber::<ferroclimb_ipc::Telemetry>(&node, topics, &ferroclimb_ipc::topics::TELEMETRY)?;
    let operator = subscriber::<ferroclimb_ipc::OperatorCommand>(&node, topics, &ferroclimb_ipc::topics::OPERATOR)?;
    let weld_truth = subscriber::<ferroclimb_ipc::WeldTruth>(&node, topics, &ferroclimb_ipc::topics::WELD_TRUTH)?;
    // The camera's frames go to the log as the view's decimated images, so only a view of a
    // robot with a camera subscribes (each subscriber costs the publisher frames of memory).
    let camera = match &foxglove {
        Some(view) if view.has_camera() => Some(ferroclimb_ipc::camera::subscriber(&node, topics)?),
        _ => None,
    };
    // How far the log has got: a lockstep simulator waits for it rather than overrun the
    // subscribers' buffers.
    let progress = publisher::<LogProgress>(&node, topics, &LOG_PROGRESS)?;
    let mut recorded = LogProgress {
        seq: 0,
        state_next: 0,
        command_next: 0,
    };
    let part_metadata = |k: u32| {
        let mut m = metadata.clone();
        if split_every.is_some() && !m.is_empty() {
            m.insert("part".into(), k.to_string());
        }
        m
    };
    let (mut part_no, mut file) = (0u32, path.to_path_buf());
    let Part { mut w, mut ch, mut fox } = open_part(&file, foxglove.is_some(), &part_metadata(0))?;
    // Where the next file starts, on the run's clock (set by the first state).
    let mut next_part_ns: Option<u64> = None;
    let mut derived = Counts::new();
    ready();
    // Per channel: messages written, and the last log time.
    let mut counts: BTreeMap<u16, (u32, u64)> = BTreeMap::new();
    let mut put = |w: &mut mcap::Writer<BufWriter<File>>,
                   path: &Path,
                   channel: u16,
                   stamp: u64,
                   v: Value|
     -> Result<(), LogError> {
        let (n, last) = counts.entry(channel).or_insert((0, 0));
        // publish_time is the message's own stamp (the run's clock). log_time is when the log
        // took it, on the same clock: never earlier than the channel's previous message, as
        // samples of several publishers (each process's heartbeat) arrive in no common order.
        *last = (*last).max(stamp);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *n,
            log_time: *last,
            publish_time: stamp,
        };
        *n += 1;
        w.write_to_known_channel(&header, v.to_string().as_bytes())
            .map_err(|e| file_err(path, e))
    };
    let mut gaps = Gaps::default();
    let mut lost = Counts::new();
    // A gap: counted, and written to the log where it happened.
    let mut gap = |topic: &'static str, publisher: &str, n: u64| {
        let stride = if topic == STATE.name { numbering.state_every } else { 1 };
        let missing = gaps.see(topic, publisher, n, stride, numbering.joined_late);
        (missing > 0).then(|| {
            *lost.entry(topic.to_string()).or_default() += missing;
            serde_json::json!({"topic": topic, "publisher": publisher, "lost": missing, "before": n})
        })
    };
    let (mut last_message, mut seen_any, mut done) = (Instant::now(), false, false);
    let mut last_trim = Instant::now();
    let mut last_stamp = 0u64;
    // After the last command, one more pass over every topic: a state published just before
    // it may have arrived after this pass read the state topic.
    let mut last_pass = false;
    loop {
        // Read before the pass: a pass that finds nothing after it was set has emptied every
        // queue of publishers that have all ended.
        let finishing = finish.as_ref().is_some_and(|f| f.load(Ordering::SeqCst));
        let mut got = false;
        let recv = |e: &dyn std::fmt::Debug| file_err(path, format!("receive: {e:?}"));
        while let Some(s) = state.receive().map_err(|e| recv(&e))? {
            if let Some(every) = split_every {
                // Files are cut at states, by the run's clock: the same places in every run.
                let every = u64::try_from(every.as_nanos()).unwrap_or(u64::MAX).max(1);
                let next = *next_part_ns.get_or_insert(s.stamp_ns.saturating_add(every));
                if s.stamp_ns >= next {
                    // This file ends complete, with its summary; the next has every channel again.
                    w.finish().map_err(|e| file_err(&file, e))?;
                    part_no += 1;
                    file = part_path(path, part_no);
                    Part { w, ch, fox } = open_part(&file, foxglove.is_some(), &part_metadata(part_no))?;
                    give_back_free_memory();
                    last_trim = Instant::now();
                    let skipped = (s.stamp_ns - next) / every;
                    next_part_ns = Some(next.saturating_add(every.saturating_mul(skipped + 1)));
                }
            }
            last_stamp = s.stamp_ns;
            recorded.state_next = recorded.state_next.max(s.seq + 1);
            if let Some(v) = gap(STATE.name, "", s.seq) {
                put(&mut w, &file, ch.loss, s.stamp_ns, v)?;
            }
            put(&mut w, &file, ch.state, s.stamp_ns, state_json(&s))?;
            if let Some(view) = &mut foxglove {
                for (topic, v) in view.state(&s) {
                    put(&mut w, &file, fox[topic], s.stamp_ns, v)?;
                    *derived.entry(topic.to_string()).or_default() += 1;
                }
            }
            got = true;
        }
        while let Some(c) = command.receive().map_err(|e| recv(&e))? {
            if let Some(v) = gap(COMMAND.name, "", c.sent) {
                put(&mut w, &file, ch.loss, c.stamp_ns, v)?;
            }
            put(&mut w, &file, ch.command, c.stamp_ns, command_json(&c))?;
            recorded.command_next = recorded.command_next.max(c.seq + 1);
            done |= c.seq >= stop.last_tick;
            got = true;
        }
        while let Some(s) = status.receive().map_err(|e| recv(&e))? {
            if let Some(v) = gap(STATUS.name, s.process.as_str(), s.seq) {
                put(&mut w, &file, ch.loss, s.stamp_ns, v)?;
            }
            put(&mut w, &file, ch.status, s.stamp_ns, status_json(&s))?;
            if let Some((topic, v)) = foxglove.as_mut().and_then(|view| view.status(&s)) {
                put(&mut w, &file, fox[topic], s.stamp_ns, v)?;
                *derived.entry(topic.to_string()).or_default() += 1;
            }
            got = true;
        }
        while let Some(h) = heartbeat.receive().map_err(|e| recv(&e))? {
            if let Some(v) = gap(HEARTBEAT.name, h.process.as_str(), h.seq) {
                put(&mut w, &file, ch.loss, h.stamp_ns, v)?;
            }
            put(&mut w, &file, ch.heartbeat, h.stamp_ns, heartbeat_json(&h))?;
            got = true;
        }
        while let Some(r) = reset.receive().map_err(|e| recv(&e))? {
            // Its stamp is the operator's wall clock; log it at the tick it arrived in.
            put(&mut w, &file, ch.reset, last_stamp, reset_json(&r))?;
            got = true;
        }
        while let Some(t) = telemetry.receive().map_err(|e| recv(&e))? {
            put(&mut w, &file, ch.telemetry, t.stamp_ns, telemetry_json(&t))?;
            if let Some(view) = &mut foxglove {
                for (topic, v) in view.telemetry(&t) {
                    put(&mut w, &file, fox[topic], t.stamp_ns, v)?;
                    *derived.entry(topic.to_string()).or_default() += 1;
                }
            }
            got = true;
        }
        while let Some(c) = operator.receive().map_err(|e| recv(&e))? {
            // As a reset: the operator's wall clock, logged at the tick it arrived in.
            put(&mut w, &file, ch.operator, last_stamp, operator_json(&c))?;
            got = true;
        }
        while let Some(t) = weld_truth.receive().map_err(|e| recv(&e))? {
            put(&mut w, &file, ch.weld_truth, t.stamp_ns, weld_truth_json(&t))?;
            got = true;
        }
        if let (Some(camera), Some(view)) = (&camera, &mut foxglove) {
            while let Some(frame) = camera.receive().map_err(|e| recv(&e))? {
                let h = *frame.user_header();
                for (topic, v) in view.camera(h.stamp_ns, h.width, h.height, h.stride, frame.payload()) {
                    put(&mut w, &file, fox[topic], h.stamp_ns, v)?;
                    *derived.entry(topic.to_string()).or_default() += 1;
                }
                got = true;
            }
        }
        if got {
            recorded.seq += 1;
            // Losing a progress sample only delays the simulator until the next one.
            let _ = progress.send_copy(recorded);
        }
        if last_pass {
            break;
        }
        if done {
            last_pass = true;
            continue;
        }
        if last_trim.elapsed() >= TRIM_EVERY {
            give_back_free_memory();
            last_trim = Instant::now();
        }
        if got {
            last_message = Instant::now();
            seen_any = true;
        } else if finishing || (seen_any && last_message.elapsed() > stop.idle) {
            break;
        } else {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    w.finish().map_err(|e| file_err(&file, e))?;
    let names = [
        (ch.state, STATE.name),
        (ch.command, COMMAND.name),
        (ch.status, STATUS.name),
        (ch.heartbeat, HEARTBEAT.name),
        (ch.reset, RESET.name),
        (ch.telemetry, ferroclimb_ipc::topics::TELEMETRY.name),
        (ch.operator, ferroclimb_ipc::topics::OPERATOR.name),
        (ch.weld_truth, ferroclimb_ipc::topics::WELD_TRUTH.name),
    ];
    let counts = names
        .iter()
        .map(|(id, name)| (name.to_string(), u64::from(counts.get(id).map_or(0, |c| c.0))))
        .collect();
    Ok(Recorded {
        counts,
        lost,
        foxglove: derived,
        files: (0..=part_no).map(|k| part_path(path, k)).collect(),
    })
}

/// The name of the metadata record a log says what made it in.
pub const METADATA: &str = "ferroclimb";

/// The log's `ferroclimb` metadata (scene, run, dt), if it has a summary that lists one: a log
/// cut short, or one written before the record existed, has none.
pub fn metadata_of(path: &Path, bytes: &[u8]) -> Result<Option<BTreeMap<String, String>>, LogError> {
    let summary = match std::panic::catch_unwind(|| mcap::read::Summary::read(bytes)) {
        Ok(Ok(Some(s))) => s,
        _ => return Ok(None),
    };
    match summary.metadata_indexes.iter().find(|i| i.name == METADATA) {
        Some(index) => {
            let m = mcap::read::metadata(bytes, index).map_err(|e| file_err(path, e))?;
            Ok(Some(m.metadata))
        }
        None => Ok(None),
    }
}

/// What `ferroclimb log info` reports for one topic.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    /// Messages.
    pub count: u64,
    /// First and last log time, ns.
    pub span_ns: (u64, u64),
    /// Messages whose log time is earlier than the one before them on the channel (each
    /// channel's log time should only go forward).
    pub backwards: u64,
    /// The log time of the last message read, ns.
    last_ns: u64,
}

/// The topics of a log, and whether it ended early (a killed logger).
#[derive(Clone, Debug, PartialEq)]
pub struct LogInfo {
    /// Per topic.
    pub topics: BTreeMap<String, TopicInfo>,
    /// True if the file ends before its summary (the logger did not finish it).
    pub truncated: bool,
    /// Messages the log says it lost, per topic (its `loss` channel).
    pub lost: Counts,
    /// The files read ([`parts`]): 1 unless the log was split.
    pub files: usize,
}

/// Reads every message that can be read from a log's bytes (`path` names it in errors); a file
/// cut short reads up to its last complete chunk.
fn messages_of<'a>(path: &Path, bytes: &'a [u8], mut each: impl FnMut(mcap::Message<'a>)) -> Result<bool, LogError> {
    // A cut file still starts with the magic; anything else is not a log at all.
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(file_err(
            path,
            "not an MCAP file (it does not start with the MCAP magic)",
        ));
    }
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let stream = mcap::MessageStream::new_with_options(bytes, options).map_err(|e| file_err(path, e))?;
    // mcap 0.26's reader overflows its arithmetic on some corrupt record lengths (a panic in a
    // debug build; found by `ferroclimb-fuzz mcap`, about 5% of mutated logs): caught here, at
    // the boundary, and said as what it is.
    let mut read = 0u64;
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        for m in stream {
            match m {
                Ok(m) => {
                    read += 1;
                    each(m);
                }
                Err(_) => return true,
            }
        }
        false
    }));
    match outcome {
        Ok(true) => Ok(true),
        Ok(false) => Ok(!bytes.ends_with(mcap::MAGIC)),
        Err(_) => Err(file_err(
            path,
            format!(
                "a corrupt record after {read} messages: its lengths do not fit the file (a damaged log, not one cut short)"
            ),
        )),
    }
}

/// Topics, counts and time spans of an MCAP log, over all its files ([`parts`]).
pub fn info(path: &Path) -> Result<LogInfo, LogError> {
    let mut acc = InfoAcc::default();
    let files = parts(path);
    for file in &files {
        let bytes = std::fs::read(file).map_err(|e| file_err(file, e))?;
        acc.truncated |= acc.read(file, &bytes)?;
    }
    Ok(acc.finish(files.len()))
}

/// [`info`] of one file's bytes (`path` names it in errors).
pub fn info_of(path: &Path, bytes: &[u8]) -> Result<LogInfo, LogError> {
    let mut acc = InfoAcc::default();
    acc.truncated = acc.read(path, bytes)?;
    Ok(acc.finish(1))
}

/// What [`info`] has counted so far, file by file.
#[derive(Default)]
struct InfoAcc {
    topics: BTreeMap<String, TopicInfo>,
    lost: Counts,
    truncated: bool,
}

impl InfoAcc {
    /// Counts one file's messages; returns whether it was cut short.
    fn read(&mut self, path: &Path, bytes: &[u8]) -> Result<bool, LogError> {
        let (topics, lost) = (&mut self.topics, &mut self.lost);
        messages_of(path, bytes, |m| {
            if m.channel.topic == LOSS
                && let Ok(v) = serde_json::from_slice::<Value>(&m.data)
                && let (Some(topic), Some(n)) = (v["topic"].as_str(), v["lost"].as_u64())
            {
                *lost.entry(topic.to_string()).or_default() += n;
            }
            let t = topics.entry(m.channel.topic.clone()).or_insert(TopicInfo {
                count: 0,
                span_ns: (m.log_time, m.log_time),
                backwards: 0,
                last_ns: m.log_time,
            });
            t.count += 1;
            t.backwards += u64::from(m.log_time < t.last_ns);
            t.last_ns = m.log_time;
            t.span_ns = (t.span_ns.0.min(m.log_time), t.span_ns.1.max(m.log_time));
        })
    }

    fn finish(self, files: usize) -> LogInfo {
        LogInfo {
            topics: self.topics,
            truncated: self.truncated,
            lost: self.lost,
            files,
        }
    }
}

/// One topic of a log as CSV: a header of the message's fields (arrays flattened as
/// `name[i]`) and a row per message.
pub fn csv(path: &Path, topic: &str) -> Result<String, LogError> {
    let mut rows = Vec::new();
    for (file, bytes) in read_parts(path)? {
        rows.extend(messages(&file, &bytes, topic)?.0);
    }
    csv_rows(path, &rows, topic)
}

/// Every message of `topic` in a log's bytes, as JSON, in the log's order, and whether the log
/// is truncated (its logger did not finish it).
pub fn messages(path: &Path, bytes: &[u8], topic: &str) -> Result<(Vec<Value>, bool), LogError> {
    let (mut by_topic, truncated) = messages_on(path, bytes, &[topic])?;
    Ok((by_topic.pop().unwrap_or_default(), truncated))
}

/// [`messages`] of several topics in one pass over the log: one list per topic, in order.
pub fn messages_on(path: &Path, bytes: &[u8], topics: &[&str]) -> Result<(Vec<Vec<Value>>, bool), LogError> {
    let (raw, truncated) = raw_on(path, bytes, topics)?;
    let mut rows = Vec::with_capacity(raw.len());
    for (topic, messages) in topics.iter().zip(raw) {
        let parsed: Result<Vec<Value>, _> = messages.iter().map(|m| serde_json::from_slice::<Value>(m)).collect();
        rows.push(parsed.map_err(|e| file_err(path, format!("a `{topic}` message is not JSON: {e}")))?);
    }
    Ok((rows, truncated))
}

/// One topic's messages as their bytes, in log order.
pub type RawMessages<'a> = Vec<std::borrow::Cow<'a, [u8]>>;

/// The bytes of every message on each of `topics`, in log order, in one pass over the log
/// (a reader that parses them typed, or on several threads): borrowed from `bytes` where the
/// log's chunks are not compressed; and whether the log was cut.
pub fn raw_on<'a>(path: &Path, bytes: &'a [u8], topics: &[&str]) -> Result<(Vec<RawMessages<'a>>, bool), LogError> {
    let mut rows: Vec<RawMessages<'a>> = vec![Vec::new(); topics.len()];
    let truncated = messages_of(path, bytes, |m| {
        if let Some(i) = topics.iter().position(|t| *t == m.channel.topic) {
            rows[i].push(m.data);
        }
    })?;
    Ok((rows, truncated))
}

/// [`raw_on`] over every file of a log ([`read_parts`]), one list per topic across them; and
/// whether a file was cut.
pub fn raw_on_parts<'a>(
    files: &'a [(PathBuf, Vec<u8>)],
    topics: &[&str],
) -> Result<(Vec<RawMessages<'a>>, bool), LogError> {
    on_parts(files, topics, raw_on)
}

/// [`messages_on`] over every file of a log ([`read_parts`]).
pub fn messages_on_parts(files: &[(PathBuf, Vec<u8>)], topics: &[&str]) -> Result<(Vec<Vec<Value>>, bool), LogError> {
    on_parts(files, topics, messages_on)
}

/// `read` (one file's messages per topic, and whether it was cut) over every file, the lists
/// joined in file order.
fn on_parts<'a, T: Clone>(
    files: &'a [(PathBuf, Vec<u8>)],
    topics: &[&str],
    read: impl Fn(&Path, &'a [u8], &[&str]) -> Result<(Vec<Vec<T>>, bool), LogError>,
) -> Result<(Vec<Vec<T>>, bool), LogError> {
    let mut rows: Vec<Vec<T>> = vec![Vec::new(); topics.len()];
    let mut truncated = false;
    for (path, bytes) in files {
        let (more, cut) = read(path, bytes, topics)?;
        for (all, more) in rows.iter_mut().zip(more) {
            all.extend(more);
        }
        truncated |= cut;
    }
    Ok((rows, truncated))
}

/// [`csv`] of one file's bytes (`path` names it in errors).
pub fn csv_of(path: &Path, bytes: &[u8], topic: &str) -> Result<String, LogError> {
    csv_rows(path, &messages(path, bytes, topic)?.0, topic)
}

/// A topic's messages as CSV.
fn csv_rows(path: &Path, rows: &[Value], topic: &str) -> Result<String, LogError> {
    let Some(Value::Object(first)) = rows.first() else {
        return Err(file_err(path, format!("no messages on topic `{topic}`")));
    };
    let mut header = Vec::new();
    for (k, v) in first {
        match v {
            Value::Array(a) => header.extend((0..a.len()).map(|i| format!("{k}[{i}]"))),
            _ => header.push(k.clone()),
        }
    }
    let mut out = header.join(",") + "\n";
    for row in rows {
        let Value::Object(o) = row else { continue };
        let mut cells = Vec::new();
        for v in o.values() {
            match v {
                Value::Array(a) => cells.extend(a.iter().map(|x| x.to_string())),
                Value::String(s) => cells.push(format!("\"{}\"", s.replace('"', "\"\""))),
                other => cells.push(other.to_string()),
            }
        }
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_ipc::node::publisher;

    #[test]
    fn gaps_follow_the_stride_and_a_late_start_is_no_loss() {
        let mut g = Gaps::default();
        // From the start: a first number above 0 is what was missed.
        assert_eq!(g.see("state", "", 3, 1, false), 3);
        assert_eq!(g.see("state", "", 4, 1, false), 0);
        // Every 10th state: 20 after 10 loses nothing, 50 after 20 loses two.
        let mut g = Gaps::default();
        assert_eq!(g.see("state", "", 10, 10, false), 1);
        assert_eq!(g.see("state", "", 20, 10, false), 0);
        assert_eq!(g.see("state", "", 50, 10, false), 2);
        // A station joining a running robot: its first state and each process's first status
        // are where it starts.
        let mut g = Gaps::default();
        assert_eq!(g.see("state", "", 5000, 10, true), 0);
        assert_eq!(g.see("status", "ctrl", 7, 1, true), 0);
        assert_eq!(g.see("status", "ctrl", 9, 1, true), 1);
        // A repeated number (a status said again) loses nothing.
        assert_eq!(g.see("status", "ctrl", 9, 1, true), 0);
    }

    fn state(seq: u64) -> RobotState {
        RobotState {
            wheel_speed: [0.25; 6],
            magnet_gap: [0.003; 6],
            ..RobotState::zeroed(seq, seq * 1_000_000)
        }
    }

    fn command(seq: u64) -> ActuatorCommand {
        ActuatorCommand {
            wheel_speed: [1.5; 6],
            joint_hold_mask: 0b11111,
            sent: seq,
            ..ActuatorCommand::zeroed(seq, seq * 1_000_000)
        }
    }

    #[test]
    fn gaps_in_a_publishers_numbers_are_counted_and_logged_as_lost() {
        let topics = TopicSet::unique("logger-gaps");
        let path = std::env::temp_dir().join(format!("ferroclimb-log-gaps-{}.mcap", std::process::id()));
        let (tx, rx) = std::sync::mpsc::channel();
        let (t, p) = (topics.clone(), path.clone());
        let logger = std::thread::spawn(move || {
            let stop = StopRule {
                last_tick: 99,
                idle: Duration::from_secs(5),
            };
            record(&t, &p, stop, || tx.send(()).unwrap())
        });
        rx.recv().unwrap();
        let node = open_node("ferroclimb-test").unwrap();
        let (sp, cp) = (
            publisher::<RobotState>(&node, &topics, &STATE).unwrap(),
            publisher::<ActuatorCommand>(&node, &topics, &COMMAND).unwrap(),
        );
        // States 40..=49 never reach the log (as if its buffer had overflowed); the controller
        // skipped states 60..=69 (its commands' seq skips, their `sent` does not: no loss).
        for k in (0..100).filter(|k| !(40..50).contains(k)) {
            sp.send_copy(state(k)).unwrap();
        }
        for (sent, k) in (0..100).filter(|k| !(60..70).contains(k)).enumerate() {
            cp.send_copy(ActuatorCommand {
                sent: sent as u64,
                ..command(k)
            })
            .unwrap();
        }
        let recorded = logger.join().unwrap().unwrap();
        assert_eq!(recorded.counts["state"], 90);
        assert_eq!(recorded.lost, [("state".to_string(), 10)].into());
        let summary = info(&path).unwrap();
        assert_eq!(summary.lost, [("state".to_string(), 10)].into());
        assert_eq!(summary.topics[LOSS].count, 1);
        let loss = csv(&path, LOSS).unwrap();
        assert_eq!(loss, "before,lost,publisher,topic\n50,10,\"\",\"state\"\n");
        // Kept when an assertion above fails, to read; gone when the test passes.
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_split_log_cuts_a_complete_file_at_each_interval_of_states_and_reads_as_one() {
        let topics = TopicSet::unique("logger-split");
        let dir = std::env::temp_dir().join(format!("ferroclimb-log-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("new.mcap");
        let (tx, rx) = std::sync::mpsc::channel();
        let (t, p) = (topics.clone(), path.clone());
        let logger = std::thread::spawn(move || {
            let stop = StopRule {
                last_tick: 99,
                idle: Duration::from_secs(5),
            };
            let options = RecordOptions {
                metadata: [("run".to_string(), "new".to_string())].into(),
                split_every: Some(Duration::from_millis(20)),
                ..Default::default()
            };
            record_with(&t, &p, stop, options, || tx.send(()).unwrap())
        });
        rx.recv().unwrap();
        let _publishers = publish_hundred(&topics);
        let recorded = logger.join().unwrap().unwrap();
        // States 1 ms apart from 0: files from 0, 20, 40, 60 and 80 ms.
        let files: Vec<PathBuf> = ["new.mcap", "new.1.mcap", "new.2.mcap", "new.3.mcap", "new.4.mcap"]
            .iter()
            .map(|f| dir.join(f))
            .collect();
        assert_eq!(recorded.files, files);
        assert_eq!(parts(&path), files);
        for (k, file) in files.iter().enumerate() {
            // Each file is whole: its own summary, its channels, its part number.
            let bytes = std::fs::read(file).unwrap();
            let one = info_of(file, &bytes).unwrap();
            assert!(!one.truncated, "{}", file.display());
            assert_eq!(one.topics["state"].count, 20, "{}", file.display());
            let first = one.topics["state"].span_ns.0;
            assert_eq!(first, k as u64 * 20_000_000);
            let meta = metadata_of(file, &bytes).unwrap().unwrap();
            assert_eq!(meta["part"], k.to_string());
        }
        // Read from its first file, the log is the whole run.
        let whole = info(&path).unwrap();
        assert_eq!(whole.files, 5);
        assert_eq!(whole.topics["state"].count, 100);
        assert_eq!(whole.topics["command"].count, 100);
        assert_eq!(whole.topics["state"].backwards, 0);
        assert!(whole.lost.is_empty());
        assert_eq!(csv(&path, "state").unwrap().lines().count(), 101);
        let read = read_parts(&path).unwrap();
        let (raw, cut) = raw_on_parts(&read, &["state"]).unwrap();
        assert!(!cut);
        let seqs: Vec<u64> = raw[0]
            .iter()
            .map(|b| serde_json::from_slice::<Value>(b).unwrap()["seq"].as_u64().unwrap())
            .collect();
        assert_eq!(seqs, (0..100).collect::<Vec<_>>());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// States and commands 0 to 99 on `topics`, 1 ms apart; the node and its publishers are
    /// returned to be kept until the logger has read them (a dropped publisher's samples not
    /// yet received are gone).
    fn publish_hundred(topics: &TopicSet) -> impl Sized {
        let node = open_node("ferroclimb-test").unwrap();
        let (sp, cp) = (
            publisher::<RobotState>(&node, topics, &STATE).unwrap(),
            publisher::<ActuatorCommand>(&node, topics, &COMMAND).unwrap(),
        );
        for k in 0..100 {
            sp.send_copy(state(k)).unwrap();
            cp.send_copy(command(k)).unwrap();
        }
        (node, sp, cp)
    }

    /// A run that ends before its last tick (a fault): told to finish, the log takes what is
    /// queued and ends, complete, rather than wait out its idle time.
    #[test]
    fn a_log_told_to_finish_keeps_what_was_queued_and_ends_before_its_idle_time() {
        let topics = TopicSet::unique("logger-finish");
        let path = std::env::temp_dir().join(format!("ferroclimb-log-finish-{}.mcap", std::process::id()));
        let finish = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        let (t, p, f) = (topics.clone(), path.clone(), Arc::clone(&finish));
        std::thread::spawn(move || {
            let stop = StopRule {
                // Never reached: the run stops at its 50th tick.
                last_tick: 999,
                idle: Duration::from_secs(600),
            };
            let options = RecordOptions {
                finish: Some(f),
                ..Default::default()
            };
            let _ = done_tx.send(record_with(&t, &p, stop, options, || ready_tx.send(()).unwrap()));
        });
        ready_rx.recv_timeout(Duration::from_secs(30)).unwrap();
        let node = open_node("ferroclimb-test").unwrap();
        let (sp, cp) = (
            publisher::<RobotState>(&node, &topics, &STATE).unwrap(),
            publisher::<ActuatorCommand>(&node, &topics, &COMMAND).unwrap(),
        );
        for k in 0..50 {
            sp.send_copy(state(k)).unwrap();
            cp.send_copy(command(k)).unwrap();
        }
        // Set at once, before the logger can have read them all: what is queued still counts.
        finish.store(true, Ordering::SeqCst);
        let recorded = done_rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the log finished when told, not after its 600 s idle")
            .unwrap();
        assert_eq!(recorded.counts["state"], 50);
        assert_eq!(recorded.counts["command"], 50);
        assert!(recorded.lost.values().all(|n| *n == 0), "{:?}", recorded.lost);
        let summary = info(&path).unwrap();
        assert!(!summary.truncated);
        assert_eq!(summary.topics["state"].count, 50);
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn messages_logged_equal_messages_published() {
        let topics = TopicSet::unique("logger");
        let path = std::env::temp_dir().join(format!("ferroclimb-log-{}.mcap", std::process::id()));
        let (tx, rx) = std::sync::mpsc::channel();
        let t = topics.clone();
        let p = path.clone();
        let logger = std::thread::spawn(move || {
            record(
                &t,
                &p,
                StopRule {
                    last_tick: 99,
                    idle: Duration::from_secs(5),
                },
                || tx.send(()).unwrap(),
            )
        });
        rx.recv().unwrap();
        let _publishers = publish_hundred(&topics);
        let recorded = logger.join().unwrap().unwrap();
        let counts = &recorded.counts;
        assert_eq!(counts["state"], 100);
        assert_eq!(counts["command"], 100);
        // Command k was the publisher's k-th (`sent` = seq here): nothing lost.
        assert!(recorded.lost.is_empty(), "{:?}", recorded.lost);
        let summary = info(&path).unwrap();
        assert!(!summary.truncated);
        assert_eq!(summary.topics["state"].count, 100);
        assert_eq!(summary.topics["command"].span_ns, (0, 99_000_000));
        let table = csv(&path, "command").unwrap();
        assert!(
            table.starts_with("arc,joint_hold_dq[0],joint_hold_dq[1]"),
            "{}",
            &table[..80]
        );
        assert_eq!(table.lines().count(), 101);
        // A file cut mid-way still reads up to its last complete chunk.
        let bytes = std::fs::read(&path).unwrap();
        let cut = path.with_extension("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let partial = info(&cut).unwrap();
        assert!(partial.truncated);
        assert!(partial.topics.values().map(|t| t.count).sum::<u64>() < 200);
        std::fs::remove_file(&cut).unwrap();
        std::fs::remove_file(&path).unwrap();
        // A record inside the first chunk claiming to run past the chunk's end: mcap 0.26's
        // reader overflows on it (a panic in a debug build); the log is refused by name.
        let mut broken = bytes.clone();
        let mut chunk = mcap::MAGIC.len();
        while broken[chunk] != 0x06 {
            let len = u64::from_le_bytes(broken[chunk + 1..chunk + 9].try_into().unwrap());
            chunk += 9 + len as usize;
        }
        // opcode, length, start, end, uncompressed size, crc, compression "" , records length.
        let records = chunk + 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8;
        let in_chunk = u64::from_le_bytes(broken[records - 8..records].try_into().unwrap());
        broken[records + 1..records + 9].copy_from_slice(&(in_chunk + 16).to_le_bytes());
        let err = info_of(Path::new("broken.mcap"), &broken).err().map(|e| e.to_string());
        if cfg!(debug_assertions) {
            assert_eq!(
                err.as_deref(),
                Some(
                    "broken.mcap: a corrupt record after 0 messages: its lengths do not fit the file (a damaged log, not one cut short)"
                )
            );
        }
    }
}
