//! The deployment: which processes a launch starts, their plugins, and the clock that joins them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The processes `ferroclimb launch` starts for each run, and how they keep time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// The processes and the plugins each one runs. `Backend` and `Controller` once each, in
    /// different processes; `Logger` at most once, alone in its process.
    #[serde(default = "default_processes")]
    pub processes: Vec<ProcessSpec>,
    /// How the backend keeps time; unset, lockstep for simulators and the wall clock for
    /// hardware (see [`Scene::clock`]).
    #[serde(default)]
    pub clock: Option<ClockName>,
    /// Wall clock: how long the backend goes without a fresh command before it enters the
    /// safe state, in wall time (`Millis(20)`, the default: the safe state is written within
    /// 20 ms of the last fresh command) or in ticks (`Ticks(3)`).
    #[serde(default)]
    pub watchdog: Option<WatchdogSpec>,
    /// The watchdog in ticks, as scenes before `watchdog` wrote it (`watchdog_ticks: 50` is
    /// `watchdog: Ticks(50)`); not together with `watchdog`.
    #[serde(default)]
    pub watchdog_ticks: Option<u32>,
    /// The longest wait for a peer's message, ms: per tick in lockstep; for the first message
    /// and the controller's wait for state on the wall clock. `--timeout-ms` overrides it.
    #[serde(default = "default_link_timeout_ms")]
    pub link_timeout_ms: u64,
    /// The link to an operator station on another machine, for the process that runs
    /// [`PluginName::Zenoh`]; unset, the deployment stays on its host.
    #[serde(default)]
    pub zenoh: Option<ZenohLink>,
    /// How the logger process writes its MCAP log.
    #[serde(default)]
    pub log: LogSpec,
}

/// How the logger writes a run's MCAP log.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Log")]
pub struct LogSpec {
    /// Start a new file every this many seconds of the run's clock (`new.mcap`, then
    /// `new.1.mcap`, `new.2.mcap`, …), each a complete MCAP file with its own summary. The
    /// MCAP writer keeps each chunk's index until it writes the summary, so one file of a long
    /// run grows the logger's memory (about 200 B per 64 KiB of log); files of a bounded
    /// length bound it. Unset: one file for the whole run.
    #[serde(default)]
    pub split_every_s: Option<u32>,
}

/// The robot's side of the zenoh link to an operator station: what it forwards, how often,
/// who may connect, and how long the station may be silent before the robot holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Zenoh")]
pub struct ZenohLink {
    /// zenoh endpoints the robot listens on (default `["tcp/127.0.0.1:7447"]`: loopback only;
    /// name the robot's address on the station's network to let it in).
    #[serde(default = "default_zenoh_listen")]
    pub listen: Vec<String>,
    /// zenoh endpoints the robot connects to itself (a router, or a station that listens).
    #[serde(default)]
    pub connect: Vec<String>,
    /// How long the station's heartbeat may be missing, ms, before the robot stops and holds
    /// its safe state (armed by the first heartbeat; default 500).
    #[serde(default = "default_station_timeout_ms")]
    pub station_timeout_ms: u64,
    /// How old (by the sender's wall clock) an operator command or reset may arrive and still
    /// be applied, ms (default 1000; the two hosts' clocks must agree to well within it).
    #[serde(default = "default_freshness_ms")]
    pub freshness_ms: u64,
    /// Every how many ticks a state goes to the station (default 10: 100 Hz at 1 ms).
    #[serde(default = "default_every")]
    pub state_every: u32,
    /// Every how many ticks the controller's telemetry goes to the station (default 10).
    #[serde(default = "default_every")]
    pub telemetry_every: u32,
    /// Who may connect. Unset: anyone who reaches an endpoint, so only with loopback endpoints.
    #[serde(default)]
    pub auth: Option<LinkAuth>,
}

/// How the link authenticates stations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LinkAuth {
    /// zenoh's user and password check: `users` names a file (relative to the scene) of
    /// `user:password` lines, one per station allowed in. The file must be readable by its
    /// owner only and is never part of a scene.
    UserPassword {
        /// The file of allowed stations.
        users: String,
    },
}

fn default_zenoh_listen() -> Vec<String> {
    vec!["tcp/127.0.0.1:7447".into()]
}

fn default_station_timeout_ms() -> u64 {
    500
}

fn default_freshness_ms() -> u64 {
    1000
}

fn default_every() -> u32 {
    10
}

impl Deployment {
    /// The watchdog in effect: `watchdog`, else `watchdog_ticks`, else [`DEFAULT_WATCHDOG`].
    pub fn watchdog(&self) -> WatchdogSpec {
        self.watchdog
            .or(self.watchdog_ticks.map(WatchdogSpec::Ticks))
            .unwrap_or(DEFAULT_WATCHDOG)
    }
}

/// The default watchdog: 20 ms without a fresh command. At the robot's top speed of
/// 1800 mm/min (30 mm/s) that is 0.6 mm of travel before the drives are told to stop; at the
/// §4.1 simulation's 1.5 m/s it is 30 mm. Twenty 1 ms ticks also ride out a scheduler delay of
/// a few milliseconds on a loaded machine, which a 3-tick watchdog did not.
pub const DEFAULT_WATCHDOG: WatchdogSpec = WatchdogSpec::Millis(20);

/// A watchdog limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "Watchdog")]
pub enum WatchdogSpec {
    /// No fresh command for this many ms of wall time since the last fresh one: the backend
    /// checks once a period and trips two periods before the silence would reach it, so the
    /// safe state is written, and reported in a state, within this time. At least three
    /// periods.
    Millis(u32),
    /// No fresh command for this many ticks in a row.
    Ticks(u32),
}

impl Default for Deployment {
    fn default() -> Self {
        Self {
            processes: default_processes(),
            clock: None,
            watchdog: None,
            watchdog_ticks: None,
            link_timeout_ms: default_link_timeout_ms(),
            zenoh: None,
            log: LogSpec::default(),
        }
    }
}

/// One process of a deployment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Process")]
pub struct ProcessSpec {
    /// Its name, in the launcher's messages and the processes' status (letters, digits, `_`, `-`).
    pub name: String,
    /// What it runs.
    pub plugins: Vec<PluginName>,
    /// Extra environment variables, e.g. `{"RUST_LOG": "info"}` for one process.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Scheduling, CPU affinity and memory locking, applied by the process itself before its
    /// first tick. Unset: on the wall clock the backend and controller processes ask for
    /// [`Realtime::wall_clock_default`], best effort; otherwise nothing changes.
    #[serde(default)]
    pub realtime: Option<Realtime>,
    /// What the launcher does when the process dies: `Never` (the default) or
    /// `OnFailure(max: 3, backoff_ms: 200)`. Wall clock only, and for the controller only (a new
    /// logger would start a new file, a new backend the run's clock).
    #[serde(default)]
    pub restart: Restart,
}

/// A process's restart policy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Restart {
    /// A dead process stays dead; on the wall clock the backend's watchdog holds the robot.
    #[default]
    Never,
    /// Started again (same arguments) after `backoff_ms` when it exits with a failure or is
    /// killed, at most `max` times per run. A restarted controller joins the running backend,
    /// which stays in its safe state until an operator's reset and a fresh command.
    OnFailure {
        /// Restarts per run.
        max: u32,
        /// Wait before each restart, ms.
        backoff_ms: u64,
    },
}

/// A process's real-time settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Realtime {
    /// The scheduling policy of its threads; unset, the inherited one.
    #[serde(default)]
    pub policy: Option<SchedPolicy>,
    /// The CPUs it may run on (numbered from 0); empty, any.
    #[serde(default)]
    pub cpus: Vec<u16>,
    /// Lock its memory (`mlockall`), so a page fault never delays a tick.
    #[serde(default)]
    pub lock_memory: bool,
    /// KiB of stack to touch before the first tick.
    #[serde(default)]
    pub prefault_stack_kib: u32,
    /// What a setting the OS refuses does: `Report` runs on and says so in the run's output,
    /// `Fail` stops the process with an error naming it and the setting.
    #[serde(default)]
    pub refused: OnRefusal,
}

impl Realtime {
    /// What a wall-clock backend or controller process asks for when the scene does not say:
    /// `SCHED_FIFO` at priority 10 (low among real-time priorities, above every normal
    /// thread: on 2 cores a normal thread can wait tens of ms for a core), memory locked and
    /// 256 KiB of stack pre-faulted; refusals reported, not fatal.
    pub fn wall_clock_default() -> Self {
        Self {
            policy: Some(SchedPolicy::Fifo { priority: 10 }),
            cpus: Vec::new(),
            lock_memory: true,
            prefault_stack_kib: 256,
            refused: OnRefusal::Report,
        }
    }
}

/// A scheduling policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum SchedPolicy {
    /// The normal scheduler at a nice value (-20 to 19; below 0 needs privilege).
    Normal {
        /// The nice value.
        nice: i8,
    },
    /// `SCHED_FIFO` at a real-time priority, 1 to 99 (needs `CAP_SYS_NICE`, e.g. root).
    Fifo {
        /// The priority.
        priority: u8,
    },
    /// `SCHED_RR` at a real-time priority, 1 to 99.
    RoundRobin {
        /// The priority.
        priority: u8,
    },
}

/// What a refused real-time setting does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum OnRefusal {
    /// Run on; the launch's output lists what could not be applied.
    #[default]
    Report,
    /// Stop the process with an error naming the setting.
    Fail,
}

/// What a deployment's process can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename = "Plugin")]
pub enum PluginName {
    /// The scene's backend (simulator or hardware adapter) and the state-publishing link.
    Backend,
    /// The run's controller, the recorder and the command-publishing link.
    Controller,
    /// The MCAP logger of every topic.
    Logger,
    /// The link to an operator station over zenoh (`deployment.zenoh`), alone in its process.
    Zenoh,
}

/// How the backend keeps time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "Clock")]
pub enum ClockName {
    /// The simulator publishes state k and steps only when command k arrives: reproducible,
    /// as fast as the processes go. A missing command is a stale-input fault after the link
    /// timeout (simulated time stands still while it waits, so no tick is missed).
    #[default]
    Lockstep,
    /// The backend ticks every dt on the wall clock, as hardware does, applying the newest
    /// command; the `watchdog` without a fresh one puts it in the safe state, and it
    /// leaves that only after `ferroclimb reset` and a command produced after the reset.
    WallClock,
}

fn default_processes() -> Vec<ProcessSpec> {
    let p = |name: &str, plugin| ProcessSpec {
        name: name.into(),
        plugins: vec![plugin],
        env: BTreeMap::new(),
        realtime: None,
        restart: Restart::Never,
    };
    vec![
        p("log", PluginName::Logger),
        p("ctrl", PluginName::Controller),
        p("sim", PluginName::Backend),
    ]
}

fn default_link_timeout_ms() -> u64 {
    5000
}
