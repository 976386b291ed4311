//! Turning on a wall (§4.2's turn): skid-steering with all six wheels down slides the rapier
//! robot down the wall; `turning: LiftEnds(mm)` raises the front and rear pairs while the
//! reference turns and lowers them on its straights. Bad settings are refused at their key.

mod common;

use common::{position_of, root, scene_dir};
use ferroclimb::{
    Simulation,
    core::robot::{LiftLeg, LiftLegExtension},
    plan,
    report::contacts::{PairContacts, WheelContacts},
    scene::Scene,
};

/// `scenes/paper_paths.ron` with only its `new_turn` run, `seconds` long, `turning` added to it.
fn turn_scene(test: &str, turning: Option<&str>, seconds: f64) -> Scene {
    turn_scene_edited(test, turning, seconds, &[])
}

/// [`turn_scene`] with each (from, to) of `edits` replaced once in its text.
fn turn_scene_edited(test: &str, turning: Option<&str>, seconds: f64, edits: &[(&str, &str)]) -> Scene {
    let dir = scene_dir(test);
    let text = std::fs::read_to_string(root().join("scenes/paper_paths.ron")).unwrap();
    let start = text.find("        Platform(\n            name: \"new_turn\"").unwrap();
    let end = start + text[start..].find("        ),\n").unwrap() + "        ),\n".len();
    let first = text.find("        Platform(\n").unwrap();
    let last = text.find("    ],\n    run:").unwrap();
    let mut turn = text[start..end].to_string();
    if let Some(t) = turning {
        turn = turn.replacen(
            "adaptive_law: Derived,",
            &format!("adaptive_law: Derived, turning: {t},"),
            1,
        );
    }
    let scene = format!("{}{turn}{}", &text[..first], &text[last..]).replacen(
        "duration: 130.0",
        &format!("duration: {seconds:?}"),
        1,
    );
    let scene = edits.iter().fold(scene, |text, (from, to)| {
        assert!(text.contains(from), "{from}");
        text.replacen(from, to, 1)
    });
    let path = dir.join("turn.ron");
    std::fs::write(&path, scene).unwrap();
    ferroclimb::load(&path).unwrap().scene
}

/// Runs the scene's one run: per tick the front, middle and rear legs' extension; the distance
/// of the controlled point from the reference's end at the end, m; and what the wheels'
/// contacts carried while the reference turned, with the magnets' mean total pull then, N.
fn run(scene: &Scene) -> (Vec<[f64; 3]>, f64, (PairContacts, f64)) {
    let p = plan(scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(scene, &p).unwrap();
    let ticks = (scene.run.duration.get() / scene.run.dt.get()).round() as u64;
    let mut out = Vec::new();
    for _ in 0..ticks {
        sim.step();
        let w = sim.world_mut();
        let mut legs = [0.0; 3];
        for (leg, ext) in w.query::<(&LiftLeg, &LiftLegExtension)>().iter(w) {
            legs[leg.pair.slot()] = ext.0;
        }
        out.push(legs);
    }
    let finished = sim.finish();
    let last = finished.platform.last().unwrap();
    let off = (last.pose[0] - last.pose_d[0]).hypot(last.pose[1] - last.pose_d[1]);
    let contacts = WheelContacts::compute(&finished.crossing, &finished.platform)
        .and_then(|c| c.turning)
        .expect("the rapier backend measures the contacts, and the reference turns");
    let pulls: Vec<f64> = finished.crossing.iter().map(|s| s.magnet_pull.iter().sum()).collect();
    let pull = pulls.iter().sum::<f64>() / pulls.len() as f64;
    (out, off, (contacts, pull))
}

#[test]
fn lifting_the_end_pairs_while_turning_ends_the_turn_on_its_end_where_skidding_slides_off_it() {
    // The arc takes 26.9 s at 700 mm/min; 4 s more for the robot to settle on its end.
    let (lifted, lifted_off, (lifted_contacts, pull)) =
        run(&turn_scene("turn-lifted", Some("LiftEnds(mm: 2.5)"), 31.0));
    let (_, skid_off, (skid_contacts, _)) = run(&turn_scene("turn-skid", None, 31.0));
    // Within the 10 mm (3.3 mm measured); skidding ends some 0.3 m off (357 mm at 130 s).
    assert!(lifted_off < 0.01, "lifting: {lifted_off} m from the end");
    assert!(skid_off > 0.2, "skidding: {skid_off} m from the end");
    // The wheels carry the magnets' whole pull (the weight lies in the wall), within the
    // contacts' give; skidding each pair carries about a third, raised the end pairs hand most
    // of theirs to the middle pair (measured: 1298 / 1546 / 1839 N skidding, about 320 / 3510 /
    // 850 N raised 3.5 mm).
    for c in [&lifted_contacts, &skid_contacts] {
        let load: f64 = c.mean_load_n.iter().sum();
        assert!(
            (load - pull).abs() < 0.03 * pull,
            "{load} N carried of {pull} N pulled: {c:?}"
        );
    }
    assert!(
        skid_contacts
            .mean_load_n
            .iter()
            .all(|l| (0.2..0.45).contains(&(l / pull))),
        "{skid_contacts:?}"
    );
    let [front, middle, rear] = lifted_contacts.mean_load_n;
    assert!(middle > 0.5 * pull, "{lifted_contacts:?}");
    assert!(
        front < 0.5 * skid_contacts.mean_load_n[0] && rear < skid_contacts.mean_load_n[2],
        "{lifted_contacts:?}"
    );
    // Raised while turning (from 1 s into the arc to 1 s before its end), the middle pair
    // down; all down again once the reference stands at its end.
    for (k, legs) in lifted.iter().enumerate() {
        let t = k as f64 * 0.001;
        if (1.0..25.5).contains(&t) {
            assert!(
                (legs[0] - 0.0025).abs() < 2e-4 && (legs[2] - 0.0025).abs() < 2e-4,
                "at {t} s: {legs:?}"
            );
        }
        assert!(legs[1].abs() < 1e-4, "the middle pair rose at {t} s: {legs:?}");
        if t > 29.0 {
            assert!(
                legs[0].abs() < 2e-4 && legs[2].abs() < 2e-4,
                "still raised at {t} s: {legs:?}"
            );
        }
    }
}

/// The turn scene with `turning` set, refused: the error with the temp folder stripped and
/// where it points.
fn refused(test: &str, text_edit: (&str, &str), turning: &str) -> (String, (usize, usize)) {
    let dir = scene_dir(test);
    let text = std::fs::read_to_string(root().join("scenes/paper_paths.ron"))
        .unwrap()
        .replacen(text_edit.0, text_edit.1, 1)
        .replacen(
            "adaptive_law: Derived,",
            &format!("adaptive_law: Derived, turning: {turning},"),
            1,
        );
    let path = dir.join("scene.ron");
    std::fs::write(&path, &text).unwrap();
    let err = ferroclimb::load(&path).expect_err("refused").to_string();
    (
        err.replace(&format!("{}/", dir.display()), ""),
        // The first controller's, not the scene's comment that names the key.
        position_of(&text, "turning: LiftEnds(mm"),
    )
}

/// The same turn to the left (its mirror image across the wall's vertical): the robot heads
/// along −x at its end, where a heading measured from the body's axis jumps from +π to −π while
/// the reference's goes on past π. Taken the plain way the heading error jumped by 2π there and
/// the controller spun the robot off its path (the turn ended 0.59 m off, sliding down the
/// wall); taken the short way round, the left turn ends as the right one does (3.0 mm against
/// 3.3 mm, measured).
#[test]
fn a_left_turn_through_heading_pi_ends_like_the_right_turn() {
    let scene = turn_scene_edited(
        "turn-left",
        Some("LiftEnds(mm: 2.5)"),
        31.0,
        &[("degrees: -90.0", "degrees: 90.0")],
    );
    let (_, off, _) = run(&scene);
    assert!(off < 0.01, "the left turn ends {off} m from its end");
    // And it is the left turn: the reference ends heading along −x.
    let p = plan(&scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    for _ in 0..31_000 {
        sim.step();
    }
    let last = *sim.finish().platform.last().unwrap();
    assert!(
        (last.pose_d[2].abs() - std::f64::consts::PI).abs() < 1e-6,
        "{:?}",
        last.pose_d
    );
    assert!(last.pose[0] < 0.85, "ends left of its start: {:?}", last.pose);
}

/// Raised 3.5 mm, the end pairs leave the robot turning about its middle axle, under its
/// geometric centre; the controller steers by that axle while they are up, and with the
/// reference path the centre's too (`d: 0.0`; the controller's d̂ from the paper's 0.06) the
/// turn ends on its end in every orientation on the wall: started heading
/// up, down or along +x, turning either way, each set on the wall turning at once (measured at
/// 40 s: 3.5–5.9 mm; with the paper's offsets only the turns started heading up end within
/// 10 mm, the others 32–371 mm off). The legs wait for the robot to settle on its magnets and
/// back off where a raised pair works off the steel.
#[test]
fn turning_about_the_middle_axle_ends_the_turn_in_every_orientation() {
    let up = "theta: 1.5707963267948966";
    for (name, heading, degrees) in [
        ("up-right", "1.5707963267948966", "-90.0"),
        ("up-left", "1.5707963267948966", "90.0"),
        ("down-right", "-1.5707963267948966", "-90.0"),
        ("down-left", "-1.5707963267948966", "90.0"),
        ("along-x-left", "0.0", "90.0"),
        ("along-x-right", "0.0", "-90.0"),
    ] {
        let theta = format!("theta: {heading}");
        let pieces = format!("pieces: [Arc(radius_mm: 200.0, degrees: {degrees})], d: 0.0)");
        let scene = turn_scene_edited(
            &format!("turn-pivot-{name}"),
            Some("LiftEnds(mm: 3.5)"),
            31.0,
            &[
                (up, &theta),
                (up, &theta),
                ("pieces: [Arc(radius_mm: 200.0, degrees: -90.0)], d: 0.025)", &pieces),
            ],
        );
        let (_, off, _) = run(&scene);
        assert!(off < 0.01, "{name}: {off} m from the end");
    }
}

#[test]
fn turning_settings_the_robot_cannot_do_are_refused_at_their_key() {
    let (err, (l, c)) = refused(
        "turning-model",
        ("backend: Rapier(),", "backend: Model(),"),
        "LiftEnds(mm: 2.5)",
    );
    assert!(
        err.starts_with(&format!(
            "scene.ron:{l}:{c}: controller `new_path1`: turning LiftEnds: expected a backend with legs"
        )),
        "{err}"
    );
    let (err, (l, c)) = refused(
        "turning-crossing",
        (
            "gamma: 0.1, d_hat0: 0.06,",
            "gamma: 0.1, d_hat0: 0.06, crossing: Crossing(),",
        ),
        "LiftEnds(mm: 2.5)",
    );
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: controller `new_path1`: turning LiftEnds: the crossing sequence moves the legs too; expected one of turning and crossing"
        )
    );
    let (err, (l, c)) = refused(
        "turning-hull",
        (
            "gravity: (0.0, -9.81, 0.0), surface: Plane(normal: (0.0, 0.0, 1.0))",
            "gravity: (0.0, 0.0, -9.81), surface: Cylinder(radius: 3.0)",
        ),
        "LiftEnds(mm: 2.5)",
    );
    assert_eq!(
        err,
        format!(
            "scene.ron:{l}:{c}: controller `new_path1`: turning LiftEnds: on a Cylinder hull the legs follow its curvature; expected a Plane surface"
        )
    );
    let (err, (l, c)) = refused("turning-stroke", ("", ""), "LiftEnds(mm: 500.0)");
    assert!(
        err.starts_with(&format!(
            "scene.ron:{l}:{c}: controller `new_path1`: turning LiftEnds: 500 mm is more than the legs' stroke"
        )),
        "{err}"
    );
}

/// Raised too far (10 mm) the front pair leaves the wall (the robot would stand on a line and
/// tip off): both end pairs are put down at once, for the rest of the turn.
#[test]
fn a_raised_pair_that_leaves_the_wall_is_put_down_for_the_rest_of_the_turn() {
    let scene = turn_scene("turn-too-high", Some("LiftEnds(mm: 10.0)"), 8.0);
    let p = plan(&scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    let mut highest = 0.0f64;
    let mut last = [0.0; 3];
    for _ in 0..8000 {
        sim.step();
        let w = sim.world_mut();
        for (leg, ext) in w.query::<(&LiftLeg, &LiftLegExtension)>().iter(w) {
            let i = leg.pair.slot();
            last[i] = ext.0;
            highest = highest.max(ext.0);
        }
    }
    let state = *sim.world().resource::<ferroclimb_plugin_control::TurnLegs>();
    assert_eq!(state.put_down_turns, 1, "{state:?}");
    assert!(state.put_down);
    assert!(
        highest > 0.002 && highest < 0.010,
        "raised to {highest} m before it was put down"
    );
    assert!(last.iter().all(|e| e.abs() < 1e-4), "not down at the end: {last:?}");
}

/// The adhesion check, end to end: the robot stands on its magnets with a margin of 2.86 (μ·N
/// against its weight); asked to keep 3.0 the pairs never rise, the turn is put down once and
/// no tick counts as raised. With the default 1.5 they rise, and every tick they are up was
/// checked (the least margin then is a number, not the ∞ of none).
#[test]
fn pairs_rise_only_while_the_adhesion_margin_keeps_the_least_allowed() {
    let legs_and_state = |test: &str, turning: &str| {
        let scene = turn_scene(test, Some(turning), 6.0);
        let p = plan(&scene).into_iter().next().unwrap();
        let mut sim = Simulation::planned(&scene, &p).unwrap();
        let mut highest = 0.0f64;
        for _ in 0..6000 {
            sim.step();
            let w = sim.world_mut();
            for (_, ext) in w.query::<(&LiftLeg, &LiftLegExtension)>().iter(w) {
                highest = highest.max(ext.0);
            }
        }
        (highest, *sim.world().resource::<ferroclimb_plugin_control::TurnLegs>())
    };
    let (highest, state) = legs_and_state("turn-margin-high", "LiftEnds(mm: 3.5, min_margin: 3.0)");
    assert!(highest < 1e-4, "raised to {highest} m with too little margin");
    assert_eq!(state.put_down_turns, 1, "{state:?}");
    assert_eq!(state.least_margin_raised, f64::INFINITY, "{state:?}");
    let (highest, state) = legs_and_state("turn-margin-default", "LiftEnds(mm: 3.5)");
    assert!(highest > 0.003, "not raised: {highest} m");
    assert_eq!(state.put_down_turns, 0, "{state:?}");
    assert!((1.5..3.0).contains(&state.least_margin_raised), "{state:?}");
}
