//! The rim stage on frames orifice's own generator did not make: torn (lobed) rims, flaps, a
//! hole that fills its crop, small holes and real pores (`tests/fixtures/validation/`, with
//! their sources and what each pins). Each failed before the whole-rim stage. The standard
//! errors are checked here too, against a truth orifice did not make.

use orifice::batch::MeasureConfig;
use orifice::validation::{evaluate_set, SetReport};
use orifice::Status;
use std::path::Path;

fn set(name: &str) -> SetReport {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/validation")
        .join(name);
    evaluate_set(&dir, &MeasureConfig::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .0
}

/// Every frame of the set measured `ok` within `tolerance_pct` of its true area, and within
/// three of its own standard errors.
fn assert_within(name: &str, tolerance_pct: f64) -> orifice::accuracy::AccuracyReport {
    let SetReport::Frames(report) = set(name) else {
        panic!("{name} has ellipse truth");
    };
    assert!(!report.frames.is_empty(), "{name}: no frames to check");
    for f in &report.frames {
        assert_eq!(f.status, Status::Ok, "{name} {}: {f:?}", f.file);
        let err = f.area_error_pct.expect("measured");
        assert!(
            err.abs() <= tolerance_pct,
            "{name} {}: area error {err:+.3} %",
            f.file
        );
        let se = f.area_se_pct.expect("a measured row has a standard error");
        assert!(
            err.abs() <= 3.0 * se,
            "{name} {}: area error {err:+.3} % against a standard error of {se:.3} %",
            f.file
        );
        assert!(f.center_error_px.unwrap() < 1.0, "{name} {}: {f:?}", f.file);
    }
    report
}

#[test]
fn large_holes_with_lobed_rims_are_measured_whole_and_honestly() {
    let standard = assert_within("standard", 0.5);
    let hard = assert_within("hard", 2.0);
    // The standard errors on frames orifice's generator did not make: the truth lies within
    // ±1.96 SE of nearly every frame (23 of these 24 at the time of writing)…
    let frames: Vec<_> = standard.frames.into_iter().chain(hard.frames).collect();
    let coverage = orifice::accuracy::coverage(&frames);
    assert!(coverage >= 0.85, "coverage {coverage:.2}: {frames:#?}");
    // …without inflating them to get there (the median |error| is 0.1 %).
    let mut se: Vec<f64> = frames.iter().filter_map(|f| f.area_se_pct).collect();
    se.sort_by(f64::total_cmp);
    assert!(
        se[se.len() / 2] <= 0.25,
        "median SE {:.3} %",
        se[se.len() / 2]
    );
}

#[test]
fn a_hole_filling_its_crop_is_the_hole_not_a_region_inside_it() {
    assert_within("tight", 0.5);
}

#[test]
fn small_holes_are_measured_whole() {
    assert_within("small", 2.0);
}

#[test]
fn real_pores_are_their_openings() {
    let SetReport::Masks(report) = set("pores") else {
        panic!("pores have mask truth");
    };
    assert_eq!(report.measured, report.crops, "{report:?}");
    assert_eq!(report.inside_region, 0, "{report:?}");
    // Pores 15–25 px in radius cannot be measured to 1 % (the edge's position alone is worth
    // 0.8 % at r = 20 px), so most are `review` at the default --max-area-se-pct.
    // The opening lies inside the annotated outline (10–15 % smaller), and every crop's
    // opening is found at the same edge: no ratio strays far from the others.
    assert!(!report.ratios.is_empty(), "no crops to check: {report:?}");
    let median = report.median_ratio();
    for (file, ratio) in &report.ratios {
        assert!((0.75..=1.0).contains(ratio), "{file}: {ratio:.3}");
        assert!(
            (ratio / median - 1.0).abs() < 0.1,
            "{file}: {ratio:.3} against {median:.3}"
        );
    }
}
