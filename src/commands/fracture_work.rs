//! `orifice fracture-work`: the work spent creating cracks, from two insertions at the same spot.
//!
//! The thesis (section 2.6.4, after Azar & Hayward and Barnett): the first insertion's force P
//! holds deformation, rupture, cutting and friction; a second insertion along the same track
//! meets only friction, P′. The work that went into fracture is ∫(P − P′) dx over the depth.

use serde::Serialize;
use std::path::Path;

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
pub fn read_curve(path: &Path) -> Result<ForceCurve, String> {
    let bad = |m: String| format!("{}: {m}", path.display());
    let (mut r, h) = crate::export::open_csv(path).map_err(bad)?;
    let col = |n: &str| crate::export::csv_column(&h, n, false).map_err(bad);
    let (Some(dc), Some(fc)) = (col("depth_mm")?, col("force_n")?) else {
        return Err(bad("needs columns `depth_mm` and `force_n`".into()));
    };
    let mut curve = ForceCurve {
        depth_mm: vec![],
        force_n: vec![],
    };
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let num = |c: usize, name: &str| {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("line {line}: {name} is not a number: `{s}`")))
        };
        let d = num(dc, "depth_mm")?;
        if curve.depth_mm.last().is_some_and(|&p| d <= p) {
            return Err(bad(format!(
                "line {line}: depth_mm must increase ({d} after {})",
                curve.depth_mm.last().unwrap()
            )));
        }
        curve.depth_mm.push(d);
        curve.force_n.push(num(fc, "force_n")?);
    }
    if curve.depth_mm.len() < 2 {
        return Err(bad("needs at least two points".into()));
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
pub fn fracture_work(first: &ForceCurve, second: &ForceCurve) -> Result<FractureWork, String> {
    let lo = first.depth_mm[0].max(second.depth_mm[0]);
    let hi = first
        .depth_mm
        .last()
        .unwrap()
        .min(*second.depth_mm.last().unwrap());
    if hi <= lo {
        return Err(format!(
            "the two curves share no depth range (first {}–{} mm, second {}–{} mm)",
            first.depth_mm[0],
            first.depth_mm.last().unwrap(),
            second.depth_mm[0],
            second.depth_mm.last().unwrap()
        ));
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
        return Err(format!(
            "the work over {lo}–{hi} mm is too large for a number ({w1} mJ and {w2} mJ): are \
             the depths in mm and the forces in N?"
        ));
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
pub fn plot(first: &ForceCurve, second: &ForceCurve, path: &Path) -> Result<(), String> {
    use crate::export::plot::{line_panels, LinePanel, PlotFormat, PlotOptions, Series};
    let format = PlotFormat::for_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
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
    .map_err(|e| format!("{}: {e}", path.display()))?;
    crate::export::write_atomic(path, |out| out.write_all(&bytes)).map_err(|e| e.to_string())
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
        assert!(err.contains("too large for a number"), "{err}");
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
        assert!(fracture_work(&disjoint, &later)
            .unwrap_err()
            .contains("no depth range"));
    }
}
