//! A test's scratch folder.

use std::path::{Path, PathBuf};

/// A scratch folder, removed when the test that made it ends well; kept (and named on stderr)
/// when it fails, since what a run wrote there is what a failure is read from. Without it a
/// suite run leaves a few hundred MB of runs behind, which a small CI disk does not have.
pub struct Scratch(PathBuf);

impl Scratch {
    /// Takes `path` (which need not exist yet) to remove when dropped.
    pub fn new(path: PathBuf) -> Self {
        Self(path)
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept {} for the failure", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}
