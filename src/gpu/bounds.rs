//! Binding ranges. A launcher states, for every binding of each dispatch it records, how many bytes
//! from the start of the bound buffer its kernel can touch with that dispatch's params, derived from
//! the op's spec (shapes, offsets, strides) the same way the kernel indexes. `Graph::dispatch`
//! compares each with what is bound there and, where a range runs past the end, records nothing and
//! refuses the pass: [`Graph::submit`] then fails with an error naming the op, the binding and both
//! sizes, before anything is dispatched. Only kernels whose launchers state every range may be
//! compiled without wgpu's bounds checks ([`crate::gpu::shaders::UNCHECKED_SHADERS`],
//! [`crate::gpu::Gpu::is_checked`]).

use super::graph::{Access, BufRef, Graph};
use super::GpuWeight;

/// What a dispatch may touch of one binding. Every launcher states it for every binding (the
/// gather's from its map, checked on the host; the GRU's time index is clamped by the kernel).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reach {
    /// Bytes `0..n` of the bound buffer or texture.
    Bytes(u64),
}

/// One binding of a dispatch: the buffer, how the kernel uses it, its name in the kernel (for
/// errors) and its [`Reach`].
pub(crate) struct Bind<'a> {
    pub(crate) buf: &'a BufRef,
    pub(crate) access: Access,
    pub(crate) name: &'static str,
    pub(crate) reach: Reach,
}

impl<'a> Bind<'a> {
    /// A binding the kernel reads, `elems` 4-byte elements of it (f32s or u32s; a texture's
    /// texels count 4).
    pub fn read(name: &'static str, buf: &'a BufRef, elems: u64) -> Self {
        Bind { buf, access: Access::Read, name, reach: Reach::Bytes(elems.saturating_mul(4)) }
    }

    /// A binding the kernel writes (and may read), `elems` 4-byte elements of it.
    pub fn write(name: &'static str, buf: &'a BufRef, elems: u64) -> Self {
        Bind { access: Access::Write, ..Bind::read(name, buf, elems) }
    }

    /// A binding the kernel only declares (a linear without bias, an attention without additive
    /// mask): it touches none of it.
    pub fn unused(name: &'static str, buf: &'a BufRef, access: Access) -> Self {
        Bind { buf, access, name, reach: Reach::Bytes(0) }
    }

    /// The weight matrix `w`, read by a kernel whose params are its rows, columns and stride.
    pub fn weight(name: &'static str, buf: &'a BufRef, w: &GpuWeight) -> Self {
        Bind { buf, access: Access::Read, name, reach: Reach::Bytes(weight_end(w)) }
    }
}

/// One past the last element of a strided view: `offset + sum((count - 1) * stride) + run` over
/// `dims` (count, stride) with `run` contiguous elements per innermost row; 0 when the view is
/// empty (any count or `run` 0), where the kernels load nothing. Saturates: a spec that overflows
/// reaches past any buffer.
pub fn view_end(offset: usize, dims: &[(usize, usize)], run: usize) -> u64 {
    if run == 0 || dims.iter().any(|&(n, _)| n == 0) {
        return 0;
    }
    dims.iter()
        .fold(offset as u64, |end, &(n, s)| end.saturating_add((n as u64 - 1).saturating_mul(s as u64)))
        .saturating_add(run as u64)
}

/// Bytes of `w`'s store that the kernels reading all its rows and columns touch: row-major, up to
/// the last row's columns rounded to a quad (the kernels load quads, or 16-value blocks where
/// columns are whole blocks); interleaved (`GpuWeight::interleaved`), whole 64-row groups, the
/// last one up to its last column's block. Column indices are clamped to the last row by every
/// kernel, so no more is touched.
pub fn weight_end(w: &GpuWeight) -> u64 {
    use super::weights::{INTERLEAVE_BLOCK, INTERLEAVE_ROWS};
    if w.rows == 0 || w.cols == 0 {
        return 0;
    }
    let values = if w.interleaved {
        let groups = w.rows.div_ceil(INTERLEAVE_ROWS) as u64;
        ((groups - 1).saturating_mul(w.stride as u64).saturating_add(w.cols.next_multiple_of(INTERLEAVE_BLOCK) as u64)).saturating_mul(INTERLEAVE_ROWS as u64)
    } else {
        (w.rows as u64 - 1).saturating_mul(w.stride as u64).saturating_add(w.cols.next_multiple_of(4) as u64)
    };
    values.saturating_mul(w.dtype.bytes() as u64)
}

impl Graph {
    /// Bytes a kernel may address of `b` as bound: an intermediate's size, a buffer's, a texture's
    /// whole rows of `W_TEX_ROW` texels (from the texture itself, not a size anyone claims), the
    /// input texture's size as this graph's launchers have grown it.
    pub(crate) fn capacity(&self, b: &BufRef) -> u64 {
        match b {
            BufRef::Temp(i) => self.temps[*i].bytes,
            BufRef::Fixed(buf) => buf.size(),
            BufRef::Texture(view, _) => {
                // Kernels address texel i at (i % W_TEX_ROW, i / W_TEX_ROW).
                let t = view.texture();
                let row = super::texture_row() as u64;
                let texels = if t.width() as u64 >= row { row * t.height() as u64 } else { t.width() as u64 };
                texels * 16
            }
            BufRef::InputTexture(_) => self.input_texture_bytes,
        }
    }

    /// What `b` is, for errors.
    fn what(&self, b: &BufRef) -> String {
        match b {
            BufRef::Temp(i) => format!("intermediate `{}`", self.temps[*i].name),
            BufRef::Fixed(_) => "buffer".into(),
            BufRef::Texture(..) => "texture".into(),
            BufRef::InputTexture(i) => format!("input texture {i}"),
        }
    }

    /// Checks the range of one operand ahead of the dispatches that read it, for a launcher that
    /// may first copy it elsewhere (so that a refusal names the op, not the copy): false, and the
    /// pass refused, where it runs past what is bound.
    pub(crate) fn require(&mut self, op: &str, label: &str, bind: Bind) -> bool {
        match self.out_of_range(op, label, std::slice::from_ref(&bind)) {
            Some(why) => {
                if self.refused.is_none() {
                    self.refused = Some(why);
                }
                false
            }
            None => self.refused.is_none(),
        }
    }

    /// The first binding of a dispatch of `op` (labelled `label`) whose range runs past what is
    /// bound there, as an error message.
    pub(crate) fn out_of_range(&self, op: &str, label: &str, binds: &[Bind]) -> Option<String> {
        binds.iter().find_map(|b| {
            let Reach::Bytes(need) = b.reach;
            let have = self.capacity(b.buf);
            (need > have).then(|| format!("{op} ({label}): binding `{}` needs {need} bytes, but the {} bound there holds {have}", b.name, self.what(b.buf)))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_end_is_one_past_the_last_element() {
        assert_eq!(view_end(3, &[(2, 10), (4, 100)], 5), 3 + 10 + 300 + 5);
        assert_eq!(view_end(7, &[(1, 1000)], 4), 11, "a single row's stride is never applied");
        assert_eq!(view_end(7, &[(0, 1), (5, 5)], 4), 0, "empty views touch nothing");
        assert_eq!(view_end(7, &[(5, 5)], 0), 0);
        assert_eq!(view_end(usize::MAX, &[(3, usize::MAX)], 1), u64::MAX, "overflow saturates");
    }
}
