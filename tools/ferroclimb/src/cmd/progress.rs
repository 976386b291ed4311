//! Progress of a long command on stderr, as people expect of a CLI.

use std::{
    io::{IsTerminal, Write},
    time::{Duration, Instant},
};

/// Progress on stderr: one line rewritten on a terminal; otherwise a plain line every 10 %
/// and every 2 s.
pub(crate) struct Progress {
    label: &'static str,
    unit: &'static str,
    total: usize,
    started: Instant,
    terminal: bool,
    last: Instant,
    last_tenth: usize,
}

impl Progress {
    /// For `total` of `unit` done by the command `label`.
    pub(crate) fn new(label: &'static str, unit: &'static str, total: usize) -> Self {
        Self {
            label,
            unit,
            total,
            started: Instant::now(),
            terminal: std::io::stderr().is_terminal(),
            last: Instant::now(),
            last_tenth: 0,
        }
    }

    fn line(&self, done: usize) -> String {
        let secs = self.started.elapsed().as_secs_f64();
        let rate = done as f64 / secs.max(1e-9);
        let left = (self.total - done) as f64 / rate.max(1e-9);
        format!(
            "{}: {done}/{} {}, {rate:.1}/s, {:.0} s elapsed, {} left",
            self.label,
            self.total,
            self.unit,
            secs,
            if done == 0 { "?".into() } else { format!("{left:.0} s") }
        )
    }

    /// `done` of the total are done.
    pub(crate) fn update(&mut self, done: usize) {
        let mut err = std::io::stderr().lock();
        if self.terminal {
            if self.last.elapsed() > Duration::from_millis(100) || done == self.total {
                let width = 30;
                let filled = width * done / self.total.max(1);
                let _ = write!(
                    err,
                    "\r[{}{}] {}   ",
                    "#".repeat(filled),
                    " ".repeat(width - filled),
                    self.line(done)
                );
                self.last = Instant::now();
            }
        } else {
            // A line per 10 %, and one every few seconds between (a long sweep in a log).
            let tenth = 10 * done / self.total.max(1);
            if tenth > self.last_tenth || self.last.elapsed() > Duration::from_secs(2) {
                let _ = writeln!(err, "{}", self.line(done));
                self.last_tenth = tenth;
                self.last = Instant::now();
            }
        }
    }

    /// Ends the line on a terminal.
    pub(crate) fn finish(&self) {
        if self.terminal {
            let _ = writeln!(std::io::stderr());
        }
    }
}
