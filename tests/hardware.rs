//! The hardware backend against the emulated drive set over loopback Modbus TCP: a whole run,
//! a drive that stops answering, exception answers, a drive's own fault, reconnection. The
//! runs are on the wall clock, so they take the time they simulate.

mod common;

use std::time::{Duration, Instant};

use common::{root, scene_dir};
use ferroclimb::scene::schema::{Part, hardware::DriveSet};
use ferroclimb::{prelude::*, scene::LoadedScene};
use ferroclimb_emulator::{Emulator, EmulatorFaults};

/// The hardware scene with one controller, `duration` s, served by a fresh emulator on a
/// free port (`connections` is `Shared` or `PerUnit`).
/// The hardware scene against emulated drives on a free port. The test's thread runs the
/// adapter's wall-clock tick, so it asks for real-time scheduling as a deployment's drive
/// adapter would (granted to root, as in CI): on a loaded machine a tick at the default
/// policy can wait longer than the drives' communication timeout.
fn hardware_scene(test: &str, duration: f64, connections: &str) -> (LoadedScene, Emulator) {
    ferroclimb_realtime::try_fifo_this_thread(test);
    let dir = scene_dir(test);
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_hw.ron")).unwrap();
    let path = dir.join("scene.ron");
    std::fs::write(&path, &text).unwrap();
    let loaded = ferroclimb::load(&path).unwrap();
    let (drives, robot, _, framing) = ferroclimb_emulator::from_scene(&loaded.scene).unwrap();
    let emulator = Emulator::start(&drives, robot, "127.0.0.1:0".parse().unwrap(), framing).unwrap();
    let text = text
        .replace("127.0.0.1:5502", &emulator.addr().to_string())
        .replace("connections: PerUnit", &format!("connections: {connections}"))
        .replace("duration: 10.0", &format!("duration: {duration}"));
    std::fs::write(&path, text).unwrap();
    let mut loaded = ferroclimb::load(&path).unwrap();
    loaded.scene.controllers.truncate(1);
    // The emulated drives share the machine's two cores with the other tests and can stall
    // for tens of ms, which real drives do not: a silence budget to match (the test of the
    // 30 ms bound sets it back).
    drives_mut(&mut loaded).safe_within_ms = 150;
    (loaded, emulator)
}

fn simulation(loaded: &LoadedScene) -> Simulation {
    Simulation::new(&loaded.scene, &loaded.scene.controllers[0]).unwrap()
}

fn fault_text(sim: &Simulation) -> Option<String> {
    sim.world().resource::<Safety>().fault().map(|f| f.cause.to_string())
}

#[test]
fn a_run_against_the_emulated_drives_tracks_the_reference() {
    let (loaded, emulator) = hardware_scene("hw-run", 4.0, "PerUnit");
    let run = simulation(&loaded).run();
    assert!(run.fault.is_none(), "no fault: {:?}", run.fault);
    assert_eq!(run.platform.len(), 4000);
    let (first, last) = (run.platform.first().unwrap(), run.platform.last().unwrap());
    // Converged from an error of about 1 to a few cm. On the wall clock a stalled machine
    // shows in the error (the drives integrate a late command for longer, and the controller
    // takes it out again): the last tick's x error was 0.034 m once with two busy loops and a
    // clippy build beside the whole suite, and 0.093 m once on an otherwise idle machine (the
    // VM's own stall near the end). So the median over the last 0.5 s, which one stall does
    // not move.
    let tail = &run.platform[run.platform.len() - 500..];
    for (i, e0) in first.error.iter().enumerate() {
        let mut errors: Vec<f64> = tail.iter().map(|p| p.error[i].abs()).collect();
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(
            median < 0.05 && median < e0.abs() / 10.0,
            "error {i}: {e0} at the start, median |e| {median} over the last 0.5 s (last {})",
            last.error[i]
        );
    }
    // The pose the controller saw is the emulator's true pose behind the localiser's answer
    // (no noise in the scene), to the registers' µm resolution and one tick of motion
    // (≤ 1.5 mm at 1.5 m/s: the run's end may read once more), however late the machine ran.
    let truth = emulator.truth();
    let at = truth.localised.expect("the localiser answered");
    let seen = last.pose;
    assert!(
        (at.x - seen[0]).abs() < 3e-3 && (at.y - seen[1]).abs() < 3e-3,
        "seen {seen:?}, true at the localiser's answer {at:?}"
    );
    // The run's end left the drives disabled and still.
    std::thread::sleep(Duration::from_millis(100));
    let speeds = emulator.truth().wheel_speeds;
    assert!(speeds.iter().all(|w| w.abs() < 1e-3), "{speeds:?}");
}

#[test]
fn a_shared_connection_runs_too() {
    let (loaded, _emulator) = hardware_scene("hw-shared", 1.0, "Shared");
    let run = simulation(&loaded).run();
    assert!(run.fault.is_none(), "no fault: {:?}", run.fault);
    assert_eq!(run.platform.len(), 1000);
}

/// Steps until a fault latches and returns its text; `what` is the failure if none has
/// within 5 s of wall time.
fn first_fault(sim: &mut Simulation, what: &str) -> String {
    let start = Instant::now();
    loop {
        sim.step();
        if let Some(f) = fault_text(sim) {
            return f;
        }
        assert!(start.elapsed() < Duration::from_secs(5), "{what}");
    }
}

/// Steps `n` ticks.
fn steps(sim: &mut Simulation, n: usize) {
    for _ in 0..n {
        sim.step();
    }
}

#[test]
fn a_drive_that_stops_answering_latches_a_fault_naming_it_and_the_rest_hold_safe() {
    let (loaded, emulator) = hardware_scene("hw-silent", 3.0, "PerUnit");
    let mut sim = simulation(&loaded);
    steps(&mut sim, 500);
    assert_eq!(fault_text(&sim), None);
    assert!(
        emulator.truth().wheel_speeds.iter().any(|w| w.abs() > 1.0),
        "the wheels turn"
    );
    emulator.set_faults(EmulatorFaults {
        silent: [3].into(),
        ..Default::default()
    });
    emulator.record_writes();
    steps(&mut sim, 10);
    // Whichever comes first, the silence budget or the ticks in a row without an answer.
    let fault = fault_text(&sim).unwrap_or_default();
    assert!(
        fault.starts_with("drive unit 3 (Middle Left wheel): ") && fault.contains("no answer"),
        "{fault}"
    );
    let asked = emulator.unanswered(3);
    steps(&mut sim, 300);
    // Held, the silent unit is asked only every reconnect_ms (200 ms): its timeouts do not
    // stretch the ticks in which the others get the safe state. Asked every tick, it was
    // asked 300 times here.
    let asked = emulator.unanswered(3) - asked;
    assert!(asked <= 10, "the silent unit was asked {asked} times in 300 held ticks");
    // Every drive still answering was told to stop (wheels) or hold (legs), and nothing else
    // was written after the fault: the safe state, not a replay. A unit whose connection was
    // reopened (a timeout on a loaded machine drops it) is enabled again before any target,
    // which with a zero target holds the wheel rather than letting it run free.
    let writes = emulator.writes();
    let after: Vec<_> = writes.iter().skip_while(|w| w.2 != [0]).collect();
    assert!(!after.is_empty());
    for (unit, address, words) in after {
        match (unit, address) {
            (1..=6, 1) => assert_eq!(words, &[0], "unit {unit} speed"),
            (7..=9, 1) => assert_eq!(words, &[0, 0], "unit {unit} leg target"),
            (1..=9, 0) => assert_eq!(words, &[15], "unit {unit}: only the enable word after a reconnect"),
            _ => panic!("unexpected write {unit} {address} {words:?}"),
        }
    }
    let truth = emulator.truth();
    // The silent drive stopped on its own bus timeout, the others on command.
    assert!(
        truth.wheel_speeds.iter().all(|w| w.abs() < 1e-3),
        "{:?}",
        truth.wheel_speeds
    );
    let world = sim.world_mut();
    assert!(world.query::<&WheelSpeedCommand>().iter(world).all(|c| c.0 == 0.0));
}

#[test]
fn a_drive_slow_to_report_enabled_is_waited_for_and_one_that_never_does_is_a_fault() {
    // 20 ms from the enable word to "enabled" (a drive stepping through its state machine) is
    // many ticks, and no fault: the budget is enable_within_ms (100 ms), not max_missed ticks.
    let (loaded, emulator) = hardware_scene("hw-slow-enable", 3.0, "PerUnit");
    emulator.set_faults(EmulatorFaults {
        slow_enable: [(2, Duration::from_millis(20))].into(),
        ..Default::default()
    });
    let mut sim = simulation(&loaded);
    steps(&mut sim, 300);
    assert_eq!(fault_text(&sim), None);
    assert!(emulator.truth().wheel_speeds[1].abs() > 1.0, "the slow drive turns");
    drop(sim);
    // One that never reports enabled: a fault naming it, once the budget has passed since its
    // enable word, not before.
    emulator.set_faults(EmulatorFaults {
        slow_enable: [(2, Duration::MAX)].into(),
        ..Default::default()
    });
    std::thread::sleep(Duration::from_millis(150));
    emulator.record_writes();
    let mut sim = simulation(&loaded);
    let fault = first_fault(&mut sim, "no fault for a drive that never enabled");
    let seen = Instant::now();
    assert_eq!(
        fault,
        "drive unit 2 (Front Right wheel): did not report enabled within enable_within_ms 100 of its enable word"
    );
    let enabled_at = emulator
        .timed_writes()
        .iter()
        .find(|w| w.unit == 2 && w.address == 0 && w.words == [15])
        .expect("the enable word went out")
        .at;
    assert!(
        seen - enabled_at >= Duration::from_millis(100),
        "latched {} ms after the enable word",
        (seen - enabled_at).as_millis()
    );
}

#[test]
fn a_drive_that_disables_itself_mid_run_is_a_fault_naming_it() {
    let (loaded, emulator) = hardware_scene("hw-disabled", 2.0, "PerUnit");
    let mut sim = simulation(&loaded);
    steps(&mut sim, 100);
    assert_eq!(fault_text(&sim), None);
    emulator.set_faults(EmulatorFaults {
        disabled: [4].into(),
        ..Default::default()
    });
    let fault = first_fault(&mut sim, "no fault for a drive that disabled itself");
    assert_eq!(
        fault,
        "drive unit 4 (Middle Right wheel): disabled itself: not enabled for 3 ticks"
    );
}

/// Steps until `n` ticks in a row passed without a fault. This test's budget is the real 30 ms:
/// on a loaded machine the emulated drives (which, unlike real ones, share two cores with the
/// other tests' real-time processes) can miss it once before the fault under test is even set
/// (`drive unit 2 …: no answer for 55 ms` in one loaded run of the whole suite). Such a fault
/// is reset once the adapter could have reconnected (`reconnect_ms` 200 of the scene's drive
/// set) and the healthy phase starts again, at most three times; the measured phase afterwards
/// keeps the 30 ms bound.
fn healthy_for(sim: &mut Simulation, n: usize, what: &str) {
    let mut stalls = Vec::new();
    for _ in 0..4 {
        match (0..n).find_map(|_| {
            sim.step();
            fault_text(sim)
        }) {
            None => return,
            Some(f) => stalls.push(f),
        }
        steps(sim, 300);
        sim.world().resource::<Safety>().request_reset();
        // The adapter re-enables the drives on the first fresh command after the reset.
        steps(sim, 50);
    }
    panic!("{what}: no {n} healthy ticks in a row in four tries: {stalls:?}");
}

/// The loaded scene's drive set, to edit.
fn drives_mut(loaded: &mut LoadedScene) -> &mut DriveSet {
    let hw = loaded
        .scene
        .backend
        .get_mut::<ferroclimb::scene::schema::hardware::Hardware>()
        .expect("a hardware backend");
    match &mut hw.drives {
        Part::Inline(d) => d,
        Part::Include { .. } => panic!("the drive set is resolved on loading"),
    }
}

#[test]
fn a_silent_unit_stops_the_others_within_safe_within_ms_whatever_the_timeouts() {
    for connections in ["PerUnit", "Shared"] {
        let (mut loaded, emulator) = hardware_scene(&format!("hw-bounded-{connections}"), 5.0, connections);
        // Per-transaction timeouts that alone would take 5 × 100 ms to give up on the unit.
        let d = drives_mut(&mut loaded);
        (d.timeout_ms, d.max_missed, d.safe_within_ms) = (100, 5, 30);
        let limit = Duration::from_millis(d.safe_within_ms.into());
        let mut sim = simulation(&loaded);
        healthy_for(&mut sim, 300, connections);
        emulator.record_writes();
        let silent_at = Instant::now();
        emulator.set_faults(EmulatorFaults {
            silent: [3].into(),
            ..Default::default()
        });
        steps(&mut sim, 20);
        let fault = fault_text(&sim).unwrap_or_default();
        assert!(
            fault.starts_with("drive unit 3 (Middle Left wheel): no answer for "),
            "{connections}: {fault}"
        );
        let writes = emulator.timed_writes();
        for unit in [1, 2, 4, 5, 6] {
            let stop = writes
                .iter()
                .find(|w| w.unit == unit && w.address == 1 && w.words == [0] && w.at >= silent_at)
                .unwrap_or_else(|| panic!("{connections}: unit {unit} was never told to stop"));
            let took = stop.at - silent_at;
            assert!(
                took <= limit,
                "{connections}: unit {unit} stopped {} ms after unit 3 went silent; the limit is {} ms",
                took.as_millis(),
                limit.as_millis()
            );
        }
    }
}

#[test]
fn on_every_new_connection_the_enable_word_goes_out_before_any_target() {
    for connections in ["PerUnit", "Shared"] {
        let (loaded, emulator) = hardware_scene(&format!("hw-enable-{connections}"), 3.0, connections);
        emulator.record_writes();
        let mut sim = simulation(&loaded);
        steps(&mut sim, 200);
        // Unit 3 answers 30 ms late, past the 20 ms timeout: its connection is dropped (its
        // own) or the late answer lands in the next unit's transaction (shared), and the
        // adapter reconnects.
        emulator.set_faults(EmulatorFaults {
            late: [(3, Duration::from_millis(30))].into(),
            ..Default::default()
        });
        steps(&mut sim, 30);
        emulator.set_faults(EmulatorFaults::default());
        steps(&mut sim, 300);
        sim.world().resource::<Safety>().request_reset();
        steps(&mut sim, 100);
        let writes = emulator.timed_writes();
        let mut first = std::collections::BTreeMap::new();
        for w in &writes {
            first.entry((w.unit, w.connection)).or_insert(w);
        }
        let opened = writes.iter().map(|w| w.connection).max().unwrap_or(0);
        assert!(
            opened > 1,
            "{connections}: the adapter reconnected ({opened} connections)"
        );
        for ((unit, connection), w) in first {
            assert_eq!(
                (w.address, w.words.as_slice()),
                (0, &[15][..]),
                "{connections}: the first write to unit {unit} on connection {connection} is the enable word"
            );
        }
    }
}

#[test]
fn an_exception_answer_is_a_clear_fault() {
    let (loaded, emulator) = hardware_scene("hw-exception", 2.0, "PerUnit");
    let mut sim = simulation(&loaded);
    steps(&mut sim, 100);
    emulator.set_faults(EmulatorFaults {
        exception: [(8, ferroclimb::hardware::bus::ModbusException::IllegalDataAddress)].into(),
        ..Default::default()
    });
    steps(&mut sim, 5);
    assert_eq!(
        fault_text(&sim).as_deref(),
        Some("drive unit 8 (Middle lift leg): exception IllegalDataAddress (0x02) (3 ticks in a row)")
    );
}

#[test]
fn a_drive_that_answers_reads_but_refuses_writes_is_a_fault_too() {
    let (loaded, emulator) = hardware_scene("hw-refuse-writes", 2.0, "PerUnit");
    let mut sim = simulation(&loaded);
    steps(&mut sim, 100);
    emulator.set_faults(EmulatorFaults {
        refuse_writes: [4].into(),
        ..Default::default()
    });
    steps(&mut sim, 5);
    assert_eq!(
        fault_text(&sim).as_deref(),
        Some("drive unit 4 (Middle Right wheel): exception ServerDeviceFailure (0x04) (3 ticks in a row)")
    );
}

#[test]
fn a_drive_reporting_its_own_fault_stops_the_robot() {
    let (loaded, emulator) = hardware_scene("hw-drive-fault", 2.0, "PerUnit");
    let mut sim = simulation(&loaded);
    steps(&mut sim, 100);
    emulator.set_faults(EmulatorFaults {
        drive_fault: [(5, 0x2310)].into(),
        ..Default::default()
    });
    steps(&mut sim, 5);
    assert_eq!(
        fault_text(&sim).as_deref(),
        Some("drive unit 5 (Rear Left wheel): reports a fault (code 0x2310)")
    );
}

#[test]
fn the_adapter_reconnects_and_a_reset_resumes() {
    let (loaded, emulator) = hardware_scene("hw-reconnect", 3.0, "Shared");
    let addr = emulator.addr();
    let (drives, robot, _, framing) = ferroclimb_emulator::from_scene(&loaded.scene).unwrap();
    let mut sim = simulation(&loaded);
    steps(&mut sim, 100);
    drop(emulator);
    steps(&mut sim, 10);
    let fault = fault_text(&sim).expect("fault after the drives went away");
    assert!(fault.starts_with("drive unit "), "{fault}");
    // The drive set comes back on the same address; the adapter reconnects within its
    // reconnect interval (200 ms) and the fault stays latched until a reset.
    let emulator = Emulator::start(&drives, robot, addr, framing).unwrap();
    steps(&mut sim, 400);
    assert!(fault_text(&sim).is_some(), "latched until reset");
    sim.world().resource::<Safety>().request_reset();
    steps(&mut sim, 200);
    assert_eq!(fault_text(&sim), None);
    assert!(
        emulator.truth().wheel_speeds.iter().any(|w| w.abs() > 0.1),
        "the re-enabled drives turn: {:?}",
        emulator.truth().wheel_speeds
    );
}

#[test]
fn no_drives_at_the_address_is_a_clear_error() {
    let (mut loaded, emulator) = hardware_scene("hw-nobody", 1.0, "Shared");
    let addr = emulator.addr();
    drop(emulator);
    if let Some(hw) = loaded
        .scene
        .backend
        .get_mut::<ferroclimb::scene::schema::hardware::Hardware>()
    {
        hw.link = ferroclimb::scene::schema::hardware::ModbusLink::Tcp {
            address: addr.to_string(),
            connections: Default::default(),
        };
    }
    let err = Simulation::new(&loaded.scene, &loaded.scene.controllers[0])
        .err()
        .expect("no drives");
    assert!(
        err.to_string()
            .starts_with(&format!("hardware: cannot reach the drives at {addr} (Modbus TCP): ")),
        "{err}"
    );
}

#[test]
fn a_second_run_against_the_same_drives_starts_at_the_start_pose() {
    // As `launch` runs a scene's runs one after another against one drive set: the second
    // run's first reading must be the start pose, not where the first run left the robot
    // (which made the second controller's first command a set-point of 1e17 rad/s).
    let (loaded, _emulator) = hardware_scene("hw-twice", 0.5, "PerUnit");
    let first = simulation(&loaded).run();
    assert!(first.fault.is_none(), "{:?}", first.fault);
    let (start, end) = (first.platform[0].pose, first.platform.last().unwrap().pose);
    assert!(
        (end[0] - start[0]).hypot(end[1] - start[1]) > 0.1,
        "the first run moved: {end:?}"
    );
    // Between the runs the adapter has disabled the drives (as `launch`'s next process would
    // start only after this one ended).
    std::thread::sleep(Duration::from_millis(50));
    let second = simulation(&loaded).run();
    assert!(second.fault.is_none(), "{:?}", second.fault);
    let seen = second.platform[0].pose;
    assert!(
        (seen[0] - start[0]).abs() < 1e-3 && (seen[1] - start[1]).abs() < 1e-3,
        "the second run began at {seen:?}, not at the start {start:?}"
    );
}

/// The hardware scene with the welding power source on the bus as unit 11: its arc word at
/// holding register 0 (1 on, 0 off), its fault bit 0 of input register 1.
fn arc_scene(test: &str) -> (LoadedScene, Emulator) {
    use ferroclimb::scene::schema::hardware::{ArcFault, ArcOutput, Table};
    let arc = ArcOutput {
        unit: 11,
        address: 0,
        on: 1,
        off: 0,
        fault: Some(ArcFault {
            address: 1,
            table: Table::Input,
            bit: 0,
        }),
    };
    ferroclimb_realtime::try_fifo_this_thread(test);
    let (mut loaded, first) = hardware_scene(test, 3.0, "PerUnit");
    drop(first);
    let (mut drives, robot, _, framing) = ferroclimb_emulator::from_scene(&loaded.scene).unwrap();
    drives.arc = Some(arc.clone());
    let emulator = Emulator::start(&drives, robot, "127.0.0.1:0".parse().unwrap(), framing).unwrap();
    let hw = loaded
        .scene
        .backend
        .get_mut::<ferroclimb::scene::schema::hardware::Hardware>()
        .unwrap();
    if let ferroclimb::scene::schema::hardware::ModbusLink::Tcp { address, .. } = &mut hw.link {
        *address = emulator.addr().to_string();
    }
    drives_mut(&mut loaded).arc = Some(arc);
    (loaded, emulator)
}

/// Stands in for a weld controller: strikes (or puts out) the arc of this world.
fn set_arc(sim: &mut Simulation, on: bool) {
    let world = sim.world_mut();
    for mut a in world.query::<&mut ferroclimb::core::weld::ArcCommand>().iter_mut(world) {
        a.on = on;
    }
}

#[test]
fn the_arc_on_the_bus_burns_only_while_commanded_and_goes_out_in_the_safe_state() {
    let (loaded, emulator) = arc_scene("hw-arc");
    // A unit of the drive set that goes silent: the arc goes out with the wheels.
    let mut sim = simulation(&loaded);
    steps(&mut sim, 50);
    assert_eq!(emulator.truth().arc, Some(false), "the arc stays out until commanded");
    set_arc(&mut sim, true);
    steps(&mut sim, 20);
    assert_eq!(fault_text(&sim), None);
    assert_eq!(emulator.truth().arc, Some(true), "commanded, the arc burns");
    emulator.record_writes();
    emulator.set_faults(EmulatorFaults {
        silent: [3].into(),
        ..Default::default()
    });
    steps(&mut sim, 200);
    let fault = fault_text(&sim).unwrap_or_default();
    assert!(fault.starts_with("drive unit 3 (Middle Left wheel): "), "{fault}");
    assert_eq!(emulator.truth().arc, Some(false), "the safe state put the arc out");
    let arc_words: Vec<_> = emulator.writes().into_iter().filter(|w| w.0 == 11).collect();
    let first_off = arc_words.iter().position(|w| w.2 == [0]).expect("the arc was put out");
    assert!(
        arc_words[first_off..].iter().all(|w| w.2 == [0]),
        "never struck again while held: {arc_words:?}"
    );
    drop(sim);

    // The power source's own fault: named, and the robot holds with the arc out.
    emulator.set_faults(EmulatorFaults::default());
    let mut sim = simulation(&loaded);
    steps(&mut sim, 50);
    set_arc(&mut sim, true);
    steps(&mut sim, 20);
    assert_eq!(emulator.truth().arc, Some(true));
    emulator.set_faults(EmulatorFaults {
        drive_fault: [(11, 1)].into(),
        ..Default::default()
    });
    steps(&mut sim, 5);
    assert_eq!(
        fault_text(&sim).as_deref(),
        Some("drive unit 11 (arc): the power source reports a fault")
    );
    assert_eq!(emulator.truth().arc, Some(false));
    let world = sim.world_mut();
    assert!(world.query::<&WheelSpeedCommand>().iter(world).all(|c| c.0 == 0.0));
    emulator.set_faults(EmulatorFaults::default());
    set_arc(&mut sim, true);
    steps(&mut sim, 5);
    assert_eq!(emulator.truth().arc, Some(false), "a latched fault keeps it out");
    // The end of a run puts it out too.
    drop(sim);
    let mut sim = simulation(&loaded);
    steps(&mut sim, 20);
    set_arc(&mut sim, true);
    steps(&mut sim, 10);
    assert_eq!(emulator.truth().arc, Some(true));
    drop(sim);
    assert_eq!(emulator.truth().arc, Some(false), "the run's end put the arc out");
}
