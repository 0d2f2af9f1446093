//! What the CLI tests share: the binary, the repository's files, a finished run's exit code and
//! output, and small synthetic frame sets made with `orifice synth`.
//!
//! `tests/main.rs` declares it once for every test module (`use crate::common;`); the browser
//! clients beside it (`cdp.rs`, `bidi.rs`) are included only by the module that drives a
//! browser.

// The signal and browser modules, which use some of these, are Unix-only.
#![cfg_attr(not(unix), allow(dead_code))]

use assert_cmd::Command;
use orifice::Measurement;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// The `orifice` binary that cargo built for the tests.
pub fn orifice() -> Command {
    Command::cargo_bin("orifice").expect("the orifice binary is built")
}

/// The same binary as a plain process, for the tests that spawn it and signal it.
pub fn orifice_process() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_orifice"))
}

/// The repository's root, where `samples/` and `models/` are.
pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled model file that `simulate`, `crosscheck` and `fit` tests run with.
pub fn model() -> PathBuf {
    repo().join("models/bevel-pig.toml")
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 temporary path")
}

/// A finished run: its exit code and what it printed.
pub struct Out {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

/// Run a command to completion and collect its exit code and output.
///
/// A run killed by a signal, or one that prints bytes that are not UTF-8, fails the test: the
/// binary always exits with a code and prints paths lossily.
pub fn run(cmd: &mut Command) -> Out {
    let o = cmd.output().expect("orifice runs");
    Out {
        code: o.status.code().expect("exited, not killed by a signal"),
        stdout: String::from_utf8(o.stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8(o.stderr).expect("stderr is UTF-8"),
    }
}

/// `orifice ARGS…`, run to completion.
pub fn run_args(args: &[&str]) -> Out {
    run(orifice().args(args))
}

/// The run exited with `code`, its message on stderr holding each of `needles`.
#[track_caller]
pub fn assert_fails(o: &Out, code: i32, needles: &[&str]) {
    assert_eq!(o.code, code, "{}", o.stderr);
    for n in needles {
        assert!(o.stderr.contains(n), "no `{n}` in: {}", o.stderr);
    }
}

/// `count` synthetic frames of `size` (`640x480`) from `seed`, written by `orifice synth` into
/// the folder `set` in velocity subfolders, with their manifest and truth.csv.
///
/// `synth` runs once per set of arguments in a test run: its files are kept in memory and
/// written again for every later test that asks for the same set, which gets its own copy to
/// change (synth gives the same bytes for the same arguments, which `tests/cli.rs` checks).
pub fn synth_set(set: &Path, count: usize, seed: u64, size: &str) -> PathBuf {
    type Files = Vec<(PathBuf, Vec<u8>)>;
    type Made = BTreeMap<(usize, u64, String), Arc<OnceLock<Files>>>;
    static MADE: Mutex<Made> = Mutex::new(BTreeMap::new());
    let slot = MADE
        .lock()
        .unwrap()
        .entry((count, seed, size.to_string()))
        .or_default()
        .clone();
    let files = slot.get_or_init(|| {
        let scratch = tempfile::tempdir().unwrap();
        let o = run(orifice().arg("synth").arg(scratch.path()).args([
            "--count",
            &count.to_string(),
            "--seed",
            &seed.to_string(),
            "--size",
            size,
        ]));
        assert_eq!(o.code, 0, "{}", o.stderr);
        files_under(scratch.path())
    });
    for (name, bytes) in files {
        let p = set.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    set.to_path_buf()
}

/// Every file under `dir`: its path relative to `dir` and its bytes.
pub fn files_under(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut found = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let bytes = std::fs::read(&p).unwrap();
                found.push((p.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    found
}

/// The rows of an output folder's measurements.csv, read with the crate's own reader.
pub fn measurements(out: &Path) -> Vec<Measurement> {
    orifice::export::read_measurements(&out.join("measurements.csv")).unwrap()
}

/// Write `text` to `dir/name` and return the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
