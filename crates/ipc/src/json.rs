//! The JSON form of every message, as the logger writes it to MCAP and the console forwards it
//! over the Foxglove WebSocket, with a JSON schema per topic. Defined once, beside the
//! messages, so the log and the console can never disagree on a field's name.

use serde_json::{Value, json};

use crate::{
    ActuatorCommand, Heartbeat, Reset, RobotState, Status,
    topics::{COMMAND, HEARTBEAT, RESET, STATE, STATUS},
};

/// The message as JSON, as the log writes it.
pub fn state_json(s: &RobotState) -> Value {
    json!({"seq": s.seq, "stamp_ns": s.stamp_ns, "pose": s.pose, "wheel_speed": s.wheel_speed,
           "lift_leg_extension": s.lift_leg_extension, "magnet_gap": s.magnet_gap, "joint_q": s.joint_q,
           "joint_dq": s.joint_dq, "imu": s.imu, "imu_valid": s.imu_valid, "magnet_pull": s.magnet_pull,
           "lidar_range": s.lidar_range, "lidar_valid": s.lidar_valid,
           // -1: no command applied (`NONE_APPLIED`).
           "applied": if s.applied == crate::messages::NONE_APPLIED { -1 } else { s.applied as i64 }})
}

/// The message as JSON, as the log writes it.
pub fn command_json(c: &ActuatorCommand) -> Value {
    json!({"seq": c.seq, "stamp_ns": c.stamp_ns, "wheel_speed": c.wheel_speed, "lift_leg_target": c.lift_leg_target,
           "joint_torque": c.joint_torque, "joint_hold_q": c.joint_hold_q, "joint_hold_mask": c.joint_hold_mask,
           "magnets_released": c.magnets_released, "sent": c.sent})
}

/// The message as JSON, as the log writes it.
pub fn status_json(s: &Status) -> Value {
    json!({"seq": s.seq, "stamp_ns": s.stamp_ns, "mode": s.mode, "fault_tick": s.fault_tick, "fault": s.fault.as_str(),
           "process": s.process.as_str()})
}

/// The message as JSON, as the log writes it.
pub fn heartbeat_json(h: &Heartbeat) -> Value {
    json!({"seq": h.seq, "stamp_ns": h.stamp_ns, "uptime_ns": h.uptime_ns, "timed_ticks": h.timed_ticks,
           "exec_ns": h.exec_ns, "late_ns": h.late_ns, "deadline_misses": h.deadline_misses,
           "process": h.process.as_str()})
}

/// The message as JSON, as the log writes it.
pub fn reset_json(r: &Reset) -> Value {
    json!({"seq": r.seq, "stamp_ns": r.stamp_ns, "by": r.by.as_str()})
}

/// The message as JSON, as the log writes it.
pub fn telemetry_json(t: &crate::Telemetry) -> Value {
    json!({"seq": t.seq, "stamp_ns": t.stamp_ns, "pose_d": t.pose_d, "error": t.error, "twist": t.twist,
           "d_hat": t.d_hat, "path_time": t.path_time, "margin": t.margin, "crossing_phase": t.crossing_phase,
           "flags": t.flags})
}

/// A JSON schema with these numeric-array and scalar fields.
pub fn schema(title: &str, arrays: &[&str], numbers: &[&str], strings: &[&str]) -> Vec<u8> {
    let mut props = serde_json::Map::new();
    for a in arrays {
        props.insert((*a).into(), json!({"type": "array", "items": {"type": "number"}}));
    }
    for n in numbers {
        props.insert((*n).into(), json!({"type": "number"}));
    }
    for s in strings {
        props.insert((*s).into(), json!({"type": "string"}));
    }
    json!({"title": title, "type": "object", "properties": props})
        .to_string()
        .into_bytes()
}

/// Each topic's message type, topic name and JSON schema, as the log and Foxglove see them.
pub fn schemas() -> [(&'static str, &'static str, Vec<u8>); 7] {
    [
        (
            "ferroclimb::RobotState",
            STATE.name,
            schema(
                "RobotState",
                &[
                    "pose",
                    "wheel_speed",
                    "lift_leg_extension",
                    "magnet_gap",
                    "joint_q",
                    "joint_dq",
                    "imu",
                    "magnet_pull",
                ],
                &["seq", "stamp_ns", "imu_valid", "lidar_range", "lidar_valid", "applied"],
                &[],
            ),
        ),
        (
            "ferroclimb::ActuatorCommand",
            COMMAND.name,
            schema(
                "ActuatorCommand",
                &["wheel_speed", "lift_leg_target", "joint_torque", "joint_hold_q"],
                &["seq", "stamp_ns", "joint_hold_mask", "magnets_released", "sent"],
                &[],
            ),
        ),
        (
            "ferroclimb::Status",
            STATUS.name,
            schema(
                "Status",
                &[],
                &["seq", "stamp_ns", "mode", "fault_tick"],
                &["fault", "process"],
            ),
        ),
        (
            "ferroclimb::Heartbeat",
            HEARTBEAT.name,
            schema(
                "Heartbeat",
                &["exec_ns", "late_ns"],
                &["seq", "stamp_ns", "uptime_ns", "timed_ticks", "deadline_misses"],
                &["process"],
            ),
        ),
        (
            "ferroclimb::Reset",
            RESET.name,
            schema("Reset", &[], &["seq", "stamp_ns"], &["by"]),
        ),
        (
            "ferroclimb::Telemetry",
            crate::topics::TELEMETRY.name,
            schema(
                "Telemetry",
                &["pose_d", "error", "twist"],
                &[
                    "seq",
                    "stamp_ns",
                    "d_hat",
                    "path_time",
                    "margin",
                    "crossing_phase",
                    "flags",
                ],
                &[],
            ),
        ),
        (
            "ferroclimb::OperatorCommand",
            crate::topics::OPERATOR.name,
            schema("OperatorCommand", &[], &["seq", "stamp_ns", "action"], &["by"]),
        ),
    ]
}

/// The message as JSON, as the log writes it.
pub fn operator_json(c: &crate::OperatorCommand) -> Value {
    json!({"seq": c.seq, "stamp_ns": c.stamp_ns, "action": c.action, "by": c.by.as_str()})
}
