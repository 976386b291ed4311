use super::*;
use proptest::prelude::*;

fn optics() -> Optics {
    Optics {
        width: 1024,
        height: 1024,
        focal_px: 2400.0,
        baseline: 0.06,
        nominal_range: 0.10,
    }
}

/// A V groove (8 mm wide, 3 mm deep, 1 mm root gap) centred at `centre` in plates at `range`,
/// tilted by `tilt` across the sheet.
fn plates(centre: f64, range: f64, tilt: f64) -> impl Fn(f64) -> Option<f64> {
    move |u| {
        let a = (u - centre).abs();
        let plate = range + tilt * u;
        if a < 0.0005 {
            None
        } else if a < 0.004 {
            Some(plate + 0.003 * (0.004 - a) / 0.0035)
        } else {
            Some(plate)
        }
    }
}

fn shot(lit: impl Fn(f64) -> Option<f64>, exposure: &Exposure, seed: u64) -> Vec<u8> {
    let o = optics();
    let mut frame = vec![0u8; o.pixels()];
    let mut noise = SensorNoise::new(o.pixels(), exposure.noise_std, seed);
    render(&o, exposure, lit, &mut noise, &mut frame).unwrap();
    frame
}

#[test]
fn a_pixel_triangulates_back_to_the_sheet_point_it_shows() {
    let o = optics();
    for (u, w) in [(0.0, 0.1), (0.012, 0.085), (-0.02, 0.12)] {
        let (c, r) = o.project(u, w).unwrap();
        let (u2, w2) = o.triangulate(c, r).unwrap();
        assert!((u - u2).abs() < 1e-12 && (w - w2).abs() < 1e-12, "{u} {w} -> {u2} {w2}");
    }
    // The nominal range is the image's centre; nearer steel is lower in the image.
    let (c, r) = o.project(0.0, 0.1).unwrap();
    assert!((c - 512.0).abs() < 1e-9 && (r - 512.0).abs() < 1e-9);
    assert!(o.project(0.0, 0.09).unwrap().1 > r);
}

#[test]
fn a_rendered_frame_is_the_stripe_over_noise() {
    let frame = shot(plates(0.0, 0.1, 0.0), &Exposure::default(), 1);
    let o = optics();
    let (_, row) = o.project(0.01, 0.1).unwrap();
    let col = o.project(0.01, 0.1).unwrap().0 as usize;
    let on = frame[row as usize * 1024 + col];
    let off = frame[(row as usize + 40) * 1024 + col];
    assert!(on > 150 && off < 50, "stripe {on}, background {off}");
    assert_eq!(frame, shot(plates(0.0, 0.1, 0.0), &Exposure::default(), 1), "seeded");
    assert_ne!(frame, shot(plates(0.0, 0.1, 0.0), &Exposure::default(), 2));
}

#[test]
fn a_frame_of_the_wrong_size_is_refused() {
    let o = optics();
    let mut noise = SensorNoise::new(o.pixels(), 1.0, 0);
    let mut small = vec![0u8; 10];
    assert_eq!(
        render(&o, &Exposure::default(), |_| Some(0.1), &mut noise, &mut small),
        Err(RenderError::FrameSize {
            given: 10,
            needed: 1 << 20
        })
    );
    let mut scratch = DetectScratch::default();
    assert_eq!(
        detect(&o, &Detection::default(), &small, &mut scratch),
        Err(DetectError::FrameSize)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The detector finds a groove placed at a known offset and range, in noise and blur,
    /// to 0.02 mm (published K-TIG seam trackers report ±0.13 mm).
    #[test]
    fn the_detector_measures_a_known_groove(
        centre in -0.012..0.012f64,
        range in 0.085..0.115f64,
        tilt in -0.15..0.15f64,
        seed in 0..1000u64,
    ) {
        let frame = shot(plates(centre, range, tilt), &Exposure::default(), seed);
        let mut scratch = DetectScratch::default();
        let r = detect(&optics(), &Detection::default(), &frame, &mut scratch).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!((r.lateral - centre).abs() < 2e-5, "lateral {} vs {centre}", r.lateral);
        let plate = range + tilt * centre;
        prop_assert!((r.range - plate).abs() < 2e-5, "range {} vs {plate}", r.range);
        prop_assert!((r.tilt - tilt.atan()).abs() < 0.01);
        prop_assert!((r.width - 0.008).abs() < 0.0015, "width {}", r.width);
    }
}

#[test]
fn plain_plate_shows_no_groove() {
    let frame = shot(|_| Some(0.1), &Exposure::default(), 3);
    let mut scratch = DetectScratch::default();
    assert_eq!(
        detect(&optics(), &Detection::default(), &frame, &mut scratch),
        Err(DetectError::NoGroove)
    );
}

#[test]
fn a_groove_off_the_image_edge_is_not_measured() {
    let frame = shot(plates(0.0215, 0.1, 0.0), &Exposure::default(), 4);
    let mut scratch = DetectScratch::default();
    assert_eq!(
        detect(&optics(), &Detection::default(), &frame, &mut scratch),
        Err(DetectError::GrooveAtEdge)
    );
}

#[test]
fn steel_out_of_range_shows_no_stripe() {
    let frame = shot(|_| Some(0.3), &Exposure::default(), 5);
    let mut scratch = DetectScratch::default();
    assert!(matches!(
        detect(&optics(), &Detection::default(), &frame, &mut scratch),
        Err(DetectError::NoStripe(_))
    ));
}

proptest! {
    /// The packed, vectorised scan finds what a compare-and-branch scan finds: each column's
    /// brightest value and its first row.
    #[test]
    fn the_packed_scan_finds_each_columns_first_brightest_row(
        w in 1usize..40,
        h in 1usize..40,
        seed in any::<u64>(),
        levels in 1u16..=256,
    ) {
        // Few levels make ties, which the first row must win.
        let mut x = seed | 1;
        let frame: Vec<u8> = (0..w * h)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x % u64::from(levels)) as u8
            })
            .collect();
        let (mut best, mut expect) = (Vec::new(), Vec::new());
        brightest_rows(&frame, w, &mut best);
        brightest_rows_branching(&frame, w, &mut expect);
        for col in 0..w {
            let first = (0..h).find(|r| frame[r * w + col] == expect[col].0).unwrap();
            prop_assert_eq!(expect[col].1, first);
            prop_assert_eq!(unpack_brightest(best[col]), expect[col]);
        }
    }
}

#[test]
fn the_packed_scan_keeps_the_last_row_a_frame_may_have() {
    let (w, h) = (2, MAX_ROWS);
    let mut frame = vec![0u8; w * h];
    frame[(h - 1) * w + 1] = 9;
    let mut best = Vec::new();
    brightest_rows(&frame, w, &mut best);
    assert_eq!(unpack_brightest(best[0]), (0, 0));
    assert_eq!(unpack_brightest(best[1]), (9, h - 1));
}

/// The stripe's speckle (0.3 px) and 30 spots of spatter a frame.
fn welding_light() -> Exposure {
    Exposure {
        speckle_px: 0.3,
        spatter: 30.0,
        ..Exposure::default()
    }
}

/// What a welding camera sees beside the stripe: speckle moving the lit line's centre by
/// 0.3 px (σ) and 30 spots of spatter a frame, brighter than the stripe. The detector finds the
/// groove to 0.05 mm all the same (speckle alone: 0.015 mm): a spot is some columns'
/// brightest pixels off the stripe, on no run of it, and is dropped. Without that, every one of
/// these 40 frames failed: 30 put the groove 1.7–26.5 mm off, 10 found it at the image's edge.
#[test]
fn speckle_and_spatter_leave_the_groove_where_it_is() {
    let exposure = welding_light();
    let mut worst = (0.0f64, 0.0f64);
    for seed in 0..40u64 {
        let centre = -0.01 + 0.0005 * seed as f64;
        let (range, tilt) = (0.095 + 0.0002 * seed as f64, 0.1 - 0.005 * seed as f64);
        let frame = shot(plates(centre, range, tilt), &exposure, seed);
        let spots = frame.iter().filter(|&&p| p == 255).count();
        assert!(spots > 50, "the frame shows its spatter ({spots} saturated pixels)");
        let r = detect(&optics(), &Detection::default(), &frame, &mut DetectScratch::default()).unwrap();
        worst.0 = worst.0.max((r.lateral - centre).abs());
        worst.1 = worst.1.max((r.range - (range + tilt * centre)).abs());
    }
    assert!(
        worst.0 < 5e-5 && worst.1 < 5e-5,
        "worst lateral {} m, range {} m",
        worst.0,
        worst.1
    );
}

/// Plain plate under spatter (the top of a bead the torch hops): spots beside the stripe make
/// short dips, which are no groove.
#[test]
fn spatter_on_plain_plate_shows_no_groove() {
    let exposure = welding_light();
    for seed in 0..40u64 {
        let frame = shot(|u| Some(0.1 + 0.05 * u), &exposure, seed);
        let r = detect(&optics(), &Detection::default(), &frame, &mut DetectScratch::default());
        assert_eq!(r.err(), Some(DetectError::NoGroove), "seed {seed}");
    }
}
