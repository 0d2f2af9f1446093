//! Finding the radial cracks that leave a measured hole's rim.
//!
//! A crack is a thin tear that starts at the rim, runs out into the tissue roughly along the
//! rim's normal, and ends there, darker than the tissue because it opens towards the hole. The
//! search follows that definition step by step, each step on the grey levels themselves:
//!
//! 1. **Seeds.** The grey levels are read on a ring just outside the located rim (it follows
//!    the rim's own lobes, not only the ellipse), one sample per pixel of perimeter. A crack
//!    crosses that ring as a narrow valley, darker than the tissue on both sides; the tissue's
//!    level is a running median along the ring and the noise its robust scatter about it.
//! 2. **Tracing.** From each seed the valley is followed outwards one pixel at a time: a
//!    profile across the path finds the valley's bottom to sub-pixel precision, and its depth is
//!    measured against the tissue on both sides of it at that point, so shading does not matter.
//!    The valley is followed down to the noise, and a trace that then ran on along the
//!    tissue's shallow valleys, out of the frame or past the longest crack, is cut where its
//!    valley faded (`ended_where_it_faded`).
//!    The path may curve, but not turn back or run along the rim. A trace that runs on after
//!    its valley deepened sharply has left the crack for a darker line crossing it (a hair):
//!    it is cut there and resumed along the crack past the line (`past_a_crossing`).
//! 3. **The tip.** Cracks taper: their blurred depth falls towards the tip, and a fixed depth
//!    threshold would end each one early by a share of its length. The tip is where a line
//!    through the falling depth reaches zero, or, for a blunt end that the blur alone rounds
//!    off, where the depth halves.
//! 4. **What is not a crack.** A valley that continues inside the hole as a line of either
//!    sign is a hair lying across the rim (the valley's line over its first 19 px is followed
//!    back from the valley into the hole; the line's profile is averaged along each half of a
//!    15 px stretch inside, and must be deeper in both than that statistic reads on the plain
//!    hole around the rim); one
//!    that runs on for more than a hole's radius is a hair or a furrow; one with tissue between
//!    it and the rim, or about as long as it is wide, is a pore beside the rim (one under twice
//!    as long as wide is kept only when it is plainly an opening: a short crack under a wide
//!    blur); one that runs along the rim is a wrinkle; a shallow one (less than
//!    [`CrackOptions::min_depth_fraction`] of the hole's contrast) is a skin furrow, which the
//!    tissue has everywhere, and so is a wide, faint one: with the blur taken out of its width,
//!    a crack is an opening, at least `MIN_GAP_DARKNESS` of the way from the tissue to the
//!    hole, while a furrow is a lit fold only a little darker than the tissue. One that the
//!    frame's edge cuts is counted apart ([`CrackSearch::cut_by_frame`]): its length is
//!    unknown.
//!
//! Every length scales with the edge's optical blur and the hole's size; depths are in units
//! of the hole's contrast and the image's own noise.

use super::cracks::Crack;
use super::{HoleFit, Polarity};
use crate::ellipse::Ellipse;
use crate::image_io::{Grey, GreyImage, GreyPixel};

/// A seed or a step is a valley when it is at least this many noise SDs deep…
const NOISE_SIGMAS: f64 = 4.0;
/// Default of [`CrackOptions::min_depth_fraction`].
pub const DEFAULT_MIN_DEPTH_FRACTION: f64 = 0.12;

/// How the crack search tells a crack from the tissue's own furrows.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CrackOptions {
    /// A crack's depth where it leaves the rim is at least this fraction of the hole's contrast
    /// (tissue minus hole); the tissue's furrows are shallower. How dark a skin's furrows are
    /// depends on the skin and the light: raising it drops furrows that meet the rim and faint
    /// cracks with them (see the README's crack figures at 0.12 and 0.2).
    pub min_depth_fraction: f64,
}

impl Default for CrackOptions {
    fn default() -> Self {
        CrackOptions {
            min_depth_fraction: DEFAULT_MIN_DEPTH_FRACTION,
        }
    }
}
/// A traced step still belongs to the crack while it is at least this fraction of the crack's
/// depth at the rim deep, or [`NOISE_SIGMAS`] of the noise if that is more (it nearly always
/// is). The thin tail of a wedge and the narrow stretches of a ragged tear fall to a tenth of
/// the depth at the rim while still plain above the noise: a fifth here ended traces there (on
/// benches/crack_frames.py's seeds 1–9, the median length error went from 4.5–8.4 % with a
/// fifth to 2.4–5.7 % with this). A trace that goes on into the tissue's shallow valleys past
/// the tip is cut where it faded ([`ended_where_it_faded`]), and the tip is read from its fall
/// as before.
const TRACK_FRACTION: f64 = 0.05;
/// Consecutive failed steps that end a trace (px).
const MAX_GAP_STEPS: usize = 3;
/// Length of one tracing step (px).
const STEP_PX: f64 = 1.0;
/// The valley's bottom may move sideways by at most this much per step (px): a crack curves
/// gently.
const MAX_LATERAL_PX: f64 = 1.5;
/// A crack's overall direction is within this angle of the rim's normal where it starts (°).
const MAX_OBLIQUITY_DEG: f64 = 55.0;
/// Longer than this multiple of the hole's semi-major axis, a dark line is a hair or a furrow
/// that passes the rim, not a crack that ends in the tissue. Azar et al. measure a tear of
/// about 1.5× the needle's diameter across a hole about as wide as the needle: cracks of about
/// half the hole's radius on either side; this allows twice that.
const MAX_LENGTH_R1: f64 = 1.0;
/// A trace whose direction has turned further than this from the rim's normal has met a hair
/// or a wrinkle: the crack ends there (°).
const MAX_TURN_DEG: f64 = 60.0;
/// A crack leaves the rim as one dark valley: between the rim and the seed ring it is nowhere
/// shallower than this fraction of its depth on the ring (a pore just outside the rim has
/// tissue between the two).
const MIN_JOIN_FRACTION: f64 = 0.3;
/// A crack is longer than this multiple of its width where it crosses the seed ring: a pore or
/// a speck beside the rim is about as long as it is wide.
const MIN_ELONGATION: f64 = 2.0;
/// A short crack under a wide blur is less elongated than [`MIN_ELONGATION`]: an 11–15 px
/// wedge under a 2 px blur crosses the ring about 5–7 px wide. Down to this multiple it is
/// still a crack when it is plainly an opening ([`OPEN_GAP_DARKNESS`]); a faint speck or pore
/// just outside the rim, which the blur joins to it, is not.
const MIN_ELONGATION_OPEN: f64 = 1.5;
/// How dark, before the blur, a valley less elongated than [`MIN_ELONGATION`] must be
/// ([`gap_darkness`]): twice [`MIN_GAP_DARKNESS`], more than halfway from the tissue to the
/// hole. On benches/crack_frames.py seeds 1–9, the short cracks that this admits read 0.61–1.4
/// and the specks beside the rim 0.32–0.69 (12 of 15 below 0.6).
const OPEN_GAP_DARKNESS: f64 = 0.6;
/// The shortest crack reported, in units of the edge blur σ (and never under 5 px): shorter
/// valleys are notches of the rim.
const MIN_LENGTH_BLURS: f64 = 3.0;
const MIN_LENGTH_PX: f64 = 5.0;
/// The widest valley on the seed ring that can be a crack (px, plus 3 blur σ); wider dark
/// stretches are lobes of the hole, flaps or shadows.
const MAX_SEED_WIDTH_PX: f64 = 14.0;
/// Half-window of the running median that gives the tissue's level along the seed ring (px).
const TISSUE_WINDOW_PX: usize = 30;
/// Seeds closer than this along the ring are one crack (px).
const SEED_SEPARATION_PX: f64 = 6.0;

/// Find the cracks that leave the rim of `fit` in the frame it was measured on.
pub fn find_cracks(grey: &Grey, fit: &HoleFit, opts: &CrackOptions) -> CrackSearch {
    match grey {
        Grey::U8(g) => find(g, fit, opts),
        Grey::U16(g) => find(g, fit, opts),
        Grey::F32(g) => find(g, fit, opts),
    }
}

/// The frame as the search reads it: grey levels with the hole dark, whatever the light.
struct View<'a, P: GreyPixel> {
    grey: &'a GreyImage<P>,
    /// +1 for a dark hole, −1 for a bright one: `level` is then low in the hole and cracks.
    sign: f32,
    /// The edge's optical blur σ (px).
    blur_px: f64,
}

impl<P: GreyPixel> View<'_, P> {
    /// The grey level at (x, y), signed so that the tissue is high; `None` outside the frame.
    fn level(&self, x: f64, y: f64) -> Option<f64> {
        let (w, h) = self.grey.dimensions();
        crate::rect::Rect::frame(w, h)
            .contains_point(x, y)
            .then(|| f64::from(self.sign * crate::imageops::bilinear(self.grey, x, y)))
    }
}

/// The statistics of the ring just outside the rim that set every threshold.
#[derive(Debug, Clone, Copy)]
struct RingStats {
    /// Tissue minus hole, in grey levels.
    contrast: f64,
    /// Robust SD of the ring's samples about the tissue's running level.
    noise: f64,
    /// How deep a valley the hair test's profiles find inside a plain hole: see
    /// [`hair_null_floor`].
    hair_null: f64,
    /// The shallowest crack, as a fraction of `contrast`.
    min_depth_fraction: f64,
}

fn find<P: GreyPixel>(grey: &GreyImage<P>, fit: &HoleFit, opts: &CrackOptions) -> CrackSearch {
    let view = View {
        grey,
        sign: if fit.polarity == Polarity::Bright {
            -1.0
        } else {
            1.0
        },
        blur_px: super::refine::blur_px(fit.rim.iter().filter(|p| p.accepted).map(|p| &p.point))
            .max(0.7),
    };
    let rim = RimOffsets::of(fit);
    let ring = seed_ring(&view, &fit.ellipse, &rim);
    let tissue = running_tissue(&ring);
    let Some(stats) = ring_stats(&view, fit, &ring, &tissue, opts) else {
        return CrackSearch::default();
    };
    let mut search = CrackSearch::default();
    for seed in seeds(&ring, &tissue, &stats, view.blur_px) {
        match trace(&view, fit, &rim, &stats, &seed) {
            Traced::Crack(c) => search.cracks.push(c),
            Traced::CutByFrame => search.cut_by_frame += 1,
            Traced::NotACrack => {}
        }
    }
    drop_duplicates(&mut search.cracks, view.blur_px);
    search
}

/// The located rim's distance outside the ellipse (px) around the perimeter, smoothed over
/// neighbouring points so that a crack's own notch does not move it.
struct RimOffsets {
    /// (parameter on the ellipse, offset), sorted by parameter.
    table: Vec<(f64, f64)>,
}

/// Rim points on either side whose offsets a smoothed offset is the median of.
const RIM_OFFSET_NEIGHBOURS: usize = 4;

impl RimOffsets {
    fn of(fit: &HoleFit) -> RimOffsets {
        let mut raw: Vec<(f64, f64)> = fit
            .rim
            .iter()
            .filter(|p| p.accepted)
            .map(|p| {
                let (x, y) = (p.point.x, p.point.y);
                (
                    fit.ellipse.parameter_of(x, y),
                    fit.ellipse.signed_distance(x, y),
                )
            })
            .collect();
        raw.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = raw.len();
        let table = (0..n)
            .map(|i| {
                let window: Vec<f64> = (0..=2 * RIM_OFFSET_NEIGHBOURS)
                    .filter(|&k| k < n)
                    .map(|k| raw[(i + n + k - RIM_OFFSET_NEIGHBOURS.min(n)) % n].1)
                    .collect();
                (raw[i].0, crate::stats::median(&window))
            })
            .collect();
        RimOffsets { table }
    }

    /// The rim's offset at parameter `t` (the nearest point's; 0 with no located rim).
    fn at(&self, t: f64) -> f64 {
        if self.table.is_empty() {
            return 0.0;
        }
        let i = self.table.partition_point(|p| p.0 < t);
        let n = self.table.len();
        let (a, b) = (self.table[(i + n - 1) % n], self.table[i % n]);
        let da = angular_gap(a.0, t);
        let db = angular_gap(b.0, t);
        if da < db {
            a.1
        } else {
            b.1
        }
    }
}

fn angular_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// One sample of the seed ring.
#[derive(Debug, Clone, Copy)]
struct RingSample {
    /// Where the rim is at this parameter (px).
    rim_xy: (f64, f64),
    /// The outward normal there.
    normal: (f64, f64),
    /// The sample's position on the ring (px).
    xy: (f64, f64),
    /// Its level, averaged over a short stretch along the normal; `None` outside the frame.
    level: Option<f64>,
}

/// How far outside the rim the seed ring runs, in blur σ and px: clear of the rim's own blurred
/// edge, close enough that every crack still crosses it.
const RING_OFFSET_BLURS: f64 = 2.5;
const RING_OFFSET_PX: f64 = 2.0;
/// The ring's levels average samples this far apart along the normal (px).
const RING_DEPTH_PX: [f64; 3] = [0.0, 1.5, 3.0];

fn seed_ring<P: GreyPixel>(view: &View<P>, e: &Ellipse, rim: &RimOffsets) -> Vec<RingSample> {
    let n = (e.perimeter_px().ceil() as usize).max(64);
    let offset = RING_OFFSET_BLURS * view.blur_px + RING_OFFSET_PX;
    super::rim::arc_length_parameters(e, n)
        .into_iter()
        .map(|t| {
            let (px, py) = e.point_at(t);
            let normal = e.outward_normal_at(t);
            let r = rim.at(t);
            let rim_xy = (px + r * normal.0, py + r * normal.1);
            let xy = (rim_xy.0 + offset * normal.0, rim_xy.1 + offset * normal.1);
            let level = mean_along(view, xy, normal, &RING_DEPTH_PX);
            RingSample {
                rim_xy,
                normal,
                xy,
                level,
            }
        })
        .collect()
}

/// The mean level at `xy + d·dir` over the offsets `d`; `None` if any is outside the frame.
fn mean_along<P: GreyPixel>(
    view: &View<P>,
    xy: (f64, f64),
    dir: (f64, f64),
    offsets: &[f64],
) -> Option<f64> {
    let mut sum = 0.0;
    for d in offsets {
        sum += view.level(xy.0 + d * dir.0, xy.1 + d * dir.1)?;
    }
    Some(sum / offsets.len() as f64)
}

/// The hole's contrast (from the rim points' levels, or by sampling when there are none) and
/// the ring's noise.
fn ring_stats<P: GreyPixel>(
    view: &View<P>,
    fit: &HoleFit,
    ring: &[RingSample],
    tissue: &[Option<f64>],
    opts: &CrackOptions,
) -> Option<RingStats> {
    let residuals: Vec<f64> = ring
        .iter()
        .zip(tissue)
        .filter_map(|(s, t)| Some(s.level? - (*t)?))
        .collect();
    if residuals.len() < ring.len() / 4 || residuals.len() < 16 {
        return None;
    }
    let noise = crate::stats::mad_sigma(&residuals);
    let from_rim: Vec<f64> = fit
        .rim
        .iter()
        .filter(|p| p.accepted)
        .map(|p| f64::from(view.sign * (p.point.outer - p.point.inner)))
        .collect();
    let contrast = if from_rim.len() >= 8 {
        crate::stats::median(&from_rim)
    } else {
        let tissue: Vec<f64> = tissue.iter().flatten().copied().collect();
        let e = fit.ellipse;
        let hole = view.level(e.center_x_px, e.center_y_px)?;
        crate::stats::median(&tissue) - hole
    };
    let hair_null = hair_null_floor(view, ring);
    (contrast > 0.0 && noise.is_finite()).then_some(RingStats {
        contrast,
        noise: noise.max(1e-4),
        hair_null: if hair_null.is_finite() {
            hair_null
        } else {
            0.0
        },
        min_depth_fraction: opts.min_depth_fraction,
    })
}

impl RingStats {
    /// The shallowest valley that can be a crack: [`NOISE_SIGMAS`] of the noise, and the
    /// furrows' share of the contrast.
    fn min_crack_depth(&self) -> f64 {
        (NOISE_SIGMAS * self.noise).max(self.min_depth_fraction * self.contrast)
    }
}

/// Places around the hole where the hair test's null distribution is read.
const HAIR_NULL_SAMPLES: usize = 64;
/// A hair inside the hole is deeper than the plain hole's valleys by this many robust SDs of
/// their spread, above their median.
const HAIR_NULL_SIGMAS: f64 = 4.0;

/// The depth a hair must exceed inside the hole, from what the hair test's own statistic
/// ([`line_depth`]) reads where there is no hair. It takes the deepest sample within
/// [`MAX_LATERAL_PX`] of the line, of either sign, so on a plain hole it finds a valley of a
/// few noise SDs, and more where the noise is correlated from pixel to pixel (JPEG blocks, the
/// blur), which a noise read from neighbouring samples does not see. The same statistic read at
/// [`HAIR_NULL_SAMPLES`] places around the rim, along the inward normal at the hair test's
/// depth, gives its distribution; a hair crossing the rim is a few of those places, which the
/// median and the robust SD ignore.
fn hair_null_floor<P: GreyPixel>(view: &View<P>, ring: &[RingSample]) -> f64 {
    let mid = 3.0 * view.blur_px + 0.5 * (INSIDE_FROM_PX + INSIDE_TO_PX);
    let n = ring.len();
    let depths: Vec<f64> = (0..HAIR_NULL_SAMPLES)
        .filter_map(|k| {
            let s = &ring[k * n / HAIR_NULL_SAMPLES];
            let at = (s.rim_xy.0 - mid * s.normal.0, s.rim_xy.1 - mid * s.normal.1);
            line_depth(view, at, (-s.normal.0, -s.normal.1))
        })
        .collect();
    if depths.len() < HAIR_NULL_SAMPLES / 2 {
        return f64::NAN;
    }
    crate::stats::median(&depths) + HAIR_NULL_SIGMAS * crate::stats::mad_sigma(&depths)
}

/// The tissue's level along the ring: a running median, blind to a crack's narrow valley.
fn running_tissue(ring: &[RingSample]) -> Vec<Option<f64>> {
    let levels: Vec<Option<f64>> = ring.iter().map(|s| s.level).collect();
    crate::stats::running_median_circular(&levels, TISSUE_WINDOW_PX)
}

/// A place where a crack may cross the seed ring.
#[derive(Debug, Clone, Copy)]
struct Seed {
    /// Index into the ring.
    index: usize,
    /// Depth below the tissue's running level.
    depth: f64,
    /// Full width at half depth along the ring (px).
    width_px: f64,
    sample: RingSample,
}

fn seeds(
    ring: &[RingSample],
    tissue: &[Option<f64>],
    stats: &RingStats,
    blur_px: f64,
) -> Vec<Seed> {
    let n = ring.len();
    let depth: Vec<f64> = ring
        .iter()
        .zip(tissue)
        .map(|(s, t)| match (s.level, t) {
            (Some(v), Some(t)) => t - v,
            _ => f64::NEG_INFINITY,
        })
        .collect();
    let floor = stats.min_crack_depth();
    let max_width = MAX_SEED_WIDTH_PX + 3.0 * blur_px;
    let mut found: Vec<Seed> = (0..n)
        .filter(|&i| {
            let d = depth[i];
            d >= floor && d >= depth[(i + n - 1) % n] && d > depth[(i + 1) % n]
        })
        .map(|i| (i, valley_width(&depth, i)))
        .filter(|&(_, width)| width <= max_width)
        .map(|(i, width_px)| Seed {
            index: i,
            depth: depth[i],
            width_px,
            sample: ring[i],
        })
        .collect();
    // The deepest of seeds that lie close together along the ring.
    found.sort_by(|a, b| b.depth.total_cmp(&a.depth));
    let mut kept: Vec<Seed> = Vec::new();
    for s in found {
        let near = kept.iter().any(|k| {
            let d = s.index.abs_diff(k.index);
            (d.min(n - d) as f64) < SEED_SEPARATION_PX
        });
        if !near {
            kept.push(s);
        }
    }
    kept
}

/// Full width (samples) of the valley at `i` where it is deeper than half its depth there.
fn valley_width(depth: &[f64], i: usize) -> f64 {
    let n = depth.len();
    let half = 0.5 * depth[i];
    let mut width = 1usize;
    for dir in [1isize, -1] {
        let mut k = 1usize;
        while k < n / 2 {
            let j = (i as isize + dir * k as isize).rem_euclid(n as isize) as usize;
            if depth[j] < half {
                break;
            }
            k += 1;
        }
        width += k - 1;
    }
    width as f64
}

/// One step of a trace.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// Arc length from the start (px).
    s: f64,
    /// The valley's bottom.
    xy: (f64, f64),
    /// Its depth below the tissue on both sides.
    depth: f64,
    /// The valley's dark area across the path (depth × px).
    dark_area: f64,
}

/// How a trace ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    /// The valley faded, turned or turned back: a crack's tip, or where it met something else.
    Faded,
    /// The profile left the frame before the valley ended.
    Frame,
    /// The valley ran on past the longest crack.
    RanOn,
}

/// The outcome of following a valley outwards.
struct Trace {
    steps: Vec<Step>,
    end: End,
    /// The depth its steps were followed down to.
    floor: f64,
}

/// What a seed turned out to be.
enum Traced {
    Crack(Crack),
    /// A crack by every test that could be made, but the frame cuts it: its length is unknown.
    CutByFrame,
    NotACrack,
}

/// The cracks around a hole, and how many more the frame's edge cut.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CrackSearch {
    /// The cracks found, each ending in the tissue.
    pub cracks: Vec<Crack>,
    /// Valleys that leave the rim as a crack does but run out of the frame: not counted, since
    /// their length is unknown (the row is flagged `crack_at_border`).
    pub cut_by_frame: usize,
}

fn trace<P: GreyPixel>(
    view: &View<P>,
    fit: &HoleFit,
    rim: &RimOffsets,
    stats: &RingStats,
    seed: &Seed,
) -> Traced {
    let max_len = MAX_LENGTH_R1 * fit.ellipse.r1_px;
    if !joins_rim(view, seed) {
        return Traced::NotACrack;
    }
    let Some(path) = follow(view, &fit.ellipse, stats, seed, max_len) else {
        return Traced::NotACrack;
    };
    let path = past_a_crossing(view, &fit.ellipse, ended_where_it_faded(path), max_len);
    match path.end {
        End::RanOn => return Traced::NotACrack,
        End::Frame => {
            let deep = rim_depth_of(&path.steps) >= stats.min_crack_depth()
                && gap_darkness(&path.steps, stats, view.blur_px) >= MIN_GAP_DARKNESS;
            return if deep && !continues_inside(view, stats, seed, &path) {
                Traced::CutByFrame
            } else {
                Traced::NotACrack
            };
        }
        End::Faded => {}
    }
    let start = start_on_rim(&fit.ellipse, rim, &path.steps);
    let Some(crack) = crack_of(start, &path, stats, view.blur_px) else {
        return Traced::NotACrack;
    };
    let min_len = (MIN_LENGTH_BLURS * view.blur_px).max(MIN_LENGTH_PX);
    let normal = seed.sample.normal;
    let chord = (
        crack.tip_px.0 - crack.start_px.0,
        crack.tip_px.1 - crack.start_px.1,
    );
    let cos = (chord.0 * normal.0 + chord.1 * normal.1) / chord.0.hypot(chord.1).max(1e-9);
    let radial = cos >= MAX_OBLIQUITY_DEG.to_radians().cos();
    let gap = gap_darkness(&path.steps, stats, view.blur_px);
    let elongation = crack.length_px / seed.width_px.max(1e-9);
    let elongated = elongation >= MIN_ELONGATION
        || (elongation >= MIN_ELONGATION_OPEN && gap >= OPEN_GAP_DARKNESS);
    let open = gap >= MIN_GAP_DARKNESS;
    if crack.length_px >= min_len
        && open
        && elongated
        && radial
        && !continues_inside(view, stats, seed, &path)
    {
        Traced::Crack(crack)
    } else {
        Traced::NotACrack
    }
}

/// A valley this many times as deep as the trace's median depth so far has met a darker line
/// crossing it (a hair): a crack tapers, so it never deepens that much along its own length.
const CROSSING_DEPTH_RATIO: f64 = 1.5;
/// A crossing is looked for only after this many steps, once the trace's depth is known.
const CROSSING_MIN_STEPS: usize = 5;
/// The rise to a crossing starts where the depth first exceeds this multiple of the median.
const CROSSING_RISE_RATIO: f64 = 1.1;
/// The smallest angle between a crack and a line crossing it that the trace is carried across
/// (°): at smaller angles the two stay within the valley search's reach for too long.
const MIN_CROSSING_DEG: f64 = 10.0;

/// A trace that ran on (or out of the frame) after its valley deepened sharply has left the
/// crack for a darker line that crosses it, usually a hair, and followed that line instead (a
/// crack that ran on by itself would be rejected as one). The trace is cut where the valley
/// began to deepen and resumed along the crack's own direction just beyond the line's reach,
/// where the crack, if it goes on, lies. When it does not go on, or the resumed trace runs on
/// too, the crack ends at the crossing. Any other trace is returned unchanged.
///
/// A hair no darker than the crack gives no such sign, and the crack is still lost to it: a
/// bend of the trace onto a line that continues back past the bend was tried as a second sign
/// and added more false cracks (furrows) than cracks found on crack_frames.py's frames.
fn past_a_crossing<P: GreyPixel>(
    view: &View<P>,
    hole: &Ellipse,
    path: Trace,
    max_len: f64,
) -> Trace {
    if path.end == End::Faded {
        return path;
    }
    let Some((cut, on_line, line)) = deepening(&path.steps) else {
        return path;
    };
    let steps = &path.steps;
    // The crack's direction from its first two thirds before the cut: nearer the crossing the
    // valley's bottom is already drawn towards the darker line.
    let head = steps[(2 * cut) / 3].xy;
    let before = unit((head.0 - steps[0].xy.0, head.1 - steps[0].xy.1));
    let mut truncated = Trace {
        steps: steps[..=cut].to_vec(),
        end: End::Faded,
        floor: path.floor,
    };
    let sin = (before.0 * line.1 - before.1 * line.0).abs();
    if !before.0.is_finite() || !line.0.is_finite() || sin < MIN_CROSSING_DEG.to_radians().sin() {
        return truncated;
    }
    // This far past the crossing (where the crack's line meets the other's) the other line,
    // blurred, lies beyond the whole profile read across the crack, whose sides give the
    // tissue's level, and beyond the valley search's reach.
    let clear_px = PROFILE_HALF_WIDTH_PX + MAX_LATERAL_PX + 4.0 * view.blur_px;
    let from = steps[cut];
    let q = steps[on_line].xy;
    let cross = |u: (f64, f64), v: (f64, f64)| u.0 * v.1 - u.1 * v.0;
    let to_crossing = cross((q.0 - from.xy.0, q.1 - from.xy.1), line) / cross(before, line);
    let jump = to_crossing.max(0.0) + clear_px / sin;
    if from.s + jump >= max_len {
        return truncated;
    }
    let at = (from.xy.0 + jump * before.0, from.xy.1 + jump * before.1);
    let Some(mut tracer) = Tracer::resume(view, at, before, from.s + jump, path.floor) else {
        return truncated;
    };
    let end = loop {
        if let Some(end) = tracer.step(view, hole, max_len) {
            break end;
        }
    };
    if end == End::Faded {
        truncated.steps.extend(tracer.steps);
    }
    truncated
}

/// Where a trace's valley deepened past [`CROSSING_DEPTH_RATIO`] times its median so far: the
/// last step before it began to deepen, the step where it had, and the direction the trace
/// took from there (along the other line).
fn deepening(steps: &[Step]) -> Option<(usize, usize, (f64, f64))> {
    let mut depths: Vec<f64> = Vec::with_capacity(steps.len());
    let mut shallowest = f64::INFINITY;
    for (i, st) in steps.iter().enumerate() {
        // The median is at least the shallowest depth so far, so a step within the ratio of
        // that is no crossing, and the median (a selection over every step so far) is skipped.
        if i >= CROSSING_MIN_STEPS && st.depth > CROSSING_DEPTH_RATIO * shallowest {
            let m = crate::stats::median(&depths);
            if m > 0.0 && st.depth > CROSSING_DEPTH_RATIO * m {
                let rise = (0..i)
                    .rev()
                    .find(|&k| steps[k].depth <= CROSSING_RISE_RATIO * m)?;
                let last = steps[steps.len() - 1].xy;
                let line = unit((last.0 - st.xy.0, last.1 - st.xy.1));
                return Some((rise, i, line));
            }
        }
        depths.push(st.depth);
        shallowest = shallowest.min(st.depth);
    }
    None
}

/// A crack is an opening in the skin: before the blur, its centre is at least this share of
/// the way from the tissue's level to the hole's. A skin furrow or a wrinkle is a fold of the
/// surface whose flanks are lit: a broad groove only a little darker than the tissue, however
/// dark it looks once the blur has spread it. On the design frames (crack_frames.py seeds 1
/// and 2, synth standard) furrows that met the rim read at most 0.25 and cracks at least 0.38.
const MIN_GAP_DARKNESS: f64 = 0.3;
/// Narrower than this many blur σ, a valley's own width cannot be told from the blur: its
/// darkness is read as if it were this wide (a thin line's darkness and width are not
/// separable, only their product; such a line is kept).
const MIN_UNBLURRED_WIDTH_BLURS: f64 = 0.5;

/// The darkness of the path's valley near the rim before the blur, as a share of the hole's
/// contrast. The blur conserves a valley's dark area A (depth × px across it) but spreads it:
/// a gap of width w and darkness k (contrast × k below the tissue) has A = k·contrast·w, and
/// its equivalent width A / depth is about √(w² + 2π·σ²) for a Gaussian blur σ (the widths of
/// two Gaussians add in quadrature; √(2π)·σ is a thin line's). So w = √(W² − 2π·σ²) from the
/// equivalent width W, and k = A / (contrast·w) = depth·W / (contrast·w). Read over the first
/// third of the path, where the crack is open widest, as [`rim_depth_of`] reads its depth.
fn gap_darkness(steps: &[Step], stats: &RingStats, blur_px: f64) -> f64 {
    let head = &steps[..(steps.len() / 3).max(1)];
    let equivalent: Vec<f64> = head
        .iter()
        .filter(|s| s.depth > 0.0)
        .map(|s| s.dark_area / s.depth)
        .collect();
    if equivalent.is_empty() {
        return 0.0;
    }
    let w_eq = crate::stats::median(&equivalent);
    let thin = MIN_UNBLURRED_WIDTH_BLURS * blur_px;
    let unblurred = (w_eq * w_eq - std::f64::consts::TAU * blur_px * blur_px)
        .max(thin * thin)
        .sqrt();
    rim_depth_of(steps) * w_eq / (stats.contrast * unblurred)
}

/// Whether the seed's valley reaches the rim: deep at every pixel between the rim's blurred
/// edge and the seed ring, measured across the normal.
fn joins_rim<P: GreyPixel>(view: &View<P>, seed: &Seed) -> bool {
    let (rim, ring) = (seed.sample.rim_xy, seed.sample.xy);
    let normal = seed.sample.normal;
    let reach = (ring.0 - rim.0).hypot(ring.1 - rim.1);
    let mut d = (1.5 * view.blur_px).max(2.0);
    while d < reach {
        let p = (rim.0 + d * normal.0, rim.1 + d * normal.1);
        match profile_valley(view, p, normal) {
            Some(v) if v.depth >= MIN_JOIN_FRACTION * seed.depth => {}
            _ => return false,
        }
        d += 1.0;
    }
    true
}

/// Half-width of the profile read across the path (px, plus 2 blur σ): a crack's valley and the
/// tissue on both sides of it.
const PROFILE_HALF_WIDTH_PX: f64 = 6.0;
/// Spacing of the samples across the path (px).
const PROFILE_SPACING_PX: f64 = 0.5;
/// Offsets along the path averaged into each profile sample (px).
const ALONG_PX: [f64; 3] = [-1.0, 0.0, 1.0];
/// How much of each step's direction comes from where the valley moved, the rest from the
/// direction so far.
const DIRECTION_GAIN: f64 = 0.35;

fn follow<P: GreyPixel>(
    view: &View<P>,
    hole: &Ellipse,
    stats: &RingStats,
    seed: &Seed,
    max_len: f64,
) -> Option<Trace> {
    let mut tracer = Tracer::start(view, stats, seed)?;
    loop {
        if let Some(end) = tracer.step(view, hole, max_len) {
            return Some(Trace {
                steps: tracer.steps,
                end,
                floor: tracer.floor,
            });
        }
    }
}

/// A trace in progress: where it is, which way it heads, and the steps so far.
struct Tracer {
    /// The rim's outward normal at the seed.
    normal: (f64, f64),
    /// The direction of the next step.
    dir: (f64, f64),
    /// The last accepted valley bottom (or, after a failed step, where the step went).
    at: (f64, f64),
    /// Arc length from the rim (px).
    s: f64,
    /// The largest distance outside the hole reached so far (px).
    farthest: f64,
    /// A step belongs to the crack while its valley is at least this deep.
    floor: f64,
    /// Consecutive failed steps.
    gap: usize,
    /// Failed steps, kept in case the valley deepens again.
    pending: Vec<Step>,
    steps: Vec<Step>,
}

impl Tracer {
    /// The trace's first step, on the seed ring; `None` when its profile leaves the frame.
    fn start<P: GreyPixel>(view: &View<P>, stats: &RingStats, seed: &Seed) -> Option<Tracer> {
        let at = seed.sample.xy;
        // The ring sits this far from the rim: the trace's arc length counts from the rim.
        let s = (at.0 - seed.sample.rim_xy.0).hypot(at.1 - seed.sample.rim_xy.1);
        let first = profile_valley(view, at, seed.sample.normal)?;
        let floor = (TRACK_FRACTION * first.depth).max(NOISE_SIGMAS * stats.noise / 3f64.sqrt());
        Some(Tracer::from_valley(first, seed.sample.normal, s, floor))
    }

    /// A trace carried on from `at` along `dir`, at arc length `s`, with the crack's depth
    /// floor; `None` when no valley that deep lies there.
    fn resume<P: GreyPixel>(
        view: &View<P>,
        at: (f64, f64),
        dir: (f64, f64),
        s: f64,
        floor: f64,
    ) -> Option<Tracer> {
        let first = profile_valley(view, at, dir).filter(|v| v.depth >= floor)?;
        Some(Tracer::from_valley(first, dir, s, floor))
    }

    /// A trace whose first step is `first`, heading along `normal`, at arc length `s`.
    fn from_valley(first: Valley, normal: (f64, f64), s: f64, floor: f64) -> Tracer {
        Tracer {
            normal,
            dir: normal,
            at: first.xy,
            s,
            farthest: f64::NEG_INFINITY,
            floor,
            gap: 0,
            pending: Vec::new(),
            steps: vec![Step {
                s,
                xy: first.xy,
                depth: first.depth,
                dark_area: first.dark_area,
            }],
        }
    }

    /// One step outwards; `Some` with how the trace ends when it ends here.
    fn step<P: GreyPixel>(&mut self, view: &View<P>, hole: &Ellipse, max_len: f64) -> Option<End> {
        let next = (
            self.at.0 + STEP_PX * self.dir.0,
            self.at.1 + STEP_PX * self.dir.1,
        );
        self.s += STEP_PX;
        if self.s > max_len {
            return Some(End::RanOn);
        }
        let Some(v) = profile_valley(view, next, self.dir) else {
            return Some(End::Frame);
        };
        if self.left_the_crack(hole, &v) {
            return Some(End::Faded);
        }
        self.farthest = self.farthest.max(hole.signed_distance(v.xy.0, v.xy.1));
        let step = Step {
            s: self.s,
            xy: v.xy,
            depth: v.depth,
            dark_area: v.dark_area,
        };
        if v.depth >= self.floor {
            self.accept(step);
            None
        } else {
            self.miss(step, next)
        }
    }

    /// A crack runs away from the hole and curves gently; a trace that turns back or sideways
    /// has left it for a hair or a wrinkle.
    fn left_the_crack(&self, hole: &Ellipse, v: &Valley) -> bool {
        let away = hole.signed_distance(v.xy.0, v.xy.1);
        let turned = self.dir.0 * self.normal.0 + self.dir.1 * self.normal.1
            < MAX_TURN_DEG.to_radians().cos();
        turned || away < self.farthest - 2.0 * STEP_PX
    }

    /// A deep enough step: the failed ones before it were gaps in the crack, and the direction
    /// follows where the valley moved.
    fn accept(&mut self, step: Step) {
        let moved = (step.xy.0 - self.at.0, step.xy.1 - self.at.1);
        self.steps.append(&mut self.pending);
        self.steps.push(step);
        self.gap = 0;
        let len = moved.0.hypot(moved.1).max(1e-9);
        self.dir = unit((
            (1.0 - DIRECTION_GAIN) * self.dir.0 + DIRECTION_GAIN * moved.0 / len,
            (1.0 - DIRECTION_GAIN) * self.dir.1 + DIRECTION_GAIN * moved.1 / len,
        ));
        self.at = step.xy;
    }

    /// A step too shallow: [`MAX_GAP_STEPS`] of them in a row end the trace.
    fn miss(&mut self, step: Step, next: (f64, f64)) -> Option<End> {
        self.gap += 1;
        if self.gap >= MAX_GAP_STEPS {
            return Some(End::Faded);
        }
        self.pending.push(step);
        self.at = next;
        None
    }
}

fn unit(v: (f64, f64)) -> (f64, f64) {
    let n = v.0.hypot(v.1).max(1e-12);
    (v.0 / n, v.1 / n)
}

/// The valley found across the path at one step.
#[derive(Debug, Clone, Copy)]
struct Valley {
    xy: (f64, f64),
    depth: f64,
    dark_area: f64,
}

/// Read a profile across the path at `xy`, find its bottom within [`MAX_LATERAL_PX`], and
/// measure it against the tissue on both sides. `None` when the profile leaves the frame.
fn profile_valley<P: GreyPixel>(view: &View<P>, xy: (f64, f64), dir: (f64, f64)) -> Option<Valley> {
    profile_valley_along(view, xy, dir, &ALONG_PX)
}

/// [`profile_valley`] with each sample averaged over the offsets `along` the path (px).
fn profile_valley_along<P: GreyPixel>(
    view: &View<P>,
    xy: (f64, f64),
    dir: (f64, f64),
    along: &[f64],
) -> Option<Valley> {
    let across = (-dir.1, dir.0);
    let half = PROFILE_HALF_WIDTH_PX + 2.0 * view.blur_px;
    let k_max = (half / PROFILE_SPACING_PX).round() as isize;
    let mut levels = Vec::with_capacity(2 * k_max as usize + 1);
    for k in -k_max..=k_max {
        let o = k as f64 * PROFILE_SPACING_PX;
        let p = (xy.0 + o * across.0, xy.1 + o * across.1);
        levels.push(mean_along(view, p, dir, along)?);
    }
    let centre = k_max as usize;
    let reach = (MAX_LATERAL_PX / PROFILE_SPACING_PX).round() as usize;
    let (best, _) = (centre - reach..=centre + reach)
        .map(|i| (i, levels[i]))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let offset =
        (best as f64 - centre as f64 + parabola_vertex(&levels, best)) * PROFILE_SPACING_PX;
    // The tissue: the mean of the two sides' outer thirds (the median of each), so that
    // shading across the path cancels.
    let third = levels.len() / 3;
    let left = crate::stats::median(&levels[..third]);
    let right = crate::stats::median(&levels[levels.len() - third..]);
    let tissue = 0.5 * (left + right);
    let depth = tissue - levels[best];
    let dark_area: f64 = levels[third..levels.len() - third]
        .iter()
        .map(|v| (tissue - v).max(0.0))
        .sum::<f64>()
        * PROFILE_SPACING_PX;
    Some(Valley {
        xy: (xy.0 + offset * across.0, xy.1 + offset * across.1),
        depth,
        dark_area,
    })
}

/// The sub-sample offset of a parabola's vertex through three neighbours, in (−0.5, 0.5).
fn parabola_vertex(v: &[f64], i: usize) -> f64 {
    if i == 0 || i + 1 >= v.len() {
        return 0.0;
    }
    let (a, b, c) = (v[i - 1], v[i], v[i + 1]);
    let den = a - 2.0 * b + c;
    if den <= 0.0 {
        0.0
    } else {
        (0.5 * (a - c) / den).clamp(-0.5, 0.5)
    }
}

/// Steps of the path whose direction is carried back to the rim (px): a crack may leave the
/// rim obliquely, and between the rim and the seed ring it keeps its first direction.
const START_DIRECTION_STEPS: usize = 4;

/// Where the crack's path, traced back from its first step along its first direction, meets
/// the located rim; straight in along the rim's normal when that direction never gets there
/// (a path about tangent to the rim).
fn start_on_rim(e: &Ellipse, rim: &RimOffsets, steps: &[Step]) -> (f64, f64) {
    let first = steps[0].xy;
    let outside = |p: (f64, f64)| {
        let t = e.parameter_of(p.0, p.1);
        e.signed_distance(p.0, p.1) - rim.at(t)
    };
    let along = steps
        .get(START_DIRECTION_STEPS.min(steps.len() - 1))
        .map(|s| unit((s.xy.0 - first.0, s.xy.1 - first.1)));
    let back = |r: f64, u: (f64, f64)| (first.0 - r * u.0, first.1 - r * u.1);
    // The seed ring lies a few px out: three times as far back is plenty for a path that is
    // not about tangent.
    let reach = 3.0 * outside(first).max(1.0);
    if let Some(u) = along.filter(|u| u.0.is_finite() && outside(back(reach, *u)) < 0.0) {
        let (mut lo, mut hi) = (0.0, reach);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if outside(back(mid, u)) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        return back(0.5 * (lo + hi), u);
    }
    let t = e.parameter_of(first.0, first.1);
    let (px, py) = e.point_at(t);
    let (nx, ny) = e.outward_normal_at(t);
    let r = rim.at(t);
    (px + r * nx, py + r * ny)
}

/// Points of the falling tail a line is fitted through, as fractions of the depth at the rim.
const TAIL_FIT_DEPTHS: (f64, f64) = (0.15, 0.75);
/// A tail shorter than this many blur σ fell because of the blur alone: a blunt end.
const BLUNT_TAIL_BLURS: f64 = 3.0;

/// The crack of a traced path: its tip from the falling depth, its length along the path, and
/// its mean width from the dark area across the path.
/// A traced valley's depth near the rim: the median over the first third of its steps.
fn rim_depth_of(steps: &[Step]) -> f64 {
    let head = &steps[..(steps.len() / 3).max(1)];
    crate::stats::median(&head.iter().map(|s| s.depth).collect::<Vec<_>>())
}

fn crack_of(start: (f64, f64), path: &Trace, stats: &RingStats, blur_px: f64) -> Option<Crack> {
    let steps = &path.steps;
    let rim_depth = rim_depth_of(steps);
    if rim_depth < stats.min_crack_depth() {
        return None;
    }
    let tapering = tip_arc_length(steps, rim_depth, blur_px);
    let tip_s = abrupt_tip(steps, path.floor, blur_px).map_or(tapering, |t| t.min(tapering));
    let tip = point_at_arc(start, steps, tip_s);
    let length_px = path_length(start, steps, tip_s);
    // Dark area per unit length, integrated, over the crack's full depth: the width of a crack
    // as dark as its darkest part, which the blur conserves.
    let full_depth = steps.iter().map(|s| s.depth).fold(0.0, f64::max);
    let dark: f64 = steps
        .iter()
        .filter(|s| s.s <= tip_s)
        .map(|s| s.dark_area * STEP_PX)
        .sum();
    let width_px = dark / (full_depth * length_px.max(1.0));
    Some(Crack {
        start_px: start,
        tip_px: tip,
        length_px,
        width_px,
    })
}

/// The last step at least [`TAIL_FIT_DEPTHS`]`.1` of the rim depth deep, where the crack's final
/// fall begins, and the first step after it below [`TAIL_FIT_DEPTHS`]`.0` of it, if any.
fn final_fall(steps: &[Step], rim_depth: f64) -> (usize, Option<usize>) {
    let last_deep = steps
        .iter()
        .rposition(|s| s.depth >= TAIL_FIT_DEPTHS.1 * rim_depth)
        .unwrap_or(0);
    let faded = steps[last_deep..]
        .iter()
        .position(|s| s.depth < TAIL_FIT_DEPTHS.0 * rim_depth)
        .map(|k| last_deep + k);
    (last_deep, faded)
}

/// A trace that ran out of the frame, or on past the longest crack, after its valley had faded
/// (fallen below [`TAIL_FIT_DEPTHS`]`.0` of its depth at the rim, never to come back to
/// [`TAIL_FIT_DEPTHS`]`.1` of it) ended in the tissue where it faded: what it went on along
/// was the noise's and the texture's shallow valleys, which the search, reaching to the noise,
/// finds on any tissue. Any other trace is returned unchanged.
fn ended_where_it_faded(path: Trace) -> Trace {
    if path.end == End::Faded {
        return path;
    }
    match final_fall(&path.steps, rim_depth_of(&path.steps)) {
        (_, Some(faded)) => Trace {
            steps: path.steps[..=faded].to_vec(),
            end: End::Faded,
            floor: path.floor,
        },
        (_, None) => path,
    }
}

/// The tip's arc length: the falling depth's zero crossing, or its half-depth point for a
/// blunt end.
fn tip_arc_length(steps: &[Step], rim_depth: f64, blur_px: f64) -> f64 {
    let (last_deep, _) = final_fall(steps, rim_depth);
    // The first fall only: a trace that goes on along a faint furrow past the tip must not
    // stretch the line.
    let tail: Vec<&Step> = steps[last_deep..]
        .iter()
        .take_while(|s| s.depth >= TAIL_FIT_DEPTHS.0 * rim_depth)
        .collect();
    let end = steps[last_deep..]
        .iter()
        .find(|s| s.depth < TAIL_FIT_DEPTHS.0 * rim_depth)
        .or(steps.last())
        .map_or(0.0, |s| s.s);
    let half = half_depth_arc(&steps[last_deep..], 0.5 * rim_depth).unwrap_or(end);
    let span = tail.last().map_or(0.0, |s| s.s) - tail.first().map_or(0.0, |s| s.s);
    if tail.len() < 4 || span < BLUNT_TAIL_BLURS * blur_px {
        return half;
    }
    match line_zero(&tail) {
        // The line falls from 0.75 to 0.15 of the depth over `span`: its zero lies a quarter
        // of that beyond; twice that, and the blur, bound the extrapolation.
        Some(z) if z >= half => z.min(end + 0.5 * span + 2.0 * blur_px),
        _ => half,
    }
}

/// A trace still this many times as deep as the depth it is followed down to, one end window
/// before it ended, ended abruptly: a blunt end, or the steep last stretch of a wedge, that only
/// the blur rounds off. A crack that fades gradually into the noise (a long thin wedge) is still
/// near that depth there, and its tip is where its taper runs out ([`tip_arc_length`]).
const ABRUPT_END_FLOORS: f64 = 2.5;
/// The end window: the last stretch of a trace over which its final fall is read, in blur σ
/// (a blurred step falls over about ±1.5 σ), and never under 5 px.
const END_WINDOW_BLURS: f64 = 3.0;
const END_WINDOW_PX: f64 = 5.0;
/// How far beyond the last deep step the zero of an abrupt fall may lie, in blur σ.
const END_REACH_BLURS: f64 = 4.0;

/// The tip of a trace that ended abruptly: the zero of the line through its depth over the end
/// window, at most [`END_REACH_BLURS`] beyond the last step. `None` when the trace faded
/// gradually. The line through a long, slowly tapering tail (the rule of [`tip_arc_length`])
/// would put an abrupt end's tip far beyond it: the ragged depth of a real crack's middle makes
/// that line shallow.
fn abrupt_tip(steps: &[Step], floor: f64, blur_px: f64) -> Option<f64> {
    let end = steps.last()?.s;
    let window = (END_WINDOW_BLURS * blur_px).max(END_WINDOW_PX);
    let before: Vec<f64> = steps
        .iter()
        .filter(|s| s.s >= end - 2.0 * window && s.s < end - window)
        .map(|s| s.depth)
        .collect();
    if before.is_empty() || crate::stats::median(&before) < ABRUPT_END_FLOORS * floor {
        return None;
    }
    let last: Vec<&Step> = steps.iter().filter(|s| s.s >= end - window).collect();
    if last.len() < 3 {
        return Some(end);
    }
    let zero = line_zero(&last).unwrap_or(end);
    Some(zero.min(end + END_REACH_BLURS * blur_px))
}

/// The arc length where the depth first falls below `level` after the start of `steps`.
fn half_depth_arc(steps: &[Step], level: f64) -> Option<f64> {
    steps.windows(2).find_map(|w| {
        (w[0].depth >= level && w[1].depth < level).then(|| {
            let f = (w[0].depth - level) / (w[0].depth - w[1].depth);
            w[0].s + f * (w[1].s - w[0].s)
        })
    })
}

/// The zero crossing of the least-squares line of depth against arc length.
fn line_zero(points: &[&Step]) -> Option<f64> {
    let n = points.len() as f64;
    let ms = points.iter().map(|p| p.s).sum::<f64>() / n;
    let md = points.iter().map(|p| p.depth).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.s - ms).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.s - ms) * (p.depth - md)).sum();
    let slope = sxy / sxx;
    (slope < 0.0).then(|| ms - md / slope)
}

/// The point at arc length `s` along start → steps, extrapolated along the last step's
/// direction beyond the end.
fn point_at_arc(start: (f64, f64), steps: &[Step], s: f64) -> (f64, f64) {
    let mut prev = (start, 0.0);
    for st in steps {
        if st.s >= s {
            let f = ((s - prev.1) / (st.s - prev.1).max(1e-9)).clamp(0.0, 1.0);
            return (
                prev.0 .0 + f * (st.xy.0 - prev.0 .0),
                prev.0 .1 + f * (st.xy.1 - prev.0 .1),
            );
        }
        prev = (st.xy, st.s);
    }
    let n = steps.len();
    let dir = if n >= 2 {
        unit((
            steps[n - 1].xy.0 - steps[n - 2].xy.0,
            steps[n - 1].xy.1 - steps[n - 2].xy.1,
        ))
    } else {
        unit((prev.0 .0 - start.0, prev.0 .1 - start.1))
    };
    let extra = s - prev.1;
    (prev.0 .0 + extra * dir.0, prev.0 .1 + extra * dir.1)
}

/// The length of the polyline start → steps up to arc length `s` (its own, sub-pixel
/// wiggles smoothed over 5 steps so that the noise of the valley's bottom does not add
/// length).
fn path_length(start: (f64, f64), steps: &[Step], s: f64) -> f64 {
    let tip = point_at_arc(start, steps, s);
    let mut pts = vec![start];
    pts.extend(
        steps
            .iter()
            .filter(|st| st.s < s)
            .map(|st| st.xy)
            .step_by(5),
    );
    pts.push(tip);
    pts.windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum()
}

/// The stretch inside the hole where a hair lying across the rim is looked for (px, beyond
/// 3 blur σ): from 4 to 19 px in.
const INSIDE_FROM_PX: f64 = 4.0;
const INSIDE_TO_PX: f64 = 19.0;
/// A hair is dark against the hole by at least this fraction of the hole's contrast (a hair
/// over a dark hole is only a little darker than it), and beyond the plain hole's own valleys
/// ([`hair_null_floor`]).
const HAIR_DEPTH_FRACTION: f64 = 0.02;

/// The offsets along a hair's line that the hair test averages, in its two halves (px from the
/// stretch's middle): a hair is straight, so a profile averaged along a stretch of it inside
/// the hole keeps its depth while the noise falls as the root of the samples, and a hair shows
/// in both halves, where a speck or a highlight fills only one.
fn inside_halves() -> [Vec<f64>; 2] {
    let half = 0.5 * (INSIDE_TO_PX - INSIDE_FROM_PX);
    let all: Vec<f64> = (0..=(2.0 * half) as usize)
        .map(|k| k as f64 - half)
        .collect();
    let (near, far): (Vec<f64>, Vec<f64>) = all.iter().partition(|&&d| d < 0.0);
    [near, far]
}

/// The hair test's statistic on the line from `at` along `dir`: for a dark and for a bright
/// line, the shallower of its valleys across the two halves of [`inside_halves`], averaged
/// along each; the deeper of the two signs.
fn line_depth<P: GreyPixel>(view: &View<P>, at: (f64, f64), dir: (f64, f64)) -> Option<f64> {
    let inverted = View {
        grey: view.grey,
        sign: -view.sign,
        blur_px: view.blur_px,
    };
    let halves = inside_halves();
    let mut best = f64::NEG_INFINITY;
    for v in [view, &inverted] {
        let mut shallower = f64::INFINITY;
        for along in &halves {
            shallower = shallower.min(profile_valley_along(v, at, dir, along)?.depth);
        }
        best = best.max(shallower);
    }
    Some(best)
}

/// Whether the path goes on inside the hole as a line, darker or brighter than the hole around
/// it: a hair that lies across the rim (lit, it is usually the brighter), not a crack that
/// ends there.
fn continues_inside<P: GreyPixel>(
    view: &View<P>,
    stats: &RingStats,
    seed: &Seed,
    path: &Trace,
) -> bool {
    let first = path.steps[0];
    // The valley's own line: from its first step to the one as far on as the stretch read
    // inside is long. A hair is straight, but its first few steps from the ring are still
    // turning from the rim's normal towards it, or are drawn aside by a crack or a pore at
    // its mouth.
    let ahead = path
        .steps
        .iter()
        .find(|s| s.s >= first.s + INSIDE_TO_PX)
        .or(path.steps.last().filter(|s| s.s > first.s));
    let dir = unit(ahead.map_or(seed.sample.normal, |s| {
        (s.xy.0 - first.xy.0, s.xy.1 - first.xy.1)
    }));
    let back = (-dir.0, -dir.1);
    // Back along that line from the valley itself: an oblique hair crosses the rim beside the
    // rim point on the seed's normal, by the ring's distance from the rim times the tangent of
    // its angle to the normal (5 px at 40° under a 1.5 px blur).
    let normal = seed.sample.normal;
    let cos = (dir.0 * normal.0 + dir.1 * normal.1).max(MAX_OBLIQUITY_DEG.to_radians().cos());
    let to_mid = first.s / cos + 3.0 * view.blur_px + 0.5 * (INSIDE_FROM_PX + INSIDE_TO_PX);
    let floor = (HAIR_DEPTH_FRACTION * stats.contrast).max(stats.hair_null);
    let at = (first.xy.0 + to_mid * back.0, first.xy.1 + to_mid * back.1);
    line_depth(view, at, back).is_some_and(|d| d >= floor)
}

/// Two traces that found the same crack (seeds on either side of a wide one): keep the longer.
fn drop_duplicates(cracks: &mut Vec<Crack>, blur_px: f64) {
    let near = (2.0 * blur_px).max(4.0);
    cracks.sort_by(|a, b| b.length_px.total_cmp(&a.length_px));
    let mut kept: Vec<Crack> = Vec::new();
    for c in cracks.drain(..) {
        let dup = kept.iter().any(|k| {
            (k.start_px.0 - c.start_px.0).hypot(k.start_px.1 - c.start_px.1) < near
                || (k.tip_px.0 - c.tip_px.0).hypot(k.tip_px.1 - c.tip_px.1) < near
        });
        if !dup {
            kept.push(c);
        }
    }
    *cracks = kept;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_io::GreyF32;
    use crate::segment::{find_hole_in, Detection, SegmentOptions};

    const TISSUE: f32 = 0.75;
    const HOLE: f32 = 0.15;

    /// A dark path: centre line `pts`, full width `width(f)` at fraction `f` of its length, and
    /// its darkness (share of the way from tissue to hole).
    struct Line {
        pts: Vec<(f64, f64)>,
        width: fn(f64) -> f64,
        darkness: f32,
        /// Also drawn inside the hole (a hair), at the level `inside`.
        over_hole: bool,
        inside: f32,
    }

    /// A frame: tissue, a dark elliptic hole, dark lines, 4×4 supersampled, blurred by σ = 1.5 px
    /// and given a fixed pseudo-random noise of SD 0.01.
    fn frame(w: u32, h: u32, hole: &Ellipse, lines: &[Line]) -> Grey {
        frame_textured(w, h, hole, lines, 0.0)
    }

    /// [`frame`] with a texture of SD `texture` inside the hole before the blur: noise that the
    /// blur makes correlated from pixel to pixel, as a dark hole's floor and JPEG blocks are.
    fn frame_textured(w: u32, h: u32, hole: &Ellipse, lines: &[Line], texture: f32) -> Grey {
        render(w, h, hole, lines, texture, 1.5)
    }

    /// [`frame_textured`] blurred by `blur_px` instead of 1.5 px.
    fn render(w: u32, h: u32, hole: &Ellipse, lines: &[Line], texture: f32, blur_px: f64) -> Grey {
        let (wu, hu) = (w as usize, h as usize);
        let mut texture_state = 0x2545_F491_4F6C_DD1Du64;
        let mut px = vec![0f32; wu * hu];
        let dist = |l: &Line, x: f64, y: f64| -> Option<f64> {
            // Distance to the polyline and the fraction of its length there, when within the
            // local half-width.
            let total: f64 = l
                .pts
                .windows(2)
                .map(|s| (s[1].0 - s[0].0).hypot(s[1].1 - s[0].1))
                .sum();
            let mut run = 0.0;
            let mut best: Option<f64> = None;
            for s in l.pts.windows(2) {
                let (a, b) = (s[0], s[1]);
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let len = dx.hypot(dy);
                let t = (((x - a.0) * dx + (y - a.1) * dy) / (len * len)).clamp(0.0, 1.0);
                let d = (x - a.0 - t * dx).hypot(y - a.1 - t * dy);
                let f = (run + t * len) / total;
                if d <= 0.5 * (l.width)(f) {
                    best = Some(f);
                }
                run += len;
            }
            best
        };
        for y in 0..hu {
            for x in 0..wu {
                let mut acc = 0f32;
                for i in 0..4 {
                    for j in 0..4 {
                        let sx = x as f64 - 0.375 + 0.25 * i as f64;
                        let sy = y as f64 - 0.375 + 0.25 * j as f64;
                        let in_hole = hole.signed_distance(sx, sy) < 0.0;
                        let mut v = if in_hole { HOLE } else { TISSUE };
                        for l in lines {
                            if dist(l, sx, sy).is_some() {
                                if !in_hole {
                                    v = TISSUE - l.darkness * (TISSUE - HOLE);
                                } else if l.over_hole {
                                    v = l.inside;
                                }
                            }
                        }
                        acc += v;
                    }
                }
                px[y * wu + x] = acc / 16.0;
                if texture > 0.0 && hole.signed_distance(x as f64, y as f64) < 0.0 {
                    texture_state = texture_state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let u = (texture_state >> 11) as f64 / (1u64 << 53) as f64;
                    px[y * wu + x] += texture * (3f32.sqrt() * (2.0 * u as f32 - 1.0));
                }
            }
        }
        let mut out = crate::imageops::gaussian_blur(
            &px,
            wu,
            hu,
            blur_px,
            crate::imageops::RENDER_RADIUS_SIGMAS,
        );
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        for v in &mut out {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            *v += (0.01 * 3f64.sqrt() * (2.0 * u - 1.0)) as f32;
        }
        Grey::F32(GreyF32::from_raw(w, h, out).unwrap())
    }

    fn cracks_of(grey: &Grey) -> (HoleFit, Vec<Crack>) {
        let Ok(Detection::Found(fit)) = find_hole_in(grey, &SegmentOptions::default()) else {
            panic!("the hole is found");
        };
        let cracks = find_cracks(grey, &fit, &CrackOptions::default()).cracks;
        (fit, cracks)
    }

    /// Every seed's trace around the hole of `fit`, as [`find`] follows them, and the ring's
    /// statistics.
    fn traces_of(grey: &GreyF32, fit: &HoleFit) -> (Vec<(Seed, Trace)>, RingStats) {
        let view = View {
            grey,
            sign: 1.0,
            blur_px: super::super::refine::blur_px(
                fit.rim.iter().filter(|p| p.accepted).map(|p| &p.point),
            )
            .max(0.7),
        };
        let rim = RimOffsets::of(fit);
        let ring = seed_ring(&view, &fit.ellipse, &rim);
        let tissue = running_tissue(&ring);
        let stats = ring_stats(&view, fit, &ring, &tissue, &CrackOptions::default()).unwrap();
        let max_len = MAX_LENGTH_R1 * fit.ellipse.r1_px;
        let traces = seeds(&ring, &tissue, &stats, view.blur_px)
            .into_iter()
            .filter_map(|s| Some((s, follow(&view, &fit.ellipse, &stats, &s, max_len)?)))
            .collect();
        (traces, stats)
    }

    /// The one crack found around `e` in a frame with `line` drawn.
    fn only_crack(e: &Ellipse, line: Line) -> Crack {
        let (_, cracks) = cracks_of(&frame(420, 380, e, &[line]));
        assert_eq!(cracks.len(), 1, "{cracks:?}");
        cracks[0]
    }

    fn hole() -> Ellipse {
        Ellipse::new(200.0, 180.0, 110.0, 90.0, 0.3)
    }

    /// A straight radial path from the rim at parameter `t`, `length` px long.
    fn radial(e: &Ellipse, t: f64, length: f64) -> Vec<(f64, f64)> {
        let (x, y) = e.point_at(t);
        let (nx, ny) = e.outward_normal_at(t);
        // Begun 3 px inside the hole so that it joins the rim.
        vec![
            (x - 3.0 * nx, y - 3.0 * ny),
            (x + length * nx, y + length * ny),
        ]
    }

    #[test]
    fn a_tapering_crack_is_found_with_its_length_direction_and_start() {
        let e = hole();
        let t = 0.7;
        // 60 px beyond the rim, a wedge 5 px wide at the rim.
        let line = Line {
            pts: radial(&e, t, 60.0),
            width: |f| 5.0 * (1.0 - f),
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, line);
        let (x, y) = e.point_at(t);
        assert!((c.start_px.0 - x).hypot(c.start_px.1 - y) < 2.0, "{c:?}");
        assert!((c.length_px - 60.0).abs() < 3.0, "{c:?}");
        let (nx, ny) = e.outward_normal_at(t);
        let want = ny.atan2(nx).to_degrees().rem_euclid(360.0);
        assert!(
            (c.direction_deg() - want).abs() < 3.0,
            "{} {want}",
            c.direction_deg()
        );
        // The mean width of a wedge is half its width at the rim (the 3 px inside the hole
        // shift it a little).
        assert!((c.width_px - 2.5).abs() < 1.0, "{c:?}");
    }

    #[test]
    fn a_crack_is_followed_through_a_narrow_stretch_to_its_tip() {
        // A torn edge is ragged: halfway out, this wedge narrows to a quarter of its width for
        // 6 px, where its depth falls to under a fifth of its depth where the trace starts (0.078
        // against 0.40). That is far above the noise (SD 0.01), and the crack goes on beyond.
        let e = hole();
        let line = Line {
            pts: radial(&e, 0.7, 80.0),
            width: |f| 5.0 * (1.0 - f) * if (0.5..0.575).contains(&f) { 0.25 } else { 1.0 },
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, line);
        assert!((c.length_px - 80.0).abs() < 4.0, "{c:?}");
    }

    #[test]
    fn a_crack_that_runs_into_a_furrow_ends_where_it_fades() {
        // A wedge 50 px long whose tip meets a shallow furrow that runs on to the frame's top
        // edge: the trace, reaching down to the noise, follows the furrow out of the frame, but
        // the crack had faded before it and ends there (not cut by the frame).
        let e = hole();
        let (x, y) = e.point_at(4.71);
        let (nx, ny) = e.outward_normal_at(4.71);
        let tip = (x + 50.0 * nx, y + 50.0 * ny);
        let crack = Line {
            pts: vec![(x - 3.0 * nx, y - 3.0 * ny), tip],
            width: |f| 5.0 * (1.0 - f),
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let furrow = Line {
            pts: vec![tip, (tip.0 + 80.0 * nx, tip.1 + 80.0 * ny)],
            width: |_| 3.0,
            darkness: 0.1,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&frame(420, 380, &e, &[crack, furrow]));
        assert_eq!(cracks.len(), 1, "{cracks:?}");
        assert!((cracks[0].length_px - 50.0).abs() < 3.0, "{cracks:?}");
    }

    #[test]
    fn a_blunt_crack_ends_where_its_depth_halves() {
        let e = hole();
        let line = Line {
            pts: radial(&e, 3.5, 40.0),
            width: |_| 3.0,
            darkness: 0.7,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, line);
        assert!((c.length_px - 40.0).abs() < 2.5, "{c:?}");
    }

    #[test]
    fn a_blunt_crack_that_narrows_on_the_way_ends_at_its_cap() {
        // Its width falls by half over 80 px, then it ends bluntly: its depth falls slowly,
        // then abruptly. The line through the whole slow fall put the tip 13 px beyond; the
        // line through the abrupt fall alone still puts it about 4 blur σ beyond the cap (the
        // end window also holds the last of the slow fall), so 10 % is what this asks.
        let e = hole();
        let line = Line {
            pts: radial(&e, 2.2, 80.0),
            width: |f| 5.0 * (1.0 - 0.55 * f),
            darkness: 0.6,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, line);
        assert!((c.length_px - 80.0).abs() < 8.0, "{c:?}");
    }

    /// A path from the rim at parameter `t` that leaves it `angle` (radians) off its normal,
    /// `length` px long (begun 3 px inside the hole so that it joins the rim).
    fn oblique(e: &Ellipse, t: f64, angle: f64, length: f64) -> Vec<(f64, f64)> {
        let (x, y) = e.point_at(t);
        let (nx, ny) = e.outward_normal_at(t);
        let (c, s) = (angle.cos(), angle.sin());
        let (dx, dy) = (c * nx - s * ny, s * nx + c * ny);
        vec![
            (x - 3.0 * dx, y - 3.0 * dy),
            (x + length * dx, y + length * dy),
        ]
    }

    #[test]
    fn a_crack_that_leaves_the_rim_obliquely_is_found() {
        // 40° off the normal: between the rim and the seed ring it moves 5 px sideways, so
        // its start lies back along its own direction, not straight in along the normal.
        let e = hole();
        let line = Line {
            pts: oblique(&e, 5.0, 40f64.to_radians(), 50.0),
            width: |f| 4.0 * (1.0 - f),
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, line);
        let (x, y) = e.point_at(5.0);
        assert!((c.start_px.0 - x).hypot(c.start_px.1 - y) < 2.0, "{c:?}");
        assert!((c.length_px - 50.0).abs() < 3.0, "{c:?}");
    }

    #[test]
    fn a_short_dark_wedge_is_a_crack_and_a_faint_speck_beside_the_rim_is_not() {
        // A wedge 11 px long and 7 px wide at the rim, under a 2 px blur, crosses the seed ring
        // (7 px out) wider than half its length; it is an opening, at its widest nearly as dark
        // as the hole.
        let e = hole();
        let wedge = Line {
            pts: radial(&e, 2.0, 11.0),
            width: |f| 7.0 * (1.0 - f),
            darkness: 0.9,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&render(420, 380, &e, &[wedge], 0.0, 2.0));
        assert_eq!(cracks.len(), 1, "{cracks:?}");
        assert!((cracks[0].length_px - 11.0).abs() < 3.0, "{cracks:?}");
        // A pale pit just outside the rim, as long as it is wide, that the blur joins to it.
        let (x, y) = e.point_at(4.0);
        let (nx, ny) = e.outward_normal_at(4.0);
        let speck = Line {
            pts: vec![(x + 1.0 * nx, y + 1.0 * ny), (x + 7.0 * nx, y + 7.0 * ny)],
            width: |_| 5.0,
            darkness: 0.35,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&frame(420, 380, &e, &[speck]));
        assert!(cracks.is_empty(), "{cracks:?}");
    }

    #[test]
    fn an_oblique_wrinkle_that_stops_short_of_the_rim_is_not_a_crack() {
        // It starts 5 px outside the rim, 35° off its normal, and crosses the seed ring as a
        // crack would; between it and the rim lies tissue.
        let e = hole();
        let t = 0.9;
        let (x, y) = e.point_at(t);
        let (nx, ny) = e.outward_normal_at(t);
        let (c, s) = (35f64.to_radians().cos(), 35f64.to_radians().sin());
        let (dx, dy) = (c * nx - s * ny, s * nx + c * ny);
        let from = (x + 5.0 * nx, y + 5.0 * ny);
        let line = Line {
            pts: vec![from, (from.0 + 60.0 * dx, from.1 + 60.0 * dy)],
            width: |_| 3.0,
            darkness: 0.7,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&frame(420, 380, &e, &[line]));
        assert!(cracks.is_empty(), "{cracks:?}");
    }

    #[test]
    fn furrows_hairs_and_wrinkles_are_not_cracks() {
        let e = hole();
        // A shallow furrow from the rim: 6 % of the contrast.
        let furrow = Line {
            pts: radial(&e, 1.2, 80.0),
            width: |_| 2.0,
            darkness: 0.06,
            over_hole: false,
            inside: HOLE,
        };
        // A hair lying across the hole and the rim, darker than the hole inside it.
        let hair = Line {
            pts: vec![(60.0, 330.0), (380.0, 40.0)],
            width: |_| 3.0,
            darkness: 0.8,
            over_hole: true,
            inside: 0.6 * HOLE,
        };
        // A lit hair, brighter than the hole it crosses.
        let lit_hair = Line {
            pts: vec![(330.0, 360.0), (120.0, 20.0)],
            width: |_| 2.5,
            darkness: 0.7,
            over_hole: true,
            inside: 2.0 * HOLE,
        };
        // A wrinkle along the rim, 6 px outside it.
        let (a, b) = (4.3, 5.1);
        let wrinkle = Line {
            pts: (0..=20)
                .map(|k| {
                    let t = a + (b - a) * k as f64 / 20.0;
                    let (x, y) = e.point_at(t);
                    let (nx, ny) = e.outward_normal_at(t);
                    (x + 7.0 * nx, y + 7.0 * ny)
                })
                .collect(),
            width: |_| 2.5,
            darkness: 0.7,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&frame(420, 380, &e, &[furrow, hair, lit_hair, wrinkle]));
        assert!(cracks.is_empty(), "{cracks:?}");
    }

    #[test]
    fn a_hair_crossing_the_rim_obliquely_is_not_a_crack() {
        // Straight across the rim at 28° and at 45° from its normal. The hair test once read
        // the line inside along the trace's first 3 steps, which still turn from the normal
        // towards the hair, and from the rim point on the seed's normal, which lies beside
        // the hair: both angles came out as cracks.
        let e = hole();
        let t = 0.4;
        let (x, y) = e.point_at(t);
        let (nx, ny) = e.outward_normal_at(t);
        for deg in [28.0f64, 45.0] {
            let (s, c) = deg.to_radians().sin_cos();
            let d = (c * nx - s * ny, s * nx + c * ny);
            let hair = Line {
                pts: vec![
                    (x - 60.0 * d.0, y - 60.0 * d.1),
                    (x + 90.0 * d.0, y + 90.0 * d.1),
                ],
                width: |_| 3.0,
                darkness: 0.8,
                over_hole: true,
                inside: 0.6 * HOLE,
            };
            let (_, cracks) = cracks_of(&frame(420, 380, &e, &[hair]));
            assert!(cracks.is_empty(), "{deg}°: {cracks:?}");
        }
    }

    #[test]
    fn a_crack_the_frame_cuts_is_not_counted_but_reported() {
        let e = hole();
        // From the rim at x ≈ 305 towards the right edge, 34 px away in a 340 px frame.
        let line = Line {
            pts: radial(&e, 0.0, 80.0),
            width: |f| 6.0 * (1.0 - 0.5 * f),
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let grey = frame(340, 380, &e, &[line]);
        let Ok(Detection::Found(fit)) = find_hole_in(&grey, &SegmentOptions::default()) else {
            panic!("the hole is found");
        };
        let search = find_cracks(&grey, &fit, &CrackOptions::default());
        assert!(search.cracks.is_empty(), "{search:?}");
        assert_eq!(search.cut_by_frame, 1);
    }

    #[test]
    fn a_wide_faint_furrow_from_the_rim_is_not_a_crack_but_a_thin_dark_crack_is() {
        let e = hole();
        // A furrow 8 px wide, a fifth of the way from the tissue to the hole: after the blur
        // it is as deep as a faint crack (above the 12 % depth rule) and far longer than wide,
        // but before the blur it is only 20 % dark, not an opening.
        let furrow = Line {
            pts: radial(&e, 1.2, 70.0),
            width: |_| 8.0,
            darkness: 0.2,
            over_hole: false,
            inside: HOLE,
        };
        let grey = frame(420, 380, &e, &[furrow]);
        let (fit, cracks) = cracks_of(&grey);
        assert!(cracks.is_empty(), "{cracks:?}");
        // Its blurred depth alone would have let it through: it is the darkness that fails.
        let Grey::F32(g) = &grey else { unreachable!() };
        let (traces, stats) = traces_of(g, &fit);
        let (x, y) = e.point_at(1.2);
        let (seed, path) = traces
            .iter()
            .find(|(s, _)| (s.sample.rim_xy.0 - x).hypot(s.sample.rim_xy.1 - y) < 5.0)
            .expect("the furrow is a seed");
        assert!(seed.depth >= stats.min_crack_depth());
        assert!(rim_depth_of(&path.steps) >= stats.min_crack_depth());
        let k = gap_darkness(&path.steps, &stats, 1.5);
        assert!(k < MIN_GAP_DARKNESS && k > 0.1, "{k}");
        // A crack 1.2 px wide, 90 % dark: after the blur it is shallower than the furrow's
        // width would suggest, yet it is an opening and is kept.
        let crack = Line {
            pts: radial(&e, 1.2, 50.0),
            width: |_| 1.2,
            darkness: 0.9,
            over_hole: false,
            inside: HOLE,
        };
        let c = only_crack(&e, crack);
        assert!((c.length_px - 50.0).abs() < 4.0, "{c:?}");
    }

    #[test]
    fn a_crack_crossed_by_a_darker_hair_is_followed_past_it() {
        let e = hole();
        let t = 0.0;
        let crack = Line {
            pts: radial(&e, t, 100.0),
            width: |f| 5.0 * (1.0 - f),
            darkness: 0.6,
            over_hole: false,
            inside: HOLE,
        };
        // A hair as dark as the hole, crossing the crack 30 px from the rim at 35° and running
        // out of the frame; it starts in the tissue beyond the rim.
        let (x, y) = e.point_at(t);
        let (nx, ny) = e.outward_normal_at(t);
        let cross = (x + 30.0 * nx, y + 30.0 * ny);
        let a = ny.atan2(nx) + 35f64.to_radians();
        let dir = (a.cos(), a.sin());
        let hair = Line {
            pts: vec![
                (cross.0 - 20.0 * dir.0, cross.1 - 20.0 * dir.1),
                (cross.0 + 250.0 * dir.0, cross.1 + 250.0 * dir.1),
            ],
            width: |_| 3.0,
            darkness: 1.0,
            over_hole: false,
            inside: HOLE,
        };
        let grey = frame(420, 380, &e, &[crack, hair]);
        // Followed as it is, the crack's valley goes on along the hair out of the frame.
        let Grey::F32(g) = &grey else { unreachable!() };
        let (fit, cracks) = cracks_of(&grey);
        let (traces, _) = traces_of(g, &fit);
        let (_, path) = traces
            .iter()
            .find(|(s, _)| (s.sample.rim_xy.0 - x).hypot(s.sample.rim_xy.1 - y) < 5.0)
            .expect("the crack is a seed");
        assert_ne!(path.end, End::Faded);
        // Cut where it deepens and resumed past the hair, it is the crack, to about its tip:
        // its length reads 99 px with the hair as without it (not the 20 px before the hair,
        // nor nothing).
        assert_eq!(cracks.len(), 1, "{cracks:?}");
        let c = cracks[0];
        assert!((c.start_px.0 - x).hypot(c.start_px.1 - y) < 4.0, "{c:?}");
        assert!(c.length_px > 90.0 && c.length_px < 115.0, "{c:?}");
    }

    #[test]
    fn the_gap_darkness_takes_the_blur_out_of_a_valley() {
        // A gap of width w and darkness k, blurred by σ: a Gaussian of the same area k·w and
        // equivalent width √(w² + 2πσ²) reads back as k; a line thinner than the blur can
        // tell apart reads as if it were MIN_UNBLURRED_WIDTH_BLURS σ wide.
        let stats = RingStats {
            contrast: 0.5,
            noise: 0.01,
            hair_null: 0.0,
            min_depth_fraction: 0.12,
        };
        let steps = |w: f64, k: f64, sigma: f64| -> Vec<Step> {
            let w_eq = (w * w + std::f64::consts::TAU * sigma * sigma).sqrt();
            let area = k * stats.contrast * w;
            (0..30)
                .map(|i| Step {
                    s: i as f64,
                    xy: (i as f64, 0.0),
                    depth: area / w_eq,
                    dark_area: area,
                })
                .collect()
        };
        for (w, k) in [(8.0, 0.2), (3.0, 0.6), (5.0, 0.9)] {
            let got = gap_darkness(&steps(w, k, 1.5), &stats, 1.5);
            assert!((got - k).abs() < 1e-9, "{w} {k}: {got}");
        }
        let thin = gap_darkness(&steps(0.3, 0.9, 1.5), &stats, 1.5);
        assert!((thin - 0.9 * 0.3 / 0.75).abs() < 1e-9, "{thin}");
    }

    #[test]
    fn a_crack_beside_a_textured_hole_is_kept_and_a_faint_hair_across_it_is_not() {
        // Inside the hole, a texture of SD 0.08 before the blur: correlated noise of about
        // 0.015 after it, whose deepest sample across a short profile is several of its own
        // sample-to-sample SDs. The hair test reads that statistic around the rim first.
        let e = hole();
        let crack = Line {
            pts: radial(&e, 2.6, 45.0),
            width: |f| 4.0 * (1.0 - f),
            darkness: 0.8,
            over_hole: false,
            inside: HOLE,
        };
        let (_, cracks) = cracks_of(&frame_textured(420, 380, &e, &[crack], 0.08));
        assert_eq!(cracks.len(), 1, "{cracks:?}");
        // A dark hair across the same textured hole, only 0.05 darker than the hole inside it
        // (a tenth of the contrast), is still seen inside and is not a crack.
        let hair = Line {
            pts: vec![(60.0, 330.0), (380.0, 40.0)],
            width: |_| 3.0,
            darkness: 0.8,
            over_hole: true,
            inside: HOLE - 0.06,
        };
        let (_, cracks) = cracks_of(&frame_textured(420, 380, &e, &[hair], 0.08));
        assert!(cracks.is_empty(), "{cracks:?}");
    }

    #[test]
    fn a_clean_rim_has_no_cracks() {
        let (fit, cracks) = cracks_of(&frame(420, 380, &hole(), &[]));
        assert!(cracks.is_empty(), "{cracks:?}");
        assert!(fit.cracks.is_empty());
    }
}
