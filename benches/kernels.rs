//! Criterion benchmarks of the measuring kernels, on one 2048×1536 synthetic frame of each
//! kind (standard and hard):
//!
//!     cargo bench --features bench-internals --bench kernels
//!
//! - `decode`: JPEG bytes to the grey frame (zune-jpeg, luma only);
//! - `reduce`: block averaging to the working image (about 256 px across);
//! - `illumination`: the illumination model of both polarities on the reduced image;
//! - `find`: reduction, illumination and candidate search (both polarities);
//! - `rim`: the final sub-pixel rim pass around the true ellipse (the pipeline's spacing, ±4 px);
//! - `fit`: the robust geometric fit of those rim points;
//! - `find_hole`: everything after decoding, as `measure` runs it.

use criterion::{criterion_group, criterion_main, Criterion};
use orifice::ellipse::{fit_robust, RobustOptions};
use orifice::image_io::{decode_grey, Grey, MAX_PIXELS};
use orifice::rect::Rect;
use orifice::segment::internals::{background, candidates, rim};
use orifice::segment::{self, Polarity, SegmentOptions};
use orifice::synth::{render_jpeg, SynthOptions};
use std::hint::black_box;

fn kernels(c: &mut Criterion) {
    for (kind, hard) in [("standard", false), ("hard", true)] {
        let synth = SynthOptions {
            hard,
            width: Some(2048),
            height: Some(1536),
            ..Default::default()
        };
        let (jpeg, truth) = render_jpeg(2026, 3, &synth);
        let Grey::U8(grey) = decode_grey(&jpeg, MAX_PIXELS).expect("synthetic JPEG decodes") else {
            unreachable!("JPEG frames decode to 8-bit grey")
        };
        let mut g = c.benchmark_group(kind);
        g.sample_size(30);
        g.bench_function("decode", |b| {
            b.iter(|| decode_grey(black_box(&jpeg), MAX_PIXELS).unwrap())
        });
        let (w, h) = grey.dimensions();
        let factor = background::reduction_factor(w, h, segment::REDUCED_SIZE);
        g.bench_function("reduce", |b| {
            b.iter(|| background::reduce(black_box(&grey), Rect::frame(w, h), factor))
        });
        let reduced = background::reduce(&grey, Rect::frame(w, h), factor);
        g.bench_function("illumination", |b| {
            b.iter(|| {
                let illumination = background::Illumination::of(black_box(&reduced));
                [Polarity::Dark, Polarity::Bright].map(|p| illumination.flatten(&reduced, p))
            })
        });
        g.bench_function("find", |b| {
            b.iter(|| {
                let reduced = background::reduce(black_box(&grey), Rect::frame(w, h), factor);
                let illumination = background::Illumination::of(&reduced);
                let opts = candidates::CandidateOptions {
                    expected_radius: None,
                    min_region_px: 0,
                };
                [Polarity::Dark, Polarity::Bright]
                    .map(|p| candidates::find(&illumination.flatten(&reduced, p), p, &opts).len())
            })
        });
        let search = rim::RimSearch {
            half_width_px: 4.0,
            outward_sign: 1.0,
            bounds: Rect::frame(w, h),
            coarse: false,
        };
        let n = (truth.ellipse.perimeter_px() / segment::RIM_SPACING_PX).round() as usize;
        g.bench_function("rim", |b| {
            b.iter(|| rim::search(black_box(&grey), &truth.ellipse, n, None, &search))
        });
        let points: Vec<(f64, f64)> = rim::search(&grey, &truth.ellipse, n, None, &search)
            .into_iter()
            .flatten()
            .map(|p| (p.x, p.y))
            .collect();
        let fit_opts = RobustOptions {
            inlier_threshold_px: 1.0,
            max_trials: 500,
            seed: 1,
            min_inlier_fraction: 0.3,
            geometric: true,
        };
        g.bench_function("fit", |b| {
            b.iter(|| fit_robust(black_box(&points), &fit_opts).unwrap())
        });
        g.bench_function("find_hole", |b| {
            b.iter(|| segment::find_hole(black_box(&grey), &SegmentOptions::default()).unwrap())
        });
        g.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
