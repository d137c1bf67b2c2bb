//! Images out and references in: 8-bit sRGB PNG, linear float EXR and PFM.
//!
//! DESIGN 5-7: `.png` output is sRGB after overflow control ([`Framebuffer::display`]);
//! `.exr` (and `.pfm`) output is the linear radiance [`Framebuffer::color`], f32, never
//! clamped. References for error metrics are float EXR or PFM (portable float map, as written
//! by pbrt, Mitsuba and HDR tools: `PF` colour or `Pf` grey, a header `width height` and a scale
//! whose sign gives the byte order, rows from the bottom). Every error names the file.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

use glam::Vec3;
use image::codecs::openexr::OpenExrDecoder;
use image::codecs::png::PngEncoder;
use image::{DynamicImage, ExtendedColorType, ImageEncoder, ImageFormat, Rgb32FImage};

use crate::display::{overflow, srgb};
use crate::error::ImageError;
use crate::scene::{Framebuffer, Overflow};

/// The image formats this module reads or writes, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Png,
    Exr,
    Pfm,
}

/// The format named by `path`'s extension (case-insensitive), or why there is none.
fn format_of(path: &Path) -> Result<Format, String> {
    let Some(extension) = path.extension() else {
        return Err("no file extension (expected .png, .exr or .pfm)".to_owned());
    };
    match extension.to_string_lossy().to_ascii_lowercase().as_str() {
        "png" => Ok(Format::Png),
        "exr" => Ok(Format::Exr),
        "pfm" => Ok(Format::Pfm),
        _ => Err(format!(
            "unsupported extension \".{}\" (expected .png, .exr or .pfm)",
            extension.to_string_lossy()
        )),
    }
}

fn write_error(path: &Path, message: impl ToString) -> ImageError {
    ImageError::Write {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn read_error(path: &Path, message: impl ToString) -> ImageError {
    ImageError::Read {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Checks that `pixels` holds `width * height` values, naming the buffer otherwise.
fn check_len(path: &Path, fb: &Framebuffer, buffer: &str, pixels: usize) -> Result<(), ImageError> {
    let expected = fb.width as usize * fb.height as usize;
    if pixels == expected {
        Ok(())
    } else {
        Err(write_error(
            path,
            format!(
                "framebuffer {buffer} has {pixels} pixels, {}x{} needs {expected}",
                fb.width, fb.height
            ),
        ))
    }
}

/// Writes `path` through a temporary file renamed into place once complete
/// ([`super::output_file::write_atomically`]): a failed write keeps the previous file.
fn write_file(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> Result<(), ImageError> {
    super::output_file::write_atomically(path, write).map_err(|message| write_error(path, message))
}

/// Writes `fb` as an 8-bit sRGB PNG (RGB, rows from the top) of its displayable values
/// [`Framebuffer::display`]; if display has not run (`display` is empty), the default overflow
/// control (clamp) is applied on the fly.
///
/// # Errors
/// [`ImageError::Write`], naming `path`, if a buffer does not hold `width * height` pixels or
/// the file cannot be encoded or written (a zero-sized image cannot).
pub fn write_png(path: &Path, fb: &Framebuffer) -> Result<(), ImageError> {
    check_len(path, fb, "color", fb.color.len())?;
    let clamped;
    let display = if fb.display.is_empty() && !fb.color.is_empty() {
        let mut out = Vec::new();
        overflow::apply_overflow(&fb.color, &Overflow::default(), &mut out);
        clamped = out;
        &clamped
    } else {
        check_len(path, fb, "display", fb.display.len())?;
        &fb.display
    };
    let bytes = srgb::encode_srgb8(display);
    write_file(path, |writer| {
        PngEncoder::new(writer)
            .write_image(&bytes, fb.width, fb.height, ExtendedColorType::Rgb8)
            .map_err(|e| e.to_string())
    })
}

/// Writes `fb`'s linear radiance [`Framebuffer::color`] as an OpenEXR file: f32 R, G, B,
/// uncompressed, rows from the top, values exactly as rendered (never clamped).
///
/// # Errors
/// [`ImageError::Write`], naming `path`, if `color` does not hold `width * height` pixels or
/// the file cannot be encoded or written.
pub fn write_exr(path: &Path, fb: &Framebuffer) -> Result<(), ImageError> {
    check_len(path, fb, "color", fb.color.len())?;
    let raw: Vec<f32> = fb.color.iter().flat_map(|c| c.to_array()).collect();
    let image = Rgb32FImage::from_raw(fb.width, fb.height, raw)
        .ok_or_else(|| write_error(path, "framebuffer size overflows"))?;
    write_file(path, |writer| {
        DynamicImage::ImageRgb32F(image)
            .write_to(writer, ImageFormat::OpenExr)
            .map_err(|e| e.to_string())
    })
}

/// Writes `fb`'s linear radiance [`Framebuffer::color`] as a colour PFM (`PF`, little-endian
/// f32, rows from the bottom as the format requires), never clamped.
///
/// # Errors
/// [`ImageError::Write`], naming `path`, if `color` does not hold `width * height` pixels or
/// the file cannot be written.
pub fn write_pfm(path: &Path, fb: &Framebuffer) -> Result<(), ImageError> {
    check_len(path, fb, "color", fb.color.len())?;
    let width = fb.width as usize;
    let header = format!("PF\n{} {}\n-1.0\n", fb.width, fb.height);
    let mut bytes = Vec::with_capacity(header.len() + fb.color.len() * 12);
    bytes.extend_from_slice(header.as_bytes());
    if width > 0 {
        for row in fb.color.chunks_exact(width).rev() {
            for value in row.iter().flat_map(|c| c.to_array()) {
                bytes.extend_from_slice(&value.to_le_bytes());
            }
        }
    }
    write_file(path, |writer| {
        writer.write_all(&bytes).map_err(|e| e.to_string())
    })
}

/// Writes `fb` in the format its extension names (case-insensitive): `.png` by [`write_png`]
/// (sRGB after overflow control), `.exr` by [`write_exr`] or `.pfm` by [`write_pfm`] (linear).
///
/// # Errors
/// [`ImageError::Write`], naming `path`, for any other extension (named in the message), or as
/// the writer chosen fails.
pub fn write_image(path: &Path, fb: &Framebuffer) -> Result<(), ImageError> {
    match format_of(path).map_err(|message| write_error(path, message))? {
        Format::Png => write_png(path, fb),
        Format::Exr => write_exr(path, fb),
        Format::Pfm => write_pfm(path, fb),
    }
}

/// Checks that [`write_image`] can write `path`'s format, before any work is spent rendering.
///
/// # Errors
/// [`ImageError::Write`] naming `path` and its extension.
pub fn check_output_format(path: &Path) -> Result<(), ImageError> {
    format_of(path)
        .map(|_| ())
        .map_err(|message| write_error(path, message))
}

/// Reads a float reference image: OpenEXR (`.exr`, its R, G, B channels, half or float) or
/// PFM (`.pfm`, see [`read_pfm`]), by extension. Returns `(width, height, pixels)` with the
/// pixels linear RGB, row-major from the top (as [`Framebuffer::color`]).
///
/// # Errors
/// [`ImageError::Read`], naming `path`, if the extension is neither, the file is missing or
/// malformed, or a value is not finite (the message names the pixel).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<Vec3>), ImageError> {
    match format_of(path) {
        Ok(Format::Exr) => read_openexr(path),
        Ok(Format::Pfm) => read_pfm(path),
        Ok(Format::Png) => Err(read_error(
            path,
            "a reference must be linear float: .exr or .pfm, not .png",
        )),
        Err(message) => Err(read_error(path, message)),
    }
}

/// Reads a reference with [`read_exr`] and checks it is `width` x `height`.
///
/// # Errors
/// As [`read_exr`], and [`ImageError::SizeMismatch`] if the sizes differ.
pub fn read_reference(path: &Path, width: u32, height: u32) -> Result<Vec<Vec3>, ImageError> {
    let (found_width, found_height, pixels) = read_exr(path)?;
    if (found_width, found_height) != (width, height) {
        return Err(ImageError::SizeMismatch {
            path: path.to_path_buf(),
            expected: format!("{width}x{height}"),
            found: format!("{found_width}x{found_height}"),
        });
    }
    Ok(pixels)
}

fn open(path: &Path) -> Result<File, ImageError> {
    File::open(path).map_err(|e| read_error(path, format!("cannot open: {e}")))
}

/// An error unless every value is finite; names the first bad pixel (x, y from the top).
fn check_finite(path: &Path, width: u32, pixels: &[Vec3]) -> Result<(), ImageError> {
    match pixels.iter().position(|c| !c.is_finite()) {
        None => Ok(()),
        Some(i) => {
            let (x, y) = (i % width as usize, i / width as usize);
            Err(read_error(
                path,
                format!("pixel ({x}, {y}) is not finite: {}", pixels[i]),
            ))
        }
    }
}

fn read_openexr(path: &Path) -> Result<(u32, u32, Vec<Vec3>), ImageError> {
    let reader = BufReader::new(open(path)?);
    let decoder = OpenExrDecoder::with_alpha_preference(reader, Some(false))
        .map_err(|e| read_error(path, e))?;
    let image = DynamicImage::from_decoder(decoder)
        .map_err(|e| read_error(path, e))?
        .into_rgb32f();
    let (width, height) = image.dimensions();
    let pixels: Vec<Vec3> = image
        .into_raw()
        .chunks_exact(3)
        .map(Vec3::from_slice)
        .collect();
    check_finite(path, width, &pixels)?;
    Ok((width, height, pixels))
}

/// Reads a portable float map: `PF` (RGB) or `Pf` (grey, read as equal R, G, B), header
/// `width height` and scale `s` (`s < 0`: little-endian, `s > 0`: big-endian; values are
/// multiplied by `|s|` when it is not 1, as pbrt does), rows bottom to top in the file and
/// returned top-down, row-major. Returns `(width, height, pixels)`, linear RGB.
///
/// # Errors
/// [`ImageError::Read`], naming `path`, if the file is missing, the header is malformed, the
/// data is short or long, or a value is not finite.
pub fn read_pfm(path: &Path) -> Result<(u32, u32, Vec<Vec3>), ImageError> {
    let bytes = std::fs::read(path).map_err(|e| read_error(path, format!("cannot open: {e}")))?;
    let (width, height, pixels) = parse_pfm(&bytes).map_err(|message| read_error(path, message))?;
    check_finite(path, width, &pixels)?;
    Ok((width, height, pixels))
}

/// The next whitespace-separated token of a PFM header starting at `*at`, moving `*at` past it.
fn header_token<'a>(bytes: &'a [u8], at: &mut usize, what: &str) -> Result<&'a str, String> {
    while bytes.get(*at).is_some_and(u8::is_ascii_whitespace) {
        *at += 1;
    }
    let start = *at;
    while bytes.get(*at).is_some_and(|b| !b.is_ascii_whitespace()) {
        *at += 1;
    }
    if start == *at {
        return Err(format!("PFM header ends before the {what}"));
    }
    std::str::from_utf8(&bytes[start..*at]).map_err(|_| format!("PFM {what} is not text"))
}

fn parse_pfm(bytes: &[u8]) -> Result<(u32, u32, Vec<Vec3>), String> {
    let mut at = 0;
    let channels = match header_token(bytes, &mut at, "magic")? {
        "PF" => 3,
        "Pf" => 1,
        other => {
            return Err(format!(
                "not a PFM: magic {other:?}, expected \"PF\" (colour) or \"Pf\" (grey)"
            ));
        }
    };
    let dimension = |token: &str, what: &str| -> Result<u32, String> {
        match token.parse::<u32>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("PFM {what} {token:?} is not a positive integer")),
        }
    };
    let width = dimension(header_token(bytes, &mut at, "width")?, "width")?;
    let height = dimension(header_token(bytes, &mut at, "height")?, "height")?;
    let scale_token = header_token(bytes, &mut at, "scale")?;
    let scale = match scale_token.parse::<f32>() {
        Ok(s) if s.is_finite() && s != 0.0 => s,
        _ => {
            return Err(format!(
                "PFM scale {scale_token:?} is not a finite non-zero number"
            ));
        }
    };
    // Exactly one whitespace character ends the header (tolerate a "\r\n").
    match bytes.get(at..at + 2) {
        Some(b"\r\n") => at += 2,
        _ if bytes.get(at).is_some_and(u8::is_ascii_whitespace) => at += 1,
        _ => return Err("PFM header is not followed by a newline".to_owned()),
    }

    let values = (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(channels))
        .filter(|n| n.checked_mul(4).is_some())
        .ok_or_else(|| format!("PFM size {width}x{height} is absurd"))?;
    let data = &bytes[at..];
    if data.len() != values * 4 {
        return Err(format!(
            "PFM {width}x{height}x{channels} needs {} bytes of data, the file has {}",
            values * 4,
            data.len()
        ));
    }
    let little_endian = scale < 0.0;
    let magnitude = scale.abs();
    let floats = data.chunks_exact(4).map(|b| {
        let b = [b[0], b[1], b[2], b[3]];
        let value = if little_endian {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        if magnitude == 1.0 {
            value
        } else {
            value * magnitude
        }
    });
    let bottom_up: Vec<Vec3> = if channels == 3 {
        let floats: Vec<f32> = floats.collect();
        floats.chunks_exact(3).map(Vec3::from_slice).collect()
    } else {
        floats.map(Vec3::splat).collect()
    };
    // Flip the rows: PFM stores the bottom row first.
    let pixels = bottom_up
        .chunks_exact(width as usize)
        .rev()
        .flatten()
        .copied()
        .collect();
    Ok((width, height, pixels))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicU32, Ordering};

    use super::*;
    use crate::scene::OverflowMode;

    /// A fresh path in the system temp dir, unique to this process and call.
    fn temp_path(name: &str) -> PathBuf {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        std::env::temp_dir().join(format!("foley_image_io_{}_{n}_{name}", std::process::id()))
    }

    /// Removes the file when dropped, so failing tests leave nothing behind either.
    struct Cleanup(PathBuf);

    impl Drop for Cleanup {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    /// A 3x2 framebuffer with an asymmetric pattern (catches flips and transposes), values
    /// past 1, tiny and zero.
    fn pattern() -> Framebuffer {
        let mut fb = Framebuffer::new(3, 2);
        fb.color = vec![
            Vec3::new(37.0, 0.5, 0.0),
            Vec3::new(1.0e-8, 2.0, 0.25),
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0e20, 3.5, 0.75),
            Vec3::new(0.5, 0.18, 1.0),
        ];
        fb
    }

    #[test]
    fn exr_round_trip_is_exact() {
        let path = temp_path("round_trip.exr");
        let _cleanup = Cleanup(path.clone());
        let fb = pattern();
        write_exr(&path, &fb).unwrap();
        let (width, height, pixels) = read_exr(&path).unwrap();
        assert_eq!((width, height), (3, 2));
        assert_eq!(pixels, fb.color);
        assert_eq!(read_reference(&path, 3, 2).unwrap(), fb.color);
    }

    #[test]
    fn pfm_round_trip_is_exact() {
        let path = temp_path("round_trip.pfm");
        let _cleanup = Cleanup(path.clone());
        let fb = pattern();
        write_image(&path, &fb).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"PF\n3 2\n-1.0\n"));
        // The file's first row is the image's bottom row.
        assert_eq!(bytes[12..16], 0.0_f32.to_le_bytes());
        let (width, height, pixels) = read_exr(&path).unwrap();
        assert_eq!((width, height), (3, 2));
        assert_eq!(pixels, fb.color);
    }

    #[test]
    fn pfm_grey_big_endian_and_scaled() {
        // 2x2 grey, big-endian (scale > 0), scale 2, rows bottom to top: 3 4 / 1 2.
        let mut bytes = b"Pf\n2 2\n2.0\n".to_vec();
        for v in [3.0_f32, 4.0, 1.0, 2.0] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        let (width, height, pixels) = parse_pfm(&bytes).unwrap();
        assert_eq!((width, height), (2, 2));
        let expected: Vec<Vec3> = [2.0, 4.0, 6.0, 8.0].into_iter().map(Vec3::splat).collect();
        assert_eq!(pixels, expected);
    }

    #[test]
    fn pfm_colour_little_endian_with_crlf_header() {
        let mut bytes = b"PF\r\n1 2\r\n-1.000000\r\n".to_vec();
        for v in [0.0_f32, 0.0, 1.0, 1.0, 0.5, 0.25] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let (_, _, pixels) = parse_pfm(&bytes).unwrap();
        assert_eq!(pixels, vec![Vec3::new(1.0, 0.5, 0.25), Vec3::Z]);
    }

    #[test]
    fn malformed_pfm_is_refused_with_a_reason() {
        let short = [b"PF\n2 2\n-1.0\n".as_slice(), &[0; 12]].concat();
        let cases: [(&[u8], &str); 5] = [
            (b"P6\n2 2\n255\n", "magic"),
            (b"PF\n0 2\n-1.0\n", "width"),
            (b"PF\n2 2\nabc\n", "scale"),
            (b"PF\n2 2\n", "scale"),
            (&short, "needs 48 bytes"),
        ];
        for (bytes, expected) in cases {
            let message = parse_pfm(bytes).unwrap_err();
            assert!(message.contains(expected), "{message}");
        }
    }

    #[test]
    fn non_finite_reference_is_refused_naming_the_pixel() {
        let path = temp_path("nan.pfm");
        let _cleanup = Cleanup(path.clone());
        let mut fb = pattern();
        fb.color[4].y = f32::NAN;
        write_pfm(&path, &fb).unwrap();
        let message = read_exr(&path).unwrap_err().to_string();
        assert!(message.contains("pixel (1, 1)"), "{message}");
        assert!(message.contains(&*path.to_string_lossy()), "{message}");
    }

    #[test]
    fn png_holds_the_srgb_bytes_of_display() {
        let path = temp_path("display.png");
        let _cleanup = Cleanup(path.clone());
        let mut fb = Framebuffer::new(2, 1);
        fb.color = vec![Vec3::new(37.0, 0.0, 0.0), Vec3::new(0.5, 0.18, 1.0)];
        let overflow = Overflow {
            mode: OverflowMode::Scale,
            exposure: 0.0,
        };
        overflow::apply_overflow(&fb.color, &overflow, &mut fb.display);
        write_image(&path, &fb).unwrap();
        let image = image::open(&path).unwrap().into_rgb8();
        assert_eq!(image.dimensions(), (2, 1));
        assert_eq!(image.into_raw(), srgb::encode_srgb8(&fb.display));
        assert_eq!(
            srgb::encode_srgb8(&fb.display)[..3],
            [255, 0, 0],
            "scale maps 37 to 1"
        );
    }

    #[test]
    fn png_without_display_is_clamped() {
        let path = temp_path("clamped.png");
        let _cleanup = Cleanup(path.clone());
        let mut fb = Framebuffer::new(2, 2);
        fb.color = vec![
            Vec3::new(37.0, 0.0, 0.5),
            Vec3::new(1.0, 0.18, 0.0),
            Vec3::ZERO,
            Vec3::new(f32::NAN, 2.0, -1.0),
        ];
        write_png(&path, &fb).unwrap();
        let bytes = image::open(&path).unwrap().into_rgb8().into_raw();
        assert_eq!(
            bytes,
            vec![255, 0, 188, 255, 118, 0, 0, 0, 0, 0, 255, 0],
            "rows from the top, clamped, sRGB"
        );
    }

    #[test]
    fn bad_extension_is_refused_naming_it() {
        let fb = pattern();
        let path = temp_path("out.jpg");
        let message = write_image(&path, &fb).unwrap_err().to_string();
        assert!(message.contains("\".jpg\""), "{message}");
        assert!(message.contains("out.jpg"), "{message}");
        assert!(!path.exists());
        let message = write_image(&temp_path("noextension"), &fb)
            .unwrap_err()
            .to_string();
        assert!(message.contains("no file extension"), "{message}");
        let message = read_exr(&temp_path("ref.png")).unwrap_err().to_string();
        assert!(message.contains(".exr or .pfm"), "{message}");
    }

    #[test]
    fn missing_reference_is_an_error_naming_the_file() {
        for name in ["missing.exr", "missing.pfm"] {
            let path = temp_path(name);
            let error = read_exr(&path).unwrap_err();
            assert!(matches!(error, ImageError::Read { .. }), "{error:?}");
            let message = error.to_string();
            assert!(message.contains(name), "{message}");
            assert!(message.contains("cannot open"), "{message}");
        }
    }

    #[test]
    fn reference_of_another_size_is_a_mismatch() {
        let path = temp_path("size.exr");
        let _cleanup = Cleanup(path.clone());
        write_exr(&path, &pattern()).unwrap();
        let error = read_reference(&path, 2, 3).unwrap_err();
        assert_eq!(
            error.to_string(),
            format!("{}: reference is 3x2, render is 2x3", path.display())
        );
    }

    #[test]
    fn framebuffer_of_the_wrong_length_is_refused() {
        let path = temp_path("short.exr");
        let mut fb = pattern();
        fb.color.pop();
        let message = write_exr(&path, &fb).unwrap_err().to_string();
        assert!(message.contains("has 5 pixels, 3x2 needs 6"), "{message}");
        let mut fb = pattern();
        fb.display = vec![Vec3::ZERO; 2];
        let message = write_png(&temp_path("short.png"), &fb)
            .unwrap_err()
            .to_string();
        assert!(message.contains("display has 2 pixels"), "{message}");
        assert!(!path.exists());
    }
}
