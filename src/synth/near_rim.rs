//! What real photos show just outside the rim: a ring of compressed, brighter tissue, and
//! wrinkles running past the hole close to its edge. Both change the tissue's albedo only, so
//! they lie under the hole mask and never change the truth.

use std::f64::consts::TAU;

use rand::RngExt;
use rand_pcg::Pcg64Mcg;

use super::rim::Rim;
use super::{apply_stroke_scalar, uf, uf32, Stroke};

/// Chance that an irregular frame shows a compressed ring (half of the photos do).
const RING_PROBABILITY: f64 = 0.5;
/// Distance of the ring's brightest line outside the rim, as a fraction of r1.
const RING_OFFSET: (f64, f64) = (0.0, 0.15);
/// Width (Gaussian σ) of the ring, as a fraction of r1.
const RING_WIDTH: (f64, f64) = (0.012, 0.06);
/// Relative brightening at the ring's centre.
const RING_GAIN: (f32, f32) = (0.06, 0.22);
/// The offset ring is drawn out to this many widths from its centre.
const RING_REACH_WIDTHS: f64 = 3.0;

/// Wrinkles passing the rim per irregular frame.
const RIM_WRINKLES: std::ops::RangeInclusive<usize> = 1..=3;
/// Closest approach of a wrinkle's edge to the rim, as a fraction of r1.
const WRINKLE_GAP: (f64, f64) = (0.005, 0.04);
/// Half-length of a wrinkle in parametric angle.
const WRINKLE_HALF_SPAN_RAD: (f64, f64) = (0.25, 0.7);
/// How fast a wrinkle leaves the rim: gap grows by this × r1 × Δt².
const WRINKLE_DEPARTURE: (f64, f64) = (0.3, 1.2);
/// Half-width of a wrinkle (px).
const WRINKLE_HALF_WIDTH_PX: (f32, f32) = (1.0, 3.0);
/// Albedo at a wrinkle's centre line.
const WRINKLE_ALBEDO: (f32, f32) = (0.6, 0.82);
/// Points per px along a wrinkle's path.
const WRINKLE_POINTS_PER_PX: f64 = 0.5;

/// A ring of brighter (or, in dark field, darker) tissue around the rim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Ring {
    /// No ring.
    Off,
    /// The standard frames' ring, brightest at the rim: 1 inside, e^(−3d/w) outside, up to 2w.
    Flush { width_px: f32, gain: f32 },
    /// Brightest at `offset_px` outside the rim: a Gaussian band of σ `width_px`.
    Offset {
        offset_px: f64,
        width_px: f64,
        gain: f32,
    },
}

impl Ring {
    /// An irregular frame's ring: half of the time, 0–15 % of r1 outside the rim, 1–6 % wide.
    pub(super) fn draw_offset(rng: &mut Pcg64Mcg, r1_px: f64) -> Ring {
        if !rng.random_bool(RING_PROBABILITY) {
            return Ring::Off;
        }
        Ring::Offset {
            offset_px: uf(rng, RING_OFFSET.0, RING_OFFSET.1) * r1_px,
            width_px: uf(rng, RING_WIDTH.0, RING_WIDTH.1) * r1_px,
            gain: uf32(rng, RING_GAIN.0, RING_GAIN.1),
        }
    }

    /// How far outside the rim the ring reaches (px): what other decorations keep clear of.
    pub(super) fn keep_clear_px(&self) -> f64 {
        match *self {
            Ring::Off => 0.0,
            Ring::Flush { width_px, .. } => width_px as f64,
            Ring::Offset {
                offset_px,
                width_px,
                ..
            } => offset_px + RING_REACH_WIDTHS * width_px,
        }
    }

    /// Half the side of the box searched around the rim's box (px).
    fn pad_px(&self) -> f64 {
        match *self {
            Ring::Off => 0.0,
            Ring::Flush { width_px, .. } => 2.0 * width_px as f64 + 3.0,
            Ring::Offset { .. } => self.keep_clear_px() + 3.0,
        }
    }

    /// Brightening at signed distance `d` from the rim, `None` beyond the ring's reach.
    fn gain_at(&self, d: f64) -> Option<f32> {
        match *self {
            Ring::Off => None,
            Ring::Flush { width_px, gain } => {
                let d = d as f32;
                if d > 2.0 * width_px {
                    return None;
                }
                let p = if d <= 0.0 {
                    1.0
                } else {
                    (-3.0 * d / width_px).exp()
                };
                Some(gain * p)
            }
            Ring::Offset {
                offset_px,
                width_px,
                gain,
            } => {
                let z = (d - offset_px) / width_px;
                if z.abs() > RING_REACH_WIDTHS {
                    return None;
                }
                Some(gain * (-0.5 * z * z).exp() as f32)
            }
        }
    }

    /// The `features` entry of a drawn ring.
    pub(super) fn feature(&self, dark_field: bool) -> Option<&'static str> {
        match (self, dark_field) {
            (Ring::Off, _) => None,
            (Ring::Flush { .. }, false) => Some("bright_rim"),
            (Ring::Flush { .. }, true) => Some("dark_rim"),
            (Ring::Offset { .. }, false) => Some("bright_ring"),
            (Ring::Offset { .. }, true) => Some("dark_ring"),
        }
    }
}

/// Multiplies the albedo by 1 ± gain·profile around the rim (darker in dark field, where
/// compressed tissue scatters less light back into the objective).
pub(super) fn compressed_ring(
    alb: &mut [f32],
    (w, h): (usize, usize),
    rim: &Rim,
    ring: &Ring,
    dark_field: bool,
) {
    if *ring == Ring::Off {
        return;
    }
    let pol = if dark_field { -1.0 } else { 1.0 };
    let (ex, ey) = rim.half_extents();
    let (cx, cy) = rim.centre();
    let pad = ring.pad_px();
    let x0 = (cx - ex - pad).floor().max(0.0) as usize;
    let x1 = ((cx + ex + pad).ceil() as usize).min(w - 1);
    let y0 = (cy - ey - pad).floor().max(0.0) as usize;
    let y1 = ((cy + ey + pad).ceil() as usize).min(h - 1);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if let Some(g) = ring.gain_at(rim.sdist(x as f64, y as f64)) {
                alb[y * w + x] *= 1.0 + pol * g;
            }
        }
    }
}

/// 1–3 dark furrows that run past the hole: each comes within 0.5–4 % of r1 of the rim at
/// one point and curves away from it on both sides, like a straight fold passing a round hole.
/// Returns how many were drawn.
pub(super) fn rim_wrinkles(
    alb: &mut [f32],
    (w, h): (usize, usize),
    rim: &Rim,
    r1_px: f64,
    rng: &mut Pcg64Mcg,
) -> usize {
    let n = rng.random_range(RIM_WRINKLES);
    for _ in 0..n {
        let stroke = rim_wrinkle(rim, r1_px, rng);
        let albedo = uf32(rng, WRINKLE_ALBEDO.0, WRINKLE_ALBEDO.1);
        apply_stroke_scalar(alb, w, h, &stroke, albedo);
    }
    n
}

/// One furrow's path and profile: outside the rim by gap + half-width at its closest point,
/// tapering at both ends.
fn rim_wrinkle(rim: &Rim, r1_px: f64, rng: &mut Pcg64Mcg) -> Stroke {
    let t_mid = uf(rng, 0.0, TAU);
    let half_span = uf(rng, WRINKLE_HALF_SPAN_RAD.0, WRINKLE_HALF_SPAN_RAD.1);
    let half_width = uf32(rng, WRINKLE_HALF_WIDTH_PX.0, WRINKLE_HALF_WIDTH_PX.1);
    let gap = uf(rng, WRINKLE_GAP.0, WRINKLE_GAP.1) * r1_px + half_width as f64;
    let departure = uf(rng, WRINKLE_DEPARTURE.0, WRINKLE_DEPARTURE.1) * r1_px;
    let length_px = 2.0 * half_span * r1_px;
    let n = ((length_px * WRINKLE_POINTS_PER_PX).ceil() as usize).max(8);
    let mut s = Stroke {
        pts: Vec::with_capacity(n + 1),
        hw: Vec::with_capacity(n + 1),
        st: Vec::with_capacity(n + 1),
    };
    for i in 0..=n {
        let f = i as f64 / n as f64;
        let dt = (2.0 * f - 1.0) * half_span;
        let t = t_mid + dt;
        let (px, py) = rim.point(t);
        let (nx, ny) = rim.normal(t);
        let d = gap + departure * dt * dt;
        s.pts.push([(px + d * nx) as f32, (py + d * ny) as f32]);
        // Fades in and out over its length, strongest where it passes the rim.
        let taper = (1.0 - (2.0 * f - 1.0).powi(2)) as f32;
        s.hw.push(half_width * (0.4 + 0.6 * taper));
        s.st.push(taper.sqrt());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::super::rim::RimShape;
    use super::super::rng_for;
    use super::*;
    use crate::ellipse::Ellipse;

    fn rim(seed: u64) -> Rim {
        let e = Ellipse::new(200.0, 160.0, 110.0, 80.0, 0.4);
        Rim::irregular(e, RimShape::draw(&mut rng_for(seed, 16)))
    }

    #[test]
    fn wrinkles_pass_close_to_the_rim_but_stay_outside() {
        for seed in 0..30 {
            let rim = rim(seed);
            let s = rim_wrinkle(&rim, 110.0, &mut rng_for(seed, 18));
            let closest = s
                .pts
                .iter()
                .zip(&s.hw)
                .map(|(p, hw)| rim.sdist(p[0] as f64, p[1] as f64) - *hw as f64)
                .fold(f64::MAX, f64::min);
            // The normal of the base ellipse is not quite the rim's, hence the slack.
            assert!(closest > -0.5, "edge {closest} px inside the rim");
            assert!(closest < 0.06 * 110.0, "closest approach {closest} px");
        }
    }

    #[test]
    fn offset_ring_is_brightest_at_its_offset() {
        let ring = Ring::Offset {
            offset_px: 10.0,
            width_px: 3.0,
            gain: 0.2,
        };
        assert_eq!(ring.gain_at(10.0), Some(0.2));
        assert!(ring.gain_at(5.0).unwrap() < 0.1);
        assert_eq!(ring.gain_at(20.0), None);
        assert_eq!(ring.keep_clear_px(), 19.0);
    }
}
