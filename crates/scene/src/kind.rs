//! Plugin kinds in a scene: the entries of `controllers`, `backend` and `sensors` are written
//! `Kind(params...)`, where `Kind` is a name registered with its own serde parameter type.
//!
//! The scene crate does not know which kinds exist. A [`Kinds`] table (filled by the facade's
//! registry, the same way for ferroclimb's own plugins and a user's) is in force while a scene
//! is parsed; an entry's parameters are then parsed by the kind's type on the same RON parser,
//! so its errors carry `file:line:col` and its unknown keys are refused like any other. A
//! parsed [`Entry`] keeps its [`Kind`], so whoever holds the scene can build its plugins
//! without asking the registry again.

use std::{any::Any, cell::RefCell, collections::BTreeMap, fmt, marker::PhantomData, sync::Arc};

use serde::{
    Deserialize, Deserializer, Serialize, Serializer,
    de::{self, DeserializeOwned, DeserializeSeed, EnumAccess, VariantAccess, Visitor},
};

use crate::{
    error::SceneError,
    load::Resolver,
    schema::{ClockName, Scene},
};

/// The parameters of one kind, type-erased: any serde type that is `Clone + Debug`.
pub trait Spec: erased_serde::Serialize + fmt::Debug + Send + Sync + 'static {
    /// For the kind's own code, which knows the concrete type.
    fn as_any(&self) -> &dyn Any;
    /// Mutable, for the loader's in-place resolution (e.g. weight file paths).
    fn as_any_mut(&mut self) -> &mut dyn Any;
    /// A copy.
    fn clone_spec(&self) -> Box<dyn Spec>;
}

impl<T: Serialize + Clone + fmt::Debug + Send + Sync + 'static> Spec for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
    fn clone_spec(&self) -> Box<dyn Spec> {
        Box::new(self.clone())
    }
}

erased_serde::serialize_trait_object!(Spec);

/// Where in a scene a kind is named.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Slot {
    /// An entry of `controllers`.
    Controller,
    /// The `backend`.
    Backend,
    /// An entry of `sensors`.
    Sensor,
}

impl Slot {
    /// The word used in messages.
    pub fn noun(self) -> &'static str {
        match self {
            Self::Controller => "controller",
            Self::Backend => "backend",
            Self::Sensor => "sensor",
        }
    }
}

/// A cross-value problem a kind finds in a scene: the keys it concerns (located in the scene
/// file, e.g. `["controllers", "kx"]`, or in a file the kind included) and what was expected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Key path, outermost first; empty for the whole scene.
    pub keys: Vec<String>,
    /// What was found and what was expected.
    pub message: String,
    /// The included file the keys are in ([`Resolver::include`]); `None`: the scene file.
    pub source: Option<Source>,
}

impl Problem {
    /// A problem at `keys` of the scene file.
    pub fn at(keys: &[&str], message: impl Into<String>) -> Self {
        Self {
            keys: keys.iter().map(|k| (*k).to_string()).collect(),
            message: message.into(),
            source: None,
        }
    }

    /// A problem at `keys` of the included file `source`.
    pub fn in_file(source: &Source, keys: &[&str], message: impl Into<String>) -> Self {
        Self {
            source: Some(source.clone()),
            ..Self::at(keys, message)
        }
    }
}

/// A file a kind included while its scene was loaded, kept so that later problems point into
/// it.
#[derive(Clone, PartialEq, Eq)]
pub struct Source {
    /// The file.
    pub path: std::path::PathBuf,
    /// Its text after parameter substitution.
    pub text: Arc<str>,
}

impl fmt::Debug for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Source({})", self.path.display())
    }
}

type ParseFn = fn(&mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn Spec>, erased_serde::Error>;
type NameFn = fn(&dyn Spec) -> Option<&str>;
type CheckFn = fn(&dyn Spec, &Scene) -> Result<(), Problem>;
type ResolveFn = fn(&mut dyn Spec, &mut Resolver<'_>) -> Result<(), SceneError>;

/// One registered kind: its name and slot, how to parse, name and check its parameters, and
/// an opaque payload for the registry that made it (the plugin builder).
pub struct Kind {
    /// Where it may be named.
    pub slot: Slot,
    /// The name written in a scene.
    pub name: &'static str,
    /// How a backend of this kind keeps time when the deployment does not say.
    pub clock: ClockName,
    /// A backend of this kind simulates the world's geometry (obstacles, contacts).
    pub geometry: bool,
    /// A controller of this kind runs once per scale of `run.nominal_mass_sweep`.
    pub mass_sweep: bool,
    parse: ParseFn,
    label: NameFn,
    check: CheckFn,
    resolve: ResolveFn,
    /// What the registry keeps with the kind (the facade: how to add its plugins).
    pub payload: Arc<dyn Any + Send + Sync>,
}

impl fmt::Debug for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} `{}`", self.slot.noun(), self.name)
    }
}

fn parse_as<T: DeserializeOwned + Spec>(
    d: &mut dyn erased_serde::Deserializer<'_>,
) -> Result<Box<dyn Spec>, erased_serde::Error> {
    erased_serde::deserialize::<T>(d).map(|t| Box::new(t) as Box<dyn Spec>)
}

impl Kind {
    /// A kind whose parameters are `T`, with no name, no checks and the lockstep clock.
    pub fn new<T: DeserializeOwned + Spec>(
        slot: Slot,
        name: &'static str,
        payload: Arc<dyn Any + Send + Sync>,
    ) -> Self {
        Self {
            slot,
            name,
            clock: ClockName::Lockstep,
            geometry: false,
            mass_sweep: false,
            parse: parse_as::<T>,
            label: |_| None,
            check: |_, _| Ok(()),
            resolve: |_, _| Ok(()),
            payload,
        }
    }

    /// The entry's name (a controller's run name), read by `label`.
    pub fn with_label(mut self, label: NameFn) -> Self {
        self.label = label;
        self
    }

    /// Cross-value checks run when a scene is loaded.
    pub fn with_check(mut self, check: CheckFn) -> Self {
        self.check = check;
        self
    }

    /// The clock a backend of this kind keeps by default.
    pub fn with_clock(mut self, clock: ClockName) -> Self {
        self.clock = clock;
        self
    }

    /// Whether a backend of this kind simulates the world's geometry.
    pub fn with_geometry(mut self, geometry: bool) -> Self {
        self.geometry = geometry;
        self
    }

    /// Whether a controller of this kind runs once per scale of `run.nominal_mass_sweep`.
    pub fn with_mass_sweep(mut self, sweeps: bool) -> Self {
        self.mass_sweep = sweeps;
        self
    }

    /// What the kind reads from files while the scene is loaded (includes, weight files),
    /// before the checks.
    pub fn with_resolve(mut self, resolve: ResolveFn) -> Self {
        self.resolve = resolve;
        self
    }
}

/// The kinds a scene may name, by slot and name.
#[derive(Clone, Debug, Default)]
pub struct Kinds {
    kinds: BTreeMap<(Slot, &'static str), Arc<Kind>>,
}

impl Kinds {
    /// Adds (or replaces) a kind.
    pub fn add(&mut self, kind: Kind) {
        self.kinds.insert((kind.slot, kind.name), Arc::new(kind));
    }

    /// The kind named `name` in `slot`.
    pub fn get(&self, slot: Slot, name: &str) -> Option<&Arc<Kind>> {
        self.kinds
            .range((slot, "")..)
            .take_while(|((s, _), _)| *s == slot)
            .find(|((_, n), _)| *n == name)
            .map(|(_, k)| k)
    }

    /// The names registered in `slot`, sorted.
    pub fn names(&self, slot: Slot) -> Vec<&'static str> {
        self.kinds.keys().filter(|(s, _)| *s == slot).map(|(_, n)| *n).collect()
    }

    /// Runs `f` with these kinds in force for every [`Entry`] parsed on this thread.
    pub fn scope<R>(&self, f: impl FnOnce() -> R) -> R {
        struct Restore(Option<Kinds>);
        impl Drop for Restore {
            fn drop(&mut self) {
                ACTIVE.with(|a| *a.borrow_mut() = self.0.take());
            }
        }
        let previous = ACTIVE.with(|a| a.borrow_mut().replace(self.clone()));
        let _restore = Restore(previous);
        f()
    }
}

thread_local! {
    static ACTIVE: RefCell<Option<Kinds>> = const { RefCell::new(None) };
}

/// Which slot an [`Entry`] type fills.
pub trait SlotOf: 'static {
    /// The slot.
    const SLOT: Slot;
}

/// Marker: an entry of `controllers`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControllerSlot;
/// Marker: the `backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackendSlot;
/// Marker: an entry of `sensors`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SensorSlot;

impl SlotOf for ControllerSlot {
    const SLOT: Slot = Slot::Controller;
}
impl SlotOf for BackendSlot {
    const SLOT: Slot = Slot::Backend;
}
impl SlotOf for SensorSlot {
    const SLOT: Slot = Slot::Sensor;
}

/// A scene entry: a registered kind and its parameters, written `Kind(params...)`.
pub struct Entry<S> {
    kind: Arc<Kind>,
    spec: Box<dyn Spec>,
    slot: PhantomData<S>,
}

impl<S: SlotOf> Entry<S> {
    /// An entry of `kind` with `spec` (which must be the kind's parameter type).
    pub fn new(kind: Arc<Kind>, spec: Box<dyn Spec>) -> Self {
        Self {
            kind,
            spec,
            slot: PhantomData,
        }
    }

    /// The kind's name as written in the scene.
    pub fn kind_name(&self) -> &'static str {
        self.kind.name
    }

    /// The registered kind.
    pub fn kind(&self) -> &Arc<Kind> {
        &self.kind
    }

    /// The parameters, type-erased.
    pub fn spec(&self) -> &dyn Spec {
        &*self.spec
    }

    /// The parameters as `T`, when the entry is of a kind with that type.
    pub fn get<T: 'static>(&self) -> Option<&T> {
        self.spec.as_any().downcast_ref()
    }

    /// The parameters as `T`, mutable.
    pub fn get_mut<T: 'static>(&mut self) -> Option<&mut T> {
        self.spec.as_any_mut().downcast_mut()
    }

    /// The entry's own name (a controller's), if its kind has one.
    pub fn label(&self) -> Option<&str> {
        (self.kind.label)(&*self.spec)
    }

    /// The kind's cross-value checks against `scene`.
    pub fn check(&self, scene: &Scene) -> Result<(), Problem> {
        (self.kind.check)(&*self.spec, scene)
    }

    /// The kind's reading of files, relative to the scene.
    pub fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        (self.kind.resolve)(&mut *self.spec, resolver)
    }

    /// The parameters as RON, for comparison and messages.
    pub fn to_ron(&self) -> String {
        crate::text::ron_options()
            .to_string(self)
            .unwrap_or_else(|e| format!("<unprintable: {e}>"))
    }
}

impl Entry<ControllerSlot> {
    /// The controller's name (its runs and CSV files are named after it); a kind without one
    /// is named by its kind.
    pub fn name(&self) -> &str {
        self.label().unwrap_or(self.kind.name)
    }
}

impl<S: SlotOf> Clone for Entry<S> {
    fn clone(&self) -> Self {
        Self::new(self.kind.clone(), self.spec.clone_spec())
    }
}

impl<S: SlotOf> fmt::Debug for Entry<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}({:?})", self.kind.name, self.spec)
    }
}

impl<S: SlotOf> PartialEq for Entry<S> {
    /// Same kind and the same parameters as written.
    fn eq(&self, other: &Self) -> bool {
        self.kind.name == other.kind.name && self.to_ron() == other.to_ron()
    }
}

impl<S: SlotOf> Serialize for Entry<S> {
    fn serialize<Z: Serializer>(&self, serializer: Z) -> Result<Z::Ok, Z::Error> {
        serializer.serialize_newtype_variant(S::SLOT.noun(), 0, self.kind.name, &*self.spec)
    }
}

impl<'de, S: SlotOf> Deserialize<'de> for Entry<S> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_enum(S::SLOT.noun(), &[], EntryVisitor::<S>(PhantomData))
    }
}

/// How the message for an unknown kind starts.
const UNKNOWN: &str = "unknown ";

/// Whether `message` is this module's refusal of an unknown kind (it names the kind itself,
/// so no key is put before it).
pub(crate) fn is_unknown_kind(message: &str) -> bool {
    message.starts_with(UNKNOWN) && message.contains(" kind `") && message.contains("; registered: ")
}

struct EntryVisitor<S>(PhantomData<S>);

impl<'de, S: SlotOf> Visitor<'de> for EntryVisitor<S> {
    type Value = Entry<S>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a {} written `Kind(...)`", S::SLOT.noun())
    }

    fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<Self::Value, A::Error> {
        let (Ident(name), variant) = data.variant()?;
        let kind = ACTIVE.with(|a| {
            let active = a.borrow();
            let Some(kinds) = active.as_ref() else {
                return Err(format!(
                    "{} `{name}` read without a registry; load scenes through a registry",
                    S::SLOT.noun()
                ));
            };
            kinds.get(S::SLOT, &name).cloned().ok_or_else(|| {
                let names = kinds.names(S::SLOT);
                let listed = if names.is_empty() {
                    "none".to_string()
                } else {
                    names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
                };
                format!("{UNKNOWN}{} kind `{name}`; registered: {listed}", S::SLOT.noun())
            })
        });
        let kind = kind.map_err(de::Error::custom)?;
        let spec = variant.newtype_variant_seed(Parse(&kind))?;
        Ok(Entry::new(kind, spec))
    }
}

/// A variant name, read as an identifier (not a string literal).
struct Ident(String);

impl<'de> Deserialize<'de> for Ident {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Ident;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a kind's name")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Ident, E> {
                Ok(Ident(v.to_string()))
            }
        }
        deserializer.deserialize_identifier(V)
    }
}

struct Parse<'k>(&'k Kind);

impl<'de> DeserializeSeed<'de> for Parse<'_> {
    type Value = Box<dyn Spec>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        let mut erased = <dyn erased_serde::Deserializer>::erase(deserializer);
        (self.0.parse)(&mut erased).map_err(|e| de::Error::custom(name_outer(&e.to_string(), self.0.name)))
    }
}

/// The parser's own message for a field of the kind's top-level parameters names no struct
/// (the kind's type was parsed behind the type erasure); name the kind, as for any struct:
/// "Unexpected field named `x` in `Kind`, expected one of ...".
fn name_outer(message: &str, kind: &str) -> String {
    const FIELD: [&str; 3] = [
        "Unexpected field named `",
        "Unexpected missing field named `",
        "Unexpected duplicate field named `",
    ];
    for lead in FIELD {
        let Some(rest) = message.strip_prefix(lead) else {
            continue;
        };
        let Some(end) = rest.find('`') else { break };
        let (field, tail) = rest.split_at(end + 1);
        if tail.starts_with(" in `") {
            break;
        }
        return format!("{lead}{field} in `{kind}`{tail}");
    }
    message.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Gains {
        name: String,
        #[serde(default)]
        kx: f64,
    }

    fn kinds() -> Kinds {
        let mut k = Kinds::default();
        k.add(
            Kind::new::<Gains>(Slot::Controller, "Kanayama", Arc::new(()))
                .with_label(|s| s.as_any().downcast_ref::<Gains>().map(|g| g.name.as_str())),
        );
        k.add(Kind::new::<Gains>(Slot::Controller, "Other", Arc::new(())));
        k
    }

    fn parse(text: &str) -> Result<Vec<Entry<ControllerSlot>>, ron::error::SpannedError> {
        kinds().scope(|| crate::text::ron_options().from_str(text))
    }

    #[test]
    fn an_entry_is_parsed_by_its_kinds_type_and_printed_back() {
        let e = parse("[Kanayama(name: \"k\", kx: 2.5)]").expect("parses");
        assert_eq!(e[0].kind_name(), "Kanayama");
        assert_eq!(e[0].label(), Some("k"));
        assert_eq!(e[0].get::<Gains>().map(|g| g.kx), Some(2.5));
        assert_eq!(e[0].to_ron(), "Kanayama(name:\"k\",kx:2.5)");
        assert_eq!(parse(&format!("[{}]", e[0].to_ron())).expect("round trip"), e);
    }

    #[test]
    fn an_unknown_kind_lists_the_registered_ones_at_its_position() {
        let e = parse("[\n  Kanayma(name: \"k\")]").expect_err("unknown");
        assert_eq!((e.span.start.line, e.span.start.col), (2, 3));
        assert_eq!(
            e.code.to_string(),
            "unknown controller kind `Kanayma`; registered: `Kanayama`, `Other`"
        );
    }

    #[test]
    fn a_parameter_error_points_into_the_entry() {
        let e = parse("[Kanayama(name: \"k\",\n   kz: 1.0)]").expect_err("unknown key");
        assert_eq!(e.span.start.line, 2);
        assert!(e.code.to_string().contains("`kz`"), "{}", e.code);
        let e = parse("[Kanayama(name: \"k\", kx: \"fast\")]").expect_err("bad type");
        assert!(e.code.to_string().contains("float"), "{}", e.code);
    }

    #[test]
    fn without_a_registry_an_entry_is_refused_with_a_reason() {
        let e = crate::text::ron_options()
            .from_str::<Vec<Entry<ControllerSlot>>>("[Kanayama(name: \"k\")]")
            .expect_err("no registry");
        assert!(e.code.to_string().contains("without a registry"), "{}", e.code);
    }
}
