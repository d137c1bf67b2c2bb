//! Decoding texture images (PNG, JPEG) into [`Texture`]s, once per image at load.
//!
//! Decompression bombs: a few hundred bytes of PNG can claim a 100000 x 100000 image. The
//! header's dimensions are read and checked against [`MAX_TEXTURE_PIXELS`] before anything is
//! decoded, and the decoder itself runs under the same limits.

use std::io::Cursor;

use image::{ImageFormat, ImageReader, Limits};

use crate::texture::{TexelEncoding, Texture};

/// Largest texture accepted, texels of the base level (64 Mi: 8192 x 8192).
pub const MAX_TEXTURE_PIXELS: u64 = 1 << 26;

/// Largest side accepted, texels.
pub const MAX_TEXTURE_SIDE: u32 = 1 << 15;

/// Largest encoded image file read, bytes.
pub const MAX_IMAGE_BYTES: u64 = 1 << 28;

fn reader(bytes: &[u8]) -> Result<ImageReader<Cursor<&[u8]>>, String> {
    ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("cannot read the image: {e}"))
}

/// Decodes `bytes` (PNG or JPEG, told apart by their signature; `mime_type` is only a hint for
/// the message) into a texture with its mip chain. The error says what is wrong with the image.
pub fn decode_texture(
    bytes: &[u8],
    name: &str,
    encoding: TexelEncoding,
) -> Result<Texture, String> {
    let probe = reader(bytes)?;
    match probe.format() {
        Some(ImageFormat::Png | ImageFormat::Jpeg) => {}
        Some(other) => {
            return Err(format!(
                "{other:?} images are not supported (PNG and JPEG are)"
            ));
        }
        None => return Err("not a PNG or JPEG image (unknown signature)".to_owned()),
    }
    let (width, height) = probe
        .into_dimensions()
        .map_err(|e| format!("corrupt image header: {e}"))?;
    let pixels = u64::from(width) * u64::from(height);
    if width == 0 || height == 0 {
        return Err(format!("image is {width}x{height}: empty"));
    }
    if pixels > MAX_TEXTURE_PIXELS || width.max(height) > MAX_TEXTURE_SIDE {
        return Err(format!(
            "image is {width}x{height} ({pixels} texels): more than the limit of \
             {MAX_TEXTURE_PIXELS} texels ({MAX_TEXTURE_SIDE} per side); refused before decoding"
        ));
    }
    let mut decoder = reader(bytes)?;
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(16 * MAX_TEXTURE_PIXELS);
    decoder.limits(limits);
    let decoded = decoder
        .decode()
        .map_err(|e| format!("corrupt image: {e}"))?
        .into_rgba8();
    let texels = decoded.pixels().map(|p| p.0).collect::<Vec<[u8; 4]>>();
    Ok(Texture::from_rgba8(name, width, height, texels, encoding))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(width: u32, height: u32, rgba: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        image::write_buffer_with_format(
            &mut Cursor::new(&mut out),
            rgba,
            width,
            height,
            image::ColorType::Rgba8,
            ImageFormat::Png,
        )
        .unwrap();
        out
    }

    #[test]
    fn decodes_rows_from_the_top() {
        let bytes = png(1, 2, &[255, 0, 0, 255, 0, 0, 255, 255]);
        let t = decode_texture(&bytes, "t", TexelEncoding::Srgb).unwrap();
        assert_eq!(t.size(), (1, 2));
        assert_eq!(t.levels[0].texels, [[255, 0, 0, 255], [0, 0, 255, 255]]);
    }

    #[test]
    fn refuses_a_bomb_from_its_header() {
        // A valid 1x1 PNG whose IHDR is rewritten to claim 100000 x 100000 (CRC fixed up):
        // refused from the header, before decoding.
        let mut bytes = png(1, 1, &[0, 0, 0, 255]);
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let crc = crc32(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        let e = decode_texture(&bytes, "bomb", TexelEncoding::Srgb).unwrap_err();
        assert!(e.contains("100000x100000") && e.contains("limit"), "{e}");
    }

    #[test]
    fn corrupt_and_unknown_images_are_errors() {
        let mut bytes = png(4, 4, &[7; 64]);
        let n = bytes.len();
        bytes[n / 2..].fill(0);
        assert!(decode_texture(&bytes, "c", TexelEncoding::Srgb).is_err());
        let e = decode_texture(b"GIF89a....", "g", TexelEncoding::Srgb).unwrap_err();
        assert!(!e.is_empty());
    }

    /// CRC-32 (ISO 3309) of PNG chunks.
    pub(crate) fn crc32(data: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in data {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xedb8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }
}
