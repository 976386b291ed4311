//! The lockstep's wait for the logger: a simulator publishes state k only once the logger has
//! recorded state and command k − `LOG_WINDOW`. Lockstep runs as fast as the machine allows,
//! faster than the logger can write; without the wait the subscribers' buffers overflow and
//! the log silently loses whole stretches of ticks.

use std::time::{Duration, Instant};

use ferroclimb_ipc::{IpcError, LogProgress, TopicSet, node::subscriber, topics::LOG_PROGRESS};
use iceoryx2::{port::subscriber::Subscriber, prelude::*};

/// The simulator's view of the logger's progress.
pub(crate) struct LogGate {
    progress: Subscriber<ipc::Service, LogProgress, ()>,
    /// The newest progress seen: states and commands recorded up to (not including) these ticks.
    state_next: u64,
    command_next: u64,
    /// False once the logger stopped answering: the run goes on without it.
    waiting: bool,
}

impl LogGate {
    pub(crate) fn open(node: &Node<ipc::Service>, topics: &TopicSet) -> Result<Self, IpcError> {
        Ok(Self {
            progress: subscriber::<LogProgress>(node, topics, &LOG_PROGRESS)?,
            state_next: 0,
            command_next: 0,
            waiting: true,
        })
    }

    fn take_progress(&mut self) {
        while let Ok(Some(p)) = self.progress.receive() {
            self.state_next = self.state_next.max(p.state_next);
            self.command_next = self.command_next.max(p.command_next);
        }
    }

    fn recorded(&self, tick: u64) -> bool {
        self.state_next >= tick && self.command_next >= tick
    }

    /// Waits until the logger has recorded tick `k − window`, as long as it makes progress. A
    /// logger that makes none for `stall` is let go (a killed logger must not stop the run: its
    /// file reads up to its last chunk), with a warning that the log is incomplete.
    pub(crate) fn before_state(&mut self, k: u64, window: u64, stall: Duration) {
        if !self.waiting || k < window {
            return;
        }
        let need = k - window;
        self.take_progress();
        if self.recorded(need) {
            return;
        }
        let mut last_advance = Instant::now();
        let mut polls = 0u32;
        loop {
            let before = (self.state_next, self.command_next);
            self.take_progress();
            if self.recorded(need) {
                return;
            }
            let now = Instant::now();
            if (self.state_next, self.command_next) != before {
                last_advance = now;
            } else if now - last_advance >= stall {
                self.waiting = false;
                tracing::warn!(
                    tick = k,
                    recorded_state = self.state_next,
                    recorded_command = self.command_next,
                    "the logger made no progress for {} ms; the run goes on without waiting for it, so its log lacks what follows",
                    stall.as_millis()
                );
                return;
            }
            polls += 1;
            if polls < 200 {
                std::thread::yield_now();
            } else {
                std::thread::sleep(Duration::from_micros(50));
            }
        }
    }
}
