//! A launch's log holds Foxglove's own channels: every message validates against the schema the
//! log carries for it, the transforms make one tree from `world` down to every link of the
//! robot's URDF, every drawn entity hangs in that tree, and what the 3-D channels say is what
//! the log's own state channel says.

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::{ferroclimb, launched, ok, root};
use ferroclimb_frames::check::validate;
use serde_json::Value;

/// Per topic: the schema's name and JSON Schema, and every message with its log time.
struct Log {
    schemas: BTreeMap<String, (String, Value)>,
    messages: BTreeMap<String, Vec<(u64, Value)>>,
}

fn read(path: &std::path::Path) -> Log {
    let bytes = std::fs::read(path).unwrap();
    let mut log = Log {
        schemas: BTreeMap::new(),
        messages: BTreeMap::new(),
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(m.channel.message_encoding, "json", "{topic}");
        assert_eq!(schema.encoding, "jsonschema", "{topic}");
        log.schemas
            .entry(topic.clone())
            .or_insert_with(|| (schema.name.clone(), serde_json::from_slice(&schema.data).unwrap()));
        log.messages
            .entry(topic)
            .or_default()
            .push((m.log_time, serde_json::from_slice(&m.data).unwrap()));
    }
    log
}

/// Frame names of the scene's URDF (`ferroclimb urdf`).
fn urdf_links(scene: &str) -> BTreeSet<String> {
    let text = ok(&ferroclimb(&["urdf", scene]));
    let robot = urdf_rs::read_from_string(&text).unwrap();
    robot.links.iter().map(|l| l.name.clone()).collect()
}

/// Checks the Foxglove channels of a log; returns it.
fn check_foxglove(log_path: &std::path::Path, scene: &str) -> Log {
    let log = read(log_path);
    let expected = [
        ("/tf", "foxglove.FrameTransforms"),
        ("/tf_static", "foxglove.FrameTransforms"),
        ("/pose", "foxglove.PoseInFrame"),
        ("/joints", "foxglove.JointStates"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/log", "foxglove.Log"),
    ];
    for (topic, name) in expected {
        let (schema_name, schema) = log.schemas.get(topic).unwrap_or_else(|| panic!("no {topic}"));
        assert_eq!(schema_name, name);
        let messages = &log.messages[topic];
        assert!(!messages.is_empty(), "{topic}");
        for (i, (_, m)) in messages.iter().enumerate() {
            validate(schema, m).unwrap_or_else(|e| panic!("{topic} message {i}: {e}\n{m}"));
        }
    }
    // One tree: every child has one parent, and every frame reaches `world`.
    let mut parent: BTreeMap<String, String> = BTreeMap::new();
    for topic in ["/tf", "/tf_static"] {
        for (_, m) in &log.messages[topic] {
            for t in m["transforms"].as_array().unwrap() {
                let (p, c) = (
                    t["parent_frame_id"].as_str().unwrap(),
                    t["child_frame_id"].as_str().unwrap(),
                );
                let before = parent.insert(c.to_string(), p.to_string());
                assert!(before.is_none_or(|b| b == p), "{c} has two parents");
            }
        }
    }
    let reaches_world = |frame: &str| {
        let mut at = frame.to_string();
        for _ in 0..64 {
            if at == "world" {
                return true;
            }
            match parent.get(&at) {
                Some(p) => at = p.clone(),
                None => return false,
            }
        }
        false
    };
    for link in urdf_links(scene) {
        assert!(
            reaches_world(&link),
            "{scene}: the URDF's link `{link}` is not in the frame tree"
        );
    }
    for (_, m) in &log.messages["/scene"] {
        for e in m["entities"].as_array().unwrap() {
            let frame = e["frame_id"].as_str().unwrap();
            assert!(reaches_world(frame), "entity {} in `{frame}`, not in the tree", e["id"]);
        }
    }
    for (_, m) in &log.messages["/pose"] {
        assert_eq!(m["frame_id"], "surface");
    }
    log
}

/// The state logged at each log time.
fn states(log: &Log) -> BTreeMap<u64, Value> {
    log.messages["state"].iter().map(|(t, m)| (*t, m.clone())).collect()
}

#[test]
fn a_platform_log_shows_the_robot_on_its_wall_where_the_state_says() {
    let out = launched(
        "paper_platform.ron",
        "duration: 10.0",
        "duration: 2.0",
        "foxglove-platform",
    );
    let log = check_foxglove(&out.join("new.mcap"), "scenes/paper_platform.ron");
    // 50 Hz of a 2 s run, and the steel, the planned path and the robot drawn.
    assert_eq!(log.messages["/tf"].len(), 100);
    let ids: BTreeSet<String> = log.messages["/scene"][0].1["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap().to_string())
        .collect();
    for id in [
        "world/steel",
        "world/planned",
        "robot/chassis",
        "robot/wheel_front_left",
        "travelled",
    ] {
        assert!(ids.contains(id), "{id} in {ids:?}");
    }
    // On a plane the pose in `surface` is the state's (x, y) and θ about z.
    let states = states(&log);
    for (t, m) in &log.messages["/pose"] {
        let s = &states[t];
        let p = &m["pose"]["position"];
        let (x, y) = (s["pose"][0].as_f64().unwrap(), s["pose"][1].as_f64().unwrap());
        assert!((p["x"].as_f64().unwrap() - x).abs() < 1e-12 && (p["y"].as_f64().unwrap() - y).abs() < 1e-12);
        let q = &m["pose"]["orientation"];
        let yaw = 2.0 * q["z"].as_f64().unwrap().atan2(q["w"].as_f64().unwrap());
        let theta = s["pose"][2].as_f64().unwrap();
        let d = (yaw - theta).rem_euclid(std::f64::consts::TAU);
        assert!(d.min(std::f64::consts::TAU - d) < 1e-9, "yaw {yaw} vs θ {theta}");
    }
    // The reference pose comes from the controller's telemetry.
    assert_eq!(log.schemas["/reference"].0, "foxglove.PoseInFrame");
    assert_eq!(log.messages["/reference"].len(), 100);
    layout_reads(&log, false);
}

/// The value at a Foxglove message path (`/topic.a.b[2]`, or `"topic".a[0]` for a topic
/// without a leading slash) in the last message of its topic.
fn at_path<'a>(log: &'a Log, path: &str) -> Option<&'a Value> {
    let (topic, rest) = match path.strip_prefix('"') {
        Some(p) => {
            let end = p.find('"')?;
            (&p[..end], &p[end + 1..])
        }
        None => path.split_at(path.find('.').unwrap_or(path.len())),
    };
    let mut v = &log.messages.get(topic)?.last()?.1;
    for part in rest.split('.').filter(|p| !p.is_empty()) {
        let (field, index) = match part.split_once('[') {
            Some((f, i)) => (f, Some(i.trim_end_matches(']').parse::<usize>().ok()?)),
            None => (part, None),
        };
        v = v.get(field)?;
        if let Some(i) = index {
            v = v.get(i)?;
        }
    }
    Some(v)
}

/// The shipped layout names only panels it lays out, and only topics, fields and frames a
/// launch's log holds; its camera's topics where the robot has a camera.
fn layout_reads(log: &Log, camera: bool) {
    let text = std::fs::read_to_string(root().join("docs/foxglove/ferroclimb-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(o) => {
                for k in ["first", "second"] {
                    leaves(&o[k], out);
                }
            }
            other => panic!("not a layout node: {other}"),
        }
    }
    let mut laid_out = Vec::new();
    leaves(&layout["layout"], &mut laid_out);
    let mut ids: Vec<&String> = panels.keys().collect();
    ids.sort();
    laid_out.sort();
    assert_eq!(laid_out.iter().collect::<Vec<_>>(), ids);
    let mut plotted = 0;
    for (id, config) in panels {
        for p in config["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let v = at_path(log, path).unwrap_or_else(|| panic!("{id}: `{path}` is not in the log"));
            assert!(v.is_number(), "{id}: `{path}` is {v}");
            plotted += 1;
        }
        for topic in config["topics"].as_object().into_iter().flatten().map(|(t, _)| t) {
            assert!(log.messages.contains_key(topic), "{id}: no topic {topic}");
        }
        // An Image panel shows the camera (a 3-D panel's own `imageMode` is empty).
        if let Some(image) = config.get("imageMode").filter(|_| camera && id.starts_with("Image!")) {
            for (key, schema) in [
                ("imageTopic", "foxglove.RawImage"),
                ("calibrationTopic", "foxglove.CameraCalibration"),
            ] {
                let topic = image[key].as_str().unwrap();
                assert_eq!(log.schemas[topic].0, schema, "{id}: {key}");
            }
        }
        if let Some(t) = config.get("topicToRender") {
            assert_eq!(log.schemas[t.as_str().unwrap()].0, "foxglove.Log", "{id}");
        }
        if let Some(f) = config.get("followTf") {
            let f = f.as_str().unwrap();
            let named = log.messages["/tf"][0].1["transforms"]
                .as_array()
                .unwrap()
                .iter()
                .any(|t| t["child_frame_id"] == f);
            assert!(named, "{id}: follows `{f}`, which no transform names");
        }
    }
    assert!(plotted >= 8, "{plotted} plotted paths");
}

#[test]
fn an_arm_log_moves_the_arm_links_by_the_logged_joint_angles() {
    let out = launched("wall_arm.ron", "duration: 10.0", "duration: 1.0", "foxglove-arm");
    let log = check_foxglove(&out.join("cnn.mcap"), "scenes/wall_arm.ron");
    let states = states(&log);
    let mut checked = 0;
    for (t, m) in &log.messages["/joints"] {
        let s = &states[t];
        for j in m["joints"].as_array().unwrap() {
            let name = j["name"].as_str().unwrap();
            if let Some(i) = name.strip_prefix("arm_joint") {
                let i: usize = i.parse::<usize>().unwrap() - 1;
                assert_eq!(j["position"], s["joint_q"][i], "{name} at {t}");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 50 * 5);
}

/// `scenes/weld_wall.ron` shortened to its approach, the strike and a second of welding, with
/// only its `weld` run, written beside it (its parts are relative).
fn short_weld(label: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("scenes/weld_wall.ron")).unwrap();
    let (from, to) = (
        text.find("        Weld(\n            name: \"platform_only\"").unwrap(),
        text.find("    ],\n    run:").unwrap(),
    );
    let text = format!("{}{}", &text[..from], &text[to..]).replacen("duration: 240.0", "duration: 6.5", 1);
    assert!(text.contains("duration: 6.5") && !text.contains("platform_only\""));
    let scene = root().join(format!("scenes/.{label}-{}.ron", std::process::id()));
    std::fs::write(&scene, text).unwrap();
    scene
}

/// The weld as separate processes — the camera rendered beside the simulator, its frames over
/// the zero-copy camera topic to the detector in the controller's process, the arc in the
/// command — gives the same bytes as in one process; its log shows the camera's frames in
/// Foxglove's RawImage, in a frame of the tree, and they are frames the detector reads.
#[test]
fn a_launched_weld_is_the_one_process_weld_and_its_log_shows_the_camera() {
    let scene = short_weld("weld-launch");
    let (single, launched) = (common::temp("weld-run"), common::temp("weld-launch"));
    ok(&ferroclimb(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        single.to_str().unwrap(),
    ]));
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", launched.to_str().unwrap()]);
    let loaded = ferroclimb::load(&scene).unwrap();
    ok(&o);
    for file in ["weld.csv", "weld_arm.csv", "weld_weld.csv", "metrics.json"] {
        let (a, b) = (
            std::fs::read(single.join(file)).unwrap(),
            std::fs::read(launched.join(file)).unwrap(),
        );
        assert!(a == b, "{file} differs between run and launch");
    }
    // It welded, on what the controller's detector saw.
    let weld = std::fs::read_to_string(launched.join("weld_weld.csv")).unwrap();
    let rows: Vec<Vec<&str>> = weld.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert!(
        rows.iter().filter(|r| r[2] == "1").count() > 500,
        "the arc burnt under 0.5 s"
    );
    assert!(
        rows.iter().filter(|r| !r[15].is_empty()).count() > 100,
        "the detector placed few frames"
    );
    let log = check_foxglove(&launched.join("weld.mcap"), scene.to_str().unwrap());
    let _ = std::fs::remove_file(&scene);
    layout_reads(&log, true);
    let arcs = log.messages["command"].iter().filter(|(_, c)| c["arc"] == 1).count();
    assert!(arcs > 500, "{arcs} commands with the arc on in the log");
    for (topic, name) in [
        ("/camera", "foxglove.RawImage"),
        ("/camera_info", "foxglove.CameraCalibration"),
    ] {
        let (schema_name, schema) = &log.schemas[topic];
        assert_eq!(schema_name, name);
        for (_, m) in &log.messages[topic] {
            validate(schema, m).unwrap_or_else(|e| panic!("{topic}: {e}"));
            assert_eq!(m["frame_id"], "camera");
        }
    }
    let camera = loaded
        .scene
        .robot
        .sensors
        .iter()
        .find_map(|s| ferroclimb::scene::spawn::seam_camera(s, 0.001))
        .unwrap();
    let images = &log.messages["/camera"];
    assert_eq!(images.len(), 7, "a frame a second of 6.5 s");
    let mut found = 0;
    for (_, m) in images {
        use base64::Engine;
        let pixels = base64::engine::general_purpose::STANDARD
            .decode(m["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(pixels.len(), (camera.optics.width * camera.optics.height) as usize);
        let mut scratch = ferroclimb_vision::DetectScratch::default();
        found +=
            usize::from(ferroclimb_vision::detect(&camera.optics, &Default::default(), &pixels, &mut scratch).is_ok());
    }
    assert!(
        found >= 6,
        "the detector finds the groove in {found} of the logged frames"
    );
    // The weld's sequence in the log, and its bead in the 3-D scene: along the seam (drawn at
    // x = 1 m on the wall, the real joint within 3 mm of it) where the arc burnt.
    let entries: Vec<&str> = log.messages["/log"]
        .iter()
        .filter(|(_, m)| m["name"] == "weld")
        .map(|(_, m)| m["message"].as_str().unwrap())
        .collect();
    assert!(
        entries.first().is_some_and(|e| e.starts_with("weld: none → approach"))
            && entries.iter().any(|e| e.starts_with("weld: striking → welding")),
        "{entries:?}"
    );
    let (_, last) = log.messages["/scene"].last().unwrap();
    let bead = last["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == "weld/bead")
        .unwrap_or_else(|| panic!("no bead in the last scene"));
    let points = bead["lines"][0]["points"].as_array().unwrap();
    assert!(points.len() >= 3, "{} bead points", points.len());
    for p in points {
        let x = p["x"].as_f64().unwrap();
        assert!((x - 1.0).abs() < 0.004, "a bead point at x = {x}");
    }
}
