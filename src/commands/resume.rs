//! `measure --resume`: finish an interrupted run in its own output folder.
//!
//! A run records, before it measures its first frame, the inputs it plans to measure and the
//! parameters that shape every row (run.json), and it saves the rows it has finished at every
//! checkpoint. Resuming reads both back and keeps a saved row only when all of this holds:
//! - the folder's run is unfinished (`complete: false`) and was made with the same parameters,
//!   manifest and calibration file (otherwise the kept rows would mix two settings);
//! - run.json lists the input under the same `file` and path, with a SHA-256 that the file on
//!   disk still has (a photo replaced since is measured again);
//! - measurements.csv holds its row, its overlay exists when overlays are asked for, and its
//!   ImageJ ROI when ROIs are (and the row has an ellipse).
//!
//! Every other planned input is measured again, and what the folder ends with is what a clean
//! run would have written: the same measurements.csv byte for byte, the overlays, the ROIs and
//! the tables. Inputs of the earlier run that are not reused lose their overlay and ROIs (a
//! re-measured one writes them again), so no picture or ROI is left from a frame the CSV no
//! longer describes; `rois/RoiSet.zip` is made again from the rows at the end.

use super::measure::{
    overlay_path, rim_roi_path, roi_path, MEASUREMENTS_FILE, OVERLAY_DIR, ROI_DIR,
};
use super::out_folder;
use crate::batch::{InputFile, RecordedInput, RecordedRun, RunRow, RUN_RECORD_FILE};
use crate::export::WriteError;
use crate::measurement::Measurement;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Parameters that may differ between the interrupted run and its resumption: they change how
/// fast the rows come, not what they say (`out_dir` is the folder being resumed, however it is spelt).
pub const PARAMETERS_FREE_ON_RESUME: [&str; 2] = ["jobs", "out_dir"];

/// The earlier run cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The run finished, and its inputs or decisions have changed since.
    #[error(
        "the run in {} is complete, but {change} since; pass --overwrite to measure again, or \
         choose another --out",
        dir.display()
    )]
    Complete {
        /// The output folder.
        dir: PathBuf,
        /// What changed.
        change: String,
    },
    /// The run was made with other settings.
    #[error(
        "the run in {} was made with a different {what} ({RUN_RECORD_FILE} has {before}, this \
         command gives {now}); resume with the run's own command, or pass --overwrite to start \
         again",
        dir.display()
    )]
    Mismatch {
        /// The output folder.
        dir: PathBuf,
        /// Which setting differs.
        what: String,
        /// Its value in the earlier run.
        before: String,
        /// Its value now.
        now: String,
    },
    /// run.json or measurements.csv is there but cannot be read.
    #[error("cannot resume from {}: {problem}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A file of the earlier run could not be removed.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// What shapes the rows of a run, as run.json records it and as the current command would
/// record it: compared field by field on resume.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The run record's `parameters` object.
    pub parameters: serde_json::Value,
    /// The manifest's SHA-256, if a manifest was given.
    pub manifest_sha256: Option<String>,
    /// The calibration file's SHA-256, if one was given.
    pub calibration_sha256: Option<String>,
    /// The orifice that measured: `version (git commit)`. Another build may measure otherwise.
    pub tool: String,
}

/// What an earlier run leaves for its resumption.
#[derive(Debug)]
pub struct Saved {
    /// Its rows that still hold, by index into the inputs (`None`: measure it).
    pub rows: Vec<Option<RunRow>>,
    /// The run had finished, and every input still has its row: there is nothing to do, and
    /// the folder already holds what a clean run writes (decisions applied).
    pub complete: bool,
}

/// The rows of the interrupted run in `dir` that still hold for `inputs`, after removing the
/// earlier run's temporary files and the overlays of inputs that are not reused.
///
/// A folder without a run record (a run killed before it wrote one) resumes as a fresh run. A
/// complete run (killed, say, after its last write) resumes to itself when nothing has changed:
/// every input still has its row and `decisions_sha256` is the decisions file it applied.
/// `overlays` and `imagej_rois` say whether the run writes those per frame.
pub fn saved_rows(
    dir: &Path,
    inputs: &[InputFile],
    now: &Settings,
    decisions_sha256: Option<&str>,
    overlays: bool,
    imagej_rois: bool,
) -> Result<Saved, ResumeError> {
    let Some(record) = orifice_record(dir)? else {
        return Ok(Saved {
            rows: vec![None; inputs.len()],
            complete: false,
        });
    };
    check_same(dir, &Settings::recorded(&record), now)?;
    let csv_rows = saved_csv_rows(dir)?;
    let wanted = Wanted {
        overlays,
        imagej_rois,
    };
    let rows = rows_that_hold(dir, inputs, &record, &csv_rows, wanted);
    if record.complete {
        let applied = record.decisions.as_ref().and_then(|d| d.sha256.as_deref());
        let change = if rows.iter().any(Option::is_none) || record.inputs.len() != inputs.len() {
            Some("its inputs have changed")
        } else if applied != decisions_sha256 {
            Some("the decisions file has changed")
        } else {
            None
        };
        if let Some(change) = change {
            return Err(ResumeError::Complete {
                dir: dir.to_path_buf(),
                change: change.into(),
            });
        }
        // A run killed while writing its tables or page leaves a temporary file.
        out_folder::remove_temp_files(dir, false)?;
        out_folder::remove_temp_files(&dir.join(ROI_DIR), true)?;
        return Ok(Saved {
            rows,
            complete: true,
        });
    }
    clear_unkept(dir, &record, &rows)?;
    Ok(Saved {
        rows,
        complete: false,
    })
}

/// The orifice run record in `dir`; `None` when there is none (a run killed before it wrote
/// one), an error when it cannot be read or is another program's.
fn orifice_record(dir: &Path) -> Result<Option<RecordedRun>, ResumeError> {
    let record_path = dir.join(RUN_RECORD_FILE);
    match RecordedRun::read(dir) {
        Ok(Some(r)) if r.is_orifice() => Ok(Some(r)),
        Ok(Some(_)) => Err(unreadable(&record_path, "not an orifice run record".into())),
        Ok(None) => Ok(None),
        Err(problem) => Err(unreadable(&record_path, problem.to_string())),
    }
}

impl Settings {
    /// The settings an earlier run recorded.
    fn recorded(record: &RecordedRun) -> Self {
        Settings {
            parameters: record.parameters.clone(),
            manifest_sha256: record.manifest.as_ref().and_then(|m| m.sha256.clone()),
            calibration_sha256: record.calibration.as_ref().and_then(|c| c.sha256.clone()),
            tool: format!("{} ({})", record.version, record.git_commit),
        }
    }
}

/// The rows of the earlier run's measurements.csv by `file` (none when it has no CSV yet).
fn saved_csv_rows(dir: &Path) -> Result<HashMap<String, Measurement>, ResumeError> {
    let csv_path = dir.join(MEASUREMENTS_FILE);
    if std::fs::metadata(&csv_path).is_err() {
        return Ok(HashMap::new());
    }
    Ok(crate::export::read_measurements(&csv_path)
        .map_err(|problem| unreadable(&csv_path, problem.to_string()))?
        .into_iter()
        .map(|r| (r.file.clone(), r))
        .collect())
}

/// Which per-frame files a run writes beside its rows.
#[derive(Debug, Clone, Copy)]
struct Wanted {
    overlays: bool,
    imagej_rois: bool,
}

/// For each input, its saved row if it still holds (see the module's list), else `None`.
fn rows_that_hold(
    dir: &Path,
    inputs: &[InputFile],
    record: &RecordedRun,
    csv_rows: &HashMap<String, Measurement>,
    wanted: Wanted,
) -> Vec<Option<RunRow>> {
    let recorded: HashMap<(&str, &str), &RecordedInput> = record
        .inputs
        .iter()
        .map(|i| ((i.file.as_str(), i.path.as_str()), i))
        .collect();
    let overlay_dir = dir.join(OVERLAY_DIR);
    let roi_dir = dir.join(ROI_DIR);
    inputs
        .iter()
        .map(|input| {
            let path = input.path.display().to_string();
            let rec = recorded.get(&(input.file.as_str(), path.as_str()))?;
            let row = csv_rows.get(&input.file)?;
            let sha = rec.sha256.as_deref()?;
            if wanted.overlays && !overlay_path(&overlay_dir, &input.file).is_file() {
                return None;
            }
            if wanted.imagej_rois
                && row.ellipse().is_some()
                && !roi_path(&roi_dir, &input.file).is_file()
            {
                return None;
            }
            let on_disk = crate::image_io::sha256_of_file(&input.path).ok()?;
            (on_disk == sha).then(|| RunRow {
                row: row.clone(),
                sha256: Some(on_disk),
                calibration_zoom: rec.calibration_zoom.clone(),
            })
        })
        .collect()
}

/// Remove the overlays and ROIs of the earlier run's inputs whose rows are not kept, and the
/// temporary files a killed run leaves.
fn clear_unkept(
    dir: &Path,
    record: &RecordedRun,
    rows: &[Option<RunRow>],
) -> Result<(), ResumeError> {
    let overlay_dir = dir.join(OVERLAY_DIR);
    let roi_dir = dir.join(ROI_DIR);
    let kept: std::collections::HashSet<&str> =
        rows.iter().flatten().map(|r| r.row.file.as_str()).collect();
    for input in record
        .inputs
        .iter()
        .filter(|i| !kept.contains(&i.file.as_str()))
    {
        out_folder::remove_if_there(&overlay_path(&overlay_dir, &input.file))?;
        out_folder::remove_if_there(&roi_path(&roi_dir, &input.file))?;
        out_folder::remove_if_there(&rim_roi_path(&roi_dir, &input.file))?;
    }
    out_folder::remove_temp_files(dir, false)?;
    out_folder::remove_temp_files(&overlay_dir, true)?;
    out_folder::remove_temp_files(&roi_dir, true)?;
    Ok(())
}

fn unreadable(path: &Path, problem: String) -> ResumeError {
    ResumeError::Unreadable {
        path: path.to_path_buf(),
        problem,
    }
}

/// The first setting that differs between the earlier run and now, as an error.
fn check_same(dir: &Path, before: &Settings, now: &Settings) -> Result<(), ResumeError> {
    let mismatch = |what: String, before: String, now: String| ResumeError::Mismatch {
        dir: dir.to_path_buf(),
        what,
        before,
        now,
    };
    let show = |v: Option<&String>| v.map_or("none".to_string(), |s| s.clone());
    if before.tool != now.tool {
        return Err(mismatch(
            "orifice build".into(),
            before.tool.clone(),
            now.tool.clone(),
        ));
    }
    if before.manifest_sha256 != now.manifest_sha256 {
        return Err(mismatch(
            "manifest (SHA-256)".into(),
            show(before.manifest_sha256.as_ref()),
            show(now.manifest_sha256.as_ref()),
        ));
    }
    if before.calibration_sha256 != now.calibration_sha256 {
        return Err(mismatch(
            "calibration file (SHA-256)".into(),
            show(before.calibration_sha256.as_ref()),
            show(now.calibration_sha256.as_ref()),
        ));
    }
    let empty = serde_json::Map::new();
    let a = before.parameters.as_object().unwrap_or(&empty);
    let b = now.parameters.as_object().unwrap_or(&empty);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    for key in keys {
        if PARAMETERS_FREE_ON_RESUME.contains(&key.as_str()) {
            continue;
        }
        let (x, y) = (a.get(key), b.get(key));
        if x != y {
            let show =
                |v: Option<&serde_json::Value>| v.map_or("nothing".into(), |v| v.to_string());
            return Err(mismatch(format!("`{key}`"), show(x), show(y)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn settings(params: serde_json::Value) -> Settings {
        Settings {
            parameters: params,
            manifest_sha256: None,
            calibration_sha256: None,
            tool: "0.1.0 (abc)".into(),
        }
    }

    #[test]
    fn only_the_number_of_jobs_may_change_on_resume() {
        let dir = Path::new("out");
        let a = settings(json!({"jobs": 1, "px_per_mm": 240.0, "overlays": false}));
        let b = settings(json!({"jobs": 8, "px_per_mm": 240.0, "overlays": false}));
        check_same(dir, &a, &b).unwrap();
        let c = settings(json!({"jobs": 1, "px_per_mm": 250.0, "overlays": false}));
        let err = check_same(dir, &a, &c).unwrap_err().to_string();
        assert!(
            err.contains("`px_per_mm` (run.json has 240.0, this command gives 250.0)"),
            "{err}"
        );
        let mut d = a.clone();
        d.manifest_sha256 = Some("abc".into());
        let err = check_same(dir, &a, &d).unwrap_err().to_string();
        assert!(err.contains("manifest (SHA-256)"), "{err}");
    }

    #[test]
    fn a_changed_complete_run_is_not_resumed_and_a_folder_without_a_record_starts_afresh() {
        let dir = tempfile::tempdir().unwrap();
        let now = settings(json!({}));
        let input = InputFile {
            path: dir.path().join("a.png"),
            file: "a.png".into(),
            problem: None,
            velocity_hint: PathBuf::new(),
        };
        let saved = saved_rows(
            dir.path(),
            std::slice::from_ref(&input),
            &now,
            None,
            false,
            false,
        )
        .unwrap();
        assert!(saved.rows[0].is_none() && !saved.complete);
        std::fs::write(
            dir.path().join(RUN_RECORD_FILE),
            r#"{"tool": "orifice", "version": "0.1.0", "git_commit": "abc", "complete": true, "parameters": {},
                "manifest": null, "calibration": null}"#,
        )
        .unwrap();
        // Its one input has no row.
        let err = saved_rows(dir.path(), &[input], &now, None, false, false).unwrap_err();
        assert!(matches!(err, ResumeError::Complete { .. }), "{err}");
        assert!(err.to_string().contains("its inputs have changed"), "{err}");
    }
}
