//! What the evaluation protocol (`crate::eval`) needs of a loaded engine: one batch of texts to
//! code sequences with the official sampler, codes to normalized features (the VQ decoder's
//! output, the space the evaluator scores in), and VQ-VAE reconstructions of dataset motions.

use super::Engine;
use crate::backend::Backend;
use crate::model::sampler::{generate_timed, SampleOptions};
use crate::{Result, Tensor};

impl<B: Backend> Engine<B> {
    /// Feature channels of the motions the VQ-VAE makes (263 HumanML3D, 251 KIT).
    pub fn channels(&self) -> usize {
        self.model.vqvae.config().channels
    }

    /// The bundle's feature statistics (mean, std), `[channels]` each.
    pub fn stats(&self) -> (&Tensor, &Tensor) {
        (&self.model.mean, &self.model.std)
    }

    /// Code sequences for `texts`, all in one batch: CLIP, then the transformer's sampler with
    /// `sampling` (END excluded; a sequence whose first draw is END is empty). Row r draws from
    /// the stream of `(sampling.seed, r)`.
    pub fn generate_codes<S: AsRef<str>>(&mut self, texts: &[S], sampling: &SampleOptions) -> Result<Vec<Vec<u32>>> {
        let m = self.model.clone();
        let mut tokens = Vec::with_capacity(texts.len());
        for t in texts {
            tokens.push(m.tokenizer.encode(t.as_ref())?.0);
        }
        let (word, sentence) = m.clip.embed(&mut self.backend, &tokens)?;
        let (ctx, w, e) = (word.shape[1], word.shape[2], sentence.shape[1]);
        let mut conds = Vec::with_capacity(texts.len());
        for p in 0..texts.len() {
            let wp = Tensor::new(vec![ctx, w], word.data[p * ctx * w..(p + 1) * ctx * w].to_vec())?;
            let sp = Tensor::new(vec![e], sentence.data[p * e..(p + 1) * e].to_vec())?;
            conds.push((wp, sp));
        }
        generate_timed(&mut self.backend, &m.transformer, &conds, sampling, 0, &mut Vec::new())
    }

    /// Normalized features `[4 L, channels]` of each code sequence (one pass).
    pub fn decode_features(&mut self, codes: &[Vec<u32>]) -> Result<Vec<Tensor>> {
        self.model.clone().vqvae.decode_batch(&mut self.backend, codes)
    }

    /// The VQ-VAE's reconstructions (encode, quantize, decode) of normalized motions `[T, C]`,
    /// all recorded into one pass: each equals its own [`crate::model::vqvae::VqVae::reconstruct`].
    pub fn reconstruct_features(&mut self, motions: &[Tensor]) -> Result<Vec<Tensor>> {
        let model = self.model.clone();
        let vq = &model.vqvae;
        let mut outs = Vec::with_capacity(motions.len());
        for m in motions {
            let m = vq.check_motion(m)?;
            let x = self.backend.input(&m);
            let (_, _, ids) = vq.record_encode(&mut self.backend, &x, m.shape[0]);
            let latents = vq.config().latents(m.shape[0]);
            outs.push(vq.record_decode(&mut self.backend, &ids, 0, 1, latents));
        }
        let refs: Vec<&B::T> = outs.iter().collect();
        self.backend.read(&refs)?.into_iter().map(|t| { let (f, c) = (t.shape[1], t.shape[2]); t.reshape(&[f, c]) }).collect()
    }
}
