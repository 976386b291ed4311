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
    Ok(())
}

/// Prints the scene with its includes inlined and every default written out.
pub(crate) fn expand(path: &Path) -> Result<(), String> {
    crate::registry()
        .load(path)
        .map_err(|e| e.to_string())
        .and_then(|s| print_out(&scene::expand(&s.scene)))
}
