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
    let class = match code {
        // A kind's parameters are parsed behind a type erasure, which keeps only the message
        // of the parser's own errors: read the class back from it.
        E::Message(m) => class_of_message(m),
        E::InvalidValueForType { .. } => Class::Value,
        E::NoSuchStructField { .. }
        | E::NoSuchEnumVariant { .. }
        | E::MissingStructField { .. }
        | E::DuplicateStructField { .. }
        | E::ExpectedDifferentStructName { .. } => Class::Field,
        E::Eof => Class::Eof,
        _ => Class::Syntax,
    };
    match class {
        Class::Value => match Locator::new(text).key_before(line, col) {
            Some(key) => format!("`{key}`: {message}"),
            None => message,
        },
        Class::Field => message,
        Class::Eof => "the file ends too early; expected the rest of the value (a closing `)` or `]`?)".into(),
        Class::Syntax => {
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

/// How a message is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Class {
    /// A value was refused: name its key.
    Value,
    /// A field or variant: the message names it.
    Field,
    /// The text ended.
    Eof,
    /// The syntax: say what was found.
    Syntax,
}

/// The class of a message that may be one of ron's own errors as text.
fn class_of_message(m: &str) -> Class {
    use ron::Error as E;
    const FIELD: [&str; 5] = [
        "Unexpected field named `",
        "Unexpected missing field named `",
        "Unexpected duplicate field named `",
        "Unexpected variant named `",
        "Unexpected enum variant named `",
    ];
    if FIELD.iter().any(|f| m.starts_with(f)) || crate::kind::is_unknown_kind(m) {
        return Class::Field;
    }
    if m == E::Eof.to_string() {
        return Class::Eof;
    }
    let syntax = [
        E::ExpectedArray,
        E::ExpectedArrayEnd,
        E::ExpectedBoolean,
        E::ExpectedComma,
        E::ExpectedChar,
        E::ExpectedFloat,
        E::ExpectedInteger,
        E::ExpectedOption,
        E::ExpectedOptionEnd,
        E::ExpectedMap,
        E::ExpectedMapColon,
        E::ExpectedMapEnd,
        E::ExpectedStructLike,
        E::ExpectedUnit,
        E::ExpectedString,
        E::ExpectedStringEnd,
        E::ExpectedIdentifier,
        E::IntegerOutOfBounds,
        E::TrailingCharacters,
        E::UnclosedBlockComment,
        E::UnderscoreAtBeginning,
        E::FloatUnderscore,
    ];
    if syntax.iter().any(|e| e.to_string() == m)
        || m.starts_with("Unexpected char ")
        || m.starts_with("Invalid digit ")
        || m.starts_with("Expected opening `(` for struct ")
    {
        return Class::Syntax;
    }
    Class::Value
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
