//! Finding the insertion hole in a frame and measuring its rim.
//!
//! The pipeline, each step in its own module:
//! 1. [`background`]: block-average the frame to a few hundred pixels and divide out a robust
//!    polynomial model of the illumination and vignetting;
//! 2. [`candidates`]: threshold the contrast at several levels, open away thin structures, and
//!    score every blob for shape, contrast, size and distance from the border; the winner's
//!    outline gives a robust first ellipse;
//! 3. [`rim`]: at full resolution, locate the rim to sub-pixel precision along the normals of
//!    that ellipse, twice, each time refitting robustly (RANSAC, then the geometric fit on the
//!    inliers) so that hairs, flaps, cracks and highlights on the rim are rejected.

pub mod background;
pub mod candidates;
pub mod labelling;
pub mod morphology;
pub mod rim;

use crate::ellipse::{fit_robust, fit_robust_from, Ellipse, RobustOptions};
#[cfg(test)]
use crate::image_io::GrayF32;
use crate::image_io::{Grey, GreyImage, GreyPixel};
use std::fmt;

/// Which way the hole differs from the tissue around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// Try both and keep the more convincing hole.
    #[default]
    Auto,
    /// A dark hole on brighter tissue (bright-field light, the usual case).
    Dark,
    /// A bright hole on darker tissue (dark-field light).
    Bright,
}

impl fmt::Display for Polarity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Polarity::Auto => "auto",
            Polarity::Dark => "dark",
            Polarity::Bright => "bright",
        })
    }
}

/// A rectangle of the frame in pixels: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Roi {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub w: u32,
    /// Height.
    pub h: u32,
}

/// How to look for the hole.
#[derive(Debug, Clone, Default)]
pub struct SegmentOptions {
    /// Hole polarity.
    pub polarity: Polarity,
    /// Restrict the search to this rectangle.
    pub roi: Option<Roi>,
    /// Expected equivalent radius √(r1·r2) of a hole (px): the size prior, known only when the
    /// scale is.
    pub expected_radius_px: Option<f64>,
}

/// A quality warning attached to a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flag {
    /// The fitted ellipse reaches outside the searched area.
    TouchesBorder,
    /// The hole is more than half as bright as the tissue (or, bright holes, less than twice).
    LowContrast,
    /// Accepted rim points cover less than [`PARTIAL_RIM_COVERAGE`] of the perimeter.
    PartialRim,
    /// Another, distinct region was nearly as convincing a hole.
    MultipleCandidates,
    /// The rim points scatter more than [`HIGH_RESIDUAL_PX`] about the ellipse.
    HighResidual,
    /// With a scale: the hole's size is far from what the needle makes.
    ImplausibleSize,
}

/// Below this rim coverage a measurement is flagged `partial_rim`.
pub const PARTIAL_RIM_COVERAGE: f64 = 0.8;
/// Below this rim coverage no hole is reported.
pub const MIN_RIM_COVERAGE: f64 = 0.35;
/// With a scale, a hole whose equivalent radius is outside this range of multiples of the
/// expected one is flagged `implausible_size`.
pub const PLAUSIBLE_SIZE_RATIO: (f64, f64) = (0.33, 3.0);
/// Above this RMS residual (px) a measurement is flagged `high_residual`.
pub const HIGH_RESIDUAL_PX: f64 = 1.0;

impl Flag {
    /// The name written in the `flags` column.
    pub fn as_str(self) -> &'static str {
        match self {
            Flag::TouchesBorder => "touches_border",
            Flag::LowContrast => "low_contrast",
            Flag::PartialRim => "partial_rim",
            Flag::MultipleCandidates => "multiple_candidates",
            Flag::HighResidual => "high_residual",
            Flag::ImplausibleSize => "implausible_size",
        }
    }
}

/// Join flags for the `flags` column.
pub fn join_flags(flags: &[Flag]) -> String {
    flags
        .iter()
        .map(|f| f.as_str())
        .collect::<Vec<_>>()
        .join(";")
}

/// A rim point with the robust fit's verdict on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassifiedRimPoint {
    /// The located point.
    pub point: rim::RimPoint,
    /// Whether the final fit used it.
    pub accepted: bool,
}

/// A measured hole.
#[derive(Debug, Clone)]
pub struct HoleFit {
    /// The fitted rim ellipse (full-frame pixels).
    pub ellipse: Ellipse,
    /// RMS orthogonal distance of the accepted rim points (px).
    pub fit_rms_px: f64,
    /// Fraction of the perimeter supported by accepted rim points.
    pub rim_coverage: f64,
    /// Quality warnings, sorted.
    pub flags: Vec<Flag>,
    /// The polarity the hole was found with.
    pub polarity: Polarity,
    /// The last pass's rim points, accepted and rejected (for overlays).
    pub rim: Vec<ClassifiedRimPoint>,
}

/// The outcome of looking for a hole.
#[derive(Debug, Clone)]
pub enum Detection {
    /// A hole was measured.
    Found(HoleFit),
    /// No plausible hole; the reason is for the `message` column.
    NoHole(String),
}

/// Candidates scoring below this (the product of shape, contrast, size and border scores, each
/// in [0, 1]) are not holes.
const MIN_CANDIDATE_SCORE: f64 = 0.1;

/// Candidates tried, best first, before reporting no hole.
const MAX_REFINE_ATTEMPTS: usize = 4;

/// Perimeter (px) per normal of the first, guiding rim pass.
const GUIDE_SPACING_PX: f64 = 6.0;
/// Perimeter (px) per normal of the final rim pass.
pub const RIM_SPACING_PX: f64 = 3.0;

/// Longer side of the reduced working image (px).
pub const REDUCED_SIZE: u32 = 192;

/// The rectangle a search covers: the ROI clamped to the frame, or the whole frame; an error
/// when less than 16×16 px would remain. Every backend searches the same area.
pub fn searched_area(roi: Option<Roi>, fw: u32, fh: u32) -> Result<Roi, String> {
    let roi = match roi {
        Some(r) => {
            let x1 = (r.x as u64 + r.w as u64).min(fw as u64) as u32;
            let y1 = (r.y as u64 + r.h as u64).min(fh as u64) as u32;
            if r.x >= fw || r.y >= fh || x1 <= r.x + 16 || y1 <= r.y + 16 {
                return Err(format!(
                    "ROI {},{},{},{} leaves less than 16×16 px of the {fw}×{fh} image",
                    r.x, r.y, r.w, r.h
                ));
            }
            Roi {
                x: r.x,
                y: r.y,
                w: x1 - r.x,
                h: y1 - r.y,
            }
        }
        None => Roi {
            x: 0,
            y: 0,
            w: fw,
            h: fh,
        },
    };
    if roi.w < 16 || roi.h < 16 {
        return Err(format!("image is {fw}×{fh} px, too small to measure"));
    }
    Ok(roi)
}

/// Find and measure the hole in a decoded frame, at its own bit depth.
pub fn find_hole_in(grey: &Grey, opts: &SegmentOptions) -> Result<Detection, String> {
    match grey {
        Grey::U8(g) => find_hole(g, opts),
        Grey::U16(g) => find_hole(g, opts),
        Grey::F32(g) => find_hole(g, opts),
    }
}

/// Find and measure the hole in a grey frame.
pub fn find_hole<P: GreyPixel>(
    gray: &GreyImage<P>,
    opts: &SegmentOptions,
) -> Result<Detection, String> {
    let (fw, fh) = gray.dimensions();
    let roi = searched_area(opts.roi, fw, fh)?;
    let factor = background::reduction_factor(roi.w, roi.h, REDUCED_SIZE);
    let reduced = background::reduce(gray, roi.x, roi.y, roi.w, roi.h, factor);
    let copts = candidates::CandidateOptions {
        expected_radius: opts.expected_radius_px.map(|r| r / factor as f64),
    };
    let polarities: &[Polarity] = match opts.polarity {
        Polarity::Auto => &[Polarity::Dark, Polarity::Bright],
        Polarity::Dark => &[Polarity::Dark],
        Polarity::Bright => &[Polarity::Bright],
    };
    let illumination = background::Illumination::of(&reduced);
    let mut cands: Vec<candidates::Candidate> = polarities
        .iter()
        .flat_map(|&p| candidates::find(&illumination.flatten(&reduced, p), p, &copts))
        .collect();
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let Some(best) = cands.first().cloned() else {
        let what = match opts.polarity {
            Polarity::Auto => "darker or brighter than",
            Polarity::Dark => "darker than",
            Polarity::Bright => "brighter than",
        };
        return Ok(Detection::NoHole(format!(
            "no elliptical region {what} the tissue was found"
        )));
    };
    if best.score < MIN_CANDIDATE_SCORE {
        return Ok(Detection::NoHole(format!(
            "no convincing hole: the best candidate scores {:.2} (shape, contrast and size)",
            best.score
        )));
    }
    // A candidate whose rim cannot be confirmed (an inner grey level of a shaded hole, say)
    // hands over to the next: the same hole at another level, or another object.
    let mut first_reason = None;
    for cand in cands
        .iter()
        .filter(|c| c.score >= MIN_CANDIDATE_SCORE)
        .take(MAX_REFINE_ATTEMPTS)
    {
        match refine(gray, cand, &cands, &reduced, factor, roi, opts) {
            found @ Detection::Found(_) => return Ok(found),
            Detection::NoHole(reason) => {
                first_reason.get_or_insert(reason);
            }
        }
    }
    Ok(Detection::NoHole(
        first_reason.expect("the best candidate was tried"),
    ))
}

/// Measure the rim around one candidate.
fn refine<P: GreyPixel>(
    gray: &GreyImage<P>,
    best: &candidates::Candidate,
    cands: &[candidates::Candidate],
    reduced: &background::Reduced,
    factor: usize,
    roi: Roi,
    opts: &SegmentOptions,
) -> Detection {
    let mut flags = Vec::new();
    let distinct_rival = cands.iter().filter(|c| !std::ptr::eq(*c, best)).any(|c| {
        let d = (c.ellipse.center_x_px - best.ellipse.center_x_px)
            .hypot(c.ellipse.center_y_px - best.ellipse.center_y_px);
        c.score > 0.6 * best.score && d > best.ellipse.r1_px.max(c.ellipse.r1_px)
    });
    if distinct_rival {
        flags.push(Flag::MultipleCandidates);
    }
    let low_contrast = match best.polarity {
        Polarity::Bright => best.contrast < 1.0,
        _ => best.contrast < 0.5,
    };
    if low_contrast {
        flags.push(Flag::LowContrast);
    }

    let k = factor as f64;
    let e0 = Ellipse::new(
        reduced.to_full(best.ellipse.center_x_px) + roi.x as f64,
        reduced.to_full(best.ellipse.center_y_px) + roi.y as f64,
        best.ellipse.r1_px * k,
        best.ellipse.r2_px * k,
        best.ellipse.angle_rad,
    );
    let bounds = (
        roi.x as f64,
        roi.y as f64,
        (roi.x + roi.w) as f64,
        (roi.y + roi.h) as f64,
    );
    let outward_sign = if best.polarity == Polarity::Bright {
        -1.0
    } else {
        1.0
    };
    // Wide first pass (the reduced image knows the rim to about a block), then a narrow one
    // around the refined ellipse that can no longer reach highlights or hairs nearby. The
    // second pass's band and inlier threshold follow the scatter of the first pass's inliers:
    // about 1 px for a clean elliptical rim, wider for a ragged real one, which is then fitted
    // as a whole (and flagged `high_residual`) instead of being cut down to a few arcs.
    let mut pass = (2.0 * k + 5.0, 2.0);
    let mut guide = e0;
    let mut result = None;
    for i in 0..2 {
        let (half_width_px, threshold_px) = pass;
        // The first pass only guides the second, so it samples sparsely; the second samples a
        // normal every RIM_SPACING_PX px of perimeter, each averaging two parallel profiles
        // 1.5 px apart, so consecutive normals still see most of every stretch of the rim.
        let spacing_px = if i == 0 {
            GUIDE_SPACING_PX
        } else {
            RIM_SPACING_PX
        };
        let n = ((guide.perimeter_px() / spacing_px).round() as usize).clamp(64, 4096);
        let found = rim::search(
            gray,
            &guide,
            n,
            &rim::RimSearch {
                half_width_px,
                outward_sign,
                bounds,
                coarse: i == 0,
            },
        );
        let points: Vec<rim::RimPoint> = strong_points(&found);
        if points.len() < 12 {
            return Detection::NoHole(format!(
                "only {} rim points found around the candidate at ({:.0}, {:.0})",
                points.len(),
                e0.center_x_px,
                e0.center_y_px
            ));
        }
        let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.x, p.y)).collect();
        let robust_opts = RobustOptions {
            inlier_threshold_px: threshold_px,
            max_trials: 500,
            seed: 0x0e11_fa5e ^ i as u64,
            min_inlier_fraction: 0.3,
            geometric: i > 0,
        };
        // The second pass searched a narrow band around the first pass's robust fit: its
        // consensus starts from that ellipse rather than from random samples.
        let fitted = if i == 0 {
            fit_robust(&xy, &robust_opts)
        } else {
            fit_robust_from(&xy, &guide, &robust_opts)
        };
        let robust = match fitted {
            Ok(r) => r,
            Err(e) => return Detection::NoHole(format!("rim does not fit an ellipse: {e}")),
        };
        guide = robust.fit.ellipse;
        // The scatter of the inliers only: hairs and flaps (outliers) must not widen the band.
        let inliers: Vec<(f64, f64)> = xy
            .iter()
            .zip(&robust.inliers)
            .filter(|(_, &ok)| ok)
            .map(|(p, _)| *p)
            .collect();
        let scatter = rim_scatter_px(&guide, &inliers);
        let threshold = (3.0 * scatter).min(0.15 * guide.r2_px).max(1.0);
        pass = (threshold + 3.0, threshold);
        result = Some((robust, points, n));
    }
    let (robust, points, n) = result.expect("at least one pass ran");
    // The rim of a hole confirms its blob; a rim that wandered far from it belongs to something
    // else (a follicle's halo, a wrinkle), so there is no hole to report.
    let refined = robust.fit.ellipse;
    let size_ratio = (refined.r1_px * refined.r2_px / (e0.r1_px * e0.r2_px)).sqrt();
    let shift = (refined.center_x_px - e0.center_x_px).hypot(refined.center_y_px - e0.center_y_px);
    if !(0.67..=1.5).contains(&size_ratio) || shift > 0.5 * (e0.r1_px * e0.r2_px).sqrt() {
        return Detection::NoHole(format!(
            "the rim found does not confirm the candidate at ({:.0}, {:.0}): size ratio {size_ratio:.2}, shift {shift:.0} px",
            e0.center_x_px, e0.center_y_px
        ));
    }
    let accepted = robust.inliers.iter().filter(|&&a| a).count();
    let rim_coverage = accepted as f64 / n as f64;
    let ellipse = robust.fit.ellipse;
    if rim_coverage < MIN_RIM_COVERAGE {
        return Detection::NoHole(format!(
            "rim found on only {:.0} % of the perimeter of the candidate at ({:.0}, {:.0})",
            100.0 * rim_coverage,
            ellipse.center_x_px,
            ellipse.center_y_px
        ));
    }
    if rim_coverage < PARTIAL_RIM_COVERAGE {
        flags.push(Flag::PartialRim);
    }
    if robust.fit.rms_px > HIGH_RESIDUAL_PX {
        flags.push(Flag::HighResidual);
    }
    if !inside(&ellipse, roi) {
        flags.push(Flag::TouchesBorder);
    }
    if let Some(r0) = opts.expected_radius_px {
        let ratio = (ellipse.r1_px * ellipse.r2_px).sqrt() / r0;
        if !(PLAUSIBLE_SIZE_RATIO.0..=PLAUSIBLE_SIZE_RATIO.1).contains(&ratio) {
            flags.push(Flag::ImplausibleSize);
        }
    }
    flags.sort();
    let rim = points
        .into_iter()
        .zip(robust.inliers)
        .map(|(point, accepted)| ClassifiedRimPoint { point, accepted })
        .collect();
    Detection::Found(HoleFit {
        ellipse,
        fit_rms_px: robust.fit.rms_px,
        rim_coverage,
        flags,
        polarity: best.polarity,
        rim,
    })
}

/// Located points whose edge is at least a fifth as strong as the median: weaker maxima are
/// texture where the rim is hidden (under a flap), not the rim.
fn strong_points(found: &[Option<rim::RimPoint>]) -> Vec<rim::RimPoint> {
    let mut strengths: Vec<f32> = found.iter().flatten().map(|p| p.strength).collect();
    if strengths.is_empty() {
        return Vec::new();
    }
    let mid = strengths.len() / 2;
    let (_, median, _) = strengths.select_nth_unstable_by(mid, f32::total_cmp);
    let floor = 0.2 * *median;
    found
        .iter()
        .flatten()
        .filter(|p| p.strength >= floor)
        .copied()
        .collect()
}

/// Robust scatter of rim points about an ellipse: 1.4826 × the median absolute orthogonal
/// distance (a standard deviation for Gaussian scatter, unmoved by a minority of outliers).
fn rim_scatter_px(e: &Ellipse, points: &[(f64, f64)]) -> f64 {
    let mut d: Vec<f64> = points
        .iter()
        .map(|&(x, y)| e.signed_distance(x, y).abs())
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    1.4826 * *m
}

/// Is the ellipse wholly inside the searched area (its axis-aligned bounding box test)? If not,
/// it is flagged `touches_border`.
pub fn inside(e: &Ellipse, roi: Roi) -> bool {
    let (hx, hy) = e.half_extents();
    e.center_x_px - hx >= roi.x as f64
        && e.center_y_px - hy >= roi.y as f64
        && e.center_x_px + hx <= (roi.x + roi.w) as f64 - 1.0
        && e.center_y_px + hy <= (roi.y + roi.h) as f64 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn image_from(w: u32, h: u32, seed: u64, kind: u8) -> GrayF32 {
        let mut state = seed | 1;
        // A dark ellipse of any size, anywhere (partly outside the frame too), for kind 4.
        let e = Ellipse::new(
            (seed % 997) as f64 / 997.0 * w as f64,
            (seed % 991) as f64 / 991.0 * h as f64,
            1.0 + (seed % 89) as f64,
            1.0 + (seed % 53) as f64,
            (seed % 7) as f64,
        );
        GrayF32::from_fn(w, h, |x, y| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state % 1000) as f32 / 1000.0;
            image::Luma([match kind {
                0 => noise,
                1 => 0.5,
                2 => {
                    if (x / 3 + y / 5) % 2 == 0 {
                        0.0
                    } else {
                        1.0
                    }
                }
                3 => (x as f32 / w as f32) * noise,
                _ => {
                    let inside = e.signed_distance(x as f64, y as f64) < 0.0;
                    (if inside { 0.2 } else { 0.8 }) + 0.1 * noise
                }
            }])
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Whatever the picture, the search answers (found, no hole, or an error) and never panics.
        #[test]
        fn any_image_gets_an_answer(w in 1u32..300, h in 1u32..300, seed in any::<u64>(), kind in 0u8..5,
                                    polarity in 0u8..3, roi in proptest::option::of((0u32..300, 0u32..300, 1u32..300, 1u32..300))) {
            let img = image_from(w, h, seed, kind);
            let opts = SegmentOptions {
                polarity: [Polarity::Auto, Polarity::Dark, Polarity::Bright][polarity as usize],
                roi: roi.map(|(x, y, w, h)| Roi { x, y, w, h }),
                expected_radius_px: if seed % 2 == 0 { Some(20.0) } else { None },
            };
            if let Ok(Detection::Found(fit)) = find_hole(&img, &opts) {
                prop_assert!(fit.ellipse.r1_px.is_finite() && fit.ellipse.r2_px > 0.0);
                prop_assert!((0.0..=1.0).contains(&fit.rim_coverage));
            }
        }
    }

    #[test]
    fn extreme_shapes_do_not_panic() {
        for (w, h) in [(5000, 20), (20, 5000), (16, 16), (17, 4000), (1, 1)] {
            let img = image_from(w, h, 7, 0);
            let _ = find_hole(&img, &SegmentOptions::default());
        }
    }

    #[test]
    fn a_blank_frame_has_no_hole() {
        let img = GrayF32::from_pixel(640, 480, image::Luma([0.6]));
        match find_hole(&img, &SegmentOptions::default()) {
            Ok(Detection::NoHole(msg)) => assert!(!msg.is_empty()),
            other => panic!("expected no hole, got {other:?}"),
        }
    }
}
