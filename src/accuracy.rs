//! Accuracy of measurements against ground truth (from `orifice synth` or hand-checked frames).

pub mod cracks;

use crate::measurement::{Measurement, Status};
use crate::stats::{percentile, PercentileRule};
use serde::Serialize;
use std::collections::HashMap;

/// One frame's errors.
#[derive(Debug, Clone, Serialize)]
pub struct FrameError {
    /// The frame.
    pub file: String,
    /// The measurement's status.
    pub status: Status,
    /// (measured − true) / true area, in per cent (px² areas, so no scale is needed), for
    /// every measured row (`ok` or `review`).
    pub area_error_pct: Option<f64>,
    /// The row's relative standard error of the area, in per cent.
    pub area_se_pct: Option<f64>,
    /// Distance between measured and true centres (px).
    pub center_error_px: Option<f64>,
    /// Whether the measurement carries quality flags.
    pub flagged: bool,
}

/// The summary over a set of frames.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracySummary {
    /// Frames with truth.
    pub frames: usize,
    /// Frames measured `ok`.
    pub measured: usize,
    /// Frames measured but put to `review`.
    pub review: usize,
    /// Frames reported `no_hole`.
    pub no_hole: usize,
    /// Frames with an `error` row, or missing from the measurements.
    pub errors: usize,
    /// Median |area error| over measured frames, `ok` and `review` (%).
    pub median_abs_area_error_pct: f64,
    /// 90th percentile of |area error| (%).
    pub p90_abs_area_error_pct: f64,
    /// Largest |area error| (%).
    pub max_abs_area_error_pct: f64,
    /// Largest centre error (px).
    pub max_center_error_px: f64,
    /// Fraction of all frames measured within 1 % of the true area.
    pub within_1pct: f64,
    /// Fraction of all frames measured within 2 %.
    pub within_2pct: f64,
    /// Fraction of all frames measured within 5 %.
    pub within_5pct: f64,
    /// Measured frames whose centre is more than 2 px off: the wrong object.
    pub wrong_object: usize,
    /// Frames off by more than 2 % in area that are `ok`: wrong numbers that would enter
    /// Table 3.
    pub ok_beyond_2pct: usize,
    /// Fraction of measured frames whose true area lies within ±1.96 standard errors of the
    /// measured one: about 0.95 when the standard errors are honest.
    pub coverage_1_96: f64,
    /// Median relative standard error of the area over measured frames (%).
    pub median_area_se_pct: f64,
}

/// Per-frame errors and their summary.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyReport {
    /// Every frame of the truth, in its order.
    pub frames: Vec<FrameError>,
    /// The summary.
    pub summary: AccuracySummary,
}

/// The fraction of measured frames whose true area lies within ±1.96 standard errors of the
/// measured one (NaN when none was measured).
pub fn coverage(frames: &[FrameError]) -> f64 {
    let judged: Vec<bool> = frames
        .iter()
        .filter_map(|f| Some(f.area_error_pct?.abs() <= 1.96 * f.area_se_pct?))
        .collect();
    judged.iter().filter(|&&c| c).count() as f64 / judged.len() as f64
}

/// Compare measurements with truth rows, matched by `file`.
pub fn evaluate(truth: &[Measurement], measured: &[Measurement]) -> AccuracyReport {
    let by_file: HashMap<&str, &Measurement> =
        measured.iter().map(|m| (m.file.as_str(), m)).collect();
    let frames: Vec<FrameError> = truth
        .iter()
        .map(|t| frame_error(t, by_file.get(t.file.as_str()).copied()))
        .collect();
    let summary = summarise(&frames);
    AccuracyReport { frames, summary }
}

/// One truth row's errors against its measurement (`None`: the frame is missing from the
/// measurements, which counts as an error). Only measured rows (`ok`, `review`) get errors.
fn frame_error(t: &Measurement, m: Option<&Measurement>) -> FrameError {
    let Some(m) = m else {
        return FrameError {
            file: t.file.clone(),
            status: Status::Error,
            area_error_pct: None,
            area_se_pct: None,
            center_error_px: None,
            flagged: false,
        };
    };
    let area = |r: &Measurement| Some(r.r1_px? * r.r2_px?);
    let measured = matches!(m.status, Status::Ok | Status::Review);
    let area_error_pct = match (area(m), area(t)) {
        (Some(a), Some(b)) if measured => Some(100.0 * (a - b) / b),
        _ => None,
    };
    let center_error_px = match (m.center_x_px, m.center_y_px, t.center_x_px, t.center_y_px) {
        (Some(a), Some(b), Some(c), Some(d)) if measured => Some((a - c).hypot(b - d)),
        _ => None,
    };
    FrameError {
        file: t.file.clone(),
        status: m.status,
        area_error_pct,
        area_se_pct: m.area_se_pct().filter(|_| measured),
        center_error_px,
        flagged: !m.flags.is_empty(),
    }
}

/// The summary of the frames' errors: counts by status, the spread of |area error|, the share
/// within each target, the frames that are wrong, and how honest the standard errors are.
fn summarise(frames: &[FrameError]) -> AccuracySummary {
    let n = frames.len();
    let mut abs: Vec<f64> = frames
        .iter()
        .filter_map(|f| f.area_error_pct.map(f64::abs))
        .collect();
    abs.sort_by(f64::total_cmp);
    let within = |lim: f64| {
        if n == 0 {
            0.0
        } else {
            abs.iter().filter(|&&e| e <= lim).count() as f64 / n as f64
        }
    };
    let count = |s: Status| frames.iter().filter(|f| f.status == s).count();
    AccuracySummary {
        frames: n,
        measured: count(Status::Ok),
        review: count(Status::Review),
        no_hole: count(Status::NoHole),
        errors: count(Status::Error),
        median_abs_area_error_pct: percentile(&abs, 0.5, PercentileRule::Linear),
        p90_abs_area_error_pct: percentile(&abs, 0.9, PercentileRule::Linear),
        max_abs_area_error_pct: abs.last().copied().unwrap_or(f64::NAN),
        max_center_error_px: frames
            .iter()
            .filter_map(|f| f.center_error_px)
            .fold(f64::NAN, f64::max),
        within_1pct: within(1.0),
        within_2pct: within(2.0),
        within_5pct: within(5.0),
        wrong_object: frames
            .iter()
            .filter(|f| f.center_error_px.is_some_and(|c| c > 2.0))
            .count(),
        ok_beyond_2pct: frames
            .iter()
            .filter(|f| f.status == Status::Ok && f.area_error_pct.is_some_and(|e| e.abs() > 2.0))
            .count(),
        coverage_1_96: coverage(frames),
        median_area_se_pct: {
            let se: Vec<f64> = frames.iter().filter_map(|f| f.area_se_pct).collect();
            percentile(&se, 0.5, PercentileRule::Linear)
        },
    }
}

impl AccuracySummary {
    /// A short table for people.
    pub fn to_text(&self, title: &str) -> String {
        format!(
            "{title}: {} frames, {} ok, {} review, {} no_hole, {} error\n\
             |area error| median {:.3} %  p90 {:.3} %  max {:.3} %\n\
             within 1 %: {:.0} %  within 2 %: {:.0} %  within 5 %: {:.0} %\n\
             {}  ok but off by > 2 %: {}\n\
             max centre error {:.3} px  wrong object {}\n",
            self.frames,
            self.measured,
            self.review,
            self.no_hole,
            self.errors,
            self.median_abs_area_error_pct,
            self.p90_abs_area_error_pct,
            self.max_abs_area_error_pct,
            100.0 * self.within_1pct,
            100.0 * self.within_2pct,
            100.0 * self.within_5pct,
            if self.median_area_se_pct.is_nan() {
                "no standard errors".to_string()
            } else {
                format!(
                    "area SE median {:.3} %  truth within ±1.96 SE: {:.0} %",
                    self.median_area_se_pct,
                    100.0 * self.coverage_1_96
                )
            },
            self.ok_beyond_2pct,
            self.max_center_error_px,
            self.wrong_object,
        )
    }
}

#[cfg(feature = "synth")]
/// Render synthetic frame `index` of set `seed`, decode its JPEG bytes as a file would be, and
/// measure it with the frame's true scale and velocity: (truth row, measured row).
pub fn measure_synthetic_frame(
    seed: u64,
    index: u32,
    synth: &crate::synth::SynthOptions,
    cfg: &crate::batch::MeasureConfig,
) -> (Measurement, Measurement) {
    let (jpeg, truth) = crate::synth::render_jpeg(seed, index, synth);
    (
        truth.to_measurement(),
        measure_synthetic_bytes(&jpeg, &truth, cfg),
    )
}

#[cfg(feature = "synth")]
/// Decode a synthetic frame's file bytes with `cfg`'s backend and measure it with the frame's
/// true scale and velocity, as `orifice measure` would with a manifest.
pub fn measure_synthetic_bytes(
    bytes: &[u8],
    truth: &crate::synth::Truth,
    cfg: &crate::batch::MeasureConfig,
) -> Measurement {
    let decoded = cfg
        .backend
        .backend()
        .map_err(|e| e.to_string())
        .and_then(|b| b.decode(bytes, cfg.max_pixels).map_err(|e| e.to_string()));
    match decoded {
        Ok(img) => {
            crate::batch::measure_image(
                &img,
                &truth.file,
                Some(truth.velocity_mm_s),
                Some(crate::calibrate::Scale::exact(truth.px_per_mm)),
                cfg,
            )
            .0
        }
        Err(e) => Measurement::error(&truth.file, Some(truth.velocity_mm_s), e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ellipse::Ellipse;

    fn row(file: &str, r1: f64, cx: f64, status: Status) -> Measurement {
        let mut m = Measurement::empty(file, None, status);
        if status == Status::Ok {
            m.set_ellipse(&Ellipse::new(cx, 50.0, r1, 50.0, 0.0), None);
        }
        m
    }

    #[test]
    fn errors_are_relative_areas_and_centre_distances() {
        let truth = vec![
            row("a", 100.0, 10.0, Status::Ok),
            row("b", 100.0, 10.0, Status::Ok),
            row("c", 100.0, 10.0, Status::Ok),
        ];
        let measured = vec![
            row("a", 101.0, 13.0, Status::Ok),
            row("b", 100.0, 10.0, Status::NoHole),
        ];
        let r = evaluate(&truth, &measured);
        assert!((r.frames[0].area_error_pct.unwrap() - 1.0).abs() < 1e-9);
        assert!((r.frames[0].center_error_px.unwrap() - 3.0).abs() < 1e-9);
        assert_eq!(r.summary.no_hole, 1);
        assert_eq!(r.summary.errors, 1, "a frame missing from the measurements");
        assert_eq!(r.summary.wrong_object, 1);
        assert!((r.summary.within_1pct - 1.0 / 3.0).abs() < 1e-9);
    }
}
