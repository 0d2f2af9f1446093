//! Tight crops and small frames: the rendered frame is cut to a window around the hole and,
//! for small frames, shrunk by an integer factor (k×k block means), as if the photo had been
//! cropped and resampled.
//!
//! Both act on the planes after the optical blur and before the sensor noise, so the blur
//! shrinks with the frame ("as if resampled": σ/k plus the block mean's own k/√12 source px),
//! the noise stays per final pixel, and the truth follows exactly: a final pixel (i, j) is the
//! mean of source pixels x0 + k·i … x0 + k·i + k − 1, whose centre is x0 + k·i + (k − 1)/2.

use rand::RngExt;
use rand_pcg::Pcg64Mcg;

use super::{uf, Planes};
use crate::ellipse::Ellipse;
use crate::segment::cracks::Crack;

/// Share of the frame side a tight crop gives the hole, per axis.
const TIGHT_FILL: (f64, f64) = (0.75, 0.90);
/// Share of the frame side a small frame gives the hole, per axis, unless also tight.
const SMALL_FILL: (f64, f64) = (0.40, 0.90);
/// Semi-major axis of small holes (px of the final frame).
const SMALL_R1_PX: (f64, f64) = (15.0, 50.0);
/// Sides of small frames (px), unless also tight.
const SMALL_SIDE_PX: (usize, usize) = (48, 256);
/// Least tissue between the hole's box and the frame edge (final px): the hole may nearly
/// touch the edge but stays inside.
const MIN_MARGIN_PX: f64 = 1.0;

/// Which reframing a frame asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ReframeKind {
    pub tight: bool,
    pub small: bool,
}

/// A window of the rendered frame and the factor it is shrunk by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Reframe {
    /// Left column of the window (source px).
    pub x0: usize,
    /// Top row of the window (source px).
    pub y0: usize,
    /// Final width (px); the window is `w · factor` source px wide.
    pub w: usize,
    /// Final height (px).
    pub h: usize,
    /// Shrink factor (1: a crop only).
    pub factor: usize,
}

impl Reframe {
    /// A window around the hole's box `[x_lo, x_hi] × [y_lo, y_hi]` (source px) in a `src_w` ×
    /// `src_h` frame, and for small frames the factor that brings `r1_px` into 15–50 px.
    /// `None` when `kind` asks for neither.
    pub(super) fn choose(
        rng: &mut Pcg64Mcg,
        kind: ReframeKind,
        (src_w, src_h): (usize, usize),
        (x_lo, x_hi, y_lo, y_hi): (f64, f64, f64, f64),
        r1_px: f64,
    ) -> Option<Reframe> {
        if !kind.tight && !kind.small {
            return None;
        }
        let factor = if kind.small {
            small_factor(rng, r1_px, src_w, src_h)
        } else {
            1
        };
        let k = factor as f64;
        let fill = if kind.tight { TIGHT_FILL } else { SMALL_FILL };
        let side = |extent_src: f64, rng: &mut Pcg64Mcg, src: usize| -> usize {
            let mut n = (extent_src / k / uf(rng, fill.0, fill.1)).ceil() as usize;
            if kind.small && !kind.tight {
                n = n.clamp(SMALL_SIDE_PX.0, SMALL_SIDE_PX.1);
            }
            n.min(src / factor)
        };
        let w = side(x_hi - x_lo, rng, src_w);
        let h = side(y_hi - y_lo, rng, src_h);
        let x0 = window_start(rng, x_lo, x_hi, w * factor, src_w, k);
        let y0 = window_start(rng, y_lo, y_hi, h * factor, src_h, k);
        Some(Reframe {
            x0,
            y0,
            w,
            h,
            factor,
        })
    }

    /// The window of `planes`, shrunk by `factor`.
    pub(super) fn apply(&self, planes: &Planes) -> Planes {
        let k = self.factor;
        let norm = 1.0 / (k * k) as f32;
        let ch = planes.ch.clone().map(|src| {
            let mut out = vec![0f32; self.w * self.h];
            for (j, row) in out.chunks_exact_mut(self.w).enumerate() {
                for sy in self.y0 + j * k..self.y0 + (j + 1) * k {
                    let src_row = &src[sy * planes.w..(sy + 1) * planes.w];
                    for (i, v) in row.iter_mut().enumerate() {
                        let sx = self.x0 + i * k;
                        *v += src_row[sx..sx + k].iter().sum::<f32>();
                    }
                }
                row.iter_mut().for_each(|v| *v *= norm);
            }
            out
        });
        Planes {
            w: self.w,
            h: self.h,
            ch,
        }
    }

    /// A source-frame ellipse in the final frame's pixels.
    pub(super) fn map_ellipse(&self, e: &Ellipse) -> Ellipse {
        let centre_shift = (self.factor as f64 - 1.0) / 2.0;
        e.translated(
            -(self.x0 as f64) - centre_shift,
            -(self.y0 as f64) - centre_shift,
        )
        .scaled(1.0 / self.factor as f64)
    }

    /// A source-frame point in the final frame's pixels.
    pub(super) fn map_point(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let k = self.factor as f64;
        let centre_shift = (k - 1.0) / 2.0;
        (
            (x - self.x0 as f64 - centre_shift) / k,
            (y - self.y0 as f64 - centre_shift) / k,
        )
    }

    /// A source-frame crack in the final frame's pixels: its points move as the ellipse's
    /// centre does, its length and width shrink with the frame.
    pub(super) fn map_crack(&self, c: &Crack) -> Crack {
        let k = self.factor as f64;
        Crack {
            start_px: self.map_point(c.start_px),
            tip_px: self.map_point(c.tip_px),
            length_px: c.length_px / k,
            width_px: c.width_px / k,
        }
    }
}

/// The integer shrink factor that brings `r1_px` nearest a target drawn from 15–50 px, within
/// the factors that keep r1 in that range and leave the window room for the smallest frame.
fn small_factor(rng: &mut Pcg64Mcg, r1_px: f64, src_w: usize, src_h: usize) -> usize {
    let lo = (r1_px / SMALL_R1_PX.1).ceil().max(1.0) as usize;
    let hi = ((r1_px / SMALL_R1_PX.0).floor() as usize)
        .min(src_w.min(src_h) / SMALL_SIDE_PX.0)
        .max(lo);
    let target = uf(rng, SMALL_R1_PX.0, SMALL_R1_PX.1);
    ((r1_px / target).round() as usize).clamp(lo, hi)
}

/// Start of a window of `len` source px in `0..src` that holds `[lo, hi]` with the least
/// margin, at a random place among those that do (`k`: source px per final px).
fn window_start(rng: &mut Pcg64Mcg, lo: f64, hi: f64, len: usize, src: usize, k: f64) -> usize {
    let margin = MIN_MARGIN_PX * k;
    let first = (hi + margin - len as f64 + 1.0).ceil().max(0.0) as usize;
    let last = ((lo - margin).floor().max(0.0) as usize).min(src - len);
    if first > last {
        // No room to spare: centre the window on the hole.
        let centre = 0.5 * (lo + hi) - 0.5 * len as f64;
        return (centre.round().max(0.0) as usize).min(src - len);
    }
    rng.random_range(first..=last)
}

#[cfg(test)]
mod tests {
    use super::super::rng_for;
    use super::*;

    #[test]
    fn block_means_move_pixel_centres_as_documented() {
        // One bright source pixel at (x, y) lands in final pixel ((x - x0) / k, (y - y0) / k).
        let (w, h) = (40, 30);
        let mut planes = Planes {
            w,
            h,
            ch: [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h]],
        };
        planes.ch[0][17 * w + 23] = 9.0;
        let r = Reframe {
            x0: 5,
            y0: 2,
            w: 10,
            h: 8,
            factor: 3,
        };
        let out = r.apply(&planes);
        assert_eq!((out.w, out.h), (10, 8));
        assert_eq!(out.ch[0][5 * 10 + 6], 1.0);
        assert_eq!(out.ch[0].iter().sum::<f32>(), 1.0);
        // The centre of the block (x0 + 3·6 + 1, y0 + 3·5 + 1) maps to (6, 5).
        let e = Ellipse::new(24.0, 18.0, 6.0, 3.0, 0.2);
        let m = r.map_ellipse(&e);
        assert!((m.center_x_px - 6.0).abs() < 1e-12 && (m.center_y_px - 5.0).abs() < 1e-12);
        assert!((m.r1_px - 2.0).abs() < 1e-12 && (m.r2_px - 1.0).abs() < 1e-12);
        // A crack from the ellipse's centre moves with it and shrinks by the factor.
        let c = Crack {
            start_px: (24.0, 18.0),
            tip_px: (30.0, 18.0),
            length_px: 6.3,
            width_px: 1.5,
        };
        let mc = r.map_crack(&c);
        assert_eq!(mc.start_px, (m.center_x_px, m.center_y_px));
        assert!((mc.tip_px.0 - 8.0).abs() < 1e-12 && (mc.tip_px.1 - 5.0).abs() < 1e-12);
        assert!((mc.length_px - 2.1).abs() < 1e-12 && (mc.width_px - 0.5).abs() < 1e-12);
    }

    #[test]
    fn windows_hold_the_hole() {
        for seed in 0..50 {
            let rng = &mut rng_for(seed, 19);
            let (lo, hi) = (300.0 + seed as f64, 900.0 + seed as f64);
            let len = 700;
            let x0 = window_start(rng, lo, hi, len, 1280, 1.0);
            assert!(
                x0 as f64 <= lo - 1.0 && (x0 + len) as f64 >= hi + 1.0,
                "{x0}"
            );
        }
    }
}
