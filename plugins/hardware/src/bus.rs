//! The Modbus bus: connections, transactions with deadlines, reconnection. Blocking calls
//! over a private current-thread tokio runtime, so the ECS systems stay synchronous.

use std::{
    net::SocketAddr,
    time::{Duration, Instant},
};

use ferroclimb_scene::schema::hardware::{Connections, ModbusLink, Parity, Table};
use futures_util::future::join_all;
use tokio_modbus::{
    ExceptionCode, Request, Response, Slave,
    client::{Client, Context},
    prelude::SlaveContext,
};

use ferroclimb_register_map::{Read, ReadBack, Words};

pub use tokio_modbus::ExceptionCode as ModbusException;

/// Why one unit's exchange failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// Its connection is down (and reconnecting is not due or failed).
    #[error("not connected: {0}")]
    Disconnected(String),
    /// No answer within the deadline.
    #[error("no answer within {} ms", .0.as_millis())]
    Timeout(Duration),
    /// Not asked: the caller's time for this unit ran out before its turn (`wait_until`).
    #[error("not asked: its time to answer had run out")]
    OutOfTime,
    /// The connection failed.
    #[error("connection failed: {0}")]
    Transport(String),
    /// The answer did not match the request (wrong header, function, length or CRC).
    #[error("malformed answer: {0}")]
    Malformed(String),
    /// The unit answered with a Modbus exception.
    #[error("exception {0:?} ({code:#04x})", code = u8::from(*.0))]
    Exception(ExceptionCode),
}

/// What one unit does in one exchange: writes (address, words), then reads.
#[derive(Clone, Debug, Default)]
pub struct Exchange {
    /// Modbus unit id.
    pub unit: u8,
    /// Holding registers to write, in order.
    pub writes: Vec<(u16, Words)>,
    /// Reads, in order.
    pub reads: Vec<Read>,
    /// No wait for this unit's answers goes past this instant, whatever the bus timeout: the
    /// caller's time budget for a unit that has gone silent. A transaction whose wait would
    /// start at or after it is not sent (a request not waited for would answer late, into the
    /// next transaction).
    pub wait_until: Option<Instant>,
    /// On a shared wire, run after the others (a unit that did not answer last time must not
    /// delay the units that do).
    pub last: bool,
}

struct Conn {
    ctx: Option<Context>,
    /// Counts (re)connections, so a caller knows when to enable its drives again.
    generation: u64,
    last_attempt: Option<Instant>,
    last_error: String,
    /// Dropped on purpose after a malformed answer (a late one, say): reopen at once rather
    /// than after the reconnect interval, which is for connections that failed.
    resync: bool,
}

/// Reopens a lost connection: at once after a resynchronising drop, else at most every
/// `reconnect`.
async fn ensure(c: &mut Conn, link: &ModbusLink, timeout: Duration, reconnect: Duration) {
    let due = c.resync || c.last_attempt.is_none_or(|t| t.elapsed() >= reconnect);
    if c.ctx.is_some() || !due {
        return;
    }
    c.resync = false;
    c.last_attempt = Some(Instant::now());
    match connect(link, timeout).await {
        Ok(ctx) => {
            tracing::info!(link = %describe(link), "reconnected to the drives");
            c.ctx = Some(ctx);
            c.generation += 1;
        }
        Err(e) => c.last_error = e,
    }
}

/// Whether an exchange reopens lost connections first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reopen {
    /// Reopen when due (at once after a resynchronising drop, else every `reconnect`).
    WhenDue,
    /// Leave lost connections closed: their units fail with `Disconnected`.
    Never,
}

/// The bus to the drives.
pub struct Bus {
    rt: tokio::runtime::Runtime,
    link: ModbusLink,
    conns: Vec<Conn>,
    parallel: bool,
    timeout: Duration,
    reconnect: Duration,
}

impl Bus {
    /// Opens the link for `units` devices: one connection, or one per device with
    /// `Connections::PerUnit`. Fails if the first connection cannot be made.
    pub fn open(link: &ModbusLink, units: usize, timeout: Duration, reconnect: Duration) -> Result<Self, String> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(|e| format!("cannot start the I/O runtime: {e}"))?;
        let parallel = matches!(
            link,
            ModbusLink::Tcp {
                connections: Connections::PerUnit,
                ..
            }
        );
        let n = if parallel { units } else { 1 };
        let mut bus = Self {
            rt,
            link: link.clone(),
            conns: (0..n)
                .map(|_| Conn {
                    ctx: None,
                    generation: 0,
                    last_attempt: None,
                    last_error: String::new(),
                    resync: false,
                })
                .collect(),
            parallel,
            timeout,
            reconnect,
        };
        // The first connection is given a longer deadline: a drive set may take a moment.
        let first = timeout.max(Duration::from_secs(1));
        for i in 0..n {
            let ctx = bus
                .rt
                .block_on(connect(&bus.link, first))
                .map_err(|e| format!("cannot reach the drives at {}: {e}", describe(&bus.link)))?;
            let c = &mut bus.conns[i];
            c.ctx = Some(ctx);
            c.generation = 1;
        }
        Ok(bus)
    }

    /// The connection generation serving device `i` (changes at every reconnection).
    pub fn generation(&self, i: usize) -> u64 {
        self.conns[self.conn_of(i)].generation
    }

    fn conn_of(&self, i: usize) -> usize {
        if self.parallel { i } else { 0 }
    }

    /// Runs one exchange per device (`exchanges[i]` for device `i`): in parallel over
    /// per-unit connections, else one after another. Lost connections are reopened first
    /// when due.
    pub fn exchange(&mut self, exchanges: &[Exchange]) -> Vec<Result<ReadBack, UnitError>> {
        self.exchange_on(exchanges, Reopen::WhenDue)
    }

    /// [`Bus::exchange`], choosing whether lost connections are reopened. A caller that
    /// writes an enable word on every new connection reopens only in the exchange before the
    /// one that writes: a connection opened in the middle of a write exchange would carry a
    /// set-point ahead of its enable word.
    pub fn exchange_on(&mut self, exchanges: &[Exchange], reopen: Reopen) -> Vec<Result<ReadBack, UnitError>> {
        let (timeout, reconnect) = (self.timeout, self.reconnect);
        let link = &self.link;
        let conns = &mut self.conns;
        let reopen = reopen == Reopen::WhenDue;
        if self.parallel {
            self.rt.block_on(async {
                if reopen {
                    for c in conns.iter_mut() {
                        ensure(c, link, timeout, reconnect).await;
                    }
                }
                join_all(
                    conns
                        .iter_mut()
                        .zip(exchanges)
                        .map(|(c, ex)| run_on(c, ex, timeout, true)),
                )
                .await
            })
        } else {
            let c = &mut conns[0];
            // RTU and a shared TCP connection: one transaction at a time on the wire; a
            // connection dropped to resynchronise is reopened before the next unit's turn.
            // The units marked `last` go after the others.
            self.rt.block_on(async {
                let mut out: Vec<Option<Result<ReadBack, UnitError>>> = vec![None; exchanges.len()];
                let order = (0..exchanges.len())
                    .filter(|&i| !exchanges[i].last)
                    .chain((0..exchanges.len()).filter(|&i| exchanges[i].last));
                for i in order {
                    if reopen {
                        ensure(c, link, timeout, reconnect).await;
                    }
                    out[i] = Some(run_on(c, &exchanges[i], timeout, false).await);
                }
                out.into_iter()
                    .map(|r| r.unwrap_or_else(|| Err(UnitError::Disconnected("not run".into()))))
                    .collect()
            })
        }
    }
}

/// One device's exchange on its connection. A malformed answer or a broken connection drops
/// the connection, so nothing left in it is taken for a later answer. A timeout on a unit's
/// own connection (`own`) drops it too, so the answer that comes late dies with the old socket
/// and the next tick starts clean on a new one (kept, the late answer was read as the next
/// transaction's, refused as malformed, and a single delay cost the unit three ticks). On a
/// shared bus a timeout keeps the connection — a silent unit must not cut off the others — and
/// a late answer, with the wrong transaction id (TCP) or unit and function (RTU), is refused as
/// malformed, which drops the connection and reopens it before the next transaction.
async fn run_on(c: &mut Conn, ex: &Exchange, timeout: Duration, own: bool) -> Result<ReadBack, UnitError> {
    let Some(ctx) = c.ctx.as_mut() else {
        return Err(UnitError::Disconnected(c.last_error.clone()));
    };
    let result = transact(ctx, ex, timeout).await;
    let drop_conn = matches!(&result, Err(UnitError::Malformed(_) | UnitError::Transport(_)))
        || own && matches!(&result, Err(UnitError::Timeout(_)));
    if drop_conn {
        c.last_error = result.as_ref().err().map(ToString::to_string).unwrap_or_default();
        c.ctx = None;
        c.resync = matches!(&result, Err(UnitError::Malformed(_) | UnitError::Timeout(_)));
    }
    result
}

/// One unit's exchange on an attached context (`tokio_modbus::client::{tcp, rtu}::attach` over
/// any stream): every answer checked against its request, nothing asserted.
pub async fn transact(ctx: &mut Context, ex: &Exchange, timeout: Duration) -> Result<ReadBack, UnitError> {
    ctx.set_slave(Slave(ex.unit));
    let timeout = Wait {
        timeout,
        until: ex.wait_until,
    };
    for (address, words) in &ex.writes {
        let (a, n) = (*address, words.as_slice().len() as u16);
        // `call` for the same reason as the reads: the echo is checked here, without asserts.
        let request = Request::WriteMultipleRegisters(a, std::borrow::Cow::Borrowed(words.as_slice()));
        match call(timeout, ctx.call(request)).await? {
            Response::WriteMultipleRegisters(ra, rn) if (ra, rn) == (a, n) => {}
            other => {
                return Err(malformed(format!(
                    "answer {other:?} to a write of {n} registers at {a}"
                )));
            }
        }
    }
    let mut back = ReadBack::default();
    for r in &ex.reads {
        // `call` rather than `read_*_registers`: those assert (debug) on a short answer; a
        // drive's answer must never panic the adapter.
        let request = match r.table {
            Table::Holding => Request::ReadHoldingRegisters(r.start, r.count),
            Table::Input => Request::ReadInputRegisters(r.start, r.count),
        };
        let words = match call(timeout, ctx.call(request)).await? {
            Response::ReadHoldingRegisters(w) | Response::ReadInputRegisters(w) => w,
            other => return Err(malformed(format!("answer {other:?} to a register read"))),
        };
        if words.len() != usize::from(r.count) {
            return Err(malformed(format!(
                "{} registers asked at {}, {} returned",
                r.count,
                r.start,
                words.len()
            )));
        }
        back.blocks.push((*r, words));
    }
    Ok(back)
}

/// A malformed answer, its message shortened: a drive's garbage is quoted back in it.
fn malformed(message: String) -> UnitError {
    UnitError::Malformed(ferroclimb_scene::error::elide(&message).into_owned())
}

/// How long one transaction may wait: the bus timeout, cut at the caller's instant.
#[derive(Clone, Copy)]
struct Wait {
    timeout: Duration,
    until: Option<Instant>,
}

async fn call<T>(wait: Wait, fut: impl Future<Output = tokio_modbus::Result<T>>) -> Result<T, UnitError> {
    let now = Instant::now();
    let deadline = wait.until.map_or(now + wait.timeout, |u| u.min(now + wait.timeout));
    let Some(allowed) = deadline.checked_duration_since(now).filter(|d| !d.is_zero()) else {
        // Not sent: nothing would wait for its answer.
        return Err(UnitError::OutOfTime);
    };
    match tokio::time::timeout(allowed, fut).await {
        Err(_) => Err(UnitError::Timeout(allowed)),
        Ok(Err(tokio_modbus::Error::Protocol(e))) => Err(malformed(e.to_string())),
        // The codecs report undecodable frames as InvalidData (bad length or function) or
        // UnexpectedEof (a field cut short); a lost connection is BrokenPipe or NotConnected.
        Ok(Err(tokio_modbus::Error::Transport(e)))
            if matches!(
                e.kind(),
                std::io::ErrorKind::InvalidData | std::io::ErrorKind::UnexpectedEof
            ) =>
        {
            Err(malformed(e.to_string()))
        }
        Ok(Err(tokio_modbus::Error::Transport(e))) => Err(UnitError::Transport(e.to_string())),
        Ok(Ok(Err(code))) => Err(UnitError::Exception(code)),
        Ok(Ok(Ok(v))) => Ok(v),
    }
}

async fn connect(link: &ModbusLink, timeout: Duration) -> Result<Context, String> {
    let tcp = |address: &str| {
        let address: Result<SocketAddr, _> = address.parse();
        async move {
            let address = address.map_err(|e| e.to_string())?;
            let stream = tokio::time::timeout(timeout, tokio::net::TcpStream::connect(address))
                .await
                .map_err(|_| format!("no connection within {} ms", timeout.as_millis()))?
                .map_err(|e| e.to_string())?;
            // Small frames: send each at once.
            stream.set_nodelay(true).map_err(|e| e.to_string())?;
            Ok::<_, String>(stream)
        }
    };
    match link {
        ModbusLink::Tcp { address, .. } => Ok(tokio_modbus::client::tcp::attach(tcp(address).await?)),
        ModbusLink::RtuOverTcp { address } => Ok(tokio_modbus::client::rtu::attach(tcp(address).await?)),
        ModbusLink::Rtu {
            device,
            baud,
            parity,
            stop_bits,
        } => {
            use tokio_serial::SerialPortBuilderExt;
            let port = tokio_serial::new(device, *baud)
                .data_bits(tokio_serial::DataBits::Eight)
                .parity(match parity {
                    Parity::None => tokio_serial::Parity::None,
                    Parity::Even => tokio_serial::Parity::Even,
                    Parity::Odd => tokio_serial::Parity::Odd,
                })
                .stop_bits(if *stop_bits == 2 {
                    tokio_serial::StopBits::Two
                } else {
                    tokio_serial::StopBits::One
                })
                .open_native_async()
                .map_err(|e| format!("cannot open {device}: {e}"))?;
            Ok(tokio_modbus::client::rtu::attach(port))
        }
    }
}

/// The link in words, for messages.
pub fn describe(link: &ModbusLink) -> String {
    match link {
        ModbusLink::Tcp { address, .. } => format!("{address} (Modbus TCP)"),
        ModbusLink::RtuOverTcp { address } => format!("{address} (Modbus RTU over TCP)"),
        ModbusLink::Rtu { device, baud, .. } => format!("{device} at {baud} Bd (Modbus RTU)"),
    }
}
