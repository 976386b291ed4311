//! `ferroclimb emulate drives` and the hardware adapter as a process of `ferroclimb launch`,
//! over loopback Modbus TCP on the wall clock.

mod common;

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
};

use common::{Scratch, ferroclimb, root, temp};

/// An emulator process, killed when dropped: a failing test must not leave it behind holding
/// the test harness's output open.
struct Emulated(std::process::Child);

impl std::ops::Deref for Emulated {
    type Target = std::process::Child;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for Emulated {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl Drop for Emulated {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The emulator of the hardware scene on a free port; returns it and its address.
fn emulator() -> (Emulated, String) {
    emulator_with(&[])
}

/// [`emulator`] with more arguments.
fn emulator_with(more: &[&str]) -> (Emulated, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args([
            "emulate",
            "drives",
            "scenes/paper_platform_hw.ron",
            "--bind",
            "127.0.0.1:0",
        ])
        .args(more)
        .current_dir(root())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the emulator");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    // "emulating ... on 127.0.0.1:PORT (Tcp); Ctrl-C stops"
    let addr = line
        .split(" on ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    (Emulated(child), addr)
}

/// The hardware scene in a temp folder `name`, served at `addr`, `duration` s, with a
/// `watchdog` of that many ticks (a debug build on two cores beside other tests needs room);
/// the folder (removed when the test passes) and the scene in it.
fn scene_file(name: &str, addr: &str, duration: f64, watchdog: u32) -> (Scratch, std::path::PathBuf) {
    let dir = temp(name);
    let parts = dir.join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    for e in std::fs::read_dir(root().join("scenes/parts")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), parts.join(e.file_name())).unwrap();
    }
    // The emulated drives share the machine's two cores with the other tests and can stall
    // for tens of ms, which real drives do not: a silence budget to match.
    let drives = parts.join("paper_drives.ron");
    let text = std::fs::read_to_string(&drives).unwrap();
    assert!(text.contains("safe_within_ms: 30,"));
    std::fs::write(&drives, text.replace("safe_within_ms: 30,", "safe_within_ms: 150,")).unwrap();
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_hw.ron"))
        .unwrap()
        .replace("127.0.0.1:5502", addr)
        .replace("\"parts/", &format!("\"{}/", parts.display()))
        .replace("duration: 10.0", &format!("duration: {duration:?}"))
        .replace(
            "run: Run(",
            &format!("deployment: Deployment(watchdog_ticks: {watchdog}),\n    run: Run("),
        );
    let scene = dir.join("hw.ron");
    std::fs::write(&scene, text).unwrap();
    (dir, scene)
}

#[test]
fn launch_runs_the_controller_against_the_emulated_drives() {
    let (mut emu, addr) = emulator();
    let (_dir, scene) = scene_file("hw-launch", &addr, 1.5, 200);
    let dir = scene.parent().unwrap().to_path_buf();
    let out = dir.join("out");
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let _ = emu.kill();
    let _ = emu.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("new.csv")).unwrap();
    // On the wall clock the controller follows the newest state, skipping ticks when the
    // machine is loaded; the run reaches its end.
    let rows = csv.lines().count() - 1;
    assert!((100..=1500).contains(&rows), "{rows} rows");
    let t_last: f64 = csv.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert!(t_last > 1.45, "the run reached t = {t_last} s");
    // The same columns as a simulated run.
    assert_eq!(
        csv.lines().next(),
        Some("t,x,y,theta,x_d,y_d,theta_d,x_e,y_e,theta_e,s1,s2,v,omega,d_hat")
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("new ") && stdout.contains("traditional "), "{stdout}");
}

#[test]
fn a_run_whose_adapter_held_the_robot_is_not_a_success() {
    // The drives go away mid-run: the adapter latches a drive fault and holds the robot safe
    // to the end, while the controller, which sees only stale states, finishes its run. The
    // launch must say so and exit non-zero, not report the controller's run as a success.
    // The emulator cuts its own bus half a second into the session: a test thread waiting to
    // do it can be starved for seconds by the deployment's real-time processes on two cores.
    let (_emu, addr) = emulator_with(&["--silent-after-ms", "500"]);
    let (_dir, scene) = scene_file("hw-held", &addr, 2.0, 200);
    // One run only, so nothing but the held robot can make the launch fail.
    let text = std::fs::read_to_string(&scene).unwrap();
    let second = text
        .find("        Platform(\n            name: \"traditional\"")
        .unwrap();
    let end = second + text[second..].find("        ),\n").unwrap() + "        ),\n".len();
    std::fs::write(&scene, format!("{}{}", &text[..second], &text[end..])).unwrap();
    let out = scene.parent().unwrap().join("out");
    let launch = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args(["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let o = launch.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a held run passed as a success:\n{stderr}");
    assert!(
        stderr.contains("process `sim` held the robot: fault at t =") && stderr.contains("drive unit"),
        "{stderr}"
    );
    // The controller knew: it froze with the backend (its own fault names the holder) instead
    // of integrating d̂ and its path against a robot that did not move; its record ends there.
    assert!(stderr.contains("controller `new`: fault at t ="), "{stderr}");
    assert!(stderr.contains("process `sim` holds the robot: drive unit"), "{stderr}");
    let csv = std::fs::read_to_string(out.join("new.csv")).unwrap();
    let last = csv.lines().last().unwrap();
    let t: f64 = last.split(',').next().unwrap().parse().unwrap();
    let d_hat: f64 = last.rsplit(',').next().unwrap().parse().unwrap();
    assert!(
        t < 1.9,
        "the controller's record ran on to t = {t} s while the robot was held"
    );
    assert!(d_hat.abs() < 0.1, "d̂ wound up to {d_hat} m");
}

#[test]
fn emulate_refuses_a_scene_without_hardware() {
    let o = ferroclimb(&["emulate", "drives", "scenes/paper_platform.ron"]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        "error: the scene's backend is Model(...), not Hardware(...); nothing to emulate"
    );
}

/// A wheel drive's measured speed, read over Modbus beside the adapter.
fn wheel_speed(addr: &str) -> f64 {
    use ferroclimb::{
        hardware::bus::{Bus, Exchange},
        register_map as map,
        scene::schema::hardware::{Hardware, ModbusLink},
    };
    let loaded = ferroclimb::load(root().join("scenes/paper_platform_hw.ron")).unwrap();
    let hw = loaded.scene.backend.get::<Hardware>().expect("a hardware scene");
    let set = hw.drives().unwrap();
    let link = ModbusLink::Tcp {
        address: addr.to_string(),
        connections: Default::default(),
    };
    let mut bus = Bus::open(
        &link,
        1,
        std::time::Duration::from_millis(200),
        std::time::Duration::ZERO,
    )
    .unwrap();
    let ex = Exchange {
        unit: set.wheels[2].unit,
        writes: vec![],
        reads: map::drive_reads(&set.wheel_drive),
        ..Default::default()
    };
    let back = bus.exchange(&[ex]).remove(0).unwrap();
    map::decode(
        &set.wheel_drive.actual,
        back.field(&set.wheel_drive.actual).unwrap(),
        false,
    )
}

#[test]
fn a_killed_controller_trips_the_adapters_watchdog_and_the_wheels_stop() {
    let (mut emu, addr) = emulator();
    let (_dir, scene) = scene_file("hw-watchdog", &addr, 4.0, 50);
    let dir = scene.parent().unwrap().to_path_buf();
    let prefix = format!("test/{}/hw-watchdog", std::process::id());
    let start = |role: &str| {
        Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
            .args([
                "process",
                role,
                scene.to_str().unwrap(),
                "--run",
                "new",
                "--prefix",
                &prefix,
            ])
            .args(["--out", dir.join("out").to_str().unwrap()])
            .current_dir(root())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut ctrl = start("ctrl");
    let adapter = start("sim");
    // Wait until the wheels turn (the processes start in a few hundred ms).
    let mut turning = 0.0;
    for _ in 0..60 {
        std::thread::sleep(std::time::Duration::from_millis(50));
        turning = wheel_speed(&addr);
        if turning.abs() > 1.0 {
            break;
        }
    }
    ctrl.kill().unwrap();
    let _ = ctrl.wait();
    let o = adapter.wait_with_output().unwrap();
    let stopped = wheel_speed(&addr);
    let _ = emu.kill();
    let _ = emu.wait();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("watchdog: no fresh command for 50 ticks"), "{stderr}");
    assert!(turning.abs() > 1.0, "the wheels turned: {turning}");
    assert!(stopped.abs() < 1e-3, "the wheels stopped: {stopped}");
}

#[test]
fn emulate_refuses_a_serial_link_and_says_what_it_serves() {
    let dir = temp("hw-serial");
    std::fs::create_dir_all(&dir).unwrap();
    let parts = root().join("scenes/parts");
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_hw.ron"))
        .unwrap()
        .replace(
            "Tcp(address: \"127.0.0.1:5502\", connections: PerUnit)",
            "Rtu(device: \"/dev/ttyUSB0\", baud: 115200)",
        )
        .replace("\"parts/", &format!("\"{}/", parts.display()));
    let scene = dir.join("serial.ron");
    std::fs::write(&scene, text).unwrap();
    let o = ferroclimb(&["emulate", "drives", scene.to_str().unwrap()]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        "error: the scene's link is the serial port /dev/ttyUSB0; the emulator serves Modbus TCP and RTU over TCP (use link: RtuOverTcp(...) to emulate RTU framing)"
    );
}

#[test]
fn emulate_on_a_port_in_use_says_which_and_why() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let o = ferroclimb(&["emulate", "drives", "scenes/paper_platform_hw.ron", "--bind", &addr]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.trim().starts_with(&format!("error: cannot serve on {addr}: ")) && err.contains("in use"),
        "{err}"
    );
}
