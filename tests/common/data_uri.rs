//! Images and buffers as glTF data URIs, for the scenes the tests write.

use std::io::Cursor;

/// `bytes` in standard base64 (RFC 4648, padded), as data URIs carry them.
pub fn base64(bytes: &[u8]) -> String {
    base64::encode(bytes)
}

/// `bytes` as a glTF buffer's data URI.
pub fn buffer_uri(bytes: &[u8]) -> String {
    format!("data:application/octet-stream;base64,{}", base64(bytes))
}

/// A `width` x `height` RGBA8 PNG of `rgba`, rows top to bottom.
pub fn png(width: u32, height: u32, rgba: &[[u8; 4]]) -> Vec<u8> {
    let mut out = Vec::new();
    let flat: Vec<u8> = rgba.iter().flatten().copied().collect();
    image::write_buffer_with_format(
        &mut Cursor::new(&mut out),
        &flat,
        width,
        height,
        image::ColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .expect("encode png");
    out
}

/// PNG bytes as an image's data URI.
pub fn png_uri(png: &[u8]) -> String {
    format!("data:image/png;base64,{}", base64(png))
}
