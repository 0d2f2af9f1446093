//! The calibration file: one px/mm per microscope zoom setting, kept with where it came from.
//!
//! ```toml
//! [zoom.default]
//! px_per_mm = 773.4
//! px_per_mm_se = 0.21
//! method = "micrometer"
//! source_image = "slides/cal10.png"
//! source_sha256 = "9f2c…"
//! date = "2026-12-14T06:50:12Z"
//! ```
//!
//! `orifice calibrate --out` writes or updates one entry and keeps the others; `orifice measure
//! --calibration` reads it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The label used when no `--zoom` is given.
pub const DEFAULT_ZOOM: &str = "default";

/// One calibrated scale. A hand-written entry needs only `px_per_mm` and its standard error
/// `px_per_mm_se` (which the millimetre standard errors carry, so it is never assumed); the
/// provenance fields that `orifice calibrate` fills default to `manual` and empty.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Pixels per millimetre.
    pub px_per_mm: f64,
    /// Standard error of `px_per_mm`.
    pub px_per_mm_se: f64,
    /// How it was measured: `micrometer`, `scale_bar` or `manual`.
    #[serde(default = "manual")]
    pub method: String,
    /// The photo it was measured on.
    #[serde(default)]
    pub source_image: String,
    /// SHA-256 of that photo.
    #[serde(default)]
    pub source_sha256: String,
    /// When it was measured (RFC 3339, UTC).
    #[serde(default)]
    pub date: String,
}

/// The method of an entry written by hand.
fn manual() -> String {
    "manual".to_string()
}

/// A calibration file: entries by zoom label.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Entries by zoom label.
    #[serde(default)]
    pub zoom: BTreeMap<String, Calibration>,
}

/// A calibration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationFileError {
    /// Unreadable.
    #[error("cannot read calibration file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a calibration file.
    #[error("calibration file {}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong (TOML's own words, naming the key and line).
        message: String,
    },
    /// Could not be written.
    #[error(transparent)]
    Write(#[from] crate::export::WriteError),
}

/// A loaded calibration file with the hash of its bytes (for run records).
#[derive(Debug, Clone)]
pub struct LoadedCalibration {
    /// Where it was read from.
    pub path: PathBuf,
    /// SHA-256 of the file.
    pub sha256: String,
    /// Its entries.
    pub file: CalibrationFile,
}

impl LoadedCalibration {
    /// The entry of a zoom label, or an error message naming the label and those the file has.
    pub fn entry(&self, zoom: &str) -> Result<&Calibration, String> {
        self.file.zoom.get(zoom).ok_or_else(|| {
            let labels: Vec<&str> = self.file.zoom.keys().map(String::as_str).collect();
            format!(
                "zoom `{zoom}` is not in calibration file {} (it has: {})",
                self.path.display(),
                if labels.is_empty() {
                    "no entries".to_string()
                } else {
                    labels.join(", ")
                }
            )
        })
    }
}

fn validate(file: &CalibrationFile) -> Result<(), String> {
    for (label, c) in &file.zoom {
        if !(c.px_per_mm.is_finite() && c.px_per_mm > 0.0) {
            return Err(format!(
                "zoom.{label}.px_per_mm must be a positive number, got {}",
                c.px_per_mm
            ));
        }
        super::check_px_per_mm(c.px_per_mm).map_err(|m| format!("zoom.{label}.{m}"))?;
        if !(c.px_per_mm_se.is_finite() && c.px_per_mm_se >= 0.0) {
            return Err(format!(
                "zoom.{label}.px_per_mm_se must be zero or positive, got {}",
                c.px_per_mm_se
            ));
        }
    }
    Ok(())
}

/// Read a calibration file.
pub fn load(path: &Path) -> Result<LoadedCalibration, CalibrationFileError> {
    let bytes = std::fs::read(path).map_err(|source| CalibrationFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let invalid = |message: String| CalibrationFileError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let text = std::str::from_utf8(&bytes).map_err(|_| invalid("not UTF-8 text".into()))?;
    let file: CalibrationFile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
    validate(&file).map_err(invalid)?;
    Ok(LoadedCalibration {
        path: path.to_path_buf(),
        sha256: crate::image_io::sha256_hex(&bytes),
        file,
    })
}

/// Write or update one zoom entry, keeping the others; the file is rewritten atomically.
pub fn update(path: &Path, zoom: &str, entry: Calibration) -> Result<(), CalibrationFileError> {
    let mut file = if path.exists() {
        load(path)?.file
    } else {
        CalibrationFile::default()
    };
    file.zoom.insert(zoom.to_string(), entry);
    let text = format!(
        "# orifice calibration file: px/mm per microscope zoom setting.\n\
         # Written by `orifice calibrate --out`; read by `orifice measure --calibration`.\n\n{}",
        toml::to_string(&file).expect("a calibration file serialises")
    );
    crate::export::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(s: f64) -> Calibration {
        Calibration {
            px_per_mm: s,
            px_per_mm_se: 0.1,
            method: "micrometer".into(),
            source_image: "slide.png".into(),
            source_sha256: "ab".into(),
            date: "2026-12-14T00:00:00Z".into(),
        }
    }

    #[test]
    fn updating_one_zoom_keeps_the_others() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cal.toml");
        update(&p, "1x", entry(100.0)).unwrap();
        update(&p, "2x", entry(200.0)).unwrap();
        update(&p, "1x", entry(101.0)).unwrap();
        let c = load(&p).unwrap();
        assert_eq!(c.file.zoom.len(), 2);
        assert_eq!(c.entry("1x").unwrap().px_per_mm, 101.0);
        assert_eq!(c.entry("2x").unwrap().px_per_mm, 200.0);
        let err = c.entry("4x").unwrap_err();
        assert!(err.contains("`4x`") && err.contains("1x, 2x"), "{err}");
    }

    #[test]
    fn a_hand_written_entry_needs_only_the_scale_and_its_se() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cal.toml");
        std::fs::write(&p, "[zoom.2x]\npx_per_mm = 412.5\npx_per_mm_se = 0.8\n").unwrap();
        let c = load(&p).unwrap();
        let e = c.entry("2x").unwrap();
        assert_eq!((e.px_per_mm, e.px_per_mm_se), (412.5, 0.8));
        assert_eq!(e.method, "manual");
        assert!(e.source_image.is_empty() && e.date.is_empty());
    }

    #[test]
    fn bad_files_name_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cal.toml");
        std::fs::write(&p, "[zoom.default]\npx_per_mm = -3\npx_per_mm_se = 0\nmethod = \"m\"\nsource_image = \"a\"\nsource_sha256 = \"b\"\ndate = \"c\"\n").unwrap();
        let err = load(&p).unwrap_err().to_string();
        assert!(err.contains("zoom.default.px_per_mm"), "{err}");
        std::fs::write(&p, "[zoom.default]\npx_per_mm = 3\n").unwrap();
        let err = load(&p).unwrap_err().to_string();
        assert!(
            err.contains("cal.toml")
                && err.contains("missing field")
                && err.contains("px_per_mm_se"),
            "the scale's SE is never assumed: {err}"
        );
        // A positive scale whose millimetre areas are ∞ (tests/fuzz.rs checks every scale it
        // reads with `usable_scale`).
        std::fs::write(&p, "[zoom.default]\npx_per_mm = 5e-324\npx_per_mm_se = 0\n").unwrap();
        let err = load(&p).unwrap_err().to_string();
        assert!(
            err.contains("zoom.default.px_per_mm = 5e-324 is outside"),
            "{err}"
        );
        std::fs::write(&p, "this is = = not toml").unwrap();
        assert!(load(&p).is_err());
        let err = update(&p, "x", entry(1.0)).unwrap_err().to_string();
        assert!(
            err.contains("cal.toml"),
            "a corrupt file is not overwritten: {err}"
        );
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "this is = = not toml");
    }
}
