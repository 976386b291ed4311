//! The parsers that take outside input, each as a campaign target.

mod binary;
mod text;

use std::path::Path;

pub use binary::{McapLog, ModbusAnswers};
pub use text::{ConsoleBody, FoxgloveMessages, IncludedPart, SceneText};

use crate::campaign::Target;

/// Every target's name, in the order `all` runs them.
pub const NAMES: &[&str] = &[
    "scene",
    "include-robot",
    "include-drives",
    "modbus",
    "console",
    "console-weld",
    "foxglove",
    "mcap",
];

/// The target called `name`, reading the repository at `root` and writing under `work`.
pub fn by_name(name: &str, root: &Path, work: &Path) -> Result<Box<dyn Target>, String> {
    Ok(match name {
        "scene" => Box::new(SceneText::new(root)?),
        "include-robot" => Box::new(IncludedPart::new(
            root,
            work,
            "include-robot",
            "paper_platform.ron",
            "paper_robot.ron",
        )?),
        "include-drives" => Box::new(IncludedPart::new(
            root,
            work,
            "include-drives",
            "paper_platform_hw.ron",
            "paper_drives.ron",
        )?),
        "modbus" => Box::new(ModbusAnswers::new(root)?),
        "console" => Box::new(ConsoleBody::new(root)?),
        "console-weld" => Box::new(ConsoleBody::weld(root)?),
        "foxglove" => Box::new(FoxgloveMessages),
        "mcap" => Box::new(McapLog::new()?),
        other => {
            return Err(format!(
                "unknown target `{other}`; expected one of {}",
                NAMES.join(", ")
            ));
        }
    })
}
