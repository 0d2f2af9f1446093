//! Radial cracks: thin tears that start at the hole's rim and run out into the tissue.
//!
//! The paper's fracture work (its equation 5, δW_r = J_ic·a·δl) needs the length a of the
//! superficial crack; Azar et al. report cracks of about 1.5× the needle's diameter, shorter at
//! higher velocity. This module holds what a crack is ([`Crack`]), how a row carries its cracks
//! (the `cracks` column, [`encode`] and [`decode`]), and the damage's extent through the hole
//! ([`span_px`]).
//!
//! Conventions are [`Ellipse`]'s: pixel centres at integer coordinates, x rightwards, y
//! downwards. A crack's direction is the angle of the line from its start to its tip, in
//! degrees in [0, 360) from +x towards +y: the axes and sense of `angle_deg`, over the whole
//! circle because a crack runs one way, out of the hole.

use crate::ellipse::Ellipse;
use std::fmt::Write as _;

/// One crack, as measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crack {
    /// Where the crack leaves the rim (px).
    pub start_px: (f64, f64),
    /// Where it ends in the tissue (px).
    pub tip_px: (f64, f64),
    /// Its length along its path from the rim to the tip (px); at least the straight distance.
    pub length_px: f64,
    /// Its mean width across its path (px), with the optical blur taken out.
    pub width_px: f64,
}

impl Crack {
    /// Direction from the start to the tip (degrees in [0, 360), from +x towards +y).
    pub fn direction_deg(&self) -> f64 {
        let (dx, dy) = (
            self.tip_px.0 - self.start_px.0,
            self.tip_px.1 - self.start_px.1,
        );
        dy.atan2(dx).to_degrees().rem_euclid(360.0)
    }
}

/// Why a `cracks` cell could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrackCellError {
    /// A crack did not have the six numbers `x0 y0 x1 y1 length width`.
    #[error("crack {index} has {found} numbers, not the 6 of `x0 y0 x1 y1 length_px width_px`")]
    Arity {
        /// Which crack of the cell (1-based).
        index: usize,
        /// How many numbers it had.
        found: usize,
    },
    /// A number was not a finite number.
    #[error("crack {index}: {text:?} is not a number")]
    Number {
        /// Which crack of the cell (1-based).
        index: usize,
        /// The text.
        text: String,
    },
    /// A length or width below zero, or a length shorter than the straight distance.
    #[error("crack {index}: {what}")]
    Geometry {
        /// Which crack of the cell (1-based).
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
}

/// The `cracks` cell of a row: per crack `x0 y0 x1 y1 length_px width_px` (start, tip, length
/// along the path, mean width; px, two decimals), cracks separated by `;`. Empty for none.
pub fn encode(cracks: &[Crack]) -> String {
    let mut out = String::new();
    for (k, c) in cracks.iter().enumerate() {
        if k > 0 {
            out.push(';');
        }
        let _ = write!(
            out,
            "{:.2} {:.2} {:.2} {:.2} {:.2} {:.2}",
            c.start_px.0, c.start_px.1, c.tip_px.0, c.tip_px.1, c.length_px, c.width_px
        );
    }
    out
}

/// Read a `cracks` cell written by [`encode`].
pub fn decode(cell: &str) -> Result<Vec<Crack>, CrackCellError> {
    let cell = cell.trim();
    if cell.is_empty() {
        return Ok(Vec::new());
    }
    cell.split(';')
        .enumerate()
        .map(|(k, part)| decode_one(k + 1, part))
        .collect()
}

fn decode_one(index: usize, part: &str) -> Result<Crack, CrackCellError> {
    let words: Vec<&str> = part.split_whitespace().collect();
    if words.len() != 6 {
        return Err(CrackCellError::Arity {
            index,
            found: words.len(),
        });
    }
    let mut v = [0.0; 6];
    for (slot, w) in v.iter_mut().zip(&words) {
        *slot = w
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| CrackCellError::Number {
                index,
                text: w.to_string(),
            })?;
    }
    let crack = Crack {
        start_px: (v[0], v[1]),
        tip_px: (v[2], v[3]),
        length_px: v[4],
        width_px: v[5],
    };
    let chord = (v[2] - v[0]).hypot(v[3] - v[1]);
    if crack.width_px < 0.0 {
        return Err(CrackCellError::Geometry {
            index,
            what: "its width is negative",
        });
    }
    // Two decimals on four coordinates can make the chord exceed the path by up to 0.01 px.
    if crack.length_px < chord - 0.02 {
        return Err(CrackCellError::Geometry {
            index,
            what: "its length is shorter than the distance from its start to its tip",
        });
    }
    Ok(crack)
}

/// Sum of the cracks' lengths (px).
pub fn total_length_px(cracks: &[Crack]) -> f64 {
    // A fold from +0, not `sum`, whose empty sum is −0 and would print as "-0".
    cracks.iter().fold(0.0, |acc, c| acc + c.length_px)
}

/// Points on the ellipse used to find its farthest point from a crack tip.
const SPAN_SAMPLES: usize = 720;

/// The damage's largest extent through the hole (px): the longest of the hole's own major
/// axis (2·r1), the distance from each crack's tip to the farthest point of the hole, and the
/// tip-to-tip distance of every two cracks whose line crosses the hole. With no crack it is the
/// major axis, so frames with and without cracks compare on one scale: "1.5× the needle's
/// diameter" in Azar et al. is this extent.
pub fn span_px(hole: &Ellipse, cracks: &[Crack]) -> f64 {
    let rim: Vec<(f64, f64)> = (0..SPAN_SAMPLES)
        .map(|k| hole.point_at(std::f64::consts::TAU * k as f64 / SPAN_SAMPLES as f64))
        .collect();
    let mut span = 2.0 * hole.r1_px;
    for (i, a) in cracks.iter().enumerate() {
        let far = rim
            .iter()
            .map(|p| (p.0 - a.tip_px.0).hypot(p.1 - a.tip_px.1))
            .fold(0.0, f64::max);
        span = span.max(far);
        for b in &cracks[i + 1..] {
            if segment_crosses(hole, a.tip_px, b.tip_px) {
                span = span.max((a.tip_px.0 - b.tip_px.0).hypot(a.tip_px.1 - b.tip_px.1));
            }
        }
    }
    span
}

/// Whether the segment from `p` to `q` passes through the ellipse's interior.
fn segment_crosses(e: &Ellipse, p: (f64, f64), q: (f64, f64)) -> bool {
    // The closest point of the segment to the centre, in the ellipse's own frame where it is
    // the unit circle.
    let (s, c) = e.angle_rad.sin_cos();
    let local = |(x, y): (f64, f64)| {
        let (dx, dy) = (x - e.center_x_px, y - e.center_y_px);
        ((c * dx + s * dy) / e.r1_px, (-s * dx + c * dy) / e.r2_px)
    };
    let (a, b) = (local(p), local(q));
    let d = (b.0 - a.0, b.1 - a.1);
    let len2 = d.0 * d.0 + d.1 * d.1;
    let t = if len2 > 0.0 {
        (-(a.0 * d.0 + a.1 * d.1) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (x, y) = (a.0 + t * d.0, a.1 + t * d.1);
    x * x + y * y < 1.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn crack(start: (f64, f64), tip: (f64, f64)) -> Crack {
        Crack {
            start_px: start,
            tip_px: tip,
            length_px: (tip.0 - start.0).hypot(tip.1 - start.1),
            width_px: 2.0,
        }
    }

    #[test]
    fn a_cell_round_trips_and_bad_cells_say_which_crack() {
        let cs = vec![
            crack((100.0, 50.0), (130.25, 50.0)),
            crack((0.5, 1.5), (0.5, -20.0)),
        ];
        let cell = encode(&cs);
        assert_eq!(
            cell,
            "100.00 50.00 130.25 50.00 30.25 2.00;0.50 1.50 0.50 -20.00 21.50 2.00"
        );
        assert_eq!(decode(&cell).unwrap(), cs);
        assert_eq!(decode("").unwrap(), vec![]);
        assert_eq!(
            decode("1 2 3 4 5 1;1 2 3").unwrap_err(),
            CrackCellError::Arity { index: 2, found: 3 }
        );
        assert!(matches!(
            decode("1 2 3 4 x 1").unwrap_err(),
            CrackCellError::Number { index: 1, .. }
        ));
        assert!(matches!(
            decode("0 0 30 40 10 1").unwrap_err(),
            CrackCellError::Geometry { index: 1, .. }
        ));
        assert!(decode("0 0 0 0 0 inf").is_err());
    }

    #[test]
    fn direction_runs_from_the_start_to_the_tip_over_the_whole_circle() {
        assert_eq!(crack((0.0, 0.0), (10.0, 0.0)).direction_deg(), 0.0);
        assert!((crack((0.0, 0.0), (0.0, 10.0)).direction_deg() - 90.0).abs() < 1e-12);
        assert!((crack((0.0, 0.0), (-10.0, 0.0)).direction_deg() - 180.0).abs() < 1e-12);
        assert!((crack((0.0, 0.0), (0.0, -10.0)).direction_deg() - 270.0).abs() < 1e-12);
    }

    #[test]
    fn span_counts_the_hole_along_the_line_of_the_tips() {
        let hole = Ellipse::new(0.0, 0.0, 100.0, 60.0, 0.0);
        // No crack: the major axis.
        assert!((span_px(&hole, &[]) - 200.0).abs() < 1e-9);
        // A short crack along +y does not reach beyond the major axis: 50 px from (0, 60)
        // ends 170 px from the far side.
        let short = [crack((0.0, 60.0), (0.0, 110.0))];
        assert!((span_px(&hole, &short) - 200.0).abs() < 1e-9);
        // A long one does: from its tip to the farthest point of the hole.
        let long = [crack((0.0, 60.0), (0.0, 240.0))];
        let s = span_px(&hole, &long);
        assert!(
            (s - far(&hole, (0.0, 240.0))).abs() < 0.05 && s > 299.0,
            "{s}"
        );
        // Two cracks along the major axis: tip to tip.
        let two = [
            crack((100.0, 0.0), (160.0, 0.0)),
            crack((-100.0, 0.0), (-130.0, 0.0)),
        ];
        assert!((span_px(&hole, &two) - 290.0).abs() < 1e-9);
        // Two cracks side by side on one side: their tips' line misses the hole, so it is the
        // longer reach of a tip across the hole that counts.
        let side = [
            crack((100.0, 0.0), (160.0, 0.0)),
            crack((98.0, 10.0), (158.0, 30.0)),
        ];
        let want = far(&hole, (160.0, 0.0)).max(far(&hole, (158.0, 30.0)));
        assert!(want < 261.0);
        assert!((span_px(&hole, &side) - want).abs() < 0.05);
    }

    /// The farthest point of the ellipse from `tip`, by brute force.
    fn far(hole: &Ellipse, tip: (f64, f64)) -> f64 {
        (0..100_000)
            .map(|k| {
                let (x, y) = hole.point_at(std::f64::consts::TAU * k as f64 / 1e5);
                (x - tip.0).hypot(y - tip.1)
            })
            .fold(0.0, f64::max)
    }

    proptest! {
        #[test]
        fn any_encoded_cell_decodes_to_the_same_cracks_to_the_hundredth(
            v in proptest::collection::vec(
                (-5000.0f64..5000.0, -5000.0f64..5000.0, -300.0f64..300.0, -300.0f64..300.0,
                 0.0f64..50.0, 0.0f64..20.0), 0..6)
        ) {
            let cs: Vec<Crack> = v.iter().map(|&(x, y, dx, dy, extra, w)| Crack {
                start_px: (x, y),
                tip_px: (x + dx, y + dy),
                length_px: dx.hypot(dy) + extra,
                width_px: w,
            }).collect();
            let back = decode(&encode(&cs)).unwrap();
            prop_assert_eq!(back.len(), cs.len());
            for (a, b) in back.iter().zip(&cs) {
                prop_assert!((a.length_px - b.length_px).abs() <= 0.005 + 1e-9);
                prop_assert!((a.tip_px.0 - b.tip_px.0).abs() <= 0.005 + 1e-9);
                prop_assert!((a.width_px - b.width_px).abs() <= 0.005 + 1e-9);
            }
        }
    }
}
