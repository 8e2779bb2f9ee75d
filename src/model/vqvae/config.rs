//! VQ-VAE hyper-parameters, read from the weight shapes (spec §5.2) and, where shapes cannot tell,
//! from the safetensors metadata.

use crate::io::motion::Dataset;
use crate::io::weights::WeightStore;
use crate::{Error, Result, Tensor};

/// Prefix of the spatial (body-part) transformer's tensors.
pub const ST: &str = "encoder.spatial_transformer.";

/// Every size of one body-part spatio-temporal VQ-VAE.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VqConfig {
    /// HumanML3D (263 channels) or KIT (251 channels).
    pub dataset: Dataset,
    /// Feature channels of a frame (263 / 251), in and out.
    pub channels: usize,
    /// Skeleton joints J (22 / 21); the frame splits into J + 1 tokens (root, J − 1 joints, contact).
    pub joints: usize,
    /// TCN width (`width`).
    pub width: usize,
    /// Latent / code dimension (`output_emb_width` = `code_dim`).
    pub code_dim: usize,
    /// Codebook size (`nb_code`).
    pub nb_code: usize,
    /// Number of stride-`stride_t` down stages (and ×2 up stages).
    pub down_t: usize,
    /// Temporal stride of each down conv (its kernel is `2 * stride_t`, padding `stride_t / 2`).
    pub stride_t: usize,
    /// ResConv1D blocks per Resnet1D.
    pub depth: usize,
    /// Dilation growth rate (metadata `dilation_growth_rate`, default 3).
    pub dilation_growth_rate: usize,
    /// Body-part transformer width (128 in the paper).
    pub d_model: usize,
    /// Attention heads of the body-part transformer (metadata `bpst_heads`, default 4).
    pub heads: usize,
    /// Feed-forward width of the body-part transformer (512).
    pub ffn: usize,
    /// Transformer layers (2).
    pub layers: usize,
    /// Per-joint token width after the type-specific linears (32).
    pub token_dim: usize,
    /// Hidden width of the token MLP (512).
    pub token_hidden: usize,
    /// Learned body-part tokens (5).
    pub parts: usize,
}

/// A weights file seen through the `vqvae.` prefix of `HumanVQVAE`'s state_dict (or none, for a
/// bare `VQVAE_251` state_dict); errors name the full tensor name.
#[derive(Clone, Copy)]
pub struct Names<'a> {
    /// The file.
    pub store: &'a WeightStore,
    /// `"vqvae."` or `""`.
    pub prefix: &'static str,
}

impl<'a> Names<'a> {
    /// Picks the prefix by looking for the codebook.
    pub fn new(store: &'a WeightStore) -> Self {
        let bare = !store.contains("vqvae.quantizer.codebook") && store.contains("quantizer.codebook");
        Names { store, prefix: if bare { "" } else { "vqvae." } }
    }
    /// The full tensor name.
    pub fn full(&self, name: &str) -> String {
        format!("{}{name}", self.prefix)
    }
    /// True if the tensor exists.
    pub fn contains(&self, name: &str) -> bool {
        self.store.contains(&self.full(name))
    }
    /// The tensor's shape, or a missing-tensor error.
    pub fn shape(&self, name: &str) -> Result<&'a [usize]> {
        let full = self.full(name);
        self.store.shape(&full).ok_or_else(|| Error::format(&self.store.path, format!("missing tensor `{full}`")))
    }
    /// The tensor as f32, checking its shape.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> Result<Tensor> {
        self.store.f32_shaped(&self.full(name), shape)
    }
    fn dim(&self, name: &str, rank: usize, i: usize) -> Result<usize> {
        let sh = self.shape(name)?;
        if sh.len() != rank {
            return Err(Error::Shape { name: self.full(name), expected: format!("a rank-{rank} tensor"), got: format!("shape {sh:?}") });
        }
        Ok(sh[i])
    }
    fn count(&self, f: impl Fn(usize) -> String, from: usize) -> usize {
        (from..).take_while(|&i| self.contains(&f(i))).count()
    }
    fn missing(&self, name: &str, why: &str) -> Error {
        Error::format(&self.store.path, format!("missing tensor `{}` ({why})", self.full(name)))
    }
}

impl VqConfig {
    /// Infers the configuration from the tensor shapes (and metadata) of `n`.
    pub fn infer(n: &Names) -> Result<Self> {
        let s = n.store;
        let down_t = n.count(|i| format!("encoder.model.{i}.0.weight"), 2);
        if down_t == 0 {
            return Err(n.missing("encoder.model.2.0.weight", "no down-sampling stage"));
        }
        let depth = n.count(|r| format!("encoder.model.2.1.model.{r}.conv1.weight"), 0);
        if depth == 0 {
            return Err(n.missing("encoder.model.2.1.model.0.conv1.weight", "empty Resnet1D"));
        }
        let layers = n.count(|l| format!("{ST}spatialTransEncoder.layers.{l}.norm1.weight"), 0);
        if layers == 0 {
            return Err(n.missing(&format!("{ST}spatialTransEncoder.layers.0.norm1.weight"), "no transformer layer"));
        }
        let out_conv = format!("decoder.model.{}.weight", down_t + 4);
        let channels = n.dim(&out_conv, 3, 0)?;
        let dataset = Dataset::from_feature_dim(channels)
            .map_err(|e| Error::format(&s.path, format!("`{}`: {e}", n.full(&out_conv))))?;
        if let Some(name) = s.metadata.get("dataname") {
            let meta = Dataset::parse(name.trim().trim_matches('"'))?;
            if meta != dataset {
                return Err(Error::format(&s.path, format!("metadata says dataname `{name}` but the decoder outputs {channels} channels")));
            }
        }
        let kernel = n.dim("encoder.model.2.0.weight", 3, 2)?;
        let stride_t = s.meta_usize("stride_t").unwrap_or(kernel / 2);
        if stride_t == 0 || kernel != 2 * stride_t {
            return Err(Error::Shape {
                name: n.full("encoder.model.2.0.weight"),
                expected: format!("kernel 2·stride_t = {}", 2 * stride_t),
                got: format!("kernel {kernel}"),
            });
        }
        let cb = n.shape("quantizer.codebook")?;
        if cb.len() != 2 || cb[0] == 0 || cb[1] == 0 {
            return Err(Error::Shape { name: n.full("quantizer.codebook"), expected: "(nb_code, code_dim), both non-zero".into(), got: format!("{cb:?}") });
        }
        let d_model = n.dim(&format!("{ST}parameter_part"), 3, 2)?;
        let heads = s.meta_usize("bpst_heads").unwrap_or(4);
        if heads == 0 || !d_model.is_multiple_of(heads) || !(d_model / heads).is_multiple_of(4) || d_model / heads > 128 {
            return Err(Error::invalid(format!(
                "{}: body-part transformer width {d_model} with {heads} heads: the head dim must be a multiple of 4 up to 128",
                s.path.display()
            )));
        }
        Ok(VqConfig {
            dataset,
            channels,
            joints: (channels + 1) / 12,
            width: n.dim("encoder.model.0.weight", 3, 0)?,
            code_dim: cb[1],
            nb_code: cb[0],
            down_t,
            stride_t,
            depth,
            dilation_growth_rate: s.meta_usize("dilation_growth_rate").unwrap_or(3),
            d_model,
            heads,
            ffn: n.dim(&format!("{ST}spatialTransEncoder.layers.0.linear1.weight"), 2, 0)?,
            layers,
            token_dim: n.dim("encoder.root_joint_embed.weight", 2, 0)?,
            token_hidden: n.dim(&format!("{ST}joint_pos_encoder.linear1.weight"), 2, 0)?,
            parts: n.dim(&format!("{ST}parameter_part"), 3, 0)?,
        })
    }

    /// Tokens per frame: root, J − 1 joints, contacts.
    pub fn tokens(&self) -> usize {
        self.joints + 1
    }
    /// Sequence length of the body-part transformer: part tokens then joint tokens.
    pub fn seq_len(&self) -> usize {
        self.parts + self.tokens()
    }
    /// Features per frame out of the spatial transformer (`parts · d_model`, 640).
    pub fn bpst_dim(&self) -> usize {
        self.parts * self.d_model
    }
    /// Dilations of a Resnet1D: `dgr^i` for `i < depth`, reversed (9, 3, 1).
    pub fn dilations(&self) -> Vec<usize> {
        (0..self.depth).rev().map(|i| self.dilation_growth_rate.pow(i as u32)).collect()
    }
    /// Frames per code: `stride_t^down_t` in the encoder, `2^down_t` out of the decoder.
    pub fn frames_per_code(&self) -> usize {
        2usize.pow(self.down_t as u32)
    }
    /// How many codes on each side reach one decoded frame: the decoder's receptive radius, in
    /// codes, rounded up (conv_in; per up stage its Resnet1D's dilations and the conv after the
    /// ×2 upsample, at that stage's rate; conv_mid and conv_out at the frame rate; kernels 3).
    /// Decoding a window with this many extra codes each side gives its frames exactly.
    pub fn decoder_radius(&self) -> usize {
        // In output frames (2^down_t per code), to stay in integers.
        let fpc = self.frames_per_code();
        let res: usize = self.dilations().iter().sum();
        let mut frames = fpc; // conv_in, k3 at the code rate
        for i in 0..self.down_t {
            let rate = fpc >> i; // frames per sample at stage i
            frames += res * rate + (rate / 2).max(1); // Resnet1D, then the conv after the upsample
        }
        frames += 2; // conv_mid, conv_out
        // One more code for the nearest upsample's alignment within a code.
        frames.div_ceil(fpc) + 1
    }
    /// The encoder's receptive radius in codes, rounded up (conv_in; per down stage its strided
    /// conv and Resnet1D; conv_out), for encoding a long clip in windows exactly.
    pub fn encoder_radius(&self) -> usize {
        let res: usize = self.dilations().iter().sum();
        let (mut frames, mut rate) = (1, 1); // conv_in, k3 at the frame rate
        for _ in 0..self.down_t {
            frames += 2 * self.stride_t * rate; // the strided conv's kernel of 2 stride_t
            rate *= self.stride_t;
            frames += res * rate;
        }
        frames += rate; // conv_out, k3 at the code rate
        frames.div_ceil(rate.max(1)) + 1
    }
    /// Input frames per code of the encoder (`stride_t^down_t`).
    pub fn encoder_frames_per_code(&self) -> usize {
        self.stride_t.pow(self.down_t as u32).max(1)
    }
    /// Latents the encoder gives for `frames` input frames (each down conv floors, like torch).
    pub fn latents(&self, frames: usize) -> usize {
        let spec = crate::ops::ConvSpec { ksize: 2 * self.stride_t, stride: self.stride_t, pad: self.stride_t / 2, dil: 1, up: 1 };
        (0..self.down_t).fold(frames, |t, _| spec.t_out(t))
    }
    /// Fewest input frames that give one latent.
    pub fn min_frames(&self) -> usize {
        (1..=1 << 20).find(|&t| self.latents(t) >= 1).unwrap_or(1 << 20)
    }
}
