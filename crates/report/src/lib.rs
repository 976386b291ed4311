//! Run outputs: CSV traces, `metrics.json`, PNG plots and the paper's claims table.
//!
//! Owns every file a run writes and the numbers derived from a finished trace. It is called
//! after the tick loop, never from it.
//!
//! Architecture invariant: reads traces, never the ECS world; the metrics themselves are
//! the pure functions of `ferroclimb_control::metrics`.

pub mod claims;
pub mod csv;
pub mod metrics;
pub mod plot;

pub use claims::{Claim, Verdict, platform_claims, table};
pub use metrics::{PlatformMetrics, Settling};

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

use ferroclimb_core::PlatformSample;
use serde::Serialize;

/// One controller's finished run, as the report needs it.
pub struct RunRecord<'a> {
    /// Controller name.
    pub name: &'a str,
    /// Its samples.
    pub samples: &'a [PlatformSample],
    /// The fault that ended it early, if any.
    pub fault: Option<String>,
}

/// What a report wrote and computed.
#[derive(Clone, Debug, Serialize)]
pub struct Outputs {
    /// Scene name.
    pub scene: String,
    /// Control period, s.
    pub dt: f64,
    /// Metrics per controller.
    pub controllers: BTreeMap<String, PlatformMetrics>,
    /// The §4.1 claims, when the scene has controllers `new` and `traditional`.
    pub claims: Vec<Claim>,
    /// Files written.
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

/// Writes `<name>.csv` per controller, `metrics.json`, the Figure 7–10 plots and
/// `scene.ron` (the expanded scene the run used) into `dir`.
pub fn write_platform_outputs(
    dir: &Path,
    scene: &str,
    dt: f64,
    d_true: f64,
    runs: &[RunRecord<'_>],
    expanded_scene: &str,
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
    for r in runs {
        put(
            &format!("{}.csv", r.name),
            csv::platform_csv(r.samples).as_bytes(),
            &mut files,
        )?;
        controllers.insert(
            r.name.to_string(),
            PlatformMetrics::compute(r.samples, dt, d_true, r.fault.clone()),
        );
    }
    let claims = match (controllers.get("new"), controllers.get("traditional")) {
        (Some(n), Some(t)) => platform_claims(n, t, d_true),
        _ => Vec::new(),
    };
    let outputs = Outputs {
        scene: scene.to_string(),
        dt,
        controllers,
        claims,
        files: Vec::new(),
    };
    let json = serde_json::to_string_pretty(&outputs).map_err(|e| ReportError::Plot {
        path: "metrics.json".into(),
        message: e.to_string(),
    })?;
    put("metrics.json", json.as_bytes(), &mut files)?;

    let series: Vec<plot::Series<'_>> = runs
        .iter()
        .map(|r| plot::Series {
            name: r.name,
            samples: r.samples,
        })
        .collect();
    type Figure = fn(&Path, &[plot::Series<'_>]) -> Result<(), ReportError>;
    let figures: [(&str, Figure); 4] = [
        ("fig7_tracking_errors.png", plot::tracking_errors),
        ("fig8_centroid_estimate.png", plot::centroid_estimate),
        ("fig9_velocity_errors.png", plot::velocity_errors),
        ("fig10_trajectory.png", plot::trajectory),
    ];
    for (name, draw) in figures {
        let path = dir.join(name);
        draw(&path, &series)?;
        files.push(path);
    }
    Ok(Outputs { files, ..outputs })
}
