//! CLI tests of the review page: `measure` writes report.html with one card per row,
//! `--no-report` skips it, `orifice report DIR` rebuilds the same bytes, and `--overwrite`
//! removes it with the rest of the run.

use crate::common;

use common::{measurements as rows, orifice, s, synth_set};
use std::path::{Path, PathBuf};

/// Six synthetic 640×480 frames with their manifest, a copy of one under a name full of
/// markup, and a file that is not an image (an `error` row).
fn frames(dir: &Path) -> PathBuf {
    let set = synth_set(&dir.join("frames"), 6, 5, "640x480");
    let first = std::fs::read_dir(set.join("v004"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "jpg"))
        .expect("a v004 frame");
    std::fs::copy(&first, set.join("v004").join("a <&'\">.jpg")).unwrap();
    std::fs::write(set.join("v040").join("zz_broken.jpg"), b"not an image").unwrap();
    set
}

fn measure(set: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    orifice()
        .arg("measure")
        .arg(set)
        .args([
            "--scale",
            "200",
            "--overlays",
            "--jobs",
            "2",
            "--out",
            s(out),
        ])
        .args(extra)
        .output()
        .unwrap()
}

/// The cards section: everything from the frames' heading on (the header names the folder).
fn cards(page: &str) -> &str {
    &page[page.find("<section id=\"review\">").unwrap()..]
}

#[test]
fn measure_writes_a_report_with_a_card_per_row_and_report_rebuilds_it_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let out = tmp.path().join("out");
    let o = measure(&set, &out, &[]);
    // The broken file is an error row: exit status 1, the rest written.
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("report.html (the review page"), "{stdout}");
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    let rows = rows(&out);
    assert_eq!(rows.len(), 8);
    assert_eq!(page.matches("<article class=\"card").count(), rows.len());
    for r in &rows {
        let escaped = orifice::export::report::escape(&r.file);
        assert!(
            page.contains(&format!("data-file=\"{escaped}\"")),
            "no card for {}",
            r.file
        );
    }
    assert!(page.contains("data-file=\"v004/a &lt;&amp;&#39;&quot;&gt;.jpg\""));
    assert!(!page.contains("a <&'\">.jpg"), "a raw name on the page");
    // Every row but the error row has its thumbnail, and every overlay link leads to a file.
    let errors = rows
        .iter()
        .filter(|r| r.status == orifice::Status::Error)
        .count();
    assert_eq!(errors, 1);
    assert_eq!(
        page.matches("src=\"data:image/jpeg;base64,").count(),
        rows.len() - errors
    );
    let links: Vec<&str> = page
        .split("class=\"overlay\" href=\"")
        .skip(1)
        .map(|rest| &rest[..rest.find('"').unwrap()])
        .collect();
    assert_eq!(links.len(), rows.len() - errors);
    for link in &links {
        let decoded = percent_decode(&link.replace("&amp;", "&"));
        assert!(out.join(&decoded).is_file(), "{link} → {decoded}");
    }
    // The error row's card comes first; no network anywhere.
    let first_card = &page[page.find("<article").unwrap()..];
    assert!(first_card.starts_with("<article class=\"card s-error\""));
    assert!(!page.contains("http://") && !page.contains("https://"));

    let before = std::fs::read(out.join("report.html")).unwrap();
    let o = orifice().args(["report", s(&out)]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("8 card(s)"));
    let after = std::fs::read(out.join("report.html")).unwrap();
    assert!(before == after, "orifice report rebuilt other bytes");
}

#[test]
fn no_report_skips_the_page_and_overwrite_removes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let with = tmp.path().join("with");
    let without = tmp.path().join("without");
    measure(&set, &with, &[]);
    let o = measure(&set, &without, &["--no-report"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!without.join("report.html").exists());
    assert!(!String::from_utf8_lossy(&o.stdout).contains("report.html"));
    // Built afterwards, the page has the same cards as the one measure writes.
    let o = orifice().args(["report", s(&without)]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = std::fs::read_to_string(with.join("report.html")).unwrap();
    let b = std::fs::read_to_string(without.join("report.html")).unwrap();
    assert_eq!(cards(&a), cards(&b));
    // --overwrite removes the old run's page with its other files.
    let o = measure(&set, &with, &["--overwrite", "--no-report"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!with.join("report.html").exists());
}

#[test]
fn report_refuses_a_folder_without_a_run_and_renders_a_run_without_rows_or_velocities() {
    let tmp = tempfile::tempdir().unwrap();
    let o = orifice().args(["report", s(tmp.path())]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not the output folder of an orifice run"));
    // Frames without velocity or scale: the page says why the table and the plot are empty.
    let set = tmp.path().join("plain");
    std::fs::create_dir(&set).unwrap();
    let img = image::GrayImage::from_fn(120, 90, |x, y| image::Luma([(100 + (x + y) % 50) as u8]));
    img.save(set.join("flat.png")).unwrap();
    let out = tmp.path().join("out");
    let o = orifice()
        .arg("measure")
        .arg(&set)
        .args(["--out", s(&out)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(page.matches("<article class=\"card").count(), 1);
    assert!(page.contains("No table: "), "{page}");
    assert!(page.contains("No plot: "), "{page}");
}

/// What measure warns about while running reaches run.json and the page: here an earlier run
/// kept among the photos, which discovery skips.
#[test]
fn the_runs_own_warnings_are_recorded_and_shown_on_the_page() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    measure(&set, &set.join("earlier"), &[]);
    let out = tmp.path().join("out");
    let o = measure(&set, &out, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("earlier"), "{stderr}");
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let warnings: Vec<&str> = record["warnings"]
        .as_array()
        .expect("run.json lists the warnings")
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    let skipped = warnings
        .iter()
        .find(|w| w.contains("earlier"))
        .unwrap_or_else(|| panic!("no warning about the skipped run in {warnings:?}"));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains("warnings while measuring"), "{page}");
    let shown = orifice::export::report::escape(skipped);
    assert!(page.contains(&shown), "{shown} is not on the page");
    // Rebuilt from the folder, the page still shows it.
    std::fs::remove_file(out.join("report.html")).unwrap();
    let o = orifice().args(["report", s(&out)]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains(&shown));
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 3 <= b.len() {
            out.push(u8::from_str_radix(&s[i + 1..i + 3], 16).unwrap());
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).unwrap()
}
