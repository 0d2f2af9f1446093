//! The accuracy benchmark of `orifice measure` on synthetic frames with exact truth.
//!
//!     cargo bench --bench accuracy                 # 40 frames of each kind
//!     cargo bench --bench accuracy -- --count 100 --seed 7 --frames
//!
//! Frames come from `orifice synth` at its default sizes (4:3, 1280×960 to 2048×1536; the hole
//! spans a third to three quarters of the frame height), are decoded from their JPEG bytes and
//! measured with their true scale, exactly as `orifice measure` would. Prints the accuracy table
//! per kind and the time per frame (decode + measure, one thread). The kinds: standard, hard,
//! dark-field, and irregular rims (`--irregular`: lobes, tags and notches, offset rings, rim
//! wrinkles) alone, hard, in tight crops and as small frames. Irregular rims are judged against
//! their least-squares ellipse (π·r1·r2 of the truth row), as every frame is.

use orifice::accuracy::{evaluate, measure_synthetic_frame};
use orifice::batch::MeasureConfig;
use orifice::synth::SynthOptions;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str, default: u64| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let count = value("--count", 40) as u32;
    let seed = value("--seed", 2026);
    let per_frame = args.iter().any(|a| a == "--frames");
    let cfg = MeasureConfig::default();
    println!("orifice accuracy benchmark: {count} frames per kind, seed {seed}\n");
    for (name, synth) in [
        ("standard", SynthOptions::default()),
        (
            "hard",
            SynthOptions {
                hard: true,
                ..Default::default()
            },
        ),
        (
            "dark-field",
            SynthOptions {
                bright_hole: true,
                ..Default::default()
            },
        ),
        (
            "irregular",
            SynthOptions {
                irregular: true,
                ..Default::default()
            },
        ),
        (
            "irregular-hard",
            SynthOptions {
                irregular: true,
                hard: true,
                ..Default::default()
            },
        ),
        (
            "tight",
            SynthOptions {
                irregular: true,
                tight: true,
                ..Default::default()
            },
        ),
        (
            "small",
            SynthOptions {
                irregular: true,
                small: true,
                ..Default::default()
            },
        ),
    ] {
        let mut truth = Vec::new();
        let mut measured = Vec::new();
        let mut seconds = 0.0;
        for i in 0..count {
            let clock = Instant::now();
            let (t, m) = measure_synthetic_frame(seed, i, &synth, &cfg);
            // The clock includes rendering; subtract a second render's time to keep measuring only.
            let total = clock.elapsed().as_secs_f64();
            let render = {
                let c = Instant::now();
                let _ = orifice::synth::render_jpeg(seed, i, &synth);
                c.elapsed().as_secs_f64()
            };
            seconds += (total - render).max(0.0);
            truth.push(t);
            measured.push(m);
        }
        let report = evaluate(&truth, &measured);
        print!("{}", report.summary.to_text(name));
        println!(
            "time per frame (decode + measure, 1 thread): {:.1} ms\n",
            1000.0 * seconds / count as f64
        );
        if per_frame {
            for (f, t) in report.frames.iter().zip(&truth) {
                println!(
                    "  {:24} {:>8} area {:>+8.3} %  centre {:>6.3} px  r1 {:>6.1} px  {}",
                    f.file,
                    f.status.to_string(),
                    f.area_error_pct.unwrap_or(f64::NAN),
                    f.center_error_px.unwrap_or(f64::NAN),
                    t.r1_px.unwrap_or(f64::NAN),
                    t.flags
                );
            }
            println!();
        }
    }
}
