//! Modbus RTU on a serial port: the adapter opens a pseudo-terminal as its RS-485 port and
//! talks RTU (with CRC) through it to the emulated drives. The test copies bytes between the
//! pty's master side and the emulator's RTU-over-TCP socket, as a serial gateway would.

use std::{
    fs::File,
    io::{Read, Write},
    net::TcpStream,
    os::fd::FromRawFd,
    path::PathBuf,
    time::Duration,
};

use ferroclimb_emulator::{EmulatedRobot, Emulator, Framing};
use ferroclimb_hardware::bus::{Bus, Exchange};
use ferroclimb_model::{DiffDrive, Pose};
use ferroclimb_register_map::{self as map, Read as RegisterRead};
use ferroclimb_scene::schema::hardware::{DriveSet, ModbusLink, Parity};

fn drive_set() -> DriveSet {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/parts/paper_drives.ron");
    let text = std::fs::read_to_string(path).unwrap();
    ferroclimb_scene::text::ron_options().from_str(&text).unwrap()
}

/// A pty pair: the master side as a file, the slave's path, and the slave fd kept open so the
/// master never sees a hang-up between the adapter's opens.
fn openpty() -> (File, PathBuf, File) {
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: openpty writes two fds and a NUL-terminated name into buffers we own.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: the name is NUL-terminated by openpty.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    // SAFETY: both fds were just opened and are owned by nothing else.
    unsafe { (File::from_raw_fd(master), PathBuf::from(path), File::from_raw_fd(slave)) }
}

#[test]
fn rtu_on_a_serial_port_reads_a_drive() {
    let set = drive_set();
    let robot = EmulatedRobot {
        drive: DiffDrive {
            wheel_radius: 0.05,
            half_track: 0.2,
        },
        d: 0.025,
        start: Pose::new(1.0, 2.0, 0.5),
        legs: vec![(0.1, 0.02); 3],
        pose_noise_std: 0.0,
        seed: 0,
        dt: 0.001,
    };
    let emulator = Emulator::start(&set, robot, "127.0.0.1:0".parse().unwrap(), Framing::RtuOverTcp).unwrap();
    let (master, slave_path, _slave) = openpty();
    let tcp = TcpStream::connect(emulator.addr()).unwrap();
    tcp.set_nodelay(true).unwrap();
    let (mut to_tcp, mut from_tcp) = (tcp.try_clone().unwrap(), tcp);
    let (mut from_pty, mut to_pty) = (master.try_clone().unwrap(), master);
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = from_pty.read(&mut buf) {
            if n == 0 || to_tcp.write_all(&buf[..n]).is_err() {
                break;
            }
        }
    });
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = from_tcp.read(&mut buf) {
            if n == 0 || to_pty.write_all(&buf[..n]).is_err() {
                break;
            }
        }
    });

    let link = ModbusLink::Rtu {
        device: slave_path.to_string_lossy().into_owned(),
        baud: 115_200,
        parity: Parity::None,
        stop_bits: 1,
    };
    let mut bus = Bus::open(&link, 1, Duration::from_millis(200), Duration::from_millis(50)).unwrap();
    // The localiser's pose over RTU: x, y, θ in µm / µrad, 32 bit.
    let loc = &set.localiser;
    let reads: Vec<RegisterRead> = map::localiser_reads(loc);
    let back = bus
        .exchange(&[Exchange {
            unit: loc.unit,
            writes: vec![],
            reads,
            ..Default::default()
        }])
        .remove(0)
        .unwrap();
    let get = |f| map::decode(f, back.field(f).unwrap(), false);
    assert_eq!((get(&loc.x), get(&loc.y), get(&loc.theta)), (1.0, 2.0, 0.5));
    // A write and a read of a wheel drive: enable it, set a speed, see it turn.
    let wheel = &set.wheel_drive;
    let unit = set.wheels[0].unit;
    let control = wheel.control.as_ref().unwrap();
    let word = |v: f64, f: &ferroclimb_scene::schema::hardware::Field| map::encode(f, v, false).unwrap();
    let ex = Exchange {
        unit,
        writes: vec![
            (control.address, map::Words::raw(control.enable)),
            (wheel.target.address, word(10.0, &wheel.target)),
        ],
        reads: map::drive_reads(wheel),
        ..Default::default()
    };
    let mut speed = 0.0;
    for _ in 0..50 {
        let back = bus.exchange(std::slice::from_ref(&ex)).remove(0).unwrap();
        speed = map::decode(&wheel.actual, back.field(&wheel.actual).unwrap(), false);
        if speed > 9.0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(speed > 9.0, "the wheel follows its target over RTU: {speed}");
}
