//! `ferroclimb launch`: each planned run as a simulator process and a controller process,
//! joined by iceoryx2 in lockstep, supervised and stopped together.
//!
//! A scene launches as three processes per run: logger (started first, so it misses nothing),
//! controller and simulator. Ctrl-C or SIGTERM to the launcher stops all of them and exits with
//! 130. Status: the scene's deployment section, heartbeats and the watchdog's reset are not
//! built yet.

use std::{
    path::{Path, PathBuf},
    process::{Child, Command, ExitCode, ExitStatus},
    time::{Duration, Instant},
};

use std::sync::{
    Arc,
    atomic::{AtomicBool, Ordering},
};

use ferroclimb::{Role, Simulation, ipc::TopicSet, plan, scene, trace_file};

/// Exit code after Ctrl-C or SIGTERM (128 + SIGINT, as shells report it).
const INTERRUPTED: i32 = 130;

/// Exit code of a process whose run ended on a latched fault (its trace is still written).
const FAULTED: u8 = 3;

/// One process of a deployment: `sim` or `ctrl` of run `run`.
pub fn process(role: &str, path: &Path, run: &str, prefix: &str, out: Option<PathBuf>, timeout_ms: u64) -> ExitCode {
    match play(role, path, run, prefix, out, timeout_ms) {
        Ok(false) => ExitCode::SUCCESS,
        Ok(true) => ExitCode::from(FAULTED),
        Err(message) => {
            eprintln!("error: {role} process of run `{run}`: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Plays one role; returns whether the run ended on a fault.
fn play(
    role: &str,
    path: &Path,
    run: &str,
    prefix: &str,
    out: Option<PathBuf>,
    timeout_ms: u64,
) -> Result<bool, String> {
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    let plan = plan(s)
        .into_iter()
        .find(|p| p.name == run)
        .ok_or_else(|| format!("the scene has no run `{run}`"))?;
    let (topics, timeout) = (TopicSet::new(prefix), Duration::from_millis(timeout_ms));
    if role == "log" {
        let dir = out.ok_or("the logger needs --out")?;
        let stop = ferroclimb_logger::StopRule {
            last_tick: ferroclimb::sim::ticks(s).saturating_sub(1),
            idle: timeout,
        };
        let path = dir.join(format!("{run}.mcap"));
        ferroclimb_logger::record(&topics, &path, stop, || {
            use std::io::Write;
            // The launcher starts the other processes once the logger has subscribed.
            let mut out = std::io::stdout();
            let _ = writeln!(out, "ready");
            let _ = out.flush();
        })
        .map_err(|e| e.to_string())?;
        return Ok(false);
    }
    let role = match role {
        "sim" => Role::Sim {
            topics,
            timeout,
            round_trips: std::env::var_os("FERROCLIMB_ROUND_TRIPS").map(PathBuf::from),
        },
        "ctrl" => Role::Ctrl { topics, timeout },
        other => return Err(format!("unknown role `{other}`; expected sim, ctrl or log")),
    };
    let is_ctrl = matches!(role, Role::Ctrl { .. });
    let result = Simulation::with_role(s, &plan, &role).map_err(|e| e.to_string())?.run();
    if let Some(fault) = &result.fault {
        eprintln!(
            "{} process of run `{run}`: {fault}",
            if is_ctrl { "ctrl" } else { "sim" }
        );
    }
    let faulted = result.fault.is_some();
    if is_ctrl {
        let dir = out.ok_or("the controller process needs --out")?;
        std::fs::create_dir_all(runs_dir(&dir)).map_err(|e| e.to_string())?;
        crate::save_weights(&dir, &result)?;
        trace_file::write(&trace_path(&dir, run), &crate::trace_of(result)).map_err(|e| e.to_string())?;
    }
    Ok(faulted)
}

fn runs_dir(out: &Path) -> PathBuf {
    out.join(".runs")
}

fn trace_path(out: &Path, run: &str) -> PathBuf {
    runs_dir(out).join(format!("{run}.trace"))
}

/// Starts logger, controller and simulator for every planned run, one run after another, then
/// writes the outputs (and leaves each run's `<run>.mcap`).
pub fn launch(path: &Path, out: Option<PathBuf>, timeout_ms: u64) -> Result<(), String> {
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let dir = crate::output_dir(&loaded, out);
    std::fs::create_dir_all(runs_dir(&dir)).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the ferroclimb executable: {e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot handle Ctrl-C and SIGTERM: {e}"))?;
    let mut traces = Vec::new();
    for p in plan(&loaded.scene) {
        let prefix = format!("{}/{}/{}", loaded.scene.name, p.name, std::process::id());
        tracing::info!(run = %p.name, %prefix, "launching");
        let spawn = |role: &str| -> Result<Child, String> {
            let mut c = Command::new(&exe);
            c.args(["process", role])
                .arg(path)
                .args(["--run", &p.name, "--prefix", &prefix]);
            c.args(["--timeout-ms", &timeout_ms.to_string()]);
            if role == "ctrl" || role == "log" {
                c.arg("--out").arg(&dir);
            }
            if role == "log" {
                c.stdout(std::process::Stdio::piped());
            }
            c.spawn()
                .map_err(|e| format!("cannot start the {role} process of run `{}`: {e}", p.name))
        };
        let mut log = spawn("log")?;
        wait_ready(&mut log).map_err(|e| format!("run `{}`: the log process {e}", p.name))?;
        let mut ctrl = match spawn("ctrl") {
            Ok(ctrl) => ctrl,
            Err(e) => {
                let _ = log.kill();
                return Err(e);
            }
        };
        let mut sim = match spawn("sim") {
            Ok(sim) => sim,
            Err(e) => {
                let _ = ctrl.kill();
                let _ = log.kill();
                return Err(e);
            }
        };
        let (ctrl_status, sim_status) = supervise(&mut ctrl, &mut sim, Duration::from_millis(timeout_ms), &stop);
        if stop.load(Ordering::SeqCst) {
            let _ = log.kill();
            let _ = log.wait();
            eprintln!(
                "error: interrupted: stopped the log, ctrl and sim processes of run `{}`",
                p.name
            );
            std::process::exit(INTERRUPTED);
        }
        let log_status = finish_log(&mut log, Duration::from_millis(timeout_ms) * 2);
        if !log_status.is_some_and(|s| s.success()) {
            return Err(format!(
                "run `{}`: the log process failed ({})",
                p.name,
                describe(log_status)
            ));
        }
        let ok = |s: &Option<ExitStatus>| s.is_some_and(|s| s.success() || s.code() == Some(i32::from(FAULTED)));
        if !ok(&ctrl_status) {
            return Err(format!(
                "run `{}`: the ctrl process failed ({})",
                p.name,
                describe(ctrl_status)
            ));
        }
        let ctrl_faulted = ctrl_status.and_then(|s| s.code()) == Some(i32::from(FAULTED));
        // After a controller fault the simulator is stopped by the launcher, not by its own end.
        if !ctrl_faulted && !ok(&sim_status) {
            return Err(format!(
                "run `{}`: the sim process failed ({})",
                p.name,
                describe(sim_status)
            ));
        }
        traces.push(trace_file::read(&trace_path(&dir, &p.name))?);
    }
    let _ = std::fs::remove_dir_all(runs_dir(&dir));
    crate::print_summary(crate::write(loaded, dir, traces)?)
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

/// Gives the logger `grace` to record the last messages and finish its file, then stops it.
fn finish_log(log: &mut Child, grace: Duration) -> Option<ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < grace {
        if let Ok(Some(status)) = log.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = log.kill();
    log.wait().ok()
}

/// Waits for the controller; once it has exited, gives the simulator `grace` to finish, then
/// stops it. If the simulator dies first, stops the controller.
fn supervise(
    ctrl: &mut Child,
    sim: &mut Child,
    grace: Duration,
    stop: &AtomicBool,
) -> (Option<ExitStatus>, Option<ExitStatus>) {
    let (mut c, mut s) = (None, None);
    let mut ctrl_done_at = None;
    loop {
        if stop.load(Ordering::SeqCst) {
            let _ = (ctrl.kill(), sim.kill());
            return (ctrl.wait().ok(), sim.wait().ok());
        }
        if c.is_none() {
            c = ctrl.try_wait().ok().flatten();
            if c.is_some() {
                ctrl_done_at = Some(Instant::now());
            }
        }
        if s.is_none() {
            s = sim.try_wait().ok().flatten();
        }
        match (c, s) {
            (Some(_), Some(_)) => return (c, s),
            (Some(st), None)
                if st.code() == Some(i32::from(FAULTED)) || ctrl_done_at.is_some_and(|t| t.elapsed() > grace) =>
            {
                let _ = sim.kill();
                return (c, sim.wait().ok());
            }
            (None, Some(st)) if !st.success() => {
                let _ = ctrl.kill();
                return (ctrl.wait().ok(), s);
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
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
