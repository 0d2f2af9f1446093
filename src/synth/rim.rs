//! The hole's rim: the exact ellipse, or an irregular rim made from it, with the rim's exact
//! area, its per-pixel area coverage and its least-squares ellipse (the truth of irregular rims).
//!
//! An irregular rim stretches every ray from the centre through the ellipse point at parametric
//! angle t (the eccentric anomaly of [`Ellipse::point_at`], not the polar angle) by 1 + δ(t):
//!
//! ```text
//! (u, v) = (r1 cos t, r2 sin t) · (1 + δ(t)),   δ(t) = Σ ε_k sin(k t + ψ_k) + bump(t)
//! ```
//!
//! in the ellipse's own frame (u along the major axis). The rim stays star-shaped about the
//! centre, so the hole is exactly { ρ ≤ 1 + δ(t) } with ρ = √((u/r1)² + (v/r2)²) and
//! t = atan2(v/r2, u/r1). In the coordinates (u/r1, v/r2) the rim is the polar curve
//! 1 + δ(t), so its area is r1·r2·½∫(1 + δ)² dt.
//!
//! `bump` is a raised cosine over a short arc: outwards a tag of tissue, inwards a notch.

use std::f64::consts::{PI, TAU};

use rand::RngExt;
use rand_pcg::Pcg64Mcg;

use super::{coverage, coverage_from_spans, uf, Coverage, Geo};
use crate::ellipse::{fit_geometric, Ellipse};

/// Lobe counts of the harmonics (3 lobes and up: 1 would move and 2 would stretch the ellipse).
const HARMONIC_ORDERS: std::ops::RangeInclusive<u32> = 3..=12;
/// At most this many harmonics per rim.
const MAX_HARMONICS: usize = 4;
/// Upper bound of Σ|ε_k|, as a fraction of the radius.
const MAX_TOTAL_AMPLITUDE: f64 = 0.03;
/// Chance that a rim carries one tag or notch.
const BUMP_PROBABILITY: f64 = 0.25;
/// Height of a tag or depth of a notch, as a fraction of the radius.
const BUMP_AMPLITUDE: (f64, f64) = (0.02, 0.05);
/// Half-width of a tag or notch in parametric angle (3–9°).
const BUMP_HALF_WIDTH_RAD: (f64, f64) = (0.05, 0.15);
/// Quadrature points of the area integral: exact for the harmonics (order ≤ 12), and the
/// bump's error (its second derivative jumps at the ends) is below 1e-12 of the area.
const AREA_QUADRATURE_POINTS: usize = 1 << 16;
/// Points on the rim for its least-squares ellipse, spread uniformly in arc length.
const TRUTH_FIT_POINTS: usize = 4096;
/// Parameter steps per fit point when measuring arc length.
const ARC_LENGTH_OVERSAMPLING: usize = 16;
/// Polygon vertices per pixel of perimeter for the coverage: a chord of 1/8 px departs from
/// the curve by ~1e-4 px at the tightest bends of a tag, so the polygon's area is the rim's
/// to ~1e-7.
const POLYGON_VERTICES_PER_PX: f64 = 8.0;
/// Fewest polygon vertices, for small holes.
const MIN_POLYGON_VERTICES: usize = 4096;

/// One harmonic of the rim's radius: ε sin(k t + ψ).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Harmonic {
    order: u32,
    amplitude: f64,
    phase_rad: f64,
}

/// A tag (`amplitude > 0`) or notch (`< 0`): amplitude · ½(1 + cos(π Δt / half_width)) for
/// |Δt| < half_width around `center_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bump {
    center_rad: f64,
    half_width_rad: f64,
    amplitude: f64,
}

/// The relative radius change δ(t) of an irregular rim.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct RimShape {
    harmonics: Vec<Harmonic>,
    bump: Option<Bump>,
}

impl RimShape {
    /// 1–4 harmonics of distinct orders 3..=12 sharing a total amplitude of 0–3 %, and with
    /// probability 1/4 one tag or notch of 2–5 %.
    pub(super) fn draw(rng: &mut Pcg64Mcg) -> RimShape {
        let n = rng.random_range(1..=MAX_HARMONICS);
        let mut orders: Vec<u32> = HARMONIC_ORDERS.collect();
        let total = uf(rng, 0.0, MAX_TOTAL_AMPLITUDE);
        let weights: Vec<f64> = (0..n).map(|_| uf(rng, 0.2, 1.0)).collect();
        let weight_sum: f64 = weights.iter().sum();
        let harmonics = weights
            .iter()
            .map(|w| Harmonic {
                order: orders.swap_remove(rng.random_range(0..orders.len())),
                amplitude: total * w / weight_sum,
                phase_rad: uf(rng, 0.0, TAU),
            })
            .collect();
        let bump = rng.random_bool(BUMP_PROBABILITY).then(|| {
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            Bump {
                center_rad: uf(rng, 0.0, TAU),
                half_width_rad: uf(rng, BUMP_HALF_WIDTH_RAD.0, BUMP_HALF_WIDTH_RAD.1),
                amplitude: sign * uf(rng, BUMP_AMPLITUDE.0, BUMP_AMPLITUDE.1),
            }
        });
        RimShape { harmonics, bump }
    }

    /// δ(t).
    fn delta(&self, t: f64) -> f64 {
        let lobes: f64 = self
            .harmonics
            .iter()
            .map(|h| h.amplitude * (h.order as f64 * t + h.phase_rad).sin())
            .sum();
        lobes + self.bump.map_or(0.0, |b| b.at(t))
    }

    /// Bounds of δ: the harmonics' amplitudes added up, and the bump on its side.
    fn delta_bounds(&self) -> (f64, f64) {
        let lobes: f64 = self.harmonics.iter().map(|h| h.amplitude.abs()).sum();
        let bump = self.bump.map_or(0.0, |b| b.amplitude);
        (-lobes + bump.min(0.0), lobes + bump.max(0.0))
    }

    /// `tag` or `notch`, if the rim has one.
    pub(super) fn bump_name(&self) -> Option<&'static str> {
        self.bump
            .map(|b| if b.amplitude > 0.0 { "tag" } else { "notch" })
    }
}

impl Bump {
    fn at(&self, t: f64) -> f64 {
        // Δt wrapped into [-π, π), so a bump at t ≈ 0 is whole.
        let dt = (t - self.center_rad + PI).rem_euclid(TAU) - PI;
        if dt.abs() >= self.half_width_rad {
            return 0.0;
        }
        self.amplitude * 0.5 * (1.0 + (PI * dt / self.half_width_rad).cos())
    }
}

/// The hole's boundary: the base ellipse, stretched by a [`RimShape`] when irregular.
#[derive(Debug, Clone)]
pub(super) struct Rim {
    base: Ellipse,
    geo: Geo,
    shape: Option<RimShape>,
}

impl Rim {
    /// The exact ellipse.
    pub(super) fn exact(base: Ellipse) -> Rim {
        Rim {
            base,
            geo: Geo::new(&base),
            shape: None,
        }
    }

    /// The ellipse stretched by `shape`.
    pub(super) fn irregular(base: Ellipse, shape: RimShape) -> Rim {
        Rim {
            shape: Some(shape),
            ..Rim::exact(base)
        }
    }

    /// The rim's shape, when irregular.
    pub(super) fn shape(&self) -> Option<&RimShape> {
        self.shape.as_ref()
    }

    /// 1 + δ(t).
    fn stretch(&self, t: f64) -> f64 {
        1.0 + self.shape.as_ref().map_or(0.0, |s| s.delta(t))
    }

    /// Smallest and largest 1 + δ over the rim (bounds, not attained exactly).
    pub(super) fn stretch_bounds(&self) -> (f64, f64) {
        let (lo, hi) = self
            .shape
            .as_ref()
            .map_or((0.0, 0.0), RimShape::delta_bounds);
        (1.0 + lo, 1.0 + hi)
    }

    /// The rim point at parametric angle t.
    pub(super) fn point(&self, t: f64) -> (f64, f64) {
        if self.shape.is_none() {
            return self.geo.point(t);
        }
        let g = &self.geo;
        let k = self.stretch(t);
        let (u, v) = (g.a * t.cos() * k, g.b * t.sin() * k);
        (g.cx + u * g.c - v * g.s, g.cy + u * g.s + v * g.c)
    }

    /// The centre of the base ellipse (px).
    pub(super) fn centre(&self) -> (f64, f64) {
        (self.geo.cx, self.geo.cy)
    }

    /// Outward unit normal of the base ellipse at t: the irregular rim's to within its slope
    /// (a few degrees), enough for what is drawn along it.
    pub(super) fn normal(&self, t: f64) -> (f64, f64) {
        self.geo.normal(t)
    }

    /// The rim's bounding box `(x_min, x_max, y_min, y_max)` (px): exact for the ellipse, of
    /// the fine polygon for an irregular rim.
    pub(super) fn bounding_box(&self) -> (f64, f64, f64, f64) {
        if self.shape.is_none() {
            let (ex, ey) = self.geo.half_extents();
            let (cx, cy) = self.centre();
            return (cx - ex, cx + ex, cy - ey, cy + ey);
        }
        let (x, y) = bounds(&self.polygon());
        (x.0, x.1, y.0, y.1)
    }

    /// Approximate signed distance to the rim (positive outside), exact to first order at the
    /// rim. For decorations only, never for the mask.
    pub(super) fn sdist(&self, x: f64, y: f64) -> f64 {
        let Some(shape) = &self.shape else {
            return self.geo.sdist(x, y);
        };
        let g = &self.geo;
        let (u, v) = g.local(x, y);
        let (p, q) = (u / g.a, v / g.b);
        let rho = p.hypot(q);
        if rho < 1e-9 {
            return -g.b;
        }
        let grad = (p / g.a).hypot(q / g.b) / rho;
        (rho - 1.0 - shape.delta(q.atan2(p))) / grad
    }

    /// Half-width and half-height of a box around the rim (px).
    pub(super) fn half_extents(&self) -> (f64, f64) {
        let (ex, ey) = self.geo.half_extents();
        let k = self.stretch_bounds().1;
        (ex * k, ey * k)
    }

    /// The exact enclosed area (px²): π r1 r2 for the ellipse, else r1 r2 ½∫(1 + δ)² dt by the
    /// periodic trapezoid rule.
    pub(super) fn area_px2(&self) -> f64 {
        if self.shape.is_none() {
            return PI * self.base.r1_px * self.base.r2_px;
        }
        let n = AREA_QUADRATURE_POINTS;
        let sum: f64 = (0..n)
            .map(|i| self.stretch(TAU * i as f64 / n as f64).powi(2))
            .sum();
        self.geo.a * self.geo.b * 0.5 * sum * TAU / n as f64
    }

    /// The truth ellipse: the base ellipse, or for an irregular rim the orthogonal-distance
    /// least-squares ellipse of the rim sampled uniformly in arc length.
    ///
    /// # Panics
    /// If the geometric fit fails, which a rim within a few per cent of an ellipse never makes
    /// it do.
    pub(super) fn truth_ellipse(&self) -> Ellipse {
        if self.shape.is_none() {
            return self.base;
        }
        let points = self.arc_length_points(TRUTH_FIT_POINTS);
        fit_geometric(&points, Some(self.base))
            .expect("the least-squares ellipse of a near-elliptic rim")
            .ellipse
    }

    /// RMS distance of the rim from `e`, in % of e's equivalent radius √(r1·r2), over the rim
    /// sampled uniformly in arc length: the truth of the `irregularity_pct` column.
    pub(super) fn irregularity_pct(&self, e: &Ellipse) -> f64 {
        if self.shape.is_none() {
            return 0.0;
        }
        let points = self.arc_length_points(TRUTH_FIT_POINTS);
        let ss: f64 = points
            .iter()
            .map(|&(x, y)| e.signed_distance(x, y).powi(2))
            .sum();
        100.0 * (ss / points.len() as f64).sqrt() / (e.r1_px * e.r2_px).sqrt()
    }

    /// `n` rim points at equal arc-length steps, from arc length measured on a polygon
    /// [`ARC_LENGTH_OVERSAMPLING`] times finer.
    fn arc_length_points(&self, n: usize) -> Vec<(f64, f64)> {
        let fine = n * ARC_LENGTH_OVERSAMPLING;
        let dt = TAU / fine as f64;
        let pts: Vec<(f64, f64)> = (0..=fine).map(|i| self.point(i as f64 * dt)).collect();
        let mut cum = Vec::with_capacity(fine + 1);
        cum.push(0.0);
        for w in pts.windows(2) {
            cum.push(cum[cum.len() - 1] + (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1));
        }
        let total = cum[fine];
        let mut j = 0;
        (0..n)
            .map(|k| {
                let s = (k as f64 + 0.5) / n as f64 * total;
                while j + 1 < fine && cum[j + 1] < s {
                    j += 1;
                }
                let frac = (s - cum[j]) / (cum[j + 1] - cum[j]).max(1e-12);
                self.point((j as f64 + frac) * dt)
            })
            .collect()
    }

    /// The rim as a closed polygon (last vertex not repeated) at equal parameter steps.
    fn polygon(&self) -> Vec<(f64, f64)> {
        let perimeter = self.base.perimeter_px() * self.stretch_bounds().1;
        let n = ((POLYGON_VERTICES_PER_PX * perimeter).ceil() as usize)
            .next_power_of_two()
            .max(MIN_POLYGON_VERTICES);
        (0..n)
            .map(|i| self.point(TAU * i as f64 / n as f64))
            .collect()
    }

    /// Per-pixel area coverage of the hole: exact along x, midpoint rule over sub-rows along y
    /// (as for the ellipse), with the irregular rim's intervals cut from a fine polygon.
    pub(super) fn coverage(&self) -> Coverage {
        if self.shape.is_none() {
            return coverage(&self.geo);
        }
        let rows = PolygonRows::new(self.polygon());
        coverage_from_spans(rows.x_range, rows.y_range, |y, spans| {
            rows.spans_at(y, spans)
        })
    }
}

/// The (min, max) of x and of y over `pts`.
fn bounds(pts: &[(f64, f64)]) -> ((f64, f64), (f64, f64)) {
    let init = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
    pts.iter().fold(init, |(x, y), p| {
        ((x.0.min(p.0), x.1.max(p.0)), (y.0.min(p.1), y.1.max(p.1)))
    })
}

/// A polygon's edges bucketed by pixel row, for its intervals along horizontal lines.
struct PolygonRows {
    pts: Vec<(f64, f64)>,
    /// First pixel row of `by_row`.
    row0: i64,
    /// Indices of the edges (from vertex i to i + 1) reaching into each pixel row.
    by_row: Vec<Vec<u32>>,
    x_range: (f64, f64),
    y_range: (f64, f64),
}

impl PolygonRows {
    fn new(pts: Vec<(f64, f64)>) -> PolygonRows {
        let (x_range, y_range) = bounds(&pts);
        // Pixel row j holds y in [j - 0.5, j + 0.5).
        let row_of = |y: f64| (y + 0.5).floor() as i64;
        let row0 = row_of(y_range.0);
        let mut by_row = vec![Vec::new(); (row_of(y_range.1) - row0 + 1) as usize];
        let n = pts.len();
        for i in 0..n {
            let (a, b) = (pts[i].1, pts[(i + 1) % n].1);
            for row in row_of(a.min(b))..=row_of(a.max(b)) {
                by_row[(row - row0) as usize].push(i as u32);
            }
        }
        PolygonRows {
            pts,
            row0,
            by_row,
            x_range,
            y_range,
        }
    }

    /// The polygon's intervals on the line y, by the even–odd rule over its crossings (an edge
    /// counts when y is in [min, max) of its end points, so a vertex on the line counts once).
    fn spans_at(&self, y: f64, spans: &mut Vec<(f64, f64)>) {
        let row = (y + 0.5).floor() as i64 - self.row0;
        let Some(edges) = usize::try_from(row).ok().and_then(|r| self.by_row.get(r)) else {
            return;
        };
        let n = self.pts.len();
        let mut xs: Vec<f64> = edges
            .iter()
            .filter_map(|&i| {
                let (p, q) = (self.pts[i as usize], self.pts[(i as usize + 1) % n]);
                ((p.1 <= y) != (q.1 <= y)).then(|| p.0 + (y - p.1) * (q.0 - p.0) / (q.1 - p.1))
            })
            .collect();
        xs.sort_by(f64::total_cmp);
        spans.extend(xs.chunks_exact(2).map(|c| (c[0], c[1])));
    }
}

#[cfg(test)]
mod tests {
    use super::super::rng_for;
    use super::super::tests::max_coverage_error;
    use super::*;

    fn base() -> Ellipse {
        Ellipse::new(300.4, 250.7, 180.3, 121.9, 0.7)
    }

    /// Shapes of seeds 0.. (some with a tag or notch).
    fn shapes(n: u64) -> Vec<RimShape> {
        (0..n)
            .map(|s| RimShape::draw(&mut rng_for(s, 16)))
            .collect()
    }

    fn shoelace(pts: &[(f64, f64)]) -> f64 {
        let n = pts.len();
        0.5 * (0..n)
            .map(|i| {
                let (p, q) = (pts[i], pts[(i + 1) % n]);
                p.0 * q.1 - q.0 * p.1
            })
            .sum::<f64>()
            .abs()
    }

    #[test]
    fn drawn_shapes_respect_their_ranges() {
        let all = shapes(200);
        for s in &all {
            assert!((1..=MAX_HARMONICS).contains(&s.harmonics.len()));
            let total: f64 = s.harmonics.iter().map(|h| h.amplitude).sum();
            assert!((0.0..=MAX_TOTAL_AMPLITUDE).contains(&total), "{s:?}");
            let mut orders: Vec<u32> = s.harmonics.iter().map(|h| h.order).collect();
            assert!(orders.iter().all(|k| HARMONIC_ORDERS.contains(k)));
            orders.dedup();
            assert_eq!(orders.len(), s.harmonics.len(), "distinct orders");
        }
        let bumps = all.iter().filter(|s| s.bump.is_some()).count();
        assert!(
            (30..=70).contains(&bumps),
            "{bumps} of 200 with a tag or notch"
        );
    }

    #[test]
    fn area_of_pure_harmonics_is_analytic() {
        // r1 r2 ½∫(1 + Σ ε sin(kt + ψ))² dt = π r1 r2 (1 + ½ Σ ε²) for distinct orders.
        for mut s in shapes(20) {
            s.bump = None;
            let e = base();
            let sum_sq: f64 = s.harmonics.iter().map(|h| h.amplitude.powi(2)).sum();
            let want = e.area_px2() * (1.0 + 0.5 * sum_sq);
            let got = Rim::irregular(e, s).area_px2();
            assert!(((got - want) / want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn area_matches_the_polygon_of_the_rim() {
        for s in shapes(40) {
            let rim = Rim::irregular(base(), s);
            let (area, poly) = (rim.area_px2(), shoelace(&rim.polygon()));
            assert!(((poly - area) / area).abs() < 1e-6, "{poly} vs {area}");
        }
    }

    #[test]
    fn zero_amplitude_rim_has_the_base_ellipse_as_truth() {
        let shape = RimShape {
            harmonics: vec![Harmonic {
                order: 5,
                amplitude: 0.0,
                phase_rad: 1.0,
            }],
            bump: None,
        };
        let e = base();
        let rim = Rim::irregular(e, shape);
        let t = rim.truth_ellipse();
        assert!((t.center_x_px - e.center_x_px).abs() < 1e-9);
        assert!((t.center_y_px - e.center_y_px).abs() < 1e-9);
        assert!((t.r1_px - e.r1_px).abs() < 1e-9);
        assert!((t.r2_px - e.r2_px).abs() < 1e-9);
        assert!((t.angle_rad - e.angle_rad).abs() < 1e-9);
        assert!(((rim.area_px2() - e.area_px2()) / e.area_px2()).abs() < 1e-12);
    }

    #[test]
    fn truth_of_lobed_rims_stays_near_the_base_ellipse() {
        // Lobes of 3 and more leave the least-squares ellipse unchanged to first order.
        for mut s in shapes(20) {
            s.bump = None;
            let e = base();
            let t = Rim::irregular(e, s).truth_ellipse();
            let rel = t.area_px2() / e.area_px2() - 1.0;
            assert!(rel.abs() < 0.01, "area of the LS ellipse off by {rel}");
            let shift = (t.center_x_px - e.center_x_px).hypot(t.center_y_px - e.center_y_px);
            assert!(shift < 0.01 * e.r1_px, "centre off by {shift} px");
        }
    }

    #[test]
    fn coverage_sums_to_the_exact_area() {
        for s in shapes(24) {
            let rim = Rim::irregular(base(), s);
            let cov = rim.coverage();
            let sum: f64 = cov.m.iter().map(|&v| v as f64).sum();
            let area = rim.area_px2();
            assert!(((sum - area) / area).abs() < 1e-5, "{sum} vs {area}");
            assert!(cov.m.iter().all(|&v| (0.0..=1.0).contains(&v)));
        }
    }

    #[test]
    fn coverage_matches_brute_force_supersampling() {
        let shape = shapes(60).into_iter().find(|s| s.bump.is_some()).unwrap();
        let rim = Rim::irregular(base(), shape);
        let max_err = max_coverage_error(&rim.coverage(), 64, 5, |x, y| rim.sdist(x, y) <= 0.0);
        assert!(max_err < 0.02, "max per-pixel coverage error {max_err}");
    }

    #[test]
    fn signed_distance_is_zero_on_the_rim_and_grows_outwards() {
        for s in shapes(10) {
            let rim = Rim::irregular(base(), s);
            for k in 0..64 {
                let t = TAU * k as f64 / 64.0;
                let (x, y) = rim.point(t);
                assert!(rim.sdist(x, y).abs() < 1e-9);
                let (cx, cy) = (rim.geo.cx, rim.geo.cy);
                let (ox, oy) = (cx + 1.05 * (x - cx), cy + 1.05 * (y - cy));
                assert!(rim.sdist(ox, oy) > 0.0);
            }
        }
    }
}
