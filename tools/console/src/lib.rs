//! The operator console ("upper computer" of §4.2): a web page on a loopback port that sets
//! the preset path and the speed, starts, pauses and stops a run, resets a fault, and shows
//! the robot live; and the same topics for Foxglove over its WebSocket protocol.
//!
//! Owns the HTTP server, the runs it launches (`ferroclimb launch` of the console's scene with
//! the operator's path, on the wall clock) and a watcher of their topics. It talks to a run
//! only through the deployment's topics, like every other process: commands go out on the
//! `operator` and `reset` topics, live data comes in on `state`, `command`, `telemetry` and
//! `status`. Every command is checked here before anything reaches the robot.

pub mod foxglove;
pub mod guard;
pub mod live;
pub mod path;
pub mod weld;

use std::{
    net::SocketAddr,
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    sync::{
        Arc, Mutex, MutexGuard,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

use axum::{
    Router,
    body::Bytes,
    extract::State,
    http::StatusCode,
    response::{Html, IntoResponse, Json, Response},
    routing::{get, post},
};
use ferroclimb_ipc::messages::operator;
use ferroclimb_scene::{
    Scene,
    kind::Kinds,
    schema::{Controller, PlatformController},
};
use serde_json::{Value, json};
use tokio::sync::broadcast;

use crate::{guard::Guard, live::Watcher, weld::WeldJob};

/// The operator's page (one file: HTML, CSS and script).
pub const PAGE: &str = include_str!("../assets/index.html");

/// How the console is served.
#[derive(Clone, Debug)]
pub struct ConsoleOptions {
    /// The scene whose robot, world, backend and controller a run uses.
    pub scene: PathBuf,
    /// The page's address (loopback unless the user asked otherwise).
    pub bind: SocketAddr,
    /// The Foxglove WebSocket's address, if served.
    pub foxglove: Option<SocketAddr>,
    /// The `ferroclimb` executable that launches runs.
    pub exe: PathBuf,
    /// Where runs write their outputs (one folder per run).
    pub work_dir: PathBuf,
    /// The kinds the scene may name (the registry of the binary that serves the console).
    pub kinds: Kinds,
    /// The secret every API request and the Foxglove WebSocket must carry (`guard`).
    pub token: String,
    /// Origins accepted besides the console's own.
    pub allow_origins: Vec<String>,
    /// The wheels' width in the 3-D view, m (the physics backend's).
    pub wheel_width: f64,
    /// Whether a scene's controller drives the platform (its kind says so in the registry
    /// that serves the console): one of a kind other than `Platform` runs as the scene
    /// writes it.
    pub drives_platform: fn(&Controller) -> bool,
}

/// What the operator sets for a run of the console's scene.
#[derive(Clone, Debug)]
pub enum Job {
    /// The scene's weld: its travel speed.
    Weld(Box<WeldJob>),
    /// ferroclimb's `Platform` controller: its path and speed.
    Path,
    /// A platform controller of another kind (a user's): it runs with its own reference and
    /// the scene's duration; the operator starts, pauses, stops and resets it.
    AsWritten {
        /// The controller's name in the scene.
        controller: String,
        /// Its kind.
        kind: String,
    },
}

impl Job {
    /// The job of `scene`: its weld, else its first `Platform` controller, else its first
    /// controller that `drives_platform`; `None` if it has none of them.
    pub fn of(scene: &Scene, drives_platform: fn(&Controller) -> bool) -> Option<Self> {
        if let Some(job) = weld::job_of(scene) {
            return Some(Self::Weld(Box::new(job)));
        }
        if scene
            .controllers
            .iter()
            .any(|c| c.get::<PlatformController>().is_some())
        {
            return Some(Self::Path);
        }
        scene
            .controllers
            .iter()
            .find(|c| drives_platform(c))
            .map(|c| Self::AsWritten {
                controller: c.name().to_string(),
                kind: c.kind_name().to_string(),
            })
    }

    fn weld(&self) -> Option<&WeldJob> {
        match self {
            Self::Weld(job) => Some(job),
            _ => None,
        }
    }
}

/// A launched run.
struct Run {
    id: u64,
    child: Child,
    prefix: String,
    out: PathBuf,
    started: Instant,
    duration_s: f64,
    path: Vec<[f64; 2]>,
}

/// How the last run ended.
#[derive(Clone, Debug, serde::Serialize)]
struct Ended {
    id: u64,
    exit: Option<i32>,
    message: String,
    metrics: Value,
    path: Vec<[f64; 2]>,
}

struct Console {
    base: Scene,
    /// What the operator sets: a weld's travel speed, the platform's path, or nothing (a
    /// user's controller as written).
    job: Job,
    options: ConsoleOptions,
    watcher: Watcher,
    run: Mutex<Option<Run>>,
    ended: Mutex<Option<Ended>>,
    next_id: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn refuse(status: StatusCode, message: impl Into<String>) -> Response {
    let message = ferroclimb_scene::error::elide(&message.into()).into_owned();
    (status, Json(json!({"error": message}))).into_response()
}

/// Serves the console until `stop` is set; `ready` gets the page's and Foxglove's addresses.
pub fn serve(
    options: ConsoleOptions,
    stop: Arc<AtomicBool>,
    ready: impl FnOnce(SocketAddr, Option<SocketAddr>),
) -> Result<(), String> {
    let loaded = ferroclimb_scene::load(&options.scene, &options.kinds).map_err(|e| e.to_string())?;
    let Some(job) = Job::of(&loaded.scene, options.drives_platform) else {
        return Err(format!(
            "{}: the console needs a scene with a platform or a weld controller",
            options.scene.display()
        ));
    };
    let (fox_tx, _) = broadcast::channel(1024);
    let forward_tx = fox_tx.clone();
    let watcher = Watcher::start(move |m| {
        let _ = forward_tx.send(Arc::new(m));
    })?;
    let console = Arc::new(Console {
        base: loaded.scene,
        job,
        options: options.clone(),
        watcher,
        run: Mutex::new(None),
        ended: Mutex::new(None),
        next_id: AtomicU64::new(1),
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let result = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(options.bind)
            .await
            .map_err(|e| format!("cannot serve the console on {}: {e}", options.bind))?;
        let addr = listener.local_addr().map_err(|e| e.to_string())?;
        let fox = match options.foxglove {
            Some(a) => Some(
                tokio::net::TcpListener::bind(a)
                    .await
                    .map_err(|e| format!("cannot serve Foxglove on {a}: {e}"))?,
            ),
            None => None,
        };
        let fox_addr = fox.as_ref().and_then(|l| l.local_addr().ok());
        ready(addr, fox_addr);
        let app = guarded(
            router(console.clone()),
            Guard::new(addr, &options.token, &options.allow_origins),
        );
        let stopping = |stop: Arc<AtomicBool>| async move {
            while !stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        };
        if let (Some(fox), Some(fox_addr)) = (fox, fox_addr) {
            let guard = Guard::new(fox_addr, &options.token, &options.allow_origins).everywhere();
            let fox_app = guarded(foxglove::router(fox_tx.clone()), guard);
            let s = stop.clone();
            tokio::spawn(async move {
                let _ = axum::serve(fox, fox_app).with_graceful_shutdown(stopping(s)).await;
            });
        }
        axum::serve(listener, app)
            .with_graceful_shutdown(stopping(stop.clone()))
            .await
            .map_err(|e| e.to_string())
    });
    // A run still going is stopped with the console.
    if let Some(mut run) = lock(&console.run).take() {
        terminate(&mut run.child);
    }
    result
}

/// `router` behind `guard`: every request is checked before it is routed.
pub fn guarded(router: Router, guard: Guard) -> Router {
    let guard = Arc::new(guard);
    router.layer(axum::middleware::from_fn(
        move |req: axum::extract::Request, next: axum::middleware::Next| {
            let guard = guard.clone();
            async move {
                match guard.check(req.method(), req.uri(), req.headers()) {
                    Ok(()) => next.run(req).await,
                    Err(refusal) => refusal,
                }
            }
        },
    ))
}

fn router(console: Arc<Console>) -> Router {
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/scene", get(scene_info))
        .route("/api/live", get(live))
        .route("/api/path", post(check_path))
        .route("/api/start", post(start))
        .route("/api/pause", post(|s, b| command(s, operator::PAUSE, b)))
        .route("/api/resume", post(|s, b| command(s, operator::RESUME, b)))
        .route("/api/stop", post(|s, b| command(s, operator::STOP, b)))
        .route("/api/reset", post(reset))
        .with_state(console)
}

/// A request checked: the run's scene and what the page draws of it (a path's preview or a
/// weld's, as JSON with `points`, `duration_s` and `length_mm` either way).
pub struct Planned {
    /// The scene the run launches.
    pub scene: Scene,
    /// The preview, as the page reads it.
    pub preview: Value,
    /// Its points, (x, y) m, kept with the run.
    pub points: Vec<[f64; 2]>,
}

/// The body as `{"path": "...", "speed_mm_min": ...}` (a weld's needs no path, a scene run as
/// written neither), checked.
fn plan_request(console: &Console, body: &Bytes) -> Result<Planned, String> {
    checked_request(
        &console.base,
        &console.job,
        &console.options.scene,
        &console.options.kinds,
        body,
    )
}

/// A request's body checked as the console checks it before anything is launched: JSON, the
/// path's text (unless the scene welds) and the speed, and the scene they make from `base`
/// (read from `scene`).
pub fn checked_request(base: &Scene, job: &Job, scene: &Path, kinds: &Kinds, body: &[u8]) -> Result<Planned, String> {
    checked(base, job, scene, kinds, body).map_err(|e| ferroclimb_scene::error::elide(&e).into_owned())
}

fn checked(base: &Scene, job: &Job, scene: &Path, kinds: &Kinds, body: &[u8]) -> Result<Planned, String> {
    let v: Value = serde_json::from_slice(body).map_err(|e| format!("the request is not JSON: {e}"))?;
    let planned = match job {
        Job::Weld(job) => {
            let speed = weld::speed(&v["speed_mm_min"])?;
            let preview = weld::preview(job, speed);
            Planned {
                scene: weld::scene_for(base, job, speed)?,
                points: preview.points.clone(),
                preview: json!(preview),
            }
        }
        Job::AsWritten { controller, kind } => {
            // Nothing of the run is the operator's to set: a path or a speed is refused
            // rather than ignored.
            if let Some(key) = ["path", "speed_mm_min"].into_iter().find(|k| !v[*k].is_null()) {
                return Err(format!(
                    "`{key}`: the scene's controller `{controller}` ({kind}) runs as the scene writes it; the console sets no path or speed for it"
                ));
            }
            let mut scene = base.clone();
            scene.controllers.retain(|c| c.name() == controller);
            Planned {
                preview: json!({
                    "job": "as_written",
                    "controller": controller,
                    "kind": kind,
                    "duration_s": scene.run.duration.get(),
                    "length_mm": Value::Null,
                    "points": [],
                }),
                scene,
                points: Vec::new(),
            }
        }
        Job::Path => {
            let text = v["path"]
                .as_str()
                .ok_or("the request has no `path` text (e.g. \"L 700\")")?;
            let plan = path::parse(text, &v["speed_mm_min"])?;
            let made = path::scene_for(base, &plan, 2.0)?;
            let preview = path::preview(&made, &plan)?;
            Planned {
                scene: made,
                points: preview.points.clone(),
                preview: json!(preview),
            }
        }
    };
    // The scene's own checks too (the same as `ferroclimb check`).
    ferroclimb_scene::load_str(scene, &ferroclimb_scene::expand(&planned.scene), kinds).map_err(|e| e.to_string())?;
    Ok(planned)
}

async fn scene_info(State(c): State<Arc<Console>>) -> Json<Value> {
    let start = path::start_of(&c.base);
    if let Job::AsWritten { controller, kind } = &c.job {
        return Json(json!({
            "scene": c.base.name,
            "job": "as_written",
            "controller": controller,
            "kind": kind,
            "start": [start.x, start.y, start.z],
            "max_speed_mm_min": path::MAX_SPEED_MM_MIN,
            "presets": [
                {"name": format!("`{controller}` ({kind}) as the scene writes it, {} s", c.base.run.duration.get()), "path": "", "speed_mm_min": 0},
            ],
        }));
    }
    if let Some(job) = c.job.weld() {
        let speed = job.scene_speed.0;
        return Json(json!({
            "scene": c.base.name,
            "job": "weld",
            "start": [start.x, start.y, start.z],
            "max_speed_mm_min": path::MAX_SPEED_MM_MIN,
            "weld": weld::preview(job, speed),
            "presets": [
                {"name": format!("weld seam {} at {speed} mm/min", job.seam_name), "path": "", "speed_mm_min": speed},
            ],
        }));
    }
    Json(json!({
        "scene": c.base.name,
        "job": "path",
        "start": [start.x, start.y, start.z],
        "max_speed_mm_min": path::MAX_SPEED_MM_MIN,
        "presets": [
            {"name": "§4.2 path 1: 700 mm straight", "path": "L 700", "speed_mm_min": 700},
            {"name": "§4.2 path 2: 1200 mm with a 90° turn", "path": "L 400, A 200 -90, L 485.84", "speed_mm_min": 700},
            {"name": "a 90° turn of 200 mm radius", "path": "A 200 -90", "speed_mm_min": 700},
        ],
    }))
}

async fn check_path(State(c): State<Arc<Console>>, body: Bytes) -> Response {
    match plan_request(&c, &body) {
        Ok(planned) => Json(planned.preview).into_response(),
        Err(e) => refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
    }
}

async fn start(State(c): State<Arc<Console>>, body: Bytes) -> Response {
    let plan = match plan_request(&c, &body) {
        Ok(p) => p,
        Err(e) => return refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
    };
    match launch(&c, plan) {
        Ok(v) => Json(v).into_response(),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e),
    }
}

/// Stops a run still going, writes the run's scene and launches it (on the wall clock, as the
/// console's scenes are).
fn launch(c: &Console, planned: Planned) -> Result<Value, String> {
    let mut guard = lock(&c.run);
    if let Some(mut old) = guard.take() {
        terminate(&mut old.child);
    }
    let Planned { scene, preview, points } = planned;
    let id = c.next_id.fetch_add(1, Ordering::Relaxed);
    let dir = c.options.work_dir.join(format!("run{id}"));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let scene_file = dir.join("scene.ron");
    // Beside the console's scene, so relative paths in it (weights) still resolve.
    let text = ferroclimb_scene::expand(&scene);
    std::fs::write(&scene_file, &text).map_err(|e| format!("{}: {e}", scene_file.display()))?;
    let log = std::fs::File::create(dir.join("launch.log")).map_err(|e| e.to_string())?;
    let out = dir.join("out");
    // The console names the deployment's prefix (fresh and unguessable, as `launch` would
    // pick) so it knows where to watch.
    let base = format!(
        "{}/console{id}-{}",
        scene.name,
        ferroclimb_ipc::node::nonce().map_err(|e| e.to_string())?
    );
    let child = Command::new(&c.options.exe)
        .arg("launch")
        .arg(&scene_file)
        .arg("--prefix")
        .arg(&base)
        .arg("--out")
        .arg(&out)
        .stdout(log.try_clone().map_err(|e| e.to_string())?)
        .stderr(log)
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot launch the run: {e}"))?;
    let controller = scene.controllers[0].name().to_string();
    let prefix = format!("{base}/{controller}");
    let view = ferroclimb_frames::foxglove::View::of(&scene, &controller, c.options.wheel_width, Default::default());
    c.watcher
        .watch(&prefix, Some(view), c.job.weld().map(|j| j.seam.clone()))?;
    tracing::info!(%prefix, dir = %dir.display(), "run launched");
    *lock(&c.ended) = None;
    *guard = Some(Run {
        id,
        child,
        prefix: prefix.clone(),
        out,
        started: Instant::now(),
        duration_s: scene.run.duration.get(),
        path: points,
    });
    Ok(json!({"run": id, "prefix": prefix, "duration_s": scene.run.duration.get(), "path": preview}))
}

/// SIGTERM, so the launcher stops its processes; SIGKILL if it has not ended in 3 s.
fn terminate(child: &mut Child) {
    let pid = child.id() as i32;
    // SAFETY: kill(2) on a child we spawned and have not reaped.
    unsafe {
        libc::kill(pid, libc::SIGTERM);
    }
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// Reaps a finished run into `ended`.
fn reap(c: &Console) {
    let mut guard = lock(&c.run);
    let Some(run) = guard.as_mut() else { return };
    let Ok(Some(status)) = run.child.try_wait() else { return };
    let metrics = std::fs::read_to_string(run.out.join("metrics.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let log =
        std::fs::read_to_string(run.out.parent().unwrap_or(Path::new(".")).join("launch.log")).unwrap_or_default();
    let message = log
        .lines()
        .rev()
        .find(|l| l.starts_with("error:"))
        .map(str::to_string)
        .unwrap_or_else(|| {
            if status.success() {
                "the run finished".into()
            } else {
                format!("the run ended: {status}")
            }
        });
    *lock(&c.ended) = Some(Ended {
        id: run.id,
        exit: status.code(),
        message,
        metrics,
        path: std::mem::take(&mut run.path),
    });
    *guard = None;
}

async fn live(State(c): State<Arc<Console>>) -> Json<Value> {
    reap(&c);
    let view = c.watcher.live();
    let run = {
        let guard = lock(&c.run);
        match (&*guard, &*lock(&c.ended)) {
            (Some(r), _) => json!({"state": "running", "id": r.id, "prefix": r.prefix, "path": r.path,
                                   "elapsed_s": r.started.elapsed().as_secs_f64(), "duration_s": r.duration_s}),
            (None, Some(e)) => json!({"state": if e.exit == Some(0) { "finished" } else { "failed" },
                                      "id": e.id, "exit": e.exit, "message": e.message, "metrics": e.metrics,
                                      "path": e.path}),
            (None, None) => json!({"state": "idle"}),
        }
    };
    Json(json!({"run": run, "live": view}))
}

/// Who sent a command, for the fault it may latch: `console`, or `console: <why>` when the body
/// says why (`{"why": "..."}`, at most 80 characters kept).
fn sender(body: &[u8]) -> String {
    let why = serde_json::from_slice::<Value>(body)
        .ok()
        .and_then(|v| v["why"].as_str().map(|w| w.chars().take(80).collect::<String>()));
    match why {
        Some(w) if !w.is_empty() => format!("console: {w}"),
        _ => "console".into(),
    }
}

async fn command(State(c): State<Arc<Console>>, action: u32, body: Bytes) -> Response {
    if lock(&c.run).is_none() {
        return refuse(StatusCode::CONFLICT, "no run is going; start one first");
    }
    match c.watcher.operator(action, &sender(&body)) {
        Ok(()) => Json(json!({"ok": true})).into_response(),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e),
    }
}

async fn reset(State(c): State<Arc<Console>>) -> Response {
    if lock(&c.run).is_none() {
        return refuse(StatusCode::CONFLICT, "no run is going; nothing to reset");
    }
    match c.watcher.reset("console") {
        Ok(()) => Json(json!({"ok": true})).into_response(),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e),
    }
}
