//! A batch cut short at any point (Ctrl-C, SIGTERM, or SIGKILL) and then resumed ends with the
//! files a clean run writes: the same measurements.csv byte for byte, the same tables and
//! overlays, a complete run.json, and no temporary files.
//!
//! The frames are small `orifice synth` frames, made once per test in a temporary folder; the
//! kill points are spread over the clean run's own duration, so the test holds on a slow
//! machine as on a fast one.
#![cfg(unix)]

use crate::common;

use common::{files_under, orifice_process, s, synth_set};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const FRAMES: usize = 12;

/// A folder of synthetic frames with a manifest (velocities and scale, so tables are written).
fn frames(dir: &Path) -> PathBuf {
    synth_set(&dir.join("frames"), FRAMES, 11, "640x480")
}

fn measure_cmd(set: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = orifice_process();
    c.arg("measure")
        .arg(set)
        .args(["--manifest", s(&set.join("manifest.csv"))])
        .args(["--overlays", "--jobs", "1", "--checkpoint-interval-s", "0"])
        // The ROIs too are the run's own files: a resumed run ends with the same ones.
        .args(["--imagej-rois", "rim"])
        .args(["--out", s(out)])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

struct Finished {
    code: Option<i32>,
    stderr: String,
}

fn finish(child: Child) -> Finished {
    let o = child.wait_with_output().unwrap();
    Finished {
        code: o.status.code(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

/// Every file under `dir` by its path relative to `dir`, with its bytes, except run.json
/// (which records times) and the lock; report.html without the run block that shows them.
fn outputs(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut found = BTreeMap::new();
    for (path, bytes) in files_under(dir) {
        let rel = path.to_string_lossy().into_owned();
        if rel == "report.html" {
            found.insert(rel, without_run_block(bytes));
        } else if rel != "run.json" {
            found.insert(rel, bytes);
        }
    }
    found
}

/// report.html without its `<!--run-->` block, which shows run.json's times, command line and
/// output folder (a resumed run has its own); everything else on the page must be the clean
/// run's.
fn without_run_block(page: Vec<u8>) -> Vec<u8> {
    let text = String::from_utf8(page).unwrap();
    let (start, end) = (
        text.find("<!--run-->").unwrap(),
        text.find("<!--/run-->").unwrap(),
    );
    format!("{}{}", &text[..start], &text[end..]).into_bytes()
}

fn record(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap()
}

/// A clean run, and how long it took.
fn clean_run(set: &Path, out: &Path) -> (BTreeMap<String, Vec<u8>>, Duration) {
    let t = Instant::now();
    let f = finish(measure_cmd(set, out, &[]).spawn().unwrap());
    assert_eq!(f.code, Some(0), "{}", f.stderr);
    let files = outputs(out);
    assert!(
        files.contains_key("measurements.csv")
            && files.contains_key("table.csv")
            && files.contains_key("report.html")
    );
    let overlays = files.keys().filter(|k| k.starts_with("overlays/")).count();
    assert_eq!(overlays, FRAMES, "{:?}", files.keys());
    (files, t.elapsed())
}

/// Resume until the run completes (an interrupted resume is resumed again), then compare.
fn resume_and_compare(set: &Path, out: &Path, clean: &BTreeMap<String, Vec<u8>>, what: &str) {
    let f = finish(measure_cmd(set, out, &["--resume"]).spawn().unwrap());
    assert_eq!(f.code, Some(0), "{what}: {}", f.stderr);
    assert!(f.stderr.contains("resumed"), "{what}: {}", f.stderr);
    let got = outputs(out);
    assert_eq!(
        String::from_utf8_lossy(&got["measurements.csv"]),
        String::from_utf8_lossy(&clean["measurements.csv"]),
        "{what}: the resumed CSV differs from the clean run's"
    );
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        clean.keys().collect::<Vec<_>>(),
        "{what}: other files than a clean run's"
    );
    for (name, bytes) in clean {
        assert!(
            got[name] == *bytes,
            "{what}: {name} differs from the clean run's"
        );
    }
    let rec = record(out);
    assert_eq!(rec["complete"], true, "{what}");
    assert_eq!(rec["inputs"].as_array().unwrap().len(), FRAMES, "{what}");
    assert_eq!(rec["planned"].as_array().unwrap().len(), FRAMES, "{what}");
}

/// Kill points spread over the clean run's duration, in a fixed pseudo-random order.
fn kill_points(clean: Duration, n: usize) -> Vec<Duration> {
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let fraction = 0.05 + 0.9 * (x % 1000) as f64 / 1000.0;
            clean.mul_f64(fraction)
        })
        .collect()
}

#[test]
fn a_run_killed_at_any_point_resumes_to_the_clean_runs_files() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let (clean, took) = clean_run(&set, &tmp.path().join("clean"));
    for (k, at) in kill_points(took, 6).into_iter().enumerate() {
        let out = tmp.path().join(format!("killed{k}"));
        let mut child = measure_cmd(&set, &out, &[]).spawn().unwrap();
        std::thread::sleep(at);
        child.kill().unwrap(); // SIGKILL: nothing of the run's own gets to run.
        finish(child);
        // A run that had finished (or was killed after its last write) resumes to itself.
        resume_and_compare(
            &set,
            &out,
            &clean,
            &format!("SIGKILL after {at:?} of {took:?}"),
        );
    }
}

/// The window the random kill points hit only now and then, made on purpose: run.json says
/// complete, but the run died while writing its tables and review page.
#[test]
fn a_complete_run_killed_while_writing_its_tables_and_page_resumes_to_the_clean_runs_files() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let (clean, _) = clean_run(&set, &tmp.path().join("clean"));
    let out = tmp.path().join("cut");
    clean_run(&set, &out);
    for name in ["report.html", "table.md", "table.json"] {
        std::fs::remove_file(out.join(name)).unwrap();
    }
    std::fs::write(out.join(".orifice-cut.tmp"), b"<!DOCTYPE html><html><he").unwrap();
    assert_eq!(record(&out)["complete"], true);
    resume_and_compare(&set, &out, &clean, "killed while writing the page");
    // And a complete folder resumes to itself without writing anything.
    let before = std::fs::metadata(out.join("report.html"))
        .unwrap()
        .modified()
        .unwrap();
    let f = finish(measure_cmd(&set, &out, &["--resume"]).spawn().unwrap());
    assert_eq!(f.code, Some(0), "{}", f.stderr);
    assert!(f.stderr.contains("nothing was measured"), "{}", f.stderr);
    let after = std::fs::metadata(out.join("report.html"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after, "an unchanged complete run was written again");
}

#[test]
fn sigint_and_sigterm_save_the_finished_frames_and_exit_130() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let clean_dir = tmp.path().join("clean");
    let (clean, _) = clean_run(&set, &clean_dir);
    let mut mid_batch = 0;
    for signal in ["INT", "TERM"] {
        let out = tmp.path().join(format!("sig{signal}"));
        let child = measure_cmd(&set, &out, &[]).spawn().unwrap();
        // Wait until the first row is saved, so the signal lands mid-batch.
        let csv = out.join("measurements.csv");
        let deadline = Instant::now() + Duration::from_secs(120);
        while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 2 {
            assert!(Instant::now() < deadline, "no rows saved within 120 s");
            std::thread::sleep(Duration::from_millis(5));
        }
        let sent = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let f = finish(child);
        if f.code == Some(0) {
            continue; // the batch was over before the signal landed
        }
        // No signal handler would leave the process killed by the signal, without a code.
        assert_eq!(f.code, Some(130), "SIG{signal}: {}", f.stderr);
        mid_batch += 1;
        assert!(
            f.stderr.contains("interrupted") && f.stderr.contains("--resume"),
            "{}",
            f.stderr
        );
        let rec = record(&out);
        assert_eq!(rec["complete"], false);
        assert_eq!(rec["planned"].as_array().unwrap().len(), FRAMES);
        let files = outputs(&out);
        assert!(
            !files
                .keys()
                .any(|k| k.contains(".orifice-") && k.ends_with(".tmp")),
            "temporary files left: {:?}",
            files.keys()
        );
        assert!(
            !files.contains_key("table.csv") && !files.contains_key("report.html"),
            "no table and no report from an unfinished run"
        );
        // Every saved row has its overlay, and no overlay is without its row.
        let saved = rec["inputs"].as_array().unwrap().len();
        let overlays = files.keys().filter(|k| k.starts_with("overlays/")).count();
        let rows = String::from_utf8_lossy(&files["measurements.csv"])
            .lines()
            .count()
            - 1;
        assert_eq!((rows, overlays), (saved, saved), "SIG{signal}");
        resume_and_compare(&set, &out, &clean, &format!("SIG{signal}"));
    }
    assert!(
        mid_batch > 0,
        "both signals landed after the batch was over"
    );
}

#[test]
fn resume_refuses_other_settings_and_remeasures_a_changed_photo() {
    let tmp = tempfile::tempdir().unwrap();
    let set = frames(tmp.path());
    let out = tmp.path().join("out");
    let child = measure_cmd(&set, &out, &[]).spawn().unwrap();
    let csv = out.join("measurements.csv");
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 4 {
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut child = child;
    child.kill().unwrap();
    finish(child);
    // Another scale is another run.
    let other = finish(
        measure_cmd(&set, &out, &["--resume", "--needle-diameter-mm", "1.5"])
            .spawn()
            .unwrap(),
    );
    assert_eq!(other.code, Some(2), "{}", other.stderr);
    assert!(
        other.stderr.contains("needle_diameter_mm") && other.stderr.contains("--overwrite"),
        "{}",
        other.stderr
    );
    // A photo replaced since its row was saved is measured again.
    let names: Vec<String> = record(&out)["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["path"].as_str().unwrap().to_string())
        .collect();
    assert!(names.len() >= 2, "{names:?}");
    std::fs::copy(&names[1], &names[0]).unwrap();
    if record(&out)["complete"] == true {
        // On a starved machine the batch can finish before the kill lands: a finished run
        // whose photo changed is refused, not resumed.
        let f = finish(measure_cmd(&set, &out, &["--resume"]).spawn().unwrap());
        assert_eq!(f.code, Some(2), "{}", f.stderr);
        assert!(f.stderr.contains("its inputs have changed"), "{}", f.stderr);
        return;
    }
    let (clean, _) = clean_run(&set, &tmp.path().join("clean"));
    resume_and_compare(&set, &out, &clean, "changed photo");
}
