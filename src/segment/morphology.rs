//! Binary opening by a square, a few vector operations per pixel.
//!
//! The candidate search opens a dozen masks per frame; imageproc's opening goes through two
//! distance transforms per mask, which cost more than everything else on the reduced image.
//! A square structuring element is separable, and for the small radii used (1–3 px) each 1-D
//! erosion or dilation is the AND or OR of a few shifted copies of a row (or of neighbouring
//! rows): loops the compiler turns into wide vector instructions. Pixels outside the image take
//! no part (as in imageproc: the border neither erodes nor dilates).

/// Open a 0/255 mask in place by the square of side 2r + 1 (erosion, then dilation): the same
/// result as `imageproc::morphology::open_mut(mask, Norm::LInf, r)`.
pub fn open_square(mask: &mut [u8], width: usize, height: usize, r: usize) {
    if r == 0 || width == 0 || height == 0 {
        return;
    }
    debug_assert_eq!(mask.len(), width * height);
    let mut tmp = mask.to_vec();
    // Erode: a pixel stays set if its whole (clipped) window is set.
    rows(mask, &mut tmp, width, r, |a, b| a & b);
    cols(&tmp, mask, width, height, r, |a, b| a & b);
    // Dilate: a pixel is set if anything in its (clipped) window is.
    tmp.copy_from_slice(mask);
    rows(mask, &mut tmp, width, r, |a, b| a | b);
    cols(&tmp, mask, width, height, r, |a, b| a | b);
}

/// `dst` (a copy of `src` on entry) combined with `src` shifted by 1..=r either way along rows.
fn rows(src: &[u8], dst: &mut [u8], w: usize, r: usize, op: impl Fn(u8, u8) -> u8 + Copy) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        for k in 1..=r.min(w - 1) {
            for (o, &v) in d[..w - k].iter_mut().zip(&s[k..]) {
                *o = op(*o, v);
            }
            for (o, &v) in d[k..].iter_mut().zip(&s[..w - k]) {
                *o = op(*o, v);
            }
        }
    }
}

/// `dst` = `src` combined with the rows 1..=r above and below it.
fn cols(
    src: &[u8],
    dst: &mut [u8],
    w: usize,
    h: usize,
    r: usize,
    op: impl Fn(u8, u8) -> u8 + Copy,
) {
    dst.copy_from_slice(src);
    for y in 0..h {
        let out = &mut dst[y * w..(y + 1) * w];
        for k in 1..=r {
            for yy in [y.checked_sub(k), Some(y + k).filter(|&v| v < h)]
                .into_iter()
                .flatten()
            {
                for (o, &v) in out.iter_mut().zip(&src[yy * w..(yy + 1) * w]) {
                    *o = op(*o, v);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};
    use imageproc::distance_transform::Norm;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Identical to imageproc's opening on any mask, size and radius.
        #[test]
        fn matches_imageproc(w in 1usize..40, h in 1usize..40, r in 0u8..4, density in 0.0f64..1.0, seed in any::<u64>()) {
            let mut state = seed | 1;
            let data: Vec<u8> = (0..w * h).map(|_| {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                if ((state % 1000) as f64) < density * 1000.0 { 255 } else { 0 }
            }).collect();
            // imageproc opens a mask with no set pixel to a full one (its distance transform has
            // nothing to measure from); that case is tested on its own below.
            prop_assume!(data.iter().any(|&v| v != 0));
            // A full mask has no background to measure from either: imageproc erodes a full
            // 1×1 mask to nothing at r ≥ 2 (a proptest case), though any larger full mask stays
            // full. Full masks are tested on their own below.
            prop_assume!(data.contains(&0));
            let mut expected = GrayImage::from_raw(w as u32, h as u32, data.clone()).unwrap();
            // The same quirk inside the opening: when the erosion leaves no set pixel, its
            // dilation fills the frame (a proptest case: [255, 0] at r = 3). The opening of such
            // a mask is empty.
            imageproc::morphology::erode_mut(&mut expected, Norm::LInf, r);
            if expected.as_raw().iter().any(|&v| v != 0) {
                imageproc::morphology::dilate_mut(&mut expected, Norm::LInf, r);
            }
            let mut ours = data;
            open_square(&mut ours, w, h, r as usize);
            prop_assert_eq!(ours, expected.into_raw());
        }
    }

    #[test]
    fn a_full_mask_stays_full() {
        for (w, h) in [(1, 1), (3, 1), (5, 5)] {
            for r in 0..4 {
                let mut m = vec![255u8; w * h];
                open_square(&mut m, w, h, r);
                assert!(m.iter().all(|&v| v == 255), "{w}×{h}, r = {r}");
            }
        }
    }

    #[test]
    fn an_empty_mask_stays_empty() {
        for (w, h) in [(1, 1), (5, 3), (40, 40)] {
            let mut m = vec![0u8; w * h];
            open_square(&mut m, w, h, 2);
            assert!(m.iter().all(|&v| v == 0));
        }
    }

    #[test]
    fn a_line_thinner_than_the_square_vanishes_and_a_block_survives() {
        let (w, h) = (30, 20);
        let img = GrayImage::from_fn(w as u32, h as u32, |x, y| {
            Luma([
                if y == 3 || ((10..20).contains(&x) && (8..16).contains(&y)) {
                    255
                } else {
                    0
                },
            ])
        });
        let mut m = img.into_raw();
        open_square(&mut m, w, h, 2);
        assert!(m[3 * w..4 * w].iter().all(|&v| v == 0));
        assert_eq!(m[12 * w + 15], 255);
        assert_eq!(m.iter().filter(|&&v| v != 0).count(), 80);
    }
}
