//! Scene errors: every one names the file, and where it can the line and column.

use std::{fmt, path::PathBuf};

/// A scene that could not be read, parsed or validated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneError {
    /// The file the error is in.
    pub file: PathBuf,
    /// 1-based line and column, when the error has a place in the file.
    pub position: Option<(usize, usize)>,
    /// What was found and what was expected.
    pub message: String,
    /// Context: where an included file was included from, which parameter a value came from.
    pub notes: Vec<String>,
}

impl SceneError {
    /// An error at a place in `file`.
    pub fn at(file: impl Into<PathBuf>, position: Option<(usize, usize)>, message: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            position,
            message: message.into(),
            notes: Vec::new(),
        }
    }

    /// The same error with a note added.
    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((line, col)) = self.position {
            write!(f, ":{line}:{col}")?;
        }
        write!(f, ": {}", self.message)?;
        for note in &self.notes {
            write!(f, "\n  note: {note}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SceneError {}
