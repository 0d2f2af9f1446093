//! Per-velocity statistics of hole areas (the paper's "Table 3") and the test of the claim that
//! the area decreases as the insertion velocity increases.
//!
//! Everything here is a pure function of the measurement rows. The numerical building blocks are
//! implemented here rather than pulled from a crate, each with its source:
//!
//! * [`ln_gamma`] — Lanczos approximation, g = 7, nine coefficients (Godfrey's set; Lanczos 1964,
//!   *SIAM J. Numer. Anal. B* 1, 86–96; as printed in Numerical Recipes 3rd ed. §6.1 and
//!   Wikipedia "Lanczos approximation"), relative error ≈ 1e-15.
//! * [`regularized_incomplete_beta`] — Numerical Recipes 3rd ed. §6.4 (`betai`), the continued
//!   fraction evaluated by the modified Lentz method (Lentz 1976; Thompson & Barnett 1986; NR §5.2).
//! * [`regularized_gamma_p`] / [`regularized_gamma_q`] — Numerical Recipes 3rd ed. §6.2 (series
//!   and Lentz continued fraction), used for the normal CDF through
//!   erfc(x) = Q(½, x²) (Abramowitz & Stegun 6.5.17 / 7.1.2).
//! * [`student_t_cdf`] — A(t|ν) via I_{ν/(ν+t²)}(ν/2, ½) (NR 3rd ed. eq. 6.14.10; Abramowitz &
//!   Stegun 26.5.27); [`student_t_quantile`] inverts it by a bracketed Newton iteration.
//! * [`jonckheere`] — Jonckheere (1954, *Biometrika* 41, 133–145), Terpstra (1952, *Indag. Math.*
//!   14, 327–333). Exact null distribution as the convolution over groups of the Mann–Whitney
//!   null distributions of group j against the union of groups 1..j−1 (these counts are
//!   independent under H0; Hollander, Wolfe & Chicken, *Nonparametric Statistical Methods*,
//!   3rd ed. 2014, §6.2), each Mann–Whitney distribution being the coefficients of the Gaussian
//!   binomial coefficient [m+n choose n]_q (Mann & Whitney 1947; Andrews, *The Theory of
//!   Partitions*, 1976, Thm 3.1). Large samples or ties: normal approximation with the tie
//!   correction of the variance (Lehmann, *Nonparametrics*, 1975, §5.3; Hollander, Wolfe & Chicken
//!   eq. 6.19), no continuity correction.
//! * [`spearman`] — Spearman's ρ as the Pearson correlation of average ranks; one-sided p-value
//!   for ρ < 0 from t = ρ·√((n−2)/(1−ρ²)) with n−2 degrees of freedom, exactly as SciPy's
//!   `scipy.stats.spearmanr(x, y, alternative="less")` does.
//! * Means use Neumaier's compensated summation (Neumaier 1974, *ZAMM* 54, 39–51) so that
//!   means of short decimal data print as the decimal they are.

use serde::Serialize;
use std::collections::HashMap;

use crate::measurement::{Measurement, Status};

/// Statistics of the hole areas at one insertion velocity.
///
/// `area_sd_mm2` is the sample standard deviation (divisor n − 1), `area_se_mm2` = SD/√n, and
/// the 95 % confidence interval of the mean is mean ± t(0.975, n − 1)·SE (always 95 %, whatever
/// the `alpha` of the trend test). The four are `None` for a group of one.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct GroupStats {
    /// Insertion velocity (mm/s); `None` for the group of rows without a velocity.
    pub velocity_mm_s: Option<f64>,
    /// Number of holes in the group.
    pub n: usize,
    /// Largest area, A_M (mm²).
    pub area_max_mm2: f64,
    /// Smallest area, A_m (mm²).
    pub area_min_mm2: f64,
    /// Mean area, A_a (mm²).
    pub area_mean_mm2: f64,
    /// Median area (mm²).
    pub area_median_mm2: f64,
    /// Sample standard deviation (mm²).
    pub area_sd_mm2: Option<f64>,
    /// Standard error of the mean (mm²).
    pub area_se_mm2: Option<f64>,
    /// Lower end of the 95 % confidence interval of the mean (mm²).
    pub ci95_low_mm2: Option<f64>,
    /// Upper end of the 95 % confidence interval of the mean (mm²).
    pub ci95_high_mm2: Option<f64>,
    /// Mean semi-major axis (mm).
    pub r1_mean_mm: f64,
    /// Mean semi-minor axis (mm).
    pub r2_mean_mm: f64,
    /// Mean over the counted holes of their own measurement standard error of the area (the
    /// rows' `area_se_mm2`; holes without one are left out of the mean); `None` when no hole
    /// has one. Set beside `area_sd_mm2`, it shows how much of the spread is the tissue's and
    /// how much the measurement's.
    #[serde(default)]
    pub frame_area_se_mm2: Option<f64>,
    /// `review` rows at this velocity, counted in `n` or not (see [`ReviewRows`]).
    #[serde(default)]
    pub n_review: usize,
    /// Mean over the counted holes with a `crack_length_mm` of a frame's total crack length
    /// (mm); frames with no crack count as 0, since that is what was measured. `None` when no
    /// hole has the column filled.
    #[serde(default)]
    pub crack_length_mean_mm: Option<f64>,
    /// Sample standard deviation of the frames' crack lengths (mm); `None` below two frames.
    #[serde(default)]
    pub crack_length_sd_mm: Option<f64>,
    /// Mean of the frames' `crack_span_mm`, the damage's extent through the hole (2·r1 with no
    /// crack), over the counted holes that have one (mm).
    #[serde(default)]
    pub crack_span_mean_mm: Option<f64>,
    /// Sample standard deviation of the frames' crack spans (mm); `None` below two frames.
    #[serde(default)]
    pub crack_span_sd_mm: Option<f64>,
    /// Share of the `n_crack_frames` frames with at least one crack (`crack_count > 0`), in %;
    /// `None` when no frame's crack search ran.
    #[serde(default)]
    pub cracked_pct: Option<f64>,
    /// Counted holes whose crack search ran (`crack_count` filled): the frames behind
    /// `cracked_pct`. Rows from before crack detection, or measured with `--no-cracks`, have
    /// empty crack columns and are left out of every crack statistic, not counted as 0.
    #[serde(default)]
    pub n_crack_frames: usize,
}

/// Whether Table 3 counts `review` rows (measured, but the evidence does not pin the ellipse
/// down) beside the `ok` ones. Excluded by default: a person should look at them first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReviewRows {
    /// Leave them out and list them with the excluded rows.
    #[default]
    Exclude,
    /// Count them like `ok` rows (`--include-review`).
    Include,
}

impl ReviewRows {
    /// Whether Table 3 counts a row of this status: `ok` always, `review` when included,
    /// nothing else.
    pub fn counts(self, status: Status) -> bool {
        match status {
            Status::Ok => true,
            Status::Review => self == ReviewRows::Include,
            Status::NoHole | Status::Rejected | Status::Error => false,
        }
    }
}

/// The test of "area decreases as velocity increases".
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trend {
    /// The Jonckheere–Terpstra statistic J = Σ_{i<j} #{(x in group i, y in group j): x < y}
    /// (+ ½ per tie), groups in ascending velocity. Large J means increasing areas; the
    /// decreasing alternative is the LOWER tail.
    pub jonckheere_statistic: f64,
    /// (J − E J)/√Var J with the tie-corrected variance; 0 when Var J = 0 (all areas equal).
    pub jonckheere_z: f64,
    /// One-sided p-value P(J ≤ J_obs) under H0 (exact or normal approximation).
    pub jonckheere_p: f64,
    /// Whether `jonckheere_p` is exact: from the exact null distribution (no ties and n ≤ 50),
    /// or 1 because every area is equal (a point-mass permutation distribution).
    pub jonckheere_exact: bool,
    /// Spearman's rank correlation of velocity and area over all holes (average ranks).
    pub spearman_rho: f64,
    /// One-sided p-value for ρ < 0 (t approximation, n − 2 df, as SciPy).
    pub spearman_p: f64,
    /// `jonckheere_p < alpha`: the decrease is significant by the Jonckheere–Terpstra test.
    pub decreasing: bool,
    /// Significance level used for `decreasing`.
    pub alpha: f64,
    /// Adjacent velocity pairs (v_i, v_{i+1}) whose mean area INCREASES from v_i to v_{i+1}.
    pub wrong_order: Vec<(f64, f64)>,
}

/// A row left out of the table, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Excluded {
    /// The input (file) the row came from.
    pub source: String,
    /// The row's `file`.
    pub file: String,
    /// The row's velocity.
    pub velocity_mm_s: Option<f64>,
    /// Why; written as its message (`status review`, `no area (no scale)`, …) in table.json.
    #[serde(serialize_with = "serialize_display")]
    pub reason: Exclusion,
}

/// Why a row is left out of the table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Exclusion {
    /// Its status does not count (`review` counts with [`ReviewRows::Include`]).
    #[error("status {0}")]
    Status(Status),
    /// An area but no semi-axes in mm.
    #[error("no r1_mm or r2_mm")]
    NoRadii,
    /// No area: the frame had no scale.
    #[error("no area (no scale)")]
    NoArea,
    /// An area or semi-axis that is infinite or NaN.
    #[error("non-finite area")]
    NonFinite,
    /// A second row of the same photo (by SHA-256), first read as `file` in `input`.
    #[error("same photo (SHA-256) as {file} in {input}")]
    SamePhoto {
        /// The first row's `file`.
        file: String,
        /// The input the first row came from.
        input: String,
    },
    /// A second row of the same `file` in the same input.
    #[error("duplicate of {file} in {input}")]
    Duplicate {
        /// The first row's `file`.
        file: String,
        /// The input the first row came from.
        input: String,
    },
}

fn serialize_display<S: serde::Serializer>(
    v: &impl std::fmt::Display,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_str(v)
}

/// Everything `orifice table` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableResult {
    /// One entry per velocity, ascending; the group without velocity (if any) last.
    pub groups: Vec<GroupStats>,
    /// The trend test; `None` when it cannot be tested (see `notes`).
    pub trend: Option<Trend>,
    /// Rows not counted.
    pub excluded: Vec<Excluded>,
    /// Warnings and explanations (duplicates, why there is no trend, degenerate cases).
    pub notes: Vec<String>,
    /// The same test on the crack span (`crack_span_mm`) of the holes that have one: the
    /// paper's claim that faster insertions tear less. `None` when no counted hole has a crack
    /// span (then no note either: the rows come from before crack detection or `--no-cracks`),
    /// or when it cannot be tested (see `notes`).
    pub crack_span_trend: Option<Trend>,
    /// Every counted hole's area, per group, aligned with `groups` (for plots; not serialised).
    #[serde(skip)]
    pub areas_by_group: Vec<Vec<f64>>,
    /// How many inputs the rows came from (where rows are listed, each names its input when
    /// there are several; not serialised, each excluded row has its `source`).
    #[serde(skip)]
    pub source_count: usize,
}

/// Group size above which the Jonckheere–Terpstra p-value uses the normal approximation.
pub const JT_EXACT_MAX_N: usize = 50;

/// [`table_from_sources`] for rows from a single input, labelled `input`: the paper's Table 3
/// (largest, smallest and mean area per velocity) with its spread and the trend test.
///
/// # Examples
/// ```
/// use orifice::measurement::{Measurement, Status};
/// use orifice::stats::{table, ReviewRows};
///
/// use std::f64::consts::PI;
///
/// // A hole's row as `measure` writes it: semi-axes in mm and A = π·r1·r2.
/// let row = |file: &str, velocity_mm_s: f64, r1_mm: f64, r2_mm: f64| {
///     let mut m = Measurement::empty(file, Some(velocity_mm_s), Status::Ok);
///     (m.r1_mm, m.r2_mm, m.area_mm2) = (Some(r1_mm), Some(r2_mm), Some(PI * r1_mm * r2_mm));
///     m
/// };
/// let rows = vec![
///     row("v4/a.jpg", 4.0, 1.0, 0.9),
///     row("v4/b.jpg", 4.0, 1.0, 0.8),
///     row("v100/a.jpg", 100.0, 0.8, 0.7),
///     row("v100/b.jpg", 100.0, 0.8, 0.6),
/// ];
/// let t = table(&rows, 0.05, ReviewRows::Exclude);
/// assert_eq!(t.groups.len(), 2);
/// assert!((t.groups[0].area_max_mm2 - PI * 0.9).abs() < 1e-12);
/// assert!((t.groups[1].area_mean_mm2 - PI * 0.8 * 0.65).abs() < 1e-12);
/// ```
pub fn table(rows: &[Measurement], alpha: f64, review: ReviewRows) -> TableResult {
    build(rows.iter().map(|r| ("input", r, None)), alpha, review)
}

/// One input of a table: a measurements file's rows and, where the run record beside it gives
/// them, the SHA-256 of each row's photo.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TableSource {
    /// How the outputs name the input (the measurements file's path).
    pub name: String,
    /// Its rows.
    pub rows: Vec<Measurement>,
    /// The photo's SHA-256 by the row's `file` (empty when unknown).
    pub photo_sha256: HashMap<String, String>,
}

/// The table of several inputs (`(source label, rows)`, e.g. one per `measurements.csv`), with
/// no photo hashes: see [`table_from_runs`].
pub fn table_from_sources(
    sources: &[(String, Vec<Measurement>)],
    alpha: f64,
    review: ReviewRows,
) -> TableResult {
    build(
        sources
            .iter()
            .flat_map(|(s, rows)| rows.iter().map(move |r| (s.as_str(), r, None))),
        alpha,
        review,
    )
}

/// The table of several inputs, each row identified by its photo (SHA-256) where that is
/// known, else by its source and `file`.
///
/// The same photo read twice (the same hash, in one source or two), or the same `file` twice in
/// one source, is counted once: the first row wins, the others are excluded as
/// `duplicate of <file> in <source>` (or `same photo (SHA-256) as <file> in <source>`) and a
/// note warns about them. Different photos of the same name in different sources (camera
/// numbering restarts every session) are all counted.
///
/// Only `ok` rows are counted, and `review` rows too with [`ReviewRows::Include`]; every other
/// row is excluded as `status <status>`.
pub fn table_from_runs(sources: &[TableSource], alpha: f64, review: ReviewRows) -> TableResult {
    build(
        sources.iter().flat_map(|s| {
            s.rows.iter().map(move |r| {
                (
                    s.name.as_str(),
                    r,
                    s.photo_sha256.get(&r.file).map(String::as_str),
                )
            })
        }),
        alpha,
        review,
    )
}

/// What makes two rows the same hole.
#[derive(PartialEq, Eq, Hash)]
enum RowId<'a> {
    /// The photo's SHA-256.
    Photo(&'a str),
    /// The source and the row's `file`, where the photo's hash is unknown.
    Named(&'a str, &'a str),
}

struct Hole {
    area: f64,
    r1: f64,
    r2: f64,
    area_se: Option<f64>,
    crack_count: Option<u32>,
    crack_length_mm: Option<f64>,
    crack_span_mm: Option<f64>,
}

/// A group's key: the velocity's bits, with −0 folded into +0; `None` = unknown velocity.
fn velocity_key(v: Option<f64>) -> (Option<u64>, Option<f64>) {
    let v = v.filter(|v| v.is_finite()).map(|v| v + 0.0);
    (v.map(f64::to_bits), v)
}

/// Table 3 of any rows: sorts the rows into velocity groups ([`sort_rows`]), then adds each
/// group's statistics and the trend tests, with the notes that say what was left out.
fn build<'a>(
    rows: impl Iterator<Item = (&'a str, &'a Measurement, Option<&'a str>)>,
    alpha: f64,
    review: ReviewRows,
) -> TableResult {
    let sorted = sort_rows(rows, review);
    let mut notes = row_notes(sorted.duplicates, sorted.reviews_counted);
    let groups = by_velocity(sorted.groups);
    let stats: Vec<GroupStats> = groups
        .iter()
        .map(|(v, h)| {
            let n_review = sorted
                .reviews
                .get(&velocity_key(*v).0)
                .copied()
                .unwrap_or(0);
            group_stats(*v, h, n_review)
        })
        .collect();
    let areas_by_group: Vec<Vec<f64>> = groups
        .iter()
        .map(|(_, h)| h.iter().map(|h| h.area).collect())
        .collect();
    let trend = area_trend(&groups, &areas_by_group, alpha, &mut notes);
    let crack_span_trend = crack_span_trend(&groups, alpha, &mut notes);
    TableResult {
        groups: stats,
        trend,
        excluded: sorted.excluded,
        notes,
        crack_span_trend,
        areas_by_group,
        source_count: sorted.sources.len(),
    }
}

/// The rows sorted into velocity groups, and what was left out on the way.
#[derive(Default)]
struct SortedRows<'a> {
    /// The rows left out, in the order read, each with its reason.
    excluded: Vec<Excluded>,
    /// The counted holes by group key ([`velocity_key`]), with the group's velocity.
    groups: HashMap<Option<u64>, (Option<f64>, Vec<Hole>)>,
    /// `review` rows by group key, counted or not (a group's `n_review`).
    reviews: HashMap<Option<u64>, usize>,
    /// `review` rows counted in n (with [`ReviewRows::Include`]).
    reviews_counted: usize,
    /// Rows left out as a second reading of a photo or `file`.
    duplicates: usize,
    /// The sources read.
    sources: std::collections::HashSet<&'a str>,
}

/// One pass over the rows: the first reading of each hole ([`RowId`]) goes into its velocity's
/// group when [`counted_hole`] takes it; every other row is excluded with its reason. Kept
/// apart from the statistics so that the rules of what counts are in one place.
fn sort_rows<'a>(
    rows: impl Iterator<Item = (&'a str, &'a Measurement, Option<&'a str>)>,
    review: ReviewRows,
) -> SortedRows<'a> {
    let mut s = SortedRows::default();
    let mut seen: HashMap<RowId, (&str, &str)> = HashMap::new();
    for (source, row, photo_sha256) in rows {
        s.sources.insert(source);
        let exclude = |reason: Exclusion| Excluded {
            source: source.to_string(),
            file: row.file.clone(),
            velocity_mm_s: row.velocity_mm_s,
            reason,
        };
        let id = match photo_sha256 {
            Some(h) => RowId::Photo(h),
            None => RowId::Named(source, row.file.as_str()),
        };
        if let Some((file, first)) = seen.get(&id) {
            let (file, input) = (file.to_string(), first.to_string());
            let reason = match id {
                RowId::Photo(_) => Exclusion::SamePhoto { file, input },
                RowId::Named(..) => Exclusion::Duplicate { file, input },
            };
            s.excluded.push(exclude(reason));
            s.duplicates += 1;
            continue;
        }
        seen.insert(id, (row.file.as_str(), source));
        let (key, v) = velocity_key(row.velocity_mm_s);
        if row.status == Status::Review {
            *s.reviews.entry(key).or_default() += 1;
        }
        let hole = match counted_hole(row, review) {
            Ok(hole) => hole,
            Err(reason) => {
                s.excluded.push(exclude(reason));
                continue;
            }
        };
        if row.status == Status::Review {
            s.reviews_counted += 1;
        }
        s.groups
            .entry(key)
            .or_insert_with(|| (v, Vec::new()))
            .1
            .push(hole);
    }
    s
}

/// The hole a row adds to its group, or the reason it is excluded: a status that does not
/// count, no area or semi-axes in mm, or a non-finite one. Non-finite standard errors and
/// crack figures are dropped rather than counted.
fn counted_hole(row: &Measurement, review: ReviewRows) -> Result<Hole, Exclusion> {
    if !review.counts(row.status) {
        return Err(Exclusion::Status(row.status));
    }
    let (Some(area), Some(r1), Some(r2)) = (row.area_mm2, row.r1_mm, row.r2_mm) else {
        return Err(if row.area_mm2.is_some() {
            Exclusion::NoRadii
        } else {
            Exclusion::NoArea
        });
    };
    if !(area.is_finite() && r1.is_finite() && r2.is_finite()) {
        return Err(Exclusion::NonFinite);
    }
    Ok(Hole {
        area,
        r1,
        r2,
        area_se: row.area_se_mm2.filter(|se| se.is_finite()),
        crack_count: row.crack_count,
        crack_length_mm: row.crack_length_mm.filter(|x| x.is_finite()),
        crack_span_mm: row.crack_span_mm.filter(|x| x.is_finite()),
    })
}

/// The table's first notes, on the rows themselves: duplicates ignored, and `review` rows
/// counted in n (so that a reader knows n is not only `ok` holes).
fn row_notes(duplicates: usize, reviews_counted: usize) -> Vec<String> {
    let mut notes = Vec::new();
    if duplicates > 0 {
        notes.push(format!(
            "warning: {duplicates} duplicate row(s) of photos already read were ignored (first kept)"
        ));
    }
    if reviews_counted > 0 {
        notes.push(format!(
            "{reviews_counted} hole(s) with status review are counted in n"
        ));
    }
    notes
}

/// The groups in the table's order: ascending velocity, the group without a velocity last.
fn by_velocity(
    groups: HashMap<Option<u64>, (Option<f64>, Vec<Hole>)>,
) -> Vec<(Option<f64>, Vec<Hole>)> {
    let mut groups: Vec<(Option<f64>, Vec<Hole>)> = groups.into_values().collect();
    groups.sort_by(|a, b| match (a.0, b.0) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    groups
}

/// The decrease test of the areas across the groups (sorted by velocity), or `None` with a
/// note saying why none can be run: no group, a group without a velocity, a single velocity.
fn area_trend(
    groups: &[(Option<f64>, Vec<Hole>)],
    areas_by_group: &[Vec<f64>],
    alpha: f64,
    notes: &mut Vec<String>,
) -> Option<Trend> {
    if groups.is_empty() {
        notes.push("no trend can be tested: no row has an area".into());
        None
    } else if groups.iter().any(|g| g.0.is_none()) {
        notes.push(
            "no trend can be tested: the insertion velocity is unknown for some holes".into(),
        );
        None
    } else if groups.len() < 2 {
        notes.push("no trend can be tested: all holes have the same velocity".into());
        None
    } else {
        let samples: Vec<(f64, &[f64])> = groups
            .iter()
            .zip(areas_by_group)
            .map(|((v, _), a)| (v.unwrap(), a.as_slice()))
            .collect();
        let (trend, note) = decrease_test(&samples, alpha, Quantity::Area);
        notes.extend(note);
        Some(trend)
    }
}

/// What a trend test is run on, for its notes.
#[derive(Clone, Copy)]
enum Quantity {
    Area,
    CrackSpan,
}

/// The test of a decrease with velocity (one-sided Jonckheere–Terpstra, Spearman's ρ < 0) of
/// one quantity, from its samples per velocity (ascending, at least two groups), with the note
/// a degenerate case calls for. `wrong_order` compares the groups' means.
fn decrease_test(samples: &[(f64, &[f64])], alpha: f64, what: Quantity) -> (Trend, Option<String>) {
    let groups: Vec<&[f64]> = samples.iter().map(|(_, x)| *x).collect();
    let jt = jonckheere(&groups);
    let (xs, ys): (Vec<f64>, Vec<f64>) = samples
        .iter()
        .flat_map(|(v, x)| x.iter().map(move |&x| (*v, x)))
        .unzip();
    let sp = spearman(&xs, &ys);
    let (plural, test) = match what {
        Quantity::Area => ("areas", "the trend statistics"),
        Quantity::CrackSpan => ("crack spans", "the crack-span trend statistics"),
    };
    let note = if jt.variance == 0.0 {
        Some(format!(
            "all {plural} are equal: {test} are degenerate (z = 0, p = 1, ρ = 0)"
        ))
    } else if sp.p_undefined {
        Some(match what {
            Quantity::Area => {
                "Spearman's p-value is undefined for fewer than 3 holes; reported as 1".into()
            }
            Quantity::CrackSpan => "Spearman's p-value of the crack-span trend is undefined for \
                                    fewer than 3 holes; reported as 1"
                .into(),
        })
    } else {
        None
    };
    let wrong_order = samples
        .windows(2)
        .filter(|w| mean(w[1].1) > mean(w[0].1))
        .map(|w| (w[0].0, w[1].0))
        .collect();
    let trend = Trend {
        jonckheere_statistic: jt.statistic,
        jonckheere_z: jt.z,
        jonckheere_p: jt.p_decreasing,
        jonckheere_exact: jt.exact,
        spearman_rho: sp.rho,
        spearman_p: sp.p_less,
        decreasing: jt.p_decreasing < alpha,
        alpha,
        wrong_order,
    };
    (trend, note)
}

/// The decrease test on the crack spans of the groups' holes that have one (groups without any
/// are left out). `None`, with no note, when no hole has a crack span; `None` with a note when
/// they do but no trend can be tested.
fn crack_span_trend(
    groups: &[(Option<f64>, Vec<Hole>)],
    alpha: f64,
    notes: &mut Vec<String>,
) -> Option<Trend> {
    let spans: Vec<(Option<f64>, Vec<f64>)> = groups
        .iter()
        .map(|(v, h)| (*v, h.iter().filter_map(|h| h.crack_span_mm).collect()))
        .filter(|(_, s): &(Option<f64>, Vec<f64>)| !s.is_empty())
        .collect();
    let why = if spans.is_empty() {
        return None;
    } else if spans.iter().any(|g| g.0.is_none()) {
        "the insertion velocity is unknown for some holes with a crack span"
    } else if spans.len() < 2 {
        "holes with a crack span have only one velocity"
    } else {
        let samples: Vec<(f64, &[f64])> = spans
            .iter()
            .map(|(v, s)| (v.unwrap(), s.as_slice()))
            .collect();
        let (trend, note) = decrease_test(&samples, alpha, Quantity::CrackSpan);
        notes.extend(note);
        return Some(trend);
    };
    notes.push(format!("no trend of crack span can be tested: {why}"));
    None
}

fn group_stats(velocity_mm_s: Option<f64>, holes: &[Hole], n_review: usize) -> GroupStats {
    let areas: Vec<f64> = holes.iter().map(|h| h.area).collect();
    let counts: Vec<u32> = holes.iter().filter_map(|h| h.crack_count).collect();
    let length = mean_and_sd(holes.iter().map(|h| h.crack_length_mm));
    let span = mean_and_sd(holes.iter().map(|h| h.crack_span_mm));
    let n = areas.len();
    let m = mean(&areas);
    let (sd, se, lo, hi) = if n >= 2 {
        let sd = sample_sd(&areas, m);
        let se = sd / (n as f64).sqrt();
        let t = student_t_quantile(0.975, (n - 1) as f64);
        (Some(sd), Some(se), Some(m - t * se), Some(m + t * se))
    } else {
        (None, None, None, None)
    };
    GroupStats {
        velocity_mm_s,
        n,
        area_max_mm2: areas.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        area_min_mm2: areas.iter().copied().fold(f64::INFINITY, f64::min),
        area_mean_mm2: m,
        area_median_mm2: median(&areas),
        area_sd_mm2: sd,
        area_se_mm2: se,
        ci95_low_mm2: lo,
        ci95_high_mm2: hi,
        r1_mean_mm: mean(&holes.iter().map(|h| h.r1).collect::<Vec<_>>()),
        r2_mean_mm: mean(&holes.iter().map(|h| h.r2).collect::<Vec<_>>()),
        frame_area_se_mm2: {
            let se: Vec<f64> = holes.iter().filter_map(|h| h.area_se).collect();
            (!se.is_empty()).then(|| mean(&se))
        },
        n_review,
        crack_length_mean_mm: length.0,
        crack_length_sd_mm: length.1,
        crack_span_mean_mm: span.0,
        crack_span_sd_mm: span.1,
        cracked_pct: (!counts.is_empty()).then(|| {
            100.0 * counts.iter().filter(|&&c| c > 0).count() as f64 / counts.len() as f64
        }),
        n_crack_frames: counts.len(),
    }
}

/// The mean and sample SD of the values present, `None` for what is undefined (no value; one
/// value for the SD), so a group without the column never reads as 0.
fn mean_and_sd(values: impl Iterator<Item = Option<f64>>) -> (Option<f64>, Option<f64>) {
    let xs: Vec<f64> = values.flatten().collect();
    if xs.is_empty() {
        return (None, None);
    }
    let m = mean(&xs);
    (Some(m), (xs.len() >= 2).then(|| sample_sd(&xs, m)))
}

/// Neumaier-compensated sum (Neumaier 1974).
pub fn sum(xs: &[f64]) -> f64 {
    let (mut s, mut c) = (0.0f64, 0.0f64);
    for &x in xs {
        let t = s + x;
        c += if s.abs() >= x.abs() {
            (s - t) + x
        } else {
            (x - t) + s
        };
        s = t;
    }
    s + c
}

/// Arithmetic mean (compensated sum); NaN for an empty slice.
pub fn mean(xs: &[f64]) -> f64 {
    sum(xs) / xs.len() as f64
}

/// Sample standard deviation (divisor n − 1) about the given mean, two-pass.
pub fn sample_sd(xs: &[f64], mean: f64) -> f64 {
    let d: Vec<f64> = xs.iter().map(|x| (x - mean) * (x - mean)).collect();
    (sum(&d) / (xs.len() as f64 - 1.0)).sqrt()
}

/// Floats ordered by IEEE 754 `totalOrder` (`total_cmp`), so a NaN has a rank like any value.
pub trait TotalOrder: Copy {
    /// `total_cmp` of the float type.
    fn total_order(&self, other: &Self) -> std::cmp::Ordering;
}

impl TotalOrder for f32 {
    fn total_order(&self, other: &Self) -> std::cmp::Ordering {
        self.total_cmp(other)
    }
}

impl TotalOrder for f64 {
    fn total_order(&self, other: &Self) -> std::cmp::Ordering {
        self.total_cmp(other)
    }
}

/// The value of rank `k` (0-based, ascending) of `v`, by selection in O(n), not by sorting;
/// `v` is reordered. The one implementation behind every median and percentile of the crate.
///
/// Panics if `k >= v.len()`.
pub fn select_rank<T: TotalOrder>(v: &mut [T], k: usize) -> T {
    *v.select_nth_unstable_by(k, T::total_order).1
}

/// The upper median of `v` (rank n/2: the middle value, or the upper of the two), by
/// selection; `v` is reordered. Panics on an empty slice.
pub fn upper_median<T: TotalOrder>(v: &mut [T]) -> T {
    let mid = v.len() / 2;
    select_rank(v, mid)
}

/// Median (mean of the two middle values for even n); NaN for an empty slice.
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    // By selection, not sorting: the values of rank m (and m − 1) are the same either way, and
    // this runs on every pixel of the reduced image.
    let mut s = xs.to_vec();
    let m = s.len() / 2;
    let upper = select_rank(&mut s, m);
    let left = &s[..m];
    if xs.len() % 2 == 1 {
        upper
    } else {
        let lower = left
            .iter()
            .copied()
            .max_by(f64::total_cmp)
            .expect("an even count of at least 2 leaves a lower half");
        0.5 * (lower + upper)
    }
}

/// How [`percentile`] takes a quantile that falls between two order statistics. The names
/// are NumPy's `method`s of `numpy.percentile`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PercentileRule {
    /// Linear interpolation between the values of ranks ⌊h⌋ and ⌈h⌉, h = q·(n − 1): NumPy's
    /// default `linear`, definition 7 of Hyndman & Fan (1996, *Am. Stat.* 50, 361–365).
    Linear,
    /// The value of rank ⌊q·(n − 1)⌋: always one of the values (NumPy's `lower`).
    Lower,
}

/// The `q`-quantile (0 ≤ q ≤ 1) of `values`, given in any order, taken by `rule`; NaN for an
/// empty slice. By selection ([`select_rank`], O(n)), not by sorting: values are ranked by
/// `total_cmp`, so the result is that of sorting them with `total_cmp` and reading the rank.
///
/// # Panics
/// If `q` is above 1 (a rank past the last value).
///
/// # Examples
/// ```
/// use orifice::stats::{percentile, PercentileRule};
///
/// let xs = [4.0, 1.0, 3.0, 2.0];
/// assert_eq!(percentile(&xs, 0.5, PercentileRule::Linear), 2.5);
/// assert_eq!(percentile(&xs, 0.5, PercentileRule::Lower), 2.0);
/// assert_eq!(percentile(&[0.0f32, 10.0], 0.9, PercentileRule::Lower), 0.0);
/// assert!(percentile::<f64>(&[], 0.5, PercentileRule::Linear).is_nan());
/// ```
pub fn percentile<T: TotalOrder + Into<f64>>(values: &[T], q: f64, rule: PercentileRule) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    let h = (v.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let low: f64 = select_rank(&mut v, lo).into();
    match rule {
        PercentileRule::Lower => low,
        PercentileRule::Linear => {
            // After the selection every value right of `lo` ranks above it: the smallest of
            // them is the value of rank lo + 1.
            let high: f64 = if (h.ceil() as usize) == lo {
                low
            } else {
                v[lo + 1..]
                    .iter()
                    .copied()
                    .min_by(T::total_order)
                    .expect("rank ⌈h⌉ ≤ n − 1 leaves a value right of ⌊h⌋")
                    .into()
            };
            low + (high - low) * (h - lo as f64)
        }
    }
}

/// The running median of a circular sequence over ±`half` neighbours, skipping missing values;
/// `None` where a value is missing or its window holds no more than `half` values. A sorted
/// window slides along (one removal and one insertion a step), so it costs O(n·half), not a
/// selection per sample.
pub fn running_median_circular(values: &[Option<f64>], half: usize) -> Vec<Option<f64>> {
    let n = values.len();
    if n == 0 {
        return Vec::new();
    }
    let half = half.min((n - 1) / 2);
    let at = |i: isize| values[i.rem_euclid(n as isize) as usize];
    let mut window: Vec<f64> = (-(half as isize)..=half as isize).filter_map(at).collect();
    window.sort_by(f64::total_cmp);
    let mut out = Vec::with_capacity(n);
    for i in 0..n as isize {
        if i > 0 {
            if let Some(v) = at(i - 1 - half as isize) {
                let k = window.partition_point(|w| w.total_cmp(&v).is_lt());
                window.remove(k);
            }
            if let Some(v) = at(i + half as isize) {
                let k = window.partition_point(|w| w.total_cmp(&v).is_lt());
                window.insert(k, v);
            }
        }
        let m = window.len();
        out.push((values[i as usize].is_some() && m > half).then(|| {
            if m % 2 == 1 {
                window[m / 2]
            } else {
                0.5 * (window[m / 2 - 1] + window[m / 2])
            }
        }));
    }
    out
}

/// Robust standard deviation: 1.4826 × the median absolute deviation from the median, which is
/// the SD for Gaussian scatter and ignores a minority of outliers. NaN for an empty slice.
pub fn mad_sigma(xs: &[f64]) -> f64 {
    let m = median(xs);
    let deviations: Vec<f64> = xs.iter().map(|x| (x - m).abs()).collect();
    1.4826 * median(&deviations)
}

// ---------------------------------------------------------------------------------------------
// Special functions
// ---------------------------------------------------------------------------------------------

/// ln Γ(x) for x > 0: Lanczos approximation, g = 7, n = 9 (Godfrey's coefficients), with the
/// reflection formula below ½.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Γ(x)Γ(1−x) = π / sin(πx)
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).abs().ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, &c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

const EPS: f64 = 1e-16;
const FPMIN: f64 = 1e-300;

/// Continued fraction for the incomplete beta function by the modified Lentz method
/// (Numerical Recipes 3rd ed. §6.4, `betacf`).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    let qab = a + b;
    let qap = a + 1.0;
    let qam = a - 1.0;
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < FPMIN {
        d = FPMIN;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..100_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < FPMIN {
            d = FPMIN;
        }
        c = 1.0 + aa / c;
        if c.abs() < FPMIN {
            c = FPMIN;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < FPMIN {
            d = FPMIN;
        }
        c = 1.0 + aa / c;
        if c.abs() < FPMIN {
            c = FPMIN;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() <= EPS {
            break;
        }
    }
    h
}

/// The regularized incomplete beta function I_x(a, b) (Numerical Recipes 3rd ed. §6.4).
pub fn regularized_incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    incomplete_beta_xy(a, b, x, 1.0 - x)
}

/// I_x(a, b) given both x and y = 1 − x, so a caller that knows y more precisely than 1 − x
/// (x near 1) keeps its digits.
fn incomplete_beta_xy(a: f64, b: f64, x: f64, y: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if y <= 0.0 {
        return 1.0;
    }
    let ln_bt = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * y.ln();
    let bt = ln_bt.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        bt * beta_cf(a, b, x) / a
    } else {
        1.0 - bt * beta_cf(b, a, y) / b
    }
}

/// Regularized lower incomplete gamma P(a, x) (Numerical Recipes 3rd ed. §6.2).
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x < a + 1.0 {
        gamma_series(a, x)
    } else {
        1.0 - gamma_cf(a, x)
    }
}

/// Regularized upper incomplete gamma Q(a, x) = 1 − P(a, x).
pub fn regularized_gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        1.0
    } else if x < a + 1.0 {
        1.0 - gamma_series(a, x)
    } else {
        gamma_cf(a, x)
    }
}

fn gamma_series(a: f64, x: f64) -> f64 {
    let mut ap = a;
    let mut del = 1.0 / a;
    let mut s = del;
    for _ in 0..100_000 {
        ap += 1.0;
        del *= x / ap;
        s += del;
        if del.abs() < s.abs() * EPS {
            break;
        }
    }
    s * (-x + a * x.ln() - ln_gamma(a)).exp()
}

fn gamma_cf(a: f64, x: f64) -> f64 {
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / FPMIN;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..100_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < FPMIN {
            d = FPMIN;
        }
        c = b + an / c;
        if c.abs() < FPMIN {
            c = FPMIN;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() <= EPS {
            break;
        }
    }
    (-x + a * x.ln() - ln_gamma(a)).exp() * h
}

/// Standard normal CDF Φ(z) = ½·erfc(−z/√2), with erfc(u) = Q(½, u²) for u ≥ 0.
pub fn normal_cdf(z: f64) -> f64 {
    if z.is_nan() {
        return f64::NAN;
    }
    let u = z / std::f64::consts::SQRT_2;
    if u <= 0.0 {
        0.5 * regularized_gamma_q(0.5, u * u)
    } else {
        1.0 - 0.5 * regularized_gamma_q(0.5, u * u)
    }
}

/// Upper tail P(T > |t|) of Student's t with `df` degrees of freedom: ½·I_{ν/(ν+t²)}(ν/2, ½).
fn student_t_upper_tail_abs(t: f64, df: f64) -> f64 {
    if t.is_infinite() {
        return 0.0;
    }
    let t2 = t * t;
    // Near t = 0, x = df/(df + t²) rounds towards 1 and 1 − x computed from it loses its
    // digits; t²/(df + t²) is the same number without the cancellation.
    0.5 * incomplete_beta_xy(0.5 * df, 0.5, df / (df + t2), t2 / (df + t2))
}

/// CDF of Student's t distribution with `df` > 0 degrees of freedom.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = student_t_upper_tail_abs(t, df);
    if t < 0.0 {
        tail
    } else {
        1.0 - tail
    }
}

fn student_t_pdf(t: f64, df: f64) -> f64 {
    let ln_c =
        ln_gamma(0.5 * (df + 1.0)) - ln_gamma(0.5 * df) - 0.5 * (df * std::f64::consts::PI).ln();
    (ln_c - 0.5 * (df + 1.0) * (t * t / df).ln_1p()).exp()
}

/// Quantile t(p, df) of Student's t distribution, 0 < p < 1, df > 0.
///
/// Solves P(T > t) = 1 − p (working on the tail avoids cancellation) by Newton's method kept
/// inside a bisection bracket, to machine precision.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    let valid = p > 0.0 && p < 1.0 && df > 0.0; // false for NaN too
    if !valid {
        return f64::NAN;
    }
    if p == 0.5 {
        return 0.0;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, df);
    }
    let q = 1.0 - p; // target upper tail, < 0.5
    let f = |t: f64| student_t_upper_tail_abs(t, df) - q; // decreasing in t ≥ 0
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while f(hi) > 0.0 {
        lo = hi;
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    let mut t = 0.5 * (lo + hi);
    for _ in 0..200 {
        let ft = f(t);
        if ft == 0.0 {
            return t;
        }
        if ft > 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        // d/dt tail = −pdf(t)
        let newton = t + ft / student_t_pdf(t, df);
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - t).abs() <= 4.0 * f64::EPSILON * t.abs() || hi - lo <= f64::EPSILON * hi {
            return next;
        }
        t = next;
    }
    t
}

// ---------------------------------------------------------------------------------------------
// Rank statistics
// ---------------------------------------------------------------------------------------------

/// Ranks 1..n with ties given the average of the ranks they span.
pub fn average_ranks(xs: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..xs.len()).collect();
    idx.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut ranks = vec![0.0; xs.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && xs[idx[j + 1]] == xs[idx[i]] {
            j += 1;
        }
        let r = 0.5 * ((i + 1) + (j + 1)) as f64;
        for &k in &idx[i..=j] {
            ranks[k] = r;
        }
        i = j + 1;
    }
    ranks
}

/// Spearman's rank correlation and its one-sided p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spearman {
    /// ρ; defined as 0 when either variable is constant (ρ is 0/0 there).
    pub rho: f64,
    /// P-value for the alternative ρ < 0: the Student-t CDF at t = ρ√((n−2)/(1−ρ²)), n − 2 df
    /// (SciPy's `spearmanr(..., alternative="less")`). 1 when ρ is undefined or n < 3.
    pub p_less: f64,
    /// True when n < 3, where the t approximation has no degrees of freedom.
    pub p_undefined: bool,
}

/// Spearman's ρ between `x` and `y` (same length) with average ranks for ties.
pub fn spearman(x: &[f64], y: &[f64]) -> Spearman {
    assert_eq!(x.len(), y.len(), "spearman: x and y differ in length");
    let n = x.len();
    let (rx, ry) = (average_ranks(x), average_ranks(y));
    let (mx, my) = (mean(&rx), mean(&ry));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (rx[i] - mx, ry[i] - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if n < 3 || sxx == 0.0 || syy == 0.0 {
        let rho = if sxx == 0.0 || syy == 0.0 || n < 2 {
            0.0
        } else {
            (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0)
        };
        return Spearman {
            rho,
            p_less: 1.0,
            p_undefined: n < 3,
        };
    }
    let rho = (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0);
    let df = (n - 2) as f64;
    let t = rho * (df / ((rho + 1.0) * (1.0 - rho))).sqrt();
    let p_less = if t.is_nan() {
        1.0
    } else if t == f64::NEG_INFINITY {
        0.0
    } else if t == f64::INFINITY {
        1.0
    } else {
        student_t_cdf(t, df)
    };
    Spearman {
        rho,
        p_less,
        p_undefined: false,
    }
}

/// Result of the Jonckheere–Terpstra test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jonckheere {
    /// J = Σ_{i<j} (#{x_i < x_j} + ½ #{x_i = x_j}) over groups in the given order.
    pub statistic: f64,
    /// E J under H0 = (N² − Σ n_i²)/4.
    pub mean: f64,
    /// Var J under H0, tie-corrected.
    pub variance: f64,
    /// (J − E J)/√Var J; 0 when Var J = 0.
    pub z: f64,
    /// P(J ≤ J_obs): one-sided p-value for a DECREASING trend over the given group order.
    pub p_decreasing: f64,
    /// P(J ≥ J_obs): one-sided p-value for an increasing trend.
    pub p_increasing: f64,
    /// Whether the p-values are exact: no ties and N ≤ [`JT_EXACT_MAX_N`], or every value tied
    /// (the permutation distribution is then a point mass and both p-values are exactly 1).
    pub exact: bool,
}

/// The Jonckheere–Terpstra test over `groups` in the order given (ascending velocity).
///
/// Exact null distribution when there are no ties and N ≤ [`JT_EXACT_MAX_N`]; otherwise the
/// normal approximation with the tie-corrected variance (Hollander, Wolfe & Chicken eq. 6.19):
///
/// Var J = [N(N−1)(2N+5) − Σ nᵢ(nᵢ−1)(2nᵢ+5) − Σ tⱼ(tⱼ−1)(2tⱼ+5)]/72
///       + [Σ nᵢ(nᵢ−1)(nᵢ−2)]·[Σ tⱼ(tⱼ−1)(tⱼ−2)] / [36 N(N−1)(N−2)]
///       + [Σ nᵢ(nᵢ−1)]·[Σ tⱼ(tⱼ−1)] / [8 N(N−1)]
///
/// with tⱼ the sizes of the tie groups. When every value is tied Var J = 0, J equals its mean
/// and every permutation gives the same J, so the permutation p-values are both 1 (z = 0).
pub fn jonckheere(groups: &[&[f64]]) -> Jonckheere {
    let mut j = 0.0;
    for (a, ga) in groups.iter().enumerate() {
        for gb in &groups[a + 1..] {
            for &x in ga.iter() {
                for &y in gb.iter() {
                    if x < y {
                        j += 1.0;
                    } else if x == y {
                        j += 0.5;
                    }
                }
            }
        }
    }
    let sizes: Vec<f64> = groups.iter().map(|g| g.len() as f64).collect();
    let all: Vec<f64> = groups.iter().flat_map(|g| g.iter().copied()).collect();
    let n = all.len() as f64;
    let mut sorted = all.clone();
    sorted.sort_by(f64::total_cmp);
    let mut ties: Vec<f64> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let mut k = i;
        while k + 1 < sorted.len() && sorted[k + 1] == sorted[i] {
            k += 1;
        }
        ties.push((k - i + 1) as f64);
        i = k + 1;
    }
    let has_ties = ties.iter().any(|&t| t > 1.0);
    let mean = (n * n - sizes.iter().map(|s| s * s).sum::<f64>()) / 4.0;
    let f3 = |v: f64| v * (v - 1.0) * (2.0 * v + 5.0);
    let mut var = (f3(n)
        - sizes.iter().map(|&s| f3(s)).sum::<f64>()
        - ties.iter().map(|&t| f3(t)).sum::<f64>())
        / 72.0;
    if n >= 3.0 {
        var += sizes.iter().map(|s| s * (s - 1.0) * (s - 2.0)).sum::<f64>()
            * ties.iter().map(|t| t * (t - 1.0) * (t - 2.0)).sum::<f64>()
            / (36.0 * n * (n - 1.0) * (n - 2.0));
    }
    if n >= 2.0 {
        var += sizes.iter().map(|s| s * (s - 1.0)).sum::<f64>()
            * ties.iter().map(|t| t * (t - 1.0)).sum::<f64>()
            / (8.0 * n * (n - 1.0));
    }
    // Rounding can leave a tiny residue where the exact value is 0.
    if var <= 1e-12 * (n * n * n).max(1.0) {
        var = 0.0;
    }
    let z = if var > 0.0 {
        (j - mean) / var.sqrt()
    } else {
        0.0
    };
    let exact = var == 0.0 || (!has_ties && all.len() <= JT_EXACT_MAX_N);
    let (p_dec, p_inc) = if var == 0.0 {
        (1.0, 1.0)
    } else if exact {
        let sizes: Vec<usize> = groups.iter().map(|g| g.len()).collect();
        let pmf = jonckheere_null_pmf(&sizes);
        let jo = j.round() as usize;
        let lower: f64 = pmf[..=jo].iter().sum();
        let upper: f64 = pmf[jo..].iter().sum();
        (lower.min(1.0), upper.min(1.0))
    } else {
        (normal_cdf(z), normal_cdf(-z))
    };
    Jonckheere {
        statistic: j,
        mean,
        variance: var,
        z,
        p_decreasing: p_dec,
        p_increasing: p_inc,
        exact,
    }
}

/// Coefficients of the Gaussian binomial [m+n choose n]_q: the number of arrangements of m x's
/// and n y's with exactly u pairs (x before y), u = 0..=m·n (Mann & Whitney 1947).
///
/// Built as Π_{i=1..n} (1 − q^{m+i}) / (1 − q^i); every partial product is itself a Gaussian
/// binomial, so the polynomial divisions are exact in integers.
pub fn mann_whitney_counts(m: usize, n: usize) -> Vec<u128> {
    let deg = m * n;
    let mut c = vec![0i128; deg + 1];
    c[0] = 1;
    for i in 1..=n {
        let a = m + i;
        // multiply by (1 − q^a)
        for k in (a..=deg).rev() {
            c[k] -= c[k - a];
        }
        // divide by (1 − q^i): c[k] += c[k − i], ascending
        for k in i..=deg {
            c[k] += c[k - i];
        }
    }
    c.into_iter().map(|v| v as u128).collect()
}

/// Exact null distribution of J for groups of the given sizes (in order): the probability of
/// J = 0, 1, …, Σ_{i<j} nᵢnⱼ, as the convolution over j of the Mann–Whitney distributions of
/// group j against the union of groups 1..j−1.
pub fn jonckheere_null_pmf(sizes: &[usize]) -> Vec<f64> {
    let mut pmf = vec![1.0f64];
    let mut before = 0usize;
    for &nj in sizes {
        if before > 0 && nj > 0 {
            let counts = mann_whitney_counts(before, nj);
            let total: f64 = counts.iter().map(|&c| c as f64).sum();
            let mw: Vec<f64> = counts.iter().map(|&c| c as f64 / total).collect();
            let mut next = vec![0.0; pmf.len() + mw.len() - 1];
            for (a, &pa) in pmf.iter().enumerate() {
                if pa == 0.0 {
                    continue;
                }
                for (b, &pb) in mw.iter().enumerate() {
                    next[a + b] += pa * pb;
                }
            }
            pmf = next;
        }
        before += nj;
    }
    pmf
}

/// The running upper median of `xs` over ±`half` neighbours, the window cut short at both ends
/// (no wrap, no padding): output i is the value of rank ⌊m/2⌋ of the m values in
/// `xs[i − half ..= i + half]` ∩ `xs`, so it is always one of the inputs (the upper of the two
/// middle values where a shortened window holds an even count). A sorted window slides along,
/// one removal and one insertion a step, in the order of [`f64::total_cmp`].
pub fn running_upper_median(xs: &[f64], half: usize) -> Vec<f64> {
    let n = xs.len();
    let insert = |window: &mut Vec<f64>, v: f64| {
        let k = window.partition_point(|w| w.total_cmp(&v).is_lt());
        window.insert(k, v);
    };
    let mut window: Vec<f64> = Vec::with_capacity(2 * half + 1);
    for &v in &xs[..half.min(n)] {
        insert(&mut window, v);
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        if let Some(&v) = xs.get(i + half) {
            insert(&mut window, v);
        }
        if i > half {
            let v = xs[i - half - 1];
            let k = window.partition_point(|w| w.total_cmp(&v).is_lt());
            window.remove(k);
        }
        out.push(window[window.len() / 2]);
    }
    out
}

/// Test data shared by the statistics and exporter tests.
#[cfg(test)]
pub(crate) mod fixtures {
    use crate::measurement::{Measurement, Status};

    /// Areas (mm²) of 10 holes per velocity with exactly the extremes and means of the paper's
    /// Table 3 (4 mm/s: 3.33, 2.45, 2.834; 40: 3.19, 2.24, 2.78; 80: 2.40, 2.15, 2.30;
    /// 100: 1.95, 1.22, 1.718). The same numbers are in tests/fixtures/make_stats_reference.py.
    pub const PAPER: [(f64, [f64; 10]); 4] = [
        (
            4.0,
            [3.33, 2.45, 2.61, 2.67, 2.74, 2.79, 2.86, 2.91, 2.97, 3.01],
        ),
        (
            40.0,
            [3.19, 2.24, 2.52, 2.63, 2.71, 2.78, 2.83, 2.88, 2.95, 3.07],
        ),
        (
            80.0,
            [2.40, 2.15, 2.19, 2.23, 2.27, 2.30, 2.33, 2.36, 2.38, 2.39],
        ),
        (
            100.0,
            [1.95, 1.22, 1.51, 1.62, 1.69, 1.74, 1.80, 1.86, 1.88, 1.91],
        ),
    ];

    /// An `ok` row with the given area, axis ratio 0.8 (r2 = 0.8·r1, π·r1·r2 = area).
    pub fn hole(file: &str, v: Option<f64>, area: f64) -> Measurement {
        let mut m = Measurement::empty(file, v, Status::Ok);
        let r1 = (area / (std::f64::consts::PI * 0.8)).sqrt();
        m.px_per_mm = Some(100.0);
        m.r1_px = Some(r1 * 100.0);
        m.r2_px = Some(0.8 * r1 * 100.0);
        m.r1_mm = Some(r1);
        m.r2_mm = Some(0.8 * r1);
        m.area_mm2 = Some(area);
        m
    }

    pub fn paper_rows() -> Vec<Measurement> {
        let mut rows = Vec::new();
        for (v, areas) in PAPER {
            for (i, &a) in areas.iter().enumerate() {
                rows.push(hole(&format!("v{v}/hole{:02}.jpg", i + 1), Some(v), a));
            }
        }
        rows
    }

    /// [`hole`] with a measurement standard error of its area.
    pub fn hole_se(file: &str, v: Option<f64>, area: f64, area_se_mm2: f64) -> Measurement {
        let mut m = hole(file, v, area);
        m.area_se_mm2 = Some(area_se_mm2);
        m
    }

    /// [`hole`] whose crack search found `count` cracks of `length_mm` in all, the damage
    /// spanning `span_mm` through the hole.
    pub fn cracked(
        file: &str,
        v: Option<f64>,
        area: f64,
        count: u32,
        length_mm: f64,
        span_mm: f64,
    ) -> Measurement {
        let mut m = hole(file, v, area);
        m.crack_count = Some(count);
        m.crack_length_mm = Some(length_mm);
        m.crack_span_mm = Some(span_mm);
        m
    }

    /// Three velocities of cracked holes whose spans fall with velocity, and a velocity whose
    /// rows have no crack columns (measured before crack detection).
    pub fn crack_rows() -> Vec<Measurement> {
        vec![
            cracked("v4/a.jpg", Some(4.0), 2.8, 2, 1.2, 3.6),
            cracked("v4/b.jpg", Some(4.0), 2.9, 1, 0.8, 3.2),
            cracked("v4/c.jpg", Some(4.0), 2.7, 0, 0.0, 2.0),
            cracked("v40/a.jpg", Some(40.0), 2.5, 1, 0.5, 2.6),
            cracked("v40/b.jpg", Some(40.0), 2.4, 0, 0.0, 1.9),
            cracked("v80/a.jpg", Some(80.0), 2.2, 0, 0.0, 1.8),
            cracked("v80/b.jpg", Some(80.0), 2.1, 0, 0.0, 1.7),
            hole("v100/a.jpg", Some(100.0), 1.7),
            hole("v100/b.jpg", Some(100.0), 1.8),
        ]
    }

    /// A `review` hole (measured, with an area).
    pub fn review(file: &str, v: Option<f64>, area: f64) -> Measurement {
        let mut m = hole(file, v, area);
        m.status = Status::Review;
        m.message = "low rim coverage".into();
        m
    }

    /// Two inputs: a group of one (10 mm/s), a normal group (two of its holes with a
    /// measurement SE), a review row, a rejected row, a no-hole row, an error row, a row without
    /// scale, and a file measured in both inputs.
    pub fn edge_sources() -> Vec<(String, Vec<Measurement>)> {
        let mut no_hole = Measurement::empty("20/c.jpg", Some(20.0), Status::NoHole);
        no_hole.message = "no hole found".into();
        let err = Measurement::error("20/d.jpg", Some(20.0), "cannot decode");
        let mut no_scale = Measurement::empty("20/e.jpg", Some(20.0), Status::Ok);
        no_scale.r1_px = Some(120.0);
        no_scale.r2_px = Some(100.0);
        let mut rejected = hole("20/h.jpg", Some(20.0), 0.5);
        rejected.status = Status::Rejected;
        let first = vec![
            hole("10/a.jpg", Some(10.0), 2.5),
            hole_se("20/a.jpg", Some(20.0), 2.25, 0.02),
            hole_se("20/b.jpg", Some(20.0), 2.0, 0.04),
            no_hole,
            err,
        ];
        // 20/a.jpg in both runs is two photos; 20/f.jpg twice in one run is one.
        let second = vec![
            hole("20/f.jpg", Some(20.0), 1.5),
            hole("20/f.jpg", Some(20.0), 9.0),
            no_scale,
            review("20/g.jpg", Some(20.0), 1.0),
            rejected,
        ];
        vec![
            ("run1/measurements.csv".to_string(), first),
            ("run2/measurements.csv".to_string(), second),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::*;
    use super::*;
    use proptest::prelude::*;
    use serde_json::Value;

    proptest! {
        #[test]
        fn the_sliding_running_median_is_the_median_of_each_window(
            values in proptest::collection::vec(proptest::option::weighted(0.8, -100.0f64..100.0), 1..80),
            half in 0usize..12,
        ) {
            let got = running_median_circular(&values, half);
            let n = values.len();
            let h = half.min((n - 1) / 2);
            for i in 0..n {
                let window: Vec<f64> = (0..=2 * h)
                    .filter_map(|k| values[(i + n + k - h) % n])
                    .collect();
                let want = (values[i].is_some() && window.len() > h).then(|| median(&window));
                prop_assert_eq!(got[i], want, "at {}", i);
            }
        }
    }

    #[test]
    fn mad_sigma_is_the_sd_of_gaussian_scatter_and_ignores_outliers() {
        // Quantiles of a unit Gaussian at (k + 0.5)/n: their MAD-SD is 1 to within the grid.
        let n = 2001;
        let mut xs: Vec<f64> = (0..n)
            .map(|k| normal_quantile_for_test((k as f64 + 0.5) / n as f64))
            .collect();
        assert!((mad_sigma(&xs) - 1.0).abs() < 0.01, "{}", mad_sigma(&xs));
        xs.extend([1e6; 100]);
        assert!((mad_sigma(&xs) - 1.0).abs() < 0.1);
        assert!(mad_sigma(&[]).is_nan());
    }

    /// The Gaussian quantile by bisection of [`normal_cdf`].
    fn normal_quantile_for_test(p: f64) -> f64 {
        let (mut lo, mut hi) = (-10.0, 10.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if normal_cdf(mid) < p {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    fn reference() -> Value {
        serde_json::from_str(include_str!("../tests/fixtures/stats_reference.json")).unwrap()
    }

    fn f(v: &Value) -> f64 {
        v.as_f64().unwrap()
    }

    #[track_caller]
    fn close(got: f64, want: f64, rel: f64) {
        let ok = if want == 0.0 {
            got.abs() <= rel
        } else {
            ((got - want) / want).abs() <= rel
        };
        assert!(ok, "got {got:e}, want {want:e} (rel. tol. {rel:e})");
    }

    #[test]
    fn t_quantiles_known_values() {
        for (df, want) in [
            (1.0, 12.7062),
            (9.0, 2.2622),
            (29.0, 2.0452),
            (1000.0, 1.9623),
        ] {
            let t = student_t_quantile(0.975, df);
            assert!((t - want).abs() < 5e-5, "df {df}: {t}");
        }
        assert_eq!(student_t_quantile(0.5, 3.0), 0.0);
        assert!(student_t_quantile(1.0, 3.0).is_nan());
    }

    #[test]
    fn t_quantiles_match_scipy() {
        for c in reference()["t_ppf"].as_array().unwrap() {
            let got = student_t_quantile(f(&c["p"]), f(&c["df"]));
            close(got, f(&c["value"]), 1e-9);
        }
    }

    #[test]
    fn t_cdf_and_normal_cdf_match_scipy() {
        let r = reference();
        for c in r["t_cdf"].as_array().unwrap() {
            close(student_t_cdf(f(&c["t"]), f(&c["df"])), f(&c["value"]), 1e-9);
        }
        for c in r["norm_cdf"].as_array().unwrap() {
            close(normal_cdf(f(&c["z"])), f(&c["value"]), 1e-9);
        }
    }

    #[test]
    fn ln_gamma_known_values() {
        close(ln_gamma(1.0), 0.0, 1e-14);
        close(ln_gamma(0.5), std::f64::consts::PI.sqrt().ln(), 1e-14);
        close(ln_gamma(10.0), (362_880.0f64).ln(), 1e-14);
        close(ln_gamma(0.1), 2.252_712_651_734_206, 1e-13);
    }

    #[test]
    fn spearman_matches_scipy() {
        for c in reference()["spearman"].as_array().unwrap() {
            let xs: Vec<f64> = c["x"].as_array().unwrap().iter().map(f).collect();
            let ys: Vec<f64> = c["y"].as_array().unwrap().iter().map(f).collect();
            let s = spearman(&xs, &ys);
            close(s.rho, f(&c["rho"]), 1e-9);
            close(s.p_less, f(&c["p_less"]), 1e-6);
        }
    }

    fn groups_of(v: &Value) -> Vec<Vec<f64>> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|g| g.as_array().unwrap().iter().map(f).collect())
            .collect()
    }

    fn jt_of(v: &Value) -> Jonckheere {
        let g = groups_of(v);
        let slices: Vec<&[f64]> = g.iter().map(|g| g.as_slice()).collect();
        jonckheere(&slices)
    }

    #[test]
    fn jonckheere_exact_matches_brute_force_and_dp() {
        let r = reference();
        let jt = &r["jonckheere"];
        let tiny = jt_of(&jt["tiny"]["groups"]);
        assert!(tiny.exact);
        assert_eq!(tiny.statistic, f(&jt["tiny"]["brute_force"]["statistic"]));
        close(
            tiny.p_decreasing,
            f(&jt["tiny"]["brute_force"]["p_decreasing"]),
            1e-9,
        );
        close(
            tiny.p_increasing,
            f(&jt["tiny"]["brute_force"]["p_increasing"]),
            1e-9,
        );
        close(tiny.z, f(&jt["tiny"]["normal"]["z"]), 1e-9);
        for (key, sizes) in [
            ("null_counts_2_3_3", [2, 3, 3]),
            ("null_counts_6_6_6", [6, 6, 6]),
        ] {
            let counts: Vec<f64> = jt[key].as_array().unwrap().iter().map(f).collect();
            let total: f64 = counts.iter().sum();
            let pmf = jonckheere_null_pmf(&sizes);
            assert_eq!(pmf.len(), counts.len());
            for (p, c) in pmf.iter().zip(&counts) {
                close(*p, c / total, 1e-12);
            }
        }
    }

    #[test]
    fn jonckheere_ties_use_the_permutation_variance() {
        let r = reference();
        let t = &r["jonckheere"]["tiny_tied"];
        let jt = jt_of(&t["groups"]);
        assert!(!jt.exact);
        close(jt.statistic, f(&t["brute_force"]["statistic"]), 1e-12);
        close(jt.mean, f(&t["brute_force"]["perm_mean"]), 1e-12);
        close(jt.variance, f(&t["brute_force"]["perm_variance"]), 1e-12);
        close(jt.z, f(&t["normal"]["z"]), 1e-9);
        close(jt.p_decreasing, f(&t["normal"]["p_decreasing"]), 1e-6);
    }

    #[test]
    fn jonckheere_large_samples_use_the_normal_approximation() {
        let r = reference();
        let l = &r["jonckheere"]["large_tie_free"];
        let jt = jt_of(&l["groups"]);
        assert!(!jt.exact);
        close(jt.statistic, f(&l["normal"]["statistic"]), 1e-12);
        close(jt.variance, f(&l["normal"]["variance"]), 1e-12);
        close(jt.z, f(&l["normal"]["z"]), 1e-9);
        close(jt.p_decreasing, f(&l["normal"]["p_decreasing"]), 1e-6);
        close(jt.p_increasing, f(&l["normal"]["p_increasing"]), 1e-6);
    }

    /// Hollander, Wolfe & Chicken (2014), Example 6.2: J = 79, P = 0.0231 (tie-free exact
    /// distribution for sizes 6, 6, 6) and 0.0207 (tie-corrected normal approximation).
    #[test]
    fn jonckheere_textbook_example() {
        let r = reference();
        let hw = &r["jonckheere"]["hollander_wolfe_6_2"];
        let jt = jt_of(&hw["groups"]);
        assert_eq!(jt.statistic, 79.0);
        assert!(!jt.exact, "the data are tied");
        close(jt.p_increasing, f(&hw["normal"]["p_increasing"]), 1e-6);
        assert_eq!(format!("{:.4}", jt.p_increasing), "0.0207");
        let pmf = jonckheere_null_pmf(&[6, 6, 6]);
        let upper: f64 = pmf[79..].iter().sum();
        close(upper, f(&hw["exact_tie_free_p_increasing"]), 1e-9);
        assert_eq!(format!("{upper:.4}"), "0.0231");
    }

    #[test]
    fn paper_table_matches_reference_and_is_decreasing() {
        let r = reference();
        let t = table(&paper_rows(), 0.05, ReviewRows::Exclude);
        assert_eq!(t.groups.len(), 4);
        for (g, want) in t.groups.iter().zip(r["paper_groups"].as_array().unwrap()) {
            assert_eq!(g.velocity_mm_s, Some(f(&want["velocity"])));
            assert_eq!(g.n, 10);
            close(g.area_max_mm2, f(&want["max"]), 1e-12);
            close(g.area_min_mm2, f(&want["min"]), 1e-12);
            close(g.area_mean_mm2, f(&want["mean"]), 1e-12);
            close(g.area_median_mm2, f(&want["median"]), 1e-12);
            close(g.area_sd_mm2.unwrap(), f(&want["sd"]), 1e-9);
            close(g.area_se_mm2.unwrap(), f(&want["se"]), 1e-9);
            close(g.ci95_low_mm2.unwrap(), f(&want["ci95_low"]), 1e-9);
            close(g.ci95_high_mm2.unwrap(), f(&want["ci95_high"]), 1e-9);
        }
        let means: Vec<String> = t
            .groups
            .iter()
            .map(|g| format!("{:.3}", g.area_mean_mm2))
            .collect();
        assert_eq!(means, ["2.834", "2.780", "2.300", "1.718"]);
        let tr = t.trend.as_ref().unwrap();
        let jr = &r["jonckheere"]["paper"];
        assert!(tr.jonckheere_exact);
        assert_eq!(tr.jonckheere_statistic, f(&jr["exact"]["statistic"]));
        close(tr.jonckheere_p, f(&jr["exact"]["p_decreasing"]), 1e-9);
        close(tr.jonckheere_z, f(&jr["normal"]["z"]), 1e-9);
        let sp = &r["spearman"].as_array().unwrap()[4];
        close(tr.spearman_rho, f(&sp["rho"]), 1e-9);
        close(tr.spearman_p, f(&sp["p_less"]), 1e-6);
        assert!(tr.decreasing);
        assert!(tr.wrong_order.is_empty());
        assert!(t.excluded.is_empty() && t.notes.is_empty());
    }

    #[test]
    fn group_of_one_has_no_spread() {
        let t = table(&[hole("a.jpg", Some(4.0), 2.0)], 0.05, ReviewRows::Exclude);
        let g = &t.groups[0];
        assert_eq!((g.n, g.area_mean_mm2, g.area_median_mm2), (1, 2.0, 2.0));
        assert!(g.area_sd_mm2.is_none() && g.area_se_mm2.is_none());
        assert!(g.ci95_low_mm2.is_none() && g.ci95_high_mm2.is_none());
        assert!(t.trend.is_none());
        assert!(t.notes[0].contains("same velocity"), "{:?}", t.notes);
    }

    #[test]
    fn no_velocity_forms_one_group_without_trend() {
        let rows: Vec<_> = (0..4)
            .map(|i| hole(&format!("{i}.jpg"), None, 1.0 + i as f64))
            .collect();
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        assert_eq!(t.groups.len(), 1);
        assert_eq!(t.groups[0].velocity_mm_s, None);
        assert_eq!(t.groups[0].n, 4);
        assert!(t.trend.is_none());
        assert!(t.notes[0].contains("velocity is unknown"));
        // Mixed: the unknown group comes last and still blocks the test.
        let mut mixed = paper_rows();
        mixed.push(hole("x.jpg", None, 2.0));
        let t = table(&mixed, 0.05, ReviewRows::Exclude);
        assert_eq!(t.groups.last().unwrap().velocity_mm_s, None);
        assert!(t.trend.is_none());
    }

    #[test]
    fn all_equal_areas_are_degenerate_not_nan() {
        let mut rows = Vec::new();
        for v in [4.0, 40.0, 80.0] {
            for i in 0..3 {
                rows.push(hole(&format!("{v}/{i}.jpg"), Some(v), 2.0));
            }
        }
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        let tr = t.trend.unwrap();
        assert_eq!(tr.jonckheere_statistic, 13.5);
        assert_eq!((tr.jonckheere_z, tr.jonckheere_p), (0.0, 1.0));
        assert_eq!((tr.spearman_rho, tr.spearman_p), (0.0, 1.0));
        assert!(!tr.decreasing && tr.jonckheere_exact);
        assert!(tr.wrong_order.is_empty());
        assert_eq!(t.groups[0].area_sd_mm2, Some(0.0));
        assert!(t.notes.iter().any(|n| n.contains("degenerate")));
    }

    #[test]
    fn rows_are_told_apart_by_source_and_photo_not_by_name() {
        let source = |name: &str, rows: Vec<Measurement>, hashes: &[(&str, &str)]| TableSource {
            name: name.into(),
            rows,
            photo_sha256: hashes
                .iter()
                .map(|(f, h)| (f.to_string(), h.to_string()))
                .collect(),
        };
        let day = |area: f64| vec![hole("v4/hole_0000.jpg", Some(4.0), area)];
        // Two sessions, two photos of the same name: both counted.
        let t = table_from_runs(
            &[source("day1", day(2.0), &[]), source("day2", day(3.0), &[])],
            0.05,
            ReviewRows::Exclude,
        );
        assert_eq!(t.groups[0].n, 2);
        assert!(t.excluded.is_empty() && t.notes.iter().all(|n| !n.contains("duplicate")));
        // The same photo in two runs (same hash, whatever the name): counted once.
        let mut renamed = day(2.0);
        renamed[0].file = "v4/copy.jpg".into();
        let t = table_from_runs(
            &[
                source("day1", day(2.0), &[("v4/hole_0000.jpg", "ab12")]),
                source("again", renamed, &[("v4/copy.jpg", "ab12")]),
            ],
            0.05,
            ReviewRows::Exclude,
        );
        assert_eq!(t.groups[0].n, 1);
        assert_eq!(t.excluded.len(), 1);
        assert_eq!(t.excluded[0].source, "again");
        assert_eq!(
            t.excluded[0].reason.to_string(),
            "same photo (SHA-256) as v4/hole_0000.jpg in day1"
        );
        assert!(
            t.notes[0].starts_with("warning: 1 duplicate"),
            "{:?}",
            t.notes
        );
    }

    #[test]
    fn exclusions_and_duplicates() {
        let t = table_from_sources(&edge_sources(), 0.05, ReviewRows::Exclude);
        let reasons: Vec<(&str, &Exclusion)> = t
            .excluded
            .iter()
            .map(|e| (e.file.as_str(), &e.reason))
            .collect();
        let duplicate = Exclusion::Duplicate {
            file: "20/f.jpg".into(),
            input: "run2/measurements.csv".into(),
        };
        assert_eq!(
            reasons,
            [
                ("20/c.jpg", &Exclusion::Status(Status::NoHole)),
                ("20/d.jpg", &Exclusion::Status(Status::Error)),
                ("20/f.jpg", &duplicate),
                ("20/e.jpg", &Exclusion::NoArea),
                ("20/g.jpg", &Exclusion::Status(Status::Review)),
                ("20/h.jpg", &Exclusion::Status(Status::Rejected)),
            ]
        );
        let messages: Vec<String> = t.excluded.iter().map(|e| e.reason.to_string()).collect();
        assert_eq!(
            messages[..4],
            [
                "status no_hole",
                "status error",
                "duplicate of 20/f.jpg in run2/measurements.csv",
                "no area (no scale)",
            ]
        );
        assert_eq!(t.excluded[2].source, "run2/measurements.csv");
        assert_eq!(t.groups.len(), 2);
        assert_eq!(t.groups[0].n, 1);
        assert_eq!(t.groups[1].n, 3);
        close(t.groups[1].area_mean_mm2, (2.25 + 2.0 + 1.5) / 3.0, 1e-15);
        assert_eq!((t.groups[0].n_review, t.groups[1].n_review), (0, 1));
        assert!(t.notes[0].starts_with("warning: 1 duplicate"));
        assert_eq!(t.notes.len(), 1, "{:?}", t.notes);
        let tr = t.trend.unwrap();
        // 10 mm/s: 2.5 is above all three at 20 mm/s: J = 0, the most decreasing arrangement.
        assert_eq!(tr.jonckheere_statistic, 0.0);
        close(tr.jonckheere_p, 0.25, 1e-12);
        assert!(!tr.decreasing);
    }

    #[test]
    fn review_rows_are_left_out_unless_included() {
        let rows = vec![
            hole("4/a.jpg", Some(4.0), 2.0),
            hole("4/b.jpg", Some(4.0), 3.0),
            review("4/c.jpg", Some(4.0), 1.0),
            review("40/a.jpg", Some(40.0), 1.5),
        ];
        let out = table(&rows, 0.05, ReviewRows::Exclude);
        assert_eq!(out.groups.len(), 1, "40 mm/s has only a review row");
        let g = &out.groups[0];
        assert_eq!((g.n, g.n_review, g.area_min_mm2), (2, 1, 2.0));
        let listed: Vec<(&str, &Exclusion)> = out
            .excluded
            .iter()
            .map(|e| (e.file.as_str(), &e.reason))
            .collect();
        let review = Exclusion::Status(Status::Review);
        assert_eq!(listed, [("4/c.jpg", &review), ("40/a.jpg", &review)]);
        assert!(out.notes.iter().all(|n| !n.contains("review")));

        let with = table(&rows, 0.05, ReviewRows::Include);
        assert_eq!(with.groups.len(), 2);
        let (g4, g40) = (&with.groups[0], &with.groups[1]);
        assert_eq!((g4.n, g4.n_review, g4.area_min_mm2), (3, 1, 1.0));
        assert_eq!((g40.n, g40.n_review), (1, 1));
        assert!(with.excluded.is_empty());
        assert!(
            with.notes
                .iter()
                .any(|n| n.starts_with("2 hole(s) with status review")),
            "{:?}",
            with.notes
        );
    }

    #[test]
    fn rejected_rows_are_always_left_out() {
        let mut r = hole("4/r.jpg", Some(4.0), 9.0);
        r.status = Status::Rejected;
        let rows = vec![hole("4/a.jpg", Some(4.0), 2.0), r];
        for review in [ReviewRows::Exclude, ReviewRows::Include] {
            let t = table(&rows, 0.05, review);
            assert_eq!((t.groups[0].n, t.groups[0].area_max_mm2), (1, 2.0));
            assert_eq!(t.excluded[0].reason, Exclusion::Status(Status::Rejected));
        }
    }

    #[test]
    fn the_frame_se_is_the_mean_over_the_holes_that_have_one() {
        let rows = vec![
            hole_se("a", Some(4.0), 2.0, 0.01),
            hole_se("b", Some(4.0), 2.2, 0.03),
            hole("c", Some(4.0), 2.4),
            hole("d", Some(40.0), 2.4),
        ];
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        close(t.groups[0].frame_area_se_mm2.unwrap(), 0.02, 1e-12);
        assert_eq!(t.groups[1].frame_area_se_mm2, None);
        // Only counted holes: an excluded review row's SE does not enter the mean.
        let mut rows = rows;
        let mut big = review("e", Some(4.0), 2.0);
        big.area_se_mm2 = Some(1.0);
        rows.push(big);
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        close(t.groups[0].frame_area_se_mm2.unwrap(), 0.02, 1e-12);
        let t = table(&rows, 0.05, ReviewRows::Include);
        close(t.groups[0].frame_area_se_mm2.unwrap(), 1.04 / 3.0, 1e-12);
    }

    #[test]
    fn the_cdf_near_zero_keeps_its_digits_for_large_df() {
        let (p, df) = (0.5000209489590312, 1391.944973796229);
        let t = student_t_quantile(p, df);
        assert!(
            (student_t_cdf(t, df) - p).abs() < 1e-12,
            "{}",
            student_t_cdf(t, df) - p
        );
    }

    #[test]
    fn crack_statistics_count_only_frames_with_crack_columns() {
        let t = table(&crack_rows(), 0.05, ReviewRows::Exclude);
        let g = &t.groups;
        // 4 mm/s: lengths 1.2, 0.8, 0 (a frame without a crack is a measured 0): mean 2/3,
        // SD √((1.44 + 0.64 + 0 − 3·(⅔)²)/2) = √(1.12/3) ≈ 0.6110; spans 3.6, 3.2, 2.0:
        // mean 8.8/3, SD √((12.96 + 10.24 + 4 − 77.44/3)/2) = √(2.08/3) ≈ 0.8327; 2 of 3
        // frames cracked.
        close(g[0].crack_length_mean_mm.unwrap(), 2.0 / 3.0, 1e-12);
        close(
            g[0].crack_length_sd_mm.unwrap(),
            (1.12f64 / 3.0).sqrt(),
            1e-12,
        );
        close(g[0].crack_span_mean_mm.unwrap(), 8.8 / 3.0, 1e-12);
        close(
            g[0].crack_span_sd_mm.unwrap(),
            (2.08f64 / 3.0).sqrt(),
            1e-12,
        );
        close(g[0].cracked_pct.unwrap(), 200.0 / 3.0, 1e-12);
        assert_eq!((g[0].n, g[0].n_crack_frames), (3, 3));
        // 80 mm/s: no crack in either frame: 0 mm and 0 %, measured, not missing.
        assert_eq!(g[2].crack_length_mean_mm, Some(0.0));
        assert_eq!(g[2].cracked_pct, Some(0.0));
        // 100 mm/s: frames from before crack detection: no crack statistic, not 0.
        assert_eq!(g[3].n, 2);
        assert_eq!(g[3].n_crack_frames, 0);
        assert_eq!(
            (
                g[3].crack_length_mean_mm,
                g[3].crack_span_mean_mm,
                g[3].cracked_pct
            ),
            (None, None, None)
        );
        // A group of one crack frame has a mean and no SD.
        let mut rows = crack_rows();
        rows.push(cracked("v100/c.jpg", Some(100.0), 1.6, 1, 0.3, 1.5));
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        let g = &t.groups[3];
        assert_eq!((g.n, g.n_crack_frames), (3, 1));
        assert_eq!(
            (g.crack_length_mean_mm, g.crack_length_sd_mm),
            (Some(0.3), None)
        );
        assert_eq!(g.cracked_pct, Some(100.0));
        // An excluded review row's cracks are not counted.
        let mut rows = crack_rows();
        let mut r = cracked("v80/c.jpg", Some(80.0), 2.0, 3, 9.0, 9.0);
        r.status = Status::Review;
        rows.push(r);
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        assert_eq!(t.groups[2].crack_length_mean_mm, Some(0.0));
    }

    #[test]
    fn the_trend_test_runs_on_the_crack_span_too() {
        let t = table(&crack_rows(), 0.05, ReviewRows::Exclude);
        let tr = t.crack_span_trend.clone().unwrap();
        // Spans by velocity (100 mm/s has none and is left out): [3.6, 3.2, 2.0], [2.6, 1.9],
        // [1.8, 1.7]. J counts pairs (earlier group, later group) with the earlier smaller:
        // 4 vs 40: only 2.0 < 2.6 → 1; 4 vs 80: 0; 40 vs 80: 0. J = 1 of 16 pairs.
        assert_eq!(tr.jonckheere_statistic, 1.0);
        let samples: [&[f64]; 3] = [&[3.6, 3.2, 2.0], &[2.6, 1.9], &[1.8, 1.7]];
        let jt = jonckheere(&samples);
        assert_eq!(tr.jonckheere_p, jt.p_decreasing);
        assert!(tr.decreasing && tr.spearman_rho < -0.8, "{tr:?}");
        assert!(tr.wrong_order.is_empty());
        // The area trend is the area's own: all four groups.
        let areas: [&[f64]; 4] = [&[2.8, 2.9, 2.7], &[2.5, 2.4], &[2.2, 2.1], &[1.7, 1.8]];
        assert_eq!(
            t.trend.unwrap().jonckheere_p,
            jonckheere(&areas).p_decreasing
        );
        // No crack columns at all: no crack trend and no note about it.
        let t = table(&paper_rows(), 0.05, ReviewRows::Exclude);
        assert!(t.crack_span_trend.is_none());
        assert!(
            !t.notes.iter().any(|n| n.contains("crack")),
            "{:?}",
            t.notes
        );
        // Crack spans at one velocity only: a note says why there is no test.
        let rows: Vec<Measurement> = crack_rows()
            .into_iter()
            .filter(|r| r.velocity_mm_s != Some(40.0) && r.velocity_mm_s != Some(80.0))
            .collect();
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        assert!(t.crack_span_trend.is_none() && t.trend.is_some());
        assert!(
            t.notes
                .contains(&"no trend of crack span can be tested: holes with a crack span have only one velocity".to_string()),
            "{:?}",
            t.notes
        );
    }

    #[test]
    fn wrong_order_lists_increasing_neighbours() {
        let mut rows = Vec::new();
        for (v, a) in [(1.0, [3.0, 3.1]), (2.0, [3.5, 3.6]), (3.0, [1.0, 1.1])] {
            for (i, x) in a.iter().enumerate() {
                rows.push(hole(&format!("{v}/{i}"), Some(v), *x));
            }
        }
        let t = table(&rows, 0.05, ReviewRows::Exclude);
        assert_eq!(t.trend.unwrap().wrong_order, vec![(1.0, 2.0)]);
    }

    #[test]
    fn percentiles_interpolate_or_take_the_lower_value() {
        assert_eq!(
            percentile(&[1.0, 2.0, 3.0, 4.0], 0.5, PercentileRule::Linear),
            2.5
        );
        assert!((percentile(&[0.0, 10.0], 0.9, PercentileRule::Linear) - 9.0).abs() < 1e-12);
        assert_eq!(percentile(&[10.0, 0.0], 0.9, PercentileRule::Lower), 0.0);
        assert_eq!(
            percentile(&[3.0f32, 1.0, 2.0], 1.0, PercentileRule::Lower),
            3.0
        );
        assert!(percentile::<f32>(&[], 0.5, PercentileRule::Lower).is_nan());
    }

    proptest! {
        /// Both rules read the sorted values at rank q·(n − 1), bit for bit, for f64 and f32.
        #[test]
        fn percentile_reads_the_sorted_values(xs in proptest::collection::vec(
            -1e6f64..1e6, 1..40), q in 0.0f64..=1.0) {
            let mut sorted = xs.clone();
            sorted.sort_by(f64::total_cmp);
            let h = q * (sorted.len() - 1) as f64;
            let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
            let lower = percentile(&xs, q, PercentileRule::Lower);
            prop_assert_eq!(lower, sorted[lo]);
            let linear = percentile(&xs, q, PercentileRule::Linear);
            prop_assert_eq!(linear, sorted[lo] + (sorted[hi] - sorted[lo]) * (h - lo as f64));
            prop_assert!(sorted[lo] <= linear && linear <= sorted[hi]);
            let single: Vec<f32> = xs.iter().map(|&x| x as f32).collect();
            let mut single_sorted = single.clone();
            single_sorted.sort_by(f32::total_cmp);
            prop_assert_eq!(
                percentile(&single, q, PercentileRule::Lower),
                f64::from(single_sorted[lo])
            );
        }

        /// The median by selection is the sorted list's middle (or the mean of its two
        /// middles), bit for bit, with repeated values too.
        #[test]
        fn median_is_the_middle_of_the_sorted_values(xs in proptest::collection::vec(
            prop_oneof![-1e6f64..1e6, (0i32..5).prop_map(f64::from)], 1..60)) {
            let mut sorted = xs.clone();
            sorted.sort_by(f64::total_cmp);
            let m = sorted.len() / 2;
            let expected = if sorted.len() % 2 == 1 {
                sorted[m]
            } else {
                0.5 * (sorted[m - 1] + sorted[m])
            };
            prop_assert_eq!(median(&xs).to_bits(), expected.to_bits());
        }

        /// Every rank by selection is the sorted list's element at that rank, in f32 as in f64.
        #[test]
        fn select_rank_is_the_sorted_lists_element(xs in proptest::collection::vec(
            prop_oneof![-1e6f32..1e6, (0i16..5).prop_map(f32::from)], 1..60), pick in 0.0f64..1.0) {
            let mut sorted = xs.clone();
            sorted.sort_by(f32::total_cmp);
            let k = ((xs.len() - 1) as f64 * pick) as usize;
            prop_assert_eq!(select_rank(&mut xs.clone(), k).to_bits(), sorted[k].to_bits());
            prop_assert_eq!(
                upper_median(&mut xs.clone()).to_bits(),
                sorted[xs.len() / 2].to_bits()
            );
        }

        #[test]
        fn quantile_inverts_cdf(p in 0.001f64..0.999, df in 0.5f64..2000.0) {
            // (Once failed at p = 0.5000209, df = 1392: 1 − x cancelled near t = 0.)
            // ln Γ of large arguments limits I_x to ~1e-12 absolute for df ~ 1000.
            let t = student_t_quantile(p, df);
            prop_assert!((student_t_cdf(t, df) - p).abs() < 1e-10);
        }

        #[test]
        fn jt_pmf_is_a_symmetric_distribution(sizes in proptest::collection::vec(0usize..7, 1..5)) {
            let pmf = jonckheere_null_pmf(&sizes);
            let total: f64 = pmf.iter().sum();
            prop_assert!((total - 1.0).abs() < 1e-12);
            for k in 0..pmf.len() {
                prop_assert!((pmf[k] - pmf[pmf.len() - 1 - k]).abs() < 1e-12);
            }
        }

        #[test]
        fn jt_tails_are_consistent(a in proptest::collection::vec(0.0f64..1.0, 1..6),
                                   b in proptest::collection::vec(0.0f64..1.0, 1..6),
                                   c in proptest::collection::vec(0.0f64..1.0, 1..6)) {
            let jt = jonckheere(&[&a, &b, &c]);
            prop_assert!(jt.p_decreasing > 0.0 && jt.p_decreasing <= 1.0);
            prop_assert!(jt.p_increasing > 0.0 && jt.p_increasing <= 1.0);
            if jt.exact {
                // The two tails overlap in exactly the point mass at J_obs.
                prop_assert!(jt.p_decreasing + jt.p_increasing >= 1.0 - 1e-12);
            }
            // Reversing the group order mirrors J about its mean.
            let rev = jonckheere(&[&c, &b, &a]);
            prop_assert!((rev.statistic - (2.0 * jt.mean - jt.statistic)).abs() < 1e-9);
            prop_assert!((rev.p_increasing - jt.p_decreasing).abs() < 1e-9);
        }
    }

    proptest! {
        #[test]
        fn the_running_upper_median_is_the_upper_median_of_each_cut_window(
            values in proptest::collection::vec(-100.0f64..100.0, 0..60),
            half in 0usize..10,
        ) {
            let got = running_upper_median(&values, half);
            prop_assert_eq!(got.len(), values.len());
            for (i, g) in got.iter().enumerate() {
                let a = i.saturating_sub(half);
                let b = (i + half + 1).min(values.len());
                let mut window = values[a..b].to_vec();
                window.sort_by(f64::total_cmp);
                prop_assert_eq!(g.to_bits(), window[window.len() / 2].to_bits());
            }
        }
    }

    #[test]
    fn the_running_upper_median_ignores_a_lone_spike_and_keeps_the_ends() {
        let xs = [1.0, 2.0, 50.0, 3.0, 4.0, 5.0];
        assert_eq!(
            running_upper_median(&xs, 1),
            vec![2.0, 2.0, 3.0, 4.0, 4.0, 5.0]
        );
        assert_eq!(running_upper_median(&xs, 0), xs.to_vec());
    }
}
