//! orifice's ROIs against a real ImageJ, both ways:
//! - ImageJ opens the `RoiSet.zip` that `measure --imagej-rois` writes and measures each ROI on
//!   its frame: the area is π·r1·r2 and the centroid the centre (plus ImageJ's half pixel);
//! - ROIs that ImageJ itself made (`tests/fixtures/imagej/`, see its README) read back as the
//!   ellipses ImageJ's own Measure reports.
//!
//! The first needs Debian's ImageJ (`/usr/share/java/ij.jar`, run headless under `xvfb-run`);
//! without it that test says so and passes, unless `ORIFICE_REQUIRE_IMAGEJ` is set, as `.ci/run`
//! does after installing it.

use crate::common;

use common::{orifice, synth_set};
use std::path::{Path, PathBuf};
use std::process::Command;

const IJ_JAR: &str = "/usr/share/java/ij.jar";

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/imagej")
}

fn imagej_available() -> bool {
    let ready = Path::new(IJ_JAR).is_file()
        && Command::new("xvfb-run").arg("--help").output().is_ok()
        && Command::new("java").arg("-version").output().is_ok();
    if !ready {
        assert!(
            std::env::var_os("ORIFICE_REQUIRE_IMAGEJ").is_none(),
            "ORIFICE_REQUIRE_IMAGEJ is set but ImageJ ({IJ_JAR}), java or xvfb-run is missing"
        );
        eprintln!("skipped: no ImageJ ({IJ_JAR}), java or xvfb-run");
    }
    ready
}

/// Run an ImageJ macro headless and return what it printed.
fn run_macro(dir: &Path, text: &str) -> String {
    let path = dir.join("check.ijm");
    std::fs::write(&path, text).unwrap();
    let o = Command::new("timeout")
        .args(["300", "xvfb-run", "-a", "java", "-Djava.awt.headless=false"])
        .args(["-jar", IJ_JAR, "-batch"])
        .arg(&path)
        .current_dir(dir)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "ImageJ failed: {}\n{out}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// Parse "key,value,…" lines that follow a `tag` at their start.
fn tagged<'a>(out: &'a str, tag: &str) -> Vec<Vec<&'a str>> {
    out.lines()
        .filter_map(|l| l.strip_prefix(tag))
        .map(|l| l.split(',').collect())
        .collect()
}

#[test]
fn imagej_measures_the_roi_set_as_orifice_does() {
    if !imagej_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let set = synth_set(&tmp.path().join("frames"), 4, 21, "640x480");
    let out = tmp.path().join("out");
    let o = orifice()
        .arg("measure")
        .arg(&set)
        .args(["--manifest"])
        .arg(set.join("manifest.csv"))
        .args(["--imagej-rois", "--no-report", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = orifice::export::read_measurements(&out.join("measurements.csv")).unwrap();
    let measured: Vec<_> = rows
        .iter()
        .filter_map(|r| Some((r, r.ellipse()?)))
        .collect();
    assert_eq!(measured.len(), 4, "every frame has an ellipse");
    let files: Vec<&str> = measured.iter().map(|(r, _)| r.file.as_str()).collect();
    let zip = out.join("rois").join("RoiSet.zip");
    let text = format!(
        r#"setBatchMode(true);
run("Set Measurements...", "area centroid redirect=None decimal=6");
files = split("{files}", ",");
for (f = 0; f < files.length; f++) {{
  open("{set}/" + files[f]);
  roiManager("reset");
  roiManager("Open", "{zip}");
  for (i = 0; i < roiManager("count"); i++) {{
    if (call("ij.plugin.frame.RoiManager.getName", i) == files[f]) {{
      roiManager("select", i);
      List.setMeasurements;
      print("roi," + files[f] + "," + selectionType() + "," + List.getValue("Area") + "," + List.getValue("X") + "," + List.getValue("Y"));
    }}
  }}
  close();
}}
"#,
        files = files.join(","),
        set = set.display(),
        zip = zip.display(),
    );
    let printed = run_macro(tmp.path(), &text);
    let found = tagged(&printed, "roi,");
    assert_eq!(found.len(), 4, "one ROI per frame, by name:\n{printed}");
    let (mut worst_area, mut worst_centre) = (0.0f64, 0.0f64);
    for f in &found {
        let (row, e) = measured.iter().find(|(r, _)| r.file == f[0]).unwrap();
        // An EllipseRoi is ImageJ's freehand type (3) with the ellipse subtype.
        assert_eq!(f[1], "3", "{}: selection type", row.file);
        let area: f64 = f[2].parse().unwrap();
        let (x, y): (f64, f64) = (f[3].parse().unwrap(), f[4].parse().unwrap());
        let expected = e.area_px2();
        assert!(
            (area / expected - 1.0).abs() < 0.005,
            "{}: ImageJ's area {area} px² against π·r1·r2 = {expected:.1}",
            row.file
        );
        let off = (x - 0.5 - e.center_x_px).hypot(y - 0.5 - e.center_y_px);
        worst_area = worst_area.max((area / expected - 1.0).abs());
        worst_centre = worst_centre.max(off);
        assert!(
            off < 0.1,
            "{}: ImageJ's centroid ({x}, {y}) is {off:.3} px from the centre + 0.5",
            row.file
        );
    }
    println!(
        "ImageJ on orifice's ROIs: area within {:.3} % of π·r1·r2, centroid within {worst_centre:.3} px",
        100.0 * worst_area
    );
}

/// One row of `measured.csv`: what ImageJ's Measure reported for a fixture ROI.
struct Measured {
    name: String,
    area_px2: f64,
    centroid: (f64, f64),
    major: f64,
    minor: f64,
    angle_deg: f64,
}

fn imagej_measured() -> Vec<Measured> {
    let text = std::fs::read_to_string(fixtures().join("measured.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let n = |i: usize| v[i].parse::<f64>().unwrap();
            Measured {
                name: v[0].to_string(),
                area_px2: n(2),
                centroid: (n(3), n(4)),
                major: n(5),
                minor: n(6),
                angle_deg: n(7),
            }
        })
        .collect()
}

#[test]
fn rois_made_by_imagej_itself_read_back_as_imagej_measures_them() {
    let measured = imagej_measured();
    assert_eq!(measured.len(), 5);
    for m in &measured {
        let path = fixtures().join(format!("{}.roi", m.name));
        let o = orifice()
            .arg("fit")
            .arg(&path)
            .arg("--json")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{}: {}",
            m.name,
            String::from_utf8_lossy(&o.stderr)
        );
        let fit: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let num = |k: &str| {
            fit[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{}: no {k}", m.name))
        };
        let (r1, r2) = (num("r1_px"), num("r2_px"));
        // ImageJ's Fit Ellipse keeps the region's area, so its axes are the ellipse of the
        // same area and second moments; orifice's are those of the outline itself.
        for (ours, theirs, what) in [(2.0 * r1, m.major, "major"), (2.0 * r2, m.minor, "minor")] {
            assert!(
                (ours / theirs - 1.0).abs() < 0.005,
                "{}: {what} axis {ours:.3} px against ImageJ's {theirs:.3}",
                m.name
            );
        }
        let area = std::f64::consts::PI * r1 * r2;
        // ImageJ's area is the region's pixel count: for the 36-gon, the polygon inscribed in
        // the ellipse through its vertices, 0.5 % smaller than that ellipse (sin x / x with
        // x = 2π/36); the denser outlines are within 0.5 %.
        let tolerance = if m.name == "polygon" { 0.01 } else { 0.005 };
        assert!(
            (area / m.area_px2 - 1.0).abs() < tolerance,
            "{}: area {area:.1} px² against ImageJ's {}",
            m.name,
            m.area_px2
        );
        // ImageJ measures angles counter-clockwise with y up, orifice from +x towards +y with
        // y down: the same axis is at 180° − ImageJ's angle (mod 180°).
        let turn = (num("angle_deg") - (180.0 - m.angle_deg)).rem_euclid(180.0);
        let turn = turn.min(180.0 - turn);
        assert!(
            turn < 0.5,
            "{}: angle {:.2}° against ImageJ's {:.2}°",
            m.name,
            num("angle_deg"),
            m.angle_deg
        );
        let (cx, cy) = (num("center_x_px"), num("center_y_px"));
        let off = (cx + 0.5 - m.centroid.0).hypot(cy + 0.5 - m.centroid.1);
        assert!(
            off < 0.1,
            "{}: centre ({cx:.3}, {cy:.3}) + 0.5 is {off:.3} px from ImageJ's centroid",
            m.name
        );
    }
    // The same ROIs in the zip ImageJ's ROI Manager saved are read as the single files are.
    let zip = orifice::imagej_roi::read_rois(&fixtures().join("RoiSet.zip")).unwrap();
    let names: Vec<&str> = zip.iter().filter_map(|r| r.name.as_deref()).collect();
    let kinds = ["ellipse", "oval", "polygon", "freehand", "traced"];
    assert_eq!(names, kinds, "names and order of the zip's ROIs");
    for roi in &zip {
        let name = roi.name.as_deref().unwrap();
        assert_eq!(roi.kind.to_string(), name, "the type ImageJ gave {name}");
        let single = orifice::imagej_roi::read_rois(&fixtures().join(format!("{name}.roi")))
            .unwrap()
            .remove(0);
        assert_eq!(roi, &single, "{name}");
    }
}
