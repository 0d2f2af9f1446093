//! Accuracy on folders of frames whose truth comes from elsewhere: another generator's frames
//! (`truth.csv` with an ellipse, or an exact `area_px2`) and real crops with annotated outlines
//! (`truth.csv` with the mask's `area_px`). orifice's own `synth` draws the rims it measures
//! best, so every accuracy claim is checked on such folders too (`cargo bench --bench accuracy
//! -- --validation DIR`).
//!
//! A set is a folder with `truth.csv` and the frames it names (relative paths, possibly under
//! `holes/`), and optionally `manifest.csv` with the scale (without one, frames are measured
//! without a scale, so without the needle's size prior). Its kind follows its truth columns:
//! - `area_px2` (exact area, px²) or `r1_px`/`r2_px` (the rim's least-squares ellipse): area
//!   errors as for synthetic frames;
//! - `area_px` (an annotated mask's pixel count): the ratio of the measured area to the mask's,
//!   whose spread shows whether the same edge is found in every crop.

use crate::accuracy::{evaluate, AccuracyReport};
use crate::batch::{measure_image, MeasureConfig};
use crate::calibrate::Scale;
use crate::image_io;
use crate::measurement::{Measurement, Status};
use crate::segment::cracks::{self, Crack};
use crate::Ellipse;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Errors reading a validation set.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// A truth or manifest file could not be read or parsed.
    #[error("{path}: {reason}")]
    Table {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
}

/// One frame of a set, with what is known of it.
#[derive(Debug, Clone)]
struct TruthRow {
    file: String,
    path: PathBuf,
    ellipse: Option<Ellipse>,
    mask_area_px: Option<f64>,
    px_per_mm: Option<f64>,
    /// The true cracks, when the table has a `cracks` column (see [`cracks::decode`]).
    cracks: Option<Vec<Crack>>,
    /// The table's own `crack_span_px`, when given.
    crack_span_px: Option<f64>,
    /// The row's `tier`, when given: which kind of frame it is.
    tier: Option<String>,
}

/// The result of one set.
#[derive(Debug, Clone)]
pub enum SetReport {
    /// Area errors against an exact area or ellipse.
    Frames(AccuracyReport),
    /// Area ratios against annotated masks.
    Masks(MaskReport),
}

/// Measured area over annotated mask area, per crop.
#[derive(Debug, Clone)]
pub struct MaskReport {
    /// Crops in the set.
    pub crops: usize,
    /// Crops measured, `ok` or `review`.
    pub measured: usize,
    /// Of those, crops put to `review`.
    pub review: usize,
    /// Measured crops whose ellipse covers less than half the mask: a region inside the opening.
    pub inside_region: usize,
    /// (file, measured ellipse area / mask area) per measured crop.
    pub ratios: Vec<(String, f64)>,
}

impl MaskReport {
    /// Median of the ratios.
    pub fn median_ratio(&self) -> f64 {
        crate::stats::median(&self.ratios.iter().map(|r| r.1).collect::<Vec<_>>())
    }

    /// Standard deviation of the ratios relative to their median.
    pub fn scatter(&self) -> f64 {
        let v: Vec<f64> = self.ratios.iter().map(|r| r.1).collect();
        if v.len() < 2 {
            return f64::NAN;
        }
        let mean = crate::stats::mean(&v);
        crate::stats::sample_sd(&v, mean) / self.median_ratio()
    }

    /// A short table for people.
    pub fn to_text(&self, title: &str) -> String {
        format!(
            "{title}: {} crops, {} measured ({} of them review), {} a region inside the opening\n\
             area / annotated area: median {:.3}, scatter (SD / median) {:.1} %\n",
            self.crops,
            self.measured,
            self.review,
            self.inside_region,
            self.median_ratio(),
            100.0 * self.scatter()
        )
    }
}

/// The sets under `dir`: every folder (itself included, at most two levels down) that holds a
/// `truth.csv`, in sorted order.
pub fn find_sets(dir: &Path) -> Vec<PathBuf> {
    fn walk(d: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        if d.join("truth.csv").is_file() {
            out.push(d.to_path_buf());
        }
        if depth == 0 {
            return;
        }
        let Ok(entries) = std::fs::read_dir(d) else {
            return;
        };
        let mut subs: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        subs.sort();
        for s in subs {
            walk(&s, depth - 1, out);
        }
    }
    let mut out = Vec::new();
    walk(dir, 3, &mut out);
    out
}

/// Measures every frame of a set with its scale (when the truth or manifest gives one) and
/// compares with its truth. The rows come back too, in truth order.
pub fn evaluate_set(
    dir: &Path,
    cfg: &MeasureConfig,
) -> Result<(SetReport, Vec<Measurement>), ValidationError> {
    let rows = read_truth(dir)?;
    let measured: Vec<Measurement> = rows.iter().map(|t| measure_row(t, cfg)).collect();
    if rows.iter().all(|r| r.mask_area_px.is_some()) {
        return Ok((SetReport::Masks(mask_report(&rows, &measured)), measured));
    }
    let truth: Vec<Measurement> = rows.iter().map(truth_measurement).collect();
    Ok((SetReport::Frames(evaluate(&truth, &measured)), measured))
}

/// A set's frames measured, beside their truth as measurement rows (ellipse, and the crack
/// columns when the table has them), each with its `tier` (empty when not given).
#[derive(Debug, Clone)]
pub struct MeasuredSet {
    /// The truth rows, in the table's order.
    pub truth: Vec<Measurement>,
    /// The measured rows, in the same order.
    pub measured: Vec<Measurement>,
    /// Each row's `tier`.
    pub tiers: Vec<String>,
}

/// Measures every frame of a set as [`evaluate_set`] does, and returns the rows beside their
/// truth: for frames with true cracks (`truth.csv` with a `cracks` column, in the cell format
/// of [`cracks::encode`]), such as `benches/crack_frames.py` makes.
pub fn measure_set(dir: &Path, cfg: &MeasureConfig) -> Result<MeasuredSet, ValidationError> {
    let rows = read_truth(dir)?;
    Ok(MeasuredSet {
        measured: rows.iter().map(|t| measure_row(t, cfg)).collect(),
        truth: rows.iter().map(truth_measurement).collect(),
        tiers: rows
            .iter()
            .map(|t| t.tier.clone().unwrap_or_default())
            .collect(),
    })
}

/// A truth row as a measurement: its ellipse, and its cracks with the table's own span when
/// it gives one.
fn truth_measurement(t: &TruthRow) -> Measurement {
    let mut m = Measurement::empty(&t.file, None, Status::Ok);
    if let Some(e) = t.ellipse {
        m.set_ellipse(&e, None);
        if let Some(cs) = &t.cracks {
            m.set_cracks(&e, cs, None);
            m.crack_span_px = t.crack_span_px.or(m.crack_span_px);
        }
    }
    m
}

fn measure_row(t: &TruthRow, cfg: &MeasureConfig) -> Measurement {
    let grey = std::fs::read(&t.path)
        .map_err(|e| e.to_string())
        .and_then(|bytes| image_io::decode_grey(&bytes, cfg.max_pixels).map_err(|e| e.to_string()));
    match grey {
        Ok(g) => measure_image(&g, &t.file, None, t.px_per_mm.map(Scale::exact), cfg).0,
        Err(e) => Measurement::error(&t.file, None, format!("{}: {e}", t.path.display())),
    }
}

fn mask_report(rows: &[TruthRow], measured: &[Measurement]) -> MaskReport {
    let mut report = MaskReport {
        crops: rows.len(),
        measured: 0,
        review: 0,
        inside_region: 0,
        ratios: Vec::new(),
    };
    for (t, m) in rows.iter().zip(measured) {
        let (Status::Ok | Status::Review, Some(e), Some(mask)) =
            (m.status, m.ellipse(), t.mask_area_px)
        else {
            continue;
        };
        report.measured += 1;
        report.review += usize::from(m.status == Status::Review);
        let ratio = e.area_px2() / mask;
        if ratio < 0.5 {
            report.inside_region += 1;
        }
        report.ratios.push((t.file.clone(), ratio));
    }
    report
}

/// Reads `truth.csv` (and `manifest.csv` for the scale, when present) of a set.
fn read_truth(dir: &Path) -> Result<Vec<TruthRow>, ValidationError> {
    let scales = read_scales(&dir.join("manifest.csv"))?;
    let path = dir.join("truth.csv");
    let table = read_table(&path)?;
    let mut rows = Vec::new();
    for (line, rec) in table.iter().enumerate() {
        let bad = |what: &str| ValidationError::Table {
            path: path.clone(),
            reason: format!("row {}: {what}", line + 2),
        };
        let file = rec.get("file").ok_or_else(|| bad("no `file`"))?.clone();
        let num = |k: &str| rec.get(k).and_then(|v| v.trim().parse::<f64>().ok());
        let ellipse = match (
            num("center_x_px"),
            num("center_y_px"),
            num("r1_px"),
            num("r2_px"),
            num("angle_deg"),
        ) {
            (Some(x), Some(y), Some(a), Some(b), Some(t)) => {
                let e = Ellipse::new(x, y, a, b, t.to_radians());
                // An exact area wins over approximate axes (resampled frames): the axes are
                // scaled together to give it.
                Some(match num("area_px2") {
                    Some(area) => scaled_to_area(&e, area),
                    None => e,
                })
            }
            _ => None,
        };
        let cracks = match rec.get("cracks") {
            None => None,
            Some(cell) => {
                let cs = cracks::decode(cell).map_err(|e| bad(&format!("`cracks`: {e}")))?;
                match num("crack_count") {
                    Some(n) if n != cs.len() as f64 => {
                        return Err(bad(&format!(
                            "`crack_count` is {n} but `cracks` holds {}",
                            cs.len()
                        )))
                    }
                    _ => Some(cs),
                }
            }
        };
        let located = locate(dir, &file).ok_or_else(|| bad(&format!("{file} not found")))?;
        rows.push(TruthRow {
            // Only a manifest sets the scale (and with it the needle's size prior): a truth
            // table's own px_per_mm may belong to objects that are not needle holes.
            px_per_mm: scales.get(&file).copied(),
            mask_area_px: num("area_px"),
            cracks,
            crack_span_px: num("crack_span_px"),
            tier: rec.get("tier").cloned().filter(|t| !t.is_empty()),
            file,
            path: located,
            ellipse,
        });
    }
    Ok(rows)
}

fn scaled_to_area(e: &Ellipse, area_px2: f64) -> Ellipse {
    let k = (area_px2 / e.area_px2()).sqrt();
    Ellipse::new(
        e.center_x_px,
        e.center_y_px,
        e.r1_px * k,
        e.r2_px * k,
        e.angle_rad,
    )
}

/// The frame a truth row names: as given, under `holes/`, or by its file name alone.
fn locate(dir: &Path, file: &str) -> Option<PathBuf> {
    let name = Path::new(file).file_name()?;
    [dir.join(file), dir.join("holes").join(file), dir.join(name)]
        .into_iter()
        .find(|p| p.is_file())
}

fn read_scales(path: &Path) -> Result<HashMap<String, f64>, ValidationError> {
    if !path.is_file() {
        return Ok(HashMap::new());
    }
    Ok(read_table(path)?
        .into_iter()
        .filter_map(|r| Some((r.get("file")?.clone(), r.get("px_per_mm")?.parse().ok()?)))
        .collect())
}

fn read_table(path: &Path) -> Result<Vec<HashMap<String, String>>, ValidationError> {
    let err = |reason: String| ValidationError::Table {
        path: path.to_path_buf(),
        reason,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
    reader
        .deserialize::<HashMap<String, String>>()
        .map(|r| r.map_err(|e| err(e.to_string())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_area_rescales_the_axes_together() {
        let e = Ellipse::new(1.0, 2.0, 20.0, 10.0, 0.5);
        let s = scaled_to_area(&e, 2.0 * e.area_px2());
        assert!((s.area_px2() / e.area_px2() - 2.0).abs() < 1e-12);
        assert!((s.r2_px / s.r1_px - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_missing_truth_file_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = read_truth(dir.path()).unwrap_err().to_string();
        assert!(err.contains("truth.csv"), "{err}");
    }

    #[test]
    fn a_row_naming_a_missing_frame_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("truth.csv"),
            "file,center_x_px,center_y_px,r1_px,r2_px,angle_deg\nnope.png,1,1,5,4,0\n",
        )
        .unwrap();
        let err = read_truth(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("nope.png not found") && err.contains("row 2"),
            "{err}"
        );
    }

    #[test]
    fn crack_truth_is_read_with_its_cells_and_checked_against_its_count() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("holes")).unwrap();
        std::fs::write(dir.path().join("holes/a.png"), b"").unwrap();
        let header = "file,center_x_px,center_y_px,r1_px,r2_px,angle_deg,area_px2,crack_count,\
                      crack_length_px,crack_span_px,cracks,blur_px,tier";
        let write = |row: &str| {
            std::fs::write(dir.path().join("truth.csv"), format!("{header}\n{row}\n")).unwrap()
        };
        write("a.png,50,50,20,10,0,628.3,1,10,41,70 50 80 50 10 2,1.2,cracks");
        let rows = read_truth(dir.path()).unwrap();
        let cs = rows[0].cracks.as_ref().unwrap();
        assert_eq!((cs.len(), cs[0].tip_px), (1, (80.0, 50.0)));
        assert_eq!(rows[0].tier.as_deref(), Some("cracks"));
        let m = truth_measurement(&rows[0]);
        assert_eq!((m.crack_count, m.crack_span_px), (Some(1), Some(41.0)));
        write("a.png,50,50,20,10,0,628.3,2,10,41,70 50 80 50 10 2,1.2,cracks");
        let err = read_truth(dir.path()).unwrap_err().to_string();
        assert!(err.contains("`crack_count` is 2"), "{err}");
        // No crack columns: no crack truth, and no crack columns in the truth row.
        std::fs::write(
            dir.path().join("truth.csv"),
            "file,center_x_px,center_y_px,r1_px,r2_px,angle_deg\na.png,50,50,20,10,0\n",
        )
        .unwrap();
        let rows = read_truth(dir.path()).unwrap();
        assert!(rows[0].cracks.is_none());
        assert_eq!(truth_measurement(&rows[0]).crack_count, None);
    }
}
