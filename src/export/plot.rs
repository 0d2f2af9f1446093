//! The area–velocity plot of `orifice table`: every hole as a point (with a deterministic
//! horizontal jitter so equal velocities do not overlap), and beside each cloud the group mean
//! with its 95 % confidence interval as an error bar.
//!
//! Text is laid out with the embedded DejaVu Sans Mono (registered with plotters' `ab_glyph`
//! font table), so PNG output is identical on every machine. SVG output names the family
//! `DejaVu Sans Mono` in its `<text>` elements; set [`PlotOptions::svg_embed_font`] to carry the
//! font inside the SVG (≈ 450 kB) so that viewers without it render the same glyphs.

use super::base64;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

use crate::stats::TableResult;

/// The embedded font (DejaVu Sans Mono; licence in `fonts/LICENSE-DejaVu.txt`).
pub use super::FONT_TTF as FONT;
/// The family name under which [`FONT`] is registered with plotters.
pub const FONT_FAMILY: &str = "DejaVu Sans Mono";

const POINT: RGBColor = RGBColor(31, 119, 180);
const MEAN: RGBColor = RGBColor(200, 40, 30);
const INK: RGBColor = RGBColor(30, 30, 30);

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotFormat {
    /// Scalable vector graphics (text as `<text>` elements).
    Svg,
    /// 8-bit RGB PNG.
    Png,
}

impl PlotFormat {
    /// The format for a file extension (`svg`, `png`; case-insensitive).
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext.to_ascii_lowercase().as_str() {
            "svg" => Some(PlotFormat::Svg),
            "png" => Some(PlotFormat::Png),
            _ => None,
        }
    }

    /// The format of a plot file, from its extension.
    ///
    /// # Errors
    /// [`UnknownPlotFormat`] (which says which extensions work) for any other extension.
    pub fn for_path(path: &std::path::Path) -> Result<Self, UnknownPlotFormat> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Self::from_extension(ext).ok_or_else(|| UnknownPlotFormat {
            extension: ext.to_string(),
        })
    }
}

/// A plot file's extension is neither `.svg` nor `.png`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the plot file must end in .svg or .png")]
pub struct UnknownPlotFormat {
    /// The extension given (empty for none).
    pub extension: String,
}

/// How to draw the plot.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// SVG or PNG.
    pub format: PlotFormat,
    /// Title above the plot; none by default.
    pub title: Option<String>,
    /// Width and height in pixels (SVG user units).
    pub size: (u32, u32),
    /// SVG only: embed the font as a base64 `@font-face` so the text looks the same everywhere.
    pub svg_embed_font: bool,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            format: PlotFormat::Svg,
            title: None,
            size: (900, 600),
            svg_embed_font: false,
        }
    }
}

/// Why a plot could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// `areas_by_group` must have one list per group of the table.
    #[error("{areas} area lists for {groups} groups")]
    Mismatch {
        /// Groups in the table.
        groups: usize,
        /// Area lists given.
        areas: usize,
    },
    /// No group has a velocity, so there is nothing to put on the velocity axis.
    #[error("no hole has a known insertion velocity; nothing to plot against velocity")]
    NoVelocity,
    /// The plot size is zero or too large.
    #[error("invalid plot size {0}×{1}")]
    Size(u32, u32),
    /// The embedded font could not be registered.
    #[error("the embedded font could not be loaded")]
    Font,
    /// Drawing failed.
    #[error("drawing the plot failed: {0}")]
    Draw(String),
    /// PNG encoding failed.
    #[error("encoding the PNG failed: {0}")]
    Encode(String),
}

fn register_font() -> Result<(), PlotError> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK.get_or_init(|| {
        // Also under "sans-serif", plotters' default family, so no text can fall through to an
        // unregistered (and so failing) font.
        [FONT_FAMILY, "sans-serif"]
            .iter()
            .all(|name| plotters::style::register_font(name, FontStyle::Normal, FONT).is_ok())
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

fn draw_err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Plot area (mm²) against velocity (mm/s).
///
/// `areas_by_group[i]` holds every counted hole's area of `t.groups[i]` (as
/// [`TableResult::areas_by_group`] does). A group without velocity cannot be placed on the
/// velocity axis and is left out (error [`PlotError::NoVelocity`] if that leaves nothing).
/// Groups of one have no interval: only their mean is marked.
pub fn plot(
    t: &TableResult,
    areas_by_group: &[Vec<f64>],
    opts: &PlotOptions,
) -> Result<Vec<u8>, PlotError> {
    if areas_by_group.len() != t.groups.len() {
        return Err(PlotError::Mismatch {
            groups: t.groups.len(),
            areas: areas_by_group.len(),
        });
    }
    let (w, h) = opts.size;
    if w < 200 || h < 150 || w > 10_000 || h > 10_000 {
        return Err(PlotError::Size(w, h));
    }
    register_font()?;
    let layout = Layout::new(t, areas_by_group)?;
    render(
        opts,
        |root| draw(root, &layout, opts.title.as_deref()),
        |root| draw(root, &layout, opts.title.as_deref()),
    )
}

/// Draw into an SVG or a PNG (through the glyph fix) by `opts.format`. Plotters' backends are
/// different types, so the drawing comes twice, once per backend; both are the same generic
/// function at the call site.
fn render(
    opts: &PlotOptions,
    svg: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<(), PlotError>,
    png: impl FnOnce(&DrawingArea<GlyphFix<BitMapBackend>, Shift>) -> Result<(), PlotError>,
) -> Result<Vec<u8>, PlotError> {
    let (w, h) = opts.size;
    match opts.format {
        PlotFormat::Svg => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, (w, h)).into_drawing_area();
                svg(&root)?;
                root.present().map_err(draw_err)?;
            }
            if opts.svg_embed_font {
                s = embed_font(&s);
            }
            Ok(s.into_bytes())
        }
        PlotFormat::Png => {
            let mut buf = vec![0u8; w as usize * h as usize * 3];
            {
                let root =
                    GlyphFix(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
                png(&root)?;
                root.present().map_err(draw_err)?;
            }
            let mut out = Vec::new();
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new(&mut out)
                .write_image(&buf, w, h, image::ExtendedColorType::Rgb8)
                .map_err(|e| PlotError::Encode(e.to_string()))?;
            Ok(out)
        }
    }
}

/// One curve of a line chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Marked points (e.g. rupture), drawn as filled dots.
    pub marks: Vec<(f64, f64)>,
}

/// One panel of line charts side by side.
#[derive(Debug, Clone)]
pub struct LinePanel {
    /// Panel title.
    pub title: String,
    /// X-axis label (with unit).
    pub x_label: String,
    /// Y-axis label (with unit).
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
}

const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Line charts, one panel per entry, side by side (the simulator's force curves).
pub fn line_panels(panels: &[LinePanel], opts: &PlotOptions) -> Result<Vec<u8>, PlotError> {
    let (w, h) = opts.size;
    if w < 200 || h < 150 || w > 10_000 || h > 10_000 {
        return Err(PlotError::Size(w, h));
    }
    register_font()?;
    render(
        opts,
        |root| draw_panels(root, panels),
        |root| draw_panels(root, panels),
    )
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[LinePanel],
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(draw_err)?;
    let font = |size: f64| (FONT_FAMILY, size).into_font().color(&INK);
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        let pts = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().chain(&s.marks));
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, 0f64, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !(x0 < x1 && y0 < y1) {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = 0.05 * (y1 - y0);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, font(18.0))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1 + pad)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .axis_desc_style(font(15.0))
            .label_style(font(13.0))
            .axis_style(INK)
            .bold_line_style(INK.mix(0.10))
            .light_line_style(TRANSPARENT)
            .draw()
            .map_err(draw_err)?;
        for (i, s) in panel.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    Color::stroke_width(&c, 2),
                ))
                .map_err(draw_err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], Color::stroke_width(&c, 2))
                });
            chart
                .draw_series(
                    s.marks
                        .iter()
                        .map(|&(x, y)| Circle::new((x, y), 5, c.filled())),
                )
                .map_err(draw_err)?;
        }
        chart
            .configure_series_labels()
            .label_font(font(13.0))
            .background_style(WHITE.mix(0.9))
            .border_style(INK.mix(0.3))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

struct Group {
    v: f64,
    areas: Vec<f64>,
    mean: f64,
    ci: Option<(f64, f64)>,
}

/// Positions in data units.
struct Layout {
    groups: Vec<Group>,
    x: (f64, f64),
    y: (f64, f64),
    /// Half-width of the jitter band.
    jitter: f64,
    /// Offset of the error bar to the right of its velocity.
    bar_dx: f64,
}

impl Layout {
    fn new(t: &TableResult, areas_by_group: &[Vec<f64>]) -> Result<Self, PlotError> {
        let groups: Vec<Group> = t
            .groups
            .iter()
            .zip(areas_by_group)
            .filter_map(|(g, a)| {
                Some(Group {
                    v: g.velocity_mm_s?,
                    areas: a.clone(),
                    mean: g.area_mean_mm2,
                    ci: g.ci95_low_mm2.zip(g.ci95_high_mm2),
                })
            })
            .collect();
        if groups.is_empty() {
            return Err(PlotError::NoVelocity);
        }
        let vmin = groups.iter().map(|g| g.v).fold(f64::INFINITY, f64::min);
        let vmax = groups.iter().map(|g| g.v).fold(f64::NEG_INFINITY, f64::max);
        let x0 = if vmin >= 0.0 {
            0.0
        } else {
            vmin - 0.05 * (vmax - vmin).max(1.0)
        };
        let span = (vmax - x0).max(1.0);
        let mut vs: Vec<f64> = groups.iter().map(|g| g.v).collect();
        vs.sort_by(f64::total_cmp);
        let min_gap = vs.windows(2).map(|w| w[1] - w[0]).fold(span, f64::min);
        let jitter = (0.15 * min_gap).min(0.02 * span);
        let bar_dx = 1.7 * jitter;
        let x1 = vmax + bar_dx + 2.0 * jitter + 0.04 * span;

        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for g in &groups {
            for &a in g.areas.iter().chain([g.mean].iter()) {
                lo = lo.min(a);
                hi = hi.max(a);
            }
            if let Some((l, h)) = g.ci {
                lo = lo.min(l);
                hi = hi.max(h);
            }
        }
        let y0 = if lo >= 0.0 {
            0.0
        } else {
            lo - 0.05 * (hi - lo)
        };
        let mut y1 = hi + 0.08 * (hi - y0);
        if y1 <= y0 {
            y1 = y0 + 1.0;
        }
        Ok(Layout {
            groups,
            x: (x0, x1),
            y: (y0, y1),
            jitter,
            bar_dx,
        })
    }
}

/// Deterministic jitter in [−1, 1): the golden-ratio (Weyl) sequence, which spreads any number
/// of points evenly without ordering them by their position in the input.
fn jitter(i: usize) -> f64 {
    let phi = 0.618_033_988_749_894_9;
    2.0 * ((i as f64 + 0.5) * phi).fract() - 1.0
}

fn trim_number(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil() as usize
    };
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The chart of [`draw`]: velocity (mm/s) across, area (mm²) up.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    l: &Layout,
    title: Option<&str>,
) -> Result<(), PlotError> {
    let font = |size: f64| (FONT_FAMILY, size).into_font().color(&INK);
    root.fill(&WHITE).map_err(draw_err)?;
    let mut builder = ChartBuilder::on(root);
    builder
        .margin(18)
        .margin_top(if title.is_some() { 12 } else { 24 })
        .margin_right(28)
        .x_label_area_size(58)
        .y_label_area_size(78);
    if let Some(t) = title {
        builder.caption(t, font(22.0));
    }
    let mut chart = builder
        .build_cartesian_2d(l.x.0..l.x.1, l.y.0..l.y.1)
        .map_err(draw_err)?;
    let xstep = (l.x.1 - l.x.0) / 10.0;
    let ystep = (l.y.1 - l.y.0) / 8.0;
    let xfmt = move |v: &f64| trim_number(*v, xstep);
    let yfmt = move |v: &f64| trim_number(*v, ystep);
    chart
        .configure_mesh()
        .x_desc("Insertion velocity (mm/s)")
        .y_desc("Hole area (mm²)")
        .label_style(font(15.0))
        .axis_desc_style(font(17.0))
        .axis_style(INK)
        .bold_line_style(INK.mix(0.10))
        .light_line_style(TRANSPARENT)
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .draw()
        .map_err(draw_err)?;
    draw_holes(&mut chart, l)?;
    draw_means(&mut chart, l)?;
    draw_legend(root)
}

/// Every hole: one circle each, jittered about its velocity.
fn draw_holes<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, l: &Layout) -> Result<(), PlotError> {
    let points = l.groups.iter().flat_map(|g| {
        g.areas
            .iter()
            .enumerate()
            .map(move |(i, &a)| (g.v + l.jitter * jitter(i), a))
    });
    chart
        .draw_series(points.map(|p| Circle::new(p, 4, POINT.mix(0.6).filled())))
        .map_err(draw_err)?;
    Ok(())
}

/// Mean ± 95 % CI beside each cloud: a vertical bar with caps and a square at the mean.
fn draw_means<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, l: &Layout) -> Result<(), PlotError> {
    let bar = Color::stroke_width(&MEAN, 2);
    for g in &l.groups {
        let x = g.v + l.bar_dx;
        if let Some((lo, hi)) = g.ci {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    bar,
                )))
                .map_err(draw_err)?;
            for y in [lo, hi] {
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at((x, y)) + PathElement::new(vec![(-6, 0), (6, 0)], bar),
                    ))
                    .map_err(draw_err)?;
            }
        }
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((x, g.mean)) + Rectangle::new([(-5, -5), (5, 5)], MEAN.filled()),
            ))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// The legend, bottom right beside the axis description, drawn as text (the hole marker is a
/// glyph, not a circle, so the SVG has exactly one <circle> per hole).
fn draw_legend<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
    let font = |size: f64| (FONT_FAMILY, size).into_font().color(&INK);
    let (w, h) = root.dim_in_pixel();
    let style = font(14.0);
    let size = |s: &str| root.estimate_text_size(s, &style).map_err(draw_err);
    let holes = "● holes";
    let means = "■ mean ± 95 % CI";
    let (tw, th) = size(&format!("{holes}   {means}"))?;
    let x0 = w as i32 - 24 - tw as i32;
    let y = h as i32 - 16 - th as i32;
    root.draw_text(holes, &font(14.0).color(&POINT), (x0, y))
        .map_err(draw_err)?;
    let x1 = x0 + size(&format!("{holes}   "))?.0 as i32;
    root.draw_text(means, &font(14.0).color(&MEAN), (x1, y))
        .map_err(draw_err)?;
    Ok(())
}

/// A raster backend whose text is drawn by us with `ab_glyph`.
///
/// plotters 0.3.7's `ab_glyph` text path places every glyph's bitmap at the pen position,
/// ignoring the glyph's left side bearing (`px_bounds().min.x`), which scatters narrow glyphs
/// such as `.` and `(` in a monospace font, and puts the baseline at half the font size, which
/// lifts text above its anchor. This wrapper keeps plotters' layout box and anchoring (so the
/// chart layout is unchanged) and rasterises each glyph at its true position, with the cap
/// height centred in the layout box.
struct GlyphFix<B>(B);

impl<B: DrawingBackend> DrawingBackend for GlyphFix<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        use ab_glyph::{Font, FontRef, ScaleFont};
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        // The same box and anchoring as plotters' default `draw_text`.
        let ((min_x, min_y), (max_x, max_y)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let font =
            FontRef::try_from_slice(FONT).map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let font = font.as_scaled(style.size() as f32);
        let cap = font
            .outline_glyph(font.scaled_glyph('H'))
            .map_or(0.7 * style.size() as f32, |g| g.px_bounds().height());
        let baseline = 0.5 * (height as f32 + cap);
        let (w, h) = self.get_size();
        let mut caret = 0.0f32;
        let mut prev = None;
        let mut pixels = Vec::new();
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                caret += font.kern(p, id);
            }
            prev = Some(id);
            let glyph = id.with_scale_and_position(font.scale(), ab_glyph::point(caret, baseline));
            caret += font.h_advance(id);
            if let Some(outline) = font.outline_glyph(glyph) {
                let b = outline.px_bounds();
                outline.draw(|x, y, cov| {
                    pixels.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, cov));
                });
            }
        }
        for (x, y, cov) in pixels {
            let (x, y) = trans.transform(x + dx - min_x, y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if cov > 0.0 && x >= 0 && y >= 0 && x < w as i32 && y < h as i32 {
                let c = BackendColor {
                    alpha: color.alpha * f64::from(cov.min(1.0)),
                    rgb: color.rgb,
                };
                self.0.draw_pixel((x, y), c)?;
            }
        }
        Ok(())
    }
}

/// Insert a `<style>` with the font as a data-URI `@font-face` right after the `<svg …>` tag.
fn embed_font(svg: &str) -> String {
    let Some(open) = svg.find("<svg") else {
        return svg.to_string();
    };
    let Some(end) = svg[open..].find('>') else {
        return svg.to_string();
    };
    let at = open + end + 1;
    format!(
        "{}\n<style>@font-face{{font-family:\"{FONT_FAMILY}\";src:url(data:font/ttf;base64,{})}}</style>{}",
        &svg[..at],
        base64(FONT),
        &svg[at..]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::fixtures::*;
    use crate::stats::{table, table_from_sources, ReviewRows};

    #[test]
    fn the_format_comes_from_the_extension() {
        use std::path::Path;
        assert_eq!(
            PlotFormat::for_path(Path::new("a/b.SVG")),
            Ok(PlotFormat::Svg)
        );
        assert_eq!(
            PlotFormat::for_path(Path::new("b.png")),
            Ok(PlotFormat::Png)
        );
        let e = PlotFormat::for_path(Path::new("b.gif")).unwrap_err();
        assert_eq!(e.extension, "gif");
        assert_eq!(e.to_string(), "the plot file must end in .svg or .png");
        assert_eq!(
            PlotFormat::for_path(Path::new("plot"))
                .unwrap_err()
                .extension,
            ""
        );
    }

    fn svg_of(t: &TableResult, opts: PlotOptions) -> String {
        String::from_utf8(plot(t, &t.areas_by_group, &opts).unwrap()).unwrap()
    }

    #[test]
    fn svg_has_labels_and_one_circle_per_hole() {
        let t = table(&paper_rows(), 0.05, ReviewRows::Exclude);
        let svg = svg_of(
            &t,
            PlotOptions {
                title: Some("Hole area against insertion velocity".into()),
                ..Default::default()
            },
        );
        assert!(svg.contains("Insertion velocity (mm/s)"));
        assert!(svg.contains("Hole area (mm²)"));
        assert!(svg.contains("Hole area against insertion velocity"));
        assert!(svg.contains(FONT_FAMILY));
        assert_eq!(svg.matches("<circle").count(), 40);
        // Deterministic.
        assert_eq!(
            svg,
            svg_of(
                &t,
                PlotOptions {
                    title: Some("Hole area against insertion velocity".into()),
                    ..Default::default()
                }
            )
        );
    }

    #[test]
    fn png_decodes_with_the_requested_size() {
        let t = table(&paper_rows(), 0.05, ReviewRows::Exclude);
        let opts = PlotOptions {
            format: PlotFormat::Png,
            size: (900, 600),
            ..Default::default()
        };
        let png = plot(&t, &t.areas_by_group, &opts).unwrap();
        let img = image::load_from_memory_with_format(&png, image::ImageFormat::Png).unwrap();
        assert_eq!((img.width(), img.height()), (900, 600));
        if let Ok(dir) = std::env::var("ORIFICE_PLOT_OUT") {
            std::fs::write(format!("{dir}/paper.png"), &png).unwrap();
            let e = table_from_sources(&edge_sources(), 0.05, ReviewRows::Exclude);
            let png = plot(&e, &e.areas_by_group, &opts).unwrap();
            std::fs::write(format!("{dir}/edge.png"), &png).unwrap();
            let titled = PlotOptions {
                title: Some("Hole area against insertion velocity".into()),
                ..opts
            };
            std::fs::write(
                format!("{dir}/paper_titled.png"),
                plot(&t, &t.areas_by_group, &titled).unwrap(),
            )
            .unwrap();
        }
    }

    #[test]
    fn edge_cases() {
        let t = table_from_sources(&edge_sources(), 0.05, ReviewRows::Exclude);
        let svg = svg_of(&t, PlotOptions::default());
        assert_eq!(svg.matches("<circle").count(), 4);
        let none = table(&[hole("a", None, 1.0)], 0.05, ReviewRows::Exclude);
        assert!(matches!(
            plot(&none, &none.areas_by_group, &PlotOptions::default()),
            Err(PlotError::NoVelocity)
        ));
        assert!(matches!(
            plot(&t, &[], &PlotOptions::default()),
            Err(PlotError::Mismatch {
                groups: 2,
                areas: 0
            })
        ));
        let embedded = svg_of(
            &t,
            PlotOptions {
                svg_embed_font: true,
                ..Default::default()
            },
        );
        assert!(embedded.contains("@font-face{font-family:\"DejaVu Sans Mono\""));
        assert_eq!(PlotFormat::from_extension("PNG"), Some(PlotFormat::Png));
        assert_eq!(PlotFormat::from_extension("pdf"), None);
    }

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }
}
