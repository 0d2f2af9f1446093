//! `orifice table` exporters: Markdown, LaTeX (booktabs), CSV and JSON renderings of a
//! [`TableResult`].
//!
//! Markdown and LaTeX round to `decimals` places and leave undefined cells (SD, SE and CI of a
//! group of one; the crack columns of a group whose rows have none) empty; CSV and JSON carry
//! full precision (shortest round-trip `f64`) with empty cells / `null` for the same.

use std::fmt::Write as _;

use crate::stats::{GroupStats, TableResult, Trend};

/// Velocity as written in the tables: the shortest exact decimal ("4", "2.5"), or `unknown`.
pub(crate) fn velocity(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{v}"),
        None => "unknown".to_string(),
    }
}

/// `x` with `decimals` places, never "-0.000".
pub(crate) fn fixed(x: f64, decimals: usize) -> String {
    // Avoid "-0.000" for values that round to zero.
    let s = format!("{x:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// [`fixed`], or an empty cell for an undefined value.
pub(crate) fn opt(x: Option<f64>, decimals: usize) -> String {
    x.map(|x| fixed(x, decimals)).unwrap_or_default()
}

fn ci(g: &GroupStats, decimals: usize, sep: &str) -> String {
    match (g.ci95_low_mm2, g.ci95_high_mm2) {
        (Some(lo), Some(hi)) => format!("{}{sep}{}", fixed(lo, decimals), fixed(hi, decimals)),
        _ => String::new(),
    }
}

/// A p-value for prose: four decimals, or "< 0.0001".
fn p_value(p: f64) -> String {
    if p < 0.0001 {
        "p < 0.0001".to_string()
    } else {
        format!("p = {p:.4}")
    }
}

/// A signed number with a typographic minus.
fn signed(x: f64, decimals: usize) -> String {
    fixed(x, decimals).replace('-', "\u{2212}")
}

fn pairs(wrong: &[(f64, f64)]) -> String {
    let v: Vec<String> = wrong
        .iter()
        .map(|(a, b)| format!("{a} to {b} mm/s"))
        .collect();
    match v.len() {
        0 => String::new(),
        1 => v[0].clone(),
        _ => format!("{} and {}", v[..v.len() - 1].join(", "), v[v.len() - 1]),
    }
}

/// The trend verdict in one sentence.
pub fn verdict(t: &TableResult) -> String {
    let Some(tr) = &t.trend else {
        let why = t
            .notes
            .iter()
            .find_map(|n| n.strip_prefix("no trend can be tested: "))
            .unwrap_or("fewer than two velocity groups");
        return format!("No trend can be tested: {why}.");
    };
    let stats = stats_clause(tr);
    let exceptions = if tr.wrong_order.is_empty() {
        String::new()
    } else {
        format!(
            ", although the mean area increases from {}",
            pairs(&tr.wrong_order)
        )
    };
    if tr.decreasing {
        format!("Area decreases with velocity ({stats}){exceptions}.")
    } else {
        format!(
            "No significant decrease of area with velocity at α = {} ({stats}){exceptions}.",
            tr.alpha
        )
    }
}

/// The trend verdict on the crack span in one sentence, when some counted hole has a crack
/// span (rows from before crack detection or `--no-cracks` have none, and get no sentence).
pub fn crack_span_verdict(t: &TableResult) -> Option<String> {
    let Some(tr) = &t.crack_span_trend else {
        return t
            .notes
            .iter()
            .find_map(|n| n.strip_prefix("no trend of crack span can be tested: "))
            .map(|why| format!("No trend of crack span can be tested: {why}."));
    };
    let stats = stats_clause(tr);
    let exceptions = if tr.wrong_order.is_empty() {
        String::new()
    } else {
        format!(
            ", although the mean crack span increases from {}",
            pairs(&tr.wrong_order)
        )
    };
    Some(if tr.decreasing {
        format!("Crack span decreases with velocity ({stats}){exceptions}.")
    } else {
        format!(
            "No significant decrease of crack span with velocity at α = {} ({stats}){exceptions}.",
            tr.alpha
        )
    })
}

/// A share in %, one decimal whatever `decimals` (a share of frames needs no more).
fn percent(x: Option<f64>) -> String {
    opt(x, 1)
}

/// The crack cells of a group, in the order of [`CRACK_HEADER`]; empty where no counted hole
/// has the column (never 0).
fn crack_cells(g: &GroupStats, decimals: usize) -> [String; 6] {
    [
        opt(g.crack_length_mean_mm, decimals),
        opt(g.crack_length_sd_mm, decimals),
        opt(g.crack_span_mean_mm, decimals),
        opt(g.crack_span_sd_mm, decimals),
        percent(g.cracked_pct),
        g.n_crack_frames.to_string(),
    ]
}

/// The Markdown headers of the crack columns, after Table 3's own.
const CRACK_HEADER: [&str; 6] = [
    "crack length (mm)",
    "length SD (mm)",
    "crack span (mm)",
    "span SD (mm)",
    "cracked (%)",
    "n searched",
];

fn stats_clause(tr: &Trend) -> String {
    format!(
        "Jonckheere–Terpstra {}{}, Spearman ρ = {}",
        p_value(tr.jonckheere_p),
        if tr.jonckheere_exact {
            ""
        } else {
            " (normal approx.)"
        },
        signed(tr.spearman_rho, 2)
    )
}

/// At most this many left-out rows are named in the Markdown table (and so in `measure`'s
/// summary); the rest are counted. Every one is in table.json.
pub const EXCLUDED_NAMED: usize = 20;

/// Rows left out, in one line (empty when none). When the rows come from more than one input,
/// each names its input, since the same `file` may be a different photo in each session.
fn excluded_line(t: &TableResult) -> String {
    if t.excluded.is_empty() {
        return String::new();
    }
    let several = t.source_count > 1;
    let mut items: Vec<String> = t
        .excluded
        .iter()
        .take(EXCLUDED_NAMED)
        .map(|e| {
            if several {
                format!("{} ({}): {}", e.file, e.source, e.reason)
            } else {
                format!("{}: {}", e.file, e.reason)
            }
        })
        .collect();
    let unnamed = t.excluded.len().saturating_sub(EXCLUDED_NAMED);
    if unnamed > 0 {
        items.push(format!(
            "and {unnamed} more (every excluded row is listed in table.json)"
        ));
    }
    format!("Excluded: {}.", items.join("; "))
}

/// A GitHub-flavoured Markdown table, numbers right-aligned, every column padded so the source
/// reads as a table too (widths in characters). Each row has one cell per header.
pub(crate) fn markdown_grid(header: &[&str], rows: &[Vec<String>]) -> String {
    let width: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count(), 3])
                .max()
                .unwrap()
        })
        .collect();
    let pad = |s: &str, w: usize| format!("{}{s}", " ".repeat(w - s.chars().count()));
    let mut out = String::new();
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    out += &line(header.iter().zip(&width).map(|(h, &w)| pad(h, w)).collect());
    out += &line(
        width
            .iter()
            .map(|&w| format!("{}:", "-".repeat(w - 1)))
            .collect(),
    );
    for r in rows {
        out += &line(r.iter().zip(&width).map(|(c, &w)| pad(c, w)).collect());
    }
    out
}

/// The table in GitHub-flavoured Markdown, headed like the paper's Table 3, followed by the
/// excluded rows (if any) and the trend verdict in one sentence.
pub fn markdown(t: &TableResult, decimals: usize) -> String {
    let header = [
        "v (mm/s)",
        "A_M (mm²)",
        "A_m (mm²)",
        "A_a (mm²)",
        "median (mm²)",
        "SD (mm²)",
        "SE (mm²)",
        "95 % CI (mm²)",
        "frame SE (mm²)",
        "r1 (mm)",
        "r2 (mm)",
        "n",
    ]
    .into_iter()
    .chain(CRACK_HEADER)
    .collect::<Vec<_>>();
    let rows: Vec<Vec<String>> = t
        .groups
        .iter()
        .map(|g| {
            let table_3 = [
                velocity(g.velocity_mm_s),
                fixed(g.area_max_mm2, decimals),
                fixed(g.area_min_mm2, decimals),
                fixed(g.area_mean_mm2, decimals),
                fixed(g.area_median_mm2, decimals),
                opt(g.area_sd_mm2, decimals),
                opt(g.area_se_mm2, decimals),
                ci(g, decimals, " – "),
                opt(g.frame_area_se_mm2, decimals),
                fixed(g.r1_mean_mm, decimals),
                fixed(g.r2_mean_mm, decimals),
                g.n.to_string(),
            ];
            table_3
                .into_iter()
                .chain(crack_cells(g, decimals))
                .collect()
        })
        .collect();
    let mut out = markdown_grid(&header, &rows);
    out.push('\n');
    let ex = excluded_line(t);
    if !ex.is_empty() {
        out += &ex;
        out += "\n\n";
    }
    out += &verdict(t);
    out.push('\n');
    if let Some(cracks) = crack_span_verdict(t) {
        out.push('\n');
        out += &cracks;
        out.push('\n');
    }
    out
}

/// Text for LaTeX: its special characters escaped, and the few non-ASCII signs orifice writes
/// (en dash, minus, ρ, α) as LaTeX.
pub(crate) fn latex_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => o.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                o.push('\\');
                o.push(c);
            }
            '~' => o.push_str("\\textasciitilde{}"),
            '^' => o.push_str("\\textasciicircum{}"),
            '–' => o.push_str("--"),
            '−' => o.push_str("$-$"),
            'ρ' => o.push_str("$\\rho$"),
            'α' => o.push_str("$\\alpha$"),
            _ => o.push(c),
        }
    }
    o
}

/// The table as a LaTeX `tabular` with booktabs rules (`\usepackage{booktabs}`), followed by
/// the verdict as a LaTeX comment.
pub fn latex(t: &TableResult, decimals: usize) -> String {
    let mut out = String::new();
    out += "\\begin{tabular}{rrrrrrrrrrrrrrrrrr}\n\\toprule\n";
    out += "$v$ (mm/s) & $A_M$ (mm$^2$) & $A_m$ (mm$^2$) & $A_a$ (mm$^2$) & median (mm$^2$) \
            & SD (mm$^2$) & SE (mm$^2$) & 95\\,\\% CI (mm$^2$) & frame SE (mm$^2$) & $r_1$ (mm) \
            & $r_2$ (mm) & $n$ & crack length (mm) & length SD (mm) & crack span (mm) \
            & span SD (mm) & cracked (\\%) & $n$ searched \\\\\n";
    out += "\\midrule\n";
    for g in &t.groups {
        let cells = [
            velocity(g.velocity_mm_s),
            fixed(g.area_max_mm2, decimals),
            fixed(g.area_min_mm2, decimals),
            fixed(g.area_mean_mm2, decimals),
            fixed(g.area_median_mm2, decimals),
            opt(g.area_sd_mm2, decimals),
            opt(g.area_se_mm2, decimals),
            ci(g, decimals, "--"),
            opt(g.frame_area_se_mm2, decimals),
            fixed(g.r1_mean_mm, decimals),
            fixed(g.r2_mean_mm, decimals),
            g.n.to_string(),
        ]
        .into_iter()
        .chain(crack_cells(g, decimals))
        .collect::<Vec<_>>();
        out += &cells.join(" & ");
        out += " \\\\\n";
    }
    out += "\\bottomrule\n\\end{tabular}\n";
    let _ = writeln!(out, "% {}", latex_escape(&verdict(t)));
    if let Some(cracks) = crack_span_verdict(t) {
        let _ = writeln!(out, "% {}", latex_escape(&cracks));
    }
    out
}

/// One line per group, full precision; undefined values are empty cells. Columns:
/// `velocity_mm_s,n,area_max_mm2,area_min_mm2,area_mean_mm2,area_median_mm2,area_sd_mm2,`
/// `area_se_mm2,ci95_low_mm2,ci95_high_mm2,r1_mean_mm,r2_mean_mm,frame_area_se_mm2,n_review,`
/// `crack_length_mean_mm,crack_length_sd_mm,crack_span_mean_mm,crack_span_sd_mm,cracked_pct,`
/// `n_crack_frames`.
pub fn csv(t: &TableResult) -> String {
    csv_rows(&t.groups, &COLUMNS)
}

/// Rows as CSV, one line per row in the field order of `T`, full precision; the header alone
/// (`columns`, which must be `T`'s fields) when there is no row.
pub(crate) fn csv_rows<T: serde::Serialize>(rows: &[T], columns: &[&str]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        w.write_record(columns).expect("writing to memory");
    }
    for r in rows {
        w.serialize(r).expect("writing to memory");
    }
    String::from_utf8(w.into_inner().expect("writing to memory")).expect("CSV is UTF-8")
}

/// The CSV columns, in order (the field order of [`GroupStats`]).
pub const COLUMNS: [&str; 20] = [
    "velocity_mm_s",
    "n",
    "area_max_mm2",
    "area_min_mm2",
    "area_mean_mm2",
    "area_median_mm2",
    "area_sd_mm2",
    "area_se_mm2",
    "ci95_low_mm2",
    "ci95_high_mm2",
    "r1_mean_mm",
    "r2_mean_mm",
    "frame_area_se_mm2",
    "n_review",
    "crack_length_mean_mm",
    "crack_length_sd_mm",
    "crack_span_mean_mm",
    "crack_span_sd_mm",
    "cracked_pct",
    "n_crack_frames",
];

/// Pretty-printed JSON `{"groups": [...], "trend": {...} | null, "excluded": [...],
/// "notes": [...], "crack_span_trend": {...} | null}`, newline-terminated.
pub fn json(t: &TableResult) -> String {
    let mut s = serde_json::to_string_pretty(t).expect("TableResult serialises");
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::fixtures::*;
    use crate::stats::{table, table_from_sources, ReviewRows};

    fn paper() -> TableResult {
        table(&paper_rows(), 0.05, ReviewRows::Exclude)
    }

    fn edge() -> TableResult {
        table_from_sources(&edge_sources(), 0.05, ReviewRows::Exclude)
    }

    #[test]
    fn a_long_exclusion_list_is_cut_and_counted() {
        // 300 frames without a scale: the summary names 20 and counts the rest, not 12 KB.
        let rows: Vec<crate::Measurement> = (0..300)
            .map(|i| {
                crate::Measurement::empty(
                    format!("v040/f{i:03}.jpg"),
                    Some(40.0),
                    crate::Status::Ok,
                )
            })
            .collect();
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        assert_eq!(t.excluded.len(), 300);
        let line = excluded_line(&t);
        assert_eq!(line.matches("no area").count(), EXCLUDED_NAMED, "{line}");
        assert!(line.contains("and 280 more"), "{line}");
        assert!(line.len() < 1200, "{} bytes", line.len());
    }

    #[test]
    fn markdown_prints_the_papers_table_3() {
        let md = markdown(&paper(), 3);
        let cells: Vec<Vec<String>> = md
            .lines()
            .skip(2)
            .take(4)
            .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
            .collect();
        let got: Vec<[&str; 4]> = cells
            .iter()
            .map(|c| [c[1].as_str(), c[2].as_str(), c[3].as_str(), c[4].as_str()])
            .collect();
        assert_eq!(
            got,
            [
                ["4", "3.330", "2.450", "2.834"],
                ["40", "3.190", "2.240", "2.780"],
                ["80", "2.400", "2.150", "2.300"],
                ["100", "1.950", "1.220", "1.718"],
            ]
        );
        let last = md.lines().last().unwrap();
        assert!(last.starts_with("Area decreases with velocity (Jonckheere–Terpstra p < 0.0001"));
        assert!(md.ends_with(".\n"));
    }

    #[test]
    fn undefined_cells_are_empty() {
        let t = edge();
        let md = markdown(&t, 3);
        let row = md.lines().nth(2).unwrap();
        assert!(!row.contains("NaN") && !row.contains("0.000"), "{row}");
        let c: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(&c[6..9], ["", "", ""]);
        let csv = csv(&t);
        assert_eq!(csv.lines().next().unwrap(), COLUMNS.join(","));
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("10.0,1,2.5,2.5,2.5,2.5,,,,,"));
        assert!(json(&t).contains("\"area_sd_mm2\": null"));
    }

    #[test]
    fn csv_header_without_groups() {
        let t = table(&[], 0.05, ReviewRows::Exclude);
        assert_eq!(csv(&t), format!("{}\n", COLUMNS.join(",")));
        assert_eq!(
            markdown(&t, 3).lines().last().unwrap(),
            "No trend can be tested: no row has an area."
        );
    }

    #[test]
    fn json_shape() {
        let v: serde_json::Value = serde_json::from_str(&json(&paper())).unwrap();
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(
            keys,
            ["crack_span_trend", "excluded", "groups", "notes", "trend"]
        );
        assert!(v["crack_span_trend"].is_null());
        assert_eq!(v["groups"].as_array().unwrap().len(), 4);
        assert_eq!(v["trend"]["decreasing"], true);
        let t = table(&[hole("a", None, 1.0)], 0.05, ReviewRows::Exclude);
        let v: serde_json::Value = serde_json::from_str(&json(&t)).unwrap();
        assert!(v["trend"].is_null());
    }

    #[test]
    fn crack_columns_follow_table_3_and_stay_empty_without_crack_data() {
        let t = table(&crack_rows(), 0.05, ReviewRows::Exclude);
        let md = markdown(&t, 3);
        let header: Vec<&str> = md
            .lines()
            .next()
            .unwrap()
            .split('|')
            .map(str::trim)
            .collect();
        assert_eq!(&header[12..14], ["n", "crack length (mm)"], "{md}");
        let row = |k: usize| -> Vec<String> {
            md.lines()
                .nth(2 + k)
                .unwrap()
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        };
        // 4 mm/s: mean length 2/3, SD √(1.12/3), span 8.8/3, SD √(2.08/3), 2 of 3 cracked.
        assert_eq!(
            &row(0)[13..19],
            ["0.667", "0.611", "2.933", "0.833", "66.7", "3"]
        );
        // 100 mm/s measured before crack detection: empty, never 0.
        assert_eq!(&row(3)[13..19], ["", "", "", "", "", "0"]);
        assert!(md.trim_end().ends_with(
            "Crack span decreases with velocity (Jonckheere–Terpstra p = 0.0143, Spearman ρ = \u{2212}0.85)."
        ), "{md}");
        let csv = csv(&t);
        let last = csv.lines().nth(4).unwrap();
        assert!(last.ends_with(",0,,,,,,0"), "{last}");
        let v: serde_json::Value = serde_json::from_str(&json(&t)).unwrap();
        assert_eq!(v["crack_span_trend"]["decreasing"], true);
        assert!(v["groups"][3]["crack_span_mean_mm"].is_null());
        assert!(latex(&t, 3).contains("% Crack span decreases with velocity"));
        // Old rows: no crack sentence.
        assert!(!markdown(&paper(), 3).contains("Crack span"));
    }

    /// Snapshot files named without the crate/module prefix (`src/export/snapshots/<name>.snap`),
    /// so they stay valid when this module moves into another crate.
    fn snapshot_settings() -> insta::Settings {
        let mut s = insta::Settings::clone_current();
        s.set_prepend_module_to_snapshot(false);
        s
    }

    #[test]
    fn snapshots_paper() {
        let _guard = snapshot_settings().bind_to_scope();
        let t = paper();
        insta::assert_snapshot!("paper_markdown", markdown(&t, 3));
        insta::assert_snapshot!("paper_latex", latex(&t, 3));
        insta::assert_snapshot!("paper_csv", csv(&t));
        insta::assert_snapshot!("paper_json", json(&t));
    }

    #[test]
    fn snapshots_cracks() {
        let _guard = snapshot_settings().bind_to_scope();
        let t = table(&crack_rows(), 0.05, ReviewRows::Exclude);
        insta::assert_snapshot!("cracks_markdown", markdown(&t, 3));
        insta::assert_snapshot!("cracks_latex", latex(&t, 3));
        insta::assert_snapshot!("cracks_csv", csv(&t));
        insta::assert_snapshot!("cracks_json", json(&t));
    }

    #[test]
    fn snapshots_edge_cases() {
        let _guard = snapshot_settings().bind_to_scope();
        let t = edge();
        insta::assert_snapshot!("edge_markdown", markdown(&t, 3));
        insta::assert_snapshot!("edge_latex", latex(&t, 3));
        insta::assert_snapshot!("edge_csv", csv(&t));
        insta::assert_snapshot!("edge_json", json(&t));
        let none = table(
            &[hole("a.jpg", None, 1.5), hole("b.jpg", None, 2.5)],
            0.05,
            ReviewRows::Exclude,
        );
        insta::assert_snapshot!("no_velocity_markdown", markdown(&none, 2));
        let mut flat = Vec::new();
        for v in [4.0, 40.0] {
            for i in 0..2 {
                flat.push(hole(&format!("{v}/{i}.jpg"), Some(v), 2.0));
            }
        }
        insta::assert_snapshot!(
            "all_equal_markdown",
            markdown(&table(&flat, 0.05, ReviewRows::Exclude), 3)
        );
    }
}
