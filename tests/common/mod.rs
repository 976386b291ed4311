//! Test fixtures: scenes written to unique temporary folders.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

mod scratch;
pub use scratch::Scratch;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The paper's platform scene as text.
pub fn paper_platform_text() -> String {
    std::fs::read_to_string(root().join("scenes/paper_platform.ron")).expect("scenes/paper_platform.ron")
}

/// A fresh folder under the system temp dir, unique per test and process, holding a copy of
/// `scenes/parts`; removed when the test passes.
pub fn scene_dir(test: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("ferroclimb-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("parts")).expect("temp dir");
    for entry in std::fs::read_dir(root().join("scenes/parts")).expect("scenes/parts") {
        let entry = entry.expect("entry");
        std::fs::copy(entry.path(), dir.join("parts").join(entry.file_name())).expect("copy part");
    }
    Scratch::new(dir)
}

/// Writes the paper scene with `from` replaced by `to` (which must occur) as `name` in `dir`.
pub fn edited_scene(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = paper_platform_text();
    assert!(text.contains(from), "the paper scene has no `{from}`");
    let path = dir.join(name);
    std::fs::write(&path, text.replacen(from, to, 1)).expect("write scene");
    path
}

/// 1-based (line, column) of the first `needle` in `text`.
pub fn position_of(text: &str, needle: &str) -> (usize, usize) {
    let offset = text.find(needle).expect("needle in text");
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Edits `parts/<part>` in `dir` (a folder from `scene_dir`): `from` must occur.
pub fn edit_part(dir: &Path, part: &str, from: &str, to: &str) -> String {
    let path = dir.join("parts").join(part);
    let text = std::fs::read_to_string(&path).expect("part");
    assert!(text.contains(from), "parts/{part} has no `{from}`");
    let edited = text.replacen(from, to, 1);
    std::fs::write(&path, &edited).expect("write part");
    edited
}
