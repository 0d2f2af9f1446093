//! Connected regions of a binary mask, with their enclosed pockets filled, through runs.
//!
//! The candidate search labels a dozen masks per frame. Holes, pores and hairs are blobs, so a
//! row of the mask holds a handful of runs where it holds hundreds of pixels: union–find over
//! runs (the run-based two-pass labelling of Rosenfeld & Pfaltz, as in OpenCV's and
//! MATLAB's bwlabel) touches each pixel once, to find the runs, and then works per run.

use image::{ImageBuffer, Luma};

/// A horizontal run of set pixels [x0, x1) in row y.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// Row.
    pub y: u32,
    /// First column.
    pub x0: u32,
    /// One past the last column.
    pub x1: u32,
    /// Region label, from 1, in raster order of the regions' first pixels.
    pub label: u32,
}

/// The labelled regions of a mask.
#[derive(Debug, Clone)]
pub struct Labelling {
    /// Label of every pixel (0: background), as imageproc's `connected_components` gives.
    pub labels: ImageBuffer<Luma<u32>, Vec<u32>>,
    /// Every run of set pixels, in raster order, with its region's label.
    pub runs: Vec<Run>,
    /// Number of regions.
    pub count: u32,
}

/// Which neighbours join two set pixels into one region.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connectivity {
    /// Left, right, up and down.
    Four,
    /// Also the four diagonals.
    Eight,
}

impl Labelling {
    /// The pixel indices (y·width + x) of region `label`, in raster order.
    pub fn pixels_of(&self, label: u32) -> impl Iterator<Item = usize> + '_ {
        self.runs
            .iter()
            .filter(move |r| r.label == label)
            .flat_map(|r| self.run_pixels(r))
    }

    /// Every region's pixel indices, in raster order, `[label − 1]`: one pass over the runs,
    /// where [`Labelling::pixels_of`] for each label in turn would pass over them all each time.
    pub fn pixels_by_region(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.count as usize];
        for r in &self.runs {
            out[r.label as usize - 1].extend(self.run_pixels(r));
        }
        out
    }

    fn run_pixels(&self, r: &Run) -> std::ops::Range<usize> {
        let row = r.y as usize * self.labels.width() as usize;
        row + r.x0 as usize..row + r.x1 as usize
    }
}

/// Fill the background pockets the foreground encloses (specular highlights inside a hole) in
/// a 0/255 mask, then label its 8-connected regions. Background pockets are 4-connected, the
/// dual of 8-connected foreground, so a pocket is exactly what a flood of the background from
/// the border does not reach.
pub fn fill_holes_and_label(mask: &mut [u8], width: usize, height: usize) -> Labelling {
    assert_eq!(mask.len(), width * height, "mask size");
    fill_pockets(mask, width, height);
    label(mask, width, height, Connectivity::Eight)
}

/// Label the connected regions of the set pixels of a 0/255 mask, from 1 in raster order of
/// their first pixels (the order a raster-scan flood fill gives them).
pub fn label(mask: &[u8], width: usize, height: usize, connectivity: Connectivity) -> Labelling {
    assert_eq!(mask.len(), width * height, "mask size");
    let mut runs = runs_of(mask, width, height, true);
    let mut sets = DisjointSets::new(runs.len());
    let diagonal = match connectivity {
        Connectivity::Four => 0,
        Connectivity::Eight => 1,
    };
    link_rows(&runs, &mut sets, diagonal);
    let mut next = 0u32;
    let mut label_of_root = vec![0u32; runs.len()];
    for (i, run) in runs.iter_mut().enumerate() {
        let root = sets.find(i);
        if label_of_root[root] == 0 {
            next += 1;
            label_of_root[root] = next;
        }
        run.label = label_of_root[root];
    }
    let mut labels = vec![0u32; width * height];
    for r in &runs {
        let row = r.y as usize * width;
        labels[row + r.x0 as usize..row + r.x1 as usize].fill(r.label);
    }
    Labelling {
        labels: ImageBuffer::from_raw(width as u32, height as u32, labels)
            .expect("buffer length matches"),
        runs,
        count: next,
    }
}

/// Set the pixels of background runs that are not connected (4-connectivity) to the border.
fn fill_pockets(mask: &mut [u8], w: usize, h: usize) {
    let runs = runs_of(mask, w, h, false);
    let mut sets = DisjointSets::new(runs.len());
    link_rows(&runs, &mut sets, 0);
    let mut outside = vec![false; runs.len()];
    for (i, r) in runs.iter().enumerate() {
        if r.y == 0 || r.y as usize + 1 == h || r.x0 == 0 || r.x1 as usize == w {
            let root = sets.find(i);
            outside[root] = true;
        }
    }
    for (i, r) in runs.iter().enumerate() {
        if !outside[sets.find(i)] {
            let row = r.y as usize * w;
            mask[row + r.x0 as usize..row + r.x1 as usize].fill(255);
        }
    }
}

/// Runs of set (`foreground`) or unset pixels, row by row, unlabelled.
fn runs_of(mask: &[u8], w: usize, h: usize, foreground: bool) -> Vec<Run> {
    let mut runs = Vec::new();
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        // Masks are 0/255: eight pixels of the same kind make a word of all zeros or all ones,
        // which the scans step over at once.
        let (gap, fill) = if foreground {
            (0u64, u64::MAX)
        } else {
            (u64::MAX, 0u64)
        };
        let word = |x: usize| u64::from_ne_bytes(row[x..x + 8].try_into().expect("8 bytes"));
        let mut x = 0;
        while x < w {
            if x + 8 <= w && word(x) == gap {
                x += 8;
                continue;
            }
            if (row[x] != 0) != foreground {
                x += 1;
                continue;
            }
            let start = x;
            while x + 8 <= w && word(x) == fill {
                x += 8;
            }
            while x < w && (row[x] != 0) == foreground {
                x += 1;
            }
            runs.push(Run {
                y: y as u32,
                x0: start as u32,
                x1: x as u32,
                label: 0,
            });
        }
    }
    runs
}

/// Join runs of consecutive rows that touch: overlapping columns, or (with `diagonal` = 1)
/// columns one apart, the diagonal contact of 8-connectivity.
fn link_rows(runs: &[Run], sets: &mut DisjointSets, diagonal: u32) {
    let mut prev = 0..0;
    let mut i = 0;
    while i < runs.len() {
        let y = runs[i].y;
        let start = i;
        while i < runs.len() && runs[i].y == y {
            i += 1;
        }
        let cur = start..i;
        if prev.end > prev.start && runs[prev.start].y + 1 == y {
            // Both rows are sorted by x: a merge walk pairs every touching run once.
            let (mut a, mut b) = (prev.start, cur.start);
            while a < prev.end && b < cur.end {
                let (p, c) = (&runs[a], &runs[b]);
                if p.x0 < c.x1 + diagonal && c.x0 < p.x1 + diagonal {
                    sets.union(a, b);
                }
                if p.x1 < c.x1 {
                    a += 1;
                } else {
                    b += 1;
                }
            }
        }
        prev = cur;
    }
}

/// Union–find with path halving and union by size.
struct DisjointSets {
    parent: Vec<usize>,
    size: Vec<u32>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        DisjointSets {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a;
        self.size[a] += self.size[b];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::GrayImage;
    use imageproc::region_labelling::{connected_components, Connectivity as Ip};
    use proptest::prelude::*;

    /// The reference: flood the background from the border (4-connected), fill the rest.
    fn flood_fill_holes(mask: &mut [u8], w: usize, h: usize) {
        let mut reached = vec![false; w * h];
        let mut stack: Vec<usize> = Vec::new();
        for i in 0..w * h {
            let (x, y) = (i % w, i / w);
            if (x == 0 || y == 0 || x + 1 == w || y + 1 == h) && mask[i] == 0 {
                reached[i] = true;
                stack.push(i);
            }
        }
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if mask[j] == 0 && !reached[j] {
                    reached[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        for (v, r) in mask.iter_mut().zip(&reached) {
            if !r {
                *v = 255;
            }
        }
    }

    /// A 0/255 mask with about `density` of its pixels set (the crate's generator from `seed`).
    fn random_mask(w: usize, h: usize, density: f64, seed: u64) -> Vec<u8> {
        let mut rng = crate::rng::SplitMix64(seed);
        (0..w * h)
            .map(|_| {
                if (rng.below(1000) as f64) < density * 1000.0 {
                    255
                } else {
                    0
                }
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// The same filled mask as a flood fill and the same labels as imageproc, on any mask.
        #[test]
        fn matches_flood_fill_and_imageproc(w in 1usize..40, h in 1usize..40, density in 0.0f64..1.0, seed in any::<u64>()) {
            let data = random_mask(w, h, density, seed);
            let mut expected = data.clone();
            flood_fill_holes(&mut expected, w, h);
            let mut ours = data;
            let lab = fill_holes_and_label(&mut ours, w, h);
            prop_assert_eq!(&ours, &expected);
            // imageproc 0.27's connected_components panics on a 1×1 image whose pixel is set;
            // that case is checked on its own below.
            if w * h > 1 {
                let img = GrayImage::from_raw(w as u32, h as u32, expected).unwrap();
                let reference = connected_components(&img, Ip::Eight, Luma([0u8]));
                prop_assert_eq!(lab.labels.as_raw(), reference.as_raw());
                prop_assert_eq!(lab.count, reference.as_raw().iter().copied().max().unwrap_or(0));
            }
            let in_runs: u32 = lab.runs.iter().map(|r| r.x1 - r.x0).sum();
            prop_assert_eq!(in_runs as usize, lab.labels.as_raw().iter().filter(|&&l| l != 0).count());
        }

        /// Plain labelling, either connectivity, gives imageproc's labels, and every region's
        /// pixels in raster order.
        #[test]
        fn labels_like_imageproc(w in 2usize..40, h in 1usize..40, density in 0.0f64..1.0, seed in any::<u64>()) {
            let data = random_mask(w, h, density, seed);
            let img = GrayImage::from_raw(w as u32, h as u32, data.clone()).unwrap();
            for (ours, theirs) in [(Connectivity::Four, Ip::Four), (Connectivity::Eight, Ip::Eight)] {
                let lab = label(&data, w, h, ours);
                let reference = connected_components(&img, theirs, Luma([0u8]));
                prop_assert_eq!(lab.labels.as_raw(), reference.as_raw());
                let by_region = lab.pixels_by_region();
                for l in 1..=lab.count {
                    let px: Vec<usize> = lab.pixels_of(l).collect();
                    let expected: Vec<usize> = (0..w * h).filter(|&i| reference.as_raw()[i] == l).collect();
                    prop_assert_eq!(&px, &expected);
                    prop_assert_eq!(&by_region[l as usize - 1], &expected);
                }
            }
        }
    }

    #[test]
    fn a_single_pixel_is_one_component_or_none() {
        for (v, count) in [(255u8, 1), (0, 0)] {
            let mut m = vec![v];
            let lab = fill_holes_and_label(&mut m, 1, 1);
            assert_eq!(lab.count, count);
            assert_eq!(lab.labels.as_raw(), &vec![count]);
        }
    }

    #[test]
    fn a_ring_is_filled_and_a_bay_is_not() {
        let (w, h) = (20, 20);
        let mut m = GrayImage::from_fn(w as u32, h as u32, |x, y| {
            let ring = (3..=12).contains(&x) && (3..=12).contains(&y);
            let inner = (5..=10).contains(&x) && (5..=10).contains(&y);
            let bay = x == 15 && y < 19;
            Luma([if (ring && !inner) || bay { 255 } else { 0 }])
        })
        .into_raw();
        let lab = fill_holes_and_label(&mut m, w, h);
        assert_eq!(m[7 * w + 7], 255, "the pocket is filled");
        assert_eq!(m[w + 1], 0, "the background stays");
        assert_eq!(m[5 * w + 17], 0);
        assert_eq!(lab.count, 2);
    }
}
