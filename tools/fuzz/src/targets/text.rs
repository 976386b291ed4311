//! The scene loader (a scene's own text, and a part it includes), the console's path requests
//! and the Foxglove WebSocket's client messages.

use std::{
    path::{Path, PathBuf},
    time::{Duration, Instant},
};

use ferroclimb::{Registry, scene::Scene};
use ferroclimb_console::foxglove::Client;

use crate::campaign::Target;

/// Tokens of RON and of the scene format.
fn ron_tokens() -> Vec<Vec<u8>> {
    [
        "(",
        ")",
        "[",
        "]",
        "{",
        "}",
        ":",
        ",",
        "\"",
        "//",
        "/*",
        "*/",
        "r#\"",
        "Some(",
        "None",
        "true",
        "1e309",
        "-",
        "Include(file: \"",
        "params: {",
        "\"x\": ",
        "Inline(",
        "Platform(",
        "Arm(",
        "Rapier(",
        "Model(",
        "Hardware(",
        "Consistent(",
        "New(",
        "Pose(",
        "Run(",
        "dt: ",
        "duration: ",
        "format: 1,",
        "format: 2,",
        "\\u{0}",
        "\u{feff}",
        "é",
        "\\",
        "../",
        "/etc/passwd",
        "name: ",
        "\n",
    ]
    .iter()
    .map(|t| t.as_bytes().to_vec())
    .collect()
}

/// A refusal of the scene loader names the file it is about (the scene, a part, a weights
/// file), and the line and column when it points at a place: `<path>[:line:col]: message`.
fn scene_message(message: &str) -> Result<(), String> {
    let first = message.lines().next().unwrap_or_default();
    let Some((head, rest)) = first.split_once(": ") else {
        return Err("no `file: ` at its start".into());
    };
    let path = match head.strip_suffix(|c: char| c.is_ascii_digit()) {
        // `path:line:col`
        Some(_) => head.rsplitn(3, ':').nth(2).unwrap_or(head),
        None => head,
    };
    if path.is_empty() || path.contains(' ') || !(path.contains('/') || path.ends_with(".ron")) {
        return Err("the file name is missing".into());
    }
    let text = rest.trim();
    if text.is_empty() {
        return Err("says nothing after the place".into());
    }
    // A message is at most 1000 characters (`elide`), after its file and place.
    if let Some(line) = message.lines().find(|l| l.chars().count() > 1200) {
        return Err(format!(
            "a line {} characters long (at most 1200)",
            line.chars().count()
        ));
    }
    Ok(())
}

/// A scene's text, loaded as `ferroclimb check` loads it (its includes read beside it).
pub struct SceneText {
    registry: Registry,
    path: PathBuf,
    corpus: Vec<Vec<u8>>,
}

impl SceneText {
    /// The scenes of `root/scenes` as corpus; inputs are read as `root/scenes/fuzzed.ron`.
    pub fn new(root: &Path) -> Result<Self, String> {
        let dir = root.join("scenes");
        let mut corpus = Vec::new();
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            // Not the hidden scratch scenes tests and tools write beside the real ones.
            .filter(|p| p.extension().is_some_and(|x| x == "ron"))
            .filter(|p| !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
            .collect();
        files.sort();
        for f in files {
            corpus.push(std::fs::read(&f).map_err(|e| format!("{}: {e}", f.display()))?);
        }
        Ok(Self {
            registry: Registry::paper(),
            path: dir.join("fuzzed.ron"),
            corpus,
        })
    }
}

impl Target for SceneText {
    fn name(&self) -> &'static str {
        "scene"
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        self.corpus.clone()
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        ron_tokens()
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        let text = String::from_utf8_lossy(input);
        self.registry
            .load_str(&self.path, &text)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        scene_message(message)
    }
}

/// A part a scene includes, rewritten before each load: the include path of the loader.
pub struct IncludedPart {
    registry: Registry,
    name: &'static str,
    scene: PathBuf,
    part: PathBuf,
    original: Vec<u8>,
}

impl IncludedPart {
    /// `part` (in `scenes/parts`) as `scene` includes it, in a copy of `root/scenes` under
    /// `work`.
    pub fn new(root: &Path, work: &Path, name: &'static str, scene: &str, part: &str) -> Result<Self, String> {
        let dir = work.join(format!("fuzz-{name}-{}", std::process::id()));
        copy_dir(&root.join("scenes"), &dir)?;
        let part = dir.join("parts").join(part);
        let original = std::fs::read(&part).map_err(|e| format!("{}: {e}", part.display()))?;
        Ok(Self {
            registry: Registry::paper(),
            name,
            scene: dir.join(scene),
            part,
            original,
        })
    }
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::create_dir_all(to).map_err(|e| format!("{}: {e}", to.display()))?;
    for entry in std::fs::read_dir(from).map_err(|e| format!("{}: {e}", from.display()))? {
        let entry = entry.map_err(|e| e.to_string())?;
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if src.is_dir() {
            copy_dir(&src, &dst)?;
        } else {
            std::fs::copy(&src, &dst).map_err(|e| format!("{}: {e}", src.display()))?;
        }
    }
    Ok(())
}

impl Target for IncludedPart {
    fn name(&self) -> &'static str {
        self.name
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        vec![self.original.clone()]
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        ron_tokens()
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        std::fs::write(&self.part, input).map_err(|e| format!("fuzz: cannot write {}: {e}", self.part.display()))?;
        self.registry.load(&self.scene).map(|_| ()).map_err(|e| e.to_string())
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        scene_message(message)
    }
}

/// The console's `POST /api/path` and `/api/start` bodies, checked as the console checks them.
pub struct ConsoleBody {
    name: &'static str,
    base: Scene,
    job: ferroclimb_console::Job,
    scene: PathBuf,
    kinds: ferroclimb::scene::kind::Kinds,
}

impl ConsoleBody {
    /// With the console's default scene, `root/scenes/console.ron`: a path and a speed.
    pub fn new(root: &Path) -> Result<Self, String> {
        Self::on(root, "console", "scenes/console.ron")
    }

    /// With the console's weld, `root/scenes/console_weld.ron`: a travel speed.
    pub fn weld(root: &Path) -> Result<Self, String> {
        Self::on(root, "console-weld", "scenes/console_weld.ron")
    }

    fn on(root: &Path, name: &'static str, scene: &str) -> Result<Self, String> {
        let registry = Registry::paper();
        let scene = root.join(scene);
        let loaded = registry.load(&scene).map_err(|e| e.to_string())?;
        let job = ferroclimb_console::Job::of(&loaded.scene, ferroclimb::registry::drives_platform)
            .ok_or_else(|| format!("{}: no console job", scene.display()))?;
        Ok(Self {
            name,
            base: loaded.scene,
            job,
            scene,
            kinds: registry.kinds().clone(),
        })
    }
}

impl Target for ConsoleBody {
    fn name(&self) -> &'static str {
        self.name
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        let bodies: &[&str] = if self.name == "console-weld" {
            &[
                r#"{"speed_mm_min": 600}"#,
                r#"{"speed_mm_min": "300.5"}"#,
                r#"{"path": "L 700", "speed_mm_min": 1800}"#,
            ]
        } else {
            &[
                r#"{"path": "L 700", "speed_mm_min": 600}"#,
                r#"{"path": "L 500, A 300 90, L 200", "speed_mm_min": "900"}"#,
                r#"{"path": "A 250 -45; L 100\nA 400 30", "speed_mm_min": 1200.5}"#,
                r#"{"path": "L 1000, A 500 180, L 1000, A 500 180", "speed_mm_min": 1800}"#,
            ]
        };
        bodies.iter().map(|b| b.as_bytes().to_vec()).collect()
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        with_json(&[
            "true",
            "\\u0000",
            "\\ud800",
            "L ",
            "A ",
            "T ",
            ", ",
            ";",
            "\n",
            "-",
            "1e309",
            "\"path\": ",
            "\"speed_mm_min\": ",
            "é",
        ])
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        ferroclimb_console::checked_request(&self.base, &self.job, &self.scene, &self.kinds, input).map(|_| ())
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        short_and_said(message, 1000)
    }
}

/// JSON's own tokens, then `more`, as a mutator's dictionary.
fn with_json(more: &[&str]) -> Vec<Vec<u8>> {
    ["{", "}", "[", "]", "\"", ":", ",", "null"]
        .iter()
        .chain(more)
        .map(|t| t.as_bytes().to_vec())
        .collect()
}

/// A refusal an operator reads: something, and not a wall of echoed input.
fn short_and_said(message: &str, most: usize) -> Result<(), String> {
    if message.trim().is_empty() {
        return Err("empty".into());
    }
    if message.chars().count() > most {
        return Err(format!("{} characters long (at most {most})", message.chars().count()));
    }
    Ok(())
}

/// Separates the messages of one Foxglove connection in an input.
const NEXT: u8 = b'\x1e';

/// A Foxglove WebSocket connection's text messages (one input = one connection's messages,
/// separated by the record separator 0x1e), 25 ms apart.
pub struct FoxgloveMessages;

impl Target for FoxgloveMessages {
    fn name(&self) -> &'static str {
        "foxglove"
    }
    fn corpus(&self) -> Vec<Vec<u8>> {
        let sep = char::from(NEXT);
        [
            format!(
                r#"{{"op": "subscribe", "subscriptions": [{{"id": 1, "channelId": 1}}, {{"id": 2, "channelId": 3}}]}}{sep}{{"op": "unsubscribe", "subscriptionIds": [1]}}"#
            ),
            r#"{"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 6}]}"#.to_string(),
            format!(
                r#"{{"op": "unsubscribe", "subscriptionIds": []}}{sep}{{"op": "subscribe", "subscriptions": []}}"#
            ),
        ]
        .iter()
        .map(|b| b.as_bytes().to_vec())
        .collect()
    }
    fn dictionary(&self) -> Vec<Vec<u8>> {
        with_json(&[
            "\"op\": ",
            "\"subscribe\"",
            "\"unsubscribe\"",
            "\"advertise\"",
            "\"id\": ",
            "\"channelId\": ",
            "\"subscriptions\": ",
            "\"subscriptionIds\": ",
            "4294967296",
            "-1",
            "\u{1e}",
            "{\"id\": 1, \"channelId\": 1}, ",
        ])
    }
    fn run(&mut self, input: &[u8]) -> Result<(), String> {
        let mut client = Client::new((1..=6).collect());
        let t0 = Instant::now();
        let mut refusals = Vec::new();
        for (i, message) in input.split(|b| *b == NEXT).enumerate() {
            let text = String::from_utf8_lossy(message);
            let verdict = client.handle(&text, t0 + Duration::from_millis(25 * i as u64));
            for s in &verdict.statuses {
                match (s["op"].as_str(), s["level"].as_u64(), s["message"].as_str()) {
                    (Some("status"), Some(0..=2), Some(m)) => refusals.push(m.to_string()),
                    _ => refusals.push(format!("UNCLEAR: not a status message: {s}")),
                }
            }
            if verdict.disconnect {
                break;
            }
        }
        if refusals.is_empty() {
            Ok(())
        } else {
            Err(refusals.join("\u{1}"))
        }
    }
    fn clear(&self, message: &str) -> Result<(), String> {
        for m in message.split('\u{1}') {
            if m.starts_with("UNCLEAR: ") {
                return Err(m.to_string());
            }
            short_and_said(m, 1000)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_refusal_must_name_its_file_and_place() {
        assert!(scene_message("scenes/x.ron:3:7: expected `)`").is_ok());
        assert!(scene_message("/tmp/a/parts/p.ron: cannot read: No such file").is_ok());
        assert!(scene_message("/work/scenes/weights: cannot read the weights file: Is a directory").is_ok());
        assert!(scene_message("expected `)`").is_err());
        assert!(scene_message("scenes/x.ron:3:7: ").is_err());
        assert!(scene_message("x.ron").is_err());
        assert!(scene_message("the thing: failed").is_err());
    }
}
