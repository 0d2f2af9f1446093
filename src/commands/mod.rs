//! The commands behind the CLI, with typed options (the binary only parses flags into them).

pub mod calibrate;
pub mod crosscheck;
pub mod evaluate;
pub mod fit;
pub mod fracture_work;
pub mod measure;
pub mod out_folder;
pub mod report;
pub mod resume;
pub mod simulate;
pub mod synth;
pub mod table;
pub mod toughness;
