//! Synthetic stage-micrometer photos and scale-bar frames with exact truth.
//!
//! Ticks are rendered as exact rectangles by supersampled coverage
//! (16x16 samples per pixel) before the Gaussian blur, so tick centres lie
//! exactly where [`SlideTruth`] says.

use crate::imageops::{gaussian_blur, RENDER_RADIUS_SIGMAS};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Parameters of a synthetic micrometer photo.
#[derive(Debug, Clone, PartialEq)]
pub struct SlideOptions {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Tick spacing in pixels.
    pub px_per_division: f64,
    /// Direction of the scale axis (perpendicular to the ticks), degrees.
    pub angle_deg: f64,
    /// Gaussian blur applied after rendering (pixels).
    pub blur_sigma_px: f64,
    /// Additive Gaussian noise, as a fraction of full scale.
    pub noise_sigma: f64,
    /// Bright ticks on a dark field (else dark on bright).
    pub bright_ticks: bool,
    /// Number of divisions (ticks = divisions + 1).
    pub divisions: u32,
    /// Fraction of the scale's length inside the frame (1 = whole scale, centred).
    pub visible_fraction: f64,
    /// Add text-like marks, a filled annotation bar and dust.
    pub clutter: bool,
    /// Length of one division in micrometres.
    pub division_um: f64,
    /// Tick width as a fraction of the division (e.g. 0.25).
    pub tick_width_frac: f64,
    /// Strength of the illumination gradient/vignetting (0 = flat).
    pub illumination: f64,
}

impl Default for SlideOptions {
    fn default() -> Self {
        Self {
            width: 800,
            height: 600,
            px_per_division: 8.0,
            angle_deg: 0.0,
            blur_sigma_px: 1.0,
            noise_sigma: 0.01,
            bright_ticks: false,
            divisions: 80,
            visible_fraction: 1.0,
            clutter: false,
            division_um: 10.0,
            tick_width_frac: 0.25,
            illumination: 0.2,
        }
    }
}

/// The exact answer for a synthetic slide.
#[derive(Debug, Clone, PartialEq)]
pub struct SlideTruth {
    /// Pixels per millimetre.
    pub px_per_mm: f64,
    /// Tick spacing in pixels.
    pub px_per_division: f64,
    /// Direction of the scale axis, degrees in [0,180).
    pub angle_deg: f64,
    /// Number of tick centres inside the frame.
    pub ticks_in_frame: usize,
}

/// The exact answer for a synthetic scale-bar frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleBarTruth {
    /// Bar length end to end, pixels.
    pub bar_length_px: f64,
    /// End points of the bar's centre line.
    pub endpoints: ((f64, f64), (f64, f64)),
    /// Bar thickness, pixels.
    pub thickness_px: f64,
}

/// Draw realistic random slide options (index varies the draw for one seed).
pub fn random_slide_options(seed: u64, index: u32) -> SlideOptions {
    let mut rng =
        Pcg64Mcg::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let width = rng.random_range(640..=1024u32);
    let height = rng.random_range(480..=800u32);
    let p: f64 = rng.random_range(5.0..40.0);
    let base = if rng.random_bool(0.5) { 0.0 } else { 90.0 };
    let angle = super::norm_angle_180(base + rng.random_range(-25.0..25.0));
    // Blur: 0.6..2 px, but a resolvable scale (sigma <= 0.3 division).
    let blur = rng.random_range(0.6..2.0f64).min(0.3 * p).max(0.6);
    let noise = rng.random_range(0.005..0.03);
    let t = angle.to_radians();
    let ext = extent_along(width, height, t.cos(), t.sin());
    let partial = rng.random_bool(0.3);
    let (divisions, visible_fraction) = if partial {
        let d = 100u32;
        let len = d as f64 * p;
        // At least ~15 visible divisions, and the far end outside the frame.
        let vmin = (15.0 * p / len).min(0.9);
        let vmax = (ext / len).clamp(vmin, 0.95);
        (d, rng.random_range(vmin..=vmax))
    } else {
        let fit = (0.85 * 2.0 * ext / p).floor() as u32;
        let d = (fit / 10 * 10).clamp(10, 100);
        (d, 1.0)
    };
    SlideOptions {
        width,
        height,
        px_per_division: p,
        angle_deg: angle,
        blur_sigma_px: blur,
        noise_sigma: noise,
        bright_ticks: rng.random_bool(0.5),
        divisions,
        visible_fraction,
        clutter: rng.random_bool(0.6),
        division_um: 10.0,
        tick_width_frac: rng.random_range(0.18..0.35),
        illumination: rng.random_range(0.0..0.35),
    }
}

/// Half-extent of the frame from its centre along direction (c, s).
fn extent_along(w: u32, h: u32, c: f64, s: f64) -> f64 {
    let ex = if c.abs() > 1e-9 {
        0.5 * w as f64 / c.abs()
    } else {
        f64::MAX
    };
    let ey = if s.abs() > 1e-9 {
        0.5 * h as f64 / s.abs()
    } else {
        f64::MAX
    };
    ex.min(ey)
}

#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Centre, unit axis, half length along the axis, half width across.
    Rect {
        cx: f64,
        cy: f64,
        ux: f64,
        uy: f64,
        hl: f64,
        hw: f64,
    },
    Disc {
        cx: f64,
        cy: f64,
        r: f64,
    },
}

impl Shape {
    fn contains(&self, x: f64, y: f64) -> bool {
        match *self {
            Shape::Rect {
                cx,
                cy,
                ux,
                uy,
                hl,
                hw,
            } => {
                let dx = x - cx;
                let dy = y - cy;
                (dx * ux + dy * uy).abs() <= hl && (-dx * uy + dy * ux).abs() <= hw
            }
            Shape::Disc { cx, cy, r } => (x - cx).powi(2) + (y - cy).powi(2) <= r * r,
        }
    }
    fn bbox(&self) -> (f64, f64, f64, f64) {
        match *self {
            Shape::Rect {
                cx,
                cy,
                ux,
                uy,
                hl,
                hw,
            } => {
                let ex = (ux * hl).abs() + (uy * hw).abs();
                let ey = (uy * hl).abs() + (ux * hw).abs();
                (cx - ex, cy - ey, cx + ex, cy + ey)
            }
            Shape::Disc { cx, cy, r } => (cx - r, cy - r, cx + r, cy + r),
        }
    }
}

const SS: usize = 16;

/// Add the supersampled coverage of `shape` to `cov` (max-combined, so
/// overlapping shapes do not exceed 1).
fn rasterize(cov: &mut [f32], w: usize, h: usize, shape: &Shape) {
    let (x0, y0, x1, y1) = shape.bbox();
    let xa = (x0 - 1.0).floor().max(0.0) as usize;
    let ya = (y0 - 1.0).floor().max(0.0) as usize;
    let xb = ((x1 + 1.0).ceil().max(0.0) as usize).min(w.saturating_sub(1));
    let yb = ((y1 + 1.0).ceil().max(0.0) as usize).min(h.saturating_sub(1));
    if x1 < -1.0 || y1 < -1.0 || xa > xb || ya > yb {
        return;
    }
    for py in ya..=yb {
        for px in xa..=xb {
            let mut n = 0usize;
            for sy in 0..SS {
                let y = py as f64 - 0.5 + (sy as f64 + 0.5) / SS as f64;
                for sx in 0..SS {
                    let x = px as f64 - 0.5 + (sx as f64 + 0.5) / SS as f64;
                    if shape.contains(x, y) {
                        n += 1;
                    }
                }
            }
            if n > 0 {
                let c = n as f32 / (SS * SS) as f32;
                let i = py * w + px;
                cov[i] = (cov[i] + c).min(1.0);
            }
        }
    }
}

fn gauss(rng: &mut Pcg64Mcg) -> f64 {
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Text-like glyph strokes in a row starting at (x, y) (top-left), reading
/// along +x; returns the shapes.
fn text_shapes(rng: &mut Pcg64Mcg, x: f64, y: f64, nchars: usize, size: f64) -> Vec<Shape> {
    let mut out = Vec::new();
    let sw = (size * 0.12).max(1.2);
    let cw = size * 0.6;
    for i in 0..nchars {
        let gx = x + i as f64 * (cw + size * 0.15);
        let nstrokes = rng.random_range(2..=4);
        for _ in 0..nstrokes {
            match rng.random_range(0..4u32) {
                0 => out.push(Shape::Rect {
                    cx: gx + rng.random_range(0.0..cw),
                    cy: y + size * 0.5,
                    ux: 0.0,
                    uy: 1.0,
                    hl: size * 0.5,
                    hw: sw * 0.5,
                }),
                1 => out.push(Shape::Rect {
                    cx: gx + cw * 0.5,
                    cy: y + rng.random_range(0.0..size),
                    ux: 1.0,
                    uy: 0.0,
                    hl: cw * 0.5,
                    hw: sw * 0.5,
                }),
                2 => {
                    let a: f64 = rng.random_range(0.3..1.3);
                    out.push(Shape::Rect {
                        cx: gx + cw * 0.5,
                        cy: y + size * 0.5,
                        ux: a.cos(),
                        uy: a.sin(),
                        hl: size * 0.5,
                        hw: sw * 0.5,
                    })
                }
                _ => out.push(Shape::Disc {
                    cx: gx + cw * 0.5,
                    cy: y + rng.random_range(size * 0.3..size * 0.7),
                    r: sw,
                }),
            }
        }
    }
    out
}

/// Geometry of a rendered scale: the frame's centre, the scale axis u and the tick axis v.
struct ScaleLayout {
    w: usize,
    h: usize,
    centre: (f64, f64),
    u: (f64, f64),
    v: (f64, f64),
    /// Offset of the band across the axis (px).
    v_off: f64,
    /// Length of a plain tick (px); every 5th is 1.5×, every 10th 2×.
    tick_px: f64,
}

impl ScaleLayout {
    /// Whether (x, y) is far enough across the axis from the ticks for clutter.
    fn clear_of_ticks(&self, x: f64, y: f64) -> bool {
        let keep_out = self.tick_px + 15.0;
        ((x - self.centre.0) * self.v.0 + (y - self.centre.1) * self.v.1 - self.v_off).abs()
            > keep_out
    }
}

/// Rasterise the ticks into coverage; returns how many tick centres are inside the frame.
fn render_ticks(cov: &mut [f32], lay: &ScaleLayout, opts: &SlideOptions, p: f64) -> usize {
    let (w, h) = (lay.w, lay.h);
    let (cx, cy) = lay.centre;
    let ((ux, uy), (vx, vy)) = (lay.u, lay.v);
    let d = opts.divisions.max(1) as i64;
    let len = d as f64 * p;
    let ext = extent_along(w as u32, h as u32, ux, uy);
    let vf = opts.visible_fraction.clamp(0.01, 1.0);
    let u_start = if vf < 1.0 { ext - vf * len } else { -0.5 * len };
    let half_w = 0.5 * (opts.tick_width_frac.clamp(0.05, 0.6) * p).max(1.0);
    let hs = lay.tick_px;
    let tick_len = |n: i64| -> f64 {
        if n % 10 == 0 {
            2.0 * hs
        } else if n % 5 == 0 {
            1.5 * hs
        } else {
            hs
        }
    };
    let mut in_frame = 0usize;
    for n in 0..=d {
        let u = u_start + n as f64 * p;
        let tcx = cx + u * ux + lay.v_off * vx;
        let tcy = cy + u * uy + lay.v_off * vy;
        if tcx >= 0.0 && tcy >= 0.0 && tcx <= (w - 1) as f64 && tcy <= (h - 1) as f64 {
            in_frame += 1;
        }
        let shape = Shape::Rect {
            cx: tcx,
            cy: tcy,
            ux: vx,
            uy: vy,
            hl: 0.5 * tick_len(n),
            hw: half_w,
        };
        rasterize(cov, w, h, &shape);
    }
    in_frame
}

/// Text lines, a filled annotation bar (both clear of the ticks) and dust anywhere.
fn render_clutter(rng: &mut Pcg64Mcg, lay: &ScaleLayout) -> Vec<f32> {
    let (w, h) = (lay.w, lay.h);
    let mut cov = vec![0f32; w * h];
    let far = |x: f64, y: f64| lay.clear_of_ticks(x, y);
    for _ in 0..4 {
        for _try in 0..40 {
            let size = rng.random_range(12.0..22.0);
            let nch = rng.random_range(4..12usize);
            let x = rng.random_range(5.0..(w as f64 * 0.7).max(6.0));
            let y = rng.random_range(5.0..(h as f64 - size - 5.0).max(6.0));
            let x1 = x + nch as f64 * size * 0.75;
            if far(x, y) && far(x1, y) && far(x, y + size) && far(x1, y + size) {
                for s in text_shapes(rng, x, y, nch, size) {
                    rasterize(&mut cov, w, h, &s);
                }
                break;
            }
        }
    }
    for _try in 0..40 {
        let bw = rng.random_range(80.0..200.0);
        let bh = rng.random_range(12.0..30.0);
        let x = rng.random_range(5.0..(w as f64 - bw - 5.0).max(6.0));
        let y = rng.random_range(5.0..(h as f64 - bh - 5.0).max(6.0));
        if far(x, y) && far(x + bw, y) && far(x, y + bh) && far(x + bw, y + bh) {
            let bar = Shape::Rect {
                cx: x + bw * 0.5,
                cy: y + bh * 0.5,
                ux: 1.0,
                uy: 0.0,
                hl: bw * 0.5,
                hw: bh * 0.5,
            };
            rasterize(&mut cov, w, h, &bar);
            break;
        }
    }
    for _ in 0..rng.random_range(3..10) {
        let s = Shape::Disc {
            cx: rng.random_range(0.0..w as f64),
            cy: rng.random_range(0.0..h as f64),
            r: rng.random_range(1.5..6.0),
        };
        rasterize(&mut cov, w, h, &s);
    }
    cov
}

/// Grey levels (0..1) from the tick and clutter coverage under a tilted, vignetted
/// illumination.
fn compose_slide(
    rng: &mut Pcg64Mcg,
    lay: &ScaleLayout,
    opts: &SlideOptions,
    cov: &[f32],
    clutter_cov: &[f32],
) -> Vec<f32> {
    let (w, h) = (lay.w, lay.h);
    let (cx, cy) = lay.centre;
    let ill = opts.illumination.clamp(0.0, 0.9);
    let ga: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let contrast = rng.random_range(0.6..0.9);
    let text_level = rng.random_range(0.5..1.0);
    let diag = ((w * w + h * h) as f64).sqrt();
    let mut img = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let dx = (x as f64 - cx) / diag;
            let dy = (y as f64 - cy) / diag;
            let grad = 1.0 + ill * (dx * ga.cos() + dy * ga.sin()) - ill * (dx * dx + dy * dy);
            let i = y * w + x;
            let c = cov[i] as f64;
            let k = clutter_cov[i] as f64 * text_level;
            let v = if opts.bright_ticks {
                0.08 + grad * (contrast * c.max(k) * 0.85)
            } else {
                grad * 0.85 * (1.0 - contrast * c.max(k))
            };
            img[i] = v as f32;
        }
    }
    img
}

/// Blur with σ = `blur_sigma_px`, add Gaussian noise, quantise to 8 bits.
fn finish_frame(
    rng: &mut Pcg64Mcg,
    img: &[f32],
    w: usize,
    h: usize,
    blur_sigma_px: f64,
    noise_sigma: f64,
) -> image::GrayImage {
    let mut img = gaussian_blur(img, w, h, blur_sigma_px, RENDER_RADIUS_SIGMAS);
    for v in img.iter_mut() {
        *v += (noise_sigma * gauss(rng)) as f32;
    }
    image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
        image::Luma([(img[y as usize * w + x as usize].clamp(0.0, 1.0) * 255.0).round() as u8])
    })
}

/// Render a synthetic micrometer photo and its exact truth.
pub fn render_micrometer(seed: u64, opts: &SlideOptions) -> (image::GrayImage, SlideTruth) {
    let w = opts.width.max(1) as usize;
    let h = opts.height.max(1) as usize;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let p = opts.px_per_division.max(0.5);
    let t = opts.angle_deg.to_radians();
    let (ux, uy) = (t.cos(), t.sin());
    let (vx, vy) = (-uy, ux);
    // Small random offset of the band across the axis.
    let v_off = rng.random_range(-0.1..0.1) * extent_along(w as u32, h as u32, vx, vy);
    let lay = ScaleLayout {
        w,
        h,
        centre: ((w as f64 - 1.0) * 0.5, (h as f64 - 1.0) * 0.5),
        u: (ux, uy),
        v: (vx, vy),
        v_off,
        tick_px: (6.0 * p).clamp(25.0, 0.3 * w.min(h) as f64),
    };
    let mut cov = vec![0f32; w * h];
    let in_frame = render_ticks(&mut cov, &lay, opts, p);
    let clutter_cov = if opts.clutter {
        render_clutter(&mut rng, &lay)
    } else {
        vec![0f32; w * h]
    };
    let img = compose_slide(&mut rng, &lay, opts, &cov, &clutter_cov);
    let out = finish_frame(&mut rng, &img, w, h, opts.blur_sigma_px, opts.noise_sigma);
    let truth = SlideTruth {
        px_per_mm: p * 1000.0 / opts.division_um,
        px_per_division: p,
        angle_deg: super::norm_angle_180(opts.angle_deg),
        ticks_in_frame: in_frame,
    };
    (out, truth)
}

/// Render a dark-field (or bright-field) frame with blobs, a text label and
/// a burned-in scale bar of `bar_length_px`, thickness `thickness_px`, near
/// the top-right corner, tilted by `angle_deg` (0 = horizontal).
pub fn render_scale_bar_frame(
    seed: u64,
    bar_length_px: f64,
    thickness_px: f64,
    angle_deg: f64,
    bright_bar: bool,
) -> (image::GrayImage, ScaleBarTruth) {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let (w, h) = (1000usize, 750usize);
    let mut blobs = vec![0f32; w * h];
    for _ in 0..rng.random_range(6..14) {
        let s = Shape::Disc {
            cx: rng.random_range(50.0..950.0),
            cy: rng.random_range(250.0..700.0),
            r: rng.random_range(30.0..90.0),
        };
        rasterize(&mut blobs, w, h, &s);
    }
    let t = angle_deg.to_radians();
    let (ux, uy) = (t.cos(), t.sin());
    let bx = w as f64 - 80.0 - 0.5 * bar_length_px * ux.abs();
    let by = (0.5 * bar_length_px * uy.abs() + 40.0).max(90.0);
    let mut bar = vec![0f32; w * h];
    rasterize(
        &mut bar,
        w,
        h,
        &Shape::Rect {
            cx: bx,
            cy: by,
            ux,
            uy,
            hl: 0.5 * bar_length_px,
            hw: 0.5 * thickness_px,
        },
    );
    let size = 18.0;
    // Label above a horizontal bar, to the left of a vertical one.
    let (tx, ty) = if ux.abs() >= uy.abs() {
        (
            bx - 0.5 * bar_length_px.min(120.0),
            by - thickness_px - size - 8.0,
        )
    } else {
        (
            bx - thickness_px - 6.0 * size * 0.75 - 12.0,
            by - 0.5 * size,
        )
    };
    for s in text_shapes(&mut rng, tx, ty, 6, size) {
        rasterize(&mut bar, w, h, &s);
    }
    let mut img = vec![0f32; w * h];
    for i in 0..w * h {
        let b = blobs[i] as f64 * 0.7;
        let m = bar[i] as f64;
        let v = if bright_bar {
            0.05 + b * (1.0 - m) + 0.95 * m
        } else {
            let bg = 0.9 - 0.5 * b;
            bg * (1.0 - m) + 0.05 * m
        };
        img[i] = v as f32;
    }
    let out = finish_frame(&mut rng, &img, w, h, 0.7, 0.01);
    let hl = 0.5 * bar_length_px;
    (
        out,
        ScaleBarTruth {
            bar_length_px,
            endpoints: ((bx - hl * ux, by - hl * uy), (bx + hl * ux, by + hl * uy)),
            thickness_px,
        },
    )
}

/// Write `count` random micrometer slides (`slide_NNNN.png`, lossless grey) and their truth
/// (`truth.csv`: file, px_per_mm, px_per_division, angle_deg, ticks_in_frame, division_um,
/// bright_ticks, blur_sigma_px, noise_sigma, visible_fraction, clutter) into `out_dir`; the same
/// seed gives the same slides. Returns the truth rows' count.
pub fn write_slide_set(
    out_dir: &std::path::Path,
    count: u32,
    seed: u64,
) -> Result<usize, crate::export::WriteError> {
    use std::fmt::Write as _;
    let mut truth = String::from(
        "file,px_per_mm,px_per_division,angle_deg,ticks_in_frame,division_um,bright_ticks,blur_sigma_px,noise_sigma,visible_fraction,clutter\n",
    );
    for i in 0..count {
        let o = random_slide_options(seed, i);
        let (img, t) = render_micrometer(seed.wrapping_mul(1000) + i as u64, &o);
        let name = format!("slide_{i:04}.png");
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)
            .expect("PNG encoding into memory");
        crate::export::write_atomic(&out_dir.join(&name), |w| w.write_all(png.get_ref()))?;
        let _ = writeln!(
            truth,
            "{name},{},{},{},{},{},{},{},{},{},{}",
            t.px_per_mm,
            t.px_per_division,
            t.angle_deg,
            t.ticks_in_frame,
            o.division_um,
            o.bright_ticks,
            o.blur_sigma_px,
            o.noise_sigma,
            o.visible_fraction,
            o.clutter
        );
    }
    crate::export::write_atomic(&out_dir.join("truth.csv"), |w| {
        w.write_all(truth.as_bytes())
    })?;
    Ok(count as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_tick_of_a_centred_scale_is_counted_in_the_frame() {
        let opts = SlideOptions {
            width: 200,
            height: 100,
            px_per_division: 10.0,
            divisions: 10,
            ..Default::default()
        };
        let lay = ScaleLayout {
            w: 200,
            h: 100,
            centre: (99.5, 49.5),
            u: (1.0, 0.0),
            v: (0.0, 1.0),
            v_off: 0.0,
            tick_px: 25.0,
        };
        let mut cov = vec![0f32; 200 * 100];
        assert_eq!(render_ticks(&mut cov, &lay, &opts, 10.0), 11);
        // The first tick is centred at u = −50 (x = 49.5): full coverage on its centre line.
        assert_eq!(cov[49 * 200 + 49], 1.0);
        assert!(cov.iter().all(|&c| (0.0..=1.0).contains(&c)));
        assert!(lay.clear_of_ticks(10.0, 49.5 + 41.0) && !lay.clear_of_ticks(10.0, 49.5 + 39.0));
    }

    #[test]
    fn a_frame_is_quantised_and_reproducible_from_its_seed() {
        let flat = vec![0.5f32; 30 * 20];
        let a = finish_frame(&mut Pcg64Mcg::seed_from_u64(3), &flat, 30, 20, 1.0, 0.0);
        assert!(a.pixels().all(|p| p.0[0] == 128));
        let n1 = finish_frame(&mut Pcg64Mcg::seed_from_u64(3), &flat, 30, 20, 1.0, 0.05);
        let n2 = finish_frame(&mut Pcg64Mcg::seed_from_u64(3), &flat, 30, 20, 1.0, 0.05);
        assert_eq!(n1, n2);
        assert!(n1.pixels().any(|p| p.0[0] != 128));
    }
}
