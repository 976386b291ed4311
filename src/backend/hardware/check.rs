//! The `Hardware` backend's checks: the clock, the controllers it can drive, and its drive set
//! against the robot.

use ferroclimb_scene::{
    Scene,
    kind::Problem,
    schema::{ArmController, ClockName, PairName, Part, Robot, hardware::*},
};

/// The cross-value checks of a `Hardware` backend: the wall clock, no arm controller (the
/// adapter drives wheels and legs), and the drive set against the robot, whose problems point
/// into the drive set's own file when it was included.
pub(super) fn hardware_backend(hw: &Hardware, scene: &Scene) -> Result<(), Problem> {
    if scene.deployment.clock == Some(ClockName::Lockstep) {
        return Err(Problem::at(
            &["deployment", "clock"],
            "deployment.clock is Lockstep but the backend is Hardware; drives do not wait for a controller, expected WallClock (or no clock)",
        ));
    }
    if scene.controllers.iter().any(|c| c.get::<ArmController>().is_some()) {
        return Err(Problem::at(
            &["controllers"],
            "the Hardware backend drives the wheels and lift legs; an arm controller needs a simulator backend",
        ));
    }
    if let Some(d) = hw.drives() {
        // The safe state goes out in a tick's write: the budget must hold a silent unit's wait
        // and the tick that follows it.
        // A drive gets at least a few ticks to answer its enable word (the first tick reads
        // before it writes).
        for (key, ms) in [
            ("safe_within_ms", d.safe_within_ms),
            ("enable_within_ms", d.enable_within_ms),
        ] {
            let ticks = f64::from(ms) * 1e-3 / scene.run.dt.get();
            if ticks < 3.0 {
                let m = format!(
                    "drives: {key} {ms} is {ticks:.1} ticks of dt = {} s; expected at least 3 ticks",
                    scene.run.dt
                );
                return Err(match &hw.drives_source {
                    Some(source) => Problem::in_file(source, &[key], m),
                    None => Problem::at(&["backend", "drives", key], format!("backend: {m}")),
                });
            }
        }
    }
    validate(hw, &scene.robot).map_err(|(keys, m)| match (keys.first(), &hw.drives_source) {
        (Some(&"drives"), Some(source)) => Problem::in_file(source, &keys[1..], m),
        _ => {
            let keys: Vec<&str> = std::iter::once("backend").chain(keys).collect();
            Problem::at(&keys, format!("backend: {m}"))
        }
    })
}

/// Checks a drive set against the robot: every wheel and leg mapped once to its own unit,
/// formats that fit, reads that fit one request. Errors are (keys, message) for the locator.
fn validate(hw: &Hardware, robot: &Robot) -> Result<(), (Vec<&'static str>, String)> {
    use std::collections::BTreeSet;
    // Keys from the backend entry: `link` and `drives`, then keys inside the drive set.
    let at = |key: &'static str| vec!["drives", key];
    let link = |key: &'static str| vec!["link", key];
    match &hw.link {
        ModbusLink::Tcp { address, .. } | ModbusLink::RtuOverTcp { address } => {
            if address.parse::<std::net::SocketAddr>().is_err() {
                return Err((
                    link("address"),
                    format!("link address `{address}`; expected an IP address and port, e.g. `127.0.0.1:5502`"),
                ));
            }
        }
        ModbusLink::Rtu {
            device,
            baud,
            stop_bits,
            ..
        } => {
            if device.trim().is_empty() || *baud == 0 || !matches!(stop_bits, 1 | 2) {
                return Err((
                    link("device"),
                    format!(
                        "link Rtu(device: `{device}`, baud: {baud}, stop_bits: {stop_bits}); expected a device path, a baud rate above 0 and 1 or 2 stop bits"
                    ),
                ));
            }
        }
    }
    let Some(d) = hw.drives() else {
        return Err((vec!["drives"], "drives were not resolved".into()));
    };
    if d.timeout_ms == 0 || d.max_missed == 0 {
        return Err((
            at("timeout_ms"),
            format!(
                "drives: timeout_ms {} and max_missed {}; expected both at least 1",
                d.timeout_ms, d.max_missed
            ),
        ));
    }
    map("wheel_drive", &d.wheel_drive)?;
    map("leg_drive", &d.leg_drive)?;
    let pose = [&d.localiser.x, &d.localiser.y, &d.localiser.theta];
    reads("localiser", &pose).map_err(|m| (at("localiser"), m))?;

    let mut units = BTreeSet::new();
    let mut unit = |u: u8, what: String, keys: Vec<&'static str>| {
        if !(1..=247).contains(&u) {
            return Err((keys, format!("drives: {what} has unit {u}; expected 1 to 247")));
        }
        if !units.insert(u) {
            return Err((
                keys,
                format!("drives: unit {u} is used twice ({what}); expected one unit per device"),
            ));
        }
        Ok(())
    };
    let side = |s: SideName| match s {
        SideName::Left => "Left",
        SideName::Right => "Right",
    };
    let mut wheels = BTreeSet::new();
    for w in &d.wheels {
        unit(w.unit, format!("the {:?} {} wheel", w.pair, side(w.side)), at("wheels"))?;
        if !wheels.insert((w.pair, w.side)) {
            return Err((
                at("wheels"),
                format!("drives: the {:?} {} wheel is mapped twice", w.pair, side(w.side)),
            ));
        }
    }
    let pairs: Vec<PairName> = robot
        .wheel_pairs
        .iter()
        .filter_map(|p| match p {
            Part::Inline(w) => Some(w.pair),
            Part::Include { .. } => None,
        })
        .collect();
    for pair in &pairs {
        for s in [SideName::Left, SideName::Right] {
            if !wheels.contains(&(*pair, s)) {
                return Err((
                    at("wheels"),
                    format!(
                        "drives: the {pair:?} {} wheel has no drive; expected one unit per wheel",
                        side(s)
                    ),
                ));
            }
        }
    }
    if let Some(w) = d.wheels.iter().find(|w| !pairs.contains(&w.pair)) {
        return Err((
            at("wheels"),
            format!(
                "drives: unit {} drives a {:?} wheel, which the robot does not have",
                w.unit, w.pair
            ),
        ));
    }
    let mut legs = BTreeSet::new();
    for l in &d.legs {
        unit(l.unit, format!("the {:?} lift leg", l.pair), at("legs"))?;
        if !legs.insert(l.pair) {
            return Err((at("legs"), format!("drives: the {:?} lift leg is mapped twice", l.pair)));
        }
    }
    let robot_legs: Vec<PairName> = robot
        .lift_legs
        .iter()
        .filter_map(|p| match p {
            Part::Inline(l) => Some(l.pair),
            Part::Include { .. } => None,
        })
        .collect();
    for pair in &robot_legs {
        if !legs.contains(pair) {
            return Err((
                at("legs"),
                format!("drives: the {pair:?} lift leg has no actuator; expected one unit per leg"),
            ));
        }
    }
    if let Some(l) = d.legs.iter().find(|l| !robot_legs.contains(&l.pair)) {
        return Err((
            at("legs"),
            format!(
                "drives: unit {} moves a {:?} lift leg, which the robot does not have",
                l.unit, l.pair
            ),
        ));
    }
    unit(
        d.localiser.unit,
        "the localiser".into(),
        vec!["drives", "localiser", "unit"],
    )?;
    if let Some(a) = &d.arc {
        unit(a.unit, "the arc".into(), vec!["drives", "arc", "unit"])?;
        if a.on == a.off {
            return Err((
                vec!["drives", "arc", "on"],
                format!(
                    "drives: the arc's on and off words are both {:#06x}; expected two different words",
                    a.on
                ),
            ));
        }
        if let Some(f) = &a.fault {
            if f.bit > 15 {
                return Err((
                    vec!["drives", "arc", "fault"],
                    format!("drives: the arc's fault bit {}; expected 0 to 15", f.bit),
                ));
            }
            if f.table == Table::Holding && f.address == a.address {
                return Err((
                    vec!["drives", "arc", "fault"],
                    format!(
                        "drives: the arc's fault is read from holding register {:#06x}, which its word is written to; expected another register",
                        f.address
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// A drive map: a writable target, status bits within the word, no write over a read.
fn map(name: &'static str, m: &DriveMap) -> Result<(), (Vec<&'static str>, String)> {
    let at = || vec!["drives", name];
    if m.target.table == Table::Input {
        return Err((
            at(),
            format!("{name}.target is an Input register; expected a Holding register (it is written)"),
        ));
    }
    if let Some(s) = &m.status {
        let bits = [Some(s.fault_bit), s.enabled_bit];
        if bits.iter().flatten().any(|b| *b > 15) {
            return Err((at(), format!("{name}.status bits {bits:?}; expected bits 0 to 15")));
        }
    }
    if let Some(c) = &m.control {
        let t = &m.target;
        if (t.address..t.address + t.format.registers()).contains(&c.address) {
            return Err((
                at(),
                format!(
                    "{name}.control at {} overlaps the target; expected separate registers",
                    c.address
                ),
            ));
        }
    }
    let fields = m.read_fields();
    reads(name, &fields.iter().collect::<Vec<_>>()).map_err(|msg| (at(), msg))
}

/// The fields read every tick: within the 16-bit address space, each table in one request.
fn reads(name: &str, fields: &[&Field]) -> Result<(), String> {
    for f in fields {
        if u32::from(f.address) + u32::from(f.format.registers()) > 0x1_0000 {
            return Err(format!("{name}: register {} {:?} runs past 65535", f.address, f.format));
        }
    }
    for table in [Table::Holding, Table::Input] {
        if let Some((lo, hi)) = span(fields.iter().copied(), table)
            && hi - lo > u32::from(MAX_READ)
        {
            return Err(format!(
                "{name}: the {table:?} registers it reads span {lo}..{hi} ({} registers); expected at most {MAX_READ}, one read",
                hi - lo
            ));
        }
    }
    Ok(())
}
