//! orifice measures needle insertion holes in stereo-microscope photographs.
//!
//! It finds the insertion orifice in each frame, fits an ellipse to its rim at sub-pixel
//! accuracy, converts the semi-axes r1, r2 to millimetres with a calibrated scale and computes
//! the area A = π·r1·r2, the quantity of the Minimally Invasive Puncture Criterion (Alvarez
//! Duarte et al.; see the README).
//!
//! The library is pure: [`segment::find_hole`] takes a grey image and returns a fit, the
//! [`ellipse`] fitters take points; files are read and written only by [`batch`], [`export`]
//! and [`commands`], and clocks and terminals are left to the binary.
#![deny(missing_docs)]

pub mod accuracy;
pub mod backend;
pub mod batch;
pub mod build_info;
pub mod calibrate;
pub mod commands;
pub mod decisions;
pub mod ellipse;
pub mod export;
pub mod image_io;
pub mod imagej_roi;
pub mod imageops;
pub mod measurement;
#[cfg(feature = "opencv")]
pub mod opencv_backend;
pub mod segment;
pub mod simulate;
pub mod stats;
pub mod synth;
pub mod validation;

pub use ellipse::Ellipse;
pub use measurement::{Measurement, Source, Status};
