//! Overlay pictures: what was measured, drawn on the frame, so a person can check it at a glance.

use crate::segment::HoleFit;
use ab_glyph::{FontRef, PxScale};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_line_segment_mut, draw_text_mut};
use imageproc::rect::Rect;

/// The embedded font (DejaVu Sans Mono), so text renders the same on every machine.
pub fn font() -> FontRef<'static> {
    FontRef::try_from_slice(super::FONT_TTF).expect("the embedded font is valid")
}

const ELLIPSE: Rgb<u8> = Rgb([255, 220, 0]);
const ACCEPTED: Rgb<u8> = Rgb([0, 230, 64]);
const REJECTED: Rgb<u8> = Rgb([255, 40, 40]);
const MAJOR: Rgb<u8> = Rgb([255, 120, 0]);
const MINOR: Rgb<u8> = Rgb([0, 200, 255]);
/// Arcs of the ellipse where no rim point was found: extrapolated, not seen.
const MISSING: Rgb<u8> = Rgb([255, 0, 255]);
/// A rival hole's ellipse.
const RIVAL: Rgb<u8> = Rgb([0, 255, 255]);
/// A crack, from where it leaves the rim to its tip.
const CRACK: Rgb<u8> = Rgb([170, 0, 255]);

/// A frame whose shorter side is below this is enlarged for its overlay (by a whole factor, each
/// pixel a block), so that the ellipse, the rim points and the text can be told apart on a crop
/// of a few dozen pixels.
pub const MIN_OVERLAY_SIDE_PX: u32 = 400;

/// The largest enlargement of a small frame.
const MAX_ENLARGEMENT: u32 = 16;

/// The text box may cover at most this share of the picture's height; a longer text goes into a
/// band below the picture instead, so that it never hides the hole.
const MAX_LABEL_SHARE: f32 = 0.25;

/// Draw the fitted ellipse (yellow, magenta where no rim point supports it: extrapolated), accepted
/// (green) and rejected (red) rim points, the centre, the major (orange) and minor (blue)
/// semi-axes, a rival hole's ellipse (cyan), each crack from the rim to its tip (violet, a dot
/// at the tip), and the text lines top left.
///
/// A frame with a side below [`MIN_OVERLAY_SIDE_PX`] is drawn enlarged (see [`enlargement`]),
/// and a text that would cover more than `MAX_LABEL_SHARE` of the picture goes into a band
/// below it; otherwise the overlay has the frame's own size.
pub fn render(base: &RgbImage, fit: Option<&HoleFit>, lines: &[String]) -> RgbImage {
    let k = enlargement(base.width(), base.height());
    // Only an enlarged frame needs its fit copied into the enlarged coordinates.
    let enlarged = fit.filter(|_| k > 1).map(|f| scaled(f, k));
    let fit = enlarged.as_ref().or(fit);
    let mut img = if k > 1 {
        image::imageops::resize(
            base,
            base.width() * k,
            base.height() * k,
            image::imageops::FilterType::Nearest,
        )
    } else {
        base.clone()
    };
    let (w, h) = img.dimensions();
    let thick = (w.max(h) / 700).max(1) as i32;
    if let Some(fit) = fit {
        for p in &fit.rim {
            let c = if p.accepted { ACCEPTED } else { REJECTED };
            dot(&mut img, p.point.x, p.point.y, thick, c);
        }
        let e = &fit.ellipse;
        let pts = outline(e);
        let seen = supported_arcs(fit, pts.len() - 1);
        // The wider extrapolated arcs first, so that they never hide the supported ones.
        for (seg, _) in pts.windows(2).zip(&seen).filter(|(_, &s)| !s) {
            thick_line(&mut img, seg[0], seg[1], 2 * thick + 1, MISSING);
        }
        for (seg, _) in pts.windows(2).zip(&seen).filter(|(_, &s)| s) {
            thick_line(&mut img, seg[0], seg[1], thick, ELLIPSE);
        }
        if let Some(r) = &fit.rival {
            draw_ellipse(&mut img, &r.ellipse, thick, RIVAL);
        }
        for c in &fit.cracks {
            thick_line(&mut img, c.start_px, c.tip_px, thick, CRACK);
            dot(&mut img, c.tip_px.0, c.tip_px.1, 2 * thick, CRACK);
        }
        let centre = (e.center_x_px, e.center_y_px);
        let (s, c) = e.angle_rad.sin_cos();
        let major = (centre.0 + e.r1_px * c, centre.1 + e.r1_px * s);
        let minor = (centre.0 - e.r2_px * s, centre.1 + e.r2_px * c);
        thick_line(&mut img, centre, major, thick, MAJOR);
        thick_line(&mut img, centre, minor, thick, MINOR);
        let arm = 6.0 * thick as f64;
        thick_line(
            &mut img,
            (centre.0 - arm, centre.1),
            (centre.0 + arm, centre.1),
            thick,
            ELLIPSE,
        );
        thick_line(
            &mut img,
            (centre.0, centre.1 - arm),
            (centre.0, centre.1 + arm),
            thick,
            ELLIPSE,
        );
    }
    draw_label(img, lines)
}

/// The whole factor a `w`×`h` frame is enlarged by for its overlay: 1 unless its shorter side
/// is below [`MIN_OVERLAY_SIDE_PX`].
pub fn enlargement(w: u32, h: u32) -> u32 {
    let side = w.min(h).max(1);
    if side >= MIN_OVERLAY_SIDE_PX {
        1
    } else {
        MIN_OVERLAY_SIDE_PX.div_ceil(side).min(MAX_ENLARGEMENT)
    }
}

/// The fit in the coordinates of the frame enlarged `k` times: frame pixel (i, j), centred at
/// x = j, becomes the block of output pixels whose centre is at x = k·j + (k − 1)/2.
fn scaled(fit: &HoleFit, k: u32) -> HoleFit {
    let mut fit = fit.clone();
    let k = f64::from(k);
    let to = |v: f64| k * v + 0.5 * (k - 1.0);
    let ellipse = |e: &crate::ellipse::Ellipse| {
        crate::ellipse::Ellipse::new(
            to(e.center_x_px),
            to(e.center_y_px),
            k * e.r1_px,
            k * e.r2_px,
            e.angle_rad,
        )
    };
    fit.ellipse = ellipse(&fit.ellipse);
    if let Some(r) = &mut fit.rival {
        r.ellipse = ellipse(&r.ellipse);
    }
    for p in &mut fit.rim {
        p.point.x = to(p.point.x);
        p.point.y = to(p.point.y);
    }
    for c in &mut fit.cracks {
        c.start_px = (to(c.start_px.0), to(c.start_px.1));
        c.tip_px = (to(c.tip_px.0), to(c.tip_px.1));
        c.length_px *= k;
        c.width_px *= k;
    }
    fit
}

/// Which of `n` equal steps of the ellipse's parameter have an accepted rim point near them:
/// within one rim-point spacing (the parameter is cut into as many bins as there are rim
/// points, and a step is supported when its bin or a neighbour holds an accepted point), so
/// the answer does not depend on how finely the outline is drawn.
fn supported_arcs(fit: &HoleFit, n: usize) -> Vec<bool> {
    let e = &fit.ellipse;
    let bins = fit.rim.len().max(16);
    let bin_of = |t: f64| ((t / std::f64::consts::TAU * bins as f64) as usize).min(bins - 1);
    let mut hit = vec![false; bins];
    for p in fit.rim.iter().filter(|p| p.accepted) {
        hit[bin_of(e.parameter_of(p.point.x, p.point.y))] = true;
    }
    (0..n)
        .map(|i| {
            let b = bin_of((i as f64 + 0.5) / n as f64 * std::f64::consts::TAU);
            hit[(b + bins - 1) % bins] || hit[b] || hit[(b + 1) % bins]
        })
        .collect()
}

/// Points every 3 px or so around the ellipse, the first repeated at the end.
fn outline(e: &crate::ellipse::Ellipse) -> Vec<(f64, f64)> {
    let n = (e.perimeter_px() / 3.0).clamp(64.0, 2000.0) as usize;
    (0..=n)
        .map(|i| e.point_at(i as f64 / n as f64 * std::f64::consts::TAU))
        .collect()
}

fn draw_ellipse(img: &mut RgbImage, e: &crate::ellipse::Ellipse, thick: i32, c: Rgb<u8>) {
    for seg in outline(e).windows(2) {
        thick_line(img, seg[0], seg[1], thick, c);
    }
}

/// The text lines in a black box, top left; or, when the box would hide more than
/// [`MAX_LABEL_SHARE`] of the picture, in a black band added below it.
fn draw_label(mut img: RgbImage, lines: &[String]) -> RgbImage {
    if lines.is_empty() {
        return img;
    }
    let (w, h) = img.dimensions();
    let size = (h as f32 / 40.0).clamp(12.0, 40.0);
    let font = font();
    let line_h = (size * 1.2) as i32;
    let box_w = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f32 * size * 0.62;
    let box_h = (line_h * lines.len() as i32) as u32 + 12;
    let (mut img, top) = if box_h as f32 > MAX_LABEL_SHARE * h as f32 {
        let mut tall = RgbImage::new(w, h + box_h);
        image::imageops::replace(&mut tall, &img, 0, 0);
        (tall, h)
    } else {
        draw_filled_rect_mut(
            &mut img,
            Rect::at(0, 0).of_size((box_w as u32 + 16).min(w), box_h.min(h)),
            Rgb([0, 0, 0]),
        );
        (img, 0)
    };
    for (i, l) in lines.iter().enumerate() {
        draw_text_mut(
            &mut img,
            Rgb([255, 255, 255]),
            8,
            top as i32 + 6 + i as i32 * line_h,
            PxScale::from(size),
            &font,
            l,
        );
    }
    img
}

/// Draw calibration marks: each tick centre (green when used by the fit, red when rejected),
/// the scale bar from end to end (yellow, with end marks), and the text lines.
pub fn render_marks(
    base: &RgbImage,
    ticks: &[((f64, f64), bool)],
    bar: Option<((f64, f64), (f64, f64))>,
    lines: &[String],
) -> RgbImage {
    let mut img = base.clone();
    let (w, h) = img.dimensions();
    let thick = (w.max(h) / 700).max(1) as i32;
    for &((x, y), used) in ticks {
        dot(
            &mut img,
            x,
            y,
            thick + 1,
            if used { ACCEPTED } else { REJECTED },
        );
    }
    if let Some((a, b)) = bar {
        thick_line(&mut img, a, b, thick, ELLIPSE);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy).max(1e-9);
        let (nx, ny) = (
            -dy / len * 8.0 * thick as f64,
            dx / len * 8.0 * thick as f64,
        );
        for p in [a, b] {
            thick_line(
                &mut img,
                (p.0 - nx, p.1 - ny),
                (p.0 + nx, p.1 + ny),
                thick,
                MAJOR,
            );
        }
    }
    draw_label(img, lines)
}

fn dot(img: &mut RgbImage, x: f64, y: f64, r: i32, c: Rgb<u8>) {
    let (w, h) = img.dimensions();
    let (cx, cy) = (x.round() as i32, y.round() as i32);
    for dy in -r..=r {
        for dx in -r..=r {
            let (px, py) = (cx + dx, cy + dy);
            if px >= 0 && py >= 0 && (px as u32) < w && (py as u32) < h {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
    }
}

fn thick_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), thick: i32, c: Rgb<u8>) {
    let half = thick / 2;
    for o in -half..=half {
        for (ox, oy) in [(o, 0), (0, o)] {
            draw_line_segment_mut(
                img,
                ((a.0 + ox as f64) as f32, (a.1 + oy as f64) as f32),
                ((b.0 + ox as f64) as f32, (b.1 + oy as f64) as f32),
                c,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ellipse::Ellipse;
    use crate::segment::{ClassifiedRimPoint, Polarity};

    /// A fit whose ellipse is centred at (100, 80) with one rejected rim point at (150, 100)
    /// and one accepted at (60, 120).
    fn example_fit() -> HoleFit {
        HoleFit {
            ellipse: Ellipse::new(100.0, 80.0, 50.0, 30.0, 0.3),
            fit_rms_px: 0.1,
            rim_coverage: 1.0,
            area_rim_px2: std::f64::consts::PI * 1500.0,
            irregularity_pct: 0.0,
            rim_evidence: 1.0,
            uncertainty: Default::default(),
            rival: None,
            cracks: Vec::new(),
            second_reading: None,
            flags: vec![],
            polarity: Polarity::Dark,
            rim: vec![
                ClassifiedRimPoint {
                    point: crate::segment::rim::RimPoint {
                        x: 150.0,
                        y: 100.0,
                        strength: 1.0,
                        inner: 0.0,
                        outer: 0.0,
                    },
                    accepted: false,
                },
                ClassifiedRimPoint {
                    point: crate::segment::rim::RimPoint {
                        x: 60.0,
                        y: 120.0,
                        strength: 1.0,
                        inner: 0.0,
                        outer: 0.0,
                    },
                    accepted: true,
                },
            ],
        }
    }

    #[test]
    fn overlay_draws_the_ellipse_points_and_text() {
        let base = RgbImage::from_pixel(640, 480, Rgb([90, 90, 90]));
        let fit = example_fit();
        let out = render(&base, Some(&fit), &["A = 1.234 mm²".into()]);
        assert_eq!(out.dimensions(), base.dimensions());
        assert_eq!(*out.get_pixel(150, 100), REJECTED);
        assert_eq!(*out.get_pixel(60, 120), ACCEPTED);
        // The ellipse is yellow beside the accepted point and magenta (extrapolated) opposite it.
        let t = fit.ellipse.parameter_of(60.0, 120.0);
        let (x, y) = fit.ellipse.point_at(t + 0.03);
        assert_eq!(*out.get_pixel(x.round() as u32, y.round() as u32), ELLIPSE);
        let (x, y) = fit.ellipse.point_at(t + std::f64::consts::PI);
        assert_eq!(*out.get_pixel(x.round() as u32, y.round() as u32), MISSING);
        let text_pixels = (0..40)
            .flat_map(|x| (0..20).map(move |y| (x, y)))
            .filter(|&(x, y)| out.get_pixel(x, y)[0] > 200)
            .count();
        assert!(text_pixels > 10, "the label is drawn");
    }

    #[test]
    fn a_small_frame_is_enlarged_by_whole_pixels_and_its_marks_follow() {
        assert_eq!(enlargement(640, 480), 1);
        assert_eq!(enlargement(2048, 399), 2);
        assert_eq!(enlargement(56, 58), 8);
        assert_eq!(enlargement(3, 3), MAX_ENLARGEMENT);
        let base = RgbImage::from_fn(200, 150, |x, _| Rgb([if x < 100 { 40 } else { 160 }; 3]));
        let out = render(&base, Some(&example_fit()), &["a".into()]);
        let k = enlargement(200, 150);
        assert_eq!(k, 3);
        assert_eq!(out.dimensions(), (600, 450));
        // Frame pixel (j, i) is the block k·j .. k·j + k − 1: the edge at x = 99.5 stays there.
        assert_eq!(out.get_pixel(3 * 99 + 2, 440)[0], 40);
        assert_eq!(out.get_pixel(3 * 100, 440)[0], 160);
        // The accepted point at (60, 120) is drawn at (3·60 + 1, 3·120 + 1).
        assert_eq!(*out.get_pixel(181, 361), ACCEPTED);
        assert_eq!(*out.get_pixel(451, 301), REJECTED);
    }

    #[test]
    fn a_long_text_goes_below_the_picture_instead_of_over_it() {
        let base = RgbImage::from_pixel(640, 400, Rgb([90, 90, 90]));
        let lines: Vec<String> = (0..10).map(|i| format!("line {i}")).collect();
        let out = render(&base, None, &lines);
        assert_eq!(out.width(), 640);
        assert!(out.height() > 400, "a band is added");
        // The picture is untouched top left, where a box would have been drawn.
        assert_eq!(*out.get_pixel(2, 2), Rgb([90, 90, 90]));
        let text = (400..out.height())
            .flat_map(|y| (0..80).map(move |x| (x, y)))
            .filter(|&(x, y)| out.get_pixel(x, y)[0] > 200)
            .count();
        assert!(text > 50, "the text is in the band");
    }
}
