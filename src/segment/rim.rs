//! Sub-pixel rim points on the full-resolution grey image.
//!
//! Along the outward normals of a guide ellipse, the grey-level profile is sampled at sub-pixel
//! steps, smoothed with a Gaussian, differentiated, and the strongest edge of the expected sign
//! is located by a parabola through the derivative's peak: the classic gradient-maximum edge
//! (Canny 1986) restricted to one dimension, as in Devernay's sub-pixel refinement (1995). It
//! sees the rim on the grey levels themselves, so it does not inherit the half-pixel bias of a
//! binary mask's pixel centres.

use crate::ellipse::Ellipse;
#[cfg(test)]
use crate::image_io::GreyF32;
use crate::image_io::{GreyImage, GreyPixel};
use crate::imageops::{bilinear, gaussian_taps, normalised, MEASURE_RADIUS_SIGMAS};
use crate::rect::Rect;

/// Where and how to look for the rim.
#[derive(Debug, Clone, Copy)]
pub struct RimSearch {
    /// Search ± this distance (px) along each normal of the guide ellipse.
    pub half_width_px: f64,
    /// +1 when the image gets brighter going outwards (a dark hole), −1 for a bright hole.
    pub outward_sign: f32,
    /// The pixels the samples must stay inside (their bilinear reads included).
    pub bounds: Rect,
    /// A quick search to guide a later one: 1 px steps and a single profile per normal, a
    /// quarter of the samples, locating the edge to about a tenth of a pixel instead of a
    /// hundredth.
    pub coarse: bool,
}

/// One located rim point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimPoint {
    /// Position, x (px).
    pub x: f64,
    /// Position, y (px).
    pub y: f64,
    /// Peak derivative along the normal (grey levels per px, in the expected direction).
    pub strength: f32,
    /// Mean grey level on the hole's side of the edge, `LEVEL_OFFSETS_PX` from it.
    pub inner: f32,
    /// Mean grey level on the tissue's side of the edge, as far from it.
    pub outer: f32,
}

/// Distances (px) from a located edge at which the grey levels on its two sides are read: past
/// the blur of the edge itself, close enough to stay on the hole and the tissue next to it.
pub const LEVEL_OFFSETS_PX: [f64; 3] = [3.0, 4.0, 5.0];

const STEP_PX: f64 = 0.5;
const COARSE_STEP_PX: f64 = 1.0;
const SMOOTH_SIGMA_PX: f64 = 1.0;

/// The variance (px²) the search adds to an edge's own blur before it measures the slope: its
/// Gaussian smoothing (σ = 1 px), the bilinear interpolation (a triangle of variance 1/6), the
/// pixel's box (1/12) and the central difference over 1 px (1/12).
pub const SEARCH_BLUR_VARIANCE_PX2: f64 =
    SMOOTH_SIGMA_PX * SMOOTH_SIGMA_PX + 1.0 / 6.0 + 1.0 / 12.0 + 1.0 / 12.0;
/// Offsets along the tangent whose samples are averaged, to smooth texture along the rim: two
/// profiles 1.5 px apart cost two-thirds of three and measured as accurately.
const TANGENTIAL_PX: [f64; 2] = [-0.75, 0.75];

/// Parameters t of `n` points spread uniformly in arc length around the ellipse.
pub fn arc_length_parameters(e: &Ellipse, n: usize) -> Vec<f64> {
    const FINE: usize = 2048;
    let mut cum = Vec::with_capacity(FINE + 1);
    cum.push(0.0);
    let dt = std::f64::consts::TAU / FINE as f64;
    // sin and cos of the midpoints by rotation, not by calls: this runs twice per frame.
    let (step_sin, step_cos) = dt.sin_cos();
    let (mut sin_t, mut cos_t) = (0.5 * dt).sin_cos();
    for i in 0..FINE {
        let (a, b) = (e.r1_px * sin_t, e.r2_px * cos_t);
        cum.push(cum[i] + (a * a + b * b).sqrt() * dt);
        (sin_t, cos_t) = (
            sin_t * step_cos + cos_t * step_sin,
            cos_t * step_cos - sin_t * step_sin,
        );
    }
    let total = cum[FINE];
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let s = (k as f64 + 0.5) / n as f64 * total;
        while j + 1 < FINE && cum[j + 1] < s {
            j += 1;
        }
        let frac = (s - cum[j]) / (cum[j + 1] - cum[j]).max(1e-12);
        out.push((j as f64 + frac) * dt);
    }
    out
}

/// Search the rim along `n` normals of `guide`, at the parameters of
/// [`arc_length_parameters`]; `None` where no edge of the expected sign is found inside the
/// window or the window leaves the bounds. `centres[i]`, when given, moves normal i's window
/// along the normal by that many px (outwards positive): where a smooth model of the rim
/// expects it, rather than on the guide ellipse.
pub fn search<P: GreyPixel>(
    grey: &GreyImage<P>,
    guide: &Ellipse,
    n: usize,
    centres: Option<&[f64]>,
    opts: &RimSearch,
) -> Vec<Option<RimPoint>> {
    let stencil = Stencil::new(opts);
    let mut work = Profiles {
        profile: vec![0f32; stencil.len],
        deriv: vec![0f32; stencil.len],
    };
    arc_length_parameters(guide, n)
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let normal = guide.outward_normal_at(t);
            let (x, y) = guide.point_at(t);
            let c = centres.map_or(0.0, |c| c[i]);
            let centre = (x + c * normal.0, y + c * normal.1);
            stencil.locate(grey, centre, normal, opts, &mut work)
        })
        .collect()
}

/// How one normal is sampled and differentiated: the same for every normal of a search.
struct Stencil {
    step_px: f64,
    tangential: &'static [f64],
    /// Samples each side of the window's centre, the window's padding included.
    samples: isize,
    len: usize,
    /// Samples at either end that only feed the smoothing.
    pad: usize,
    /// The smoothed central difference's half-width and taps.
    dpad: usize,
    dkernel: Vec<f32>,
}

/// The sample buffers of one normal, reused across normals.
struct Profiles {
    profile: Vec<f32>,
    deriv: Vec<f32>,
}

impl Stencil {
    fn new(opts: &RimSearch) -> Stencil {
        let (step_px, tangential): (f64, &'static [f64]) = if opts.coarse {
            (COARSE_STEP_PX, &[0.0])
        } else {
            (STEP_PX, &TANGENTIAL_PX)
        };
        // Taps in f64, normalised in f32: the order of operations the rim positions were always
        // measured with, kept so that they stay identical to the last bit.
        let kernel = normalised(
            gaussian_taps(SMOOTH_SIGMA_PX / step_px, MEASURE_RADIUS_SIGMAS)
                .into_iter()
                .map(|v| v as f32)
                .collect(),
        );
        // Sample beyond the window by the kernel's reach plus the difference stencil, so the
        // smoothed derivative inside the window never sees the clamped ends.
        let pad = kernel.len() / 2 + 2;
        let half = (opts.half_width_px / step_px).ceil() as usize;
        let samples = (half + pad) as isize;
        // Difference of the Gaussian's neighbours: (g * p)[k + 1] − (g * p)[k − 1] in one pass.
        let dpad = kernel.len() / 2 + 1;
        let dkernel: Vec<f32> = (0..2 * dpad + 1)
            .map(|m| {
                let at = |i: isize| {
                    usize::try_from(i)
                        .ok()
                        .and_then(|i| kernel.get(i).copied())
                        .unwrap_or(0.0)
                };
                let m = m as isize;
                at(m - 2) - at(m)
            })
            .collect();
        Stencil {
            step_px,
            tangential,
            samples,
            len: (2 * samples + 1) as usize,
            pad,
            dpad,
            dkernel,
        }
    }

    /// The rim point on the normal through `centre`, or `None` when the window leaves the
    /// bounds or holds no edge of the expected sign.
    fn locate<P: GreyPixel>(
        &self,
        grey: &GreyImage<P>,
        centre: (f64, f64),
        normal: (f64, f64),
        opts: &RimSearch,
        work: &mut Profiles,
    ) -> Option<RimPoint> {
        if !self.fits(centre, normal, opts.bounds) {
            return None;
        }
        self.sample(grey, centre, normal, &mut work.profile);
        self.differentiate(&work.profile, opts.outward_sign, &mut work.deriv);
        let (j, strength, delta) = self.strongest_edge(&work.deriv)?;
        let s = ((j as isize - self.samples) as f64 + delta as f64) * self.step_px;
        let (nx, ny) = normal;
        let (x, y) = (centre.0 + s * nx, centre.1 + s * ny);
        Some(RimPoint {
            x,
            y,
            strength: strength / (2.0 * self.step_px as f32),
            inner: side_level(grey, (x, y), normal, -1.0, opts.bounds),
            outer: side_level(grey, (x, y), normal, 1.0, opts.bounds),
        })
    }

    /// The samples of a normal fill a rectangle: if its corners are in bounds, so is every
    /// sample, and the sampling loop needs no test.
    fn fits(&self, (px, py): (f64, f64), (nx, ny): (f64, f64), bounds: Rect) -> bool {
        let reach = self.samples as f64 * self.step_px;
        let side = self.tangential.iter().fold(0f64, |m, o| m.max(o.abs()));
        let (tx, ty) = (-ny, nx);
        [
            (-reach, -side),
            (-reach, side),
            (reach, -side),
            (reach, side),
        ]
        .iter()
        .all(|&(s, o)| bounds.contains_point(px + s * nx + o * tx, py + s * ny + o * ty))
    }

    /// The grey levels along the normal, each the mean of the tangential offsets' samples.
    fn sample<P: GreyPixel>(
        &self,
        grey: &GreyImage<P>,
        (px, py): (f64, f64),
        (nx, ny): (f64, f64),
        profile: &mut [f32],
    ) {
        let (tx, ty) = (-ny, nx);
        let norm = 1.0 / self.tangential.len() as f32;
        for (j, slot) in profile.iter_mut().enumerate() {
            let s = (j as isize - self.samples) as f64 * self.step_px;
            let mut acc = 0f32;
            for &o in self.tangential {
                acc += bilinear(grey, px + s * nx + o * tx, py + s * ny + o * ty);
            }
            *slot = acc * norm;
        }
    }

    /// The central difference of the smoothed profile, signed so that the expected edge is
    /// positive, only where the search needs it (inside the padding).
    fn differentiate(&self, profile: &[f32], outward_sign: f32, deriv: &mut [f32]) {
        let (lo, hi) = (self.pad, self.len - 1 - self.pad);
        let n = hi + 1 - lo;
        let shifted = |m: usize| &profile[lo - self.dpad + m..][..n];
        let out = &mut deriv[lo..=hi];
        // Tap by tap over the whole window rather than window by window: every output still
        // sums its products in tap order from `Sum`'s own starting value, so each is bit for
        // bit the `.sum()` of its window's products, and the loop over outputs vectorises.
        let start: f32 = std::iter::empty::<f32>().sum();
        out.fill(start);
        for (m, &w) in self.dkernel.iter().enumerate() {
            for (o, &p) in out.iter_mut().zip(shifted(m)) {
                *o += p * w;
            }
        }
        for o in out.iter_mut() {
            *o *= outward_sign;
        }
    }

    /// The index of the derivative's largest positive value, that value, and the sub-sample
    /// offset of a parabola through it and its neighbours. A maximum on the window's edge is
    /// the slope of an edge outside it, not an edge.
    fn strongest_edge(&self, deriv: &[f32]) -> Option<(usize, f32, f32)> {
        let (lo, hi) = (self.pad, self.len - 1 - self.pad);
        let mut best: Option<(usize, f32)> = None;
        for (k, &v) in deriv.iter().enumerate().take(hi + 1).skip(lo) {
            if v > 0.0 && best.is_none_or(|(_, b)| v > b) {
                best = Some((k, v));
            }
        }
        let (j, strength) = best?;
        if j == lo || j == hi {
            return None;
        }
        let (a, b, c) = (deriv[j - 1], deriv[j], deriv[j + 1]);
        let denom = a - 2.0 * b + c;
        let delta = if denom < 0.0 {
            (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        Some((j, strength, delta))
    }
}

/// The mean grey level [`LEVEL_OFFSETS_PX`] from a located edge, on the hole's side (`side`
/// −1) or the tissue's (+1), clamped into the bounds.
fn side_level<P: GreyPixel>(
    grey: &GreyImage<P>,
    (x, y): (f64, f64),
    (nx, ny): (f64, f64),
    side: f64,
    bounds: Rect,
) -> f32 {
    LEVEL_OFFSETS_PX
        .iter()
        .map(|&d| {
            let (sx, sy) = bounds.clamp_point(x + side * d * nx, y + side * d * ny);
            bilinear(grey, sx, sy)
        })
        .sum::<f32>()
        / LEVEL_OFFSETS_PX.len() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc rendered with exact-area anti-aliasing (16×16 supersampling) and no blur.
    fn disc(w: u32, h: u32, e: &Ellipse, inside: f32, outside: f32) -> GreyF32 {
        GreyF32::from_fn(w, h, |x, y| {
            let mut cover = 0;
            for i in 0..16 {
                for j in 0..16 {
                    let sx = x as f64 - 0.5 + (i as f64 + 0.5) / 16.0;
                    let sy = y as f64 - 0.5 + (j as f64 + 0.5) / 16.0;
                    if e.signed_distance(sx, sy) < 0.0 {
                        cover += 1;
                    }
                }
            }
            let c = cover as f32 / 256.0;
            image::Luma([inside * c + outside * (1.0 - c)])
        })
    }

    #[test]
    fn the_derivative_by_taps_is_bit_for_bit_the_sum_over_each_window() {
        // The formulation rim positions were measured with before: one dot product per output.
        fn by_windows(st: &Stencil, profile: &[f32], outward_sign: f32) -> Vec<f32> {
            let (lo, hi) = (st.pad, st.len - 1 - st.pad);
            (lo..=hi)
                .map(|j| {
                    let window = &profile[j - st.dpad..=j + st.dpad];
                    let v: f32 = window.iter().zip(&st.dkernel).map(|(p, w)| p * w).sum();
                    outward_sign * v
                })
                .collect()
        }
        let mut rng = crate::rng::SplitMix64(0x2545_f491_4f6c_dd1d);
        for (coarse, half_width_px, sign) in
            [(true, 9.0, 1.0), (false, 21.5, -1.0), (false, 3.0, 1.0)]
        {
            let st = Stencil::new(&RimSearch {
                half_width_px,
                outward_sign: sign,
                bounds: Rect::new(0, 0, 10, 10),
                coarse,
            });
            for flat in [false, true] {
                let profile: Vec<f32> = (0..st.len)
                    .map(|_| {
                        if flat {
                            0.0
                        } else {
                            rng.below(100_000) as f32 / 7919.0
                        }
                    })
                    .collect();
                let mut deriv = vec![0f32; st.len];
                st.differentiate(&profile, sign, &mut deriv);
                let (lo, hi) = (st.pad, st.len - 1 - st.pad);
                let new: Vec<u32> = deriv[lo..=hi].iter().map(|v| v.to_bits()).collect();
                let old: Vec<u32> = by_windows(&st, &profile, sign)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                assert_eq!(new, old, "coarse {coarse}, half width {half_width_px}");
            }
        }
    }

    #[test]
    fn rim_points_lie_on_the_true_edge_to_a_few_hundredths_of_a_pixel() {
        let truth = Ellipse::new(80.3, 70.7, 50.2, 31.9, 0.6);
        let img = disc(170, 150, &truth, 0.2, 0.8);
        let guide = Ellipse::new(81.5, 69.0, 48.0, 33.5, 0.5);
        let pts = search(
            &img,
            &guide,
            200,
            None,
            &RimSearch {
                half_width_px: 6.0,
                outward_sign: 1.0,
                bounds: Rect::frame(170, 150),
                coarse: false,
            },
        );
        let found: Vec<_> = pts.into_iter().flatten().collect();
        assert_eq!(found.len(), 200);
        let mean: f64 = found
            .iter()
            .map(|p| truth.signed_distance(p.x, p.y))
            .sum::<f64>()
            / 200.0;
        let worst = found
            .iter()
            .map(|p| truth.signed_distance(p.x, p.y).abs())
            .fold(0.0, f64::max);
        assert!(mean.abs() < 0.02, "mean offset {mean}");
        assert!(worst < 0.15, "worst offset {worst}");
    }

    #[test]
    fn a_bright_hole_needs_the_opposite_sign() {
        let truth = Ellipse::new(60.0, 60.0, 30.0, 25.0, 0.0);
        let img = disc(120, 120, &truth, 0.9, 0.1);
        let opts = RimSearch {
            half_width_px: 4.0,
            outward_sign: -1.0,
            bounds: Rect::frame(120, 120),
            coarse: false,
        };
        let pts: Vec<_> = search(&img, &truth, 64, None, &opts)
            .into_iter()
            .flatten()
            .collect();
        assert_eq!(pts.len(), 64);
        let wrong = RimSearch {
            outward_sign: 1.0,
            ..opts
        };
        let weak: Vec<_> = search(&img, &truth, 64, None, &wrong)
            .into_iter()
            .flatten()
            .collect();
        assert!(weak.is_empty(), "no rising edge exists: {weak:?}");
    }

    #[test]
    fn windows_leaving_the_bounds_give_no_point() {
        let e = Ellipse::new(10.0, 50.0, 30.0, 20.0, 0.0);
        let img = GreyF32::new(100, 100);
        let opts = RimSearch {
            half_width_px: 3.0,
            outward_sign: 1.0,
            bounds: Rect::frame(100, 100),
            coarse: false,
        };
        let pts = search(&img, &e, 40, None, &opts);
        assert!(pts.iter().any(|p| p.is_none()));
        let pts = search(
            &img,
            &e,
            40,
            None,
            &RimSearch {
                coarse: true,
                ..opts
            },
        );
        assert!(pts.iter().any(|p| p.is_none()));
    }

    #[test]
    fn arc_length_spacing_is_even() {
        let e = Ellipse::new(0.0, 0.0, 100.0, 40.0, 0.0);
        let ts = arc_length_parameters(&e, 100);
        let pts: Vec<_> = ts.iter().map(|&t| e.point_at(t)).collect();
        let gaps: Vec<f64> = pts
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .collect();
        let (lo, hi) = gaps
            .iter()
            .fold((f64::MAX, 0f64), |(a, b), &g| (a.min(g), b.max(g)));
        assert!(hi / lo < 1.02, "{lo} {hi}");
    }
}
