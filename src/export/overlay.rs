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

/// Draw the fitted ellipse (yellow, magenta where no rim point supports it: extrapolated), accepted
/// (green) and rejected (red) rim points, the centre, the major (orange) and minor (blue)
/// semi-axes, a rival hole's ellipse (cyan), and the text lines top left.
pub fn render(base: &RgbImage, fit: Option<&HoleFit>, lines: &[String]) -> RgbImage {
    let mut img = base.clone();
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
    draw_label(&mut img, lines);
    img
}

/// Which of `n` equal steps of the ellipse's parameter have an accepted rim point within a
/// step of them.
fn supported_arcs(fit: &HoleFit, n: usize) -> Vec<bool> {
    let e = &fit.ellipse;
    let mut hit = vec![false; n];
    for p in fit.rim.iter().filter(|p| p.accepted) {
        let t = e.parameter_of(p.point.x, p.point.y);
        let bin = ((t / std::f64::consts::TAU * n as f64) as usize).min(n - 1);
        hit[bin] = true;
    }
    (0..n)
        .map(|i| hit[(i + n - 1) % n] || hit[i] || hit[(i + 1) % n])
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

/// The text lines in a black box, top left.
fn draw_label(img: &mut RgbImage, lines: &[String]) {
    let (w, h) = img.dimensions();
    let size = (h as f32 / 40.0).clamp(12.0, 40.0);
    let font = font();
    let line_h = (size * 1.2) as i32;
    let box_w = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f32 * size * 0.62;
    if !lines.is_empty() {
        draw_filled_rect_mut(
            img,
            Rect::at(0, 0).of_size(
                (box_w as u32 + 16).min(w),
                ((line_h * lines.len() as i32) as u32 + 12).min(h),
            ),
            Rgb([0, 0, 0]),
        );
    }
    for (i, l) in lines.iter().enumerate() {
        draw_text_mut(
            img,
            Rgb([255, 255, 255]),
            8,
            6 + i as i32 * line_h,
            PxScale::from(size),
            &font,
            l,
        );
    }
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
    draw_label(&mut img, lines);
    img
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

    #[test]
    fn overlay_draws_the_ellipse_points_and_text() {
        let base = RgbImage::from_pixel(200, 150, Rgb([90, 90, 90]));
        let fit = HoleFit {
            ellipse: Ellipse::new(100.0, 80.0, 50.0, 30.0, 0.3),
            fit_rms_px: 0.1,
            rim_coverage: 1.0,
            area_rim_px2: std::f64::consts::PI * 1500.0,
            irregularity_pct: 0.0,
            rim_evidence: 1.0,
            uncertainty: Default::default(),
            rival: None,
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
        };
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
}
