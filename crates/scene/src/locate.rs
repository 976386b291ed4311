//! Finds keys and string literals in RON text, skipping comments and strings, so checks made
//! after parsing can still point at a line and column.

/// A token of interest and its 1-based position.
#[derive(Clone, Debug, PartialEq)]
struct Token {
    text: String,
    /// True for a key (an identifier followed by `:`), false for a string literal.
    is_key: bool,
    line: usize,
    col: usize,
}

struct Cursor {
    chars: Vec<char>,
    i: usize,
    line: usize,
    col: usize,
}

impl Cursor {
    fn peek(&self, ahead: usize) -> Option<char> {
        self.chars.get(self.i + ahead).copied()
    }

    fn bump(&mut self) -> Option<char> {
        let ch = self.peek(0)?;
        self.i += 1;
        if ch == '\n' {
            self.line += 1;
            self.col = 1;
        } else {
            self.col += 1;
        }
        Some(ch)
    }
}

/// The keys and string literals of one RON text, in order.
#[derive(Clone, Debug, Default)]
pub struct Locator {
    tokens: Vec<Token>,
}

impl Locator {
    /// Scans `text`.
    pub fn new(text: &str) -> Self {
        let mut c = Cursor {
            chars: text.chars().collect(),
            i: 0,
            line: 1,
            col: 1,
        };
        let mut tokens = Vec::new();
        while let Some(ch) = c.peek(0) {
            if ch == '/' && c.peek(1) == Some('/') {
                while c.peek(0).is_some_and(|x| x != '\n') {
                    c.bump();
                }
            } else if ch == '/' && c.peek(1) == Some('*') {
                c.bump();
                c.bump();
                while c.peek(0).is_some() && !(c.peek(0) == Some('*') && c.peek(1) == Some('/')) {
                    c.bump();
                }
                c.bump();
                c.bump();
            } else if ch == '"' {
                let (line, col) = (c.line, c.col);
                c.bump();
                let mut s = String::new();
                while let Some(x) = c.peek(0).filter(|x| *x != '"') {
                    if x == '\\' {
                        c.bump();
                    }
                    if let Some(y) = c.bump() {
                        s.push(y);
                    }
                }
                c.bump();
                tokens.push(Token {
                    text: s,
                    is_key: false,
                    line,
                    col,
                });
            } else if ch.is_alphabetic() || ch == '_' {
                let (line, col) = (c.line, c.col);
                let mut s = String::new();
                while let Some(x) = c.peek(0).filter(|x| x.is_alphanumeric() || *x == '_') {
                    s.push(x);
                    c.bump();
                }
                let mut j = 0;
                while c.peek(j).is_some_and(char::is_whitespace) {
                    j += 1;
                }
                if c.peek(j) == Some(':') {
                    tokens.push(Token {
                        text: s,
                        is_key: true,
                        line,
                        col,
                    });
                }
            } else {
                c.bump();
            }
        }
        Self { tokens }
    }

    /// Position of the last key of `path`, each key searched after the previous one; if a
    /// key is missing, the position of the deepest key found.
    pub fn key(&self, path: &[&str]) -> Option<(usize, usize)> {
        let mut from = 0;
        let mut found = None;
        for key in path {
            match self.tokens[from..].iter().position(|t| t.is_key && t.text == *key) {
                Some(k) => {
                    let t = &self.tokens[from + k];
                    found = Some((t.line, t.col));
                    from += k + 1;
                }
                None => break,
            }
        }
        found
    }

    /// The last key that starts before (line, col): the key whose value is there.
    pub fn key_before(&self, line: usize, col: usize) -> Option<&str> {
        self.tokens
            .iter()
            .rev()
            .find(|t| t.is_key && (t.line, t.col) < (line, col))
            .map(|t| t.text.as_str())
    }

    /// Position of the `nth` (0-based) string literal equal to `s`.
    pub fn string(&self, s: &str, nth: usize) -> Option<(usize, usize)> {
        self.tokens
            .iter()
            .filter(|t| !t.is_key && t.text == s)
            .nth(nth)
            .map(|t| (t.line, t.col))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_nested_keys_and_skips_comments_and_strings() {
        let text = "// run: (dt: 1)\n(name: \"run: x\",\n  run: (\n    dt: 0.1, /* dt: */ duration: 2.0))";
        let l = Locator::new(text);
        assert_eq!(l.key(&["run", "dt"]), Some((4, 5)));
        assert_eq!(l.key(&["run", "duration"]), Some((4, 24)));
        assert_eq!(l.key(&["run", "missing"]), Some((3, 3)));
        assert_eq!(l.string("run: x", 0), Some((2, 8)));
        assert_eq!(l.key_before(4, 9), Some("dt"));
        assert_eq!(l.key_before(1, 1), None);
    }
}
