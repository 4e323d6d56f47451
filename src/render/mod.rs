//! Raster helpers shared by every PNG the toolkit writes: an RGB canvas with anti-aliased text
//! in an embedded font (DejaVu Sans, so no system fonts are needed), a category palette, and
//! [`chart`], which hands a plotters drawing area over the same font and PNG writer.

use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, GlyphId, PxScale, ScaleFont, point};

use crate::Result;

/// Text size of render titles, pixels per em.
pub const TITLE_PX: f32 = 17.0;
/// Text size of legends, labels and captions (fits the renders' 16-pixel legend rows).
pub const LABEL_PX: f32 = 13.0;

/// An RGB8 image.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: [u8; 3]) -> Self {
        let mut rgb = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            rgb.extend_from_slice(&bg);
        }
        Canvas { width, height, rgb }
    }

    /// Sets one pixel (ignored outside the canvas).
    #[inline]
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Fills a rectangle.
    pub fn fill(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.put(xx, yy, c);
            }
        }
    }

    /// Draws `s` in the embedded font at `px` pixels per em, its top at `y`, anti-aliased onto
    /// what is there. Returns the advance width in pixels.
    pub fn text(&mut self, x: i64, y: i64, s: &str, px: f32, c: [u8; 3]) -> i64 {
        let font = font().as_scaled(PxScale::from(px));
        let baseline = y as f32 + font.ascent();
        let (glyphs, width) = layout(s, px);
        for (id, pen) in glyphs {
            if let Some(outline) = font.outline_glyph(id.with_scale_and_position(px, point(x as f32 + pen, baseline))) {
                let b = outline.px_bounds();
                outline.draw(|gx, gy, coverage| self.blend(b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64, c, coverage));
            }
        }
        width
    }

    /// Mixes `c` into one pixel with weight `alpha` (ignored outside the canvas).
    fn blend(&mut self, x: i64, y: i64, c: [u8; 3], alpha: f32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            let a = alpha.clamp(0.0, 1.0);
            for (dst, &src) in self.rgb[i..i + 3].iter_mut().zip(&c) {
                *dst = (*dst as f32 * (1.0 - a) + src as f32 * a).round() as u8;
            }
        }
    }

    /// Writes the canvas as PNG, atomically.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &encode_png(self.width, self.height, &self.rgb))
    }
}

/// The drawing area [`chart`] hands to its closure.
pub type ChartArea<'a> = plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// What a chart-drawing closure returns (plotters' errors, boxed).
pub type ChartResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws a `width`×`height` chart with plotters on a white background (register the font with
/// [`plot_font`], which this does) and writes it to `path` as PNG, atomically.
pub fn chart(path: &Path, width: u32, height: u32, draw: impl FnOnce(&ChartArea<'_>) -> ChartResult) -> Result<()> {
    use plotters::prelude::*;
    plot_font();
    let mut rgb = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        draw(&root).and_then(|()| root.present().map_err(|e| e.into())).map_err(|e| crate::Error::format(path, format!("could not draw the chart: {e}")))?;
    }
    Canvas { width, height, rgb }.save_png(path)
}

/// A distinct, stable colour for category index `i` (golden-angle hue walk).
pub fn category_color(i: usize) -> [u8; 3] {
    let h = (i as f32 * 137.508) % 360.0;
    let s = 0.65 + 0.3 * ((i / 7) % 2) as f32;
    let v = 0.95 - 0.25 * ((i / 3) % 2) as f32;
    hsv(h, s, v)
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as i32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [((r + m) * 255.0) as u8, ((g + m) * 255.0) as u8, ((b + m) * 255.0) as u8]
}

/// The advance width of `s` in pixels at `px` pixels per em, as [`Canvas::text`] draws it.
pub fn text_width(s: &str, px: f32) -> i64 {
    layout(s, px).1
}

/// The glyphs of `s` at `px` pixels per em with each one's pen position (kerned advances from
/// 0), and the total advance rounded up.
fn layout(s: &str, px: f32) -> (Vec<(GlyphId, f32)>, i64) {
    let font = font().as_scaled(PxScale::from(px));
    let (mut pen, mut prev) = (0.0, None);
    let mut glyphs = Vec::with_capacity(s.len());
    for ch in s.chars() {
        let id = font.glyph_id(ch);
        if let Some(p) = prev {
            pen += font.kern(p, id);
        }
        glyphs.push((id, pen));
        pen += font.h_advance(id);
        prev = Some(id);
    }
    (glyphs, pen.ceil() as i64)
}

/// The embedded font: DejaVu Sans cut to Latin-1 and a few symbols (`scripts/subset_font.sh`;
/// licence in `src/render/font/LICENSE`).
const FONT_BYTES: &[u8] = include_bytes!("font/DejaVuSans-subset.ttf");

/// The family name under which [`plot_font`] registers the embedded font with plotters.
pub const PLOT_FONT: &str = "ovexp-sans";

fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded font is a valid TrueType file (checked by a test)"))
}

/// Registers the embedded font with plotters (once) and returns its family name, for every
/// chart the toolkit draws.
pub fn plot_font() -> &'static str {
    static REGISTERED: OnceLock<()> = OnceLock::new();
    REGISTERED.get_or_init(|| {
        // The bytes are the ones `font()` parses, so this cannot fail once `font()` has succeeded.
        font();
        assert!(plotters::style::register_font(PLOT_FONT, plotters::style::FontStyle::Normal, FONT_BYTES).is_ok(), "the embedded font parses");
    });
    PLOT_FONT
}

/// Encodes an RGB8 image as PNG (deterministic).
pub fn encode_png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out).write_image(rgb, w, h, image::ExtendedColorType::Rgb8).expect("encoding an in-memory RGB8 image cannot fail");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_inside_its_box_only() {
        let mut c = Canvas::new(80, 24, [0, 0, 0]);
        let w = c.text(1, 2, "ab1", 14.0, [255, 255, 255]);
        assert_eq!(w, text_width("ab1", 14.0));
        assert!((15..40).contains(&w), "3 glyphs at 14 px are {w} px wide");
        let lit = c.rgb.chunks(3).filter(|p| p[0] > 128).count();
        assert!(lit > 20, "{lit} pixels lit");
        for y in 0..24 {
            for x in (w as usize + 3)..80 {
                assert_eq!(c.rgb[3 * (y * 80 + x)], 0, "pixel ({x}, {y}) right of the text");
            }
        }
    }

    #[test]
    fn the_embedded_font_has_every_glyph_our_captions_use() {
        for ch in "azAZ09 .,:;()[]+-=%/_#×±Δ–—≥≤→≈°".chars() {
            assert_ne!(font().glyph_id(ch).0, 0, "{ch:?} has no glyph");
        }
        assert_eq!(plot_font(), PLOT_FONT);
    }

    #[test]
    fn palette_colours_differ_for_neighbours() {
        for i in 0..100 {
            assert_ne!(category_color(i), category_color(i + 1));
        }
    }
}
