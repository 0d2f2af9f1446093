//! Scale calibration: px/mm from a photo of a stage micrometer or from a
//! burned-in scale bar, and the calibration file that keeps one scale per
//! zoom setting.
//!
//! Conventions: x = columns rightwards, y = rows downwards, (0,0) is the centre
//! of the top-left pixel; angles in degrees from +x towards +y.

pub mod file;
pub mod micrometer;
pub mod scale_bar;
#[cfg(feature = "synth")]
pub mod slide;

pub use file::{
    Calibration, CalibrationFile, CalibrationFileError, EntryError, LoadedCalibration, UnknownZoom,
    DEFAULT_ZOOM,
};
pub use micrometer::{measure_micrometer, MicrometerOptions, MicrometerResult};
pub use scale_bar::{measure_scale_bar, scale_bar_px_per_mm, ScaleBarResult};
#[cfg(feature = "synth")]
pub use slide::{
    random_slide_options, render_micrometer, render_scale_bar_frame, ScaleBarTruth, SlideOptions,
    SlideTruth,
};

pub use crate::image_io::GreyF32;
/// Whether the ticks or the bar are darker or brighter than the field; a result is never
/// [`Polarity::Auto`].
pub use crate::imageops::Polarity;

/// The scale a frame is measured with, and its standard error (0 where none is known: a
/// manifest's or `--scale`'s value is taken as exact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// Pixels per millimetre.
    pub px_per_mm: f64,
    /// Its standard error (px/mm).
    pub px_per_mm_se: f64,
}

impl Scale {
    /// A scale taken as exact.
    pub fn exact(px_per_mm: f64) -> Scale {
        Scale {
            px_per_mm,
            px_per_mm_se: 0.0,
        }
    }
}

/// The scales orifice accepts from a file or a flag (px/mm). Far beyond any optical set-up
/// either way (a pixel of 1 km, a pixel of 1 fm): the bounds only keep a hole's millimetre
/// values finite and non-zero for every semi-axis a frame can show (0.5 to 10⁵ px), which a
/// merely positive scale such as 1e-300 or 1e300 px/mm does not (its area is ∞ or 0 mm²).
pub const PX_PER_MM_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e12;

/// A scale outside [`PX_PER_MM_RANGE`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "px_per_mm = {px_per_mm:?} is outside {:e} to {:e} px/mm: no microscope gives such a \
     scale, and a hole's millimetre values would overflow or vanish",
    PX_PER_MM_RANGE.start(),
    PX_PER_MM_RANGE.end()
)]
pub struct ScaleOutOfRange {
    /// The scale given (px/mm).
    pub px_per_mm: f64,
}

/// Check that a positive scale lies in [`PX_PER_MM_RANGE`]; the error names the value and the
/// range, for the caller to prefix with where it came from.
///
/// # Errors
/// [`ScaleOutOfRange`] for a scale outside the range (NaN included).
///
/// # Examples
/// ```
/// use orifice::calibrate::check_px_per_mm;
/// assert!(check_px_per_mm(773.4).is_ok());
/// let err = check_px_per_mm(1e300).unwrap_err();
/// assert_eq!(err.px_per_mm, 1e300);
/// assert!(err.to_string().starts_with("px_per_mm = 1e300 is outside"));
/// ```
pub fn check_px_per_mm(px_per_mm: f64) -> Result<(), ScaleOutOfRange> {
    if PX_PER_MM_RANGE.contains(&px_per_mm) {
        Ok(())
    } else {
        Err(ScaleOutOfRange { px_per_mm })
    }
}

/// One located tick of a micrometer scale (for an overlay).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickMark {
    /// Centre of the tick in pixel coordinates (x, y).
    pub centre: (f64, f64),
    /// Index of the tick along the scale (relative; consecutive ticks differ by 1).
    pub index: i64,
    /// Whether the tick entered the final least-squares fit.
    pub used: bool,
}

/// User-facing calibration errors.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    /// The image is unusable (too small, constant, ...).
    #[error("image unusable for calibration: {0}")]
    BadImage(String),
    /// No periodic scale / no scale bar was found.
    #[error("no scale found: {what}")]
    NoScale {
        /// What was looked for and not found.
        what: String,
    },
    /// Several candidates are about equally plausible; the caller must decide.
    #[error("ambiguous calibration: {reason}; candidates: {}", candidates.join("; "))]
    Ambiguous {
        /// Why no single answer was given.
        reason: String,
        /// Human-readable description of each candidate.
        candidates: Vec<String>,
    },
}

/// Replace non-finite values by 0 and clamp to a sane range, so nothing
/// downstream sees NaN.
pub(crate) fn sanitized(img: &GreyF32) -> GreyF32 {
    let (w, h) = img.dimensions();
    let data = img
        .as_raw()
        .iter()
        .map(|&v| {
            if v.is_finite() {
                v.clamp(-1e3, 1e3)
            } else {
                0.0
            }
        })
        .collect();
    GreyF32::from_raw(w, h, data).expect("buffer size matches")
}

pub(crate) fn norm_angle_180(a: f64) -> f64 {
    let r = a.rem_euclid(180.0);
    if r >= 180.0 {
        0.0
    } else {
        r
    }
}
