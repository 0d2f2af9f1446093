//! Accuracy of the crack search against true cracks (issue 16's targets): how many true cracks
//! are found, how many found ones are false, how well lengths and the damage's span agree, and
//! whether frames with cracks keep the hole's area.
//!
//! A found crack matches a true one ([`match_cracks`]) when their starts lie within
//! max([`MATCH_START_PX`], [`MATCH_START_R1`]·r1) of each other and their directions (start to
//! tip, see [`Crack::direction_deg`]) within [`MATCH_DIRECTION_DEG`]; pairs are taken greedily
//! from the closest starts, each true and each found crack in at most one pair. Found cracks
//! left unpaired are false cracks.

use super::FrameError;
use crate::measurement::{Measurement, Status};
use crate::segment::cracks::{span_px, Crack};
use crate::stats::{percentile, PercentileRule};
use std::collections::HashMap;

/// Least distance within which two starts match (px).
pub const MATCH_START_PX: f64 = 4.0;
/// Distance within which two starts match, as a fraction of the true hole's r1.
pub const MATCH_START_R1: f64 = 0.03;
/// Largest difference of two matching cracks' directions (degrees).
pub const MATCH_DIRECTION_DEG: f64 = 25.0;
/// A crack length is right when within this share of the true length (%) …
pub const LENGTH_TARGET_PCT: f64 = 5.0;
/// … or within this many px (short cracks).
pub const LENGTH_TARGET_PX: f64 = 2.0;

/// Pairs `(true index, found index)` of matching cracks around a hole of semi-major axis
/// `r1_px` (px), closest starts first.
pub fn match_cracks(truth: &[Crack], found: &[Crack], r1_px: f64) -> Vec<(usize, usize)> {
    let reach = MATCH_START_PX.max(MATCH_START_R1 * r1_px);
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, t) in truth.iter().enumerate() {
        for (j, f) in found.iter().enumerate() {
            let d = (t.start_px.0 - f.start_px.0).hypot(t.start_px.1 - f.start_px.1);
            let turn = (t.direction_deg() - f.direction_deg()).rem_euclid(360.0);
            if d <= reach && turn.min(360.0 - turn) <= MATCH_DIRECTION_DEG {
                candidates.push((d, i, j));
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let (mut true_used, mut found_used) = (vec![false; truth.len()], vec![false; found.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !true_used[i] && !found_used[j] {
            true_used[i] = true;
            found_used[j] = true;
            pairs.push((i, j));
        }
    }
    pairs
}

/// The crack figures of a set of frames.
#[derive(Debug, Clone, PartialEq)]
pub struct CrackSummary {
    /// Frames with truth.
    pub frames: usize,
    /// Frames measured (`ok` or `review`) whose row has a crack count: the search ran on them.
    pub searched: usize,
    /// True cracks over all frames.
    pub true_cracks: usize,
    /// Frames with at least one true crack.
    pub frames_with_cracks: usize,
    /// True cracks matched by a found one.
    pub found: usize,
    /// Found cracks matching no true one.
    pub false_cracks: usize,
    /// Of the false cracks, those on frames whose truth left out a drawn crack (flag
    /// `crack_cut` or `crack_hidden`): possibly a crack the truth does not count.
    pub false_on_incomplete_truth: usize,
    /// |found − true length| / true length of matched cracks (%), sorted.
    pub length_error_pct: Vec<f64>,
    /// |found − true length| of matched cracks (px), sorted.
    pub length_error_px: Vec<f64>,
    /// (found − true length) / true length of matched cracks (%), sorted: positive when the
    /// search runs past the tip.
    pub length_error_signed_pct: Vec<f64>,
    /// Matched cracks within [`LENGTH_TARGET_PCT`] or [`LENGTH_TARGET_PX`].
    pub length_within_target: usize,
    /// |measured − true span| / true span (%) on searched frames with a true crack, sorted.
    pub span_error_pct: Vec<f64>,
    /// Signed hole-area errors (%) of measured frames with a true crack.
    pub area_error_with_cracks_pct: Vec<f64>,
    /// Signed hole-area errors (%) of measured frames without one.
    pub area_error_without_cracks_pct: Vec<f64>,
}

/// A row's true cracks, or none when its cell cannot be read.
fn cracks_of(m: &Measurement) -> Vec<Crack> {
    m.crack_list().unwrap_or_default()
}

/// Compares the measured rows' cracks with the truth rows', matched by `file`; `areas` are the
/// same frames' hole-area errors (from [`super::evaluate`]). A truth row's span is its
/// `crack_span_px`, else [`span_px`] of its ellipse and cracks.
pub fn evaluate_cracks(
    truth: &[Measurement],
    measured: &[Measurement],
    areas: &[FrameError],
) -> CrackSummary {
    let by_file: HashMap<&str, &Measurement> =
        measured.iter().map(|m| (m.file.as_str(), m)).collect();
    let area_by_file: HashMap<&str, f64> = areas
        .iter()
        .filter_map(|f| Some((f.file.as_str(), f.area_error_pct?)))
        .collect();
    let mut s = CrackSummary::empty(truth.len());
    for t in truth {
        let true_cracks = cracks_of(t);
        s.add_truth(&true_cracks, area_by_file.get(t.file.as_str()).copied());
        let Some(m) = by_file.get(t.file.as_str()) else {
            continue;
        };
        if !matches!(m.status, Status::Ok | Status::Review) || m.crack_count.is_none() {
            continue;
        }
        s.add_searched(t, m, &true_cracks);
    }
    s.sort_errors();
    s
}

impl CrackSummary {
    /// The summary of `frames` frames before any is counted.
    fn empty(frames: usize) -> Self {
        CrackSummary {
            frames,
            searched: 0,
            true_cracks: 0,
            frames_with_cracks: 0,
            found: 0,
            false_cracks: 0,
            false_on_incomplete_truth: 0,
            length_error_pct: Vec::new(),
            length_error_px: Vec::new(),
            length_error_signed_pct: Vec::new(),
            length_within_target: 0,
            span_error_pct: Vec::new(),
            area_error_with_cracks_pct: Vec::new(),
            area_error_without_cracks_pct: Vec::new(),
        }
    }

    /// Count a truth row's cracks, and its hole-area error (if it was measured) on the side of
    /// frames with or without a crack: every frame counts here, searched or not.
    fn add_truth(&mut self, true_cracks: &[Crack], area_error_pct: Option<f64>) {
        self.true_cracks += true_cracks.len();
        let cracked = !true_cracks.is_empty();
        self.frames_with_cracks += usize::from(cracked);
        if let Some(a) = area_error_pct {
            if cracked {
                self.area_error_with_cracks_pct.push(a);
            } else {
                self.area_error_without_cracks_pct.push(a);
            }
        }
    }

    /// Compare the cracks found on a searched frame `m` with its truth row `t`: matches, false
    /// cracks (and those the truth may have left out), length errors and the span error.
    fn add_searched(&mut self, t: &Measurement, m: &Measurement, true_cracks: &[Crack]) {
        self.searched += 1;
        let found = cracks_of(m);
        let r1 = t.r1_px.or(m.r1_px).unwrap_or(0.0);
        let pairs = match_cracks(true_cracks, &found, r1);
        self.found += pairs.len();
        let false_here = found.len() - pairs.len();
        self.false_cracks += false_here;
        if t.flag_list()
            .iter()
            .any(|f| matches!(*f, "crack_cut" | "crack_hidden"))
        {
            self.false_on_incomplete_truth += false_here;
        }
        for (i, j) in pairs {
            self.add_length(true_cracks[i].length_px, found[j].length_px);
        }
        let true_span = t
            .crack_span_px
            .or_else(|| Some(span_px(&t.ellipse()?, true_cracks)));
        if let (true, Some(a), Some(b)) = (!true_cracks.is_empty(), true_span, m.crack_span_px) {
            self.span_error_pct.push(100.0 * (b - a).abs() / a);
        }
    }

    /// The length errors of a matched pair: true length `a`, found length `b` (px).
    fn add_length(&mut self, a: f64, b: f64) {
        let px = (b - a).abs();
        let pct = 100.0 * px / a;
        self.length_error_px.push(px);
        self.length_error_pct.push(pct);
        self.length_error_signed_pct.push(100.0 * (b - a) / a);
        self.length_within_target +=
            usize::from(pct <= LENGTH_TARGET_PCT || px <= LENGTH_TARGET_PX);
    }

    /// Sort the error lists, as their fields promise (the percentiles read them sorted).
    fn sort_errors(&mut self) {
        for v in [
            &mut self.length_error_pct,
            &mut self.length_error_px,
            &mut self.length_error_signed_pct,
            &mut self.span_error_pct,
            &mut self.area_error_with_cracks_pct,
            &mut self.area_error_without_cracks_pct,
        ] {
            v.sort_by(f64::total_cmp);
        }
    }

    /// A short table for people. Without a searched frame it says so, rather than print
    /// detection rates of zero.
    pub fn to_text(&self, title: &str) -> String {
        let mut out = format!(
            "cracks ({title}): {} true in {} frames ({} with a crack)\n",
            self.true_cracks, self.frames, self.frames_with_cracks
        );
        if self.searched == 0 {
            out.push_str("  crack search not run (no measured row has a crack_count)\n");
        } else {
            out.push_str(&format!(
                "  found {} of {} ({:.1} %) on {} searched frames; false cracks {} ({:.2} per 10 \
                 frames; {} on frames whose truth left a crack out)\n",
                self.found,
                self.true_cracks,
                100.0 * self.found as f64 / self.true_cracks.max(1) as f64,
                self.searched,
                self.false_cracks,
                10.0 * self.false_cracks as f64 / self.searched as f64,
                self.false_on_incomplete_truth,
            ));
        }
        if self.searched > 0 && !self.length_error_pct.is_empty() {
            let n = self.length_error_pct.len();
            out.push_str(&format!(
                "  |length error| median {:.2} % / {:.2} px (signed median {:+.2} %); within {} % \
                 or {} px: {:.0} % of {n}\n",
                percentile(&self.length_error_pct, 0.5, PercentileRule::Linear),
                percentile(&self.length_error_px, 0.5, PercentileRule::Linear),
                percentile(&self.length_error_signed_pct, 0.5, PercentileRule::Linear),
                LENGTH_TARGET_PCT,
                LENGTH_TARGET_PX,
                100.0 * self.length_within_target as f64 / n.max(1) as f64,
            ));
        }
        if self.searched > 0 && !self.span_error_pct.is_empty() {
            out.push_str(&format!(
                "  |span error| median {:.2} %  p90 {:.2} % ({} frames with a crack)\n",
                percentile(&self.span_error_pct, 0.5, PercentileRule::Linear),
                percentile(&self.span_error_pct, 0.9, PercentileRule::Linear),
                self.span_error_pct.len(),
            ));
        }
        let area = |v: &[f64]| {
            if v.is_empty() {
                return "no frame".to_string();
            }
            let abs: Vec<f64> = {
                let mut a: Vec<f64> = v.iter().map(|e| e.abs()).collect();
                a.sort_by(f64::total_cmp);
                a
            };
            format!(
                "median {:+.3} %  |median| {:.3} %  p90 {:.3} % ({} frames)",
                percentile(v, 0.5, PercentileRule::Linear),
                percentile(&abs, 0.5, PercentileRule::Linear),
                percentile(&abs, 0.9, PercentileRule::Linear),
                v.len()
            )
        };
        out.push_str(&format!(
            "  hole area error with cracks:    {}\n  hole area error without cracks: {}\n",
            area(&self.area_error_with_cracks_pct),
            area(&self.area_error_without_cracks_pct),
        ));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ellipse::Ellipse;

    fn crack(start: (f64, f64), deg: f64, length: f64) -> Crack {
        let a = deg.to_radians();
        Crack {
            start_px: start,
            tip_px: (start.0 + length * a.cos(), start.1 + length * a.sin()),
            length_px: length,
            width_px: 2.0,
        }
    }

    #[test]
    fn starts_and_directions_must_both_agree() {
        let truth = [crack((100.0, 0.0), 0.0, 30.0)];
        // r1 = 100: the starts' reach is max(4, 3) = 4 px.
        let near = [crack((103.9, 0.0), 24.0, 20.0)];
        assert_eq!(match_cracks(&truth, &near, 100.0), vec![(0, 0)]);
        assert!(match_cracks(&truth, &[crack((104.1, 0.0), 0.0, 30.0)], 100.0).is_empty());
        assert!(match_cracks(&truth, &[crack((100.0, 0.0), 26.0, 30.0)], 100.0).is_empty());
        // A large hole widens the reach to 3 % of r1: 6 px at r1 = 200.
        assert_eq!(
            match_cracks(&truth, &[crack((105.9, 0.0), 0.0, 30.0)], 200.0),
            vec![(0, 0)]
        );
        // Directions compare across 0°/360°.
        let down = [crack((0.0, 0.0), 355.0, 10.0)];
        assert_eq!(
            match_cracks(&down, &[crack((0.0, 0.0), 10.0, 10.0)], 100.0),
            vec![(0, 0)]
        );
    }

    #[test]
    fn greedy_pairs_take_the_closest_starts_and_use_each_crack_once() {
        let truth = [crack((0.0, 0.0), 90.0, 20.0), crack((3.0, 0.0), 90.0, 20.0)];
        // Found 0 is 1 px from true 1 and 2 px from true 0; found 1 is 3.5 px from true 1
        // and 0.5 px from true 0.
        let found = [
            crack((2.0, 0.0), 90.0, 20.0),
            crack((-0.5, 0.0), 90.0, 20.0),
            crack((2.5, 0.5), 90.0, 20.0),
        ];
        let pairs = match_cracks(&truth, &found, 50.0);
        assert_eq!(pairs, vec![(0, 1), (1, 2)]);
        // Two found cracks on one true crack: one pair, one false crack.
        let one = [crack((0.0, 0.0), 90.0, 20.0)];
        let two = [crack((0.0, 1.0), 90.0, 20.0), crack((0.0, 0.5), 80.0, 20.0)];
        assert_eq!(match_cracks(&one, &two, 50.0), vec![(0, 1)]);
    }

    fn row(file: &str, cracks: &[Crack], searched: bool) -> Measurement {
        let hole = Ellipse::new(0.0, 0.0, 100.0, 60.0, 0.0);
        let mut m = Measurement::empty(file, None, Status::Ok);
        m.set_ellipse(&hole, None);
        if searched {
            m.set_cracks(&hole, cracks, None);
        }
        m
    }

    #[test]
    fn the_summary_counts_found_false_and_length_errors() {
        let t = [
            crack((100.0, 0.0), 0.0, 40.0),
            crack((-100.0, 0.0), 180.0, 10.0),
        ];
        let truth = vec![row("a", &t, true), row("b", &[], true)];
        let found_a = [
            crack((101.0, 0.0), 3.0, 41.0),   // 2.5 %
            crack((-100.0, 1.0), 175.0, 8.5), // 15 %, but 1.5 px
        ];
        let found_b = [crack((0.0, 60.0), 90.0, 30.0)];
        let measured = vec![row("a", &found_a, true), row("b", &found_b, true)];
        let areas = super::super::evaluate(&truth, &measured).frames;
        let s = evaluate_cracks(&truth, &measured, &areas);
        assert_eq!(
            (s.true_cracks, s.found, s.false_cracks, s.searched),
            (2, 2, 1, 2)
        );
        assert_eq!(s.length_within_target, 2);
        assert!((s.length_error_pct[1] - 15.0).abs() < 1e-9);
        assert!((s.length_error_signed_pct[0] + 15.0).abs() < 1e-9);
        assert_eq!(s.area_error_with_cracks_pct, vec![0.0]);
        assert_eq!(s.span_error_pct.len(), 1, "only frames with a true crack");
        let text = s.to_text("x");
        assert!(text.contains("found 2 of 2 (100.0 %)"), "{text}");
        assert!(text.contains("1 (5.00 per 10 frames"), "{text}");
    }

    #[test]
    fn without_a_searched_row_it_says_the_search_did_not_run() {
        let t = [crack((100.0, 0.0), 0.0, 40.0)];
        let truth = vec![row("a", &t, true)];
        let measured = vec![row("a", &[], false)];
        let s = evaluate_cracks(&truth, &measured, &[]);
        assert_eq!((s.searched, s.true_cracks), (0, 1));
        let text = s.to_text("x");
        assert!(text.contains("crack search not run"), "{text}");
        assert!(!text.contains("found 0"), "{text}");
    }
}
