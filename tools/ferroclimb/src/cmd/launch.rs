//! `ferroclimb launch`: each planned run as the processes of the scene's deployment section
//! (default: logger, controller and simulator), joined by iceoryx2, supervised and stopped
//! together.
//!
//! The logger starts first (so it misses nothing), then the controller, then the backend.
//! Ctrl-C or SIGTERM to the launcher stops all of them and exits with 130; a process that fails
//! is named, with its exit status, and the launch fails.

use std::{
    path::{Path, PathBuf},
    process::{Child, Command, ExitCode, ExitStatus},
    time::{Duration, Instant},
};

use std::sync::atomic::{AtomicBool, Ordering};

use ferroclimb::{
    Role, Simulation,
    bridge::{LateCauses, LinkClock, LinkSettings, LinkTiming, Watchdog},
    ipc::TopicSet,
    plan,
    report::trace_file,
    scene::schema::{ClockName, PluginName, ProcessSpec, Restart, Scene, WatchdogSpec},
};

/// Exit code after Ctrl-C or SIGTERM (128 + SIGINT, as shells report it).
const INTERRUPTED: i32 = 130;

/// Exit code of a process whose run ended on a latched fault (its trace is still written).
const FAULTED: u8 = 3;

/// The hidden `process` role that runs `plugin`.
fn role_of(plugin: PluginName) -> &'static str {
    match plugin {
        PluginName::Backend => "sim",
        PluginName::Controller => "ctrl",
        PluginName::Logger => "log",
        PluginName::Zenoh => "link",
    }
}

/// How one process of a deployment joins it.
pub struct ProcessArgs<'a> {
    /// `sim`, `ctrl` or `log`.
    pub role: &'a str,
    /// The scene file.
    pub path: &'a Path,
    /// The planned run.
    pub run: &'a str,
    /// The deployment's topic prefix.
    pub prefix: &'a str,
    /// The process's name (default: the role).
    pub name: Option<String>,
    /// Where the controller and logger write.
    pub out: Option<PathBuf>,
    /// Overrides the deployment's link timeout, ms.
    pub timeout_ms: Option<u64>,
    /// The deployment's logger is not started: nothing waits for it.
    pub without_logger: bool,
}

/// One process of a deployment: `sim`, `ctrl` or `log` of one run.
pub fn process(args: ProcessArgs<'_>) -> ExitCode {
    let (role, run) = (args.role.to_string(), args.run.to_string());
    match play(args) {
        Ok(false) => ExitCode::SUCCESS,
        Ok(true) => ExitCode::from(FAULTED),
        Err(message) => {
            eprintln!("error: {role} process of run `{run}`: {message}");
            ExitCode::FAILURE
        }
    }
}

/// The link settings of a deployment's process.
fn link(s: &Scene, name: &str, timeout_ms: Option<u64>, without_logger: bool) -> LinkSettings {
    let d = &s.deployment;
    LinkSettings {
        timeout: Duration::from_millis(timeout_ms.unwrap_or(d.link_timeout_ms)),
        clock: match s.clock() {
            ClockName::Lockstep => LinkClock::Lockstep,
            ClockName::WallClock => LinkClock::WallClock {
                watchdog: match d.watchdog() {
                    WatchdogSpec::Ticks(n) => Watchdog::Ticks(n),
                    WatchdogSpec::Millis(ms) => Watchdog::Time(Duration::from_millis(u64::from(ms))),
                },
            },
        },
        process: name.to_string(),
        round_trips: None,
        wait_for_logger: !without_logger && d.processes.iter().any(|p| p.plugins.contains(&PluginName::Logger)),
    }
}

/// Plays one role; returns whether the run ended on a fault.
fn play(args: ProcessArgs<'_>) -> Result<bool, String> {
    let loaded = crate::registry().load(args.path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    let run = args.run;
    let plan = plan(s)
        .into_iter()
        .find(|p| p.name == run)
        .ok_or_else(|| format!("the scene has no run `{run}`"))?;
    let topics = TopicSet::new(args.prefix);
    let name = args.name.unwrap_or_else(|| args.role.to_string());
    let mut link = link(s, &name, args.timeout_ms, args.without_logger);
    apply_realtime(s, &name, args.role, args.out.as_deref(), run)?;
    tracing::info!(process = %name, role = args.role, run, prefix = args.prefix, "started");
    if args.role == "link" {
        return zenoh_link(args.path, s, &topics, &name, args.out.as_deref(), run);
    }
    if args.role == "log" {
        let dir = args.out.ok_or("the logger needs --out")?;
        let stop = ferroclimb_logger::StopRule {
            last_tick: ferroclimb::plan::ticks(s).saturating_sub(1),
            idle: link.timeout,
        };
        let path = dir.join(format!("{run}.mcap"));
        let options = ferroclimb_logger::RecordOptions {
            foxglove: Some(crate::cmd::log::foxglove_view(s, run)),
            metadata: [
                ("scene", s.name.clone()),
                ("run", run.to_string()),
                ("dt", format!("{:?}", s.run.dt.get())),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
            split_every: s
                .deployment
                .log
                .split_every_s
                .map(|secs| Duration::from_secs(u64::from(secs))),
            ..Default::default()
        };
        // The launcher's SIGTERM (the run's other processes have ended) or Ctrl-C.
        let options = ferroclimb_logger::RecordOptions {
            finish: Some(super::stop_on_signal()?),
            ..options
        };
        let recorded = ferroclimb_logger::record_with(&topics, &path, stop, options, || {
            use std::io::Write;
            // The launcher starts the other processes once the logger has subscribed.
            let mut out = std::io::stdout();
            let _ = writeln!(out, "ready");
            let _ = out.flush();
        })
        .map_err(|e| e.to_string())?;
        if recorded.lost.values().any(|n| *n > 0) {
            tracing::warn!(lost = ?recorded.lost, "the log lost messages");
        }
        let counts = serde_json::json!({"recorded": recorded.counts, "lost": recorded.lost});
        std::fs::create_dir_all(runs_dir(&dir)).map_err(|e| e.to_string())?;
        std::fs::write(log_counts_path(&dir, run), counts.to_string()).map_err(|e| e.to_string())?;
        return Ok(false);
    }
    let role = match args.role {
        "sim" => {
            link.round_trips = std::env::var_os("FERROCLIMB_ROUND_TRIPS").map(PathBuf::from);
            Role::Sim { topics, link }
        }
        "ctrl" => Role::Ctrl { topics, link },
        other => return Err(format!("unknown role `{other}`; expected sim, ctrl, log or link")),
    };
    let is_ctrl = matches!(role, Role::Ctrl { .. });
    let mut sim = Simulation::with_role(s, &plan, &role).map_err(|e| e.to_string())?;
    sim.run_to_end();
    let timing = sim.world().get_resource::<LinkTiming>().cloned();
    let result = sim.finish();
    if let (Some(timing), Some(dir)) = (&timing, &args.out) {
        std::fs::create_dir_all(runs_dir(dir)).map_err(|e| e.to_string())?;
        std::fs::write(timing_path(dir, run, &name), timing_text(timing)).map_err(|e| e.to_string())?;
    }
    if let Some(fault) = &result.fault {
        eprintln!("{name} process of run `{run}`: {fault}");
    }
    let faulted = result.fault.is_some();
    if is_ctrl {
        let dir = args.out.ok_or("the controller process needs --out")?;
        std::fs::create_dir_all(runs_dir(&dir)).map_err(|e| e.to_string())?;
        crate::cmd::run::save_weights(&dir, &result)?;
        trace_file::write(&trace_path(&dir, run), &result).map_err(|e| e.to_string())?;
    } else if let (Some(fault), Some(dir)) = (&result.fault, &args.out) {
        // The backend's fault is not in the controller's trace: hand it to the launcher, so a
        // run whose backend held the robot never passes as a success.
        std::fs::create_dir_all(runs_dir(dir)).map_err(|e| e.to_string())?;
        std::fs::write(fault_path(dir, run, &name), fault.to_string()).map_err(|e| e.to_string())?;
    }
    Ok(faulted)
}

/// The deployment's zenoh link to the operator station, until the launcher's SIGTERM; what it
/// forwarded and refused goes to the launcher for the run's notes.
fn zenoh_link(
    path: &Path,
    s: &Scene,
    topics: &TopicSet,
    name: &str,
    out: Option<&Path>,
    run: &str,
) -> Result<bool, String> {
    let spec = s
        .deployment
        .zenoh
        .clone()
        .ok_or("the deployment has no `zenoh` section")?;
    let base = path.parent().unwrap_or(Path::new("."));
    let users = spec.auth.as_ref().map(|a| match a {
        ferroclimb::scene::schema::LinkAuth::UserPassword { users } => base.join(users),
    });
    let stop = super::stop_on_signal()?;
    let link = ferroclimb_link::robot::RobotLink {
        spec,
        users,
        process: name.to_string(),
    };
    let report = ferroclimb_link::robot::run(topics, &link, &stop, || {
        use std::io::Write;
        // The launcher starts the other processes once the link listens.
        let mut out = std::io::stdout();
        let _ = writeln!(out, "ready");
        let _ = out.flush();
    })
    .map_err(|e| e.to_string())?;
    if let Some(dir) = out {
        std::fs::create_dir_all(runs_dir(dir)).map_err(|e| e.to_string())?;
        let json = serde_json::json!({
            "forwarded": report.forwarded, "admitted": report.admitted,
            "refused": report.refused, "refusals": report.refusals, "holds": report.holds,
        });
        std::fs::write(link_counts_path(dir, run), json.to_string()).map_err(|e| e.to_string())?;
    }
    Ok(false)
}

/// The real-time settings of process `name` (the scene's, or on the wall clock the default of
/// a backend or controller process), applied in this, the main thread, before any other
/// starts. A refusal fails the process if the scene says `refused: Fail`; otherwise it is
/// logged and left for the launcher, which lists it in the run's output.
/// A deployment's real-time section as the settings a process applies to itself.
pub(crate) fn settings_of(rt: &ferroclimb::scene::schema::Realtime) -> ferroclimb_realtime::Settings {
    use ferroclimb::scene::schema::SchedPolicy;
    use ferroclimb_realtime::Policy;
    ferroclimb_realtime::Settings {
        policy: rt.policy.map(|p| match p {
            SchedPolicy::Normal { nice } => Policy::Normal { nice: i32::from(nice) },
            SchedPolicy::Fifo { priority } => Policy::Fifo {
                priority: i32::from(priority),
            },
            SchedPolicy::RoundRobin { priority } => Policy::RoundRobin {
                priority: i32::from(priority),
            },
        }),
        cpus: rt.cpus.iter().map(|&c| usize::from(c)).collect(),
        lock_memory: rt.lock_memory,
        prefault_stack_kib: rt.prefault_stack_kib as usize,
    }
}

fn apply_realtime(s: &Scene, name: &str, role: &str, out: Option<&Path>, run: &str) -> Result<(), String> {
    use ferroclimb::scene::schema::{OnRefusal, Realtime};
    let spec = s.deployment.processes.iter().find(|p| p.name == name);
    let wall_default = (s.clock() == ClockName::WallClock && role != "log").then(Realtime::wall_clock_default);
    let Some(rt) = spec.and_then(|p| p.realtime.clone()).or(wall_default) else {
        return Ok(());
    };
    let applied = settings_of(&rt).apply();
    tracing::info!(process = name, applied = ?applied.applied, "real-time settings");
    if applied.refused.is_empty() {
        return Ok(());
    }
    let refused: Vec<String> = applied.refused.iter().map(ToString::to_string).collect();
    if rt.refused == OnRefusal::Fail {
        return Err(format!("real-time setting {}", refused.join("; ")));
    }
    tracing::warn!(process = name, "real-time: {}", refused.join("; "));
    if let Some(dir) = out {
        std::fs::create_dir_all(runs_dir(dir)).map_err(|e| e.to_string())?;
        std::fs::write(realtime_path(dir, run, name), refused.join("\n")).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Where a process leaves its tick timing.
pub(crate) fn timing_path(out: &Path, run: &str, process: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.{process}.timing"))
}

/// A process's timing as a line per histogram: `name count p50 p99 p999 max misses` (ns).
fn timing_text(t: &LinkTiming) -> String {
    let mut text = String::new();
    for (name, h) in [("exec", &t.exec), ("late", &t.late)] {
        let s = h.summary();
        if s.count > 0 {
            text += &format!(
                "{name} {} {} {} {} {} {}\n",
                s.count, s.p50, s.p99, s.p999, s.max, s.misses
            );
        }
    }
    if t.late_causes.total() > 0 {
        let counts: Vec<String> = t.late_causes.counts.iter().map(u64::to_string).collect();
        text += &format!("late_causes {}\n", counts.join(" "));
    }
    text
}

/// Reads [`timing_text`] back as JSON: `{"exec": {"ticks": .., "p50_us": .., ...}, ...}`, and
/// the late states by cause, `"late_causes": {"preempted": .., ...}`, where there were any.
pub(crate) fn timing_json(text: &str) -> serde_json::Value {
    let mut map = serde_json::Map::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        let n = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        let us = |i: usize| n(i) as f64 / 1e3;
        if f.first() == Some(&"late_causes") {
            let causes = LateCauses::ALL.iter().enumerate();
            let causes: serde_json::Map<String, serde_json::Value> =
                causes.map(|(i, c)| (c.name().to_string(), n(i + 1).into())).collect();
            map.insert("late_causes".into(), causes.into());
        } else if let Some(name) = f.first() {
            map.insert(
                (*name).to_string(),
                serde_json::json!({"ticks": n(1), "p50_us": us(2), "p99_us": us(3), "p999_us": us(4),
                                   "max_us": us(5), "deadline_misses": n(6)}),
            );
        }
    }
    serde_json::Value::Object(map)
}

/// Where a process leaves the real-time settings the OS refused it.
fn realtime_path(out: &Path, run: &str, process: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.{process}.realtime"))
}

/// Adds `"log": {run: {"recorded": {...}, "lost": {...}}}` to a written `metrics.json`.
fn add_log_counts(path: &Path, logs: serde_json::Map<String, serde_json::Value>) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut metrics: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(m) = metrics.as_object_mut() {
        m.insert("log".into(), serde_json::Value::Object(logs));
    }
    let text = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
    std::fs::write(path, text + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// What the logger of a run recorded and lost (JSON), for the launcher.
fn log_counts_path(out: &Path, run: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.log.json"))
}

fn link_counts_path(out: &Path, run: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.link.json"))
}

fn runs_dir(out: &Path) -> PathBuf {
    out.join(".runs")
}

/// Where a process other than the controller leaves the fault it ended with.
fn fault_path(out: &Path, run: &str, process: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.{process}.fault"))
}

fn trace_path(out: &Path, run: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.trace"))
}

/// One started process of a deployment.
struct Member {
    name: String,
    plugin: PluginName,
    child: Child,
    status: Option<ExitStatus>,
    restart: Restart,
    /// Restarts so far in this run, and what each one followed.
    restarts: Vec<String>,
}

impl Member {
    fn describe(&self) -> String {
        format!("process `{}` ({:?})", self.name, self.plugin)
    }
}

/// A deployment starts only on services nobody but a listening tool holds: a process that
/// opened one of them first (a stray tool, another launch under the same `--prefix`) would
/// take the one publisher a topic allows, or feed it what it should not, and the run would fail
/// later with a stale input. `topic echo` and `top` only listen: an operator may start them
/// first, as one watches a topic before the robot comes up.
fn refuse_squatters(prefix: &str) -> Result<(), String> {
    let held = ferroclimb::ipc::node::services_held_under(prefix).map_err(|e| e.to_string())?;
    match held.as_slice() {
        [] => Ok(()),
        [first, ..] => Err(format!(
            "service `{first}` is already held by another process before the deployment started ({} service{} under prefix `{prefix}`); stop that process, or launch without --prefix to get a fresh one",
            held.len(),
            if held.len() == 1 { "" } else { "s" }
        )),
    }
}

/// Starts the deployment's processes for every planned run, one run after another, then
/// writes the outputs (and leaves each run's `<run>.mcap` when the deployment logs).
pub fn launch(path: &Path, out: Option<PathBuf>, timeout_ms: Option<u64>, prefix: Option<&str>) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    // The launcher's own node cleans up what dead processes left, so a service still listed
    // under the prefix belongs to a live process.
    let _node =
        ferroclimb::ipc::open_node(&format!("ferroclimb-launch-{}", std::process::id())).map_err(|e| e.to_string())?;
    let nonce = ferroclimb::ipc::node::nonce().map_err(|e| e.to_string())?;
    let dir = crate::cmd::run::output_dir(&loaded, out);
    // A hand-over folder left by a launch that was killed must not speak for this one.
    let _ = std::fs::remove_dir_all(runs_dir(&dir));
    std::fs::create_dir_all(runs_dir(&dir)).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the ferroclimb executable: {e}"))?;
    let stop = super::stop_on_signal()?;
    let deployment = &loaded.scene.deployment;
    let timeout = Duration::from_millis(timeout_ms.unwrap_or(deployment.link_timeout_ms));
    // Logger first, so it misses nothing; the backend last, so its first state finds a
    // controller waiting.
    let mut order: Vec<_> = deployment.processes.iter().collect();
    order.sort_by_key(|p| {
        [PluginName::Logger, PluginName::Controller, PluginName::Backend]
            .iter()
            .position(|q| p.plugins.contains(q))
    });
    let mut traces = Vec::new();
    // What made the launch fail, in order: faults a backend latched (which the controller's trace
    // does not show), then a failed process.
    let mut problems = Vec::new();
    // Real-time settings the OS refused (best effort): said in the output, not a failure.
    let mut notes = Vec::new();
    // Each process's tick timing, by run: `timing.json` (never the same twice, so not in
    // `metrics.json`, which a lockstep launch writes bit for bit as `run` does).
    let mut timing = std::collections::BTreeMap::new();
    // What each run's logger recorded and lost.
    let mut logs = serde_json::Map::new();
    for p in plan(&loaded.scene) {
        let prefix = match prefix {
            Some(base) => format!("{base}/{}", p.name),
            None => format!("{}/{}/{}-{nonce}", loaded.scene.name, p.name, std::process::id()),
        };
        refuse_squatters(&prefix).map_err(|e| format!("run `{}`: {e}", p.name))?;
        tracing::info!(run = %p.name, %prefix, "launching");
        let mut members: Vec<Member> = Vec::new();
        let kill_all = |members: &mut Vec<Member>| {
            for m in members.iter_mut() {
                let _ = m.child.kill();
                let _ = m.child.wait();
            }
        };
        let command = |spec: &ProcessSpec| {
            let plugin = spec.plugins[0];
            let mut c = Command::new(&exe);
            c.args(["process", role_of(plugin)])
                .arg(path)
                .args(["--run", &p.name, "--prefix", &prefix, "--name", &spec.name]);
            if let Some(ms) = timeout_ms {
                c.args(["--timeout-ms", &ms.to_string()]);
            }
            c.arg("--out").arg(&dir);
            if matches!(plugin, PluginName::Logger | PluginName::Zenoh) {
                c.stdout(std::process::Stdio::piped());
            }
            c.envs(&spec.env);
            c
        };
        for spec in &order {
            let plugin = spec.plugins[0];
            let child = match command(spec).spawn() {
                Ok(child) => child,
                Err(e) => {
                    kill_all(&mut members);
                    return Err(format!("run `{}`: cannot start process `{}`: {e}", p.name, spec.name));
                }
            };
            let mut m = Member {
                name: spec.name.clone(),
                plugin,
                child,
                status: None,
                restart: spec.restart,
                restarts: Vec::new(),
            };
            if matches!(plugin, PluginName::Logger | PluginName::Zenoh)
                && let Err(e) = wait_ready(&mut m.child)
            {
                kill_all(&mut members);
                return Err(format!("run `{}`: {} {e}", p.name, m.describe()));
            }
            members.push(m);
        }
        let respawn = |name: &str| {
            let spec = order.iter().find(|s| s.name == name).ok_or("no such process")?;
            command(spec).spawn().map_err(|e| e.to_string())
        };
        supervise(&mut members, loaded.scene.clock(), timeout, &stop, &respawn);
        for m in &members {
            if !m.restarts.is_empty() {
                notes.push(format!(
                    "run `{}`: process `{}` was restarted {} time{} (after {})",
                    p.name,
                    m.name,
                    m.restarts.len(),
                    if m.restarts.len() == 1 { "" } else { "s" },
                    m.restarts.join(", ")
                ));
            }
        }
        if stop.load(Ordering::SeqCst) {
            kill_all(&mut members);
            let names: Vec<_> = members.iter().map(|m| format!("`{}`", m.name)).collect();
            eprintln!(
                "error: interrupted: stopped processes {} of run `{}`",
                names.join(", "),
                p.name
            );
            std::process::exit(INTERRUPTED);
        }
        for m in &members {
            if let Ok(text) = std::fs::read_to_string(timing_path(&dir, &p.name, &m.name)) {
                timing
                    .entry(p.name.clone())
                    .or_insert_with(serde_json::Map::new)
                    .insert(m.name.clone(), timing_json(&text));
            }
            if let Ok(refused) = std::fs::read_to_string(realtime_path(&dir, &p.name, &m.name)) {
                for r in refused.lines() {
                    notes.push(format!("run `{}`: process `{}` runs without {r}", p.name, m.name));
                }
            }
        }
        if let Ok(text) = std::fs::read_to_string(link_counts_path(&dir, &p.name))
            && let Ok(counts) = serde_json::from_str::<serde_json::Value>(&text)
        {
            notes.extend(link_notes(&p.name, &counts));
        }
        if let Ok(text) = std::fs::read_to_string(log_counts_path(&dir, &p.name))
            && let Ok(counts) = serde_json::from_str::<serde_json::Value>(&text)
        {
            let lost: Vec<String> = counts["lost"]
                .as_object()
                .into_iter()
                .flatten()
                .filter(|(_, n)| n.as_u64().is_some_and(|n| n > 0))
                .map(|(t, n)| format!("{t} {n}"))
                .collect();
            if !lost.is_empty() {
                notes.push(format!(
                    "run `{}`: the log lost messages ({}); its `loss` channel says where",
                    p.name,
                    lost.join(", ")
                ));
            }
            logs.insert(p.name.clone(), counts);
        }
        for m in members.iter().filter(|m| m.plugin == PluginName::Backend) {
            if let Ok(fault) = std::fs::read_to_string(fault_path(&dir, &p.name, &m.name)) {
                problems.push(format!(
                    "run `{}`: process `{}` held the robot: {fault}",
                    p.name, m.name
                ));
            }
        }
        let ok = |s: &Option<ExitStatus>| s.is_some_and(|s| s.success() || s.code() == Some(i32::from(FAULTED)));
        let ctrl_faulted = members
            .iter()
            .any(|m| m.plugin == PluginName::Controller && m.status.and_then(|s| s.code()) == Some(i32::from(FAULTED)));
        for m in &members {
            let failed = match m.plugin {
                PluginName::Logger | PluginName::Zenoh => !m.status.is_some_and(|s| s.success()),
                PluginName::Controller => !ok(&m.status),
                // In lockstep a controller fault stops the deployment, so the launcher stops the
                // backend rather than its own end.
                PluginName::Backend => !(ok(&m.status) || ctrl_faulted && loaded.scene.clock() == ClockName::Lockstep),
            };
            if failed {
                problems.push(format!(
                    "run `{}`: {} failed ({})",
                    p.name,
                    m.describe(),
                    describe(m.status)
                ));
                return Err(problems.join("; "));
            }
        }
        traces.push(trace_file::read(&trace_path(&dir, &p.name))?);
    }
    let _ = std::fs::remove_dir_all(runs_dir(&dir));
    if !timing.is_empty() {
        let json = serde_json::to_string_pretty(&timing).map_err(|e| e.to_string())?;
        std::fs::write(dir.join("timing.json"), json + "\n").map_err(|e| format!("cannot write timing.json: {e}"))?;
    }
    let wall = loaded.scene.clock() == ClockName::WallClock;
    let executed = crate::cmd::run::write(loaded, dir.clone(), traces)?;
    // On the wall clock `metrics.json` says what each log recorded and lost; a lockstep launch
    // leaves it as `run` writes it, bit for bit (its log loses nothing: the simulator waits).
    if wall && !logs.is_empty() {
        add_log_counts(&dir.join("metrics.json"), logs)?;
    }
    let summary = crate::cmd::run::print_summary(executed);
    if !notes.is_empty() {
        crate::print_out(&notes.iter().map(|n| format!("note: {n}\n")).collect::<String>())?;
    }
    match (summary, problems.is_empty()) {
        (summary, true) => summary,
        (Ok(()), false) => Err(problems.join("; ")),
        (Err(e), false) => Err(format!("{e}; {}", problems.join("; "))),
    }
}

/// What a run's zenoh link did, for the launch's notes.
fn link_notes(run: &str, counts: &serde_json::Value) -> Vec<String> {
    let list = |v: &serde_json::Value| {
        v.as_object()
            .into_iter()
            .flatten()
            .map(|(t, n)| format!("{t} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut notes = vec![format!(
        "run `{run}`: the zenoh link forwarded {}; admitted from the station: {}",
        list(&counts["forwarded"]),
        match list(&counts["admitted"]) {
            l if l.is_empty() => "nothing".to_string(),
            l => l,
        }
    )];
    if let Some(n) = counts["refused"].as_u64().filter(|n| *n > 0) {
        let first = counts["refusals"][0].as_str().unwrap_or("");
        notes.push(format!(
            "run `{run}`: the zenoh link refused {n} message(s); the first: {first}"
        ));
    }
    if let Some(n) = counts["holds"].as_u64().filter(|n| *n > 0) {
        notes.push(format!(
            "run `{run}`: the zenoh link held the robot {n} time(s): the station's heartbeat stopped"
        ));
    }
    notes
}

/// Waits for the logger's `ready` line.
fn wait_ready(log: &mut Child) -> Result<(), String> {
    use std::io::BufRead;
    let Some(out) = log.stdout.take() else {
        return Err("has no stdout".into());
    };
    let mut line = String::new();
    let read = std::io::BufReader::new(out).read_line(&mut line);
    match read {
        Ok(n) if n > 0 && line.trim() == "ready" => Ok(()),
        _ => {
            let _ = log.kill();
            Err(format!("did not become ready ({})", describe(log.wait().ok())))
        }
    }
}

/// Whether a process that ended with `status` died (a crash or a kill) rather than ended its run
/// (with success, or on a fault it reported).
fn died(status: ExitStatus) -> bool {
    !status.success() && status.code() != Some(i32::from(FAULTED))
}

/// Waits for the controller and the backend, then tells the logger to finish (SIGTERM: it
/// takes what is queued) and gives it `2 × grace`. In lockstep: once the controller has exited
/// the backend gets `grace`, at once if the controller faulted; a failed backend stops the
/// controller. On the wall clock the backend runs to its end whatever the controller does; once
/// it has exited the controller gets `grace`. Returns early on Ctrl-C or SIGTERM.
fn supervise(
    members: &mut [Member],
    clock: ClockName,
    grace: Duration,
    stop: &AtomicBool,
    respawn: &dyn Fn(&str) -> Result<Child, String>,
) {
    let find = |members: &[Member], plugin| members.iter().position(|m| m.plugin == plugin);
    let (Some(c), Some(b)) = (
        find(members, PluginName::Controller),
        find(members, PluginName::Backend),
    ) else {
        return;
    };
    let mut done_at: [Option<Instant>; 2] = [None, None];
    let started = Instant::now();
    loop {
        if stop.load(Ordering::SeqCst) {
            return;
        }
        for (slot, i) in [c, b].into_iter().enumerate() {
            if members[i].status.is_none() {
                members[i].status = members[i].child.try_wait().ok().flatten();
                if members[i].status.is_some() {
                    done_at[slot] = Some(Instant::now());
                }
            }
            // A process that died while the backend runs on is started again, if its policy
            // says so: on the wall clock the backend holds the robot meanwhile.
            let m = &mut members[i];
            if let (Some(st), Restart::OnFailure { max, backoff_ms }) = (m.status, m.restart)
                && clock == ClockName::WallClock
                && died(st)
                && (m.restarts.len() as u32) < max
            {
                std::thread::sleep(Duration::from_millis(backoff_ms));
                match respawn(&m.name) {
                    Ok(child) => {
                        tracing::warn!(process = %m.name, status = %describe(Some(st)), "restarted");
                        m.restarts.push(format!(
                            "{} at {:.2} s",
                            describe(Some(st)),
                            started.elapsed().as_secs_f64()
                        ));
                        m.child = child;
                        m.status = None;
                        done_at[slot] = None;
                    }
                    Err(e) => tracing::error!(process = %m.name, "cannot restart: {e}"),
                }
            }
        }
        let (cs, bs) = (members[c].status, members[b].status);
        let overdue = |slot: usize| done_at[slot].is_some_and(|t: Instant| t.elapsed() > grace);
        let kill = |members: &mut [Member], i: usize| {
            let _ = members[i].child.kill();
            members[i].status = members[i].child.wait().ok();
        };
        match (clock, cs, bs) {
            (_, Some(_), Some(_)) => break,
            (ClockName::Lockstep, Some(st), None) if st.code() == Some(i32::from(FAULTED)) || overdue(0) => {
                kill(members, b)
            }
            (ClockName::Lockstep, None, Some(st)) if !st.success() => kill(members, c),
            (ClockName::WallClock, None, Some(_)) if overdue(1) => kill(members, c),
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    stop_link(members);
    if let Some(l) = find(members, PluginName::Logger) {
        let log = &mut members[l];
        // Its publishers have ended: a logger still waiting (a run that faulted before its
        // last tick) takes what is queued and finishes now, not after its idle timeout.
        if log.status.is_none() {
            terminate(&log.child);
        }
        let start = Instant::now();
        while start.elapsed() < grace * 2 && log.status.is_none() {
            log.status = log.child.try_wait().ok().flatten();
            std::thread::sleep(Duration::from_millis(5));
        }
        if log.status.is_none() {
            let _ = log.child.kill();
            log.status = log.child.wait().ok();
        }
    }
}

/// SIGTERM to `child`: the process ends its run cleanly.
fn terminate(child: &Child) {
    // SAFETY: kill(2) on a child we spawned and have not reaped.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
}

/// The run is over: the zenoh link gets SIGTERM and 3 s to close its session and report.
fn stop_link(members: &mut [Member]) {
    for m in members.iter_mut().filter(|m| m.plugin == PluginName::Zenoh) {
        if m.status.is_some() {
            continue;
        }
        terminate(&m.child);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(3) && m.status.is_none() {
            m.status = m.child.try_wait().ok().flatten();
            std::thread::sleep(Duration::from_millis(5));
        }
        if m.status.is_none() {
            let _ = m.child.kill();
            m.status = m.child.wait().ok();
        }
    }
}

fn describe(status: Option<ExitStatus>) -> String {
    match status {
        Some(s) => match s.code() {
            Some(code) => format!("exit code {code}"),
            None => format!("{s}"),
        },
        None => "no exit status".into(),
    }
}

#[cfg(test)]
mod tests {
    use ferroclimb::bridge::LateCause;

    use super::*;

    #[test]
    fn a_processs_timing_reads_back_with_its_late_states_by_cause() {
        let mut t = LinkTiming::default();
        t.late.set_deadline(1_000_000);
        for ns in [10_000, 20_000, 2_600_000] {
            t.late.record(ns);
        }
        t.late_causes.count(LateCause::WokenLate);
        let json = timing_json(&timing_text(&t));
        assert_eq!(json["late"]["ticks"], 3);
        assert_eq!(json["late"]["deadline_misses"], 1);
        assert_eq!(json["late_causes"]["woken_late"], 1);
        assert_eq!(json["late_causes"]["preempted"], 0);
        // Without a late state there is no such section.
        assert!(timing_json(&timing_text(&LinkTiming::default()))["late_causes"].is_null());
    }
}
