//! ECS systems that join a simulator (or hardware adapter) process and a controller process
//! over iceoryx2, in lockstep or on the wall clock.
//!
//! The simulator side publishes state k in Estimate (after its backend measured in Sense) and
//! waits for command k in Actuate; the controller side waits for state k in Sense and
//! publishes command k in World (the controller's world is the link). Every wait is bounded and
//! re-checks the subscriber after every pause (iceoryx2 0.10 notifications can be lost, so none
//! are relied on); a wait that runs out latches a `StaleInput` fault, which puts the robot in
//! its safe state.
//!
//! On the wall clock ([`LinkClock::WallClock`]) the backend publishes state k at t₀ + k·dt and
//! waits for a command only until the next tick is due; the watchdog (ticks, or wall time) without
//! a fresh command latch a `Watchdog` fault. The controller follows the backend's ticks (its
//! clock jumps to the newest state's). A `Reset` message clears the latch in every process; the
//! backend then applies only commands that answer a state published after the reset, so a
//! command produced while the fault stood is never resumed.
//!
//! Owns only the conversion between components and `ferroclimb_ipc` messages; every service
//! name and QoS comes from `ferroclimb_ipc::topics`. `sim` is the simulator's end, `ctrl` the
//! controller's, `wait` the bounded waits both use, `status` the status and heartbeat,
//! `camera` the seam camera's frames and the weld's truth.

mod camera;
mod ctrl;
mod log_gate;
mod replay;
mod sim;
mod status;
mod wait;

use std::time::Duration;

use bevy_ecs::{prelude::*, schedule::IntoScheduleConfigs, system::ScheduleSystem};
use ferroclimb_core::{
    ControlClock, Tick, TickSet,
    ecs::{App, Plugin},
};
use std::time::Instant;

pub use camera::{CameraBridgePlugin, CameraEnd};
use ferroclimb_ipc::{IpcError, TopicSet};
use ferroclimb_realtime::timing::Histogram;
pub use replay::{ReplayBridgePlugin, ReplayEvent, ReplayFeed};
pub use wait::{await_newest, await_seq};

/// How the two ends of a link keep time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkClock {
    /// State k, then command k, then the simulator steps: reproducible.
    Lockstep,
    /// The backend ticks every dt on the wall clock and applies the newest fresh command.
    WallClock {
        /// How long without a fresh command before the backend's safe state.
        watchdog: Watchdog,
    },
}

/// A watchdog limit on the wall clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Watchdog {
    /// Ticks in a row without a fresh command.
    Ticks(u32),
    /// Wall time since the last fresh command (or since the clock started, or the reset):
    /// unlike a tick count it does not trip while a late backend catches up on its ticks
    /// faster than the controller can answer them.
    Time(Duration),
}

/// How a process joins its link.
#[derive(Clone, Debug)]
pub struct LinkSettings {
    /// The longest wait for the peer's message of a tick (lockstep), or for the first message
    /// and for state (wall clock).
    pub timeout: Duration,
    /// Lockstep or wall clock.
    pub clock: LinkClock,
    /// The process's name in its status and heartbeats.
    pub process: String,
    /// Simulator only: write each tick's round trip (state sent → command received, ns) to
    /// this file at the end, for `ferroclimb bench-ipc`.
    pub round_trips: Option<std::path::PathBuf>,
    /// Simulator in lockstep with a logger in the deployment: publish state k only once the
    /// logger has recorded tick k − `LOG_WINDOW`, so the log loses nothing.
    pub wait_for_logger: bool,
}

/// The simulator or hardware side: publishes state, applies commands.
pub struct SimBridgePlugin {
    /// The deployment's topics.
    pub topics: TopicSet,
    /// Lockstep wait limit.
    pub settings: LinkSettings,
}

/// The controller side: applies state, publishes commands.
pub struct CtrlBridgePlugin {
    /// The deployment's topics.
    pub topics: TopicSet,
    /// Lockstep wait limit.
    pub settings: LinkSettings,
}

/// Each tick's timing in this process, ns. `exec` is the process's own work per tick
/// (simulator: command k received → state k + 1 ready; controller: state k received →
/// command k sent); `late`, on the wall clock, how late the simulator published each state
/// after it was due. A value above one period counts as a deadline miss. Recording does not
/// allocate.
#[derive(Resource, Clone, Debug)]
pub struct LinkTiming {
    /// The process's work per tick.
    pub exec: Histogram,
    /// The simulator's lateness on the wall clock.
    pub late: Histogram,
    work_from: Option<Instant>,
}

impl Default for LinkTiming {
    fn default() -> Self {
        Self {
            exec: Histogram::new(u64::MAX),
            late: Histogram::new(u64::MAX),
            work_from: None,
        }
    }
}

impl LinkTiming {
    /// The process's work for this tick starts now.
    fn start(&mut self) {
        self.work_from = Some(Instant::now());
    }

    /// The process's work for this tick is done; a value above `dt` is a miss.
    fn end(&mut self, dt: f64) {
        if let Some(t) = self.work_from.take() {
            self.exec.set_deadline((dt * 1e9) as u64);
            self.exec.record(t.elapsed().as_nanos() as u64);
        }
    }

    /// Ticks whose work or lateness exceeded a period.
    pub fn misses(&self) -> u64 {
        self.exec.summary().misses + self.late.summary().misses
    }
}

/// The link could not be opened.
#[derive(Resource, Debug)]
pub struct LinkError(pub String);

/// Installs an opened link and its systems, or records why it could not be opened (the
/// facade turns that into an error before the first tick).
fn install<L: 'static, M>(
    app: &mut App,
    link: Result<L, IpcError>,
    systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
) {
    match link {
        Ok(link) => {
            app.insert_non_send(link);
            app.init_resource::<LinkTiming>();
            app.add_systems(Tick, systems);
        }
        Err(e) => {
            app.insert_resource(LinkError(e.to_string()));
        }
    }
}

impl Plugin for SimBridgePlugin {
    fn build(&self, app: &mut App) {
        let systems = (
            sim::publish_state.in_set(TickSet::Estimate),
            sim::apply_command.in_set(TickSet::Actuate),
            sim::sim_status.in_set(TickSet::Record),
        );
        install(app, sim::sim_link(&self.topics, &self.settings), systems);
    }
}

impl Plugin for CtrlBridgePlugin {
    fn build(&self, app: &mut App) {
        let systems = (
            ctrl::apply_state.in_set(TickSet::Sense),
            ctrl::publish_command.in_set(TickSet::World),
            ctrl::ctrl_status.in_set(TickSet::Record),
        );
        install(app, ctrl::ctrl_link(&self.topics, &self.settings), systems);
    }
}

/// A message's stamp: the control clock's time, ns.
pub(crate) fn stamp_ns(clock: &ControlClock) -> u64 {
    (clock.now() * 1e9).round() as u64
}
