//! Measure the hole in one photo, as a lab notebook would call the library.
//!
//!     cargo run --release --example measure_photo -- samples/standard/v004/hole_0000.jpg 300
//!
//! The arguments are the photo and its scale in px/mm (from `orifice calibrate`). Without a
//! photo, a synthetic frame with a known hole is made and measured instead, so the program
//! shows both the answer and the truth.

use orifice::batch::{measure_image, MeasureConfig};
use orifice::calibrate::Scale;
use orifice::image_io::{decode_grey, MAX_PIXELS};
use orifice::synth::{render_jpeg, SynthOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (name, bytes, px_per_mm) = match args.as_slice() {
        [path, scale, ..] => (path.clone(), std::fs::read(path)?, scale.parse::<f64>()?),
        _ => {
            let (jpeg, truth) = render_jpeg(7, 0, &SynthOptions::default());
            println!(
                "synthetic frame: true r1 {:.4} mm, r2 {:.4} mm, area {:.4} mm²",
                truth.r1_mm, truth.r2_mm, truth.area_mm2
            );
            ("synthetic.jpg".to_string(), jpeg, truth.px_per_mm)
        }
    };
    let grey = decode_grey(&bytes, MAX_PIXELS)?;
    let (row, _fit) = measure_image(
        &grey,
        &name,
        None,
        Some(Scale::exact(px_per_mm)),
        &MeasureConfig::default(),
    );
    // A row that is not `ok` says why in its message; its numbers are not to be used as if it
    // were.
    println!("{name}: status {}", row.status);
    match (row.r1_mm, row.r2_mm, row.area_mm2, row.area_se_mm2) {
        (Some(r1), Some(r2), Some(area), se) => println!(
            "measured: r1 {r1:.4} mm, r2 {r2:.4} mm, area {area:.4} mm² (SE {})",
            se.map_or("unknown".to_string(), |s| format!("{s:.4} mm²"))
        ),
        _ => println!("no measurement: {}", row.message),
    }
    Ok(())
}
