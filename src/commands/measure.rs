//! `orifice measure`: a folder of photos in, `measurements.csv`, `run.json` and overlays out.

use super::out_folder::{self, OutFolderError, OutputLock};
use super::resume::{self, ResumeError, Settings};
use super::table::TABLE_FILES;
use crate::batch::{self, FileOutcome, InputFile, Manifest, MeasureConfig, RunRow};
use crate::build_info;
use crate::decisions::{Applied, Decisions, DecisionsError};
use crate::export::report::Thumbnail;
use crate::export::{self, WriteError};
use crate::imagej_roi::{self, RoiError};
use crate::measurement::{Measurement, Status};
use crate::stats::ReviewRows;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

/// Typed options of a measure run.
#[derive(Debug, Clone)]
pub struct MeasureOptions {
    /// Files and folders to measure.
    pub inputs: Vec<PathBuf>,
    /// Optional manifest CSV.
    pub manifest: Option<PathBuf>,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Worker threads.
    pub jobs: usize,
    /// The per-image configuration.
    pub config: MeasureConfig,
    /// The command line, for the run record.
    pub command_line: Vec<String>,
    /// How often a running batch saves its finished rows (see [`DEFAULT_CHECKPOINT_INTERVAL`]).
    pub checkpoint_interval: Duration,
    /// Whether the Table 3 of the run counts `review` rows (`--include-review`).
    pub review: ReviewRows,
    /// A decisions file applied to the measured rows before measurements.csv and Table 3 are
    /// written (`--decisions`).
    pub decisions: Option<PathBuf>,
    /// Replace a previous run in `out_dir` (`--overwrite`): its files are removed first (see
    /// [`out_folder::remove_previous_run`]). Without it such a folder is refused.
    pub overwrite: bool,
    /// Finish the interrupted run in `out_dir` (`--resume`): keep its saved rows that still
    /// hold and measure the rest (see [`resume`]).
    pub resume: bool,
    /// Set by an interrupt (SIGINT, SIGTERM): no further frame is started, the finished ones
    /// are saved with `complete: false`, and the run ends with [`MeasureError::Interrupted`].
    pub stop: Arc<AtomicBool>,
    /// Write the ellipses as ImageJ ROIs (`--imagej-rois`): one `.roi` per frame with an
    /// ellipse under [`ROI_DIR`], mirroring the inputs, and [`ROI_SET_FILE`] with them all.
    pub imagej_rois: Option<RoiOutput>,
    /// A person's ImageJ ROIs (`--rois`: a RoiSet.zip, a folder of `.roi` files or one
    /// `.roi`): a frame with an ROI of its `file`'s name is measured from it (see
    /// [`manual_ellipses`]).
    pub manual_rois: Option<PathBuf>,
}

/// Which ImageJ ROIs a run writes for each frame with an ellipse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RoiOutput {
    /// The ellipse, as ImageJ's rotated ellipse (`EllipseRoi`), named after the frame's `file`.
    Ellipse,
    /// The ellipse, and the accepted rim points as a polygon named `<file>-rim`.
    Rim,
}

/// The folder under the output folder that holds the ImageJ ROIs.
pub const ROI_DIR: &str = "rois";

/// The ROI Manager's zip of every frame's ROIs, in [`ROI_DIR`].
pub const ROI_SET_FILE: &str = crate::imagej_roi::ROI_SET_FILE;

/// What the rim polygon of a frame is called: its `file` and this.
pub const RIM_ROI_SUFFIX: &str = "-rim";

/// The measurement table a run writes into its output folder.
pub const MEASUREMENTS_FILE: &str = "measurements.csv";

/// The folder under the output folder that holds the overlays.
pub const OVERLAY_DIR: &str = "overlays";

/// A long batch saves what it has this often (with `complete: false` in run.json), so an
/// interrupted run keeps its finished rows.
pub const DEFAULT_CHECKPOINT_INTERVAL: Duration = Duration::from_secs(5);

/// Something the caller shows while the batch runs (a progress bar on a terminal, or nothing).
pub trait Progress: Sync {
    /// The batch has `total` files.
    fn start(&self, total: usize);
    /// One more file is done.
    fn advance(&self, row: &Measurement);
    /// The batch is over.
    fn finish(&self);
}

/// A progress sink that shows nothing.
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _: usize) {}
    fn advance(&self, _: &Measurement) {}
    fn finish(&self) {}
}

/// A measure run that could not start or could not save its results.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    /// Bad manifest or input argument.
    #[error(transparent)]
    Config(#[from] batch::ConfigError),
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The output folder holds a previous run, another run is writing into it, or it cannot be
    /// written to (found before anything is measured).
    #[error(transparent)]
    OutFolder(#[from] OutFolderError),
    /// Nothing to measure.
    #[error("no images found in {0}")]
    NothingToMeasure(String),
    /// `--resume` found a run it cannot finish.
    #[error(transparent)]
    Resume(#[from] ResumeError),
    /// The run was interrupted: the finished rows are saved, marked incomplete.
    #[error(
        "interrupted: {saved} of {planned} frame(s) are measured and saved in {} (run.json has \
         complete: false, and no table was written); run the same command with --resume to \
         measure the other {}",
        out_dir.display(),
        planned - saved
    )]
    Interrupted {
        /// Frames with a saved row.
        saved: usize,
        /// Frames the run planned.
        planned: usize,
        /// The output folder.
        out_dir: PathBuf,
    },
    /// The review page could not be written.
    #[error(transparent)]
    Report(#[from] super::report::ReportError),
    /// The `--rois` file could not be read.
    #[error(transparent)]
    RoiFile(#[from] imagej_roi::RoiFileError),
    /// An ROI of `--rois` is named after no frame of the batch.
    #[error(
        "{}: the ROI `{name}` names no frame of this batch (an ROI is named after its frame's \
         `file`, as in measurements.csv)",
        path.display()
    )]
    RoiMatchesNoFrame {
        /// The ROI's name.
        name: String,
        /// The `--rois` file or folder.
        path: PathBuf,
    },
    /// Two ROIs of `--rois` name the same frame.
    #[error("{}: two ROIs name the frame `{name}`", path.display())]
    DuplicateRoi {
        /// The frame's `file`.
        name: String,
        /// The `--rois` file or folder.
        path: PathBuf,
    },
    /// An outline ROI of `--rois` gives no ellipse.
    #[error("{}: the ROI `{name}`: {source}", path.display())]
    RoiFit {
        /// The ROI's name.
        name: String,
        /// The `--rois` file or folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::ellipse::FitError,
    },
    /// A frame's ImageJ ROI could not be made or read back.
    #[error("{}: {source}", path.display())]
    Roi {
        /// The ROI file.
        path: PathBuf,
        /// Why.
        #[source]
        source: RoiError,
    },
    /// The decisions file is malformed or names a file that is not in the batch (found before
    /// anything is measured or written).
    #[error(transparent)]
    Decisions(#[from] DecisionsError),
    /// A decision does not fit a row as it was measured (an `accept` of a row that came out
    /// `no_hole` or `error`). The measuring is not thrown away: measurements.csv and run.json
    /// hold the rows as measured, without any decision, and no table is written.
    #[error(
        "{source}; {} holds the rows as measured, without the decisions, and no table was \
         written (correct the decisions file and run `orifice table {} --decisions FILE`)",
        csv_path.display(),
        csv_path.display()
    )]
    DecisionsDoNotFit {
        /// Why the decisions do not fit.
        source: DecisionsError,
        /// The measurements.csv written without them.
        csv_path: PathBuf,
    },
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct MeasureReport {
    /// Every row, in output order.
    pub rows: Vec<Measurement>,
    /// Warnings met on the way (skipped files, missing scale).
    pub warnings: Vec<String>,
    /// Wall time of the measuring.
    pub elapsed: Duration,
    /// Where `measurements.csv` went.
    pub csv_path: PathBuf,
    /// Where `run.json` went.
    pub run_json_path: PathBuf,
    /// The Markdown Table 3, when rows had velocities (also written as table.md, .csv, .json).
    pub table_markdown: Option<String>,
    /// Whether Table 3 counted `review` rows.
    pub review: ReviewRows,
    /// The decisions file applied, and what it changed.
    pub decisions: Option<(PathBuf, Applied)>,
    /// Where the review page went (none with `--no-report`).
    pub report_html: Option<PathBuf>,
}

impl MeasureReport {
    /// Rows with each status.
    pub fn count(&self, status: Status) -> usize {
        self.rows.iter().filter(|r| r.status == status).count()
    }
}

#[derive(Serialize)]
struct RunRecord<'a> {
    tool: &'static str,
    version: &'static str,
    git_commit: &'static str,
    command_line: &'a [String],
    /// False while a batch is still running (a checkpoint) or was interrupted.
    complete: bool,
    started_utc: String,
    finished_utc: Option<String>,
    elapsed_s: f64,
    parameters: Parameters,
    manifest: Option<FileRecord>,
    /// The decisions applied to the rows (null while running, and when none were).
    decisions: Option<FileRecord>,
    calibration: Option<CalibrationRecord>,
    counts: BTreeMap<String, usize>,
    /// What the run warned about so far that its rows do not show: folders skipped, the
    /// resume, overlays that could not be written.
    warnings: &'a [String],
    /// Every input the run set out to measure, written before the first frame: what
    /// `--resume` measures when the run is cut short.
    planned: Vec<PlannedInput<'a>>,
    /// The inputs measured so far, with their outcome.
    inputs: Vec<InputRecord<'a>>,
}

#[derive(Serialize)]
struct PlannedInput<'a> {
    file: &'a str,
    path: String,
}

#[derive(Serialize)]
pub(crate) struct Parameters {
    inputs: Vec<String>,
    out_dir: String,
    px_per_mm: Option<f64>,
    velocity_mm_s: Option<f64>,
    needle_diameter_mm: f64,
    expected_hole_radius_fraction_of_needle: f64,
    polarity: String,
    roi: Option<crate::rect::Rect>,
    /// The calibration entry given with --zoom.
    zoom: Option<String>,
    max_pixels: u64,
    overlays: bool,
    jobs: usize,
    /// Holes with a larger relative area SE (%) are put to `review`.
    max_area_se_pct: f64,
    /// Whether the crack search ran (`--no-cracks` turns it off).
    cracks: bool,
    /// Its settings.
    crack_options: crate::segment::CrackOptions,
    /// Who decoded and measured the frames (`rust` or `opencv`).
    backend: crate::backend::BackendKind,
    /// The OpenCV library's version, when it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    opencv_version: Option<String>,
    /// The ImageJ ROIs written (`--imagej-rois`), when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    imagej_rois: Option<RoiOutput>,
    /// The person's ROIs the frames they name were measured from (`--rois`), with the
    /// SHA-256 of the file (of a folder: of its `.roi` files' paths and hashes).
    #[serde(skip_serializing_if = "Option::is_none")]
    rois: Option<FileRecord>,
}

#[derive(Serialize, Clone)]
struct CalibrationRecord {
    path: String,
    sha256: String,
    zoom: Option<String>,
    /// The entries the file had when the run read it.
    entries: BTreeMap<String, crate::calibrate::Calibration>,
}

#[derive(Serialize, Clone)]
struct FileRecord {
    path: String,
    sha256: Option<String>,
}

/// The CSV files beside the images that shaped a run's rows, as run.json records them.
#[derive(Clone)]
struct SideFiles {
    manifest: Option<FileRecord>,
    decisions: Option<FileRecord>,
    /// The `--rois` file, hashed once per run (recorded among the parameters, so that
    /// `--resume` compares it with them).
    rois: Option<FileRecord>,
}

#[derive(Serialize)]
struct InputRecord<'a> {
    file: &'a str,
    path: String,
    sha256: Option<&'a str>,
    status: Status,
    px_per_mm: Option<f64>,
    /// The calibration entry the scale came from (null: manifest or --scale).
    #[serde(skip_serializing_if = "Option::is_none")]
    calibration_zoom: Option<&'a str>,
}

/// Significance level of the trend test in the tables a measure run writes.
pub const TABLE_ALPHA: f64 = 0.05;

/// Every status, in the order the summary lists them.
const STATUSES: [Status; 5] = [
    Status::Ok,
    Status::Review,
    Status::NoHole,
    Status::Rejected,
    Status::Error,
];

/// Rows of each status other than `ok` that the summary names; the rest are counted.
pub const SUMMARY_ROWS_PER_STATUS: usize = 8;

fn utc(t: SystemTime) -> String {
    humantime::format_rfc3339_millis(t).to_string()
}

/// Run the batch and write its outputs.
///
/// The steps: `plan` the inputs, take the output folder, start from the rows `--resume`
/// keeps (or none), `measure_missing` frames, then `finish` (decisions, the final record,
/// tables and the review page).
pub fn run(opts: &MeasureOptions, progress: &dyn Progress) -> Result<MeasureReport, MeasureError> {
    let started = SystemTime::now();
    let mut plan = plan(opts)?;
    // Fail on an unwritable output folder before spending minutes measuring: creating the lock
    // file is the test write. The lock is held until this function returns, on every path.
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| WriteError {
        path: opts.out_dir.clone(),
        source,
    })?;
    let _lock = OutputLock::acquire(&opts.out_dir)?;
    // Checkpoints and a run whose decisions do not fit hold the rows as measured.
    let undecided = SideFiles::undecided(opts);
    let saved = match starting_rows(opts, &mut plan, &undecided)? {
        Start::Complete(rows) => {
            let csv_path = opts.out_dir.join(MEASUREMENTS_FILE);
            let run_json_path = opts.out_dir.join(batch::RUN_RECORD_FILE);
            return already_complete(opts, rows, plan.warnings, csv_path, run_json_path);
        }
        Start::Rows(rows) => rows,
    };
    let outputs = Outputs::new(opts, &plan.inputs, started);
    // The plan and the CSV header are on disk before the first frame, so a run killed at
    // any point leaves a folder that `--resume` understands.
    outputs.save(&saved, false, &undecided, &plan.warnings)?;
    let measured = measure_missing(opts, &plan, &outputs, saved, &undecided, progress)?;
    finish(opts, &plan, &outputs, measured, undecided)
}

/// What a run measures: the inputs found (and the manifest's), the manifest and decisions that
/// apply to them, the per-image configuration, and the warnings so far.
struct Plan {
    manifest: Option<Manifest>,
    decisions: Option<Decisions>,
    inputs: Vec<InputFile>,
    warnings: Vec<String>,
    config: MeasureConfig,
}

/// Read the manifest, the decisions and the `--rois`, and find the inputs: everything that can
/// fail before the output folder is touched.
fn plan(opts: &MeasureOptions) -> Result<Plan, MeasureError> {
    let manifest: Option<Manifest> = opts
        .manifest
        .as_deref()
        .map(batch::read_manifest)
        .transpose()?;
    let decisions: Option<Decisions> =
        opts.decisions.as_deref().map(Decisions::read).transpose()?;
    let (mut inputs, warnings): (Vec<InputFile>, Vec<String>) =
        batch::discover(&opts.inputs, std::slice::from_ref(&opts.out_dir))?;
    if let Some(m) = &manifest {
        batch::apply_manifest(&mut inputs, m, opts.inputs.is_empty());
    }
    if inputs.is_empty() {
        let what = if opts.inputs.is_empty() {
            "the manifest".to_string()
        } else {
            opts.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(MeasureError::NothingToMeasure(what));
    }
    if let Some(d) = &decisions {
        d.check_files(inputs.iter().map(|i| i.file.as_str()))?;
    }
    let mut config = opts.config.clone();
    if let Some(path) = &opts.manual_rois {
        config.manual = manual_ellipses(path, &inputs)?;
    }
    Ok(Plan {
        manifest,
        decisions,
        inputs,
        warnings,
        config,
    })
}

impl SideFiles {
    /// The manifest and `--rois` of the run, hashed; no decisions (they are recorded only once
    /// they are applied).
    fn undecided(opts: &MeasureOptions) -> Self {
        SideFiles {
            manifest: opts.manifest.as_ref().map(|p| FileRecord {
                path: p.display().to_string(),
                sha256: crate::image_io::sha256_of_file(p).ok(),
            }),
            decisions: None,
            rois: opts.manual_rois.as_ref().map(|p| FileRecord {
                path: p.display().to_string(),
                sha256: rois_sha256(p).ok(),
            }),
        }
    }
}

/// The rows a run starts from, one slot per input.
enum Start {
    /// `--resume` found the run complete and unchanged: nothing to measure.
    Complete(Vec<Option<RunRow>>),
    /// The rows kept (all `None` for a new run); the rest are measured.
    Rows(Vec<Option<RunRow>>),
}

/// With `--resume`, the rows of the interrupted run that still hold (a warning says how many);
/// else an empty slot per input, after clearing the folder of a previous run as `--overwrite`
/// allows.
fn starting_rows(
    opts: &MeasureOptions,
    plan: &mut Plan,
    files: &SideFiles,
) -> Result<Start, MeasureError> {
    let inputs = &plan.inputs;
    if !opts.resume {
        out_folder::prepare(&opts.out_dir, opts.overwrite)?;
        return Ok(Start::Rows(vec![None; inputs.len()]));
    }
    let now = Settings {
        parameters: serde_json::to_value(parameters(opts, files.rois.clone()))
            .expect("parameters serialise"),
        manifest_sha256: files.manifest.as_ref().and_then(|m| m.sha256.clone()),
        calibration_sha256: opts.config.calibration.as_ref().map(|c| c.sha256.clone()),
        tool: build_info::tool(),
    };
    let decisions_sha256 = plan.decisions.as_ref().map(|d| d.sha256.as_str());
    let saved = resume::saved_rows(
        &opts.out_dir,
        inputs,
        &now,
        decisions_sha256,
        opts.config.overlays,
        opts.imagej_rois.is_some(),
    )?;
    if saved.complete {
        return Ok(Start::Complete(saved.rows));
    }
    let kept = saved.rows.iter().flatten().count();
    plan.warnings.push(format!(
        "resumed {}: {kept} of {} frame(s) kept from the interrupted run, {} measured now",
        opts.out_dir.display(),
        inputs.len(),
        inputs.len() - kept
    ));
    Ok(Start::Rows(saved.rows))
}

/// Where a run saves its rows and its record, and since when it runs: what every save needs.
struct Outputs<'a> {
    opts: &'a MeasureOptions,
    inputs: &'a [InputFile],
    csv_path: PathBuf,
    run_json_path: PathBuf,
    started: SystemTime,
    clock: Instant,
}

impl<'a> Outputs<'a> {
    fn new(opts: &'a MeasureOptions, inputs: &'a [InputFile], started: SystemTime) -> Self {
        Outputs {
            opts,
            inputs,
            csv_path: opts.out_dir.join(MEASUREMENTS_FILE),
            run_json_path: opts.out_dir.join(batch::RUN_RECORD_FILE),
            started,
            clock: Instant::now(),
        }
    }

    /// Write measurements.csv with the finished rows and run.json with the whole plan, each
    /// replaced atomically.
    fn save(
        &self,
        results: &[Option<RunRow>],
        complete: bool,
        files: &SideFiles,
        warnings: &[String],
    ) -> Result<(), WriteError> {
        let rows: Vec<Measurement> = results.iter().flatten().map(|r| r.row.clone()).collect();
        export::write_measurements(&self.csv_path, &rows)?;
        let record = run_record(
            self.opts,
            self.inputs,
            results,
            complete,
            (self.started, self.clock.elapsed()),
            files.clone(),
            warnings,
        );
        let json = serde_json::to_vec_pretty(&record).expect("the run record serialises");
        export::write_atomic(&self.run_json_path, |w| {
            w.write_all(&json)?;
            w.write_all(b"\n")
        })
    }
}

/// What the batch left: a row per input (`None` where an interrupt stopped it), the warnings
/// of the run so far, and the thumbnails made while decoding.
struct Measured {
    results: Vec<Option<RunRow>>,
    warnings: Vec<String>,
    thumbnails: HashMap<String, Thumbnail>,
}

/// Measure the inputs that have no row in `saved`, writing each frame's overlay and ROIs as it
/// finishes and saving the rows every [`MeasureOptions::checkpoint_interval`].
fn measure_missing(
    opts: &MeasureOptions,
    plan: &Plan,
    outputs: &Outputs,
    saved: Vec<Option<RunRow>>,
    undecided: &SideFiles,
    progress: &dyn Progress,
) -> Result<Measured, MeasureError> {
    let todo: Vec<usize> = (0..plan.inputs.len())
        .filter(|&i| saved[i].is_none())
        .collect();
    let todo_inputs: Vec<InputFile> = todo.iter().map(|&i| plan.inputs[i].clone()).collect();
    let sink = FrameSink {
        opts,
        outputs,
        undecided,
        warnings: &plan.warnings,
        todo,
        overlay_dir: opts.out_dir.join(OVERLAY_DIR),
        roi_dir: opts.out_dir.join(ROI_DIR),
        checkpoint: Mutex::new((saved, Instant::now())),
        checkpoint_error: Mutex::new(None),
        side_errors: Mutex::new(Vec::new()),
        thumbnails: Mutex::new(HashMap::new()),
        progress,
    };
    progress.start(sink.todo.len());
    batch::run(
        &todo_inputs,
        plan.manifest.as_ref(),
        &plan.config,
        opts.jobs,
        &opts.stop,
        &|i, out| sink.frame_done(i, out),
    );
    progress.finish();
    if let Some(e) = sink.checkpoint_error.into_inner().expect("not poisoned") {
        return Err(e.into());
    }
    let mut warnings = plan.warnings.clone();
    warnings.extend(sink.side_errors.into_inner().expect("not poisoned"));
    Ok(Measured {
        results: sink.checkpoint.into_inner().expect("not poisoned").0,
        warnings,
        thumbnails: sink.thumbnails.into_inner().expect("not poisoned"),
    })
}

/// What the batch's workers share while frames finish: the rows so far (with the time of the
/// last save), and what went wrong beside the rows.
struct FrameSink<'a> {
    opts: &'a MeasureOptions,
    outputs: &'a Outputs<'a>,
    undecided: &'a SideFiles,
    warnings: &'a [String],
    /// The index in the plan of each input the batch measures.
    todo: Vec<usize>,
    overlay_dir: PathBuf,
    roi_dir: PathBuf,
    checkpoint: Mutex<(Vec<Option<RunRow>>, Instant)>,
    /// The first checkpoint that could not be saved: it ends the run once the batch is over.
    checkpoint_error: Mutex<Option<WriteError>>,
    /// Overlays and ROIs that could not be written: warnings, as the rows themselves are measured.
    side_errors: Mutex<Vec<String>>,
    thumbnails: Mutex<HashMap<String, Thumbnail>>,
    progress: &'a dyn Progress,
}

impl FrameSink<'_> {
    /// Frame `i` of the batch is measured: write its pictures, keep its row, save if a
    /// checkpoint is due.
    fn frame_done(&self, i: usize, out: &FileOutcome) {
        self.write_pictures(out);
        if let Some(t) = &out.thumbnail {
            let mut thumbs = self.thumbnails.lock().expect("not poisoned");
            thumbs.insert(out.recorded.row.file.clone(), t.clone());
        }
        let mut cp = self.checkpoint.lock().expect("not poisoned");
        cp.0[self.todo[i]] = Some(out.recorded.clone());
        if cp.1.elapsed() >= self.opts.checkpoint_interval {
            if let Err(e) = self
                .outputs
                .save(&cp.0, false, self.undecided, self.warnings)
            {
                self.checkpoint_error
                    .lock()
                    .expect("not poisoned")
                    .get_or_insert(e);
            }
            cp.1 = Instant::now();
        }
        drop(cp);
        self.progress.advance(&out.recorded.row);
    }

    /// The frame's overlay and ImageJ ROIs, when asked for.
    fn write_pictures(&self, out: &FileOutcome) {
        let mut failed = Vec::new();
        if let Some(img) = &out.overlay {
            let path = overlay_path(&self.overlay_dir, &out.recorded.row.file);
            if let Err(e) = write_png(&path, img) {
                failed.push(e.to_string());
            }
        }
        if let Some(what) = self.opts.imagej_rois {
            if let Err(e) = write_frame_rois(&self.roi_dir, out, what) {
                failed.push(e.to_string());
            }
        }
        if !failed.is_empty() {
            let mut errors = self.side_errors.lock().expect("not poisoned");
            errors.extend(failed);
        }
    }
}

/// After the batch: an interrupted run saves what it has and stops; a whole one applies the
/// decisions, saves its complete record, and writes the tables and the review page.
fn finish(
    opts: &MeasureOptions,
    plan: &Plan,
    outputs: &Outputs,
    measured: Measured,
    undecided: SideFiles,
) -> Result<MeasureReport, MeasureError> {
    let Measured {
        mut results,
        mut warnings,
        thumbnails,
    } = measured;
    let saved_count = results.iter().flatten().count();
    if saved_count < results.len() {
        // Only an interrupt leaves a frame unmeasured.
        outputs.save(&results, false, &undecided, &warnings)?;
        return Err(MeasureError::Interrupted {
            saved: saved_count,
            planned: results.len(),
            out_dir: opts.out_dir.clone(),
        });
    }
    let elapsed = outputs.clock.elapsed();
    let mut applied = None;
    let mut files = undecided.clone();
    if let Some(d) = &plan.decisions {
        match d.apply(results.iter_mut().flatten().map(|r| &mut r.row)) {
            Ok(a) => {
                applied = Some((d.path.clone(), a));
                files.decisions = Some(FileRecord {
                    path: d.path.display().to_string(),
                    sha256: Some(d.sha256.clone()),
                });
            }
            Err(source) => {
                outputs.save(&results, true, &undecided, &warnings)?;
                let csv_path = outputs.csv_path.clone();
                return Err(MeasureError::DecisionsDoNotFit { source, csv_path });
            }
        }
    }
    outputs.save(&results, true, &files, &warnings)?;
    let rows: Vec<Measurement> = results.into_iter().flatten().map(|r| r.row).collect();
    let no_scale = rows
        .iter()
        .filter(|r| r.status != Status::Error && r.px_per_mm.is_none())
        .count();
    if no_scale > 0 {
        warnings.push(format!(
            "{no_scale} image(s) have no scale: the mm columns are empty (give --scale or a manifest px_per_mm column)"
        ));
    }
    let (table_markdown, report_html) = write_derived(opts, &rows, thumbnails, &mut warnings)?;
    Ok(MeasureReport {
        rows,
        warnings,
        elapsed,
        csv_path: outputs.csv_path.clone(),
        run_json_path: outputs.run_json_path.clone(),
        table_markdown,
        review: opts.review,
        decisions: applied,
        report_html,
    })
}

/// Table 3 and the review page, written after run.json is complete: both are made from the
/// rows alone, so a resume that finds one missing (a run killed while writing them) makes them
/// again. `thumbnails` are those made while measuring; the page makes the others from the photos.
fn write_derived(
    opts: &MeasureOptions,
    rows: &[Measurement],
    thumbnails: HashMap<String, Thumbnail>,
    warnings: &mut Vec<String>,
) -> Result<(Option<String>, Option<PathBuf>), MeasureError> {
    let with_velocity = has_table(rows);
    let table_markdown = if with_velocity {
        Some(super::table::write_tables(
            &opts.out_dir,
            rows,
            TABLE_ALPHA,
            opts.review,
        )?)
    } else {
        None
    };
    if opts.imagej_rois.is_some() {
        write_roi_set(&opts.out_dir.join(ROI_DIR), rows)?;
    }
    if opts.config.cracks {
        write_cracks(&opts.out_dir, rows, warnings)?;
    }
    let mut report_html = None;
    if opts.config.report {
        let written = super::report::write_report(&opts.out_dir, thumbnails)?;
        warnings.extend(written.warnings);
        report_html = Some(written.path);
    }
    Ok((table_markdown, report_html))
}

/// `cracks.csv`: every crack of the rows, one per line. A row whose cell does not read (only a
/// hand-edited file could have one) is a warning, not a lost run.
fn write_cracks(
    out_dir: &std::path::Path,
    rows: &[Measurement],
    warnings: &mut Vec<String>,
) -> Result<(), MeasureError> {
    match crate::export::cracks_csv(rows) {
        Ok(bytes) => {
            let path = out_dir.join(crate::export::CRACKS_FILE);
            crate::export::write_atomic(&path, |w| std::io::Write::write_all(w, &bytes))?;
        }
        Err(e) => warnings.push(format!("cracks.csv not written: {e}")),
    }
    Ok(())
}

/// Whether the rows make a Table 3: a measured row with a velocity. A table is written also
/// when only review rows have velocities: it lists them as left out.
fn has_table(rows: &[Measurement]) -> bool {
    rows.iter()
        .any(|r| matches!(r.status, Status::Ok | Status::Review) && r.velocity_mm_s.is_some())
}

/// Whether the folder of a complete run lacks one of the files [`write_derived`] makes.
fn derived_missing(opts: &MeasureOptions, rows: &[Measurement]) -> bool {
    let with_velocity = has_table(rows);
    let tables_missing = with_velocity
        && TABLE_FILES
            .iter()
            .any(|name| !opts.out_dir.join(name).is_file());
    let report_missing =
        opts.config.report && !opts.out_dir.join(super::report::REPORT_FILE).is_file();
    let rois_missing =
        opts.imagej_rois.is_some() && !opts.out_dir.join(ROI_DIR).join(ROI_SET_FILE).is_file();
    let cracks_missing =
        opts.config.cracks && !opts.out_dir.join(crate::export::CRACKS_FILE).is_file();
    tables_missing || report_missing || rois_missing || cracks_missing
}

/// The report of a `--resume` that found its run complete and unchanged: the folder already
/// holds what this run would write, and nothing is touched, except that a table or page
/// missing because the run was killed while writing it is written again.
fn already_complete(
    opts: &MeasureOptions,
    rows: Vec<Option<RunRow>>,
    mut warnings: Vec<String>,
    csv_path: PathBuf,
    run_json_path: PathBuf,
) -> Result<MeasureReport, MeasureError> {
    let rows: Vec<Measurement> = rows.into_iter().flatten().map(|r| r.row).collect();
    let (table_markdown, report_html) = if derived_missing(opts, &rows) {
        warnings.push(format!(
            "resumed {}: the run is complete and its inputs are unchanged; its tables and review page were written again",
            opts.out_dir.display()
        ));
        write_derived(opts, &rows, Default::default(), &mut warnings)?
    } else {
        warnings.push(format!(
            "resumed {}: the run is complete and its inputs are unchanged, so nothing was measured",
            opts.out_dir.display()
        ));
        (
            std::fs::read_to_string(opts.out_dir.join(TABLE_FILES[0])).ok(),
            Some(opts.out_dir.join(super::report::REPORT_FILE))
                .filter(|p| opts.config.report && p.is_file()),
        )
    };
    Ok(MeasureReport {
        rows,
        warnings,
        elapsed: Duration::ZERO,
        csv_path,
        run_json_path,
        table_markdown,
        review: opts.review,
        decisions: None,
        report_html,
    })
}

/// The ellipses of a person's ROIs at `path` (see [`imagej_roi::read_rois`]), by the frame each
/// names: an ellipse or oval ROI as it is, an outline by the geometric fit. Every ROI must name
/// a frame of `inputs`, once; an ROI named `<file>-rim` after a frame is skipped (the rim
/// outline `--imagej-rois rim` wrote, handed back with the ellipses).
pub fn manual_ellipses(
    path: &Path,
    inputs: &[InputFile],
) -> Result<HashMap<String, batch::ManualEllipse>, MeasureError> {
    let files: std::collections::HashSet<&str> = inputs.iter().map(|i| i.file.as_str()).collect();
    let mut manual = HashMap::new();
    for roi in imagej_roi::read_rois(path)? {
        let name = roi.name.clone().unwrap_or_default();
        if !files.contains(name.as_str()) {
            let rim_of_a_frame = name
                .strip_suffix(RIM_ROI_SUFFIX)
                .is_some_and(|f| files.contains(f));
            if rim_of_a_frame {
                continue;
            }
            return Err(MeasureError::RoiMatchesNoFrame {
                name,
                path: path.to_path_buf(),
            });
        }
        let (ellipse, fit_rms_px) = roi.ellipse().map_err(|source| MeasureError::RoiFit {
            name: name.clone(),
            path: path.to_path_buf(),
            source,
        })?;
        let found = batch::ManualEllipse {
            ellipse,
            fit_rms_px,
            what: format!("{} ROI", roi.kind),
        };
        if manual.insert(name.clone(), found).is_some() {
            return Err(MeasureError::DuplicateRoi {
                name,
                path: path.to_path_buf(),
            });
        }
    }
    Ok(manual)
}

/// The SHA-256 of a `--rois` file, or of a folder's `.roi` files: of their relative paths and
/// hashes, one `path sha256` line each in path order.
fn rois_sha256(path: &Path) -> std::io::Result<String> {
    if !path.is_dir() {
        return crate::image_io::sha256_of_file(path);
    }
    let mut lines = Vec::new();
    let mut todo = vec![path.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for entry in std::fs::read_dir(&dir)? {
            let p = entry?.path();
            if p.is_dir() {
                todo.push(p);
            } else if p
                .extension()
                .is_some_and(|e| e == imagej_roi::ROI_EXTENSION)
            {
                let rel = p.strip_prefix(path).unwrap_or(&p).display().to_string();
                lines.push(format!("{rel} {}\n", crate::image_io::sha256_of_file(&p)?));
            }
        }
    }
    lines.sort();
    use sha2::Digest;
    let digest = sha2::Sha256::digest(lines.concat().as_bytes());
    Ok(crate::image_io::hex(&digest))
}

/// The settings that shape every row, as run.json records them.
fn parameters(opts: &MeasureOptions, rois: Option<FileRecord>) -> Parameters {
    Parameters {
        inputs: opts
            .inputs
            .iter()
            .map(|p| p.display().to_string())
            .collect(),
        out_dir: opts.out_dir.display().to_string(),
        px_per_mm: opts.config.px_per_mm,
        velocity_mm_s: opts.config.velocity_mm_s,
        needle_diameter_mm: opts.config.needle_diameter_mm,
        expected_hole_radius_fraction_of_needle: batch::HOLE_TO_NEEDLE_RADIUS,
        polarity: opts.config.segment.polarity.to_string(),
        roi: opts.config.segment.roi,
        zoom: opts.config.zoom.clone(),
        max_pixels: opts.config.max_pixels,
        overlays: opts.config.overlays,
        jobs: opts.jobs,
        max_area_se_pct: opts.config.max_area_se_pct,
        cracks: opts.config.cracks,
        crack_options: opts.config.crack_options,
        backend: opts.config.backend,
        opencv_version: build_info::backend_library_version(opts.config.backend),
        imagej_rois: opts.imagej_rois,
        rois,
    }
}

fn run_record<'a>(
    opts: &'a MeasureOptions,
    inputs: &'a [InputFile],
    results: &'a [Option<RunRow>],
    complete: bool,
    (started, elapsed): (SystemTime, Duration),
    files: SideFiles,
    warnings: &'a [String],
) -> RunRecord<'a> {
    let mut counts = BTreeMap::new();
    for s in STATUSES {
        let n = results
            .iter()
            .flatten()
            .filter(|r| r.row.status == s)
            .count();
        counts.insert(s.to_string(), n);
    }
    RunRecord {
        tool: batch::RUN_RECORD_TOOL,
        version: build_info::VERSION,
        git_commit: build_info::GIT_COMMIT,
        command_line: &opts.command_line,
        complete,
        started_utc: utc(started),
        finished_utc: complete.then(|| utc(SystemTime::now())),
        elapsed_s: elapsed.as_secs_f64(),
        parameters: parameters(opts, files.rois.clone()),
        manifest: files.manifest,
        decisions: files.decisions,
        calibration: opts.config.calibration.as_ref().map(|c| CalibrationRecord {
            path: c.path.display().to_string(),
            sha256: c.sha256.clone(),
            zoom: opts.config.zoom.clone(),
            entries: c.file.zoom.clone(),
        }),
        counts,
        warnings,
        planned: inputs
            .iter()
            .map(|i| PlannedInput {
                file: &i.file,
                path: i.path.display().to_string(),
            })
            .collect(),
        inputs: results
            .iter()
            .zip(inputs)
            .filter_map(|(r, i)| {
                r.as_ref().map(|r| InputRecord {
                    file: &r.row.file,
                    path: i.path.display().to_string(),
                    sha256: r.sha256.as_deref(),
                    status: r.row.status,
                    px_per_mm: r.row.px_per_mm,
                    calibration_zoom: r.calibration_zoom.as_deref(),
                })
            })
            .collect(),
    }
}

/// `overlays/<file>.png`, mirroring the input's relative path; `..` and absolute parts are
/// dropped so an overlay can never land outside the overlay folder.
pub fn overlay_path(dir: &Path, file: &str) -> PathBuf {
    mirrored_path(dir, file, ".png")
}

/// `rois/<file>.roi`, the frame's ellipse as an ImageJ ROI, mirroring the input's relative
/// path as [`overlay_path`] does.
pub fn roi_path(dir: &Path, file: &str) -> PathBuf {
    mirrored_path(dir, file, ".roi")
}

/// `rois/<file>-rim.roi`, the frame's accepted rim points as an ImageJ polygon ROI.
pub fn rim_roi_path(dir: &Path, file: &str) -> PathBuf {
    mirrored_path(dir, file, &format!("{RIM_ROI_SUFFIX}.roi"))
}

/// `dir/<file><suffix>`, inside `dir` whatever `file` holds.
fn mirrored_path(dir: &Path, file: &str, suffix: &str) -> PathBuf {
    let mut p = dir.to_path_buf();
    for part in file.split(['/', '\\']) {
        if part.is_empty() || part == "." || part == ".." || part.contains(':') {
            continue;
        }
        p.push(part);
    }
    let name = p
        .file_name()
        .map(|n| format!("{}{suffix}", n.to_string_lossy()))
        .unwrap_or_else(|| format!("frame{suffix}"));
    p.set_file_name(name);
    p
}

/// The frame's ROIs, beside where its overlay would be: the ellipse (none for a frame without
/// one), and with [`RoiOutput::Rim`] its accepted rim points (none when there are none).
fn write_frame_rois(dir: &Path, out: &FileOutcome, what: RoiOutput) -> Result<(), MeasureError> {
    let Some(ellipse) = out.recorded.row.ellipse() else {
        return Ok(());
    };
    let path = roi_path(dir, &out.recorded.row.file);
    let bytes = imagej_roi::encode_ellipse(&ellipse, &out.recorded.row.file).map_err(|source| {
        MeasureError::Roi {
            path: path.clone(),
            source,
        }
    })?;
    export::write_atomic(&path, |w| w.write_all(&bytes))?;
    if what == RoiOutput::Rim && !out.rim_px.is_empty() {
        let path = rim_roi_path(dir, &out.recorded.row.file);
        let name = format!("{}{RIM_ROI_SUFFIX}", out.recorded.row.file);
        let bytes =
            imagej_roi::encode_polygon(&out.rim_px, &name).map_err(|source| MeasureError::Roi {
                path: path.clone(),
                source,
            })?;
        export::write_atomic(&path, |w| w.write_all(&bytes))?;
    }
    Ok(())
}

/// `rois/RoiSet.zip`: every row's ellipse, in row order, each followed by the frame's rim
/// polygon when one was written. Made from the rows, like the tables, so that a resumed run
/// writes the same zip as a clean one.
fn write_roi_set(dir: &Path, rows: &[Measurement]) -> Result<(), MeasureError> {
    let zip_path = dir.join(ROI_SET_FILE);
    let fail = |path: &Path, source: RoiError| MeasureError::Roi {
        path: path.to_path_buf(),
        source,
    };
    let mut entries = Vec::new();
    for row in rows {
        let Some(ellipse) = row.ellipse() else {
            continue;
        };
        let bytes =
            imagej_roi::encode_ellipse(&ellipse, &row.file).map_err(|e| fail(&zip_path, e))?;
        entries.push((row.file.clone(), bytes));
        let rim = rim_roi_path(dir, &row.file);
        match std::fs::read(&rim) {
            Ok(bytes) => entries.push((format!("{}{RIM_ROI_SUFFIX}", row.file), bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(fail(&rim, e.into())),
        }
    }
    let zip = imagej_roi::encode_roi_set(&entries).map_err(|e| fail(&zip_path, e))?;
    export::write_atomic(&zip_path, |w| w.write_all(&zip))?;
    Ok(())
}

fn write_png(path: &Path, img: &image::RgbImage) -> Result<(), WriteError> {
    export::write_atomic(path, |w| {
        use image::codecs::png::{CompressionType, FilterType, PngEncoder};
        use image::ImageEncoder;
        // Fast deflate: an overlay is a picture to look at, and the default compression would
        // cost several times the measurement itself.
        let mut buf = Vec::new();
        PngEncoder::new_with_quality(&mut buf, CompressionType::Fast, FilterType::Sub)
            .write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ExtendedColorType::Rgb8,
            )
            .map_err(std::io::Error::other)?;
        w.write_all(&buf)
    })
}

/// The one-screen summary printed at the end of a run: the counts, Table 3, and the rows that
/// are not `ok` by name, `review` ones first (they wait for a person's look).
pub fn summary(report: &MeasureReport) -> String {
    let mut s = summary_counts(report);
    s.push_str(&summary_table(report));
    s.push_str(&summary_rows(report));
    s.push_str(&summary_review(report));
    s.push_str(&summary_files(report));
    s
}

/// The first lines: how many rows of each status, how fast, and what the decisions changed.
fn summary_counts(report: &MeasureReport) -> String {
    let mut s = String::new();
    let n = report.rows.len();
    let secs = report.elapsed.as_secs_f64();
    // A resumed run that found nothing to do took no time to speak of.
    let pace = if report.elapsed.is_zero() {
        String::new()
    } else {
        format!(
            " in {secs:.1} s ({:.1} frames/s)",
            n as f64 / secs.max(1e-9)
        )
    };
    let _ = writeln!(
        s,
        "{n} image(s): {} measured, {} to review, {} without a hole, {} rejected, {} error(s)\
         {pace}",
        report.count(Status::Ok),
        report.count(Status::Review),
        report.count(Status::NoHole),
        report.count(Status::Rejected),
        report.count(Status::Error),
    );
    if let Some((path, a)) = &report.decisions {
        let _ = writeln!(
            s,
            "decisions from {}: {} accepted, {} rejected",
            path.display(),
            a.accepted,
            a.rejected
        );
    }
    s
}

/// Table 3 in Markdown; without velocities, every counted hole in one group.
fn summary_table(report: &MeasureReport) -> String {
    let mut s = String::new();
    let counted: Vec<&Measurement> = report
        .rows
        .iter()
        .filter(|r| report.review.counts(r.status))
        .collect();
    if let Some(md) = &report.table_markdown {
        let _ = writeln!(s, "\n{}", md.trim_end());
    } else if !counted.is_empty() {
        let areas: Vec<f64> = counted.iter().filter_map(|r| r.area_mm2).collect();
        let mean = if areas.is_empty() {
            "(no scale)".to_string()
        } else {
            format!("{:.3}", areas.iter().sum::<f64>() / areas.len() as f64)
        };
        let _ = writeln!(s, "\n  velocity (mm/s)    n   mean area (mm²)");
        let _ = writeln!(s, "  {:>15} {:>4}   {mean}", "(none)", counted.len());
    }
    s
}

/// The rows that are not `ok`, up to [`SUMMARY_ROWS_PER_STATUS`] of each status, after a blank
/// line.
fn summary_rows(report: &MeasureReport) -> String {
    let mut s = String::new();
    if report.rows.iter().any(|r| r.status != Status::Ok) {
        let _ = writeln!(s);
    }
    for status in STATUSES.into_iter().filter(|&st| st != Status::Ok) {
        let rows: Vec<&Measurement> = report.rows.iter().filter(|r| r.status == status).collect();
        for r in rows.iter().take(SUMMARY_ROWS_PER_STATUS) {
            let _ = writeln!(s, "  {} {}: {}", r.status, r.file, r.message);
        }
        let more = rows.len().saturating_sub(SUMMARY_ROWS_PER_STATUS);
        if more > 0 {
            let _ = writeln!(s, "  … and {more} more {status} (see measurements.csv)");
        }
    }
    s
}

/// What happens to the review rows, and what to do about them; nothing without any.
fn summary_review(report: &MeasureReport) -> String {
    let review = report.count(Status::Review);
    if review == 0 {
        return String::new();
    }
    let fate = match report.review {
        ReviewRows::Exclude => "are left out of Table 3",
        ReviewRows::Include => "are counted in Table 3 (--include-review)",
    };
    format!(
        "\n{review} review row(s) {fate}: look at their overlays, then accept or reject them \
         with --decisions FILE.csv\n"
    )
}

/// Where the results went.
fn summary_files(report: &MeasureReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\nresults: {}\n         {}",
        report.csv_path.display(),
        report.run_json_path.display()
    );
    if report.table_markdown.is_some() {
        let dir = report.csv_path.parent().unwrap_or(Path::new(""));
        let _ = writeln!(
            s,
            "         {} (and {}, {})",
            dir.join(TABLE_FILES[0]).display(),
            TABLE_FILES[1],
            TABLE_FILES[2]
        );
    }
    if let Some(p) = &report.report_html {
        let _ = writeln!(
            s,
            "         {} (the review page: open it in a browser)",
            p.display()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads measurements.csv each time a file is done.
    struct Watcher {
        csv: PathBuf,
        rows_seen: Mutex<Vec<usize>>,
    }

    impl Progress for Watcher {
        fn start(&self, _: usize) {}
        fn advance(&self, _: &Measurement) {
            let n = crate::export::read_measurements(&self.csv).map_or(0, |r| r.len());
            self.rows_seen.lock().unwrap().push(n);
        }
        fn finish(&self) {}
    }

    #[test]
    fn a_running_batch_saves_its_finished_rows() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in");
        std::fs::create_dir(&input).unwrap();
        for i in 0..4 {
            let img = image::GrayImage::from_pixel(64, 64, image::Luma([100 + i as u8]));
            img.save(input.join(format!("{i}.png"))).unwrap();
        }
        let out = dir.path().join("out");
        let opts = MeasureOptions {
            inputs: vec![input],
            manifest: None,
            out_dir: out.clone(),
            jobs: 1,
            config: MeasureConfig::default(),
            command_line: vec![],
            checkpoint_interval: Duration::ZERO,
            review: ReviewRows::Exclude,
            decisions: None,
            overwrite: false,
            resume: false,
            stop: Default::default(),
            imagej_rois: None,
            manual_rois: None,
        };
        let watcher = Watcher {
            csv: out.join(MEASUREMENTS_FILE),
            rows_seen: Mutex::new(vec![]),
        };
        let report = run(&opts, &watcher).unwrap();
        assert_eq!(report.rows.len(), 4);
        assert_eq!(*watcher.rows_seen.lock().unwrap(), [1, 2, 3, 4]);
        let record: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(record["complete"], true);
        assert_eq!(record["inputs"].as_array().unwrap().len(), 4);
    }

    #[test]
    fn the_summary_counts_every_status_and_names_the_review_rows() {
        let mut rows = vec![Measurement::empty("ok.jpg", Some(4.0), Status::Ok)];
        for i in 0..SUMMARY_ROWS_PER_STATUS + 2 {
            let mut r = Measurement::empty(format!("r{i}.jpg"), Some(4.0), Status::Review);
            r.message = "low rim coverage".into();
            rows.push(r);
        }
        let mut gone = Measurement::empty("x.jpg", Some(4.0), Status::Rejected);
        gone.message = "rejected by decision: debris".into();
        rows.push(gone);
        let mut report = MeasureReport {
            rows,
            warnings: vec![],
            elapsed: Duration::from_secs(1),
            csv_path: PathBuf::from("out/measurements.csv"),
            run_json_path: PathBuf::from("out/run.json"),
            table_markdown: None,
            review: ReviewRows::Exclude,
            decisions: Some((
                PathBuf::from("d.csv"),
                Applied {
                    accepted: 0,
                    rejected: 1,
                },
            )),
            report_html: None,
        };
        let text = summary(&report);
        assert!(
            text.starts_with(
                "12 image(s): 1 measured, 10 to review, 0 without a hole, 1 rejected, 0 error(s)"
            ),
            "{text}"
        );
        assert!(
            text.contains("decisions from d.csv: 0 accepted, 1 rejected"),
            "{text}"
        );
        assert!(
            text.contains("  review r0.jpg: low rim coverage\n"),
            "{text}"
        );
        assert!(
            text.contains("  review r7.jpg: low rim coverage\n"),
            "{text}"
        );
        assert!(!text.contains("r8.jpg"), "{text}");
        assert!(
            text.contains("  … and 2 more review (see measurements.csv)"),
            "{text}"
        );
        assert!(
            text.contains("  rejected x.jpg: rejected by decision: debris"),
            "{text}"
        );
        assert!(
            text.contains("10 review row(s) are left out of Table 3"),
            "{text}"
        );
        // The stand-in for Table 3 without velocities counts what Table 3 would.
        assert!(text.contains("(none)    1"), "{text}");
        report.review = ReviewRows::Include;
        let text = summary(&report);
        assert!(text.contains("(none)   11"), "{text}");
        assert!(
            text.contains("are counted in Table 3 (--include-review)"),
            "{text}"
        );
    }

    #[test]
    fn overlay_paths_mirror_inputs_and_stay_inside() {
        let d = Path::new("out/overlays");
        assert_eq!(
            overlay_path(d, "v40/a.jpg"),
            Path::new("out/overlays/v40/a.jpg.png")
        );
        assert_eq!(
            overlay_path(d, "../../etc/x.tif"),
            Path::new("out/overlays/etc/x.tif.png")
        );
        assert_eq!(
            overlay_path(d, "/abs/y.png"),
            Path::new("out/overlays/abs/y.png.png")
        );
    }
}
