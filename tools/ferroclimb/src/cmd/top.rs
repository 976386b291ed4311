//! `ferroclimb top`: the processes, topics, rates and faults of running deployments, sampled
//! over a window of wall-clock time.

use std::{
    collections::BTreeMap,
    fmt::Write as _,
    time::{Duration, Instant},
};

use ferroclimb::ipc::{
    ActuatorCommand, Heartbeat, Reset, RobotState, Status, TopicSet,
    messages::mode,
    node::{self, deployments},
    topics::{COMMAND, HEARTBEAT, RESET, STATE, STATUS},
};

/// What one window saw of a topic.
#[derive(Default)]
struct TopicSeen {
    count: u64,
    last_seq: Option<u64>,
}

/// What one window saw of a process.
#[derive(Default)]
struct ProcessSeen {
    last_beat: Option<Heartbeat>,
    status: Option<Status>,
    beats: u64,
}

/// Samples the deployment under `prefix` for `window` and returns the report.
fn sample(prefix: &str, window: Duration) -> Result<String, String> {
    let topics = TopicSet::new(prefix);
    let n = node::open_node(node::LISTENER_NODES[1]).map_err(|e| e.to_string())?;
    let e = |e: ferroclimb::ipc::IpcError| e.to_string();
    let state = node::subscriber::<RobotState>(&n, &topics, &STATE).map_err(e)?;
    let command = node::subscriber::<ActuatorCommand>(&n, &topics, &COMMAND).map_err(e)?;
    let status = node::subscriber::<Status>(&n, &topics, &STATUS).map_err(e)?;
    let heartbeat = node::subscriber::<Heartbeat>(&n, &topics, &HEARTBEAT).map_err(e)?;
    let reset = node::subscriber::<Reset>(&n, &topics, &RESET).map_err(e)?;
    let mut seen: BTreeMap<&str, TopicSeen> = BTreeMap::new();
    let mut processes: BTreeMap<String, ProcessSeen> = BTreeMap::new();
    let start = Instant::now();
    // A state or command that arrives as history is not counted towards the rate.
    let (mut history_state, mut history_command) = (true, true);
    while start.elapsed() < window {
        let mut got = false;
        while let Ok(Some(s)) = state.receive() {
            let t = seen.entry(STATE.name).or_default();
            t.count += u64::from(!history_state);
            t.last_seq = Some(s.seq);
            got = true;
        }
        history_state = false;
        while let Ok(Some(c)) = command.receive() {
            let t = seen.entry(COMMAND.name).or_default();
            t.count += u64::from(!history_command);
            t.last_seq = Some(c.seq);
            got = true;
        }
        history_command = false;
        while let Ok(Some(s)) = status.receive() {
            seen.entry(STATUS.name).or_default().count += 1;
            processes.entry(s.process.as_str().to_string()).or_default().status = Some(*s);
            got = true;
        }
        while let Ok(Some(h)) = heartbeat.receive() {
            let t = seen.entry(HEARTBEAT.name).or_default();
            t.count += 1;
            t.last_seq = Some(h.seq);
            let p = processes.entry(h.process.as_str().to_string()).or_default();
            p.beats += 1;
            p.last_beat = Some(*h);
            got = true;
        }
        while let Ok(Some(_)) = reset.receive() {
            seen.entry(RESET.name).or_default().count += 1;
            got = true;
        }
        if !got {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let mut out = String::new();
    let _ = writeln!(out, "deployment {prefix} (sampled {secs:.2} s)");
    let _ = writeln!(out, "  process       mode        heartbeat   fault");
    for (name, p) in &processes {
        let mode = match p.status.map(|s| s.mode) {
            Some(mode::RUNNING) => "running",
            Some(mode::SAFE_HOLD) => "safe hold",
            Some(_) => "unknown",
            None => "-",
        };
        let fault = p
            .status
            .filter(|s| s.mode == mode::SAFE_HOLD)
            .map_or("-".to_string(), |s| {
                format!("tick {}: {}", s.fault_tick, s.fault.as_str())
            });
        let beat = if p.beats == 0 {
            "none".to_string()
        } else {
            format!("{:.1} Hz", p.beats as f64 / secs)
        };
        let _ = writeln!(out, "  {name:<13} {mode:<11} {beat:<11} {fault}");
    }
    if processes.is_empty() {
        let _ = writeln!(out, "  (no process reported in the window)");
    }
    // Each process's tick timing since it started, from its newest heartbeat.
    let timed: Vec<_> = processes
        .iter()
        .filter_map(|(name, p)| p.last_beat.filter(|h| h.timed_ticks > 0).map(|h| (name, h)))
        .collect();
    if !timed.is_empty() {
        let _ = writeln!(
            out,
            "  timing        work p50 / p99 / max µs    late p99 / max µs   misses / ticks"
        );
        let us = |ns: u64| ns as f64 / 1e3;
        for (name, h) in timed {
            let [p50, p99, _, max] = h.exec_ns;
            let late = if h.late_ns[3] > 0 {
                format!("{:.0} / {:.0}", us(h.late_ns[1]), us(h.late_ns[3]))
            } else {
                "-".into()
            };
            let _ = writeln!(
                out,
                "  {:<13} {:<26} {late:<19} {} / {}",
                format!("{name}:"),
                format!("{:.0} / {:.0} / {:.0}", us(p50), us(p99), us(max)),
                h.deadline_misses,
                h.timed_ticks
            );
        }
    }
    let _ = writeln!(out, "  topic         rate        last seq");
    for t in [STATE, COMMAND, HEARTBEAT] {
        let s = seen.remove(t.name).unwrap_or_default();
        let last = s.last_seq.map_or("-".to_string(), |k| k.to_string());
        let _ = writeln!(
            out,
            "  {:<13} {:<11} {last}",
            t.name,
            format!("{:.1} Hz", s.count as f64 / secs)
        );
    }
    // Status and reset are events, not streams: how many the window saw.
    for t in [STATUS, RESET] {
        let n = seen.remove(t.name).unwrap_or_default().count;
        let _ = writeln!(out, "  {:<13} {n} seen", t.name);
    }
    Ok(out)
}

/// Prints one window of every running deployment (or of `prefix`); with `watch`, repeats
/// until interrupted.
pub fn run(prefix: Option<String>, window: Duration, watch: bool) -> Result<(), String> {
    loop {
        let prefixes = match &prefix {
            Some(p) => vec![p.clone()],
            None => deployments().map_err(|e| e.to_string())?,
        };
        if prefixes.is_empty() {
            outln!("no running deployment");
        }
        for p in &prefixes {
            crate::print_out(&sample(p, window)?)?;
        }
        if !watch {
            return Ok(());
        }
        if prefixes.is_empty() {
            std::thread::sleep(window);
        }
        outln!();
    }
}
