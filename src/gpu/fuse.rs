//! Graph rewrite that `GpuBackend` applies before it plans and submits a pass (`fuse_textures`,
//! `ATTT2M_FUSE_TEXTURES`; `attt2m plan` lists the rewritten pass): a kernel whose output only
//! goes into the input texture (a matmul's or conv's operand on texture weights,
//! `copy_to_input_texture`) writes the texture itself, through its `OUT_TEX` variant, and the copy
//! is dropped. On llvmpipe that saves a dispatch (~30 µs) and the copy's loads per fused pair.

use super::graph::{Access, BufRef, Dispatch, Fusion, GTensor, Graph};
use super::shaders::with_defines;

fn binds_texture(d: &Dispatch, which: u8, access: Option<Access>) -> bool {
    d.bindings.iter().any(|(b, a)| matches!(b, BufRef::InputTexture(i) if *i == which) && access.is_none_or(|x| x == *a))
}

impl Graph {
    /// Applies the rewrite (see the module docs) and returns how many copies it removed. A copy
    /// of temp `t` at step `j` is fused into `t`'s producer at step `i` when `t` is bound by those
    /// two dispatches only and is not a pass output, the producer has an `OUT_TEX` variant whose
    /// output is `t` (bound nowhere else in it but in repeats at the end), and nothing in between
    /// touches an input texture (so writing one at `i` clobbers nothing anyone still reads). A
    /// producer that itself reads input texture 0 (a matmul) writes texture 1 instead, and the
    /// readers of the copy (up to the next write of texture 0) read texture 1.
    pub fn fuse_texture_outputs(&mut self, outputs: &[&GTensor]) -> usize {
        let mut users: Vec<Vec<usize>> = vec![Vec::new(); self.temps.len()];
        for (step, d) in self.dispatches.iter().enumerate() {
            for (b, _) in &d.bindings {
                if let BufRef::Temp(t) = b {
                    if users[*t].last() != Some(&step) {
                        users[*t].push(step);
                    }
                }
            }
        }
        for o in outputs {
            if let BufRef::Temp(t) = o.buf {
                users[t].push(usize::MAX);
            }
        }
        let mut removed = vec![false; self.dispatches.len()];
        // Indexed: the body rewrites other dispatches than the one at j.
        #[allow(clippy::needless_range_loop)]
        for j in 0..self.dispatches.len() {
            let Fusion::InputTextureCopy(t) = self.dispatches[j].fusion else { continue };
            let &[i, jj] = users[t].as_slice() else { continue };
            if jj != j {
                continue;
            }
            // The producer's output binding, and only repeats of it after that.
            let producer = &self.dispatches[i];
            let is_t = |b: &BufRef| matches!(b, BufRef::Temp(x) if *x == t);
            let Some(out) = producer.bindings.iter().position(|(b, _)| is_t(b)) else { continue };
            let output_only = producer.bindings[out].1 == Access::Write && producer.bindings[out..].iter().all(|(b, _)| is_t(b));
            if producer.fusion != Fusion::TextureOutput || !output_only || binds_texture(producer, 1, None) {
                continue;
            }
            if self.dispatches[i + 1..j].iter().any(|d| binds_texture(d, 0, None) || binds_texture(d, 1, None)) {
                continue;
            }
            let which = binds_texture(producer, 0, None) as u8;
            let p = &mut self.dispatches[i];
            p.kernel.defines = with_defines(p.kernel.defines, &["OUT_TEX"]);
            p.bindings.truncate(out + 1);
            p.reaches.truncate(out + 1);
            p.bindings[out].0 = BufRef::InputTexture(which);
            p.fusion = Fusion::None;
            p.label.push_str(if which == 0 { " (into texture)" } else { " (into texture 1)" });
            removed[j] = true;
            if which == 1 {
                for d in &mut self.dispatches[j + 1..] {
                    if binds_texture(d, 0, Some(Access::Write)) {
                        break;
                    }
                    for (b, _) in &mut d.bindings {
                        if matches!(b, BufRef::InputTexture(0)) {
                            *b = BufRef::InputTexture(1);
                        }
                    }
                }
            }
        }
        let mut step = 0;
        self.dispatches.retain(|_| {
            step += 1;
            !removed[step - 1]
        });
        removed.iter().filter(|&&r| r).count()
    }

    /// How many of the device's input textures the recorded dispatches use (0, 1 or 2).
    pub(crate) fn input_textures_used(&self) -> usize {
        let top = self.dispatches.iter().flat_map(|d| &d.bindings).filter_map(|(b, _)| if let BufRef::InputTexture(i) = b { Some(*i as usize + 1) } else { None }).max();
        top.unwrap_or(0)
    }
}
