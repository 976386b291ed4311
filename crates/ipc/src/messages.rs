//! Message types: fixed-size, `#[repr(C)]`, SI units, sequence number and time stamp.
//!
//! Per-wheel arrays are ordered Front-Left, Front-Right, Middle-Left, Middle-Right, Rear-Left,
//! Rear-Right; per-leg arrays Front, Middle, Rear; per-joint arrays joints 1 to 5.

use iceoryx2::prelude::ZeroCopySend;

/// A short UTF-8 text in a fixed buffer (a fault cause, a process name).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("ferroclimb::Text")]
pub struct Text {
    len: u32,
    bytes: [u8; 124],
}

impl Text {
    /// The empty text.
    pub const EMPTY: Text = Text {
        len: 0,
        bytes: [0; 124],
    };

    /// `s`, cut at a character boundary to fit 124 bytes.
    pub fn new(s: &str) -> Self {
        let mut end = s.len().min(124);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; 124];
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Self { len: end as u32, bytes }
    }

    /// The text (empty if the bytes were corrupted in transit).
    pub fn as_str(&self) -> &str {
        let len = (self.len as usize).min(self.bytes.len());
        std::str::from_utf8(&self.bytes[..len]).unwrap_or("")
    }
}

/// Everything the robot measured at tick k: published by the simulator or hardware adapter.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::RobotState")]
pub struct RobotState {
    /// k, the tick this state belongs to.
    pub seq: u64,
    /// Time stamp, ns: sim time k·dt, or the monotonic clock on hardware.
    pub stamp_ns: u64,
    /// Pose measurement (x, y, θ), m and rad.
    pub pose: [f64; 3],
    /// Measured wheel speeds, rad/s.
    pub wheel_speed: [f64; 6],
    /// Measured lift-leg extensions, m.
    pub lift_leg_extension: [f64; 3],
    /// Measured magnet air gaps, m.
    pub magnet_gap: [f64; 6],
    /// Joint positions q, rad.
    pub joint_q: [f64; 5],
    /// Joint velocities q̇, rad/s.
    pub joint_dq: [f64; 5],
    /// IMU: angular rate (rad/s) then linear acceleration (m/s²), body frame.
    pub imu: [f64; 6],
    /// Magnet pulls at their gaps, N (0 from a backend that does not model forces).
    pub magnet_pull: [f64; 6],
    /// Each wheel's normal contact force over the last tick, N (a physics backend's truth; NaN
    /// from a backend that does not model it, 0 in a state no backend filled).
    pub wheel_load: [f64; 6],
    /// The share of its friction each wheel used over the last tick, |F_t| / (μ·F_n) (a
    /// physics backend's truth; NaN off the steel and from a backend that does not model it, 0
    /// in a state no backend filled).
    pub wheel_grip: [f64; 6],
    /// Forward lidar range to an obstacle, m (valid when `lidar_valid` is 1).
    pub lidar_range: f64,
    /// 1 if `imu` holds a measurement, 0 if this backend has no IMU.
    pub imu_valid: u32,
    /// 1 if the lidar sees an obstacle within its range.
    pub lidar_valid: u32,
    /// The command the backend applied in the tick before this one (that command's `seq`), or
    /// [`NONE_APPLIED`]: none came in time, or the backend held the robot in its safe state.
    /// What a log needs to replay a wall-clock run, and what shows that no command made before
    /// a fault is applied after it.
    pub applied: u64,
}

/// `RobotState::applied` when the backend applied no command.
pub const NONE_APPLIED: u64 = u64::MAX;

impl RobotState {
    /// State k with every reading zero, to be filled in.
    pub fn zeroed(seq: u64, stamp_ns: u64) -> Self {
        Self {
            seq,
            stamp_ns,
            pose: [0.0; 3],
            wheel_speed: [0.0; 6],
            lift_leg_extension: [0.0; 3],
            magnet_gap: [0.0; 6],
            joint_q: [0.0; 5],
            joint_dq: [0.0; 5],
            imu: [0.0; 6],
            magnet_pull: [0.0; 6],
            wheel_load: [0.0; 6],
            wheel_grip: [0.0; 6],
            lidar_range: 0.0,
            imu_valid: 0,
            lidar_valid: 0,
            applied: NONE_APPLIED,
        }
    }
}

/// Actuator set-points for tick k: published by the controller.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::ActuatorCommand")]
pub struct ActuatorCommand {
    /// k, the state tick these commands answer.
    pub seq: u64,
    /// Time stamp, ns.
    pub stamp_ns: u64,
    /// Wheel speed set-points, rad/s (0 for passive casters).
    pub wheel_speed: [f64; 6],
    /// Lift-leg extension targets, m.
    pub lift_leg_target: [f64; 3],
    /// Joint torques, N·m (used where the hold bit is clear).
    pub joint_torque: [f64; 5],
    /// Joint hold positions, rad (used where the hold bit is set).
    pub joint_hold_q: [f64; 5],
    /// The rate each held position moves at, rad/s: the drive's velocity feed-forward (0: it
    /// holds still).
    pub joint_hold_dq: [f64; 5],
    /// Bit i set: joint i + 1 holds `joint_hold_q[i]`.
    pub joint_hold_mask: u32,
    /// Bit i set: magnet i (FL, FR, ML, MR, RL, RR) is released; clear: engaged (the zero
    /// command engages every magnet).
    pub magnets_released: u32,
    /// 1: the welding arc is on; 0: off (the zero command, and the safe state, put it out).
    pub arc: u32,
    /// Always 0: keeps `sent` on its 8-byte boundary with no padding bytes between.
    pub reserved: u32,
    /// Commands its publisher sent before this one. `seq` skips when a controller on the wall
    /// clock skips a state; this does not, so a gap in a log is a command the log lost.
    pub sent: u64,
}

impl ActuatorCommand {
    /// Command k with every set-point zero and no joint held, to be filled in.
    pub fn zeroed(seq: u64, stamp_ns: u64) -> Self {
        Self {
            seq,
            stamp_ns,
            wheel_speed: [0.0; 6],
            lift_leg_target: [0.0; 3],
            joint_torque: [0.0; 5],
            joint_hold_q: [0.0; 5],
            joint_hold_dq: [0.0; 5],
            joint_hold_mask: 0,
            magnets_released: 0,
            arc: 0,
            reserved: 0,
            sent: 0,
        }
    }
}

/// Where the torch tip really is against the joint at tick k: published by a simulator that
/// renders a seam camera, for the record only (the weld's truth columns, as in one process). A
/// hardware deployment has no such topic, and no controller reads it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::WeldTruth")]
pub struct WeldTruth {
    /// k.
    pub seq: u64,
    /// Time stamp, ns.
    pub stamp_ns: u64,
    /// 1 if the fields below hold the tick's truth; 0 when the torch is on no seam.
    pub valid: u64,
    /// The tip in surface coordinates and its height above the plate, m.
    pub tip: [f64; 3],
    /// The nearest real joint point's s, the tip's distance left of the joint and the joint's
    /// wander from its drawn line there, m.
    pub s_lateral_wander: [f64; 3],
    /// The torch's travel and work angles from the plate's normal, rad.
    pub angles: [f64; 2],
    /// The chassis's roll and pitch against the steel under it (rad) and its centre's height
    /// above the steel (m); NaN when the backend does not tell the chassis's pose.
    pub chassis: [f64; 3],
    /// The number of the camera frame delivered at tick k whose truth `frame` holds; 0 when
    /// none was (or the sheet crossed no joint).
    pub frame_seq: u64,
    /// Where that frame's laser sheet really crossed the joint: across the sheet and the
    /// plate's range there, m (what a perfect detector reads).
    pub frame: [f64; 2],
}

/// Mode of a process.
pub mod mode {
    /// Running normally.
    pub const RUNNING: u32 = 0;
    /// A fault is latched; the robot is in its safe state.
    pub const SAFE_HOLD: u32 = 1;
}

/// A process's mode and latched fault.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::Status")]
pub struct Status {
    /// Statuses this process sent before this one (consecutive: a gap in a log is a lost
    /// status).
    pub seq: u64,
    /// Time stamp, ns.
    pub stamp_ns: u64,
    /// [`mode::RUNNING`] or [`mode::SAFE_HOLD`].
    pub mode: u32,
    /// Padding, always 0.
    pub reserved: u32,
    /// Tick at which the fault latched (0 without a fault).
    pub fault_tick: u64,
    /// The fault's cause, empty without a fault.
    pub fault: Text,
    /// The process that reports it.
    pub process: Text,
}

/// An operator's request to leave the safe state (`ferroclimb reset`). The backend then
/// applies only commands that answer a state published after the reset.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::Reset")]
pub struct Reset {
    /// Sequence number.
    pub seq: u64,
    /// Time stamp, ns (the sender's wall clock, since the Unix epoch).
    pub stamp_ns: u64,
    /// Who asked, for the log.
    pub by: Text,
}

/// What the platform controller is doing this tick, controller → console, logger.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::Telemetry")]
pub struct Telemetry {
    /// Sequence number: the tick.
    pub seq: u64,
    /// Time stamp, ns (simulated or hardware time, as the state's).
    pub stamp_ns: u64,
    /// Reference pose (x_d, y_d, θ_d), m and rad.
    pub pose_d: [f64; 3],
    /// Tracking error (x_e, y_e, θ_e), eq. (3).
    pub error: [f64; 3],
    /// Commanded (v, ω).
    pub twist: [f64; 2],
    /// d̂, m.
    pub d_hat: f64,
    /// Time along the path, s (stands still while paused or crossing).
    pub path_time: f64,
    /// Adhesion margin of the crossing; without one, of the magnets as they hold (the
    /// controller's `AdhesionNow`, on a plane wall with a physics backend); 0 where neither.
    pub margin: f64,
    /// Crossing phase (`ferroclimb_core::trace::phase_code`; 0 without a crossing).
    pub crossing_phase: u32,
    /// Bit 0: the controller computed a step this tick; bit 1: the operator paused the path;
    /// the rest in [`telemetry`].
    pub flags: u32,
    /// The weld's phase (`ferroclimb_control::weld::WeldPhase::code`) plus one; 0 without a
    /// weld controller.
    pub weld_phase: u32,
    /// Zero (keeps the f64s below aligned without padding).
    pub reserved: u32,
    /// Where along the seam the torch should be, m (the weld's s).
    pub weld_s: f64,
    /// The controller's estimate of the torch's (lateral, standoff) errors, m (valid with
    /// [`telemetry::WELD_ESTIMATE`]).
    pub weld_error: [f64; 2],
    /// The torch tip as the controller sees it (measured pose and joints through the
    /// kinematics), in surface coordinates (x, y) and height above the plate, m (valid with
    /// [`telemetry::WELD_TORCH`]).
    pub torch: [f64; 3],
    /// The camera's newest seam point placed on the surface: (s, lateral), m (valid with
    /// [`telemetry::WELD_DETECTED`]).
    pub detected: [f64; 2],
}

/// Flags of [`Telemetry::flags`].
pub mod telemetry {
    /// The controller computed a step this tick (not faulted).
    pub const STEPPED: u32 = 1;
    /// The operator paused the path.
    pub const PAUSED: u32 = 2;
    /// d̂ is held at a bound of its interval (the projection of eq. 8 acted).
    pub const D_HAT_AT_BOUND: u32 = 4;
    /// The weld controller has the arc on.
    pub const ARC: u32 = 8;
    /// `weld_error` holds this tick's estimate.
    pub const WELD_ESTIMATE: u32 = 16;
    /// `torch` holds this tick's tip.
    pub const WELD_TORCH: u32 = 32;
    /// `detected` holds a seam point the camera found this tick.
    pub const WELD_DETECTED: u32 = 64;
}

/// An operator's command to the controller: pause or resume the path, or stop the robot.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::OperatorCommand")]
pub struct OperatorCommand {
    /// Sequence number.
    pub seq: u64,
    /// Time stamp, ns (the sender's wall clock, since the Unix epoch).
    pub stamp_ns: u64,
    /// One of [`operator`]'s actions.
    pub action: u32,
    /// Padding, always 0.
    pub reserved: u32,
    /// Who asked, for the log.
    pub by: Text,
}

/// Actions of [`OperatorCommand::action`].
pub mod operator {
    /// Stop advancing along the path: the robot stops where the reference stands.
    pub const PAUSE: u32 = 1;
    /// Advance along the path again.
    pub const RESUME: u32 = 2;
    /// Stop the robot: the safe state, latched as a fault, until a reset.
    pub const STOP: u32 = 3;
}

/// Liveness of a process.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::Heartbeat")]
pub struct Heartbeat {
    /// Heartbeats this process sent before this one (consecutive: a gap in a log is a lost
    /// heartbeat).
    pub seq: u64,
    /// Time stamp, ns: the deployment's clock (the control tick's time, t = k·dt), like every
    /// per-tick message, so one log's channels share one time base.
    pub stamp_ns: u64,
    /// How long the process has been up, ns (its own monotonic clock): liveness on the wall.
    pub uptime_ns: u64,
    /// Ticks timed so far (since the process started).
    pub timed_ticks: u64,
    /// The process's own work per tick, ns (simulator: command received → next state ready;
    /// controller: state received → command sent): median, p99, p99.9 and max so far.
    pub exec_ns: [u64; 4],
    /// Wall clock, simulator: how late each state was published after it was due, ns: median,
    /// p99, p99.9 and max so far (zeros elsewhere).
    pub late_ns: [u64; 4],
    /// Ticks whose work or lateness exceeded one period so far.
    pub deadline_misses: u64,
    /// The process's name in the deployment.
    pub process: Text,
}

/// The logger's progress: how far it has recorded the per-tick topics. In lockstep the
/// simulator does not run more than [`crate::topics::LOG_WINDOW`] ticks ahead of it, so the
/// subscribers' buffers never overflow and the log loses nothing.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ferroclimb::LogProgress")]
pub struct LogProgress {
    /// Sequence number.
    pub seq: u64,
    /// The newest state's tick recorded, plus one (0: none yet).
    pub state_next: u64,
    /// The newest command's tick recorded, plus one (0: none yet).
    pub command_next: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(100); // 200 bytes
        let t = Text::new(&long);
        assert_eq!(t.as_str().len(), 124);
        assert!(t.as_str().chars().all(|c| c == 'é'));
        assert_eq!(Text::new("pose x reading is NaN").as_str(), "pose x reading is NaN");
        assert_eq!(Text::EMPTY.as_str(), "");
    }

    #[test]
    fn messages_have_no_hidden_padding() {
        // Fixed sizes: every field is counted, so two processes agree byte for byte.
        assert_eq!(std::mem::size_of::<Text>(), 128);
        assert_eq!(
            std::mem::size_of::<RobotState>(),
            8 * (2 + 3 + 6 + 3 + 6 + 5 + 5 + 6 + 6 + 6 + 6 + 1) + 8 + 8
        );
        assert_eq!(
            std::mem::size_of::<ActuatorCommand>(),
            8 * (2 + 6 + 3 + 5 + 5 + 5) + 8 + 8 + 8
        );
        assert_eq!(std::mem::size_of::<WeldTruth>(), 8 * (2 + 1 + 3 + 3 + 2 + 3 + 1 + 2));
        assert_eq!(std::mem::size_of::<Status>(), 8 + 8 + 4 + 4 + 8 + 128 + 128);
        assert_eq!(std::mem::size_of::<Heartbeat>(), 8 * (3 + 1 + 4 + 4 + 1) + 128);
        assert_eq!(std::mem::size_of::<Reset>(), 8 + 8 + 128);
    }
}
