//! A robustness sweep's record: one row per (sample, run) with the values the sample drew
//! and the run's metrics, the success rate and the distribution of each metric, the worst
//! sample, and a scatter plot per varied value.
//!
//! A run *succeeds* when it ends without a latched fault and every tracking error it is
//! judged on settles to 0.01 before its end (platform: x_e, y_e, θ_e; arm: the joint error);
//! a run on a path that ends (§4.2) when it ends within 10 mm of the path's end.
//! The worst sample is the first that failed, else the one whose slowest error settled last.

use std::{collections::BTreeMap, path::Path};

use plotters::prelude::*;
use serde::Serialize;

use crate::{ControllerMetrics, ReportError, metrics::Settling};

/// The metrics a sweep keeps of one run, by column name (`None`: never settled, or not
/// defined for the run).
pub type RowMetrics = Vec<(&'static str, Option<f64>)>;

/// How close to its end a path must end, m (the 10 mm of §4.2's evaluation).
pub const PATH_END_TOLERANCE: f64 = 0.01;

/// Columns that are settling times: success needs all of them, the worst case is their max.
pub const SETTLING: [&str; 4] = ["settle_x_e", "settle_y_e", "settle_theta_e", "settle_e"];

/// Columns that measure chattering: RMS of the commands above 50 Hz after the transient, and
/// over the whole run (so that a faster start cannot buy its speed with a violent first
/// second).
pub const CHATTER: [&str; 6] = [
    "hf_rms_v_after_2s",
    "hf_rms_omega_after_2s",
    "hf_rms_v",
    "hf_rms_omega",
    "hf_rms_tau2_1_10s",
    "hf_rms_tau3_1_10s",
];

/// The columns of one run's metrics.
pub fn row_metrics(m: &ControllerMetrics) -> RowMetrics {
    match m {
        ControllerMetrics::Platform(p) => {
            let settle = |s: &str| p.settling_at(s, 0.01).and_then(Settling::time);
            let after = |s: &str| p.max_error_after_2s.get(s).copied().flatten();
            let mut row = vec![
                ("settle_x_e", settle("x_e")),
                ("settle_y_e", settle("y_e")),
                ("settle_theta_e", settle("theta_e")),
                ("max_x_e_after_2s", after("x_e")),
                ("max_y_e_after_2s", after("y_e")),
                ("max_theta_e_after_2s", after("theta_e")),
                ("hf_rms_v_after_2s", p.hf_rms_above_50hz_after_2s.get("v").copied()),
                (
                    "hf_rms_omega_after_2s",
                    p.hf_rms_above_50hz_after_2s.get("omega").copied(),
                ),
                ("hf_rms_v", p.hf_rms_above_50hz.get("v").copied()),
                ("hf_rms_omega", p.hf_rms_above_50hz.get("omega").copied()),
                ("d_hat_end", p.d_hat_final),
            ];
            if let Some(e) = p.path_end_error_m {
                row.push(("path_end_error_m", Some(e)));
            }
            row
        }
        ControllerMetrics::Arm(a) => {
            let hf = |k: &str| a.hf_rms_tau_above_50hz_1_10s.get(k).copied().flatten();
            vec![
                ("settle_e", a.settling_at("e", 0.01)),
                ("max_e_until_0_5s", a.max_error_until_0_5s),
                ("max_e_after_0_5s", a.max_error_after_0_5s),
                ("max_e_after_1s", a.max_error_after_1s),
                ("hf_rms_tau2_1_10s", hf("tau2")),
                ("hf_rms_tau3_1_10s", hf("tau3")),
            ]
        }
    }
}

/// One run of one sample.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SampleRow {
    /// The sample's number, from 0.
    pub sample: usize,
    /// The values it drew, in the order of the sweep's names.
    pub values: Vec<f64>,
    /// The run (controller) name.
    pub run: String,
    /// Its latched fault, or why it could not run (a sampled scene the loader refused).
    pub fault: Option<String>,
    /// Its metrics.
    pub metrics: RowMetrics,
}

impl SampleRow {
    /// No fault, and every settling time it has is finite; for a path that ends (§4.2's
    /// presets), no fault and its end reached within 10 mm.
    pub fn succeeded(&self) -> bool {
        if self.fault.is_some() {
            return false;
        }
        if let Some(end) = self.get("path_end_error_m") {
            return end <= PATH_END_TOLERANCE;
        }
        self.metrics
            .iter()
            .filter(|(k, _)| SETTLING.contains(k))
            .all(|(_, v)| v.is_some())
    }

    /// Its slowest settling time (for a path that ends, its distance from the end); infinite
    /// for a failure.
    pub fn score(&self) -> f64 {
        if !self.succeeded() {
            return f64::INFINITY;
        }
        if let Some(end) = self.get("path_end_error_m") {
            return end;
        }
        self.metrics
            .iter()
            .filter(|(k, _)| SETTLING.contains(k))
            .filter_map(|(_, v)| *v)
            .fold(0.0, f64::max)
    }

    /// The value of `column`, if the run has one.
    pub fn get(&self, column: &str) -> Option<f64> {
        self.metrics.iter().find(|(k, _)| *k == column).and_then(|(_, v)| *v)
    }
}

/// The columns of `rows`, in the order they first appear.
fn columns(rows: &[SampleRow]) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for r in rows {
        for (k, _) in &r.metrics {
            if !out.contains(k) {
                out.push(k);
            }
        }
    }
    out
}

fn cell(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:?}"))
}

/// `sweep.csv`: sample, the varied values, run, ok, fault, the metrics (an empty cell: never
/// settled or not defined).
pub fn sweep_csv(names: &[String], rows: &[SampleRow]) -> String {
    let cols = columns(rows);
    let mut out = String::from("sample");
    for n in names {
        out += &format!(",{n}");
    }
    out += ",run,ok,fault";
    for c in &cols {
        out += &format!(",{c}");
    }
    out.push('\n');
    for r in rows {
        out += &r.sample.to_string();
        for v in &r.values {
            out += &format!(",{v:?}");
        }
        let fault = r.fault.as_deref().unwrap_or("").replace('"', "\"\"");
        out += &format!(",{},{},\"{fault}\"", r.run, r.succeeded());
        for c in &cols {
            out += &format!(",{}", cell(r.get(c)));
        }
        out.push('\n');
    }
    out
}

/// The distribution of one metric over the runs that have it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Distribution {
    /// How many runs have a value.
    pub count: usize,
    /// Smallest.
    pub min: f64,
    /// 5th percentile (nearest rank).
    pub p5: f64,
    /// Median (nearest rank).
    pub median: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

impl Distribution {
    /// Of `values` (finite ones only); `None` if there are none.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            count: v.len(),
            min: v[0],
            p5: rank(0.05),
            median: rank(0.5),
            p95: rank(0.95),
            max: v[v.len() - 1],
        })
    }
}

/// What a sweep found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Samples planned.
    pub planned: usize,
    /// Samples that finished (fewer when the sweep was stopped).
    pub finished: usize,
    /// Runs that finished (samples × runs per sample).
    pub runs: usize,
    /// Runs that succeeded.
    pub succeeded: usize,
    /// `succeeded / runs`.
    pub success_rate: f64,
    /// Each metric's distribution over the runs that succeeded.
    pub distributions: BTreeMap<&'static str, Distribution>,
    /// The worst run: its sample, run name and slowest settling time (`null`: it failed).
    pub worst: Option<(usize, String, Option<f64>)>,
}

impl Summary {
    /// Of `rows`, out of `planned` samples.
    pub fn of(rows: &[SampleRow], planned: usize) -> Self {
        let ok: Vec<&SampleRow> = rows.iter().filter(|r| r.succeeded()).collect();
        let mut distributions = BTreeMap::new();
        for c in columns(rows) {
            if let Some(d) = Distribution::of(ok.iter().filter_map(|r| r.get(c))) {
                distributions.insert(c, d);
            }
        }
        // The highest score; on a tie, the first sample.
        let worst = rows
            .iter()
            .fold(None::<&SampleRow>, |w, r| match w {
                Some(w) if w.score() >= r.score() => Some(w),
                _ => Some(r),
            })
            .map(|r| (r.sample, r.run.clone(), r.score().is_finite().then(|| r.score())));
        let mut samples: Vec<usize> = rows.iter().map(|r| r.sample).collect();
        samples.dedup();
        Self {
            planned,
            finished: samples.len(),
            runs: rows.len(),
            succeeded: ok.len(),
            success_rate: if rows.is_empty() {
                0.0
            } else {
                ok.len() as f64 / rows.len() as f64
            },
            distributions,
            worst,
        }
    }

    /// The summary as a Markdown table.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{} of {} samples, {} runs: {} succeeded ({:.1} %)\n\n| metric (runs that succeeded) | n | min | p5 | median | p95 | max |\n|---|---|---|---|---|---|---|\n",
            self.finished,
            self.planned,
            self.runs,
            self.succeeded,
            100.0 * self.success_rate
        );
        for (k, d) in &self.distributions {
            out += &format!(
                "| {k} | {} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {:.4e} |\n",
                d.count, d.min, d.p5, d.median, d.p95, d.max
            );
        }
        out
    }
}

/// A scatter of each run's slowest settling time (a path's: its distance from the end)
/// against one varied value: successes in blue, failures in red at the top.
pub fn scatter(path: &Path, name: &str, index: usize, rows: &[SampleRow]) -> Result<(), ReportError> {
    crate::plot::register_font();
    let err = |e: &dyn std::fmt::Display| crate::plot::plot_err(path, e);
    let paths = rows.iter().any(|r| r.get("path_end_error_m").is_some());
    let (what, unit) = if paths {
        ("distance from the path's end", "m")
    } else {
        ("slowest settling (|e| < 0.01)", "s")
    };
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let xs: Vec<f64> = rows.iter().map(|r| r.values[index]).collect();
    let (x_lo, x_hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let ok_hi = rows
        .iter()
        .map(SampleRow::score)
        .filter(|s| s.is_finite())
        .fold(0.0, f64::max);
    let top = (ok_hi * 1.15).max(1e-3);
    let pad = ((x_hi - x_lo) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{what} against {name}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d((x_lo - pad)..(x_hi + pad), 0.0..top * 1.05)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(name)
        .y_desc(unit)
        .draw()
        .map_err(|e| err(&e))?;
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    chart
        .draw_series(
            rows.iter()
                .filter(|r| r.succeeded())
                .map(|r| Circle::new((r.values[index], r.score()), 3, blue.filled())),
        )
        .map_err(|e| err(&e))?
        .label("succeeded")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, blue.filled()));
    chart
        .draw_series(
            rows.iter()
                .filter(|r| !r.succeeded())
                .map(|r| Cross::new((r.values[index], top), 4, red.stroke_width(2))),
        )
        .map_err(|e| err(&e))?
        .label("failed (fault or never settled)")
        .legend(move |(x, y)| Cross::new((x + 10, y), 4, red.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(sample: usize, settle: [Option<f64>; 3], fault: Option<&str>) -> SampleRow {
        SampleRow {
            sample,
            values: vec![sample as f64],
            run: "new".into(),
            fault: fault.map(String::from),
            metrics: vec![
                ("settle_x_e", settle[0]),
                ("settle_y_e", settle[1]),
                ("settle_theta_e", settle[2]),
                ("d_hat_end", Some(0.02)),
            ],
        }
    }

    #[test]
    fn success_needs_no_fault_and_every_error_settled() {
        assert!(row(0, [Some(1.0), Some(2.0), Some(3.0)], None).succeeded());
        assert!(!row(0, [Some(1.0), None, Some(3.0)], None).succeeded());
        assert!(!row(0, [Some(1.0), Some(2.0), Some(3.0)], Some("watchdog")).succeeded());
        assert_eq!(row(0, [Some(1.0), Some(4.0), Some(3.0)], None).score(), 4.0);
    }

    #[test]
    fn the_worst_is_the_first_failure_else_the_slowest() {
        let rows = [
            row(0, [Some(1.0), Some(2.0), Some(3.0)], None),
            row(1, [Some(1.0), Some(5.0), Some(3.0)], None),
            row(2, [Some(1.0), Some(5.0), Some(3.0)], None),
        ];
        let s = Summary::of(&rows, 4);
        assert_eq!(s.worst, Some((1, "new".into(), Some(5.0))));
        assert_eq!((s.planned, s.finished, s.runs, s.succeeded), (4, 3, 3, 3));
        assert_eq!(s.distributions["settle_y_e"].median, 5.0);
        let mut failing = rows.to_vec();
        failing.push(row(3, [None, None, None], None));
        failing.push(row(4, [Some(1.0); 3], Some("fault")));
        let s = Summary::of(&failing, 5);
        assert_eq!(s.worst, Some((3, "new".into(), None)));
        assert_eq!(s.success_rate, 0.6);
    }

    #[test]
    fn a_path_succeeds_when_it_ends_within_10_mm() {
        let mut r = row(0, [None, None, None], None);
        r.metrics.push(("path_end_error_m", Some(0.008)));
        assert!(r.succeeded());
        assert_eq!(r.score(), 0.008);
        r.metrics.pop();
        r.metrics.push(("path_end_error_m", Some(0.357)));
        assert!(!r.succeeded());
    }

    #[test]
    fn distributions_use_nearest_ranks() {
        let d = Distribution::of((1..=100).map(f64::from)).unwrap();
        assert_eq!((d.min, d.p5, d.median, d.p95, d.max), (1.0, 5.0, 50.0, 95.0, 100.0));
        assert_eq!(Distribution::of([f64::NAN]), None);
        let one = Distribution::of([2.5]).unwrap();
        assert_eq!((one.p5, one.median, one.p95), (2.5, 2.5, 2.5));
    }

    #[test]
    fn the_csv_has_a_column_per_value_and_metric() {
        let rows = [row(0, [Some(1.0), None, Some(3.0)], Some("a \"quoted\" fault"))];
        let csv = sweep_csv(&["friction".into()], &rows);
        assert_eq!(
            csv,
            "sample,friction,run,ok,fault,settle_x_e,settle_y_e,settle_theta_e,d_hat_end\n\
             0,0.0,new,false,\"a \"\"quoted\"\" fault\",1.0,,3.0,0.02\n"
        );
    }
}
