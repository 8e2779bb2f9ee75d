//! `attt2m tokenize` and `attt2m embed-text`: CLIP tokens and text features from the shell.

use crate::backend::{Backend, CpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::io::tokenizer::{ClipTokenizer, CONTEXT};
use crate::io::weights::{write_safetensors, StoredTensor, WeightStore};
use crate::model::clip::ClipText;
use anyhow::Context;
use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `attt2m tokenize [--json] [--tokenizer FILE] TEXT...`
#[derive(clap::Args, Debug, Clone)]
pub struct TokenizeArgs {
    /// Print one JSON array of arrays instead of one array per line.
    #[arg(long)]
    pub json: bool,
    /// A HuggingFace tokenizer.json to use instead of the embedded CLIP tokenizer.
    #[arg(long, value_name = "FILE")]
    pub tokenizer: Option<PathBuf>,
    /// Texts to tokenize (invalid UTF-8 is replaced, not refused).
    #[arg(required = true, value_name = "TEXT", value_parser = clap::value_parser!(OsString))]
    pub texts: Vec<OsString>,
}

/// `attt2m embed-text --clip FILE --out OUT.safetensors [--tokenizer FILE] [--cpu] [--adapter NAME] TEXT...`
#[derive(clap::Args, Debug, Clone)]
pub struct EmbedTextArgs {
    /// CLIP weights (OpenAI or HuggingFace names, or a bundle with a `clip.` prefix).
    #[arg(long, value_name = "FILE")]
    pub clip: PathBuf,
    /// Output safetensors: `tokens` (N,77) i32, `word_features` (N,77,width), `sentence_features` (N,embed_dim).
    #[arg(long, value_name = "OUT.safetensors")]
    pub out: PathBuf,
    /// A HuggingFace tokenizer.json to use instead of the embedded CLIP tokenizer.
    #[arg(long, value_name = "FILE")]
    pub tokenizer: Option<PathBuf>,
    /// Run the scalar CPU reference instead of the GPU.
    #[arg(long)]
    pub cpu: bool,
    /// Store GPU weights as f16 (half the memory; about 1e-3 relative error).
    #[arg(long, conflicts_with = "cpu")]
    pub f16: bool,
    /// GPU adapter whose name contains NAME.
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// Texts to embed (invalid UTF-8 is replaced, not refused).
    #[arg(required = true, value_name = "TEXT", value_parser = clap::value_parser!(OsString))]
    pub texts: Vec<OsString>,
}

fn load_tokenizer(path: Option<&Path>) -> anyhow::Result<ClipTokenizer> {
    Ok(match path {
        Some(p) => ClipTokenizer::from_file(p)?,
        None => ClipTokenizer::embedded()?,
    })
}

/// Tokenizes every text, warning on stderr about those cut to 77 tokens.
fn tokenize_all(tok: &ClipTokenizer, texts: &[OsString]) -> anyhow::Result<(Vec<String>, Vec<Vec<u32>>)> {
    let texts: Vec<String> = texts.iter().map(|t| t.to_string_lossy().into_owned()).collect();
    let mut rows = Vec::with_capacity(texts.len());
    for (i, text) in texts.iter().enumerate() {
        let (ids, truncated) = tok.encode(text)?;
        if truncated {
            note!("warning: text {} is longer than {CONTEXT} tokens; truncated (as clip.tokenize(truncate=True))", i + 1);
        }
        rows.push(ids);
    }
    Ok((texts, rows))
}

/// Runs `attt2m tokenize`.
pub fn run_tokenize(args: &TokenizeArgs) -> anyhow::Result<()> {
    let tok = load_tokenizer(args.tokenizer.as_deref())?;
    let (_, rows) = tokenize_all(&tok, &args.texts)?;
    if args.json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        for r in &rows {
            println!("{}", serde_json::to_string(r)?);
        }
    }
    Ok(())
}

/// Runs `attt2m embed-text`.
pub fn run_embed_text(args: &EmbedTextArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--clip", args.clip.as_path())];
    inputs.extend(args.tokenizer.as_deref().map(|t| ("--tokenizer", t)));
    super::paths::check_outputs(&inputs, &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "safetensors")?;
    let tok = load_tokenizer(args.tokenizer.as_deref())?;
    let (texts, rows) = tokenize_all(&tok, &args.texts)?;
    let store = WeightStore::open(&args.clip)?;
    crate::io::validate::for_load(&store, &[crate::io::schema::Component::ClipText])?;
    let (word, sentence) = if args.cpu {
        embed(&mut CpuBackend::new(), &store, &rows)?
    } else {
        let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
        let dtype = if args.f16 { WeightDType::F16 } else { WeightDType::F32 };
        embed(&mut crate::backend::GpuBackend::tuned(gpu, dtype)?, &store, &rows)?
    };
    let ids: Vec<i32> = rows.iter().flatten().map(|&i| i as i32).collect();
    let mut tensors = BTreeMap::new();
    tensors.insert("tokens".to_string(), StoredTensor::from_i32(&[rows.len(), CONTEXT], &ids));
    tensors.insert("word_features".to_string(), StoredTensor::from_f32(&word.shape, &word.data));
    tensors.insert("sentence_features".to_string(), StoredTensor::from_f32(&sentence.shape, &sentence.data));
    let mut meta = BTreeMap::new();
    meta.insert("texts".to_string(), serde_json::to_string(&texts)?);
    write_safetensors(&args.out, &tensors, &meta).with_context(|| format!("writing {}", args.out.display()))?;
    note!(
        "wrote {}: {} text(s), word_features {:?}, sentence_features {:?}",
        args.out.display(),
        rows.len(),
        word.shape,
        sentence.shape
    );
    Ok(())
}

fn embed<B: Backend>(b: &mut B, store: &WeightStore, rows: &[Vec<u32>]) -> anyhow::Result<(crate::Tensor, crate::Tensor)> {
    let model = ClipText::load(b, store)?;
    Ok(model.embed(b, rows)?)
}
