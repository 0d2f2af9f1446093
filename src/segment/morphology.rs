//! Binary opening by a square, on masks packed 64 pixels to a word.
//!
//! The candidate search opens a dozen or more masks per frame; imageproc's opening goes
//! through two distance transforms per mask, which cost more than everything else on the
//! reduced image. A square structuring element is separable, and each 1-D erosion or dilation
//! is the AND or OR of a few shifted copies of a row (or of neighbouring rows). Packed into
//! bits, one word operation does the work of 64 pixel operations, so the opening costs little
//! more than packing the mask and unpacking it. Pixels outside the image take no part (as in
//! imageproc: the border neither erodes nor dilates).

/// Open a 0/255 mask in place by the square of side 2r + 1 (erosion, then dilation): the same
/// result as `imageproc::morphology::open_mut(mask, Norm::LInf, r)`.
pub fn open_square(mask: &mut [u8], width: usize, height: usize, r: usize) {
    if r == 0 || width == 0 || height == 0 {
        return;
    }
    debug_assert_eq!(mask.len(), width * height);
    let mut bits = Packed::of(mask, width, height);
    let mut scratch = bits.words.clone();
    for op in [Op::Erode, Op::Dilate] {
        bits.rows(&mut scratch, r, op);
        bits.cols(&mut scratch, r, op);
    }
    bits.unpack(mask);
}

#[derive(Clone, Copy, PartialEq)]
enum Op {
    Erode,
    Dilate,
}

impl Op {
    fn apply(self, a: u64, b: u64) -> u64 {
        match self {
            Op::Erode => a & b,
            Op::Dilate => a | b,
        }
    }

    /// What a pixel outside the image contributes: nothing, so the identity of the operation.
    fn outside(self) -> u64 {
        match self {
            Op::Erode => u64::MAX,
            Op::Dilate => 0,
        }
    }
}

/// A mask with pixel (x, y) at bit x % 64 of word y · stride + x / 64.
struct Packed {
    words: Vec<u64>,
    width: usize,
    height: usize,
    stride: usize,
}

impl Packed {
    fn of(mask: &[u8], width: usize, height: usize) -> Packed {
        let stride = width.div_ceil(64);
        let mut words = vec![0u64; stride * height];
        for (row, out) in mask.chunks_exact(width).zip(words.chunks_exact_mut(stride)) {
            for (chunk, word) in row.chunks(64).zip(out.iter_mut()) {
                *word = chunk.chunks(8).enumerate().fold(0u64, |w, (j, eight)| {
                    w | u64::from(high_bits(eight)) << (8 * j)
                });
            }
        }
        Packed {
            words,
            width,
            height,
            stride,
        }
    }

    fn unpack(&self, mask: &mut [u8]) {
        for (row, words) in mask
            .chunks_exact_mut(self.width)
            .zip(self.words.chunks_exact(self.stride))
        {
            for (chunk, &word) in row.chunks_mut(64).zip(words) {
                for (j, eight) in chunk.chunks_mut(8).enumerate() {
                    let bytes = BYTES_OF_BITS[(word >> (8 * j)) as u8 as usize].to_le_bytes();
                    eight.copy_from_slice(&bytes[..eight.len()]);
                }
            }
        }
    }

    /// The last word's bits past the image's width, which must not leak in through a shift.
    fn tail_mask(&self) -> u64 {
        match self.width % 64 {
            0 => u64::MAX,
            n => (1u64 << n) - 1,
        }
    }

    /// Each row combined with its copies shifted by 1..=r pixels either way, into `self`;
    /// `scratch` receives the input.
    fn rows(&mut self, scratch: &mut [u64], r: usize, op: Op) {
        scratch.copy_from_slice(&self.words);
        let tail = self.tail_mask();
        let stride = self.stride;
        for (src, dst) in scratch
            .chunks_exact_mut(stride)
            .zip(self.words.chunks_exact_mut(stride))
        {
            // Outside pixels past the right edge are the identity, as those before the left.
            let last = stride - 1;
            src[last] = (src[last] & tail) | (op.outside() & !tail);
            for k in 1..=r.min(self.width - 1) {
                for (i, d) in dst.iter_mut().enumerate() {
                    *d = op.apply(*d, shifted_down(src, i, k, op.outside()));
                    *d = op.apply(*d, shifted_up(src, i, k, op.outside()));
                }
            }
            dst[last] &= tail;
        }
    }

    /// Each row combined with the rows up to r above and below it; `scratch` receives the
    /// input.
    fn cols(&mut self, scratch: &mut [u64], r: usize, op: Op) {
        let stride = self.stride;
        scratch.copy_from_slice(&self.words);
        let src = &*scratch;
        for y in 0..self.height {
            let out = &mut self.words[y * stride..(y + 1) * stride];
            let near = y.saturating_sub(r)..(y + r + 1).min(self.height);
            for yy in near.filter(|&yy| yy != y) {
                for (o, &v) in out.iter_mut().zip(&src[yy * stride..(yy + 1) * stride]) {
                    *o = op.apply(*o, v);
                }
            }
        }
    }
}

/// Bit j set for each of up to eight 0/255 pixels that is 255: their high bits, gathered by
/// one multiplication (each byte's bit 7 lands in bit 56 + j of the product).
fn high_bits(eight: &[u8]) -> u8 {
    let mut bytes = [0u8; 8];
    bytes[..eight.len()].copy_from_slice(eight);
    let x = u64::from_le_bytes(bytes) & 0x8080_8080_8080_8080;
    (x.wrapping_mul(0x0002_0408_1020_4081) >> 56) as u8
}

/// For each byte of bits, the eight pixels it stands for (bit j → byte j, 0 or 255).
const BYTES_OF_BITS: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut bits = 0;
    while bits < 256 {
        let mut j = 0;
        while j < 8 {
            if bits >> j & 1 == 1 {
                table[bits] |= 0xff << (8 * j);
            }
            j += 1;
        }
        bits += 1;
    }
    table
};

/// Word i of the row whose pixel x holds the row's pixel x + k (`fill` beyond the row).
fn shifted_down(row: &[u64], i: usize, k: usize, fill: u64) -> u64 {
    let word = |j: usize| row.get(j).copied().unwrap_or(fill);
    let (q, b) = (i + k / 64, k % 64);
    if b == 0 {
        word(q)
    } else {
        (word(q) >> b) | (word(q + 1) << (64 - b))
    }
}

/// Word i of the row whose pixel x holds the row's pixel x − k (`fill` before the row).
fn shifted_up(row: &[u64], i: usize, k: usize, fill: u64) -> u64 {
    let word = |j: Option<usize>| j.and_then(|j| row.get(j)).copied().unwrap_or(fill);
    let (q, b) = (i.checked_sub(k / 64), k % 64);
    if b == 0 {
        word(q)
    } else {
        (word(q) << b) | (word(q.and_then(|q| q.checked_sub(1))) >> (64 - b))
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
        /// Identical to imageproc's opening on any mask, size and radius: rows of one word and
        /// of several, and radii that shift by whole words.
        #[test]
        fn matches_imageproc(w in 1usize..200, h in 1usize..40, r in prop_oneof![0u8..4, 60u8..70], density in 0.0f64..1.0, seed in any::<u64>()) {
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
