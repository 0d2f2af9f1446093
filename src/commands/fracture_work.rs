//! `orifice fracture-work`: the work spent creating cracks, from two insertions at the same spot.
//!
//! The thesis (section 2.6.4, after Azar & Hayward and Barnett): the first insertion's force P
//! holds deformation, rupture, cutting and friction; a second insertion along the same track
//! meets only friction, P′. The work that went into fracture is ∫(P − P′) dx over the depth.

use crate::export::plot::PlotError;
use crate::export::WriteError;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Why a force curve could not be read; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CurveError {
    /// The file cannot be read as CSV, or a column is named twice.
    #[error("{}: {message}", path.display())]
    Csv {
        /// The curve file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A record is not CSV.
    #[error("{}: line {line}: {source}", path.display())]
    Record {
        /// The curve file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// The depth or force column is missing.
    #[error("{}: needs columns `depth_mm` and `force_n`", path.display())]
    MissingColumns {
        /// The curve file.
        path: PathBuf,
    },
    /// A cell is not a finite number.
    #[error("{}: line {line}: {column} is not a number: `{value}`", path.display())]
    NotANumber {
        /// The curve file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// `depth_mm` or `force_n`.
        column: &'static str,
        /// The cell.
        value: String,
    },
    /// A depth is not above the one before it.
    #[error("{}: line {line}: depth_mm must increase ({depth_mm} after {previous_mm})", path.display())]
    DepthNotIncreasing {
        /// The curve file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// Its depth (mm).
        depth_mm: f64,
        /// The depth of the line before (mm).
        previous_mm: f64,
    },
    /// Fewer than two points.
    #[error("{}: needs at least two points", path.display())]
    TooFewPoints {
        /// The curve file.
        path: PathBuf,
    },
}

/// Why two curves give no fracture work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkError {
    /// The depth ranges do not overlap.
    #[error(
        "the two curves share no depth range (first {}–{} mm, second {}–{} mm)",
        first_mm.0, first_mm.1, second_mm.0, second_mm.1
    )]
    NoCommonRange {
        /// The first curve's depths (mm).
        first_mm: (f64, f64),
        /// The second curve's depths (mm).
        second_mm: (f64, f64),
    },
    /// The integrals overflow.
    #[error(
        "the work over {from_mm}–{to_mm} mm is too large for a number ({first_mj} mJ and \
         {second_mj} mJ): are the depths in mm and the forces in N?"
    )]
    TooLarge {
        /// Start of the common range (mm).
        from_mm: f64,
        /// End of the common range (mm).
        to_mm: f64,
        /// ∫P dx (mJ).
        first_mj: f64,
        /// ∫P′ dx (mJ).
        second_mj: f64,
    },
}

/// Why the curves' plot could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CurvePlotError {
    /// The plot file's extension is not .svg or .png.
    #[error("{}: {source}", path.display())]
    Format {
        /// The plot file.
        path: PathBuf,
        /// Which extensions work.
        #[source]
        source: crate::export::plot::UnknownPlotFormat,
    },
    /// The curves give no fracture work to plot.
    #[error(transparent)]
    Work(#[from] WorkError),
    /// The plot could not be drawn.
    #[error("{}: {source}", path.display())]
    Plot {
        /// The plot file.
        path: PathBuf,
        /// Why.
        #[source]
        source: PlotError,
    },
    /// The plot could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// A force–depth curve (depth ascending).
#[derive(Debug, Clone, PartialEq)]
pub struct ForceCurve {
    /// Depth (mm), strictly increasing.
    pub depth_mm: Vec<f64>,
    /// Force (N).
    pub force_n: Vec<f64>,
}

/// The result.
#[derive(Debug, Clone, Serialize)]
pub struct FractureWork {
    /// ∫(P − P′) dx over the common depth range (mJ = N·mm).
    pub fracture_work_mj: f64,
    /// ∫P dx over the same range (mJ).
    pub first_work_mj: f64,
    /// ∫P′ dx over the same range (mJ).
    pub second_work_mj: f64,
    /// Start of the common depth range (mm).
    pub depth_from_mm: f64,
    /// End of the common depth range (mm).
    pub depth_to_mm: f64,
    /// Points of the common grid.
    pub grid_points: usize,
    /// What looks wrong with the result (printed to stderr): a negative fracture work means
    /// the curves are most likely given the wrong way round.
    pub warnings: Vec<String>,
}

/// Read a curve with columns `depth_mm, force_n` (other columns ignored).
pub fn read_curve(path: &Path) -> Result<ForceCurve, CurveError> {
    let path_buf = || path.to_path_buf();
    let bad = |message: String| CurveError::Csv {
        path: path_buf(),
        message,
    };
    let (mut r, h) = crate::export::open_csv(path).map_err(|e| bad(e.to_string()))?;
    let col = |n: &str| crate::export::csv_column(&h, n, false).map_err(|e| bad(e.to_string()));
    let (Some(dc), Some(fc)) = (col("depth_mm")?, col("force_n")?) else {
        return Err(CurveError::MissingColumns { path: path_buf() });
    };
    let mut curve = ForceCurve {
        depth_mm: vec![],
        force_n: vec![],
    };
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|source| CurveError::Record {
            path: path_buf(),
            line,
            source,
        })?;
        let num = |c: usize, column: &'static str| {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CurveError::NotANumber {
                    path: path_buf(),
                    line,
                    column,
                    value: s.to_string(),
                })
        };
        let d = num(dc, "depth_mm")?;
        if let Some(&previous_mm) = curve.depth_mm.last().filter(|&&p| d <= p) {
            return Err(CurveError::DepthNotIncreasing {
                path: path_buf(),
                line,
                depth_mm: d,
                previous_mm,
            });
        }
        curve.depth_mm.push(d);
        curve.force_n.push(num(fc, "force_n")?);
    }
    if curve.depth_mm.len() < 2 {
        return Err(CurveError::TooFewPoints { path: path_buf() });
    }
    Ok(curve)
}

fn interpolate(c: &ForceCurve, x: f64) -> f64 {
    let i = c
        .depth_mm
        .partition_point(|&d| d <= x)
        .clamp(1, c.depth_mm.len() - 1);
    let (x0, x1) = (c.depth_mm[i - 1], c.depth_mm[i]);
    let (y0, y1) = (c.force_n[i - 1], c.force_n[i]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Resample both curves on a common uniform depth grid (as many points as the denser curve has
/// over the overlap) and integrate by the trapezoid rule.
pub fn fracture_work(first: &ForceCurve, second: &ForceCurve) -> Result<FractureWork, WorkError> {
    let lo = first.depth_mm[0].max(second.depth_mm[0]);
    let hi = first
        .depth_mm
        .last()
        .unwrap()
        .min(*second.depth_mm.last().unwrap());
    if hi <= lo {
        return Err(WorkError::NoCommonRange {
            first_mm: (first.depth_mm[0], *first.depth_mm.last().unwrap()),
            second_mm: (second.depth_mm[0], *second.depth_mm.last().unwrap()),
        });
    }
    let density = |c: &ForceCurve| c.depth_mm.iter().filter(|&&d| d >= lo && d <= hi).count();
    let n = density(first).max(density(second)).max(2);
    let step = (hi - lo) / (n - 1) as f64;
    let (mut w1, mut w2) = (0.0, 0.0);
    for k in 0..n - 1 {
        let (a, b) = (lo + k as f64 * step, lo + (k + 1) as f64 * step);
        w1 += 0.5 * (interpolate(first, a) + interpolate(first, b)) * (b - a);
        w2 += 0.5 * (interpolate(second, a) + interpolate(second, b)) * (b - a);
    }
    // Each value is finite as read, but near the limits of f64 the products of the trapezoid
    // rule are not; ∞ or NaN is no result.
    if !(w1 - w2).is_finite() {
        return Err(WorkError::TooLarge {
            from_mm: lo,
            to_mm: hi,
            first_mj: w1,
            second_mj: w2,
        });
    }
    let mut warnings = Vec::new();
    if w1 - w2 < 0.0 {
        warnings.push(format!(
            "the fracture work is negative ({:.3} mJ): the first curve (the insertion, P) does \
             less work than the second (P′, through the cut already made); are --first and \
             --second swapped?",
            w1 - w2
        ));
    }
    Ok(FractureWork {
        warnings,
        fracture_work_mj: w1 - w2,
        first_work_mj: w1,
        second_work_mj: w2,
        depth_from_mm: lo,
        depth_to_mm: hi,
        grid_points: n,
    })
}

/// Plot both curves and their difference on the common grid (SVG or PNG by the extension).
pub fn plot(first: &ForceCurve, second: &ForceCurve, path: &Path) -> Result<(), CurvePlotError> {
    use crate::export::plot::{line_panels, LinePanel, PlotFormat, PlotOptions, Series};
    let format = PlotFormat::for_path(path).map_err(|source| CurvePlotError::Format {
        path: path.to_path_buf(),
        source,
    })?;
    let w = fracture_work(first, second)?;
    let n = w.grid_points;
    let step = (w.depth_to_mm - w.depth_from_mm) / (n - 1) as f64;
    let grid: Vec<f64> = (0..n).map(|k| w.depth_from_mm + k as f64 * step).collect();
    let along = |c: &ForceCurve| -> Vec<(f64, f64)> {
        grid.iter().map(|&x| (x, interpolate(c, x))).collect()
    };
    let diff: Vec<(f64, f64)> = grid
        .iter()
        .map(|&x| (x, interpolate(first, x) - interpolate(second, x)))
        .collect();
    let panel = LinePanel {
        title: format!("Fracture work ∫(P − P′) dx = {:.3} mJ", w.fracture_work_mj),
        x_label: "depth (mm)".into(),
        y_label: "force (N)".into(),
        series: vec![
            Series {
                label: "P (first insertion)".into(),
                points: along(first),
                marks: vec![],
            },
            Series {
                label: "P′ (second insertion)".into(),
                points: along(second),
                marks: vec![],
            },
            Series {
                label: "P − P′".into(),
                points: diff,
                marks: vec![],
            },
        ],
    };
    let bytes = line_panels(
        &[panel],
        &PlotOptions {
            format,
            ..Default::default()
        },
    )
    .map_err(|source| CurvePlotError::Plot {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(crate::export::write_atomic(path, |out| {
        out.write_all(&bytes)
    })?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(f: impl Fn(f64) -> f64, n: usize, to: f64) -> ForceCurve {
        let depth_mm: Vec<f64> = (0..n).map(|i| to * i as f64 / (n - 1) as f64).collect();
        let force_n = depth_mm.iter().map(|&d| f(d)).collect();
        ForceCurve { depth_mm, force_n }
    }

    #[test]
    fn a_work_too_large_for_a_number_is_an_error() {
        // The input tests/fuzz.rs (csv_fracture_work_extreme_values) found: ∞ mJ was a result.
        let first = ForceCurve {
            depth_mm: vec![0.0, 5.34427200869289e238],
            force_n: vec![0.0, 1e154],
        };
        let second = ForceCurve {
            depth_mm: vec![0.0, 1.7821671850472403e223],
            force_n: vec![0.0, 0.0],
        };
        let err = fracture_work(&first, &second).unwrap_err();
        assert!(matches!(err, WorkError::TooLarge { .. }), "{err:?}");
        assert!(err.to_string().contains("too large for a number"), "{err}");
    }

    #[test]
    fn the_integral_of_the_difference() {
        // P = 0.1·x + 1, P′ = 0.05·x over 0–20 mm: ∫(P − P′) = 0.025·400 + 20 = 30 mJ.
        let p = curve(|x| 0.1 * x + 1.0, 101, 20.0);
        let q = curve(|x| 0.05 * x, 37, 25.0);
        let w = fracture_work(&p, &q).unwrap();
        assert!((w.fracture_work_mj - 30.0).abs() < 1e-9, "{w:?}");
        assert!(w.warnings.is_empty(), "{w:?}");
        let swapped = fracture_work(&q, &p).unwrap();
        assert!(
            (swapped.fracture_work_mj + 30.0).abs() < 1e-9,
            "{swapped:?}"
        );
        assert!(swapped.warnings[0].contains("swapped"), "{swapped:?}");
        assert_eq!((w.depth_from_mm, w.depth_to_mm), (0.0, 20.0));
        let disjoint = curve(|x| x, 5, 1.0);
        let later = ForceCurve {
            depth_mm: vec![2.0, 3.0],
            force_n: vec![0.0, 0.0],
        };
        let err = fracture_work(&disjoint, &later).unwrap_err();
        assert_eq!(
            err,
            WorkError::NoCommonRange {
                first_mm: (0.0, 1.0),
                second_mm: (2.0, 3.0)
            }
        );
        assert!(err.to_string().contains("no depth range"), "{err}");
    }
}
