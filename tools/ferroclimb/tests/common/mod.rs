//! Running the `ferroclimb` binary from the repository root, with unique temp folders.

#![allow(dead_code)]

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `ferroclimb ARGS` in the repository root.
pub fn ferroclimb(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run ferroclimb")
}

/// A fresh path under the temp dir, unique per test and process (not created).
pub fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ferroclimb-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}
