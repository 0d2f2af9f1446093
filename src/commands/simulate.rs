//! `orifice simulate`: the needle–tissue model's predictions per insertion velocity.

use crate::export::{self, WriteError};
use crate::simulate::{self, model::Model, Simulation};
use std::path::{Path, PathBuf};

/// Typed options of `orifice simulate`.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    /// The model file (TOML).
    pub model: PathBuf,
    /// Commanded insertion velocities (mm/s).
    pub velocities_mm_s: Vec<f64>,
    /// Final depth below the tissue surface (mm).
    pub depth_mm: f64,
    /// Write one CSV of the force curves per velocity into this folder.
    pub curves: Option<PathBuf>,
    /// Draw the paper's Figs. 7 and 8 into this SVG or PNG.
    pub plot: Option<PathBuf>,
}

/// A failure of `orifice simulate`.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The model file is unusable (the message names the key).
    #[error(transparent)]
    Model(#[from] simulate::model::ModelError),
    /// A simulation failed.
    #[error("at {velocity_mm_s} mm/s: {source}")]
    Simulation {
        /// The velocity.
        velocity_mm_s: f64,
        /// Why.
        #[source]
        source: simulate::SimError,
    },
    /// A curve file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The figures could not be drawn.
    #[error("{path}: {message}")]
    Plot {
        /// The plot file.
        path: String,
        /// Why.
        message: String,
    },
}

/// Run the model at every velocity; writes the curves when asked.
pub fn run(opts: &SimulateOptions) -> Result<(Model, Vec<Simulation>), SimulateError> {
    let model = Model::load(&opts.model)?;
    let mut sims = Vec::with_capacity(opts.velocities_mm_s.len());
    for &v in &opts.velocities_mm_s {
        let sim = simulate::simulate(&model, v, opts.depth_mm).map_err(|source| {
            SimulateError::Simulation {
                velocity_mm_s: v,
                source,
            }
        })?;
        if let Some(dir) = &opts.curves {
            let text = sim.curves.to_csv_string();
            export::write_atomic(&curve_path(dir, v), |w| w.write_all(text.as_bytes()))?;
        }
        sims.push(sim);
    }
    if let Some(p) = &opts.plot {
        write_figures(&model, opts.depth_mm, p)?;
    }
    Ok((model, sims))
}

/// The paper's two figures side by side: the deformation-phase force against displacement at
/// 1, 10 and 100 mm/s with the rupture points (Fig. 7), and the force through deformation,
/// rupture and insertion at 10 and 100 mm/s (Fig. 8).
pub fn write_figures(model: &Model, depth_mm: f64, path: &Path) -> Result<(), SimulateError> {
    use crate::export::plot::{line_panels, LinePanel, PlotFormat, PlotOptions, Series};
    use crate::simulate::Phase;
    let bad = |message: String| SimulateError::Plot {
        path: path.display().to_string(),
        message,
    };
    let format = PlotFormat::for_path(path).map_err(|e| bad(e.to_string()))?;
    let run = |v: f64| {
        simulate::simulate(model, v, depth_mm).map_err(|source| SimulateError::Simulation {
            velocity_mm_s: v,
            source,
        })
    };
    let curve = |sim: &Simulation, keep: &dyn Fn(Phase) -> bool| -> Vec<(f64, f64)> {
        let c = &sim.curves;
        (0..c.len())
            .filter(|&i| c.x_mm[i] >= 0.0 && keep(c.phase[i]))
            .map(|i| (c.x_mm[i], c.force_n[i]))
            .collect()
    };
    let mut deformation = Vec::new();
    for v in [1.0, 10.0, 100.0] {
        let sim = run(v)?;
        deformation.push(Series {
            label: format!("{v} mm/s"),
            points: curve(&sim, &|p| p == Phase::Deformation),
            marks: sim
                .rupture
                .iter()
                .map(|r| (r.depth_mm, r.force_n))
                .collect(),
        });
    }
    let mut through = Vec::new();
    for v in [10.0, 100.0] {
        let sim = run(v)?;
        through.push(Series {
            label: format!("{v} mm/s"),
            points: curve(&sim, &|_| true),
            marks: sim
                .rupture
                .iter()
                .map(|r| (r.depth_mm, r.force_n))
                .collect(),
        });
    }
    let panels = [
        LinePanel {
            title: "Deformation phase, rupture marked (Fig. 7)".into(),
            x_label: "needle displacement (mm)".into(),
            y_label: "force (N)".into(),
            series: deformation,
        },
        LinePanel {
            title: "Deformation, rupture, insertion (Fig. 8)".into(),
            x_label: "needle displacement (mm)".into(),
            y_label: "force (N)".into(),
            series: through,
        },
    ];
    let bytes = line_panels(
        &panels,
        &PlotOptions {
            format,
            size: (1400, 560),
            ..Default::default()
        },
    )
    .map_err(|e| bad(e.to_string()))?;
    export::write_atomic(path, |w| w.write_all(&bytes))?;
    Ok(())
}

/// `<dir>/v<velocity>.csv`, e.g. `curves/v40.csv`.
pub fn curve_path(dir: &Path, velocity_mm_s: f64) -> PathBuf {
    dir.join(format!("v{velocity_mm_s}.csv"))
}

/// The predictions as an aligned text table.
pub fn to_text(model: &Model, sims: &[Simulation]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "model: {}", model.name);
    let _ = writeln!(
        s,
        "{:>14} {:>17} {:>16} {:>15} {:>19} {:>25} {:>14}",
        "velocity_mm_s",
        "rupture_depth_mm",
        "rupture_force_n",
        "rupture_time_s",
        "work_to_rupture_mj",
        "saturation_velocity_mm_s",
        "final_force_n"
    );
    let cell = |v: Option<f64>, w: usize, d: usize| match v {
        Some(x) => format!("{x:>w$.d$}"),
        None => format!("{:>w$}", "none"),
    };
    for sim in sims {
        let r = sim.summary();
        let _ = writeln!(
            s,
            "{:>14} {} {} {} {} {} {:>14.4}",
            r.velocity_mm_s,
            cell(r.rupture_depth_mm, 17, 4),
            cell(r.rupture_force_n, 16, 4),
            cell(r.rupture_time_s, 15, 4),
            cell(r.work_to_rupture_mj, 19, 4),
            cell(r.saturation_velocity_mm_s, 25, 2),
            r.final_force_n
        );
    }
    if let Some(depth) = sims.first().map(|s| s.depth_mm) {
        let _ = writeln!(s, "(final depth {depth} mm; `none`: no rupture before it)");
    }
    s
}
