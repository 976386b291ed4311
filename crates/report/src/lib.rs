//! Run outputs: CSV traces, `metrics.json`, PNG plots and the paper's claims table.
//!
//! Owns every file a run writes and the numbers derived from a finished trace. It is called
//! after the tick loop, never from it.
//!
//! Architecture invariant: reads traces, never the ECS world; the metrics themselves are
//! the pure functions of `ferroclimb_control::metrics`.

pub mod arm;
pub mod claims;
pub mod contacts;
pub mod crossing;
pub mod csv;
pub mod metrics;
pub mod plot;
pub mod run;
pub mod sweep;
pub mod trace_file;
pub mod weld;

pub use claims::{Claim, Verdict, platform_claims, table};
pub use metrics::{PlatformMetrics, Settling};
pub use run::{FinishedRun, RunFault, RunKind};

/// An output file that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system error.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Plot rendering error.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The file.
        path: String,
        /// The cause.
        message: String,
    },
}

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use ferroclimb_core::{ArmSample, PlatformSample};
use serde::Serialize;

/// The metrics of one run.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ControllerMetrics {
    /// A platform run.
    Platform(PlatformMetrics),
    /// An arm run.
    Arm(arm::ArmMetrics),
}

/// What a report wrote and computed.
#[derive(Clone, Debug, Serialize)]
pub struct Outputs {
    /// Scene name.
    pub scene: String,
    /// Control period, s.
    pub dt: f64,
    /// Metrics per run.
    pub controllers: BTreeMap<String, ControllerMetrics>,
    /// The paper's claims: §4.1 when the scene has `new` and `traditional`, §4.3 when it has
    /// `cnn` and `smc`.
    pub claims: Vec<Claim>,
    /// Obstacle-crossing metrics per run that crossed (physics scenes).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub crossing: BTreeMap<String, crossing::CrossingMetrics>,
    /// Weld metrics per weld run.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub weld: BTreeMap<String, weld::WeldMetrics>,
    /// Files written.
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

/// A finished run's metrics (a weld's are its platform's; its weld metrics are
/// [`weld::WeldMetrics`]), its trace taken every `dt` s, with true centroid offset `d_true`.
pub fn metrics_of(r: &FinishedRun, dt: f64, d_true: f64) -> ControllerMetrics {
    let fault = r.fault.as_ref().map(RunFault::to_string);
    match r.kind {
        RunKind::Platform | RunKind::Weld => {
            ControllerMetrics::Platform(PlatformMetrics::compute(&r.platform, dt, d_true, fault))
        }
        RunKind::Arm => ControllerMetrics::Arm(arm::ArmMetrics::compute(&r.arm, dt, fault)),
    }
}

/// Writes `<name>.csv` per run (and a weld's `<name>_arm.csv` and `<name>_weld.csv`),
/// `metrics.json`, the paper's figures for each kind of run (7–10 for the platform and a
/// weld's platform, 12–14 for the arm), the weld's plots and `scene.ron` (the expanded scene)
/// into `dir`.
pub fn write_outputs(
    dir: &Path,
    scene: &str,
    dt: f64,
    d_true: f64,
    runs: &[FinishedRun],
    expanded_scene: &str,
    gravity: [f64; 3],
) -> Result<Outputs, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut files = Vec::new();
    let put = |name: &str, bytes: &[u8], files: &mut Vec<PathBuf>| {
        let path = dir.join(name);
        csv::write_atomic(&path, bytes).map(|()| files.push(path))
    };
    put("scene.ron", expanded_scene.as_bytes(), &mut files)?;
    let mut controllers = BTreeMap::new();
    let mut crossing_metrics = BTreeMap::new();
    let (mut platform, mut arms, mut welds) = (Vec::new(), Vec::new(), Vec::new());
    let mut weld_metrics = BTreeMap::new();
    for r in runs {
        let fault = r.fault.as_ref().map(RunFault::to_string);
        let metrics = metrics_of(r, dt, d_true);
        let text = match r.kind {
            RunKind::Platform => {
                platform.push(plot::Series {
                    name: &r.name,
                    samples: &r.platform,
                });
                csv::platform_csv(&r.platform)
            }
            RunKind::Arm => {
                arms.push(plot::Series {
                    name: &r.name,
                    samples: &r.arm,
                });
                arm::arm_csv(&r.arm)
            }
            // The platform's record under the run's name, the arm's and the weld's beside it.
            RunKind::Weld => {
                let s = &r.platform;
                platform.push(plot::Series {
                    name: &r.name,
                    samples: s,
                });
                welds.push(plot::Series {
                    name: &r.name,
                    samples: &r.weld,
                });
                put(
                    &format!("{}_arm.csv", r.name),
                    arm::arm_csv(&r.arm).as_bytes(),
                    &mut files,
                )?;
                put(
                    &format!("{}_weld.csv", r.name),
                    weld::weld_csv(&r.weld).as_bytes(),
                    &mut files,
                )?;
                weld_metrics.insert(r.name.to_string(), weld::WeldMetrics::compute(&r.weld, dt, fault));
                csv::platform_csv(s)
            }
        };
        put(&format!("{}.csv", r.name), text.as_bytes(), &mut files)?;
        controllers.insert(r.name.to_string(), metrics);
        if !r.crossing.is_empty() {
            put(
                &format!("{}_crossing.csv", r.name),
                crossing::crossing_csv(&r.crossing).as_bytes(),
                &mut files,
            )?;
            let mut m = crossing::CrossingMetrics::compute(&r.crossing, gravity);
            m.wheel_contacts = contacts::WheelContacts::compute(&r.crossing, &r.platform);
            crossing_metrics.insert(r.name.to_string(), m);
            let png = dir.join(format!("{}_legs.png", r.name));
            crossing::leg_timeline(
                &png,
                &[plot::Series {
                    name: &r.name,
                    samples: &r.crossing,
                }],
            )?;
            files.push(png);
        }
    }
    let mut claims = Vec::new();
    if let (Some(ControllerMetrics::Platform(n)), Some(ControllerMetrics::Platform(t))) =
        (controllers.get("new"), controllers.get("traditional"))
    {
        claims.extend(platform_claims(n, t, d_true));
    }
    if let (Some(ControllerMetrics::Arm(c)), Some(ControllerMetrics::Arm(s))) =
        (controllers.get("cnn"), controllers.get("smc"))
    {
        let robust = match controllers.get("smc_robust") {
            Some(ControllerMetrics::Arm(r)) => Some(r),
            _ => None,
        };
        let variant = match controllers.get("cnn_output_per_sample") {
            Some(ControllerMetrics::Arm(v)) => Some(v),
            _ => None,
        };
        claims.extend(arm::arm_claims(c, s, robust, variant));
    }
    let outputs = Outputs {
        scene: scene.to_string(),
        dt,
        controllers,
        claims,
        crossing: crossing_metrics,
        weld: weld_metrics,
        files: Vec::new(),
    };
    let json = serde_json::to_string_pretty(&outputs).map_err(|e| ReportError::Plot {
        path: "metrics.json".into(),
        message: e.to_string(),
    })?;
    put("metrics.json", json.as_bytes(), &mut files)?;

    type Figure<T> = fn(&Path, &[plot::Series<'_, T>]) -> Result<(), ReportError>;
    if !platform.is_empty() {
        let figures: [(&str, Figure<PlatformSample>); 4] = [
            ("fig7_tracking_errors.png", plot::tracking_errors),
            ("fig8_centroid_estimate.png", plot::centroid_estimate),
            ("fig9_velocity_errors.png", plot::velocity_errors),
            ("fig10_trajectory.png", plot::trajectory),
        ];
        for (name, draw) in figures {
            draw(&dir.join(name), &platform)?;
            files.push(dir.join(name));
        }
    }
    if !arms.is_empty() {
        let figures: [(&str, Figure<ArmSample>); 3] = [
            ("fig12_joint_tracking.png", plot::joint_tracking),
            ("fig13_joint_errors.png", plot::joint_errors),
            ("fig14_joint_torques.png", plot::joint_torques),
        ];
        for (name, draw) in figures {
            draw(&dir.join(name), &arms)?;
            files.push(dir.join(name));
        }
    }
    if !welds.is_empty() {
        let figures: [(&str, Figure<ferroclimb_core::WeldSample>); 2] =
            [("weld_path.png", weld::seam_path), ("weld_errors.png", weld::errors)];
        for (name, draw) in figures {
            draw(&dir.join(name), &welds)?;
            files.push(dir.join(name));
        }
        weld::speed(&dir.join("weld_speed.png"), &welds, dt)?;
        files.push(dir.join("weld_speed.png"));
    }
    Ok(Outputs { files, ..outputs })
}
