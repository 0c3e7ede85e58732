//! What relates the visualisation to the JSON and explains its colours: each instance's index
//! (its position in the JSON's `instances`) and score on the prediction panel, and a legend strip
//! under the three panels. The reference draws neither; a user reading `out/<stem>.png` next to
//! `out/<stem>.json` needs both.

use crate::structures::{AmodalInstances, BitMask};
use crate::util::pixel_font::{advance, draw_text};
use image::{Rgb, RgbImage};

/// Glyph scale of the labels and the legend: 6×10-pixel characters, readable at 640×480.
const SCALE: u32 = 2;
const PAD: u32 = 3;
/// Height of the legend strip below the panels.
pub const LEGEND_HEIGHT: u32 = 5 * SCALE + 4 * PAD;

const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const RED: Rgb<u8> = Rgb([255, 0, 0]);

/// The legend's entries: swatch kind and text.
const ENTRIES: [(Swatch, &str); 5] = [
    (Swatch::Fill, "amodal mask"),
    (Swatch::Hidden, "hidden part"),
    (Swatch::Border(WHITE), "not occluded"),
    (Swatch::Border(RED), "occluded"),
    (Swatch::Label, "id score: index in the json"),
];

/// Every text the legend draws (the font must have their glyphs).
pub const LEGEND_TEXTS: [&str; 5] = [ENTRIES[0].1, ENTRIES[1].1, ENTRIES[2].1, ENTRIES[3].1, ENTRIES[4].1];

#[derive(Clone, Copy)]
enum Swatch {
    /// A per-instance fill colour (one example).
    Fill,
    /// Red tint over the fill: where amodal masks overlap.
    Hidden,
    Border(Rgb<u8>),
    /// An example label.
    Label,
}

fn fill_rect(img: &mut RgbImage, x0: u32, y0: u32, w: u32, h: u32, c: Rgb<u8>) {
    for y in y0..(y0 + h).min(img.height()) {
        for x in x0..(x0 + w).min(img.width()) {
            img.put_pixel(x, y, c);
        }
    }
}

fn text_width(text: &str) -> u32 {
    advance(SCALE) * text.chars().count() as u32
}

/// A label: black text on white, top-left corner at (x, y), kept inside the image.
fn label(img: &mut RgbImage, x: u32, y: u32, text: &str) {
    let (w, h) = (text_width(text) + 2 * PAD, 5 * SCALE + 2 * PAD);
    if img.width() < w || img.height() < h {
        return;
    }
    let (x, y) = (x.min(img.width() - w), y.min(img.height() - h));
    fill_rect(img, x, y, w, h, WHITE);
    draw_text(img, x + PAD, y + PAD, text, SCALE, BLACK);
}

/// The text of instance `i`'s label.
pub fn instance_label(inst: &AmodalInstances, i: usize) -> String {
    format!("{i} {:.2}", inst.scores[i])
}

/// (min x, min y) of a mask's pixels.
fn top_left(m: &BitMask) -> Option<(usize, usize)> {
    m.ones().fold(None, |acc, (y, x)| match acc {
        None => Some((x, y)),
        Some((ax, ay)) => Some((ax.min(x), ay.min(y))),
    })
}

/// Each instance's label at the top-left corner of its visible mask's bounding box (its
/// amodal box when nothing is visible), drawn in index order.
pub fn draw_instance_labels(panel: &mut RgbImage, inst: &AmodalInstances) {
    for i in 0..inst.len() {
        let corner = top_left(&inst.visible_masks[i]).or_else(|| top_left(&inst.amodal_masks[i]));
        let (x, y) = match corner {
            Some((x0, y0)) => (x0 as u32, y0 as u32),
            None => (inst.boxes[i][0].max(0.0) as u32, inst.boxes[i][1].max(0.0) as u32),
        };
        label(panel, x, y, &instance_label(inst, i));
    }
}

/// The legend strip, `width` pixels wide: swatch and text per entry, left to right.
pub fn legend_strip(width: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, LEGEND_HEIGHT, Rgb([40, 40, 40]));
    let (sw, sh) = (5 * SCALE + 2 * PAD, 5 * SCALE + 2 * PAD);
    let y = PAD;
    let mut x = 2 * PAD;
    for (swatch, text) in ENTRIES {
        match swatch {
            Swatch::Fill => fill_rect(&mut img, x, y, sw, sh, Rgb([60, 140, 200])),
            Swatch::Hidden => fill_rect(&mut img, x, y, sw, sh, Rgb([158, 70, 100])),
            Swatch::Border(c) => {
                fill_rect(&mut img, x, y, sw, sh, c);
                fill_rect(&mut img, x + 3, y + 3, sw - 6, sh - 6, Rgb([60, 140, 200]));
            }
            Swatch::Label => {
                label(&mut img, x, y, "3 0.97");
                x += text_width("3 0.97");
            }
        }
        x += sw + PAD;
        draw_text(&mut img, x, y + PAD, text, SCALE, WHITE);
        x += text_width(text) + 4 * PAD;
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::pixel_font::has_glyph;

    #[test]
    fn every_legend_character_has_a_glyph() {
        for text in LEGEND_TEXTS.iter().copied().chain(["0123456789 0.97"]) {
            for c in text.chars().filter(|&c| c != ' ') {
                assert!(has_glyph(c), "no glyph for {c:?} in {text:?}");
            }
        }
    }

    #[test]
    fn the_legend_fits_three_640_panels() {
        let strip = legend_strip(3 * 640);
        // The last entry's text ends before the right edge: its last column has background only.
        let last_col: Vec<_> = (0..LEGEND_HEIGHT).map(|y| strip.get_pixel(3 * 640 - 1, y).0).collect();
        assert!(last_col.iter().all(|p| *p == [40, 40, 40]));
        let used = ENTRIES.iter().map(|(_, t)| text_width(t) + 5 * SCALE + 7 * PAD).sum::<u32>() + text_width("3 0.97");
        assert!(used < 3 * 640, "legend needs {used} px");
    }
}
