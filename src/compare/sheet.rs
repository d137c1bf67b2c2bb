//! `sheet.png`: every render beside its false-colour error image, labelled with the pipeline,
//! the setting, the seconds and the error (the built-in 5x7 font, [`super::font`]); one row per
//! pipeline, one column per quality level, the reference and its emitter mask first.

use std::path::Path;

use foley_engine::glam::Vec3;
use foley_engine::io::image_io;
use foley_engine::scene::Framebuffer;

use super::font::{ADVANCE, LINE, draw_text};
use crate::render::FoleyError;

/// The false colour of a per-pixel error `e` (0 black, then red, yellow, white at 1 and above).
#[must_use]
pub fn heat(e: f32) -> Vec3 {
    let t = if e.is_finite() {
        e.clamp(0.0, 1.0)
    } else {
        1.0
    };
    Vec3::new(
        (3.0 * t).clamp(0.0, 1.0),
        (3.0 * t - 1.0).clamp(0.0, 1.0),
        (3.0 * t - 2.0).clamp(0.0, 1.0),
    )
}

/// Pixels shown grey in an error image: left out of the "outside the emitters" error.
const MASKED: Vec3 = Vec3::splat(0.15);

/// The error image of `image` against `reference`: `|I - R|` (mean over the channels) over
/// `scale` (the reference's mean outside the emitters), through [`heat`]; masked pixels grey.
#[must_use]
pub fn error_image(image: &[Vec3], reference: &[Vec3], masked: &[bool], scale: f32) -> Vec<Vec3> {
    image
        .iter()
        .zip(reference)
        .zip(masked)
        .map(|((i, r), m)| {
            if *m {
                MASKED
            } else {
                heat((*i - *r).abs().element_sum() / 3.0 / scale.max(1e-12))
            }
        })
        .collect()
}

/// One cell of the sheet.
pub struct Cell {
    /// The render's displayed pixels (linear, after overflow control), or `None` if it failed.
    pub image: Option<Vec<Vec3>>,
    /// Its error image.
    pub error: Option<Vec<Vec3>>,
    /// Label lines.
    pub lines: Vec<String>,
}

/// Splits `text` into lines of at most `columns` characters at spaces (a longer word is cut).
fn wrap(text: &str, columns: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().expect("one line");
        if !last.is_empty() && last.len() + 1 + word.len() > columns {
            lines.push(String::new());
        }
        let last = lines.last_mut().expect("one line");
        if !last.is_empty() {
            last.push(' ');
        }
        last.push_str(word);
    }
    lines
        .into_iter()
        .flat_map(|l| {
            let chars: Vec<char> = l.chars().collect();
            chars
                .chunks(columns.max(1))
                .map(|c| c.iter().collect::<String>())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Writes the sheet: `rows` of cells, each `w` x `h` images.
pub fn write_sheet(
    path: &Path,
    rows: &[Vec<Cell>],
    (w, h): (usize, usize),
) -> Result<(), FoleyError> {
    const PAD: usize = 4;
    const LABEL_LINES: usize = 5;
    let columns = rows.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let cell_w = (2 * w + PAD).max(22 * ADVANCE) + 2 * PAD;
    let cell_h = h + LABEL_LINES * LINE + 2 * PAD;
    let (width, height) = (cell_w * columns, cell_h * rows.len().max(1));
    let mut pixels = vec![Vec3::splat(0.04); width * height];
    let chars = (cell_w - PAD) / ADVANCE;
    for (r, row) in rows.iter().enumerate() {
        for (c, cell) in row.iter().enumerate() {
            let (x0, y0) = (c * cell_w + PAD, r * cell_h + PAD);
            for (k, img) in [&cell.image, &cell.error].into_iter().enumerate() {
                let Some(img) = img else { continue };
                let ox = x0 + k * (w + PAD);
                for y in 0..h {
                    let start = (y0 + y) * width + ox;
                    pixels[start..start + w].copy_from_slice(&img[y * w..(y + 1) * w]);
                }
            }
            let mut line = 0;
            for text in &cell.lines {
                for part in wrap(text, chars) {
                    if line < LABEL_LINES {
                        let at = (x0, y0 + h + 2 + line * LINE);
                        draw_text(&mut pixels, width, at, &part, Vec3::splat(0.9));
                        line += 1;
                    }
                }
            }
        }
    }
    let fb = Framebuffer {
        width: width as u32,
        height: height as u32,
        color: pixels.clone(),
        display: pixels,
    };
    Ok(image_io::write_png(path, &fb)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heat_rises_monotonically_from_black_to_white() {
        assert_eq!(heat(0.0), Vec3::ZERO);
        assert_eq!(heat(1.0), Vec3::ONE);
        assert_eq!(heat(f32::NAN), Vec3::ONE);
        let mut last = 0.0;
        for k in 0..=100 {
            let s = heat(k as f32 / 100.0).element_sum();
            assert!(s >= last);
            last = s;
        }
    }

    #[test]
    fn wrapping_keeps_every_word_within_the_columns() {
        let lines = wrap("spp 16 area 64 map 2048 and a verylongwordhere", 10);
        assert!(lines.iter().all(|l| l.len() <= 10), "{lines:?}");
        assert_eq!(
            lines.concat().replace(' ', ""),
            "spp16area64map2048andaverylongwordhere"
        );
    }
}
