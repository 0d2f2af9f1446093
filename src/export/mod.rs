//! Everything orifice writes: the measurement CSV, the run record, the overlay pictures and the
//! review page.
//!
//! Every file is written atomically: into a temporary file in the destination folder, then
//! renamed over the target, so an interrupted run never leaves a half-written file behind.

pub mod overlay;
#[cfg(feature = "plot")]
pub mod plot;
pub mod report;
pub mod table;
#[cfg(feature = "commands")]
pub mod toughness;

/// The embedded font (DejaVu Sans Mono, licence beside it), so overlays and plots render the
/// same text on every machine.
pub static FONT_TTF: &[u8] = include_bytes!("fonts/DejaVuSansMono.ttf");

use crate::measurement::Measurement;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A failure to write an output file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    /// The file that could not be written.
    pub path: PathBuf,
    /// What went wrong.
    #[source]
    pub source: std::io::Error,
}

/// How the name of [`write_atomic`]'s temporary file starts; with [`TEMP_SUFFIX`], it tells a
/// file left by an interrupted write from anything a person keeps in the folder.
pub const TEMP_PREFIX: &str = ".orifice-";

/// How the name of [`write_atomic`]'s temporary file ends.
pub const TEMP_SUFFIX: &str = ".tmp";

/// Whether `name` is one of [`write_atomic`]'s temporary files (`.orifice-*.tmp`).
pub fn is_temp_file_name(name: &std::ffi::OsStr) -> bool {
    name.to_str().is_some_and(|n| {
        n.len() > TEMP_PREFIX.len() + TEMP_SUFFIX.len()
            && n.starts_with(TEMP_PREFIX)
            && n.ends_with(TEMP_SUFFIX)
    })
}

/// Write a file atomically: the content goes to a temporary file beside `path`, which is then
/// renamed into place (a rename within one folder is atomic on POSIX and NTFS).
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let mut builder = tempfile::Builder::new();
    builder.prefix(TEMP_PREFIX).suffix(TEMP_SUFFIX);
    // Results are for sharing: the usual rw-r--r--, not the temporary file's private 0600.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut tmp = builder.tempfile_in(dir).map_err(err)?;
    {
        let mut buffered = std::io::BufWriter::new(tmp.as_file_mut());
        write(&mut buffered).map_err(err)?;
        buffered.flush().map_err(err)?;
    }
    tmp.as_file().sync_all().map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// Standard base64 (RFC 4648 §4, with padding): embedded fonts and thumbnails.
pub fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ABC[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Serialise measurement rows as CSV (the header is [`crate::measurement::COLUMNS`]).
pub fn measurements_csv(rows: &[Measurement]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        w.write_record(crate::measurement::COLUMNS)
            .expect("writing to memory cannot fail");
    }
    for r in rows {
        w.serialize(r).expect("writing to memory cannot fail");
    }
    w.into_inner().expect("writing to memory cannot fail")
}

/// The name of the per-crack table a `measure` run writes beside `measurements.csv`.
pub const CRACKS_FILE: &str = "cracks.csv";

/// One crack as `cracks.csv` lists it: the rows' `cracks` cells, one crack per line, with the
/// millimetre and direction columns worked out.
#[derive(Debug, serde::Serialize)]
struct CrackLine<'a> {
    file: &'a str,
    velocity_mm_s: Option<f64>,
    /// 1-based, in the order of the row's cell.
    crack: usize,
    start_x_px: f64,
    start_y_px: f64,
    tip_x_px: f64,
    tip_y_px: f64,
    length_px: f64,
    length_mm: Option<f64>,
    direction_deg: f64,
    width_px: f64,
    width_mm: Option<f64>,
}

/// The columns of `cracks.csv`.
pub const CRACK_COLUMNS: [&str; 12] = [
    "file",
    "velocity_mm_s",
    "crack",
    "start_x_px",
    "start_y_px",
    "tip_x_px",
    "tip_y_px",
    "length_px",
    "length_mm",
    "direction_deg",
    "width_px",
    "width_mm",
];

/// A row's `cracks` cell that does not read, so `cracks.csv` cannot be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: cracks column: {source}")]
pub struct CracksCellError {
    /// The row's `file`.
    pub file: String,
    /// Why the cell does not read.
    #[source]
    pub source: crate::segment::cracks::CrackCellError,
}

/// Serialise every crack of the rows as `cracks.csv`; an error names the row whose `cracks`
/// cell does not read.
pub fn cracks_csv(rows: &[Measurement]) -> Result<Vec<u8>, CracksCellError> {
    // The header is written once, also for a run without cracks; serialize must not add its own.
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(CRACK_COLUMNS)
        .expect("writing to memory cannot fail");
    for r in rows {
        let cracks = r.crack_list().map_err(|source| CracksCellError {
            file: r.file.clone(),
            source,
        })?;
        for (k, c) in cracks.iter().enumerate() {
            let mm = |px: f64| r.px_per_mm.map(|s| px / s);
            w.serialize(CrackLine {
                file: &r.file,
                velocity_mm_s: r.velocity_mm_s,
                crack: k + 1,
                start_x_px: c.start_px.0,
                start_y_px: c.start_px.1,
                tip_x_px: c.tip_px.0,
                tip_y_px: c.tip_px.1,
                length_px: c.length_px,
                length_mm: mm(c.length_px),
                direction_deg: c.direction_deg(),
                width_px: c.width_px,
                width_mm: mm(c.width_px),
            })
            .expect("writing to memory cannot fail");
        }
    }
    w.flush().expect("writing to memory cannot fail");
    Ok(w.into_inner().expect("writing to memory cannot fail"))
}

#[cfg(test)]
mod crack_csv_tests {
    use super::*;
    use crate::measurement::Status;
    use crate::segment::cracks::Crack;

    #[test]
    fn cracks_csv_has_one_header_and_a_line_per_crack_in_mm_with_a_scale() {
        let hole = crate::ellipse::Ellipse::new(0.0, 0.0, 100.0, 60.0, 0.0);
        let crack = |x0: f64, x1: f64| Crack {
            start_px: (x0, 0.0),
            tip_px: (x1, 0.0),
            length_px: (x1 - x0).abs(),
            width_px: 2.0,
        };
        let mut a = Measurement::empty("a.jpg", Some(4.0), Status::Ok);
        a.px_per_mm = Some(100.0);
        a.set_cracks(
            &hole,
            &[crack(100.0, 150.0), crack(-100.0, -120.0)],
            Some(100.0),
        );
        let mut b = Measurement::empty("b.jpg", None, Status::Ok);
        b.set_cracks(&hole, &[], None);
        let text = String::from_utf8(cracks_csv(&[a, b]).unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CRACK_COLUMNS.join(","));
        assert_eq!(lines.len(), 3, "{text}");
        assert_eq!(
            lines[1],
            "a.jpg,4.0,1,100.0,0.0,150.0,0.0,50.0,0.5,0.0,2.0,0.02"
        );
        assert!(lines[2].starts_with("a.jpg,4.0,2,") && lines[2].contains(",180.0,"));
        let mut bad = Measurement::empty("c.jpg", None, Status::Ok);
        bad.cracks = "1 2 3".into();
        let err = cracks_csv(&[bad]).unwrap_err();
        assert_eq!(err.file, "c.jpg");
        assert!(err.to_string().starts_with("c.jpg: cracks column"));
    }
}

/// Write `measurements.csv` atomically.
pub fn write_measurements(path: &Path, rows: &[Measurement]) -> Result<(), WriteError> {
    let bytes = measurements_csv(rows);
    write_atomic(path, |w| w.write_all(&bytes))
}

/// Open a CSV file as every reader of orifice does: cells trimmed, the first line the header,
/// every line as long as it. Returns the reader and the header; the error is the csv crate's,
/// for the caller to put after the file's name in its own error type.
pub fn open_csv(
    path: &Path,
) -> Result<(csv::Reader<std::fs::File>, csv::StringRecord), csv::Error> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)?;
    let headers = reader.headers()?.clone();
    Ok((reader, headers))
}

/// The position of the column `name` in the header of a CSV file orifice reads (compared
/// exactly, or ignoring ASCII case where that reader does), or an error when two columns have
/// the name: which of them a reader would take is a guess, and two `px_per_mm` columns in a
/// spreadsheet are more likely a mistake than a choice.
pub fn csv_column(
    headers: &csv::StringRecord,
    name: &str,
    ignore_case: bool,
) -> Result<Option<usize>, DuplicateColumn> {
    let same = |h: &str| {
        if ignore_case {
            h.eq_ignore_ascii_case(name)
        } else {
            h == name
        }
    };
    let mut found = headers.iter().enumerate().filter(|(_, h)| same(h));
    match (found.next(), found.next()) {
        (Some((i, _)), Some((j, _))) => Err(DuplicateColumn {
            name: name.to_string(),
            first: i + 1,
            second: j + 1,
        }),
        (first, _) => Ok(first.map(|(i, _)| i)),
    }
}

/// A column that a CSV header names twice (columns counted from 1).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the header names the column `{name}` twice (columns {first} and {second})")]
pub struct DuplicateColumn {
    /// The column's name.
    pub name: String,
    /// Where it first appears.
    pub first: usize,
    /// Where it appears again.
    pub second: usize,
}

/// Why a measurements (or truth) CSV could not be read; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadMeasurementsError {
    /// The file cannot be opened.
    #[error("{}: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// A row is not CSV, or not a row of orifice's measurement columns.
    #[error("{}: row {row}: {source}", path.display())]
    Row {
        /// The file.
        path: PathBuf,
        /// The row's line in the file (the header is line 1).
        row: usize,
        /// Why.
        #[source]
        source: csv::Error,
    },
}

/// Read a measurements (or truth) CSV written by orifice.
///
/// # Errors
/// [`ReadMeasurementsError`]: the file cannot be opened, or a row does not read.
pub fn read_measurements(path: &Path) -> Result<Vec<Measurement>, ReadMeasurementsError> {
    let mut r = csv::Reader::from_path(path).map_err(|source| ReadMeasurementsError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.map_err(|source| ReadMeasurementsError::Row {
                path: path.to_path_buf(),
                row: i + 2,
                source,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measurement::Status;

    #[test]
    fn csv_round_trips_and_keeps_the_header_when_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.csv");
        write_measurements(&path, &[]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.trim_end(), crate::measurement::COLUMNS.join(","));
        let mut row = Measurement::error("a b/c,d.jpg", Some(4.0), "bad \"file\"");
        row.flags = "x;y".into();
        let rows = vec![row, Measurement::empty("z.png", None, Status::NoHole)];
        write_measurements(&path, &rows).unwrap();
        assert_eq!(read_measurements(&path).unwrap(), rows);
    }

    #[test]
    fn read_errors_say_whether_the_file_or_a_row_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.csv");
        let e = read_measurements(&missing).unwrap_err();
        assert!(matches!(&e, ReadMeasurementsError::Open { path, .. } if *path == missing));
        assert!(e
            .to_string()
            .starts_with(&format!("{}: ", missing.display())));
        let path = dir.path().join("m.csv");
        write_measurements(&path, &[Measurement::empty("a.jpg", None, Status::Ok)]).unwrap();
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("b.jpg,fast\n");
        std::fs::write(&path, text).unwrap();
        let e = read_measurements(&path).unwrap_err();
        assert!(
            matches!(e, ReadMeasurementsError::Row { row: 3, .. }),
            "{e}"
        );
        assert!(e
            .to_string()
            .starts_with(&format!("{}: row 3: ", path.display())));
    }

    #[test]
    fn a_column_named_twice_is_an_error() {
        // tests/fuzz.rs generates headers with duplicate names; every reader took the first.
        let headers = csv::StringRecord::from(vec!["file", "px_per_mm", "X", "px_per_mm"]);
        assert_eq!(csv_column(&headers, "file", false), Ok(Some(0)));
        assert_eq!(csv_column(&headers, "zoom", false), Ok(None));
        assert_eq!(csv_column(&headers, "x", false), Ok(None));
        assert_eq!(csv_column(&headers, "x", true), Ok(Some(2)));
        assert_eq!(
            csv_column(&headers, "px_per_mm", false),
            Err(DuplicateColumn {
                name: "px_per_mm".into(),
                first: 2,
                second: 4
            })
        );
        assert_eq!(
            csv_column(&headers, "px_per_mm", false)
                .unwrap_err()
                .to_string(),
            "the header names the column `px_per_mm` twice (columns 2 and 4)"
        );
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        std::fs::write(&path, "old").unwrap();
        let r = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "the temporary file is removed");
    }
}
