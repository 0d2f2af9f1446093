//! `orifice synth`: synthetic frames with their truth, or stage-micrometer slides.

use crate::export::WriteError;
use crate::synth::{self, SynthError, SynthOptions};
use std::path::PathBuf;

/// What `orifice synth` renders.
#[derive(Debug, Clone)]
pub enum SynthSet {
    /// Hole frames with truth.csv and manifest.csv.
    Frames(SynthOptions),
    /// Stage-micrometer slides with truth.csv (the exact px/mm).
    MicrometerSlides,
}

/// Typed options of `orifice synth`.
#[derive(Debug, Clone)]
pub struct SynthCommandOptions {
    /// Output folder.
    pub out_dir: PathBuf,
    /// Number of frames or slides.
    pub count: u32,
    /// Random seed: the same seed gives the same files.
    pub seed: u64,
    /// Frames or slides.
    pub set: SynthSet,
}

/// A failure of `orifice synth`.
#[derive(Debug, thiserror::Error)]
pub enum SynthCommandError {
    /// A frame or table could not be written.
    #[error(transparent)]
    Frames(#[from] SynthError),
    /// A slide or its truth could not be written.
    #[error(transparent)]
    Slides(#[from] WriteError),
}

/// What was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// This many hole frames, with truth.csv and manifest.csv.
    Frames(usize),
    /// This many micrometer slides, with truth.csv.
    Slides(usize),
}

impl Written {
    /// The line the CLI prints.
    pub fn to_text(self, opts: &SynthCommandOptions) -> String {
        let dir = opts.out_dir.display();
        match self {
            Written::Frames(n) => {
                format!("wrote {n} frame(s), truth.csv and manifest.csv to {dir}")
            }
            Written::Slides(n) => format!("wrote {n} micrometer slide(s) and truth.csv to {dir}"),
        }
    }
}

/// Renders and writes the set.
///
/// # Errors
/// A file that cannot be written.
pub fn run(opts: &SynthCommandOptions) -> Result<Written, SynthCommandError> {
    let (dir, count, seed) = (&opts.out_dir, opts.count, opts.seed);
    Ok(match &opts.set {
        SynthSet::MicrometerSlides => {
            Written::Slides(crate::calibrate::slide::write_slide_set(dir, count, seed)?)
        }
        SynthSet::Frames(frames) => {
            Written::Frames(synth::write_set(dir, count, seed, frames)?.len())
        }
    })
}
