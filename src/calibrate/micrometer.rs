//! Stage-micrometer calibration: find a ruled scale anywhere in the frame,
//! locate every tick to sub-pixel precision and fit tick position against
//! tick index.
//!
//! Pipeline:
//! 1. 2-D FFT of the windowed image (power whitened by f^2): the strongest
//!    peaks in the allowed frequency annulus give candidate scale directions
//!    and coarse periods (and, per direction, the highest significant
//!    multiple of the peak frequency, in case the peak is the long ticks').
//! 2. For each candidate, complex demodulation at that spatial frequency gives
//!    a map of where the grating is; its largest connected region is the
//!    dense tick band. The band's direction is refined from the phase shift of
//!    the grating between the two halves of the band.
//! 3. A 1-D profile along the scale axis, averaged over the band (the ticks'
//!    length), is detrended by a long running median. Candidate periods are
//!    the periodogram peaks plus the halves, thirds, fifths and doubles of the
//!    strongest; each is tested by locating ticks on its comb: it passes if
//!    at least 75 % of the comb positions carry a tick, the ticks stand at
//!    least 3x above whatever lies half-way between them, and their
//!    positions are regular.
//!    The smallest passing period wins (P/2 fails "ticks present", 2P fails
//!    "nothing half-way"); a smaller period that nearly passes is an
//!    ambiguity error.
//! 4. Ticks are located by an iterated symmetric centroid on the profile
//!    detrended by a moving mean of exactly one period; position is fitted
//!    against tick index by least squares with MAD-based outlier rejection;
//!    index gaps are missing ticks. The slope and its standard error give
//!    px per division.
//! 5. Guards: every tick must be found in both the first and last third of
//!    the band (straight lines, not marks seen obliquely); the profile folded
//!    at the period, in thin slabs across and beside the band, must show no
//!    bumps at 1/2, 1/3, 1/5 of the period, and no slab may be as dark as the
//!    ticks without showing them (unresolved divisions whose long ticks were
//!    found).

use super::{norm_angle_180, CalibrationError, GreyF32, Polarity, TickMark};
use crate::imageops::bilinear;
use crate::labelling::{label, Connectivity};
use crate::stats::{median, running_upper_median, select_rank};
use rustfft::{num_complex::Complex, FftPlanner};

/// Options for [`measure_micrometer`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MicrometerOptions {
    /// Length of one division of the micrometer, in micrometres (default 10).
    pub division_um: f64,
    /// Smallest accepted tick spacing in pixels (default 4).
    pub min_px_per_division: f64,
    /// Largest accepted tick spacing in pixels (default 60).
    pub max_px_per_division: f64,
}

impl Default for MicrometerOptions {
    fn default() -> Self {
        Self {
            division_um: 10.0,
            min_px_per_division: 4.0,
            max_px_per_division: 60.0,
        }
    }
}

/// Result of [`measure_micrometer`].
#[derive(Debug, Clone, PartialEq)]
pub struct MicrometerResult {
    /// Tick spacing in pixels (slope of the position-vs-index fit).
    pub px_per_division: f64,
    /// Standard error of `px_per_division`.
    pub px_per_division_se: f64,
    /// Pixels per millimetre.
    pub px_per_mm: f64,
    /// Standard error of `px_per_mm`.
    pub px_per_mm_se: f64,
    /// Direction of the scale axis (perpendicular to the ticks), degrees in [0,180).
    pub angle_deg: f64,
    /// Ticks that entered the final fit.
    pub ticks_used: usize,
    /// Detected ticks rejected as outliers of the fit.
    pub ticks_rejected: usize,
    /// Index positions inside the scale's span where no tick was found.
    pub ticks_missing: usize,
    /// Every located tick (used or rejected), for an overlay.
    pub ticks: Vec<TickMark>,
    /// Dark ticks on a bright field, or bright on dark.
    pub polarity: Polarity,
}

const MIN_TICKS: usize = 8;

/// Once a scale is found, spectral peaks weaker than this share of the strongest cannot rival
/// it (they are its harmonics or clutter).
const RIVAL_PEAK_POWER: f64 = 0.15;
/// Spectral peaks within this angle (degrees) of an accepted scale are that scale.
const SAME_DIRECTION_DEG: f64 = 4.0;
/// Two results within this angle (degrees) and period ratio are one scale reached twice.
const SAME_SCALE_DEG: f64 = 3.0;
const SAME_SCALE_PERIOD: f64 = 0.03;
/// A second scale scoring above this share of the best makes the answer ambiguous.
const AMBIGUOUS_SCORE: f64 = 0.5;
/// The most spectral peaks tried.
const MAX_PEAKS: usize = 6;

/// Measure the tick spacing of a stage micrometer in `grey`.
///
/// # Errors
/// [`CalibrationError::BadImage`] for invalid options or an image too small;
/// [`CalibrationError::NoScale`] when no row of at least 8 regular ticks is found;
/// [`CalibrationError::Ambiguous`] when two scales, or a period and its sub-multiple, are about
/// equally plausible.
pub fn measure_micrometer(
    grey: &GreyF32,
    opts: &MicrometerOptions,
) -> Result<MicrometerResult, CalibrationError> {
    let (pmin, pmax) = period_range(grey, opts)?;
    let img = super::sanitized(grey);
    let mean = uniform_check(&img)?;
    let peaks = spectral_peaks(&img, mean as f32, pmin, pmax);
    if peaks.is_empty() {
        return Err(CalibrationError::NoScale {
            what: format!(
                "no periodic pattern with {pmin:.1}..{pmax:.1} px per division in the image"
            ),
        });
    }
    let mut results: Vec<(f64, MicrometerResult)> = Vec::new();
    let mut failures: Vec<String> = Vec::new();
    let mut ambiguous: Option<CalibrationError> = None;
    for pk in peaks.iter().take(MAX_PEAKS) {
        if !results.is_empty() && pk.power < RIVAL_PEAK_POWER * peaks[0].power {
            break;
        }
        // Skip directions already explained by an accepted result.
        if results
            .iter()
            .any(|(_, r)| angle_diff(r.angle_deg, pk.angle_deg) < SAME_DIRECTION_DEG)
        {
            continue;
        }
        match analyse_peak(&img, pk, pmin, pmax, opts) {
            Ok((score, r)) => results.push((score, r)),
            Err(e @ CalibrationError::Ambiguous { .. }) => {
                if ambiguous.is_none() {
                    ambiguous = Some(e);
                }
            }
            Err(e) => failures.push(e.to_string()),
        }
    }
    pick_result(results, failures, ambiguous, pmin, pmax)
}

/// The allowed tick spacing (px), checked along with the division and the image size.
fn period_range(grey: &GreyF32, opts: &MicrometerOptions) -> Result<(f64, f64), CalibrationError> {
    let (w, h) = grey.dimensions();
    if !(opts.division_um.is_finite() && opts.division_um > 0.0) {
        return Err(CalibrationError::BadImage(
            "division length must be a positive number of micrometres".into(),
        ));
    }
    // The floor of any period range: 2.5 px is 5 profile samples (STEP = 0.5 px) a period.
    let pmin = opts.min_px_per_division.max(2.5);
    let pmax = opts.max_px_per_division;
    if !(pmin.is_finite() && pmax.is_finite() && pmax > pmin) {
        return Err(CalibrationError::BadImage(format!(
            "invalid period range {}..{} px per division",
            opts.min_px_per_division, opts.max_px_per_division
        )));
    }
    if w < 16 || h < 16 {
        return Err(CalibrationError::BadImage(format!(
            "image {w}x{h} is too small to hold a micrometer scale"
        )));
    }
    Ok((pmin, pmax))
}

/// A standard deviation below this (grey, 0..1) is a uniform image: a tenth of an 8-bit grey
/// level, below any tick's contrast.
const UNIFORM_SD: f64 = 1e-4;

/// The image's mean, or an error if it is uniform.
fn uniform_check(img: &GreyF32) -> Result<f64, CalibrationError> {
    let data = img.as_raw();
    let n = data.len() as f64;
    let mean = data.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = data.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    if var.sqrt() < UNIFORM_SD {
        return Err(CalibrationError::NoScale {
            what: "the image is uniform: no micrometer ticks".into(),
        });
    }
    Ok(mean)
}

/// Analyse one spectral peak, retrying at the periods it may really stand for.
fn analyse_peak(
    img: &GreyF32,
    pk: &SpectralPeak,
    pmin: f64,
    pmax: f64,
    opts: &MicrometerOptions,
) -> Result<(f64, MicrometerResult), CalibrationError> {
    let mut res = analyse_candidate(img, pk, pmin, pmax, opts);
    // The strongest peak may be a sub-harmonic (long ticks every 5 or 10):
    // also locate the band with the highest multiple found.
    if (pk.alt_period / pk.period - 1.0).abs() > 0.1 {
        let alt = SpectralPeak {
            period: pk.alt_period,
            ..*pk
        };
        let res2 = analyse_candidate(img, &alt, pmin, pmax, opts);
        let better = match (&res, &res2) {
            (Ok((a, _)), Ok((b, _))) => b > a,
            (Err(_), Ok(_)) => true,
            _ => false,
        };
        if better {
            res = res2;
        }
    }
    // The strongest peak may be the second harmonic of the ticks, whose
    // demodulation breaks the band into pieces: try twice the period.
    if res.is_err() && 2.0 * pk.period <= pmax * 1.05 {
        let dbl = SpectralPeak {
            period: 2.0 * pk.period,
            alt_period: 2.0 * pk.period,
            ..*pk
        };
        let res2 = analyse_candidate(img, &dbl, pmin, pmax, opts);
        if res2.is_ok() {
            res = res2;
        }
    }
    // If the period found differs from the one the band was located
    // with, locate the band again at the period found.
    let refound = match &res {
        Ok((_, r)) if (r.px_per_division / pk.period - 1.0).abs() > 0.1 => Some(r.clone()),
        _ => None,
    };
    if let Some(r) = refound {
        let again = SpectralPeak {
            angle_deg: r.angle_deg,
            period: r.px_per_division,
            alt_period: r.px_per_division,
            power: pk.power,
        };
        let res2 = analyse_candidate(img, &again, pmin, pmax, opts);
        if matches!(&res2, Ok((_, r2)) if (r2.px_per_division / r.px_per_division - 1.0).abs() < 0.05)
        {
            res = res2;
        }
    }
    res
}

/// The best-scoring scale, once per scale; an error if none was found or two are about
/// equally plausible.
fn pick_result(
    mut results: Vec<(f64, MicrometerResult)>,
    failures: Vec<String>,
    ambiguous: Option<CalibrationError>,
    pmin: f64,
    pmax: f64,
) -> Result<MicrometerResult, CalibrationError> {
    results.sort_by(|a, b| b.0.total_cmp(&a.0));
    // The same scale reached from two spectral peaks counts once.
    let mut uniq: Vec<(f64, MicrometerResult)> = Vec::new();
    for (sc, r) in results {
        if !uniq.iter().any(|(_, u)| {
            angle_diff(u.angle_deg, r.angle_deg) < SAME_SCALE_DEG
                && (u.px_per_division / r.px_per_division - 1.0).abs() < SAME_SCALE_PERIOD
        }) {
            uniq.push((sc, r));
        }
    }
    let mut results = uniq;
    if results.is_empty() {
        if let Some(e) = ambiguous {
            return Err(e);
        }
        return Err(CalibrationError::NoScale {
            what: format!(
                "no micrometer scale (a row of at least {MIN_TICKS} equally spaced ticks, \
                 {pmin:.1}..{pmax:.1} px apart) was found{}",
                failures
                    .first()
                    .map(|f| format!(" ({f})"))
                    .unwrap_or_default()
            ),
        });
    }
    if results.len() >= 2 && results[1].0 > AMBIGUOUS_SCORE * results[0].0 {
        return Err(CalibrationError::Ambiguous {
            reason: "two different periodic scales are equally plausible".into(),
            candidates: results.iter().take(3).map(|(_, r)| describe(r)).collect(),
        });
    }
    Ok(results.swap_remove(0).1)
}

fn describe(r: &MicrometerResult) -> String {
    format!(
        "{:.3} px/division at {:.1} deg ({} ticks)",
        r.px_per_division, r.angle_deg, r.ticks_used
    )
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(180.0);
    d.min(180.0 - d)
}

#[derive(Debug, Clone, Copy)]
struct SpectralPeak {
    angle_deg: f64,
    period: f64,
    /// Highest-frequency significant multiple of `1/period` along the same
    /// direction (equal to `period` if none).
    alt_period: f64,
    power: f64,
}

/// The most spectral peaks kept, one per direction.
const MAX_DIRECTIONS: usize = 6;
/// Peaks weaker than this share of the strongest are noise or clutter.
const MIN_PEAK_POWER: f64 = 0.02;
/// A harmonic of a direction's peak counts if at least this share of its power...
const MIN_HARMONIC_POWER: f64 = 0.03;
/// ... within this angle (degrees) of it, and within this relative distance of an integer
/// multiple of its frequency.
const HARMONIC_DEG: f64 = 3.0;
const HARMONIC_TOLERANCE: f64 = 0.06;

/// The 2-D power spectrum of a Hann-windowed image, stored transposed (index [x·h + y]).
struct PowerSpectrum {
    t: Vec<Complex<f32>>,
    w: usize,
    h: usize,
}

impl PowerSpectrum {
    fn new(img: &GreyF32, mean: f32) -> PowerSpectrum {
        let (w, h) = img.dimensions();
        let (w, h) = (w as usize, h as usize);
        let data = img.as_raw();
        let mut buf: Vec<Complex<f32>> = Vec::with_capacity(w * h);
        let hann = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|i| {
                    0.5 - 0.5 * (2.0 * std::f32::consts::PI * (i as f32 + 0.5) / n as f32).cos()
                })
                .collect()
        };
        let (hx, hy) = (hann(w), hann(h));
        for y in 0..h {
            for x in 0..w {
                buf.push(Complex::new((data[y * w + x] - mean) * hx[x] * hy[y], 0.0));
            }
        }
        let mut planner = FftPlanner::<f32>::new();
        let fr = planner.plan_fft_forward(w);
        for row in buf.chunks_exact_mut(w) {
            fr.process(row);
        }
        // Columns: transpose, transform, keep transposed.
        let mut t = vec![Complex::new(0.0f32, 0.0); w * h];
        for y in 0..h {
            for x in 0..w {
                t[x * h + y] = buf[y * w + x];
            }
        }
        drop(buf);
        let fc = planner.plan_fft_forward(h);
        for col in t.chunks_exact_mut(h) {
            fc.process(col);
        }
        PowerSpectrum { t, w, h }
    }

    /// Power at frequency (kx, ky), periodic in both.
    fn at(&self, kx: i64, ky: i64) -> f64 {
        let x = kx.rem_euclid(self.w as i64) as usize;
        let y = ky.rem_euclid(self.h as i64) as usize;
        self.t[x * self.h + y].norm_sqr() as f64
    }

    fn is_local_max(&self, kx: i64, ky: i64, p0: f64) -> bool {
        for dy in -1..=1 {
            for dx in -1..=1 {
                if (dx != 0 || dy != 0) && self.at(kx + dx, ky + dy) > p0 {
                    return false;
                }
            }
        }
        true
    }

    /// Local maxima in the annulus of frequencies 1/pmax..1/pmin (±5 %), over the half-plane,
    /// with parabolic sub-bin refinement.
    fn local_maxima(&self, pmin: f64, pmax: f64) -> Vec<SpectralPeak> {
        let (w, h) = (self.w, self.h);
        let fmin = 1.0 / pmax;
        let fmax = 1.0 / pmin;
        let mut cands: Vec<SpectralPeak> = Vec::new();
        let kxmax = (w / 2) as i64;
        let kymax = (h / 2) as i64;
        for ky in 0..=kymax {
            for kx in -kxmax + 1..=kxmax {
                if ky == 0 && kx <= 0 {
                    continue;
                }
                let fx = kx as f64 / w as f64;
                let fy = ky as f64 / h as f64;
                let r = (fx * fx + fy * fy).sqrt();
                if r < fmin * 0.95 || r > fmax * 1.05 {
                    continue;
                }
                let p0 = self.at(kx, ky);
                if p0 <= 0.0 || !self.is_local_max(kx, ky, p0) {
                    continue;
                }
                let ox = parabolic_offset(self.at(kx - 1, ky), p0, self.at(kx + 1, ky));
                let oy = parabolic_offset(self.at(kx, ky - 1), p0, self.at(kx, ky + 1));
                let fx = (kx as f64 + ox) / w as f64;
                let fy = (ky as f64 + oy) / h as f64;
                let r = (fx * fx + fy * fy).sqrt();
                if r <= 0.0 {
                    continue;
                }
                cands.push(SpectralPeak {
                    angle_deg: norm_angle_180(fy.atan2(fx).to_degrees()),
                    period: 1.0 / r,
                    alt_period: 1.0 / r,
                    // Whitened (x f^2): edges of large objects have 1/f^2 spectra.
                    power: p0 * r * r,
                });
            }
        }
        cands
    }
}

/// Offset (bins, within ±0.5) of the vertex of the parabola through three samples around a
/// maximum `c`; 0 if they do not curve down.
fn parabolic_offset(m: f64, c: f64, p: f64) -> f64 {
    let d = m - 2.0 * c + p;
    if d < 0.0 {
        (0.5 * (m - p) / d).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// Strongest local maxima of the power spectrum in the annulus of allowed
/// periods, one per direction (harmonics along the same direction merged).
fn spectral_peaks(img: &GreyF32, mean: f32, pmin: f64, pmax: f64) -> Vec<SpectralPeak> {
    let mut cands = PowerSpectrum::new(img, mean).local_maxima(pmin, pmax);
    cands.sort_by(|a, b| b.power.total_cmp(&a.power));
    let mut out = strongest_per_direction(&cands);
    set_alt_periods(&mut out, &cands);
    out
}

/// The strongest peak of each direction (`cands` by falling power), at most
/// [`MAX_DIRECTIONS`], none weaker than [`MIN_PEAK_POWER`] of the first.
fn strongest_per_direction(cands: &[SpectralPeak]) -> Vec<SpectralPeak> {
    let mut out: Vec<SpectralPeak> = Vec::new();
    for c in cands.iter().copied() {
        if out.len() >= MAX_DIRECTIONS {
            break;
        }
        if out
            .first()
            .is_some_and(|first| c.power < MIN_PEAK_POWER * first.power)
        {
            break;
        }
        if out
            .iter()
            .any(|o| angle_diff(o.angle_deg, c.angle_deg) < SAME_DIRECTION_DEG)
        {
            continue;
        }
        out.push(c);
    }
    out
}

/// The strongest peak of a direction may be a sub-harmonic (long ticks every 5 or 10
/// divisions): give each the highest-frequency significant multiple of it (2× to 12×), which
/// exists only where the ticks are dense.
fn set_alt_periods(out: &mut [SpectralPeak], cands: &[SpectralPeak]) {
    for o in out.iter_mut() {
        let f0 = 1.0 / o.period;
        let mut best_f = f0;
        for c in cands {
            if c.power < MIN_HARMONIC_POWER * o.power
                || angle_diff(c.angle_deg, o.angle_deg) > HARMONIC_DEG
            {
                continue;
            }
            let f = 1.0 / c.period;
            let r = f / f0;
            let n = r.round();
            if (2.0..=12.0).contains(&n) && (r / n - 1.0).abs() < HARMONIC_TOLERANCE && f > best_f {
                best_f = f;
            }
        }
        o.alt_period = 1.0 / best_f;
    }
}

/// Separable box mean with radius `r` (window 2r+1), edges renormalised.
fn box_mean(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let mut tmp = Vec::with_capacity(w * h);
    let mut acc = vec![0f64; w + 1];
    for row in src.chunks_exact(w).take(h) {
        for x in 0..w {
            acc[x + 1] = acc[x] + row[x] as f64;
        }
        box_mean_row(&acc, r, &mut tmp);
    }
    // Down the columns a strip at a time, reading rows: each column gets the same prefix sums
    // in the same order as one column at a time, without a cache miss per pixel.
    const STRIP: usize = 64;
    let mut out = vec![0f32; w * h];
    let mut col_acc = vec![0f64; (h + 1) * STRIP];
    for x0 in (0..w).step_by(STRIP) {
        let n = STRIP.min(w - x0);
        col_acc[..n].fill(0.0);
        for y in 0..h {
            let src_row = &tmp[y * w + x0..y * w + x0 + n];
            let (done, next) = col_acc.split_at_mut((y + 1) * STRIP);
            let prev = &done[y * STRIP..y * STRIP + n];
            for ((s, &p), &v) in next[..n].iter_mut().zip(prev).zip(src_row) {
                *s = p + v as f64;
            }
        }
        for y in 0..h {
            let a = y.saturating_sub(r);
            let b = (y + r + 1).min(h);
            let count = (b - a) as f64;
            let out_row = &mut out[y * w + x0..y * w + x0 + n];
            let above = &col_acc[a * STRIP..a * STRIP + n];
            let below = &col_acc[b * STRIP..b * STRIP + n];
            for ((o, &hi), &lo) in out_row.iter_mut().zip(below).zip(above) {
                *o = ((hi - lo) / count) as f32;
            }
        }
    }
    out
}

/// One row of the box mean from the row's prefix sums `acc` (`acc[x]` the sum of its first `x`
/// pixels), appended to `out`. Away from the ends every window holds 2r + 1 pixels, so only
/// the ends need their windows clipped; the quotients are the same either way.
fn box_mean_row(acc: &[f64], r: usize, out: &mut Vec<f32>) {
    let w = acc.len() - 1;
    let clipped = |x: usize| {
        let a = x.saturating_sub(r);
        let b = (x + r + 1).min(w);
        ((acc[b] - acc[a]) / (b - a) as f64) as f32
    };
    let full = 2 * r + 1;
    let interior = if w >= full { r..w - r } else { w..w };
    out.extend((0..interior.start).map(clipped));
    if w >= full {
        let n = full as f64;
        out.extend(
            acc[full..]
                .iter()
                .zip(&acc[..=w - full])
                .map(|(&hi, &lo)| ((hi - lo) / n) as f32),
        );
    }
    out.extend((interior.end..w).map(clipped));
}

/// Geometry of the tick band in the rotated frame.
struct Band {
    origin: (f64, f64),
    angle_deg: f64,
    u0: f64,
    u1: f64,
    v0: f64,
    v1: f64,
}

impl Band {
    fn axes(&self) -> ((f64, f64), (f64, f64)) {
        let t = self.angle_deg.to_radians();
        ((t.cos(), t.sin()), (-t.sin(), t.cos()))
    }
    fn to_xy(&self, u: f64, v: f64) -> (f64, f64) {
        let (a, b) = self.axes();
        (
            self.origin.0 + u * a.0 + v * b.0,
            self.origin.1 + u * a.1 + v * b.1,
        )
    }
}

/// The grating region is where the demodulated magnitude exceeds this share of its top (the
/// 99.95th percentile of a subsample, robust to a few hot pixels).
const BAND_THRESHOLD: f32 = 0.4;

/// Magnitude of the grating of direction/period `pk` at each pixel, by complex demodulation:
/// the image minus its local mean over ±1 period, times e^(−2πi f·x), box-averaged over
/// ±1.5 periods. Returns the magnitudes and that averaging radius (px).
fn demodulate(img: &GreyF32, pk: &SpectralPeak) -> (Vec<f32>, usize) {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let data = img.as_raw();
    let p = pk.period;
    let r_hp = (p.round() as usize).max(2);
    let local = box_mean(data, w, h, r_hp);
    let t = pk.angle_deg.to_radians();
    let (fx, fy) = (t.cos() / p, t.sin() / p);
    // The phase 2π(fx·x + fy·y) is a sum of a column's and a row's, so its sine and cosine come
    // from w + h of them by the angle-sum formulas instead of one sincos per pixel (a third of
    // the calibration's time); in f64, the products round to the same f32 but for a last bit.
    let tau = 2.0 * std::f64::consts::PI;
    let columns: Vec<(f64, f64)> = (0..w).map(|x| (tau * fx * x as f64).sin_cos()).collect();
    let mut c = Vec::with_capacity(w * h);
    let mut s = Vec::with_capacity(w * h);
    for (y, (row, local_row)) in data.chunks_exact(w).zip(local.chunks_exact(w)).enumerate() {
        let (sin_y, cos_y) = (tau * fy * y as f64).sin_cos();
        for ((&v, &m), &(sin_x, cos_x)) in row.iter().zip(local_row).zip(&columns) {
            let v = v - m;
            c.push(v * (cos_x * cos_y - sin_x * sin_y) as f32);
            s.push(v * (sin_x * cos_y + cos_x * sin_y) as f32);
        }
    }
    drop(local);
    let rb = ((1.5 * p).round() as usize).max(2);
    let c = box_mean(&c, w, h, rb);
    let s = box_mean(&s, w, h, rb);
    let mag = c
        .iter()
        .zip(&s)
        .map(|(a, b)| (a * a + b * b).sqrt())
        .collect();
    (mag, rb)
}

/// The 8-connected component of `mag > thr` with the largest summed magnitude (the first in
/// raster order among equals): its pixel indices, in raster order.
fn heaviest_component(mag: &[f32], w: usize, h: usize, thr: f32) -> Option<Vec<usize>> {
    let mask: Vec<u8> = mag.iter().map(|&m| if m > thr { 255 } else { 0 }).collect();
    let lab = label(&mask, w, h, Connectivity::Eight);
    let mut mass = vec![0.0f64; lab.count as usize + 1];
    for r in &lab.runs {
        let row = r.y as usize * w;
        mass[r.label as usize] += mag[row + r.x0 as usize..row + r.x1 as usize]
            .iter()
            .map(|&m| f64::from(m))
            .sum::<f64>();
    }
    let mut best: Option<(f64, u32)> = None;
    for l in 1..=lab.count {
        if best.is_none_or(|(m, _)| mass[l as usize] > m) {
            best = Some((mass[l as usize], l));
        }
    }
    best.map(|(_, l)| lab.pixels_of(l).collect())
}

/// The rows of a histogram over v around its peak that hold at least half the peak's count:
/// the dense band (the long ticks stick out of it on one side). Returns (lo, hi) bins.
fn half_height_run(hist: &[usize]) -> Option<(usize, usize)> {
    let (imax, &hmax) = hist.iter().enumerate().max_by_key(|(_, c)| **c)?;
    let mut lo = imax;
    while lo > 0 && hist[lo - 1] * 2 >= hmax {
        lo -= 1;
    }
    let mut hi = imax;
    while hi + 1 < hist.len() && hist[hi + 1] * 2 >= hmax {
        hi += 1;
    }
    Some((lo, hi))
}

/// The band of the region `members` in the frame of `pk`'s direction: its extent along the
/// scale (plus a period each way) and its dense rows across it, shrunk by the demodulation's
/// blur `rb` (or to its middle half where that would leave too little).
fn band_of(members: &[usize], w: usize, pk: &SpectralPeak, rb: usize) -> Option<Band> {
    let t = pk.angle_deg.to_radians();
    let (ux, uy) = (t.cos(), t.sin());
    let (vx, vy) = (-t.sin(), t.cos());
    let m = members.len() as f64;
    let cx = members.iter().map(|&i| (i % w) as f64).sum::<f64>() / m;
    let cy = members.iter().map(|&i| (i / w) as f64).sum::<f64>() / m;
    let uv = |i: usize| {
        let dx = (i % w) as f64 - cx;
        let dy = (i / w) as f64 - cy;
        (dx * ux + dy * uy, dx * vx + dy * vy)
    };
    let mut umin = f64::MAX;
    let mut umax = f64::MIN;
    let mut vmin = f64::MAX;
    let mut vmax = f64::MIN;
    for &i in members {
        let (u, v) = uv(i);
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let nb = ((vmax - vmin).ceil() as usize + 1).max(1);
    let mut hist = vec![0usize; nb];
    for &i in members {
        let (_, v) = uv(i);
        hist[((v - vmin) as usize).min(nb - 1)] += 1;
    }
    let (lo, hi) = half_height_run(&hist)?;
    let mut v0 = vmin + lo as f64;
    let mut v1 = vmin + hi as f64 + 1.0;
    let shrink = rb as f64 * 0.8;
    if v1 - v0 > 2.0 * shrink + 4.0 {
        v0 += shrink;
        v1 -= shrink;
    } else {
        let c = 0.5 * (v0 + v1);
        let half = (0.25 * (v1 - v0)).max(1.5);
        v0 = c - half;
        v1 = c + half;
    }
    Some(Band {
        origin: (cx, cy),
        angle_deg: pk.angle_deg,
        u0: umin - pk.period,
        u1: umax + pk.period,
        v0,
        v1,
    })
}

/// Locate the grating of direction/period `pk` with complex demodulation.
fn locate_band(img: &GreyF32, pk: &SpectralPeak) -> Option<Band> {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let (mag, rb) = demodulate(img, pk);
    let mut sample: Vec<f32> = mag.iter().copied().step_by(7).collect();
    let k = sample.len().checked_sub(1 + sample.len() / 2000)?;
    let top = select_rank(&mut sample, k);
    if top <= 0.0 {
        return None;
    }
    let members = heaviest_component(&mag, w, h, BAND_THRESHOLD * top)?;
    band_of(&members, w, pk, rb)
}

const STEP: f64 = 0.5;

/// Profile along u (step [`STEP`]) averaged over v in `[va, vb)`.
/// Returns (u positions, values) only where most of the band is inside the image.
fn profile(img: &GreyF32, band: &Band, va: f64, vb: f64) -> (Vec<f64>, Vec<f64>) {
    let (w, h) = img.dimensions();
    let (a, b) = band.axes();
    let nv = ((vb - va).round() as usize).max(1);
    let dv = (vb - va) / nv as f64;
    let nu = ((band.u1 - band.u0) / STEP).ceil().max(1.0) as usize;
    let mut us = Vec::with_capacity(nu);
    let mut vals = Vec::with_capacity(nu);
    for k in 0..nu {
        let u = band.u0 + k as f64 * STEP;
        let mut sum = 0.0;
        let mut cnt = 0usize;
        for j in 0..nv {
            let v = va + (j as f64 + 0.5) * dv;
            let x = band.origin.0 + u * a.0 + v * b.0;
            let y = band.origin.1 + u * a.1 + v * b.1;
            if x < 0.0 || y < 0.0 || x > (w - 1) as f64 || y > (h - 1) as f64 {
                continue;
            }
            sum += bilinear(img, x, y) as f64;
            cnt += 1;
        }
        if cnt * 10 >= nv * 7 && cnt > 0 {
            us.push(u);
            vals.push(sum / cnt as f64);
        } else if !us.is_empty() && vals.len() > 4 {
            // Stop at the first gap after valid data (keep one contiguous run).
            break;
        }
    }
    (us, vals)
}

/// Complex Fourier component of (u, s) at period p, Hann-windowed.
/// `us` must be uniformly spaced (as produced by [`profile`]).
fn component(us: &[f64], s: &[f64], p: f64) -> Complex<f64> {
    let n = s.len();
    if n < 2 || us.len() != n {
        return Complex::new(0.0, 0.0);
    }
    let tau = 2.0 * std::f64::consts::PI;
    let du = (us[n - 1] - us[0]) / (n - 1) as f64;
    let ph0 = -tau * us[0] / p;
    let step = Complex::from_polar(1.0, -tau * du / p);
    let wstep = Complex::from_polar(1.0, tau / (n - 1) as f64);
    let mut rot = Complex::from_polar(1.0, ph0);
    let mut wrot = Complex::new(1.0, 0.0);
    let mut z = Complex::new(0.0, 0.0);
    for (k, &v) in s.iter().enumerate() {
        if k % 128 == 0 {
            rot = Complex::from_polar(1.0, ph0 - tau * k as f64 * du / p);
            wrot = Complex::from_polar(1.0, tau * k as f64 / (n - 1) as f64);
        }
        let wgt = 0.5 - 0.5 * wrot.re;
        z += rot * (v * wgt);
        rot *= step;
        wrot *= wstep;
    }
    z
}

/// `x - moving mean over a window of length p` (fractional window edges).
fn detrend(x: &[f64], p: f64) -> Vec<f64> {
    let n = x.len();
    let mut cum = vec![0.0; n + 1];
    for i in 0..n {
        cum[i + 1] = cum[i] + x[i];
    }
    // cum as a function of continuous sample coordinate t (sample i covers [i, i+1)).
    let c_at = |t: f64| -> f64 {
        let t = t.clamp(0.0, n as f64);
        let i = (t.floor() as usize).min(n.saturating_sub(1));
        let f = t - i as f64;
        cum[i] + f * (cum[i + 1] - cum[i])
    };
    let half = 0.5 * p / STEP;
    (0..n)
        .map(|i| {
            let c = i as f64 + 0.5;
            let a = (c - half).max(0.0);
            let b = (c + half).min(n as f64);
            let m = if b > a {
                (c_at(b) - c_at(a)) / (b - a)
            } else {
                x[i]
            };
            x[i] - m
        })
        .collect()
}

/// Fine search of the periodogram around `p0` (relative half-range `rel`).
fn refine_period(us: &[f64], s: &[f64], p0: f64, rel: f64) -> f64 {
    let steps = 48;
    let mut best = (p0, 0.0);
    for k in 0..=steps {
        let p = p0 * (1.0 - rel + 2.0 * rel * k as f64 / steps as f64);
        let m = component(us, s, p).norm();
        if m > best.1 {
            best = (p, m);
        }
    }
    // Golden-section polish in the bracketing interval.
    let d = p0 * 2.0 * rel / steps as f64;
    let (mut a, mut b) = (best.0 - d, best.0 + d);
    let g = 0.618_033_988_75;
    for _ in 0..24 {
        let c = b - g * (b - a);
        let e = a + g * (b - a);
        if component(us, s, c).norm() > component(us, s, e).norm() {
            b = e;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[derive(Debug, Clone)]
struct CombTick {
    index: i64,
    u: f64,
    amp: f64,
    found: bool,
    used: bool,
}

#[derive(Debug, Clone)]
struct CombFit {
    ticks: Vec<CombTick>,
    intercept: f64,
    slope: f64,
    slope_se: f64,
    resid_sd: f64,
    used: usize,
    rejected: usize,
    missing: usize,
}

/// Amplitude and sub-pixel centre of a peak of `s` near `c` (u units).
fn peak_near(us: &[f64], s: &[f64], c: f64, p: f64) -> Option<(f64, f64)> {
    let n = s.len();
    let u0 = us[0];
    let idx = |u: f64| (u - u0) / STEP;
    let lo = idx(c - 0.3 * p).ceil().max(0.0) as usize;
    let hi = (idx(c + 0.3 * p).floor() as usize).min(n - 1);
    if hi < lo + 2 {
        return None;
    }
    let (mut im, mut vm) = (lo, f64::MIN);
    for (i, &v) in s.iter().enumerate().take(hi + 1).skip(lo) {
        if v > vm {
            vm = v;
            im = i;
        }
    }
    if im == lo || im == hi {
        return None;
    }
    let blo = idx(c - 0.5 * p).ceil().max(0.0) as usize;
    let bhi = (idx(c + 0.5 * p).floor() as usize).min(n - 1);
    let base = s[blo..=bhi].iter().copied().fold(f64::MAX, f64::min);
    let amp = vm - base;
    if amp.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Linear interpolation of s at continuous u.
    let at = |u: f64| -> f64 {
        let t = idx(u).clamp(0.0, (n - 1) as f64);
        let i = (t.floor() as usize).min(n - 2);
        let f = t - i as f64;
        s[i] * (1.0 - f) + s[i + 1] * f
    };
    let hw = (0.3 * p).max(1.2);
    let mut cu = us[im];
    let sub = (hw / 40.0).clamp(0.02, 0.1);
    let m = (hw / sub).ceil() as i64;
    for _ in 0..40 {
        let mut sw = 0.0;
        let mut swu = 0.0;
        for k in -m..=m {
            let t = k as f64 * sub;
            let wv = (at(cu + t) - base).max(0.0);
            sw += wv;
            swu += wv * t;
        }
        if sw <= 0.0 {
            return None;
        }
        let d = swu / sw;
        cu += 1.6 * d;
        if (cu - c).abs() > 0.45 * p {
            return None;
        }
        if d.abs() < 1e-5 {
            break;
        }
    }
    Some((cu, amp))
}

/// A tick counts if its amplitude is at least this share of the median of the taller half of
/// the ticks found: low enough to keep short ticks beside long ones, high enough to drop the
/// faint peaks that noise gives at empty positions.
const MIN_TICK_AMPLITUDE: f64 = 0.35;
/// Outliers of the position fit are beyond 4 robust SDs, but never closer than 0.02 px nor
/// farther than 0.3 of a period.
const OUTLIER_SDS: f64 = 4.0;
const MIN_OUTLIER_PX: f64 = 0.02;
const MAX_OUTLIER_PER_PERIOD: f64 = 0.3;

/// A tick (or its absence) at each comb position `phase + k·p` inside the profile.
fn locate_comb(us: &[f64], s: &[f64], p: f64, phase: f64) -> Option<Vec<CombTick>> {
    let ua = *us.first()?;
    let ub = *us.last()?;
    let k0 = ((ua + 0.5 * p - phase) / p).ceil() as i64;
    let k1 = ((ub - 0.5 * p - phase) / p).floor() as i64;
    if k1 < k0 + 2 {
        return None;
    }
    let ticks = (k0..=k1)
        .map(|k| {
            let c = phase + k as f64 * p;
            match peak_near(us, s, c, p) {
                Some((u, amp)) => CombTick {
                    index: k,
                    u,
                    amp,
                    found: true,
                    used: false,
                },
                None => CombTick {
                    index: k,
                    u: c,
                    amp: 0.0,
                    found: false,
                    used: false,
                },
            }
        })
        .collect();
    Some(ticks)
}

/// Fit position against index, dropping outliers (and taking back inliers) until the set of
/// used ticks no longer changes, at most 8 rounds; ticks below `thr` are never used.
fn fit_without_outliers(ticks: &mut [CombTick], thr: f64, p: f64) -> Option<(f64, f64, f64, f64)> {
    let mut fit = (0.0, p, 0.0, 0.0);
    for _ in 0..8 {
        fit = lsq(ticks)?;
        let (a, b, _, _) = fit;
        let res: Vec<f64> = ticks
            .iter()
            .filter(|t| t.used)
            .map(|t| (t.u - a - b * t.index as f64).abs())
            .collect();
        let mad = median(&res) * 1.4826;
        let lim = (OUTLIER_SDS * mad)
            .max(MIN_OUTLIER_PX)
            .min(MAX_OUTLIER_PER_PERIOD * p);
        let mut changed = false;
        for t in ticks.iter_mut().filter(|t| t.found) {
            let r = (t.u - a - b * t.index as f64).abs();
            let keep = t.amp >= thr && r <= lim;
            if keep != t.used {
                t.used = keep;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    Some(fit)
}

/// Locate ticks on the comb `phase + k*p` and fit position vs index.
fn comb_fit(us: &[f64], s: &[f64], p: f64, phase: f64) -> Option<CombFit> {
    let mut ticks = locate_comb(us, s, p, phase)?;
    let mut amps: Vec<f64> = ticks.iter().filter(|t| t.found).map(|t| t.amp).collect();
    if amps.len() < 3 {
        return None;
    }
    amps.sort_by(|a, b| b.total_cmp(a));
    let top = amps.len().div_ceil(2);
    let thr = MIN_TICK_AMPLITUDE * median(&amps[..top]);
    for t in ticks.iter_mut() {
        t.used = t.found && t.amp >= thr;
    }
    let (a, b, se, sd) = fit_without_outliers(&mut ticks, thr, p)?;
    let used = ticks.iter().filter(|t| t.used).count();
    let found = ticks.iter().filter(|t| t.found && t.amp >= thr).count();
    let first = ticks.iter().position(|t| t.used)?;
    let last = ticks.iter().rposition(|t| t.used)?;
    let missing = ticks[first..=last]
        .iter()
        .filter(|t| !t.found || t.amp < thr)
        .count();
    Some(CombFit {
        intercept: a,
        slope: b,
        slope_se: se,
        resid_sd: sd,
        used,
        rejected: found - used,
        missing,
        ticks,
    })
}
/// Least squares u = a + b*index over used ticks: (a, b, se(b), residual sd).
fn lsq(ticks: &[CombTick]) -> Option<(f64, f64, f64, f64)> {
    let pts: Vec<(f64, f64)> = ticks
        .iter()
        .filter(|t| t.used)
        .map(|t| (t.index as f64, t.u))
        .collect();
    let n = pts.len();
    if n < 3 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n as f64;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    let a = my - b * mx;
    let ss: f64 = pts.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let sd = (ss / (n as f64 - 2.0)).sqrt();
    Some((a, b, sd / sxx.sqrt(), sd))
}

/// One slab's profile folded at the period.
struct Slab {
    /// Mean signed level (ticks positive).
    level: f64,
    /// Height of the fold at phase 0 (the ticks) above its median.
    main: f64,
    /// Inside the band or next to it (not in the outer rings).
    near: bool,
    fold: Vec<f64>,
    /// Noise of the fold, from its point-to-point differences.
    noise: f64,
}

/// A slab beside the band more than this share of the ticks' contrast darker (brighter)
/// than the band, with ticks below [`HIDDEN_MAX_MAIN`] of theirs, hides unresolved divisions.
const HIDDEN_EXCESS: f64 = 0.25;
const HIDDEN_MAX_MAIN: f64 = 0.3;
/// Bumps count in slabs whose ticks show at least this share of the band's contrast...
const MIN_SLAB_MAIN: f64 = 0.3;
/// ... when higher than this share of the ticks and 4 noise SDs.
const MIN_BUMP_RATIO: f64 = 0.1;
const MIN_BUMP_NOISE_SDS: f64 = 4.0;

/// (va, vb, near) of the slabs folded: thin slabs inside the band first, then four rings on
/// each side of it, the first two near.
fn fold_slabs(band: &Band) -> Vec<(f64, f64, bool)> {
    let bh = band.v1 - band.v0;
    let hgt = bh.max(3.0);
    let mut slabs: Vec<(f64, f64, bool)> = Vec::new();
    let ninner = ((bh / 4.0).round() as usize).clamp(1, 8);
    for k in 0..ninner {
        let a = band.v0 + bh * k as f64 / ninner as f64;
        slabs.push((a, a + bh / ninner as f64, true));
    }
    for k in 1..=4 {
        let k = k as f64;
        let near = k <= 2.0;
        slabs.push((band.v0 - k * hgt, band.v0 - (k - 1.0) * hgt, near));
        slabs.push((band.v1 + (k - 1.0) * hgt, band.v1 + k * hgt, near));
    }
    slabs
}

/// The highest value of a circular fold within ±`r` bins of phase `ph` (0..1).
fn fold_peak(f: &[f64], ph: f64, r: f64) -> f64 {
    let nb = f.len();
    let c = ph * nb as f64;
    let mut m = f64::MIN;
    let mut j = (c - r).floor() as i64;
    while j as f64 <= c + r {
        m = m.max(f[j.rem_euclid(nb as i64) as usize]);
        j += 1;
    }
    m
}

/// The profile of the slab v in [va, vb) folded at the fit's period into `nb` phase bins;
/// `None` if the slab is shorter than 4 periods or leaves a bin empty.
#[allow(clippy::too_many_arguments)]
fn fold_slab(
    img: &GreyF32,
    band: &Band,
    sign: f64,
    fit: &CombFit,
    win: usize,
    (va, vb, near): (f64, f64, bool),
    nb: usize,
) -> Option<Slab> {
    let q = fit.slope;
    let (us, prof) = profile(img, band, va, vb);
    if us.len() < (4.0 * q / STEP) as usize {
        return None;
    }
    let level = prof.iter().map(|&p| sign * p).sum::<f64>() / prof.len() as f64;
    let base = running_upper_median(&prof, win / 2);
    let mut sum = vec![0.0; nb];
    let mut cnt = vec![0usize; nb];
    for (&u, (&p, &b)) in us.iter().zip(prof.iter().zip(&base)) {
        let ph = ((u - fit.intercept) / q).rem_euclid(1.0);
        let i = ((ph * nb as f64) as usize).min(nb - 1);
        sum[i] += sign * (p - b);
        cnt[i] += 1;
    }
    if cnt.contains(&0) {
        return None;
    }
    let fold: Vec<f64> = sum.iter().zip(&cnt).map(|(s, &c)| s / c as f64).collect();
    let floor = median(&fold);
    let main = fold_peak(&fold, 0.0, (0.04 * nb as f64).max(1.0)) - floor;
    let diffs: Vec<f64> = (0..nb)
        .map(|i| (fold[(i + 1) % nb] - fold[i]).abs())
        .collect();
    let noise = median(&diffs) * 1.4826 / std::f64::consts::SQRT_2;
    Some(Slab {
        level,
        main,
        near,
        fold,
        noise,
    })
}

/// Fold the profile at the fitted period in the band, in thin slabs inside
/// it and in slabs beside it. Returns `(m, height)` if there are bumps at
/// phases k/m (finer ticks), or `(0, excess)` if a slab is darker (brighter)
/// than the ticks yet shows no ticks: unresolved divisions whose long ticks
/// were found.
fn folded_submultiple(
    img: &GreyF32,
    band: &Band,
    sign: f64,
    fit: &CombFit,
    win: usize,
    pmin: f64,
) -> Option<(i64, f64)> {
    let q = fit.slope;
    let nb = ((q / STEP).round() as usize).clamp(8, 240);
    let stats: Vec<Slab> = fold_slabs(band)
        .into_iter()
        .filter_map(|slab| fold_slab(img, band, sign, fit, win, slab, nb))
        .collect();
    let (ref_main, ref_level) = stats
        .iter()
        .filter(|s| s.near)
        .map(|s| (s.main, s.level))
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    if ref_main <= 0.0 {
        return None;
    }
    let mut worst: Option<(i64, f64)> = None;
    for st in &stats {
        if st.near
            && st.level - ref_level > HIDDEN_EXCESS * ref_main
            && st.main < HIDDEN_MAX_MAIN * ref_main
        {
            return Some((0, (st.level - ref_level) / ref_main));
        }
        // Only slabs where the ticks themselves are as visible as in the band.
        if st.main <= 0.0 || st.main < MIN_SLAB_MAIN * ref_main {
            continue;
        }
        if let Some((m, ratio)) = strongest_bump(st, q, nb, pmin) {
            if worst.is_none_or(|w| ratio > w.1) {
                worst = Some((m, ratio));
            }
        }
    }
    worst
}

/// The highest significant bump at every k/m of the period in one slab's fold, m ∈ {2, 3, 5}
/// (only where q/m is an allowed period and the fold resolves it): `(m, height / ticks)`.
fn strongest_bump(st: &Slab, q: f64, nb: usize, pmin: f64) -> Option<(i64, f64)> {
    let mut worst: Option<(i64, f64)> = None;
    for m in [2i64, 3, 5] {
        if q / (m as f64) < pmin * 0.95 || nb < 4 * m as usize {
            continue;
        }
        let mf = m as f64;
        let r = (0.02 * nb as f64).max(0.5);
        // A bump at every k/m: higher than the points half-way to its
        // neighbours (a flank of the main peak is not a bump).
        let sec = (1..m)
            .map(|k| {
                let c = k as f64 / mf;
                fold_peak(&st.fold, c, r)
                    - fold_peak(&st.fold, c - 0.5 / mf, r).max(fold_peak(&st.fold, c + 0.5 / mf, r))
            })
            .fold(f64::MAX, f64::min);
        let ratio = sec / st.main;
        if ratio > MIN_BUMP_RATIO
            && sec > MIN_BUMP_NOISE_SDS * st.noise
            && worst.is_none_or(|w| ratio > w.1)
        {
            worst = Some((m, ratio));
        }
    }
    worst
}

fn comb_at(us: &[f64], s: &[f64], p: f64) -> Option<CombFit> {
    let z = component(us, s, p);
    let phase = -z.arg() * p / (2.0 * std::f64::consts::PI);
    let f = comb_fit(us, s, p, phase)?;
    // Second pass with the fitted comb.
    comb_fit(us, s, f.slope, f.intercept).or(Some(f))
}

/// The band must be at least this wide (px across the ticks) to be split in halves for the
/// direction refinement, or in thirds for the straight-tick check.
const MIN_HALVES_PX: f64 = 4.0;
const MIN_THIRDS_PX: f64 = 6.0;
/// A period passes when at least this share of its comb positions carry a tick: at half the
/// true period only every other position does.
const MIN_PRESENCE: f64 = 0.75;
/// ... and its ticks stand at least this many times above what lies half-way between them:
/// twice the true period finds the true ticks half-way.
const MIN_CONTRAST: f64 = 3.0;
/// ... and the residual SD of the position fit is below this share of the period.
const MAX_RESIDUAL_PER_PERIOD: f64 = 0.05;
/// A smaller period this close to passing (presence, contrast) is a rival: faint marks
/// between the ticks make the answer ambiguous rather than the larger period right.
const RIVAL_PRESENCE: f64 = 0.6;
const RIVAL_CONTRAST: f64 = 2.0;
/// Band mean and field median closer than this (grey, 0..1) leave polarity to the skewness.
const POLARITY_LEVEL_GAP: f64 = 0.02;
/// Straight-tick check: a tick counts as spanning the band when each outer third shows it
/// with at least this share of its amplitude, within this share of a period of it...
const THIRD_MIN_AMPLITUDE: f64 = 0.4;
const THIRD_MAX_SHIFT_PER_PERIOD: f64 = 0.25;
/// ... and at least 7 in 10 ticks must span it.
const MIN_SPANNING_TENTHS: usize = 7;

/// One candidate period's ticks on the profile.
struct Eval {
    /// The fitted period (px).
    q: f64,
    fit: CombFit,
    /// Share of the comb positions that carry a used tick.
    presence: f64,
    /// Median tick amplitude over the mean amplitude half-way between ticks.
    contrast: f64,
}

impl Eval {
    fn regular(&self) -> bool {
        self.fit.resid_sd < MAX_RESIDUAL_PER_PERIOD * self.q
    }
    fn passes(&self) -> bool {
        self.fit.used >= MIN_TICKS
            && self.presence >= MIN_PRESENCE
            && self.contrast >= MIN_CONTRAST
            && self.regular()
    }
    fn rivals(&self, best: &Eval) -> bool {
        self.q < best.q * 0.97
            && self.fit.used >= MIN_TICKS
            && self.presence >= RIVAL_PRESENCE
            && self.contrast >= RIVAL_CONTRAST
            && self.regular()
    }
}

/// The profile along the scale axis, detrended by a long running median and signed so that
/// ticks are positive.
struct SignedProfile {
    us: Vec<f64>,
    prof: Vec<f64>,
    s: Vec<f64>,
    /// +1 for bright ticks, −1 for dark.
    sign: f64,
    polarity: Polarity,
    /// The running median's window (samples).
    win: usize,
}

fn no_scale(what: String) -> CalibrationError {
    CalibrationError::NoScale { what }
}

fn analyse_candidate(
    img: &GreyF32,
    pk: &SpectralPeak,
    pmin: f64,
    pmax: f64,
    opts: &MicrometerOptions,
) -> Result<(f64, MicrometerResult), CalibrationError> {
    let mut band = locate_band(img, pk).ok_or_else(|| no_scale("no grating region".into()))?;
    let p = refine_direction(img, &mut band, pk.period);
    let sp = signed_profile(img, &band, pmax)?;
    let cands = candidate_periods(&sp.us, &sp.s, pmin, pmax, p)?;
    let evals: Vec<Eval> = cands
        .iter()
        .filter_map(|&q| evaluate_period(&sp.us, &sp.s, q))
        .collect();
    let best = choose_period(&evals, &band)?;
    let fit = final_fit(&sp, best);
    check_straight_ticks(img, &band, sp.sign, &fit)?;
    check_submultiples(img, &band, sp.sign, &fit, sp.win, pmin)?;
    Ok(to_result(&fit, &band, sp.polarity, opts))
}

/// Turn the band's direction until the grating has the same phase in both halves of the band
/// (a tilt shifts the ticks along u by tan(tilt) per unit of v); returns the period refined
/// on the way.
fn refine_direction(img: &GreyF32, band: &mut Band, period: f64) -> f64 {
    let mut p = period;
    for _ in 0..4 {
        let vm = 0.5 * (band.v0 + band.v1);
        if band.v1 - band.v0 < MIN_HALVES_PX {
            break;
        }
        let (ua, pa) = profile(img, band, band.v0, vm);
        let (ub, pb) = profile(img, band, vm, band.v1);
        if pa.len() < 8 || pb.len() < 8 {
            break;
        }
        let n = ua.len().min(ub.len());
        let start_a = ua.iter().position(|&u| u >= ub[0]).unwrap_or(0);
        let start_b = ub.iter().position(|&u| u >= ua[0]).unwrap_or(0);
        let n = n.saturating_sub(start_a.max(start_b));
        if n < 8 {
            break;
        }
        let da = detrend(&pa[start_a..start_a + n], p);
        let db = detrend(&pb[start_b..start_b + n], p);
        p = refine_period(&ua[start_a..start_a + n], &da, p, 0.06);
        let za = component(&ua[start_a..start_a + n], &da, p);
        let zb = component(&ub[start_b..start_b + n], &db, p);
        let dphi = (zb * za.conj()).arg();
        let du = -dphi * p / (2.0 * std::f64::consts::PI);
        let dv = 0.5 * (band.v1 - band.v0);
        let corr = (du / dv).atan().to_degrees();
        band.angle_deg -= corr;
        if corr.abs() < 1e-3 {
            break;
        }
    }
    p
}

/// The band's profile, its baseline removed by a running median over a window much longer
/// than any period (removes uneven illumination without creating moats between ticks), signed
/// by the ticks' polarity.
fn signed_profile(
    img: &GreyF32,
    band: &Band,
    pmax: f64,
) -> Result<SignedProfile, CalibrationError> {
    let (us, prof) = profile(img, band, band.v0, band.v1);
    if us.len() < 16 {
        return Err(no_scale("scale region too small".into()));
    }
    let win = ((3.0 * pmax / STEP) as usize).max(8);
    let base = running_upper_median(&prof, win / 2);
    let d0: Vec<f64> = prof.iter().zip(&base).map(|(a, b)| a - b).collect();
    let polarity = tick_polarity(img, &prof, &d0);
    let sign = if polarity == Polarity::Dark {
        -1.0
    } else {
        1.0
    };
    let s = d0.iter().map(|v| sign * v).collect();
    Ok(SignedProfile {
        us,
        prof,
        s,
        sign,
        polarity,
        win,
    })
}

/// A row of dark ticks is darker on average than the field around it (image median); if that
/// is unclear, narrow ticks are the minority excursions (the sign of the skewness of the
/// detrended profile `d0`).
fn tick_polarity(img: &GreyF32, prof: &[f64], d0: &[f64]) -> Polarity {
    let field = {
        let v: Vec<f64> = img.as_raw().iter().step_by(5).map(|&x| x as f64).collect();
        median(&v)
    };
    let band_mean = prof.iter().sum::<f64>() / prof.len() as f64;
    let m3: f64 = d0.iter().map(|v| v.powi(3)).sum::<f64>() / d0.len() as f64;
    let dark = if (band_mean - field).abs() > POLARITY_LEVEL_GAP {
        band_mean < field
    } else {
        m3 < 0.0
    };
    if dark {
        Polarity::Dark
    } else {
        Polarity::Bright
    }
}

/// Candidate periods, ascending: periodogram peaks over the whole allowed range, and
/// explicitly the sub-multiples and doubles of the strongest ones, and `p` itself.
fn candidate_periods(
    us: &[f64],
    s: &[f64],
    pmin: f64,
    pmax: f64,
    p: f64,
) -> Result<Vec<f64>, CalibrationError> {
    let span = us[us.len() - 1] - us[0];
    let qmax = pmax.min(span / 4.0);
    if qmax <= pmin {
        return Err(no_scale("scale region too short".into()));
    }
    let mut grid: Vec<(f64, f64)> = Vec::new();
    let mut q = pmin;
    while q <= qmax {
        grid.push((q, component(us, s, q).norm()));
        q += (q * q / (4.0 * span)).max(1e-3);
    }
    let mut peaks: Vec<(f64, f64)> = (1..grid.len().saturating_sub(1))
        .filter(|&i| grid[i].1 >= grid[i - 1].1 && grid[i].1 >= grid[i + 1].1)
        .map(|i| grid[i])
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut cands: Vec<f64> = Vec::new();
    let add = |q: f64, cands: &mut Vec<f64>| {
        if q >= pmin * 0.97 && q <= pmax * 1.03 && !cands.iter().any(|c| (c / q - 1.0).abs() < 0.01)
        {
            cands.push(q);
        }
    };
    for (k, &(q0, _)) in peaks.iter().take(8).enumerate() {
        let q = refine_period(us, s, q0, (2.0 * q0 / span).min(0.05));
        add(q, &mut cands);
        if k < 3 {
            for f in [0.5, 1.0 / 3.0, 0.2, 2.0] {
                let qq = refine_period(us, s, q * f, (2.0 * q * f / span).min(0.05));
                add(qq, &mut cands);
            }
        }
    }
    add(p, &mut cands);
    cands.sort_by(|a, b| a.total_cmp(b));
    Ok(cands)
}

/// Locate the ticks of period `q` and measure how well they stand out.
fn evaluate_period(us: &[f64], s: &[f64], q: f64) -> Option<Eval> {
    let fit = comb_at(us, s, q)?;
    let total = fit.used + fit.missing;
    let presence = fit.used as f64 / total.max(1) as f64;
    // Amplitude half-way between the fitted ticks.
    let half: Vec<f64> = fit
        .ticks
        .iter()
        .map(|t| {
            let c = fit.intercept + (t.index as f64 + 0.5) * fit.slope;
            peak_near(us, s, c, fit.slope).map_or(0.0, |(_, a)| a)
        })
        .collect();
    // Mean, absent peaks counted as 0: noise gives about half the
    // positions a peak as tall as the "ticks".
    let half = half.iter().sum::<f64>() / half.len().max(1) as f64;
    let amps: Vec<f64> = fit.ticks.iter().filter(|t| t.used).map(|t| t.amp).collect();
    let amp = median(&amps);
    let contrast = if half > 0.0 {
        amp / half
    } else {
        f64::INFINITY
    };
    Some(Eval {
        q: fit.slope,
        fit,
        presence,
        contrast,
    })
}

/// The smallest passing period (`evals` ascending); an error naming the most promising
/// candidate if none passes, or the rivals if a smaller period nearly passes.
fn choose_period<'a>(evals: &'a [Eval], band: &Band) -> Result<&'a Eval, CalibrationError> {
    let Some(best) = evals.iter().find(|e| e.passes()) else {
        // Nothing passes: report the most promising candidate.
        let near = evals
            .iter()
            .filter(|e| e.presence >= MIN_PRESENCE && e.contrast >= MIN_CONTRAST && e.regular())
            .max_by_key(|e| e.fit.used);
        if let Some(e) = near {
            return Err(CalibrationError::Ambiguous {
                reason: format!(
                    "only {} ticks found (at least {MIN_TICKS} are needed)",
                    e.fit.used
                ),
                candidates: vec![format!("{:.3} px/division", e.q)],
            });
        }
        return Err(no_scale(format!(
            "no regular row of ticks along {:.1} deg ({} candidate periods tried)",
            norm_angle_180(band.angle_deg),
            evals.len()
        )));
    };
    // A smaller period that nearly passes means faint marks between the ticks.
    let rivals: Vec<&Eval> = evals.iter().filter(|e| e.rivals(best)).collect();
    if rivals.is_empty() {
        return Ok(best);
    }
    let mut c = vec![format!(
        "{:.3} px/division ({} ticks)",
        best.q, best.fit.used
    )];
    c.extend(rivals.iter().map(|e| {
        format!(
            "{:.3} px/division ({} of {} ticks present)",
            e.q,
            e.fit.used,
            e.fit.used + e.fit.missing
        )
    }));
    Err(CalibrationError::Ambiguous {
        reason: "marks half-way between the ticks: the period could be a sub-multiple".into(),
        candidates: c,
    })
}

/// Final tick positions on the profile detrended with a moving mean of exactly one period:
/// flat between ticks, so the centroids are unbiased by illumination gradients.
fn final_fit(sp: &SignedProfile, best: &Eval) -> CombFit {
    let s_box: Vec<f64> = detrend(&sp.prof, best.q)
        .iter()
        .map(|v| sp.sign * v)
        .collect();
    match comb_fit(&sp.us, &s_box, best.fit.slope, best.fit.intercept) {
        Some(f) if f.used >= MIN_TICKS => comb_fit(&sp.us, &s_box, f.slope, f.intercept)
            .filter(|g| g.used >= MIN_TICKS)
            .unwrap_or(f),
        _ => best.fit.clone(),
    }
}

/// The ticks must be straight lines across the whole band: each tick must also be found, at
/// the same place, in the band's first and last thirds (marks seen obliquely, e.g. long ticks
/// of another scale, fail this).
fn check_straight_ticks(
    img: &GreyF32,
    band: &Band,
    sign: f64,
    fit: &CombFit,
) -> Result<(), CalibrationError> {
    if band.v1 - band.v0 < MIN_THIRDS_PX {
        return Ok(());
    }
    let third = (band.v1 - band.v0) / 3.0;
    let part = |va: f64, vb: f64| -> (Vec<f64>, Vec<f64>) {
        let (u, p) = profile(img, band, va, vb);
        let d = if p.len() > 4 {
            detrend(&p, fit.slope)
        } else {
            p
        };
        (u, d.iter().map(|v| sign * v).collect())
    };
    let (ut, st) = part(band.v0, band.v0 + third);
    let (ub, sb) = part(band.v1 - third, band.v1);
    let mut good = 0usize;
    let mut total = 0usize;
    for t in fit.ticks.iter().filter(|t| t.used) {
        total += 1;
        let ok = |us: &[f64], s: &[f64]| {
            us.len() > 8
                && peak_near(us, s, t.u, fit.slope).is_some_and(|(u, a)| {
                    a >= THIRD_MIN_AMPLITUDE * t.amp
                        && (u - t.u).abs() < THIRD_MAX_SHIFT_PER_PERIOD * fit.slope
                })
        };
        if ok(&ut, &st) && ok(&ub, &sb) {
            good += 1;
        }
    }
    if good * 10 < total * MIN_SPANNING_TENTHS {
        return Err(no_scale(format!(
            "pattern at {:.2} px / {:.1} deg is not a row of straight ticks \
             ({good} of {total} ticks span the band)",
            fit.slope,
            norm_angle_180(band.angle_deg)
        )));
    }
    Ok(())
}

/// Sub-multiples: fold the profile at the period over the band and the slabs beside it; bumps
/// at 1/m of the period mean finer ticks, and a slab darker (brighter) than the ticks without
/// ticks means unresolved divisions.
fn check_submultiples(
    img: &GreyF32,
    band: &Band,
    sign: f64,
    fit: &CombFit,
    win: usize,
    pmin: f64,
) -> Result<(), CalibrationError> {
    match folded_submultiple(img, band, sign, fit, win, pmin) {
        None => Ok(()),
        Some((0, ratio)) => Err(CalibrationError::Ambiguous {
            reason: format!(
                "the ticks found ({:.3} px apart) run into a band darker/brighter than them \
                 (by {ratio:.1}x their contrast) with no resolved ticks: they may be the long ticks of divisions too fine \
                 to resolve",
                fit.slope
            ),
            candidates: vec![
                format!("{:.3} px/division", fit.slope),
                format!("{:.3} px/division", fit.slope / 5.0),
                format!("{:.3} px/division", fit.slope / 10.0),
            ],
        }),
        Some((m, ratio)) => Err(CalibrationError::Ambiguous {
            reason: format!(
                "faint marks at 1/{m} of the tick spacing (relative height {ratio:.2}): \
                 the divisions may be finer than the ticks found"
            ),
            candidates: vec![
                format!("{:.3} px/division", fit.slope),
                format!("{:.3} px/division", fit.slope / m as f64),
            ],
        }),
    }
}

/// The result of an accepted fit, and its score among rival scales: ticks used × their median
/// amplitude.
fn to_result(
    fit: &CombFit,
    band: &Band,
    polarity: Polarity,
    opts: &MicrometerOptions,
) -> (f64, MicrometerResult) {
    let tick_amp = {
        let a: Vec<f64> = fit.ticks.iter().filter(|t| t.used).map(|t| t.amp).collect();
        median(&a)
    };
    let vc = 0.5 * (band.v0 + band.v1);
    let ticks: Vec<TickMark> = fit
        .ticks
        .iter()
        .filter(|t| t.found && (t.used || t.amp > 0.0))
        .map(|t| TickMark {
            centre: band.to_xy(t.u, vc),
            index: t.index,
            used: t.used,
        })
        .collect();
    let scale = 1000.0 / opts.division_um;
    let score = fit.used as f64 * tick_amp;
    (
        score,
        MicrometerResult {
            px_per_division: fit.slope,
            px_per_division_se: fit.slope_se,
            px_per_mm: fit.slope * scale,
            px_per_mm_se: fit.slope_se * scale,
            angle_deg: norm_angle_180(band.angle_deg),
            ticks_used: fit.used,
            ticks_rejected: fit.rejected,
            ticks_missing: fit.missing,
            ticks,
            polarity,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The box mean by strips, with the rows' full windows apart from their clipped ends, gives
    /// bit for bit the prefix sums taken one column at a time with every window clipped.
    #[test]
    fn box_mean_by_strips_is_the_column_prefix_sum() {
        fn by_columns(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
            let mut tmp = vec![0f32; w * h];
            for y in 0..h {
                let mut acc = vec![0f64; w + 1];
                for x in 0..w {
                    acc[x + 1] = acc[x] + src[y * w + x] as f64;
                }
                for x in 0..w {
                    let (a, b) = (x.saturating_sub(r), (x + r + 1).min(w));
                    tmp[y * w + x] = ((acc[b] - acc[a]) / (b - a) as f64) as f32;
                }
            }
            let mut out = vec![0f32; w * h];
            for x in 0..w {
                let mut acc = vec![0f64; h + 1];
                for y in 0..h {
                    acc[y + 1] = acc[y] + tmp[y * w + x] as f64;
                }
                for y in 0..h {
                    let (a, b) = (y.saturating_sub(r), (y + r + 1).min(h));
                    out[y * w + x] = ((acc[b] - acc[a]) / (b - a) as f64) as f32;
                }
            }
            out
        }
        let mut rng = crate::rng::SplitMix64(0x2545_f491_4f6c_dd1d);
        let sizes = [
            (1, 1, 1),
            (3, 70, 2),
            (4, 3, 2),
            (5, 3, 2),
            (6, 6, 0),
            (64, 5, 3),
            (130, 17, 9),
            (200, 1, 4),
        ];
        for (w, h, r) in sizes {
            let src: Vec<f32> = (0..w * h)
                .map(|_| (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32)
                .collect();
            assert_eq!(
                box_mean(&src, w, h, r),
                by_columns(&src, w, h, r),
                "{w}×{h} r {r}"
            );
        }
    }

    fn peak(angle_deg: f64, period: f64, power: f64) -> SpectralPeak {
        SpectralPeak {
            angle_deg,
            period,
            alt_period: period,
            power,
        }
    }

    /// A profile at STEP spacing with Gaussian ticks (σ = 1.2 px) at `centres`.
    fn ticks_profile(len_px: f64, centres: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let us: Vec<f64> = (0..(len_px / STEP) as usize)
            .map(|i| i as f64 * STEP)
            .collect();
        let s = us
            .iter()
            .map(|&u| {
                centres
                    .iter()
                    .map(|c| (-(u - c).powi(2) / (2.0 * 1.2 * 1.2)).exp())
                    .sum()
            })
            .collect();
        (us, s)
    }

    #[test]
    fn the_parabolic_offset_finds_the_vertex_and_ignores_a_non_maximum() {
        let f = |x: f64| 5.0 - (x - 0.3).powi(2);
        assert!((parabolic_offset(f(-1.0), f(0.0), f(1.0)) - 0.3).abs() < 1e-12);
        assert_eq!(parabolic_offset(1.0, 2.0, 1.0), 0.0);
        assert_eq!(
            parabolic_offset(1.0, 0.0, 1.0),
            0.0,
            "a minimum has no vertex offset"
        );
        // A vertex beyond the neighbouring bin is clamped to half a bin.
        assert_eq!(parabolic_offset(0.0, 1.0, 1.5), 0.5);
    }

    #[test]
    fn the_half_height_run_keeps_the_rows_of_at_least_half_the_peak() {
        assert_eq!(half_height_run(&[1, 5, 9, 10, 6, 2, 8]), Some((1, 4)));
        assert_eq!(half_height_run(&[3]), Some((0, 0)));
        assert_eq!(half_height_run(&[]), None);
    }

    #[test]
    fn a_fold_peak_wraps_round_the_period() {
        let f = [0.0, 1.0, 5.0, 1.0, 0.0, 0.0, 0.0, 9.0];
        assert_eq!(fold_peak(&f, 0.0, 1.0), 9.0);
        assert_eq!(fold_peak(&f, 0.25, 0.5), 5.0);
        assert_eq!(fold_peak(&f, 0.5, 1.0), 1.0);
    }

    #[test]
    fn one_peak_per_direction_and_none_far_weaker_than_the_first() {
        let cands = [
            peak(10.0, 20.0, 100.0),
            peak(12.0, 21.0, 90.0),
            peak(50.0, 8.0, 50.0),
            peak(90.0, 8.0, 1.0),
        ];
        let out = strongest_per_direction(&cands);
        let angles: Vec<f64> = out.iter().map(|p| p.angle_deg).collect();
        assert_eq!(angles, [10.0, 50.0]);
    }

    #[test]
    fn the_alternative_period_is_the_highest_significant_multiple_along_the_direction() {
        let mut out = [peak(0.0, 50.0, 100.0)];
        let cands = [
            peak(0.0, 50.0, 100.0),
            peak(1.0, 10.0, 5.0),
            peak(179.0, 25.0, 10.0),
            // Too weak, and off the direction.
            peak(0.0, 5.0, 1.0),
            peak(20.0, 12.5, 50.0),
        ];
        set_alt_periods(&mut out, &cands);
        assert!(
            (out[0].alt_period - 10.0).abs() < 1e-9,
            "{}",
            out[0].alt_period
        );
        // A frequency that is no integer multiple is not taken.
        let mut out = [peak(0.0, 50.0, 100.0)];
        set_alt_periods(&mut out, &[peak(0.0, 50.0 / 2.5, 50.0)]);
        assert!(
            (out[0].alt_period - 50.0).abs() < 1e-9,
            "{}",
            out[0].alt_period
        );
    }

    #[test]
    fn a_comb_fit_finds_the_spacing_and_counts_a_missing_tick() {
        let centres: Vec<f64> = (0..20).map(|k| 10.0 + 12.5 * k as f64).collect();
        let (us, s) = ticks_profile(260.0, &centres);
        let fit = comb_fit(&us, &s, 12.4, 10.0).expect("a fit");
        assert!((fit.slope - 12.5).abs() < 1e-3, "slope {}", fit.slope);
        assert_eq!((fit.used, fit.missing, fit.rejected), (20, 0, 0));
        let mut gap = centres.clone();
        gap.remove(7);
        let (us, s) = ticks_profile(260.0, &gap);
        let fit = comb_fit(&us, &s, 12.5, 10.0).expect("a fit");
        assert_eq!((fit.used, fit.missing), (19, 1));
        let absent = fit.ticks.iter().find(|t| !t.used).expect("the gap");
        assert!((fit.intercept + absent.index as f64 * fit.slope - centres[7]).abs() < 0.1);
    }

    #[test]
    fn a_comb_needs_three_positions_inside_the_profile() {
        let (us, s) = ticks_profile(30.0, &[10.0, 22.5]);
        assert!(locate_comb(&us, &s, 12.5, 10.0).is_none());
        assert!(comb_fit(&us, &s, 12.5, 10.0).is_none());
    }

    #[test]
    fn dark_ticks_are_told_from_the_field_level() {
        let img = GreyF32::from_pixel(40, 40, image::Luma([0.8]));
        let prof = vec![0.5; 50];
        let d0 = vec![0.0; 50];
        assert_eq!(tick_polarity(&img, &prof, &d0), Polarity::Dark);
        let prof = vec![0.9; 50];
        assert_eq!(tick_polarity(&img, &prof, &d0), Polarity::Bright);
        // Level unclear: the skewness decides (narrow bright excursions).
        let prof = vec![0.8; 50];
        let mut d0 = vec![-0.01; 50];
        d0[3] = 0.4;
        assert_eq!(tick_polarity(&img, &prof, &d0), Polarity::Bright);
    }

    #[test]
    fn bad_options_and_tiny_or_uniform_images_are_named_errors() {
        let img = GreyF32::from_pixel(40, 40, image::Luma([0.5]));
        let bad = MicrometerOptions {
            division_um: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            period_range(&img, &bad),
            Err(CalibrationError::BadImage(m)) if m.contains("division length")
        ));
        let inverted = MicrometerOptions {
            min_px_per_division: 30.0,
            max_px_per_division: 10.0,
            ..Default::default()
        };
        assert!(matches!(
            period_range(&img, &inverted),
            Err(CalibrationError::BadImage(m)) if m.contains("30..10")
        ));
        let tiny = GreyF32::new(15, 40);
        assert!(matches!(
            period_range(&tiny, &MicrometerOptions::default()),
            Err(CalibrationError::BadImage(m)) if m.contains("15x40")
        ));
        assert_eq!(
            period_range(&img, &MicrometerOptions::default()).unwrap(),
            (4.0, 60.0)
        );
        assert!(matches!(
            uniform_check(&img),
            Err(CalibrationError::NoScale { what }) if what.contains("uniform")
        ));
    }
}
