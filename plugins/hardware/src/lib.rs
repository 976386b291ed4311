//! The hardware backend: the robot's six wheel drives, three lift-leg actuators, its
//! localiser and, when the bus carries it, the welding arc over Modbus TCP or RTU. (`ferroclimb-emulator`, a standalone process, serves the
//! same register map for tests and for running the whole stack on one machine.)
//!
//! Owns the bus and the drives' state (missed answers, enable, fault bits). It reads wheel
//! speed and lift-leg set-points after the safe-state guard and writes encoders, leg
//! extensions and the pose, like every backend; it does not touch controllers. A drive that
//! stops answering, answers wrongly or reports a fault latches `FaultCause::Drive` naming its
//! unit; the guard then commands the safe state, which this backend writes to every drive
//! that still answers (wheels 0, legs hold, the arc out). The register map is the scene's
//! (`ferroclimb_scene::schema::hardware`, encoded by `ferroclimb_register_map`): a user maps
//! their own drives in data.

pub mod bus;

use std::time::{Duration, Instant};

use ferroclimb_core::{
    ControlClock, Tick, TickSet, WheelPair,
    ecs::*,
    robot::{LiftLeg, LiftLegExtension, LiftLegTarget, PoseMeasurement, Side, Wheel, WheelSpeed, WheelSpeedCommand},
    safety::{FaultCause, Safety},
    weld::ArcCommand,
};
use ferroclimb_scene::schema::hardware::{DriveMap, DriveSet, Hardware, Localiser, SideName};

use ferroclimb_register_map::{self as map, Read, ReadBack, decode, encode};

use crate::bus::{Bus, Exchange, Reopen, UnitError};

/// Drives the robot's hardware over Modbus. The scene's `Hardware` backend entry.
#[derive(Clone, Debug)]
pub struct HardwareBackendPlugin {
    /// Link and drive set (with `drives` resolved).
    pub hardware: Hardware,
    /// Keep the tick on the wall clock here (alone in a process); off when the link to the
    /// controller paces the ticks.
    pub pace: bool,
}

/// The backend could not start: the message says why.
#[derive(Resource, Clone, Debug)]
pub struct HardwareError(pub String);

impl Plugin for HardwareBackendPlugin {
    fn build(&self, app: &mut App) {
        match Adapter::open(&self.hardware, self.pace) {
            Ok(adapter) => {
                // The arc's set-point in this world: the controller's own in one process, the
                // link's copy of the command's when the controller is another process.
                if adapter.set.arc.is_some() {
                    app.world_mut().spawn(ArcCommand::default());
                }
                app.insert_non_send(adapter).add_systems(
                    Tick,
                    (read_drives.in_set(TickSet::Sense), write_drives.in_set(TickSet::World)),
                );
            }
            Err(e) => {
                app.insert_resource(HardwareError(e));
            }
        }
    }
}

/// What a device moves.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Wheel { pair: WheelPair, side: Side, invert: bool },
    Leg { pair: WheelPair },
    Localiser,
    Arc,
}

struct Device {
    unit: u8,
    role: Role,
    name: String,
    reads: Vec<Read>,
    /// Ticks in a row that failed (a failed read or write makes the tick fail).
    missed: u32,
    /// What went wrong in this tick's read, counted with the write at the end of the tick.
    read_error: Option<String>,
    /// The connection generation the drive was last enabled on.
    enabled_on: u64,
    /// Ticks in a row its status said "not enabled" after it had reported enabled.
    not_enabled: u32,
    /// When the enable word last went out; `None` before the first.
    enable_sent: Option<Instant>,
    /// It has reported enabled since the last enable word: a clear bit from now on means it
    /// disabled itself.
    reported_enabled: bool,
    /// Last good reading, held while an answer is missing.
    value: [f64; 3],
    /// Since when it has not answered (the start of the tick of its first unanswered
    /// request); `None` while it answers.
    silent_since: Option<Instant>,
    /// It did not answer this tick's read: no write is sent to it this tick.
    silent_now: bool,
    /// When it was last asked (a silent unit of a held robot is asked every `reconnect_ms`).
    asked_at: Option<Instant>,
    /// Not asked this tick.
    skipped: bool,
}

/// The adapter: bus, devices, pacing.
pub struct Adapter {
    bus: Bus,
    set: DriveSet,
    devices: Vec<Device>,
    pace: bool,
    t0: Option<Instant>,
    /// Ticks that began later than one dt after they were due.
    pub overruns: u64,
    exchanges: Vec<Exchange>,
    /// The longest silence of a unit before the fault that stops the others: two thirds of
    /// `safe_within_ms`, the last third kept for the tick that writes the safe state.
    silence: Duration,
}

impl Adapter {
    /// Connects to the drives of `hw` (failing with the reason if the bus cannot be reached).
    pub fn open(hw: &Hardware, pace: bool) -> Result<Self, String> {
        let set = hw.drives().ok_or("the drive set was not resolved")?.clone();
        let pair = ferroclimb_scene::spawn::wheel_pair;
        let mut devices = Vec::new();
        let mut device = |unit, role, name: String, reads| {
            devices.push(Device {
                unit,
                role,
                name,
                reads,
                missed: 0,
                read_error: None,
                enabled_on: 0,
                not_enabled: 0,
                enable_sent: None,
                reported_enabled: false,
                value: [0.0; 3],
                silent_since: None,
                silent_now: false,
                asked_at: None,
                skipped: false,
            })
        };
        for w in &set.wheels {
            let (side, s) = match w.side {
                SideName::Left => (Side::Left, "Left"),
                SideName::Right => (Side::Right, "Right"),
            };
            device(
                w.unit,
                Role::Wheel {
                    pair: pair(w.pair),
                    side,
                    invert: w.invert,
                },
                format!("{:?} {s} wheel", w.pair),
                map::drive_reads(&set.wheel_drive),
            );
        }
        for l in &set.legs {
            device(
                l.unit,
                Role::Leg { pair: pair(l.pair) },
                format!("{:?} lift leg", l.pair),
                map::drive_reads(&set.leg_drive),
            );
        }
        device(
            set.localiser.unit,
            Role::Localiser,
            "localiser".into(),
            map::localiser_reads(&set.localiser),
        );
        if let Some(a) = &set.arc {
            let reads = a.fault.iter().map(|f| Read {
                table: f.table,
                start: f.address,
                count: 1,
            });
            device(a.unit, Role::Arc, "arc".into(), reads.collect());
        }
        let silence = Duration::from_micros(u64::from(set.safe_within_ms) * 2000 / 3);
        // No single wait may outlast the silence a unit is allowed.
        let timeout = Duration::from_millis(u64::from(set.timeout_ms)).min(silence);
        let bus = Bus::open(
            &hw.link,
            devices.len(),
            timeout,
            Duration::from_millis(u64::from(set.reconnect_ms)),
        )?;
        let exchanges = devices
            .iter()
            .map(|d| Exchange {
                unit: d.unit,
                ..Default::default()
            })
            .collect();
        Ok(Self {
            bus,
            set,
            devices,
            pace,
            t0: None,
            overruns: 0,
            exchanges,
            silence,
        })
    }

    fn map_of(&self, role: Role) -> Option<&DriveMap> {
        match role {
            Role::Wheel { .. } => Some(&self.set.wheel_drive),
            Role::Leg { .. } => Some(&self.set.leg_drive),
            Role::Localiser | Role::Arc => None,
        }
    }

    /// Sleeps until tick `k` is due (t0 + k·dt).
    fn pace(&mut self, clock: &ControlClock) {
        let t0 = *self.t0.get_or_insert_with(Instant::now);
        let due = t0 + Duration::from_secs_f64(clock.tick as f64 * clock.dt());
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        } else if now - due > Duration::from_secs_f64(clock.dt()) {
            self.overruns += 1;
        }
    }

    /// The waits of an exchange: a silent unit's end where its silence would pass the limit
    /// (unless the robot is `held` already: then there is nothing left to protect and it gets
    /// the whole timeout, which lets a slow unit come back), and it goes after the others.
    fn budget(&mut self, held: bool) {
        for (ex, d) in self.exchanges.iter_mut().zip(&self.devices) {
            ex.last = d.silent_since.is_some();
            ex.wait_until = d.silent_since.filter(|_| !held).map(|t| t + self.silence);
        }
    }

    /// Notes who answered in an exchange that began at `start`; a fault for a unit silent
    /// past the limit unless the robot is `held` already.
    fn silences(&mut self, results: &[Result<ReadBack, UnitError>], start: Instant, held: bool) -> Vec<FaultCause> {
        let mut faults = Vec::new();
        let limit = self.set.safe_within_ms;
        for ((d, r), ex) in self.devices.iter_mut().zip(results).zip(&self.exchanges) {
            if ex.writes.is_empty() && ex.reads.is_empty() {
                continue;
            }
            match r {
                Err(
                    UnitError::Timeout(_) | UnitError::OutOfTime | UnitError::Disconnected(_) | UnitError::Transport(_),
                ) => {
                    let since = *d.silent_since.get_or_insert(start);
                    let silent = since.elapsed();
                    if !held && silent >= self.silence {
                        faults.push(drive_fault(
                            d,
                            format!(
                                "no answer for {} ms (the others are stopped within safe_within_ms {limit})",
                                silent.as_millis()
                            ),
                        ));
                    }
                }
                // An answer, even an exception or a malformed one: the unit talks.
                _ => d.silent_since = None,
            }
        }
        faults
    }

    /// Reads every device; returns the faults found.
    fn read(&mut self, clock: &ControlClock, held: bool) -> Vec<FaultCause> {
        if self.pace {
            self.pace(clock);
        }
        // Held, a silent unit is asked only every reconnect_ms, so that its timeouts do not
        // stretch every tick (a dead bus made a held adapter's ticks 20 ms long, and a 2 s run
        // took 35 s) while the units that answer get the safe state each period.
        let now = Instant::now();
        let every = Duration::from_millis(self.set.reconnect_ms.into());
        for (ex, d) in self.exchanges.iter_mut().zip(&mut self.devices) {
            ex.writes.clear();
            d.skipped = held && d.silent_since.is_some() && d.asked_at.is_some_and(|t| now - t < every);
            if d.skipped {
                ex.reads.clear();
            } else {
                ex.reads.clone_from(&d.reads);
                d.asked_at = Some(now);
            }
        }
        self.budget(held);
        let start = Instant::now();
        let results = self.bus.exchange_on(&self.exchanges, Reopen::WhenDue);
        let mut faults = self.silences(&results, start, held);
        for (i, result) in results.into_iter().enumerate() {
            let role = self.devices[i].role;
            let map = self.map_of(role).cloned();
            let d = &mut self.devices[i];
            if d.skipped {
                d.silent_now = true;
                continue;
            }
            d.silent_now = matches!(
                &result,
                Err(UnitError::Timeout(_)
                    | UnitError::OutOfTime
                    | UnitError::Disconnected(_)
                    | UnitError::Transport(_))
            );
            match result
                .map_err(|e| e.to_string())
                .and_then(|back| reading(role, map.as_ref(), &self.set, &back))
            {
                Ok(Reading { value, status }) => {
                    d.value = value;
                    d.read_error = None;
                    if let Some(DriveReport { faulted, enabled, code }) = status {
                        if faulted {
                            let problem = match role {
                                Role::Arc => "the power source reports a fault".to_string(),
                                _ => format!("reports a fault (code {code:#06x})"),
                            };
                            faults.push(drive_fault(d, problem));
                        }
                        if let Some(problem) = enable_check(d, enabled, &self.set) {
                            faults.push(drive_fault(d, problem));
                        }
                    }
                }
                // Counted once per tick, in `write`.
                Err(problem) => d.read_error = Some(problem),
            }
        }
        faults
    }

    /// Writes every drive's target (and its enable word after a (re)connection) and the arc's
    /// word (`on` only while `arc` and not `held`); returns the faults found. A unit that did not answer this tick's read is not written to: the time
    /// goes to the units that answer. No connection is reopened here, so the enable word
    /// always goes out ahead of the first target on a new connection.
    fn write(
        &mut self,
        wheels: &[(WheelPair, Side, Option<f64>)],
        legs: &[(WheelPair, f64, f64)],
        arc: bool,
        held: bool,
    ) -> Vec<FaultCause> {
        let mut faults = Vec::new();
        // The mean command of each side's commanded wheels, without allocating.
        let side_mean = |side: Side| {
            let (sum, n) = wheels
                .iter()
                .filter(|w| w.1 == side)
                .filter_map(|w| w.2)
                .fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
            if n == 0 { 0.0 } else { sum / f64::from(n) }
        };
        for i in 0..self.devices.len() {
            let role = self.devices[i].role;
            let generation = self.bus.generation(i);
            let ex = &mut self.exchanges[i];
            ex.reads.clear();
            ex.writes.clear();
            if role == Role::Arc {
                if let Some(a) = &self.set.arc
                    && !self.devices[i].silent_now
                {
                    let word = if arc && !held { a.on } else { a.off };
                    ex.writes.push((a.address, map::Words::raw(word)));
                }
                continue;
            }
            let (map, value, safe, invert) = match role {
                Role::Wheel { pair, side, invert } => {
                    // A wheel the controller does not command turns with its side.
                    let cmd = wheels
                        .iter()
                        .find(|w| w.0 == pair && w.1 == side)
                        .and_then(|w| w.2)
                        .unwrap_or_else(|| side_mean(side));
                    (&self.set.wheel_drive, cmd, 0.0, invert)
                }
                Role::Leg { pair } => {
                    let (target, measured) = legs.iter().find(|l| l.0 == pair).map_or((0.0, 0.0), |l| (l.1, l.2));
                    (&self.set.leg_drive, target, measured, false)
                }
                Role::Localiser | Role::Arc => continue,
            };
            let d = &mut self.devices[i];
            if d.silent_now {
                continue;
            }
            if let Some(c) = &map.control
                && d.enabled_on != generation
            {
                ex.writes.push((c.address, map::Words::raw(c.enable)));
                d.enabled_on = generation;
                d.not_enabled = 0;
                d.enable_sent = Some(Instant::now());
                d.reported_enabled = false;
            }
            // A set-point beyond the drive's limit or its register is never sent, not even
            // clamped: the safe value goes instead and the fault says why.
            let limit = map.limit.get();
            let words = if value.abs() > limit {
                faults.push(drive_fault(
                    d,
                    format!("set-point {value} is beyond the drive's limit ±{limit}"),
                ));
                encode(&map.target, safe, invert)
            } else {
                encode(&map.target, value, invert).or_else(|e| {
                    faults.push(drive_fault(d, format!("set-point {e}")));
                    encode(&map.target, safe, invert)
                })
            };
            if let Ok(w) = words {
                ex.writes.push((map.target.address, w));
            }
        }
        self.budget(held);
        let start = Instant::now();
        let results = self.bus.exchange_on(&self.exchanges, Reopen::Never);
        faults.extend(self.silences(&results, start, held));
        // The end of the tick: it failed for a device if its read or its write did.
        for (d, r) in self.devices.iter_mut().zip(results) {
            match r.err().map(|e| e.to_string()).or(d.read_error.take()) {
                Some(problem) => {
                    d.missed += 1;
                    if d.missed >= self.set.max_missed {
                        faults.push(drive_fault(d, format!("{problem} ({} ticks in a row)", d.missed)));
                    }
                }
                None => d.missed = 0,
            }
        }
        faults
    }

    /// Runs one read exchange of every device, untimed and without pacing: for benchmarks.
    pub fn exchange_once(&mut self) -> usize {
        let clock = ControlClock::new(1.0);
        let pace = std::mem::replace(&mut self.pace, false);
        let faults = self.read(&clock, false);
        self.pace = pace;
        faults.len()
    }

    /// Writes one set of zero set-points to every device, the arc out: for benchmarks, and
    /// at the end of a run.
    pub fn write_zero(&mut self) -> usize {
        let wheels: Vec<_> = self
            .devices
            .iter()
            .filter_map(|d| match d.role {
                Role::Wheel { pair, side, .. } => Some((pair, side, Some(0.0))),
                _ => None,
            })
            .collect();
        let legs: Vec<_> = self
            .devices
            .iter()
            .filter_map(|d| match d.role {
                Role::Leg { pair } => Some((pair, d.value[0], d.value[0])),
                _ => None,
            })
            .collect();
        self.write(&wheels, &legs, false, true).len()
    }

    /// The number of devices (drives and the localiser).
    pub fn devices(&self) -> usize {
        self.devices.len()
    }
}

impl Drop for Adapter {
    /// At the end of a run: wheels to 0, legs hold, the arc out, then every drive disabled.
    fn drop(&mut self) {
        let _ = self.write_zero();
        for (i, d) in self.devices.iter().enumerate() {
            let ex = &mut self.exchanges[i];
            ex.reads.clear();
            ex.writes.clear();
            let map = match d.role {
                Role::Wheel { .. } => &self.set.wheel_drive,
                Role::Leg { .. } => &self.set.leg_drive,
                Role::Localiser | Role::Arc => continue,
            };
            if let Some(c) = &map.control {
                ex.writes.push((c.address, map::Words::raw(c.disable)));
            }
        }
        let _ = self.bus.exchange(&self.exchanges);
        if self.overruns > 0 {
            tracing::warn!(overruns = self.overruns, "hardware ticks started more than one dt late");
        }
    }
}

fn drive_fault(d: &Device, problem: String) -> FaultCause {
    FaultCause::Drive {
        unit: d.unit,
        device: d.name.clone(),
        problem,
    }
}

struct Reading {
    value: [f64; 3],
    /// When the map has a status word.
    status: Option<DriveReport>,
}

/// What a drive's status word and fault code say.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriveReport {
    /// Its fault bit.
    pub faulted: bool,
    /// Its enabled bit.
    pub enabled: bool,
    /// Its fault code (0 without a fault-code register).
    pub code: u16,
}

/// Decodes one device's answer and checks it against its limits.
fn reading(role: Role, map: Option<&DriveMap>, set: &DriveSet, back: &ReadBack) -> Result<Reading, String> {
    match (role, map) {
        (Role::Localiser, _) => Ok(Reading {
            value: localiser_answer(&set.localiser, back)?,
            status: None,
        }),
        (Role::Arc, _) => Ok(Reading {
            value: [0.0; 3],
            status: arc_answer(set, back)?,
        }),
        (Role::Wheel { .. } | Role::Leg { .. }, Some(map)) => {
            let invert = matches!(role, Role::Wheel { invert: true, .. });
            let (v, status) = drive_answer(map, invert, back)?;
            Ok(Reading {
                value: [v, 0.0, 0.0],
                status,
            })
        }
        (_, None) => Err("no register map".into()),
    }
}

fn missing(what: &str) -> String {
    format!("the answer lacks the {what} registers")
}

/// The localiser's answer, (x, y, θ) in m and rad, checked against its limit.
pub fn localiser_answer(l: &Localiser, back: &ReadBack) -> Result<[f64; 3], String> {
    let mut value = [0.0; 3];
    for (v, (f, name)) in value.iter_mut().zip([(&l.x, "x"), (&l.y, "y"), (&l.theta, "theta")]) {
        *v = decode(f, back.field(f).ok_or_else(|| missing(name))?, false);
    }
    let limit = l.limit.get();
    if value[0].abs() > limit || value[1].abs() > limit {
        return Err(format!("reports a pose ({}, {}) beyond ±{limit} m", value[0], value[1]));
    }
    Ok(value)
}

/// The drive's enabled bit this tick against what it was told: a problem to latch, if any.
/// A drive has `enable_within_ms` from its enable word to report enabled (a CiA 402 drive
/// steps through its state machine first, and an emulated one publishes its status on its
/// own cycle); once it has, a clear bit for `max_missed` ticks in a row means it disabled
/// itself (its own communication watchdog, an emergency stop).
fn enable_check(d: &mut Device, enabled: bool, set: &DriveSet) -> Option<String> {
    if enabled {
        d.reported_enabled = true;
        d.not_enabled = 0;
        return None;
    }
    if d.reported_enabled {
        d.not_enabled += 1;
        return (d.not_enabled >= set.max_missed)
            .then(|| format!("disabled itself: not enabled for {} ticks", d.not_enabled));
    }
    // Not enabled yet: before the first enable word (the first tick reads before it writes)
    // there is nothing to wait for.
    let waited = d.enable_sent?.elapsed();
    (waited >= Duration::from_millis(set.enable_within_ms.into())).then(|| {
        format!(
            "did not report enabled within enable_within_ms {} of its enable word",
            set.enable_within_ms
        )
    })
}

/// The arc unit's answer: its fault bit as a report (never "not enabled"), when the map reads
/// one.
fn arc_answer(set: &DriveSet, back: &ReadBack) -> Result<Option<DriveReport>, String> {
    let Some(f) = set.arc.as_ref().and_then(|a| a.fault.as_ref()) else {
        return Ok(None);
    };
    let word = *back
        .word_at(f.table, f.address, 1)
        .and_then(|w| w.first())
        .ok_or_else(|| missing("fault"))?;
    Ok(Some(DriveReport {
        faulted: word & (1u16 << f.bit) != 0,
        enabled: true,
        code: 0,
    }))
}

/// A drive's answer: its actual value in SI units (checked against the map's limit) and, when
/// the map has a status word, (faulted, enabled, fault code).
pub fn drive_answer(map: &DriveMap, invert: bool, back: &ReadBack) -> Result<(f64, Option<DriveReport>), String> {
    let v = decode(
        &map.actual,
        back.field(&map.actual).ok_or_else(|| missing("actual"))?,
        invert,
    );
    let limit = map.limit.get();
    if v.abs() > limit {
        return Err(format!("reports {v}, beyond the drive's limit ±{limit}"));
    }
    let status = map::drive_status(map, back).map(|s| {
        let code = map
            .fault_code
            .as_ref()
            .and_then(|f| back.field(f).map(|w| decode(f, w, false) as u16))
            .unwrap_or(0);
        DriveReport {
            faulted: s.faulted,
            enabled: s.enabled,
            code,
        }
    });
    Ok((v, status))
}

/// Sense: pace the tick, read every device, publish encoders, leg extensions and the pose.
fn read_drives(
    mut adapter: NonSendMut<Adapter>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    mut wheels: Query<(&Wheel, &mut WheelSpeed)>,
    mut legs: Query<(&LiftLeg, &mut LiftLegExtension)>,
    mut poses: Query<&mut PoseMeasurement>,
) {
    let held = safety.fault().is_some();
    for f in adapter.read(&clock, held) {
        safety.report(f, &clock);
    }
    for d in &adapter.devices {
        match d.role {
            Role::Wheel { pair, side, .. } => {
                for (_, mut s) in wheels.iter_mut().filter(|(w, _)| w.pair == pair && w.side == side) {
                    s.0 = d.value[0];
                }
            }
            Role::Leg { pair } => {
                for (_, mut e) in legs.iter_mut().filter(|(l, _)| l.pair == pair) {
                    e.0 = d.value[0];
                }
            }
            Role::Localiser => {
                for mut p in &mut poses {
                    p.0 = ferroclimb_model::Pose::new(d.value[0], d.value[1], d.value[2]);
                }
            }
            Role::Arc => {}
        }
    }
}

/// World (after the guard): write every drive's set-point and the arc's word.
fn write_drives(
    mut adapter: NonSendMut<Adapter>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    wheels: Query<(&Wheel, Option<&WheelSpeedCommand>)>,
    legs: Query<(&LiftLeg, &LiftLegTarget, &LiftLegExtension)>,
    arcs: Query<&ArcCommand>,
) {
    let wheels: Vec<_> = wheels
        .iter()
        .map(|(w, c)| (w.pair, w.side, c.filter(|_| w.driven).map(|c| c.0)))
        .collect();
    let legs: Vec<_> = legs.iter().map(|(l, t, e)| (l.pair, t.0, e.0)).collect();
    let held = safety.fault().is_some();
    let arc = arcs.iter().any(|a| a.on);
    for f in adapter.write(&wheels, &legs, arc, held) {
        safety.report(f, &clock);
    }
}
