//! The clap command definitions, and their validation into the library's typed options.

use clap::{Args, Parser, Subcommand, ValueEnum};
use orifice::batch::MeasureConfig;
use orifice::commands::fit::FitMethod;
use orifice::commands::measure::{MeasureOptions, RoiOutput};
use orifice::rect::Rect;
use orifice::segment::{Polarity, SegmentOptions};
use std::path::PathBuf;

const EXIT_STATUS: &str = "\
Exit status:
  0  no row is `error` (`ok`, `review`, `no_hole` and `rejected` rows only)
  1  at least one row is `error` (the others are still written), or an output could not be written
  2  usage error: bad flags, a bad manifest or decisions file, a missing input argument, an --out
     that holds a previous run (without --overwrite or --resume) or that another run is writing
     into, a --resume of a run that is complete or was made with other settings
130  interrupted (Ctrl-C, SIGTERM, SIGHUP): the finished frames are saved with complete: false;
     run the same command with --resume to measure the rest";

const GENERAL_EXIT: &str = "\
Exit status: 0 success; 1 a failure of the work itself (error rows, a FAIL calibration check, no
scale found, an unwritable output); 2 a usage or input error before any work (bad flags, an input
file missing, unreadable or unusable; the message names it); 130 interrupted. `orifice <COMMAND>
--help` has the details.";

/// Measure needle insertion holes in stereo-microscope photographs.
#[derive(Debug, Parser)]
#[command(name = "orifice", version, about, after_help = GENERAL_EXIT)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Parse the command line, with `--version` naming the commit, the compiled features and the
/// OpenCV library (known only at run time).
pub fn parse() -> Cli {
    use clap::{CommandFactory, FromArgMatches};
    // clap keeps &'static str; the one string of the process's lifetime is leaked once.
    let version: &'static str = Box::leak(orifice::build_info::version().into_boxed_str());
    let matches = Cli::command().version(version).get_matches();
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Measure the hole in every photo: a CSV of ellipses in px and mm, a run record, overlays.
    #[command(after_help = EXIT_STATUS)]
    Measure(MeasureArgs),
    /// Write report.html, the review page of a measure run, again from its output folder
    /// (measurements.csv, run.json, overlays/; thumbnails from the photos run.json lists).
    Report(ReportArgs),
    /// Fit an ellipse to rim points traced by hand (a CSV with columns x,y, or an ImageJ .roi).
    Fit(FitArgs),
    /// Generate synthetic microscope frames with exact ground truth (truth.csv, manifest.csv).
    ///
    /// Frames have radial cracks, more and longer at low velocity (3–7 up to 60 % of r1 at
    /// 4 mm/s, 0–2 up to 25 % at 100 mm/s): dark wedges from the rim outwards, 1.5–6 px wide at
    /// the rim (at 300 px/mm; scaled with the resolution) and narrowing to nothing at the tip.
    /// truth.csv gives them in the crack columns of measurements.csv: each crack's start on the
    /// rim, tip, length along it and mean width. A crack whose start is hidden (--hard) or whose
    /// tip lies outside the frame is drawn but left out of the truth (flags crack_hidden,
    /// crack_cut).
    Synth(SynthArgs),
    /// Compare a measurements.csv with a truth.csv: area and centre errors.
    Evaluate(EvaluateArgs),
    /// The paper's Table 3 per velocity (A_M, A_m, A_a, median, SD, SE, 95 % CI, mean r1, r2),
    /// the trend test (Jonckheere–Terpstra, Spearman), exports and a plot.
    Table(TableArgs),
    /// Predict deformation, rupture and force against insertion velocity with the needle–tissue
    /// model (a modified Kelvin–Voigt deformation phase, Dahl friction and cutting force).
    Simulate(SimulateArgs),
    /// Read px/mm from a stage-micrometer or scale-bar photo; keep it in a calibration file;
    /// check a calibration slide against an expected value.
    #[command(after_help = CALIBRATE_EXIT)]
    Calibrate(CalibrateArgs),
    /// Compare measured areas per velocity with the model's predicted rupture depth, force and
    /// work: rank agreement, A ≈ κ·W, and a verdict on MIPC (ii).
    Crosscheck(CrosscheckArgs),
    /// Fracture work from two insertions at the same spot: ∫(P − P′) over depth (mJ).
    FractureWork(FractureWorkArgs),
    /// The tissue's fracture toughness J_ic = W/(a·l) per velocity (J/m²), from the force
    /// curves' fracture work and the cracks in measurements.csv.
    Toughness(ToughnessArgs),
}

/// `orifice crosscheck`.
#[derive(Debug, Args)]
pub struct CrosscheckArgs {
    /// measurements.csv or table.json.
    pub input: PathBuf,
    /// The model file (TOML).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Final depth of the simulations (mm).
    #[arg(long, value_name = "D", default_value_t = 40.0)]
    pub depth_mm: f64,
    /// Print one JSON object (verdict, reasons, groups, agreement, kappa).
    #[arg(long)]
    pub json: bool,
}

/// `orifice fracture-work`.
#[derive(Debug, Args)]
pub struct FractureWorkArgs {
    /// The first insertion's force curve P (CSV with depth_mm, force_n).
    #[arg(long, value_name = "P.csv")]
    pub first: PathBuf,
    /// The second insertion's curve P′ along the same track (friction only).
    #[arg(long, value_name = "P2.csv")]
    pub second: PathBuf,
    /// Plot both curves and their difference (FILE.svg or FILE.png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `orifice toughness`.
#[derive(Debug, Args)]
pub struct ToughnessArgs {
    /// The measurements.csv of a measure run (its ok rows' crack_length_mm give a).
    pub measurements: PathBuf,
    /// The force curves: a CSV with columns velocity_mm_s, first, second (the two insertions'
    /// curves P and P′ at that velocity, paths relative to this file).
    #[arg(long, value_name = "CURVES.csv")]
    pub curves: PathBuf,
    /// Output format, those of `orifice table`: markdown (the table, the equation and the
    /// notes), csv (one row per velocity), json (rows, notes, the inputs with their SHA-256) or
    /// latex (booktabs).
    #[arg(
        long,
        value_enum,
        default_value = "markdown",
        hide_possible_values = true
    )]
    pub format: TableFormatArg,
    /// Write the result to this file (atomically) instead of standard output.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// The insertion depth l (mm) of J = W/(a·l), instead of the curves' shared depth range.
    #[arg(long, value_name = "L")]
    pub depth_mm: Option<f64>,
    /// Decimals of the Markdown and LaTeX numbers.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=10))]
    pub decimals: u8,
}

impl ToughnessArgs {
    /// Validate into the library's options.
    pub fn into_options(self) -> Result<orifice::commands::toughness::ToughnessOptions, String> {
        if let Some(d) = self.depth_mm.filter(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(format!(
                "--depth-mm must be a positive number of mm, got {d}"
            ));
        }
        Ok(orifice::commands::toughness::ToughnessOptions {
            curves: self.curves,
            measurements: self.measurements,
            format: self.format.into(),
            decimals: self.decimals as usize,
            depth_mm: self.depth_mm,
            out: self.out,
        })
    }
}

impl From<TableFormatArg> for orifice::commands::table::TableFormat {
    fn from(f: TableFormatArg) -> Self {
        use orifice::commands::table::TableFormat;
        match f {
            TableFormatArg::Markdown => TableFormat::Markdown,
            TableFormatArg::Csv => TableFormat::Csv,
            TableFormatArg::Json => TableFormat::Json,
            TableFormatArg::Latex => TableFormat::Latex,
        }
    }
}

const CALIBRATE_EXIT: &str = "\
Exit status:
  0  measured (and, with --expect, PASS)
  1  FAIL against --expect, or no scale / an ambiguous scale found
  2  usage or input error: bad flags, an image that cannot be read or decoded, or above
     --max-pixels, an unreadable calibration file";

/// `orifice calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The photo of the stage micrometer or of the image with a scale bar.
    pub image: PathBuf,
    /// Micrometer mode: the length of one division (µm). The default mode, 10 µm.
    #[arg(
        long,
        value_name = "UM",
        conflicts_with = "scale_bar_um",
        allow_negative_numbers = true
    )]
    pub division_um: Option<f64>,
    /// Scale-bar mode: the bar's length (µm).
    #[arg(long, value_name = "UM", allow_negative_numbers = true)]
    pub scale_bar_um: Option<f64>,
    /// The calibration-file entry to write (default `default`).
    #[arg(long, value_name = "LABEL")]
    pub zoom: Option<String>,
    /// Write or update this calibration file (other zoom entries are kept).
    #[arg(long, value_name = "FILE.toml")]
    pub out: Option<PathBuf>,
    /// Calibration-slide check: the expected px/mm (with --tolerance-pct).
    #[arg(
        long,
        value_name = "PX_PER_MM",
        requires = "tolerance_pct",
        allow_negative_numbers = true
    )]
    pub expect: Option<f64>,
    /// Allowed difference from --expect (%).
    #[arg(
        long,
        value_name = "T",
        requires = "expect",
        allow_negative_numbers = true
    )]
    pub tolerance_pct: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Draw the detected ticks or bar into this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub overlay: Option<PathBuf>,
    /// Refuse images larger than this many pixels (as `measure --max-pixels`).
    #[arg(long, value_name = "N", default_value_t = orifice::image_io::MAX_PIXELS)]
    pub max_pixels: u64,
}

impl CalibrateArgs {
    /// Validate into the library's options.
    pub fn into_options(
        self,
    ) -> Result<orifice::commands::calibrate::CalibrateOptions, UsageError> {
        use orifice::commands::calibrate::{CalibrateMode, CalibrateOptions, Expectation};
        positive(self.division_um, "--division-um")?;
        positive(self.scale_bar_um, "--scale-bar-um")?;
        positive(self.expect, "--expect")?;
        positive(self.tolerance_pct, "--tolerance-pct")?;
        let mode = match self.scale_bar_um {
            Some(bar_um) => CalibrateMode::ScaleBar { bar_um },
            None => CalibrateMode::Micrometer {
                division_um: self.division_um.unwrap_or(10.0),
            },
        };
        Ok(CalibrateOptions {
            image: self.image,
            mode,
            zoom: self.zoom,
            out: self.out,
            expect: self
                .expect
                .zip(self.tolerance_pct)
                .map(|(px_per_mm, tolerance_pct)| Expectation {
                    px_per_mm,
                    tolerance_pct,
                }),
            overlay: self.overlay,
            max_pixels: self.max_pixels,
        })
    }
}

/// `orifice simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The model file (TOML), e.g. models/bevel-pig.toml.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Commanded insertion velocities (mm/s), comma-separated.
    #[arg(long, value_name = "MM_S,...", value_delimiter = ',', required = true)]
    pub velocity: Vec<f64>,
    /// Final depth below the tissue surface (mm).
    #[arg(long, value_name = "D", default_value_t = 40.0)]
    pub depth_mm: f64,
    /// Print {"model": ..., "results": [...]} as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write one CSV per velocity (t_s, x_mm, v_mm_s, force_n, friction_n, control_n, phase).
    #[arg(long, value_name = "DIR")]
    pub curves: Option<PathBuf>,
    /// Draw the paper's Figs. 7 and 8 (force against displacement at 1, 10 and 100 mm/s with the
    /// rupture points; the whole insertion at 10 and 100 mm/s) into FILE.svg or FILE.png.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

impl SimulateArgs {
    /// Validate into the library's options.
    pub fn into_options(self) -> Result<orifice::commands::simulate::SimulateOptions, String> {
        if let Some(v) = self.velocity.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(format!("--velocity values must be positive, got {v}"));
        }
        if !(self.depth_mm.is_finite() && self.depth_mm > 0.0) {
            return Err(format!(
                "--depth-mm must be positive, got {}",
                self.depth_mm
            ));
        }
        Ok(orifice::commands::simulate::SimulateOptions {
            model: self.model,
            velocities_mm_s: self.velocity,
            depth_mm: self.depth_mm,
            curves: self.curves,
            plot: self.plot,
        })
    }
}

/// `orifice table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// measurements.csv files (rows with status ok and a velocity are tabulated; the others are
    /// counted as excluded, with the reason).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "markdown")]
    pub format: TableFormatArg,
    /// Write the table to this file (atomically) instead of standard output.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Draw area against velocity: every hole, each group's mean and 95 % interval (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Decimals of the Markdown and LaTeX numbers.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=10))]
    pub decimals: u8,
    /// Significance level of the trend test ("decreasing" when p < alpha).
    #[arg(long, default_value_t = 0.05)]
    pub alpha: f64,
    /// Count `review` rows in the statistics too (by default they are left out and listed).
    #[arg(long)]
    pub include_review: bool,
    /// Apply a person's decisions first: a CSV with columns file, decision (accept | reject)
    /// and an optional note.
    #[arg(long, value_name = "FILE.csv")]
    pub decisions: Option<PathBuf>,
}

/// Table format.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum TableFormatArg {
    /// Markdown, ending with the trend verdict.
    #[value(alias = "md")]
    Markdown,
    /// CSV, one row per velocity.
    Csv,
    /// JSON: groups, trend, excluded rows, notes.
    Json,
    /// LaTeX (booktabs).
    Latex,
}

impl TableArgs {
    /// Validate into the library's options.
    pub fn into_options(self) -> Result<orifice::commands::table::TableOptions, String> {
        use orifice::commands::table::TableFormat;
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return Err(format!(
                "--alpha must be between 0 and 1, got {}",
                self.alpha
            ));
        }
        Ok(orifice::commands::table::TableOptions {
            inputs: self.inputs,
            format: match self.format {
                TableFormatArg::Markdown => TableFormat::Markdown,
                TableFormatArg::Csv => TableFormat::Csv,
                TableFormatArg::Json => TableFormat::Json,
                TableFormatArg::Latex => TableFormat::Latex,
            },
            decimals: self.decimals as usize,
            alpha: self.alpha,
            out: self.out,
            plot: self.plot,
            review: review_rows(self.include_review),
            decisions: self.decisions,
        })
    }
}

/// Measuring backend.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum BackendArg {
    /// The pure-Rust pipeline (the default): flattened illumination, scored candidates, the rim
    /// located to sub-pixel precision on the grey levels and fitted robustly.
    Rust,
    /// The OpenCV recipe (needs a build with `--features opencv`): imdecode, GaussianBlur, Otsu
    /// threshold, morphological opening, findContours, the largest elliptical contour not
    /// touching the border, fitEllipse on its pixels. For comparison; less accurate.
    Opencv,
}

/// Hole polarity.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PolarityArg {
    /// Try dark and bright, keep the more convincing hole.
    Auto,
    /// Dark hole on bright tissue (bright-field light).
    Dark,
    /// Bright hole on dark tissue (dark-field light).
    Bright,
}

/// `orifice measure`.
#[derive(Debug, Args)]
pub struct MeasureArgs {
    /// Image files or folders (searched recursively, in sorted path order; a folder holding an
    /// orifice run.json is skipped, and each folder is searched once, whatever links lead to
    /// it). JPEG (incl. CMYK), PNG, TIFF (8/16-bit, grey or colour; 32-bit float), BMP, told from
    /// the first bytes of the file. May be omitted with --manifest.
    pub inputs: Vec<PathBuf>,
    /// One scale for all images, in pixels per millimetre.
    #[arg(long, value_name = "PX_PER_MM", allow_negative_numbers = true)]
    pub scale: Option<f64>,
    /// CSV with a `file` column (relative to the manifest's folder) and optional
    /// `velocity_mm_s`, `px_per_mm` and `zoom` columns.
    #[arg(long, value_name = "CSV")]
    pub manifest: Option<PathBuf>,
    /// A calibration file from `orifice calibrate --out`: px/mm per zoom label. A manifest
    /// `zoom` column picks the entry per image; otherwise --zoom, otherwise `default`.
    #[arg(long, value_name = "FILE.toml", conflicts_with = "scale")]
    pub calibration: Option<PathBuf>,
    /// The calibration entry for images without a manifest `zoom`.
    #[arg(long, value_name = "LABEL", requires = "calibration")]
    pub zoom: Option<String>,
    /// One insertion velocity for all images (mm/s). Otherwise from the manifest, or from a path
    /// component such as v40, v040, 40mm_s, 40mmps or 40mm-s.
    #[arg(long, value_name = "MM_S", allow_negative_numbers = true)]
    pub velocity: Option<f64>,
    /// Output folder for measurements.csv, run.json, table.*, report.html, overlays/ and rois/. It
    /// holds one run: a folder with a previous run is refused unless --overwrite, and so is a
    /// folder another run is writing into (its .orifice.lock is held).
    #[arg(long, value_name = "DIR", default_value = "orifice-out")]
    pub out: PathBuf,
    /// Replace the previous run in --out: first remove its files (measurements.csv, run.json,
    /// table.*, report.html, its overlays and ROIs, temporary files), and only those; other
    /// files stay.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Finish the interrupted run in --out: keep the rows it saved for inputs that are
    /// unchanged (same SHA-256), measure the rest, and end with the files a clean run would
    /// have written. The command must give the same inputs and settings as the first run
    /// (--jobs may differ). An --out without a run starts afresh.
    #[arg(long)]
    pub resume: bool,
    /// Seconds between the saves of a running batch (its checkpoints).
    #[arg(long, value_name = "S", default_value_t = orifice::commands::measure::DEFAULT_CHECKPOINT_INTERVAL.as_secs_f64())]
    pub checkpoint_interval_s: f64,
    /// Write one PNG per image under overlays/: the ellipse, rim points used (green) and
    /// rejected (red), centre, axes and area.
    #[arg(long)]
    pub overlays: bool,
    /// Needle diameter (mm). With a scale, holes of plausible size for this needle are preferred
    /// over pores, follicles and debris.
    #[arg(
        long,
        value_name = "MM",
        default_value_t = orifice::batch::DEFAULT_NEEDLE_DIAMETER_MM,
        allow_negative_numbers = true
    )]
    pub needle_diameter_mm: f64,
    /// Search only this rectangle: left,top,width,height in pixels.
    #[arg(long, value_name = "X,Y,W,H", value_parser = parse_roi)]
    pub roi: Option<Rect>,
    /// Is the hole darker or brighter than the tissue?
    #[arg(long, value_enum, default_value = "auto")]
    pub polarity: PolarityArg,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long, short = 'j', value_name = "N")]
    pub jobs: Option<usize>,
    /// Refuse images larger than this many pixels.
    #[arg(long, value_name = "N", default_value_t = orifice::image_io::MAX_PIXELS)]
    pub max_pixels: u64,
    /// Who decodes the frames and finds the holes. The columns are the same either way.
    #[arg(long, value_enum, default_value = "rust")]
    pub backend: BackendArg,
    /// Put a hole to `review` when the relative standard error of its area, from the rim
    /// evidence alone, is above this (%).
    #[arg(
        long,
        value_name = "PCT",
        default_value_t = orifice::batch::DEFAULT_MAX_AREA_SE_PCT,
        allow_negative_numbers = true
    )]
    pub max_area_se_pct: f64,
    /// Count `review` rows in the run's Table 3 too (by default they are left out and listed).
    #[arg(long)]
    pub include_review: bool,
    /// Apply a person's decisions to the rows before measurements.csv and Table 3 are written:
    /// a CSV with columns file, decision (accept | reject) and an optional note.
    #[arg(long, value_name = "FILE.csv")]
    pub decisions: Option<PathBuf>,
    /// Write every fitted ellipse as an ImageJ/Fiji ROI: rois/RoiSet.zip for the ROI Manager
    /// (one rotated-ellipse ROI per frame, named after its `file`) and one .roi per frame under
    /// rois/, mirroring the inputs (rois/v40/a.jpg.roi). `rim` adds each frame's accepted rim
    /// points as a second, polygon ROI named `<file>-rim`. Frames without a hole get none.
    #[arg(long, value_enum, value_name = "WHAT", num_args = 0..=1, default_missing_value = "ellipse")]
    pub imagej_rois: Option<ImagejRoisArg>,
    /// A person's ImageJ/Fiji ROIs: a RoiSet.zip, a folder of .roi files (searched
    /// recursively) or one .roi. A frame with an ROI named after its `file` is measured from
    /// it instead of by segmentation (status ok, source `manual`): an ellipse or oval ROI as it
    /// is, a polygon, freehand or traced ROI by the geometric fit. An ROI that names no frame
    /// is an error; `<file>-rim` ROIs (from --imagej-rois rim) are skipped.
    #[arg(long, value_name = "ZIP|DIR|ROI")]
    pub rois: Option<PathBuf>,
    /// Do not write report.html, the review page (cards with thumbnails, Table 3, the plot,
    /// accept/reject buttons); `orifice report DIR` can write it later.
    #[arg(long)]
    pub no_report: bool,
    /// Do not look for radial cracks around the holes: the crack columns stay empty.
    #[arg(long)]
    pub no_cracks: bool,
    /// The shallowest crack, in % of the hole's contrast (tissue minus hole) where it leaves
    /// the rim: shallower dark lines are taken for the skin's own furrows. Raise it for skin
    /// with dark furrows, lower it for faint cracks.
    #[arg(
        long,
        value_name = "PCT",
        default_value_t = 100.0 * orifice::segment::crack_search::DEFAULT_MIN_DEPTH_FRACTION
    )]
    pub crack_min_depth_pct: f64,
}

/// What `--imagej-rois` writes per frame.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ImagejRoisArg {
    /// The ellipse (ImageJ's rotated ellipse ROI).
    Ellipse,
    /// The ellipse and the rim points (a polygon ROI).
    Rim,
}

/// `orifice report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The output folder of a measure run (its measurements.csv, run.json and overlays/).
    pub out_dir: PathBuf,
}

/// `--include-review` as the library's choice.
fn review_rows(include_review: bool) -> orifice::stats::ReviewRows {
    if include_review {
        orifice::stats::ReviewRows::Include
    } else {
        orifice::stats::ReviewRows::Exclude
    }
}

/// `orifice fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// CSV with columns x,y (px; other columns are ignored), or an ImageJ/Fiji `.roi` file:
    /// an ellipse or oval ROI is printed as it is, a polygon, freehand or traced ROI is fitted.
    pub points: PathBuf,
    /// `geometric` minimises orthogonal distances (Levenberg–Marquardt from the direct fit);
    /// `direct` is the Halir–Flusser algebraic fit (OpenCV's fitEllipseDirect, scikit-image's
    /// EllipseModel). The `opencv-*` methods call OpenCV itself and need a build with
    /// `--features opencv` (otherwise they fail with exit status 2).
    #[arg(long, value_enum, default_value = "geometric")]
    pub method: FitMethodArg,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Fit method.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FitMethodArg {
    /// Orthogonal distances.
    Geometric,
    /// Halir–Flusser direct fit.
    Direct,
    /// OpenCV's fitEllipseAMS (Taubin's approximate mean square).
    OpencvAms,
    /// OpenCV's fitEllipseDirect (Halir–Flusser, in OpenCV's float32 implementation).
    OpencvDirect,
    /// OpenCV's fitEllipse (its classic algebraic fit).
    OpencvFitellipse,
}

/// `orifice synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output folder (frames in v004/, v040/, v080/, v100/, plus truth.csv and manifest.csv).
    pub out_dir: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = 8)]
    pub count: u32,
    /// Random seed: the same seed gives the same frames.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Add what defeats simple thresholding: dark corners, hairs across the hole, a tissue flap
    /// over the rim, low contrast.
    #[arg(long)]
    pub hard: bool,
    /// Dark-field frames: a bright hole on dark tissue.
    #[arg(long)]
    pub bright: bool,
    /// Irregular rims, as torn tissue shows them: 1–4 lobe harmonics (3–12 lobes, up to 3 % of
    /// the radius), a tag or notch in a quarter of the frames, a compressed ring 0–15 % of the
    /// radius outside the rim in half of them, wrinkles passing close to the rim. The truth is
    /// the rim's least-squares ellipse; truth.csv's area_rim_px2 and area_rim_mm2 give the
    /// exact enclosed area.
    #[arg(long)]
    pub irregular: bool,
    /// Tight crops: the hole spans 75–90 % of each side of the frame (--size then gives the
    /// frame the crop is cut from).
    #[arg(long)]
    pub tight: bool,
    /// Small holes (r1 15–50 px) in small frames (48–256 px a side), cropped and shrunk as if
    /// resampled.
    #[arg(long)]
    pub small: bool,
    /// Stage-micrometer slides instead of holes (slide_NNNN.png and truth.csv with the exact
    /// px/mm): 5–40 px per division, any rotation, blur, noise, both polarities, partial scales,
    /// clutter.
    #[arg(long, conflicts_with_all = ["hard", "bright", "size", "irregular", "tight", "small"])]
    pub micrometer: bool,
    /// Frame size WIDTHxHEIGHT (default: a 4:3 size between 1280x960 and 2048x1536 per frame).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// JPEG quality of the frames (1–100).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: u8,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got `{s}`"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in `{s}`"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in `{s}`"))?;
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(format!("frame sides must be 64–8192 px, got `{s}`"));
    }
    Ok((w, h))
}

/// `orifice evaluate`.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// measurements.csv from `orifice measure`.
    pub measurements: PathBuf,
    /// truth.csv from `orifice synth` (or any CSV with the measurement columns).
    pub truth: PathBuf,
    /// Print the report as JSON (every frame and the summary).
    #[arg(long)]
    pub json: bool,
}

/// A flag of `measure` or `calibrate` that does not make sense; the message names it.
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    /// A flag that must be a positive finite number is not.
    #[error("{flag} must be a positive number, got {value}")]
    NotPositive {
        /// The flag.
        flag: &'static str,
        /// What it was given.
        value: f64,
    },
    /// `--scale` is outside the range a microscope gives.
    #[error("--scale: {0}")]
    Scale(orifice::calibrate::ScaleOutOfRange),
    /// `--crack-min-depth-pct` is not a percentage below 100.
    #[error("--crack-min-depth-pct must be at least 0 and below 100, not {0}")]
    CrackDepth(f64),
    /// Nothing to measure was named.
    #[error("give at least one image file or folder, or --manifest")]
    NoInputs,
    /// The backend asked for is not in this build.
    #[error(transparent)]
    Backend(#[from] orifice::backend::BackendError),
    /// `--jobs 0`.
    #[error("--jobs must be at least 1")]
    NoJobs,
    /// The calibration file cannot be used.
    #[error("{0}")]
    Calibration(String),
    /// `--checkpoint-interval-s` is not a duration.
    #[error("--checkpoint-interval-s must be a number of seconds, 0 or more")]
    CheckpointInterval,
}

/// A flag that, when given, must be a positive finite number.
fn positive(v: Option<f64>, flag: &'static str) -> Result<(), UsageError> {
    match v {
        Some(value) if !(value.is_finite() && value > 0.0) => {
            Err(UsageError::NotPositive { flag, value })
        }
        _ => Ok(()),
    }
}

fn parse_roi(s: &str) -> Result<Rect, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Result<Vec<u32>, _> = parts.iter().map(|p| p.parse::<u32>()).collect();
    match nums {
        Ok(v) if v.len() == 4 && v[2] > 0 && v[3] > 0 => Ok(Rect::new(v[0], v[1], v[2], v[3])),
        _ => Err(format!(
            "expected x,y,w,h as four non-negative integers with w, h > 0, got `{s}`"
        )),
    }
}

impl MeasureArgs {
    /// Validate the flags into the library's options.
    pub fn into_options(self, command_line: Vec<String>) -> Result<MeasureOptions, UsageError> {
        self.check_numbers()?;
        if self.inputs.is_empty() && self.manifest.is_none() {
            return Err(UsageError::NoInputs);
        }
        let backend = match self.backend {
            BackendArg::Rust => orifice::backend::BackendKind::Rust,
            BackendArg::Opencv => orifice::backend::BackendKind::Opencv,
        };
        // A backend missing from this build is a usage error, before any file is touched.
        backend.backend().map_err(UsageError::Backend)?;
        let jobs = jobs(self.jobs)?;
        let config = self.config(backend)?;
        let checkpoint_interval =
            std::time::Duration::try_from_secs_f64(self.checkpoint_interval_s)
                .map_err(|_| UsageError::CheckpointInterval)?;
        Ok(MeasureOptions {
            config,
            inputs: self.inputs,
            manifest: self.manifest,
            out_dir: self.out,
            jobs,
            command_line,
            checkpoint_interval,
            review: review_rows(self.include_review),
            decisions: self.decisions,
            overwrite: self.overwrite,
            resume: self.resume,
            stop: Default::default(),
            imagej_rois: self.imagej_rois.map(|r| match r {
                ImagejRoisArg::Ellipse => RoiOutput::Ellipse,
                ImagejRoisArg::Rim => RoiOutput::Rim,
            }),
            manual_rois: self.rois,
        })
    }

    /// The numeric flags: positive where a size or speed, a percentage where one.
    fn check_numbers(&self) -> Result<(), UsageError> {
        positive(self.scale, "--scale")?;
        if let Some(s) = self.scale {
            orifice::calibrate::check_px_per_mm(s).map_err(UsageError::Scale)?;
        }
        positive(self.velocity, "--velocity")?;
        positive(Some(self.needle_diameter_mm), "--needle-diameter-mm")?;
        positive(Some(self.max_area_se_pct), "--max-area-se-pct")?;
        if !(0.0..100.0).contains(&self.crack_min_depth_pct) {
            return Err(UsageError::CrackDepth(self.crack_min_depth_pct));
        }
        Ok(())
    }

    /// The per-image configuration; a calibration file that cannot be used is a usage error,
    /// before any file is measured.
    fn config(&self, backend: orifice::backend::BackendKind) -> Result<MeasureConfig, UsageError> {
        let calibration = self
            .calibration
            .as_deref()
            .map(orifice::calibrate::file::load)
            .transpose()
            .map_err(|e| UsageError::Calibration(e.to_string()))?;
        Ok(MeasureConfig {
            px_per_mm: self.scale,
            velocity_mm_s: self.velocity,
            needle_diameter_mm: self.needle_diameter_mm,
            segment: SegmentOptions {
                polarity: match self.polarity {
                    PolarityArg::Auto => Polarity::Auto,
                    PolarityArg::Dark => Polarity::Dark,
                    PolarityArg::Bright => Polarity::Bright,
                },
                roi: self.roi,
                expected_radius_px: None,
            },
            max_pixels: self.max_pixels,
            overlays: self.overlays,
            calibration,
            zoom: self.zoom.clone(),
            backend,
            max_area_se_pct: self.max_area_se_pct,
            cracks: !self.no_cracks,
            crack_options: orifice::segment::CrackOptions {
                min_depth_fraction: self.crack_min_depth_pct / 100.0,
            },
            report: !self.no_report,
            manual: Default::default(),
        })
    }
}

/// The worker threads for `--jobs` (the cores when not given), capped at
/// [`orifice::batch::max_jobs`] with a warning.
fn jobs(asked: Option<usize>) -> Result<usize, UsageError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match asked {
        Some(0) => Err(UsageError::NoJobs),
        Some(n) if n > orifice::batch::max_jobs(cores) => {
            let cap = orifice::batch::max_jobs(cores);
            eprintln!(
                "orifice: warning: --jobs {n} is more than {} per core; using {cap} ({cores} \
                 core(s))",
                orifice::batch::MAX_JOBS_PER_CORE
            );
            Ok(cap)
        }
        Some(n) => Ok(n),
        None => Ok(cores),
    }
}

impl FitMethodArg {
    /// The library's method, or why this build does not have it.
    pub fn method(self) -> Result<FitMethod, &'static str> {
        #[cfg(feature = "opencv")]
        use orifice::opencv_backend::OpencvFit;
        match self {
            FitMethodArg::Geometric => Ok(FitMethod::Geometric),
            FitMethodArg::Direct => Ok(FitMethod::Direct),
            #[cfg(feature = "opencv")]
            FitMethodArg::OpencvAms => Ok(FitMethod::Opencv(OpencvFit::Ams)),
            #[cfg(feature = "opencv")]
            FitMethodArg::OpencvDirect => Ok(FitMethod::Opencv(OpencvFit::Direct)),
            #[cfg(feature = "opencv")]
            FitMethodArg::OpencvFitellipse => Ok(FitMethod::Opencv(OpencvFit::FitEllipse)),
            #[cfg(not(feature = "opencv"))]
            FitMethodArg::OpencvAms
            | FitMethodArg::OpencvDirect
            | FitMethodArg::OpencvFitellipse => Err(orifice::backend::OPENCV_NOT_BUILT),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roi_parsing() {
        assert_eq!(
            parse_roi("10, 20,300,400").unwrap(),
            Rect::new(10, 20, 300, 400)
        );
        assert!(parse_roi("1,2,3").is_err());
        assert!(parse_roi("1,2,0,4").is_err());
        assert!(parse_roi("-1,2,3,4").is_err());
    }

    #[test]
    fn the_command_definition_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
