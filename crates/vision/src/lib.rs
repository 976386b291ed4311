//! The seam camera: a laser-line profiler on the torch mount, as optics.
//!
//! A laser projects a sheet of light across the seam; a camera beside it, looking at the sheet
//! from a baseline, sees the lit line on the steel as a stripe whose row gives the range
//! (triangulation) and which dips where the groove is. This crate owns both ends of that:
//! [`render`] makes the mono8 frame the camera would see of a given lit profile (what a
//! simulator knows), and [`detect`] finds the groove in a frame and measures where it is
//! (what a detector on the robot does). [`Optics`] is the one geometry they share.
//!
//! Sensor frame: origin at the laser's emitter, w along its central ray toward the steel, u
//! across the seam along the lit line, v = w × u toward the camera's side being negative
//! (the camera sits at v = −baseline). The sheet is the plane v = 0.
//!
//! Architecture invariant: pure functions over pixels and the sensor frame. No poses of the
//! robot, no seams, no ECS, no I/O; nothing allocated per frame by `render` or `detect`
//! beyond their scratch.

use ferroclimb_model::noise::NoiseSource;

/// The profiler's optics and image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optics {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Focal length, px.
    pub focal_px: f64,
    /// Distance from the laser to the camera's centre, m (along −v).
    pub baseline: f64,
    /// Range along the laser's central ray where the camera's optical axis crosses the sheet,
    /// m: the middle of the measuring range.
    pub nominal_range: f64,
}

/// How the stripe looks: blur, brightness, the sensor's noise, and what a welding camera sees
/// beside the stripe (laser speckle, spatter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exposure {
    /// Grey level of the unlit steel.
    pub background: f64,
    /// Grey level the stripe adds at its centre.
    pub stripe: f64,
    /// The stripe's Gaussian half-width across it, px (laser line width and defocus).
    pub blur_px: f64,
    /// Standard deviation of the pixels' noise, grey levels.
    pub noise_std: f64,
    /// Laser speckle: the standard deviation of the stripe's centre row, px, varying along the
    /// stripe over a speckle grain ([`SPECKLE_GRAIN_PX`]). The coherent light's interference on
    /// rough steel moves the lit line's apparent centre; it is the classic floor of a
    /// triangulation sensor. 0: none.
    pub speckle_px: f64,
    /// Spatter: the mean number of saturated spots a frame shows (molten droplets and arc
    /// light, drawn by Poisson), each a disc of radius 1 or 2 px anywhere in the image. 0: none.
    pub spatter: f64,
}

/// The length along the stripe over which speckle's displacement stays alike, px.
pub const SPECKLE_GRAIN_PX: f64 = 2.0;

impl Default for Exposure {
    fn default() -> Self {
        Self {
            background: 20.0,
            stripe: 180.0,
            blur_px: 1.5,
            noise_std: 4.0,
            speckle_px: 0.0,
            spatter: 0.0,
        }
    }
}

/// The camera's pose in the sensor frame: centre, optical axis and the image's x and y axes.
#[derive(Clone, Copy, Debug)]
struct CameraFrame {
    centre: [f64; 3],
    axis: [f64; 3],
    x: [f64; 3],
    y: [f64; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Optics {
    fn camera(&self) -> CameraFrame {
        let n = self.baseline.hypot(self.nominal_range);
        let axis = [0.0, self.baseline / n, self.nominal_range / n];
        CameraFrame {
            centre: [0.0, -self.baseline, 0.0],
            axis,
            x: [1.0, 0.0, 0.0],
            // axis × x: rows grow toward the laser, i.e. toward shorter range.
            y: [0.0, self.nominal_range / n, -self.baseline / n],
        }
    }

    /// The pixel (column, row) where the lit point (u, w) of the sheet appears; `None` behind
    /// the camera.
    pub fn project(&self, u: f64, w: f64) -> Option<(f64, f64)> {
        let c = self.camera();
        let d = [u - c.centre[0], -c.centre[1], w - c.centre[2]];
        let depth = dot(d, c.axis);
        if depth <= 1e-9 {
            return None;
        }
        Some((
            f64::from(self.width) / 2.0 + self.focal_px * dot(d, c.x) / depth,
            f64::from(self.height) / 2.0 + self.focal_px * dot(d, c.y) / depth,
        ))
    }

    /// The sheet point (u, w) seen at pixel (column, row): the pixel's ray meets the sheet.
    pub fn triangulate(&self, col: f64, row: f64) -> Option<(f64, f64)> {
        let c = self.camera();
        let (a, b) = (
            (col - f64::from(self.width) / 2.0) / self.focal_px,
            (row - f64::from(self.height) / 2.0) / self.focal_px,
        );
        let ray = [0, 1, 2].map(|i| c.axis[i] + a * c.x[i] + b * c.y[i]);
        if ray[1] <= 1e-12 {
            return None;
        }
        let t = -c.centre[1] / ray[1];
        Some((c.centre[0] + t * ray[0], c.centre[2] + t * ray[2]))
    }

    /// Pixels in a frame.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// A table of seeded pixel noise, long enough that each frame reads it from its own random
/// offset: per-pixel Gaussian noise at the cost of a copy, the same for one seed everywhere.
#[derive(Clone, Debug)]
pub struct SensorNoise {
    table: Vec<i8>,
    draw: NoiseSource,
    /// Speckle and spatter, a stream of their own: an exposure without them draws nothing
    /// from it, so its frames are the bytes they were before these existed.
    artifacts: NoiseSource,
}

impl SensorNoise {
    /// Noise for frames of `pixels`, standard deviation `std` grey levels, from `seed`.
    pub fn new(pixels: usize, std: f64, seed: u64) -> Self {
        let mut draw = NoiseSource::new(seed, 0xCA3E);
        let table = (0..pixels * 2)
            .map(|_| draw.gaussian(std).round().clamp(-127.0, 127.0) as i8)
            .collect();
        Self {
            table,
            draw,
            artifacts: NoiseSource::new(seed, 0x5BA7),
        }
    }

    /// A Poisson count of mean `mean` (Knuth's product of uniforms; means of a few tens).
    fn poisson(&mut self, mean: f64) -> usize {
        let limit = (-mean.min(500.0)).exp();
        let (mut n, mut product) = (0, self.artifacts.uniform(0.0, 1.0));
        while product > limit {
            n += 1;
            product *= self.artifacts.uniform(0.0, 1.0);
        }
        n
    }

    fn frame(&mut self, pixels: usize) -> &[i8] {
        let span = (self.table.len() - pixels).max(1) as u64;
        let at = (self.draw.next_u64() % span) as usize;
        &self.table[at..at + pixels]
    }
}

/// The stripe's reach across its rows, px: ±3σ, at most this (σ of 5 px).
const MAX_REACH: isize = 15;

/// Why a frame cannot be rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderError {
    /// The buffer is not `width × height` bytes.
    FrameSize {
        /// Bytes given.
        given: usize,
        /// Bytes a frame needs.
        needed: usize,
    },
}

/// Renders into `frame` (mono8, row-major, `optics.width × optics.height`) what the camera
/// sees of the lit profile `lit(u)`: the range w (m) of the steel on the sheet at u, or `None`
/// where the sheet meets no steel (a root gap, the edge of a plate). The profile is sampled at
/// four points per column over the image's width at the nominal range, each deposited as a
/// Gaussian across rows and shared between its two columns; then noise, then 8 bits.
pub fn render(
    optics: &Optics,
    exposure: &Exposure,
    lit: impl Fn(f64) -> Option<f64>,
    noise: &mut SensorNoise,
    frame: &mut [u8],
) -> Result<(), RenderError> {
    // Not generic below: the megapixel loops are compiled here, at this crate's optimisation,
    // not monomorphised into each caller (compiled in the debug camera plugin, they made the weld
    // test across the bead take 90 s rather than 48.5 s).
    render_profile(optics, exposure, &lit, noise, frame)
}

fn render_profile(
    optics: &Optics,
    exposure: &Exposure,
    lit: &dyn Fn(f64) -> Option<f64>,
    noise: &mut SensorNoise,
    frame: &mut [u8],
) -> Result<(), RenderError> {
    let needed = optics.pixels();
    if frame.len() != needed {
        return Err(RenderError::FrameSize {
            given: frame.len(),
            needed,
        });
    }
    let (w, h) = (optics.width as usize, optics.height as usize);
    // In integers, so the megapixel loop vectorises.
    let bg = exposure.background.round().clamp(0.0, 255.0) as i16;
    for (px, n) in frame.iter_mut().zip(noise.frame(needed)) {
        *px = (bg + i16::from(*n)).clamp(0, 255) as u8;
    }
    let Some((u_left, _)) = optics.triangulate(0.0, f64::from(optics.height) / 2.0) else {
        return Ok(());
    };
    let u_right = -u_left;
    let samples = 4 * w;
    let sigma = exposure.blur_px.max(0.3);
    let reach = (3.0 * sigma).ceil() as isize;
    // Each sample carries a quarter of a column's light.
    let gain = exposure.stripe / 4.0;
    let mut across = [0.0f64; 2 * MAX_REACH as usize + 1];
    let reach = reach.min(MAX_REACH);
    // Speckle: an AR(1) walk along the samples (four a column) of unit variance, correlated
    // over the grain.
    let keep = (-1.0 / (4.0 * SPECKLE_GRAIN_PX)).exp();
    let fresh = (1.0 - keep * keep).sqrt();
    let mut speckle = if exposure.speckle_px > 0.0 {
        noise.artifacts.gaussian(1.0)
    } else {
        0.0
    };
    for i in 0..samples {
        let u = u_left + (u_right - u_left) * (i as f64 + 0.5) / samples as f64;
        if exposure.speckle_px > 0.0 {
            speckle = keep * speckle + fresh * noise.artifacts.gaussian(1.0);
        }
        let Some(range) = lit(u) else { continue };
        let Some((col, row)) = optics.project(u, range) else {
            continue;
        };
        let row = row + exposure.speckle_px * speckle;
        let c0 = (col - 0.5).floor();
        let frac = col - 0.5 - c0;
        let r0 = row.round() as isize;
        // The stripe's profile across its rows, shared by the sample's two columns.
        for (k, weight) in across.iter_mut().enumerate().take((2 * reach + 1) as usize) {
            let d = ((r0 - reach + k as isize) as f64 + 0.5 - row) / sigma;
            *weight = gain * (-0.5 * d * d).exp();
        }
        for (c, share) in [(c0 as isize, 1.0 - frac), (c0 as isize + 1, frac)] {
            if c < 0 || c >= w as isize {
                continue;
            }
            for (k, weight) in across.iter().enumerate().take((2 * reach + 1) as usize) {
                let r = r0 - reach + k as isize;
                if r < 0 || r >= h as isize {
                    continue;
                }
                let px = &mut frame[r as usize * w + c as usize];
                *px = (f64::from(*px) + share * weight + 0.5).min(255.0) as u8;
            }
        }
    }
    if exposure.spatter > 0.0 {
        for _ in 0..noise.poisson(exposure.spatter) {
            let x = noise.artifacts.uniform(0.0, w as f64) as isize;
            let y = noise.artifacts.uniform(0.0, h as f64) as isize;
            let radius: isize = if noise.artifacts.uniform(0.0, 1.0) < 0.5 { 1 } else { 2 };
            for dy in -radius..=radius {
                for dx in -radius..=radius {
                    let (c, r) = (x + dx, y + dy);
                    if dx * dx + dy * dy <= radius * radius
                        && (0..w as isize).contains(&c)
                        && (0..h as isize).contains(&r)
                    {
                        frame[r as usize * w + c as usize] = 255;
                    }
                }
            }
        }
    }
    Ok(())
}

/// What the detector measured in one frame, in the sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamReading {
    /// The groove's centre across the sheet, m.
    pub lateral: f64,
    /// The plate's range along the laser's central ray at the groove's centre, m.
    pub range: f64,
    /// The plates' tilt across the sheet, rad (dw/du of the plate line).
    pub tilt: f64,
    /// The groove's width at the plate surface as seen, m.
    pub width: f64,
    /// Columns whose stripe was found.
    pub columns: u32,
}

/// Why the detector found no seam in a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectError {
    /// Not enough of the stripe is visible (columns found).
    NoStripe(u32),
    /// The stripe is there but shows no groove.
    NoGroove,
    /// The groove touches the image's edge, so its centre is not measurable.
    GrooveAtEdge,
    /// The buffer is not a frame of these optics.
    FrameSize,
}

impl std::fmt::Display for DetectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DetectError::NoStripe(n) => write!(f, "the laser stripe is not visible ({n} columns found)"),
            DetectError::NoGroove => write!(f, "the stripe shows no groove"),
            DetectError::GrooveAtEdge => write!(f, "the groove runs off the image's edge"),
            DetectError::FrameSize => write!(f, "the frame's size does not match the camera"),
        }
    }
}

/// The detector's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// A column's peak must stand this many grey levels above the background to count.
    pub min_contrast: f64,
    /// Steel deeper than the plate line by this is groove, m.
    pub min_depth: f64,
}

impl Default for Detection {
    fn default() -> Self {
        Self {
            min_contrast: 50.0,
            min_depth: 0.0003,
        }
    }
}

/// Scratch the detector reuses from frame to frame: one sheet point per column.
#[derive(Clone, Debug, Default)]
pub struct DetectScratch {
    points: Vec<Option<(f64, f64)>>,
    best: Vec<u32>,
    sample: Vec<u8>,
    /// Columns whose point its neighbours disown (a spot of spatter, not the stripe).
    disowned: Vec<bool>,
}

/// A point is the stripe if it lies on a run of at least this many columns, each within
/// [`DISOWN_RANGE`] in range of the one before: the stripe runs on over the plate, down a flank
/// and up to the root gap from one side; a spot of spatter is at most 5 columns wide, and
/// spots that happen to fall in one row beside each other make runs of 5, 10, 15.
const MIN_RUN: usize = 16;
/// The run may step over this many columns without a point near it (a spot on the stripe, a
/// column too dim), no more.
const MAX_STEP: usize = 5;
/// A groove spans at least this many columns (0.3 mm at these optics; the grooves welded here
/// span about 190): a shorter dip is a spot of spatter against the stripe, or noise.
const MIN_GROOVE_COLUMNS: usize = 8;
/// The most the range moves from one column of the stripe to the next, m (a groove's flank
/// about 0.05 mm a column at these optics).
const DISOWN_RANGE: f64 = 0.0005;

/// The columns of the run through `col` on one side (`step` ±1), up to [`MIN_RUN`].
fn run_beside(points: &[Option<(f64, f64)>], col: usize, step: isize) -> usize {
    let Some((_, mut last)) = points[col] else { return 0 };
    let (mut n, mut missed, mut c) = (0, 0, col as isize);
    while n < MIN_RUN && missed <= MAX_STEP {
        c += step;
        match usize::try_from(c).ok().and_then(|c| points.get(c)) {
            None => break,
            Some(Some((_, r))) if (r - last).abs() <= DISOWN_RANGE => {
                (n, missed, last) = (n + 1, 0, *r);
            }
            Some(_) => missed += 1,
        }
    }
    n
}

/// Marks the points a spot of spatter put there: on no run of the stripe. Only columns that
/// jump from a point three columns away are judged, so a continuous stripe costs two
/// comparisons a column.
fn disown_outliers(points: &[Option<(f64, f64)>], disowned: &mut Vec<bool>) {
    let w = points.len();
    disowned.clear();
    disowned.resize(w, false);
    let near =
        |a: f64, b: Option<&Option<(f64, f64)>>| b.and_then(|p| *p).is_some_and(|(_, r)| (r - a).abs() <= DISOWN_RANGE);
    for col in 0..w {
        let Some((_, r)) = points[col] else { continue };
        if near(r, col.checked_sub(3).map(|c| &points[c])) && near(r, points.get(col + 3)) {
            continue;
        }
        disowned[col] = run_beside(points, col, -1) + 1 + run_beside(points, col, 1) < MIN_RUN;
    }
}

/// The most rows [`detect`] takes (a row's number fits [`brightest_rows`]'s 17 bits).
pub const MAX_ROWS: usize = 1 << 17;

/// Each column's brightest row of a `w`-wide frame, the first of equals, packed as
/// `value << 17 | (MAX_ROWS − 1 − row)`: the largest key is the brightest value at the
/// smallest row, so a plain `max` per column, which the compiler vectorises, finds it in one
/// pass in memory order (a compare-and-branch per pixel does not vectorise: 4× slower on a
/// 1 MiB frame). Unpack with [`unpack_brightest`].
pub fn brightest_rows(frame: &[u8], w: usize, best: &mut Vec<u32>) {
    best.clear();
    best.resize(w, 0);
    for (row, pixels) in frame.chunks_exact(w).enumerate() {
        let tag = (MAX_ROWS - 1 - row) as u32;
        for (b, &v) in best.iter_mut().zip(pixels) {
            *b = (*b).max(u32::from(v) << 17 | tag);
        }
    }
}

/// [`brightest_rows`] by a compare-and-branch per pixel, as (value, row): the reference its
/// test and the camera's bench hold it against.
pub fn brightest_rows_branching(frame: &[u8], w: usize, best: &mut Vec<(u8, usize)>) {
    best.clear();
    best.resize(w, (0, 0));
    for (row, pixels) in frame.chunks_exact(w).enumerate() {
        for (b, &v) in best.iter_mut().zip(pixels) {
            if v > b.0 {
                *b = (v, row);
            }
        }
    }
}

/// A key of [`brightest_rows`] as (value, row).
pub fn unpack_brightest(key: u32) -> (u8, usize) {
    ((key >> 17) as u8, MAX_ROWS - 1 - (key as usize & (MAX_ROWS - 1)))
}

/// Finds the groove in `frame` and measures its centre and the plate's range there.
///
/// Per column: the brightest row, if it stands `min_contrast` above the background, refined
/// to the intensity centroid of its neighbourhood and triangulated onto the sheet; a point on
/// no run of 16 columns whose range steps by at most 0.5 mm from one to the next is a spot of
/// spatter, not the stripe, and is dropped without counting as groove; a dip of fewer than 8
/// columns is not a groove. The plate
/// is a line w = w0 + k·u fitted by least squares to the points not deeper than it (three
/// rounds, each dropping what lies `min_depth` beyond the last fit). The groove is the widest
/// run of columns deeper than the plate or with no stripe (the root gap), the run holding the
/// most depth, bounded by plate on both sides; its centre is the depth-weighted centroid of the run (integrated over u), which for a symmetric
/// groove is its centre line whatever the gap hides.
pub fn detect(
    optics: &Optics,
    settings: &Detection,
    frame: &[u8],
    scratch: &mut DetectScratch,
) -> Result<SeamReading, DetectError> {
    let (w, h) = (optics.width as usize, optics.height as usize);
    if frame.len() != w * h || w < 8 || !(8..=MAX_ROWS).contains(&h) {
        return Err(DetectError::FrameSize);
    }
    // The background: the median of a sparse sample of the frame (the stripe covers little).
    scratch.sample.clear();
    scratch.sample.extend(frame.iter().step_by(97));
    let mid = scratch.sample.len() / 2;
    let background = f64::from(*scratch.sample.select_nth_unstable(mid).1);
    scratch.points.clear();
    scratch.points.resize(w, None);
    brightest_rows(frame, w, &mut scratch.best);
    for col in 0..w {
        let (best, at) = unpack_brightest(scratch.best[col]);
        let floor = background + settings.min_contrast / 2.0;
        if f64::from(best) < background + settings.min_contrast {
            continue;
        }
        let (mut sum, mut moment) = (0.0, 0.0);
        for row in at.saturating_sub(5)..(at + 6).min(h) {
            let v = (f64::from(frame[row * w + col]) - floor).max(0.0);
            sum += v;
            moment += v * (row as f64 + 0.5);
        }
        if sum > 0.0 {
            scratch.points[col] = optics.triangulate(col as f64 + 0.5, moment / sum);
        }
    }
    disown_outliers(&scratch.points, &mut scratch.disowned);
    for (p, gone) in scratch.points.iter_mut().zip(&scratch.disowned) {
        if *gone {
            *p = None;
        }
    }
    let found = scratch.points.iter().flatten().count() as u32;
    if found < (w as u32) / 4 {
        return Err(DetectError::NoStripe(found));
    }
    // The plate line, fitted away from the groove.
    let mut line = (0.0, 0.0);
    for round in 0..3 {
        let (mut n, mut su, mut sw, mut suu, mut suw) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (u, r) in scratch.points.iter().flatten() {
            if round > 0 && r - (line.0 + line.1 * u) > settings.min_depth {
                continue;
            }
            n += 1.0;
            su += u;
            sw += r;
            suu += u * u;
            suw += u * r;
        }
        let det = n * suu - su * su;
        if n < 2.0 || det.abs() < 1e-18 {
            return Err(DetectError::NoGroove);
        }
        line = ((sw * suu - su * suw) / det, (n * suw - su * sw) / det);
    }
    let depth = |p: &Option<(f64, f64)>| p.map(|(u, r)| r - (line.0 + line.1 * u));
    // Runs of groove columns (deeper than the plate, or dark), between plate columns.
    let groove = |p: &Option<(f64, f64)>| depth(p).is_none_or(|d| d > settings.min_depth);
    // The groove is the run holding the most depth; noise makes only shallow, short runs.
    let (mut deepest, mut start) = (None::<(usize, usize, f64)>, None);
    for col in 0..=w {
        // A disowned column is neither plate nor groove: it goes on as its run does.
        let in_groove = col < w
            && if scratch.disowned[col] {
                start.is_some()
            } else {
                groove(&scratch.points[col])
            };
        match (in_groove, start) {
            (true, None) => start = Some(col),
            (false, Some(s)) => {
                let total: f64 = (s..col).filter_map(|c| depth(&scratch.points[c])).sum();
                if col - s >= MIN_GROOVE_COLUMNS && total > 0.0 && deepest.is_none_or(|(_, _, d)| total > d) {
                    deepest = Some((s, col, total));
                }
                start = None;
            }
            _ => {}
        }
    }
    let Some((a, b, _)) = deepest else {
        return Err(DetectError::NoGroove);
    };
    if a == 0 || b == w {
        return Err(DetectError::GrooveAtEdge);
    }
    // An integral over u, not a sum over columns: on the groove's flanks the columns are
    // spaced unevenly in u (perspective), the flank facing the image centre more densely.
    let seen: Vec<(f64, f64)> = scratch.points[a..b]
        .iter()
        .filter_map(|p| Some((p.as_ref()?.0, depth(p)?)))
        .collect();
    let (mut weight, mut moment) = (0.0, 0.0);
    for pair in seen.windows(2) {
        let ((u0, d0), (u1, d1)) = (pair[0], pair[1]);
        let du = u1 - u0;
        weight += (d0 + d1) / 2.0 * du;
        moment += (d0 * u0 + d1 * u1) / 2.0 * du;
    }
    if weight <= 0.0 {
        return Err(DetectError::NoGroove);
    }
    let lateral = moment / weight;
    let edge = |col: usize| {
        optics
            .triangulate(col as f64, f64::from(optics.height) / 2.0)
            .map_or(0.0, |p| p.0)
    };
    Ok(SeamReading {
        lateral,
        range: line.0 + line.1 * lateral,
        tilt: line.1.atan(),
        width: edge(b) - edge(a),
        columns: found,
    })
}

#[cfg(test)]
mod tests;
