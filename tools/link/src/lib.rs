//! The zenoh link between a robot and an operator station on another machine.
//!
//! On the robot, a deployment's processes share memory through iceoryx2; the *robot link*
//! ([`robot::run`], the deployment's `Zenoh` process) is one more iceoryx2 participant that
//! forwards the state (downsampled), telemetry, status and heartbeats to zenoh, admits the
//! station's operator commands and resets (once, in order, fresh, of this build's message
//! layout), and holds the robot in its safe state when the station's heartbeat stops. On the
//! station, the *mirror* ([`station::run`]) republishes what the robot sends into the
//! station's own iceoryx2 services, so every local tool works on a remote robot unchanged.
//!
//! Owns the key expressions, the attachments and the command checks (`keys`), and the zenoh
//! sessions (`session`). It must not sit in the control path: nothing on the robot waits for
//! it, and a slow network drops states rather than queue them.

pub mod keys;
pub mod robot;
pub mod session;
pub mod station;

use std::collections::BTreeMap;

/// Why the link could not run.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// zenoh refused.
    #[error("zenoh: cannot {doing}: {message}")]
    Zenoh {
        /// What the link was doing.
        doing: String,
        /// zenoh's error.
        message: String,
    },
    /// A credentials or users file is missing, malformed or readable by others.
    #[error("{file}: {problem}")]
    Secret {
        /// The file.
        file: String,
        /// What is wrong with it.
        problem: String,
    },
    /// iceoryx2 on this host.
    #[error("{0}")]
    Ipc(String),
    /// The deployment's prefix cannot be a key expression.
    #[error("{0}")]
    Prefix(String),
    /// The station found no robot.
    #[error("{0}")]
    Discovery(String),
}

/// What a link did: messages forwarded and admitted by topic, what it refused and why, and how
/// often it held the robot.
#[derive(Clone, Debug, Default)]
pub struct LinkReport {
    /// Messages sent on, by topic.
    pub forwarded: BTreeMap<&'static str, u64>,
    /// Station commands applied on the robot, by topic.
    pub admitted: BTreeMap<&'static str, u64>,
    /// Messages refused.
    pub refused: u64,
    /// The first refusals' reasons (at most [`KEPT_REFUSALS`]).
    pub refusals: Vec<String>,
    /// Times the link held the robot for a silent station.
    pub holds: u64,
}

/// Refusal reasons kept in a report.
pub const KEPT_REFUSALS: usize = 20;

impl LinkReport {
    fn refuse(&mut self, why: String) {
        if self.refused == 0 || self.refusals.len() < KEPT_REFUSALS {
            tracing::warn!("refused: {why}");
        }
        self.refused += 1;
        if self.refusals.len() < KEPT_REFUSALS {
            self.refusals.push(why);
        }
    }
}
