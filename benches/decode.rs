//! Decode-only time of a folder of frames, with the decoder `orifice measure` uses: the floor
//! that the batch benchmark (`benches/batch.py`) compares the whole measurement against.
//!
//!     cargo bench --bench decode -- FOLDER [--repeat N]
//!
//! Reads and decodes every image under FOLDER on one thread, N times (default 3), and prints
//! the best pass as `decode_ms_per_frame=…` (reading included, as `measure` reads too).

use orifice::image_io::{decode_grey, has_image_extension, MAX_PIXELS};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    let Some(dir) = args.first() else {
        eprintln!("usage: cargo bench --bench decode -- FOLDER [--repeat N]");
        std::process::exit(2);
    };
    let repeat: usize = args
        .iter()
        .position(|a| a == "--repeat")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let mut files = Vec::new();
    collect(Path::new(dir), &mut files);
    files.sort();
    if files.is_empty() {
        eprintln!("no images under {dir}");
        std::process::exit(1);
    }
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let clock = Instant::now();
        for f in &files {
            let bytes = std::fs::read(f).expect("readable frame");
            let grey = decode_grey(&bytes, MAX_PIXELS).expect("decodable frame");
            std::hint::black_box(grey);
        }
        best = best.min(clock.elapsed().as_secs_f64());
    }
    println!("frames={}", files.len());
    println!("decode_ms_per_frame={:.3}", 1e3 * best / files.len() as f64);
}
