//! ImageJ/Fiji ROIs through the binary: `measure --imagej-rois` writes them, `fit` reads them,
//! `measure --rois` measures the frames they name from them, and `--overwrite` and `--resume`
//! treat them as the run's own files.
//!
//! The frames are small `orifice synth` frames (with a blank one that has no hole), made once
//! per test in a temporary folder. The ROIs are read back with the library's decoder, whose
//! byte layout the unit tests check against ImageJ's RoiDecoder/RoiEncoder.

use crate::common;

use common::{measurements, orifice, run, s, synth_set, Out};
use orifice::imagej_roi::{
    decode_roi_set, encode_ellipse, encode_polygon, encode_roi_set, read_rois, RoiKind, RoiShape,
};
use orifice::{Ellipse, Measurement, Source, Status};
use std::path::{Path, PathBuf};

const FRAMES: usize = 4;
/// How close the ellipse read back from an ROI is to the row's (px): f32 storage of
/// coordinates of a few hundred px.
const ROUND_TRIP_TOL_PX: f64 = 1e-3;

/// Synthetic frames in velocity folders, plus `v004/blank.png`, which has no hole.
fn frames(dir: &Path) -> PathBuf {
    let set = synth_set(&dir.join("frames"), FRAMES, 5, "480x360");
    image::GrayImage::from_pixel(200, 150, image::Luma([128]))
        .save(set.join("v004").join("blank.png"))
        .unwrap();
    set
}

fn measure(set: &Path, out: &Path, extra: &[&str]) -> Out {
    run(orifice()
        .arg("measure")
        .arg(set)
        .args(["--manifest", s(&set.join("manifest.csv"))])
        .args(["--jobs", "1", "--no-report", "--out", s(out)])
        .args(extra))
}

fn assert_same(got: &Ellipse, want: &Ellipse, tol: f64, what: &str) {
    let close = (got.center_x_px - want.center_x_px).abs() < tol
        && (got.center_y_px - want.center_y_px).abs() < tol
        && (got.r1_px - want.r1_px).abs() < tol
        && (got.r2_px - want.r2_px).abs() < tol;
    assert!(close, "{what}: {got:?} vs {want:?}");
}

fn fit_values(stdout: &str) -> Ellipse {
    let get = |key: &str| -> f64 {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix(' '))
            .unwrap_or_else(|| panic!("no {key} in\n{stdout}"))
            .trim()
            .parse()
            .unwrap()
    };
    Ellipse::new(
        get("center_x_px"),
        get("center_y_px"),
        get("r1_px"),
        get("r2_px"),
        get("angle_deg").to_radians(),
    )
}

#[test]
fn measure_writes_every_ellipse_as_an_imagej_roi_and_fit_reads_them_back() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let out = tmp.path().join("out");
    let o = measure(&set, &out, &["--imagej-rois", "rim"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows = measurements(&out);
    assert_eq!(rows.len(), FRAMES + 1);
    let with_ellipse: Vec<&Measurement> = rows.iter().filter(|r| r.ellipse().is_some()).collect();
    assert_eq!(with_ellipse.len(), FRAMES, "{rows:?}");
    let blank = rows.iter().find(|r| r.file == "v004/blank.png").unwrap();
    assert_eq!(blank.status, Status::NoHole);

    let rois_dir = out.join("rois");
    let set_bytes = std::fs::read(rois_dir.join("RoiSet.zip")).unwrap();
    let in_zip = decode_roi_set(&set_bytes).unwrap();
    let names: Vec<&str> = in_zip.iter().map(|r| r.name.as_deref().unwrap()).collect();
    let mut want = Vec::new();
    for r in &with_ellipse {
        want.push(r.file.clone());
        want.push(format!("{}-rim", r.file));
    }
    assert_eq!(
        names, want,
        "an ellipse and a rim per frame with a hole, in row order"
    );
    assert!(!rois_dir.join("v004/blank.png.roi").exists());

    for row in &with_ellipse {
        let truth = row.ellipse().unwrap();
        let ellipse_roi = in_zip.iter().find(|r| r.name.as_deref() == Some(&row.file));
        let ellipse_roi = ellipse_roi.unwrap();
        assert_eq!(ellipse_roi.kind, RoiKind::Ellipse);
        let RoiShape::Ellipse(e) = ellipse_roi.shape else {
            panic!("{ellipse_roi:?}")
        };
        assert_same(&e, &truth, ROUND_TRIP_TOL_PX, &row.file);

        // One .roi per frame beside the overlay's path, the same ROI as in the zip.
        let single = rois_dir.join(format!("{}.roi", row.file));
        let from_file = read_rois(&single).unwrap();
        assert_eq!(from_file, vec![ellipse_roi.clone()]);
        // ImageJ's pixel centres are at +0.5: the major axis's ends, x1 and x2 (floats at bytes
        // 18 and 26), straddle the ImageJ centre.
        let bytes = std::fs::read(&single).unwrap();
        let f = |at: usize| f32::from_be_bytes(bytes[at..at + 4].try_into().unwrap()) as f64;
        let mid_x = 0.5 * (f(18) + f(26));
        assert!((mid_x - (truth.center_x_px + 0.5)).abs() < ROUND_TRIP_TOL_PX);

        // `orifice fit` gives the ellipse of an ellipse ROI exactly...
        let o = run(orifice().arg("fit").arg(&single));
        assert_eq!(o.code, 0, "{}", o.stderr);
        assert_same(&fit_values(&o.stdout), &truth, ROUND_TRIP_TOL_PX, "fit");
        // ...and fits the rim polygon with the geometric fit: the points the fit accepted
        // give back nearly the same ellipse.
        let rim = rois_dir.join(format!("{}-rim.roi", row.file));
        let rim_roi = &read_rois(&rim).unwrap()[0];
        assert_eq!(rim_roi.kind, RoiKind::Polygon);
        let o = run(orifice().arg("fit").arg(&rim).arg("--json"));
        assert_eq!(o.code, 0, "{}", o.stderr);
        let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
        let RoiShape::Outline(points) = &rim_roi.shape else {
            panic!()
        };
        assert_eq!(json["n_points"], points.len());
        let fitted = Ellipse::new(
            json["center_x_px"].as_f64().unwrap(),
            json["center_y_px"].as_f64().unwrap(),
            json["r1_px"].as_f64().unwrap(),
            json["r2_px"].as_f64().unwrap(),
            0.0,
        );
        assert_same(&fitted, &truth, 0.5, "rim fit");
    }
}

#[test]
fn fit_refuses_rois_that_outline_no_hole() {
    let tmp = tempfile::tempdir().unwrap();
    // A straight line ROI as ImageJ writes one: type 3, the ends as floats.
    let mut line = vec![0u8; 64];
    line[..4].copy_from_slice(b"Iout");
    line[4..6].copy_from_slice(&228u16.to_be_bytes());
    line[6] = 3;
    line[18..22].copy_from_slice(&10.0f32.to_be_bytes());
    line[26..30].copy_from_slice(&40.0f32.to_be_bytes());
    let line_path = tmp.path().join("line.roi");
    std::fs::write(&line_path, &line).unwrap();
    // A polygon header announcing 20 points that are not there.
    let mut cut = line.clone();
    cut[6] = 0;
    cut[16..18].copy_from_slice(&20u16.to_be_bytes());
    let cut_path = tmp.path().join("cut.roi");
    std::fs::write(&cut_path, &cut).unwrap();
    let png_path = tmp.path().join("photo.roi");
    std::fs::write(&png_path, b"\x89PNG\r\n\x1a\n").unwrap();
    for (path, says) in [
        (&line_path, "line ROIs are not supported"),
        (&cut_path, "truncated"),
        (&png_path, "not an ImageJ ROI"),
    ] {
        let o = run(orifice().arg("fit").arg(path));
        assert_eq!(o.code, 2, "{}: {}", path.display(), o.stdout);
        assert!(
            o.stderr.contains(says) && o.stderr.contains(s(path)),
            "{}: {}",
            path.display(),
            o.stderr
        );
    }
}

#[test]
fn the_rois_are_the_runs_own_files_for_overwrite_and_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let out = tmp.path().join("out");
    assert_eq!(measure(&set, &out, &[]).code, 0);
    assert!(!out.join("rois").exists(), "no ROIs unless asked for");

    let o = measure(&set, &out, &["--overwrite", "--imagej-rois"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let zip = out.join("rois/RoiSet.zip");
    let clean = std::fs::read(&zip).unwrap();
    assert_eq!(
        decode_roi_set(&clean).unwrap().len(),
        FRAMES,
        "no rim unless asked for"
    );
    let first = measurements(&out)
        .into_iter()
        .find(|r| r.ellipse().is_some())
        .unwrap();
    let first_roi = out.join("rois").join(format!("{}.roi", first.file));
    assert!(first_roi.is_file());
    assert!(!out.join(format!("rois/{}-rim.roi", first.file)).exists());

    // A complete run that lost its zip (killed while writing it) gets it again, the same.
    std::fs::remove_file(&zip).unwrap();
    let o = measure(&set, &out, &["--resume", "--imagej-rois"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(std::fs::read(&zip).unwrap(), clean);

    // An interrupted run whose frame lost its ROI measures that frame again.
    let record_path = out.join("run.json");
    let mut record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&record_path).unwrap()).unwrap();
    record["complete"] = false.into();
    std::fs::write(&record_path, serde_json::to_vec(&record).unwrap()).unwrap();
    std::fs::remove_file(&first_roi).unwrap();
    let o = measure(&set, &out, &["--resume", "--imagej-rois"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        o.stderr
            .contains(&format!("{} of {} frame(s) kept", FRAMES, FRAMES + 1)),
        "{}",
        o.stderr
    );
    assert!(first_roi.is_file());
    assert_eq!(std::fs::read(&zip).unwrap(), clean);

    // Resuming with other ROI settings would mix two runs.
    let o = measure(&set, &out, &["--resume", "--imagej-rois", "rim"]);
    assert_ne!(o.code, 0);
    assert!(o.stderr.contains("imagej_rois"), "{}", o.stderr);

    // An overwrite without ROIs removes them all, and the emptied folders.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = measure(&set, &out, &["--overwrite"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(!out.join("rois").exists());
    assert!(out.join("notes.txt").is_file());
}

#[test]
fn measure_takes_a_persons_rois_for_the_frames_they_name() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let auto_out = tmp.path().join("auto");
    assert_eq!(measure(&set, &auto_out, &[]).code, 0);
    let auto = measurements(&auto_out);
    let holes: Vec<&Measurement> = auto.iter().filter(|r| r.ellipse().is_some()).collect();
    // A person moves one ellipse, outlines another as a polygon, and gives the blank frame
    // (no hole found) an oval-like ellipse of their own.
    let moved = holes[0].ellipse().unwrap().translated(3.0, -2.0);
    let outlined = Ellipse::new(150.0, 120.0, 40.0, 25.0, 0.4);
    let outline: Vec<(f64, f64)> = (0..36)
        .map(|i| outlined.point_at(i as f64 * std::f64::consts::TAU / 36.0))
        .collect();
    let drawn = Ellipse::new(100.0, 75.0, 20.0, 12.0, 1.0);
    let zip = tmp.path().join("RoiSet.zip");
    let roi_set = encode_roi_set(&[
        (
            holes[0].file.clone(),
            encode_ellipse(&moved, &holes[0].file).unwrap(),
        ),
        (
            holes[1].file.clone(),
            encode_polygon(&outline, &holes[1].file).unwrap(),
        ),
        (
            "v004/blank.png".into(),
            encode_ellipse(&drawn, "v004/blank.png").unwrap(),
        ),
        // orifice's own rim outline, handed back with the ellipses, is skipped.
        (
            format!("{}-rim", holes[2].file),
            encode_polygon(&outline, &format!("{}-rim", holes[2].file)).unwrap(),
        ),
    ])
    .unwrap();
    std::fs::write(&zip, &roi_set).unwrap();

    let out = tmp.path().join("manual");
    let o = measure(&set, &out, &["--rois", s(&zip)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let manual = measurements(&out);
    assert_eq!(manual.len(), auto.len());
    for (m, a) in manual.iter().zip(&auto) {
        let want = if m.file == holes[0].file {
            Some(moved)
        } else if m.file == holes[1].file {
            Some(outlined)
        } else if m.file == "v004/blank.png" {
            Some(drawn)
        } else {
            None
        };
        match want {
            Some(e) => {
                assert_eq!((m.status, m.source), (Status::Ok, Source::Manual), "{m:?}");
                assert_same(&m.ellipse().unwrap(), &e, 1e-3, &m.file);
                // The scale still comes from the manifest.
                assert_eq!(m.px_per_mm, a.px_per_mm);
            }
            None => assert_eq!(m, a, "a frame without an ROI is measured as before"),
        }
    }
    let text = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    assert!(text
        .lines()
        .next()
        .unwrap()
        .contains(",area_se_mm2,source,"));
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    let rois = &record["parameters"]["rois"];
    assert_eq!(rois["path"], s(&zip));
    let sha = orifice::image_io::sha256_of_file(&zip).unwrap();
    assert_eq!(rois["sha256"], sha.as_str());

    // A folder of .roi files does the same; an ROI that names no frame is refused, by name,
    // before anything is written.
    let dir = tmp.path().join("rois");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(
        dir.join("a.roi"),
        encode_ellipse(&moved, &holes[0].file).unwrap(),
    )
    .unwrap();
    let out2 = tmp.path().join("folder");
    assert_eq!(measure(&set, &out2, &["--rois", s(&dir)]).code, 0);
    let from_folder = measurements(&out2);
    let row = from_folder
        .iter()
        .find(|r| r.file == holes[0].file)
        .unwrap();
    assert_eq!(row.source, Source::Manual);
    std::fs::write(
        dir.join("b.roi"),
        encode_ellipse(&drawn, "v999/missing.jpg").unwrap(),
    )
    .unwrap();
    let out3 = tmp.path().join("refused");
    let o = measure(&set, &out3, &["--rois", s(&dir)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("`v999/missing.jpg` names no frame"),
        "{}",
        o.stderr
    );
    assert!(!out3.join("measurements.csv").exists());
}
