//! Accuracy benchmark on random synthetic micrometer slides.
//!
//! `cargo bench --bench calibration -- [N] [SEED]` (defaults 40, 1): one line per slide, then
//! the median and worst |px/mm error|, the share of slides whose error is within 3 standard
//! errors, and the time per slide; then the two real photos against their known answers.
use orifice::calibrate::*;
use orifice::image_io::to_grey_f32;

fn main() {
    synthetic();
    real_photos();
}

fn synthetic() {
    let args: Vec<String> = std::env::args().filter(|a| !a.starts_with("--")).collect();
    let n: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    println!(
        "{:>3} {:>9} {:>6} {:>6} {:>5} {:>5} {:>4} {:>5} {:>4} {:>10} {:>9} {:>7} {:>6} {:>5} {:>7}",
        "i",
        "size",
        "px/div",
        "angle",
        "blur",
        "noise",
        "pol",
        "vis",
        "clut",
        "px/mm",
        "err %",
        "se %",
        "|e|/se",
        "used",
        "ms"
    );
    let mut errs = Vec::new();
    let mut within = 0usize;
    let mut failures = 0usize;
    let mut total_ms = 0.0;
    for i in 0..n {
        let o = random_slide_options(seed, i);
        let (img, truth) = render_micrometer(seed.wrapping_mul(1000) + i as u64, &o);
        let g = to_grey_f32(&image::DynamicImage::ImageLuma8(img));
        let t = std::time::Instant::now();
        let r = measure_micrometer(&g, &MicrometerOptions::default());
        let ms = t.elapsed().as_secs_f64() * 1e3;
        total_ms += ms;
        let head = format!(
            "{:>3} {:>4}x{:<4} {:>6.2} {:>6.1} {:>5.2} {:>5.3} {:>4} {:>5.2} {:>4}",
            i,
            o.width,
            o.height,
            o.px_per_division,
            o.angle_deg,
            o.blur_sigma_px,
            o.noise_sigma,
            if o.bright_ticks { "B" } else { "D" },
            o.visible_fraction,
            if o.clutter { "y" } else { "n" }
        );
        match r {
            Ok(r) => {
                let e = (r.px_per_mm / truth.px_per_mm - 1.0) * 100.0;
                let se = r.px_per_mm_se / truth.px_per_mm * 100.0;
                let z = e.abs() / se.max(1e-12);
                if z <= 3.0 {
                    within += 1;
                }
                errs.push(e.abs());
                println!(
                    "{head} {:>10.3} {:>+9.4} {:>7.4} {:>6.2} {:>5} {:>7.0}",
                    r.px_per_mm, e, se, z, r.ticks_used, ms
                );
            }
            Err(e) => {
                failures += 1;
                println!("{head} FAILED: {e} ({ms:.0} ms)");
            }
        }
    }
    errs.sort_by(|a, b| a.total_cmp(b));
    let med = if errs.is_empty() {
        f64::NAN
    } else {
        errs[errs.len() / 2]
    };
    let worst = errs.last().copied().unwrap_or(f64::NAN);
    println!(
        "slides {n}: failures {failures}, |error| median {med:.4} %, worst {worst:.4} %, |e| <= 3 se in {within}/{} ({:.0} %), {:.0} ms per slide",
        errs.len(),
        100.0 * within as f64 / errs.len().max(1) as f64,
        total_ms / n.max(1) as f64
    );
}

/// The real photos of tests/fixtures/real against their known answers.
fn real_photos() {
    let load = |name: &str| {
        let p = format!("{}/tests/fixtures/real/{name}", env!("CARGO_MANIFEST_DIR"));
        to_grey_f32(&image::open(p).expect("fixture"))
    };
    let t = std::time::Instant::now();
    let g = load("stage-micrometer-10um-cal10.png");
    match measure_micrometer(&g, &MicrometerOptions::default()) {
        Ok(r) => println!(
            "real micrometer (cal10): {:.3} ± {:.3} px/mm, known 773.4 (annotation): {:+.3} %, 774.0 (FFT 7.740 px/div): {:+.3} %, {} ticks, {:.0} ms",
            r.px_per_mm,
            r.px_per_mm_se,
            (r.px_per_mm / 773.4 - 1.0) * 100.0,
            (r.px_per_mm / 774.0 - 1.0) * 100.0,
            r.ticks_used,
            t.elapsed().as_secs_f64() * 1e3
        ),
        Err(e) => println!("real micrometer (cal10): error {e}"),
    }
    let t = std::time::Instant::now();
    let g = load("coral-embryos-500um-bar.jpg");
    match measure_scale_bar(&g) {
        Ok(r) => println!(
            "real scale bar (coral, 500 µm): {:.2} ± {:.2} px = {:.2} px/mm, known 292 px / 584 px/mm: {:+.3} %, {:.0} ms",
            r.bar_length_px,
            r.bar_length_se_px,
            scale_bar_px_per_mm(&r, 500.0),
            (scale_bar_px_per_mm(&r, 500.0) / 584.0 - 1.0) * 100.0,
            t.elapsed().as_secs_f64() * 1e3
        ),
        Err(e) => println!("real scale bar (coral): error {e}"),
    }
}
