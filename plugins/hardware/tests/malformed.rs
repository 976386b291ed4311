//! The bus against a drive that answers wrongly: every bad answer is an error that says what
//! was wrong, never a panic and never a value. A scripted server stands in for the drive.

use std::{
    io::{Read as _, Write as _},
    net::{SocketAddr, TcpListener},
    time::Duration,
};

use ferroclimb_hardware::bus::{Bus, Exchange, ModbusException, UnitError};
use ferroclimb_register_map::Read;
use ferroclimb_scene::schema::hardware::{Connections, ModbusLink, Table};

/// Serves Modbus TCP on a free port, answering each request frame with `answer(frame)`
/// (no answer if it returns an empty frame).
fn drive(answer: impl Fn(&[u8]) -> Vec<u8> + Send + 'static) -> SocketAddr {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut s) = stream else { return };
            loop {
                let mut head = [0u8; 7];
                if s.read_exact(&mut head).is_err() {
                    break;
                }
                let len = usize::from(u16::from_be_bytes([head[4], head[5]]));
                let mut pdu = vec![0u8; len.saturating_sub(1)];
                if s.read_exact(&mut pdu).is_err() {
                    break;
                }
                let frame: Vec<u8> = head.iter().chain(&pdu).copied().collect();
                let out = answer(&frame);
                if !out.is_empty() && s.write_all(&out).is_err() {
                    break;
                }
            }
        }
    });
    addr
}

/// An MBAP frame answering `request` with `pdu` (transaction id shifted by `tid_shift`).
fn reply(request: &[u8], tid_shift: u16, pdu: &[u8]) -> Vec<u8> {
    let tid = u16::from_be_bytes([request[0], request[1]]).wrapping_add(tid_shift);
    let mut out = tid.to_be_bytes().to_vec();
    out.extend([0, 0]);
    out.extend(((pdu.len() + 1) as u16).to_be_bytes());
    out.push(request[6]);
    out.extend(pdu);
    out
}

/// A bus of one unit over one Modbus TCP connection to `addr`.
fn bus(addr: SocketAddr, timeout_ms: u64, reconnect: Duration) -> Bus {
    let link = ModbusLink::Tcp {
        address: addr.to_string(),
        connections: Connections::Shared,
    };
    Bus::open(&link, 1, Duration::from_millis(timeout_ms), reconnect).unwrap()
}

/// Unit 1: read input registers 0..3.
fn read_three_registers() -> Exchange {
    Exchange {
        unit: 1,
        writes: vec![],
        reads: vec![Read {
            table: Table::Input,
            start: 0,
            count: 3,
        }],
        ..Default::default()
    }
}

fn read_three(addr: SocketAddr) -> Result<Vec<u16>, UnitError> {
    let mut bus = bus(addr, 100, Duration::ZERO);
    let mut r = bus.exchange(&[read_three_registers()]);
    r.remove(0).map(|back| back.blocks[0].1.clone())
}

#[test]
fn a_good_answer_is_read() {
    let addr = drive(|req| reply(req, 0, &[4, 6, 0, 1, 0, 2, 0, 3]));
    assert_eq!(read_three(addr), Ok(vec![1, 2, 3]));
}

#[test]
fn a_wrong_transaction_id_is_malformed() {
    let addr = drive(|req| reply(req, 1, &[4, 6, 0, 1, 0, 2, 0, 3]));
    let e = read_three(addr).unwrap_err();
    assert!(
        matches!(&e, UnitError::Malformed(m) if m.contains("mismatching headers")),
        "{e}"
    );
}

#[test]
fn a_wrong_function_is_malformed() {
    let addr = drive(|req| reply(req, 0, &[3, 6, 0, 1, 0, 2, 0, 3]));
    let e = read_three(addr).unwrap_err();
    assert!(
        matches!(&e, UnitError::Malformed(m) if m.contains("mismatching function codes")),
        "{e}"
    );
}

/// tokio-modbus's own `read_input_registers` asserts on this (a panic in a debug build);
/// the bus must not.
#[test]
fn too_few_registers_are_malformed() {
    let addr = drive(|req| reply(req, 0, &[4, 4, 0, 1, 0, 2]));
    assert_eq!(
        read_three(addr),
        Err(UnitError::Malformed("3 registers asked at 0, 2 returned".into()))
    );
}

#[test]
fn a_byte_count_that_disagrees_with_the_frame_is_an_error() {
    let addr = drive(|req| reply(req, 0, &[4, 200, 0, 1]));
    let e = read_three(addr).unwrap_err();
    assert_eq!(e, UnitError::Malformed("failed to fill whole buffer".into()));
}

#[test]
fn an_exception_is_reported_with_its_code() {
    let addr = drive(|req| reply(req, 0, &[0x84, 0x02]));
    let e = read_three(addr).unwrap_err();
    assert_eq!(e, UnitError::Exception(ModbusException::IllegalDataAddress));
    assert_eq!(e.to_string(), "exception IllegalDataAddress (0x02)");
}

#[test]
fn a_write_echo_for_other_registers_is_malformed() {
    // Function 16 echoes (address, count); this one echoes another address.
    let addr = drive(|req| reply(req, 0, &[16, 0, 9, 0, 1]));
    let mut bus = bus(addr, 100, Duration::ZERO);
    let field = ferroclimb_scene::schema::hardware::Field {
        address: 1,
        table: Table::Holding,
        format: ferroclimb_scene::schema::hardware::Format::I16,
        scale: ferroclimb_scene::values::Positive::new(0.01).unwrap(),
    };
    let words = ferroclimb_register_map::encode(&field, 1.0, false).unwrap();
    let ex = Exchange {
        unit: 1,
        writes: vec![(1, words)],
        reads: vec![],
        ..Default::default()
    };
    let e = bus.exchange(&[ex]).remove(0).unwrap_err();
    assert_eq!(
        e,
        UnitError::Malformed("answer WriteMultipleRegisters(9, 1) to a write of 1 registers at 1".into())
    );
}

#[test]
fn silence_is_a_timeout_and_the_connection_stays_for_the_next_answer() {
    let n = std::sync::atomic::AtomicUsize::new(0);
    let addr = drive(move |req| {
        if n.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 0 {
            Vec::new()
        } else {
            reply(req, 0, &[4, 6, 0, 1, 0, 2, 0, 3])
        }
    });
    let mut bus = bus(addr, 50, Duration::from_secs(60));
    let ex = read_three_registers();
    let first = bus.exchange(std::slice::from_ref(&ex)).remove(0);
    assert_eq!(first.unwrap_err(), UnitError::Timeout(Duration::from_millis(50)));
    let second = bus.exchange(&[ex]).remove(0).unwrap();
    assert_eq!(second.blocks[0].1, vec![1, 2, 3]);
}

#[test]
fn a_late_answer_is_refused_and_the_connection_reopened_at_once() {
    let n = std::sync::atomic::AtomicUsize::new(0);
    let addr = drive(move |req| {
        // The first answer comes after the deadline; it then arrives during the next request.
        if n.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 0 {
            std::thread::sleep(Duration::from_millis(150));
        }
        reply(req, 0, &[4, 6, 0, 1, 0, 2, 0, 3])
    });
    // A reconnect interval of a minute: only the resynchronising reopen can be this quick.
    let mut bus = bus(addr, 100, Duration::from_secs(60));
    let ex = read_three_registers();
    let timed_out = bus.exchange(std::slice::from_ref(&ex)).remove(0);
    assert_eq!(timed_out.unwrap_err(), UnitError::Timeout(Duration::from_millis(100)));
    let late = bus.exchange(std::slice::from_ref(&ex)).remove(0).unwrap_err();
    assert!(
        matches!(&late, UnitError::Malformed(m) if m.contains("mismatching headers")),
        "{late}"
    );
    let good = bus.exchange(&[ex]).remove(0).unwrap();
    assert_eq!(good.blocks[0].1, vec![1, 2, 3]);
}

#[test]
fn rtu_frames_with_a_bad_crc_are_discarded_as_no_answer() {
    // RTU over TCP: unit, function, byte count, data, CRC (little-endian). The CRC is wrong.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        let Ok((mut s, _)) = listener.accept() else { return };
        let mut req = [0u8; 8];
        while s.read_exact(&mut req).is_ok() {
            let _ = s.write_all(&[1, 4, 6, 0, 1, 0, 2, 0, 3, 0xDE, 0xAD]);
        }
    });
    let link = ModbusLink::RtuOverTcp {
        address: addr.to_string(),
    };
    let mut bus = Bus::open(&link, 1, Duration::from_millis(50), Duration::ZERO).unwrap();
    let e = bus.exchange(&[read_three_registers()]).remove(0).unwrap_err();
    assert_eq!(e, UnitError::Timeout(Duration::from_millis(50)));
}
