//! The typed key of a weight-reading kernel variant (matmul, gemv, conv1d): how it reads its
//! weights and input, from which its preprocessor defines follow. Launchers build one from the
//! weight and the views; [`WeightRead::all`] enumerates the valid ones per shader for
//! `tests/shaders.rs`.

use crate::gpu::{GpuWeight, WeightDType};

/// How weight words are loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WeightWords {
    /// f32 quads, or f16 pairs packed in u32s.
    Plain,
    /// f16 weights four halves per 64-bit word (`W_U64`; shaders with 64-bit integers).
    U64,
    /// 32-byte words, 16-value blocks (`W_WIDE`: `gemv_wide` and the subgroup tiles).
    Wide,
}

/// How input rows are loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InputRead {
    /// Element by element (any alignment).
    Scalar,
    /// 4-aligned rows in vec4s (`X4`).
    Vec4,
    /// 8-aligned rows in 32-byte words (`X4 X8`, with wide weights).
    Word8,
    /// From the device's input texture, copied there first (`X4 X_TEX`; row-major conv weights).
    Texture,
    /// From the input texture in 32-byte words (`X4 X8 X_TEX`; interleaved matmul weights).
    TextureWord8,
}

/// A weight-reading kernel variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct WeightRead {
    /// f16 weights (`W_F16`).
    pub f16: bool,
    /// Weight word loads.
    pub words: WeightWords,
    /// Interleaved rows (`W_IL`, [`GpuWeight::interleaved`]).
    pub interleaved: bool,
    /// Weights in a texture (`W_TEX`).
    pub texture: bool,
    /// Input loads.
    pub input: InputRead,
    /// A fused residual (`RESIDUAL`).
    pub residual: bool,
}

impl WeightRead {
    /// The variant reading `w` (its dtype, layout and store) with `words` and `input`.
    pub fn of(w: &GpuWeight, words: WeightWords, input: InputRead, residual: bool) -> WeightRead {
        let f16 = w.dtype == WeightDType::F16;
        // 64-bit words only hold halves.
        let words = if words == WeightWords::U64 && !f16 { WeightWords::Plain } else { words };
        let r = WeightRead { f16, words, interleaved: w.interleaved, texture: w.is_texture(), input, residual };
        assert!(r.valid(), "no kernel variant {r:?}");
        r
    }

    /// Whether the combination exists: interleaved and texture weights, and 32-byte input words,
    /// are read by the wide kernels only; texture inputs go with texture weights (interleaved ones
    /// in 32-byte words).
    pub fn valid(&self) -> bool {
        let wide = self.words == WeightWords::Wide;
        let input_ok = match self.input {
            InputRead::Scalar => !wide,
            InputRead::Vec4 => true,
            InputRead::Word8 => wide,
            InputRead::Texture => self.texture && !self.interleaved,
            InputRead::TextureWord8 => self.texture && self.interleaved,
        };
        input_ok && (wide || !(self.interleaved || self.texture)) && (self.words != WeightWords::U64 || self.f16)
    }

    /// Its defines (interned: kernels are `Copy` keys).
    pub fn defines(&self) -> &'static [&'static str] {
        let wide = self.words == WeightWords::Wide;
        let input: &[&'static str] = match self.input {
            InputRead::Scalar => &[],
            InputRead::Vec4 => &["X4"],
            InputRead::Word8 => &["X4", "X8"],
            InputRead::Texture => &["X4", "X_TEX"],
            InputRead::TextureWord8 => &["X4", "X8", "X_TEX"],
        };
        let list: Vec<&'static str> = wide
            .then_some("W_WIDE")
            .into_iter()
            .chain(input.iter().copied())
            .chain(self.f16.then_some("W_F16"))
            .chain((self.words == WeightWords::U64).then_some("W_U64"))
            .chain(self.residual.then_some("RESIDUAL"))
            .chain(self.interleaved.then_some("W_IL"))
            .chain(self.texture.then_some("W_TEX"))
            .collect();
        crate::gpu::shaders::with_defines(&[], &list)
    }

    /// Every valid variant.
    pub fn all() -> impl Iterator<Item = WeightRead> {
        let words = [WeightWords::Plain, WeightWords::U64, WeightWords::Wide];
        let inputs = [InputRead::Scalar, InputRead::Vec4, InputRead::Word8, InputRead::Texture, InputRead::TextureWord8];
        let bools = [false, true];
        words
            .into_iter()
            .flat_map(move |w| inputs.into_iter().map(move |i| (w, i)))
            .flat_map(move |(w, i)| bools.into_iter().map(move |f16| (w, i, f16)))
            .flat_map(move |(w, i, f16)| bools.into_iter().map(move |il| (w, i, f16, il)))
            .flat_map(move |(w, i, f16, il)| bools.into_iter().map(move |tex| (w, i, f16, il, tex)))
            .flat_map(move |(w, i, f16, il, tex)| {
                bools.into_iter().map(move |residual| WeightRead { f16, words: w, interleaved: il, texture: tex, input: i, residual })
            })
            .filter(WeightRead::valid)
    }

    /// Whether `shader` has this variant.
    pub fn for_shader(&self, shader: &str) -> bool {
        let wide = self.words == WeightWords::Wide;
        let row_major_buffer = !self.interleaved && !self.texture;
        match shader {
            // The portable conv reads its input per element.
            "conv1d" => !wide && self.input == InputRead::Scalar,
            "matmul" | "matmul_wg" | "gemv" | "gemv_sg" | "gemv_coop" | "conv1d_wg" => !wide && matches!(self.input, InputRead::Scalar | InputRead::Vec4),
            // Conv weights are row-major; a texture one may have its input in a texture too.
            "conv1d_sg" if wide => !self.interleaved && matches!(self.input, InputRead::Vec4) || (self.texture && self.input == InputRead::Texture),
            "conv1d_sg" => matches!(self.input, InputRead::Scalar | InputRead::Vec4),
            // Texture weights are interleaved for the linear kernels, and only the matmuls read a
            // texture input.
            "gemv_wide" => wide && matches!(self.input, InputRead::Vec4 | InputRead::Word8) && (row_major_buffer || self.interleaved),
            "matmul_sg" if wide => (row_major_buffer || self.interleaved) && self.input != InputRead::Texture,
            "matmul_sg" => matches!(self.input, InputRead::Scalar | InputRead::Vec4),
            _ => false,
        }
    }
}
