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
    /// Wall clock: ticks without a fresh command after which the backend enters the safe state.
    #[serde(default = "default_watchdog_ticks")]
    pub watchdog_ticks: u32,
    /// The longest wait for a peer's message, ms: per tick in lockstep; for the first message
    /// and the controller's wait for state on the wall clock. `--timeout-ms` overrides it.
    #[serde(default = "default_link_timeout_ms")]
    pub link_timeout_ms: u64,
}

impl Default for Deployment {
    fn default() -> Self {
        Self {
            processes: default_processes(),
            clock: None,
            watchdog_ticks: default_watchdog_ticks(),
            link_timeout_ms: default_link_timeout_ms(),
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
    /// command; `watchdog_ticks` ticks without a fresh one put it in the safe state, and it
    /// leaves that only after `ferroclimb reset` and a command produced after the reset.
    WallClock,
}

fn default_processes() -> Vec<ProcessSpec> {
    let p = |name: &str, plugin| ProcessSpec {
        name: name.into(),
        plugins: vec![plugin],
        env: BTreeMap::new(),
    };
    vec![
        p("log", PluginName::Logger),
        p("ctrl", PluginName::Controller),
        p("sim", PluginName::Backend),
    ]
}

fn default_watchdog_ticks() -> u32 {
    3
}

fn default_link_timeout_ms() -> u64 {
    5000
}
