//! Fuzzing of every reader of untrusted input (issue 12), with proptest at scale instead of
//! cargo-fuzz (which needs a nightly toolchain).
//!
//! Targets: the image decoders `measure` and `calibrate` use ([`image_io::decode_grey`] and
//! [`image_io::decode`]), the CSV readers (manifest, measurements for `orifice table`,
//! decisions, `fit` points, `fracture-work` curves), the calibration TOML and the model TOML.
//! Each gets random input from a grammar of plausible-but-wrong files, or mutations of valid
//! ones. The property is the same everywhere: no panic, no hang (each case has a timeout), no
//! out-of-memory-sized allocation (a capped global allocator aborts the case), an error with a
//! message, and an accepted file whose values later code can use.
//!
//! `ORIFICE_FUZZ_CASES` sets the number of cases per target (default [`DEFAULT_CASES`], so a
//! plain `cargo test` stays quick); a long run is
//! `ORIFICE_FUZZ_CASES=200000 cargo test --release --test fuzz`.

use orifice::calibrate::file as calfile;
use orifice::commands::{fit, fracture_work, table};
use orifice::decisions::Decisions;
use orifice::image_io::{self, ImageIoError};
use orifice::simulate::Model;
use orifice::{Ellipse, Measurement, Status};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError};
use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::path::Path;

// ---------------------------------------------------------------------------
// The harness.

/// Cases per target when `ORIFICE_FUZZ_CASES` is not set: a few seconds for the whole file.
const DEFAULT_CASES: u32 = 64;

/// A case that runs longer than this has hung: every input here is at most some tens of KiB.
const CASE_TIMEOUT_MS: u32 = 20_000;

/// The pixel limit the images are decoded with: far above the fuzzed images (at most a few
/// thousand pixels), far below what a hostile header may claim.
const FUZZ_MAX_PIXELS: u64 = 4_000_000;

/// The largest single allocation a reader may make. `image_io::decode` lets a decoder allocate
/// up to 512 MiB for any image (and 16 bytes per pixel of the limit above); anything beyond is
/// a header being trusted, and the allocator below refuses it, which aborts the case.
const MAX_ALLOCATION_BYTES: usize = 600 << 20;

/// The system allocator, refusing any single allocation above [`MAX_ALLOCATION_BYTES`]: Rust
/// then aborts with "memory allocation of N bytes failed" and proptest (which runs the cases
/// in a child process) reports the input.
struct CappedAlloc;

// SAFETY: every call is forwarded to `System` unchanged, or refused with a null pointer, which
// is what `GlobalAlloc` allows for a failed allocation.
unsafe impl GlobalAlloc for CappedAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION_BYTES {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION_BYTES {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ALLOCATION_BYTES {
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CappedAlloc = CappedAlloc;

fn cases() -> u32 {
    match std::env::var("ORIFICE_FUZZ_CASES") {
        Ok(s) => s
            .parse()
            .unwrap_or_else(|_| panic!("ORIFICE_FUZZ_CASES must be a whole number, got `{s}`")),
        Err(_) => DEFAULT_CASES,
    }
}

/// Every target's configuration: the case count from the environment, each case in a child
/// process with a timeout (so an abort or a hang is reported with its input), and no
/// regression files (the inputs found are fixed cases below, with names).
fn config() -> Config {
    Config {
        cases: cases(),
        timeout: CASE_TIMEOUT_MS,
        fork: true,
        failure_persistence: None,
        ..Config::default()
    }
}

/// An error must say something.
fn clear(message: String) -> Result<(), TestCaseError> {
    prop_assert!(!message.trim().is_empty(), "an empty error message");
    Ok(())
}

/// A file's bytes, shown escaped (a failing case prints as text, not as a list of numbers).
#[derive(Clone)]
struct Bytes(Vec<u8>);

impl std::fmt::Debug for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "b\"{}\"", self.0.escape_ascii())
    }
}

impl std::ops::Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.0
    }
}

/// A file in a per-process temporary folder (the readers under test take paths).
fn write_case(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    thread_local! {
        static DIR: tempfile::TempDir = tempfile::tempdir().expect("a temporary folder");
    }
    let path = DIR.with(|d| d.path().join(name));
    std::fs::write(&path, bytes).expect("the case file is written");
    path
}

// ---------------------------------------------------------------------------
// 1. Images.

fn encode(img: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, format)
        .unwrap_or_else(|e| panic!("{format:?} encodes: {e}"));
    out.into_inner()
}

/// Small valid files of every supported format and the pixel types each writes: the seeds
/// the mutations start from.
fn seeds() -> &'static [Vec<u8>] {
    use image::{DynamicImage as D, ImageFormat as F};
    static SEEDS: std::sync::OnceLock<Vec<Vec<u8>>> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        // A dark disc on a gradient: the frame of a hole, so a decoded seed reaches the rim
        // search too.
        let (w, h) = (40u32, 30u32);
        let value = |x: u32, y: u32| {
            let (dx, dy) = (x as f32 - 20.0, y as f32 - 15.0);
            if dx * dx + dy * dy < 64.0 {
                0.1
            } else {
                0.5 + 0.01 * x as f32
            }
        };
        let l8 = image::GrayImage::from_fn(w, h, |x, y| image::Luma([(value(x, y) * 255.0) as u8]));
        let l16 = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(w, h, |x, y| {
            image::Luma([(value(x, y) * 65535.0) as u16])
        });
        let rgb8 = D::ImageLuma8(l8.clone()).to_rgb8();
        let rgba8 = D::ImageLuma8(l8.clone()).to_rgba8();
        let rgb32f = D::ImageLuma8(l8.clone()).to_rgb32f();
        let (l8, l16, rgb8, rgba8, rgb32f) = (
            D::ImageLuma8(l8),
            D::ImageLuma16(l16),
            D::ImageRgb8(rgb8),
            D::ImageRgba8(rgba8),
            D::ImageRgb32F(rgb32f),
        );
        vec![
            encode(&l8, F::Png),
            encode(&l16, F::Png),
            encode(&rgba8, F::Png),
            encode(&l8, F::Jpeg),
            encode(&rgb8, F::Jpeg),
            encode(&l8, F::Tiff),
            encode(&l16, F::Tiff),
            encode(&rgb8, F::Tiff),
            encode(&rgb32f, F::Tiff),
            encode(&rgb8, F::Bmp),
            encode(&rgba8, F::Bmp),
        ]
    })
}

/// The first bytes of each supported format, so random data reaches the decoders and is not
/// all refused by the format sniffing.
const MAGICS: [&[u8]; 7] = [
    b"\x89PNG\r\n\x1a\n",
    b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR",
    b"\xff\xd8\xff",
    b"\xff\xd8\xff\xe0\0\x10JFIF\0",
    b"II*\0",
    b"MM\0*",
    b"BM",
];

/// One edit of a file. Positions are taken modulo the file's length.
#[derive(Debug, Clone)]
enum Mutation {
    Flip {
        at: usize,
        bit: u8,
    },
    Set {
        at: usize,
        byte: u8,
    },
    Truncate {
        at: usize,
    },
    Delete {
        at: usize,
        len: usize,
    },
    Insert {
        at: usize,
        bytes: Vec<u8>,
    },
    /// A piece of another seed, put in place of the bytes there.
    Splice {
        at: usize,
        seed: usize,
        from: usize,
        len: usize,
    },
    /// A 16- or 32-bit field set to an extreme value (dimensions, offsets, counts, lengths).
    Field {
        at: usize,
        value: u32,
        wide: bool,
        big_endian: bool,
    },
}

/// Positions near the start (the headers) are chosen as often as anywhere.
fn position() -> impl Strategy<Value = usize> {
    prop_oneof![0usize..64, any::<usize>()]
}

fn extreme_u32() -> impl Strategy<Value = u32> {
    prop_oneof![
        Just(0u32),
        Just(1),
        Just(0xFFFF),
        Just(0x7FFF_FFFF),
        Just(0x8000_0000),
        Just(u32::MAX),
        any::<u32>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (position(), 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        (position(), any::<u8>()).prop_map(|(at, byte)| Mutation::Set { at, byte }),
        position().prop_map(|at| Mutation::Truncate { at }),
        (position(), 1usize..64).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (position(), prop::collection::vec(any::<u8>(), 1..32))
            .prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        (position(), any::<usize>(), any::<usize>(), 1usize..256).prop_map(
            |(at, seed, from, len)| Mutation::Splice {
                at,
                seed,
                from,
                len
            }
        ),
        (position(), extreme_u32(), any::<bool>(), any::<bool>()).prop_map(
            |(at, value, wide, big_endian)| Mutation::Field {
                at,
                value,
                wide,
                big_endian
            }
        ),
    ]
}

fn mutate(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let n = bytes.len();
    match *m {
        Mutation::Flip { at, bit } => bytes[at % n] ^= 1 << bit,
        Mutation::Set { at, byte } => bytes[at % n] = byte,
        Mutation::Truncate { at } => bytes.truncate(at % n),
        Mutation::Delete { at, len } => {
            let at = at % n;
            bytes.drain(at..(at + len).min(n));
        }
        Mutation::Insert { at, bytes: ref ins } => {
            let at = at % n;
            bytes.splice(at..at, ins.iter().copied());
        }
        Mutation::Splice {
            at,
            seed,
            from,
            len,
        } => {
            let other = &seeds()[seed % seeds().len()];
            let from = from % other.len();
            let piece = &other[from..(from + len).min(other.len())];
            let at = at % n;
            let end = (at + piece.len()).min(n);
            bytes.splice(at..end, piece.iter().copied());
        }
        Mutation::Field {
            at,
            value,
            wide,
            big_endian,
        } => {
            let field: Vec<u8> = match (wide, big_endian) {
                (true, true) => value.to_be_bytes().to_vec(),
                (true, false) => value.to_le_bytes().to_vec(),
                (false, true) => (value as u16).to_be_bytes().to_vec(),
                (false, false) => (value as u16).to_le_bytes().to_vec(),
            };
            let at = at % n;
            let end = (at + field.len()).min(n);
            bytes[at..end].copy_from_slice(&field[..end - at]);
        }
    }
}

/// The image property: both decoders refuse the bytes with a message, or give a frame within
/// the pixel limit that the hole search takes without panicking.
fn check_image(bytes: &[u8]) -> Result<(), TestCaseError> {
    match image_io::decode(bytes, FUZZ_MAX_PIXELS) {
        Ok(img) => prop_assert!(img.width() as u64 * img.height() as u64 <= FUZZ_MAX_PIXELS),
        Err(e) => clear(e.to_string())?,
    }
    match image_io::decode_grey(bytes, FUZZ_MAX_PIXELS) {
        Ok(grey) => {
            let (w, h) = grey.dimensions();
            prop_assert!(w as u64 * h as u64 <= FUZZ_MAX_PIXELS);
            // What `measure` does next; its errors are rows, but it must not panic.
            if let Err(e) =
                orifice::segment::find_hole_in(&grey, &orifice::segment::SegmentOptions::default())
            {
                clear(e.to_string())?;
            }
        }
        Err(e) => clear(e.to_string())?,
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn images_random_bytes(magic in prop::option::of(prop::sample::select(&MAGICS[..])),
                           body in prop::collection::vec(any::<u8>(), 0..4096)) {
        let mut bytes = magic.map(<[u8]>::to_vec).unwrap_or_default();
        bytes.extend(body);
        check_image(&bytes)?;
    }

    #[test]
    fn images_mutated_valid_files(seed in any::<usize>(),
                                  edits in prop::collection::vec(mutation(), 1..8)) {
        let mut bytes = seeds()[seed % seeds().len()].clone();
        for m in &edits {
            mutate(&mut bytes, m);
        }
        check_image(&bytes)?;
    }

    #[test]
    fn images_huge_declared_dimensions(format in 0usize..4, w in 1u32..=u32::MAX, h in 1u32..=u32::MAX) {
        let (bytes, w, h) = with_dimensions(format, w, h);
        let err = image_io::decode(&bytes, FUZZ_MAX_PIXELS);
        let err_grey = image_io::decode_grey(&bytes, FUZZ_MAX_PIXELS);
        if w as u64 * h as u64 > FUZZ_MAX_PIXELS {
            for e in [err.err(), err_grey.err()] {
                match e {
                    Some(ImageIoError::TooLarge { width, height, .. }) => {
                        prop_assert_eq!((width, height), (w, h));
                    }
                    // A decoder may refuse an impossible size on its own, before ours.
                    Some(other @ ImageIoError::Decode { .. }) => clear(other.to_string())?,
                    other => prop_assert!(false, "{w}×{h} gave {other:?}"),
                }
            }
        } else {
            check_image(&bytes)?;
        }
    }
}

/// The CRC-32 of PNG chunks (ISO 3309, polynomial 0xEDB88320), bit by bit: a few dozen bytes
/// per case.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A valid small file of a format (0 PNG, 1 JPEG, 2 TIFF, 3 BMP) whose header declares the
/// given size instead of its own, with the size as each format can store it.
fn with_dimensions(format: usize, w: u32, h: u32) -> (Vec<u8>, u32, u32) {
    let s = seeds();
    match format {
        0 => {
            // IHDR is the first chunk: width and height at bytes 16–23, its CRC (over the
            // chunk type and data) at 29–32. PNG allows up to 2³¹ − 1.
            let (w, h) = (w.min(0x7FFF_FFFF), h.min(0x7FFF_FFFF));
            let mut b = s[0].clone();
            b[16..20].copy_from_slice(&w.to_be_bytes());
            b[20..24].copy_from_slice(&h.to_be_bytes());
            let crc = crc32(&b[12..29]);
            b[29..33].copy_from_slice(&crc.to_be_bytes());
            (b, w, h)
        }
        1 => {
            // The baseline frame header SOF0: FF C0, length, precision, height, width (16 bit).
            let (w, h) = (w.clamp(1, 0xFFFF), h.clamp(1, 0xFFFF));
            let mut b = s[3].clone();
            let sof = b
                .windows(2)
                .position(|m| m == [0xFF, 0xC0])
                .expect("the JPEG encoder writes a baseline frame");
            b[sof + 5..sof + 7].copy_from_slice(&(h as u16).to_be_bytes());
            b[sof + 7..sof + 9].copy_from_slice(&(w as u16).to_be_bytes());
            (b, w, h)
        }
        2 => {
            // The first IFD's ImageWidth (256), ImageLength (257) and RowsPerStrip (278)
            // entries, rewritten as LONG values (type 4, count 1): one strip of the whole
            // height, as the seed's one strip, so the header is consistent.
            let mut b = s[5].clone();
            assert_eq!(&b[..4], b"II*\0", "the TIFF encoder writes little-endian");
            let ifd = u32::from_le_bytes(b[4..8].try_into().unwrap()) as usize;
            let count = u16::from_le_bytes(b[ifd..ifd + 2].try_into().unwrap()) as usize;
            for k in 0..count {
                let e = ifd + 2 + 12 * k;
                let tag = u16::from_le_bytes(b[e..e + 2].try_into().unwrap());
                let value = match tag {
                    256 => w,
                    257 | 278 => h,
                    _ => continue,
                };
                b[e + 2..e + 4].copy_from_slice(&4u16.to_le_bytes());
                b[e + 4..e + 8].copy_from_slice(&1u32.to_le_bytes());
                b[e + 8..e + 12].copy_from_slice(&value.to_le_bytes());
            }
            (b, w, h)
        }
        _ => {
            // BITMAPINFOHEADER: width and height as signed 32-bit at bytes 18 and 22 (a
            // negative height is a top-down image of that size).
            let (w, h) = (w.min(0x7FFF_FFFF), h.min(0x7FFF_FFFF));
            let mut b = s[9].clone();
            b[18..22].copy_from_slice(&(w as i32).to_le_bytes());
            b[22..26].copy_from_slice(&(h as i32).to_le_bytes());
            (b, w, h)
        }
    }
}

#[test]
fn a_jpeg_with_a_corrupt_width_is_refused_by_the_hole_search() {
    // The input images_mutated_valid_files found: byte 27 of the 8-bit JPEG seed is in its
    // frame header's width, which becomes 59688; the decoder pads the missing columns, and
    // the hole search took 10 s over the strip (more than the timeout beside other builds).
    let mut bytes = seeds()[3].clone();
    bytes[27] = 233;
    let grey = image_io::decode_grey(&bytes, FUZZ_MAX_PIXELS).unwrap();
    assert_eq!(grey.dimensions(), (59688, 30));
    let Err(err) =
        orifice::segment::find_hole_in(&grey, &orifice::segment::SegmentOptions::default())
    else {
        panic!("a strip is refused");
    };
    assert!(
        matches!(err, orifice::segment::SearchAreaError::TooElongated { .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("too elongated"), "{err}");
}

#[test]
fn every_seed_decodes_and_every_format_refuses_a_huge_header() {
    for (i, seed) in seeds().iter().enumerate() {
        assert!(
            image_io::decode_grey(seed, FUZZ_MAX_PIXELS).is_ok(),
            "seed {i}"
        );
    }
    for format in 0..4 {
        let (bytes, w, h) = with_dimensions(format, 60_000, 60_000);
        for e in [
            image_io::decode(&bytes, FUZZ_MAX_PIXELS).unwrap_err(),
            image_io::decode_grey(&bytes, FUZZ_MAX_PIXELS).unwrap_err(),
        ] {
            assert!(
                matches!(e, ImageIoError::TooLarge { width, height, .. } if (width, height) == (w, h)),
                "format {format}: {e}"
            );
        }
    }
}

// ---------------------------------------------------------------------------
// 2. CSV files.

/// Cells a hand-made or damaged CSV file may hold: numbers at and beyond the edges of `f64`,
/// words, statuses and decisions in the wrong case, quoting right and wrong, non-UTF-8 bytes.
const CELLS: &[&str] = &[
    "",
    " ",
    "0",
    "-0",
    "1",
    "2.5",
    "-3",
    "40",
    "100",
    "773.4",
    "1e-9",
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "1e-400",
    "5e-324",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "+1",
    "0x10",
    "1,5",
    "1.5.2",
    "ok",
    "OK",
    "review",
    "no_hole",
    "rejected",
    "error",
    "bogus",
    "accept",
    "reject",
    "Accept",
    "maybe",
    "a.png",
    "a.png",
    "v040/hole_0001.jpg",
    "../up.png",
    "/abs/path.tif",
    "dir/",
    "héllo",
    "\"quoted, with comma\"",
    "\"a \"\"quote\"\"\"",
    "\"unterminated",
    "\"\"",
    "x\"y",
    "\u{feff}",
    "\u{0}",
    "\u{fffd}",
    "\t1\t",
    "2x",
    "default",
    "a;b",
    "日本",
];

/// A plausible CSV file: a header from `columns` (plus wrong names, so duplicates, misspellings
/// and missing columns all occur), rows of cells from [`CELLS`] with the right or a wrong
/// count, and a random BOM, separator, line ending and tail of raw bytes.
fn csv_file(columns: &'static [&'static str]) -> impl Strategy<Value = Bytes> {
    // Mostly the reader's own columns in any order, so the rows are read; then a few names
    // put in or over them: duplicates, misspellings, empty names.
    let own = Just(columns.to_vec()).prop_shuffle();
    let wrong = prop_oneof![
        prop::sample::select(columns),
        prop::sample::select(
            &[
                "File",
                " file ",
                "velocity",
                "px/mm",
                "x ",
                "Y",
                "notes",
                "",
                "\u{feff}file",
                "file\"",
                "a;b"
            ][..]
        ),
    ];
    let edits = prop::collection::vec((any::<usize>(), wrong, any::<bool>()), 0..3);
    let header = (own, 0..=columns.len(), edits).prop_map(|(mut own, keep, edits)| {
        // Usually all of them; sometimes some are missing.
        if keep < columns.len() / 2 {
            own.truncate(keep);
        }
        for (at, name, replace) in edits {
            let at = at % (own.len() + 1);
            if replace && at < own.len() {
                own[at] = name;
            } else {
                own.insert(at, name);
            }
        }
        own
    });
    // Each cell usually from its column's own kind of value, else from any.
    let row = (
        prop::collection::vec((0u8..10, any::<usize>()), 0..8),
        any::<bool>(),
    );
    let rows = prop::collection::vec(row, 0..10);
    let separator = prop::sample::select(&[",", ",", ",", ";", "\t"][..]);
    let newline = prop::sample::select(&["\n", "\r\n", "\r", "\n\n"][..]);
    let tail = prop::option::weighted(0.1, prop::collection::vec(any::<u8>(), 1..16));
    (any::<bool>(), header, rows, separator, newline, tail).prop_map(
        |(bom, header, rows, sep, nl, tail)| {
            let mut out = Vec::new();
            if bom {
                out.extend_from_slice("\u{feff}".as_bytes());
            }
            out.extend_from_slice(header.join(sep).as_bytes());
            for (cells, fit_header) in rows {
                out.extend_from_slice(nl.as_bytes());
                // Most rows have as many cells as the header, so the values are reached.
                let n = if fit_header {
                    header.len()
                } else {
                    cells.len()
                };
                let line: Vec<&str> = (0..n)
                    .map(|i| {
                        let (kind, pick) = cells.get(i).copied().unwrap_or((9, 0));
                        let pool = match header.get(i) {
                            Some(name) if kind < 8 => cells_for(name),
                            _ => CELLS,
                        };
                        pool[pick % pool.len()]
                    })
                    .collect();
                out.extend_from_slice(line.join(sep).as_bytes());
            }
            if let Some(t) = tail {
                out.extend(t);
            }
            Bytes(out)
        },
    )
}

const NUMBERS: &[&str] = &[
    "0", "-0", "1", "2.5", "-3", "40", "100", "773.4", "1e-9", "1e308", "-1e308", "1e400",
    "-1e400", "1e-400", "5e-324", "1e-320", "1e-200", "1e200", "NaN", "inf", "-inf", "", "0.001",
    "3", "7", "12.25", "1e5",
];
const FILES: &[&str] = &[
    "a.png",
    "b.png",
    "a.png",
    "v040/hole_0001.jpg",
    "../up.png",
    "",
];
const STATUSES: &[&str] = &[
    "ok", "ok", "review", "no_hole", "rejected", "error", "OK", "",
];
const VERDICTS: &[&str] = &["accept", "reject", "ACCEPT", "Reject", "maybe", ""];

/// The values a column of this name usually holds.
fn cells_for(column: &str) -> &'static [&'static str] {
    match column.to_ascii_lowercase().as_str() {
        "file" => FILES,
        "status" => STATUSES,
        "decision" => VERDICTS,
        "note" | "zoom" | "flags" | "message" => &["", "2x", "rim checked", "default", "a,b"],
        _ => NUMBERS,
    }
}

const MANIFEST_COLUMNS: &[&str] = &["file", "velocity_mm_s", "px_per_mm", "zoom"];
const TABLE_COLUMNS: &[&str] = &[
    "file",
    "status",
    "area_mm2",
    "r1_mm",
    "r2_mm",
    "velocity_mm_s",
    "area_se_mm2",
];
const DECISION_COLUMNS: &[&str] = &["file", "decision", "note", "File", "DECISION"];
const POINT_COLUMNS: &[&str] = &["x", "y", "X", "weight"];
const CURVE_COLUMNS: &[&str] = &["depth_mm", "force_n", "time_s"];

/// A value that must be a finite number above zero.
fn positive(v: Option<f64>) -> bool {
    v.is_none_or(|v| v.is_finite() && v > 0.0)
}

/// A value that must be a finite number, zero or more.
fn magnitude(v: Option<f64>) -> bool {
    v.is_none_or(|v| v.is_finite() && v >= 0.0)
}

/// Whether the header of a CSV file, as the readers parse it, names one of `names` twice.
fn names_twice(text: &[u8], names: &[&str], ignore_case: bool) -> bool {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text);
    let Ok(headers) = reader.headers() else {
        return false;
    };
    let same = |h: &str, n: &str| {
        if ignore_case {
            h.eq_ignore_ascii_case(n)
        } else {
            h == n
        }
    };
    names
        .iter()
        .any(|n| headers.iter().filter(|h| same(h, n)).count() > 1)
}

/// The smallest and largest hole semi-axis (px) a frame within the pixel limit may show.
const HOLE_RADII_PX: [f64; 2] = [0.5, 1e5];

/// Whether a scale gives a hole of any radius a finite, non-zero area in mm² (what `measure`
/// computes from it, and `orifice table` then requires).
fn usable_scale(px_per_mm: f64) -> bool {
    HOLE_RADII_PX.iter().all(|&r| {
        let mut row = Measurement::empty("hole.png", None, Status::Ok);
        row.set_ellipse(&Ellipse::new(10.0, 10.0, r, r, 0.0), Some(px_per_mm));
        row.area_mm2.is_some_and(|a| a.is_finite() && a > 0.0)
    })
}

/// Numbers at the edges of `f64`, and any other, for the values a reader accepts and later
/// code computes with.
fn edge_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::sample::select(
            &[
                0.0,
                -0.0,
                1.0,
                -1.0,
                0.5,
                3.0,
                1e154,
                -1e154,
                1e200,
                1e308,
                -1e308,
                f64::MAX,
                -f64::MAX,
                1e-308,
                5e-324
            ][..]
        ),
        any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn csv_manifest(text in csv_file(MANIFEST_COLUMNS)) {
        let read = orifice::batch::read_manifest(&write_case("manifest.csv", &text));
        if names_twice(&text, MANIFEST_COLUMNS, false) {
            prop_assert!(read.is_err(), "a column named twice was read");
        }
        match read {
            Ok(m) => {
                for e in m.entries.values() {
                    prop_assert!(!e.file.is_empty());
                    prop_assert!(positive(e.velocity_mm_s) && positive(e.px_per_mm), "{e:?}");
                    prop_assert!(e.px_per_mm.is_none_or(usable_scale), "{e:?}");
                }
            }
            Err(e) => clear(e.to_string())?,
        }
    }

    #[test]
    fn csv_measurements_for_table(text in csv_file(TABLE_COLUMNS)) {
        let read = table::read_for_table(&write_case("measurements.csv", &text));
        if names_twice(&text, TABLE_COLUMNS, false) {
            prop_assert!(read.is_err(), "a column named twice was read");
        }
        match read {
            Ok(rows) => {
                for r in &rows {
                    prop_assert!(magnitude(r.velocity_mm_s) && magnitude(r.area_mm2), "{r:?}");
                    prop_assert!(magnitude(r.r1_mm) && magnitude(r.r2_mm), "{r:?}");
                    // ∞ is what `measure` writes for an undetermined fit.
                    prop_assert!(r.area_se_mm2.is_none_or(|se| se >= 0.0), "{r:?}");
                }
            }
            Err(e) => clear(e.to_string())?,
        }
    }

    #[test]
    fn csv_decisions(text in csv_file(DECISION_COLUMNS)) {
        match Decisions::parse(&text, Path::new("decisions.csv")) {
            Ok(d) => {
                let lines = 1 + text.iter().filter(|&&b| b == b'\n' || b == b'\r').count();
                let mut seen = std::collections::HashSet::new();
                for x in &d.decisions {
                    prop_assert!(!x.file.is_empty());
                    prop_assert!(seen.insert(x.file.clone()), "{} twice", x.file);
                    prop_assert!((2..=lines).contains(&x.line), "line {} of {lines}", x.line);
                }
            }
            Err(e) => clear(e.to_string())?,
        }
    }

    #[test]
    fn csv_fit_points(text in csv_file(POINT_COLUMNS)) {
        let read = fit::read_points(&write_case("points.csv", &text));
        if names_twice(&text, &["x", "y"], true) {
            prop_assert!(read.is_err(), "a column named twice was read");
        }
        match read {
            Ok(points) => {
                prop_assert!(points.iter().all(|(x, y)| x.is_finite() && y.is_finite()));
                for method in [fit::FitMethod::Direct, fit::FitMethod::Geometric] {
                    match fit::fit_points(&points, method) {
                        Ok(r) => {
                            let values = [r.center_x_px, r.center_y_px, r.r1_px, r.r2_px,
                                          r.angle_deg, r.fit_rms_px];
                            prop_assert!(values.iter().all(|v| v.is_finite()), "{method:?}: {r:?}");
                        }
                        Err(e) => clear(e.to_string())?,
                    }
                }
            }
            Err(e) => clear(e.to_string())?,
        }
    }

    #[test]
    fn csv_fracture_work_curves(first in csv_file(CURVE_COLUMNS), second in csv_file(CURVE_COLUMNS)) {
        let a = fracture_work::read_curve(&write_case("first.csv", &first));
        let b = fracture_work::read_curve(&write_case("second.csv", &second));
        for (text, read) in [(&first, &a), (&second, &b)] {
            if names_twice(text, &["depth_mm", "force_n"], false) {
                prop_assert!(read.is_err(), "a column named twice was read");
            }
        }
        for c in [&a, &b] {
            match c {
                Ok(c) => {
                    prop_assert!(c.depth_mm.len() >= 2 && c.depth_mm.len() == c.force_n.len());
                    prop_assert!(c.depth_mm.windows(2).all(|w| w[0] < w[1]));
                    prop_assert!(c.force_n.iter().all(|f| f.is_finite()));
                }
                Err(e) => clear(e.to_string())?,
            }
        }
        if let (Ok(a), Ok(b)) = (&a, &b) {
            match fracture_work::fracture_work(a, b) {
                Ok(w) => prop_assert!(
                    [w.fracture_work_mj, w.first_work_mj, w.second_work_mj].iter().all(|v| v.is_finite()),
                    "{w:?}"
                ),
                Err(e) => clear(e.to_string())?,
            }
        }
    }
}

proptest! {
    #![proptest_config(config())]

    // The grammar above rarely gives a whole file of valid numbers; these two write valid
    // files of extreme numbers, for what the commands compute from them.

    #[test]
    fn csv_fit_points_extreme_values(points in prop::collection::vec((edge_f64(), edge_f64()), 0..12)) {
        let mut text = String::from("x,y\n");
        for (x, y) in &points {
            text.push_str(&format!("{x:?},{y:?}\n"));
        }
        match fit::read_points(&write_case("points.csv", text.as_bytes())) {
            Ok(points) => {
                for method in [fit::FitMethod::Direct, fit::FitMethod::Geometric] {
                    match fit::fit_points(&points, method) {
                        Ok(r) => {
                            let values = [r.center_x_px, r.center_y_px, r.r1_px, r.r2_px,
                                          r.angle_deg, r.fit_rms_px];
                            prop_assert!(values.iter().all(|v| v.is_finite()), "{method:?}: {r:?}");
                        }
                        Err(e) => clear(e.to_string())?,
                    }
                }
            }
            Err(e) => clear(e.to_string())?,
        }
    }

    #[test]
    fn csv_fracture_work_extreme_values(first in prop::collection::vec((edge_f64(), edge_f64()), 2..8),
                                        second in prop::collection::vec((edge_f64(), edge_f64()), 2..8)) {
        let curve = |name: &str, mut points: Vec<(f64, f64)>| {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            points.dedup_by(|a, b| a.0 == b.0);
            let mut text = String::from("depth_mm,force_n\n");
            for (d, f) in &points {
                text.push_str(&format!("{d:?},{f:?}\n"));
            }
            fracture_work::read_curve(&write_case(name, text.as_bytes()))
        };
        let (a, b) = (curve("first.csv", first), curve("second.csv", second));
        for c in [&a, &b] {
            if let Err(e) = c {
                clear(e.to_string())?;
            }
        }
        if let (Ok(a), Ok(b)) = (&a, &b) {
            match fracture_work::fracture_work(a, b) {
                Ok(w) => prop_assert!(
                    [w.fracture_work_mj, w.first_work_mj, w.second_work_mj].iter().all(|v| v.is_finite()),
                    "{w:?}"
                ),
                Err(e) => clear(e.to_string())?,
            }
        }
    }
}

/// The keys of a `table.json` group, as `orifice table --format json` writes them (the CSV
/// columns of Table 3 are the group's fields, in order).
const GROUP_KEYS: &[&str] = &orifice::export::table::COLUMNS;

/// JSON values: numbers at the edges (1e400 is out of range for JSON readers), other types.
const JSON_VALUES: &[&str] = &[
    "0",
    "-0",
    "1",
    "3",
    "40",
    "100",
    "2.5",
    "-1",
    "-3.5",
    "1e308",
    "-1e308",
    "1e400",
    "5e-324",
    "18446744073709551615",
    "18446744073709551616",
    "null",
    "\"1\"",
    "true",
    "[]",
    "{}",
];

/// A `table.json` for `orifice crosscheck`: groups with the keys written (sometimes one left
/// out or named twice) and values from [`JSON_VALUES`].
fn table_json() -> impl Strategy<Value = Bytes> {
    let group = prop::collection::vec((0u8..10, any::<usize>()), GROUP_KEYS.len());
    (
        prop::collection::vec(group, 0..5),
        prop::option::weighted(0.1, "[ -~]{1,8}"),
    )
        .prop_map(|(groups, junk)| {
            let objects: Vec<String> = groups
                .iter()
                .map(|g| {
                    let fields: Vec<String> = GROUP_KEYS
                        .iter()
                        .zip(g)
                        .filter(|(_, (kind, _))| *kind > 0)
                        .map(|(k, &(kind, pick))| {
                            // Mostly plausible values (small whole numbers read as any type).
                            let v = if kind < 9 {
                                ["1", "2", "40", "100", "2.5"][pick % 5]
                            } else {
                                JSON_VALUES[pick % JSON_VALUES.len()]
                            };
                            format!("\"{k}\": {v}")
                        })
                        .collect();
                    format!("{{{}}}", fields.join(", "))
                })
                .collect();
            Bytes(
                format!(
                    "{{\"groups\": [{}]}}{}",
                    objects.join(", "),
                    junk.unwrap_or_default()
                )
                .into_bytes(),
            )
        })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn csv_measurements_for_evaluate(measured in csv_file(&orifice::measurement::COLUMNS),
                                     truth in csv_file(&orifice::measurement::COLUMNS)) {
        let m = orifice::export::read_measurements(&write_case("measured.csv", &measured));
        let t = orifice::export::read_measurements(&write_case("truth.csv", &truth));
        for r in [&m, &t] {
            if let Err(e) = r {
                clear(e.to_string())?;
            }
        }
        if let (Ok(m), Ok(t)) = (&m, &t) {
            // What `orifice evaluate` does with them; it must not panic on what was read.
            let report = orifice::accuracy::evaluate(t, m);
            prop_assert_eq!(report.frames.len(), t.len(), "a frame per truth row");
        }
    }

    #[test]
    fn measurements_and_json_for_crosscheck(csv in csv_file(TABLE_COLUMNS), json in table_json()) {
        for path in [write_case("crosscheck.csv", &csv), write_case("table.json", &json)] {
            match orifice::commands::crosscheck::read_groups(&path) {
                Ok(groups) => {
                    prop_assert!(groups.len() >= 2);
                    for g in &groups {
                        // The model is simulated at each velocity and compared with the mean.
                        prop_assert!(g.velocity_mm_s.is_some_and(|v| v.is_finite() && v > 0.0), "{g:?}");
                        prop_assert!(g.n >= 1 && magnitude(Some(g.area_mean_mm2)), "{g:?}");
                    }
                }
                Err(e) => clear(e.to_string())?,
            }
        }
    }
}

#[test]
fn a_column_named_twice_is_refused_by_every_reader() {
    // Every reader took the first of two columns of the same name without a word.
    let says_twice = |e: String| assert!(e.contains("twice (columns"), "{e}");
    let manifest = write_case("twice.csv", b"file,px_per_mm,px_per_mm\na.png,100,200\n");
    says_twice(
        orifice::batch::read_manifest(&manifest)
            .unwrap_err()
            .to_string(),
    );
    let rows = write_case(
        "twice.csv",
        b"file,status,area_mm2,r1_mm,r2_mm,area_mm2\na,ok,1,1,1,2\n",
    );
    says_twice(table::read_for_table(&rows).unwrap_err().to_string());
    let points = write_case("twice.csv", b"x,y,X\n1,2,3\n");
    says_twice(fit::read_points(&points).unwrap_err().to_string());
    let curve = write_case("twice.csv", b"depth_mm,force_n,force_n\n0,1,2\n1,2,3\n");
    says_twice(fracture_work::read_curve(&curve).unwrap_err().to_string());
}

// ---------------------------------------------------------------------------
// 3. The calibration file.

/// TOML values of every type, and numbers at the edges.
const TOML_VALUES: &[&str] = &[
    "773.4",
    "0",
    "-0.0",
    "-3",
    "1",
    "0.21",
    "1e308",
    "1e-308",
    "5e-324",
    "1e400",
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "12",
    "9223372036854775807",
    "99999999999999999999",
    "0x10",
    "1_000",
    "\"773.4\"",
    "\"micrometer\"",
    "\"\"",
    "true",
    "[]",
    "[1, 2]",
    "{}",
    "{ px_per_mm = 1 }",
    "2026-12-14T06:50:12Z",
    "'lit'",
    "\"\"\"multi\nline\"\"\"",
    "\"\\u0000\"",
    "\"\\ud800\"",
];

const CALIBRATION_KEYS: &[&str] = &[
    "px_per_mm",
    "px_per_mm",
    "px_per_mm_se",
    "px_per_mm_se",
    "method",
    "source_image",
    "source_sha256",
    "date",
    "PX_PER_MM",
    "scale",
    "px_per_mm.x",
];

/// A deeply nested value (arrays or inline tables), to reach any recursion in the parser.
fn deep_value() -> impl Strategy<Value = String> {
    (1usize..20_000, any::<bool>()).prop_map(|(depth, arrays)| {
        if arrays {
            format!("{}1{}", "[".repeat(depth), "]".repeat(depth))
        } else {
            format!("{}1{}", "{a=".repeat(depth), "}".repeat(depth))
        }
    })
}

fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        10 => prop::sample::select(TOML_VALUES).prop_map(str::to_string),
        4 => any::<f64>().prop_map(|v| format!("{v:?}")),
        1 => deep_value(),
        1 => "[ -~]{0,12}",
    ]
}

/// A calibration file: `[zoom.<label>]` sections (quoted, dotted, repeated labels too) with
/// keys right and wrong and values of any type; sometimes a random line or raw bytes.
fn calibration_file() -> impl Strategy<Value = Bytes> {
    let label = prop::sample::select(
        &[
            "default", "2x", "\"1.5x\"", "a.b", "\"\"", "zoom", "default",
        ][..],
    );
    let entry = (
        prop::sample::select(
            &[
                "[zoom.{}]",
                "[zoom.\"{}\"]",
                "[[zoom.{}]]",
                "[{}]",
                "zoom.{} = ",
            ][..],
        ),
        label,
        prop::collection::vec((prop::sample::select(CALIBRATION_KEYS), toml_value()), 0..8),
    );
    let junk = prop::option::weighted(0.1, prop::collection::vec(any::<u8>(), 1..16));
    (prop::collection::vec(entry, 0..4), junk).prop_map(|(entries, junk)| {
        let mut out = String::new();
        for (head, label, keys) in entries {
            if head.ends_with("= ") {
                // The whole entry as an inline table.
                let kv: Vec<String> = keys.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                out.push_str(&format!(
                    "{}{{ {} }}\n",
                    head.replace("{}", label),
                    kv.join(", ")
                ));
            } else {
                out.push_str(&head.replace("{}", label));
                out.push('\n');
                for (k, v) in keys {
                    out.push_str(&format!("{k} = {v}\n"));
                }
            }
        }
        let mut out = out.into_bytes();
        if let Some(j) = junk {
            out.extend(j);
        }
        Bytes(out)
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn toml_calibration_file(text in calibration_file()) {
        let path = write_case("calibration.toml", &text);
        match calfile::load(&path) {
            Ok(cal) => {
                for (label, c) in &cal.file.zoom {
                    prop_assert!(positive(Some(c.px_per_mm)), "{label}: {c:?}");
                    prop_assert!(usable_scale(c.px_per_mm), "{label}: {c:?}");
                    prop_assert!(magnitude(Some(c.px_per_mm_se)), "{label}: {c:?}");
                    // What `orifice calibrate --out` writes from an entry reads back the same.
                    let again = write_case("again.toml", b"");
                    std::fs::remove_file(&again).unwrap();
                    calfile::update(&again, label, c.clone()).map_err(|e| TestCaseError::fail(e.to_string()))?;
                    let back = calfile::load(&again).map_err(|e| TestCaseError::fail(e.to_string()))?;
                    prop_assert_eq!(back.entry(label).ok(), Some(c));
                }
            }
            Err(e) => {
                let message = e.to_string();
                prop_assert!(message.contains("calibration.toml"), "{message}");
                clear(message)?;
            }
        }
    }
}

// ---------------------------------------------------------------------------
// 4. The model file.

fn bundled_model() -> toml::Table {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/bevel-pig.toml");
    std::fs::read_to_string(path)
        .expect("the bundled model")
        .parse()
        .expect("the bundled model is TOML")
}

/// Every key path of a table, sections included.
fn key_paths(t: &toml::Table, prefix: &[String], out: &mut Vec<Vec<String>>) {
    for (k, v) in t {
        let mut p = prefix.to_vec();
        p.push(k.clone());
        out.push(p.clone());
        if let toml::Value::Table(sub) = v {
            key_paths(sub, &p, out);
        }
    }
}

/// A model value of the wrong kind or at the edge of its range.
fn model_value() -> impl Strategy<Value = toml::Value> {
    use toml::Value as V;
    prop_oneof![
        prop::sample::select(
            &[
                0.0,
                -0.0,
                -1.0,
                1e-300,
                5e-324,
                1e300,
                f64::MAX,
                -f64::MAX,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                1e-15,
                0.5
            ][..]
        )
        .prop_map(V::Float),
        any::<f64>().prop_map(V::Float),
        prop_oneof![
            Just(0i64),
            Just(-1),
            Just(i64::MAX),
            Just(i64::MIN),
            any::<i64>()
        ]
        .prop_map(V::Integer),
        prop::sample::select(
            &[
                "", "state", "paper", "none", "energy", "force", "points", "stored", "work",
                "STATE", "bogus"
            ][..]
        )
        .prop_map(|s| V::String(s.into())),
        any::<bool>().prop_map(V::Boolean),
        prop::collection::vec(
            prop_oneof![
                any::<f64>().prop_map(V::Float),
                Just(V::Float(1e300)),
                Just(V::Float(-1e300)),
                Just(V::Integer(0)),
                Just(V::String("1".into()))
            ],
            0..6
        )
        .prop_map(V::Array),
        Just(V::Table(toml::Table::new())),
    ]
}

#[derive(Debug, Clone)]
enum ModelEdit {
    /// Replace the value at a key (chosen by index among all key paths).
    Set(usize, toml::Value),
    Remove(usize),
    /// A new key beside an existing one.
    Add(usize, String, toml::Value),
}

fn model_edit() -> impl Strategy<Value = ModelEdit> {
    prop_oneof![
        6 => (any::<usize>(), model_value()).prop_map(|(i, v)| ModelEdit::Set(i, v)),
        1 => any::<usize>().prop_map(ModelEdit::Remove),
        1 => (any::<usize>(), "[a-z_]{1,12}", model_value()).prop_map(|(i, k, v)| ModelEdit::Add(i, k, v)),
    ]
}

fn edit_model(root: &mut toml::Table, edit: &ModelEdit) {
    let mut paths = Vec::new();
    key_paths(root, &[], &mut paths);
    let i = match edit {
        ModelEdit::Set(i, _) | ModelEdit::Remove(i) | ModelEdit::Add(i, ..) => *i,
    };
    if paths.is_empty() {
        return;
    }
    let path = &paths[i % paths.len()];
    let mut table = &mut *root;
    for k in &path[..path.len() - 1] {
        match table.get_mut(k) {
            Some(toml::Value::Table(t)) => table = t,
            _ => return,
        }
    }
    let key = &path[path.len() - 1];
    match edit {
        ModelEdit::Set(_, v) => {
            table.insert(key.clone(), v.clone());
        }
        ModelEdit::Remove(_) => {
            table.remove(key);
        }
        ModelEdit::Add(_, k, v) => {
            table.insert(k.clone(), v.clone());
        }
    }
}

/// The model property: refused with a message naming the source, or every number finite and
/// in its declared range, so the simulator gets usable values.
fn check_model(text: &str) -> Result<(), TestCaseError> {
    match Model::from_toml_str(text, "fuzz-model.toml") {
        Ok(m) => {
            let p = |v: f64| v.is_finite() && v > 0.0;
            let nn = |v: f64| v.is_finite() && v >= 0.0;
            prop_assert!(p(m.needle.diameter_mm) && p(m.actuator.moving_mass_kg));
            prop_assert!(p(m.actuator.time_constant_s) && nn(m.actuator.standoff_mm));
            prop_assert!(nn(m.deformation.k_n_per_mm) && p(m.deformation.tau_s_s));
            prop_assert!(p(m.insertion.dp_n) && p(m.insertion.sigma_n_per_mm));
            prop_assert!(nn(m.insertion.bs_n_s_per_m) && nn(m.insertion.ck_n));
            let i = &m.integration;
            prop_assert!(p(i.rtol) && p(i.atol) && p(i.max_step_s) && p(i.event_tol_s));
            prop_assert!(p(m.output.sample_dx_mm));
            // The static force, checked non-negative on 0–100 mm by the reader, must also be
            // a number there: the simulator integrates it.
            for k in 0..=1000 {
                let x = k as f64 * 0.1;
                prop_assert!(
                    nn(m.deformation.fs(x)),
                    "f_s({x}) = {}",
                    m.deformation.fs(x)
                );
            }
            if let Some(e) = &m.rupture.energy {
                prop_assert!(p(e.critical_energy_mj));
            }
            if let Some(f) = &m.rupture.force {
                prop_assert!(p(f.critical_force_n));
            }
            if let Some(pts) = &m.rupture.points {
                prop_assert!(pts.velocity_mm_s.iter().all(|&v| p(v)));
                prop_assert!(pts.depth_mm.iter().all(|&d| p(d)));
            }
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(message.contains("fuzz-model.toml"), "{message}");
            clear(message)?;
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn toml_model_edited(edits in prop::collection::vec(model_edit(), 1..5)) {
        let mut root = bundled_model();
        for e in &edits {
            edit_model(&mut root, e);
        }
        let text = toml::to_string(&root).expect("a table serialises");
        check_model(&text)?;
    }

    #[test]
    fn toml_model_static_force(coefficients in prop::collection::vec(edge_f64(), 0..7)) {
        // The polynomial is checked by evaluation, where huge coefficients overflow.
        let mut root = bundled_model();
        let array = coefficients.into_iter().map(toml::Value::Float).collect();
        match root.get_mut("deformation") {
            Some(toml::Value::Table(t)) => t.insert("fs_poly_n".into(), toml::Value::Array(array)),
            _ => panic!("the bundled model has a [deformation] table"),
        };
        check_model(&toml::to_string(&root).expect("a table serialises"))?;
    }

    #[test]
    fn toml_model_raw_text(prefix in prop::sample::select(&["", "name = \"x\"\n", "[needle]\n"][..]),
                           key in "[a-z_.]{1,16}", value in toml_value(),
                           junk in prop::collection::vec(any::<u8>(), 0..32)) {
        let mut text = format!("{prefix}{key} = {value}\n").into_bytes();
        text.extend(junk);
        // `Model::load` reads text: a file that is not UTF-8 fails there, with the path.
        if let Ok(text) = std::str::from_utf8(&text) {
            check_model(text)?;
        }
    }
}
