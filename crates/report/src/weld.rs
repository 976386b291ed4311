//! The record of a weld: `<run>_weld.csv`, the `weld` metrics and the weld's plots.
//!
//! Errors are the truth the simulator knows (the tip against the real joint), taken while the
//! arc burns; the travel speed is the tip's real speed along the joint over 0.5 s windows
//! while welding; the coverage is what the arc covered of the joint between the weld's start
//! and end.

use std::{fmt::Write as _, path::Path};

use ferroclimb_control::weld::PHASE_NAMES;
use ferroclimb_core::WeldSample;
use serde::Serialize;

use crate::{
    ReportError,
    plot::{self, Series, Timed},
};

impl Timed for WeldSample {
    fn t(&self) -> f64 {
        self.t
    }
}

/// The header of `<run>_weld.csv`: lengths in m, angles in rad; empty cells where a value
/// does not exist that tick.
pub const WELD_HEADER: &str = "t,phase,arc,s,tip_x,tip_y,tip_h,seam_s,lateral_error,standoff_error,wander,\
travel_angle,work_angle,estimate_lateral,estimate_standoff,detected_s,detected_lateral,placement_error,\
detector_lateral_error,detector_range_error,lane_moves,lane_shift,lane_turn,refused_readings,\
chassis_roll,chassis_pitch,legs_sink,ride_sink,true_roll,true_pitch,true_sink";

/// The phase's name for the record.
pub fn phase_name(code: u8) -> &'static str {
    PHASE_NAMES.get(usize::from(code)).copied().unwrap_or("unknown")
}

/// The code of the hopping phase: a gap while hopping is the obstacle's, not a restart's.
const HOPPING: u8 = 4;

/// The weld trace as CSV text.
pub fn weld_csv(samples: &[WeldSample]) -> String {
    let mut out = String::with_capacity(64 + samples.len() * 260);
    out.push_str(WELD_HEADER);
    out.push('\n');
    for s in samples {
        let _ = write!(out, "{},{},{},{}", s.t, phase_name(s.phase), u8::from(s.arc), s.s);
        let cells = s
            .tip
            .iter()
            .chain([&s.seam_s, &s.lateral, &s.standoff, &s.wander])
            .chain(&s.angles)
            .chain(&s.estimate)
            .chain(&s.detected)
            .chain([&s.placement_error])
            .chain(&s.detector_error)
            .chain(&s.lane)
            .chain([&s.refused])
            .chain(&s.stance)
            .chain(&s.true_stance);
        for v in cells {
            out.push(',');
            if v.is_finite() {
                let _ = write!(out, "{v}");
            }
        }
        out.push('\n');
    }
    out
}

/// RMS and largest magnitude of an error, mm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Root mean square, mm.
    pub rms_mm: f64,
    /// Largest |error|, mm.
    pub max_mm: f64,
}

impl ErrorStats {
    fn of(values: impl Iterator<Item = f64>) -> Option<Self> {
        let (mut n, mut sq, mut max) = (0usize, 0.0, 0.0f64);
        for v in values.filter(|v| v.is_finite()) {
            n += 1;
            sq += v * v;
            max = max.max(v.abs());
        }
        (n > 0).then(|| Self {
            rms_mm: (sq / n as f64).sqrt() * 1e3,
            max_mm: max * 1e3,
        })
    }
}

/// The torch's real travel speed along the joint while welding, over 0.5 s windows, mm/min.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TravelStats {
    /// The set speed (the weld's own clock along the seam), mm/min.
    pub set: f64,
    /// Mean over the windows.
    pub mean: f64,
    /// Slowest window.
    pub min: f64,
    /// Fastest window.
    pub max: f64,
    /// Largest departure of a window from the set speed, % of it.
    pub worst_pct: f64,
}

/// What a weld achieved.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct WeldMetrics {
    /// The phase it ended in.
    pub end_phase: String,
    /// Seconds with the arc on.
    pub arc_seconds: f64,
    /// The tip against the real joint while the arc burns: lateral.
    pub lateral: Option<ErrorStats>,
    /// The tip's height above the plate less the set standoff while the arc burns.
    pub standoff: Option<ErrorStats>,
    /// Travel speed while welding.
    pub travel: Option<TravelStats>,
    /// The weld's span along the joint, m: from where its first strike stood (half a
    /// tolerance before the set start, never before the seam's start) to where it was set to
    /// end.
    pub span: Option<(f64, f64)>,
    /// Joint length covered by the arc within the span, mm.
    pub welded_mm: f64,
    /// Unwelded stretches within the span where the torch did not hop an obstacle (a
    /// restart's gap, a stop), (from, to) in m along the joint.
    pub gaps: Vec<(f64, f64)>,
    /// Unwelded stretches the torch hopped: the obstacles across the seam and their
    /// clearances, (from, to) in m.
    pub obstacle_gaps: Vec<(f64, f64)>,
    /// Length welded more than once, mm: what a bead (one stretch of the arc burning without
    /// a break) lays over another, a restart's overlap on its crater. Within one bead the tip
    /// going back and forth over its own pool is not counted here but in `backtrack_mm`.
    pub overlap_mm: f64,
    /// The furthest the tip went back behind the furthest point its bead had reached while
    /// the arc burned, mm: how much it dithers along the seam.
    pub backtrack_mm: f64,
    /// Camera detections placed on the seam.
    pub detections: usize,
    /// The detector's own error across the laser sheet, each frame against where the sheet
    /// really crossed the joint (the extraction error seam trackers publish).
    pub detector: Option<ErrorStats>,
    /// The same for the plate's range.
    pub detector_range: Option<ErrorStats>,
    /// Readings the seam map refused as far from the seam seen (spatter, a bead's top).
    pub refused_readings: u32,
    /// The detections placed on the surface against the real joint at their s: the detector's
    /// error and the measured pose's that placed them.
    pub placement: Option<ErrorStats>,
    /// The controller's estimate of the lateral error against the truth while the arc burns.
    pub estimate_error: Option<ErrorStats>,
    /// The chassis's stance the weld placed the torch with against its true one, while the
    /// arc burns (none without the backend's truth).
    pub stance_error: Option<StanceErrors>,
    /// How the platform's path moved over (`lane_change`), by the end of the run.
    pub lane: LaneStats,
    /// Travel and work angles while the arc burns: mean, degrees.
    pub angles_deg: Option<[f64; 2]>,
    /// The fault that ended the run, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
}

/// The weld's estimate of the chassis's stance (its roll, pitch and sink: the IMU's tilt, the
/// legs' and the camera's sink) against the simulator's truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StanceErrors {
    /// Roll: RMS and largest |error|, mrad.
    pub roll_mrad: [f64; 2],
    /// Pitch, mrad.
    pub pitch_mrad: [f64; 2],
    /// Sink, mm.
    pub sink_mm: [f64; 2],
}

impl StanceErrors {
    fn of(samples: &[&WeldSample]) -> Option<Self> {
        let stats = |error: &dyn Fn(&WeldSample) -> f64| {
            ErrorStats::of(samples.iter().map(|s| error(s))).map(|e| [e.rms_mm, e.max_mm])
        };
        Some(Self {
            roll_mrad: stats(&|s| s.stance[0] - s.true_stance[0])?,
            pitch_mrad: stats(&|s| s.stance[1] - s.true_stance[1])?,
            sink_mm: stats(&|s| s.stance[2] + s.stance[3] - s.true_stance[2])?,
        })
    }
}

/// The platform's path moved over toward a joint the arm reaches far across for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LaneStats {
    /// Moves made.
    pub moves: u32,
    /// Their summed shift across the path, mm (left positive).
    pub shift_mm: f64,
    /// Their summed turn, degrees (left positive).
    pub turn_deg: f64,
}

/// Gaps narrower than this are the sampling of one tick, not an unwelded stretch, m.
const GAP_RESOLUTION: f64 = 1e-4;

impl WeldMetrics {
    /// Computes the metrics of a weld trace of period `dt`.
    pub fn compute(samples: &[WeldSample], dt: f64, fault: Option<String>) -> Self {
        let on: Vec<&WeldSample> = samples.iter().filter(|s| s.arc).collect();
        let welding: Vec<&WeldSample> = samples.iter().filter(|s| s.phase == 1).collect();
        let span = match (
            welding.first(),
            samples.iter().rev().find(|s| s.phase == 1 || s.phase == 2),
        ) {
            // The first strike stands half a tolerance before the weld's set start, so the span
            // begins there; but no seam lies before its own start, s = 0.
            (Some(a), Some(b)) => Some((a.s.max(0.0), b.s)),
            _ => None,
        };
        // What the arc covered: the tip's real s through each tick it burned, merged.
        let mut stretches: Vec<(f64, f64)> = samples
            .windows(2)
            .filter(|w| w[0].arc && w[0].seam_s.is_finite() && w[1].seam_s.is_finite())
            .map(|w| (w[0].seam_s.min(w[1].seam_s), w[0].seam_s.max(w[1].seam_s)))
            .collect();
        // Each bead's reach along the joint (its tip moves continuously, so it covers all of
        // it) and how far it went back within itself.
        let (mut beads, mut backtrack) = (0.0, 0.0f64);
        let mut bead: Option<(f64, f64)> = None;
        for w in samples.windows(2) {
            if w[0].arc && w[0].seam_s.is_finite() && w[1].seam_s.is_finite() {
                let (low, high) = bead.get_or_insert((w[0].seam_s, w[0].seam_s));
                *low = low.min(w[1].seam_s);
                *high = high.max(w[1].seam_s);
                backtrack = backtrack.max(*high - w[1].seam_s);
            } else if let Some((low, high)) = bead.take() {
                beads += high - low;
            }
        }
        beads += bead.map_or(0.0, |(low, high)| high - low);
        stretches.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (a, b) in stretches {
            match merged.last_mut() {
                Some(last) if a <= last.1 + GAP_RESOLUTION => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        let covered: f64 = merged.iter().map(|(a, b)| b - a).sum();
        let (mut gaps, mut welded) = (Vec::new(), 0.0);
        if let Some((start, end)) = span {
            let mut at = start;
            for (a, b) in &merged {
                let (a, b) = (a.max(start), b.min(end));
                if b <= a {
                    continue;
                }
                if a > at + GAP_RESOLUTION {
                    gaps.push((at, a));
                }
                welded += b - a;
                at = at.max(b);
            }
            if end > at + GAP_RESOLUTION {
                gaps.push((at, end));
            }
        }
        // A gap the torch hopped over (its tip passed through it while hopping) is the
        // obstacle's.
        let hopped = |(a, b): &(f64, f64)| {
            samples
                .iter()
                .any(|s| s.phase == HOPPING && s.seam_s > *a && s.seam_s < *b)
        };
        let (obstacle_gaps, gaps): (Vec<_>, Vec<_>) = gaps.into_iter().partition(hopped);
        let detections: Vec<&WeldSample> = samples.iter().filter(|s| s.detected[0].is_finite()).collect();
        let angles = (!on.is_empty()).then(|| {
            let n = on.len() as f64;
            [0, 1].map(|i| on.iter().map(|s| s.angles[i]).sum::<f64>() / n * 180.0 / std::f64::consts::PI)
        });
        Self {
            end_phase: samples.last().map_or("none", |s| phase_name(s.phase)).to_string(),
            arc_seconds: on.len() as f64 * dt,
            lateral: ErrorStats::of(on.iter().map(|s| s.lateral)),
            standoff: ErrorStats::of(on.iter().map(|s| s.standoff)),
            travel: travel(&welding, dt),
            span,
            welded_mm: welded * 1e3,
            gaps,
            obstacle_gaps,
            overlap_mm: (beads - covered).max(0.0) * 1e3,
            backtrack_mm: backtrack * 1e3,
            detections: detections.len(),
            detector: ErrorStats::of(samples.iter().map(|s| s.detector_error[0])),
            detector_range: ErrorStats::of(samples.iter().map(|s| s.detector_error[1])),
            placement: ErrorStats::of(detections.iter().map(|s| s.placement_error)),
            refused_readings: samples.last().map_or(0, |s| s.refused as u32),
            estimate_error: ErrorStats::of(on.iter().map(|s| s.estimate[0] - s.lateral)),
            stance_error: StanceErrors::of(&on),
            angles_deg: angles.filter(|a| a.iter().all(|v| v.is_finite())),
            lane: samples.last().map_or(LaneStats::default(), |s| LaneStats {
                moves: s.lane[0] as u32,
                shift_mm: s.lane[1] * 1e3,
                turn_deg: s.lane[2].to_degrees(),
            }),
            fault,
        }
    }
}

/// The travel speed over 0.5 s windows of consecutive welding ticks.
fn travel(welding: &[&WeldSample], dt: f64) -> Option<TravelStats> {
    let window = (0.5 / dt).round().max(1.0) as usize;
    if welding.len() < 2 {
        return None;
    }
    // The weld's own clock: its target's pace over consecutive welding ticks.
    let paces: Vec<f64> = welding
        .windows(2)
        .filter(|w| ((w[1].t - w[0].t) / dt - 1.0).abs() < 0.5)
        .map(|w| (w[1].s - w[0].s) / (w[1].t - w[0].t))
        .collect();
    let set = paces.iter().sum::<f64>() / paces.len().max(1) as f64 * 60_000.0;
    let speeds: Vec<f64> = welding
        .windows(window + 1)
        .step_by(window)
        // Only windows without a pause inside (consecutive ticks).
        .filter(|w| ((w[window].t - w[0].t) / dt - window as f64).abs() < 0.5)
        .filter(|w| w[0].seam_s.is_finite() && w[window].seam_s.is_finite())
        .map(|w| (w[window].seam_s - w[0].seam_s) / (w[window].t - w[0].t) * 60_000.0)
        .collect();
    if speeds.is_empty() || set <= 0.0 {
        return None;
    }
    let (min, max) = speeds
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    Some(TravelStats {
        set,
        mean: speeds.iter().sum::<f64>() / speeds.len() as f64,
        min,
        max,
        worst_pct: (min - set).abs().max((max - set).abs()) / set * 100.0,
    })
}

/// `<run>_weld_path.png`: the real joint's and the torch's offsets from the drawn line, and
/// the camera's detections, against the position along the seam.
pub fn seam_path(path: &Path, runs: &[Series<'_, WeldSample>]) -> Result<(), ReportError> {
    let joint = |s: &WeldSample| s.wander * 1e3;
    let torch = |s: &WeldSample| (s.wander + s.lateral) * 1e3;
    let seen = |s: &WeldSample| s.detected[1] * 1e3;
    plot::panels_against(
        path,
        "The seam and the torch: offsets from the drawn line (black: the real joint)",
        ("position along the seam [m]", &|s: &WeldSample| s.seam_s),
        &[
            ("torch tip [mm]", &torch, Some(&joint)),
            ("camera detections [mm]", &seen, Some(&joint)),
        ],
        runs,
    )
}

/// `<run>_weld_errors.png`: lateral and standoff errors against the position along the seam,
/// while the arc burns.
pub fn errors(path: &Path, runs: &[Series<'_, WeldSample>]) -> Result<(), ReportError> {
    let burning = |v: f64, s: &WeldSample| if s.arc { v * 1e3 } else { f64::NAN };
    let lateral = |s: &WeldSample| burning(s.lateral, s);
    let standoff = |s: &WeldSample| burning(s.standoff, s);
    plot::panels_against(
        path,
        "Torch errors against the real joint while the arc burns",
        ("position along the seam [m]", &|s: &WeldSample| s.seam_s),
        &[
            ("lateral error [mm]", &lateral, None),
            ("standoff error [mm]", &standoff, None),
        ],
        runs,
    )
}

/// `<run>_weld_speed.png`: the torch's real speed along the joint (50 ms differences) and the
/// weld's phase against time.
pub fn speed(path: &Path, runs: &[Series<'_, WeldSample>], dt: f64) -> Result<(), ReportError> {
    let lag = (0.05 / dt).round().max(1.0) as usize;
    let speeds: Vec<Vec<WeldSample>> = runs
        .iter()
        .map(|r| {
            r.samples
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let before = &r.samples[i.saturating_sub(lag)];
                    let v = if i >= lag {
                        (s.seam_s - before.seam_s) / (s.t - before.t) * 60_000.0
                    } else {
                        f64::NAN
                    };
                    WeldSample { s: v, ..*s }
                })
                .collect()
        })
        .collect();
    let series: Vec<Series<'_, WeldSample>> = runs
        .iter()
        .zip(&speeds)
        .map(|(r, v)| Series {
            name: r.name,
            samples: v,
        })
        .collect();
    let v = |s: &WeldSample| s.s;
    let phase = |s: &WeldSample| f64::from(s.phase);
    plot::time_panels(
        path,
        "Travel along the seam",
        &[
            ("torch speed along the joint [mm/min]", &v, None),
            (
                "phase (0 approach, 1 welding, 2 parked, 3 stopped, 4 hopping, 5 paused, 6 striking)",
                &phase,
                None,
            ),
        ],
        &series,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(k: usize, arc: bool, seam_s: f64, lateral: f64) -> WeldSample {
        WeldSample {
            t: k as f64 * 0.001,
            phase: if arc { 1 } else { 0 },
            arc,
            s: seam_s,
            tip: [0.0; 3],
            seam_s,
            lateral,
            standoff: 0.0,
            wander: 0.0,
            angles: [0.0; 2],
            estimate: [lateral; 2],
            detected: [f64::NAN; 2],
            placement_error: f64::NAN,
            detector_error: [f64::NAN; 2],
            lane: [0.0; 3],
            refused: 0.0,
            stance: [0.0; 4],
            true_stance: [0.0; 3],
        }
    }

    #[test]
    fn a_weld_with_a_break_reports_its_gap_and_errors() {
        // 1 m/min along the joint for 3 s; the arc out between 1 s and 2 s.
        let v = 1.0 / 60.0;
        let samples: Vec<WeldSample> = (0..=3000)
            .map(|k| {
                let t = k as f64 * 0.001;
                let arc = !(1000..2000).contains(&k);
                let mut s = sample(k, arc, v * t, if k % 2 == 0 { 0.0002 } else { -0.0002 });
                s.phase = 1;
                s
            })
            .collect();
        let m = WeldMetrics::compute(&samples, 0.001, None);
        let lateral = m.lateral.unwrap();
        assert!((lateral.rms_mm - 0.2).abs() < 1e-9 && (lateral.max_mm - 0.2).abs() < 1e-9);
        assert_eq!(m.gaps.len(), 1);
        let (a, b) = m.gaps[0];
        assert!((a - v).abs() < 1e-4 && (b - 2.0 * v).abs() < 1e-4, "{:?}", m.gaps);
        assert!((m.welded_mm - 2000.0 * v).abs() < 0.1, "{}", m.welded_mm);
        assert!(m.overlap_mm < 1e-6);
        let travel = m.travel.unwrap();
        assert!(
            (travel.set - 1000.0).abs() < 1e-6 && travel.worst_pct < 1e-6,
            "{travel:?}"
        );
    }

    #[test]
    fn welding_back_over_the_joint_counts_as_overlap() {
        let mut samples: Vec<WeldSample> = (0..=100).map(|k| sample(k, k < 100, k as f64 * 1e-4, 0.0)).collect();
        // Arc off, back 3 mm, and on again.
        samples.extend((0..=60).map(|k| sample(101 + k, true, 0.01 - 0.003 + k as f64 * 1e-4, 0.0)));
        let m = WeldMetrics::compute(&samples, 0.001, None);
        assert!((m.overlap_mm - 3.0).abs() < 0.15, "{}", m.overlap_mm);
        assert!(m.gaps.is_empty());
        assert!(m.backtrack_mm < 1e-9, "{}", m.backtrack_mm);
    }

    #[test]
    fn a_tip_dithering_along_its_own_bead_is_backtrack_not_overlap() {
        // One bead of 0.1 mm steps, the tip 0.02 mm behind its furthest every tenth tick.
        let samples: Vec<WeldSample> = (0..=200)
            .map(|k| {
                let back = if k % 10 == 5 { 1.2e-4 } else { 0.0 };
                sample(k, k < 200, k as f64 * 1e-4 - back, 0.0)
            })
            .collect();
        let m = WeldMetrics::compute(&samples, 0.001, None);
        assert!(m.overlap_mm < 1e-9, "{}", m.overlap_mm);
        assert!((m.backtrack_mm - 0.02).abs() < 1e-9, "{}", m.backtrack_mm);
        assert!(m.gaps.is_empty(), "{:?}", m.gaps);
    }

    #[test]
    fn the_stance_is_judged_against_the_truth_while_the_arc_burns() {
        let mut samples: Vec<WeldSample> = (0..=100)
            .map(|k| {
                let mut s = sample(k, k >= 50, k as f64 * 1e-4, 0.0);
                // The legs' 15 mm and the camera's 2 mm against 17.3 mm true; the roll 0.4 mrad
                // high, the pitch 0.1 mrad low on every other tick.
                s.stance = [2.9e-3, if k % 2 == 0 { -1e-4 } else { 0.0 }, 0.015, 0.002];
                s.true_stance = [2.5e-3, 0.0, 0.0173];
                s
            })
            .collect();
        // Off the arc the stance is not judged.
        samples[10].true_stance = [1.0; 3];
        let m = WeldMetrics::compute(&samples, 0.001, None).stance_error.unwrap();
        let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9;
        assert!(near(m.roll_mrad, [0.4, 0.4]), "{m:?}");
        assert!(near(m.pitch_mrad, [(26.0f64 / 51.0).sqrt() * 0.1, 0.1]), "{m:?}");
        assert!(near(m.sink_mm, [0.3, 0.3]), "{m:?}");
        // Without the truth (a hardware run), no judgement.
        for s in &mut samples {
            s.true_stance = [f64::NAN; 3];
        }
        assert_eq!(WeldMetrics::compute(&samples, 0.001, None).stance_error, None);
    }

    #[test]
    fn the_csv_leaves_missing_values_empty() {
        let text = weld_csv(&[sample(0, false, 0.5, 0.001)]);
        let row = text.lines().nth(1).unwrap();
        assert!(
            row.starts_with("0,approach,0,0.5,0,0,0,0.5,0.001,0,0,0,0,0.001,0.001,,,"),
            "{row}"
        );
        assert_eq!(row.split(',').count(), WELD_HEADER.split(',').count());
    }
}
