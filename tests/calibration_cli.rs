//! CLI tests of calibration files in `orifice measure` (and of `orifice calibrate`).

use crate::common;

use common::{orifice, repo, run, Out};
use std::path::{Path, PathBuf};

fn rows(csv_path: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(csv_path).unwrap();
    r.records().map(|x| x.unwrap()).collect()
}

const CAL: &str = r#"
[zoom.1x]
px_per_mm = 150.0
px_per_mm_se = 0.2
method = "micrometer"
source_image = "slide-1x.png"
source_sha256 = "00"
date = "2026-12-14T00:00:00Z"

[zoom.default]
px_per_mm = 250.0
px_per_mm_se = 0.1
method = "micrometer"
source_image = "slide.png"
source_sha256 = "11"
date = "2026-12-14T00:00:00Z"
"#;

#[test]
fn measure_takes_the_scale_from_the_calibration_file() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("cal.toml");
    std::fs::write(&cal, CAL).unwrap();
    let frames = repo().join("samples/standard/v004");
    let out = dir.path().join("out");
    let o = orifice()
        .args(["measure", frames.to_str().unwrap(), "--calibration"])
        .arg(&cal)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let measured = rows(&out.join("measurements.csv"));
    assert_eq!(measured.len(), 2, "both v004 frames");
    for r in measured {
        assert_eq!(&r[8], "250.0", "the default entry: {r:?}");
        let r1_px: f64 = r[5].parse().unwrap();
        let r1_mm: f64 = r[9].parse().unwrap();
        assert!((r1_mm - r1_px / 250.0).abs() < 1e-12);
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let bytes = std::fs::read(&cal).unwrap();
    assert_eq!(
        record["calibration"]["sha256"],
        orifice::image_io::sha256_hex(&bytes)
    );
    assert_eq!(record["inputs"][0]["calibration_zoom"], "default");

    // --zoom picks another entry; an unknown one is an error row naming it and the labels.
    let o = orifice()
        .args([
            "measure",
            frames.to_str().unwrap(),
            "--zoom",
            "1x",
            "--calibration",
        ])
        .arg(&cal)
        .arg("--overwrite")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let measured = rows(&out.join("measurements.csv"));
    assert_eq!(measured.len(), 2, "both v004 frames");
    assert!(measured.iter().all(|r| &r[8] == "150.0"));
    let o = orifice()
        .args([
            "measure",
            frames.to_str().unwrap(),
            "--zoom",
            "4x",
            "--calibration",
        ])
        .arg(&cal)
        .arg("--overwrite")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let measured = rows(&out.join("measurements.csv"));
    assert_eq!(measured.len(), 2, "both v004 frames");
    for r in measured {
        assert_eq!(&r[2], "error");
        assert!(
            r[15].contains("`4x`") && r[15].contains("1x, default"),
            "{r:?}"
        );
    }
}

#[test]
fn a_manifest_zoom_column_selects_the_entry_per_image() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("cal.toml");
    std::fs::write(&cal, CAL).unwrap();
    let frames = repo().join("samples/standard/v004");
    for f in ["hole_0000.jpg", "hole_0004.jpg"] {
        std::fs::copy(frames.join(f), dir.path().join(f)).unwrap();
    }
    let manifest = dir.path().join("m.csv");
    std::fs::write(
        &manifest,
        "file,zoom\nhole_0000.jpg,1x\nhole_0004.jpg,default\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = orifice()
        .args(["measure", "--manifest"])
        .arg(&manifest)
        .arg("--calibration")
        .arg(&cal)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = rows(&out.join("measurements.csv"));
    assert_eq!((&r[0][8], &r[1][8]), ("150.0", "250.0"));
}

#[test]
fn bad_calibration_files_and_flags_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let frames = repo().join("samples/standard/v004");
    let cal = dir.path().join("bad.toml");
    std::fs::write(&cal, "[zoom.default]\npx_per_mm = 0\n").unwrap();
    let o = orifice()
        .args(["measure", frames.to_str().unwrap(), "--calibration"])
        .arg(&cal)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml"), "{err}");
    let o = orifice()
        .args([
            "measure",
            frames.to_str().unwrap(),
            "--scale",
            "100",
            "--calibration",
        ])
        .arg(&cal)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "--scale and --calibration conflict"
    );
    let o = orifice()
        .args(["measure", frames.to_str().unwrap(), "--zoom", "1x"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "--zoom needs --calibration");
}

fn real(name: &str) -> PathBuf {
    repo().join("tests/fixtures/real").join(name)
}

fn calibrate(args: &[&str]) -> Out {
    run(orifice().arg("calibrate").args(args))
}

#[test]
fn the_real_micrometer_photo_calibrates_within_its_known_answer() {
    let img = real("stage-micrometer-10um-cal10.png");
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = calibrate(&[img.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    for k in [
        "px_per_mm",
        "um_per_px",
        "px_per_mm_se",
        "angle_deg",
        "ticks_used",
    ] {
        assert!(j[k].is_number(), "{k}: {j}");
    }
    assert_eq!(j["method"], "micrometer");
    // 89 ticks = 890 µm = 688.33 px by the photo's own annotation: 773.4 px/mm.
    let s = j["px_per_mm"].as_f64().unwrap();
    assert!((s / 773.4 - 1.0).abs() < 0.003, "{s}");
    let bytes = std::fs::read(&img).unwrap();
    assert_eq!(j["image_sha256"], orifice::image_io::sha256_hex(&bytes));

    // The calibration-slide check: PASS exits 0, FAIL exits 1, with the numbers.
    let Out {
        code, stdout: out, ..
    } = calibrate(&[
        img.to_str().unwrap(),
        "--expect",
        "773.4",
        "--tolerance-pct",
        "0.3",
    ]);
    assert_eq!(code, 0);
    assert!(out.contains("PASS") && out.contains("773.400"), "{out}");
    let Out {
        code, stdout: out, ..
    } = calibrate(&[
        img.to_str().unwrap(),
        "--expect",
        "700",
        "--tolerance-pct",
        "1",
    ]);
    assert_eq!(code, 1);
    assert!(out.contains("FAIL") && out.contains("+10."), "{out}");
    let Out {
        code, stderr: err, ..
    } = calibrate(&[
        img.to_str().unwrap(),
        "--expect",
        "0",
        "--tolerance-pct",
        "1",
    ]);
    assert_eq!(code, 2, "{err}");
    let Out { code, .. } = calibrate(&[img.to_str().unwrap(), "--expect", "700"]);
    assert_eq!(code, 2, "--expect needs --tolerance-pct");
}

#[test]
fn the_real_scale_bar_and_the_calibration_file() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("cal.toml");
    let overlay = dir.path().join("bar.png");
    let img = real("coral-embryos-500um-bar.jpg");
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = calibrate(&[
        img.to_str().unwrap(),
        "--scale-bar-um",
        "500",
        "--json",
        "--zoom",
        "2x",
        "--out",
        cal.to_str().unwrap(),
        "--overlay",
        overlay.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The 500 µm bar is 292 px long: 584 px/mm.
    assert!(
        (j["bar_length_px"].as_f64().unwrap() / 292.0 - 1.0).abs() < 0.01,
        "{j}"
    );
    assert!(
        (j["px_per_mm"].as_f64().unwrap() / 584.0 - 1.0).abs() < 0.01,
        "{j}"
    );
    assert_eq!(j["method"], "scale_bar");
    let pic = image::open(&overlay).unwrap();
    assert_eq!((pic.width(), pic.height()), (2880, 2048));
    // A second entry keeps the first.
    let micrometer = real("stage-micrometer-10um-cal10.png");
    let Out {
        code, stderr: err, ..
    } = calibrate(&[micrometer.to_str().unwrap(), "--out", cal.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let loaded = orifice::calibrate::file::load(&cal).unwrap();
    assert_eq!(loaded.file.zoom.len(), 2);
    assert!((loaded.entry("2x").unwrap().px_per_mm / 584.0 - 1.0).abs() < 0.01);
    assert_eq!(loaded.entry("default").unwrap().method, "micrometer");
    // A corrupt calibration file is reported, not overwritten.
    std::fs::write(&cal, "not = = toml").unwrap();
    let Out {
        code, stderr: err, ..
    } = calibrate(&[micrometer.to_str().unwrap(), "--out", cal.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("cal.toml"), "{err}");
    assert_eq!(std::fs::read_to_string(&cal).unwrap(), "not = = toml");
}

#[test]
fn a_photo_without_a_scale_is_an_error_not_a_number() {
    let hole = repo().join("samples/standard/v004/hole_0000.jpg");
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = calibrate(&[hole.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.is_empty(), "no number is printed: {out}");
    assert!(
        err.contains("hole_0000.jpg") && (err.contains("no scale") || err.contains("ambiguous")),
        "{err}"
    );
    let Out {
        code, stderr: err, ..
    } = calibrate(&[hole.to_str().unwrap(), "--scale-bar-um", "500"]);
    assert_eq!(code, 1);
    assert!(err.contains("hole_0000.jpg"), "{err}");
}

#[test]
fn synthetic_micrometer_slides_calibrate_to_their_truth() {
    let dir = tempfile::tempdir().unwrap();
    let o = orifice()
        .args(["synth", "--micrometer", "--count", "3", "--seed", "11"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let mut r = csv::Reader::from_path(dir.path().join("truth.csv")).unwrap();
    let truth: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(truth.len(), 3);
    for t in truth {
        let img = dir.path().join(&t[0]);
        let Out {
            code,
            stdout: out,
            stderr: err,
        } = calibrate(&[img.to_str().unwrap(), "--json"]);
        assert_eq!(code, 0, "{}: {err}", &t[0]);
        let j: serde_json::Value = serde_json::from_str(&out).unwrap();
        let want: f64 = t[1].parse().unwrap();
        let got = j["px_per_mm"].as_f64().unwrap();
        assert!(
            (got / want - 1.0).abs() < 0.0005,
            "{}: {got} vs {want}",
            &t[0]
        );
    }
}
