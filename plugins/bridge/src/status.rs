//! Each process's status (mode and latched fault, published when it changes) and heartbeat.

use std::time::Instant;

use ferroclimb_core::{ControlClock, Safety};
use ferroclimb_ipc::{
    Heartbeat, IpcError, Status, Text, TopicSet,
    messages::mode,
    node::publisher,
    topics::{HEARTBEAT, STATUS},
};
use iceoryx2::{
    port::{publisher::Publisher, update_connections::UpdateConnections},
    prelude::*,
};

use crate::{LinkTiming, stamp_ns};

/// Publishes the process's mode and latched fault (at the first tick and whenever it changes)
/// and a heartbeat every 100 ticks.
pub(crate) struct StatusPort {
    publisher: Publisher<ipc::Service, Status, ()>,
    heartbeat: Publisher<ipc::Service, Heartbeat, ()>,
    process: String,
    sent: Option<bool>,
    seq: u64,
    beats: u64,
    started: Instant,
}

/// Ticks between heartbeats.
const HEARTBEAT_TICKS: u64 = 100;

impl StatusPort {
    pub(crate) fn open(node: &Node<ipc::Service>, topics: &TopicSet, process: &str) -> Result<Self, IpcError> {
        Ok(Self {
            publisher: publisher::<Status>(node, topics, &STATUS)?,
            heartbeat: publisher::<Heartbeat>(node, topics, &HEARTBEAT)?,
            process: process.to_string(),
            sent: None,
            seq: 0,
            beats: 0,
            started: Instant::now(),
        })
    }

    pub(crate) fn update(&mut self, safety: &Safety, clock: &ControlClock, timing: &LinkTiming) {
        if clock.tick.is_multiple_of(HEARTBEAT_TICKS) {
            let quantiles = |h: &ferroclimb_realtime::timing::Histogram| {
                let s = h.summary();
                [s.p50, s.p99, s.p999, s.max]
            };
            let beat = Heartbeat {
                seq: self.beats,
                stamp_ns: stamp_ns(clock),
                // Liveness on the wall clock (monotonic since the process started).
                uptime_ns: self.started.elapsed().as_nanos() as u64,
                timed_ticks: timing.exec.summary().count,
                exec_ns: quantiles(&timing.exec),
                late_ns: quantiles(&timing.late),
                deadline_misses: timing.misses(),
                process: Text::new(&self.process),
            };
            let _ = self.heartbeat.send_copy(beat);
            self.beats += 1;
            // Status is sent on change only; this hands its last sample (the history) to
            // subscribers that joined since (`ferroclimb top`, `ferroclimb reset`).
            let _ = self.publisher.update_connections();
        }
        let faulted = safety.fault().is_some();
        if self.sent == Some(faulted) {
            return;
        }
        let (fault_tick, text) = safety
            .fault()
            .map_or((0, String::new()), |f| (f.tick, f.cause.to_string()));
        let status = Status {
            seq: self.seq,
            stamp_ns: stamp_ns(clock),
            mode: if faulted { mode::SAFE_HOLD } else { mode::RUNNING },
            reserved: 0,
            fault_tick,
            fault: Text::new(&text),
            process: Text::new(&self.process),
        };
        self.seq += 1;
        // Losing a status is not a fault: the next change is published again.
        if self.publisher.send_copy(status).is_ok() {
            self.sent = Some(faulted);
        }
    }
}
