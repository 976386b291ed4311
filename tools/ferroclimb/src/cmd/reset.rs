//! `ferroclimb reset`: leave the safe state of a running deployment.

/// Publishes one `Reset` on the deployment's reset topic, then waits up to 2 s for the
/// processes that were in their safe state to report running again; says which did not.
pub(crate) fn run(prefix: &str) -> Result<(), String> {
    use ferroclimb::ipc::{
        Reset, Status, Text, TopicSet,
        messages::mode,
        node,
        topics::{RESET, STATUS},
    };
    use std::{collections::BTreeMap, time::Duration};
    let topics = TopicSet::new(prefix);
    let n = node::open_node("ferroclimb-reset").map_err(|e| e.to_string())?;
    let status = node::subscriber::<Status>(&n, &topics, &STATUS).map_err(|e| e.to_string())?;
    let publisher = node::publisher::<Reset>(&n, &topics, &RESET).map_err(|e| e.to_string())?;
    let mut latest: BTreeMap<String, Status> = BTreeMap::new();
    let drain = |latest: &mut BTreeMap<String, Status>| {
        while let Ok(Some(s)) = status.receive() {
            latest.insert(s.process.as_str().to_string(), *s);
        }
    };
    // Status keeps one sample of history per process: the mode each is in now.
    std::thread::sleep(Duration::from_millis(20));
    drain(&mut latest);
    let stamp_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let by = format!("ferroclimb reset (pid {})", std::process::id());
    let message = Reset {
        seq: 0,
        stamp_ns,
        by: Text::new(&by),
    };
    // The topic keeps no history (a process started later must not act on it), so the reset
    // reaches the processes running now, or nobody.
    let delivered = publisher.send_copy(message).map_err(|e| format!("{e:?}"))?;
    if delivered == 0 {
        return Err(format!(
            "no process listens on {}; is the deployment running?",
            topics.service_name(&RESET)
        ));
    }
    // Keep the publisher alive until the processes have taken the sample: a sample whose
    // publisher is gone is never received.
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(10));
        drain(&mut latest);
        if latest.values().all(|s| s.mode == mode::RUNNING) && start.elapsed() > Duration::from_millis(200) {
            break;
        }
    }
    outln!(
        "reset sent to {delivered} subscriber(s) of {}",
        topics.service_name(&RESET)
    );
    let mut held = Vec::new();
    for (name, s) in &latest {
        if s.mode == mode::RUNNING {
            outln!("  {name:<12} running");
        } else {
            outln!("  {name:<12} safe hold: {}", s.fault.as_str());
            held.push(format!("`{name}` ({})", s.fault.as_str()));
        }
    }
    if held.is_empty() {
        Ok(())
    } else {
        Err(format!("still in the safe state after 2 s: {}", held.join(", ")))
    }
}
