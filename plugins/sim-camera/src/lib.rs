//! The seam camera in simulation: the frames a laser-line camera on the torch takes of the
//! world's real seams (fit-up wander included), rendered from the torch's true pose and
//! delivered after the camera's latency; and where the torch really is against the joint,
//! for the record.
//!
//! It stands exactly where a hardware camera's driver would: it writes `CameraImage`, which is
//! all a seam detector reads. It reads the backend's `TorchTruth` and the world's
//! `SeamWorld`; it must not touch commands or controller state.
//!
//! A frame is rendered off the tick, on the camera's own thread, while it travels the camera's
//! latency: the tick that exposes it sends the laser's pose, the tick it is due in takes it
//! back. The bytes are those a render in the tick gives (the same noise, drawn in the same
//! order), and a wall-clock tick no longer carries the render (0.76 ms of a 1 ms tick).

use std::{
    collections::VecDeque,
    sync::{Arc, Mutex, mpsc},
    time::Duration,
};

use ferroclimb_core::{
    ControlClock, SenseStage, Tick,
    ecs::*,
    weld::{
        CameraImage, ChassisTruth, FrameTruth, FrameTruthSample, SeamCamera, SeamWorld, TorchTruth, WeldTruth,
        WeldTruthSample,
    },
};
use ferroclimb_model::{
    seam::{Seam, left},
    surface::Shape,
};
use ferroclimb_vision::{Exposure, Optics, SensorNoise, render};
use nalgebra::{Isometry3, Vector2, Vector3};

/// Renders the seam cameras' frames and writes the weld's truth.
#[derive(Clone, Debug)]
pub struct SeamCameraSimPlugin {
    /// The world's seams as they are.
    pub world: SeamWorld,
    /// Seed of the pixel noise.
    pub seed: u64,
}

/// One camera's renderer: its darkroom, the frames on their way and spare buffers.
struct Renderer {
    camera: Entity,
    darkroom: Darkroom,
    /// The frames in the darkroom, oldest first (the darkroom gives them back in this order).
    in_flight: VecDeque<InFlight>,
    spare: Vec<Vec<u8>>,
    seq: u64,
}

/// A frame on its way.
struct InFlight {
    /// Delivered at this tick.
    due: u64,
    /// Exposed at this tick.
    exposed: u64,
    /// Its number.
    seq: u64,
    /// Where the sheet crossed the joint as it was exposed: (across the sheet, range), m.
    joint: Option<(f64, f64)>,
}

/// The longest a due frame is waited for (a render takes about a millisecond; a darkroom that
/// has not answered in this long has failed).
const DEVELOP_TIMEOUT: Duration = Duration::from_secs(10);

/// A camera's rendering thread: it owns the camera's noise and renders the frames it is sent,
/// in order, into the buffers it is sent with them.
struct Darkroom {
    /// The laser's pose at exposure and the buffer to render into; dropped to stop the thread.
    expose: Option<mpsc::Sender<(Isometry3<f64>, Vec<u8>)>>,
    /// Each frame back, rendered (`true`) or not (the buffer does not fit the optics); in a
    /// mutex only so the resource is `Sync` (one system takes it).
    developed: Mutex<mpsc::Receiver<(Vec<u8>, bool)>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Darkroom {
    fn open(world: Arc<SeamWorld>, optics: Optics, exposure: Exposure, mut noise: SensorNoise) -> Self {
        let (expose, exposed) = mpsc::channel::<(Isometry3<f64>, Vec<u8>)>();
        let (done, developed) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("seam-camera".into())
            .spawn(move || {
                for (laser, mut frame) in exposed {
                    let drawn = match lit_profile(&world, &laser) {
                        Some(lit) => render(&optics, &exposure, lit, &mut noise, &mut frame),
                        // No steel under the laser at all: an unlit frame.
                        None => render(&optics, &exposure, |_| None, &mut noise, &mut frame),
                    };
                    if done.send((frame, drawn.is_ok())).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| tracing::error!("the seam camera's thread did not start: {e}"))
            .ok();
        Self {
            expose: Some(expose),
            developed: Mutex::new(developed),
            thread,
        }
    }
}

impl Drop for Darkroom {
    fn drop(&mut self) {
        self.expose = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[derive(Resource, Default)]
struct Renderers(Vec<Renderer>);

impl Plugin for SeamCameraSimPlugin {
    fn build(&self, app: &mut App) {
        let seed = self.seed;
        app.insert_resource(self.world.clone())
            .init_resource::<TorchTruth>()
            .init_resource::<WeldTruth>()
            .init_resource::<FrameTruth>()
            .init_resource::<Renderers>()
            .add_systems(bevy_app::Startup, move |world: &mut World| start(world, seed))
            .add_systems(Tick, (tell_truth, expose).chain().in_set(SenseStage::Simulated));
    }
}

/// Every camera gets its noise and as many frame buffers as can be in flight, so a tick never
/// allocates.
fn start(world: &mut World, seed: u64) {
    let seams = Arc::new(world.resource::<SeamWorld>().clone());
    let cameras: Vec<(Entity, SeamCamera)> = world
        .query::<(Entity, &SeamCamera)>()
        .iter(world)
        .map(|(e, c)| (e, *c))
        .collect();
    let renderers = cameras
        .into_iter()
        .enumerate()
        .map(|(i, (camera, c))| {
            let pixels = c.optics.pixels();
            let room = (c.latency / c.divider.max(1)) as usize + 2;
            let noise = SensorNoise::new(pixels, c.exposure.noise_std, seed ^ (i as u64).wrapping_mul(0x9E37));
            Renderer {
                camera,
                darkroom: Darkroom::open(seams.clone(), c.optics, c.exposure, noise),
                in_flight: VecDeque::with_capacity(room),
                spare: (0..room).map(|_| vec![0; pixels]).collect(),
                seq: 0,
            }
        })
        .collect();
    world.insert_resource(Renderers(renderers));
    let pixels: Vec<(Entity, usize)> = world
        .query::<(Entity, &SeamCamera)>()
        .iter(world)
        .map(|(e, c)| (e, c.optics.pixels()))
        .collect();
    for (e, n) in pixels {
        if let Some(mut image) = world.get_mut::<CameraImage>(e) {
            image.pixels = vec![0; n];
        }
    }
}

/// The seam nearest a surface point, with where the point lies against its joint.
fn nearest(world: &SeamWorld, at: Vector2<f64>) -> Option<(&Seam, ferroclimb_model::seam::SeamLocation)> {
    world
        .seams
        .iter()
        .map(|(_, seam)| (seam, seam.locate(at)))
        .min_by(|a, b| a.1.lateral.abs().total_cmp(&b.1.lateral.abs()))
}

/// Where the torch tip is against the nearest joint, and how the chassis stands.
fn tell_truth(
    world: Res<SeamWorld>,
    torch: Res<TorchTruth>,
    chassis: Option<Res<ChassisTruth>>,
    mut truth: ResMut<WeldTruth>,
) {
    let chassis = chassis.and_then(|c| c.0).map_or([f64::NAN; 3], |c| {
        let stance = world.shape.stance(&c);
        [stance.tilt.x, stance.tilt.y, stance.at[2]]
    });
    truth.0 = torch.0.and_then(|t| {
        let (x, y, h) = world.shape.unroll(&t.translation.vector);
        let (seam, at) = nearest(&world, Vector2::new(x, y))?;
        let (_, tangent) = seam.joint_at(at.s);
        let frame = world.shape.frame(x, y);
        let along: Vector3<f64> = frame.column(0) * tangent.x + frame.column(1) * tangent.y;
        let l = left(tangent);
        let across: Vector3<f64> = frame.column(0) * l.x + frame.column(1) * l.y;
        let (axis, inward) = (t.rotation * Vector3::z(), -frame.column(2).into_owned());
        Some(WeldTruthSample {
            tip: [x, y, h],
            // On along the end's tangent beyond the seam: a torch that strikes short of the
            // start is short of it, not at it (its travel there is real).
            s: at.s + at.beyond,
            lateral: at.lateral,
            wander: seam.fit_up.at(at.s).0,
            angles: [
                axis.dot(&along).atan2(axis.dot(&inward)),
                axis.dot(&across).atan2(axis.dot(&inward)),
            ],
            chassis,
        })
    });
}

/// Distance along the unit `dir` from `origin` to the plate surface (h = 0) of `shape`.
fn to_plate(shape: Shape, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
    match shape {
        Shape::Plane => (dir.z < -1e-9).then(|| -origin.z / dir.z),
        Shape::Cylinder { radius } => {
            // The hull's axis runs along y through (0, ·, −R).
            let (px, pz) = (origin.x, origin.z + radius);
            let (a, b) = (dir.x * dir.x + dir.z * dir.z, px * dir.x + pz * dir.z);
            let c = px * px + pz * pz - radius * radius;
            let disc = b * b - a * c;
            (a > 1e-12 && disc >= 0.0 && c > 0.0).then(|| (-b - disc.sqrt()) / a)
        }
    }
}

/// The laser's sheet against the steel: its rays, and the joint nearest its centre, which over
/// the few millimetres of a frame is straight (its wander bends it by less than a micrometre
/// there).
struct Sheet<'a> {
    shape: Shape,
    bars: &'a [([f64; 2], [f64; 2], f64)],
    groove: ferroclimb_model::seam::Groove,
    origin: Vector3<f64>,
    across: Vector3<f64>,
    along: Vector3<f64>,
    /// Where the central ray meets the plate.
    centre: Vector3<f64>,
    /// The joint's left across the plate there.
    left: Vector3<f64>,
    /// The central ray's distance left of the joint, m.
    lateral0: f64,
    /// The rays' incidence on the plate (cosine).
    cos: f64,
}

impl<'a> Sheet<'a> {
    fn new(world: &'a SeamWorld, laser: &Isometry3<f64>) -> Option<Self> {
        let shape = world.shape;
        let origin = laser.translation.vector;
        let (across, along) = (laser.rotation * Vector3::y(), laser.rotation * Vector3::z());
        let centre = origin + along * to_plate(shape, &origin, &along)?;
        let (x, y, _) = shape.unroll(&centre);
        let (seam, at) = nearest(world, Vector2::new(x, y))?;
        let (_, tangent) = seam.joint_at(at.s);
        let frame = shape.frame(x, y);
        let l = left(tangent);
        let normal = frame.column(2).into_owned();
        Some(Self {
            shape,
            bars: &world.bars,
            groove: seam.groove,
            origin,
            across,
            along,
            centre,
            left: frame.column(0) * l.x + frame.column(1) * l.y,
            lateral0: at.lateral,
            cos: -along.dot(&normal),
        })
    }

    /// The ray at u across the sheet: its range to the plate (no groove) and how far left of
    /// the joint it meets it.
    fn plate(&self, u: f64) -> Option<(f64, f64)> {
        let start = self.origin + self.across * u;
        let t = to_plate(self.shape, &start, &self.along)?;
        let hit = start + self.along * t;
        Some((t, self.lateral0 + (hit - self.centre).dot(&self.left)))
    }

    /// The range along the ray at u to the steel, the groove cut in and the bars standing on it.
    fn lit(&self, u: f64) -> Option<f64> {
        let start = self.origin + self.across * u;
        // A bar's top face, if the ray meets it (bars stand on planes only).
        let on_bar = self.bars.iter().find_map(|([cx, cy], [sx, sy], height)| {
            let t = (height - start.z) / self.along.z.min(-1e-9);
            let p = start + self.along * t;
            ((p.x - cx).abs() <= sx / 2.0 && (p.y - cy).abs() <= sy / 2.0 && t > 0.0).then_some(t)
        });
        if on_bar.is_some() {
            return on_bar;
        }
        let (t, lateral) = self.plate(u)?;
        let depth = self.groove.depth_at(lateral)?;
        Some(t + depth / self.cos.max(1e-6))
    }

    /// Where the sheet crosses the joint: (u, the plate's range there), what a perfect detector
    /// reads. The lateral is affine in u on a plane and nearly so on a hull: a few secant steps.
    fn joint(&self) -> Option<(f64, f64)> {
        let (mut u0, mut f0) = (0.0, self.lateral0);
        let mut u1 = 1e-3;
        for _ in 0..6 {
            let f1 = self.plate(u1)?.1;
            if (f1 - f0).abs() < 1e-15 {
                break;
            }
            let u2 = u1 - f1 * (u1 - u0) / (f1 - f0);
            (u0, f0, u1) = (u1, f1, u2);
            if (u1 - u0).abs() < 1e-12 {
                break;
            }
        }
        let (t, lateral) = self.plate(u1)?;
        (lateral.abs() < 1e-9).then_some((u1, t))
    }
}

/// The range along the laser's ray at each point u of its sheet to the steel, grooves cut in:
/// the sheet meets the joint nearest its centre.
fn lit_profile<'a>(world: &'a SeamWorld, laser: &Isometry3<f64>) -> Option<impl Fn(f64) -> Option<f64> + use<'a>> {
    let sheet = Sheet::new(world, laser)?;
    Some(move |u: f64| sheet.lit(u))
}

/// Exposes a frame on every camera's tick (sends it to its darkroom) and delivers those whose
/// latency has passed.
fn expose(
    clock: Res<ControlClock>,
    torch: Res<TorchTruth>,
    world: Res<SeamWorld>,
    mut renderers: ResMut<Renderers>,
    mut cameras: Query<(&SeamCamera, &mut CameraImage)>,
    mut truth: ResMut<FrameTruth>,
) {
    let k = clock.tick;
    truth.0 = None;
    for r in &mut renderers.0 {
        let Ok((camera, mut image)) = cameras.get_mut(r.camera) else {
            continue;
        };
        image.fresh = false;
        if k.is_multiple_of(u64::from(camera.divider.max(1)))
            && let Some(tip) = torch.0
            && let Some(sender) = &r.darkroom.expose
            && let Some(frame) = r.spare.pop()
        {
            let laser = tip * Isometry3::translation(camera.lead, 0.0, -camera.rise);
            let joint = Sheet::new(&world, &laser).and_then(|sheet| sheet.joint());
            if sender.send((laser, frame)).is_ok() {
                r.seq += 1;
                r.in_flight.push_back(InFlight {
                    due: k + u64::from(camera.latency),
                    exposed: k,
                    seq: r.seq,
                    joint,
                });
            } else {
                tracing::error!("the seam camera's thread has ended; no more frames");
                r.darkroom.expose = None;
            }
        }
        while r.in_flight.front().is_some_and(|f| f.due <= k) {
            let Some(InFlight {
                exposed, seq, joint, ..
            }) = r.in_flight.pop_front()
            else {
                break;
            };
            let developed = r
                .darkroom
                .developed
                .get_mut()
                .unwrap_or_else(|e| e.into_inner())
                .recv_timeout(DEVELOP_TIMEOUT);
            match developed {
                Ok((pixels, true)) => {
                    let old = std::mem::replace(&mut image.pixels, pixels);
                    r.spare.push(old);
                    image.seq = seq;
                    image.exposed = exposed;
                    image.fresh = true;
                    truth.0 = joint.map(|(lateral, range)| FrameTruthSample { seq, lateral, range });
                }
                // Buffers are made the optics' size, so this does not happen; were it to, the
                // frame is lost, not shown.
                Ok((pixels, false)) => {
                    tracing::warn!(seq, "a seam camera frame could not be rendered");
                    r.spare.push(pixels);
                }
                Err(e) => {
                    tracing::error!(seq, "the seam camera's frame did not come back: {e}");
                    r.darkroom.expose = None;
                    r.in_flight.clear();
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_model::seam::{FitUp, Groove};
    use nalgebra::UnitQuaternion;

    fn world() -> SeamWorld {
        let seam = Seam::new(
            vec![Vector2::new(1.0, 0.0), Vector2::new(1.0, 3.0)],
            Groove {
                width: 0.008,
                depth: 0.004,
                gap: 0.001,
            },
            FitUp::none(),
        )
        .unwrap();
        SeamWorld {
            shape: Shape::Plane,
            seams: vec![("butt".into(), seam)],
            bars: vec![([1.0, 2.0], [2.0, 0.09], 0.09)],
        }
    }

    /// A laser 0.1 m off the wall looking straight at it, its line (its y) across the vertical
    /// seam along world x, its x up the seam.
    fn laser(x: f64) -> Isometry3<f64> {
        let m = nalgebra::Matrix3::from_columns(&[Vector3::y(), Vector3::x(), -Vector3::z()]);
        let r = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
        Isometry3::from_parts(nalgebra::Translation3::new(x, 1.0, 0.1), r)
    }

    #[test]
    fn the_lit_profile_dips_into_the_groove_and_is_dark_over_the_gap() {
        let w = world();
        // The laser 2 mm right of the joint: the joint is at u = −2 mm.
        let lit = lit_profile(&w, &laser(1.002)).unwrap();
        assert!((lit(0.02).unwrap() - 0.1).abs() < 1e-12);
        assert!((lit(0.0025).unwrap() - 0.1).abs() < 1e-12, "outside the groove");
        assert_eq!(lit(-0.002), None, "the root gap");
        // On the flank 1.5 mm from the joint: 4 mm × (4 − 1.5)/(4 − 0.5) deep.
        let flank = lit(-0.0035).unwrap();
        assert!((flank - (0.1 + 0.004 * 2.5 / 3.5)).abs() < 1e-12, "{flank}");
        // Over the bar across the seam at y = 2 m its 90 mm top is nearer.
        let over = lit_profile(
            &w,
            &Isometry3::from_parts(nalgebra::Translation3::new(1.0, 2.0, 0.1), laser(1.0).rotation),
        )
        .unwrap();
        assert!((over(0.01).unwrap() - 0.01).abs() < 1e-12);
    }

    /// Where the sheet crosses the joint is what a perfect detector reads: across a joint 2 mm
    /// to one side, straight and with the sheet turned 20° about the rays (u = −2 mm / cos 20°);
    /// and the detector, on the frame rendered there, reads it to 0.02 mm.
    #[test]
    fn the_frame_truth_is_where_the_sheet_crosses_the_joint() {
        use ferroclimb_vision::{DetectScratch, Detection, Exposure, Optics, detect};
        let w = world();
        let (u, range) = Sheet::new(&w, &laser(1.002)).unwrap().joint().unwrap();
        assert!((u + 0.002).abs() < 1e-12 && (range - 0.1).abs() < 1e-12, "{u} {range}");
        let turned = laser(1.002) * Isometry3::rotation(Vector3::z() * 20f64.to_radians());
        let (u, range) = Sheet::new(&w, &turned).unwrap().joint().unwrap();
        assert!((u + 0.002 / 20f64.to_radians().cos()).abs() < 1e-12, "{u}");
        assert!((range - 0.1).abs() < 1e-12, "{range}");
        let optics = Optics {
            width: 1024,
            height: 1024,
            focal_px: 2400.0,
            baseline: 0.06,
            nominal_range: 0.1,
        };
        let exposure = Exposure::default();
        let mut frame = vec![0u8; optics.pixels()];
        let mut noise = SensorNoise::new(optics.pixels(), exposure.noise_std, 3);
        render(
            &optics,
            &exposure,
            lit_profile(&w, &turned).unwrap(),
            &mut noise,
            &mut frame,
        )
        .unwrap();
        let reading = detect(&optics, &Detection::default(), &frame, &mut DetectScratch::default()).unwrap();
        assert!((reading.lateral - u).abs() < 2e-5, "{} against {u}", reading.lateral);
        assert!(
            (reading.range - range).abs() < 2e-5,
            "{} against {range}",
            reading.range
        );
    }

    #[test]
    fn frames_arrive_after_the_latency_in_order() {
        use ferroclimb_core::{TickPlugin, TickRunner};
        use ferroclimb_vision::{Exposure, Optics};
        let mut app = App::new();
        app.add_plugins(TickPlugin { dt: 0.001 });
        app.add_plugins(SeamCameraSimPlugin {
            world: world(),
            seed: 1,
        });
        let camera = SeamCamera {
            optics: Optics {
                width: 64,
                height: 64,
                focal_px: 200.0,
                baseline: 0.06,
                nominal_range: 0.1,
            },
            exposure: Exposure::default(),
            lead: 0.03,
            rise: 0.097,
            divider: 10,
            latency: 15,
        };
        let e = app.world_mut().spawn((camera, CameraImage::default())).id();
        app.world_mut().insert_resource(TorchTruth(Some(laser(1.0))));
        let mut runner = TickRunner::new(&mut app).unwrap();
        let mut arrivals = Vec::new();
        let mut frames = Vec::new();
        for k in 0..60u64 {
            runner.step(app.world_mut());
            let image = app.world().get::<CameraImage>(e).unwrap();
            if image.fresh {
                arrivals.push((k, image.exposed, image.seq, image.pixels.len()));
                frames.push(image.pixels.clone());
            }
        }
        // The darkroom's frames are those rendered in the tick: the camera's noise (seed 1,
        // camera 0), drawn frame after frame.
        let mut noise = SensorNoise::new(4096, camera.exposure.noise_std, 1);
        let at = laser(1.0) * Isometry3::translation(camera.lead, 0.0, -camera.rise);
        let w = world();
        for frame in &frames {
            let mut expected = vec![0u8; 4096];
            render(
                &camera.optics,
                &camera.exposure,
                lit_profile(&w, &at).unwrap(),
                &mut noise,
                &mut expected,
            )
            .unwrap();
            assert!(frame == &expected, "a frame differs from the one rendered in the tick");
        }
        assert!(frames[0] != frames[1], "each frame draws its own noise");
        assert_eq!(
            arrivals,
            vec![
                (15, 0, 1, 4096),
                (25, 10, 2, 4096),
                (35, 20, 3, 4096),
                (45, 30, 4, 4096),
                (55, 40, 5, 4096)
            ]
        );
    }
}
