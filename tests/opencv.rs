//! Cross-validation of the pure-Rust code against OpenCV (cargo feature `opencv`): the direct
//! ellipse fit against `fitEllipseDirect`, and the two `measure` backends against ground truth.
//! `cargo test --features opencv --test opencv -- --nocapture` prints the comparisons.
#![cfg(feature = "opencv")]

use orifice::accuracy::{evaluate, measure_synthetic_bytes, AccuracyReport, AccuracySummary};
use orifice::backend::BackendKind;
use orifice::batch::MeasureConfig;
use orifice::ellipse::{fit_direct, Ellipse};
use orifice::opencv_backend::{fit_points, OpencvFit};
use orifice::synth::SynthOptions;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::f64::consts::{PI, TAU};
use std::path::Path;

fn gauss(rng: &mut Pcg64Mcg) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random());
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// A random point set of one kind (0: a full ellipse, 1: an arc of a quarter to all of it, 2: a
/// noisy arc, 3: a noisy near-circle with many points): the true ellipse, the points rounded to
/// `f32` (OpenCV's input type) so that both fits see exactly the same numbers, and whether it is
/// a near-circle.
fn point_set(rng: &mut Pcg64Mcg, kind: usize) -> (Ellipse, Vec<(f64, f64)>, bool) {
    let r1 = rng.random_range(20.0..500.0);
    let near_circle = kind == 3;
    let ratio = if near_circle {
        rng.random_range(0.995..1.0)
    } else {
        rng.random_range(0.3..0.95)
    };
    let e = Ellipse::new(
        rng.random_range(100.0..1900.0),
        rng.random_range(100.0..1500.0),
        r1,
        r1 * ratio,
        rng.random_range(0.0..PI),
    );
    let (n, span, sigma) = match kind {
        0 => (rng.random_range(20..400), TAU, 0.0),
        1 => (
            rng.random_range(30..400),
            rng.random_range(PI / 2.0..TAU),
            0.0,
        ),
        2 => (
            rng.random_range(50..600),
            rng.random_range(PI / 2.0..TAU),
            rng.random_range(0.1..1.0),
        ),
        _ => (
            rng.random_range(1000..3000),
            TAU,
            rng.random_range(0.0..0.5),
        ),
    };
    let t0 = rng.random_range(0.0..TAU);
    let pts = (0..n)
        .map(|i| {
            let (x, y) = e.point_at(t0 + span * i as f64 / n as f64);
            let (dx, dy) = (sigma * gauss(rng), sigma * gauss(rng));
            ((x + dx) as f32 as f64, (y + dy) as f32 as f64)
        })
        .collect();
    (e, pts, near_circle)
}

/// Largest relative difference of the semi-axes, of the centre (relative to r1) and the angle
/// difference modulo π (radians; 0 for near-circles, whose angle is undetermined).
fn differences(got: &Ellipse, want: &Ellipse, near_circle: bool) -> (f64, f64, f64) {
    let rel = |g: f64, w: f64| ((g - w) / w).abs();
    let axes = rel(got.r1_px, want.r1_px).max(rel(got.r2_px, want.r2_px));
    let centre =
        (got.center_x_px - want.center_x_px).hypot(got.center_y_px - want.center_y_px) / want.r1_px;
    let d = (got.angle_rad - want.angle_rad).rem_euclid(PI);
    (axes, centre, if near_circle { 0.0 } else { d.min(PI - d) })
}

/// The objective both fits minimise (Fitzgibbon et al. 1999): the mean squared algebraic
/// distance of the points under the constraint 4AC − B² = 1, evaluated in the points' own
/// centred, unit-RMS frame (the minimiser is similarity-covariant, so any such frame ranks two
/// ellipses the same way).
fn direct_objective(e: &Ellipse, pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let s = (pts
        .iter()
        .map(|p| (p.0 - mx).powi(2) + (p.1 - my).powi(2))
        .sum::<f64>()
        / (2.0 * n))
        .sqrt();
    let k = e.translated(-mx, -my).scaled(1.0 / s).to_conic();
    let norm = (4.0 * k[0] * k[2] - k[1] * k[1]).sqrt();
    pts.iter()
        .map(|p| {
            let (x, y) = ((p.0 - mx) / s, (p.1 - my) / s);
            let v = k[0] * x * x + k[1] * x * y + k[2] * y * y + k[3] * x + k[4] * y + k[5];
            (v / norm).powi(2)
        })
        .sum::<f64>()
        / n
}

/// Agreement with OpenCV's `fitEllipseDirect` (the same Halir–Flusser algorithm) within
/// [`REL_TOL`], or, where the two differ, evidence that OpenCV is the one that is off.
const REL_TOL: f64 = 1e-6;

/// `fit_direct` against the linked OpenCV's `fitEllipseDirect` on 4 × 200 random point sets:
/// full ellipses, arcs down to a quarter, noisy arcs, near-circles with many points.
///
/// OpenCV returns a float32 `RotatedRect`, so its semi-axes carry a relative rounding of about
/// 6e-8 and its angle (float32 degrees) about 2e-7 rad: 1e-6 is within reach of a float32
/// result. OpenCV 5 (the committed fixture of `tests/ellipse_reference.rs`, from opencv-python
/// 5.1) meets it on raw pixel coordinates. OpenCV 4.6 (Debian 12) does not: it solves on the
/// unscaled centred coordinates (fourth powers of a few hundred px, so its explicit 3×3
/// cofactor formulas cancel away most digits), and whenever |det M| ≤ 1e-10 — exact or nearly
/// exact points — it silently returns `fitEllipse`, a different estimator. So against an
/// older OpenCV the test asserts, for every set the two fits disagree on, that orifice's ellipse
/// is the better minimiser of the very objective `fitEllipseDirect` documents, and prints how
/// often and how far OpenCV was off.
#[test]
fn direct_fit_equals_opencv_fit_ellipse_direct() {
    let version = orifice::opencv_backend::opencv_version();
    let major: u32 = version
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .unwrap_or(0);
    let strict = major >= 5;
    let mut rng = Pcg64Mcg::seed_from_u64(20260611);
    let names = ["full", "arc ≥ ¼", "noisy arc", "near-circle"];
    let mut worst_overall = 0.0f64;
    eprintln!("OpenCV {version}: fit_direct vs fitEllipseDirect, 200 random sets per kind");
    for (kind, name) in names.iter().enumerate() {
        let (mut agree, mut fell_back) = (0, 0);
        let mut worst_agreeing = 0.0f64;
        let mut worst = 0.0f64;
        for i in 0..200 {
            let (_, pts, near_circle) = point_set(&mut rng, kind);
            let ours = fit_direct(&pts).unwrap();
            let cv = fit_points(&pts, OpencvFit::Direct).unwrap();
            let (a, c, t) = differences(&ours, &cv, near_circle);
            let d = a.max(c).max(t);
            worst = worst.max(d);
            if d <= REL_TOL {
                agree += 1;
                worst_agreeing = worst_agreeing.max(d);
                continue;
            }
            assert!(
                !strict,
                "{name} #{i}: differs from OpenCV {version} by {d:e}\n{ours:?}\n{cv:?}"
            );
            if cv == fit_points(&pts, OpencvFit::FitEllipse).unwrap() {
                fell_back += 1;
            }
            let (j_ours, j_cv) = (direct_objective(&ours, &pts), direct_objective(&cv, &pts));
            assert!(
                j_ours <= j_cv * (1.0 + 1e-9),
                "{name} #{i}: OpenCV's ellipse fits the objective better ({j_cv:e} < {j_ours:e})\n{ours:?}\n{cv:?}"
            );
        }
        worst_overall = worst_overall.max(worst);
        eprintln!(
            "  {name:12} agree to 1e-6: {agree:3}/200 (worst {worst_agreeing:.1e}); \
             OpenCV off: {:3} ({fell_back} of them its fitEllipse fallback), worst relative difference {worst:.2e}",
            200 - agree
        );
    }
    eprintln!("  worst relative difference overall: {worst_overall:.2e}");
}

fn config(backend: BackendKind) -> MeasureConfig {
    MeasureConfig {
        backend,
        ..Default::default()
    }
}

fn table_row(set: &str, backend: &str, s: &AccuracySummary) -> String {
    format!(
        "| {set:16} | {backend:6} | {:>2}/{:<2} | {:>2} | {:>8.3} % | {:>8.3} % | {:>8.3} % | {:>8.3} px |",
        s.measured,
        s.frames,
        s.review,
        s.median_abs_area_error_pct,
        s.p90_abs_area_error_pct,
        s.max_abs_area_error_pct,
        s.max_center_error_px
    )
}

const TABLE_HEAD: &str = "| frames           | backend | ok    | review | median \\|ΔA\\| | p90 \\|ΔA\\| | max \\|ΔA\\| | max centre error |\n| --- | --- | --- | --- | --- | --- | --- | --- |";

/// Median |area error| over every frame, a frame without a measurement counting as an
/// infinite error (so a backend cannot look better by giving up on the hard frames).
fn median_over_all(r: &AccuracyReport) -> f64 {
    let mut e: Vec<f64> = r
        .frames
        .iter()
        .map(|f| f.area_error_pct.map_or(f64::INFINITY, f64::abs))
        .collect();
    e.sort_by(f64::total_cmp);
    let n = e.len();
    if n % 2 == 1 {
        e[n / 2]
    } else {
        0.5 * (e[n / 2 - 1] + e[n / 2])
    }
}

/// Rust's median |area error| must not exceed OpenCV's; prints both rows.
fn compare(set: &str, rust: &AccuracyReport, opencv: &AccuracyReport) {
    eprintln!("{}", table_row(set, "rust", &rust.summary));
    eprintln!("{}", table_row(set, "opencv", &opencv.summary));
    // A `review` row is measured (its error counts in the medians), only not trusted.
    assert_eq!(
        rust.summary.measured + rust.summary.review,
        rust.summary.frames,
        "{set}: the Rust backend missed frames"
    );
    let (r, o) = (median_over_all(rust), median_over_all(opencv));
    assert!(
        r <= o,
        "{set}: Rust median |area error| {r:.3} % > OpenCV's {o:.3} %"
    );
}

/// Both backends measure the committed samples through `orifice measure`'s own code (files,
/// manifest scales, run record), and synthetic frames in memory; the pure-Rust backend is at
/// least as accurate on both the standard and the hard frames. `--nocapture` shows the table.
#[test]
fn the_rust_backend_is_at_least_as_accurate_as_opencv() {
    eprintln!("{TABLE_HEAD}");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for set in ["standard", "hard"] {
        let dir = repo.join("samples").join(set);
        let truth = orifice::export::read_measurements(&dir.join("truth.csv")).unwrap();
        let mut summaries = Vec::new();
        for backend in [BackendKind::Rust, BackendKind::Opencv] {
            let out = tempfile::tempdir().unwrap();
            let opts = orifice::commands::measure::MeasureOptions {
                inputs: vec![dir.clone()],
                manifest: Some(dir.join("manifest.csv")),
                out_dir: out.path().to_path_buf(),
                jobs: 2,
                config: config(backend),
                command_line: vec![],
                checkpoint_interval: orifice::commands::measure::DEFAULT_CHECKPOINT_INTERVAL,
                review: orifice::stats::ReviewRows::Exclude,
                decisions: None,
                overwrite: false,
                resume: false,
                stop: Default::default(),
                imagej_rois: None,
                manual_rois: None,
            };
            let report =
                orifice::commands::measure::run(&opts, &orifice::commands::measure::NoProgress)
                    .unwrap();
            let record: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&report.run_json_path).unwrap()).unwrap();
            assert_eq!(
                record["parameters"]["backend"],
                format!("{backend:?}").to_lowercase()
            );
            summaries.push(evaluate(&truth, &report.rows));
        }
        compare(&format!("samples/{set}"), &summaries[0], &summaries[1]);
    }
    for (set, hard) in [("synth standard", false), ("synth hard", true)] {
        let synth = SynthOptions {
            hard,
            ..Default::default()
        };
        let frames: Vec<_> = (0..12)
            .map(|i| orifice::synth::render_jpeg(7, i, &synth))
            .collect();
        let truth: Vec<_> = frames.iter().map(|(_, t)| t.to_measurement()).collect();
        let summary = |backend| {
            let cfg = config(backend);
            let measured: Vec<_> = frames
                .iter()
                .map(|(jpeg, t)| measure_synthetic_bytes(jpeg, t, &cfg))
                .collect();
            evaluate(&truth, &measured)
        };
        compare(
            set,
            &summary(BackendKind::Rust),
            &summary(BackendKind::Opencv),
        );
    }
}
