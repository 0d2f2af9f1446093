//! `orifice evaluate`: a measurements.csv against a truth.csv, matched by `file`.

use crate::accuracy::{self, AccuracyReport};
use std::collections::HashSet;
use std::path::PathBuf;

/// Typed options of `orifice evaluate`.
#[derive(Debug, Clone)]
pub struct EvaluateOptions {
    /// measurements.csv from `orifice measure`.
    pub measurements: PathBuf,
    /// truth.csv from `orifice synth` (or any CSV with the measurement columns).
    pub truth: PathBuf,
}

/// A failure of `orifice evaluate`: both are unusable inputs.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    /// A file could not be read as measurements (the message names it).
    #[error(transparent)]
    Read(#[from] crate::export::ReadMeasurementsError),
    /// No truth row has a measurement of the same `file`.
    #[error(
        "no `file` of {} matches one of {}: measure the folder the truth describes (files are \
         named relative to it)",
        truth.display(),
        measurements.display()
    )]
    NoMatch {
        /// The truth file.
        truth: PathBuf,
        /// The measurements file.
        measurements: PathBuf,
    },
}

/// The comparison.
#[derive(Debug)]
pub struct Evaluation {
    /// Errors per frame and their summary.
    pub report: AccuracyReport,
    /// Truth rows without a measurement of the same `file` (they count as errors).
    pub unmatched: usize,
}

/// Reads both files and compares them.
///
/// # Errors
/// A file that cannot be read, or a truth none of whose rows is measured.
pub fn run(opts: &EvaluateOptions) -> Result<Evaluation, EvaluateError> {
    let read = |p: &std::path::Path| crate::export::read_measurements(p);
    let measured = read(&opts.measurements).map_err(EvaluateError::Read)?;
    let truth = read(&opts.truth).map_err(EvaluateError::Read)?;
    let report = accuracy::evaluate(&truth, &measured);
    let names: HashSet<&str> = measured.iter().map(|m| m.file.as_str()).collect();
    let unmatched = truth
        .iter()
        .filter(|t| !names.contains(t.file.as_str()))
        .count();
    if unmatched == truth.len() && !truth.is_empty() {
        return Err(EvaluateError::NoMatch {
            truth: opts.truth.clone(),
            measurements: opts.measurements.clone(),
        });
    }
    Ok(Evaluation { report, unmatched })
}
