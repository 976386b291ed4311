//! The `ferroclimb` binary as a user runs it: outputs, exit codes and error messages.

mod common;

use common::{ferroclimb, root, temp};

#[test]
fn run_writes_csvs_metrics_plots_and_prints_the_claims() {
    let out = temp("run");
    let o = ferroclimb(&["run", "scenes/paper_platform.ron", "--out", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    for name in ["new", "traditional"] {
        let csv = std::fs::read_to_string(out.join(format!("{name}.csv"))).unwrap();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next(),
            Some("t,x,y,theta,x_d,y_d,theta_d,x_e,y_e,theta_e,s1,s2,v,omega,d_hat")
        );
        assert_eq!(lines.count(), 10_000);
    }
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let new = &metrics["controllers"]["new"];
    for sig in ["x_e", "y_e", "theta_e", "v_e", "omega_e"] {
        for thr in ["0.05", "0.01", "0.001"] {
            assert!(!new["settling"][sig][thr].is_null(), "settling {sig} {thr}");
        }
    }
    assert!(new["d_hat_final"].is_f64());
    assert!(new["hf_rms_above_50hz"]["omega"].is_f64() && new["total_variation"]["v"].is_f64());
    assert_eq!(metrics["claims"].as_array().map(Vec::len), Some(5));
    for png in [
        "fig7_tracking_errors",
        "fig8_centroid_estimate",
        "fig9_velocity_errors",
        "fig10_trajectory",
    ] {
        let bytes = std::fs::read(out.join(format!("{png}.png"))).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
    assert!(stdout.contains("| claim | measured | verdict |"), "{stdout}");
    let expanded = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    assert!(
        expanded.contains("Inline(\n                pair: Front,"),
        "the expanded scene is kept beside the results"
    );
}

#[test]
fn check_says_where_a_welds_platform_turns_and_what_the_arm_takes_up() {
    let o = ferroclimb(&["check", "scenes/weld_arc.ron"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains(
            "  weld `weld`: seam `butt`, 2.639 m, 1 corner(s) ahead of its start\n    point 1: turns -20.0°, rounded at 3.00 m; the platform's arc takes 0.982 m either side, the trailing torch carried 19.8 mm off the seam"
        ),
        "{out}"
    );
}

#[test]
fn check_accepts_the_paper_scene_and_refuses_a_bad_one_with_its_position() {
    let o = ferroclimb(&["check", "scenes/paper_platform.ron"]);
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        "ok: scenes/paper_platform.ron: scene `paper_platform`, 2 controller(s), 10000 ticks of 0.001 s\n"
    );

    let dir = temp("check");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, "Scene(\n    name: \"x\",\n    robots: (),\n)\n").unwrap();
    let o = ferroclimb(&["check", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.starts_with(&format!(
            "error: {}:3:5: Unexpected field named `robots` in `Scene`",
            bad.display()
        )),
        "{stderr}"
    );
}

#[test]
fn scene_expand_prints_a_scene_that_checks() {
    let o = ferroclimb(&["scene", "expand", "scenes/paper_platform.ron"]);
    assert!(o.status.success());
    let dir = temp("expand");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("expanded.ron");
    std::fs::write(&path, &o.stdout).unwrap();
    let o = ferroclimb(&["check", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_faulted_run_exits_non_zero_and_keeps_what_it_recorded() {
    let dir = temp("fault");
    std::fs::create_dir_all(dir.join("parts")).unwrap();
    for part in ["wheel_pair.ron", "lift_leg.ron", "paper_robot.ron"] {
        std::fs::copy(root().join("scenes/parts").join(part), dir.join("parts").join(part)).unwrap();
    }
    let text = std::fs::read_to_string(root().join("scenes/paper_platform.ron")).unwrap();
    let scene = dir.join("fault.ron");
    std::fs::write(
        &scene,
        text.replace("backend: Model()", "backend: Model(inject: [NonFinitePose(at: 1.0)])"),
    )
    .unwrap();
    let out = dir.join("out");
    let o = ferroclimb(&["run", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("error: controller `new`: fault at t = 1.000 s (tick 1000): pose x reading is NaN"),
        "{stderr}"
    );
    let csv = std::fs::read_to_string(out.join("new.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1000);
}

/// A scene with a seam camera is refused by `launch` with the reason (its frames do not cross
/// between processes yet), before any process starts.
#[test]
fn log_record_refuses_a_state_step_of_zero() {
    let o = ferroclimb(&[
        "log",
        "record",
        "--prefix",
        "nobody/here",
        "--out",
        "/dev/null",
        "--state-every",
        "0",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--state-every 0; expected 1 or more"));
}

#[test]
fn log_record_refuses_a_run_its_scene_does_not_have() {
    let o = ferroclimb(&[
        "log",
        "record",
        "--prefix",
        "nobody/here",
        "--out",
        "/dev/null",
        "--scene",
        "scenes/paper_platform.ron",
        "--run",
        "nope",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("scenes/paper_platform.ron: no run `nope`"), "{err}");
}

#[test]
fn output_into_a_closed_pipe_ends_quietly_instead_of_panicking() {
    // `ferroclimb check … | head -0`: the reader is gone before the first line is written.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args(["check", "scenes/paper_platform.ron"])
        .current_dir(root())
        .stdout(writer)
        .output()
        .expect("run ferroclimb");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {stderr}", o.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bench_of_the_arm_times_the_cnn_against_its_runtime_shape_in_one_process() {
    let o = ferroclimb(&["bench", "scenes/paper_arm.ron", "--runs", "1"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    for line in [
        "CNN forward + backward + update, 62 parameters",
        "  CnnCompensator ",
        "  the same, shape at run time ",
        "ECS / bare = ",
    ] {
        assert!(stdout.contains(line), "`{line}` missing:\n{stdout}");
    }
    let ratio: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("  Table 3's shape as constants: "))
        .and_then(|r| r.strip_suffix("x faster"))
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no ratio:\n{stdout}"));
    assert!(ratio.is_finite() && ratio > 0.0, "{ratio}");
}
