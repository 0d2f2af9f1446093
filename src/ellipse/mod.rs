//! Ellipse geometry and ellipse fitting for hole-rim points.
//!
//! Three fitters build on each other:
//! * [`fit_direct`] — algebraic, closed form, ellipse-specific (Halir & Flusser 1998). Fast and
//!   never iterates, but biased: it shrinks ellipses fitted to partial arcs.
//! * [`fit_geometric`] / [`fit_geometric_weighted`] — orthogonal-distance least squares by
//!   Levenberg–Marquardt, started from the direct fit. Unbiased for partial arcs.
//! * [`fit_robust`] — RANSAC on minimal conics, then the geometric fit on the inliers, for rims
//!   contaminated by hairs, tissue flaps and cracks.
//!
//! All coordinates follow the conventions documented once on [`Ellipse`].

mod direct;
mod geometric;
mod robust;

pub use direct::fit_direct;
pub use geometric::{fit_geometric, fit_geometric_weighted};
pub use robust::{fit_robust, fit_robust_from, RobustFit, RobustOptions};

use std::f64::consts::PI;

/// An ellipse in image pixel coordinates.
///
/// x = image columns (rightwards), y = image rows (downwards); (0,0) is the CENTRE of the
/// top-left pixel.
/// `r1_px >= r2_px > 0` are SEMI-axes. `angle_rad` in [0, π) is the direction of the major
/// axis (r1), measured from +x towards +y (i.e. clockwise on screen, because y points down).
///
/// The parametric form used throughout ([`Ellipse::point_at`]) is
/// `(cx, cy) + R(angle) · (r1 cos t, r2 sin t)`, so `t = 0` is the end of the major axis in the
/// direction `angle_rad`, and `t` increases from +x towards +y as well.
///
/// ImageJ and Fiji put the top-left pixel's CENTRE at (0.5, 0.5) (their integer coordinates
/// are pixel corners), with the same axes and the same y-down sense of angles. So an ImageJ
/// coordinate is orifice's plus [`IMAGEJ_PIXEL_CENTRE_OFFSET_PX`] on both axes, and lengths and
/// angles are the same: [`to_imagej_px`] and [`from_imagej_px`] are the only conversion, used by
/// every reader and writer of ImageJ ROIs ([`crate::imagej_roi`]).
///
/// For an exact circle (`r1_px == r2_px`) the angle is meaningless; [`Ellipse::new`] sets it to
/// 0 so that equal circles compare equal. Near-circles keep whatever (ill-determined) angle they
/// were given, so compare angles only when the axis ratio is clearly below 1.
///
/// # Examples
/// ```
/// use orifice::Ellipse;
/// use std::f64::consts::{FRAC_PI_2, PI};
///
/// // Axes given the wrong way round are swapped and the angle turned by a quarter.
/// let e = Ellipse::new(100.0, 80.0, 20.0, 30.0, 0.0);
/// assert_eq!((e.r1_px, e.r2_px), (30.0, 20.0));
/// assert!((e.angle_rad - FRAC_PI_2).abs() < 1e-12);
/// // t = 0 is the end of the major axis, here straight down the image (+y).
/// let (x, y) = e.point_at(0.0);
/// assert!((x - 100.0).abs() < 1e-9 && (y - 110.0).abs() < 1e-9);
/// assert!((e.area_px2() - PI * 30.0 * 20.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre column, px.
    pub center_x_px: f64,
    /// Centre row, px.
    pub center_y_px: f64,
    /// Major semi-axis, px.
    pub r1_px: f64,
    /// Minor semi-axis, px.
    pub r2_px: f64,
    /// Major-axis direction in [0, π), from +x towards +y.
    pub angle_rad: f64,
}

/// Where ImageJ puts the centre of the top-left pixel, on each axis, in orifice's pixels (see
/// [`Ellipse`]).
pub const IMAGEJ_PIXEL_CENTRE_OFFSET_PX: f64 = 0.5;

/// An orifice point (pixel centres at integers) in ImageJ's coordinates (centres at +0.5).
///
/// # Examples
/// ```
/// use orifice::ellipse::{from_imagej_px, to_imagej_px};
/// // The centre of the top-left pixel.
/// assert_eq!(to_imagej_px((0.0, 0.0)), (0.5, 0.5));
/// assert_eq!(from_imagej_px(to_imagej_px((3.25, 7.0))), (3.25, 7.0));
/// ```
pub fn to_imagej_px((x, y): (f64, f64)) -> (f64, f64) {
    (
        x + IMAGEJ_PIXEL_CENTRE_OFFSET_PX,
        y + IMAGEJ_PIXEL_CENTRE_OFFSET_PX,
    )
}

/// An ImageJ point (pixel centres at +0.5) in orifice's coordinates; the inverse of
/// [`to_imagej_px`].
pub fn from_imagej_px((x, y): (f64, f64)) -> (f64, f64) {
    (
        x - IMAGEJ_PIXEL_CENTRE_OFFSET_PX,
        y - IMAGEJ_PIXEL_CENTRE_OFFSET_PX,
    )
}

/// Why a fit (or a conic conversion) failed. The messages are meant for end users.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// A conic has five degrees of freedom, so fewer than five points cannot determine it.
    #[error("need at least 5 points to fit an ellipse, got {n}")]
    TooFewPoints {
        /// Number of points supplied (or usable).
        n: usize,
    },
    /// The points lie (numerically) on a line or are all coincident.
    #[error("the points are collinear or coincident; no ellipse passes through them")]
    Degenerate,
    /// The best conic through the points is a hyperbola, a parabola, a line pair or imaginary.
    #[error("the points do not describe an ellipse")]
    NotAnEllipse,
    /// The iterative fit did not settle within its iteration budget.
    #[error("the ellipse fit did not converge")]
    NoConvergence,
    /// NaN or infinity in the input, or the computation produced one.
    #[error("the points (or weights) contain NaN or infinite values")]
    NonFinite,
    /// Weights of a weighted fit are not one finite, non-negative value per point.
    #[error(
        "weights must be one finite, non-negative value per point ({points} points, {weights} weights)"
    )]
    InvalidWeights {
        /// Number of points.
        points: usize,
        /// Number of weights.
        weights: usize,
    },
    /// The robust fit found too small a consensus set to trust.
    #[error("only {inliers} of {total} points agree on an ellipse (need at least {needed})")]
    TooFewInliers {
        /// Points within the inlier threshold of the best ellipse.
        inliers: usize,
        /// Total number of points.
        total: usize,
        /// Minimum required by `RobustOptions::min_inlier_fraction`.
        needed: usize,
    },
}

/// The result of a geometric (orthogonal-distance) fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The fitted ellipse.
    pub ellipse: Ellipse,
    /// RMS orthogonal distance of the points used, px (weighted RMS for weighted fits:
    /// `sqrt(Σ wᵢ dᵢ² / Σ wᵢ)`).
    pub rms_px: f64,
    /// Levenberg–Marquardt iterations taken (accepted or rejected steps).
    pub iterations: usize,
}

/// Foot point of the orthogonal projection, in the ellipse's local frame (major axis along
/// local x), together with the signed distance. Shared by `signed_distance`, `closest_point`
/// and the geometric fit's Jacobian so all three agree exactly.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Projection {
    /// Signed distance, positive outside.
    pub dist: f64,
    /// Foot point in local coordinates.
    pub foot_local: (f64, f64),
}

impl Ellipse {
    /// Builds a normalised ellipse: swaps the axes (adding π/2 to the angle) if `a < b`, takes
    /// absolute values of the axes (a negative semi-axis describes the same curve) and wraps the
    /// angle into [0, π). An exact circle gets angle 0 (see the type docs). No other validation:
    /// zero or non-finite axes are passed through, the fitters never produce them.
    pub fn new(center_x_px: f64, center_y_px: f64, a: f64, b: f64, angle_rad: f64) -> Ellipse {
        let (mut a, mut b, mut angle) = (a.abs(), b.abs(), angle_rad);
        if a < b {
            std::mem::swap(&mut a, &mut b);
            angle += PI / 2.0;
        }
        let mut angle = angle.rem_euclid(PI);
        // rem_euclid can round a tiny negative input up to exactly π.
        if angle >= PI || a == b {
            angle = 0.0;
        }
        Ellipse {
            center_x_px,
            center_y_px,
            r1_px: a,
            r2_px: b,
            angle_rad: angle,
        }
    }

    /// The ellipse inscribed in an OpenCV `RotatedRect`, as `fitEllipse`, `fitEllipseAMS` and
    /// `fitEllipseDirect` return it: `width` and `height` are FULL axis lengths, `width` lies
    /// along `angle_deg` (degrees, from +x towards +y, the same screen sense as orifice's) and
    /// `height` across it, and OpenCV may return the same ellipse as (w, h, θ) or (h, w, θ ± 90°),
    /// with θ outside [0, 180). Halving the lengths and letting [`Ellipse::new`] order the axes
    /// and wrap the angle gives the one normalised form. OpenCV's (0, 0) is the centre of the
    /// top-left pixel, as orifice's, so the centre is taken as it is.
    pub fn from_rotated_rect(
        center_x_px: f64,
        center_y_px: f64,
        width_px: f64,
        height_px: f64,
        angle_deg: f64,
    ) -> Ellipse {
        Ellipse::new(
            center_x_px,
            center_y_px,
            0.5 * width_px,
            0.5 * height_px,
            angle_deg.to_radians(),
        )
    }

    /// Major-axis direction in degrees, in [0, 180).
    pub fn angle_deg(&self) -> f64 {
        let d = self.angle_rad.to_degrees();
        if d >= 180.0 {
            d - 180.0
        } else {
            d
        }
    }

    /// Area π r1 r2, px².
    pub fn area_px2(&self) -> f64 {
        PI * self.r1_px * self.r2_px
    }

    /// Perimeter by Ramanujan's second approximation (relative error below 4e-10 for axis
    /// ratios ≥ 0.2, far under pixel noise; exact for circles).
    pub fn perimeter_px(&self) -> f64 {
        let (a, b) = (self.r1_px, self.r2_px);
        if a + b == 0.0 {
            return 0.0;
        }
        let h = ((a - b) / (a + b)).powi(2);
        PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))
    }

    /// Point at parameter `t` (radians): `centre + R(angle)·(r1 cos t, r2 sin t)`.
    /// `t` is the eccentric anomaly, not the polar angle of the point.
    pub fn point_at(&self, t: f64) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        let (u, v) = (self.r1_px * t.cos(), self.r2_px * t.sin());
        (
            self.center_x_px + c * u - s * v,
            self.center_y_px + s * u + c * v,
        )
    }

    /// Unit outward normal at parameter `t` (same parameterisation as [`Ellipse::point_at`]).
    pub fn outward_normal_at(&self, t: f64) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        // Gradient of the implicit form (x/a)²+(y/b)² ∝ (b cos t, a sin t) in the local frame.
        let (u, v) = (self.r2_px * t.cos(), self.r1_px * t.sin());
        // sqrt of the sum rather than hypot: pixel-scale values cannot overflow, and glibc's
        // hypot costs as much as the rest of a rim sample.
        let n = (u * u + v * v).sqrt();
        let (u, v) = (u / n, v / n);
        (c * u - s * v, s * u + c * v)
    }

    /// Half-width and half-height of the axis-aligned bounding box (px).
    pub fn half_extents(&self) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        (
            (self.r1_px * c).hypot(self.r2_px * s),
            (self.r1_px * s).hypot(self.r2_px * c),
        )
    }

    /// Scales centre and axes by `factor` about the image origin, e.g. to map a fit between
    /// image-pyramid levels. Note the origin is the centre of the top-left pixel: if a pyramid
    /// level is made by averaging k×k pixel blocks, pixel centres map as `x' = (x + 0.5)/k − 0.5`,
    /// i.e. `scaled(1/k).translated(0.5/k − 0.5, 0.5/k − 0.5)`, not `scaled(1/k)` alone.
    pub fn scaled(&self, factor: f64) -> Ellipse {
        Ellipse::new(
            self.center_x_px * factor,
            self.center_y_px * factor,
            self.r1_px * factor,
            self.r2_px * factor,
            self.angle_rad,
        )
    }

    /// Moves the ellipse by (dx, dy) px.
    pub fn translated(&self, dx: f64, dy: f64) -> Ellipse {
        Ellipse {
            center_x_px: self.center_x_px + dx,
            center_y_px: self.center_y_px + dy,
            ..*self
        }
    }

    /// Implicit conic `[A, B, C, D, E, F]` with `A x² + B xy + C y² + D x + E y + F = 0` on the
    /// curve. Scaled so the left-hand side is −1 at the centre, negative inside and positive
    /// outside (so `A + C > 0`).
    pub fn to_conic(&self) -> [f64; 6] {
        let (s, c) = self.angle_rad.sin_cos();
        let (ia2, ib2) = (1.0 / self.r1_px.powi(2), 1.0 / self.r2_px.powi(2));
        let a = c * c * ia2 + s * s * ib2;
        let b = 2.0 * s * c * (ia2 - ib2);
        let cc = s * s * ia2 + c * c * ib2;
        let (x0, y0) = (self.center_x_px, self.center_y_px);
        let d = -2.0 * a * x0 - b * y0;
        let e = -b * x0 - 2.0 * cc * y0;
        let f = a * x0 * x0 + b * x0 * y0 + cc * y0 * y0 - 1.0;
        [a, b, cc, d, e, f]
    }

    /// Converts a conic to an ellipse. Any nonzero scaling of the coefficients is accepted.
    /// Fails with [`FitError::NotAnEllipse`] for hyperbolas, parabolas, line pairs, points and
    /// imaginary ellipses, and with [`FitError::NonFinite`] for NaN/∞ coefficients.
    pub fn from_conic(conic: &[f64; 6]) -> Result<Ellipse, FitError> {
        if conic.iter().any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite);
        }
        // Scale-free tests need coefficients of order one.
        let scale = conic[..3].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if scale == 0.0 {
            return Err(FitError::NotAnEllipse);
        }
        let sign = if conic[0] + conic[2] < 0.0 { -1.0 } else { 1.0 };
        let k = sign / scale;
        let [a, b, c, d, e, f] = conic.map(|v| v * k);
        let det = 4.0 * a * c - b * b;
        // det relative to the quadratic part: ≤ 0 is a hyperbola/parabola; tiny positive values
        // are parabolas polluted by rounding, whose "axes" would be astronomically long.
        if det <= 1e-14 {
            return Err(FitError::NotAnEllipse);
        }
        let x0 = (b * e - 2.0 * c * d) / det;
        let y0 = (b * d - 2.0 * a * e) / det;
        let f0 = f + 0.5 * (d * x0 + e * y0);
        if f0.partial_cmp(&0.0) != Some(std::cmp::Ordering::Less) {
            return Err(FitError::NotAnEllipse);
        }
        let mean = 0.5 * (a + c);
        let half_diff = (0.5 * (a - c)).hypot(0.5 * b);
        let lam_large = mean + half_diff;
        // Product form avoids cancellation in mean − half_diff for elongated ellipses.
        let lam_small = (det / 4.0) / lam_large;
        let r1 = (-f0 / lam_small).sqrt();
        let r2 = (-f0 / lam_large).sqrt();
        let angle = 0.5 * (-b).atan2(c - a);
        let el = Ellipse::new(x0, y0, r1, r2, angle);
        if [el.center_x_px, el.center_y_px, el.r1_px, el.r2_px]
            .iter()
            .all(|v| v.is_finite())
            && el.r2_px > 0.0
        {
            Ok(el)
        } else {
            Err(FitError::NotAnEllipse)
        }
    }

    /// True orthogonal (Euclidean) distance from (x, y) to the curve: positive outside,
    /// negative inside, zero on it.
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        self.project(x, y).dist
    }

    /// The point of the curve nearest to (x, y). For the centre of a non-circular ellipse (and
    /// other points on the major axis near the centre) there are two nearest points; one of them
    /// is returned.
    pub fn closest_point(&self, x: f64, y: f64) -> (f64, f64) {
        let p = self.project(x, y);
        self.local_to_world(p.foot_local)
    }

    /// The parameter angle t ∈ [0, 2π) of (x, y): the t of [`Ellipse::point_at`] in the
    /// direction of (x, y) once the axes are scaled to a circle. Exact for points on the curve;
    /// near it, close to the parameter of the nearest point.
    pub fn parameter_of(&self, x: f64, y: f64) -> f64 {
        let (u, v) = self.world_to_local(x, y);
        (v / self.r2_px)
            .atan2(u / self.r1_px)
            .rem_euclid(std::f64::consts::TAU)
    }

    /// Maps world coordinates to the local frame (centre at the origin, major axis along +x).
    pub(crate) fn world_to_local(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        let (dx, dy) = (x - self.center_x_px, y - self.center_y_px);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// Inverse of [`Ellipse::world_to_local`].
    pub(crate) fn local_to_world(&self, (u, v): (f64, f64)) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        (
            self.center_x_px + c * u - s * v,
            self.center_y_px + s * u + c * v,
        )
    }

    /// Orthogonal projection onto the curve, following D. Eberly, "Distance from a Point to an
    /// Ellipse, an Ellipsoid, or a Hyperellipsoid" (Geometric Tools, 2013): reduce to the first
    /// quadrant by symmetry, then find the unique root of a monotone convex secular function.
    /// Eberly bisects; we use a bracketed Newton (bisection fallback) for speed, which keeps the
    /// same robustness because the bracket is maintained.
    pub(crate) fn project(&self, x: f64, y: f64) -> Projection {
        let (u, v) = self.world_to_local(x, y);
        let (e0, e1) = (self.r1_px, self.r2_px);
        let (y0, y1) = (u.abs(), v.abs());
        let (x0, x1, inside) = project_first_quadrant(e0, e1, y0, y1);
        let dist = ((x0 - y0) * (x0 - y0) + (x1 - y1) * (x1 - y1)).sqrt();
        let foot_local = (x0.copysign(u), x1.copysign(v));
        Projection {
            dist: if inside { -dist } else { dist },
            foot_local,
        }
    }
}

/// Eberly's first-quadrant projection for semi-axes e0 ≥ e1 > 0 and y0, y1 ≥ 0.
/// Returns the foot point and whether the query point is strictly inside.
fn project_first_quadrant(e0: f64, e1: f64, y0: f64, y1: f64) -> (f64, f64, bool) {
    let z0 = y0 / e0;
    let z1 = y1 / e1;
    let g = z0 * z0 + z1 * z1 - 1.0;
    let inside = g < 0.0;
    if y1 > 0.0 {
        if y0 > 0.0 {
            if g == 0.0 {
                return (y0, y1, false);
            }
            let r0 = (e0 / e1) * (e0 / e1);
            let ubar = secular_root(r0, z0, z1, g);
            let x0 = r0 * y0 / (ubar + r0 - 1.0);
            let x1 = y1 / ubar;
            (x0, x1, inside)
        } else {
            (0.0, e1, inside)
        }
    } else {
        // On the major axis: inside points close to the centre project off-axis (the evolute
        // cusp is at x = (e0² − e1²)/e0).
        let numer0 = e0 * y0;
        let denom0 = e0 * e0 - e1 * e1;
        if numer0 < denom0 {
            let xde0 = numer0 / denom0;
            (e0 * xde0, e1 * (1.0 - xde0 * xde0).max(0.0).sqrt(), inside)
        } else {
            (e0, 0.0, inside)
        }
    }
}

/// Root of Eberly's secular function, written in u = s + 1 so that roots next to s = −1 (points
/// near the major axis inside the evolute) keep full relative precision:
/// G(u) = (r0 z0 / (u + r0 − 1))² + (z1 / u)² − 1, strictly decreasing and convex for u > 0,
/// bracketed by [z1, |(r0 z0, z1)|] outside and [z1, 1] inside. Safeguarded Newton
/// (Numerical Recipes' rtsafe) started at u = 1, the root for points on the curve, so rim
/// points converge in a few steps while the bisection fallback bounds the worst case.
fn secular_root(r0: f64, z0: f64, z1: f64, g: f64) -> f64 {
    let n0 = r0 * z0;
    let rm1 = r0 - 1.0;
    let (mut lo, mut hi) = if g < 0.0 {
        (z1, 1.0)
    } else {
        (z1.max(1.0), (n0 * n0 + z1 * z1).sqrt())
    };
    if lo >= hi {
        return 0.5 * (lo + hi);
    }
    let eval = |u: f64| {
        let a = n0 / (u + rm1);
        let b = z1 / u;
        let f = a * a + b * b - 1.0;
        let df = -2.0 * (a * a / (u + rm1) + b * b / u);
        (f, df)
    };
    let mut u = 1.0f64.clamp(lo, hi);
    let mut dx_old = hi - lo;
    let (mut f, mut df) = eval(u);
    for _ in 0..300 {
        if f == 0.0 {
            return u;
        }
        if f > 0.0 {
            lo = u;
        } else {
            hi = u;
        }
        let newton_ok = df < 0.0 && {
            let next = u - f / df;
            next > lo && next < hi && (2.0 * f).abs() <= (dx_old * df).abs()
        };
        let next = if newton_ok {
            u - f / df
        } else {
            0.5 * (lo + hi)
        };
        dx_old = (next - u).abs();
        if dx_old <= 2.0 * f64::EPSILON * next.abs() || next <= lo || next >= hi {
            return next.clamp(lo, hi);
        }
        u = next;
        (f, df) = eval(u);
    }
    u
}

/// RMS orthogonal distance of `points` to `e`, px. Returns 0 for an empty slice.
pub fn rms_distance(e: &Ellipse, points: &[(f64, f64)]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let ss: f64 = points
        .iter()
        .map(|&(x, y)| e.signed_distance(x, y).powi(2))
        .sum();
    (ss / points.len() as f64).sqrt()
}

/// Fails with [`FitError::NonFinite`] if any coordinate is NaN or infinite.
pub(crate) fn check_finite(points: &[(f64, f64)]) -> Result<(), FitError> {
    if points.iter().all(|p| p.0.is_finite() && p.1.is_finite()) {
        Ok(())
    } else {
        Err(FitError::NonFinite)
    }
}

#[cfg(test)]
pub(crate) mod test_util {
    //! Shared helpers for the inline tests of the fitters.
    use super::Ellipse;
    use std::f64::consts::PI;

    /// `n` points spread evenly over the parameter range [t0, t0 + span).
    pub fn arc_points(e: &Ellipse, n: usize, t0: f64, span: f64) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| e.point_at(t0 + span * i as f64 / n as f64))
            .collect()
    }

    /// Angle difference modulo π, in [0, π/2].
    pub fn angle_diff(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(PI);
        d.min(PI - d)
    }

    /// Asserts two ellipses agree: axes relative `tol`, centre absolute `tol · max(1, r1)`,
    /// angle absolute `tol` modulo π (skipped for near-circles).
    pub fn assert_close(got: &Ellipse, want: &Ellipse, tol: f64) {
        let ctol = tol * want.r1_px.max(1.0);
        assert!(
            (got.center_x_px - want.center_x_px).abs() <= ctol
                && (got.center_y_px - want.center_y_px).abs() <= ctol,
            "centre: got {got:?}, want {want:?}"
        );
        assert!(
            ((got.r1_px - want.r1_px) / want.r1_px).abs() <= tol
                && ((got.r2_px - want.r2_px) / want.r2_px).abs() <= tol,
            "axes: got {got:?}, want {want:?}"
        );
        if want.r2_px / want.r1_px < 0.999 {
            assert!(
                angle_diff(got.angle_rad, want.angle_rad) <= tol * 10.0,
                "angle: got {got:?}, want {want:?}"
            );
        }
    }

    /// Tiny deterministic Gaussian noise source for tests (Box–Muller on splitmix64).
    pub struct Noise(pub u64);
    impl Noise {
        pub fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        pub fn gauss(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn new_normalises_axes_and_angle() {
        let e = Ellipse::new(1.0, 2.0, 10.0, 20.0, 0.1);
        assert_eq!((e.r1_px, e.r2_px), (20.0, 10.0));
        assert!((e.angle_rad - (0.1 + PI / 2.0)).abs() < 1e-15);
        let e = Ellipse::new(0.0, 0.0, 5.0, 3.0, -0.25);
        assert!((e.angle_rad - (PI - 0.25)).abs() < 1e-15);
        let e = Ellipse::new(0.0, 0.0, 5.0, 3.0, 7.0 * PI + 0.5);
        assert!((e.angle_rad - 0.5).abs() < 1e-12);
        let e = Ellipse::new(0.0, 0.0, 5.0, 3.0, -1e-300);
        assert!(e.angle_rad >= 0.0 && e.angle_rad < PI);
        assert_eq!(Ellipse::new(0.0, 0.0, 4.0, 4.0, 1.0).angle_rad, 0.0);
        assert!((Ellipse::new(0.0, 0.0, 5.0, 3.0, PI * 0.75).angle_deg() - 135.0).abs() < 1e-12);
    }

    #[test]
    fn rotated_rects_normalise_to_semi_axes_and_a_major_axis_angle() {
        // (width, height, angle) → (r1, r2, angle_deg): both orders of the sides, angles near
        // 0, 90 and 180 and outside [0, 180).
        let cases = [
            ((40.0, 20.0, 0.0), (20.0, 10.0, 0.0)),
            ((20.0, 40.0, 0.0), (20.0, 10.0, 90.0)),
            ((40.0, 20.0, 0.5), (20.0, 10.0, 0.5)),
            ((20.0, 40.0, 0.5), (20.0, 10.0, 90.5)),
            ((40.0, 20.0, 89.5), (20.0, 10.0, 89.5)),
            ((20.0, 40.0, 89.5), (20.0, 10.0, 179.5)),
            ((40.0, 20.0, 90.0), (20.0, 10.0, 90.0)),
            ((20.0, 40.0, 90.0), (20.0, 10.0, 0.0)),
            ((40.0, 20.0, 90.5), (20.0, 10.0, 90.5)),
            ((20.0, 40.0, 90.5), (20.0, 10.0, 0.5)),
            ((40.0, 20.0, 179.5), (20.0, 10.0, 179.5)),
            ((20.0, 40.0, 179.5), (20.0, 10.0, 89.5)),
            ((40.0, 20.0, 180.0), (20.0, 10.0, 0.0)),
            ((20.0, 40.0, 180.0), (20.0, 10.0, 90.0)),
            ((40.0, 20.0, -0.5), (20.0, 10.0, 179.5)),
            ((20.0, 40.0, 270.25), (20.0, 10.0, 0.25)),
            ((40.0, 20.0, 359.9), (20.0, 10.0, 179.9)),
        ];
        for ((w, h, a), (r1, r2, want_deg)) in cases {
            let e = Ellipse::from_rotated_rect(3.0, 4.0, w, h, a);
            assert_eq!((e.center_x_px, e.center_y_px), (3.0, 4.0));
            assert_eq!((e.r1_px, e.r2_px), (r1, r2), "{w}×{h} at {a}°");
            let d = (e.angle_deg() - want_deg).abs();
            assert!(
                d.min(180.0 - d) < 1e-9,
                "{w}×{h} at {a}°: {}°",
                e.angle_deg()
            );
            assert!((0.0..180.0).contains(&e.angle_deg()));
            // The same curve: the end of the rect's width side lies on the ellipse.
            let t = a.to_radians();
            let end = (3.0 + 0.5 * w * t.cos(), 4.0 + 0.5 * w * t.sin());
            assert!(
                e.signed_distance(end.0, end.1).abs() < 1e-9,
                "{w}×{h} at {a}°"
            );
        }
        // A circle has no direction.
        let c = Ellipse::from_rotated_rect(0.0, 0.0, 10.0, 10.0, 37.0);
        assert_eq!((c.r1_px, c.r2_px, c.angle_rad), (5.0, 5.0, 0.0));
    }

    #[test]
    fn angle_convention_rotates_towards_plus_y() {
        let (cx, cy) = (400.0, 300.0);
        let e = Ellipse::new(cx, cy, 60.0, 35.0, 30f64.to_radians());
        let c30 = 30f64.to_radians().cos();
        let p = (cx + 60.0 * c30, cy + 60.0 * 0.5);
        assert!(e.signed_distance(p.0, p.1).abs() < 1e-12);
        let q = e.point_at(0.0);
        assert!((q.0 - p.0).abs() < 1e-12 && (q.1 - p.1).abs() < 1e-12);
        // The mirrored point (rotated towards −y, upwards on screen) is well off the curve.
        assert!(e.signed_distance(p.0, cy - 30.0).abs() > 10.0);
    }

    #[test]
    fn area_perimeter() {
        let c = Ellipse::new(0.0, 0.0, 10.0, 10.0, 0.0);
        assert!((c.perimeter_px() - 20.0 * PI).abs() < 1e-12);
        assert!((c.area_px2() - 100.0 * PI).abs() < 1e-12);
        // Reference perimeter of a 2:1 ellipse (complete elliptic integral), 9.688448220547675.
        let e = Ellipse::new(0.0, 0.0, 2.0, 1.0, 0.3);
        assert!((e.perimeter_px() - 9.688448220547675).abs() < 1e-8);
    }

    #[test]
    fn normal_is_unit_and_orthogonal_to_tangent() {
        let e = Ellipse::new(10.0, -5.0, 30.0, 12.0, 1.1);
        for i in 0..16 {
            let t = i as f64 * 0.4;
            let n = e.outward_normal_at(t);
            let (p, q) = (e.point_at(t - 1e-6), e.point_at(t + 1e-6));
            let tan = (q.0 - p.0, q.1 - p.1);
            assert!((n.0.hypot(n.1) - 1.0).abs() < 1e-14);
            assert!((n.0 * tan.0 + n.1 * tan.1).abs() < 1e-9);
            let out = e.point_at(t);
            assert!(e.signed_distance(out.0 + n.0, out.1 + n.1) > 0.99);
        }
    }

    #[test]
    fn scaled_and_translated() {
        let e = Ellipse::new(100.0, 50.0, 30.0, 20.0, 0.4);
        let s = e.scaled(0.5);
        assert_eq!(
            (s.center_x_px, s.center_y_px, s.r1_px, s.r2_px),
            (50.0, 25.0, 15.0, 10.0)
        );
        assert_eq!(s.angle_rad, e.angle_rad);
        let t = e.translated(1.5, -2.0);
        assert_eq!((t.center_x_px, t.center_y_px), (101.5, 48.0));
    }

    #[test]
    fn conic_roundtrip_and_rejections() {
        let e = Ellipse::new(812.5, 433.25, 120.0, 47.0, 2.2);
        let k = e.to_conic();
        let p = e.point_at(0.7);
        let val =
            k[0] * p.0 * p.0 + k[1] * p.0 * p.1 + k[2] * p.1 * p.1 + k[3] * p.0 + k[4] * p.1 + k[5];
        assert!(val.abs() < 1e-9);
        let back = Ellipse::from_conic(&k.map(|v| -3.5 * v)).unwrap();
        assert_close(&back, &e, 1e-12);
        // Hyperbola x² − y² = 1, parabola y = x², imaginary x² + y² + 1 = 0, line pair x² = 1.
        for bad in [
            [1.0, 0.0, -1.0, 0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0, 0.0, -1.0, 0.0],
            [1.0, 0.0, 1.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0, 0.0, -1.0],
            [0.0; 6],
        ] {
            assert_eq!(Ellipse::from_conic(&bad), Err(FitError::NotAnEllipse));
        }
        assert_eq!(
            Ellipse::from_conic(&[f64::NAN, 0.0, 1.0, 0.0, 0.0, -1.0]),
            Err(FitError::NonFinite)
        );
    }

    /// Brute-force distance: dense sampling of the parameter, then golden-free local polishing
    /// by ternary search around the best sample.
    fn brute_distance(e: &Ellipse, x: f64, y: f64) -> f64 {
        let d2 = |t: f64| {
            let p = e.point_at(t);
            (p.0 - x).powi(2) + (p.1 - y).powi(2)
        };
        let n = 20000;
        let step = 2.0 * PI / n as f64;
        let best = (0..n)
            .map(|i| i as f64 * step)
            .min_by(|a, b| d2(*a).total_cmp(&d2(*b)))
            .unwrap();
        let (mut lo, mut hi) = (best - step, best + step);
        for _ in 0..200 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if d2(m1) < d2(m2) {
                hi = m2
            } else {
                lo = m1
            }
        }
        let d = d2(0.5 * (lo + hi)).sqrt();
        let k = e.to_conic();
        let val = k[0] * x * x + k[1] * x * y + k[2] * y * y + k[3] * x + k[4] * y + k[5];
        if val < 0.0 {
            -d
        } else {
            d
        }
    }

    #[test]
    fn signed_distance_special_points() {
        let e = Ellipse::new(200.0, 150.0, 50.0, 20.0, 0.6);
        let local = |u: f64, v: f64| e.local_to_world((u, v));
        let cases = [
            (0.0, 0.0),
            (1e-9, 0.0),
            (0.0, 1e-9),
            (1e-7, 1e-7),
            (10.0, 0.0),
            (41.0, 0.0),
            (42.0, 0.0),
            (49.0, 0.0),
            (80.0, 0.0),
            (0.0, 5.0),
            (0.0, 35.0),
            (-30.0, -0.001),
            (41.9, 0.01),
            (5000.0, -3000.0),
            (1e5, 1e5),
            (50.0, 20.0),
        ];
        for (u, v) in cases {
            let (x, y) = local(u, v);
            let d = e.signed_distance(x, y);
            let b = brute_distance(&e, x, y);
            assert!(
                (d - b).abs() < 1e-6 * b.abs().max(1.0),
                "({u},{v}): {d} vs {b}"
            );
            let c = e.closest_point(x, y);
            assert!(e.signed_distance(c.0, c.1).abs() < 1e-9);
            assert!(((c.0 - x).hypot(c.1 - y) - d.abs()).abs() < 1e-9 * d.abs().max(1.0));
        }
        // Circle: distance is |r − ρ|, centre is −r.
        let c = Ellipse::new(5.0, 5.0, 10.0, 10.0, 0.0);
        assert!((c.signed_distance(5.0, 5.0) + 10.0).abs() < 1e-12);
        assert!((c.signed_distance(5.0 + 6.0, 5.0 + 8.0)).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn signed_distance_matches_brute_force(
            a in 5.0f64..300.0, ratio in 0.2f64..1.0, ang in 0.0f64..PI,
            u in -2.0f64..2.0, v in -2.0f64..2.0,
        ) {
            let e = Ellipse::new(700.0, 400.0, a, a * ratio, ang);
            let (x, y) = e.local_to_world((u * e.r1_px, v * e.r1_px));
            let d = e.signed_distance(x, y);
            let b = brute_distance(&e, x, y);
            prop_assert!((d - b).abs() < 1e-6 * b.abs().max(1.0), "{d} vs {b}");
        }

        #[test]
        fn new_invariants(a in 0.1f64..1e3, b in 0.1f64..1e3, ang in -20.0f64..20.0) {
            let e = Ellipse::new(0.0, 0.0, a, b, ang);
            prop_assert!(e.r1_px >= e.r2_px);
            prop_assert!(e.angle_rad >= 0.0 && e.angle_rad < PI);
            prop_assert!(e.angle_deg() >= 0.0 && e.angle_deg() < 180.0);
        }
    }
}
