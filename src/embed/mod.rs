//! Text embeddings: embedding tables (`[K, C]` safetensors with names and encoder id), the text
//! encoders that make them (MiniLM / all-MiniLM-L6-v2 in burn), and the language maps built from
//! categorical maps on the fly (Eq. 1, with the folded fast path) plus vision maps (Eq. 2).

pub mod clip;
pub mod features;
pub mod langmap;
pub mod layers;
pub mod minilm;
pub mod table;
pub mod warp;

pub use table::EmbeddingTable;

use std::path::Path;

use crate::vocab::Vocabulary;
use crate::{Error, Result};

/// Which text encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderKind {
    /// all-MiniLM-L6-v2 (384-d).
    MiniLm,
    /// CLIP ViT-B/32 text tower (512-d).
    Clip,
}

/// The names a table for `vocab` must hold: every category, `other`, every goal-split name, and
/// the raw names of the ObjectNav goals (synonyms such as `couch`, `tv`), deduplicated in order.
pub fn vocabulary_names(vocab: &Vocabulary) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut push = |n: &str| {
        if !out.iter().any(|o| o == n) {
            out.push(n.to_string());
        }
    };
    for c in vocab.categories() {
        push(&c.name);
    }
    push(vocab.other());
    let splits: Vec<String> = vocab.split_names().map(String::from).collect();
    for s in &splits {
        for n in vocab.split(s).unwrap_or(&[]) {
            push(n);
        }
    }
    for goal in vocab.split("objectnav6").unwrap_or(&[]) {
        if let Some((_, c)) = vocab.find(goal) {
            for (raw, _) in c.raw_names.iter().take(6) {
                push(raw);
            }
        }
    }
    out
}

/// The raw names a vocabulary's objects can carry — every raw name (and the name) of its
/// categories and of its unseen split, deduplicated and sorted — what the procedural generator
/// names its instances with, and what open-vocabulary test maps embed
/// ([`crate::eval::openvocab`]). Structural names carry no feature and are left out.
pub fn vocabulary_raw_names(vocab: &Vocabulary) -> Vec<String> {
    let mut out = std::collections::BTreeSet::new();
    for c in vocab.categories().iter().chain(vocab.unseen()) {
        out.insert(c.name.clone());
        out.extend(c.raw_names.iter().map(|r| r.0.clone()));
    }
    out.into_iter().filter(|n| vocab.classify(n) != crate::vocab::Label::Structural).collect()
}

/// The text fed to the encoder for a table name: `prompt` with `{}` replaced by the name, `_` read
/// as a space (`tv_monitor` → `tv monitor`).
pub fn prompt_text(prompt: &str, name: &str) -> String {
    prompt.replace("{}", &name.replace('_', " "))
}

/// `ovexp-data embed`: embeds `names` with the encoder in `weights` and builds a table.
pub fn build_table(kind: EncoderKind, weights: &Path, names: &[String], prompt: &str, command: &str) -> Result<EmbeddingTable> {
    if names.is_empty() {
        return Err(Error::Config("no names to embed".into()));
    }
    let device = burn::tensor::Device::flex();
    let (encoder_id, sha, dim, vectors) = match kind {
        EncoderKind::MiniLm => {
            let enc = minilm::SentenceEncoder::load(weights, &device)?;
            let mut v = Vec::with_capacity(names.len() * enc.config.hidden_size);
            for n in names {
                v.extend(enc.embed(&prompt_text(prompt, n))?);
            }
            (minilm::MINILM_ID.to_string(), enc.weights_sha256.clone(), enc.config.hidden_size, v)
        }
        EncoderKind::Clip => {
            let enc = clip::ClipTextEncoder::load(weights, &device)?;
            let mut v = Vec::with_capacity(names.len() * enc.config.projection_dim);
            for n in names {
                v.extend(enc.embed(&prompt_text(prompt, n), true)?);
            }
            (enc.id.clone(), enc.weights_sha256.clone(), enc.config.projection_dim, v)
        }
    };
    EmbeddingTable::new(names.to_vec(), vectors, dim, &encoder_id, &sha, prompt, true, command).map_err(Error::Config)
}

/// Embeds `names` with the encoder that made `base`, whose weights are in `weights` (they must be
/// the same weights: their SHA-256 is checked against `base`'s), with `base`'s prompt.
///
/// # Errors
/// An encoder this build cannot run, weights that are not `base`'s, an encoder failure.
pub fn embed_like(base: &EmbeddingTable, names: &[String], weights: &Path, command: &str) -> Result<EmbeddingTable> {
    let kind = if base.encoder == minilm::MINILM_ID {
        EncoderKind::MiniLm
    } else if base.encoder.to_lowercase().contains("clip") {
        EncoderKind::Clip
    } else {
        return Err(Error::Config(format!("the embedding table was made with encoder {}, which this build cannot run", base.encoder)));
    };
    let fresh = build_table(kind, weights, names, &base.prompt, command)?;
    if fresh.weights_sha256 != base.weights_sha256 || fresh.dim != base.dim {
        return Err(Error::Config(format!(
            "the encoder weights in {} (SHA-256 {}, {}-d) are not those the table was made with (SHA-256 {}, {}-d): pass the same weights",
            weights.display(),
            fresh.weights_sha256,
            fresh.dim,
            base.weights_sha256,
            base.dim
        )));
    }
    Ok(fresh)
}
