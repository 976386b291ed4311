//! The console's weld job: a scene whose controller welds a seam. The operator sets the travel
//! speed (the seam, its groove and the weld's sequence are the scene's); each start runs the
//! scene with its first weld controller at that speed, the others dropped.

use ferroclimb_model::seam::Seam;
use ferroclimb_scene::{Scene, schema::WeldController, values::Positive};
use serde::Serialize;
use serde_json::Value;

use crate::path::MAX_SPEED_MM_MIN;

/// The weld a console scene runs: its first weld controller and the seam it names.
#[derive(Clone, Debug)]
pub struct WeldJob {
    /// The weld controller's name.
    pub controller: String,
    /// The seam's name in the world.
    pub seam_name: String,
    /// The seam as drawn (no fit-up: the operator sees what the drawing says).
    pub seam: Seam,
    /// Where the weld starts and ends along the drawn line, m.
    pub span: (f64, f64),
    /// The scene's travel speed, mm/min, and its run's duration at that speed, s.
    pub scene_speed: (f64, f64),
}

/// What the page draws of the weld: the drawn seam and how long the weld takes.
#[derive(Clone, Debug, Serialize)]
pub struct WeldPreview {
    /// The seam's name.
    pub seam: String,
    /// (x, y) along the drawn seam every 10 mm, from its start to its end, m.
    pub points: Vec<[f64; 2]>,
    /// Where the weld starts and ends along it, m.
    pub span: [f64; 2],
    /// The run's duration at this speed, s.
    pub duration_s: f64,
    /// The weld's length, mm.
    pub length_mm: f64,
}

/// The scene's weld job, if its controllers include a weld controller whose seam is in the
/// world (the loader has checked that it is).
pub fn job_of(scene: &Scene) -> Option<WeldJob> {
    let w = scene.controllers.iter().find_map(|c| c.get::<WeldController>())?;
    let spec = scene.world.seams.iter().find(|s| s.name == w.seam)?;
    let seam = ferroclimb_scene::spawn::seam(spec, false)?;
    let end = w.end.map_or(seam.length(), |e| e.get().min(seam.length()));
    Some(WeldJob {
        controller: w.name.clone(),
        seam_name: w.seam.clone(),
        span: (w.start.get(), end),
        scene_speed: (w.speed_mm_min.get(), scene.run.duration.get()),
        seam,
    })
}

/// The request's travel speed, mm/min, checked as the platform's path speed is.
pub fn speed(v: &Value) -> Result<f64, String> {
    let speed = match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
    .ok_or_else(|| format!("travel speed {v}: expected a number of mm/min"))?;
    if !(speed > 0.0 && speed <= MAX_SPEED_MM_MIN) {
        return Err(format!(
            "travel speed {speed} mm/min: expected more than 0 and at most the robot's {MAX_SPEED_MM_MIN} mm/min"
        ));
    }
    Ok(speed)
}

/// The run's duration at `speed`: the scene's, stretched as the travel slows (whole seconds,
/// so every dt that divides a second divides it).
fn duration(job: &WeldJob, speed: f64) -> f64 {
    let (scene_speed, scene_duration) = job.scene_speed;
    (scene_duration * (scene_speed / speed).max(1.0)).ceil()
}

/// The drawn seam from the weld's start to its end.
pub fn preview(job: &WeldJob, speed: f64) -> WeldPreview {
    let (a, b) = job.span;
    let n = (((b - a) / 0.01).ceil() as usize).clamp(2, 5000);
    let points = (0..=n)
        .map(|i| {
            let (p, _) = job.seam.drawn_at(a + (b - a) * i as f64 / n as f64);
            [p.x, p.y]
        })
        .collect();
    WeldPreview {
        seam: job.seam_name.clone(),
        points,
        span: [a, b],
        duration_s: duration(job, speed),
        length_mm: (b - a) * 1000.0,
    }
}

/// The console's scene with its first weld controller alone, at this travel speed.
pub fn scene_for(base: &Scene, job: &WeldJob, speed: f64) -> Result<Scene, String> {
    let mut scene = base.clone();
    let first = scene
        .controllers
        .iter()
        .position(|c| c.get::<WeldController>().is_some())
        .ok_or("the console's scene has no weld controller")?;
    let mut controller = scene.controllers.swap_remove(first);
    let w = controller
        .get_mut::<WeldController>()
        .ok_or("the console's scene has no weld controller")?;
    w.speed_mm_min = Positive::new(speed).ok_or("speed")?;
    scene.controllers = vec![controller];
    scene.run.duration = Positive::new(duration(job, speed)).ok_or("duration")?;
    Ok(scene)
}

/// Where a seam point the camera found, (s, lateral) on the drawn line, lies on the surface.
pub fn on_surface(seam: &Seam, s: f64, lateral: f64) -> [f64; 2] {
    let (p, t) = seam.drawn_at(s);
    let l = ferroclimb_model::seam::left(t);
    [p.x + l.x * lateral, p.y + l.y * lateral]
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_speed_is_a_number_within_the_robots() {
        assert_eq!(speed(&json!(600)), Ok(600.0));
        assert_eq!(speed(&json!(" 450.5 ")), Ok(450.5));
        assert!(speed(&json!(0)).unwrap_err().contains("more than 0"));
        assert!(speed(&json!(2500)).unwrap_err().contains("at most the robot's 1800"));
        assert!(speed(&json!("fast")).unwrap_err().contains("expected a number"));
        assert!(speed(&json!(null)).is_err());
    }

    fn job() -> WeldJob {
        use ferroclimb_model::seam::{FitUp, Groove};
        let groove = Groove {
            width: 0.008,
            depth: 0.004,
            gap: 0.001,
        };
        let seam = Seam::new(
            vec![nalgebra::Vector2::new(1.0, 0.3), nalgebra::Vector2::new(1.0, 2.0)],
            groove,
            FitUp::none(),
        )
        .unwrap();
        WeldJob {
            controller: "weld".into(),
            seam_name: "butt".into(),
            seam,
            span: (0.1, 1.7),
            scene_speed: (600.0, 240.0),
        }
    }

    #[test]
    fn the_preview_draws_the_welded_span_and_a_slower_weld_runs_longer() {
        let j = job();
        let p = preview(&j, 600.0);
        assert_eq!(p.duration_s, 240.0);
        assert!((p.length_mm - 1600.0).abs() < 1e-9);
        assert!((p.points[0][1] - 0.4).abs() < 1e-12 && (p.points.last().unwrap()[1] - 2.0).abs() < 1e-12);
        assert_eq!(preview(&j, 300.0).duration_s, 480.0);
        // Faster keeps the scene's time (the crossing's and the sequence's own time stay).
        assert_eq!(preview(&j, 1200.0).duration_s, 240.0);
    }

    #[test]
    fn a_found_seam_point_lies_left_of_the_drawn_line_by_its_lateral() {
        // Up the wall (+y), left is −x.
        let p = on_surface(&job().seam, 0.5, 0.002);
        assert!((p[0] - 0.998).abs() < 1e-12 && (p[1] - 0.8).abs() < 1e-12, "{p:?}");
    }
}
