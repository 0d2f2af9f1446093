//! ImageJ / Fiji ROI files: one `.roi` per selection, and the ROI Manager's `RoiSet.zip`.
//!
//! The format is ImageJ's own, as its `ij/io/RoiDecoder.java` and `ij/io/RoiEncoder.java`
//! define it (ImageJ 1.52t and later, file version 228): big-endian, a 64-byte header
//!
//! | bytes | field |
//! | --- | --- |
//! | 0–3 | `Iout` |
//! | 4–5 | version |
//! | 6 | type (0 polygon, 1 rect, 2 oval, 3 line, 4 freeline, 5 polyline, 6 no ROI, 7 freehand, 8 traced, 9 angle, 10 point) |
//! | 8–15 | top, left, bottom, right (integer bounds) |
//! | 16–17 | number of coordinates *n* |
//! | 18–33 | x1, y1, x2, y2 as floats (lines, the ends of an ellipse's major axis); x, y, width, height of a sub-pixel oval |
//! | 36–39 | shape-ROI size (composite ROIs when > 0) |
//! | 48–49 | subtype (3 = ellipse, 5 = rotated rectangle, 1 text, 2 arrow, 4 image) |
//! | 50–51 | options (128 = sub-pixel resolution) |
//! | 52–55 | the ellipse's aspect ratio (minor/major) as a float |
//! | 60–63 | offset of the second, 64-byte header |
//!
//! then *n* x- and *n* y-coordinates as shorts relative to (left, top), then, with sub-pixel
//! resolution, *n* absolute x and *n* absolute y as floats; then header 2, whose bytes 16–19 and
//! 20–23 give the offset and length (in UTF-16 units) of the ROI's name.
//!
//! ImageJ's rotated ellipse (`EllipseRoi`) is a freehand ROI with subtype ellipse: ImageJ
//! rebuilds it from the major axis's end points and the aspect ratio, and the 72-vertex polygon
//! stored with it (vertex *i* at eccentric anomaly 5°·*i*, vertex 0 at (x2, y2)) is what other
//! readers see. [`encode_ellipse`] writes both, as `RoiEncoder` does.
//!
//! Coordinates are converted once, by [`to_imagej_px`] and [`from_imagej_px`]: ImageJ puts
//! pixel centres at +0.5 (see [`Ellipse`]). Every value an [`ImagejRoi`] holds is in orifice's
//! pixels.

use crate::ellipse::{fit_geometric, from_imagej_px, to_imagej_px, Ellipse, FitError};
use std::f64::consts::PI;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The file version written: ImageJ 1.52t's, which every ImageJ since reads.
pub const VERSION: u16 = 228;
/// The first version whose polygons may carry float coordinates.
const VERSION_SUB_PIXEL: u16 = 222;
/// The first version whose ovals may carry float bounds.
const VERSION_SUB_PIXEL_RECT: u16 = 223;
const HEADER_SIZE: usize = 64;
const HEADER2_SIZE: usize = 64;
const MAGIC: &[u8; 4] = b"Iout";
const TYPE: usize = 6;
const TOP: usize = 8;
const LEFT: usize = 10;
const BOTTOM: usize = 12;
const RIGHT: usize = 14;
const N_COORDINATES: usize = 16;
const X1: usize = 18;
const Y1: usize = 22;
const X2: usize = 26;
const Y2: usize = 30;
const SHAPE_ROI_SIZE: usize = 36;
const SUBTYPE: usize = 48;
const OPTIONS: usize = 50;
const ELLIPSE_ASPECT_RATIO: usize = 52;
const HEADER2_OFFSET: usize = 60;
const NAME_OFFSET: usize = 16;
const NAME_LENGTH: usize = 20;
const SUBTYPE_TEXT: u16 = 1;
const SUBTYPE_ARROW: u16 = 2;
const SUBTYPE_ELLIPSE: u16 = 3;
const SUBTYPE_IMAGE: u16 = 4;
const SUBTYPE_ROTATED_RECT: u16 = 5;
/// Option bit: float coordinates follow the integer ones.
pub const SUB_PIXEL_RESOLUTION: u16 = 128;
/// Vertices of ImageJ's `EllipseRoi` polygon.
pub const ELLIPSE_VERTICES: usize = 72;
/// ImageJ's `getShort` reads a bound below this as an unsigned value above 32767.
const SIGNED_SHORT_FLOOR: i32 = -5000;
/// ImageJ switches to other encodings beyond this bound (px); orifice refuses such ROIs.
const MAX_BOUND_PX: f64 = 60000.0;
/// ImageJ refuses an ROI file larger than this; so does every entry read from a zip.
pub const MAX_ROI_BYTES: u64 = 5 * 1024 * 1024;
/// What the ROI Manager calls the file it saves, and what `measure --imagej-rois` writes.
pub const ROI_SET_FILE: &str = "RoiSet.zip";
/// The extension of one ROI, in a folder or in a zip.
pub const ROI_EXTENSION: &str = "roi";

/// The ImageJ ROI types orifice reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoiKind {
    /// A rotated ellipse (`EllipseRoi`: freehand with subtype ellipse).
    Ellipse,
    /// An axis-aligned ellipse (`OvalRoi`).
    Oval,
    /// A polygon.
    Polygon,
    /// A freehand outline.
    Freehand,
    /// An outline traced by the wand tool.
    Traced,
}

impl std::fmt::Display for RoiKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RoiKind::Ellipse => "ellipse",
            RoiKind::Oval => "oval",
            RoiKind::Polygon => "polygon",
            RoiKind::Freehand => "freehand",
            RoiKind::Traced => "traced",
        })
    }
}

/// What an ROI outlines, in orifice's pixel coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum RoiShape {
    /// An ellipse, exactly (ellipse and oval ROIs).
    Ellipse(Ellipse),
    /// The vertices of a closed outline (polygon, freehand and traced ROIs).
    Outline(Vec<(f64, f64)>),
}

/// One decoded ROI.
#[derive(Debug, Clone, PartialEq)]
pub struct ImagejRoi {
    /// The ROI's name: the one stored in it, else the file or zip entry name without `.roi`.
    pub name: Option<String>,
    /// Which ImageJ type it was.
    pub kind: RoiKind,
    /// What it outlines.
    pub shape: RoiShape,
}

impl ImagejRoi {
    /// The ellipse the ROI stands for: an ellipse or oval ROI's own, an outline's by the
    /// geometric (orthogonal-distance) fit that `orifice fit` uses, with its RMS distance.
    pub fn ellipse(&self) -> Result<(Ellipse, Option<f64>), FitError> {
        match &self.shape {
            RoiShape::Ellipse(e) => Ok((*e, None)),
            RoiShape::Outline(points) => {
                let fit = fit_geometric(points, None)?;
                Ok((fit.ellipse, Some(fit.rms_px)))
            }
        }
    }
}

/// Why ROI bytes could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RoiError {
    /// The bytes do not start with ImageJ's signature.
    #[error("not an ImageJ ROI (no \"Iout\" signature)")]
    NotAnRoi,
    /// The bytes end before the data the header announces.
    #[error("truncated ImageJ ROI: {needed} bytes needed, {len} present")]
    Truncated {
        /// Bytes the header calls for.
        needed: usize,
        /// Bytes present.
        len: usize,
    },
    /// A type (or subtype) that does not outline a hole.
    #[error(
        "ImageJ {kind} ROIs are not supported (ellipse, oval, polygon, freehand and traced are)"
    )]
    Unsupported {
        /// ImageJ's name of the type.
        kind: String,
    },
    /// The ROI has no area or holds non-finite numbers.
    #[error("the ROI describes no ellipse: {0}")]
    Degenerate(&'static str),
    /// Too many points for the format (ImageJ saves larger polygons otherwise).
    #[error("an ImageJ polygon ROI holds at most {max} points, got {n}", max = u16::MAX)]
    TooManyPoints {
        /// Points given.
        n: usize,
    },
    /// Coordinates outside what the format's 16-bit bounds hold.
    #[error("the ROI's bounds ({left}, {top})–({right}, {bottom}) px are outside ImageJ's range")]
    OutOfRange {
        /// Left bound (ImageJ px).
        left: f64,
        /// Top bound.
        top: f64,
        /// Right bound.
        right: f64,
        /// Bottom bound.
        bottom: f64,
    },
    /// The zip archive itself is unreadable or could not be written.
    #[error("RoiSet zip: {0}")]
    Zip(#[from] zip::result::ZipError),
    /// Reading an ROI file, or reading or writing a zip entry, failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// One entry of a zip is not a readable ROI.
    #[error("{entry}: {source}")]
    Entry {
        /// The entry's name in the zip.
        entry: String,
        /// Why.
        #[source]
        source: Box<RoiError>,
    },
    /// A zip entry is larger than any ROI ImageJ reads.
    #[error("{entry}: larger than {MAX_ROI_BYTES} bytes, not an ROI")]
    TooLarge {
        /// The entry's name in the zip.
        entry: String,
    },
}

/// An ROI file, zip or folder that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct RoiFileError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: RoiError,
}

fn type_name(t: u8) -> String {
    match t {
        0 => "polygon".into(),
        1 => "rectangle".into(),
        2 => "oval".into(),
        3 => "line".into(),
        4 => "freeline".into(),
        5 => "polyline".into(),
        6 => "no-ROI".into(),
        7 => "freehand".into(),
        8 => "traced".into(),
        9 => "angle".into(),
        10 => "point".into(),
        t => format!("unknown type {t}"),
    }
}

/// Bounds-checked big-endian reads of the ROI bytes.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn need(&self, end: usize) -> Result<(), RoiError> {
        if end > self.0.len() {
            return Err(RoiError::Truncated {
                needed: end,
                len: self.0.len(),
            });
        }
        Ok(())
    }
    fn u16(&self, at: usize) -> Result<u16, RoiError> {
        self.need(at + 2)?;
        Ok(u16::from_be_bytes([self.0[at], self.0[at + 1]]))
    }
    /// ImageJ's `getShort`: signed, except that values below −5000 are read as unsigned.
    fn short(&self, at: usize) -> Result<i32, RoiError> {
        let u = self.u16(at)?;
        let s = i32::from(u as i16);
        Ok(if s < SIGNED_SHORT_FLOOR {
            i32::from(u)
        } else {
            s
        })
    }
    fn i32(&self, at: usize) -> Result<i32, RoiError> {
        self.need(at + 4)?;
        Ok(i32::from_be_bytes([
            self.0[at],
            self.0[at + 1],
            self.0[at + 2],
            self.0[at + 3],
        ]))
    }
    fn f32(&self, at: usize) -> Result<f64, RoiError> {
        Ok(f64::from(f32::from_bits(self.i32(at)? as u32)))
    }
}

/// Decode one `.roi` file's bytes.
///
/// Ellipse and oval ROIs give their ellipse, polygon, freehand and traced ROIs their vertices
/// (the float ones when the ROI has sub-pixel resolution); every other type is
/// [`RoiError::Unsupported`]. A spline-fitted polygon is read as its control points. Never
/// panics: short or inconsistent bytes are [`RoiError::Truncated`] or
/// [`RoiError::Degenerate`].
///
/// # Examples
/// ```
/// use orifice::imagej_roi::{decode, encode_ellipse, RoiShape};
/// use orifice::Ellipse;
/// let e = Ellipse::new(120.0, 80.0, 30.0, 20.0, 0.5);
/// let roi = decode(&encode_ellipse(&e, "a.jpg")?)?;
/// assert_eq!(roi.name.as_deref(), Some("a.jpg"));
/// let RoiShape::Ellipse(back) = roi.shape else { panic!() };
/// assert!((back.r1_px - 30.0).abs() < 1e-4 && (back.center_x_px - 120.0).abs() < 1e-4);
/// # Ok::<(), orifice::imagej_roi::RoiError>(())
/// ```
pub fn decode(bytes: &[u8]) -> Result<ImagejRoi, RoiError> {
    let b = Bytes(bytes);
    if bytes.len() < HEADER_SIZE {
        if !bytes.starts_with(&MAGIC[..bytes.len().min(4)]) {
            return Err(RoiError::NotAnRoi);
        }
        b.need(HEADER_SIZE)?;
    }
    if &bytes[..4] != MAGIC {
        return Err(RoiError::NotAnRoi);
    }
    let h = Header::read(&b)?;
    h.check_supported(&b)?;
    if matches!(h.roi_type, 0 | 7 | 8) {
        // Also for an ellipse, which ImageJ rebuilds from the header: a file cut short is
        // corrupt, whatever part of it a reader needs.
        b.need(HEADER_SIZE + if h.sub_pixel { 12 } else { 4 } * h.n)?;
    }
    let (kind, shape) = match h.roi_type {
        2 => (RoiKind::Oval, decode_oval(&b, &h)?),
        7 if h.subtype == SUBTYPE_ELLIPSE => (RoiKind::Ellipse, decode_ellipse(&b)?),
        0 | 7 | 8 => {
            let kind = match h.roi_type {
                0 => RoiKind::Polygon,
                7 => RoiKind::Freehand,
                _ => RoiKind::Traced,
            };
            (kind, decode_outline(&b, &h)?)
        }
        t => return Err(RoiError::Unsupported { kind: type_name(t) }),
    };
    Ok(ImagejRoi {
        name: stored_name(&b)?,
        kind,
        shape,
    })
}

/// The fields of an ROI's fixed header that say what it holds.
struct Header {
    version: u16,
    roi_type: u8,
    subtype: u16,
    top: i32,
    left: i32,
    bottom: i32,
    right: i32,
    /// The number of coordinates of an outline.
    n: usize,
    /// Whether the coordinates are stored as floats too (and read from them).
    sub_pixel: bool,
}

impl Header {
    fn read(b: &Bytes) -> Result<Self, RoiError> {
        let version = b.u16(4)?;
        let options = b.u16(OPTIONS)?;
        Ok(Header {
            version,
            roi_type: b.0[TYPE],
            subtype: b.u16(SUBTYPE)?,
            top: b.short(TOP)?,
            left: b.short(LEFT)?,
            bottom: b.short(BOTTOM)?,
            right: b.short(RIGHT)?,
            n: usize::from(b.u16(N_COORDINATES)?),
            sub_pixel: options & SUB_PIXEL_RESOLUTION != 0 && version >= VERSION_SUB_PIXEL,
        })
    }

    /// An error for the kinds of ROI that outline no hole: composite shapes, text, arrows,
    /// images, rotated rectangles.
    fn check_supported(&self, b: &Bytes) -> Result<(), RoiError> {
        if b.i32(SHAPE_ROI_SIZE)? > 0 {
            return Err(RoiError::Unsupported {
                kind: "composite (shape)".into(),
            });
        }
        let unsupported_subtype = match self.subtype {
            SUBTYPE_TEXT => Some("text"),
            SUBTYPE_ARROW => Some("arrow"),
            SUBTYPE_IMAGE => Some("image"),
            SUBTYPE_ROTATED_RECT if self.roi_type == 7 => Some("rotated rectangle"),
            _ => None,
        };
        match unsupported_subtype {
            Some(kind) => Err(RoiError::Unsupported { kind: kind.into() }),
            None => Ok(()),
        }
    }
}

/// An oval ROI (type 2): the ellipse in its bounding box, axis-aligned.
fn decode_oval(b: &Bytes, h: &Header) -> Result<RoiShape, RoiError> {
    let (x, y, w, ht) = if h.sub_pixel && h.version >= VERSION_SUB_PIXEL_RECT {
        (b.f32(X1)?, b.f32(Y1)?, b.f32(X2)?, b.f32(Y2)?)
    } else {
        (
            f64::from(h.left),
            f64::from(h.top),
            f64::from(h.right - h.left),
            f64::from(h.bottom - h.top),
        )
    };
    let finite = x.is_finite() && y.is_finite() && (w * ht).is_finite();
    if !finite || w <= 0.0 || ht <= 0.0 {
        return Err(RoiError::Degenerate("an oval without width or height"));
    }
    let (cx, cy) = from_imagej_px((x + 0.5 * w, y + 0.5 * ht));
    Ok(RoiShape::Ellipse(Ellipse::new(
        cx,
        cy,
        0.5 * w,
        0.5 * ht,
        0.0,
    )))
}

/// An `EllipseRoi` (freehand with the ellipse subtype): the major axis's ends and the aspect
/// ratio.
fn decode_ellipse(b: &Bytes) -> Result<RoiShape, RoiError> {
    let (x1, y1, x2, y2) = (b.f32(X1)?, b.f32(Y1)?, b.f32(X2)?, b.f32(Y2)?);
    // EllipseRoi's constructor clamps the ratio so.
    let aspect = b.f32(ELLIPSE_ASPECT_RATIO)?.clamp(0.0, 1.0);
    let (dx, dy) = (x2 - x1, y2 - y1);
    let r1 = 0.5 * dx.hypot(dy);
    let r2 = r1 * aspect;
    if !(r1.is_finite() && x1.is_finite() && y1.is_finite()) || r2.is_nan() {
        return Err(RoiError::Degenerate("non-finite ellipse parameters"));
    }
    if r2 <= 0.0 {
        return Err(RoiError::Degenerate("an ellipse without width"));
    }
    let (cx, cy) = from_imagej_px((0.5 * (x1 + x2), 0.5 * (y1 + y2)));
    Ok(RoiShape::Ellipse(Ellipse::new(
        cx,
        cy,
        r1,
        r2,
        dy.atan2(dx),
    )))
}

/// A polygon, freehand or traced outline: its points, from the floats when stored, else from
/// the integer offsets to the bounding box.
fn decode_outline(b: &Bytes, h: &Header) -> Result<RoiShape, RoiError> {
    let n = h.n;
    let points = if h.sub_pixel {
        let base = HEADER_SIZE + 4 * n;
        (0..n)
            .map(|i| Ok((b.f32(base + 4 * i)?, b.f32(base + 4 * (n + i))?)))
            .collect::<Result<Vec<_>, RoiError>>()?
    } else {
        // ImageJ reads a negative relative coordinate as 0.
        (0..n)
            .map(|i| {
                let x = b.short(HEADER_SIZE + 2 * i)?.max(0) + h.left;
                let y = b.short(HEADER_SIZE + 2 * (n + i))?.max(0) + h.top;
                Ok((f64::from(x), f64::from(y)))
            })
            .collect::<Result<Vec<_>, RoiError>>()?
    };
    if points.iter().any(|(x, y)| !x.is_finite() || !y.is_finite()) {
        return Err(RoiError::Degenerate("non-finite coordinates"));
    }
    Ok(RoiShape::Outline(
        points.into_iter().map(from_imagej_px).collect(),
    ))
}

/// The name in header 2, when there is one; ImageJ ignores one that would run past the end.
fn stored_name(b: &Bytes) -> Result<Option<String>, RoiError> {
    let Ok(hdr2) = usize::try_from(b.i32(HEADER2_OFFSET)?) else {
        return Ok(None);
    };
    if hdr2 == 0 || hdr2 + NAME_LENGTH + 4 > b.0.len() {
        return Ok(None);
    }
    let (Ok(offset), Ok(len)) = (
        usize::try_from(b.i32(hdr2 + NAME_OFFSET)?),
        usize::try_from(b.i32(hdr2 + NAME_LENGTH)?),
    ) else {
        return Ok(None);
    };
    if offset == 0 || len == 0 || offset.saturating_add(len.saturating_mul(2)) > b.0.len() {
        return Ok(None);
    }
    let units = (0..len)
        .map(|i| b.u16(offset + 2 * i))
        .collect::<Result<Vec<u16>, _>>()?;
    Ok(Some(String::from_utf16_lossy(&units)))
}

/// The vertices of ImageJ's `EllipseRoi` for `e`, in ImageJ's coordinates and at its float
/// precision: vertex `i` at eccentric anomaly `5°·i` (`EllipseRoi.makeEllipse`).
fn ellipse_vertices(e: &Ellipse) -> Vec<(f32, f32)> {
    let (cx, cy) = to_imagej_px((e.center_x_px, e.center_y_px));
    let centred = e.translated(cx - e.center_x_px, cy - e.center_y_px);
    (0..ELLIPSE_VERTICES)
        .map(|i| {
            let (x, y) = centred.point_at(2.0 * PI * i as f64 / ELLIPSE_VERTICES as f64);
            (x as f32, y as f32)
        })
        .collect()
}

/// Encode an ellipse as ImageJ's rotated ellipse (`EllipseRoi`), named `name`: the ends of the
/// major axis, the aspect ratio r2/r1, and the 72-vertex polygon, as `RoiEncoder` writes it.
///
/// # Examples
/// ```
/// use orifice::imagej_roi::{encode_ellipse, decode, RoiKind};
/// let bytes = encode_ellipse(&orifice::Ellipse::new(50.0, 40.0, 12.0, 8.0, 0.3), "hole")?;
/// assert_eq!(&bytes[..4], b"Iout");
/// assert_eq!(decode(&bytes)?.kind, RoiKind::Ellipse);
/// # Ok::<(), orifice::imagej_roi::RoiError>(())
/// ```
pub fn encode_ellipse(ellipse: &Ellipse, name: &str) -> Result<Vec<u8>, RoiError> {
    let finite = [
        ellipse.center_x_px,
        ellipse.center_y_px,
        ellipse.r1_px,
        ellipse.r2_px,
        ellipse.angle_rad,
    ]
    .iter()
    .all(|v| v.is_finite());
    if !finite || ellipse.r2_px <= 0.0 {
        return Err(RoiError::Degenerate("an ellipse without area"));
    }
    let vertices = ellipse_vertices(ellipse);
    let mut out = polygon_bytes(7, &vertices, name)?;
    // getParams(): the major axis from vertex 36 (x1, y1) to vertex 0 (x2, y2).
    let (x1, y1) = vertices[ELLIPSE_VERTICES / 2];
    let (x2, y2) = vertices[0];
    put_u16(&mut out, SUBTYPE, SUBTYPE_ELLIPSE);
    put_f32(&mut out, X1, x1);
    put_f32(&mut out, Y1, y1);
    put_f32(&mut out, X2, x2);
    put_f32(&mut out, Y2, y2);
    put_f32(
        &mut out,
        ELLIPSE_ASPECT_RATIO,
        (ellipse.r2_px / ellipse.r1_px) as f32,
    );
    Ok(out)
}

/// Encode a closed outline (orifice pixel coordinates) as a sub-pixel polygon ROI named
/// `name`.
pub fn encode_polygon(points: &[(f64, f64)], name: &str) -> Result<Vec<u8>, RoiError> {
    if points.is_empty() {
        return Err(RoiError::Degenerate("a polygon without points"));
    }
    if points.iter().any(|(x, y)| !x.is_finite() || !y.is_finite()) {
        return Err(RoiError::Degenerate("non-finite coordinates"));
    }
    let vertices: Vec<(f32, f32)> = points
        .iter()
        .map(|&p| {
            let (x, y) = to_imagej_px(p);
            (x as f32, y as f32)
        })
        .collect();
    polygon_bytes(0, &vertices, name)
}

/// A sub-pixel polygon-type ROI as `RoiEncoder.write` lays it out: header, integer coordinates
/// relative to the bounds, float absolute coordinates, header 2, name.
fn polygon_bytes(roi_type: u8, vertices: &[(f32, f32)], name: &str) -> Result<Vec<u8>, RoiError> {
    let n = vertices.len();
    let n16 = u16::try_from(n).map_err(|_| RoiError::TooManyPoints { n })?;
    let fold = |f: fn(f32, f32) -> f32, pick: fn(&(f32, f32)) -> f32| {
        vertices.iter().map(pick).fold(pick(&vertices[0]), f)
    };
    let (min_x, max_x) = (fold(f32::min, |v| v.0), fold(f32::max, |v| v.0));
    let (min_y, max_y) = (fold(f32::min, |v| v.1), fold(f32::max, |v| v.1));
    // FloatPolygon.getBounds().
    let left = f64::from(min_x).floor();
    let top = f64::from(min_y).floor();
    let width = (f64::from(max_x) - left + 0.5).trunc();
    let height = (f64::from(max_y) - top + 0.5).trunc();
    let (right, bottom) = (left + width, top + height);
    let lowest = f64::from(SIGNED_SHORT_FLOOR);
    if left < lowest || top < lowest || right > MAX_BOUND_PX || bottom > MAX_BOUND_PX {
        return Err(RoiError::OutOfRange {
            left,
            top,
            right,
            bottom,
        });
    }
    let name: Vec<u16> = name.encode_utf16().collect();
    let hdr2 = HEADER_SIZE + 12 * n;
    let mut out = vec![0u8; hdr2 + HEADER2_SIZE + 2 * name.len()];
    out[..4].copy_from_slice(MAGIC);
    put_u16(&mut out, 4, VERSION);
    out[TYPE] = roi_type;
    // Bounds are in [−5000, 60000]: as ImageJ, their low 16 bits.
    put_u16(&mut out, TOP, top as i32 as u16);
    put_u16(&mut out, LEFT, left as i32 as u16);
    put_u16(&mut out, BOTTOM, bottom as i32 as u16);
    put_u16(&mut out, RIGHT, right as i32 as u16);
    put_u16(&mut out, N_COORDINATES, n16);
    put_u16(&mut out, OPTIONS, SUB_PIXEL_RESOLUTION);
    for (i, &(x, y)) in vertices.iter().enumerate() {
        // PolygonRoi.toIntR: the relative float coordinate, rounded.
        let rel = |v: f32, origin: f64| (f64::from(v) - origin + 0.5).floor() as i32 as u16;
        put_u16(&mut out, HEADER_SIZE + 2 * i, rel(x, left));
        put_u16(&mut out, HEADER_SIZE + 2 * (n + i), rel(y, top));
        put_f32(&mut out, HEADER_SIZE + 4 * n + 4 * i, x);
        put_f32(&mut out, HEADER_SIZE + 8 * n + 4 * i, y);
    }
    put_u32(&mut out, HEADER2_OFFSET, hdr2 as u32);
    if !name.is_empty() {
        let at = hdr2 + HEADER2_SIZE;
        put_u32(&mut out, hdr2 + NAME_OFFSET, at as u32);
        put_u32(&mut out, hdr2 + NAME_LENGTH, name.len() as u32);
        for (i, &u) in name.iter().enumerate() {
            put_u16(&mut out, at + 2 * i, u);
        }
    }
    Ok(out)
}

fn put_u16(out: &mut [u8], at: usize, v: u16) {
    out[at..at + 2].copy_from_slice(&v.to_be_bytes());
}

fn put_u32(out: &mut [u8], at: usize, v: u32) {
    out[at..at + 4].copy_from_slice(&v.to_be_bytes());
}

fn put_f32(out: &mut [u8], at: usize, v: f32) {
    put_u32(out, at, v.to_bits());
}

/// A `RoiSet.zip` as the ROI Manager saves it: one deflated `NAME.roi` entry per ROI, in the
/// order given. Entries carry a fixed date, so the same ROIs give the same bytes.
pub fn encode_roi_set(rois: &[(String, Vec<u8>)]) -> Result<Vec<u8>, RoiError> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    for (name, bytes) in rois {
        zip.start_file(format!("{name}.{ROI_EXTENSION}"), options)?;
        zip.write_all(bytes)?;
    }
    Ok(zip.finish()?.into_inner())
}

/// Decode a `RoiSet.zip`: every `.roi` entry, in the zip's order (other entries are skipped,
/// as ImageJ skips them). An ROI without a stored name takes its entry's, less `.roi`.
pub fn decode_roi_set(bytes: &[u8]) -> Result<Vec<ImagejRoi>, RoiError> {
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes))?;
    let mut rois = Vec::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i)?;
        let entry_name = entry.name()?.to_string();
        let Some(stem) = entry_name.strip_suffix(&format!(".{ROI_EXTENSION}")) else {
            continue;
        };
        let stem = stem.to_string();
        let mut data = Vec::new();
        (&mut entry)
            .take(MAX_ROI_BYTES + 1)
            .read_to_end(&mut data)
            .map_err(|e| RoiError::Entry {
                entry: entry_name.clone(),
                source: Box::new(e.into()),
            })?;
        if data.len() as u64 > MAX_ROI_BYTES {
            return Err(RoiError::TooLarge { entry: entry_name });
        }
        let mut roi = decode(&data).map_err(|source| RoiError::Entry {
            entry: entry_name.clone(),
            source: Box::new(source),
        })?;
        roi.name.get_or_insert(stem);
        rois.push(roi);
    }
    Ok(rois)
}

/// Read the ROIs at `path`: a `.zip` (a RoiSet), a folder (every `.roi` under it, in path
/// order), or one `.roi` file. An ROI without a stored name takes its file name, less `.roi`.
pub fn read_rois(path: &Path) -> Result<Vec<ImagejRoi>, RoiFileError> {
    let fail = |path: &Path, source: RoiError| RoiFileError {
        path: path.to_path_buf(),
        source,
    };
    if path.is_dir() {
        let mut files = Vec::new();
        collect_roi_files(path, &mut files).map_err(|e| fail(path, e.into()))?;
        files.sort();
        return files
            .iter()
            .map(|f| read_roi_file(f).map_err(|e| fail(f, e)))
            .collect();
    }
    let is_zip = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("zip"));
    if is_zip {
        let bytes = std::fs::read(path).map_err(|e| fail(path, e.into()))?;
        return decode_roi_set(&bytes).map_err(|e| fail(path, e));
    }
    Ok(vec![read_roi_file(path).map_err(|e| fail(path, e))?])
}

fn read_roi_file(path: &Path) -> Result<ImagejRoi, RoiError> {
    let file = std::fs::File::open(path)?;
    let mut data = Vec::new();
    file.take(MAX_ROI_BYTES + 1).read_to_end(&mut data)?;
    if data.len() as u64 > MAX_ROI_BYTES {
        return Err(RoiError::TooLarge {
            entry: path.display().to_string(),
        });
    }
    let mut roi = decode(&data)?;
    if roi.name.is_none() {
        roi.name = path
            .file_name()
            .map(|n| n.to_string_lossy())
            .map(|n| n.strip_suffix(".roi").unwrap_or(&n).to_string());
    }
    Ok(roi)
}

fn collect_roi_files(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let kind = entry.file_type()?;
        let path = entry.path();
        if kind.is_dir() {
            collect_roi_files(&path, out)?;
        } else if kind.is_file() && path.extension().is_some_and(|e| e == ROI_EXTENSION) {
            out.push(path);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A header with the signature, version, type, subtype and options set.
    fn header(roi_type: u8, subtype: u16, options: u16, n: u16) -> Vec<u8> {
        let mut b = vec![0u8; HEADER_SIZE];
        b[..4].copy_from_slice(MAGIC);
        put_u16(&mut b, 4, VERSION);
        b[TYPE] = roi_type;
        put_u16(&mut b, SUBTYPE, subtype);
        put_u16(&mut b, OPTIONS, options);
        put_u16(&mut b, N_COORDINATES, n);
        b
    }

    fn set_bounds(b: &mut [u8], left: u16, top: u16, right: u16, bottom: u16) {
        put_u16(b, LEFT, left);
        put_u16(b, TOP, top);
        put_u16(b, RIGHT, right);
        put_u16(b, BOTTOM, bottom);
    }

    fn assert_ellipse_close(got: &Ellipse, want: &Ellipse, tol: f64) {
        let d = [
            got.center_x_px - want.center_x_px,
            got.center_y_px - want.center_y_px,
            got.r1_px - want.r1_px,
            got.r2_px - want.r2_px,
        ];
        assert!(d.iter().all(|d| d.abs() < tol), "{got:?} vs {want:?}");
        if want.r1_px - want.r2_px > 1e-3 * want.r1_px {
            let da = (got.angle_rad - want.angle_rad).rem_euclid(PI);
            assert!(da.min(PI - da) < tol, "{got:?} vs {want:?}");
        }
    }

    fn the_ellipse(roi: &ImagejRoi) -> Ellipse {
        match &roi.shape {
            RoiShape::Ellipse(e) => *e,
            other => panic!("not an ellipse: {other:?}"),
        }
    }

    #[test]
    fn an_ellipse_round_trips_as_imagej_writes_it() {
        let e = Ellipse::new(412.3, 287.9, 95.25, 61.5, 2.2);
        let bytes = encode_ellipse(&e, "v004/hole_0000.jpg").unwrap();
        let b = Bytes(&bytes);
        assert_eq!(&bytes[..4], b"Iout");
        assert_eq!(bytes[TYPE], 7, "EllipseRoi is a freehand ROI");
        assert_eq!(b.u16(SUBTYPE).unwrap(), SUBTYPE_ELLIPSE);
        assert_eq!(b.u16(OPTIONS).unwrap() & SUB_PIXEL_RESOLUTION, 128);
        assert_eq!(usize::from(b.u16(N_COORDINATES).unwrap()), ELLIPSE_VERTICES);
        let aspect = b.f32(ELLIPSE_ASPECT_RATIO).unwrap();
        assert!((aspect - 61.5 / 95.25).abs() < 1e-6);
        // The major axis's ends, in ImageJ's coordinates.
        let (dx, dy) = (95.25 * 2.2f64.cos(), 95.25 * 2.2f64.sin());
        assert!((b.f32(X2).unwrap() - (412.8 + dx)).abs() < 1e-3);
        assert!((b.f32(Y2).unwrap() - (288.4 + dy)).abs() < 1e-3);
        assert!((b.f32(X1).unwrap() - (412.8 - dx)).abs() < 1e-3);
        let roi = decode(&bytes).unwrap();
        assert_eq!(roi.kind, RoiKind::Ellipse);
        assert_eq!(roi.name.as_deref(), Some("v004/hole_0000.jpg"));
        assert_ellipse_close(&the_ellipse(&roi), &e, 1e-4);
    }

    #[test]
    fn the_ellipse_polygon_is_imagejs_and_lies_on_the_ellipse() {
        let e = Ellipse::new(100.0, 60.0, 40.0, 25.0, 0.7);
        let bytes = encode_ellipse(&e, "").unwrap();
        let b = Bytes(&bytes);
        let n = ELLIPSE_VERTICES;
        let left = b.short(LEFT).unwrap();
        let top = b.short(TOP).unwrap();
        for i in 0..n {
            let xf = b.f32(HEADER_SIZE + 4 * n + 4 * i).unwrap();
            let yf = b.f32(HEADER_SIZE + 8 * n + 4 * i).unwrap();
            let (x, y) = from_imagej_px((xf, yf));
            assert!(e.signed_distance(x, y).abs() < 1e-3, "vertex {i}");
            // The integer coordinates are the float ones relative to the bounds, rounded.
            let xi = b.short(HEADER_SIZE + 2 * i).unwrap() + left;
            let yi = b.short(HEADER_SIZE + 2 * (n + i)).unwrap() + top;
            assert!((f64::from(xi) - xf).abs() <= 0.5 && (f64::from(yi) - yf).abs() <= 0.5);
        }
        // Vertex 0 is the end of the major axis that (x2, y2) names.
        assert_eq!(b.f32(X2).unwrap(), b.f32(HEADER_SIZE + 4 * n).unwrap());
        // Bounds as FloatPolygon.getBounds: floor of the minimum, extent rounded.
        let min_x = (0..n)
            .map(|i| b.f32(HEADER_SIZE + 4 * n + 4 * i).unwrap())
            .fold(f64::INFINITY, f64::min);
        assert_eq!(f64::from(left), min_x.floor());
        // Without a name there is no name in header 2.
        assert_eq!(decode(&bytes).unwrap().name, None);
    }

    #[test]
    fn imagej_puts_pixel_centres_at_one_half() {
        // A circle of radius 2 centred on pixel (row 5, column 10).
        let e = Ellipse::new(10.0, 5.0, 2.0, 2.0, 0.0);
        let bytes = encode_ellipse(&e, "c").unwrap();
        let b = Bytes(&bytes);
        assert_eq!(b.f32(X2).unwrap(), 12.5);
        assert_eq!(b.f32(Y2).unwrap(), 5.5);
        assert_eq!(b.f32(X1).unwrap(), 8.5);
        let poly = encode_polygon(&[(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)], "p").unwrap();
        let b = Bytes(&poly);
        assert_eq!(b.f32(HEADER_SIZE + 12).unwrap(), 0.5);
        assert_eq!(b.f32(HEADER_SIZE + 12 + 4).unwrap(), 4.5);
        assert_eq!(b.f32(HEADER_SIZE + 24 + 8).unwrap(), 3.5);
    }

    #[test]
    fn a_polygon_round_trips_at_float_precision() {
        let e = Ellipse::new(300.0, 200.0, 50.0, 30.0, 1.0);
        let points: Vec<(f64, f64)> = (0..40).map(|i| e.point_at(i as f64 * 0.157)).collect();
        let bytes = encode_polygon(&points, "a.png-rim").unwrap();
        assert_eq!(bytes[TYPE], 0);
        let roi = decode(&bytes).unwrap();
        assert_eq!(roi.kind, RoiKind::Polygon);
        assert_eq!(roi.name.as_deref(), Some("a.png-rim"));
        let RoiShape::Outline(back) = &roi.shape else {
            panic!("{roi:?}")
        };
        assert_eq!(back.len(), points.len());
        for (p, q) in points.iter().zip(back) {
            assert!((p.0 - q.0).abs() < 1e-4 && (p.1 - q.1).abs() < 1e-4);
        }
        let (fitted, rms) = roi.ellipse().unwrap();
        assert_ellipse_close(&fitted, &e, 1e-3);
        assert!(rms.unwrap() < 1e-3);
    }

    #[test]
    fn an_integer_oval_is_the_ellipse_inscribed_in_its_bounds() {
        let mut b = header(2, 0, 0, 0);
        set_bounds(&mut b, 10, 20, 50, 40);
        let roi = decode(&b).unwrap();
        assert_eq!(roi.kind, RoiKind::Oval);
        assert_ellipse_close(
            &the_ellipse(&roi),
            &Ellipse::new(29.5, 29.5, 20.0, 10.0, 0.0),
            1e-9,
        );
    }

    #[test]
    fn a_sub_pixel_oval_uses_its_float_bounds() {
        let mut b = header(2, 0, SUB_PIXEL_RESOLUTION, 0);
        set_bounds(&mut b, 10, 20, 51, 41);
        put_f32(&mut b, X1, 10.25);
        put_f32(&mut b, Y1, 20.5);
        put_f32(&mut b, X2, 40.0);
        put_f32(&mut b, Y2, 60.0);
        let e = the_ellipse(&decode(&b).unwrap());
        assert_ellipse_close(&e, &Ellipse::new(29.75, 50.0, 30.0, 20.0, PI / 2.0), 1e-9);
    }

    #[test]
    fn integer_polygon_freehand_and_traced_rois_are_read() {
        for (t, kind) in [
            (0, RoiKind::Polygon),
            (7, RoiKind::Freehand),
            (8, RoiKind::Traced),
        ] {
            let mut b = header(t, 0, 0, 3);
            set_bounds(&mut b, 100, 200, 110, 205);
            for v in [0u16, 10, 5, 0, 0, 5] {
                b.extend_from_slice(&v.to_be_bytes());
            }
            let roi = decode(&b).unwrap();
            assert_eq!(roi.kind, kind);
            assert_eq!(
                roi.shape,
                RoiShape::Outline(vec![(99.5, 199.5), (109.5, 199.5), (104.5, 204.5)])
            );
        }
    }

    #[test]
    fn other_types_are_refused_by_name() {
        for (t, sub, name) in [
            (3, 0, "line"),
            (10, 0, "point"),
            (9, 0, "angle"),
            (5, 0, "polyline"),
            (1, 0, "rectangle"),
            (1, SUBTYPE_TEXT, "text"),
            (7, SUBTYPE_ROTATED_RECT, "rotated rectangle"),
            (42, 0, "unknown type 42"),
        ] {
            let err = decode(&header(t, sub, 0, 0)).unwrap_err();
            assert!(
                matches!(&err, RoiError::Unsupported { kind } if kind == name),
                "{t}: {err}"
            );
            assert!(err.to_string().contains(name), "{err}");
        }
        let mut composite = header(1, 0, 0, 0);
        put_u32(&mut composite, SHAPE_ROI_SIZE, 12);
        assert!(matches!(
            decode(&composite),
            Err(RoiError::Unsupported { .. })
        ));
    }

    #[test]
    fn truncated_and_foreign_bytes_are_errors() {
        let bytes = encode_ellipse(&Ellipse::new(50.0, 50.0, 10.0, 5.0, 0.1), "x").unwrap();
        // Cut inside the coordinates: the name's offset then runs past the end too.
        for len in [0, 3, 10, 63, 64, 100, 64 + 4 * ELLIPSE_VERTICES] {
            let err = decode(&bytes[..len]).unwrap_err();
            assert!(matches!(err, RoiError::Truncated { .. }), "{len}: {err:?}");
        }
        assert!(matches!(decode(b"PK\x03\x04"), Err(RoiError::NotAnRoi)));
        assert!(matches!(decode(&[0u8; 80]), Err(RoiError::NotAnRoi)));
        // A flat oval and an ellipse of no width describe no hole.
        let mut flat = header(2, 0, 0, 0);
        set_bounds(&mut flat, 10, 10, 20, 10);
        assert!(matches!(decode(&flat), Err(RoiError::Degenerate(_))));
        assert!(matches!(
            encode_ellipse(&Ellipse::new(1.0, 1.0, 1.0, 0.0, 0.0), "z"),
            Err(RoiError::Degenerate(_))
        ));
        assert!(matches!(
            encode_polygon(&[(1e6, 0.0)], "far"),
            Err(RoiError::OutOfRange { .. })
        ));
    }

    #[test]
    fn an_ellipse_partly_outside_the_frame_and_a_one_pixel_oval_are_read() {
        // Bounds below zero are stored as ImageJ stores them, as negative shorts.
        let e = Ellipse::new(3.0, -2.0, 20.0, 8.0, 0.3);
        let bytes = encode_ellipse(&e, "edge").unwrap();
        assert!(Bytes(&bytes).short(LEFT).unwrap() < 0);
        assert_ellipse_close(&the_ellipse(&decode(&bytes).unwrap()), &e, 1e-4);
        let mut one = header(2, 0, 0, 0);
        set_bounds(&mut one, 7, 4, 8, 5);
        let e = the_ellipse(&decode(&one).unwrap());
        assert_ellipse_close(&e, &Ellipse::new(7.0, 4.0, 0.5, 0.5, 0.0), 1e-12);
    }

    #[test]
    fn a_roi_set_round_trips_with_its_names() {
        let a = Ellipse::new(10.0, 20.0, 8.0, 4.0, 0.2);
        let b = Ellipse::new(30.0, 40.0, 6.0, 5.0, 1.2);
        let set = encode_roi_set(&[
            ("v1/a.jpg".into(), encode_ellipse(&a, "v1/a.jpg").unwrap()),
            ("b.jpg".into(), encode_ellipse(&b, "b.jpg").unwrap()),
        ])
        .unwrap();
        let rois = decode_roi_set(&set).unwrap();
        let names: Vec<_> = rois.iter().map(|r| r.name.clone().unwrap()).collect();
        assert_eq!(names, ["v1/a.jpg", "b.jpg"]);
        assert_ellipse_close(&the_ellipse(&rois[0]), &a, 1e-4);
        assert_ellipse_close(&the_ellipse(&rois[1]), &b, 1e-4);
        // An ROI without a stored name takes its entry's.
        let set = encode_roi_set(&[("entry".into(), encode_ellipse(&a, "").unwrap())]).unwrap();
        assert_eq!(
            decode_roi_set(&set).unwrap()[0].name.as_deref(),
            Some("entry")
        );
        // The same ROIs give the same bytes.
        let again = encode_roi_set(&[("entry".into(), encode_ellipse(&a, "").unwrap())]).unwrap();
        assert_eq!(set, again);
    }

    #[test]
    fn a_corrupt_zip_or_entry_is_an_error() {
        assert!(matches!(
            decode_roi_set(b"not a zip"),
            Err(RoiError::Zip(_))
        ));
        let set = encode_roi_set(&[("bad".into(), b"Iout".to_vec())]).unwrap();
        let err = decode_roi_set(&set).unwrap_err();
        assert!(err.to_string().starts_with("bad.roi: truncated"), "{err}");
        let cut = &set[..set.len() / 2];
        assert!(decode_roi_set(cut).is_err());
    }

    proptest! {
        #[test]
        fn any_ellipse_round_trips(
            cx in 0.0..4000.0f64, cy in 0.0..4000.0f64, r1 in 1.0..500.0f64,
            ratio in 0.05..1.0f64, angle in 0.0..PI,
        ) {
            let e = Ellipse::new(cx, cy, r1, r1 * ratio, angle);
            let back = the_ellipse(&decode(&encode_ellipse(&e, "p").unwrap()).unwrap());
            // The format stores the axis end points as f32: half an ulp is under 1e-4 px below
            // 2,048 px and 1.2e-4 px below 4,096 (then 2.4e-4 up to the 4,500 tried here).
            let extent = cx.max(cy) + r1;
            let tol = if extent < 2048.0 { 1e-4 } else { 2.5e-4 };
            prop_assert!((back.center_x_px - e.center_x_px).abs() < tol);
            prop_assert!((back.center_y_px - e.center_y_px).abs() < tol);
            prop_assert!((back.r1_px - e.r1_px).abs() < tol);
            prop_assert!((back.r2_px - e.r2_px).abs() < tol);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = decode(&bytes);
            let _ = decode_roi_set(&bytes);
        }

        #[test]
        fn arbitrary_bytes_after_a_valid_signature_never_panic(
            rest in proptest::collection::vec(any::<u8>(), 0..600),
        ) {
            let mut bytes = MAGIC.to_vec();
            bytes.extend(rest);
            let _ = decode(&bytes);
        }

        #[test]
        fn corrupted_ellipse_rois_never_panic(
            at in 0usize..500, value in any::<u8>(), cut in 0usize..1200,
        ) {
            let mut bytes = encode_ellipse(&Ellipse::new(50.0, 50.0, 10.0, 5.0, 0.1), "abc").unwrap();
            let len = bytes.len();
            bytes[at % len] = value;
            bytes.truncate(cut.min(len));
            let _ = decode(&bytes);
        }
    }
}
