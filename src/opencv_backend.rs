//! The OpenCV backend (cargo feature `opencv`): the textbook OpenCV recipe, for comparison with
//! the pure-Rust pipeline of [`crate::segment`] and for labs that want OpenCV's numbers.
//!
//! * Decoding: `imgcodecs::imdecode` from the file's bytes with `IMREAD_GRAYSCALE |
//!   IMREAD_ANYDEPTH | IMREAD_IGNORE_ORIENTATION`, so 8-bit files stay 8-bit, 16-bit PNG and
//!   TIFF stay 16-bit, float TIFF stays float, and the pixel grid is the file's own (EXIF
//!   rotation would move the coordinates away from the Rust backend's). Colour files are
//!   converted with OpenCV's BT.601 weights (the Rust backend uses Rec. 709; JPEGs give their own
//!   luma channel in both). The size limit, empty, unsupported and truncated files are refused
//!   from the header before OpenCV sees the pixels, with the Rust backend's messages.
//! * Finding the hole (on the 8-bit frame, inside the ROI): `GaussianBlur`, `threshold` with
//!   Otsu's level (inverted for dark holes; `--polarity auto` tries both), `morphologyEx` open
//!   with an elliptical kernel to cut hairs and cracks, `findContours` (external contours, every
//!   pixel), then the best contour: elliptical (its area and its convex hull's agree with the
//!   fitted ellipse's), not touching the ROI border if any such contour exists, then the largest
//!   (weighted by the needle-size prior when the scale is known).
//! * Fitting: one of OpenCV's ellipse fits ([`MEASURE_FIT`]) on the contour's pixel centres.
//!
//! The result is the same [`HoleFit`] as the Rust backend's, so the same columns are filled:
//! `fit_rms_px` is the RMS orthogonal distance ([`Ellipse::signed_distance`]) of the contour
//! pixels, `rim_coverage` the fraction of the fitted perimeter (in 2 px arcs) that has a contour
//! pixel within [`RIM_TOLERANCE_PX`], and the flags are those of [`crate::segment`] where they
//! can be computed the same way. The contour pixels are the `rim` (accepted: within the
//! tolerance). No sub-pixel edge location and no outlier rejection: this is the pipeline the
//! Rust backend is measured against, kept honest.

use crate::backend::{Backend, BackendError};
use crate::ellipse::{check_finite, rms_distance, Ellipse, FitError};
use crate::image_io::{self, Grey, GreyImage, ImageIoError};
use crate::rect::Rect;
use crate::segment::rim::{arc_length_parameters, RimPoint};
use crate::segment::{
    flags_of, ClassifiedRimPoint, Detection, FlagEvidence, HoleFit, NoHoleReason, Polarity,
    SegmentOptions,
};
use opencv::core::{self, Mat, Point, Point2f, RotatedRect, Size, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use std::f64::consts::{PI, TAU};

/// [`Backend`] through OpenCV's imgcodecs and imgproc.
#[derive(Debug, Clone, Copy, Default)]
pub struct OpencvBackend;

/// One of OpenCV's three ellipse fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpencvFit {
    /// `fitEllipse`: Fitzgibbon's algebraic least squares as OpenCV has always implemented it.
    FitEllipse,
    /// `fitEllipseAMS`: Taubin's Approximate Mean Square fit.
    Ams,
    /// `fitEllipseDirect`: the Halir–Flusser direct least squares, as [`crate::ellipse::fit_direct`].
    Direct,
}

/// The fit `measure --backend opencv` uses: `fitEllipse`, what an OpenCV user reaches for (on
/// closed pixel contours the three fits agree to a few hundredths of a pixel).
pub const MEASURE_FIT: OpencvFit = OpencvFit::FitEllipse;

/// A contour pixel this close (px) to the fitted ellipse supports it (`rim_coverage`, and
/// `accepted` in the `rim`): the half-diagonal of a pixel plus the scatter of a binary edge.
pub const RIM_TOLERANCE_PX: f64 = 1.5;

/// The OpenCV library this build runs with, e.g. `4.6.0`.
pub fn opencv_version() -> String {
    core::get_version_string().unwrap_or_else(|e| format!("unknown ({e})"))
}

/// Fit an ellipse to points with one of OpenCV's fits. The points go to OpenCV as `float32`
/// (its only floating-point input type), which rounds coordinates near 1000 px to about 6e-5 px,
/// and the `RotatedRect` comes back in `float32` too; [`Ellipse::from_rotated_rect`] turns it
/// into orifice's conventions.
pub fn fit_points(points: &[(f64, f64)], fit: OpencvFit) -> Result<Ellipse, FitError> {
    check_finite(points)?;
    if points.len() < 5 {
        return Err(FitError::TooFewPoints { n: points.len() });
    }
    let v: Vector<Point2f> = points
        .iter()
        .map(|&(x, y)| Point2f::new(x as f32, y as f32))
        .collect();
    let rect = fit_rotated_rect(&v, fit).map_err(|_| FitError::Degenerate)?;
    to_ellipse(&rect).ok_or(FitError::Degenerate)
}

fn fit_rotated_rect(
    points: &impl core::ToInputArray,
    fit: OpencvFit,
) -> opencv::Result<RotatedRect> {
    match fit {
        OpencvFit::FitEllipse => imgproc::fit_ellipse(points),
        OpencvFit::Ams => imgproc::fit_ellipse_ams(points),
        OpencvFit::Direct => imgproc::fit_ellipse_direct(points),
    }
}

/// The ellipse of a fit's rectangle, or `None` for the zero, infinite or NaN boxes OpenCV
/// returns for points that determine no ellipse.
fn to_ellipse(r: &RotatedRect) -> Option<Ellipse> {
    let vals = [r.center.x, r.center.y, r.size.width, r.size.height, r.angle];
    if !vals.iter().all(|v| v.is_finite()) || r.size.width <= 0.0 || r.size.height <= 0.0 {
        return None;
    }
    Some(Ellipse::from_rotated_rect(
        r.center.x as f64,
        r.center.y as f64,
        r.size.width as f64,
        r.size.height as f64,
        r.angle as f64,
    ))
}

impl Backend for OpencvBackend {
    fn name(&self) -> &'static str {
        "opencv"
    }

    fn decode(&self, bytes: &[u8], max_pixels: u64) -> Result<Grey, ImageIoError> {
        // The Rust backend's checks and messages, before OpenCV sees the bytes.
        let format = image_io::check_header(bytes, max_pixels)?;
        let decode_error = |reason: String| image_io::decode_error(format, reason);
        one_opencv_thread();
        let buf = Mat::from_slice(bytes).map_err(|e| decode_error(e.to_string()))?;
        let flags = imgcodecs::IMREAD_GRAYSCALE
            | imgcodecs::IMREAD_ANYDEPTH
            | imgcodecs::IMREAD_IGNORE_ORIENTATION;
        let mat = imgcodecs::imdecode(&buf, flags).map_err(|e| decode_error(e.to_string()))?;
        if mat.empty() {
            return Err(decode_error("imdecode could not decode the data".into()));
        }
        mat_to_grey(&mat).map_err(|e| decode_error(e.to_string()))
    }

    fn find_hole(&self, grey: &Grey, opts: &SegmentOptions) -> Result<Detection, BackendError> {
        let (w, h) = grey.dimensions();
        let roi = crate::segment::searched_area(opts.roi, w, h)?;
        one_opencv_thread();
        find_hole(grey, roi, opts).map_err(|e| BackendError::Opencv(e.to_string()))
    }
}

/// orifice measures files in parallel itself; OpenCV's own threads on top would only compete
/// for the same cores (and make `--jobs` and the per-frame times mean less).
fn one_opencv_thread() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = core::set_num_threads(1);
    });
}

/// Why a decoded `Mat` is not a [`Grey`] frame (the decode error's reason).
#[derive(Debug, thiserror::Error)]
enum MatError {
    /// More than one channel, although grey was asked for.
    #[error("imdecode returned {0} channels, not 1")]
    Channels(i32),
    /// The pixels cannot be read at the `Mat`'s depth.
    #[error("{0}")]
    Data(#[source] opencv::Error),
    /// Fewer pixels than the size says.
    #[error("pixel buffer too short")]
    Short,
    /// A depth other than 8- and 16-bit unsigned and 32-bit float.
    #[error("pixels of OpenCV depth {0} are not supported")]
    Depth(i32),
}

/// A decoded single-channel `Mat` as a [`Grey`] frame at its own depth.
fn mat_to_grey(mat: &Mat) -> Result<Grey, MatError> {
    if mat.channels() != 1 {
        return Err(MatError::Channels(mat.channels()));
    }
    let (w, h) = (mat.cols() as u32, mat.rows() as u32);
    fn image<T: core::DataType + image::Primitive>(
        mat: &Mat,
        w: u32,
        h: u32,
    ) -> Result<GreyImage<T>, MatError> {
        let data = mat.data_typed::<T>().map_err(MatError::Data)?.to_vec();
        GreyImage::<T>::from_raw(w, h, data).ok_or(MatError::Short)
    }
    match mat.depth() {
        core::CV_8U => image::<u8>(mat, w, h).map(Grey::U8),
        core::CV_16U => image::<u16>(mat, w, h).map(Grey::U16),
        core::CV_32F => image::<f32>(mat, w, h).map(Grey::F32),
        d => Err(MatError::Depth(d)),
    }
}

/// A contour that passed the ellipticity check.
struct Candidate {
    polarity: Polarity,
    /// Contour pixel centres, full-frame px.
    points: Vec<(f64, f64)>,
    /// The OpenCV fit to them, full-frame px.
    ellipse: Ellipse,
    /// Whether the contour runs along the ROI's edge (the region is cut off there).
    touches_border: bool,
    /// Area (px²) times the size prior: larger is better.
    weight: f64,
    /// Mean grey inside over the tissue's around it (see [`contrast`]).
    contrast: f64,
}

/// The contour's area and its convex hull's must both be within this fraction of the fitted
/// ellipse's: a hole is elliptical and convex, tissue folds, shadows and hair tangles are not.
const SHAPE_TOLERANCE: f64 = 0.15;

/// Without a scale, regions of smaller equivalent radius than this fraction of the ROI's shorter
/// side are pores and follicles, not holes (the Rust backend's limit).
const MIN_RADIUS_FRACTION: f64 = 0.04;

/// With a scale, the equivalent radius must be within the Rust backend's `implausible_size`
/// range of the expected one.
const SIZE_RANGE: (f64, f64) = crate::segment::PLAUSIBLE_SIZE_RATIO;

/// Width (natural log) of the size prior `exp(−ln²(r/r0) / 2w²)`.
const SIZE_PRIOR_LOG_WIDTH: f64 = 0.5;

/// A region with more than this fraction of its contour on the ROI's edge is background (the
/// tissue, a vignetted corner, a blank frame's whole area), not a hole cut off by the edge.
const MAX_BORDER_FRACTION: f64 = 0.25;

/// A dark hole must be at most this fraction as bright as the tissue around it (a bright hole
/// at least its inverse): Otsu always finds a level, even in a frame without a hole.
const MIN_CONTRAST: f64 = 0.9;

/// A rival at least this fraction of the winner's weight, and distinct from it, sets
/// `multiple_candidates` (the Rust backend's ratio).
const RIVAL_FRACTION: f64 = 0.6;

fn find_hole(grey: &Grey, roi: Rect, opts: &SegmentOptions) -> opencv::Result<Detection> {
    let fw = grey.dimensions().0;
    let frame = grey.to_u8();
    let mut data = Vec::with_capacity(roi.w as usize * roi.h as usize);
    for y in roi.y..roi.y + roi.h {
        let row = y as usize * fw as usize + roi.x as usize;
        data.extend_from_slice(&frame.as_raw()[row..row + roi.w as usize]);
    }
    let src = Mat::new_rows_cols_with_data(roi.h as i32, roi.w as i32, &data)?;
    let short = roi.w.min(roi.h) as f64;
    // Smooth JPEG noise and skin texture (σ a 480th of the shorter side, 2 px on a 960-row
    // frame), and open away what is thinner than a 60th (hairs, cracks) so that it neither
    // joins the hole to its surroundings nor splits it.
    let sigma = (short / 480.0).max(1.0);
    let mut blurred = Mat::default();
    imgproc::gaussian_blur(
        &src,
        &mut blurred,
        Size::new(0, 0),
        sigma,
        sigma,
        core::BORDER_REPLICATE,
    )?;
    let k = ((short / 60.0).round() as i32).max(1) | 1;
    let kernel = imgproc::get_structuring_element_def(imgproc::MORPH_ELLIPSE, Size::new(k, k))?;
    let polarities: &[Polarity] = match opts.polarity {
        Polarity::Auto => &[Polarity::Dark, Polarity::Bright],
        Polarity::Dark => &[Polarity::Dark],
        Polarity::Bright => &[Polarity::Bright],
    };
    let mut cands = Vec::new();
    for &p in polarities {
        cands.extend(candidates(&blurred, &kernel, p, &data, roi, opts)?);
    }
    // Not touching the border first, then the heaviest.
    cands.sort_by(|a, b| {
        a.touches_border
            .cmp(&b.touches_border)
            .then(b.weight.total_cmp(&a.weight))
    });
    let Some(best) = cands.first() else {
        return Ok(Detection::NoHole(NoHoleReason::NoContour {
            polarity: opts.polarity,
        }));
    };
    Ok(measure(best, &cands, roi, opts))
}

/// The elliptical contours of one polarity, in full-frame coordinates: each outer contour of
/// the Otsu mask ([`otsu_contours`]) that is large enough, elliptical and convex
/// ([`elliptical_fit`]), of a plausible size ([`size_prior`]), not mostly on the ROI's edge and
/// distinct from the tissue around it ([`is_distinct`]).
fn candidates(
    blurred: &Mat,
    kernel: &Mat,
    polarity: Polarity,
    roi_pixels: &[u8],
    roi: Rect,
    opts: &SegmentOptions,
) -> opencv::Result<Vec<Candidate>> {
    let contours = otsu_contours(blurred, kernel, polarity)?;
    let min_radius = match opts.expected_radius_px {
        Some(r0) => SIZE_RANGE.0 * r0,
        None => MIN_RADIUS_FRACTION * roi.w.min(roi.h) as f64,
    };
    let mut out = Vec::new();
    for contour in contours.iter() {
        let Some((local, area)) = elliptical_fit(&contour, min_radius)? else {
            continue;
        };
        let Some(prior) = size_prior(&local, opts) else {
            continue;
        };
        let on_border = points_on_border(&contour, roi);
        if on_border as f64 > MAX_BORDER_FRACTION * contour.len() as f64 {
            continue;
        }
        let (dx, dy) = (roi.x as f64, roi.y as f64);
        let ellipse = local.translated(dx, dy);
        let Some(contrast) = contrast(&ellipse, roi_pixels, roi) else {
            continue;
        };
        if !is_distinct(polarity, contrast) {
            continue;
        }
        out.push(Candidate {
            polarity,
            points: contour
                .iter()
                .map(|p| (p.x as f64 + dx, p.y as f64 + dy))
                .collect(),
            ellipse,
            touches_border: on_border > 0,
            weight: area * prior,
            contrast,
        });
    }
    Ok(out)
}

/// The outer contours of the regions of one polarity: Otsu's threshold of the blurred ROI
/// (inverted for a dark hole), opened with `kernel` so that hairs and cracks neither join the
/// hole to its surroundings nor split it.
fn otsu_contours(
    blurred: &Mat,
    kernel: &Mat,
    polarity: Polarity,
) -> opencv::Result<Vector<Vector<Point>>> {
    let typ = match polarity {
        Polarity::Bright => imgproc::THRESH_BINARY,
        _ => imgproc::THRESH_BINARY_INV,
    };
    let mut mask = Mat::default();
    imgproc::threshold(blurred, &mut mask, 0.0, 255.0, typ | imgproc::THRESH_OTSU)?;
    let mut opened = Mat::default();
    imgproc::morphology_ex_def(&mask, &mut opened, imgproc::MORPH_OPEN, kernel)?;
    let mut contours = Vector::<Vector<Point>>::new();
    imgproc::find_contours_def(
        &opened,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
    )?;
    Ok(contours)
}

/// The OpenCV fit to a contour (ROI px) and the contour's area (px²), if the region is a hole's
/// shape: at least five points, an area of a disc of `min_radius` or more, and an area and a
/// convex hull's area both within [`SHAPE_TOLERANCE`] of the fitted ellipse's.
fn elliptical_fit(
    contour: &Vector<Point>,
    min_radius: f64,
) -> opencv::Result<Option<(Ellipse, f64)>> {
    if contour.len() < 5 {
        return Ok(None);
    }
    let area = imgproc::contour_area_def(contour)?;
    if area < PI * min_radius * min_radius {
        return Ok(None);
    }
    let Some(local) = to_ellipse(&fit_rotated_rect(contour, MEASURE_FIT)?) else {
        return Ok(None);
    };
    let mut hull = Vector::<Point>::new();
    imgproc::convex_hull_def(contour, &mut hull)?;
    let hull_area = imgproc::contour_area_def(&hull)?;
    let fitted = local.area_px2();
    let close = |a: f64| (a / fitted - 1.0).abs() <= SHAPE_TOLERANCE;
    Ok((close(area) && close(hull_area)).then_some((local, area)))
}

/// The size prior `exp(−ln²(r/r0) / 2w²)` of a fit's equivalent radius r against the expected
/// one r0 (1 without a scale), or `None` when r is outside [`SIZE_RANGE`] of r0.
fn size_prior(fit: &Ellipse, opts: &SegmentOptions) -> Option<f64> {
    let radius = (fit.r1_px * fit.r2_px).sqrt();
    match opts.expected_radius_px {
        Some(r0) => {
            let l = (radius / r0).ln();
            if !(SIZE_RANGE.0..=SIZE_RANGE.1).contains(&(radius / r0)) {
                return None;
            }
            Some((-l * l / (2.0 * SIZE_PRIOR_LOG_WIDTH * SIZE_PRIOR_LOG_WIDTH)).exp())
        }
        None => Some(1.0),
    }
}

/// How many of the contour's points lie on the ROI's edge (ROI px): a region cut off there.
fn points_on_border(contour: &Vector<Point>, roi: Rect) -> usize {
    let (w1, h1) = (roi.w as i32 - 1, roi.h as i32 - 1);
    contour
        .iter()
        .filter(|p| p.x <= 0 || p.y <= 0 || p.x >= w1 || p.y >= h1)
        .count()
}

/// Whether a region's [`contrast`] sets it apart from the tissue: a dark hole at most
/// [`MIN_CONTRAST`] as bright as its surroundings, a bright one at least the inverse (Otsu
/// finds a level even in a frame without a hole).
fn is_distinct(polarity: Polarity, contrast: f64) -> bool {
    match polarity {
        Polarity::Bright => contrast * MIN_CONTRAST >= 1.0,
        _ => contrast <= MIN_CONTRAST,
    }
}

/// The winner's row: residual, coverage, flags.
fn measure(best: &Candidate, cands: &[Candidate], roi: Rect, opts: &SegmentOptions) -> Detection {
    let e = best.ellipse;
    // Unlike the Rust backend's, this coverage says how well a non-robust fit follows its
    // contour, not how much rim is visible: a contour that passed the shape check is reported
    // however poorly, and `partial_rim` and `high_residual` say so.
    let rim_coverage = rim_coverage(&e, &best.points);
    let rival_candidate = cands.iter().filter(|c| !std::ptr::eq(*c, best)).any(|c| {
        let d =
            (c.ellipse.center_x_px - e.center_x_px).hypot(c.ellipse.center_y_px - e.center_y_px);
        c.touches_border == best.touches_border
            && c.weight > RIVAL_FRACTION * best.weight
            && d > e.r1_px.max(c.ellipse.r1_px)
    });
    let fit_rms_px = rms_distance(&e, &best.points);
    let flags = flags_of(
        &FlagEvidence {
            ellipse: e,
            polarity: best.polarity,
            hole_to_tissue: best.contrast,
            rival_candidate,
            rim_coverage,
            scatter_px: fit_rms_px,
            candidate_touches_border: best.touches_border,
            expected_radius_px: opts.expected_radius_px,
        },
        roi,
    );
    let rim = best
        .points
        .iter()
        .map(|&(x, y)| ClassifiedRimPoint {
            // A contour pixel has no edge strength of its own.
            point: RimPoint {
                x,
                y,
                strength: 0.0,
                inner: 0.0,
                outer: 0.0,
            },
            accepted: e.signed_distance(x, y).abs() <= RIM_TOLERANCE_PX,
        })
        .collect();
    Detection::Found(HoleFit {
        ellipse: e,
        fit_rms_px,
        rim_coverage,
        flags,
        polarity: best.polarity,
        rim,
        // The contour's own polygon: pixel centres, so about half a pixel inside the edge.
        area_rim_px2: polygon_area_px2(&best.points),
        irregularity_pct: 100.0 * fit_rms_px / (e.r1_px * e.r2_px).sqrt(),
        rim_evidence: 0.0,
        uncertainty: contour_uncertainty(&e, &best.points),
        rival: None,
        cracks: Vec::new(),
        second_reading: None,
    })
}

/// The standard deviation (px) of where a pixel-centre contour at Otsu's level lies from the
/// true boundary: up to half a pixel inside it, and Otsu's level is not the edge's midpoint.
const CONTOUR_EDGE_POSITION_SE_PX: f64 = 0.5;

/// Standard errors of the fitted ellipse from its contour, by the Rust backend's model (see
/// [`crate::segment::uncertainty`]): every contour pixel is a rim point, about 1 px apart, so
/// three of them stand for one of the rim stage's 3 px normals.
fn contour_uncertainty(e: &Ellipse, contour: &[(f64, f64)]) -> crate::segment::Uncertainty {
    use crate::segment::{rim, rim_model::Lobes, uncertainty};
    let points: Vec<(usize, f64, f64)> = contour
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| (i / 3, x, y))
        .collect();
    let normals = (contour.len() / 3).max(64);
    uncertainty::uncertainty(&uncertainty::RimEvidence {
        ellipse: e,
        lobes: &Lobes::default(),
        points: &points,
        normal_params: &rim::arc_length_parameters(e, normals),
        edge_position_se_px: CONTOUR_EDGE_POSITION_SE_PX,
    })
}

/// Area of a closed polygon (the shoelace formula), px².
fn polygon_area_px2(points: &[(f64, f64)]) -> f64 {
    let n = points.len();
    let twice: f64 = (0..n)
        .map(|i| {
            let (x0, y0) = points[i];
            let (x1, y1) = points[(i + 1) % n];
            x0 * y1 - x1 * y0
        })
        .sum();
    0.5 * twice.abs()
}

/// Fraction of the ellipse's perimeter, cut into arcs of about 2 px, whose arc holds the foot
/// point of at least one contour pixel within [`RIM_TOLERANCE_PX`] of the curve. Consecutive
/// 8-connected contour pixels are at most √2 px apart, so a complete contour covers every arc.
pub fn rim_coverage(e: &Ellipse, points: &[(f64, f64)]) -> f64 {
    let n = ((e.perimeter_px() / 2.0).round() as usize).clamp(16, 8192);
    // Arc centres, uniform in arc length, increasing in t from 0 to 2π.
    let centres = arc_length_parameters(e, n);
    let mut covered = vec![false; n];
    for &(x, y) in points {
        if e.signed_distance(x, y).abs() > RIM_TOLERANCE_PX {
            continue;
        }
        let (fx, fy) = e.closest_point(x, y);
        let (u, v) = e.world_to_local(fx, fy);
        let t = (v / e.r2_px).atan2(u / e.r1_px).rem_euclid(TAU);
        // The nearest arc centre, circularly.
        let i = centres.partition_point(|&c| c < t);
        let (prev, next) = ((i + n - 1) % n, i % n);
        let gap = |c: f64| {
            let d = (c - t).rem_euclid(TAU);
            d.min(TAU - d)
        };
        let k = if gap(centres[prev]) <= gap(centres[next]) {
            prev
        } else {
            next
        };
        covered[k] = true;
    }
    covered.iter().filter(|&&c| c).count() as f64 / n as f64
}

/// Mean grey inside the hole (normalised radius below 0.8) over the mean in a ring of tissue
/// around it (1.2 to 1.6), from the ROI's 8-bit pixels; `None` when either has no pixel or the
/// tissue is black.
fn contrast(e: &Ellipse, pixels: &[u8], roi: Rect) -> Option<f64> {
    let (hx, hy) = e.half_extents();
    let reach = 1.6;
    let clampx = |v: f64| v.clamp(roi.x as f64, (roi.x + roi.w - 1) as f64) as u32;
    let clampy = |v: f64| v.clamp(roi.y as f64, (roi.y + roi.h - 1) as f64) as u32;
    let (x0, x1) = (
        clampx(e.center_x_px - reach * hx),
        clampx(e.center_x_px + reach * hx),
    );
    let (y0, y1) = (
        clampy(e.center_y_px - reach * hy),
        clampy(e.center_y_px + reach * hy),
    );
    let (mut inner, mut outer) = ((0.0f64, 0usize), (0.0f64, 0usize));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (u, v) = e.world_to_local(x as f64, y as f64);
            let rho = (u / e.r1_px).hypot(v / e.r2_px);
            let g = pixels[((y - roi.y) * roi.w + (x - roi.x)) as usize] as f64;
            if rho < 0.8 {
                inner = (inner.0 + g, inner.1 + 1);
            } else if (1.2..=reach).contains(&rho) {
                outer = (outer.0 + g, outer.1 + 1);
            }
        }
    }
    if inner.1 == 0 || outer.1 == 0 || outer.0 == 0.0 {
        return None;
    }
    Some((inner.0 / inner.1 as f64) / (outer.0 / outer.1 as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::{Flag, SearchAreaError};

    fn disc_frame(e: &Ellipse, w: u32, h: u32, dark: bool) -> Grey {
        let (hole, tissue) = if dark { (50u8, 200u8) } else { (200, 50) };
        Grey::U8(image::GrayImage::from_fn(w, h, |x, y| {
            let inside = e.signed_distance(x as f64, y as f64) < 0.0;
            image::Luma([if inside { hole } else { tissue }])
        }))
    }

    #[test]
    fn a_clean_dark_hole_is_found_with_its_flags_and_columns() {
        let truth = Ellipse::new(330.0, 250.0, 120.0, 80.0, 0.6);
        let frame = disc_frame(&truth, 640, 480, true);
        let Ok(Detection::Found(fit)) = OpencvBackend.find_hole(&frame, &SegmentOptions::default())
        else {
            panic!("no hole found");
        };
        let e = fit.ellipse;
        assert_eq!(fit.polarity, Polarity::Dark);
        assert!((e.center_x_px - 330.0).abs() < 0.5 && (e.center_y_px - 250.0).abs() < 0.5);
        // Pixel centres of the region's boundary lie about half a pixel inside the edge.
        assert!(
            (e.r1_px - 120.0).abs() < 1.5 && (e.r2_px - 80.0).abs() < 1.5,
            "{e:?}"
        );
        assert!((e.angle_rad - 0.6).abs() < 0.02);
        assert!(fit.rim_coverage > 0.97, "{}", fit.rim_coverage);
        assert!(fit.fit_rms_px < 0.6, "{}", fit.fit_rms_px);
        assert!(fit.flags.is_empty(), "{:?}", fit.flags);
        assert!(fit.rim.iter().all(|p| p.accepted));
    }

    #[test]
    fn auto_polarity_finds_a_bright_hole_and_roi_and_border_are_respected() {
        let truth = Ellipse::new(300.0, 200.0, 90.0, 70.0, 2.0);
        let frame = disc_frame(&truth, 640, 480, false);
        match OpencvBackend.find_hole(&frame, &SegmentOptions::default()) {
            Ok(Detection::Found(fit)) => {
                assert_eq!(fit.polarity, Polarity::Bright);
                assert!((fit.ellipse.center_x_px - 300.0).abs() < 0.5);
            }
            other => panic!("{other:?}"),
        }
        let dark_only = SegmentOptions {
            polarity: Polarity::Dark,
            ..Default::default()
        };
        assert!(matches!(
            OpencvBackend.find_hole(&frame, &dark_only),
            Ok(Detection::NoHole(_))
        ));
        // An ROI that cuts the hole: found, flagged, in full-frame coordinates.
        let cut = SegmentOptions {
            roi: Some(Rect::new(250, 0, 390, 480)),
            ..Default::default()
        };
        match OpencvBackend.find_hole(&frame, &cut) {
            Ok(Detection::Found(fit)) => {
                assert!(fit.flags.contains(&Flag::TouchesBorder), "{:?}", fit.flags)
            }
            Ok(Detection::NoHole(_)) => {}
            other => panic!("{other:?}"),
        }
        let tiny = SegmentOptions {
            roi: Some(Rect::new(630, 0, 100, 100)),
            ..Default::default()
        };
        assert!(matches!(
            OpencvBackend.find_hole(&frame, &tiny),
            Err(BackendError::SearchArea(
                SearchAreaError::RoiTooSmall { .. }
            ))
        ));
    }

    #[test]
    fn a_blank_frame_has_no_hole() {
        let frame = Grey::U8(image::GrayImage::from_pixel(320, 240, image::Luma([128])));
        assert!(matches!(
            OpencvBackend.find_hole(&frame, &SegmentOptions::default()),
            Ok(Detection::NoHole(_))
        ));
    }

    #[test]
    fn coverage_counts_the_supported_part_of_the_perimeter() {
        let e = Ellipse::new(100.0, 100.0, 60.0, 30.0, 0.3);
        let full: Vec<(f64, f64)> = (0..2000)
            .map(|i| e.point_at(TAU * i as f64 / 2000.0))
            .collect();
        assert!((rim_coverage(&e, &full) - 1.0).abs() < 1e-12);
        // Points on one side of the minor axis: about half the perimeter.
        let half: Vec<(f64, f64)> = full
            .iter()
            .copied()
            .filter(|&(x, y)| e.world_to_local(x, y).0 > 0.0)
            .collect();
        assert!((rim_coverage(&e, &half) - 0.5).abs() < 0.02);
        // Points of an ellipse 3 px larger support nothing.
        let wider = Ellipse::new(100.0, 100.0, 63.0, 33.0, 0.3);
        let off: Vec<(f64, f64)> = (0..2000)
            .map(|i| wider.point_at(TAU * i as f64 / 2000.0))
            .collect();
        assert_eq!(rim_coverage(&e, &off), 0.0);
    }

    #[test]
    fn decode_keeps_the_bit_depth_and_refuses_what_the_rust_backend_refuses() {
        let img = image::GrayImage::from_fn(40, 30, |x, y| image::Luma([(x * 6 + y) as u8]));
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png).unwrap();
        match OpencvBackend.decode(png.get_ref(), 1_000_000).unwrap() {
            Grey::U8(g) => assert_eq!(g, img),
            other => panic!("{other:?}"),
        }
        let img16 =
            GreyImage::<u16>::from_fn(40, 30, |x, y| image::Luma([(x * 1500 + y * 7) as u16]));
        let mut png16 = std::io::Cursor::new(Vec::new());
        img16.write_to(&mut png16, image::ImageFormat::Png).unwrap();
        match OpencvBackend.decode(png16.get_ref(), 1_000_000).unwrap() {
            Grey::U16(g) => assert_eq!(g, img16),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            OpencvBackend.decode(png.get_ref(), 100),
            Err(ImageIoError::TooLarge { .. })
        ));
        assert!(matches!(
            OpencvBackend.decode(&[], 100),
            Err(ImageIoError::Empty)
        ));
        assert!(matches!(
            OpencvBackend.decode(b"not an image at all", 100),
            Err(ImageIoError::Unsupported)
        ));
    }

    #[test]
    fn the_three_fits_recover_an_exact_ellipse_in_orifice_conventions() {
        // Tolerances that catch any convention slip (swapped axes, full lengths, a 90° turn)
        // but leave room for OpenCV 4.6's own imprecision (see tests/opencv.rs).
        let e = Ellipse::new(812.5, 433.25, 120.0, 47.0, 2.2);
        let pts: Vec<(f64, f64)> = (0..90).map(|i| e.point_at(i as f64 * 0.07)).collect();
        for fit in [OpencvFit::FitEllipse, OpencvFit::Ams, OpencvFit::Direct] {
            let got = fit_points(&pts, fit).unwrap();
            assert!(
                (got.center_x_px - 812.5).abs() < 0.05 && (got.center_y_px - 433.25).abs() < 0.05,
                "{fit:?}: {got:?}"
            );
            assert!(
                (got.r1_px - 120.0).abs() < 0.1 && (got.r2_px - 47.0).abs() < 0.1,
                "{fit:?}: {got:?}"
            );
            assert!((got.angle_rad - 2.2).abs() < 1e-3, "{fit:?}: {got:?}");
        }
        assert_eq!(
            fit_points(&pts[..4], OpencvFit::Direct),
            Err(FitError::TooFewPoints { n: 4 })
        );
        assert_eq!(
            fit_points(&[(f64::NAN, 0.0); 6], OpencvFit::Ams),
            Err(FitError::NonFinite)
        );
    }
}
