//! The rim as a torn hole has it: an ellipse plus smooth lobes, and which located edge points
//! belong to it.
//!
//! The rim of a hole torn in tissue is not an exact ellipse: its radius wanders by a few per
//! cent in smooth lobes. An inlier test at a fixed distance from one ellipse keeps only the
//! arcs where the lobes happen to be small and extrapolates the rest, which on a 400 px hole
//! with 2 % lobes is 40–60 % of the rim. So the rim is modelled as the ellipse E plus a smooth
//! normal offset h(t) = Σ_{k=0..K} (aₖ cos kt + bₖ sin kt), t the parameter angle of E (see
//! [`Ellipse`]), and E is the orthogonal-distance least-squares ellipse of the points that are
//! rim: on a whole rim sampled evenly in arc length, the ellipse a person tracing the rim
//! would draw, and the truth `orifice synth` gives for an irregular rim.
//!
//! A point is rim when it lies on the smooth curve E + h: within
//! [`RimModelOptions::inlier_sigmas`] robust standard deviations of it (continuity along the
//! rim), and no further from E than [`RimModelOptions::max_irregularity`] of the radius, or
//! [`RimModelOptions::min_irregularity_px`] on a small hole (a
//! hole's rim, not a flap's edge). Hairs, cracks, highlights and flap edges break the
//! continuity and fall out; lobes do not. The number of harmonics is chosen by the Bayesian
//! information criterion, so an exact ellipse gets none and cannot bend towards a stray edge.
//! E, h and the verdicts are refined in turn (iteratively reweighted least squares with
//! Tukey's biweight for h: Beaton & Tukey, Technometrics 16(2), 1974).

use crate::ellipse::{fit_geometric, Ellipse, FitError};

/// Tolerances of [`fit_rim`], each relative to the hole or to the measured scatter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimModelOptions {
    /// Highest lobe harmonic k; fewer when there are few points (at least ten per coefficient).
    pub max_harmonic: usize,
    /// A point is rim within this many robust standard deviations of the smooth rim.
    pub inlier_sigmas: f64,
    /// Floor of the robust standard deviation, px: sub-pixel edges on an ideal synthetic rim
    /// scatter far less than texture lets a real one, and a model of a few harmonics cannot
    /// follow a rim to better than this.
    pub min_sigma_px: f64,
    /// The same floor as a fraction of the equivalent radius, for large holes, whose
    /// unmodelled fine structure grows with their size.
    pub min_sigma_fraction: f64,
    /// Largest distance from the ellipse, as a fraction of the equivalent radius √(r1·r2), of
    /// a point that is still rim: torn rims deviate by a few per cent, flap edges and hairs by
    /// more.
    pub max_irregularity: f64,
    /// Floor of that distance, px: on a small hole a share of the radius is under a pixel,
    /// where the rim's own shape (a flattened side, a pixel-scale bump) and a flap's edge look
    /// alike, so nearness to the ellipse cannot be held against a point.
    pub min_irregularity_px: f64,
    /// Rounds of (lobes, verdicts, ellipse) at most; the verdicts are usually stable in three.
    pub rounds: usize,
}

impl Default for RimModelOptions {
    fn default() -> Self {
        RimModelOptions {
            max_harmonic: 12,
            inlier_sigmas: 4.0,
            min_sigma_px: 0.15,
            min_sigma_fraction: 0.0005,
            max_irregularity: MAX_IRREGULARITY,
            min_irregularity_px: MIN_IRREGULARITY_PX,
            rounds: 6,
        }
    }
}

/// Default of [`RimModelOptions::max_irregularity`]; also the search band of the rim stage.
pub const MAX_IRREGULARITY: f64 = 0.05;

/// Default of [`RimModelOptions::min_irregularity_px`]: about the blur of a sharp photo's edge
/// (σ ≈ 1 px) plus the half-pixel of its grid. It matters below a radius of 30 px: on the real
/// sieve-plate pores (r ≈ 20 px) the flattened side of an opening was rejected by 5 % of the
/// radius alone, and the ellipse bulged past it into the tissue.
pub const MIN_IRREGULARITY_PX: f64 = 1.5;

/// Coefficients of the rim's smooth offset from its ellipse, h(t) = Σ_{k=0..} (aₖ cos kt +
/// bₖ sin kt). Harmonics 0–2 stay small for the least-squares ellipse (they are nearly its own
/// degrees of freedom); the lobes of a torn rim are k ≥ 3.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Lobes {
    /// (aₖ, bₖ) for k = 0, 1, 2, …, px (b₀ is always 0).
    pub coefficients: Vec<(f64, f64)>,
}

/// Harmonics below this are nearly the ellipse's own; the BIC counts them as free.
const FIRST_LOBE: usize = 3;

impl Lobes {
    /// The rim's offset along E's outward normal at parameter t, px.
    pub fn at(&self, t: f64) -> f64 {
        let mut basis = [0.0; 2 * MAX_HARMONICS];
        let n = self.coefficients.len().min(MAX_HARMONICS);
        harmonics(t, &mut basis[..2 * n]);
        self.dot(&basis[..2 * n])
    }

    /// The offset from a point's precomputed (cos kt, sin kt) pairs.
    fn dot(&self, basis: &[f64]) -> f64 {
        self.coefficients
            .iter()
            .zip(basis.chunks_exact(2))
            .map(|(&(a, b), cs)| a * cs[0] + b * cs[1])
            .sum()
    }
}

/// Most harmonics (0..=12) a rim model has.
const MAX_HARMONICS: usize = 13;

/// (cos kt, sin kt) for k = 0, 1, … into consecutive pairs of `out`, by the angle-addition
/// recurrence from one sin_cos: the lobe fits evaluate them for every point many times.
fn harmonics(t: f64, out: &mut [f64]) {
    let (s1, c1) = t.sin_cos();
    let (mut s, mut c) = (0.0, 1.0);
    for pair in out.chunks_exact_mut(2) {
        pair[0] = c;
        pair[1] = s;
        (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
    }
}

/// The fitted rim.
#[derive(Debug, Clone, PartialEq)]
pub struct RimModel {
    /// The least-squares ellipse of the rim points, lobes taken off.
    pub ellipse: Ellipse,
    /// The smooth deviation of the rim from the ellipse.
    pub lobes: Lobes,
    /// `accepted[i]`: point i is on the rim.
    pub accepted: Vec<bool>,
    /// Robust standard deviation of the accepted points about the smooth rim (E + lobes), px.
    pub scatter_px: f64,
    /// RMS distance of the accepted points to the ellipse (lobes included), px.
    pub rms_px: f64,
}

impl RimModel {
    /// Parameter angle of a point relative to the model's ellipse (exact on the curve).
    pub fn parameter_of(&self, x: f64, y: f64) -> f64 {
        self.ellipse.parameter_of(x, y)
    }
}

/// Fits the rim model to located edge points, starting from an approximate ellipse.
///
/// Errors: [`FitError::TooFewInliers`] when fewer than five points stay rim, and the errors of
/// [`fit_geometric`].
pub fn fit_rim(
    points: &[(f64, f64)],
    start: &Ellipse,
    opts: &RimModelOptions,
) -> Result<RimModel, FitError> {
    let n = points.len();
    if n < 5 {
        return Err(FitError::TooFewPoints { n });
    }
    let harmonics = harmonic_count(n, opts.max_harmonic);
    let mut ellipse = *start;
    let mut lobes = Lobes::default();
    let mut accepted: Option<Vec<bool>> = None;
    let mut scatter_px = f64::INFINITY;
    let mut chosen_harmonics = None;
    for round in 0..opts.rounds.max(1) {
        let geometry = Geometry::of(&ellipse, points);
        let radius = (ellipse.r1_px * ellipse.r2_px).sqrt();
        let plausible: Vec<bool> = geometry
            .distance
            .iter()
            .map(|d| d.abs() <= (opts.max_irregularity * radius).max(opts.min_irregularity_px))
            .collect();
        let floor = opts.min_sigma_px.max(opts.min_sigma_fraction * radius);
        // The number of harmonics is chosen while the ellipse settles, then kept: later rounds
        // only move the verdicts at the margin.
        (lobes, scatter_px) = match chosen_harmonics {
            Some(h) => {
                let (lobes, sigma, _) = fit_lobes(&geometry, &plausible, h, floor);
                (lobes, sigma)
            }
            None => select_lobes(&geometry, &plausible, harmonics, floor),
        };
        if round + 1 >= SELECTION_ROUNDS {
            chosen_harmonics.get_or_insert(lobes.coefficients.len());
        }
        let limit = opts.inlier_sigmas * scatter_px;
        let next: Vec<bool> = (0..n)
            .map(|i| plausible[i] && geometry.residual(i, &lobes).abs() <= limit)
            .collect();
        let count = next.iter().filter(|&&a| a).count();
        if count < 5 {
            return Err(FitError::TooFewInliers {
                inliers: count,
                total: n,
                needed: 5,
            });
        }
        let stable = accepted.as_ref() == Some(&next);
        let rim: Vec<(f64, f64)> = (0..n).filter(|&i| next[i]).map(|i| points[i]).collect();
        accepted = Some(next);
        if stable {
            break;
        }
        ellipse = fit_geometric(&rim, Some(ellipse))?.ellipse;
    }
    let accepted = accepted.expect("at least one round ran");
    let geometry = Geometry::of(&ellipse, points);
    let (ss, count) = geometry
        .distance
        .iter()
        .zip(&accepted)
        .filter(|(_, &a)| a)
        .fold((0.0, 0usize), |(s, c), (d, _)| (s + d * d, c + 1));
    Ok(RimModel {
        ellipse,
        lobes,
        accepted,
        scatter_px,
        rms_px: (ss / count.max(1) as f64).sqrt(),
    })
}

/// Rounds of [`fit_rim`] in which the number of harmonics is chosen afresh.
const SELECTION_ROUNDS: usize = 2;

/// Harmonics 0..=K (K + 1 of them) with K at most `max` and at least ten points per
/// coefficient.
fn harmonic_count(n: usize, max: usize) -> usize {
    (n / 20).min(max + 1).min(MAX_HARMONICS)
}

/// Each point's parameter, signed distance and harmonics (cos kt, sin kt), k = 0..13,
/// relative to an ellipse.
struct Geometry {
    t: Vec<f64>,
    distance: Vec<f64>,
    basis: Vec<[f64; 2 * MAX_HARMONICS]>,
}

impl Geometry {
    fn of(e: &Ellipse, points: &[(f64, f64)]) -> Geometry {
        let mut g = Geometry {
            t: Vec::with_capacity(points.len()),
            distance: Vec::with_capacity(points.len()),
            basis: Vec::with_capacity(points.len()),
        };
        for &(x, y) in points {
            let t = e.parameter_of(x, y);
            let mut b = [0.0; 2 * MAX_HARMONICS];
            harmonics(t, &mut b);
            g.t.push(t);
            g.distance.push(e.signed_distance(x, y));
            g.basis.push(b);
        }
        g
    }

    /// Point i's distance from the smooth rim E + lobes.
    fn residual(&self, i: usize, lobes: &Lobes) -> f64 {
        self.distance[i] - lobes.dot(&self.basis[i])
    }
}

/// Tukey's biweight tuning constant (95 % efficiency at the normal distribution).
const TUKEY_C: f64 = 4.685;
/// Reweighting rounds of the lobe fit.
const LOBE_ROUNDS: usize = 3;
/// Ridge on the lobe coefficients, relative to the points per coefficient and growing as k⁴,
/// so that harmonics cannot swing through a gap in the rim where no point holds them.
const LOBE_RIDGE: f64 = 0.01;

/// Harmonic counts tried (0..=K for K + 1 = the count): the ellipse's own 0–2 alone, then
/// lobes up to k = 4, 6, 8 and 12; the largest is capped by [`harmonic_count`].
const HARMONIC_COUNTS: [usize; 5] = [3, 5, 7, 9, 13];

/// The lobes with the fewest harmonics that the rim asks for: of the counts of
/// [`HARMONIC_COUNTS`], the one with the smallest Bayesian information criterion
/// n·ln σ² + p·ln n (Schwarz, Ann. Statist. 6(2), 1978), σ the robust scatter about the
/// smooth rim. An exact ellipse gets no lobes, so the lobes cannot bend towards a flap or a
/// hair; a torn rim gets as many as its lobes need. The robust σ ignores a minority of stray
/// points, so harmonics that only follow those do not pay for themselves.
fn select_lobes(
    g: &Geometry,
    use_point: &[bool],
    max_harmonics: usize,
    floor: f64,
) -> (Lobes, f64) {
    let n = use_point.iter().filter(|&&u| u).count().max(1) as f64;
    let bic =
        |sigma: f64, harmonics: usize| n * (sigma * sigma).ln() + (2 * harmonics) as f64 * n.ln();
    // Every count is judged with the weights of the largest one's fit: with the harmonics
    // ordered by k, a smaller count's normal equations are the leading block of the largest
    // one's, so each costs a small solve instead of a fit of its own.
    let Some(largest) = HARMONIC_COUNTS.iter().rev().find(|&&h| h <= max_harmonics) else {
        let (lobes, sigma, _) = fit_lobes(g, use_point, max_harmonics, floor);
        return (lobes, sigma);
    };
    let (full, full_sigma, system) = fit_lobes(g, use_point, *largest, floor);
    let Some((ata, atb)) = system else {
        return (full, full_sigma);
    };
    let idx: Vec<usize> = (0..g.t.len()).filter(|&i| use_point[i]).collect();
    let mut best = (
        *largest,
        bic(full_sigma, largest.saturating_sub(FIRST_LOBE)),
    );
    for &h in HARMONIC_COUNTS.iter().filter(|&&h| h < *largest) {
        let Some(lobes) = solve_block(&ata, &atb, 2 * largest, h) else {
            continue;
        };
        let sigma = robust_sigma(idx.iter().map(|&i| g.residual(i, &lobes)), floor);
        let score = bic(sigma, h.saturating_sub(FIRST_LOBE));
        if score < best.1 {
            best = (h, score);
        }
    }
    if best.0 == *largest {
        (full, full_sigma)
    } else {
        let (lobes, sigma, _) = fit_lobes(g, use_point, best.0, floor);
        (lobes, sigma)
    }
}

/// The lobes of the first `harmonics` harmonics from the leading block of a larger system's
/// normal equations (`ata` is m × m, row-major, complete).
fn solve_block(ata: &[f64], atb: &[f64], m: usize, harmonics: usize) -> Option<Lobes> {
    let k = 2 * harmonics;
    let a = nalgebra::DMatrix::from_fn(k, k, |r, c| ata[r * m + c]);
    let b = nalgebra::DVector::from_fn(k, |r, _| atb[r]);
    let sol = a.cholesky()?.solve(&b);
    Some(Lobes {
        coefficients: (0..harmonics)
            .map(|h| (sol[2 * h], sol[2 * h + 1]))
            .collect(),
    })
}

/// Robust least squares of the lobes to the distances of the plausible points, and the robust
/// standard deviation about them (never below `floor`).
/// The normal equations of its last round come back too, when there were any.
#[allow(clippy::type_complexity)]
fn fit_lobes(
    g: &Geometry,
    use_point: &[bool],
    harmonics: usize,
    floor: f64,
) -> (Lobes, f64, Option<(Vec<f64>, Vec<f64>)>) {
    let idx: Vec<usize> = (0..g.t.len()).filter(|&i| use_point[i]).collect();
    let mut lobes = Lobes {
        coefficients: vec![(0.0, 0.0); harmonics],
    };
    let mut sigma = robust_sigma(idx.iter().map(|&i| g.distance[i]), floor);
    if harmonics == 0 || idx.len() < 4 * harmonics {
        return (Lobes::default(), sigma, None);
    }
    let m = 2 * harmonics;
    let mut system = None;
    let mut terms: Vec<Term> = Vec::with_capacity(idx.len());
    for _ in 0..LOBE_ROUNDS {
        let mut ata = vec![0.0; m * m];
        let mut atb = vec![0.0; m];
        terms.clear();
        for &i in &idx {
            let r = g.residual(i, &lobes);
            let u = r / (TUKEY_C * sigma);
            if u.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - u * u).powi(2);
            terms.push((w, &g.basis[i][..m], g.distance[i]));
        }
        accumulate(&mut ata, &mut atb, &terms);
        let per_coefficient = idx.len() as f64 / m as f64;
        for k in 0..harmonics {
            let rel = k as f64 / harmonics.max(2) as f64;
            // b₀ multiplies sin 0 = 0: a tiny ridge keeps the system regular.
            let ridge = per_coefficient * (LOBE_RIDGE * rel.powi(4)).max(1e-9);
            ata[2 * k * m + 2 * k] += ridge;
            ata[(2 * k + 1) * m + 2 * k + 1] += ridge;
        }
        for a in 0..m {
            for b in 0..a {
                ata[b * m + a] = ata[a * m + b];
            }
        }
        let Some(sol) = nalgebra::DMatrix::from_row_slice(m, m, &ata)
            .cholesky()
            .map(|c| c.solve(&nalgebra::DVector::from_column_slice(&atb)))
        else {
            break;
        };
        system = Some((ata, atb));
        lobes.coefficients = (0..harmonics)
            .map(|k| (sol[2 * k], sol[2 * k + 1]))
            .collect();
        sigma = robust_sigma(idx.iter().map(|&i| g.residual(i, &lobes)), floor);
    }
    (lobes, sigma, system)
}

/// One point of a lobe fit's normal equations: its weight, its harmonics and its distance.
type Term<'a> = (f64, &'a [f64], f64);

/// Adds the points to the normal equations in their order: row a of the lower triangle of
/// `ata` (m × m, row-major, m = `atb.len()`) gains (w·basis[a])·basis[..=a] for each point, and
/// `atb[a]` gains (w·basis[a])·d. Four points at a time, each entry summed left to right, so
/// every entry is the same sum in the same order as point by point, bit for bit, with a
/// quarter of the loads and stores of the matrix (this runs for every point of every
/// reweighting round of every lobe fit).
fn accumulate(ata: &mut [f64], atb: &mut [f64], terms: &[Term]) {
    let m = atb.len();
    let mut quads = terms.chunks_exact(4);
    for quad in &mut quads {
        let [(w0, b0, d0), (w1, b1, d1), (w2, b2, d2), (w3, b3, d3)] =
            [quad[0], quad[1], quad[2], quad[3]];
        for (a, row) in ata.chunks_exact_mut(m).enumerate() {
            let (wa0, wa1, wa2, wa3) = (w0 * b0[a], w1 * b1[a], w2 * b2[a], w3 * b3[a]);
            atb[a] = atb[a] + wa0 * d0 + wa1 * d1 + wa2 * d2 + wa3 * d3;
            let cols = row[..=a]
                .iter_mut()
                .zip(&b0[..=a])
                .zip(&b1[..=a])
                .zip(&b2[..=a])
                .zip(&b3[..=a]);
            for ((((cell, &x0), &x1), &x2), &x3) in cols {
                *cell = *cell + wa0 * x0 + wa1 * x1 + wa2 * x2 + wa3 * x3;
            }
        }
    }
    for &(w, basis, d) in quads.remainder() {
        for (a, row) in ata.chunks_exact_mut(m).enumerate() {
            let wa = w * basis[a];
            atb[a] += wa * d;
            for (cell, &bb) in row[..=a].iter_mut().zip(&basis[..=a]) {
                *cell += wa * bb;
            }
        }
    }
}

/// 1.4826 × the median absolute value: a standard deviation for Gaussian scatter that a
/// minority of outliers does not move.
fn robust_sigma(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    let mut abs: Vec<f64> = values.map(f64::abs).collect();
    if abs.is_empty() {
        return floor;
    }
    // The upper median by selection: this runs for every lobe fit, on a thousand points.
    (1.4826 * crate::stats::upper_median(&mut abs)).max(floor)
}

/// Area enclosed by the rim, px²: the ellipse's area plus what the rim's offsets d(s) from it
/// add, A = A_E + ∮ d ds + ½ ∮ κ d² ds (the area between a curve and its offset curve), with
/// the offsets of `n` normals evenly spaced in E's arc length. Where `offsets[i]` is `None`
/// (no rim point there) the smooth model's lobes stand in.
pub fn enclosed_area_px2(model: &RimModel, params: &[f64], offsets: &[Option<f64>]) -> f64 {
    let e = &model.ellipse;
    let n = params.len();
    if n == 0 {
        return e.area_px2();
    }
    let ds = e.perimeter_px() / n as f64;
    let (a, b) = (e.r1_px, e.r2_px);
    let added: f64 = params
        .iter()
        .zip(offsets)
        .map(|(&t, d)| {
            let d = d.unwrap_or_else(|| model.lobes.at(t));
            let (s, c) = t.sin_cos();
            let speed2 = (a * s).powi(2) + (b * c).powi(2);
            let curvature = a * b / speed2.powf(1.5);
            (d + 0.5 * curvature * d * d) * ds
        })
        .sum();
    e.area_px2() + added
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ellipse::test_util::Noise;

    /// Points on an ellipse with lobes r·(1 + ε sin(kt + ψ)) along the normal, evenly spaced
    /// in arc length.
    fn lobed(e: &Ellipse, n: usize, lobes: &[(usize, f64, f64)], noise_px: f64) -> Vec<(f64, f64)> {
        let radius = (e.r1_px * e.r2_px).sqrt();
        let mut rng = Noise(7);
        crate::segment::rim::arc_length_parameters(e, n)
            .into_iter()
            .map(|t| {
                let (px, py) = e.point_at(t);
                let (nx, ny) = e.outward_normal_at(t);
                let h: f64 = lobes
                    .iter()
                    .map(|&(k, eps, psi)| eps * radius * (k as f64 * t + psi).sin())
                    .sum::<f64>()
                    + noise_px * rng.gauss();
                (px + h * nx, py + h * ny)
            })
            .collect()
    }

    #[test]
    fn accumulated_normal_equations_are_bit_for_bit_the_entry_by_entry_sums() {
        let mut rng = Noise(11);
        for (count_k, count) in [(1, 9), (3, 57), (5, 4), (7, 58), (9, 3), (13, 61)] {
            let m = 2 * count_k;
            let points: Vec<(f64, [f64; 2 * MAX_HARMONICS], f64)> = (0..count)
                .map(|_| {
                    let mut b = [0.0; 2 * MAX_HARMONICS];
                    harmonics(rng.gauss(), &mut b);
                    (rng.gauss().abs(), b, rng.gauss())
                })
                .collect();
            let terms: Vec<Term> = points.iter().map(|(w, b, d)| (*w, &b[..m], *d)).collect();
            let (mut ata, mut atb) = (vec![0.0; m * m], vec![0.0; m]);
            accumulate(&mut ata, &mut atb, &terms);
            for a in 0..m {
                let rhs = points.iter().fold(0.0, |s, (w, b, d)| s + w * b[a] * d);
                assert_eq!(atb[a].to_bits(), rhs.to_bits(), "m {m}, row {a}");
                for c in 0..=a {
                    let cell = points.iter().fold(0.0, |s, (w, b, _)| s + w * b[a] * b[c]);
                    assert_eq!(
                        ata[a * m + c].to_bits(),
                        cell.to_bits(),
                        "m {m}, ({a}, {c})"
                    );
                }
            }
        }
    }

    #[test]
    fn lobes_keep_the_whole_rim_and_give_its_least_squares_ellipse() {
        let base = Ellipse::new(600.0, 500.0, 420.0, 330.0, 0.7);
        let lobes = [(3, 0.02, 0.4), (5, 0.012, 2.0), (9, 0.005, 1.0)];
        let truth = fit_geometric(&lobed(&base, 4096, &lobes, 0.0), Some(base))
            .unwrap()
            .ellipse;
        let pts = lobed(&base, 900, &lobes, 0.05);
        let start = Ellipse::new(606.0, 497.0, 410.0, 340.0, 0.65);
        let m = fit_rim(&pts, &start, &RimModelOptions::default()).unwrap();
        let coverage = m.accepted.iter().filter(|&&a| a).count() as f64 / pts.len() as f64;
        assert!(coverage > 0.99, "coverage {coverage}");
        let area_err = m.ellipse.area_px2() / truth.area_px2() - 1.0;
        assert!(area_err.abs() < 2e-4, "area error {area_err}");
        let centre = (m.ellipse.center_x_px - truth.center_x_px)
            .hypot(m.ellipse.center_y_px - truth.center_y_px);
        assert!(centre < 0.05, "centre {centre}");
        // The noise is 0.05 px; what is reported is the floor (0.0005 of the radius).
        assert!(m.scatter_px < 0.19, "scatter {}", m.scatter_px);
    }

    /// A small opening with one flattened side, as real pores have: the flat chord is rim, and
    /// the ellipse must not bulge past it into the tissue.
    #[test]
    fn the_flattened_side_of_a_small_opening_is_rim() {
        let circle = Ellipse::new(30.0, 30.0, 20.0, 20.0, 0.0);
        // The rim is cut by the chord x = 30 + 18.4 (1.6 px deep, about 47° of the rim).
        let chord_x = 48.4;
        let pts: Vec<(f64, f64)> = lobed(&circle, 126, &[], 0.25)
            .into_iter()
            .map(|(x, y)| (x.min(chord_x), y))
            .collect();
        let flat = pts.iter().filter(|p| p.0 >= chord_x).count();
        assert!(flat >= 12, "{flat} points on the chord");
        let fit = |opts: &RimModelOptions| {
            let m = fit_rim(&pts, &circle, opts).unwrap();
            let accepted = m.accepted.iter().filter(|&&a| a).count();
            (accepted, m.ellipse.area_px2())
        };
        let (accepted, area_px2) = fit(&RimModelOptions::default());
        assert!(
            accepted >= pts.len() - 2,
            "{accepted} of {} accepted",
            pts.len()
        );
        // The same rim judged by a share of the radius alone (1 px here) loses its flat side,
        // and its ellipse reaches further past the chord.
        let (share_accepted, share_area_px2) = fit(&RimModelOptions {
            min_irregularity_px: 0.0,
            ..RimModelOptions::default()
        });
        assert!(
            share_accepted + 5 < accepted,
            "{share_accepted} against {accepted}"
        );
        let cut_px2 = {
            // The disc's area less the circular segment beyond the chord.
            let (r, d) = (20.0f64, chord_x - 30.0);
            std::f64::consts::PI * r * r - (r * r * (d / r).acos() - d * (r * r - d * d).sqrt())
        };
        assert!(
            (area_px2 - cut_px2).abs() < (share_area_px2 - cut_px2).abs(),
            "area {area_px2:.1} px², without the floor {share_area_px2:.1}, the cut disc {cut_px2:.1}"
        );
    }

    #[test]
    fn an_exact_ellipse_gets_no_lobes() {
        let e = Ellipse::new(300.0, 200.0, 150.0, 100.0, 0.2);
        let pts = lobed(&e, 400, &[], 0.1);
        let m = fit_rim(&pts, &e.scaled(1.01), &RimModelOptions::default()).unwrap();
        assert!(m.lobes.coefficients.len() <= FIRST_LOBE, "{:?}", m.lobes);
    }

    #[test]
    fn a_hair_and_a_flap_edge_are_not_rim() {
        let truth = Ellipse::new(300.0, 300.0, 200.0, 150.0, 0.3);
        let mut pts = lobed(&truth, 400, &[(4, 0.015, 1.0)], 0.08);
        // A hair: 12 consecutive normals find its edge 9 px outside the rim.
        for p in &mut pts[50..62] {
            let (nx, ny) = {
                let t = truth.parameter_of(p.0, p.1);
                truth.outward_normal_at(t)
            };
            *p = (p.0 + 9.0 * nx, p.1 + 9.0 * ny);
        }
        // A flap: a fifth of the rim replaced by an edge up to 30 px inside.
        for (j, p) in pts[200..280].iter_mut().enumerate() {
            let depth = 30.0 * (std::f64::consts::PI * j as f64 / 80.0).sin();
            let t = truth.parameter_of(p.0, p.1);
            let (nx, ny) = truth.outward_normal_at(t);
            *p = (p.0 - depth * nx, p.1 - depth * ny);
        }
        let m = fit_rim(&pts, &truth.scaled(0.98), &RimModelOptions::default()).unwrap();
        assert!(m.accepted[50..62].iter().all(|&a| !a), "hair kept");
        assert!(m.accepted[220..260].iter().all(|&a| !a), "flap kept");
        let area_err = m.ellipse.area_px2() / truth.area_px2() - 1.0;
        assert!(area_err.abs() < 0.01, "area error {area_err}");
    }

    #[test]
    fn the_enclosed_area_follows_the_lobes() {
        let e = Ellipse::new(0.0, 0.0, 100.0, 60.0, 0.0);
        let model = RimModel {
            ellipse: e,
            lobes: Lobes::default(),
            accepted: vec![],
            scatter_px: 0.0,
            rms_px: 0.0,
        };
        let n = 720;
        let params = crate::segment::rim::arc_length_parameters(&e, n);
        // A constant outward offset of 2 px: the offset curve of an ellipse encloses
        // A + 2·P + π·2².
        let offsets = vec![Some(2.0); n];
        let got = enclosed_area_px2(&model, &params, &offsets);
        let want = e.area_px2() + 2.0 * e.perimeter_px() + std::f64::consts::PI * 4.0;
        assert!((got / want - 1.0).abs() < 1e-4, "{got} {want}");
        let none = vec![None; n];
        assert!((enclosed_area_px2(&model, &params, &none) / e.area_px2() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn few_points_are_an_error() {
        let e = Ellipse::new(0.0, 0.0, 10.0, 5.0, 0.0);
        assert!(matches!(
            fit_rim(&[(1.0, 1.0); 4], &e, &RimModelOptions::default()),
            Err(FitError::TooFewPoints { n: 4 })
        ));
    }
}
