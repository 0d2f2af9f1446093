//! Geometric (orthogonal-distance) ellipse fit by Levenberg–Marquardt.
//!
//! The residual of each point is its signed orthogonal distance to the ellipse. Its gradient
//! with respect to the ellipse parameters comes from the foot point alone: the foot point is a
//! stationary point of the distance along the curve, so moving the curve parameter there has no
//! first-order effect and ∂d/∂p = −n · ∂P(t*, p)/∂p at the fixed foot parameter t*
//! (S. J. Ahn, W. Rauh and H.-J. Warnecke, "Least-squares orthogonal distances fitting of
//! circle, sphere, ellipse, hyperbola, and parabola", Pattern Recognition 34(12), 2001).
//! The damping follows D. W. Marquardt (1963) with H. B. Nielsen's update rule (1999).

use super::{check_finite, fit_direct, Ellipse, FitError};
use nalgebra::{Matrix5, Vector5};

/// Iteration budget (accepted plus rejected steps). Converging runs need 3–30.
const MAX_ITERATIONS: usize = 200;
/// Relative step (in pixels over r1) below which the fit is converged. Convergence is quadratic
/// on exact data, so the remaining error is far below the promised 1e-9; rounding noise of the
/// steps is ~1e-12, so a smaller tolerance would only burn iterations.
const STEP_TOL: f64 = 1e-11;
/// Axes beyond this multiple of the data extent are runaway fits on short arcs, not hole rims;
/// such steps are rejected like any step that increases the cost.
const MAX_AXIS_FACTOR: f64 = 1e3;

/// Fits an ellipse minimising the sum of squared orthogonal distances, starting from `initial`
/// or, when `None`, from [`fit_direct`]. Unlike the direct fit it does not shrink partial arcs.
///
/// Errors: as [`fit_direct`] (for the initial guess and input checks), plus
/// [`FitError::NoConvergence`] if Levenberg–Marquardt exhausts its iteration budget.
pub fn fit_geometric(
    points: &[(f64, f64)],
    initial: Option<Ellipse>,
) -> Result<super::Fit, FitError> {
    check_finite(points)?;
    if points.len() < 5 {
        return Err(FitError::TooFewPoints { n: points.len() });
    }
    let start = match initial {
        Some(e) => e,
        None => fit_direct(points)?,
    };
    levenberg_marquardt(points, None, start)
}

/// Weighted variant of [`fit_geometric`]: minimises Σ wᵢ dᵢ². Weights must be finite and
/// non-negative, one per point ([`FitError::InvalidWeights`] otherwise); points with zero weight
/// are ignored, also for the initial direct fit, and at least five must have positive weight.
/// `rms_px` of the result is the weighted RMS `sqrt(Σ wᵢ dᵢ² / Σ wᵢ)`. Used for iteratively
/// reweighted (e.g. Tukey) refinement.
pub fn fit_geometric_weighted(
    points: &[(f64, f64)],
    weights: &[f64],
    initial: Option<Ellipse>,
) -> Result<super::Fit, FitError> {
    check_finite(points)?;
    if weights.len() != points.len() || weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(FitError::InvalidWeights {
            points: points.len(),
            weights: weights.len(),
        });
    }
    let used: Vec<(f64, f64)> = points
        .iter()
        .zip(weights)
        .filter(|(_, w)| **w > 0.0)
        .map(|(p, _)| *p)
        .collect();
    if used.len() < 5 {
        return Err(FitError::TooFewPoints { n: used.len() });
    }
    let start = match initial {
        Some(e) => e,
        None => fit_direct(&used)?,
    };
    levenberg_marquardt(points, Some(weights), start)
}

/// Parameters being optimised: log-axes keep the axes positive and make steps scale-free.
#[derive(Clone, Copy, Debug)]
struct Params([f64; 5]);

impl Params {
    fn from_ellipse(e: &Ellipse) -> Params {
        Params([
            e.center_x_px,
            e.center_y_px,
            e.r1_px.ln(),
            e.r2_px.ln(),
            e.angle_rad,
        ])
    }

    /// Raw (un-normalised) ellipse: the axes may cross during the iteration, which is harmless.
    fn ellipse(&self) -> Ellipse {
        let p = self.0;
        Ellipse {
            center_x_px: p[0],
            center_y_px: p[1],
            r1_px: p[2].exp(),
            r2_px: p[3].exp(),
            angle_rad: p[4],
        }
    }
}

/// Normal equations of one linearisation: cost = Σ wᵢ dᵢ², JᵀWJ and JᵀWd.
struct Linearisation {
    cost: f64,
    jtj: Matrix5<f64>,
    jtr: Vector5<f64>,
}

/// Evaluates residuals and their Jacobian at `e`. The local-frame projection needs r1 ≥ r2,
/// so axes that crossed are swapped here (with the matching column swap and θ + π/2).
fn linearise(points: &[(f64, f64)], weights: Option<&[f64]>, e: &Ellipse) -> Linearisation {
    let swapped = e.r1_px < e.r2_px;
    let geo = if swapped {
        Ellipse {
            r1_px: e.r2_px,
            r2_px: e.r1_px,
            angle_rad: e.angle_rad + std::f64::consts::FRAC_PI_2,
            ..*e
        }
    } else {
        *e
    };
    let (a2, b2) = (geo.r1_px * geo.r1_px, geo.r2_px * geo.r2_px);
    let (s, c) = geo.angle_rad.sin_cos();
    let mut lin = Linearisation {
        cost: 0.0,
        jtj: Matrix5::zeros(),
        jtr: Vector5::zeros(),
    };
    for (i, &(x, y)) in points.iter().enumerate() {
        let w = weights.map_or(1.0, |w| w[i]);
        if w == 0.0 {
            continue;
        }
        let pr = geo.project(x, y);
        let (x0, x1) = pr.foot_local;
        let (gx, gy) = (x0 / a2, x1 / b2);
        let gn = (gx * gx + gy * gy).sqrt();
        let (nx, ny) = (gx / gn, gy / gn);
        let d = pr.dist;
        let mut j = [
            -(c * nx - s * ny),
            -(s * nx + c * ny),
            -x0 * nx,
            -x1 * ny,
            -(ny * x0 - nx * x1),
        ];
        if swapped {
            j.swap(2, 3);
        }
        lin.cost += w * d * d;
        // The upper triangle only, mirrored once at the end: this loop is the fit's hot path.
        for r in 0..5 {
            lin.jtr[r] += w * j[r] * d;
            for k in r..5 {
                lin.jtj[(r, k)] += w * j[r] * j[k];
            }
        }
    }
    lin.jtj.fill_lower_triangle_with_upper_triangle();
    lin
}

/// Cholesky solve of a 5×5 SPD system; `None` if not positive definite.
fn solve5(a: &Matrix5<f64>, b: &Vector5<f64>) -> Option<Vector5<f64>> {
    let x = a.cholesky()?.solve(b);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The start must be a finite ellipse with positive axes.
fn check_start(start: &Ellipse) -> Result<(), FitError> {
    let finite = [
        start.center_x_px,
        start.center_y_px,
        start.r1_px,
        start.r2_px,
        start.angle_rad,
    ]
    .iter()
    .all(|v| v.is_finite());
    if !finite || start.r2_px <= 0.0 {
        return Err(FitError::NonFinite);
    }
    Ok(())
}

/// The damped normal equations (JᵀJ + μD) of Marquardt's scaling D = diag(JᵀJ), floored so a
/// vanishing column (θ of a near-circle) still gets damped instead of making the system
/// singular.
fn damped(jtj: &Matrix5<f64>, mu: f64) -> Matrix5<f64> {
    let dmax = jtj.diagonal().iter().fold(0.0f64, |m, &v| m.max(v));
    let mut a = *jtj;
    for i in 0..5 {
        a[(i, i)] += mu * a[(i, i)].max(1e-12 * dmax);
    }
    a
}

/// The largest move (px) a step makes: of the centre, of the axes, or of a rim point by the
/// turn.
fn step_size_px(delta: &Vector5<f64>, cur: &Ellipse) -> f64 {
    delta[0]
        .abs()
        .max(delta[1].abs())
        .max(cur.r1_px.max(cur.r2_px) * delta[2].abs().max(delta[3].abs()))
        .max((cur.r1_px - cur.r2_px).abs() * delta[4].abs())
}

/// A trial ellipse worth evaluating: finite, positive axes below `max_axis`.
fn plausible(e: &Ellipse, max_axis: f64) -> bool {
    e.r1_px.is_finite()
        && e.r2_px.is_finite()
        && e.r1_px < max_axis
        && e.r2_px < max_axis
        && e.r1_px > 0.0
        && e.r2_px > 0.0
}

/// Nielsen's damping update from the gain ratio of actual to predicted reduction. With
/// (JᵀJ + μD)δ = −g the Gauss–Newton model predicts a drop of −δᵀg + μ δᵀDδ.
fn damping_after_success(
    mu: f64,
    delta: &Vector5<f64>,
    neg_g: &Vector5<f64>,
    damping: &Matrix5<f64>,
    actual: f64,
) -> f64 {
    let predicted = delta.dot(neg_g)
        + (0..5)
            .map(|i| delta[i] * delta[i] * damping[(i, i)])
            .sum::<f64>();
    let rho = if predicted > 0.0 {
        actual / predicted
    } else {
        1.0
    };
    mu * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3))
}

fn levenberg_marquardt(
    points: &[(f64, f64)],
    weights: Option<&[f64]>,
    start: Ellipse,
) -> Result<super::Fit, FitError> {
    check_start(&start)?;
    let extent = data_extent(points, weights);
    let max_axis = MAX_AXIS_FACTOR * extent.max(start.r1_px);
    let total_weight: f64 = weights.map_or(points.len() as f64, |w| w.iter().sum());

    let mut p = Params::from_ellipse(&start);
    let mut lin = linearise(points, weights, &p.ellipse());
    if !lin.cost.is_finite() {
        return Err(FitError::NonFinite);
    }
    // Dimensionless because the damping is scaled by diag(JᵀJ); a start from the direct fit is
    // usually within the Gauss–Newton basin, so start with little damping.
    let mut mu = 1e-3;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut converged = lin.cost == 0.0;
    while !converged && iterations < MAX_ITERATIONS {
        iterations += 1;
        let a = damped(&lin.jtj, mu);
        let neg_g = -lin.jtr;
        let Some(delta) = solve5(&a, &neg_g) else {
            mu *= nu;
            nu *= 2.0;
            continue;
        };
        let cur = p.ellipse();
        let step_px = step_size_px(&delta, &cur);
        let scale = cur.r1_px.max(cur.r2_px);
        let mut trial = p;
        for (t, d) in trial.0.iter_mut().zip(delta.iter()) {
            *t += d;
        }
        let te = trial.ellipse();
        let tlin = plausible(&te, max_axis).then(|| linearise(points, weights, &te));
        match tlin {
            Some(t) if t.cost.is_finite() && t.cost <= lin.cost => {
                let reduction = lin.cost - t.cost;
                mu = damping_after_success(mu, &delta, &neg_g, &(a - lin.jtj), reduction);
                nu = 2.0;
                p = trial;
                lin = t;
                if step_px <= STEP_TOL * scale
                    || lin.cost == 0.0
                    || reduction <= 1e-13 * lin.cost && step_px <= 1e-8 * scale
                {
                    converged = true;
                }
            }
            _ => {
                // A rejected step this small means we are at the minimum to rounding precision.
                if step_px <= STEP_TOL * scale {
                    converged = true;
                }
                mu *= nu;
                nu *= 2.0;
                if !mu.is_finite() {
                    converged = true;
                }
            }
        }
    }
    if !converged {
        return Err(FitError::NoConvergence);
    }
    let r = p.ellipse();
    let ellipse = Ellipse::new(r.center_x_px, r.center_y_px, r.r1_px, r.r2_px, r.angle_rad);
    Ok(super::Fit {
        ellipse,
        rms_px: (lin.cost / total_weight).sqrt(),
        iterations,
    })
}

/// Largest coordinate range of the points in use.
fn data_extent(points: &[(f64, f64)], weights: Option<&[f64]>) -> f64 {
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for (i, &(x, y)) in points.iter().enumerate() {
        if weights.is_some_and(|w| w[i] == 0.0) {
            continue;
        }
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    (hi.0 - lo.0).max(hi.1 - lo.1)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::super::{fit_direct, rms_distance};
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn exact_full_ellipse_from_perturbed_start() {
        let e = Ellipse::new(812.3, 455.9, 240.0, 130.0, 0.7);
        let pts = arc_points(&e, 100, 0.1, 2.0 * PI);
        let start = Ellipse::new(800.0, 470.0, 200.0, 150.0, 0.2);
        let f = fit_geometric(&pts, Some(start)).unwrap();
        assert_close(&f.ellipse, &e, 1e-9);
        assert!(f.rms_px < 1e-9);
    }

    #[test]
    fn half_arc_with_noise_is_not_shrunk() {
        let truth = Ellipse::new(640.0, 480.0, 120.0, 80.0, 0.4);
        // σ = 1 px: the direct fit's shrinkage (≈ −1.6 % in area) is then well above the
        // geometric fit's statistical spread with 5000 points (≈ 0.25 %).
        let mut noise = Noise(7);
        let pts: Vec<_> = arc_points(&truth, 5000, 0.3, PI)
            .into_iter()
            .map(|(x, y)| (x + noise.gauss(), y + noise.gauss()))
            .collect();
        let direct = fit_direct(&pts).unwrap();
        let geo = fit_geometric(&pts, None).unwrap();
        let rel = |e: &Ellipse| e.area_px2() / truth.area_px2() - 1.0;
        assert!(
            rel(&geo.ellipse).abs() < 0.005,
            "geometric area off by {}",
            rel(&geo.ellipse)
        );
        assert!(
            rel(&direct) < -0.01,
            "direct fit should shrink, got {}",
            rel(&direct)
        );
        assert!((geo.rms_px - rms_distance(&geo.ellipse, &pts)).abs() < 1e-12);
        assert!(geo.rms_px < rms_distance(&direct, &pts));
    }

    #[test]
    fn circle_and_near_circle() {
        for ratio in [1.0, 0.99999, 0.999] {
            let e = Ellipse::new(300.0, 200.0, 50.0, 50.0 * ratio, 1.0);
            let pts = arc_points(&e, 200, 0.0, 2.0 * PI);
            let f = fit_geometric(&pts, Some(Ellipse::new(305.0, 195.0, 45.0, 40.0, 0.3))).unwrap();
            assert_close(&f.ellipse, &e, 1e-9);
        }
    }

    #[test]
    fn weighted_ignores_zero_weight_outliers() {
        let e = Ellipse::new(500.0, 500.0, 100.0, 60.0, 2.5);
        let mut pts = arc_points(&e, 100, 0.0, 2.0 * PI);
        let mut w = vec![1.0; pts.len()];
        pts.extend([(500.0, 500.0), (700.0, 520.0), (420.0, 380.0)]);
        w.extend([0.0, 0.0, 0.0]);
        let f = fit_geometric_weighted(&pts, &w, None).unwrap();
        assert_close(&f.ellipse, &e, 1e-9);
        assert_eq!(
            fit_geometric_weighted(&pts, &w[1..], None),
            Err(FitError::InvalidWeights {
                points: 103,
                weights: 102
            })
        );
        w[0] = -1.0;
        assert!(matches!(
            fit_geometric_weighted(&pts, &w, None),
            Err(FitError::InvalidWeights { .. })
        ));
        let zero = vec![0.0; pts.len()];
        assert_eq!(
            fit_geometric_weighted(&pts, &zero, None),
            Err(FitError::TooFewPoints { n: 0 })
        );
    }

    #[test]
    fn errors_do_not_panic() {
        assert_eq!(
            fit_geometric(&[(0.0, 0.0); 3], None),
            Err(FitError::TooFewPoints { n: 3 })
        );
        let line: Vec<_> = (0..10).map(|i| (i as f64, 2.0 * i as f64)).collect();
        assert_eq!(fit_geometric(&line, None), Err(FitError::Degenerate));
        let mut pts = arc_points(&Ellipse::new(0.0, 0.0, 5.0, 3.0, 0.0), 10, 0.0, 6.0);
        pts[0].0 = f64::NAN;
        assert_eq!(fit_geometric(&pts, None), Err(FitError::NonFinite));
        let ok = arc_points(&Ellipse::new(0.0, 0.0, 5.0, 3.0, 0.0), 10, 0.0, 6.0);
        let bad_start = Ellipse {
            r1_px: f64::NAN,
            ..Ellipse::new(0.0, 0.0, 5.0, 3.0, 0.0)
        };
        assert_eq!(
            fit_geometric(&ok, Some(bad_start)),
            Err(FitError::NonFinite)
        );
        // Collinear points with a given start: must end in an error or a (meaningless) fit,
        // never a panic or NaN ellipse.
        if let Ok(f) = fit_geometric(&line, Some(Ellipse::new(5.0, 10.0, 8.0, 3.0, 1.0))) {
            assert!(f.ellipse.r1_px.is_finite() && f.ellipse.r2_px > 0.0);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn exact_arcs_recovered(
            cx in 100.0f64..1500.0, cy in 100.0f64..1500.0, a in 20.0f64..500.0,
            ratio in 0.2f64..1.0, ang in 0.0f64..PI, t0 in 0.0f64..(2.0 * PI),
            span in (PI / 2.0)..(2.0 * PI), n in 20usize..300,
        ) {
            let e = Ellipse::new(cx, cy, a, a * ratio, ang);
            let pts = arc_points(&e, n, t0, span);
            // Start away from the truth so the optimiser, not the direct fit, does the work.
            let start = Ellipse::new(cx + 0.02 * a, cy - 0.02 * a, a * 1.05, a * ratio * 0.95, ang + 0.05);
            let f = fit_geometric(&pts, Some(start)).unwrap();
            assert_close(&f.ellipse, &e, 1e-9);
            prop_assert!(f.ellipse.r1_px >= f.ellipse.r2_px);
            prop_assert!(f.ellipse.angle_rad >= 0.0 && f.ellipse.angle_rad < PI);
            let g = fit_geometric(&pts, None).unwrap();
            assert_close(&g.ellipse, &e, 1e-9);
        }

        #[test]
        fn rigid_motion_invariance(
            rot in -PI..PI, dx in -300.0f64..300.0, dy in -300.0f64..300.0, seed in any::<u64>(),
        ) {
            let e = Ellipse::new(700.0, 600.0, 150.0, 90.0, 0.9);
            let mut noise = Noise(seed);
            let pts: Vec<_> = arc_points(&e, 80, 0.0, 1.2 * PI)
                .into_iter()
                .map(|(x, y)| (x + 0.7 * noise.gauss(), y + 0.7 * noise.gauss()))
                .collect();
            let (s, c) = rot.sin_cos();
            let moved: Vec<_> = pts.iter().map(|&(x, y)| (c * x - s * y + dx, s * x + c * y + dy)).collect();
            let f = fit_geometric(&pts, None).unwrap().ellipse;
            let g = fit_geometric(&moved, None).unwrap().ellipse;
            let (ex, ey) = (c * f.center_x_px - s * f.center_y_px + dx, s * f.center_x_px + c * f.center_y_px + dy);
            let want = Ellipse::new(ex, ey, f.r1_px, f.r2_px, f.angle_rad + rot);
            assert_close(&g, &want, 1e-8);
        }
    }
}
