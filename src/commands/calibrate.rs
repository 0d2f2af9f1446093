//! `orifice calibrate`: px/mm from a stage-micrometer or scale-bar photo, the calibration file,
//! and calibration-slide checks.

use crate::calibrate::{self, file, CalibrationError, MicrometerOptions, DEFAULT_ZOOM};
use crate::export::{self, overlay, WriteError};
use crate::image_io::{self, ImageIoError};
use serde::Serialize;
use std::path::PathBuf;

/// What the photo shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrateMode {
    /// A ruled stage micrometer with this division (µm).
    Micrometer {
        /// Length of one division (µm).
        division_um: f64,
    },
    /// A burned-in scale bar of this length (µm).
    ScaleBar {
        /// Length of the bar (µm).
        bar_um: f64,
    },
}

/// A calibration-slide check: the expected scale and the tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expectation {
    /// Expected px/mm.
    pub px_per_mm: f64,
    /// Allowed difference (%).
    pub tolerance_pct: f64,
}

/// Typed options of `orifice calibrate`.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// The photo.
    pub image: PathBuf,
    /// Micrometer or scale bar.
    pub mode: CalibrateMode,
    /// The zoom label of the calibration-file entry.
    pub zoom: Option<String>,
    /// Write or update this calibration file.
    pub out: Option<PathBuf>,
    /// Check against an expected value.
    pub expect: Option<Expectation>,
    /// Draw what was measured into this PNG.
    pub overlay: Option<PathBuf>,
    /// Refuse images above this many pixels.
    pub max_pixels: u64,
}

/// The outcome of a check.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// `PASS` or `FAIL`.
    pub verdict: &'static str,
    /// The expected px/mm.
    pub expected_px_per_mm: f64,
    /// The tolerance (%).
    pub tolerance_pct: f64,
    /// (measured − expected) / expected (%).
    pub difference_pct: f64,
}

/// What `orifice calibrate` measured (`--json` prints it).
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    /// Pixels per millimetre.
    pub px_per_mm: f64,
    /// Micrometres per pixel.
    pub um_per_px: f64,
    /// Standard error of `px_per_mm`.
    pub px_per_mm_se: f64,
    /// `micrometer` or `scale_bar`.
    pub method: &'static str,
    /// Direction of the scale axis or the bar (degrees, [0, 180), from +x towards +y).
    pub angle_deg: f64,
    /// Micrometer: ticks in the fit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks_used: Option<usize>,
    /// Micrometer: ticks rejected as spurious.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks_rejected: Option<usize>,
    /// Micrometer: index gaps (missing ticks).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks_missing: Option<usize>,
    /// Micrometer: pixels per division.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub px_per_division: Option<f64>,
    /// Scale bar: its length end to end (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bar_length_px: Option<f64>,
    /// Dark or bright marks.
    pub polarity: String,
    /// The photo.
    pub image: String,
    /// SHA-256 of the photo.
    pub image_sha256: String,
    /// The calibration-file entry written, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zoom: Option<String>,
    /// The check, when `--expect` was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub check: Option<Check>,
}

/// A failure of `orifice calibrate`.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The photo could not be read.
    #[error("{path}: {source}")]
    Image {
        /// The photo.
        path: String,
        /// Why.
        #[source]
        source: ImageIoError,
    },
    /// No scale, or an ambiguous one: never a made-up number.
    #[error("{path}: {source}")]
    Calibration {
        /// The photo.
        path: String,
        /// What was not found, or the candidates.
        #[source]
        source: CalibrationError,
    },
    /// The calibration file could not be read or written.
    #[error(transparent)]
    File(#[from] file::CalibrationFileError),
    /// The overlay could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Measure the photo; write the calibration file and the overlay when asked. `progress` is told
/// what is being done before each step that may take long on a large frame (decoding, then the
/// search for ticks or a bar), so a caller on a terminal can show it.
pub fn run(
    opts: &CalibrateOptions,
    progress: &dyn Fn(&str),
) -> Result<CalibrationReport, CalibrateError> {
    let path = opts.image.display().to_string();
    progress(&format!("decoding {path}"));
    let (sha, img) = image_io::load(&opts.image, opts.max_pixels);
    let img = img.map_err(|source| CalibrateError::Image {
        path: path.clone(),
        source,
    })?;
    let grey = image_io::to_grey_f32(&img);
    let what = match opts.mode {
        CalibrateMode::Micrometer { .. } => "micrometer ticks",
        CalibrateMode::ScaleBar { .. } => "a scale bar",
    };
    progress(&format!(
        "searching {path} ({}×{} px) for {what}",
        grey.width(),
        grey.height()
    ));
    let (mut report, marks) =
        measure(&grey, opts.mode, &path, sha.unwrap_or_default()).map_err(|source| {
            CalibrateError::Calibration {
                path: path.clone(),
                source,
            }
        })?;
    report.check = opts.expect.map(|e| e.check(report.px_per_mm));
    if let Some(out) = &opts.out {
        let zoom = opts.zoom.as_deref().unwrap_or(DEFAULT_ZOOM);
        file::update(out, zoom, report.entry(std::time::SystemTime::now()))?;
        report.zoom = Some(zoom.to_string());
    }
    if let Some(p) = &opts.overlay {
        write_overlay(p, &img, &report, &marks)?;
    }
    Ok(report)
}

/// What the overlay draws: the located ticks (centre, whether the fit used it) or the bar's
/// end points.
#[derive(Debug, Clone, Default)]
struct Marks {
    ticks: Vec<((f64, f64), bool)>,
    bar: Option<((f64, f64), (f64, f64))>,
}

/// Measure the scale in `grey` the way `mode` says; the report has no check, zoom or file yet.
fn measure(
    grey: &image_io::GreyF32,
    mode: CalibrateMode,
    path: &str,
    image_sha256: String,
) -> Result<(CalibrationReport, Marks), CalibrationError> {
    match mode {
        CalibrateMode::Micrometer { division_um } => {
            let opts = MicrometerOptions {
                division_um,
                ..Default::default()
            };
            let r = calibrate::measure_micrometer(grey, &opts)?;
            let marks = Marks {
                ticks: r.ticks.iter().map(|t| (t.centre, t.used)).collect(),
                bar: None,
            };
            Ok((micrometer_report(&r, path, image_sha256), marks))
        }
        CalibrateMode::ScaleBar { bar_um } => {
            let r = calibrate::measure_scale_bar(grey)?;
            let marks = Marks {
                ticks: Vec::new(),
                bar: Some(r.endpoints),
            };
            Ok((scale_bar_report(&r, bar_um, path, image_sha256), marks))
        }
    }
}

fn micrometer_report(
    r: &calibrate::MicrometerResult,
    path: &str,
    image_sha256: String,
) -> CalibrationReport {
    CalibrationReport {
        px_per_mm: r.px_per_mm,
        um_per_px: 1000.0 / r.px_per_mm,
        px_per_mm_se: r.px_per_mm_se,
        method: "micrometer",
        angle_deg: r.angle_deg,
        ticks_used: Some(r.ticks_used),
        ticks_rejected: Some(r.ticks_rejected),
        ticks_missing: Some(r.ticks_missing),
        px_per_division: Some(r.px_per_division),
        bar_length_px: None,
        polarity: r.polarity.to_string(),
        image: path.to_string(),
        image_sha256,
        zoom: None,
        check: None,
    }
}

fn scale_bar_report(
    r: &calibrate::ScaleBarResult,
    bar_um: f64,
    path: &str,
    image_sha256: String,
) -> CalibrationReport {
    let px_per_mm = calibrate::scale_bar_px_per_mm(r, bar_um);
    CalibrationReport {
        px_per_mm,
        um_per_px: 1000.0 / px_per_mm,
        // The bar's length is the only uncertain input: its relative error is the scale's.
        px_per_mm_se: px_per_mm * r.bar_length_se_px / r.bar_length_px,
        method: "scale_bar",
        angle_deg: r.angle_deg,
        ticks_used: None,
        ticks_rejected: None,
        ticks_missing: None,
        px_per_division: None,
        bar_length_px: Some(r.bar_length_px),
        polarity: r.polarity.to_string(),
        image: path.to_string(),
        image_sha256,
        zoom: None,
        check: None,
    }
}

impl Expectation {
    /// The check of a measured scale against this expectation: PASS within the tolerance
    /// (inclusive).
    pub fn check(&self, measured_px_per_mm: f64) -> Check {
        let difference_pct = 100.0 * (measured_px_per_mm - self.px_per_mm) / self.px_per_mm;
        Check {
            verdict: if difference_pct.abs() <= self.tolerance_pct {
                "PASS"
            } else {
                "FAIL"
            },
            expected_px_per_mm: self.px_per_mm,
            tolerance_pct: self.tolerance_pct,
            difference_pct,
        }
    }
}

/// Draw the ticks or the bar and two lines of figures onto the photo; write it as PNG.
fn write_overlay(
    out: &std::path::Path,
    img: &image::DynamicImage,
    report: &CalibrationReport,
    marks: &Marks,
) -> Result<(), WriteError> {
    let lines = vec![
        format!("{} ({})", report.image, report.method),
        format!(
            "{:.3} ± {:.3} px/mm   {:.5} µm/px   angle {:.2}°",
            report.px_per_mm, report.px_per_mm_se, report.um_per_px, report.angle_deg
        ),
    ];
    let pic = overlay::render_marks(&img.to_rgb8(), &marks.ticks, marks.bar, &lines);
    let mut buf = std::io::Cursor::new(Vec::new());
    pic.write_to(&mut buf, image::ImageFormat::Png)
        .expect("PNG encoding into memory");
    export::write_atomic(out, |w| w.write_all(buf.get_ref()))
}

impl CalibrationReport {
    /// The calibration-file entry of this measurement, dated `now`.
    pub fn entry(&self, now: std::time::SystemTime) -> file::Calibration {
        file::Calibration {
            px_per_mm: self.px_per_mm,
            px_per_mm_se: self.px_per_mm_se,
            method: self.method.to_string(),
            source_image: self.image.clone(),
            source_sha256: self.image_sha256.clone(),
            date: humantime::format_rfc3339_seconds(now).to_string(),
        }
    }

    /// The readable lines printed without `--json`.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "image         {}", self.image);
        let _ = writeln!(s, "image_sha256  {}", self.image_sha256);
        let _ = writeln!(s, "method        {}", self.method);
        let _ = writeln!(
            s,
            "px_per_mm     {:.4} ± {:.4} (standard error)",
            self.px_per_mm, self.px_per_mm_se
        );
        let _ = writeln!(s, "um_per_px     {:.6}", self.um_per_px);
        let _ = writeln!(s, "angle_deg     {:.3}", self.angle_deg);
        if let (Some(u), Some(r), Some(m), Some(p)) = (
            self.ticks_used,
            self.ticks_rejected,
            self.ticks_missing,
            self.px_per_division,
        ) {
            let _ = writeln!(
                s,
                "ticks_used    {u} ({r} rejected, {m} missing), {p:.4} px per division"
            );
        }
        if let Some(b) = self.bar_length_px {
            let _ = writeln!(s, "bar_length_px {b:.3}");
        }
        let _ = writeln!(s, "polarity      {}", self.polarity);
        if let Some(z) = &self.zoom {
            let _ = writeln!(s, "saved as zoom `{z}`");
        }
        if let Some(c) = &self.check {
            let _ = writeln!(
                s,
                "{}: measured {:.3} px/mm, expected {:.3}, difference {:+.3} % (tolerance {} %)",
                c.verdict, self.px_per_mm, c.expected_px_per_mm, c.difference_pct, c.tolerance_pct
            );
        }
        s
    }

    /// Whether a check was asked for and failed.
    pub fn failed_check(&self) -> bool {
        self.check.as_ref().is_some_and(|c| c.verdict == "FAIL")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_passes_within_the_tolerance_inclusive_either_way() {
        let e = Expectation {
            px_per_mm: 800.0,
            tolerance_pct: 0.5,
        };
        assert_eq!(e.check(804.0).verdict, "PASS");
        assert_eq!(e.check(796.0).verdict, "PASS");
        let off = e.check(805.0);
        assert_eq!(off.verdict, "FAIL");
        assert!((off.difference_pct - 0.625).abs() < 1e-12);
        assert!((e.check(792.0).difference_pct + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_scale_bar_report_carries_the_bar_length_error_into_the_scale() {
        let r = calibrate::ScaleBarResult {
            bar_length_px: 500.0,
            bar_length_se_px: 0.5,
            angle_deg: 0.0,
            endpoints: ((0.0, 0.0), (500.0, 0.0)),
            thickness_px: 4.0,
            polarity: calibrate::Polarity::Bright,
        };
        let rep = scale_bar_report(&r, 1000.0, "bar.png", "ab".into());
        assert_eq!(rep.px_per_mm, calibrate::scale_bar_px_per_mm(&r, 1000.0));
        assert!((rep.px_per_mm_se / rep.px_per_mm - 1e-3).abs() < 1e-15);
        assert!((rep.um_per_px * rep.px_per_mm - 1000.0).abs() < 1e-9);
        assert_eq!((rep.method, rep.polarity.as_str()), ("scale_bar", "bright"));
        let entry = rep.entry(std::time::UNIX_EPOCH);
        assert_eq!(entry.date, "1970-01-01T00:00:00Z");
        assert_eq!(entry.source_image, "bar.png");
    }
}
