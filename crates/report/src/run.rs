//! A finished run: the one shape that `run`, `launch` and the report writer share. A run in
//! this process makes one (`ferroclimb::Simulation::finish`), a controller process hands one to
//! its launcher through a trace file (`trace_file`), and `write_outputs` turns them into files.

use std::fmt;

use ferroclimb_control::cnn::{CnnShape, CnnWeights};
use ferroclimb_core::{ArmSample, CrossingSample, Fault, PlatformSample, WeldSample};

/// What a run controlled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunKind {
    /// The platform: `platform` holds the trace.
    Platform,
    /// The arm: `arm` holds the trace.
    Arm,
    /// A weld: `platform`, `arm` and `weld` hold the traces.
    Weld,
}

/// The fault that ended a run, as recorded: when it latched and what it said. It prints as
/// the latched `Fault` does, so a run read back from another process reports the same text.
#[derive(Clone, Debug, PartialEq)]
pub struct RunFault {
    /// Tick at which it latched.
    pub tick: u64,
    /// Time at which it latched, s.
    pub t: f64,
    /// Its cause, as text.
    pub cause: String,
}

impl From<&Fault> for RunFault {
    fn from(f: &Fault) -> Self {
        Self {
            tick: f.tick,
            t: f.t,
            cause: f.cause.to_string(),
        }
    }
}

impl fmt::Display for RunFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The same words as `Fault`'s Display.
        write!(f, "fault at t = {:.3} s (tick {}): {}", self.t, self.tick, self.cause)
    }
}

/// One controller's finished run.
#[derive(Clone, Debug, PartialEq)]
pub struct FinishedRun {
    /// The run's name (the controller's, with `@<scale>` in a sweep).
    pub name: String,
    /// Platform or arm.
    pub kind: RunKind,
    /// Platform samples, one per control tick until the end or the fault (platform runs).
    pub platform: Vec<PlatformSample>,
    /// Arm samples, one per control tick until the end or the fault (arm runs).
    pub arm: Vec<ArmSample>,
    /// Crossing and physics samples, one per control tick (platform runs with a crossing or
    /// on the rapier backend), else empty.
    pub crossing: Vec<CrossingSample>,
    /// Weld samples, one per control tick (weld runs), else empty.
    pub weld: Vec<WeldSample>,
    /// The fault that stopped the run early, if any.
    pub fault: Option<RunFault>,
    /// The CNN's shape and weights at the end of the run, if the controller learns. A trace
    /// file does not carry them: a launched run's controller process saves its own.
    pub learned: Option<(CnnShape, CnnWeights)>,
}

#[cfg(test)]
mod tests {
    use ferroclimb_core::FaultCause;

    use super::*;

    #[test]
    fn a_recorded_fault_prints_as_the_latched_one() {
        let fault = Fault {
            cause: FaultCause::NonFiniteSensor {
                sensor: "pose",
                value: f64::NAN,
            },
            tick: 250,
            t: 0.25,
        };
        assert_eq!(RunFault::from(&fault).to_string(), fault.to_string());
    }
}
