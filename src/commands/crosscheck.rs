//! `orifice crosscheck`: do the measured hole areas move with velocity the way the needle–tissue
//! model says? MIPC (ii): the higher the insertion velocity, the smaller the tissue deformation,
//! the rupture force and the hole.

use crate::simulate::{self, model::Model};
use crate::stats::{self, GroupStats};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One velocity: what was measured beside what the model predicts.
#[derive(Debug, Clone, Serialize)]
pub struct CrossGroup {
    /// Insertion velocity (mm/s).
    pub velocity_mm_s: f64,
    /// Holes measured.
    pub n: usize,
    /// Mean area A_a (mm²).
    pub area_mean_mm2: f64,
    /// 95 % interval of the mean (mm²), when n > 1.
    pub ci95_low_mm2: Option<f64>,
    /// Upper end of the interval.
    pub ci95_high_mm2: Option<f64>,
    /// Predicted rupture depth (mm).
    pub rupture_depth_mm: Option<f64>,
    /// Predicted rupture force (N).
    pub rupture_force_n: Option<f64>,
    /// Predicted work to rupture (mJ).
    pub work_to_rupture_mj: Option<f64>,
}

/// Agreement between the measured A_a and one prediction.
#[derive(Debug, Clone, Serialize)]
pub struct Agreement {
    /// The prediction compared.
    pub prediction: &'static str,
    /// Kendall's τ-b between measured A_a and the prediction over the velocities.
    pub kendall_tau: f64,
    /// Relative change from the slowest to the fastest velocity, predicted (%).
    pub predicted_change_pct: f64,
}

/// The cross-check (`--json` prints it).
#[derive(Debug, Clone, Serialize)]
pub struct Crosscheck {
    /// `consistent` or `inconsistent` with MIPC (ii).
    pub verdict: &'static str,
    /// Why, in words.
    pub reasons: Vec<String>,
    /// Per velocity.
    pub groups: Vec<CrossGroup>,
    /// Per prediction.
    pub agreement: Vec<Agreement>,
    /// Least-squares κ of A ≈ κ·W (mm² per mJ), through the origin.
    pub kappa_mm2_per_mj: Option<f64>,
    /// R² of that fit.
    pub kappa_r2: Option<f64>,
    /// Measured relative change of A_a from the slowest to the fastest velocity (%).
    pub measured_change_pct: f64,
    /// Kendall's τ-b between velocity and measured A_a.
    pub velocity_area_tau: f64,
}

/// Kendall's τ-b (Kendall 1945; ties in either variable corrected).
pub fn kendall_tau_b(x: &[f64], y: &[f64]) -> f64 {
    let (mut concordant, mut discordant, mut tie_x, mut tie_y) = (0f64, 0f64, 0f64, 0f64);
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let dx = (x[i] - x[j]).signum() * ((x[i] - x[j]) != 0.0) as i32 as f64;
            let dy = (y[i] - y[j]).signum() * ((y[i] - y[j]) != 0.0) as i32 as f64;
            match (dx == 0.0, dy == 0.0) {
                (true, true) => {}
                (true, false) => tie_x += 1.0,
                (false, true) => tie_y += 1.0,
                _ if dx == dy => concordant += 1.0,
                _ => discordant += 1.0,
            }
        }
    }
    let denom = ((concordant + discordant + tie_x) * (concordant + discordant + tie_y)).sqrt();
    if denom == 0.0 {
        0.0
    } else {
        (concordant - discordant) / denom
    }
}

/// Why the measured groups could not be read; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum GroupsError {
    /// The table.json cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a table.json.
    #[error("{}: not a table.json: {source}", path.display())]
    NotTableJson {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// A group of a table.json that the model cannot be compared with.
    #[error(
        "{}: group {group} needs a positive velocity_mm_s, n ≥ 1 and an area_mean_mm2 ≥ 0, \
         got {velocity_mm_s:?} mm/s, n = {n}, {area_mean_mm2} mm²",
        path.display()
    )]
    BadGroup {
        /// The file.
        path: PathBuf,
        /// The group, counted from 1.
        group: usize,
        /// Its velocity (mm/s).
        velocity_mm_s: Option<f64>,
        /// Its number of holes.
        n: usize,
        /// Its mean area (mm²).
        area_mean_mm2: f64,
    },
    /// The measurements.csv does not read (the message names the file).
    #[error(transparent)]
    Measurements(#[from] super::table::TableError),
    /// Fewer than two velocities have measured areas.
    #[error("{}: needs measured areas at two velocities or more, found {found}", path.display())]
    TooFewVelocities {
        /// The file.
        path: PathBuf,
        /// How many velocities it has.
        found: usize,
    },
}

/// Read the measured groups from a measurements.csv or a table.json.
pub fn read_groups(path: &Path) -> Result<Vec<GroupStats>, GroupsError> {
    let is_json = path.extension().and_then(|e| e.to_str()) == Some("json");
    let groups = if is_json {
        #[derive(serde::Deserialize)]
        struct TableJson {
            groups: Vec<GroupStats>,
        }
        let text = std::fs::read_to_string(path).map_err(|source| GroupsError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let groups = serde_json::from_str::<TableJson>(&text)
            .map_err(|source| GroupsError::NotTableJson {
                path: path.to_path_buf(),
                source,
            })?
            .groups;
        // The checks `table::read_for_table` makes on rows, made on the groups of a file that
        // may have been edited by hand: the model is simulated at each velocity and compared
        // with each mean area.
        for (i, g) in groups.iter().enumerate() {
            let velocity_ok = g.velocity_mm_s.is_none_or(|v| v.is_finite() && v > 0.0);
            let area_ok = g.area_mean_mm2.is_finite() && g.area_mean_mm2 >= 0.0;
            if !(velocity_ok && area_ok && g.n > 0) {
                return Err(GroupsError::BadGroup {
                    path: path.to_path_buf(),
                    group: i + 1,
                    velocity_mm_s: g.velocity_mm_s,
                    n: g.n,
                    area_mean_mm2: g.area_mean_mm2,
                });
            }
        }
        groups
    } else {
        let rows = super::table::read_for_table(path)?;
        stats::table(&rows, 0.05, stats::ReviewRows::Exclude).groups
    };
    let groups: Vec<GroupStats> = groups
        .into_iter()
        .filter(|g| g.velocity_mm_s.is_some())
        .collect();
    if groups.len() < 2 {
        return Err(GroupsError::TooFewVelocities {
            path: path.to_path_buf(),
            found: groups.len(),
        });
    }
    Ok(groups)
}

/// Simulate the model at each measured velocity and compare.
pub fn crosscheck(
    groups: &[GroupStats],
    model: &Model,
    depth_mm: f64,
) -> Result<Crosscheck, simulate::SimError> {
    let out = predicted_groups(groups, model, depth_mm)?;
    let area: Vec<f64> = out.iter().map(|g| g.area_mean_mm2).collect();
    let vel: Vec<f64> = out.iter().map(|g| g.velocity_mm_s).collect();
    let measured_change_pct = change_pct(&area);
    let velocity_area_tau = kendall_tau_b(&vel, &area);
    let mut reasons = Vec::new();
    let agreement = agreements(&out, &area, depth_mm, &mut reasons);
    let (kappa_mm2_per_mj, kappa_r2) = kappa_fit(&out, &area);
    // MIPC (ii) as a cross-check: the measured areas must fall with velocity, and must rank
    // with the predicted tissue deformation (the rupture depth), the quantity the model ties
    // most directly to the size of the hole.
    let areas_fall = velocity_area_tau < 0.0 && measured_change_pct < 0.0;
    reasons.push(format!(
        "measured A_a {} with velocity (Kendall τ {velocity_area_tau:+.2}, {measured_change_pct:+.1} % from {} to {} mm/s)",
        if areas_fall { "falls" } else { "does not fall" },
        vel[0],
        vel[vel.len() - 1]
    ));
    let depth_agrees = agreement
        .iter()
        .find(|a| a.prediction == "rupture_depth_mm")
        .map(|a| {
            reasons.push(format!(
                "predicted rupture depth changes {:+.1} % over the same range; it ranks with A_a at Kendall τ {:+.2}",
                a.predicted_change_pct, a.kendall_tau
            ));
            a.kendall_tau > 0.0 && a.predicted_change_pct < 0.0
        })
        .unwrap_or(false);
    if let Some(a) = agreement.iter().find(|a| a.prediction == "rupture_force_n") {
        reasons.push(format!(
            "predicted rupture force changes {:+.1} % (Kendall τ with A_a {:+.2}){}",
            a.predicted_change_pct,
            a.kendall_tau,
            if a.kendall_tau <= 0.0 {
                ": the model's force does not follow the areas"
            } else {
                ""
            }
        ));
    }
    let verdict = if areas_fall && depth_agrees {
        "consistent"
    } else {
        "inconsistent"
    };
    Ok(Crosscheck {
        verdict,
        reasons,
        groups: out,
        agreement,
        kappa_mm2_per_mj,
        kappa_r2,
        measured_change_pct,
        velocity_area_tau,
    })
}

/// Relative change from the first to the last value (%).
fn change_pct(v: &[f64]) -> f64 {
    100.0 * (v[v.len() - 1] - v[0]) / v[0]
}

/// Each measured group beside the model's prediction at its velocity, slowest first.
fn predicted_groups(
    groups: &[GroupStats],
    model: &Model,
    depth_mm: f64,
) -> Result<Vec<CrossGroup>, simulate::SimError> {
    let mut out = Vec::new();
    for g in groups {
        let v = g.velocity_mm_s.expect("groups have velocities");
        let s = simulate::simulate(model, v, depth_mm)?.summary();
        out.push(CrossGroup {
            velocity_mm_s: v,
            n: g.n,
            area_mean_mm2: g.area_mean_mm2,
            ci95_low_mm2: g.ci95_low_mm2,
            ci95_high_mm2: g.ci95_high_mm2,
            rupture_depth_mm: s.rupture_depth_mm,
            rupture_force_n: s.rupture_force_n,
            work_to_rupture_mj: s.work_to_rupture_mj,
        });
    }
    out.sort_by(|a, b| a.velocity_mm_s.total_cmp(&b.velocity_mm_s));
    Ok(out)
}

/// How each prediction ranks with the measured areas `area`; a prediction missing at some
/// velocity (no rupture before `depth_mm`) is left out, with a reason.
fn agreements(
    out: &[CrossGroup],
    area: &[f64],
    depth_mm: f64,
    reasons: &mut Vec<String>,
) -> Vec<Agreement> {
    let series: [(&'static str, Vec<Option<f64>>); 3] = [
        (
            "rupture_depth_mm",
            out.iter().map(|g| g.rupture_depth_mm).collect(),
        ),
        (
            "rupture_force_n",
            out.iter().map(|g| g.rupture_force_n).collect(),
        ),
        (
            "work_to_rupture_mj",
            out.iter().map(|g| g.work_to_rupture_mj).collect(),
        ),
    ];
    let mut agreement = Vec::new();
    for (name, values) in &series {
        let Some(values): Option<Vec<f64>> = values.iter().copied().collect() else {
            reasons.push(format!(
                "no rupture before {depth_mm} mm at some velocity: {name} is not compared"
            ));
            continue;
        };
        agreement.push(Agreement {
            prediction: name,
            kendall_tau: kendall_tau_b(area, &values),
            predicted_change_pct: change_pct(&values),
        });
    }
    agreement
}

/// κ (mm² per mJ) of A ≈ κ·W through the origin, by least squares, and its R²; none without a
/// work to rupture at every velocity.
fn kappa_fit(out: &[CrossGroup], area: &[f64]) -> (Option<f64>, Option<f64>) {
    let work: Option<Vec<f64>> = out.iter().map(|g| g.work_to_rupture_mj).collect();
    match work {
        Some(w) if w.iter().any(|&x| x != 0.0) => {
            let kappa = w.iter().zip(area).map(|(w, a)| w * a).sum::<f64>()
                / w.iter().map(|w| w * w).sum::<f64>();
            let mean = area.iter().sum::<f64>() / area.len() as f64;
            let ss_tot: f64 = area.iter().map(|a| (a - mean).powi(2)).sum();
            let ss_res: f64 = area
                .iter()
                .zip(&w)
                .map(|(a, w)| (a - kappa * w).powi(2))
                .sum();
            (Some(kappa), (ss_tot > 0.0).then(|| 1.0 - ss_res / ss_tot))
        }
        _ => (None, None),
    }
}

impl Crosscheck {
    /// Readable report.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:>14} {:>4} {:>14} {:>19} {:>17} {:>16} {:>19}",
            "velocity_mm_s",
            "n",
            "A_a_mm2",
            "ci95_mm2",
            "rupture_depth_mm",
            "rupture_force_n",
            "work_to_rupture_mj"
        );
        let opt = |v: Option<f64>| v.map_or("none".to_string(), |x| format!("{x:.4}"));
        for g in &self.groups {
            let ci = match (g.ci95_low_mm2, g.ci95_high_mm2) {
                (Some(a), Some(b)) => format!("{a:.3}–{b:.3}"),
                _ => "".into(),
            };
            let _ = writeln!(
                s,
                "{:>14} {:>4} {:>14.4} {:>19} {:>17} {:>16} {:>19}",
                g.velocity_mm_s,
                g.n,
                g.area_mean_mm2,
                ci,
                opt(g.rupture_depth_mm),
                opt(g.rupture_force_n),
                opt(g.work_to_rupture_mj)
            );
        }
        if let (Some(k), r2) = (self.kappa_mm2_per_mj, self.kappa_r2) {
            let _ = writeln!(
                s,
                "A ≈ κ·W: κ = {k:.4} mm²/mJ, R² = {}",
                r2.map_or("undefined".into(), |r| format!("{r:.3}"))
            );
        }
        let _ = writeln!(s, "verdict: {} with MIPC (ii)", self.verdict);
        for r in &self.reasons {
            let _ = writeln!(s, "  - {r}");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_json_group_with_a_negative_velocity_is_an_error() {
        // The input tests/fuzz.rs (measurements_and_json_for_crosscheck) found: it was read.
        let group = |v: i32| {
            format!(
                "{{\"velocity_mm_s\": {v}, \"n\": 1, \"area_max_mm2\": 1, \"area_min_mm2\": 1, \
                 \"area_mean_mm2\": 1, \"area_median_mm2\": 1, \"r1_mean_mm\": 1, \"r2_mean_mm\": 1}}"
            )
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("table.json");
        std::fs::write(&p, format!("{{\"groups\": [{}, {}]}}", group(1), group(-1))).unwrap();
        let err = read_groups(&p).unwrap_err();
        assert!(
            matches!(err, GroupsError::BadGroup { group: 2, velocity_mm_s: Some(v), .. } if v == -1.0),
            "{err}"
        );
        assert!(
            err.to_string()
                .contains("table.json: group 2 needs a positive velocity_mm_s"),
            "{err}"
        );
        std::fs::write(&p, format!("{{\"groups\": [{}, {}]}}", group(1), group(2))).unwrap();
        assert_eq!(read_groups(&p).unwrap().len(), 2);
    }

    #[test]
    fn kendall_tau_b_against_known_values() {
        assert_eq!(
            kendall_tau_b(&[1.0, 2.0, 3.0, 4.0], &[1.0, 2.0, 3.0, 4.0]),
            1.0
        );
        assert_eq!(
            kendall_tau_b(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]),
            -1.0
        );
        // scipy.stats.kendalltau([1,2,3,4,5], [3,1,2,5,4]) = 0.4 (tau-b, no ties).
        assert!(
            (kendall_tau_b(&[1.0, 2.0, 3.0, 4.0, 5.0], &[3.0, 1.0, 2.0, 5.0, 4.0]) - 0.4).abs()
                < 1e-12
        );
        // With ties: scipy.stats.kendalltau([1,2,2,3], [1,2,3,3]) = 0.8.
        assert!((kendall_tau_b(&[1.0, 2.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 3.0]) - 0.8).abs() < 1e-12);
    }
}
