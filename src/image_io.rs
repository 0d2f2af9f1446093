//! Decoding any supported file to a grey-level image, with a safety limit on its size.
//!
//! The measuring pipeline works on a [`Grey`] frame at the source's own bit depth: 8-bit
//! sources (every JPEG) stay 8-bit, so a 3 Mpx frame costs 3 MB, not 12, and JPEGs are decoded
//! straight to their luma channel (no chroma upsampling or colour conversion). Values are read
//! as fractions of full scale through [`GreyPixel`].
//!
//! Files are read once into memory: the same bytes are hashed for `run.json` and decoded, so the
//! hash always describes exactly what was measured, and inputs are only ever opened for reading.

use image::{DynamicImage, ImageBuffer, ImageFormat, ImageReader, Limits, Luma};
use sha2::{Digest, Sha256};
use std::io::Cursor;
use std::path::Path;

/// A grey-level image with values in [0, 1] (whatever the bit depth of the source).
pub type GreyF32 = ImageBuffer<Luma<f32>, Vec<f32>>;

/// A pixel type the pipeline reads, as a fraction of its full scale.
pub trait GreyPixel: image::Primitive + Copy + Send + Sync + 'static {
    /// Multiply a raw value (as `f32`) by this to get [0, 1].
    const UNIT: f32;
    /// The raw value as `f32` (not scaled).
    fn raw_f32(self) -> f32;
}

impl GreyPixel for u8 {
    const UNIT: f32 = 1.0 / 255.0;
    #[inline]
    fn raw_f32(self) -> f32 {
        self as f32
    }
}

impl GreyPixel for u16 {
    const UNIT: f32 = 1.0 / 65535.0;
    #[inline]
    fn raw_f32(self) -> f32 {
        self as f32
    }
}

impl GreyPixel for f32 {
    const UNIT: f32 = 1.0;
    #[inline]
    fn raw_f32(self) -> f32 {
        self
    }
}

/// A grey image of any supported pixel type.
pub type GreyImage<P> = ImageBuffer<Luma<P>, Vec<P>>;

/// A decoded frame, grey, at the bit depth of its source.
#[derive(Debug, Clone)]
pub enum Grey {
    /// 8-bit sources: JPEG, 8-bit PNG/TIFF/BMP (colour converted with Rec. 709 weights; JPEG
    /// gives its own luma channel).
    U8(image::GrayImage),
    /// 16-bit PNG and TIFF.
    U16(GreyImage<u16>),
    /// Floating-point TIFF, and frames made in memory.
    F32(GreyF32),
}

impl Grey {
    /// Width and height (px).
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            Grey::U8(g) => g.dimensions(),
            Grey::U16(g) => g.dimensions(),
            Grey::F32(g) => g.dimensions(),
        }
    }

    /// The frame as 8-bit grey (rounded; shared, not copied, when it already is).
    pub fn to_u8(&self) -> std::borrow::Cow<'_, image::GrayImage> {
        use std::borrow::Cow;
        let conv = |v: f32| (v * 255.0).round().clamp(0.0, 255.0) as u8;
        match self {
            Grey::U8(g) => Cow::Borrowed(g),
            Grey::U16(g) => Cow::Owned(image::GrayImage::from_fn(g.width(), g.height(), |x, y| {
                Luma([conv(g.get_pixel(x, y)[0] as f32 / 65535.0)])
            })),
            Grey::F32(g) => Cow::Owned(image::GrayImage::from_fn(g.width(), g.height(), |x, y| {
                Luma([conv(g.get_pixel(x, y)[0])])
            })),
        }
    }

    /// An RGB copy to draw an overlay on.
    pub fn to_rgb8(&self) -> image::RgbImage {
        let grey = self.to_u8();
        let rgb = grey.as_raw().iter().flat_map(|&v| [v, v, v]).collect();
        image::RgbImage::from_raw(grey.width(), grey.height(), rgb).expect("3 bytes per pixel")
    }
}

/// The largest image orifice decodes, in pixels (width × height). A 2048×1536 microscope frame
/// has 3.1 Mpx; 100 Mpx leaves room for stitched or high-resolution frames while keeping a
/// hostile or corrupt header from making us allocate many gigabytes.
pub const MAX_PIXELS: u64 = 100_000_000;

/// File extensions (lower case) that a folder search treats as images.
pub const IMAGE_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "png", "tif", "tiff", "bmp"];

/// Why an image could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    /// The file could not be read at all.
    #[error("cannot read file: {0}")]
    Io(#[from] std::io::Error),
    /// The file is empty.
    #[error("empty file")]
    Empty,
    /// The content is not a format orifice reads.
    #[error("not a supported image (JPEG, PNG, TIFF or BMP), judged from its first bytes")]
    Unsupported,
    /// The header announces an image above the pixel limit.
    #[error("image is {width}×{height} = {} px, above the limit of {max_pixels} px (--max-pixels)", *width as u64 * *height as u64)]
    TooLarge {
        /// Width from the header.
        width: u32,
        /// Height from the header.
        height: u32,
        /// The limit in force.
        max_pixels: u64,
    },
    /// A JPEG without its end-of-image marker: the decoder would fill the missing rows in.
    #[error("truncated JPEG: no end-of-image marker in the last {JPEG_TAIL_BYTES} bytes")]
    TruncatedJpeg,
    /// The decoder failed (corrupt or truncated data).
    #[error("cannot decode {format} data: {reason}")]
    Decode {
        /// Detected container format.
        format: String,
        /// The decoder's own words.
        reason: String,
    },
}

/// How far from the end of a JPEG file its end-of-image marker (FF D9) may lie; cameras may pad
/// after it, but a file cut short has none near its end (an embedded thumbnail's marker sits
/// near the start).
pub const JPEG_TAIL_BYTES: usize = 4096;

/// Does this path name a file a folder search should treat as an image?
pub fn has_image_extension(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

/// The SHA-256 of some bytes, as lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// The SHA-256 of a file's bytes, as [`sha256_hex`] gives it, read in pieces (a file is not
/// held in memory to be hashed).
pub fn sha256_of_file(path: &Path) -> std::io::Result<String> {
    let mut hasher = Sha256::new();
    std::io::copy(&mut std::fs::File::open(path)?, &mut hasher)?;
    Ok(hex(&hasher.finalize()))
}

pub(crate) fn hex(digest: &[u8]) -> String {
    let mut s = String::with_capacity(2 * digest.len());
    for b in digest {
        use std::fmt::Write;
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// How many bytes from the start of a file tell its format: the longest signature `image`
/// checks is 12 bytes, so 64 leave room, and a file no longer than this is read whole by the
/// look at its signature.
pub const SIGNATURE_BYTES: usize = 64;

/// The format of a file from its first bytes (its signature, not its name), if orifice reads it.
/// `head` may be the whole file or only its first [`SIGNATURE_BYTES`].
pub fn format_from_signature(head: &[u8]) -> Result<ImageFormat, ImageIoError> {
    if head.is_empty() {
        return Err(ImageIoError::Empty);
    }
    match image::guess_format(head) {
        Ok(f @ (ImageFormat::Jpeg | ImageFormat::Png | ImageFormat::Tiff | ImageFormat::Bmp)) => {
            Ok(f)
        }
        _ => Err(ImageIoError::Unsupported),
    }
}

/// The checks every decoder makes before touching a pixel: a non-empty file in a supported
/// format (from its content, not its name), a JPEG with its end-of-image marker, and a header
/// within `max_pixels`. Returns the format.
pub fn check_header(bytes: &[u8], max_pixels: u64) -> Result<ImageFormat, ImageIoError> {
    let format = format_from_signature(bytes)?;
    let reader = ImageReader::with_format(Cursor::new(bytes), format);
    if format == ImageFormat::Jpeg {
        check_jpeg_end(bytes)?;
    }
    let (width, height) = reader
        .into_dimensions()
        .map_err(|e| decode_error(format, e.to_string()))?;
    check_size(width, height, max_pixels)?;
    Ok(format)
}

fn check_jpeg_end(bytes: &[u8]) -> Result<(), ImageIoError> {
    let tail = &bytes[bytes.len().saturating_sub(JPEG_TAIL_BYTES)..];
    if tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
        Ok(())
    } else {
        Err(ImageIoError::TruncatedJpeg)
    }
}

fn check_size(width: u32, height: u32, max_pixels: u64) -> Result<(), ImageIoError> {
    if width as u64 * height as u64 > max_pixels {
        return Err(ImageIoError::TooLarge {
            width,
            height,
            max_pixels,
        });
    }
    Ok(())
}

/// A decoder's complaint about data in `format`.
pub fn decode_error(format: ImageFormat, reason: String) -> ImageIoError {
    ImageIoError::Decode {
        format: format!("{format:?}").to_uppercase(),
        reason,
    }
}

/// Decode an in-memory file (format detected from its content, not its name).
pub fn decode(bytes: &[u8], max_pixels: u64) -> Result<DynamicImage, ImageIoError> {
    // The header first, so an oversized image is refused before any pixel is allocated.
    let format = check_header(bytes, max_pixels)?;
    let mut reader = ImageReader::with_format(Cursor::new(bytes), format);
    let mut limits = Limits::default();
    // Room for the largest decoded buffer (4 channels × 32-bit float) plus decoder scratch.
    limits.max_alloc = Some(max_pixels.saturating_mul(16).max(512 << 20));
    reader.limits(limits);
    reader
        .decode()
        .map_err(|e| decode_error(format, e.to_string()))
}

/// Decode an in-memory file to a [`Grey`] frame. JPEGs go straight to their luma channel;
/// other formats are decoded in full and converted at their own bit depth.
pub fn decode_grey(bytes: &[u8], max_pixels: u64) -> Result<Grey, ImageIoError> {
    match format_from_signature(bytes)? {
        ImageFormat::Jpeg => {
            if let Some(grey) = decode_jpeg_luma(bytes, max_pixels)? {
                return Ok(grey);
            }
        }
        ImageFormat::Tiff => {
            if let Some(grey) = decode_float_grey_tiff(bytes, max_pixels)? {
                return Ok(grey);
            }
        }
        _ => {}
    }
    let img = decode(bytes, max_pixels)?;
    Ok(match img {
        DynamicImage::ImageLuma8(g) => Grey::U8(g),
        DynamicImage::ImageLuma16(_)
        | DynamicImage::ImageLumaA16(_)
        | DynamicImage::ImageRgb16(_)
        | DynamicImage::ImageRgba16(_) => {
            let f = to_grey_f32(&img);
            Grey::U16(GreyImage::<u16>::from_fn(f.width(), f.height(), |x, y| {
                Luma([(f.get_pixel(x, y)[0] * 65535.0).round() as u16])
            }))
        }
        DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
            Grey::F32(to_grey_f32(&img))
        }
        other => {
            let f = to_grey_f32(&other);
            let (w, h) = f.dimensions();
            let raw = f
                .into_raw()
                .into_iter()
                .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect();
            Grey::U8(image::GrayImage::from_raw(w, h, raw).expect("buffer length matches"))
        }
    })
}

/// A JPEG decoded to its Y (luma) channel only, with the same checks as [`decode`]; `None` for
/// a CMYK or YCCK JPEG, which has no luma channel (zune-jpeg converts those only to RGB): it
/// goes through [`decode`] like any other colour image, the path `calibrate` takes for every
/// file.
fn decode_jpeg_luma(bytes: &[u8], max_pixels: u64) -> Result<Option<Grey>, ImageIoError> {
    use zune_core::{bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions};
    // The checks of `check_header`, on the header zune reads anyway.
    check_jpeg_end(bytes)?;
    let zune_error =
        |e: zune_jpeg::errors::DecodeErrors| decode_error(ImageFormat::Jpeg, e.to_string());
    let options = DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(usize::MAX)
        .set_max_height(usize::MAX)
        .jpeg_set_out_colorspace(ColorSpace::Luma);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    decoder.decode_headers().map_err(zune_error)?;
    if matches!(
        decoder.input_colorspace(),
        Some(ColorSpace::CMYK | ColorSpace::YCCK)
    ) {
        return Ok(None);
    }
    let (width, height) = decoder
        .dimensions()
        .expect("dimensions are known once the headers are decoded");
    let (width, height) = (width as u32, height as u32);
    check_size(width, height, max_pixels)?;
    let pixels = decoder.decode().map_err(zune_error)?;
    image::GrayImage::from_raw(width, height, pixels)
        .map(|g| Some(Grey::U8(g)))
        .ok_or_else(|| {
            decode_error(
                ImageFormat::Jpeg,
                "decoder returned fewer pixels than the header announces".into(),
            )
        })
}

/// A single-channel 32-bit floating-point TIFF (what ImageJ and many cameras' SDKs write), which
/// `image` 0.25 does not decode (it reads float TIFFs only as RGB and RGBA), read with the `tiff`
/// crate `image` itself uses. The samples are taken as fractions of full scale, 0.0 black and
/// 1.0 white (the convention of `image`'s own float images, so an 8-bit frame saved as float
/// v/255 measures as the 8-bit one), with values outside [0, 1] clamped and NaN read as black.
/// `None` for every other TIFF.
fn decode_float_grey_tiff(bytes: &[u8], max_pixels: u64) -> Result<Option<Grey>, ImageIoError> {
    use tiff::decoder::{Decoder, DecodingResult};
    use tiff::tags::{SampleFormat, Tag};
    let tiff_error = |e: tiff::TiffError| decode_error(ImageFormat::Tiff, e.to_string());
    let mut decoder = Decoder::new(Cursor::new(bytes)).map_err(tiff_error)?;
    let float = decoder
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .map_err(tiff_error)?
        .is_some_and(|f| {
            f.iter()
                .all(|&f| SampleFormat::from_u16(f) == Some(SampleFormat::IEEEFP))
        });
    if !float || decoder.colortype().map_err(tiff_error)? != tiff::ColorType::Gray(32) {
        return Ok(None);
    }
    let (width, height) = decoder.dimensions().map_err(tiff_error)?;
    check_size(width, height, max_pixels)?;
    let mut limits = tiff::decoder::Limits::default();
    // The whole frame is decoded at once: room for it (4 bytes a pixel) and no more.
    limits.decoding_buffer_size =
        usize::try_from(max_pixels.saturating_mul(4)).unwrap_or(usize::MAX);
    let mut decoder = decoder.with_limits(limits);
    match decoder.read_image().map_err(tiff_error)? {
        DecodingResult::F32(v) => {
            let v = v
                .into_iter()
                .map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) })
                .collect();
            GreyF32::from_raw(width, height, v)
                .map(|g| Some(Grey::F32(g)))
                .ok_or_else(|| {
                    decode_error(
                        ImageFormat::Tiff,
                        "decoder returned fewer pixels than the header announces".into(),
                    )
                })
        }
        _ => Err(decode_error(
            ImageFormat::Tiff,
            "32-bit float samples did not decode as floats".into(),
        )),
    }
}

/// Read and decode a file. Its first [`SIGNATURE_BYTES`] are read first, and a file whose
/// signature is not a supported image is refused without reading the rest (a 1 GB file named
/// `.tif` costs 64 bytes, not 1 GB of memory). The SHA-256 of the bytes comes back whenever the
/// whole file was read, even if it could not be decoded, so the run record identifies every
/// image input; a file refused from its signature alone has none (unless it is no longer than
/// the signature, and so was read whole).
pub fn load(path: &Path, max_pixels: u64) -> (Option<String>, Result<DynamicImage, ImageIoError>) {
    load_with(path, |bytes| decode(bytes, max_pixels))
}

/// [`load`] with another decoder (a measuring backend's, say).
pub fn load_with<T>(
    path: &Path,
    decode: impl FnOnce(&[u8]) -> Result<T, ImageIoError>,
) -> (Option<String>, Result<T, ImageIoError>) {
    match read_image_file(path) {
        Ok(bytes) => (Some(sha256_hex(&bytes)), decode(&bytes)),
        Err((bytes, e)) => (bytes.map(|b| sha256_hex(&b)), Err(e)),
    }
}

/// The whole file, if its signature is a supported image; otherwise the error, with the bytes
/// when the file was short enough to have been read whole anyway.
fn read_image_file(path: &Path) -> Result<Vec<u8>, (Option<Vec<u8>>, ImageIoError)> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|e| (None, e.into()))?;
    let mut bytes = Vec::with_capacity(SIGNATURE_BYTES);
    (&mut file)
        .take(SIGNATURE_BYTES as u64)
        .read_to_end(&mut bytes)
        .map_err(|e| (None, e.into()))?;
    let whole = bytes.len() < SIGNATURE_BYTES;
    if let Err(e) = format_from_signature(&bytes) {
        return Err((whole.then_some(bytes), e));
    }
    if !whole {
        if let Ok(meta) = file.metadata() {
            // One allocation of the right size, not a doubling series.
            let rest = meta.len().saturating_sub(bytes.len() as u64);
            bytes.reserve_exact(usize::try_from(rest).unwrap_or(0));
        }
        file.read_to_end(&mut bytes).map_err(|e| (None, e.into()))?;
    }
    Ok(bytes)
}

/// Convert to grey in [0, 1] with Rec. 709 luma weights (what `image` uses for its own luma),
/// keeping the full precision of 16-bit and float sources.
pub fn to_grey_f32(img: &DynamicImage) -> GreyF32 {
    const WR: f32 = 0.2126;
    const WG: f32 = 0.7152;
    const WB: f32 = 0.0722;
    let (w, h) = (img.width(), img.height());
    let n = w as usize * h as usize;
    let mut out = Vec::with_capacity(n);
    match img {
        DynamicImage::ImageLuma8(b) => out.extend(b.as_raw().iter().map(|&v| v as f32 / 255.0)),
        DynamicImage::ImageLumaA8(b) => {
            out.extend(b.as_raw().chunks_exact(2).map(|p| p[0] as f32 / 255.0))
        }
        DynamicImage::ImageLuma16(b) => out.extend(b.as_raw().iter().map(|&v| v as f32 / 65535.0)),
        DynamicImage::ImageLumaA16(b) => {
            out.extend(b.as_raw().chunks_exact(2).map(|p| p[0] as f32 / 65535.0))
        }
        DynamicImage::ImageRgb8(b) => out.extend(
            b.as_raw()
                .chunks_exact(3)
                .map(|p| (WR * p[0] as f32 + WG * p[1] as f32 + WB * p[2] as f32) / 255.0),
        ),
        DynamicImage::ImageRgba8(b) => out.extend(
            b.as_raw()
                .chunks_exact(4)
                .map(|p| (WR * p[0] as f32 + WG * p[1] as f32 + WB * p[2] as f32) / 255.0),
        ),
        DynamicImage::ImageRgb16(b) => out.extend(
            b.as_raw()
                .chunks_exact(3)
                .map(|p| (WR * p[0] as f32 + WG * p[1] as f32 + WB * p[2] as f32) / 65535.0),
        ),
        DynamicImage::ImageRgba16(b) => out.extend(
            b.as_raw()
                .chunks_exact(4)
                .map(|p| (WR * p[0] as f32 + WG * p[1] as f32 + WB * p[2] as f32) / 65535.0),
        ),
        other => {
            let rgb = other.to_rgb32f();
            out.extend(
                rgb.as_raw()
                    .chunks_exact(3)
                    .map(|p| (WR * p[0] + WG * p[1] + WB * p[2]).clamp(0.0, 1.0)),
            )
        }
    }
    debug_assert_eq!(out.len(), n);
    GreyF32::from_raw(w, h, out).expect("buffer length matches dimensions")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_files_hash_is_the_hash_of_its_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.bin");
        // More than one read buffer, so the pieces are joined in order.
        let bytes: Vec<u8> = (0..100_000u32).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(sha256_of_file(&path).unwrap(), sha256_hex(&bytes));
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
    use image::{ImageEncoder, Rgb, RgbImage};

    fn encode(img: &DynamicImage, format: ImageFormat) -> Vec<u8> {
        let mut buf = Cursor::new(Vec::new());
        img.write_to(&mut buf, format).unwrap();
        buf.into_inner()
    }

    #[test]
    fn every_supported_format_decodes_to_the_same_grey() {
        let rgb = RgbImage::from_fn(16, 8, |x, y| Rgb([(x * 15) as u8, (y * 30) as u8, 100]));
        let dynimg = DynamicImage::ImageRgb8(rgb);
        let reference = to_grey_f32(&dynimg);
        for format in [ImageFormat::Png, ImageFormat::Tiff, ImageFormat::Bmp] {
            let bytes = encode(&dynimg, format);
            let back = to_grey_f32(&decode(&bytes, MAX_PIXELS).unwrap());
            assert_eq!(back.as_raw(), reference.as_raw(), "{format:?}");
        }
        let jpeg = decode(&encode(&dynimg, ImageFormat::Jpeg), MAX_PIXELS).unwrap();
        assert_eq!((jpeg.width(), jpeg.height()), (16, 8));
    }

    #[test]
    fn sixteen_bit_grey_keeps_its_precision() {
        let img = ImageBuffer::<Luma<u16>, _>::from_fn(4, 4, |x, _| Luma([x as u16 * 1000 + 1]));
        let bytes = encode(&DynamicImage::ImageLuma16(img), ImageFormat::Tiff);
        let g = to_grey_f32(&decode(&bytes, MAX_PIXELS).unwrap());
        assert!((g.get_pixel(3, 0)[0] - 3001.0 / 65535.0).abs() < 1e-7);
    }

    #[test]
    fn bad_bytes_give_clear_errors() {
        assert!(matches!(decode(&[], MAX_PIXELS), Err(ImageIoError::Empty)));
        assert!(matches!(
            decode(b"hello, this is text", MAX_PIXELS),
            Err(ImageIoError::Unsupported)
        ));
        let png = encode(
            &DynamicImage::ImageRgb8(RgbImage::new(64, 64)),
            ImageFormat::Png,
        );
        let truncated = &png[..png.len() / 2];
        let err = decode(truncated, MAX_PIXELS).unwrap_err();
        assert!(matches!(err, ImageIoError::Decode { .. }), "{err}");
        let jpeg = encode(
            &DynamicImage::ImageRgb8(RgbImage::from_fn(256, 256, |x, y| {
                Rgb([x as u8, y as u8, 7])
            })),
            ImageFormat::Jpeg,
        );
        assert!(decode(&jpeg, MAX_PIXELS).is_ok());
        for cut in [jpeg.len() / 2, jpeg.len() * 95 / 100, jpeg.len() - 2] {
            let err = decode(&jpeg[..cut], MAX_PIXELS).unwrap_err();
            assert!(
                matches!(err, ImageIoError::TruncatedJpeg),
                "cut at {cut}: {err}"
            );
        }
    }

    #[test]
    fn a_non_image_is_refused_from_its_first_bytes_without_reading_the_rest() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("huge.tif");
        // A sparse 1 GiB file of zeros: no disk space, but reading it whole would take 1 GiB.
        std::fs::File::create(&path)
            .unwrap()
            .set_len(1 << 30)
            .unwrap();
        let mut decoded = false;
        let (sha, result) = load_with(&path, |_| {
            decoded = true;
            Ok(())
        });
        assert!(
            matches!(result, Err(ImageIoError::Unsupported)),
            "{result:?}"
        );
        assert!(
            !decoded,
            "the decoder never sees a file with no image signature"
        );
        assert_eq!(sha, None, "a file not read whole has no hash");
        // A short non-image is read whole by the look at its signature, so it keeps its hash.
        let short = tmp.path().join("notes.png");
        std::fs::write(&short, b"notes").unwrap();
        let (sha, result) = load(&short, MAX_PIXELS);
        assert!(matches!(result, Err(ImageIoError::Unsupported)));
        assert_eq!(sha.as_deref(), Some(sha256_hex(b"notes").as_str()));
    }

    /// A baseline JPEG of four components (Adobe APP14, transform 0: CMYK) whose blocks are all
    /// zero coefficients, i.e. every sample is 128: the smallest CMYK JPEG there is, written by
    /// hand because neither `image` nor zune-jpeg encodes CMYK.
    fn flat_cmyk_jpeg(blocks_x: u16, blocks_y: u16) -> Vec<u8> {
        let mut j = vec![0xFF, 0xD8];
        // APP14 "Adobe": version 100, flags 0, 0, transform 0 (CMYK, no YCC).
        j.extend([0xFF, 0xEE, 0x00, 0x0E]);
        j.extend(b"Adobe");
        j.extend([0x00, 0x64, 0x00, 0x00, 0x00, 0x00, 0x00]);
        // One quantisation table, all ones.
        j.extend([0xFF, 0xDB, 0x00, 0x43, 0x00]);
        j.extend([1u8; 64]);
        // SOF0: 8 bits, height, width, 4 components, 1×1 sampling, table 0.
        let (w, h) = (blocks_x * 8, blocks_y * 8);
        j.extend([0xFF, 0xC0, 0x00, 8 + 3 * 4, 8]);
        j.extend(h.to_be_bytes());
        j.extend(w.to_be_bytes());
        j.push(4);
        for id in 1..=4u8 {
            j.extend([id, 0x11, 0x00]);
        }
        // A DC table with one 1-bit code for category 0, an AC table with one for end-of-block.
        for class in [0x00u8, 0x10] {
            j.extend([0xFF, 0xC4, 0x00, 0x14, class, 1]);
            j.extend([0u8; 15]);
            j.push(0x00);
        }
        // SOS: 4 components, tables 0/0, full spectral range.
        j.extend([0xFF, 0xDA, 0x00, 6 + 2 * 4, 4]);
        for id in 1..=4u8 {
            j.extend([id, 0x00]);
        }
        j.extend([0x00, 0x3F, 0x00]);
        // Each block is the DC code and the EOB code, "0" and "0": one zero byte per MCU.
        j.extend(std::iter::repeat_n(
            0u8,
            blocks_x as usize * blocks_y as usize,
        ));
        j.extend([0xFF, 0xD9]);
        j
    }

    #[test]
    fn a_cmyk_jpeg_decodes_to_the_grey_of_its_colours() {
        let jpeg = flat_cmyk_jpeg(4, 2);
        // `calibrate`'s path: the full colour decode and Rec. 709 luma.
        let reference = to_grey_f32(&decode(&jpeg, MAX_PIXELS).unwrap());
        let grey = decode_grey(&jpeg, MAX_PIXELS).expect("a CMYK JPEG decodes for measure too");
        assert_eq!(grey.dimensions(), (32, 16));
        let expected: Vec<u8> = reference
            .as_raw()
            .iter()
            .map(|&v| (v * 255.0).round() as u8)
            .collect();
        assert_eq!(grey.to_u8().as_raw(), &expected);
    }

    #[test]
    fn a_float_grey_tiff_is_read_as_fractions_of_full_scale_clamped() {
        let values: Vec<f32> = vec![0.0, 0.25, 0.5, 1.0, -0.5, 2.0, f32::NAN, 128.0 / 255.0];
        let mut bytes = Cursor::new(Vec::new());
        tiff::encoder::TiffEncoder::new(&mut bytes)
            .unwrap()
            .write_image::<tiff::encoder::colortype::Gray32Float>(4, 2, &values)
            .unwrap();
        let grey = decode_grey(bytes.get_ref(), MAX_PIXELS).expect("float grey TIFF decodes");
        let Grey::F32(g) = &grey else {
            panic!("float stays float: {grey:?}")
        };
        assert_eq!(
            g.as_raw(),
            &[0.0, 0.25, 0.5, 1.0, 0.0, 1.0, 0.0, 128.0 / 255.0]
        );
        assert_eq!(grey.to_u8().as_raw(), &[0, 64, 128, 255, 0, 255, 0, 128]);
        let err = decode_grey(bytes.get_ref(), 7).unwrap_err();
        assert!(matches!(err, ImageIoError::TooLarge { .. }), "{err}");
    }

    #[test]
    fn oversized_images_are_refused_from_the_header() {
        let mut bytes = Vec::new();
        image::codecs::png::PngEncoder::new(&mut bytes)
            .write_image(&[0u8; 100 * 100], 100, 100, image::ExtendedColorType::L8)
            .unwrap();
        let err = decode(&bytes, 5000).unwrap_err();
        assert!(matches!(err, ImageIoError::TooLarge { .. }), "{err}");
        assert_eq!(
            err.to_string(),
            "image is 100×100 = 10000 px, above the limit of 5000 px (--max-pixels)"
        );
        assert!(decode(&bytes, 10_000).is_ok());
    }
}
