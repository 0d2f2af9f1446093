//! `orifice toughness`: the tissue's mode-I fracture toughness J_ic per insertion velocity, from
//! the fracture work of two insertions at the same spot and the cracks measured on the photos.
//!
//! The paper's section on fracture work (its equation 5) writes the energy released in fracture
//! while the needle advances by δl as δW_r = J_ic(d, v)·a(d)·δl, with J_ic the tissue's mode-I
//! fracture toughness (J/m²) and a the length of the superficial crack. Taking a as constant
//! along the track (one photo per hole gives one a), the sum over the insertion is
//! W = J_ic·a·l, so
//!
//! J_ic = W / (a·l), where
//!
//! * W = ∫(P − P′) dl is the fracture work of [`super::fracture_work`]: P the first insertion's
//!   force, P′ the second's along the cut already made (friction only), resampled on a common
//!   depth grid and integrated by the trapezoid rule over the depth range both curves cover;
//!   here in J (`fracture-work` prints mJ);
//! * a is the mean over the velocity's `ok` frames of each frame's total crack length
//!   (`crack_length_mm`, the sum over its cracks). A frame whose crack search found no crack
//!   counts with a = 0: that is a measurement, and leaving it out would inflate a and lower
//!   J_ic. Frames whose crack columns are empty (`--no-cracks`, an older `measurements.csv`)
//!   are not counted;
//! * l is the insertion depth over which W was integrated: the width of the curves' shared
//!   depth range, or `--depth-mm` when the curves start before the tissue (then W is the same,
//!   since P − P′ is zero before contact, but l must be the depth actually cut).
//!
//! The uncertainty is a's alone, the spread between holes: SE(a) = SD(a)/√n and, to first
//! order for J ∝ 1/a, SE(J) = J·SE(a)/a. The force curves are taken as exact (one pair per
//! velocity gives no spread of W).
//!
//! Nothing is made up: a velocity whose frames show no crack at all (a = 0) has no J_ic (a
//! note says so), and a negative fracture work (the curves swapped) is an error.

use crate::commands::fracture_work::{self, FractureWork};
use crate::commands::table::{self as table_command, TableError, TableFormat};
use crate::export::{self, WriteError};
use crate::measurement::{Measurement, Status};
use crate::stats;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Typed options of `orifice toughness`.
#[derive(Debug, Clone)]
pub struct ToughnessOptions {
    /// The curve list: a CSV with columns `velocity_mm_s, first, second`.
    pub curves: PathBuf,
    /// The `measurements.csv` of a `measure` run.
    pub measurements: PathBuf,
    /// Output format (those of `orifice table`).
    pub format: TableFormat,
    /// Decimals of Markdown and LaTeX numbers.
    pub decimals: usize,
    /// The insertion depth l (mm) instead of the width of the curves' shared depth range.
    pub depth_mm: Option<f64>,
    /// Write the result here (atomically) instead of standard output.
    pub out: Option<PathBuf>,
}

/// One line of the curve list: the two force curves measured at one velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePair {
    /// Insertion velocity (mm/s).
    pub velocity_mm_s: f64,
    /// The first insertion's curve P, as written in the list.
    pub first: String,
    /// The second insertion's curve P′, as written in the list.
    pub second: String,
    /// Its line in the list (the header is line 1).
    pub line: usize,
}

/// A failure of `orifice toughness`, naming the file (and the line where there is one).
#[derive(Debug, thiserror::Error)]
pub enum ToughnessError {
    /// The curve list is unreadable or malformed.
    #[error("{path}: {message}")]
    CurveList {
        /// The curve list.
        path: String,
        /// What is wrong (with the line).
        message: String,
    },
    /// A force curve named on a line of the list is unreadable.
    #[error("{list}: line {line}: {source}")]
    Curve {
        /// The curve list.
        list: String,
        /// The line naming the curve.
        line: usize,
        /// What is wrong, naming the curve file.
        #[source]
        source: fracture_work::CurveError,
    },
    /// The pair of a line has no fracture work (no shared depth range, a work too large for a
    /// number).
    #[error("{list}: line {line}: {first} and {second}: {source}")]
    Work {
        /// The curve list.
        list: String,
        /// The line naming the curves.
        line: usize,
        /// The first curve.
        first: String,
        /// The second curve.
        second: String,
        /// Why there is no work.
        #[source]
        source: fracture_work::WorkError,
    },
    /// The fracture work of a pair is negative: the insertion did less work than the pass
    /// through the cut, so the curves are most likely swapped.
    #[error("{list}: line {line} ({first}, {second}): {warning}")]
    NegativeWork {
        /// The curve list.
        list: String,
        /// The line naming the curves.
        line: usize,
        /// The first curve.
        first: String,
        /// The second curve.
        second: String,
        /// `fracture-work`'s warning, with the work in mJ.
        warning: String,
    },
    /// The measurements file is unreadable or malformed.
    #[error(transparent)]
    Measurements(#[from] TableError),
    /// The measurements file has no crack lengths in mm at all.
    #[error("{path}: {message}")]
    NoCrackLengths {
        /// The measurements file.
        path: String,
        /// Why (no column, no scale, no crack search).
        message: String,
    },
    /// A velocity of the curve list has no `ok` frame in the measurements.
    #[error(
        "{list}: line {line}: no frame with status ok at {velocity_mm_s} mm/s in {measurements} \
         ({rows} row(s) at that velocity)"
    )]
    NoFrames {
        /// The curve list.
        list: String,
        /// The line of the velocity.
        line: usize,
        /// The velocity (mm/s).
        velocity_mm_s: f64,
        /// The measurements file.
        measurements: String,
        /// Rows at the velocity in any status.
        rows: usize,
    },
    /// An input could not be read again to be hashed for the record.
    #[error("{path}: cannot read: {source}")]
    Hash {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The crack lengths of one velocity's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrackLengths {
    /// Frames counted.
    pub n: usize,
    /// Frames with at least one crack (a > 0).
    pub n_cracked: usize,
    /// Mean of the frames' total crack lengths, a (mm).
    pub mean_mm: f64,
    /// Sample standard deviation (divisor n − 1; mm); `None` for one frame.
    pub sd_mm: Option<f64>,
    /// Standard error of the mean, SD/√n (mm); `None` for one frame.
    pub se_mm: Option<f64>,
}

/// The mean crack length a and its spread, from the frames' total crack lengths (mm); `None`
/// without any frame.
pub fn crack_length_stats(crack_length_mm: &[f64]) -> Option<CrackLengths> {
    let n = crack_length_mm.len();
    if n == 0 {
        return None;
    }
    let mean_mm = stats::mean(crack_length_mm);
    let sd_mm = (n >= 2).then(|| stats::sample_sd(crack_length_mm, mean_mm));
    Some(CrackLengths {
        n,
        n_cracked: crack_length_mm.iter().filter(|&&a| a > 0.0).count(),
        mean_mm,
        sd_mm,
        se_mm: sd_mm.map(|sd| sd / (n as f64).sqrt()),
    })
}

/// The fracture work in J (SI, for J/m²): `fracture-work` integrates N·mm = mJ.
pub fn fracture_work_j(work: &FractureWork) -> f64 {
    work.fracture_work_mj / 1000.0
}

/// J_ic = W / (a·l) in J/m², from W in J and a and l in mm (each converted to m): the paper's
/// equation 5, δW_r = J_ic·a·δl, summed over the insertion depth with a constant a.
pub fn toughness_j_m2(fracture_work_j: f64, crack_length_mm: f64, depth_mm: f64) -> f64 {
    fracture_work_j / (crack_length_mm / 1000.0 * (depth_mm / 1000.0))
}

/// The standard error of J_ic from that of the mean crack length alone: J ∝ 1/a, so to first
/// order SE(J)/J = SE(a)/a.
pub fn toughness_se_j_m2(
    toughness_j_m2: f64,
    crack_length_mm: f64,
    crack_length_se_mm: f64,
) -> f64 {
    toughness_j_m2.abs() * crack_length_se_mm / crack_length_mm
}

/// One velocity's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToughnessRow {
    /// Insertion velocity (mm/s).
    pub velocity_mm_s: f64,
    /// `ok` frames with a crack length, the n of the mean a.
    pub n: usize,
    /// Of those, frames with at least one crack.
    pub n_cracked: usize,
    /// The mean total crack length per frame, a (mm); `None` when no frame has one.
    pub crack_length_mean_mm: Option<f64>,
    /// Sample standard deviation of the frames' crack lengths (mm).
    pub crack_length_sd_mm: Option<f64>,
    /// Standard error of a, SD/√n (mm).
    pub crack_length_se_mm: Option<f64>,
    /// W = ∫(P − P′) dl over the curves' shared depth range (J).
    pub fracture_work_j: f64,
    /// Start of the curves' shared depth range, where the integral starts (mm).
    pub depth_from_mm: f64,
    /// End of the curves' shared depth range (mm).
    pub depth_to_mm: f64,
    /// The insertion depth l of J = W/(a·l): `depth_to_mm − depth_from_mm`, or `--depth-mm`.
    pub depth_mm: f64,
    /// J_ic = W/(a·l) (J/m²); `None` when a is 0 or unknown.
    pub toughness_j_m2: Option<f64>,
    /// Standard error of J_ic from that of a (J/m²); `None` for one frame.
    pub toughness_se_j_m2: Option<f64>,
    /// The first insertion's curve P, as named in the curve list.
    pub first: String,
    /// The second insertion's curve P′, as named in the curve list.
    pub second: String,
}

/// Everything `orifice toughness` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToughnessResult {
    /// One row per line of the curve list, in ascending velocity.
    pub groups: Vec<ToughnessRow>,
    /// Why a value is missing, and what was left out.
    pub notes: Vec<String>,
    /// The curve list read.
    pub curves: String,
    /// The measurements file read.
    pub measurements: String,
    /// `--depth-mm`, when it replaced the curves' depth range as l.
    pub depth_mm_override: Option<f64>,
    /// Every file read (the list, each curve, the measurements), with its SHA-256, so the
    /// result can be traced to its inputs.
    pub inputs: Vec<InputFile>,
    /// The orifice that computed it (version, commit, features).
    pub version: String,
}

/// A file read, and its SHA-256 (lower-case hex).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputFile {
    /// The path, as given or joined to the curve list's folder.
    pub path: String,
    /// The SHA-256 of its bytes.
    pub sha256: String,
}

fn input_file(path: &Path) -> Result<InputFile, ToughnessError> {
    let sha256 = crate::image_io::sha256_of_file(path).map_err(|source| ToughnessError::Hash {
        path: path.display().to_string(),
        source,
    })?;
    Ok(InputFile {
        path: path.display().to_string(),
        sha256,
    })
}

/// The velocity as a map key (−0 folded into +0), the way Table 3 groups rows.
fn velocity_bits(v: f64) -> u64 {
    (v + 0.0).to_bits()
}

/// Read the curve list: a CSV with the columns `velocity_mm_s`, `first` and `second` (other
/// columns ignored), one line per velocity. A velocity must be a positive number and appear
/// once; both curve names must be given.
pub fn read_curve_list(path: &Path) -> Result<Vec<CurvePair>, ToughnessError> {
    let bad = |message: String| ToughnessError::CurveList {
        path: path.display().to_string(),
        message,
    };
    let (mut r, headers) = export::open_csv(path).map_err(|e| bad(e.to_string()))?;
    let col = |n: &str| export::csv_column(&headers, n, false).map_err(|e| bad(e.to_string()));
    let (Some(vc), Some(fc), Some(sc)) = (col("velocity_mm_s")?, col("first")?, col("second")?)
    else {
        return Err(bad(format!(
            "needs the columns velocity_mm_s, first and second (found: {})",
            headers.iter().collect::<Vec<_>>().join(", ")
        )));
    };
    let mut pairs: Vec<CurvePair> = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let cell = |c: usize| rec.get(c).unwrap_or("");
        let velocity_mm_s = cell(vc)
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| {
                bad(format!(
                    "line {line}: velocity_mm_s must be a positive number, got `{}`",
                    cell(vc)
                ))
            })?;
        if let Some(p) = pairs
            .iter()
            .find(|p| velocity_bits(p.velocity_mm_s) == velocity_bits(velocity_mm_s))
        {
            return Err(bad(format!(
                "line {line}: {velocity_mm_s} mm/s is listed twice (first on line {})",
                p.line
            )));
        }
        let name = |c: usize, what: &str| match cell(c) {
            "" => Err(bad(format!("line {line}: empty `{what}`"))),
            s => Ok(s.to_string()),
        };
        pairs.push(CurvePair {
            velocity_mm_s,
            first: name(fc, "first")?,
            second: name(sc, "second")?,
            line,
        });
    }
    if pairs.is_empty() {
        return Err(bad("lists no velocity".into()));
    }
    pairs.sort_by(|a, b| a.velocity_mm_s.total_cmp(&b.velocity_mm_s));
    Ok(pairs)
}

/// The fracture work of one line of the list, its curves read relative to the list's folder
/// exactly as `orifice fracture-work` reads them; a negative work is an error.
pub fn pair_work(list: &Path, pair: &CurvePair) -> Result<FractureWork, ToughnessError> {
    let base = list.parent().unwrap_or(Path::new(""));
    let read = |file: &str| {
        fracture_work::read_curve(&base.join(file)).map_err(|source| ToughnessError::Curve {
            list: list.display().to_string(),
            line: pair.line,
            source,
        })
    };
    let (first, second) = (read(&pair.first)?, read(&pair.second)?);
    let work =
        fracture_work::fracture_work(&first, &second).map_err(|source| ToughnessError::Work {
            list: list.display().to_string(),
            line: pair.line,
            first: pair.first.clone(),
            second: pair.second.clone(),
            source,
        })?;
    if work.fracture_work_mj < 0.0 {
        // fracture-work's own warning, which names its flags; here they are the list's columns.
        return Err(ToughnessError::NegativeWork {
            list: list.display().to_string(),
            line: pair.line,
            first: pair.first.clone(),
            second: pair.second.clone(),
            warning: work
                .warnings
                .join("; ")
                .replace("--first and --second", "`first` and `second`"),
        });
    }
    Ok(work)
}

/// Check that the measurements carry crack lengths in mm at all, and say why not: no
/// `crack_length_mm` column (a file from before crack detection), cracks counted but no
/// lengths in mm (no scale), or every crack column empty (the search was off).
pub fn check_crack_lengths(
    path: &Path,
    columns: &csv::StringRecord,
    rows: &[Measurement],
) -> Result<(), ToughnessError> {
    let bad = |message: &str| ToughnessError::NoCrackLengths {
        path: path.display().to_string(),
        message: message.to_string(),
    };
    if !columns.iter().any(|c| c == "crack_length_mm") {
        return Err(bad(
            "no column crack_length_mm: measured before crack detection? Measure the frames \
             again with `orifice measure`",
        ));
    }
    let ok = || rows.iter().filter(|r| r.status == Status::Ok);
    if ok().any(|r| r.crack_length_mm.is_some()) {
        return Ok(());
    }
    if ok().any(|r| r.crack_count.is_some()) {
        return Err(bad(
            "no scale: crack lengths in mm are empty (measure with --scale or --calibration)",
        ));
    }
    Err(bad(
        "no ok frame has crack columns (measured with --no-cracks, or by an orifice without \
         crack detection): J_ic needs the crack length a",
    ))
}

/// One velocity's row: the mean crack length of its `ok` frames, W and J_ic, with a note for
/// what is left out or undefined.
fn velocity_row(
    pair: &CurvePair,
    work: &FractureWork,
    frames: &[&Measurement],
    depth_mm: Option<f64>,
    measurements: &str,
    notes: &mut Vec<String>,
) -> ToughnessRow {
    let v = pair.velocity_mm_s;
    let lengths: Vec<f64> = frames.iter().filter_map(|r| r.crack_length_mm).collect();
    let without = frames.len() - lengths.len();
    if without > 0 && !lengths.is_empty() {
        notes.push(format!(
            "{v} mm/s: {without} of {} ok frame(s) in {measurements} have no crack_length_mm \
             and are not counted in a",
            frames.len()
        ));
    }
    let a = crack_length_stats(&lengths);
    let fracture_work_j = fracture_work_j(work);
    let depth_mm = depth_mm.unwrap_or(work.depth_to_mm - work.depth_from_mm);
    let (toughness, se) = match a {
        None => {
            notes.push(format!(
                "{v} mm/s: none of its {} ok frame(s) in {measurements} has a crack_length_mm \
                 (no scale, or no crack search): no J_ic",
                frames.len()
            ));
            (None, None)
        }
        Some(a) if a.mean_mm == 0.0 => {
            notes.push(format!(
                "{v} mm/s: no crack in any of its {} frame(s) in {measurements} (a = 0): J_ic \
                 is undefined",
                a.n
            ));
            (None, None)
        }
        Some(a) => {
            let j = toughness_j_m2(fracture_work_j, a.mean_mm, depth_mm);
            (
                Some(j),
                a.se_mm.map(|se| toughness_se_j_m2(j, a.mean_mm, se)),
            )
        }
    };
    ToughnessRow {
        velocity_mm_s: v,
        n: a.map_or(0, |a| a.n),
        n_cracked: a.map_or(0, |a| a.n_cracked),
        crack_length_mean_mm: a.map(|a| a.mean_mm),
        crack_length_sd_mm: a.and_then(|a| a.sd_mm),
        crack_length_se_mm: a.and_then(|a| a.se_mm),
        fracture_work_j,
        depth_from_mm: work.depth_from_mm,
        depth_to_mm: work.depth_to_mm,
        depth_mm,
        toughness_j_m2: toughness,
        toughness_se_j_m2: se,
        first: pair.first.clone(),
        second: pair.second.clone(),
    }
}

/// Notes on the measured velocities that the curve list does not name, and on rows without a
/// velocity: they get no J_ic.
fn unlisted_velocities(
    rows: &[Measurement],
    pairs: &[CurvePair],
    measurements: &str,
    list: &str,
) -> Vec<String> {
    let mut counts: Vec<(f64, usize)> = Vec::new();
    let mut unknown = 0;
    for r in rows.iter().filter(|r| r.status == Status::Ok) {
        let Some(v) = r.velocity_mm_s else {
            unknown += 1;
            continue;
        };
        if pairs
            .iter()
            .any(|p| velocity_bits(p.velocity_mm_s) == velocity_bits(v))
        {
            continue;
        }
        match counts
            .iter_mut()
            .find(|(w, _)| velocity_bits(*w) == velocity_bits(v))
        {
            Some((_, n)) => *n += 1,
            None => counts.push((v, 1)),
        }
    }
    counts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut notes: Vec<String> = counts
        .into_iter()
        .map(|(v, n)| {
            format!(
                "{measurements}: {v} mm/s is measured ({n} ok frame(s)) but not in {list}: no \
                 J_ic for it"
            )
        })
        .collect();
    if unknown > 0 {
        notes.push(format!(
            "{measurements}: {unknown} ok frame(s) without a velocity are not used"
        ));
    }
    notes
}

/// J_ic per velocity of the curve list, from the rows of a measurements file (`columns` its
/// header). Every pair's work is computed, and every velocity checked, before a result.
pub fn toughness(
    list: &Path,
    pairs: &[CurvePair],
    measurements: &Path,
    columns: &csv::StringRecord,
    rows: &[Measurement],
    depth_mm: Option<f64>,
) -> Result<ToughnessResult, ToughnessError> {
    check_crack_lengths(measurements, columns, rows)?;
    let (list_name, measurements_name) = (
        list.display().to_string(),
        measurements.display().to_string(),
    );
    let mut groups = Vec::new();
    let mut notes = Vec::new();
    let mut inputs = vec![input_file(list)?];
    let base = list.parent().unwrap_or(Path::new(""));
    for pair in pairs {
        let at_velocity = |r: &&Measurement| {
            r.velocity_mm_s
                .is_some_and(|v| velocity_bits(v) == velocity_bits(pair.velocity_mm_s))
        };
        let frames: Vec<&Measurement> = rows
            .iter()
            .filter(at_velocity)
            .filter(|r| r.status == Status::Ok)
            .collect();
        if frames.is_empty() {
            return Err(ToughnessError::NoFrames {
                list: list_name,
                line: pair.line,
                velocity_mm_s: pair.velocity_mm_s,
                measurements: measurements_name,
                rows: rows.iter().filter(at_velocity).count(),
            });
        }
        let work = pair_work(list, pair)?;
        inputs.push(input_file(&base.join(&pair.first))?);
        inputs.push(input_file(&base.join(&pair.second))?);
        groups.push(velocity_row(
            pair,
            &work,
            &frames,
            depth_mm,
            &measurements_name,
            &mut notes,
        ));
    }
    notes.extend(unlisted_velocities(
        rows,
        pairs,
        &measurements_name,
        &list_name,
    ));
    inputs.push(input_file(measurements)?);
    Ok(ToughnessResult {
        groups,
        notes,
        curves: list_name,
        measurements: measurements_name,
        depth_mm_override: depth_mm,
        inputs,
        version: crate::build_info::version(),
    })
}

/// Render a result in one of the table's formats.
pub fn render(t: &ToughnessResult, format: TableFormat, decimals: usize) -> String {
    use crate::export::toughness as fmt;
    match format {
        TableFormat::Markdown => fmt::markdown(t, decimals),
        TableFormat::Csv => fmt::csv(t),
        TableFormat::Json => fmt::json(t),
        TableFormat::Latex => fmt::latex(t, decimals),
    }
}

/// Run `orifice toughness`: every input is read and every velocity computed before the result
/// is rendered and, with `--out`, written atomically (as `orifice table` writes).
pub fn run(opts: &ToughnessOptions) -> Result<(ToughnessResult, String), ToughnessError> {
    let pairs = read_curve_list(&opts.curves)?;
    let (rows, columns) = table_command::read_for_table_with_header(&opts.measurements)?;
    let t = toughness(
        &opts.curves,
        &pairs,
        &opts.measurements,
        &columns,
        &rows,
        opts.depth_mm,
    )?;
    let text = render(&t, opts.format, opts.decimals);
    if let Some(out) = &opts.out {
        export::write_atomic(out, |w| w.write_all(text.as_bytes()))?;
    }
    Ok((t, text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::fracture_work::ForceCurve;

    fn line(points: &[(f64, f64)]) -> ForceCurve {
        ForceCurve {
            depth_mm: points.iter().map(|p| p.0).collect(),
            force_n: points.iter().map(|p| p.1).collect(),
        }
    }

    fn frame(file: &str, v: f64, crack_length_mm: Option<f64>) -> Measurement {
        let mut m = Measurement::empty(file, Some(v), Status::Ok);
        m.crack_count = crack_length_mm.map(|a| u32::from(a > 0.0));
        m.crack_length_mm = crack_length_mm;
        m
    }

    #[test]
    fn an_unreadable_curve_and_a_pair_without_work_are_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        let list = dir.path().join("curves.csv");
        std::fs::write(dir.path().join("a.csv"), "depth_mm,force_n\n0,1\n1,2\n").unwrap();
        std::fs::write(dir.path().join("b.csv"), "depth_mm,force_n\n5,1\n6,2\n").unwrap();
        let pair = |first: &str, second: &str| CurvePair {
            velocity_mm_s: 4.0,
            first: first.into(),
            second: second.into(),
            line: 2,
        };
        let e = pair_work(&list, &pair("a.csv", "none.csv")).unwrap_err();
        assert!(
            matches!(&e, ToughnessError::Curve { line: 2, source: fracture_work::CurveError::Csv { path, .. }, .. }
                if path.ends_with("none.csv")),
            "{e}"
        );
        let e = pair_work(&list, &pair("a.csv", "b.csv")).unwrap_err();
        assert!(
            matches!(
                &e,
                ToughnessError::Work {
                    line: 2,
                    source: fracture_work::WorkError::NoCommonRange { .. },
                    ..
                }
            ),
            "{e}"
        );
        let text = e.to_string();
        assert!(
            text.starts_with(&format!(
                "{}: line 2: a.csv and b.csv: the two curves share",
                list.display()
            )),
            "{text}"
        );
    }

    #[test]
    fn toughness_of_a_hand_computed_case() {
        // P = 0.1·x + 0.5 N and P′ = 0.05·x N over 0–20 mm, both linear, so the trapezoid rule
        // is exact: ∫(P − P′) dx = ∫(0.05·x + 0.5) dx = 0.025·20² + 0.5·20 = 10 + 10 = 20 N·mm
        // = 20 mJ = 0.02 J, over l = 20 mm = 0.02 m.
        let p = line(&[(0.0, 0.5), (20.0, 2.5)]);
        let q = line(&[(0.0, 0.0), (10.0, 0.5), (20.0, 1.0)]);
        let w = fracture_work::fracture_work(&p, &q).unwrap();
        let w_j = fracture_work_j(&w);
        assert!((w_j - 0.02).abs() < 1e-15, "{w_j}");
        // Crack lengths of four frames 1, 2, 3, 0 mm (the last has no crack, a measured 0):
        // a = 1.5 mm, SD = √((0.25 + 0.25 + 2.25 + 2.25)/3) = √(5/3) mm,
        // SE = SD/2 = √(5/12) ≈ 0.645497 mm.
        let a = crack_length_stats(&[1.0, 2.0, 3.0, 0.0]).unwrap();
        assert_eq!((a.n, a.n_cracked, a.mean_mm), (4, 3, 1.5));
        assert!((a.se_mm.unwrap() - (5.0f64 / 12.0).sqrt()).abs() < 1e-15);
        // J = W/(a·l) = 0.02 J / (1.5e-3 m · 0.02 m) = 0.02/3e-5 = 666.67 J/m²;
        // SE_J = J·SE_a/a = 666.67 · 0.645497/1.5 = 286.888 J/m².
        let j = toughness_j_m2(w_j, a.mean_mm, w.depth_to_mm - w.depth_from_mm);
        assert!((j - 2000.0 / 3.0).abs() < 1e-9, "{j}");
        let se = toughness_se_j_m2(j, a.mean_mm, a.se_mm.unwrap());
        assert!(
            (se - 2000.0 / 3.0 * (5.0f64 / 12.0).sqrt() / 1.5).abs() < 1e-9,
            "{se}"
        );
        assert!((se - 286.888).abs() < 1e-3, "{se}");
    }

    #[test]
    fn one_frame_has_no_spread_and_none_has_no_mean() {
        let a = crack_length_stats(&[2.0]).unwrap();
        assert_eq!((a.sd_mm, a.se_mm), (None, None));
        assert_eq!(crack_length_stats(&[]), None);
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn rows_without_cracks_count_as_zero_and_all_zero_gives_no_number() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "p.csv", "depth_mm,force_n\n0,0.5\n20,2.5\n");
        write(dir.path(), "q.csv", "depth_mm,force_n\n0,0\n20,1\n");
        let list = write(
            dir.path(),
            "curves.csv",
            "velocity_mm_s,first,second\n40,p.csv,q.csv\n4,p.csv,q.csv\n",
        );
        let pairs = read_curve_list(&list).unwrap();
        assert_eq!(pairs[0].velocity_mm_s, 4.0, "sorted by velocity");
        assert_eq!(pairs[0].line, 3);
        let rows = vec![
            frame("v4/a.jpg", 4.0, Some(2.0)),
            frame("v4/b.jpg", 4.0, Some(0.0)),
            frame("v4/c.jpg", 4.0, None),
            frame("v40/a.jpg", 40.0, Some(0.0)),
            frame("v80/a.jpg", 80.0, Some(1.0)),
        ];
        let columns = csv::StringRecord::from(crate::measurement::COLUMNS.to_vec());
        let m = dir.path().join("measurements.csv");
        crate::export::write_measurements(&m, &rows).unwrap();
        let t = toughness(&list, &pairs, &m, &columns, &rows, Some(10.0)).unwrap();
        // 4 mm/s: a = (2 + 0)/2 = 1 mm, l = 10 mm: J = 0.02/(1e-3·1e-2) = 2000 J/m².
        let g = &t.groups[0];
        assert_eq!(
            (g.n, g.n_cracked, g.crack_length_mean_mm),
            (2, 1, Some(1.0))
        );
        assert!((g.toughness_j_m2.unwrap() - 2000.0).abs() < 1e-9, "{g:?}");
        // SE_a = SD/√2 = √2/√2 = 1 mm, SE_J = 2000·1/1 = 2000.
        assert!(
            (g.toughness_se_j_m2.unwrap() - 2000.0).abs() < 1e-9,
            "{g:?}"
        );
        assert_eq!(g.depth_mm, 10.0);
        // 40 mm/s: a = 0, no number.
        assert_eq!(t.groups[1].crack_length_mean_mm, Some(0.0));
        assert_eq!(t.groups[1].toughness_j_m2, None);
        let notes = t.notes.join("\n");
        assert!(
            notes.contains("40 mm/s: no crack in any of its 1 frame(s)"),
            "{notes}"
        );
        assert!(notes.contains("4 mm/s: 1 of 3 ok frame(s)"), "{notes}");
        assert!(
            notes.contains("80 mm/s is measured (1 ok frame(s)) but not in"),
            "{notes}"
        );
    }
}
