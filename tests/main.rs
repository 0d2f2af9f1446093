//! orifice's integration tests, one crate with a module per file: one binary to link instead of
//! one per file, and one pool of test threads for all of them. `cargo test --test integration
//! accuracy::` runs one file's tests (the filter matches any test path containing it, so
//! `cli::` would also run `table_cli::` and the other `*_cli` files). `tests/fuzz.rs` stays a
//! crate of its own, since it replaces the global allocator.
//!
//! The modules that run the `orifice` binary need the `cli` feature (the binary is not built
//! without it), and those that make frames or slides need `synth`, so that
//! `cargo test --no-default-features` compiles and runs what the core alone supports.

#[cfg(feature = "cli")]
mod common;

#[cfg(feature = "cli")]
mod accuracy;
#[cfg(feature = "synth")]
mod calibrate;
#[cfg(feature = "cli")]
mod calibration_cli;
#[cfg(feature = "cli")]
mod cli;
mod ellipse_reference;
#[cfg(feature = "cli")]
mod guards_cli;
#[cfg(feature = "cli")]
mod imagej_cli;
#[cfg(feature = "cli")]
mod imagej_interop;
#[cfg(feature = "cli")]
mod interrupt_cli;
#[cfg(feature = "cli")]
mod opencv;
#[cfg(feature = "cli")]
mod report_browser;
#[cfg(feature = "cli")]
mod report_cli;
mod robustness;
#[cfg(feature = "cli")]
mod simulate_cli;
#[cfg(feature = "cli")]
mod table_cli;
#[cfg(feature = "cli")]
mod toughness_cli;
