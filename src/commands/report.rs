//! `orifice report`: (re)build `report.html`, the review page of a run, from the run's own
//! files: `measurements.csv`, `run.json` and `overlays/`. The thumbnails are made again from the
//! photos, read from the paths run.json records (relative ones from the folder the command
//! runs in, as `measure` read them), and only when a photo still has the SHA-256 the run
//! recorded. `measure` calls the same [`write_report`] at the end of a run, with the thumbnails
//! it made while each frame was decoded, so both give the same bytes for the same rows (with
//! the Rust decoder; a run measured with `--backend opencv` decoded its frames with OpenCV,
//! whose JPEG decoding may differ in the last bit, so its rebuilt thumbnails may too).

use super::measure::{overlay_path, MEASUREMENTS_FILE, OVERLAY_DIR, TABLE_ALPHA};
use crate::batch::{holds_orifice_run, RUN_RECORD_FILE};
use crate::export::report::{self, ReportInput, RunInfo, Thumbnail};
use crate::export::{self, WriteError};
use crate::measurement::{Measurement, Status};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The review page in a run's output folder.
pub const REPORT_FILE: &str = "report.html";

/// Typed options of `orifice report`.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// The output folder of a measure run.
    pub out_dir: PathBuf,
}

/// Why a report could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The folder holds no orifice run.
    #[error("{}: not the output folder of an orifice run (no run.json written by orifice)", .0.display())]
    NotARun(PathBuf),
    /// A file of the run is unreadable or malformed.
    #[error("{}: {source}", path.display())]
    Input {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: RunFileError,
    },
    /// The page could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What is wrong with a file of the run.
#[derive(Debug, thiserror::Error)]
pub enum RunFileError {
    /// It cannot be read.
    #[error(transparent)]
    Unreadable(#[from] std::io::Error),
    /// run.json is not a run record.
    #[error(transparent)]
    NotARunRecord(#[from] serde_json::Error),
    /// measurements.csv does not read as orifice's rows.
    #[error(transparent)]
    Measurements(#[from] export::ReadMeasurementsError),
}

/// Why a row's thumbnail could not be made again; the page shows the row without one.
#[derive(Debug, thiserror::Error)]
pub enum ThumbnailError {
    /// run.json lists no input of the row's `file`.
    #[error("not in run.json")]
    NotInRun,
    /// The photo can no longer be read.
    #[error("{0} cannot be read")]
    Unreadable(String),
    /// The photo is not the one the run measured.
    #[error("{0} has changed since the run")]
    Changed(String),
    /// The decoder is not available in this build.
    #[error(transparent)]
    Backend(#[from] crate::backend::BackendError),
    /// The photo does not decode.
    #[error(transparent)]
    Decode(#[from] crate::image_io::ImageIoError),
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct ReportWritten {
    /// The page.
    pub path: PathBuf,
    /// Cards on it.
    pub rows: usize,
    /// Its size (bytes).
    pub bytes: usize,
    /// Photos that could not be read again for their thumbnail.
    pub warnings: Vec<String>,
}

/// Run `orifice report`.
pub fn run(opts: &ReportOptions) -> Result<ReportWritten, ReportError> {
    write_report(&opts.out_dir, HashMap::new())
}

/// Build `report.html` in `dir` from the run's files; `thumbnails` (by `file`) are used as
/// they are, the other rows' are made from their photos (in parallel). `error` rows have no
/// thumbnail.
pub fn write_report(
    dir: &Path,
    mut thumbnails: HashMap<String, Thumbnail>,
) -> Result<ReportWritten, ReportError> {
    if !holds_orifice_run(dir) {
        return Err(ReportError::NotARun(dir.to_path_buf()));
    }
    let (run, rows) = read_run(dir)?;
    let pictured: std::collections::HashSet<&str> = rows
        .iter()
        .filter(|r| r.status != Status::Error)
        .map(|r| r.file.as_str())
        .collect();
    thumbnails.retain(|f, _| pictured.contains(f.as_str()));
    let mut warnings = Vec::new();
    let unreadable = make_missing_thumbnails(&run, &rows, &mut thumbnails);
    if !unreadable.is_empty() {
        warnings.push(unreadable_warning(unreadable));
    }
    let overlays = overlay_links(dir, &rows);
    let table = crate::stats::table(&rows, TABLE_ALPHA, run.review_rows());
    let page = report::html(&ReportInput {
        rows: &rows,
        run: &run,
        table: &table,
        thumbnails: &thumbnails,
        overlays: &overlays,
        warnings: &warnings,
    });
    let path = dir.join(REPORT_FILE);
    export::write_atomic(&path, |w| w.write_all(page.as_bytes()))?;
    Ok(ReportWritten {
        path,
        rows: rows.len(),
        bytes: page.len(),
        warnings,
    })
}

/// The run record and the rows of the run in `dir`.
fn read_run(dir: &Path) -> Result<(RunInfo, Vec<Measurement>), ReportError> {
    let bad = |path: &Path, source: RunFileError| ReportError::Input {
        path: path.to_path_buf(),
        source,
    };
    let run_path = dir.join(RUN_RECORD_FILE);
    let run_bytes = std::fs::read(&run_path).map_err(|e| bad(&run_path, e.into()))?;
    let run = RunInfo::from_json(&run_bytes).map_err(|e| bad(&run_path, e.into()))?;
    let csv_path = dir.join(MEASUREMENTS_FILE);
    let rows = export::read_measurements(&csv_path)
        .map_err(|m| bad(&csv_path, RunFileError::Measurements(m)))?;
    Ok((run, rows))
}

/// Make the thumbnails of the pictured rows that have none, from their photos (in parallel);
/// the rows whose photo could not be used come back as `file (why)`.
fn make_missing_thumbnails(
    run: &RunInfo,
    rows: &[Measurement],
    thumbnails: &mut HashMap<String, Thumbnail>,
) -> Vec<String> {
    let missing: Vec<&Measurement> = rows
        .iter()
        .filter(|r| r.status != Status::Error && !thumbnails.contains_key(&r.file))
        .collect();
    let made: Vec<(String, Result<Thumbnail, ThumbnailError>)> = missing
        .par_iter()
        .map(|r| (r.file.clone(), thumbnail_again(run, &r.file)))
        .collect();
    let mut unreadable = Vec::new();
    for (file, t) in made {
        match t {
            Ok(t) => {
                thumbnails.insert(file, t);
            }
            Err(why) => unreadable.push(format!("{file} ({why})")),
        }
    }
    unreadable
}

/// The warning that names the photos without a thumbnail (the first five of them).
fn unreadable_warning(mut unreadable: Vec<String>) -> String {
    let n = unreadable.len();
    unreadable.truncate(5);
    format!(
        "{n} photo(s) could not be read again for their thumbnail: {}{}",
        unreadable.join("; "),
        if n > 5 { "; …" } else { "" }
    )
}

/// The overlay of each row that has one, as a URL relative to the page.
fn overlay_links(dir: &Path, rows: &[Measurement]) -> HashMap<String, String> {
    let overlay_dir = dir.join(OVERLAY_DIR);
    rows.iter()
        .filter_map(|r| {
            let p = overlay_path(&overlay_dir, &r.file);
            let rel = p.strip_prefix(dir).ok()?;
            p.is_file().then(|| {
                let parts: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                (r.file.clone(), report::url_path(&parts.join("/")))
            })
        })
        .collect()
}

/// A row's thumbnail from its photo, when the photo is still the one the run measured.
fn thumbnail_again(run: &RunInfo, file: &str) -> Result<Thumbnail, ThumbnailError> {
    let input = run
        .record
        .inputs
        .iter()
        .find(|i| i.file == file)
        .ok_or(ThumbnailError::NotInRun)?;
    let max_pixels = run
        .parameters
        .max_pixels
        .unwrap_or(crate::image_io::MAX_PIXELS);
    let backend = crate::backend::BackendKind::Rust
        .backend()
        .map_err(ThumbnailError::Backend)?;
    let (sha, img) = crate::image_io::load_with(Path::new(&input.path), |bytes| {
        backend.decode(bytes, max_pixels)
    });
    if input.sha256.is_some() && sha != input.sha256 {
        return Err(if sha.is_none() {
            ThumbnailError::Unreadable(input.path.clone())
        } else {
            ThumbnailError::Changed(input.path.clone())
        });
    }
    let img = img?;
    Ok(report::thumbnail(&img))
}
