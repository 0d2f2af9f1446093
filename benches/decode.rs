//! Decode-only time of a folder of frames, with the decoder `orifice measure` uses: the floor
//! that the batch benchmark (`benches/batch.py`) compares the whole measurement against.
//!
//!     cargo bench --bench decode -- [FOLDER] [--repeat N]
//!
//! Reads and decodes every image under FOLDER on one thread, N times (default 3), and prints
//! the best pass as `decode_ms_per_frame=…` (reading included, as `measure` reads too).
//! Without a folder it decodes 8 synthetic 2048×1536 frames (4 standard, 4 hard) from memory.

use orifice::image_io::{decode_grey, has_image_extension, MAX_PIXELS};
use std::path::{Path, PathBuf};
use std::time::Instant;

enum Frame {
    File(PathBuf),
    Bytes(Vec<u8>),
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else if has_image_extension(&p) {
            out.push(p);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let dir = args.first().filter(|a| !a.starts_with("--"));
    let repeat: usize = args
        .iter()
        .position(|a| a == "--repeat")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let frames: Vec<Frame> = match dir {
        Some(dir) => {
            let mut files = Vec::new();
            collect(Path::new(dir), &mut files);
            files.sort();
            if files.is_empty() {
                eprintln!("no images under {dir}");
                std::process::exit(1);
            }
            files.into_iter().map(Frame::File).collect()
        }
        None => (0..8)
            .map(|i| {
                let synth = orifice::synth::SynthOptions {
                    hard: i % 2 == 1,
                    width: Some(2048),
                    height: Some(1536),
                    ..Default::default()
                };
                Frame::Bytes(orifice::synth::render_jpeg(2026, i, &synth).0)
            })
            .collect(),
    };
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let clock = Instant::now();
        for f in &frames {
            let read;
            let bytes = match f {
                Frame::File(p) => {
                    read = std::fs::read(p).expect("readable frame");
                    &read
                }
                Frame::Bytes(b) => b,
            };
            let grey = decode_grey(bytes, MAX_PIXELS).expect("decodable frame");
            std::hint::black_box(grey);
        }
        best = best.min(clock.elapsed().as_secs_f64());
    }
    println!("frames={}", frames.len());
    println!(
        "decode_ms_per_frame={:.3}",
        1e3 * best / frames.len() as f64
    );
}
