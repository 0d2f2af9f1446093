//! What this build of orifice is: its version, commit, compiled features and, with the `opencv`
//! feature, the OpenCV library it runs with; for `--version` and the run record.

use crate::backend::BackendKind;

/// The crate's version, `0.1.0`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit this binary was built from (set by build.rs), or `unknown`.
pub const GIT_COMMIT: &str = match option_env!("ORIFICE_GIT_COMMIT") {
    Some(c) => c,
    None => "unknown",
};

/// `0.1.0 (abc123def456)`: the tool a run record names, version and commit.
pub fn tool() -> String {
    format!("{VERSION} ({GIT_COMMIT})")
}

/// The cargo features this build was compiled with, in a fixed order.
pub fn features() -> Vec<&'static str> {
    let mut f = Vec::new();
    if cfg!(feature = "cli") {
        f.push("cli");
    }
    if cfg!(feature = "opencv") {
        f.push("opencv");
    }
    f
}

/// The OpenCV library's version (`4.6.0`), or `None` in a build without the feature.
pub fn opencv_version() -> Option<String> {
    #[cfg(feature = "opencv")]
    let v = Some(crate::opencv_backend::opencv_version());
    #[cfg(not(feature = "opencv"))]
    let v = None;
    v
}

/// The version of the outside library a backend measures with, if any.
pub fn backend_library_version(kind: BackendKind) -> Option<String> {
    match kind {
        BackendKind::Rust => None,
        BackendKind::Opencv => opencv_version(),
    }
}

/// `0.1.0 (commit abc123def456; features: cli, opencv; OpenCV 4.6.0)`: what `--version` prints
/// after the program's name.
pub fn version() -> String {
    let mut s = format!(
        "{VERSION} (commit {GIT_COMMIT}; features: {}",
        features().join(", ")
    );
    if let Some(v) = opencv_version() {
        s.push_str(&format!("; OpenCV {v}"));
    }
    s.push(')');
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_version_names_the_features_and_opencv_only_when_built() {
        let v = super::version();
        assert!(v.starts_with(env!("CARGO_PKG_VERSION")), "{v}");
        assert!(v.contains("commit "), "{v}");
        assert_eq!(v.contains("OpenCV"), cfg!(feature = "opencv"), "{v}");
        assert_eq!(
            super::features().contains(&"opencv"),
            cfg!(feature = "opencv")
        );
    }
}
