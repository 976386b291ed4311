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
           "wheel_load": s.wheel_load, "wheel_grip": s.wheel_grip, "lidar_range": s.lidar_range, "lidar_valid": s.lidar_valid,
           // -1: no command applied (`NONE_APPLIED`).
           "applied": if s.applied == crate::messages::NONE_APPLIED { -1 } else { s.applied as i64 }})
}

/// The message as JSON, as the log writes it.
pub fn command_json(c: &ActuatorCommand) -> Value {
    json!({"seq": c.seq, "stamp_ns": c.stamp_ns, "wheel_speed": c.wheel_speed, "lift_leg_target": c.lift_leg_target,
           "joint_torque": c.joint_torque, "joint_hold_q": c.joint_hold_q, "joint_hold_dq": c.joint_hold_dq, "joint_hold_mask": c.joint_hold_mask,
           "magnets_released": c.magnets_released, "arc": c.arc, "sent": c.sent})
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
           "flags": t.flags,
           "weld_phase": t.weld_phase, "weld_s": t.weld_s, "weld_error": t.weld_error, "torch": t.torch,
           "detected": t.detected})
}

/// The message as JSON, as the log writes it.
pub fn weld_truth_json(t: &crate::WeldTruth) -> Value {
    json!({"seq": t.seq, "stamp_ns": t.stamp_ns, "valid": t.valid, "tip": t.tip,
           "s_lateral_wander": t.s_lateral_wander, "angles": t.angles, "chassis": t.chassis,
           "frame_seq": t.frame_seq,
           "frame": t.frame})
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
pub fn schemas() -> [(&'static str, &'static str, Vec<u8>); 8] {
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
                    "wheel_load",
                    "wheel_grip",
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
                &[
                    "wheel_speed",
                    "lift_leg_target",
                    "joint_torque",
                    "joint_hold_q",
                    "joint_hold_dq",
                ],
                &["seq", "stamp_ns", "joint_hold_mask", "magnets_released", "arc", "sent"],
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
                &["pose_d", "error", "twist", "weld_error", "torch", "detected"],
                &[
                    "seq",
                    "stamp_ns",
                    "d_hat",
                    "path_time",
                    "margin",
                    "crossing_phase",
                    "flags",
                    "weld_phase",
                    "weld_s",
                ],
                &[],
            ),
        ),
        (
            "ferroclimb::OperatorCommand",
            crate::topics::OPERATOR.name,
            schema("OperatorCommand", &[], &["seq", "stamp_ns", "action"], &["by"]),
        ),
        (
            "ferroclimb::WeldTruth",
            crate::topics::WELD_TRUTH.name,
            schema(
                "WeldTruth",
                &["tip", "s_lateral_wander", "angles", "chassis", "frame"],
                &["seq", "stamp_ns", "valid", "frame_seq"],
                &[],
            ),
        ),
    ]
}

/// The message as JSON, as the log writes it.
pub fn operator_json(c: &crate::OperatorCommand) -> Value {
    json!({"seq": c.seq, "stamp_ns": c.stamp_ns, "action": c.action, "by": c.by.as_str()})
}

/// A field of a logged message: a missing or mistyped one is named.
fn field<'a>(v: &'a Value, name: &str, what: &str) -> Result<&'a Value, String> {
    v.get(name)
        .ok_or_else(|| format!("a `{what}` message without `{name}`"))
}

fn uint(v: &Value, name: &str, what: &str) -> Result<u64, String> {
    field(v, name, what)?
        .as_u64()
        .ok_or_else(|| format!("`{what}.{name}` is not an unsigned integer"))
}

/// A logged number: JSON has no NaN nor infinity, so the log writes them as `null`; read back
/// as NaN (a non-finite reading is what the safe state reacts to, whichever it was).
fn number(v: &Value, name: &str, what: &str) -> Result<f64, String> {
    match v {
        Value::Null => Ok(f64::NAN),
        v => v.as_f64().ok_or_else(|| format!("`{what}.{name}` is not a number")),
    }
}

fn array<const N: usize>(v: &Value, name: &str, what: &str) -> Result<[f64; N], String> {
    let a = field(v, name, what)?
        .as_array()
        .filter(|a| a.len() == N)
        .ok_or_else(|| format!("`{what}.{name}` is not an array of {N} numbers (another message layout?)"))?;
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = number(x, name, what)?;
    }
    Ok(out)
}

/// The state a log holds, read back from [`state_json`] (bit for bit: the log writes the
/// shortest decimal that reads back to the same `f64`).
pub fn state_from_json(v: &Value) -> Result<RobotState, String> {
    let w = "state";
    let applied = field(v, "applied", w)?;
    Ok(RobotState {
        seq: uint(v, "seq", w)?,
        stamp_ns: uint(v, "stamp_ns", w)?,
        pose: array(v, "pose", w)?,
        wheel_speed: array(v, "wheel_speed", w)?,
        lift_leg_extension: array(v, "lift_leg_extension", w)?,
        magnet_gap: array(v, "magnet_gap", w)?,
        joint_q: array(v, "joint_q", w)?,
        joint_dq: array(v, "joint_dq", w)?,
        imu: array(v, "imu", w)?,
        imu_valid: uint(v, "imu_valid", w)? as u32,
        magnet_pull: array(v, "magnet_pull", w)?,
        // Logs from before the wheels' contacts did not measure them.
        wheel_load: match v.get("wheel_load") {
            None => [f64::NAN; 6],
            Some(_) => array(v, "wheel_load", w)?,
        },
        wheel_grip: match v.get("wheel_grip") {
            None => [f64::NAN; 6],
            Some(_) => array(v, "wheel_grip", w)?,
        },
        lidar_range: number(field(v, "lidar_range", w)?, "lidar_range", w)?,
        lidar_valid: uint(v, "lidar_valid", w)? as u32,
        applied: match applied.as_i64() {
            Some(-1) => crate::messages::NONE_APPLIED,
            _ => uint(v, "applied", w)?,
        },
    })
}

/// The command a log holds, read back from [`command_json`].
pub fn command_from_json(v: &Value) -> Result<ActuatorCommand, String> {
    let w = "command";
    Ok(ActuatorCommand {
        seq: uint(v, "seq", w)?,
        stamp_ns: uint(v, "stamp_ns", w)?,
        wheel_speed: array(v, "wheel_speed", w)?,
        lift_leg_target: array(v, "lift_leg_target", w)?,
        joint_torque: array(v, "joint_torque", w)?,
        joint_hold_q: array(v, "joint_hold_q", w)?,
        // Logs from before the drives' velocity feed-forward hold still.
        joint_hold_dq: match v.get("joint_hold_dq") {
            None => [0.0; 5],
            Some(_) => array(v, "joint_hold_dq", w)?,
        },
        joint_hold_mask: uint(v, "joint_hold_mask", w)? as u32,
        magnets_released: uint(v, "magnets_released", w)? as u32,
        arc: uint(v, "arc", w)? as u32,
        reserved: 0,
        sent: uint(v, "sent", w)?,
    })
}

/// A logged number read straight from the text: `null` is a non-finite reading (NaN).
#[derive(Clone, Copy)]
struct Logged(f64);

impl<'de> serde::Deserialize<'de> for Logged {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Logged(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

/// A logged state from before the wheels' contacts: not measured.
fn unmeasured() -> [Logged; 6] {
    [Logged(f64::NAN); 6]
}

/// A logged command from before the drives' velocity feed-forward: its held joints stand still.
fn still() -> [Logged; 5] {
    [Logged(0.0); 5]
}

fn floats<const N: usize>(a: [Logged; N]) -> [f64; N] {
    a.map(|x| x.0)
}

/// The fields of [`state_json`], typed: what the replay reads ten thousand times a second of log.
#[derive(serde::Deserialize)]
struct StateRow {
    seq: u64,
    stamp_ns: u64,
    pose: [Logged; 3],
    wheel_speed: [Logged; 6],
    lift_leg_extension: [Logged; 3],
    magnet_gap: [Logged; 6],
    joint_q: [Logged; 5],
    joint_dq: [Logged; 5],
    imu: [Logged; 6],
    imu_valid: u32,
    magnet_pull: [Logged; 6],
    #[serde(default = "unmeasured")]
    wheel_load: [Logged; 6],
    #[serde(default = "unmeasured")]
    wheel_grip: [Logged; 6],
    lidar_range: Logged,
    lidar_valid: u32,
    applied: i64,
}

/// The fields of [`command_json`], typed.
#[derive(serde::Deserialize)]
struct CommandRow {
    seq: u64,
    stamp_ns: u64,
    wheel_speed: [Logged; 6],
    lift_leg_target: [Logged; 3],
    joint_torque: [Logged; 5],
    joint_hold_q: [Logged; 5],
    #[serde(default = "still")]
    joint_hold_dq: [Logged; 5],
    joint_hold_mask: u32,
    magnets_released: u32,
    arc: u32,
    sent: u64,
}

/// [`state_from_json`] straight from a logged message's bytes: typed, without building a JSON
/// tree; a message that does not fit says what, as [`state_from_json`] does.
pub fn state_from_slice(bytes: &[u8]) -> Result<RobotState, String> {
    match serde_json::from_slice::<StateRow>(bytes) {
        Ok(r) => Ok(RobotState {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            pose: floats(r.pose),
            wheel_speed: floats(r.wheel_speed),
            lift_leg_extension: floats(r.lift_leg_extension),
            magnet_gap: floats(r.magnet_gap),
            joint_q: floats(r.joint_q),
            joint_dq: floats(r.joint_dq),
            imu: floats(r.imu),
            imu_valid: r.imu_valid,
            magnet_pull: floats(r.magnet_pull),
            wheel_load: floats(r.wheel_load),
            wheel_grip: floats(r.wheel_grip),
            lidar_range: r.lidar_range.0,
            lidar_valid: r.lidar_valid,
            applied: match r.applied {
                -1 => crate::messages::NONE_APPLIED,
                n => u64::try_from(n).map_err(|_| "`state.applied` is not an unsigned integer".to_string())?,
            },
        }),
        Err(_) => state_from_json(&serde_json::from_slice(bytes).map_err(|e| format!("not JSON: {e}"))?),
    }
}

/// [`command_from_json`] straight from a logged message's bytes.
pub fn command_from_slice(bytes: &[u8]) -> Result<ActuatorCommand, String> {
    match serde_json::from_slice::<CommandRow>(bytes) {
        Ok(r) => Ok(ActuatorCommand {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            wheel_speed: floats(r.wheel_speed),
            lift_leg_target: floats(r.lift_leg_target),
            joint_torque: floats(r.joint_torque),
            joint_hold_q: floats(r.joint_hold_q),
            joint_hold_dq: floats(r.joint_hold_dq),
            joint_hold_mask: r.joint_hold_mask,
            magnets_released: r.magnets_released,
            arc: r.arc,
            reserved: 0,
            sent: r.sent,
        }),
        Err(_) => command_from_json(&serde_json::from_slice(bytes).map_err(|e| format!("not JSON: {e}"))?),
    }
}

#[cfg(test)]
mod decode_tests {
    use super::*;

    fn bits<const N: usize>(a: [f64; N]) -> [u64; N] {
        a.map(f64::to_bits)
    }

    proptest::proptest! {
        /// What the log writes reads back bit for bit, through the text.
        #[test]
        fn a_logged_state_and_command_read_back_exactly(
            xs in proptest::collection::vec(proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO, 50),
            seq in 0u64..u64::MAX / 2,
        ) {
            let mut s = RobotState::zeroed(seq, seq.wrapping_mul(3));
            s.pose.copy_from_slice(&xs[0..3]);
            s.wheel_speed.copy_from_slice(&xs[3..9]);
            s.joint_q.copy_from_slice(&xs[9..14]);
            s.imu.copy_from_slice(&xs[14..20]);
            s.magnet_pull.copy_from_slice(&xs[20..26]);
            s.lidar_range = xs[26];
            s.wheel_grip.copy_from_slice(&xs[27..33]);
            s.wheel_load.copy_from_slice(&xs[33..39]);
            s.applied = if seq % 2 == 0 { crate::messages::NONE_APPLIED } else { seq - 1 };
            let text = serde_json::to_string(&state_json(&s)).unwrap();
            let back = state_from_json(&serde_json::from_str(&text).unwrap()).unwrap();
            proptest::prop_assert_eq!(bits(back.pose), bits(s.pose));
            proptest::prop_assert_eq!(bits(back.wheel_speed), bits(s.wheel_speed));
            proptest::prop_assert_eq!(bits(back.joint_q), bits(s.joint_q));
            proptest::prop_assert_eq!(bits(back.imu), bits(s.imu));
            proptest::prop_assert_eq!(bits(back.magnet_pull), bits(s.magnet_pull));
            proptest::prop_assert_eq!(bits(back.wheel_grip), bits(s.wheel_grip));
            proptest::prop_assert_eq!(bits(back.wheel_load), bits(s.wheel_load));
            proptest::prop_assert_eq!(back.lidar_range.to_bits(), s.lidar_range.to_bits());
            proptest::prop_assert_eq!((back.seq, back.stamp_ns, back.applied), (s.seq, s.stamp_ns, s.applied));
            // The typed reader is the tree's, bit for bit.
            let typed = state_from_slice(text.as_bytes()).unwrap();
            proptest::prop_assert_eq!(format!("{typed:?}"), format!("{back:?}"));
            let mut c = ActuatorCommand::zeroed(seq, 7);
            c.wheel_speed.copy_from_slice(&xs[30..36]);
            c.joint_torque.copy_from_slice(&xs[36..41]);
            c.joint_hold_q.copy_from_slice(&xs[41..46]);
            c.lift_leg_target.copy_from_slice(&xs[46..49]);
            c.joint_hold_dq.copy_from_slice(&xs[25..30]);
            c.joint_hold_mask = 0b10101;
            c.sent = seq;
            let text = serde_json::to_string(&command_json(&c)).unwrap();
            let back = command_from_json(&serde_json::from_str(&text).unwrap()).unwrap();
            proptest::prop_assert_eq!(back, c);
            proptest::prop_assert_eq!(command_from_slice(text.as_bytes()).unwrap(), c);
        }
    }

    #[test]
    fn another_layout_is_refused_by_name() {
        let mut v = state_json(&RobotState::zeroed(1, 2));
        v["pose"] = serde_json::json!([1.0, 2.0]);
        assert_eq!(
            state_from_json(&v).unwrap_err(),
            "`state.pose` is not an array of 3 numbers (another message layout?)"
        );
        // The typed reader names the same field.
        assert_eq!(
            state_from_slice(v.to_string().as_bytes()).unwrap_err(),
            "`state.pose` is not an array of 3 numbers (another message layout?)"
        );
        v.as_object_mut().unwrap().remove("seq");
        assert_eq!(state_from_json(&v).unwrap_err(), "a `state` message without `seq`");
        assert!(state_from_slice(b"{not json").unwrap_err().starts_with("not JSON"));
        let mut nan = state_json(&RobotState::zeroed(1, 2));
        nan["lidar_range"] = Value::Null;
        assert!(state_from_json(&nan).unwrap().lidar_range.is_nan());
        assert!(
            state_from_slice(nan.to_string().as_bytes())
                .unwrap()
                .lidar_range
                .is_nan()
        );
    }
}
