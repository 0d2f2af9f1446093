//! The needle–tissue model at the paper's four insertion velocities: where the tissue ruptures
//! and with what force.
//!
//!     cargo run --release --example velocity_sweep [-- models/bevel-pig.toml]

use orifice::simulate::{model::Model, simulate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/models/bevel-pig.toml").into());
    let model = Model::load(&path)?;
    println!("velocity (mm/s)  rupture depth (mm)  rupture force (N)");
    for velocity_mm_s in [4.0, 40.0, 80.0, 100.0] {
        let run = simulate(&model, velocity_mm_s, 20.0)?;
        match run.rupture {
            Some(r) => println!(
                "{velocity_mm_s:>15.0}  {:>18.3}  {:>17.3}",
                r.depth_mm, r.force_n
            ),
            None => println!("{velocity_mm_s:>15.0}  no rupture within 20 mm"),
        }
    }
    Ok(())
}
