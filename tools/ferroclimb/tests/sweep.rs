//! `ferroclimb sweep` end to end: the same numbers for a seed whatever the threads, a worst
//! case that reruns to its own numbers, refusals that say what is wrong, and Ctrl-C that keeps
//! what finished.

mod common;

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
    time::{Duration, Instant},
};

use common::{ferroclimb, ok, temp};

fn sweep(out: &std::path::Path, seed: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "sweep",
        "scenes/paper_platform.ron",
        "--vary",
        "d=0.01..0.05, masses=0.5..1.5",
        "--vary",
        "controllers[new].law_v.k1=0.5|1.0|2.0",
        "--run",
        "new",
        "--samples",
        "6",
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&ferroclimb(&args))
}

#[test]
fn a_sweep_gives_the_same_numbers_for_its_seed_on_one_thread_or_two() {
    let (one, two) = (temp("sweep-one"), temp("sweep-two"));
    sweep(&one, "11", &["--jobs", "1"]);
    let said = sweep(&two, "11", &["--jobs", "2"]);
    let a = std::fs::read_to_string(one.join("sweep.csv")).unwrap();
    let b = std::fs::read_to_string(two.join("sweep.csv")).unwrap();
    assert_eq!(a, b, "{said}");
    let lines: Vec<&str> = a.lines().collect();
    assert_eq!(lines.len(), 7, "a header and one row per sample:\n{a}");
    assert!(lines[0].starts_with("sample,d,masses,controllers[new].law_v.k1,run,ok,fault,settle_x_e,"));
    // Each row's values are in their ranges, and they differ between samples.
    let rows: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
    for r in &rows {
        let (d, m, k): (f64, f64, f64) = (r[1].parse().unwrap(), r[2].parse().unwrap(), r[3].parse().unwrap());
        assert!((0.01..=0.05).contains(&d) && (0.5..=1.5).contains(&m) && [0.5, 1.0, 2.0].contains(&k));
    }
    assert_ne!(rows[0][1], rows[1][1]);
    // Another seed, other draws.
    let other = temp("sweep-other");
    sweep(&other, "12", &[]);
    assert_ne!(std::fs::read_to_string(other.join("sweep.csv")).unwrap(), a);
    for f in ["summary.json", "worst.ron", "sweep_d.png", "sweep_masses.png"] {
        assert!(two.join(f).exists(), "{f}:\n{said}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["summary"]["finished"], 6);
    assert_eq!(summary["varied"][1]["paths"][2], "robot.arm.joints[*].link_mass");
}

#[test]
fn the_worst_sample_reruns_to_its_own_numbers() {
    let out = temp("sweep-worst");
    let said = sweep(&out, "11", &[]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let worst = summary["summary"]["worst"][0].as_u64().unwrap();
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1 + worst as usize).unwrap().split(',').collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];

    let rerun = temp("sweep-worst-rerun");
    // A failed worst case makes `run` exit 1 only for a fault; the metrics are written anyway.
    let o = ferroclimb(&[
        "run",
        out.join("worst.ron").to_str().unwrap(),
        "--out",
        rerun.to_str().unwrap(),
    ]);
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(rerun.join("metrics.json")).unwrap())
        .unwrap_or_else(|e| panic!("{e}: {}\n{said}", String::from_utf8_lossy(&o.stderr)));
    let new = &m["controllers"]["new"];
    for (column, key) in [
        ("settle_x_e", "x_e"),
        ("settle_y_e", "y_e"),
        ("settle_theta_e", "theta_e"),
    ] {
        let rerun = new["settling"][key]["0.01"]
            .as_f64()
            .map_or(String::new(), |t| format!("{t:?}"));
        assert_eq!(col(column), rerun, "{column}\n{said}");
    }
    assert_eq!(col("d_hat_end"), format!("{:?}", new["d_hat_final"].as_f64().unwrap()));
    assert_eq!(
        col("max_y_e_after_2s"),
        format!("{:?}", new["max_error_after_2s"]["y_e"].as_f64().unwrap())
    );
}

#[test]
fn bad_sweeps_are_refused_with_what_is_wrong() {
    let out = temp("sweep-bad");
    for (vary, says) in [
        (
            "robot.body.mas=1..2",
            "--vary `robot.body.mas=1..2`: path `robot.body.mas`: `robot.body` has no field `mas`; it has: mass, size, centroid_offset, payload, belly",
        ),
        (
            "friction=0.8..0.4",
            "--vary `friction=0.8..0.4`: the range's low end 0.8 is above its high end 0.4",
        ),
        (
            "world.surface=1..2",
            "leads to `Plane( normal: (0.0, 0.0, 1.0), )`, not a number",
        ),
        ("friction", "expected NAME=LO..HI, NAME*=LO..HI or NAME=a|b|c"),
    ] {
        let o = ferroclimb(&[
            "sweep",
            "scenes/paper_platform.ron",
            "--vary",
            vary,
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{vary}: {err}");
    }
    let o = ferroclimb(&[
        "sweep",
        "scenes/paper_platform.ron",
        "--vary",
        "d=0..0.05",
        "--run",
        "smc",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--run `smc`: the scene's runs are new, traditional"));
    let o = ferroclimb(&[
        "sweep",
        "scenes/paper_platform.ron",
        "--vary",
        "d=0..0.05",
        "--samples",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--samples: at least 1"));
}

#[test]
fn a_value_the_scene_does_not_allow_is_a_failed_sample_with_the_loaders_reason() {
    let out = temp("sweep-refused");
    let said = ok(&ferroclimb(&[
        "sweep",
        "scenes/paper_platform.ron",
        "--vary",
        "run.dt=-0.002..-0.001",
        "--run",
        "new",
        "--samples",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(said.contains("2 of 2 samples, 2 runs: 0 succeeded (0.0 %)"), "{said}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert!(
        row.contains(",new,false,\"the sampled scene is refused: ") && row.contains("dt"),
        "{row}"
    );
}

#[test]
fn ctrl_c_stops_a_sweep_and_keeps_what_finished() {
    let out = temp("sweep-interrupted");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(common::root())
        .args([
            "sweep",
            "scenes/paper_platform.ron",
            "--vary",
            "d=0.01..0.05",
            "--run",
            "new",
            "--samples",
            "100000",
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupted once it has finished a sample (its first progress line), within a minute.
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let start = Instant::now();
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60).saturating_sub(start.elapsed()))
            .expect("a progress line within a minute");
        if line.starts_with("sweep: ") {
            break;
        }
    }
    assert!(
        Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let said: Vec<String> = stdout.lines().map_while(Result::ok).collect();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the sweep stops within a minute"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let said = said.join("\n");
    assert!(status.success(), "{said}");
    assert!(
        said.contains("stopped after ") && said.contains(" of 100000 samples (interrupted)"),
        "{said}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!(rows > 0 && rows < 100000, "{rows}");
    // The rows kept are the first samples, in order.
    for (k, line) in csv.lines().skip(1).enumerate() {
        assert!(line.starts_with(&format!("{k},")), "{line}");
    }
}
