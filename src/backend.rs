//! The measuring backends: who decodes a frame and finds the hole in it.
//!
//! Every backend turns a file's bytes into a [`Grey`] frame and the frame into a
//! [`Detection`]; what follows (scale, area, flags, the row) is shared, so both fill the same
//! columns. The pure-Rust backend is always built; the OpenCV one only with the cargo feature
//! `opencv`.

use crate::image_io::{self, Grey, ImageIoError};
use crate::segment::{self, Detection, SearchAreaError, SegmentOptions};

/// Why a backend could not search a frame (a frame searched without finding a hole is a
/// [`Detection::NoHole`], not an error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// `--backend opencv` in a build without the `opencv` feature.
    #[error("{OPENCV_NOT_BUILT}")]
    NotBuilt,
    /// The frame or its ROI cannot be searched.
    #[error(transparent)]
    SearchArea(#[from] SearchAreaError),
    /// OpenCV itself failed (its own message).
    #[error("OpenCV failed: {0}")]
    Opencv(String),
}

/// Decode a frame and find the hole in it.
pub trait Backend: Send + Sync {
    /// The name given on the command line and recorded in `run.json`.
    fn name(&self) -> &'static str;
    /// Decode an image file's bytes to grey.
    fn decode(&self, bytes: &[u8], max_pixels: u64) -> Result<Grey, ImageIoError>;
    /// Find and measure the hole.
    ///
    /// # Errors
    /// [`BackendError`] when the frame cannot be searched at all.
    fn find_hole(&self, grey: &Grey, opts: &SegmentOptions) -> Result<Detection, BackendError>;
}

/// The pure-Rust pipeline of [`crate::segment`]: JPEG straight to luma, the hole found on a
/// reduced, flattened image, its rim located to sub-pixel precision at full resolution and
/// fitted robustly.
#[derive(Debug, Clone, Copy, Default)]
pub struct RustBackend;

impl Backend for RustBackend {
    fn name(&self) -> &'static str {
        "rust"
    }

    fn decode(&self, bytes: &[u8], max_pixels: u64) -> Result<Grey, ImageIoError> {
        image_io::decode_grey(bytes, max_pixels)
    }

    fn find_hole(&self, grey: &Grey, opts: &SegmentOptions) -> Result<Detection, BackendError> {
        Ok(segment::find_hole_in(grey, opts)?)
    }
}

/// Which backend to measure with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// [`RustBackend`].
    #[default]
    Rust,
    /// OpenCV's imgcodecs and imgproc (cargo feature `opencv`).
    Opencv,
}

/// Why `--backend opencv` cannot run in a build without the feature.
pub const OPENCV_NOT_BUILT: &str = "this orifice was built without OpenCV; rebuild it with \
     `cargo install --path . --features opencv` (needs OpenCV 4 and libclang, see the README)";

impl BackendKind {
    /// The backend itself.
    ///
    /// # Errors
    /// [`BackendError::NotBuilt`] when it is not in this build.
    pub fn backend(self) -> Result<&'static dyn Backend, BackendError> {
        match self {
            BackendKind::Rust => Ok(&RustBackend),
            BackendKind::Opencv => opencv_backend(),
        }
    }
}

// --- OpenCV hook (branch `opencv`): the only lines of this file that depend on the feature.
#[cfg(feature = "opencv")]
fn opencv_backend() -> Result<&'static dyn Backend, BackendError> {
    Ok(&crate::opencv_backend::OpencvBackend)
}

#[cfg(not(feature = "opencv"))]
fn opencv_backend() -> Result<&'static dyn Backend, BackendError> {
    Err(BackendError::NotBuilt)
}
// --- end of the OpenCV hook.
