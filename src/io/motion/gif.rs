//! Animated stick-figure GIF in the manner of the official visualisation (`plot_3d_motion`):
//! kinematic chains coloured (red, blue, black, red, blue), a ground plane with a grid, the
//! root trajectory on the ground, the caption on top.
//!
//! The camera is fixed for the whole clip (a perspective view from the front-left and above,
//! fitted so that every joint of every frame and the ground stay in view). Lines and the ground
//! are anti-aliased in RGB, then mapped to a fixed 256-colour palette through a 32³ lookup table.
//! Frames after the first only store the rectangle that changed, so encoding is fast and files
//! stay small. The caption uses a built-in 5×7 bitmap font (printable ASCII; anything else is
//! drawn as `?`).

use super::joints::Motion;
use crate::error::{Error, Result};
use crate::io::write_atomic;
use glam::Vec3;
use std::borrow::Cow;
use std::path::Path;

/// Rendering options.
#[derive(Clone, Debug)]
pub struct GifOptions {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Camera azimuth in degrees, from +Z (the direction the body faces at frame 0) towards +X.
    pub azimuth_deg: f32,
    /// Camera elevation in degrees above the ground.
    pub elevation_deg: f32,
    /// Bone thickness in pixels.
    pub line_width: f32,
    /// Draw the root's path on the ground.
    pub trajectory: bool,
    /// Draw the figure's shadow on the ground.
    pub shadow: bool,
    /// Print `frame/total` in the bottom-right corner.
    pub frame_counter: bool,
}

impl Default for GifOptions {
    fn default() -> Self {
        GifOptions {
            width: 480,
            height: 480,
            azimuth_deg: 30.0,
            elevation_deg: 22.0,
            line_width: 4.0,
            trajectory: true,
            shadow: true,
            frame_counter: true,
        }
    }
}

type Rgb = [u8; 3];

/// Palette index reserved for "unchanged since the previous frame".
const TRANSPARENT: u8 = 255;

const BG: Rgb = [255, 255, 255];
const GROUND: Rgb = [222, 222, 226];
const GRID: Rgb = [196, 196, 202];
const SHADOW: Rgb = [184, 184, 190];
const TRAJ_FAINT: Rgb = [240, 206, 170];
const TRAJ: Rgb = [232, 120, 20];
const TEXT: Rgb = [25, 25, 25];
const COUNTER: Rgb = [120, 120, 120];
/// Colours of the kinematic chains in order (official: red, blue, black, red, blue).
const CHAIN_COLORS: [Rgb; 5] = [
    [200, 30, 30],
    [30, 60, 200],
    [40, 40, 40],
    [225, 80, 60],
    [60, 110, 230],
];

// ---------------------------------------------------------------------------------------------
// 5×7 font, printable ASCII 32..=126. Each glyph is 7 rows; bit 4 is the leftmost column.

const FONT: [[u8; 7]; 95] = [
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // ' '
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x04], // !
    [0x0A, 0x0A, 0x0A, 0x00, 0x00, 0x00, 0x00], // "
    [0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A], // #
    [0x04, 0x0F, 0x14, 0x0E, 0x05, 0x1E, 0x04], // $
    [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03], // %
    [0x0C, 0x12, 0x14, 0x08, 0x15, 0x12, 0x0D], // &
    [0x0C, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00], // '
    [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02], // (
    [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08], // )
    [0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00], // *
    [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00], // +
    [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08], // ,
    [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00], // -
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C], // .
    [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00], // /
    [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E], // 0
    [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E], // 1
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F], // 2
    [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E], // 3
    [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02], // 4
    [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E], // 5
    [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E], // 6
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08], // 7
    [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E], // 8
    [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C], // 9
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00], // :
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x04, 0x08], // ;
    [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02], // <
    [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00], // =
    [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08], // >
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04], // ?
    [0x0E, 0x11, 0x01, 0x0D, 0x15, 0x15, 0x0E], // @
    [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11], // A
    [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E], // B
    [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E], // C
    [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C], // D
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F], // E
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10], // F
    [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F], // G
    [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11], // H
    [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E], // I
    [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C], // J
    [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11], // K
    [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F], // L
    [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11], // M
    [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11], // N
    [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E], // O
    [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10], // P
    [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D], // Q
    [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11], // R
    [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E], // S
    [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04], // T
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E], // U
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04], // V
    [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A], // W
    [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11], // X
    [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04], // Y
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F], // Z
    [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E], // [
    [0x00, 0x10, 0x08, 0x04, 0x02, 0x01, 0x00], // backslash
    [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E], // ]
    [0x04, 0x0A, 0x11, 0x00, 0x00, 0x00, 0x00], // ^
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F], // _
    [0x08, 0x04, 0x02, 0x00, 0x00, 0x00, 0x00], // `
    [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F], // a
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E], // b
    [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E], // c
    [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F], // d
    [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E], // e
    [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08], // f
    [0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E], // g
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11], // h
    [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E], // i
    [0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C], // j
    [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12], // k
    [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E], // l
    [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11], // m
    [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11], // n
    [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E], // o
    [0x1E, 0x11, 0x11, 0x11, 0x1E, 0x10, 0x10], // p
    [0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x01], // q
    [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10], // r
    [0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E], // s
    [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06], // t
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D], // u
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04], // v
    [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A], // w
    [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11], // x
    [0x11, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E], // y
    [0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F], // z
    [0x02, 0x04, 0x04, 0x08, 0x04, 0x04, 0x02], // {
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04], // |
    [0x08, 0x04, 0x04, 0x02, 0x04, 0x04, 0x08], // }
    [0x00, 0x00, 0x08, 0x15, 0x02, 0x00, 0x00], // ~
];

/// Rows a glyph is drawn below the top of its cell: letters with descenders (g, p, q, y) are
/// stored with their x-height part in rows 0..5 and drawn two rows lower, `j` one row lower.
pub(crate) fn glyph_drop(c: char) -> usize {
    match c {
        'g' | 'p' | 'q' | 'y' => 2,
        'j' => 1,
        _ => 0,
    }
}

/// Height of one text line in font rows (7 + 2 for descenders + 1 gap).
const LINE_ROWS: usize = 10;

/// The 5x7 bitmap of `c` (bit 4 is the leftmost column); `?` for characters outside ASCII.
pub(crate) fn glyph(c: char) -> &'static [u8; 7] {
    let i = c as u32;
    if (32..=126).contains(&i) {
        &FONT[(i - 32) as usize]
    } else {
        &FONT[('?' as u32 - 32) as usize]
    }
}

/// Greedy word wrap into lines of at most `cols` characters; at most `max_lines`, the last one
/// ending in "..." when text was cut.
fn wrap(text: &str, cols: usize, max_lines: usize) -> Vec<String> {
    let cols = cols.max(4);
    let mut lines: Vec<String> = vec![];
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let mut word: String = word.chars().collect();
        while word.chars().count() > cols {
            // Hard-split words longer than a line.
            if !cur.is_empty() {
                lines.push(std::mem::take(&mut cur));
            }
            let head: String = word.chars().take(cols).collect();
            word = word.chars().skip(cols).collect();
            lines.push(head);
        }
        let need = if cur.is_empty() {
            word.chars().count()
        } else {
            cur.chars().count() + 1 + word.chars().count()
        };
        if need > cols && !cur.is_empty() {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(&word);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    if lines.len() > max_lines {
        lines.truncate(max_lines);
        let last = lines.last_mut().expect("max_lines >= 1");
        let keep: String = last.chars().take(cols.saturating_sub(3)).collect();
        *last = format!("{keep}...");
    }
    lines
}

// ---------------------------------------------------------------------------------------------
// Raster

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>, // RGB
}

impl Canvas {
    fn blend(&mut self, x: usize, y: usize, c: Rgb, a: f32) {
        let o = (y * self.w + x) * 3;
        if a >= 0.999 {
            self.px[o..o + 3].copy_from_slice(&c);
            return;
        }
        for (dst, &src) in self.px[o..o + 3].iter_mut().zip(&c) {
            *dst = (*dst as f32 * (1.0 - a) + src as f32 * a + 0.5) as u8;
        }
    }

    /// Pixel range covering `[lo, hi]` (floating), clipped to the canvas.
    fn span(lo: f32, hi: f32, n: usize) -> Option<(usize, usize)> {
        let a = lo.floor().max(0.0);
        let b = hi.ceil().min(n as f32 - 1.0);
        if a.is_nan() || b.is_nan() || a > b {
            return None;
        }
        Some((a as usize, b as usize))
    }

    /// Anti-aliased thick segment with round caps (radius `r`).
    fn line(&mut self, p0: [f32; 2], p1: [f32; 2], r: f32, c: Rgb) {
        let (Some((x0, x1)), Some((y0, y1))) = (
            Self::span(
                p0[0].min(p1[0]) - r - 1.0,
                p0[0].max(p1[0]) + r + 1.0,
                self.w,
            ),
            Self::span(
                p0[1].min(p1[1]) - r - 1.0,
                p0[1].max(p1[1]) + r + 1.0,
                self.h,
            ),
        ) else {
            return;
        };
        let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
        let l2 = dx * dx + dy * dy;
        for y in y0..=y1 {
            let py = y as f32 + 0.5;
            for x in x0..=x1 {
                let px = x as f32 + 0.5;
                let t = if l2 > 0.0 {
                    (((px - p0[0]) * dx + (py - p0[1]) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - p0[0] - t * dx, py - p0[1] - t * dy);
                let d = (ex * ex + ey * ey).sqrt();
                let a = (r + 0.5 - d).clamp(0.0, 1.0);
                if a > 0.0 {
                    self.blend(x, y, c, a);
                }
            }
        }
    }

    /// Anti-aliased filled convex polygon.
    fn convex(&mut self, pts: &[[f32; 2]], c: Rgb) {
        let n = pts.len();
        if n < 3 {
            return;
        }
        let area: f32 = (0..n)
            .map(|i| {
                let (a, b) = (pts[i], pts[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        // Inward edge lines: nx·x + ny·y + k >= 0 inside, unit normals.
        let edges: Vec<[f32; 3]> = (0..n)
            .filter_map(|i| {
                let (a, b) = (pts[i], pts[(i + 1) % n]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let len = (ex * ex + ey * ey).sqrt();
                if len < 1e-6 {
                    return None;
                }
                let (nx, ny) = (-ey * sign / len, ex * sign / len);
                Some([nx, ny, -(nx * a[0] + ny * a[1])])
            })
            .collect();
        let xs = pts.iter().map(|p| p[0]);
        let ys = pts.iter().map(|p| p[1]);
        let (Some((x0, x1)), Some((y0, y1))) = (
            Self::span(
                xs.clone().fold(f32::MAX, f32::min) - 1.0,
                xs.fold(f32::MIN, f32::max) + 1.0,
                self.w,
            ),
            Self::span(
                ys.clone().fold(f32::MAX, f32::min) - 1.0,
                ys.fold(f32::MIN, f32::max) + 1.0,
                self.h,
            ),
        ) else {
            return;
        };
        for y in y0..=y1 {
            let py = y as f32 + 0.5;
            for x in x0..=x1 {
                let px = x as f32 + 0.5;
                let d = edges
                    .iter()
                    .map(|e| e[0] * px + e[1] * py + e[2])
                    .fold(f32::MAX, f32::min);
                let a = (d + 0.5).clamp(0.0, 1.0);
                if a > 0.0 {
                    self.blend(x, y, c, a);
                }
            }
        }
    }

    /// Text with the 5×7 font, each font pixel a `scale`×`scale` block; (x, y) is the top left.
    fn text(&mut self, s: &str, x: usize, y: usize, scale: usize, c: Rgb) {
        for (i, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            let gx = x + i * 6 * scale;
            let y = y + glyph_drop(ch) * scale;
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) == 0 {
                        continue;
                    }
                    for dy in 0..scale {
                        for dx in 0..scale {
                            let (px, py) = (gx + col * scale + dx, y + row * scale + dy);
                            if px < self.w && py < self.h {
                                self.blend(px, py, c, 1.0);
                            }
                        }
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Palette

struct Palette {
    colors: Vec<Rgb>,
    lut: Vec<u8>, // 32×32×32 → palette index
}

impl Palette {
    fn new() -> Self {
        let mut colors: Vec<Rgb> = vec![BG, GROUND, GRID, SHADOW, TRAJ_FAINT, TRAJ, TEXT, COUNTER];
        colors.extend(CHAIN_COLORS);
        let n_base = colors.len();
        let mix = |a: Rgb, b: Rgb, t: f32| -> Rgb {
            [0, 1, 2].map(|k| (a[k] as f32 * (1.0 - t) + b[k] as f32 * t + 0.5) as u8)
        };
        let mut inks = vec![GRID, SHADOW, TRAJ_FAINT, TRAJ, COUNTER, TEXT];
        inks.extend(CHAIN_COLORS);
        for paper in [BG, GROUND, SHADOW] {
            for &ink in &inks {
                if ink == paper {
                    continue;
                }
                let levels = if paper == SHADOW { 3 } else { 7 };
                for k in 1..=levels {
                    colors.push(mix(paper, ink, k as f32 / (levels + 1) as f32));
                }
            }
        }
        for (i, &a) in CHAIN_COLORS.iter().enumerate() {
            for &b in &CHAIN_COLORS[i + 1..] {
                colors.push(mix(a, b, 0.5));
            }
        }
        let mut seen = std::collections::HashSet::new();
        colors.retain(|c| seen.insert(*c));
        // Index 255 stays free: it is the transparent index of delta frames.
        colors.truncate(TRANSPARENT as usize);
        let mut lut = vec![0u8; 32 * 32 * 32];
        for r in 0..32 {
            for g in 0..32 {
                for b in 0..32 {
                    let c = [(r * 8 + 4) as i32, (g * 8 + 4) as i32, (b * 8 + 4) as i32];
                    let mut best = (i32::MAX, 0usize);
                    for (i, p) in colors.iter().enumerate() {
                        let d: i32 = (0..3).map(|k| (c[k] - p[k] as i32).pow(2)).sum();
                        if d < best.0 {
                            best = (d, i);
                        }
                    }
                    lut[(r << 10) | (g << 5) | b] = best.1 as u8;
                }
            }
        }
        // The base colours (solid fills, text) always map to themselves exactly.
        for (i, p) in colors.iter().enumerate().take(n_base) {
            let key =
                ((p[0] as usize >> 3) << 10) | ((p[1] as usize >> 3) << 5) | (p[2] as usize >> 3);
            lut[key] = i as u8;
        }
        Palette { colors, lut }
    }

    fn index(&self, c: &[u8]) -> u8 {
        self.lut[((c[0] as usize >> 3) << 10) | ((c[1] as usize >> 3) << 5) | (c[2] as usize >> 3)]
    }

    fn bytes(&self) -> Vec<u8> {
        let mut v: Vec<u8> = self.colors.iter().flatten().copied().collect();
        v.resize(256 * 3, 0);
        v
    }
}

// ---------------------------------------------------------------------------------------------
// Camera and renderer

struct Camera {
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    fwd: Vec3,
    scale: f32,
    uc: f32,
    vc: f32,
    cx: f32,
    cy: f32,
}

impl Camera {
    fn uv(&self, p: Vec3) -> (f32, f32, f32) {
        let d = p - self.eye;
        let z = d.dot(self.fwd).max(1e-6);
        (d.dot(self.right) / z, d.dot(self.up) / z, z)
    }
    /// Screen position (pixels) and depth.
    fn project(&self, p: Vec3) -> ([f32; 2], f32) {
        let (u, v, z) = self.uv(p);
        (
            [
                self.cx + self.scale * (u - self.uc),
                self.cy - self.scale * (v - self.vc),
            ],
            z,
        )
    }
}

/// Renders frames of one motion; build once, then ask for frames.
pub struct Renderer {
    w: usize,
    h: usize,
    opts: GifOptions,
    background: Vec<u8>,
    palette: Palette,
    /// Per frame, per joint: screen position and depth.
    screen: Vec<Vec<([f32; 2], f32)>>,
    /// Per frame, per joint: the joint's shadow on the ground, screen position.
    shadow: Vec<Vec<[f32; 2]>>,
    /// Per frame: the root's ground point on screen.
    traj: Vec<[f32; 2]>,
    /// (parent, child, colour) for every bone.
    bones: Vec<(usize, usize, Rgb)>,
    head: Option<usize>,
    n_frames: usize,
}

fn nice_step(x: f32) -> f32 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let e = 10f32.powf(x.log10().floor());
    let m = x / e;
    let n = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    n * e
}

impl Renderer {
    /// Prepares the camera, the static background (ground, grid, trajectory, caption) and the
    /// projected joints of every frame.
    pub fn new(motion: &Motion, caption: &str, opts: &GifOptions) -> Result<Self> {
        motion.validate()?;
        let (t_len, nj) = (motion.num_frames(), motion.num_joints());
        if t_len == 0 {
            return Err(Error::invalid(
                "cannot render a GIF of a motion with no frames",
            ));
        }
        let (w, h) = (opts.width, opts.height);
        if !(64..=4096).contains(&w) || !(64..=4096).contains(&h) {
            return Err(Error::invalid(format!(
                "GIF size {w}x{h}: each side must be 64..=4096 pixels"
            )));
        }
        let pts: Vec<Vec3> = motion
            .joints
            .data
            .chunks_exact(3)
            .map(|p| Vec3::new(p[0], p[1], p[2]))
            .collect();
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for p in &pts {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let floor = lo.y;
        let height = (hi.y - lo.y).max(1e-6);
        // Ground: the motion's XZ extent padded by a third of the body height, on a grid.
        let step = nice_step(height / 3.0);
        let pad = height / 4.0;
        let gx0 = ((lo.x - pad) / step).floor() * step;
        let gx1 = ((hi.x + pad) / step).ceil() * step;
        let gz0 = ((lo.z - pad) / step).floor() * step;
        let gz1 = ((hi.z + pad) / step).ceil() * step;
        let corners = [
            Vec3::new(gx0, floor, gz0),
            Vec3::new(gx1, floor, gz0),
            Vec3::new(gx1, floor, gz1),
            Vec3::new(gx0, floor, gz1),
        ];
        let center = Vec3::new((gx0 + gx1) / 2.0, (floor + hi.y) / 2.0, (gz0 + gz1) / 2.0);
        let radius = corners
            .iter()
            .chain([Vec3::new(gx0, hi.y, gz0), Vec3::new(gx1, hi.y, gz1)].iter())
            .map(|c| (*c - center).length())
            .fold(0.0, f32::max)
            .max(1e-6);
        let (az, el) = (
            opts.azimuth_deg.to_radians(),
            opts.elevation_deg.to_radians(),
        );
        let dir = Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
        let eye = center + dir * (3.0 * radius);
        let fwd = (center - eye).normalize();
        let right = fwd.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(fwd);
        let mut cam = Camera {
            eye,
            right,
            up,
            fwd,
            scale: 1.0,
            uc: 0.0,
            vc: 0.0,
            cx: 0.0,
            cy: 0.0,
        };
        // Fit everything into the area below the caption.
        let text_scale = if w >= 360 { 2 } else { 1 };
        let cols = (w - 16) / (6 * text_scale);
        let lines = wrap(caption, cols, 3);
        let caption_h = if lines.is_empty() {
            8
        } else {
            10 + lines.len() * LINE_ROWS * text_scale
        };
        let (mut ulo, mut uhi, mut vlo, mut vhi) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for p in pts.iter().chain(corners.iter()) {
            let (u, v, _) = cam.uv(*p);
            ulo = ulo.min(u);
            uhi = uhi.max(u);
            vlo = vlo.min(v);
            vhi = vhi.max(v);
        }
        let margin = 10.0 + opts.line_width;
        let bottom = if opts.frame_counter { 14.0 } else { 0.0 };
        let aw = w as f32 - 2.0 * margin;
        let ah = (h as f32 - caption_h as f32 - bottom - 2.0 * margin).max(16.0);
        cam.scale = (aw / (uhi - ulo).max(1e-9)).min(ah / (vhi - vlo).max(1e-9));
        cam.uc = (ulo + uhi) / 2.0;
        cam.vc = (vlo + vhi) / 2.0;
        cam.cx = w as f32 / 2.0;
        cam.cy = caption_h as f32 + margin + ah / 2.0;

        // Static background.
        let mut bg = Canvas {
            w,
            h,
            px: BG.iter().copied().cycle().take(w * h * 3).collect(),
        };
        let quad: Vec<[f32; 2]> = corners.iter().map(|c| cam.project(*c).0).collect();
        bg.convex(&quad, GROUND);
        let nx = ((gx1 - gx0) / step).round() as usize;
        let nz = ((gz1 - gz0) / step).round() as usize;
        for i in 0..=nx {
            let x = gx0 + i as f32 * step;
            let (a, b) = (
                cam.project(Vec3::new(x, floor, gz0)).0,
                cam.project(Vec3::new(x, floor, gz1)).0,
            );
            bg.line(a, b, 0.5, GRID);
        }
        for i in 0..=nz {
            let z = gz0 + i as f32 * step;
            let (a, b) = (
                cam.project(Vec3::new(gx0, floor, z)).0,
                cam.project(Vec3::new(gx1, floor, z)).0,
            );
            bg.line(a, b, 0.5, GRID);
        }
        let traj: Vec<[f32; 2]> = (0..t_len)
            .map(|t| {
                cam.project(Vec3::new(pts[t * nj].x, floor, pts[t * nj].z))
                    .0
            })
            .collect();
        if opts.trajectory {
            for s in traj.windows(2) {
                bg.line(s[0], s[1], 1.0, TRAJ_FAINT);
            }
        }
        for (i, line) in lines.iter().enumerate() {
            let tw = line.chars().count() * 6 * text_scale;
            let x = w.saturating_sub(tw) / 2;
            bg.text(line, x, 8 + i * LINE_ROWS * text_scale, text_scale, TEXT);
        }

        let screen = (0..t_len)
            .map(|t| (0..nj).map(|j| cam.project(pts[t * nj + j])).collect())
            .collect();
        let shadow = (0..t_len)
            .map(|t| {
                (0..nj)
                    .map(|j| {
                        let p = pts[t * nj + j];
                        cam.project(Vec3::new(p.x, floor, p.z)).0
                    })
                    .collect()
            })
            .collect();
        let sk = &motion.skeleton;
        let mut bones = vec![];
        let mut colored = vec![false; nj];
        for (ci, chain) in sk.chains.iter().enumerate() {
            let c = CHAIN_COLORS[ci % CHAIN_COLORS.len()];
            for pair in chain.windows(2) {
                bones.push((pair[0], pair[1], c));
                colored[pair[1]] = true;
            }
        }
        // Bones not on any chain (none for the built-in skeletons) are drawn in the spine colour.
        for (j, done) in colored.iter().enumerate().skip(1) {
            if !done {
                if let Some(p) = sk.parent(j) {
                    bones.push((p, j, CHAIN_COLORS[2]));
                }
            }
        }
        let head = sk.joint_index("head").or_else(|| sk.joint_index("BUN"));
        Ok(Renderer {
            w,
            h,
            opts: opts.clone(),
            background: bg.px,
            palette: Palette::new(),
            screen,
            shadow,
            traj,
            bones,
            head,
            n_frames: t_len,
        })
    }

    /// Image size (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// Number of frames.
    pub fn num_frames(&self) -> usize {
        self.n_frames
    }

    /// Frame `t` as RGB bytes, row-major, before palette mapping.
    pub fn frame_rgb(&self, t: usize) -> Vec<u8> {
        let t = t.min(self.n_frames - 1);
        let mut cv = Canvas {
            w: self.w,
            h: self.h,
            px: self.background.clone(),
        };
        if self.opts.trajectory {
            for s in self.traj[..=t].windows(2) {
                cv.line(s[0], s[1], 1.2, TRAJ);
            }
        }
        let r = self.opts.line_width / 2.0;
        if self.opts.shadow {
            let sh = &self.shadow[t];
            for &(a, b, _) in &self.bones {
                cv.line(sh[a], sh[b], r, SHADOW);
            }
        }
        let sc = &self.screen[t];
        let mut order: Vec<usize> = (0..self.bones.len()).collect();
        let depth = |i: usize| {
            let (a, b, _) = self.bones[i];
            sc[a].1 + sc[b].1
        };
        order.sort_by(|&i, &j| depth(j).total_cmp(&depth(i)));
        for i in order {
            let (a, b, c) = self.bones[i];
            cv.line(sc[a].0, sc[b].0, r, c);
        }
        if let Some(hj) = self.head {
            cv.line(sc[hj].0, sc[hj].0, r * 2.2, CHAIN_COLORS[2]);
        }
        if self.opts.frame_counter {
            let s = format!("{}/{}", t + 1, self.n_frames);
            let x = self.w.saturating_sub(s.len() * 6 + 6);
            cv.text(&s, x, self.h.saturating_sub(12), 1, COUNTER);
        }
        cv.px
    }

    /// Frame `t` as palette indices.
    fn frame_indexed(&self, t: usize) -> Vec<u8> {
        self.frame_rgb(t)
            .chunks_exact(3)
            .map(|c| self.palette.index(c))
            .collect()
    }

    /// Encodes all frames as an animated, looping GIF.
    pub fn encode(&self, fps: f32) -> Result<Vec<u8>> {
        let gif_err = |e: gif::EncodingError| Error::invalid(format!("encoding GIF: {e}"));
        let delay = (100.0 / fps).round().clamp(1.0, 65535.0) as u16;
        let mut out = Vec::new();
        {
            let mut enc = gif::Encoder::new(
                &mut out,
                self.w as u16,
                self.h as u16,
                &self.palette.bytes(),
            )
            .map_err(gif_err)?;
            enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
            let mut prev: Option<Vec<u8>> = None;
            for t in 0..self.n_frames {
                let cur = self.frame_indexed(t);
                // The rectangle that changed since the previous frame (all of it for frame 0).
                let (x0, y0, x1, y1) = match &prev {
                    None => (0, 0, self.w - 1, self.h - 1),
                    Some(p) => {
                        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
                        for y in 0..self.h {
                            let row = y * self.w;
                            let (a, b) = (&cur[row..row + self.w], &p[row..row + self.w]);
                            if a == b {
                                continue;
                            }
                            let first = a.iter().zip(b).position(|(u, v)| u != v).unwrap_or(0);
                            let last = self.w
                                - 1
                                - a.iter()
                                    .rev()
                                    .zip(b.iter().rev())
                                    .position(|(u, v)| u != v)
                                    .unwrap_or(0);
                            x0 = x0.min(first);
                            x1 = x1.max(last);
                            y0 = y0.min(y);
                            y1 = y1.max(y);
                        }
                        if x0 == usize::MAX {
                            (0, 0, 0, 0)
                        } else {
                            (x0, y0, x1, y1)
                        }
                    }
                };
                let (fw, fh) = (x1 - x0 + 1, y1 - y0 + 1);
                let mut sub = Vec::with_capacity(fw * fh);
                for y in y0..=y1 {
                    let row = y * self.w;
                    match &prev {
                        // Pixels that did not change are transparent: long runs, tiny LZW codes.
                        Some(p) => sub.extend(
                            cur[row + x0..=row + x1]
                                .iter()
                                .zip(&p[row + x0..=row + x1])
                                .map(|(&c, &q)| if c == q { TRANSPARENT } else { c }),
                        ),
                        None => sub.extend_from_slice(&cur[row + x0..=row + x1]),
                    }
                }
                let frame = gif::Frame {
                    transparent: prev.as_ref().map(|_| TRANSPARENT),
                    delay,
                    dispose: gif::DisposalMethod::Keep,
                    left: x0 as u16,
                    top: y0 as u16,
                    width: fw as u16,
                    height: fh as u16,
                    buffer: Cow::Owned(sub),
                    ..gif::Frame::default()
                };
                enc.write_frame(&frame).map_err(gif_err)?;
                prev = Some(cur);
            }
        }
        Ok(out)
    }
}

/// Renders `motion` as an animated GIF (one frame per motion frame, at the motion's fps) with
/// `caption` on top. Returns the file bytes.
pub fn render_gif(motion: &Motion, caption: &str, opts: &GifOptions) -> Result<Vec<u8>> {
    Renderer::new(motion, caption, opts)?.encode(motion.fps)
}

/// Renders and writes the GIF to `path` atomically.
pub fn write_gif(motion: &Motion, path: &Path, caption: &str, opts: &GifOptions) -> Result<()> {
    let bytes = render_gif(motion, caption, opts)?;
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_breaks_on_words_and_truncates() {
        assert_eq!(
            wrap("a person walks forward", 10, 3),
            vec!["a person", "walks", "forward"]
        );
        assert_eq!(wrap("", 10, 3), Vec::<String>::new());
        let w = wrap("one two three four five six seven", 9, 2);
        assert_eq!(w.len(), 2);
        assert!(w[1].ends_with("..."));
        assert_eq!(wrap("abcdefghijkl", 5, 5), vec!["abcde", "fghij", "kl"]);
    }

    #[test]
    fn palette_maps_its_colours_to_themselves() {
        let p = Palette::new();
        assert!(p.colors.len() <= TRANSPARENT as usize);
        for c in [BG, GROUND, TEXT, TRAJ].iter().chain(CHAIN_COLORS.iter()) {
            assert_eq!(p.colors[p.index(c) as usize], *c);
        }
    }
}
