//! The review page of a batch: `report.html`, one self-contained file (inline CSS, JS and SVG,
//! thumbnails embedded as `data:` JPEGs; no network, no server) for a person checking every
//! hole of a run and accepting or rejecting the ones that need a look.
//!
//! Contents, in order: the run (from `run.json`: date, version, commit, command, inputs, how
//! the scale was set), the counts per status and the warnings; Table 3 with the trend verdict
//! in words; a plot of area (mm²) against velocity (mm/s) with every hole's ±1.96·SE bar and
//! each group's mean with its 95 % CI, A_M and A_m; and one card per row, sorted so that the
//! frames that need a look come first ([`card_rank`]). The page's script filters the cards,
//! moves between them with j/k or the arrow keys, and keeps Accept/Reject decisions with notes
//! in the browser's localStorage (keyed by [`RunInfo::run_id`]); "Download decisions" saves
//! them as the `file,decision,note` CSV that `--decisions` reads ([`crate::decisions`]).
//!
//! [`html`] is a pure function of its input: the same rows, run record and thumbnails give the
//! same bytes, so `orifice report` rebuilds exactly the page `measure` wrote. The only times on
//! the page are the run record's own, inside the `<!--run-->`…`<!--/run-->` block, which holds
//! all that differs between two runs of the same rows (times, command line, output folder).
//!
//! Thumbnails ([`thumbnail`]) are the frame, box-averaged by an integer factor to about
//! [`THUMBNAIL_SIZE`] px and encoded as 8-bit grey JPEG (quality [`THUMBNAIL_QUALITY`]); the
//! fitted ellipse is drawn over it as SVG in the frame's own pixel coordinates (pixel centres at
//! integers, (0,0) the centre of the top-left pixel, as [`crate::Ellipse`]).

use crate::batch::RecordedRun;
use crate::image_io::Grey;
use crate::measurement::{Measurement, Status};
use crate::rect::Rect;
use crate::stats::{ReviewRows, TableResult};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;

/// The longest side of a thumbnail is at most this (px), and more than half of it.
pub const THUMBNAIL_SIZE: u32 = 320;

/// JPEG quality of the thumbnails: about 8–15 kB for a 320×240 frame of tissue, so 2,000
/// cards stay well under 40 MB.
pub const THUMBNAIL_QUALITY: u8 = 70;

static CSS: &str = include_str!("report/report.css");
static JS: &str = include_str!("report/report.js");

/// A frame reduced for its card.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Thumbnail {
    /// The grey JPEG.
    pub jpeg: Vec<u8>,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Each thumbnail pixel is the mean of `factor`×`factor` frame pixels.
    pub factor: u32,
}

/// Reduce a frame to at most [`THUMBNAIL_SIZE`] px on its longest side by averaging blocks of
/// `factor`×`factor` pixels (`factor` = ⌈longest side / 320⌉), as 8-bit grey JPEG. The block
/// average is the segmentation's own (`crate::segment::background::reduce`): partial blocks
/// at the right and bottom edges are dropped, so the thumbnail covers exactly `width`·`factor`
/// by `height`·`factor` frame pixels and the ellipse drawn over it lands where it belongs.
pub fn thumbnail(grey: &Grey) -> Thumbnail {
    use crate::segment::background::reduce;
    let (w, h) = grey.dimensions();
    let factor = w.max(h).div_ceil(THUMBNAIL_SIZE).max(1);
    let k = factor as usize;
    let reduced = match grey {
        Grey::U8(g) => reduce(g, Rect::frame(w, h), k),
        Grey::U16(g) => reduce(g, Rect::frame(w, h), k),
        Grey::F32(g) => reduce(g, Rect::frame(w, h), k),
    };
    let pixels: Vec<u8> = reduced
        .data
        .iter()
        .map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
        .collect();
    let (tw, th) = (reduced.width as u32, reduced.height as u32);
    let mut jpeg = Vec::new();
    // A thumbnail is at most THUMBNAIL_SIZE (< 65536) px a side, and a Vec takes any write.
    jpeg_encoder::Encoder::new(&mut jpeg, THUMBNAIL_QUALITY)
        .encode(&pixels, tw as u16, th as u16, jpeg_encoder::ColorType::Luma)
        .expect("encoding a thumbnail to memory cannot fail");
    Thumbnail {
        jpeg,
        width: tw,
        height: th,
        factor,
    }
}

/// What the page shows of a run: its record (every field optional, so a record from an older
/// orifice still gives a page), with the settings the page names read into their types.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunInfo {
    /// The run record, as every reader of `run.json` reads it.
    pub record: RecordedRun,
    /// The record's `parameters` that the page names.
    pub parameters: RunParameters,
}

/// The settings of a run that the page names.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
pub struct RunParameters {
    /// The input arguments.
    pub inputs: Vec<String>,
    /// The output folder as given.
    pub out_dir: String,
    /// `--scale`.
    pub px_per_mm: Option<f64>,
    /// `--velocity`.
    pub velocity_mm_s: Option<f64>,
    /// `--zoom`.
    pub zoom: Option<String>,
    /// `--max-pixels`.
    pub max_pixels: Option<u64>,
    /// `--overlays`.
    pub overlays: bool,
}

impl RunInfo {
    /// Parse a run record.
    pub fn from_json(bytes: &[u8]) -> Result<Self, serde_json::Error> {
        let record: RecordedRun = serde_json::from_slice(bytes)?;
        // A record without `parameters` still gives a page, as one without any other field.
        let parameters = match &record.parameters {
            serde_json::Value::Null => RunParameters::default(),
            p => RunParameters::deserialize(p)?,
        };
        Ok(RunInfo { record, parameters })
    }

    /// The key of the page's saved decisions: the first 16 hex digits of the SHA-256 of the
    /// run's start time and output folder, so a new run (or `--overwrite`) starts undecided
    /// and a rebuilt page keeps what was decided on it.
    pub fn run_id(&self) -> String {
        let key = format!("{}\n{}", self.record.started_utc, self.parameters.out_dir);
        crate::image_io::sha256_hex(key.as_bytes())[..16].to_string()
    }

    /// Whether Table 3 of the run counted `review` rows (its command had `--include-review`).
    pub fn review_rows(&self) -> ReviewRows {
        if self
            .record
            .command_line
            .iter()
            .any(|a| a == "--include-review")
        {
            ReviewRows::Include
        } else {
            ReviewRows::Exclude
        }
    }

    /// How the scale was set, in words.
    pub fn scale_source(&self, rows: &[Measurement]) -> String {
        let manifest_scale = self
            .record
            .manifest
            .as_ref()
            .map(|m| {
                format!(
                    "; a px_per_mm column of manifest {} wins where given",
                    m.path
                )
            })
            .unwrap_or_default();
        if let Some(c) = &self.record.calibration {
            let entry = c
                .zoom
                .clone()
                .or_else(|| self.parameters.zoom.clone())
                .map_or("the manifest's zoom, else default".to_string(), |z| {
                    format!("`{z}`")
                });
            return format!(
                "calibration file {} (entry {entry}){manifest_scale}",
                c.path
            );
        }
        if let Some(s) = self.parameters.px_per_mm {
            return format!("--scale {s} px/mm{manifest_scale}");
        }
        match &self.record.manifest {
            Some(m) if rows.iter().any(|r| r.px_per_mm.is_some()) => {
                format!("the px_per_mm column of manifest {}", m.path)
            }
            _ => "none: no areas in mm² (give --scale, --calibration or a manifest px_per_mm \
                  column)"
                .to_string(),
        }
    }
}

/// Everything the page is made from.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// The rows of measurements.csv, in file order.
    pub rows: &'a [Measurement],
    /// The run record.
    pub run: &'a RunInfo,
    /// Table 3 of the rows (as the run wrote it).
    pub table: &'a TableResult,
    /// Each row's thumbnail, by `file` (rows without one show why).
    pub thumbnails: &'a HashMap<String, Thumbnail>,
    /// Each row's overlay, as a link relative to the page, by `file` (rows without one have no
    /// link).
    pub overlays: &'a HashMap<String, String>,
    /// Warnings met while gathering this (photos that could not be read again, say).
    pub warnings: &'a [String],
}

/// Where a row's card goes: frames that need a look first (`error`, `no_hole`, `review`, then
/// `ok` rows with flags, then `ok`), rows a person already rejected last.
pub fn card_rank(row: &Measurement) -> u8 {
    match row.status {
        Status::Error => 0,
        Status::NoHole => 1,
        Status::Review => 2,
        Status::Ok if !row.flags.is_empty() => 3,
        Status::Ok => 4,
        Status::Rejected => 5,
    }
}

/// The order of the cards: indices into `rows` by [`card_rank`], file order within a rank.
pub fn card_order(rows: &[Measurement]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&i| card_rank(&rows[i]));
    order
}

/// `s` with `&`, `<`, `>`, `"` and `'` escaped, for HTML text and attribute values alike.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A relative path as a URL path: each `/`-separated segment percent-encoded (UTF-8), all but
/// the unreserved characters, so `a b/%FF#1.png` is `a%20b/%25FF%231.png`.
pub fn url_path(path: &str) -> String {
    let mut out = String::new();
    for (i, seg) in path.split('/').enumerate() {
        if i > 0 {
            out.push('/');
        }
        for b in seg.bytes() {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                out.push(b as char);
            } else {
                let _ = write!(out, "%{b:02X}");
            }
        }
    }
    out
}

/// A number for the page: `decimals` places, or an empty string.
fn num(x: Option<f64>, decimals: usize) -> String {
    x.map(|v| format!("{v:.decimals$}")).unwrap_or_default()
}

/// The velocity as the tables write it (`4`, `2.5`), or `unknown`.
fn velocity_text(v: Option<f64>) -> String {
    v.map_or("unknown".to_string(), |v| format!("{v}"))
}

const STATUSES: [Status; 5] = [
    Status::Ok,
    Status::Review,
    Status::NoHole,
    Status::Rejected,
    Status::Error,
];

/// The page.
pub fn html(input: &ReportInput) -> String {
    let rows = input.rows;
    let mut s = String::with_capacity(4096 + rows.len() * 16 * 1024);
    let title = if rows.is_empty() {
        "orifice report: no frames".to_string()
    } else {
        format!("orifice report: {} frame(s)", rows.len())
    };
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>\n{CSS}</style>\n</head>\n<body>\n",
        escape(&title)
    );
    header(&mut s, input);
    table_section(&mut s, input.table, rows);
    plot_section(&mut s, input);
    cards_section(&mut s, input);
    let _ = write!(s, "<script>\n{JS}</script>\n</body>\n</html>\n");
    s
}

fn header(s: &mut String, input: &ReportInput) {
    let (rows, run) = (input.rows, input.run);
    let _ = writeln!(
        s,
        "<header>\n<!--run-->\n<h1>{}</h1>\n<section id=\"run\" data-run-id=\"{}\">\n<dl>",
        escape(&page_heading(run)),
        run.run_id()
    );
    let mut item = |k: &str, v: String| {
        let _ = writeln!(s, "<dt>{k}</dt><dd>{v}</dd>");
    };
    let when = match &run.record.finished_utc {
        Some(f) => format!(
            "{} – {} ({:.1} s)",
            run.record.started_utc, f, run.record.elapsed_s
        ),
        None => format!("{} (not finished)", run.record.started_utc),
    };
    item("date", escape(&when));
    item(
        "orifice",
        escape(&format!(
            "{} (commit {})",
            run.record.version, run.record.git_commit
        )),
    );
    item(
        "command",
        format!(
            "<code>{}</code>",
            escape(&run.record.command_line.join(" "))
        ),
    );
    let inputs = if run.parameters.inputs.is_empty() {
        "(the manifest's files)".to_string()
    } else {
        run.parameters.inputs.join(", ")
    };
    item("inputs", escape(&inputs));
    if let Some(m) = &run.record.manifest {
        item("manifest", escape(&m.path));
    }
    item("scale", escape(&run.scale_source(rows)));
    if let Some(v) = run.parameters.velocity_mm_s {
        item("velocity", escape(&format!("--velocity {v} mm/s")));
    }
    if let Some(d) = &run.record.decisions {
        item("decisions applied", escape(&d.path));
    }
    if !run.record.warnings.is_empty() {
        let list: String = run
            .record
            .warnings
            .iter()
            .map(|w| format!("<li>{}</li>", escape(w)))
            .collect();
        item("warnings while measuring", format!("<ul>{list}</ul>"));
    }
    let _ = writeln!(s, "</dl>\n</section>\n<!--/run-->");
    let _ = write!(s, "<p id=\"counts\">");
    for st in STATUSES {
        let n = rows.iter().filter(|r| r.status == st).count();
        let _ = write!(
            s,
            "<span class=\"chip s-{st}\" data-count=\"{st}\">{st}: {n}</span> "
        );
    }
    let _ = writeln!(s, "<span class=\"chip\">total: {}</span></p>", rows.len());
    let warnings = warnings(input);
    if warnings.is_empty() {
        let _ = writeln!(s, "<p id=\"warnings\" class=\"none\">No warnings.</p>");
    } else {
        let _ = writeln!(s, "<ul id=\"warnings\">");
        for w in &warnings {
            let _ = writeln!(s, "<li>{}</li>", escape(w));
        }
        let _ = writeln!(s, "</ul>");
    }
    let _ = writeln!(s, "</header>");
}

fn page_heading(run: &RunInfo) -> String {
    if run.parameters.out_dir.is_empty() {
        "orifice report".to_string()
    } else {
        format!("orifice report: {}", run.parameters.out_dir)
    }
}

/// The warnings the page shows: what the run record and the rows say about the run.
fn warnings(input: &ReportInput) -> Vec<String> {
    let (rows, run) = (input.rows, input.run);
    let mut w = Vec::new();
    if !run.record.complete {
        w.push(format!(
            "This run is not finished (interrupted): {} of {} planned frame(s) are measured. \
             Run the same command with --resume to measure the rest.",
            rows.len(),
            run.record.planned.len().max(rows.len())
        ));
    }
    let measured = |r: &&Measurement| matches!(r.status, Status::Ok | Status::Review);
    let no_scale = rows
        .iter()
        .filter(|r| r.status != Status::Error && r.px_per_mm.is_none())
        .count();
    if no_scale > 0 {
        w.push(format!(
            "{no_scale} frame(s) have no scale: their areas in mm² are empty."
        ));
    }
    let no_velocity = rows
        .iter()
        .filter(measured)
        .filter(|r| r.velocity_mm_s.is_none())
        .count();
    if no_velocity > 0 {
        w.push(format!(
            "{no_velocity} measured frame(s) have no velocity: they are not in the velocity \
             groups of Table 3 and the plot."
        ));
    }
    let review = rows.iter().filter(|r| r.status == Status::Review).count();
    if review > 0 {
        let fate = match run.review_rows() {
            ReviewRows::Exclude => "left out of Table 3 until accepted",
            ReviewRows::Include => "counted in Table 3 (--include-review)",
        };
        w.push(format!(
            "{review} frame(s) are to review ({fate}): look at their cards and accept or reject \
             them."
        ));
    }
    w.extend(input.warnings.iter().cloned());
    w
}

fn table_section(s: &mut String, t: &TableResult, rows: &[Measurement]) {
    let _ = writeln!(s, "<section id=\"table3\">\n<h2>Table 3</h2>");
    let with_velocity = rows
        .iter()
        .any(|r| matches!(r.status, Status::Ok | Status::Review) && r.velocity_mm_s.is_some());
    let empty = if rows.is_empty() {
        Some("No table: the run has no rows.")
    } else if !rows
        .iter()
        .any(|r| matches!(r.status, Status::Ok | Status::Review))
    {
        Some("No table: no frame has a measured hole (see the cards below for why).")
    } else if !with_velocity {
        Some(
            "No table: no measured frame has a velocity (give --velocity, a manifest \
             velocity_mm_s column, or folders named like v40).",
        )
    } else if t.groups.is_empty() {
        Some("No table: no frame counts (no areas in mm², or only review rows).")
    } else {
        None
    };
    if let Some(why) = empty {
        let _ = writeln!(s, "<p class=\"empty\">{why}</p>");
    } else {
        let _ = writeln!(
            s,
            "<table>\n<thead><tr><th>v (mm/s)</th><th>n</th><th>A<sub>M</sub> (mm²)</th>\
             <th>A<sub>m</sub> (mm²)</th><th>A<sub>a</sub> (mm²)</th><th>median</th><th>SD</th>\
             <th>95 % CI of A<sub>a</sub></th><th>r1 (mm)</th><th>r2 (mm)</th>\
             <th>review</th></tr></thead>\n<tbody>"
        );
        for g in &t.groups {
            let ci = match (g.ci95_low_mm2, g.ci95_high_mm2) {
                (Some(lo), Some(hi)) => format!("{lo:.3}–{hi:.3}"),
                _ => String::new(),
            };
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td>\
                 <td>{:.3}</td><td>{}</td><td>{ci}</td><td>{:.3}</td><td>{:.3}</td><td>{}</td></tr>",
                velocity_text(g.velocity_mm_s),
                g.n,
                g.area_max_mm2,
                g.area_min_mm2,
                g.area_mean_mm2,
                g.area_median_mm2,
                num(g.area_sd_mm2, 3),
                g.r1_mean_mm,
                g.r2_mean_mm,
                g.n_review
            );
        }
        let _ = writeln!(s, "</tbody>\n</table>");
        let _ = writeln!(
            s,
            "<p id=\"verdict\"><strong>{}</strong></p>",
            escape(&super::table::verdict(t))
        );
    }
    if !t.excluded.is_empty() && empty.is_none() {
        let _ = writeln!(
            s,
            "<p class=\"excluded\">{} row(s) left out of the table (their cards say why).</p>",
            t.excluded.len()
        );
    }
    for n in &t.notes {
        let _ = writeln!(s, "<p class=\"note\">{}</p>", escape(n));
    }
    let _ = writeln!(s, "</section>");
}

/// Rounded "nice" tick values covering [lo, hi] (1, 2 or 5 × 10^k apart).
fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&st| st >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn tick_label(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// The plot's size and margins (SVG user units, which the page shows as CSS px).
const PLOT_WIDTH_PX: f64 = 760.0;
const PLOT_HEIGHT_PX: f64 = 380.0;
const PLOT_LEFT_PX: f64 = 64.0;
const PLOT_RIGHT_PX: f64 = 16.0;
const PLOT_TOP_PX: f64 = 14.0;
const PLOT_BOTTOM_PX: f64 = 46.0;

fn plot_section(s: &mut String, input: &ReportInput) {
    let rows = input.rows;
    let _ = writeln!(s, "<section id=\"plot\">\n<h2>Area against velocity</h2>");
    let points = plot_points(rows);
    if points.is_empty() {
        let why = no_plot_reason(rows);
        let _ = writeln!(s, "<p class=\"empty\">{why}</p>\n</section>");
        return;
    }
    let groups: Vec<&crate::stats::GroupStats> = input
        .table
        .groups
        .iter()
        .filter(|g| g.velocity_mm_s.is_some())
        .collect();
    let mut velocities: Vec<f64> = points.iter().map(|p| p.1).collect();
    velocities.sort_by(f64::total_cmp);
    velocities.dedup();
    let frame = PlotFrame::new(rows, &points, &groups, &velocities);
    let (w, h) = (PLOT_WIDTH_PX, PLOT_HEIGHT_PX);
    let _ = writeln!(
        s,
        "<svg id=\"plot-svg\" viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" role=\"img\" \
         aria-label=\"hole area (mm²) against insertion velocity (mm/s), one point per frame\">"
    );
    plot_axes(s, &frame, &velocities);
    plot_groups(s, &frame, &groups);
    plot_frames(s, &frame, rows, &points);
    let _ = writeln!(s, "</svg>");
    let _ = writeln!(
        s,
        "<p class=\"legend\">Each point is a frame (hollow: review; orange: flagged), with its \
         ±1.96 SE bar where the row has one; right of each velocity the group's mean (bar) with \
         its 95 % CI, A<sub>M</sub> (▼ above) and A<sub>m</sub> (▲ below). Point at a frame to \
         see its name; click it to go to its card.</p>\n<p id=\"plot-hover\" aria-live=\"polite\"></p>\n</section>"
    );
}

/// The plotted frames: (row index, velocity in mm/s, area in mm²) of each measured row that has
/// both.
fn plot_points(rows: &[Measurement]) -> Vec<(usize, f64, f64)> {
    rows.iter()
        .enumerate()
        .filter(|(_, r)| matches!(r.status, Status::Ok | Status::Review))
        .filter_map(|(i, r)| Some((i, r.velocity_mm_s?, r.area_mm2?)))
        .collect()
}

/// Why rows give no point to plot, in the words the page shows.
fn no_plot_reason(rows: &[Measurement]) -> &'static str {
    if rows.is_empty() {
        "No plot: the run has no rows."
    } else if !rows
        .iter()
        .any(|r| matches!(r.status, Status::Ok | Status::Review))
    {
        "No plot: no frame has a measured hole."
    } else if !rows.iter().any(|r| r.velocity_mm_s.is_some()) {
        "No plot: no frame has a velocity."
    } else {
        "No plot: no measured frame has both a velocity and an area in mm² (no scale)."
    }
}

/// The half-width of a row's 95 % error bar (mm²), when it has a standard error.
fn error_bar_mm2(r: &Measurement) -> Option<f64> {
    r.area_se_mm2.map(|se| 1.96 * se)
}

/// The plot's data ranges and where they fall in the SVG.
struct PlotFrame {
    /// Velocity range (mm/s) of the x axis.
    x_mm_s: (f64, f64),
    /// Area range (mm²) of the y axis.
    y_mm2: (f64, f64),
    /// Width (px) of the band left of a velocity that its group's points spread over.
    band_px: f64,
}

impl PlotFrame {
    /// Ranges that hold every point with its error bar and every group's CI, padded.
    fn new(
        rows: &[Measurement],
        points: &[(usize, f64, f64)],
        groups: &[&crate::stats::GroupStats],
        velocities: &[f64],
    ) -> Self {
        let (mut ylo, mut yhi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(i, _, a) in points {
            let b = error_bar_mm2(&rows[i]).unwrap_or(0.0);
            ylo = ylo.min(a - b);
            yhi = yhi.max(a + b);
        }
        for g in groups {
            ylo = ylo.min(g.ci95_low_mm2.unwrap_or(g.area_mean_mm2));
            yhi = yhi.max(g.ci95_high_mm2.unwrap_or(g.area_mean_mm2));
        }
        let pad = ((yhi - ylo) * 0.08).max(yhi.abs() * 0.02).max(1e-6);
        let (vlo, vhi) = (velocities[0], velocities[velocities.len() - 1]);
        let vpad = if vhi > vlo { (vhi - vlo) * 0.08 } else { 1.0 };
        let mut frame = PlotFrame {
            x_mm_s: (vlo - vpad, vhi + vpad),
            y_mm2: ((ylo - pad).max(0.0), yhi + pad),
            band_px: 0.0,
        };
        // Points of a group spread over a band left of its velocity, the summary to the right.
        let min_gap = velocities
            .windows(2)
            .map(|w| frame.x(w[1]) - frame.x(w[0]))
            .fold(PLOT_WIDTH_PX, f64::min);
        frame.band_px = (min_gap * 0.3).clamp(4.0, 40.0);
        frame
    }

    /// The SVG x of a velocity (mm/s).
    fn x(&self, v: f64) -> f64 {
        let (xlo, xhi) = self.x_mm_s;
        PLOT_LEFT_PX + (v - xlo) / (xhi - xlo) * (PLOT_WIDTH_PX - PLOT_LEFT_PX - PLOT_RIGHT_PX)
    }

    /// The SVG y of an area (mm²).
    fn y(&self, a: f64) -> f64 {
        let (ylo, yhi) = self.y_mm2;
        PLOT_TOP_PX + (yhi - a) / (yhi - ylo) * (PLOT_HEIGHT_PX - PLOT_TOP_PX - PLOT_BOTTOM_PX)
    }
}

/// The grid, the ticks and the axis titles.
fn plot_axes(s: &mut String, frame: &PlotFrame, velocities: &[f64]) {
    let (w, h) = (PLOT_WIDTH_PX, PLOT_HEIGHT_PX);
    let (l, r, t, b) = (PLOT_LEFT_PX, PLOT_RIGHT_PX, PLOT_TOP_PX, PLOT_BOTTOM_PX);
    let _ = writeln!(s, "<g class=\"axes\">");
    for tick in ticks(frame.y_mm2.0, frame.y_mm2.1, 6) {
        let _ = writeln!(
            s,
            "<line class=\"grid\" x1=\"{l}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            w - r,
            frame.y(tick),
            frame.y(tick),
            l - 6.0,
            frame.y(tick) + 4.0,
            tick_label(tick)
        );
    }
    for &v in velocities {
        let _ = writeln!(
            s,
            "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1:.1}\" y2=\"{2:.1}\"/>\
             <text x=\"{0:.1}\" y=\"{3:.1}\" text-anchor=\"middle\">{4}</text>",
            frame.x(v),
            h - b,
            h - b + 5.0,
            h - b + 18.0,
            tick_label(v)
        );
    }
    let _ = writeln!(
        s,
        "<line x1=\"{l}\" x2=\"{l}\" y1=\"{t}\" y2=\"{0:.1}\"/><line x1=\"{l}\" x2=\"{1:.1}\" \
         y1=\"{0:.1}\" y2=\"{0:.1}\"/>\
         <text x=\"{2:.1}\" y=\"{3:.1}\" text-anchor=\"middle\">velocity (mm/s)</text>\
         <text transform=\"translate(16 {4:.1}) rotate(-90)\" text-anchor=\"middle\">area (mm²)</text>\n</g>",
        h - b,
        w - r,
        (l + w - r) / 2.0,
        h - 8.0,
        (t + h - b) / 2.0
    );
}

/// The group summaries, right of each velocity: mean with its 95 % CI, A_M and A_m.
fn plot_groups(s: &mut String, frame: &PlotFrame, groups: &[&crate::stats::GroupStats]) {
    let _ = writeln!(s, "<g class=\"groups\">");
    for g in groups {
        let gx = frame.x(g.velocity_mm_s.expect("filtered")) + frame.band_px * 0.25 + 6.0;
        if let (Some(lo), Some(hi)) = (g.ci95_low_mm2, g.ci95_high_mm2) {
            let _ = writeln!(
                s,
                "<line class=\"ci\" x1=\"{gx:.1}\" x2=\"{gx:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"/>",
                frame.y(lo),
                frame.y(hi)
            );
        }
        let _ = writeln!(
            s,
            "<line class=\"mean\" x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{2:.1}\" y2=\"{2:.1}\"><title>{3} mm/s: mean {4:.3} mm² (n = {5}){6}</title></line>\
             <path class=\"extreme\" d=\"M{7:.1} {8:.1}l-4 -6h8z\"><title>A_M = {9:.3} mm²</title></path>\
             <path class=\"extreme\" d=\"M{7:.1} {10:.1}l-4 6h8z\"><title>A_m = {11:.3} mm²</title></path>",
            gx - 7.0,
            gx + 7.0,
            frame.y(g.area_mean_mm2),
            velocity_text(g.velocity_mm_s),
            g.area_mean_mm2,
            g.n,
            match (g.ci95_low_mm2, g.ci95_high_mm2) {
                (Some(lo), Some(hi)) => format!(", 95 % CI {lo:.3}–{hi:.3}"),
                _ => String::new(),
            },
            gx,
            frame.y(g.area_max_mm2),
            g.area_max_mm2,
            frame.y(g.area_min_mm2),
            g.area_min_mm2,
        );
    }
    let _ = writeln!(s, "</g>");
}

/// A point per frame, with its error bar, spread over its velocity's band in row order.
fn plot_frames(
    s: &mut String,
    frame: &PlotFrame,
    rows: &[Measurement],
    points: &[(usize, f64, f64)],
) {
    let _ = writeln!(s, "<g class=\"points\">");
    let mut by_velocity: BTreeMap<u64, Vec<(usize, f64)>> = BTreeMap::new();
    for &(i, v, a) in points {
        by_velocity.entry(v.to_bits()).or_default().push((i, a));
    }
    let band = frame.band_px;
    for (vbits, members) in &by_velocity {
        let v = f64::from_bits(*vbits);
        let n = members.len();
        for (k, &(i, a)) in members.iter().enumerate() {
            let off = if n > 1 {
                -band * (1.0 - k as f64 / (n - 1) as f64)
            } else {
                -band * 0.5
            };
            let (px, py) = (frame.x(v) + off, frame.y(a));
            let r = &rows[i];
            let class = if r.status == Status::Review {
                "pt review"
            } else if r.flags.is_empty() {
                "pt"
            } else {
                "pt flagged"
            };
            let _ = write!(
                s,
                "<g class=\"{class}\" data-card=\"c{i}\" tabindex=\"0\"><title>{} — {} mm/s, {:.4} mm²{}</title>",
                escape(&r.file),
                velocity_text(r.velocity_mm_s),
                a,
                r.area_se_mm2
                    .map(|se| format!(" ± {:.4} (1.96 SE)", 1.96 * se))
                    .unwrap_or_default()
            );
            if let Some(b) = error_bar_mm2(r) {
                let _ = write!(
                    s,
                    "<line x1=\"{px:.1}\" x2=\"{px:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"/>",
                    frame.y(a - b),
                    frame.y(a + b)
                );
            }
            let _ = writeln!(s, "<circle cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"3.5\"/></g>");
        }
    }
    let _ = writeln!(s, "</g>");
}

fn cards_section(s: &mut String, input: &ReportInput) {
    let rows = input.rows;
    let _ = writeln!(s, "<section id=\"review\">\n<h2>Frames</h2>");
    if rows.is_empty() {
        let _ = writeln!(
            s,
            "<p class=\"empty\">No frames: the run has no rows (no input was measured).</p>"
        );
    }
    let flags: BTreeSet<&str> = rows.iter().flat_map(|r| r.flag_list()).collect();
    let mut velocities: Vec<f64> = rows.iter().filter_map(|r| r.velocity_mm_s).collect();
    velocities.sort_by(f64::total_cmp);
    velocities.dedup();
    let _ = writeln!(
        s,
        "<div id=\"toolbar\" role=\"toolbar\">\
         <label>status <select id=\"f-status\"><option value=\"\">all</option>\
         <option value=\"look\">needs a look</option><option value=\"error\">error</option>\
         <option value=\"no_hole\">no_hole</option><option value=\"review\">review</option>\
         <option value=\"flagged\">flagged</option><option value=\"ok\">ok (no flags)</option>\
         <option value=\"rejected\">rejected</option></select></label>"
    );
    let _ = write!(
        s,
        "<label>flag <select id=\"f-flag\"><option value=\"\">any</option>"
    );
    for f in &flags {
        let _ = write!(s, "<option value=\"{0}\">{0}</option>", escape(f));
    }
    let _ = write!(
        s,
        "</select></label><label>velocity <select id=\"f-velocity\"><option value=\"\">all</option>"
    );
    for v in &velocities {
        let _ = write!(s, "<option value=\"{v}\">{v} mm/s</option>");
    }
    if rows.iter().any(|r| r.velocity_mm_s.is_none()) {
        let _ = write!(s, "<option value=\"unknown\">unknown</option>");
    }
    let _ = writeln!(
        s,
        "</select></label><label>decision <select id=\"f-decision\"><option value=\"\">all</option>\
         <option value=\"undecided\">undecided</option><option value=\"accept\">accepted</option>\
         <option value=\"reject\">rejected</option></select></label>\
         <span id=\"shown\"></span><span id=\"undecided\"></span>\
         <button type=\"button\" id=\"download\">Download decisions</button>\
         <button type=\"button\" id=\"clear\">Forget decisions</button></div>\n\
         <p class=\"help\">Keys: j / ↓ / → next card, k / ↑ / ← previous, a accept, r reject, \
         n note. Decisions are kept in this browser; \"Download decisions\" saves \
         decisions.csv for <code>orifice measure --decisions</code> or \
         <code>orifice table --decisions</code>.</p>\n<div id=\"cards\">"
    );
    for i in card_order(rows) {
        card(s, i, &rows[i], input);
    }
    let _ = writeln!(s, "</div>\n</section>");
}

fn card(s: &mut String, i: usize, r: &Measurement, input: &ReportInput) {
    let group = match r.status {
        Status::Ok if !r.flags.is_empty() => "flagged".to_string(),
        st => st.to_string(),
    };
    let v = r
        .velocity_mm_s
        .map_or("unknown".to_string(), |v| format!("{v}"));
    let file = escape(&r.file);
    let _ = writeln!(
        s,
        "<article class=\"card s-{}\" id=\"c{i}\" data-i=\"{i}\" data-file=\"{file}\" \
         data-status=\"{}\" data-group=\"{group}\" data-flags=\"{}\" data-v=\"{v}\" tabindex=\"-1\">",
        r.status,
        r.status,
        escape(&r.flags)
    );
    card_thumb(s, r, input.thumbnails.get(&r.file));
    card_info(s, r, input.overlays.get(&r.file).map(String::as_str));
    card_decide(s, r);
}

/// What a card's picture shows, for its `alt` text.
fn card_alt(r: &Measurement) -> String {
    match (r.status, r.ellipse()) {
        (_, Some(_)) => format!(
            "{}: the frame with its fitted ellipse ({} mm², status {})",
            r.file,
            num(r.area_mm2, 3),
            r.status
        ),
        (st, None) => format!("{}: the frame, no ellipse ({st})", r.file),
    }
}

/// The card's thumbnail with the ellipse and cracks drawn over it, or why there is none.
fn card_thumb(s: &mut String, r: &Measurement, thumb: Option<&Thumbnail>) {
    let alt = card_alt(r);
    let Some(t) = thumb else {
        let why = if r.status == Status::Error {
            "no picture: the frame could not be measured"
        } else {
            "no picture: the photo could not be read again"
        };
        let _ = writeln!(
            s,
            "<div class=\"thumb none\" role=\"img\" aria-label=\"{}\">{why}</div>",
            escape(&alt)
        );
        return;
    };
    let _ = write!(
        s,
        "<div class=\"thumb\"><img src=\"data:image/jpeg;base64,{}\" width=\"{}\" \
         height=\"{}\" alt=\"{}\" loading=\"lazy\" decoding=\"async\">",
        super::base64(&t.jpeg),
        t.width,
        t.height,
        escape(&alt)
    );
    if let Some(e) = r.ellipse() {
        thumb_drawing(s, r, &e, t);
    }
    let _ = writeln!(s, "</div>");
}

/// The SVG over a thumbnail: the fitted ellipse and the cracks, in frame pixels.
fn thumb_drawing(s: &mut String, r: &Measurement, e: &crate::Ellipse, t: &Thumbnail) {
    let f = t.factor as f64;
    // viewBox in frame pixels: pixel (0,0) spans [-0.5, 0.5].
    let _ = write!(
        s,
        "<svg viewBox=\"-0.5 -0.5 {} {}\" preserveAspectRatio=\"none\" \
         aria-hidden=\"true\"><ellipse cx=\"{:.2}\" cy=\"{:.2}\" rx=\"{:.2}\" \
         ry=\"{:.2}\" transform=\"rotate({:.2} {:.2} {:.2})\" \
         stroke-width=\"{:.2}\"/>",
        t.width as f64 * f,
        t.height as f64 * f,
        e.center_x_px,
        e.center_y_px,
        e.r1_px,
        e.r2_px,
        e.angle_rad.to_degrees(),
        e.center_x_px,
        e.center_y_px,
        1.5 * f
    );
    // A cell this run did not write could fail to read: its cracks are then not
    // drawn, and the row's own columns still say how many there are.
    for c in r.crack_list().unwrap_or_default() {
        let _ = write!(
            s,
            "<line class=\"crack\" x1=\"{:.2}\" y1=\"{:.2}\" x2=\"{:.2}\" \
             y2=\"{:.2}\" stroke-width=\"{:.2}\"/>",
            c.start_px.0,
            c.start_px.1,
            c.tip_px.0,
            c.tip_px.1,
            1.5 * f
        );
    }
    let _ = write!(s, "</svg>");
}

/// The card's facts (the empty ones left out) and the link to its overlay.
fn card_info(s: &mut String, r: &Measurement, overlay: Option<&str>) {
    let _ = writeln!(
        s,
        "<div class=\"info\">\n<h3>{}</h3>\n<dl>",
        escape(&r.file)
    );
    let mut item = |k: &str, v: String| {
        if !v.is_empty() {
            let _ = writeln!(s, "<dt>{k}</dt><dd>{v}</dd>");
        }
    };
    item(
        "status",
        format!("<span class=\"chip s-{0}\">{0}</span>", r.status),
    );
    item(
        "velocity",
        format!("{} mm/s", velocity_text(r.velocity_mm_s)),
    );
    if let Some(a) = r.area_mm2 {
        let se = r
            .area_se_mm2
            .map(|se| format!(" ± {se:.4} (SE)"))
            .unwrap_or_default();
        item("area", format!("{a:.4} mm²{se}"));
    } else if let (Some(r1), Some(r2)) = (r.r1_px, r.r2_px) {
        item(
            "area",
            format!("{:.1} px² (no scale)", std::f64::consts::PI * r1 * r2),
        );
    }
    if let (Some(a), Some(b)) = (r.r1_mm, r.r2_mm) {
        item("r1 / r2", format!("{a:.4} / {b:.4} mm"));
    } else if let (Some(a), Some(b)) = (r.r1_px, r.r2_px) {
        item("r1 / r2", format!("{a:.2} / {b:.2} px"));
    }
    item(
        "rim coverage",
        r.rim_coverage
            .map(|c| format!("{:.0} %", 100.0 * c))
            .unwrap_or_default(),
    );
    item("cracks", r.crack_summary().unwrap_or_default());
    item("flags", escape(&r.flags.replace(';', ", ")));
    item("message", escape(&r.message));
    let _ = writeln!(s, "</dl>");
    if let Some(href) = overlay {
        let _ = writeln!(
            s,
            "<p><a class=\"overlay\" href=\"{}\" target=\"_blank\">full overlay</a></p>",
            escape(href)
        );
    }
}

/// The Accept/Reject buttons and the note, which close the card.
fn card_decide(s: &mut String, r: &Measurement) {
    let can_accept = matches!(r.status, Status::Ok | Status::Review);
    let _ = writeln!(
        s,
        "<div class=\"decide\"><button type=\"button\" class=\"accept\"{}>Accept</button>\
         <button type=\"button\" class=\"reject\">Reject</button>\
         <input type=\"text\" class=\"note\" placeholder=\"note\" aria-label=\"note on {}\">\
         <span class=\"decision\"></span></div>\n</div>\n</article>",
        if can_accept {
            ""
        } else {
            " disabled title=\"only a measured hole (ok or review) can be accepted\""
        },
        escape(&r.file)
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::fixtures::{hole, hole_se, review};

    fn run_info() -> RunInfo {
        RunInfo {
            record: RecordedRun {
                version: "0.1.0".into(),
                git_commit: "abc123".into(),
                command_line: vec!["orifice".into(), "measure".into(), "in".into()],
                complete: true,
                started_utc: "2026-12-16T10:00:00.000Z".into(),
                finished_utc: Some("2026-12-16T10:00:02.500Z".into()),
                elapsed_s: 2.5,
                ..Default::default()
            },
            parameters: RunParameters {
                inputs: vec!["in".into()],
                out_dir: "out".into(),
                px_per_mm: Some(100.0),
                ..Default::default()
            },
        }
    }

    fn page(rows: &[Measurement], thumbs: &HashMap<String, Thumbnail>) -> String {
        let run = run_info();
        let table = crate::stats::table(rows, 0.05, run.review_rows());
        html(&ReportInput {
            rows,
            run: &run,
            table: &table,
            thumbnails: thumbs,
            overlays: &HashMap::new(),
            warnings: &[],
        })
    }

    fn tiny_thumb() -> Thumbnail {
        thumbnail(&Grey::U8(image::GrayImage::from_fn(64, 48, |x, y| {
            image::Luma([(x * 3 + y) as u8])
        })))
    }

    #[test]
    fn escaping_covers_markup_and_both_quotes() {
        assert_eq!(
            escape(r#"<a href="x">&'"#),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        assert_eq!(escape("v40/hole_1.jpg"), "v40/hole_1.jpg");
        assert_eq!(
            url_path("v40/a b#1%FF.jpg.png"),
            "v40/a%20b%231%25FF.jpg.png"
        );
        assert_eq!(url_path("Ø.png"), "%C3%98.png");
    }

    #[test]
    fn file_names_with_markup_are_escaped_everywhere() {
        let mut r = hole("<b>&\"'.jpg", Some(40.0), 2.0);
        r.message = "<script>alert(1)</script>".into();
        let page = page(&[r], &HashMap::new());
        assert!(!page.contains("<b>&"), "raw name in the page");
        assert!(!page.contains("<script>alert"), "raw message in the page");
        assert!(page.contains("data-file=\"&lt;b&gt;&amp;&quot;&#39;.jpg\""));
        assert!(page.contains("<h3>&lt;b&gt;&amp;&quot;&#39;.jpg</h3>"));
    }

    #[test]
    fn cards_put_the_frames_that_need_a_look_first() {
        let mut flagged = hole("f.jpg", Some(4.0), 2.0);
        flagged.flags = "partial_rim".into();
        let rows = vec![
            hole("ok.jpg", Some(4.0), 2.0),
            Measurement::empty("rej.jpg", Some(4.0), Status::Rejected),
            flagged,
            review("rev.jpg", Some(4.0), 2.0),
            Measurement::empty("nh.jpg", Some(4.0), Status::NoHole),
            Measurement::error("err.jpg", Some(4.0), "bad"),
            hole("ok2.jpg", Some(4.0), 2.0),
        ];
        let files: Vec<&str> = card_order(&rows)
            .into_iter()
            .map(|i| rows[i].file.as_str())
            .collect();
        assert_eq!(
            files,
            ["err.jpg", "nh.jpg", "rev.jpg", "f.jpg", "ok.jpg", "ok2.jpg", "rej.jpg"]
        );
        let page = page(&rows, &HashMap::new());
        let pos = |f: &str| page.find(&format!("data-file=\"{f}\"")).unwrap();
        assert!(pos("err.jpg") < pos("nh.jpg") && pos("ok2.jpg") < pos("rej.jpg"));
        // Only a measured hole can be accepted.
        let card = &page[pos("err.jpg")..pos("nh.jpg")];
        assert!(card.contains("class=\"accept\" disabled"), "{card}");
    }

    #[test]
    fn empty_reports_say_why_their_sections_are_empty() {
        let page0 = page(&[], &HashMap::new());
        assert!(page0.contains("No table: the run has no rows."));
        assert!(page0.contains("No plot: the run has no rows."));
        assert!(page0.contains("No frames: the run has no rows"));
        assert_eq!(page0.matches("<article").count(), 0);
        let errors = [
            Measurement::error("a.jpg", Some(4.0), "empty file"),
            Measurement::error("b.jpg", None, "not an image"),
        ];
        let page1 = page(&errors, &HashMap::new());
        assert!(page1.contains("No table: no frame has a measured hole"));
        assert!(page1.contains("No plot: no frame has a measured hole."));
        assert_eq!(page1.matches("<article").count(), 2);
        let no_v = [hole("a.jpg", None, 2.0), hole("b.jpg", None, 2.1)];
        let page2 = page(&no_v, &HashMap::new());
        assert!(page2.contains("No table: no measured frame has a velocity"));
        assert!(page2.contains("No plot: no frame has a velocity."));
        assert!(page2.contains("2 measured frame(s) have no velocity"));
    }

    #[test]
    fn thumbnails_average_blocks_and_stay_small() {
        let frame = Grey::U8(image::GrayImage::from_fn(2048, 1536, |x, y| {
            image::Luma([((x / 7 + y / 5) % 256) as u8])
        }));
        let t = thumbnail(&frame);
        assert_eq!((t.factor, t.width, t.height), (7, 292, 219));
        assert!(t.jpeg.starts_with(&[0xFF, 0xD8]) && t.jpeg.len() < 40_000);
        let decoded = image::load_from_memory(&t.jpeg).unwrap();
        assert_eq!((decoded.width(), decoded.height()), (292, 219));
        // 16-bit and float frames map full scale to 255, as Grey::to_u8 does.
        let white16 = Grey::U16(image::ImageBuffer::from_pixel(
            10,
            10,
            image::Luma([65535u16]),
        ));
        let t16 = thumbnail(&white16);
        let px = image::load_from_memory(&t16.jpeg).unwrap().to_luma8();
        assert!(px.get_pixel(5, 5)[0] > 250);
        assert_eq!(thumbnail(&frame), t, "deterministic");
    }

    #[test]
    fn the_plot_has_a_point_per_measured_frame_with_its_bar() {
        let rows = vec![
            hole_se("a.jpg", Some(4.0), 2.0, 0.01),
            hole_se("b.jpg", Some(4.0), 2.2, 0.01),
            hole("c.jpg", Some(40.0), 1.5),
            review("d.jpg", Some(40.0), 1.4),
            Measurement::empty("e.jpg", Some(40.0), Status::NoHole),
        ];
        let page = page(&rows, &HashMap::new());
        assert_eq!(page.matches("<g class=\"pt").count(), 4);
        assert!(page.contains("<g class=\"pt review\" data-card=\"c3\""));
        assert!(page.contains("a.jpg — 4 mm/s, 2.0000 mm² ± 0.0196 (1.96 SE)"));
        assert_eq!(page.matches("class=\"mean\"").count(), 2);
        assert!(page.contains("id=\"verdict\""));
    }

    fn snapshot_rows() -> Vec<Measurement> {
        let mut flagged = hole_se("v40/b & c.jpg", Some(40.0), 1.9, 0.02);
        flagged.flags = "partial_rim;low_contrast".into();
        let mut e = hole_se("v4/a.jpg", Some(4.0), 2.4, 0.02);
        e.center_x_px = Some(30.0);
        e.center_y_px = Some(20.0);
        e.r1_px = Some(12.0);
        e.r2_px = Some(9.0);
        e.angle_deg = Some(30.0);
        e.rim_coverage = Some(0.93);
        vec![
            e,
            hole_se("v4/b.jpg", Some(4.0), 2.6, 0.03),
            flagged,
            review("v40/d.jpg", Some(40.0), 1.7),
            Measurement::error("v40/<e>.jpg", Some(40.0), "not an image"),
        ]
    }

    /// The page without its embedded thumbnails, script and style: the structure a person sees.
    fn structure(page: &str) -> String {
        let mut out = String::new();
        let mut rest = page;
        // Drop the style and script bodies (their files are what they are) and the base64.
        for (open, close) in [("<style>\n", "</style>"), ("<script>\n", "</script>")] {
            if let (Some(a), Some(b)) = (rest.find(open), rest.find(close)) {
                out.push_str(&rest[..a + open.len()]);
                out.push('…');
                rest = &rest[b..];
            }
        }
        out.push_str(rest);
        let mut cleaned = String::new();
        for part in out.split("data:image/jpeg;base64,") {
            if cleaned.is_empty() {
                cleaned.push_str(part);
            } else {
                cleaned.push_str("data:image/jpeg;base64,…");
                cleaned.push_str(&part[part.find('"').unwrap_or(0)..]);
            }
        }
        cleaned
    }

    #[test]
    fn snapshot_of_a_tiny_report() {
        let rows = snapshot_rows();
        let mut thumbs = HashMap::new();
        thumbs.insert("v4/a.jpg".to_string(), tiny_thumb());
        let page = page(&rows, &thumbs);
        let mut settings = insta::Settings::clone_current();
        settings.set_prepend_module_to_snapshot(false);
        settings.bind(|| insta::assert_snapshot!("report_html_structure", structure(&page)));
    }
}
