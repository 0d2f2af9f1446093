//! The accuracy benchmark of `orifice measure` on synthetic frames with exact truth.
//!
//!     cargo bench --bench accuracy                 # 40 frames of each kind
//!     cargo bench --bench accuracy -- --count 100 --seed 7 --frames
//!     cargo bench --bench accuracy -- --validation ../shared/data/validation
//!
//! Frames come from `orifice synth` at its default sizes (4:3, 1280×960 to 2048×1536; the hole
//! spans a third to three quarters of the frame height), are decoded from their JPEG bytes and
//! measured with their true scale, exactly as `orifice measure` would. Prints the accuracy table
//! per kind (with the median standard error of the area, how often the truth lies within ±1.96
//! of them, and the `ok` rows off by more than 2 %) and the time per frame (decode + measure,
//! one thread). The kinds: standard, hard,
//! dark-field, and irregular rims (`--irregular`: lobes, tags and notches, offset rings, rim
//! wrinkles) alone, hard, in tight crops and as small frames. Irregular rims are judged against
//! their least-squares ellipse (π·r1·r2 of the truth row), as every frame is.
//!
//! Each kind's table is followed by its cracks (issue 16; see `orifice::accuracy::cracks`): the
//! true cracks, the share found, false cracks per 10 frames, the length and span errors, and
//! the hole's area error on frames with cracks and without. Until `measure` searches for cracks
//! (its rows' `crack_count` empty) it says "crack search not run".
//!
//! With `--validation DIR`, it then measures every set under DIR (any folder with a
//! `truth.csv`: frames from another generator, real crops with annotated outlines; see
//! `orifice::validation`) and prints the same table, or for annotated crops the ratio of
//! measured to annotated area. With `--crack-frames DIR` it measures the frames of DIR's
//! `truth.csv` (true cracks in its `cracks` column, frames under `DIR/holes/`, as
//! `benches/crack_frames.py` makes them) and prints the area table and the crack section, for
//! all frames and per `tier`.

use orifice::accuracy::cracks::evaluate_cracks;
use orifice::accuracy::{coverage, evaluate, measure_synthetic_frame, FrameError};
use orifice::batch::MeasureConfig;
use orifice::synth::SynthOptions;
use std::time::Instant;

const HELP: &str = "\
orifice accuracy benchmark: measure synthetic frames with exact truth

    cargo bench --bench accuracy -- [OPTIONS]

Options:
    --count N            frames per kind (default 40)
    --seed N             seed of the frames (default 2026)
    --kinds LIST         comma-separated kinds to run (default all): standard, hard,
                         dark-field, irregular, irregular-hard, tight, small; `none` runs
                         only the folders below
    --frames             print every frame's errors (and cracks found/true)
    --validation DIR     also measure every set under DIR (folders with a truth.csv)
    --crack-frames DIR   also measure the frames of DIR/truth.csv with true cracks (another
                         generator's, e.g. benches/crack_frames.py) and print the crack figures
    --help               this text
";

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{HELP}");
        return;
    }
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
    let folder = |flag: &str| -> Option<std::path::PathBuf> {
        let i = args.iter().position(|a| a == flag)?;
        match args.get(i + 1) {
            Some(dir) => Some(dir.into()),
            None => {
                eprintln!("{flag} needs a folder");
                std::process::exit(2);
            }
        }
    };
    let kinds: Option<Vec<String>> = args
        .iter()
        .position(|a| a == "--kinds")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').map(str::to_string).collect());
    let cfg = MeasureConfig::default();
    println!("orifice accuracy benchmark: {count} frames per kind, seed {seed}\n");
    // The standard and hard frames together, for the standard errors' coverage.
    let mut pooled: Vec<FrameError> = Vec::new();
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
        if kinds.as_ref().is_some_and(|k| !k.iter().any(|k| k == name)) {
            continue;
        }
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
        print!(
            "{}",
            evaluate_cracks(&truth, &measured, &report.frames).to_text(name)
        );
        if matches!(name, "standard" | "hard") {
            pooled.extend(report.frames.iter().cloned());
        }
        println!(
            "time per frame (decode + measure, 1 thread): {:.1} ms\n",
            1000.0 * seconds / count as f64
        );
        if per_frame {
            for ((f, t), m) in report.frames.iter().zip(&truth).zip(&measured) {
                let count = |r: &orifice::measurement::Measurement| {
                    r.crack_count.map_or("-".to_string(), |c| c.to_string())
                };
                println!(
                    "  {:24} {:>8} area {:>+8.3} % ± {:>6.3} %  centre {:>6.3} px  r1 {:>6.1} px  \
                     cracks {}/{}  {}",
                    f.file,
                    f.status.to_string(),
                    f.area_error_pct.unwrap_or(f64::NAN),
                    f.area_se_pct.unwrap_or(f64::NAN),
                    f.center_error_px.unwrap_or(f64::NAN),
                    t.r1_px.unwrap_or(f64::NAN),
                    count(m),
                    count(t),
                    t.flags
                );
            }
            println!();
        }
    }
    if !pooled.is_empty() {
        println!(
            "standard and hard together: truth within ±1.96 SE in {:.0} % of {} frames\n",
            100.0 * coverage(&pooled),
            pooled.len()
        );
    }
    if let Some(dir) = folder("--validation") {
        validation(&dir, &cfg, per_frame);
    }
    if let Some(dir) = folder("--crack-frames") {
        crack_frames(&dir, &cfg, per_frame);
    }
}

/// The area table and the crack section on another generator's frames with true cracks, for
/// all of them and per tier.
fn crack_frames(dir: &std::path::Path, cfg: &MeasureConfig, per_frame: bool) {
    let clock = Instant::now();
    let set = match orifice::validation::measure_set(dir, cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let ms = 1000.0 * clock.elapsed().as_secs_f64() / set.truth.len().max(1) as f64;
    println!("crack frames under {}\n", dir.display());
    let mut tiers: Vec<&str> = set.tiers.iter().map(String::as_str).collect();
    tiers.sort_unstable();
    tiers.dedup();
    let all = ["all"];
    let groups = if tiers.len() > 1 {
        [&all[..], &tiers[..]].concat()
    } else {
        all.to_vec()
    };
    for tier in groups {
        let pick = |rows: &[orifice::measurement::Measurement]| -> Vec<_> {
            rows.iter()
                .zip(&set.tiers)
                .filter(|(_, t)| tier == "all" || t.as_str() == tier)
                .map(|(r, _)| r.clone())
                .collect()
        };
        let (truth, measured) = (pick(&set.truth), pick(&set.measured));
        let title = if tier == "all" {
            "all".to_string()
        } else {
            format!("tier {tier}")
        };
        let report = evaluate(&truth, &measured);
        print!("{}", report.summary.to_text(&title));
        println!(
            "{}",
            evaluate_cracks(&truth, &measured, &report.frames).to_text(&title)
        );
    }
    // The truth's own span against orifice's span of the same ellipse and cracks: a different
    // convention would show up as a span error that is not the search's.
    let differ = set
        .truth
        .iter()
        .filter(|t| {
            let (Some(e), Ok(cs), Some(given)) = (t.ellipse(), t.crack_list(), t.crack_span_px)
            else {
                return false;
            };
            let ours = orifice::segment::cracks::span_px(&e, &cs);
            (given - ours).abs() > 0.01 * ours
        })
        .count();
    if differ > 0 {
        println!(
            "note: on {differ} frames the truth's crack_span_px differs by more than 1 % from \
             orifice's span of the truth's own ellipse and cracks (span errors above use the \
             truth's)\n"
        );
    }
    println!("time per frame (read + decode + measure, 1 thread): {ms:.1} ms\n");
    if per_frame {
        for (t, m) in set.truth.iter().zip(&set.measured) {
            println!(
                "  {:40} {:>8} cracks true {:>2} found {:>2}  span true {:>8.1} found {:>8.1} px",
                t.file,
                m.status.to_string(),
                t.crack_count.map_or("-".into(), |c| c.to_string()),
                m.crack_count.map_or("-".into(), |c| c.to_string()),
                t.crack_span_px.unwrap_or(f64::NAN),
                m.crack_span_px.unwrap_or(f64::NAN),
            );
        }
        println!();
    }
}

fn validation(dir: &std::path::Path, cfg: &MeasureConfig, per_frame: bool) {
    use orifice::validation::{evaluate_set, find_sets, SetReport};
    let sets = find_sets(dir);
    if sets.is_empty() {
        eprintln!("{}: no folder with a truth.csv", dir.display());
        std::process::exit(2);
    }
    println!("validation sets under {}\n", dir.display());
    let mut pooled: Vec<orifice::accuracy::FrameError> = Vec::new();
    for set in sets {
        let name = set.strip_prefix(dir).unwrap_or(&set).display().to_string();
        let clock = Instant::now();
        let (report, rows) = match evaluate_set(&set, cfg) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{e}");
                continue;
            }
        };
        let ms = 1000.0 * clock.elapsed().as_secs_f64() / rows.len().max(1) as f64;
        match &report {
            SetReport::Frames(r) => {
                print!("{}", r.summary.to_text(&name));
                if name.ends_with("standard") || name.ends_with("hard") {
                    pooled.extend(r.frames.iter().cloned());
                }
            }
            SetReport::Masks(m) => print!("{}", m.to_text(&name)),
        }
        println!("time per frame (read + decode + measure, 1 thread): {ms:.1} ms\n");
        if per_frame {
            for row in &rows {
                let area = row.ellipse().map(|e| e.area_px2()).unwrap_or(f64::NAN);
                let error = match &report {
                    SetReport::Frames(r) => r
                        .frames
                        .iter()
                        .find(|f| f.file == row.file)
                        .and_then(|f| f.area_error_pct)
                        .map(|e| format!("area {e:+8.3} %")),
                    SetReport::Masks(m) => m
                        .ratios
                        .iter()
                        .find(|(f, _)| *f == row.file)
                        .map(|(_, q)| format!("ratio {q:.3}")),
                };
                println!(
                    "  {:48} {:>8} {:>16}  area {area:>10.1} px²  {} {}",
                    row.file,
                    row.status.to_string(),
                    error.unwrap_or_default(),
                    row.flags,
                    row.message
                );
            }
            println!();
        }
    }
    if !pooled.is_empty() {
        println!(
            "validation standard and hard together: truth within ±1.96 SE in {:.0} % of {} frames",
            100.0 * coverage(&pooled),
            pooled.len()
        );
    }
}
