//! A 3 x 5 bitmap font for an overlay drawn straight into a `0RGB` `u32` buffer (the frame time
//! on a viewer's image): no font file, no text renderer.

/// Glyph width in font pixels (before scaling).
pub const GLYPH_WIDTH: usize = 3;
/// Glyph height in font pixels (before scaling).
pub const GLYPH_HEIGHT: usize = 5;

/// The rows of `c`, top first, bit 2 the leftmost pixel; upper case as lower case; an unknown
/// character is a blank.
fn glyph(c: char) -> [u8; GLYPH_HEIGHT] {
    match c.to_ascii_lowercase() {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b001, 0b001, 0b001],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        'a' => [0b010, 0b101, 0b111, 0b101, 0b101],
        'b' => [0b110, 0b101, 0b110, 0b101, 0b110],
        'c' => [0b011, 0b100, 0b100, 0b100, 0b011],
        'd' => [0b110, 0b101, 0b101, 0b101, 0b110],
        'e' => [0b111, 0b100, 0b110, 0b100, 0b111],
        'f' => [0b111, 0b100, 0b110, 0b100, 0b100],
        'g' => [0b011, 0b100, 0b101, 0b101, 0b011],
        'h' => [0b101, 0b101, 0b111, 0b101, 0b101],
        'i' => [0b111, 0b010, 0b010, 0b010, 0b111],
        'j' => [0b001, 0b001, 0b001, 0b101, 0b010],
        'k' => [0b101, 0b101, 0b110, 0b101, 0b101],
        'l' => [0b100, 0b100, 0b100, 0b100, 0b111],
        'm' => [0b101, 0b111, 0b111, 0b101, 0b101],
        'n' => [0b110, 0b101, 0b101, 0b101, 0b101],
        'o' => [0b010, 0b101, 0b101, 0b101, 0b010],
        'p' => [0b110, 0b101, 0b110, 0b100, 0b100],
        'q' => [0b010, 0b101, 0b101, 0b110, 0b011],
        'r' => [0b110, 0b101, 0b110, 0b101, 0b101],
        's' => [0b011, 0b100, 0b010, 0b001, 0b110],
        't' => [0b111, 0b010, 0b010, 0b010, 0b010],
        'u' => [0b101, 0b101, 0b101, 0b101, 0b111],
        'v' => [0b101, 0b101, 0b101, 0b101, 0b010],
        'w' => [0b101, 0b101, 0b111, 0b111, 0b101],
        'x' => [0b101, 0b101, 0b010, 0b101, 0b101],
        'y' => [0b101, 0b101, 0b010, 0b010, 0b010],
        'z' => [0b111, 0b001, 0b010, 0b100, 0b111],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        ':' => [0b000, 0b010, 0b000, 0b010, 0b000],
        '/' => [0b001, 0b001, 0b010, 0b100, 0b100],
        _ => [0; GLYPH_HEIGHT],
    }
}

/// Draws `text` into `buffer` (`width` pixels a row, row-major from the top) with its top-left
/// corner at (`x`, `y`), each font pixel a `scale` x `scale` square of `color`, one font pixel
/// between characters; pixels outside the buffer are skipped. Returns the width drawn, pixels.
pub fn draw_text(
    buffer: &mut [u32],
    width: usize,
    (x, y): (usize, usize),
    scale: usize,
    text: &str,
    color: u32,
) -> usize {
    let height = buffer.len() / width.max(1);
    let advance = (GLYPH_WIDTH + 1) * scale;
    for (k, c) in text.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..GLYPH_WIDTH {
                if bits & (0b100 >> col) == 0 {
                    continue;
                }
                let (px, py) = (x + k * advance + col * scale, y + row * scale);
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (qx, qy) = (px + dx, py + dy);
                        if qx < width && qy < height {
                            buffer[qy * width + qx] = color;
                        }
                    }
                }
            }
        }
    }
    text.chars().count() * advance
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_set_font_bit_fills_a_scale_squared_square() {
        let (w, h, scale) = (128, 16, 2);
        for text in ["1", "8.5 ms", "zbuffer-phong"] {
            let mut buffer = vec![0_u32; w * h];
            let drawn = draw_text(&mut buffer, w, (1, 1), scale, text, 0xff_ff00);
            let bits: usize = text
                .chars()
                .map(|c| {
                    glyph(c)
                        .iter()
                        .map(|r| r.count_ones() as usize)
                        .sum::<usize>()
                })
                .sum();
            let lit = buffer.iter().filter(|p| **p == 0xff_ff00).count();
            assert_eq!(lit, bits * scale * scale, "{text}");
            assert_eq!(drawn, text.chars().count() * (GLYPH_WIDTH + 1) * scale);
        }
        // Clipped at the buffer's edges, not wrapped onto the next row.
        let mut buffer = vec![0_u32; 8 * 8];
        draw_text(&mut buffer, 8, (6, 6), 1, "8", 1);
        let lit: Vec<usize> = (0..64).filter(|i| buffer[*i] == 1).collect();
        assert_eq!(
            lit,
            [6 * 8 + 6, 6 * 8 + 7, 7 * 8 + 6],
            "the 2 x 2 corner of an 8"
        );
    }

    #[test]
    fn every_overlay_character_has_a_glyph() {
        for c in "0123456789abcdefghijklmnopqrstuvwxyz-.:/".chars() {
            assert!(glyph(c).iter().any(|r| *r != 0), "{c:?} is blank");
        }
    }
}
