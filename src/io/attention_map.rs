//! The motion-word attention picture of the paper's visualisation section, as a PNG: one panel
//! per cross-attention block, rows the text tokens (by their strings), columns the generated
//! codes, cells the head-averaged attention weight (each column scaled to its maximum). A
//! composed motion gets a row of panels per segment.

use crate::error::Result;
use crate::io::motion::gif::{glyph, glyph_drop};
use crate::Tensor;
use std::path::Path;

const CELL_W: usize = 12;
const CELL_H: usize = 10;
const LABEL_W: usize = 6 * 14;
const GAP: usize = 24;
const TOP: usize = 26;

/// A colour ramp from white through orange to dark red (values in 0..=1).
fn ramp(v: f32) -> [u8; 3] {
    let stops: [(f32, [f32; 3]); 4] = [(0.0, [255.0, 255.0, 255.0]), (0.3, [253.0, 204.0, 138.0]), (0.65, [227.0, 74.0, 51.0]), (1.0, [127.0, 0.0, 0.0])];
    let v = v.clamp(0.0, 1.0);
    for w in stops.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if v <= b {
            let t = (v - a) / (b - a);
            return [0, 1, 2].map(|i| (ca[i] + t * (cb[i] - ca[i])) as u8);
        }
    }
    [127, 0, 0]
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn fill(&mut self, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
        for yy in y..(y + h).min(self.h) {
            for xx in x..(x + w).min(self.w) {
                let o = (yy * self.w + xx) * 3;
                self.px[o..o + 3].copy_from_slice(&c);
            }
        }
    }
    fn text(&mut self, x: usize, y: usize, s: &str, max_chars: usize) {
        for (i, ch) in s.chars().take(max_chars).enumerate() {
            let (g, drop) = (glyph(ch), glyph_drop(ch));
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        self.fill(x + i * 6 + col, y + row + drop, 1, 1, [30, 30, 30]);
                    }
                }
            }
        }
    }
}

/// Renders the maps (`[codes, words]` each) with row labels `tokens` (one per word position;
/// only rows up to the last one any code can see, or EOT, are drawn).
pub fn render_png(maps: &[Tensor], tokens: &[String], caption: &str) -> Result<Vec<u8>> {
    let (w, h, _) = draw_size(maps, tokens, caption);
    check_size([(w, h)])?;
    encode(&draw(maps, tokens, caption, 0))
}

/// The maps of one segment of a composed motion: its blocks' maps, its tokens, a caption and
/// the index of its first code in the motion (the column labels).
pub struct SegmentMaps<'a> {
    /// One `[codes, words]` map per cross-attention block.
    pub maps: &'a [Tensor],
    /// Row labels.
    pub tokens: &'a [String],
    /// The panel's caption.
    pub caption: String,
    /// Index of the segment's first code in the whole motion.
    pub first_code: usize,
}

/// One picture of a composed motion: a row of panels per segment, stacked in order.
pub fn render_segments_png(segments: &[SegmentMaps<'_>]) -> Result<Vec<u8>> {
    check_size(segments.iter().map(|s| {
        let (w, h, _) = draw_size(s.maps, s.tokens, &s.caption);
        (w, h)
    }))?;
    let parts: Vec<Canvas> = segments.iter().map(|s| draw(s.maps, s.tokens, &s.caption, s.first_code)).collect();
    let w = parts.iter().map(|c| c.w).max().unwrap_or(1);
    let h = parts.iter().map(|c| c.h).sum::<usize>().max(1);
    let mut out = Canvas { w, h, px: vec![255; w * h * 3] };
    let mut y0 = 0;
    for c in &parts {
        for y in 0..c.h {
            let (src, dst) = (y * c.w * 3, ((y0 + y) * w) * 3);
            out.px[dst..dst + c.w * 3].copy_from_slice(&c.px[src..src + c.w * 3]);
        }
        y0 += c.h;
    }
    encode(&out)
}

/// [`render_segments_png`] written atomically to `path`.
pub fn write_segments_png(path: &Path, segments: &[SegmentMaps<'_>]) -> Result<()> {
    crate::io::write_atomic(path, &render_segments_png(segments)?)
}

/// The largest picture drawn: each side at most 32,767 px (what common viewers open) and 2^26
/// pixels in all (192 MiB of RGB before compression).
pub const MAX_SIDE: usize = 32_767;
/// See [`MAX_SIDE`].
pub const MAX_PIXELS: usize = 1 << 26;

/// Width and height of one row of `blocks` panels of `codes` columns and `rows` token rows.
pub fn panels_size(blocks: usize, codes: usize, rows: usize, caption_chars: usize) -> (usize, usize) {
    let panel_w = LABEL_W.saturating_add(codes.max(16).saturating_mul(CELL_W));
    let width = blocks.saturating_mul(panel_w.saturating_add(GAP)).max(6 * caption_chars.min(120) + 8);
    (width, (TOP + 14 + 24).saturating_add(rows.saturating_mul(CELL_H)))
}

/// Refuses a picture of these rows of panels (`(width, height)` each, stacked) past
/// [`MAX_SIDE`] or [`MAX_PIXELS`], before anything is drawn.
pub fn check_size(rows: impl IntoIterator<Item = (usize, usize)>) -> Result<()> {
    let (w, h) = rows.into_iter().fold((0usize, 0usize), |(w, h), (rw, rh)| (w.max(rw), h.saturating_add(rh)));
    if w > MAX_SIDE || h > MAX_SIDE || w.saturating_mul(h) > MAX_PIXELS {
        return Err(crate::Error::option(
            "attention_png",
            format!("the attention picture would be {w}×{h} px (at most {MAX_SIDE} a side and {MAX_PIXELS} pixels): draw fewer codes or segments, or leave it out"),
        ));
    }
    Ok(())
}

fn draw_size(maps: &[Tensor], tokens: &[String], caption: &str) -> (usize, usize, usize) {
    let k = maps.first().map_or(0, |m| m.shape[0]);
    let words = maps.first().map_or(0, |m| m.shape[1]);
    let eot = tokens.iter().position(|t| t == "<eot>").unwrap_or(words.saturating_sub(1));
    let rows = (eot + 1).max(k.min(words)).min(words);
    let (w, h) = panels_size(maps.len(), k, rows, caption.len());
    (w, h, rows)
}

fn draw(maps: &[Tensor], tokens: &[String], caption: &str, first_code: usize) -> Canvas {
    let k = maps.first().map_or(0, |m| m.shape[0]);
    let words = maps.first().map_or(0, |m| m.shape[1]);
    let (width, height, rows) = draw_size(maps, tokens, caption);
    let panel_w = LABEL_W + k.max(16) * CELL_W;
    let mut c = Canvas { w: width, h: height, px: vec![255; width * height * 3] };
    c.text(4, 4, caption, width / 6);
    for (p, m) in maps.iter().enumerate() {
        let x0 = p * (panel_w + GAP);
        c.text(x0 + LABEL_W, TOP - 12, &format!("cross-attention block {p}"), 40);
        // Each code's column is scaled to its own maximum: code i spreads one unit of attention
        // over i + 1 words, so a shared scale would wash out every column but the first.
        let col_max: Vec<f32> = (0..k).map(|j| m.data[j * words..(j + 1) * words].iter().cloned().fold(1e-12f32, f32::max)).collect();
        for r in 0..rows {
            let label = tokens.get(r).map(String::as_str).filter(|s| !s.is_empty()).unwrap_or("<pad>");
            c.text(x0 + 2, TOP + r * CELL_H + 1, label, LABEL_W / 6 - 1);
            for (j, &max) in col_max.iter().enumerate() {
                let v = m.data[j * words + r] / max;
                c.fill(x0 + LABEL_W + j * CELL_W, TOP + r * CELL_H, CELL_W - 1, CELL_H - 1, ramp(v));
            }
        }
        for j in (0..k).step_by(5) {
            c.text(x0 + LABEL_W + j * CELL_W, TOP + rows * CELL_H + 4, &(first_code + j).to_string(), 4);
        }
        c.text(x0 + LABEL_W, TOP + rows * CELL_H + 14, "generated code", 20);
    }
    c
}

fn encode(c: &Canvas) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, c.w as u32, c.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| crate::Error::invalid(format!("png: {e}")))?;
        wr.write_image_data(&c.px).map_err(|e| crate::Error::invalid(format!("png: {e}")))?;
    }
    Ok(out)
}

/// [`render_png`] written atomically to `path`.
pub fn write_png(path: &Path, maps: &[Tensor], tokens: &[String], caption: &str) -> Result<()> {
    crate::io::write_atomic(path, &render_png(maps, tokens, caption)?)
}
