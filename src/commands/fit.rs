//! `orifice fit`: the ellipse through rim points a person traced by hand, as a CSV of points
//! or as an ImageJ/Fiji `.roi` file.

use crate::ellipse::{fit_direct, fit_geometric, rms_distance, Ellipse, FitError};
use crate::imagej_roi::RoiShape;
use serde::Serialize;
use std::path::Path;

/// Which fit to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitMethod {
    /// Orthogonal-distance least squares (Levenberg–Marquardt from the direct fit).
    Geometric,
    /// Halir–Flusser direct least squares (the algebraic fit of OpenCV's fitEllipseDirect).
    Direct,
    /// One of OpenCV's own fits (cargo feature `opencv`).
    #[cfg(feature = "opencv")]
    Opencv(crate::opencv_backend::OpencvFit),
}

/// The printed result of `orifice fit`.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    /// Centre x (px).
    pub center_x_px: f64,
    /// Centre y (px).
    pub center_y_px: f64,
    /// Semi-major axis (px).
    pub r1_px: f64,
    /// Semi-minor axis (px).
    pub r2_px: f64,
    /// Major-axis direction (degrees, [0, 180), from +x towards +y).
    pub angle_deg: f64,
    /// RMS orthogonal distance of the points (px).
    pub fit_rms_px: f64,
    /// Points used.
    pub n_points: usize,
}

/// A failure of `orifice fit`, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum FitCommandError {
    /// The points file is unreadable or malformed.
    #[error("{path}: {message}")]
    Input {
        /// The points file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The `.roi` file is unreadable, corrupt or of a type that outlines no hole.
    #[error(transparent)]
    Roi(#[from] crate::imagej_roi::RoiFileError),
    /// The points do not determine an ellipse.
    #[error("{path}: {source}")]
    Fit {
        /// The points file.
        path: String,
        /// Why.
        #[source]
        source: FitError,
    },
}

/// Read `x,y` columns (other columns ignored) from a CSV file.
pub fn read_points(path: &Path) -> Result<Vec<(f64, f64)>, FitCommandError> {
    let bad = |message: String| FitCommandError::Input {
        path: path.display().to_string(),
        message,
    };
    let (mut r, headers) = crate::export::open_csv(path).map_err(|e| bad(e.to_string()))?;
    let col =
        |n: &str| crate::export::csv_column(&headers, n, true).map_err(|e| bad(e.to_string()));
    let (Some(xc), Some(yc)) = (col("x")?, col("y")?) else {
        return Err(bad("needs columns named `x` and `y`".into()));
    };
    let mut pts = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let num = |c: usize, name: &str| -> Result<f64, FitCommandError> {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("line {line}: {name} is not a number: `{s}`")))
        };
        pts.push((num(xc, "x")?, num(yc, "y")?));
    }
    Ok(pts)
}

/// Fit the points.
pub fn fit_points(points: &[(f64, f64)], method: FitMethod) -> Result<FitReport, FitError> {
    let (ellipse, rms): (Ellipse, f64) = match method {
        FitMethod::Direct => {
            let e = fit_direct(points)?;
            (e, rms_distance(&e, points))
        }
        FitMethod::Geometric => {
            let f = fit_geometric(points, None)?;
            (f.ellipse, f.rms_px)
        }
        #[cfg(feature = "opencv")]
        FitMethod::Opencv(fit) => {
            let e = crate::opencv_backend::fit_points(points, fit)?;
            (e, rms_distance(&e, points))
        }
    };
    Ok(FitReport {
        center_x_px: ellipse.center_x_px,
        center_y_px: ellipse.center_y_px,
        r1_px: ellipse.r1_px,
        r2_px: ellipse.r2_px,
        angle_deg: ellipse.angle_deg(),
        fit_rms_px: rms,
        n_points: points.len(),
    })
}

/// Read and fit a points file: a CSV of `x,y`, or an ImageJ `.roi`. An ellipse or oval ROI is
/// its own ellipse (no fit: `fit_rms_px` 0 and `n_points` 0); a polygon, freehand or traced
/// ROI's vertices are fitted like the CSV's points.
pub fn run(path: &Path, method: FitMethod) -> Result<FitReport, FitCommandError> {
    let is_roi = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(crate::imagej_roi::ROI_EXTENSION));
    let points = if is_roi {
        let roi = crate::imagej_roi::read_rois(path)?.remove(0);
        match roi.shape {
            RoiShape::Ellipse(e) => return Ok(exact(&e)),
            RoiShape::Outline(points) => points,
        }
    } else {
        read_points(path)?
    };
    fit_points(&points, method).map_err(|source| FitCommandError::Fit {
        path: path.display().to_string(),
        source,
    })
}

/// The report of an ellipse given exactly.
fn exact(e: &Ellipse) -> FitReport {
    FitReport {
        center_x_px: e.center_x_px,
        center_y_px: e.center_y_px,
        r1_px: e.r1_px,
        r2_px: e.r2_px,
        angle_deg: e.angle_deg(),
        fit_rms_px: 0.0,
        n_points: 0,
    }
}

impl FitReport {
    /// `key value` lines, for people.
    pub fn to_text(&self) -> String {
        format!(
            "center_x_px {:.6}\ncenter_y_px {:.6}\nr1_px {:.6}\nr2_px {:.6}\nangle_deg {:.6}\nfit_rms_px {:.6}\n",
            self.center_x_px, self.center_y_px, self.r1_px, self.r2_px, self.angle_deg, self.fit_rms_px
        )
    }
}
