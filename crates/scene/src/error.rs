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
        write!(f, ": {}", elide(&self.message))?;
        for note in &self.notes {
            write!(f, "\n  note: {}", elide(note))?;
        }
        Ok(())
    }
}

impl std::error::Error for SceneError {}

/// The longest quoted piece of input a message repeats, characters.
const QUOTED: usize = 60;
/// Characters kept at each end of a longer quoted piece.
const QUOTED_END: usize = 28;
/// The longest message, characters.
const MESSAGE: usize = 1000;

/// A message that quotes hostile input, shortened so it still says what was wrong: a quoted
/// piece (between backticks or double quotes) over 60 characters keeps its first and last 28
/// and says how long it was, and a message over 1000 characters is cut. Messages of the framework quote what
/// they found; a file, a client or a drive can make that a megabyte.
pub fn elide(message: &str) -> std::borrow::Cow<'_, str> {
    let long_quote = message
        .split(['`', '"'])
        .skip(1)
        .step_by(2)
        .any(|q| q.chars().count() > QUOTED);
    if !long_quote && message.chars().count() <= MESSAGE {
        return std::borrow::Cow::Borrowed(message);
    }
    let mut out = String::new();
    let mut rest = message;
    while let Some(open) = rest.find(['`', '"']) {
        let quote = &rest[open..open + 1];
        let Some(len) = rest[open + 1..].find(quote) else {
            break;
        };
        let inner = &rest[open + 1..open + 1 + len];
        out.push_str(&rest[..=open]);
        let n = inner.chars().count();
        if n > QUOTED {
            // Both ends: a path says most at its end (the file), a token at its start.
            out.extend(inner.chars().take(QUOTED_END));
            out.push_str(&format!("…({n} characters)…"));
            out.extend(inner.chars().skip(n - QUOTED_END));
        } else {
            out.push_str(inner);
        }
        out.push_str(quote);
        rest = &rest[open + 2 + len..];
    }
    out.push_str(rest);
    let n = out.chars().count();
    if n > MESSAGE {
        out = out.chars().take(MESSAGE - 40).collect::<String>() + &format!("… ({n} characters in all)");
    }
    std::borrow::Cow::Owned(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_messages_pass_and_long_quotes_are_cut_to_what_they_say() {
        assert_eq!(elide("expected `)`, found `]`"), "expected `)`, found `]`");
        let long = "x".repeat(5000);
        let m = format!("found invalid identifier \"{long}\" at the start; expected `Robot`");
        let e = elide(&m);
        assert_eq!(
            e,
            format!(
                "found invalid identifier \"{x}…(5000 characters)…{x}\" at the start; expected `Robot`",
                x = "x".repeat(28)
            )
        );
        // An unclosed quote, and a message long without quotes.
        let unclosed = format!("piece `{}", "é".repeat(3000));
        let e = elide(&unclosed);
        assert!(e.chars().count() <= 1000 && e.ends_with("characters in all)"), "{e}");
        assert_eq!(elide(""), "");
    }
}
