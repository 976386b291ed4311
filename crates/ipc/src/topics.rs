//! Every topic's service name and QoS, defined once.

/// A topic: its name under the deployment's prefix and its QoS.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topic {
    /// Name below the prefix, e.g. `state`.
    pub name: &'static str,
    /// Most publishers (the first creator's QoS wins, so every process uses these).
    pub max_publishers: usize,
    /// Most subscribers: controller, logger, console and tools.
    pub max_subscribers: usize,
    /// Samples a late subscriber gets on connecting.
    pub history: usize,
    /// Samples a subscriber buffers: the logger must survive a stall of a few ms while a
    /// lockstep run goes at tens of kHz, so state and command keep 4096.
    pub buffer: usize,
}

/// Robot state, sim or hardware → controller, logger.
pub const STATE: Topic = Topic {
    name: "state",
    max_publishers: 1,
    max_subscribers: 8,
    history: 1,
    buffer: 256,
};
/// Actuator commands, controller → sim or hardware, logger.
pub const COMMAND: Topic = Topic {
    name: "command",
    max_publishers: 1,
    max_subscribers: 8,
    history: 1,
    buffer: 256,
};
/// Mode and latched fault of each process.
pub const STATUS: Topic = Topic {
    name: "status",
    max_publishers: 4,
    max_subscribers: 8,
    history: 1,
    buffer: 64,
};
/// Heartbeats of each process.
pub const HEARTBEAT: Topic = Topic {
    name: "heartbeat",
    max_publishers: 4,
    max_subscribers: 8,
    history: 0,
    buffer: 64,
};

/// Fault resets, operator → every process. No history: a process started later must never
/// act on a reset that was meant for the fault before it.
pub const RESET: Topic = Topic {
    name: "reset",
    max_publishers: 4,
    max_subscribers: 8,
    history: 0,
    buffer: 16,
};

/// The platform controller's telemetry (reference, errors), controller → console, logger.
pub const TELEMETRY: Topic = Topic {
    name: "telemetry",
    max_publishers: 1,
    max_subscribers: 8,
    history: 1,
    buffer: 256,
};

/// The weld's truth (`WeldTruth`), simulator → controller's recorder, logger: simulation only.
pub const WELD_TRUTH: Topic = Topic {
    name: "weld_truth",
    max_publishers: 1,
    max_subscribers: 8,
    history: 1,
    buffer: 256,
};

/// Operator commands (pause, resume, stop), console → controller. No history, as `RESET`.
pub const OPERATOR: Topic = Topic {
    name: "operator",
    max_publishers: 4,
    max_subscribers: 8,
    history: 0,
    buffer: 16,
};

/// The logger's progress, logger → simulator (lockstep). Not itself logged.
pub const LOG_PROGRESS: Topic = Topic {
    name: "log_progress",
    max_publishers: 1,
    max_subscribers: 4,
    history: 1,
    buffer: 16,
};

/// How many ticks a lockstep simulator may run ahead of the logger's progress: half the
/// buffer of the per-tick topics it records (state, command, telemetry), so what is published
/// while the logger catches up still fits.
pub const LOG_WINDOW: u64 = (STATE.buffer / 2) as u64;

/// All topics, for the logger and introspection.
pub const ALL: [Topic; 8] = [
    STATE, COMMAND, STATUS, HEARTBEAT, RESET, TELEMETRY, OPERATOR, WELD_TRUTH,
];

/// The service names of one deployment: `ferroclimb/<prefix>/<topic>`. Tests use a unique
/// prefix so parallel runs never see each other's samples.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicSet {
    prefix: String,
}

impl TopicSet {
    /// The topics under `prefix` (e.g. the scene name).
    pub fn new(prefix: impl Into<String>) -> Self {
        Self { prefix: prefix.into() }
    }

    /// A prefix no other test or process uses: the process id, a label and a counter.
    pub fn unique(label: &str) -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        Self::new(format!(
            "test/{}/{label}/{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ))
    }

    /// The full service name of `topic`.
    pub fn service_name(&self, topic: &Topic) -> String {
        format!("ferroclimb/{}/{}", self.prefix, topic.name)
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
}

/// The deployment prefix of `service` if it is `topic` of a ferroclimb deployment.
pub fn prefix_of<'a>(service: &'a str, topic: &Topic) -> Option<&'a str> {
    service
        .strip_prefix("ferroclimb/")?
        .strip_suffix(topic.name)?
        .strip_suffix('/')
        .filter(|p| !p.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_prefixed_and_unique_sets_differ() {
        let t = TopicSet::new("paper_platform");
        assert_eq!(t.service_name(&STATE), "ferroclimb/paper_platform/state");
        let (a, b) = (TopicSet::unique("x"), TopicSet::unique("x"));
        assert_ne!(a.service_name(&STATE), b.service_name(&STATE));
        assert!(ALL.iter().all(|t| t.max_publishers >= 1 && t.max_subscribers >= 2));
        // The window leaves room in every per-tick topic the logger records.
        assert!(
            [STATE, COMMAND, TELEMETRY, WELD_TRUTH]
                .iter()
                .all(|t| LOG_WINDOW * 2 <= t.buffer as u64)
        );
        assert_eq!(prefix_of(&t.service_name(&STATUS), &STATUS), Some("paper_platform"));
        assert_eq!(prefix_of(&t.service_name(&STATE), &STATUS), None);
        assert_eq!(prefix_of("ferroclimb/status", &STATUS), None);
    }
}
