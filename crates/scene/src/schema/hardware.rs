//! The hardware backend's part of a scene: the Modbus link and the drives' register map.
//!
//! The register map is data so a user maps their own drives without writing code: which unit
//! drives which wheel or leg, where its target, actual value, control word, status word and
//! fault code live, in which format and at which scale.

use serde::{Deserialize, Serialize};

use crate::values::Positive;

use super::{PairName, Part};

/// `backend: Hardware(link: ..., drives: ...)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hardware {
    /// How the adapter reaches the drives.
    pub link: ModbusLink,
    /// The drives and their register map, usually `Include(file: "parts/....ron")`. Always
    /// `Inline` after loading.
    pub drives: Part<DriveSet>,
    /// The file the drive set was included from, so its problems point into it.
    #[serde(skip)]
    pub drives_source: Option<crate::kind::Source>,
}

impl Hardware {
    /// The drive set (resolved by `load`).
    pub fn drives(&self) -> Option<&DriveSet> {
        match &self.drives {
            Part::Inline(d) => Some(d),
            Part::Include { .. } => None,
        }
    }
}

/// The bus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ModbusLink {
    /// Modbus TCP to a gateway or to drives at `address` (`host:port`).
    Tcp {
        /// `host:port`.
        address: String,
        /// One connection for all units (transactions in turn), or one per unit (in parallel).
        #[serde(default)]
        connections: Connections,
    },
    /// Modbus RTU frames (with their CRC) over a TCP stream, as serial-to-Ethernet gateways in
    /// transparent mode carry them.
    RtuOverTcp {
        /// `host:port`.
        address: String,
    },
    /// Modbus RTU over a serial port (RS-485), 8 data bits.
    Rtu {
        /// The serial device, e.g. `/dev/ttyUSB0`.
        device: String,
        /// Baud rate.
        baud: u32,
        /// Parity.
        #[serde(default)]
        parity: Parity,
        /// Stop bits: 1 or 2.
        #[serde(default = "default_stop_bits")]
        stop_bits: u8,
    },
}

fn default_stop_bits() -> u8 {
    1
}

/// How Modbus TCP units share connections.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Connections {
    /// One connection; the units' transactions go one after another.
    #[default]
    Shared,
    /// One connection per unit; every unit's transaction of a tick is in flight at once.
    PerUnit,
}

/// Serial parity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Parity {
    /// None.
    #[default]
    None,
    /// Even.
    Even,
    /// Odd.
    Odd,
}

/// The drives of the robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSet {
    /// The longest wait for one answer, ms.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u32,
    /// Ticks in a row a unit may fail (no answer, exception, malformed answer) before the
    /// adapter latches a fault naming it.
    #[serde(default = "default_max_missed")]
    pub max_missed: u32,
    /// The shortest time between attempts to reconnect a lost connection, ms.
    #[serde(default = "default_reconnect_ms")]
    pub reconnect_ms: u32,
    /// The longest wall time, ms, from a unit's first unanswered request to the safe state
    /// written to every other unit, whatever `timeout_ms` and `max_missed` allow: the waits
    /// for a silent unit are cut to fit, and silence this long is a fault at once. 30 ms is
    /// 45 mm of travel at the wheels' full 1.5 m/s.
    #[serde(default = "default_safe_within_ms")]
    pub safe_within_ms: u32,
    /// The longest wall time, ms, from the enable word to a drive's status reporting enabled
    /// (at the start and after every reconnection or reset); past it the drive is a fault.
    /// 100 ms covers a CiA 402 drive's walk through its state machine.
    #[serde(default = "default_enable_within_ms")]
    pub enable_within_ms: u32,
    /// The register map of a wheel drive (target and actual in rad/s of the wheel).
    pub wheel_drive: DriveMap,
    /// The register map of a lift-leg actuator (target and actual in m of extension).
    pub leg_drive: DriveMap,
    /// Which unit drives which wheel. A wheel the robot file does not drive follows the mean
    /// command of the driven wheels on its side (skid steering turns a side as one).
    pub wheels: Vec<WheelDrive>,
    /// Which unit moves which lift leg.
    pub legs: Vec<LegDrive>,
    /// The localisation unit that reports the platform's pose.
    pub localiser: Localiser,
    /// The welding power source's arc, when the bus carries it: a word written to its unit
    /// every tick, `on` while the controller's arc is on and `off` otherwise, in the safe state
    /// and at the end of a run. Unset: the robot has no arc on this bus.
    #[serde(default)]
    pub arc: Option<ArcOutput>,
    /// How `ferroclimb emulate drives` behaves.
    #[serde(default)]
    pub emulation: Emulation,
}

/// The arc's interface on the bus (a power source's robot interface or a digital-output
/// module): one holding register that strikes and puts out the arc, and a status that reports
/// the source's fault. A unit that stops answering is a fault like any drive's, and the robot
/// holds with the arc out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArcOutput {
    /// Its unit.
    pub unit: u8,
    /// The holding register the arc's word is written to.
    pub address: u16,
    /// The word that strikes and holds the arc.
    pub on: u16,
    /// The word that puts it out.
    pub off: u16,
    /// The register and bit that read 1 while the power source is faulted (read each tick;
    /// a fault holds the robot). Unset: none is read.
    #[serde(default)]
    pub fault: Option<ArcFault>,
}

/// Where the power source reports a fault.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArcFault {
    /// Register address.
    pub address: u16,
    /// The register table.
    #[serde(default)]
    pub table: Table,
    /// The bit that reads 1 while faulted.
    pub bit: u8,
}

fn default_timeout_ms() -> u32 {
    20
}
fn default_max_missed() -> u32 {
    3
}
fn default_reconnect_ms() -> u32 {
    200
}
fn default_safe_within_ms() -> u32 {
    30
}
fn default_enable_within_ms() -> u32 {
    100
}

/// One register map, shared by the drives of one kind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveMap {
    /// The set-point the adapter writes every tick (a holding register).
    pub target: Field,
    /// The measured value it reads every tick.
    pub actual: Field,
    /// The largest |value| in SI units the drive takes or reports; a larger reading is a fault.
    pub limit: Positive,
    /// Written once to enable the drive and once to disable it at the end of a run.
    #[serde(default)]
    pub control: Option<ControlWord>,
    /// Read every tick: a set fault bit is a fault; so is a clear enabled bit `enable_within_ms`
    /// after the enable word, or for `max_missed` ticks once the drive has reported enabled.
    #[serde(default)]
    pub status: Option<StatusWord>,
    /// Read every tick and reported with a drive fault.
    #[serde(default)]
    pub fault_code: Option<Field>,
}

/// A value in one or two registers: SI value = raw count × `scale`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Field {
    /// Register address (0-based, as on the wire).
    pub address: u16,
    /// The register table.
    #[serde(default)]
    pub table: Table,
    /// How the count is stored.
    #[serde(default)]
    pub format: Format,
    /// SI units per count.
    #[serde(default = "default_scale")]
    pub scale: Positive,
}

fn default_scale() -> Positive {
    Positive::new(1.0).expect("positive")
}

/// Modbus register tables.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Table {
    /// Holding registers (read with function 3, written with 16).
    #[default]
    Holding,
    /// Input registers (read-only, function 4).
    Input,
}

/// How a count is stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Format {
    /// Unsigned 16 bit.
    U16,
    /// Signed 16 bit (two's complement).
    #[default]
    I16,
    /// Unsigned 32 bit in two registers, high word first.
    U32,
    /// Signed 32 bit in two registers, high word first.
    I32,
}

impl Format {
    /// Registers it takes.
    pub fn registers(self) -> u16 {
        match self {
            Self::U16 | Self::I16 => 1,
            Self::U32 | Self::I32 => 2,
        }
    }
}

impl DriveMap {
    /// The fields read every tick: actual value, status word, fault code.
    pub fn read_fields(&self) -> Vec<Field> {
        [
            Some(self.actual.clone()),
            self.status.as_ref().map(StatusWord::field),
            self.fault_code.clone(),
        ]
        .into_iter()
        .flatten()
        .collect()
    }
}

/// The control word: a holding register.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlWord {
    /// Register address.
    pub address: u16,
    /// Value that enables the drive.
    pub enable: u16,
    /// Value that disables it.
    pub disable: u16,
}

/// The status word.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusWord {
    /// Register address.
    pub address: u16,
    /// The register table.
    #[serde(default)]
    pub table: Table,
    /// Bit that reads 1 while the drive is enabled.
    #[serde(default)]
    pub enabled_bit: Option<u8>,
    /// Bit that reads 1 while the drive is faulted.
    pub fault_bit: u8,
}

impl StatusWord {
    /// The status word as a one-register field, read with the others.
    pub fn field(&self) -> Field {
        Field {
            address: self.address,
            table: self.table,
            format: Format::U16,
            scale: default_scale(),
        }
    }
}

/// A wheel's drive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Wheel")]
pub struct WheelDrive {
    /// Wheel pair.
    pub pair: PairName,
    /// Side.
    pub side: SideName,
    /// Modbus unit (slave) id, 1 to 247.
    pub unit: u8,
    /// The motor is mounted mirrored: counts are negated both ways.
    #[serde(default)]
    pub invert: bool,
}

/// A side of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename = "Side")]
pub enum SideName {
    /// Left, looking forward.
    Left,
    /// Right.
    Right,
}

/// A lift leg's actuator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Leg")]
pub struct LegDrive {
    /// Wheel pair it lifts.
    pub pair: PairName,
    /// Modbus unit id, 1 to 247.
    pub unit: u8,
}

/// The localisation unit: the platform's pose in the surface frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Localiser {
    /// Modbus unit id, 1 to 247.
    pub unit: u8,
    /// x, m.
    pub x: Field,
    /// y, m.
    pub y: Field,
    /// θ, rad.
    pub theta: Field,
    /// The largest |x|, |y| it reports, m; a larger reading is a fault.
    pub limit: Positive,
}

/// The emulated drive set of `ferroclimb emulate drives`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Emulation {
    /// First-order time constant of a wheel motor's speed, s.
    #[serde(default = "default_wheel_time_constant")]
    pub wheel_time_constant: Positive,
    /// A drive that receives no write for this long stops its motor (wheels to 0, legs hold),
    /// as drives do when their bus goes quiet, ms.
    #[serde(default = "default_comm_timeout_ms")]
    pub comm_timeout_ms: u32,
}

impl Default for Emulation {
    fn default() -> Self {
        Self {
            wheel_time_constant: default_wheel_time_constant(),
            comm_timeout_ms: default_comm_timeout_ms(),
        }
    }
}

fn default_wheel_time_constant() -> Positive {
    Positive::new(0.005).expect("positive")
}
fn default_comm_timeout_ms() -> u32 {
    100
}

/// The most registers one Modbus read returns.
pub const MAX_READ: u16 = 125;

/// The registers `fields` occupy in `table`: [first, end).
pub fn span<'a>(fields: impl Iterator<Item = &'a Field>, table: Table) -> Option<(u32, u32)> {
    fields
        .filter(|f| f.table == table)
        .map(|f| {
            (
                u32::from(f.address),
                u32::from(f.address) + u32::from(f.format.registers()),
            )
        })
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
}
