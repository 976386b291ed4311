//! An emulated drive set: serves the scene's register map over Modbus TCP (or RTU frames
//! over TCP) with first-order wheel motors, rate-limited lift legs and the platform
//! kinematics of eq. (2) with the true centroid offset d, so the whole stack runs against
//! "hardware" on one machine.
//!
//! Drives behave as drives do: set-points are taken only while the control word enables
//! them, a drive that receives no write for `comm_timeout_ms` stops (wheels to 0, legs hold),
//! unknown registers answer IllegalDataAddress. When a session ends — every drive disabled,
//! or its client silent past the communication timeout — the robot is back at the scene's
//! start pose, as if the operator had carried it there, so the next session's first reading
//! (taken before it enables a drive) is the start. Faults can be switched on for tests
//! (`EmulatorFaults`).
//!
//! A standalone process (`ferroclimb emulate drives`), not an ECS plugin: it stands where the
//! robot's drives would, on the far side of the bus from `ferroclimb-hardware`. Its two
//! threads ask for `SCHED_FIFO` (granted to root), as a drive's firmware keeps its own
//! timing whatever the computer beside it does.

use std::{
    collections::{BTreeMap, BTreeSet},
    future::Future,
    net::SocketAddr,
    pin::Pin,
    sync::{
        Arc, Mutex, MutexGuard,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

use ferroclimb_model::{DiffDrive, Pose, noise::NoiseSource, platform::kinematics_rk4_step};
use ferroclimb_scene::schema::hardware::{DriveMap, DriveSet, Field, SideName, Table};
use tokio_modbus::{ExceptionCode, Request, Response, SlaveRequest, server::Service};

use ferroclimb_register_map::{decode, encode};

mod scene;

pub use scene::from_scene;

/// The robot the emulator moves.
#[derive(Clone, Debug)]
pub struct EmulatedRobot {
    /// Wheel radius and half track.
    pub drive: DiffDrive,
    /// The true centroid offset d, m (eq. 2).
    pub d: f64,
    /// Start pose.
    pub start: Pose,
    /// Each leg's (stroke m, speed m/s), in the order of `DriveSet::legs`.
    pub legs: Vec<(f64, f64)>,
    /// Standard deviation of the localiser's noise, m and rad.
    pub pose_noise_std: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// Physics step, s.
    pub dt: f64,
}

/// Faults the emulator can be told to show.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EmulatorFaults {
    /// Units that stop answering.
    pub silent: BTreeSet<u8>,
    /// Units that answer every request with this exception.
    pub exception: BTreeMap<u8, ExceptionCode>,
    /// Units whose status word shows a fault, with this fault code.
    pub drive_fault: BTreeMap<u8, u16>,
    /// Units that answer reads but refuse every write (ServerDeviceFailure).
    pub refuse_writes: BTreeSet<u8>,
    /// Units that answer this late (on a shared connection the late answer arrives while the
    /// client waits for the next unit's).
    pub late: BTreeMap<u8, Duration>,
    /// Units that report enabled only this long after they were enabled (a slow state
    /// machine; `Duration::MAX`: never).
    pub slow_enable: BTreeMap<u8, Duration>,
    /// Units that have disabled themselves (an emergency stop, their own watchdog): their
    /// status reads not enabled whatever their control word says.
    pub disabled: BTreeSet<u8>,
}

/// One write a drive took, as recorded after `Emulator::record_writes`.
#[derive(Clone, Debug, PartialEq)]
pub struct Write {
    /// The unit written to.
    pub unit: u8,
    /// The first register.
    pub address: u16,
    /// The words written.
    pub words: Vec<u16>,
    /// When the emulator took it.
    pub at: Instant,
    /// The client connection it came on, counted from 1 in the order they were accepted.
    pub connection: u64,
}

/// How the emulator frames Modbus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Framing {
    /// Modbus TCP (MBAP header).
    Tcp,
    /// RTU frames with CRC over a TCP stream.
    RtuOverTcp,
}

#[derive(Default)]
struct Regs {
    holding: BTreeMap<u16, u16>,
    input: BTreeMap<u16, u16>,
    last_write: Option<Instant>,
    /// Since when its control word has said enable, written to within the timeout.
    enabled_since: Option<Instant>,
}

impl Regs {
    fn table(&mut self, t: Table) -> &mut BTreeMap<u16, u16> {
        match t {
            Table::Holding => &mut self.holding,
            Table::Input => &mut self.input,
        }
    }

    fn declare(&mut self, f: &Field) {
        for a in f.address..f.address.saturating_add(f.format.registers()) {
            self.table(f.table).entry(a).or_insert(0);
        }
    }

    fn get(&mut self, f: &Field) -> Vec<u16> {
        let t = self.table(f.table);
        (f.address..f.address + f.format.registers())
            .map(|a| t.get(&a).copied().unwrap_or(0))
            .collect()
    }

    fn set(&mut self, f: &Field, words: &[u16]) {
        let t = self.table(f.table);
        for (a, w) in (f.address..).zip(words) {
            t.insert(a, *w);
        }
    }
}

struct Wheel {
    unit: u8,
    left: bool,
    invert: bool,
    speed: f64,
}

struct Leg {
    unit: u8,
    stroke: f64,
    speed: f64,
    ext: f64,
}

struct State {
    set: DriveSet,
    robot: EmulatedRobot,
    units: BTreeMap<u8, Regs>,
    wheels: Vec<Wheel>,
    legs: Vec<Leg>,
    pose: Pose,
    noise: NoiseSource,
    faults: EmulatorFaults,
    /// Some drive is enabled (a new session starts when one is enabled after none was).
    session: bool,
    /// Every write received: (unit, address, words), when recording.
    writes: Option<Vec<Write>>,
    /// The true pose behind the localiser's registers now, and behind its last answer.
    localised: Pose,
    answered: Option<Pose>,
    /// Requests left unanswered, per unit.
    unanswered: BTreeMap<u8, u64>,
}

/// The emulator's ground truth, for tests.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// The platform's pose.
    pub pose: Pose,
    /// Wheel speeds, rad/s, in the order of `DriveSet::wheels`.
    pub wheel_speeds: Vec<f64>,
    /// Leg extensions, m, in the order of `DriveSet::legs`.
    pub leg_extensions: Vec<f64>,
    /// The true pose when the localiser last answered a request (what a client saw, less the
    /// noise and the registers' resolution), if it has answered one.
    pub localised: Option<Pose>,
    /// The arc burns (its word reads `on` and the client still writes to it, within the
    /// communication timeout: the power source's own watchdog puts it out); `None` without
    /// an arc on the bus.
    pub arc: Option<bool>,
}

/// A running emulator; dropping it stops it.
pub struct Emulator {
    addr: SocketAddr,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

fn lock(s: &Mutex<State>) -> MutexGuard<'_, State> {
    // A panicked holder leaves registers that are still consistent words.
    s.lock().unwrap_or_else(|e| e.into_inner())
}

impl Emulator {
    /// Serves `set` for `robot` on `bind` (port 0 picks a free port; see `addr`).
    pub fn start(set: &DriveSet, robot: EmulatedRobot, bind: SocketAddr, framing: Framing) -> std::io::Result<Self> {
        let mut units: BTreeMap<u8, Regs> = BTreeMap::new();
        let declare_map = |regs: &mut Regs, m: &DriveMap| {
            regs.declare(&m.target);
            regs.declare(&m.actual);
            if let Some(c) = &m.control {
                regs.holding.entry(c.address).or_insert(0);
            }
            if let Some(s) = &m.status {
                regs.table(s.table).entry(s.address).or_insert(0);
            }
            if let Some(f) = &m.fault_code {
                regs.declare(f);
            }
        };
        for w in &set.wheels {
            declare_map(units.entry(w.unit).or_default(), &set.wheel_drive);
        }
        for l in &set.legs {
            declare_map(units.entry(l.unit).or_default(), &set.leg_drive);
        }
        let loc = units.entry(set.localiser.unit).or_default();
        for f in [&set.localiser.x, &set.localiser.y, &set.localiser.theta] {
            loc.declare(f);
        }
        if let Some(a) = &set.arc {
            let regs = units.entry(a.unit).or_default();
            regs.holding.insert(a.address, a.off);
            if let Some(f) = &a.fault {
                regs.table(f.table).entry(f.address).or_insert(0);
            }
        }
        let robot_start_pose = robot.start;
        let state = State {
            set: set.clone(),
            units,
            wheels: set
                .wheels
                .iter()
                .map(|w| Wheel {
                    unit: w.unit,
                    left: w.side == SideName::Left,
                    invert: w.invert,
                    speed: 0.0,
                })
                .collect(),
            legs: set
                .legs
                .iter()
                .zip(robot.legs.iter().chain(std::iter::repeat(&(0.1, 0.01))))
                .map(|(l, &(stroke, speed))| Leg {
                    unit: l.unit,
                    stroke,
                    speed,
                    ext: 0.0,
                })
                .collect(),
            pose: robot.start,
            noise: NoiseSource::new(robot.seed, 7),
            robot,
            faults: EmulatorFaults::default(),
            session: false,
            writes: None,
            localised: robot_start_pose,
            answered: None,
            unanswered: BTreeMap::new(),
        };
        let state = Arc::new(Mutex::new(state));
        lock(&state).publish();
        let std_listener = std::net::TcpListener::bind(bind)?;
        std_listener.set_nonblocking(true)?;
        let addr = std_listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let serve_state = state.clone();
        let server = std::thread::Builder::new()
            .name("emulator-modbus".into())
            .spawn(move || {
                // Drives answer in bounded time whatever else the machine runs.
                ferroclimb_realtime::try_fifo_this_thread("emulator-modbus");
                let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
                    Ok(rt) => rt,
                    Err(e) => {
                        tracing::error!("emulator: cannot start its runtime: {e}");
                        return;
                    }
                };
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(std_listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("emulator: {e}");
                            return;
                        }
                    };
                    let abort = async {
                        let _ = rx.await;
                    };
                    let connections = Arc::new(AtomicU64::new(0));
                    let new_service = move |_addr: SocketAddr| {
                        Ok(Some(Session {
                            state: serve_state.clone(),
                            connection: connections.fetch_add(1, Ordering::Relaxed) + 1,
                        }))
                    };
                    let on_error = |e: std::io::Error| tracing::debug!("emulator: connection ended: {e}");
                    let result = match framing {
                        Framing::Tcp => {
                            use tokio_modbus::server::tcp::{Server, accept_tcp_connection};
                            let on_connected = |stream, addr| {
                                let new_service = new_service.clone();
                                async move { accept_tcp_connection(stream, addr, new_service) }
                            };
                            Server::new(listener).serve_until(&on_connected, on_error, abort).await
                        }
                        Framing::RtuOverTcp => {
                            use tokio_modbus::server::rtu_over_tcp::{Server, accept_tcp_connection};
                            let on_connected = |stream, addr| {
                                let new_service = new_service.clone();
                                async move { accept_tcp_connection(stream, addr, new_service) }
                            };
                            Server::new(listener).serve_until(&on_connected, on_error, abort).await
                        }
                    };
                    if let Err(e) = result {
                        tracing::error!("emulator: server stopped: {e}");
                    }
                });
            })?;
        let physics_state = state.clone();
        let physics_stop = stop.clone();
        let physics = std::thread::Builder::new()
            .name("emulator-physics".into())
            .spawn(move || {
                ferroclimb_realtime::try_fifo_this_thread("emulator-physics");
                let dt = lock(&physics_state).robot.dt;
                let t0 = Instant::now();
                let mut k: u64 = 0;
                while !physics_stop.load(Ordering::Relaxed) {
                    let due = t0 + Duration::from_secs_f64(k as f64 * dt);
                    let now = Instant::now();
                    if now < due {
                        std::thread::sleep(due - now);
                    }
                    // Catch up after a stall, but at most 10 steps at once.
                    let behind = ((Instant::now() - t0).as_secs_f64() / dt) as u64;
                    let steps = behind.saturating_sub(k).clamp(1, 10);
                    let mut s = lock(&physics_state);
                    for _ in 0..steps {
                        s.step();
                    }
                    s.publish();
                    drop(s);
                    k = k.max(behind) + 1;
                }
            })?;
        Ok(Self {
            addr,
            state,
            stop,
            shutdown: Some(tx),
            threads: vec![server, physics],
        })
    }

    /// The address it serves on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Shows `faults` from now on.
    pub fn set_faults(&self, faults: EmulatorFaults) {
        lock(&self.state).faults = faults;
    }

    /// Every unit stops answering from now on, as on a cut bus.
    pub fn fall_silent(&self) {
        let mut s = lock(&self.state);
        s.faults.silent = s.units.keys().copied().collect();
    }

    /// The requests to `unit` left unanswered so far (it was silent, or no such unit).
    pub fn unanswered(&self, unit: u8) -> u64 {
        lock(&self.state).unanswered.get(&unit).copied().unwrap_or(0)
    }

    /// A client has some drive enabled and keeps writing to it.
    pub fn in_session(&self) -> bool {
        lock(&self.state).session
    }

    /// Starts recording every write (unit, address, words).
    pub fn record_writes(&self) {
        lock(&self.state).writes = Some(Vec::new());
    }

    /// The writes recorded so far: (unit, address, words).
    pub fn writes(&self) -> Vec<(u8, u16, Vec<u16>)> {
        self.timed_writes()
            .into_iter()
            .map(|w| (w.unit, w.address, w.words))
            .collect()
    }

    /// The writes recorded so far, with when and on which connection each came.
    pub fn timed_writes(&self) -> Vec<Write> {
        lock(&self.state).writes.clone().unwrap_or_default()
    }

    /// The ground truth.
    pub fn truth(&self) -> Truth {
        let s = lock(&self.state);
        Truth {
            pose: s.pose,
            wheel_speeds: s.wheels.iter().map(|w| w.speed).collect(),
            leg_extensions: s.legs.iter().map(|l| l.ext).collect(),
            localised: s.answered,
            arc: s.arc_burns(),
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl State {
    /// Whether the arc burns: its word is `on` and written to within the communication
    /// timeout.
    fn arc_burns(&self) -> Option<bool> {
        let a = self.set.arc.as_ref()?;
        let timeout = Duration::from_millis(u64::from(self.set.emulation.comm_timeout_ms));
        let r = self.units.get(&a.unit)?;
        Some(r.holding.get(&a.address) == Some(&a.on) && r.last_write.is_some_and(|t| t.elapsed() <= timeout))
    }

    fn enabled(&mut self, unit: u8, map: &DriveMap) -> bool {
        let timeout = Duration::from_millis(u64::from(self.set.emulation.comm_timeout_ms));
        let delay = self.faults.slow_enable.get(&unit).copied().unwrap_or_default();
        if self.faults.disabled.contains(&unit) {
            return false;
        }
        let Some(r) = self.units.get_mut(&unit) else {
            return false;
        };
        let on = map
            .control
            .as_ref()
            .is_none_or(|c| r.holding.get(&c.address) == Some(&c.enable));
        if !(on && r.last_write.is_some_and(|t| t.elapsed() <= timeout)) {
            r.enabled_since = None;
            return false;
        }
        r.enabled_since.get_or_insert_with(Instant::now).elapsed() >= delay
    }

    /// Some drive is enabled and its client still writes to it (within the communication
    /// timeout): a session is on.
    fn any_enabled(&self) -> bool {
        let timeout = Duration::from_millis(u64::from(self.set.emulation.comm_timeout_ms));
        let on = |unit: &u8, m: &DriveMap| {
            m.control.as_ref().is_some_and(|c| {
                self.units.get(unit).is_some_and(|r| {
                    r.holding.get(&c.address) == Some(&c.enable) && r.last_write.is_some_and(|t| t.elapsed() <= timeout)
                })
            })
        };
        self.wheels.iter().any(|w| on(&w.unit, &self.set.wheel_drive))
            || self.legs.iter().any(|l| on(&l.unit, &self.set.leg_drive))
    }

    /// One physics step of dt.
    fn step(&mut self) {
        let dt = self.robot.dt;
        let session = self.any_enabled();
        // The operator carries the robot back to the start when a session ends (every drive
        // disabled, or silent past its communication timeout), so the next session's first
        // reading is already the start pose — a client reads the localiser before it enables
        // a drive. A session that starts from elsewhere (the emulator's own start) is reset too.
        if session != self.session {
            self.pose = self.robot.start;
            self.wheels.iter_mut().for_each(|w| w.speed = 0.0);
            self.legs.iter_mut().for_each(|l| l.ext = 0.0);
        }
        self.session = session;
        let wheel_map = self.set.wheel_drive.clone();
        let leg_map = self.set.leg_drive.clone();
        let alpha = 1.0 - (-dt / self.set.emulation.wheel_time_constant.get()).exp();
        for i in 0..self.wheels.len() {
            let (unit, invert) = (self.wheels[i].unit, self.wheels[i].invert);
            let target = if self.enabled(unit, &wheel_map) {
                let r = self.units.entry(unit).or_default();
                decode(&wheel_map.target, &r.get(&wheel_map.target), invert)
            } else {
                0.0
            };
            let w = &mut self.wheels[i];
            w.speed += (target - w.speed) * alpha;
        }
        for i in 0..self.legs.len() {
            let unit = self.legs[i].unit;
            if self.enabled(unit, &leg_map) {
                let r = self.units.entry(unit).or_default();
                let target = decode(&leg_map.target, &r.get(&leg_map.target), false);
                let l = &mut self.legs[i];
                let step = l.speed * dt;
                l.ext += (target.clamp(0.0, l.stroke) - l.ext).clamp(-step, step);
            }
        }
        let side = |left: bool| {
            let v: Vec<f64> = self.wheels.iter().filter(|w| w.left == left).map(|w| w.speed).collect();
            if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let u = self.robot.drive.twist(side(true), side(false));
        self.pose = kinematics_rk4_step(&self.pose, u, self.robot.d, dt);
    }

    /// Writes the measured values and status words into the registers.
    fn publish(&mut self) {
        let (wheel_map, leg_map) = (self.set.wheel_drive.clone(), self.set.leg_drive.clone());
        let faults = self.faults.drive_fault.clone();
        let wheels: Vec<_> = self.wheels.iter().map(|w| (w.unit, w.speed, w.invert)).collect();
        let legs: Vec<_> = self.legs.iter().map(|l| (l.unit, l.ext, false)).collect();
        for (map, list) in [(&wheel_map, wheels), (&leg_map, legs)] {
            for (unit, value, invert) in list {
                let enabled = self.enabled(unit, map);
                let r = self.units.entry(unit).or_default();
                if let Ok(w) = encode(&map.actual, value, invert) {
                    r.set(&map.actual, w.as_slice());
                }
                if let Some(s) = &map.status {
                    let mut word = 0u16;
                    if let Some(b) = s.enabled_bit
                        && enabled
                    {
                        word |= 1 << b;
                    }
                    if faults.contains_key(&unit) {
                        word |= 1 << s.fault_bit;
                    }
                    r.table(s.table).insert(s.address, word);
                }
                if let Some(f) = &map.fault_code {
                    let code = faults.get(&unit).copied().unwrap_or(0);
                    if let Ok(w) = encode(f, f64::from(code), false) {
                        r.set(f, w.as_slice());
                    }
                }
            }
        }
        if let Some(a) = self.set.arc.clone()
            && let Some(f) = &a.fault
        {
            let word = if faults.contains_key(&a.unit) { 1u16 << f.bit } else { 0 };
            self.units
                .entry(a.unit)
                .or_default()
                .table(f.table)
                .insert(f.address, word);
        }
        let std = self.robot.pose_noise_std;
        let noisy = Pose::new(
            self.pose.x + self.noise.gaussian(std),
            self.pose.y + self.noise.gaussian(std),
            self.pose.z + self.noise.gaussian(std),
        );
        let l = self.set.localiser.clone();
        self.localised = self.pose;
        let r = self.units.entry(l.unit).or_default();
        for (f, v) in [(&l.x, noisy.x), (&l.y, noisy.y), (&l.theta, noisy.z)] {
            if let Ok(w) = encode(f, v, false) {
                r.set(f, w.as_slice());
            }
        }
    }

    fn serve(&mut self, req: SlaveRequest<'_>, connection: u64) -> Result<Option<Response>, ExceptionCode> {
        let unit = req.slave;
        if self.faults.silent.contains(&unit) || !self.units.contains_key(&unit) {
            *self.unanswered.entry(unit).or_default() += 1;
            return Ok(None);
        }
        if let Some(code) = self.faults.exception.get(&unit) {
            return Err(*code);
        }
        if unit == self.set.localiser.unit {
            self.answered = Some(self.localised);
        }
        let r = self.units.get_mut(&unit).ok_or(ExceptionCode::GatewayTargetDevice)?;
        let read = |t: &BTreeMap<u16, u16>, a: u16, n: u16| -> Result<Vec<u16>, ExceptionCode> {
            if n == 0 || n > 125 {
                return Err(ExceptionCode::IllegalDataValue);
            }
            (a..a.checked_add(n).ok_or(ExceptionCode::IllegalDataAddress)?)
                .map(|x| t.get(&x).copied().ok_or(ExceptionCode::IllegalDataAddress))
                .collect()
        };
        let refuse = self.faults.refuse_writes.contains(&unit);
        let mut write = |r: &mut Regs, a: u16, words: &[u16]| -> Result<(), ExceptionCode> {
            if refuse {
                return Err(ExceptionCode::ServerDeviceFailure);
            }
            let end = a
                .checked_add(words.len() as u16)
                .ok_or(ExceptionCode::IllegalDataAddress)?;
            if words.is_empty() || (a..end).any(|x| !r.holding.contains_key(&x)) {
                return Err(ExceptionCode::IllegalDataAddress);
            }
            for (x, w) in (a..).zip(words) {
                r.holding.insert(x, *w);
            }
            r.last_write = Some(Instant::now());
            if let Some(log) = &mut self.writes {
                log.push(Write {
                    unit,
                    address: a,
                    words: words.to_vec(),
                    at: Instant::now(),
                    connection,
                });
            }
            Ok(())
        };
        match req.request {
            Request::ReadHoldingRegisters(a, n) => Ok(Some(Response::ReadHoldingRegisters(read(&r.holding, a, n)?))),
            Request::ReadInputRegisters(a, n) => Ok(Some(Response::ReadInputRegisters(read(&r.input, a, n)?))),
            Request::WriteMultipleRegisters(a, words) => {
                write(r, a, &words)?;
                Ok(Some(Response::WriteMultipleRegisters(a, words.len() as u16)))
            }
            Request::WriteSingleRegister(a, w) => {
                write(r, a, &[w])?;
                Ok(Some(Response::WriteSingleRegister(a, w)))
            }
            _ => Err(ExceptionCode::IllegalFunction),
        }
    }
}

/// One client connection.
#[derive(Clone)]
struct Session {
    state: Arc<Mutex<State>>,
    connection: u64,
}

type Answer = Result<Option<Response>, ExceptionCode>;

impl Service for Session {
    type Request = SlaveRequest<'static>;
    type Response = Option<Response>;
    type Exception = ExceptionCode;
    type Future = Pin<Box<dyn Future<Output = Answer> + Send>>;

    fn call(&self, req: Self::Request) -> Self::Future {
        let unit = req.slave;
        let mut state = lock(&self.state);
        let late = state.faults.late.get(&unit).copied();
        let answer = state.serve(req, self.connection);
        drop(state);
        Box::pin(async move {
            if let Some(late) = late {
                tokio::time::sleep(late).await;
            }
            answer
        })
    }
}
