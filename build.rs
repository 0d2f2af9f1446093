//! Records the git commit the binary is built from, for `run.json` and `--version`.
use std::path::PathBuf;
use std::process::Command;

/// A path git reports (`git rev-parse ARG`), relative to the package root where the build
/// script runs; `None` outside a git checkout.
fn git_path(arg: &str) -> Option<PathBuf> {
    let o = Command::new("git").args(["rev-parse", arg]).output().ok()?;
    let text = String::from_utf8(o.stdout).ok()?;
    (o.status.success() && !text.trim().is_empty()).then(|| PathBuf::from(text.trim()))
}

fn main() {
    // Watch only files that exist: cargo takes a missing one as changed and would run this
    // script, and rebuild the crate, on every build (a worktree's `.git` is a file, and a
    // source tarball has none). A worktree keeps HEAD and its index in its own git folder and
    // the branches in the common one.
    println!("cargo:rerun-if-changed=build.rs");
    if let Some(git_dir) = git_path("--git-dir") {
        let common = git_path("--git-common-dir").unwrap_or_else(|| git_dir.clone());
        let watched = [
            git_dir.join("HEAD"),
            git_dir.join("index"),
            common.join("refs"),
            common.join("packed-refs"),
        ];
        for p in watched.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    let out = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output();
    if let Ok(o) = out {
        if o.status.success() {
            let commit = String::from_utf8_lossy(&o.stdout).trim().to_string();
            // Without optional locks, `git status` does not refresh the index it is watched
            // by (which would make the next build run this script again).
            let dirty = Command::new("git")
                .args([
                    "--no-optional-locks",
                    "status",
                    "--porcelain",
                    "--untracked-files=no",
                ])
                .output()
                .map(|d| !d.stdout.is_empty())
                .unwrap_or(false);
            let suffix = if dirty { "-dirty" } else { "" };
            println!("cargo:rustc-env=ORIFICE_GIT_COMMIT={commit}{suffix}");
        }
    }
}
