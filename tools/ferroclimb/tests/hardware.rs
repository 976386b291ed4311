//! `ferroclimb emulate drives` and the hardware adapter as a process of `ferroclimb launch`,
//! over loopback Modbus TCP on the wall clock.

mod common;

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
};

use common::{ferroclimb, root, temp};

/// The emulator of the hardware scene on a free port; returns it and its address.
fn emulator() -> (std::process::Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args([
            "emulate",
            "drives",
            "scenes/paper_platform_hw.ron",
            "--bind",
            "127.0.0.1:0",
        ])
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
    (child, addr)
}

#[test]
fn launch_runs_the_controller_against_the_emulated_drives() {
    let (mut emu, addr) = emulator();
    let dir = temp("hw-launch");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_hw.ron")).unwrap();
    let parts = root().join("scenes/parts");
    // A debug build on two cores: allow 50 ms without a command before the watchdog trips.
    let text = text
        .replace("127.0.0.1:5502", &addr)
        .replace("\"parts/", &format!("\"{}/", parts.display()))
        .replace("duration: 10.0", "duration: 1.5")
        .replace(
            "run: Run(",
            "deployment: Deployment(watchdog_ticks: 50),\n    run: Run(",
        );
    let scene = dir.join("hw.ron");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let _ = emu.kill();
    let _ = emu.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("new.csv")).unwrap();
    // On the wall clock the controller may skip a tick to follow the newest state.
    let rows = csv.lines().count() - 1;
    assert!((1400..=1500).contains(&rows), "{rows} rows");
    // The same columns as a simulated run.
    assert_eq!(
        csv.lines().next(),
        Some("t,x,y,theta,x_d,y_d,theta_d,x_e,y_e,theta_e,s1,s2,v,omega,d_hat")
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("new ") && stdout.contains("traditional "), "{stdout}");
}

#[test]
fn emulate_refuses_a_scene_without_hardware() {
    let o = ferroclimb(&["emulate", "drives", "scenes/paper_platform.ron"]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        "error: the scene's backend is not Hardware(...); nothing to emulate"
    );
}
