//! `orifice table`: the paper's Table 3 (per-velocity A_M, A_m, A_a and more), the trend test,
//! exports and the plot, from one or more `measurements.csv` files.

use crate::decisions::{Decisions, DecisionsError};
use crate::export::plot::{self, PlotFormat, PlotOptions};
use crate::export::{self, table as fmt, WriteError};
use crate::measurement::{Measurement, Status};
use crate::stats::{self, ReviewRows, TableResult, TableSource};
use serde::Deserialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Output format of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// A Markdown table ending with the trend verdict.
    Markdown,
    /// One row per velocity, the columns of the JSON group objects.
    Csv,
    /// `{"groups": [...], "trend": {...}, "excluded": [...], "notes": [...]}`.
    Json,
    /// A booktabs LaTeX table.
    Latex,
}

/// Typed options of `orifice table`.
#[derive(Debug, Clone)]
pub struct TableOptions {
    /// Measurement files.
    pub inputs: Vec<PathBuf>,
    /// Output format.
    pub format: TableFormat,
    /// Decimals of Markdown and LaTeX numbers.
    pub decimals: usize,
    /// Significance level of the trend test.
    pub alpha: f64,
    /// Write the table here instead of standard output.
    pub out: Option<PathBuf>,
    /// Draw the plot here (SVG or PNG by extension).
    pub plot: Option<PathBuf>,
    /// Whether `review` rows are counted (`--include-review`).
    pub review: ReviewRows,
    /// A decisions file applied to the rows before the statistics (`--decisions`).
    pub decisions: Option<PathBuf>,
}

/// A failure of `orifice table`, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A measurements file is unreadable or malformed.
    #[error("{path}: {message}")]
    Input {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The plot could not be drawn.
    #[error("{path}: {message}")]
    Plot {
        /// The plot file.
        path: String,
        /// Why.
        message: String,
    },
    /// The decisions file is malformed or does not fit the rows.
    #[error(transparent)]
    Decisions(#[from] DecisionsError),
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The columns a measurements file must have for the table.
pub const REQUIRED_COLUMNS: [&str; 5] = ["file", "status", "area_mm2", "r1_mm", "r2_mm"];

/// Read a measurements file for the table: it needs the columns `file`, `status`, `area_mm2`,
/// `r1_mm` and `r2_mm` (Table 3 gives the mean r1 and r2 beside the areas, so a hole counts only
/// with all three); `velocity_mm_s`, `area_se_mm2` and the crack columns `crack_count`,
/// `crack_length_mm` and `crack_span_mm` are read when present, other columns are ignored, so
/// hand-made tables and files from before a column existed work too.
///
/// An area, radius, crack length or span, or a velocity that is negative or not finite is an
/// error naming the line, the row's `file` and the value: such a row would otherwise become
/// A_m, a group of its own or the `unknown` velocity without a word; so is a `crack_count` that
/// is not a whole number. A standard error must be zero or more; `inf` is read,
/// as `measure` writes it for a fit its rim does not determine (the table leaves it out of the
/// mean frame SE).
pub fn read_for_table(path: &Path) -> Result<Vec<Measurement>, TableError> {
    read_for_table_with_header(path).map(|(rows, _)| rows)
}

/// [`read_for_table`], with the file's header: a reader that needs a column the table treats
/// as optional (`orifice toughness` and `crack_length_mm`) can tell a missing column from
/// empty cells.
pub fn read_for_table_with_header(
    path: &Path,
) -> Result<(Vec<Measurement>, csv::StringRecord), TableError> {
    let bad = |message: String| input_error(path, message);
    let (mut r, headers) = export::open_csv(path).map_err(|e| bad(e.to_string()))?;
    let cols = TableColumns::find(&headers, path)?;
    let mut rows = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
        let cells = Cells {
            rec: &rec,
            line,
            file_c: cols.file,
            path,
        };
        rows.push(cells.row(&cols)?);
    }
    Ok((rows, headers))
}

fn input_error(path: &Path, message: String) -> TableError {
    TableError::Input {
        path: path.display().to_string(),
        message,
    }
}

/// Where the columns the table reads are (`None`: an optional column the file lacks).
struct TableColumns {
    file: Option<usize>,
    status: Option<usize>,
    area: Option<usize>,
    velocity: Option<usize>,
    r1: Option<usize>,
    r2: Option<usize>,
    area_se: Option<usize>,
    crack_count: Option<usize>,
    crack_length: Option<usize>,
    crack_span: Option<usize>,
}

impl TableColumns {
    /// The columns in `headers`; an error names the [`REQUIRED_COLUMNS`] missing.
    fn find(headers: &csv::StringRecord, path: &Path) -> Result<Self, TableError> {
        let col = |n: &str| {
            export::csv_column(headers, n, false).map_err(|e| input_error(path, e.to_string()))
        };
        let mut missing = Vec::new();
        for c in REQUIRED_COLUMNS {
            if col(c)?.is_none() {
                missing.push(c);
            }
        }
        if !missing.is_empty() {
            return Err(input_error(
                path,
                format!(
                    "not a measurements file: no column {} (found: {}; the table needs {})",
                    missing.join(", "),
                    headers.iter().collect::<Vec<_>>().join(", "),
                    REQUIRED_COLUMNS.join(", ")
                ),
            ));
        }
        Ok(TableColumns {
            file: col("file")?,
            status: col("status")?,
            area: col("area_mm2")?,
            velocity: col("velocity_mm_s")?,
            r1: col("r1_mm")?,
            r2: col("r2_mm")?,
            area_se: col("area_se_mm2")?,
            crack_count: col("crack_count")?,
            crack_length: col("crack_length_mm")?,
            crack_span: col("crack_span_mm")?,
        })
    }
}

/// The cells of one record, read with errors that name the line (and the row's `file`).
struct Cells<'a> {
    rec: &'a csv::StringRecord,
    /// The line in the file (the header is line 1).
    line: usize,
    file_c: Option<usize>,
    path: &'a Path,
}

impl Cells<'_> {
    fn cell(&self, c: Option<usize>) -> &str {
        c.and_then(|c| self.rec.get(c)).unwrap_or("")
    }

    fn bad(&self, message: String) -> TableError {
        input_error(self.path, message)
    }

    /// The row, from the cells of `cols`.
    fn row(&self, cols: &TableColumns) -> Result<Measurement, TableError> {
        let line = self.line;
        // The status names are serde's, as measurements.csv writes them.
        let status = Status::deserialize(serde::de::value::StrDeserializer::<
            serde::de::value::Error,
        >::new(self.cell(cols.status)))
        .map_err(|e| self.bad(format!("line {line}: status: {e}")))?;
        let velocity = self.magnitude(cols.velocity, "velocity_mm_s")?;
        let mut m = Measurement::empty(self.cell(cols.file), velocity, status);
        m.area_mm2 = self.magnitude(cols.area, "area_mm2")?;
        m.r1_mm = self.magnitude(cols.r1, "r1_mm")?;
        m.r2_mm = self.magnitude(cols.r2, "r2_mm")?;
        m.area_se_mm2 = self.standard_error(cols.area_se, "area_se_mm2")?;
        m.crack_count = match self.cell(cols.crack_count) {
            "" => None,
            s => Some(s.parse::<u32>().map_err(|_| {
                self.bad(format!(
                    "line {line} ({}): crack_count must be a whole number ≥ 0, got `{s}`",
                    self.cell(self.file_c)
                ))
            })?),
        };
        m.crack_length_mm = self.magnitude(cols.crack_length, "crack_length_mm")?;
        m.crack_span_mm = self.magnitude(cols.crack_span, "crack_span_mm")?;
        Ok(m)
    }

    fn number(&self, c: Option<usize>, name: &str) -> Result<Option<f64>, TableError> {
        let s = self.cell(c);
        if s.is_empty() {
            return Ok(None);
        }
        s.parse::<f64>()
            .map(Some)
            .map_err(|_| self.bad(format!("line {}: {name} is not a number: `{s}`", self.line)))
    }

    /// Sizes and speeds: a finite number, zero or more.
    fn magnitude(&self, c: Option<usize>, name: &str) -> Result<Option<f64>, TableError> {
        match self.number(c, name)? {
            Some(v) if !(v.is_finite() && v >= 0.0) => Err(self.bad(format!(
                "line {} ({}): {name} must be a finite number ≥ 0, got `{}`",
                self.line,
                self.cell(self.file_c),
                self.cell(c)
            ))),
            v => Ok(v),
        }
    }

    /// A standard error: ∞ is an undetermined fit's; a negative or NaN one would enter the
    /// mean frame SE.
    fn standard_error(&self, c: Option<usize>, name: &str) -> Result<Option<f64>, TableError> {
        match self.number(c, name)? {
            Some(v) if v.is_nan() || v < 0.0 => Err(self.bad(format!(
                "line {} ({}): {name} must be a number ≥ 0 or inf, got `{}`",
                self.line,
                self.cell(self.file_c),
                self.cell(c)
            ))),
            v => Ok(v),
        }
    }
}

/// Read every measurements file, each with its photos' hashes from the `run.json` beside it
/// (when an orifice run wrote it). A file given twice (the same file by its canonical path) is
/// read once; the warnings for those come back beside the sources.
pub fn read_sources(inputs: &[PathBuf]) -> Result<(Vec<TableSource>, Vec<String>), TableError> {
    let mut sources: Vec<TableSource> = Vec::new();
    let mut warnings = Vec::new();
    let mut read: HashMap<PathBuf, String> = HashMap::new();
    for p in inputs {
        let name = p.display().to_string();
        let canonical = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
        if let Some(first) = read.get(&canonical) {
            warnings.push(format!(
                "warning: {name} is a duplicate of {first}, given before: read once"
            ));
            continue;
        }
        read.insert(canonical, name.clone());
        let dir = p.parent().unwrap_or(Path::new(""));
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        sources.push(TableSource {
            rows: read_for_table(p)?,
            photo_sha256: crate::batch::run_input_hashes(dir),
            name,
        });
    }
    Ok((sources, warnings))
}

/// Render a table result in a format.
pub fn render(t: &TableResult, format: TableFormat, decimals: usize) -> String {
    match format {
        TableFormat::Markdown => fmt::markdown(t, decimals),
        TableFormat::Csv => fmt::csv(t),
        TableFormat::Json => fmt::json(t),
        TableFormat::Latex => fmt::latex(t, decimals),
    }
}

/// Draw the plot of a table into a file (SVG or PNG by its extension).
pub fn write_plot(t: &TableResult, path: &Path) -> Result<(), TableError> {
    let bad = |message: String| TableError::Plot {
        path: path.display().to_string(),
        message,
    };
    let format = PlotFormat::for_path(path).map_err(|e| bad(e.to_string()))?;
    let bytes = plot::plot(
        t,
        &t.areas_by_group,
        &PlotOptions {
            format,
            ..Default::default()
        },
    )
    .map_err(|e| bad(e.to_string()))?;
    export::write_atomic(path, |w| w.write_all(&bytes))?;
    Ok(())
}

/// Run `orifice table`: returns the rendered table (also written to `--out` when given).
///
/// Every input and the decisions file are read, and the decisions applied, before anything is
/// written.
pub fn run(opts: &TableOptions) -> Result<(TableResult, String), TableError> {
    let (mut sources, repeated) = read_sources(&opts.inputs)?;
    if let Some(path) = &opts.decisions {
        Decisions::read(path)?.apply(sources.iter_mut().flat_map(|s| s.rows.iter_mut()))?;
    }
    let mut t = stats::table_from_runs(&sources, opts.alpha, opts.review);
    t.notes.splice(0..0, repeated);
    let text = render(&t, opts.format, opts.decimals);
    if let Some(out) = &opts.out {
        export::write_atomic(out, |w| w.write_all(text.as_bytes()))?;
    }
    if let Some(p) = &opts.plot {
        write_plot(&t, p)?;
    }
    Ok((t, text))
}

/// The files [`write_tables`] writes: Markdown, CSV and JSON, in that order.
pub const TABLE_FILES: [&str; 3] = ["table.md", "table.csv", "table.json"];

/// Write [`TABLE_FILES`] into a folder (what `measure` does at the end of a run with
/// velocities); returns the Markdown.
pub fn write_tables(
    dir: &Path,
    rows: &[Measurement],
    alpha: f64,
    review: ReviewRows,
) -> Result<String, WriteError> {
    let t = stats::table(rows, alpha, review);
    let md = fmt::markdown(&t, 3);
    for (name, text) in TABLE_FILES
        .into_iter()
        .zip([md.clone(), fmt::csv(&t), fmt::json(&t)])
    {
        export::write_atomic(&dir.join(name), |w| w.write_all(text.as_bytes()))?;
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_tables_need_only_five_columns() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        std::fs::write(
            &p,
            "file,status,area_mm2,r1_mm,r2_mm\na,ok,2.5,1,0.8\nb,no_hole,,,\n",
        )
        .unwrap();
        let rows = read_for_table(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].area_mm2, Some(2.5));
        std::fs::write(&p, "file,area\na,2.5\n").unwrap();
        let err = read_for_table(&p).unwrap_err().to_string();
        assert!(
            err.contains("m.csv") && err.contains("status, area_mm2"),
            "{err}"
        );
        std::fs::write(&p, "file,status,area_mm2,r1_mm,r2_mm\na,ok,big,1,1\n").unwrap();
        let err = read_for_table(&p).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("`big`"), "{err}");
    }

    #[test]
    fn every_status_and_the_area_se_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        std::fs::write(
            &p,
            "file,status,area_mm2,area_se_mm2,r1_mm,r2_mm\na,ok,2.5,0.01,1,1\nb,review,2.0,0.3,1,1\n\
             c,no_hole,,,,\nd,rejected,1.0,,1,1\ne,error,,,,\n",
        )
        .unwrap();
        let rows = read_for_table(&p).unwrap();
        let got: Vec<(Status, Option<f64>)> =
            rows.iter().map(|r| (r.status, r.area_se_mm2)).collect();
        assert_eq!(
            got,
            [
                (Status::Ok, Some(0.01)),
                (Status::Review, Some(0.3)),
                (Status::NoHole, None),
                (Status::Rejected, None),
                (Status::Error, None),
            ]
        );
        std::fs::write(&p, "file,status,area_mm2,r1_mm,r2_mm\na,fine,2.5,1,1\n").unwrap();
        let err = read_for_table(&p).unwrap_err().to_string();
        assert!(
            err.contains("m.csv: line 2: status")
                && err.contains("`fine`")
                && err.contains("review"),
            "{err}"
        );
    }

    #[test]
    fn a_negative_or_nan_area_se_is_an_error_and_inf_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        // The input tests/fuzz.rs (csv_measurements_for_table) found: -1e308 was read.
        std::fs::write(
            &p,
            "area_se_mm2,status,r1_mm,area_mm2,r2_mm,file,velocity_mm_s\n-1e308,ok,,,,,",
        )
        .unwrap();
        let err = read_for_table(&p).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("area_se_mm2") && err.contains("`-1e308`"),
            "{err}"
        );
        std::fs::write(
            &p,
            "file,status,area_mm2,area_se_mm2,r1_mm,r2_mm\na,ok,2,NaN,1,1\n",
        )
        .unwrap();
        let err = read_for_table(&p).unwrap_err().to_string();
        assert!(err.contains("line 2 (a)") && err.contains("`NaN`"), "{err}");
        std::fs::write(
            &p,
            "file,status,area_mm2,area_se_mm2,r1_mm,r2_mm\na,review,2,inf,1,1\n",
        )
        .unwrap();
        let rows = read_for_table(&p).unwrap();
        assert_eq!(rows[0].area_se_mm2, Some(f64::INFINITY));
    }
}
