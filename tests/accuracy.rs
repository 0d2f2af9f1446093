//! Accuracy against exact ground truth: fixed-seed synthetic frames from `orifice synth`,
//! measured through the same decode-and-measure path as files. The full benchmark (≥ 40 frames
//! per kind, 1280×960 to 2048×1536) is `cargo bench --bench accuracy`; these sets are small
//! enough for CI and hold the targets with the same thresholds.

use orifice::accuracy::cracks::evaluate_cracks;
use orifice::accuracy::{evaluate, measure_synthetic_frame, AccuracyReport};
use orifice::batch::MeasureConfig;
use orifice::stats::median;
use orifice::synth::SynthOptions;
use orifice::Status;

fn run(seed: u64, count: u32, synth: &SynthOptions, cfg: &MeasureConfig) -> AccuracyReport {
    let (truth, measured): (Vec<_>, Vec<_>) = (0..count)
        .map(|i| measure_synthetic_frame(seed, i, synth, cfg))
        .unzip();
    let report = evaluate(&truth, &measured);
    eprintln!("{}", report.summary.to_text(&format!("seed {seed}")));
    report
}

fn small(hard: bool, bright_hole: bool) -> SynthOptions {
    SynthOptions {
        hard,
        bright_hole,
        width: Some(1280),
        height: Some(960),
        ..Default::default()
    }
}

#[test]
fn standard_frames_meet_the_accuracy_targets() {
    let r = run(101, 8, &small(false, false), &MeasureConfig::default());
    let s = &r.summary;
    assert_eq!(s.measured, 8, "clean frames stay ok: {:#?}", r.frames);
    assert!(s.median_abs_area_error_pct <= 0.07, "{s:?}");
    assert!(s.p90_abs_area_error_pct <= 0.25, "{s:?}");
    assert!(s.max_abs_area_error_pct <= 1.0, "{s:?}");
    assert!(s.max_center_error_px <= 0.5, "{s:?}");
}

#[test]
fn cracks_are_found_with_their_lengths_and_leave_the_hole_alone() {
    // The crack search against synth's drawn cracks and their truth (start, tip, length), on
    // frames that also carry furrows, hairs and wrinkles that are not cracks.
    let synth = small(false, false);
    let (truth, measured): (Vec<_>, Vec<_>) = (0..8)
        .map(|i| measure_synthetic_frame(2026, i, &synth, &MeasureConfig::default()))
        .unzip();
    let report = evaluate(&truth, &measured);
    let c = evaluate_cracks(&truth, &measured, &report.frames);
    eprintln!("{}", c.to_text("seed 2026"));
    assert_eq!(c.searched, 8, "{c:?}");
    assert!(c.true_cracks >= 10, "the frames hold cracks to find: {c:?}");
    assert!(c.found as f64 >= 0.9 * c.true_cracks as f64, "{c:?}");
    assert!(c.false_cracks <= 1, "{c:?}");
    // synth's wedges fade into the noise before their drawn tip (the benchmark's 40 standard
    // frames: a median of 4.7 %; these 8: 5.4 %).
    assert!(median(&c.length_error_pct) <= 8.0, "{c:?}");
    let spans: Vec<f64> = c.span_error_pct.iter().map(|e| e.abs()).collect();
    assert!(median(&spans) <= 2.0, "{c:?}");
    // Cracks do not pull the ellipse outwards (these 8: a median of 0.064 %).
    assert!(
        report.summary.median_abs_area_error_pct <= 0.1,
        "{:?}",
        report.summary
    );
}

#[test]
fn hard_frames_are_measured_or_flagged_never_silently_wrong() {
    // Full-size frames (1280×960 to 2048×1536) of the benchmark's seed: its frame 12 has a flap
    // whose outer edge once pulled the fit 5 px off.
    let synth = SynthOptions {
        hard: true,
        ..Default::default()
    };
    let r = run(2026, 16, &synth, &MeasureConfig::default());
    let s = &r.summary;
    assert!(s.within_2pct >= 0.9, "{s:?}");
    assert!(s.within_1pct >= 0.9, "{s:?}");
    assert_eq!(s.wrong_object, 0, "{:#?}", r.frames);
    assert_eq!(s.ok_beyond_2pct, 0, "{:#?}", r.frames);
    assert_eq!(s.review, 0, "{:#?}", r.frames);
    // The standard errors are honest: the truth lies within ±1.96 SE of nearly every frame
    // (the benchmark's 80 standard and hard frames: 96 %), and they are not inflated to get
    // there (its median: 0.09 %).
    assert!(s.coverage_1_96 >= 0.85, "{:#?}", r.frames);
    assert!(s.median_area_se_pct <= 0.2, "{s:?}");
}

#[test]
fn bright_holes_on_dark_fields_are_found_with_automatic_polarity() {
    let r = run(303, 4, &small(false, true), &MeasureConfig::default());
    let s = &r.summary;
    assert_eq!(s.measured, 4, "{:#?}", r.frames);
    assert!(s.median_abs_area_error_pct <= 0.25, "{s:?}");
    assert!(s.max_center_error_px <= 0.5, "{s:?}");
}

#[test]
fn a_hole_is_found_without_a_scale_too() {
    // Without a scale there is no size prior: the hole must still win over pores and follicles.
    // Frame 31 of the benchmark's hard set once gave `no_hole` without a scale: the shaded
    // hole's inner grey level won, and its rim could not be confirmed.
    let full_size_hard = SynthOptions {
        hard: true,
        ..Default::default()
    };
    let cases = [
        (404, 0, small(true, false)),
        (404, 1, small(true, false)),
        (404, 2, small(true, false)),
        (2026, 31, full_size_hard),
    ];
    for (seed, i, synth) in cases {
        let (truth, _) = measure_synthetic_frame(seed, i, &synth, &MeasureConfig::default());
        let (jpeg, _) = orifice::synth::render_jpeg(seed, i, &synth);
        let img = orifice::image_io::decode_grey(&jpeg, u64::MAX).unwrap();
        let (row, _) =
            orifice::batch::measure_image(&img, "f", None, None, &MeasureConfig::default());
        assert_eq!(row.status, Status::Ok, "{row:?}");
        assert!(row.area_mm2.is_none());
        let err = (row.r1_px.unwrap() * row.r2_px.unwrap())
            / (truth.r1_px.unwrap() * truth.r2_px.unwrap())
            - 1.0;
        assert!(err.abs() < 0.02, "frame {i}: area error {err}");
    }
}

#[test]
fn skin_without_a_hole_is_no_hole() {
    // Strips of synthetic frames beside the hole: pores, follicles, wrinkles, hairs, dark
    // corners, but no hole. Reporting one there would be a made-up measurement.
    let mut strips = 0;
    for (i, hard) in [(0, false), (1, true), (2, false), (3, true), (4, true)] {
        let synth = small(hard, false);
        let (frame, truth) = orifice::synth::render_frame(505, i, &synth);
        let (w, h) = frame.dimensions();
        let e = truth.ellipse;
        let (hx, hy) = e.half_extents();
        let margin = 20.0;
        let boxes = [
            (0.0, 0.0, e.center_x_px - hx - margin, h as f64),
            (e.center_x_px + hx + margin, 0.0, w as f64, h as f64),
            (0.0, 0.0, w as f64, e.center_y_px - hy - margin),
            (0.0, e.center_y_px + hy + margin, w as f64, h as f64),
        ];
        for (x0, y0, x1, y1) in boxes {
            if x1 - x0 < 150.0 || y1 - y0 < 150.0 {
                continue;
            }
            let crop = image::imageops::crop_imm(
                &frame,
                x0 as u32,
                y0 as u32,
                (x1 - x0) as u32,
                (y1 - y0) as u32,
            )
            .to_image();
            let img = orifice::image_io::Grey::U8(image::DynamicImage::ImageRgb8(crop).to_luma8());
            for scale in [
                None,
                Some(orifice::calibrate::Scale::exact(truth.px_per_mm)),
            ] {
                let (row, _) = orifice::batch::measure_image(
                    &img,
                    "strip",
                    None,
                    scale,
                    &MeasureConfig::default(),
                );
                assert_eq!(
                    row.status,
                    Status::NoHole,
                    "frame {i} strip {x0},{y0}: {row:?}"
                );
            }
            strips += 1;
        }
    }
    assert!(strips >= 4, "only {strips} strips were tested");
}

#[test]
fn a_real_dark_field_photo_gives_a_flagged_bright_object() {
    // Coral embryos under dark-field light (tests/fixtures/real): bright, ragged, roughly
    // elliptical blobs, a real-texture stand-in for bright orifices. There is no hole truth,
    // so this asserts honest behaviour: one embryo measured, flagged as one of several, with a
    // ragged-rim residual, and an ellipse of embryo size (about 170–200 px semi-axes).
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/real/coral-embryos-500um-bar.jpg"
    );
    let img = orifice::image_io::decode_grey(&std::fs::read(path).unwrap(), u64::MAX).unwrap();
    let (row, fit) =
        orifice::batch::measure_image(&img, "coral", None, None, &MeasureConfig::default());
    // Which embryo is "the hole" is for a person to say: a second one's rim is confirmed with
    // nearly as much evidence, so the row is `review`, and says where the rival is.
    assert_eq!(row.status, Status::Review, "{row:?}");
    assert!(row.message.contains("another hole at"), "{row:?}");
    let flags = row.flag_list();
    assert!(flags.contains(&"multiple_candidates"), "{flags:?}");
    assert!(flags.contains(&"high_residual"), "{flags:?}");
    let fit = fit.unwrap();
    let rival = fit.rival.expect("the rival is kept for the overlay");
    let d = (rival.ellipse.center_x_px - fit.ellipse.center_x_px)
        .hypot(rival.ellipse.center_y_px - fit.ellipse.center_y_px);
    assert!(
        d > fit.ellipse.r1_px,
        "the rival is another embryo: {rival:?}"
    );
    let e = fit.ellipse;
    assert!(
        (120.0..260.0).contains(&e.r1_px) && (120.0..260.0).contains(&e.r2_px),
        "{e:?}"
    );
}

/// Smears the rim of `e` where its polar angle about the centre is in [0, `span_rad`): within
/// ±`half_px` of it the frame becomes a ramp between the levels either side, so no edge is left
/// there, as under an out-of-focus flap.
fn smear_rim(img: &mut image::GrayImage, e: &orifice::Ellipse, span_rad: f64, half_px: f64) {
    let in_arc = |x: f64, y: f64| {
        let a = (y - e.center_y_px).atan2(x - e.center_x_px);
        a.rem_euclid(std::f64::consts::TAU) < span_rad
    };
    let level = |lo: f64, hi: f64| {
        let mut v: Vec<u8> = img
            .enumerate_pixels()
            .filter(|(x, y, _)| {
                let (x, y) = (*x as f64, *y as f64);
                let d = e.signed_distance(x, y);
                in_arc(x, y) && (lo..hi).contains(&d)
            })
            .map(|(_, _, p)| p[0])
            .collect();
        v.sort_unstable();
        f64::from(v[v.len() / 2])
    };
    let inner = level(-half_px - 6.0, -half_px);
    let outer = level(half_px, half_px + 6.0);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let (x, y) = (x as f64, y as f64);
        let d = e.signed_distance(x, y);
        if in_arc(x, y) && d.abs() < half_px {
            let f = (d + half_px) / (2.0 * half_px);
            p[0] = (inner + f * (outer - inner)).round() as u8;
        }
    }
}

#[test]
fn a_hidden_rim_is_less_certain_and_goes_to_review() {
    // A torn (lobed) rim: where it is hidden its lobes are unknown, so the fit of the rest is
    // less certain. (An exact ellipse's half determines the whole nearly as well.)
    let synth = SynthOptions {
        irregular: true,
        ..small(false, false)
    };
    let (jpeg, truth) = orifice::synth::render_jpeg(101, 1, &synth);
    let orifice::image_io::Grey::U8(mut img) =
        orifice::image_io::decode_grey(&jpeg, u64::MAX).unwrap()
    else {
        panic!("synth frames are 8-bit");
    };
    let scale = Some(orifice::calibrate::Scale::exact(truth.px_per_mm));
    let cfg = MeasureConfig::default();
    let measure = |img: &image::GrayImage| {
        let grey = orifice::image_io::Grey::U8(img.clone());
        orifice::batch::measure_image(&grey, "f", None, scale, &cfg).0
    };
    let whole = measure(&img);
    assert_eq!(whole.status, Status::Ok, "{whole:?}");
    // Nearly half the rim (160° of 360°) without an edge.
    smear_rim(&mut img, &truth.ellipse, 160f64.to_radians(), 25.0);
    let hidden = measure(&img);
    assert_eq!(hidden.status, Status::Review, "{hidden:?}");
    assert!(hidden.message.contains("extrapolated"), "{hidden:?}");
    assert!(hidden.rim_coverage.unwrap() < 0.7, "{hidden:?}");
    let (se_whole, se_hidden) = (whole.area_se_mm2.unwrap(), hidden.area_se_mm2.unwrap());
    assert!(
        se_hidden > 1.5 * se_whole,
        "SE {se_hidden} mm² hidden against {se_whole} mm² whole"
    );
    eprintln!("area SE whole {se_whole:.5} mm², hidden {se_hidden:.5} mm²");
    // The extrapolated ellipse is still the hole, within its larger uncertainty.
    let err_mm2 = hidden.area_mm2.unwrap() - truth.to_measurement().area_mm2.unwrap();
    assert!(
        err_mm2.abs() < 4.0 * se_hidden,
        "error {err_mm2} mm², SE {se_hidden} mm²"
    );
}

#[test]
fn a_flaps_outline_taken_for_rim_widens_the_uncertainty_to_review() {
    // Two frames of the benchmark's irregular hard set (seed 2026) whose flap, lying over the
    // rim, meets the tissue 10–17 px outside the true rim in a step about half as deep as the
    // hole's. Taken for rim, it pulled the ellipse 3.5 % and 2.1 % too large with an area SE of
    // 0.3 % and 0.7 %: `ok`, and wrong. Read again without that arc, the rim differs or is less
    // certain through the gap, and the SE says so.
    let synth = SynthOptions {
        hard: true,
        irregular: true,
        ..Default::default()
    };
    for i in [13, 21] {
        let (truth, m) = measure_synthetic_frame(2026, i, &synth, &MeasureConfig::default());
        let (area, true_area) = (m.area_mm2.unwrap(), truth.area_mm2.unwrap());
        let se = m.area_se_mm2.unwrap();
        eprintln!(
            "frame {i}: {:?}, area error {:+.2} %, SE {:.2} %",
            m.status,
            100.0 * (area / true_area - 1.0),
            100.0 * se / area
        );
        assert_eq!(m.status, Status::Review, "frame {i}: {m:?}");
        assert!(m.message.contains("shallower step"), "frame {i}: {m:?}");
        assert!((area - true_area).abs() < 3.0 * se, "frame {i}: {m:?}");
    }
}
