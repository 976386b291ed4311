//! `ferroclimb replay LOG.mcap`: the logged states fed to a scene's controller, open loop, and
//! its commands compared with the logged ones.
//!
//! The controller takes the states in the order the logged controller took them: the state
//! of each logged command's tick (in lockstep every tick; on the wall clock the newest state
//! when it looked, so tick skips and its clock come from the log). With the scene that made
//! the log the commands are bit-identical; with a changed scene (other gains, another law,
//! another CNN) the difference per command channel says what the change would have done on
//! the same inputs.
//!
//! What reached the controller from outside besides the states is fed where its own outputs
//! say it took effect: pauses and resumes where its telemetry's pause flag changed, an
//! operator's stop, a peer's hold or a lost input at its status's fault tick, a reset where
//! its status went back to running.

use std::{
    fmt::Write,
    path::{Path, PathBuf},
};

use ferroclimb::{
    bridge::ReplayFeed,
    ipc::{
        ActuatorCommand, RobotState,
        json::{command_from_slice, state_from_slice},
    },
    scene::schema::ClockName,
};

/// What the replay reads of each telemetry message: its tick and flags.
#[derive(serde::Deserialize)]
struct TelemetryFlags {
    seq: u64,
    flags: u32,
}

/// The replay's options.
#[derive(clap::Args)]
pub(crate) struct Replay {
    /// The log (`<run>.mcap`, as `launch` writes it).
    pub(crate) log: PathBuf,
    /// The scene whose controller to feed (default: the `scene.ron` beside the log, the scene
    /// that made it).
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// The run (controller) to feed (default: the log's file name, `new` for `new.mcap`).
    #[arg(long)]
    pub(crate) run: Option<String>,
    /// Where to write the replayed commands and the comparison (default:
    /// `<log's folder>/replay-<run>`, or `resim-<run>-<K>` with `--from-tick`).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Closed loop instead: restart the simulation from the logged state at tick K and run the
    /// scene's controller to the end (the model backend's platform runs).
    #[arg(long, value_name = "K")]
    pub(crate) from_tick: Option<u64>,
}

/// One command channel's difference between the log and the replay.
#[derive(Clone, Debug, serde::Serialize)]
struct Channel {
    name: String,
    /// The first command (by its tick) where it differs, if any.
    first_tick: Option<u64>,
    max_abs: f64,
    rms: f64,
}

/// Command channels: 6 wheel speeds, 3 leg targets, 5 torques, 5 hold positions, 2 masks.
const CHANNELS: usize = 26;

/// The channels' names, in [`channels`]' order.
fn channel_names() -> Vec<String> {
    let mut out = Vec::with_capacity(CHANNELS);
    for (name, n) in [
        ("wheel_speed", 6),
        ("lift_leg_target", 3),
        ("joint_torque", 5),
        ("joint_hold_q", 5),
        ("joint_hold_dq", 5),
    ] {
        out.extend((0..n).map(|i| format!("{name}[{i}]")));
    }
    out.push("joint_hold_mask".into());
    out.push("magnets_released".into());
    out
}

/// A command's channels (the masks as numbers).
fn channels(c: &ActuatorCommand) -> [f64; CHANNELS] {
    let mut out = [0.0; CHANNELS];
    let parts: [&[f64]; 5] = [
        &c.wheel_speed,
        &c.lift_leg_target,
        &c.joint_torque,
        &c.joint_hold_q,
        &c.joint_hold_dq,
    ];
    let mut i = 0;
    for part in parts {
        out[i..i + part.len()].copy_from_slice(part);
        i += part.len();
    }
    out[i] = f64::from(c.joint_hold_mask);
    out[i + 1] = f64::from(c.magnets_released);
    out
}

/// The same, bit for bit, in every field a controller sets (the stamps and `sent` included).
fn identical(a: &ActuatorCommand, b: &ActuatorCommand) -> bool {
    let bits = |c: &ActuatorCommand| {
        let mut v: Vec<u64> = channels(c).iter().map(|x| x.to_bits()).collect();
        v.extend([c.seq, c.stamp_ns, c.sent]);
        v
    };
    bits(a) == bits(b)
}

fn compare(logged: &[ActuatorCommand], replayed: &[ActuatorCommand]) -> Vec<Channel> {
    let mut out: Vec<Channel> = channel_names()
        .into_iter()
        .map(|name| Channel {
            name,
            first_tick: None,
            max_abs: 0.0,
            rms: 0.0,
        })
        .collect();
    let n = logged.len().min(replayed.len());
    for (a, b) in logged.iter().zip(replayed) {
        for (ch, (x, y)) in out.iter_mut().zip(channels(a).into_iter().zip(channels(b))) {
            if x.to_bits() != y.to_bits() {
                ch.first_tick.get_or_insert(a.seq);
            }
            let d = if x.is_nan() && y.is_nan() { 0.0 } else { (x - y).abs() };
            ch.max_abs = ch.max_abs.max(d);
            ch.rms += d * d;
        }
    }
    for ch in &mut out {
        ch.rms = (ch.rms / n.max(1) as f64).sqrt();
    }
    out
}

fn commands_csv(logged: &[ActuatorCommand], replayed: &[ActuatorCommand]) -> String {
    let names = channel_names();
    let mut out = String::from("tick");
    for n in &names {
        out += &format!(",logged {n},replayed {n}");
    }
    out.push('\n');
    // The shortest decimal that reads back to the same f64 (as `{:?}` writes it), faster.
    let mut buffer = ryu::Buffer::new();
    for (a, b) in logged.iter().zip(replayed) {
        let _ = write!(out, "{}", a.seq);
        for (x, y) in channels(a).into_iter().zip(channels(b)) {
            for v in [x, y] {
                out.push(',');
                out.push_str(buffer.format(v));
            }
        }
        out.push('\n');
    }
    out
}

/// The states the logged controller took, in its order: the state of each logged command's
/// tick. A command whose state is not in the log is refused by its tick.
fn states_taken(log: &Path, states: &[RobotState], commands: &[ActuatorCommand]) -> Result<Vec<RobotState>, String> {
    let by_tick: std::collections::HashMap<u64, &RobotState> = states.iter().map(|s| (s.seq, s)).collect();
    commands
        .iter()
        .map(|c| {
            by_tick.get(&c.seq).map(|s| **s).ok_or_else(|| {
                format!(
                    "{}: command {} answered the state of tick {}, which the log does not hold (the logger lost it?)",
                    log.display(),
                    c.sent,
                    c.seq
                )
            })
        })
        .collect()
}

/// Faults a controller latches of its own accord (its law, its sensors' checks): a replay's
/// controller meets them itself. The others came from outside and are fed.
fn from_outside(cause: &str) -> bool {
    ["stopped by the operator", "process `", "no `", "link: "]
        .iter()
        .any(|p| cause.starts_with(p))
}

/// What reached the logged controller besides its states, at the ticks its own outputs pin:
/// a pause or resume where its telemetry's pause flag changed, an outside fault at its
/// status's fault tick, a reset where its status went back to running.
fn events_of(
    telemetry: &[(u64, u32)],
    status: &[serde_json::Value],
    controller: &str,
    dt: f64,
) -> Vec<(u64, ferroclimb::bridge::ReplayEvent)> {
    use ferroclimb::{bridge::ReplayEvent, ipc::messages::telemetry::PAUSED};
    let num = |v: &serde_json::Value| v.as_u64().or_else(|| v.as_str().and_then(|s| s.parse().ok()));
    let mut events = Vec::new();
    let mut paused = false;
    for &(k, flags) in telemetry {
        let now = flags & PAUSED != 0;
        if now != paused {
            events.push((k, ReplayEvent::Pause(now)));
            paused = now;
        }
    }
    let mut held = false;
    for st in status.iter().filter(|s| s["process"] == controller) {
        let hold = num(&st["mode"]) == Some(u64::from(ferroclimb::ipc::messages::mode::SAFE_HOLD));
        let cause = st["fault"].as_str().unwrap_or("");
        if hold && !held && from_outside(cause) {
            events.push((
                num(&st["fault_tick"]).unwrap_or(0),
                ReplayEvent::Fault(cause.to_string()),
            ));
        } else if !hold && held {
            let tick = (num(&st["stamp_ns"]).unwrap_or(0) as f64 * 1e-9 / dt).round() as u64;
            events.push((tick, ReplayEvent::Reset));
        }
        held = hold;
    }
    // By tick; at one tick a reset before a new fault, as the live link takes them.
    events.sort_by_key(|(k, e)| (*k, !matches!(e, ReplayEvent::Reset)));
    events
}

fn event_name(e: &ferroclimb::bridge::ReplayEvent) -> String {
    use ferroclimb::bridge::ReplayEvent;
    match e {
        ReplayEvent::Pause(true) => "pause".into(),
        ReplayEvent::Pause(false) => "resume".into(),
        ReplayEvent::Fault(cause) => format!("fault `{cause}`"),
        ReplayEvent::Reset => "reset".into(),
    }
}

/// The scene at `scene_path` and the run of the log: `run`, or the log's file name.
pub(crate) fn scene_and_run(
    log: &Path,
    scene_path: &Path,
    run: Option<&str>,
) -> Result<(ferroclimb::scene::LoadedScene, String), String> {
    let loaded = crate::registry()
        .load(scene_path)
        .map_err(|e| format!("{e} (pass the scene that made the log with --scene)"))?;
    let run = match run {
        Some(r) => r.to_string(),
        None => log
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .ok_or("--run: which run does the log hold?")?,
    };
    Ok((loaded, run))
}

/// The bytes of each file of a log (one unless the logger split it), or why they cannot be read.
pub(crate) fn read_log(log: &Path) -> Result<Vec<(std::path::PathBuf, Vec<u8>)>, String> {
    ferroclimb_logger::read_parts(log).map_err(|e| match e {
        ferroclimb_logger::LogError::File { path, message } => format!("cannot read {path}: {message}"),
        other => other.to_string(),
    })
}

/// Refuses a scene that is not the log's: another scene's name, or another control period. A
/// changed copy of the log's scene (other gains, another law) keeps its name and dt. Logs
/// without the metadata (cut short, or older) are not checked.
pub(crate) fn check_scene_is_the_logs(
    log: &Path,
    bytes: &[u8],
    loaded: &ferroclimb::scene::LoadedScene,
    scene_path: &Path,
) -> Result<(), String> {
    let Some(meta) = ferroclimb_logger::metadata_of(log, bytes).map_err(|e| e.to_string())? else {
        return Ok(());
    };
    let s = &loaded.scene;
    if let Some(name) = meta.get("scene")
        && *name != s.name
    {
        return Err(format!(
            "{}: the log is of scene `{name}`, {} is scene `{}`; pass the scene that made it, or a changed copy of it, with --scene",
            log.display(),
            scene_path.display(),
            s.name
        ));
    }
    if let Some(dt) = meta.get("dt").and_then(|d| d.parse::<f64>().ok())
        && dt != s.run.dt.get()
    {
        return Err(format!(
            "{}: the log's control period is {dt} s, {}'s is {} s: its ticks would not be the log's",
            log.display(),
            scene_path.display(),
            s.run.dt.get()
        ));
    }
    Ok(())
}

/// The planned run named `run`, or an error listing the scene's runs.
pub(crate) fn plan_of<'a>(
    plans: &'a [ferroclimb::RunPlan],
    run: &str,
    scene: &str,
) -> Result<&'a ferroclimb::RunPlan, String> {
    plans.iter().find(|p| p.name == run).ok_or_else(|| {
        format!(
            "run `{run}` is not a run of scene `{scene}` (its runs: {}); --run names it",
            plans.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// The logged states (and events) through `loaded`'s run `plan`: its commands, and its run
/// (the trace of the controller on the logged inputs).
fn replay_through(
    loaded: &ferroclimb::scene::LoadedScene,
    plan: &ferroclimb::RunPlan,
    events: &[(u64, ferroclimb::bridge::ReplayEvent)],
    taken: &[RobotState],
    wall_clock: bool,
) -> Result<(Vec<ActuatorCommand>, ferroclimb::report::FinishedRun), String> {
    let mut sim = ferroclimb::Simulation::with_role(
        &loaded.scene,
        plan,
        &ferroclimb::Role::Replay {
            events: events.to_vec(),
            states: taken.to_vec(),
            wall_clock,
        },
    )
    .map_err(|e| e.to_string())?;
    while sim.world().resource::<ReplayFeed>().remaining() > 0 {
        sim.step();
        if sim.stopped() {
            break;
        }
    }
    let replayed = sim.world().resource::<ReplayFeed>().commands.clone();
    Ok((replayed, sim.finish()))
}

/// `ferroclimb replay`.
pub(crate) fn replay(o: Replay) -> Result<(), String> {
    if let Some(k) = o.from_tick {
        return crate::cmd::resim::resimulate(&o, k);
    }
    let log = &o.log;
    let t0 = std::time::Instant::now();
    let files = read_log(log)?;
    // One pass over the log (each of its files) for every topic the replay reads.
    let (raw, truncated) = ferroclimb_logger::raw_on_parts(&files, &["state", "command", "status", "telemetry"])
        .map_err(|e| e.to_string())?;
    if truncated {
        return Err(format!(
            "{}: the log is truncated (its logger did not finish it); a replay needs a whole log",
            log.display()
        ));
    }
    let decode = |what: &str, e: String| format!("{}: {what}: {e}", log.display());
    // States and commands are most of the log: read on two threads, typed.
    let (states, logged, telemetry_rows) = std::thread::scope(|scope| {
        let states = scope.spawn(|| {
            raw[0]
                .iter()
                .map(|b| state_from_slice(b))
                .collect::<Result<Vec<_>, _>>()
        });
        let telemetry = scope.spawn(|| {
            raw[3]
                .iter()
                .filter_map(|b| serde_json::from_slice::<TelemetryFlags>(b).ok())
                .map(|t| (t.seq, t.flags))
                .collect::<Vec<_>>()
        });
        let commands = raw[1]
            .iter()
            .map(|b| command_from_slice(b))
            .collect::<Result<Vec<_>, _>>();
        (
            states.join().unwrap_or_else(|_| Err("the reader panicked".into())),
            commands,
            telemetry.join().unwrap_or_default(),
        )
    });
    let states: Vec<RobotState> = states.map_err(|e| decode("state", e))?;
    let logged: Vec<ActuatorCommand> = logged.map_err(|e| decode("command", e))?;
    let status_rows: Vec<serde_json::Value> = raw[2]
        .iter()
        .map(|b| serde_json::from_slice(b).map_err(|e| decode("status", e.to_string())))
        .collect::<Result<_, _>>()?;
    if logged.is_empty() {
        return Err(format!("{}: the log holds no command to compare with", log.display()));
    }
    let dir = log.parent().unwrap_or(Path::new("."));
    let scene_path = o.scene.clone().unwrap_or_else(|| dir.join("scene.ron"));
    let (loaded, run) = scene_and_run(log, &scene_path, o.run.as_deref())?;
    check_scene_is_the_logs(log, &files[0].1, &loaded, &scene_path)?;
    let plans = ferroclimb::plan(&loaded.scene);
    let plan = plan_of(&plans, &run, &loaded.scene.name)?;
    let read_s = t0.elapsed().as_secs_f64();
    let taken = states_taken(log, &states, &logged)?;
    let mut notes = Vec::new();
    let controller = loaded
        .scene
        .deployment
        .processes
        .iter()
        .find(|p| p.plugins.contains(&ferroclimb::scene::schema::PluginName::Controller))
        .map_or("ctrl", |p| p.name.as_str());
    let events = events_of(&telemetry_rows, &status_rows, controller, loaded.scene.run.dt.get());
    if !events.is_empty() {
        notes.push(format!(
            "fed {} event(s) from the controller's own status and telemetry: {}",
            events.len(),
            events
                .iter()
                .map(|(k, e)| format!("{} at tick {k}", event_name(e)))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }

    let wall_clock = loaded.scene.clock() == ClockName::WallClock;
    let started = std::time::Instant::now();
    let (replayed, finished) = replay_through(&loaded, plan, &events, &taken, wall_clock)?;
    let seconds = started.elapsed().as_secs_f64();
    let setup_s = (started - t0).as_secs_f64() - read_s;
    let run_time = logged.last().map_or(0.0, |c| c.stamp_ns as f64 * 1e-9) + loaded.scene.run.dt.get();

    let same = logged.len() == replayed.len() && logged.iter().zip(&replayed).all(|(a, b)| identical(a, b));
    let diff = compare(&logged, &replayed);
    let out = o.out.clone().unwrap_or_else(|| dir.join(format!("replay-{run}")));
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| {
        ferroclimb::report::csv::write_atomic(&out.join(name), bytes).map_err(|e| e.to_string())
    };
    write("commands.csv", commands_csv(&logged, &replayed).as_bytes())?;
    let compare_s = t0.elapsed().as_secs_f64() - read_s - setup_s - seconds;
    // With a changed scene, the log's own scene through the same inputs too: the metrics and
    // plots of both, side by side (in lockstep the log's own commands, bit for bit).
    let own_path = dir.join("scene.ron");
    let mut metrics = Vec::new();
    let dt = loaded.scene.run.dt.get();
    let d_true = loaded.scene.robot.body.centroid_offset.get();
    if scene_path != own_path && own_path.exists() {
        let (own, _) = scene_and_run(log, &own_path, Some(&run))?;
        let own_plans = ferroclimb::plan(&own.scene);
        let own_plan = plan_of(&own_plans, &run, &own.scene.name)?;
        let (_, mut own_run) = replay_through(&own, own_plan, &events, &taken, wall_clock)?;
        own_run.name = format!("{run}_logged");
        let mut changed_run = finished.clone();
        changed_run.name = format!("{run}_replayed");
        for r in [&own_run, &changed_run] {
            metrics.push(serde_json::json!({"run": r.name, "metrics": ferroclimb::report::metrics_of(r, dt, d_true)}));
        }
        crate::cmd::run::write(loaded.clone(), out.clone(), vec![own_run, changed_run])?;
    } else {
        metrics.push(serde_json::json!({"run": run, "metrics": ferroclimb::report::metrics_of(&finished, dt, d_true)}));
    }
    let json = serde_json::json!({
        "log": log.display().to_string(),
        "scene": scene_path.display().to_string(),
        "run": run,
        "logged": logged.len(),
        "replayed": replayed.len(),
        "bit_identical": same,
        "channels": diff,
        "replayed_fault": finished.fault.as_ref().map(ToString::to_string),
        "seconds": seconds,
        // Where the command's time went: reading and parsing the log, loading the scene and
        // building the controller, the replay loop (`seconds`), comparing and writing `commands.csv`.
        "phases_s": {"read": read_s, "setup": setup_s, "loop": seconds, "compare_csv": compare_s},
        "metrics": metrics,
        "notes": notes,
    });
    write(
        "replay.json",
        serde_json::to_string_pretty(&json)
            .map_err(|e| e.to_string())?
            .as_bytes(),
    )?;

    let mut said = String::new();
    let _ = writeln!(
        said,
        "replay of {} through scene `{}`, run `{run}`: {} logged commands, {} replayed, in {seconds:.3} s ({:.0}× the logged run's {run_time:.2} s)",
        log.display(),
        loaded.scene.name,
        logged.len(),
        replayed.len(),
        run_time / seconds.max(1e-9)
    );
    if same {
        let _ = writeln!(said, "bit-identical: every command equals the logged one, bit for bit");
    } else {
        let _ = writeln!(
            said,
            "| channel | first tick that differs | max |Δ| | RMS Δ |\n|---|---|---|---|"
        );
        for ch in diff.iter().filter(|c| c.first_tick.is_some()) {
            let _ = writeln!(
                said,
                "| {} | {} | {:.4e} | {:.4e} |",
                ch.name,
                ch.first_tick.map_or("-".into(), |t| t.to_string()),
                ch.max_abs,
                ch.rms
            );
        }
        if logged.len() != replayed.len() {
            let _ = writeln!(
                said,
                "the replay made {} commands, the log has {}",
                replayed.len(),
                logged.len()
            );
        }
    }
    if let Some(f) = &finished.fault {
        let _ = writeln!(said, "the replayed controller faulted: {f}");
    }
    for n in &notes {
        let _ = writeln!(said, "note: {n}");
    }
    let _ = writeln!(said, "output in {}", out.display());
    crate::print_out(&said)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_whose_state_the_log_lost_is_refused_by_its_tick() {
        let states = [RobotState::zeroed(0, 0), RobotState::zeroed(1, 1_000_000)];
        let mut commands = [ActuatorCommand::zeroed(0, 0), ActuatorCommand::zeroed(2, 2_000_000)];
        commands[1].sent = 1;
        let e = states_taken(Path::new("new.mcap"), &states, &commands).unwrap_err();
        assert_eq!(
            e,
            "new.mcap: command 1 answered the state of tick 2, which the log does not hold (the logger lost it?)"
        );
        // A controller that skipped tick 1 took states 0 and 2, in that order.
        let states = [
            RobotState::zeroed(0, 0),
            RobotState::zeroed(1, 1),
            RobotState::zeroed(2, 2),
        ];
        let taken = states_taken(Path::new("new.mcap"), &states, &commands).unwrap();
        assert_eq!(taken.iter().map(|s| s.seq).collect::<Vec<_>>(), [0, 2]);
    }

    #[test]
    fn the_comparison_names_the_first_tick_and_the_size_of_a_difference() {
        let a: Vec<ActuatorCommand> = (0..4).map(|k| ActuatorCommand::zeroed(k, k)).collect();
        let mut b = a.clone();
        b[2].wheel_speed[3] = 0.5;
        assert!(a.iter().zip(&a).all(|(x, y)| identical(x, y)));
        assert!(!identical(&a[2], &b[2]));
        let diff = compare(&a, &b);
        let w3 = diff.iter().find(|c| c.name == "wheel_speed[3]").unwrap();
        assert_eq!((w3.first_tick, w3.max_abs), (Some(2), 0.5));
        assert!((w3.rms - 0.25).abs() < 1e-15);
        assert!(
            diff.iter()
                .filter(|c| c.name != "wheel_speed[3]")
                .all(|c| c.first_tick.is_none())
        );
        assert_eq!(channel_names().len(), CHANNELS);
    }
}
