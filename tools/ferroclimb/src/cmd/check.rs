//! `ferroclimb check` and `scene expand`: validate a scene; print it resolved.

use std::path::Path;

use ferroclimb::scene;

use crate::print_out;

/// Loads and validates a scene, and says what it holds.
pub(crate) fn run(path: &Path) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    outln!(
        "ok: {}: scene `{}`, {} controller(s), {} ticks of {} s",
        path.display(),
        s.name,
        s.controllers.len(),
        ferroclimb::plan::ticks(s),
        s.run.dt
    );
    // A weld's corners: where the platform turns and what the arm is left to take up.
    for weld in ferroclimb::weld::weld_plans(s) {
        let Ok(plans) = weld.corners else { continue };
        outln!(
            "  weld `{}`: seam `{}`, {:.3} m, {} corner(s) ahead of its start",
            weld.name,
            weld.seam,
            weld.length,
            plans.len()
        );
        for c in plans {
            let shape = if c.radius > 0.0 {
                format!("rounded at {:.2} m", c.radius)
            } else {
                "sharp".to_string()
            };
            outln!(
                "    point {}: turns {:+.1}°, {shape}; the platform's arc takes {:.3} m either side, the trailing torch carried {:.1} mm off the seam (the arm takes it up)",
                c.point,
                c.turn.to_degrees(),
                c.tangent,
                c.swing * 1e3
            );
        }
    }
    Ok(())
}

/// Prints the scene with its includes inlined and every default written out.
pub(crate) fn expand(path: &Path) -> Result<(), String> {
    crate::registry()
        .load(path)
        .map_err(|e| e.to_string())
        .and_then(|s| print_out(&scene::expand(&s.scene)))
}
