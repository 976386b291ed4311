//! The console's view of a running deployment: a thread that owns the iceoryx2 ports (they
//! are not `Send`), keeps the newest state, command, telemetry and status, a decimated trail
//! and error history, forwards messages to Foxglove clients, and sends operator commands and
//! resets for the web handlers.

use std::{
    collections::BTreeMap,
    sync::{
        Arc, Mutex, MutexGuard,
        atomic::{AtomicBool, Ordering},
        mpsc,
    },
    time::Duration,
};

use ferroclimb_frames::foxglove::View;
use ferroclimb_ipc::{
    ActuatorCommand, OperatorCommand, Reset, RobotState, Status, Telemetry, Text, TopicSet,
    messages::{mode, telemetry},
    node::{open_node, publisher, services_under, subscriber},
    topics::{COMMAND, OPERATOR, RESET, STATE, STATUS, TELEMETRY},
};
use ferroclimb_model::seam::Seam;
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber, update_connections::UpdateConnections},
    prelude::*,
};
use serde::Serialize;

/// Most points kept in the trail and the error history (older ones are thinned).
const MAX_POINTS: usize = 4000;

/// One process's mode as its status says.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ProcessView {
    /// `running` or `safe hold`.
    pub mode: String,
    /// The latched fault, empty without one.
    pub fault: String,
}

/// What the page shows.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Live {
    /// The deployment watched.
    pub prefix: Option<String>,
    /// Simulated (or hardware) time of the newest state, s.
    pub t: f64,
    /// States received.
    pub states: u64,
    /// Measured pose (x, y, θ).
    pub pose: [f64; 3],
    /// Reference pose.
    pub pose_d: [f64; 3],
    /// Tracking error (x_e, y_e, θ_e).
    pub error: [f64; 3],
    /// Commanded (v, ω).
    pub twist: [f64; 2],
    /// d̂, m.
    pub d_hat: f64,
    /// Time along the path, s.
    pub path_time: f64,
    /// Wheel speeds, rad/s, in slot order (front left, front right, middle left, ...).
    pub wheel_speed: [f64; 6],
    /// Commanded wheel speeds.
    pub wheel_command: [f64; 6],
    /// Lift-leg extensions, m (front, middle, rear).
    pub lift_leg_extension: [f64; 3],
    /// Magnet gaps, m.
    pub magnet_gap: [f64; 6],
    /// Arm joint positions, rad.
    pub joint_q: [f64; 5],
    /// The crossing phase in words.
    pub crossing: String,
    /// Adhesion margin.
    pub margin: f64,
    /// The operator paused the path.
    pub paused: bool,
    /// Each process's mode and fault.
    pub processes: BTreeMap<String, ProcessView>,
    /// (x, y) every 50 ms of the run's time.
    pub trail: Vec<[f64; 2]>,
    /// (t, x_e, y_e, θ_e) every 50 ms.
    pub errors: Vec<[f64; 4]>,
    /// The weld, when the run welds.
    pub weld: Option<WeldView>,
}

/// What the page shows of a weld.
#[derive(Clone, Debug, Default, Serialize)]
pub struct WeldView {
    /// The weld's phase in words (`approach`, `striking`, `welding`, `paused`, `hopping`,
    /// `parked`, `stopped`).
    pub phase: String,
    /// Where along the seam the torch should be, m.
    pub s: f64,
    /// The controller has the arc on (the backend puts it out in the safe state whatever the
    /// controller says).
    pub arc: bool,
    /// The controller's estimate of the torch's (lateral, standoff) errors, m.
    pub error: Option<[f64; 2]>,
    /// The torch tip as the controller sees it: surface (x, y) and height above the plate, m.
    pub torch: [f64; 3],
    /// The tip's (x, y) and the arc (1 on, 0 off) every 50 ms of the run's time.
    pub trail: Vec<[f64; 3]>,
    /// The seam the camera found, placed on the surface: (x, y) every 50 ms.
    pub found: Vec<[f64; 2]>,
    /// (t, lateral, standoff) errors every 50 ms while the controller has an estimate.
    pub errors: Vec<[f64; 3]>,
    /// The tip against the drawn seam, for the close view: (s, left of the drawn line, arc)
    /// every 50 ms, m.
    pub trail_on_seam: Vec<[f64; 3]>,
    /// The camera's findings against the drawn seam: (s, left of the drawn line), m.
    pub found_on_seam: Vec<[f64; 2]>,
    /// The run's time of the last sample, s.
    #[serde(skip)]
    sampled: Option<f64>,
}

/// A request to the watcher thread.
enum Request {
    Watch(String, Option<Box<View>>, Option<Box<Seam>>),
    Operator(u32, String),
    Reset(String),
}

/// A request with the channel its answer goes back on.
type Asked = (Request, mpsc::Sender<Result<(), String>>);

/// A message forwarded to Foxglove clients: (topic, stamp ns, JSON).
pub type Forwarded = (&'static str, u64, String);

/// Handle to the watcher thread.
pub struct Watcher {
    tx: Mutex<mpsc::Sender<Asked>>,
    live: Arc<Mutex<Live>>,
    stop: Arc<AtomicBool>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

struct Ports {
    state: Subscriber<ipc::Service, RobotState, ()>,
    command: Subscriber<ipc::Service, ActuatorCommand, ()>,
    telemetry: Subscriber<ipc::Service, Telemetry, ()>,
    status: Subscriber<ipc::Service, Status, ()>,
    operator: Publisher<ipc::Service, OperatorCommand, ()>,
    reset: Publisher<ipc::Service, Reset, ()>,
}

fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The console's ports on a deployment's topics.
fn open_ports(node: &Node<ipc::Service>, topics: &TopicSet) -> Result<Ports, String> {
    let e = |e: ferroclimb_ipc::IpcError| e.to_string();
    Ok(Ports {
        state: subscriber(node, topics, &STATE).map_err(e)?,
        command: subscriber(node, topics, &COMMAND).map_err(e)?,
        telemetry: subscriber(node, topics, &TELEMETRY).map_err(e)?,
        status: subscriber(node, topics, &STATUS).map_err(e)?,
        operator: publisher(node, topics, &OPERATOR).map_err(e)?,
        reset: publisher(node, topics, &RESET).map_err(e)?,
    })
}

impl Watcher {
    /// Starts the thread; `forward` receives every message for Foxglove.
    pub fn start(forward: impl Fn(Forwarded) + Send + 'static) -> Result<Self, String> {
        let live = Arc::new(Mutex::new(Live::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<Asked>();
        let (thread_live, thread_stop) = (live.clone(), stop.clone());
        let (ready_tx, ready_rx) = mpsc::channel();
        std::thread::Builder::new()
            .name("console-watch".into())
            .spawn(move || {
                let node = match open_node("ferroclimb-console") {
                    Ok(n) => {
                        let _ = ready_tx.send(Ok(()));
                        n
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                let mut ports: Option<Ports> = None;
                // A deployment asked for but not started yet: its ports are opened once its
                // own processes have created a service, never before — the launcher refuses
                // to start on services someone else already holds.
                let mut pending: Option<String> = None;
                // The watched run's 3-D view, whose Foxglove messages go out beside the topics.
                let mut view: Option<Box<View>> = None;
                // The welded seam as drawn, where the camera's findings are placed.
                let mut seam: Option<Box<Seam>> = None;
                let mut seq = 0u64;
                while !thread_stop.load(Ordering::Relaxed) {
                    if let Some(prefix) = pending.take() {
                        if services_under(&prefix).is_ok_and(|s| !s.is_empty()) {
                            match open_ports(&node, &TopicSet::new(&prefix)) {
                                Ok(p) => ports = Some(p),
                                Err(e) => tracing::warn!(%prefix, "cannot watch the run: {e}"),
                            }
                        } else {
                            pending = Some(prefix);
                        }
                    }
                    while let Ok((req, reply)) = rx.try_recv() {
                        let result = match req {
                            Request::Watch(prefix, next, drawn) => {
                                ports = None;
                                view = next;
                                seam = drawn;
                                pending = Some(prefix.clone());
                                *lock(&thread_live) = Live {
                                    prefix: Some(prefix),
                                    ..Live::default()
                                };
                                Ok(())
                            }
                            Request::Operator(..) | Request::Reset(_) if ports.is_none() && pending.is_some() => {
                                Err("the run is starting; try again in a moment".into())
                            }
                            Request::Operator(action, by) => match &ports {
                                None => Err("no run is being watched".into()),
                                Some(p) => {
                                    seq += 1;
                                    let _ = p.operator.update_connections();
                                    p.operator
                                        .send_copy(OperatorCommand {
                                            seq,
                                            stamp_ns: unix_ns(),
                                            action,
                                            reserved: 0,
                                            by: Text::new(&by),
                                        })
                                        .map(|_| ())
                                        .map_err(|e| format!("{e:?}"))
                                }
                            },
                            Request::Reset(by) => match &ports {
                                None => Err("no run is being watched".into()),
                                Some(p) => {
                                    seq += 1;
                                    let _ = p.reset.update_connections();
                                    p.reset
                                        .send_copy(Reset {
                                            seq,
                                            stamp_ns: unix_ns(),
                                            by: Text::new(&by),
                                        })
                                        .map(|_| ())
                                        .map_err(|e| format!("{e:?}"))
                                }
                            },
                        };
                        let _ = reply.send(result);
                    }
                    if let Some(p) = &ports {
                        drain(p, &thread_live, view.as_deref_mut(), seam.as_deref(), &forward);
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            })
            .map_err(|e| e.to_string())?;
        ready_rx.recv().map_err(|_| "the watcher thread ended".to_string())??;
        Ok(Self {
            tx: Mutex::new(tx),
            live,
            stop,
        })
    }

    fn ask(&self, req: Request) -> Result<(), String> {
        let (tx, rx) = mpsc::channel();
        lock(&self.tx)
            .send((req, tx))
            .map_err(|_| "the watcher thread ended".to_string())?;
        rx.recv_timeout(Duration::from_secs(5))
            .map_err(|_| "the watcher thread did not answer".to_string())?
    }

    /// Watches the deployment with this topic prefix (and forgets the previous one).
    /// With `view`, Foxglove's 3-D channels of the run go out too; with `seam` (the welded
    /// seam as drawn), the camera's findings are placed on the surface.
    pub fn watch(&self, prefix: &str, view: Option<View>, seam: Option<Seam>) -> Result<(), String> {
        self.ask(Request::Watch(
            prefix.to_string(),
            view.map(Box::new),
            seam.map(Box::new),
        ))
    }

    /// Sends an operator command (`ferroclimb_ipc::messages::operator`).
    pub fn operator(&self, action: u32, by: &str) -> Result<(), String> {
        self.ask(Request::Operator(action, by.to_string()))
    }

    /// Sends a fault reset.
    pub fn reset(&self, by: &str) -> Result<(), String> {
        self.ask(Request::Reset(by.to_string()))
    }

    /// The newest view.
    pub fn live(&self) -> Live {
        lock(&self.live).clone()
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// A weld controller's telemetry into the weld's view: the newest values, every finding of the
/// camera, and the tip and errors every 50 ms of the run's time.
fn weld_telemetry(w: &mut WeldView, t: &Telemetry, seam: Option<&Seam>) {
    let time = t.stamp_ns as f64 * 1e-9;
    let sample = w.sampled.is_none_or(|last| time - last >= 0.05 - 1e-9);
    if sample {
        w.sampled = Some(time);
    }
    let phase = (t.weld_phase - 1) as usize;
    w.phase = ferroclimb_control::weld::PHASE_NAMES
        .get(phase)
        .map_or_else(|| format!("phase {phase}"), |n| (*n).to_string());
    w.s = t.weld_s;
    w.arc = t.flags & telemetry::ARC != 0;
    w.error = (t.flags & telemetry::WELD_ESTIMATE != 0).then_some(t.weld_error);
    if t.flags & telemetry::WELD_TORCH != 0 {
        w.torch = t.torch;
    }
    // A finding comes with the frame that made it (the camera's rate).
    if let (Some(seam), true) = (seam, t.flags & telemetry::WELD_DETECTED != 0) {
        push_thinned(
            &mut w.found,
            crate::weld::on_surface(seam, t.detected[0], t.detected[1]),
        );
        push_thinned(&mut w.found_on_seam, t.detected);
    }
    if sample {
        if t.flags & telemetry::WELD_TORCH != 0 {
            let arc = f64::from(u8::from(w.arc));
            push_thinned(&mut w.trail, [t.torch[0], t.torch[1], arc]);
            if let Some(seam) = seam {
                let at = seam.locate(nalgebra::Vector2::new(t.torch[0], t.torch[1]));
                push_thinned(&mut w.trail_on_seam, [at.s + at.beyond, at.lateral, arc]);
            }
        }
        if let Some(e) = w.error {
            push_thinned(&mut w.errors, [time, e[0], e[1]]);
        }
    }
}

/// Keeps every other point once the list is full, so a long run stays drawable.
fn push_thinned<T>(v: &mut Vec<T>, x: T) {
    if v.len() >= MAX_POINTS {
        let mut i = 0;
        v.retain(|_| {
            i += 1;
            i % 2 == 0
        });
    }
    v.push(x);
}

fn drain(
    p: &Ports,
    live: &Mutex<Live>,
    mut view: Option<&mut View>,
    seam: Option<&Seam>,
    forward: &impl Fn(Forwarded),
) {
    let fox = |out: Vec<(&'static str, serde_json::Value)>, stamp: u64| {
        for (topic, v) in out {
            forward((topic, stamp, v.to_string()));
        }
    };
    use ferroclimb_ipc::json::{command_json, state_json, status_json, telemetry_json};
    let mut l = lock(live);
    while let Ok(Some(s)) = p.state.receive() {
        let t = s.stamp_ns as f64 * 1e-9;
        // Every 50 ms of the run's time (and the first state).
        let sample = l.states == 0 || (t / 0.05).floor() > (l.t / 0.05).floor();
        l.t = t;
        l.states += 1;
        l.pose = s.pose;
        l.wheel_speed = s.wheel_speed;
        l.lift_leg_extension = s.lift_leg_extension;
        l.magnet_gap = s.magnet_gap;
        l.joint_q = s.joint_q;
        if sample {
            push_thinned(&mut l.trail, [s.pose[0], s.pose[1]]);
            forward(("/state", s.stamp_ns, state_json(&s).to_string()));
        }
        if let Some(v) = view.as_deref_mut() {
            fox(v.state(&s), s.stamp_ns);
        }
    }
    while let Ok(Some(c)) = p.command.receive() {
        l.wheel_command = c.wheel_speed;
        if c.seq % 50 == 0 {
            forward(("/command", c.stamp_ns, command_json(&c).to_string()));
        }
    }
    while let Ok(Some(t)) = p.telemetry.receive() {
        let time = t.stamp_ns as f64 * 1e-9;
        let sample = l.errors.last().is_none_or(|e| time - e[0] >= 0.05 - 1e-9);
        l.pose_d = t.pose_d;
        l.error = t.error;
        l.twist = t.twist;
        l.d_hat = t.d_hat;
        l.path_time = t.path_time;
        l.margin = t.margin;
        l.paused = t.flags & telemetry::PAUSED != 0;
        // 0 is no crossing machine (its driving phase is (0, 255)); the margin may still be
        // the magnets' as they hold.
        l.crossing = if t.crossing_phase == 0 {
            "no crossing".into()
        } else {
            ferroclimb_core::trace::phase_name(((t.crossing_phase & 0xFF) as u8, (t.crossing_phase >> 8) as u8))
        };
        if sample && t.flags & telemetry::STEPPED != 0 {
            push_thinned(&mut l.errors, [time, t.error[0], t.error[1], t.error[2]]);
            forward(("/telemetry", t.stamp_ns, telemetry_json(&t).to_string()));
        }
        if t.weld_phase != 0 {
            weld_telemetry(l.weld.get_or_insert_with(WeldView::default), &t, seam);
        }
        if let Some(v) = view.as_deref_mut() {
            fox(v.telemetry(&t), t.stamp_ns);
        }
    }
    while let Ok(Some(s)) = p.status.receive() {
        l.processes.insert(
            s.process.as_str().to_string(),
            ProcessView {
                mode: if s.mode == mode::SAFE_HOLD {
                    "safe hold"
                } else {
                    "running"
                }
                .into(),
                fault: s.fault.as_str().to_string(),
            },
        );
        forward(("/status", s.stamp_ns, status_json(&s).to_string()));
        if let Some(v) = view.as_deref_mut() {
            fox(v.status(&s).into_iter().collect(), s.stamp_ns);
        }
    }
}
