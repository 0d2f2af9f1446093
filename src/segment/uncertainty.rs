//! How well the rim evidence pins a fitted ellipse down: standard errors of r1, r2 and the area.
//!
//! The ellipse E is the orthogonal-distance least-squares fit of the accepted rim points
//! ([`super::rim_model`]), and the truth it estimates is the same fit of the whole true rim,
//! sampled evenly in arc length. Linearised about E, a change u of the points' distances
//! from E moves the parameters θ = (cx, cy, r1, r2, φ) by δθ = M⁻¹ Jᵀu, where J holds each
//! point's derivatives of its distance with respect to θ and M = JᵀJ. Three things move the
//! fit away from that truth, and they are independent, so their covariances add:
//!
//! 1. **Edge noise**: the scatter of the points about the smooth rim (ellipse plus lobes).
//!    Neighbouring points share texture and blur, so the scatter is summed over arcs of
//!    [`ARC_NORMALS`] normals before it is squared: the cluster-robust ("sandwich")
//!    covariance M⁻¹ (Σ_arcs g gᵀ) M⁻¹, g = Σ_arc j·r (Liang & Zeger, Biometrika 73(1), 1986).
//! 2. **Lobes through the gaps**: where the rim was not found, its lobes are unknown, and the
//!    fit of the visible arcs differs from the fit of the whole rim by what those lobes would
//!    have pulled. The lobes are taken as a random-phase process with the power of each
//!    harmonic the rim model measured: h(t) = Σ_k √p_k cos(kt + ψ_k), ψ_k uniform, whose
//!    covariance is Σ_k ½p_k cos k(t − t′). The fit's error is L h with
//!    L = M_V⁻¹J_Vᵀ(·)_V − M_A⁻¹J_Aᵀ(·)_A (visible points against every normal), so its
//!    covariance is Σ_k ½p_k (L cₖ L cₖᵀ + L sₖ L sₖᵀ). It is zero when the whole rim is seen,
//!    and grows with the gaps and with the lobes.
//! 3. **Where the edge is**: the gradient maximum that locates each point is the boundary
//!    only for an ideal blurred step. Shading on either side of the rim (vignetting, a darker
//!    inside, a ring of compressed tissue) moves it by a share of the blur, the same way all
//!    round: a common offset δ of every point, whose standard deviation is taken as
//!    [`EDGE_POSITION_FRACTION`] of the edge's optical blur σ_b (and never below
//!    [`MIN_EDGE_POSITION_PX`]). Its covariance is σ_δ² (M⁻¹Jᵀ1)(M⁻¹Jᵀ1)ᵀ, which on a whole
//!    rim moves r1 and r2 by δ each. This is the largest part on a well-seen rim, and the one
//!    part that is a prior rather than a measurement: the offset is not visible in one frame.
//!    The fraction was measured against two independent truths, orifice's `synth` and another
//!    generator's frames: there the edge sits up to 0.3 px from the true boundary, either way,
//!    at σ_b = 0.9–2.4 px (see the README's accuracy section).
//!
//! Where part of the rim may be another edge (a step much shallower than the rest, as a flap's
//! outline against the tissue is), the rim stage reads it both ways and [`either_reading`]
//! widens these errors by the two readings' difference.
//!
//! Not covered: a hidden arc whose rim departs from the visible lobes (a flap pressed into
//! the hole along the whole gap), a rim taken from the wrong object (that is what `review`
//! and the candidate checks are for), and the scale's error, which is added where the
//! millimetre columns are filled ([`crate::Measurement::set_uncertainty`]).

use super::rim_model::Lobes;
use super::Uncertainty;
use crate::ellipse::Ellipse;
use nalgebra::{Matrix5, Vector5};

/// Consecutive normals whose residuals are summed before squaring (about 24 px of rim at the
/// rim stage's 3 px spacing): longer than the blur and texture that the residuals of
/// neighbours share.
pub const ARC_NORMALS: usize = 8;

/// The standard deviation of the common edge offset, as a fraction of the edge's optical blur
/// σ_b.
pub const EDGE_POSITION_FRACTION: f64 = 0.1;

/// Floor of the common edge offset's standard deviation (px): an edge sharper than the pixel
/// grid (a small hole shrunk from a larger frame, say) is located only to the sampling and
/// the compression's ringing, which moved it by 0.02–0.16 px on orifice's small synth frames.
pub const MIN_EDGE_POSITION_PX: f64 = 0.08;

/// What the rim stage found, for its uncertainty.
pub struct RimEvidence<'a> {
    /// The fitted ellipse.
    pub ellipse: &'a Ellipse,
    /// The smooth offset of the rim from the ellipse.
    pub lobes: &'a Lobes,
    /// Accepted rim points: (normal index, x, y).
    pub points: &'a [(usize, f64, f64)],
    /// Every normal's parameter on the ellipse (the whole rim, evenly in arc length).
    pub normal_params: &'a [f64],
    /// The standard deviation of the common offset of every point from the true boundary
    /// (px): [`edge_position_se_px`] for sub-pixel rim points.
    pub edge_position_se_px: f64,
}

/// The standard deviation of the common edge offset of sub-pixel rim points located on an edge
/// of optical blur `blur_px` (Gaussian σ, px).
pub fn edge_position_se_px(blur_px: f64) -> f64 {
    (EDGE_POSITION_FRACTION * blur_px).max(MIN_EDGE_POSITION_PX)
}

/// The standard errors of a reading `a` when the image allows another, `b`, as well: part of
/// the rim may be another edge (a shallow step; see `refine`), and which reading is right the
/// image does not say. Reporting `a`, its error is `a`'s own when `a` is right and `b − a` plus
/// `b`'s own when `b` is, so with even odds its variance is at most the larger own variance plus
/// half the difference squared; for each of r1, r2 and the area.
pub fn either_reading(a: (&Ellipse, &Uncertainty), b: (&Ellipse, &Uncertainty)) -> Uncertainty {
    let (ea, ua) = a;
    let (eb, ub) = b;
    let combine = |sa: f64, sb: f64, d: f64| (sa.max(sb).powi(2) + 0.5 * d * d).sqrt();
    Uncertainty {
        r1_se_px: combine(ua.r1_se_px, ub.r1_se_px, ea.r1_px - eb.r1_px),
        r2_se_px: combine(ua.r2_se_px, ub.r2_se_px, ea.r2_px - eb.r2_px),
        area_se_px2: combine(
            ua.area_se_px2,
            ub.area_se_px2,
            ea.area_px2() - eb.area_px2(),
        ),
    }
}

/// Standard errors of the ellipse's semi-axes and area from the rim evidence.
pub fn uncertainty(evidence: &RimEvidence) -> Uncertainty {
    let cov = covariance(evidence);
    let e = evidence.ellipse;
    let gradient = Vector5::new(
        0.0,
        0.0,
        std::f64::consts::PI * e.r2_px,
        std::f64::consts::PI * e.r1_px,
        0.0,
    );
    // An undetermined fit is infinitely uncertain, never (through 0·∞ = NaN) certain.
    if cov.iter().any(|v| !v.is_finite()) {
        return Uncertainty {
            r1_se_px: f64::INFINITY,
            r2_se_px: f64::INFINITY,
            area_se_px2: f64::INFINITY,
        };
    }
    let se = |variance: f64| variance.max(0.0).sqrt();
    Uncertainty {
        r1_se_px: se(cov[(2, 2)]),
        r2_se_px: se(cov[(3, 3)]),
        area_se_px2: se((gradient.transpose() * cov * gradient)[(0, 0)]),
    }
}

/// The covariance of (cx, cy, r1, r2, φ), the sum of the three parts of the module's
/// description. Where the visible points do not determine the ellipse (M singular), every
/// variance is infinite.
pub fn covariance(evidence: &RimEvidence) -> Matrix5<f64> {
    let e = evidence.ellipse;
    let visible: Vec<Visible> = evidence
        .points
        .iter()
        .map(|&(normal, x, y)| {
            let t = e.parameter_of(x, y);
            Visible {
                normal,
                t,
                jacobian: jacobian_row(e, t),
                residual_px: e.signed_distance(x, y) - evidence.lobes.at(t),
            }
        })
        .collect();
    let all: Vec<(f64, Vector5<f64>)> = evidence
        .normal_params
        .iter()
        .map(|&t| (t, jacobian_row(e, t)))
        .collect();
    let m_visible = normal_matrix(visible.iter().map(|p| p.jacobian));
    let m_all = normal_matrix(all.iter().map(|(_, j)| *j));
    let (Some(inv_visible), Some(inv_all)) = (
        m_visible
            .try_inverse()
            .filter(|m| m.iter().all(|v| v.is_finite())),
        m_all.try_inverse(),
    ) else {
        return Matrix5::from_element(f64::INFINITY);
    };
    let gaps = GapResponse {
        visible: &visible,
        all: &all,
        inv_visible: &inv_visible,
        inv_all: &inv_all,
    };
    edge_noise(&visible, &inv_visible)
        + lobes_through_gaps(evidence.lobes, &gaps)
        + edge_offset(&visible, &inv_visible, evidence.edge_position_se_px)
}

/// A located rim point, for the covariance.
struct Visible {
    /// The index of its normal (consecutive normals are neighbours on the rim).
    normal: usize,
    /// Its parameter on the ellipse.
    t: f64,
    /// Its derivatives of the distance (see [`jacobian_row`]).
    jacobian: Vector5<f64>,
    /// Its distance from the smooth rim (px).
    residual_px: f64,
}

fn normal_matrix(rows: impl Iterator<Item = Vector5<f64>>) -> Matrix5<f64> {
    rows.fold(Matrix5::zeros(), |m, j| m + j * j.transpose())
}

/// Part 1: the cluster-robust covariance of the fit from the scatter about the smooth rim,
/// with the residuals of each arc of [`ARC_NORMALS`] normals summed before squaring, and the
/// usual small-sample factor C/(C − 1) for C arcs.
fn edge_noise(visible: &[Visible], inv_visible: &Matrix5<f64>) -> Matrix5<f64> {
    let mut meat = Matrix5::zeros();
    let mut arcs = 0usize;
    for arc in visible.chunk_by(|a, b| a.normal / ARC_NORMALS == b.normal / ARC_NORMALS) {
        let g: Vector5<f64> = arc.iter().map(|p| p.jacobian * p.residual_px).sum();
        meat += g * g.transpose();
        arcs += 1;
    }
    let small_sample = if arcs > 1 {
        arcs as f64 / (arcs - 1) as f64
    } else {
        1.0
    };
    inv_visible * meat * inv_visible * small_sample
}

/// How the visible arcs' fit moves against the whole rim's when the rim moves along its normal.
struct GapResponse<'a> {
    visible: &'a [Visible],
    all: &'a [(f64, Vector5<f64>)],
    inv_visible: &'a Matrix5<f64>,
    inv_all: &'a Matrix5<f64>,
}

impl GapResponse<'_> {
    /// L f = M_V⁻¹J_Vᵀf_V − M_A⁻¹J_Aᵀf_A for an offset f(t) of the rim.
    fn of(&self, f: impl Fn(f64) -> f64) -> Vector5<f64> {
        let seen: Vector5<f64> = self.visible.iter().map(|p| p.jacobian * f(p.t)).sum();
        let whole: Vector5<f64> = self.all.iter().map(|(t, j)| j * f(*t)).sum();
        self.inv_visible * seen - self.inv_all * whole
    }
}

/// Part 2: the covariance of the visible arcs' fit about the whole rim's, for lobes of the
/// measured power in random phase.
fn lobes_through_gaps(lobes: &Lobes, gap_response: &GapResponse) -> Matrix5<f64> {
    let mut cov = Matrix5::zeros();
    for (k, &(a, b)) in lobes.coefficients.iter().enumerate() {
        let power = a * a + b * b;
        if power == 0.0 {
            continue;
        }
        let k = k as f64;
        let c = gap_response.of(|t| (k * t).cos());
        let s = gap_response.of(|t| (k * t).sin());
        cov += 0.5 * power * (c * c.transpose() + s * s.transpose());
    }
    cov
}

/// Part 3: the covariance from a common offset of every point, of standard deviation
/// `sigma_px`.
fn edge_offset(visible: &[Visible], inv_visible: &Matrix5<f64>, sigma_px: f64) -> Matrix5<f64> {
    let response = inv_visible * visible.iter().map(|p| p.jacobian).sum::<Vector5<f64>>();
    sigma_px * sigma_px * response * response.transpose()
}

/// A rim point's derivatives of its signed distance from E with respect to
/// (cx, cy, r1, r2, φ), at its parameter t: the distance moves by minus the outward normal's
/// component of the curve's own motion.
fn jacobian_row(e: &Ellipse, t: f64) -> Vector5<f64> {
    let (s, c) = t.sin_cos();
    let (a, b) = (e.r1_px, e.r2_px);
    // The outward normal in the ellipse's own frame, ∝ (cos t / a, sin t / b).
    let (nx, ny) = (b * c, a * s);
    let norm = nx.hypot(ny).max(1e-300);
    let (nx, ny) = (nx / norm, ny / norm);
    let (sin_phi, cos_phi) = e.angle_rad.sin_cos();
    let (wx, wy) = (cos_phi * nx - sin_phi * ny, sin_phi * nx + cos_phi * ny);
    -Vector5::new(wx, wy, nx * c, ny * s, ny * a * c - nx * b * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evidence_of<'a>(
        e: &'a Ellipse,
        lobes: &'a Lobes,
        points: &'a [(usize, f64, f64)],
        params: &'a [f64],
    ) -> RimEvidence<'a> {
        RimEvidence {
            ellipse: e,
            lobes,
            points,
            normal_params: params,
            edge_position_se_px: 0.15,
        }
    }

    fn rim(e: &Ellipse, params: &[f64], keep: impl Fn(f64) -> bool) -> Vec<(usize, f64, f64)> {
        moved(e, params, keep, |_| 0.0)
    }

    #[test]
    fn two_readings_add_half_their_difference_squared_to_the_larger_variance() {
        let se = |s: f64| Uncertainty {
            r1_se_px: s,
            r2_se_px: s,
            area_se_px2: 100.0 * s,
        };
        let a = Ellipse::new(0.0, 0.0, 100.0, 80.0, 0.0);
        let b = Ellipse::new(0.0, 0.0, 96.0, 80.0, 0.0);
        let both = either_reading((&a, &se(0.3)), (&b, &se(0.5)));
        assert!((both.r1_se_px - (0.25f64 + 8.0).sqrt()).abs() < 1e-12);
        assert!((both.r2_se_px - 0.5).abs() < 1e-12);
        let d = a.area_px2() - b.area_px2();
        assert!((both.area_se_px2 - (2500.0 + 0.5 * d * d).sqrt()).abs() < 1e-9);
        // The same reading twice is as certain as either.
        assert_eq!(either_reading((&a, &se(0.3)), (&a, &se(0.3))), se(0.3));
    }

    #[test]
    fn a_whole_exact_rim_is_known_to_the_edge_offset() {
        let e = Ellipse::new(400.0, 300.0, 200.0, 150.0, 0.4);
        let params = crate::segment::rim::arc_length_parameters(&e, 360);
        let points = rim(&e, &params, |_| true);
        let lobes = Lobes::default();
        let se = uncertainty(&evidence_of(&e, &lobes, &points, &params));
        // No noise, no gaps: only the common offset, 0.15 px, on each semi-axis…
        assert!((se.r1_se_px - 0.15).abs() < 0.01, "{se:?}");
        assert!((se.r2_se_px - 0.15).abs() < 0.01, "{se:?}");
        // …and perimeter × offset on the area.
        let want = e.perimeter_px() * 0.15;
        assert!((se.area_se_px2 / want - 1.0).abs() < 0.05, "{se:?} {want}");
    }

    #[test]
    fn a_hidden_half_of_a_lobed_rim_is_less_certain() {
        let e = Ellipse::new(400.0, 300.0, 200.0, 150.0, 0.4);
        let params = crate::segment::rim::arc_length_parameters(&e, 360);
        let lobes = Lobes {
            coefficients: vec![(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (2.0, 1.0), (0.0, 1.5)],
        };
        let whole = rim(&e, &params, |_| true);
        let half = rim(&e, &params, |t| t < std::f64::consts::PI);
        let se_whole = uncertainty(&evidence_of(&e, &lobes, &whole, &params));
        let se_half = uncertainty(&evidence_of(&e, &lobes, &half, &params));
        assert!(
            se_half.area_se_px2 > 3.0 * se_whole.area_se_px2,
            "{se_half:?} {se_whole:?}"
        );
    }

    /// The points of `params` moved along the normal by `offset(t)`, kept where `keep(t)`.
    fn moved(
        e: &Ellipse,
        params: &[f64],
        keep: impl Fn(f64) -> bool,
        mut offset: impl FnMut(f64) -> f64,
    ) -> Vec<(usize, f64, f64)> {
        params
            .iter()
            .enumerate()
            .filter(|(_, &t)| keep(t))
            .map(|(i, &t)| {
                let (x, y) = e.point_at(t);
                let (nx, ny) = e.outward_normal_at(t);
                let h = offset(t);
                (i, x + h * nx, y + h * ny)
            })
            .collect()
    }

    fn fitted_area(points: &[(usize, f64, f64)], start: &Ellipse) -> f64 {
        let xy: Vec<(f64, f64)> = points.iter().map(|p| (p.1, p.2)).collect();
        crate::ellipse::fit_geometric(&xy, Some(*start))
            .unwrap()
            .ellipse
            .area_px2()
    }

    /// A predicted standard error within 10 % of the spread of hundreds of fits (whose own
    /// sampling error is about 3 %).
    fn assert_agrees(predicted: f64, empirical: f64) {
        assert!(
            (predicted / empirical - 1.0).abs() < 0.1,
            "predicted {predicted} empirical {empirical}"
        );
    }

    fn standard_deviation(values: &[f64]) -> f64 {
        crate::stats::sample_sd(values, crate::stats::mean(values))
    }

    /// The sandwich's noise part against the spread of repeated fits of noisy rims.
    #[test]
    fn the_noise_part_matches_repeated_fits() {
        let e = Ellipse::new(300.0, 250.0, 120.0, 80.0, 0.7);
        let params = crate::segment::rim::arc_length_parameters(&e, 200);
        let mut rng = crate::ellipse::test_util::Noise(11);
        let sigma_px = 0.5;
        let lobes = Lobes::default();
        let mut areas = Vec::new();
        let mut predicted = Vec::new();
        for _ in 0..600 {
            let pts = moved(&e, &params, |_| true, |_| sigma_px * rng.gauss());
            areas.push(fitted_area(&pts, &e));
            let mut evidence = evidence_of(&e, &lobes, &pts, &params);
            evidence.edge_position_se_px = 0.0;
            predicted.push(uncertainty(&evidence).area_se_px2);
        }
        assert_agrees(crate::stats::median(&predicted), standard_deviation(&areas));
    }

    /// The gap part against the spread of fits of rims with random-phase lobes, a third of
    /// each hidden, about the fit of the whole rim.
    #[test]
    fn the_gap_part_matches_fits_of_random_lobes() {
        let e = Ellipse::new(300.0, 250.0, 150.0, 110.0, 0.3);
        let params = crate::segment::rim::arc_length_parameters(&e, 360);
        let amplitudes = [(3usize, 2.0), (4, 1.5), (6, 1.0)];
        let mut rng = crate::ellipse::test_util::Noise(5);
        let visible = |t: f64| t < 4.2;
        let mut differences = Vec::new();
        let mut lobes = Lobes {
            coefficients: vec![(0.0, 0.0); 7],
        };
        for _ in 0..800 {
            let phases: Vec<f64> = amplitudes
                .iter()
                .map(|_| std::f64::consts::TAU * rng.uniform())
                .collect();
            let h = |t: f64| {
                amplitudes
                    .iter()
                    .zip(&phases)
                    .map(|(&(k, a), &p)| a * (k as f64 * t + p).cos())
                    .sum::<f64>()
            };
            let whole = moved(&e, &params, |_| true, h);
            let seen = moved(&e, &params, visible, h);
            differences.push(fitted_area(&seen, &e) - fitted_area(&whole, &e));
        }
        for &(k, a) in &amplitudes {
            lobes.coefficients[k] = (a, 0.0);
        }
        // The located points follow the lobes exactly, so that only the gaps are uncertain.
        let seen = moved(&e, &params, visible, |t| lobes.at(t));
        let mut evidence = evidence_of(&e, &lobes, &seen, &params);
        evidence.edge_position_se_px = 0.0;
        assert_agrees(
            uncertainty(&evidence).area_se_px2,
            standard_deviation(&differences),
        );
    }

    #[test]
    fn too_few_points_are_infinitely_uncertain() {
        let e = Ellipse::new(0.0, 0.0, 20.0, 10.0, 0.0);
        let params = crate::segment::rim::arc_length_parameters(&e, 64);
        let points = rim(&e, &params, |t| t < 0.05);
        let lobes = Lobes::default();
        let se = uncertainty(&evidence_of(&e, &lobes, &points, &params));
        assert!(
            se.area_se_px2.is_infinite() || se.area_se_px2 > e.area_px2(),
            "{se:?}"
        );
    }
}
