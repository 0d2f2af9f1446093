//! The rim stage on frames orifice's own generator did not make: a torn (lobed) rim, a flap, a
//! hole that fills its crop, small holes and real pores (`tests/fixtures/validation/`, with
//! their sources and what each pins). Each failed before the whole-rim stage.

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

/// Every frame of the set measured `ok` within `tolerance_pct` of its true area.
fn assert_within(name: &str, tolerance_pct: f64) {
    let SetReport::Frames(report) = set(name) else {
        panic!("{name} has ellipse truth");
    };
    for f in &report.frames {
        assert_eq!(f.status, Status::Ok, "{name} {}: {f:?}", f.file);
        let err = f.area_error_pct.expect("measured");
        assert!(
            err.abs() <= tolerance_pct,
            "{name} {}: area error {err:+.3} %",
            f.file
        );
        assert!(f.center_error_px.unwrap() < 1.0, "{name} {}: {f:?}", f.file);
    }
}

#[test]
fn a_large_hole_with_a_lobed_rim_is_measured_whole() {
    assert_within("standard", 0.5);
}

#[test]
fn a_flap_over_a_lobed_rim_is_left_out() {
    assert_within("hard", 2.0);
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
    // The opening lies inside the annotated outline (10–15 % smaller), and every crop's
    // opening is found at the same edge: no ratio strays far from the others.
    let median = report.median_ratio();
    for (file, ratio) in &report.ratios {
        assert!((0.75..=1.0).contains(ratio), "{file}: {ratio:.3}");
        assert!(
            (ratio / median - 1.0).abs() < 0.1,
            "{file}: {ratio:.3} against {median:.3}"
        );
    }
}
