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
use std::path::{Path, PathBuf};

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
pub fn synth_set(set: &Path, count: usize, seed: u64, size: &str) -> PathBuf {
    let o = run(orifice().arg("synth").arg(set).args([
        "--count",
        &count.to_string(),
        "--seed",
        &seed.to_string(),
        "--size",
        size,
    ]));
    assert_eq!(o.code, 0, "{}", o.stderr);
    set.to_path_buf()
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
