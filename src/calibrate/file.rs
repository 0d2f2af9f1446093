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
///
/// # Examples
/// ```
/// use orifice::calibrate::file::{load, update};
///
/// let path = std::env::temp_dir().join(format!("orifice-doc-{}.toml", std::process::id()));
/// std::fs::write(&path, "[zoom.\"2x\"]\npx_per_mm = 773.4\npx_per_mm_se = 0.21\n")?;
/// let mut entry = load(&path)?.entry("2x")?.clone();
/// assert_eq!((entry.px_per_mm, entry.method.as_str()), (773.4, "manual"));
///
/// // Another zoom setting joins the file; the first entry is kept.
/// entry.px_per_mm = 1546.8;
/// update(&path, "4x", entry)?;
/// let file = load(&path)?;
/// assert_eq!(file.entry("2x")?.px_per_mm, 773.4);
/// assert_eq!(file.entry("4x")?.px_per_mm, 1546.8);
/// assert!(file.entry("1x").is_err(), "an unknown zoom names the labels the file has");
/// std::fs::remove_file(&path)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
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
    /// Not UTF-8 text.
    #[error("calibration file {}: not UTF-8 text", path.display())]
    NotText {
        /// The file.
        path: PathBuf,
    },
    /// Not a calibration file's TOML.
    #[error("calibration file {}: {message}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// What is wrong (TOML's own words, naming the key and line).
        message: String,
    },
    /// Well-formed, but an entry's scale cannot be used.
    #[error("calibration file {}: {source}", path.display())]
    Entry {
        /// The file.
        path: PathBuf,
        /// Which entry, and what is wrong with it.
        #[source]
        source: EntryError,
    },
    /// Could not be written.
    #[error(transparent)]
    Write(#[from] crate::export::WriteError),
}

/// An entry of a calibration file whose scale cannot be used; `zoom` is its label.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EntryError {
    /// The scale is zero, negative or not a number.
    #[error("zoom.{zoom}.px_per_mm must be a positive number, got {px_per_mm}")]
    NotPositive {
        /// The entry's label.
        zoom: String,
        /// Its scale.
        px_per_mm: f64,
    },
    /// Positive, but outside [`super::PX_PER_MM_RANGE`].
    #[error("zoom.{zoom}.{source}")]
    OutOfRange {
        /// The entry's label.
        zoom: String,
        /// The scale and the range.
        #[source]
        source: super::ScaleOutOfRange,
    },
    /// The standard error is negative or not a number.
    #[error("zoom.{zoom}.px_per_mm_se must be zero or positive, got {px_per_mm_se}")]
    BadStandardError {
        /// The entry's label.
        zoom: String,
        /// Its standard error.
        px_per_mm_se: f64,
    },
}

/// A zoom label the calibration file has no entry for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "zoom `{zoom}` is not in calibration file {} (it has: {})",
    path.display(),
    if labels.is_empty() { "no entries".to_string() } else { labels.join(", ") }
)]
pub struct UnknownZoom {
    /// The label asked for.
    pub zoom: String,
    /// The file.
    pub path: PathBuf,
    /// The labels it has, in order.
    pub labels: Vec<String>,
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
    /// The entry of a zoom label.
    ///
    /// # Errors
    /// [`UnknownZoom`], naming the label and those the file has.
    pub fn entry(&self, zoom: &str) -> Result<&Calibration, UnknownZoom> {
        self.file.zoom.get(zoom).ok_or_else(|| UnknownZoom {
            zoom: zoom.to_string(),
            path: self.path.clone(),
            labels: self.file.zoom.keys().cloned().collect(),
        })
    }
}

fn validate(file: &CalibrationFile) -> Result<(), EntryError> {
    for (label, c) in &file.zoom {
        let zoom = || label.clone();
        if !(c.px_per_mm.is_finite() && c.px_per_mm > 0.0) {
            return Err(EntryError::NotPositive {
                zoom: zoom(),
                px_per_mm: c.px_per_mm,
            });
        }
        super::check_px_per_mm(c.px_per_mm).map_err(|source| EntryError::OutOfRange {
            zoom: zoom(),
            source,
        })?;
        if !(c.px_per_mm_se.is_finite() && c.px_per_mm_se >= 0.0) {
            return Err(EntryError::BadStandardError {
                zoom: zoom(),
                px_per_mm_se: c.px_per_mm_se,
            });
        }
    }
    Ok(())
}

/// Read a calibration file.
///
/// # Errors
/// [`CalibrationFileError`]: the file cannot be read, is not UTF-8 text or not TOML of this
/// layout, or an entry's scale is not positive, out of [`super::PX_PER_MM_RANGE`] or has a
/// negative or non-finite standard error. Each names the file (and the zoom label).
pub fn load(path: &Path) -> Result<LoadedCalibration, CalibrationFileError> {
    let bytes = std::fs::read(path).map_err(|source| CalibrationFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let path_buf = || path.to_path_buf();
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| CalibrationFileError::NotText { path: path_buf() })?;
    let file: CalibrationFile = toml::from_str(text).map_err(|e| CalibrationFileError::Syntax {
        path: path_buf(),
        message: e.to_string(),
    })?;
    validate(&file).map_err(|source| CalibrationFileError::Entry {
        path: path_buf(),
        source,
    })?;
    Ok(LoadedCalibration {
        path: path.to_path_buf(),
        sha256: crate::image_io::sha256_hex(&bytes),
        file,
    })
}

/// Write or update one zoom entry, keeping the others; the file is rewritten atomically.
///
/// # Errors
/// [`CalibrationFileError`]: an existing file that [`load`] refuses (it is left as it was), or
/// the new file cannot be written.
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
        assert_eq!(err.zoom, "4x");
        assert_eq!(err.labels, ["1x", "2x"]);
        let msg = err.to_string();
        assert!(msg.contains("`4x`") && msg.contains("1x, 2x"), "{msg}");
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
        let err = load(&p).unwrap_err();
        assert!(
            matches!(&err, CalibrationFileError::Entry { source: EntryError::NotPositive { zoom, px_per_mm }, .. }
                if zoom == "default" && *px_per_mm == -3.0),
            "{err:?}"
        );
        let err = err.to_string();
        assert!(err.contains("zoom.default.px_per_mm"), "{err}");
        std::fs::write(&p, "[zoom.default]\npx_per_mm = 3\n").unwrap();
        let err = load(&p).unwrap_err();
        assert!(
            matches!(err, CalibrationFileError::Syntax { .. }),
            "{err:?}"
        );
        let err = err.to_string();
        assert!(
            err.contains("cal.toml")
                && err.contains("missing field")
                && err.contains("px_per_mm_se"),
            "the scale's SE is never assumed: {err}"
        );
        // A positive scale whose millimetre areas are ∞ (tests/fuzz.rs checks every scale it
        // reads with `usable_scale`).
        std::fs::write(&p, "[zoom.default]\npx_per_mm = 5e-324\npx_per_mm_se = 0\n").unwrap();
        let err = load(&p).unwrap_err();
        assert!(
            matches!(
                &err,
                CalibrationFileError::Entry {
                    source: EntryError::OutOfRange { .. },
                    ..
                }
            ),
            "{err:?}"
        );
        let err = err.to_string();
        assert!(
            err.contains("zoom.default.px_per_mm = 5e-324 is outside"),
            "{err}"
        );
        std::fs::write(&p, "this is = = not toml").unwrap();
        assert!(matches!(load(&p), Err(CalibrationFileError::Syntax { .. })));
        std::fs::write(&p, b"[zoom.a]\xff").unwrap();
        assert!(matches!(
            load(&p),
            Err(CalibrationFileError::NotText { .. })
        ));
        std::fs::write(&p, "this is = = not toml").unwrap();
        let err = update(&p, "x", entry(1.0)).unwrap_err().to_string();
        assert!(
            err.contains("cal.toml"),
            "a corrupt file is not overwritten: {err}"
        );
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "this is = = not toml");
    }
}
