//! Fit an ellipse to rim points traced by hand or by another program, with some of them wrong.
//!
//!     cargo run --example fit_points
//!
//! The direct fit (Fitzgibbon, Halir–Flusser) uses every point; the robust fit finds the
//! points that agree on one ellipse and fits those geometrically, so a hair across the rim
//! does not pull it.

use orifice::ellipse::{fit_direct, fit_robust, RobustOptions};
use orifice::Ellipse;

fn main() -> Result<(), orifice::ellipse::FitError> {
    let truth = Ellipse::new(640.0, 480.0, 300.0, 220.0, 0.4);
    let mut points: Vec<(f64, f64)> = (0..360)
        .map(|i| truth.point_at(std::f64::consts::TAU * f64::from(i) / 360.0))
        .collect();
    // A hair's edge: 40 points on a line through the rim.
    for (i, p) in points.iter_mut().take(40).enumerate() {
        *p = (400.0 + 3.0 * i as f64, 300.0 + 0.5 * i as f64);
    }
    let direct = fit_direct(&points)?;
    let robust = fit_robust(&points, &RobustOptions::default())?;
    println!("truth:  {}", describe(&truth));
    println!("direct: {}", describe(&direct));
    println!(
        "robust: {} ({} of {} points kept)",
        describe(&robust.fit.ellipse),
        robust.inliers.iter().filter(|&&k| k).count(),
        points.len()
    );
    Ok(())
}

fn describe(e: &Ellipse) -> String {
    format!(
        "centre ({:.2}, {:.2}) px, r1 {:.2} px, r2 {:.2} px, angle {:.2}°, area {:.0} px²",
        e.center_x_px,
        e.center_y_px,
        e.r1_px,
        e.r2_px,
        e.angle_deg(),
        e.area_px2()
    )
}
