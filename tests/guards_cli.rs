//! CLI tests of the guards that keep a batch from losing, mixing or silently dropping results
//! (issue 12): one exit-status policy, `--jobs` capped, `calibrate --max-pixels`, model
//! sampling bounded, non-UTF-8 file names kept apart.

use crate::common;

use common::{model, orifice, repo, run, s, Out};
use std::path::{Path, PathBuf};

/// Run `orifice ARGS…` from `dir`.
fn run_in(dir: &Path, args: &[&str]) -> Out {
    run(orifice().current_dir(dir).args(args))
}

/// A measurements.csv with two velocities, enough for `crosscheck` to simulate.
fn two_velocities(dir: &Path) -> PathBuf {
    let p = dir.join("measurements.csv");
    let mut text = String::from("file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\n");
    for (v, a) in [(4.0, 2.8), (40.0, 2.4)] {
        for i in 0..3 {
            text.push_str(&format!("v{v}/{i}.jpg,{v},ok,1.0,0.8,{a}\n"));
        }
    }
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_missing_input_is_exit_2_naming_it_in_every_subcommand() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let measurements = two_velocities(dir);
    let m = model();
    let cases: [&[&str]; 9] = [
        &["measure", "missing.jpg", "--out", "out"],
        &["table", "missing.csv"],
        &["calibrate", "missing.png"],
        &["fit", "missing.csv"],
        &["simulate", "--model", "missing.toml", "--velocity", "10"],
        &["crosscheck", "missing.csv", "--model", s(&m)],
        &["crosscheck", s(&measurements), "--model", "missing.toml"],
        &[
            "fracture-work",
            "--first",
            "missing.csv",
            "--second",
            s(&measurements),
        ],
        &["evaluate", "missing.csv", s(&measurements)],
    ];
    for args in cases {
        let Out {
            code, stderr: err, ..
        } = run_in(dir, args);
        assert_eq!(code, 2, "{args:?}: a missing input is exit 2\n{err}");
        assert!(
            err.contains("missing."),
            "{args:?}: the message names the file\n{err}"
        );
    }
}

#[test]
fn an_output_that_cannot_be_written_is_exit_1_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // A folder cannot be made below a regular file.
    std::fs::write(dir.join("plain"), b"a file").unwrap();
    let frame = repo().join("samples/standard/v004/hole_0000.jpg");
    for args in [
        &["measure", s(&frame), "--out", "plain/out"][..],
        &["synth", "plain/frames", "--count", "1", "--size", "64x64"],
    ] {
        let Out {
            code, stderr: err, ..
        } = run_in(dir, args);
        assert_eq!(code, 1, "{args:?}\n{err}");
        assert!(err.contains("plain"), "{args:?}: names the output\n{err}");
    }
}

#[test]
fn jobs_far_above_the_cores_are_capped_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let frames = ["hole_0000.jpg", "hole_0004.jpg"].map(|f| {
        repo()
            .join("samples/standard/v004")
            .join(f)
            .display()
            .to_string()
    });
    let started = std::time::Instant::now();
    let Out {
        code, stderr: err, ..
    } = run_in(
        repo(),
        &[
            "measure",
            &frames[0],
            &frames[1],
            "--jobs",
            "10000",
            "--out",
            s(&out),
        ],
    );
    assert_eq!(code, 0, "{err}");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cap = orifice::batch::max_jobs(cores);
    assert!(
        err.contains("warning: --jobs 10000") && err.contains(&format!("using {cap}")),
        "{err}"
    );
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        record["parameters"]["jobs"], cap,
        "run.json records the threads used"
    );
    // 10000 threads took 184 s for these two frames; the capped run takes a few seconds.
    assert!(started.elapsed().as_secs() < 60, "{:?}", started.elapsed());
}

#[test]
fn calibrate_refuses_a_frame_above_max_pixels_naming_the_file_and_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let big = tmp.path().join("big.png");
    image::GrayImage::from_pixel(800, 600, image::Luma([128]))
        .save(&big)
        .unwrap();
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = run_in(
        tmp.path(),
        &["calibrate", s(&big), "--max-pixels", "400000"],
    );
    assert_eq!(code, 2, "an unusable input\n{err}");
    assert!(out.is_empty(), "{out}");
    assert!(
        err.contains("big.png") && err.contains("limit of 400000 px"),
        "{err}"
    );
    assert!(
        !err.contains('\r'),
        "no progress line when stderr is not a terminal"
    );
}

#[test]
fn a_too_fine_model_sampling_is_refused_naming_the_file_the_key_and_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(model()).unwrap();
    assert!(text.contains("sample_dx_mm = 0.1"));
    let fine = tmp.path().join("fine.toml");
    std::fs::write(
        &fine,
        text.replace("sample_dx_mm = 0.1", "sample_dx_mm = 1e-9"),
    )
    .unwrap();
    let measurements = two_velocities(tmp.path());
    for args in [
        &["simulate", "--model", s(&fine), "--velocity", "10"][..],
        &["crosscheck", s(&measurements), "--model", s(&fine)],
    ] {
        let started = std::time::Instant::now();
        let Out {
            code, stderr: err, ..
        } = run_in(tmp.path(), args);
        assert_eq!(code, 2, "{args:?}\n{err}");
        for word in ["fine.toml", "output.sample_dx_mm", "limit of 1000000"] {
            assert!(err.contains(word), "{args:?}: lacks `{word}`\n{err}");
        }
        assert!(
            started.elapsed().as_secs() < 30,
            "refused before integrating"
        );
    }
}

#[cfg(unix)]
#[test]
fn names_that_differ_only_in_invalid_bytes_keep_their_own_rows_and_overlays() {
    use std::ffi::OsStr;
    use std::os::unix::ffi::OsStrExt;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("in");
    std::fs::create_dir(&dir).unwrap();
    let frame = repo().join("samples/standard/v004/hole_0000.jpg");
    for raw in [&b"a\xFF.jpg"[..], b"a\xFE.jpg"] {
        std::fs::copy(&frame, dir.join(OsStr::from_bytes(raw))).unwrap();
    }
    let out = tmp.path().join("out");
    let Out {
        code, stderr: err, ..
    } = run_in(tmp.path(), &["measure", "in", "--overlays", "--out", "out"]);
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    let files: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(files, ["a%FE.jpg", "a%FF.jpg"]);
    let mut overlays: Vec<String> = std::fs::read_dir(out.join("overlays"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    overlays.sort();
    assert_eq!(overlays, ["a%FE.jpg.png", "a%FF.jpg.png"]);
}
