//! The batch: which files to measure, with which velocity and scale, and the parallel run.

use crate::calibrate::Scale;
use crate::ellipse::Ellipse;
use crate::export::overlay;
use crate::image_io;
use crate::measurement::{Measurement, Status};
use crate::segment::{self, Detection, HoleFit, SegmentOptions};
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// One file to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct InputFile {
    /// Where to read it.
    pub path: PathBuf,
    /// The `file` column: relative to the folder it was found in, or as given.
    pub file: String,
    /// Why it cannot be measured, decided before reading it (missing, unreadable folder).
    pub problem: Option<String>,
    /// The part of the path a velocity may be read from: the input folder's own name and the
    /// path below it, or a file argument's name and its parent folder. Folders further up
    /// (`/home/lab/v2-project/…`) say nothing about the insertion.
    pub velocity_hint: PathBuf,
}

fn tail(p: &Path, n: usize) -> PathBuf {
    let parts: Vec<_> = p
        .components()
        .filter(|c| matches!(c, std::path::Component::Normal(_)))
        .collect();
    parts[parts.len().saturating_sub(n)..].iter().collect()
}

/// Per-image values from a manifest.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ManifestEntry {
    /// The `file` cell as written.
    pub file: String,
    /// Insertion velocity (mm/s).
    pub velocity_mm_s: Option<f64>,
    /// Scale (px/mm).
    pub px_per_mm: Option<f64>,
    /// Zoom label (used with a calibration file).
    pub zoom: Option<String>,
}

/// A manifest: per-image velocity, scale and zoom, keyed by the file's path.
#[derive(Debug, Clone, Default)]
pub struct Manifest {
    /// The manifest file itself.
    pub path: PathBuf,
    /// Entries by resolved path (canonical where the file exists).
    pub entries: BTreeMap<PathBuf, ManifestEntry>,
}

/// A problem with the batch's configuration, found before any image is read.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The manifest cannot be used.
    #[error("manifest {}: {message}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An input argument does not exist.
    #[error("{}: no such file or folder", .0.display())]
    MissingInput(PathBuf),
}

fn resolve(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// Read a manifest: a CSV with a `file` column (relative to the manifest's folder) and optional
/// `velocity_mm_s`, `px_per_mm` and `zoom` columns.
pub fn read_manifest(path: &Path) -> Result<Manifest, ConfigError> {
    let bad = |message: String| ConfigError::Manifest {
        path: path.to_path_buf(),
        message,
    };
    let (mut reader, headers) = crate::export::open_csv(path).map_err(|e| bad(e.to_string()))?;
    let col = |name: &str| {
        crate::export::csv_column(&headers, name, false).map_err(|e| bad(e.to_string()))
    };
    let file_col = col("file")?.ok_or_else(|| {
        let found: Vec<&str> = headers.iter().collect();
        // A `;`- or tab-separated file reads as one column holding the whole header line.
        let hint = match found.as_slice() {
            [one] if one.contains(';') || one.contains('\t') => {
                "; the columns must be separated by commas"
            }
            _ => "",
        };
        bad(format!(
            "has no `file` column (its header line is `{}`{hint})",
            found.join(",")
        ))
    })?;
    let (vel_col, scale_col, zoom_col) = (col("velocity_mm_s")?, col("px_per_mm")?, col("zoom")?);
    let base = path.parent().unwrap_or(Path::new(""));
    let mut entries = BTreeMap::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let cell = |c: Option<usize>| c.and_then(|c| rec.get(c)).filter(|s| !s.is_empty());
        let number = |c: Option<usize>, name: &str| -> Result<Option<f64>, ConfigError> {
            match cell(c) {
                None => Ok(None),
                Some(s) => match s.parse::<f64>() {
                    Ok(v) if v.is_finite() && v > 0.0 => Ok(Some(v)),
                    _ => Err(bad(format!(
                        "line {line}: {name} must be a positive number, got `{s}`"
                    ))),
                },
            }
        };
        let file = cell(Some(file_col))
            .ok_or_else(|| bad(format!("line {line}: empty `file`")))?
            .to_string();
        let px_per_mm = number(scale_col, "px_per_mm")?;
        if let Some(s) = px_per_mm {
            crate::calibrate::check_px_per_mm(s).map_err(|m| bad(format!("line {line}: {m}")))?;
        }
        let entry = ManifestEntry {
            velocity_mm_s: number(vel_col, "velocity_mm_s")?,
            px_per_mm,
            zoom: cell(zoom_col).map(str::to_string),
            file: file.clone(),
        };
        let key = resolve(&base.join(&file));
        if entries.insert(key, entry).is_some() {
            return Err(bad(format!("line {line}: `{file}` is listed twice")));
        }
    }
    Ok(Manifest {
        path: path.to_path_buf(),
        entries,
    })
}

/// Warnings produced while collecting inputs (printed to stderr by the caller).
pub type Warnings = Vec<String>;

/// Expand the input arguments into files, in sorted path order. Folders are searched
/// recursively for image extensions; other files there are skipped with a warning, and so are
/// the folders in `exclude` (the output folder, so a second run does not measure the overlays
/// of the first) and every folder that holds an orifice run (its `run.json`, see
/// [`holds_orifice_run`]), so results kept beside the photos are not measured as photos. A file
/// argument is always measured (if it is not an image, its row says so).
///
/// Links to folders are followed, but each folder is searched once per input argument: a link
/// to a folder already searched (a loop such as `self -> .`) is skipped with one warning, and
/// real folders are searched before links beside them, so a folder keeps its own name where it
/// can. A link whose target is missing becomes one error row naming the link.
///
/// The `file` column is the path relative to the input folder, or the path as given for a file
/// argument; where two input folders would give the same name, those rows use the path as
/// joined from the argument instead, so every row and overlay keeps its own name.
pub fn discover(
    inputs: &[PathBuf],
    exclude: &[PathBuf],
) -> Result<(Vec<InputFile>, Warnings), ConfigError> {
    let exclude: Vec<PathBuf> = exclude.iter().map(|p| resolve(p)).collect();
    let mut found = Vec::new();
    let mut warnings = Vec::new();
    for input in inputs {
        let meta =
            std::fs::metadata(input).map_err(|_| ConfigError::MissingInput(input.clone()))?;
        if meta.is_dir() {
            let mut walker = Walker {
                root: input,
                exclude: &exclude,
                searched: HashMap::new(),
                out: &mut found,
                warnings: &mut warnings,
            };
            walker.walk(input);
        } else {
            found.push(InputFile {
                path: input.clone(),
                file: name_text(input.as_os_str()),
                problem: None,
                velocity_hint: tail(input, 2),
            });
        }
    }
    found.sort_by(|a, b| a.path.cmp(&b.path));
    // The same file named twice (a folder and a file inside it) is measured once.
    let mut seen = std::collections::HashSet::new();
    found.retain(|f| seen.insert(resolve(&f.path)));
    let mut uses: HashMap<String, usize> = HashMap::new();
    for f in &found {
        *uses.entry(f.file.clone()).or_default() += 1;
    }
    for f in &mut found {
        if uses[&f.file] > 1 {
            f.file = slash_path(&f.path);
        }
    }
    Ok((found, warnings))
}

/// The name of a run record in an output folder.
pub const RUN_RECORD_FILE: &str = "run.json";

/// The `tool` field of every run record orifice writes.
pub const RUN_RECORD_TOOL: &str = "orifice";

/// What orifice reads back from a run record (`run.json`, written by `orifice measure`): the
/// one reader of that file for discovery, `table`, `--overwrite`, `--resume` and the review
/// page. Every field is optional, so a record of an older orifice, or another program's
/// `run.json`, still parses; [`RecordedRun::is_orifice`] tells them apart.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct RecordedRun {
    /// `orifice` for orifice's own records.
    pub tool: Option<String>,
    /// The orifice version that wrote it.
    pub version: String,
    /// The git commit of that build.
    pub git_commit: String,
    /// The command line.
    pub command_line: Vec<String>,
    /// False while the run was still going (a checkpoint) or after an interrupt.
    pub complete: bool,
    /// When the run started (RFC 3339, UTC).
    pub started_utc: String,
    /// When it finished.
    pub finished_utc: Option<String>,
    /// Wall time (s).
    pub elapsed_s: f64,
    /// The settings that shaped the rows, as written (`--resume` compares them key by key).
    pub parameters: serde_json::Value,
    /// The manifest, if one was given.
    pub manifest: Option<RecordedFile>,
    /// The decisions file applied, if any.
    pub decisions: Option<RecordedFile>,
    /// The calibration file, if one was given.
    pub calibration: Option<RecordedFile>,
    /// Every input the run set out to measure.
    pub planned: Vec<RecordedInput>,
    /// The inputs measured, with their outcome.
    pub inputs: Vec<RecordedInput>,
    /// What `measure` warned about while running that the rows do not show.
    pub warnings: Vec<String>,
}

/// A side file of a recorded run (manifest, decisions, calibration).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct RecordedFile {
    /// As given on the command line.
    pub path: String,
    /// Its SHA-256, when it could be read.
    pub sha256: Option<String>,
    /// The calibration entry chosen with `--zoom`.
    pub zoom: Option<String>,
}

/// One input of a recorded run.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct RecordedInput {
    /// The row's `file`.
    pub file: String,
    /// Where it was read.
    pub path: String,
    /// Its SHA-256, when it could be read.
    pub sha256: Option<String>,
    /// The calibration entry its scale came from.
    pub calibration_zoom: Option<String>,
}

/// Why a run record (`run.json`) could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file is there but cannot be read.
    #[error("{0}")]
    Unreadable(#[source] std::io::Error),
    /// It is not JSON, or not a run record's.
    #[error("not a run record: {0}")]
    NotARunRecord(#[source] serde_json::Error),
}

impl RecordedRun {
    /// The record in `dir`: `Ok(None)` when there is none.
    ///
    /// # Errors
    /// [`RecordError`]: it cannot be read, or is not a run record.
    pub fn read(dir: &Path) -> Result<Option<Self>, RecordError> {
        match std::fs::read(dir.join(RUN_RECORD_FILE)) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(RecordError::Unreadable(e)),
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(RecordError::NotARunRecord),
        }
    }

    /// The record in `dir` if it is orifice's own, else `None` (none, unreadable, another
    /// program's).
    pub fn read_orifice(dir: &Path) -> Option<Self> {
        Self::read(dir).ok().flatten().filter(Self::is_orifice)
    }

    /// Whether orifice wrote it.
    pub fn is_orifice(&self) -> bool {
        self.tool.as_deref() == Some(RUN_RECORD_TOOL)
    }
}

/// Whether `dir` holds an orifice run: a `run.json` whose `tool` is `orifice`. Another
/// program's `run.json` (or one that is not JSON) does not count, so it cannot hide photos.
pub fn holds_orifice_run(dir: &Path) -> bool {
    RecordedRun::read_orifice(dir).is_some()
}

/// The SHA-256 of each input of the orifice run in `dir`, by its `file` (as the rows of that
/// run's `measurements.csv` name it); empty when `dir` holds no orifice run or the record gives
/// no hashes.
pub fn run_input_hashes(dir: &Path) -> HashMap<String, String> {
    RecordedRun::read_orifice(dir)
        .map(|r| {
            r.inputs
                .into_iter()
                .filter_map(|i| Some((i.file, i.sha256?)))
                .collect()
        })
        .unwrap_or_default()
}

/// One input folder's search.
struct Walker<'a> {
    root: &'a Path,
    exclude: &'a [PathBuf],
    /// Each folder searched so far (canonical path) and the path it was searched at.
    searched: HashMap<PathBuf, PathBuf>,
    out: &'a mut Vec<InputFile>,
    warnings: &'a mut Warnings,
}

impl Walker<'_> {
    fn walk(&mut self, dir: &Path) {
        let canonical = resolve(dir);
        if let Some(first) = self.searched.get(&canonical) {
            self.warnings.push(format!(
                "skipping {}: it leads to folder {}, already searched",
                dir.display(),
                first.display()
            ));
            return;
        }
        self.searched.insert(canonical, dir.to_path_buf());
        if holds_orifice_run(dir) {
            self.warnings.push(format!(
                "skipping {}: it holds an orifice run ({RUN_RECORD_FILE}), not photos",
                dir.display()
            ));
            return;
        }
        let entries = match std::fs::read_dir(dir) {
            Ok(e) => e,
            Err(e) => {
                self.error_row(dir, format!("cannot read folder: {e}"));
                return;
            }
        };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        // Real entries before links, each in name order: a folder reached both ways is searched
        // under its own name.
        paths.sort_by_key(|p| (p.is_symlink(), p.clone()));
        for p in paths {
            let is_dir = match std::fs::metadata(&p) {
                Ok(m) => m.is_dir(),
                Err(e) if p.is_symlink() => {
                    let target = std::fs::read_link(&p)
                        .map(|t| t.display().to_string())
                        .unwrap_or_else(|_| "?".into());
                    let why = if e.kind() == std::io::ErrorKind::NotFound {
                        "is missing".to_string()
                    } else {
                        format!("cannot be reached: {e}")
                    };
                    let problem = format!("broken link {}: its target {target} {why}", p.display());
                    self.error_row(&p, problem);
                    continue;
                }
                // Measuring it says what is wrong.
                Err(_) => false,
            };
            if is_dir {
                if !self.exclude.contains(&resolve(&p)) {
                    self.walk(&p);
                }
            } else if image_io::has_image_extension(&p) {
                self.out.push(InputFile {
                    file: relative(self.root, &p),
                    velocity_hint: hint(self.root, &p),
                    path: p,
                    problem: None,
                });
            } else if !is_orifice_file(&p) {
                self.warnings
                    .push(format!("skipping {}: not an image file", p.display()));
            }
        }
    }

    fn error_row(&mut self, p: &Path, problem: String) {
        self.out.push(InputFile {
            path: p.to_path_buf(),
            file: relative(self.root, p),
            problem: Some(problem),
            velocity_hint: hint(self.root, p),
        });
    }
}

/// Files orifice itself keeps beside images (manifests, truth tables, licences) are skipped
/// without a warning.
fn is_orifice_file(p: &Path) -> bool {
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(ext, "csv" | "json" | "toml" | "md" | "txt")
        || p.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with('.'))
}

fn hint(root: &Path, p: &Path) -> PathBuf {
    tail(root, 1).join(p.strip_prefix(root).unwrap_or(p))
}

fn relative(root: &Path, p: &Path) -> String {
    let rel = p.strip_prefix(root).unwrap_or(p);
    if rel.as_os_str().is_empty() {
        slash_path(p)
    } else {
        slash_path(rel)
    }
}

fn slash_path(p: &Path) -> String {
    use std::path::Component;
    let parts: Vec<String> = p
        .components()
        .filter(|c| !matches!(c, Component::RootDir))
        .map(|c| name_text(c.as_os_str()))
        .collect();
    let root = if p.has_root() { "/" } else { "" };
    format!("{root}{}", parts.join("/"))
}

/// A file name as the text of the `file` column (and so of the overlay's name), unique and
/// reversible. A name that is valid UTF-8 and has no `%` followed by two hex digits is kept as
/// it is, which is every name in practice. Otherwise (Unix names are bytes, not text) each byte
/// that is not part of valid UTF-8 becomes `%XX` (upper-case hex) and each `%` that would read as
/// the start of such an escape becomes `%25`, so `a\xFF.jpg` and `a\xFE.jpg` stay two names
/// (`a%FF.jpg`, `a%FE.jpg`) instead of both `a�.jpg`, and a real `a%FF.jpg` is `a%25FF.jpg`.
/// Reading it back: replace every `%XX` by the byte XX. Elsewhere than Unix the name is
/// converted lossily (Windows names are UTF-16 and nearly always valid).
pub fn name_text(name: &std::ffi::OsStr) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        escape_name_bytes(name.as_bytes())
    }
    #[cfg(not(unix))]
    {
        name.to_string_lossy().into_owned()
    }
}

#[cfg_attr(not(unix), allow(dead_code))]
fn escape_name_bytes(bytes: &[u8]) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(bytes.len());
    for chunk in bytes.utf8_chunks() {
        let valid = chunk.valid();
        for (i, c) in valid.char_indices() {
            let starts_escape = valid.as_bytes()[i + 1..]
                .get(..2)
                .is_some_and(|h| h.iter().all(u8::is_ascii_hexdigit));
            if c == '%' && starts_escape {
                out.push_str("%25");
            } else {
                out.push(c);
            }
        }
        for b in chunk.invalid() {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// Merge manifest entries into the inputs: with no input arguments, the manifest's files are
/// the inputs; listed files that do not exist become error rows.
pub fn apply_manifest(inputs: &mut Vec<InputFile>, manifest: &Manifest, only_manifest: bool) {
    let present: std::collections::HashSet<PathBuf> =
        inputs.iter().map(|i| resolve(&i.path)).collect();
    let base = manifest.path.parent().unwrap_or(Path::new(""));
    for (key, entry) in &manifest.entries {
        let path = base.join(&entry.file);
        let exists = path.is_file();
        if only_manifest && exists && !present.contains(key) {
            inputs.push(InputFile {
                path,
                file: entry.file.clone(),
                problem: None,
                velocity_hint: PathBuf::from(&entry.file),
            });
        } else if !exists {
            inputs.push(InputFile {
                path,
                file: entry.file.clone(),
                velocity_hint: PathBuf::from(&entry.file),
                problem: Some(format!(
                    "listed in manifest {} but not found",
                    manifest.path.display()
                )),
            });
        }
    }
    inputs.sort_by(|a, b| a.path.cmp(&b.path));
}

/// The velocity (mm/s) named by a path component such as `v40`, `v040`, `40mm_s`, `40mmps` or
/// `40mm-s`; the component nearest the file wins.
pub fn velocity_from_path(path: &Path) -> Option<f64> {
    use std::sync::OnceLock;
    static PATTERNS: OnceLock<[regex_lite::Regex; 2]> = OnceLock::new();
    let [v_prefix, mm_suffix] = PATTERNS.get_or_init(|| {
        [
            regex_lite::Regex::new(r"(?i)(?:^|[^a-z0-9])v(\d+(?:\.\d+)?)(?:[^a-z0-9.]|$)")
                .expect("valid pattern"),
            regex_lite::Regex::new(
                r"(?i)(?:^|[^0-9.])(\d+(?:\.\d+)?)\s*mm(?:_s|ps|-s)(?:[^a-z]|$)",
            )
            .expect("valid pattern"),
        ]
    });
    let components: Vec<String> = path
        .components()
        .map(|c| name_text(c.as_os_str()))
        .collect();
    for (i, comp) in components.iter().enumerate().rev() {
        let name = if i + 1 == components.len() {
            Path::new(comp)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        } else {
            comp.clone()
        };
        for re in [v_prefix, mm_suffix] {
            if let Some(v) = re
                .captures(&name)
                .and_then(|c| c[1].parse::<f64>().ok())
                .filter(|v| v.is_finite())
            {
                return Some(v);
            }
        }
    }
    None
}

/// Everything `measure` needs besides the files.
#[derive(Debug, Clone)]
pub struct MeasureConfig {
    /// One scale for every image (px/mm), unless the manifest gives one.
    pub px_per_mm: Option<f64>,
    /// One velocity for every image (mm/s), unless the manifest gives one.
    pub velocity_mm_s: Option<f64>,
    /// Needle diameter (mm): with a scale, the size prior prefers holes of about this size.
    pub needle_diameter_mm: f64,
    /// Polarity and ROI.
    pub segment: SegmentOptions,
    /// Refuse images above this many pixels.
    pub max_pixels: u64,
    /// Draw overlay pictures.
    pub overlays: bool,
    /// A calibration file: px/mm per zoom label, used where the manifest gives no px_per_mm.
    pub calibration: Option<crate::calibrate::LoadedCalibration>,
    /// The zoom label of every image without a manifest `zoom` (default `default`).
    pub zoom: Option<String>,
    /// Who decodes the frames and finds the holes.
    pub backend: crate::backend::BackendKind,
    /// A hole whose area has a relative standard error (from the rim evidence) above this, in
    /// %, is put to `review`.
    pub max_area_se_pct: f64,
    /// Look for radial cracks around each measured hole (`--no-cracks` turns it off; the crack
    /// columns are then empty).
    pub cracks: bool,
    /// How the crack search tells cracks from furrows.
    pub crack_options: segment::CrackOptions,
    /// Make each decoded frame's thumbnail for the review page (`report.html`), which the run
    /// then writes. Not a setting of the rows: run.json does not record it.
    pub report: bool,
    /// Ellipses a person gave, by `file` (`measure --rois`): those frames are measured from
    /// them instead of by segmentation. run.json records the ROI file, not these.
    pub manual: HashMap<String, ManualEllipse>,
}

/// A frame's ellipse as a person outlined it (an ImageJ ROI).
#[derive(Debug, Clone, PartialEq)]
pub struct ManualEllipse {
    /// The ellipse (px).
    pub ellipse: Ellipse,
    /// RMS distance of the outline's vertices from the ellipse fitted to them (px); none for
    /// an ellipse or oval ROI, which is the ellipse itself.
    pub fit_rms_px: Option<f64>,
    /// What the person drew, for the row's message (`ellipse ROI`, `polygon ROI`, …).
    pub what: String,
}

/// The paper's biopsy needle (mm).
pub const DEFAULT_NEEDLE_DIAMETER_MM: f64 = 2.10;

impl Default for MeasureConfig {
    fn default() -> Self {
        MeasureConfig {
            px_per_mm: None,
            velocity_mm_s: None,
            needle_diameter_mm: DEFAULT_NEEDLE_DIAMETER_MM,
            segment: SegmentOptions::default(),
            max_pixels: image_io::MAX_PIXELS,
            overlays: false,
            calibration: None,
            zoom: None,
            backend: crate::backend::BackendKind::default(),
            max_area_se_pct: DEFAULT_MAX_AREA_SE_PCT,
            cracks: true,
            crack_options: Default::default(),
            report: false,
            manual: HashMap::new(),
        }
    }
}

/// Default of [`MeasureConfig::max_area_se_pct`]: a hole whose area is known to worse than 1 %
/// (1σ) may be 2–3 % off, as large as the differences between the paper's velocities that
/// Table 3 is meant to show.
pub const DEFAULT_MAX_AREA_SE_PCT: f64 = 1.0;

/// Expected equivalent radius √(r1·r2) of a hole, as a fraction of the needle's radius. The
/// paper's holes (1.22–3.33 mm² from a 2.10 mm needle) have √(A/π) = 0.62–1.03 mm.
pub const HOLE_TO_NEEDLE_RADIUS: f64 = 0.8;

/// The result of one file: what the run keeps of it, and the pictures that live only until
/// they are written.
#[derive(Debug, Clone)]
pub struct FileOutcome {
    /// The row, the input's hash and the calibration entry: what the run record keeps.
    pub recorded: RunRow,
    /// The overlay picture, when asked for and the image was decoded.
    pub overlay: Option<image::RgbImage>,
    /// The frame's thumbnail for the review page, when asked for and the row is not `error`.
    pub thumbnail: Option<crate::export::report::Thumbnail>,
    /// The rim points the fit accepted, in order around the ellipse (px; empty without a fit):
    /// the outline of `measure --imagej-rois rim`.
    pub rim_px: Vec<(f64, f64)>,
}

impl FileOutcome {
    /// The outcome of a file that gave no picture: its row alone.
    fn failed(row: Measurement) -> Self {
        FileOutcome {
            recorded: RunRow {
                row,
                sha256: None,
                calibration_zoom: None,
            },
            overlay: None,
            thumbnail: None,
            rim_px: Vec::new(),
        }
    }
}

/// Measure one file: read, decode, find the hole, fill the row. Never panics on bad input;
/// every failure becomes an `error` row whose message names the problem.
pub fn measure_file(
    input: &InputFile,
    manifest: Option<&Manifest>,
    cfg: &MeasureConfig,
) -> FileOutcome {
    let entry = manifest.and_then(|m| m.entries.get(&resolve(&input.path)));
    let velocity_mm_s = entry
        .and_then(|e| e.velocity_mm_s)
        .or(cfg.velocity_mm_s)
        .or_else(|| velocity_from_path(&input.velocity_hint));
    let fail =
        |msg: String| FileOutcome::failed(Measurement::error(&input.file, velocity_mm_s, msg));
    if let Some(p) = &input.problem {
        return fail(p.clone());
    }
    let (scale, calibration_zoom) = match scale_of(entry, cfg) {
        Ok(found) => found,
        Err(unknown) => return fail(unknown.to_string()),
    };
    let backend = match cfg.backend.backend() {
        Ok(b) => b,
        Err(e) => return fail(e.to_string()),
    };
    let (sha, img) =
        image_io::load_with(&input.path, |bytes| backend.decode(bytes, cfg.max_pixels));
    let img = match img {
        Ok(img) => img,
        Err(e) => {
            let mut out = fail(e.to_string());
            out.recorded.sha256 = sha;
            out.recorded.calibration_zoom = calibration_zoom;
            return out;
        }
    };
    let (row, fit) = match cfg.manual.get(&input.file) {
        Some(m) => (
            manual_row(m, &input.file, velocity_mm_s, scale),
            Some(m.as_drawn()),
        ),
        None => measure_image(&img, &input.file, velocity_mm_s, scale, cfg),
    };
    let overlay = cfg.overlays.then(|| {
        let lines = overlay_text(&row);
        overlay::render(&img.to_rgb8(), fit.as_ref(), &lines)
    });
    let thumbnail =
        (cfg.report && row.status != Status::Error).then(|| crate::export::report::thumbnail(&img));
    let rim_px = fit.as_ref().map(accepted_rim).unwrap_or_default();
    FileOutcome {
        recorded: RunRow {
            row,
            sha256: sha,
            calibration_zoom,
        },
        overlay,
        thumbnail,
        rim_px,
    }
}

/// The scale of a file, and the calibration entry (zoom label) it came from: the manifest's
/// own px_per_mm, else the calibration entry of the image's zoom (manifest `zoom`, else
/// `--zoom`, else `default`), else `--scale`. `Err` names a zoom the calibration lacks.
fn scale_of(
    entry: Option<&ManifestEntry>,
    cfg: &MeasureConfig,
) -> Result<(Option<Scale>, Option<String>), crate::calibrate::UnknownZoom> {
    match (entry.and_then(|e| e.px_per_mm), &cfg.calibration) {
        (Some(s), _) => Ok((Some(Scale::exact(s)), None)),
        (None, Some(cal)) => {
            let zoom = entry
                .and_then(|e| e.zoom.clone())
                .or_else(|| cfg.zoom.clone())
                .unwrap_or_else(|| crate::calibrate::DEFAULT_ZOOM.to_string());
            let c = cal.entry(&zoom)?;
            let scale = Scale {
                px_per_mm: c.px_per_mm,
                px_per_mm_se: c.px_per_mm_se,
            };
            Ok((Some(scale), Some(zoom)))
        }
        (None, None) => Ok((cfg.px_per_mm.map(Scale::exact), None)),
    }
}

/// The accepted rim points of a fit, sorted by their parameter on its ellipse so that they
/// make a simple closed outline.
fn accepted_rim(fit: &HoleFit) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, (f64, f64))> = fit
        .rim
        .iter()
        .filter(|p| p.accepted)
        .map(|p| {
            let xy = (p.point.x, p.point.y);
            (fit.ellipse.parameter_of(xy.0, xy.1), xy)
        })
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points.into_iter().map(|(_, xy)| xy).collect()
}

impl ManualEllipse {
    /// The ellipse as the overlay draws it: with no rim point of orifice's, so all of it in
    /// the colour of arcs that no rim point supports.
    fn as_drawn(&self) -> HoleFit {
        HoleFit {
            ellipse: self.ellipse,
            fit_rms_px: self.fit_rms_px.unwrap_or(0.0),
            rim_coverage: 0.0,
            flags: Vec::new(),
            polarity: Default::default(),
            rim: Vec::new(),
            area_rim_px2: self.ellipse.area_px2(),
            irregularity_pct: 0.0,
            rim_evidence: 0.0,
            uncertainty: Default::default(),
            rival: None,
            cracks: Vec::new(),
            second_reading: None,
        }
    }
}

/// The row of a frame measured from a person's ellipse: `ok`, source `manual`.
fn manual_row(
    m: &ManualEllipse,
    file: &str,
    velocity_mm_s: Option<f64>,
    scale: Option<Scale>,
) -> Measurement {
    let mut row = Measurement::empty(file, velocity_mm_s, Status::Ok);
    row.set_ellipse(&m.ellipse, scale.map(|s| s.px_per_mm));
    row.fit_rms_px = m.fit_rms_px;
    row.source = crate::measurement::Source::Manual;
    row.message = format!("measured from a manual {}", m.what);
    row
}

/// Measure one decoded frame into its row; the fit comes back too, for overlays.
///
/// Never fails: a frame without a hole, or one the backend cannot search, is a row with that
/// [`Status`] and its reason in `message`, so a batch keeps every frame's row.
///
/// # Examples
/// ```
/// use orifice::batch::{measure_image, MeasureConfig};
/// use orifice::calibrate::Scale;
/// use orifice::image_io::Grey;
/// use orifice::{Ellipse, Status};
///
/// // A dark elliptical hole in bright tissue, its edge blurred over a few pixels.
/// let truth = Ellipse::new(320.0, 240.0, 120.0, 80.0, 0.4);
/// let frame = image::GrayImage::from_fn(640, 480, |x, y| {
///     let d = truth.signed_distance(f64::from(x), f64::from(y)); // < 0 inside
///     let t = 1.0 / (1.0 + (-d / 1.2).exp());
///     image::Luma([(40.0 + 160.0 * t) as u8])
/// });
/// let scale = Scale::exact(100.0); // px/mm
/// let (row, _fit) = measure_image(&Grey::U8(frame), "hole.png", Some(40.0), Some(scale),
///     &MeasureConfig::default());
/// assert_eq!(row.status, Status::Ok, "{}", row.message);
/// let true_area_mm2 = truth.area_px2() / (100.0 * 100.0);
/// assert!((row.area_mm2.unwrap() / true_area_mm2 - 1.0).abs() < 0.01);
/// ```
pub fn measure_image(
    grey: &image_io::Grey,
    file: &str,
    velocity_mm_s: Option<f64>,
    scale: Option<Scale>,
    cfg: &MeasureConfig,
) -> (Measurement, Option<HoleFit>) {
    let px_per_mm = scale.map(|s| s.px_per_mm);
    let mut seg = cfg.segment.clone();
    seg.expected_radius_px =
        px_per_mm.map(|s| HOLE_TO_NEEDLE_RADIUS * 0.5 * cfg.needle_diameter_mm * s);
    let mut row = Measurement::empty(file, velocity_mm_s, Status::Ok);
    row.px_per_mm = px_per_mm;
    let found = cfg
        .backend
        .backend()
        .and_then(|backend| backend.find_hole(grey, &seg));
    match found {
        Ok(Detection::Found(mut fit)) => {
            if cfg.cracks {
                let search = segment::find_cracks(grey, &fit, &cfg.crack_options);
                fit.cracks = search.cracks;
                if search.cut_by_frame > 0 {
                    fit.flags.push(segment::Flag::CrackAtBorder);
                    fit.flags.sort();
                }
                row.set_cracks(&fit.ellipse, &fit.cracks, px_per_mm);
            }
            row.set_ellipse(&fit.ellipse, px_per_mm);
            row.fit_rms_px = Some(fit.fit_rms_px);
            row.rim_coverage = Some(fit.rim_coverage);
            row.flags = segment::join_flags(&fit.flags);
            row.set_rim_shape(fit.area_rim_px2, fit.irregularity_pct, px_per_mm);
            row.set_uncertainty(
                &fit.uncertainty,
                px_per_mm,
                scale.map_or(0.0, |s| s.px_per_mm_se),
            );
            let reasons = segment::review_reasons(&fit, cfg.max_area_se_pct);
            if !reasons.is_empty() {
                row.status = Status::Review;
                row.message = reasons
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ");
            }
            (row, Some(fit))
        }
        Ok(Detection::NoHole(reason)) => {
            row.status = Status::NoHole;
            row.message = reason.to_string();
            (row, None)
        }
        Err(reason) => {
            row.status = Status::Error;
            row.message = reason.to_string();
            (row, None)
        }
    }
}

fn overlay_text(row: &Measurement) -> Vec<String> {
    let mut lines = vec![row.file.clone()];
    match (row.status, row.r1_px, row.r2_px) {
        (Status::Ok | Status::Review, Some(r1), Some(r2)) => {
            lines.push(match (row.area_mm2, row.r1_mm, row.r2_mm) {
                (Some(a), Some(m1), Some(m2)) => {
                    format!("A = {a:.4} mm²  r1 = {m1:.4} mm  r2 = {m2:.4} mm")
                }
                _ => format!("r1 = {r1:.2} px  r2 = {r2:.2} px  (no scale)"),
            });
            if row.source == crate::measurement::Source::Manual {
                lines.push(row.message.clone());
            } else {
                lines.push(format!(
                    "rms {:.2} px  rim {:.0} %  {}",
                    row.fit_rms_px.unwrap_or(f64::NAN),
                    100.0 * row.rim_coverage.unwrap_or(0.0),
                    row.flags
                ));
            }
            if let Some(se) = row.area_se_pct() {
                lines.push(format!("area SE {se:.2} %"));
            }
            if let Some(cracks) = row.crack_summary() {
                lines.push(format!("cracks {cracks}"));
            }
            if row.status == Status::Review {
                lines.push(format!("review: {}", row.message));
            }
        }
        _ => lines.push(format!("{}: {}", row.status, row.message)),
    }
    lines
}

/// What a finished file leaves for the run record (and for a resumed run, read back from it).
#[derive(Debug, Clone)]
pub struct RunRow {
    /// The CSV row.
    pub row: Measurement,
    /// The input's SHA-256, when it could be read.
    pub sha256: Option<String>,
    /// The calibration entry the scale came from.
    pub calibration_zoom: Option<String>,
}

/// The most worker threads a batch uses per core. Measuring is CPU-bound, so more threads than
/// cores only buy memory and switching; four per core leave room for waiting on slow disks.
/// (`--jobs 10000` took 184 s for two images, starting and stopping threads.)
pub const MAX_JOBS_PER_CORE: usize = 4;

/// The most worker threads a batch uses on a machine with `cores` cores
/// ([`MAX_JOBS_PER_CORE`] each).
pub fn max_jobs(cores: usize) -> usize {
    MAX_JOBS_PER_CORE * cores.max(1)
}

/// Measure every input on `jobs` threads, handing each file's outcome (with its index in
/// `inputs`) to `done` as soon as it is ready, from any thread. The overlay picture lives only
/// for that call, so memory stays bounded by the number of threads, not the batch. The rows
/// come back in input order, whatever the scheduling.
///
/// Once `stop` is set (by an interrupt), no further file is started: the files in flight
/// finish, and the files never started come back as `None`.
pub fn run(
    inputs: &[InputFile],
    manifest: Option<&Manifest>,
    cfg: &MeasureConfig,
    jobs: usize,
    stop: &AtomicBool,
    done: &(dyn Fn(usize, &FileOutcome) + Sync),
) -> Vec<Option<RunRow>> {
    let work = || {
        inputs
            .par_iter()
            .enumerate()
            .map(|(i, input)| {
                if stop.load(Ordering::SeqCst) {
                    return None;
                }
                // A bug met on one image must not take the batch down with it: it becomes that
                // image's error row, and the other results are kept.
                let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    measure_file(input, manifest, cfg)
                }))
                .unwrap_or_else(|panic| {
                    FileOutcome::failed(Measurement::error(
                        &input.file,
                        None,
                        format!(
                            "internal error while measuring (please report it): {}",
                            panic_message(&panic)
                        ),
                    ))
                });
                done(i, &out);
                Some(out.recorded)
            })
            .collect()
    };
    match rayon::ThreadPoolBuilder::new().num_threads(jobs).build() {
        Ok(pool) => pool.install(work),
        Err(_) => work(),
    }
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slash_paths_keep_a_single_root() {
        assert_eq!(slash_path(Path::new("/tmp/a/b.jpg")), "/tmp/a/b.jpg");
        assert_eq!(slash_path(Path::new("a/./b.jpg")), "a/b.jpg");
        assert_eq!(slash_path(Path::new("../a/b.jpg")), "../a/b.jpg");
    }

    /// The inverse of [`name_text`] on Unix, as its documentation states it.
    fn name_bytes(text: &str) -> Vec<u8> {
        let b = text.as_bytes();
        let mut out = Vec::new();
        let mut i = 0;
        while i < b.len() {
            let hex = b
                .get(i + 1..i + 3)
                .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
                .and_then(|h| u8::from_str_radix(std::str::from_utf8(h).ok()?, 16).ok());
            match (b[i], hex) {
                (b'%', Some(v)) => {
                    out.push(v);
                    i += 3;
                }
                (c, _) => {
                    out.push(c);
                    i += 1;
                }
            }
        }
        out
    }

    #[test]
    fn file_names_are_kept_unless_they_need_escaping_and_always_reversible() {
        for (raw, text) in [
            (&b"hole_0001.jpg"[..], "hole_0001.jpg"),
            ("Ø 2 mm, 50%.jpg".as_bytes(), "Ø 2 mm, 50%.jpg"),
            (b"a\xFF.jpg", "a%FF.jpg"),
            (b"a\xFE.jpg", "a%FE.jpg"),
            (b"a%FF.jpg", "a%25FF.jpg"),
            (b"%\xC3", "%%C3"),
            (b"\xE9t\xE9 50%", "%E9t%E9 50%"),
        ] {
            assert_eq!(escape_name_bytes(raw), text, "{raw:?}");
            assert_eq!(name_bytes(text), raw, "{text}");
        }
    }

    #[test]
    fn a_run_record_is_absent_unreadable_or_not_a_record() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(RecordedRun::read(dir.path()), Ok(None)));
        std::fs::write(dir.path().join(RUN_RECORD_FILE), b"{ not json").unwrap();
        let e = RecordedRun::read(dir.path()).unwrap_err();
        assert!(matches!(e, RecordError::NotARunRecord(_)));
        assert!(e.to_string().starts_with("not a run record: "), "{e}");
        std::fs::remove_file(dir.path().join(RUN_RECORD_FILE)).unwrap();
        std::fs::create_dir(dir.path().join(RUN_RECORD_FILE)).unwrap();
        let e = RecordedRun::read(dir.path()).unwrap_err();
        assert!(matches!(e, RecordError::Unreadable(_)), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn names_that_differ_only_in_invalid_bytes_keep_their_own_rows() {
        use std::os::unix::ffi::OsStrExt;
        let tmp = tempfile::tempdir().unwrap();
        for raw in [&b"a\xFF.jpg"[..], b"a\xFE.jpg"] {
            std::fs::write(tmp.path().join(std::ffi::OsStr::from_bytes(raw)), b"x").unwrap();
        }
        let (found, _) = discover(&[tmp.path().to_path_buf()], &[]).unwrap();
        let files: Vec<&str> = found.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(files, ["a%FE.jpg", "a%FF.jpg"]);
        // A file argument is named the same way.
        let arg = tmp.path().join(std::ffi::OsStr::from_bytes(b"a\xFF.jpg"));
        let (found, _) = discover(std::slice::from_ref(&arg), &[]).unwrap();
        assert!(found[0].file.ends_with("/a%FF.jpg"), "{}", found[0].file);
    }

    #[test]
    fn velocity_from_path_components() {
        let v = |s: &str| velocity_from_path(Path::new(s));
        assert_eq!(v("data/v40/hole1.jpg"), Some(40.0));
        assert_eq!(v("data/v040/hole1.jpg"), Some(40.0));
        assert_eq!(v("run/40mm_s/a.png"), Some(40.0));
        assert_eq!(v("run/100mmps/a.png"), Some(100.0));
        assert_eq!(v("run/4mm-s/a.png"), Some(4.0));
        assert_eq!(v("hog_v80_3.tif"), Some(80.0));
        assert_eq!(
            v("v4/sub/v100_a.jpg"),
            Some(100.0),
            "nearest component wins"
        );
        assert_eq!(v("V2.5/a.jpg"), Some(2.5));
        assert_eq!(v("dev1/a.jpg"), None);
        assert_eq!(v("run/40mm/a.png"), None);
        assert_eq!(v("img_0040.jpg"), None);
    }

    #[test]
    fn discovery_sorts_recurses_and_skips_non_images() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::create_dir_all(root.join("v40")).unwrap();
        for f in [
            "v40/b.jpg",
            "v40/a.PNG",
            "a.tif",
            "notes.docx",
            "manifest.csv",
        ] {
            std::fs::write(root.join(f), b"x").unwrap();
        }
        let (found, warnings) = discover(&[root.to_path_buf()], &[]).unwrap();
        let files: Vec<&str> = found.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(files, ["a.tif", "v40/a.PNG", "v40/b.jpg"]);
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("notes.docx"));
        let (single, _) = discover(&[root.join("notes.docx")], &[]).unwrap();
        assert_eq!(single.len(), 1, "a file argument is always measured");
        assert!(matches!(
            discover(&[root.join("missing")], &[]),
            Err(ConfigError::MissingInput(_))
        ));
    }

    #[test]
    fn folders_holding_an_orifice_run_are_skipped_with_one_warning_each() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        for sub in ["v40", "res1/overlays/v40", "res2", "theirs"] {
            std::fs::create_dir_all(root.join(sub)).unwrap();
        }
        for f in [
            "v40/a.jpg",
            "res1/overlays/v40/a.jpg.png",
            "res2/b.png",
            "theirs/c.jpg",
        ] {
            std::fs::write(root.join(f), b"x").unwrap();
        }
        let run = r#"{"tool": "orifice", "version": "0.1.0"}"#;
        std::fs::write(root.join("res1/run.json"), run).unwrap();
        std::fs::write(root.join("res2/run.json"), run).unwrap();
        // Another program's run.json does not hide the photos beside it.
        std::fs::write(root.join("theirs/run.json"), r#"{"tool": "other"}"#).unwrap();
        let (found, warnings) = discover(&[root.to_path_buf()], &[]).unwrap();
        let files: Vec<&str> = found.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(files, ["theirs/c.jpg", "v40/a.jpg"]);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].contains("res1") && warnings[0].contains("orifice run"));
        assert!(warnings[1].contains("res2"));
        assert!(holds_orifice_run(&root.join("res1")));
        assert!(!holds_orifice_run(&root.join("theirs")));
        assert!(!holds_orifice_run(&root.join("v40")));
    }

    #[cfg(unix)]
    #[test]
    fn folder_links_are_followed_once_and_a_loop_is_one_warning() {
        use std::os::unix::fs::symlink;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let outside = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(root.join("v040")).unwrap();
        std::fs::write(root.join("v040/a.jpg"), b"x").unwrap();
        std::fs::write(outside.path().join("b.jpg"), b"x").unwrap();
        symlink(".", root.join("self")).unwrap();
        symlink("..", root.join("v040/up")).unwrap();
        // A link sorted before the folder it leads to: the folder keeps its own name.
        symlink("v040", root.join("latest")).unwrap();
        symlink(outside.path(), root.join("v080")).unwrap();
        let (found, warnings) = discover(&[root.to_path_buf()], &[]).unwrap();
        let files: Vec<&str> = found.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(files, ["v040/a.jpg", "v080/b.jpg"]);
        assert_eq!(warnings.len(), 3, "one per looping link: {warnings:?}");
        assert!(warnings.iter().all(|w| w.contains("already searched")));
    }

    #[cfg(unix)]
    #[test]
    fn a_dangling_link_is_one_error_row_naming_it() {
        use std::os::unix::fs::symlink;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::write(root.join("a.jpg"), b"x").unwrap();
        symlink("gone.jpg", root.join("b.jpg")).unwrap();
        symlink(".", root.join("self")).unwrap();
        let (found, _) = discover(&[root.to_path_buf()], &[]).unwrap();
        let files: Vec<&str> = found.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(files, ["a.jpg", "b.jpg"]);
        let problem = found[1].problem.as_deref().unwrap();
        assert!(
            problem.contains("b.jpg")
                && problem.contains("gone.jpg")
                && problem.contains("missing"),
            "{problem}"
        );
    }

    #[test]
    fn manifest_values_and_missing_files() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::write(root.join("a.jpg"), b"x").unwrap();
        std::fs::write(
            root.join("m.csv"),
            "file,velocity_mm_s,px_per_mm,zoom\na.jpg,40,250.5,2x\ngone.jpg,,,\n",
        )
        .unwrap();
        let m = read_manifest(&root.join("m.csv")).unwrap();
        let mut inputs = Vec::new();
        apply_manifest(&mut inputs, &m, true);
        assert_eq!(inputs.len(), 2);
        assert!(inputs[0].problem.is_none());
        assert!(inputs[1].problem.as_ref().unwrap().contains("not found"));
        let e = &m.entries[&resolve(&root.join("a.jpg"))];
        assert_eq!((e.velocity_mm_s, e.px_per_mm), (Some(40.0), Some(250.5)));
        std::fs::write(root.join("bad.csv"), "file,px_per_mm\na.jpg,-3\n").unwrap();
        let err = read_manifest(&root.join("bad.csv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("bad.csv") && err.contains("line 2"), "{err}");
        std::fs::write(root.join("nofile.csv"), "name\na.jpg\n").unwrap();
        let err = read_manifest(&root.join("nofile.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`file` column") && err.contains("`name`"),
            "{err}"
        );
        // A positive scale whose millimetre areas are ∞ (tests/fuzz.rs checks every scale it
        // reads with `usable_scale`).
        std::fs::write(root.join("tiny.csv"), "file,px_per_mm\na.jpg,5e-324\n").unwrap();
        let err = read_manifest(&root.join("tiny.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("line 2: px_per_mm = 5e-324 is outside"),
            "{err}"
        );
        // A semicolon-separated manifest shows what was read and why.
        std::fs::write(root.join("semi.csv"), "file;velocity_mm_s\na.jpg;40\n").unwrap();
        let err = read_manifest(&root.join("semi.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`file;velocity_mm_s`") && err.contains("separated by commas"),
            "{err}"
        );
    }

    #[test]
    fn unreadable_inputs_become_error_rows() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("empty.jpg");
        std::fs::write(&p, b"").unwrap();
        let cfg = MeasureConfig {
            velocity_mm_s: Some(4.0),
            overlays: true,
            ..Default::default()
        };
        let input = InputFile {
            path: p,
            file: "empty.jpg".into(),
            problem: None,
            velocity_hint: "empty.jpg".into(),
        };
        let out = measure_file(&input, None, &cfg);
        assert_eq!(out.recorded.row.status, Status::Error);
        assert_eq!(out.recorded.row.message, "empty file");
        assert_eq!(out.recorded.row.velocity_mm_s, Some(4.0));
        assert!(out.overlay.is_none());
    }
}
