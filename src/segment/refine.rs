//! The rim stage: from a candidate blob of the reduced image to a measured hole.
//!
//! Three passes along normals of an ellipse, each refitting what the last found (see
//! [`refine`]): a coarse guide, a wide pass whose band holds a torn rim's lobes, and a narrow
//! pass along the smooth rim ([`rim_model`]). Between them, rim points are kept only when they
//! are strong and lie on the hole's own grey-level step ([`consistent_steps`]).

use super::{
    background, candidates, flags_of, rim, rim_model, uncertainty, ClassifiedRimPoint, Flag,
    FlagEvidence, HoleFit, NoHoleReason, Polarity, Rect, SecondReading, SegmentOptions,
    Uncertainty, MIN_RIM_COVERAGE, RIVAL_SCORE_RATIO,
};
use crate::ellipse::{fit_robust, Ellipse, RobustOptions};
use crate::image_io::{GreyImage, GreyPixel};

/// Perimeter (px) per normal of the final rim pass.
pub const RIM_SPACING_PX: f64 = 3.0;

/// What every rim search of a frame shares.
pub(super) struct Frame<'a, P: GreyPixel> {
    pub(super) grey: &'a GreyImage<P>,
    pub(super) reduced: &'a background::Reduced,
    pub(super) factor: usize,
    pub(super) roi: Rect,
    pub(super) opts: &'a SegmentOptions,
}

impl<P: GreyPixel> Frame<'_, P> {
    /// A reduced-image ellipse at full resolution.
    pub(super) fn full_resolution(&self, e: &Ellipse) -> Ellipse {
        let k = self.factor as f64;
        Ellipse::new(
            self.reduced.to_full(e.center_x_px) + self.roi.x as f64,
            self.reduced.to_full(e.center_y_px) + self.roi.y as f64,
            e.r1_px * k,
            e.r2_px * k,
            e.angle_rad,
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
            self.grey,
            guide,
            n,
            centres,
            &rim::RimSearch {
                half_width_px,
                outward_sign,
                bounds: self.roi,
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
    let ratios: Vec<f64> = points
        .iter()
        .map(|(_, p)| step_ratio(p, outward_sign))
        .collect();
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

/// The grey level on a rim point's dark side over its bright side's: 1 − the ratio is the
/// step's depth, which the illumination, common to both sides, leaves alone.
fn step_ratio(p: &rim::RimPoint, outward_sign: f32) -> f64 {
    let (dark, bright) = if outward_sign > 0.0 {
        (p.inner, p.outer)
    } else {
        (p.outer, p.inner)
    };
    f64::from(dark) / f64::from(bright).max(1e-9)
}

/// Rim points whose side-to-side grey ratio is within this many robust standard deviations of
/// the rim's median ratio are on the hole's own step.
const STEP_SIGMAS: f64 = 4.0;
/// …and always within this fraction of the rim's contrast (1 − median ratio), for rims so even
/// that their ratios hardly scatter.
const STEP_MIN_TOLERANCE: f64 = 0.15;

/// Measure the rim around one candidate: a coarse pass to correct the reduced image's ellipse,
/// a pass over a band wide enough for the rim's lobes, then a narrow pass along the smooth rim
/// that pass found (see [`rim_model`]). Each pass is one function below; the error says which
/// step could not confirm the candidate.
pub(super) fn refine<P: GreyPixel>(
    frame: &Frame<P>,
    best: &candidates::Candidate,
    cands: &[candidates::Candidate],
) -> Result<HoleFit, NoHoleReason> {
    let start = frame.full_resolution(&best.ellipse);
    let outward_sign = if best.polarity == Polarity::Bright {
        -1.0
    } else {
        1.0
    };
    let pass = Pass {
        frame,
        start: &start,
        outward_sign,
    };
    let guide = pass.guide()?;
    let wide = pass.wide(&guide)?;
    let narrow = pass.narrow(&wide)?;
    confirms_candidate(&narrow.model.ellipse, &start)?;
    let rim_coverage = narrow.coverage();
    if rim_coverage < MIN_RIM_COVERAGE {
        return Err(NoHoleReason::TooLittleRim {
            coverage_pct: 100.0 * rim_coverage,
            x: narrow.model.ellipse.center_x_px,
            y: narrow.model.ellipse.center_y_px,
        });
    }
    let flags = flags_of(
        &FlagEvidence {
            ellipse: narrow.model.ellipse,
            polarity: best.polarity,
            hole_to_tissue: hole_to_tissue(best),
            rival_candidate: has_rival(best, cands),
            rim_coverage,
            scatter_px: narrow.model.scatter_px,
            candidate_touches_border: false,
            expected_radius_px: frame.opts.expected_radius_px,
        },
        frame.roi,
    );
    Ok(narrow.into_hole_fit(flags, rim_coverage, best.polarity))
}

/// One candidate's rim passes: the frame, the candidate's ellipse at full resolution, and the
/// sign of the grey-level step going outwards.
struct Pass<'a, P: GreyPixel> {
    frame: &'a Frame<'a, P>,
    start: &'a Ellipse,
    outward_sign: f32,
}

/// The narrow pass's result: what the measured hole is built from.
struct NarrowPass {
    /// The normals' ellipse (the wide pass's), their count and parameters, and the lobes'
    /// offsets along them.
    guide: Ellipse,
    n: usize,
    params: Vec<f64>,
    centres: Vec<f64>,
    points: Vec<(usize, rim::RimPoint)>,
    model: rim_model::RimModel,
    /// The rim read without its shallow-step arc, when it has one ([`without_shallow_arc`]).
    without_shallow: Option<ShallowReading>,
}

/// The rim's other reading: its points and model with the shallow-step arc left out.
struct ShallowReading {
    points: Vec<(usize, rim::RimPoint)>,
    model: rim_model::RimModel,
    /// The share of the normals whose accepted point was a shallow step.
    shallow_share: f64,
}

impl<P: GreyPixel> Pass<'_, P> {
    /// Rim points along `n` normals of `guide`, or the error when too few were found.
    fn located(
        &self,
        guide: &Ellipse,
        n: usize,
        centres: Option<&[f64]>,
        half_width_px: f64,
        coarse: bool,
    ) -> Result<Vec<(usize, rim::RimPoint)>, NoHoleReason> {
        let points = self
            .frame
            .locate(guide, n, centres, half_width_px, self.outward_sign, coarse);
        if points.len() < MIN_RIM_POINTS {
            return Err(NoHoleReason::TooFewRimPoints {
                found: points.len(),
                x: self.start.center_x_px,
                y: self.start.center_y_px,
            });
        }
        Ok(points)
    }

    /// 1. The guide: the reduced image knows the rim to about a block. Its consensus admits
    ///    the lobes of a torn rim (a share of the radius), since it only has to land near the
    ///    rim.
    fn guide(&self) -> Result<Ellipse, NoHoleReason> {
        let k = self.frame.factor as f64;
        let n = normals(self.start, GUIDE_SPACING_PX);
        let band = GUIDE_BAND_BLOCKS * k + GUIDE_BAND_MARGIN_PX;
        let points = self.located(self.start, n, None, band, true)?;
        let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
        let radius = (self.start.r1_px * self.start.r2_px).sqrt();
        let consensus = RobustOptions {
            inlier_threshold_px: (0.5 * rim_model::MAX_IRREGULARITY * radius)
                .max(GUIDE_MIN_INLIER_PX),
            max_trials: GUIDE_TRIALS,
            seed: GUIDE_SEED,
            min_inlier_fraction: GUIDE_MIN_INLIER_FRACTION,
            geometric: false,
        };
        fit_robust(&xy, &consensus)
            .map(|r| r.fit.ellipse)
            .map_err(NoHoleReason::RimNotElliptical)
    }

    /// 2. The whole rim, in a band that holds its lobes.
    fn wide(&self, guide: &Ellipse) -> Result<rim_model::RimModel, NoHoleReason> {
        let radius = (guide.r1_px * guide.r2_px).sqrt();
        let band = rim_model::MAX_IRREGULARITY * radius + BAND_MARGIN_PX;
        let n = normals(guide, RIM_SPACING_PX);
        let points = self.located(guide, n, None, band, false)?;
        let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
        rim_model::fit_rim(&xy, guide, &rim_model::RimModelOptions::default())
            .map_err(NoHoleReason::RimNotElliptical)
    }

    /// 3. Along the smooth rim, in a band that follows its scatter: where a hair or a
    ///    highlight hid the rim from the wide pass, the rim's own weaker edge is found here.
    fn narrow(&self, wide: &rim_model::RimModel) -> Result<NarrowPass, NoHoleReason> {
        let guide = wide.ellipse;
        let n = normals(&guide, RIM_SPACING_PX);
        let params = rim::arc_length_parameters(&guide, n);
        let centres: Vec<f64> = params.iter().map(|&t| wide.lobes.at(t)).collect();
        let band = (NARROW_BAND_SIGMAS * wide.scatter_px).max(MIN_NARROW_BAND_PX);
        let points = self.located(&guide, n, Some(&centres), band, false)?;
        let xy: Vec<(f64, f64)> = points.iter().map(|(_, p)| (p.x, p.y)).collect();
        let model = rim_model::fit_rim(&xy, &guide, &rim_model::RimModelOptions::default())
            .map_err(NoHoleReason::RimNotElliptical)?;
        let without_shallow = without_shallow_arc(&points, &model, &guide, n, self.outward_sign);
        Ok(NarrowPass {
            guide,
            n,
            params,
            centres,
            points,
            model,
            without_shallow,
        })
    }
}

/// A step less than this share as deep as the rim's median one (depth 1 − [`step_ratio`]) may
/// be another edge: where a tissue flap lies over the rim, its outline against the tissue is a
/// step from flap to tissue, about half as deep as the hole's. It may as well be the rim itself
/// seen through a thin flap, or under a shadow, so it is not dropped: the rim is read again
/// without it, and the two readings' difference is part of the standard error.
const SHALLOW_STEP_SHARE: f64 = 0.67;
/// Below this share of the normals, shallow steps are scattered noise of the level estimates,
/// not an arc of another edge, and are not read again.
const MIN_SHALLOW_SHARE: f64 = 0.01;

/// The rim read again without its shallow-step points (the median depth is the accepted
/// points'), when more than a few accepted points are shallow; `None` when they are not or the
/// rest cannot be fitted.
fn without_shallow_arc(
    points: &[(usize, rim::RimPoint)],
    model: &rim_model::RimModel,
    guide: &Ellipse,
    n: usize,
    outward_sign: f32,
) -> Option<ShallowReading> {
    let ratios: Vec<f64> = points
        .iter()
        .map(|(_, p)| step_ratio(p, outward_sign))
        .collect();
    let accepted: Vec<f64> = ratios
        .iter()
        .zip(&model.accepted)
        .filter_map(|(&q, &ok)| ok.then_some(q))
        .collect();
    if accepted.is_empty() {
        return None;
    }
    let min_depth = SHALLOW_STEP_SHARE * (1.0 - crate::stats::median(&accepted));
    let shallow: Vec<bool> = ratios.iter().map(|q| 1.0 - q < min_depth).collect();
    let count = shallow
        .iter()
        .zip(&model.accepted)
        .filter(|(&s, &ok)| s && ok)
        .count();
    if (count as f64) < MIN_SHALLOW_SHARE * n as f64 {
        return None;
    }
    let rest: Vec<(usize, rim::RimPoint)> = points
        .iter()
        .zip(&shallow)
        .filter_map(|(p, &s)| (!s).then_some(*p))
        .collect();
    let xy: Vec<(f64, f64)> = rest.iter().map(|(_, p)| (p.x, p.y)).collect();
    let model = rim_model::fit_rim(&xy, guide, &rim_model::RimModelOptions::default()).ok()?;
    Some(ShallowReading {
        points: rest,
        model,
        shallow_share: count as f64 / n as f64,
    })
}

/// The rim of a hole confirms its blob; a rim that wandered far from it belongs to something
/// else (a follicle's halo, a wrinkle), so there is no hole to report.
fn confirms_candidate(ellipse: &Ellipse, start: &Ellipse) -> Result<(), NoHoleReason> {
    let size_ratio = (ellipse.r1_px * ellipse.r2_px / (start.r1_px * start.r2_px)).sqrt();
    let shift_px =
        (ellipse.center_x_px - start.center_x_px).hypot(ellipse.center_y_px - start.center_y_px);
    let radius = (start.r1_px * start.r2_px).sqrt();
    let (lo, hi) = CONFIRMED_SIZE_RATIO;
    if !(lo..=hi).contains(&size_ratio) || shift_px > MAX_CONFIRMED_SHIFT * radius {
        return Err(NoHoleReason::RimNotConfirmed {
            x: start.center_x_px,
            y: start.center_y_px,
            size_ratio,
            shift_px,
        });
    }
    Ok(())
}

impl NarrowPass {
    /// The share of the normals whose point the model kept as rim.
    fn coverage(&self) -> f64 {
        let accepted = self.model.accepted.iter().filter(|&&a| a).count();
        accepted as f64 / self.n as f64
    }

    /// Each normal's kept point as its signed distance from the final ellipse (`None` where
    /// the rim was not found), and the rim evidence: edge strength times the arc each point
    /// stands for.
    fn offsets_and_evidence(&self) -> (Vec<Option<f64>>, f64) {
        let ellipse = &self.model.ellipse;
        let spacing_px = self.guide.perimeter_px() / self.n as f64;
        let mut offsets: Vec<Option<f64>> = vec![None; self.n];
        let mut rim_evidence = 0.0;
        for (i, p) in self.kept() {
            offsets[*i] = Some(ellipse.signed_distance(p.x, p.y));
            rim_evidence += f64::from(p.strength) * spacing_px;
        }
        (offsets, rim_evidence)
    }

    /// The points the model kept as rim, with their normal's index.
    fn kept(&self) -> impl Iterator<Item = &(usize, rim::RimPoint)> + Clone {
        self.points
            .iter()
            .zip(&self.model.accepted)
            .filter_map(|(p, &ok)| ok.then_some(p))
    }

    /// The area enclosed by the rim itself: the rim's own parameters on the final ellipse,
    /// with each normal's offset.
    fn enclosed_area_px2(&self, offsets: &[Option<f64>]) -> f64 {
        let model = &self.model;
        let rim_params: Vec<f64> = self
            .params
            .iter()
            .zip(&self.centres)
            .map(|(&t, &c)| {
                let (x, y) = self.guide.point_at(t);
                let (nx, ny) = self.guide.outward_normal_at(t);
                model.parameter_of(x + c * nx, y + c * ny)
            })
            .collect();
        rim_model::enclosed_area_px2(model, &rim_params, offsets)
    }

    /// The standard errors of the reading, and where the rim has a shallow-step arc, of either
    /// reading ([`uncertainty::either_reading`]).
    fn uncertainty(&self) -> Uncertainty {
        let own = reading_uncertainty(&self.model, self.kept(), self.n);
        let Some(other) = &self.without_shallow else {
            return own;
        };
        let kept = other
            .points
            .iter()
            .zip(&other.model.accepted)
            .filter_map(|(p, &ok)| ok.then_some(p));
        let theirs = reading_uncertainty(&other.model, kept, self.n);
        uncertainty::either_reading((&self.model.ellipse, &own), (&other.model.ellipse, &theirs))
    }

    fn into_hole_fit(self, flags: Vec<Flag>, rim_coverage: f64, polarity: Polarity) -> HoleFit {
        let (offsets, rim_evidence) = self.offsets_and_evidence();
        let area_rim_px2 = self.enclosed_area_px2(&offsets);
        let uncertainty = self.uncertainty();
        let ellipse = self.model.ellipse;
        let second_reading = self.without_shallow.as_ref().map(|o| SecondReading {
            shallow_share: o.shallow_share,
            area_difference_pct: 100.0 * (o.model.ellipse.area_px2() / ellipse.area_px2() - 1.0),
        });
        let rim = self
            .points
            .into_iter()
            .zip(&self.model.accepted)
            .map(|((_, point), &accepted)| ClassifiedRimPoint { point, accepted })
            .collect();
        HoleFit {
            ellipse,
            fit_rms_px: self.model.rms_px,
            rim_coverage,
            flags,
            polarity,
            rim,
            area_rim_px2,
            irregularity_pct: 100.0 * self.model.rms_px / (ellipse.r1_px * ellipse.r2_px).sqrt(),
            rim_evidence,
            uncertainty,
            rival: None,
            cracks: Vec::new(),
            second_reading,
        }
    }
}

/// The standard errors of one reading of the rim: its model and the points it kept, on `n`
/// normals.
fn reading_uncertainty<'a>(
    model: &rim_model::RimModel,
    kept: impl Iterator<Item = &'a (usize, rim::RimPoint)> + Clone,
    n: usize,
) -> Uncertainty {
    let ellipse = &model.ellipse;
    let rim_points: Vec<(usize, f64, f64)> = kept.clone().map(|(i, p)| (*i, p.x, p.y)).collect();
    uncertainty::uncertainty(&uncertainty::RimEvidence {
        ellipse,
        lobes: &model.lobes,
        points: &rim_points,
        normal_params: &rim::arc_length_parameters(ellipse, n),
        edge_position_se_px: uncertainty::edge_position_se_px(blur_px(kept.map(|(_, p)| p))),
    })
}

/// Fewer rim points than this on a pass leave no rim to fit.
const MIN_RIM_POINTS: usize = 12;
/// Perimeter (px) per normal of the first, guiding rim pass.
const GUIDE_SPACING_PX: f64 = 6.0;
/// The guiding pass searches ± this many reduced-image blocks (the reduced image's own
/// uncertainty about the rim)…
const GUIDE_BAND_BLOCKS: f64 = 2.0;
/// … plus this margin (px) for the edge's blur.
const GUIDE_BAND_MARGIN_PX: f64 = 5.0;
/// The guide's consensus keeps points within half the largest lobe, and never less than this
/// (px): the coarse pass locates edges to about a tenth of this.
const GUIDE_MIN_INLIER_PX: f64 = 2.0;
/// Consensus trials of the guide fit, and its fixed seed (a frame always measures the same).
const GUIDE_TRIALS: usize = 500;
const GUIDE_SEED: u64 = 0x0e11_fa5e;
/// The guide needs this share of its points on one ellipse: under a flap or a bundle of hairs
/// the rim still gives a third.
const GUIDE_MIN_INLIER_FRACTION: f64 = 0.3;
/// A measured rim confirms its candidate when its equivalent radius is within this range of
/// multiples of the candidate's…
const CONFIRMED_SIZE_RATIO: (f64, f64) = (0.67, 1.5);
/// … and its centre moved by at most this fraction of the candidate's radius.
const MAX_CONFIRMED_SHIFT: f64 = 0.5;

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

/// Whether another distinct candidate scored nearly as well (the `multiple_candidates` flag).
fn has_rival(best: &candidates::Candidate, cands: &[candidates::Candidate]) -> bool {
    cands.iter().filter(|c| !std::ptr::eq(*c, best)).any(|c| {
        let d = (c.ellipse.center_x_px - best.ellipse.center_x_px)
            .hypot(c.ellipse.center_y_px - best.ellipse.center_y_px);
        c.score > RIVAL_SCORE_RATIO * best.score && d > best.ellipse.r1_px.max(c.ellipse.r1_px)
    })
}

/// The candidate's hole-to-tissue grey ratio, from its contrast (1 − ratio for dark holes,
/// ratio − 1 for bright ones; see [`candidates::Candidate::contrast`]).
fn hole_to_tissue(c: &candidates::Candidate) -> f64 {
    match c.polarity {
        Polarity::Bright => 1.0 + c.contrast,
        _ => 1.0 - c.contrast,
    }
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
