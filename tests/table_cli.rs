//! CLI tests of `orifice table`: the paper's Table 3 reproduced, every format, the plot, and
//! bad input.

use crate::common;

use common::{orifice, run, s, Out};
use std::path::Path;

fn table(args: &[&str]) -> Out {
    run(orifice().arg("table").args(args))
}

/// The paper's Table 3 (4, 40, 80, 100 mm/s: A_M, A_m, A_a), ten holes per velocity: the two
/// extremes and eight equal areas that make the mean come out exactly.
const PAPER: [(f64, f64, f64, f64); 4] = [
    (4.0, 3.33, 2.45, 2.834),
    (40.0, 3.19, 2.24, 2.78),
    (80.0, 2.40, 2.15, 2.30),
    (100.0, 1.95, 1.22, 1.718),
];

fn write_paper_measurements(path: &Path) {
    let mut w = String::from(
        "file,velocity_mm_s,status,center_x_px,center_y_px,r1_px,r2_px,angle_deg,px_per_mm,r1_mm,r2_mm,area_mm2,fit_rms_px,rim_coverage,flags,message\n",
    );
    for (v, max, min, mean) in PAPER {
        let rest = (10.0 * mean - max - min) / 8.0;
        let areas = [max, min, rest, rest, rest, rest, rest, rest, rest, rest];
        for (i, a) in areas.iter().enumerate() {
            // r2 = 0.8 r1 and π r1 r2 = a.
            let r1 = (a / (std::f64::consts::PI * 0.8)).sqrt();
            w.push_str(&format!(
                "v{v}/hole{i}.jpg,{v},ok,,,,,,,{r1},{},{a},,,,\n",
                0.8 * r1
            ));
        }
    }
    std::fs::write(path, w).unwrap();
}

#[test]
fn the_paper_table_is_reproduced_and_the_decrease_is_significant() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("measurements.csv");
    write_paper_measurements(&m);
    let o = table(&[m.to_str().unwrap()]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    for (v, max, min, mean) in PAPER {
        let row = o
            .stdout
            .lines()
            .find(|l| l.split('|').nth(1).map(str::trim) == Some(&format!("{v}")))
            .unwrap_or_else(|| panic!("no row for {v} in\n{}", o.stdout));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(cells[2], format!("{max:.3}"), "A_M at {v}: {row}");
        assert_eq!(cells[3], format!("{min:.3}"), "A_m at {v}: {row}");
        assert_eq!(cells[4], format!("{mean:.3}"), "A_a at {v}: {row}");
    }
    let verdict = o.stdout.trim_end().lines().last().unwrap();
    assert!(
        verdict.starts_with("Area decreases with velocity"),
        "{verdict}"
    );

    let j = table(&[m.to_str().unwrap(), "--format", "json"]);
    let json: serde_json::Value = serde_json::from_str(&j.stdout).unwrap();
    assert_eq!(json["trend"]["decreasing"], true);
    assert!(json["trend"]["jonckheere_p"].as_f64().unwrap() < 0.001);
    assert!(json["trend"]["spearman_rho"].as_f64().unwrap() < -0.8);
    assert_eq!(json["groups"].as_array().unwrap().len(), 4);
    assert_eq!(json["groups"][3]["area_min_mm2"], 1.22);
}

#[test]
fn every_format_and_both_plots_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.csv");
    write_paper_measurements(&m);
    let m = m.to_str().unwrap();
    let csv = table(&[m, "--format", "csv"]).stdout;
    assert!(csv.starts_with(
        "velocity_mm_s,n,area_max_mm2,area_min_mm2,area_mean_mm2,area_median_mm2,area_sd_mm2,area_se_mm2,ci95_low_mm2,ci95_high_mm2,r1_mean_mm,r2_mean_mm"
    ), "{csv}");
    assert_eq!(csv.lines().count(), 5);
    let latex = table(&[m, "--format", "latex", "--decimals", "2"]).stdout;
    assert!(
        latex.contains("\\toprule") && latex.contains("\\bottomrule"),
        "{latex}"
    );
    assert!(latex.contains("3.33"), "{latex}");
    let out = dir.path().join("t.md");
    let svg = dir.path().join("p.svg");
    let png = dir.path().join("p.png");
    let o = table(&[
        m,
        "--out",
        out.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.is_empty(), "with --out nothing goes to stdout");
    assert!(
        std::fs::read_to_string(&out).unwrap().contains("| 2.834 |")
            || std::fs::read_to_string(&out).unwrap().contains("2.834")
    );
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(
        svg_text.matches("<circle").count(),
        40,
        "one point per hole"
    );
    assert!(svg_text.contains("mm/s") && svg_text.contains("mm²"));
    let o = table(&[m, "--plot", png.to_str().unwrap()]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let img = image::open(&png).unwrap();
    assert!(img.width() >= 600 && img.height() >= 400);
    let bad = table(&[m, "--plot", dir.path().join("p.gif").to_str().unwrap()]);
    assert_ne!(bad.code, 0);
    assert!(bad.stderr.contains(".svg or .png"), "{}", bad.stderr);
}

#[test]
fn bad_input_gets_clear_messages() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let no_cols = p("nocols.csv", "name,size\na,1\n");
    let o = table(&[&no_cols]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("nocols.csv") && o.stderr.contains("status"),
        "{}",
        o.stderr
    );

    let bad_num = p(
        "badnum.csv",
        "file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\na,4,ok,1,1,lots\n",
    );
    let o = table(&[&bad_num]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("badnum.csv")
            && o.stderr.contains("line 2")
            && o.stderr.contains("`lots`"),
        "{}",
        o.stderr
    );

    // A group of one has no SD, SE or CI: empty cells, never 0 or NaN.
    let one = p(
        "one.csv",
        "file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\na,4,ok,1,0.8,2.5\nb,40,ok,1,0.7,2.2\nc,40,ok,1,0.6,1.9\n",
    );
    let o = table(&[&one, "--format", "json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert!(json["groups"][0]["area_sd_mm2"].is_null());
    assert!(json["groups"][1]["area_sd_mm2"].as_f64().unwrap() > 0.0);
    let md = table(&[&one]).stdout;
    assert!(!md.contains("NaN"), "{md}");

    // No velocities at all: one unnamed group and a note that no trend can be tested.
    let novel = p(
        "novel.csv",
        "file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\na,,ok,1,0.8,2.5\nb,,ok,1,0.7,2.2\n",
    );
    let o = table(&[&novel]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.contains("No trend can be tested"), "{}", o.stdout);

    // The same image in two files counts once, with a warning.
    let o = table(&[&one, &one, "--format", "json"]);
    assert_eq!(o.code, 0);
    assert!(o.stderr.contains("duplicate"), "{}", o.stderr);
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(json["groups"][1]["n"], 2);

    let o = table(&[&one, "--alpha", "1.5"]);
    assert_eq!(o.code, 2);
    let o = table(&[dir.path().join("missing.csv").to_str().unwrap()]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("missing.csv"), "{}", o.stderr);
}

#[test]
fn the_plot_svg_is_pinned_by_a_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.csv");
    write_paper_measurements(&m);
    let svg = dir.path().join("p.svg");
    let o = table(&[m.to_str().unwrap(), "--plot", svg.to_str().unwrap()]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    insta::assert_snapshot!("paper_plot_svg", std::fs::read_to_string(&svg).unwrap());
}

/// A measurements file with every status and the per-frame SE: at 4 mm/s two `ok` holes (SE
/// 0.01 and 0.03 mm²) and a small `review` hole (SE 0.5); at 40 mm/s one `ok` hole, a `no_hole`
/// row and a large `rejected` hole.
const STATUSES_CSV: &str = "\
file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2,message,area_se_mm2
v4/a.jpg,4,ok,0.9,0.7,2.0,,0.01
v4/b.jpg,4,ok,1.1,0.9,3.0,,0.03
v4/c.jpg,4,review,0.6,0.5,1.0,low rim coverage,0.5
v40/d.jpg,40,ok,0.8,0.6,1.5,,
v40/e.jpg,40,no_hole,,,,no hole found,
v40/f.jpg,40,rejected,1.9,1.6,9.9,rejected by decision,
";

/// Write `dir/name` and return its path as an argument.
fn write(dir: &Path, name: &str, text: &str) -> String {
    s(&common::write(dir, name, text)).to_string()
}

fn json_of(o: &Out) -> serde_json::Value {
    assert_eq!(o.code, 0, "{}", o.stderr);
    serde_json::from_str(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", o.stdout))
}

fn excluded(json: &serde_json::Value) -> Vec<(String, String)> {
    json["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["file"].as_str().unwrap().into(),
                e["reason"].as_str().unwrap().into(),
            )
        })
        .collect()
}

#[test]
fn review_rows_are_left_out_and_listed_unless_included() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(dir.path(), "m.csv", STATUSES_CSV);
    let md = table(&[&m]);
    assert_eq!(md.code, 0, "{}", md.stderr);
    let row4 = md.stdout.lines().nth(2).unwrap();
    let cells: Vec<&str> = row4.split('|').map(str::trim).collect();
    assert_eq!(
        (cells[1], cells[3], cells[9], cells[12]),
        ("4", "2.000", "0.020", "2"),
        "A_m without the review hole, the mean frame SE, n: {row4}"
    );
    assert!(
        md.stdout.contains("v4/c.jpg: status review")
            && md.stdout.contains("v40/e.jpg: status no_hole")
            && md.stdout.contains("v40/f.jpg: status rejected"),
        "{}",
        md.stdout
    );

    let json = json_of(&table(&[&m, "--format", "json"]));
    let g = &json["groups"];
    assert_eq!(
        (g[0]["n"].as_u64(), g[0]["n_review"].as_u64()),
        (Some(2), Some(1))
    );
    assert!((g[0]["frame_area_se_mm2"].as_f64().unwrap() - 0.02).abs() < 1e-12);
    assert!(g[1]["frame_area_se_mm2"].is_null(), "no row has one");
    assert_eq!(
        (g[1]["n"].as_u64(), g[1]["n_review"].as_u64()),
        (Some(1), Some(0))
    );
    assert_eq!(
        excluded(&json),
        [
            ("v4/c.jpg".into(), "status review".into()),
            ("v40/e.jpg".into(), "status no_hole".into()),
            ("v40/f.jpg".into(), "status rejected".into()),
        ]
    );

    let o = table(&[&m, "--format", "json", "--include-review"]);
    assert!(
        o.stderr
            .contains("1 hole(s) with status review are counted"),
        "{}",
        o.stderr
    );
    let json = json_of(&o);
    let g = &json["groups"][0];
    assert_eq!(
        (g["n"].as_u64(), g["n_review"].as_u64()),
        (Some(3), Some(1))
    );
    assert_eq!(g["area_min_mm2"], 1.0);
    assert!((g["frame_area_se_mm2"].as_f64().unwrap() - 0.54 / 3.0).abs() < 1e-12);
    assert_eq!(excluded(&json).len(), 2, "rejected stays out");

    let csv = table(&[&m, "--format", "csv"]).stdout;
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header[12..14], ["frame_area_se_mm2", "n_review"]);
    // The crack columns follow, empty for a file without them (and 0 frames searched).
    assert_eq!(header[14], "crack_length_mean_mm");
    assert!(
        csv.lines().nth(1).unwrap().ends_with(",0.02,1,,,,,,0"),
        "{csv}"
    );
    let latex = table(&[&m, "--format", "latex"]).stdout;
    assert!(
        latex.contains("frame SE (mm$^2$)") && latex.contains(" & 0.020 & "),
        "{latex}"
    );
}

#[test]
fn decisions_accept_and_reject_rows_before_the_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(dir.path(), "m.csv", STATUSES_CSV);
    let other = write(
        dir.path(),
        "other.csv",
        "file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\nv40/g.jpg,40,ok,0.7,0.6,1.3\n",
    );
    let d = write(
        dir.path(),
        "d.csv",
        "file,decision,note\nv4/c.jpg,ACCEPT,checked on the overlay\nv4/b.jpg,reject,debris\n\
         v40/g.jpg,reject,\nv40/f.jpg,reject,\nv4/a.jpg,accept,\n",
    );
    let json = json_of(&table(&[&m, &other, "--format", "json", "--decisions", &d]));
    let g = &json["groups"];
    // 4 mm/s: a (ok, accepted: no change) and c (review, accepted); b rejected.
    assert_eq!(
        (g[0]["n"].as_u64(), g[0]["n_review"].as_u64()),
        (Some(2), Some(0))
    );
    assert_eq!(
        (g[0]["area_min_mm2"].as_f64(), g[0]["area_max_mm2"].as_f64()),
        (Some(1.0), Some(2.0))
    );
    // 40 mm/s: g, from the second file, rejected; f was rejected already.
    assert_eq!(g[1]["n"], 1);
    assert_eq!(
        excluded(&json),
        [
            ("v4/b.jpg".into(), "status rejected".into()),
            ("v40/e.jpg".into(), "status no_hole".into()),
            ("v40/f.jpg".into(), "status rejected".into()),
            ("v40/g.jpg".into(), "status rejected".into()),
        ]
    );
    // Without the decisions the same files give the default table.
    let json = json_of(&table(&[&m, &other, "--format", "json"]));
    assert_eq!(json["groups"][0]["n"], 2);
    assert_eq!(json["groups"][0]["area_min_mm2"], 2.0);
}

#[test]
fn bad_decisions_files_give_clear_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(dir.path(), "m.csv", STATUSES_CSV);
    let out = dir.path().join("t.md");
    let cases: [(&str, &str); 7] = [
        (
            "file,note\nv4/c.jpg,x\n",
            "not a decisions file: no column `decision`",
        ),
        ("v4/c.jpg,accept\n", "no column `file`"),
        (
            "file,decision,comment\nv4/c.jpg,accept,x\n",
            "unexpected column `comment`",
        ),
        (
            "file,decision\nv4/a.jpg,reject\nv4/c.jpg,keep\n",
            "line 3: decision must be accept or reject, got `keep`",
        ),
        (
            "file,decision\nv4/c.jpg,accept\nv4/c.jpg,reject\n",
            "line 3: `v4/c.jpg` is decided twice (first on line 2)",
        ),
        (
            "file,decision\nv4/zzz.jpg,reject\n",
            "line 2: `v4/zzz.jpg` is not in the batch",
        ),
        (
            "file,decision\nv40/e.jpg,accept\n",
            "line 2: cannot accept `v40/e.jpg`: its status is no_hole",
        ),
    ];
    for (i, (text, says)) in cases.into_iter().enumerate() {
        let d = write(dir.path(), &format!("decisions{i}.csv"), text);
        let o = table(&[&m, "--decisions", &d, "--out", out.to_str().unwrap()]);
        assert_eq!(o.code, 2, "{text:?}: {}", o.stderr);
        assert!(
            o.stderr.contains(&format!("decisions{i}.csv")) && o.stderr.contains(says),
            "{text:?}: `{says}` missing from {}",
            o.stderr
        );
        assert!(
            o.stdout.is_empty() && !out.exists(),
            "{text:?}: nothing is written"
        );
    }
    let o = table(&[
        &m,
        "--decisions",
        dir.path().join("none.csv").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("none.csv"), "{}", o.stderr);
}

#[test]
fn negative_or_non_finite_areas_and_velocities_are_errors_naming_file_line_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let head = "file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\nv4/a.jpg,4,ok,1,0.8,2.5\n";
    let cases = [
        ("v4/b.jpg,4,ok,1,0.8,-2\n", "area_mm2", "`-2`"),
        ("v4/b.jpg,4,ok,1,0.8,inf\n", "area_mm2", "`inf`"),
        ("v4/b.jpg,4,ok,1,0.8,NaN\n", "area_mm2", "`NaN`"),
        ("v4/b.jpg,-40,ok,1,0.8,2.0\n", "velocity_mm_s", "`-40`"),
        ("v4/b.jpg,NaN,ok,1,0.8,2.0\n", "velocity_mm_s", "`NaN`"),
    ];
    for (i, (row, column, value)) in cases.into_iter().enumerate() {
        let name = format!("bad{i}.csv");
        let m = write(dir.path(), &name, &format!("{head}{row}"));
        let o = table(&[&m]);
        assert_eq!(o.code, 2, "{row:?}: {}", o.stderr);
        for says in [name.as_str(), "line 3", "v4/b.jpg", column, value] {
            assert!(
                o.stderr.contains(says),
                "{row:?}: `{says}` missing from {}",
                o.stderr
            );
        }
        assert!(o.stdout.is_empty(), "{row:?}: no table");
    }
}

#[test]
fn a_file_without_r1_and_r2_names_the_missing_columns() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(
        dir.path(),
        "four.csv",
        "file,status,area_mm2,velocity_mm_s\na,ok,2.5,4\nb,ok,2.0,40\n",
    );
    let o = table(&[&m]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("four.csv") && o.stderr.contains("no column r1_mm, r2_mm"),
        "{}",
        o.stderr
    );
    assert!(!o.stderr.contains("no row has an area"), "{}", o.stderr);
}

/// A session folder as `measure` leaves it: `measurements.csv` and a `run.json` giving each
/// photo's SHA-256.
fn session(dir: &Path, name: &str, rows: &[(&str, f64, &str)]) -> String {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder).unwrap();
    let mut csv = String::from("file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\n");
    let mut inputs = Vec::new();
    for (file, area, sha) in rows {
        let r1 = (area / (std::f64::consts::PI * 0.8)).sqrt();
        csv.push_str(&format!("{file},4,ok,{r1},{},{area}\n", 0.8 * r1));
        inputs.push(serde_json::json!({"file": file, "sha256": sha}));
    }
    let record = serde_json::json!({"tool": "orifice", "inputs": inputs});
    std::fs::write(folder.join("run.json"), record.to_string()).unwrap();
    write(&folder, "measurements.csv", &csv)
}

/// Day 1's photos: two holes at 4 mm/s, with their hashes.
const DAY1: [(&str, f64, &str); 2] = [
    ("v004/hole_0000.jpg", 2.0, "aa"),
    ("v004/hole_0001.jpg", 2.2, "bb"),
];

/// Two sessions whose cameras both named a photo `v004/hole_0000.jpg`: day 1 with [`DAY1`],
/// day 2 with one other photo.
fn two_days(dir: &Path) -> (String, String) {
    (
        session(dir, "day1", &DAY1),
        session(dir, "day2", &[("v004/hole_0000.jpg", 3.0, "cc")]),
    )
}

#[test]
fn sessions_sharing_file_names_keep_every_photo_and_the_same_photo_counts_once() {
    let dir = tempfile::tempdir().unwrap();
    let (day1, day2) = two_days(dir.path());
    let json = json_of(&table(&[&day1, &day2, "--format", "json"]));
    assert_eq!(json["groups"][0]["n"], 3, "different photos of one name");
    assert_eq!(json["groups"][0]["area_max_mm2"], 3.0);
    assert!(excluded(&json).is_empty());

    // The same file twice, by another path: read once, with a warning.
    let again = dir.path().join("day1/../day1/measurements.csv");
    let o = table(&[&day1, again.to_str().unwrap(), "--format", "json"]);
    assert!(
        o.stderr.contains("duplicate") && o.stderr.contains("read once"),
        "{}",
        o.stderr
    );
    assert_eq!(json_of(&o)["groups"][0]["n"], 2);

    // A copy of day 1's run elsewhere: the same photos by their hashes, each counted once.
    let copy = session(dir.path(), "copy", &DAY1);
    let o = table(&[&day1, &copy, &day2, "--format", "json"]);
    assert!(o.stderr.contains("2 duplicate"), "{}", o.stderr);
    let json = json_of(&o);
    assert_eq!(json["groups"][0]["n"], 3);
    let ex = json["excluded"].as_array().unwrap();
    assert_eq!(ex.len(), 2);
    assert!(ex.iter().all(|e| e["source"] == copy.as_str()), "{ex:?}");
    assert!(
        ex[0]["reason"]
            .as_str()
            .unwrap()
            .starts_with("same photo (SHA-256) as v004/hole_0000.jpg in"),
        "{ex:?}"
    );

    // Markdown names the source of each listed row when there are several.
    let md = table(&[&day1, &copy]).stdout;
    assert!(
        md.contains(&format!("v004/hole_0000.jpg ({copy}): same photo")),
        "{md}"
    );
}

#[test]
fn a_decision_applies_to_the_rows_of_that_file_in_every_session() {
    let dir = tempfile::tempdir().unwrap();
    let (day1, day2) = two_days(dir.path());
    let d = write(
        dir.path(),
        "d.csv",
        "file,decision,note\nv004/hole_0000.jpg,reject,smeared\n",
    );
    let json = json_of(&table(&[
        &day1,
        &day2,
        "--format",
        "json",
        "--decisions",
        &d,
    ]));
    assert_eq!(json["groups"][0]["n"], 1);
    let sources: Vec<&str> = json["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["source"].as_str().unwrap())
        .collect();
    assert_eq!(sources, [day1.as_str(), day2.as_str()]);
    assert!(excluded(&json)
        .iter()
        .all(|(f, r)| f == "v004/hole_0000.jpg" && r == "status rejected"));
}

#[test]
fn crack_columns_and_the_crack_span_trend_come_from_measurements_csv() {
    use orifice::ellipse::Ellipse;
    use orifice::segment::cracks::Crack;
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("measurements.csv");
    // At 100 px/mm: one crack per frame at 4 mm/s (0.6 and 0.4 mm), none at 40 mm/s, and a
    // frame at 40 mm/s measured before crack detection (its crack columns empty).
    let hole = Ellipse::new(500.0, 500.0, 100.0, 80.0, 0.0);
    let frame = |file: &str, v: f64, crack_px: Option<f64>| {
        let mut r = orifice::Measurement::empty(file, Some(v), orifice::Status::Ok);
        r.set_ellipse(&hole, Some(100.0));
        let cracks: Vec<Crack> = crack_px
            .map(|l| Crack {
                start_px: (600.0, 500.0),
                tip_px: (600.0 + l, 500.0),
                length_px: l,
                width_px: 2.0,
            })
            .into_iter()
            .collect();
        r.set_cracks(&hole, &cracks, Some(100.0));
        r
    };
    let mut old = frame("v040/c.jpg", 40.0, None);
    old.crack_count = None;
    old.crack_length_mm = None;
    old.crack_span_mm = None;
    let rows = vec![
        frame("v004/a.jpg", 4.0, Some(60.0)),
        frame("v004/b.jpg", 4.0, Some(40.0)),
        frame("v040/a.jpg", 40.0, None),
        frame("v040/b.jpg", 40.0, None),
        old,
    ];
    orifice::export::write_measurements(&m, &rows).unwrap();
    let o = table(&[m.to_str().unwrap(), "--format", "json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let json: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let g = &json["groups"];
    assert!((g[0]["crack_length_mean_mm"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    // Spans: the crack's tip 1.6 mm or 1.4 mm out from the centre, so 2.6 and 2.4 mm across
    // the hole; 2·r1 = 2 mm without a crack.
    assert!(
        (g[0]["crack_span_mean_mm"].as_f64().unwrap() - 2.5).abs() < 1e-3,
        "{g}"
    );
    assert_eq!(g[0]["cracked_pct"], 100.0);
    assert_eq!(
        (g[1]["n"].as_u64(), g[1]["n_crack_frames"].as_u64()),
        (Some(3), Some(2))
    );
    assert_eq!(g[1]["crack_length_mean_mm"], 0.0);
    assert_eq!(g[1]["crack_span_mean_mm"], 2.0);
    assert_eq!(g[1]["cracked_pct"], 0.0);
    // The trend test on the spans [2.6, 2.4] and [2, 2], as the library computes it.
    let p = orifice::stats::jonckheere(&[&[2.6, 2.4], &[2.0, 2.0]]).p_decreasing;
    let got = json["crack_span_trend"]["jonckheere_p"].as_f64().unwrap();
    assert!((got - p).abs() < 1e-12, "{got} vs {p}");
    assert_eq!(json["crack_span_trend"]["decreasing"], p < 0.05);
    let md = table(&[m.to_str().unwrap()]).stdout;
    let sentence = if p < 0.05 {
        "Crack span decreases with velocity"
    } else {
        "No significant decrease of crack span with velocity at α = 0.05"
    };
    assert!(md.contains(sentence), "{md}");
}
