//! Synthetic stereo-microscope frames of needle-insertion holes in hog skin,
//! with exact ground truth.
//!
//! Every frame is a pure function of `(seed, index, options)`. The hole
//! boundary is the true ellipse, or with [`SynthOptions::irregular`] an
//! irregular rim made from it (see `rim`): the hole mask is the exact area
//! coverage of each pixel (exact along x, 64-row midpoint rule along y),
//! composited over the tissue *before* the optical blur, so the blurred edge is
//! unbiased. Tight crops and small frames are cut and shrunk from the blurred
//! frame (see `reframe`), so their truth is as exact.
//!
//! Conventions: x = columns rightwards, y = rows downwards, (0,0) is the
//! centre of the top-left pixel (pixel (i,j) covers [i-0.5,i+0.5]×[j-0.5,j+0.5]).
//! `angle_deg` in [0,180) is the direction of the major axis measured from +x
//! towards +y.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

mod near_rim;
mod reframe;
mod rim;

use crate::ellipse::Ellipse;
use crate::imageops::{blur_separable, gaussian_kernel, RENDER_RADIUS_SIGMAS};
use crate::measurement::{Measurement, Status};
use crate::segment::cracks::Crack;
use near_rim::{compressed_ring, rim_wrinkles, Ring};
use reframe::{Reframe, ReframeKind};
use rim::{Rim, RimShape};

use image::RgbImage;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Insertion velocities of the experiment; frame `index` uses `VELOCITIES_MM_S[index % 4]`.
pub const VELOCITIES_MM_S: [f64; 4] = [4.0, 40.0, 80.0, 100.0];

/// Hole-area ranges (mm²) per velocity (paper, Table 3), same order as [`VELOCITIES_MM_S`].
pub const AREA_RANGES_MM2: [(f64, f64); 4] =
    [(2.45, 3.33), (2.24, 3.19), (2.15, 2.40), (1.22, 1.95)];

/// Header of `manifest.csv`.
pub const MANIFEST_CSV_HEADER: &str = "file,velocity_mm_s,px_per_mm";

/// Random streams of the newer options (0–15 belong to the standard frames).
const STREAM_RIM_SHAPE: u64 = 16;
const STREAM_RING: u64 = 17;
const STREAM_RIM_WRINKLES: u64 = 18;
const STREAM_REFRAME: u64 = 19;

/// Options of the generator.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Add what makes simple thresholding fail (dark corners, hairs, flap, low contrast).
    pub hard: bool,
    /// Dark-field look: bright hole on dark tissue.
    pub bright_hole: bool,
    /// JPEG quality 1..=100 (values outside are clamped).
    pub jpeg_quality: u8,
    /// Frame width; if only one of width/height is given the other follows 4:3.
    pub width: Option<u32>,
    /// Frame height; see `width`.
    pub height: Option<u32>,
    /// Irregular rims as real torn tissue shows them: the ellipse's radius times
    /// 1 + Σ ε_k sin(k t + ψ_k) (1–4 harmonics, k = 3..12, Σ|ε_k| up to 3 %, t the ellipse's
    /// parametric angle), with a tag or notch of 2–5 % in a quarter of the frames; a
    /// compressed ring 0–15 % of r1 outside the rim in half of them, and wrinkles passing
    /// within 0.5–4 % of r1 of the rim. The truth is the rim's least-squares ellipse and its
    /// exact area.
    pub irregular: bool,
    /// Crop the frame around the hole so that the hole spans 75–90 % of each side. `width`
    /// and `height` then give the frame the crop is cut from.
    pub tight: bool,
    /// Small holes (r1 15–50 px) in small frames (48–256 px a side, or as `tight` makes them):
    /// the frame is cropped and shrunk by an integer factor, as if resampled, so the blur
    /// shrinks with it.
    pub small: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            hard: false,
            bright_hole: false,
            jpeg_quality: 90,
            width: None,
            height: None,
            irregular: false,
            tight: false,
            small: false,
        }
    }
}

/// Exact ground truth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Path relative to the set directory, forward slashes, e.g. `v040/hole_0007.jpg`.
    pub file: String,
    /// Insertion velocity the frame stands for (mm/s).
    pub velocity_mm_s: f64,
    /// The true rim ellipse (px).
    pub ellipse: Ellipse,
    /// The frame's scale.
    pub px_per_mm: f64,
    /// True semi-major axis (mm).
    pub r1_mm: f64,
    /// True semi-minor axis (mm).
    pub r2_mm: f64,
    /// π r1_mm r2_mm.
    pub area_mm2: f64,
    /// The exact area enclosed by the rim (px²): π r1 r2 for an exact ellipse.
    pub area_rim_px2: f64,
    /// The exact area enclosed by the rim (mm²).
    pub area_rim_mm2: f64,
    /// RMS distance of the rim from the truth ellipse, in % of its equivalent radius (0 for an
    /// exact ellipse).
    pub irregularity_pct: f64,
    /// Fraction of the rim perimeter (by arc length) not hidden by flap or hairs.
    pub visible_fraction: f64,
    /// Whether the frame was made with the hard options.
    pub hard: bool,
    /// `;`-separated list of what was drawn.
    pub features: String,
    /// The radial cracks, in the frame's pixels: each starts on the rim and ends where its
    /// width reaches zero. Cracks the picture does not show whole are drawn but left out (see
    /// the features `crack_hidden` and `crack_cut`).
    pub cracks: Vec<Crack>,
}

/// Errors of [`write_set`].
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A frame or table could not be written.
    #[error(transparent)]
    Write(#[from] crate::export::WriteError),
}

// ---------------------------------------------------------------------------
// Public entry points
// ---------------------------------------------------------------------------

/// Renders one frame (the JPEG-decoded image, i.e. exactly what `write_set` saves).
pub fn render_frame(seed: u64, index: u32, opts: &SynthOptions) -> (RgbImage, Truth) {
    let (jpeg, truth) = render_jpeg(seed, index, opts);
    let img = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
        .expect("decoding a JPEG we just encoded")
        .to_rgb8();
    (img, truth)
}

/// Renders one frame and returns its JPEG bytes (deterministic) and truth.
pub fn render_jpeg(seed: u64, index: u32, opts: &SynthOptions) -> (Vec<u8>, Truth) {
    let r = render_core(seed, index, opts, Knobs::FULL);
    let img = finish(&r.planes, &r.noise);
    (encode_jpeg(&img, opts.jpeg_quality), r.truth)
}

/// Writes `count` frames into `out_dir/v004|v040|v080|v100/hole_NNNN.jpg`, plus
/// `truth.csv` and `manifest.csv`. All files are written atomically.
pub fn write_set(
    out_dir: &Path,
    count: u32,
    seed: u64,
    opts: &SynthOptions,
) -> Result<Vec<Truth>, SynthError> {
    for v in VELOCITIES_MM_S {
        let d = out_dir.join(velocity_dir(v));
        fs::create_dir_all(&d).map_err(|source| crate::export::WriteError {
            path: d.clone(),
            source,
        })?;
    }
    let mut truths = Vec::with_capacity(count as usize);
    for index in 0..count {
        let (jpeg, truth) = render_jpeg(seed, index, opts);
        write_atomic(&out_dir.join(&truth.file), &jpeg)?;
        truths.push(truth);
    }
    write_atomic(&out_dir.join("truth.csv"), truth_csv(&truths).as_bytes())?;
    write_atomic(
        &out_dir.join("manifest.csv"),
        manifest_csv(&truths).as_bytes(),
    )?;
    Ok(truths)
}

/// `truth.csv` contents: the measurement columns, so truth and measurements compare directly
/// (the rim's exact area and irregularity included).
pub fn truth_csv(truths: &[Truth]) -> String {
    let rows: Vec<Measurement> = truths.iter().map(Truth::to_measurement).collect();
    String::from_utf8(crate::export::measurements_csv(&rows)).expect("CSV of UTF-8 fields")
}

impl Truth {
    /// The truth as a measurement row: status `ok`, a zero residual, the visible fraction of
    /// the rim as coverage, the drawn features as flags and the cracks' columns.
    pub fn to_measurement(&self) -> Measurement {
        let mut m = Measurement::empty(&self.file, Some(self.velocity_mm_s), Status::Ok);
        m.set_ellipse(&self.ellipse, Some(self.px_per_mm));
        m.fit_rms_px = Some(0.0);
        m.rim_coverage = Some(self.visible_fraction);
        m.flags = self.features.clone();
        m.set_rim_shape(
            self.area_rim_px2,
            self.irregularity_pct,
            Some(self.px_per_mm),
        );
        m.set_cracks(&self.ellipse, &self.cracks, Some(self.px_per_mm));
        m
    }
}

/// `manifest.csv` contents.
pub fn manifest_csv(truths: &[Truth]) -> String {
    let mut s = String::new();
    s.push_str(MANIFEST_CSV_HEADER);
    s.push('\n');
    for t in truths {
        let _ = writeln!(s, "{},{},{}", t.file, t.velocity_mm_s, t.px_per_mm);
    }
    s
}

fn velocity_dir(v: f64) -> String {
    format!("v{:03}", v.round() as u32)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    crate::export::write_atomic(path, |w| w.write_all(bytes)).map_err(SynthError::Write)
}

fn encode_jpeg(img: &RgbImage, quality: u8) -> Vec<u8> {
    let mut buf = Vec::new();
    let mut enc =
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, quality.clamp(1, 100));
    enc.encode_image(img).expect("JPEG encoding into memory");
    buf
}

// ---------------------------------------------------------------------------
// Randomness helpers
// ---------------------------------------------------------------------------

fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn frame_seed(seed: u64, index: u32, opts: &SynthOptions) -> u64 {
    let mut h = mix64(seed ^ 0x6F72_6966_6963_6521);
    h = mix64(h ^ index as u64);
    h = mix64(h ^ (opts.hard as u64) ^ ((opts.bright_hole as u64) << 1));
    h = mix64(h ^ opts.width.map_or(0, |w| w as u64 + 1));
    h = mix64(h ^ (opts.height.map_or(0, |v| v as u64 + 1) << 20));
    // Mixed in only when set, so that frames without them keep their seeds.
    let newer = (opts.irregular as u64) | ((opts.tight as u64) << 1) | ((opts.small as u64) << 2);
    if newer == 0 {
        h
    } else {
        mix64(h ^ (newer << 40))
    }
}

fn rng_for(fseed: u64, stream: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(mix64(
        fseed ^ mix64(stream.wrapping_mul(0xA24B_AED4_963E_E407)),
    ))
}

/// Uniform in [lo, hi) (returns lo for an empty range).
fn uf(rng: &mut Pcg64Mcg, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

fn uf32(rng: &mut Pcg64Mcg, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// Approximately standard normal (Irwin–Hall of 12).
fn gauss(rng: &mut Pcg64Mcg) -> f64 {
    (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0
}

/// The per-pixel grain's generator (see `crate::rng` for why it is SplitMix64).
use crate::rng::SplitMix64 as Fast;

// ---------------------------------------------------------------------------
// Geometry
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
struct Geo {
    cx: f64,
    cy: f64,
    a: f64,
    b: f64,
    c: f64,
    s: f64,
}

impl Geo {
    fn new(e: &Ellipse) -> Geo {
        let (s, c) = e.angle_rad.sin_cos();
        Geo {
            cx: e.center_x_px,
            cy: e.center_y_px,
            a: e.r1_px,
            b: e.r2_px,
            c,
            s,
        }
    }
    #[inline]
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        (dx * self.c + dy * self.s, -dx * self.s + dy * self.c)
    }
    #[inline]
    fn rho2(&self, x: f64, y: f64) -> f64 {
        let (u, v) = self.local(x, y);
        (u / self.a).powi(2) + (v / self.b).powi(2)
    }
    /// Approximate signed distance to the ellipse (positive outside); first
    /// order exact at the boundary. Used for decorations only, never for the mask.
    #[inline]
    fn sdist(&self, x: f64, y: f64) -> f64 {
        let (u, v) = self.local(x, y);
        let (p, q) = (u / self.a, v / self.b);
        let rho = (p * p + q * q).sqrt();
        if rho < 1e-9 {
            return -self.b;
        }
        let grad = (p / self.a).hypot(q / self.b) / rho;
        (rho - 1.0) / grad
    }
    fn point(&self, t: f64) -> (f64, f64) {
        let (st, ct) = t.sin_cos();
        let (u, v) = (self.a * ct, self.b * st);
        (
            self.cx + u * self.c - v * self.s,
            self.cy + u * self.s + v * self.c,
        )
    }
    /// Outward unit normal at parameter t.
    fn normal(&self, t: f64) -> (f64, f64) {
        let (st, ct) = t.sin_cos();
        let (u, v) = (ct / self.a, st / self.b);
        let n = u.hypot(v);
        let (u, v) = (u / n, v / n);
        (u * self.c - v * self.s, u * self.s + v * self.c)
    }
    /// |dP/dt|.
    fn speed(&self, t: f64) -> f64 {
        let (st, ct) = t.sin_cos();
        (self.a * st).hypot(self.b * ct)
    }
    fn half_extents(&self) -> (f64, f64) {
        let (a, b, c, s) = (self.a, self.b, self.c, self.s);
        (
            (a * a * c * c + b * b * s * s).sqrt(),
            (a * a * s * s + b * b * c * c).sqrt(),
        )
    }
    /// Exact x-interval of the ellipse on the horizontal line y.
    #[inline]
    fn span_at_y(&self, y: f64) -> Option<(f64, f64)> {
        let (a2, b2) = (self.a * self.a, self.b * self.b);
        let (c, s) = (self.c, self.s);
        let dy = y - self.cy;
        let qa = c * c / a2 + s * s / b2;
        let qb = dy * c * s * (1.0 / a2 - 1.0 / b2);
        let qc = dy * dy * (s * s / a2 + c * c / b2) - 1.0;
        let disc = qb * qb - qa * qc;
        if disc <= 0.0 {
            return None;
        }
        let r = disc.sqrt();
        Some((self.cx + (-qb - r) / qa, self.cx + (-qb + r) / qa))
    }
}

/// Perimeter samples (x, y, arc-length weight) at n equally spaced parameters.
fn perimeter_samples(geo: &Geo, n: usize) -> Vec<(f64, f64, f64)> {
    (0..n)
        .map(|k| {
            let t = 2.0 * PI * (k as f64 + 0.5) / n as f64;
            let (x, y) = geo.point(t);
            (x, y, geo.speed(t))
        })
        .collect()
}

/// Per-pixel area coverage of the ellipse over a bounding box.
struct Coverage {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    m: Vec<f32>,
}

/// Sub-rows per pixel row; each sub-row's interval is exact, so the only
/// approximation is the midpoint rule along y (error < 1/128 px² per pixel,
/// unbiased on average).
const COVERAGE_SUBROWS: usize = 64;

/// The ellipse's coverage, from its exact interval on each sub-row.
fn coverage(geo: &Geo) -> Coverage {
    let (ex, ey) = geo.half_extents();
    coverage_from_spans(
        (geo.cx - ex, geo.cx + ex),
        (geo.cy - ey, geo.cy + ey),
        |y, spans| spans.extend(geo.span_at_y(y)),
    )
}

/// Per-pixel coverage of a region within `x_range` × `y_range` (px) from its intervals on
/// the horizontal line y, which `spans_at(y, spans)` appends (disjoint, in any order).
fn coverage_from_spans(
    x_range: (f64, f64),
    y_range: (f64, f64),
    mut spans_at: impl FnMut(f64, &mut Vec<(f64, f64)>),
) -> Coverage {
    let x0 = x_range.0.floor() as i64 - 2;
    let x1 = x_range.1.ceil() as i64 + 2;
    let y0 = y_range.0.floor() as i64 - 2;
    let y1 = y_range.1.ceil() as i64 + 2;
    let w = (x1 - x0 + 1) as usize;
    let h = (y1 - y0 + 1) as usize;
    let mut m = vec![0f32; w * h];
    let mut row = vec![0f64; w];
    let mut diff = vec![0f64; w + 1];
    let mut spans = Vec::new();
    let wt = 1.0 / COVERAGE_SUBROWS as f64;
    for j in 0..h {
        row.iter_mut().for_each(|v| *v = 0.0);
        diff.iter_mut().for_each(|v| *v = 0.0);
        let yc = (y0 + j as i64) as f64;
        let mut any = false;
        for k in 0..COVERAGE_SUBROWS {
            let y = yc - 0.5 + (k as f64 + 0.5) * wt;
            spans.clear();
            spans_at(y, &mut spans);
            for &(xl, xh) in &spans {
                any = true;
                add_span(&mut row, &mut diff, (xl, xh), x0 as f64, wt);
            }
        }
        if !any {
            continue;
        }
        let mut acc = 0.0;
        for i in 0..w {
            acc += diff[i];
            m[j * w + i] = (row[i] + acc).min(1.0) as f32;
        }
    }
    Coverage { x0, y0, w, h, m }
}

/// Adds the interval [xl, xh] (px) of one sub-row of weight `wt` to a box whose first pixel
/// centre is at `x0`: partial pixels at its ends into `row`, the whole ones between as a
/// difference into `diff`.
fn add_span(row: &mut [f64], diff: &mut [f64], (xl, xh): (f64, f64), x0: f64, wt: f64) {
    // In u = x + 0.5 - x0, local pixel i covers [i, i+1].
    let u = xl + 0.5 - x0;
    let v = xh + 0.5 - x0;
    let i0 = u.floor() as usize;
    let i1 = v.floor() as usize;
    if i0 == i1 {
        row[i0] += (v - u) * wt;
    } else {
        row[i0] += (i0 as f64 + 1.0 - u) * wt;
        row[i1] += (v - i1 as f64) * wt;
        if i1 > i0 + 1 {
            diff[i0 + 1] += wt;
            diff[i1] -= wt;
        }
    }
}

// ---------------------------------------------------------------------------
// Noise fields
// ---------------------------------------------------------------------------

#[inline]
fn smooth(f: f32) -> f32 {
    f * f * (3.0 - 2.0 * f)
}

/// Value noise on a random grid, smoothstep-interpolated, evaluated row-wise.
struct Grid {
    gw: usize,
    vals: Vec<f32>,
    inv_cell: f32,
    oy: f32,
    col_i: Vec<u32>,
    col_f: Vec<f32>,
    rows: RowCache,
}

/// The two grid rows around the last frame row asked for, already interpolated along x over
/// the columns asked for. Frames are rendered row by row and a grid row serves `cell` frame
/// rows, so each is interpolated along x once instead of once per frame row; the values are
/// those of the same expressions, so the frames stay the same to the last bit.
#[derive(Default)]
struct RowCache {
    /// The upper grid row `j` and the columns `x0..x0 + top.len()` the rows hold, if any.
    key: Option<(usize, usize)>,
    top: Vec<f32>,
    bottom: Vec<f32>,
}

impl Grid {
    fn new(rng: &mut Pcg64Mcg, w: usize, h: usize, cell: f32) -> Grid {
        let cell = cell.max(1.0);
        let ox = uf32(rng, 0.0, cell);
        let oy = uf32(rng, 0.0, cell);
        let gw = ((w as f32 + ox) / cell).ceil() as usize + 2;
        let gh = ((h as f32 + oy) / cell).ceil() as usize + 2;
        let vals = (0..gw * gh)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let inv_cell = 1.0 / cell;
        let mut col_i = Vec::with_capacity(w);
        let mut col_f = Vec::with_capacity(w);
        for x in 0..w {
            let g = (x as f32 + ox) * inv_cell;
            let i = g.floor();
            col_i.push(i as u32);
            col_f.push(smooth(g - i));
        }
        Grid {
            gw,
            vals,
            inv_cell,
            oy,
            col_i,
            col_f,
            rows: RowCache::default(),
        }
    }

    /// Grid row `j` interpolated along x at columns `x0..x0 + into.len()`.
    fn interpolate_row(&self, j: usize, x0: usize, into: &mut [f32]) {
        let r = &self.vals[j * self.gw..(j + 1) * self.gw];
        let ci = &self.col_i[x0..x0 + into.len()];
        let cf = &self.col_f[x0..x0 + into.len()];
        for ((v, &i), &fx) in into.iter_mut().zip(ci).zip(cf) {
            let i = i as usize;
            *v = r[i] + (r[i + 1] - r[i]) * fx;
        }
    }

    /// out[k] += amp * noise(x0 + k, y).
    fn add_row(&mut self, y: usize, x0: usize, out: &mut [f32], amp: f32) {
        let g = (y as f32 + self.oy) * self.inv_cell;
        let j = g.floor() as usize;
        let fy = smooth(g - j as f32);
        let n = out.len();
        let mut rows = std::mem::take(&mut self.rows);
        let same_columns = rows.top.len() == n && rows.key.is_some_and(|(_, c)| c == x0);
        match rows.key {
            Some((cj, _)) if same_columns && cj == j => {}
            Some((cj, _)) if same_columns && cj + 1 == j => {
                std::mem::swap(&mut rows.top, &mut rows.bottom);
                self.interpolate_row(j + 1, x0, &mut rows.bottom);
            }
            _ => {
                rows.top.resize(n, 0.0);
                rows.bottom.resize(n, 0.0);
                self.interpolate_row(j, x0, &mut rows.top);
                self.interpolate_row(j + 1, x0, &mut rows.bottom);
            }
        }
        rows.key = Some((j, x0));
        for ((o, &t), &b) in out.iter_mut().zip(&rows.top).zip(&rows.bottom) {
            *o += amp * (t + (b - t) * fy);
        }
        self.rows = rows;
    }
}

/// Jittered-grid cellular (Worley) sites; the Voronoi edges form a polygonal
/// furrow network like the micro-relief of skin.
struct Cells {
    gw: usize,
    gh: usize,
    inv_cell: f32,
    /// site positions in px, offset by one cell so lookups never go negative
    sites: Vec<[f32; 2]>,
    ids: Vec<u32>,
    seed: u64,
}

impl Cells {
    fn new(rng: &mut Pcg64Mcg, w: usize, h: usize, cell: f32) -> Cells {
        let gw = (w as f32 / cell).ceil() as usize + 4;
        let gh = (h as f32 / cell).ceil() as usize + 4;
        let mut sites = Vec::with_capacity(gw * gh);
        for j in 0..gh {
            for i in 0..gw {
                sites.push([
                    (i as f32 - 1.0 + uf32(rng, 0.1, 0.9)) * cell,
                    (j as f32 - 1.0 + uf32(rng, 0.1, 0.9)) * cell,
                ]);
            }
        }
        let ids = (0..(gw * gh) as u32).collect();
        Cells {
            gw,
            gh,
            inv_cell: 1.0 / cell,
            sites,
            ids,
            seed: rng.random(),
        }
    }

    /// Distance (px) to the nearest Voronoi edge and a per-edge weight in [0,1].
    #[inline]
    fn edge(&self, x: f32, y: f32) -> (f32, f32) {
        let ci = ((x * self.inv_cell) as isize + 1).clamp(1, self.gw as isize - 2) as usize;
        let cj = ((y * self.inv_cell) as isize + 1).clamp(1, self.gh as isize - 2) as usize;
        let (mut d1, mut d2) = (f32::MAX, f32::MAX);
        let (mut k1, mut k2) = (0usize, 0usize);
        for j in cj - 1..=cj + 1 {
            for i in ci - 1..=ci + 1 {
                let k = j * self.gw + i;
                let s = self.sites[k];
                let d = (s[0] - x) * (s[0] - x) + (s[1] - y) * (s[1] - y);
                if d < d1 {
                    d2 = d1;
                    k2 = k1;
                    d1 = d;
                    k1 = k;
                } else if d < d2 {
                    d2 = d;
                    k2 = k;
                }
            }
        }
        let (s1, s2) = (self.sites[k1], self.sites[k2]);
        let sep = ((s1[0] - s2[0]).powi(2) + (s1[1] - s2[1]).powi(2))
            .sqrt()
            .max(1e-3);
        let (a, b) = (
            self.ids[k1].min(self.ids[k2]) as u64,
            self.ids[k1].max(self.ids[k2]) as u64,
        );
        let hsh = mix64(self.seed ^ (a << 32) ^ b);
        let u = (hsh >> 40) as f32 / 16_777_216.0;
        // a loose network: about a third of the edges are faint or missing
        let wgt = if u < 0.33 {
            0.15 * u / 0.33
        } else {
            0.45 + 0.55 * (u - 0.33) / 0.67
        };
        ((d2 - d1) / (2.0 * sep), wgt)
    }
}

// ---------------------------------------------------------------------------
// Strokes (cracks, hair stubs, hairs), rendered per segment in their boxes
// ---------------------------------------------------------------------------

struct Stroke {
    pts: Vec<[f32; 2]>,
    /// Half-width per point.
    hw: Vec<f32>,
    /// Strength per point (0..1).
    st: Vec<f32>,
}

struct StrokeField {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
    /// Signed distance to the stroke edge (negative inside).
    sd: Vec<f32>,
    st: Vec<f32>,
    /// |distance to centre line| / half-width.
    across: Vec<f32>,
    /// Half-width at the nearest point of the centre line.
    hw: Vec<f32>,
}

impl StrokeField {
    /// The pixel's coverage: the overlap of the pixel's span [d − ½, d + ½] across the stroke
    /// with the stroke's [−hw, hw] (d the distance to the centre line). For strokes at least a
    /// pixel wide that is ½ − (d − hw), clamped to [0, 1]; narrower ones cover 2·hw at most, so
    /// a wedge's darkness falls to nothing at its tip.
    #[inline]
    fn cov(&self, i: usize) -> f32 {
        let hw = self.hw[i];
        let d = self.sd[i] + hw;
        ((d + 0.5).min(hw) - (d - 0.5).max(-hw)).clamp(0.0, 1.0)
    }
}

fn stroke_field(s: &Stroke, fw: usize, fh: usize) -> Option<StrokeField> {
    if s.pts.len() < 2 {
        return None;
    }
    let pad = s.hw.iter().cloned().fold(0.0f32, f32::max) + 2.0;
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in &s.pts {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    let x0 = (xmin - pad).floor().max(0.0) as usize;
    let y0 = (ymin - pad).floor().max(0.0) as usize;
    let x1 = ((xmax + pad).ceil().min(fw as f32 - 1.0)).max(0.0) as usize;
    let y1 = ((ymax + pad).ceil().min(fh as f32 - 1.0)).max(0.0) as usize;
    if x1 < x0 || y1 < y0 || xmin - pad > fw as f32 || ymin - pad > fh as f32 {
        return None;
    }
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut f = StrokeField {
        x0,
        y0,
        w,
        h,
        sd: vec![f32::INFINITY; w * h],
        st: vec![0.0; w * h],
        across: vec![1.0; w * h],
        hw: vec![0.0; w * h],
    };
    for k in 0..s.pts.len() - 1 {
        let (p, q) = (s.pts[k], s.pts[k + 1]);
        let (hp, hq) = (s.hw[k], s.hw[k + 1]);
        let (sp, sq) = (s.st[k], s.st[k + 1]);
        let r = hp.max(hq) + 1.5;
        let bx0 = ((p[0].min(q[0]) - r).floor().max(x0 as f32)) as usize;
        let by0 = ((p[1].min(q[1]) - r).floor().max(y0 as f32)) as usize;
        let bx1e = (p[0].max(q[0]) + r).ceil().min(x1 as f32);
        let by1e = (p[1].max(q[1]) + r).ceil().min(y1 as f32);
        if bx1e < bx0 as f32 || by1e < by0 as f32 {
            continue;
        }
        let (bx1, by1) = (bx1e as usize, by1e as usize);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let l2 = dx * dx + dy * dy;
        for y in by0..=by1 {
            for x in bx0..=bx1 {
                let (rx, ry) = (x as f32 - p[0], y as f32 - p[1]);
                let t = if l2 > 0.0 {
                    ((rx * dx + ry * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (rx - t * dx, ry - t * dy);
                let dist = (ex * ex + ey * ey).sqrt();
                let hw = hp + (hq - hp) * t;
                let sdv = dist - hw;
                let i = (y - y0) * w + (x - x0);
                if sdv < f.sd[i] {
                    f.sd[i] = sdv;
                    f.st[i] = sp + (sq - sp) * t;
                    f.across[i] = dist / hw.max(0.3);
                    f.hw[i] = hw;
                }
            }
        }
    }
    Some(f)
}

/// Multiplies a scalar plane by 1 + cov*st*(target-1) along the stroke.
fn apply_stroke_scalar(plane: &mut [f32], fw: usize, fh: usize, s: &Stroke, target: f32) {
    let Some(f) = stroke_field(s, fw, fh) else {
        return;
    };
    for j in 0..f.h {
        for i in 0..f.w {
            let k = j * f.w + i;
            let c = f.cov(k) * f.st[k];
            if c > 0.0 {
                plane[(f.y0 + j) * fw + f.x0 + i] *= 1.0 + c * (target - 1.0);
            }
        }
    }
}

/// Quadratic Bézier sampled every ~`step` px.
fn bezier(p0: [f64; 2], p1: [f64; 2], p2: [f64; 2], step: f64) -> Vec<[f32; 2]> {
    let len =
        ((p1[0] - p0[0]).hypot(p1[1] - p0[1]) + (p2[0] - p1[0]).hypot(p2[1] - p1[1])).max(1.0);
    let n = (len / step).ceil().max(2.0) as usize;
    (0..=n)
        .map(|k| {
            let t = k as f64 / n as f64;
            let (a, b, c) = ((1.0 - t) * (1.0 - t), 2.0 * t * (1.0 - t), t * t);
            [
                (a * p0[0] + b * p1[0] + c * p2[0]) as f32,
                (a * p0[1] + b * p1[1] + c * p2[1]) as f32,
            ]
        })
        .collect()
}

/// Signed distance of a point to a stroke edge (negative = under the stroke).
fn stroke_sdist(s: &Stroke, x: f64, y: f64) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..s.pts.len().saturating_sub(1) {
        let (p, q) = (s.pts[k], s.pts[k + 1]);
        let (px, py, qx, qy) = (p[0] as f64, p[1] as f64, q[0] as f64, q[1] as f64);
        let (dx, dy) = (qx - px, qy - py);
        let l2 = dx * dx + dy * dy;
        let (rx, ry) = (x - px, y - py);
        let t = if l2 > 0.0 {
            ((rx * dx + ry * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (rx - t * dx).hypot(ry - t * dy);
        let hw = s.hw[k] as f64 + (s.hw[k + 1] as f64 - s.hw[k] as f64) * t;
        best = best.min(d - hw);
    }
    best
}

// ---------------------------------------------------------------------------
// Rendering
// ---------------------------------------------------------------------------

/// Internal switches for tests (the public API always renders everything).
#[derive(Debug, Clone, Copy)]
struct Knobs {
    texture: bool,
    occluders: bool,
    illumination: bool,
    shading: bool,
    decorations: bool,
    blur: bool,
    noise: bool,
}

impl Knobs {
    const FULL: Knobs = Knobs {
        texture: true,
        occluders: true,
        illumination: true,
        shading: true,
        decorations: true,
        blur: true,
        noise: true,
    };
}

struct Planes {
    w: usize,
    h: usize,
    ch: [Vec<f32>; 3],
}

struct NoiseParams {
    seed: u64,
    read_sigma: f32,
    shot_k: f32,
    enabled: bool,
}

struct Rendered {
    planes: Planes,
    truth: Truth,
    /// The exact hole coverage mask, in the frame before any crop (used by the tests).
    #[allow(dead_code)]
    cov: Coverage,
    /// The rim, in the frame before any crop (used by the tests).
    #[allow(dead_code)]
    rim: Rim,
    /// The crop and shrink applied, if any (used by the tests).
    #[allow(dead_code)]
    reframe: Option<Reframe>,
    /// Every crack drawn, in the frame before any crop (used by the tests).
    #[allow(dead_code)]
    cracks: Vec<DrawnCrack>,
    noise: NoiseParams,
    /// Nominal contrast: hole/tissue (bright field) or tissue/hole (dark field).
    #[allow(dead_code)]
    contrast: f64,
}

fn frame_size(rng: &mut Pcg64Mcg, opts: &SynthOptions) -> (usize, usize) {
    let k: u32 = rng.random_range(320..=512);
    let (w, h) = match (opts.width, opts.height) {
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, (w as u64 * 3 / 4) as u32),
        (None, Some(h)) => ((h as u64 * 4 / 3) as u32, h),
        (None, None) => (4 * k, 3 * k),
    };
    (w.max(64) as usize, h.max(48) as usize)
}

struct Hole {
    ellipse: Ellipse,
    px_per_mm: f64,
    r1_mm: f64,
    r2_mm: f64,
    area_mm2: f64,
}

fn choose_hole(rng: &mut Pcg64Mcg, w: usize, h: usize, vel_idx: usize) -> Hole {
    let (lo, hi) = AREA_RANGES_MM2[vel_idx];
    let area = uf(rng, lo, hi);
    let q = uf(rng, 0.55, 0.95);
    let r1_mm = (area / (PI * q)).sqrt();
    let r2_mm = q * r1_mm;
    let (wf, hf) = (w as f64, h as f64);
    let margin = 0.06 * hf;
    let mut frac_hi = 0.74;
    let mut attempt = 0;
    loop {
        let frac = uf(rng, 0.34f64.min(frac_hi), frac_hi);
        let angle = uf(rng, 0.0, 180.0);
        let r1_px = frac * hf / 2.0;
        let px_per_mm = r1_px / r1_mm;
        let r2_px = r2_mm * px_per_mm;
        let mut e = Ellipse::new(0.0, 0.0, r1_px, r2_px, angle.to_radians());
        let (ex, ey) = e.half_extents();
        if (2.0 * (ex + margin) <= wf && 2.0 * (ey + margin) <= hf) || frac_hi < 0.05 {
            e.center_x_px = uf(rng, ex + margin, (wf - ex - margin).max(ex + margin));
            e.center_y_px = uf(rng, ey + margin, (hf - ey - margin).max(ey + margin));
            return Hole {
                ellipse: e,
                px_per_mm,
                r1_mm,
                r2_mm,
                area_mm2: PI * r1_mm * r2_mm,
            };
        }
        attempt += 1;
        if attempt % 16 == 0 {
            // Only for unusual user-given aspect ratios: shrink until it fits.
            frac_hi *= 0.9;
        }
    }
}

fn luma(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

fn with_luma(c: [f32; 3], target: f32) -> [f32; 3] {
    let k = target / luma(c).max(1e-6);
    [c[0] * k, c[1] * k, c[2] * k]
}

/// The hole's colour against the tissue's.
struct Appearance {
    /// Nominal contrast: hole/tissue (bright field) or tissue/hole (dark field).
    contrast: f64,
    tissue_rgb: [f32; 3],
    hole_rgb: [f32; 3],
}

impl Appearance {
    /// Sign of "hole-like" features: cracks pull tissue towards the hole level.
    fn hole_over_tissue(&self) -> f32 {
        luma(self.hole_rgb) / luma(self.tissue_rgb)
    }
}

fn appearance(ar: &mut Pcg64Mcg, hard: bool, dark_field: bool) -> Appearance {
    let contrast = if hard {
        uf(ar, 0.43, 0.57)
    } else {
        uf(ar, 0.16, 0.34)
    };
    let base_bf = [
        0.86 * uf32(ar, 0.97, 1.03),
        0.67 * uf32(ar, 0.95, 1.05),
        0.55 * uf32(ar, 0.92, 1.08),
    ];
    let (tissue_rgb, hole_rgb) = if !dark_field {
        let t = with_luma(base_bf, uf32(ar, 0.60, 0.70));
        let tint = if hard {
            [1.12, 0.93, 0.92]
        } else {
            [1.25, 0.86, 0.80]
        };
        let hc = [
            base_bf[0] * tint[0],
            base_bf[1] * tint[1],
            base_bf[2] * tint[2],
        ];
        (t, with_luma(hc, luma(t) * contrast as f32))
    } else {
        let hole_l = uf32(ar, 0.58, 0.72);
        let t = with_luma([0.62, 0.44, 0.40], hole_l * contrast as f32);
        (t, with_luma([0.98, 0.90, 0.86], hole_l))
    };
    Appearance {
        contrast,
        tissue_rgb,
        hole_rgb,
    }
}

/// The ring around the rim: the standard frames' flush ring (its draws always made, from
/// stream 4, so that frames without the newer options stay as they were), or for irregular
/// rims one at a distance (stream 17).
fn choose_ring(fseed: u64, opts: &SynthOptions, kn: Knobs, r1_px: f64) -> Ring {
    let mut rr = rng_for(fseed, 4);
    let rim_on = rr.random_bool(0.65) && kn.decorations;
    let width_px = uf32(&mut rr, 4.0, 25.0);
    let gain = uf32(&mut rr, 0.05, 0.20);
    if !kn.decorations {
        Ring::Off
    } else if opts.irregular {
        Ring::draw_offset(&mut rng_for(fseed, STREAM_RING), r1_px)
    } else if rim_on {
        Ring::Flush { width_px, gain }
    } else {
        Ring::Off
    }
}

/// What a frame shows, drawn before anything is painted: its size, the hole and its rim, the
/// colours and the ring around the rim. Every choice has its own random stream.
struct Scene {
    fseed: u64,
    w: usize,
    h: usize,
    /// Index into [`VELOCITIES_MM_S`] and the per-velocity tables.
    vel_idx: usize,
    hole: Hole,
    rim: Rim,
    geo: Geo,
    look: Appearance,
    ring: Ring,
}

impl Scene {
    fn choose(fseed: u64, index: u32, opts: &SynthOptions, kn: Knobs) -> Scene {
        let (w, h) = frame_size(&mut rng_for(fseed, 1), opts);
        let vel_idx = (index % 4) as usize;
        let hole = choose_hole(&mut rng_for(fseed, 2), w, h, vel_idx);
        let rim = if opts.irregular {
            let shape = RimShape::draw(&mut rng_for(fseed, STREAM_RIM_SHAPE));
            Rim::irregular(hole.ellipse, shape)
        } else {
            Rim::exact(hole.ellipse)
        };
        let look = appearance(&mut rng_for(fseed, 3), opts.hard, opts.bright_hole);
        Scene {
            fseed,
            w,
            h,
            vel_idx,
            geo: Geo::new(&hole.ellipse),
            ring: choose_ring(fseed, opts, kn, hole.ellipse.r1_px),
            hole,
            rim,
            look,
        }
    }

    /// The features the options and the rim give the frame, before anything is drawn.
    fn base_features(&self, opts: &SynthOptions) -> Vec<&'static str> {
        let mut features = Vec::new();
        if opts.bright_hole {
            features.push("bright_hole");
        }
        if opts.hard {
            features.push("low_contrast");
        }
        if let Some(shape) = self.rim.shape() {
            features.push("irregular_rim");
            features.extend(shape.bump_name());
        }
        features
    }
}

/// The skin's texture: base grain, wrinkles, pores and follicles, kept clear of the rim and
/// its ring.
fn skin_texture(alb: &mut [f32], scene: &Scene, features: &mut Vec<&'static str>) {
    let (w, h, fseed) = (scene.w, scene.h, scene.fseed);
    let (rim, ring) = (&scene.rim, &scene.ring);
    let keep_out =
        |x: f64, y: f64, r: f64| -> bool { rim.sdist(x, y) < r + ring.keep_clear_px() + 8.0 };
    texture_base(alb, w, h, &mut rng_for(fseed, 5));
    wrinkles(alb, w, h, &mut rng_for(fseed, 6), &scene.geo);
    features.push("wrinkles");
    pores(alb, (w, h), &keep_out, &mut rng_for(fseed, 7));
    features.push("pores");
    let stubs = follicles(alb, (w, h), &keep_out, &mut rng_for(fseed, 8));
    features.push("follicles");
    if stubs > 0 {
        features.push("hair_stubs");
    }
}

/// The tissue's albedo (1 = plain tissue) and the cracks drawn into it: texture, cracks, the
/// ring around the rim and, beside an irregular rim, wrinkles.
fn tissue_albedo(
    scene: &Scene,
    kn: Knobs,
    dark_field: bool,
    features: &mut Vec<&'static str>,
) -> (Vec<f32>, Vec<DrawnCrack>) {
    let (w, h, fseed) = (scene.w, scene.h, scene.fseed);
    let (rim, r1) = (&scene.rim, scene.hole.ellipse.r1_px);
    let mut alb = vec![1.0f32; w * h];
    if kn.texture {
        skin_texture(&mut alb, scene, features);
    }
    let mut drawn_cracks = Vec::new();
    if kn.decorations {
        let target = 1.0 + (scene.look.hole_over_tissue() - 1.0) * 0.75;
        let px_per_mm = scene.hole.px_per_mm;
        let mut cr = rng_for(fseed, 9);
        let vel_idx = scene.vel_idx;
        drawn_cracks = cracks(
            &mut alb,
            (w, h),
            rim,
            r1,
            px_per_mm,
            vel_idx,
            target,
            &mut cr,
        );
        if !drawn_cracks.is_empty() {
            features.push("cracks");
        }
    }
    compressed_ring(&mut alb, (w, h), rim, &scene.ring, dark_field);
    features.extend(scene.ring.feature(dark_field));
    if kn.decorations && rim.shape().is_some() {
        let mut wr = rng_for(fseed, STREAM_RIM_WRINKLES);
        if rim_wrinkles(&mut alb, (w, h), rim, r1, &mut wr) > 0 {
            features.push("rim_wrinkles");
        }
    }
    (alb, drawn_cracks)
}

/// The hole over the tissue, then the flap and hairs that hide part of its rim (hard frames):
/// the exact coverage mask, the visible fraction of the rim and which perimeter samples are
/// hidden.
fn hole_and_occluders(
    ch: &mut [Vec<f32>; 3],
    scene: &Scene,
    opts: &SynthOptions,
    kn: Knobs,
    features: &mut Vec<&'static str>,
) -> (Coverage, f64, Vec<bool>) {
    let (w, h, fseed) = (scene.w, scene.h, scene.fseed);
    let (hard, dark_field) = (opts.hard, opts.bright_hole);
    let cov = scene.rim.coverage();
    let hole_draw = HoleDraw {
        geo: &scene.geo,
        rim: &scene.rim,
        cov: &cov,
        hole_rgb: scene.look.hole_rgb,
        hard,
        dark_field,
        kn,
    };
    if composite_hole(ch, (w, h), &hole_draw, &mut rng_for(fseed, 11)) {
        features.push("highlights");
    }
    let tissue_rgb = scene.look.tissue_rgb;
    let occlude = hard && kn.occluders;
    let geo = &scene.geo;
    let (visible_fraction, hidden) = occlude_rim(
        ch,
        (w, h),
        geo,
        occlude,
        tissue_rgb,
        dark_field,
        fseed,
        features,
    );
    (cov, visible_fraction, hidden)
}

/// Uneven illumination and vignetting (dark corners on hard frames).
fn illumination(
    ch: &mut [Vec<f32>; 3],
    scene: &Scene,
    hard: bool,
    features: &mut Vec<&'static str>,
) {
    let mut ir = rng_for(scene.fseed, 14);
    illuminate(ch, scene.w, scene.h, hard, scene.look.contrast, &mut ir);
    features.push("vignette");
    if hard {
        features.push("dark_corners");
    }
}

/// The frame cut and shrunk as `--tight` and `--small` ask, and its truth in the final pixels.
fn reframe_and_truth(
    ch: [Vec<f32>; 3],
    scene: &Scene,
    index: u32,
    opts: &SynthOptions,
    occlusion: (f64, &[bool]),
    drawn_cracks: &[DrawnCrack],
    mut features: Vec<&'static str>,
) -> (Planes, Option<Reframe>, Truth) {
    let (w, h) = (scene.w, scene.h);
    let kind = ReframeKind {
        tight: opts.tight,
        small: opts.small,
    };
    let reframe = Reframe::choose(
        &mut rng_for(scene.fseed, STREAM_REFRAME),
        kind,
        (w, h),
        scene.rim.bounding_box(),
        scene.hole.ellipse.r1_px,
    );
    let planes = Planes { w, h, ch };
    let planes = match &reframe {
        Some(r) => r.apply(&planes),
        None => planes,
    };
    if opts.tight {
        features.push("tight_crop");
    }
    if opts.small {
        features.push("small");
    }
    let (visible_fraction, hidden) = occlusion;
    let final_size = (planes.w, planes.h);
    let crack_truth = crack_truth(
        drawn_cracks,
        hidden,
        reframe.as_ref(),
        final_size,
        &mut features,
    );
    let truth = hole_truth(
        index,
        VELOCITIES_MM_S[scene.vel_idx],
        &scene.hole,
        &scene.rim,
        reframe.as_ref(),
        FrameFacts {
            visible_fraction,
            hard: opts.hard,
            features: features.join(";"),
            cracks: crack_truth,
        },
    );
    (planes, reframe, truth)
}

fn render_core(seed: u64, index: u32, opts: &SynthOptions, kn: Knobs) -> Rendered {
    let fseed = frame_seed(seed, index, opts);
    let scene = Scene::choose(fseed, index, opts, kn);
    let (w, h) = (scene.w, scene.h);
    let mut features = scene.base_features(opts);
    let (alb, drawn_cracks) = tissue_albedo(&scene, kn, opts.bright_hole, &mut features);
    let tissue_rgb = scene.look.tissue_rgb;
    let mut ch = colour_tissue(&alb, (w, h), tissue_rgb, kn, &mut rng_for(fseed, 10));
    drop(alb);
    let (cov, visible_fraction, hidden) =
        hole_and_occluders(&mut ch, &scene, opts, kn, &mut features);
    if kn.illumination {
        illumination(&mut ch, &scene, opts.hard, &mut features);
    }

    // ---- optics -----------------------------------------------------------------
    let mut or = rng_for(fseed, 15);
    let sigma = uf32(&mut or, 0.7, 1.8);
    if kn.blur {
        let kernel = gaussian_kernel(sigma, RENDER_RADIUS_SIGMAS);
        let mut tmp = vec![0f32; w * h];
        for plane in ch.iter_mut() {
            blur_separable(plane, &mut tmp, w, h, &kernel);
        }
    }
    let noise = NoiseParams {
        seed: mix64(fseed ^ 0x5EED),
        read_sigma: uf32(&mut or, 0.005, 0.02),
        shot_k: uf32(&mut or, 2e-5, 8e-5),
        enabled: kn.noise,
    };

    let occlusion = (visible_fraction, hidden.as_slice());
    let (planes, reframe, truth) =
        reframe_and_truth(ch, &scene, index, opts, occlusion, &drawn_cracks, features);
    Rendered {
        planes,
        truth,
        cov,
        rim: scene.rim,
        reframe,
        cracks: drawn_cracks,
        noise,
        contrast: scene.look.contrast,
    }
}

/// Darker pores scattered over the tissue, kept clear of the rim.
fn pores(
    alb: &mut [f32],
    (w, h): (usize, usize),
    keep_out: &dyn Fn(f64, f64, f64) -> bool,
    pr: &mut Pcg64Mcg,
) {
    let (wf, hf) = (w as f32, h as f32);
    let n_pores = ((wf * hf / 3.0e6) * uf32(pr, 40.0, 140.0)).round() as usize + 20;
    for _ in 0..n_pores {
        let x = uf(pr, 0.0, w as f64);
        let y = uf(pr, 0.0, h as f64);
        let r = 2.0 + 6.0 * pr.random::<f64>().powi(2);
        let depth = uf32(pr, 0.15, 0.45);
        let elong = uf32(pr, 1.0, 1.5);
        let ang = uf32(pr, 0.0, std::f32::consts::PI);
        if keep_out(x, y, r + 2.0) {
            continue;
        }
        stamp_spot(
            alb, w, h, x as f32, y as f32, r as f32, elong, ang, depth, 0.0,
        );
    }
}

/// Hair follicles, some with a cut hair stub lying along a common direction; returns the
/// number of stubs.
fn follicles(
    alb: &mut [f32],
    (w, h): (usize, usize),
    keep_out: &dyn Fn(f64, f64, f64) -> bool,
    fr: &mut Pcg64Mcg,
) -> usize {
    let n_fol = fr.random_range(3..=12usize);
    let lay = uf32(fr, 0.0, 2.0 * std::f32::consts::PI);
    let mut stubs = 0;
    for _ in 0..n_fol {
        let x = uf(fr, 0.0, w as f64);
        let y = uf(fr, 0.0, h as f64);
        let r = uf(fr, 7.0, 15.0);
        let depth = uf32(fr, 0.35, 0.6);
        let elong = uf32(fr, 1.0, 1.4);
        let ang = uf32(fr, 0.0, std::f32::consts::PI);
        let stub = fr.random_bool(0.55);
        let sdir = lay + 0.3 * gauss(fr) as f32;
        let slen = uf32(fr, 12.0, 45.0);
        let shw = uf32(fr, 1.0, 2.0);
        if keep_out(x, y, 1.6 * r) {
            continue;
        }
        stamp_spot(
            alb, w, h, x as f32, y as f32, r as f32, elong, ang, depth, 0.12,
        );
        if stub {
            let (ex, ey) = (
                x + (slen * sdir.cos()) as f64,
                y + (slen * sdir.sin()) as f64,
            );
            if keep_out(ex, ey, shw as f64 + 2.0) {
                continue;
            }
            let n = 8;
            let s = Stroke {
                pts: (0..=n)
                    .map(|k| {
                        let t = k as f32 / n as f32;
                        [
                            x as f32 + t * (ex - x) as f32,
                            y as f32 + t * (ey - y) as f32,
                        ]
                    })
                    .collect(),
                hw: (0..=n)
                    .map(|k| shw * (1.0 - 0.6 * k as f32 / n as f32))
                    .collect(),
                st: vec![0.8; n + 1],
            };
            apply_stroke_scalar(alb, w, h, &s, 0.3);
            stubs += 1;
        }
    }
    stubs
}

/// Cracks per frame at each of [`VELOCITIES_MM_S`] (inclusive ranges): more at low velocity.
const CRACK_COUNTS: [(usize, usize); 4] = [(3, 7), (2, 5), (1, 3), (0, 2)];
/// The shortest crack, as a fraction of the hole's r1.
const CRACK_MIN_LENGTH_R1: f64 = 0.05;
/// The longest crack at each velocity, as a fraction of r1: with two cracks opposite each other
/// along the major axis, 0.6·r1 each gives a span of 3.2·r1, about 1.5× the hole's diameter as
/// Azar et al. report at slow insertion; faster insertions tear less.
const CRACK_MAX_LENGTH_R1: [f64; 4] = [0.60, 0.45, 0.35, 0.25];
/// Full width of a crack at the rim (px), at [`CRACK_REFERENCE_PX_PER_MM`]; it scales with the
/// frame's resolution, within [`CRACK_WIDTH_SCALE`].
const CRACK_WIDTH_PX: (f64, f64) = (1.5, 6.0);
/// The resolution at which [`CRACK_WIDTH_PX`] holds (about the default frames' median).
const CRACK_REFERENCE_PX_PER_MM: f64 = 300.0;
/// Bounds of the width's scale factor px_per_mm / [`CRACK_REFERENCE_PX_PER_MM`].
const CRACK_WIDTH_SCALE: (f64, f64) = (0.5, 1.5);
/// A crack is at least this many times as long as it is wide at the rim: a wedge, not a notch.
const CRACK_MIN_ASPECT: f64 = 3.0;
/// How far each stroke starts inside the rim (px), so that it joins the hole without a gap;
/// the hole covers that part, and the truth starts on the rim.
const CRACK_JOIN_PX: f64 = 2.5;
/// Step of a crack's centre line (px).
const CRACK_STEP_PX: f64 = 1.5;
/// Largest angle between a crack's first step and the rim's normal (rad).
const CRACK_MAX_DEVIATION_RAD: f64 = 0.45;
/// Largest total turn of a crack from its start to its tip (rad): gentle curvature.
const CRACK_MAX_TURN_RAD: f64 = 0.35;
/// Standard deviation of the random wiggle of a crack's direction over its whole length (rad).
const CRACK_WIGGLE_RAD: f64 = 0.08;
/// Least distance between two cracks' starts, as a fraction of r1: they stay apart, so each
/// has one start and one tip.
const CRACK_MIN_SEPARATION_R1: f64 = 0.25;

/// One drawn crack: its truth (source-frame px) and the rim parameter it leaves from.
#[derive(Debug, Clone)]
struct DrawnCrack {
    crack: Crack,
    /// The rim's parametric angle at the start.
    t: f64,
    /// The centre line from the start to the tip (source-frame px; used by the tests).
    #[cfg_attr(not(test), allow(dead_code))]
    path: Vec<(f64, f64)>,
}

/// Radial cracks from the rim outwards, as needle tears in skin look: each starts on the rim,
/// runs outwards roughly along the rim's normal with a gentle curve, and is a dark wedge of
/// constant darkness (`target`: towards the hole's level) whose full width falls linearly from
/// its width at the rim to zero at its tip. More and longer at low velocity (see
/// [`CRACK_COUNTS`], [`CRACK_MAX_LENGTH_R1`]).
///
/// Returns each crack's truth: the start where the centre line leaves the rim (the stroke
/// itself begins [`CRACK_JOIN_PX`] inside it), the tip where the width reaches zero, the
/// length of the centre line between them and the mean full width over it (half the width at
/// the rim, for a linear taper).
#[allow(clippy::too_many_arguments)]
fn cracks(
    alb: &mut [f32],
    (w, h): (usize, usize),
    rim: &Rim,
    r1_px: f64,
    px_per_mm: f64,
    vel_idx: usize,
    target: f32,
    cr: &mut Pcg64Mcg,
) -> Vec<DrawnCrack> {
    let (lo, hi) = CRACK_COUNTS[vel_idx];
    let n = cr.random_range(lo..=hi);
    let width_scale =
        (px_per_mm / CRACK_REFERENCE_PX_PER_MM).clamp(CRACK_WIDTH_SCALE.0, CRACK_WIDTH_SCALE.1);
    let mut drawn: Vec<DrawnCrack> = Vec::with_capacity(n);
    for _ in 0..n {
        // A start clear of the others (a few tries, else this crack is not drawn).
        let Some(t) = (0..8).map(|_| uf(cr, 0.0, 2.0 * PI)).find(|&t| {
            let p = rim.point(t);
            drawn.iter().all(|d| {
                let q = d.crack.start_px;
                (p.0 - q.0).hypot(p.1 - q.1) >= CRACK_MIN_SEPARATION_R1 * r1_px
            })
        }) else {
            continue;
        };
        let width = uf(cr, CRACK_WIDTH_PX.0, CRACK_WIDTH_PX.1) * width_scale;
        let fraction = uf(cr, CRACK_MIN_LENGTH_R1, CRACK_MAX_LENGTH_R1[vel_idx]);
        let length = (fraction * r1_px).max(CRACK_MIN_ASPECT * width);
        let deviation = (0.2 * gauss(cr)).clamp(-CRACK_MAX_DEVIATION_RAD, CRACK_MAX_DEVIATION_RAD);
        let turn = uf(cr, -CRACK_MAX_TURN_RAD, CRACK_MAX_TURN_RAD);
        let strength = uf32(cr, 0.7, 1.0);
        let (crack, stroke) = crack_path(rim, t, (deviation, turn), length, width, strength, cr);
        apply_stroke_scalar(alb, w, h, &stroke, target);
        let path = stroke.pts[1..]
            .iter()
            .map(|p| (p[0] as f64, p[1] as f64))
            .collect();
        drawn.push(DrawnCrack { crack, t, path });
    }
    drawn
}

/// A crack's centre line from the rim point at `t`, as its truth and the stroke that draws it:
/// the first step leaves at `deviation` from the rim's normal, the direction turns by `turn`
/// evenly over the length with a small random wiggle, and the half-width falls linearly from
/// `width / 2` on the rim to 0 at the tip. The stroke's first point lies [`CRACK_JOIN_PX`]
/// inside the rim, along the normal, at the full width.
fn crack_path(
    rim: &Rim,
    t: f64,
    (deviation, turn): (f64, f64),
    length: f64,
    width: f64,
    strength: f32,
    cr: &mut Pcg64Mcg,
) -> (Crack, Stroke) {
    let start = rim.point(t);
    let (nx, ny) = rim.normal(t);
    let steps = (length / CRACK_STEP_PX).ceil().max(2.0) as usize;
    let ds = length / steps as f64;
    let wiggle = CRACK_WIGGLE_RAD / (steps as f64).sqrt();
    let half = 0.5 * width;
    let mut stroke = Stroke {
        pts: vec![[
            (start.0 - CRACK_JOIN_PX * nx) as f32,
            (start.1 - CRACK_JOIN_PX * ny) as f32,
        ]],
        hw: vec![half as f32],
        st: vec![strength],
    };
    let (mut x, mut y) = start;
    let mut dir = ny.atan2(nx) + deviation;
    let mut path = 0.0;
    for k in 0..=steps {
        stroke.pts.push([x as f32, y as f32]);
        stroke
            .hw
            .push((half * (1.0 - k as f64 / steps as f64)) as f32);
        stroke.st.push(strength);
        if k == steps {
            break;
        }
        let (sx, sy) = (ds * dir.cos(), ds * dir.sin());
        x += sx;
        y += sy;
        path += sx.hypot(sy);
        dir += turn / steps as f64 + wiggle * gauss(cr);
    }
    let crack = Crack {
        start_px: start,
        tip_px: (x, y),
        length_px: path,
        // The mean of a linear taper from `width` to 0.
        width_px: half,
    };
    (crack, stroke)
}

/// The tissue's colour planes: albedo times the tissue colour, with a blotchy redness.
fn colour_tissue(
    alb: &[f32],
    (w, h): (usize, usize),
    tissue_rgb: [f32; 3],
    kn: Knobs,
    cr: &mut Pcg64Mcg,
) -> [Vec<f32>; 3] {
    let hf = h as f32;
    let mut ch = [vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]];
    let mut red = {
        let c = hf / uf32(cr, 3.0, 6.0);
        Grid::new(cr, w, h, c)
    };
    let mut red2 = {
        let c = uf32(cr, 30.0, 60.0);
        Grid::new(cr, w, h, c)
    };
    let amp = if kn.texture {
        uf32(cr, 0.04, 0.09)
    } else {
        0.0
    };
    let mut rrow = vec![0f32; w];
    for y in 0..h {
        rrow.iter_mut().for_each(|v| *v = 0.0);
        if amp > 0.0 {
            red.add_row(y, 0, &mut rrow, amp);
            red2.add_row(y, 0, &mut rrow, 0.4 * amp);
        }
        let o = y * w;
        for x in 0..w {
            let a = alb[o + x];
            let r = rrow[x];
            ch[0][o + x] = tissue_rgb[0] * a * (1.0 + 0.9 * r);
            ch[1][o + x] = tissue_rgb[1] * a * (1.0 - 0.35 * r);
            ch[2][o + x] = tissue_rgb[2] * a * (1.0 - 0.3 * r);
        }
    }
    ch
}

/// What [`composite_hole`] needs to know about the hole.
struct HoleDraw<'a> {
    geo: &'a Geo,
    rim: &'a Rim,
    cov: &'a Coverage,
    hole_rgb: [f32; 3],
    hard: bool,
    dark_field: bool,
    kn: Knobs,
}

/// Composites the hole (shaded, with mottling and highlights) over the tissue by its exact
/// coverage; returns whether highlights were drawn.
fn composite_hole(
    ch: &mut [Vec<f32>; 3],
    (w, h): (usize, usize),
    d: &HoleDraw,
    hr: &mut Pcg64Mcg,
) -> bool {
    let (geo, cov, kn) = (d.geo, d.cov, d.kn);
    let k_shade = if !kn.shading {
        0.0
    } else if d.hard {
        uf(hr, 0.2, 0.6)
    } else {
        uf(hr, 0.3, 0.8)
    };
    // bright field: darker towards the centre; dark field: brighter towards it
    let k_shade = if d.dark_field {
        -0.5 * k_shade
    } else {
        k_shade
    };
    let mut var_big = {
        let c = (geo.b as f32 * uf32(hr, 0.4, 0.9)).max(4.0);
        Grid::new(hr, w, h, c)
    };
    let mut var_fine = {
        let c = uf32(hr, 5.0, 12.0);
        Grid::new(hr, w, h, c)
    };
    let (va, vb) = if kn.texture {
        (uf32(hr, 0.06, 0.14), uf32(hr, 0.03, 0.06))
    } else {
        (0.0, 0.0)
    };
    let hl = if kn.decorations {
        highlights(d, hr)
    } else {
        vec![0f32; cov.w * cov.h]
    };
    let mut vrow = vec![0f32; cov.w];
    for j in 0..cov.h {
        let y = cov.y0 + j as i64;
        if y < 0 || y >= h as i64 {
            continue;
        }
        let yu = y as usize;
        // columns of the box inside the frame
        let xs = cov.x0.max(0) as usize;
        let xe = ((cov.x0 + cov.w as i64).min(w as i64)) as usize;
        if xe <= xs {
            continue;
        }
        let row = &mut vrow[..xe - xs];
        row.iter_mut().for_each(|v| *v = 0.0);
        if va > 0.0 {
            var_big.add_row(yu, xs, row, va);
            var_fine.add_row(yu, xs, row, vb);
        }
        for (k, x) in (xs..xe).enumerate() {
            let li = (x as i64 - cov.x0) as usize;
            let m = cov.m[j * cov.w + li];
            if m <= 0.0 {
                continue;
            }
            let r2 = geo.rho2(x as f64, y as f64).min(1.5);
            let shade = (1.0 + k_shade * (r2 - 0.5)) as f32 * (1.0 + row[k]);
            let hlv = hl[j * cov.w + li];
            let o = yu * w + x;
            for (c, plane) in ch.iter_mut().enumerate() {
                let hv = d.hole_rgb[c] * shade + hlv * [1.0, 0.97, 0.95][c];
                plane[o] = m * hv + (1.0 - m) * plane[o];
            }
        }
    }
    kn.decorations
}

/// 2–6 specular highlights inside the hole, clear of the rim (of its innermost dent, for an
/// irregular rim), on the coverage's box.
fn highlights(d: &HoleDraw, hr: &mut Pcg64Mcg) -> Vec<f32> {
    let (geo, cov) = (d.geo, d.cov);
    let mut hl = vec![0f32; cov.w * cov.h];
    let n = hr.random_range(2..=6usize);
    let clear = if d.hard { 2.5 } else { 4.0 };
    let amp_scale = if d.dark_field { 0.35 } else { 1.0 };
    let innermost = d.rim.stretch_bounds().0;
    for _ in 0..n {
        let sigma = uf(hr, 1.0, 3.5);
        let elong = uf(hr, 1.0, 2.2);
        let amp = uf32(hr, 0.25, 0.7) * amp_scale;
        let ang = uf(hr, 0.0, PI);
        let reach = 3.0 * sigma * elong;
        let rho_max = innermost - (clear + reach) / geo.b;
        let rho = rho_max.max(0.0) * hr.random::<f64>().sqrt();
        let t = uf(hr, 0.0, 2.0 * PI);
        if rho_max <= 0.0 {
            continue;
        }
        let (u, v) = (geo.a * rho * t.cos(), geo.b * rho * t.sin());
        let px = geo.cx + u * geo.c - v * geo.s;
        let py = geo.cy + u * geo.s + v * geo.c;
        let (sa, ca) = ang.sin_cos();
        let r = reach.ceil() as i64;
        for yy in (py.round() as i64 - r)..=(py.round() as i64 + r) {
            for xx in (px.round() as i64 - r)..=(px.round() as i64 + r) {
                let (dx, dy) = (xx as f64 - px, yy as f64 - py);
                let (lu, lv) = ((dx * ca + dy * sa) / elong, -dx * sa + dy * ca);
                let q = (lu * lu + lv * lv) / (sigma * sigma);
                if q > 9.0 {
                    continue;
                }
                let (li, lj) = (xx - cov.x0, yy - cov.y0);
                if li >= 0 && lj >= 0 && (li as usize) < cov.w && (lj as usize) < cov.h {
                    hl[lj as usize * cov.w + li as usize] += amp * (-0.5 * q).exp() as f32;
                }
            }
        }
    }
    hl
}

/// Hard frames: a flap and hairs over the rim. Returns the visible fraction of the (base
/// ellipse's) perimeter, by arc length, and which of its [`OCCLUSION_SAMPLES`] samples (at
/// parameters 2π(k + ½)/n) are hidden, and adds what it drew to `features`.
#[allow(clippy::too_many_arguments)]
fn occlude_rim(
    ch: &mut [Vec<f32>; 3],
    (w, h): (usize, usize),
    geo: &Geo,
    occlude: bool,
    tissue_rgb: [f32; 3],
    dark_field: bool,
    fseed: u64,
    features: &mut Vec<&str>,
) -> (f64, Vec<bool>) {
    let perim = perimeter_samples(geo, OCCLUSION_SAMPLES);
    let mut hidden = vec![false; perim.len()];
    if occlude {
        let mut fr = rng_for(fseed, 12);
        flap(ch, w, h, geo, &perim, &mut hidden, tissue_rgb, &mut fr);
        features.push("flap");
        let mut hr = rng_for(fseed, 13);
        let nh = hairs(ch, w, h, geo, &perim, &mut hidden, dark_field, &mut hr);
        if nh > 0 {
            features.push("hairs");
        }
    }
    let total: f64 = perim.iter().map(|p| p.2).sum();
    let vis: f64 = perim
        .iter()
        .zip(&hidden)
        .filter(|(_, h)| !**h)
        .map(|(p, _)| p.2)
        .sum();
    (vis / total, hidden)
}

/// Samples of the rim's perimeter on which occlusion is judged.
const OCCLUSION_SAMPLES: usize = 3600;

/// The cracks' truth in the final frame's pixels. Left out of it, though drawn:
/// - a crack whose start is hidden by the flap or a hair (hard frames): the picture does not
///   show where it leaves the rim (feature `crack_hidden`);
/// - a crack whose tip lies outside the final frame, cut by the frame's edge or a tight crop:
///   the picture does not show where it ends (feature `crack_cut`).
///
/// Points move with the crop and shrink as the ellipse does; lengths and widths shrink with the
/// frame.
fn crack_truth(
    drawn: &[DrawnCrack],
    hidden: &[bool],
    reframe: Option<&Reframe>,
    (w, h): (usize, usize),
    features: &mut Vec<&str>,
) -> Vec<Crack> {
    let n = hidden.len();
    let (mut any_hidden, mut any_cut) = (false, false);
    let mut kept = Vec::with_capacity(drawn.len());
    for d in drawn {
        let k = ((d.t.rem_euclid(2.0 * PI) / (2.0 * PI) * n as f64) as usize).min(n - 1);
        if hidden[k] {
            any_hidden = true;
            continue;
        }
        let c = reframe.map_or(d.crack, |r| r.map_crack(&d.crack));
        let inside = |(x, y): (f64, f64)| {
            (0.0..=(w - 1) as f64).contains(&x) && (0.0..=(h - 1) as f64).contains(&y)
        };
        if !inside(c.tip_px) {
            any_cut = true;
            continue;
        }
        kept.push(c);
    }
    if any_hidden {
        features.push("crack_hidden");
    }
    if any_cut {
        features.push("crack_cut");
    }
    kept
}

/// What the truth records about the drawing, beyond the geometry.
struct FrameFacts {
    visible_fraction: f64,
    hard: bool,
    features: String,
    /// The cracks' truth, in the final frame's pixels.
    cracks: Vec<Crack>,
}

/// The frame's truth, in the final frame's pixels: the base ellipse for an exact rim, the
/// least-squares ellipse of an irregular one, and the rim's exact area.
fn hole_truth(
    index: u32,
    velocity: f64,
    hole: &Hole,
    rim: &Rim,
    reframe: Option<&Reframe>,
    facts: FrameFacts,
) -> Truth {
    let fitted = rim.truth_ellipse();
    let shrink = reframe.map_or(1.0, |r| r.factor as f64);
    let ellipse = reframe.map_or(fitted, |r| r.map_ellipse(&fitted));
    let px_per_mm = hole.px_per_mm / shrink;
    let area_rim_px2 = rim.area_px2() / (shrink * shrink);
    let (r1_mm, r2_mm, area_mm2) = if rim.shape().is_none() {
        (hole.r1_mm, hole.r2_mm, hole.area_mm2)
    } else {
        let (r1, r2) = (fitted.r1_px / hole.px_per_mm, fitted.r2_px / hole.px_per_mm);
        (r1, r2, PI * r1 * r2)
    };
    Truth {
        file: format!("{}/hole_{:04}.jpg", velocity_dir(velocity), index),
        velocity_mm_s: velocity,
        ellipse,
        px_per_mm,
        r1_mm,
        r2_mm,
        area_mm2,
        area_rim_px2,
        area_rim_mm2: area_rim_px2 / (px_per_mm * px_per_mm),
        irregularity_pct: rim.irregularity_pct(&fitted),
        visible_fraction: facts.visible_fraction,
        hard: facts.hard,
        features: facts.features,
        cracks: facts.cracks,
    }
}

/// Multi-octave value noise + fine grain, added to the albedo (around 1).
fn texture_base(alb: &mut [f32], w: usize, h: usize, rng: &mut Pcg64Mcg) {
    let hf = h as f32;
    let cells = [hf / 3.5, hf / 9.0, 42.0, 17.0, 7.0, 3.2];
    let amps = [0.05, 0.05, 0.045, 0.04, 0.035, 0.03];
    let mut grids: Vec<(Grid, f32)> = cells
        .iter()
        .zip(amps)
        .map(|(&c, a)| {
            let cell = c * uf32(rng, 0.8, 1.25);
            (Grid::new(rng, w, h, cell), a * uf32(rng, 0.7, 1.3))
        })
        .collect();
    let grain = uf32(rng, 0.02, 0.045);
    let mut fast = Fast(rng.random());
    for y in 0..h {
        let row = &mut alb[y * w..(y + 1) * w];
        for (g, a) in &mut grids {
            g.add_row(y, 0, row, *a);
        }
        for v in row.iter_mut() {
            *v += grain * fast.sym_f32();
        }
    }
}

/// Thin darker curved lines forming a loose network: the edges of two
/// domain-warped Voronoi diagrams (major furrows and a finer mesh), with some
/// edges faded out.
fn wrinkles(alb: &mut [f32], w: usize, h: usize, rng: &mut Pcg64Mcg, geo: &Geo) {
    let hf = h as f32;
    let layers: Vec<(Cells, f32, f32)> = (0..2)
        .map(|k| {
            let (cell, strength, width) = if k == 0 {
                (
                    hf * uf32(rng, 0.10, 0.18),
                    uf32(rng, 0.12, 0.24),
                    uf32(rng, 1.6, 3.2),
                )
            } else {
                (
                    hf * uf32(rng, 0.035, 0.06),
                    uf32(rng, 0.06, 0.12),
                    uf32(rng, 0.9, 1.6),
                )
            };
            (Cells::new(rng, w, h, cell), strength, width)
        })
        .collect();
    // smooth domain warp makes the furrows gently curved
    let warp_cell = hf * uf32(rng, 0.06, 0.1);
    let warp_amp = warp_cell * uf32(rng, 0.3, 0.5);
    let mut wx = Grid::new(rng, w, h, warp_cell);
    let mut wy = Grid::new(rng, w, h, warp_cell);
    let mut modg = {
        let c = hf * uf32(rng, 0.15, 0.3);
        Grid::new(rng, w, h, c)
    };
    let (mut rx, mut ry, mut mrow) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
    let (ex, ey) = geo.half_extents();
    for y in 0..h {
        for r in [&mut rx, &mut ry, &mut mrow] {
            r.iter_mut().for_each(|v| *v = 0.0);
        }
        wx.add_row(y, 0, &mut rx, warp_amp);
        wy.add_row(y, 0, &mut ry, warp_amp);
        modg.add_row(y, 0, &mut mrow, 1.0);
        let yf = y as f32;
        let near_y = (y as f64 - geo.cy).abs() < ey + 12.0;
        let row = &mut alb[y * w..(y + 1) * w];
        for x in 0..w {
            let (px, py) = (x as f32 + rx[x], yf + ry[x]);
            let mut dark = 0.0f32;
            for (cells, strength, width) in &layers {
                let (d, wgt) = cells.edge(px, py);
                let t = d / (2.0 * width);
                if t < 1.0 {
                    let b = 1.0 - t * t;
                    dark = dark.max(strength * wgt * b * b);
                }
            }
            if dark > 0.0 {
                let mut m = (0.6 + 0.8 * mrow[x]).clamp(0.2, 1.0);
                // the stretched tissue right at the hole is smoother
                if near_y && (x as f64 - geo.cx).abs() < ex + 12.0 {
                    let d = geo.sdist(x as f64, y as f64) as f32;
                    m *= (0.4 + 0.06 * d).clamp(0.4, 1.0);
                }
                row[x] *= 1.0 - dark * m;
            }
        }
    }
}

/// Soft dark spot (pore/follicle): multiplies by 1 - depth*profile.
#[allow(clippy::too_many_arguments)]
fn stamp_spot(
    alb: &mut [f32],
    w: usize,
    h: usize,
    cx: f32,
    cy: f32,
    r: f32,
    elong: f32,
    ang: f32,
    depth: f32,
    halo: f32,
) {
    let reach = r * elong * if halo > 0.0 { 1.7 } else { 1.2 } + 1.0;
    let x0 = (cx - reach).floor().max(0.0) as usize;
    let y0 = (cy - reach).floor().max(0.0) as usize;
    let x1 = ((cx + reach).ceil() as usize).min(w - 1);
    let y1 = ((cy + reach).ceil() as usize).min(h - 1);
    let (sa, ca) = ang.sin_cos();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (dx, dy) = (x as f32 - cx, y as f32 - cy);
            let (u, v) = ((dx * ca + dy * sa) / elong, -dx * sa + dy * ca);
            let q = (u * u + v * v).sqrt() / r;
            let mut p = if q < 1.0 {
                (1.0 - q * q).powf(1.5)
            } else {
                0.0
            };
            if halo > 0.0 && q < 1.7 {
                p += halo * (1.0 - ((q - 1.0) / 0.7).powi(2)).max(0.0);
            }
            if p > 0.0 {
                alb[y * w + x] *= 1.0 - depth * p.min(1.0);
            }
        }
    }
}

/// A tissue flap covering the hole over 10–25 % of its perimeter: the part of
/// a disc that overlaps the hole (plus a short skirt outside it).
#[allow(clippy::too_many_arguments)]
fn flap(
    ch: &mut [Vec<f32>; 3],
    w: usize,
    h: usize,
    geo: &Geo,
    perim: &[(f64, f64, f64)],
    hidden: &mut [bool],
    tissue_rgb: [f32; 3],
    rng: &mut Pcg64Mcg,
) {
    let disc = FlapDisc::draw(geo, rng);
    for (k, p) in perim.iter().enumerate() {
        if disc.covers(p.0, p.1) {
            hidden[k] = true;
        }
    }
    let mut look = FlapLook::draw(rng, w, h);
    let Some(window) = disc.window(geo, w, h) else {
        return;
    };
    look.paint(ch, w, geo, &disc, window, tissue_rgb);
}

/// The flap's disc and its fade-out outside the rim.
struct FlapDisc {
    cx: f64,
    cy: f64,
    rad: f64,
    /// Width of the fully opaque skirt outside the rim, px.
    skirt: f64,
    /// Width over which the skirt fades out, px.
    fade: f64,
}

impl FlapDisc {
    /// A disc centred on the outward normal of a random rim point, pushed in until it covers
    /// 12–23 % of the perimeter (found by bisection on the depth).
    fn draw(geo: &Geo, rng: &mut Pcg64Mcg) -> FlapDisc {
        let t_f = uf(rng, 0.0, 2.0 * PI);
        let target = uf(rng, 0.12, 0.23);
        let rad = uf(rng, 0.6, 1.4) * geo.a;
        let (px, py) = geo.point(t_f);
        let (nx, ny) = geo.normal(t_f);
        let coarse = perimeter_samples(geo, 720);
        let total: f64 = coarse.iter().map(|p| p.2).sum();
        let frac_at = |depth: f64| -> f64 {
            let (cx, cy) = (px + nx * (rad - depth), py + ny * (rad - depth));
            coarse
                .iter()
                .filter(|p| (p.0 - cx).hypot(p.1 - cy) < rad)
                .map(|p| p.2)
                .sum::<f64>()
                / total
        };
        let (mut lo, mut hi) = (0.0, 2.0 * geo.b);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if frac_at(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let depth = 0.5 * (lo + hi);
        FlapDisc {
            cx: px + nx * (rad - depth),
            cy: py + ny * (rad - depth),
            rad,
            skirt: uf(rng, 6.0, 20.0),
            fade: uf(rng, 6.0, 14.0),
        }
    }

    fn covers(&self, x: f64, y: f64) -> bool {
        (x - self.cx).hypot(y - self.cy) < self.rad
    }

    /// The pixels `(x0, x1, y0, y1)` (inclusive) the flap can touch: the disc's box within
    /// the hole's box plus the skirt; `None` when they do not meet in the frame.
    fn window(&self, geo: &Geo, w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
        let (ex, ey) = geo.half_extents();
        let reach = self.skirt + self.fade + 2.0;
        let (fcx, fcy, rad) = (self.cx, self.cy, self.rad);
        let x0 = (geo.cx - ex - reach).max(fcx - rad - 2.0).floor().max(0.0) as usize;
        let x1 = ((geo.cx + ex + reach).min(fcx + rad + 2.0).ceil().max(0.0) as usize).min(w - 1);
        let y0 = (geo.cy - ey - reach).max(fcy - rad - 2.0).floor().max(0.0) as usize;
        let y1 = ((geo.cy + ey + reach).min(fcy + rad + 2.0).ceil().max(0.0) as usize).min(h - 1);
        (x1 >= x0 && y1 >= y0).then_some((x0, x1, y0, y1))
    }

    /// The flap's opacity at a pixel whose distance outside the rim is `d` and depth inside
    /// the disc is `e` (px; `None`: not covered).
    fn alpha(&self, e: f64, d: f64) -> Option<f32> {
        if e < -1.0 || d > self.skirt + self.fade {
            return None;
        }
        let a_out = if d <= self.skirt {
            1.0
        } else {
            let t = ((d - self.skirt) / self.fade) as f32;
            1.0 - smooth(t.clamp(0.0, 1.0))
        };
        let alpha = ((0.5 + e) as f32).clamp(0.0, 1.0) * a_out;
        (alpha > 0.0).then_some(alpha)
    }
}

/// The flap's surface: two scales of texture, a shadow and a highlight along its edge.
struct FlapLook {
    coarse: Grid,
    fine: Grid,
    shade_depth: f32,
    shade_width_px: f32,
    edge_highlight: f32,
    tone: f32,
    fast: Fast,
}

impl FlapLook {
    fn draw(rng: &mut Pcg64Mcg, w: usize, h: usize) -> FlapLook {
        let coarse = {
            let c = uf32(rng, 14.0, 30.0);
            Grid::new(rng, w, h, c)
        };
        let fine = {
            let c = uf32(rng, 4.0, 8.0);
            Grid::new(rng, w, h, c)
        };
        FlapLook {
            coarse,
            fine,
            shade_depth: uf32(rng, 0.12, 0.3),
            shade_width_px: uf32(rng, 6.0, 25.0),
            edge_highlight: uf32(rng, 0.04, 0.14),
            tone: uf32(rng, 0.88, 1.0),
            fast: Fast(rng.random()),
        }
    }

    /// The brightness factor at depth `e` (px) inside the disc.
    fn shade(&self, e: f64) -> f32 {
        let ef = e.max(0.0) as f32;
        self.tone * (1.0 - self.shade_depth * (-ef / self.shade_width_px).exp())
            + self.edge_highlight * (-((ef - 1.5) / 1.2).powi(2)).exp()
    }

    fn paint(
        &mut self,
        ch: &mut [Vec<f32>; 3],
        w: usize,
        geo: &Geo,
        disc: &FlapDisc,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
        tissue_rgb: [f32; 3],
    ) {
        let mut row = vec![0f32; x1 - x0 + 1];
        for y in y0..=y1 {
            row.iter_mut().for_each(|v| *v = 0.0);
            self.coarse.add_row(y, x0, &mut row, 0.06);
            self.fine.add_row(y, x0, &mut row, 0.04);
            for x in x0..=x1 {
                let (xf, yf) = (x as f64, y as f64);
                let e = disc.rad - (xf - disc.cx).hypot(yf - disc.cy); // inside the disc > 0
                let Some(alpha) = disc.alpha(e, geo.sdist(xf, yf)) else {
                    continue;
                };
                let a = (1.0 + row[x - x0] + 0.025 * self.fast.sym_f32()) * self.shade(e);
                let o = y * w + x;
                for c in 0..3 {
                    ch[c][o] = alpha * tissue_rgb[c] * a + (1.0 - alpha) * ch[c][o];
                }
            }
        }
    }
}

/// 1–3 long, gently curved hairs; the first crosses the hole and its rim.
#[allow(clippy::too_many_arguments)]
fn hairs(
    ch: &mut [Vec<f32>; 3],
    w: usize,
    h: usize,
    geo: &Geo,
    perim: &[(f64, f64, f64)],
    hidden: &mut [bool],
    dark_field: bool,
    rng: &mut Pcg64Mcg,
) -> usize {
    let n = rng.random_range(1..=3usize);
    for k in 0..n {
        let s = hair_stroke(rng, k == 0, geo, w, h);
        hide_under_stroke(&s, perim, hidden);
        let Some(f) = stroke_field(&s, w, h) else {
            continue;
        };
        let col: [f32; 3] = if dark_field {
            let l = uf32(rng, 0.55, 0.75);
            [l, l * 0.95, l * 0.9]
        } else {
            let l = uf32(rng, 0.06, 0.14);
            [l * 1.2, l, l * 0.85]
        };
        let sheen = uf32(rng, 0.03, 0.10);
        paint_hair(ch, w, &f, col, sheen);
    }
    n
}

/// One hair: a quadratic Bézier 0.9–1.4 frame heights long through a point inside the hole
/// (`through_hole`) or anywhere, tapering towards one end.
fn hair_stroke(rng: &mut Pcg64Mcg, through_hole: bool, geo: &Geo, w: usize, h: usize) -> Stroke {
    let hf = h as f64;
    let len = uf(rng, 0.9, 1.4) * hf;
    let phi = uf(rng, 0.0, 2.0 * PI);
    let (ux, uy) = (phi.cos(), phi.sin());
    let (nx, ny) = (-uy, ux);
    let bend = uf(rng, 0.03, 0.12) * len * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let (qx, qy) = if through_hole {
        let rho = 0.5 * rng.random::<f64>().sqrt();
        let t = uf(rng, 0.0, 2.0 * PI);
        let (u, v) = (geo.a * rho * t.cos(), geo.b * rho * t.sin());
        (
            geo.cx + u * geo.c - v * geo.s,
            geo.cy + u * geo.s + v * geo.c,
        )
    } else {
        (uf(rng, 0.0, w as f64), uf(rng, 0.0, hf))
    };
    // B(0.5) = q: shift the end points by -bend/2 along the normal.
    let sh = 0.5 * bend;
    let p0 = [qx - ux * len / 2.0 - nx * sh, qy - uy * len / 2.0 - ny * sh];
    let p2 = [qx + ux * len / 2.0 - nx * sh, qy + uy * len / 2.0 - ny * sh];
    let p1 = [qx + nx * sh, qy + ny * sh];
    let pts = bezier(p0, p1, p2, 4.0);
    let hw0 = uf32(rng, 1.5, 4.0);
    let np = pts.len();
    let taper_start = rng.random_bool(0.5);
    let hw: Vec<f32> = (0..np)
        .map(|i| {
            let t = i as f32 / (np - 1) as f32;
            let t = if taper_start { 1.0 - t } else { t };
            // tapers over the last 12 % towards the tip
            hw0 * (1.0 - 0.7 * ((t - 0.88) / 0.12).clamp(0.0, 1.0)) * (1.0 + 0.08 * (7.0 * t).sin())
        })
        .collect();
    Stroke {
        pts,
        hw,
        st: vec![1.0; np],
    }
}

/// Marks the perimeter samples the stroke covers as hidden.
fn hide_under_stroke(s: &Stroke, perim: &[(f64, f64, f64)], hidden: &mut [bool]) {
    let (mut bx0, mut bx1, mut by0, mut by1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for q in &s.pts {
        bx0 = bx0.min(q[0] as f64 - 5.0);
        bx1 = bx1.max(q[0] as f64 + 5.0);
        by0 = by0.min(q[1] as f64 - 5.0);
        by1 = by1.max(q[1] as f64 + 5.0);
    }
    for (i, p) in perim.iter().enumerate() {
        let inside_box = p.0 >= bx0 && p.0 <= bx1 && p.1 >= by0 && p.1 <= by1;
        if !hidden[i] && inside_box && stroke_sdist(s, p.0, p.1) < 0.0 {
            hidden[i] = true;
        }
    }
}

/// A hair of colour `col` over the frame, with a sheen along its middle.
fn paint_hair(ch: &mut [Vec<f32>; 3], w: usize, f: &StrokeField, col: [f32; 3], sheen: f32) {
    for j in 0..f.h {
        for i in 0..f.w {
            let kk = j * f.w + i;
            let c = f.cov(kk);
            if c <= 0.0 {
                continue;
            }
            let sv = sheen * (-(f.across[kk] / 0.35).powi(2)).exp();
            let o = (f.y0 + j) * w + f.x0 + i;
            for cc in 0..3 {
                ch[cc][o] = c * (col[cc] + sv) + (1.0 - c) * ch[cc][o];
            }
        }
    }
}

/// Uneven LED illumination (gradient + hotspot) and vignetting, on a coarse
/// grid bilinearly upsampled (the field is very smooth).
fn illuminate(
    ch: &mut [Vec<f32>; 3],
    w: usize,
    h: usize,
    hard: bool,
    contrast: f64,
    rng: &mut Pcg64Mcg,
) {
    let (wf, hf) = (w as f64, h as f64);
    let gphi = uf(rng, 0.0, 2.0 * PI);
    let gamp = uf(rng, 0.03, 0.12);
    let hx = uf(rng, 0.2, 0.8) * wf;
    let hy = uf(rng, 0.2, 0.8) * hf;
    let hamp = uf(rng, 0.05, 0.2);
    let hs = uf(rng, 0.3, 0.7) * hf;
    let (vig_s, vig_p) = if hard {
        let corner = contrast * uf(rng, 0.9, 1.15);
        (1.0 - corner, uf(rng, 2.0, 3.0))
    } else {
        (1.0 - uf(rng, 0.78, 0.92), 2.0)
    };
    let (mx, my) = (wf / 2.0, hf / 2.0);
    let rmax = mx.hypot(my);
    let f = |x: f64, y: f64| -> (f64, f64) {
        let g = 1.0 + gamp * ((x - mx) * gphi.cos() + (y - my) * gphi.sin()) / (hf / 2.0);
        let hot = 1.0 + hamp * (-((x - hx).powi(2) + (y - hy).powi(2)) / (2.0 * hs * hs)).exp();
        let r = (x - mx).hypot(y - my) / rmax;
        (g * hot, 1.0 - vig_s * r.powf(vig_p))
    };
    const STEP: usize = 16;
    let gw = w / STEP + 2;
    let gh = h / STEP + 2;
    let mut grid = vec![0f32; gw * gh];
    let mut norm = 0f64;
    for j in 0..gh {
        for i in 0..gw {
            let (x, y) = (
                ((i * STEP) as f64).min(wf - 1.0),
                ((j * STEP) as f64).min(hf - 1.0),
            );
            let (gh_, _) = f(x, y);
            norm = norm.max(gh_);
        }
    }
    for j in 0..gh {
        for i in 0..gw {
            let (gh_, v) = f((i * STEP) as f64, (j * STEP) as f64);
            grid[j * gw + i] = (gh_ / norm * v) as f32;
        }
    }
    let inv = 1.0 / STEP as f32;
    let mut row = vec![0f32; w];
    for y in 0..h {
        let j = y / STEP;
        let fy = (y - j * STEP) as f32 * inv;
        for (x, r) in row.iter_mut().enumerate() {
            let i = x / STEP;
            let fx = (x - i * STEP) as f32 * inv;
            let a = grid[j * gw + i] + (grid[j * gw + i + 1] - grid[j * gw + i]) * fx;
            let b =
                grid[(j + 1) * gw + i] + (grid[(j + 1) * gw + i + 1] - grid[(j + 1) * gw + i]) * fx;
            *r = a + (b - a) * fy;
        }
        for plane in ch.iter_mut() {
            for (p, r) in plane[y * w..(y + 1) * w].iter_mut().zip(&row) {
                *p *= r;
            }
        }
    }
}

/// Sensor noise (read + shot) and quantisation to 8 bits.
fn finish(pl: &Planes, nz: &NoiseParams) -> RgbImage {
    let mut buf = vec![0u8; pl.w * pl.h * 3];
    let mut fast = Fast(nz.seed);
    let r2 = nz.read_sigma * nz.read_sigma;
    for (i, px) in buf.chunks_exact_mut(3).enumerate() {
        for (out, plane) in px.iter_mut().zip(&pl.ch) {
            let mut v = plane[i];
            if nz.enabled {
                let s = (r2 + nz.shot_k * v.max(0.0)).sqrt();
                v += s * fast.gauss_f32();
            }
            *out = (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        }
    }
    RgbImage::from_raw(pl.w as u32, pl.h as u32, buf).expect("buffer size")
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    const CLEAN: Knobs = Knobs {
        texture: false,
        occluders: false,
        illumination: false,
        shading: false,
        decorations: false,
        blur: true,
        noise: false,
    };

    fn small(hard: bool) -> SynthOptions {
        SynthOptions {
            hard,
            width: Some(640),
            height: Some(480),
            ..Default::default()
        }
    }

    #[test]
    fn deterministic_and_index_dependent() {
        let o = small(true);
        let (a, ta) = render_jpeg(7, 3, &o);
        let (b, tb) = render_jpeg(7, 3, &o);
        assert_eq!(a, b);
        assert_eq!(ta, tb);
        let (c, _) = render_jpeg(7, 4, &o);
        assert_ne!(a, c);
        let (d, _) = render_jpeg(8, 3, &o);
        assert_ne!(a, d);
        let (img, t) = render_frame(7, 3, &o);
        assert_eq!((img.width(), img.height()), (640, 480));
        assert_eq!(t, ta);
    }

    /// SHA-256 of a frame's JPEG bytes and of its truth row, as hex.
    fn frame_digest(seed: u64, index: u32, opts: &SynthOptions) -> String {
        use sha2::{Digest, Sha256};
        let (jpeg, truth) = render_jpeg(seed, index, opts);
        let mut hasher = Sha256::new();
        hasher.update(&jpeg);
        // The truth's columns as they were when the digests were taken (the first 16): the
        // columns appended since then are new facts, not a change of the frame.
        let csv = crate::export::measurements_csv(&[truth.to_measurement()]);
        for line in String::from_utf8(csv).unwrap().lines() {
            let old: Vec<&str> = line.split(',').take(16).collect();
            hasher.update(old.join(","));
            hasher.update("\n");
        }
        format!("{:x}", hasher.finalize())
    }

    /// The frames made without the newer options must stay byte-identical: the accuracy tests
    /// depend on them. The digests were taken before those options existed, and retaken when the
    /// cracks became wedges with a truth and strokes narrower than a pixel got their exact
    /// coverage (issue 16): frame 3 (100 mm/s) draws no crack and kept its digest. The committed samples were made before that change.
    #[test]
    fn default_hard_and_bright_frames_are_unchanged() {
        let sized = |hard: bool, bright_hole: bool| SynthOptions {
            hard,
            bright_hole,
            width: Some(320),
            height: Some(240),
            ..Default::default()
        };
        let cases = [
            (
                sized(false, false),
                0,
                "272604e40a4e3bdb171b899bb126af58dd75c56c70fb9a78c610ee0f98b9750a",
            ),
            (
                sized(false, false),
                1,
                "8eb986354f8f80aa87df364a72e3ac41e5d636fe5fd7e80487de4e550af9cb23",
            ),
            (
                sized(true, false),
                2,
                "4894f0b9ed0106540d908ad9dfae9c7e5cf00d8a5deb169b91d170302343d95c",
            ),
            (
                sized(false, true),
                3,
                "47155c24ebf1ad7277145cff766880c62efdf79dc95cff983e920ea260128606",
            ),
            (
                SynthOptions::default(),
                5,
                "b81bb565d5386712b0034a41aedd056bcd98903b71fc05115425dab9806b42f1",
            ),
        ];
        let all: Vec<String> = cases
            .iter()
            .map(|(opts, index, _)| frame_digest(2026, *index, opts))
            .collect();
        for ((opts, index, want), got) in cases.iter().zip(&all) {
            assert_eq!(got, want, "frame {index} of {opts:?} (all: {all:#?})");
        }
    }

    #[test]
    fn coverage_sums_to_exact_area() {
        for idx in 0..12 {
            let opts = SynthOptions {
                hard: idx % 2 == 1,
                ..Default::default()
            };
            let r = render_core(11, idx, &opts, CLEAN);
            let e = &r.truth.ellipse;
            let exact = e.area_px2();
            let sum: f64 = r.cov.m.iter().map(|&v| v as f64).sum();
            assert!(
                ((sum - exact) / exact).abs() < 1e-4,
                "mask sum {sum} vs {exact}"
            );
            // the blurred, flat render also carries exactly that area
            let t = r.planes.ch[1][0] as f64; // corner: tissue level
            let hv = {
                let (cx, cy) = (
                    e.center_x_px.round() as usize,
                    e.center_y_px.round() as usize,
                );
                r.planes.ch[1][cy * r.planes.w + cx] as f64
            };
            let rec: f64 = r.planes.ch[1]
                .iter()
                .map(|&p| (t - p as f64) / (t - hv))
                .sum();
            assert!(
                ((rec - exact) / exact).abs() < 1e-4,
                "recovered {rec} vs {exact}"
            );
        }
    }

    /// Largest per-pixel difference between `cov` and an n×n supersampling of `inside` over
    /// the partly covered pixels of every `row_step`-th row.
    pub(super) fn max_coverage_error(
        cov: &Coverage,
        n: usize,
        row_step: usize,
        inside: impl Fn(f64, f64) -> bool,
    ) -> f64 {
        let mut max_err = 0f64;
        for j in (0..cov.h).step_by(row_step) {
            for i in 0..cov.w {
                let m = cov.m[j * cov.w + i] as f64;
                if m == 0.0 || m == 1.0 {
                    continue;
                }
                let (px, py) = ((cov.x0 + i as i64) as f64, (cov.y0 + j as i64) as f64);
                let hits = (0..n * n)
                    .filter(|k| {
                        let x = px - 0.5 + ((k % n) as f64 + 0.5) / n as f64;
                        let y = py - 0.5 + ((k / n) as f64 + 0.5) / n as f64;
                        inside(x, y)
                    })
                    .count();
                max_err = max_err.max((m - hits as f64 / (n * n) as f64).abs());
            }
        }
        max_err
    }

    #[test]
    fn coverage_matches_brute_force_supersampling() {
        let e = Ellipse::new(100.3, 80.7, 61.2, 37.9, 33.0f64.to_radians());
        let geo = Geo::new(&e);
        let max_err = max_coverage_error(&coverage(&geo), 200, 3, |x, y| geo.rho2(x, y) <= 1.0);
        assert!(max_err < 4e-3, "max per-pixel coverage error {max_err}");
    }

    #[test]
    fn blurred_edge_is_unbiased() {
        // 50 % crossing of the blurred flat render along rays from the centre.
        for idx in 0..4 {
            let r = render_core(5, idx, &SynthOptions::default(), CLEAN);
            let (w, pl) = (r.planes.w, &r.planes.ch[1]);
            let e = r.truth.ellipse;
            let geo = Geo::new(&e);
            let sample = |x: f64, y: f64| -> f64 {
                let (i, j) = (x.floor() as usize, y.floor() as usize);
                let (fx, fy) = (x - i as f64, y - j as f64);
                let g = |i: usize, j: usize| pl[j * w + i] as f64;
                let a = g(i, j) + (g(i + 1, j) - g(i, j)) * fx;
                let b = g(i, j + 1) + (g(i + 1, j + 1) - g(i, j + 1)) * fx;
                a + (b - a) * fy
            };
            let t = pl[0] as f64;
            let hv = sample(e.center_x_px, e.center_y_px);
            let half = 0.5 * (t + hv);
            let mut sum_err = 0.0;
            let n = 720;
            for k in 0..n {
                let phi = 2.0 * PI * k as f64 / n as f64;
                let (dx, dy) = (phi.cos(), phi.sin());
                // exact ray/ellipse intersection distance
                let (u, v) = (dx * geo.c + dy * geo.s, -dx * geo.s + dy * geo.c);
                let rt = 1.0 / ((u / geo.a).powi(2) + (v / geo.b).powi(2)).sqrt();
                // find the crossing by bisection on [rt-4, rt+4]
                let (mut lo, mut hi) = (rt - 4.0, rt + 4.0);
                for _ in 0..50 {
                    let m = 0.5 * (lo + hi);
                    if sample(e.center_x_px + m * dx, e.center_y_px + m * dy) < half {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                sum_err += 0.5 * (lo + hi) - rt;
            }
            let mean = sum_err / n as f64;
            assert!(mean.abs() < 0.03, "mean 50% crossing offset {mean} px");
        }
    }

    #[test]
    fn ellipses_inside_with_margin_and_sized() {
        for hard in [false, true] {
            for idx in 0..40 {
                let opts = SynthOptions {
                    hard,
                    ..Default::default()
                };
                let fseed = frame_seed(3, idx, &opts);
                let (w, h) = frame_size(&mut rng_for(fseed, 1), &opts);
                assert_eq!(w * 3, h * 4);
                assert!((1280..=2048).contains(&w));
                let hole = choose_hole(&mut rng_for(fseed, 2), w, h, (idx % 4) as usize);
                let e = hole.ellipse;
                let (ex, ey) = e.half_extents();
                let m = 0.05 * h as f64;
                assert!(e.center_x_px - ex >= m && e.center_x_px + ex <= w as f64 - m);
                assert!(e.center_y_px - ey >= m && e.center_y_px + ey <= h as f64 - m);
                let f = 2.0 * e.r1_px / h as f64;
                assert!((1.0 / 3.0..=0.75).contains(&f), "diameter fraction {f}");
                assert!(e.r1_px >= e.r2_px && (0.0..180.0).contains(&e.angle_deg()));
                let q = e.r2_px / e.r1_px;
                assert!((0.55 - 1e-12..=0.95 + 1e-12).contains(&q));
                let (lo, hi) = AREA_RANGES_MM2[(idx % 4) as usize];
                assert!(hole.area_mm2 >= lo - 1e-9 && hole.area_mm2 <= hi + 1e-9);
                let a2 = PI * (e.r1_px / hole.px_per_mm) * (e.r2_px / hole.px_per_mm);
                assert!((a2 - hole.area_mm2).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn truth_areas_in_velocity_ranges() {
        for idx in 0..16 {
            let r = render_core(21, idx, &small(idx % 3 == 0), CLEAN);
            let t = &r.truth;
            let k = VELOCITIES_MM_S
                .iter()
                .position(|&v| v == t.velocity_mm_s)
                .unwrap();
            assert_eq!(k, (idx % 4) as usize);
            let (lo, hi) = AREA_RANGES_MM2[k];
            assert!(
                t.area_mm2 >= lo - 1e-9 && t.area_mm2 <= hi + 1e-9,
                "{} not in {lo}..{hi}",
                t.area_mm2
            );
            assert!((t.area_mm2 - PI * t.r1_mm * t.r2_mm).abs() < 1e-12);
        }
    }

    #[test]
    fn truth_csv_header_exact() {
        let csv = truth_csv(&[]);
        assert_eq!(
            csv.lines().next().unwrap(),
            "file,velocity_mm_s,status,center_x_px,center_y_px,r1_px,r2_px,angle_deg,px_per_mm,r1_mm,r2_mm,area_mm2,fit_rms_px,rim_coverage,flags,message,area_rim_px2,area_rim_mm2,irregularity_pct,r1_se_px,r2_se_px,area_se_px2,r1_se_mm,r2_se_mm,area_se_mm2,source,crack_count,crack_length_px,crack_length_mm,crack_span_px,crack_span_mm,cracks"
        );
    }

    /// Mean grey inside the hole vs. a ring outside it, on a texture-free render.
    fn hole_tissue_ratio(r: &Rendered) -> f64 {
        let geo = Geo::new(&r.truth.ellipse);
        let (w, h) = (r.planes.w, r.planes.h);
        let (mut si, mut ni, mut so, mut no) = (0.0, 0.0, 0.0, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let o = y * w + x;
                let l = luma([r.planes.ch[0][o], r.planes.ch[1][o], r.planes.ch[2][o]]) as f64;
                if geo.rho2(xf, yf) < 0.97 * 0.97 {
                    si += l;
                    ni += 1.0;
                } else {
                    let d = geo.sdist(xf, yf);
                    if (4.0..30.0).contains(&d) {
                        so += l;
                        no += 1.0;
                    }
                }
            }
        }
        (si / ni) / (so / no)
    }

    #[test]
    fn hard_frames_have_low_contrast() {
        let kn = Knobs {
            illumination: true,
            shading: true,
            ..CLEAN
        };
        for idx in 0..8 {
            let r = render_core(9, idx, &small(true), kn);
            let ratio = hole_tissue_ratio(&r);
            assert!((0.4..=0.6).contains(&ratio), "hard ratio {ratio}");
            let o = SynthOptions {
                bright_hole: true,
                ..small(true)
            };
            let r = render_core(9, idx, &o, kn);
            let inv = 1.0 / hole_tissue_ratio(&r);
            assert!((0.4..=0.6).contains(&inv), "dark-field hard ratio {inv}");
        }
        for idx in 0..4 {
            let r = render_core(9, idx, &small(false), kn);
            let ratio = hole_tissue_ratio(&r);
            assert!((0.15..=0.35).contains(&ratio), "standard ratio {ratio}");
        }
    }

    #[test]
    fn hard_frames_hide_part_of_the_rim() {
        for idx in 0..6 {
            let (_, t) = render_jpeg(4, idx, &small(true));
            assert!(
                t.features.contains("flap") && t.features.contains("hairs"),
                "{}",
                t.features
            );
            assert!(
                t.visible_fraction > 0.6 && t.visible_fraction < 0.9,
                "{}",
                t.visible_fraction
            );
            let (_, t) = render_jpeg(4, idx, &small(false));
            assert_eq!(t.visible_fraction, 1.0);
        }
    }

    #[test]
    fn write_set_writes_expected_files() {
        let dir = tempfile::tempdir().unwrap();
        let opts = SynthOptions {
            width: Some(320),
            height: Some(240),
            ..Default::default()
        };
        let truths = write_set(dir.path(), 5, 1, &opts).unwrap();
        assert_eq!(truths.len(), 5);
        let names: Vec<&str> = truths.iter().map(|t| t.file.as_str()).collect();
        assert_eq!(
            names,
            [
                "v004/hole_0000.jpg",
                "v040/hole_0001.jpg",
                "v080/hole_0002.jpg",
                "v100/hole_0003.jpg",
                "v004/hole_0004.jpg"
            ]
        );
        for t in &truths {
            let p = dir.path().join(&t.file);
            let img = image::open(&p).unwrap();
            assert_eq!((img.width(), img.height()), (320, 240));
        }
        let truth = fs::read_to_string(dir.path().join("truth.csv")).unwrap();
        let lines: Vec<&str> = truth.lines().collect();
        assert_eq!(lines[0], crate::measurement::COLUMNS.join(","));
        assert_eq!(lines.len(), 6);
        let f: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(f.len(), crate::measurement::COLUMNS.len());
        let rim_area: f64 = f[16].parse().unwrap();
        assert_eq!(rim_area, truths[1].area_rim_px2);
        let rows = crate::export::read_measurements(&dir.path().join("truth.csv")).unwrap();
        assert_eq!(rows[1], truths[1].to_measurement());
        assert_eq!(
            (f[0], f[1], f[2], f[12], f[15]),
            ("v040/hole_0001.jpg", "40.0", "ok", "0.0", "")
        );
        let area: f64 = f[11].parse().unwrap();
        assert!((area - truths[1].area_mm2).abs() < 1e-12 * area);
        let man = fs::read_to_string(dir.path().join("manifest.csv")).unwrap();
        assert_eq!(man.lines().next().unwrap(), MANIFEST_CSV_HEADER);
        assert_eq!(man.lines().count(), 6);
        // no temp files left behind
        for d in ["", "v004", "v040", "v080", "v100"] {
            for e in fs::read_dir(dir.path().join(d)).unwrap() {
                let n = e.unwrap().file_name().to_string_lossy().into_owned();
                assert!(!n.starts_with('.'), "leftover {n}");
            }
        }
    }

    fn irregular(seed_index: u32) -> SynthOptions {
        SynthOptions {
            irregular: true,
            hard: seed_index % 3 == 2,
            width: Some(640),
            height: Some(480),
            ..Default::default()
        }
    }

    #[test]
    fn exact_rims_have_the_ellipse_area() {
        for idx in 0..4 {
            let r = render_core(21, idx, &small(idx % 2 == 1), CLEAN);
            let t = &r.truth;
            let want = t.ellipse.area_px2();
            assert!((t.area_rim_px2 - want).abs() < 1e-9 * want);
            let mm = t.area_rim_px2 / (t.px_per_mm * t.px_per_mm);
            assert!((t.area_rim_mm2 - mm).abs() < 1e-12 * mm);
            assert!((t.area_rim_mm2 - t.area_mm2).abs() < 1e-9 * t.area_mm2);
        }
    }

    #[test]
    fn irregular_mask_covers_the_exact_rim_area() {
        for idx in 0..6 {
            let r = render_core(31, idx, &irregular(idx), CLEAN);
            let t = &r.truth;
            let sum: f64 = r.cov.m.iter().map(|&v| v as f64).sum();
            assert!(
                ((sum - t.area_rim_px2) / t.area_rim_px2).abs() < 1e-4,
                "mask {sum} vs rim area {}",
                t.area_rim_px2
            );
            assert!(t.features.contains("irregular_rim"), "{}", t.features);
            // the truth is the rim's least-squares ellipse, close to but not the base ellipse
            let base = r.rim.truth_ellipse();
            assert_eq!(base, t.ellipse);
            let rel = t.area_rim_px2 / t.ellipse.area_px2() - 1.0;
            assert!(rel.abs() < 0.01, "rim area vs LS ellipse {rel}");
            assert!((t.area_mm2 - PI * t.r1_mm * t.r2_mm).abs() < 1e-12);
        }
    }

    #[test]
    fn irregular_frames_show_rings_tags_and_rim_wrinkles() {
        let mut seen = std::collections::BTreeSet::new();
        for idx in 0..24 {
            let r = render_core(41, idx, &irregular(idx), Knobs::FULL);
            seen.extend(r.truth.features.split(';').map(str::to_string));
        }
        for f in ["bright_ring", "rim_wrinkles", "irregular_rim"] {
            assert!(seen.contains(f), "{f} never drawn: {seen:?}");
        }
        assert!(seen.contains("tag") || seen.contains("notch"), "{seen:?}");
        assert!(
            !seen.contains("bright_rim"),
            "the flush ring is for exact rims"
        );
    }

    /// The hole's box in the final frame's pixels.
    fn final_box(r: &Rendered) -> (f64, f64, f64, f64) {
        let (x0, x1, y0, y1) = r.rim.bounding_box();
        let f = r.reframe.unwrap();
        let k = f.factor as f64;
        let map = |v: f64, o: usize| (v - o as f64 - (k - 1.0) / 2.0) / k;
        (map(x0, f.x0), map(x1, f.x0), map(y0, f.y0), map(y1, f.y0))
    }

    #[test]
    fn tight_frames_hold_the_whole_hole_with_a_thin_margin() {
        for idx in 0..12 {
            let opts = SynthOptions {
                tight: true,
                irregular: idx % 4 != 3,
                hard: idx % 3 == 0,
                width: Some(800),
                height: Some(600),
                ..Default::default()
            };
            let r = render_core(51, idx, &opts, CLEAN);
            let (w, h) = (r.planes.w as f64, r.planes.h as f64);
            let (x0, x1, y0, y1) = final_box(&r);
            assert!(
                x0 > -0.5 && y0 > -0.5 && x1 < w - 0.5 && y1 < h - 0.5,
                "hole leaves the frame"
            );
            let fill_x = (x1 - x0) / w;
            let fill_y = (y1 - y0) / h;
            assert!(
                fill_x > 0.75 - 0.01 && fill_y > 0.75 - 0.01,
                "{fill_x} {fill_y}"
            );
            let margin = (1.0 - fill_x).min(1.0 - fill_y);
            assert!(margin < 0.25, "margin {margin}");
            let t = &r.truth;
            assert!(t.features.contains("tight_crop"));
            // the truth moved with the crop
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            assert!((t.ellipse.center_x_px - cx).abs() < 0.1 * t.ellipse.r1_px);
            assert!((t.ellipse.center_y_px - cy).abs() < 0.1 * t.ellipse.r1_px);
        }
    }

    #[test]
    fn small_frames_have_small_holes() {
        for idx in 0..16 {
            let opts = SynthOptions {
                small: true,
                irregular: idx % 2 == 0,
                ..Default::default()
            };
            let r = render_core(61, idx, &opts, CLEAN);
            let t = &r.truth;
            let (w, h) = (r.planes.w, r.planes.h);
            assert!(
                (48..=256).contains(&w) && (48..=256).contains(&h),
                "{w}×{h}"
            );
            assert!(
                (15.0..=50.0).contains(&t.ellipse.r1_px),
                "r1 {}",
                t.ellipse.r1_px
            );
            let (x0, x1, y0, y1) = final_box(&r);
            assert!(x0 > -0.5 && y0 > -0.5 && x1 < w as f64 - 0.5 && y1 < h as f64 - 0.5);
            // the scale and the exact area shrink with the frame
            let k = r.reframe.unwrap().factor as f64;
            let src_area = r.rim.area_px2();
            assert!((t.area_rim_px2 * k * k - src_area).abs() < 1e-9 * src_area);
            assert!((t.ellipse.r1_px / t.px_per_mm - t.r1_mm).abs() < 1e-9 * t.r1_mm);
        }
    }

    #[test]
    fn small_tight_frames_are_what_the_file_holds() {
        let opts = SynthOptions {
            small: true,
            tight: true,
            irregular: true,
            ..Default::default()
        };
        let r = render_core(71, 2, &opts, Knobs::FULL);
        let (img, t) = render_frame(71, 2, &opts);
        assert_eq!(
            (img.width(), img.height()),
            (r.planes.w as u32, r.planes.h as u32)
        );
        assert_eq!(t, r.truth);
        assert!(t.features.contains("small") && t.features.contains("tight_crop"));
        assert!(
            (15.0..=50.0).contains(&t.ellipse.r1_px),
            "r1 {}",
            t.ellipse.r1_px
        );
    }

    /// A frame with the decorations (cracks among them) on a plain, evenly lit tissue.
    const DECORATED: Knobs = Knobs {
        decorations: true,
        ..CLEAN
    };

    #[test]
    fn crack_truth_starts_on_the_rim_and_is_no_shorter_than_its_chord() {
        let mut seen = 0;
        for idx in 0..16 {
            let opts = SynthOptions {
                irregular: idx % 2 == 1,
                hard: idx % 3 == 2,
                ..small(false)
            };
            let r = render_core(81, idx, &opts, DECORATED);
            assert!(r.reframe.is_none());
            for c in &r.truth.cracks {
                seen += 1;
                let on_rim = r.rim.sdist(c.start_px.0, c.start_px.1);
                assert!(
                    on_rim.abs() < 0.05,
                    "frame {idx}: start {on_rim} px off the rim"
                );
                let chord = (c.tip_px.0 - c.start_px.0).hypot(c.tip_px.1 - c.start_px.1);
                assert!(c.length_px >= chord - 1e-9, "{c:?}");
                assert!(c.length_px < 1.05 * chord, "gently curved: {c:?}");
                let r1 = r.truth.ellipse.r1_px;
                assert!(c.length_px <= 0.61 * r1 || c.length_px <= 3.0 * 2.0 * c.width_px + 1e-9);
            }
            // Every drawn crack leaves the rim outwards and keeps going out.
            for d in &r.cracks {
                let s: Vec<f64> = d.path.iter().map(|p| r.rim.sdist(p.0, p.1)).collect();
                assert!(s.windows(2).all(|w| w[1] > w[0]), "frame {idx}: {s:?}");
            }
        }
        assert!(seen >= 20, "only {seen} cracks");
    }

    #[test]
    fn crack_truth_row_has_the_crack_columns() {
        let opts = small(false);
        let r = render_core(82, 0, &opts, DECORATED);
        let t = &r.truth;
        assert!(!t.cracks.is_empty(), "4 mm/s frames have 3–7 cracks");
        let m = t.to_measurement();
        assert_eq!(m.crack_count, Some(t.cracks.len() as u32));
        let back = m.crack_list().unwrap();
        for (a, b) in back.iter().zip(&t.cracks) {
            assert!((a.length_px - b.length_px).abs() <= 0.005 + 1e-9);
        }
        let want = crate::segment::cracks::span_px(&t.ellipse, &t.cracks);
        assert_eq!(m.crack_span_px, Some(want));
        assert!(m.crack_span_mm.is_some());
        // A frame without cracks still says so: count 0, the span the major axis.
        let clean = render_core(82, 0, &opts, CLEAN).truth.to_measurement();
        assert_eq!(clean.crack_count, Some(0));
        assert_eq!(clean.crack_span_px, Some(2.0 * clean.r1_px.unwrap()));
    }

    #[test]
    fn crack_truth_follows_tight_crops_and_small_frames() {
        let mut kept = 0;
        for idx in 0..16 {
            let opts = SynthOptions {
                tight: idx % 2 == 0,
                small: idx % 4 != 0,
                irregular: true,
                width: Some(800),
                height: Some(600),
                ..Default::default()
            };
            let r = render_core(91, idx, &opts, DECORATED);
            let f = r.reframe.unwrap();
            let (w, h) = (r.planes.w as f64, r.planes.h as f64);
            let k = f.factor as f64;
            let back = |(x, y): (f64, f64)| {
                (
                    x * k + f.x0 as f64 + (k - 1.0) / 2.0,
                    y * k + f.y0 as f64 + (k - 1.0) / 2.0,
                )
            };
            let mut truth = r.truth.cracks.iter();
            for d in &r.cracks {
                let m = f.map_crack(&d.crack);
                let inside =
                    (0.0..=w - 1.0).contains(&m.tip_px.0) && (0.0..=h - 1.0).contains(&m.tip_px.1);
                if !inside {
                    assert!(r.truth.features.contains("crack_cut"));
                    continue;
                }
                let t = truth
                    .next()
                    .expect("a crack inside the frame is in the truth");
                assert_eq!(*t, m);
                kept += 1;
                let (sx, sy) = back(t.start_px);
                assert!(r.rim.sdist(sx, sy).abs() < 0.05, "start off the rim");
                assert!((t.length_px * k - d.crack.length_px).abs() < 1e-9);
                assert!((t.width_px * k - d.crack.width_px).abs() < 1e-9);
            }
            assert!(truth.next().is_none());
        }
        assert!(kept >= 10, "only {kept} cracks survived the crops");
    }

    #[test]
    fn slow_insertions_tear_more_and_longer() {
        let base = Ellipse::new(200.0, 150.0, 100.0, 70.0, 0.4);
        let rim = Rim::exact(base);
        let (mut count, mut length) = ([0usize; 4], [0.0f64; 4]);
        for seed in 0..200 {
            for v in [0, 3] {
                let mut alb = vec![1.0f32; 400 * 300];
                let mut rng = rng_for(seed, 9);
                let drawn = cracks(&mut alb, (400, 300), &rim, 100.0, 300.0, v, 0.5, &mut rng);
                count[v] += drawn.len();
                length[v] += drawn.iter().map(|d| d.crack.length_px).sum::<f64>();
                for d in &drawn {
                    let fraction = d.crack.length_px / 100.0;
                    let most = CRACK_MAX_LENGTH_R1[v];
                    assert!((0.05..=most).contains(&fraction), "{fraction}");
                    let width = 2.0 * d.crack.width_px;
                    assert!((1.5..=6.0).contains(&width), "{width} px at the rim");
                }
            }
        }
        let mean = |v: usize| length[v] / count[v] as f64;
        assert!(count[0] > 2 * count[3], "{count:?}");
        assert!(mean(0) > 1.5 * mean(3), "{} vs {}", mean(0), mean(3));
    }

    #[test]
    fn a_rendered_crack_is_darker_than_the_tissue_beside_it() {
        let mut judged = 0;
        for idx in 0..8 {
            let r = render_core(83, idx * 4, &small(false), DECORATED);
            let (w, h, pl) = (r.planes.w, r.planes.h, &r.planes.ch);
            let lum = |(x, y): (f64, f64)| {
                let (i, j) = (x.round(), y.round());
                if i < 0.0 || j < 0.0 || i >= w as f64 || j >= h as f64 {
                    return None;
                }
                let o = j as usize * w + i as usize;
                Some(luma([pl[0][o], pl[1][o], pl[2][o]]) as f64)
            };
            for (c, d) in r.cracks.iter().enumerate() {
                let n = d.path.len();
                let (mut centre, mut side) = (0.0, 0.0);
                // The wider half of the wedge, clear of the rim's blur.
                for k in (n / 8).max(1)..n / 2 {
                    let (x, y) = d.path[k];
                    let (a, b) = (d.path[k - 1], d.path[k + 1]);
                    let (tx, ty) = (b.0 - a.0, b.1 - a.1);
                    let tl = tx.hypot(ty);
                    let off = 2.0 * d.crack.width_px + 6.0;
                    let (ox, oy) = (-ty / tl * off, tx / tl * off);
                    let sides = [(x + ox, y + oy), (x - ox, y - oy)];
                    // Beside it is tissue: out of the hole's blur and clear of other cracks.
                    let clear = |p: (f64, f64)| {
                        r.rim.sdist(p.0, p.1) > 6.0
                            && r.cracks.iter().enumerate().all(|(e, o)| {
                                e == c || o.path.iter().all(|q| (q.0 - p.0).hypot(q.1 - p.1) > 8.0)
                            })
                    };
                    let (Some(m), Some(s0), Some(s1)) = (lum((x, y)), lum(sides[0]), lum(sides[1]))
                    else {
                        continue;
                    };
                    if r.rim.sdist(x, y) < 3.0 || !sides.iter().all(|&p| clear(p)) {
                        continue;
                    }
                    centre += m;
                    side += 0.5 * (s0 + s1);
                }
                if side > 0.0 {
                    assert!(
                        centre < 0.97 * side,
                        "frame {idx} crack {c}: {centre} vs {side}"
                    );
                    judged += 1;
                }
            }
        }
        assert!(judged >= 15, "{judged} cracks judged");
    }
}
