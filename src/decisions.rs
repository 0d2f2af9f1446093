//! Manual decisions: a person's verdict on rows after looking at their overlays, applied to the
//! rows before Table 3 instead of editing `measurements.csv` by hand.
//!
//! A decisions file is a CSV whose first line is the header `file,decision` with an optional
//! `note` column (column names and decisions are case-insensitive, cells are trimmed; any
//! other column is an error, so a misspelt `note` is not dropped silently):
//!
//! ```text
//! file,decision,note
//! v040/hole_0003.jpg,accept,rim checked on the overlay
//! v100/hole_0007.jpg,reject,hair across the hole
//! ```
//!
//! * `accept` turns a `review` row into `ok`, keeping its reason and appending
//!   `; accepted by decision[: note]` to the message; accepting an `ok` row changes nothing.
//!   A `no_hole`, `rejected` or `error` row has no measurement to accept: an error.
//! * `reject` turns any row into `rejected` (left out of Table 3 and listed), appending
//!   `rejected by decision[: note]` to the message; rejecting a `rejected` row changes nothing.
//!
//! So applying the same file twice (`measure --decisions`, then `table --decisions` on its
//! output) gives the same rows. A file decided twice, or a decision naming a file that is not
//! among the rows, is an error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::measurement::{Measurement, Status};

/// What a person decided about one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The measurement is good: a `review` row becomes `ok`.
    Accept,
    /// The measurement is not to be used: the row becomes `rejected`.
    Reject,
}

/// One line of a decisions file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decision {
    /// The row's `file`, exactly as in `measurements.csv`.
    pub file: String,
    /// Accept or reject.
    pub verdict: Verdict,
    /// Why (may be empty); recorded in the row's message.
    pub note: String,
    /// The line of the decisions file (1 is the header), for error messages.
    pub line: usize,
}

/// A decisions file, read and checked (one decision per file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decisions {
    /// Where it was read from.
    pub path: PathBuf,
    /// SHA-256 of the bytes read, for the run record.
    pub sha256: String,
    /// The decisions, in file order.
    pub decisions: Vec<Decision>,
}

/// How many rows a set of decisions changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Applied {
    /// `review` rows that became `ok`.
    pub accepted: usize,
    /// Rows that became `rejected`.
    pub rejected: usize,
}

/// A decisions file that cannot be read or applied; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DecisionsError {
    /// The file cannot be read.
    #[error("cannot read decisions file {}: {source}", path.display())]
    Read {
        /// The decisions file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not CSV, or a line has the wrong number of cells.
    #[error("{}: line {line}: {message}", path.display())]
    Malformed {
        /// The decisions file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// What the CSV reader said.
        message: String,
    },
    /// The header lacks a required column.
    #[error(
        "{}: not a decisions file: no column `{column}` (the first line must be the header \
         `file,decision` or `file,decision,note`; found: {found})",
        path.display()
    )]
    MissingColumn {
        /// The decisions file.
        path: PathBuf,
        /// The missing column.
        column: &'static str,
        /// The header as read.
        found: String,
    },
    /// The header has a column that is neither `file`, `decision` nor `note`, or one twice.
    #[error(
        "{}: unexpected column `{column}` (a decisions file has the columns file, decision \
         and optionally note, each once)",
        path.display()
    )]
    UnexpectedColumn {
        /// The decisions file.
        path: PathBuf,
        /// The column.
        column: String,
    },
    /// A line has an empty `file`.
    #[error("{}: line {line}: empty `file`", path.display())]
    EmptyFile {
        /// The decisions file.
        path: PathBuf,
        /// The line.
        line: usize,
    },
    /// A `decision` cell that is neither `accept` nor `reject`.
    #[error("{}: line {line}: decision must be accept or reject, got `{value}`", path.display())]
    BadDecision {
        /// The decisions file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// The cell.
        value: String,
    },
    /// The same file is decided on two lines.
    #[error(
        "{}: line {line}: `{file}` is decided twice (first on line {first_line})",
        path.display()
    )]
    Duplicate {
        /// The decisions file.
        path: PathBuf,
        /// The second line.
        line: usize,
        /// The first line.
        first_line: usize,
        /// The file decided twice.
        file: String,
    },
    /// A decision names a file that is not among the rows.
    #[error(
        "{}: line {line}: `{file}` is not in the batch (decisions name files exactly as the \
         `file` column of measurements.csv does)",
        path.display()
    )]
    UnknownFile {
        /// The decisions file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// The file named.
        file: String,
    },
    /// `accept` on a row that has no measurement to accept.
    #[error(
        "{}: line {line}: cannot accept `{file}`: its status is {status} (only review rows \
         are accepted; reject it or remove the line)",
        path.display()
    )]
    NothingToAccept {
        /// The decisions file.
        path: PathBuf,
        /// The line.
        line: usize,
        /// The row's file.
        file: String,
        /// The row's status.
        status: Status,
    },
}

/// The columns a decisions file may have.
const COLUMNS: [&str; 3] = ["file", "decision", "note"];

impl Decisions {
    /// Read and check a decisions file.
    pub fn read(path: &Path) -> Result<Self, DecisionsError> {
        let bytes = std::fs::read(path).map_err(|source| DecisionsError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes, path)
    }

    /// Parse the bytes of a decisions file read from `path` (named in errors).
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, DecisionsError> {
        let malformed = |e: csv::Error| malformed(bytes, path, e);
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(bytes);
        let headers = reader.headers().map_err(malformed)?.clone();
        let (file_c, decision_c, note_c) = columns(&headers, path)?;
        let mut first_line: HashMap<String, usize> = HashMap::new();
        let mut decisions = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(malformed)?;
            let line = rec.position().map_or(0, |p| line_at(bytes, p));
            let cell = |c: usize| rec.get(c).unwrap_or("");
            let file = cell(file_c).to_string();
            if file.is_empty() {
                return Err(DecisionsError::EmptyFile {
                    path: path.to_path_buf(),
                    line,
                });
            }
            let verdict = verdict(cell(decision_c), path, line)?;
            if let Some(&first) = first_line.get(&file) {
                return Err(DecisionsError::Duplicate {
                    path: path.to_path_buf(),
                    line,
                    first_line: first,
                    file,
                });
            }
            first_line.insert(file.clone(), line);
            decisions.push(Decision {
                file,
                verdict,
                note: note_c.map(cell).unwrap_or("").to_string(),
                line,
            });
        }
        Ok(Decisions {
            path: path.to_path_buf(),
            sha256: crate::image_io::sha256_hex(bytes),
            decisions,
        })
    }

    /// Check that every decision names one of `files` (before a batch is measured, so a typo
    /// stops the run before minutes are spent on it).
    pub fn check_files<'a>(
        &self,
        files: impl IntoIterator<Item = &'a str>,
    ) -> Result<(), DecisionsError> {
        let files: std::collections::HashSet<&str> = files.into_iter().collect();
        match self
            .decisions
            .iter()
            .find(|d| !files.contains(d.file.as_str()))
        {
            Some(d) => Err(DecisionsError::UnknownFile {
                path: self.path.clone(),
                line: d.line,
                file: d.file.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Apply the decisions to the rows (every row with a decided `file`, in whichever input it
    /// is). All or nothing: when a decision cannot be applied, no row is changed.
    pub fn apply<'a>(
        &self,
        rows: impl IntoIterator<Item = &'a mut Measurement>,
    ) -> Result<Applied, DecisionsError> {
        let mut rows: Vec<&mut Measurement> = rows.into_iter().collect();
        let by_file: HashMap<&str, &Decision> = self
            .decisions
            .iter()
            .map(|d| (d.file.as_str(), d))
            .collect();
        self.check_files(rows.iter().map(|r| r.file.as_str()))?;
        for row in &rows {
            if let Some(d) = by_file.get(row.file.as_str()) {
                let acceptable = matches!(row.status, Status::Ok | Status::Review);
                if d.verdict == Verdict::Accept && !acceptable {
                    return Err(DecisionsError::NothingToAccept {
                        path: self.path.clone(),
                        line: d.line,
                        file: d.file.clone(),
                        status: row.status,
                    });
                }
            }
        }
        let mut applied = Applied::default();
        for row in rows.iter_mut() {
            let Some(d) = by_file.get(row.file.as_str()) else {
                continue;
            };
            let (to, what) = match (d.verdict, row.status) {
                (Verdict::Accept, Status::Review) => {
                    applied.accepted += 1;
                    (Status::Ok, "accepted by decision")
                }
                (Verdict::Reject, s) if s != Status::Rejected => {
                    applied.rejected += 1;
                    (Status::Rejected, "rejected by decision")
                }
                _ => continue,
            };
            row.status = to;
            let mut entry = what.to_string();
            if !d.note.is_empty() {
                entry = format!("{entry}: {}", d.note);
            }
            row.message = if row.message.is_empty() {
                entry
            } else {
                format!("{}; {entry}", row.message)
            };
        }
        Ok(applied)
    }
}

/// The line (from 1) an editor shows for a record at `p` in `bytes`.
///
/// The csv crate counts neither blank lines nor them in a record's position, which starts where
/// the blank lines before it do: skip those and count the line ends before the record. `\n`,
/// `\r\n` and a lone `\r` (old Mac files) each end a line, as each ends a record for the csv
/// crate.
fn line_at(bytes: &[u8], p: &csv::Position) -> usize {
    let mut start = (p.byte() as usize).min(bytes.len());
    while start < bytes.len() && matches!(bytes[start], b'\r' | b'\n') {
        start += 1;
    }
    let ends_line =
        |i: usize| bytes[i] == b'\n' || (bytes[i] == b'\r' && bytes.get(i + 1) != Some(&b'\n'));
    1 + (0..start).filter(|&i| ends_line(i)).count()
}

/// A CSV error of the decisions file, at its line.
fn malformed(bytes: &[u8], path: &Path, e: csv::Error) -> DecisionsError {
    DecisionsError::Malformed {
        path: path.to_path_buf(),
        line: e.position().map_or(1, |p| line_at(bytes, p)),
        message: match e.kind() {
            csv::ErrorKind::UnequalLengths {
                expected_len, len, ..
            } => format!("{len} cell(s) where the header has {expected_len}"),
            _ => e.to_string(),
        },
    }
}

/// The positions of the `file`, `decision` and (optional) `note` columns, in any case and
/// order; any other column, or one given twice, is an error.
fn columns(
    headers: &csv::StringRecord,
    path: &Path,
) -> Result<(usize, usize, Option<usize>), DecisionsError> {
    let mut col = [None; COLUMNS.len()];
    let mut unexpected = None;
    for (i, h) in headers.iter().enumerate() {
        match COLUMNS.iter().position(|c| c.eq_ignore_ascii_case(h)) {
            Some(k) if col[k].is_none() => col[k] = Some(i),
            _ => {
                unexpected.get_or_insert(h);
            }
        }
    }
    // A missing column first: a file without its header line has two "unexpected" ones.
    let required = |k: usize| {
        col[k].ok_or_else(|| DecisionsError::MissingColumn {
            path: path.to_path_buf(),
            column: COLUMNS[k],
            found: headers.iter().collect::<Vec<_>>().join(", "),
        })
    };
    let found = (required(0)?, required(1)?, col[2]);
    if let Some(h) = unexpected {
        return Err(DecisionsError::UnexpectedColumn {
            path: path.to_path_buf(),
            column: h.to_string(),
        });
    }
    Ok(found)
}

/// A `decision` cell: `accept` or `reject`, in any case.
fn verdict(value: &str, path: &Path, line: usize) -> Result<Verdict, DecisionsError> {
    if value.eq_ignore_ascii_case("accept") {
        Ok(Verdict::Accept)
    } else if value.eq_ignore_ascii_case("reject") {
        Ok(Verdict::Reject)
    } else {
        Err(DecisionsError::BadDecision {
            path: path.to_path_buf(),
            line,
            value: value.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Decisions, DecisionsError> {
        Decisions::parse(text.as_bytes(), Path::new("d.csv"))
    }

    fn row(file: &str, status: Status, message: &str) -> Measurement {
        let mut m = Measurement::empty(file, Some(4.0), status);
        m.message = message.into();
        m
    }

    #[test]
    fn reads_decisions_case_insensitively_and_trimmed() {
        let d =
            parse("File , Decision,NOTE\n a.jpg , ACCEPT , looks fine \nb.jpg,reject,\n").unwrap();
        assert_eq!(
            d.decisions,
            [
                Decision {
                    file: "a.jpg".into(),
                    verdict: Verdict::Accept,
                    note: "looks fine".into(),
                    line: 2
                },
                Decision {
                    file: "b.jpg".into(),
                    verdict: Verdict::Reject,
                    note: String::new(),
                    line: 3
                },
            ]
        );
        assert_eq!(d.sha256.len(), 64);
        // The note is optional; the column order is free.
        let d = parse("decision,file\nreject,c.jpg\n").unwrap();
        assert_eq!(d.decisions[0].file, "c.jpg");
        assert!(parse("file,decision\n").unwrap().decisions.is_empty());
        // A spreadsheet's byte-order mark and blank lines are no obstacle.
        let d = parse("\u{feff}file,decision\n\na.jpg,reject\n").unwrap();
        assert_eq!(
            (d.decisions[0].file.as_str(), d.decisions[0].line),
            ("a.jpg", 3)
        );
    }

    #[test]
    fn malformed_files_name_the_file_and_the_line() {
        let cases = [
            (
                "file,note\na.jpg,x\n",
                "d.csv: not a decisions file: no column `decision`",
            ),
            ("a.jpg,accept\n", "no column `file`"),
            (
                "file,decision,notes\na,accept,x\n",
                "d.csv: unexpected column `notes`",
            ),
            (
                "file,decision,file\na,accept,b\n",
                "unexpected column `file`",
            ),
            (
                "file,decision\na.jpg,maybe\n",
                "d.csv: line 2: decision must be accept or reject, got `maybe`",
            ),
            (
                "file,decision\na.jpg,accept\n,reject\n",
                "d.csv: line 3: empty `file`",
            ),
            (
                "file,decision\n\na.jpg,Maybe\n",
                "d.csv: line 3: decision must be accept or reject, got `Maybe`",
            ),
            (
                "file,decision\na.jpg,accept\nb.jpg\n",
                "d.csv: line 3: 1 cell(s) where the header has 2",
            ),
            (
                "file,decision\na.jpg,accept\nb.jpg,reject\na.jpg,reject\n",
                "d.csv: line 4: `a.jpg` is decided twice (first on line 2)",
            ),
        ];
        for (text, says) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(says), "{text:?}: `{says}` not in `{e}`");
        }
        let e = Decisions::read(Path::new("/no/such/d.csv")).unwrap_err();
        assert!(e.to_string().contains("/no/such/d.csv"), "{e}");
    }

    #[test]
    fn lines_ended_by_a_lone_carriage_return_are_counted() {
        // The input tests/fuzz.rs (csv_decisions) found: the decision was said to be on line 1,
        // the header's line.
        let d = parse("DECISION, file \raccept,0.001").unwrap();
        assert_eq!(
            (d.decisions[0].file.as_str(), d.decisions[0].line),
            ("0.001", 2)
        );
        let e = parse("file,decision\ra,accept\r\rb,maybe\r")
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.csv: line 4: decision must be"), "{e}");
        let e = parse("file,decision\r\na,accept\r\n\r\nb,maybe\r\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.csv: line 4: decision must be"), "{e}");
    }

    #[test]
    fn accept_and_reject_change_status_and_message() {
        let d = parse(
            "file,decision,note\nr.jpg,accept,rim traced by eye\nk.jpg,accept,\n\
             o.jpg,reject,hair\nn.jpg,reject,\n",
        )
        .unwrap();
        let mut rows = vec![
            row("r.jpg", Status::Review, "low rim coverage (45 %)"),
            row("k.jpg", Status::Ok, ""),
            row("o.jpg", Status::Ok, ""),
            row("n.jpg", Status::NoHole, "no hole found"),
            row("x.jpg", Status::Review, "rival candidate"),
        ];
        let applied = d.apply(&mut rows).unwrap();
        assert_eq!(
            applied,
            Applied {
                accepted: 1,
                rejected: 2
            }
        );
        let got: Vec<(Status, &str)> = rows
            .iter()
            .map(|r| (r.status, r.message.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                (
                    Status::Ok,
                    "low rim coverage (45 %); accepted by decision: rim traced by eye"
                ),
                (Status::Ok, ""),
                (Status::Rejected, "rejected by decision: hair"),
                (Status::Rejected, "no hole found; rejected by decision"),
                (Status::Review, "rival candidate"),
            ]
        );
        // Applying the same decisions again changes nothing.
        let before = rows.clone();
        assert_eq!(d.apply(&mut rows).unwrap(), Applied::default());
        assert_eq!(rows, before);
    }

    #[test]
    fn accepting_a_row_without_a_measurement_is_an_error_and_changes_nothing() {
        for status in [Status::NoHole, Status::Rejected, Status::Error] {
            let d = parse("file,decision\na.jpg,reject\nb.jpg,accept\n").unwrap();
            let mut rows = vec![row("a.jpg", Status::Ok, ""), row("b.jpg", status, "why")];
            let before = rows.clone();
            let e = d.apply(&mut rows).unwrap_err().to_string();
            assert_eq!(
                e,
                format!(
                    "d.csv: line 3: cannot accept `b.jpg`: its status is {status} (only review \
                     rows are accepted; reject it or remove the line)"
                )
            );
            assert_eq!(rows, before, "all or nothing");
        }
    }

    #[test]
    fn a_decision_for_a_file_not_in_the_batch_is_an_error() {
        let d = parse("file,decision\na.jpg,reject\nv40/b.jpg,accept\n").unwrap();
        let mut rows = vec![
            row("a.jpg", Status::Ok, ""),
            row("b.jpg", Status::Review, ""),
        ];
        let e = d.apply(&mut rows).unwrap_err().to_string();
        assert!(
            e.starts_with("d.csv: line 3: `v40/b.jpg` is not in the batch"),
            "{e}"
        );
        assert_eq!(rows[0].status, Status::Ok, "all or nothing");
        assert!(d.check_files(["a.jpg", "v40/b.jpg"]).is_ok());
        assert!(d.check_files(["a.jpg"]).is_err());
    }
}
