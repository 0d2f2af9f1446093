//! Direct (algebraic) least-squares ellipse fit.
//!
//! R. Halir and J. Flusser, "Numerically stable direct least squares fitting of ellipses",
//! WSCG 1998 — the numerically stable form of A. Fitzgibbon, M. Pilu and R. B. Fisher,
//! "Direct least square fitting of ellipses", IEEE TPAMI 21(5), 1999. It is the algorithm behind
//! OpenCV's `fitEllipseDirect` and scikit-image's `EllipseModel`.
//!
//! The 3×3 algebra is written out here, not taken from nalgebra, for two reasons. Its
//! eigenproblem is Fitzgibbon's non-symmetric C⁻¹M, whose real eigenvalues come from the
//! characteristic cubic; nalgebra offers only the general (complex Schur) route. And this fit
//! seeds every RANSAC consensus and every rim pass, so its rounding decides which points a
//! frame keeps: a nalgebra version of the products and the inverse (tried during the tidying
//! of the code, issue 14) changed fits enough to fail the comparison with OpenCV's
//! `fitEllipseDirect` in `tests/opencv.rs`. `robust::conic_through` keeps its 5×6 elimination
//! for the same reason and because it runs thousands of times per frame.

use super::{check_finite, Ellipse, FitError};

/// Ratio of the smaller to the larger eigenvalue of the point covariance below which the points
/// are treated as collinear. The fit itself would still return *something* down to ~1e-16,
/// but such an "ellipse" is a sliver determined by rounding noise.
const COLLINEAR_RATIO: f64 = 1e-12;

/// Fits an ellipse to `points` by minimising the algebraic distance subject to the ellipse
/// constraint 4AC − B² = 1 (Halir & Flusser 1998).
///
/// Exact on exact points (any arc with ≥ 5 points in general position), but biased on noisy
/// partial arcs: it systematically shrinks them, so use [`super::fit_geometric`] for
/// measurement. The points are centred and scaled first; the fit is similarity-invariant, so
/// this only improves conditioning (pixel coordinates around 1000 make the raw scatter matrix
/// span ~12 orders of magnitude).
///
/// # Errors
/// Fewer than 5 points → [`FitError::TooFewPoints`]; collinear or coincident points →
/// [`FitError::Degenerate`]; no ellipse-type solution, or points that lie on a hyperbola or
/// parabola rather than an ellipse → [`FitError::NotAnEllipse`]; NaN/∞ → [`FitError::NonFinite`].
///
/// # Examples
/// ```
/// use orifice::ellipse::{fit_direct, FitError};
/// use orifice::Ellipse;
///
/// let truth = Ellipse::new(320.0, 240.0, 90.0, 60.0, 0.3);
/// let rim: Vec<(f64, f64)> = (0..64).map(|i| truth.point_at(f64::from(i) * 0.1)).collect();
/// let e = fit_direct(&rim)?;
/// assert!((e.r1_px - 90.0).abs() < 1e-6 && (e.r2_px - 60.0).abs() < 1e-6);
///
/// let line: Vec<(f64, f64)> = (0..10).map(|i| (f64::from(i), 2.0 * f64::from(i))).collect();
/// assert_eq!(fit_direct(&line), Err(FitError::Degenerate));
/// # Ok::<(), FitError>(())
/// ```
pub fn fit_direct(points: &[(f64, f64)]) -> Result<Ellipse, FitError> {
    check_finite(points)?;
    if points.len() < 5 {
        return Err(FitError::TooFewPoints { n: points.len() });
    }
    let norm = Normalisation::of(points)?;
    let q = || points.iter().map(|&p| norm.apply(p));
    let reduced = Reduced::of(q())?;
    let conic = reduced.ellipse_conic()?;
    let e = norm.denormalise(&Ellipse::from_conic(&conic)?);
    if another_conic_fits_much_better(&reduced, &conic, q) {
        return Err(FitError::NotAnEllipse);
    }
    Ok(e)
}

/// Similarity transform taking the points to zero mean and unit RMS radius /√2 (so each
/// coordinate has unit variance on average).
pub(crate) struct Normalisation {
    pub mx: f64,
    pub my: f64,
    pub scale: f64,
}

impl Normalisation {
    pub(crate) fn of(points: &[(f64, f64)]) -> Result<Self, FitError> {
        let n = points.len() as f64;
        let (sx, sy) = points
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (mx, my) = (sx / n, sy / n);
        let (mut cxx, mut cxy, mut cyy) = (0.0, 0.0, 0.0);
        for &(x, y) in points {
            let (dx, dy) = (x - mx, y - my);
            cxx += dx * dx;
            cxy += dx * dy;
            cyy += dy * dy;
        }
        let tr = cxx + cyy;
        if tr.is_nan() || tr <= 0.0 {
            return Err(FitError::Degenerate);
        }
        // Smaller covariance eigenvalue over the larger one: zero for collinear points.
        let det = cxx * cyy - cxy * cxy;
        let half = 0.5 * tr;
        let disc = (0.5 * (cxx - cyy)).hypot(cxy);
        let big = half + disc;
        let small = det / big;
        if small <= COLLINEAR_RATIO * big {
            return Err(FitError::Degenerate);
        }
        let scale = (tr / n / 2.0).sqrt();
        Ok(Normalisation { mx, my, scale })
    }

    pub(crate) fn apply(&self, p: (f64, f64)) -> (f64, f64) {
        ((p.0 - self.mx) / self.scale, (p.1 - self.my) / self.scale)
    }

    pub(crate) fn denormalise(&self, e: &Ellipse) -> Ellipse {
        e.scaled(self.scale).translated(self.mx, self.my)
    }
}

/// The Halir–Flusser solve, on points the caller has already centred and scaled to order one.
/// Returns the conic in those coordinates.
pub(crate) fn hf_conic(points: impl IntoIterator<Item = (f64, f64)>) -> Result<[f64; 6], FitError> {
    Reduced::of(points)?.ellipse_conic()
}

/// Halir & Flusser's reduction of the 6×6 scatter to a 3×3 problem in the quadratic
/// coefficients a1 = (A, B, C); the linear ones follow as a2 = T a1.
struct Reduced {
    /// Reduced scatter M = S1 + S2 T (symmetric, positive semi-definite), divided by n.
    m: [[f64; 3]; 3],
    /// T = −S3⁻¹ S2ᵀ.
    t: [[f64; 3]; 3],
}

impl Reduced {
    // Index loops mirror the textbook elimination; iterator forms would need split borrows.
    #[allow(clippy::needless_range_loop)]
    fn of(points: impl IntoIterator<Item = (f64, f64)>) -> Result<Reduced, FitError> {
        // Scatter matrix of the design rows [x², xy, y², x, y, 1], accumulated in one pass.
        let mut s = [[0.0f64; 6]; 6];
        let mut count = 0usize;
        for (x, y) in points {
            count += 1;
            let row = [x * x, x * y, y * y, x, y, 1.0];
            for i in 0..6 {
                for j in i..6 {
                    s[i][j] += row[i] * row[j];
                }
            }
        }
        for i in 0..6 {
            for j in 0..i {
                s[i][j] = s[j][i];
            }
        }
        if count < 5 {
            return Err(FitError::TooFewPoints { n: count });
        }
        let inv_n = 1.0 / count as f64;
        let s1 = block(&s, 0, 0).map(|r| r.map(|v| v * inv_n));
        let s2 = block(&s, 0, 3).map(|r| r.map(|v| v * inv_n));
        let s3 = block(&s, 3, 3).map(|r| r.map(|v| v * inv_n));
        let s3_inv = inv3(&s3).ok_or(FitError::Degenerate)?;
        let t = mul3(&s3_inv, &transpose3(&s2)).map(|r| r.map(|v| -v));
        let m = add3(&s1, &mul3(&s2, &t));
        Ok(Reduced { m, t })
    }

    fn full_conic(&self, a1: &[f64; 3]) -> [f64; 6] {
        let a2 = mul3v(&self.t, a1);
        [a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]]
    }

    /// Fitzgibbon's solution: the eigenvector of C1⁻¹M with 4AC − B² > 0
    /// (`C1 = [[0,0,2],[0,−1,0],[2,0,0]]` encodes the constraint 4AC − B² = 1).
    fn ellipse_conic(&self) -> Result<[f64; 6], FitError> {
        let m = &self.m;
        let m = [
            m[2].map(|v| 0.5 * v),
            m[1].map(|v| -v),
            m[0].map(|v| 0.5 * v),
        ];
        let mut best: Option<([f64; 3], f64)> = None;
        for lambda in real_eigenvalues3(&m) {
            let Some(v) = eigenvector3(&m, lambda) else {
                continue;
            };
            let cond = 4.0 * v[0] * v[2] - v[1] * v[1];
            if cond > 0.0 && best.is_none_or(|(_, c)| cond > c) {
                best = Some((v, cond));
            }
        }
        let (a1, _) = best.ok_or(FitError::NotAnEllipse)?;
        Ok(self.full_conic(&a1))
    }

    /// The unconstrained algebraic best conic under Bookstein's similarity-invariant
    /// normalisation A² + B²/2 + C² = 1 (F. L. Bookstein, "Fitting conic sections to scattered
    /// data", CGIP 9, 1979): smallest eigenvector of D M D with D = diag(1, √2, 1).
    fn free_conic(&self) -> Option<[f64; 6]> {
        let d = [1.0, std::f64::consts::SQRT_2, 1.0];
        let k: [[f64; 3]; 3] =
            std::array::from_fn(|i| std::array::from_fn(|j| d[i] * self.m[i][j] * d[j]));
        let lambda = real_eigenvalues3(&k).into_iter().min_by(f64::total_cmp)?;
        let b = eigenvector3(&k, lambda)?;
        Some(self.full_conic(&[b[0] * d[0], b[1] * d[1], b[2] * d[2]]))
    }
}

/// Model selection against forcing an ellipse onto a hyperbola or parabola: the ellipse-specific
/// constraint always yields *an* ellipse, even for points on a hyperbola. If the unconstrained
/// best conic is not an ellipse and explains the points far better (half the Sampson RMS
/// distance or less), the data are not an ellipse. On noisy elliptical data both conics fit at
/// the noise level, so the ratio stays near 1 even when noise tips the free conic into a
/// hyperbola.
fn another_conic_fits_much_better<I: Iterator<Item = (f64, f64)>>(
    reduced: &Reduced,
    ellipse: &[f64; 6],
    points: impl Fn() -> I,
) -> bool {
    let Some(free) = reduced.free_conic() else {
        return false;
    };
    let norm2 = free[0] * free[0] + 0.5 * free[1] * free[1] + free[2] * free[2];
    let cond = (4.0 * free[0] * free[2] - free[1] * free[1]) / norm2;
    if cond > 1e-6 {
        return false;
    }
    sampson_rms(&free, points()) < 0.5 * sampson_rms(ellipse, points())
}

/// RMS first-order (Sampson) distance Q/|∇Q| of the points to a conic.
fn sampson_rms(k: &[f64; 6], points: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (x, y) in points {
        let v = k[0] * x * x + k[1] * x * y + k[2] * y * y + k[3] * x + k[4] * y + k[5];
        let gx = 2.0 * k[0] * x + k[1] * y + k[3];
        let gy = k[1] * x + 2.0 * k[2] * y + k[4];
        let g2 = gx * gx + gy * gy;
        sum += if g2 > 0.0 { v * v / g2 } else { f64::INFINITY };
        n += 1;
    }
    (sum / n.max(1) as f64).sqrt()
}

fn block(s: &[[f64; 6]; 6], r: usize, c: usize) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| s[r + i][c + j]))
}

fn transpose3(a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn mul3v(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

fn add3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] + b[i][j]))
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn det3(a: &[[f64; 3]; 3]) -> f64 {
    a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
}

/// Inverse by the adjugate; `None` if (relatively) singular.
fn inv3(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let d = det3(a);
    let norm = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if d.is_nan() || d.abs() <= 1e-14 * norm.powi(3) {
        return None;
    }
    // Columns of the adjugate are cross products of the rows.
    let c0 = cross(&a[1], &a[2]);
    let c1 = cross(&a[2], &a[0]);
    let c2 = cross(&a[0], &a[1]);
    Some(std::array::from_fn(|i| [c0[i] / d, c1[i] / d, c2[i] / d]))
}

/// Real eigenvalues of a 3×3 matrix from its characteristic cubic. For the Fitzgibbon matrix
/// C⁻¹M all eigenvalues are real (it is similar to a symmetric matrix when M ≻ 0), so rounding
/// that makes a discriminant slightly negative is treated as a double root.
fn real_eigenvalues3(m: &[[f64; 3]; 3]) -> Vec<f64> {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let minors = m[0][0] * m[1][1] - m[0][1] * m[1][0] + m[0][0] * m[2][2] - m[0][2] * m[2][0]
        + m[1][1] * m[2][2]
        - m[1][2] * m[2][1];
    let det = det3(m);
    // λ³ + c2 λ² + c1 λ + c0
    let (c2, c1, c0) = (-tr, minors, -det);
    let p = c1 - c2 * c2 / 3.0;
    let q = 2.0 * c2 * c2 * c2 / 27.0 - c2 * c1 / 3.0 + c0;
    let shift = -c2 / 3.0;
    let mut roots = Vec::with_capacity(3);
    if p < 0.0 {
        let r = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * r)).clamp(-1.0, 1.0);
        let phi = arg.acos() / 3.0;
        for k in 0..3 {
            roots.push(shift + r * (phi - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos());
        }
    } else {
        // One real root (or a triple root when p = 0): Cardano.
        let disc = (q * q / 4.0 + p * p * p / 27.0).max(0.0).sqrt();
        roots.push(shift + (-q / 2.0 + disc).cbrt() + (-q / 2.0 - disc).cbrt());
    }
    // Newton polish: the trigonometric formula loses digits when roots are close.
    for r in roots.iter_mut() {
        for _ in 0..3 {
            let f = ((*r + c2) * *r + c1) * *r + c0;
            let df = (3.0 * *r + 2.0 * c2) * *r + c1;
            if df == 0.0 {
                break;
            }
            let next = *r - f / df;
            if !next.is_finite() {
                break;
            }
            *r = next;
        }
    }
    roots
}

/// Eigenvector for a (simple) eigenvalue: the largest cross product of two rows of M − λI is
/// orthogonal to all rows, hence in the null space; one step of inverse iteration then removes
/// most of the rounding error the cross product inherits from λ.
fn eigenvector3(m: &[[f64; 3]; 3], lambda: f64) -> Option<[f64; 3]> {
    let mut a = *m;
    for (i, row) in a.iter_mut().enumerate() {
        row[i] -= lambda;
    }
    let cands = [
        cross(&a[0], &a[1]),
        cross(&a[0], &a[2]),
        cross(&a[1], &a[2]),
    ];
    let norm2 = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>();
    let v = cands
        .into_iter()
        .max_by(|x, y| norm2(x).total_cmp(&norm2(y)))?;
    let n = norm2(&v).sqrt();
    if n.is_nan() || n <= 0.0 || n.is_infinite() {
        return None;
    }
    let v = v.map(|x| x / n);
    Some(inverse_iteration_step(&a, &v).unwrap_or(v))
}

/// Solves (M − λI) w = v by Gaussian elimination with partial pivoting (a zero pivot is
/// replaced by a tiny one, as usual for inverse iteration) and normalises w.
// Index loops mirror the textbook elimination; iterator forms would need split borrows.
#[allow(clippy::needless_range_loop)]
fn inverse_iteration_step(a: &[[f64; 3]; 3], v: &[f64; 3]) -> Option<[f64; 3]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let tiny = f64::EPSILON * scale.max(f64::MIN_POSITIVE);
    let mut aug: [[f64; 4]; 3] = std::array::from_fn(|i| [a[i][0], a[i][1], a[i][2], v[i]]);
    for col in 0..3 {
        let piv = (col..3).max_by(|&i, &j| aug[i][col].abs().total_cmp(&aug[j][col].abs()))?;
        aug.swap(col, piv);
        if aug[col][col].abs() < tiny {
            aug[col][col] = tiny.copysign(aug[col][col]);
        }
        for r in col + 1..3 {
            let f = aug[r][col] / aug[col][col];
            for c in col..4 {
                aug[r][c] -= f * aug[col][c];
            }
        }
    }
    let mut w = [0.0; 3];
    for r in (0..3).rev() {
        let s: f64 = (r + 1..3).map(|c| aug[r][c] * w[c]).sum();
        w[r] = (aug[r][3] - s) / aug[r][r];
    }
    let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n.is_finite() && n > 0.0 {
        Some(w.map(|x| x / n))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn exact_full_ellipse() {
        let e = Ellipse::new(812.3, 455.9, 240.0, 130.0, 0.7);
        let pts = arc_points(&e, 100, 0.1, 2.0 * PI);
        assert_close(&fit_direct(&pts).unwrap(), &e, 1e-9);
    }

    #[test]
    fn five_points_determine_the_ellipse() {
        let e = Ellipse::new(100.0, 200.0, 40.0, 25.0, 2.0);
        let pts = arc_points(&e, 5, 0.3, 2.0 * PI);
        assert_close(&fit_direct(&pts).unwrap(), &e, 1e-9);
    }

    #[test]
    fn errors() {
        let e = Ellipse::new(100.0, 200.0, 40.0, 25.0, 2.0);
        let pts = arc_points(&e, 4, 0.0, 2.0 * PI);
        assert_eq!(fit_direct(&pts), Err(FitError::TooFewPoints { n: 4 }));
        assert_eq!(fit_direct(&[]), Err(FitError::TooFewPoints { n: 0 }));
        let line: Vec<_> = (0..20)
            .map(|i| (3.0 * i as f64 + 1.0, 2.0 * i as f64 - 7.0))
            .collect();
        assert_eq!(fit_direct(&line), Err(FitError::Degenerate));
        let same = vec![(5.0, 5.0); 10];
        assert_eq!(fit_direct(&same), Err(FitError::Degenerate));
        let mut nan = arc_points(&e, 10, 0.0, 2.0 * PI);
        nan[3].1 = f64::NAN;
        assert_eq!(fit_direct(&nan), Err(FitError::NonFinite));
        nan[3].1 = f64::INFINITY;
        assert_eq!(fit_direct(&nan), Err(FitError::NonFinite));
    }

    #[test]
    fn hyperbola_and_parabola_are_rejected() {
        // Both branches of x²/30² − y²/20² = 1, shifted to image coordinates.
        let hyp: Vec<_> = (-10..=10)
            .flat_map(|i| {
                let t = i as f64 * 0.15;
                [
                    (500.0 + 30.0 * t.cosh(), 300.0 + 20.0 * t.sinh()),
                    (500.0 - 30.0 * t.cosh(), 300.0 + 20.0 * t.sinh()),
                ]
            })
            .collect();
        assert_eq!(fit_direct(&hyp), Err(FitError::NotAnEllipse));
        // One branch only.
        let hyp1: Vec<_> = (-10..=10)
            .map(|i| {
                let t = i as f64 * 0.2;
                (500.0 + 30.0 * t.cosh(), 300.0 + 20.0 * t.sinh())
            })
            .collect();
        assert_eq!(fit_direct(&hyp1), Err(FitError::NotAnEllipse));
        let par: Vec<_> = (-20..=20)
            .map(|i| {
                let x = i as f64 * 5.0;
                (400.0 + x, 100.0 + x * x / 40.0)
            })
            .collect();
        assert_eq!(fit_direct(&par), Err(FitError::NotAnEllipse));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn exact_points_recovered(
            cx in 100.0f64..1500.0, cy in 100.0f64..1500.0, a in 20.0f64..500.0,
            ratio in 0.2f64..1.0, ang in 0.0f64..PI, t0 in 0.0f64..(2.0 * PI),
            span in (PI / 2.0)..(2.0 * PI), n in 8usize..200,
        ) {
            let e = Ellipse::new(cx, cy, a, a * ratio, ang);
            let pts = arc_points(&e, n, t0, span);
            let f = fit_direct(&pts).unwrap();
            assert_close(&f, &e, 1e-9);
            prop_assert!(f.r1_px >= f.r2_px && f.angle_rad >= 0.0 && f.angle_rad < PI);
        }

        #[test]
        fn similarity_invariance(
            ang in 0.0f64..PI, rot in -PI..PI, dx in -500.0f64..500.0, dy in -500.0f64..500.0,
            seed in any::<u64>(),
        ) {
            let e = Ellipse::new(600.0, 700.0, 150.0, 90.0, ang);
            let mut noise = Noise(seed);
            let pts: Vec<_> = arc_points(&e, 60, 0.0, 1.5 * PI)
                .into_iter()
                .map(|(x, y)| (x + 0.5 * noise.gauss(), y + 0.5 * noise.gauss()))
                .collect();
            let (s, c) = rot.sin_cos();
            let moved: Vec<_> = pts.iter().map(|&(x, y)| (c * x - s * y + dx, s * x + c * y + dy)).collect();
            let f = fit_direct(&pts).unwrap();
            let g = fit_direct(&moved).unwrap();
            let (ex, ey) = (c * f.center_x_px - s * f.center_y_px + dx, s * f.center_x_px + c * f.center_y_px + dy);
            let want = Ellipse::new(ex, ey, f.r1_px, f.r2_px, f.angle_rad + rot);
            assert_close(&g, &want, 1e-9);
        }
    }
}
