//! Hole candidates on the flattened, reduced image.
//!
//! A hole is not simply the darkest or largest blob: pores, follicles, hairs, wrinkles and dark
//! vignetted corners are dark too. Candidates come from several thresholds of the contrast
//! image, opened to cut thin structures (hairs, cracks, wrinkles) away from the hole, and are
//! scored by how elliptical, how contrasted and how plausibly sized they are, and whether they
//! stay clear of the frame border.

use super::background::Reduced;
use super::Polarity;
use crate::ellipse::{fit_robust, Ellipse, RobustOptions};
use image::Luma;

/// A hole candidate, in reduced-image coordinates.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Whether the candidate is darker or brighter than the tissue.
    pub polarity: Polarity,
    /// Ellipse robustly fitted to the candidate's outline (reduced pixels).
    pub ellipse: Ellipse,
    /// Overall plausibility; higher is better.
    pub score: f64,
    /// Mean contrast inside: 1 − hole/tissue brightness for dark holes, hole/tissue − 1 for bright.
    pub contrast: f64,
}

/// Search parameters.
#[derive(Debug, Clone, Copy)]
pub struct CandidateOptions {
    /// Expected equivalent radius √(r1·r2) of a hole, in reduced pixels (the size prior).
    pub expected_radius: Option<f64>,
    /// Regions with fewer pixels are not fitted at all (at least [`MIN_REGION_PX`]): a caller
    /// that keeps only large candidates says so here, and the small regions cost nothing.
    pub min_region_px: usize,
}

/// The smallest region fitted: fewer pixels do not make an outline an ellipse can be fitted
/// to with any confidence.
pub const MIN_REGION_PX: usize = 20;

const MAX_PER_THRESHOLD: usize = 6;
/// Without a scale, the smallest hole considered: equivalent radius as a fraction of the searched
/// area's shorter side. At the stereo microscope's lowest zoom a 2 mm hole still spans about a
/// tenth of the field; follicles and pores are smaller.
const MIN_RADIUS_FRACTION_NO_PRIOR: f64 = 0.04;
/// With a scale the size prior decides, and only specks are excluded outright.
const MIN_RADIUS_FRACTION_PRIOR: f64 = 0.01;
/// Without a scale, holes are expected to be substantial: the size score grows as the square of
/// the equivalent radius up to this fraction of the shorter side, so pores and follicles lose.
const NO_PRIOR_FULL_SIZE_FRACTION: f64 = 0.12;
/// Needle holes are ellipses, not slits or lines: blobs flatter than this are hairs or wrinkles.
const MIN_ASPECT: f64 = 0.2;

/// Candidates of one polarity, best first.
pub fn find(flat: &Reduced, polarity: Polarity, opts: &CandidateOptions) -> Vec<Candidate> {
    let contrast: Vec<f32> = match polarity {
        Polarity::Bright => flat.data.iter().map(|q| q - 1.0).collect(),
        _ => flat.data.iter().map(|q| 1.0 - q).collect(),
    };
    let mut levels = vec![0.25f32, 0.4, 0.55];
    if let Some(t) = otsu(&contrast) {
        if t > 0.12 {
            levels.push(t);
        }
    }
    // Under dark-field light a bright hole can be tens of times the background; fixed levels
    // then sit in the glow between neighbouring objects, so add levels relative to the top.
    let top =
        crate::stats::percentile(&contrast, 0.995, crate::stats::PercentileRule::Lower) as f32;
    if top > 1.5 {
        levels.extend([0.35 * top, 0.55 * top, 0.75 * top]);
    }
    let min_side = flat.width.min(flat.height) as f64;
    let min_radius = match opts.expected_radius {
        Some(_) => MIN_RADIUS_FRACTION_PRIOR,
        None => MIN_RADIUS_FRACTION_NO_PRIOR,
    } * min_side;
    let min_radius = min_radius.max(3.0);
    let opening = match opts.expected_radius {
        Some(r) => ((r / 12.0).round() as u8).clamp(1, 3),
        None => 2,
    };
    let mut out: Vec<Candidate> = Vec::new();
    for &level in &levels {
        let mut mask: Vec<u8> = contrast
            .iter()
            .map(|&c| if c > level { 255 } else { 0 })
            .collect();
        super::morphology::open_square(&mut mask, flat.width, flat.height, opening as usize);
        let labelled = crate::labelling::fill_holes_and_label(&mut mask, flat.width, flat.height);
        let stats = region_stats(&labelled, &contrast);
        let labels = labelled.labels;
        let mut ranked: Vec<&Region> = stats
            .iter()
            .filter(|r| {
                r.n >= MIN_REGION_PX.max(opts.min_region_px) && r.equivalent_radius() >= min_radius
            })
            .collect();
        ranked.sort_by_key(|r| std::cmp::Reverse(r.n));
        for region in ranked.into_iter().take(MAX_PER_THRESHOLD) {
            if let Some(c) = score_region(region, &labels, polarity, opts, min_side) {
                out.push(c);
            }
        }
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    dedupe(out)
}

/// Keep the best candidate of each location and size (the same hole appears at several
/// thresholds; a shaded hole's inner levels give smaller ellipses at the same place, kept as
/// alternatives in case the best one's rim cannot be confirmed).
fn dedupe(sorted: Vec<Candidate>) -> Vec<Candidate> {
    let mut kept: Vec<Candidate> = Vec::new();
    for c in sorted {
        let radius = |e: &Ellipse| (e.r1_px * e.r2_px).sqrt();
        let same = kept.iter().any(|k| {
            let d = (k.ellipse.center_x_px - c.ellipse.center_x_px)
                .hypot(k.ellipse.center_y_px - c.ellipse.center_y_px);
            let size = (radius(&k.ellipse) / radius(&c.ellipse)).ln().abs();
            k.polarity == c.polarity && d < 0.5 * k.ellipse.r2_px.max(c.ellipse.r2_px) && size < 0.1
        });
        if !same {
            kept.push(c);
        }
    }
    kept
}

#[derive(Debug, Clone, Default)]
struct Region {
    label: u32,
    n: usize,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
    contrast_sum: f64,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    touches_border: bool,
}

impl Region {
    fn equivalent_radius(&self) -> f64 {
        (self.n as f64 / std::f64::consts::PI).sqrt()
    }

    /// The ellipse with the region's centroid and second moments (a uniform ellipse of semi-axes
    /// a, b has variances a²/4 and b²/4 along its axes).
    fn moment_ellipse(&self) -> Ellipse {
        let n = self.n as f64;
        let (mx, my) = (self.sx / n, self.sy / n);
        let cxx = self.sxx / n - mx * mx;
        let cyy = self.syy / n - my * my;
        let cxy = self.sxy / n - mx * my;
        let tr = cxx + cyy;
        let det = cxx * cyy - cxy * cxy;
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let l1 = (tr / 2.0 + disc).max(1e-6);
        let l2 = (tr / 2.0 - disc).max(1e-6);
        let angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        Ellipse::new(mx, my, 2.0 * l1.sqrt(), 2.0 * l2.sqrt(), angle)
    }
}

fn region_stats(labelled: &crate::labelling::Labelling, contrast: &[f32]) -> Vec<Region> {
    let (w, h) = labelled.labels.dimensions();
    let mut regions = vec![Region::default(); labelled.count as usize];
    for run in &labelled.runs {
        let r = &mut regions[run.label as usize - 1];
        if r.n == 0 {
            r.label = run.label;
            (r.x0, r.y0, r.x1, r.y1) = (run.x0, run.y, run.x1 - 1, run.y);
        }
        // Closed forms over the run's columns x0 … x1 − 1.
        let len = (run.x1 - run.x0) as f64;
        let (a, b) = (run.x0 as f64, (run.x1 - 1) as f64);
        let sum_x = len * (a + b) / 2.0;
        let sum_xx = (b * (b + 1.0) * (2.0 * b + 1.0) - (a - 1.0) * a * (2.0 * a - 1.0)) / 6.0;
        let fy = run.y as f64;
        r.n += run.x1 as usize - run.x0 as usize;
        r.sx += sum_x;
        r.sy += len * fy;
        r.sxx += sum_xx;
        r.sxy += fy * sum_x;
        r.syy += len * fy * fy;
        let row = run.y as usize * w as usize;
        r.contrast_sum += contrast[row + run.x0 as usize..row + run.x1 as usize]
            .iter()
            .map(|&c| c as f64)
            .sum::<f64>();
        r.x0 = r.x0.min(run.x0);
        r.x1 = r.x1.max(run.x1 - 1);
        r.y1 = r.y1.max(run.y);
        if run.x0 == 0 || run.y == 0 || run.x1 == w || run.y + 1 == h {
            r.touches_border = true;
        }
    }
    regions
}

/// A region as a hole candidate: its outline's robust ellipse scored by shape, contrast, size
/// and distance from the border, or `None` when it is no plausible hole (too few outline
/// pixels, no consensus ellipse, too small or too large, flatter than [`MIN_ASPECT`]).
fn score_region(
    region: &Region,
    labels: &image::ImageBuffer<Luma<u32>, Vec<u32>>,
    polarity: Polarity,
    opts: &CandidateOptions,
    min_side: f64,
) -> Option<Candidate> {
    let outline = outline(region, labels);
    if outline.len() < MIN_OUTLINE_PX {
        return None;
    }
    let (ellipse, inlier_fraction) = outline_ellipse(&outline)?;
    if !(ellipse.r2_px > MIN_CANDIDATE_R2_PX && ellipse.r1_px < MAX_R1_SIDES * min_side) {
        return None;
    }
    let aspect = ellipse.r2_px / ellipse.r1_px;
    if aspect < MIN_ASPECT {
        return None;
    }
    let overlap = iou(region, labels, &region.moment_ellipse());
    let contrast = region.contrast_sum / region.n as f64;
    let contrast_score = (contrast / FULL_CONTRAST).min(1.0);
    let size_score = size_score((ellipse.r1_px * ellipse.r2_px).sqrt(), opts, min_side);
    let shape_score = overlap * inlier_fraction * (aspect / FULL_SCORE_ASPECT).min(1.0);
    let border_score = if region.touches_border {
        BORDER_SCORE
    } else {
        1.0
    };
    Some(Candidate {
        polarity,
        ellipse,
        score: shape_score * contrast_score * size_score * border_score,
        contrast,
    })
}

/// Fewer outline pixels than this give no ellipse worth scoring.
const MIN_OUTLINE_PX: usize = 12;
/// A candidate's minor semi-axis must exceed this (reduced px)…
const MIN_CANDIDATE_R2_PX: f64 = 2.0;
/// … and its major semi-axis stay under this many shorter sides of the searched area.
const MAX_R1_SIDES: f64 = 2.0;
/// A mean contrast of this much scores fully.
const FULL_CONTRAST: f64 = 0.3;
/// An aspect ratio r2/r1 of this much or rounder scores fully.
const FULL_SCORE_ASPECT: f64 = 0.35;
/// The score of a region that touches the border of the searched area, as a share.
const BORDER_SCORE: f64 = 0.25;
/// With a size prior, the score falls as a log-normal of this standard deviation (in ln
/// radius) about the expected radius.
const SIZE_PRIOR_LN_SD: f64 = 0.45;

/// The region's outline pixels: its pixels with a 4-neighbour outside it, except those on the
/// frame edge, which is where the search area cuts the region, not where the region ends.
fn outline(region: &Region, labels: &image::ImageBuffer<Luma<u32>, Vec<u32>>) -> Vec<(f64, f64)> {
    let (w, h) = labels.dimensions();
    let mut outline = Vec::new();
    for y in region.y0..=region.y1 {
        for x in region.x0..=region.x1 {
            if labels.get_pixel(x, y)[0] != region.label {
                continue;
            }
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                continue;
            }
            let is_edge = [(0i32, -1i32), (0, 1), (-1, 0), (1, 0)]
                .iter()
                .any(|(dx, dy)| {
                    labels.get_pixel((x as i32 + dx) as u32, (y as i32 + dy) as u32)[0]
                        != region.label
                });
            if is_edge {
                outline.push((x as f64, y as f64));
            }
        }
    }
    outline
}

/// The consensus ellipse of an outline, grown by the half pixel its pixel centres lie inside
/// the region's edge, and the share of the outline on it.
fn outline_ellipse(outline: &[(f64, f64)]) -> Option<(Ellipse, f64)> {
    let robust = fit_robust(
        outline,
        &RobustOptions {
            inlier_threshold_px: OUTLINE_INLIER_PX,
            max_trials: OUTLINE_TRIALS,
            seed: OUTLINE_SEED,
            min_inlier_fraction: OUTLINE_MIN_INLIER_FRACTION,
            geometric: false,
        },
    )
    .ok()?;
    let inlier_fraction =
        robust.inliers.iter().filter(|&&i| i).count() as f64 / outline.len() as f64;
    let fitted = robust.fit.ellipse;
    let ellipse = Ellipse::new(
        fitted.center_x_px,
        fitted.center_y_px,
        fitted.r1_px + 0.5,
        fitted.r2_px + 0.5,
        fitted.angle_rad,
    );
    Some((ellipse, inlier_fraction))
}

/// The outline's consensus keeps pixels within this distance (reduced px) of one ellipse: a
/// pixel grid's own staircase, plus the blur of the reduced image.
const OUTLINE_INLIER_PX: f64 = 1.5;
/// Consensus trials, the fixed seed (a frame always gives the same candidates), and the share
/// of the outline the ellipse must hold.
const OUTLINE_TRIALS: usize = 300;
const OUTLINE_SEED: u64 = 0x5eed;
const OUTLINE_MIN_INLIER_FRACTION: f64 = 0.4;

/// How plausible a hole of equivalent radius `radius` (reduced px) is: a log-normal about the
/// expected radius with a size prior, and without one a score growing as the square of the
/// radius up to [`NO_PRIOR_FULL_SIZE_FRACTION`] of the shorter side.
fn size_score(radius: f64, opts: &CandidateOptions, min_side: f64) -> f64 {
    match opts.expected_radius {
        Some(r0) => {
            let z = (radius / r0).ln() / SIZE_PRIOR_LN_SD;
            (-0.5 * z * z).exp()
        }
        None => (radius / (NO_PRIOR_FULL_SIZE_FRACTION * min_side))
            .min(1.0)
            .powi(2),
    }
}

/// Intersection over union of a region and an ellipse.
fn iou(region: &Region, labels: &image::ImageBuffer<Luma<u32>, Vec<u32>>, e: &Ellipse) -> f64 {
    let (w, h) = labels.dimensions();
    // The region's box joined with the square of side 2·(⌈r1⌉ + 1) around the ellipse, in
    // the frame: every pixel either of them covers.
    let ext = e.r1_px.ceil() as i64 + 1;
    let x0 = (region.x0 as i64).min(e.center_x_px as i64 - ext).max(0) as u32;
    let y0 = (region.y0 as i64).min(e.center_y_px as i64 - ext).max(0) as u32;
    let x1 = (region.x1 as i64)
        .max(e.center_x_px as i64 + ext)
        .min(w as i64 - 1) as u32;
    let y1 = (region.y1 as i64)
        .max(e.center_y_px as i64 + ext)
        .min(h as i64 - 1) as u32;
    let (s, c) = e.angle_rad.sin_cos();
    let (mut inter, mut union) = (0usize, 0usize);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let dx = x as f64 - e.center_x_px;
            let dy = y as f64 - e.center_y_px;
            let u = (dx * c + dy * s) / e.r1_px;
            let v = (-dx * s + dy * c) / e.r2_px;
            let in_e = u * u + v * v <= 1.0;
            let in_r = labels.get_pixel(x, y)[0] == region.label;
            inter += (in_e && in_r) as usize;
            union += (in_e || in_r) as usize;
        }
    }
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// Otsu's threshold (Otsu 1979) of contrast values in [0, 1.5], if the histogram is not flat.
pub(super) fn otsu(values: &[f32]) -> Option<f32> {
    const BINS: usize = 256;
    const TOP: f32 = 1.5;
    let mut hist = [0u64; BINS];
    for &v in values {
        // Through u32, which holds every bin, because a saturating cast to u32 takes half the
        // instructions of one to usize; this runs for every pixel of every search.
        let b = ((v.clamp(0.0, TOP) / TOP) * (BINS - 1) as f32) as u32 as usize;
        hist[b] += 1;
    }
    let total: u64 = hist.iter().sum();
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut sum0) = (0u64, 0f64);
    let (mut best, mut best_t) = (0f64, None);
    for (t, &c) in hist.iter().enumerate() {
        w0 += c;
        sum0 += t as f64 * c as f64;
        let w1 = total - w0;
        if w0 == 0 || w1 == 0 {
            continue;
        }
        let m0 = sum0 / w0 as f64;
        let m1 = (sum_all - sum0) / w1 as f64;
        let between = w0 as f64 * w1 as f64 * (m0 - m1).powi(2);
        if between > best {
            best = between;
            best_t = Some((t as f32 + 0.5) / (BINS - 1) as f32 * TOP);
        }
    }
    best_t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_moments_from_runs_equal_those_summed_over_pixels() {
        let (w, h) = (64usize, 48usize);
        let blob = Ellipse::new(30.3, 20.6, 17.0, 9.0, 0.7);
        let mut mask: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let on = blob.signed_distance(x, y) < 0.0 || (x > 55.0 && y > 40.0);
                if on {
                    255
                } else {
                    0
                }
            })
            .collect();
        let contrast: Vec<f32> = (0..w * h).map(|i| (i % 7) as f32 * 0.1).collect();
        let lab = crate::labelling::fill_holes_and_label(&mut mask, w, h);
        let regions = region_stats(&lab, &contrast);
        assert_eq!(regions.len(), 2);
        for r in &regions {
            let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy, mut c) =
                (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
            for (x, y, p) in lab.labels.enumerate_pixels() {
                if p[0] != r.label {
                    continue;
                }
                let (fx, fy) = (x as f64, y as f64);
                n += 1;
                sx += fx;
                sy += fy;
                sxx += fx * fx;
                sxy += fx * fy;
                syy += fy * fy;
                c += contrast[y as usize * w + x as usize] as f64;
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            assert_eq!(r.n, n);
            for (a, b) in [
                (r.sx, sx),
                (r.sy, sy),
                (r.sxx, sxx),
                (r.sxy, sxy),
                (r.syy, syy),
                (r.contrast_sum, c),
            ] {
                assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
            }
            assert_eq!((r.x0, r.y0, r.x1, r.y1), (x0, y0, x1, y1));
            assert_eq!(
                r.touches_border,
                x1 + 1 == w as u32 || y1 + 1 == h as u32 || x0 == 0 || y0 == 0
            );
        }
    }

    #[test]
    fn otsu_splits_two_modes() {
        let mut v = vec![0.1f32; 500];
        v.extend(std::iter::repeat_n(0.7f32, 300));
        let t = otsu(&v).unwrap();
        assert!(t > 0.1 && t < 0.7, "{t}");
    }

    #[test]
    fn the_elliptical_hole_beats_pores_and_a_hair() {
        let (w, h) = (300usize, 220usize);
        let hole = Ellipse::new(170.0, 120.0, 60.0, 40.0, 0.4);
        let data: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let pore = (x - 40.0).hypot(y - 40.0) < 5.0 || (x - 250.0).hypot(y - 30.0) < 6.0;
                let hair = (y - 0.6 * x - 10.0).abs() < 1.0;
                if hole.signed_distance(x, y) < 0.0 {
                    0.3
                } else if pore || hair {
                    0.5
                } else {
                    1.0
                }
            })
            .collect();
        let flat = Reduced {
            width: w,
            height: h,
            factor: 1,
            data,
        };
        let found = find(
            &flat,
            Polarity::Dark,
            &CandidateOptions {
                expected_radius: None,
                min_region_px: 0,
            },
        );
        let best = &found[0];
        assert!((best.ellipse.center_x_px - 170.0).abs() < 1.0, "{best:?}");
        assert!((best.ellipse.r1_px - 60.0).abs() < 2.0, "{best:?}");
        assert!(found.iter().skip(1).all(|c| c.score < 0.5 * best.score));
    }
}
