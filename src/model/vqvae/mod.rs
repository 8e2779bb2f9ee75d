//! Stage 1 of AttT2M: the body-part spatio-temporal VQ-VAE (spec §2). The encoder turns
//! normalised motion features into code ids (the BPST spatial transformer, then a TCN, then the
//! nearest codebook entry); the decoder turns code ids back into normalised features, 2^down_t
//! frames per code.
//!
//! Frame counts: like the official convolutions, the encoder floors. A clip of T frames gives
//! ⌊⌊T/2⌋/2⌋ codes (down_t 2) and every frame, the trailing T mod 4 included, reaches the encoder
//! exactly as in PyTorch; the decoder returns 4 frames per code, so a reconstruction of a clip
//! whose length is not a multiple of 4 is shorter than the clip. Fewer frames than give one code
//! (4) are an error.

pub mod bpst;
pub mod config;
pub mod decoder;
pub mod mask;
pub mod quantizer;
pub mod tcn;

pub use config::VqConfig;

use crate::backend::Backend;
use crate::io::weights::WeightStore;
use crate::{Error, Result, Tensor};
use config::Names;

/// The VQ-VAE (`HumanVQVAE.vqvae`) on backend `B`.
pub struct VqVae<B: Backend> {
    cfg: VqConfig,
    bpst: bpst::Bpst<B>,
    encoder: tcn::EncoderTcn<B>,
    quantizer: quantizer::Quantizer<B>,
    decoder: decoder::Decoder<B>,
}

/// Intermediate results of one encode pass (for fixture checks and inspection).
#[derive(Clone, Debug)]
pub struct EncodeParts {
    /// Output of the body-part spatial transformer, `[T, parts · d_model]` (TCN input).
    pub bpst_features: Tensor,
    /// TCN output before quantisation, `[T', code_dim]`.
    pub encoder_out: Tensor,
    /// Nearest code of each latent, `T'` ids.
    pub codes: Vec<u32>,
}

/// Result of [`VqVae::reconstruct`].
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The codes of the input.
    pub codes: Vec<u32>,
    /// Decoded normalised features, `[2^down_t · codes.len(), channels]`.
    pub motion: Tensor,
}

impl<B: Backend> VqVae<B> {
    /// Loads every VQ-VAE tensor from `store` (names `vqvae.*` as in the official checkpoints,
    /// or without the prefix), inferring the configuration from the shapes. A missing or
    /// mis-shaped tensor is an error naming it and the expected shape.
    pub fn load(b: &mut B, store: &WeightStore) -> Result<Self> {
        let n = Names::new(store);
        let cfg = VqConfig::infer(&n)?;
        Ok(VqVae {
            bpst: bpst::Bpst::load(b, &n, &cfg)?,
            encoder: tcn::EncoderTcn::load(b, &n, &cfg)?,
            quantizer: quantizer::Quantizer::load(b, &n, &cfg)?,
            decoder: decoder::Decoder::load(b, &n, &cfg)?,
            cfg,
        })
    }

    /// The inferred configuration.
    pub fn config(&self) -> &VqConfig {
        &self.cfg
    }

    /// Checks a normalised motion, `[T, C]` or `[1, T, C]`, and returns it as `[T, C]`.
    pub fn check_motion(&self, motion: &Tensor) -> Result<Tensor> {
        let c = self.cfg.channels;
        let shape = &motion.shape;
        let (t, ch) = match shape.as_slice() {
            [t, ch] | [1, t, ch] => (*t, *ch),
            _ => return Err(Error::invalid(format!("motion: expected shape (T, {c}) or (1, T, {c}), got {shape:?}"))),
        };
        if ch != c {
            return Err(Error::invalid(format!(
                "motion has {ch} channels but this VQ-VAE ({:?}) takes {c}-d features",
                self.cfg.dataset
            )));
        }
        let min = self.cfg.min_frames();
        if t < min {
            return Err(Error::invalid(format!("motion has {t} frames; the encoder needs at least {min} (one code)")));
        }
        if let Some(i) = motion.data.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(format!("motion: non-finite value {} at frame {}, channel {}", motion.data[i], i / c, i % c)));
        }
        Tensor::new(vec![t, c], motion.data.clone())
    }

    /// Checks code ids: non-empty and below `nb_code`.
    pub fn check_codes(&self, codes: &[u32]) -> Result<()> {
        if codes.is_empty() {
            return Err(Error::invalid("codes: empty sequence (need at least one code)"));
        }
        if let Some((i, &c)) = codes.iter().enumerate().find(|(_, &c)| c as usize >= self.cfg.nb_code) {
            return Err(Error::invalid(format!("code {c} at position {i} is out of range: the codebook has {} codes", self.cfg.nb_code)));
        }
        Ok(())
    }

    /// Records the encoder on `[T, C]` `x`: returns (BPST features `[T, 640]`, encoder output
    /// `[1, T', code_dim]`, code ids `[T']`). Nothing runs until the backend's fetch.
    pub fn record_encode(&self, b: &mut B, x: &B::T, frames: usize) -> (B::T, B::T, B::T) {
        let feats = self.bpst.forward(b, x, frames);
        let f3 = b.reshape(&feats, &[1, frames, self.cfg.bpst_dim()]);
        let z = self.encoder.forward(b, &f3);
        let ids = self.quantizer.quantize(b, &z);
        (feats, z, ids)
    }

    /// Records the decoder on `batch` sequences of `len` ids each, stored contiguously in `ids`
    /// from `offset`: returns `[batch, 2^down_t · len, C]`.
    pub fn record_decode(&self, b: &mut B, ids: &B::T, offset: usize, batch: usize, len: usize) -> B::T {
        let z = self.quantizer.dequantize(b, ids, offset, batch * len);
        let z = b.reshape(&z, &[batch, len, self.cfg.code_dim]);
        self.decoder.forward(b, &z)
    }

    /// Encodes a normalised motion (`[T, C]`) to `⌊T / 4⌋` code ids (one pass, one read).
    pub fn encode(&self, b: &mut B, motion: &Tensor) -> Result<Vec<u32>> {
        let m = self.check_motion(motion)?;
        let x = b.input(&m);
        let (_, _, ids) = self.record_encode(b, &x, m.shape[0]);
        encoded(b.read_ids(&ids)?)
    }

    /// [`VqVae::encode`] of a clip of any length, in windows of `chunk` codes plus the encoder's
    /// receptive radius ([`VqConfig::encoder_radius`]) each side: the same codes, with device
    /// memory bounded by the window.
    pub fn encode_long(&self, b: &mut B, motion: &Tensor, chunk: usize) -> Result<Vec<u32>> {
        let m = self.check_motion(motion)?;
        let (frames, c) = (m.shape[0], m.shape[1]);
        let (fpc, margin, chunk) = (self.cfg.encoder_frames_per_code(), self.cfg.encoder_radius(), chunk.max(1));
        let n = self.cfg.latents(frames);
        if n <= chunk + 2 * margin {
            return self.encode(b, &m);
        }
        let mut codes = Vec::with_capacity(n);
        for s in (0..n).step_by(chunk) {
            let e = (s + chunk).min(n);
            let (lo, hi) = (s.saturating_sub(margin), e + margin);
            // The last window runs to the clip's end, its trailing frames included, as one pass would.
            let end = if hi >= n { frames } else { hi * fpc };
            let x = Tensor::new(vec![end - lo * fpc, c], m.data[lo * fpc * c..end * c].to_vec())?;
            let got = self.encode(b, &x)?;
            codes.extend_from_slice(&got[s - lo..e - lo]);
        }
        Ok(codes)
    }

    /// [`VqVae::encode`] keeping the BPST features and the TCN output.
    pub fn encode_parts(&self, b: &mut B, motion: &Tensor) -> Result<EncodeParts> {
        let m = self.check_motion(motion)?;
        let x = b.input(&m);
        let (feats, z, ids) = self.record_encode(b, &x, m.shape[0]);
        let (mut f, mut i) = b.fetch(&[&feats, &z], &[&ids])?;
        let z = f.pop().expect("encoder_out");
        let latents = z.numel() / self.cfg.code_dim;
        Ok(EncodeParts {
            encoder_out: z.reshape(&[latents, self.cfg.code_dim])?,
            bpst_features: f.pop().expect("bpst_features"),
            codes: encoded(i.pop().expect("codes"))?,
        })
    }

    /// Decodes code ids to normalised features `[2^down_t · L, C]` (one pass, one read).
    pub fn decode(&self, b: &mut B, codes: &[u32]) -> Result<Tensor> {
        Ok(self.decode_batch(b, &[codes.to_vec()])?.remove(0))
    }

    /// Decodes several code sequences in one pass: sequences of equal length share a batched
    /// decoder run (lengths never mix, so every output equals its own [`VqVae::decode`]).
    pub fn decode_batch(&self, b: &mut B, seqs: &[Vec<u32>]) -> Result<Vec<Tensor>> {
        self.decode_batch_watched(b, seqs, None)
    }

    /// [`VqVae::decode_batch`]; with `watch`, one pass per decoder stage, `watch(stage, stages)`
    /// after each (an error stops it), the same result.
    pub fn decode_batch_watched(&self, b: &mut B, seqs: &[Vec<u32>], mut watch: Option<&mut dyn FnMut(usize, usize) -> Result<()>>) -> Result<Vec<Tensor>> {
        if seqs.is_empty() {
            return Ok(Vec::new());
        }
        for (k, s) in seqs.iter().enumerate() {
            self.check_codes(s).map_err(|e| if seqs.len() > 1 { Error::invalid(format!("sequence {k}: {e}")) } else { e })?;
        }
        let mut lens: Vec<usize> = seqs.iter().map(|s| s.len()).collect();
        lens.sort_unstable();
        lens.dedup();
        // Unwatched, every group in one pass, read once; watched, each group read as it ends.
        let (mut outs, mut read) = (Vec::new(), Vec::new());
        let mut members = Vec::new();
        for &len in &lens {
            let group: Vec<usize> = (0..seqs.len()).filter(|&k| seqs[k].len() == len).collect();
            let ids: Vec<u32> = group.iter().flat_map(|&k| seqs[k].iter().copied()).collect();
            let idt = b.input_ids(&ids);
            match watch.as_deref_mut() {
                None => outs.push(self.record_decode(b, &idt, 0, group.len(), len)),
                Some(w) => {
                    let stages = self.decoder.stages();
                    let z = self.quantizer.dequantize(b, &idt, 0, group.len() * len);
                    let z = b.reshape(&z, &[group.len(), len, self.cfg.code_dim]);
                    let mut between = |b: &mut B, stage: usize, x: B::T| -> Result<B::T> {
                        let t = b.read(&[&x])?.pop().expect("one output");
                        w(stage, stages)?;
                        Ok(b.input(&t))
                    };
                    let out = self.decoder.forward_staged(b, &z, &mut between)?;
                    // Each group alone, so a cancel is seen within one stage.
                    read.push(b.read(&[&out])?.pop().expect("one output"));
                    w(stages - 1, stages)?;
                }
            }
            members.push(group);
        }
        if !outs.is_empty() {
            let refs: Vec<&B::T> = outs.iter().collect();
            read = b.read(&refs)?;
        }
        let got = read;
        let mut result: Vec<Option<Tensor>> = vec![None; seqs.len()];
        for (t, group) in got.into_iter().zip(members) {
            let (frames, c) = (t.shape[1], t.shape[2]);
            for (j, &k) in group.iter().enumerate() {
                let data = t.data[j * frames * c..(j + 1) * frames * c].to_vec();
                result[k] = Some(Tensor::new(vec![frames, c], data)?);
            }
        }
        Ok(result.into_iter().map(|t| t.expect("every sequence decoded")).collect())
    }

    /// Decodes one long code sequence in windows of at most `chunk` codes plus the decoder's
    /// receptive radius ([`VqConfig::decoder_radius`]) each side, one pass per window, so device
    /// memory is bounded by the window whatever the length. Each window keeps the frames of its
    /// own codes only, and those see exactly the codes they would see in one decode, so the
    /// result equals [`VqVae::decode`] (no seams between windows).
    pub fn decode_long(&self, b: &mut B, codes: &[u32], chunk: usize) -> Result<Tensor> {
        self.decode_long_watched(b, codes, chunk, None)
    }

    /// [`VqVae::decode_long`]; with `watch`, called after every window (or, for one window,
    /// every decoder stage) as `watch(step, steps)`; an error stops it.
    pub fn decode_long_watched(&self, b: &mut B, codes: &[u32], chunk: usize, mut watch: Option<&mut dyn FnMut(usize, usize) -> Result<()>>) -> Result<Tensor> {
        self.check_codes(codes)?;
        let chunk = chunk.max(1);
        let margin = self.cfg.decoder_radius();
        if codes.len() <= chunk + 2 * margin {
            return Ok(self.decode_batch_watched(b, &[codes.to_vec()], watch)?.remove(0));
        }
        let windows = codes.len().div_ceil(chunk);
        let (fpc, c) = (self.cfg.frames_per_code(), self.cfg.channels);
        let mut out = Vec::with_capacity(codes.len() * fpc * c);
        for s in (0..codes.len()).step_by(chunk) {
            let e = (s + chunk).min(codes.len());
            let (lo, hi) = (s.saturating_sub(margin), (e + margin).min(codes.len()));
            let f = self.decode(b, &codes[lo..hi])?;
            out.extend_from_slice(&f.data[(s - lo) * fpc * c..(e - lo) * fpc * c]);
            if let Some(w) = watch.as_deref_mut() {
                w(s / chunk, windows)?;
            }
        }
        Tensor::new(vec![codes.len() * fpc, c], out)
    }

    /// [`VqVae::reconstruct`] of any length: in windows of `chunk` codes
    /// ([`VqVae::encode_long`], [`VqVae::decode_long`]) where one pass would not fit, giving the
    /// one-pass result.
    pub fn reconstruct_long(&self, b: &mut B, motion: &Tensor, chunk: usize) -> Result<Reconstruction> {
        let frames = motion.shape.first().copied().unwrap_or(0);
        let margin = self.cfg.encoder_radius().max(self.cfg.decoder_radius());
        if self.cfg.latents(frames) <= chunk.max(1) + 2 * margin {
            return self.reconstruct(b, motion);
        }
        let codes = self.encode_long(b, motion, chunk)?;
        let out = self.decode_long(b, &codes, chunk)?;
        let (frames, c) = (out.shape[out.shape.len() - 2], out.shape[out.shape.len() - 1]);
        Ok(Reconstruction { codes, motion: out.reshape(&[frames, c])? })
    }

    /// Encode then decode in one pass (the VQ-VAE forward at inference).
    pub fn reconstruct(&self, b: &mut B, motion: &Tensor) -> Result<Reconstruction> {
        let m = self.check_motion(motion)?;
        let x = b.input(&m);
        let (_, _, ids) = self.record_encode(b, &x, m.shape[0]);
        let latents = self.cfg.latents(m.shape[0]);
        let out = self.record_decode(b, &ids, 0, 1, latents);
        let (mut f, mut i) = b.fetch(&[&out], &[&ids])?;
        let t = f.pop().expect("reconstruction");
        let (frames, c) = (t.shape[1], t.shape[2]);
        Ok(Reconstruction { codes: encoded(i.pop().expect("codes"))?, motion: t.reshape(&[frames, c])? })
    }
}

/// The codes of an encode, or an error where a latent had no nearest code (the quantizer's
/// `NON_FINITE_ID`): absurd features such as 3e38 overflow the encoder.
fn encoded(codes: Vec<u32>) -> Result<Vec<u32>> {
    match codes.iter().position(|&c| c == crate::ops::NON_FINITE_ID) {
        Some(i) => Err(Error::invalid(format!("encoder: latent {i} of the window is NaN or infinite: the features (or the VQ-VAE's weights) hold values too large for it to compute with"))),
        None => Ok(codes),
    }
}
