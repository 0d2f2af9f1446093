//! Finding the insertion hole in a frame and measuring its rim.
//!
//! The pipeline, each step in its own module:
//! 1. `background`: block-average the frame to a few hundred pixels and divide out a robust
//!    polynomial model of the illumination and vignetting;
//! 2. `candidates`: threshold the contrast at several levels, open away thin structures, and
//!    score every blob for shape, contrast, size and distance from the border; the winner's
//!    outline gives a robust first ellipse;
//! 3. `rim`: at full resolution, locate the rim to sub-pixel precision along the normals of
//!    that ellipse, twice, each time refitting robustly (RANSAC, then the geometric fit on the
//!    inliers) so that hairs, flaps, cracks and highlights on the rim are rejected.

pub(crate) mod background;
pub(crate) mod candidates;
pub mod crack_search;
pub use crack_search::{find_cracks, CrackOptions, CrackSearch};
pub mod cracks;
pub(crate) mod morphology;
mod refine;
pub use refine::RIM_SPACING_PX;
use refine::{refine, Frame};
pub(crate) mod rim;
pub use rim::RimPoint;
/// The pipeline's steps one by one, for `benches/kernels.rs` (feature `bench-internals`, off by
/// default): not part of the API.
#[cfg(feature = "bench-internals")]
#[doc(hidden)]
pub mod internals {
    /// The items of `segment::background`.
    pub mod background {
        pub use crate::segment::background::*;
    }
    /// The items of `segment::candidates`.
    pub mod candidates {
        pub use crate::segment::candidates::*;
    }
    /// The items of `segment::rim`.
    pub mod rim {
        pub use crate::segment::rim::*;
    }
}
pub(crate) mod rim_model;
pub(crate) mod uncertainty;

use crate::ellipse::{Ellipse, FitError};
#[cfg(test)]
use crate::image_io::GreyF32;
use crate::image_io::{Grey, GreyImage, GreyPixel};
use crate::rect::Rect;
use std::fmt;

/// Which way the hole differs from the tissue around it (`Auto` in options only).
pub use crate::imageops::Polarity;

/// How to look for the hole.
#[derive(Debug, Clone, Default)]
pub struct SegmentOptions {
    /// Hole polarity.
    pub polarity: Polarity,
    /// Restrict the search to this rectangle.
    pub roi: Option<Rect>,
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
    /// Another, distinct region was nearly as convincing a hole (by its blob's score; a
    /// rival whose rim is confirmed too makes the measurement `review`).
    MultipleCandidates,
    /// The rim points scatter more than [`HIGH_RESIDUAL_PX`] about the smooth rim (the
    /// ellipse with its lobes; see `rim_model`).
    HighResidual,
    /// With a scale: the hole's size is far from what the needle makes.
    ImplausibleSize,
    /// A dark line leaves the rim as a crack does but runs out of the frame: its length is
    /// unknown, so the crack columns do not count it.
    CrackAtBorder,
}

/// Below this rim coverage a measurement is flagged `partial_rim`.
pub const PARTIAL_RIM_COVERAGE: f64 = 0.8;
/// Below this rim coverage no hole is reported. The rim stage follows a torn rim whole, so the
/// rim of a real hole is found on three quarters of its perimeter or more even under a flap
/// (0.72 at the least over the validation frames and pores); an outline found on less than half
/// is a pore, a follicle or texture, not a hole whose other half can be extrapolated.
pub const MIN_RIM_COVERAGE: f64 = 0.5;
/// With a scale, a hole whose equivalent radius is outside this range of multiples of the
/// expected one is flagged `implausible_size`.
pub const PLAUSIBLE_SIZE_RATIO: (f64, f64) = (0.33, 3.0);
/// Above this robust scatter about the smooth rim (px) a measurement is flagged `high_residual`.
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
            Flag::CrackAtBorder => "crack_at_border",
        }
    }
}

/// What a measured hole's flags are decided from. Both backends fill it, each from its own
/// evidence, and [`flags_of`] turns it into the same flags by the same rules.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FlagEvidence {
    /// The fitted ellipse (px, full frame).
    pub ellipse: Ellipse,
    /// The hole's polarity (never `Auto`).
    pub polarity: Polarity,
    /// Mean grey level inside the hole over the tissue's around it.
    pub hole_to_tissue: f64,
    /// Another distinct candidate was nearly as convincing.
    pub rival_candidate: bool,
    /// The share of the perimeter the rim was found on, in [0, 1].
    pub rim_coverage: f64,
    /// Scatter of the rim points about the fitted rim (px).
    pub scatter_px: f64,
    /// The candidate itself touched the searched area's border.
    pub candidate_touches_border: bool,
    /// With a scale, the expected equivalent radius (px).
    pub expected_radius_px: Option<f64>,
}

/// A dark hole more than half as bright as the tissue, or a bright one less than twice as
/// bright, is `low_contrast`.
pub const LOW_CONTRAST_RATIO: (f64, f64) = (0.5, 2.0);

/// The flags of a measured hole in the searched area `roi`, sorted.
pub(crate) fn flags_of(ev: &FlagEvidence, roi: Rect) -> Vec<Flag> {
    let e = &ev.ellipse;
    let low_contrast = match ev.polarity {
        Polarity::Bright => ev.hole_to_tissue < LOW_CONTRAST_RATIO.1,
        _ => ev.hole_to_tissue > LOW_CONTRAST_RATIO.0,
    };
    let implausible = ev.expected_radius_px.is_some_and(|r0| {
        let ratio = (e.r1_px * e.r2_px).sqrt() / r0;
        !(PLAUSIBLE_SIZE_RATIO.0..=PLAUSIBLE_SIZE_RATIO.1).contains(&ratio)
    });
    let mut flags: Vec<Flag> = [
        (ev.rival_candidate, Flag::MultipleCandidates),
        (low_contrast, Flag::LowContrast),
        (ev.rim_coverage < PARTIAL_RIM_COVERAGE, Flag::PartialRim),
        (ev.scatter_px > HIGH_RESIDUAL_PX, Flag::HighResidual),
        (
            ev.candidate_touches_border || !inside(e, roi),
            Flag::TouchesBorder,
        ),
        (implausible, Flag::ImplausibleSize),
    ]
    .into_iter()
    .filter_map(|(on, flag)| on.then_some(flag))
    .collect();
    flags.sort();
    flags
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
    /// Area enclosed by the located rim itself, lobes and all (px²): what a traced outline
    /// encloses (ImageJ's Area of a traced ROI). Where no rim point was accepted the smooth
    /// rim model stands in.
    pub area_rim_px2: f64,
    /// RMS distance of the accepted rim points from the ellipse, in % of the equivalent radius
    /// √(r1·r2): how far the rim is from an exact ellipse.
    pub irregularity_pct: f64,
    /// Edge evidence of the rim: the sum over accepted points of edge strength times the
    /// perimeter each stands for (grey levels); compares hypotheses of the same frame.
    pub rim_evidence: f64,
    /// Standard errors of the ellipse's size from the rim evidence.
    pub uncertainty: Uncertainty,
    /// A distinct hole, elsewhere in the frame, whose rim is nearly as convincing.
    pub rival: Option<Rival>,
    /// The radial cracks leaving the rim: filled by `measure`'s crack search
    /// ([`find_cracks`]) after the hole is measured, empty until then or when it is off.
    pub cracks: Vec<cracks::Crack>,
    /// Where part of the rim is a much shallower step than the rest, the rim read without it;
    /// its difference is in `uncertainty`.
    pub second_reading: Option<SecondReading>,
}

/// The rim read a second time without an arc whose step is much shallower than the rest's (a
/// flap's outline against the tissue, or the rim seen through a thin flap): the image does not
/// say which reading is right, so the standard errors hold for either.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondReading {
    /// The share of the rim's normals whose accepted point is such a step, in [0, 1].
    pub shallow_share: f64,
    /// The second reading's area against the reported one's, % (negative when smaller).
    pub area_difference_pct: f64,
}

/// A second hole whose rim was confirmed as well: which of the two is the insertion is for a
/// person to say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rival {
    /// Its fitted ellipse (full-frame pixels).
    pub ellipse: Ellipse,
    /// Its rim evidence as a fraction of the measured hole's.
    pub evidence_ratio: f64,
}

/// A confirmed rival whose rim evidence is at least this fraction of the measured hole's makes
/// the measurement `review`.
pub const RIVAL_EVIDENCE_RATIO: f64 = 0.7;

/// Below this rim coverage a measurement is `review`: more than 30 % of the rim is
/// extrapolated, and the uncertainty's model of the hidden rim (lobes like the visible ones) is
/// not to be trusted that far.
pub const REVIEW_RIM_COVERAGE: f64 = 0.7;

/// Why a measured hole should be looked at by a person before it enters Table 3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReviewReason {
    /// The rim was found on less than [`REVIEW_RIM_COVERAGE`] of the perimeter.
    Extrapolated {
        /// The rim coverage, in [0, 1].
        rim_coverage: f64,
    },
    /// The area's relative standard error is above the trusted one.
    UncertainArea {
        /// The area's relative SE from the rim evidence, %.
        area_se_pct: f64,
        /// The largest trusted (`--max-area-se-pct`), %.
        max_area_se_pct: f64,
        /// The second reading that widened the SE, if any.
        second_reading: Option<SecondReading>,
    },
    /// A distinct hole's rim is confirmed with nearly as much evidence.
    Rival(Rival),
    /// With a scale, the size is implausible for the needle.
    ImplausibleSize,
}

impl fmt::Display for ReviewReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReviewReason::Extrapolated { rim_coverage } => write!(
                f,
                "rim found on only {:.0} % of the perimeter; the rest is extrapolated",
                100.0 * rim_coverage
            ),
            ReviewReason::UncertainArea {
                area_se_pct,
                max_area_se_pct,
                second_reading,
            } => {
                write!(
                    f,
                    "area standard error {area_se_pct:.2} % is above {max_area_se_pct} %"
                )?;
                match second_reading {
                    Some(s) => write!(
                        f,
                        " (a shallower step on {:.0} % of the rim, a flap's outline or the rim \
                         through a flap; the SE holds for the rim read with and without it, \
                         and without it the area is {:+.2} %)",
                        100.0 * s.shallow_share,
                        s.area_difference_pct
                    ),
                    None => Ok(()),
                }
            }
            ReviewReason::Rival(r) => write!(
                f,
                "another hole at ({:.0}, {:.0}) has {:.0} % of this rim's evidence",
                r.ellipse.center_x_px,
                r.ellipse.center_y_px,
                100.0 * r.evidence_ratio
            ),
            ReviewReason::ImplausibleSize => {
                f.write_str("the hole's size is implausible for the needle")
            }
        }
    }
}

/// Every reason a measured hole should be looked at by a person before it enters Table 3;
/// empty when the evidence pins it down. `max_area_se_pct` is the largest relative standard
/// error of the area (from the rim evidence alone, %) that is trusted.
pub fn review_reasons(fit: &HoleFit, max_area_se_pct: f64) -> Vec<ReviewReason> {
    let mut reasons = Vec::new();
    if fit.rim_coverage < REVIEW_RIM_COVERAGE {
        reasons.push(ReviewReason::Extrapolated {
            rim_coverage: fit.rim_coverage,
        });
    }
    let area_se_pct = 100.0 * fit.uncertainty.area_se_px2 / fit.ellipse.area_px2();
    // An undetermined SE (NaN) is no better than a large one.
    if area_se_pct.is_nan() || area_se_pct > max_area_se_pct {
        reasons.push(ReviewReason::UncertainArea {
            area_se_pct,
            max_area_se_pct,
            second_reading: fit.second_reading,
        });
    }
    if let Some(r) = fit.rival {
        reasons.push(ReviewReason::Rival(r));
    }
    if fit.flags.contains(&Flag::ImplausibleSize) {
        reasons.push(ReviewReason::ImplausibleSize);
    }
    reasons
}

/// Standard errors (1σ) of a fitted ellipse's semi-axes and area, in px, from the rim evidence
/// alone (the scale's uncertainty is added where the millimetre columns are filled).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Uncertainty {
    /// Of r1 (px).
    pub r1_se_px: f64,
    /// Of r2 (px).
    pub r2_se_px: f64,
    /// Of the area π·r1·r2 (px²).
    pub area_se_px2: f64,
}

/// The outcome of looking for a hole.
// One per frame, moved once: boxing the fit would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Detection {
    /// A hole was measured.
    Found(HoleFit),
    /// No plausible hole; its Display is the `message` column.
    NoHole(NoHoleReason),
}

/// Why a frame has no hole: which step of the search found nothing it could confirm. The
/// Display is the sentence the `message` column gives; the fields let a caller tell the cases
/// apart without reading it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoHoleReason {
    /// No region of the polarity searched survived the thresholds and the shape test.
    #[error("no elliptical region {} the tissue was found", polarity_words(*polarity))]
    NoCandidate {
        /// The polarity searched.
        polarity: Polarity,
    },
    /// The best region scores too low to be a hole.
    #[error("no convincing hole: the best candidate scores {score:.2} (shape, contrast and size)")]
    WeakCandidate {
        /// Its score, in [0, 1].
        score: f64,
    },
    /// A rim pass found too few edge points around the candidate.
    #[error("only {found} rim points found around the candidate at ({x:.0}, {y:.0})")]
    TooFewRimPoints {
        /// Points found.
        found: usize,
        /// The candidate's centre (px).
        x: f64,
        /// The candidate's centre (px).
        y: f64,
    },
    /// The rim points fit no ellipse.
    #[error("rim does not fit an ellipse: {0}")]
    RimNotElliptical(FitError),
    /// The rim found is much larger, smaller or elsewhere than the candidate it was sought
    /// around: it belongs to something else.
    #[error(
        "the rim found does not confirm the candidate at ({x:.0}, {y:.0}): size ratio \
         {size_ratio:.2}, shift {shift_px:.0} px"
    )]
    RimNotConfirmed {
        /// The candidate's centre (px).
        x: f64,
        /// The candidate's centre (px).
        y: f64,
        /// Equivalent radius of the rim over the candidate's.
        size_ratio: f64,
        /// Distance between their centres (px).
        shift_px: f64,
    },
    /// The rim was found on less than [`MIN_RIM_COVERAGE`] of the perimeter.
    #[error("rim found on only {coverage_pct:.0} % of the perimeter of the candidate at ({x:.0}, {y:.0})")]
    TooLittleRim {
        /// The share of the perimeter found (%).
        coverage_pct: f64,
        /// The rim's centre (px).
        x: f64,
        /// The rim's centre (px).
        y: f64,
    },
    /// The OpenCV backend found no contour of the polarity searched.
    #[error(
        "no elliptical region {} the tissue was found (OpenCV: Otsu threshold, contours)",
        polarity_words(*polarity)
    )]
    NoContour {
        /// The polarity searched.
        polarity: Polarity,
    },
}

/// "darker than", "brighter than" or both, for the messages.
fn polarity_words(polarity: Polarity) -> &'static str {
    match polarity {
        Polarity::Auto => "darker or brighter than",
        Polarity::Dark => "darker than",
        Polarity::Bright => "brighter than",
    }
}

/// Why a frame cannot be searched at all (as opposed to searched and found empty).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SearchAreaError {
    /// The ROI leaves less than 16×16 px of the frame.
    #[error(
        "ROI {},{},{},{} leaves less than 16×16 px of the {width}×{height} image",
        roi.x, roi.y, roi.w, roi.h
    )]
    RoiTooSmall {
        /// The ROI asked for.
        roi: Rect,
        /// The frame's width (px).
        width: u32,
        /// The frame's height (px).
        height: u32,
    },
    /// The frame is smaller than 16×16 px.
    #[error("image is {width}×{height} px, too small to measure")]
    ImageTooSmall {
        /// The frame's width (px).
        width: u32,
        /// The frame's height (px).
        height: u32,
    },
    /// The area is a strip whose reduced image would be too large to search in time.
    #[error(
        "the searched area, {width}×{height} px, is too elongated to measure (reduced for the \
         hole search it keeps {reduced_px} px, above {MAX_REDUCED_PIXELS})"
    )]
    TooElongated {
        /// The area's width (px).
        width: u32,
        /// The area's height (px).
        height: u32,
        /// Pixels its reduced image would keep.
        reduced_px: u64,
    },
}

/// The smallest side (px) a searched area may have.
pub const MIN_SEARCH_SIDE_PX: u32 = 16;

/// Candidates scoring below this (the product of shape, contrast, size and border scores, each
/// in [0, 1]) are not holes.
const MIN_CANDIDATE_SCORE: f64 = 0.1;

/// Candidates tried, best first, before reporting no hole.
const MAX_REFINE_ATTEMPTS: usize = 4;

/// Longer side of the reduced working image (px).
pub const REDUCED_SIZE: u32 = 192;

/// The most pixels the reduced working image may have: four times a square frame's. Every
/// frame the search is made for stays below it (up to 287 px a side a frame is not reduced;
/// above, its longer side is reduced to at most 1.25 × [`REDUCED_SIZE`]); a strip does not,
/// because the reduction keeps the shorter side at 16 px or more, and its search would take
/// seconds to minutes (a fuzzed JPEG whose width byte was corrupt: 59688×30 px, 10 s).
pub const MAX_REDUCED_PIXELS: u64 = 4 * REDUCED_SIZE as u64 * REDUCED_SIZE as u64;

/// The rectangle a search covers: the ROI clamped to the frame, or the whole frame; an error
/// when less than 16×16 px would remain, or when it is so elongated that its reduced image
/// would exceed [`MAX_REDUCED_PIXELS`]. Every backend searches the same area.
pub fn searched_area(roi: Option<Rect>, fw: u32, fh: u32) -> Result<Rect, SearchAreaError> {
    const MIN: u32 = MIN_SEARCH_SIDE_PX;
    let roi = match roi {
        Some(r) => match r.clamped_to(fw, fh) {
            Some(c) if c.w > MIN && c.h > MIN => c,
            _ => {
                return Err(SearchAreaError::RoiTooSmall {
                    roi: r,
                    width: fw,
                    height: fh,
                })
            }
        },
        None => Rect::frame(fw, fh),
    };
    if roi.w < MIN || roi.h < MIN {
        return Err(SearchAreaError::ImageTooSmall {
            width: fw,
            height: fh,
        });
    }
    let factor = background::reduction_factor(roi.w, roi.h, REDUCED_SIZE) as u64;
    let reduced_px = (roi.w as u64 / factor) * (roi.h as u64 / factor);
    if reduced_px > MAX_REDUCED_PIXELS {
        return Err(SearchAreaError::TooElongated {
            width: roi.w,
            height: roi.h,
            reduced_px,
        });
    }
    Ok(roi)
}

/// Find and measure the hole in a decoded frame, at its own bit depth.
///
/// # Errors
/// [`SearchAreaError`] when the frame (or its ROI) cannot be searched at all. A frame searched
/// without finding a hole is `Ok(Detection::NoHole(reason))`.
///
/// # Examples
/// ```
/// # #[cfg(feature = "synth")] { // the frame comes from `synth`
/// use orifice::image_io::{decode_grey, MAX_PIXELS};
/// use orifice::segment::{find_hole_in, Detection, SegmentOptions};
/// use orifice::synth::{render_jpeg, SynthOptions};
///
/// let (jpeg, truth) = render_jpeg(3, 0, &SynthOptions::default());
/// let grey = decode_grey(&jpeg, MAX_PIXELS).expect("a JPEG synth made");
/// match find_hole_in(&grey, &SegmentOptions::default())? {
///     Detection::Found(fit) => {
///         let ratio = fit.ellipse.area_px2() / truth.ellipse.area_px2();
///         assert!((ratio - 1.0).abs() < 0.005, "{ratio}");
///     }
///     Detection::NoHole(reason) => panic!("{reason}"),
/// }
/// # }
/// # Ok::<(), orifice::segment::SearchAreaError>(())
/// ```
pub fn find_hole_in(grey: &Grey, opts: &SegmentOptions) -> Result<Detection, SearchAreaError> {
    match grey {
        Grey::U8(g) => find_hole(g, opts),
        Grey::U16(g) => find_hole(g, opts),
        Grey::F32(g) => find_hole(g, opts),
    }
}

/// Find and measure the hole in a grey frame.
///
/// # Errors
/// As [`find_hole_in`].
pub fn find_hole<P: GreyPixel>(
    grey: &GreyImage<P>,
    opts: &SegmentOptions,
) -> Result<Detection, SearchAreaError> {
    let (fw, fh) = grey.dimensions();
    let roi = searched_area(opts.roi, fw, fh)?;
    let factor = background::reduction_factor(roi.w, roi.h, REDUCED_SIZE);
    let reduced = background::reduce(grey, roi, factor);
    let cands = all_candidates(&reduced, factor, opts);
    let frame = Frame {
        grey,
        reduced: &reduced,
        factor,
        roi,
        opts,
    };
    Ok(match best_confirmed(&frame, &cands) {
        Ok(fit) => Detection::Found(fit),
        Err(reason) => Detection::NoHole(reason),
    })
}

/// The best candidate whose rim is confirmed, widened to the opening that encloses it and with
/// its rival, or why there is none. A candidate whose rim cannot be confirmed (an inner grey
/// level of a shaded hole, say) hands over to the next: the same hole at another level, or
/// another object.
fn best_confirmed<P: GreyPixel>(
    frame: &Frame<P>,
    cands: &[candidates::Candidate],
) -> Result<HoleFit, NoHoleReason> {
    let Some(best) = cands.first() else {
        return Err(NoHoleReason::NoCandidate {
            polarity: frame.opts.polarity,
        });
    };
    if best.score < MIN_CANDIDATE_SCORE {
        return Err(NoHoleReason::WeakCandidate { score: best.score });
    }
    let viable: Vec<&candidates::Candidate> = cands
        .iter()
        .filter(|c| c.score >= MIN_CANDIDATE_SCORE)
        .collect();
    let mut first_reason = None;
    for (i, cand) in viable.iter().take(MAX_REFINE_ATTEMPTS).enumerate() {
        match refine(frame, cand, cands) {
            Ok(fit) => {
                let mut fit = widest_confirmed(frame, fit, &viable[i + 1..], cands);
                fit.rival = rival(frame, &fit, &viable, cands);
                return Ok(fit);
            }
            Err(reason) => {
                first_reason.get_or_insert(reason);
            }
        }
    }
    Err(first_reason.expect("the best candidate was tried"))
}

/// Candidates of every polarity tried, from both flattenings of the illumination, best first.
fn all_candidates(
    reduced: &background::Reduced,
    factor: usize,
    opts: &SegmentOptions,
) -> Vec<candidates::Candidate> {
    let copts = candidates::CandidateOptions {
        expected_radius: opts.expected_radius_px.map(|r| r / factor as f64),
        min_region_px: 0,
    };
    let frame_px = (reduced.width * reduced.height) as f64;
    // Under one level only large candidates are kept; a region with under half their area would
    // need an ellipse enclosing twice its own pixels, so it is not fitted at all.
    let level_opts = candidates::CandidateOptions {
        min_region_px: (0.5 * LEVEL_MIN_AREA_FRACTION * frame_px) as usize,
        ..copts
    };
    let polarities: &[Polarity] = match opts.polarity {
        Polarity::Auto => &[Polarity::Dark, Polarity::Bright],
        Polarity::Dark => &[Polarity::Dark],
        Polarity::Bright => &[Polarity::Bright],
    };
    let illumination = background::Illumination::of(reduced);
    let mut cands: Vec<candidates::Candidate> = polarities
        .iter()
        .flat_map(|&p| {
            let surface = candidates::find(&illumination.flatten(reduced, p), p, &copts);
            // One level stands in for the surface only where the surface cannot: for a hole
            // covering much of the frame. Elsewhere uneven light makes its own dark and bright
            // regions under one level.
            let level = candidates::find(&background::flatten_constant(reduced, p), p, &level_opts)
                .into_iter()
                .filter(move |c| c.ellipse.area_px2() >= LEVEL_MIN_AREA_FRACTION * frame_px);
            surface.into_iter().chain(level)
        })
        .collect();
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    cands
}

/// A candidate found under one tissue level (not the illumination surface) is kept only if it
/// covers at least this fraction of the searched area: the surface fit's least-median start
/// tolerates a hole up to about half the frame, so below a fifth the surface's candidates are
/// the right ones.
const LEVEL_MIN_AREA_FRACTION: f64 = 0.2;

/// A hole measured inside a larger dark (or bright) region may be an inner grey level of the
/// real hole: shading, a highlight, a hole filling most of the frame. Every weaker candidate
/// that encloses the measured centre and is larger is measured too, and the one whose rim has
/// the most edge evidence is kept: the opening itself, never a region inside it.
fn widest_confirmed<P: GreyPixel>(
    frame: &Frame<P>,
    found: HoleFit,
    rest: &[&candidates::Candidate],
    all: &[candidates::Candidate],
) -> HoleFit {
    let mut best = found;
    for cand in rest.iter().take(ENCLOSING_LOOKAHEAD) {
        let e = frame.full_resolution(&cand.ellipse);
        let (cx, cy) = (best.ellipse.center_x_px, best.ellipse.center_y_px);
        let larger = e.area_px2() > ENCLOSING_AREA_RATIO * best.ellipse.area_px2();
        if !(larger && e.signed_distance(cx, cy) < 0.0) {
            continue;
        }
        if let Ok(fit) = refine(frame, cand, all) {
            if fit.rim_evidence > best.rim_evidence {
                best = fit;
            }
        }
    }
    best
}

/// The best distinct candidate that scored nearly as well as the measured hole's and whose
/// rim is confirmed with nearly as much evidence: a second hole, or a pore or a fold that
/// looks like one. Only candidates flagged `multiple_candidates` are measured, so a frame with
/// one clear hole pays nothing.
fn rival<P: GreyPixel>(
    frame: &Frame<P>,
    found: &HoleFit,
    viable: &[&candidates::Candidate],
    all: &[candidates::Candidate],
) -> Option<Rival> {
    if !found.flags.contains(&Flag::MultipleCandidates) || found.rim_evidence <= 0.0 {
        return None;
    }
    let e = &found.ellipse;
    let best_score = viable.first()?.score;
    viable
        .iter()
        .filter(|c| c.score > RIVAL_SCORE_RATIO * best_score)
        .filter(|c| {
            let r = frame.full_resolution(&c.ellipse);
            let d = (r.center_x_px - e.center_x_px).hypot(r.center_y_px - e.center_y_px);
            d > e.r1_px.max(r.r1_px)
        })
        .take(MAX_RIVALS)
        .filter_map(|c| {
            refine(frame, c, all).ok().map(|fit| Rival {
                ellipse: fit.ellipse,
                evidence_ratio: fit.rim_evidence / found.rim_evidence,
            })
        })
        .filter(|r| r.evidence_ratio >= RIVAL_EVIDENCE_RATIO)
        .max_by(|a, b| a.evidence_ratio.total_cmp(&b.evidence_ratio))
}

/// A candidate is a rival when it scores above this fraction of the best (the
/// `multiple_candidates` flag's own test).
const RIVAL_SCORE_RATIO: f64 = 0.6;
/// Rival candidates measured at most.
const MAX_RIVALS: usize = 2;

/// How many of the candidates after the first confirmed hole are looked at; every one of them
/// that encloses the hole is measured.
const ENCLOSING_LOOKAHEAD: usize = 8;
/// A candidate encloses a measured hole when it contains its centre and is this much larger.
const ENCLOSING_AREA_RATIO: f64 = 1.3;

/// Is the ellipse wholly inside the searched area (its axis-aligned bounding box test)? If not,
/// it is flagged `touches_border`.
pub fn inside(e: &Ellipse, roi: Rect) -> bool {
    let (hx, hy) = e.half_extents();
    roi.contains_point(e.center_x_px - hx, e.center_y_px - hy)
        && roi.contains_point(e.center_x_px + hx, e.center_y_px + hy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn image_from(w: u32, h: u32, seed: u64, kind: u8) -> GreyF32 {
        let mut state = seed | 1;
        // A dark ellipse of any size, anywhere (partly outside the frame too), for kind 4.
        let e = Ellipse::new(
            (seed % 997) as f64 / 997.0 * w as f64,
            (seed % 991) as f64 / 991.0 * h as f64,
            1.0 + (seed % 89) as f64,
            1.0 + (seed % 53) as f64,
            (seed % 7) as f64,
        );
        GreyF32::from_fn(w, h, |x, y| {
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
                roi: roi.map(|(x, y, w, h)| Rect::new(x, y, w, h)),
                expected_radius_px: if seed % 2 == 0 { Some(20.0) } else { None },
            };
            if let Ok(Detection::Found(fit)) = find_hole(&img, &opts) {
                prop_assert!(fit.ellipse.r1_px.is_finite() && fit.ellipse.r2_px > 0.0);
                prop_assert!((0.0..=1.0).contains(&fit.rim_coverage));
            }
        }
    }

    #[test]
    fn a_strip_is_refused_before_the_search() {
        // The shape tests/fuzz.rs (images_mutated_valid_files) found: a JPEG whose width byte
        // was corrupt decoded to 59688×30 px, and the search took 10 s.
        let err = searched_area(None, 59688, 30).unwrap_err();
        assert!(
            matches!(
                err,
                SearchAreaError::TooElongated {
                    width: 59688,
                    height: 30,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            err.to_string().contains("59688×30 px, is too elongated"),
            "{err}"
        );
        for (w, h) in [
            (287, 287),
            (2048, 1536),
            (1536, 2048),
            (4000, 40),
            (5000, 20),
        ] {
            assert!(searched_area(None, w, h).is_ok(), "{w}×{h}");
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
    fn review_reasons_name_each_doubt_and_none_for_a_clean_fit() {
        let ellipse = Ellipse::new(100.0, 100.0, 50.0, 40.0, 0.0);
        let clean = HoleFit {
            ellipse,
            fit_rms_px: 0.1,
            rim_coverage: 0.95,
            flags: vec![],
            polarity: Polarity::Dark,
            rim: vec![],
            area_rim_px2: ellipse.area_px2(),
            irregularity_pct: 0.0,
            rim_evidence: 1.0,
            uncertainty: Uncertainty {
                r1_se_px: 0.1,
                r2_se_px: 0.1,
                area_se_px2: 0.001 * ellipse.area_px2(),
            },
            rival: None,
            cracks: Vec::new(),
            second_reading: None,
        };
        assert!(review_reasons(&clean, 1.0).is_empty());
        let doubtful = HoleFit {
            rim_coverage: 0.6,
            flags: vec![Flag::ImplausibleSize],
            uncertainty: Uncertainty {
                area_se_px2: f64::NAN,
                ..clean.uncertainty
            },
            rival: Some(Rival {
                ellipse: ellipse.translated(300.0, 0.0),
                evidence_ratio: 0.8,
            }),
            ..clean.clone()
        };
        let reasons = review_reasons(&doubtful, 1.0);
        assert_eq!(reasons.len(), 4, "{reasons:?}");
        let text: Vec<String> = reasons.iter().map(ToString::to_string).collect();
        assert!(
            text[0].contains("60 %") && text[0].contains("extrapolated"),
            "{text:?}"
        );
        assert!(
            text[1].contains("above 1 %"),
            "an undetermined SE is doubtful: {text:?}"
        );
        assert!(
            text[2].contains("(400, 100)") && text[2].contains("80 %"),
            "{text:?}"
        );
        assert!(text[3].contains("implausible"), "{text:?}");
        // The threshold is the user's: a 0.1 % SE is too much at 0.05 %.
        assert_eq!(review_reasons(&clean, 0.05).len(), 1);
        // A second reading of a shallow-step arc is named where it made the SE too large.
        let two_readings = HoleFit {
            second_reading: Some(SecondReading {
                shallow_share: 0.05,
                area_difference_pct: -1.234,
            }),
            ..clean.clone()
        };
        let text = review_reasons(&two_readings, 0.05)[0].to_string();
        assert!(
            text.contains("shallower step on 5 % of the rim") && text.contains("-1.23 %"),
            "{text}"
        );
        assert!(!review_reasons(&clean, 0.05)[0]
            .to_string()
            .contains("shallower"));
    }

    #[test]
    fn a_blank_frame_has_no_hole() {
        let img = GreyF32::from_pixel(640, 480, image::Luma([0.6]));
        match find_hole(&img, &SegmentOptions::default()) {
            Ok(Detection::NoHole(reason)) => {
                assert_eq!(
                    reason,
                    NoHoleReason::NoCandidate {
                        polarity: Polarity::Auto
                    }
                );
                assert_eq!(
                    reason.to_string(),
                    "no elliptical region darker or brighter than the tissue was found"
                );
            }
            other => panic!("expected no hole, got {other:?}"),
        }
    }
}
