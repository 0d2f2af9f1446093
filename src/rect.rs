//! The crate's one pixel rectangle.
//!
//! Conventions, the same as everywhere in orifice: pixel (column i, row j) has its centre at
//! (x, y) = (i, j); y points down. A [`Rect`] covers the columns `x .. x + w` and the rows
//! `y .. y + h` (half-open), so its pixel centres run from `x` to `x + w − 1`.

/// A rectangle of whole pixels: left column, top row, width and height.
///
/// The searched area of a frame (`--roi`, [`crate::segment::SegmentOptions::roi`]), the
/// bounds a sub-pixel sampler must stay in, and a labelled component's extent are all one.
///
/// # Examples
/// ```
/// use orifice::rect::Rect;
///
/// let roi = Rect::new(100, 50, 400, 300);
/// assert_eq!((roi.right(), roi.bottom()), (500, 350));
/// // Clamped to a 450×320 frame, it keeps its corner and loses what lies outside.
/// assert_eq!(roi.clamped_to(450, 320), Some(Rect::new(100, 50, 350, 270)));
/// assert!(roi.contains_point(499.0, 349.0) && !roi.contains_point(499.5, 100.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width (px).
    pub w: u32,
    /// Height (px).
    pub h: u32,
}

impl Rect {
    /// The rectangle with corner (`x`, `y`) and size `w`×`h`.
    pub const fn new(x: u32, y: u32, w: u32, h: u32) -> Rect {
        Rect { x, y, w, h }
    }

    /// A whole `w`×`h` frame.
    pub const fn frame(w: u32, h: u32) -> Rect {
        Rect::new(0, 0, w, h)
    }

    /// The rectangle whose first and last pixels are (`x0`, `y0`) and (`x1`, `y1`), both
    /// included (`x1 ≥ x0`, `y1 ≥ y0`).
    pub const fn from_inclusive(x0: u32, y0: u32, x1: u32, y1: u32) -> Rect {
        Rect::new(x0, y0, x1 - x0 + 1, y1 - y0 + 1)
    }

    /// One past the last column.
    pub const fn right(&self) -> u32 {
        self.x + self.w
    }

    /// One past the last row.
    pub const fn bottom(&self) -> u32 {
        self.y + self.h
    }

    /// The part of the rectangle inside a `frame_w`×`frame_h` frame, or `None` when nothing of
    /// it is. Computed in u64, so a rectangle reaching past `u32::MAX` clamps instead of
    /// wrapping.
    pub fn clamped_to(&self, frame_w: u32, frame_h: u32) -> Option<Rect> {
        if self.x >= frame_w || self.y >= frame_h {
            return None;
        }
        let right = (u64::from(self.x) + u64::from(self.w)).min(u64::from(frame_w)) as u32;
        let bottom = (u64::from(self.y) + u64::from(self.h)).min(u64::from(frame_h)) as u32;
        (right > self.x && bottom > self.y)
            .then(|| Rect::new(self.x, self.y, right - self.x, bottom - self.y))
    }

    /// Whether a sub-pixel point lies between the first and the last pixel centres, so that a
    /// bilinear sample there reads only pixels of the rectangle.
    #[inline]
    pub fn contains_point(&self, x: f64, y: f64) -> bool {
        x >= f64::from(self.x)
            && y >= f64::from(self.y)
            && x <= f64::from(self.right()) - 1.0
            && y <= f64::from(self.bottom()) - 1.0
    }

    /// A sub-pixel point moved to the nearest point that [`Rect::contains_point`] accepts.
    #[inline]
    pub fn clamp_point(&self, x: f64, y: f64) -> (f64, f64) {
        (
            x.clamp(f64::from(self.x), f64::from(self.right()) - 1.0),
            y.clamp(f64::from(self.y), f64::from(self.bottom()) - 1.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn inclusive_corners_give_the_same_pixels() {
        let r = Rect::from_inclusive(10, 20, 69, 23);
        assert_eq!(r, Rect::new(10, 20, 60, 4));
        assert_eq!((r.right() - 1, r.bottom() - 1), (69, 23));
    }

    #[test]
    fn clamping_keeps_the_corner_and_drops_what_lies_outside() {
        assert_eq!(
            Rect::new(5, 5, 10, 10).clamped_to(100, 100),
            Some(Rect::new(5, 5, 10, 10))
        );
        assert_eq!(
            Rect::new(90, 0, 50, 10).clamped_to(100, 100),
            Some(Rect::new(90, 0, 10, 10))
        );
        assert_eq!(Rect::new(100, 0, 5, 5).clamped_to(100, 100), None);
        assert_eq!(Rect::new(0, 0, 0, 5).clamped_to(100, 100), None);
        let huge = Rect::new(u32::MAX - 1, 0, u32::MAX, 3);
        assert_eq!(
            huge.clamped_to(u32::MAX, 10),
            Some(Rect::new(u32::MAX - 1, 0, 1, 3))
        );
    }

    proptest! {
        #[test]
        fn clamped_points_are_contained(
            x in 0u32..50, y in 0u32..50, w in 1u32..50, h in 1u32..50,
            px in -100.0f64..200.0, py in -100.0f64..200.0,
        ) {
            let r = Rect::new(x, y, w, h);
            let (cx, cy) = r.clamp_point(px, py);
            prop_assert!(r.contains_point(cx, cy));
            if r.contains_point(px, py) {
                prop_assert_eq!((cx, cy), (px, py));
            }
        }
    }
}
