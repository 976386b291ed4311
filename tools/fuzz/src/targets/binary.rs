//! The Modbus answers a drive sends back (frames through the client codec and the adapter's own
//! checks) and the MCAP logs `log info` and `log csv` read.

use std::{
    collections::BTreeMap,
    io::Cursor,
    path::{Path, PathBuf},
    time::Duration,
};

use ferroclimb::scene::schema::hardware::DriveSet;
use ferroclimb_hardware::{
    bus::{Exchange, transact},
    drive_answer, localiser_answer,
};
use ferroclimb_ipc::{
    ActuatorCommand, RobotState,
    json::{command_json, schemas, state_json},
};
use ferroclimb_register_map::{self as map, Read};
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};

use crate::campaign::Target;

/// Separates a drive's answer frames in an input.
const NEXT: &[u8] = b"\xF0\x9F\x92\xA5";

/// The Modbus CRC-16 (poly 0xA001 reflected, init 0xFFFF), low byte first on the wire.
fn crc16(bytes: &[u8]) -> [u8; 2] {
    let mut crc: u16 = 0xFFFF;
    for b in bytes {
        crc ^= u16::from(*b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xA001 } else { crc >> 1 };
        }
    }
    crc.to_le_bytes()
}

/// A frame carrying `pdu` for `unit`: MBAP-headed (TCP) or with a CRC (RTU).
fn frame(tcp: bool, unit: u8, pdu: &[u8]) -> Vec<u8> {
    let mut f = Vec::new();
    if tcp {
        let len = (pdu.len() + 1) as u16;
        f.extend_from_slice(&[0, 0, 0, 0]);
        f.extend_from_slice(&len.to_be_bytes());
        f.push(unit);
        f.extend_from_slice(pdu);
    } else {
        f.push(unit);
        f.extend_from_slice(pdu);
        let crc = crc16(&f);
        f.extend_from_slice(&crc);
    }
    f
}

/// The answer of a healthy drive to `read`: `count` zero registers.
fn read_answer(read: &Read) -> Vec<u8> {
    let function = match read.table {
        ferroclimb::scene::schema::hardware::Table::Holding => 0x03,
        ferroclimb::scene::schema::hardware::Table::Input => 0x04,
    };
    let mut pdu = vec![function, (read.count * 2) as u8];
    pdu.extend(std::iter::repeat_n(0u8, usize::from(read.count) * 2));
    pdu
}

/// One device's exchange as the adapter makes it each tick.
#[derive(Clone)]
struct Case {
    exchange: Exchange,
    /// The wheel map (a drive) or none (the localiser).
    drive: bool,
}

/// A drive's answers: an input is a selector byte (bit 0: TCP or RTU framing; bit 1: copy the
/// request's transaction id into the answer, so the mutated answer gets past the first check;
/// bits 2–3: which exchange) and answer frames separated by a marker; the fake drive sends one
/// frame per request, then hangs up.
pub struct ModbusAnswers {
    set: DriveSet,
    cases: Vec<Case>,
    rt: tokio::runtime::Runtime,
}

impl ModbusAnswers {
    /// With the paper's drive set, `root/scenes/parts/paper_drives.ron`.
    pub fn new(root: &Path) -> Result<Self, String> {
        let path = root.join("scenes/parts/paper_drives.ron");
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let set: DriveSet = ferroclimb::scene::text::ron_options()
            .from_str(&text)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let wheel = &set.wheel_drive;
        let mut write = Exchange {
            unit: 1,
            reads: map::drive_reads(wheel),
            ..Default::default()
        };
        if let Some(c) = &wheel.control {
            write.writes.push((c.address, map::Words::raw(c.enable)));
        }
        write.writes.push((
            wheel.target.address,
            map::encode(&wheel.target, 1.5, false).map_err(|e| e.to_string())?,
        ));
        let cases = vec![
            Case {
                exchange: Exchange {
                    unit: 1,
                    reads: map::drive_reads(wheel),
                    ..Default::default()
                },
                drive: true,
            },
            Case {
                exchange: Exchange {
                    unit: set.localiser.unit,
                    reads: map::localiser_reads(&set.localiser),
                    ..Default::default()
                },
                drive: false,
            },
            Case {
                exchange: write,
                drive: true,
            },
            Case {
                exchange: Exchange {
                    unit: 7,
                    reads: map::drive_reads(&set.leg_drive),
                    ..Default::default()
                },
                drive: true,
            },
        ];
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(|e| e.to_string())?;
        Ok(Self { set, cases, rt })
    }

    /// The healthy answers to case `i` in one framing.
    fn answers(&self, i: usize, tcp: bool) -> Vec<Vec<u8>> {
        let ex = &self.cases[i].exchange;
        let mut out: Vec<Vec<u8>> = ex
            .writes
            .iter()
            .map(|(a, w)| {
                let n = w.as_slice().len() as u16;
                let mut pdu = vec![0x10];
                pdu.extend_from_slice(&a.to_be_bytes());
                pdu.extend_from_slice(&n.to_be_bytes());
                frame(tcp, ex.unit, &pdu)
            })
            .collect();
        out.extend(ex.reads.iter().map(|r| frame(tcp, ex.unit, &read_answer(r))));
        out
    }
}

async fn drive(mut wire: DuplexStream, frames: Vec<Vec<u8>>, copy_id: bool) {
    let mut request = [0u8; 512];
    for mut f in frames {
        let n = match wire.read(&mut request).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        if copy_id && n >= 2 && f.len() >= 2 {
            f[..2].copy_from_slice(&request[..2]);
        }
        if wire.write_all(&f).await.is_err() {
            return;
        }
    }
}

impl Target for ModbusAnswers {
    fn name(&self) -> &'static str {
        "modbus"
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        let mut corpus = Vec::new();
        for i in 0..self.cases.len() {
            for tcp in [true, false] {
                let selector = u8::from(tcp) | 0b10 | ((i as u8) << 2);
                let mut input = vec![selector];
                input.extend(self.answers(i, tcp).join(NEXT));
                corpus.push(input);
            }
        }
        corpus
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        let mut d: Vec<Vec<u8>> = vec![
            NEXT.to_vec(),
            vec![0x83, 0x02],
            vec![0x84, 0x04],
            vec![0x90, 0x01],
            vec![0xFF],
            vec![0x00, 0x00],
            vec![0x7F, 0xFF],
            vec![0x80, 0x00],
        ];
        d.extend((0..self.cases.len()).flat_map(|i| self.answers(i, true).into_iter().chain(self.answers(i, false))));
        d
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        let Some((&selector, rest)) = input.split_first() else {
            return Ok(());
        };
        let tcp = selector & 1 == 1;
        let copy_id = tcp && selector & 0b10 != 0;
        let case = self.cases[usize::from(selector >> 2) % self.cases.len()].clone();
        let mut frames = Vec::new();
        let mut left = rest;
        while let Some(at) = left.windows(NEXT.len()).position(|w| w == NEXT) {
            frames.push(left[..at].to_vec());
            left = &left[at + NEXT.len()..];
        }
        frames.push(left.to_vec());
        let back = self.rt.block_on(async {
            let (ours, theirs) = tokio::io::duplex(4096);
            let answering = tokio::spawn(drive(theirs, frames, copy_id));
            let mut ctx = if tcp {
                tokio_modbus::client::tcp::attach(ours)
            } else {
                tokio_modbus::client::rtu::attach(ours)
            };
            // Short: an answer frame the drive never finishes is waited out to this.
            let back = transact(&mut ctx, &case.exchange, Duration::from_millis(5)).await;
            drop(ctx);
            answering.abort();
            back
        });
        let back = back.map_err(|e| e.to_string())?;
        if case.drive {
            let map = if case.exchange.unit == 7 {
                &self.set.leg_drive
            } else {
                &self.set.wheel_drive
            };
            drive_answer(map, false, &back).map(|_| ())
        } else {
            localiser_answer(&self.set.localiser, &back).map(|_| ())
        }
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        if message.trim().is_empty() {
            return Err("empty".into());
        }
        // At most 1000 characters (`elide`) after the error's own prefix.
        if message.chars().count() > 1100 {
            return Err(format!("{} characters long (at most 1100)", message.chars().count()));
        }
        Ok(())
    }
}

/// An MCAP log as the logger writes it (JSON messages, JSON schemas, small chunks), cut,
/// flipped and spliced; read by `log info` and by `log csv` for two topics.
pub struct McapLog {
    path: PathBuf,
    sample: Vec<u8>,
}

impl McapLog {
    /// A sample log of 200 ticks of state and command, with the logger's channels.
    pub fn new() -> Result<Self, String> {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(2048))
            .create(Cursor::new(Vec::new()))
            .map_err(|e| e.to_string())?;
        let mut ids = BTreeMap::new();
        for (name, topic, schema) in schemas() {
            let id = w.add_schema(name, "jsonschema", &schema).map_err(|e| e.to_string())?;
            ids.insert(
                topic,
                w.add_channel(id, topic, "json", &BTreeMap::new())
                    .map_err(|e| e.to_string())?,
            );
        }
        for k in 0..200u64 {
            let stamp = k * 1_000_000;
            let messages = [
                ("state", state_json(&RobotState::zeroed(k, stamp))),
                ("command", command_json(&ActuatorCommand::zeroed(k, stamp))),
            ];
            for (topic, v) in messages {
                let header = mcap::records::MessageHeader {
                    channel_id: ids[topic],
                    sequence: k as u32,
                    log_time: stamp,
                    publish_time: stamp,
                };
                w.write_to_known_channel(&header, v.to_string().as_bytes())
                    .map_err(|e| e.to_string())?;
            }
        }
        w.finish().map_err(|e| e.to_string())?;
        let sample = w.into_inner().into_inner();
        Ok(Self {
            path: PathBuf::from("fuzzed.mcap"),
            sample,
        })
    }
}

impl Target for McapLog {
    fn name(&self) -> &'static str {
        "mcap"
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        vec![self.sample.clone(), self.sample[..self.sample.len() * 2 / 3].to_vec()]
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        vec![
            mcap::MAGIC.to_vec(),
            vec![0xFF; 8],
            vec![0x00; 8],
            vec![0x7F, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
            (1u64 << 40).to_le_bytes().to_vec(),
            vec![0x06],
            vec![0x05],
            vec![0x08],
            b"{\"seq\": ".to_vec(),
        ]
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        let e = |e: ferroclimb_logger::LogError| e.to_string();
        ferroclimb_logger::info_of(&self.path, input).map_err(e)?;
        ferroclimb_logger::csv_of(&self.path, input, "state").map_err(e)?;
        ferroclimb_logger::csv_of(&self.path, input, "command").map_err(e)?;
        Ok(())
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        let rest = message.strip_prefix("fuzzed.mcap: ").ok_or("does not name the file")?;
        if rest.trim().is_empty() {
            return Err("says nothing after the file".into());
        }
        if message.chars().count() > 1000 {
            return Err(format!("{} characters long (at most 1000)", message.chars().count()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_a_known_frame() {
        // Read holding registers, unit 1, address 0, count 1: CRC 0x0A84 sent as 84 0A.
        assert_eq!(crc16(&[0x01, 0x03, 0x00, 0x00, 0x00, 0x01]), [0x84, 0x0A]);
    }
}
