//! Scene values by their path — `world.friction`, `controllers[new].law_v.k1`,
//! `robot.wheel_pairs[*].magnet.pull.f0` — found in a scene's RON text and replaced there.
//!
//! A sweep or a tuner edits the text, not the parsed scene, so that every edited scene is read
//! back through the loader with all its checks (a value out of range is refused at its line
//! and column like a hand-written one), and so that the edited text is itself a scene file
//! that reruns the sample. Paths address the *expanded* scene (`ferroclimb scene expand`),
//! where every part is inline and every default is written out.

use std::ops::Range;

/// One step of a path.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// `.name`: a field of a struct or of a kind's parameters.
    Field(String),
    /// `[3]`: an element of a list or a tuple.
    Index(usize),
    /// `[*]`: every element.
    All,
    /// `[new]`, `[Pose]`: the elements whose `name` is that, or whose kind is that.
    Named(String),
}

/// A parsed path.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePath {
    text: String,
    steps: Vec<Step>,
}

impl std::fmt::Display for ScenePath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

impl ScenePath {
    /// Parses `a.b[2].c[*].d[name]`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = |why: &str| Err(format!("path `{text}`: {why}"));
        let mut steps = Vec::new();
        for (k, segment) in text.split('.').enumerate() {
            let (name, mut rest) = segment.split_at(segment.find('[').unwrap_or(segment.len()));
            if name.is_empty() && k > 0 {
                return bad("an empty field between dots");
            }
            if !name.chars().all(is_ident) {
                return bad(&format!("`{name}` is not a field name (letters, digits and `_`)"));
            }
            if !name.is_empty() {
                steps.push(Step::Field(name.to_string()));
            }
            while !rest.is_empty() {
                let Some(close) = rest.find(']') else {
                    return bad("a `[` without its `]`");
                };
                let inner = &rest[1..close];
                steps.push(if inner == "*" {
                    Step::All
                } else if let Ok(i) = inner.parse::<usize>() {
                    Step::Index(i)
                } else if !inner.is_empty() && inner.chars().all(is_ident) {
                    Step::Named(inner.to_string())
                } else {
                    return bad(&format!("`[{inner}]` is neither an index, `*` nor a name"));
                });
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return bad(&format!("`{rest}` after `]`"));
                }
            }
        }
        if steps.is_empty() {
            return bad("empty");
        }
        Ok(Self {
            text: text.to_string(),
            steps,
        })
    }

    /// The path as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }
}

/// A RON value in a text: where it is, its kind (the identifier before its parentheses) and
/// what it holds.
#[derive(Clone, Debug)]
struct Node {
    span: Range<usize>,
    kind: Option<String>,
    body: Body,
}

#[derive(Clone, Debug)]
enum Body {
    /// A number, string, identifier or unit.
    Leaf,
    /// `Kind(a: .., b: ..)` or `(a: .., b: ..)`.
    Fields(Vec<(String, Node)>),
    /// `[..]` or `Kind(.., ..)` or `(.., ..)`.
    Items(Vec<Node>),
    /// `{k: v, ..}`.
    Map,
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn err<T>(&self, what: &str) -> Result<T, String> {
        let line = self.s[..self.i.min(self.s.len())]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        Err(format!("line {line}: {what}"))
    }

    fn skip(&mut self) {
        loop {
            while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
                self.i += 1;
            }
            if self.s[self.i..].starts_with(b"//") {
                while self.i < self.s.len() && self.s[self.i] != b'\n' {
                    self.i += 1;
                }
            } else if self.s[self.i..].starts_with(b"/*") {
                match self.s[self.i + 2..].windows(2).position(|w| w == b"*/") {
                    Some(p) => self.i += p + 4,
                    None => self.i = self.s.len(),
                }
            } else {
                return;
            }
        }
    }

    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    fn expect(&mut self, b: u8) -> Result<(), String> {
        self.skip();
        if self.peek() == Some(b) {
            self.i += 1;
            Ok(())
        } else {
            self.err(&format!("expected `{}`", b as char))
        }
    }

    fn ident(&mut self) -> Option<String> {
        let start = self.i;
        if self.s[self.i..].starts_with(b"r#") && self.s.get(self.i + 2).is_some_and(|b| b.is_ascii_alphabetic()) {
            self.i += 2;
        }
        let word = self.i;
        while self.peek().is_some_and(|b| b.is_ascii_alphanumeric() || b == b'_') {
            self.i += 1;
        }
        if self.i == word || self.s[word].is_ascii_digit() {
            self.i = start;
            return None;
        }
        Some(String::from_utf8_lossy(&self.s[word..self.i]).into_owned())
    }

    fn string(&mut self) -> Result<(), String> {
        // At `"`, or at `r#..#"` of a raw string.
        let hashes = if self.peek() == Some(b'r') {
            self.i += 1;
            let h = self.s[self.i..].iter().take_while(|&&b| b == b'#').count();
            self.i += h;
            Some(h)
        } else {
            None
        };
        self.i += 1; // the opening quote
        loop {
            match self.peek() {
                None => return self.err("a string without its closing quote"),
                Some(b'\\') if hashes.is_none() => self.i += 2,
                Some(b'"') => {
                    self.i += 1;
                    let h = hashes.unwrap_or(0);
                    if self.s[self.i..].iter().take(h).all(|&b| b == b'#') && self.s.len() >= self.i + h {
                        self.i += h;
                        return Ok(());
                    }
                }
                Some(_) => self.i += 1,
            }
        }
    }

    fn value(&mut self) -> Result<Node, String> {
        self.skip();
        let start = self.i;
        let leaf = |p: &Self| Node {
            span: start..p.i,
            kind: None,
            body: Body::Leaf,
        };
        match self.peek() {
            None => self.err("expected a value, found the end"),
            Some(b'"') => {
                self.string()?;
                Ok(leaf(self))
            }
            Some(b'r') if matches!(self.s.get(self.i + 1), Some(b'"' | b'#')) && !self.raw_ident_ahead() => {
                self.string()?;
                Ok(leaf(self))
            }
            Some(b'(') => self.parens(start, None),
            Some(b'[') => {
                self.i += 1;
                let items = self.items(b']')?;
                Ok(Node {
                    span: start..self.i,
                    kind: None,
                    body: Body::Items(items),
                })
            }
            Some(b'{') => {
                self.i += 1;
                loop {
                    self.skip();
                    if self.peek() == Some(b'}') {
                        self.i += 1;
                        break;
                    }
                    self.value()?;
                    self.expect(b':')?;
                    self.value()?;
                    self.skip();
                    if self.peek() == Some(b',') {
                        self.i += 1;
                    }
                }
                Ok(Node {
                    span: start..self.i,
                    kind: None,
                    body: Body::Map,
                })
            }
            Some(b) if b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.') => {
                while self
                    .peek()
                    .is_some_and(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-' | b'+'))
                {
                    self.i += 1;
                }
                Ok(leaf(self))
            }
            Some(_) => {
                let Some(kind) = self.ident() else {
                    return self.err(&format!("unexpected `{}`", self.s[self.i] as char));
                };
                let end = self.i;
                self.skip();
                if self.peek() == Some(b'(') {
                    self.parens(start, Some(kind))
                } else {
                    Ok(Node {
                        span: start..end,
                        kind: Some(kind),
                        body: Body::Leaf,
                    })
                }
            }
        }
    }

    fn raw_ident_ahead(&self) -> bool {
        self.s.get(self.i + 1) == Some(&b'#') && self.s.get(self.i + 2).is_some_and(|b| b.is_ascii_alphabetic())
    }

    /// At `(`: a struct's fields or a tuple's items.
    fn parens(&mut self, start: usize, kind: Option<String>) -> Result<Node, String> {
        self.i += 1;
        self.skip();
        let at = self.i;
        let is_struct = self.ident().is_some() && {
            self.skip();
            self.peek() == Some(b':')
        };
        self.i = at;
        let body = if is_struct {
            let mut fields = Vec::new();
            loop {
                self.skip();
                if self.peek() == Some(b')') {
                    self.i += 1;
                    break;
                }
                let Some(key) = self.ident() else {
                    return self.err("expected a field name");
                };
                self.expect(b':')?;
                fields.push((key, self.value()?));
                self.skip();
                if self.peek() == Some(b',') {
                    self.i += 1;
                }
            }
            Body::Fields(fields)
        } else {
            Body::Items(self.items(b')')?)
        };
        Ok(Node {
            span: start..self.i,
            kind,
            body,
        })
    }

    fn items(&mut self, close: u8) -> Result<Vec<Node>, String> {
        let mut items = Vec::new();
        loop {
            self.skip();
            if self.peek() == Some(close) {
                self.i += 1;
                return Ok(items);
            }
            items.push(self.value()?);
            self.skip();
            if self.peek() == Some(b',') {
                self.i += 1;
            }
        }
    }
}

fn parse(text: &str) -> Result<Node, String> {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
    };
    let root = p.value()?;
    p.skip();
    if p.i < text.len() {
        return p.err("text after the scene");
    }
    Ok(root)
}

/// The byte ranges of the values at `path` in `text` (a scene's RON), in order.
pub fn locate(text: &str, path: &ScenePath) -> Result<Vec<Range<usize>>, String> {
    let root = parse(text).map_err(|e| format!("the scene's text: {e}"))?;
    let mut here: Vec<&Node> = vec![&root];
    let mut walked = String::new();
    for step in &path.steps {
        let mut next = Vec::new();
        for node in &here {
            match (step, &node.body) {
                (Step::Field(f), Body::Fields(fields)) => match fields.iter().find(|(k, _)| k == f) {
                    Some((_, v)) => next.push(v),
                    None => {
                        let names: Vec<&str> = fields.iter().map(|(k, _)| k.as_str()).collect();
                        return Err(format!(
                            "path `{path}`: `{}` has no field `{f}`; it has: {}",
                            name_of(&walked),
                            names.join(", ")
                        ));
                    }
                },
                (Step::Index(i), Body::Items(items)) => match items.get(*i) {
                    Some(v) => next.push(v),
                    None => {
                        return Err(format!(
                            "path `{path}`: `{}` has {} element(s), no [{i}]",
                            name_of(&walked),
                            items.len()
                        ));
                    }
                },
                (Step::All, Body::Items(items)) => next.extend(items.iter()),
                (Step::Named(n), Body::Items(items)) => {
                    let quoted = format!("\"{n}\"");
                    next.extend(items.iter().filter(|item| {
                        item.kind.as_deref() == Some(n.as_str())
                            || matches!(&item.body, Body::Fields(fs) if fs.iter().any(|(k, v)| {
                                k == "name" && text[v.span.clone()] == quoted
                            }))
                    }));
                }
                (step, _) => {
                    let what = match step {
                        Step::Field(f) => format!("field `{f}`"),
                        _ => "elements".to_string(),
                    };
                    return Err(format!(
                        "path `{path}`: `{}` (`{}`) has no {what}",
                        name_of(&walked),
                        elide(&text[node.span.clone()])
                    ));
                }
            }
        }
        if next.is_empty() {
            return Err(format!("path `{path}`: nothing in `{}` matches", name_of(&walked)));
        }
        walked += &match step {
            Step::Field(f) if walked.is_empty() => f.clone(),
            Step::Field(f) => format!(".{f}"),
            Step::Index(i) => format!("[{i}]"),
            Step::All => "[*]".into(),
            Step::Named(n) => format!("[{n}]"),
        };
        here = next;
    }
    Ok(here.into_iter().map(|n| n.span.clone()).collect())
}

fn name_of(walked: &str) -> &str {
    if walked.is_empty() { "the scene" } else { walked }
}

fn elide(s: &str) -> String {
    let one: String = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if one.chars().count() > 40 {
        one.chars().take(37).collect::<String>() + "..."
    } else {
        one
    }
}

/// How a number at a path changes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Change {
    /// Becomes this value.
    To(f64),
    /// Is multiplied by this.
    Times(f64),
}

/// A number written back as RON: an integer where the scene had one and the value is whole,
/// else the shortest text that reads back to the same `f64`.
fn number_text(original: &str, value: f64) -> String {
    let integral = !original.contains(['.', 'e', 'E']) && original.parse::<i64>().is_ok();
    if integral && value.fract() == 0.0 && value.abs() < 9.0e15 {
        format!("{}", value as i64)
    } else {
        format!("{value:?}")
    }
}

/// `text` with each path's numbers changed. Every path must lead to numbers only.
pub fn set(text: &str, changes: &[(ScenePath, Change)]) -> Result<String, String> {
    let mut edits: Vec<(Range<usize>, String)> = Vec::new();
    for (path, change) in changes {
        for span in locate(text, path)? {
            let old = &text[span.clone()];
            let Ok(x) = old.parse::<f64>() else {
                return Err(format!("path `{path}` leads to `{}`, not a number", elide(old)));
            };
            let new = match change {
                Change::To(v) => *v,
                Change::Times(k) => x * k,
            };
            edits.push((span, number_text(old, new)));
        }
    }
    edits.sort_by_key(|(r, _)| r.start);
    if let Some(w) = edits.windows(2).find(|w| w[0].0.start == w[1].0.start) {
        return Err(format!("two paths change the same value, `{}`", &text[w[0].0.clone()]));
    }
    let mut out = text.to_string();
    for (span, new) in edits.into_iter().rev() {
        out.replace_range(span, &new);
    }
    Ok(out)
}

/// The numbers at `path`.
pub fn numbers(text: &str, path: &ScenePath) -> Result<Vec<f64>, String> {
    locate(text, path)?
        .into_iter()
        .map(|r| {
            text[r.clone()]
                .parse::<f64>()
                .map_err(|_| format!("path `{path}` leads to `{}`, not a number", elide(&text[r])))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r##"Scene(
    name: "s", // a comment with ( and "
    robot: Inline(
        body: Body(mass: 80.0, size: (0.78, 0.45, 0.3)),
        sensors: [Pose(rate_hz: 1000.0, noise_std: 0.0), Encoders(rate_hz: 1000.0)],
    ),
    backend: Model(inject: [], arm_disturbance: r#None, note: r#"a ) raw"#),
    controllers: [
        Platform(name: "new", law_v: New(k1: 1.0, k2: 0.89)),
        Platform(name: "traditional", law_v: ConstantRate(k: 1.0)),
    ],
    env: {"A": "b"},
    run: Run(seed: 7, dt: 1e-3),
)"##;

    fn p(s: &str) -> ScenePath {
        ScenePath::parse(s).unwrap()
    }

    fn at(path: &str) -> Vec<&'static str> {
        locate(SCENE, &p(path))
            .unwrap()
            .into_iter()
            .map(|r| &SCENE[r])
            .collect()
    }

    #[test]
    fn paths_find_fields_elements_names_and_kinds() {
        assert_eq!(at("robot.body.mass"), ["80.0"]);
        assert_eq!(at("robot.body.size[1]"), ["0.45"]);
        assert_eq!(at("robot.sensors[Pose].noise_std"), ["0.0"]);
        assert_eq!(at("robot.sensors[*].rate_hz"), ["1000.0", "1000.0"]);
        assert_eq!(at("controllers[new].law_v.k2"), ["0.89"]);
        assert_eq!(at("controllers[1].law_v.k"), ["1.0"]);
        assert_eq!(at("controllers[*].name"), ["\"new\"", "\"traditional\""]);
        assert_eq!(at("backend.arm_disturbance"), ["r#None"]);
        assert_eq!(at("run.dt"), ["1e-3"]);
    }

    #[test]
    fn a_wrong_path_says_what_is_there() {
        let e = locate(SCENE, &p("robot.body.mas")).unwrap_err();
        assert_eq!(
            e,
            "path `robot.body.mas`: `robot.body` has no field `mas`; it has: mass, size"
        );
        let e = locate(SCENE, &p("controllers[5].name")).unwrap_err();
        assert_eq!(e, "path `controllers[5].name`: `controllers` has 2 element(s), no [5]");
        let e = locate(SCENE, &p("controllers[smc].name")).unwrap_err();
        assert_eq!(e, "path `controllers[smc].name`: nothing in `controllers` matches");
        let e = locate(SCENE, &p("run.seed.x")).unwrap_err();
        assert_eq!(e, "path `run.seed.x`: `run.seed` (`7`) has no field `x`");
        for bad in ["", "a..b", "a[", "a[1", "a[-1]", "a[1]b", "a-b"] {
            assert!(ScenePath::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn set_changes_only_the_numbers_at_the_paths() {
        let out = set(
            SCENE,
            &[
                (p("robot.body.mass"), Change::Times(1.5)),
                (p("controllers[new].law_v.k1"), Change::To(2.5)),
                (p("run.seed"), Change::To(9.0)),
                (p("run.dt"), Change::To(0.002)),
            ],
        )
        .unwrap();
        assert_eq!(
            out,
            SCENE
                .replace("mass: 80.0", "mass: 120.0")
                .replace("k1: 1.0", "k1: 2.5")
                .replace("seed: 7", "seed: 9")
                .replace("dt: 1e-3", "dt: 0.002")
        );
        assert_eq!(numbers(&out, &p("robot.body.size[*]")).unwrap(), [0.78, 0.45, 0.3]);
        let e = set(SCENE, &[(p("controllers[0].name"), Change::To(1.0))]).unwrap_err();
        assert_eq!(e, "path `controllers[0].name` leads to `\"new\"`, not a number");
        let e = set(
            SCENE,
            &[(p("run.seed"), Change::To(1.0)), (p("run.seed"), Change::To(2.0))],
        )
        .unwrap_err();
        assert!(e.starts_with("two paths change the same value"), "{e}");
    }

    proptest::proptest! {
        /// Whatever number is written, it reads back as itself.
        #[test]
        fn a_number_set_reads_back(x in proptest::num::f64::NORMAL | proptest::num::f64::ZERO) {
            let out = set(SCENE, &[(p("robot.body.mass"), Change::To(x))]).unwrap();
            proptest::prop_assert_eq!(numbers(&out, &p("robot.body.mass")).unwrap(), vec![x]);
        }
    }
}
