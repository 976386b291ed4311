//! Bounded waits on a subscriber, re-checking it after every pause: iceoryx2 0.10
//! notifications can be lost, so none are relied on.

use std::time::{Duration, Instant};

use ferroclimb_core::{ControlClock, FaultCause, Safety};
use ferroclimb_ipc::Reset;
use iceoryx2::{port::subscriber::Subscriber, prelude::*};

/// Waits until `deadline` for samples with sequence number ≥ `min` and returns the newest of
/// them, early once one ≥ `want` is in. Older samples are dropped. Between polls it calls
/// `also`.
pub fn await_newest<T: Copy + std::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    seq: impl Fn(&T) -> u64,
    (min, want): (u64, u64),
    deadline: Instant,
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
        if polls < 200 {
            std::thread::yield_now();
        } else {
            also();
            std::thread::sleep((deadline - now).min(Duration::from_micros(50)));
        }
    }
}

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

/// Sleeps until `at`: the scheduler's sleep for most of it, then yields (sleep overshoots by
/// tens of µs).
pub(crate) fn sleep_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(200) {
            std::thread::sleep(left - Duration::from_micros(150));
        } else {
            std::thread::yield_now();
        }
    }
}
