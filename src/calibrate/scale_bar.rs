//! Burned-in scale-bar measurement.
//!
//! Candidates are connected components of the image thresholded half-way
//! between the background (median) and the extreme value, in both polarities.
//! Each is described by its second moments (orientation, length, thickness),
//! its fill of the oriented bounding box, its contrast against the surrounding
//! ring and its uniformity; long, thin, filled, uniform, high-contrast,
//! axis-aligned rectangles win. The winner's axis is refined from the centroids
//! of cross-profiles, and its ends are located at the 50 % crossings of end
//! profiles sampled on every line across the bar's thickness.

use super::{norm_angle_180, CalibrationError, GreyF32, Polarity};
use crate::imageops::bilinear;
use crate::labelling::{label, Connectivity};
use crate::rect::Rect;
use crate::stats::median;

/// Result of [`measure_scale_bar`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleBarResult {
    /// Length of the bar end to end, pixels.
    pub bar_length_px: f64,
    /// Standard error of the length, pixels.
    pub bar_length_se_px: f64,
    /// Direction of the bar, degrees in [0,180).
    pub angle_deg: f64,
    /// End points of the bar's centre line, (x, y).
    pub endpoints: ((f64, f64), (f64, f64)),
    /// Thickness of the bar (full width at half contrast), pixels.
    pub thickness_px: f64,
    /// Dark bar on a bright field or bright on dark.
    pub polarity: Polarity,
}

/// Pixels per millimetre for a bar that represents `bar_um` micrometres.
pub fn scale_bar_px_per_mm(r: &ScaleBarResult, bar_um: f64) -> f64 {
    r.bar_length_px / (bar_um / 1000.0)
}

const MIN_BAR_PX: f64 = 20.0;

#[derive(Debug, Clone)]
struct Candidate {
    polarity: Polarity,
    centre: (f64, f64),
    angle_deg: f64,
    length: f64,
    thickness: f64,
    bg: f64,
    score: f64,
}

impl Candidate {
    fn describe(&self) -> String {
        format!(
            "{} bar ~{:.0} px long, {:.1} px thick at ({:.0}, {:.0}), {:.1} deg",
            self.polarity,
            self.length,
            self.thickness,
            self.centre.0,
            self.centre.1,
            self.angle_deg
        )
    }
}

/// Find and measure a burned-in scale bar in `grey`.
pub fn measure_scale_bar(grey: &GreyF32) -> Result<ScaleBarResult, CalibrationError> {
    let (w, h) = grey.dimensions();
    if w < 8 || h < 8 {
        return Err(CalibrationError::BadImage(format!(
            "image {w}x{h} is too small to hold a scale bar"
        )));
    }
    let img = super::sanitized(grey);
    let mut cands = find_candidates(&img);
    if cands.is_empty() {
        return Err(CalibrationError::NoScale {
            what: "no scale bar (a straight, uniform, filled dark or bright bar at least 2 px \
                   thick) was found"
                .into(),
        });
    }
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let best = &cands[0];
    if best.length < MIN_BAR_PX {
        return Err(CalibrationError::NoScale {
            what: format!(
                "the best scale-bar candidate is shorter than {MIN_BAR_PX:.0} px: {}",
                best.describe()
            ),
        });
    }
    if cands
        .get(1)
        .is_some_and(|second| second.length >= MIN_BAR_PX && second.score > 0.8 * best.score)
    {
        return Err(CalibrationError::Ambiguous {
            reason: "two scale bars are about equally plausible".into(),
            candidates: cands.iter().take(4).map(|c| c.describe()).collect(),
        });
    }
    measure(&img, best).ok_or_else(|| CalibrationError::NoScale {
        what: format!("could not locate the ends of the {}", best.describe()),
    })
}

fn find_candidates(img: &GreyF32) -> Vec<Candidate> {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let data = img.as_raw();
    let sub: Vec<f64> = data.iter().step_by(3).map(|&v| v as f64).collect();
    let med = median(&sub);
    // Extremes of a 3x3-smoothed copy (robust to single hot pixels).
    let mut lo = f64::MAX;
    let mut hi = f64::MIN;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let mut s = 0.0f64;
            for dy in 0..3 {
                for dx in 0..3 {
                    s += data[(y + dy - 1) * w + x + dx - 1] as f64;
                }
            }
            let s = s / 9.0;
            lo = lo.min(s);
            hi = hi.max(s);
        }
    }
    let mut out = Vec::new();
    for pol in [Polarity::Bright, Polarity::Dark] {
        let ext = if pol == Polarity::Bright { hi } else { lo };
        if (ext - med).abs() < 0.08 {
            continue;
        }
        let thr = 0.5 * (med + ext);
        let inside = |v: f32| {
            if pol == Polarity::Bright {
                v as f64 > thr
            } else {
                (v as f64) < thr
            }
        };
        let mask: Vec<u8> = data
            .iter()
            .map(|&v| if inside(v) { 255 } else { 0 })
            .collect();
        let lab = label(&mask, w, h, Connectivity::Four);
        for (id, members) in (1..).zip(lab.pixels_by_region()) {
            if let Some(c) = describe_component(img, &members, lab.labels.as_raw(), id, pol, med) {
                out.push(c);
            }
        }
    }
    out
}

/// A component smaller than this (pixels) is noise or a glyph's dot.
const MIN_COMPONENT_PX: usize = 30;
/// Shape filters of a bar: thick enough to have a measurable cross profile, long against its
/// thickness, filling its oriented box, of constant thickness along most of its length.
const MIN_THICKNESS_PX: f64 = 1.8;
const MIN_ASPECT: f64 = 4.0;
const MIN_FILL: f64 = 0.6;
const MIN_STRAIGHT: f64 = 0.8;
const MIN_LENGTH_PX: f64 = 10.0;
/// Least contrast (grey, 0..1) of a bar against the ring around it.
const MIN_BAR_CONTRAST: f64 = 0.05;

/// Centroid, second moments and bounding box of a component's pixels.
struct Moments {
    mean: (f64, f64),
    sxx: f64,
    syy: f64,
    sxy: f64,
    /// The pixels' bounding box.
    bbox: Rect,
}

fn moments(members: &[usize], w: usize) -> Moments {
    let nf = members.len() as f64;
    let (mut mx, mut my) = (0.0, 0.0);
    for &i in members {
        mx += (i % w) as f64;
        my += (i / w) as f64;
    }
    mx /= nf;
    my /= nf;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in members {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
        let dx = x as f64 - mx;
        let dy = y as f64 - my;
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    Moments {
        mean: (mx, my),
        sxx,
        syy,
        sxy,
        bbox: Rect::from_inclusive(x0 as u32, y0 as u32, x1 as u32, y1 as u32),
    }
}

/// A component's pixels in its own frame: u along the major axis (ux, uy), v across.
struct OrientedBox {
    mean: (f64, f64),
    axis: (f64, f64),
    umin: f64,
    umax: f64,
    vmin: f64,
    vmax: f64,
}

impl OrientedBox {
    fn new(members: &[usize], w: usize, mean: (f64, f64), axis: (f64, f64)) -> OrientedBox {
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &i in members {
            let (u, v) = OrientedBox::uv_of(mean, axis, (i % w) as f64, (i / w) as f64);
            umin = umin.min(u);
            umax = umax.max(u);
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
        OrientedBox {
            mean,
            axis,
            umin,
            umax,
            vmin,
            vmax,
        }
    }
    fn uv_of(mean: (f64, f64), (ux, uy): (f64, f64), x: f64, y: f64) -> (f64, f64) {
        let dx = x - mean.0;
        let dy = y - mean.1;
        (dx * ux + dy * uy, -dx * uy + dy * ux)
    }
    fn uv(&self, x: f64, y: f64) -> (f64, f64) {
        OrientedBox::uv_of(self.mean, self.axis, x, y)
    }
    /// Whether (u, v) lies in the box grown by `m` on every side.
    fn contains(&self, u: f64, v: f64, m: f64) -> bool {
        u >= self.umin - m && u <= self.umax + m && v >= self.vmin - m && v <= self.vmax + m
    }
}

/// The median count of pixels across the bar per unit of length, and the share of the length
/// within tolerance of it: constant for a rectangle, varying for blobs and glyphs (the median
/// is robust to the noisy half-covered boundary rows).
fn thickness_profile(members: &[usize], w: usize, obox: &OrientedBox, length: f64) -> (f64, f64) {
    let nb = (length.ceil() as usize).max(1);
    let mut cols = vec![0usize; nb];
    for &i in members {
        let (u, _) = obox.uv((i % w) as f64, (i / w) as f64);
        cols[((u - obox.umin) as usize).min(nb - 1)] += 1;
    }
    let cf: Vec<f64> = cols.iter().map(|&c| c as f64).collect();
    let thick = median(&cf);
    let tol = (0.2 * thick).max(1.5);
    let straight = cols
        .iter()
        .filter(|&&c| (c as f64 - thick).abs() <= tol)
        .count() as f64
        / nb as f64;
    (thick, straight)
}

/// The median of the ring of pixels around the component (outside its box grown by one pixel,
/// inside the box grown by `thick` + 2, at least 5), or `global_bg` if the ring is nearly
/// empty.
fn ring_background(
    img: &GreyF32,
    label: &[u32],
    id: u32,
    m: &Moments,
    obox: &OrientedBox,
    thick: f64,
    global_bg: f64,
) -> f64 {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let b = m.bbox;
    let grow = thick.max(3.0) + 2.0;
    let xa = (f64::from(b.x) - grow).max(0.0) as usize;
    let xb = ((f64::from(b.right() - 1) + grow) as usize).min(w - 1);
    let ya = (f64::from(b.y) - grow).max(0.0) as usize;
    let yb = ((f64::from(b.bottom() - 1) + grow) as usize).min(h - 1);
    let data = img.as_raw();
    let mut ring = Vec::new();
    for y in ya..=yb {
        for x in xa..=xb {
            let i = y * w + x;
            if label[i] == id {
                continue;
            }
            let (u, v) = obox.uv(x as f64, y as f64);
            if obox.contains(u, v, grow) && !obox.contains(u, v, 1.0) {
                ring.push(data[i] as f64);
            }
        }
    }
    if ring.len() >= 8 {
        median(&ring)
    } else {
        global_bg
    }
}

/// How much a component looks like a scale bar: contrast, straightness, aspect (to 40), length,
/// axis alignment (bars are drawn horizontal or vertical) and uniformity (`cv`, the interior's
/// SD over the contrast).
fn bar_score(contrast: f64, straight: f64, aspect: f64, length: f64, ang: f64, cv: f64) -> f64 {
    let off_axis = ang.min((ang - 90.0).abs()).min(180.0 - ang);
    let axis_factor = if off_axis < 3.0 {
        1.0
    } else {
        (1.0 - off_axis / 90.0).max(0.3)
    };
    contrast
        * straight.powi(2)
        * aspect.min(40.0).sqrt()
        * length.powf(0.75)
        * axis_factor
        * (1.0 / (1.0 + 4.0 * cv))
}

fn describe_component(
    img: &GreyF32,
    members: &[usize],
    label: &[u32],
    id: u32,
    pol: Polarity,
    global_bg: f64,
) -> Option<Candidate> {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let n = members.len();
    if n < MIN_COMPONENT_PX || n > w * h / 8 {
        return None;
    }
    let nf = n as f64;
    let m = moments(members, w);
    let b = m.bbox;
    if b.x == 0 || b.y == 0 || b.right() as usize >= w || b.bottom() as usize >= h {
        return None; // touches the border: its ends cannot be measured
    }
    let theta = 0.5 * (2.0 * m.sxy).atan2(m.sxx - m.syy);
    let (ux, uy) = (theta.cos(), theta.sin());
    let obox = OrientedBox::new(members, w, m.mean, (ux, uy));
    let length = obox.umax - obox.umin + 1.0;
    let thick_box = obox.vmax - obox.vmin + 1.0;
    let fill = nf / (length * thick_box);
    let (thick, straight) = thickness_profile(members, w, &obox, length);
    let aspect = length / thick.max(1.0);
    if thick < MIN_THICKNESS_PX
        || aspect < MIN_ASPECT
        || fill < MIN_FILL
        || straight < MIN_STRAIGHT
        || length < MIN_LENGTH_PX
    {
        return None;
    }
    let bg = ring_background(img, label, id, &m, &obox, thick, global_bg);
    let data = img.as_raw();
    let vals: Vec<f64> = members.iter().map(|&i| data[i] as f64).collect();
    let mean_in = vals.iter().sum::<f64>() / nf;
    let sd_in = (vals.iter().map(|v| (v - mean_in).powi(2)).sum::<f64>() / nf).sqrt();
    let contrast = (mean_in - bg).abs();
    if contrast < MIN_BAR_CONTRAST {
        return None;
    }
    let cv = sd_in / contrast;
    let ang = norm_angle_180(theta.to_degrees());
    let score = bar_score(contrast, straight, aspect, length, ang, cv);
    let cu = 0.5 * (obox.umin + obox.umax);
    let cvv = 0.5 * (obox.vmin + obox.vmax);
    let (mx, my) = m.mean;
    Some(Candidate {
        polarity: pol,
        centre: (mx + cu * ux - cvv * uy, my + cu * uy + cvv * ux),
        angle_deg: ang,
        length,
        thickness: thick,
        bg,
        score,
    })
}

/// The bar's centre line: a centre and a direction (radians from +x towards +y).
#[derive(Debug, Clone, Copy)]
struct Axis {
    centre: (f64, f64),
    theta: f64,
}

impl Axis {
    /// The image at (u, v) in the bar's frame (u along it).
    fn at(&self, img: &GreyF32, u: f64, v: f64) -> f64 {
        let (ux, uy) = (self.theta.cos(), self.theta.sin());
        bilinear(
            img,
            self.centre.0 + u * ux - v * uy,
            self.centre.1 + u * uy + v * ux,
        ) as f64
    }
    /// Samples along the line at offset `v`, one per pixel over u in [−span, span].
    fn line(&self, img: &GreyF32, span: f64, v: f64) -> Vec<f64> {
        let mut out = Vec::new();
        let mut u = -span;
        while u <= span {
            out.push(self.at(img, u, v));
            u += 1.0;
        }
        out
    }
}

/// What the end search knows of the candidate bar.
struct BarSearch<'a> {
    img: &'a GreyF32,
    /// +1 for a bright bar, −1 for a dark one.
    sgn: f64,
    bg: f64,
    half_l: f64,
    half_t: f64,
    /// Half the length of the interior sampled (clear of the ends).
    span: f64,
}

impl BarSearch<'_> {
    /// Centroid offset across the bar at `u`, and the width (px) of the cross profile at
    /// the interior's `contrast`.
    fn cross(&self, axis: &Axis, u: f64, contrast: f64) -> (f64, f64) {
        let mut sw = 0.0;
        let mut swv = 0.0;
        let reach = self.half_t + 3.0;
        let step = 0.25;
        let k = (reach / step).ceil() as i64;
        for j in -k..=k {
            let v = j as f64 * step;
            let wv = (self.sgn * (axis.at(self.img, u, v) - self.bg)).max(0.0);
            sw += wv;
            swv += wv * v;
        }
        (if sw > 0.0 { swv / sw } else { 0.0 }, sw * step / contrast)
    }

    /// Refit the centre line to the centroids of 25 cross profiles, twice; returns the
    /// refined axis and the median width of the cross profiles (the bar's thickness).
    fn refine_axis(&self, mut axis: Axis, contrast: f64, thickness: f64) -> (Axis, f64) {
        let mut thickness = thickness;
        for _ in 0..2 {
            let mut pts = Vec::new();
            let mut widths = Vec::new();
            let nseg = 24;
            for k in 0..=nseg {
                let u = -self.span + 2.0 * self.span * k as f64 / nseg as f64;
                let (vc, wdt) = self.cross(&axis, u, contrast);
                pts.push((u, vc));
                widths.push(wdt);
            }
            thickness = median(&widths);
            let n = pts.len() as f64;
            let mu = pts.iter().map(|p| p.0).sum::<f64>() / n;
            let mv = pts.iter().map(|p| p.1).sum::<f64>() / n;
            let suu: f64 = pts.iter().map(|p| (p.0 - mu).powi(2)).sum();
            let suv: f64 = pts.iter().map(|p| (p.0 - mu) * (p.1 - mv)).sum();
            if suu <= 0.0 {
                break;
            }
            let b = suv / suu;
            let a = mv - b * mu;
            let (ux, uy) = (axis.theta.cos(), axis.theta.sin());
            axis.centre = (axis.centre.0 - a * uy, axis.centre.1 + a * ux);
            axis.theta += b.atan();
        }
        (axis, thickness)
    }

    /// Where the line at offset `v` crosses half-way between its plateau and the background,
    /// walking outward in direction `dir` (±1) from inside the bar; u of the crossing.
    fn end_crossing(&self, axis: &Axis, v: f64, dir: f64) -> Option<f64> {
        // Plateau level of this line (lower near the bar's edges when blurred).
        let line = axis.line(self.img, self.span, v);
        let half = 0.5 * (median(&line) + self.bg);
        let step = 0.25;
        let start = self.half_l - self.half_t.max(2.0) - 2.0;
        let mut u = start.max(0.0);
        let mut prev = axis.at(self.img, dir * u, v);
        if self.sgn * (prev - half) <= 0.0 {
            return None;
        }
        let limit = self.half_l + 8.0 + self.half_t;
        while u < limit {
            let un = u + step;
            let cur = axis.at(self.img, dir * un, v);
            if self.sgn * (cur - half) <= 0.0 {
                let f = (prev - half) / (prev - cur);
                return Some(dir * (u + f * step));
            }
            prev = cur;
            u = un;
        }
        None
    }
}

/// Offsets across the bar of the lines its ends are searched on: one per pixel of thickness
/// clear of the blurred edges, or the centre line alone for a thin bar.
fn line_offsets(thickness: f64) -> Vec<f64> {
    let nlines = ((thickness - 1.0).floor().max(0.0) as i64).max(0);
    if nlines <= 1 {
        return vec![0.0];
    }
    let hw = 0.5 * (thickness - 1.5).max(0.0);
    (0..nlines)
        .map(|j| -hw + 2.0 * hw * j as f64 / (nlines - 1) as f64)
        .collect()
}

/// Mean and standard error of the end positions; the error is at least 0.05 px (one end line
/// alone, or identical crossings, says nothing of the scatter).
fn mean_and_se(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = if x.len() > 1 {
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, (var / n).sqrt().max(0.05))
}

/// Least interior contrast (grey, 0..1) of the bar against its background.
const MIN_INTERIOR_CONTRAST: f64 = 0.02;

fn measure(img: &GreyF32, c: &Candidate) -> Option<ScaleBarResult> {
    let half_l = 0.5 * c.length;
    let half_t = 0.5 * c.thickness;
    let search = BarSearch {
        img,
        sgn: if c.polarity == Polarity::Bright {
            1.0
        } else {
            -1.0
        },
        bg: c.bg,
        half_l,
        half_t,
        span: (half_l - half_t - 2.0).max(1.0),
    };
    let axis = Axis {
        centre: c.centre,
        theta: c.angle_deg.to_radians(),
    };
    // Interior level along the centre line.
    let level_in = median(&axis.line(img, search.span, 0.0));
    let contrast = search.sgn * (level_in - c.bg);
    if contrast.partial_cmp(&MIN_INTERIOR_CONTRAST) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let (axis, thickness) = search.refine_axis(axis, contrast, c.thickness);
    let mut left = Vec::new();
    let mut right = Vec::new();
    for v in line_offsets(thickness) {
        if let Some(r) = search.end_crossing(&axis, v, 1.0) {
            right.push(r);
        }
        if let Some(l) = search.end_crossing(&axis, v, -1.0) {
            left.push(l);
        }
    }
    if left.is_empty() || right.is_empty() {
        return None;
    }
    let (ul, sl) = mean_and_se(&left);
    let (ur, sr) = mean_and_se(&right);
    let (ux, uy) = (axis.theta.cos(), axis.theta.sin());
    let p0 = (axis.centre.0 + ul * ux, axis.centre.1 + ul * uy);
    let p1 = (axis.centre.0 + ur * ux, axis.centre.1 + ur * uy);
    Some(ScaleBarResult {
        bar_length_px: ur - ul,
        bar_length_se_px: (sl * sl + sr * sr).sqrt(),
        angle_deg: norm_angle_180(axis.theta.to_degrees()),
        endpoints: (p0, p1),
        thickness_px: thickness,
        polarity: c.polarity,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_lines_span_the_thickness_clear_of_its_edges() {
        assert_eq!(line_offsets(1.5), [0.0]);
        assert_eq!(line_offsets(2.9), [0.0]);
        assert_eq!(line_offsets(6.0), [-2.25, -1.125, 0.0, 1.125, 2.25]);
    }

    #[test]
    fn the_end_error_is_the_standard_error_with_a_floor() {
        assert_eq!(mean_and_se(&[5.0]), (5.0, 0.05));
        let (m, se) = mean_and_se(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((se - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(mean_and_se(&[4.0, 4.0]).1, 0.05);
    }

    #[test]
    fn an_axis_aligned_bar_outscores_a_tilted_one() {
        let s0 = bar_score(0.5, 1.0, 20.0, 200.0, 0.0, 0.1);
        assert_eq!(bar_score(0.5, 1.0, 20.0, 200.0, 92.0, 0.1), s0);
        let s45 = bar_score(0.5, 1.0, 20.0, 200.0, 45.0, 0.1);
        assert!((s45 / s0 - 0.5).abs() < 1e-12);
        assert!(
            bar_score(0.5, 1.0, 20.0, 200.0, 0.0, 1.0) < s0,
            "a patchy interior"
        );
    }

    #[test]
    fn a_pixel_rectangle_has_its_length_thickness_and_straightness() {
        let w = 100;
        let members: Vec<usize> = (20..24)
            .flat_map(|y| (10..70).map(move |x| y * w + x))
            .collect();
        let m = moments(&members, w);
        assert_eq!(m.mean, (39.5, 21.5));
        assert_eq!(m.bbox, Rect::from_inclusive(10, 20, 69, 23));
        let theta = 0.5 * (2.0 * m.sxy).atan2(m.sxx - m.syy);
        assert_eq!(theta, 0.0);
        let obox = OrientedBox::new(&members, w, m.mean, (1.0, 0.0));
        let length = obox.umax - obox.umin + 1.0;
        assert_eq!(length, 60.0);
        assert_eq!(obox.vmax - obox.vmin + 1.0, 4.0);
        assert_eq!(thickness_profile(&members, w, &obox, length), (4.0, 1.0));
        assert!(obox.contains(29.5, 1.5, 0.0) && !obox.contains(31.0, 0.0, 1.0));
    }
}
