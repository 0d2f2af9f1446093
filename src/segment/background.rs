//! The reduced working image and its illumination model.
//!
//! The hole is found on a block-averaged copy of the frame (a few hundred pixels across), after
//! dividing out a smooth model of the LED illumination and vignetting. Only the rim is then
//! revisited at full resolution (see [`super::rim`]).

use super::Polarity;
use crate::image_io::{GreyImage, GreyPixel};
use crate::rect::Rect;
use nalgebra::{DMatrix, DVector};

/// A grey image stored row-major, with its block factor relative to the full-resolution frame.
#[derive(Debug, Clone)]
pub struct Reduced {
    /// Width in reduced pixels.
    pub width: usize,
    /// Height in reduced pixels.
    pub height: usize,
    /// Full-resolution pixels per reduced pixel, along each axis.
    pub factor: usize,
    /// Row-major values.
    pub data: Vec<f32>,
}

impl Reduced {
    /// Value at (x, y).
    #[cfg(test)]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Map a reduced-pixel coordinate to full resolution (pixel centres at integers in both).
    /// Reduced pixel i averages full pixels i·k … i·k + k − 1, whose centre is i·k + (k − 1)/2.
    pub fn to_full(&self, v: f64) -> f64 {
        v * self.factor as f64 + (self.factor as f64 - 1.0) / 2.0
    }
}

/// The block factor that brings the longer side to about `target` pixels, keeping the shorter
/// side at 16 reduced pixels or more.
pub fn reduction_factor(width: u32, height: u32, target: u32) -> usize {
    let long = width.max(height).max(1);
    let short = width.min(height).max(1) as usize;
    ((long as f64 / target as f64).round() as usize)
        .min(short / 16)
        .max(1)
}

/// Block-average a rectangle of the frame by `factor` (partial blocks at the edge are dropped).
pub fn reduce<P: GreyPixel>(grey: &GreyImage<P>, area: Rect, factor: usize) -> Reduced {
    let Rect { x: x0, y: y0, w, h } = area;
    let rw = (w as usize / factor).max(1);
    let rh = (h as usize / factor).max(1);
    let fw = grey.width() as usize;
    let x_start = (x0 as usize).min(fw - 1);
    let bands = Bands {
        x_start,
        x_end: (x_start + rw * factor).min(fw),
        y0: y0 as usize,
        rw,
        rh,
        factor,
        stride: fw,
        fh: grey.height() as usize,
    };
    let mut data = vec![0f32; rw * rh];
    let norm = P::UNIT / (factor * factor) as f32;
    let raw = grey.as_raw();
    match (raw as &dyn std::any::Any).downcast_ref::<Vec<u8>>() {
        Some(bytes) if factor <= MAX_INTEGER_FACTOR => bands.sum_u8(bytes, norm, &mut data),
        _ => bands.sum_f32(raw, norm, &mut data),
    }
    Reduced {
        width: rw,
        height: rh,
        factor,
        data,
    }
}

/// The largest block factor whose 8-bit sums [`Bands::sum_u8`] makes: a column of a band holds
/// at most 255 × factor ≤ 65535 (u16), a block at most 255 × factor² < 2²⁴, where the f32 sums
/// of [`Bands::sum_f32`] are exact too.
const MAX_INTEGER_FACTOR: usize = 256;

/// The bands of `factor` rows a reduction sums: columns `x_start..x_end` of the frame, from row
/// `y0`, into `rh` rows of `rw` blocks (rows past the frame repeat its last).
struct Bands {
    x_start: usize,
    x_end: usize,
    y0: usize,
    rw: usize,
    rh: usize,
    factor: usize,
    stride: usize,
    fh: usize,
}

impl Bands {
    /// The frame's pixels in row `dy` of band `ry`.
    fn line(&self, ry: usize, dy: usize) -> std::ops::Range<usize> {
        let y = (self.y0 + ry * self.factor + dy).min(self.fh - 1);
        y * self.stride + self.x_start..y * self.stride + self.x_end
    }

    /// Sum each band column by column (a loop the compiler vectorises), then the columns block
    /// by block, and scale by `norm`. Sums stay exact in f32: at most 65535 × factor² < 2²⁴
    /// for the factors used.
    fn sum_f32<P: GreyPixel>(&self, raw: &[P], norm: f32, data: &mut [f32]) {
        let mut columns = vec![0f32; self.x_end - self.x_start];
        for ry in 0..self.rh {
            columns.fill(0.0);
            for dy in 0..self.factor {
                for (c, v) in columns.iter_mut().zip(&raw[self.line(ry, dy)]) {
                    *c += v.raw_f32();
                }
            }
            let row = &mut data[ry * self.rw..(ry + 1) * self.rw];
            for (acc, block) in row.iter_mut().zip(columns.chunks(self.factor)) {
                *acc = block.iter().sum::<f32>() * norm;
            }
        }
    }

    /// [`Bands::sum_f32`] for 8-bit frames, in integers: the column sums in u16, eight to a
    /// vector where f32 fits four. Every sum is an integer the f32 sums hold exactly (up to
    /// [`MAX_INTEGER_FACTOR`]), so the blocks are bit for bit the same.
    fn sum_u8(&self, raw: &[u8], norm: f32, data: &mut [f32]) {
        debug_assert!(self.factor <= MAX_INTEGER_FACTOR);
        let mut columns = vec![0u16; self.x_end - self.x_start];
        for ry in 0..self.rh {
            columns.fill(0);
            for dy in 0..self.factor {
                for (c, &v) in columns.iter_mut().zip(&raw[self.line(ry, dy)]) {
                    *c += u16::from(v);
                }
            }
            let row = &mut data[ry * self.rw..(ry + 1) * self.rw];
            for (acc, block) in row.iter_mut().zip(columns.chunks(self.factor)) {
                let sum: u32 = block.iter().map(|&c| u32::from(c)).sum();
                *acc = sum as f32 * norm;
            }
        }
    }
}

/// Monomials of the illumination polynomial: (DEGREE + 1)(DEGREE + 2)/2.
const TERMS: usize = (DEGREE + 1) * (DEGREE + 2) / 2;
/// One block's monomials, a row of the design matrix (stored row by row: the fits walk rows).
type Row = [f64; TERMS];

/// Degree of the illumination polynomial. Four captures a radial vignette (r⁴ = (x² + y²)²)
/// and an off-centre LED hotspot without following the hole itself.
const DEGREE: usize = 4;

fn monomials(x: f64, y: f64, out: &mut Vec<f64>) {
    out.clear();
    for total in 0..=DEGREE {
        for i in 0..=total {
            out.push(x.powi((total - i) as i32) * y.powi(i as i32));
        }
    }
}

/// Fit a smooth illumination surface and return the image divided by it (tissue ≈ 1).
///
/// The surface is a degree-4 polynomial fitted to block medians (which keep texture, pores and
/// hairs out) by iteratively reweighted least squares that rejects blocks on the hole's side
/// of the surface and down-weights the other side with Tukey's biweight (Beaton & Tukey 1974):
/// the hole may cover a third of the frame and the vignetted corners may be as dark as it.
/// The pipeline fits [`Illumination`] once for both polarities; the tests take this shortcut.
#[cfg(test)]
pub fn flatten(img: &Reduced, polarity: Polarity) -> Reduced {
    Illumination::of(img).flatten(img, polarity)
}

/// What the illumination fit of both polarities shares: the block medians and the robust
/// (least-median) start, which does not depend on the polarity.
#[derive(Debug, Clone)]
pub struct Illumination {
    vals: Vec<f64>,
    /// Median of the block medians (1.0 without blocks).
    median: f64,
    design: Option<Vec<Row>>,
    start: Vec<f64>,
}

impl Illumination {
    /// Block medians of a reduced image and the robust start of the surface fit.
    pub fn of(img: &Reduced) -> Illumination {
        let block = (img.width.min(img.height) / 16).max(1);
        let (bw, bh) = (img.width / block, img.height / block);
        let mut xs = Vec::new();
        let mut vals = Vec::new();
        let mut scratch = Vec::with_capacity(block * block);
        let sx = 2.0 / img.width as f64;
        let sy = 2.0 / img.height as f64;
        for by in 0..bh {
            for bx in 0..bw {
                scratch.clear();
                for y in by * block..(by + 1) * block {
                    scratch.extend_from_slice(&img.data[y * img.width + bx * block..][..block]);
                }
                let m = crate::stats::upper_median(&mut scratch);
                let cx = (bx as f64 + 0.5) * block as f64;
                let cy = (by as f64 + 0.5) * block as f64;
                xs.push((cx * sx - 1.0, cy * sy - 1.0));
                vals.push(m as f64);
            }
        }
        let n = xs.len();
        let mut sorted = vals.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(n / 2).copied().unwrap_or(1.0);
        let (design, start) = if n < 2 * TERMS {
            (None, Vec::new())
        } else {
            let mut m = Vec::new();
            let design: Vec<Row> = xs
                .iter()
                .map(|&(x, y)| {
                    monomials(x, y, &mut m);
                    let mut row = [0.0; TERMS];
                    row.copy_from_slice(&m);
                    row
                })
                .collect();
            let start = lmeds_inliers(&design, &vals, QUADRIC_TERMS);
            (Some(design), start)
        };
        Illumination {
            vals,
            median,
            design,
            start,
        }
    }

    /// The image divided by the illumination surface fitted for this polarity (tissue ≈ 1).
    pub fn flatten(&self, img: &Reduced, polarity: Polarity) -> Reduced {
        let sx = 2.0 / img.width as f64;
        let sy = 2.0 / img.height as f64;
        let coeffs = robust_poly_fit(self, polarity);
        let floor = 0.1 * self.median.max(1e-3);
        let mut out = vec![0f32; img.data.len()];
        for y in 0..img.height {
            let yn = (y as f64 + 0.5) * sy - 1.0;
            // For a fixed row the surface is a quartic in x: collapse it once, then Horner per pixel.
            let mut row_poly = [0.0f64; DEGREE + 1];
            let mut k = 0;
            for total in 0..=DEGREE {
                for i in 0..=total {
                    row_poly[total - i] += coeffs[k] * yn.powi(i as i32);
                    k += 1;
                }
            }
            // Per pixel in f32, a loop the compiler vectorises: the surface needs no more than
            // single precision once the row's polynomial is formed in double.
            let c = row_poly.map(|v| v as f32);
            let (step, x_first) = (sx as f32, (0.5 * sx - 1.0) as f32);
            let floor = floor as f32;
            let row = y * img.width..(y + 1) * img.width;
            for (x, (o, &v)) in out[row.clone()].iter_mut().zip(&img.data[row]).enumerate() {
                let xn = x_first + x as f32 * step;
                let b = c.iter().rev().fold(0.0, |acc, &k| acc * xn + k);
                // Never divide by a surface that has fallen towards zero far from its support.
                *o = v / b.max(floor);
            }
        }
        Reduced {
            width: img.width,
            height: img.height,
            factor: img.factor,
            data: out,
        }
    }
}

/// The image divided by one tissue level instead of a surface: the median of the tissue side of
/// the image's Otsu split (the brighter side for a dark hole). The surface fit tolerates a hole
/// covering up to half the frame; in a tight crop the hole covers more and the surface follows
/// it, while one level cannot, so the candidates of both are tried.
pub fn flatten_constant(img: &Reduced, polarity: Polarity) -> Reduced {
    let top = img.data.iter().fold(0f32, |m, &v| m.max(v)).max(1e-6);
    // Otsu reads values in [0, 1.5]: scale the brightest pixel to 1.
    let scaled: Vec<f32> = img.data.iter().map(|v| v / top).collect();
    let level = super::candidates::otsu(&scaled).map_or(1.0, |t| {
        let tissue: Vec<f64> = scaled
            .iter()
            .filter(|&&v| (v > t) == (polarity != Polarity::Bright))
            .map(|&v| v as f64)
            .collect();
        crate::stats::median(&tissue)
    });
    let level = if level.is_finite() && level > 0.0 {
        level
    } else {
        1.0
    } as f32;
    Reduced {
        width: img.width,
        height: img.height,
        factor: img.factor,
        data: scaled.iter().map(|v| v / level).collect(),
    }
}

/// Terms of the quadric the fit starts with, before the quartic terms are freed.
const QUADRIC_TERMS: usize = 6;

fn robust_poly_fit(ill: &Illumination, polarity: Polarity) -> Vec<f64> {
    let vals = &ill.vals[..];
    let (n, p, median) = (vals.len(), TERMS, ill.median);
    let mut coeffs = vec![0.0; p];
    coeffs[0] = median;
    let Some(design) = &ill.design else {
        return coeffs;
    };
    // The hole is one-sided: for a dark hole the tissue is the upper envelope of the blocks.
    // Reject blocks far below the surface (far above, for a bright hole), let the rest pull
    // it back, and repeat; a symmetric M-estimator started from the plain fit would settle on
    // a surface that follows a hole covering a third of the frame. Fit a quadric first and only
    // then free the quartic terms, which would otherwise swing into the rejected corners.
    let sign = if polarity == Polarity::Bright {
        -1.0
    } else {
        1.0
    };
    let mut weights = ill.start.clone();
    for (terms, rounds) in [(QUADRIC_TERMS, 8), (p, 6)] {
        for _ in 0..rounds {
            let Some(sol) = weighted_solve(design, vals, &weights, terms) else {
                return coeffs;
            };
            coeffs = sol;
            coeffs.resize(p, 0.0);
            let resid: Vec<f64> = (0..n)
                .map(|i| {
                    let fit: f64 = design[i].iter().zip(&coeffs).map(|(a, c)| a * c).sum();
                    sign * (vals[i] - fit)
                })
                .collect();
            let mut abs: Vec<f64> = resid
                .iter()
                .zip(&weights)
                .filter(|(_, &w)| w > 0.0)
                .map(|(r, _)| r.abs())
                .collect();
            if abs.len() < 2 * terms {
                break;
            }
            abs.sort_by(f64::total_cmp);
            let sigma = (abs[abs.len() / 2] * 1.4826).max(1e-3 * median.abs().max(1e-3));
            for (w, &r) in weights.iter_mut().zip(&resid) {
                let u = r / (4.685 * sigma);
                *w = if r < -2.5 * sigma || u > 1.0 {
                    0.0
                } else {
                    (1.0 - u * u).powi(2)
                };
            }
        }
    }
    coeffs
}

/// Least median of squares (Rousseeuw 1984) over random minimal subsets of blocks: a start
/// that tolerates up to half the blocks being hole, unlike a least-squares start. Returns 0/1
/// weights marking the blocks within 2.5 robust standard deviations of the best surface.
fn lmeds_inliers(design: &[Row], vals: &[f64], terms: usize) -> Vec<f64> {
    const TRIALS: usize = 80;
    let n = vals.len();
    // A fixed seed, so a frame always gets the same background.
    let mut rng = crate::rng::SplitMix64(0x9e37_79b9_7f4a_7c15);
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut sq = vec![0.0; n];
    for _ in 0..TRIALS {
        let mut pick: Vec<usize> = Vec::with_capacity(terms);
        while pick.len() < terms {
            let i = (rng.next_u64() % n as u64) as usize;
            if !pick.contains(&i) {
                pick.push(i);
            }
        }
        let a = DMatrix::from_fn(terms, terms, |r, c| design[pick[r]][c]);
        let b = DVector::from_fn(terms, |r, _| vals[pick[r]]);
        let Some(coef) = a.lu().solve(&b) else {
            continue;
        };
        for (i, s) in sq.iter_mut().enumerate() {
            let fit: f64 = (0..terms).map(|j| design[i][j] * coef[j]).sum();
            *s = (vals[i] - fit).powi(2);
        }
        let med = crate::stats::select_rank(&mut sq.clone(), n / 2);
        if best.as_ref().is_none_or(|(m, _)| med < *m) {
            best = Some((med, sq.clone()));
        }
    }
    match best {
        Some((med, sq)) => {
            let sigma = 1.4826 * (1.0 + 5.0 / (n - terms).max(1) as f64) * med.sqrt();
            let limit = (2.5 * sigma).powi(2).max(1e-12);
            sq.iter()
                .map(|&s| if s <= limit { 1.0 } else { 0.0 })
                .collect()
        }
        None => vec![1.0; n],
    }
}

/// Weighted least squares on the first `terms` columns of the design matrix.
fn weighted_solve(design: &[Row], vals: &[f64], w: &[f64], terms: usize) -> Option<Vec<f64>> {
    let mut ata = [[0.0f64; TERMS]; TERMS];
    let mut atb = [0.0f64; TERMS];
    for (row, (&wi, &v)) in design.iter().zip(w.iter().zip(vals)) {
        if wi == 0.0 {
            continue;
        }
        for a in 0..terms {
            let wa = wi * row[a];
            atb[a] += wa * v;
            for (acc, &rb) in ata[a][a..terms].iter_mut().zip(&row[a..terms]) {
                *acc += wa * rb;
            }
        }
    }
    // A whisper of ridge keeps the solve defined when rejected blocks leave a corner empty.
    let ata = DMatrix::from_fn(terms, terms, |a, b| {
        let v = if b >= a { ata[a][b] } else { ata[b][a] };
        if a == b {
            v + 1e-9
        } else {
            v
        }
    });
    let atb = DVector::from_fn(terms, |a, _| atb[a]);
    let sol = ata.cholesky()?.solve(&atb);
    Some(sol.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduction_maps_pixel_centres() {
        let g = crate::image_io::GreyF32::from_fn(12, 6, |x, _| image::Luma([x as f32]));
        let r = reduce(&g, Rect::frame(12, 6), 3);
        assert_eq!((r.width, r.height), (4, 2));
        // Block 1 covers x = 3, 4, 5: mean 4, which is where to_full puts its centre.
        assert!((r.at(1, 0) - 4.0).abs() < 1e-6);
        assert!((r.to_full(1.0) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn integer_sums_of_8_bit_frames_are_bit_for_bit_the_f32_sums() {
        let (fw, fh) = (97usize, 61usize);
        let raw: Vec<u8> = (0..fw * fh)
            .map(|i| {
                if i % 13 == 0 {
                    255
                } else {
                    ((i * 37 + i / 7) % 256) as u8
                }
            })
            .collect();
        for (x_start, y0, rw, rh, factor) in [
            (0, 0, 97, 61, 1),
            (3, 5, 9, 6, 9),
            (90, 0, 1, 2, 7),
            (0, 58, 48, 1, 2),
        ] {
            let bands = Bands {
                x_start,
                x_end: (x_start + rw * factor).min(fw),
                y0,
                rw,
                rh,
                factor,
                stride: fw,
                fh,
            };
            let norm = u8::UNIT / (factor * factor) as f32;
            let (mut ints, mut floats) = (vec![0f32; rw * rh], vec![0f32; rw * rh]);
            bands.sum_u8(&raw, norm, &mut ints);
            bands.sum_f32(&raw, norm, &mut floats);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ints), bits(&floats), "factor {factor}");
        }
        // The largest factor, all white: the sums at their largest.
        let white = vec![255u8; 256 * 256];
        let bands = Bands {
            x_start: 0,
            x_end: 256,
            y0: 0,
            rw: 1,
            rh: 1,
            factor: MAX_INTEGER_FACTOR,
            stride: 256,
            fh: 256,
        };
        let norm = u8::UNIT / (256.0 * 256.0);
        let (mut ints, mut floats) = ([0f32], [0f32]);
        bands.sum_u8(&white, norm, &mut ints);
        bands.sum_f32(&white, norm, &mut floats);
        assert_eq!(ints[0].to_bits(), floats[0].to_bits());
    }

    #[test]
    fn reduction_of_8_bit_frames_is_the_block_mean_in_any_rectangle() {
        let g = image::GrayImage::from_fn(50, 37, |x, y| {
            image::Luma([((x * 37 + y * 11) % 256) as u8])
        });
        for (x0, y0, w, h, k) in [(0, 0, 50, 37, 4), (3, 5, 40, 30, 3), (7, 2, 43, 35, 8)] {
            let r = reduce(&g, Rect::new(x0, y0, w, h), k);
            assert_eq!((r.width, r.height), (w as usize / k, h as usize / k));
            for ry in 0..r.height {
                for rx in 0..r.width {
                    let mut sum = 0.0;
                    for dy in 0..k {
                        for dx in 0..k {
                            let (x, y) = (x0 as usize + rx * k + dx, y0 as usize + ry * k + dy);
                            sum += g.get_pixel(x as u32, y as u32)[0] as f64 / 255.0;
                        }
                    }
                    let mean = sum / (k * k) as f64;
                    assert!((r.at(rx, ry) as f64 - mean).abs() < 1e-6, "{rx},{ry}");
                }
            }
        }
    }

    #[test]
    fn flattening_removes_vignetting_but_keeps_a_large_hole() {
        let (w, h) = (320usize, 240usize);
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let xn = (x as f32 - 200.0) / 160.0;
                let yn = (y as f32 - 100.0) / 120.0;
                let light = 0.8 * (1.0 - 0.35 * (xn * xn + yn * yn));
                let dx = (x as f32 - 150.0) / 80.0;
                let dy = (y as f32 - 120.0) / 60.0;
                let hole = if dx * dx + dy * dy < 1.0 { 0.3 } else { 1.0 };
                data[y * w + x] = light * hole;
            }
        }
        let img = Reduced {
            width: w,
            height: h,
            factor: 1,
            data,
        };
        let flat = flatten(&img, Polarity::Dark);
        assert!((flat.at(5, 5) - 1.0).abs() < 0.03, "{}", flat.at(5, 5));
        assert!((flat.at(310, 230) - 1.0).abs() < 0.03);
        assert!(
            (flat.at(150, 120) - 0.3).abs() < 0.03,
            "{}",
            flat.at(150, 120)
        );
    }
}
