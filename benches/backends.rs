//! The pure-Rust and the OpenCV backends on the same synthetic frames (cargo feature `opencv`).
//!
//!     cargo bench --features opencv --bench backends                # 40 standard + 40 hard
//!     cargo bench --features opencv --bench backends -- --count 100 --seed 7
//!
//! Frames come from `orifice synth` at its default sizes (as `benches/accuracy.rs`); each backend
//! decodes the JPEG bytes itself and measures with the frame's true scale. Prints one Markdown
//! table: |area error| median, 90th percentile and maximum over the measured frames, the frames
//! measured, and the time per frame (decode + measure, one thread; rendering excluded).

use orifice::accuracy::{evaluate, measure_synthetic_bytes};
use orifice::backend::BackendKind;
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
    println!(
        "orifice backends: {count} frames per kind, seed {seed}, OpenCV {}\n",
        orifice::build_info::opencv_version().unwrap_or_default()
    );
    println!("| frames | backend | measured | median \\|area error\\| | 90th pct | max | time per frame |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (name, hard) in [("standard", false), ("hard", true)] {
        let synth = SynthOptions {
            hard,
            ..Default::default()
        };
        let frames: Vec<_> = (0..count)
            .map(|i| orifice::synth::render_jpeg(seed, i, &synth))
            .collect();
        let truth: Vec<_> = frames.iter().map(|(_, t)| t.to_measurement()).collect();
        for backend in [BackendKind::Rust, BackendKind::Opencv] {
            let cfg = MeasureConfig {
                backend,
                ..Default::default()
            };
            let clock = Instant::now();
            let measured: Vec<_> = frames
                .iter()
                .map(|(jpeg, t)| measure_synthetic_bytes(jpeg, t, &cfg))
                .collect();
            let ms = 1000.0 * clock.elapsed().as_secs_f64() / count as f64;
            let s = evaluate(&truth, &measured).summary;
            println!(
                "| {name} | {} | {}/{} | {:.3} % | {:.3} % | {:.3} % | {ms:.1} ms |",
                cfg.backend.backend().map_or("?", |b| b.name()),
                s.measured,
                s.frames,
                s.median_abs_area_error_pct,
                s.p90_abs_area_error_pct,
                s.max_abs_area_error_pct,
            );
        }
    }
}
