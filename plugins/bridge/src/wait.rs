//! Bounded waits on a subscriber, re-checking it after every pause: iceoryx2 0.10
//! notifications can be lost, so none are relied on.

use std::time::{Duration, Instant};

use ferroclimb_core::{ControlClock, FaultCause, Safety};
use ferroclimb_ipc::Reset;
use iceoryx2::{port::subscriber::Subscriber, prelude::*};

/// A process's wake-ups on the wall clock: the one it rings after publishing, the one it sleeps
/// on while it waits for its peer.
pub(crate) struct Wakes {
    pub(crate) ring: iceoryx2::port::notifier::Notifier<ipc::Service>,
    pub(crate) wait: iceoryx2::port::listener::Listener<ipc::Service>,
}

/// Waits until `deadline` for samples with sequence number ≥ `min` and returns the newest of
/// them, early once one ≥ `want` is in. Older samples are dropped. Between polls it sleeps on
/// `wake` (the publisher rings it after each sample), at most [`LOST_WAKE`] at a time, or
/// without one for [`POLL`]; every few polls it calls `also`.
pub fn await_newest<T: Copy + std::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    seq: impl Fn(&T) -> u64,
    (min, want): (u64, u64),
    deadline: Instant,
    wake: Option<&iceoryx2::port::listener::Listener<ipc::Service>>,
    also: impl Fn(),
) -> Result<Option<T>, String> {
    let mut newest: Option<T> = None;
    let mut polls = 0u32;
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("{e:?}"))? {
            let value = *sample;
            if seq(&value) >= min && newest.is_none_or(|n| seq(&value) > seq(&n)) {
                newest = Some(value);
            }
        }
        let now = Instant::now();
        if newest.is_some_and(|n| seq(&n) >= want) || now >= deadline {
            return Ok(newest);
        }
        polls += 1;
        if polls.is_multiple_of(64) {
            also();
        }
        // Sleep between polls, never spin: this is the wall clock's wait, in real-time
        // threads, where a busy wait gets every real-time thread of the core throttled (see
        // `ferroclimb_realtime::sleep`). With a wake-up the sleep ends when the peer publishes;
        // a lost one (iceoryx2 0.10) costs at most LOST_WAKE.
        let left = deadline - now;
        if !sleep_on(wake, LOST_WAKE.min(left)) {
            std::thread::sleep(POLL.min(left));
        }
    }
}

/// Sleeps on `wake` for `nap` at most, and takes the wake-ups it finds; false if it did not
/// sleep (no wake-up, an error), and the caller sleeps otherwise. The wait is a `ppoll` on the
/// listener's socket, not iceoryx2's `timed_wait`: that sets the socket's receive timeout,
/// which the kernel rounds up to whole scheduler ticks (4 ms at HZ = 250), so every lost or
/// absent wake-up made a wall-clock simulator's state 4–8 ms late (a 10-minute soak: 104
/// of 155 late states; `ferroclimb bench-wake` measures both waits).
fn sleep_on(wake: Option<&iceoryx2::port::listener::Listener<ipc::Service>>, nap: Duration) -> bool {
    let Some(w) = wake else { return false };
    // SAFETY: the descriptor is only polled, while the listener that owns it is borrowed.
    let fd = unsafe { w.file_descriptor().native_handle() };
    match ferroclimb_realtime::sleep::wait_readable(fd, nap) {
        Some(true) => w.try_wait(|_| {}).is_ok(),
        Some(false) => true,
        None => false,
    }
}

/// The poll interval of a wait without a wake-up.
pub const POLL: Duration = Duration::from_micros(50);
/// The longest sleep on a wake-up: what a lost one costs.
pub const LOST_WAKE: Duration = Duration::from_micros(250);

/// The message a wait returned; without one, reports why (nothing within `timeout`: stale
/// input on `topic`; a broken link) and returns `None`.
pub(crate) fn received<T>(
    got: Result<Option<T>, String>,
    topic: &'static str,
    timeout: Duration,
    safety: &Safety,
    clock: &ControlClock,
) -> Option<T> {
    match got {
        Ok(Some(m)) => Some(m),
        Ok(None) => {
            let waited_ms = timeout.as_millis() as u64;
            let cause = FaultCause::StaleInput {
                topic,
                tick: clock.tick,
                waited_ms,
            };
            safety.report(cause, clock);
            None
        }
        Err(message) => {
            safety.report(FaultCause::Link { message }, clock);
            None
        }
    }
}

/// True if an operator asked for a reset since the last call.
pub(crate) fn reset_requested(sub: &Subscriber<ipc::Service, Reset, ()>) -> bool {
    let mut any = false;
    while let Ok(Some(r)) = sub.receive() {
        tracing::warn!(by = r.by.as_str(), "reset requested");
        any = true;
    }
    any
}

/// Waits for the message with sequence number `k`, dropping older ones; bounded by `timeout`.
/// Between polls it calls `also` (the caller's publisher delivers history to late joiners).
pub fn await_seq<T: Copy + std::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    seq: impl Fn(&T) -> u64,
    k: u64,
    timeout: Duration,
    also: impl Fn(),
) -> Result<Option<T>, String> {
    let start = Instant::now();
    let mut polls = 0u32;
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("{e:?}"))? {
            let value = *sample;
            match seq(&value).cmp(&k) {
                std::cmp::Ordering::Equal => return Ok(Some(value)),
                std::cmp::Ordering::Less => {}
                std::cmp::Ordering::Greater => return Err(format!("got tick {} while waiting for {k}", seq(&value))),
            }
        }
        if start.elapsed() >= timeout {
            return Ok(None);
        }
        polls += 1;
        // Spin briefly (the peer usually answers within microseconds), then back off.
        if polls < 200 {
            std::thread::yield_now();
        } else {
            also();
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

pub(crate) use ferroclimb_realtime::sleep_until;

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_ipc::{
        RobotState, TopicSet,
        node::{listener, open_node, subscriber},
        topics::STATE,
    };

    #[test]
    fn a_wait_that_ends_within_microseconds_returns_with_no_peer_to_wake_it() {
        // In a thread, so a wait that never returns fails the test instead of hanging it.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let topics = TopicSet::unique("short-wait");
            let node = open_node("ferroclimb-test").unwrap();
            let sub = subscriber::<RobotState>(&node, &topics, &STATE).unwrap();
            let wake = listener(&node, &topics, &STATE).unwrap();
            // What once blocked for ever: a nap under 1 µs, which iceoryx2's timed wait turned
            // into a socket timeout of 0, "no timeout".
            assert!(sleep_on(Some(&wake), Duration::from_nanos(500)));
            for us in [0u64, 1, 5, 19, 21, 300, 2000] {
                let deadline = Instant::now() + Duration::from_micros(us);
                let got = await_newest(&sub, |s: &RobotState| s.seq, (0, 0), deadline, Some(&wake), || {});
                assert_eq!(got, Ok(None));
                assert!(Instant::now() >= deadline);
            }
            tx.send(()).unwrap();
        });
        rx.recv_timeout(Duration::from_secs(10))
            .expect("every wait returned at its deadline");
    }
}
