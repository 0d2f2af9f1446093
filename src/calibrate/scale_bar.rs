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

use super::{norm_angle_180, CalibrationError, GrayF32, Polarity};
use crate::imageops::bilinear;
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

/// Find and measure a burned-in scale bar in `gray`.
pub fn measure_scale_bar(gray: &GrayF32) -> Result<ScaleBarResult, CalibrationError> {
    let (w, h) = gray.dimensions();
    if w < 8 || h < 8 {
        return Err(CalibrationError::BadImage(format!(
            "image {w}x{h} is too small to hold a scale bar"
        )));
    }
    let img = super::sanitized(gray);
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

fn find_candidates(img: &GrayF32) -> Vec<Candidate> {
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
        let mut label = vec![0u32; w * h];
        let mut next = 1u32;
        let mut stack = Vec::new();
        for start in 0..w * h {
            if label[start] != 0 || !inside(data[start]) {
                continue;
            }
            let mut members = Vec::new();
            label[start] = next;
            stack.push(start);
            while let Some(i) = stack.pop() {
                members.push(i);
                let (x, y) = (i % w, i / w);
                let mut push = |j: usize| {
                    if label[j] == 0 && inside(data[j]) {
                        label[j] = next;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    push(i - 1);
                }
                if x + 1 < w {
                    push(i + 1);
                }
                if y > 0 {
                    push(i - w);
                }
                if y + 1 < h {
                    push(i + w);
                }
            }
            if let Some(c) = describe_component(img, &members, &label, next, pol, med) {
                out.push(c);
            }
            next += 1;
        }
    }
    out
}

fn describe_component(
    img: &GrayF32,
    members: &[usize],
    label: &[u32],
    id: u32,
    pol: Polarity,
    global_bg: f64,
) -> Option<Candidate> {
    let (w, h) = img.dimensions();
    let (w, h) = (w as usize, h as usize);
    let n = members.len();
    if n < 30 || n > w * h / 8 {
        return None;
    }
    let nf = n as f64;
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
    if x0 == 0 || y0 == 0 || x1 + 1 >= w || y1 + 1 >= h {
        return None; // touches the border: its ends cannot be measured
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (ux, uy) = (theta.cos(), theta.sin());
    let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &i in members {
        let dx = (i % w) as f64 - mx;
        let dy = (i / w) as f64 - my;
        let u = dx * ux + dy * uy;
        let v = -dx * uy + dy * ux;
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let length = umax - umin + 1.0;
    let thick_box = vmax - vmin + 1.0;
    let fill = nf / (length * thick_box);
    // Thickness profile along the bar: constant for a rectangle, varying for
    // blobs and glyphs (robust to the noisy half-covered boundary rows).
    let nb = (length.ceil() as usize).max(1);
    let mut cols = vec![0usize; nb];
    for &i in members {
        let dx = (i % w) as f64 - mx;
        let dy = (i / w) as f64 - my;
        let u = dx * ux + dy * uy;
        cols[((u - umin) as usize).min(nb - 1)] += 1;
    }
    let cf: Vec<f64> = cols.iter().map(|&c| c as f64).collect();
    let thick = median(&cf);
    let tol = (0.2 * thick).max(1.5);
    let straight = cols
        .iter()
        .filter(|&&c| (c as f64 - thick).abs() <= tol)
        .count() as f64
        / nb as f64;
    let aspect = length / thick.max(1.0);
    if thick < 1.8 || aspect < 4.0 || fill < 0.6 || straight < 0.8 || length < 10.0 {
        return None;
    }
    // Ring background and interior statistics.
    let m = thick.max(3.0) + 2.0;
    let xa = (x0 as f64 - m).max(0.0) as usize;
    let xb = ((x1 as f64 + m) as usize).min(w - 1);
    let ya = (y0 as f64 - m).max(0.0) as usize;
    let yb = ((y1 as f64 + m) as usize).min(h - 1);
    let data = img.as_raw();
    let mut ring = Vec::new();
    for y in ya..=yb {
        for x in xa..=xb {
            let i = y * w + x;
            if label[i] == id {
                continue;
            }
            let dx = x as f64 - mx;
            let dy = y as f64 - my;
            let u = dx * ux + dy * uy;
            let v = -dx * uy + dy * ux;
            if u >= umin - m && u <= umax + m && v >= vmin - m && v <= vmax + m {
                let inner =
                    u >= umin - 1.0 && u <= umax + 1.0 && v >= vmin - 1.0 && v <= vmax + 1.0;
                if !inner {
                    ring.push(data[i] as f64);
                }
            }
        }
    }
    let bg = if ring.len() >= 8 {
        median(&ring)
    } else {
        global_bg
    };
    let vals: Vec<f64> = members.iter().map(|&i| data[i] as f64).collect();
    let mean_in = vals.iter().sum::<f64>() / nf;
    let sd_in = (vals.iter().map(|v| (v - mean_in).powi(2)).sum::<f64>() / nf).sqrt();
    let contrast = (mean_in - bg).abs();
    if contrast < 0.05 {
        return None;
    }
    let cv = sd_in / contrast;
    let ang = norm_angle_180(theta.to_degrees());
    let off_axis = ang.min((ang - 90.0).abs()).min(180.0 - ang);
    let axis_factor = if off_axis < 3.0 {
        1.0
    } else {
        (1.0 - off_axis / 90.0).max(0.3)
    };
    let score = contrast
        * straight.powi(2)
        * aspect.min(40.0).sqrt()
        * length.powf(0.75)
        * axis_factor
        * (1.0 / (1.0 + 4.0 * cv));
    let cu = 0.5 * (umin + umax);
    let cvv = 0.5 * (vmin + vmax);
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

fn measure(img: &GrayF32, c: &Candidate) -> Option<ScaleBarResult> {
    let sgn = if c.polarity == Polarity::Bright {
        1.0
    } else {
        -1.0
    };
    let mut theta = c.angle_deg.to_radians();
    let mut centre = c.centre;
    let half_l = 0.5 * c.length;
    let half_t = 0.5 * c.thickness;
    let at = |centre: (f64, f64), theta: f64, u: f64, v: f64| -> f64 {
        let (ux, uy) = (theta.cos(), theta.sin());
        bilinear(img, centre.0 + u * ux - v * uy, centre.1 + u * uy + v * ux) as f64
    };
    // Interior level along the centre line.
    let mut inner: Vec<f64> = Vec::new();
    let span = (half_l - half_t - 2.0).max(1.0);
    let mut u = -span;
    while u <= span {
        inner.push(at(centre, theta, u, 0.0));
        u += 1.0;
    }
    let level_in = median(&inner);
    let contrast = sgn * (level_in - c.bg);
    if contrast.partial_cmp(&0.02) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Axis refinement from cross-profile centroids.
    let cross = |centre: (f64, f64), theta: f64, u: f64| -> (f64, f64) {
        let mut sw = 0.0;
        let mut swv = 0.0;
        let reach = half_t + 3.0;
        let step = 0.25;
        let k = (reach / step).ceil() as i64;
        for j in -k..=k {
            let v = j as f64 * step;
            let wv = (sgn * (at(centre, theta, u, v) - c.bg)).max(0.0);
            sw += wv;
            swv += wv * v;
        }
        (if sw > 0.0 { swv / sw } else { 0.0 }, sw * step / contrast)
    };
    let mut thickness = c.thickness;
    for _ in 0..2 {
        let mut pts = Vec::new();
        let mut widths = Vec::new();
        let nseg = 24;
        for k in 0..=nseg {
            let u = -span + 2.0 * span * k as f64 / nseg as f64;
            let (vc, wdt) = cross(centre, theta, u);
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
        let (ux, uy) = (theta.cos(), theta.sin());
        centre = (centre.0 - a * uy, centre.1 + a * ux);
        theta += b.atan();
    }
    // End crossings on each line across the thickness.
    let nlines = ((thickness - 1.0).floor().max(0.0) as i64).max(0);
    let mut vs: Vec<f64> = Vec::new();
    if nlines <= 1 {
        vs.push(0.0);
    } else {
        let hw = 0.5 * (thickness - 1.5).max(0.0);
        for j in 0..nlines {
            vs.push(-hw + 2.0 * hw * j as f64 / (nlines - 1) as f64);
        }
    }
    let crossing = |v: f64, dir: f64| -> Option<f64> {
        // Plateau level of this line (lower near the bar's edges when blurred).
        let mut line: Vec<f64> = Vec::new();
        let mut u = -span;
        while u <= span {
            line.push(at(centre, theta, u, v));
            u += 1.0;
        }
        let half = 0.5 * (median(&line) + c.bg);
        // Walk outward from inside the bar.
        let step = 0.25;
        let start = half_l - half_t.max(2.0) - 2.0;
        let mut u = start.max(0.0);
        let mut prev = at(centre, theta, dir * u, v);
        if sgn * (prev - half) <= 0.0 {
            return None;
        }
        let limit = half_l + 8.0 + half_t;
        while u < limit {
            let un = u + step;
            let cur = at(centre, theta, dir * un, v);
            if sgn * (cur - half) <= 0.0 {
                let f = (prev - half) / (prev - cur);
                return Some(dir * (u + f * step));
            }
            prev = cur;
            u = un;
        }
        None
    };
    let mut left = Vec::new();
    let mut right = Vec::new();
    for &v in &vs {
        if let Some(r) = crossing(v, 1.0) {
            right.push(r);
        }
        if let Some(l) = crossing(v, -1.0) {
            left.push(l);
        }
    }
    if left.is_empty() || right.is_empty() {
        return None;
    }
    let stats = |x: &[f64]| -> (f64, f64) {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let var = if x.len() > 1 {
            x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        (m, (var / n).sqrt().max(0.05))
    };
    let (ul, sl) = stats(&left);
    let (ur, sr) = stats(&right);
    let (ux, uy) = (theta.cos(), theta.sin());
    let p0 = (centre.0 + ul * ux, centre.1 + ul * uy);
    let p1 = (centre.0 + ur * ux, centre.1 + ur * uy);
    Some(ScaleBarResult {
        bar_length_px: ur - ul,
        bar_length_se_px: (sl * sl + sr * sr).sqrt(),
        angle_deg: norm_angle_180(theta.to_degrees()),
        endpoints: (p0, p1),
        thickness_px: thickness,
        polarity: c.polarity,
    })
}
