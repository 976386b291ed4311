//! The record of a physics run with the obstacle crossing: CSV, metrics and the leg timeline.

use std::{fmt::Write as _, path::Path};

use ferroclimb_core::{
    CrossingSample,
    trace::{NO_MACHINE, phase_name},
};
use serde::Serialize;

use crate::{
    ReportError,
    plot::{self, Series},
};

/// The header of `<run>_crossing.csv`; wheels and magnets FL, FR, ML, MR, RL, RR.
pub const CROSSING_HEADER: &str = "t,x,y,theta,\
wheel_fl,wheel_fr,wheel_ml,wheel_mr,wheel_rl,wheel_rr,\
leg_front,leg_middle,leg_rear,\
gap_fl,gap_fr,gap_ml,gap_mr,gap_rl,gap_rr,\
pull_fl,pull_fr,pull_ml,pull_mr,pull_rl,pull_rr,\
load_fl,load_fr,load_ml,load_mr,load_rl,load_rr,\
grip_fl,grip_fr,grip_ml,grip_mr,grip_rl,grip_rr,\
margin,lidar,phase";

/// The crossing trace as CSV text (the phase as words, `none` without a crossing machine, an
/// empty lidar cell when nothing is in range, an empty margin cell where no machine computed
/// one, `inf` for the margin on a surface where nothing can slide or tip, an empty grip cell for
/// a wheel off the steel, and empty load and grip cells from a backend that does not measure
/// them).
pub fn crossing_csv(samples: &[CrossingSample]) -> String {
    let mut out = String::with_capacity(64 + samples.len() * 300);
    out.push_str(CROSSING_HEADER);
    out.push('\n');
    for s in samples {
        let t = [s.t];
        let numbers = t
            .iter()
            .chain(&s.pose)
            .chain(&s.wheel_speed)
            .chain(&s.leg_extension)
            .chain(&s.magnet_gap)
            .chain(&s.magnet_pull);
        for v in numbers {
            let _ = write!(out, "{v},");
        }
        for v in s.wheel_load.iter().chain(&s.wheel_grip) {
            if !v.is_nan() {
                let _ = write!(out, "{v}");
            }
            out.push(',');
        }
        if !s.margin.is_nan() {
            let _ = write!(out, "{}", s.margin);
        }
        out.push(',');
        if s.lidar.is_finite() {
            let _ = write!(out, "{}", s.lidar);
        }
        let _ = writeln!(out, ",{}", phase_name(s.phase));
    }
    out
}

/// What a crossing run achieved.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CrossingMetrics {
    /// Obstacles crossed (the rear pair confirmed back on the wall, then driving).
    pub crossings: u32,
    /// From the first phase that is not driving to driving again after the rear pair, s.
    pub crossing_time_s: Option<f64>,
    /// The least adhesion margin of the pairs on the wall over the run: the crossing machine's
    /// (of the pairs left on the wall while one is lifted), else the margin as the robot stands
    /// (`AdhesionWatchPlugin`); `None` where neither is computed (a hull).
    pub min_adhesion_margin: Option<f64>,
    /// The largest distance the robot lost down the wall (along gravity) from the highest point
    /// it had reached, m.
    pub max_slip_down_m: f64,
    /// The largest magnet gap of a pair standing on the wall (not lifted, lowered or landing), m.
    pub max_gap_on_wall_m: f64,
    /// The highest leg extension, m.
    pub max_lift_m: f64,
    /// The phase at the end of the run.
    pub final_phase: String,
    /// What the wheels' contacts carried and spent, where the backend measured them (set by
    /// the caller, which has the platform's record: `contacts::WheelContacts::compute`).
    pub wheel_contacts: Option<crate::contacts::WheelContacts>,
}

impl CrossingMetrics {
    /// Metrics of `samples` for gravity `gravity` in the surface frame.
    pub fn compute(samples: &[CrossingSample], gravity: [f64; 3]) -> Self {
        let (gx, gy) = (gravity[0], gravity[1]);
        let along = (gx * gx + gy * gy).sqrt();
        // Height up the wall: against gravity's component along the surface.
        let height = |s: &CrossingSample| {
            if along > 1e-9 {
                -(s.pose[0] * gx + s.pose[1] * gy) / along
            } else {
                0.0
            }
        };
        let (mut crossings, mut started, mut time) = (0u32, None, None);
        let (mut highest, mut slip, mut gap, mut lift, mut margin) = (f64::MIN, 0.0f64, 0.0f64, 0.0f64, f64::INFINITY);
        let mut last = (0u8, 255u8);
        for s in samples {
            if s.phase.0 != 0 && s.phase != NO_MACHINE && started.is_none() {
                started = Some(s.t);
            }
            if s.phase.0 == 0 && last == (5, 2) {
                crossings += 1;
                if time.is_none() {
                    time = started.map(|t0| s.t - t0);
                }
            }
            last = s.phase;
            let h = height(s);
            highest = highest.max(h);
            slip = slip.max(highest - h);
            if !s.margin.is_nan() {
                margin = margin.min(s.margin);
            }
            for pair in 0..3 {
                lift = lift.max(s.leg_extension[pair]);
                let landing = matches!(s.phase.0, 2..=5) && usize::from(s.phase.1) == pair;
                // Without a machine no pair leaves the steel (a hull's legs raise pairs onto it).
                if (s.phase == NO_MACHINE || s.leg_extension[pair] < 0.002) && !landing {
                    gap = gap.max(s.magnet_gap[2 * pair]).max(s.magnet_gap[2 * pair + 1]);
                }
            }
        }
        Self {
            crossings,
            crossing_time_s: time,
            min_adhesion_margin: samples.iter().any(|s| !s.margin.is_nan()).then_some(margin),
            max_slip_down_m: slip,
            max_gap_on_wall_m: gap,
            max_lift_m: lift,
            final_phase: samples.last().map_or("none".into(), |s| phase_name(s.phase)),
            wheel_contacts: None,
        }
    }
}

/// Leg extensions, the smallest magnet pull of the pairs and the adhesion margin over time.
pub fn leg_timeline(path: &Path, runs: &[Series<'_, CrossingSample>]) -> Result<(), ReportError> {
    let leg = |i: usize| move |s: &CrossingSample| s.leg_extension[i] * 1e3;
    let (front, middle, rear) = (leg(0), leg(1), leg(2));
    let margin = |s: &CrossingSample| s.margin.min(10.0);
    let phase = |s: &CrossingSample| f64::from(s.phase.0);
    let panels: [plot::Panel<'_, CrossingSample>; 5] = [
        ("front leg extension [mm]", &front, None),
        ("middle leg extension [mm]", &middle, None),
        ("rear leg extension [mm]", &rear, None),
        ("adhesion margin of the pairs on the wall (capped at 10)", &margin, None),
        (
            "phase (0 driving, 1 approach, 2 lift, 3 advance, 4 lower, 5 confirm, 6 hold)",
            &phase,
            None,
        ),
    ];
    plot::time_panels(path, "Obstacle crossing: legs and adhesion", &panels, runs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, y: f64, phase: (u8, u8), legs: [f64; 3], gap: f64) -> CrossingSample {
        CrossingSample {
            t,
            pose: [1.0, y, 1.57],
            wheel_speed: [0.0; 6],
            leg_extension: legs,
            magnet_gap: [gap; 6],
            magnet_pull: [0.0; 6],
            wheel_load: [f64::NAN; 6],
            wheel_grip: [f64::NAN; 6],
            phase,
            margin: 2.0 - legs[0],
            lidar: f64::NAN,
        }
    }

    #[test]
    fn metrics_count_a_crossing_its_time_the_slip_and_gaps_of_pairs_on_the_wall() {
        let samples = [
            sample(0.0, 0.0, (0, 255), [0.0; 3], 0.003),
            sample(1.0, 0.010, (1, 0), [0.0; 3], 0.003),
            sample(2.0, 0.008, (3, 0), [0.09, 0.0, 0.0], 0.003),
            // Landing: the front pair's gap is not a peel.
            CrossingSample {
                magnet_gap: [0.009, 0.009, 0.003, 0.003, 0.003, 0.003],
                ..sample(3.0, 0.009, (5, 0), [0.001, 0.0, 0.0], 0.003)
            },
            sample(4.0, 0.012, (5, 2), [0.0; 3], 0.004),
            sample(5.0, 0.013, (0, 255), [0.0; 3], 0.003),
        ];
        let m = CrossingMetrics::compute(&samples, [0.0, -9.81, 0.0]);
        assert_eq!(m.crossings, 1);
        assert_eq!(m.crossing_time_s, Some(4.0));
        assert!((m.max_slip_down_m - 0.002).abs() < 1e-12, "{m:?}");
        assert_eq!(m.max_gap_on_wall_m, 0.004);
        assert_eq!(m.max_lift_m, 0.09);
        assert!((m.min_adhesion_margin.unwrap() - 1.91).abs() < 1e-12);
        assert_eq!(m.final_phase, "driving");
        let csv = crossing_csv(&samples[..1]);
        assert_eq!(csv.lines().next(), Some(CROSSING_HEADER));
        assert!(csv.lines().nth(1).unwrap().ends_with(",2,,driving"), "{csv}");
        assert_eq!(
            csv.lines().nth(1).unwrap().split(',').count(),
            CROSSING_HEADER.split(',').count()
        );
    }

    #[test]
    fn a_run_without_a_machine_has_no_margin_no_crossing_and_every_pair_on_the_wall() {
        let samples = [
            CrossingSample {
                margin: f64::NAN,
                ..sample(0.0, 0.0, NO_MACHINE, [0.0, 0.015, 0.0], 0.003)
            },
            CrossingSample {
                margin: f64::NAN,
                magnet_gap: [0.003, 0.003, 0.0045, 0.003, 0.003, 0.003],
                ..sample(1.0, -0.004, NO_MACHINE, [0.0, 0.015, 0.0], 0.003)
            },
        ];
        let m = CrossingMetrics::compute(&samples, [0.0, -9.81, 0.0]);
        assert_eq!((m.crossings, m.crossing_time_s, m.min_adhesion_margin), (0, None, None));
        // The middle pair, raised onto a hull, still stands on the steel.
        assert_eq!(m.max_gap_on_wall_m, 0.0045);
        assert!(
            (m.max_slip_down_m - 0.004).abs() < 1e-12 && m.final_phase == "none",
            "{m:?}"
        );
        let csv = crossing_csv(&samples[..1]);
        assert!(csv.lines().nth(1).unwrap().ends_with(",,,none"), "{csv}");
    }
}
