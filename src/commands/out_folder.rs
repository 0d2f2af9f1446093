//! One run per output folder: the lock that keeps a second `measure` out of a folder another
//! run is writing, and the removal of a previous run's own files for `measure --overwrite`.
//!
//! A previous run is recognised by its run record ([`batch::holds_orifice_run`]); its files are
//! the fixed outputs of a measure run ([`RUN_FILES`]), the overlays and ImageJ ROIs of the
//! inputs its record lists, its `rois/RoiSet.zip`, and temporary files left by an interrupted
//! atomic write. Nothing else in the folder is
//! touched, so notes a person keeps beside the results survive an overwrite.

use super::measure::{
    overlay_path, rim_roi_path, roi_path, MEASUREMENTS_FILE, OVERLAY_DIR, ROI_DIR, ROI_SET_FILE,
};
use super::table::TABLE_FILES;
use crate::batch::{self, RUN_RECORD_FILE};
use crate::export::{self, WriteError};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};

/// The lock file a running `measure` keeps in its output folder.
pub const LOCK_FILE: &str = ".orifice.lock";

/// The output folder cannot take this run.
#[derive(Debug, thiserror::Error)]
pub enum OutFolderError {
    /// The folder holds an earlier run and `--overwrite` was not given.
    #[error(
        "{} holds a previous orifice run ({RUN_RECORD_FILE}); pass --overwrite to replace it, \
         --resume to finish it if it was interrupted, or choose another --out",
        dir.display()
    )]
    HoldsRun {
        /// The output folder.
        dir: PathBuf,
    },
    /// Another run holds the folder's lock.
    #[error(
        "another orifice run is writing into {} (its lock file {} exists and is held); if no \
         other run is active, delete the lock file",
        lock.parent().unwrap_or(Path::new(".")).display(),
        lock.display()
    )]
    Locked {
        /// The lock file.
        lock: PathBuf,
    },
    /// The folder could not be written to, or a previous run's file could not be removed.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The files every measure run may write at the top of its output folder besides
/// [`RUN_RECORD_FILE`] (which an overwrite removes last, so a folder whose cleaning failed
/// half-way is still recognised as a run).
pub const RUN_FILES: [&str; 6] = [
    MEASUREMENTS_FILE,
    crate::export::CRACKS_FILE,
    TABLE_FILES[0],
    TABLE_FILES[1],
    TABLE_FILES[2],
    super::report::REPORT_FILE,
];

/// The lock on an output folder, held while a run writes into it and released when dropped
/// (on success and on every error path alike).
///
/// The lock is two things at once. The file is created with `create_new`, so of two runs
/// starting together exactly one creates it; creating it is also the test that the folder is
/// writable, before anything is measured. And the open file carries an OS advisory lock
/// ([`File::try_lock`]: `flock` on Unix, `LockFileEx` on Windows), which the OS releases when
/// the process ends however it ends. A run that is killed leaves the file behind, but not the
/// OS lock, so the next run can tell a stale file from a live run: it takes the file over when
/// it can lock it, and refuses when it cannot. On a file system without advisory locks (some
/// network mounts) only `create_new` guards the folder, and a killed run's file must be deleted
/// by hand (the error says so).
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    // Kept open: closing it would release the OS lock.
    _file: File,
}

impl OutputLock {
    /// Take the lock on `dir` (which must exist), writing this process's id into it.
    pub fn acquire(dir: &Path) -> Result<Self, OutFolderError> {
        let path = dir.join(LOCK_FILE);
        let locked = || OutFolderError::Locked { lock: path.clone() };
        let write_error = |source| WriteError {
            path: path.clone(),
            source,
        };
        let mut file = match OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(file) => match file.try_lock() {
                // A run that found the file before this one locked it has taken it over.
                Err(TryLockError::WouldBlock) => return Err(locked()),
                // No advisory locks here: `create_new` alone keeps runs apart.
                Ok(()) | Err(TryLockError::Error(_)) => file,
            },
            Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                // Left by a run: a live one still holds the OS lock, a killed one does not.
                let file = OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(&path)
                    .map_err(|_| locked())?;
                match file.try_lock() {
                    // The holder may have removed the file between our open and our lock; then
                    // the lock is on a file no one else sees, and the folder is not ours.
                    Ok(()) if is_at(&file, &path) => file,
                    _ => return Err(locked()),
                }
            }
            Err(source) => return Err(write_error(source).into()),
        };
        file.set_len(0).map_err(write_error)?;
        writeln!(file, "{}", std::process::id()).map_err(write_error)?;
        Ok(Self { path, _file: file })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked (the file closes after this), so a run waiting on it
        // finds it gone (see `is_at`). A failure leaves a stale file, which the next run
        // takes over.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether the open `file` is still the one at `path`.
#[cfg(unix)]
fn is_at(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Whether the open `file` is still the one at `path` (without inode numbers in std, only
/// whether a file is there).
#[cfg(not(unix))]
fn is_at(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// Refuse `dir` when it holds a previous run, unless `overwrite`; with `overwrite`, remove that
/// run's files first. Call it holding the folder's [`OutputLock`], so a running batch's files
/// are never removed.
pub fn prepare(dir: &Path, overwrite: bool) -> Result<(), OutFolderError> {
    if !batch::holds_orifice_run(dir) {
        return Ok(());
    }
    if !overwrite {
        return Err(OutFolderError::HoldsRun {
            dir: dir.to_path_buf(),
        });
    }
    remove_previous_run(dir)?;
    Ok(())
}

/// Remove the files of the orifice run in `dir`, and only those: [`RUN_FILES`], the overlay and
/// the ImageJ ROIs of every input its run record lists (whether or not the input still exists),
/// `rois/RoiSet.zip`, folders left empty by that, temporary files of interrupted writes, and
/// the run record itself, last.
///
/// An overlay or ROI written by a run that was killed before its record listed that input is
/// not known, and stays.
pub fn remove_previous_run(dir: &Path) -> Result<(), WriteError> {
    let record_path = dir.join(RUN_RECORD_FILE);
    let record = batch::RecordedRun::read(dir)
        .ok()
        .flatten()
        .unwrap_or_default();
    let overlay_dir = dir.join(OVERLAY_DIR);
    let roi_dir = dir.join(ROI_DIR);
    let mut folders = vec![roi_dir.clone()];
    for input in &record.inputs {
        for (file, top) in [
            (overlay_path(&overlay_dir, &input.file), &overlay_dir),
            (roi_path(&roi_dir, &input.file), &roi_dir),
            (rim_roi_path(&roi_dir, &input.file), &roi_dir),
        ] {
            remove_if_there(&file)?;
            folders.extend(
                file.ancestors()
                    .skip(1)
                    .take_while(|a| a.starts_with(top))
                    .map(Path::to_path_buf),
            );
        }
    }
    remove_if_there(&roi_dir.join(ROI_SET_FILE))?;
    remove_temp_files(dir, false)?;
    remove_temp_files(&overlay_dir, true)?;
    remove_temp_files(&roi_dir, true)?;
    // Deepest first, so a folder emptied by removing its subfolders goes too.
    folders.sort_by(|a, b| {
        b.components()
            .count()
            .cmp(&a.components().count())
            .then_with(|| a.cmp(b))
    });
    folders.dedup();
    for folder in folders {
        match std::fs::remove_dir(&folder) {
            Err(e) if !matches!(e.kind(), ErrorKind::NotFound | ErrorKind::DirectoryNotEmpty) => {
                return Err(WriteError {
                    path: folder,
                    source: e,
                });
            }
            _ => {}
        }
    }
    for name in RUN_FILES {
        remove_if_there(&dir.join(name))?;
    }
    remove_if_there(&record_path)
}

pub(crate) fn remove_if_there(path: &Path) -> Result<(), WriteError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != ErrorKind::NotFound => Err(WriteError {
            path: path.to_path_buf(),
            source: e,
        }),
        _ => Ok(()),
    }
}

/// Remove the temporary files [`export::write_atomic`] leaves when interrupted, in `dir` (and
/// its subfolders when `recurse`). Links are not followed.
pub(crate) fn remove_temp_files(dir: &Path, recurse: bool) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: dir.to_path_buf(),
        source,
    };
    let entries = match std::fs::read_dir(dir) {
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(()),
        r => r.map_err(err)?,
    };
    for entry in entries {
        let entry = entry.map_err(err)?;
        let kind = entry.file_type().map_err(err)?;
        if kind.is_dir() && recurse {
            remove_temp_files(&entry.path(), true)?;
        } else if kind.is_file() && export::is_temp_file_name(&entry.file_name()) {
            remove_if_there(&entry.path())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_keeps_a_second_run_out_and_a_stale_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let lock = OutputLock::acquire(dir.path()).unwrap();
        let pid = std::fs::read_to_string(lock.path()).unwrap();
        assert_eq!(pid.trim(), std::process::id().to_string());
        let err = OutputLock::acquire(dir.path()).unwrap_err();
        assert!(
            matches!(&err, OutFolderError::Locked { lock: l } if l == lock.path()),
            "{err}"
        );
        let path = lock.path().to_path_buf();
        drop(lock);
        assert!(!path.exists(), "the lock file goes with the lock");
        // A file without its OS lock was left by a run that was killed.
        std::fs::write(&path, "12345\n").unwrap();
        let lock = OutputLock::acquire(dir.path()).unwrap();
        drop(lock);
        assert!(!path.exists());
    }

    #[test]
    fn only_the_previous_runs_files_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let write = |rel: &str| {
            let p = d.join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, "x").unwrap();
        };
        std::fs::write(
            d.join(RUN_RECORD_FILE),
            r#"{"tool": "orifice", "inputs": [{"file": "v40/a.jpg"}, {"file": "b.png"}]}"#,
        )
        .unwrap();
        for f in RUN_FILES {
            write(f);
        }
        for f in [
            "overlays/v40/a.jpg.png",
            "overlays/b.png.png",
            "overlays/v40/.orifice-x1.tmp",
            ".orifice-x2.tmp",
            "notes.txt",
            "overlays/mine.png",
            "rois/RoiSet.zip",
            "rois/v40/a.jpg.roi",
            "rois/v40/a.jpg-rim.roi",
            "rois/v40/.orifice-x3.tmp",
            "rois/b.png.roi",
        ] {
            write(f);
        }
        prepare(d, true).unwrap();
        let mut left: Vec<String> = walk(d);
        left.sort();
        assert_eq!(left, ["notes.txt", "overlays/mine.png"]);
        assert!(!d.join("overlays/v40").exists(), "the emptied folder goes");
        assert!(
            !d.join("rois").exists(),
            "and so does the emptied ROI folder"
        );
    }

    fn walk(root: &Path) -> Vec<String> {
        let mut found = Vec::new();
        let mut todo = vec![root.to_path_buf()];
        while let Some(dir) = todo.pop() {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    todo.push(p);
                } else {
                    let rel = p.strip_prefix(root).unwrap().to_string_lossy();
                    found.push(rel.replace('\\', "/"));
                }
            }
        }
        found
    }
}
