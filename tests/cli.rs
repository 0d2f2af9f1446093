//! End-to-end tests of the `orifice` command line: exit codes, output files, messages.
//!
//! Everything runs on the committed `samples/` folder or on small frames made in temporary
//! folders (with `orifice synth --size 640x480` and the `image` crate), so the whole file takes a
//! few seconds in the (optimised) test profile.

use crate::common;

use common::{orifice, repo, run, s, synth_set, Out};
use predicates::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const HEADER: &str = "file,velocity_mm_s,status,center_x_px,center_y_px,r1_px,r2_px,angle_deg,\
px_per_mm,r1_mm,r2_mm,area_mm2,fit_rms_px,rim_coverage,flags,message,area_rim_px2,area_rim_mm2,\
irregularity_pct,r1_se_px,r2_se_px,area_se_px2,r1_se_mm,r2_se_mm,area_se_mm2,source,\
crack_count,crack_length_px,crack_length_mm,crack_span_px,crack_span_mm,cracks";

type Row = BTreeMap<String, String>;

/// `orifice measure ARGS…` run from the repository root (so `samples` is a relative path).
fn measure(args: &[&str]) -> Out {
    run(orifice().current_dir(repo()).arg("measure").args(args))
}

/// The header line and the rows of a CSV file, each row keyed by column name.
fn read_csv(path: &Path) -> (String, Vec<Row>) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let header = text.lines().next().unwrap_or("").to_string();
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let names: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            assert_eq!(rec.len(), names.len(), "ragged row in {}", path.display());
            names
                .iter()
                .cloned()
                .zip(rec.iter().map(str::to_string))
                .collect()
        })
        .collect();
    (header, rows)
}

/// Rows of an output folder's `measurements.csv`, after checking its header.
fn rows_of(out: &Path) -> Vec<Row> {
    let (header, rows) = read_csv(&out.join("measurements.csv"));
    assert_eq!(header, HEADER);
    rows
}

fn num(row: &Row, col: &str) -> f64 {
    opt(row, col).unwrap_or_else(|| panic!("`{col}` is empty in {row:?}"))
}

fn opt(row: &Row, col: &str) -> Option<f64> {
    let cell = row.get(col).unwrap_or_else(|| panic!("no column `{col}`"));
    if cell.is_empty() {
        None
    } else {
        Some(
            cell.parse()
                .unwrap_or_else(|_| panic!("`{col}` is not a number: `{cell}`")),
        )
    }
}

fn find<'a>(rows: &'a [Row], file: &str) -> &'a Row {
    rows.iter()
        .find(|r| r["file"] == file)
        .unwrap_or_else(|| panic!("no row for {file} in {rows:#?}"))
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Every file under `dir`, relative, with `/` separators, sorted.
fn files_under(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap();
                let parts: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                out.push(parts.join("/"));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    files_under(dir)
        .into_iter()
        .map(|f| {
            let bytes = std::fs::read(dir.join(&f)).unwrap();
            (f, bytes)
        })
        .collect()
}

/// One 640×480 synthetic frame (seed 3: a dark hole of about 110 × 86 px near (344, 167)) and
/// its truth row.
fn synth_frame(dir: &Path) -> (PathBuf, Row) {
    let set = synth_set(&dir.join("synth"), 1, 3, "640x480");
    let (_, truth) = read_csv(&set.join("truth.csv"));
    assert_eq!(truth.len(), 1);
    let frame = set.join(&truth[0]["file"]);
    assert!(frame.is_file(), "{}", frame.display());
    (frame, truth[0].clone())
}

/// The same ellipse within `tol` px: centre and semi-axes, and the rotation's displacement of
/// the major-axis end (Δangle · r1).
fn assert_same_ellipse(a: &Row, b: &Row, tol: f64) {
    for col in ["center_x_px", "center_y_px", "r1_px", "r2_px"] {
        let (x, y) = (num(a, col), num(b, col));
        assert!(
            (x - y).abs() <= tol,
            "{col}: {x} vs {y} ({} vs {})",
            a["file"],
            b["file"]
        );
    }
    let mut d = (num(a, "angle_deg") - num(b, "angle_deg")).rem_euclid(180.0);
    if d > 90.0 {
        d = 180.0 - d;
    }
    let shift = d.to_radians() * num(a, "r1_px");
    assert!(
        shift <= tol,
        "angle: {} vs {} moves the major-axis end by {shift} px",
        a["angle_deg"],
        b["angle_deg"]
    );
}

fn encode(img: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, format).unwrap();
    buf.into_inner()
}

// ---------------------------------------------------------------------------------------------
// 1. The samples, end to end.

#[test]
fn measures_the_samples_with_their_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = measure(&[
        "samples",
        "--manifest",
        "samples/manifest.csv",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);

    let text = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        HEADER,
        "exact column contract"
    );
    let rows = rows_of(&out);
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(
        files,
        [
            "hard/v004/hole_0000.jpg",
            "hard/v040/hole_0001.jpg",
            "hard/v080/hole_0002.jpg",
            "hard/v100/hole_0003.jpg",
            "standard/v004/hole_0000.jpg",
            "standard/v004/hole_0004.jpg",
            "standard/v040/hole_0001.jpg",
            "standard/v040/hole_0005.jpg",
            "standard/v080/hole_0002.jpg",
            "standard/v080/hole_0006.jpg",
            "standard/v100/hole_0003.jpg",
            "standard/v100/hole_0007.jpg",
        ],
        "sorted path order"
    );

    let (_, manifest) = read_csv(&repo().join("samples/manifest.csv"));
    let truth: Vec<(String, Row)> = ["standard", "hard"]
        .iter()
        .flat_map(|set| {
            let (_, rows) = read_csv(&repo().join("samples").join(set).join("truth.csv"));
            rows.into_iter()
                .map(move |r| (format!("{set}/{}", r["file"]), r))
        })
        .collect();
    assert_eq!(truth.len(), 12);
    for row in &rows {
        let file = &row["file"];
        assert_eq!(row["status"], "ok", "{row:?}");
        assert_eq!(row["message"], "", "{row:?}");
        let m = find(&manifest, file);
        assert_eq!(num(row, "velocity_mm_s"), num(m, "velocity_mm_s"), "{file}");
        assert!(
            [4.0, 40.0, 80.0, 100.0].contains(&num(row, "velocity_mm_s")),
            "{file}"
        );
        let scale = num(row, "px_per_mm");
        assert_eq!(scale, num(m, "px_per_mm"), "{file}: the manifest's scale");
        let (r1, r2) = (num(row, "r1_px"), num(row, "r2_px"));
        assert!(r1 >= r2 && r2 > 0.0, "{file}: r1 {r1} r2 {r2}");
        let angle = num(row, "angle_deg");
        assert!((0.0..180.0).contains(&angle), "{file}: angle {angle}");
        let (r1_mm, r2_mm) = (num(row, "r1_mm"), num(row, "r2_mm"));
        assert!((r1_mm - r1 / scale).abs() <= 1e-12 * r1_mm, "{file}");
        assert!((r2_mm - r2 / scale).abs() <= 1e-12 * r2_mm, "{file}");
        let area = num(row, "area_mm2");
        let pi_r1_r2 = std::f64::consts::PI * r1_mm * r2_mm;
        assert!(
            (area - pi_r1_r2).abs() <= 1e-12 * area,
            "{file}: {area} vs π·r1·r2"
        );
        let cov = num(row, "rim_coverage");
        assert!((0.0..=1.0).contains(&cov), "{file}: coverage {cov}");
        assert!(num(row, "fit_rms_px") >= 0.0);
        let t = &truth
            .iter()
            .find(|(f, _)| f == file)
            .expect("a truth row")
            .1;
        let true_area = num(t, "area_mm2");
        let err = (area - true_area).abs() / true_area;
        assert!(
            err < 0.01,
            "{file}: area {area} vs truth {true_area} ({:.2} %)",
            100.0 * err
        );
    }

    // The summary: counts, then one line per velocity with n and the mean area of the CSV.
    let mut lines = o.stdout.lines();
    let first = lines.next().unwrap();
    assert!(
        first.starts_with(
            "12 image(s): 12 measured, 0 to review, 0 without a hole, 0 rejected, 0 error(s)"
        ),
        "{}",
        o.stdout
    );
    // Then the Markdown Table 3: per velocity, n in the last column and A_a (the mean area of
    // the CSV) in the fourth.
    assert!(o.stdout.contains("| v (mm/s) |"), "{}", o.stdout);
    for v in [4.0, 40.0, 80.0, 100.0] {
        let areas: Vec<f64> = rows
            .iter()
            .filter(|r| num(r, "velocity_mm_s") == v)
            .map(|r| num(r, "area_mm2"))
            .collect();
        assert_eq!(areas.len(), 3);
        let mean = areas.iter().sum::<f64>() / 3.0;
        let line = o
            .stdout
            .lines()
            .find(|l| l.split('|').nth(1).map(str::trim) == Some(&format!("{v}")))
            .unwrap_or_else(|| panic!("no table row for {v} mm/s:\n{}", o.stdout));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        assert_eq!(cells[4], format!("{mean:.3}"), "{line}");
        assert_eq!(cells[cells.len() - 2], "3", "{line}");
    }
    assert!(o.stdout.contains("measurements.csv"), "{}", o.stdout);

    // The run record.
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["version"], env!("CARGO_PKG_VERSION"));
    let commit = json["git_commit"].as_str().expect("git_commit is a string");
    assert!(!commit.is_empty());
    let params = json["parameters"].as_object().expect("parameters object");
    assert_eq!(params["inputs"], serde_json::json!(["samples"]));
    assert_eq!(params["polarity"], "auto");
    assert_eq!(params["needle_diameter_mm"], 2.1);
    assert_eq!(params["max_pixels"], 100_000_000);
    assert_eq!(params["overlays"], false);
    let manifest_bytes = std::fs::read(repo().join("samples/manifest.csv")).unwrap();
    assert_eq!(json["manifest"]["sha256"], sha256_hex(&manifest_bytes));
    assert_eq!(
        json["counts"],
        serde_json::json!({"ok": 12, "review": 0, "no_hole": 0, "rejected": 0, "error": 0})
    );
    assert!(json["decisions"].is_null());
    let inputs = json["inputs"].as_array().expect("inputs array");
    assert_eq!(inputs.len(), 12);
    for (rec, row) in inputs.iter().zip(&rows) {
        assert_eq!(rec["file"], row["file"].as_str());
        let bytes = std::fs::read(repo().join("samples").join(&row["file"])).unwrap();
        assert_eq!(rec["sha256"], sha256_hex(&bytes), "{}", row["file"]);
        assert_eq!(rec["status"], "ok");
    }

    // Nothing else in the output folder but the tables of a run with velocities, the cracks
    // and the review page: no temporary files, no overlays unasked.
    assert_eq!(
        files_under(&out),
        [
            "cracks.csv",
            "measurements.csv",
            "report.html",
            "run.json",
            "table.csv",
            "table.json",
            "table.md"
        ]
    );
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        o.stdout.contains(md.lines().next().unwrap()),
        "the summary prints the table"
    );
}

// 2. Thread count does not change the output.
#[test]
fn jobs_do_not_change_the_measurements() {
    let tmp = tempfile::tempdir().unwrap();
    let mut csvs = Vec::new();
    for jobs in ["1", "2"] {
        let out = tmp.path().join(format!("out{jobs}"));
        let o = measure(&[
            "samples",
            "--manifest",
            "samples/manifest.csv",
            "--jobs",
            jobs,
            "--out",
            s(&out),
        ]);
        assert_eq!(o.code, 0, "{}", o.stderr);
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(json["parameters"]["jobs"], jobs.parse::<u64>().unwrap());
        csvs.push(std::fs::read(out.join("measurements.csv")).unwrap());
    }
    assert_eq!(rows_of(&tmp.path().join("out1")).len(), 12);
    assert!(csvs[0] == csvs[1], "--jobs 1 and --jobs 2 differ");
}

// 3. Overlays mirror the inputs.
#[test]
fn overlays_mirror_the_inputs_and_show_the_fitted_ellipse() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = measure(&[
        "samples",
        "--manifest",
        "samples/manifest.csv",
        "--overlays",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows = rows_of(&out);
    assert_eq!(rows.len(), 12);
    let mut expected: Vec<String> = rows
        .iter()
        .map(|r| format!("overlays/{}.png", r["file"]))
        .collect();
    expected.extend(
        [
            "cracks.csv",
            "measurements.csv",
            "report.html",
            "run.json",
            "table.csv",
            "table.json",
            "table.md",
        ]
        .map(String::from),
    );
    expected.sort();
    assert_eq!(
        files_under(&out),
        expected,
        "one overlay per frame, nothing else"
    );
    assert!(
        out.join("overlays/standard/v004/hole_0000.jpg.png")
            .exists()
            || out.join("overlays/v004/hole_0000.jpg.png").is_file()
    );

    const ELLIPSE: [u8; 3] = [255, 220, 0];
    for row in &rows {
        let input = repo().join("samples").join(&row["file"]);
        let overlay_path = out.join("overlays").join(format!("{}.png", row["file"]));
        let bytes = std::fs::read(&overlay_path).unwrap();
        assert_eq!(
            image::guess_format(&bytes).unwrap(),
            image::ImageFormat::Png,
            "{}",
            overlay_path.display()
        );
        let overlay = image::load_from_memory(&bytes).unwrap().to_rgb8();
        let (w, h) = image::image_dimensions(&input).unwrap();
        assert_eq!(overlay.dimensions(), (w, h), "{}", row["file"]);
        // The yellow ellipse passes through the CSV's ellipse at 45° of its parameter.
        let (cx, cy, r1, r2) = (
            num(row, "center_x_px"),
            num(row, "center_y_px"),
            num(row, "r1_px"),
            num(row, "r2_px"),
        );
        let (sa, ca) = num(row, "angle_deg").to_radians().sin_cos();
        let t = std::f64::consts::FRAC_PI_4;
        let x = cx + r1 * t.cos() * ca - r2 * t.sin() * sa;
        let y = cy + r1 * t.cos() * sa + r2 * t.sin() * ca;
        let hit = (-2..=2).any(|dy| {
            (-2..=2).any(|dx| {
                let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
                px >= 0
                    && py >= 0
                    && (px as u32) < w
                    && (py as u32) < h
                    && overlay.get_pixel(px as u32, py as u32).0 == ELLIPSE
            })
        });
        assert!(
            hit,
            "{}: no yellow ellipse near ({x:.1}, {y:.1})",
            row["file"]
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 4. Bad input.

/// The files of [`bad_folder`] that are measured (all but notes.docx), in sorted order.
const BAD_FOLDER_ROWS: [&str; 5] = [
    "big.png",
    "empty.jpg",
    "good.jpg",
    "text.png",
    "truncated.png",
];

/// A folder with one good frame and every kind of bad file.
fn bad_folder(tmp: &Path) -> PathBuf {
    let (frame, _) = synth_frame(tmp);
    let dir = tmp.join("in");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&frame, dir.join("good.jpg")).unwrap();
    std::fs::write(dir.join("empty.jpg"), b"").unwrap();
    let png = encode(&image::open(&frame).unwrap(), image::ImageFormat::Png);
    std::fs::write(dir.join("truncated.png"), &png[..png.len() / 2]).unwrap();
    std::fs::write(dir.join("text.png"), b"these are my notes, not a picture\n").unwrap();
    // 800×600 = 480 000 px, above the --max-pixels 400000 used below (the frame has 307 200).
    let big =
        image::DynamicImage::ImageLuma8(image::GrayImage::from_pixel(800, 600, image::Luma([128])));
    std::fs::write(dir.join("big.png"), encode(&big, image::ImageFormat::Png)).unwrap();
    std::fs::write(dir.join("notes.docx"), b"PK\x03\x04 not really a docx").unwrap();
    dir
}

#[test]
fn bad_files_become_error_rows_and_the_batch_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = bad_folder(tmp.path());
    let before = snapshot(&dir);
    let out = tmp.path().join("out");
    let o = measure(&[s(&dir), "--max-pixels", "400000", "--out", s(&out)]);
    assert_eq!(
        o.code, 1,
        "an error row means exit 1\n{}\n{}",
        o.stdout, o.stderr
    );
    let rows = rows_of(&out);
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(
        files, BAD_FOLDER_ROWS,
        "notes.docx is skipped, the rest in sorted order"
    );
    assert_eq!(find(&rows, "good.jpg")["status"], "ok");
    for (file, words) in [
        ("empty.jpg", &["empty"][..]),
        ("truncated.png", &["decode", "PNG"][..]),
        ("text.png", &["not a supported image"][..]),
        ("big.png", &["800×600", "limit"][..]),
    ] {
        let row = find(&rows, file);
        assert_eq!(row["status"], "error", "{row:?}");
        for w in words {
            assert!(
                row["message"].contains(w),
                "{file}: `{}` lacks `{w}`",
                row["message"]
            );
        }
        assert_eq!(row["r1_px"], "", "{file}: no geometry on an error row");
    }
    assert!(
        o.stderr.contains("notes.docx") && o.stderr.contains("warning"),
        "the skipped file is named on stderr:\n{}",
        o.stderr
    );
    assert!(
        o.stdout
            .contains("1 measured, 0 to review, 0 without a hole, 0 rejected, 4 error(s)"),
        "{}",
        o.stdout
    );
    assert_eq!(snapshot(&dir), before, "inputs are only read");
}

#[test]
fn a_non_image_file_argument_is_an_error_row() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = bad_folder(tmp.path());
    assert!(dir.ends_with("in"));
    // Relative file arguments, run from the temporary folder.
    let o = run(orifice().current_dir(tmp.path()).args([
        "measure",
        "in/notes.docx",
        "./in/good.jpg",
        "--out",
        "out",
    ]));
    assert_eq!(o.code, 1, "{}", o.stderr);
    let rows = rows_of(&tmp.path().join("out"));
    assert_eq!(rows.len(), 2);
    let bad = find(&rows, "in/notes.docx");
    assert_eq!(bad["status"], "error");
    assert!(bad["message"].contains("not a supported image"), "{bad:?}");
    assert!(
        !o.stderr.contains("skipping"),
        "a file argument is not skipped"
    );
    assert_eq!(
        find(&rows, "./in/good.jpg")["status"],
        "ok",
        "file column is the path as given"
    );
}

#[test]
fn an_absolute_file_argument_keeps_its_path_in_the_file_column() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, _) = synth_frame(tmp.path());
    let out = tmp.path().join("out");
    let o = measure(&[s(&frame), "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(rows_of(&out)[0]["file"], s(&frame));
}

#[test]
fn a_truncated_jpeg_is_an_error_row() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("in");
    std::fs::create_dir_all(&dir).unwrap();
    let jpeg = std::fs::read(repo().join("samples/standard/v004/hole_0000.jpg")).unwrap();
    std::fs::write(dir.join("truncated.jpg"), &jpeg[..jpeg.len() / 2]).unwrap();
    let out = tmp.path().join("out");
    let o = measure(&[s(&dir), "--out", s(&out)]);
    let rows = rows_of(&out);
    assert_eq!(rows[0]["status"], "error", "{:?}", rows[0]);
    assert!(
        rows[0]["message"].contains("decode") || rows[0]["message"].contains("truncated"),
        "{:?}",
        rows[0]
    );
    assert_eq!(o.code, 1);
}

#[test]
fn the_pixel_limit_message_states_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = bad_folder(tmp.path());
    let out = tmp.path().join("out");
    measure(&[
        s(&dir.join("big.png")),
        "--max-pixels",
        "400000",
        "--out",
        s(&out),
    ]);
    let msg = rows_of(&out)[0]["message"].clone();
    assert!(
        ["400000", "400 000", "400,000", "0.4 Mpx", "0.40 Mpx"]
            .iter()
            .any(|l| msg.contains(l)),
        "`{msg}` does not say what the limit is"
    );
    assert!(!msg.contains("= 0 Mpx"), "`{msg}`");
}

#[test]
fn run_json_hashes_every_input_that_could_be_read() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = bad_folder(tmp.path());
    let out = tmp.path().join("out");
    measure(&[s(&dir), "--max-pixels", "400000", "--out", s(&out)]);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let inputs = json["inputs"].as_array().unwrap();
    let files: Vec<&str> = inputs.iter().map(|r| r["file"].as_str().unwrap()).collect();
    // Every row's file, the unreadable ones too (their bytes are still hashed); not the
    // skipped notes.docx.
    assert_eq!(files, BAD_FOLDER_ROWS);
    for (rec, file) in inputs.iter().zip(files) {
        let bytes = std::fs::read(dir.join(file)).unwrap();
        assert_eq!(rec["sha256"], sha256_hex(&bytes), "{file}");
    }
}

#[test]
fn the_output_folder_is_not_measured_on_the_next_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, _) = synth_frame(tmp.path());
    let dir = tmp.path().join("in");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&frame, dir.join("hole.jpg")).unwrap();
    let out = dir.join("orifice-out");
    for _ in 0..2 {
        let o = measure(&[s(&dir), "--overlays", "--overwrite", "--out", s(&out)]);
        assert_eq!(o.code, 0, "{}", o.stderr);
    }
    let files: Vec<String> = rows_of(&out).iter().map(|r| r["file"].clone()).collect();
    assert_eq!(files, ["hole.jpg"]);
}

/// Issue 12, item 3: a second run into a folder that holds a run is refused, and leaves it as it
/// was.
#[test]
fn a_second_run_into_the_same_out_is_refused_and_touches_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let args = ["samples/standard/v004", "--velocity", "4", "--overlays"];
    let o = measure(&[&args[..], &["--out", s(&out)]].concat());
    assert_eq!(o.code, 0, "{}", o.stderr);
    let before: Vec<(String, Vec<u8>)> = files_under(&out)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(out.join(&f)).unwrap()))
        .collect();
    assert!(before.iter().any(|(f, _)| f == "table.md"), "{before:?}");
    let o = measure(&["samples/standard/v004/hole_0000.jpg", "--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains(s(&out))
            && o.stderr.contains("previous orifice run")
            && o.stderr.contains("--overwrite")
            && o.stderr.contains("another --out"),
        "{}",
        o.stderr
    );
    assert!(o.stdout.is_empty(), "{}", o.stdout);
    let after: Vec<(String, Vec<u8>)> = files_under(&out)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(out.join(&f)).unwrap()))
        .collect();
    assert!(before == after, "the refused run changed the folder");
}

/// `--overwrite` removes the previous run's files, an overlay whose input is gone included, and
/// nothing else.
#[test]
fn overwrite_removes_the_previous_runs_files_and_only_those() {
    let tmp = tempfile::tempdir().unwrap();
    let photos = tmp.path().join("photos");
    std::fs::create_dir_all(photos.join("day1")).unwrap();
    let standard = repo().join("samples/standard/v004");
    for f in ["hole_0000.jpg", "hole_0004.jpg"] {
        std::fs::copy(standard.join(f), photos.join("day1").join(f)).unwrap();
    }
    let out = tmp.path().join("out");
    let o = measure(&[
        s(&photos),
        "--velocity",
        "4",
        "--overlays",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(out.join("table.md").exists() && out.join("overlays/day1/hole_0004.jpg.png").exists());
    assert!(out.join("report.html").exists());
    std::fs::write(out.join("notes.txt"), "slide 3 was dusty").unwrap();
    std::fs::write(out.join(".orifice-left.tmp"), "").unwrap();
    std::fs::remove_file(photos.join("day1/hole_0004.jpg")).unwrap();
    // Without overlays or a report: nothing of the first run may stay beside the new CSV.
    let o = measure(&[
        s(&photos),
        "--velocity",
        "4",
        "--no-report",
        "--overwrite",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(
        files_under(&out),
        [
            "cracks.csv",
            "measurements.csv",
            "notes.txt",
            "run.json",
            "table.csv",
            "table.json",
            "table.md"
        ]
    );
    assert_eq!(rows_of(&out).len(), 1);
    let o = measure(&[s(&photos), "--overwrite", "--no-report", "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(
        files_under(&out),
        ["cracks.csv", "measurements.csv", "notes.txt", "run.json"],
        "the old tables go even when the new run writes none"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "slide 3 was dusty"
    );
}

/// Issue 12, item 7: a run into a folder whose lock another process holds stops at once.
#[test]
fn a_held_lock_stops_a_second_run_at_once_naming_the_lock() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let lock_path = out.join(".orifice.lock");
    let lock = std::fs::File::create(&lock_path).unwrap();
    lock.lock().unwrap();
    let o = measure(&["samples/standard", "--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains(s(&lock_path)) && o.stderr.contains("if no other run is active"),
        "{}",
        o.stderr
    );
    assert_eq!(files_under(&out), [".orifice.lock"], "nothing written");
    // A lock file whose OS lock is gone was left by a killed run: the next run takes it over,
    // and removes it when done.
    drop(lock);
    let o = measure(&["samples/standard/v004/hole_0000.jpg", "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(!lock_path.exists());
    assert!(out.join("measurements.csv").exists());
}

/// Issue 12, item 6: an output folder that cannot be written to fails before any measuring.
#[cfg(unix)]
#[test]
fn an_unwritable_out_fails_before_measuring() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root writes anywhere: then the folder is not unwritable and there is nothing to test.
    if std::fs::write(out.join("probe"), "").is_ok() {
        eprintln!("skipped: the folder is writable despite its mode (running as root?)");
        return;
    }
    let o = measure(&["samples/standard", "--out", s(&out)]);
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains(s(&out.join(".orifice.lock"))) && o.stderr.contains("ermission denied"),
        "{}",
        o.stderr
    );
    assert!(o.stdout.is_empty(), "nothing was measured: {}", o.stdout);
    assert!(files_under(&out).is_empty());
}

#[test]
fn an_earlier_run_kept_among_the_photos_is_skipped_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, _) = synth_frame(tmp.path());
    let dir = tmp.path().join("photos");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&frame, dir.join("hole.jpg")).unwrap();
    let first = measure(&[s(&dir), "--overlays", "--out", s(&dir.join("res1"))]);
    assert_eq!(first.code, 0, "{}", first.stderr);
    let second = measure(&[s(&dir), "--out", s(&dir.join("res3"))]);
    assert_eq!(second.code, 0, "{}", second.stderr);
    let files: Vec<String> = rows_of(&dir.join("res3"))
        .iter()
        .map(|r| r["file"].clone())
        .collect();
    assert_eq!(files, ["hole.jpg"], "res1's overlays are not photos");
    let skipped: Vec<&str> = second
        .stderr
        .lines()
        .filter(|l| l.contains("orifice run"))
        .collect();
    assert_eq!(skipped.len(), 1, "{}", second.stderr);
    assert!(skipped[0].contains("res1"), "{}", skipped[0]);
}

#[cfg(unix)]
#[test]
fn a_link_loop_is_one_warning_and_a_dangling_link_one_error_row() {
    use std::os::unix::fs::symlink;
    let tmp = tempfile::tempdir().unwrap();
    let (frame, _) = synth_frame(tmp.path());
    let dir = tmp.path().join("in");
    std::fs::create_dir_all(dir.join("v040")).unwrap();
    std::fs::copy(&frame, dir.join("v040/hole.jpg")).unwrap();
    symlink(".", dir.join("self")).unwrap();
    symlink("..", dir.join("v040/up")).unwrap();
    symlink("gone.jpg", dir.join("dangling.jpg")).unwrap();
    let out = tmp.path().join("out");
    let o = run(orifice()
        .arg("measure")
        .arg(&dir)
        .args(["--out", s(&out)])
        .timeout(std::time::Duration::from_secs(60)));
    let rows = rows_of(&out);
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(files, ["dangling.jpg", "v040/hole.jpg"], "{}", o.stderr);
    assert_eq!(rows[0]["status"], "error");
    assert!(
        rows[0]["message"].contains("dangling.jpg") && rows[0]["message"].contains("missing"),
        "{}",
        rows[0]["message"]
    );
    let loops = o.stderr.matches("already searched").count();
    assert_eq!(loops, 2, "one warning per looping link: {}", o.stderr);
}

#[test]
fn every_image_of_several_input_folders_keeps_its_own_row_name_and_overlay() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, _) = synth_frame(tmp.path());
    for day in ["day1", "day2"] {
        std::fs::create_dir_all(tmp.path().join(day).join("v40")).unwrap();
        std::fs::copy(&frame, tmp.path().join(day).join("v40/a.jpg")).unwrap();
    }
    let out = tmp.path().join("out");
    let o = measure(&[
        s(&tmp.path().join("day1")),
        s(&tmp.path().join("day2")),
        "--overlays",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let files: Vec<String> = rows_of(&out).iter().map(|r| r["file"].clone()).collect();
    assert_eq!(files.len(), 2);
    assert_ne!(files[0], files[1], "rows must be told apart");
    let overlays = files_under(&out.join("overlays"));
    assert_eq!(overlays.len(), 2, "{overlays:?}");
}

// ---------------------------------------------------------------------------------------------
// 5. Velocity and manifests.

/// Copies of one synthetic frame in `12mm_s/`, `plain/` and `v40/`.
fn velocity_folder(tmp: &Path) -> PathBuf {
    let (frame, _) = synth_frame(tmp);
    let dir = tmp.join("in");
    for sub in ["12mm_s", "plain", "v40"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        std::fs::copy(&frame, dir.join(sub).join("a.jpg")).unwrap();
    }
    dir
}

fn velocities(out: &Path) -> Vec<(String, Option<f64>)> {
    rows_of(out)
        .iter()
        .map(|r| (r["file"].clone(), opt(r, "velocity_mm_s")))
        .collect()
}

#[test]
fn velocity_comes_from_the_path_then_the_flag_then_the_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = velocity_folder(tmp.path());
    let out = tmp.path().join("out");

    let o = measure(&[s(&dir), "--jobs", "2", "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(
        velocities(&out),
        [
            ("12mm_s/a.jpg".to_string(), Some(12.0)),
            ("plain/a.jpg".to_string(), None),
            ("v40/a.jpg".to_string(), Some(40.0)),
        ]
    );
    assert!(rows_of(&out).iter().all(|r| r["status"] == "ok"));

    let o = measure(&[s(&dir), "--velocity", "7", "--overwrite", "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        velocities(&out).iter().all(|(_, v)| *v == Some(7.0)),
        "--velocity wins over the path: {:?}",
        velocities(&out)
    );

    // The manifest sits in the folder (skipped silently as a CSV) and wins over the flags.
    std::fs::write(
        dir.join("manifest.csv"),
        "file,velocity_mm_s,px_per_mm\nv40/a.jpg,55,96.60217411733383\n12mm_s/a.jpg,,\n",
    )
    .unwrap();
    let o = measure(&[
        s(&dir),
        "--manifest",
        s(&dir.join("manifest.csv")),
        "--velocity",
        "7",
        "--scale",
        "100",
        "--overwrite",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(!o.stderr.contains("manifest.csv"), "{}", o.stderr);
    let rows = rows_of(&out);
    assert_eq!(
        rows.len(),
        3,
        "the manifest does not limit the folder's files"
    );
    let v40 = find(&rows, "v40/a.jpg");
    assert_eq!(opt(v40, "velocity_mm_s"), Some(55.0));
    assert_eq!(opt(v40, "px_per_mm"), Some(96.60217411733383));
    let v12 = find(&rows, "12mm_s/a.jpg");
    assert_eq!(
        opt(v12, "velocity_mm_s"),
        Some(7.0),
        "empty manifest cell: the flag"
    );
    assert_eq!(opt(v12, "px_per_mm"), Some(100.0));
    assert_eq!(opt(find(&rows, "plain/a.jpg"), "velocity_mm_s"), Some(7.0));
}

#[test]
fn a_manifest_row_naming_a_missing_file_is_an_error_row() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = velocity_folder(tmp.path());
    let manifest = dir.join("m.csv");
    std::fs::write(
        &manifest,
        "file,velocity_mm_s\nv40/a.jpg,\nv40/gone.jpg,40\n",
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = measure(&["--manifest", s(&manifest), "--out", s(&out)]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    let rows = rows_of(&out);
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(
        files,
        ["v40/a.jpg", "v40/gone.jpg"],
        "only the manifest's files"
    );
    assert_eq!(rows[0]["status"], "ok");
    assert_eq!(opt(&rows[0], "velocity_mm_s"), Some(40.0), "from the path");
    assert_eq!(rows[1]["status"], "error");
    assert!(rows[1]["message"].contains("not found"), "{:?}", rows[1]);
    assert!(rows[1]["message"].contains("m.csv"), "{:?}", rows[1]);
}

#[test]
fn a_malformed_manifest_stops_the_run_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = velocity_folder(tmp.path());
    let out = tmp.path().join("out");

    let nofile = dir.join("nofile.csv");
    std::fs::write(&nofile, "name,velocity_mm_s\nv40/a.jpg,40\n").unwrap();
    let o = measure(&[s(&dir), "--manifest", s(&nofile), "--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(o.stderr.contains(s(&nofile)), "{}", o.stderr);
    assert!(o.stderr.contains("`file` column"), "{}", o.stderr);

    let negative = dir.join("negative.csv");
    std::fs::write(
        &negative,
        "file,px_per_mm\nv40/a.jpg,96.6\nplain/a.jpg,-3\n",
    )
    .unwrap();
    let o = measure(&[s(&dir), "--manifest", s(&negative), "--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    for w in [s(&negative), "line 3", "px_per_mm", "-3"] {
        assert!(o.stderr.contains(w), "`{w}` missing from:\n{}", o.stderr);
    }
    assert!(
        !out.exists(),
        "nothing is measured or written before the manifest is valid"
    );
}

// 6. No scale.
#[test]
fn without_a_scale_only_the_pixel_columns_are_filled() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, truth) = synth_frame(tmp.path());
    let out = tmp.path().join("out");
    let o = measure(&[s(&frame), "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows = rows_of(&out);
    let row = &rows[0];
    assert_eq!(row["status"], "ok");
    for col in ["px_per_mm", "r1_mm", "r2_mm", "area_mm2"] {
        assert_eq!(row[col], "", "{col}");
    }
    for col in ["center_x_px", "center_y_px", "r1_px", "r2_px", "angle_deg"] {
        assert!(opt(row, col).is_some(), "{col}");
    }
    assert!((num(row, "r1_px") - num(&truth, "r1_px")).abs() < 0.5);
    assert!(
        o.stderr.contains("warning") && o.stderr.contains("no scale"),
        "{}",
        o.stderr
    );
    assert!(o.stdout.contains("(no scale)"), "{}", o.stdout);
}

// 6b. Manual decisions.

/// Two sample frames (4 and 40 mm/s, with their lines of the standard set's manifest) and a
/// non-image, in a temporary folder.
fn decisions_folder(tmp: &Path) -> PathBuf {
    let dir = tmp.join("in");
    for f in ["v004/hole_0000.jpg", "v040/hole_0001.jpg"] {
        std::fs::create_dir_all(dir.join(f).parent().unwrap()).unwrap();
        std::fs::copy(repo().join("samples/standard").join(f), dir.join(f)).unwrap();
    }
    std::fs::write(dir.join("notes.png"), b"not a picture").unwrap();
    let manifest = std::fs::read_to_string(repo().join("samples/standard/manifest.csv")).unwrap();
    let kept: Vec<&str> = manifest
        .lines()
        .filter(|l| {
            l.starts_with("file,")
                || l.starts_with("v004/hole_0000.jpg,")
                || l.starts_with("v040/hole_0001.jpg,")
        })
        .collect();
    assert_eq!(kept.len(), 3);
    std::fs::write(dir.join("manifest.csv"), kept.join("\n") + "\n").unwrap();
    dir
}

/// Measure [`decisions_folder`] with its manifest and these decisions into `tmp/out`.
fn measure_with_decisions(tmp: &Path, decisions_text: &str) -> (Out, PathBuf, PathBuf) {
    let dir = decisions_folder(tmp);
    let decisions = tmp.join("decisions.csv");
    std::fs::write(&decisions, decisions_text).unwrap();
    let out = tmp.join("out");
    let o = measure(&[
        s(&dir),
        "--manifest",
        s(&dir.join("manifest.csv")),
        "--decisions",
        s(&decisions),
        "--out",
        s(&out),
    ]);
    (o, out, decisions)
}

#[test]
fn measure_applies_decisions_before_writing_and_records_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let text = "file,decision,note\nv040/hole_0001.jpg,Reject , hair across the rim\n\
                v004/hole_0000.jpg,accept,\nnotes.png,reject,\n";
    let (o, out, decisions) = measure_with_decisions(tmp.path(), text);
    assert_eq!(
        o.code, 0,
        "rejected rows exit 0\n{}\n{}",
        o.stdout, o.stderr
    );
    let rows = rows_of(&out);
    let rejected = find(&rows, "v040/hole_0001.jpg");
    assert_eq!(rejected["status"], "rejected");
    assert_eq!(
        rejected["message"],
        "rejected by decision: hair across the rim"
    );
    assert!(
        opt(rejected, "area_mm2").is_some(),
        "the measurement is kept"
    );
    let accepted = find(&rows, "v004/hole_0000.jpg");
    assert_eq!(
        (accepted["status"].as_str(), accepted["message"].as_str()),
        ("ok", "")
    );
    let error = find(&rows, "notes.png");
    assert_eq!(error["status"], "rejected");
    assert!(
        error["message"].ends_with("; rejected by decision"),
        "{error:?}"
    );

    let json = run_json(&out);
    assert_eq!(json["decisions"]["path"], s(&decisions));
    assert_eq!(json["decisions"]["sha256"], sha256_hex(text.as_bytes()));
    assert_eq!(
        json["counts"],
        serde_json::json!({"ok": 1, "review": 0, "no_hole": 0, "rejected": 2, "error": 0})
    );
    let table: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("table.json")).unwrap()).unwrap();
    assert_eq!(table["groups"].as_array().unwrap().len(), 1, "{table}");
    assert_eq!(table["groups"][0]["velocity_mm_s"], 4.0);
    let excluded: Vec<(&str, &str)> = table["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["file"].as_str().unwrap(), e["reason"].as_str().unwrap()))
        .collect();
    assert_eq!(
        excluded,
        [
            ("notes.png", "status rejected"),
            ("v040/hole_0001.jpg", "status rejected")
        ]
    );
    assert!(
        o.stdout
            .contains("1 measured, 0 to review, 0 without a hole, 2 rejected, 0 error(s)")
            && o.stdout.contains("0 accepted, 2 rejected")
            && o.stdout
                .contains("rejected v040/hole_0001.jpg: rejected by decision"),
        "{}",
        o.stdout
    );
}

#[test]
fn a_bad_decisions_file_stops_measure_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = decisions_folder(tmp.path());
    let out = tmp.path().join("out");
    for (text, says) in [
        (
            "file,decision\nv040/hole_0001.jpg,reject\nv040/hole_9.jpg,reject\n",
            "line 3: `v040/hole_9.jpg` is not in the batch",
        ),
        (
            "file,decision\nv040/hole_0001.jpg,skip\n",
            "line 2: decision must be accept or reject",
        ),
        ("file\nv040/hole_0001.jpg\n", "no column `decision`"),
    ] {
        let decisions = tmp.path().join("d.csv");
        std::fs::write(&decisions, text).unwrap();
        let o = measure(&[s(&dir), "--decisions", s(&decisions), "--out", s(&out)]);
        assert_eq!(o.code, 2, "{text:?}\n{}", o.stderr);
        assert!(
            o.stderr.contains(s(&decisions)) && o.stderr.contains(says),
            "{text:?}: `{says}` missing from\n{}",
            o.stderr
        );
        assert!(!out.exists(), "{text:?} wrote output");
    }
}

#[test]
fn accepting_a_row_that_came_out_without_a_hole_keeps_the_measurements_and_writes_no_table() {
    let tmp = tempfile::tempdir().unwrap();
    let (o, out, _) = measure_with_decisions(
        tmp.path(),
        "file,decision\nv040/hole_0001.jpg,reject\nnotes.png,accept\n",
    );
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr
            .contains("line 3: cannot accept `notes.png`: its status is error")
            && o.stderr.contains("without the decisions"),
        "{}",
        o.stderr
    );
    let rows = rows_of(&out);
    assert_eq!(rows.len(), 3);
    assert_eq!(
        find(&rows, "v040/hole_0001.jpg")["status"],
        "ok",
        "no decision applied"
    );
    assert!(run_json(&out)["decisions"].is_null());
    assert!(!out.join("table.md").exists());
}

// 7. Usage errors.
#[test]
fn usage_errors_exit_2_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let frame = repo().join("samples/standard/v004/hole_0000.jpg");
    let frame = s(&frame);
    let out = tmp.path().join("out");
    let out = s(&out);
    let missing = tmp.path().join("missing.jpg");
    let empty_dir = tmp.path().join("empty");
    std::fs::create_dir_all(&empty_dir).unwrap();
    let cases: [(&[&str], &str); 10] = [
        (&["--out", out], "--manifest"),
        (
            &[frame, "--scale", "1e-300", "--out", out],
            "--scale: px_per_mm = 1e-300 is outside",
        ),
        (&[frame, "--scale", "-1", "--out", out], "-1"),
        (
            &[frame, "--scale=-1", "--out", out],
            "--scale must be a positive number",
        ),
        (&[frame, "--scale", "0", "--out", out], "--scale"),
        (&[frame, "--roi", "1,2,3", "--out", out], "--roi"),
        (&[s(&missing), "--out", out], "missing.jpg: no such file"),
        (&[frame, "--jobs", "0", "--out", out], "--jobs"),
        (&[frame, "--velocity", "-5", "--out", out], "-5"),
        (&[s(&empty_dir), "--out", out], "no images found"),
    ];
    for (args, says) in cases {
        let o = measure(args);
        assert_eq!(o.code, 2, "{args:?}\n{}", o.stderr);
        assert!(
            o.stderr.contains(says),
            "{args:?}: `{says}` missing from\n{}",
            o.stderr
        );
        assert!(o.stdout.is_empty(), "{args:?}: {}", o.stdout);
        assert!(!Path::new(out).exists(), "{args:?} wrote output");
    }
}

// ---------------------------------------------------------------------------------------------
// 8. Formats.

#[test]
fn grey_tiff16_png_and_bmp_of_one_frame_give_the_same_ellipse() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, truth) = synth_frame(tmp.path());
    let grey = image::open(&frame).unwrap().to_luma8();
    let dir = tmp.path().join("formats");
    std::fs::create_dir_all(&dir).unwrap();
    let wide =
        image::ImageBuffer::<image::Luma<u16>, _>::from_fn(grey.width(), grey.height(), |x, y| {
            image::Luma([grey.get_pixel(x, y)[0] as u16 * 257])
        });
    let tiff = encode(
        &image::DynamicImage::ImageLuma16(wide),
        image::ImageFormat::Tiff,
    );
    std::fs::write(dir.join("frame16.tif"), &tiff).unwrap();
    let grey = image::DynamicImage::ImageLuma8(grey);
    std::fs::write(
        dir.join("frame8.png"),
        encode(&grey, image::ImageFormat::Png),
    )
    .unwrap();
    std::fs::write(
        dir.join("frame8.bmp"),
        encode(&grey, image::ImageFormat::Bmp),
    )
    .unwrap();
    assert!(matches!(
        image::load_from_memory(&tiff).unwrap(),
        image::DynamicImage::ImageLuma16(_)
    ));

    let out = tmp.path().join("out");
    let o = measure(&[s(&dir), "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows = rows_of(&out);
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(files, ["frame16.tif", "frame8.bmp", "frame8.png"]);
    for r in &rows {
        assert_eq!(r["status"], "ok", "{r:?}");
    }
    let png = find(&rows, "frame8.png");
    assert_same_ellipse(find(&rows, "frame16.tif"), png, 0.05);
    assert_same_ellipse(find(&rows, "frame8.bmp"), png, 0.05);
    assert_same_ellipse(png, &truth, 0.5);
}

// 9. Polarity.
#[test]
fn bright_polarity_does_not_pass_off_a_dark_hole_as_bright() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, truth) = synth_frame(tmp.path());
    let mut rows = BTreeMap::new();
    for polarity in ["auto", "dark", "bright"] {
        let out = tmp.path().join(polarity);
        let o = measure(&[s(&frame), "--polarity", polarity, "--out", s(&out)]);
        assert_eq!(o.code, 0, "{polarity}: {}", o.stderr);
        rows.insert(polarity, rows_of(&out).remove(0));
    }
    assert_eq!(rows["auto"]["status"], "ok");
    assert_same_ellipse(&rows["auto"], &truth, 0.5);
    assert_eq!(rows["dark"]["status"], "ok");
    assert_same_ellipse(&rows["dark"], &rows["auto"], 0.05);
    // Searching only for a bright hole finds nothing on this bright-field frame: the dark hole
    // is not reported, and neither is its bright compressed rim or a highlight. (The message
    // still says "darker or brighter" although only brighter regions were searched.)
    let bright = &rows["bright"];
    assert_eq!(bright["status"], "no_hole", "{bright:?}");
    assert!(!bright["message"].is_empty());
    assert_eq!(bright["center_x_px"], "");
}

// 10. Region of interest.
#[test]
fn roi_limits_the_search_without_moving_the_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let (frame, truth) = synth_frame(tmp.path());
    let fit = |roi: Option<&str>, name: &str| {
        let out = tmp.path().join(name);
        let mut args = vec![s(&frame), "--out", s(&out)];
        if let Some(r) = roi {
            args.extend(["--roi", r]);
        }
        let o = measure(&args);
        (o.code, rows_of(&out).remove(0))
    };
    let (code, full) = fit(None, "full");
    assert_eq!(code, 0);
    assert_eq!(full["status"], "ok");
    // The hole spans about x 234–454, y 57–277; the top-left 150×150 px miss it.
    assert!(num(&truth, "center_x_px") - num(&truth, "r1_px") > 150.0);
    let (code, outside) = fit(Some("0,0,150,150"), "outside");
    assert_eq!(code, 0);
    assert_eq!(outside["status"], "no_hole", "{outside:?}");
    let (code, around) = fit(Some("200,40,300,260"), "around");
    assert_eq!(code, 0);
    assert_eq!(around["status"], "ok", "{around:?}");
    assert_eq!(around["flags"], "", "the hole is inside the ROI");
    assert_same_ellipse(&around, &full, 0.05);
    // A ROI off the frame is an error for that image, not a crash.
    let (code, off) = fit(Some("1000,1000,10,10"), "off");
    assert_eq!(code, 1);
    assert_eq!(off["status"], "error");
    assert!(off["message"].contains("ROI"), "{off:?}");
}

// ---------------------------------------------------------------------------------------------
// 11. `orifice fit`.

const FIT_KEYS: [&str; 6] = [
    "center_x_px",
    "center_y_px",
    "r1_px",
    "r2_px",
    "angle_deg",
    "fit_rms_px",
];

/// 40 points exactly on an ellipse, with extra columns around x and y.
fn ellipse_points(path: &Path, (cx, cy, a, b, deg): (f64, f64, f64, f64, f64)) {
    let (st, ct) = deg.to_radians().sin_cos();
    let mut text = String::from("id,x,y,note\n");
    for i in 0..40 {
        let u = std::f64::consts::TAU * i as f64 / 40.0 + 0.1;
        let x = cx + a * u.cos() * ct - b * u.sin() * st;
        let y = cy + a * u.cos() * st + b * u.sin() * ct;
        text += &format!("{i},{x:?},{y:?},traced by hand {i}\n");
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn fit_recovers_an_exact_ellipse_with_both_methods() {
    let tmp = tempfile::tempdir().unwrap();
    for (k, truth) in [
        (100.5, -40.25, 30.0, 12.5, 35.0),
        (512.0, 384.0, 240.0, 199.0, 151.5),
    ]
    .into_iter()
    .enumerate()
    {
        let points = tmp.path().join(format!("points{k}.csv"));
        ellipse_points(&points, truth);
        let expect = [truth.0, truth.1, truth.2, truth.3, truth.4, 0.0];
        for method in ["geometric", "direct"] {
            let o = run(orifice().arg("fit").arg(&points).args(["--method", method]));
            assert_eq!(o.code, 0, "{method}: {}", o.stderr);
            let lines: Vec<(&str, f64)> = o
                .stdout
                .lines()
                .map(|l| {
                    let (k, v) = l.split_once(' ').expect("`key value` lines");
                    (k, v.trim().parse().expect("a number"))
                })
                .collect();
            let keys: Vec<&str> = lines.iter().map(|(k, _)| *k).collect();
            assert_eq!(keys, FIT_KEYS, "{method}");
            for ((k, v), e) in lines.iter().zip(expect) {
                assert!((v - e).abs() <= 1e-6, "{method} {k}: {v} vs {e}");
            }

            let o = run(orifice()
                .arg("fit")
                .arg(&points)
                .args(["--method", method, "--json"]));
            assert_eq!(o.code, 0, "{method}: {}", o.stderr);
            let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
            let obj = json.as_object().expect("one JSON object");
            let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
            keys.sort();
            let mut want: Vec<&str> = FIT_KEYS.to_vec();
            want.push("n_points");
            want.sort();
            assert_eq!(keys, want, "{method}");
            assert_eq!(obj["n_points"], 40);
            for (k, e) in FIT_KEYS.iter().zip(expect) {
                let v = obj[*k].as_f64().unwrap();
                assert!((v - e).abs() <= 1e-6, "{method} --json {k}: {v} vs {e}");
            }
        }
    }
}

#[test]
fn fit_refuses_points_that_do_not_make_an_ellipse() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, text: String| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let four = write("four.csv", "x,y\n1,2\n3,4\n5,7\n8,1\n".into());
    let collinear = write(
        "collinear.csv",
        (0..10).fold("x,y\n".to_string(), |t, i| {
            t + &format!("{i},{}\n", 2 * i + 1)
        }),
    );
    let hyperbola = write(
        "hyperbola.csv",
        [1.0, -1.0]
            .iter()
            .flat_map(|s| (-5..=5).map(move |i| (*s, i as f64 * 0.3)))
            .fold("x,y\n".to_string(), |t, (s, u)| {
                t + &format!("{:?},{:?}\n", s * 3.0 * u.cosh(), 2.0 * u.sinh())
            }),
    );
    let no_x = write("no_x.csv", "a,y\n1,2\n3,4\n5,7\n8,1\n9,9\n".into());
    let not_a_number = write("nan.csv", "x,y\n1,2\n3,4\n5,seven\n8,1\n9,9\n".into());
    let cases = [
        (&four, "at least 5"),
        (&collinear, "collinear"),
        (&hyperbola, "not describe an ellipse"),
        (&no_x, "`x`"),
        (&not_a_number, "line 4"),
    ];
    for (path, says) in cases {
        for method in ["geometric", "direct"] {
            let o = run(orifice().arg("fit").arg(path).args(["--method", method]));
            assert_ne!(o.code, 0, "{}: {}", path.display(), o.stdout);
            assert!(o.stdout.is_empty(), "{}", o.stdout);
            assert!(
                o.stderr.contains(says) && o.stderr.contains(s(path)),
                "{method} {}: `{says}` or the file name missing from\n{}",
                path.display(),
                o.stderr
            );
        }
    }
    let o = run(orifice().arg("fit").arg(tmp.path().join("absent.csv")));
    assert_ne!(o.code, 0);
    assert!(o.stderr.contains("absent.csv"), "{}", o.stderr);
}

// ---------------------------------------------------------------------------------------------
// 12–13. `orifice synth` and `orifice evaluate`.

#[test]
fn synth_is_reproducible_and_writes_the_measurement_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let make = |name: &str, seed: &str| {
        let dir = tmp.path().join(name);
        let o = run(orifice()
            .arg("synth")
            .arg(&dir)
            .args(["--count", "2", "--seed", seed, "--size", "640x480"]));
        assert_eq!(o.code, 0, "{}", o.stderr);
        assert!(o.stdout.contains("2 frame(s)"), "{}", o.stdout);
        snapshot(&dir)
    };
    let a = make("a", "7");
    let b = make("b", "7");
    let c = make("c", "8");
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        [
            "manifest.csv",
            "truth.csv",
            "v004/hole_0000.jpg",
            "v040/hole_0001.jpg"
        ]
    );
    assert!(a == b, "the same seed gives the same bytes");
    assert_ne!(
        a["v004/hole_0000.jpg"], c["v004/hole_0000.jpg"],
        "another seed, another frame"
    );
    let (header, truth) = read_csv(&tmp.path().join("a/truth.csv"));
    assert_eq!(header, HEADER);
    assert_eq!(truth.len(), 2);
    let (mheader, manifest) = read_csv(&tmp.path().join("a/manifest.csv"));
    assert!(mheader.starts_with("file,"), "{mheader}");
    assert_eq!(manifest.len(), truth.len(), "a manifest row per frame");
    for (t, m) in truth.iter().zip(&manifest) {
        assert_eq!(t["file"], m["file"]);
        assert_eq!(num(t, "px_per_mm"), num(m, "px_per_mm"));
        let img = image::image_dimensions(tmp.path().join("a").join(&t["file"])).unwrap();
        assert_eq!(img, (640, 480));
    }
}

#[test]
fn synth_makes_irregular_tight_and_small_frames_with_their_rim_area() {
    let tmp = tempfile::tempdir().unwrap();
    let make = |name: &str, flags: &[&str]| {
        let dir = tmp.path().join(name);
        let o = run(orifice()
            .arg("synth")
            .arg(&dir)
            .args(["--count", "2", "--seed", "5", "--size", "640x480"])
            .args(flags));
        assert_eq!(o.code, 0, "{}", o.stderr);
        let (_, truth) = read_csv(&dir.join("truth.csv"));
        assert_eq!(truth.len(), 2);
        (dir, truth)
    };
    let (_, irregular) = make("irregular", &["--irregular"]);
    for t in &irregular {
        assert!(t["flags"].contains("irregular_rim"), "{t:?}");
        // the exact area is close to, but not, the least-squares ellipse's
        let ellipse = std::f64::consts::PI * num(t, "r1_px") * num(t, "r2_px");
        let rel = num(t, "area_rim_px2") / ellipse - 1.0;
        assert!(rel.abs() < 0.01 && rel != 0.0, "{rel}");
    }
    let (dir, tight) = make("tight", &["--irregular", "--tight"]);
    for t in &tight {
        let (w, h) = image::image_dimensions(dir.join(&t["file"])).unwrap();
        let fill = 2.0 * num(t, "r1_px") / w.max(h) as f64;
        assert!(fill > 0.6 && fill < 1.3, "{fill} in {w}×{h}");
    }
    let (dir, small) = make("small", &["--small"]);
    for t in &small {
        let (w, h) = image::image_dimensions(dir.join(&t["file"])).unwrap();
        assert!(
            (48..=256).contains(&w) && (48..=256).contains(&h),
            "{w}×{h}"
        );
        assert!((15.0..=50.0).contains(&num(t, "r1_px")), "{t:?}");
    }
    let o = run(orifice().args(["synth", "x", "--micrometer", "--irregular"]));
    assert_eq!(o.code, 2, "{}", o.stderr);
}

#[test]
fn evaluate_reports_zero_error_for_the_truth_itself_and_small_error_for_a_measurement() {
    let tmp = tempfile::tempdir().unwrap();
    let set = synth_set(&tmp.path().join("set"), 2, 11, "640x480");
    let truth = set.join("truth.csv");

    let o = run(orifice().arg("evaluate").arg(&truth).arg(&truth));
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.contains("2 frames, 2 ok"), "{}", o.stdout);
    assert!(o.stdout.contains("no standard errors"), "{}", o.stdout);
    assert!(o.stdout.contains("median 0.000 %"), "{}", o.stdout);
    assert!(o.stdout.contains("max 0.000 %"), "{}", o.stdout);
    assert!(o.stdout.contains("within 1 %: 100 %"), "{}", o.stdout);

    let out = tmp.path().join("out");
    let o = measure(&[
        s(&set),
        "--manifest",
        s(&set.join("manifest.csv")),
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let o = run(orifice()
        .arg("evaluate")
        .arg(out.join("measurements.csv"))
        .arg(&truth)
        .arg("--json"));
    assert_eq!(o.code, 0, "{}", o.stderr);
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let summary = &json["summary"];
    assert_eq!(summary["measured"], 2);
    let coverage = summary["coverage_1_96"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&coverage), "coverage {coverage}");
    let median = summary["median_abs_area_error_pct"].as_f64().unwrap();
    assert!(median > 0.0 && median < 1.0, "median area error {median} %");
    assert_eq!(json["frames"].as_array().unwrap().len(), 2);

    let o = run(orifice()
        .arg("evaluate")
        .arg(tmp.path().join("absent.csv"))
        .arg(&truth));
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("absent.csv"), "{}", o.stderr);
}

#[test]
fn help_and_version_describe_the_tool() {
    orifice()
        .arg("--version")
        .assert()
        .success()
        .stdout(predicate::str::contains(env!("CARGO_PKG_VERSION")));
    orifice()
        .args(["measure", "--help"])
        .assert()
        .success()
        .stdout(
            predicate::str::contains("--max-pixels").and(predicate::str::contains("Exit status")),
        );
    orifice().arg("frobnicate").assert().code(2);
}

/// On a terminal, `measure` shows frames done, frames per second and time left. `script` (from
/// util-linux) gives the command a pseudo-terminal, as a user's shell would.
#[cfg(target_os = "linux")]
#[test]
fn the_progress_bar_shows_frames_speed_and_time_left_on_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let command = format!(
        "{} measure --jobs 1 --out {} {}",
        env!("CARGO_BIN_EXE_orifice"),
        out.display(),
        repo().join("samples/standard").display()
    );
    let o = std::process::Command::new("script")
        .args(["-qec", &command, "/dev/null"])
        .output()
        .expect("`script` (util-linux) is installed");
    assert!(o.status.success(), "{o:?}");
    let screen = String::from_utf8_lossy(&o.stdout);
    assert!(screen.contains("/8 frames"), "{screen}");
    assert!(screen.contains(" frames/s  eta "), "{screen}");
    // Without a terminal (every other test) there is no bar at all.
    let plain = run(orifice()
        .args(["measure", "--out"])
        .arg(dir.path().join("o2"))
        .arg(repo().join("samples/standard")));
    assert_eq!(plain.code, 0);
    assert!(!plain.stderr.contains("frames/s"), "{}", plain.stderr);
}

// ---------------------------------------------------------------------------------------------
// The OpenCV backend: present with `--features opencv`, a usage error with a build hint without.

fn run_json(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap()
}

#[test]
fn the_version_lists_the_compiled_features() {
    let o = run(orifice().arg("--version"));
    assert_eq!(o.code, 0);
    let line = o.stdout.trim();
    assert!(
        line.starts_with(&format!("orifice {} (commit ", env!("CARGO_PKG_VERSION"))),
        "{line}"
    );
    if cfg!(feature = "opencv") {
        assert!(line.contains("features: cli, opencv; OpenCV 4."), "{line}");
    } else {
        assert!(line.ends_with("features: cli)"), "{line}");
    }
}

#[test]
fn the_default_backend_is_rust_and_run_json_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = measure(&["samples/standard/v004/hole_0000.jpg", "--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let record = run_json(&out);
    assert_eq!(record["parameters"]["backend"], "rust");
    assert!(record["parameters"].get("opencv_version").is_none());
    let o = run(orifice().args(["measure", "--help"]));
    assert!(
        o.stdout.contains("--backend") && o.stdout.contains("opencv"),
        "{}",
        o.stdout
    );
}

#[cfg(not(feature = "opencv"))]
#[test]
fn asking_for_opencv_without_the_feature_is_a_usage_error_with_the_build_hint() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = measure(&["samples/standard", "--backend", "opencv", "--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains(orifice::backend::OPENCV_NOT_BUILT),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("--features opencv"), "{}", o.stderr);
    assert!(!out.exists(), "wrote output");

    let points = tmp.path().join("points.csv");
    ellipse_points(&points, (100.0, 80.0, 30.0, 20.0, 10.0));
    for method in ["opencv-direct", "opencv-ams", "opencv-fitellipse"] {
        let o = run(orifice().arg("fit").arg(&points).args(["--method", method]));
        assert_eq!(o.code, 2, "{method}: {}", o.stderr);
        assert!(
            o.stderr.contains("--features opencv"),
            "{method}: {}",
            o.stderr
        );
        assert!(o.stdout.is_empty());
    }
}

#[cfg(feature = "opencv")]
#[test]
fn measure_with_the_opencv_backend_writes_the_same_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = measure(&[
        "samples/standard",
        "--manifest",
        "samples/standard/manifest.csv",
        "--backend",
        "opencv",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let (header, rows) = read_csv(&out.join("measurements.csv"));
    assert_eq!(header, HEADER, "exact column contract");
    assert_eq!(rows.len(), 8);
    let truth = read_csv(&repo().join("samples/standard/truth.csv")).1;
    for row in &rows {
        assert_eq!(row["status"], "ok", "{row:?}");
        for col in ["r1_mm", "r2_mm", "area_mm2", "fit_rms_px", "rim_coverage"] {
            assert!(opt(row, col).is_some(), "{col} empty: {row:?}");
        }
        let t = find(&truth, &row["file"]);
        let rel = num(row, "area_mm2") / num(t, "area_mm2") - 1.0;
        assert!(rel.abs() < 0.03, "{}: area off by {rel}", row["file"]);
    }
    let record = run_json(&out);
    assert_eq!(record["parameters"]["backend"], "opencv");
    assert!(record["parameters"]["opencv_version"]
        .as_str()
        .unwrap()
        .starts_with('4'));
}

#[cfg(feature = "opencv")]
#[test]
fn fit_with_the_opencv_methods_recovers_an_exact_ellipse() {
    let tmp = tempfile::tempdir().unwrap();
    let points = tmp.path().join("points.csv");
    let truth = (512.0, 384.0, 240.0, 150.0, 151.5);
    ellipse_points(&points, truth);
    for method in ["opencv-direct", "opencv-ams", "opencv-fitellipse"] {
        let o = run(orifice()
            .arg("fit")
            .arg(&points)
            .args(["--method", method, "--json"]));
        assert_eq!(o.code, 0, "{method}: {}", o.stderr);
        let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
        let got = |k: &str| json[k].as_f64().unwrap();
        // OpenCV works in float32 (and 4.6 not to its last bit): 0.1 px, 0.05° is plenty to
        // catch a convention slip (full axes, swapped sides, a 90° turn).
        for (k, want) in [
            ("center_x_px", truth.0),
            ("center_y_px", truth.1),
            ("r1_px", truth.2),
            ("r2_px", truth.3),
        ] {
            assert!(
                (got(k) - want).abs() < 0.1,
                "{method} {k}: {} vs {want}",
                got(k)
            );
        }
        assert!(
            (got("angle_deg") - truth.4).abs() < 0.05,
            "{method}: {}",
            got("angle_deg")
        );
        assert_eq!(json["n_points"], 40);
    }
}

/// A 320×320 frame: a dark elliptic hole and one wedge-shaped crack of `crack_px` beyond the rim
/// along +x, 4×4 supersampled.
fn cracked_frame(path: &Path, crack_px: f64) {
    let (cx, cy, a, b) = (150.0, 160.0, 80.0, 65.0);
    let img = image::GrayImage::from_fn(320, 320, |x, y| {
        let mut acc = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                let sx = x as f64 - 0.375 + 0.25 * i as f64;
                let sy = y as f64 - 0.375 + 0.25 * j as f64;
                let in_hole = ((sx - cx) / a).powi(2) + ((sy - cy) / b).powi(2) < 1.0;
                // The wedge: 6 px wide at the rim (x = cx + a), none at its tip.
                let f = (sx - (cx + a)) / crack_px;
                let in_crack = (-0.05..1.0).contains(&f) && (sy - cy).abs() < 3.0 * (1.0 - f);
                acc += if in_hole || in_crack { 40.0 } else { 190.0 };
            }
        }
        image::Luma([(acc / 16.0) as u8])
    });
    img.save(path).unwrap();
}

#[test]
fn measure_finds_a_crack_writes_cracks_csv_and_no_cracks_turns_it_off() {
    let tmp = tempfile::tempdir().unwrap();
    let photos = tmp.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    cracked_frame(&photos.join("hole.png"), 50.0);
    let out = tmp.path().join("out");
    let o = measure(&[
        s(&photos),
        "--scale",
        "100",
        "--no-report",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows = rows_of(&out);
    assert_eq!(rows[0]["status"], "ok");
    assert_eq!(rows[0]["crack_count"], "1", "{:?}", rows[0]);
    let length_mm: f64 = rows[0]["crack_length_mm"].parse().unwrap();
    assert!((length_mm - 0.5).abs() < 0.025, "{length_mm}");
    // The span: from the tip at x = 280 to the far side of the hole at x = 70.
    let span_mm: f64 = rows[0]["crack_span_mm"].parse().unwrap();
    assert!((span_mm - 2.1).abs() < 0.05, "{span_mm}");
    let (header, cracks) = read_csv(&out.join("cracks.csv"));
    assert_eq!(header.split(',').next(), Some("file"));
    assert_eq!(cracks.len(), 1);
    assert_eq!(cracks[0]["file"], "hole.png");
    let direction: f64 = cracks[0]["direction_deg"].parse().unwrap();
    assert!(direction.min(360.0 - direction) < 3.0, "{direction}");
    let start_x: f64 = cracks[0]["start_x_px"].parse().unwrap();
    assert!((start_x - 230.0).abs() < 2.0, "{start_x}");

    let off = tmp.path().join("off");
    let o = measure(&[
        s(&photos),
        "--scale",
        "100",
        "--no-report",
        "--no-cracks",
        "--out",
        s(&off),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows_off = rows_of(&off);
    assert_eq!(rows_off[0]["crack_count"], "");
    assert_eq!(rows_off[0]["cracks"], "");
    assert_eq!(
        rows_off[0]["area_mm2"], rows[0]["area_mm2"],
        "the search leaves the hole alone"
    );
    assert!(!off.join("cracks.csv").exists());

    let o = measure(&[
        s(&photos),
        "--crack-min-depth-pct",
        "150",
        "--out",
        s(&tmp.path().join("bad")),
    ]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(o.stderr.contains("--crack-min-depth-pct"), "{}", o.stderr);
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["parameters"]["cracks"], true);
    assert_eq!(
        record["parameters"]["crack_options"]["min_depth_fraction"],
        0.12
    );
}
