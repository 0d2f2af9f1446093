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
pub mod crack_search;
pub use crack_search::{find_cracks, CrackOptions, CrackSearch};
pub mod cracks;
pub mod labelling;
pub mod morphology;
pub mod rim;
pub mod rim_model;
pub mod uncertainty;

use crate::ellipse::{fit_robust, Ellipse, RobustOptions};
#[cfg(test)]
use crate::image_io::GrayF32;
use crate::image_io::{Grey, GreyImage, GreyPixel};
use std::fmt;

/// Which way the hole differs from the tissue around it (`Auto` in options only).
pub use crate::imageops::Polarity;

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
    /// Another, distinct region was nearly as convincing a hole (by its blob's score; a
    /// rival whose rim is confirmed too makes the measurement `review`).
    MultipleCandidates,
    /// The rim points scatter more than [`HIGH_RESIDUAL_PX`] about the smooth rim (the
    /// ellipse with its lobes; see [`rim_model`]).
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
            } => write!(
                f,
                "area standard error {area_se_pct:.2} % is above {max_area_se_pct} %"
            ),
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

/// The most pixels the reduced working image may have: four times a square frame's. Every
/// frame the search is made for stays below it (up to 287 px a side a frame is not reduced;
/// above, its longer side is reduced to at most 1.25 × [`REDUCED_SIZE`]); a strip does not,
/// because the reduction keeps the shorter side at 16 px or more, and its search would take
/// seconds to minutes (a fuzzed JPEG whose width byte was corrupt: 59688×30 px, 10 s).
pub const MAX_REDUCED_PIXELS: u64 = 4 * REDUCED_SIZE as u64 * REDUCED_SIZE as u64;

/// The rectangle a search covers: the ROI clamped to the frame, or the whole frame; an error
/// when less than 16×16 px would remain, or when it is so elongated that its reduced image
/// would exceed [`MAX_REDUCED_PIXELS`]. Every backend searches the same area.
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
    let factor = background::reduction_factor(roi.w, roi.h, REDUCED_SIZE) as u64;
    let reduced_px = (roi.w as u64 / factor) * (roi.h as u64 / factor);
    if reduced_px > MAX_REDUCED_PIXELS {
        return Err(format!(
            "the searched area, {}×{} px, is too elongated to measure (reduced for the hole \
             search it keeps {reduced_px} px, above {MAX_REDUCED_PIXELS})",
            roi.w, roi.h
        ));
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
    let cands = all_candidates(&reduced, factor, opts);
    let Some(best) = cands.first() else {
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
    let frame = Frame {
        gray,
        reduced: &reduced,
        factor,
        roi,
        opts,
    };
    // A candidate whose rim cannot be confirmed (an inner grey level of a shaded hole, say)
    // hands over to the next: the same hole at another level, or another object.
    let viable: Vec<&candidates::Candidate> = cands
        .iter()
        .filter(|c| c.score >= MIN_CANDIDATE_SCORE)
        .collect();
    let mut first_reason = None;
    for (i, cand) in viable.iter().take(MAX_REFINE_ATTEMPTS).enumerate() {
        match refine(&frame, cand, &cands) {
            Detection::Found(fit) => {
                let mut fit = widest_confirmed(&frame, fit, &viable[i + 1..], &cands);
                fit.rival = rival(&frame, &fit, &viable, &cands);
                return Ok(Detection::Found(fit));
            }
            Detection::NoHole(reason) => {
                first_reason.get_or_insert(reason);
            }
        }
    }
    Ok(Detection::NoHole(
        first_reason.expect("the best candidate was tried"),
    ))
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

/// What every rim search of a frame shares.
struct Frame<'a, P: GreyPixel> {
    gray: &'a GreyImage<P>,
    reduced: &'a background::Reduced,
    factor: usize,
    roi: Roi,
    opts: &'a SegmentOptions,
}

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
        if let Detection::Found(fit) = refine(frame, cand, all) {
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
        .filter_map(|c| match refine(frame, c, all) {
            Detection::Found(fit) => Some(Rival {
                ellipse: fit.ellipse,
                evidence_ratio: fit.rim_evidence / found.rim_evidence,
            }),
            Detection::NoHole(_) => None,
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

impl<P: GreyPixel> Frame<'_, P> {
    /// A reduced-image ellipse at full resolution.
    fn full_resolution(&self, e: &Ellipse) -> Ellipse {
        let k = self.factor as f64;
        Ellipse::new(
            self.reduced.to_full(e.center_x_px) + self.roi.x as f64,
            self.reduced.to_full(e.center_y_px) + self.roi.y as f64,
            e.r1_px * k,
            e.r2_px * k,
            e.angle_rad,
        )
    }

    fn bounds(&self) -> (f64, f64, f64, f64) {
        let r = self.roi;
        (
            r.x as f64,
            r.y as f64,
            (r.x + r.w) as f64,
            (r.y + r.h) as f64,
        )
    }

    /// Rim points along `n` normals of `guide` (windows moved by `centres`), with the index of
    /// the normal each was found on; edges weaker than a fifth of the median are left out.
    fn locate(
        &self,
        guide: &Ellipse,
        n: usize,
        centres: Option<&[f64]>,
        half_width_px: f64,
        outward_sign: f32,
        coarse: bool,
    ) -> Vec<(usize, rim::RimPoint)> {
        let found = rim::search(
            self.gray,
            guide,
            n,
            centres,
            &rim::RimSearch {
                half_width_px,
                outward_sign,
                bounds: self.bounds(),
                coarse,
            },
        );
        consistent_steps(strong_points(&found), outward_sign)
    }
}

/// A rim point lies on the step from hole to tissue: the grey levels on its two sides are in
/// the ratio of the hole's to the tissue's (a ratio that the illumination, common to both
/// sides, leaves alone). Points whose ratio is far from the median of the rim are on another
/// step: the edge of a flap over the hole (flap on the inner side), the flap's own outline
/// over the tissue, a hair's edge, a highlight. Far means beyond [`STEP_SIGMAS`] robust standard
/// deviations of the ratio, and never closer than [`STEP_MIN_TOLERANCE`] of the contrast.
fn consistent_steps(
    points: Vec<(usize, rim::RimPoint)>,
    outward_sign: f32,
) -> Vec<(usize, rim::RimPoint)> {
    let ratio = |p: &rim::RimPoint| {
        let (dark, bright) = if outward_sign > 0.0 {
            (p.inner, p.outer)
        } else {
            (p.outer, p.inner)
        };
        f64::from(dark) / f64::from(bright).max(1e-9)
    };
    let ratios: Vec<f64> = points.iter().map(|(_, p)| ratio(p)).collect();
    if ratios.len() < 12 {
        return points;
    }
    let median = crate::stats::median(&ratios);
    let deviations: Vec<f64> = ratios.iter().map(|q| (q - median).abs()).collect();
    let sigma = 1.4826 * crate::stats::median(&deviations);
    let tolerance = (STEP_SIGMAS * sigma).max(STEP_MIN_TOLERANCE * (1.0 - median).abs());
    points
        .into_iter()
        .zip(ratios)
        .filter(|(_, q)| (q - median).abs() <= tolerance)
        .map(|(p, _)| p)
        .collect()
}

/// Rim points whose side-to-side grey ratio is within this many robust standard deviations of
/// the rim's median ratio are on the hole's own step.
const STEP_SIGMAS: f64 = 4.0;
/// …and always within this fraction of the rim's contrast (1 − median ratio), for rims so even
/// that their ratios hardly scatter.
const STEP_MIN_TOLERANCE: f64 = 0.15;

/// Measure the rim around one candidate: a coarse pass to correct the reduced image's ellipse,
/// a pass over a band wide enough for the rim's lobes, then a narrow pass along the smooth rim
/// that pass found (see [`rim_model`]).
fn refine<P: GreyPixel>(
    frame: &Frame<P>,
    best: &candidates::Candidate,
    cands: &[candidates::Candidate],
) -> Detection {
    let mut flags = candidate_flags(best, cands);
    let e0 = frame.full_resolution(&best.ellipse);
    let outward_sign = if best.polarity == Polarity::Bright {
        -1.0
    } else {
        1.0
    };
    let no_points = |found: usize| {
        Detection::NoHole(format!(
            "only {found} rim points found around the candidate at ({:.0}, {:.0})",
            e0.center_x_px, e0.center_y_px
        ))
    };
    // 1. The guide: the reduced image knows the rim to about a block. Its consensus admits the
    //    lobes of a torn rim (a share of the radius), since it only has to land near the rim.
    let k = frame.factor as f64;
    let n = normals(&e0, GUIDE_SPACING_PX);
    let points = frame.locate(&e0, n, None, 2.0 * k + 5.0, outward_sign, true);
    if points.len() < 12 {
        return no_points(points.len());
    }
    let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
    let radius0 = (e0.r1_px * e0.r2_px).sqrt();
    let guide = match fit_robust(
        &xy,
        &RobustOptions {
            inlier_threshold_px: (0.5 * rim_model::MAX_IRREGULARITY * radius0).max(2.0),
            max_trials: 500,
            seed: 0x0e11_fa5e,
            min_inlier_fraction: 0.3,
            geometric: false,
        },
    ) {
        Ok(r) => r.fit.ellipse,
        Err(e) => return Detection::NoHole(format!("rim does not fit an ellipse: {e}")),
    };
    // 2. The whole rim, in a band that holds its lobes.
    let radius = (guide.r1_px * guide.r2_px).sqrt();
    let band = rim_model::MAX_IRREGULARITY * radius + BAND_MARGIN_PX;
    let n = normals(&guide, RIM_SPACING_PX);
    let points = frame.locate(&guide, n, None, band, outward_sign, false);
    if points.len() < 12 {
        return no_points(points.len());
    }
    let model_opts = rim_model::RimModelOptions::default();
    let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
    let model = match rim_model::fit_rim(&xy, &guide, &model_opts) {
        Ok(m) => m,
        Err(e) => return Detection::NoHole(format!("rim does not fit an ellipse: {e}")),
    };
    // 3. Along the smooth rim, in a band that follows its scatter: where a hair or a highlight
    //    hid the rim from the wide pass, the rim's own weaker edge is found here.
    let guide = model.ellipse;
    let n = normals(&guide, RIM_SPACING_PX);
    let params = rim::arc_length_parameters(&guide, n);
    let centres: Vec<f64> = params.iter().map(|&t| model.lobes.at(t)).collect();
    let band = (NARROW_BAND_SIGMAS * model.scatter_px).max(MIN_NARROW_BAND_PX);
    let points = frame.locate(&guide, n, Some(&centres), band, outward_sign, false);
    if points.len() < 12 {
        return no_points(points.len());
    }
    let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
    let model = match rim_model::fit_rim(&xy, &guide, &model_opts) {
        Ok(m) => m,
        Err(e) => return Detection::NoHole(format!("rim does not fit an ellipse: {e}")),
    };
    // The rim of a hole confirms its blob; a rim that wandered far from it belongs to something
    // else (a follicle's halo, a wrinkle), so there is no hole to report.
    let ellipse = model.ellipse;
    let size_ratio = (ellipse.r1_px * ellipse.r2_px / (e0.r1_px * e0.r2_px)).sqrt();
    let shift = (ellipse.center_x_px - e0.center_x_px).hypot(ellipse.center_y_px - e0.center_y_px);
    if !(0.67..=1.5).contains(&size_ratio) || shift > 0.5 * radius0 {
        return Detection::NoHole(format!(
            "the rim found does not confirm the candidate at ({:.0}, {:.0}): size ratio {size_ratio:.2}, shift {shift:.0} px",
            e0.center_x_px, e0.center_y_px
        ));
    }
    let accepted = model.accepted.iter().filter(|&&a| a).count();
    let rim_coverage = accepted as f64 / n as f64;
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
    if model.scatter_px > HIGH_RESIDUAL_PX {
        flags.push(Flag::HighResidual);
    }
    if !inside(&ellipse, frame.roi) {
        flags.push(Flag::TouchesBorder);
    }
    if let Some(r0) = frame.opts.expected_radius_px {
        let ratio = (ellipse.r1_px * ellipse.r2_px).sqrt() / r0;
        if !(PLAUSIBLE_SIZE_RATIO.0..=PLAUSIBLE_SIZE_RATIO.1).contains(&ratio) {
            flags.push(Flag::ImplausibleSize);
        }
    }
    flags.sort();
    let spacing_px = guide.perimeter_px() / n as f64;
    let on_rim: Vec<&(usize, rim::RimPoint)> = points
        .iter()
        .zip(&model.accepted)
        .filter_map(|(p, &ok)| ok.then_some(p))
        .collect();
    let mut offsets: Vec<Option<f64>> = vec![None; n];
    let mut rim_evidence = 0.0;
    for (i, p) in &on_rim {
        offsets[*i] = Some(ellipse.signed_distance(p.x, p.y));
        rim_evidence += p.strength as f64 * spacing_px;
    }
    // The rim's own parameters on the final ellipse, for its enclosed area.
    let rim_params: Vec<f64> = params
        .iter()
        .zip(&centres)
        .map(|(&t, &c)| {
            let (x, y) = guide.point_at(t);
            let (nx, ny) = guide.outward_normal_at(t);
            model.parameter_of(x + c * nx, y + c * ny)
        })
        .collect();
    let area_rim_px2 = rim_model::enclosed_area_px2(&model, &rim_params, &offsets);
    let rim_points: Vec<(usize, f64, f64)> = on_rim.iter().map(|(i, p)| (*i, p.x, p.y)).collect();
    let uncertainty = uncertainty::uncertainty(&uncertainty::RimEvidence {
        ellipse: &ellipse,
        lobes: &model.lobes,
        points: &rim_points,
        normal_params: &rim::arc_length_parameters(&ellipse, n),
        edge_position_se_px: uncertainty::edge_position_se_px(blur_px(
            on_rim.iter().map(|(_, p)| p),
        )),
    });
    let rim = points
        .into_iter()
        .zip(&model.accepted)
        .map(|((_, point), &accepted)| ClassifiedRimPoint { point, accepted })
        .collect();
    Detection::Found(HoleFit {
        ellipse,
        fit_rms_px: model.rms_px,
        rim_coverage,
        flags,
        polarity: best.polarity,
        rim,
        area_rim_px2,
        irregularity_pct: 100.0 * model.rms_px / (ellipse.r1_px * ellipse.r2_px).sqrt(),
        rim_evidence,
        uncertainty,
        rival: None,
        cracks: Vec::new(),
    })
}

/// The optical blur (Gaussian σ, px) of the edge the rim points were located on. A step of
/// contrast C blurred to a Gaussian of standard deviation σ has a steepest slope of
/// C/(σ√(2π)), so σ = C/(√(2π)·slope), with C the difference of the levels either side; the
/// median over the points. The rim search's own smoothing, interpolation and difference
/// stencil ([`rim::SEARCH_BLUR_VARIANCE_PX2`]) are taken out in quadrature.
pub(crate) fn blur_px<'a>(points: impl Iterator<Item = &'a rim::RimPoint>) -> f64 {
    let widths: Vec<f64> = points
        .filter(|p| p.strength > 0.0)
        .map(|p| {
            f64::from((p.outer - p.inner).abs())
                / (std::f64::consts::TAU.sqrt() * f64::from(p.strength))
        })
        .collect();
    if widths.is_empty() {
        return 0.0;
    }
    let width = crate::stats::median(&widths);
    (width * width - rim::SEARCH_BLUR_VARIANCE_PX2)
        .max(0.0)
        .sqrt()
}

/// Beyond the lobes, the wide pass's band also covers the guide's own error (px).
const BAND_MARGIN_PX: f64 = 3.0;
/// The narrow pass searches ± this many of the wide pass's robust standard deviations…
const NARROW_BAND_SIGMAS: f64 = 5.0;
/// … and never less than this (px): the edge's own blur moves its maximum by about a pixel.
const MIN_NARROW_BAND_PX: f64 = 2.0;

/// Normals for one per `spacing_px` of the ellipse's perimeter.
fn normals(e: &Ellipse, spacing_px: f64) -> usize {
    ((e.perimeter_px() / spacing_px).round() as usize).clamp(64, 4096)
}

/// The flags a candidate earns before its rim is measured.
fn candidate_flags(best: &candidates::Candidate, cands: &[candidates::Candidate]) -> Vec<Flag> {
    let mut flags = Vec::new();
    let distinct_rival = cands.iter().filter(|c| !std::ptr::eq(*c, best)).any(|c| {
        let d = (c.ellipse.center_x_px - best.ellipse.center_x_px)
            .hypot(c.ellipse.center_y_px - best.ellipse.center_y_px);
        c.score > RIVAL_SCORE_RATIO * best.score && d > best.ellipse.r1_px.max(c.ellipse.r1_px)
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
    flags
}

/// Located points whose edge is at least a fifth as strong as the median, with the index of
/// their normal: weaker maxima are texture where the rim is hidden (under a flap), not the rim.
fn strong_points(found: &[Option<rim::RimPoint>]) -> Vec<(usize, rim::RimPoint)> {
    let mut strengths: Vec<f32> = found.iter().flatten().map(|p| p.strength).collect();
    if strengths.is_empty() {
        return Vec::new();
    }
    let floor = 0.2 * crate::stats::upper_median(&mut strengths);
    found
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.filter(|p| p.strength >= floor).map(|p| (i, p)))
        .collect()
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
    fn a_strip_is_refused_before_the_search() {
        // The shape tests/fuzz.rs (images_mutated_valid_files) found: a JPEG whose width byte
        // was corrupt decoded to 59688×30 px, and the search took 10 s.
        let err = searched_area(None, 59688, 30).unwrap_err();
        assert!(err.contains("59688×30 px, is too elongated"), "{err}");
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
