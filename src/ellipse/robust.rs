//! Robust ellipse fit for contaminated rim points.
//!
//! RANSAC (M. A. Fischler and R. C. Bolles, "Random sample consensus", CACM 24(6), 1981) on
//! exact conics through 5 random points, scored by inlier count under the Sampson distance
//! (P. D. Sampson, "Fitting conic sections to 'very scattered' data", CGIP 18, 1982), with a
//! local-optimisation step on every new best model (O. Chum, J. Matas and J. Kittler,
//! "Locally optimized RANSAC", DAGM 2003) and the adaptive trial count of Hartley & Zisserman,
//! "Multiple View Geometry", §4.7. The consensus set is then refined by the geometric fit,
//! re-selecting inliers by exact orthogonal distance until the set is stable.

use super::direct::{hf_conic, Normalisation};
use super::{check_finite, fit_geometric, Ellipse, Fit, FitError};
use crate::rng::SplitMix64;

/// Options of [`fit_robust`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustOptions {
    /// A point is an inlier if its distance to the ellipse is at most this, px. About 3σ of the
    /// edge localisation noise; rim points from a sub-pixel edge detector warrant 1–2 px.
    pub inlier_threshold_px: f64,
    /// Upper bound on RANSAC trials; the adaptive count usually stops far earlier.
    pub max_trials: usize,
    /// Seed of the internal PRNG: equal inputs and seeds give identical results.
    pub seed: u64,
    /// The fit fails with [`FitError::TooFewInliers`] if fewer than this fraction of the points
    /// are inliers of the final ellipse.
    pub min_inlier_fraction: f64,
    /// Refine the consensus set with the geometric (orthogonal-distance) fit; `false` refits it
    /// with the direct fit instead, several times cheaper and as good where only a rough
    /// ellipse is needed (a candidate's outline, a guide for a later search), but biased
    /// inwards on noisy arcs.
    pub geometric: bool,
}

impl Default for RobustOptions {
    /// 2 px threshold, 1000 trials, a fixed seed, at least half the points as inliers (the
    /// target use has up to ~35 % outliers).
    fn default() -> Self {
        RobustOptions {
            inlier_threshold_px: 2.0,
            max_trials: 1000,
            seed: 0x0B1F_1CE5_EED5_u64,
            min_inlier_fraction: 0.5,
            geometric: true,
        }
    }
}

/// Result of [`fit_robust`].
#[derive(Debug, Clone, PartialEq)]
pub struct RobustFit {
    /// Geometric fit on the inliers; `rms_px` is over the inliers only.
    pub fit: Fit,
    /// `inliers[i]` tells whether `points[i]` was used for `fit`.
    pub inliers: Vec<bool>,
}

/// Probability of drawing at least one all-inlier sample that the adaptive trial count aims for.
const CONFIDENCE: f64 = 0.999;
/// Trials always run, so a lucky early sample on a clutter-rich set cannot stop the search.
const MIN_TRIALS: usize = 20;
/// Rounds of (geometric fit, inlier re-selection); the set is normally stable after two.
const REFINE_ROUNDS: usize = 4;
/// Minimal-sample ellipses thinner than this (minor/major) or larger than this multiple of the
/// point spread are sampling artefacts, not hole rims; rejecting them early saves scoring time.
const MIN_AXIS_RATIO: f64 = 0.05;
const MAX_AXIS_OVER_SPREAD: f64 = 20.0;

/// Fits an ellipse to points of which a minority may be outliers (hairs crossing the rim, the
/// edge of a tissue flap, cracks, clutter). Deterministic for a given `opts.seed`.
///
/// # Errors
/// [`FitError::TooFewPoints`], [`FitError::Degenerate`], [`FitError::NonFinite`] as
/// for [`super::fit_direct`]; [`FitError::NotAnEllipse`] if no sample yields an ellipse;
/// [`FitError::TooFewInliers`] if the consensus is below `opts.min_inlier_fraction`;
/// [`FitError::NonFinite`] also for a non-finite or non-positive threshold.
///
/// # Examples
/// A rim with a hair across it: the hair's points are left out.
/// ```
/// use orifice::ellipse::{fit_robust, RobustOptions};
/// use orifice::Ellipse;
///
/// let truth = Ellipse::new(400.0, 300.0, 150.0, 100.0, 1.0);
/// let mut points: Vec<(f64, f64)> =
///     (0..200).map(|i| truth.point_at(f64::from(i) * 0.0314)).collect();
/// points.extend((0..30).map(|i| (300.0 + 4.0 * f64::from(i), 250.0)));
/// let robust = fit_robust(&points, &RobustOptions::default())?;
/// assert!((robust.fit.ellipse.r1_px - 150.0).abs() < 0.01);
/// assert!(robust.inliers[..200].iter().all(|&kept| kept));
/// # Ok::<(), orifice::ellipse::FitError>(())
/// ```
pub fn fit_robust(points: &[(f64, f64)], opts: &RobustOptions) -> Result<RobustFit, FitError> {
    let needed = consensus_needed(points, opts)?;
    let norm = Normalisation::of(points)?;
    let q: Vec<(f64, f64)> = points.iter().map(|&p| norm.apply(p)).collect();
    let thr = opts.inlier_threshold_px / norm.scale;

    let conic = ransac(&q, thr, opts).ok_or(FitError::NotAnEllipse)?;
    let ellipse = norm.denormalise(&Ellipse::from_conic(&conic)?);
    refine_consensus(points, ellipse, needed, opts)
}

/// [`fit_robust`] from a known approximate ellipse instead of random samples: the consensus is
/// the points within the threshold of `start`, refined as in [`fit_robust`]. For a second pass
/// whose points were searched in a narrow band around an ellipse already fitted robustly, where
/// RANSAC would only find `start` again.
pub fn fit_robust_from(
    points: &[(f64, f64)],
    start: &Ellipse,
    opts: &RobustOptions,
) -> Result<RobustFit, FitError> {
    let needed = consensus_needed(points, opts)?;
    refine_consensus(points, *start, needed, opts)
}

/// Checks the input and returns how many inliers the final fit needs.
fn consensus_needed(points: &[(f64, f64)], opts: &RobustOptions) -> Result<usize, FitError> {
    check_finite(points)?;
    if !(opts.inlier_threshold_px.is_finite() && opts.inlier_threshold_px > 0.0) {
        return Err(FitError::NonFinite);
    }
    let n = points.len();
    if n < 5 {
        return Err(FitError::TooFewPoints { n });
    }
    Ok(((opts.min_inlier_fraction.clamp(0.0, 1.0) * n as f64).ceil() as usize).max(5))
}

/// Rounds of (fit on the inliers, re-selection by exact distance) until the set is stable.
fn refine_consensus(
    points: &[(f64, f64)],
    mut ellipse: Ellipse,
    needed: usize,
    opts: &RobustOptions,
) -> Result<RobustFit, FitError> {
    let n = points.len();
    let select = |e: &Ellipse| -> Vec<bool> {
        let band = Band::new(e, opts.inlier_threshold_px);
        points
            .iter()
            .map(|&(x, y)| {
                band.may_contain(e, x, y)
                    && e.signed_distance(x, y).abs() <= opts.inlier_threshold_px
            })
            .collect()
    };
    let mut inliers = select(&ellipse);
    let mut result = None;
    // The cheap direct refinement is for rough ellipses: two rounds settle them well enough.
    let rounds = if opts.geometric { REFINE_ROUNDS } else { 2 };
    for _ in 0..rounds {
        let count = inliers.iter().filter(|&&b| b).count();
        if count < needed {
            return Err(FitError::TooFewInliers {
                inliers: count,
                total: n,
                needed,
            });
        }
        let used: Vec<(f64, f64)> = points
            .iter()
            .zip(&inliers)
            .filter(|(_, b)| **b)
            .map(|(p, _)| *p)
            .collect();
        let fit = if opts.geometric {
            fit_geometric(&used, Some(ellipse))?
        } else {
            let e = super::fit_direct(&used)?;
            let ss: f64 = used
                .iter()
                .map(|&(x, y)| e.signed_distance(x, y).powi(2))
                .sum();
            Fit {
                ellipse: e,
                rms_px: (ss / used.len() as f64).sqrt(),
                iterations: 0,
            }
        };
        ellipse = fit.ellipse;
        let next = select(&ellipse);
        let stable = next == inliers;
        result = Some(RobustFit {
            fit,
            inliers: std::mem::replace(&mut inliers, next),
        });
        if stable {
            break;
        }
    }
    result.ok_or(FitError::NoConvergence)
}

/// Cheap necessary condition for being within `t` of the ellipse, to skip the exact distance
/// for far outliers. A point at signed distance s from foot (a cos τ, b sin τ) along the normal
/// has local coordinates (cos τ (a + s b/N), sin τ (b + s a/N)) with N ∈ [b, a], so the band
/// |s| ≤ t lies between the ellipses scaled by 1 − t a/b² and 1 + t/b.
struct Band {
    g_lo: f64,
    g_hi: f64,
}

impl Band {
    fn new(e: &Ellipse, t: f64) -> Band {
        let (a, b) = (e.r1_px, e.r2_px);
        let lo = (1.0 - t * a / (b * b)).max(0.0);
        let hi = 1.0 + t / b;
        // Slack so rounding never excludes a point the exact test would accept.
        Band {
            g_lo: lo * lo * (1.0 - 1e-9),
            g_hi: hi * hi * (1.0 + 1e-9),
        }
    }

    fn may_contain(&self, e: &Ellipse, x: f64, y: f64) -> bool {
        let (u, v) = e.world_to_local(x, y);
        let g = (u / e.r1_px).powi(2) + (v / e.r2_px).powi(2);
        g >= self.g_lo && g <= self.g_hi
    }
}

/// The RANSAC loop on normalised points; returns the best conic (normalised coordinates).
fn ransac(q: &[(f64, f64)], thr: f64, opts: &RobustOptions) -> Option<[f64; 6]> {
    let n = q.len();
    let mut rng = SplitMix64(opts.seed);
    let thr2 = thr * thr;
    let mut best: Option<([f64; 6], usize)> = None;
    let mut needed_trials = opts.max_trials.max(1);
    let mut trial = 0;
    // Sampling from the normalised spread: the RMS radius is √2 by construction.
    let max_axis = MAX_AXIS_OVER_SPREAD * std::f64::consts::SQRT_2;
    while trial < needed_trials.max(MIN_TRIALS).min(opts.max_trials.max(1)) {
        trial += 1;
        let idx = sample_distinct::<5>(&mut rng, n);
        let Some(conic) = conic_through(&idx.map(|i| q[i])) else {
            continue;
        };
        let Ok(e) = Ellipse::from_conic(&conic) else {
            continue;
        };
        if e.r2_px < MIN_AXIS_RATIO * e.r1_px || e.r1_px > max_axis {
            continue;
        }
        let count = sampson_inliers(q, &conic, thr2);
        if best.is_some_and(|(_, c)| count <= c) {
            continue;
        }
        // Local optimisation: the least-squares conic of the consensus set is far more accurate
        // than the 5-point one and usually gathers more inliers.
        let (mut conic, mut count) = (conic, count);
        for _ in 0..2 {
            let members = q
                .iter()
                .copied()
                .filter(|&p| sampson_is_inlier(&conic, p, thr2));
            let Ok(lo) = hf_conic(members) else { break };
            let lo_count = sampson_inliers(q, &lo, thr2);
            if lo_count <= count {
                break;
            }
            (conic, count) = (lo, lo_count);
        }
        best = Some((conic, count));
        let w = count as f64 / n as f64;
        let p_good = w.powi(5);
        needed_trials = if p_good >= 1.0 {
            1
        } else if p_good <= 0.0 {
            opts.max_trials
        } else {
            let t = (1.0 - CONFIDENCE).ln() / (1.0 - p_good).ln();
            if t.is_finite() {
                t.ceil() as usize
            } else {
                opts.max_trials
            }
        };
    }
    best.map(|(c, _)| c)
}

/// First-order (Sampson) distance test |Q| ≤ thr·|∇Q| without division or square root.
#[inline]
fn sampson_is_inlier(k: &[f64; 6], (x, y): (f64, f64), thr2: f64) -> bool {
    let v = k[0] * x * x + k[1] * x * y + k[2] * y * y + k[3] * x + k[4] * y + k[5];
    let gx = 2.0 * k[0] * x + k[1] * y + k[3];
    let gy = k[1] * x + 2.0 * k[2] * y + k[4];
    v * v <= thr2 * (gx * gx + gy * gy)
}

fn sampson_inliers(q: &[(f64, f64)], k: &[f64; 6], thr2: f64) -> usize {
    q.iter().filter(|&&p| sampson_is_inlier(k, p, thr2)).count()
}

/// The conic through five points: the null vector of the 5×6 design matrix, by Gaussian
/// elimination with full pivoting. `None` if the points do not determine a unique conic
/// (four collinear, coincident points).
// Index loops mirror the textbook elimination; iterator forms would need split borrows.
#[allow(clippy::needless_range_loop)]
fn conic_through(p: &[(f64, f64); 5]) -> Option<[f64; 6]> {
    let mut m: [[f64; 6]; 5] = std::array::from_fn(|i| {
        let (x, y) = p[i];
        [x * x, x * y, y * y, x, y, 1.0]
    });
    let mut perm = [0usize, 1, 2, 3, 4, 5];
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    for k in 0..5 {
        let (mut pr, mut pc, mut pv) = (k, k, 0.0f64);
        for (i, row) in m.iter().enumerate().skip(k) {
            for (j, v) in row.iter().enumerate().skip(k) {
                if v.abs() > pv {
                    (pr, pc, pv) = (i, j, v.abs());
                }
            }
        }
        if pv.is_nan() || pv <= 1e-10 * scale {
            return None;
        }
        m.swap(k, pr);
        for row in m.iter_mut() {
            row.swap(k, pc);
        }
        perm.swap(k, pc);
        for i in k + 1..5 {
            let f = m[i][k] / m[k][k];
            for j in k..6 {
                m[i][j] -= f * m[k][j];
            }
        }
    }
    let mut x = [0.0f64; 6];
    x[5] = 1.0;
    for k in (0..5).rev() {
        let s: f64 = (k + 1..6).map(|j| m[k][j] * x[j]).sum();
        x[k] = -s / m[k][k];
    }
    let mut out = [0.0f64; 6];
    for (slot, v) in perm.iter().zip(x) {
        out[*slot] = v;
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// K distinct indices in 0..n (n ≥ K) by rejection, cheap since K ≪ n in practice.
fn sample_distinct<const K: usize>(rng: &mut SplitMix64, n: usize) -> [usize; K] {
    let mut out = [0usize; K];
    let mut k = 0;
    while k < K {
        let c = rng.below(n);
        if !out[..k].contains(&c) {
            out[k] = c;
            k += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::super::{fit_direct, rms_distance};
    use super::*;
    use std::f64::consts::PI;

    /// Rim points of `truth` (optionally noisy) plus `frac` outliers: half on a chord-like
    /// curve inside the ellipse (the edge of a tissue flap), half uniform clutter around it.
    pub(crate) fn contaminated(
        truth: &Ellipse,
        n: usize,
        frac: f64,
        sigma: f64,
        seed: u64,
    ) -> (Vec<(f64, f64)>, usize) {
        let mut noise = Noise(seed);
        let n_out = (n as f64 * frac).round() as usize;
        let n_in = n - n_out;
        let mut pts: Vec<_> = (0..n_in)
            .map(|_| {
                let (x, y) = truth.point_at(2.0 * PI * noise.uniform());
                (x + sigma * noise.gauss(), y + sigma * noise.gauss())
            })
            .collect();
        // Flap edge: a shallow arc between two rim points, bulging towards the centre.
        let (p0, p1) = (truth.point_at(0.3), truth.point_at(2.2));
        let c = (truth.center_x_px, truth.center_y_px);
        for i in 0..n_out / 2 {
            let s = (i as f64 + 0.5) / (n_out / 2) as f64;
            let chord = (p0.0 + s * (p1.0 - p0.0), p0.1 + s * (p1.1 - p0.1));
            let bulge = 0.25 * (PI * s).sin();
            pts.push((
                chord.0 + bulge * (c.0 - chord.0),
                chord.1 + bulge * (c.1 - chord.1),
            ));
        }
        for _ in n_out / 2..n_out {
            let r = 1.6 * truth.r1_px;
            pts.push((
                c.0 + r * (2.0 * noise.uniform() - 1.0),
                c.1 + r * (2.0 * noise.uniform() - 1.0),
            ));
        }
        (pts, n_in)
    }

    #[test]
    fn recovers_ellipse_with_30_percent_outliers() {
        let truth = Ellipse::new(900.0, 640.0, 210.0, 150.0, 0.8);
        let (pts, n_in) = contaminated(&truth, 3000, 0.3, 0.0, 11);
        let r = fit_robust(&pts, &RobustOptions::default()).unwrap();
        let e = r.fit.ellipse;
        assert!(
            (e.r1_px - truth.r1_px).abs() < 0.1 && (e.r2_px - truth.r2_px).abs() < 0.1,
            "{e:?}"
        );
        assert!((e.center_x_px - truth.center_x_px).abs() < 0.1);
        assert!((e.center_y_px - truth.center_y_px).abs() < 0.1);
        assert!(angle_diff(e.angle_rad, truth.angle_rad) < 1e-3);
        assert!(r.inliers[..n_in].iter().all(|&b| b));
        // The plain direct fit is dragged far off by the same data.
        let d = fit_direct(&pts).unwrap();
        assert!((d.r1_px - truth.r1_px).abs() > 5.0 || (d.r2_px - truth.r2_px).abs() > 5.0);
        assert!((r.fit.rms_px - rms_distance(&e, &selected(&pts, &r.inliers))).abs() < 1e-9);
    }

    #[test]
    fn noisy_inliers_and_35_percent_outliers() {
        for seed in 0..5 {
            let truth = Ellipse::new(
                400.0 + 50.0 * seed as f64,
                300.0,
                90.0,
                60.0,
                0.3 * seed as f64,
            );
            let (pts, _) = contaminated(&truth, 1500, 0.35, 0.5, 100 + seed);
            let opts = RobustOptions {
                seed,
                ..RobustOptions::default()
            };
            let e = fit_robust(&pts, &opts).unwrap().fit.ellipse;
            assert!(
                (e.r1_px - truth.r1_px).abs() < 0.3 && (e.r2_px - truth.r2_px).abs() < 0.3,
                "{e:?}"
            );
        }
    }

    #[test]
    fn direct_refinement_also_rejects_outliers_and_reports_its_rms() {
        let truth = Ellipse::new(900.0, 640.0, 210.0, 150.0, 0.8);
        let (pts, n_in) = contaminated(&truth, 3000, 0.3, 0.3, 12);
        let opts = RobustOptions {
            geometric: false,
            ..RobustOptions::default()
        };
        let r = fit_robust(&pts, &opts).unwrap();
        let e = r.fit.ellipse;
        assert!(
            (e.r1_px - truth.r1_px).abs() < 0.2 && (e.r2_px - truth.r2_px).abs() < 0.2,
            "{e:?}"
        );
        assert_eq!(r.fit.iterations, 0, "no geometric iterations");
        let inliers_found = r.inliers[..n_in].iter().filter(|&&b| b).count();
        assert!(inliers_found as f64 > 0.99 * n_in as f64);
        assert!(r.inliers[n_in..].iter().filter(|&&b| b).count() < (pts.len() - n_in) / 10);
        assert!((r.fit.rms_px - rms_distance(&e, &selected(&pts, &r.inliers))).abs() < 1e-9);
    }

    #[test]
    fn starting_from_a_nearby_ellipse_gives_the_ransac_result() {
        let truth = Ellipse::new(900.0, 640.0, 210.0, 150.0, 0.8);
        let (pts, n_in) = contaminated(&truth, 3000, 0.3, 0.3, 13);
        let opts = RobustOptions::default();
        let start = Ellipse::new(900.8, 639.5, 211.0, 149.2, 0.81);
        let from = fit_robust_from(&pts, &start, &opts).unwrap();
        let ransac = fit_robust(&pts, &opts).unwrap();
        let (a, b) = (from.fit.ellipse, ransac.fit.ellipse);
        assert!(
            (a.r1_px - b.r1_px).abs() < 1e-6 && (a.r2_px - b.r2_px).abs() < 1e-6,
            "{a:?} {b:?}"
        );
        assert!((a.center_x_px - b.center_x_px).abs() < 1e-6);
        assert!(from.inliers[..n_in].iter().filter(|&&i| i).count() as f64 > 0.99 * n_in as f64);
        // A start far from the points finds no consensus instead of inventing one.
        let far = Ellipse::new(300.0, 300.0, 50.0, 40.0, 0.0);
        assert!(matches!(
            fit_robust_from(&pts, &far, &opts),
            Err(FitError::TooFewInliers { .. })
        ));
    }

    #[test]
    fn band_prefilter_is_conservative() {
        let e = Ellipse::new(300.0, 200.0, 80.0, 30.0, 0.7);
        let t = 5.0;
        let band = Band::new(&e, t);
        let mut noise = Noise(9);
        for _ in 0..20000 {
            let (x, y) = (
                300.0 + 200.0 * (noise.uniform() - 0.5),
                200.0 + 200.0 * (noise.uniform() - 0.5),
            );
            if e.signed_distance(x, y).abs() <= t {
                assert!(band.may_contain(&e, x, y), "({x}, {y})");
            }
        }
    }

    #[test]
    fn half_arc_with_clutter_and_clean_input() {
        let truth = Ellipse::new(700.0, 500.0, 160.0, 110.0, 1.2);
        let mut noise = Noise(21);
        let mut pts: Vec<_> = arc_points(&truth, 1000, 0.5, PI)
            .into_iter()
            .map(|(x, y)| (x + 0.3 * noise.gauss(), y + 0.3 * noise.gauss()))
            .collect();
        let clean = fit_robust(&pts, &RobustOptions::default()).unwrap();
        assert!(clean.inliers.iter().filter(|&&b| b).count() >= 995);
        for _ in 0..400 {
            pts.push((
                500.0 + 400.0 * noise.uniform(),
                300.0 + 400.0 * noise.uniform(),
            ));
        }
        let e = fit_robust(&pts, &RobustOptions::default())
            .unwrap()
            .fit
            .ellipse;
        assert!(
            (e.r1_px - truth.r1_px).abs() < 1.0 && (e.r2_px - truth.r2_px).abs() < 1.0,
            "{e:?}"
        );
        assert!(
            (e.area_px2() / truth.area_px2() - 1.0).abs() < 0.01,
            "{e:?}"
        );
    }

    #[test]
    fn deterministic_given_seed() {
        let truth = Ellipse::new(500.0, 500.0, 120.0, 70.0, 2.0);
        let (pts, _) = contaminated(&truth, 800, 0.3, 0.3, 5);
        let opts = RobustOptions::default();
        assert_eq!(
            fit_robust(&pts, &opts).unwrap(),
            fit_robust(&pts, &opts).unwrap()
        );
    }

    #[test]
    fn errors() {
        let opts = RobustOptions::default();
        assert_eq!(
            fit_robust(&[(1.0, 2.0); 4], &opts),
            Err(FitError::TooFewPoints { n: 4 })
        );
        let line: Vec<_> = (0..50).map(|i| (i as f64, 3.0 * i as f64)).collect();
        assert_eq!(fit_robust(&line, &opts), Err(FitError::Degenerate));
        let mut pts = arc_points(
            &Ellipse::new(50.0, 50.0, 20.0, 10.0, 0.0),
            30,
            0.0,
            2.0 * PI,
        );
        pts[7] = (f64::NAN, 1.0);
        assert_eq!(fit_robust(&pts, &opts), Err(FitError::NonFinite));
        // Pure clutter has no consensus.
        let mut noise = Noise(3);
        let clutter: Vec<_> = (0..500)
            .map(|_| (1000.0 * noise.uniform(), 1000.0 * noise.uniform()))
            .collect();
        assert!(matches!(
            fit_robust(&clutter, &opts),
            Err(FitError::TooFewInliers { .. } | FitError::NotAnEllipse)
        ));
    }

    /// The case `cargo bench --bench kernels` times (`fit`): 3000 rim points, 30 % of them
    /// clutter. The timing lives in the benchmark; here, that the fit is right.
    #[test]
    fn three_thousand_points_with_30_percent_outliers() {
        let truth = Ellipse::new(900.0, 640.0, 210.0, 150.0, 0.8);
        let (pts, _) = contaminated(&truth, 3000, 0.3, 0.5, 42);
        let fit = fit_robust(&pts, &RobustOptions::default()).unwrap();
        // Axes within 0.1 %, the centre within 0.2 px, the angle within 0.01 rad.
        assert_close(&fit.fit.ellipse, &truth, 1e-3);
    }

    fn selected(pts: &[(f64, f64)], mask: &[bool]) -> Vec<(f64, f64)> {
        pts.iter()
            .zip(mask)
            .filter(|(_, b)| **b)
            .map(|(p, _)| *p)
            .collect()
    }
}
