//! Metrics of a platform run (docs/equations.md §3), as written to `metrics.json`.

use std::collections::BTreeMap;

use ferroclimb_control::metrics::{self as m, Settling as S};
use ferroclimb_core::PlatformSample;
use serde::Serialize;

/// Settling thresholds reported for every signal.
pub const THRESHOLDS: [f64; 3] = [0.05, 0.01, 0.001];

/// Settling time in JSON: seconds, or `"never"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Settling {
    /// Settled at this time, s.
    At(f64),
    /// Never settled.
    Never(&'static str),
}

impl From<S> for Settling {
    fn from(s: S) -> Self {
        match s {
            S::At(t) => Self::At(t),
            S::Never => Self::Never("never"),
        }
    }
}

impl Settling {
    /// The time, if it settled.
    pub fn time(self) -> Option<f64> {
        match self {
            Self::At(t) => Some(t),
            Self::Never(_) => None,
        }
    }
}

/// Per-signal values keyed by signal name.
pub type BySignal<T> = BTreeMap<&'static str, T>;

/// The metrics of one controller's run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlatformMetrics {
    /// Control ticks recorded.
    pub ticks: usize,
    /// Settling time of x_e, y_e, θ_e, v_e = v_d − v, ω_e = ω_d − ω and d̂ − d, per threshold.
    pub settling: BySignal<BTreeMap<String, Settling>>,
    /// d̂ at the last tick, m.
    pub d_hat_final: Option<f64>,
    /// Total variation of v and ω.
    pub total_variation: BySignal<f64>,
    /// RMS of v and ω above 50 Hz (mean removed).
    pub hf_rms_above_50hz: BySignal<f64>,
    /// Total variation of v and ω on t ≥ 2 s, after the initial transient: the chattering
    /// that stays on the sliding surface.
    pub total_variation_after_2s: BySignal<f64>,
    /// HFrms(> 50 Hz) of v and ω on t ≥ 2 s.
    pub hf_rms_above_50hz_after_2s: BySignal<f64>,
    /// Max |x_e|, |y_e|, |θ_e| after 2 s (`null` if the run ended before).
    pub max_error_after_2s: BySignal<Option<f64>>,
    /// RMS of x_e, y_e, θ_e after 2 s (`null` if the run ended before).
    pub rms_error_after_2s: BySignal<Option<f64>>,
    /// For a reference that ends and stands (a preset path, §4.2): the first time the
    /// measured position is within 10 mm of the path's end, s (`null` if never). Absent for
    /// references that never stop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_end_reached_s: Option<Option<f64>>,
    /// For such a reference: the distance from the path's end at the last tick, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_end_error_m: Option<f64>,
    /// The latched fault that ended the run early, if any.
    pub fault: Option<String>,
}

/// When the reference stands still at the end of the run: the first time the position is
/// within `tol` m of its end (if ever), and the distance from it at the last tick.
fn path_end(samples: &[PlatformSample], tol: f64) -> Option<(Option<f64>, f64)> {
    let last = samples.last()?;
    if last.twist_d != [0.0, 0.0] {
        return None;
    }
    let end = last.pose_d;
    let dist = |s: &PlatformSample| (s.pose[0] - end[0]).hypot(s.pose[1] - end[1]);
    Some((samples.iter().find(|s| dist(s) < tol).map(|s| s.t), dist(last)))
}

/// Column views of a trace.
struct Columns {
    t: Vec<f64>,
    signals: BySignal<Vec<f64>>,
}

fn columns(samples: &[PlatformSample], d_true: f64) -> Columns {
    let col = |f: &dyn Fn(&PlatformSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let mut signals = BTreeMap::new();
    signals.insert("x_e", col(&|s| s.error[0]));
    signals.insert("y_e", col(&|s| s.error[1]));
    signals.insert("theta_e", col(&|s| s.error[2]));
    signals.insert("v_e", col(&|s| s.twist_d[0] - s.twist[0]));
    signals.insert("omega_e", col(&|s| s.twist_d[1] - s.twist[1]));
    signals.insert("d_hat_e", col(&|s| s.d_hat - d_true));
    signals.insert("v", col(&|s| s.twist[0]));
    signals.insert("omega", col(&|s| s.twist[1]));
    Columns {
        t: col(&|s| s.t),
        signals,
    }
}

impl PlatformMetrics {
    /// Computes the metrics of a trace taken every `dt` seconds, with true offset `d_true`.
    pub fn compute(samples: &[PlatformSample], dt: f64, d_true: f64, fault: Option<String>) -> Self {
        let c = columns(samples, d_true);
        let sig = |n: &str| c.signals.get(n).map_or(&[][..], Vec::as_slice);
        let mut settling = BTreeMap::new();
        for name in ["x_e", "y_e", "theta_e", "v_e", "omega_e", "d_hat_e"] {
            let per: BTreeMap<String, Settling> = THRESHOLDS
                .iter()
                .map(|&thr| (thr.to_string(), m::settling_time(&c.t, sig(name), thr).into()))
                .collect();
            settling.insert(name, per);
        }
        let end = c.t.last().copied().unwrap_or(0.0);
        let from_2s = c.t.partition_point(|t| *t < 2.0);
        let each = |names: &[&'static str], f: &dyn Fn(&[f64]) -> f64| -> BySignal<f64> {
            names.iter().map(|n| (*n, f(sig(n)))).collect()
        };
        Self {
            ticks: samples.len(),
            settling,
            d_hat_final: samples.last().map(|s| s.d_hat),
            total_variation: each(&["v", "omega"], &m::total_variation),
            hf_rms_above_50hz: each(&["v", "omega"], &|u| m::high_frequency_rms(u, dt, 50.0)),
            total_variation_after_2s: each(&["v", "omega"], &|u| m::total_variation(&u[from_2s.min(u.len())..])),
            hf_rms_above_50hz_after_2s: each(&["v", "omega"], &|u| {
                m::high_frequency_rms(&u[from_2s.min(u.len())..], dt, 50.0)
            }),
            max_error_after_2s: ["x_e", "y_e", "theta_e"]
                .map(|n| (n, m::max_abs_after(&c.t, sig(n), 2.0)))
                .into(),
            rms_error_after_2s: ["x_e", "y_e", "theta_e"]
                .map(|n| (n, m::rms_between(&c.t, sig(n), 2.0, end)))
                .into(),
            path_end_reached_s: path_end(samples, 0.010).map(|p| p.0),
            path_end_error_m: path_end(samples, 0.010).map(|p| p.1),
            fault,
        }
    }

    /// Settling time of `signal` at `threshold`, if both are reported.
    pub fn settling_at(&self, signal: &str, threshold: f64) -> Option<Settling> {
        self.settling.get(signal)?.get(&threshold.to_string()).copied()
    }
}
