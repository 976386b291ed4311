//! PNG plots in the manner of the paper's Figures 7–10.

use std::{path::Path, sync::Once};

use ferroclimb_core::{ArmSample, PlatformSample};
use plotters::{coord::types::RangedCoordf64, prelude::*, style::FontStyle};

use crate::ReportError;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// One controller's trace, named.
pub struct Series<'a, T = PlatformSample> {
    /// Controller name (legend).
    pub name: &'a str,
    /// Its samples.
    pub samples: &'a [T],
}

/// A sample with a time stamp.
pub trait Timed {
    /// t, s.
    fn t(&self) -> f64;
}

impl Timed for PlatformSample {
    fn t(&self) -> f64 {
        self.t
    }
}

impl Timed for ferroclimb_core::CrossingSample {
    fn t(&self) -> f64 {
        self.t
    }
}

impl Timed for ArmSample {
    fn t(&self) -> f64 {
        self.t
    }
}

pub(crate) fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; failing to parse it would be a build defect, and plots
        // would only lose their text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

pub(crate) fn plot_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// One panel of a time plot: its title, the signal it shows and, optionally, a reference
/// drawn in black from the first run.
pub type Panel<'a, T> = (&'a str, &'a dyn Fn(&T) -> f64, Option<&'a dyn Fn(&T) -> f64>);

/// A grid of time plots: one panel per (title, signal), every controller in each panel.
pub fn time_panels<T: Timed>(
    path: &Path,
    caption: &str,
    panels: &[Panel<'_, T>],
    runs: &[Series<'_, T>],
) -> Result<(), ReportError> {
    panels_against(path, caption, ("t [s]", &|s: &T| s.t()), panels, runs)
}

/// A grid of plots against `x` (its axis label and value; samples where a signal or x is not
/// finite are left out): one panel per (title, signal), every controller in each panel.
pub fn panels_against<T>(
    path: &Path,
    caption: &str,
    (x_desc, x): (&str, &dyn Fn(&T) -> f64),
    panels: &[Panel<'_, T>],
    runs: &[Series<'_, T>],
) -> Result<(), ReportError> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 300 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let root = root
        .titled(caption, ("sans-serif", 22))
        .map_err(|e| plot_err(path, e))?;
    let areas = root.split_evenly((panels.len(), 1));
    for ((title, f, reference), area) in panels.iter().zip(areas.iter()) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut x_lo, mut x_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in runs {
            for s in r.samples {
                let (xv, v) = (x(s), f(s));
                if xv.is_finite() && v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                    x_lo = x_lo.min(xv);
                    x_hi = x_hi.max(xv);
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            continue;
        }
        // Time axes start at 0, as the paper's figures do.
        let x_lo = if x_desc.starts_with("t ") { x_lo.min(0.0) } else { x_lo };
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .caption(*title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(x_lo..x_hi.max(x_lo + 1e-9), (lo - pad)..(hi + pad))
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .draw()
            .map_err(|e| plot_err(path, e))?;
        let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
        if let (Some(reference), Some(first)) = (reference, runs.first()) {
            chart
                .draw_series(LineSeries::new(
                    first.samples.iter().map(|s| (x(s), reference(s))).filter(finite),
                    BLACK.stroke_width(1),
                ))
                .map_err(|e| plot_err(path, e))?
                .label("reference")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        }
        draw_runs(&mut chart, path, runs, |s| (x(s), f(s)))?;
    }
    root.present().map_err(|e| plot_err(path, e))
}

/// One line per run, in the run's colour, and the legend.
fn draw_runs<'a, DB: DrawingBackend + 'a, T>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    path: &Path,
    runs: &[Series<'_, T>],
    point: impl Fn(&T) -> (f64, f64),
) -> Result<(), ReportError> {
    for (i, r) in runs.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let points = r
            .samples
            .iter()
            .map(&point)
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(|e| plot_err(path, e))?
            .label(r.name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_err(path, e))
}

/// Figure 7: trajectory errors x_e, y_e, θ_e.
pub fn tracking_errors(path: &Path, runs: &[Series<'_>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, PlatformSample>; 3] = [
        ("x_e [m]", &|s| s.error[0], None),
        ("y_e [m]", &|s| s.error[1], None),
        ("θ_e [rad]", &|s| s.error[2], None),
    ];
    time_panels(path, "Trajectory error convergence (Fig. 7)", &panels, runs)
}

/// Figure 8: centroid-offset estimate d̂.
pub fn centroid_estimate(path: &Path, runs: &[Series<'_>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, PlatformSample>; 1] = [("d̂ [m]", &|s| s.d_hat, None)];
    time_panels(path, "Centroid distance convergence (Fig. 8)", &panels, runs)
}

/// Figure 9: velocity errors v_e = v_d − v and ω_e = ω_d − ω.
pub fn velocity_errors(path: &Path, runs: &[Series<'_>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, PlatformSample>; 2] = [
        ("v_e [m/s]", &|s| s.twist_d[0] - s.twist[0], None),
        ("ω_e [rad/s]", &|s| s.twist_d[1] - s.twist[1], None),
    ];
    time_panels(path, "Velocity error convergence (Fig. 9)", &panels, runs)
}

/// Figure 10: the path in the plane against the reference.
pub fn trajectory(path: &Path, runs: &[Series<'_>]) -> Result<(), ReportError> {
    register_font();
    let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for s in runs.iter().flat_map(|r| r.samples) {
        for p in [s.pose, s.pose_d] {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !(lo[0].is_finite() && hi[0].is_finite()) {
        return root.present().map_err(|e| plot_err(path, e));
    }
    // Equal scales on both axes so circles look like circles.
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.1 + 1e-9;
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("Trajectory tracking (Fig. 10)", ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(
            (cx - span / 2.0)..(cx + span / 2.0),
            (cy - span / 2.0)..(cy + span / 2.0),
        )
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(|e| plot_err(path, e))?;
    if let Some(first) = runs.first() {
        chart
            .draw_series(LineSeries::new(
                first.samples.iter().map(|s| (s.pose_d[0], s.pose_d[1])),
                BLACK.stroke_width(1),
            ))
            .map_err(|e| plot_err(path, e))?
            .label("reference")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    }
    draw_runs(&mut chart, path, runs, |s| (s.pose[0], s.pose[1]))?;
    root.present().map_err(|e| plot_err(path, e))
}

/// Figure 12: joints 2 and 3 against their reference.
pub fn joint_tracking(path: &Path, runs: &[Series<'_, ArmSample>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, ArmSample>; 2] = [
        ("q2 [rad]", &|s| s.q[0], Some(&|s| s.q_d[0])),
        ("q3 [rad]", &|s| s.q[1], Some(&|s| s.q_d[1])),
    ];
    time_panels(path, "Joint tracking (Fig. 12)", &panels, runs)
}

/// Figure 13: joint tracking errors.
pub fn joint_errors(path: &Path, runs: &[Series<'_, ArmSample>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, ArmSample>; 2] = [("e2 [rad]", &|s| s.e[0], None), ("e3 [rad]", &|s| s.e[1], None)];
    time_panels(path, "Joint tracking errors (Fig. 13)", &panels, runs)
}

/// Figure 14: joint torques, and the CNN's compensation V_D.
pub fn joint_torques(path: &Path, runs: &[Series<'_, ArmSample>]) -> Result<(), ReportError> {
    let panels: [Panel<'_, ArmSample>; 4] = [
        ("τ2 [N·m]", &|s| s.tau[0], None),
        ("τ3 [N·m]", &|s| s.tau[1], None),
        ("V_D2 [rad/s²]", &|s| s.v_d[0], None),
        ("V_D3 [rad/s²]", &|s| s.v_d[1], None),
    ];
    time_panels(path, "Control torques (Fig. 14)", &panels, runs)
}
