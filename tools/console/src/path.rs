//! The operator's preset path: parsed and checked on the server, then written into a scene
//! that the scene checks validate once more.

use ferroclimb_model::{
    Pose,
    reference::{MAX_SEGMENTS, PathPiece, PresetPath},
};
use ferroclimb_scene::{
    Scene,
    schema::{PieceSpec, PlatformController, Reference},
    values::{Positive, Real},
};
use serde::Serialize;

/// The robot's speed limit along a path, mm/min.
pub const MAX_SPEED_MM_MIN: f64 = 1800.0;
/// The longest line or arc radius the console accepts, mm.
pub const MAX_LENGTH_MM: f64 = 20_000.0;

/// A checked path: its pieces and speed.
#[derive(Clone, Debug, PartialEq)]
pub struct PathPlan {
    /// The pieces as the scene writes them.
    pub pieces: Vec<PieceSpec>,
    /// Speed, mm/min.
    pub speed_mm_min: f64,
}

/// Parses the operator's path text and speed: pieces `L <mm>` (a line) and `A <radius mm>
/// <degrees>` (an arc, positive to the left), separated by commas, semicolons or new lines.
pub fn parse(text: &str, speed: &serde_json::Value) -> Result<PathPlan, String> {
    let speed_mm_min = match speed {
        serde_json::Value::Number(n) => n.as_f64(),
        serde_json::Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
    .filter(|v| v.is_finite())
    .ok_or_else(|| format!("speed {speed}: expected a number of mm/min"))?;
    if !(speed_mm_min > 0.0 && speed_mm_min <= MAX_SPEED_MM_MIN) {
        return Err(format!(
            "speed {speed_mm_min} mm/min: expected more than 0 and at most the robot's {MAX_SPEED_MM_MIN} mm/min"
        ));
    }
    let mut pieces = Vec::new();
    for (i, raw) in text
        .split([',', ';', '\n'])
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .enumerate()
    {
        let n = i + 1;
        let words: Vec<&str> = raw.split_whitespace().collect();
        let number = |w: &str, what: &str| -> Result<f64, String> {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("piece {n} `{raw}`: {what} `{w}` is not a number"))
        };
        let kind = words[0].to_ascii_lowercase();
        match (kind.as_str(), &words[1..]) {
            ("l" | "line", [mm]) => {
                let mm = number(mm, "the length")?;
                if !(mm > 0.0 && mm <= MAX_LENGTH_MM) {
                    return Err(format!(
                        "piece {n} `{raw}`: length {mm} mm; expected more than 0 and at most {MAX_LENGTH_MM} mm"
                    ));
                }
                pieces.push(PieceSpec::Line {
                    mm: Positive::new(mm).ok_or("length")?,
                });
            }
            ("a" | "arc", [r, deg]) => {
                let (r, deg) = (number(r, "the radius")?, number(deg, "the angle")?);
                if !(r > 0.0 && r <= MAX_LENGTH_MM) {
                    return Err(format!(
                        "piece {n} `{raw}`: radius {r} mm; expected more than 0 and at most {MAX_LENGTH_MM} mm"
                    ));
                }
                if deg == 0.0 || deg.abs() > 360.0 {
                    return Err(format!(
                        "piece {n} `{raw}`: angle {deg}°; expected a non-zero angle within ±360°"
                    ));
                }
                pieces.push(PieceSpec::Arc {
                    radius_mm: Positive::new(r).ok_or("radius")?,
                    degrees: Real::new(deg).ok_or("angle")?,
                });
            }
            _ => {
                return Err(format!(
                    "piece {n} `{raw}`: expected `L <length mm>` or `A <radius mm> <degrees>`"
                ));
            }
        }
    }
    if pieces.is_empty() || pieces.len() > MAX_SEGMENTS {
        return Err(format!(
            "the path has {} pieces; expected 1 to {MAX_SEGMENTS} lines and arcs",
            pieces.len()
        ));
    }
    Ok(PathPlan { pieces, speed_mm_min })
}

/// The path as the model's pieces (m, rad).
pub fn model_pieces(plan: &PathPlan) -> Vec<PathPiece> {
    plan.pieces
        .iter()
        .map(|p| match p {
            PieceSpec::Line { mm } => PathPiece::Line(mm.get() / 1000.0),
            PieceSpec::Arc { radius_mm, degrees } => {
                PathPiece::Arc(radius_mm.get() / 1000.0, degrees.get().to_radians())
            }
        })
        .collect()
}

/// Where the robot starts: the scene's start, else its robot's initial pose.
pub fn start_of(scene: &Scene) -> Pose {
    let p = &scene.robot.initial_pose;
    Pose::new(p.x.get(), p.y.get(), p.theta.get())
}

/// What the page draws: the path's points and its duration.
#[derive(Clone, Debug, Serialize)]
pub struct PathPreview {
    /// (x, y) along the path every 10 mm, m.
    pub points: Vec<[f64; 2]>,
    /// Time along the path at the set speed, s.
    pub duration_s: f64,
    /// Length, mm.
    pub length_mm: f64,
    /// Where the path ends: (x, y, θ), m and rad (drawing goes on from here).
    pub end: [f64; 3],
}

/// Samples the path from the robot's start.
pub fn preview(scene: &Scene, plan: &PathPlan) -> Result<PathPreview, String> {
    let speed = plan.speed_mm_min / 60_000.0;
    let path = PresetPath::new(start_of(scene), &model_pieces(plan), speed, 0.0)
        .ok_or("the path cannot be built from these pieces")?;
    let duration = path.duration();
    let length = duration * speed;
    let n = ((length / 0.01).ceil() as usize).clamp(2, 5000);
    let points = (0..=n)
        .map(|i| {
            let r = path.at(duration * i as f64 / n as f64);
            [r.pose.x, r.pose.y]
        })
        .collect();
    let end = path.end();
    Ok(PathPreview {
        points,
        duration_s: duration,
        length_mm: length * 1000.0,
        end: [end.x, end.y, end.z],
    })
}

/// The console's scene with the operator's path on its first platform controller (the
/// others dropped), starting where the robot stands, long enough to finish the path and
/// settle `settle_s` seconds.
pub fn scene_for(base: &Scene, plan: &PathPlan, settle_s: f64) -> Result<Scene, String> {
    let mut scene = base.clone();
    let first = scene
        .controllers
        .iter()
        .position(|c| c.get::<PlatformController>().is_some())
        .ok_or("the console's scene has no platform controller")?;
    let mut controller = scene.controllers.swap_remove(first);
    let start = scene.robot.initial_pose;
    let p = controller
        .get_mut::<PlatformController>()
        .ok_or("the console's scene has no platform controller")?;
    let d = match &p.reference {
        Reference::Preset { d, .. } => *d,
        _ => Real::new(0.0).ok_or("d")?,
    };
    p.reference = Reference::Preset {
        start,
        speed_mm_min: Positive::new(plan.speed_mm_min).ok_or("speed")?,
        pieces: plan.pieces.clone(),
        d,
    };
    scene.controllers = vec![controller];
    let preview = preview(&scene, plan)?;
    // Whole seconds, so every dt that divides a second divides the duration.
    let duration = (preview.duration_s + settle_s).ceil();
    scene.run.duration = Positive::new(duration).ok_or("duration")?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn lines_and_arcs_parse() {
        let p = parse("L 400, A 200 -90; line 485.84", &json!(700)).unwrap();
        assert_eq!(p.pieces.len(), 3);
        assert_eq!(p.speed_mm_min, 700.0);
        assert!(parse("L 700", &json!("700")).is_ok());
    }

    #[test]
    fn bad_input_says_what_was_expected() {
        let e = |t: &str, s: serde_json::Value| parse(t, &s).unwrap_err();
        assert_eq!(
            e("L 700", json!(2000)),
            "speed 2000 mm/min: expected more than 0 and at most the robot's 1800 mm/min"
        );
        assert_eq!(e("L 700", json!("fast")), "speed \"fast\": expected a number of mm/min");
        assert_eq!(
            e("L -5", json!(700)),
            "piece 1 `L -5`: length -5 mm; expected more than 0 and at most 20000 mm"
        );
        assert_eq!(
            e("L 7, A 200", json!(700)),
            "piece 2 `A 200`: expected `L <length mm>` or `A <radius mm> <degrees>`"
        );
        assert_eq!(
            e("A 200 0", json!(700)),
            "piece 1 `A 200 0`: angle 0°; expected a non-zero angle within ±360°"
        );
        assert_eq!(e("L x", json!(700)), "piece 1 `L x`: the length `x` is not a number");
        assert_eq!(
            e("", json!(700)),
            "the path has 0 pieces; expected 1 to 8 lines and arcs"
        );
        assert_eq!(
            e("L NaN", json!(700)),
            "piece 1 `L NaN`: the length `NaN` is not a number"
        );
    }
}
