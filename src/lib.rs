//! orifice measures needle insertion holes in stereo-microscope photographs.
//!
//! It finds the insertion orifice in each frame, fits an ellipse to its rim at sub-pixel
//! accuracy, converts the semi-axes r1, r2 to millimetres with a calibrated scale and computes
//! the area A = π·r1·r2, the quantity of the Minimally Invasive Puncture Criterion (Alvarez
//! Duarte et al.; see the README).
//!
//! # Where to start
//! - [`batch::measure_image`]: a decoded frame (from [`image_io::decode_grey`]) and its scale
//!   to the row `measure` writes ([`Measurement`]), with the fit behind it;
//! - [`segment::find_hole_in`]: the hole alone, as a [`segment::Detection`] (a fit, or why
//!   there is none);
//! - [`ellipse`]: the [`Ellipse`] type and its conventions, and the fits
//!   ([`ellipse::fit_direct`], [`ellipse::fit_geometric`], [`ellipse::fit_robust`]);
//! - [`calibrate`]: a scale from a stage-micrometer or scale-bar photo, and the calibration
//!   file ([`calibrate::file::Calibration`]);
//! - [`stats::table`]: the paper's Table 3 with its trend test;
//! - [`simulate::simulate`]: the needle–tissue model at one velocity.
//!
//! `examples/` holds three short programs that use the library as a user would.
//!
//! # Files, clocks and terminals
//! The algorithms ([`segment`], [`ellipse`], [`stats`], [`simulate`], the measuring half of
//! [`calibrate`]) are pure functions of their inputs. Files are read and written at the edges:
//! [`image_io`] (frames), [`batch`] (inputs and the manifest), [`export`] (every output, written
//! atomically), [`calibrate::file`], [`simulate::Model::load`], [`decisions`], [`imagej_roi`],
//! [`validation`], [`synth`] (its frames) and [`commands`]. The clock is read only by
//! [`commands`] (a run's start, end and timings) and terminals are the binary's.
//!
//! # Features
//! `cli`, `commands`, `plot` and `synth` are on by default. Without them
//! (`default-features = false`) the crate is the measuring core: decoding, segmentation, fits,
//! calibration, statistics, the simulator and the exporters of tables, overlays and the review
//! page. `plot` adds `export::plot`; `synth` adds `synth` and the synthetic slides of
//! `calibrate`; `commands` adds `commands` (with both); `cli` is the binary; `opencv` (off by
//! default) the OpenCV backend.
#![deny(missing_docs)]

pub mod accuracy;
pub mod backend;
pub mod batch;
pub mod build_info;
pub mod calibrate;
#[cfg(feature = "commands")]
pub mod commands;
pub mod decisions;
pub mod ellipse;
pub mod export;
pub mod image_io;
pub mod imagej_roi;
pub(crate) mod imageops;
pub(crate) mod labelling;
pub mod measurement;
#[cfg(feature = "opencv")]
pub mod opencv_backend;
pub mod rect;
mod rng;
pub mod segment;
pub mod simulate;
pub mod stats;
#[cfg(feature = "synth")]
pub mod synth;
pub mod validation;

pub use ellipse::Ellipse;
pub use measurement::{Measurement, Source, Status};
