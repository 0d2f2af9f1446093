//! The measurement row: one per input image, the single type every exporter serialises.
//!
//! The column names and their order are a public contract (`measurements.csv`, the synthetic
//! `truth.csv`, and users' notebooks read them), so they live here and nowhere else.

use serde::{Deserialize, Serialize};
use std::fmt;

use crate::ellipse::Ellipse;
use crate::segment::cracks::{self, Crack};

/// The columns of `measurements.csv`, in order.
pub const COLUMNS: [&str; 32] = [
    "file",
    "velocity_mm_s",
    "status",
    "center_x_px",
    "center_y_px",
    "r1_px",
    "r2_px",
    "angle_deg",
    "px_per_mm",
    "r1_mm",
    "r2_mm",
    "area_mm2",
    "fit_rms_px",
    "rim_coverage",
    "flags",
    "message",
    "area_rim_px2",
    "area_rim_mm2",
    "irregularity_pct",
    "r1_se_px",
    "r2_se_px",
    "area_se_px2",
    "r1_se_mm",
    "r2_se_mm",
    "area_se_mm2",
    "source",
    "crack_count",
    "crack_length_px",
    "crack_length_mm",
    "crack_span_px",
    "crack_span_mm",
    "cracks",
];

/// Outcome of measuring one image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A hole was found and fitted.
    Ok,
    /// A hole was found and fitted, but the evidence in the image does not pin the ellipse
    /// down (`message` says why): left out of Table 3 until a person accepts it.
    Review,
    /// The image was read, but no plausible insertion hole was found in it.
    NoHole,
    /// A person rejected the measurement (a decisions file); left out of Table 3.
    Rejected,
    /// The input could not be read or processed; `message` says why.
    Error,
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Status::Ok => "ok",
            Status::Review => "review",
            Status::NoHole => "no_hole",
            Status::Rejected => "rejected",
            Status::Error => "error",
        })
    }
}

/// Who found a row's ellipse.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// orifice, by segmentation.
    #[default]
    Auto,
    /// A person, as an ImageJ ROI (`measure --rois`).
    Manual,
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Source::Auto => "auto",
            Source::Manual => "manual",
        })
    }
}

/// One row of `measurements.csv`.
///
/// Geometry follows the conventions of [`Ellipse`]: pixel centres at integer coordinates, (0,0) at
/// the centre of the top-left pixel, `r1 >= r2` semi-axes, `angle_deg` in [0, 180) from +x
/// (rightwards) towards +y (downwards). Millimetre columns are empty when no scale is known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Path relative to the input folder it was found in, or as given for a file argument.
    pub file: String,
    /// Insertion velocity (mm/s), from the manifest, `--velocity` or the path; empty if unknown.
    pub velocity_mm_s: Option<f64>,
    /// `ok`, `review`, `no_hole`, `rejected` or `error`.
    pub status: Status,
    /// Ellipse centre, x (px).
    pub center_x_px: Option<f64>,
    /// Ellipse centre, y (px).
    pub center_y_px: Option<f64>,
    /// Semi-major axis (px).
    pub r1_px: Option<f64>,
    /// Semi-minor axis (px).
    pub r2_px: Option<f64>,
    /// Direction of the major axis (degrees, [0, 180), from +x towards +y).
    pub angle_deg: Option<f64>,
    /// The scale used for the millimetre columns.
    pub px_per_mm: Option<f64>,
    /// Semi-major axis (mm).
    pub r1_mm: Option<f64>,
    /// Semi-minor axis (mm).
    pub r2_mm: Option<f64>,
    /// π·r1_mm·r2_mm (mm²).
    pub area_mm2: Option<f64>,
    /// RMS orthogonal distance of the accepted rim points to the ellipse (px).
    pub fit_rms_px: Option<f64>,
    /// Fraction of the ellipse perimeter supported by accepted rim points, in [0, 1].
    pub rim_coverage: Option<f64>,
    /// `;`-separated quality warnings (see [`crate::segment::Flag`]).
    pub flags: String,
    /// Why the status is `no_hole` or `error`; empty otherwise.
    pub message: String,
    /// Area enclosed by the located rim itself, lobes and all (px²); the ellipse's area is
    /// π·r1·r2.
    #[serde(default)]
    pub area_rim_px2: Option<f64>,
    /// [`Measurement::area_rim_px2`] in mm² (with a scale).
    #[serde(default)]
    pub area_rim_mm2: Option<f64>,
    /// RMS distance of the rim from the ellipse, in % of the equivalent radius √(r1·r2).
    #[serde(default)]
    pub irregularity_pct: Option<f64>,
    /// Standard error (1σ) of `r1_px` from the rim evidence alone (px); see
    /// [`crate::segment::Uncertainty`].
    #[serde(default)]
    pub r1_se_px: Option<f64>,
    /// Standard error of `r2_px` (px).
    #[serde(default)]
    pub r2_se_px: Option<f64>,
    /// Standard error of the ellipse's area π·r1·r2 (px²).
    #[serde(default)]
    pub area_se_px2: Option<f64>,
    /// Standard error of `r1_mm`: the rim's, with the scale's own in quadrature (mm).
    #[serde(default)]
    pub r1_se_mm: Option<f64>,
    /// Standard error of `r2_mm` (mm).
    #[serde(default)]
    pub r2_se_mm: Option<f64>,
    /// Standard error of `area_mm2` (mm²).
    #[serde(default)]
    pub area_se_mm2: Option<f64>,
    /// `auto` (found by orifice) or `manual` (from a person's ImageJ ROI); tables written
    /// before this column read as `auto`.
    #[serde(default)]
    pub source: Source,
    /// How many radial cracks leave the rim; empty when the search was off (`--no-cracks`),
    /// for a manual ellipse, or without a hole.
    #[serde(default)]
    pub crack_count: Option<u32>,
    /// Sum of the cracks' lengths from the rim to their tips (px); 0 with no crack.
    #[serde(default)]
    pub crack_length_px: Option<f64>,
    /// [`Measurement::crack_length_px`] in mm (with a scale).
    #[serde(default)]
    pub crack_length_mm: Option<f64>,
    /// The damage's largest extent through the hole, cracks and hole together (px); the major
    /// axis 2·r1 with no crack. See [`crate::segment::cracks::span_px`].
    #[serde(default)]
    pub crack_span_px: Option<f64>,
    /// [`Measurement::crack_span_px`] in mm (with a scale).
    #[serde(default)]
    pub crack_span_mm: Option<f64>,
    /// Every crack: `x0 y0 x1 y1 length_px width_px` (start on the rim, tip, length, mean
    /// width), `;` between cracks; see [`crate::segment::cracks::encode`]. `cracks.csv` lists
    /// them one per line.
    #[serde(default)]
    pub cracks: String,
}

impl Measurement {
    /// A row with only the file, velocity and status filled in.
    pub fn empty(file: impl Into<String>, velocity_mm_s: Option<f64>, status: Status) -> Self {
        Measurement {
            file: file.into(),
            velocity_mm_s,
            status,
            center_x_px: None,
            center_y_px: None,
            r1_px: None,
            r2_px: None,
            angle_deg: None,
            px_per_mm: None,
            r1_mm: None,
            r2_mm: None,
            area_mm2: None,
            fit_rms_px: None,
            rim_coverage: None,
            flags: String::new(),
            message: String::new(),
            area_rim_px2: None,
            area_rim_mm2: None,
            irregularity_pct: None,
            r1_se_px: None,
            r2_se_px: None,
            area_se_px2: None,
            r1_se_mm: None,
            r2_se_mm: None,
            area_se_mm2: None,
            source: Source::Auto,
            crack_count: None,
            crack_length_px: None,
            crack_length_mm: None,
            crack_span_px: None,
            crack_span_mm: None,
            cracks: String::new(),
        }
    }

    /// An `error` row whose message names the problem.
    pub fn error(
        file: impl Into<String>,
        velocity_mm_s: Option<f64>,
        message: impl Into<String>,
    ) -> Self {
        let mut m = Self::empty(file, velocity_mm_s, Status::Error);
        m.message = message.into();
        m
    }

    /// Fill the geometry columns from a fitted ellipse, and the millimetre columns when a scale
    /// is known.
    pub fn set_ellipse(&mut self, e: &Ellipse, px_per_mm: Option<f64>) {
        self.center_x_px = Some(e.center_x_px);
        self.center_y_px = Some(e.center_y_px);
        self.r1_px = Some(e.r1_px);
        self.r2_px = Some(e.r2_px);
        self.angle_deg = Some(e.angle_deg());
        self.px_per_mm = px_per_mm;
        if let Some(s) = px_per_mm {
            let r1_mm = e.r1_px / s;
            let r2_mm = e.r2_px / s;
            self.r1_mm = Some(r1_mm);
            self.r2_mm = Some(r2_mm);
            self.area_mm2 = Some(std::f64::consts::PI * r1_mm * r2_mm);
        }
    }

    /// Fill the rim-shape columns: the rim's enclosed area (px², and mm² with a scale) and its
    /// irregularity.
    pub fn set_rim_shape(
        &mut self,
        area_rim_px2: f64,
        irregularity_pct: f64,
        px_per_mm: Option<f64>,
    ) {
        self.area_rim_px2 = Some(area_rim_px2);
        self.area_rim_mm2 = px_per_mm.map(|s| area_rim_px2 / (s * s));
        self.irregularity_pct = Some(irregularity_pct);
    }

    /// Fill the standard-error columns from the rim's uncertainty (px) and, with a scale, the
    /// millimetre ones, with the scale's own standard error `px_per_mm_se` in quadrature: a
    /// length goes as 1/s and an area as 1/s², so their relative variances gain (σ_s/s)² and
    /// (2σ_s/s)².
    pub fn set_uncertainty(
        &mut self,
        se: &crate::segment::Uncertainty,
        px_per_mm: Option<f64>,
        px_per_mm_se: f64,
    ) {
        self.r1_se_px = Some(se.r1_se_px);
        self.r2_se_px = Some(se.r2_se_px);
        self.area_se_px2 = Some(se.area_se_px2);
        let (Some(s), Some(r1_px), Some(r2_px)) = (px_per_mm, self.r1_px, self.r2_px) else {
            return;
        };
        let scale_rel = px_per_mm_se / s;
        let length = |value_px: f64, se_px: f64| {
            let rel = (se_px / value_px).hypot(scale_rel);
            value_px / s * rel
        };
        self.r1_se_mm = Some(length(r1_px, se.r1_se_px));
        self.r2_se_mm = Some(length(r2_px, se.r2_se_px));
        let area_px2 = std::f64::consts::PI * r1_px * r2_px;
        let rel = (se.area_se_px2 / area_px2).hypot(2.0 * scale_rel);
        self.area_se_mm2 = Some(area_px2 / (s * s) * rel);
    }

    /// Fill the crack columns from the cracks found around `hole`.
    pub fn set_cracks(&mut self, hole: &Ellipse, found: &[Crack], px_per_mm: Option<f64>) {
        let length_px = cracks::total_length_px(found);
        let span_px = cracks::span_px(hole, found);
        self.crack_count = Some(found.len() as u32);
        self.crack_length_px = Some(length_px);
        self.crack_span_px = Some(span_px);
        self.crack_length_mm = px_per_mm.map(|s| length_px / s);
        self.crack_span_mm = px_per_mm.map(|s| span_px / s);
        self.cracks = cracks::encode(found);
    }

    /// The cracks in a line, for the overlay and the review page: `3, total 1.985 mm, span
    /// 2.865 mm` (px without a scale); `None` when the search did not run.
    pub fn crack_summary(&self) -> Option<String> {
        let n = self.crack_count?;
        Some(match (self.crack_length_mm, self.crack_span_mm) {
            (Some(l), Some(s)) => format!("{n}, total {l:.3} mm, span {s:.3} mm"),
            _ => format!(
                "{n}, total {:.1} px, span {:.1} px",
                self.crack_length_px.unwrap_or(0.0),
                self.crack_span_px.unwrap_or(0.0)
            ),
        })
    }

    /// The row's cracks, from its `cracks` column.
    pub fn crack_list(&self) -> Result<Vec<Crack>, cracks::CrackCellError> {
        cracks::decode(&self.cracks)
    }

    /// The relative standard error of the area from the rim evidence alone, in %.
    pub fn area_se_pct(&self) -> Option<f64> {
        Some(100.0 * self.area_se_px2? / (std::f64::consts::PI * self.r1_px? * self.r2_px?))
    }

    /// The fitted ellipse, when the row has one.
    pub fn ellipse(&self) -> Option<Ellipse> {
        Some(Ellipse::new(
            self.center_x_px?,
            self.center_y_px?,
            self.r1_px?,
            self.r2_px?,
            self.angle_deg?.to_radians(),
        ))
    }

    /// The quality flags as a list.
    pub fn flag_list(&self) -> Vec<&str> {
        self.flags.split(';').filter(|s| !s.is_empty()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialised_header_is_the_column_contract() {
        let mut w = csv::Writer::from_writer(vec![]);
        w.serialize(Measurement::empty("a.jpg", None, Status::NoHole))
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let header = text.lines().next().unwrap();
        assert_eq!(header, COLUMNS.join(","));
        assert_eq!(
            text.lines().nth(1).unwrap(),
            "a.jpg,,no_hole,,,,,,,,,,,,,,,,,,,,,,,auto,,,,,,"
        );
    }

    #[test]
    fn the_scale_s_standard_error_adds_in_quadrature() {
        let e = Ellipse::new(10.0, 20.0, 200.0, 100.0, 0.3);
        let se = crate::segment::Uncertainty {
            r1_se_px: 0.3,
            r2_se_px: 0.4,
            area_se_px2: 150.0,
        };
        let mut m = Measurement::empty("a.jpg", None, Status::Ok);
        m.set_ellipse(&e, None);
        m.set_uncertainty(&se, None, 0.0);
        assert_eq!((m.r1_se_px, m.area_se_px2), (Some(0.3), Some(150.0)));
        assert!(m.area_se_mm2.is_none(), "no scale, no millimetres");
        // An exact scale only converts: 150 px² at 100 px/mm is 0.015 mm².
        m.set_ellipse(&e, Some(100.0));
        m.set_uncertainty(&se, Some(100.0), 0.0);
        assert!((m.area_se_mm2.unwrap() - 0.015).abs() < 1e-12);
        assert!((m.r2_se_mm.unwrap() - 0.004).abs() < 1e-12);
        // A 1 % scale error: lengths gain 1 %, the area 2 %, in quadrature.
        m.set_uncertainty(&se, Some(100.0), 1.0);
        let area_mm2 = m.area_mm2.unwrap();
        let want = area_mm2 * (150.0 / e.area_px2()).hypot(0.02);
        assert!((m.area_se_mm2.unwrap() / want - 1.0).abs() < 1e-12);
        let want = 2.0 * (0.3f64 / 200.0).hypot(0.01);
        assert!((m.r1_se_mm.unwrap() / want - 1.0).abs() < 1e-12);
    }

    #[test]
    fn crack_columns_sum_the_lengths_and_convert_with_the_scale() {
        let hole = Ellipse::new(0.0, 0.0, 100.0, 60.0, 0.0);
        let found = [
            Crack {
                start_px: (100.0, 0.0),
                tip_px: (160.0, 0.0),
                length_px: 62.0,
                width_px: 2.0,
            },
            Crack {
                start_px: (-100.0, 0.0),
                tip_px: (-130.0, 0.0),
                length_px: 30.0,
                width_px: 1.0,
            },
        ];
        let mut m = Measurement::empty("a.jpg", None, Status::Ok);
        m.set_cracks(&hole, &found, Some(100.0));
        assert_eq!(m.crack_count, Some(2));
        assert_eq!(m.crack_length_px, Some(92.0));
        assert!((m.crack_length_mm.unwrap() - 0.92).abs() < 1e-12);
        assert!((m.crack_span_mm.unwrap() - 2.9).abs() < 1e-12);
        assert_eq!(m.crack_list().unwrap(), found);
        m.set_cracks(&hole, &[], None);
        assert_eq!((m.crack_count, m.crack_length_px), (Some(0), Some(0.0)));
        assert_eq!((m.crack_span_px, m.crack_span_mm), (Some(200.0), None));
        assert_eq!(m.cracks, "");
    }

    #[test]
    fn millimetre_columns_follow_the_scale() {
        let e = Ellipse::new(10.0, 20.0, 200.0, 100.0, 0.3);
        let mut m = Measurement::empty("a.jpg", Some(40.0), Status::Ok);
        m.set_ellipse(&e, None);
        assert!(m.area_mm2.is_none() && m.r1_px == Some(200.0));
        m.set_ellipse(&e, Some(100.0));
        assert!((m.area_mm2.unwrap() - std::f64::consts::PI * 2.0).abs() < 1e-12);
        let round = m.ellipse().unwrap();
        assert!((round.angle_rad - 0.3).abs() < 1e-12);
    }
}
