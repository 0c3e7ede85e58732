//! A 3×5 pixel font for labelling plots (loss curves) and the visualisation's legend without a
//! font file: digits, `.-_:/`, and the lower-case letters the labels use. Unknown characters draw
//! as blanks.

/// Rows top to bottom, 3 bits each (MSB = left column).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '_' => [0, 0, 0, 0, 7],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        'a' => [0, 3, 5, 5, 3],
        'b' => [4, 6, 5, 5, 6],
        'c' => [0, 3, 4, 4, 3],
        'd' => [1, 3, 5, 5, 3],
        'e' => [0, 2, 7, 4, 3],
        'f' => [3, 4, 6, 4, 4],
        'g' => [3, 5, 3, 1, 6],
        'h' => [4, 4, 6, 5, 5],
        'i' => [2, 0, 2, 2, 2],
        'j' => [1, 0, 1, 1, 6],
        'k' => [4, 5, 6, 5, 5],
        'l' => [2, 2, 2, 2, 3],
        'm' => [0, 7, 7, 5, 5],
        'n' => [0, 6, 5, 5, 5],
        'o' => [0, 2, 5, 5, 2],
        'p' => [0, 6, 5, 6, 4],
        'r' => [0, 3, 4, 4, 4],
        's' => [0, 3, 6, 1, 6],
        't' => [2, 7, 2, 2, 3],
        'u' => [0, 5, 5, 5, 3],
        'v' => [0, 5, 5, 5, 2],
        'w' => [0, 5, 5, 7, 7],
        'x' => [0, 5, 2, 5, 5],
        'y' => [0, 5, 3, 1, 6],
        _ => [0; 5],
    }
}

/// Whether `c` draws as more than a blank.
pub fn has_glyph(c: char) -> bool {
    glyph(c).iter().any(|&r| r != 0)
}

/// Pixels of one character cell at `scale` (width 4·scale with spacing).
pub const fn advance(scale: u32) -> u32 {
    4 * scale
}

/// Draws `text` with its top-left corner at (x, y); pixels outside the image are skipped.
pub fn draw_text(img: &mut image::RgbImage, x: u32, y: u32, text: &str, scale: u32, colour: image::Rgb<u8>) {
    for (i, c) in text.chars().enumerate() {
        let x0 = x + i as u32 * advance(scale);
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..3u32 {
                if bits >> (2 - col) & 1 == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (px, py) = (x0 + col * scale + dx, y + row as u32 * scale + dy);
                        if px < img.width() && py < img.height() {
                            img.put_pixel(px, py, colour);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_loss_name_character_has_a_glyph() {
        for name in ["total", "cls", "box_reg", "visible_mask", "amodal_mask", "occ_cls", "rpn_cls", "rpn_loc", "iteration", "1e-2"] {
            for c in name.chars() {
                assert!(glyph(c).iter().any(|&r| r != 0), "no glyph for {c:?} in {name}");
            }
        }
    }

    #[test]
    fn text_is_drawn_inside_the_image_only() {
        let mut img = image::RgbImage::new(10, 6);
        draw_text(&mut img, 0, 0, "18", 1, image::Rgb([255, 0, 0]));
        // '1' has its top-middle pixel set, '8' its top-left at x = 4.
        assert_eq!(img.get_pixel(1, 0)[0], 255);
        assert_eq!(img.get_pixel(4, 0)[0], 255);
        assert_eq!(img.get_pixel(0, 0)[0], 0);
        draw_text(&mut img, 8, 4, "888", 2, image::Rgb([0, 255, 0]));
    }
}
