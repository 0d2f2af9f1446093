//! Tests of the scale-calibration algorithms on real fixtures and synthetic slides.

use orifice::calibrate::*;
use orifice::image_io::to_grey_f32;

fn fixture(name: &str) -> GreyF32 {
    let p = format!("{}/tests/fixtures/real/{name}", env!("CARGO_MANIFEST_DIR"));
    to_grey_f32(&image::open(p).expect("fixture image"))
}

fn to_f32(img: image::GrayImage) -> GreyF32 {
    to_grey_f32(&image::DynamicImage::ImageLuma8(img))
}

fn slide(seed: u64, o: &SlideOptions) -> (GreyF32, SlideTruth) {
    let (img, t) = render_micrometer(seed, o);
    (to_f32(img), t)
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn real_stage_micrometer_cal10() {
    let g = fixture("stage-micrometer-10um-cal10.png");
    let r = measure_micrometer(&g, &MicrometerOptions::default()).expect("micrometer found");
    // Known: 89 ticks = 890 um = 688.33 px -> 773.4 px/mm.
    let e = rel_err(r.px_per_mm, 773.4);
    assert!(
        e < 0.001,
        "px/mm {} vs 773.4 ({:.3} %)",
        r.px_per_mm,
        e * 100.0
    );
    assert_eq!(r.polarity, Polarity::Dark);
    assert!(r.ticks_used >= 80, "ticks used {}", r.ticks_used);
    // Nearly horizontal, slightly tilted (right end higher).
    assert!(
        r.angle_deg > 170.0 || r.angle_deg < 10.0,
        "angle {}",
        r.angle_deg
    );
    assert!(r.px_per_mm_se > 0.0 && r.px_per_mm_se < 0.5);
}

#[test]
fn real_coral_scale_bar() {
    let g = fixture("coral-embryos-500um-bar.jpg");
    let r = measure_scale_bar(&g).expect("scale bar found");
    let ppmm = scale_bar_px_per_mm(&r, 500.0);
    assert!(rel_err(ppmm, 584.0) < 0.01, "px/mm {ppmm} vs 584");
    assert!(
        (r.bar_length_px - 292.0).abs() < 1.0,
        "length {}",
        r.bar_length_px
    );
    assert_eq!(r.polarity, Polarity::Bright);
    assert!(r.endpoints.0 .1 < 300.0, "bar is near the top");
    assert!(r.thickness_px > 2.0 && r.thickness_px < 5.0);
}

#[test]
fn real_micrometer_photo_has_no_embryo_scale() {
    // The coral photo holds no ruled scale.
    let g = fixture("coral-embryos-500um-bar.jpg");
    // Its blobs' edges give spectral peaks, but no candidate period lines up a regular row of
    // ticks: "no scale", not "ambiguous" and not a number.
    match measure_micrometer(&g, &MicrometerOptions::default()) {
        Err(CalibrationError::NoScale { what }) => assert!(
            what.contains("no micrometer scale") && what.contains("no regular row of ticks"),
            "{what}"
        ),
        r => panic!("expected no scale, got {r:?}"),
    }
}

#[test]
fn synthetic_random_slides_accuracy_and_honest_se() {
    let n = 12u32;
    let mut errs = Vec::new();
    let mut within = 0;
    for i in 0..n {
        let o = random_slide_options(7, i);
        let (g, t) = slide(7000 + i as u64, &o);
        let r = measure_micrometer(&g, &MicrometerOptions::default())
            .unwrap_or_else(|e| panic!("slide {i} {o:?}: {e}"));
        let e = r.px_per_mm / t.px_per_mm - 1.0;
        errs.push(e.abs());
        if e.abs() * t.px_per_mm <= 3.0 * r.px_per_mm_se {
            within += 1;
        }
        assert!(
            e.abs() < 0.002,
            "slide {i}: error {:.4} % ({o:?})",
            e * 100.0
        );
        let da = (r.angle_deg - t.angle_deg).rem_euclid(180.0);
        assert!(
            da.min(180.0 - da) < 0.5,
            "slide {i}: angle {} vs {}",
            r.angle_deg,
            t.angle_deg
        );
    }
    errs.sort_by(|a, b| a.total_cmp(b));
    let med = errs[errs.len() / 2];
    assert!(med < 0.0005, "median error {:.4} %", med * 100.0);
    assert!(within >= 11, "only {within}/{n} within 3 se");
}

#[test]
fn never_locks_onto_a_harmonic() {
    // Long ticks every 5 and 10 divisions; sharp narrow ticks with strong
    // harmonics; heavily blurred fine ticks; periods across the range.
    let cases = [
        (4.3, 0.6, 0.2, 100, 0.0),
        (5.0, 1.5, 0.25, 100, 90.0),
        (9.0, 0.6, 0.12, 60, 12.0),
        (16.0, 0.6, 0.1, 40, 3.0),
        (25.0, 0.7, 0.15, 30, 95.0),
        (40.0, 1.0, 0.2, 15, 0.5),
        (57.0, 1.0, 0.2, 10, 8.0),
    ];
    for (k, &(p, blur, wf, div, ang)) in cases.iter().enumerate() {
        let o = SlideOptions {
            width: 900,
            height: 700,
            px_per_division: p,
            angle_deg: ang,
            blur_sigma_px: blur,
            noise_sigma: 0.01,
            divisions: div,
            tick_width_frac: wf,
            clutter: k % 2 == 0,
            ..SlideOptions::default()
        };
        let (g, t) = slide(100 + k as u64, &o);
        let r = measure_micrometer(&g, &MicrometerOptions::default())
            .unwrap_or_else(|e| panic!("case {k} (P={p}): {e}"));
        let ratio = r.px_per_division / t.px_per_division;
        assert!(
            (ratio - 1.0).abs() < 0.002,
            "case {k}: P={p} measured {} (ratio {ratio})",
            r.px_per_division
        );
    }
}

#[test]
fn both_polarities_and_rotations() {
    for (k, &(bright, ang)) in [
        (false, 20.0),
        (true, -20.0),
        (true, 110.0),
        (false, 70.0),
        (true, 0.0),
    ]
    .iter()
    .enumerate()
    {
        let o = SlideOptions {
            px_per_division: 9.5,
            angle_deg: ang,
            bright_ticks: bright,
            divisions: 60,
            clutter: true,
            ..SlideOptions::default()
        };
        let (g, t) = slide(200 + k as u64, &o);
        let r = measure_micrometer(&g, &MicrometerOptions::default())
            .unwrap_or_else(|e| panic!("bright={bright} angle={ang}: {e}"));
        assert_eq!(
            r.polarity,
            if bright {
                Polarity::Bright
            } else {
                Polarity::Dark
            }
        );
        assert!(rel_err(r.px_per_mm, t.px_per_mm) < 0.001);
        let da = (r.angle_deg - t.angle_deg).rem_euclid(180.0);
        assert!(
            da.min(180.0 - da) < 0.3,
            "angle {} vs {}",
            r.angle_deg,
            t.angle_deg
        );
        assert!(r.ticks.iter().filter(|t| t.used).count() == r.ticks_used);
    }
}

#[test]
fn tick_overlay_positions_match_truth_spacing() {
    let o = SlideOptions {
        px_per_division: 12.0,
        angle_deg: 15.0,
        divisions: 40,
        ..SlideOptions::default()
    };
    let (g, _) = slide(300, &o);
    let r = measure_micrometer(&g, &MicrometerOptions::default()).unwrap();
    let used: Vec<_> = r.ticks.iter().filter(|t| t.used).collect();
    for w in used.windows(2) {
        let d = ((w[1].centre.0 - w[0].centre.0).powi(2) + (w[1].centre.1 - w[0].centre.1).powi(2))
            .sqrt();
        let n = (w[1].index - w[0].index) as f64;
        assert!((d / n - 12.0).abs() < 0.2, "tick spacing {d} over {n}");
    }
    assert!(used.len() >= 40);
}

fn is_no_scale<T: std::fmt::Debug>(r: &Result<T, CalibrationError>) -> bool {
    matches!(
        r,
        Err(CalibrationError::NoScale { .. }) | Err(CalibrationError::BadImage(_))
    )
}

#[test]
fn no_scale_blank_noise_text() {
    let opts = MicrometerOptions::default();
    // Blank.
    let blank = GreyF32::from_pixel(400, 300, image::Luma([0.7]));
    let r = measure_micrometer(&blank, &opts);
    assert!(is_no_scale(&r), "{r:?}");
    assert!(r.unwrap_err().to_string().contains("no scale found"));
    // Pure noise.
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
    let noise = GreyF32::from_fn(500, 400, |_, _| {
        image::Luma([0.5 + rng.random_range(-0.2f32..0.2)])
    });
    let r = measure_micrometer(&noise, &opts);
    assert!(is_no_scale(&r), "{r:?}");
    // Text, annotation bar and dust only: a slide with no ticks.
    let o = SlideOptions {
        divisions: 1,
        px_per_division: 0.5,
        clutter: true,
        ..SlideOptions::default()
    };
    for seed in 0..3 {
        let (g, _) = slide(400 + seed, &o);
        let r = measure_micrometer(&g, &opts);
        assert!(r.is_err(), "text-only slide gave {r:?}");
    }
}

#[test]
fn too_few_ticks_is_an_error_listing_candidates() {
    let o = SlideOptions {
        px_per_division: 20.0,
        divisions: 4,
        ..SlideOptions::default()
    };
    let (g, _) = slide(500, &o);
    match measure_micrometer(&g, &MicrometerOptions::default()) {
        Err(CalibrationError::Ambiguous { candidates, .. }) => assert!(!candidates.is_empty()),
        Err(CalibrationError::NoScale { .. }) => {}
        other => panic!("expected an error, got {other:?}"),
    }
}

/// What a degenerate input may give: an error, or a scale that is at least a number (finite,
/// positive, with a finite standard error), never NaN or ∞ dressed as a result.
fn assert_error_or_finite(g: &GreyF32, opts: &MicrometerOptions, what: &str) {
    if let Ok(m) = measure_micrometer(g, opts) {
        assert!(
            m.px_per_mm.is_finite() && m.px_per_mm > 0.0 && m.px_per_mm_se.is_finite(),
            "{what}: micrometer gave {} ± {} px/mm",
            m.px_per_mm,
            m.px_per_mm_se
        );
    }
    if let Ok(b) = measure_scale_bar(g) {
        assert!(
            b.bar_length_px.is_finite() && b.bar_length_px > 0.0 && b.bar_length_se_px.is_finite(),
            "{what}: scale bar gave {} ± {} px",
            b.bar_length_px,
            b.bar_length_se_px
        );
    }
}

#[test]
fn degenerate_inputs_give_errors_or_finite_scales() {
    let opts = MicrometerOptions::default();
    for (w, h) in [
        (1, 1),
        (2, 3),
        (15, 15),
        (16, 16),
        (17, 400),
        (400, 17),
        (64, 64),
    ] {
        for v in [0.0f32, 1.0, 0.5] {
            let g = GreyF32::from_pixel(w, h, image::Luma([v]));
            assert!(measure_micrometer(&g, &opts).is_err());
            assert!(measure_scale_bar(&g).is_err());
        }
        let g = GreyF32::from_fn(w, h, |x, y| {
            image::Luma([((x * 7 + y * 13) % 5) as f32 / 4.0])
        });
        assert_error_or_finite(&g, &opts, &format!("{w}×{h} pattern"));
    }
    let extreme = GreyF32::from_fn(200, 150, |x, y| {
        image::Luma([match (x + y) % 4 {
            0 => f32::MAX,
            1 => -f32::MAX,
            2 => f32::INFINITY,
            _ => f32::NAN,
        }])
    });
    assert_error_or_finite(&extreme, &opts, "±MAX, ∞ and NaN");
    let stripes = GreyF32::from_fn(300, 200, |x, _| {
        image::Luma([if x % 2 == 0 { 1e9 } else { -1e9 }])
    });
    assert_error_or_finite(&stripes, &opts, "±1e9 stripes");
    let bad = MicrometerOptions {
        division_um: 0.0,
        ..opts
    };
    assert!(measure_micrometer(&stripes, &bad).is_err());
    let bad = MicrometerOptions {
        min_px_per_division: 50.0,
        max_px_per_division: 10.0,
        ..opts
    };
    assert!(measure_micrometer(&stripes, &bad).is_err());
}

#[test]
fn scale_bar_synthetic_lengths_polarities_tilt() {
    for (k, &(len, thick, ang, bright)) in [
        (292.0, 3.0, 0.0, true),
        (100.4, 4.0, 0.0, false),
        (57.3, 2.5, 0.0, true),
        (200.7, 6.0, 1.5, false),
        (150.2, 3.0, 90.0, true),
    ]
    .iter()
    .enumerate()
    {
        let (img, t) = render_scale_bar_frame(k as u64, len, thick, ang, bright);
        let r = measure_scale_bar(&to_f32(img)).unwrap_or_else(|e| panic!("bar {len}: {e}"));
        assert!(
            (r.bar_length_px - t.bar_length_px).abs() < 0.3,
            "bar {len}: measured {}",
            r.bar_length_px
        );
        assert!(
            (r.thickness_px - thick).abs() < 0.6,
            "thickness {} vs {thick}",
            r.thickness_px
        );
        assert_eq!(
            r.polarity,
            if bright {
                Polarity::Bright
            } else {
                Polarity::Dark
            }
        );
        let ppmm = scale_bar_px_per_mm(&r, 100.0);
        assert!(rel_err(ppmm, len * 10.0) < 0.003);
    }
}

#[test]
fn scale_bar_shorter_than_20px_is_an_error() {
    let (img, _) = render_scale_bar_frame(9, 15.0, 3.0, 0.0, true);
    let r = measure_scale_bar(&to_f32(img));
    assert!(r.is_err(), "{r:?}");
}

#[test]
fn scale_bar_two_equal_bars_is_ambiguous() {
    let mut g = GreyF32::from_pixel(400, 300, image::Luma([0.05]));
    for (y0, x0) in [(50u32, 40u32), (240, 220)] {
        for y in y0..y0 + 4 {
            for x in x0..x0 + 120 {
                g.put_pixel(x, y, image::Luma([0.95]));
            }
        }
    }
    match measure_scale_bar(&g) {
        Err(CalibrationError::Ambiguous { candidates, .. }) => assert!(candidates.len() >= 2),
        other => panic!("expected ambiguity, got {other:?}"),
    }
}

#[test]
fn scale_bar_none_in_blob_image() {
    let mut g = GreyF32::from_pixel(300, 300, image::Luma([0.05]));
    for (cx, cy, r) in [(80.0, 80.0, 40.0), (200.0, 180.0, 60.0)] {
        for y in 0..300 {
            for x in 0..300 {
                let d: f64 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                if d < r {
                    g.put_pixel(x, y, image::Luma([0.8]));
                }
            }
        }
    }
    assert!(matches!(
        measure_scale_bar(&g),
        Err(CalibrationError::NoScale { .. })
    ));
}

#[test]
fn unresolved_fine_divisions_never_report_the_long_tick_spacing() {
    // Divisions blurred beyond resolution: only the long ticks every 5 are
    // visible. The answer must be an error, never 5x the division.
    for (k, &(p, blur, ang)) in [(4.48, 1.94, 121.9), (4.1, 1.8, 46.7), (4.26, 1.77, 15.0)]
        .iter()
        .enumerate()
    {
        let o = SlideOptions {
            width: 950,
            height: 700,
            px_per_division: p,
            angle_deg: ang,
            blur_sigma_px: blur,
            noise_sigma: 0.02,
            bright_ticks: k % 2 == 0,
            divisions: 100,
            clutter: true,
            ..SlideOptions::default()
        };
        let (g, t) = slide(600 + k as u64, &o);
        if let Ok(r) = measure_micrometer(&g, &MicrometerOptions::default()) {
            assert!(
                rel_err(r.px_per_division, t.px_per_division) < 0.005,
                "case {k}: reported {} px/division for {p}",
                r.px_per_division
            );
        }
    }
}

#[test]
fn missing_and_displaced_ticks_are_rejected() {
    let o = SlideOptions {
        width: 800,
        height: 600,
        px_per_division: 8.0,
        angle_deg: 0.0,
        blur_sigma_px: 0.8,
        divisions: 80,
        ..SlideOptions::default()
    };
    let (mut g, t) = slide(700, &o);
    // Tick n sits at x = 79.5 + 8 n. Erase tick 20; replace tick 40 by a mark
    // displaced by 0.2 division.
    let h = g.height();
    for y in 0..h {
        let bg = g.get_pixel(255, y)[0].max(g.get_pixel(395, y)[0]);
        for x in 237..=242 {
            g.put_pixel(x, y, image::Luma([bg]));
        }
        for x in 397..=402 {
            g.put_pixel(x, y, image::Luma([bg]));
        }
        for x in 401..=402 {
            let v = g.get_pixel(x, y)[0];
            g.put_pixel(x, y, image::Luma([v * 0.3]));
        }
    }
    let r = measure_micrometer(&g, &MicrometerOptions::default()).expect("scale");
    assert!(
        rel_err(r.px_per_mm, t.px_per_mm) < 0.0005,
        "{} vs {}",
        r.px_per_mm,
        t.px_per_mm
    );
    assert!(r.ticks_missing >= 1, "missing {}", r.ticks_missing);
    assert!(r.ticks_rejected >= 1, "rejected {}", r.ticks_rejected);
    assert!((76..=79).contains(&r.ticks_used), "used {}", r.ticks_used);
}

#[test]
fn random_small_images_give_errors_or_finite_scales() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    for _ in 0..60 {
        let w = rng.random_range(1..120u32);
        let h = rng.random_range(1..120u32);
        let period = rng.random_range(2.0..30.0f32);
        let mode = rng.random_range(0..3u32);
        let g = GreyF32::from_fn(w, h, |x, y| {
            let v = match mode {
                0 => rng.random_range(0.0..1.0f32),
                1 => ((x as f32 / period).fract() < 0.3) as u8 as f32,
                _ => ((x as f32 + y as f32) / period).sin() * 1e6,
            };
            image::Luma([v])
        });
        let what = format!("{w}×{h}, mode {mode}, period {period}");
        assert_error_or_finite(&g, &MicrometerOptions::default(), &what);
    }
}
