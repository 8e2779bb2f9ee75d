//! Animated stick-figure GIF (stub).
use super::joints::Motion;
use crate::error::{Error, Result};
use std::path::Path;
/// Options.
#[derive(Clone, Debug, Default)]
pub struct GifOptions {}
/// Writes a GIF.
pub fn write_gif(_m: &Motion, _p: &Path, _c: &str, _o: &GifOptions) -> Result<()> {
    Err(Error::invalid("todo"))
}
/// Stub.
pub fn render_gif(_m: &Motion, _c: &str, _o: &GifOptions) -> Result<Vec<u8>> { Err(Error::invalid("todo")) }
/// Stub.
pub struct Renderer;
impl Renderer {
    /// Stub.
    pub fn new(_m: &Motion, _c: &str, _o: &GifOptions) -> Result<Self> { Ok(Renderer) }
    /// Stub.
    pub fn size(&self) -> (usize, usize) { (0, 0) }
    /// Stub.
    pub fn frame_rgb(&self, _t: usize) -> Vec<u8> { vec![] }
}
