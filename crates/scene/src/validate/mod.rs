//! Checks that span several values; single values check themselves while parsing.

use std::{collections::BTreeSet, path::Path};

use crate::{
    error::SceneError,
    kind::Problem,
    locate::Locator,
    schema::{
        Deployment, JointKindName, Part, PluginName, PullSpec, Scene, SchedPolicy, SensorSpec, Surface, WatchdogSpec,
    },
};

/// The most ticks one run may have (the trace is kept in memory).
pub const MAX_TICKS: u64 = 100_000_000;

/// Checks a resolved scene; errors point at the key they concern: in the scene file, or for
/// `robot.*` keys in the robot's own file when the robot was included.
pub fn scene(
    scene: &Scene,
    (path, at): (&Path, &Locator),
    robot_file: Option<(&Path, &Locator)>,
) -> Result<(), SceneError> {
    let err = |keys: &[&str], msg: String| match (keys.first(), robot_file) {
        (Some(&"robot"), Some((file, robot_at))) => SceneError::at(file, robot_at.key(&keys[1..]), msg),
        _ => SceneError::at(path, at.key(keys), msg),
    };
    // A kind's problem, in the scene (or the robot's file) or in a file the kind included.
    let problem = |p: Problem| {
        let keys: Vec<&str> = p.keys.iter().map(String::as_str).collect();
        match &p.source {
            Some(source) => SceneError::at(&source.path, Locator::new(&source.text).key(&keys), p.message),
            None => err(&keys, p.message),
        }
    };

    if scene.name.trim().is_empty() {
        return Err(err(&["name"], "name is empty; expected the scene's name".into()));
    }

    // Run: dt must divide the duration into a whole number of ticks.
    let (dt, duration) = (scene.run.dt.get(), scene.run.duration.get());
    let steps = duration / dt;
    if (steps - steps.round()).abs() > 1e-9 * steps.max(1.0) {
        return Err(err(
            &["run", "duration"],
            format!("run.duration {duration} s is {steps} steps of dt = {dt} s; expected a whole number of steps"),
        ));
    }
    if steps.round() < 1.0 || steps.round() > MAX_TICKS as f64 {
        return Err(err(
            &["run", "duration"],
            format!("run.duration / dt = {} ticks; expected 1 to {MAX_TICKS}", steps.round()),
        ));
    }

    // Wheel pairs and legs: Front, Middle and Rear once each.
    let robot = &scene.robot;
    let pairs: Vec<_> = robot.wheel_pairs.iter().filter_map(inline).map(|w| w.pair).collect();
    once_each(&pairs).map_err(|m| err(&["robot", "wheel_pairs"], format!("robot.wheel_pairs: {m}")))?;
    let legs: Vec<_> = robot.lift_legs.iter().filter_map(inline).map(|l| l.pair).collect();
    once_each(&legs).map_err(|m| err(&["robot", "lift_legs"], format!("robot.lift_legs: {m}")))?;
    let driven: Vec<_> = robot
        .wheel_pairs
        .iter()
        .filter_map(inline)
        .filter(|w| w.driven)
        .collect();
    let Some(first) = driven.first() else {
        return Err(err(
            &["robot", "wheel_pairs"],
            "robot.wheel_pairs: no pair is driven; expected at least one with driven: true".into(),
        ));
    };
    if driven
        .iter()
        .any(|w| w.track != first.track || w.radius != first.radius)
    {
        return Err(err(
            &["robot", "wheel_pairs"],
            "robot.wheel_pairs: driven pairs have different track or radius; expected one drive geometry".into(),
        ));
    }
    for w in robot.wheel_pairs.iter().filter_map(inline) {
        if let PullSpec::Table(points) = &w.magnet.pull
            && (points.len() < 2 || points.windows(2).any(|p| p[1].0 <= p[0].0))
        {
            return Err(err(
                &["robot", "wheel_pairs"],
                format!(
                    "robot.wheel_pairs: magnet pull table of pair {:?} needs 2 or more points with strictly increasing gaps",
                    w.pair
                ),
            ));
        }
    }

    // Arm: rotary, pitch, pitch, pitch, rotary, each starting within its limits.
    use JointKindName::{Pitch, Rotary};
    let kinds: Vec<_> = robot.arm.joints.iter().map(|j| j.kind).collect();
    if kinds != [Rotary, Pitch, Pitch, Pitch, Rotary] {
        return Err(err(
            &["robot", "arm", "joints"],
            format!("robot.arm.joints are {kinds:?}; expected [Rotary, Pitch, Pitch, Pitch, Rotary]"),
        ));
    }
    for (i, j) in robot.arm.joints.iter().enumerate() {
        let (lo, hi, q) = (j.limits.0.get(), j.limits.1.get(), j.initial.get());
        if !(lo < hi && lo <= q && q <= hi) {
            return Err(err(
                &["robot", "arm", "joints"],
                format!(
                    "robot.arm.joints[{i}]: limits ({lo}, {hi}) and initial {q}; expected lower < upper and initial within them"
                ),
            ));
        }
    }

    // Sensors sample on whole ticks.
    for s in &robot.sensors {
        let rate = sensor_rate(s);
        let divider = 1.0 / (rate * dt);
        if divider < 1.0 - 1e-9 || (divider - divider.round()).abs() > 1e-6 * divider {
            return Err(err(
                &["robot", "sensors"],
                format!("robot.sensors: rate {rate} Hz with dt = {dt} s; expected 1/dt divided by a whole number"),
            ));
        }
    }

    let cameras = robot
        .sensors
        .iter()
        .filter(|s| matches!(s, SensorSpec::SeamCamera { .. }))
        .count();
    if cameras > 1 {
        return Err(err(
            &["robot", "sensors"],
            format!(
                "robot.sensors: {cameras} SeamCameras; expected at most one (the weld reads one camera, and the camera topic carries one)"
            ),
        ));
    }
    for s in &robot.sensors {
        if let SensorSpec::SeamCamera {
            latency_ms,
            width,
            height,
            ..
        } = s
        {
            camera(latency_ms.get(), *width, *height, dt).map_err(|m| err(&["robot", "sensors"], m))?;
        }
    }
    seams(scene).map_err(|(keys, m)| err(&keys, m))?;

    if let Surface::Plane { normal } = &scene.world.surface
        && normal.0.get() == 0.0
        && normal.1.get() == 0.0
        && normal.2.get() == 0.0
    {
        return Err(err(
            &["world", "surface", "normal"],
            "world.surface.normal is zero; expected a direction".into(),
        ));
    }

    // Backends that simulate the geometry: obstacles need one, and stand on a plane.
    let physics = scene.backend.kind().geometry;
    if physics && let Surface::Cylinder { .. } = scene.world.surface {
        if !scene.world.obstacles.is_empty() {
            return Err(err(
                &["world", "obstacles"],
                "world.obstacles are set on a Cylinder hull; obstacles stand on Plane surfaces only (curved seams are not built)"
                    .into(),
            ));
        }
        // The controllers' adhesion margins and the slip metric take gravity as constant in the
        // surface frame, which on a hull holds only for gravity along its axis.
        let (gx, gy, gz) = &scene.world.gravity;
        if gx.get().hypot(gy.get()) > 1e-6 * gz.get().abs().max(1e-9) {
            return Err(err(
                &["world", "gravity"],
                format!(
                    "world.gravity ({}, {}, {}) is not along the Cylinder hull's axis (world z); expected (0.0, 0.0, g): a vertical tank",
                    gx.get(),
                    gy.get(),
                    gz.get()
                ),
            ));
        }
    }
    if !physics && !scene.world.obstacles.is_empty() {
        return Err(err(
            &["world", "obstacles"],
            format!(
                "world.obstacles are set but the {} backend has no geometry; expected a backend that simulates it, e.g. Rapier(...)",
                scene.backend.kind_name()
            ),
        ));
    }

    // Controllers: at least one, unique file-safe names, a pose sensor to feed them.
    if scene.controllers.is_empty() {
        return Err(err(
            &["controllers"],
            "controllers is empty; expected at least one controller".into(),
        ));
    }
    let mut names = BTreeSet::new();
    for c in &scene.controllers {
        let name = c.name();
        let safe = !name.is_empty()
            && name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
        if !safe {
            return Err(err(
                &["controllers", "name"],
                format!("controller name `{name}`; expected letters, digits, `_` or `-` (it names the CSV file)"),
            ));
        }
        if !names.insert(name) {
            return Err(err(
                &["controllers"],
                format!("controller name `{name}` is used twice; expected unique names"),
            ));
        }
        c.check(scene).map_err(problem)?;
    }
    for sensor in &scene.sensors {
        sensor.check(scene).map_err(problem)?;
    }
    scene.backend.check(scene).map_err(problem)?;
    let sweeps = scene.controllers.iter().any(|c| c.kind().mass_sweep);
    if !scene.run.nominal_mass_sweep.is_empty() && !sweeps {
        return Err(err(
            &["run", "nominal_mass_sweep"],
            "run.nominal_mass_sweep is set but the scene has no arm controller to sweep".into(),
        ));
    }
    deployment(&scene.deployment, scene.run.dt.get()).map_err(|(keys, m)| err(&keys, format!("deployment.{m}")))?;
    restarts(scene).map_err(|(keys, m)| err(&keys, format!("deployment.{m}")))?;
    Ok(())
}

/// A CNN shape with every size at least 1 and the first kernel no wider than the input.
pub fn cnn_shape(s: &crate::schema::CnnShapeSpec) -> Result<(), String> {
    if s.delays == 0 || s.conv1_kernels == 0 || s.conv2_kernels == 0 || s.conv1_width == 0 || s.conv1_width > s.delays {
        return Err(format!(
            "CNN shape {s:?}; expected every size >= 1 and conv1_width <= delays"
        ));
    }
    Ok(())
}

/// Restarts are for the wall clock (a lockstep run cannot take a new process mid-run and stay
/// reproducible) and for the controller only (a new logger would start a new file, a new
/// backend the run's clock).
fn restarts(scene: &crate::Scene) -> Result<(), (Vec<&'static str>, String)> {
    use crate::schema::{ClockName, PluginName, Restart};
    let at = vec!["deployment", "processes"];
    for p in &scene.deployment.processes {
        let Restart::OnFailure { max, .. } = p.restart else {
            continue;
        };
        if scene.clock() == ClockName::Lockstep {
            return Err((
                at,
                format!(
                    "processes: `{}` restarts OnFailure in a Lockstep deployment; expected Never (a lockstep run cannot take a new process mid-run), or clock: WallClock",
                    p.name
                ),
            ));
        }
        if let Some(which) = [PluginName::Logger, PluginName::Backend]
            .into_iter()
            .find(|q| p.plugins.contains(q))
        {
            let why = match which {
                PluginName::Logger => "a new logger would start a new file",
                _ => "a new backend would start the run's clock again from tick 0",
            };
            return Err((
                at,
                format!(
                    "processes: `{}` runs the {which:?} and restarts OnFailure; expected Never ({why}): only a controller process restarts",
                    p.name
                ),
            ));
        }
        if max == 0 {
            return Err((
                at,
                format!(
                    "processes: `{}` restarts OnFailure(max: 0); expected 1 or more, or Never",
                    p.name
                ),
            ));
        }
    }
    Ok(())
}

/// A deployment names each process once, runs the backend and the controller once each in
/// different processes (one process with both is `ferroclimb run`), and the logger alone.
fn deployment(d: &Deployment, dt: f64) -> Result<(), (Vec<&'static str>, String)> {
    let at = |key: &'static str| vec!["deployment", key];
    if d.watchdog.is_some() && d.watchdog_ticks.is_some() {
        return Err((
            at("watchdog_ticks"),
            "watchdog_ticks is set with watchdog; expected one of them (watchdog_ticks: N is watchdog: Ticks(N))"
                .into(),
        ));
    }
    match d.watchdog() {
        WatchdogSpec::Ticks(0) => {
            let key = if d.watchdog_ticks.is_some() {
                "watchdog_ticks"
            } else {
                "watchdog"
            };
            return Err((at(key), format!("{key} is 0; expected 1 or more ticks")));
        }
        WatchdogSpec::Millis(0) => {
            return Err((at("watchdog"), "watchdog is Millis(0); expected 1 ms or more".into()));
        }
        // The backend checks once a period and keeps two periods for the safe state to be
        // written and reported: under three there is no silence left to allow.
        WatchdogSpec::Millis(ms) if f64::from(ms) < 3.0 * dt * 1e3 => {
            return Err((
                at("watchdog"),
                format!(
                    "watchdog is Millis({ms}), under three control periods ({} ms at dt {dt} s); expected at least that",
                    3.0 * dt * 1e3
                ),
            ));
        }
        _ => {}
    }
    if d.link_timeout_ms == 0 {
        return Err((
            at("link_timeout_ms"),
            "link_timeout_ms is 0; expected 1 ms or more".into(),
        ));
    }
    if d.log.split_every_s == Some(0) {
        return Err((
            vec!["deployment", "log", "split_every_s"],
            "log.split_every_s is 0; expected 1 s or more, or unset for one file".into(),
        ));
    }
    let mut names = BTreeSet::new();
    for p in &d.processes {
        let safe = !p.name.is_empty()
            && p.name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
        if !safe {
            return Err((
                at("processes"),
                format!("processes: name `{}`; expected letters, digits, `_` or `-`", p.name),
            ));
        }
        if let Some(rt) = &p.realtime {
            let priority = match rt.policy {
                Some(SchedPolicy::Fifo { priority } | SchedPolicy::RoundRobin { priority }) => Some(priority),
                _ => None,
            };
            if let Some(priority) = priority.filter(|p| !(1..=99).contains(p)) {
                return Err((
                    at("priority"),
                    format!(
                        "processes: `{}` asks for real-time priority {priority}; expected 1 to 99",
                        p.name
                    ),
                ));
            }
            if let Some(SchedPolicy::Normal { nice }) = rt.policy
                && !(-20..=19).contains(&nice)
            {
                return Err((
                    at("nice"),
                    format!("processes: `{}` asks for nice {nice}; expected -20 to 19", p.name),
                ));
            }
        }
        if !names.insert(p.name.as_str()) {
            return Err((
                at("processes"),
                format!("processes: `{}` is named twice; expected unique names", p.name),
            ));
        }
        if p.plugins.is_empty() {
            return Err((
                at("processes"),
                format!(
                    "processes: `{}` runs no plugin; expected Backend, Controller, Logger or Zenoh",
                    p.name
                ),
            ));
        }
        if p.plugins.contains(&PluginName::Logger) && p.plugins.len() > 1 {
            return Err((
                at("processes"),
                format!(
                    "processes: `{}` runs the Logger with {:?}; expected the Logger alone in its process",
                    p.name, p.plugins
                ),
            ));
        }
        if p.plugins.contains(&PluginName::Zenoh) && p.plugins.len() > 1 {
            return Err((
                at("processes"),
                format!(
                    "processes: `{}` runs Zenoh with {:?}; expected the Zenoh link alone in its process (it must never sit in the control path)",
                    p.name, p.plugins
                ),
            ));
        }
        if p.plugins.contains(&PluginName::Backend) && p.plugins.contains(&PluginName::Controller) {
            return Err((
                at("processes"),
                format!(
                    "processes: `{}` runs Backend and Controller together; expected them in different processes (`ferroclimb run` runs both in one)",
                    p.name
                ),
            ));
        }
    }
    for (plugin, most) in [
        (PluginName::Backend, 1),
        (PluginName::Controller, 1),
        (PluginName::Logger, 1),
        (PluginName::Zenoh, 1),
    ] {
        let n = d
            .processes
            .iter()
            .flat_map(|p| &p.plugins)
            .filter(|q| **q == plugin)
            .count();
        let least = usize::from(matches!(plugin, PluginName::Backend | PluginName::Controller));
        if n < least || n > most {
            return Err((
                at("processes"),
                format!(
                    "processes run {plugin:?} {n} times; expected {}",
                    if least == 1 { "once" } else { "at most once" }
                ),
            ));
        }
    }
    zenoh(d)
}

/// The zenoh link: set exactly when a process runs it; TCP endpoints only (the transport built
/// in); beyond loopback only with authentication.
fn zenoh(d: &Deployment) -> Result<(), (Vec<&'static str>, String)> {
    let runs = d.processes.iter().any(|p| p.plugins.contains(&PluginName::Zenoh));
    let z = match (&d.zenoh, runs) {
        (None, false) => return Ok(()),
        (None, true) => {
            return Err((
                vec!["deployment", "processes"],
                "processes run Zenoh but the deployment has no `zenoh: Zenoh(...)` section; expected one (the endpoints, limits and auth of the link)".into(),
            ));
        }
        (Some(_), false) => {
            return Err((
                vec!["deployment", "zenoh"],
                "zenoh is set but no process runs it; expected a `Process(name: \"link\", plugins: [Zenoh])`".into(),
            ));
        }
        (Some(z), true) => z,
    };
    let at = |key: &'static str| vec!["deployment", "zenoh", key];
    if z.listen.is_empty() && z.connect.is_empty() {
        return Err((
            at("listen"),
            "zenoh has no `listen` and no `connect` endpoint; expected at least one (e.g. \"tcp/127.0.0.1:7447\")"
                .into(),
        ));
    }
    for (key, e) in z
        .listen
        .iter()
        .map(|e| ("listen", e))
        .chain(z.connect.iter().map(|e| ("connect", e)))
    {
        let Some(addr) = e.strip_prefix("tcp/") else {
            return Err((
                at(key),
                format!(
                    "zenoh {key} endpoint `{}`; expected `tcp/<address>:<port>` (the transport built into ferroclimb)",
                    crate::error::elide(e)
                ),
            ));
        };
        let loopback = addr.starts_with("127.") || addr.starts_with("[::1]") || addr.starts_with("localhost:");
        if key == "listen" && !loopback && z.auth.is_none() {
            return Err((
                at(key),
                format!(
                    "zenoh listens on `{e}`, beyond loopback, without `auth`; expected `auth: UserPassword(users: \"...\")` so that only known stations get in, or a 127.0.0.1 endpoint"
                ),
            ));
        }
    }
    for (key, v) in [
        ("station_timeout_ms", z.station_timeout_ms),
        ("freshness_ms", z.freshness_ms),
    ] {
        if v == 0 {
            return Err((at(key), format!("{key} is 0; expected 1 ms or more")));
        }
    }
    for (key, v) in [("state_every", z.state_every), ("telemetry_every", z.telemetry_every)] {
        if v == 0 {
            return Err((at(key), format!("{key} is 0; expected 1 (every tick) or more")));
        }
    }
    Ok(())
}

/// A seam camera's latency is whole ticks and its frame fits the camera topic.
fn camera(latency_ms: f64, width: u32, height: u32, dt: f64) -> Result<(), String> {
    let ticks = latency_ms / 1e3 / dt;
    if (ticks - ticks.round()).abs() > 1e-6 * ticks.max(1.0) {
        return Err(format!(
            "robot.sensors: SeamCamera latency {latency_ms} ms with dt = {dt} s; expected a whole number of ticks"
        ));
    }
    let pixels = u64::from(width) * u64::from(height);
    let most = crate::CAMERA_FRAME_BYTES as u64;
    if width < 16 || height < 16 || pixels > most {
        return Err(format!(
            "robot.sensors: SeamCamera of {width} × {height} pixels; expected at least 16 × 16 and at most {most} pixels (the camera topic's frame)"
        ));
    }
    Ok(())
}

/// Seams: unique file-safe names, two or more points with no two in a row alike, corner
/// radii that fit their segments, a root gap narrower than the groove.
fn seams(scene: &Scene) -> Result<(), (Vec<&'static str>, String)> {
    let mut names = BTreeSet::new();
    for seam in &scene.world.seams {
        let name = &seam.name;
        let safe = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !safe || !names.insert(name.as_str()) {
            return Err((
                vec!["world", "seams", "name"],
                format!("world.seams: name `{name}`; expected a unique name of letters, digits, `_` or `-`"),
            ));
        }
        let points: Vec<(f64, f64)> = seam.points.iter().map(|(x, y)| (x.get(), y.get())).collect();
        if points.len() < 2
            || points
                .windows(2)
                .any(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) < 1e-6)
        {
            return Err((
                vec!["world", "seams", "points"],
                format!(
                    "world.seams `{name}`: {} point(s); expected at least two, no two in a row closer than 1 µm",
                    points.len()
                ),
            ));
        }
        // The corners' arcs must fit their segments (the groove does not shape the line).
        let groove = ferroclimb_model::seam::Groove {
            width: 1.0,
            depth: 1.0,
            gap: 0.0,
        };
        if let Err(e) = ferroclimb_model::seam::Seam::rounded(
            points.iter().map(|(x, y)| nalgebra::Vector2::new(*x, *y)).collect(),
            seam.radii.iter().map(|r| r.get()).collect(),
            groove,
            ferroclimb_model::seam::FitUp::none(),
        ) {
            return Err((vec!["world", "seams", "radii"], format!("world.seams `{name}`: {e}")));
        }
        if let Some(skew) = seam.fit_up.as_ref().map(|f| f.skew_deg.get())
            && skew.abs() >= MAX_SEAM_SKEW_DEG
        {
            return Err((
                vec!["world", "seams", "fit_up", "skew_deg"],
                format!(
                    "world.seams `{name}`: fit-up skew {skew} degrees; expected less than {MAX_SEAM_SKEW_DEG} either way (a joint that far off its drawing is another seam)"
                ),
            ));
        }
        if seam.groove.gap.get() >= seam.groove.width.get() {
            return Err((
                vec!["world", "seams", "groove"],
                format!(
                    "world.seams `{name}`: root gap {} m is not narrower than the groove's width {} m",
                    seam.groove.gap.get(),
                    seam.groove.width.get()
                ),
            ));
        }
    }
    Ok(())
}

/// The largest skew of a real joint off its drawn line, degrees.
const MAX_SEAM_SKEW_DEG: f64 = 30.0;

/// The rate of a sensor, Hz.
pub fn sensor_rate(s: &SensorSpec) -> f64 {
    match s {
        SensorSpec::Pose { rate_hz, .. }
        | SensorSpec::Encoders { rate_hz }
        | SensorSpec::Imu { rate_hz, .. }
        | SensorSpec::Lidar { rate_hz, .. }
        | SensorSpec::SeamCamera { rate_hz, .. } => rate_hz.get(),
    }
}

/// The part when it is written in place (every part is, after loading).
pub fn inline<T>(p: &Part<T>) -> Option<&T> {
    match p {
        Part::Inline(t) => Some(t),
        Part::Include { .. } => None,
    }
}

fn once_each(pairs: &[crate::schema::PairName]) -> Result<(), String> {
    use crate::schema::PairName::{Front, Middle, Rear};
    for p in [Front, Middle, Rear] {
        match pairs.iter().filter(|q| **q == p).count() {
            1 => {}
            0 => {
                return Err(format!(
                    "pair {p:?} is missing; expected Front, Middle and Rear once each"
                ));
            }
            n => {
                return Err(format!(
                    "pair {p:?} is given {n} times; expected Front, Middle and Rear once each"
                ));
            }
        }
    }
    if pairs.len() != 3 {
        return Err(format!("{} entries; expected 3 (Front, Middle, Rear)", pairs.len()));
    }
    Ok(())
}
