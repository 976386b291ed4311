//! `scenes/weld_wall.ron` end to end, shortened: the trailing torch welds the wandering joint
//! within tolerance, seen by the simulated camera; the arc goes out in the safe state; a seam
//! the arm cannot reach stops the weld with its reason; the same scene twice gives the same
//! bytes.

mod common;

use common::{root, scene_dir};
use ferroclimb::{
    FinishedRun, Simulation,
    core::{ControlClock, FaultCause, Safety, weld::ArcCommand},
    plan,
    report::weld::WeldMetrics,
    scene::Scene,
};

/// The weld scene for `seconds`, its `weld` run only, with `edit` (from, to) applied.
fn weld_scene(test: &str, seconds: f64, edit: Option<(&str, &str)>) -> Scene {
    weld_scene_edited(test, seconds, edit.as_slice())
}

/// [`weld_scene`] with several edits, in order.
fn weld_scene_edited(test: &str, seconds: f64, edits: &[(&str, &str)]) -> Scene {
    scene_edited("weld_wall.ron", test, seconds, edits)
}

/// `scenes/<file>` for `seconds`, with `edits` (from, to) applied in order.
fn scene_edited(file: &str, test: &str, seconds: f64, edits: &[(&str, &str)]) -> Scene {
    let dir = scene_dir(test);
    let weights = root().join("scenes/weights/cnn_init_seed0.ron");
    let parts = root().join("scenes/parts");
    let mut text = std::fs::read_to_string(root().join("scenes").join(file))
        .unwrap()
        .replace("weights/cnn_init_seed0.ron", &weights.display().to_string())
        .replace("file: \"parts/", &format!("file: \"{}/", parts.display()));
    text = with_duration(&text, seconds);
    for (from, to) in edits {
        assert!(text.contains(from), "{file} has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("weld.ron");
    std::fs::write(&path, text).unwrap();
    ferroclimb::load(&path).unwrap().scene
}

/// `text` with its run's duration set to `seconds` (the scene must give one).
fn with_duration(text: &str, seconds: f64) -> String {
    let at = text.find("duration: ").expect("a run duration") + "duration: ".len();
    let end = at + text[at..].find(',').expect("a comma after the duration");
    format!("{}{seconds:?}{}", &text[..at], &text[end..])
}

fn run_weld(scene: &Scene) -> FinishedRun {
    let plans = plan(scene);
    let weld = plans.iter().find(|p| p.name == "weld").expect("a weld run");
    Simulation::planned(scene, weld).unwrap().run()
}

/// 5 s of run-in, the arc struck, 4 s of welding.
const SHORT: f64 = 9.5;

/// A short weld's run: no fault, the arc on for most of its welding, the torch within the
/// issue's goals (lateral RMS / max 0.3 / 0.5 mm, standoff RMS 0.3 mm, travel ±5 %).
fn short_weld_within_the_goals(run: &FinishedRun) -> WeldMetrics {
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let (lateral, standoff) = (m.lateral.unwrap(), m.standoff.unwrap());
    assert!(m.arc_seconds > 3.5, "{m:?}");
    assert!(lateral.rms_mm <= 0.3 && lateral.max_mm <= 0.5, "{lateral:?}");
    assert!(standoff.rms_mm <= 0.3, "{standoff:?}");
    let travel = m.travel.unwrap();
    assert!(travel.worst_pct <= 5.0, "{travel:?}");
    m
}

#[test]
fn a_short_weld_keeps_the_torch_on_the_wandering_joint() {
    let run = run_weld(&weld_scene("weld-short", SHORT, None));
    let m = short_weld_within_the_goals(&run);
    // The camera saw the joint it welded (25 frames a second), the detector found it in each
    // frame to a fraction of the ±0.13 mm K-TIG trackers publish, and the measured pose placed
    // it well on the surface.
    assert!(m.detections > 150, "{}", m.detections);
    let (detector, range) = (m.detector.unwrap(), m.detector_range.unwrap());
    assert!(
        detector.rms_mm <= 0.05 && range.rms_mm <= 0.05,
        "{detector:?} {range:?}"
    );
    assert!(m.placement.unwrap().rms_mm <= 0.3, "{:?}", m.placement);
    // Nothing unwelded behind the torch but the tick it struck in.
    let unwelded: f64 = m.gaps.iter().map(|(a, b)| b - a).sum();
    assert!(unwelded < 0.001, "{:?}", m.gaps);
    // The joint really wanders there: following the drawn line would have missed it.
    let wander = run
        .weld
        .iter()
        .filter(|s| s.arc)
        .map(|s| s.wander.abs())
        .fold(0.0, f64::max);
    assert!(wander > 0.0005, "{wander}");
}

/// The same short weld with the arm as rapier multibody links rooted on the chassis
/// (`Rapier(arm: Multibody)`, the default; the weld scenes step it by its own dynamics): the
/// torch stays on the joint, and the run is deterministic.
#[test]
fn a_short_weld_with_the_multibody_arm_keeps_the_torch_on_the_joint() {
    let scene = weld_scene(
        "weld-multibody",
        SHORT,
        Some((
            "backend: Rapier(arm: Articulated, solver_iterations: 5),",
            "backend: Rapier(),",
        )),
    );
    let run = run_weld(&scene);
    short_weld_within_the_goals(&run);
    let bits =
        |r: &FinishedRun| ferroclimb::report::weld::weld_csv(&r.weld) + &ferroclimb::report::arm::arm_csv(&r.arm);
    assert!(bits(&run) == bits(&run_weld(&scene)), "two runs of one scene differ");
}

/// The camera's frames with laser speckle (0.3 px) and spatter (30 spots a frame): the detector
/// drops the spots, the map refuses what gets through, and the torch stays on the joint.
#[test]
fn the_torch_stays_on_the_joint_through_speckle_and_spatter() {
    // The robot's part with those frames, beside the others so its includes resolve.
    let part = root().join(format!("scenes/parts/.weld_robot_spatter_{}.ron", std::process::id()));
    let robot = std::fs::read_to_string(root().join("scenes/parts/weld_robot.ron")).unwrap();
    let camera = "SeamCamera(rate_hz: 25.0, latency_ms: 20.0)";
    assert!(robot.contains(camera));
    std::fs::write(
        &part,
        robot.replace(
            camera,
            "SeamCamera(rate_hz: 25.0, latency_ms: 20.0, speckle_px: 0.3, spatter: 30.0)",
        ),
    )
    .unwrap();
    let plain = root().join("scenes/parts/weld_robot.ron").display().to_string();
    let scene = weld_scene_edited("weld-spatter", 20.0, &[(plain.as_str(), &part.display().to_string())]);
    let _ = std::fs::remove_file(&part);
    let run = run_weld(&scene);
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    assert!(m.arc_seconds > 12.0, "{m:?}");
    let (lateral, standoff) = (m.lateral.unwrap(), m.standoff.unwrap());
    assert!(lateral.rms_mm <= 0.3 && lateral.max_mm <= 0.5, "{lateral:?}");
    assert!(standoff.rms_mm <= 0.3, "{standoff:?}");
    // The frames did show speckle: the detector's own error is well above a clean frame's
    // 0.001 mm RMS.
    let detector = m.detector.unwrap();
    assert!(detector.rms_mm > 0.003, "{detector:?}");
    let unwelded: f64 = m.gaps.iter().map(|(a, b)| b - a).sum();
    assert!(unwelded < 0.001, "{:?}", m.gaps);
}

#[test]
fn the_arc_goes_out_in_the_safe_state() {
    let scene = weld_scene("weld-safe", SHORT, None);
    let plans = plan(&scene);
    let mut sim = Simulation::planned(&scene, &plans[0]).unwrap();
    let arc = |sim: &mut Simulation| {
        let world = sim.world_mut();
        world.query::<&ArcCommand>().iter(world).any(|a| a.on)
    };
    for _ in 0..6000 {
        sim.step();
    }
    assert!(arc(&mut sim), "welding by 6 s");
    // A fault (the operator's stop): the safe state puts the arc out in the next tick.
    let clock = *sim.world().resource::<ControlClock>();
    sim.world()
        .resource::<Safety>()
        .report(FaultCause::OperatorStop { by: "test".into() }, &clock);
    sim.step();
    assert!(sim.world().resource::<Safety>().is_faulted());
    assert!(!arc(&mut sim));
    for _ in 0..100 {
        sim.step();
        assert!(!arc(&mut sim));
    }
}

#[test]
fn a_seam_out_of_the_arms_reach_stops_the_weld_with_its_reason() {
    // The robot set down 1 m beside the seam's path: the torch cannot get onto it.
    let scene = weld_scene(
        "weld-reach",
        1.0,
        Some(("start: Pose(x: 1.0, y: 0.72", "start: Pose(x: 2.0, y: 0.72")),
    );
    let run = run_weld(&scene);
    let fault = run.fault.expect("the weld stopped");
    assert!(
        fault
            .cause
            .starts_with("weld stopped: the arm cannot reach the seam at s = -0.0500 m"),
        "{fault}"
    );
    assert!(run.weld.iter().all(|s| !s.arc));
}

#[test]
fn the_same_weld_twice_gives_the_same_numbers() {
    let scene = weld_scene("weld-twice", 5.5, None);
    let bits =
        |r: &FinishedRun| ferroclimb::report::weld::weld_csv(&r.weld) + &ferroclimb::report::arm::arm_csv(&r.arm);
    assert_eq!(bits(&run_weld(&scene)), bits(&run_weld(&scene)));
}

#[test]
fn a_seam_camera_frame_fits_the_camera_topic() {
    assert_eq!(
        ferroclimb::scene::CAMERA_FRAME_BYTES,
        ferroclimb::ipc::camera::FRAME_BYTES
    );
}

#[test]
fn a_weld_naming_no_seam_of_the_world_is_refused_where_it_names_it() {
    let dir = scene_dir("weld-no-seam");
    let text = std::fs::read_to_string(root().join("scenes/weld_wall.ron"))
        .unwrap()
        .replace(
            "weights/cnn_init_seed0.ron",
            &root().join("scenes/weights/cnn_init_seed0.ron").display().to_string(),
        )
        .replacen("seam: \"butt\"", "seam: \"fillet\"", 1);
    let path = dir.join("weld.ron");
    std::fs::write(&path, &text).unwrap();
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    let (l, c) = common::position_of(&text, "seam: \"fillet\"");
    assert!(err.starts_with(&format!("{}:{l}:{c}: ", path.display())), "{err}");
    assert!(err.contains("no seam `fillet` in world.seams"), "{err}");
}

/// On the 3 m hull the chassis rocks on its wheels and sits rolled 2.5 mrad under the sideways
/// pull of gravity: through a chassis frame parallel to the steel, the camera's readings were
/// placed 0.73 mm off the joint (the torch 0.3 m below the chassis centre). The tilt from the
/// IMU turns that frame; without it (`tilt_highpass_ms: 0`) the same run shows the bias again.
#[test]
fn on_the_hull_the_chassis_tilt_puts_the_camera_readings_on_the_joint() {
    let weld = |test: &str, edits: &[(&str, &str)]| {
        let run = run_weld(&scene_edited("weld_girth.ron", test, 12.0, edits));
        assert!(run.fault.is_none(), "{:?}", run.fault);
        WeldMetrics::compute(&run.weld, 0.001, None)
    };
    let tilted = weld("weld-hull-tilt", &[]);
    let flat = weld(
        "weld-hull-flat",
        &[("speed_mm_min: 600.0,", "speed_mm_min: 600.0, tilt_highpass_ms: 0,")],
    );
    assert!(tilted.arc_seconds > 5.0, "{tilted:?}");
    let (with, without) = (tilted.placement.unwrap(), flat.placement.unwrap());
    assert!(
        with.rms_mm <= 0.2 && without.rms_mm >= 0.5,
        "{with:?} against {without:?}"
    );
    // The detector reads each frame as well either way: the bias was the frame's that placed
    // its readings, not the camera's.
    for m in [&tilted, &flat] {
        assert!(m.detector.unwrap().rms_mm <= 0.05, "{:?}", m.detector);
    }
    let lateral = tilted.lateral.unwrap();
    assert!(lateral.rms_mm <= 0.3, "{lateral:?}");
}

/// On the hull the chassis stands 1.9 mm lower than its legs say (the wheels' contacts, the
/// magnets' pull), and the trailing torch, where the steel's normal leans 0.16 rad from the
/// chassis's, sits that much times 0.16 behind where the weld thinks it along the seam. The
/// camera sees the plate that much higher: with the ride height taken from it the tip is
/// where the weld thinks it; without (`ride_height_ms: 0`) 0.2–0.3 mm behind. The record's
/// true stance (the simulator's chassis) says the same of the estimate itself.
#[test]
fn on_the_hull_the_camera_finds_how_low_the_chassis_stands() {
    let along = |test: &str, edits: &[(&str, &str)]| {
        let run = run_weld(&scene_edited("weld_girth.ron", test, 14.0, edits));
        assert!(run.fault.is_none(), "{:?}", run.fault);
        // The tip against its goal along the seam once the strike's lead has passed.
        let late: Vec<_> = run.weld.iter().filter(|w| w.arc && w.t >= 11.0).collect();
        assert!(late.len() > 2000, "{} ticks welded after 11 s", late.len());
        let bias = late.iter().map(|w| w.seam_s - w.s).sum::<f64>() / late.len() as f64;
        // The estimated stance against the simulator's truth: the largest errors of roll and
        // pitch (rad) and the mean of the sink's (m).
        let worst = |i: usize| {
            late.iter()
                .map(|w| (w.stance[i] - w.true_stance[i]).abs())
                .fold(0.0, f64::max)
        };
        let sink = late
            .iter()
            .map(|w| w.stance[2] + w.stance[3] - w.true_stance[2])
            .sum::<f64>()
            / late.len() as f64;
        (bias, late.last().unwrap().stance, [worst(0), worst(1), sink])
    };
    let (with, stance, errors) = along("weld-hull-ride", &[]);
    let (without, flat, flat_errors) = along(
        "weld-hull-no-ride",
        &[("speed_mm_min: 600.0,", "speed_mm_min: 600.0, ride_height_ms: 0,")],
    );
    assert!((0.0014..=0.0024).contains(&stance[3]), "the camera's sink {stance:?}");
    assert!((0.014..=0.016).contains(&stance[2]), "the legs' sink {stance:?}");
    assert_eq!(flat[3], 0.0);
    assert!(with.abs() <= 1e-4, "the tip {with} m along its goal");
    assert!(without <= -1.5e-4, "the tip {without} m along its goal without");
    // Against the truth (measured: 0.21 and 0.32 mrad at most, the sink 0.016 mm high on
    // average; without the camera's part 1.98 mm short): the IMU's tilt within 0.6 mrad, the
    // sink within 0.2 mm with the camera's part and short by it without.
    assert!(errors[0] <= 6e-4 && errors[1] <= 6e-4, "tilt errors {errors:?}");
    assert!(errors[2].abs() <= 2e-4, "sink error {errors:?}");
    assert!(
        flat_errors[2] <= -1.4e-3,
        "sink error without the camera's part {flat_errors:?}"
    );
}

/// The bead across the seam at y = 1.55 m, the weld at 1200 mm/min: the platform crosses it
/// with the Fig. 2 sequence (the arc pausing while pairs lift and lower), then the torch hops
/// it and welds on beyond.
#[test]
fn the_weld_crosses_an_obstacle_hops_it_and_restarts_without_a_gap() {
    let dir = scene_dir("weld-hop");
    let weights = root().join("scenes/weights/cnn_init_seed0.ron");
    let text = std::fs::read_to_string(root().join("scenes/weld_wall.ron"))
        .unwrap()
        .replace("weights/cnn_init_seed0.ron", &weights.display().to_string())
        .replace("centre: (1.0, 1.9)", "centre: (1.0, 1.55)")
        .replace("speed_mm_min: 600.0", "speed_mm_min: 1200.0")
        .replace(
            "crossing: Crossing(creep_speed: 0.01)",
            "crossing: Crossing(creep_speed: 0.02)",
        );
    let text = with_duration(&text, 102.0);
    let path = dir.join("weld.ron");
    std::fs::write(&path, text).unwrap();
    let scene = ferroclimb::load(&path).unwrap().scene;
    let run = run_weld(&scene);
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    // The bead covers s = 1.205..1.295 m of the joint: the arc never burns over it ...
    assert!(
        run.weld.iter().all(|s| !s.arc || !(1.2..1.3).contains(&s.seam_s)),
        "the arc burnt over the bead"
    );
    // ... the only unwelded stretch beyond the strike's tick is the bead and its clearances ...
    assert_eq!(m.obstacle_gaps.len(), 1, "{:?}", m.obstacle_gaps);
    let (a, b) = m.obstacle_gaps[0];
    assert!((1.19..1.205).contains(&a) && (1.295..1.31).contains(&b), "{a} {b}");
    let unwelded: f64 = m.gaps.iter().map(|(a, b)| b - a).sum();
    assert!(unwelded < 0.001, "restart gaps {:?}", m.gaps);
    // ... each restart after a pause overlapping its crater by at most 5 mm ...
    let restarts = run
        .weld
        .windows(2)
        .filter(|w| w[0].phase == 5 && w[1].phase != 5)
        .count();
    assert!(restarts >= 3, "{restarts} pauses");
    assert!(
        m.overlap_mm <= 5.0 * restarts as f64,
        "{} mm over {restarts} restarts",
        m.overlap_mm
    );
    // ... and the weld goes on beyond it, on the joint.
    assert!(run.weld.iter().any(|s| s.arc && s.seam_s > 1.31));
    let lateral = m.lateral.unwrap();
    assert!(lateral.rms_mm <= 0.3 && lateral.max_mm <= 0.5, "{lateral:?}");
    // The chassis tilts while a pair is lifted; the standoff follows the camera's newest
    // readings (with the map's height alone, 3 s old — `height_window_ms: 0` — this run's
    // RMS is 0.58 mm, max 3.6 mm).
    let standoff = m.standoff.unwrap();
    assert!(standoff.rms_mm <= 0.3, "{standoff:?}");
}

/// The weld scene with `from` replaced by `to` must be refused where `at` is, saying `says`.
fn refused(test: &str, from: &str, to: &str, at: &str, says: &str) {
    let dir = scene_dir(test);
    let weights = root().join("scenes/weights/cnn_init_seed0.ron").display().to_string();
    let original = std::fs::read_to_string(root().join("scenes/weld_wall.ron")).unwrap();
    assert!(original.contains(from), "weld_wall.ron has no `{from}`");
    let text = original
        .replace("weights/cnn_init_seed0.ron", &weights)
        .replacen(from, to, 1);
    let path = dir.join("weld.ron");
    std::fs::write(&path, &text).unwrap();
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    let (l, c) = common::position_of(&text, at);
    assert!(err.starts_with(&format!("{}:{l}:{c}: ", path.display())), "{err}");
    assert!(err.contains(says), "{err}");
}

#[test]
fn bad_weld_scenes_are_refused_where_they_are_wrong() {
    // The platform turns through a bend over 0.66 m either side of it, and starts 0.42 m up
    // the seam (ahead of its trailing torch): a bend 0.7 m up comes too soon.
    refused(
        "weld-bent-early",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 1.0), (1.1, 2.0)]",
        "seam: \"butt\"",
        "seam `butt`: the straight before point 1 is",
    );
    refused(
        "weld-bent-sharp",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 1.5), (1.3, 2.0)]",
        "seam: \"butt\"",
        "the seam bends by 31.0° at point 1; the platform turns at most 20° at a bend",
    );
    refused(
        "weld-bent-many",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 0.6), (1.0, 0.9), (1.0, 1.2), (1.0, 1.5), (1.0, 2.0)]",
        "seam: \"butt\"",
        "a seam of 6 points; the platform follows at most 5 (its path holds 8 pieces)",
    );
    // A quarter turn at 1 m radius carries the trailing torch 78 mm off the seam on the
    // platform's best arc; 30 mm is the most the arm is asked to take.
    refused(
        "weld-rounded-tight",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 2.2), (2.2, 2.2)], radii: [1.0]",
        "seam: \"butt\"",
        "the seam turns by 90.0° round point 1, leaving the trailing torch 78 mm off it",
    );
    // The arcs rounding a segment must fit it.
    refused(
        "weld-rounded-long",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 1.5), (1.3, 2.0)], radii: [5.0]",
        "radii: [5.0]",
        "world.seams `butt`: the arcs rounding segment 0 (points 0 to 1) take 1.3849 m of its 1.2000 m",
    );
    refused(
        "weld-rounded-count",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3), (1.0, 2.0)], radii: [1.0]",
        "radii: [1.0]",
        "world.seams `butt`: 1 radii for 0 corners; expected one per corner, or none",
    );
    refused(
        "weld-one-point",
        "points: [(1.0, 0.3), (1.0, 2.0)]",
        "points: [(1.0, 0.3)]",
        "points: [(1.0, 0.3)]",
        "world.seams `butt`: 1 point(s); expected at least two",
    );
    refused(
        "weld-gap",
        "gap: 0.001",
        "gap: 0.009",
        "groove: Groove(",
        "root gap 0.009 m is not narrower than the groove's width 0.008 m",
    );
    refused(
        "weld-path",
        "reference: Seam,",
        "reference: Literal(v_d: 0.01, omega_d: 0.0),",
        "reference: Literal",
        "its platform follows the seam; expected reference: Seam",
    );
    refused(
        "weld-torch",
        "reference: Torch,",
        "reference: Paper,",
        "reference: Paper",
        "its arm follows the torch; expected reference: Torch",
    );
    refused(
        "weld-detector",
        "sensors: [SeamDetector()],",
        "sensors: [],",
        "sensors: []",
        "needs a seam detector; expected one in sensors, e.g. SeamDetector()",
    );
    refused(
        "weld-skew",
        "seed: 7)",
        "seed: 7, skew_deg: 40.0)",
        "skew_deg: 40.0",
        "world.seams `butt`: fit-up skew 40 degrees; expected less than 30 either way",
    );
    refused(
        "weld-lane-tight",
        "hop_lift: 0.095,",
        "hop_lift: 0.095, lane_change: LaneChange(radius: 0.5),",
        "radius: 0.5",
        "weld `weld`: lane_change radius 0.5 m; expected at least 2 m",
    );
    refused(
        "weld-end",
        "speed_mm_min: 600.0,",
        "speed_mm_min: 600.0, end: 2.5,",
        "end: 2.5",
        "expected start < end ≤ the seam's length",
    );
}

/// Set down 0.3 m up the seam from where its torch would be on the start, the weld's first
/// goal is far behind the torch: the prefilter brings the arm there within its joint speed and
/// acceleration bounds (1 rad/s, 10 rad/s² by default), then welds; without them the same move
/// swings joint 3 at over 10 rad/s and its torque to hundreds of N·m (ω = 30 rad/s), or faults
/// on the arm's torque limit at once (ω = 60, the default).
#[test]
fn a_far_first_goal_is_reached_within_the_joint_bounds() {
    let far = |test: &str, limits: &str| {
        let hop = format!("hop_lift: 0.095, {limits}");
        let scene = weld_scene_edited(
            test,
            SHORT,
            &[
                ("start: Pose(x: 1.0, y: 0.72,", "start: Pose(x: 1.0, y: 1.02,"),
                ("hop_lift: 0.095,", &hop),
            ],
        );
        run_weld(&scene)
    };
    let peaks = |run: &FinishedRun| {
        run.arm.iter().fold([0.0f64; 2], |[dq, tau], s| {
            [
                dq.max(s.dq[0].abs()).max(s.dq[1].abs()),
                tau.max(s.tau[0].abs()).max(s.tau[1].abs()),
            ]
        })
    };
    let bounded = far("weld-far-bounded", "");
    assert!(bounded.fault.is_none(), "{:?}", bounded.fault);
    let m = WeldMetrics::compute(&bounded.weld, 0.001, None);
    assert!(m.arc_seconds > 3.5, "{m:?}");
    let [dq, tau] = peaks(&bounded);
    assert!(dq < 2.0 && tau < 100.0, "joints at {dq} rad/s, {tau} N·m");
    // Unbounded at ω = 30 rad/s the joints swing at over 5 rad/s; at ω = 60 the first tick
    // already asks the arm controller for more torque than it may give, and the run faults.
    let free = far(
        "weld-far-free",
        "prefilter: 30.0, joint_speed_limit: 1e9, joint_accel_limit: 1e9,",
    );
    let [dq, _] = peaks(&free);
    assert!(dq > 5.0, "unbounded, the joints peaked at only {dq} rad/s");
    let faster = far("weld-far-free-60", "joint_speed_limit: 1e9, joint_accel_limit: 1e9,");
    let cause = faster.fault.as_ref().map(|f| f.cause.clone()).unwrap_or_default();
    assert!(
        cause.contains("N·m is beyond"),
        "unbounded at ω = 60: {:?}",
        faster.fault
    );
}

/// `file` welded at 1800 mm/min for `seconds`: no fault, no gap, the torch on the joint
/// (lateral 0.1 / 0.3 mm RMS / max, standoff 0.1 mm RMS); the run and how far it welded.
fn welded_fast(file: &str, test: &str, seconds: f64) -> (FinishedRun, f64) {
    let run = run_weld(&scene_edited(
        file,
        test,
        seconds,
        &[("speed_mm_min: 600.0", "speed_mm_min: 1800.0")],
    ));
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let (_, to) = m.span.expect("it welded");
    assert!(m.gaps.is_empty(), "{:?}", m.gaps);
    let (lateral, standoff) = (m.lateral.unwrap(), m.standoff.unwrap());
    assert!(lateral.rms_mm < 0.1 && lateral.max_mm < 0.3, "lateral {lateral:?}");
    assert!(standoff.rms_mm < 0.1, "standoff {standoff:?}");
    (run, to)
}

/// A seam that bends by 8° 1.2 m up the wall (`weld_bend.ron`, at 1800 mm/min): the platform
/// turns through the bend and the arm takes up the corner the trailing torch would cut (12 mm
/// at 600 mm/min), the torch staying on the joint through it.
#[test]
fn a_bent_seam_is_welded_through_its_bend() {
    let (run, to) = welded_fast("weld_bend.ron", "weld-bend", 45.0);
    assert!(to > 1.25, "welded only to s = {to} m: not through the bend at 1.2 m");
    // The chassis turns with the seam, 8° to the right over 1.3 m: 7.4° by the run's end.
    let turned = run
        .platform
        .last()
        .map(|s| (s.pose[2] - std::f64::consts::FRAC_PI_2).to_degrees());
    assert!(turned.is_some_and(|t| (-8.1..-6.5).contains(&t)), "turned {turned:?}°");
}

#[test]
fn a_curved_seam_is_welded_round_its_arc() {
    // weld_arc.ron: 20° to the right on a 3 m arc from s = 0.92 m to 1.97 m.
    let (run, to) = welded_fast("weld_arc.ron", "weld-arc", 75.0);
    assert!(to > 2.0, "welded only to s = {to} m: not round the arc");
    // The torch went round the arc: its truth is on the arc's radius about its centre.
    let centre = nalgebra::Vector2::new(4.0, 1.75 - 3.0 * 10f64.to_radians().tan());
    let on_arc: Vec<f64> = run
        .weld
        .iter()
        .filter(|s| s.arc && (1.0..1.9).contains(&s.seam_s))
        .map(|s| (nalgebra::Vector2::new(s.tip[0], s.tip[1]) - centre).norm() - 3.0 - s.wander)
        .collect();
    assert!(on_arc.len() > 20_000, "{} samples on the arc", on_arc.len());
    let worst = on_arc.iter().fold(0.0f64, |w, d| w.max(d.abs()));
    assert!(worst < 5e-4, "the tip {worst} m off the arc");
    // The chassis turns with the seam: 20° to the right by the run's end.
    let turned = run
        .platform
        .last()
        .map(|s| (s.pose[2] - std::f64::consts::FRAC_PI_2).to_degrees());
    assert!(
        turned.is_some_and(|t| (-21.0..-18.5).contains(&t)),
        "turned {turned:?}°"
    );
}

#[test]
fn a_weld_may_start_past_a_bend_but_not_on_an_arc() {
    // weld_bend.ron bends at s = 1.2 m: a weld from 1.3 m starts on its second segment, the
    // platform's path that segment's line alone (the robot set down with the torch at the
    // run-in, 1.25 m, heading along the segment).
    let run = run_weld(&scene_edited(
        "weld_bend.ron",
        "weld-bend-late",
        20.0,
        &[
            ("speed_mm_min: 600.0", "speed_mm_min: 1800.0, start: 1.3"),
            (
                "start: Pose(x: 1.0, y: 0.72, theta: 1.5707963267948966)",
                "start: Pose(x: 1.072347, y: 2.014943, theta: 1.431215)",
            ),
        ],
    ));
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let (from, to) = m.span.expect("it welded");
    assert!((from - 1.3).abs() < 1e-3 && to > 1.5, "welded {from}–{to} m");
    let lateral = m.lateral.unwrap();
    assert!(lateral.rms_mm < 0.1 && lateral.max_mm < 0.3, "lateral {lateral:?}");
    // weld_arc.ron's arc runs from s = 0.92 m to 1.97 m: a weld cannot set off on it.
    let dir = scene_dir("weld-arc-start");
    let weights = root().join("scenes/weights/cnn_init_seed0.ron");
    let parts = root().join("scenes/parts");
    let text = std::fs::read_to_string(root().join("scenes/weld_arc.ron"))
        .unwrap()
        .replace("weights/cnn_init_seed0.ron", &weights.display().to_string())
        .replace("file: \"parts/", &format!("file: \"{}/", parts.display()))
        .replace("speed_mm_min: 600.0", "speed_mm_min: 600.0, start: 1.2");
    std::fs::write(dir.join("weld.ron"), &text).unwrap();
    let err = ferroclimb::load(dir.join("weld.ron")).unwrap_err().to_string();
    assert!(
        err.contains("on the arc round point 1; expected a start on a straight"),
        "{err}"
    );
}

/// How far across the seam (left of the drawn line, which runs up the wall) the arm holds the
/// torch from where its starting posture puts it, at sample `k`: the true tip against the
/// chassis's measured pose, the posture taken from the first sample.
fn reach_across(run: &FinishedRun, k: usize) -> f64 {
    let tip = |k: usize| nalgebra::Vector2::new(run.weld[k].tip[0], run.weld[k].tip[1]);
    let pose = |k: usize| run.platform[k].pose;
    let turn = |th: f64| nalgebra::Rotation2::new(th);
    let [x0, y0, th0] = pose(0);
    let home = turn(-th0) * (tip(0) - nalgebra::Vector2::new(x0, y0));
    let [x, y, th] = pose(k);
    let home_now = nalgebra::Vector2::new(x, y) + turn(th) * home;
    // Up the wall, the seam's left is −x.
    -(tip(k) - home_now).x
}

/// The same joint 5° off its drawing, with `lane_change`: once the arm reaches 10 mm across,
/// the platform's path turns along the joint and moves over onto it, so the arm's reach stops
/// growing with the joint's offset.
#[test]
fn a_seam_set_off_its_drawing_moves_the_platforms_path_onto_it() {
    let run = run_weld(&weld_scene_edited(
        "weld-skew-lane",
        40.0,
        &[
            ("seed: 7)", "seed: 7, skew_deg: 5.0)"),
            ("speed_mm_min: 600.0", "speed_mm_min: 1800.0"),
            (
                "hop_lift: 0.095,",
                "hop_lift: 0.095, lane_change: LaneChange(band: 0.01),",
            ),
            (
                "obstacles: [Bar(centre: (1.0, 1.9), size: (2.0, 0.09), height: 0.09)]",
                "obstacles: []",
            ),
        ],
    ));
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let lateral = m.lateral.unwrap();
    assert!(lateral.rms_mm <= 0.3 && lateral.max_mm <= 0.5, "{lateral:?}");
    assert!(m.standoff.unwrap().rms_mm <= 0.3, "{:?}", m.standoff);
    // The path turned toward the joint by about its skew, and moved over toward it.
    let (first, last) = (run.platform[0], *run.platform.last().unwrap());
    let turned = (last.pose_d[2] - first.pose_d[2]).to_degrees();
    assert!((3.0..7.0).contains(&turned), "the path turned {turned}°");
    let over = first.pose_d[0] - last.pose_d[0];
    assert!(over > 0.03, "the path moved {over} m over");
    // The record tallies the moves as the path took them.
    assert!(m.lane.moves >= 1 && m.lane.shift_mm > 30.0, "{:?}", m.lane);
    assert!((3.0..7.0).contains(&m.lane.turn_deg), "{:?}", m.lane);
    // Where the run ends the joint is 0.1 m off its drawing; the arm reaches across less than
    // 60 % of that (50 mm; without the lane change 93 mm, 91 %).
    let end = run.weld.len() - 1;
    let (reach, off) = (reach_across(&run, end), run.weld[end].wander);
    assert!(
        off > 0.09 && reach.abs() < 0.6 * off,
        "reach {reach} m for a joint {off} m off"
    );
}

/// The same joint with the bead across it: the crossing creeps straight ahead, so no move may
/// be under way when it begins. The arm reaches past the band, but the lidar sees the bead
/// 0.69 m ahead at 5 s and 0.46 m at 29 s: at most 0.4 m before a crossing can begin, and the
/// move it would take (58 mm over, 3.8°: 0.77 m of path, and 0.2 m to settle) would run into
/// it, so none is made.
#[test]
fn no_lane_move_runs_into_a_crossing() {
    let run = run_weld(&weld_scene_edited(
        "weld-lane-crossing",
        30.0,
        &[
            ("seed: 7)", "seed: 7, skew_deg: 5.0)"),
            (
                "hop_lift: 0.095,",
                "hop_lift: 0.095, lane_change: LaneChange(band: 0.01),",
            ),
        ],
    ));
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let reach = reach_across(&run, run.weld.len() - 1);
    assert!(reach.abs() > 0.015, "the arm reaches {reach} m across: a move was due");
    let seen = run.crossing.iter().map(|c| c.lidar).fold(f64::INFINITY, f64::min);
    assert!(seen < 1.0, "the lidar saw the bead {seen} m ahead");
    assert_eq!(m.lane.moves, 0, "{:?}", m.lane);
}

#[test]
fn a_seam_set_off_its_drawing_is_welded_by_the_arm_reaching_for_it() {
    // The real joint turned 5° off its drawn line (plates set down off their layout): 35 mm
    // off it 0.4 m up the seam. The platform follows the drawn line; the arm takes the rest.
    let run = run_weld(&weld_scene_edited(
        "weld-skew",
        24.0,
        &[
            ("seed: 7)", "seed: 7, skew_deg: 5.0)"),
            ("speed_mm_min: 600.0", "speed_mm_min: 1200.0"),
        ],
    ));
    assert!(run.fault.is_none(), "{:?}", run.fault);
    let m = WeldMetrics::compute(&run.weld, 0.001, None);
    let (lateral, standoff) = (m.lateral.unwrap(), m.standoff.unwrap());
    assert!(m.arc_seconds > 15.0, "{m:?}");
    assert!(lateral.rms_mm <= 0.3 && lateral.max_mm <= 0.5, "{lateral:?}");
    assert!(standoff.rms_mm <= 0.3, "{standoff:?}");
    let off = run.weld.iter().rev().find(|s| s.arc).unwrap().wander;
    assert!(off > 0.025, "the joint is {off} m off its drawing where the weld ended");
}
