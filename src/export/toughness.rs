//! `orifice toughness` exporters: the formats of `orifice table` (Markdown, LaTeX, CSV, JSON)
//! for a [`ToughnessResult`].
//!
//! Markdown and LaTeX round to `decimals` places, give the fracture work in mJ (as
//! `fracture-work` prints it) and leave undefined cells empty; the notes follow the table (as
//! LaTeX comments). CSV and JSON carry full precision in SI units (`fracture_work_j`, J) with
//! empty cells / `null` for undefined values; the notes are in the JSON and on standard error.

use std::fmt::Write as _;

use super::table::{csv_rows, fixed, latex_escape, markdown_grid, opt, velocity};
use crate::commands::toughness::{ToughnessResult, ToughnessRow};

/// The Markdown headers, in order.
const HEADER: [&str; 10] = [
    "v (mm/s)",
    "n",
    "cracked",
    "a (mm)",
    "SD a (mm)",
    "SE a (mm)",
    "W (mJ)",
    "l (mm)",
    "J_ic (J/m²)",
    "SE J_ic (J/m²)",
];

/// The CSV columns, in order (the field order of [`ToughnessRow`]).
pub const COLUMNS: [&str; 14] = [
    "velocity_mm_s",
    "n",
    "n_cracked",
    "crack_length_mean_mm",
    "crack_length_sd_mm",
    "crack_length_se_mm",
    "fracture_work_j",
    "depth_from_mm",
    "depth_to_mm",
    "depth_mm",
    "toughness_j_m2",
    "toughness_se_j_m2",
    "first",
    "second",
];

/// How J_ic was computed, in one sentence under the table.
const EQUATION: &str = "J_ic = W / (a·l), from the paper's equation 5, δW_r = J_ic·a·δl: W = \
                        ∫(P − P′) dl over the insertion depth l, a the mean crack length per \
                        frame; SE from the spread of a alone.";

fn cells(g: &ToughnessRow, decimals: usize) -> Vec<String> {
    vec![
        velocity(Some(g.velocity_mm_s)),
        g.n.to_string(),
        g.n_cracked.to_string(),
        opt(g.crack_length_mean_mm, decimals),
        opt(g.crack_length_sd_mm, decimals),
        opt(g.crack_length_se_mm, decimals),
        fixed(g.fracture_work_j * 1e3, decimals),
        fixed(g.depth_mm, decimals),
        opt(g.toughness_j_m2, decimals),
        opt(g.toughness_se_j_m2, decimals),
    ]
}

/// The table in GitHub-flavoured Markdown, then the equation and the notes.
pub fn markdown(t: &ToughnessResult, decimals: usize) -> String {
    let rows: Vec<Vec<String>> = t.groups.iter().map(|g| cells(g, decimals)).collect();
    let mut out = markdown_grid(&HEADER, &rows);
    out.push('\n');
    out += EQUATION;
    out.push('\n');
    for n in &t.notes {
        let _ = write!(out, "\nNote: {n}.\n");
    }
    out
}

/// The table as a booktabs LaTeX `tabular`, the equation and the notes as comments.
pub fn latex(t: &ToughnessResult, decimals: usize) -> String {
    let mut out = String::new();
    out += "\\begin{tabular}{rrrrrrrrrr}\n\\toprule\n";
    out += "$v$ (mm/s) & $n$ & cracked & $a$ (mm) & SD $a$ (mm) & SE $a$ (mm) & $W$ (mJ) \
            & $l$ (mm) & $J_{Ic}$ (J/m$^2$) & SE $J_{Ic}$ (J/m$^2$) \\\\\n";
    out += "\\midrule\n";
    for g in &t.groups {
        out += &cells(g, decimals).join(" & ");
        out += " \\\\\n";
    }
    out += "\\bottomrule\n\\end{tabular}\n";
    let _ = writeln!(out, "% {}", latex_escape(EQUATION));
    for n in &t.notes {
        let _ = writeln!(out, "% Note: {}", latex_escape(n));
    }
    out
}

/// One line per velocity, full precision, SI units; undefined values are empty cells.
pub fn csv(t: &ToughnessResult) -> String {
    csv_rows(&t.groups, &COLUMNS)
}

/// Pretty-printed JSON `{"groups": [...], "notes": [...], "curves": ..., "measurements": ...,
/// "depth_mm_override": ..., "inputs": [{"path": ..., "sha256": ...}], "version": ...}`,
/// newline-terminated.
pub fn json(t: &ToughnessResult) -> String {
    let mut s = serde_json::to_string_pretty(t).expect("ToughnessResult serialises");
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result() -> ToughnessResult {
        let row = |v: f64, a: Option<f64>, j: Option<f64>| ToughnessRow {
            velocity_mm_s: v,
            n: 4,
            n_cracked: 3,
            crack_length_mean_mm: a,
            crack_length_sd_mm: a.map(|_| 0.5),
            crack_length_se_mm: a.map(|_| 0.25),
            fracture_work_j: 0.02,
            depth_from_mm: 0.0,
            depth_to_mm: 20.0,
            depth_mm: 20.0,
            toughness_j_m2: j,
            toughness_se_j_m2: j.map(|j| j / 6.0),
            first: format!("v{v}_p.csv"),
            second: format!("v{v}_p2.csv"),
        };
        ToughnessResult {
            groups: vec![
                row(4.0, Some(1.5), Some(2000.0 / 3.0)),
                row(40.0, Some(0.0), None),
            ],
            notes: vec![
                "40 mm/s: no crack in any of its 4 frame(s) in m.csv (a = 0): J_ic is undefined"
                    .into(),
            ],
            curves: "curves.csv".into(),
            measurements: "m.csv".into(),
            depth_mm_override: None,
            inputs: vec![],
            version: "test".into(),
        }
    }

    #[test]
    fn every_format_has_the_rows_and_leaves_undefined_cells_empty() {
        let t = result();
        let md = markdown(&t, 3);
        let row: Vec<&str> = md
            .lines()
            .nth(2)
            .unwrap()
            .split('|')
            .map(str::trim)
            .collect();
        assert_eq!(
            &row[1..11],
            ["4", "4", "3", "1.500", "0.500", "0.250", "20.000", "20.000", "666.667", "111.111"]
        );
        let row: Vec<&str> = md
            .lines()
            .nth(3)
            .unwrap()
            .split('|')
            .map(str::trim)
            .collect();
        assert_eq!(&row[9..11], ["", ""], "{md}");
        assert!(md.contains("Note: 40 mm/s: no crack"), "{md}");
        let csv = csv(&t);
        assert_eq!(csv.lines().next().unwrap(), COLUMNS.join(","));
        assert_eq!(
            csv.lines().nth(2).unwrap(),
            "40.0,4,3,0.0,0.5,0.25,0.02,0.0,20.0,20.0,,,v40_p.csv,v40_p2.csv"
        );
        let v: serde_json::Value = serde_json::from_str(&json(&t)).unwrap();
        assert!(v["groups"][1]["toughness_j_m2"].is_null());
        assert_eq!(v["groups"][0]["fracture_work_j"], 0.02);
        assert_eq!(v["notes"].as_array().unwrap().len(), 1);
        let tex = latex(&t, 2);
        assert!(
            tex.contains("4 & 4 & 3 & 1.50 & 0.50 & 0.25 & 20.00 & 20.00 & 666.67 & 111.11 \\\\"),
            "{tex}"
        );
        assert!(tex.contains("% Note: 40 mm/s"), "{tex}");
        assert!(tex.contains("% J\\_ic = W / (a·l)"), "{tex}");
    }
}
