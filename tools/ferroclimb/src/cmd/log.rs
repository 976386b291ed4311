//! `ferroclimb log info | log csv` and `topic echo`: read an MCAP log, or a live topic.

use std::path::Path;

use crate::print_out;

/// Runs `f` with panics kept off the terminal: the logger turns a panic inside the MCAP reader
/// (a corrupt record) into an error of its own, which is what the user should read.
fn quietly<T>(f: impl FnOnce() -> T) -> T {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let out = f();
    std::panic::set_hook(hook);
    out
}

/// A name read from a file, printable: control characters (a terminal's escape sequences) shown
/// as `?`.
fn printable(name: &str) -> String {
    name.chars().map(|c| if c.is_control() { '?' } else { c }).collect()
}

/// The wheels' width the 3-D views draw: the rapier plant's, m.
pub(crate) fn wheel_width() -> f64 {
    2.0 * f64::from(ferroclimb_sim_rapier::physics::WHEEL_HALF_WIDTH)
}

/// The 3-D view of `scene`'s run `run` that a log writes Foxglove's channels from.
pub(crate) fn foxglove_view(scene: &ferroclimb::scene::schema::Scene, run: &str) -> ferroclimb_logger::View {
    ferroclimb_logger::View::of(scene, run, wheel_width(), Default::default())
}

/// Records the deployment `prefix` to `out` until it is silent for `idle_ms`; prints what it
/// recorded and lost per topic. With `scene`, the log also holds Foxglove's 3-D channels of
/// its run `run` (default: the first).
pub(crate) fn record(
    prefix: &str,
    out: &Path,
    (state_every, split_every_s): (u64, Option<u32>),
    idle_ms: u64,
    scene: Option<&Path>,
    run: Option<&str>,
) -> Result<(), String> {
    if state_every == 0 {
        return Err("--state-every 0; expected 1 or more".into());
    }
    if split_every_s == Some(0) {
        return Err("--split-every-s 0; expected 1 or more, or leave it out for one file".into());
    }
    let mut metadata = std::collections::BTreeMap::new();
    let foxglove = match scene {
        Some(path) => {
            let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
            let plan = ferroclimb::plan(&loaded.scene);
            let run = match run {
                Some(r) => plan
                    .iter()
                    .find(|p| p.name == r)
                    .map(|p| p.name.clone())
                    .ok_or_else(|| format!("{}: no run `{r}`", path.display()))?,
                None => plan.first().map(|p| p.name.clone()).ok_or("the scene has no run")?,
            };
            metadata.insert("scene".to_string(), loaded.scene.name.clone());
            metadata.insert("run".to_string(), run.clone());
            metadata.insert("dt".to_string(), format!("{:?}", loaded.scene.run.dt.get()));
            Some(foxglove_view(&loaded.scene, &run))
        }
        None => None,
    };
    let stop = ferroclimb_logger::StopRule {
        last_tick: u64::MAX,
        idle: std::time::Duration::from_millis(idle_ms),
    };
    let numbering = ferroclimb_logger::Numbering {
        state_every,
        joined_late: true,
    };
    let topics = ferroclimb::ipc::TopicSet::new(prefix);
    let options = ferroclimb_logger::RecordOptions {
        numbering,
        foxglove,
        metadata,
        split_every: split_every_s.map(|s| std::time::Duration::from_secs(u64::from(s))),
        // Ctrl-C or SIGTERM: take what is queued and finish the file (with its summary).
        finish: Some(super::stop_on_signal()?),
    };
    let recorded = ferroclimb_logger::record_with(&topics, out, stop, options, || {
        outln!("recording `{prefix}` to {}", out.display());
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
    })
    .map_err(|e| e.to_string())?;
    let list = |m: &ferroclimb_logger::Counts| m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
    print_out(&format!(
        "recorded {}
lost {}
",
        list(&recorded.counts),
        match list(&recorded.lost) {
            l if l.is_empty() => "nothing".to_string(),
            l => l,
        }
    ))
}

/// Topics, message counts, rates and duration of a log.
pub(crate) fn info(path: &Path) -> Result<(), String> {
    let info = quietly(|| ferroclimb_logger::info(path)).map_err(|e| e.to_string())?;
    outln!(
        "{}{}{}",
        path.display(),
        match info.files {
            1 => String::new(),
            n => format!(" and {} more files (the log was split)", n - 1),
        },
        if info.truncated {
            " (cut short: read up to its last complete chunk)"
        } else {
            ""
        }
    );
    let (mut first, mut last) = (u64::MAX, 0u64);
    for (topic, t) in &info.topics {
        let span = (t.span_ns.1 - t.span_ns.0) as f64 * 1e-9;
        let rate = if span > 0.0 {
            (t.count.saturating_sub(1)) as f64 / span
        } else {
            0.0
        };
        let backwards = match t.backwards {
            0 => String::new(),
            n => format!("  (log time went backwards {n} times)"),
        };
        let topic = printable(topic);
        outln!("  {topic:<10} {:>8} messages  {rate:>10.1} Hz{backwards}", t.count);
        first = first.min(t.span_ns.0);
        last = last.max(t.span_ns.1);
    }
    if first <= last {
        outln!("  duration {:.3} s", (last - first) as f64 * 1e-9);
    }
    if !info.lost.is_empty() {
        let lost: Vec<String> = info.lost.iter().map(|(t, n)| format!("{} {n}", printable(t))).collect();
        outln!("  lost {} (the `loss` channel says where)", lost.join(", "));
    }
    Ok(())
}

/// One topic of a log as CSV on stdout.
pub(crate) fn csv(path: &Path, topic: &str) -> Result<(), String> {
    quietly(|| ferroclimb_logger::csv(path, topic))
        .map_err(|e| e.to_string())
        .and_then(|t| print_out(&t))
}

/// Prints the messages of a live topic as JSON lines.
pub(crate) fn echo(topic: &str, prefix: String, count: Option<u64>, idle_ms: u64) -> Result<(), String> {
    let topics = ferroclimb::ipc::TopicSet::new(prefix);
    let idle = std::time::Duration::from_millis(idle_ms);
    ferroclimb_logger::echo(&topics, topic, count, idle, |line| outln!("{line}"))
        .map(|_| ())
        .map_err(|e| e.to_string())
}
