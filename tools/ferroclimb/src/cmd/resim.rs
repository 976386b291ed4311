//! `ferroclimb replay LOG --from-tick K [--scene SCENE]`: closed-loop resimulation from a log.
//!
//! The robot's state at tick K — the logged pose and, from the controller's telemetry, d̂ and
//! the path's clock — becomes the initial state of the scene that made the log and, with
//! `--scene`, of a changed one; each runs closed loop from tick K to the end. The run of the
//! log's own scene is compared with the log tick by tick (on the model backend it is the log,
//! bit for bit: the check that the restart restored everything the controller carries); the
//! changed scene's run is what the change would have done from there. Both runs' outputs —
//! CSVs, metrics, plots — are written side by side, over the same window.
//!
//! Only what a log holds can be restored: the model backend's platform (its state is the
//! pose) and the platform controller (its state is d̂ and the path's clock). A physics or
//! hardware log lacks the bodies' velocities and contacts, an arm log the CNN's weights at
//! tick K, a crossing log the crossing machine's state: those are refused, saying why.

use std::path::Path;

use ferroclimb::{
    core::ReferenceClock,
    ipc::{RobotState, json::state_from_json, messages::telemetry},
    report::FinishedRun,
    scene::{
        LoadedScene,
        path::{Change, ScenePath},
        schema::PlatformController,
    },
};
use serde_json::Value;

use crate::cmd::replay::{Replay, check_scene_is_the_logs, plan_of, scene_and_run};

/// One compared quantity: the first tick where the resimulation differs from the log, and by
/// how much.
#[derive(Clone, Debug, serde::Serialize)]
struct Compared {
    name: &'static str,
    first_tick: Option<u64>,
    max_abs: f64,
    rms: f64,
}

/// What the log says the controller carried into tick `k`.
struct Restart {
    state: RobotState,
    d_hat: f64,
    path: ReferenceClock,
}

fn restart_at(log: &Path, states: &[Value], telemetry: &[Value], k: u64, dt: f64) -> Result<Restart, String> {
    let seq = |v: &Value| v["seq"].as_u64();
    let span = |rows: &[Value]| match (rows.first().and_then(seq), rows.last().and_then(seq)) {
        (Some(a), Some(b)) => format!("{a}..={b}"),
        _ => "none".into(),
    };
    let state = states.iter().find(|v| seq(v) == Some(k)).ok_or_else(|| {
        format!(
            "{}: no state of tick {k} in the log (its states: {})",
            log.display(),
            span(states)
        )
    })?;
    let state = state_from_json(state).map_err(|e| format!("{}: state {k}: {e}", log.display()))?;
    let t = telemetry.iter().find(|v| seq(v) == Some(k)).ok_or_else(|| {
        format!(
            "{}: no controller telemetry of tick {k} (its telemetry: {}); a resimulation needs d̂ and the path's clock there",
            log.display(),
            span(telemetry)
        )
    })?;
    let number = |f: &str| {
        t[f].as_f64()
            .ok_or_else(|| format!("{}: telemetry {k}: `{f}` is not a number", log.display()))
    };
    let flags = t["flags"].as_u64().unwrap_or(0) as u32;
    if flags & telemetry::STEPPED == 0 {
        return Err(format!(
            "{}: at tick {k} the controller did not step (the robot was held): restart from a tick where it ran",
            log.display()
        ));
    }
    // The telemetry's path time is taken after tick k's advance: one tick on while the path
    // moved (it stepped and was not paused).
    let held = flags & telemetry::PAUSED != 0;
    let after = (number("path_time")? / dt).round() as u64;
    Ok(Restart {
        state,
        d_hat: number("d_hat")?,
        path: ReferenceClock {
            ticks: if held { after } else { after.saturating_sub(1) },
            running: true,
            held,
            paused: false,
            seen: k.saturating_sub(1),
        },
    })
}

/// Why `loaded`'s run `run` cannot restart from a log's tick, if it cannot.
fn refusal(loaded: &LoadedScene, plan: &ferroclimb::RunPlan) -> Option<String> {
    let s = &loaded.scene;
    let backend = s.backend.kind_name();
    if backend != "Model" {
        return Some(format!(
            "scene `{}` runs on the {backend} backend: a resimulation from a tick restores only what a log holds, the model backend's pose; a physics or hardware log lacks the bodies' velocities and contacts",
            s.name
        ));
    }
    match plan.controller.get::<PlatformController>() {
        None => Some(format!(
            "run `{}` is not a platform run (its controller is `{}`): a resimulation from a tick restores a platform controller (d̂ and the path's clock); an arm's CNN weights at that tick are not in the log",
            plan.name,
            plan.controller.kind_name()
        )),
        Some(c) if c.crossing.is_some() => Some(format!(
            "run `{}` crosses obstacles: the crossing machine's state at a tick is not in the log",
            plan.name
        )),
        Some(_) => None,
    }
}

/// The scene of `loaded` restarted at `r`: its initial pose the logged one, the run's d̂(0) the
/// logged d̂.
fn restarted(loaded: &LoadedScene, scene_path: &Path, run: &str, r: &Restart) -> Result<LoadedScene, String> {
    let text = ferroclimb::scene::expand(&loaded.scene);
    let path = |p: &str| ScenePath::parse(p).map_err(|e| format!("{p}: {e}"));
    let [x, y, theta] = r.state.pose;
    let changes = vec![
        (path("robot.initial_pose.x")?, Change::To(x)),
        (path("robot.initial_pose.y")?, Change::To(y)),
        (path("robot.initial_pose.theta")?, Change::To(theta)),
        (path(&format!("controllers[{run}].d_hat0"))?, Change::To(r.d_hat)),
    ];
    let text = ferroclimb::scene::path::set(&text, &changes)?;
    crate::registry()
        .load_str(scene_path, &text)
        .map_err(|e| format!("the scene restarted at the logged state is refused: {e}"))
}

/// Runs `loaded`'s run `run` from tick `k` at `r`, named `name`.
fn run_from(loaded: &LoadedScene, run: &str, k: u64, r: &Restart, name: &str) -> Result<FinishedRun, String> {
    let plans = ferroclimb::plan(&loaded.scene);
    let plan = plan_of(&plans, run, &loaded.scene.name)?;
    let mut sim = ferroclimb::Simulation::planned(&loaded.scene, plan).map_err(|e| e.to_string())?;
    sim.start_at(k, Some(r.path));
    sim.run_to_end();
    let mut finished = sim.finish();
    finished.name = name.to_string();
    Ok(finished)
}

/// The resimulation against the log, tick by tick: pose (the state), v, ω and d̂ (the
/// telemetry).
fn compare(run: &FinishedRun, states: &[Value], telemetry: &[Value], dt: f64) -> Vec<Compared> {
    fn by_tick(rows: &[Value]) -> std::collections::BTreeMap<u64, &Value> {
        rows.iter().filter_map(|v| Some((v["seq"].as_u64()?, v))).collect()
    }
    let (states, telemetry) = (by_tick(states), by_tick(telemetry));
    let names = ["x", "y", "θ", "v", "ω", "d̂"];
    let mut out: Vec<(Compared, f64, u64)> = names
        .iter()
        .map(|n| {
            (
                Compared {
                    name: n,
                    first_tick: None,
                    max_abs: 0.0,
                    rms: 0.0,
                },
                0.0,
                0,
            )
        })
        .collect();
    for s in &run.platform {
        let k = (s.t / dt).round() as u64;
        let (Some(st), Some(te)) = (states.get(&k), telemetry.get(&k)) else {
            continue;
        };
        let logged = [
            st["pose"][0].as_f64(),
            st["pose"][1].as_f64(),
            st["pose"][2].as_f64(),
            te["twist"][0].as_f64(),
            te["twist"][1].as_f64(),
            te["d_hat"].as_f64(),
        ];
        let ours = [s.pose[0], s.pose[1], s.pose[2], s.twist[0], s.twist[1], s.d_hat];
        for ((c, sq, n), (a, b)) in out.iter_mut().zip(logged.iter().zip(ours)) {
            let a = a.unwrap_or(f64::NAN);
            if a.to_bits() != b.to_bits() && c.first_tick.is_none() {
                c.first_tick = Some(k);
            }
            let d = (a - b).abs();
            c.max_abs = c.max_abs.max(d);
            *sq += d * d;
            *n += 1;
        }
    }
    out.into_iter()
        .map(|(mut c, sq, n)| {
            c.rms = if n == 0 { 0.0 } else { (sq / n as f64).sqrt() };
            c
        })
        .collect()
}

/// The comparison as a Markdown table.
fn table<'a>(rows: impl Iterator<Item = &'a Compared>) -> String {
    let mut out = String::from("| quantity | first tick that differs | max |Δ| | RMS Δ |\n|---|---|---|---|\n");
    for c in rows {
        out += &format!(
            "| {} | {} | {:.4e} | {:.4e} |\n",
            c.name,
            c.first_tick.map_or("-".into(), |t| t.to_string()),
            c.max_abs,
            c.rms
        );
    }
    out
}

pub(crate) fn resimulate(o: &Replay, k: u64) -> Result<(), String> {
    let log = &o.log;
    let files = crate::cmd::replay::read_log(log)?;
    let (mut topics, truncated) =
        ferroclimb_logger::messages_on_parts(&files, &["state", "telemetry"]).map_err(|e| e.to_string())?;
    if truncated {
        return Err(format!(
            "{}: the log is truncated (its logger did not finish it); a resimulation needs a whole log",
            log.display()
        ));
    }
    let telemetry_rows = topics.pop().unwrap_or_default();
    let state_rows = topics.pop().unwrap_or_default();
    let dir = log.parent().unwrap_or(Path::new("."));
    // The log's own scene, always; the changed one if given.
    let own_path = dir.join("scene.ron");
    let (own, run) = scene_and_run(log, &own_path, o.run.as_deref())?;
    let own_plans = ferroclimb::plan(&own.scene);
    let own_plan = plan_of(&own_plans, &run, &own.scene.name)?;
    if let Some(why) = refusal(&own, own_plan) {
        return Err(why);
    }
    let dt = own.scene.run.dt.get();
    let restart = restart_at(log, &state_rows, &telemetry_rows, k, dt)?;
    let started = std::time::Instant::now();
    let baseline = run_from(
        &restarted(&own, &own_path, &run, &restart)?,
        &run,
        k,
        &restart,
        &format!("{run}_logged"),
    )?;
    let against_log = compare(&baseline, &state_rows, &telemetry_rows, dt);
    let reproduced = against_log.iter().all(|c| c.first_tick.is_none());
    let mut runs = vec![baseline];
    let changed = match &o.scene {
        Some(path) if path != &own_path => {
            let (changed, _) = scene_and_run(log, path, Some(&run))?;
            check_scene_is_the_logs(log, &files[0].1, &changed, path)?;
            let plans = ferroclimb::plan(&changed.scene);
            let plan = plan_of(&plans, &run, &changed.scene.name)?;
            if let Some(why) = refusal(&changed, plan) {
                return Err(why);
            }
            if changed.scene.run.dt.get() != dt {
                return Err(format!(
                    "{}: dt {} s, the log's {dt} s: a resimulation keeps the log's ticks",
                    path.display(),
                    changed.scene.run.dt.get()
                ));
            }
            runs.push(run_from(
                &restarted(&changed, path, &run, &restart)?,
                &run,
                k,
                &restart,
                &format!("{run}_changed"),
            )?);
            Some(changed)
        }
        _ => None,
    };
    // What the change did, against the log over the same window.
    let change = runs.get(1).map(|r| compare(r, &state_rows, &telemetry_rows, dt));
    let seconds = started.elapsed().as_secs_f64();
    let out = o.out.clone().unwrap_or_else(|| dir.join(format!("resim-{run}-{k}")));
    let dt_true = own.scene.robot.body.centroid_offset.get();
    let metrics: Vec<Value> = runs
        .iter()
        .map(|r| {
            serde_json::json!({
                "run": r.name,
                "fault": r.fault.as_ref().map(ToString::to_string),
                "metrics": ferroclimb::report::metrics_of(r, dt, dt_true),
            })
        })
        .collect();
    let faults: Vec<String> = runs
        .iter()
        .filter_map(|r| r.fault.as_ref().map(|f| format!("{}: {f}", r.name)))
        .collect();
    let scene_for_outputs = changed.unwrap_or(own);
    crate::cmd::run::write(scene_for_outputs, out.clone(), runs)?;
    let report = serde_json::json!({
        "log": log.display().to_string(),
        "run": run,
        "from_tick": k,
        "from_t": k as f64 * dt,
        "restored": {"pose": restart.state.pose, "d_hat": restart.d_hat, "path_ticks": restart.path.ticks,
                     "paused": restart.path.held},
        "log_reproduced": reproduced,
        "against_log": against_log,
        "changed_against_log": change,
        "runs": metrics,
        "seconds": seconds,
    });
    ferroclimb::report::csv::write_atomic(
        &out.join("resim.json"),
        serde_json::to_string_pretty(&report)
            .map_err(|e| e.to_string())?
            .as_bytes(),
    )
    .map_err(|e| e.to_string())?;
    let mut said = format!(
        "resimulation of {} run `{run}` from tick {k} (t = {:.3} s), closed loop, in {seconds:.3} s\n",
        log.display(),
        k as f64 * dt
    );
    if reproduced {
        said += "the log's own scene reproduces the log from there, bit for bit (pose, v, ω, d̂)\n";
    } else {
        said += "the log's own scene departs from the log:\n";
        said += &table(against_log.iter().filter(|c| c.first_tick.is_some()));
    }
    if let Some(change) = &change {
        said += "the changed scene against the log:\n";
        said += &table(change.iter());
    }
    for m in &metrics {
        let settle = |sig: &str| m["metrics"]["settling"][sig]["0.01"].to_string();
        said += &format!(
            "{}: settled to |e| < 0.01 at x_e {}, y_e {}, θ_e {}\n",
            m["run"].as_str().unwrap_or_default(),
            settle("x_e"),
            settle("y_e"),
            settle("theta_e")
        );
    }
    for f in faults {
        said += &format!("faulted: {f}\n");
    }
    said += &format!("output in {}\n", out.display());
    crate::print_out(&said)
}
