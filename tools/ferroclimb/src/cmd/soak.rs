//! `ferroclimb soak` and `ferroclimb chaos`: a wall-clock deployment run for a long time, or
//! killed again and again, with what a deployment on the robot must show: no deadline it
//! cannot keep, no watchdog trip, nothing lost, no memory growth; and after a kill, the safe
//! state in time, no stale command applied, the restart joined, nothing left in shared memory.
//! Not tests (they take the time they run): their tables go in docs/deployment.md.

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use ferroclimb::{
    ipc::{
        ActuatorCommand, RobotState, Status, TopicSet,
        messages::{NONE_APPLIED, mode},
        node,
        topics::{COMMAND, STATE, STATUS},
    },
    plan,
    scene::{
        LoadedScene,
        schema::{ClockName, Restart, WatchdogSpec},
        values::Positive,
    },
};

/// The scene at `path` with `seconds` of run, written beside it (its relative paths resolve
/// the same), wall clock only.
fn scene_for(path: &Path, seconds: f64, tag: &str) -> Result<(LoadedScene, PathBuf), String> {
    let mut loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    if loaded.scene.clock() != ClockName::WallClock {
        return Err(format!(
            "{}: its deployment runs in lockstep; soak and chaos run a wall-clock deployment (deployment: Deployment(clock: WallClock))",
            path.display()
        ));
    }
    let dt = loaded.scene.run.dt.get();
    let ticks = (seconds / dt).round().max(1.0);
    loaded.scene.run.duration = Positive::new(ticks * dt).ok_or("duration")?;
    let file = path
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!(".{tag}-{}.ron", std::process::id()));
    std::fs::write(&file, ferroclimb::scene::expand(&loaded.scene)).map_err(|e| format!("{}: {e}", file.display()))?;
    Ok((loaded, file))
}

/// The drives of a hardware scene, served in this process.
fn emulator(loaded: &LoadedScene) -> Result<ferroclimb_emulator::Emulator, String> {
    let (drives, robot, address, framing) = ferroclimb_emulator::from_scene(&loaded.scene)?;
    ferroclimb_emulator::Emulator::start(&drives, robot, address, framing)
        .map_err(|e| format!("cannot emulate the drives on {address}: {e}"))
}

/// `launch FILE --prefix PREFIX --out OUT` of this executable.
fn launch(file: &Path, prefix: &str, out: &Path) -> Result<Child, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    Command::new(exe)
        .arg("launch")
        .arg(file)
        .args(["--prefix", prefix])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot launch: {e}"))
}

/// The deployment's processes now: (name, pid), from their command lines.
fn members(prefix: &str) -> Vec<(String, u32)> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let is_member = args.get(1).is_some_and(|a| a == "process")
            && args.windows(2).any(|w| w[0] == "--prefix" && w[1].starts_with(prefix));
        if let (true, Some(i)) = (is_member, args.iter().position(|a| a == "--name")) {
            out.push((args.get(i + 1).cloned().unwrap_or_default(), pid));
        }
    }
    out.sort();
    out
}

/// A process's resident memory and the private (anonymous) part of it, KiB. The rest is its
/// binary's pages and the shared memory it maps, which a leak does not raise.
fn rss_kib(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    Some((field("VmRSS:")?, field("RssAnon:")?))
}

/// Waits for a child, at most `limit`; kills it past that.
fn finish(mut child: Child, limit: Duration) -> (Option<i32>, String) {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if !matches!(child.try_wait(), Ok(Some(_))) {
        let _ = child.kill();
    }
    match child.wait_with_output() {
        Ok(o) => (
            o.status.code(),
            format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            ),
        ),
        Err(e) => (None, e.to_string()),
    }
}

fn json_file(path: &Path) -> serde_json::Value {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// Runs the scene's first run on the wall clock for `minutes` and prints what it kept.
pub(crate) fn soak(path: &Path, minutes: f64, emulate: bool, out: &Path) -> Result<(), String> {
    let (loaded, file) = scene_for(path, minutes * 60.0, "soak")?;
    let _drives = if emulate { Some(emulator(&loaded)?) } else { None };
    let prefix = format!(
        "soak/{}-{}",
        std::process::id(),
        node::nonce().map_err(|e| e.to_string())?
    );
    // The hypervisor's share of the soak: a real-time thread woken late without being preempted
    // is often a vCPU that was not running.
    let steal0 = ferroclimb_realtime::usage::steal_ms();
    let child = launch(&file, &prefix, out)?;
    // Memory sampled each second: its floor over the first minute after a warm-up and over the
    // run's second half (a leak raises the floor; working memory that comes and goes — the
    // logger's swings by 2 MiB between samples — does not), and the peak of every sample, the
    // shutdown's too (a logger writes the MCAP summary as it exits). The warm-up is 30 s: the
    // logger's heap grows over its first 20 s or so (5.1 → 6.7 MiB in per-second samples of a
    // 3-minute soak, 2026-12-22), and a floor taken from 10 s counted that start-up as growth.
    // After it the logger grows only in steps, as its MCAP chunk index fills the heap
    // (docs/deployment.md). The later floor is over the second half, not the last minute: a
    // logger splitting its file every minute swings between floors 2 MiB apart and may sit on
    // the upper one for a whole minute (2026-12-23: last-minute floor +1828 KiB, the minutes
    // before back on the first minute's floor). Every sample goes to `rss.csv`.
    let mut first: BTreeMap<String, u64> = BTreeMap::new();
    let mut last: BTreeMap<String, u64> = BTreeMap::new();
    let (mut first_anon, mut last_anon): (BTreeMap<String, u64>, BTreeMap<String, u64>) = Default::default();
    let mut peak: BTreeMap<String, u64> = BTreeMap::new();
    let run_ends = Duration::from_secs_f64((minutes * 60.0 - 2.0).max(10.0));
    let (warm, first_ends) = (Duration::from_secs(30), Duration::from_secs(90));
    let mut samples = String::from("t_s,process,rss_kib,anon_kib\n");
    let last_starts = (run_ends / 2)
        .max(first_ends)
        .min(run_ends.saturating_sub(Duration::from_secs(10)));
    let started = Instant::now();
    let mut child = Some(child);
    let total = (minutes * 60.0).ceil() as usize;
    let mut progress = super::progress::Progress::new("soak", "s", total);
    while let Some(c) = child.as_mut() {
        if matches!(c.try_wait(), Ok(Some(_))) {
            break;
        }
        progress.update((started.elapsed().as_secs() as usize).min(total));
        if started.elapsed() > Duration::from_secs_f64(minutes * 60.0 + 120.0) {
            break;
        }
        for (name, pid) in members(&prefix) {
            if let Some((kib, anon)) = rss_kib(pid) {
                let at = started.elapsed();
                samples += &format!("{:.1},{name},{kib},{anon}\n", at.as_secs_f64());
                let floor = |m: &mut BTreeMap<String, u64>, kib: u64| {
                    let f = m.entry(name.clone()).or_insert(kib);
                    *f = (*f).min(kib);
                };
                if (warm..first_ends).contains(&at) {
                    floor(&mut first, kib);
                    floor(&mut first_anon, anon);
                }
                if (last_starts..run_ends).contains(&at) {
                    floor(&mut last, kib);
                    floor(&mut last_anon, anon);
                }
                let top = peak.entry(name.clone()).or_insert(kib);
                *top = (*top).max(kib);
            }
        }
        std::thread::sleep(Duration::from_secs(1));
    }
    progress.finish();
    let steal = steal0.zip(ferroclimb_realtime::usage::steal_ms()).map(|(a, b)| b - a);
    let (code, said) = finish(child.take().ok_or("no launch")?, Duration::from_secs(60));
    let _ = std::fs::remove_file(&file);
    let run = plan(&loaded.scene).first().map(|p| p.name.clone()).unwrap_or_default();
    let rss = out.join("rss.csv");
    std::fs::write(&rss, samples).map_err(|e| format!("{}: {e}", rss.display()))?;
    let timing = json_file(&out.join("timing.json"));
    let metrics = json_file(&out.join("metrics.json"));
    // A trip latches the backend's fault until a reset, which a soak never sends.
    let trips = usize::from(said.contains("watchdog: no fresh command"));
    let mut table = format!(
        "soak of `{}`: {minutes} min on the wall clock, launch exit {}\n\n| process | ticks timed | deadline misses | late p99 / max µs | exec p99 / max µs | RSS floor, first minute → second half KiB | growth KiB | of it private (RssAnon) KiB | peak KiB (with the exit) |\n|---|---|---|---|---|---|---|---|---|\n",
        loaded.scene.name,
        code.map_or("none (killed)".to_string(), |c| c.to_string())
    );
    let num = |v: &serde_json::Value| v.as_f64().map_or("—".to_string(), |x| format!("{x:.0}"));
    let names: std::collections::BTreeSet<&String> = first
        .keys()
        .chain(timing[&run].as_object().map(|m| m.keys()).into_iter().flatten())
        .collect();
    for name in names {
        let t = &timing[&run][name];
        let (late, exec) = (&t["late"], &t["exec"]);
        let misses = late["deadline_misses"].as_u64().unwrap_or(0) + exec["deadline_misses"].as_u64().unwrap_or(0);
        let (a, b) = (first.get(name), last.get(name));
        let growth = |a: Option<&u64>, b: Option<&u64>| match (a, b) {
            (Some(a), Some(b)) => (*b as i64 - *a as i64).to_string(),
            _ => "—".into(),
        };
        table += &format!(
            "| {name} | {} | {misses} | {} / {} | {} / {} | {} → {} | {} | {} | {} |\n",
            exec["ticks"].as_u64().unwrap_or(0),
            num(&late["p99_us"]),
            num(&late["max_us"]),
            num(&exec["p99_us"]),
            num(&exec["max_us"]),
            a.map_or("—".into(), u64::to_string),
            b.map_or("—".into(), u64::to_string),
            growth(a, b),
            growth(first_anon.get(name), last_anon.get(name)),
            peak.get(name).map_or("—".into(), u64::to_string)
        );
    }
    // Why the late states were late, per process that had any.
    for (name, causes) in timing[&run].as_object().into_iter().flatten() {
        if let Some(c) = causes["late_causes"].as_object() {
            let listed: Vec<String> = c.iter().map(|(k, v)| format!("{k} {v}")).collect();
            table += &format!("\n{name}: states over a period late, by cause: {}", listed.join(", "));
        }
    }
    if let Some(ms) = steal {
        table += &format!("\nCPU time stolen by the hypervisor over the soak: {ms:.0} ms");
    }
    let log = &metrics["log"][&run];
    let sum = |v: &serde_json::Value| {
        v.as_object()
            .map_or(0, |m| m.values().filter_map(|n| n.as_u64()).sum::<u64>())
    };
    let (recorded, lost) = (sum(&log["recorded"]), sum(&log["lost"]));
    table += &format!(
        "\nwatchdog trips: {trips}\nlog: {} messages published, {recorded} recorded, {lost} lost ({})\n",
        recorded + lost,
        log["lost"]
    );
    crate::print_out(&table)
}

/// What one kill showed.
struct Kill {
    victim: String,
    at_s: f64,
    safe_ms: Option<f64>,
    by: String,
    stale: u64,
    restarted: Option<bool>,
    reconnected: Option<bool>,
    left: usize,
    exit: Option<i32>,
}

/// Kills a random process of the deployment, `kills` times, one short deployment each.
pub(crate) fn chaos(path: &Path, kills: u32, seed: u64, emulate: bool, out: &Path) -> Result<(), String> {
    let (loaded, file) = scene_for(path, 4.0, "chaos")?;
    let _drives = if emulate { Some(emulator(&loaded)?) } else { None };
    let run = plan(&loaded.scene).first().map(|p| p.name.clone()).unwrap_or_default();
    let processes = loaded.scene.deployment.processes.clone();
    let backend = processes
        .iter()
        .find(|p| p.plugins.contains(&ferroclimb::scene::schema::PluginName::Backend))
        .map(|p| p.name.clone())
        .unwrap_or_default();
    let mut rng = ferroclimb::model::noise::NoiseSource::new(seed, 11);
    let watch = node::open_node(&format!("ferroclimb-chaos-{}", std::process::id())).map_err(|e| e.to_string())?;
    let mut kills_seen = Vec::new();
    let mut progress = super::progress::Progress::new("chaos", "kills", kills as usize);
    for i in 0..kills {
        progress.update(i as usize);
        let spec = &processes[(rng.next_u64() % processes.len() as u64) as usize];
        let at = Duration::from_secs_f64(rng.uniform(0.8, 2.4));
        let prefix = format!("chaos/{}/{i}", std::process::id());
        let run_prefix = format!("{prefix}/{run}");
        let dir = out.join(format!("kill{i}"));
        let child = launch(&file, &prefix, &dir)?;
        // Join the run's topics once its processes made them (never before: the launcher
        // refuses services someone holds).
        let t0 = Instant::now();
        while node::services_under(&run_prefix).map_or(true, |s| s.len() < 4) && t0.elapsed() < Duration::from_secs(20)
        {
            std::thread::sleep(Duration::from_millis(10));
        }
        let topics = TopicSet::new(&run_prefix);
        let status = node::subscriber::<Status>(&watch, &topics, &STATUS).map_err(|e| e.to_string())?;
        let state = node::subscriber::<RobotState>(&watch, &topics, &STATE).map_err(|e| e.to_string())?;
        let command = node::subscriber::<ActuatorCommand>(&watch, &topics, &COMMAND).map_err(|e| e.to_string())?;
        let victim_pid = loop {
            if let Some((_, pid)) = members(&run_prefix).into_iter().find(|(n, _)| *n == spec.name) {
                break Some(pid);
            }
            if t0.elapsed() > Duration::from_secs(20) {
                break None;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut last_sent = 0u64;
        let drain_commands = |last: &mut u64| {
            let mut lowest = None::<u64>;
            while let Ok(Some(c)) = command.receive() {
                lowest = Some(lowest.map_or(c.sent, |l: u64| l.min(c.sent)));
                *last = c.sent;
            }
            lowest
        };
        let start = Instant::now();
        while start.elapsed() < at {
            drain_commands(&mut last_sent);
            while let Ok(Some(_)) = state.receive() {}
            while let Ok(Some(_)) = status.receive() {}
            std::thread::sleep(Duration::from_millis(2));
        }
        // Signalled from here, not through kill(1): its fork and exec (2–5 ms) would count
        // in the time to the safe state.
        let killed_at = Instant::now();
        if let Some(pid) = victim_pid.and_then(|p| libc::pid_t::try_from(p).ok()) {
            // SAFETY: kill(2) takes plain integers and touches no memory of ours.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
        }
        let before_kill = last_sent;
        // Watch until the launch ends: the first hold of another process, every state after it.
        let (mut safe_ms, mut by, mut fault_tick) = (None, String::new(), None::<u64>);
        let mut stale = 0u64;
        let mut reconnected = None;
        let mut restarted = None;
        let restarts = matches!(spec.restart, Restart::OnFailure { .. });
        let mut child = child;
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline && !matches!(child.try_wait(), Ok(Some(_))) {
            while let Ok(Some(s)) = status.receive() {
                if s.mode == mode::SAFE_HOLD && s.process.as_str() != spec.name && safe_ms.is_none() {
                    safe_ms = Some(killed_at.elapsed().as_secs_f64() * 1e3);
                    by = format!("{}: {}", s.process.as_str(), s.fault.as_str());
                    fault_tick = Some(s.fault_tick);
                }
            }
            while let Ok(Some(s)) = state.receive() {
                // No reset is sent: after the hold began, no command may be applied at all.
                if fault_tick.is_some_and(|f| s.seq > f + 1) && s.applied != NONE_APPLIED {
                    stale += 1;
                }
            }
            if let Some(low) = drain_commands(&mut last_sent)
                && restarts
                && low < before_kill
            {
                reconnected = Some(true);
            }
            if restarts
                && restarted.is_none()
                && members(&run_prefix)
                    .iter()
                    .any(|(n, p)| *n == spec.name && Some(*p) != victim_pid)
            {
                restarted = Some(true);
            }
            // Often enough that seeing the hold adds a fraction of a tick to its time.
            std::thread::sleep(Duration::from_micros(100));
        }
        if restarts {
            restarted.get_or_insert(false);
            reconnected.get_or_insert(false);
        }
        let (exit, _) = finish(child, Duration::from_secs(30));
        // Our own ports first: they hold the services too.
        drop((status, state, command));
        // What the deployment left in shared memory once its processes are gone (a fresh
        // node cleans up dead nodes first, as every process of ferroclimb does at start).
        drop(node::open_node(&format!(
            "ferroclimb-chaos-check-{}",
            std::process::id()
        )));
        let left = node::services_under(&prefix).map_or(0, |s| s.len());
        kills_seen.push(Kill {
            victim: spec.name.clone(),
            at_s: at.as_secs_f64(),
            safe_ms,
            by,
            stale,
            restarted,
            reconnected,
            left,
            exit,
        });
    }
    progress.update(kills as usize);
    progress.finish();
    drop(watch);
    let _ = std::fs::remove_file(&file);
    // The backend's watchdog: a dead controller's robot must be held within it. In wall time
    // it counts from the controller's last command and trips at the last check before the
    // limit, so the hold comes within the limit itself; in ticks it counts missed ticks, from
    // the first state the controller did not answer (up to a period after the kill) to the end
    // of the wait for the last one (a period after that): give or take two periods.
    let dt_ms = loaded.scene.run.dt.get() * 1e3;
    let (watchdog_ms, bound, within_what) = match loaded.scene.deployment.watchdog() {
        WatchdogSpec::Millis(ms) => (f64::from(ms), f64::from(ms), "within the watchdog"),
        WatchdogSpec::Ticks(n) => (
            f64::from(n) * dt_ms,
            f64::from(n + 2) * dt_ms,
            "within the watchdog and two periods",
        ),
    };
    let mut table = format!(
        "chaos on `{}` ({kills} kills, seed {seed}; backend `{backend}`, its watchdog {watchdog_ms} ms)\n\n| # | killed | at s | safe state after ms | held by | stale commands applied | restarted | reconnected | services left | launch exit |\n|---|---|---|---|---|---|---|---|---|---|\n",
        loaded.scene.name
    );
    let yes = |b: Option<bool>| b.map_or("—", |b| if b { "yes" } else { "no" });
    for (i, k) in kills_seen.iter().enumerate() {
        table += &format!(
            "| {i} | {} | {:.2} | {} | {} | {} | {} | {} | {} | {} |\n",
            k.victim,
            k.at_s,
            k.safe_ms.map_or("—".into(), |m| format!("{m:.1}")),
            if k.by.is_empty() {
                "—".to_string()
            } else {
                ferroclimb::scene::error::elide(&k.by).into_owned()
            },
            k.stale,
            yes(k.restarted),
            yes(k.reconnected),
            k.left,
            k.exit.map_or("—".into(), |c| c.to_string())
        );
    }
    let worst = |f: &dyn Fn(&Kill) -> Option<f64>| {
        kills_seen
            .iter()
            .filter_map(f)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    // A controller's death is what the backend's watchdog is for; others are held by
    // whoever sees them first (the controller's link timeout for a dead backend).
    let controllers: Vec<f64> = kills_seen
        .iter()
        .filter(|k| k.by.starts_with(&format!("{backend}: watchdog")))
        .filter_map(|k| k.safe_ms)
        .collect();
    let within = controllers.iter().filter(|m| **m <= bound).count();
    table += &format!(
        "\nkills held by the backend's watchdog: {}, of them {within_what} ({bound} ms): {within}",
        controllers.len(),
    );
    table += &format!(
        "\nworst time to the safe state: {} ms; stale commands applied: {}; services left: {}\n",
        worst(&|k| k.safe_ms).map_or("—".into(), |m| format!("{m:.1}")),
        kills_seen.iter().map(|k| k.stale).sum::<u64>(),
        kills_seen.iter().map(|k| k.left).sum::<usize>()
    );
    crate::print_out(&table)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_process_memory_reads_as_its_resident_and_private_parts() {
        let (rss, anon) = super::rss_kib(std::process::id()).expect("this process's /proc status");
        assert!(anon > 0 && anon <= rss, "RssAnon {anon} KiB of VmRSS {rss} KiB");
        assert_eq!(super::rss_kib(u32::MAX), None);
    }
}
