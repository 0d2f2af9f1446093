//! CLI tests of `orifice toughness`: J_ic against a hand-computed case in every format, the
//! atomic `--out`, and each error and note naming its file.

use crate::common;

use common::{assert_fails, orifice, run, s, write, Out};
use orifice::ellipse::Ellipse;
use orifice::segment::cracks::Crack;
use orifice::{Measurement, Status};
use std::path::{Path, PathBuf};

fn toughness(args: &[&str]) -> Out {
    run(orifice().arg("toughness").args(args))
}

/// An `ok` frame at `v` mm/s, measured at 100 px/mm, whose crack search found one crack per
/// entry of `lengths_px` (px along its path), written through the crate's own row.
fn frame(file: &str, v: f64, lengths_px: &[f64]) -> Measurement {
    let hole = Ellipse::new(500.0, 500.0, 100.0, 80.0, 0.0);
    let cracks: Vec<Crack> = lengths_px
        .iter()
        .map(|&l| Crack {
            start_px: (600.0, 500.0),
            tip_px: (600.0 + l, 500.0),
            length_px: l,
            width_px: 2.0,
        })
        .collect();
    let mut m = Measurement::empty(file, Some(v), Status::Ok);
    m.set_ellipse(&hole, Some(100.0));
    m.set_cracks(&hole, &cracks, Some(100.0));
    m
}

/// The hand-computed case. Curves (linear, so the trapezoid rule is exact), both over
/// 0–20 mm:
/// * 4 mm/s: P = 0.1·x + 0.5 N, P′ = 0.05·x N: W = 0.025·400 + 0.5·20 = 20 mJ = 0.02 J;
/// * 40 mm/s: P = 0.1·x N, P′ = 0.05·x N: W = 0.025·400 = 10 mJ = 0.01 J.
///
/// Frames (100 px/mm): 4 mm/s has cracks of 100 + 50 px (1.5 mm), 150 px (1.5 mm) and none
/// (0 mm), so a = 1 mm, SD = √((0.25 + 0.25 + 1)/2) = √0.75 mm, SE = 0.5 mm; 40 mm/s has 50 px
/// (0.5 mm) twice: a = 0.5 mm, SD = 0.
///
/// J = W/(a·l) with l = 20 mm: 4 mm/s: 0.02/(1e-3·0.02) = 1000 J/m², SE = 1000·0.5/1 =
/// 500 J/m²; 40 mm/s: 0.01/(0.5e-3·0.02) = 1000 J/m², SE 0.
struct Case {
    dir: tempfile::TempDir,
    curves: PathBuf,
    measurements: PathBuf,
}

fn case() -> Case {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("curves")).unwrap();
    write(
        d,
        "curves/v4_p.csv",
        "depth_mm,force_n\n0,0.5\n10,1.5\n20,2.5\n",
    );
    write(d, "curves/v4_p2.csv", "depth_mm,force_n\n0,0\n20,1\n");
    write(d, "curves/v40_p.csv", "depth_mm,force_n\n0,0\n20,2\n");
    write(
        d,
        "curves/v40_p2.csv",
        "depth_mm,force_n\n0,0\n5,0.25\n20,1\n",
    );
    let curves = write(
        d,
        "curves/curves.csv",
        "velocity_mm_s,first,second\n4,v4_p.csv,v4_p2.csv\n40,v40_p.csv,v40_p2.csv\n",
    );
    let rows = vec![
        frame("v004/a.jpg", 4.0, &[100.0, 50.0]),
        frame("v004/b.jpg", 4.0, &[150.0]),
        frame("v004/c.jpg", 4.0, &[]),
        frame("v040/a.jpg", 40.0, &[50.0]),
        frame("v040/b.jpg", 40.0, &[50.0]),
    ];
    let measurements = d.join("run/measurements.csv");
    std::fs::create_dir(d.join("run")).unwrap();
    orifice::export::write_measurements(&measurements, &rows).unwrap();
    Case {
        dir,
        curves,
        measurements,
    }
}

impl Case {
    fn run(&self, extra: &[&str]) -> Out {
        let mut args = vec![s(&self.measurements), "--curves", s(&self.curves)];
        args.extend_from_slice(extra);
        toughness(&args)
    }

    fn rewrite_measurements(&self, rows: &[Measurement]) {
        orifice::export::write_measurements(&self.measurements, rows).unwrap();
    }
}

fn cells(line: &str) -> Vec<String> {
    line.split('|').map(|c| c.trim().to_string()).collect()
}

#[test]
fn markdown_gives_the_hand_computed_toughness() {
    let c = case();
    let o = c.run(&[]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(
        o.stdout,
        c.run(&["--format", "md"]).stdout,
        "md is markdown"
    );
    let header = cells(o.stdout.lines().next().unwrap());
    assert_eq!(header[1], "v (mm/s)");
    assert_eq!(header[9], "J_ic (J/m²)");
    let four = cells(o.stdout.lines().nth(2).unwrap());
    assert_eq!(
        &four[1..11],
        ["4", "3", "2", "1.000", "0.866", "0.500", "20.000", "20.000", "1000.000", "500.000"],
        "{}",
        o.stdout
    );
    let forty = cells(o.stdout.lines().nth(3).unwrap());
    assert_eq!(
        &forty[1..11],
        ["40", "2", "2", "0.500", "0.000", "0.000", "10.000", "20.000", "1000.000", "0.000"]
    );
    assert!(o.stdout.contains("J_ic = W / (a·l)"), "{}", o.stdout);
    assert!(o.stderr.is_empty(), "{}", o.stderr);
}

#[test]
fn csv_json_and_latex_carry_the_same_numbers() {
    let c = case();
    let o = c.run(&["--format", "csv"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let mut lines = o.stdout.lines();
    assert_eq!(
        lines.next().unwrap(),
        "velocity_mm_s,n,n_cracked,crack_length_mean_mm,crack_length_sd_mm,crack_length_se_mm,\
         fracture_work_j,depth_from_mm,depth_to_mm,depth_mm,toughness_j_m2,toughness_se_j_m2,\
         first,second"
    );
    let four: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(four[0], "4.0");
    let num = |s: &str| s.parse::<f64>().unwrap();
    assert!((num(four[6]) - 0.02).abs() < 1e-15, "{four:?}");
    assert!((num(four[10]) - 1000.0).abs() < 1e-9, "{four:?}");
    assert!((num(four[11]) - 500.0).abs() < 1e-9, "{four:?}");
    assert_eq!(&four[12..], ["v4_p.csv", "v4_p2.csv"]);

    let o = c.run(&["--format", "json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let v: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let g = &v["groups"][1];
    assert_eq!(g["velocity_mm_s"], 40.0);
    assert!((g["toughness_j_m2"].as_f64().unwrap() - 1000.0).abs() < 1e-9);
    assert!((g["fracture_work_j"].as_f64().unwrap() - 0.01).abs() < 1e-15);
    assert_eq!(v["notes"].as_array().unwrap().len(), 0);
    assert!(v["measurements"]
        .as_str()
        .unwrap()
        .ends_with("measurements.csv"));
    // Every input with its hash: the list, the two curves of each velocity, the measurements.
    let inputs = v["inputs"].as_array().unwrap();
    assert_eq!(inputs.len(), 6);
    assert!(inputs[5]["path"]
        .as_str()
        .unwrap()
        .ends_with("measurements.csv"));
    let bytes = std::fs::read(&c.measurements).unwrap();
    assert_eq!(
        inputs[5]["sha256"].as_str().unwrap(),
        orifice::image_io::sha256_hex(&bytes)
    );
    assert!(v["depth_mm_override"].is_null());
    assert!(v["version"]
        .as_str()
        .unwrap()
        .starts_with(env!("CARGO_PKG_VERSION")));

    let o = c.run(&["--format", "latex", "--decimals", "1"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.starts_with("\\begin{tabular}"), "{}", o.stdout);
    assert!(
        o.stdout
            .contains("4 & 3 & 2 & 1.0 & 0.9 & 0.5 & 20.0 & 20.0 & 1000.0 & 500.0 \\\\"),
        "{}",
        o.stdout
    );
}

#[test]
fn depth_mm_sets_l_and_the_toughness_follows() {
    let c = case();
    let o = c.run(&["--depth-mm", "10", "--format", "json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let v: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let g = &v["groups"][0];
    assert_eq!(g["depth_mm"], 10.0);
    // W is the same 0.02 J, over l = 10 mm: J = 0.02/(1e-3·0.01) = 2000 J/m².
    assert!(
        (g["toughness_j_m2"].as_f64().unwrap() - 2000.0).abs() < 1e-9,
        "{g}"
    );
    assert_eq!(g["depth_to_mm"], 20.0);
    for bad in ["--depth-mm=0", "--depth-mm=-3", "--depth-mm=nan"] {
        let o = c.run(&[bad]);
        assert_eq!(o.code, 2, "{bad}: {}", o.stderr);
        assert!(o.stderr.contains("--depth-mm"), "{}", o.stderr);
    }
}

#[test]
fn out_is_written_atomically_and_only_after_every_input_is_read() {
    let c = case();
    let out = c.dir.path().join("results/toughness.md");
    let o = c.run(&["--out", s(&out)]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.is_empty(), "{}", o.stdout);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("1000.000"), "{text}");
    // Nothing but the result in its folder: no temporary file left behind.
    let names: Vec<String> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["toughness.md"]);
    // A failing run leaves the previous result as it was.
    std::fs::write(&out, "previous result\n").unwrap();
    write(c.dir.path(), "curves/v40_p.csv", "depth_mm,force_n\n0,0\n");
    let o = c.run(&["--out", s(&out)]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "previous result\n");
    // An output that cannot be written is a failure (1), not an input error.
    let c = case();
    let blocker = write(c.dir.path(), "file", "");
    let o = c.run(&["--out", s(&blocker.join("toughness.md"))]);
    assert_fails(&o, 1, &["cannot write"]);
}

#[test]
fn a_listed_velocity_without_frames_is_an_error_naming_both_files() {
    let c = case();
    let rows = vec![frame("v004/a.jpg", 4.0, &[100.0]), {
        let mut m = Measurement::empty("v040/a.jpg", Some(40.0), Status::NoHole);
        m.message = "no hole".into();
        m
    }];
    c.rewrite_measurements(&rows);
    let o = c.run(&[]);
    assert_fails(
        &o,
        2,
        &[
            "curves.csv: line 3: no frame with status ok at 40 mm/s in",
            "measurements.csv (1 row(s) at that velocity)",
        ],
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn a_measured_velocity_not_in_the_list_is_a_note() {
    let c = case();
    let mut rows: Vec<Measurement> = vec![
        frame("v004/a.jpg", 4.0, &[100.0]),
        frame("v040/a.jpg", 40.0, &[100.0]),
    ];
    rows.push(frame("v080/a.jpg", 80.0, &[30.0]));
    rows.push(frame("v080/b.jpg", 80.0, &[30.0]));
    c.rewrite_measurements(&rows);
    let o = c.run(&[]);
    assert_fails(
        &o,
        0,
        &[
            "measurements.csv: 80 mm/s is measured (2 ok frame(s)) but not in",
            "curves.csv: no J_ic for it",
        ],
    );
    let velocities: Vec<String> = o
        .stdout
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| cells(l)[1].clone())
        .collect();
    assert_eq!(velocities, ["4", "40"], "{}", o.stdout);
    assert!(o.stdout.contains("Note: "), "{}", o.stdout);
}

#[test]
fn swapped_curves_are_an_error_with_fracture_works_message() {
    let c = case();
    write(
        c.dir.path(),
        "curves/curves.csv",
        "velocity_mm_s,first,second\n4,v4_p.csv,v4_p2.csv\n40,v40_p2.csv,v40_p.csv\n",
    );
    let o = c.run(&[]);
    assert_fails(&o, 2, &["curves.csv: line 3 (v40_p2.csv, v40_p.csv): the fracture work is negative (-10.000 mJ)", "swapped"]);
}

#[test]
fn no_crack_in_any_frame_gives_a_note_and_no_number() {
    let c = case();
    let rows = vec![
        frame("v004/a.jpg", 4.0, &[100.0]),
        frame("v040/a.jpg", 40.0, &[]),
        frame("v040/b.jpg", 40.0, &[]),
    ];
    c.rewrite_measurements(&rows);
    let o = c.run(&["--format", "csv"]);
    assert_fails(
        &o,
        0,
        &[
            "40 mm/s: no crack in any of its 2 frame(s) in",
            "(a = 0): J_ic is undefined",
        ],
    );
    let forty = o.stdout.lines().nth(2).unwrap();
    assert!(forty.starts_with("40.0,2,0,0.0,0.0,0.0,0.01,"), "{forty}");
    assert!(forty.ends_with(",,,v40_p.csv,v40_p2.csv"), "{forty}");
}

#[test]
fn crack_lengths_missing_from_the_file_are_errors_that_say_why() {
    // An older measurements.csv: the columns before the crack columns only.
    let c = case();
    let text = std::fs::read_to_string(&c.measurements).unwrap();
    let n = orifice::measurement::COLUMNS
        .iter()
        .position(|&c| c == "crack_count")
        .unwrap();
    let old: String = text
        .lines()
        .map(|l| l.split(',').take(n).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(&c.measurements, old).unwrap();
    let o = c.run(&[]);
    assert_fails(&o, 2, &["measurements.csv: no column crack_length_mm"]);

    // No scale: the cracks were counted, their lengths in mm are empty.
    let c = case();
    let hole = Ellipse::new(500.0, 500.0, 100.0, 80.0, 0.0);
    let rows: Vec<Measurement> = [4.0, 40.0]
        .iter()
        .map(|&v| {
            let mut m = Measurement::empty(format!("v{v}/a.jpg"), Some(v), Status::Ok);
            m.set_ellipse(&hole, None);
            m.set_cracks(&hole, &[], None);
            m
        })
        .collect();
    c.rewrite_measurements(&rows);
    let o = c.run(&[]);
    assert_fails(
        &o,
        2,
        &["measurements.csv: no scale: crack lengths in mm are empty"],
    );

    // The crack search off (`--no-cracks`): every crack column empty.
    let rows: Vec<Measurement> = [4.0, 40.0]
        .iter()
        .map(|&v| {
            let mut m = frame(&format!("v{v}/a.jpg"), v, &[]);
            m.crack_count = None;
            m.crack_length_px = None;
            m.crack_length_mm = None;
            m.crack_span_px = None;
            m.crack_span_mm = None;
            m
        })
        .collect();
    c.rewrite_measurements(&rows);
    let o = c.run(&[]);
    assert_fails(&o, 2, &["measurements.csv: no ok frame has crack columns"]);
}

#[test]
fn unreadable_files_are_named() {
    let c = case();
    let missing = c.dir.path().join("nothing.csv");
    let o = toughness(&[s(&missing), "--curves", s(&c.curves)]);
    assert_fails(&o, 2, &["nothing.csv"]);

    let o = toughness(&[s(&c.measurements), "--curves", s(&missing)]);
    assert_fails(&o, 2, &["nothing.csv"]);

    std::fs::remove_file(c.dir.path().join("curves/v40_p2.csv")).unwrap();
    let o = c.run(&[]);
    assert_fails(&o, 2, &["curves.csv: line 3:", "v40_p2.csv"]);

    write(c.dir.path(), "curves/v40_p2.csv", "depth,force\n0,0\n1,1\n");
    let o = c.run(&[]);
    assert_fails(
        &o,
        2,
        &["v40_p2.csv: needs columns `depth_mm` and `force_n`"],
    );

    let bad = write(
        c.dir.path(),
        "curves/bad.csv",
        "velocity,first,second\n4,a,b\n",
    );
    let o = toughness(&[s(&c.measurements), "--curves", s(&bad)]);
    assert_fails(
        &o,
        2,
        &["bad.csv: needs the columns velocity_mm_s, first and second"],
    );
    let twice = write(
        c.dir.path(),
        "curves/twice.csv",
        "velocity_mm_s,first,second\n4,a,b\n4.0,c,d\n",
    );
    let o = toughness(&[s(&c.measurements), "--curves", s(&twice)]);
    assert_fails(
        &o,
        2,
        &["twice.csv: line 3: 4 mm/s is listed twice (first on line 2)"],
    );
}

/// The committed example (samples/toughness: model force curves, a measured synth batch with
/// cracks) gives a toughness at every velocity with cracks, and a note, not a number, where no
/// frame has one.
#[test]
fn the_committed_example_runs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/toughness");
    let o = toughness(&[
        s(&dir.join("measurements.csv")),
        "--curves",
        s(&dir.join("curves.csv")),
        "--format",
        "csv",
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let rows: Vec<Vec<&str>> = o.stdout.lines().map(|l| l.split(',').collect()).collect();
    let col = |name: &str| rows[0].iter().position(|c| *c == name).unwrap();
    let (v, j, a) = (
        col("velocity_mm_s"),
        col("toughness_j_m2"),
        col("crack_length_mean_mm"),
    );
    assert_eq!(rows.len(), 5, "{}", o.stdout);
    for r in &rows[1..] {
        let mean_a: f64 = r[a].parse().unwrap();
        if mean_a > 0.0 {
            let toughness: f64 = r[j].parse().unwrap();
            assert!(toughness.is_finite() && toughness > 0.0, "{r:?}");
        } else {
            assert_eq!(r[j], "", "no crack, no number: {r:?}");
            let velocity: f64 = r[v].parse().unwrap();
            let note = format!("{velocity} mm/s: no crack");
            assert!(o.stderr.contains(&note), "{}", o.stderr);
        }
    }
}
