//! Reading a scene: parse, resolve includes with parameters, validate.

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use serde::de::DeserializeOwned;

use crate::{
    error::SceneError,
    kind::{Kinds, Source},
    locate::Locator,
    schema::{ParamValue, Part, Robot, Scene, SceneFile},
    text::{describe, ron_options},
    validate,
};

/// A scene read from a file, with every include resolved and every check passed.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedScene {
    /// The file it was read from.
    pub path: PathBuf,
    /// The scene; every `Part` is `Inline`.
    pub scene: Scene,
}

/// Reads, resolves and validates the scene at `path`; its controllers, backend and sensors
/// may be of the `kinds` given.
pub fn load(path: impl AsRef<Path>, kinds: &Kinds) -> Result<LoadedScene, SceneError> {
    let path = path.as_ref();
    let text =
        std::fs::read_to_string(path).map_err(|e| SceneError::at(path, None, format!("cannot read the scene: {e}")))?;
    load_str(path, &text, kinds)
}

/// Parses, resolves and validates scene `text`, reporting errors against `path`; includes
/// are resolved relative to `path`'s folder.
pub fn load_str(path: &Path, text: &str, kinds: &Kinds) -> Result<LoadedScene, SceneError> {
    kinds.scope(|| load_in_scope(path, text))
}

fn load_in_scope(path: &Path, text: &str) -> Result<LoadedScene, SceneError> {
    check_format(path, text)?;
    let file: SceneFile = parse(path, text, &Substitutions::default())?;
    let parent = IncludeSite {
        path: path.to_path_buf(),
        locator: Locator::new(text),
        text: text.into(),
    };
    let mut seen = BTreeMap::new();
    // The robot may itself be included; its parts are then relative to the robot's file.
    let mut robot_include_at: Option<String> = None;
    let (mut robot, robot_site) = match file.robot {
        Part::Inline(robot) => (robot, None),
        Part::Include { file, params } => {
            robot_include_at = parent
                .locator
                .string(&file, 0)
                .map(|(l, c)| format!("{}:{l}:{c}", path.display()));
            let (robot, site) = parent.include::<Robot>(&file, &params, &mut seen)?;
            (robot, Some(site))
        }
    };
    let site = robot_site.as_ref().unwrap_or(&parent);
    let mut seen_in_robot = BTreeMap::new();
    let seen_parts = if robot_site.is_some() {
        &mut seen_in_robot
    } else {
        &mut seen
    };
    // Errors in the robot's own includes also say where the robot was included from.
    let robot_note = |e: SceneError| match (&robot_site, &robot_include_at) {
        (Some(_), Some(at)) => e.with_note(format!("included from {at}")),
        _ => e,
    };
    for part in &mut robot.wheel_pairs {
        site.resolve(part, seen_parts).map_err(robot_note)?;
    }
    for part in &mut robot.lift_legs {
        site.resolve(part, seen_parts).map_err(robot_note)?;
    }
    if let Some(start) = file.start {
        robot.initial_pose = start;
    }
    let mut scene = Scene {
        format: file.format,
        name: file.name,
        robot,
        start: None,
        world: file.world,
        backend: file.backend,
        controllers: file.controllers,
        sensors: file.sensors,
        run: file.run,
        deployment: file.deployment,
    };
    // Each kind reads what it names in files (a drive set, weights), relative to the scene.
    let mut resolver = Resolver {
        site: &parent,
        seen: &mut seen,
    };
    scene.backend.resolve(&mut resolver)?;
    for c in &mut scene.controllers {
        c.resolve(&mut resolver)?;
    }
    for s in &mut scene.sensors {
        s.resolve(&mut resolver)?;
    }
    let robot_at = robot_site.as_ref().map(|r| (r.path.as_path(), &r.locator));
    validate::scene(&scene, (path, &parent.locator), robot_at)?;
    Ok(LoadedScene {
        path: path.to_path_buf(),
        scene,
    })
}

/// A scene written for another format is refused at its `format` key, before its other keys
/// (which that format may spell differently) are read. Text that does not parse this far is
/// left to the full parse, which says what is wrong with it.
fn check_format(path: &Path, text: &str) -> Result<(), SceneError> {
    #[derive(serde::Deserialize)]
    #[serde(rename = "Scene")]
    struct FormatOnly {
        #[serde(default)]
        format: Option<u32>,
    }
    let Ok(FormatOnly { format: Some(format) }) = ron_options().from_str::<FormatOnly>(text) else {
        return Ok(());
    };
    if format == crate::schema::FORMAT {
        return Ok(());
    }
    Err(SceneError::at(
        path,
        Locator::new(text).key(&["format"]),
        format!(
            "scene format {format}; this ferroclimb reads format {} (`ferroclimb scene expand` prints a scene in it)",
            crate::schema::FORMAT
        ),
    ))
}

/// The scene written back as RON, with includes inlined and every default written out.
pub fn expand(scene: &Scene) -> String {
    let pretty = ron::ser::PrettyConfig::new()
        .struct_names(true)
        .indentor("    ".to_string());
    match ron_options().to_string_pretty(&scene.to_file(), pretty) {
        Ok(s) => s,
        // Serialising plain data to a String cannot fail; say so rather than panic.
        Err(e) => format!("// the scene could not be printed: {e}"),
    }
}

fn parse<T: DeserializeOwned>(path: &Path, text: &str, subs: &Substitutions) -> Result<T, SceneError> {
    ron_options().from_str(text).map_err(|e| {
        let (line, col) = (e.span.start.line, e.span.start.col);
        let message = describe(&e.code, text, line, col);
        let (position, note) = subs.original_position(line, col);
        let err = SceneError::at(path, Some(position), message);
        match note {
            Some(n) => err.with_note(n),
            None => err,
        }
    })
}

/// The including file: where include errors are reported.
struct IncludeSite {
    path: PathBuf,
    locator: Locator,
    text: std::sync::Arc<str>,
}

/// What a kind may read while its scene is loaded: parts and files named relative to the
/// scene, with errors at the place the scene names them.
pub struct Resolver<'a> {
    site: &'a IncludeSite,
    seen: &'a mut BTreeMap<String, usize>,
}

impl Resolver<'_> {
    /// Replaces an `Include(file, params)` part by the part it names; returns the included file
    /// (for [`Problem::in_file`](crate::kind::Problem::in_file)), or `None` for a part written
    /// in place.
    pub fn include<T: DeserializeOwned>(&mut self, part: &mut Part<T>) -> Result<Option<Source>, SceneError> {
        let Part::Include { file, params } = &*part else {
            return Ok(None);
        };
        let (value, site) = self.site.include(file, params, self.seen)?;
        *part = Part::Inline(value);
        Ok(Some(Source {
            path: site.path,
            text: site.text,
        }))
    }

    /// The file `name` written in the scene, relative to it, as an absolute path; an error at
    /// the place the scene names it if it cannot be read (`what` names the file's role).
    pub fn file(&self, name: &str, what: &str) -> Result<PathBuf, SceneError> {
        let target = self.site.path.parent().unwrap_or(Path::new(".")).join(name);
        std::fs::canonicalize(&target).map_err(|e| {
            SceneError::at(
                &self.site.path,
                self.site.locator.string(name, 0),
                format!("cannot read {what} `{}`: {e}", target.display()),
            )
        })
    }

    /// Where the scene writes the string `s`, as `file:line:col` (for notes).
    pub fn place(&self, s: &str) -> String {
        match self.site.locator.string(s, 0) {
            Some((l, c)) => format!("{}:{l}:{c}", self.site.path.display()),
            None => self.site.path.display().to_string(),
        }
    }
}

impl IncludeSite {
    /// Replaces an `Include` by the part it names. `seen` counts includes of each file so an
    /// error points at the right one.
    fn resolve<T: DeserializeOwned>(
        &self,
        part: &mut Part<T>,
        seen: &mut BTreeMap<String, usize>,
    ) -> Result<(), SceneError> {
        let Part::Include { file, params } = &*part else {
            return Ok(());
        };
        let (value, _) = self.include(file, params, seen)?;
        *part = Part::Inline(value);
        Ok(())
    }

    /// Reads, substitutes and parses an `Include`; returns the value and the included file as
    /// a site for the includes inside it.
    fn include<T: DeserializeOwned>(
        &self,
        file: &str,
        params: &BTreeMap<String, ParamValue>,
        seen: &mut BTreeMap<String, usize>,
    ) -> Result<(T, IncludeSite), SceneError> {
        let nth = seen.entry(file.to_string()).or_insert(0);
        let site = self.locator.string(file, *nth);
        *nth += 1;
        let here = match site {
            Some((l, c)) => format!("{}:{l}:{c}", self.path.display()),
            None => self.path.display().to_string(),
        };
        let target = self.path.parent().unwrap_or(Path::new(".")).join(file);
        let template = std::fs::read_to_string(&target).map_err(|e| {
            SceneError::at(
                &self.path,
                site,
                format!("cannot read included file `{}`: {e}", target.display()),
            )
        })?;
        let (text, subs) = substitute(&template, params, &target, &here, (&self.path, site))?;
        let value = parse::<T>(&target, &text, &subs).map_err(|e| e.with_note(format!("included from {here}")))?;
        Ok((
            value,
            IncludeSite {
                locator: Locator::new(&text),
                path: target,
                text: text.into(),
            },
        ))
    }
}

/// Where `${name}` was replaced, so positions in the substituted text map back to the template.
#[derive(Default)]
struct Substitutions {
    /// (line, column in the substituted text, column in the template, template length,
    /// value length, parameter name).
    spans: Vec<(usize, usize, usize, usize, usize, String)>,
}

impl Substitutions {
    fn original_position(&self, line: usize, col: usize) -> ((usize, usize), Option<String>) {
        let mut shift: isize = 0;
        for (_, new_col, old_col, old_len, new_len, name) in self.spans.iter().filter(|s| s.0 == line) {
            if col >= *new_col && col < new_col + new_len {
                return ((line, *old_col), Some(format!("in the value of parameter `{name}`")));
            }
            if col >= new_col + new_len {
                shift += *new_len as isize - *old_len as isize;
            }
        }
        ((line, (col as isize - shift).max(1) as usize), None)
    }
}

fn param_text(v: &ParamValue) -> String {
    match v {
        ParamValue::Bool(b) => b.to_string(),
        ParamValue::Int(i) => i.to_string(),
        ParamValue::Number(x) => format!("{x:?}"),
        ParamValue::Text(s) => s.clone(),
    }
}

/// Replaces every `${name}` in `template` by its parameter. Every parameter used must be
/// given, and every parameter given must be used.
fn substitute(
    template: &str,
    params: &BTreeMap<String, ParamValue>,
    file: &Path,
    site: &str,
    (parent, site_position): (&Path, Option<(usize, usize)>),
) -> Result<(String, Substitutions), SceneError> {
    let mut out = String::with_capacity(template.len());
    let mut subs = Substitutions::default();
    let mut used = BTreeMap::new();
    for (i, line) in template.split_inclusive('\n').enumerate() {
        let mut rest = line;
        let (mut old_col, mut new_col) = (1usize, 1usize);
        while let Some(start) = rest.find("${") {
            let before = &rest[..start];
            out.push_str(before);
            old_col += before.chars().count();
            new_col += before.chars().count();
            let Some(len) = rest[start..].find('}') else {
                return Err(SceneError::at(
                    file,
                    Some((i + 1, old_col)),
                    "unclosed `${`, expected `${name}`",
                ));
            };
            let name = &rest[start + 2..start + len];
            let Some(value) = params.get(name) else {
                let given: Vec<&str> = params.keys().map(String::as_str).collect();
                return Err(SceneError::at(
                    file,
                    Some((i + 1, old_col)),
                    format!("parameter `{name}` is not given; the include passes: {}", list(&given)),
                )
                .with_note(format!("included from {site}")));
            };
            used.insert(name.to_string(), ());
            let text = param_text(value);
            let (old_len, new_len) = (len + 1, text.chars().count());
            subs.spans
                .push((i + 1, new_col, old_col, old_len, new_len, name.to_string()));
            out.push_str(&text);
            old_col += old_len;
            new_col += new_len;
            rest = &rest[start + len + 1..];
        }
        out.push_str(rest);
    }
    if let Some(unused) = params.keys().find(|k| !used.contains_key(*k)) {
        let wanted: Vec<&str> = used.keys().map(String::as_str).collect();
        return Err(SceneError::at(
            parent,
            site_position,
            format!(
                "parameter `{unused}` is given but `{}` does not use it; it uses: {}",
                file.display(),
                list(&wanted)
            ),
        ));
    }
    Ok((out, subs))
}

fn list(names: &[&str]) -> String {
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}
