//! `ferroclimb tune` end to end: the same search for a seed whatever the threads, a stopped
//! search resumed to exactly the uninterrupted one, a tuned scene that loads and runs, and
//! refusals that say what is wrong.

mod common;

use common::{ferroclimb, ok, temp};

const PARAMS: &str = "controllers[new].law_v.k1=0.1..5, controllers[new].law_omega.k1=0.1..5";

fn tune(out: &std::path::Path, budget: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "tune",
        "scenes/paper_platform.ron",
        "--run",
        "new",
        "--params",
        PARAMS,
        "--budget",
        budget,
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&ferroclimb(&args))
}

fn costs(said: &str) -> (f64, f64) {
    let line = said.lines().find(|l| l.starts_with("cost: ")).expect("a cost line");
    let nums: Vec<f64> = line.split_whitespace().filter_map(|w| w.parse().ok()).collect();
    (nums[0], nums[1])
}

#[test]
fn a_tune_is_the_same_on_one_thread_or_two_and_resumes_exactly() {
    let (straight, stopped) = (temp("tune-straight"), temp("tune-stopped"));
    let said = tune(&straight, "24", &["--jobs", "2"]);
    tune(&stopped, "12", &["--jobs", "1"]);
    let half = std::fs::read_to_string(stopped.join("tune.csv")).unwrap();
    assert_eq!(half.lines().count(), 1 + 2, "two generations of 6:\n{half}");
    let resumed = tune(&stopped, "24", &["--jobs", "1", "--resume"]);
    let a = std::fs::read_to_string(straight.join("tune.csv")).unwrap();
    let b = std::fs::read_to_string(stopped.join("tune.csv")).unwrap();
    assert_eq!(a, b, "{said}\n{resumed}");
    assert_eq!(a.lines().count(), 1 + 4);
    assert_eq!(
        std::fs::read_to_string(straight.join("tuned.ron")).unwrap(),
        std::fs::read_to_string(stopped.join("tuned.ron")).unwrap()
    );
    // The scene's own gains are where it starts: the tuned cost is never worse.
    let (own, tuned) = costs(&said);
    assert!(tuned <= own, "{said}");
    // The tuned scene is a scene: it checks, and both scenes' outputs are there.
    let o = ferroclimb(&["check", straight.join("tuned.ron").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["scene/metrics.json", "tuned/metrics.json", "tune_state.json"] {
        assert!(straight.join(f).exists(), "{f}");
    }
    assert!(said.contains("| controllers[new].law_v.k1 | 1.00000 | "), "{said}");
}

#[test]
fn a_resume_of_another_tune_and_bad_parameters_are_refused() {
    let out = temp("tune-bad");
    tune(&out, "6", &[]);
    let o = ferroclimb(&[
        "tune",
        "scenes/paper_platform.ron",
        "--run",
        "new",
        "--params",
        "controllers[new].law_v.k1=0.1..4",
        "--out",
        out.to_str().unwrap(),
        "--resume",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("tune_state.json is the state of another tune"),
        "{err}"
    );
    // A state whose chattering bounds do not cover this tune's cases (as written before each
    // robustness sample had its own) is refused, not indexed past its end.
    let state = out.join("tune_state.json");
    let mut saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&state).unwrap()).unwrap();
    saved["bounds"] = serde_json::json!([]);
    std::fs::write(&state, saved.to_string()).unwrap();
    let mut args = vec!["tune", "scenes/paper_platform.ron", "--run", "new", "--params", PARAMS];
    args.extend([
        "--budget",
        "6",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--resume",
    ]);
    let o = ferroclimb(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("holds chattering bounds for 0 case(s), this tune has 1"),
        "{err}"
    );
    for (args, says) in [
        (
            vec!["--run", "new", "--params", "controllers[new].law_v.k1=1|2"],
            "--params `controllers[new].law_v.k1`: a range LO..HI, not a choice",
        ),
        (
            vec!["--run", "new", "--params", "controllers[new].law_v.k1*=0.5..2"],
            "not as a factor",
        ),
        (
            vec!["--params", "controllers[new].law_v.k1=0.5..2"],
            "--run: which run to tune? The scene's runs are new, traditional",
        ),
        (
            vec!["--run", "new", "--params", "controllers[new].law_v.k9=0.5..2"],
            "--params `controllers[new].law_v.k9=0.5..2`: path `controllers[new].law_v.k9`: `controllers[new].law_v` has no field `k9`",
        ),
        (
            vec![
                "--run",
                "new",
                "--params",
                "controllers[new].law_v.k1=0.5..2",
                "--robust",
                "d=0..0.05",
            ],
            "--robust needs --robust-samples N",
        ),
    ] {
        let mut all = vec!["tune", "scenes/paper_platform.ron", "--out", out.to_str().unwrap()];
        all.extend(args);
        let o = ferroclimb(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{all:?}: {err}");
    }
}
