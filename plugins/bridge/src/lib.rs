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
pub use wait::{LOST_WAKE, await_newest, await_seq};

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
    /// Why the states that went out more than a period late were late.
    pub late_causes: LateCauses,
    work_from: Option<Instant>,
}

impl Default for LinkTiming {
    fn default() -> Self {
        Self {
            exec: Histogram::new(u64::MAX),
            late: Histogram::new(u64::MAX),
            late_causes: LateCauses::default(),
            work_from: None,
        }
    }
}

impl LinkTiming {
    /// The process's work for this tick starts now.
    fn start(&mut self) {
        self.work_from = Some(Instant::now());
    }

    /// The process's work for this tick is done; a value above `dt` is a miss. Returns it.
    fn end(&mut self, dt: f64) -> Option<std::time::Duration> {
        let t = self.work_from.take()?;
        let work = t.elapsed();
        self.exec.set_deadline((dt * 1e9) as u64);
        self.exec.record(work.as_nanos() as u64);
        Some(work)
    }

    /// Ticks whose work or lateness exceeded a period.
    pub fn misses(&self) -> u64 {
        self.exec.summary().misses + self.late.summary().misses
    }
}

/// Why a state went out more than a period after it was due, judged from what the thread went
/// through since the previous state went out ([`ferroclimb_realtime::usage`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LateCause {
    /// Another thread took the core meanwhile (an involuntary context switch).
    Preempted,
    /// The thread waited for pages (memory not locked, or newly mapped).
    PageFaults,
    /// The wait for the command came back after its deadline.
    CommandWait,
    /// The tick began after its deadline because an earlier one was late: the backend catches
    /// up (every tick keeps its absolute deadline).
    CatchUp,
    /// The tick's own work (the world's step and the readings) ran past the deadline.
    Work,
    /// Ready in time, neither preempted nor faulting, but woken late from the sleep to the
    /// deadline: the kernel's timer or the hypervisor (this machine's floor:
    /// `ferroclimb bench-wake`).
    WokenLate,
}

impl LateCause {
    /// The cause of a late state: `during`, what the thread went through since the previous
    /// state; `ready_after`, how long after the deadline the state was ready to go (zero if
    /// before); `wait_overshoot`, how long after its deadline the command wait returned;
    /// `work`, the tick's work; `caught_up`, whether the command wait began after its deadline.
    pub fn of(
        during: &ferroclimb_realtime::usage::ThreadUsage,
        ready_after: std::time::Duration,
        (wait_overshoot, caught_up): (std::time::Duration, bool),
        work: std::time::Duration,
    ) -> Self {
        if during.involuntary_switches > 0 {
            Self::Preempted
        } else if during.faults() > 0 {
            Self::PageFaults
        } else if ready_after.is_zero() {
            Self::WokenLate
        } else if caught_up {
            Self::CatchUp
        } else if wait_overshoot >= work {
            Self::CommandWait
        } else {
            Self::Work
        }
    }

    /// The name in logs and `metrics.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Preempted => "preempted",
            Self::PageFaults => "page_faults",
            Self::CommandWait => "command_wait",
            Self::CatchUp => "catch_up",
            Self::Work => "work",
            Self::WokenLate => "woken_late",
        }
    }
}

/// Late states counted by [`LateCause`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LateCauses {
    /// Counts in the order of [`LateCauses::ALL`].
    pub counts: [u64; 6],
}

impl LateCauses {
    /// Every cause, in the order of `counts`.
    pub const ALL: [LateCause; 6] = [
        LateCause::Preempted,
        LateCause::PageFaults,
        LateCause::CommandWait,
        LateCause::CatchUp,
        LateCause::Work,
        LateCause::WokenLate,
    ];

    /// Counts one late state.
    pub fn count(&mut self, cause: LateCause) {
        if let Some(i) = Self::ALL.iter().position(|c| *c == cause) {
            self.counts[i] += 1;
        }
    }

    /// Late states counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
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

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use ferroclimb_realtime::usage::ThreadUsage;

    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_late_state_is_put_down_to_what_the_thread_went_through() {
        let quiet = ThreadUsage::default();
        let preempted = ThreadUsage {
            involuntary_switches: 1,
            ..quiet
        };
        let faulted = ThreadUsage {
            minor_faults: 3,
            ..quiet
        };
        let zero = Duration::ZERO;
        // A preemption explains it whatever else happened; then a fault.
        assert_eq!(
            LateCause::of(&preempted, 2 * MS, (2 * MS, false), zero),
            LateCause::Preempted
        );
        assert_eq!(
            LateCause::of(&faulted, 2 * MS, (zero, false), MS),
            LateCause::PageFaults
        );
        // Ready before the deadline and still late: woken late.
        assert_eq!(
            LateCause::of(&quiet, zero, (zero, false), MS / 10),
            LateCause::WokenLate
        );
        // A wait that began after its deadline: catching up after an earlier late tick.
        assert_eq!(LateCause::of(&quiet, 2 * MS, (zero, true), MS / 10), LateCause::CatchUp);
        // Ready after it: the larger of the command wait's overshoot and the work.
        assert_eq!(
            LateCause::of(&quiet, 2 * MS, (2 * MS, false), MS / 10),
            LateCause::CommandWait
        );
        assert_eq!(LateCause::of(&quiet, 2 * MS, (MS / 10, false), 2 * MS), LateCause::Work);
    }

    #[test]
    fn late_states_are_counted_under_their_cause() {
        let mut c = LateCauses::default();
        for cause in [LateCause::WokenLate, LateCause::WokenLate, LateCause::Work] {
            c.count(cause);
        }
        assert_eq!(c.total(), 3);
        assert_eq!(c.counts, [0, 0, 0, 0, 1, 2]);
        assert_eq!(LateCauses::ALL.map(LateCause::name)[5], "woken_late");
    }
}
