//! Sampling and filtering shared by the measuring pipeline, the calibration and the synthetic
//! renderers: one bilinear sampler, one Gaussian kernel, one separable Gaussian blur, and the
//! one [`Polarity`] of a mark against its background.
//!
//! Conventions, for every function here:
//! - x = columns rightwards, y = rows downwards; the centre of pixel (i, j) is at (i, j), so
//!   (0, 0) is the centre of the top-left pixel and the image spans −0.5 ≤ x < w − 0.5.
//! - Borders are clamped (the nearest edge pixel is repeated), never zero-padded: a blur or a
//!   sample near the edge sees the edge value, not a dark frame.
//! - A Gaussian kernel of σ pixels has radius ⌈k·σ⌉ taps for a truncation of k standard
//!   deviations, chosen by the caller (see [`RENDER_RADIUS_SIGMAS`], [`MEASURE_RADIUS_SIGMAS`]),
//!   and its taps sum to 1.

use crate::image_io::{GreyImage, GreyPixel};
use std::fmt;

/// Whether a mark (a hole, a tick, a scale bar) is darker or brighter than its background.
///
/// One enum for a request and a finding: a caller may ask for [`Polarity::Auto`] (try both),
/// and what a measurement reports is always [`Polarity::Dark`] or [`Polarity::Bright`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// Try both and keep the more convincing mark (a request only, never a finding).
    #[default]
    Auto,
    /// A dark mark on a brighter background (a hole in bright-field light, black ticks).
    Dark,
    /// A bright mark on a darker background (a hole in dark-field light, white ticks).
    Bright,
}

impl fmt::Display for Polarity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Polarity::Auto => "auto",
            Polarity::Dark => "dark",
            Polarity::Bright => "bright",
        })
    }
}

#[cfg(any(test, feature = "synth"))] // only the renderers of frames and slides (and tests) use it
/// Truncation of the kernels that render synthetic frames and slides: at 3.5 σ the dropped tail
/// weighs 2·10⁻³ of the centre tap, below a grey level of an 8-bit frame, so the rendered blur
/// has no visible edge. Changing it would change every synthetic frame and the truth tests
/// built on them.
pub const RENDER_RADIUS_SIGMAS: f64 = 3.5;

/// Truncation of the kernel that smooths the rim profiles (`segment::rim`): 3 σ keeps the
/// window short along a profile only a few pixels long. The measured rim positions depend on
/// it, so it is not [`RENDER_RADIUS_SIGMAS`]: changing it would move every measurement.
pub const MEASURE_RADIUS_SIGMAS: f64 = 3.0;

/// The float types a kernel is computed in: f64 for accuracy, f32 where the renderer has always
/// computed its kernel in f32 (its frames, and the truth tests on them, depend on the last bit).
pub trait KernelFloat:
    Copy + std::iter::Sum + std::ops::Mul<Output = Self> + std::ops::Div<Output = Self>
{
    /// `self` from a small integer (exact).
    fn from_int(i: i32) -> Self;
    /// `self` from an f64 constant (rounded).
    fn from_f64(v: f64) -> Self;
    /// e^self.
    fn exp(self) -> Self;
    /// ⌈self⌉ as a tap count.
    fn ceil_int(self) -> i32;
    /// A sample, widened to `Self` (exact).
    #[cfg(any(test, feature = "synth"))]
    fn from_sample(v: f32) -> Self;
    /// Back to a sample (rounded to nearest).
    #[cfg(any(test, feature = "synth"))]
    fn to_sample(self) -> f32;
}

impl KernelFloat for f32 {
    fn from_int(i: i32) -> Self {
        i as f32
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn exp(self) -> Self {
        f32::exp(self)
    }
    fn ceil_int(self) -> i32 {
        self.ceil() as i32
    }
    #[cfg(any(test, feature = "synth"))]
    fn from_sample(v: f32) -> Self {
        v
    }
    #[cfg(any(test, feature = "synth"))]
    fn to_sample(self) -> f32 {
        self
    }
}

impl KernelFloat for f64 {
    fn from_int(i: i32) -> Self {
        f64::from(i)
    }
    fn from_f64(v: f64) -> Self {
        v
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn ceil_int(self) -> i32 {
        self.ceil() as i32
    }
    #[cfg(any(test, feature = "synth"))]
    fn from_sample(v: f32) -> Self {
        f64::from(v)
    }
    #[cfg(any(test, feature = "synth"))]
    fn to_sample(self) -> f32 {
        self as f32
    }
}

/// The unnormalised taps e^(−i²/2σ²), i = −r..=r with r = ⌈radius_sigmas·σ⌉, of a Gaussian of
/// standard deviation `sigma_px` (in taps), computed in `F`. Callers want
/// [`gaussian_kernel`]; the taps alone serve a kernel normalised in another precision.
///
/// # Panics
/// If `sigma_px` is not positive and finite.
pub fn gaussian_taps<F: KernelFloat + Into<f64>>(sigma_px: F, radius_sigmas: f64) -> Vec<F> {
    let s: f64 = sigma_px.into();
    assert!(
        s.is_finite() && s > 0.0,
        "Gaussian sigma must be positive, got {s}"
    );
    let r = (F::from_f64(radius_sigmas) * sigma_px).ceil_int();
    let two_var = F::from_int(2) * sigma_px * sigma_px;
    (-r..=r)
        .map(|i| (F::from_int(-(i * i)) / two_var).exp())
        .collect()
}

/// Scale `taps` to sum to 1 (summed in order, in `F`).
pub fn normalised<F: KernelFloat>(mut taps: Vec<F>) -> Vec<F> {
    let s: F = taps.iter().copied().sum();
    taps.iter_mut().for_each(|v| *v = *v / s);
    taps
}

#[cfg(any(test, feature = "synth"))] // only the renderers of frames and slides (and tests) use it
/// The normalised 1-D Gaussian of standard deviation `sigma_px` (in taps), truncated at
/// `radius_sigmas` standard deviations: 2·⌈radius_sigmas·sigma_px⌉ + 1 taps, centred, summing
/// to 1, computed in `F`.
///
/// # Panics
/// If `sigma_px` is not positive and finite.
pub fn gaussian_kernel<F: KernelFloat + Into<f64>>(sigma_px: F, radius_sigmas: f64) -> Vec<F> {
    normalised(gaussian_taps(sigma_px, radius_sigmas))
}

#[cfg(any(test, feature = "synth"))] // only the renderers of frames and slides (and tests) use it
/// Blurs below this σ (pixels) are returned unchanged: the kernel would be a single tap of 1.
const MIN_BLUR_SIGMA_PX: f64 = 0.05;

#[cfg(any(test, feature = "synth"))] // only the renderers of frames and slides (and tests) use it
/// Separable Gaussian blur of a `w`×`h` row-major plane with clamped borders, accumulated in
/// f64; a σ at or below 0.05 px (or an empty plane) returns a copy.
///
/// # Panics
/// If `src.len() != w * h`.
pub fn gaussian_blur(
    src: &[f32],
    w: usize,
    h: usize,
    sigma_px: f64,
    radius_sigmas: f64,
) -> Vec<f32> {
    assert_eq!(src.len(), w * h, "plane size does not match {w}x{h}");
    if sigma_px <= MIN_BLUR_SIGMA_PX || w == 0 || h == 0 {
        return src.to_vec();
    }
    let k: Vec<f64> = gaussian_kernel(sigma_px, radius_sigmas);
    let mut out = src.to_vec();
    let mut tmp = vec![0f32; w * h];
    blur_separable(&mut out, &mut tmp, w, h, &k);
    out
}

#[cfg(any(test, feature = "synth"))] // only the renderers of frames and slides (and tests) use it
/// Blur `plane` (`w`×`h`, row-major) in place with the separable kernel `k` (odd length,
/// centred), rows first, borders clamped; `tmp` (as large as `plane`) holds the rows' result.
/// Each output sums its taps in order, in `F`: f64 for measuring, f32 where the renderer's
/// frames have always been made so.
///
/// # Panics
/// If `plane` or `tmp` is not `w * h` long.
pub fn blur_separable<F: KernelFloat + std::ops::AddAssign>(
    plane: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    k: &[F],
) {
    assert!(
        plane.len() == w * h && tmp.len() == w * h,
        "plane size does not match {w}x{h}"
    );
    if w == 0 || h == 0 {
        return;
    }
    let r = k.len() / 2;
    let mut acc: Vec<F> = vec![F::from_int(0); w];
    // Along x: each row with its ends repeated r times, so every tap reads a slice.
    let mut padded = vec![0f32; w + 2 * r];
    for (src, dst) in plane.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        padded[r..r + w].copy_from_slice(src);
        padded[..r].fill(src[0]);
        padded[r + w..].fill(src[w - 1]);
        accumulate_taps(&mut acc, k, |j| &padded[j..j + w]);
        dst.iter_mut()
            .zip(&acc)
            .for_each(|(d, a)| *d = a.to_sample());
    }
    // Along y: the rows r above and below, clamped at the top and bottom.
    for (y, dst) in plane.chunks_exact_mut(w).enumerate() {
        accumulate_taps(&mut acc, k, |j| {
            let sy = (y as i64 + j as i64 - r as i64).clamp(0, h as i64 - 1) as usize;
            &tmp[sy * w..(sy + 1) * w]
        });
        dst.iter_mut()
            .zip(&acc)
            .for_each(|(d, a)| *d = a.to_sample());
    }
}

#[cfg(any(test, feature = "synth"))]
/// `acc[x] = Σ_j k[j]·row(j)[x]`, summed in tap order from zero.
fn accumulate_taps<'a, F: KernelFloat + std::ops::AddAssign>(
    acc: &mut [F],
    k: &[F],
    row: impl Fn(usize) -> &'a [f32],
) {
    acc.fill(F::from_int(0));
    for (j, &kj) in k.iter().enumerate() {
        for (a, &s) in acc.iter_mut().zip(row(j)) {
            *a += kj * F::from_sample(s);
        }
    }
}

/// Bilinear sample of `grey` at (x, y), scaled to [0, 1] by the pixel type's unit; pixel
/// centres at integers, and a point outside [0, w − 1] × [0, h − 1] is clamped onto it (the
/// edge value, not an extrapolation). Images of one row or column work too.
///
/// # Panics
/// On an empty image.
#[inline]
pub fn bilinear<P: GreyPixel>(grey: &GreyImage<P>, x: f64, y: f64) -> f32 {
    let w = grey.width() as usize;
    let h = grey.height() as usize;
    assert!(w > 0 && h > 0, "bilinear sample of an empty image");
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    // The left/top pixel of the pair stops one short of the edge, so a point on the last
    // column interpolates with weight 1 on it rather than reading past it. The cast is the
    // floor: x and y are non-negative after the clamp. It goes through u32, which holds every
    // width and height, because a saturating cast to u32 takes half the instructions of one
    // to usize, and this runs for every sample of every rim and crack profile.
    let x0 = (x as u32 as usize).min(w.saturating_sub(2));
    let y0 = (y as u32 as usize).min(h.saturating_sub(2));
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let fx = (x - x0 as f64) as f32;
    let fy = (y - y0 as f64) as f32;
    let raw = grey.as_raw();
    let at = |xx: usize, yy: usize| raw[yy * w + xx].raw_f32();
    let (p00, p10) = (at(x0, y0), at(x1, y0));
    let (p01, p11) = (at(x0, y1), at(x1, y1));
    let top = p00 + fx * (p10 - p00);
    let bottom = p01 + fx * (p11 - p01);
    (top + fy * (bottom - top)) * P::UNIT
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_io::GreyF32;
    use proptest::prelude::*;

    fn ramp(w: u32, h: u32) -> GreyF32 {
        GreyF32::from_fn(w, h, |x, y| image::Luma([x as f32 + 10.0 * y as f32]))
    }

    #[test]
    fn bilinear_hits_pixel_centres_at_integers() {
        let img = ramp(5, 4);
        for y in 0..4 {
            for x in 0..5 {
                assert_eq!(
                    bilinear(&img, x as f64, y as f64),
                    x as f32 + 10.0 * y as f32
                );
            }
        }
    }

    #[test]
    fn bilinear_is_exact_on_a_plane_and_clamps_outside() {
        let img = ramp(5, 4);
        assert!((bilinear(&img, 1.25, 2.5) - 26.25).abs() < 1e-5);
        assert_eq!(bilinear(&img, -3.0, -1.0), 0.0);
        assert_eq!(bilinear(&img, 9.0, 7.0), 34.0);
        assert!((bilinear(&img, 4.0, 3.0) - 34.0).abs() < 1e-5);
    }

    #[test]
    fn bilinear_reads_a_single_pixel_image_and_scales_u8() {
        let one = GreyF32::from_pixel(1, 1, image::Luma([0.25]));
        assert_eq!(bilinear(&one, 0.7, -2.0), 0.25);
        let g = image::GrayImage::from_raw(2, 1, vec![0, 255]).unwrap();
        assert!((bilinear(&g, 0.5, 0.0) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn kernel_radius_and_sum_follow_the_truncation() {
        let k3 = gaussian_kernel(1.0f64, MEASURE_RADIUS_SIGMAS);
        let k35 = gaussian_kernel(1.0f64, RENDER_RADIUS_SIGMAS);
        assert_eq!(k3.len(), 7);
        assert_eq!(k35.len(), 9);
        for k in [&k3, &k35] {
            assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let n = k.len();
            for i in 0..n / 2 {
                assert_eq!(k[i], k[n - 1 - i], "symmetric");
                assert!(k[i] < k[i + 1], "rising to the centre");
            }
        }
        // Tap ratio of a Gaussian: k(1)/k(0) = exp(-1/(2σ²)).
        let k = gaussian_kernel(2.0f64, 3.0);
        let c = k.len() / 2;
        assert!((k[c + 1] / k[c] - (-1.0f64 / 8.0).exp()).abs() < 1e-12);
        // The f32 kernel is the f64 one to f32 precision.
        let k32 = gaussian_kernel(2.0f32, 3.0);
        assert_eq!(k32.len(), k.len());
        for (a, b) in k32.iter().zip(&k) {
            assert!((f64::from(*a) - b).abs() < 1e-6);
        }
    }

    #[test]
    fn blur_keeps_a_constant_and_moves_no_edge() {
        let flat = vec![0.3f32; 6 * 5];
        for v in gaussian_blur(&flat, 6, 5, 1.5, RENDER_RADIUS_SIGMAS) {
            assert!((v - 0.3).abs() < 1e-6);
        }
        // A symmetric step stays symmetric about its centre after blurring.
        let w = 21;
        let step: Vec<f32> = (0..w)
            .map(|x| {
                if x < 10 {
                    0.0
                } else if x > 10 {
                    1.0
                } else {
                    0.5
                }
            })
            .collect();
        let b = gaussian_blur(&step, w, 1, 2.0, RENDER_RADIUS_SIGMAS);
        assert!((b[10] - 0.5).abs() < 1e-6);
        for d in 1..10 {
            assert!((b[10 - d] + b[10 + d] - 1.0).abs() < 1e-5);
        }
        assert_eq!(gaussian_blur(&step, w, 1, 0.01, RENDER_RADIUS_SIGMAS), step);
    }

    proptest! {
        /// Bilinear interpolation never leaves the range of the four pixels around it.
        #[test]
        fn bilinear_stays_within_the_pixel_range(
            w in 1u32..6, h in 1u32..6, seed in any::<u64>(), x in -2.0f64..8.0, y in -2.0f64..8.0
        ) {
            let img = GreyF32::from_fn(w, h, |i, j| {
                let v = (seed ^ (i as u64 * 31 + j as u64 * 977)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                image::Luma([(v >> 40) as f32 / (1u64 << 24) as f32])
            });
            let (lo, hi) = img.as_raw().iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            let v = bilinear(&img, x, y);
            prop_assert!(v >= lo - 1e-6 && v <= hi + 1e-6);
        }

        /// A blur keeps the plane's mean inside its range and never overshoots it.
        #[test]
        fn blur_stays_within_the_input_range(
            vals in proptest::collection::vec(0.0f32..1.0, 12), sigma in 0.1f64..3.0
        ) {
            let b = gaussian_blur(&vals, 4, 3, sigma, MEASURE_RADIUS_SIGMAS);
            let (lo, hi) = vals.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            for v in b {
                prop_assert!(v >= lo - 1e-5 && v <= hi + 1e-5);
            }
        }

        /// The row-at-a-time blur gives, bit for bit, each output's clamped taps summed in
        /// order, rows first: the sums the renderer (f32) and the measuring (f64) always made.
        #[test]
        fn separable_blur_is_the_ordered_clamped_sum(
            vals in proptest::collection::vec(0.0f32..1.0, 35), sigma in 0.3f32..2.5
        ) {
            let (w, h) = (7usize, 5usize);
            let k32: Vec<f32> = gaussian_kernel(sigma, RENDER_RADIUS_SIGMAS);
            let k64: Vec<f64> = gaussian_kernel(f64::from(sigma), MEASURE_RADIUS_SIGMAS);
            fn naive<F: KernelFloat + std::ops::AddAssign>(v: &[f32], w: usize, h: usize, k: &[F]) -> Vec<f32> {
                let r = (k.len() / 2) as i64;
                let pass = |src: &[f32], along_x: bool| -> Vec<f32> {
                    (0..w * h)
                        .map(|i| {
                            let (x, y) = ((i % w) as i64, (i / w) as i64);
                            let mut acc = F::from_int(0);
                            for (j, &kj) in k.iter().enumerate() {
                                let o = j as i64 - r;
                                let at = if along_x {
                                    (y * w as i64 + (x + o).clamp(0, w as i64 - 1)) as usize
                                } else {
                                    ((y + o).clamp(0, h as i64 - 1) * w as i64 + x) as usize
                                };
                                acc += kj * F::from_sample(src[at]);
                            }
                            acc.to_sample()
                        })
                        .collect()
                };
                pass(&pass(v, true), false)
            }
            let mut tmp = vec![0f32; w * h];
            let mut got = vals.clone();
            blur_separable(&mut got, &mut tmp, w, h, &k32);
            prop_assert_eq!(got, naive(&vals, w, h, &k32));
            let mut got = vals.clone();
            blur_separable(&mut got, &mut tmp, w, h, &k64);
            prop_assert_eq!(got, naive(&vals, w, h, &k64));
        }
    }
}
