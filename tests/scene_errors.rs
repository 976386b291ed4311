//! Bad scenes give one clear error naming file, line and column, what was found and what was
//! expected.

mod common;

use common::{edited_scene, position_of, scene_dir};
use ferroclimb::scene;

/// Loads the edited scene and returns the error text, with the temp folder stripped.
fn error_of(test: &str, from: &str, to: &str) -> (String, String) {
    let dir = scene_dir(test);
    let path = edited_scene(&dir, "scene.ron", from, to);
    let text = std::fs::read_to_string(&path).unwrap();
    let err = ferroclimb::load(&path)
        .expect_err("the scene must be refused")
        .to_string();
    let prefix = format!("{}/", dir.display());
    (err.replace(&prefix, ""), text)
}

/// Loads the paper scene with its shared robot (`parts/paper_robot.ron`) edited; returns the
/// error text (temp folder stripped) and the robot file's text as the robot's parameters make it.
fn robot_error_of(test: &str, from: &str, to: &str) -> (String, String) {
    let dir = scene_dir(test);
    let path = edited_scene(&dir, "scene.ron", "", "");
    let robot = common::edit_part(&dir, "paper_robot.ron", from, to);
    let err = ferroclimb::load(&path)
        .expect_err("the scene must be refused")
        .to_string();
    let prefix = format!("{}/", dir.display());
    (
        err.replace(&prefix, ""),
        robot.replace("${q2}", "0.0").replace("${q3}", "0.0"),
    )
}

#[test]
fn a_d_hat_range_that_excludes_d_hat0_is_refused_at_its_key() {
    let (err, text) = error_of(
        "d-hat-range",
        "d_hat0: 0.06,",
        "d_hat0: 0.06, d_hat_range: (-0.05, 0.05),",
    );
    let (l, c) = position_of(&text, "d_hat_range");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: controller `new`: d_hat_range (-0.05, 0.05) with d_hat0 0.06; expected lower < upper with d_hat0 between them"
        )
    );
}

#[test]
fn malformed_ron() {
    let (err, text) = error_of(
        "malformed",
        "gamma: 0.1,\n            d_hat0",
        "gamma: 0.1\n            d_hat0",
    );
    let (l, c) = position_of(&text, "d_hat0");
    assert_eq!(err, format!("scene.ron:{l}:{c}: expected comma, found `d_hat0:`"));
}

#[test]
fn unknown_key() {
    let (err, text) = error_of("unknown-key", "d_hat0: 0.06,", "d_hat0: 0.06, dhat_typo: 1.0,");
    let (l, c) = position_of(&text, "dhat_typo");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: Unexpected field named `dhat_typo` in `Platform`, expected one of `name`, `reference`, \
             `law_v`, `law_omega`, `gamma`, `d_hat0`, `adaptive_law`, `min_denominator`, `lateral_gain`, `d_hat_range`, \
             `position_limit`, \
             `crossing`, or `turning` instead"
        )
    );
}

#[test]
fn unknown_variant_in_an_included_part_names_the_parameter() {
    let (err, robot) = robot_error_of(
        "bad-param",
        "\"pair\": \"Front\", \"axle_x\": 0.30",
        "\"pair\": \"Centre\", \"axle_x\": 0.30",
    );
    let (l, c) = position_of(&robot, "\"wheel_pair.ron\"");
    let (sl, sc) = position_of(&common::paper_platform_text(), "\"parts/paper_robot.ron\"");
    let (pl, pc) = position_of(
        &std::fs::read_to_string("scenes/parts/wheel_pair.ron").unwrap(),
        "${pair}",
    );
    assert_eq!(
        err,
        format!(
            "parts/wheel_pair.ron:{pl}:{pc}: Unexpected variant named `Centre` in enum `Pair`, expected one of `Front`, \
             `Middle`, or `Rear` instead\n  note: in the value of parameter `pair`\n  note: included from \
             parts/paper_robot.ron:{l}:{c}\n  note: included from scene.ron:{sl}:{sc}"
        )
    );
}

#[test]
fn parameter_out_of_range() {
    let (err, text) = error_of("range", "a: 1.7,", "a: 0.7,");
    let (l, c) = position_of(&text, "0.7,");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: `a`: found 0.7, expected a finite number > 1")
    );
    let (err, text) = error_of(
        "range-b",
        "b: 0.5, alpha: 0.5),\n            law_omega",
        "b: 1.5, alpha: 0.5),\n            law_omega",
    );
    let (l, c) = position_of(&text, "1.5, alpha");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: `b`: found 1.5, expected a number with 0 < x < 1")
    );
}

#[test]
fn missing_include() {
    let (err, robot) = robot_error_of(
        "missing-include",
        "\"lift_leg.ron\", params: {\"pair\": \"Rear\"}",
        "\"lift_legs.ron\", params: {\"pair\": \"Rear\"}",
    );
    let (l, c) = position_of(&robot, "\"lift_legs.ron\"");
    assert!(
        err.starts_with(&format!("parts/paper_robot.ron:{l}:{c}: cannot read included file `"))
            && err.contains("parts/lift_legs.ron"),
        "{err}"
    );
}

#[test]
fn unused_include_parameter() {
    let (err, robot) = robot_error_of(
        "unused-param",
        "{\"pair\": \"Rear\"}",
        "{\"pair\": \"Rear\", \"stroke\": 0.2}",
    );
    let (l, c) = position_of(&robot, "\"lift_leg.ron\", params: {\"pair\": \"Rear\"");
    assert!(
        err.starts_with(&format!(
            "parts/paper_robot.ron:{l}:{c}: parameter `stroke` is given but `"
        )),
        "{err}"
    );
    assert!(
        err.contains("parts/lift_leg.ron` does not use it; it uses: pair"),
        "{err}"
    );
}

#[test]
fn non_finite_number() {
    for bad in ["NaN", "inf", "-inf"] {
        let (err, text) = error_of("non-finite", "gamma: 0.1,", &format!("gamma: {bad},"));
        let (l, c) = position_of(&text, &format!("{bad},"));
        assert_eq!(
            err,
            format!("scene.ron:{l}:{c}: `gamma`: found {bad}, expected a finite number > 0")
        );
    }
}

#[test]
fn dt_that_does_not_divide_the_duration() {
    let (err, text) = error_of("dt", "dt: 0.001,", "dt: 0.003,");
    let (l, c) = position_of(&text, "duration: 10.0");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: run.duration 10 s is 3333.3333333333335 steps of dt = 0.003 s; expected a whole number of steps"
        )
    );
}

#[test]
fn duplicated_wheel_pair() {
    let (err, robot) = robot_error_of(
        "dup-pair",
        "\"pair\": \"Rear\", \"axle_x\"",
        "\"pair\": \"Front\", \"axle_x\"",
    );
    let (l, c) = position_of(&robot, "wheel_pairs");
    assert_eq!(
        err,
        format!(
            "parts/paper_robot.ron:{l}:{c}: robot.wheel_pairs: pair Front is given 2 times; expected Front, Middle and Rear once each"
        )
    );
}

#[test]
fn sensor_rate_that_is_not_a_tick_divider() {
    let (err, robot) = robot_error_of("rate", "Lidar(rate_hz: 50.0", "Lidar(rate_hz: 30.0");
    let (l, c) = position_of(&robot, "sensors");
    assert_eq!(
        err,
        format!(
            "parts/paper_robot.ron:{l}:{c}: robot.sensors: rate 30 Hz with dt = 0.001 s; expected 1/dt divided by a whole number"
        )
    );
}

#[test]
fn a_robot_with_two_seam_cameras_is_refused_at_its_sensors() {
    let (err, robot) = robot_error_of(
        "two-cameras",
        "Lidar(rate_hz: 50.0",
        "SeamCamera(rate_hz: 25.0), SeamCamera(rate_hz: 25.0), Lidar(rate_hz: 50.0",
    );
    let (l, c) = position_of(&robot, "sensors");
    assert_eq!(
        err,
        format!(
            "parts/paper_robot.ron:{l}:{c}: robot.sensors: 2 SeamCameras; expected at most one (the weld reads one camera, and the camera topic carries one)"
        )
    );
}

#[test]
fn missing_scene_file() {
    let err = ferroclimb::load("no/such/scene.ron").unwrap_err().to_string();
    assert!(err.starts_with("no/such/scene.ron: cannot read the scene: "), "{err}");
}

#[test]
fn expanded_scene_reads_back_to_the_same_scene() {
    let loaded = ferroclimb::load("scenes/paper_platform.ron").unwrap();
    let text = scene::expand(&loaded.scene);
    assert!(
        text.contains("min_denominator: 0.001"),
        "defaults are written out:\n{text}"
    );
    assert!(!text.contains("Include("), "includes are inlined:\n{text}");
    let again = ferroclimb::Registry::paper()
        .load_str(std::path::Path::new("expanded.ron"), &text)
        .unwrap();
    assert_eq!(again.scene, loaded.scene);
}

/// The paper scene with a deployment section appended after its run.
fn deployment_error_of(test: &str, deployment: &str) -> (String, String) {
    error_of(
        test,
        "output: \"out/paper_platform\"),",
        &format!("output: \"out/paper_platform\"),\n    deployment: {deployment},"),
    )
}

#[test]
fn a_deployment_without_a_controller_is_refused_at_its_processes() {
    let (err, text) = deployment_error_of(
        "no-controller",
        "Deployment(processes: [Process(name: \"sim\", plugins: [Backend]), Process(name: \"log\", plugins: [Logger])])",
    );
    let (l, c) = position_of(&text, "processes");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: deployment.processes run Controller 0 times; expected once")
    );
}

#[test]
fn a_deployment_with_backend_and_controller_in_one_process_is_refused() {
    let (err, _) = deployment_error_of(
        "one-process",
        "Deployment(processes: [Process(name: \"all\", plugins: [Backend, Controller])])",
    );
    assert!(
        err.ends_with(
            "deployment.processes: `all` runs Backend and Controller together; expected them in different processes \
             (`ferroclimb run` runs both in one)"
        ),
        "{err}"
    );
}

#[test]
fn a_deployment_names_each_process_once_and_its_watchdog_waits_a_tick_or_more() {
    let (err, _) = deployment_error_of(
        "twice",
        "Deployment(processes: [Process(name: \"a\", plugins: [Backend]), Process(name: \"a\", plugins: [Controller])])",
    );
    assert!(
        err.ends_with("deployment.processes: `a` is named twice; expected unique names"),
        "{err}"
    );
    let (err, text) = deployment_error_of("watchdog", "Deployment(clock: WallClock, watchdog_ticks: 0)");
    let (l, c) = position_of(&text, "watchdog_ticks");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: deployment.watchdog_ticks is 0; expected 1 or more ticks")
    );
    let (err, text) = deployment_error_of("clock", "Deployment(clock: Realtime)");
    let (l, c) = position_of(&text, "Realtime");
    assert!(err.starts_with(&format!("scene.ron:{l}:{c}: ")), "{err}");
    assert!(err.contains("`Lockstep`") && err.contains("`WallClock`"), "{err}");
}

#[test]
fn a_zenoh_link_is_set_with_its_process_on_tcp_and_beyond_loopback_only_with_auth() {
    let procs = "processes: [Process(name: \"ctrl\", plugins: [Controller]), Process(name: \"sim\", plugins: [Backend]), Process(name: \"link\", plugins: [Zenoh])]";
    let (err, text) = deployment_error_of("zenoh-missing", &format!("Deployment({procs})"));
    let (l, c) = position_of(&text, "processes");
    assert!(
        err.starts_with(&format!(
            "scene.ron:{l}:{c}: deployment.processes run Zenoh but the deployment has no `zenoh: Zenoh(...)` section"
        )),
        "{err}"
    );
    let (err, text) = deployment_error_of(
        "zenoh-open",
        &format!("Deployment({procs}, zenoh: Zenoh(listen: [\"tcp/0.0.0.0:7447\"]))"),
    );
    let (l, c) = position_of(&text, "listen");
    assert!(err.starts_with(&format!("scene.ron:{l}:{c}: ")), "{err}");
    assert!(err.contains("beyond loopback, without `auth`"), "{err}");
    let (err, _) = deployment_error_of(
        "zenoh-udp",
        &format!("Deployment({procs}, zenoh: Zenoh(connect: [\"udp/10.0.0.2:7447\"]))"),
    );
    assert!(
        err.contains("zenoh connect endpoint `udp/10.0.0.2:7447`; expected `tcp/<address>:<port>`"),
        "{err}"
    );
    let (err, _) = deployment_error_of(
        "zenoh-alone",
        "Deployment(processes: [Process(name: \"ctrl\", plugins: [Controller, Zenoh]), Process(name: \"sim\", plugins: [Backend])], zenoh: Zenoh())",
    );
    assert!(
        err.contains("runs Zenoh with [Controller, Zenoh]; expected the Zenoh link alone"),
        "{err}"
    );
    let (err, text) = deployment_error_of("zenoh-unused", "Deployment(zenoh: Zenoh())");
    let (l, c) = position_of(&text, "zenoh");
    assert!(
        err.starts_with(&format!(
            "scene.ron:{l}:{c}: deployment.zenoh is set but no process runs it"
        )),
        "{err}"
    );
}

#[test]
fn every_scene_in_the_repository_checks() {
    let mut checked = 0;
    for entry in std::fs::read_dir(common::root().join("scenes")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            ferroclimb::load(&path).unwrap_or_else(|e| panic!("{e}"));
            checked += 1;
        }
    }
    assert!(checked >= 7, "{checked} scenes");
}

/// The wall-seam scene with `from` replaced by `to`; the error text, temp folder stripped.
fn wall_seam_error_of(test: &str, from: &str, to: &str) -> (String, String) {
    scene_error_of("wall_seam.ron", test, from, to)
}

/// The error of `scenes/<file>` with `from` replaced by `to`, and the edited text.
fn scene_error_of(file: &str, test: &str, from: &str, to: &str) -> (String, String) {
    let dir = scene_dir(test);
    let text = std::fs::read_to_string(common::root().join("scenes").join(file)).unwrap();
    assert!(text.contains(from), "{file} has no `{from}`");
    let edited = text.replacen(from, to, 1);
    let path = dir.join("scene.ron");
    std::fs::write(&path, &edited).unwrap();
    let err = ferroclimb::load(&path)
        .expect_err("the scene must be refused")
        .to_string();
    (err.replace(&format!("{}/", dir.display()), ""), edited)
}

#[test]
fn an_unknown_arm_model_is_refused_naming_the_two_there_are() {
    let (err, text) = scene_error_of("weld_wall.ron", "arm-model", "arm: Articulated,", "arm: Rigid,");
    let (l, c) = position_of(&text, "Rigid");
    assert!(
        err.starts_with(&format!("scene.ron:{l}:{c}: "))
            && err.contains("`Rigid`")
            && err.contains("`Multibody`")
            && err.contains("`Articulated`"),
        "{err}"
    );
}

#[test]
fn physics_settings_are_checked_against_the_backend_and_the_robot() {
    let (err, text) = wall_seam_error_of("obstacles-model", "backend: Rapier(),", "backend: Model(),");
    let (l, c) = position_of(&text, "obstacles");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: world.obstacles are set but the Model backend has no geometry; expected a backend that simulates it, e.g. Rapier(...)"
        )
    );
    let (err, text) = wall_seam_error_of(
        "cylinder",
        "surface: Plane(normal: (0.0, 0.0, 1.0)),",
        "surface: Cylinder(radius: 3.0),",
    );
    let (l, c) = position_of(&text, "obstacles");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: world.obstacles are set on a Cylinder hull; obstacles stand on Plane surfaces only (curved seams are not built)"
        )
    );
    let (err, text) = scene_error_of(
        "tank_hull.ron",
        "cylinder-gravity",
        "gravity: (0.0, 0.0, -9.81),",
        "gravity: (0.0, -9.81, 0.0),",
    );
    let (l, c) = position_of(&text, "gravity: (");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: world.gravity (0, -9.81, 0) is not along the Cylinder hull's axis (world z); expected (0.0, 0.0, g): a vertical tank"
        )
    );
    let (err, text) = scene_error_of(
        "tank_hull.ron",
        "cylinder-crossing",
        "adaptive_law: Derived,",
        "adaptive_law: Derived, crossing: Crossing(creep_speed: 0.03),",
    );
    let (l, c) = position_of(&text, "crossing: Crossing");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: controller `new` has a crossing on a Cylinder hull, where its legs follow the hull's curvature; obstacles stand on Plane surfaces only"
        )
    );
    let (err, _) = wall_seam_error_of(
        "lift-height",
        "crossing: Crossing(creep_speed: 0.03),",
        "crossing: Crossing(creep_speed: 0.03, lift_height: 0.2),",
    );
    assert!(
        err.ends_with("controller `new`: crossing lift_height 0.2 m is more than the legs' stroke 0.1 m"),
        "{err}"
    );
}

#[test]
fn a_preset_path_faster_than_the_robot_is_refused() {
    let dir = scene_dir("preset-speed");
    let text = std::fs::read_to_string(common::root().join("scenes/paper_paths.ron")).unwrap();
    let edited = text.replacen("speed_mm_min: 700.0", "speed_mm_min: 2400.0", 1);
    let path = dir.join("scene.ron");
    std::fs::write(&path, &edited).unwrap();
    let err = ferroclimb::load(&path).expect_err("refused").to_string();
    let (l, c) = position_of(&edited, "speed_mm_min");
    assert_eq!(
        err.replace(&format!("{}/", dir.display()), ""),
        format!(
            "scene.ron:{l}:{c}: controller `new_path1`: speed 2400 mm/min; expected at most the robot's 1800 mm/min"
        )
    );
}

/// The hardware scene with `from` replaced by `to` in its drive set (`parts/paper_drives.ron`)
/// or, with `in_scene`, in the scene; the error text with the temp folder stripped.
fn hardware_error_of(test: &str, in_scene: bool, from: &str, to: &str) -> String {
    let dir = scene_dir(test);
    let mut text = std::fs::read_to_string(common::root().join("scenes/paper_platform_hw.ron")).unwrap();
    if in_scene {
        assert!(text.contains(from), "the hardware scene has no `{from}`");
        text = text.replacen(from, to, 1);
    } else {
        common::edit_part(&dir, "paper_drives.ron", from, to);
    }
    let path = dir.join("scene.ron");
    std::fs::write(&path, text).unwrap();
    let err = ferroclimb::load(&path)
        .expect_err("the scene must be refused")
        .to_string();
    err.replace(&format!("{}/", dir.display()), "")
}

#[test]
fn a_drive_unit_used_twice_points_into_the_drive_file() {
    let err = hardware_error_of(
        "hw-unit-twice",
        false,
        "Wheel(pair: Middle, side: Left, unit: 3)",
        "Wheel(pair: Middle, side: Left, unit: 2)",
    );
    let text = std::fs::read_to_string(common::root().join("scenes/parts/paper_drives.ron")).unwrap();
    let (l, c) = position_of(&text, "wheels:");
    assert_eq!(
        err,
        format!(
            "parts/paper_drives.ron:{l}:{c}: drives: unit 2 is used twice (the Middle Left wheel); expected one unit per device"
        )
    );
}

#[test]
fn an_arc_on_a_drives_unit_or_with_one_word_for_on_and_off_is_refused() {
    let emulation = "    emulation: Emulation(";
    let err = hardware_error_of(
        "hw-arc-unit",
        false,
        emulation,
        &format!("    arc: ArcOutput(unit: 3, address: 0, on: 1, off: 0),\n{emulation}"),
    );
    assert!(
        err.contains("drives: unit 3 is used twice (the arc); expected one unit per device"),
        "{err}"
    );
    let err = hardware_error_of(
        "hw-arc-words",
        false,
        emulation,
        &format!("    arc: ArcOutput(unit: 11, address: 0, on: 1, off: 1),\n{emulation}"),
    );
    assert!(
        err.contains("drives: the arc's on and off words are both 0x0001; expected two different words"),
        "{err}"
    );
    let err = hardware_error_of(
        "hw-arc-fault",
        false,
        emulation,
        &format!(
            "    arc: ArcOutput(unit: 11, address: 0, on: 1, off: 0, fault: ArcFault(address: 0, bit: 0)),\n{emulation}"
        ),
    );
    assert!(
        err.contains("the arc's fault is read from holding register 0x0000"),
        "{err}"
    );
}

#[test]
fn a_wheel_without_a_drive_is_refused() {
    let err = hardware_error_of(
        "hw-no-drive",
        false,
        "        Wheel(pair: Rear, side: Right, unit: 6, invert: true),\n",
        "",
    );
    assert!(
        err.ends_with("drives: the Rear Right wheel has no drive; expected one unit per wheel"),
        "{err}"
    );
}

#[test]
fn hardware_in_lockstep_is_refused() {
    let err = hardware_error_of(
        "hw-lockstep",
        true,
        "run: Run(",
        "deployment: Deployment(clock: Lockstep),\n    run: Run(",
    );
    assert!(
        err.ends_with(
            "deployment.clock is Lockstep but the backend is Hardware; drives do not wait for a controller, expected WallClock (or no clock)"
        ),
        "{err}"
    );
}

#[test]
fn a_link_address_that_is_not_ip_and_port_is_refused() {
    let err = hardware_error_of("hw-address", true, "127.0.0.1:5502", "drives.local");
    let text = std::fs::read_to_string(common::root().join("scenes/paper_platform_hw.ron")).unwrap();
    let (l, c) = position_of(&text, "address:");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: backend: link address `drives.local`; expected an IP address and port, e.g. `127.0.0.1:5502`"
        )
    );
}

#[test]
fn a_scene_of_another_format_is_refused_at_its_format_key_before_its_keys_are_read() {
    // A future format may spell keys differently: the format is what is reported.
    let (err, text) = error_of(
        "format",
        "    name: \"paper_platform\",",
        "    format: 2,\n    name: \"paper_platform\",\n    renamed_key: 1,",
    );
    let (l, c) = position_of(&text, "format");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: scene format 2; this ferroclimb reads format 1 (`ferroclimb scene expand` prints a scene in it)"
        )
    );
    // The current format, written out, is read like an unset one.
    let dir = common::scene_dir("format-1");
    let path = edited_scene(
        &dir,
        "scene.ron",
        "    name: \"paper_platform\",",
        "    format: 1,\n    name: \"paper_platform\",",
    );
    assert_eq!(ferroclimb::load(&path).unwrap().scene.format, 1);
}

#[test]
fn an_unknown_kind_lists_the_registered_ones_in_each_slot() {
    let (err, text) = error_of("unknown-backend", "backend: Model(),", "backend: Modle(),");
    let (l, c) = position_of(&text, "Modle");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: unknown backend kind `Modle`; registered: `Hardware`, `Model`, `Rapier`")
    );
    let (err, text) = error_of(
        "unknown-sensor",
        "backend: Model(),",
        "backend: Model(),\n    sensors: [Odometry()],",
    );
    let (l, c) = position_of(&text, "Odometry");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: unknown sensor kind `Odometry`; registered: `SeamDetector`")
    );
}

#[test]
fn a_watchdog_in_time_under_three_periods_is_refused_at_its_key() {
    // dt 0.001 s: the backend checks once a period and keeps two for the safe state.
    let (err, text) = deployment_error_of("watchdog-short", "Deployment(clock: WallClock, watchdog: Millis(2))");
    let (l, c) = position_of(&text, "watchdog");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: deployment.watchdog is Millis(2), under three control periods (3 ms at dt 0.001 s); expected at least that"
        )
    );
    let (err, _) = deployment_error_of(
        "watchdog-three",
        "Deployment(clock: WallClock, watchdog: Millis(3), processes: [])",
    );
    assert!(!err.contains("watchdog"), "three periods are enough: {err}");
}

#[test]
fn a_watchdog_given_twice_or_a_priority_out_of_range_is_refused_at_its_key() {
    let (err, text) = deployment_error_of(
        "watchdog-twice",
        "Deployment(clock: WallClock, watchdog: Millis(20), watchdog_ticks: 5)",
    );
    let (l, c) = position_of(&text, "watchdog_ticks");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: deployment.watchdog_ticks is set with watchdog; expected one of them (watchdog_ticks: N is watchdog: Ticks(N))"
        )
    );
    let (err, _) = deployment_error_of(
        "priority",
        "Deployment(clock: WallClock, processes: [Process(name: \"log\", plugins: [Logger]), Process(name: \"ctrl\", plugins: [Controller]), Process(name: \"sim\", plugins: [Backend], realtime: Realtime(policy: Fifo(priority: 120)))])",
    );
    assert!(
        err.contains("deployment.processes: `sim` asks for real-time priority 120; expected 1 to 99"),
        "{err}"
    );
}

#[test]
fn a_log_split_of_zero_seconds_is_refused_at_its_key() {
    let (err, text) = deployment_error_of("log-split", "Deployment(log: Log(split_every_s: 0))");
    let (l, c) = position_of(&text, "split_every_s");
    assert_eq!(
        err,
        format!("scene.ron:{l}:{c}: deployment.log.split_every_s is 0; expected 1 s or more, or unset for one file")
    );
}

#[test]
fn a_safe_state_budget_under_three_ticks_is_refused_in_the_drive_file() {
    let err = hardware_error_of("hw-budget", false, "safe_within_ms: 30,", "safe_within_ms: 2,");
    let text = std::fs::read_to_string(common::root().join("scenes/parts/paper_drives.ron")).unwrap();
    let (l, c) = position_of(&text, "safe_within_ms:");
    assert_eq!(
        err,
        format!(
            "parts/paper_drives.ron:{l}:{c}: drives: safe_within_ms 2 is 2.0 ticks of dt = 0.001 s; expected at least 3 ticks"
        )
    );
}

#[test]
fn an_enable_budget_under_three_ticks_is_refused_in_the_drive_file() {
    let err = hardware_error_of(
        "hw-enable-budget",
        false,
        "enable_within_ms: 100,",
        "enable_within_ms: 1,",
    );
    let text = std::fs::read_to_string(common::root().join("scenes/parts/paper_drives.ron")).unwrap();
    let (l, c) = position_of(&text, "enable_within_ms:");
    assert_eq!(
        err,
        format!(
            "parts/paper_drives.ron:{l}:{c}: drives: enable_within_ms 1 is 1.0 ticks of dt = 0.001 s; expected at least 3 ticks"
        )
    );
}

#[test]
fn a_restart_policy_is_for_a_wall_clock_controller_only() {
    let (err, _) = deployment_error_of(
        "restart-lockstep",
        "Deployment(processes: [Process(name: \"sim\", plugins: [Backend]), Process(name: \"ctrl\", plugins: [Controller], restart: OnFailure(max: 2, backoff_ms: 100))])",
    );
    assert!(
        err.ends_with(
            "deployment.processes: `ctrl` restarts OnFailure in a Lockstep deployment; expected Never (a lockstep run cannot take a new process mid-run), or clock: WallClock"
        ),
        "{err}"
    );
    let (err, _) = deployment_error_of(
        "restart-backend",
        "Deployment(clock: WallClock, processes: [Process(name: \"sim\", plugins: [Backend], restart: OnFailure(max: 2, backoff_ms: 100)), Process(name: \"ctrl\", plugins: [Controller])])",
    );
    assert!(
        err.ends_with(
            "deployment.processes: `sim` runs the Backend and restarts OnFailure; expected Never (a new backend would start the run's clock again from tick 0): only a controller process restarts"
        ),
        "{err}"
    );
}

#[test]
fn a_welds_references_outside_a_weld_are_refused_where_they_are() {
    let (err, text) = scene_error_of(
        "paper_platform.ron",
        "seam-outside",
        "reference: Consistent(start: Pose(x: 1.0, y: 0.0, theta: 0.0), v_d: 1.5, omega_d: 1.0, d: 0.025),",
        "reference: Seam,",
    );
    let (l, c) = position_of(&text, "reference: Seam");
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: controller `new`: reference Seam is a weld's path; expected it inside Weld(platform: ...)"
        )
    );
    let dir = scene_dir("torch-outside");
    let weights = common::root().join("scenes/weights/cnn_init_seed0.ron");
    let text = std::fs::read_to_string(common::root().join("scenes/paper_arm.ron"))
        .unwrap()
        .replace("weights/cnn_init_seed0.ron", &weights.display().to_string())
        .replacen(
            "            name: \"cnn\",\n",
            "            name: \"cnn\",\n            reference: Torch,\n",
            1,
        );
    let path = dir.join("scene.ron");
    std::fs::write(&path, &text).unwrap();
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    let (l, c) = position_of(&text, "reference: Torch");
    assert!(
        err.ends_with(&format!(
            ":{l}:{c}: controller `cnn`: reference Torch is a weld's; expected it inside Weld(arm: ...)"
        )),
        "{err}"
    );
}

/// A camera's spatter is a mean count of spots: a negative one is refused where it is written.
#[test]
fn a_seam_camera_with_negative_spatter_is_refused_at_its_value() {
    let (err, robot) = robot_error_of(
        "negative-spatter",
        "Lidar(rate_hz: 50.0, range: 2.0),",
        "Lidar(rate_hz: 50.0, range: 2.0), SeamCamera(rate_hz: 25.0, spatter: -1.0),",
    );
    let (l, c) = position_of(&robot, "-1.0");
    let (sl, sc) = position_of(&common::paper_platform_text(), "\"parts/paper_robot.ron\"");
    assert_eq!(
        err,
        format!(
            "parts/paper_robot.ron:{l}:{c}: `spatter`: found -1, expected a finite number >= 0\n  note: included from scene.ron:{sl}:{sc}"
        )
    );
}
