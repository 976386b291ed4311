//! Key expressions, attachments and the checks a command from the network must pass: pure
//! functions, tested without a network.

use ferroclimb_ipc::{
    Topic,
    wire::{self, Wire, WireError},
};

/// The zenoh key of `topic` in the deployment `prefix`: the same words as its iceoryx2
/// service, so a key names the service it mirrors.
pub fn key(prefix: &str, topic: &Topic) -> String {
    format!("ferroclimb/{prefix}/{}", topic.name)
}

/// The key of the operator station's heartbeat.
pub fn station_heartbeat_key(prefix: &str) -> String {
    format!("ferroclimb/{prefix}/station/heartbeat")
}

/// Whether `prefix` can be part of a key expression: zenoh reserves `*`, `$`, `?` and `#`,
/// and a chunk may not be empty.
pub fn check_prefix(prefix: &str) -> Result<(), String> {
    if prefix.is_empty() || prefix.split('/').any(str::is_empty) {
        return Err(format!(
            "prefix `{prefix}` has an empty part; expected words joined by `/`"
        ));
    }
    if let Some(c) = prefix.chars().find(|c| matches!(c, '*' | '$' | '?' | '#')) {
        return Err(format!(
            "prefix `{prefix}` holds `{c}`, which zenoh reserves in key expressions"
        ));
    }
    Ok(())
}

/// The attachment of a message from the robot: the type's tag.
pub fn robot_attachment<T: Wire>() -> String {
    wire::tag::<T>()
}

/// The attachment of a command from a station: the type's tag and the station's session, a
/// random number drawn when the station started (its sequence numbers count within it).
pub fn station_attachment<T: Wire>(session: u64) -> String {
    format!("{};station={session:016x}", wire::tag::<T>())
}

/// A command's attachment split into the tag and the station's session.
pub fn split_station_attachment(attachment: &str) -> Result<(&str, u64), String> {
    let (tag, session) = attachment
        .rsplit_once(";station=")
        .ok_or("carries no station session; expected `<type tag>;station=<16 hex digits>`")?;
    let session = u64::from_str_radix(session, 16)
        .map_err(|_| "carries a station session that is not 16 hex digits".to_string())?;
    Ok((tag, session))
}

/// Decodes a message whose attachment is its tag alone.
pub fn decode<T: Wire>(attachment: Option<&str>, bytes: &[u8]) -> Result<T, WireError> {
    wire::from_bytes::<T>(attachment.unwrap_or(""), bytes)
}

/// Why a command from the network is not applied.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The same or an older sequence number than one already applied from that station.
    #[error("seq {seq} from station {session:016x} after seq {newest}: a duplicate or a late command")]
    Replayed {
        /// The station's session.
        session: u64,
        /// The command's.
        seq: u64,
        /// The newest applied.
        newest: u64,
    },
    /// Issued too long ago, or stamped in the future, by the sender's clock.
    #[error("issued {age_ms} ms from now by the station's clock; the window is ±{window_ms} ms")]
    Stale {
        /// Now minus the stamp, ms (negative: in the future).
        age_ms: i64,
        /// The freshness window.
        window_ms: u64,
    },
}

/// The newest sequence number applied per station session, and the freshness window: a
/// command is applied once, in order, and only while fresh.
#[derive(Clone, Debug)]
pub struct CommandGate {
    window_ms: u64,
    newest: std::collections::BTreeMap<u64, u64>,
}

impl CommandGate {
    /// A gate with the freshness window `window_ms`.
    pub fn new(window_ms: u64) -> Self {
        Self {
            window_ms,
            newest: Default::default(),
        }
    }

    /// Admits command `seq` of station `session` stamped `stamp_ns` (Unix time) at `now_ns`.
    pub fn admit(&mut self, session: u64, seq: u64, stamp_ns: u64, now_ns: u64) -> Result<(), Refusal> {
        let age_ms = (i128::from(now_ns) - i128::from(stamp_ns)) / 1_000_000;
        if age_ms.unsigned_abs() > u128::from(self.window_ms) {
            return Err(Refusal::Stale {
                age_ms: age_ms.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64,
                window_ms: self.window_ms,
            });
        }
        if let Some(&newest) = self.newest.get(&session)
            && seq <= newest
        {
            return Err(Refusal::Replayed { session, seq, newest });
        }
        self.newest.insert(session, seq);
        Ok(())
    }
}

/// Now, Unix time in ns.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_ipc::{OperatorCommand, Reset, topics::STATE};
    use proptest::prelude::*;

    #[test]
    fn keys_mirror_service_names() {
        let t = ferroclimb_ipc::TopicSet::new("paper/new/1-ab");
        assert_eq!(key("paper/new/1-ab", &STATE), t.service_name(&STATE));
        assert_eq!(station_heartbeat_key("p"), "ferroclimb/p/station/heartbeat");
        assert!(check_prefix("paper_platform/new/12-00ff").is_ok());
        assert!(check_prefix("a/*/b").unwrap_err().contains('*'));
        assert!(check_prefix("a//b").is_err());
        assert!(check_prefix("").is_err());
    }

    #[test]
    fn a_station_attachment_round_trips_and_bad_ones_are_refused() {
        let a = station_attachment::<Reset>(0xdead_beef);
        assert_eq!(
            split_station_attachment(&a),
            Ok(("ferroclimb::Reset;v2;144", 0xdead_beef))
        );
        assert!(split_station_attachment("ferroclimb::Reset;v2;144").is_err());
        assert!(split_station_attachment("x;station=zz").is_err());
        // A command tagged as another type is refused by the wire check.
        let (tag, _) = split_station_attachment(&a).unwrap();
        let bytes = [0u8; 152];
        assert!(ferroclimb_ipc::wire::from_bytes::<OperatorCommand>(tag, &bytes).is_err());
    }

    #[test]
    fn late_duplicated_and_stale_commands_are_refused() {
        let mut g = CommandGate::new(1000);
        let now = 10_000_000_000_000;
        assert_eq!(g.admit(1, 1, now, now), Ok(()));
        assert_eq!(g.admit(1, 2, now - 500_000_000, now), Ok(()));
        assert_eq!(
            g.admit(1, 2, now, now),
            Err(Refusal::Replayed {
                session: 1,
                seq: 2,
                newest: 2
            })
        );
        assert!(matches!(g.admit(1, 1, now, now), Err(Refusal::Replayed { .. })));
        // Another station (or the same one restarted) counts on its own.
        assert_eq!(g.admit(2, 1, now, now), Ok(()));
        assert_eq!(
            g.admit(1, 9, now - 1_500_000_000, now),
            Err(Refusal::Stale {
                age_ms: 1500,
                window_ms: 1000
            })
        );
        assert!(matches!(
            g.admit(1, 9, now + 2_000_000_000, now),
            Err(Refusal::Stale { age_ms: -2000, .. })
        ));
        // A refused command does not move the gate.
        assert_eq!(g.admit(1, 3, now, now), Ok(()));
    }

    proptest! {
        /// Whatever arrives, in whatever order and repeated, a session's applied sequence
        /// numbers rise strictly and every applied command was fresh.
        #[test]
        fn applied_commands_rise_strictly_and_are_fresh(
            arrivals in prop::collection::vec((0u64..3, 0u64..20, -3000i64..3000), 0..200)
        ) {
            let now = 1_000_000_000_000_000u64;
            let mut g = CommandGate::new(1000);
            let mut applied: std::collections::BTreeMap<u64, Vec<u64>> = Default::default();
            for (session, seq, skew_ms) in arrivals {
                let stamp = (now as i64 - skew_ms * 1_000_000) as u64;
                if g.admit(session, seq, stamp, now).is_ok() {
                    prop_assert!(skew_ms.abs() <= 1000);
                    applied.entry(session).or_default().push(seq);
                }
            }
            for seqs in applied.values() {
                prop_assert!(seqs.windows(2).all(|w| w[0] < w[1]));
            }
        }
    }
}
