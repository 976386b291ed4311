//! RON text: the options every scene file is read and printed with, and ron's errors turned
//! into scene errors that name the key or the text found.

use std::path::Path;

use ron::{extensions::Extensions, options::Options};

use crate::{error::SceneError, locate::Locator};

/// RON options used for scenes and for printing them back.
pub fn ron_options() -> Options {
    Options::default().with_default_extension(Extensions::UNWRAP_VARIANT_NEWTYPES | Extensions::IMPLICIT_SOME)
}

/// A RON error in `text` (from `path`) as a scene error.
pub fn parse_error(path: &Path, text: &str, e: &ron::error::SpannedError) -> SceneError {
    let (line, col) = (e.span.start.line, e.span.start.col);
    SceneError::at(path, Some((line, col)), describe(&e.code, text, line, col))
}

/// ron's message, with the key whose value was refused, or the text that was found where
/// the syntax expected something else.
pub(crate) fn describe(code: &ron::Error, text: &str, line: usize, col: usize) -> String {
    use ron::Error as E;
    let message = code.to_string();
    match code {
        E::Message(_) | E::InvalidValueForType { .. } => match Locator::new(text).key_before(line, col) {
            Some(key) => format!("`{key}`: {message}"),
            None => message,
        },
        E::NoSuchStructField { .. }
        | E::NoSuchEnumVariant { .. }
        | E::MissingStructField { .. }
        | E::DuplicateStructField { .. }
        | E::ExpectedDifferentStructName { .. } => message,
        E::Eof => "the file ends too early; expected the rest of the value (a closing `)` or `]`?)".into(),
        _ => {
            let mut m = message;
            if let Some(first) = m.get(..1) {
                m = first.to_lowercase() + &m[1..];
            }
            match found_at(text, line, col) {
                Some(found) => format!("{m}, found `{found}`"),
                None => format!("{m}, found the end of the file"),
            }
        }
    }
}

/// The text that starts at (line, col), after any whitespace: up to 24 characters.
fn found_at(text: &str, line: usize, col: usize) -> Option<String> {
    let offset: usize = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum();
    let rest = text.get(offset..)?;
    let skip: usize = rest.chars().take(col.saturating_sub(1)).map(char::len_utf8).sum();
    let token: String = rest
        .get(skip..)?
        .trim_start()
        .chars()
        .take_while(|c| !c.is_whitespace())
        .take(24)
        .collect();
    (!token.is_empty()).then_some(token)
}
